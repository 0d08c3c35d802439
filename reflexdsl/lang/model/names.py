"""Parameter names: one canonical flat name per tunable value, and the aliases that resolve to it.

Canonical  `<group>.<target>[<-<source>].<field>`  e.g. `sw.hamstrings.KL`, `all.tib_ant<-soleus.KF`,
           `st.glut_max<-trunk.KP`, `st.vasti.pos_max`, `gait.stance_load_threshold`
           fields: KL L0 (length), KV V0 (velocity), KF F0 (force), C (const), KP KD P0 (pd), pos_min pos_max
Long       `sw.hamstrings.length.gain`, `st.glut_max<-trunk.pd.kp`, `st.vasti.window.max`, ...
Hyphen     `all.tib_ant-soleus.KF` (same as canonical, `-` instead of `<-`: no shell quoting needed)
SCONE      `S11100.hamstrings.KL`, `S11111.tib_ant-soleus.KF`, `S00011.hamstrings-pelvis_tilt.KP`,
           `S00011.vasti-knee_angle.pos_max`, `S00011.vasti.C0`, `stance_load_threshold`
           (a PD gain's SCONE label names the same parameter, whose value follows the paper's sign: kp = −KP)

With `symmetric`, both legs share one parameter and names carry no side; otherwise target and source
carry the leg suffix: `all.soleus_r.KF`, `all.tib_ant_l<-soleus_l.KF` (SCONE: `S11111.tib_ant_l-soleus_l.KF`).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field

from reflexdsl.lang.diagnostics import Span, did_you_mean
from reflexdsl.lang.model.topology import GAIT_PHASES, SENSE_FIELDS, TRUNK, Param, Pathway, Topology

LONG_FIELD = {"KL": "length.gain", "L0": "length.rest", "KV": "velocity.gain", "V0": "velocity.rest",
              "KF": "force.gain", "F0": "force.rest", "C": "const", "KP": "pd.kp", "KD": "pd.kd", "P0": "pd.ref",
              "pos_min": "window.min", "pos_max": "window.max"}
SCONE_FIELD = {"KL": "KL", "L0": "L0", "KV": "KV", "V0": "V0", "KF": "KF", "F0": "F0", "C": "C0",
               "KP": "KP", "KD": "KV", "P0": "P0"}
SCONE_TRUNK = "pelvis_tilt"


def scone_mask(phases: list[str]) -> str:
    """SCONE's ConditionalController prefix: bits Landing..EarlyStance, left to right (docs/MODEL.md, "Phases and controller masks")."""
    return "S" + "".join("1" if p in phases else "0" for p in reversed(GAIT_PHASES))


def pathway_fields(p: Pathway) -> Iterator[tuple[str, Param]]:
    """(field, literal) for every literal of a resolved pathway, in a fixed order."""
    for term in p.senses:
        gain_f, rest_f = SENSE_FIELDS[term.sense]
        if term.gain is not None:
            yield gain_f, term.gain
        if term.rest is not None:
            yield rest_f, term.rest
    if p.const is not None:
        yield "C", p.const
    if p.pd is not None:
        for key, f in (("kp", "KP"), ("kd", "KD"), ("ref", "P0")):
            value = getattr(p.pd, key)
            if value is not None:
                yield f, value
    if p.window is not None:
        if p.window.pos_min is not None:
            yield "pos_min", p.window.pos_min
        if p.window.pos_max is not None:
            yield "pos_max", p.window.pos_max


def _side(name: str, leg: str | None, symmetric: bool) -> str:
    return name if symmetric or leg is None or name == TRUNK else f"{name}_{leg}"


