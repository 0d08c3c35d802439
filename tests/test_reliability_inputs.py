"""Hostile inputs around training (issue 16, second part): `train --set` / `--env-kwarg` values, forged policy
folders, SIGTERM and stale temporary files, MUJOCO_GL, and byte-mutated recordings and protocol files. Each ends
with a message and exit 1 or 2 (no traceback, nothing written), or works. docs/RELIABILITY.md states the limits.

CI-sized; `make fuzz` runs the property tests with REFLEXDSL_FUZZ_EXAMPLES examples each."""

from __future__ import annotations

import contextlib
import copy
import hashlib
import io
import json
import math
import os
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest
import torch
from fuzzing import FUZZ, bounded, run_cli  # tests/fuzzing.py
from hypothesis import event, given
from hypothesis import strategies as st

from reflexdsl.agents.config import DEPConfig, MPOConfig
from reflexdsl.cli import main

REPO = Path(__file__).resolve().parents[1]
RS2 = str(REPO / "topologies" / "h0918_rs2.reflex")
POLICY = REPO / "policies" / "residual_h0918_rs2_speed1.2_plain" / "policy.ckpt"
REFLEXDSL = str(Path(sys.executable).with_name("reflexdsl"))




# ---- train --set: every hyperparameter a finite number of its type, within its range ---------------------

@pytest.mark.parametrize("assignment, message", [
    ("mpo.batch_size=inf", "mpo.batch_size"), ("mpo.batch_size=nan", "mpo.batch_size"),
    ("mpo.batch_size=1e309", "mpo.batch_size"), ("mpo.batch_size=2.5", "mpo.batch_size"),
    ("mpo.batch_size=" + "9" * 5000, "mpo.batch_size"), ("mpo.lr_actor=inf", "finite"),
    ("mpo.lr_actor=nan", "finite"), ("mpo.lr_actor=-1e-3", "mpo.lr_actor"), ("mpo.epsilon_mean=-1", "mpo.epsilon_mean"),
    ("mpo.replay_size=1e12", "1e+07"), ("mpo.n_step=1e9", "mpo.n_step must be in [1, 1000]"),
    ("mpo.hidden_sizes=100000,100000", "mpo.hidden_sizes"), ("mpo.hidden_sizes=", "mpo.hidden_sizes"),
    ("mpo.action_samples=1e6", "mpo.action_samples"), ("mpo.batch_size=60000", "fit in memory"),
    ("mpo.discount=2", "mpo.discount"), ("mpo.init_std=abc", "mpo.init_std"), ("mpo.init_std=5", "mpo.init_std"),
    ("mpo.init_std=0", "mpo.init_std"), ("dep.tau=inf", "dep.tau"), ("dep.buffer_size=1e9", "dep.buffer_size"),
    ("dep.regularization=400", "dep.regularization"), ("mpo.normalize_actor=maybe", "mpo.normalize_actor"),
    ("mpo.init_std_scales=1,abc", "mpo.init_std_scales"), ("mpo.init_std_scales=1,nan", "finite numbers"),
    ("mpo.init_std_scales=1,0", "a list of positive numbers"), ("mpo.init_std_scales=1,2", "set mpo.init_std too"),
])
def test_bad_set_values_are_usage_errors(tmp_path, assignment, message):
    t0 = time.perf_counter()
    code, _, err = run_cli(["train", "--env-id", "Pendulum-v1", "--steps", "10", "--set", assignment,
                            "--out", str(tmp_path / "run")])
    assert code == 2 and message in err, err
    assert len(err) < 2000 and time.perf_counter() - t0 < 10
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("mode", ["gym", "direct", "dep", "residual"])
def test_init_std_can_be_set_in_every_mode(mode):
    from reflexdsl.agents.config import HyperParameters

    hparams = HyperParameters.for_mode(mode)
    hparams.override("mpo.init_std=0.1")
    hparams.validate()
    assert hparams.mpo.init_std == 0.1 and isinstance(hparams.mpo.init_std, float)
    hparams.override("mpo.init_std=none")
    assert hparams.mpo.init_std is None


