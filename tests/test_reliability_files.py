"""Hostile files and arguments outside the protocol (issue 28): special files (a FIFO, /dev/zero, a folder, a huge
file) wherever a command reads one, output folders where nothing can be created, training recipes checked like
the flags they stand for and blamed on the file and key, `--env-kwarg` against a Gymnasium env's signature,
recorded kernel inputs (`inspect --inputs`), the Python API's argument types, and unreachable Ray clusters. Each
ends with a message and exit 1 or 2 (or a TypeError/ValueError from the API), within seconds, nothing written.
docs/RELIABILITY.md states the limits; `make fuzz` runs the property tests with REFLEXDSL_FUZZ_EXAMPLES
examples each."""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from fuzzing import FUZZ, bounded, run_cli  # tests/fuzzing.py
from hypothesis import event, given
from hypothesis import strategies as st

import reflexdsl

REPO = Path(__file__).resolve().parents[1]
RS2 = str(REPO / "topologies" / "h0918_rs2.reflex")
PARAMS = str(REPO / "topologies" / "h0918_rs2.speed1.2.params.json")
POLICY = str(REPO / "policies" / "residual_h0918_rs2_speed1.2")






# ---- special files: refused unread wherever a command reads a file the user names -----------------------------

def special(folder: Path, kind: str, suffix: str) -> Path:
    """A path of `kind` named like a `suffix` file: a FIFO (a read would wait for a writer forever), /dev/zero
    (a read never ends), a folder, or a sparse file larger than any such file can be."""
    path = folder / f"{kind}{suffix}"
    if kind == "fifo":
        os.mkfifo(path)
    elif kind == "dev-zero":
        path.symlink_to("/dev/zero")
    elif kind == "folder":
        path.mkdir()
    else:  # a sparse file: no disk used
        with open(path, "wb") as handle:
            handle.truncate(40 << 30 if suffix == ".ckpt" else 600 << 20)
    return path


READERS = {  # what the user names -> (the command, with {} for the path; the file's suffix)
    "walk --policy": (["walk", RS2, "--policy", "{}", "--duration", "0.1"], ".ckpt"),
    "evaluate POLICY": (["evaluate", "{}", "--episodes", "1", "--duration", "0.1"], ".ckpt"),
    "train --init-from": (["train", "--mode", "residual", "--steps", "10", "--init-from", "{}", "--out", "RUN"],
                          ".ckpt"),
    "train --config": (["train", "--config", "{}", "--out", "RUN"], ".json"),
    "inspect --inputs": (["inspect", RS2, "--inputs", "{}"], ".npz"),
    "analyze .sto": (["analyze", "{}", "--out", "RUN"], ".sto"),
    "analyze .npz": (["analyze", "{}", "--out", "RUN"], ".npz"),
    "walk --params": (["walk", RS2, "--params", "{}", "--duration", "0.1"], ".params.json"),
    "optimize --init": (["optimize", RS2, "--speed", "1.2", "--init", "{}", "--generations", "1",
                         "--out", "RUN.params.json"], ".params.json"),
    "check FILE": (["check", "{}"], ".reflex"),
    "protocol FILE": (["protocol", "{}", "--plan", "--out", "RUN"], ".toml"),
    "optimize TOPOLOGY": (["optimize", "{}", "--speed", "1.2", "--generations", "1", "--out", "RUN.params.json"],
                          ".reflex"),
    "analyze --reference": (["analyze", "TRAJ", "--reference", "{}", "--out", "RUN"], ".json"),
    "a policy's bundle.json": (["walk", RS2, "--policy", "BUNDLE", "--duration", "0.1"], "bundle.json"),
}
KINDS = ["fifo", "dev-zero", "folder", "huge"]
# a folder is a run folder for a policy (no checkpoint: "no checkpoint in"), and a parameter file reader of a
# huge file reads it as text: those two are judged by their own messages
REFUSED = ("not a regular file", "is a folder", "MiB", "E701", "E100", "no checkpoint in", "is a directory",
           "not a readable trajectory", "cannot be read")


