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


def _registered() -> dict[str, Body]:
    bodies = {}
    for name, path in registered_bodies().items():
        desc = read_body_file(path)
        bodies[name] = Body(name=desc.name, muscles=desc.muscles, dofs=desc.dofs, legs=desc.legs)
    return bodies


BODIES: dict[str, Body] = _registered()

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
    desc = read_body_file(model_file(topo.file, topo.model))
    return Body(name=desc.name, muscles=desc.muscles, dofs=desc.dofs, legs=desc.legs)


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