def test_init_std_scales_set_the_exploration_of_each_action():
    import torch

    from reflexdsl.agents.config import HyperParameters
    from reflexdsl.agents.mpo import MPO

    hparams = HyperParameters.for_mode("residual")
    hparams.override("mpo.init_std=0.3")
    hparams.override("mpo.init_std_scales=1,0.1,1,2")
    hparams.validate()
    assert hparams.mpo.init_std_scales == (1.0, 0.1, 1.0, 2.0)
    agent = MPO(10, 4, hparams.mpo, seed=0)
    _, std = agent.actor(torch.zeros(3, 10))
    np.testing.assert_allclose(std.detach().numpy(), [[0.3, 0.03, 0.3, 0.6]] * 3, rtol=1e-3)
    again = HyperParameters.from_dict(json.loads(json.dumps(hparams.to_dict())))  # a saved config.json
    assert again.mpo.init_std_scales == (1.0, 0.1, 1.0, 2.0)
    assert "init_std_scales" not in HyperParameters.for_mode("residual").to_dict()["mpo"]  # off: not recorded
    hparams.override("mpo.init_std_scales=4,1,1,1")
    with pytest.raises(ValueError, match="must lie in"):
        hparams.validate()
    hparams.override("mpo.init_std_scales=")
    assert hparams.mpo.init_std_scales == ()


def test_init_std_scales_must_fit_the_action_count(tmp_path):
    code, _, err = run_cli(["train", "--mode", "residual", "--topology", RS2, "--steps", "2", "--envs", "1",
                            "--eval-every", "0", "--no-tensorboard", "--set", "mpo.init_std=0.2",
                            "--set", "mpo.init_std_scales=1,0.1,1", "--out", str(tmp_path / "run")])
    assert code == 2 and "mpo.init_std_scales has 3 values for 4 actions" in err and "Traceback" not in err, err


def test_init_std_trains_in_direct_mode(tmp_path):
    code, _, err = run_cli(["train", "--mode", "direct", "--topology", RS2, "--steps", "2", "--envs", "1",
                            "--eval-every", "0", "--no-tensorboard", "--set", "mpo.init_std=0.1",
                            "--set", "mpo.replay_size=1000", "--out", str(tmp_path / "run")])
    assert code == 0, err


def test_the_defaults_and_the_shipped_config_are_valid(repo_root):
    import json

    from reflexdsl.agents.config import HyperParameters

    for mode in ("residual", "direct", "dep", "gym"):
        HyperParameters.for_mode(mode).validate()
    doc = json.loads((repo_root / "policies/residual_h0918_rs2_speed1.2_plain/config.json").read_text())
    HyperParameters.from_dict(doc["hyperparameters"]).validate()


SET_TEXT = st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr), st.integers().map(str),
                     st.text(max_size=12), st.sampled_from(["1e12", "1e9", "-1", "0", "none", "true", "32,32", ""]))


@given(name=st.sampled_from(sorted({f"mpo.{f}" for f in MPOConfig.__dataclass_fields__}
                                    | {f"dep.{f}" for f in DEPConfig.__dataclass_fields__})), text=SET_TEXT)
@FUZZ
def test_fuzz_set_values_are_valid_or_a_value_error(name, text):
    from reflexdsl.agents.config import LIMITS, HyperParameters

    hparams = HyperParameters.for_mode("residual")
    try:
        hparams.override(f"{name}={text}")
        hparams.validate()
    except ValueError as exc:
        assert name in str(exc) or "mpo." in str(exc) or "dep." in str(exc)
        return
    section, field = name.split(".")
    value = getattr(getattr(hparams, section), field)
    if isinstance(value, float):
        assert math.isfinite(value)
    if name in LIMITS and isinstance(value, int | float) and not isinstance(value, bool):
        lo, hi = LIMITS[name]
        assert (lo is None or value >= lo) and (hi is None or value <= hi)