@pytest.mark.parametrize("reader", sorted(READERS))
@pytest.mark.parametrize("kind", KINDS)
def test_a_special_file_is_refused_unread(tmp_path, monkeypatch, reader, kind):
    monkeypatch.chdir(REPO)
    argv, suffix = READERS[reader]
    if suffix == "bundle.json":  # the shipped policy's folder, its manifest replaced
        bundle = tmp_path / "bundle"
        shutil.copytree(POLICY, bundle)
        (bundle / "bundle.json").unlink()
        special(bundle, kind, "").rename(bundle / "bundle.json")
    path = special(tmp_path, kind, suffix if suffix != "bundle.json" else ".json")
    traj = tmp_path / "g.sto"
    if "TRAJ" in argv:
        from reflexdsl.analysis.synthetic import synthetic_gait

        synthetic_gait(speed_m_s=1.2, name="g").save(traj)
    replace = {"{}": str(path), "TRAJ": str(traj), "BUNDLE": str(tmp_path / "bundle")}
    argv = [replace.get(a, a.replace("RUN", str(tmp_path / "run"))) for a in argv]
    t0 = time.perf_counter()
    with bounded(60):
        code, _, err = run_cli(argv)
    assert code in (1, 2) and any(w in err for w in REFUSED), (reader, kind, err)
    assert time.perf_counter() - t0 < 30 and not (tmp_path / "run").exists()


def test_a_checkpoint_that_is_a_fifo_is_refused_by_resume(tmp_path):
    run = tmp_path / "run"
    (run / "checkpoints").mkdir(parents=True)
    os.mkfifo(run / "checkpoints" / "step_000000000500.ckpt")
    with bounded(60):
        code, _, err = run_cli(["train", "--steps", "1000", "--resume", "--out", run])
    assert code == 1 and "not a regular file" in err, err


# ---- output folders: a file really created, before any work -----------------------------------------------------

WRITERS = {
    "walk --sto": ["walk", RS2, "--duration", "0.1", "--sto", "{}/x.sto"],
    "walk --analyze": ["walk", RS2, "--duration", "0.1", "--analyze", "{}/analysis"],
    "walk --video": ["walk", RS2, "--duration", "0.1", "--video", "{}/x.mp4"],
    "train --out": ["train", "--env-id", "Pendulum-v1", "--steps", "10", "--out", "{}/run"],
    "optimize --out": ["optimize", RS2, "--speed", "1.2", "--out", "{}/x.params.json"],
    "inspect --out": ["inspect", RS2, "--params", PARAMS, "--speed", "1.2", "--duration", "2", "--out", "{}/i"],
    "inspect --save-inputs": ["inspect", RS2, "--params", PARAMS, "--speed", "1.2", "--duration", "2",
                              "--save-inputs", "{}/x.npz"],
    "evaluate --json": ["evaluate", POLICY, "--episodes", "1", "--duration", "0.1", "--json", "{}/x.json"],
    "compile --out": ["compile", RS2, "--out", "{}/x.json"],
    "render --out": ["render", RS2, "--out", "{}/x.png"],
    "params --out": ["params", RS2, "--carry", PARAMS, "--out", "{}/x.params.json"],
    "protocol --out": ["protocol", str(REPO / "protocols" / "quick.toml"), "--out", "{}/out"],
}


@pytest.mark.parametrize("writer", sorted(WRITERS))
def test_an_output_where_nothing_can_be_created_is_refused_before_the_work(writer, monkeypatch):
    """/proc takes no new file, yet `os.access` says it is writable as root: the check creates a file."""
    monkeypatch.chdir(REPO)
    argv = [a.replace("{}", "/proc") for a in WRITERS[writer]]
    t0 = time.perf_counter()
    code, _, err = run_cli(argv)
    assert code == 2 and "nothing can be written in the folder /proc" in err, err
    assert time.perf_counter() - t0 < 20


def test_the_folder_probe_leaves_nothing_behind(tmp_path):
    from reflexdsl.fileio import folder_takes_files

    assert folder_takes_files(tmp_path) is None and not list(tmp_path.iterdir())
    assert folder_takes_files("/proc") is not None and folder_takes_files(tmp_path / "missing") is not None


# ---- training recipes: checked like the flag or hyperparameter they stand for, blamed on the file and key --------