def field_names(topo: Topology, group: str, p: Pathway, fld: str) -> tuple[str, list[str]]:
    """(canonical, aliases) of one literal of a resolved pathway; aliases are [long, (hyphen), (scone)]."""
    sym = topo.symmetric
    tgt = _side(p.target, p.leg, sym)
    src_name = p.source_name
    has_src = src_name != p.target
    src = _side(src_name, p.leg, sym)
    arrow = f"<-{src}" if has_src else ""
    canonical = f"{group}.{tgt}{arrow}.{fld}"
    aliases = [f"{group}.{tgt}{arrow}.{LONG_FIELD[fld]}"]
    if has_src:
        aliases.append(f"{group}.{tgt}-{src}.{fld}")
    g = topo.group(group)
    if g is not None:
        mask = scone_mask(g.phases)
        if fld in ("pos_min", "pos_max"):
            assert p.window is not None
            aliases.append(f"{mask}.{tgt}-{_side(p.window.dof, p.leg, sym)}.{fld}")
        else:
            scone_src = SCONE_TRUNK if src_name == TRUNK else src
            aliases.append(f"{mask}.{tgt}{'-' + scone_src if has_src else ''}.{SCONE_FIELD[fld]}")
    return canonical, aliases


@dataclass
class ParamSpec:
    name: str
    aliases: tuple[str, ...]
    value: float
    std: float
    lower: float
    upper: float
    group: str | None = None
    target: str | None = None
    source: str | None = None
    field: str = ""
    span: Span | None = None

    scone: str | None = None

    @property
    def readable(self) -> str:
        """The long form (`sw.hamstrings.length.gain`)."""
        return self.aliases[0] if self.aliases else self.name


@dataclass
class ParameterTable:
    specs: list[ParamSpec] = field(default_factory=list)
    index: dict[str, int] = field(default_factory=dict)
    alias: dict[str, str | None] = field(default_factory=dict)  # None: ambiguous

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.specs)

    def add(self, spec: ParamSpec) -> None:
        if spec.name in self.index:
            return
        self.index[spec.name] = len(self.specs)
        self.specs.append(spec)
        for a in spec.aliases:
            if a in self.alias and self.alias[a] != spec.name:
                self.alias[a] = None
            else:
                self.alias[a] = spec.name

    def canonical(self, name: str) -> str | None:
        name = name.strip()
        if name in self.index:
            return name
        return self.alias.get(name)

    def lookup(self, name: str) -> ParamSpec | None:
        c = self.canonical(name)
        return None if c is None else self.specs[self.index[c]]

    def is_ambiguous(self, name: str) -> bool:
        return name in self.alias and self.alias[name] is None

    def suggest(self, name: str) -> str | None:
        return did_you_mean(name, list(self.index) + [a for a, v in self.alias.items() if v is not None])

    def resolve(self, name: str) -> int:
        """Index of a parameter given any accepted spelling; KeyError with a hint otherwise."""
        c = self.canonical(name)
        if c is None:
            if self.is_ambiguous(name):
                raise KeyError(f"`{name}` is ambiguous: two groups have the same phases; use the canonical name")
            hint = self.suggest(name)
            raise KeyError(f"no parameter `{name}`" + (f"; {hint}" if hint else ""))
        return self.index[c]


def literal_table(topo: Topology) -> Iterator[tuple[str, list[str], Param, str | None, Pathway | None, str]]:
    """(canonical, aliases, literal, group, pathway, field) for every literal of a resolved topology,
    tunable or fixed, pathway literals in file order then gait settings."""
    for g in topo.gait:
        yield f"gait.{g.name}", [f"gait.{g.name}", g.name], g.value, None, None, g.name
    for block, p in topo.pathways():
        for fld, lit in pathway_fields(p):
            canonical, aliases = field_names(topo, block.group, p, fld)
            yield canonical, aliases, lit, block.group, p, fld


def parameter_table(topo: Topology) -> ParameterTable:
    """The tunable parameters of a resolved topology (see passes.pipeline.resolve), in vector order."""
    table = ParameterTable()
    for canonical, aliases, lit, group, p, fld in literal_table(topo):
        if not lit.tunable:
            continue
        std = lit.std.value if lit.std is not None and lit.std.value is not None else 0.0
        table.add(ParamSpec(name=canonical, aliases=tuple(a for a in aliases if a != canonical),
                            value=float(lit.value.value), std=float(std), lower=float(lit.lower.value),
                            upper=float(lit.upper.value), group=group,
                            target=None if p is None else p.target,
                            source=None if p is None else p.source_name, field=fld, span=lit.span,
                            scone=aliases[-1] if group is not None else canonical.removeprefix("gait.")))
    return table
