"""The musculoskeletal bodies a topology can name with `model NAME`: their per-leg muscles and DOFs.

The language itself is model-agnostic; naming a model only lets the checks warn about a muscle or DOF
the model does not have, and supplies the default `dofs`.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Body:
    name: str
    muscles: tuple[str, ...]
    dofs: tuple[str, ...]
    legs: tuple[str, ...] = ("r", "l")


H0918 = Body(
    name="H0918",
    muscles=("hamstrings", "bifemsh", "glut_max", "iliopsoas", "rect_fem", "vasti", "gastroc", "soleus", "tib_ant"),
    dofs=("hip_flexion", "knee_angle", "ankle_angle"),
)

BODIES: dict[str, Body] = {"H0918": H0918}

DEFAULT_DOFS = H0918.dofs
