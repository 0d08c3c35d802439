"""`reflexdsl fmt`: print a topology in the canonical layout, from the model (not from the parse tree).

Guarantees (tested, gdtoolkit-style): the output parses to the same model, formatting is idempotent,
and every comment survives.  Comments attach by line: one on its own line leads the next statement
(or closes the block / file it ends), one after code trails the statement on that line.  Statement
order and paragraph breaks (one blank line) are kept as written.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from reflexdsl.lang.diagnostics import ReflexError
from reflexdsl.lang.frontend.build import build
from reflexdsl.lang.frontend.syntax import Comment, normalize_source, parse
from reflexdsl.lang.model.topology import Duration, Param, Pathway, Topology, Value

INDENT = "  "
MAX_TARGET_WIDTH = 24
MAX_COMMENT_COLUMN = 100


def num(x: float) -> str:
    """Shortest text that reads back as the same float."""
    text = repr(float(x))
    if text.endswith(".0"):
        text = text[:-2]
    return text  # "-0" stays "-0": the structure hash tells -0.0 from 0.0


def value(v: Value) -> str:
    return v.const if v.const is not None else num(v.value)


def param(p: Param) -> str:
    text = value(p.value)
    if p.std is not None:
        text += f" ~ {value(p.std)}"
    if p.lower is not None and p.upper is not None:
        text += f" in [{value(p.lower)}, {value(p.upper)}]"
    return text


def duration(d: Duration) -> str:
    return value(d.value) + (f" {d.unit}" if d.unit else "")


def pathway_head(p: Pathway) -> str:
    return p.target if p.source is None else f"{p.target} <- {p.source}"


def pathway_body(p: Pathway) -> str:
    parts = []
    for term in p.senses:
        args = []
        if term.gain is not None:
            args.append(f"gain {param(term.gain)}")
        if term.rest is not None:
            args.append(f"rest {param(term.rest)}")
        if term.clip is not None:
            args.append("clipped" if term.clip else "signed")
        parts.append(f"{term.sense}({', '.join(args)})")
    if p.pd is not None:
        args = [f"{key} {param(getattr(p.pd, key))}" for key in ("kp", "kd", "ref") if getattr(p.pd, key) is not None]
        parts.append(f"pd({', '.join(args)})")
    if p.const is not None:
        parts.append(f"const({param(p.const)})")
    if p.window is not None:
        args = []
        if p.window.pos_min is not None:
            args.append(f"min {param(p.window.pos_min)}")
        if p.window.pos_max is not None:
            args.append(f"max {param(p.window.pos_max)}")
        parts.append(f"window {p.window.dof}({', '.join(args)})")
    if p.delay is not None:
        parts.append(f"delay {duration(p.delay)}")
    return " ".join(parts)


@dataclass
class _Unit:
    """One printable line of code with its position in the original and its comments."""

    code: str
    first: int  # original lines covered (for comment attachment)
    last: int
    indent: int = 0
    leading: list[Comment] = field(default_factory=list)
    trailing: list[Comment] = field(default_factory=list)
    blank_before: bool = False


def _statement_code(topo: Topology, kind: str, index: int) -> str:
    if kind == "topology":
        return f"topology {topo.name}"
    if kind == "model":
        return f'model "{topo.model}"' if topo.model_is_file else f"model {topo.model}"
    if kind == "muscles":
        return " ".join(["muscles", *topo.muscles.names])
    if kind == "legs":
        return " ".join(["legs", *topo.legs.names] + (["symmetric"] if topo.symmetric else []))
    if kind == "dofs":
        return " ".join(["dofs", *topo.dofs.names])
    if kind == "phases":
        return " ".join(["phases", *topo.phases.names])
    if kind == "group":
        g = topo.groups[index]
        return " ".join([f"group {g.name} =", *g.phases])
    if kind == "gait":
        g = topo.gait[index]
        return f"gait {g.name} = {param(g.value)}"
    if kind == "let":
        c = topo.constants[index]
        return f"let {c.name} = {num(c.value)}" + (f" {c.unit}" if c.unit else "")
    if kind == "clip":
        return "clip " + (" ".join(topo.clip) if topo.clip else "none")
    if kind == "output":
        lo, hi = topo.output
        return f"output in [{value(lo)}, {value(hi)}]"
    if kind == "std":
        text = f"std factor {value(topo.std_factor)}"
        if topo.std_floor is not None:
            text += f" floor {value(topo.std_floor)}"
        return text
    raise ValueError(kind)


def _units(topo: Topology) -> list[_Unit]:
    units: list[_Unit] = []
    group_width = max((len(g.name) for g in topo.groups), default=0)
    for kind, index, span in topo.statements:
        line = span.line if span else 1
        end = span.end_line if span and span.end_line else line
        if kind == "block":
            block = topo.blocks[index]
            units.append(_Unit(f"during {block.group} {{", line, line))
            width = min(MAX_TARGET_WIDTH, max((len(pathway_head(p)) for p in block.pathways), default=0))
            for p in block.pathways:
                head = pathway_head(p)
                body = pathway_body(p)
                code = f"{head:<{width}}  {body}" if body else head
                p_first = p.span.line if p.span else line
                p_last = p.span.end_line if p.span and p.span.end_line else p_first
                units.append(_Unit(code.rstrip(), p_first, p_last, indent=1))
            units.append(_Unit("}", end, end))
        elif kind == "residual":
            r = topo.residual
            head = "residual" + (f" scale {value(r.scale)}" if r.scale is not None else "") + " {"
            units.append(_Unit(head, line, line))
            width = max((len(s.name) for s in r.slots), default=0)
            for s in r.slots:
                s_line = s.span.line if s.span else line
                s_last = s.ref_span.end_line if s.ref_span and s.ref_span.end_line else s_line
                units.append(_Unit(f"{s.name:<{width}} = {s.ref}", s_line, s_last, indent=1))
            units.append(_Unit("}", end, end))
        else:
            code = _statement_code(topo, kind, index)
            if kind == "group":
                g = topo.groups[index]
                code = f"group {g.name:<{group_width}} = " + " ".join(g.phases)
            units.append(_Unit(code.rstrip(), line, end))
    return units


def _attach(units: list[_Unit], comments: list[Comment]) -> list[Comment]:
    """Attach comments to units; returns the comments left for the end of the file."""
    tail: list[Comment] = []
    for c in comments:
        if c.own_line:
            inside = [u for u in units if u.first < c.line <= u.last and u.code not in ("}",)]
            after = [u for u in units if u.first > c.line]
            if inside:  # a comment in the middle of a multi-line statement goes before it
                max(inside, key=lambda u: (u.first, units.index(u))).leading.append(c)
            elif after:
                min(after, key=lambda u: (u.first, units.index(u))).leading.append(c)
            else:
                tail.append(c)
        else:
            covering = [u for u in units if u.first <= c.line <= u.last]
            if covering:
                # the innermost (latest-starting) unit on that line, the last one if several start there
                best = max(covering, key=lambda u: (u.first, units.index(u)))
                best.trailing.append(c)
            else:
                before = [u for u in units if u.last <= c.line]
                (before[-1].trailing if before else tail).append(c)
    return tail


def format_topology(topo: Topology, comments: list[Comment]) -> str:
    units = _units(topo)
    tail = _attach(units, comments)
    source_lines = (topo.source or "").split("\n")  # "\n" is the only line break (syntax.normalize_source)

    def blank(line_no: int) -> bool:
        return 1 <= line_no - 1 <= len(source_lines) and source_lines[line_no - 2].strip() == ""

    lines: list[tuple[str, str | None]] = []  # (code, trailing comment)
    for i, u in enumerate(units):
        first_line = min([u.first] + [c.line for c in u.leading])
        if i > 0 and blank(first_line) and lines and lines[-1][0] != "":
            lines.append(("", None))
        pad = INDENT * u.indent
        for c in u.leading:
            lines.append((pad + c.text, None))
        trailing = "  ".join(c.text for c in u.trailing) or None
        lines.append((pad + u.code, trailing))
    if tail:
        if lines and tail and tail[0].line - 1 >= 1 and blank(tail[0].line):
            lines.append(("", None))
        for c in tail:
            lines.append((c.text, None))
    return _render(lines)


def _render(lines: list[tuple[str, str | None]]) -> str:
    """Align trailing comments within runs of consecutive commented code lines."""
    out: list[str] = []
    i = 0
    while i < len(lines):
        code, comment = lines[i]
        if comment is None:
            out.append(code.rstrip())
            i += 1
            continue
        j = i
        while j < len(lines) and lines[j][1] is not None and lines[j][0] != "":
            j += 1
        column = max(len(c) for c, _ in lines[i:j]) + 2
        for c, com in lines[i:j]:
            if column <= MAX_COMMENT_COLUMN:
                out.append(f"{c:<{column}}{com}")
            else:
                out.append(f"{c}  {com}")
        i = j
    while out and out[-1] == "":
        out.pop()
    return "\n".join(out) + "\n"


def format_text(text: str, filename: str = "<string>") -> str:
    """Format source text; raises ReflexError on a syntax error (fmt never guesses)."""
    text = normalize_source(text)
    result = parse(text, filename)
    if result.tree is None:
        raise ReflexError(result.diagnostics, text)
    topo, diagnostics = build(result.tree, text, filename)
    if any(d.is_error for d in diagnostics):
        raise ReflexError(diagnostics, text)
    return format_topology(topo, result.comments)
