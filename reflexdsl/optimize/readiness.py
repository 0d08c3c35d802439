"""Is a nominal controller ready for a residual policy?  Survival with its slots held off zero.

The env in residual mode (p = p0·(1 + λa)) walks full episodes from training-like noisy starts while the
action is not the policy's but a probe:
- a constant offset ±A on one slot at a time (a policy that leans on one slot);
- an Ornstein–Uhlenbeck a(t) on every slot (a policy that explores), stationary std S, time constant τ;
- to find which slot an OU failure comes from: the same OU draw on one slot alone (`ou-each`), or on every slot
  but one (`ou-but`); the draw is the all-slot one with the other slots masked, so the rows compare directly;
- white noise, a ~ N(0, σ²) independently every control step: what the trainer's Gaussian exploration does to the
  gait (`white`, `white-each`, `white-but`, masked the same way);
- a = ±B on one slot at a time, to see that every slot changes something (return, speed).
Every probe uses the same starts (seeds first_seed, first_seed + 1, …), so the numbers compare directly
with a = 0 on those starts.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from .pool import run_jobs


@dataclass
class ReadinessSettings:
    topology: str
    params: str | None
    speed: float
    starts: int = 12
    first_seed: int = 300
    duration_s: float = 25.0
    position_noise: float = 0.01
    velocity_noise: float = 0.05
    offset: float = 0.2
    ou_std: float = 0.2
    ou_tau_s: float = 0.5
    white_std: float = 0.15  # the shipped recipes' exploration std (mpo.init_std)
    live_offset: float = 0.5
    kinds: tuple[str, ...] = ("zero", "offset", "ou", "live")


@dataclass
class Probe:
    label: str  # "a = 0", "a2 = +0.2", "OU 0.2", ...
    kind: str  # zero | offset | ou | ou-each | ou-but | white | white-each | white-but | live
    slot: int = -1
    value: float = 0.0


@dataclass
class ProbeResult:
    probe: Probe
    survived: int
    starts: int
    mean_return: float
    mean_speed: float
    fall_times_s: list[float] = field(default_factory=list)




class _Runner:
    def __init__(self, settings: ReadinessSettings):
        from reflexdsl.envs.env import WalkEnv

        self.settings = settings
        self.env = WalkEnv(mode="residual", topology=settings.topology, params=settings.params,
                           target_speed=settings.speed, duration_s=settings.duration_s,
                           position_noise=settings.position_noise, velocity_noise=settings.velocity_noise,
                           random_swap=True)
        self.k = int(self.env.action_space.shape[0])
        self.step_s = self.env.walker.control_dt * self.env.frame_skip

    def __call__(self, job: tuple[Probe, int]) -> dict:
        from reflexdsl.agents.evaluation import run_episode

        probe, seed = job
        s, k = self.settings, self.k
        if probe.kind in NOISE_KINDS:
            rng = np.random.default_rng([seed, 7])
            white = probe.kind.startswith("white")
            decay = 0.0 if white else math.exp(-self.step_s / s.ou_tau_s)
            kick = probe.value * math.sqrt(1.0 - decay * decay)
            state = {"a": rng.normal(0.0, probe.value, k)}
            mask = np.ones(k)
            if probe.kind.endswith("-each"):
                mask = np.eye(k)[probe.slot]
            elif probe.kind.endswith("-but"):
                mask[probe.slot] = 0.0

            def act(_obs):
                a = np.clip(state["a"], -1.0, 1.0) * mask
                state["a"] = decay * state["a"] + kick * rng.normal(0.0, 1.0, k)
                return a
        else:
            action = np.zeros(k)
            if probe.kind in ("offset", "live"):
                action[probe.slot] = probe.value

            def act(_obs):
                return action
        run = run_episode(self.env, act, seed=seed)
        return {"fell": run["fell"], "return": run["return"], "speed": run["speed"] or 0.0,
                "time_s": run["length"] * self.step_s}




NOISE_KINDS = ("ou", "ou-each", "ou-but", "white", "white-each", "white-but")
PROBE_KINDS = ("zero", "offset", *NOISE_KINDS, "live")


def probes(settings: ReadinessSettings, slot_names: list[str]) -> list[Probe]:
    out = [Probe("a = 0", "zero")]  # always first: the other probes are compared with it
    if "offset" in settings.kinds:
        for i, name in enumerate(slot_names):
            for sign in (1.0, -1.0):
                out.append(Probe(f"{name} = {sign * settings.offset:+g}", "offset", i, sign * settings.offset))
    for kind in NOISE_KINDS:  # "ou" / "white" on all slots; "-each" one slot alone; "-but" all slots but one
        if kind not in settings.kinds:
            continue
        if kind.startswith("ou"):
            what, std = f"OU std {settings.ou_std:g}, τ {settings.ou_tau_s:g} s", settings.ou_std
        else:
            what, std = f"white noise std {settings.white_std:g} per step", settings.white_std
        if kind in ("ou", "white"):
            out.append(Probe(f"{what}, all slots", kind, -1, std))
        for i, name in enumerate(slot_names if "-" in kind else []):
            where = f"{name} alone" if kind.endswith("-each") else f"all slots but {name}"
            out.append(Probe(f"{what}, {where}", kind, i, std))
    if "live" in settings.kinds:
        for i, name in enumerate(slot_names):
            for sign in (1.0, -1.0):
                out.append(Probe(f"{name} = {sign * settings.live_offset:+g}", "live", i, sign * settings.live_offset))
    return out


def readiness(settings: ReadinessSettings, workers: int = 1, progress=None) -> tuple[list[str], list[ProbeResult]]:
    from reflexdsl.envs.env import compile_controller

    kernel, _extra = compile_controller(settings.topology, settings.params, speed=settings.speed)
    slot_names = list(kernel.residual_names)
    todo = probes(settings, slot_names)
    jobs = [(p, settings.first_seed + e) for p in todo for e in range(settings.starts)]
    outcomes = run_jobs(_Runner, settings, jobs, workers, progress)
    results = []
    for i, p in enumerate(todo):
        runs = outcomes[i * settings.starts:(i + 1) * settings.starts]
        results.append(ProbeResult(p, sum(not r["fell"] for r in runs), len(runs),
                                   float(np.mean([r["return"] for r in runs])),
                                   float(np.mean([r["speed"] for r in runs])),
                                   [round(r["time_s"], 3) for r in runs if r["fell"]]))
    return slot_names, results


def readiness_markdown(settings: ReadinessSettings, slot_names: list[str], results: list[ProbeResult]) -> str:
    s = settings
    zero = results[0]
    lines = [f"# Residual readiness: {s.params or s.topology} at {s.speed} m/s", "",
             f"{s.starts} starts (seeds {s.first_seed}–{s.first_seed + s.starts - 1}; noise {s.position_noise:g} rad / "
             f"{s.velocity_noise:g} rad·s⁻¹, random stance leg), {s.duration_s:g} s episodes, the paper's reward.", "",
             "| probe | walk the whole episode | mean return | Δreturn vs a = 0 | mean speed (m/s) | Δspeed | falls at (s) |",
             "|---|---:|---:|---:|---:|---:|---|"]
    for r in results:
        falls = ", ".join(f"{t:g}" for t in r.fall_times_s[:6]) + (" …" if len(r.fall_times_s) > 6 else "")
        lines.append(f"| {r.probe.label} | {r.survived}/{r.starts} | {r.mean_return:.1f} | "
                     f"{r.mean_return - zero.mean_return:+.1f} | {r.mean_speed:.3f} | "
                     f"{r.mean_speed - zero.mean_speed:+.4f} | {falls} |")
    return "\n".join(lines) + "\n"


def readiness_json(settings: ReadinessSettings, slot_names: list[str], results: list[ProbeResult]) -> dict:
    return {"settings": asdict(settings), "slots": slot_names,
            "probes": [{**asdict(r), "probe": asdict(r.probe)} for r in results]}
