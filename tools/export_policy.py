"""Copy a training run's checkpoint without its replay buffer: a small file that `walk --policy`, `evaluate` and
`train --init-from` load like the run (the policy, critic, duals, normalizer and counters are all kept; only the
replay, ~1 KB per step, is dropped, so `train --resume` from the copy refills it).

    python tools/export_policy.py RUN_DIR/best.ckpt OUT.ckpt   # or RUN_DIR: its newest checkpoint

The training campaign (docs/TRAINING.md) commits such copies as it goes; its own checkpoints stay uncommitted.
"""

from __future__ import annotations

import sys
from pathlib import Path

from reflexdsl.agents.checkpoint import list_checkpoints, load_checkpoint, save_checkpoint


def main(argv: list[str]) -> int:
    if len(argv) != 2:
        print(__doc__, file=sys.stderr)
        return 2
    source, out = Path(argv[0]), Path(argv[1])
    if source.is_dir():
        found = list_checkpoints(source)
        if not found:
            print(f"error: {source} has no checkpoint", file=sys.stderr)
            return 1
        source = found[-1][1]
    payload = load_checkpoint(source)
    payload["replay"] = None
    save_checkpoint(out, payload)
    print(f"{source} (step {payload['counters']['steps']}) -> {out}, {out.stat().st_size / 1e6:.1f} MB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
