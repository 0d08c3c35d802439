"""Offscreen rendering of the walker: a side camera that follows the pelvis, push arrows, MP4 output.

Headless machines: set MUJOCO_GL=egl (Mesa's EGL; Debian package libegl1 / libgl1-mesa-dri) before importing
mujoco; `osmesa` also works where installed. Video goes through imageio with the imageio-ffmpeg wheel.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from reflexdsl.errors import UserError


class WalkerRenderer:
    def __init__(self, walker, width: int = 640, height: int = 480):
        self.walker = walker
        try:
            self.renderer = mujoco.Renderer(walker.model, height=height, width=width)
        except Exception as exc:  # no GL context on this machine
            raise UserError(f"cannot render: {exc}",
                            hint="on a headless machine set MUJOCO_GL=egl (needs Mesa's EGL: apt install libegl1)",
                            exit_code=1) from exc
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.camera.distance = 3.2
        self.camera.azimuth = 90.0  # looking along +y: the walker moves left to right
        self.camera.elevation = -8.0
        self.option = mujoco.MjvOption()
        self.option.sitegroup[3] = 0
        self.option.geomgroup[1] = 1

    def frame(self) -> np.ndarray:
        w = self.walker
        pelvis = w.data.xpos[w.h.body["pelvis"]]
        self.camera.lookat[:] = (pelvis[0], 0.0, 0.9)
        self.renderer.update_scene(w.data, self.camera, self.option)
        if w.push_active:
            self._arrow(w)
        return self.renderer.render().copy()

    def _arrow(self, w) -> None:
        scene = self.renderer.scene
        if scene.ngeom >= scene.maxgeom:
            return
        torso = w.data.xipos[w.torso]
        force = -w.data.xfrc_applied[w.torso, 0]
        length = 0.25 + force / 400.0
        start = np.array([torso[0] + length + 0.05, torso[1] - 0.2, torso[2]])
        end = np.array([torso[0] + 0.05, torso[1] - 0.2, torso[2]])
        geom = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_ARROW, np.zeros(3), np.zeros(3), np.zeros(9),
                            np.array([0.9, 0.1, 0.1, 1.0], dtype=np.float32))
        mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_ARROW, 0.03, start, end)
        scene.ngeom += 1

    def close(self) -> None:
        self.renderer.close()


class VideoWriter:
    """MP4 via imageio-ffmpeg; frames are RGB uint8 arrays."""

    def __init__(self, path: str | Path, fps: int):
        import imageio.v2 as imageio

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            self.writer = imageio.get_writer(str(self.path), fps=fps, codec="libx264", quality=7,
                                             macro_block_size=8)
        except Exception as exc:
            raise UserError(f"cannot write video {self.path}: {exc}", hint="pip install imageio-ffmpeg",
                            exit_code=1) from exc

    def add(self, frame: np.ndarray) -> None:
        self.writer.append_data(frame)

    def close(self) -> None:
        self.writer.close()
