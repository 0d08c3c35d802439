"""Hostile inputs around `reflexdsl protocol` (issue 28): protocol files typed strictly with the walker's bounds,
an episode cache that verifies what it reads (a damaged record is reported and run again, never dropped or
believed), output folders checked before any episode, one run per folder, and pool workers that die with their
driver. Each bad input ends with a message and exit 1 or 2, within seconds. docs/RELIABILITY.md states the
guarantees; `make fuzz` runs the property tests with REFLEXDSL_FUZZ_EXAMPLES examples each."""

from __future__ import annotations

import fcntl
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from fuzzing import FUZZ, bounded, run_cli  # tests/fuzzing.py
from hypothesis import event, given
from hypothesis import strategies as st

from reflexdsl.errors import UserError

REPO = Path(__file__).resolve().parents[1]
PARAMS = REPO / "topologies" / "h0918_rs2.speed1.2.params.json"

TINY = f"""name = "tiny"
duration_s = 1.0

[starts]
noisy = 1

[[controllers]]
label = "CMA-ES reflex"
method = "cmaes"
speed = 1.2
params = "{PARAMS}"

[[conditions]]
name = "nominal"
"""






# ---- the protocol file: strict types, the walker's bounds, counts refused before the plan -----------------------

def _error(text: str) -> str:
    from reflexdsl.protocol import parse_protocol

    with pytest.raises(UserError) as info, bounded(20):
        parse_protocol(text, "p.toml")
    assert info.value.exit_code == 1
    return info.value.message


def _set(text: str, old: str, new: str) -> str:
    assert old in text, old
    return text.replace(old, new, 1)


