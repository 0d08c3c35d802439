"""The former home of `reflexdsl evaluate RUN_DIR --checkpoints` (docs/TRAINING.md), kept so that the commands recorded
with docs/results/residual_speed1.2/select_checkpoint_*.txt still run; it takes the same options.

    python tools/select_checkpoint.py runs/ft6 --episodes 10 --from-step 40000
"""

from __future__ import annotations

import sys

from reflexdsl.cli import main

if __name__ == "__main__":
    raise SystemExit(main(["evaluate", "--checkpoints", *sys.argv[1:]]))