RECIPE_CASES = {
    "steps negative": ({"options": {"steps": -5}}, "options.steps must be a positive whole number"),
    "steps 1e13": ({"options": {"steps": 1e13}}, "options.steps must be at most 1e+12 steps"),
    "steps text": ({"options": {"steps": "many"}}, "options.steps must be a whole number"),
    "steps true": ({"options": {"steps": True}}, "options.steps must be a whole number"),
    "steps 2.5": ({"options": {"steps": 2.5}}, "options.steps must be a whole number"),
    "envs 0": ({"options": {"steps": 10, "n_envs": 0}}, "options.n_envs must be a positive whole number"),
    "envs 5000": ({"options": {"steps": 10, "n_envs": 5000}}, "options.n_envs must be at most 1024"),
    "seed -1": ({"options": {"steps": 10, "seed": -1}}, "options.seed must be a whole number between 0 and"),
    "seed 2^32": ({"options": {"steps": 10, "seed": 2**32}}, "options.seed must be a whole number between 0 and"),
    "eval_every -1": ({"options": {"steps": 10, "eval_every": -1}}, "options.eval_every must be zero or a positive"),
    "keep -3": ({"options": {"steps": 10, "keep_checkpoints": -3}}, "options.keep_checkpoints must be zero"),
    "log_every 0": ({"options": {"steps": 10, "log_every": 0}}, "options.log_every must be a positive whole"),
    "checkpoint 1e13": ({"options": {"steps": 10, "checkpoint_every": 1e13}}, "options.checkpoint_every must be at"),
    "eval episodes 1e5": ({"options": {"steps": 10, "eval_episodes": 100_000}}, "options.eval_episodes must be at"),
    "vectorization": ({"options": {"steps": 10, "vectorization": "gpu"}}, "options.vectorization must be one of"),
    "lr 5": ({"hyperparameters": {"mpo": {"lr_actor": 5}}}, "hyperparameters.mpo.lr_actor must be in [0, 1]"),
    "batch 0": ({"hyperparameters": {"mpo": {"batch_size": 0}}}, "hyperparameters.mpo.batch_size must be positive"),
    "replay 1e12": ({"hyperparameters": {"mpo": {"replay_size": 1e12}}}, "hyperparameters.mpo.replay_size must be in"),
    "hidden 1e5": ({"hyperparameters": {"mpo": {"hidden_sizes": [100_000]}}}, "hyperparameters.mpo.hidden_sizes"),
    "discount NaN": ('{"hyperparameters": {"mpo": {"discount": NaN}}}', "hyperparameters.mpo.discount must be a number"),
    "lr Infinity": ('{"hyperparameters": {"mpo": {"lr_actor": Infinity}}}', "hyperparameters.mpo.lr_actor must be a"),
    "dep buffer 1e9": ({"hyperparameters": {"dep": {"buffer_size": 1e9}}}, "hyperparameters.dep.buffer_size"),
    "samples x batch": ({"hyperparameters": {"mpo": {"batch_size": 60_000}}}, "fit in memory"),
    "speed 5": ({"env": {"mode": "residual", "speed": 5}}, "env.speed must be ≤ 3"),
    "speed 0": ({"env": {"mode": "residual", "speed": 0}}, "env.speed must be > 0"),
    "speed text": ({"env": {"mode": "residual", "speed": "1.2"}}, "env.speed must be a number"),
    "env kwarg noise 9": ({"env": {"mode": "residual", "env_kwargs": {"position_noise": 9}}},
                          "env position_noise must be <= 0.5"),
    "env kwarg unknown": ({"env": {"mode": "residual", "env_kwargs": {"g": 1}}}, "no argument 'g'"),
    "env kwargs a list": ({"env": {"mode": "residual", "env_kwargs": []}}, "env.env_kwargs must be a JSON object"),
    "env kwarg speed": ({"env": {"mode": "residual", "env_kwargs": {"target_speed": 2}}}, "the run's speed sets it"),
    "env mode": ({"env": {"mode": "walk"}}, "env.mode must be one of"),
    "5000 digits": ('{"options": {"steps": ' + "9" * 5000 + "}}", "not JSON"),
    "deep": ("[" * 100_000 + "]" * 100_000, "nested too deeply"),
    "not JSON": ("{steps: 10}", "not JSON"),
    "a list": ("[1, 2]", "a training config is a JSON object"),
    "not UTF-8": (b"\xff\xfe{}", "cannot be read"),
}


