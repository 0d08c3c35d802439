"""`reflexdsl train --vector ray` (the envs on Ray actors, the learner here) and `--device` (issue 27, item 4).

One local Ray of 2 CPUs serves the whole module (starting one costs seconds); the runs are the walker's tiny
schedule of test_train_walker.py. A fake `ray` module checks RayVectorEnv's bookkeeping without starting Ray.
"""

from __future__ import annotations

import csv
import importlib.util
import json
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from reflexdsl.agents.checkpoint import list_checkpoints, load_checkpoint, save_checkpoint
from reflexdsl.cli import main

REPO = Path(__file__).resolve().parents[2]
TOPOLOGY = str(REPO / "topologies" / "h0918_rs2.reflex")
PARAMS = str(REPO / "topologies" / "h0918_rs2.hyfydy.params.json")  # walks ~2 s, then falls: short episodes
WALKER = ["--mode", "direct", "--topology", TOPOLOGY, "--params", PARAMS, "--eval-episodes", "1", "--no-tensorboard",
          "--set", "mpo.hidden_sizes=32,32", "--set", "mpo.batch_size=32", "--set", "mpo.steps_before_batches=100",
          "--set", "mpo.steps_between_batches=100", "--set", "mpo.batch_iterations=2", "--set", "mpo.replay_size=5000"]
PENDULUM = ["--env-id", "Pendulum-v1", "--eval-episodes", "1", "--no-tensorboard", "--set", "mpo.hidden_sizes=32,32",
            "--set", "mpo.batch_size=32", "--set", "mpo.steps_before_batches=100",
            "--set", "mpo.steps_between_batches=50", "--set", "mpo.batch_iterations=2"]
TIMING = ("steps_per_s",)  # train.csv columns that measure the machine, not the run
needs_ray = pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="needs Ray (pip install '.[ray]')")


def rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as handle:
        return [{k: v for k, v in row.items() if k not in TIMING and not k.startswith("share_")}
                for row in csv.DictReader(handle)]


def final(out: Path) -> dict:
    return load_checkpoint(list_checkpoints(out)[-1][1])


def assert_same_run(a: Path, b: Path) -> None:
    """The same transitions, the same learning: replay, every weight, the optimizers' and the logs' numbers."""
    pa, pb = final(a), final(b)
    for key in ("obs", "actions", "rewards", "next_obs", "discounts"):
        assert np.array_equal(pa["replay"][key], pb["replay"][key]), key
    for part in ("actor", "critic", "target_actor", "target_critic"):
        for name, value in pa["agent"][part].items():
            assert torch.equal(value, pb["agent"][part][name]), (part, name)
    assert pa["counters"] == pb["counters"]
    assert rows(a / "train.csv") == rows(b / "train.csv")
    assert rows(a / "eval.csv") == rows(b / "eval.csv")


@pytest.fixture(scope="module")
def local_ray():
    """A local Ray of 2 CPUs for the module: a run finds it running and leaves it running."""
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False)
    yield ray
    ray.shutdown()


@needs_ray
@pytest.mark.promise("same-machine")
def test_ray_trains_exactly_as_batch(tmp_path, local_ray):
    """2 actors x 1 env give the run `--vector batch` gives with the same 2 envs (each env its in-process seed;
    the walker falls every ~2 s here, so the envs end and restart at different steps): the same replay, weights,
    train.csv and eval.csv. The run records its vectorization, actors and device."""
    runs = {}
    for vector in ("batch", "ray"):
        out = runs[vector] = tmp_path / vector
        extra = ["--ray-actors", "2"] if vector == "ray" else []
        assert main(["train", *WALKER, "--steps", "600", "--envs", "2", "--vector", vector, *extra,
                     "--eval-every", "300", "--log-every", "100", "--save-replay", "--out", str(out)]) == 0
    assert local_ray.is_initialized()  # a Ray the run did not start is left running
    assert_same_run(runs["batch"], runs["ray"])
    options = json.loads((runs["ray"] / "config.json").read_text())["options"]
    assert (options["vectorization"], options["ray_actors"], options["device"]) == ("ray", 2, "cpu")
    assert json.loads((runs["ray"] / "summary.json").read_text())["vectorization"] == "ray"


