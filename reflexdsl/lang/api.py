"""The front door: `load`, `loads`, `compile` (re-exported as `reflexdsl.load` ...)."""

from __future__ import annotations

import math
import numbers
import os
import stat
from pathlib import Path

from reflexdsl.lang.backend.kernel import Kernel
from reflexdsl.lang.backend.lower import lower
from reflexdsl.lang.checks.registry import check_slots, run_checks
from reflexdsl.lang.diagnostics import Diagnostic, ReflexError, make
from reflexdsl.lang.frontend.build import build
from reflexdsl.lang.frontend.syntax import normalize_source, parse
from reflexdsl.lang.model.bodies import model_file
from reflexdsl.lang.model.fingerprint import structure_hash as _structure_hash
from reflexdsl.lang.model.topology import Topology
from reflexdsl.lang.passes.pipeline import resolve
from reflexdsl.limits import MAX_KERNEL_ENVS
from reflexdsl.limits import number as check_number

MAX_SOURCE_BYTES = 1 << 20  # a larger .reflex file is refused (E100) before it is read (1 MiB: ~30 000 pathways, ~15 s)


def read_source(path: str | os.PathLike) -> str:
    """The text of a `.reflex` file; unreadable files become a ReflexError (E100), not a traceback."""
    p = Path(path)
    try:
        mode = p.stat().st_mode  # stat, not open: opening a FIFO would wait for a writer forever
        if stat.S_ISDIR(mode):
            raise IsADirectoryError
        if not stat.S_ISREG(mode):
            raise ReflexError([make("E100", str(p), None, "not a regular file (a FIFO, socket or device)",
                                    "give the path of a .reflex text file")])
        if p.stat().st_size > MAX_SOURCE_BYTES:
            raise ReflexError([make("E100", str(p), None, f"the file is over {MAX_SOURCE_BYTES >> 20} MiB",
                                    "a .reflex topology is a few kilobytes of text")])
        data = p.read_bytes()
    except FileNotFoundError:
        raise ReflexError([make("E100", str(p), None, "no such file",
                                "check the path; shipped topologies are in topologies/")]) from None
    except IsADirectoryError:
        raise ReflexError([make("E100", str(p), None, "this is a directory, not a .reflex file")]) from None
    except OSError as exc:
        raise ReflexError([make("E100", str(p), None, f"cannot read the file: {exc.strerror or exc}")]) from None
    try:
        return normalize_source(data.decode("utf-8"))
    except UnicodeDecodeError as exc:
        line = data[:exc.start].count(b"\n") + 1
        col = exc.start - (data.rfind(b"\n", 0, exc.start) + 1) + 1
        raise ReflexError([make("E100", str(p), None, f"the file is not UTF-8 text (byte {exc.start} at line {line}, "
                                f"column {col})", "save the file as UTF-8")]) from None


def analyse(text: str, filename: str = "<string>") -> tuple[Topology | None, list[Diagnostic]]:
    """Parse, build and check without raising: (topology or None, every diagnostic)."""
    text = normalize_source(text)
    result = parse(text, filename)
    if result.tree is None:
        return None, result.diagnostics
    topo, diagnostics = build(result.tree, text, filename)
    diagnostics += run_checks(topo)
    if not any(d.is_error for d in diagnostics):
        diagnostics += list(check_slots(resolve(topo)))
    topo.diagnostics = [d for d in diagnostics if not d.is_error]
    return topo, diagnostics


def loads(text: str, filename: str = "<string>") -> Topology:
    """A checked `Topology` from source text; raises ReflexError listing every diagnostic on errors.
    Warnings of a valid file are kept in `topo.diagnostics`. TypeError for text that is not a str."""
    if not isinstance(text, str):
        hint = "decode it first (text.decode('utf-8')), or " if isinstance(text, bytes | bytearray) else ""
        raise TypeError(f"loads takes the .reflex source as a str, not {type(text).__name__}; {hint}"
                        "reflexdsl.load(path) reads a file")
    if not isinstance(filename, str):
        raise TypeError(f"filename must be a str (shown in diagnostics), not {type(filename).__name__}")
    text = normalize_source(text)
    topo, diagnostics = analyse(text, filename)
    if topo is None or any(d.is_error for d in diagnostics):
        raise ReflexError(diagnostics, text)
    return topo


def load(path: str | os.PathLike) -> Topology:
    """The checked `Topology` of a .reflex file (ReflexError E100 for a file that cannot be read)."""
    if not isinstance(path, str | os.PathLike):
        raise TypeError(f"load takes a file path (str or os.PathLike), not {type(path).__name__}; "
                        "reflexdsl.loads(text) reads source text")
    return loads(read_source(path), str(path))


def _topology(topo, function: str) -> None:
    if not isinstance(topo, Topology):
        hint = (f"for a file: reflexdsl.{function}(reflexdsl.load({topo!r}))" if isinstance(topo, str | os.PathLike)
                else "make one with reflexdsl.load(path) or reflexdsl.loads(text)")
        raise TypeError(f"{function} takes a Topology, not {type(topo).__name__}; {hint}")


def compile(topo: Topology, dt: float = 0.005, n_envs: int = 1, residual: list[str] | None = None,  # noqa: A001
            per_env_params: bool = False) -> Kernel:
    """Lower and build a kernel.  `residual` lists parameter names (any accepted spelling) that replace
    the file's residual slots, in action order; bad names raise ReflexError (E501–E505).  `per_env_params`
    gives every env its own parameter vector, each env's excitations bit-identical to a one-env kernel's.
    TypeError or ValueError for arguments of the wrong type or range (`dt` a positive number of seconds, `n_envs`
    a whole number in [1, MAX_KERNEL_ENVS], `residual` a list of names, `per_env_params` a bool)."""
    _topology(topo, "compile")
    if isinstance(dt, bool) or not isinstance(dt, numbers.Real):
        raise TypeError(f"dt must be a number of seconds, not {type(dt).__name__}")
    if isinstance(n_envs, bool) or not isinstance(n_envs, numbers.Integral):
        raise TypeError(f"n_envs must be a whole number, not {n_envs!r}")
    check_number("n_envs", n_envs, 1, MAX_KERNEL_ENVS, whole=True)
    if residual is not None and (isinstance(residual, str) or not isinstance(residual, list | tuple)
                                 or not all(isinstance(r, str) for r in residual)):
        raise TypeError(f"residual must be a list of parameter names, not {residual!r:.80}")
    if not isinstance(per_env_params, bool):
        raise TypeError(f"per_env_params must be True or False, not {per_env_params!r}")
    resolved = resolve(topo)
    if residual is not None:
        residual = [r.strip() for r in residual if r.strip()]
        problems = list(check_slots(resolved, override=residual))
        if problems:
            raise ReflexError(problems)
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a positive number of seconds, not {dt!r}")
    plan = lower(resolved, dt=dt, residual=residual)
    kernel = Kernel(plan, n_envs=n_envs, per_env_params=per_env_params)
    kernel.model = body_reference(topo)
    return kernel


def body_reference(topo: Topology) -> str | None:
    """What the topology's `model` names, as the walker resolves it: a registered name, or a body file's path
    (made relative to the topology's file); None without `model`."""
    if topo.model is None:
        return None
    return str(model_file(topo.file, topo.model)) if topo.model_is_file else topo.model


def structure_hash(topo: Topology) -> str:
    """The topology's structure hash (model/fingerprint.py), the `topology_hash` of plans and parameter files;
    the passes run first when `topo` is not resolved yet."""
    _topology(topo, "structure_hash")
    return _structure_hash(resolve(topo))
