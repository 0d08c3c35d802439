"""Parameter files: tuned values for one topology, as JSON.

    {"format": "reflexdsl.params/1", "topology": NAME, "topology_hash": HEX,
     "params": {canonical_name: value, ...}, "extra": {...free-form...}}

`topology_hash` is the structure hash (model/fingerprint.py): it changes with the structure, the parameter names, bounds
and delays, not with nominal values, so tuning a literal in the .reflex file keeps its files valid.
Reading validates everything and raises ReflexError (E701–E705), never returning a silent mismatch.
"""

from __future__ import annotations

import functools
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from reflexdsl.fileio import write_json_atomic
from reflexdsl.lang.backend.kernel import Kernel
from reflexdsl.lang.diagnostics import ReflexError, did_you_mean, make
from reflexdsl.lang.model.fingerprint import structure_hash
from reflexdsl.lang.model.names import ParameterTable, parameter_table
from reflexdsl.lang.model.topology import Topology
from reflexdsl.lang.passes.pipeline import resolve

FORMAT = "reflexdsl.params/1"


@dataclass
class ParamFile:
    path: str
    topology: str
    topology_hash: str
    values: dict[str, float]
    extra: dict[str, Any] = field(default_factory=dict)
    names: tuple[str, ...] = ()  # the topology's parameter order

    def vector(self) -> np.ndarray:
        return np.array([self.values[n] for n in self.names], dtype=float)

    def apply(self, kernel) -> None:
        """Set `kernel.params` from this file (the kernel must be compiled from the same topology)."""
        _check_kernel(kernel, self.names, self.path)
        kernel.params = self.vector()


def _check_kernel(kernel, names: tuple[str, ...], path: str) -> None:
    """E703 unless `kernel` has the parameters `names` (was compiled from the topology of the file at `path`)."""
    if tuple(kernel.param_names) != names:
        raise ReflexError([make("E703", path, None, "the kernel was compiled from another topology than "
                                "this parameter file", "compile the topology the file was written for")])


def _table(topo: Topology) -> ParameterTable:
    return parameter_table(resolve(topo))


def write_params(path: str | os.PathLike, kernel_or_topo, values=None, extra: dict | None = None) -> Path:
    """Write a parameter file atomically.  `kernel_or_topo` is a Kernel (values default to its params)
    or a Topology (values default to its nominal values).  `values` may be a vector in parameter order or
    a mapping {any accepted name: value} over all parameters."""
    if isinstance(kernel_or_topo, Kernel):
        table = kernel_or_topo.plan.table
        topo_name = kernel_or_topo.plan.name
        topo_hash = kernel_or_topo.plan.structure_hash
        default = kernel_or_topo.params
    elif isinstance(kernel_or_topo, Topology):
        table = _table(kernel_or_topo)
        topo_name = kernel_or_topo.name or ""
        topo_hash = structure_hash(resolve(kernel_or_topo))
        default = np.array([s.value for s in table.specs])
    else:
        raise TypeError("write_params needs a Kernel or a Topology")
    names = table.names
    if values is None:
        vector = np.asarray(default, dtype=float)
    elif isinstance(values, dict):
        vector = np.array([s.value for s in table.specs], dtype=float)
        given = set()
        for name, v in values.items():
            i = table.resolve(name)
            vector[i] = float(v)
            given.add(i)
        missing = [names[i] for i in range(len(names)) if i not in given]
        if missing:
            raise KeyError(f"values lacks {len(missing)} parameters, e.g. {missing[0]}")
    else:
        vector = np.asarray(values, dtype=float).reshape(-1)
        if vector.shape != (len(names),):
            raise ValueError(f"values must have {len(names)} entries, not {vector.size}")
    if not np.all(np.isfinite(vector)):
        raise ValueError("parameter values must be finite")
    doc = {"format": FORMAT, "topology": topo_name, "topology_hash": topo_hash,
           "params": {n: float(v) for n, v in zip(names, vector, strict=True)}, "extra": dict(extra or {})}
    return write_json_atomic(path, doc)


MAX_INIT_OFFSET = math.pi  # rad, an initial-pose offset
MAX_PARAMS_BYTES = 16 << 20  # a parameter file is a few kilobytes; a larger one is refused before it is read
MAX_PELVIS_HEIGHT_OFFSET = 0.5  # m