@needs_ray
def test_a_ray_run_repeats_from_its_recipe_and_resumes_on_other_actors(tmp_path, local_ray):
    """--config of a ray run's config.json trains on ray with its actors (by default as many as Ray offers CPUs,
    2 here); --vector sync from it drops them and gives the same run; a resume on 1 actor continues the run as
    the sync run's resume does."""
    first = tmp_path / "first"
    common = ["--steps", "200", "--envs", "2", "--eval-every", "100", "--save-replay"]
    assert main(["train", *PENDULUM, *common, "--vector", "ray", "--out", str(first)]) == 0
    assert json.loads((first / "config.json").read_text())["options"]["ray_actors"] == 2
    again, sync = tmp_path / "again", tmp_path / "sync"
    assert main(["train", "--config", str(first / "config.json"), "--out", str(again)]) == 0
    options = json.loads((again / "config.json").read_text())["options"]
    assert (options["vectorization"], options["ray_actors"]) == ("ray", 2)
    assert_same_run(first, again)
    assert main(["train", "--config", str(first / "config.json"), "--vector", "sync", "--out", str(sync)]) == 0
    options = json.loads((sync / "config.json").read_text())["options"]
    assert options["vectorization"] == "sync" and "ray_actors" not in options
    assert_same_run(first, sync)
    assert main(["train", "--steps", "300", "--resume", "--ray-actors", "1", "--out", str(first)]) == 0
    assert main(["train", "--steps", "300", "--resume", "--out", str(sync)]) == 0
    assert final(first)["options"]["ray_actors"] == 1
    assert_same_run(first, sync)


# ---- bad inputs: a message and an exit code, nothing written, within seconds --------------------------------------

@pytest.mark.parametrize("argv, code, messages", [
    (["--ray-actors", "2"], 2, ["--ray-actors is for --vector ray", "hint: add --vector ray"]),
    (["--ray-address", "127.0.0.1:6379"], 2, ["--ray-address is for --vector ray"]),
    (["--vector", "ray", "--envs", "2", "--ray-actors", "3"], 2, ["--ray-actors 3: more actors than the 2 envs"]),
    (["--vector", "ray", "--ray-actors", "0"], 2, ["--ray-actors", "must be a positive whole number"]),
    (["--vector", "ray", "--ray-actors", "1.5"], 2, ["--ray-actors", "expected a whole number"]),
    (["--vector", "ray", "--ray-address", "127.0.0.1:1"], 2,
     ["--ray-address 127.0.0.1:1: no Ray cluster answers there", "hint: start one with `ray start --head`"]),
    (["--vector", "ray", "--ray-address", "nohost"], 2, ["expected HOST:PORT"]),
    (["--vector", "rays"], 2, ["invalid choice: 'rays'"]),
    (["--device", "gpu"], 2, ["invalid choice: 'gpu'"]),
])
def test_bad_ray_and_device_options(tmp_path, argv, code, messages, fails):
    if "--vector" in argv and importlib.util.find_spec("ray") is None and "rays" not in argv:
        pytest.skip("needs Ray")
    start = time.perf_counter()
    fails(["train", *PENDULUM, "--steps", "100", *argv, "--out", str(tmp_path / "run")], code, *messages)
    assert time.perf_counter() - start < 20
    assert not (tmp_path / "run").exists()


@pytest.mark.skipif(torch.cuda.is_available(), reason="a machine with CUDA")
def test_cuda_without_cuda_is_a_message(tmp_path, fails):
    fails(["train", *PENDULUM, "--steps", "100", "--device", "cuda", "--out", str(tmp_path / "run")], 2,
          "--device cuda: torch", "finds no CUDA device here", "hint: use --device cpu")
    assert not (tmp_path / "run").exists()


