"""The walker's vector env against one WalkEnv per env, env by env and bit for bit (`np.array_equal` on the
observations, rewards, terminations, truncations and every info value, every step): per-env parameters, weakness,
pushes, noise, swapped legs, randomization, an env that falls early, residual and direct actions; the two
autoreset modes, refilling an env with another episode, recording; and the inputs it refuses."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

from reflexdsl.envs import make_vector
from reflexdsl.envs.model import load_body
from reflexdsl.envs.walker import Push

OBS_DIM = load_body("H0918").observation.dim

DISABLED, NEXT_STEP = AutoresetMode.DISABLED, AutoresetMode.NEXT_STEP
PER_ENV = [  # what differs env by env; with the test parameters (params_path) the walker falls at about 2 s
    {},
    {"weakness": {"soleus_r": 0.7, "vasti_l": 0.85}, "position_noise": 0.02, "velocity_noise": 0.1},
    {"pushes": [Push(400.0, start_s=0.3, duration_s=0.2)], "swap_legs": True},  # falls early
    {"random_swap": True, "position_noise": 0.01, "velocity_noise": 0.05, "target_speed": 1.0},
    {"randomize": {"weakness": {"soleus": [0.7, 1.0]}, "push_force_N": [50, 150], "push_probability": 1.0,
                   "push_start_s": [0.2, 0.5], "push_period_s": 0.5}},
]


@pytest.fixture(scope="module")
def walking_params(topology_path):
    """The shipped walking parameters: from their initial state the walker stays up far longer than 2 s."""
    return topology_path.with_name("h0918_rs2.speed1.2.params.json")


def singles(make_env, mode, per_env, **shared):
    return [make_env(mode, **{**shared, **o}) for o in per_env]


def actions_for(mode, rng, n, k):
    if mode == "residual":
        return rng.uniform(-1.2, 1.2, (n, k))  # beyond the box too: both clip
    if mode == "direct":
        return rng.uniform(0.0, 0.4, (n, k))
    return None


def same_info(vector_infos, e, info):
    """Env e's row of the vector infos is the single env's info dict, key by key, nothing more."""
    keys = {k for k in vector_infos if not k.startswith("_") and vector_infos[f"_{k}"][e]}
    assert keys == set(info), (keys ^ set(info))
    for key, value in info.items():
        got = vector_infos[key][e]
        if key == "phase":
            assert tuple(got.tolist()) == value
        else:
            assert got == value, (key, got, value)


def run_side_by_side(venv, envs, seeds, mode, steps, action_seed=0):
    """Reset both ways with `seeds`, step both with the same random actions until every env ended (an ended
    env of the DISABLED vector env waits), compare everything every step; returns each env's episode length."""
    n = venv.num_envs
    obs, infos = venv.reset(seed=seeds)
    for e, env in enumerate(envs):
        o, info = env.reset(seed=seeds[e])
        assert np.array_equal(o, obs[e])
        same_info(infos, e, info)
    rng = np.random.default_rng(action_seed)
    k = venv.single_action_space.shape[0]
    lengths = [None] * n
    last = obs
    for step in range(steps):
        a = actions_for(mode, rng, n, k)
        obs, rewards, terminated, truncated, infos = venv.step(a)
        for e, env in enumerate(envs):
            if lengths[e] is not None:  # ended: waits, not stepped, nothing reported
                assert np.array_equal(obs[e], last[e]) and rewards[e] == 0.0
                assert not terminated[e] and not truncated[e]
                assert not any(infos[key][e] for key in infos if key.startswith("_"))
                continue
            o, r, te, tr, info = env.step(a[e] if a is not None else np.zeros(0))
            assert np.array_equal(o, obs[e]), (e, step)
            assert r == rewards[e] and te == terminated[e] and tr == truncated[e], (e, step)
            same_info(infos, e, info)
            if te or tr:
                lengths[e] = step + 1
        last = obs
        if all(length is not None for length in lengths):
            break
    return lengths


@pytest.mark.promise("same-machine")
@pytest.mark.parametrize("mode", ["residual", "reflex"])
def test_each_env_is_its_single_env_bit_for_bit(mode, make_env, topology_path, params_path, walking_params):
    """Walking parameters for all but one env, whose test parameters make it fall at about 2 s; another falls
    after a strong push; others are truncated at 2.5 s (random residual actions topple some)."""
    per_env = [{**o, "params": walking_params} for o in PER_ENV] + [{"params": params_path}]
    venv = make_vector(mode, len(per_env), topology=topology_path, duration_s=2.5, per_env=per_env,
                       autoreset_mode=DISABLED)
    envs = singles(make_env, mode, per_env, duration_s=2.5)
    lengths = run_side_by_side(venv, envs, [11, 12, 13, 14, 15, 16], mode, steps=200)
    assert lengths[2] < 60 and 80 < lengths[5] < 100  # the pushed env and the test parameters fell
    assert lengths[0] == 100 and lengths.count(100) >= 2  # truncated at 2.5 s