@pytest.mark.parametrize("case", sorted(RECIPE_CASES))
def test_a_bad_recipe_value_is_the_files_mistake(tmp_path, case):
    data, words = RECIPE_CASES[case]
    path = tmp_path / "recipe.json"
    if isinstance(data, bytes):
        path.write_bytes(data)
    else:
        path.write_text(data if isinstance(data, str) else json.dumps({"options": {"steps": 10}} | data
                                                                      if "options" not in data else data))
    t0 = time.perf_counter()
    code, _, err = run_cli(["train", "--config", path, "--mode", "residual", "--out", tmp_path / "run"])
    assert code == 1 and words in err and str(path) in err and "--set" not in err, err
    assert time.perf_counter() - t0 < 15 and not (tmp_path / "run").exists()


def _recipe_args(path: Path) -> argparse.Namespace:
    from reflexdsl.commands.train import RECIPE_OPTION_FLAGS

    args = argparse.Namespace(config=str(path), mode=None, env_id=None, topology=None, params=None, speed=None)
    for dest in RECIPE_OPTION_FLAGS.values():
        setattr(args, dest, None)
    return args


GOOD_RECIPE = {"env": {"mode": "residual", "speed": 1.2, "env_kwargs": {"position_noise": 0.01}},
               "hyperparameters": {"mpo": {"hidden_sizes": [32, 32], "batch_size": 32, "lr_actor": 3e-4},
                                   "dep": {"tau": 40}},
               "options": {"steps": 200, "seed": 3, "n_envs": 2, "eval_every": 0, "tensorboard": False}}
JSON = st.recursive(st.one_of(st.none(), st.booleans(), st.integers(), st.floats(), st.text(max_size=6)),
                    lambda inner: st.one_of(st.lists(inner, max_size=3),
                                            st.dictionaries(st.text(max_size=6), inner, max_size=3)), max_leaves=6)


def _leaves(obj, path=()):
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _leaves(v, (*path, k))
    yield path


@given(data=st.data())
@FUZZ
def test_fuzz_recipe_values_are_in_range_or_the_files_mistake(tmp_path_factory, data):
    """Any value of a recipe (or a new key) replaced by any JSON value: reading and checking it (what
    `train --config` does before any env is built) gives a UserError naming the file (exit 1), or options,
    hyperparameters and env settings the flags would have accepted."""
    from reflexdsl.agents.config import MAX_STEPS, HyperParameters
    from reflexdsl.commands.train import MAX_ENVS, _apply_recipe
    from reflexdsl.errors import UserError

    doc = json.loads(json.dumps(GOOD_RECIPE))
    path_ = data.draw(st.sampled_from([p for p in _leaves(doc) if p]))
    target = doc
    for key in path_[:-1]:
        target = target[key]
    if data.draw(st.booleans()):
        target[path_[-1]] = data.draw(JSON)
    else:
        target[data.draw(st.sampled_from(["steps", "seed", "lr_actor", "speed", "extra", "n_envs"]))] = data.draw(JSON)
    path = tmp_path_factory.mktemp("recipe") / "r.json"
    path.write_text(json.dumps(doc))
    args = _recipe_args(path)
    try:
        with bounded(30):
            _apply_recipe(args)
    except UserError as exc:
        assert exc.exit_code == 1 and str(path) in exc.message and "--set" not in exc.message, exc.message
        event("refused")  # shown by pytest --hypothesis-show-statistics
        return
    event("valid")
    assert args.steps is None or 1 <= args.steps <= MAX_STEPS
    assert args.envs is None or 1 <= args.envs <= MAX_ENVS
    assert args.seed is None or 0 <= args.seed <= 2**32 - 1
    assert args.speed is None or 0 < args.speed <= 3
    hparams = HyperParameters.for_mode("residual")
    import dataclasses

    for section, values in args.file_hyperparameters.items():
        setattr(hparams, section, dataclasses.replace(getattr(hparams, section), **values))
    hparams.validate()


# ---- --env-kwarg for a Gymnasium env: its constructor's names and kinds ------------------------------------------

