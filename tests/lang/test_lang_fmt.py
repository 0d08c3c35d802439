"""`reflexdsl fmt`: the output parses to the same model, formatting is idempotent, comments survive."""

from collections import Counter

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from reflexdsl.cli import main
from reflexdsl.lang.frontend.build import build
from reflexdsl.lang.frontend.syntax import parse
from reflexdsl.lang.tools.fmt import format_text, num


def model(text: str):
    result = parse(text)
    assert result.tree is not None, result.diagnostics
    topo, diagnostics = build(result.tree, text, "<t>")
    assert not diagnostics
    return topo


def comments(text: str) -> Counter:
    return Counter(c.text for c in parse(text).comments)


def check_guarantees(text: str) -> str:
    out = format_text(text)
    assert model(out).same_structure(model(text)), "formatting changed the model"
    assert format_text(out) == out, "formatting is not idempotent"
    assert comments(out) == comments(text), "a comment was lost or duplicated"
    return out


def test_shipped_files_are_formatted(shipped, shipped_text):
    text = shipped_text(shipped)
    assert check_guarantees(text) == text


def test_layout_is_normalised():
    messy = ("topology   t  # name\nmuscles soleus\n   tib_ant legs r l symmetric group all = EarlyStance\n"
             "during all {soleus force(gain 1.0 in [0,2]) delay 20 ms  tib_ant <- soleus\n"
             "  # own-line comment\n force( gain -0.5 ~ 0.05 in [ -1 , 0 ], signed ) delay 20 ms }\n# end\n")
    out = check_guarantees(messy)
    assert out == (
        "topology t  # name\n"
        "muscles soleus tib_ant\n"
        "legs r l symmetric\n"
        "group all = EarlyStance\n"
        "during all {\n"
        "  soleus             force(gain 1 in [0, 2]) delay 20 ms\n"
        "  # own-line comment\n"
        "  tib_ant <- soleus  force(gain -0.5 ~ 0.05 in [-1, 0], signed) delay 20 ms\n"
        "}\n"
        "# end\n")


@pytest.mark.parametrize("x", [0.0, 1.0, -0.105, 1e-7, 123456789.123, 0.1 + 0.2, -2.5e300])
def test_numbers_round_trip(x, topologies):
    assert float(num(x)) == x


# ---- generated topologies --------------------------------------------------------------------------

MUSCLES = ["hamstrings", "soleus", "tib_ant", "vasti"]
PHASES = ["EarlyStance", "LateStance", "Liftoff", "Swing", "Landing"]
numbers = st.floats(-5, 5, allow_nan=False).map(lambda x: num(round(x, 4)))
sep = st.sampled_from([" ", "  ", "\n", " \n  ", "\t"])
comment = st.sampled_from(["# a", "# b: c", "#", "# ünïcode ≤ θ", "# more # hashes"])


@st.composite
def literal(draw):
    v = draw(numbers)
    kind = draw(st.sampled_from(["fixed", "tunable", "std"]))
    if kind == "fixed":
        return v
    lo = draw(numbers)
    text = v + (f" ~ {num(abs(float(draw(numbers))) + 0.01)}" if kind == "std" else "")
    return f"{text} in [{lo}, {draw(numbers)}]"


@st.composite
def pathway(draw, target):
    terms = []
    for sense in draw(st.lists(st.sampled_from(["length", "velocity", "force"]), min_size=1, max_size=3, unique=True)):
        args = [f"gain {draw(literal())}"]
        if draw(st.booleans()):
            args.append(f"rest {draw(literal())}")
        if draw(st.booleans()):
            args.append(draw(st.sampled_from(["clipped", "signed"])))
        terms.append(f"{sense}({', '.join(args)})")
    if draw(st.booleans()):
        terms.append(f"const({draw(literal())})")
    head = target if draw(st.booleans()) else f"{target} <- {draw(st.sampled_from(MUSCLES))}"
    delay = draw(st.sampled_from(["", " delay 20 ms", " delay $d", " delay 0.01 s"]))
    return head + " " + " ".join(terms) + delay


@st.composite
def topology_text(draw):
    stmts = ["topology gen", "muscles " + " ".join(MUSCLES), "legs r l" + draw(st.sampled_from(["", " symmetric"])),
             "let $d = 15 ms"]
    groups = draw(st.lists(st.sampled_from(["all", "st", "sw", "x1"]), min_size=1, max_size=3, unique=True))
    for g in groups:
        stmts.append(f"group {g} = " + " ".join(draw(st.lists(st.sampled_from(PHASES), min_size=1, max_size=3))))
    if draw(st.booleans()):
        stmts.append(f"gait stance_load_threshold = {draw(literal())}")
    if draw(st.booleans()):
        stmts.append("clip " + draw(st.sampled_from(["none", "force", "length velocity"])))
    for g in groups:
        body = [draw(pathway(t)) for t in draw(st.lists(st.sampled_from(MUSCLES), max_size=3))]
        stmts.append(f"during {g} {{" + "\n".join(body) + "}")
    if draw(st.booleans()):
        stmts.append("residual scale 0.5 { a1 = all.soleus.KF a2 = st.vasti<-soleus.L0 }")
    out = ""
    for s in draw(st.permutations(stmts)):
        out += s
        if draw(st.booleans()):
            out += "  " + draw(comment)
        out += draw(sep) if draw(st.booleans()) else "\n"
        if draw(st.integers(0, 4)) == 0:
            out += draw(comment) + "\n"
        if draw(st.integers(0, 3)) == 0:
            out += "\n"
    return out


@settings(max_examples=80, deadline=None)
@given(topology_text())
def test_generated_topologies_round_trip(text):
    if parse(text).tree is None:  # a comment swallowed the rest of a line: not this test's subject
        return
    check_guarantees(text)


# ---- the command ---------------------------------------------------------------------------------------

def test_cli_check_write_diff(tmp_path, capsys, topologies, shipped_text):
    path = tmp_path / "t.reflex"
    path.write_text("topology t muscles soleus legs r l group all = Swing during all { soleus force(gain 1) delay 5 ms }\n")
    assert main(["fmt", "--check", str(path)]) == 1
    assert "would be reformatted" in capsys.readouterr().err
    assert main(["fmt", "--diff", str(path)]) == 0
    assert "+muscles soleus" in capsys.readouterr().out
    assert main(["fmt", "-w", str(path)]) == 0
    assert capsys.readouterr().out == f"formatted {path}\n"
    assert main(["fmt", "--check", str(path)]) == 0
    assert path.read_text().startswith("topology t\nmuscles soleus\n")
    assert main(["fmt", str(topologies / "h0918_rs2.reflex")]) == 0
    assert capsys.readouterr().out == shipped_text("h0918_rs2")


def test_cli_refuses_syntax_errors(tmp_path, capsys):
    path = tmp_path / "bad.reflex"
    path.write_text("topology t\nduring {\n")
    before = path.read_text()
    assert main(["fmt", "-w", str(path)]) == 1
    assert "E102" in capsys.readouterr().err and path.read_text() == before
    assert main(["fmt", str(tmp_path / "missing.reflex")]) == 1
    with pytest.raises(SystemExit) as exc:
        main(["fmt", "--check", "--write", str(path)])
    assert exc.value.code == 2
