"""The shipped files that the walker, the CLI and the benchmarks fall back on: one home for the default paths.

A checkout keeps `topologies/` at the top of the repository, beside `reflexdsl/` (the layout the design card
names); a wheel installs the same folder inside the package as `reflexdsl/topologies` (pyproject.toml:
package-dir and package-data). Both are found from this file, so the defaults work from any working
directory and from an editable or a regular install. Imports nothing, so every layer may use it.
"""

from __future__ import annotations

from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent
_INSTALLED = _PACKAGE / "topologies"
TOPOLOGIES = _INSTALLED if _INSTALLED.is_dir() else _PACKAGE.parent / "topologies"

# the paper's controller (H0918RS2 with its four residual slots): what the envs, `train` and the benchmarks use
DEFAULT_TOPOLOGY = TOPOLOGIES / "h0918_rs2.reflex"
# SCONE's Hyfydy-tuned values for it: the walker walks about 2 s, then falls (short episodes for benchmarks)
HYFYDY_PARAMS = TOPOLOGIES / "h0918_rs2.hyfydy.params.json"
# optimized for 1.2 m/s, the paper's target speed: walks the full 25 s (the shipped policy's nominal controller)
SPEED_1_2_PARAMS = TOPOLOGIES / "h0918_rs2.speed1.2.params.json"

# the shipped body descriptions (`NAME.body.toml`, reflexdsl/bodyfile.py) live beside their MJCF sources in the
# envs' assets: envs/assets in a checkout, reflexdsl/envs/assets when installed
_ENVS_INSTALLED = _PACKAGE / "envs" / "assets"
BODIES_DIR = _ENVS_INSTALLED if _ENVS_INSTALLED.is_dir() else _PACKAGE.parent / "envs" / "assets"
# the body a topology without `model NAME` runs on
DEFAULT_BODY = "H0918"