@pytest.mark.parametrize("kwarg, words", [
    ('g="abc"', "takes a finite number (default 10.0), got 'abc'"), ("g=abc", "takes a finite number"),
    ("g=[1,2]", "takes a finite number"), ("g=true", "takes a finite number"), ("g=NaN", "finite"),
    ("render_mode=5", "Pendulum-v1 renders"), ('render_mode="wireframe"', "Pendulum-v1 renders"),
    ('max_episode_steps="x"', "gym.make takes int"), ("max_episode_steps=2.5", "gym.make takes int"),
    ('disable_env_checker="yes"', "gym.make takes bool"), ("foo=1", "unexpected keyword argument 'foo'"),
    ("G=10", "did you mean g?"),
])
def test_a_gym_env_kwarg_is_checked_against_the_envs_signature(tmp_path, kwarg, words):
    t0 = time.perf_counter()
    code, _, err = run_cli(["train", "--env-id", "Pendulum-v1", "--steps", "10", "--env-kwarg", kwarg,
                            "--out", tmp_path / "run"])
    assert code == 2 and words in err and time.perf_counter() - t0 < 15, err
    assert not (tmp_path / "run").exists()


def test_a_gym_env_kwarg_of_the_right_kind_trains(tmp_path):
    code, _, err = run_cli(["train", "--env-id", "Pendulum-v1", "--steps", "10", "--env-kwarg", "g=9.5",
                            "--env-kwarg", "max_episode_steps=50", "--eval-every", "0", "--no-tensorboard",
                            "--set", "mpo.steps_before_batches=1000", "--out", tmp_path / "run"])
    assert code == 0, err


# ---- recorded kernel inputs (inspect --inputs) ----------------------------------------------------------------------

@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """A kernel-inputs recording of a 2 s walk, and its arrays."""
    path = tmp_path_factory.mktemp("inputs") / "rs2.inputs.npz"
    code, _, err = run_cli(["inspect", RS2, "--params", PARAMS, "--speed", "1.2", "--duration", "2",
                            "--save-inputs", path])
    assert code == 0, err
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    return path, arrays


def _header(arrays) -> dict:
    return json.loads(str(arrays["header"]))


def _with_header(**changes):
    def change(arrays):
        header = _header(arrays)
        for key, value in changes.items():
            if value is KeyError:
                header.pop(key, None)
            else:
                header[key] = value
        arrays["header"] = np.array(json.dumps(header))
    return change


def _array(name, value):
    def change(arrays):
        if value is None:
            arrays.pop(name)
        else:
            arrays[name] = value(arrays[name]) if callable(value) else value
    return change


def _first_sensor(arrays) -> str:
    return next(k for k in arrays if k.startswith("sensor."))


RECORDING_CASES = {
    "no header": (_array("header", None), "no header"),
    "header not JSON": (_array("header", np.array("{nope")), "JSONDecodeError"),
    "header deep": (_array("header", np.array("[" * 100_000 + "]" * 100_000)), "nested too deeply"),
    "header a list": (_array("header", np.array("[1]")), "format 'list'"),
    "header format": (_with_header(format="something/2"), "format 'something/2'"),
    "header another topology": (_with_header(topology_hash="0" * 64), "recorded with another topology"),
    "dt a string": (_with_header(dt="0.005"), "control step of '0.005'"),
    "dt missing": (_with_header(dt=KeyError), "control step of None"),
    "dt true": (_with_header(dt=True), "control step of True"),
    "params a list": (_with_header(params=[1, 2]), "its parameters do not match"),
    "params text values": (lambda a: _with_header(params={k: "x" for k in _header(a)["params"]})(a),
                           "parameter values must be finite numbers"),
    "params NaN": (lambda a: _with_header(params={k: math.nan for k in _header(a)["params"]})(a),
                   "parameter values must be finite numbers"),
    "meta a list": (_with_header(meta=[1, 2]), "its meta must be an object"),
    "phases missing": (_array("phases", None), "no gait phases"),
    "phases float": (_array("phases", lambda v: v.astype(float)), "phases must be a 1-D or 2-D array"),
    "phases 3-D": (_array("phases", lambda v: v[None]), "phases must be a 1-D or 2-D array"),
    "phases 7": (_array("phases", lambda v: v * 0 + 7), "gait phases must be integers 0–4"),
    "phases short": (_array("phases", lambda v: v[:10]), "arrays of inconsistent shape"),
    "phases text": (_array("phases", lambda v: v.astype(str)), "phases must be a 1-D or 2-D array"),
    "sensor text": (lambda a: _array(_first_sensor(a), lambda v: v.astype(str))(a), "must be a 1-D or 2-D array"),
    "sensor NaN": (lambda a: _array(_first_sensor(a), lambda v: v * math.nan)(a), "array of finite numbers"),
    "sensor 0-D": (lambda a: _array(_first_sensor(a), np.array(1.0))(a), "1-D or 2-D array"),
    "sensor missing": (lambda a: _array(_first_sensor(a), None)(a), "the recording does not fit the topology"),
    "sensor wrong width": (lambda a: _array(_first_sensor(a), lambda v: v[:, :3] if v.ndim == 2 else v[:, None]
                                            .repeat(3, 1))(a), "does not fit the topology"),
    "residual wrong shape": (_array("residual", np.zeros((3, 2))), "residual actions of shape"),
    "residual text": (_array("residual", np.array(["a", "b"])), "must be a 1-D or 2-D array"),
    "complex sensor": (lambda a: _array(_first_sensor(a), lambda v: v.astype(complex))(a), "1-D or 2-D array"),
}


