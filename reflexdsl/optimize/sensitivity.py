"""Which parameters move the gait: finite differences of survival, return, speed and gait scores.

Every parameter (or a named subset) is scaled by (1 ± step) and the reflex walker (the Gymnasium env in
"reflex" mode, scored by the paper's reward) walks from the same starts: the nominal initial state and
`starts − 1` noisy training-like starts.  The gait scores come from the nominal-start episode.  Runs are
spread over a process pool, one env per worker.

`suggest_slots` proposes residual slots by a stated rule: a slot must be survivable (every start walks the
whole episode at both ±step), its effect must be signed (the + and − sides differ in speed or return, so the sign
of an action means something), the largest effect first, and the chosen slots must sit on distinct pathways.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from reflexdsl.errors import UserError

from .pool import run_jobs


@dataclass
class SensitivitySettings:
    topology: str
    params: str | None
    speed: float
    step: float = 0.1  # relative change, ±
    starts: int = 4  # the nominal start + (starts − 1) noisy starts
    duration_s: float = 10.0
    position_noise: float = 0.01
    velocity_noise: float = 0.05
    first_seed: int = 0
    gait_scores: bool = True


@dataclass
class Outcome:
    survived: int
    starts: int
    mean_return: float
    mean_speed: float
    mean_time_s: float
    score_avg: float | None
    score_grf: float | None




class _Runner:
    """One worker's envs (nominal start, recorded; noisy starts) for one topology and parameter file."""

    def __init__(self, settings: SensitivitySettings):
        from reflexdsl.envs.env import WalkEnv

        common = dict(mode="reflex", topology=settings.topology, params=settings.params,
                      target_speed=settings.speed, duration_s=settings.duration_s)
        self.settings = settings
        self.nominal = WalkEnv(**common, record=settings.gait_scores)
        self.noisy = WalkEnv(**common, position_noise=settings.position_noise,
                             velocity_noise=settings.velocity_noise, random_swap=True)
        self.base = self.nominal.kernel.params.copy()
        self.names = list(self.nominal.kernel.param_names)

    def __call__(self, job: tuple[str | None, float]) -> Outcome:
        from reflexdsl.agents.evaluation import run_episode
        from reflexdsl.analysis.gait import gait_metrics

        name, factor = job
        params = self.base.copy()
        if name is not None:
            params[self.names.index(name)] *= factor
        s = self.settings
        runs = []
        scores = (None, None)
        for start in range(s.starts):
            env = self.nominal if start == 0 else self.noisy
            env.kernel.params = params
            run = run_episode(env, lambda obs: np.zeros(0), seed=s.first_seed + start)
            runs.append(run)
            if start == 0 and s.gait_scores and not run["fell"]:
                try:
                    metrics = gait_metrics(env.trajectory(), target_speed=s.speed)
                    scores = (float(metrics["score_avg"]), float(metrics["score_grf"]))
                except UserError:  # too few cycles to score
                    pass
        step_s = self.nominal.walker.control_dt * self.nominal.frame_skip
        return Outcome(
            survived=sum(not r["fell"] for r in runs), starts=len(runs),
            mean_return=float(np.mean([r["return"] for r in runs])),
            mean_speed=float(np.mean([r["speed"] or 0.0 for r in runs])),
            mean_time_s=float(np.mean([r["length"] * step_s for r in runs])),
            score_avg=scores[0], score_grf=scores[1])




@dataclass
class ParameterEffect:
    name: str
    value: float
    minus: Outcome
    plus: Outcome
    d_return: float  # (plus − minus) / 2, per ±step
    d_speed: float
    d_score_avg: float | None
    survivable: bool
    effect: float  # the ranking measure: |d_return| / |nominal return| + |d_speed| / target speed


def sensitivity(settings: SensitivitySettings, names: list[str] | None = None, workers: int = 1,
                progress=None) -> tuple[Outcome, list[ParameterEffect]]:
    """The nominal outcome and one effect per parameter, ranked by `effect` (largest first)."""
    values = _parameter_values(settings)
    all_names = list(values)
    names = list(all_names if names is None else names)
    unknown = [n for n in names if n not in all_names]
    if unknown:
        raise UserError(f"unknown parameter(s): {', '.join(unknown)}", hint="`reflexdsl params TOPOLOGY` lists them")
    jobs = [(None, 1.0)] + [(n, 1.0 + sign * settings.step) for n in names for sign in (-1.0, 1.0)]
    results = run_jobs(_Runner, settings, jobs, workers, progress)
    nominal = results[0]
    effects = []
    for k, name in enumerate(names):
        minus, plus = results[1 + 2 * k], results[2 + 2 * k]
        d_return = (plus.mean_return - minus.mean_return) / 2
        d_speed = (plus.mean_speed - minus.mean_speed) / 2
        d_score = (None if plus.score_avg is None or minus.score_avg is None
                   else (plus.score_avg - minus.score_avg) / 2)
        survivable = plus.survived == plus.starts and minus.survived == minus.starts
        effect = abs(d_return) / max(abs(nominal.mean_return), 1e-9) + abs(d_speed) / settings.speed
        effects.append(ParameterEffect(name, values[name], minus, plus, d_return, d_speed, d_score, survivable,
                                       effect))
    effects.sort(key=lambda e: -e.effect)
    return nominal, effects


