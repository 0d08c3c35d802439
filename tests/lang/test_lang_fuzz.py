"""No input file ever produces a traceback: random bytes, truncations and mutations of real topologies
either load (and then compile, step and format) or raise ReflexError with diagnostics."""

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import reflexdsl
from reflexdsl.cli import main
from reflexdsl.lang.backend.interpreter import ReferenceInterpreter
from reflexdsl.lang.tools.fmt import format_text
from reflexdsl.lang.tools.scone import import_scone

ALPHABET = "abcdefghijklmnopqrstuvwxyz_$0123456789.-+eE~<>[](){}=,# \n\t\"/*"
TOKENS = ["<-", "in", "[", "]", "(", ")", "{", "}", ",", "~", "delay", "ms", "gain", "rest", "pd", "kp", "const",
          "window", "during", "group", "residual", "$x", "1e999", "-", "0", "\n", "#", "trunk", "soleus", "S11111"]

FUZZ = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def exercise(text: str) -> None:
    """Load; if valid, compile, step and format must work too."""
    try:
        topo = reflexdsl.loads(text, "fuzz.reflex")
    except reflexdsl.ReflexError as exc:
        assert exc.diagnostics and all(d.code for d in exc.diagnostics)
        assert str(exc)
        return
    rng = np.random.default_rng(len(text))
    for n_envs in (1, 2):  # both kernel layouts, against the oracle
        kernel = reflexdsl.compile(topo, n_envs=n_envs)
        oracle = ReferenceInterpreter(topo, n_envs=n_envs)
        n, d = len(kernel.muscles), len(kernel.dofs)
        for _ in range(3):
            sensors = {"length": rng.uniform(0.5, 1.5, (n_envs, n)), "velocity": rng.normal(size=(n_envs, n)),
                       "force": rng.uniform(0, 1, (n_envs, n)), "trunk_pitch": rng.normal(size=n_envs),
                       "trunk_pitch_rate": rng.normal(size=n_envs), "dof_pos": rng.normal(size=(n_envs, d)),
                       "dof_vel": rng.normal(size=(n_envs, d))}
            phase = rng.integers(0, 5, (n_envs, 2))
            u = kernel.step(sensors, phase)
            assert u.shape == (n_envs, n) and np.all(np.isfinite(u))
            np.testing.assert_allclose(u, oracle.step(sensors, phase), rtol=0, atol=1e-9)
    formatted = format_text(text)
    assert reflexdsl.loads(formatted).same_structure(topo)


@FUZZ
@given(st.binary(max_size=400))
def test_random_bytes(tmp_path_factory, data):
    path = tmp_path_factory.mktemp("fuzz") / "random.reflex"
    path.write_bytes(data)
    try:
        reflexdsl.load(path)
    except reflexdsl.ReflexError as exc:
        assert exc.diagnostics


@FUZZ
@given(st.text(max_size=300))
def test_random_text(text):
    exercise(text)


@FUZZ
@given(data=st.data(), fraction=st.floats(0, 1))
def test_truncations(shipped_sources, data, fraction):
    source = data.draw(st.sampled_from(sorted(shipped_sources.values())))
    exercise(source[: int(len(source) * fraction)])


@FUZZ
@given(data=st.data(), edits=st.lists(st.tuples(st.floats(0, 1), st.sampled_from(["insert", "delete", "replace",
                                                                                         "token"]),
                                                    st.sampled_from(ALPHABET), st.sampled_from(TOKENS)),
                                          min_size=1, max_size=4))
def test_mutations(shipped_sources, data, edits):
    text = data.draw(st.sampled_from(sorted(shipped_sources.values())))
    for where, kind, char, token in edits:
        i = int(where * len(text))
        if kind == "insert":
            text = text[:i] + char + text[i:]
        elif kind == "delete":
            text = text[:i] + text[i + 1:]
        elif kind == "replace":
            text = text[:i] + char + text[i + 1:]
        else:
            text = text[:i] + " " + token + " " + text[i:]
    exercise(text)


@settings(max_examples=30, deadline=None)
@given(data=st.data(), where=st.floats(0, 1), char=st.sampled_from(ALPHABET + "\x00"))
def test_scone_mutations(scone_sources, data, where, char):
    source = data.draw(st.sampled_from(sorted(scone_sources.values())))
    i = int(where * len(source))
    for text in (source[:i], source[:i] + char + source[i + 1:]):
        try:
            out = import_scone(text, "fuzz.scone")
        except reflexdsl.ReflexError as exc:
            assert exc.diagnostics
            continue
        try:
            reflexdsl.loads(out)
        except reflexdsl.ReflexError as exc:  # a valid SCONE value can still be an invalid topology
            assert exc.diagnostics


def test_cli_check_never_tracebacks(tmp_path, capsys, shipped_text):
    for i, text in enumerate(["\x00\x01", "topology", "during {", shipped_text("h0918_rs2")[:200], "@@@"]):
        path = tmp_path / f"bad{i}.reflex"
        path.write_text(text)
        assert main(["check", str(path)]) == 1
    err = capsys.readouterr().err
    assert "Traceback" not in err and "E1" in err
