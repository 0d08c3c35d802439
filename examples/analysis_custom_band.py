"""Write a reference band file of your own and score against it with `reflexdsl analyze --reference FILE`.

The band here is the shipped Bovi et al. 2011 band narrowed to half its width about its mean (a stricter
reference); any source with lower and upper bounds over the gait cycle fits the same format
(docs/ANALYSIS.md, "Band file format"). A walk that stays inside the shipped band can leave the
narrow one, and its score drops.
Run: .venv/bin/python examples/analysis_custom_band.py --out out/examples/band
"""

from __future__ import annotations

import argparse
import json
from importlib import resources
from pathlib import Path

from reflexdsl.analysis.synthetic import synthetic_gait
from reflexdsl.cli import main as reflexdsl


def narrowed_band(factor: float) -> dict:
    doc = json.loads(resources.files("reflexdsl").joinpath("data", "gait_reference_bovi2011.json").read_text())
    doc["name"] = f"bovi2011-x{factor:g}"
    doc["title"] = f"Bovi et al. 2011 band, width x{factor:g} about its mean"
    for entry in doc["channels"].values():
        # min/mean/max stay in the file's own convention; the channel's offset is applied on reading
        entry["min"] = [round(m - factor * (m - lo), 4) for m, lo in zip(entry["mean"], entry["min"], strict=True)]
        entry["max"] = [round(m + factor * (hi - m), 4) for m, hi in zip(entry["mean"], entry["max"], strict=True)]
    return doc


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/examples/analysis_custom_band"))
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)

    band = args.out / "narrow_band.json"
    band.write_text(json.dumps(narrowed_band(0.5), indent=1) + "\n")
    walk = synthetic_gait(speed_m_s=1.2, shift_deg={"hip": 5.0, "knee": 3.0}, name="walk").save(args.out / "walk.sto")
    for reference, folder in (("bovi2011", "shipped"), (str(band), "narrow")):
        code = reflexdsl(["analyze", str(walk), "--reference", reference, "--speed", "1.2", "--no-figures",
                          "--out", str(args.out / folder)])
        if code:
            return code
    for folder in ("shipped", "narrow"):
        run = json.loads((args.out / folder / "metrics.json").read_text())["runs"][0]
        print(f"{folder:8s} band: hip {run['score_hip']:.1f}  knee {run['score_knee']:.1f}  "
              f"ankle {run['score_ankle']:.1f}  GRF {run['score_grf']:.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