def _finite(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def _extra_problem(extra: dict) -> str | None:
    """What is wrong with the `extra` entries the walker reads (None: nothing); the rest of `extra` is free-form."""
    offsets = extra.get("init_offsets", {})
    if not isinstance(offsets, dict):
        return f"`extra.init_offsets` must be an object of coordinate: radians, not {type(offsets).__name__}"
    for name, v in offsets.items():
        if not _finite(v) or abs(v) > MAX_INIT_OFFSET:
            return f"`extra.init_offsets.{name}` = {v!r} is not a number of radians in [-π, π]"
    height = extra.get("pelvis_height_offset", 0.0)
    if not _finite(height) or abs(height) > MAX_PELVIS_HEIGHT_OFFSET:
        return (f"`extra.pelvis_height_offset` = {height!r} is not a number of metres in "
                f"[-{MAX_PELVIS_HEIGHT_OFFSET:g}, {MAX_PELVIS_HEIGHT_OFFSET:g}]")
    return None


def _fail(where: str, code: str, message: str, hint: str | None = None) -> ReflexError:
    return ReflexError([make(code, where, None, message, hint)])


def _load_doc(path: str | os.PathLike) -> Any:
    """The parsed JSON document of a parameter or family file (E701 for one that cannot be read or parsed)."""
    fail = functools.partial(_fail, str(path))
    try:
        if Path(path).exists() and not Path(path).is_file():  # a FIFO would block the read forever
            raise fail("E701", "not a regular file", "give the path of a .params.json file")
        if Path(path).stat().st_size > MAX_PARAMS_BYTES:  # (a sparse file of gigabytes would fill memory)
            raise fail("E701", f"the file is over {MAX_PARAMS_BYTES >> 20} MiB",
                       "a parameter file is a few kilobytes of JSON")
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise fail("E701", "no such parameter file", "check the path") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise fail("E701", f"cannot read the parameter file: {exc}") from None
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise fail("E701", f"not valid JSON: {exc.msg} at line {exc.lineno} column {exc.colno}",
                   "a parameter file is written by `reflexdsl optimize` or reflexdsl.write_params") from None
    except (ValueError, RecursionError) as exc:  # a 5 000-digit integer, or nesting deeper than Python's stack
        raise fail("E701", f"not a readable JSON document: {str(exc)[:120] or type(exc).__name__}") from None
    return doc


def _params_doc(where: str, doc: Any) -> tuple[dict, dict]:
    """The `params` and `extra` of a parameter file's document, with everything checked that does not depend on
    a topology (E702)."""
    fail = functools.partial(_fail, where)
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        found = doc.get("format") if isinstance(doc, dict) else type(doc).__name__
        raise fail("E702", f"not a reflexdsl parameter file (format {found!r}, expected {FORMAT!r})")
    params = doc.get("params")
    if not isinstance(params, dict):
        raise fail("E702", "the file has no `params` object")
    extra = doc.get("extra", {})
    if not isinstance(extra, dict):
        raise fail("E702", "`extra` must be an object")
    problem = _extra_problem(extra)
    if problem:
        raise fail("E702", problem, "`reflexdsl optimize` writes these; fix or remove the entry")
    return params, extra


def _read_doc(path: str | os.PathLike) -> tuple[dict, dict, dict]:
    """The parsed document of a parameter file, its `params` and its `extra` (E701, E702)."""
    doc = _load_doc(path)
    return (doc, *_params_doc(str(path), doc))


STRUCTURE_HINT = ("the pathways, parameter names, bounds or delays changed since; re-optimize, or restore the "
                  "topology the parameters belong to")


def _check_topology(where: str, doc: dict, topo: Topology, noun: str) -> str:
    """E703 unless the document (a parameter `file` or a `family`) is for `topo`'s name and structure; the
    structure hash."""
    fail = functools.partial(_fail, where)
    want_hash = structure_hash(resolve(topo))
    if doc.get("topology") != topo.name:
        raise fail("E703", f"the {noun} is for topology {doc.get('topology')!r}, not {topo.name!r}",
                   f"pass the topology the {noun} was optimized for")
    if doc.get("topology_hash") != want_hash:
        raise fail("E703", f"the {noun} was written for another structure of {topo.name!r} (topology_hash "
                   f"{str(doc.get('topology_hash'))[:12]}…, this file's topology has {want_hash[:12]}…)",
                   STRUCTURE_HINT)
    return want_hash


def _names_problem(params: dict, table: ParameterTable) -> str | None:
    """What `params` lacks of `table`'s names and has besides them (None: exactly its names)."""
    unknown = [n for n in params if n not in table.index]
    missing = [n for n in table.names if n not in params]
    parts = []
    if unknown:
        hint = did_you_mean(unknown[0], table.names)
        parts.append(f"unknown names: {', '.join(unknown[:5])}" + (f" ({hint})" if hint else ""))
    if missing:
        parts.append(f"missing names: {', '.join(missing[:5])}" + (" …" if len(missing) > 5 else ""))
    return "; ".join(parts) or None


def _checked_value(where: str, spec, v) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise _fail(where, "E705", f"`{spec.name}` = {v!r} is not a finite number")
    if not spec.lower <= v <= spec.upper:
        raise _fail(where, "E705", f"`{spec.name}` = {v:g} lies outside its bounds [{spec.lower:g}, {spec.upper:g}]")
    return float(v)


NAMES_HINT = "parameter files use canonical names (`reflexdsl params TOPOLOGY`)"


def read_params(path: str | os.PathLike, topo: Topology) -> ParamFile:
    """Read and validate a parameter file against `topo`."""
    return _params_file(str(path), _load_doc(path), topo)


def _params_file(where: str, doc: Any, topo: Topology) -> ParamFile:
    """A parameter file's parsed document validated against `topo` (E702–E705)."""
    params, extra = _params_doc(where, doc)
    want_hash = _check_topology(where, doc, topo, "file")
    table = _table(topo)
    problem = _names_problem(params, table)
    if problem:
        raise _fail(where, "E704", problem, NAMES_HINT)
    values = {spec.name: _checked_value(where, spec, params[spec.name]) for spec in table.specs}
    return ParamFile(path=where, topology=str(doc["topology"]), topology_hash=want_hash, values=values,
                     extra=extra, names=table.names)


@dataclass
class Carried:
    """Values carried from a parameter file of another topology (`carry_params`)."""
    values: dict[str, float]  # every parameter of the target topology, in its order
    extra: dict[str, Any]
    source_topology: str
    carried: tuple[str, ...]  # names taken from the file
    from_literals: tuple[str, ...]  # names the file lacks: the target topology's own values
    dropped: tuple[str, ...]  # names of the file the target topology does not have


def carry_params(path: str | os.PathLike, topo: Topology) -> Carried:
    """Carry the values of a parameter file written for another topology (or another structure of this one) into
    `topo`, by canonical name: what both have is taken from the file, what the file lacks keeps `topo`'s literal,
    what `topo` lacks is dropped.  A carried value outside `topo`'s bounds is an error (E705), so the result is
    always a valid parameter file of `topo`.  The walker's entries of `extra` (speed, initial offsets, pelvis
    height) come along; the optimizer's records do not, since they describe another topology's run."""
    where = str(path)
    doc, params, extra = _read_doc(path)
    table = _table(topo)
    spec_of = {spec.name: spec for spec in table.specs}
    carried = tuple(n for n in table.names if n in params)
    if not carried:
        raise _fail(where, "E704", f"no parameter name of the file is one of {topo.name!r}'s",
                    "carry values between topologies that share pathways (`reflexdsl params TOPOLOGY` lists names)")
    values = {n: (_checked_value(where, spec_of[n], params[n]) if n in params else float(spec_of[n].value))
              for n in table.names}
    kept = {k: extra[k] for k in ("speed", "init_offsets", "pelvis_height_offset") if k in extra}
    return Carried(values=values, extra=kept, source_topology=str(doc.get("topology")), carried=carried,
                   from_literals=tuple(n for n in table.names if n not in params),
                   dropped=tuple(n for n in params if n not in spec_of))


# --------------------------------------------------------------------------------------------------------------
# Speed families: one controller for a range of target speeds (docs/OPTIMIZE.md, "Speed families").
#
#     {"format": "reflexdsl.params-family/1", "topology": NAME, "topology_hash": HEX, "interpolation": "linear",
#      "knots": [{"speed": 0.8, "params": {...}, "extra": {"init_offsets": {...}, "pelvis_height_offset": ...}},
#                ...],                                  # ascending speeds, every knot a full parameter set
#      "extra": {...free-form...}}
#
# Between two knots every value (parameters, initial-state offsets, pelvis height) is interpolated linearly in
# the target speed; outside the knots the nearest knot holds (no extrapolation). A per-speed file is a family of
# one knot: its values at every speed. An optional "transition_rate_m_s2" says how fast the parameters may follow
# a changing target (m/s per s; envs/speed.py SpeedFollower): a step of the target becomes a ramp of the
# parameters; "deceleration_rate_m_s2" another rate for a falling target.

FAMILY_FORMAT = "reflexdsl.params-family/1"
MAX_KNOTS = 64


@dataclass
class Knot:
    speed: float | None  # None: a per-speed file that names no speed
    values: np.ndarray  # in the topology's parameter order
    init_offsets: dict[str, float]
    pelvis_height_offset: float

    @classmethod
    def from_extra(cls, speed: float | None, values: np.ndarray, extra: dict) -> Knot:
        """A knot with the walker's entries of a (checked) `extra`: init_offsets and pelvis_height_offset."""
        return cls(speed, values, {n: float(v) for n, v in extra.get("init_offsets", {}).items()},
                   float(extra.get("pelvis_height_offset", 0.0)))


@dataclass
class ParamFamily:
    """Parameters as a function of the target speed: knots, linear in between, held outside."""

    path: str
    topology: str
    topology_hash: str
    names: tuple[str, ...]
    knots: list[Knot]
    extra: dict[str, Any] = field(default_factory=dict)
    transition_rate: float | None = None  # m/s per s: how fast the parameters follow the target (None: at once)
    deceleration_rate: float | None = None  # m/s per s when the target falls (None: transition_rate)

    @property
    def varies(self) -> bool:
        """Whether the parameters depend on the speed (more than one knot)."""
        return len(self.knots) > 1

    @property
    def speeds(self) -> tuple[float, ...]:
        return tuple(k.speed for k in self.knots if k.speed is not None)

    @property
    def speed_range(self) -> tuple[float, float] | None:
        """(lowest, highest) knot speed of a family of several knots; None for one of one speed."""
        return (self.knots[0].speed, self.knots[-1].speed) if self.varies else None

    def _bracket(self, speed: float) -> tuple[int, int, float]:
        knots = self.knots
        if not self.varies or speed <= knots[0].speed:
            return 0, 0, 0.0
        if speed >= knots[-1].speed:
            return len(knots) - 1, len(knots) - 1, 0.0
        hi = next(k for k, knot in enumerate(knots) if knot.speed > speed)
        lo = hi - 1
        w = (speed - knots[lo].speed) / (knots[hi].speed - knots[lo].speed)
        return lo, hi, w

    def vector(self, speed: float) -> np.ndarray:
        """The parameter vector at `speed` (a knot's own values, the same array values, at a knot)."""
        lo, hi, w = self._bracket(speed)
        if lo == hi or w == 0.0:
            return self.knots[lo].values.copy()
        a, b = self.knots[lo].values, self.knots[hi].values
        return a + w * (b - a)

    def start(self, speed: float) -> dict[str, Any]:
        """The walker's entries of `extra` at `speed`: init_offsets and pelvis_height_offset (interpolated)."""
        lo, hi, w = self._bracket(speed)
        a, b = self.knots[lo], self.knots[hi]
        if lo == hi or w == 0.0:
            return {"init_offsets": dict(a.init_offsets), "pelvis_height_offset": a.pelvis_height_offset}
        names = sorted(set(a.init_offsets) | set(b.init_offsets))
        offsets = {n: a.init_offsets.get(n, 0.0) + w * (b.init_offsets.get(n, 0.0) - a.init_offsets.get(n, 0.0))
                   for n in names}
        return {"init_offsets": offsets,
                "pelvis_height_offset": a.pelvis_height_offset + w * (b.pelvis_height_offset - a.pelvis_height_offset)}

    def extra_at(self, speed: float) -> dict[str, Any]:
        """The family's `extra` with the walker's entries at `speed` (a per-speed file's: its own values)."""
        out = dict(self.extra)
        out.update(self.start(speed))
        if self.varies:
            out["speed"] = float(speed)
        return out

    def param_file(self, speed: float) -> ParamFile:
        """The family at `speed` as a per-speed ParamFile."""
        vector = self.vector(speed)
        return ParamFile(path=self.path, topology=self.topology, topology_hash=self.topology_hash,
                         values={n: float(v) for n, v in zip(self.names, vector, strict=True)},
                         extra=self.extra_at(speed), names=self.names)

    def apply(self, kernel, speed: float) -> None:
        _check_kernel(kernel, self.names, self.path)
        kernel.params = self.vector(speed)


def read_family(path: str | os.PathLike, topo: Topology) -> ParamFamily:
    """A speed family (FAMILY_FORMAT) or a per-speed file (a family of one knot), validated against `topo`
    (E701–E705; a malformed knot is E702)."""
    where = str(path)
    fail = functools.partial(_fail, where)
    doc = _load_doc(path)
    if not isinstance(doc, dict) or doc.get("format") != FAMILY_FORMAT:
        single = _params_file(where, doc, topo)
        speed = single.extra.get("speed")
        knot = Knot.from_extra(float(speed) if _finite(speed) else None, single.vector(), single.extra)
        return ParamFamily(where, single.topology, single.topology_hash, single.names, [knot], dict(single.extra))
    want_hash = _check_topology(where, doc, topo, "family")
    if doc.get("interpolation", "linear") != "linear":
        raise fail("E702", f"unknown interpolation {doc.get('interpolation')!r}", "the families are \"linear\"")
    extra = doc.get("extra", {})
    if not isinstance(extra, dict):
        raise fail("E702", "`extra` must be an object")
    raw = doc.get("knots")
    if not isinstance(raw, list) or not 1 <= len(raw) <= MAX_KNOTS:
        raise fail("E702", f"`knots` must be a list of 1 to {MAX_KNOTS} knots")
    table = _table(topo)
    knots = []
    for k, item in enumerate(raw):
        if not isinstance(item, dict) or not isinstance(item.get("params"), dict):
            raise fail("E702", f"knot {k + 1} must be an object with `speed` and `params`")
        speed = item.get("speed")
        if not _finite(speed) or not 0 < speed <= 3.0:
            raise fail("E702", f"knot {k + 1}: `speed` = {speed!r} is not a speed in (0, 3] m/s")
        if knots and speed <= knots[-1].speed:
            raise fail("E702", f"knot {k + 1}: speed {speed:g} m/s does not follow {knots[-1].speed:g} m/s",
                       "knots go in ascending speed, one per speed")
        params = item["params"]
        problem = _names_problem(params, table)
        if problem:
            raise fail("E704", f"knot {k + 1} ({speed:g} m/s): {problem}", NAMES_HINT)
        knot_extra = item.get("extra", {})
        problem = _extra_problem(knot_extra) if isinstance(knot_extra, dict) else "`extra` must be an object"
        if problem:
            raise fail("E702", f"knot {k + 1} ({speed:g} m/s): {problem}")
        values = np.array([_checked_value(where, spec, params[spec.name]) for spec in table.specs])
        knots.append(Knot.from_extra(float(speed), values, knot_extra))
    rates = []
    for key in ("transition_rate_m_s2", "deceleration_rate_m_s2"):
        rate = doc.get(key)
        if rate is not None and not (_finite(rate) and 0 < rate <= 100):
            raise fail("E702", f"`{key}` = {rate!r} is not a rate in (0, 100] m/s per s")
        rates.append(None if rate is None else float(rate))
    if rates[1] is not None and rates[0] is None:
        raise fail("E702", "`deceleration_rate_m_s2` needs `transition_rate_m_s2`")
    return ParamFamily(where, str(doc["topology"]), want_hash, table.names, knots, extra, *rates)


def write_family(path: str | os.PathLike, topo: Topology, knots: list[Knot], extra: dict | None = None,
                 transition_rate: float | None = None, deceleration_rate: float | None = None) -> Path:
    """Write a speed family atomically (knots in ascending speed; the rates in m/s per s, or None)."""
    table = _table(topo)
    speeds = [k.speed for k in knots]
    if not knots or any(s is None for s in speeds) or sorted(set(speeds)) != speeds:
        raise ValueError("a family needs knots of distinct speeds in ascending order")
    doc = {"format": FAMILY_FORMAT, "topology": topo.name or "", "topology_hash": structure_hash(resolve(topo)),
           "interpolation": "linear",
           "knots": [{"speed": float(k.speed),
                      "params": {n: float(v) for n, v in zip(table.names, k.values, strict=True)},
                      "extra": {"init_offsets": {c: float(v) for c, v in k.init_offsets.items()},
                                "pelvis_height_offset": float(k.pelvis_height_offset)}} for k in knots],
           "extra": dict(extra or {})}
    if transition_rate is not None:
        doc["transition_rate_m_s2"] = float(transition_rate)
    if deceleration_rate is not None:
        doc["deceleration_rate_m_s2"] = float(deceleration_rate)
    return write_json_atomic(path, doc)
