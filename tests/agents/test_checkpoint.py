"""Checkpoint files: round trip, and every kind of damage detected with a clear message."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from reflexdsl.agents.checkpoint import (
    CheckpointError,
    checkpoint_path,
    list_checkpoints,
    load_checkpoint,
    prune_checkpoints,
    save_checkpoint,
)


def payload():
    return {"weights": {"w": torch.arange(6.0).reshape(2, 3)}, "array": np.array([1.5, -2.0]),
            "counters": {"steps": 1200, "big": 2**100}, "name": "x", "none": None, "flag": True,
            "nested": [1, (2.0, np.float64(3.5))]}


def test_round_trip(tmp_path):
    path = save_checkpoint(tmp_path / "a.ckpt", payload())
    loaded = load_checkpoint(path)
    assert torch.equal(loaded["weights"]["w"], torch.arange(6.0).reshape(2, 3))
    assert isinstance(loaded["array"], np.ndarray) and np.array_equal(loaded["array"], [1.5, -2.0])
    assert loaded["counters"] == {"steps": 1200, "big": 2**100}
    assert (loaded["name"], loaded["none"], loaded["flag"], loaded["nested"]) == ("x", None, True, [1, [2.0, 3.5]])
    assert not list(tmp_path.glob(".*.tmp"))  # the atomic write left no temporary file


@pytest.mark.parametrize("damage, message", [
    (lambda raw: raw[:-10], "corrupt"),  # truncated (a kill during a non-atomic copy)
    (lambda raw: raw[:-100] + bytes([raw[-100] ^ 1]) + raw[-99:], "corrupt"),  # one flipped bit
    (lambda raw: b"PK\x03\x04" + raw[4:], "not a reflexdsl checkpoint"),  # some other file
    (lambda raw: raw[:30], "damaged checkpoint header"),
])
def test_damage_is_detected(tmp_path, damage, message):
    path = save_checkpoint(tmp_path / "a.ckpt", payload())
    path.write_bytes(damage(path.read_bytes()))
    with pytest.raises(CheckpointError, match=message):
        load_checkpoint(path)


def test_missing_file(tmp_path):
    with pytest.raises(CheckpointError, match="checkpoint .*nope.ckpt: no such file"):
        load_checkpoint(tmp_path / "nope.ckpt")


def test_listing_and_pruning_keep_the_newest(tmp_path):
    for step in (500, 100, 20_000, 3000):
        save_checkpoint(checkpoint_path(tmp_path, step), {"step": step})
    (tmp_path / "checkpoints" / "notes.txt").write_text("not a checkpoint")
    assert [step for step, _ in list_checkpoints(tmp_path)] == [100, 500, 3000, 20_000]
    prune_checkpoints(tmp_path, keep=2)
    assert [step for step, _ in list_checkpoints(tmp_path)] == [3000, 20_000]
    assert load_checkpoint(list_checkpoints(tmp_path)[-1][1]) == {"step": 20_000}