# ---- train --env-kwarg: the walker's own arguments, with values it can use --------------------------------

@pytest.mark.parametrize("kwarg, message", [
    ("weakness=5", "weakness must be an object"), ('weakness={"soleus_r": -1}', "weakness['soleus_r'] must be > 0"),
    ('weakness={"soleus_r": 1e308}', "<= 2"), ("g=abc", "no argument 'g'"), ("position_noise=1e308", "<= 0.5"),
    ("position_noise=NaN", "finite"), ("velocity_noise=-1", ">= 0"), ("duration_s=Infinity", "finite"),
    ("duration_s=1e400", "finite"), ("duration_s=0", "> 0"), ("duration_s=1e9", "<= 600"),
    ("frame_skip=1.5", "whole number"),
    ("frame_skip=0", "whole number in [1, 1000]"), ("frame_skip=true", "whole number"),
    ('reward={"grf": NaN}', "finite"), ('reward={"grf": "x"}', "finite number"), ("random_swap=1", "true or false"),
    ('pushes=[{"force_N": 100}]', "Push objects"), ('init_offsets={"knee_angle_r": 9}', "<= 3.14"),
    ("pelvis_height_offset=1e308", "<= 0.5"), ("render_size=[100000, 1]", "render_size"),
    ("target_speed=2", "sets it"), ("control_dt=1e-12", "control_dt"),
    ("residual=5", "residual"), ("swap_legs=[" + "[" * 50 + "]" * 51, "nested"),
])
def test_bad_env_kwargs_are_usage_errors(tmp_path, kwarg, message):
    t0 = time.perf_counter()
    code, _, err = run_cli(["train", "--mode", "residual", "--topology", RS2, "--steps", "10", "--env-kwarg", kwarg,
                            "--out", str(tmp_path / "run")])
    assert code == 2 and message in err and "check the --env-kwarg values" in err, err
    assert time.perf_counter() - t0 < 10 and not (tmp_path / "run").exists()


def test_the_env_api_bounds_the_duration_as_the_commands_do():
    """reflexdsl.envs.make takes the walker's longest episode (reflexdsl/limits.py), like walk --duration."""
    import reflexdsl.envs as envs
    from reflexdsl import limits

    with pytest.raises(ValueError, match="duration_s must be <= 600"):
        envs.make(duration_s=limits.MAX_DURATION_S * 2)


@pytest.mark.parametrize("value, message", [("[" * 5000, "nested too deeply"), ("[" * 100_000, "characters long"),
                                            ("1e400", "finite"), ("[NaN]", "finite")])
def test_deep_long_or_non_finite_env_kwarg_json_is_a_message(tmp_path, value, message):
    code, _, err = run_cli(["train", "--env-id", "Pendulum-v1", "--steps", "10", "--env-kwarg", "g=" + value,
                            "--out", str(tmp_path / "run")])
    assert code == 2 and message in err, err


JSON = st.recursive(st.one_of(st.none(), st.booleans(), st.integers(), st.floats(), st.text(max_size=6)),
                    lambda inner: st.one_of(st.lists(inner, max_size=3),
                                            st.dictionaries(st.text(max_size=8), inner, max_size=3)), max_leaves=8)


@given(kwargs=st.dictionaries(st.sampled_from(["weakness", "reward", "position_noise", "velocity_noise", "duration_s",
                                               "frame_skip", "random_swap", "init_offsets", "pelvis_height_offset",
                                               "render_size", "residual", "control_dt", "g", "observation",
                                               "speed_range", "speed_changes"]), JSON, max_size=3))
@FUZZ
def test_fuzz_env_kwargs_are_checked_or_valid(kwargs):
    from reflexdsl.agents.environments import EnvSpec, check_spec

    try:
        check_spec(EnvSpec(mode="residual", topology=RS2, env_kwargs=kwargs))
    except ValueError as exc:
        assert str(exc)


