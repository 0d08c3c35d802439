"""The compiled kernel against the reference interpreter (the oracle), within 1e-12, on random sensors,
phases, residual actions, parameters and resets, for every shipped topology and a per-leg variant."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import reflexdsl
from reflexdsl.lang.backend.interpreter import ReferenceInterpreter

# residual overrides that also put slots on thresholds, windows, constants and PD terms
OVERRIDES = {
    "h0918_rs2": ["sw.hamstrings.KL", "S00011.iliopsoas.L0", "st.hamstrings<-trunk.KD",
                  "S00011.glut_max-pelvis_tilt.KP", "sw.iliopsoas<-hamstrings.L0"],
    "h0918_rs2_per_leg": ["sw.hamstrings_r.KL", "S00011.iliopsoas_l.L0", "st.hamstrings_r<-trunk.KD",
                          "S11111.tib_ant_l-soleus_l.KF", "sw.iliopsoas_r<-hamstrings_r.L0"],
    "h0918_gh2010": ["S00011.vasti.KF", "st.vasti.pos_max", "S00011.vasti.C0", "sw_la.iliopsoas<-trunk.P0",
                     "all.tib_ant.L0"],
    "h0918_gh2010_per_leg": ["S00011.vasti_r.KF", "st.vasti_l.pos_max", "S00011.vasti_r-knee_angle_r.pos_max",
                             "sw_la.iliopsoas_l<-trunk.P0", "all.tib_ant_r.L0"],
}


def per_leg_variant(text: str) -> str:
    """The same topology with one parameter per leg (the file's slots name shared parameters, so they go)."""
    per_leg = text.replace("legs r l symmetric", "legs r l")
    if "residual" in per_leg:
        per_leg = per_leg[:per_leg.index("residual scale")]
    return per_leg


@pytest.fixture(scope="module")
def oracle_topologies(shipped_sources):
    """Every shipped topology and its per-leg variant, loaded once."""
    out = {}
    for name, text in shipped_sources.items():
        out[name] = reflexdsl.loads(text, name)
        out[name + "_per_leg"] = reflexdsl.loads(per_leg_variant(text), name + "_per_leg")
    return out


def _sensors(rng, n_envs):
    return {
        "length": rng.uniform(0.3, 1.7, (n_envs, 18)),
        "velocity": rng.normal(0.0, 1.0, (n_envs, 18)),
        "force": rng.uniform(-0.3, 1.5, (n_envs, 18)),
        "trunk_pitch": rng.normal(-0.1, 0.2, n_envs),
        "trunk_pitch_rate": rng.normal(0.0, 1.0, n_envs),
        "dof_pos": rng.normal(-0.2, 0.4, (n_envs, 6)),
        "dof_vel": rng.normal(0.0, 2.0, (n_envs, 6)),
    }


@pytest.mark.parametrize("variant", ["", "_per_leg"])
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 2**32 - 1), n_envs=st.sampled_from([1, 2, 5]), override=st.booleans(),
       n_steps=st.integers(1, 16), use_residual=st.sampled_from(["none", "always", "sometimes"]),
       dt=st.sampled_from([0.005, 0.0025, 0.01]))
def test_kernel_matches_interpreter(oracle_topologies, shipped, variant, seed, n_envs, override, n_steps,
                                    use_residual, dt):
    name = shipped + variant
    topo = oracle_topologies[name]
    slots = OVERRIDES[name] if override else None
    rng = np.random.default_rng(seed)
    kernel = reflexdsl.compile(topo, dt=dt, n_envs=n_envs, residual=slots)
    oracle = ReferenceInterpreter(topo, dt=dt, n_envs=n_envs, residual=slots)
    params = rng.uniform(kernel.param_lower, kernel.param_upper)
    kernel.params = params
    oracle.params = params.copy()
    k = len(kernel.residual_names)
    assert oracle.residual_params == kernel.residual_params
    for step in range(n_steps):
        if step and rng.random() < 0.15:
            mask = rng.random(n_envs) < 0.5
            kernel.reset(mask)
            oracle.reset(mask)
        sensors = _sensors(rng, n_envs)
        phase = rng.integers(0, 5, (n_envs, 2))
        residual = None
        if k and (use_residual == "always" or (use_residual == "sometimes" and rng.random() < 0.5)):
            residual = rng.uniform(-1.0, 1.0, (n_envs, k))
        got = kernel.step(sensors, phase, residual).copy()
        want = oracle.step(sensors, phase, residual)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


