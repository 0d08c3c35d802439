"""`reflexdsl import-scone FILE.scone`: translate a SCONE GaitStateController into a .reflex topology."""

from __future__ import annotations

import argparse

EXAMPLES = """examples:
  reflexdsl import-scone ControllerGH2010.scone                       # print the .reflex text
  reflexdsl import-scone ControllerGH2010.scone --out topologies/gh2010.reflex --name gh2010
notes: DofReflex gains are converted to the paper's PD sign (kp = -KP, kd = -KV); phase names are matched
exactly (SCONE matches substrings); anything not translated is reported, never dropped silently."""


def register(subparsers) -> None:
    p = subparsers.add_parser("import-scone", help="translate a SCONE GaitStateController (.scone) into .reflex",
                              description="Translate a SCONE GaitStateController (ConditionalController, "
                                          "MuscleReflex, DofReflex, ConditionalMuscleReflex, ~m<lo,hi> literals, "
                                          "$macros) into a checked .reflex topology.",
                              epilog=EXAMPLES, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("file", metavar="FILE", help="a .scone (ZML) file")
    p.add_argument("--out", "-o", metavar="PATH", help="write the .reflex file here instead of printing it")
    p.add_argument("--name", help="topology name (default: from the file name)")
    p.set_defaults(func=run)


def run(args) -> int:
    from pathlib import Path

    from reflexdsl.commands.options import output_path
    from reflexdsl.errors import UserError
    from reflexdsl.fileio import write_text_atomic
    from reflexdsl.lang.api import loads
    from reflexdsl.lang.tools.scone import import_scone

    output_path(args.out, "--out")
    path = Path(args.file)
    try:
        if path.exists() and not path.is_file():
            raise UserError(f"{path}: not a regular file", exit_code=1)
        if path.exists() and path.stat().st_size > 16 << 20:
            raise UserError(f"{path}: over 16 MiB; a SCONE file is a few kilobytes of text", exit_code=1)
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise UserError(f"no such file: {path}", exit_code=1) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise UserError(f"cannot read {path}: {exc}", exit_code=1) from None
    try:
        reflex = import_scone(text, str(path), name=args.name)
    except RecursionError:
        raise UserError(f"{path}: nested too deeply to read as a SCONE file", exit_code=1) from None
    loads(reflex, args.out or f"<import of {path}>")  # the translation must itself be a valid topology
    if args.out:
        write_text_atomic(args.out, reflex)
        print(f"wrote {args.out}")
    else:
        print(reflex, end="")
    return 0