# ---- forged policy folders: walk --policy, evaluate, train --init-from -------------------------------------

@pytest.fixture(scope="module")
def shipped_payload():
    from reflexdsl.agents.checkpoint import load_checkpoint

    return load_checkpoint(POLICY)


def _forge(payload, path, change):
    from reflexdsl.agents.checkpoint import save_checkpoint

    forged = copy.deepcopy(payload)
    change(forged)
    save_checkpoint(path, forged)  # with a valid checksum: only the content is wrong
    return path


def _set(*keys, value):
    def change(p):
        for key in keys[:-1]:
            p = p[key]
        p[keys[-1]] = value
    return change


def _drop(*keys):
    def change(p):
        for key in keys[:-1]:
            p = p[key]
        del p[keys[-1]]
    return change


FORGERIES = {
    "hidden_sizes string": _set("hyperparameters", "mpo", "hidden_sizes", value="x"),
    "hidden_sizes int": _set("hyperparameters", "mpo", "hidden_sizes", value=5),
    "min_std string": _set("hyperparameters", "mpo", "min_std", value="a"),
    "init_std nan": _set("hyperparameters", "mpo", "init_std", value=math.nan),
    "obs_clip null": _set("hyperparameters", "mpo", "obs_clip", value=None),
    "normalize_actor int": _set("hyperparameters", "mpo", "normalize_actor", value=3),
    "unknown field": _set("hyperparameters", "mpo", "nope", value=1),
    "mpo a list": _set("hyperparameters", "mpo", value=[1]),
    "no counters": _drop("counters"),
    "steps a string": _set("counters", "steps", value="5"),
    "obs_dim zero": _set("obs_dim", value=0),
    "obs_dim string": _set("obs_dim", value="x"),
    "act_dim wrong": _set("act_dim", value=7),
    "actor weight shape": lambda p: p["agent"]["actor"].update(
        {k: torch.zeros(3, 3) for k in list(p["agent"]["actor"])[:1]}),
    "actor weight nan": lambda p: p["agent"]["actor"].update(
        {k: torch.full_like(v, math.nan) for k, v in list(p["agent"]["actor"].items())[:1]}),
    "actor weight a list": lambda p: p["agent"]["actor"].update({k: [1.0] for k in list(p["agent"]["actor"])[:1]}),
    "no actor": _drop("agent", "actor"),
    "normalizer mean shape": _set("agent", "normalizer", "mean", value=np.zeros(3)),
    "normalizer count string": _set("agent", "normalizer", "count", value="x"),
    "normalizer missing": _drop("agent", "normalizer"),
    "action_map kind": _set("action_map", "kind", value="rotate"),
    "action_map low length": _set("action_map", "low", value=[0.0]),
    "env mode": _set("env", "mode", value="nope"),
    "env speed nan": _set("env", "speed", value=math.nan),
    "env speed string": _set("env", "speed", value="fast"),
    "env extra key": _set("env", "colour", value="red"),
    "env kwargs noise string": _set("env", "env_kwargs", "position_noise", value="x"),
    "env kwargs weakness": _set("env", "env_kwargs", "weakness", value=5),
    "payload a list": lambda p: (p.clear(), p.update({"list": [1, 2]})),
}


@pytest.mark.parametrize("forgery", sorted(FORGERIES))
def test_a_forged_policy_is_a_message_everywhere(shipped_payload, tmp_path, forgery, monkeypatch):
    monkeypatch.chdir(REPO)
    path = _forge(shipped_payload, tmp_path / "forged.ckpt", FORGERIES[forgery])
    for argv in (["walk", RS2, "--policy", str(path), "--duration", "0.05"],
                 ["evaluate", str(path), "--episodes", "1", "--duration", "0.05"],
                 ["train", "--mode", "residual", "--topology", RS2, "--steps", "10", "--init-from", str(path),
                  "--out", str(tmp_path / "run")]):
        code, _, err = run_cli(argv)
        assert code == 1 and err.strip(), (argv, err)
    assert not (tmp_path / "run").exists()


