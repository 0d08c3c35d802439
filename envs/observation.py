"""The walker's observation layout (docs/ENV.md): the one home of its block order and sizes.

Every slice into an observation (the env filling it, DEP reading the fiber lengths, the tests) is taken from an
`ObservationLayout`, so a block cannot move in one place and not in another. The sizes follow the body: one
entry per muscle, per coordinate (root and legs), and six for the two feet. Imports nothing heavy: the agents
read it in gym mode too.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class ObservationLayout:
    """(block, size) in observation order, for a body of `n_muscles` muscles and `n_coordinates` coordinates."""

    n_muscles: int
    n_coordinates: int

    @property
    def blocks_and_sizes(self) -> tuple[tuple[str, int], ...]:
        m, c = self.n_muscles, self.n_coordinates
        return (("fiber_length", m), ("fiber_velocity", m), ("muscle_force", m), ("excitation", m),
                ("torso_orientation_quat", 4), ("torso_angular_velocity", 3), ("feet_relative_position", 6),
                ("dof_position", c), ("dof_velocity", c), ("activation", m))

    @property
    def blocks(self) -> dict[str, slice]:
        """Block name -> its slice (e.g. "dof_position" -> slice(85, 94) for 18 muscles and 9 coordinates)."""
        blocks, start = {}, 0
        for name, size in self.blocks_and_sizes:
            blocks[name] = slice(start, start + size)
            start += size
        return blocks

    @property
    def dim(self) -> int:
        return sum(size for _, size in self.blocks_and_sizes)


def lengths_block(n_muscles: int) -> slice:
    """The normalized fiber lengths, DEP's sensor: the first block of every layout."""
    return ObservationLayout(n_muscles, 0).blocks["fiber_length"]
