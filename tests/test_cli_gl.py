"""The CLI picks a headless GL backend for MuJoCo when there is no display (GLFW aborts a rendering pool there)."""

import sys

import pytest

from reflexdsl.cli import headless_gl_default


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the default applies on Linux only")
def test_no_display_means_egl(monkeypatch):
    for name in ("MUJOCO_GL", "DISPLAY", "WAYLAND_DISPLAY"):
        monkeypatch.delenv(name, raising=False)
    headless_gl_default()
    import os

    assert os.environ["MUJOCO_GL"] == "egl"


def test_a_display_or_an_explicit_choice_is_left_alone(monkeypatch):
    import os

    monkeypatch.delenv("MUJOCO_GL", raising=False)
    monkeypatch.setenv("DISPLAY", ":0")
    headless_gl_default()
    assert "MUJOCO_GL" not in os.environ
    monkeypatch.delenv("DISPLAY")
    monkeypatch.setenv("MUJOCO_GL", "osmesa")
    headless_gl_default()
    assert os.environ["MUJOCO_GL"] == "osmesa"
