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


def run(args) -> int:
    from reflexdsl.fileio import write_text_atomic
    from reflexdsl.lang.api import read_source
    from reflexdsl.lang.diagnostics import ReflexError
    from reflexdsl.lang.tools.fmt import format_text

    status = 0
    for path in args.files:
        try:
            text = read_source(path)
            formatted = format_text(text, path)
        except ReflexError as exc:
            print(exc.render(), file=sys.stderr)
            status = 1
            continue
        changed = formatted != text
        if args.check:
            if changed:
                print(f"{path}: would be reformatted", file=sys.stderr)
                status = 1
        elif args.diff:
            sys.stdout.writelines(difflib.unified_diff(text.splitlines(True), formatted.splitlines(True),
                                                       f"{path} (original)", f"{path} (formatted)"))
        elif args.write:
            if changed:
                write_text_atomic(path, formatted)
                print(f"formatted {path}")
        else:
            sys.stdout.write(formatted)
    return status
