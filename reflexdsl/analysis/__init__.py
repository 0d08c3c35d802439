"""Gait analysis of recorded walks: the paper's metrics (§4.1), human reference bands, tables, figures.

    from reflexdsl.analysis import run_analysis, format_table
    result = run_analysis([Trajectory.load("walk.sto")], labels=["reflex"], out_dir="out/analysis",
                          target_speed=1.2)
    print(format_table(result))

Modules: `cycles` (heel strikes, cycles, normalization), `scores` (the formulas), `reference` (band
files), `gait` (one trajectory's metrics), `report` (tables, metrics.json), `figures`, `synthetic`
(trajectories with known answers). docs/ANALYSIS.md defines every metric and the band file format.
"""

from reflexdsl.analysis.gait import GaitAnalysis, analyse, gait_metrics
from reflexdsl.analysis.reference import ReferenceBands, load_reference, shipped_references
from reflexdsl.analysis.report import format_table, run_analysis

__all__ = [
    "GaitAnalysis", "ReferenceBands", "analyse", "format_table", "gait_metrics", "load_reference", "run_analysis",
    "shipped_references",
]