@pytest.mark.parametrize("case", sorted(RECORDING_CASES))
def test_a_damaged_recording_is_a_message(recording, tmp_path, case):
    path, arrays = recording
    arrays = dict(arrays)
    if "residual" not in arrays and case.startswith("residual"):
        arrays["residual"] = np.zeros((len(arrays["phases"]), 4))
    change, words = RECORDING_CASES[case]
    change(arrays)
    bad = tmp_path / "bad.npz"
    np.savez(bad, **arrays)
    with bounded(60):
        code, _, err = run_cli(["inspect", RS2, "--inputs", bad])
    assert code == 1 and words in err, (case, err)


def test_a_recording_that_unpacks_too_large_is_refused_unread(recording, tmp_path, monkeypatch):
    import reflexdsl.commands.inspect as inspect_command

    path, arrays = recording
    big = tmp_path / "big.npz"
    np.savez_compressed(big, **arrays, padding=np.zeros(4 << 20))  # 32 MB of zeros: ~30 kB packed
    assert big.stat().st_size < 4 << 20
    monkeypatch.setattr(inspect_command, "MAX_INPUTS_BYTES", 16 << 20)
    code, _, err = run_cli(["inspect", RS2, "--inputs", big])
    assert code == 1 and "unpacked, more than 16 MiB" in err, err


def test_the_recording_replays(recording):
    path, _ = recording
    code, out, err = run_cli(["inspect", RS2, "--inputs", path])
    assert code == 0 and "soleus" in out, err


@given(data=st.data())
@FUZZ
def test_fuzz_mutated_recordings_replay_or_give_a_message(recording, tmp_path_factory, mutate, data):
    path, arrays = recording
    bad = tmp_path_factory.mktemp("rec") / "m.npz"
    if data.draw(st.booleans()):
        bad.write_bytes(mutate(path.read_bytes(), data.draw))
    else:  # a header field or an array replaced
        arrays = dict(arrays)
        if data.draw(st.booleans()):
            header = _header(arrays)
            key = data.draw(st.sampled_from(sorted(header) + ["extra"]))
            header[key] = data.draw(JSON)
            arrays["header"] = np.array(json.dumps(header))
        else:
            name = data.draw(st.sampled_from(sorted(arrays)))
            shape = data.draw(st.lists(st.integers(0, 5), max_size=3))
            kind = data.draw(st.sampled_from(["f8", "i8", "u1", "U3", "b1"]))
            arrays[name] = np.zeros(shape, dtype=kind) if kind != "U3" else np.full(shape, "ab")
        np.savez(bad, **arrays)
    t0 = time.perf_counter()
    with bounded(60):
        code, _, err = run_cli(["inspect", RS2, "--inputs", bad])
    assert code in (0, 1, 2) and time.perf_counter() - t0 < 60
    event(f"exit {code}")
    if code:
        assert err.strip()


