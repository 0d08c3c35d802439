"""The paper's evaluation protocol as one run: a protocol file (spec), its episodes in parallel with a cache
(episodes, runner), and a report with the paper's Tables 3-9 and Figs. 3-13 (report, figures, render).

    from reflexdsl.protocol import load_protocol, plan_episodes, run_plan, write_report
    plan = plan_episodes(load_protocol("protocols/quick.toml"))
    run_plan(plan, "out/quick")
    write_report(plan, "out/quick")

docs/PROTOCOL.md documents the command, the file format, the cache and the report.
"""

from reflexdsl.protocol.episodes import Cache, Plan, plan_episodes
from reflexdsl.protocol.report import write_report
from reflexdsl.protocol.runner import Interrupted, RunStats, run_plan
from reflexdsl.protocol.spec import Protocol, load_protocol, parse_protocol

__all__ = ["Cache", "Interrupted", "Plan", "Protocol", "RunStats", "load_protocol", "parse_protocol",
           "plan_episodes", "run_plan", "write_report"]