@given(data=st.data())
@FUZZ
def test_fuzz_forged_policy_config_loads_or_is_refused(shipped_payload, tmp_path_factory, data):
    """Any leaf of the recorded env or hyperparameters replaced by any JSON value: load_policy works or raises
    CheckpointError, nothing else."""
    from reflexdsl.agents.checkpoint import CheckpointError
    from reflexdsl.agents.policy import load_policy

    section = data.draw(st.sampled_from(["env", "hyperparameters.mpo", "hyperparameters.dep", "counters"]))
    target = shipped_payload
    for key in section.split("."):
        target = target[key]
    field = data.draw(st.sampled_from(sorted(target)))
    value = data.draw(JSON)
    keys = [*section.split("."), field]
    path = _forge(shipped_payload, tmp_path_factory.mktemp("forged") / "p.ckpt", _set(*keys, value=value))
    try:
        load_policy(path)
    except CheckpointError as exc:
        assert str(exc)


# ---- SIGTERM and stale temporary files ---------------------------------------------------------------------

QUICK = ["--env-id", "Pendulum-v1", "--eval-episodes", "1", "--no-tensorboard", "--eval-every", "0",
         "--set", "mpo.hidden_sizes=32,32", "--set", "mpo.batch_size=32", "--set", "mpo.steps_before_batches=100",
         "--set", "mpo.steps_between_batches=50", "--set", "mpo.batch_iterations=2"]


def test_sigterm_saves_a_checkpoint_and_resume_removes_stale_temporaries(tmp_path, spawn):
    from reflexdsl.agents.checkpoint import list_checkpoints, load_checkpoint

    run = tmp_path / "run"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    child = spawn([REFLEXDSL, "train", *QUICK, "--steps", "1000000", "--checkpoint-every", "300",
                   "--out", str(run)], stderr=subprocess.PIPE, text=True, env=env)
    deadline = time.monotonic() + 120
    while not list_checkpoints(run) and child.poll() is None and time.monotonic() < deadline:
        time.sleep(0.2)
    child.send_signal(signal.SIGTERM)
    _, err = child.communicate(timeout=60)
    assert child.returncode == 130, err
    assert "Traceback" not in err and "interrupted at step" in err and "--resume" in err
    step, last = list_checkpoints(run)[-1]
    assert f"interrupted at step {step}" in err and load_checkpoint(last)["counters"]["steps"] == step
    stale = [run / "checkpoints" / f".step_{step + 5:012d}.ckpt.abcd1234.tmp", run / ".best.ckpt.x_y_z_12.tmp"]
    for path in stale:
        path.write_bytes(b"half a checkpoint")
    keep = run / "checkpoints" / "notes.tmp"
    keep.write_text("not ours")
    done = subprocess.run([REFLEXDSL, "train", "--steps", str(step + 100), "--resume", "--out", str(run)],
                          capture_output=True, text=True, env=env, timeout=120)
    assert done.returncode == 0, done.stderr
    assert not any(p.exists() for p in stale) and keep.exists() and "left by an interrupted write" in done.stderr


def test_remove_stale_temporaries_only_touches_atomic_write_leftovers(tmp_path):
    from reflexdsl.fileio import remove_stale_temporaries, write_text_atomic

    ours = [tmp_path / ".a.json.abcdefgh.tmp", tmp_path / ".b.ckpt.npz.1234_678.tmp"]
    others = [tmp_path / "a.tmp", tmp_path / ".a.json.tmp", tmp_path / "a.json", tmp_path / ".a.json.ABCDEFGH.tmp"]
    for path in ours + others:
        path.write_text("x")
    assert sorted(remove_stale_temporaries(tmp_path, {"b.ckpt.npz"})) == [ours[1]]
    assert sorted(remove_stale_temporaries(tmp_path)) == [ours[0]]
    assert all(p.exists() for p in others)
    write_text_atomic(tmp_path / "c.json", "{}")
    assert remove_stale_temporaries(tmp_path) == [] and remove_stale_temporaries(tmp_path / "missing") == []