START, CTRL, COND = "[starts]\nnoisy = 1\n", 'speed = 1.2\nparams', '[[conditions]]\nname = "nominal"\n'
SCHEMA_CASES = {
    # (where the TOML changes, the new text, what the message says)
    "duration true": ("duration_s = 1.0", "duration_s = true", "duration_s: Input should be a valid number"),
    "duration text": ("duration_s = 1.0", 'duration_s = "25"', "duration_s: Input should be a valid number"),
    "duration 601 s": ("duration_s = 1.0", "duration_s = 601", "less than or equal to 600"),
    "duration 1e9 s": ("duration_s = 1.0", "duration_s = 1e9", "less than or equal to 600"),
    "duration 1 ms": ("duration_s = 1.0", "duration_s = 0.001", "greater than or equal to 0.025"),
    "duration nan": ("duration_s = 1.0", "duration_s = nan", "finite number"),
    "duration inf": ("duration_s = 1.0", "duration_s = inf", "finite number"),
    "duration a date": ("duration_s = 1.0", "duration_s = 1979-05-27", "valid number"),
    "speed 3.5": (CTRL, "speed = 3.5\nparams", "less than or equal to 3"),
    "speed 0": (CTRL, "speed = 0\nparams", "greater than 0"),
    "speed -1": (CTRL, "speed = -1\nparams", "greater than 0"),
    "speed true": (CTRL, "speed = true\nparams", "speed: Input should be a valid number"),
    "speed text": (CTRL, 'speed = "1.2"\nparams', "speed: Input should be a valid number"),
    "speed nan": (CTRL, "speed = nan\nparams", "finite number"),
    "noisy 1e9": (START, "[starts]\nnoisy = 1000000000\n", "less than or equal to 10000"),
    "noisy 2.5": (START, "[starts]\nnoisy = 2.5\n", "valid integer"),
    "noisy true": (START, "[starts]\nnoisy = true\n", "valid integer"),
    "noisy text": (START, '[starts]\nnoisy = "1"\n', "valid integer"),
    "noisy -1": (START, "[starts]\nnoisy = -1\n", "greater than or equal to 0"),
    "seed 2^32": (START, "[starts]\nnoisy = 1\nfirst_seed = 4294967296\n", "less than or equal to 4294967295"),
    "seed -1": (START, "[starts]\nnoisy = 1\nfirst_seed = -1\n", "greater than or equal to 0"),
    "seeds past 2^32-1": (START, "[starts]\nnoisy = 2\nfirst_seed = 4294967295\n", "pass 4294967295"),
    "position noise 1 rad": (START, "[starts]\nnoisy = 1\nposition_noise = 1.0\n", "less than or equal to 0.5"),
    "velocity noise 6": (START, "[starts]\nnoisy = 1\nvelocity_noise = 6\n", "less than or equal to 5"),
    "noise negative": (START, "[starts]\nnoisy = 1\nposition_noise = -0.1\n", "greater than or equal to 0"),
    "legs both": (START, '[starts]\nnoisy = 1\nlegs = "both"\n', "starts.legs"),
    "nominal 1": (START, "[starts]\nnoisy = 1\nnominal = 1\n", "valid boolean"),
    "no start at all": (START, "[starts]\nnoisy = 0\nnominal = false\n", "no episode to run"),
    "push 1 MN": (COND, COND + 'experiment = "push"\npushes = [{ force = 1e6 }]\n', "less than or equal to 10000"),
    "push start -1": (COND, COND + "pushes = [{ force = 100, start = -1 }]\n", "greater than or equal to 0"),
    "push duration 0": (COND, COND + "pushes = [{ force = 100, duration = 0 }]\n", "greater than 0"),
    "push period 1e9": (COND, COND + "pushes = [{ force = 100, period = 1e9 }]\n", "less than or equal to 3600"),
    "push period < duration": (COND, COND + "pushes = [{ force = 100, duration = 1, period = 0.5 }]\n",
                               "must be longer than its duration"),
    "push force text": (COND, COND + 'pushes = [{ force = "100" }]\n', "valid number"),
    "push extra key": (COND, COND + "pushes = [{ force = 100, angle = 3 }]\n", "unknown field 'angle'"),
    "weakness 3": (COND, COND + "weakness = { soleus = 3.0 }\n", "must be in (0, 2]"),
    "weakness 0": (COND, COND + "weakness = { soleus = 0 }\n", "must be in (0, 2]"),
    "weakness text": (COND, COND + 'weakness = { soleus = "0.9" }\n', "valid number"),
    "weakness true": (COND, COND + "weakness = { soleus = true }\n", "valid number"),
    "weakness muscle": (COND, COND + "weakness = { solues = 0.9 }\n", "unknown muscle 'solues'"),
    "level 5": (COND, COND + "level = 5.0\n", "less than or equal to 2"),
    "condition noisy 1e5": (COND, COND + "noisy = 100000\n", "less than or equal to 10000"),
    "condition 1e6 s": (COND, COND + "duration_s = 1e6\n", "less than or equal to 600"),
    "condition speeds 5": (COND, COND + "speeds = [5.0]\n", "less than or equal to 3"),
    "condition speeds text": (COND, COND + 'speeds = ["1.2"]\n', "valid number"),
    "condition method": (COND, COND + 'methods = ["ppo"]\n', "methods.0"),
    "condition name empty": ('name = "nominal"', 'name = ""', "at least 1 character"),
    "condition name 1 kB": ('name = "nominal"', 'name = "' + "n" * 1000 + '"', "at most 200 characters"),
    "label empty": ('label = "CMA-ES reflex"', 'label = ""', "at least 1 character"),
    "params a number": (f'params = "{PARAMS}"', "params = 5", "valid string"),
    "frame huge": (COND, COND + "[report]\nframe_size = [100000, 100000]\n", "frame width must be in [32, 1280]"),
    "frame height 721": (COND, COND + "[report]\nframe_size = [320, 721]\n", "frame height must be in [32, 720]"),
    "frame one number": (COND, COND + "[report]\nframe_size = [320]\n", "at least 2 items"),
    "frame three numbers": (COND, COND + "[report]\nframe_size = [320, 400, 3]\n", "at most 2 items"),
    "frame text": (COND, COND + '[report]\nframe_size = ["320", "400"]\n', "valid integer"),
    "frame true": (COND, COND + "[report]\nframe_size = [true, 400]\n", "valid integer"),
    "filmstrip empty": (COND, COND + "[report]\nfilmstrip_times = []\n", "at least 1 item"),
    "filmstrip 1e9 s": (COND, COND + "[report]\nfilmstrip_times = [1e9]\n", "less than or equal to 600"),
    "filmstrip 100 frames": (COND, COND + "[report]\nfilmstrip_times = [" + ", ".join(["1.0"] * 100) + "]\n",
                             "at most 40 items"),
    "filmstrip nan": (COND, COND + "[report]\nfilmstrip_times = [nan]\n", "finite number"),
    "snapshot speed 100": (COND, COND + "[report]\nsnapshot_speed = 100\n", "less than or equal to 3"),
    "video fps 1000": (COND, COND + '[[report.videos]]\ncondition = "nominal"\nfps = 1000\n', "less than or equal to 60"),
    "video 1e9 s": (COND, COND + '[[report.videos]]\ncondition = "nominal"\nseconds = 1e9\n', "less than or equal to 600"),
    "video 0 s": (COND, COND + '[[report.videos]]\ncondition = "nominal"\nseconds = 0\n', "greater than 0"),
    "video fps 2.5": (COND, COND + '[[report.videos]]\ncondition = "nominal"\nfps = 2.5\n', "valid integer"),
    "25 videos": (COND, COND + '[[report.videos]]\ncondition = "nominal"\n' * 25, "at most 20 items"),
    "video of no condition": (COND, COND + '[[report.videos]]\ncondition = "nope"\n', "no condition named 'nope'"),
    "no controllers": ("[[controllers]]", "[[controllerz]]", "missing field 'controllers'"),
}


