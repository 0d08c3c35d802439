"""DEP (differential extrinsic plasticity, Der & Martius) exploration, batched over envs, and the
StochSwitchDep ("paper version") rule that decides when DEP instead of the policy drives the walker.

DEP sensor (depRL `muscle_states`, force_scale 0): the normalized fiber lengths l (first 18 obs entries),
rescaled per env and muscle by running extremes that persist across episodes,
    x = 2 ((l - l_min) / (l_max - l_min + 0.1) - 0.5).
Per env, with x_bar the exponential average (1/s4avg) of x, a FIFO of the last `buffer_size` x_bar, and
the fixed inverse model M = -I:
    C   = sum_{s=2}^{min(T - dt, tau) - 1} (M chi_s) v_s^T,   chi_s = x_bar[-s] - x_bar[-s-1],
                                                         v_s   = x_bar[-s-dt] - x_bar[-s-1-dt]
    C~  = kappa C_j / (||(C M^T)_j|| + 10^-reg)                           (per motor row j, "independent")
    q   = C~ x_bar,  q^ = q / (||q|| + 10^-reg),  y = clip(tanh(kappa q^ + b), -1, 1)
    b  <- b - clip(bias_rate y_prev, -0.05, 0.05) - 0.001 b
(T = number of x_bar in the FIFO, x_bar[-1] the newest.) With kappa = 1000 the output is nearly
bang-bang +-1. DEP is never reset at episode boundaries (as in the reference).
"""

from __future__ import annotations

import numpy as np

from .config import DEPConfig

BIAS_STEP_LIMIT = 0.05
BIAS_DECAY = 0.001
RANGE_MARGIN = 0.1


class DEP:
    def __init__(self, n_envs: int, n_motors: int, config: DEPConfig):
        self.config = config
        self.n_envs = n_envs
        self.n_motors = n_motors
        self.length_min = np.full((n_envs, n_motors), 100.0)
        self.length_max = np.zeros((n_envs, n_motors))
        self.history = np.zeros((config.buffer_size, n_envs, n_motors))  # ring of x_bar
        self.count = 0  # x_bar values seen (the FIFO holds min(count, buffer_size) of them)
        self.smoothed = np.zeros((n_envs, n_motors))
        self.controller = np.zeros((n_envs, n_motors, n_motors))  # C~
        self.bias = np.zeros((n_envs, n_motors))
        self.last_output = np.zeros((n_envs, n_motors))

    def sensor(self, lengths: np.ndarray) -> np.ndarray:
        """Update the running extremes with (n_envs, n_motors) fiber lengths and rescale them."""
        self.length_max = np.maximum(self.length_max, lengths)
        self.length_min = np.minimum(self.length_min, lengths)
        return 2.0 * ((lengths - self.length_min) / (self.length_max - self.length_min + RANGE_MARGIN) - 0.5)

    def step(self, lengths: np.ndarray) -> np.ndarray:
        """Learn from the newest sensor values and return the DEP action y, shape (n_envs, n_motors)."""
        config = self.config
        x = self.sensor(np.asarray(lengths, dtype=np.float64))
        if self.count == 0:
            self.smoothed = x.copy()
        else:
            self.smoothed = self.smoothed + (x - self.smoothed) / config.s4avg
        self.history[self.count % config.buffer_size] = self.smoothed
        self.count += 1
        if self.filled() > 2 + config.time_dist:
            self.controller = self._learned_controller()
        self.bias = (self.bias - np.clip(config.bias_rate * self.last_output, -BIAS_STEP_LIMIT, BIAS_STEP_LIMIT)
                     - BIAS_DECAY * self.bias)
        q = np.einsum("eij,ej->ei", self.controller, self.smoothed)
        q_hat = q / (np.linalg.norm(q, axis=1, keepdims=True) + 10.0**-config.regularization)
        self.last_output = np.clip(np.tanh(config.kappa * q_hat + self.bias), -1.0, 1.0)
        return self.last_output.copy()

    def filled(self) -> int:
        return min(self.count, self.config.buffer_size)

    def recent(self, lag):
        """x_bar[-lag] for an int or an array of lags: lag 1 is the newest entry."""
        return self.history[(self.count - np.asarray(lag)) % self.config.buffer_size]

    def _learned_controller(self) -> np.ndarray:
        config = self.config
        dt = config.time_dist
        lags = np.arange(2, min(self.filled() - dt, config.tau))
        chi = self.recent(lags) - self.recent(lags + 1)  # (lags, envs, motors)
        v = self.recent(lags + dt) - self.recent(lags + 1 + dt)
        model_chi = -chi  # M = -I
        c = np.einsum("sei,sej->eij", model_chi, v)
        # "independent" normalization: rows of C M^T (= -C) scaled to norm kappa
        row_norm = np.linalg.norm(c, axis=2, keepdims=True)
        return config.kappa * c / (row_norm + 10.0**-config.regularization)

    def state_dict(self) -> dict:
        keys = ("length_min", "length_max", "history", "count", "smoothed", "controller", "bias", "last_output")
        return {key: np.copy(getattr(self, key)) if key != "count" else self.count for key in keys}

    def load_state_dict(self, state: dict) -> None:
        for key, value in state.items():
            setattr(self, key, int(value) if key == "count" else np.array(value, dtype=np.float64))


class DEPSwitch:
    """Which controller acts this step (one decision for all envs, as in the reference).

    - total steps <= steps_dep_only: DEP only (pre-fills the replay buffer);
    - a "greedy" episode (finished episodes % test_episode_every == 0): the policy, DEP not stepped;
    - otherwise the policy acts while DEP keeps learning from the trajectory, and with probability
      intervention_proba an intervention starts: DEP acts for exactly intervention_length steps.
    """

    DEP = "dep"
    POLICY = "policy"  # policy acts, DEP learns alongside (its output discarded)
    POLICY_ONLY = "policy_only"  # greedy episode: DEP not stepped

    def __init__(self, config: DEPConfig, rng: np.random.Generator):
        self.config = config
        self.rng = rng
        self.since_intervention = 500  # past intervention_length: the policy goes first

    def choose(self, total_steps: int, finished_episodes: int) -> str:
        config = self.config
        if total_steps <= config.steps_dep_only:
            return self.DEP
        if finished_episodes % config.test_episode_every == 0:
            return self.POLICY_ONLY
        if self.since_intervention < config.intervention_length:
            self.since_intervention += 1
            return self.DEP
        if self.rng.random() < config.intervention_proba:
            self.since_intervention = 0
        return self.POLICY

    def state_dict(self) -> dict:
        return {"since_intervention": self.since_intervention}

    def load_state_dict(self, state: dict) -> None:
        self.since_intervention = int(state["since_intervention"])
