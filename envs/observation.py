"""The walker's observation layout (docs/ENV.md): the one home of its block order and sizes.

Every slice into an observation (the env filling it, DEP reading the fiber lengths, the tests) is taken from
`OBS_BLOCKS`, so a block cannot move in one place and not in another. Imports nothing heavy: the agents read
it in gym mode too.
"""

from __future__ import annotations

OBS_LAYOUT = (  # (block, size) in observation order
    ("fiber_length", 18), ("fiber_velocity", 18), ("muscle_force", 18), ("excitation", 18),
    ("torso_orientation_quat", 4), ("torso_angular_velocity", 3), ("feet_relative_position", 6),
    ("dof_position", 9), ("dof_velocity", 9), ("activation", 18),
)


def _blocks() -> dict[str, slice]:
    blocks, start = {}, 0
    for name, size in OBS_LAYOUT:
        blocks[name] = slice(start, start + size)
        start += size
    return blocks


OBS_BLOCKS = _blocks()  # block name -> its slice, e.g. OBS_BLOCKS["dof_position"] == slice(85, 94)
OBS_DIM = sum(size for _, size in OBS_LAYOUT)  # 121
