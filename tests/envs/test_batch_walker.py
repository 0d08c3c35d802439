"""The batched walker against one `Walker` per env, env by env and bit for bit (`np.array_equal` on qpos, qvel,
act, phases and excitations every control step), and the inputs it refuses."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import reflexdsl
from reflexdsl.envs.batch_walker import READ_FIELDS, BatchWalker
from reflexdsl.envs.env import initial_state_from_extra
from reflexdsl.envs.model import load_body
from reflexdsl.envs.walker import InitialState, Push, Walker


def H0918():
    return load_body("H0918")

STEPS_2S = 400  # 2 s of 5 ms control steps


@pytest.fixture(scope="module")
def topo(topology_path):
    return reflexdsl.load(topology_path)


@pytest.fixture(scope="module")
def walking_file(topo, topology_path):
    """The shipped walking parameters; from their initial state the walker stays up far longer than 2 s."""
    return reflexdsl.read_params(topology_path.with_name("h0918_rs2.speed1.2.params.json"), topo)


@pytest.fixture(scope="module")
def walking_params(walking_file):
    return walking_file.vector()


@pytest.fixture(scope="module")
def noisy(walking_file):
    """`noisy(n, noise)`: n initial states from the file's start, with noise, every other one with swapped legs."""

    def make(n, noise=0.02):
        return [initial_state_from_extra(walking_file.extra, position_noise=noise, velocity_noise=2 * noise,
                                         swap_legs=bool(e % 2)) for e in range(n)]

    return make


@pytest.fixture(scope="module")
def model():
    return H0918()


def per_env_params(walking_params, n, seed=0, spread=0.01):
    """Walking parameters, each env's scaled differently (a CMA-ES population, near a good mean)."""
    rng = np.random.default_rng(seed)
    return walking_params * (1.0 + spread * rng.standard_normal((n, len(walking_params))))


class Pair:
    """A BatchWalker and one Walker per env, built alike, stepped together and compared after every step."""

    def __init__(self, topo, params, *, direct=False, weakness=None, pushes=None, residual_slots=None):
        n = len(params) if params is not None else len(weakness)
        self.n = n
        weakness = weakness or [None] * n
        pushes = pushes or [[] for _ in range(n)]
        if direct:
            self.batch = BatchWalker(None, n, weakness=weakness, pushes=pushes)
            self.walkers = [Walker(None, model=H0918(), weakness=weakness[e], pushes=pushes[e]) for e in range(n)]
        else:
            kernel = reflexdsl.compile(topo, dt=0.005, n_envs=n, per_env_params=True, residual=residual_slots)
            kernel.set_params(params)
            self.batch = BatchWalker(kernel, weakness=weakness, pushes=pushes)
            self.walkers = []
            for e in range(n):
                k = reflexdsl.compile(topo, dt=0.005, residual=residual_slots)
                k.params = params[e]
                self.walkers.append(Walker(k, model=H0918(), weakness=weakness[e], pushes=pushes[e]))
        self.alive = [False] * n

    def reset(self, envs, inits, seeds, target_speed=1.2):
        self.batch.reset(envs, inits=inits, target_speed=target_speed,
                         rngs=[np.random.default_rng(s) for s in seeds])
        for e, init, seed in zip(np.atleast_1d(envs).tolist(), inits, seeds, strict=True):
            self.walkers[e].reset(init, target_speed, np.random.default_rng(seed))
            self.alive[e] = True
        self.check()

    def step(self, residual=None, excitation=None):
        alive = self.batch.step(residual, excitation)
        for e, w in enumerate(self.walkers):
            if self.alive[e]:
                self.alive[e] = w.control_step(None if residual is None else residual[e:e + 1],
                                               None if excitation is None else excitation[e])
        assert alive.tolist() == self.alive
        self.check()
        return alive

    def check(self):
        b = self.batch
        for e, w in enumerate(self.walkers):
            d, bd = w.data, b.datas[e]
            for name in ("qpos", "qvel", "act", "ctrl", "xfrc_applied"):
                assert np.array_equal(getattr(d, name), getattr(bd, name)), (e, name, w.time)
            assert np.array_equal(w.phase[0], b.phase[e]), (e, w.time)
            assert np.array_equal(w.excitation, b.excitation[e]) and np.array_equal(w.prev_excitation,
                                                                                     b.prev_excitation[e])
            assert w.time == b.time[e] and w.control_steps == b.control_steps[e] and w.error == b.error[e]
            assert w.stop_reason() == b.stop_reason(e)
            if self.alive[e]:
                assert np.array_equal(w.foot_force, b.foot_force[e])
                for key, value in w.sensors.items():
                    assert np.array_equal(value[0], b.sensors[key][e]), (e, key)


