"""Bodies whose MJCF is made on first use from PyPI packages, never copied into the repository.

A body description with a `[build]` table names a recipe, the model key and the exact package versions. The
first `Body` of it runs the recipe into the user's cache (`$REFLEXDSL_CACHE`, else `~/.cache/reflexdsl`), in a
folder named by a hash of the recipe, the package versions and where they are installed (the MJCF names the
meshes by paths into the installed packages) and this module's post-processing version; later uses load that
file. `reflexdsl body build NAME` does the same from the command line (`make install` runs it).

Recipe "assist_sim": MyoAssist's model builder (`python -m assist_sim msk KEY -o FILE`, PyPI assist-sim, which
derives its planar legs from myo-sim's myolegs26). Its metadata asks for `mujoco<3.12`; reflexdsl pins mujoco
4.0.1, on which the export runs, so the packages are installed with `pip install --no-deps` (the Makefile does
it; docs/MODEL.md, "Bring your own model"). The export has no ground, no whole-body COM sensors and a 2 ms
physics step; the post-processing (MjSpec) adds a floor plane at z = 0 (the export places the feet on it), the
subtree COM sensors on the root, a `jointlimitfrc` sensor per leg DOF, sets the physics step of the
description (1 ms, MyoAssist's own), so the 5 ms control step is five physics steps, and stiffens the joint
couplings of the muscle paths to a 2-step time constant (see `_post_process`).
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import os
import subprocess
import sys
from pathlib import Path

from reflexdsl.bodyfile import BodyDescription
from reflexdsl.fileio import write_text_atomic

POST_PROCESSING_VERSION = 2


class BuildError(RuntimeError):
    """A body that cannot be built here: the message says what to install or what failed."""


def cache_root() -> Path:
    return Path(os.environ.get("REFLEXDSL_CACHE") or Path.home() / ".cache" / "reflexdsl")


def mjcf_of(desc: BodyDescription, folder: Path) -> Path:
    """The MJCF file of a body: its own file beside the description, or the built one (built now if missing)."""
    if desc.mjcf is not None:
        path = folder / desc.mjcf
        if not path.is_file():
            raise BuildError(f"{desc.name}: no MJCF file {path}")
        return path
    target = built_path(desc)
    if not target.is_file():
        build(desc)
    return target


def _pins(desc: BodyDescription) -> str:
    return " ".join(f"{p}=={v}" for p, v in desc.build.packages.items())


def _check_versions(desc: BodyDescription) -> None:
    """BuildError unless every package of the recipe is installed at its pinned version."""
    for package, wanted in desc.build.packages.items():
        try:
            found = importlib.metadata.version(package)
        except importlib.metadata.PackageNotFoundError:
            found = ""
        if found != wanted:
            have = f"{package} {found} is installed" if found else f"{package} is not installed"
            raise BuildError(f"body {desc.name} is built from {_pins(desc)}, but {have}")


def install_hint(desc: BodyDescription) -> str:
    return f"pip install --no-deps {_pins(desc)} pyyaml   (or: make install)"


def _locations(desc: BodyDescription) -> list[str]:
    """Where each package of the recipe is installed (its site-packages): the built MJCF names the meshes by
    paths into them, so a build belongs to one environment (another checkout's, since deleted, would not load)."""
    found = []
    for package in sorted(desc.build.packages):
        try:
            found.append(str(Path(importlib.metadata.distribution(package).locate_file("")).resolve()))
        except importlib.metadata.PackageNotFoundError:
            found.append("")
    return found


def built_path(desc: BodyDescription) -> Path:
    b = desc.build
    key = (f"{b.recipe}|{b.model}|{sorted(b.packages.items())}|{b.timestep_s!r}|{POST_PROCESSING_VERSION}|"
           f"{_locations(desc)}")
    digest = hashlib.sha256(key.encode()).hexdigest()[:12]
    return cache_root() / "bodies" / f"{desc.name}-{digest}" / f"{desc.name}.xml"


def build(desc: BodyDescription) -> Path:
    """Run the body's recipe into the cache; returns the MJCF path. BuildError with the fix when it cannot."""
    if desc.build is None:
        raise BuildError(f"{desc.name} has its own MJCF file; nothing to build")
    try:
        _check_versions(desc)
    except BuildError as exc:
        raise BuildError(f"{exc}; install them with: {install_hint(desc)}") from None
    if desc.build.recipe != "assist_sim":
        raise BuildError(f"{desc.name}: unknown build recipe {desc.build.recipe!r} (known: assist_sim)")
    target = built_path(desc)
    target.parent.mkdir(parents=True, exist_ok=True)
    raw = target.with_name(f"{desc.name}.export.xml")
    done = subprocess.run([sys.executable, "-m", "assist_sim", "msk", desc.build.model, "-o", str(raw)],
                          capture_output=True, text=True, timeout=600, cwd=target.parent)
    if done.returncode != 0 or not raw.is_file():
        tail = (done.stderr or done.stdout).strip().splitlines()[-3:]
        raise BuildError(f"{desc.name}: assist_sim could not export {desc.build.model}: {' | '.join(tail)}")
    _post_process(desc, raw, target)
    return target


def _post_process(desc: BodyDescription, raw: Path, target: Path) -> None:
    import mujoco

    spec = mujoco.MjSpec.from_file(str(raw))
    spec.option.timestep = desc.build.timestep_s
    # the joint couplings (a muscle path's moving points follow the knee on polynomial curves) as stiff as the
    # step allows (time constant 2 physics steps, MuJoCo's stable minimum): with the export's default 0.02 s the
    # muscle forces (vasti up to 9.5 kN) pull those points off their curves and the vasti length stops following
    # the knee (measured: 0.165 m at knee -0.6 rad, where the curve gives 0.204 m)
    for equality in spec.equalities:
        equality.solref = [2 * desc.build.timestep_s, 1.0]
    floor = spec.worldbody.add_geom()
    floor.name = "floor"
    floor.type = mujoco.mjtGeom.mjGEOM_PLANE
    floor.size = [0, 0, 0.05]
    floor.pos = [0, 0, 0]
    floor.contype = 1
    floor.conaffinity = 1
    floor.rgba = [0.55, 0.6, 0.65, 1]
    model = spec.compile()
    root = model.body(model.jnt_bodyid[model.joint(desc.root.forward).id]).name
    for name, kind in ((desc.com.position_sensor, mujoco.mjtSensor.mjSENS_SUBTREECOM),
                       (desc.com.velocity_sensor, mujoco.mjtSensor.mjSENS_SUBTREELINVEL)):
        sensor = spec.add_sensor()
        sensor.name = name
        sensor.type = kind
        sensor.objtype = mujoco.mjtObj.mjOBJ_BODY
        sensor.objname = root
    for dof in desc.leg_coordinates():
        sensor = spec.add_sensor()
        sensor.name = f"hardlimit_{dof}"
        sensor.type = mujoco.mjtSensor.mjSENS_JOINTLIMITFRC
        sensor.objtype = mujoco.mjtObj.mjOBJ_JOINT
        sensor.objname = dof
    spec.compile()
    write_text_atomic(target, spec.to_xml())
