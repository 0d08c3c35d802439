"""How many CPU threads torch uses for the updates, and how idle OpenMP threads wait.

On a 2-core machine shared with env worker processes or other jobs, OpenMP's default of spinning
while waiting for work makes a second torch thread fight the very process it waits for: an MPO
update measured >10x slower with 2 threads than with 1 under load. With OMP_WAIT_POLICY=PASSIVE idle
threads sleep instead, and 2 threads are never much slower than 1 (docs/PERFORMANCE.md). The policy
is read when torch loads, so this must run before the first `import torch` of the process.
"""

from __future__ import annotations

import os
import sys


def setup_torch_threads(threads: int | None = None) -> int:
    """Set torch's thread count and return it. `None` picks 2 (on a machine with 2 or more cores) if
    idle threads will sleep, else 1: torch already loaded by this process with the spinning default."""
    passive = "torch" not in sys.modules or os.environ.get("OMP_WAIT_POLICY", "").upper() == "PASSIVE"
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    import torch

    if threads is None:
        threads = min(2, os.cpu_count() or 1) if passive else 1
    torch.set_num_threads(threads)
    return threads