def _parameter_values(settings: SensitivitySettings) -> dict[str, float]:
    from reflexdsl.envs.env import compile_controller

    kernel, _extra = compile_controller(settings.topology, settings.params, speed=settings.speed)
    return dict(zip(kernel.param_names, kernel.params.tolist(), strict=True))


def pathway_of(name: str) -> str:
    """`sw.hamstrings.KL` → `sw.hamstrings`; `st.iliopsoas<-trunk.KP` → `st.iliopsoas<-trunk`."""
    return name.rsplit(".", 1)[0]


def suggest_slots(effects: list[ParameterEffect], k: int, exclude_prefixes: tuple[str, ...] = ("gait.",)) -> list[
        ParameterEffect]:
    """Up to k slots: survivable, with the + and − sides differing in speed or return (a signed effect), the
    largest `effect` first, at most one per pathway."""
    chosen: list[ParameterEffect] = []
    used: set[str] = set()
    for e in effects:
        # effect > 0 means the two sides differ in return or speed, i.e. the effect is signed
        if e.name.startswith(exclude_prefixes) or not e.survivable or not (0 < e.effect < math.inf):
            continue
        if pathway_of(e.name) in used:
            continue
        chosen.append(e)
        used.add(pathway_of(e.name))
        if len(chosen) == k:
            break
    return chosen


def effects_markdown(nominal: Outcome, effects: list[ParameterEffect], settings: SensitivitySettings,
                     slots: dict[str, str], suggested: list[ParameterEffect]) -> str:
    s = settings
    lines = [f"# Parameter sensitivity: {s.topology} at {s.speed} m/s", "",
             f"Each parameter × (1 ± {s.step:g}); {s.starts} starts (the nominal one and {s.starts - 1} with noise "
             f"{s.position_noise:g} rad / {s.velocity_noise:g} rad/s, random stance leg, seeds {s.first_seed + 1}–"
             f"{s.first_seed + s.starts - 1}), {s.duration_s:g} s episodes, the paper's reward. Gait scores from the "
             f"nominal start. Ranked by |Δreturn|/|return| + |Δspeed|/v* per ±{s.step:g}.", "",
             f"Nominal: {nominal.survived}/{nominal.starts} survive, return {nominal.mean_return:.1f}, "
             f"speed {nominal.mean_speed:.3f} m/s"
             + (f", kinematic {nominal.score_avg:.1f}, GRF {nominal.score_grf:.1f}" if nominal.score_avg else "") + ".",
             "", "| rank | parameter | value | slot | survive − / + | Δreturn | Δspeed (m/s) | Δkinematic | effect |",
             "|---:|---|---:|---|---|---:|---:|---:|---:|"]
    for rank, e in enumerate(effects, 1):
        d_score = "" if e.d_score_avg is None else f"{e.d_score_avg:+.1f}"
        lines.append(f"| {rank} | `{e.name}` | {e.value:.4g} | {slots.get(e.name, '')} | "
                     f"{e.minus.survived}/{e.minus.starts} · {e.plus.survived}/{e.plus.starts} | {e.d_return:+.1f} | "
                     f"{e.d_speed:+.4f} | {d_score} | {e.effect:.4f} |")
    if suggested:
        lines += ["", f"## Suggested residual slots ({len(suggested)})", "",
                  "Rule: survivable at both ±step from every start, a signed effect, largest effect first, one per "
                  "pathway, gait-detector settings excluded.", ""]
        lines += [f"{i}. `{e.name}` (effect {e.effect:.4f}, rank {effects.index(e) + 1})"
                  for i, e in enumerate(suggested, 1)]
    return "\n".join(lines) + "\n"


def effects_json(nominal: Outcome, effects: list[ParameterEffect], settings: SensitivitySettings,
                 suggested: list[ParameterEffect]) -> dict:
    return {"settings": asdict(settings), "nominal": asdict(nominal), "effects": [asdict(e) for e in effects],
            "suggested": [e.name for e in suggested]}


def effects_figure(effects: list[ParameterEffect], path, title: str, slots: dict[str, str], top: int = 30) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    shown = effects[:top][::-1]
    fig, ax = plt.subplots(figsize=(6.5, max(3.0, 0.22 * len(shown) + 1.2)), dpi=150)
    colors = ["tab:orange" if e.name in slots else ("tab:gray" if not e.survivable else "tab:blue") for e in shown]
    ax.barh(range(len(shown)), [e.effect for e in shown], color=colors,
            hatch=["//" if e.name in slots and not e.survivable else "" for e in shown], edgecolor="white")
    ax.set_yticks(range(len(shown)), [f"{e.name}" + (f"  ({slots[e.name]})" if e.name in slots else "")
                                      for e in shown], fontsize=7)
    ax.set_xlabel("effect: |Δreturn|/|return| + |Δspeed|/v*", fontsize=8)
    ax.tick_params(axis="x", labelsize=7)
    ax.set_title(title, fontsize=9)
    from matplotlib.patches import Patch

    ax.legend(handles=[Patch(color="tab:orange", label="residual slot"),
                       Patch(facecolor="tab:orange", hatch="//", edgecolor="white", label="residual slot, a start falls"),
                       Patch(color="tab:blue", label="survivable"), Patch(color="tab:gray", label="a start falls")],
              fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
