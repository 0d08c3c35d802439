"""Errors a user can cause. The CLI prints them as messages with an exit code; a traceback is always a bug."""

from __future__ import annotations


class UserError(Exception):
    """A mistake in a command-line option, a file name or a file's content.

    `exit_code` follows the CLI convention: 1 for an invalid input file or a failed job, 2 for bad usage.
    """

    def __init__(self, message: str, hint: str | None = None, exit_code: int = 2):
        super().__init__(message)
        self.message = message
        self.hint = hint
        self.exit_code = exit_code

    def render(self) -> str:
        text = f"error: {self.message}"
        if self.hint:
            text += f"\n  hint: {self.hint}"
        return text
