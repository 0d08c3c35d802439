"""`reflexdsl fmt FILE...`: print or rewrite .reflex files in the canonical layout (comments kept)."""

from __future__ import annotations

import argparse
import difflib
import sys

EXAMPLES = """examples:
  reflexdsl fmt topologies/h0918_rs2.reflex            # print the formatted file
  reflexdsl fmt -w topologies/*.reflex                  # rewrite in place
  reflexdsl fmt --check topologies/*.reflex             # exit 1 if any file would change (CI)
  reflexdsl fmt --diff my.reflex"""


def register(subparsers) -> None:
    p = subparsers.add_parser("fmt", help="format .reflex files (canonical layout, comments kept)",
                              description="Format .reflex files: one statement per line, aligned pathways and "
                                          "comments, statement order and paragraphs as written.  The result "
                                          "parses to the same model and formatting twice changes nothing.",
                              epilog=EXAMPLES, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("files", nargs="+", metavar="FILE")
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("-w", "--write", action="store_true", help="rewrite the files in place")
    mode.add_argument("--check", action="store_true", help="exit 1 if a file is not formatted; change nothing")
    mode.add_argument("--diff", action="store_true", help="print a unified diff instead of the file")
    p.set_defaults(func=run)


def _meaning(text: str, path: str):
    """(diagnostics, structure hash, model dump) of source text; the hash and dump are None when it has errors."""
    from reflexdsl.lang.api import analyse, structure_hash

    topo, diagnostics = analyse(text, path)
    if topo is None or any(d.is_error for d in diagnostics):
        return diagnostics, None, None
    return diagnostics, structure_hash(topo), topo.dump()


def _raw(path: str) -> str:
    """The file's text as stored (read_source drops a BOM and turns CR/CRLF into LF)."""
    from pathlib import Path

    return Path(path).read_bytes().decode("utf-8")


def _write_in_place(path: str, text: str) -> None:
    """Atomically replace the file a path names, through a symlink, keeping its permission bits."""
    import os
    import stat
    from pathlib import Path

    from reflexdsl.fileio import atomic_write

    target = Path(os.path.realpath(path))
    atomic_write(target, text.encode(), mode=stat.S_IMODE(target.stat().st_mode))


def run(args) -> int:
    from reflexdsl.lang.api import read_source
    from reflexdsl.lang.diagnostics import ReflexError, render
    from reflexdsl.lang.tools.fmt import format_text

    status = 0
    for path in args.files:
        try:
            text = read_source(path)
        except ReflexError as exc:
            print(exc.render(), file=sys.stderr)
            status = 1
            continue
        # fmt formats valid files only (a file with errors is left as it is: formatting would guess at its
        # meaning), and only writes a result with the same structure hash and model as the original
        diagnostics, before, model = _meaning(text, path)
        if before is None:
            print(render(diagnostics, text), file=sys.stderr)
            print(f"{path}: not formatted: fix the errors first (the file is unchanged)", file=sys.stderr)
            status = 1
            continue
        try:
            formatted = format_text(text, path)
        except ReflexError as exc:
            print(exc.render(), file=sys.stderr)
            status = 1
            continue
        _, after, new_model = _meaning(formatted, path)
        if (after, new_model) != (before, model):
            print(f"{path}: not formatted: the formatted text would mean something else (a bug in fmt; please "
                  "report it with the file); the file is unchanged", file=sys.stderr)
            status = 1
            continue
        changed = formatted != _raw(path)  # a BOM or CR line ends are changes too
        if args.check:
            if changed:
                print(f"{path}: would be reformatted", file=sys.stderr)
                status = 1
        elif args.diff:
            sys.stdout.writelines(difflib.unified_diff(text.splitlines(True), formatted.splitlines(True),
                                                       f"{path} (original)", f"{path} (formatted)"))
        elif args.write:
            if changed:
                _write_in_place(path, formatted)
                print(f"formatted {path}")
        else:
            sys.stdout.write(formatted)
    return status