@pytest.mark.promise("same-machine")
def test_walks_like_one_walker_per_env_for_2_s(topo, walking_params, noisy):
    """Different initial states, parameters, muscle strengths and pushes per env; none falls in 2 s."""
    n = 4
    pair = Pair(topo, per_env_params(walking_params, n), weakness=[None, {"soleus_r": 0.7}, None, {"vasti_l": 0.85}],
                pushes=[[], [Push(60.0, start_s=0.4, duration_s=0.1)], [Push(30.0, start_s=0.2, period_s=0.5)], []])
    assert len({id(m) for m in pair.batch.models}) == 3  # one model per distinct strength
    pair.reset(np.arange(n), noisy(n), seeds=range(n))
    for _ in range(STEPS_2S):
        pair.step()
    assert all(pair.alive) and pair.batch.time.tolist() == [2.0] * n
    assert pair.batch.push_active.tolist() == [w.push_active for w in pair.walkers]


def test_a_falling_env_stops_while_the_others_go_on_and_restarts_mid_batch(topo, walking_params, noisy):
    n = 3
    pair = Pair(topo, per_env_params(walking_params, n, seed=1), pushes=[[], [Push(1500.0, start_s=0.1, duration_s=0.2)], []])
    pair.reset(np.arange(n), noisy(n), seeds=[3, 4, 5])
    fell_at = restarted_at = None
    for t in range(STEPS_2S):
        alive = pair.step()
        if fell_at is None and not alive[1]:
            fell_at, frozen = t, pair.batch.datas[1].time
        if fell_at is not None and t == fell_at + 50:
            assert pair.batch.datas[1].time == frozen  # not stepped since it fell
            pair.reset(1, [InitialState(position_noise=0.01)], seeds=[9], target_speed=1.0)  # mid-batch
            restarted_at = t
    assert fell_at is not None and restarted_at is not None
    assert pair.batch.control_steps.tolist()[::2] == [STEPS_2S, STEPS_2S]  # the others never paused
    assert pair.batch.control_steps[1] > 0


@pytest.mark.parametrize("slots", [None, ["sw.hamstrings.KL", "S00011.iliopsoas.L0", "st.hamstrings<-trunk.KD"]])
def test_residual_actions_per_env(topo, walking_params, noisy, slots):
    n = 3
    pair = Pair(topo, per_env_params(walking_params, n, seed=2), residual_slots=slots)
    k = len(pair.batch.kernel.residual_names)
    pair.reset(np.arange(n), noisy(n, 0.01), seeds=range(n))
    rng = np.random.default_rng(0)
    for _ in range(STEPS_2S):
        pair.step(rng.uniform(-1.0, 1.0, (n, k)))


def test_direct_excitations_until_each_env_falls(topo, noisy):
    n = 3
    pair = Pair(topo, None, direct=True, weakness=[None, {"glut_max_r": 0.5}, None])
    pair.reset(np.arange(n), noisy(n), seeds=range(n))
    rng = np.random.default_rng(1)
    for _ in range(STEPS_2S):
        pair.step(excitation=rng.uniform(-0.2, 1.2, (n, 18)))  # clipped to [0, 1], as Walker clips
        if not any(pair.alive):
            break
    assert not any(pair.alive)  # random excitations fall, each env at its own time
    assert len({w.control_steps for w in pair.walkers}) > 1