@pytest.mark.parametrize("variant", ["", "_per_leg"])
@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 2**32 - 1), n_envs=st.sampled_from([1, 2, 5]), override=st.booleans(),
       n_steps=st.integers(1, 16), use_residual=st.sampled_from(["none", "always", "sometimes"]))
def test_per_env_kernel_equals_one_env_kernels_bit_for_bit(oracle_topologies, shipped, variant, seed, n_envs,
                                                          override, n_steps, use_residual):
    """per_env_params: each env's excitations are those of a one-env kernel with its parameters, exactly
    (np.array_equal), through resets, residual actions and parameters changed between steps."""
    name = shipped + variant
    topo = oracle_topologies[name]
    slots = OVERRIDES[name] if override else None
    rng = np.random.default_rng(seed)
    batch = reflexdsl.compile(topo, dt=0.005, n_envs=n_envs, residual=slots, per_env_params=True)
    singles = [reflexdsl.compile(topo, dt=0.005, residual=slots) for _ in range(n_envs)]
    params = rng.uniform(batch.param_lower, batch.param_upper, (n_envs, len(batch.param_names)))
    batch.set_params(params)
    for kernel, p in zip(singles, params, strict=True):
        kernel.params = p
    k = len(batch.residual_names)
    for step in range(n_steps):
        if step and rng.random() < 0.15:
            mask = rng.random(n_envs) < 0.5
            batch.reset(mask)
            for e in np.flatnonzero(mask):
                singles[e].reset()
        if step and rng.random() < 0.15:
            e = int(rng.integers(n_envs))
            p = rng.uniform(batch.param_lower, batch.param_upper)
            batch.set_params(p, envs=e)
            singles[e].params = p
        sensors = _sensors(rng, n_envs)
        phase = rng.integers(0, 5, (n_envs, 2))
        residual = None
        if k and (use_residual == "always" or (use_residual == "sometimes" and rng.random() < 0.5)):
            residual = rng.uniform(-1.0, 1.0, (n_envs, k))
        got = batch.step(sensors, phase, residual).copy()
        for e, kernel in enumerate(singles):
            one = {key: value[e:e + 1] for key, value in sensors.items()}
            want = kernel.step(one, phase[e:e + 1], None if residual is None else residual[e:e + 1])
            assert np.array_equal(got[e], want[0]), (name, e, step)


def test_step_envs_rejects_only_the_envs_with_non_finite_inputs(oracle_topologies):
    topo = oracle_topologies["h0918_rs2"]
    kernel = reflexdsl.compile(topo, dt=0.005, n_envs=3, per_env_params=True)
    rng = np.random.default_rng(0)
    sensors, phase = _sensors(rng, 3), rng.integers(0, 5, (3, 2))
    residual = np.zeros((3, len(kernel.residual_names)))
    residual[2, 1] = np.inf
    sensors["force"][0, :] = np.nan
    u, rejected = kernel.step_envs(sensors, phase, residual)
    assert rejected == {0: "a non-finite sensor reading reached the excitations (NaN)",
                        2: "the residual action is not finite (NaN or ±inf)"}
    assert np.isfinite(u[1]).all()
    with pytest.raises(reflexdsl.NonFiniteInput, match="the residual action is not finite"):
        kernel.step(sensors, phase, residual)
