"""Replay buffer with n-step returns that never cross an episode boundary.

Each env keeps a window of its last n transitions. A transition leaves the window (into the ring
buffer) when n newer steps have been seen, or when its episode ends; it is stored as

    (s_t, a_t, R = sum_{i<k} gamma^i r_{t+i}, s_{t+k}, discount = gamma^k * (1 - terminated_{t+k-1}))

with k <= n. A fall (termination) zeroes the bootstrap; a time limit (truncation) bootstraps from the
true final observation, which the caller passes as `next_obs` (gymnasium's `final_obs`).
"""

from __future__ import annotations

import numpy as np


class ReplayBuffer:
    def __init__(self, capacity: int, obs_dim: int, act_dim: int, n_envs: int, n_step: int = 1,
                 discount: float = 0.99):
        if capacity < 1 or n_step < 1 or n_envs < 1:
            raise ValueError("capacity, n_step and n_envs must be positive")
        self.capacity = capacity
        self.n_step = n_step
        self.discount = discount
        self.obs = np.zeros((capacity, obs_dim), np.float32)
        self.actions = np.zeros((capacity, act_dim), np.float32)
        self.rewards = np.zeros(capacity, np.float32)
        self.next_obs = np.zeros((capacity, obs_dim), np.float32)
        self.discounts = np.zeros(capacity, np.float32)
        self.size = 0
        self.index = 0  # next slot to write
        # per-env windows of not-yet-complete n-step transitions
        self.window_obs = np.zeros((n_envs, n_step, obs_dim), np.float32)
        self.window_actions = np.zeros((n_envs, n_step, act_dim), np.float32)
        self.window_rewards = np.zeros((n_envs, n_step), np.float64)
        self.window_len = np.zeros(n_envs, np.int64)

    def __len__(self) -> int:
        return self.size

    def store(self, obs: np.ndarray, actions: np.ndarray, rewards: np.ndarray, next_obs: np.ndarray,
              terminated: np.ndarray, ended: np.ndarray) -> None:
        """One vector step: arrays with a leading env axis. `ended` = terminated or truncated."""
        terminated = np.asarray(terminated, bool)
        ended = np.asarray(ended, bool) | terminated
        if self.n_step == 1:  # the common case, without the per-env windows
            self._write(obs, actions, rewards, next_obs, self.discount * (1.0 - terminated))
            return
        for env in range(len(obs)):
            self._store_one(env, obs[env], actions[env], float(rewards[env]), next_obs[env],
                            bool(terminated[env]), bool(ended[env]))

    def _store_one(self, env, obs, action, reward, next_obs, terminated, ended) -> None:
        length = self.window_len[env]
        self.window_obs[env, length] = obs
        self.window_actions[env, length] = action
        self.window_rewards[env, length] = reward
        length += 1
        # returns of every window entry up to the newest step: entry j has horizon length - j
        horizons = length - np.arange(length)
        powers = self.discount ** np.arange(length)
        returns = np.array([np.dot(self.window_rewards[env, j:length], powers[: length - j]) for j in range(length)])
        bootstrap = 0.0 if terminated else 1.0
        if ended:
            emit = np.arange(length)
        elif length == self.n_step:
            emit = np.arange(1)
        else:
            self.window_len[env] = length
            return
        self._write(self.window_obs[env, emit], self.window_actions[env, emit], returns[emit],
                    np.repeat(next_obs[None], len(emit), axis=0), self.discount ** horizons[emit] * bootstrap)
        if ended:
            self.window_len[env] = 0
        else:  # slide the window by one
            self.window_obs[env, :-1] = self.window_obs[env, 1:].copy()
            self.window_actions[env, :-1] = self.window_actions[env, 1:].copy()
            self.window_rewards[env, :-1] = self.window_rewards[env, 1:].copy()
            self.window_len[env] = length - 1

    def _write(self, obs, actions, rewards, next_obs, discounts) -> None:
        count = len(obs)
        slots = (self.index + np.arange(count)) % self.capacity
        self.obs[slots] = obs
        self.actions[slots] = actions
        self.rewards[slots] = rewards
        self.next_obs[slots] = next_obs
        self.discounts[slots] = discounts
        self.index = int((self.index + count) % self.capacity)
        self.size = min(self.size + count, self.capacity)

    def sample(self, batch_size: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
        rows = rng.integers(0, self.size, size=batch_size)
        return {"obs": self.obs[rows], "actions": self.actions[rows], "rewards": self.rewards[rows],
                "next_obs": self.next_obs[rows], "discounts": self.discounts[rows]}

    def transitions(self) -> dict[str, np.ndarray]:
        """All stored transitions, oldest first (for tests and inspection)."""
        order = (np.arange(self.size) + (self.index if self.size == self.capacity else 0)) % self.capacity
        return {"obs": self.obs[order], "actions": self.actions[order], "rewards": self.rewards[order],
                "next_obs": self.next_obs[order], "discounts": self.discounts[order]}

    def clear_windows(self) -> None:
        """Drop unfinished n-step windows (the envs are about to be reset, e.g. after a resume)."""
        self.window_len[:] = 0

    def state_dict(self) -> dict:
        keys = ("obs", "actions", "rewards", "next_obs", "discounts")
        state = {key: getattr(self, key)[: self.size].copy() for key in keys}
        state.update(size=self.size, index=self.index, capacity=self.capacity)
        return state

    def load_state_dict(self, state: dict) -> None:
        if state["capacity"] != self.capacity:
            raise ValueError(f"replay capacity {state['capacity']} in the checkpoint, {self.capacity} configured")
        for key in ("obs", "actions", "rewards", "next_obs", "discounts"):
            getattr(self, key)[: state["size"]] = state[key]
        self.size = int(state["size"])
        self.index = int(state["index"])
        self.clear_windows()
