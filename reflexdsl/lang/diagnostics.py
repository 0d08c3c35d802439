"""Diagnostics: a stable code, a position, a message and a hint, printed as `file:line:col: CODE: message`.

Checks never raise: they return diagnostics.  The front end collects all of them and raises one
`ReflexError` at the end of a stage that found errors (warnings alone never stop a stage).
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable
from dataclasses import dataclass

from reflexdsl.errors import UserError

ERROR = "error"
WARNING = "warning"

# Every code the language can report, with a one-line title.  docs/LANGUAGE.md documents each one with an
# example; tests/lang/test_diagnostic_codes.py checks that every code listed here is exercised and documented.
CODES: dict[str, str] = {
    # reading and syntax
    "E100": "the file cannot be read as UTF-8 text",
    "E101": "a character that cannot start any token",
    "E102": "a token that does not fit here",
    "E103": "the file ends in the middle of a statement",
    "E104": "a source muscle without the `<-` arrow",
    "E105": "bounds that are not closed with `]`",
    "E106": "a keyword that is missing its value",
    "E107": "a number that is not finite",
    # declarations (pass 1: symbols)
    "E201": "a name declared twice",
    "E202": "an unknown gait phase",
    "E203": "a phase group with no phases",
    "E204": "the phases declaration is not the five gait phases in order",
    "E205": "legs must be exactly two names",
    "E206": "a required declaration is missing",
    "E207": "an unknown model",
    "E208": "an unknown gait setting",
    "E209": "a reserved word used as a name",
    "E210": "a phase listed twice in one group",
    "E211": "a declaration given twice",
    # references (pass 2)
    "E301": "an unknown muscle",
    "E302": "an unknown phase group",
    "E303": "an undefined `$constant`",
    "E304": "a pathway listed twice",
    "E305": "a term or argument given twice",
    "E306": "a `$constant` of the wrong kind",
    "E307": "an unknown degree of freedom",
    "E308": "a term that does not fit the pathway's source",
    "E309": "a pathway with no terms",
    "E310": "a side-suffixed muscle name inside a pathway",
    "E311": "a delay without a unit",
    "E312": "a term that needs an argument it does not have",
    # values
    "E401": "bounds in the wrong order",
    "E402": "a value outside its bounds",
    "E403": "a standard deviation that is not positive",
    "E404": "a standard deviation without bounds",
    "E405": "a negative delay",
    "E406": "an output range in the wrong order",
    "E407": "a residual scale that is not positive",
    "E408": "a default std factor or floor that is not positive",
    "E409": "a delay longer than the kernel keeps (over 1 s, or over 100 000 control steps)",
    # residual slots
    "E501": "a residual slot naming a parameter that does not exist",
    "E502": "a residual slot on a parameter whose nominal value is 0",
    "E503": "a residual slot on a fixed value",
    "E504": "one parameter in two residual slots",
    "E505": "a residual slot on a gait setting",
    # warnings
    "W601": "a delay that is not a multiple of the control step",
    "W602": "a sensory pathway without a delay",
    "W603": "two groups with the same phases",
    "W604": "a group that no pathway uses",
    "W605": "a muscle or degree of freedom the model does not have",
    "W606": "a term whose gain is fixed at 0",
    "W607": "a residual slot on a clipped term whose threshold sits at the top of its range",
    # parameter files
    "E701": "a parameter file that is not valid JSON",
    "E702": "a parameter file of another format",
    "E703": "a parameter file for another topology",
    "E704": "a parameter file with unknown or missing names",
    "E705": "a parameter value outside its bounds or not a finite number",
    # SCONE import
    "E801": "a SCONE file that cannot be parsed",
    "E802": "a SCONE construct the importer does not translate",
}


@dataclass(frozen=True)
class Span:
    """A source range; lines and columns count from 1, `end_col` is exclusive."""

    line: int
    col: int
    end_line: int | None = None
    end_col: int | None = None


@dataclass(frozen=True)
class Diagnostic:
    code: str
    severity: str
    file: str
    line: int | None
    col: int | None
    message: str
    hint: str | None = None
    end_col: int | None = None

    @property
    def is_error(self) -> bool:
        return self.severity == ERROR

    def format(self, source: str | None = None, rows: list[str] | None = None) -> str:
        """`file:line:col: CODE: message`, then the source line with a caret and the hint (`rows`: the source
        already split into lines, so rendering many diagnostics stays linear)."""
        where = self.file
        if self.line is not None:
            where += f":{self.line}"
            if self.col is not None:
                where += f":{self.col}"
        kind = "" if self.severity == ERROR else "warning "
        lines = [f"{where}: {kind}{self.code}: {self.message}"]
        excerpt = _excerpt(source, self.line, self.col, self.end_col, rows)
        if excerpt:
            lines.extend(excerpt)
        if self.hint:
            lines.append(f"  hint: {self.hint}")
        return "\n".join(lines)


def source_rows(source: str) -> list[str]:
    """The source's lines as the parser counts them ("\n" after CR/CRLF became LF)."""
    return source.replace("\r\n", "\n").replace("\r", "\n").split("\n")


