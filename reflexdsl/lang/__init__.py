"""The `.reflex` language, one folder per stage, in pipeline order:

    text ─frontend─▶ Topology (model) ─checks─▶ diagnostics ─passes─▶ resolved Topology ─backend─▶ Kernel

- frontend/  grammar (reflex.lark), parser (syntax.py), syntax tree → Topology (build.py)
- model/     the Topology (topology.py), parameter names (names.py), the structure hash (fingerprint.py),
             musculoskeletal bodies (bodies.py)
- checks/    one function per rule, each reporting one code, listed in checks/registry.py
- passes/    Topology → Topology, in order (passes/pipeline.py: PASSES, resolve)
- backend/   KernelPlan (plan.py, lower.py), Kernel (kernel.py) with one module per layout (single.py,
             batch.py), the reference interpreter, term activity over a record
- tools/     fmt, scone import, graph, render, emit (compile --emit), paramfile

api.py (load, loads, compile, structure_hash) is the front door; diagnostics.py is shared by every stage.
Which folder may import which is a table in tests/test_layering.py.  The public names are re-exported by
`reflexdsl` itself; docs/LANGUAGE.md is the reference.
"""