def test_a_non_finite_residual_row_ends_only_its_env(topo, walking_params, noisy):
    n = 3
    pair = Pair(topo, per_env_params(walking_params, n))
    pair.reset(np.arange(n), noisy(n), seeds=range(n))
    k = len(pair.batch.kernel.residual_names)
    for t in range(20):
        residual = np.zeros((n, k))
        if t == 10:
            residual[1, 0] = np.nan
        pair.step(residual)
    assert pair.alive == [True, False, True]
    assert pair.batch.error[1] == "the residual action is not finite (NaN or ±inf) at t = 0.050 s"


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(n=st.integers(1, 3), seed=st.integers(0, 2**16), noise=st.floats(0.0, 0.05), speed=st.floats(0.8, 1.6),
       spread=st.floats(0.0, 0.1), reset_every=st.integers(15, 60))
def test_any_batch_matches_its_walkers(topo, walking_params, noisy, n, seed, noise, speed, spread, reset_every):
    rng = np.random.default_rng(seed)
    pair = Pair(topo, per_env_params(walking_params, n, seed, spread))
    pair.reset(np.arange(n), noisy(n, noise), seeds=rng.integers(0, 1000, n).tolist(), target_speed=speed)
    for t in range(120):
        pair.step()
        if t % reset_every == reset_every - 1:  # restart one env, ended or not
            e = int(rng.integers(n))
            pair.reset(e, [InitialState(position_noise=noise)], seeds=[int(rng.integers(1000))], target_speed=speed)


def test_one_generator_for_several_envs_draws_in_index_order(topo, walking_params, model):
    kernel = reflexdsl.compile(topo, dt=0.005, n_envs=2, per_env_params=True)
    batch = BatchWalker(kernel, model=model)
    init = InitialState(position_noise=0.05)
    batch.reset(inits=init, rngs=np.random.default_rng(7))
    shared = np.random.default_rng(7)
    for e in range(2):
        walker = Walker(reflexdsl.compile(topo, dt=0.005), model=H0918())
        walker.reset(init, rng=shared)
        assert np.array_equal(walker.data.qpos, batch.datas[e].qpos)


def test_readings_are_the_mjdata_fields(topo, model):
    batch = BatchWalker(reflexdsl.compile(topo, dt=0.005, n_envs=2, per_env_params=True), model=model)
    batch.reset()
    batch.step()
    for e, d in enumerate(batch.datas):
        for name in READ_FIELDS:
            field = getattr(d, name)
            field = field[:18] if name.startswith("actuator_") else field.reshape(-1)
            assert np.array_equal(batch.readings[e, batch._columns[name]], field), name
        assert batch.readings[e, 0] == d.time
    assert batch.sensors["dof_pos"].base is not None  # views of the readings, read by the kernel


def test_an_env_that_was_never_reset_is_not_stepped(topo, model):
    batch = BatchWalker(reflexdsl.compile(topo, dt=0.005, n_envs=3, per_env_params=True), model=model)
    assert batch.step().tolist() == [False] * 3
    batch.reset([0, 2])
    assert batch.step().tolist() == [True, False, True]
    assert batch.datas[1].time == 0.0 and batch.control_steps.tolist() == [1, 0, 1]


