"""The `.reflex` language: text → Topology → checks → transforms → KernelPlan → numpy kernel.

Modules, in pipeline order: reflex.lark (grammar), syntax (parser, syntax diagnostics, comments),
build (tree → Topology), model (pydantic Topology), checks (one function per rule), transforms (PASSES),
names (canonical parameter names and aliases), lower (KernelPlan), codegen (step source), kernel (Kernel),
interpreter (the reference oracle); around them: api (load/loads/compile), diagnostics, paramfile, emit
(compile --emit), graph (networkx), render (Fig. 1(b1)-style drawing), fmt, scone (import-scone), models
(known musculoskeletal models), bench (`reflexdsl bench kernel`).  The public names are re-exported by
`reflexdsl` itself; docs/LANGUAGE.md is the reference.
"""
