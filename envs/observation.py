"""The walker's observation layouts (docs/ENV.md): the one home of their block order and sizes.

Every slice into an observation (the env filling it, DEP reading the fiber lengths, the tests) is taken from an
`ObservationLayout`, so a block cannot move in one place and not in another. The sizes follow the body: one
entry per muscle, per coordinate (root and legs), and six for the two feet. Imports nothing heavy: the agents
read it in gym mode too.

Two layouts (the env's `observation` argument):
- "standard" (the default): the reference gym's 2D layout, what every shipped policy was trained on;
- "speed": the standard blocks, then three about the target speed (SPEED_BLOCKS): the target v* now (the
  reward's), v* minus the whole-body COM's forward speed, and the speed the controller's parameters are at (a
  speed family's, which follows a changing target at its transition rate; the target itself otherwise). The
  standard layout is its prefix, entry for entry.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

STANDARD, SPEED = "standard", "speed"
LAYOUTS = (STANDARD, SPEED)
SPEED_BLOCKS = (("target_speed", 1), ("speed_error", 1), ("controller_speed", 1))


def check_layout(name, value) -> None:
    """ValueError unless `value` names a layout (LAYOUTS)."""
    if value not in LAYOUTS:
        raise ValueError(f"{name} must be one of {', '.join(map(repr, LAYOUTS))}, got {value!r}")


@dataclass(frozen=True)
class ObservationLayout:
    """(block, size) in observation order, for a body of `n_muscles` muscles and `n_coordinates` coordinates, in
    the layout `kind` (LAYOUTS). Its blocks and size are computed once (the env reads them every step)."""

    n_muscles: int
    n_coordinates: int
    kind: str = STANDARD

    def __post_init__(self) -> None:
        check_layout("the observation layout", self.kind)

    @cached_property
    def blocks_and_sizes(self) -> tuple[tuple[str, int], ...]:
        m, c = self.n_muscles, self.n_coordinates
        standard = (("fiber_length", m), ("fiber_velocity", m), ("muscle_force", m), ("excitation", m),
                    ("torso_orientation_quat", 4), ("torso_angular_velocity", 3), ("feet_relative_position", 6),
                    ("dof_position", c), ("dof_velocity", c), ("activation", m))
        return standard + SPEED_BLOCKS if self.kind == SPEED else standard

    @cached_property
    def blocks(self) -> dict[str, slice]:
        """Block name -> its slice (e.g. "dof_position" -> slice(85, 94) for 18 muscles and 9 coordinates)."""
        blocks, start = {}, 0
        for name, size in self.blocks_and_sizes:
            blocks[name] = slice(start, start + size)
            start += size
        return blocks

    @cached_property
    def dim(self) -> int:
        return sum(size for _, size in self.blocks_and_sizes)

    @property
    def has_speed(self) -> bool:
        """Whether the layout holds the target speed blocks."""
        return self.kind == SPEED

    def with_kind(self, kind: str) -> ObservationLayout:
        """The same body's layout of another kind."""
        return ObservationLayout(self.n_muscles, self.n_coordinates, kind)


def lengths_block(n_muscles: int) -> slice:
    """The normalized fiber lengths, DEP's sensor: the first block of every layout."""
    return ObservationLayout(n_muscles, 0).blocks["fiber_length"]