# ---- the Python API: arguments of the wrong type are messages, never an AttributeError from inside ---------------

@pytest.fixture(scope="module")
def kernel():
    topo = reflexdsl.load(RS2)
    k = reflexdsl.compile(topo)
    sensors = {key: np.zeros(w) for key, (o, w) in k.plan.channels.items() if key != "one"}
    return topo, k, sensors


API_CASES = {
    "loads(None)": (lambda t, k, s: reflexdsl.loads(None), TypeError, "loads takes the .reflex source as a str"),
    "loads(bytes)": (lambda t, k, s: reflexdsl.loads(b"topology x"), TypeError, "decode it first"),
    "loads(123)": (lambda t, k, s: reflexdsl.loads(123), TypeError, "not int"),
    "loads(filename=5)": (lambda t, k, s: reflexdsl.loads("topology x", 5), TypeError, "filename must be a str"),
    "load(None)": (lambda t, k, s: reflexdsl.load(None), TypeError, "load takes a file path"),
    "load(a list)": (lambda t, k, s: reflexdsl.load([RS2]), TypeError, "load takes a file path"),
    "compile(a path)": (lambda t, k, s: reflexdsl.compile(RS2), TypeError, "reflexdsl.compile(reflexdsl.load("),
    "compile(None)": (lambda t, k, s: reflexdsl.compile(None), TypeError, "compile takes a Topology"),
    "compile(dt text)": (lambda t, k, s: reflexdsl.compile(t, dt="0.005"), TypeError, "dt must be a number"),
    "compile(dt True)": (lambda t, k, s: reflexdsl.compile(t, dt=True), TypeError, "dt must be a number"),
    "compile(dt nan)": (lambda t, k, s: reflexdsl.compile(t, dt=math.nan), ValueError, "positive number of seconds"),
    "compile(dt -1)": (lambda t, k, s: reflexdsl.compile(t, dt=-1), ValueError, "positive number of seconds"),
    "compile(n_envs text)": (lambda t, k, s: reflexdsl.compile(t, n_envs="2"), TypeError, "n_envs must be a whole"),
    "compile(n_envs True)": (lambda t, k, s: reflexdsl.compile(t, n_envs=True), TypeError, "n_envs must be a whole"),
    "compile(n_envs 2.5)": (lambda t, k, s: reflexdsl.compile(t, n_envs=2.5), TypeError, "n_envs must be a whole"),
    "compile(n_envs 1e12)": (lambda t, k, s: reflexdsl.compile(t, n_envs=10**12), ValueError, "n_envs must be <= 65536"),
    "compile(n_envs 0)": (lambda t, k, s: reflexdsl.compile(t, n_envs=0), ValueError, "n_envs must be >= 1"),
    "compile(residual a str)": (lambda t, k, s: reflexdsl.compile(t, residual="all.soleus.KF"), TypeError,
                                "residual must be a list of parameter names"),
    "compile(residual [1])": (lambda t, k, s: reflexdsl.compile(t, residual=[1]), TypeError,
                              "residual must be a list"),
    "compile(per_env_params text)": (lambda t, k, s: reflexdsl.compile(t, per_env_params="no"), TypeError,
                                     "per_env_params must be True or False"),
    "structure_hash(None)": (lambda t, k, s: reflexdsl.structure_hash(None), TypeError, "takes a Topology"),
    "structure_hash(a path)": (lambda t, k, s: reflexdsl.structure_hash(RS2), TypeError, "takes a Topology"),
    "step(phase a list)": (lambda t, k, s: k.step(s, [0, 0]), TypeError, "phase must be a numpy array of whole"),
    "step(phase None)": (lambda t, k, s: k.step(s, None), TypeError, "phase must be a numpy array"),
    "step(phase floats)": (lambda t, k, s: k.step(s, np.array([0.5, 1.0])), TypeError, "not a float64 array"),
    "step(phase text)": (lambda t, k, s: k.step(s, "00"), TypeError, "phase must be a numpy array"),
    "step(phase 9)": (lambda t, k, s: k.step(s, np.array([9, 0])), ValueError, "phase values must be 0..4"),
    "step(sensors None)": (lambda t, k, s: k.step(None, np.array([0, 0])), TypeError, "sensors must be a mapping"),
    "step(sensors {})": (lambda t, k, s: k.step({}, np.array([0, 0])), TypeError, "sensors lacks 'length'"),
    "step(sensors a list)": (lambda t, k, s: k.step([1], np.array([0, 0])), TypeError, "sensors must be a mapping"),
    "step(sensor text)": (lambda t, k, s: k.step({**s, "length": "abc"}, np.array([0, 0])), ValueError,
                          "could not convert"),
    "step(residual short)": (lambda t, k, s: k.step(s, np.array([0, 0]), [0.1]), ValueError, "residual must have shape"),
    "step(residual NaN)": (lambda t, k, s: k.step(s, np.array([0, 0]), [math.nan] * 4),
                           reflexdsl.NonFiniteInput, "not finite"),
    "reset(mask text)": (lambda t, k, s: k.reset("abc"), TypeError, "mask must be a bool array"),
    "params=None": (lambda t, k, s: setattr(k, "params", None), ValueError, "params must have shape"),
}


