"""The musculoskeletal bodies a topology can name with `model NAME`: their per-leg muscles and DOFs.

The language itself is model-agnostic; naming a model only lets the checks warn about a muscle or DOF
the model does not have, and supplies the default `dofs`. The bodies are the registered body descriptions
(`NAME.body.toml`, reflexdsl/bodyfile.py): the same file the walker builds the body from.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from reflexdsl.bodyfile import read_body_file, registered_bodies
from reflexdsl.errors import UserError
from reflexdsl.resources import DEFAULT_BODY


@dataclass(frozen=True)
class Body:
    name: str
    muscles: tuple[str, ...]
    dofs: tuple[str, ...]
    legs: tuple[str, ...] = ("r", "l")
    labels: tuple[tuple[str, str], ...] = ()  # the diagram's label per muscle stem (bodyfile.Diagram)
    positions: tuple[tuple[str, tuple[float, float]], ...] = ()  # and its place


def _body(path: str | Path) -> Body:
    """The language's view of the body description at `path` (UserError for a file that is not a valid one)."""
    desc = read_body_file(path)
    return Body(name=desc.name, muscles=desc.muscles, dofs=desc.dofs, legs=desc.legs,
                labels=tuple(desc.diagram.labels.items()),
                positions=tuple((m, tuple(xy)) for m, xy in desc.diagram.positions.items()))


BODIES: dict[str, Body] = {name: _body(path) for name, path in registered_bodies().items()}

DEFAULT_DOFS = BODIES[DEFAULT_BODY].dofs


def model_file(topology_file: str, model: str) -> Path:
    """The path a `model "PATH"` names: relative to the topology's own file (to the working folder for a text)."""
    path = Path(model)
    if path.is_absolute() or topology_file.startswith("<"):
        return path
    return Path(topology_file).parent / path


def body_of(topo) -> Body | None:
    """The body a topology names (`model NAME` or `model "PATH"`), None when it names none or an unknown one;
    a named file that is not a valid body description raises UserError (E207 reports it)."""
    if topo.model is None:
        return None
    if not topo.model_is_file:
        return BODIES.get(topo.model)
    return _body(model_file(topo.file, topo.model))


def known_body(topo) -> Body | None:
    """The body a topology names, None when it names none, an unknown one or a file that is not a valid body
    description (what the checks and the defaults read; E207 reports the problem)."""
    try:
        return body_of(topo)
    except UserError:
        return None


def body_problem(topo) -> str | None:
    """Why `model ...` names no body (None: it names one, or none is named)."""
    if topo.model is None:
        return None
    if not topo.model_is_file:
        return None if topo.model in BODIES else f"unknown model `{topo.model}`"
    try:
        body_of(topo)
    except UserError as exc:
        return exc.message
    return None