@pytest.mark.parametrize("case", sorted(SCHEMA_CASES))
def test_a_bad_protocol_value_is_a_message_with_its_line(case):
    old, new, words = SCHEMA_CASES[case]
    message = _error(_set(TINY, old, new))
    assert words in message and message.startswith("p.toml:"), message
    assert len(message) < 3000


def test_an_episode_count_beyond_the_limit_is_refused_before_the_plan(tmp_path):
    """10 001 starts x 10 conditions would be 100 010 episodes: refused by counting, under --plan too, in a
    second (building the plan would take minutes and memory)."""
    from reflexdsl.protocol.spec import MAX_EPISODES

    conditions = "".join(f'[[conditions]]\nname = "c{i}"\n' for i in range(10))
    text = _set(TINY, COND, conditions).replace("[starts]\nnoisy = 1\n", "[starts]\nnoisy = 10000\n")
    path = tmp_path / "big.toml"
    path.write_text(text)
    t0 = time.perf_counter()
    code, out, err = run_cli(["protocol", path, "--plan", "--out", tmp_path / "out"])
    assert code == 1 and f"100010 episodes: more than the {MAX_EPISODES}" in err, err
    assert time.perf_counter() - t0 < 10 and not out and not (tmp_path / "out").exists()


@pytest.mark.parametrize("depth", [100, 100_000])
def test_deeply_nested_toml_is_a_message(tmp_path, depth):
    path = tmp_path / "deep.toml"
    path.write_text(TINY + "x = " + "[" * depth + "]" * depth + "\n")
    code, _, err = run_cli(["protocol", path, "--plan", "--out", tmp_path / "out"])
    assert code == 1 and ("nested too deeply" in err or "unknown field 'x'" in err), err


def _fifo(tmp_path, name):
    path = tmp_path / name
    os.mkfifo(path)
    return path


@pytest.mark.parametrize("kind", ["fifo", "dev-zero", "folder", "2 MiB"])
def test_a_protocol_file_that_is_not_a_small_regular_file_is_refused_unread(tmp_path, kind):
    if kind == "fifo":
        path = _fifo(tmp_path, "p.toml")
    elif kind == "dev-zero":
        path = tmp_path / "z.toml"
        path.symlink_to("/dev/zero")
    elif kind == "folder":
        path = tmp_path / "d.toml"
        path.mkdir()
    else:
        path = tmp_path / "big.toml"
        path.write_text(TINY + "#" * (2 << 20))
    with bounded(10):
        code, _, err = run_cli(["protocol", path, "--plan", "--out", tmp_path / "out"])
    assert code == 1 and "protocol file" in err, err
    assert any(w in err for w in ("not a regular file", "is a folder", "MiB")), err


SCALARS = st.one_of(st.none(), st.booleans(), st.integers(-10**12, 10**12), st.floats(), st.text(max_size=8),
                    st.sampled_from([0, 1, -1, 600, 601, 3.0, 3.01, 10_000, 10_001, 2**32, 1e9, "1.2", "25"]))
VALUES = st.recursive(SCALARS, lambda inner: st.one_of(st.lists(inner, max_size=3),
                                                        st.dictionaries(st.text("abcxyz_", max_size=6), inner,
                                                                        max_size=3)), max_leaves=6)


def toml_value(value) -> str | None:
    """`value` as a TOML inline value, None for what TOML cannot say (null)."""
    if value is None:
        return None
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf") if math.isinf(value) else repr(value)
    if isinstance(value, str):
        return json.dumps(value)  # a TOML basic string accepts JSON's escapes
    if isinstance(value, list):
        items = [toml_value(v) for v in value]
        return None if None in items else "[" + ", ".join(items) + "]"
    items = [(json.dumps(k), toml_value(v)) for k, v in value.items()]
    return None if any(v is None for _, v in items) else "{" + ", ".join(f"{k} = {v}" for k, v in items) + "}"


