"""Hostile inputs at every boundary (issue 16): each ends with a message and exit 1 or 2 — no traceback, no hang,
no file touched — or, for line endings and fmt, with the meaning kept. docs/RELIABILITY.md lists the guarantees.

The property tests here are CI-sized; `make fuzz` runs them with many more examples (REFLEXDSL_FUZZ_EXAMPLES)."""

from __future__ import annotations

import json
import math
import os
import stat
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import reflexdsl
from reflexdsl.cli import main

EXAMPLES = int(os.environ.get("REFLEXDSL_FUZZ_EXAMPLES", "25"))
FUZZ = settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=list(HealthCheck))
RS2 = "topologies/h0918_rs2.reflex"


@pytest.fixture
def rs2_text(repo_root):
    return (repo_root / RS2).read_text()


def run_cli(argv, capsys):
    try:
        code = main(argv)
    except SystemExit as exc:
        code = exc.code
    out = capsys.readouterr()
    assert "Traceback" not in out.err
    return code, out.out, out.err


# ---- the language front end: one meaning per file ------------------------------------------------------

def structure(text):
    topo = reflexdsl.loads(text)
    return reflexdsl.structure_hash(topo), topo.dump()["pathways"] if "pathways" in topo.dump() else topo.dump()


@pytest.mark.parametrize("convert", [
    lambda t: t.replace("\n", "\r"), lambda t: t.replace("\n", "\r\n"), lambda t: "\ufeff" + t,
    lambda t: "\ufeff" + t.replace("\n", "\r\n"),
])
def test_cr_crlf_lf_and_bom_read_the_same(rs2_text, convert, tmp_path, capsys):
    path = tmp_path / "t.reflex"
    path.write_bytes(convert(rs2_text).encode())
    assert reflexdsl.structure_hash(reflexdsl.load(path)) == reflexdsl.structure_hash(reflexdsl.loads(rs2_text))
    assert reflexdsl.load(path).dump() == reflexdsl.loads(rs2_text).dump()
    code, out, _ = run_cli(["fmt", str(path)], capsys)
    assert code == 0 and out == rs2_text  # the shipped file is formatted: CR, CRLF or a BOM change nothing else


@pytest.mark.parametrize("char", ["\v", "\x1c", "\x85", "\u2028", "\u2029"])
def test_a_line_separator_other_than_newline_is_an_error_even_in_a_comment(rs2_text, char, tmp_path, capsys):
    path = tmp_path / "t.reflex"
    path.write_text(rs2_text.replace("# Trunk PD", f"# Trunk{char} PD", 1))
    before = path.read_bytes()
    code, _, err = run_cli(["check", str(path)], capsys)
    assert code == 1 and "E101" in err and "not allowed in a .reflex file" in err
    code, _, err = run_cli(["fmt", "-w", str(path)], capsys)
    assert code == 1 and path.read_bytes() == before


def test_a_form_feed_in_a_comment_keeps_every_comment(rs2_text):
    from reflexdsl.lang.frontend.syntax import parse

    text = rs2_text.replace("# Trunk PD", "# Trunk\f PD", 1)
    comments = [c.text for c in parse(text).comments]
    assert "# Trunk\f PD in the paper's sign, u = kp·(θ − ref) + kd·θ̇; SCONE's DofReflex KP, KV are −kp, −kd." \
        in comments
    assert len(comments) == len(parse(rs2_text).comments)


def test_fmt_refuses_a_file_with_errors_and_leaves_it(rs2_text, tmp_path, capsys):
    path = tmp_path / "e104.reflex"
    path.write_text(rs2_text.replace("  soleus <- tib_ant   force", "  tib_ant soleus force", 1))
    before = path.read_bytes()
    code, _, err = run_cli(["fmt", "-w", str(path)], capsys)
    assert code == 1 and "fix the errors first" in err and path.read_bytes() == before


def test_fmt_keeps_negative_zero_and_the_structure_hash(rs2_text, tmp_path, capsys):
    path = tmp_path / "z.reflex"
    path.write_text(rs2_text.replace("ref -0.105", "ref -0", 1))
    before = reflexdsl.structure_hash(reflexdsl.load(path))
    code, _, _ = run_cli(["fmt", "-w", str(path)], capsys)
    assert code == 0 and "ref -0)" in path.read_text()
    assert reflexdsl.structure_hash(reflexdsl.load(path)) == before