@pytest.mark.parametrize("case", sorted(API_CASES))
def test_the_api_says_what_is_wrong(kernel, case):
    call, kind, words = API_CASES[case]
    with pytest.raises(kind) as info:
        call(*kernel)
    assert words in str(info.value), str(info.value)
    assert not isinstance(info.value, AttributeError | KeyError)


def test_a_valid_step_still_runs_after_a_refused_one(kernel):
    _, k, sensors = kernel
    with pytest.raises(TypeError):
        k.step(sensors, [0, 0])
    k.reset()
    assert k.step(sensors, np.array([0, 0])).shape == (1, len(k.muscles))


# ---- Ray that cannot start: a message within seconds, not minutes of retries ---------------------------------------

@pytest.mark.parametrize("address, env, words", [
    ("127.0.0.1:1", None, "--ray-address 127.0.0.1:1: no Ray cluster answers there"),
    ("nohost", None, "expected HOST:PORT"), ("ray://10.0.0.1:99999", None, "expected HOST:PORT"),
    (None, "127.0.0.1:1", "RAY_ADDRESS 127.0.0.1:1: no Ray cluster answers there"),
])
def test_optimize_with_an_unreachable_ray_cluster_says_so_within_seconds(tmp_path, monkeypatch, address, env, words):
    if env is not None:
        monkeypatch.setenv("RAY_ADDRESS", env)
    argv = ["optimize", RS2, "--speed", "1.2", "--backend", "ray", "--out", tmp_path / "x.params.json"]
    t0 = time.perf_counter()
    code, _, err = run_cli(argv + (["--ray-address", address] if address else []))
    assert code == 2 and words in err and time.perf_counter() - t0 < 20, err
    assert not list(tmp_path.iterdir())


@pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="needs Ray (pip install '.[ray]')")
@pytest.mark.parametrize("command", ["optimize", "protocol"])
def test_ray_that_cannot_start_here_is_a_message(tmp_path, command):
    """A local Ray that cannot make its temporary folder (RAY_TMPDIR under /proc) raised from inside ray.init."""
    toml = tmp_path / "p.toml"
    toml.write_text(f'name = "r"\nduration_s = 1.0\n[[controllers]]\nlabel = "c"\nmethod = "cmaes"\nspeed = 1.2\n'
                    f'params = "{PARAMS}"\n[[conditions]]\nname = "nominal"\n')
    argv = {"optimize": ["optimize", RS2, "--speed", "1.2", "--generations", "1", "--popsize", "4", "--episode", "1.5",
                         "--initial-states", "1", "--workers", "1", "--out", str(tmp_path / "x.params.json")],
            "protocol": ["protocol", str(toml), "--out", str(tmp_path / "out"), "--workers", "1", "--no-render",
                         "--no-progress"]}[command]
    env = {**os.environ, "RAY_TMPDIR": "/proc/reflexdsl-ray", "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    done = subprocess.run([sys.executable, "-m", "reflexdsl", *argv, "--backend", "ray"], capture_output=True,
                          text=True, env=env, timeout=180)
    assert done.returncode == 1 and "Ray did not start" in done.stderr and "Traceback" not in done.stderr, done.stderr