BASE = {"name": "f", "duration_s": 1.0,
        "starts": {"noisy": 1, "first_seed": 1000, "position_noise": 0.01, "velocity_noise": 0.05},
        "controllers": [{"label": "c", "method": "cmaes", "speed": 1.2, "params": str(PARAMS)}],
        "conditions": [{"name": "nominal"}, {"name": "w", "experiment": "weakness", "weakness": {"soleus": 0.9}},
                       {"name": "p", "experiment": "push", "pushes": [{"force": 100.0, "start": 0.5}]}],
        "report": {"filmstrip_times": [0.5], "frame_size": [320, 400],
                   "videos": [{"condition": "p", "speed": 1.2, "seconds": 1.0, "fps": 10}]}}


def _leaves(obj, path=()):
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _leaves(v, (*path, k))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _leaves(v, (*path, i))
    yield path


@given(data=st.data())
@FUZZ
def test_fuzz_protocol_fields_are_in_bounds_or_a_message(data):
    """Any field (or a new one) of a valid protocol replaced by any TOML value: parse_protocol gives a message
    (UserError, exit 1) or a protocol whose every number lies within the walker's bounds, whose episodes fit the
    limit, and which plans without error."""
    from reflexdsl import limits
    from reflexdsl.protocol import parse_protocol
    from reflexdsl.protocol.spec import MAX_EPISODES, MAX_FRAME_SIZE

    doc = json.loads(json.dumps(BASE))
    for _ in range(data.draw(st.integers(1, 3))):
        path = data.draw(st.sampled_from([p for p in _leaves(doc) if p]))
        target = doc
        for key in path[:-1]:
            target = target[key]
        if data.draw(st.booleans()) and isinstance(target, dict):
            target[data.draw(st.sampled_from(["extra", "noisy", "speed", "duration_s", "level"]))] = data.draw(VALUES)
        else:
            target[path[-1]] = data.draw(VALUES)
    lines = []
    for key, value in doc.items():
        text = toml_value(value)
        if text is not None:
            lines.append(f"{json.dumps(key)} = {text}")
    try:
        with bounded(30):
            protocol = parse_protocol("\n".join(lines), "f.toml")
    except UserError as exc:
        assert exc.exit_code == 1 and exc.message.startswith("f.toml:") and len(exc.message) < 20_000
        event("refused")  # shown by pytest --hypothesis-show-statistics
        return
    event("valid")
    assert limits.MIN_DURATION_S <= protocol.duration_s <= limits.MAX_DURATION_S
    assert all(0 < c.speed <= limits.MAX_SPEED_M_S for c in protocol.controllers)
    assert 0 <= protocol.starts.position_noise <= limits.MAX_POSITION_NOISE
    assert 0 <= protocol.starts.velocity_noise <= limits.MAX_VELOCITY_NOISE
    for cond in protocol.conditions:
        assert cond.duration_s is None or limits.MIN_DURATION_S <= cond.duration_s <= limits.MAX_DURATION_S
        assert all(0 < s <= limits.MAX_STRENGTH for s in cond.weakness.values())
        assert all(0 <= p.force <= limits.MAX_PUSH_N for p in cond.pushes)
    w, h = protocol.report.frame_size
    assert 32 <= w <= MAX_FRAME_SIZE[0] and 32 <= h <= MAX_FRAME_SIZE[1]
    starts = [protocol.starts.noisy if c.noisy is None else c.noisy for c in protocol.conditions]
    assert sum(n + protocol.starts.nominal for n in starts) * len(protocol.controllers) <= MAX_EPISODES


# ---- the episode cache: every record verified; a damaged one is reported and run again ---------------------------

@pytest.fixture(scope="module")
def cached(tmp_path_factory):
    """A run of the tiny protocol (2 episodes of 1 s): its protocol file, run folder and plan."""
    from reflexdsl.protocol import parse_protocol, plan_episodes

    tmp = tmp_path_factory.mktemp("cached")
    path = tmp / "tiny.toml"
    path.write_text(TINY)
    out = tmp / "out"
    code, _, err = run_cli(["protocol", path, "--out", out, "--workers", "1", "--no-render", "--no-progress"])
    assert code == 0, err
    plan = plan_episodes(parse_protocol(TINY))
    assert len(plan.unique()) == 2
    return {"toml": path, "out": out, "plan": plan}


@pytest.fixture
def copy(cached, tmp_path):
    """A fresh copy of the cached run folder, and the key and spec of its first episode."""
    out = tmp_path / "out"
    shutil.copytree(cached["out"], out)
    episode = cached["plan"].unique()[0]
    return out, episode.key, episode.spec