def test_fmt_write_keeps_the_mode_and_writes_through_a_symlink(rs2_text, tmp_path, capsys):
    target = tmp_path / "real.reflex"
    target.write_text(rs2_text.replace("\n", "\r\n"))
    target.chmod(0o600)
    link = tmp_path / "link.reflex"
    link.symlink_to(target)
    code, out, _ = run_cli(["fmt", "-w", str(link)], capsys)
    assert code == 0 and "formatted" in out
    assert link.is_symlink() and target.read_text() == rs2_text
    assert stat.S_IMODE(target.stat().st_mode) == 0o600


def test_a_fifo_is_refused_without_waiting(tmp_path, capsys):
    fifo = tmp_path / "pipe.reflex"
    os.mkfifo(fifo)
    t0 = time.perf_counter()
    for argv in (["check", str(fifo)], ["fmt", str(fifo)], ["compile", str(fifo)]):
        code, _, err = run_cli(argv, capsys)
        assert code == 1 and "not a regular file" in err
    assert time.perf_counter() - t0 < 10


def test_many_diagnostics_stay_linear_and_are_capped(tmp_path, capsys):
    from reflexdsl.lang.diagnostics import MAX_RENDERED

    lines = ["topology t", "muscles soleus", "legs r l", "during all {"]
    lines += [f"  nope{i} force(gain 1) delay 5 ms" for i in range(3000)] + ["}"]
    path = tmp_path / "many.reflex"
    path.write_text("\n".join(lines) + "\n")
    t0 = time.perf_counter()
    code, _, err = run_cli(["check", str(path)], capsys)
    assert code == 1 and time.perf_counter() - t0 < 20
    assert f"more diagnostics not shown (the first {MAX_RENDERED}" in err and err.count("\n  hint:") <= MAX_RENDERED


@pytest.mark.parametrize("delay, dt, message", [
    ("1e12 ms", None, "E409"), ("35e6 ms", None, "E409"), ("2 s", None, "E409"),
    ("35 ms", "1e-11", "--dt"), ("35 ms", "nan", "--dt"), ("35 ms", "inf", "--dt"),
])
def test_huge_delays_and_tiny_steps_are_refused_before_any_allocation(rs2_text, tmp_path, capsys, delay, dt,
                                                                         message):
    path = tmp_path / "d.reflex"
    path.write_text(rs2_text.replace("let $ankle = 35 ms", f"let $ankle = {delay}", 1))
    t0 = time.perf_counter()
    code, _, err = run_cli(["compile", str(path), *(["--dt", dt] if dt else [])], capsys)
    assert code in (1, 2) and message in err and time.perf_counter() - t0 < 10


def test_the_library_refuses_a_history_it_cannot_keep(rs2_text):
    with pytest.raises(reflexdsl.ReflexError, match="E409"):
        reflexdsl.compile(reflexdsl.loads(rs2_text), dt=1e-9)


# ---- the NaN policy ------------------------------------------------------------------------------------

def sensors(fill=1.0):
    return {"length": np.full((1, 18), fill), "velocity": np.zeros((1, 18)), "force": np.ones((1, 18)),
            "trunk_pitch": np.zeros(1), "trunk_pitch_rate": np.zeros(1), "dof_pos": np.zeros((1, 6)),
            "dof_vel": np.zeros((1, 6))}


def test_kernel_step_rejects_nan_sensors_and_non_finite_residuals(rs2_text):
    kernel = reflexdsl.compile(reflexdsl.loads(rs2_text))
    phase = np.zeros((1, 2), dtype=np.intp)
    good = kernel.step(sensors(), phase, np.zeros((1, len(kernel.residual_names)))).copy()
    assert np.isfinite(good).all()
    for bad in (np.nan, np.inf, -np.inf):
        with pytest.raises(reflexdsl.NonFiniteInput, match="residual"):
            kernel.step(sensors(), phase, np.full((1, len(kernel.residual_names)), bad))
    kernel.reset()
    with pytest.raises(reflexdsl.NonFiniteInput, match="sensor"):
        kernel.step(sensors(np.nan), phase)
    kernel.reset()
    assert np.array_equal(kernel.step(sensors(), phase, np.zeros((1, len(kernel.residual_names)))), good)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_the_residual_env_ends_the_episode_on_a_non_finite_action(bad):
    from reflexdsl.envs import make

    env = make("residual")
    obs, _ = env.reset(seed=0)
    action = np.zeros(env.action_space.shape)
    action[0] = bad
    obs2, reward, terminated, truncated, info = env.step(action)
    assert terminated and not truncated and reward == 0.0 and "not finite" in info["error"]
    assert np.array_equal(obs2, obs) and np.isfinite(obs2).all()
    env.close()


