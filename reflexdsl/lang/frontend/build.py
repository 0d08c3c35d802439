"""Parse tree → `Topology`.  Records what was written, with positions; judging it is the checks' job,
except for what the tree shape cannot hold (an argument given twice, a declaration given twice)."""

from __future__ import annotations

import math

from lark import Token, Tree

from reflexdsl.lang.diagnostics import Diagnostic, Span, make
from reflexdsl.lang.frontend.syntax import token_span, tree_span
from reflexdsl.lang.model.topology import (
    Block,
    Constant,
    Declared,
    Duration,
    GaitSetting,
    Group,
    Param,
    Pathway,
    PDTerm,
    Residual,
    SenseTerm,
    Slot,
    Topology,
    Value,
    Window,
)

SINGLE_DECLS = ("topology", "model", "muscles", "legs", "dofs", "phases", "clip", "output", "std", "residual")


class _Builder:
    def __init__(self, filename: str):
        self.file = filename
        self.diagnostics: list[Diagnostic] = []

    def error(self, code: str, span: Span | None, message: str, hint: str | None = None) -> None:
        self.diagnostics.append(make(code, self.file, span, message, hint))

    # ---- leaves ------------------------------------------------------------------------------------
    def value(self, node) -> Value:
        if isinstance(node, Token):  # CONST
            return Value(const=str(node), span=token_span(node))
        tok = node.children[0]
        number = float(tok)
        if not math.isfinite(number):
            self.error("E107", token_span(tok), f"`{tok}` is not a finite number",
                       "values, bounds and delays must be finite numbers")
            number = 0.0
        return Value(value=number, span=token_span(tok))

    def param(self, tree: Tree) -> Param:
        value, _tilde, std, _in, _l, lower, _c, upper, _r = tree.children
        return Param(value=self.value(value), std=None if std is None else self.value(std),
                     lower=None if lower is None else self.value(lower),
                     upper=None if upper is None else self.value(upper), span=tree_span(tree))

    def declared(self, tokens) -> Declared:
        names = [t for t in tokens if isinstance(t, Token) and t.type == "NAME"]
        return Declared(names=[str(t) for t in names], spans=[token_span(t) for t in names])

    # ---- statements --------------------------------------------------------------------------------
    def build(self, tree: Tree, source: str) -> Topology:
        topo = Topology(file=self.file, source=source)
        for stmt in tree.children:
            kind = stmt.data.removesuffix("_decl") if stmt.data != "block" else "block"
            span = tree_span(stmt)
            if kind in SINGLE_DECLS:
                if kind in topo.decl_spans:
                    first = topo.decl_spans[kind]
                    self.error("E211", span, f"`{kind}` is declared twice (first at line {first.line})",
                               "keep one declaration")
                    continue
                topo.decl_spans[kind] = span
            index = {"group": len(topo.groups), "gait": len(topo.gait), "let": len(topo.constants),
                     "block": len(topo.blocks)}.get(kind, 0)
            topo.statements.append((kind, index, span))
            getattr(self, f"_{kind}")(stmt, topo)
        return topo

    def _topology(self, stmt: Tree, topo: Topology) -> None:
        topo.name = str(stmt.children[1])

    def _model(self, stmt: Tree, topo: Topology) -> None:
        token = stmt.children[1]
        topo.model_is_file = token.type == "BODY_FILE"
        topo.model = str(token)[1:-1] if topo.model_is_file else str(token)

    def _muscles(self, stmt: Tree, topo: Topology) -> None:
        topo.muscles = self.declared(stmt.children[1:])
        topo.muscles.span = tree_span(stmt)

    def _legs(self, stmt: Tree, topo: Topology) -> None:
        topo.legs = self.declared(stmt.children[1:])
        topo.legs.span = tree_span(stmt)
        topo.symmetric = stmt.children[-1] is not None

    def _dofs(self, stmt: Tree, topo: Topology) -> None:
        topo.dofs = self.declared(stmt.children[1:])
        topo.dofs.span = tree_span(stmt)

    def _phases(self, stmt: Tree, topo: Topology) -> None:
        topo.phases = self.declared(stmt.children[1:])
        topo.phases.span = tree_span(stmt)

    def _group(self, stmt: Tree, topo: Topology) -> None:
        name_tok = stmt.children[1]
        phases = [t for t in stmt.children[3:] if isinstance(t, Token)]
        topo.groups.append(Group(name=str(name_tok), phases=[str(p) for p in phases],
                                 phase_spans=[token_span(p) for p in phases], span=token_span(name_tok)))

    def _gait(self, stmt: Tree, topo: Topology) -> None:
        name_tok = stmt.children[1]
        topo.gait.append(GaitSetting(name=str(name_tok), value=self.param(stmt.children[3]),
                                     span=token_span(name_tok)))

    def _let(self, stmt: Tree, topo: Topology) -> None:
        _kw, name_tok, _eq, number, unit = stmt.children
        value = self.value(number)
        topo.constants.append(Constant(name=str(name_tok), value=value.value or 0.0,
                                       unit=None if unit is None else str(unit.children[0]),
                                       span=token_span(name_tok)))

    def _clip(self, stmt: Tree, topo: Topology) -> None:
        items = [str(item.children[0].children[0]) if isinstance(item.children[0], Tree) else str(item.children[0])
                 for item in stmt.children[1:]]
        if "none" in items and len(items) > 1:
            self.error("E305", tree_span(stmt), "`clip none` cannot be combined with term names",
                       "write `clip none`, or list the clipped terms, e.g. `clip length velocity`")
        seen: set[str] = set()
        for item in items:
            if item in seen:
                self.error("E305", tree_span(stmt), f"`{item}` is listed twice in `clip`", "list each term once")
            seen.add(item)
        topo.clip = [i for i in dict.fromkeys(items) if i != "none"]

    def _output(self, stmt: Tree, topo: Topology) -> None:
        lo, hi = stmt.children[3], stmt.children[5]
        topo.output = (self.value(lo), self.value(hi))

    def _std(self, stmt: Tree, topo: Topology) -> None:
        topo.std_factor = self.value(stmt.children[2])
        if stmt.children[4] is not None:
            topo.std_floor = self.value(stmt.children[4])

    def _block(self, stmt: Tree, topo: Topology) -> None:
        name_tok = stmt.children[1]
        block = Block(group=str(name_tok), group_span=token_span(name_tok), span=tree_span(stmt))
        for child in stmt.children[3:-1]:
            block.pathways.append(self.pathway(child))
        topo.blocks.append(block)

    def pathway(self, tree: Tree) -> Pathway:
        target, _arrow, source, *rest = tree.children
        p = Pathway(target=str(target), source=None if source is None else str(source), span=tree_span(tree),
                    target_span=token_span(target), source_span=None if source is None else token_span(source))
        for child in rest:
            if child is None:
                continue
            if child.data == "sense_term":
                p.senses.append(self.sense_term(child))
            elif child.data == "pd_term":
                if p.pd is not None:
                    self.error("E305", tree_span(child), "`pd(...)` is given twice in one pathway",
                               "merge the two into one `pd(kp ..., kd ..., ref ...)`")
                    continue
                p.pd = self.pd_term(child)
            elif child.data == "const_term":
                if p.const is not None:
                    self.error("E305", tree_span(child), "`const(...)` is given twice in one pathway",
                               "a pathway has one constant; add the two values")
                    continue
                p.const = self.param(child.children[2])
            elif child.data == "window_term":
                if p.window is not None:
                    self.error("E305", tree_span(child), "`window` is given twice in one pathway",
                               "a pathway has at most one window")
                    continue
                p.window = self.window_term(child)
            elif child.data == "delay":
                _kw, value, unit = child.children
                p.delay = Duration(value=self.value(value), unit=None if unit is None else str(unit.children[0]),
                                   span=tree_span(child))
        return p

    def _args(self, tree: Tree, kind: str):
        """(key, param, span) for `key param` arguments; reports a key given twice."""
        seen: dict[str, Span | None] = {}
        for arg in tree.children:
            if not isinstance(arg, Tree) or arg.data not in ("sense_value", "sense_flag", "pd_arg", "window_arg"):
                continue
            key_tree = arg.children[0]
            key = str(key_tree.children[0])
            span = tree_span(arg)
            if arg.data == "sense_flag":
                key_slot = "clip"
            else:
                key_slot = key
            if key_slot in seen:
                self.error("E305", span, f"`{key}` is given twice in `{kind}(...)`", "give each argument once")
                continue
            seen[key_slot] = span
            yield key, (None if arg.data == "sense_flag" else self.param(arg.children[1])), span

    def sense_term(self, tree: Tree) -> SenseTerm:
        sense = str(tree.children[0].children[0])
        term = SenseTerm(sense=sense, span=tree_span(tree))
        for key, param, _span in self._args(tree, sense):
            if key == "gain":
                term.gain = param
            elif key == "rest":
                term.rest = param
            else:
                term.clip = key == "clipped"
        return term

    def pd_term(self, tree: Tree) -> PDTerm:
        term = PDTerm(span=tree_span(tree))
        for key, param, _span in self._args(tree, "pd"):
            setattr(term, key, param)
        return term

    def window_term(self, tree: Tree) -> Window:
        dof = tree.children[1]
        window = Window(dof=str(dof), dof_span=token_span(dof), span=tree_span(tree))
        for key, param, _span in self._args(tree, "window"):
            setattr(window, "pos_min" if key == "min" else "pos_max", param)
        return window

    def _residual(self, stmt: Tree, topo: Topology) -> None:
        _kw, _scale_kw, scale, _lb, *slots, _rb = stmt.children
        residual = Residual(scale=None if scale is None else self.value(scale), span=tree_span(stmt))
        for slot in slots:
            name, _eq, ref = slot.children
            residual.slots.append(Slot(name=str(name), ref=str(ref), span=token_span(name), ref_span=token_span(ref)))
        topo.residual = residual


def build(tree: Tree, source: str, filename: str) -> tuple[Topology, list[Diagnostic]]:
    builder = _Builder(filename)
    topo = builder.build(tree, source)
    return topo, builder.diagnostics
