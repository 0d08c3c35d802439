"""Text → lark parse tree, with positions and comments kept; syntax errors → diagnostics (never a traceback)."""

from __future__ import annotations

import functools
import re
from dataclasses import dataclass
from pathlib import Path

from lark import Lark, Token, Tree
from lark.exceptions import LarkError, UnexpectedCharacters, UnexpectedEOF, UnexpectedInput, UnexpectedToken

from reflexdsl.lang.diagnostics import Diagnostic, Span, make

GRAMMAR = Path(__file__).with_name("reflex.lark")

# How each terminal is spelled in "expected ..." messages (lark would print KW_DURING, LSQB...).
TERMINAL_SPELLING = {
    "NAME": "a name", "BODY_FILE": "a quoted body file such as `\"my.body.toml\"`", "PARAM_REF": "a parameter name such as `sw.hamstrings.KL`", "CONST": "a `$constant`",
    "NUMBER": "a number", "ARROW": "`<-`", "EQUAL": "`=`", "TILDE": "`~`", "COMMA": "`,`", "LPAR": "`(`",
    "RPAR": "`)`", "LSQB": "`[`", "RSQB": "`]`", "LBRACE": "`{`", "RBRACE": "`}`", "$END": "the end of the file",
}

RESERVED_WORDS: frozenset[str] = frozenset()  # filled below from the grammar's keywords


@dataclass(frozen=True)
class Comment:
    line: int
    col: int
    text: str  # including the leading '#'
    own_line: bool  # nothing but whitespace before it on its line


@dataclass
class ParseResult:
    tree: Tree | None
    comments: list[Comment]
    diagnostics: list[Diagnostic]


@functools.lru_cache(maxsize=1)
def _parser() -> Lark:
    return Lark(GRAMMAR.read_text(), parser="lalr", propagate_positions=True, maybe_placeholders=True,
                lexer="contextual")


def _keywords() -> frozenset[str]:
    return frozenset(t.pattern.value for t in _parser().terminals if t.name.startswith("KW_"))


def reserved_words() -> frozenset[str]:
    global RESERVED_WORDS
    if not RESERVED_WORDS:
        RESERVED_WORDS = _keywords()
    return RESERVED_WORDS


def spell(terminal: str) -> str:
    if terminal.startswith("KW_"):
        for t in _parser().terminals:
            if t.name == terminal:
                return f"`{t.pattern.value}`"
    return TERMINAL_SPELLING.get(terminal, terminal.lower())


def _expected(names) -> str:
    spelled = sorted({spell(n) for n in names if not n.startswith("__")})
    if not spelled:
        return ""
    if len(spelled) > 8:
        spelled = spelled[:8] + ["…"]
    return ", ".join(spelled)


# Characters that some tools (Python's str.splitlines, editors, Unicode) show as a line break but the grammar does
# not: each is an error wherever it stands (a comment included), so a file never means one thing to the parser and
# another to the reader. "\f" is whitespace between tokens, as the grammar says, and never a line break.
LINE_SEPARATORS = {"\v": "a vertical tab", "\x1c": "a file separator", "\x1d": "a group separator",
                   "\x1e": "a record separator", "\x85": "a next-line character (U+0085)",
                   "\u2028": "a line separator (U+2028)", "\u2029": "a paragraph separator (U+2029)"}
_SEPARATOR_RE = re.compile("[" + "".join(LINE_SEPARATORS) + "]")


def normalize_source(text: str) -> str:
    """The text every stage reads: a leading UTF-8 byte-order mark dropped, CRLF and lone CR turned into LF,
    so CR, CRLF and LF files (with or without a BOM) mean the same; "\n" is then the only line break."""
    if text.startswith("\ufeff"):
        text = text[1:]
    if "\r" in text:
        text = text.replace("\r\n", "\n").replace("\r", "\n")
    return text


def _position(text: str, at: int) -> Span:
    line = text.count("\n", 0, at) + 1
    return Span(line, at - (text.rfind("\n", 0, at) + 1) + 1)


def _collect_comments(text: str) -> list[Comment]:
    """Comments straight from the text (the grammar ignores them); a '#' inside nothing else is a comment,
    since no token of the language contains one."""
    comments = []
    for number, row in enumerate(text.split("\n"), start=1):
        idx = row.find("#")
        if idx >= 0:
            comments.append(Comment(number, idx + 1, row[idx:].rstrip(), row[:idx].strip() == ""))
    return comments


