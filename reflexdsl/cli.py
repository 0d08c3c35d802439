"""The `reflexdsl` command line. Each subcommand lives in its own module under reflexdsl/commands/.

A command module defines `register(subparsers)` (adds its parser and sets `func`) and imports heavy
libraries (mujoco, torch) inside the function that runs it, so `reflexdsl --help` stays fast.
Exit codes: 0 success, 1 invalid input file or failed job, 2 bad usage, 130 interrupted.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from reflexdsl.errors import UserError

# Order is the order in `reflexdsl --help`.
COMMAND_MODULES = (
    "reflexdsl.commands.check",
    "reflexdsl.commands.compile",
    "reflexdsl.commands.render",
    "reflexdsl.commands.fmt",
    "reflexdsl.commands.params",
    "reflexdsl.commands.import_scone",
    "reflexdsl.commands.walk",
    "reflexdsl.commands.evaluate",
    "reflexdsl.commands.optimize",
    "reflexdsl.commands.inspect",
    "reflexdsl.commands.analyze",
    "reflexdsl.commands.protocol",
    "reflexdsl.commands.train",
    "reflexdsl.commands.bench",
    "reflexdsl.commands.body",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="reflexdsl",
        description="Write reflex topologies, compile them to numpy kernels, and walk a muscle-driven human in MuJoCo.",
    )
    parser.add_argument("--version", action="version", version=_version())
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def _version() -> str:
    from reflexdsl import __version__

    return f"reflexdsl {__version__}"


def headless_gl_default() -> None:
    """On Linux with no display, MuJoCo's default GL (GLFW) cannot open a context, and in a rendering process
    pool it aborts the interpreter; Mesa's EGL renders headless. An explicit MUJOCO_GL is left alone."""
    display = os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    if sys.platform.startswith("linux") and not os.environ.get("MUJOCO_GL") and not display:
        os.environ["MUJOCO_GL"] = "egl"


def main(argv: list[str] | None = None) -> int:
    headless_gl_default()  # before anything imports mujoco
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        code = args.func(args)
    except UserError as exc:
        print(exc.render(), file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0
    except RuntimeError as exc:
        if "MUJOCO_GL" not in str(exc):  # mujoco refuses to import with an unknown MUJOCO_GL
            raise
        print(UserError(f"{exc}", hint="unset MUJOCO_GL, or set it to egl (headless, Mesa's EGL), osmesa or glfw")
              .render(), file=sys.stderr)
        return 2
    return int(code or 0)


if __name__ == "__main__":
    sys.exit(main())
