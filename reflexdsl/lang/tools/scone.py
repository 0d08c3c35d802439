"""`reflexdsl import-scone`: a SCONE GaitStateController (ZML) → `.reflex` text.

Reads the ZML subset these controllers use: `key = value`, `Key { ... }`, `[ ... ]`, comments (`#`, `//`,
`/* */`), `$name = value` macros and `$name` uses, and SCONE parameter literals:
`v` fixed, `~m<lo,hi>` (std = the file's auto_std_factor·|m|), `m~s<lo,hi>` (std s); brackets `<>`, `[]`
or `()`, matching.  Translated: GaitStateController (thresholds, symmetric, auto_std_factor),
ConditionalController (`states`: exact phase names, not SCONE's substring match), MuscleReflex,
DofReflex on pelvis_tilt (converted to the paper's PD sign: kp = −KP, kd = −KV, bounds negated and
swapped), ConditionalMuscleReflex (its dof window).  Anything else is reported (E802), never dropped.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path

from reflexdsl.lang.diagnostics import Diagnostic, ReflexError, Span, did_you_mean, make
from reflexdsl.lang.model.bodies import BODIES
from reflexdsl.lang.model.topology import GAIT_PHASES, GAIT_SETTINGS
from reflexdsl.lang.tools.fmt import format_text, num

# a parameter literal may use [] brackets (`~0.5[0,1]`), so it is matched before `[` splits tokens
_TOKEN = re.compile(r'"(?:[^"\\]|\\.)*"|[-+0-9.eE]*~[-+0-9.eE]*[<\[(][^\s{}=\[\]<>()]*[>\])]|[{}\[\]=]|[^\s{}\[\]="]+')
_NUM = r"[-+]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][-+]?\d+)?"
_PARAM = re.compile(rf"^(?P<mean>{_NUM})?~(?P<std>{_NUM})?(?:(?P<open>[<\[(])(?P<lo>{_NUM}),(?P<hi>{_NUM})(?P<close>[>\])]))?$")
_CLOSE = {"<": ">", "[": "]", "(": ")"}
GROUP_NAMES = {
    frozenset(GAIT_PHASES): "all",
    frozenset({"EarlyStance", "LateStance"}): "st",
    frozenset({"Liftoff", "Swing", "Landing"}): "sw",
    frozenset({"EarlyStance", "LateStance", "Liftoff"}): "st_lo",
    frozenset({"Liftoff"}): "lo",
    frozenset({"Swing", "Landing"}): "sw_la",
}
ABBREV = {"EarlyStance": "es", "LateStance": "ls", "Liftoff": "lo", "Swing": "swing", "Landing": "la"}


@dataclass
class Node:
    """A ZML value: a scalar string, or a list of (key, Node) children for `{}` / `[]`."""

    line: int
    col: int
    scalar: str | None = None
    children: list[tuple[str, Node]] = field(default_factory=list)

    def get(self, key: str) -> Node | None:
        for k, v in self.children:
            if k == key:
                return v
        return None


class _Parser:
    def __init__(self, text: str, filename: str):
        self.file = filename
        self.tokens: list[tuple[str, int, int]] = []
        self.diagnostics: list[Diagnostic] = []
        self.macros: dict[str, str] = {}
        text = self._strip_comments(text)
        for number, row in enumerate(text.split("\n"), start=1):
            for m in _TOKEN.finditer(row):
                self.tokens.append((m.group(0), number, m.start() + 1))
        self.i = 0

    @staticmethod
    def _strip_comments(text: str) -> str:
        # keep newlines so positions stay right
        text = re.sub(r"/\*.*?\*/", lambda m: "\n" * m.group(0).count("\n"), text, flags=re.S)
        out = []
        for row in text.split("\n"):
            quoted = False
            cut = len(row)
            for j, ch in enumerate(row):
                if ch == '"':
                    quoted = not quoted
                elif not quoted and (ch == "#" or row.startswith("//", j)):
                    cut = j
                    break
            out.append(row[:cut])
        return "\n".join(out)

    def fail(self, line: int, col: int, message: str, hint: str | None = None) -> ReflexError:
        return ReflexError([make("E801", self.file, Span(line, col), message, hint)])

    def peek(self):
        return self.tokens[self.i] if self.i < len(self.tokens) else None

    def next(self):
        tok = self.peek()
        if tok is None:
            last = self.tokens[-1] if self.tokens else ("", 1, 1)
            raise self.fail(last[1], last[2], "the file ends inside a block", "a `}` or `]` is missing")
        self.i += 1
        return tok

    def parse_block(self, closing: str | None, line: int = 1, col: int = 1) -> Node:
        node = Node(line, col)
        index = 0
        while True:
            tok = self.peek()
            if tok is None:
                if closing is None:
                    return node
                raise self.fail(line, col, f"this block is not closed with `{closing}`")
            text, tl, tc = tok
            if text == closing:
                self.i += 1
                return node
            if text in "}]":
                raise self.fail(tl, tc, f"unexpected `{text}`")
            if text.startswith("<<") or text == "#include":
                raise ReflexError([make("E802", self.file, Span(tl, tc), "includes (`<< file >>`) are not imported",
                                        "paste the included file's content in place")])
            self.i += 1
            if closing == "]":  # array element
                if text in "{[":
                    child = self.parse_block("}" if text == "{" else "]", tl, tc)
                else:
                    child = Node(tl, tc, scalar=self._value(text, tl, tc))
                node.children.append((str(index), child))
                index += 1
                continue
            key = text
            nxt = self.peek()
            if nxt is not None and nxt[0] == "=":
                self.i += 1
                vtext, vl, vc = self.next()
                if vtext in "{[":
                    child = self.parse_block("}" if vtext == "{" else "]", vl, vc)
                else:
                    child = Node(vl, vc, scalar=self._value(vtext, vl, vc))
            elif nxt is not None and nxt[0] in "{[":
                self.i += 1
                child = self.parse_block("}" if nxt[0] == "{" else "]", nxt[1], nxt[2])
            else:
                raise self.fail(tl, tc, f"`{key}` has no value", "write `key = value` or `Key { ... }`")
            if key.startswith("$"):
                if child.scalar is None:
                    raise ReflexError([make("E802", self.file, Span(tl, tc), f"macro {key} holds a block",
                                            "only scalar $macros are imported")])
                self.macros[key] = child.scalar
                continue
            node.children.append((key, child))

    def _value(self, text: str, line: int, col: int) -> str:
        if text.startswith('"') and text.endswith('"') and len(text) >= 2:
            text = text[1:-1]
        def sub(m: re.Match) -> str:
            name = m.group(0).replace("{", "").replace("}", "")
            if name not in self.macros:
                raise self.fail(line, col, f"{name} is not defined", "define it before use: `$name = value`")
            return self.macros[name]
        return re.sub(r"\$\{?[A-Za-z_][A-Za-z0-9_]*\}?", sub, text)


@dataclass
class Literal:
    value: float
    std: float | None = None
    lower: float | None = None
    upper: float | None = None

    @property
    def tunable(self) -> bool:
        return self.lower is not None

    def negated(self) -> Literal:
        return Literal(-self.value, self.std, None if self.upper is None else -self.upper,
                       None if self.lower is None else -self.lower)

    def text(self) -> str:
        out = num(self.value)
        if self.std is not None:
            out += f" ~ {num(self.std)}"
        if self.tunable:
            out += f" in [{num(self.lower)}, {num(self.upper)}]"
        return out


class _Importer:
    def __init__(self, filename: str):
        self.file = filename
        self.diagnostics: list[Diagnostic] = []

    def err(self, node: Node, message: str, hint: str | None = None, code: str = "E802") -> None:
        self.diagnostics.append(make(code, self.file, Span(node.line, node.col), message, hint))

    def literal(self, node: Node, key: str) -> Literal | None:
        if node.scalar is None:
            self.err(node, f"`{key}` should be a number or a parameter literal, not a block", code="E801")
            return None
        text = node.scalar.strip()
        m = _PARAM.match(text)
        if m:
            if m.group("open") and _CLOSE[m.group("open")] != m.group("close"):
                self.err(node, f"`{key} = {text}`: the range brackets do not match", "write e.g. `~0.5<0,1>`",
                         code="E801")
                return None
            if m.group("mean") is None:
                # `~v<lo,hi>`: SCONE reads the number after `~` as the mean (std automatic)
                if m.group("std") is None:
                    self.err(node, f"`{key} = {text}` has no value", code="E801")
                    return None
                mean, std_text = float(m.group("std")), None
            else:
                mean, std_text = float(m.group("mean")), m.group("std")
            if m.group("lo") is None:
                self.err(node, f"`{key} = {text}` is optimized without bounds",
                         "reflexdsl needs bounds on every tunable value: write `~m<lo,hi>`")
                return None
            std = float(std_text) if std_text else None
            lo, hi = float(m.group("lo")), float(m.group("hi"))
            if not all(math.isfinite(v) for v in (mean, lo, hi)):
                self.err(node, f"`{key} = {text}` is not finite", code="E801")
                return None
            return Literal(mean, std, lo, hi)
        try:
            value = float(text)
        except ValueError:
            self.err(node, f"`{key} = {text}` is not a number or a parameter literal", code="E801")
            return None
        if not math.isfinite(value):
            self.err(node, f"`{key} = {text}` is not finite", code="E801")
            return None
        return Literal(value)

    def flag(self, node: Node | None) -> bool | None:
        if node is None or node.scalar is None:
            return None
        return node.scalar.strip() not in ("0", "false", "False")

    def translate(self, root: Node, name: str) -> str:
        gsc = _find(root, "GaitStateController")
        if gsc is None:
            raise ReflexError([make("E802", self.file, Span(1, 1), "no GaitStateController in this file",
                                    "import-scone translates a GaitStateController block")])
        if _count(root, "GaitStateController") > 1:  # importing the first would drop the others without a word
            raise ReflexError([make("E802", self.file, Span(1, 1), "more than one GaitStateController in this file",
                                    "import-scone translates one controller; split the file")])
        gait: list[tuple[str, Literal]] = []
        symmetric = True
        std_factor = 0.1
        controllers: list[Node] = []
        for key, child in gsc.children:
            if key in GAIT_SETTINGS:
                lit = self.literal(child, key)
                if lit is not None:
                    gait.append((key, lit))
            elif key == "symmetric":
                symmetric = bool(self.flag(child))
            elif key == "auto_std_factor":
                lit = self.literal(child, key)
                if lit is not None:
                    std_factor = lit.value
            elif key == "leg_load_sensor_delay":
                lit = self.literal(child, key)
                if lit is not None and lit.value != 0:
                    self.err(child, "a non-zero leg_load_sensor_delay is not translated",
                             "the walker's gait state machine reads the current leg load")
            elif key == "ConditionalControllers":
                for k, c in child.children:
                    if k == "ConditionalController":
                        controllers.append(c)
                    else:
                        self.err(c, f"`{k}` inside ConditionalControllers is not translated")
            elif key == "ConditionalController":
                controllers.append(child)
            elif key in ("signature_postfix", "signature_prefix", "name"):
                continue
            else:
                self.err(child, f"GaitStateController setting `{key}` is not translated")
        groups: dict[str, list[str]] = {}
        blocks: dict[str, list[str]] = {}
        muscles: list[str] = []
        for cc in controllers:
            states_node = cc.get("states")
            if states_node is None or states_node.scalar is None:
                self.err(cc, "a ConditionalController without `states`")
                continue
            states = states_node.scalar.split()
            unknown = [s for s in states if s not in GAIT_PHASES]
            if unknown:
                self.err(states_node, f"unknown state `{unknown[0]}` (phase names are matched exactly)",
                         did_you_mean(unknown[0], GAIT_PHASES) or "states: " + " ".join(GAIT_PHASES), code="E801")
                continue
            phases = [p for p in GAIT_PHASES if p in states]
            gname = GROUP_NAMES.get(frozenset(phases), "_".join(ABBREV[p] for p in phases))
            groups.setdefault(gname, phases)
            lines = blocks.setdefault(gname, [])
            for key, child in cc.children:
                if key == "states":
                    continue
                if key == "ReflexController":
                    for rkey, reflex in child.children:
                        line = self.reflex(rkey, reflex, muscles)
                        if line:
                            lines.append(line)
                else:
                    self.err(child, f"`{key}` inside a ConditionalController is not translated")
        if not muscles:
            raise ReflexError(self.diagnostics + [make("E802", self.file, Span(gsc.line, gsc.col),
                                                       "no reflexes to translate")])
        # the first registered body that has every muscle names the model, and its order orders them
        body = next((b for b in BODIES.values() if all(m in b.muscles for m in muscles)), None)
        ordered = [m for m in body.muscles if m in muscles] if body is not None else muscles
        out = [f"# imported from {Path(self.file).name} by `reflexdsl import-scone`",
               f"topology {name}"]
        if body is not None:
            out.append(f"model {body.name}")
        out += ["", "muscles " + " ".join(ordered), "legs r l" + (" symmetric" if symmetric else ""), "",
                "phases " + " ".join(GAIT_PHASES)]
        out += [f"group {g} = " + " ".join(ph) for g, ph in groups.items()]
        out.append("")
        for key, lit in gait:
            out.append(f"gait {key} = {lit.text()}")
        out += ["", "clip velocity  # SCONE's defaults: length and force signed, velocity clipped",
                "output in [0.01, 1]", f"std factor {std_factor:g} floor 0.01", ""]
        for g, lines in blocks.items():
            if not lines:
                continue
            out.append(f"during {g} {{")
            out += [f"  {line}" for line in lines]
            out += ["}", ""]
        return "\n".join(out)

    def reflex(self, kind: str, node: Node, muscles: list[str]) -> str | None:
        if kind not in ("MuscleReflex", "DofReflex", "ConditionalMuscleReflex"):
            self.err(node, f"`{kind}` is not translated", "supported: MuscleReflex, DofReflex, ConditionalMuscleReflex")
            return None
        values: dict[str, Node] = dict(node.children)
        errors_before = len(self.diagnostics)
        target_node = values.get("target")
        if target_node is None or target_node.scalar is None:
            self.err(node, f"{kind} without a target")
            return None
        target = target_node.scalar.strip()
        source = values["source"].scalar.strip() if "source" in values and values["source"].scalar else None
        if target not in muscles:
            muscles.append(target)
        delay_lit = self.literal(values["delay"], "delay") if "delay" in values else Literal(0.0)
        if delay_lit is None:
            return None
        if delay_lit.tunable:
            self.err(values["delay"], "an optimized delay is not translated", "delays are fixed in reflexdsl")
            return None
        delay = f"delay {num(round(delay_lit.value * 1000, 9))} ms"
        used = {"target", "source", "delay"}
        parts: list[str] = []

        def lit(key: str) -> Literal | None:
            used.add(key)
            return self.literal(values[key], key) if key in values else None

        if kind == "DofReflex":
            if source != "pelvis_tilt":
                self.err(values.get("source", node), f"DofReflex on `{source}` is not translated",
                         "reflexdsl's PD terms read the trunk (pelvis_tilt) pitch")
                return None
            kp, kv, p0, c0 = lit("KP"), lit("KV"), lit("P0"), lit("C0")
            v0 = lit("V0")
            if v0 is not None and v0.value != 0:
                self.err(values["V0"], "a non-zero V0 is not translated", "the PD term is kp·(θ − ref) + kd·θ̇")
            for flag in ("allow_neg_P", "allow_neg_V"):
                used.add(flag)
                if flag in values and self.flag(values[flag]) is False:
                    self.err(values[flag], f"`{flag} = 0` is not translated", "PD terms are never clipped")
            args = []
            if kp is not None:
                args.append(f"kp {kp.negated().text()}")
            if kv is not None:
                args.append(f"kd {kv.negated().text()}")
            if p0 is not None:
                args.append(f"ref {p0.text()}")
            parts.append(f"pd({', '.join(args)})")
            if c0 is not None:
                parts.append(f"const({c0.text()})")
            head = f"{target} <- trunk"
        else:
            if source is not None and source not in muscles:
                muscles.append(source)
            for sense, (gain_k, rest_k, flag_k, default_neg) in {
                    "length": ("KL", "L0", "allow_neg_L", True), "velocity": ("KV", "V0", "allow_neg_V", False),
                    "force": ("KF", "F0", "allow_neg_F", True)}.items():
                gain, rest = lit(gain_k), lit(rest_k)
                used.add(flag_k)
                allow_neg = self.flag(values.get(flag_k))
                if gain is None:  # SCONE creates no sensor without a gain: a lone rest value does nothing
                    continue
                args = [f"gain {gain.text()}"]
                if rest is not None:
                    args.append(f"rest {rest.text()}")
                if allow_neg is not None and allow_neg != default_neg:
                    args.append("signed" if allow_neg else "clipped")
                parts.append(f"{sense}({', '.join(args)})")
            c0 = lit("C0")
            if c0 is not None:
                parts.append(f"const({c0.text()})")
            if kind == "ConditionalMuscleReflex":
                dof_node = values.get("dof") or values.get("condition_dof")
                used.update(("dof", "condition_dof"))
                if dof_node is None or dof_node.scalar is None:
                    self.err(node, "ConditionalMuscleReflex without `dof`")
                    return None
                dof = dof_node.scalar.strip()
                lo, hi = lit("pos_min"), lit("pos_max")
                args = []
                if lo is not None:
                    args.append(f"min {lo.text()}")
                if hi is not None:
                    args.append(f"max {hi.text()}")
                parts.append(f"window {dof}({', '.join(args)})")
            head = target if source in (None, target) else f"{target} <- {source}"
        for key, child in node.children:
            if key not in used:
                self.err(child, f"{kind} setting `{key}` is not translated")
        if not parts and len(self.diagnostics) == errors_before:
            self.err(node, f"{kind} on `{target}` has no gains")
            return None
        needs_delay = any(not p.startswith("const(") for p in parts)
        return f"{head} {' '.join(parts)}" + (f" {delay}" if needs_delay else "")


def _find(node: Node, key: str) -> Node | None:
    for k, child in node.children:
        if k == key:
            return child
        found = _find(child, key)
        if found is not None:
            return found
    return None


def _count(node: Node, key: str) -> int:
    return sum((k == key) + _count(child, key) for k, child in node.children)


def import_scone(text: str, filename: str = "<string>", name: str | None = None) -> str:
    """Translate SCONE text into formatted `.reflex` text; raises ReflexError (E801/E802) on problems."""
    parser = _Parser(text, filename)
    root = parser.parse_block(None)
    importer = _Importer(filename)
    topo_name = name or re.sub(r"\W+", "_", Path(filename).stem).strip("_") or "imported"
    if not re.match(r"[A-Za-z_]", topo_name):
        topo_name = "t_" + topo_name
    reflex_text = importer.translate(root, topo_name)
    if importer.diagnostics:
        raise ReflexError(importer.diagnostics, text)
    return format_text(reflex_text, f"<import of {filename}>")