def test_direct_mode_until_each_env_falls(make_env, topology_path, params_path):
    venv = make_vector("direct", len(PER_ENV), topology=topology_path, params=params_path, duration_s=3.0,
                       per_env=PER_ENV, autoreset_mode=DISABLED)
    envs = singles(make_env, "direct", PER_ENV, duration_s=3.0)
    lengths = run_side_by_side(venv, envs, [1, 2, 3, 4, 5], "direct", steps=200)
    assert all(length < 120 for length in lengths) and len(set(lengths)) > 1


def test_next_step_autoreset_continues_each_envs_generator(make_env, topology_path, params_path):
    """An env that ended is reset at the next step (reward 0, neither flag, the reset's info) from its own
    np_random, as `env.reset()` without a seed continues the single env's."""
    per_env = [{"position_noise": 0.02, "velocity_noise": 0.1}, {"pushes": [Push(400.0, 0.2, 0.2)]}]
    venv = make_vector("residual", 2, topology=topology_path, params=params_path, duration_s=0.5, per_env=per_env)
    assert venv.metadata["autoreset_mode"] == NEXT_STEP
    envs = singles(make_env, "residual", per_env, duration_s=0.5)
    obs, _ = venv.reset(seed=7)  # env e from seed 7 + e, as SyncVectorEnv seeds
    pending = [False, False]
    for e, env in enumerate(envs):
        assert np.array_equal(env.reset(seed=7 + e)[0], obs[e])
    rng = np.random.default_rng(3)
    resets = 0
    for step in range(60):
        a = rng.uniform(-1, 1, (2, 4))
        obs, rewards, terminated, truncated, infos = venv.step(a)
        for e, env in enumerate(envs):
            if pending[e]:
                o, info = env.reset()
                assert rewards[e] == 0.0 and not terminated[e] and not truncated[e]
                pending[e] = False
                resets += 1
            else:
                o, r, te, tr, info = env.step(a[e])
                assert r == rewards[e] and te == terminated[e] and tr == truncated[e]
                pending[e] = te or tr
            assert np.array_equal(o, obs[e]), (e, step)
            same_info(infos, e, info)
    assert resets >= 3


def test_same_step_autoreset_matches_gymnasiums_sync_vector_env(make_env, topology_path, params_path):
    """SAME_STEP (the trainer's mode): an ended env's row is already the next episode's first observation, and
    info["final_obs"] its last, as SyncVectorEnv(autoreset_mode=SAME_STEP) gives them for the single envs."""
    import gymnasium as gym

    per_env = [{"position_noise": 0.02, "velocity_noise": 0.1}, {"pushes": [Push(400.0, 0.2, 0.2)]}]
    venv = make_vector("residual", 2, topology=topology_path, params=params_path, duration_s=0.5, per_env=per_env,
                       autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)
    sync = gym.vector.SyncVectorEnv([lambda kw=kw: make_env("residual", duration_s=0.5, **kw) for kw in per_env],
                                    autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)
    a_obs, _ = venv.reset(seed=11)
    b_obs, _ = sync.reset(seed=11)
    assert np.array_equal(a_obs, b_obs)
    rng = np.random.default_rng(5)
    ends = 0
    for _ in range(60):
        a = rng.uniform(-1, 1, (2, 4))
        a_step, b_step = venv.step(a), sync.step(a)
        for x, y in zip(a_step[:4], b_step[:4], strict=True):
            assert np.array_equal(x, y)
        a_info, b_info = a_step[4], b_step[4]
        ended = a_step[2] | a_step[3]
        assert np.array_equal(a_info.get("_final_obs", np.zeros(2, bool)), b_info.get("_final_obs", np.zeros(2, bool)))
        for e in np.flatnonzero(ended):
            assert np.array_equal(a_info["final_obs"][e], b_info["final_obs"][e])
            ends += 1
    assert ends >= 3