def test_without_ray_installed_it_says_how_to_install(tmp_path, monkeypatch, fails):
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ImportError
    fails(["train", *PENDULUM, "--steps", "100", "--vector", "ray", "--out", str(tmp_path / "run")], 2,
          "--vector ray needs Ray, which is not installed", "hint: pip install '.[ray]'")
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("options, words", [
    ({"vectorization": "rays"}, "options.vectorization must be one of sync, async, batch, ray"),
    ({"device": "gpu"}, "options.device must be one of cpu, cuda, auto"),
    ({"ray_actors": 0}, "options.ray_actors must be a positive whole number"),
    ({"ray_actors": "two"}, "options.ray_actors must be a whole number"),
])
def test_bad_recipe_options(tmp_path, options, words, fails):
    recipe = tmp_path / "config.json"
    recipe.write_text(json.dumps({"env": {"mode": "gym", "env_id": "Pendulum-v1"}, "options": {"steps": 100, **options}}))
    fails(["train", "--config", str(recipe), "--out", str(tmp_path / "run")], 1, words)
    assert not (tmp_path / "run").exists()


# ---- --device -----------------------------------------------------------------------------------------------------

@pytest.mark.promise("same-machine")
def test_device_cpu_and_auto_without_cuda_train_as_the_default(tmp_path, monkeypatch):
    """--device cpu is the default bit for bit; auto on a machine without CUDA is cpu (recorded so); a resume may
    name the device."""
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    runs = {}
    for name, extra in (("default", []), ("cpu", ["--device", "cpu"]), ("auto", ["--device", "auto"])):
        out = runs[name] = tmp_path / name
        assert main(["train", *PENDULUM, "--steps", "300", *extra, "--eval-every", "150", "--save-replay",
                     "--out", str(out)]) == 0
        assert json.loads((out / "config.json").read_text())["options"]["device"] == "cpu"
    assert_same_run(runs["default"], runs["cpu"])
    assert_same_run(runs["default"], runs["auto"])
    assert main(["train", "--steps", "400", "--resume", "--device", "auto", "--out", str(runs["auto"])]) == 0
    assert final(runs["auto"])["options"]["device"] == "cpu"


def test_a_checkpoint_saved_on_cuda_loads_on_the_cpu(tmp_path, monkeypatch):
    """A file whose tensors were saved from a GPU (torch records each storage's device, here as "cuda:0") loads
    with every tensor on the CPU, on a machine without CUDA too."""
    import torch.serialization

    monkeypatch.setattr(torch.serialization, "location_tag", lambda storage: "cuda:0")
    path = save_checkpoint(tmp_path / "gpu.ckpt", {"weights": torch.arange(4.0), "array": np.ones(3)})
    monkeypatch.undo()
    assert b"cuda:0" in path.read_bytes()
    payload = load_checkpoint(path)
    assert payload["weights"].device.type == "cpu" and torch.equal(payload["weights"], torch.arange(4.0))
    assert np.array_equal(payload["array"], np.ones(3))


def test_state_on_another_device_is_copied_to_the_cpu():
    """What MPO.state_dict does on a GPU, on the trees it returns: every tensor to the CPU, the rest kept."""
    from reflexdsl.agents.config import MPOConfig
    from reflexdsl.agents.mpo import MPO, _on_cpu

    moved = _on_cpu({"a": torch.zeros(2, requires_grad=True), "b": [torch.ones(1)], "c": 3, "d": {"e": (1.5,)}})
    assert moved["a"].device.type == "cpu" and not moved["a"].requires_grad and moved["c"] == 3
    assert torch.equal(moved["b"][0], torch.ones(1)) and moved["d"]["e"] == (1.5,)
    agent = MPO(5, 2, MPOConfig(hidden_sizes=(8, 8)), device="cpu")
    assert agent.on_cpu and agent.tensor(np.zeros(3)).data_ptr() != 0


# ---- RayVectorEnv without Ray: a fake `ray` module that runs the "actors" in this process ------------------------

class _Handle:
    def __init__(self, obj):
        self.obj = obj

    def __getattr__(self, name):
        method = getattr(self.obj, name)
        return type("M", (), {"remote": staticmethod(lambda *a, **k: method(*a, **k))})()