def _excerpt(source: str | None, line: int | None, col: int | None, end_col: int | None,
             rows: list[str] | None = None) -> list[str]:
    if source is None or line is None:
        return []
    if rows is None:
        rows = source_rows(source)
    if not 1 <= line <= len(rows):
        return []
    text = "".join(c if c.isprintable() else ("?" if c != "\t" else " ") for c in rows[line - 1])
    if len(text) > 160:  # a pathological line (fuzzing, minified input): show a window around the column
        start = max(0, (col or 1) - 60)
        text = text[start:start + 120]
        col = (col or 1) - start
        end_col = None if end_col is None else end_col - start
    out = [f"  {text}"]
    if col is not None:
        width = 1
        if end_col is not None and end_col > col:
            width = min(end_col - col, max(1, len(text) - col + 1))
        out.append("  " + " " * (col - 1) + "^" + "~" * (width - 1))
    return out


def make(code: str, file: str, span: Span | None, message: str, hint: str | None = None,
         severity: str | None = None) -> Diagnostic:
    if code not in CODES:
        raise KeyError(f"unregistered diagnostic code {code}")
    if severity is None:
        severity = WARNING if code.startswith("W") else ERROR
    line = span.line if span else None
    col = span.col if span else None
    end_col = span.end_col if span and span.end_line in (None, span.line) else None
    return Diagnostic(code, severity, file, line, col, message, hint, end_col)


def did_you_mean(name: str, choices: Iterable[str]) -> str | None:
    """A hint naming the closest spelling, or None when nothing is close."""
    options = sorted(set(choices))
    close = difflib.get_close_matches(name, options, n=1, cutoff=0.6)
    if not close:
        lowered = {c.lower(): c for c in options}
        if name.lower() in lowered:
            close = [lowered[name.lower()]]
    if close:
        return f"did you mean `{close[0]}`?"
    return None


def sort_key(d: Diagnostic) -> tuple:
    return (d.file, d.line if d.line is not None else 10**9, d.col or 0, d.code)


class ReflexError(UserError):
    """Raised when a topology (or a file that depends on one) has errors.  `.diagnostics` lists them all,
    warnings included; `str(err)` is the printed form with source excerpts when the source is known.

    It is a `UserError` (exit code 1), so any command that lets it through prints the diagnostics, not a
    traceback."""

    def __init__(self, diagnostics: list[Diagnostic], source: str | None = None):
        self.diagnostics = sorted(diagnostics, key=sort_key)
        self.source = source
        super().__init__(render(self.diagnostics, source), hint=None, exit_code=1)

    @property
    def errors(self) -> list[Diagnostic]:
        return [d for d in self.diagnostics if d.is_error]

    def render(self) -> str:
        return render(self.diagnostics, self.source)


MAX_RENDERED = 200  # diagnostics printed in full; the rest are counted (a file with 20 000 errors prints in ~1 s)


def render(diagnostics: Iterable[Diagnostic], source: str | None = None) -> str:
    """Every diagnostic (at most MAX_RENDERED, then a count of the rest) and the summary line; linear in their
    number and the source's size."""
    diagnostics = list(diagnostics)
    rows = source_rows(source) if source is not None else None
    shown = sorted(diagnostics, key=sort_key)
    body = "\n".join(d.format(source, rows) for d in shown[:MAX_RENDERED])
    if len(shown) > MAX_RENDERED:
        body += f"\n… {len(shown) - MAX_RENDERED} more diagnostics not shown (the first {MAX_RENDERED} are above)"
    n_err = sum(d.is_error for d in diagnostics)
    n_warn = len(diagnostics) - n_err
    if n_err or n_warn:
        parts = []
        if n_err:
            parts.append(f"{n_err} error{'s' if n_err != 1 else ''}")
        if n_warn:
            parts.append(f"{n_warn} warning{'s' if n_warn != 1 else ''}")
        body += "\n" + ", ".join(parts)
    return body
