"""The paper's reward (§3.5), every term reported separately.

r = w_v r_v − λ_grf c_grf − λ_e c_e − λ_m c_m − λ_q c_q − λ_θ c_θ − λ_θ̇ c_θ̇ − λ_com c_com − λ_Δp c_Δp

The five terms shared with the reference gym (sconegym H0918) use its coefficients; the four the paper adds have
no published coefficients, so ours are documented choices sized to cost about 1 % of the speed reward at typical
deviations (θ − θ* ≈ 0.1 rad, θ̇ ≈ 0.5 rad/s, v_y ≈ 0.2 m/s, a residual change of 0.5).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

TERMS = ("speed", "grf", "excitation_change", "muscle_count", "joint_limit", "pitch", "pitch_rate",
         "vertical_com_velocity", "residual_change")


@dataclass
class RewardWeights:
    speed: float = 10.0  # w_v (reference gym: vel_coeff 10)
    grf: float = 0.07281  # λ_grf (reference gym registration; depRL's yaml uses 0.17281)
    excitation_change: float = 0.097  # λ_e (smooth_coeff)
    muscle_count: float = 1.57929  # λ_m (nmuscle_coeff)
    joint_limit: float = 0.1307  # λ_q (joint_limit_coeff)
    pitch: float = 10.0  # λ_θ (ours)
    pitch_rate: float = 0.5  # λ_θ̇ (ours)
    vertical_com_velocity: float = 2.0  # λ_com (ours)
    residual_change: float = 5.0  # λ_Δp (ours)
    grf_threshold_bw: float = 1.2  # c_grf = [L_c − 1.2]_+
    activation_threshold: float = 0.15  # c_m counts muscles with activation above this
    target_pitch: float = -0.105  # θ* (rad): the controller's trunk target, about 6° forward lean
    # k in r_v = exp(−k (v − v*)²) (s²/m²). The paper's k is 1, which makes r_v very flat: 0.1 m/s too slow
    # costs 1 % of it. A larger k is a documented training choice (docs/TRAINING.md), not the paper's reward
    speed_sharpness: float = 1.0
    # 1: r_v = exp(−k (v − v*)²) above the target too, so overshooting the speed costs reward (a training
    # choice; the paper's r_v is 1 at or above the target, and a policy exploring widely runs away faster)
    speed_two_sided: float = 0.0

    def as_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_mapping(cls, values: dict) -> RewardWeights:
        unknown = sorted(set(values) - set(cls.__dataclass_fields__))
        if unknown and set(unknown) <= {"mean_speed", "mean_speed_window_s"}:
            raise ValueError("the mean_speed reward term was removed (measured not to help; git tag "
                             "options-before-cleanup has it)")
        if unknown:
            raise ValueError(f"unknown reward coefficient(s): {', '.join(unknown)}; known: "
                             f"{', '.join(cls.__dataclass_fields__)}")
        return cls(**{k: float(v) for k, v in values.items()})


def speed_reward(vx: float, target: float, sharpness: float = 1.0, two_sided: bool = False) -> float:
    """r_v = exp(−k (v − v*)²) below the target, 1 at or above it (the paper: k = 1); with `two_sided` the
    exponential on both sides."""
    return 1.0 if vx >= target and not two_sided else math.exp(-sharpness * (vx - target) ** 2)


def reward_terms(w: RewardWeights, *, vx: float, target_speed: float, contact_load: float,
                 excitation: np.ndarray, prev_excitation: np.ndarray, activation: np.ndarray, action_dim: int,
                 limit_torques: np.ndarray, pitch: float, pitch_rate: float, vy: float,
                 delta_p: np.ndarray | None, prev_delta_p: np.ndarray | None) -> dict[str, float]:
    """Each term already multiplied by its signed coefficient; the reward is their sum."""
    residual_change = None
    if delta_p is not None and prev_delta_p is not None and delta_p.size:
        residual_change = float(np.sum((delta_p - prev_delta_p) ** 2))
    return terms_from_sums(
        w, vx=vx, target_speed=target_speed, contact_load=contact_load,
        excitation_change=float(np.sum((excitation - prev_excitation) ** 2)), muscles=excitation.shape[0],
        active_muscles=float(np.count_nonzero(activation > w.activation_threshold)), action_dim=action_dim,
        joint_limit=float(np.mean(np.abs(limit_torques))), pitch=pitch, pitch_rate=pitch_rate, vy=vy,
        residual_change=residual_change)


def terms_from_sums(w: RewardWeights, *, vx: float, target_speed: float, contact_load: float,
                    excitation_change: float, muscles: int, active_muscles: float, action_dim: int,
                    joint_limit: float, pitch: float, pitch_rate: float, vy: float,
                    residual_change: float | None) -> dict[str, float]:
    """`reward_terms` from the sums over muscles, joints and slots it needs (a batch computes them for every env
    at once, `np.sum(..., axis=1)` rounding each row as `np.sum` rounds one): Σ(e − e_prev)², the number of
    muscles active above the threshold, mean |limit torque|, Σ(Δp − Δp_prev)² (None without residual slots)."""
    terms = {
        "speed": w.speed * speed_reward(vx, target_speed, w.speed_sharpness, w.speed_two_sided > 0),
        "grf": -w.grf * max(0.0, contact_load - w.grf_threshold_bw),
        "excitation_change": -w.excitation_change * excitation_change / muscles,
        "muscle_count": -w.muscle_count * active_muscles / action_dim,
        "joint_limit": -w.joint_limit * joint_limit,
        "pitch": -w.pitch * (pitch - w.target_pitch) ** 2,
        "pitch_rate": -w.pitch_rate * pitch_rate ** 2,
        "vertical_com_velocity": -w.vertical_com_velocity * vy ** 2,
        "residual_change": 0.0,
    }
    if residual_change is not None:
        terms["residual_change"] = -w.residual_change * residual_change / 4.0
    return terms