class FakeRay:
    class exceptions:
        RayError = RuntimeError

    def __init__(self, cpus: int = 2):
        self.running, self.cpus, self.killed, self.inits = False, cpus, 0, []

    def is_initialized(self):
        return self.running

    def init(self, **kwargs):
        self.running = True
        self.inits.append(kwargs)

    def shutdown(self):
        self.running = False

    def cluster_resources(self):
        return {"CPU": float(self.cpus)}

    def remote(self, **kwargs):
        return lambda cls: type("R", (), {"remote": staticmethod(lambda *a: _Handle(cls(*a)))})

    def get(self, refs):
        return list(refs)

    def kill(self, actor):
        self.killed += 1


@pytest.fixture
def fake_ray(monkeypatch):
    from reflexdsl.agents import ray_envs

    fake = FakeRay()
    monkeypatch.setattr(ray_envs, "require_ray", lambda: fake)
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    return fake


def test_ray_vector_env_splits_seeds_and_shuts_down_what_it_started(fake_ray):
    """Env e of 5 on 2 actors (2 + 3 envs) gets seed S + e and the sync env's transitions; the actors are
    killed and the Ray it started is shut down on close."""
    import gymnasium as gym

    from reflexdsl.agents.environments import EnvSpec, make_vector_env
    from reflexdsl.agents.ray_envs import shares

    assert shares(5, 2) == [(0, 2), (2, 3)] and shares(2, 2) == [(0, 1), (1, 1)]
    spec = EnvSpec(mode="gym", env_id="Pendulum-v1", env_kwargs={"max_episode_steps": 7})
    envs = make_vector_env(spec, 5, "ray")
    assert envs.actors == 2 and fake_ray.inits == [{"address": None, "num_cpus": None, "include_dashboard": False,
                                                     "log_to_driver": False, "configure_logging": False}]
    reference = make_vector_env(spec, 5, "sync")
    assert envs.single_action_space == reference.single_action_space and envs.action_space.shape == (5, 1)
    a, _ = envs.reset(seed=11)
    b, _ = reference.reset(seed=11)
    assert np.array_equal(a, b)
    actions = np.random.default_rng(0).uniform(-2, 2, (9, 5, 1))
    for i, step in enumerate(actions):
        got, want = envs.step(step), reference.step(step)
        for x, y in zip(got[:4], want[:4], strict=True):
            assert np.array_equal(x, y)
        if i == 6:  # step 7 ends every episode: the true last observations come back merged, in env order
            assert got[3].all() and got[4]["_final_obs"].all()
            assert all(np.array_equal(x, y) for x, y in zip(got[4]["final_obs"], want[4]["final_obs"], strict=True))
    assert isinstance(envs, gym.vector.VectorEnv)
    envs.close()
    envs.close()
    assert fake_ray.killed == 2 and not fake_ray.running
    reference.close()


def test_ray_vector_env_on_a_running_ray_leaves_it_running(fake_ray):
    from reflexdsl.agents.environments import EnvSpec
    from reflexdsl.agents.ray_envs import RayVectorEnv
    from reflexdsl.errors import UserError

    fake_ray.running = True
    spec = EnvSpec(mode="gym", env_id="Pendulum-v1")
    with pytest.raises(UserError, match="the Ray cluster offers 2 CPUs"):
        RayVectorEnv(spec, 4, actors=3)
    envs = RayVectorEnv(spec, 3, actors=1)
    assert envs.shares == [(0, 3)] and not fake_ray.inits
    envs.close()
    assert fake_ray.running and fake_ray.killed == 1


def test_merge_infos_fills_what_a_group_does_not_report():
    from reflexdsl.agents.ray_envs import merge_infos

    parts = [{"x": np.array([1.0, 2.0]), "_x": np.array([True, True]), "o": np.array([None, "a"], dtype=object),
              "_o": np.array([False, True]), "n": {"y": np.array([3, 4])}},
             {"z": np.array([5]), "_z": np.array([True])}]
    merged = merge_infos(parts, [2, 1])
    assert merged["x"].tolist() == [1.0, 2.0, 0.0] and merged["_x"].tolist() == [True, True, False]
    assert merged["o"].tolist() == [None, "a", None] and merged["_o"].tolist() == [False, True, False]
    assert merged["z"].tolist() == [0, 0, 5] and merged["_z"].tolist() == [False, False, True]
    assert merged["n"]["y"].tolist() == [3, 4, 0]