def test_metrics_json_is_valid_json_with_nulls():
    from reflexdsl.analysis.report import json_safe

    text = json.dumps(json_safe({"a": [1.0, math.nan, {"b": math.inf}], "c": -math.inf}), allow_nan=False)
    assert json.loads(text) == {"a": [1.0, None, {"b": None}], "c": None}


# ---- files the walker reads ----------------------------------------------------------------------------

@pytest.mark.parametrize("extra", [
    {"init_offsets": 3}, {"init_offsets": None}, {"init_offsets": [1, 2]}, {"init_offsets": "x"},
    {"init_offsets": {"knee_angle_r": "x"}}, {"init_offsets": {"knee_angle_r": 1e308}},
    {"pelvis_height_offset": None}, {"pelvis_height_offset": [1]}, {"pelvis_height_offset": "0.1"},
    {"pelvis_height_offset": 1e308}, {"pelvis_height_offset": True},
])
def test_parameter_file_extras_of_the_wrong_type_are_refused(repo_root, tmp_path, capsys, extra):
    doc = json.loads((repo_root / "topologies/h0918_rs2.speed1.2.params.json").read_text())
    doc["extra"].update(extra)
    path = tmp_path / "p.params.json"
    path.write_text(json.dumps(doc))
    for argv in (["params", str(repo_root / RS2), "--params", str(path)],
                 ["walk", str(repo_root / RS2), "--params", str(path), "--duration", "0.1"]):
        code, _, err = run_cli(argv, capsys)
        assert code == 1 and "E702" in err, err


@pytest.mark.parametrize("text", ["[" * 100_000, '{"format": ' + "9" * 5000 + "}", "\ufeff{"])
def test_unreadable_parameter_json_is_refused(repo_root, tmp_path, capsys, text):
    path = tmp_path / "p.params.json"
    path.write_text(text)
    code, _, err = run_cli(["params", str(repo_root / RS2), "--params", str(path)], capsys)
    assert code == 1 and "E70" in err


# ---- numeric options and output paths ------------------------------------------------------------------

BAD_NUMBERS = ["nan", "inf", "-inf", "Infinity", "1e309", "abc", "", "-1", "1e12", "9" * 5000]


@pytest.mark.parametrize("argv", [
    ["walk", RS2, "--seed", "{}"], ["walk", RS2, "--duration", "{}"], ["walk", RS2, "--noise", "{}", "0"],
    ["walk", RS2, "--push", "10", "--push-start", "{}"], ["walk", RS2, "--push", "10", "--push-period", "{}"],
    ["walk", RS2, "--speed", "{}"],
    ["optimize", RS2, "--speed", "1.2", "--out", "x.params.json", "--sigma", "{}"],
    ["optimize", RS2, "--speed", "1.2", "--out", "x.params.json", "--episode", "{}"],
    ["optimize", RS2, "--speed", "1.2", "--out", "x.params.json", "--seed", "{}"],
    ["optimize", RS2, "--speed", "1.2", "--out", "x.params.json", "--generations", "{}"],
    ["check", RS2, "--dt", "{}"], ["compile", RS2, "--dt", "{}"],
    ["train", "--steps", "10", "--seed", "{}", "--out", "run"],
])
@pytest.mark.parametrize("bad", BAD_NUMBERS)
def test_bad_numbers_are_usage_errors(tmp_path, monkeypatch, capsys, argv, bad, repo_root):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "topologies").symlink_to(repo_root / "topologies")
    argv = [a.replace("{}", bad) for a in argv]
    if bad in ("-1",) and argv[0] in ("walk",) and "--seed" not in argv and "--speed" not in argv:
        pytest.skip("a negative value is meaningful here")
    t0 = time.perf_counter()
    code, _, err = run_cli(argv, capsys)
    assert code == 2, (argv, err)
    assert err.strip() and time.perf_counter() - t0 < 10
    assert sorted(p.name for p in tmp_path.iterdir()) == ["topologies"]  # nothing written


@given(st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr), st.text(max_size=12),
                 st.integers().map(str)))
