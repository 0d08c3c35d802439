"""Every MPO and DEP hyperparameter in one place, with the reference values (depRL's H0918 walk config).

The defaults are what depRL trains sconegym's H0918 walker with (vendored tonic MPO, no `mpo_args`),
listed with their depRL sources in docs/TRAINING.md ("MPO as implemented", "DEP"). Where we deviate, the
field's comment says why.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

# what the agents train on (agents/environments.py): the walker, with the policy acting on the residual slots or
# on the excitations (direct; dep: direct, partly driven by DEP), or any Gymnasium env. Here, torch-free, for the
# CLI's choices
WALKER_MODES = ("residual", "direct", "dep")
MODES = (*WALKER_MODES, "gym")
# how the minibatch updates interleave with the env steps (agents/schedules.py); a run option, kept here because
# this module loads without torch (the CLI builds its --schedule choices from it)
SCHEDULES = ("rounds", "overlap")
# evaluation episode e of a run with seed S starts from reset(seed=S + EVAL_SEED_OFFSET + e): never a training
# seed; `reflexdsl evaluate --checkpoints` draws its validation starts from the same range (torch-free here too)
EVAL_SEED_OFFSET = 1_000_000
# options measured not to help and removed (git tag options-before-cleanup has them), with the value that kept
# them off: saved runs and the shipped policy name them, and load as before when they were off
RETIRED_MPO_OPTIONS = {"exploration_correlation": 0.0, "bf16_target_values": False}


@dataclass
class MPOConfig:
    # networks (paper §3.5: two hidden layers of 256 ReLU units for actor and critic)
    hidden_sizes: tuple[int, ...] = (256, 256)
    min_std: float = 1e-4
    max_std: float = 1.0
    init_mean_scale: float = 1.0  # scale of the actor's mean head at init (residual mode: 0, start exactly at a = 0)
    init_std: float | None = None  # initial action std (None: whatever softplus of the random head gives)
    # observation normalizer: running mean/std, std floored; applied to actor AND critic inputs
    # (the reference normalizes only the critic, by accident of a positional argument; see docs/TRAINING.md)
    normalize_actor: bool = True
    obs_std_floor: float = 1e-2
    obs_clip: float = 10.0  # clip normalized inputs: a fall's huge joint velocities cannot saturate the nets
    # replay and schedule; "steps" count transitions summed over all envs
    replay_size: int = 1_000_000
    n_step: int = 1
    discount: float = 0.99
    batch_size: int = 256
    batch_iterations: int = 30
    steps_between_batches: int = 1000
    steps_before_batches: int = 200_000
    # critic warm-up (ours; 0 in the reference): for this many steps after updates begin only the critic
    # and its target learn, so the actor's first steps follow a critic that has already propagated values
    # over its horizon instead of one that still mostly sees the immediate reward (docs/TRAINING.md)
    actor_delay_steps: int = 0
    # optimizers (Adam, no weight decay, no gradient clipping)
    lr_actor: float = 3e-4
    lr_critic: float = 3e-4
    lr_dual: float = 1e-2
    target_coeff: float = 0.005  # Polyak step after every minibatch
    # critic: expected SARSA over target-policy samples
    critic_target_samples: int = 20
    # actor: E-step over N target-policy samples, decoupled KL constraints per action dimension
    action_samples: int = 20
    epsilon: float = 0.1
    epsilon_penalty: float = 1e-3
    epsilon_mean: float = 1e-3
    epsilon_std: float = 1e-6
    action_penalization: bool = True
    # initial dual parameters (mapped through softplus, clamped below at min_log_dual before each update)
    init_log_temperature: float = 1.0
    init_log_penalty_temperature: float = 1.0
    init_log_alpha_mean: float = 1.0
    init_log_alpha_std: float = 10.0
    min_log_dual: float = -18.0

    def __post_init__(self) -> None:
        self.hidden_sizes = tuple(int(h) for h in self.hidden_sizes)


@dataclass
class DEPConfig:
    """DEP (Der & Martius) with depRL's H0918 values and StochSwitchDep ("paper version") mixing."""

    kappa: float = 1000.0
    tau: int = 40
    time_dist: int = 5
    bias_rate: float = 0.002
    buffer_size: int = 200
    s4avg: float = 2.0
    regularization: int = 32  # 10**-regularization is added to every norm
    intervention_proba: float = 0.00371
    intervention_length: int = 8
    test_episode_every: int = 3
    # while total steps <= this, only DEP acts (pre-fills the replay); depRL uses steps_before_batches
    steps_dep_only: int = 200_000