def _record(folder: Path, key: str) -> dict:
    return json.loads((folder / "episodes" / f"{key}.json").read_text())


def _write(folder: Path, key: str, record, redigest: bool) -> None:
    """Write a (forged) record; with `redigest`, as a forger would: the digest recomputed over the new content."""
    from reflexdsl.protocol.cache import record_digest

    if redigest and isinstance(record, dict):
        record["digest"] = record_digest(record)
    (folder / "episodes" / f"{key}.json").write_text(json.dumps(record))


def _forge(**changes):
    def damage(folder, key, spec):
        record = _record(folder, key)
        record.update(changes)
        _write(folder, key, record, redigest=True)
    return damage


def _edit(change, redigest=True):
    def damage(folder, key, spec):
        record = _record(folder, key)
        change(record)
        _write(folder, key, record, redigest=redigest)
    return damage


def _raw(transform, suffix=".json"):
    def damage(folder, key, spec):
        path = folder / "episodes" / f"{key}{suffix}"
        path.write_bytes(transform(path.read_bytes()))
    return damage


def _other(suffix):
    """The file of the other episode put in this one's place."""
    def damage(folder, key, spec):
        files = sorted((folder / "episodes").glob(f"*{suffix}"))
        other = next(p for p in files if p.stem != key)
        shutil.copy(other, folder / "episodes" / f"{key}{suffix}")
    return damage


def _replace_npz_with_forged_digest(change):
    """A trajectory rewritten (by `change` of its Trajectory) and its record's digests recomputed: only the
    trajectory's own checks stand."""
    def damage(folder, key, spec):
        from reflexdsl.protocol.cache import record_digest
        from reflexdsl.protocol.episodes import Cache
        from reflexdsl.trajectory import Trajectory

        npz = folder / "episodes" / f"{key}.npz"
        traj = Cache(folder).trajectory(key)
        traj = change(traj) or traj
        Trajectory(traj.time, traj.columns, {k: v for k, v in traj.meta.items() if k != "source"}).save(npz)
        import hashlib

        record = _record(folder, key)
        record["trajectory_sha256"] = hashlib.sha256(npz.read_bytes()).hexdigest()
        record["digest"] = record_digest(record)
        _write(folder, key, record, redigest=False)
    return damage


def _delete(suffix):
    def damage(folder, key, spec):
        (folder / "episodes" / f"{key}{suffix}").unlink()
    return damage


def _special(kind):
    def damage(folder, key, spec):
        path = folder / "episodes" / f"{key}.json"
        path.unlink()
        if kind == "fifo":
            os.mkfifo(path)
        elif kind == "folder":
            path.mkdir()
        else:
            path.write_text(" " * (2 << 20))
    return damage


def _reverse_time(traj):
    import numpy as np

    traj.time = np.asarray(traj.time)[::-1].copy()


def _foreign_column(traj):
    traj.columns["hacker"] = traj.time.copy()


