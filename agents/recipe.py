"""Training recipes as files: the `config.json` every run records (env, hyperparameters, options) read back and
checked, so that `reflexdsl train --config FILE` repeats a run and a run is a file plus a seed.

A recipe may give any part of a recorded config: each section and each field is optional (what is left out
keeps the trainer's default for the mode), but every key must be a field of EnvSpec, MPOConfig, DEPConfig or
RunOptions with a value of that field's type. "versions" (recorded for the reader) is accepted and ignored.
"""

from __future__ import annotations

import dataclasses
import difflib
import json
import math
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from reflexdsl.errors import UserError
from reflexdsl.fileio import MiB, read_input
from reflexdsl.limits import shown

from .config import DEVICES, MODES, RETIRED_MPO_OPTIONS, SCHEDULES, VECTORIZATIONS, DEPConfig, MPOConfig
from .environments import EnvSpec

MAX_RECIPE_BYTES = 1 * MiB  # a run's config.json is ~3 KB
SECTIONS = ("env", "hyperparameters", "options", "versions")


@dataclass
class Recipe:
    """The fields a recipe file gives, checked; a field it leaves out is absent."""

    env: dict[str, Any] = field(default_factory=dict)
    hyperparameters: dict[str, dict[str, Any]] = field(default_factory=dict)  # {"mpo": {...}, "dep": {...}}
    options: dict[str, Any] = field(default_factory=dict)


def read_recipe(path: str | Path) -> Recipe:
    """The recipe in `path`. ValueError naming the file and the first problem: missing, not JSON, an unknown
    key, a value of the wrong type."""
    from .trainer import RunOptions  # (torch loads here: a recipe is read only to train)

    path = Path(path)
    if not path.exists():
        raise ValueError(f"{path}: no such training config")
    try:  # a FIFO or a device (/dev/zero) is refused unread
        data = json.loads(read_input(path, "training config", MAX_RECIPE_BYTES).decode("utf-8"))
    except UserError as exc:
        raise ValueError(exc.message.removeprefix("training config ")) from None
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path}: cannot be read ({exc})") from None
    except ValueError as exc:  # JSONDecodeError, and Python's limit on an integer's digits
        raise ValueError(f"{path}: not JSON: {str(exc)[:300]}") from None
    except RecursionError:
        raise ValueError(f"{path}: nested too deeply to be a training config") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path}: a training config is a JSON object with sections {', '.join(SECTIONS)}")
    _known(data, SECTIONS, "", path)
    hparams = _section(data, "hyperparameters", path)
    _known(hparams, ("mpo", "dep"), "hyperparameters.", path)
    mpo = dict(_section(hparams, "mpo", path, "hyperparameters."))
    for name, off in RETIRED_MPO_OPTIONS.items():  # recorded by older runs, the shipped policy among them
        if name in mpo and mpo.pop(name) != off:
            raise ValueError(f"{path}: hyperparameters.mpo.{name} is an option this version no longer has "
                             "(git tag options-before-cleanup does)")
    recipe = Recipe(env=_fields(_section(data, "env", path), EnvSpec, "env.", path),
                    options=_fields(_section(data, "options", path), RunOptions, "options.", path))
    recipe.hyperparameters = {
        "mpo": _fields(mpo, MPOConfig, "hyperparameters.mpo.", path),
        "dep": _fields(_section(hparams, "dep", path, "hyperparameters."), DEPConfig, "hyperparameters.dep.", path)}
    for where, values, choices in (("env.mode", recipe.env, MODES),
                                   ("options.vectorization", recipe.options, VECTORIZATIONS),
                                   ("options.schedule", recipe.options, SCHEDULES),
                                   ("options.device", recipe.options, DEVICES)):
        name = where.split(".")[1]
        if name in values and values[name] not in choices:
            raise ValueError(f"{path}: {where} must be one of {', '.join(choices)}, got {values[name]!r}")
    return recipe


def _section(data: dict, name: str, path: Path, prefix: str = "") -> dict:
    value = data.get(name, {})
    if not isinstance(value, dict):
        raise ValueError(f"{path}: {prefix}{name} must be a JSON object, got {_shown(value)}")
    return value


def _known(data: dict, names, prefix: str, path: Path) -> None:
    for key in data:
        if key not in names:
            close = difflib.get_close_matches(str(key), names, n=1)
            known = f"did you mean {prefix}{close[0]}?" if close else f"known: {', '.join(names)}"
            raise ValueError(f"{path}: unknown key {prefix}{key} ({known})")


def _fields(values: dict, cls, prefix: str, path: Path) -> dict[str, Any]:
    """`values` checked against the fields of the dataclass `cls`: known names, values of the field's type."""
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    _known(values, names, prefix, path)
    return {name: _typed(value, hints[name], f"{path}: {prefix}{name}") for name, value in values.items()}


def _typed(value: Any, hint: Any, where: str) -> Any:
    """`value` as the type `hint` (JSON gives lists for tuples, ints for floats); ValueError if it is not one.
    Covers the annotations the config dataclasses use."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if hint is Any:
        return value
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        (hint,) = [a for a in args if a is not type(None)]
        return _typed(value, hint, where)
    ok = {bool: isinstance(value, bool), str: isinstance(value, str),
          int: (isinstance(value, int) and not isinstance(value, bool))
          or (isinstance(value, float) and value.is_integer()),  # 2e5 is a JSON float
          float: isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)}
    if hint in ok:
        if not ok[hint]:
            raise ValueError(f"{where} must be {_NAMES[hint]}, got {_shown(value)}")
        return float(value) if hint is float else int(value) if hint is int else value
    if origin is tuple:
        if not isinstance(value, list | tuple):
            raise ValueError(f"{where} must be a list, got {_shown(value)}")
        return tuple(_typed(item, args[0], f"{where}[{i}]") for i, item in enumerate(value))
    if origin is dict:
        if not isinstance(value, dict):
            raise ValueError(f"{where} must be a JSON object, got {_shown(value)}")
        return value
    raise TypeError(f"{where}: no check for the annotation {hint!r}")  # a new field type: extend _typed


_NAMES = {bool: "true or false", str: "a string", int: "a whole number", float: "a number"}


def _shown(value: Any) -> str:
    return shown(value, most=60, head=40)
