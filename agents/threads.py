"""How many CPU threads torch uses for the updates, and how idle OpenMP threads wait.

On a 2-core machine shared with env worker processes or other jobs, OpenMP's default of spinning
while waiting for work makes a second torch thread fight the very process it waits for: an MPO
update measured >10x slower with 2 threads than with 1 under load. With OMP_WAIT_POLICY=PASSIVE idle
threads sleep instead, and 2 threads cost at most ~25% under load (docs/PERFORMANCE.md). The policy
is read when torch loads, so this must run before the first `import torch` of the process.
"""

from __future__ import annotations

import os
import sys

DEFAULT_THREADS = 1  # 2 threads only pay on an otherwise idle machine (docs/PERFORMANCE.md)


def setup_torch_threads(threads: int | None = None) -> bool:
    """Set torch's thread count (default DEFAULT_THREADS). Returns False if torch was loaded earlier in
    this process with OpenMP's spinning default, when more than one thread is best avoided."""
    passive = "torch" not in sys.modules or os.environ.get("OMP_WAIT_POLICY", "").upper() == "PASSIVE"
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    import torch

    torch.set_num_threads(threads or DEFAULT_THREADS)
    return passive