@dataclass
class HyperParameters:
    mpo: MPOConfig = field(default_factory=MPOConfig)
    dep: DEPConfig = field(default_factory=DEPConfig)

    @classmethod
    def for_mode(cls, mode: str) -> HyperParameters:
        """depRL's H0918 values for the walker modes; tonic's MPO schedule for small Gymnasium tasks,
        where 2e5 steps before the first update would be a whole training run."""
        hparams = cls()
        if mode == "gym":
            hparams.mpo = dataclasses.replace(hparams.mpo, batch_size=100, batch_iterations=50,
                                              steps_between_batches=50, steps_before_batches=10_000, n_step=5)
        if mode == "residual":  # start at the nominal reflex controller (a ≈ 0) and explore around it
            hparams.mpo = dataclasses.replace(hparams.mpo, init_mean_scale=0.0, init_std=0.3)
        return hparams

    def validate(self) -> None:
        """ValueError naming the first hyperparameter out of its range."""
        mpo, dep = self.mpo, self.dep
        positive = {"mpo.replay_size": mpo.replay_size, "mpo.n_step": mpo.n_step, "mpo.batch_size": mpo.batch_size,
                    "mpo.batch_iterations": mpo.batch_iterations,
                    "mpo.steps_between_batches": mpo.steps_between_batches,
                    "mpo.critic_target_samples": mpo.critic_target_samples,
                    "mpo.action_samples": mpo.action_samples, "mpo.lr_actor": mpo.lr_actor,
                    "mpo.lr_critic": mpo.lr_critic, "mpo.lr_dual": mpo.lr_dual, "mpo.epsilon": mpo.epsilon,
                    "mpo.min_std": mpo.min_std, "mpo.obs_std_floor": mpo.obs_std_floor, "mpo.obs_clip": mpo.obs_clip,
                    "dep.kappa": dep.kappa, "dep.tau": dep.tau, "dep.buffer_size": dep.buffer_size,
                    "dep.s4avg": dep.s4avg, "dep.intervention_length": dep.intervention_length,
                    "dep.test_episode_every": dep.test_episode_every}
        for name, value in positive.items():
            if not value > 0:
                raise ValueError(f"{name} must be positive, got {value}")
        if not mpo.hidden_sizes or min(mpo.hidden_sizes) < 1:
            raise ValueError(f"mpo.hidden_sizes must be positive widths, got {mpo.hidden_sizes}")
        if not 0 <= mpo.discount <= 1 or not 0 < mpo.target_coeff <= 1:
            raise ValueError("mpo.discount must lie in [0, 1] and mpo.target_coeff in (0, 1]")
        if mpo.steps_before_batches < 0 or mpo.actor_delay_steps < 0 or dep.steps_dep_only < 0 or dep.time_dist < 0:
            raise ValueError("mpo.steps_before_batches, mpo.actor_delay_steps, dep.steps_dep_only and dep.time_dist "
                             "must be >= 0")
        if mpo.max_std < mpo.min_std:
            raise ValueError("mpo.max_std must be >= mpo.min_std")
        if not 0 <= dep.intervention_proba <= 1:
            raise ValueError(f"dep.intervention_proba must lie in [0, 1], got {dep.intervention_proba}")
        if dep.buffer_size < dep.tau + dep.time_dist + 1:
            raise ValueError("dep.buffer_size must hold tau + time_dist + 1 sensor values")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> HyperParameters:
        """TypeError (as for any unknown field) when a saved run used a retired option."""
        mpo = dict(data.get("mpo", {}))
        for name, off in RETIRED_MPO_OPTIONS.items():
            if name in mpo and mpo.pop(name) != off:
                raise TypeError(f"it was trained with mpo.{name}, which this version no longer has "
                                "(git tag options-before-cleanup does)")
        return cls(mpo=MPOConfig(**mpo), dep=DEPConfig(**data.get("dep", {})))

    def override(self, assignment: str) -> None:
        """Apply one `SECTION.NAME=VALUE` (e.g. `mpo.batch_size=100`), converting VALUE to the field's type."""
        name, sep, text = assignment.partition("=")
        section_name, dot, field_name = name.strip().partition(".")
        if not sep or not dot:
            raise ValueError(f"expected SECTION.NAME=VALUE, got {assignment!r}")
        section = {"mpo": self.mpo, "dep": self.dep}.get(section_name)
        if section is None:
            raise ValueError(f"unknown section {section_name!r} (known: mpo, dep)")
        fields = {f.name: f for f in dataclasses.fields(section)}
        if field_name not in fields:
            raise ValueError(f"unknown hyperparameter {section_name}.{field_name} (known: {', '.join(fields)})")
        current = getattr(section, field_name)
        setattr(section, field_name, _convert(text.strip(), current, f"{section_name}.{field_name}"))


def _convert(text: str, current: Any, name: str) -> Any:
    try:
        if isinstance(current, bool):
            if text.lower() in ("1", "true", "yes", "on"):
                return True
            if text.lower() in ("0", "false", "no", "off"):
                return False
            raise ValueError
        if isinstance(current, int):
            value = float(text)  # accept 2e5
            if value != int(value):
                raise ValueError
            return int(value)
        if isinstance(current, float):
            return float(text)
        if isinstance(current, tuple):
            return tuple(int(part) for part in text.split(","))
    except ValueError:
        raise ValueError(f"{name}={text!r}: expected a value like {current!r}") from None
    return text
