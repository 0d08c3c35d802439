"""Frames of a recorded episode without re-simulating it: the recorded coordinates are put into the model
(mj_forward) and drawn by the walker's renderer (envs/render.py), with the push arrow where push_force > 0.
Needs an OpenGL context: MUJOCO_GL=egl on a headless machine."""

from __future__ import annotations

import numpy as np

from reflexdsl.resources import DEFAULT_BODY
from reflexdsl.trajectory import Trajectory

CROP = (0.06, 0.97, 0.18, 0.82)  # top, bottom, left, right of a still frame, as fractions of the rendered one


def crop_aspect(width: int, height: int) -> float:
    """Height / width of a cropped still frame."""
    return (CROP[1] - CROP[0]) * height / ((CROP[3] - CROP[2]) * width)


class TrajectoryRenderer:
    """Frames of recorded trajectories, each drawn on the body it was recorded on (its meta's `body`; older
    recordings, which have none, on the default body): one walker and renderer per body, made on first use."""

    def __init__(self, width: int, height: int):
        import mujoco

        self._mujoco = mujoco
        self.size = (width, height)
        self._bodies: dict[str, tuple] = {}

    def _for(self, body: str):
        if body not in self._bodies:
            from reflexdsl.envs.render import WalkerRenderer
            from reflexdsl.envs.walker import Walker

            walker = Walker(None, model=body)
            renderer = WalkerRenderer(walker, *self.size)
            # no shadows: in a still, the legs' shadow on the floor reads as a drawn arrow
            renderer.renderer.scene.flags[self._mujoco.mjtRndFlag.mjRND_SHADOW] = False
            self._bodies[body] = (walker, renderer)
        return self._bodies[body]

    def frame(self, traj: Trajectory, t: float, arrow: bool = False, crop: bool = False) -> np.ndarray:
        mujoco = self._mujoco
        w, renderer = self._for(str(traj.meta.get("body", DEFAULT_BODY)))
        k = int(np.clip(np.searchsorted(traj.time, t), 0, len(traj.time) - 1))
        h, d = w.h, w.data
        h.place(w.model, d, np.array([traj[c][k] for c in h.coordinates]), np.zeros(len(h.coordinates)), None)
        d.qvel[:] = 0.0
        force = float(traj["push_force"][k]) if arrow and "push_force" in traj else 0.0
        d.xfrc_applied[:] = 0.0
        d.xfrc_applied[w.torso, 0] = -force
        w.push_active = force > 0
        mujoco.mj_forward(w.model, d)
        image = renderer.frame()
        if crop:  # the walker fills the middle of the side camera's view: drop the empty sides and sky
            height, width = image.shape[:2]
            top, bottom, left, right = CROP
            image = image[int(top * height):int(bottom * height), int(left * width):int(right * width)]
        return image

    def close(self) -> None:
        for _walker, renderer in self._bodies.values():
            renderer.close()
        self._bodies.clear()

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def label_frame(frame: np.ndarray, text: str) -> np.ndarray:
    """The frame with `text` in its top-left corner (Pillow, which imageio brings)."""
    from PIL import Image, ImageDraw

    image = Image.fromarray(frame)
    draw = ImageDraw.Draw(image)
    draw.rectangle((0, 0, 8 + 6 * len(text), 16), fill=(255, 255, 255))
    draw.text((4, 2), text, fill=(0, 0, 0))
    return np.asarray(image)