def parse(text: str, filename: str = "<string>") -> ParseResult:
    """Parse `.reflex` source.  Returns the tree (None on a syntax error) and the diagnostics."""
    text = normalize_source(text)
    comments = _collect_comments(text)
    if "\x00" in text:
        return ParseResult(None, comments, [make("E100", filename, _position(text, text.index("\x00")),
                                                 "the file contains NUL bytes", "a .reflex file is plain UTF-8 text")])
    separator = _SEPARATOR_RE.search(text)
    if separator:
        return ParseResult(None, comments, [make(
            "E101", filename, _position(text, separator.start()),
            f"{LINE_SEPARATORS[separator.group()]} is not allowed in a .reflex file (not even in a comment)",
            "end lines with a newline; use spaces inside a line")])
    try:
        tree = _parser().parse(text)
    except UnexpectedInput as exc:
        return ParseResult(None, comments, [syntax_diagnostic(exc, text, filename)])
    except LarkError as exc:  # anything else lark raises is still the input's fault, not a crash
        return ParseResult(None, comments, [make("E102", filename, None, f"cannot parse the file: {exc}")])
    return ParseResult(tree, comments, [])


def _slip(exc: UnexpectedInput, text: str) -> tuple[str, str, str] | None:
    """Recognise the common slips and name them (code, message, hint)."""
    if isinstance(exc, UnexpectedToken):
        tok = exc.token
        expected = set(exc.expected)
        prev = exc.token_history[-1] if exc.token_history else None
        if "NUMBER" in expected and tok.type == "NAME" and tok.lower() in {"inf", "nan", "infinity"}:
            return ("E107", f"`{tok}` is not a finite number", "bounds and values must be finite numbers")
        if tok.type == "NAME" and "ARROW" in expected and prev is not None and prev.type == "NAME":
            return ("E104", f"`{tok}` after the target `{prev}`: a source muscle needs the arrow",
                    f"write `{prev} <- {tok}` for feedback from {tok} onto {prev}")
        if "RSQB" in expected and "COMMA" not in expected:
            return ("E105", "the bounds are not closed", "write bounds as `in [lo, hi]`")
        if expected & {"NUMBER", "CONST"} and prev is not None and prev.type.startswith("KW_"):
            return ("E106", f"`{prev}` needs a value here, found {_describe(tok)}",
                    f"write a number after `{prev}`, e.g. `{prev} 0.5` or `{prev} 0.5 in [0, 1]`")
    return None


def _describe(tok: Token) -> str:
    if tok.type == "$END":
        return "the end of the file"
    return f"`{tok}`"


def syntax_diagnostic(exc: UnexpectedInput, text: str, filename: str) -> Diagnostic:
    line = getattr(exc, "line", None)
    col = getattr(exc, "column", None)
    if not isinstance(line, int) or line < 1:
        line = max(1, text.count("\n") + 1)
        col = 1
    span = Span(line, col if isinstance(col, int) and col > 0 else 1)
    if isinstance(exc, UnexpectedToken) and exc.token.type == "$END" or isinstance(exc, UnexpectedEOF):
        expected = _expected(getattr(exc, "expected", ()) or ())
        rows = text.split("\n")
        while len(rows) > 1 and rows[-1] == "":
            rows.pop()
        span = Span(len(rows), len(rows[-1]) + 1)
        return make("E103", filename, span, "the file ends in the middle of a statement",
                    f"expected {expected}" if expected else None)
    slip = _slip(exc, text)
    if slip:
        code, message, hint = slip
        end = span.col + len(str(exc.token)) if isinstance(exc, UnexpectedToken) else None
        return make(code, filename, Span(span.line, span.col, span.line, end), message, hint)
    if isinstance(exc, UnexpectedCharacters):
        char = text[exc.pos_in_stream] if 0 <= exc.pos_in_stream < len(text) else "?"
        allowed = _expected(exc.allowed or ())
        hint = f"expected {allowed}" if allowed else None
        if not char.isprintable():
            shown = repr(char)
        else:
            shown = f"`{char}`"
        return make("E101", filename, span, f"unexpected character {shown}", hint)
    assert isinstance(exc, UnexpectedToken)
    tok = exc.token
    expected = _expected(exc.expected)
    end = span.col + len(str(tok))
    return make("E102", filename, Span(span.line, span.col, span.line, end), f"unexpected {_describe(tok)}",
                f"expected {expected}" if expected else None)


def token_span(tok: Token) -> Span:
    return Span(tok.line, tok.column, tok.end_line, tok.end_column)


def tree_span(tree: Tree) -> Span | None:
    meta = tree.meta
    if getattr(meta, "empty", True):
        return None
    return Span(meta.line, meta.column, meta.end_line, meta.end_column)