# ---------------------------------------------------------------------------------------------- bad inputs
def test_bad_inputs_are_refused_with_their_reason(topo, model):
    per_env = reflexdsl.compile(topo, dt=0.005, n_envs=2, per_env_params=True)
    shared = reflexdsl.compile(topo, dt=0.005, n_envs=2)
    with pytest.raises(ValueError, match="needs a kernel compiled with per_env_params=True"):
        BatchWalker(shared, model=model)
    with pytest.raises(ValueError, match=r"n_envs = 3, but the kernel was compiled for n_envs = 2"):
        BatchWalker(per_env, 3, model=model)
    with pytest.raises(ValueError, match="without a kernel needs n_envs"):
        BatchWalker(None, model=model)
    with pytest.raises(ValueError, match="unknown muscle 'soleus'"):
        BatchWalker(per_env, model=model, weakness=[None, {"soleus": 0.5}])
    with pytest.raises(ValueError, match=r"weakness: expected one value per env \(2\), got 3"):
        BatchWalker(per_env, model=model, weakness=[None, None, None])
    with pytest.raises(ValueError, match="pushes: expected a sequence of Push or one such sequence per env"):
        BatchWalker(per_env, model=model, pushes=[[Push(10.0)], Push(10.0)])
    with pytest.raises(ValueError, match="kernel compiled for dt = 0.005 s, walker control step is 0.01 s"):
        BatchWalker(per_env, model=model, control_dt=0.01)
    batch = BatchWalker(per_env, model=model)
    batch.reset()
    with pytest.raises(ValueError, match=r"residual must have shape \(2, 4\) \(slots a1, a2, a3, a4\), not \(4,\)"):
        batch.step(np.zeros(4))
    with pytest.raises(ValueError, match=r"excitation must have shape \(2, 18\) \(one row per env\), not \(18,\)"):
        batch.step(excitation=np.zeros(18))
    with pytest.raises(ValueError, match=r"env index out of range 0..1: \[2\]"):
        batch.reset(2)
    with pytest.raises(ValueError, match=r"an env mask must have shape \(2,\), not \(3,\)"):
        batch.reset(np.ones(3, dtype=bool))
    with pytest.raises(ValueError, match=r"env indices repeat: \[0, 0\]"):
        batch.reset([0, 0])
    with pytest.raises(ValueError, match=r"inits: expected one value per env \(1\), got 2"):
        batch.reset(0, inits=[InitialState(), InitialState()])
    with pytest.raises(ValueError, match=r"target_speed: expected one value per env \(2\), got 3"):
        batch.reset(target_speed=[1.0, 1.1, 1.2])
    with pytest.raises(ValueError, match="without a kernel needs the excitations"):
        direct = BatchWalker(None, 2, model=model)
        direct.reset()
        direct.step()


def test_the_per_env_kernel_refuses_bad_parameters(topo):
    kernel = reflexdsl.compile(topo, dt=0.005, n_envs=3, per_env_params=True)
    n = len(kernel.param_names)
    with pytest.raises(ValueError, match=rf"params must have shape \({n},\) or \(2, {n}\) \(one row per selected env\)"):
        kernel.set_params(np.zeros((3, n)), envs=[0, 2])
    with pytest.raises(ValueError, match="params must be finite numbers"):
        kernel.set_params(np.full(n, np.nan), envs=1)
    with pytest.raises(ValueError, match="shares one parameter vector between its envs"):
        reflexdsl.compile(topo, dt=0.005, n_envs=3).set_params(np.zeros(n), envs=[0])
    before = kernel.params.copy()
    kernel.set_params(before[0] * 1.1, envs=np.array([False, True, False]))
    assert np.array_equal(kernel.params[1], before[0] * 1.1) and np.array_equal(kernel.params[[0, 2]], before[[0, 2]])
    assert kernel.gait["stance_load_threshold"].shape == (3,)


def test_why_not_mujoco_rollout_control_step_by_control_step(model):
    """One rollout call equals mj_step, but a control loop needs a call per control step, and a call does not
    hand back the solver's warm start after its last step: the next call then starts differently. (Nor does it
    hand back the readings the controller needs: actuator lengths and forces, contact forces.)"""
    from mujoco import rollout

    m = model.model
    walker = Walker(None, model=model)
    walker.reset()
    for _ in range(100):
        walker.control_step(excitation=np.full(18, 0.2))
    d = walker.data
    full = mujoco.mjtState.mjSTATE_FULLPHYSICS
    start = np.zeros(mujoco.mj_stateSize(m, full))
    mujoco.mj_getState(m, d, start, full)
    ctrl = np.tile(d.ctrl, (1, 10, 1))
    scratch = mujoco.MjData(m)
    one, _ = rollout.rollout(m, scratch, start[None], ctrl, nstep=10, initial_warmstart=d.qacc_warmstart[None].copy())
    first, _ = rollout.rollout(m, scratch, start[None], ctrl[:, :5], nstep=5,
                               initial_warmstart=d.qacc_warmstart[None].copy())
    second, _ = rollout.rollout(m, scratch, first[:, -1], ctrl[:, :5], nstep=5)
    mujoco.mj_step(m, d, nstep=10)
    stepped = np.zeros_like(start)
    mujoco.mj_getState(m, d, stepped, full)
    assert np.array_equal(one[0, -1], stepped)
    assert not np.array_equal(second[0, -1], stepped)
