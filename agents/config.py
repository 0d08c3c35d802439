"""Every MPO and DEP hyperparameter in one place, with the reference values (depRL's H0918 walk config).

The defaults are what depRL trains sconegym's H0918 walker with (vendored tonic MPO, no `mpo_args`),
listed with their depRL sources in docs/TRAINING.md ("MPO as implemented", "DEP"). Where we deviate, the
field's comment says why.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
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
# how the K envs step (agents/environments.py make_vector_env) and the learner's torch device ("auto": cuda when
# torch finds one, else cpu); torch-free here too, for the CLI's --vector and --device choices and recipes
VECTORIZATIONS = ("sync", "async", "batch", "ray")
DEVICES = ("cpu", "cuda", "auto")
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
    # per-action factors on init_std, one per action (() = 1 for every action): less exploration where the
    # walker cannot take it. With epsilon_std tiny the std stays near its start, so this sets exploration per
    # slot for the whole run (the residual walker's a2 = st.iliopsoas.L0: docs/TRAINING.md)
    init_std_scales: tuple[float, ...] = ()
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
        if isinstance(self.init_std_scales, list):  # from a saved config.json
            self.init_std_scales = tuple(self.init_std_scales)

    def initial_stds(self, act_dim: int) -> list[float] | None:
        """The initial std of each action, or None (the random head's); ValueError when the scales do not
        fit the action count."""
        if self.init_std is None:
            return None
        scales = self.init_std_scales or (1.0,) * act_dim
        if len(scales) != act_dim:
            raise ValueError(f"mpo.init_std_scales has {len(scales)} values for {act_dim} actions")
        return [self.init_std * float(k) for k in scales]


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
        """ValueError naming the first hyperparameter of the wrong type or out of its range (LIMITS: finite
        numbers, whole numbers where the field is an int, maxima that keep the allocations in memory)."""
        mpo, dep = self.mpo, self.dep
        fields = [(f"{section_name}.{f.name}", getattr(section, f.name), _hints(type(section))[f.name])
                  for section_name, section in (("mpo", mpo), ("dep", dep)) for f in dataclasses.fields(section)]
        for name, value, hint in fields:
            _check_type(name, value, hint)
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
        for name, value, _ in fields:
            _check_limits(name, value, LIMITS.get(name))
        if not mpo.hidden_sizes or min(mpo.hidden_sizes) < 1:
            raise ValueError(f"mpo.hidden_sizes must be positive widths, got {mpo.hidden_sizes}")
        if len(mpo.hidden_sizes) > MAX_HIDDEN_LAYERS or max(mpo.hidden_sizes) > MAX_HIDDEN_WIDTH:
            raise ValueError(f"mpo.hidden_sizes: at most {MAX_HIDDEN_LAYERS} layers of at most {MAX_HIDDEN_WIDTH} "
                             f"units, got {mpo.hidden_sizes}")
        if not 0 <= mpo.discount <= 1 or not 0 < mpo.target_coeff <= 1:
            raise ValueError("mpo.discount must lie in [0, 1] and mpo.target_coeff in (0, 1]")
        if mpo.steps_before_batches < 0 or mpo.actor_delay_steps < 0 or dep.steps_dep_only < 0 or dep.time_dist < 0:
            raise ValueError("mpo.steps_before_batches, mpo.actor_delay_steps, dep.steps_dep_only and dep.time_dist "
                             "must be >= 0")
        if mpo.max_std < mpo.min_std:
            raise ValueError("mpo.max_std must be >= mpo.min_std")
        if mpo.init_std is not None and not mpo.min_std <= mpo.init_std <= mpo.max_std:
            raise ValueError(f"mpo.init_std must lie in [mpo.min_std, mpo.max_std] = [{mpo.min_std:g}, "
                             f"{mpo.max_std:g}], got {mpo.init_std}")
        if mpo.init_std_scales:
            if mpo.init_std is None:
                raise ValueError("mpo.init_std_scales scales mpo.init_std: set mpo.init_std too")
            stds = [mpo.init_std * k for k in mpo.init_std_scales]
            if not all(mpo.min_std <= v <= mpo.max_std for v in stds):
                raise ValueError(f"mpo.init_std x mpo.init_std_scales must lie in [mpo.min_std, mpo.max_std] = "
                                 f"[{mpo.min_std:g}, {mpo.max_std:g}], got {', '.join(f'{v:g}' for v in stds)}")
        rows = mpo.batch_size * max(mpo.action_samples, mpo.critic_target_samples)
        if rows > MAX_SAMPLE_ROWS:
            raise ValueError(f"mpo.batch_size x mpo.action_samples (or critic_target_samples) = {rows} network "
                             f"inputs per update; at most {MAX_SAMPLE_ROWS} fit in memory")
        if not 0 <= dep.intervention_proba <= 1:
            raise ValueError(f"dep.intervention_proba must lie in [0, 1], got {dep.intervention_proba}")
        if dep.buffer_size < dep.tau + dep.time_dist + 1:
            raise ValueError("dep.buffer_size must hold tau + time_dist + 1 sensor values")

    def to_dict(self) -> dict[str, Any]:
        data = dataclasses.asdict(self)
        if not self.mpo.init_std_scales:  # off: a recorded config reads as it did before the option existed
            data["mpo"].pop("init_std_scales")
        return data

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
        hint = _hints(type(section))[field_name]
        setattr(section, field_name, _convert(text.strip(), current, f"{section_name}.{field_name}", hint))


def _convert(text: str, current: Any, name: str, hint: Any = None) -> Any:
    """VALUE of `--set` as the field's type (its annotation `hint`; else the type of its current value)."""
    shown = text if len(text) <= 40 else f"{text[:20]}…({len(text)} characters)"
    kind = _base_type(hint) if hint is not None else type(current)
    try:
        if hint is not None and _optional(hint) and text.lower() in ("none", "null"):
            return None
        if kind is bool:
            if text.lower() in ("1", "true", "yes", "on"):
                return True
            if text.lower() in ("0", "false", "no", "off"):
                return False
            raise ValueError
        if kind is int:
            return _whole(text)
        if kind is float:
            value = float(text)
            if not math.isfinite(value):
                raise ValueError(f"{name}={shown!r}: expected a finite number")
            return value
        if kind is tuple:
            inner = text.strip("()[] ")
            if not inner:
                return ()
            parts = inner.split(",")
            if _element_type(hint) is float:
                values = tuple(float(part) for part in parts)
                if not all(math.isfinite(v) for v in values):
                    raise ValueError(f"{name}={shown!r}: expected finite numbers")
                return values
            return tuple(_whole(part) for part in parts)
    except (ValueError, OverflowError) as exc:
        if str(exc).startswith(name):
            raise
        like = "a number, or none" if current is None else repr(current)
        raise ValueError(f"{name}={shown!r}: expected a value like {like}") from None
    return text


def _whole(text: str) -> int:
    """A whole number (2e5 accepted), never inf or NaN; ValueError otherwise."""
    text = text.strip()
    if len(text) > 40:  # far beyond every limit; and int() of thousands of digits is slow
        raise ValueError(text)
    try:
        return int(text)
    except ValueError:
        value = float(text)  # accept 2e5
        if not math.isfinite(value) or value != int(value):
            raise ValueError(text) from None
        return int(value)


# what a hyperparameter may be, beyond its type: (min, max) for numbers (None: unbounded on that side). The
# maxima protect the machine: replay_size and the sample counts size arrays allocated at start, n_step the
# per-env windows of the replay, dep.buffer_size DEP's sensor history; the step counts are far beyond any run
MAX_STEPS = 10**12
MAX_REPLAY = 10_000_000  # transitions (~10 GB for the walker's observations; the default is 1e6)
MAX_HIDDEN_LAYERS, MAX_HIDDEN_WIDTH = 8, 4096
MAX_SAMPLE_ROWS = 2**20  # batch_size x samples: the rows of one network pass in an update (default 256 x 20)
LIMITS: dict[str, tuple[float | None, float | None]] = {
    "mpo.min_std": (0, 100), "mpo.max_std": (0, 100), "mpo.init_std": (0, 100),
    "mpo.init_mean_scale": (0, 100), "mpo.obs_std_floor": (0, None), "mpo.obs_clip": (0, None),
    "mpo.replay_size": (1, MAX_REPLAY), "mpo.n_step": (1, 1000), "mpo.discount": (0, 1),
    "mpo.batch_size": (1, 65_536), "mpo.batch_iterations": (1, 1_000_000),
    "mpo.steps_between_batches": (1, MAX_STEPS), "mpo.steps_before_batches": (0, MAX_STEPS),
    "mpo.actor_delay_steps": (0, MAX_STEPS),
    "mpo.lr_actor": (0, 1), "mpo.lr_critic": (0, 1), "mpo.lr_dual": (0, 1), "mpo.target_coeff": (0, 1),
    "mpo.critic_target_samples": (1, 10_000), "mpo.action_samples": (1, 10_000),
    "mpo.epsilon": (0, None), "mpo.epsilon_penalty": (0, None), "mpo.epsilon_mean": (0, None),
    "mpo.epsilon_std": (0, None),
    "mpo.init_log_temperature": (-100, 100), "mpo.init_log_penalty_temperature": (-100, 100),
    "mpo.init_log_alpha_mean": (-100, 100), "mpo.init_log_alpha_std": (-100, 100), "mpo.min_log_dual": (-100, 100),
    "dep.kappa": (0, None), "dep.tau": (1, 100_000), "dep.time_dist": (0, 100_000), "dep.bias_rate": (0, None),
    "dep.buffer_size": (1, 200_000), "dep.s4avg": (0, None), "dep.regularization": (0, 300),
    "dep.intervention_proba": (0, 1), "dep.intervention_length": (1, MAX_STEPS),
    "dep.test_episode_every": (1, MAX_STEPS), "dep.steps_dep_only": (0, MAX_STEPS),
}


def _check_type(name: str, value: Any, hint: Any) -> None:
    """ValueError unless `value` is of the annotation's type: an int for an int field, a finite number for a
    float field, true/false for a bool, a tuple of whole numbers for hidden_sizes."""
    if value is None and _optional(hint):
        return
    kind = _base_type(hint)
    if kind is bool:
        ok = isinstance(value, bool)
    elif kind is int:
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif kind is float:
        ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
    elif kind is tuple and _element_type(hint) is float:
        ok = isinstance(value, tuple) and all(isinstance(v, int | float) and not isinstance(v, bool)
                                              and math.isfinite(v) and v > 0 for v in value)
    elif kind is tuple:
        ok = isinstance(value, tuple) and all(isinstance(v, int) and not isinstance(v, bool) for v in value)
    else:
        ok = True
    if not ok:
        expected = {bool: "true or false", int: "a whole number", float: "a finite number",
                    tuple: "a list of positive numbers" if _element_type(hint) is float
                    else "a list of whole numbers"}.get(kind, "a value")
        raise ValueError(f"{name} must be {expected}, got {value!r}")


def _check_limits(name: str, value: Any, limits: tuple | None) -> None:
    if limits is None or value is None or isinstance(value, bool | tuple):
        return
    lo, hi = limits
    if (lo is not None and value < lo) or (hi is not None and value > hi):
        if lo is not None and hi is not None:
            bounds = f"in [{lo:g}, {hi:g}]"
        else:
            bounds = f">= {lo:g}" if lo is not None else f"<= {hi:g}"
        raise ValueError(f"{name} must be {bounds}, got {value!r}")


def _hints(cls) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _optional(hint: Any) -> bool:
    return typing.get_origin(hint) in (typing.Union, types.UnionType) and type(None) in typing.get_args(hint)


def _element_type(hint: Any) -> Any:
    """The element type of a tuple annotation (tuple[float, ...] -> float)."""
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        (hint,) = [a for a in typing.get_args(hint) if a is not type(None)]
    args = typing.get_args(hint)
    return args[0] if args else None


def _base_type(hint: Any) -> Any:
    """int, float, bool, str or tuple for the annotations the config dataclasses use."""
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        (hint,) = [a for a in typing.get_args(hint) if a is not type(None)]
    return typing.get_origin(hint) or hint
