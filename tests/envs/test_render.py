"""Offscreen rendering with MUJOCO_GL=egl: frames, the push arrow, and MP4 output through `reflexdsl walk`.

MuJoCo picks its GL backend when it is first imported, so the rendering runs in a child process with
MUJOCO_GL=egl set from the start (this test process may already have imported mujoco with another backend).
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

RENDER_SCRIPT = textwrap.dedent("""
    import sys
    import numpy as np
    import reflexdsl.envs
    from reflexdsl.errors import UserError
    from reflexdsl.envs.walker import Push

    topology, params, out = sys.argv[1:4]
    frames = {}
    for name, pushes in (("plain", []), ("pushed", [Push(150.0, start_s=0.2, duration_s=0.1)])):
        env = reflexdsl.envs.make("reflex", topology=topology, params=params, duration_s=1.0,
                                  render_mode="rgb_array", render_size=(320, 240), pushes=pushes)
        env.reset(seed=0)
        for _ in range(10):  # 0.25 s: the push is on
            env.step(np.zeros(0))
        try:
            frames[name] = env.render()
        except UserError as exc:
            print("NO-GL:", exc.message)
            sys.exit(3)
        env.close()
    frames["no_render_mode"] = np.array(reflexdsl.envs.make(
        "reflex", topology=topology, params=params).render() is None)
    np.savez(out, **frames)
""")


def _child_env() -> dict[str, str]:
    env = dict(os.environ)
    env["MUJOCO_GL"] = "egl"
    env.pop("PYOPENGL_PLATFORM", None)
    return env


@pytest.fixture(scope="module")
def frames(tmp_path_factory, topology_path, params_path):
    out = tmp_path_factory.mktemp("render") / "frames.npz"
    result = subprocess.run([sys.executable, "-c", RENDER_SCRIPT, str(topology_path), str(params_path), str(out)],
                            env=_child_env(), cwd=out.parent, capture_output=True, text=True, timeout=120)
    if result.returncode == 3:
        pytest.skip(f"EGL offscreen rendering is unavailable on this machine: {result.stdout.strip()}")
    assert result.returncode == 0, result.stderr[-2000:]
    with np.load(out) as z:
        return {k: z[k] for k in z.files}


def test_render_returns_an_rgb_frame_that_is_not_blank(frames):
    frame = frames["plain"]
    assert frame.shape == (240, 320, 3) and frame.dtype == np.uint8
    assert frame.std() > 10  # not one flat colour
    # the walker (light grey-beige bones) stands in the middle third of a side view, sky above, floor below
    middle = frame[:, 320 // 3: 2 * 320 // 3].astype(int)
    sides = np.concatenate([frame[:, :60], frame[:, -60:]], axis=1).astype(int)
    assert np.abs(middle - np.median(sides, axis=(0, 1))).sum(axis=2).max() > 100
    top, bottom = frame[:30].astype(int), frame[-30:].astype(int)
    assert top.mean(axis=(0, 1))[2] > top.mean(axis=(0, 1))[0]  # bluish sky
    assert np.abs(bottom.mean(axis=(0, 1)) - top.mean(axis=(0, 1))).sum() > 60  # a distinct floor
    assert bool(frames["no_render_mode"])  # render() without render_mode returns None


def test_push_arrow_is_drawn_during_a_push(frames):
    def red(img):
        img = img.astype(int)
        return (img[..., 0] > 150) & (img[..., 1] < 80) & (img[..., 2] < 80)

    # same seed, same state up to the push; the pushed frame adds a red arrow at torso height
    extra = red(frames["pushed"]) & ~red(frames["plain"])
    assert extra.sum() > 100
    rows = np.nonzero(extra.any(axis=1))[0]
    assert rows.mean() < 240 * 0.6  # above the legs: at the torso, not on the floor


def test_walk_writes_an_mp4(tmp_path, topology_path, params_path):
    video = tmp_path / "walk.mp4"
    result = subprocess.run(
        [sys.executable, "-m", "reflexdsl", "walk", str(topology_path), "--params", str(params_path), "--duration", "0.25",
         "--video", str(video), "--push", "100", "--push-start", "0.1"],  # software GL: ~0.2 s a frame
        env=_child_env(), cwd=tmp_path, capture_output=True, text=True, timeout=120)
    if "cannot render" in result.stderr:
        pytest.skip(f"EGL offscreen rendering is unavailable on this machine: {result.stderr.strip()}")
    assert result.returncode == 0, result.stderr[-2000:]
    assert f"wrote         {video}" in result.stdout
    import imageio.v2 as imageio

    reader = imageio.get_reader(str(video))
    try:
        first = reader.get_data(0)
        n_frames = sum(1 for _ in reader)
        fps = reader.get_meta_data()["fps"]
    finally:
        reader.close()
    assert n_frames == 5 and fps == pytest.approx(20)  # 0.25 s at one frame per two 25 ms env steps
    assert first.ndim == 3 and first.shape[2] == 3 and first.std() > 10
