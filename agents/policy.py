"""A trained policy, ready to act: `load_policy(RUN_DIR, checkpoint file or shipped bundle) -> Policy`.

`Policy.act` is the deterministic evaluation policy: the Gaussian's mean, mapped into the env's action
space exactly as during training. For the walker that is the action `reflexdsl walk --policy` feeds to
the env built from `Policy.config` (mode, topology, params, speed). A shipped policy folder is a bundle
(agents/bundle.py): its config's params is the bundle's own nominal copy, whatever its checkpoint recorded, and
its topology is checked against the structure hash and residual slots it was trained on.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import torch

from .bundle import Bundle, find_bundle
from .checkpoint import CheckpointError, list_checkpoints, load_checkpoint
from .config import HyperParameters
from .environments import ActionMap, EnvSpec
from .networks import GaussianActor
from .normalizer import ObservationNormalizer


class Policy:
    def __init__(self, actor: GaussianActor, normalizer: ObservationNormalizer | None, action_map: ActionMap,
                 spec: EnvSpec, step: int, source: Path, bundle: Bundle | None = None):
        self.actor = actor.eval()
        self.bundle = bundle  # the shipped bundle the policy came from (its nominal is spec.params), or None
        self.normalizer = normalizer
        self.action_map = action_map
        self.spec = spec
        self.step = step
        self.source = source
        self.obs_dim = actor.torso[0].in_features
        self.act_dim = actor.mean_head.out_features
        self.batched_rows = True  # act_rows: one batched forward (False once a batched row differed from `act`)
        self._checked_sizes: set[int] = set()  # the batch sizes act_rows checked against `act`

    @property
    def mode(self) -> str:
        """"residual", "direct", "dep" or "gym"."""
        return self.spec.mode

    @property
    def observation(self) -> str:
        """The walker's observation layout the policy acts on (envs/observation.py LAYOUTS): its training env's
        `observation` ("standard" when it names none, as every policy trained before the layouts)."""
        from reflexdsl.envs.observation import STANDARD

        return self.spec.env_kwargs.get("observation", STANDARD) if self.mode != "gym" else STANDARD

    @property
    def config(self) -> dict[str, Any]:
        """How to rebuild the env: mode, topology, params, speed, env_id, env_kwargs (and the step)."""
        return {**self.spec.to_dict(), "step": self.step}

    @torch.no_grad()
    def act(self, obs: np.ndarray) -> np.ndarray:
        """Deterministic action (the mean) for obs of shape (obs_dim,) -> (act_dim,), or (n, obs_dim) -> (n, act_dim)."""
        obs = np.asarray(obs, dtype=np.float32)
        single = obs.ndim == 1
        batch = obs[None] if single else obs
        if batch.ndim != 2 or batch.shape[1] != self.obs_dim:
            raise ValueError(f"expected observations of shape ({self.obs_dim},) or (n, {self.obs_dim}), "
                             f"got {obs.shape}")
        inputs = torch.from_numpy(batch)
        if self.normalizer is not None:
            inputs = self.normalizer(inputs)
        mean, _ = self.actor(inputs)
        actions = self.action_map(mean.numpy())
        return actions[0] if single else actions

    @torch.no_grad()
    def act_rows(self, obs: np.ndarray) -> np.ndarray:
        """`act` of every row of obs (n, obs_dim) in one forward, each row bit-identical to `act(obs[i])`.

        `act` on a batch is not: torch's matrix product (MKL) rounds an (n, k) @ (k, m) product differently from
        the (1, k) @ (k, m) product of one observation (every row, in the last bits: up to 3e-8 in the shipped
        policy's actions, measured), and an episode carries it into its results (25 s walks of the shipped policy:
        returns off by up to 4e-4 of 6690, distances by up to 7 µm; small, but not the same). A batched product of
        n (1, k) @ (k, m) products (`baddbmm`) takes the one-row path row by row. Each batch size is checked once
        against `act` row by row; should a row ever differ (another BLAS, another CPU), this policy acts row by
        row from then on (`batched_rows` False)."""
        obs = np.asarray(obs, dtype=np.float32)
        if obs.ndim != 2 or obs.shape[1] != self.obs_dim:
            raise ValueError(f"expected observations of shape (n, {self.obs_dim}), got {obs.shape}")
        n = len(obs)
        if n <= 1 or not self.batched_rows:
            return np.stack([self.act(row) for row in obs]) if n else np.zeros((0, self.act_dim))
        actions = self._one_row_products(obs)
        if n not in self._checked_sizes:
            single = np.stack([self.act(row) for row in obs])
            if actions is None or not np.array_equal(actions, single):
                self.batched_rows = False
                return single
            self._checked_sizes.add(n)
        return actions

    def _one_row_products(self, obs: np.ndarray) -> np.ndarray | None:
        """The mean actions of (n, obs_dim) observations, every layer as n one-row products (see `act_rows`);
        None for an actor that is not Linear and ReLU layers."""
        n = len(obs)
        hidden = torch.from_numpy(obs)
        if self.normalizer is not None:
            hidden = self.normalizer(hidden)
        hidden = hidden[:, None, :]
        for layer in (*self.actor.torso, self.actor.mean_head):
            if isinstance(layer, torch.nn.Linear):
                hidden = torch.baddbmm(layer.bias.expand(n, 1, -1), hidden, layer.weight.t().expand(n, -1, -1))
            elif isinstance(layer, torch.nn.ReLU):
                hidden = torch.relu(hidden)
            else:
                return None
        return self.action_map(torch.tanh(hidden[:, 0, :]).numpy())


SHIPPED_POLICY = "policy.ckpt"  # the checkpoint of a shipped policy folder (policies/NAME/policy.ckpt)


def resolve_checkpoint(path: str | Path) -> Path:
    """A checkpoint file, a run folder's newest checkpoint, or a shipped policy folder's policy.ckpt."""
    path = Path(path)
    if path.is_dir():
        found = list_checkpoints(path)
        if found:
            return found[-1][1]
        if (path / SHIPPED_POLICY).is_file():
            return path / SHIPPED_POLICY
        raise CheckpointError(f"no checkpoint in {path / 'checkpoints'} and no {SHIPPED_POLICY} in {path}")
    if not path.exists():
        raise CheckpointError(f"no such policy file or run folder: {path}")
    return path


def load_policy(path: str | Path) -> Policy:
    """Load the deterministic policy from a run folder (its newest checkpoint), a checkpoint file, or a shipped
    bundle folder (its policy.ckpt) or a checkpoint inside one.

    A bundle's policy runs on the bundle's nominal copy (`config["params"]`) and on its topology once that is
    checked (structure hash, residual slots); a run folder's or a loose checkpoint's on the files its training
    config names. Raises CheckpointError (with a message for the user) for a missing, corrupt or foreign file, for
    a payload whose config or arrays are not what a policy of this version holds (check_policy_payload), and
    BundleError (a CheckpointError) for a bundle whose manifest, nominal copy or topology does not match.
    """
    path = Path(path)
    if not path.exists():
        raise CheckpointError(f"no such policy file or run folder: {path}")
    bundle = find_bundle(path)
    file = bundle.checkpoint_path if bundle is not None and path.is_dir() else resolve_checkpoint(path)
    payload = load_checkpoint(file)
    hparams, spec = check_policy_payload(payload, file)
    if bundle is not None:
        spec = bundle_spec(bundle, spec)
    obs_dim, act_dim = payload["obs_dim"], payload["act_dim"]
    try:
        config = hparams.mpo
        actor = GaussianActor(obs_dim, act_dim, config.hidden_sizes, config.min_std, config.max_std,
                                       config.init_mean_scale, config.initial_stds(act_dim))
        actor.load_state_dict(payload["agent"]["actor"])
        normalizer = None
        if config.normalize_actor:
            normalizer = ObservationNormalizer(obs_dim, config.obs_std_floor, config.obs_clip)
            normalizer.load_state_dict(payload["agent"]["normalizer"])
        action_map = ActionMap.from_dict(payload["action_map"])
    except (KeyError, TypeError, ValueError, RuntimeError) as exc:
        raise CheckpointError(f"{file} does not hold a policy this version can read: {_first_line(exc)}") from None
    return Policy(actor, normalizer, action_map, spec, payload["counters"]["steps"], file, bundle)


def bundle_spec(bundle: Bundle, spec: EnvSpec) -> EnvSpec:
    """The env spec a bundle's checkpoint runs in: the bundle's topology (checked) and nominal copy (none for a
    policy on the muscles)."""
    import dataclasses

    if spec.mode != bundle.mode:
        raise CheckpointError(f"{bundle.folder}: the bundle holds a {bundle.mode} policy, its checkpoint a "
                              f"{spec.mode!r} one", hint="a policy folder is written by tools/ship_policy.py; "
                                                         "do not edit its files")
    topology = bundle.check_topology()
    nominal = bundle.nominal_path
    return dataclasses.replace(spec, topology=str(topology), params=None if nominal is None else str(nominal))


MAX_DIM = 100_000  # observations or actions: far beyond any env here
NORMALIZER_KEYS = {"std_floor", "clip", "count", "mean", "m2", "pending_count", "pending_mean", "pending_m2"}


def check_policy_payload(payload: Any, file: Path) -> tuple[HyperParameters, EnvSpec]:
    """(hyperparameters, env spec) of a checkpoint payload after checking every part a policy is built from:
    the env and hyperparameter config (types and ranges, agents/config.py and environments.check_spec), the
    dimensions, the counters, the action map, and the actor's and normalizer's arrays (tensors of finite
    numbers; the normalizer's of the observation's length). CheckpointError (exit 1) naming the first problem."""
    from .environments import check_spec

    def bad(problem: str):
        return CheckpointError(f"{file} does not hold a policy this version can read: {problem}",
                               hint="a policy folder is written by `reflexdsl train`; do not edit its files")

    if not isinstance(payload, dict):
        raise bad(f"the payload is a {type(payload).__name__}, not a checkpoint")
    missing = sorted({"env", "hyperparameters", "obs_dim", "act_dim", "action_map", "counters", "agent"}
                     - payload.keys())
    if missing:
        raise bad(f"no {', '.join(missing)}")
    dims = {}
    for name in ("obs_dim", "act_dim"):
        value = payload[name]
        if not isinstance(value, int) or isinstance(value, bool) or not 1 <= value <= MAX_DIM:
            raise bad(f"{name} must be a whole number in [1, {MAX_DIM}], got {value!r}")
        dims[name] = value
    for name in ("env", "hyperparameters", "counters", "action_map", "agent"):
        if not isinstance(payload[name], dict):
            raise bad(f"{name} must be a mapping, got {type(payload[name]).__name__}")
    try:
        spec = EnvSpec.from_dict(payload["env"])
        check_spec(spec)
    except (TypeError, ValueError) as exc:
        raise bad(f"env: {_first_line(exc)}") from None
    try:
        sections = payload["hyperparameters"]
        if not all(isinstance(sections.get(k, {}), dict) for k in ("mpo", "dep")):
            raise ValueError("mpo and dep must be mappings")
        hparams = HyperParameters.from_dict(sections)
        hparams.validate()
    except (TypeError, ValueError) as exc:
        raise bad(f"hyperparameters: {_first_line(exc)}") from None
    steps = payload["counters"].get("steps")
    if not isinstance(steps, int) or isinstance(steps, bool) or steps < 0:
        raise bad(f"counters.steps must be a whole number >= 0, got {steps!r}")
    action_map = payload["action_map"]
    if action_map.get("kind") not in ("affine", "clip"):
        raise bad(f"action_map.kind must be affine or clip, got {action_map.get('kind')!r}")
    for name in ("low", "high"):
        bounds = action_map.get(name)
        if (not isinstance(bounds, list) or len(bounds) != dims["act_dim"]
                or not all(isinstance(b, int | float) and not isinstance(b, bool) and not math.isnan(b)
                           for b in bounds)):
            raise bad(f"action_map.{name} must be {dims['act_dim']} numbers")
    agent = payload["agent"]
    actor = agent.get("actor")
    if not isinstance(actor, dict) or not actor:
        raise bad("agent.actor must be the actor's weights")
    for key, tensor in actor.items():
        if not isinstance(tensor, torch.Tensor) or not tensor.is_floating_point() or not torch.isfinite(tensor).all():
            raise bad(f"agent.actor.{key} must be a tensor of finite numbers")
    mpo = hparams.mpo
    with torch.random.fork_rng(devices=[]):  # the global RNG stays as it was (a resumed run is bit-identical)
        reference = GaussianActor(dims["obs_dim"], dims["act_dim"], mpo.hidden_sizes, mpo.min_std, mpo.max_std)
    shapes = {key: tuple(t.shape) for key, t in reference.state_dict().items()}
    if {key: tuple(t.shape) for key, t in actor.items()} != shapes:
        raise bad(f"agent.actor does not match its own config (hidden_sizes {list(mpo.hidden_sizes)}, "
                  f"{dims['obs_dim']} observations, {dims['act_dim']} actions)")
    if hparams.mpo.normalize_actor:
        state = agent.get("normalizer")
        if not isinstance(state, dict) or set(state) != NORMALIZER_KEYS:
            raise bad(f"agent.normalizer must hold {', '.join(sorted(NORMALIZER_KEYS))}")
        for key, value in state.items():
            if key in ("mean", "m2", "pending_mean", "pending_m2"):
                ok = (isinstance(value, np.ndarray) and value.shape == (dims["obs_dim"],)
                      and value.dtype.kind == "f" and np.isfinite(value).all())
                what = f"{dims['obs_dim']} finite numbers"
            else:
                ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value) \
                    and value >= 0
                what = "a finite number >= 0"
            if not ok:
                raise bad(f"agent.normalizer.{key} must be {what}")
    return hparams, spec


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return text[0][:300] if text else type(exc).__name__