# ---- MUJOCO_GL ---------------------------------------------------------------------------------------------

def test_an_unknown_mujoco_gl_is_a_message(tmp_path):
    env = {**os.environ, "MUJOCO_GL": "bogus"}
    done = subprocess.run([REFLEXDSL, "walk", RS2, "--duration", "0.05", "--video", str(tmp_path / "v.mp4")],
                          capture_output=True, text=True, env=env, timeout=120)
    assert done.returncode == 2 and "MUJOCO_GL" in done.stderr and "Traceback" not in done.stderr
    assert not (tmp_path / "v.mp4").exists()


# ---- byte-mutated recordings (analyze) and protocol files ---------------------------------------------------

@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    from reflexdsl.analysis.synthetic import synthetic_gait

    folder = tmp_path_factory.mktemp("rec")
    gait = synthetic_gait(speed_m_s=1.2, name="g")
    return {"sto": gait.save(folder / "g.sto").read_bytes(), "npz": gait.save(folder / "g.npz").read_bytes()}


@pytest.mark.parametrize("kind", ["sto", "npz"])
@given(data=st.data())
@FUZZ
def test_fuzz_mutated_recordings_give_a_message_or_an_analysis(kind, data, recordings, tmp_path_factory, mutate):
    folder = tmp_path_factory.mktemp("mut")
    path = folder / f"m.{kind}"
    blob = mutate(recordings[kind], data.draw)
    path.write_bytes(blob)
    out = folder / "analysis"
    t0 = time.perf_counter()
    code, _, err = run_cli(["analyze", str(path), "--no-figures", "--out", str(out)])
    assert code in (0, 1, 2) and time.perf_counter() - t0 < 30
    if code != 0:
        assert err.strip() and path.read_bytes() == blob
        assert not out.exists() or not any(out.iterdir())


@given(data=st.data())
@FUZZ
def test_fuzz_mutated_protocol_files_give_a_message_or_a_plan(data, tmp_path_factory, monkeypatch, mutate):
    monkeypatch.chdir(REPO)
    folder = tmp_path_factory.mktemp("proto")
    path = folder / "p.toml"
    blob = mutate((REPO / "protocols" / "quick.toml").read_bytes(), data.draw)
    path.write_bytes(blob)
    t0 = time.perf_counter()
    code, _, err = run_cli(["protocol", str(path), "--plan", "--out", str(folder / "out")])
    assert code in (0, 1, 2) and time.perf_counter() - t0 < 30
    assert not (folder / "out").exists() and path.read_bytes() == blob
    if code != 0:
        assert err.strip()


def test_a_fresh_run_folder_holding_only_a_killed_config_write_is_reused(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / ".config.json.abcd1234.tmp").write_text("{")
    code, _, err = run_cli(["train", *QUICK, "--steps", "10", "--out", str(run)])
    assert code == 0, err
    assert (run / "config.json").is_file() and not list(run.glob(".*.tmp"))


# ---- byte-mutated trainer checkpoints past the checksum -------------------------------------------------------
# The payload of a real checkpoint (the shipped policy) has bytes flipped, set, cut, duplicated or inserted —
# anywhere, in the pickle of the tree (data.pkl), in a member's zip header or in the zip directory — and the
# sha256 header is re-written, so the checksum passes and only the loader's own checks stand between the bytes and
# the user. Loading (load_checkpoint, check_policy_payload, load_policy) and `walk --policy FILE` must work or
# end with a CheckpointError / exit 1 and a message: never a traceback, never a hang (an alarm bounds each example).

LIMIT_S = 60  # one example: load, checks and a 0.1 s walk take well under a second