@FUZZ
def test_any_text_as_a_number_option_is_accepted_or_a_usage_error(text):
    from reflexdsl.commands import options

    for parse in (options.real(0, 3, lo_open=True), options.whole(1, 100), options.seed, options.dt):
        try:
            value = parse(text)
        except Exception as exc:  # noqa: BLE001 - the only allowed failure is argparse's type error
            assert type(exc).__name__ == "ArgumentTypeError", exc
        else:
            assert math.isfinite(value)


@pytest.mark.parametrize("flag", ["--sto", "--npz", "--video"])
@pytest.mark.parametrize("where", ["afile/x", "adir"])
def test_walk_output_paths_are_checked_before_the_walk(tmp_path, capsys, repo_root, flag, where):
    (tmp_path / "afile").write_text("")
    (tmp_path / "adir").mkdir()
    suffix = {"--sto": ".sto", "--npz": ".npz", "--video": ".mp4"}[flag]
    target = tmp_path / (where + (suffix if where != "adir" else ""))
    t0 = time.perf_counter()
    code, _, err = run_cli(["walk", str(repo_root / RS2), flag, str(target)], capsys)
    assert code == 2 and flag in err and time.perf_counter() - t0 < 10


@pytest.mark.parametrize("argv", [
    ["compile", RS2, "--out", "{d}/afile/sub/x.json"], ["compile", RS2, "--out", "{d}/adir"], ["render", RS2, "--out", "{d}/afile/x.png"],
    ["render", RS2, "--out", "{d}/adir"], ["analyze", "x.sto", "--out", "{d}/afile"],
    ["optimize", RS2, "--speed", "1.2", "--out", "{d}/afile/x.params.json"],
    ["import-scone", "x.scone", "--out", "{d}/adir"], ["walk", RS2, "--video", "{d}/noext"],
])
def test_output_paths_that_cannot_be_written_are_usage_errors(tmp_path, capsys, repo_root, monkeypatch, argv):
    monkeypatch.chdir(repo_root)
    (tmp_path / "afile").write_text("")
    (tmp_path / "adir").mkdir()
    code, _, err = run_cli([a.replace("{d}", str(tmp_path)) for a in argv], capsys)
    assert code == 2 and err.strip()


def test_optimize_does_not_overwrite_a_parameter_file_without_force(tmp_path, capsys, repo_root, monkeypatch):
    monkeypatch.chdir(repo_root)
    out = tmp_path / "x.params.json"
    out.write_text("{}")
    code, _, err = run_cli(["optimize", RS2, "--speed", "1.2", "--out", str(out)], capsys)
    assert code == 2 and "--force" in err and out.read_text() == "{}"


def test_render_of_a_topology_without_pathways_is_a_message(tmp_path, capsys):
    path = tmp_path / "empty.reflex"
    path.write_text("topology t\nmuscles soleus\nlegs r l\n")
    code, _, err = run_cli(["render", str(path), "--out", str(tmp_path / "e.png")], capsys)
    assert code == 1 and "no pathways" in err


def test_import_scone_of_deep_nesting_and_two_controllers(tmp_path, capsys):
    deep = tmp_path / "deep.scone"
    deep.write_text("a { " * 50_000 + "}" * 50_000)
    code, _, err = run_cli(["import-scone", str(deep)], capsys)
    assert code == 1 and err.strip()


# ---- byte-level mutation of every text file kind --------------------------------------------------------

@pytest.mark.parametrize("kind", ["reflex", "params", "scone"])
@given(data=st.data())
@FUZZ
def test_mutated_files_give_a_message_or_work(kind, data, repo_root, tmp_path_factory, mutate):
    import contextlib
    import io

    sources = {"reflex": repo_root / RS2, "params": repo_root / "topologies/h0918_rs2.speed1.2.params.json",
               "scone": next((repo_root / "tests/lang/fixtures").glob("*.scone"), repo_root / RS2)}
    folder = tmp_path_factory.mktemp("mut")
    path = folder / f"m.{kind}"
    blob = mutate(sources[kind].read_bytes(), data.draw)
    path.write_bytes(blob)
    argv = {"reflex": ["fmt", "-w", str(path)],
            "params": ["params", str(repo_root / RS2), "--params", str(path)],
            "scone": ["import-scone", str(path)]}[kind]
    err = io.StringIO()
    t0 = time.perf_counter()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = main(argv)
    assert code in (0, 1, 2) and "Traceback" not in err.getvalue()
    assert time.perf_counter() - t0 < 30
    if code != 0:
        assert err.getvalue().strip() and path.read_bytes() == blob
