"""Parser set-up every command shares: its entry in `reflexdsl --help` and its own help page with examples."""

from __future__ import annotations

import argparse


def command_parser(subparsers, name: str, *, help: str, description: str,
                   examples: str | None = None) -> argparse.ArgumentParser:
    """Add the subcommand `name`; `examples` (an "examples:" block) is printed as written under its options."""
    return subparsers.add_parser(name, help=help, description=description, epilog=examples,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