# each: (the damage, a words of the reason the cache gives)
DAMAGES = {
    "truncated json": (_raw(lambda b: b[: len(b) // 2]), "does not parse"),
    "empty json": (_raw(lambda b: b""), "does not parse"),
    "json []": (_raw(lambda b: b"[]"), "a JSON list, not an object"),
    "json a string": (_raw(lambda b: b'"hello"'), "a JSON str"),
    "bit flip in json": (_raw(lambda b: b.replace(b'"fell": false', b'"fell": true')), "digest"),
    "string for a number": (_edit(lambda r: r.update(survived_s="1.0"), redigest=False), "digest"),
    "string for a number, re-digested": (_forge(survived_s="1.0"), "survived_s must be a number"),
    "survived > duration": (_forge(survived_s=30.0), "survived_s must be a number in [0, 1]"),
    "survived < 0": (_forge(survived_s=-1.0), "survived_s must be a number in [0, 1]"),
    "survived NaN": (_forge(survived_s=math.nan), "survived_s must be a number"),
    "speed 50 m/s": (_forge(speed_m_s=50.0, distance_m=50.0), "within ±10 m/s"),
    "distance not speed x time": (_forge(distance_m=123.0), "distance_m must be speed_m_s x survived_s"),
    "steps 1e9": (_forge(steps=10**9), "steps must be a whole number in [1, 40]"),
    "steps 2.5": (_forge(steps=2.5), "steps must be a whole number"),
    "steps not the time walked": (_forge(steps=10), "is not 10 env steps"),
    "fell a number": (_forge(fell=0), "fell must be true or false"),
    "return inf": (_forge(**{"return": math.inf}), "return must be a finite number"),
    "residual rms 5": (_forge(residual_rms={"a1": 5.0}), "RMS in [0, 1]"),
    "score 500": (_edit(lambda r: (r.update(metrics={"score_avg": 500.0}), r.update(analysis_error=None))),
                  "score in [0, 100]"),
    "metrics and error both null": (_forge(analysis_error=None), "exactly one of metrics and analysis_error"),
    "metrics an inf": (_edit(lambda r: (r.update(metrics={"x": math.inf}), r.update(analysis_error=None))),
                       "finite or NaN"),
    "an extra field": (_forge(extra=1), "unknown extra"),
    "a missing field": (_edit(lambda r: r.pop("steps")), "missing steps"),
    "another episode's record": (_other(".json"), "it is the record of episode"),
    "another spec": (_edit(lambda r: r["spec"].update(seed=7)), "its spec is not the episode's"),
    "spec path a number": (_edit(lambda r: r["spec"].update(params=5)), "file names are not strings"),
    "deep json": (_raw(lambda b: b"[" * 100_000 + b"]" * 100_000), "nested too deeply"),
    "no digest": (_edit(lambda r: r.pop("digest"), redigest=False), "missing digest"),
    "another episode's trajectory": (_other(".npz"), "not the trajectory its record was written with"),
    "truncated trajectory": (_raw(lambda b: b[: len(b) // 2], ".npz"), "not the trajectory"),
    "trajectory deleted": (_delete(".npz"), "missing or not a trajectory file"),
    "record deleted": (_delete(".json"), "is missing (its trajectory is there)"),
    "record a FIFO": (_special("fifo"), "not a record file"),
    "record a folder": (_special("folder"), "not a record file"),
    "record 2 MiB": (_special("big"), "not a record file"),
    "trajectory reversed, re-digested": (_replace_npz_with_forged_digest(_reverse_time), "not increasing"),
    "trajectory foreign column": (_replace_npz_with_forged_digest(_foreign_column), "columns a worker keeps"),
}


@pytest.mark.parametrize("case", sorted(DAMAGES))
def test_a_damaged_record_is_found_with_its_reason(case, copy):
    from reflexdsl.protocol.episodes import Cache

    out, key, spec = copy
    damage, reason = DAMAGES[case]
    damage(out, key, spec)
    plan_episodes = [type("E", (), {"key": key, "spec": spec})()]
    with bounded(10):
        state = Cache(out).scan(plan_episodes)
    assert key in state.damaged and key not in state.results, state
    assert reason in state.damaged[key], state.damaged[key]


@pytest.mark.parametrize("case", ["truncated json", "json []", "string for a number, re-digested",
                                  "another episode's trajectory"])
def test_a_damaged_episode_is_reported_by_every_command_and_run_again(case, cached, copy):
    """The issue's reproducers: --plan says `damaged`, --report-only reports it and exits 1 (was: exit 0 with the
    episode silently gone, or a traceback), and a run runs it again (was: never again)."""
    from reflexdsl.protocol.episodes import Cache

    out, key, spec = copy
    DAMAGES[case][0](out, key, spec)
    toml = cached["toml"]
    code, stdout, err = run_cli(["protocol", toml, "--out", out, "--plan"])
    assert code == 0 and f"{key}  damaged" in stdout and f"damaged  episode {key}" in err, (stdout, err)
    code, _, err = run_cli(["protocol", toml, "--out", out, "--report-only", "--no-render"])
    assert code == 1 and "1 cached episode record(s)" in err and "rerun without --report-only" in err, err
    assert "1/2 episodes (1 damaged in the cache)" in (out / "report.md").read_text()
    assert key in json.loads((out / "results.json").read_text())["damaged"]
    code, _, err = run_cli(["protocol", toml, "--out", out, "--workers", "1", "--no-render", "--no-progress"])
    assert code == 0 and "it runs again" in err and "1 run now" in err and "1 damaged records run again" in err, err
    assert Cache(out).read(key, spec) is not None
    assert "2/2 episodes" in (out / "report.md").read_text()
    assert json.loads((out / "results.json").read_text())["damaged"] == {}


def test_an_unchanged_cache_reads_back_and_stale_temporaries_are_removed(cached, copy):
    out, key, spec = copy
    stale = [out / "episodes" / f".{key}.json.abcd1234.tmp", out / "episodes" / f".{key}.npz.x_y_z_12.tmp",
             out / ".report.md.abcdefgh.tmp"]
    for path in stale:
        path.write_bytes(b"half a file")
    keep = out / "episodes" / "notes.tmp"
    keep.write_text("not ours")
    code, _, err = run_cli(["protocol", cached["toml"], "--out", out, "--workers", "1", "--no-render",
                            "--no-progress"])
    assert code == 0 and "2 episodes (2 cached)" in err and "damaged" not in err, err
    assert not any(p.exists() for p in stale) and keep.exists()


@given(data=st.data())
@FUZZ
def test_fuzz_forged_records_are_damaged_or_sound(cached, tmp_path_factory, data):
    """Any leaf of a record replaced by any JSON value, the digest recomputed or not: the cache reads it back as
    damaged (with a reason), or it is a record whose numbers an episode can produce; nothing else."""
    from reflexdsl.limits import MAX_REALIZED_SPEED_M_S
    from reflexdsl.protocol.cache import DamagedRecord, record_digest
    from reflexdsl.protocol.episodes import Cache

    episode = cached["plan"].unique()[0]
    out = tmp_path_factory.mktemp("forged")
    shutil.copytree(cached["out"] / "episodes", out / "episodes")
    record = _record(out, episode.key)
    json_values = st.recursive(st.one_of(st.none(), st.booleans(), st.integers(), st.floats(), st.text(max_size=6)),
                               lambda inner: st.one_of(st.lists(inner, max_size=3),
                                                       st.dictionaries(st.text(max_size=6), inner, max_size=3)),
                               max_leaves=6)
    path = data.draw(st.sampled_from([p for p in _leaves(record) if p]))
    target = record
    for key in path[:-1]:
        target = target[key]
    target[path[-1]] = data.draw(json_values)
    if data.draw(st.booleans()):
        record["digest"] = record_digest(record)
    (out / "episodes" / f"{episode.key}.json").write_text(json.dumps(record))
    try:
        result = Cache(out).read(episode.key, episode.spec)
    except DamagedRecord as exc:
        assert exc.reason and exc.key == episode.key
        event("damaged")
        return
    event("sound")
    assert 0 <= result["survived_s"] <= episode.spec["duration_s"]
    assert abs(result["speed_m_s"]) <= MAX_REALIZED_SPEED_M_S and isinstance(result["fell"], bool)


@pytest.mark.parametrize("suffix", [".json", ".npz"])
@given(data=st.data())
@FUZZ
def test_fuzz_byte_mutated_cache_files_are_damaged_or_unchanged(cached, tmp_path_factory, mutate, suffix, data):
    from reflexdsl.protocol.cache import DamagedRecord
    from reflexdsl.protocol.episodes import Cache

    episode = cached["plan"].unique()[0]
    out = tmp_path_factory.mktemp("mutated")
    shutil.copytree(cached["out"] / "episodes", out / "episodes")
    path = out / "episodes" / f"{episode.key}{suffix}"
    before = path.read_bytes()
    blob = mutate(before, data.draw)
    path.write_bytes(blob)
    try:
        with bounded(30):
            Cache(out).read(episode.key, episode.spec)
    except DamagedRecord as exc:
        assert exc.reason
        event("damaged")
        return
    event("sound")
    # read as sound: the bytes mean what they meant (JSON whitespace, say), never another episode's numbers
    if suffix == ".json":
        assert json.loads(blob) == json.loads(before)
    else:
        assert blob == before


# ---- output folders checked before any episode; one run per folder ---------------------------------------------

@pytest.mark.parametrize("make, words", [
    (lambda out: (out / "report.html").mkdir(parents=True), "report.html is a folder"),
    (lambda out: (out / "report.md").mkdir(parents=True), "report.md is a folder"),
    (lambda out: (out.mkdir(), (out / "figures").write_text("x")), "figures is not a folder"),
    (lambda out: (out.mkdir(), (out / "episodes").write_text("x")), "episodes is not a folder"),
    (lambda out: out.write_text("a file"), "exists and is not a folder"),
])
def test_an_output_that_cannot_be_written_is_found_before_the_episodes(cached, tmp_path, make, words):
    out = tmp_path / "out"
    make(out)
    t0 = time.perf_counter()
    code, _, err = run_cli(["protocol", cached["toml"], "--out", out, "--workers", "1", "--no-progress"])
    assert code == 2 and words in err and time.perf_counter() - t0 < 15, err
    assert not list(out.glob("episodes/*.json")) if out.is_dir() else out.read_text() == "a file"


def test_an_out_folder_where_nothing_can_be_created_is_refused(cached):
    """os.access says yes as root for /proc; a file really created there fails."""
    for out in ("/proc/reflexdsl-out", "/proc/self/reflexdsl-out"):
        code, _, err = run_cli(["protocol", cached["toml"], "--out", out, "--no-progress"])
        assert code == 2 and "nothing can be written in the folder" in err, err


def test_two_runs_on_one_folder_are_refused(cached, copy):
    out, _, _ = copy
    with open(out / ".protocol.lock", "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        code, _, err = run_cli(["protocol", cached["toml"], "--out", out, "--report-only", "--no-render"])
    assert code == 2 and "another `reflexdsl protocol` is running on this folder" in err, err


@pytest.mark.parametrize("argv, words", [
    (["--backend", "ray", "--ray-address", "127.0.0.1:1"], "no Ray cluster answers there"),
    (["--backend", "ray", "--ray-address", "ray://nohost"], "expected HOST:PORT"),
    (["--ray-address", "127.0.0.1:1"], "--ray-address is for --backend ray"),
    (["--workers", "0"], "argument --workers"), (["--workers", "1e9"], "argument --workers"),
    (["--batch", "2.5"], "argument --batch"),
])
def test_bad_run_options_are_usage_errors_within_seconds(cached, tmp_path, argv, words):
    t0 = time.perf_counter()
    code, _, err = run_cli(["protocol", cached["toml"], "--out", tmp_path / "out", *argv])
    assert code == 2 and words in err and time.perf_counter() - t0 < 15, err
    assert not (tmp_path / "out").exists()


# ---- pool workers die with their driver ---------------------------------------------------------------------------

SLOW = TINY.replace("duration_s = 1.0", "duration_s = 12.0").replace("noisy = 1", "noisy = 3")


def _children(pid: int) -> list[int]:
    try:
        text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
    except OSError:
        return []
    return [int(p) for p in text.split()]


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")


@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="reads the process tree from Linux's /proc")
def test_kill_9_of_the_driver_leaves_no_worker_writing(tmp_path, spawn):
    """`protocol --workers 2`: the driver killed with SIGKILL while its two workers run 20 s episodes; the workers
    are gone within seconds (PR_SET_PDEATHSIG), nothing in the cache changes after, and the same command then
    finishes the run (the temporaries of the writes cut short are removed)."""
    toml = tmp_path / "slow.toml"
    toml.write_text(SLOW)
    out = tmp_path / "out"
    argv = [sys.executable, "-m", "reflexdsl", "protocol", str(toml), "--out", str(out), "--workers", "2",
            "--batch", "1", "--no-render", "--no-progress"]
    driver = spawn(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    workers: list[int] = []
    while time.monotonic() < deadline and driver.poll() is None:
        workers = [p for p in _children(driver.pid) if _alive(p)]
        if len(workers) == 2:
            break
        time.sleep(0.05)
    assert len(workers) == 2 and driver.poll() is None
    time.sleep(1.0)  # the workers are inside their episodes
    driver.send_signal(signal.SIGKILL)
    driver.wait(timeout=30)
    deadline = time.monotonic() + 10
    while any(_alive(p) for p in workers) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not any(_alive(p) for p in workers), "a worker outlived its driver"
    listing = {p.name: p.stat().st_mtime_ns for p in out.glob("episodes/*")}
    time.sleep(1.5)
    assert {p.name: p.stat().st_mtime_ns for p in out.glob("episodes/*")} == listing
    done = subprocess.run(argv, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert len(list(out.glob("episodes/*.json"))) == 4 and not list(out.glob("episodes/.*.tmp"))


WATCHED = """import os, sys, time
from reflexdsl.protocol import runner
if sys.argv[1] == "watchdog":
    sys.platform = "other"  # as on a system without prctl
child = os.fork()
if child == 0:
    os.write(1, f"how {runner.die_with_parent(os.getppid(), poll_s=0.05)}\\n".encode())  # one write: no interleaving
    time.sleep(120)
    os._exit(0)
os.write(1, f"child {child}\\n".encode())
time.sleep(120)
"""


@pytest.mark.parametrize("how", ["prctl", "watchdog"])
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux's")
def test_a_worker_ends_when_its_parent_is_killed(how, spawn):
    parent = spawn([sys.executable, "-c", WATCHED, how], stdout=subprocess.PIPE, text=True)
    said = dict(parent.stdout.readline().split() for _ in range(2))  # the two processes, in either order
    child = int(said["child"])
    assert said["how"] == how
    parent.send_signal(signal.SIGKILL)
    parent.wait(timeout=30)
    deadline = time.monotonic() + 10
    while _alive(child) and time.monotonic() < deadline:
        time.sleep(0.02)
    assert not _alive(child)