@pytest.fixture(scope="module")
def shipped_bytes():
    """(header magic, payload bytes, regions worth aiming at) of the shipped checkpoint."""
    from reflexdsl.agents.checkpoint import MAGIC

    raw = POLICY.read_bytes()
    payload = raw[raw.index(b"\n", len(MAGIC)) + 1:]
    archive = zipfile.ZipFile(io.BytesIO(payload))
    infos = archive.infolist()
    pickle_info = next(i for i in infos if i.filename.endswith("data.pkl"))
    directory = archive.start_dir  # the central directory and its end record
    regions = {
        "anywhere": (0, len(payload)),
        "data.pkl": (pickle_info.header_offset, pickle_info.header_offset + 100 + pickle_info.compress_size),
        "member headers": [(i.header_offset, i.header_offset + 100) for i in infos],
        "zip directory": (directory, len(payload)),
    }
    return MAGIC, payload, regions


def mutate_payload(payload: bytes, regions: dict, draw) -> bytes:
    """Up to 4 flips / cuts / duplications / insertions, each aimed at one region of the payload."""
    data = payload
    for _ in range(draw(st.integers(1, 4))):
        region = draw(st.sampled_from(sorted(regions)))
        span = regions[region]
        if isinstance(span, list):
            span = draw(st.sampled_from(span))
        lo, hi = span[0], max(span[0] + 1, min(span[1], len(data)))
        at = min(draw(st.integers(lo, hi - 1)), max(0, len(data) - 1))
        op = draw(st.sampled_from(["flip", "flip", "set", "cut", "dup", "insert"]))
        if op == "flip" and data:
            data = data[:at] + bytes([data[at] ^ (1 << draw(st.integers(0, 7)))]) + data[at + 1:]
        elif op == "set" and data:
            data = data[:at] + bytes([draw(st.integers(0, 255))]) + data[at + 1:]
        elif op == "cut":
            data = data[:at] + data[at + draw(st.integers(1, 64)):] if draw(st.booleans()) else data[:at]
        elif op == "dup":
            data = data[:at] + data[at:at + draw(st.integers(1, 64))] + data[at:]
        else:
            data = data[:at] + draw(st.binary(min_size=1, max_size=8)) + data[at:]
    return data


def with_valid_checksum(magic: bytes, data: bytes) -> bytes:
    return magic + b"sha256 " + hashlib.sha256(data).hexdigest().encode() + b"\n" + data


def test_the_unmutated_payload_loads(shipped_bytes, tmp_path):
    from reflexdsl.agents.policy import load_policy

    magic, payload, _ = shipped_bytes
    path = tmp_path / "p.ckpt"
    path.write_bytes(with_valid_checksum(magic, payload))
    assert load_policy(path).step > 0


@given(data=st.data())
@FUZZ
def test_fuzz_mutated_checkpoint_payload_loads_or_is_a_message(shipped_bytes, tmp_path_factory, data):
    from reflexdsl.agents.checkpoint import CheckpointError, load_checkpoint
    from reflexdsl.agents.policy import check_policy_payload, load_policy

    magic, payload, regions = shipped_bytes
    path = tmp_path_factory.mktemp("mutated") / "p.ckpt"
    path.write_bytes(with_valid_checksum(magic, mutate_payload(payload, regions, data.draw)))
    t0 = time.perf_counter()
    with bounded(LIMIT_S):
        try:
            check_policy_payload(load_checkpoint(path), path)
            load_policy(path)
            loads = True
        except CheckpointError as exc:
            assert "checksum does not match" not in str(exc) and not str(exc).rstrip().endswith(":"), str(exc)
            loads = False
        out, err = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                code = main(["walk", "--policy", str(path), "--duration", "0.1"])
            except SystemExit as exc:
                code = exc.code
    message = err.getvalue()
    event(f"loads {loads}, walk exit {code}")  # shown by pytest --hypothesis-show-statistics
    assert "Traceback" not in message, message
    if loads:
        assert code in (0, 1), message  # 1: e.g. weights that load but walk into a non-finite state
    else:
        assert code == 1, message
    if code != 0:
        assert message.strip()
    assert time.perf_counter() - t0 < LIMIT_S
