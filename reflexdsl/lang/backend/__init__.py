"""The back end: resolved `Topology` → `KernelPlan` (plan.py, lower.py) → `Kernel` (kernel.py), whose step
function is generated and exec'd by one module per layout (single.py, batch.py; shared parts in
layout.py).  interpreter.py is the slow reference oracle; activity.py re-evaluates every term over a
recorded run.  Imports the model, the passes and `lang.diagnostics`."""