def test_refilling_an_env_with_another_episode(make_env, topology_path, params_path, walking_params):
    """DISABLED: reset one env (reset_mask) with a new seed and, through `configure`, other settings; it then
    runs as a fresh single env with those settings, while the other env goes on undisturbed."""
    venv = make_vector("residual", 2, topology=topology_path, params=walking_params, duration_s=1.0,
                       autoreset_mode=DISABLED)
    keep = make_env("residual", params=walking_params, duration_s=1.0)
    venv.reset(seed=[5, 6])
    keep.reset(seed=6)
    zero = np.zeros((2, 4))
    for _ in range(10):
        obs, *_ = venv.step(zero)
        assert np.array_equal(obs[1], keep.step(zero[1])[0])
    other = {"params": params_path, "weakness": {"gastroc_l": 0.6}, "pushes": [Push(80.0, 0.1)],
             "target_speed": 1.4, "duration_s": 0.5, "position_noise": 0.03}
    venv.configure(0, **other)
    assert venv.settings(0)["target_speed"] == 1.4 and venv.settings(1)["target_speed"] == 1.2
    fresh = make_env("residual", **other)
    obs, infos = venv.reset(seed=[42, None], options={"reset_mask": np.array([True, False])})
    o, info = fresh.reset(seed=42)
    assert np.array_equal(obs[0], o) and not infos["_time"][1]
    # a reset reports the walker's last phases (a fresh one's are zeros), as a reused WalkEnv does
    assert tuple(infos["phase"][0]) == tuple(venv.walkers.phase[0]) and info.pop("phase") == (0, 0)
    infos["_phase"][0] = False
    same_info(infos, 0, info)
    for step in range(30):
        a = np.full((2, 4), 0.3)
        obs, rewards, terminated, truncated, infos = venv.step(a)
        o, r, te, tr, _ = fresh.step(a[0])
        o1, r1, te1, tr1, _ = keep.step(a[1])
        assert np.array_equal(obs[0], o) and rewards[0] == r and terminated[0] == te and truncated[0] == tr
        assert np.array_equal(obs[1], o1) and rewards[1] == r1
        if tr:
            assert step == 19 and not venv.running[0] and venv.running[1]  # 0.5 s: 20 env steps
            break
    else:
        raise AssertionError("env 0 was not truncated at 0.5 s")


def test_a_non_finite_residual_row_ends_only_its_env(make_env, topology_path, walking_params):
    venv = make_vector("residual", 3, topology=topology_path, params=walking_params, duration_s=1.0,
                       autoreset_mode=DISABLED)
    envs = [make_env("residual", params=walking_params, duration_s=1.0) for _ in range(3)]
    venv.reset(seed=[0, 1, 2])
    for e, env in enumerate(envs):
        env.reset(seed=e)
    a = np.zeros((3, 4))
    a[1, 2] = np.inf
    obs, rewards, terminated, _, infos = venv.step(a)
    for e, env in enumerate(envs):
        o, r, te, _, info = env.step(a[e])
        assert np.array_equal(o, obs[e]) and r == rewards[e] and te == terminated[e]
        same_info(infos, e, info)
    assert terminated.tolist() == [False, True, False]
    assert infos["error"][1].startswith("the residual action is not finite") and not infos["_error"][0]
    assert infos["stop_reason"][1] == infos["error"][1] and venv.running.tolist() == [True, False, True]


def test_recorded_trajectories_are_the_single_envs(make_env, topology_path, walking_params):
    per_env = [{}, {"pushes": [Push(60.0, 0.1, 0.1)], "weakness": {"soleus_l": 0.8}}]
    venv = make_vector("residual", 2, topology=topology_path, params=walking_params, duration_s=0.3,
                       per_env=per_env, record=True, autoreset_mode=DISABLED)
    envs = singles(make_env, "residual", per_env, params=walking_params, duration_s=0.3, record=True)
    run_side_by_side(venv, envs, [3, 4], "residual", steps=20)
    for e, env in enumerate(envs):
        mine, theirs = venv.trajectory(e, {"name": "x"}), env.trajectory({"name": "x"})
        assert mine.meta == theirs.meta and np.array_equal(mine.time, theirs.time)
        assert mine.columns.keys() == theirs.columns.keys()
        assert all(np.array_equal(mine.columns[k], theirs.columns[k]) for k in mine.columns)
        assert np.abs(mine.columns["push_force"]).max() == (60.0 if e else 0.0)


def test_spaces_and_shapes(topology_path, params_path):
    venv = make_vector("residual", 3, topology=topology_path, params=params_path)
    assert venv.num_envs == 3 and venv.single_action_space.shape == (4,) and venv.action_space.shape == (3, 4)
    assert venv.single_observation_space.shape == (OBS_DIM,) and venv.observation_space.shape == (3, OBS_DIM)
    obs, infos = venv.reset(seed=0)
    assert obs.shape == (3, OBS_DIM) and infos["time"].tolist() == [0.0] * 3 and infos["phase"].shape == (3, 2)
    obs, rewards, terminated, truncated, infos = venv.step(venv.action_space.sample())
    assert rewards.shape == terminated.shape == truncated.shape == (3,) and infos["_reward/speed"].all()
    assert make_vector("direct", 2, topology=topology_path).single_action_space.shape == (18,)
    reflex = make_vector("reflex", 2, topology=topology_path, params=params_path)
    reflex.reset(seed=0)
    assert reflex.step(None)[0].shape == (2, OBS_DIM) and reflex.step(np.zeros((2, 0)))[1].shape == (2,)


