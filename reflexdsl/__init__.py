"""reflexdsl: a declarative reflex-topology language and compiler for muscle-driven walking.

    import reflexdsl
    topo = reflexdsl.load("topologies/h0918_rs2.reflex")      # raises reflexdsl.ReflexError
    kernel = reflexdsl.compile(topo, dt=0.005, n_envs=1)      # residual=[names] overrides the file's slots
    u = kernel.step(sensors, phase, residual=None)             # (n_envs, 18)

The names below are imported on first use, so `import reflexdsl` (and `reflexdsl --help`) stays fast.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

__version__ = "0.1.0"

_EXPORTS = {
    "load": "reflexdsl.lang.api",
    "loads": "reflexdsl.lang.api",
    "compile": "reflexdsl.lang.api",
    "structure_hash": "reflexdsl.lang.api",
    "ReflexError": "reflexdsl.lang.diagnostics",
    "Diagnostic": "reflexdsl.lang.diagnostics",
    "Topology": "reflexdsl.lang.model.topology",
    "Kernel": "reflexdsl.lang.backend.kernel",
    "NonFiniteInput": "reflexdsl.lang.backend.kernel",
    "ReferenceInterpreter": "reflexdsl.lang.backend.interpreter",
    "write_params": "reflexdsl.lang.tools.paramfile",
    "read_params": "reflexdsl.lang.tools.paramfile",
    "ParamFile": "reflexdsl.lang.tools.paramfile",
    "topology_graph": "reflexdsl.lang.tools.graph",
}

__all__ = ["__version__", *_EXPORTS]

if TYPE_CHECKING:  # for type checkers and editors; at run time the names load lazily
    from reflexdsl.lang.api import compile, load, loads, structure_hash  # noqa: A004, F401
    from reflexdsl.lang.backend.interpreter import ReferenceInterpreter  # noqa: F401
    from reflexdsl.lang.backend.kernel import Kernel, NonFiniteInput  # noqa: F401
    from reflexdsl.lang.diagnostics import Diagnostic, ReflexError  # noqa: F401
    from reflexdsl.lang.model.topology import Topology  # noqa: F401
    from reflexdsl.lang.tools.graph import topology_graph  # noqa: F401
    from reflexdsl.lang.tools.paramfile import ParamFile, read_params, write_params  # noqa: F401


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'reflexdsl' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(__all__)