def test_bad_inputs_are_value_errors(topology_path, params_path):
    def refuses(message, build=None, **kwargs):
        with pytest.raises(ValueError, match=message):
            (build or (lambda: make_vector(kwargs.pop("mode", "residual"), kwargs.pop("n", 2),
                                           topology=topology_path, **kwargs)))()

    refuses("unknown mode 'fast'", mode="fast")
    refuses(r"num_envs must be a whole number >= 1, got 0", n=0)
    refuses(r"num_envs must be a whole number >= 1, got 2.5", n=2.5)
    refuses("give num_envs", n=None)
    refuses(r"per_env has 3 entries for num_envs = 2", per_env=[{}, {}, {}])
    refuses("per_env must be a list of one settings dict", per_env={"params": None})
    refuses(r"per_env\[1\]: frame_skip is shared by every env of a vector env", per_env=[{}, {"frame_skip": 2}])
    refuses(r"per_env\[0\]: the walker env has no argument 'weaknes' \(did you mean weakness\?\)",
            per_env=[{"weaknes": {}}, {}])
    refuses(r"per_env\[1\]: position_noise must be <= 0.5, got 3", per_env=[{}, {"position_noise": 3}])
    refuses(r"per_env\[0\]: target speed must be a positive number of m/s, got -1", per_env=[{"target_speed": -1}, {}])
    refuses("the vector env does not render", render_mode="rgb_array")
    refuses(r"per_env\[1\]: params must be the path of a parameter file, got 3", per_env=[{}, {"params": 3}])
    refuses("frame_skip must be a whole number in", frame_skip=0)
    refuses("unknown muscle 'bicep'", weakness={"bicep": 0.5})
    refuses("autoreset_mode must be one of NextStep, Disabled, SameStep, got 'Sometimes'", autoreset_mode="Sometimes")
    refuses("autoreset_mode must be one of", autoreset_mode="sometimes")
    venv = make_vector("residual", 2, topology=topology_path, params=params_path, autoreset_mode=DISABLED)
    venv.reset(seed=0)
    refuses(r"residual actions must have shape \(2, 4\): 4 residual values for each of the 2 envs, got shape \(4,\)",
            lambda: venv.step(np.zeros(4)))
    refuses(r"residual actions must have shape \(2, 4\).*got shape \(3, 4\)", lambda: venv.step(np.zeros((3, 4))))
    refuses("residual actions must be numbers", lambda: venv.step([["a"] * 4] * 2))
    refuses(r"seed: give one seed \(or None\) per env, 2, got 3", lambda: venv.reset(seed=[1, 2, 3]))
    refuses("every seed must be a whole number >= 0 or None", lambda: venv.reset(seed=[1, -2]))
    refuses(r"reset_mask'\] must be a bool numpy array of shape \(2,\)",
            lambda: venv.reset(options={"reset_mask": [True, False]}))
    refuses("selects no env", lambda: venv.reset(options={"reset_mask": np.zeros(2, dtype=bool)}))
    refuses("only reset_mask is known", lambda: venv.reset(options={"mask": 1}))
    refuses(r"env must be an env index in 0..1, got 2", lambda: venv.configure(2, target_speed=1.0))
    refuses(r"configure\(0\): residual is shared by every env", lambda: venv.configure(0, residual=["x"]))
    refuses(r"configure\(1\): duration_s must be > 0", lambda: venv.configure(1, duration_s=0))
    reflex = make_vector("reflex", 2, topology=topology_path, params=params_path)
    reflex.reset(seed=0)
    refuses(r"reflex mode takes no action: give None or an array of shape \(2, 0\)",
            lambda: reflex.step(np.zeros((2, 4))))
    direct = make_vector("direct", 2, topology=topology_path)
    direct.reset(seed=0)
    refuses(r"direct actions must have shape \(2, 18\): 18 excitations", lambda: direct.step(np.zeros((2, 4))))
    with pytest.raises(RuntimeError, match="record=True"):
        venv.trajectory(0)


def test_the_vector_env_is_no_single_env_argument_away(make_env):
    """Every argument of WalkEnv is either a setting of one env, shared, or refused (rendering)."""
    import inspect

    from reflexdsl.envs.env import WalkEnv
    from reflexdsl.envs.vector_env import ENV_SETTINGS, SHARED_SETTINGS

    arguments = set(inspect.signature(WalkEnv.__init__).parameters) - {"self", "mode"}
    assert arguments == set(ENV_SETTINGS) | set(SHARED_SETTINGS) | {"render_mode", "render_size"}
