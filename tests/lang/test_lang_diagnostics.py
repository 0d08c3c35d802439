"""Every diagnostic code: a minimal input that triggers it, with the expected position and message, next to
its valid counterpart (BASE, GOOD_PARAMS, GOOD_SCONE).  `test_every_code_is_exercised_and_documented` keeps
the tables complete: a code is in a table here, has its own test here, or is in UNTESTED with a reason."""

import json
import re
from pathlib import Path

import pytest

import reflexdsl
from reflexdsl.lang.api import analyse
from reflexdsl.lang.backend.lower import lower
from reflexdsl.lang.checks.registry import RULES, SLOTS
from reflexdsl.lang.checks.slots import slots_of
from reflexdsl.lang.diagnostics import CODES
from reflexdsl.lang.passes.pipeline import resolve
from reflexdsl.lang.tools.scone import import_scone

BASE = """topology t
muscles soleus tib_ant
legs r l symmetric
group all = EarlyStance LateStance Liftoff Swing Landing
during all {
  soleus force(gain 1 in [0, 2]) delay 20 ms
}
"""


def edit(old: str, new: str, text: str = BASE) -> str:
    assert old in text
    return text.replace(old, new, 1)


PATHWAY = "  soleus force(gain 1 in [0, 2]) delay 20 ms\n"
# (code, source, line, col, message fragment)
CASES = [
    ("E100", "topology t\x00\n", 1, 11, "NUL bytes"),
    ("E101", edit("topology t", "topology t @"), 1, 12, "unexpected character `@`"),
    ("E102", edit("topology t", "topology 5"), 1, 10, "unexpected `5`"),
    ("E103", "topology t\nmuscles soleus\nlegs r l\nduring all {\n  soleus force(gain 1", 5, 22, "ends in the middle"),
    ("E104", edit(PATHWAY, "  tib_ant soleus force(gain 1 in [0, 2]) delay 20 ms\n"), 6, 11, "needs the arrow"),
    ("E105", edit("in [0, 2])", "in [0, 2)"), 6, 31, "not closed"),
    ("E106", edit("gain 1 in", "gain in"), 6, 21, "`gain` needs a value"),
    ("E107", edit("gain 1 in", "gain 1e999 in"), 6, 21, "not a finite number"),
    ("E107", edit("gain 1 in", "gain inf in"), 6, 21, "not a finite number"),
    ("E201", edit("muscles soleus tib_ant", "muscles soleus tib_ant soleus"), 2, 24, "muscle `soleus` is declared twice"),
    ("E202", edit("Swing Landing", "Swing Landng"), 4, 50, "unknown gait phase `Landng`"),
    ("E203", edit("group all", "group empty =\ngroup all"), 4, 7, "group `empty` has no phases"),
    ("E204", edit("group all", "phases EarlyStance Swing\ngroup all"), 4, 1, "five gait phases in order"),
    ("E205", edit("legs r l symmetric", "legs r"), 3, 1, "names 1 legs"),
    ("E206", edit("topology t\n", ""), 1, 1, "does not name its topology"),
    ("E207", edit("topology t", "topology t\nmodel H9999"), 2, 1, "unknown model `H9999`"),
    ("E208", edit("during all", "gait stance_threshold = 0.1\nduring all"), 5, 6, "unknown gait setting"),
    ("E209", edit("muscles soleus tib_ant", "muscles soleus tib_ant force"), 2, 24, "reserved word"),
    ("E210", edit("Liftoff Swing", "Liftoff Liftoff Swing"), 4, 44, "listed twice in group"),
    ("E211", edit("topology t", "topology t\ntopology u"), 2, 1, "`topology` is declared twice"),
    ("E301", edit(PATHWAY, "  solues force(gain 1 in [0, 2]) delay 20 ms\n"), 6, 3, "unknown muscle `solues`"),
    ("E302", edit("during all", "during sw"), 5, 8, "unknown group `sw`"),
    ("E303", edit("delay 20 ms", "delay $ankel"), 6, 40, "`$ankel` is not defined"),
    ("E304", edit(PATHWAY, PATHWAY + "  soleus force(gain 2 in [0, 3]) delay 20 ms\n"), 7, 3, "listed twice"),
    ("E305", edit("gain 1 in [0, 2])", "gain 1 in [0, 2], gain 2)"), 6, 34, "`gain` is given twice"),
    ("E306", edit("during all", "let $d = 20 ms\nduring all").replace("gain 1 in", "gain $d in"), 7, 21,
     "is a duration"),
    ("E307", edit("delay 20 ms\n}", "window knee(max 0 in [-1, 1]) delay 20 ms\n}"), 6, 41,
     "unknown degree of freedom `knee`"),
    ("E308", edit(PATHWAY, "  soleus <- trunk force(gain 1 in [0, 2]) delay 20 ms\n"), 6, 19, "trunk has no length"),
    ("E309", edit(PATHWAY, "  soleus\n"), 6, 3, "has no terms"),
    ("E310", edit(PATHWAY, "  soleus_r force(gain 1 in [0, 2]) delay 20 ms\n"), 6, 3, "written once for both legs"),
    ("E311", edit("delay 20 ms", "delay 20"), 6, 34, "has no unit"),
    ("E312", edit("force(gain 1 in [0, 2])", "force(rest 0.5)"), 6, 10, "has no gain"),
    ("E401", edit("in [0, 2]", "in [2, 0]"), 6, 27, "lower must be below upper"),
    ("E402", edit("gain 1 in", "gain 3 in"), 6, 21, "outside its bounds"),
    ("E403", edit("gain 1 in", "gain 1 ~ -0.1 in"), 6, 25, "must be positive"),
    ("E404", edit("gain 1 in [0, 2]", "gain 1 ~ 0.1"), 6, 25, "has a std but no bounds"),
    ("E405", edit("delay 20 ms", "delay -5 ms"), 6, 34, "negative"),
    ("E406", edit("during all", "output in [1, 0]\nduring all"), 5, 1, "is empty"),
    ("E407", BASE + "residual scale 0 {\n  a1 = all.soleus.KF\n}\n", 8, 16, "must be positive"),
    ("E408", edit("during all", "std factor 0\nduring all"), 5, 12, "must be positive"),
    ("E409", edit("delay 20 ms", "delay 2 s"), 6, 34, "over the maximum of 1 s"),
    ("E501", BASE + "residual {\n  a1 = all.solues.KF\n}\n", 9, 8, "not a parameter"),
    ("E502", edit("gain 1 in [0, 2]", "gain 0 in [-1, 2]") + "residual {\n  a1 = all.soleus.KF\n}\n", 9, 8,
     "nominal value is 0"),
    ("E503", edit("gain 1 in [0, 2]", "gain 1") + "residual {\n  a1 = all.soleus.KF\n}\n", 9, 8, "fixed value"),
    ("E504", BASE + "residual {\n  a1 = all.soleus.KF\n  a2 = S11111.soleus.KF\n}\n", 10, 8, "already modulated"),
    ("E505", edit("during all", "gait stance_load_threshold = 0.2 in [0, 1]\nduring all")
     + "residual {\n  a1 = gait.stance_load_threshold\n}\n", 10, 8, "gait setting"),
    ("W602", edit(" delay 20 ms", ""), 6, 3, "has no delay"),
    ("W603", edit("group all", "group every = EarlyStance LateStance Liftoff Swing Landing\ngroup all"), 5, 7,
     "have the same phases"),
    ("W604", edit("group all", "group st = EarlyStance LateStance\ngroup all"), 4, 7, "has no pathways"),
    ("W605", edit("topology t", "topology t\nmodel H0918").replace("tib_ant", "tibialis"), 3, 16,
     "has no muscle `tibialis`"),
    ("W606", edit(PATHWAY, PATHWAY + "  tib_ant force(gain 0) delay 20 ms\n"), 7, 22, "fixed at 0"),
    ("W607", edit(PATHWAY, "  soleus length(gain 1 in [0, 2], rest 1.99 in [0, 2]) delay 20 ms\n")
     + "residual {\n  a1 = all.soleus.KL\n}\n", 9, 8, "clipped at `all.soleus.L0` = 1.99, at the top of its range"),
]


@pytest.mark.parametrize("code, text, line, col, fragment", CASES, ids=[f"{c[0]}-{i}" for i, c in enumerate(CASES)])
def test_code(code, text, line, col, fragment):
    _topo, diagnostics = analyse(text, "case.reflex")
    hits = [d for d in diagnostics if d.code == code]
    assert hits, f"expected {code}, got {[(d.code, d.message) for d in diagnostics]}"
    d = hits[0]
    assert (d.line, d.col) == (line, col), d.format(text)
    assert fragment in d.message, d.message
    assert d.file == "case.reflex"
    rendered = d.format(text)
    assert rendered.startswith(f"case.reflex:{line}:{col}: ") and code in rendered
    if code.startswith("E"):
        with pytest.raises(reflexdsl.ReflexError) as err:
            reflexdsl.loads(text, "case.reflex")
        assert code in {x.code for x in err.value.diagnostics}
        assert err.value.exit_code == 1
    else:
        topo = reflexdsl.loads(text, "case.reflex")  # warnings do not stop loading
        assert code in {x.code for x in topo.diagnostics}


def test_base_is_valid():
    topo, diagnostics = analyse(BASE, "base.reflex")
    assert topo is not None and diagnostics == []


def test_caret_and_hint_rendering():
    text = edit(PATHWAY, "  solues force(gain 1 in [0, 2]) delay 20 ms\n")
    _topo, diagnostics = analyse(text, "x.reflex")
    out = diagnostics[0].format(text)
    assert out.splitlines() == [
        "x.reflex:6:3: E301: unknown muscle `solues`",
        "    solues force(gain 1 in [0, 2]) delay 20 ms",
        "    ^~~~~~",
        "  hint: did you mean `soleus`?",
    ]


def test_all_diagnostics_are_reported_at_once():
    text = edit(PATHWAY, "  solues force(gain 3 in [0, 2]) delay 20\n  tib_ant force(gain 1 in [0, 2]) delay $x\n")
    with pytest.raises(reflexdsl.ReflexError) as err:
        reflexdsl.loads(text)
    assert {d.code for d in err.value.diagnostics} >= {"E301", "E402", "E311", "E303"}
    assert "4 errors" in str(err.value)


def test_w601_delay_not_multiple_of_dt():
    text = edit("delay 20 ms", "delay 7 ms")
    plan = lower(resolve(reflexdsl.loads(text, "w.reflex")), dt=0.005)
    (d,) = [d for d in plan.diagnostics if d.code == "W601"]
    assert (d.line, d.col) == (6, 34) and "runs as 1 step (5 ms)" in d.message
    assert reflexdsl.compile(reflexdsl.loads(text), dt=0.001).diagnostics == []


def test_e100_non_utf8_file(tmp_path):
    path = tmp_path / "bad.reflex"
    path.write_bytes(b"topology t\n\xff\xfe\n")
    with pytest.raises(reflexdsl.ReflexError) as err:
        reflexdsl.load(path)
    assert err.value.diagnostics[0].code == "E100" and "not UTF-8" in err.value.diagnostics[0].message


# parameter files (read against BASE): (code, how the valid file is spoiled, message fragment)
PARAM_CASES = [
    ("E701", lambda d: "{not json", "not valid JSON"),
    ("E702", lambda d: {**d, "format": "other/2"}, "not a reflexdsl parameter file"),
    ("E703", lambda d: {**d, "topology": "u"}, "is for topology"),
    ("E704", lambda d: {**d, "params": {**d["params"], "all.solues.KF": 1.0}}, "unknown names: all.solues.KF"),
    ("E705", lambda d: {**d, "params": {**d["params"], "all.soleus.KF": 3.0}}, "outside its bounds"),
]


def _good_params(tmp_path) -> tuple[dict, object]:
    topo = reflexdsl.loads(BASE, "base.reflex")
    path = reflexdsl.write_params(tmp_path / "good.json", reflexdsl.compile(topo))
    return json.loads(path.read_text()), topo


def test_w607_is_quiet_below_the_bound_and_reads_parameter_file_values(tmp_path):
    from reflexdsl.lang.checks.slots import silenced_slots

    text = edit(PATHWAY, "  soleus length(gain 1 in [0, 2], rest 1.2 in [0, 2]) delay 20 ms\n") + (
        "residual {\n  a1 = all.soleus.L0\n}\n")
    topo, diagnostics = analyse(text, "case.reflex")
    assert not [d for d in diagnostics if d.code == "W607"]  # a threshold in range: quiet
    resolved = resolve(topo)
    assert silenced_slots(resolved, {"all.soleus.L0": 1.5}) == []
    hits = silenced_slots(resolved, {"all.soleus.L0": 1.97}, source="x.params.json")
    assert [d.code for d in hits] == ["W607"] and "= (in x.params.json) 1.97" in hits[0].message
    signed = text.replace("topology t", "topology t\nclip velocity")  # a signed length term is never silenced
    assert silenced_slots(resolve(analyse(signed, "s.reflex")[0]), {"all.soleus.L0": 1.99}) == []


def test_good_params_read(tmp_path):
    doc, topo = _good_params(tmp_path)
    assert reflexdsl.read_params(tmp_path / "good.json", topo).values == doc["params"]


@pytest.mark.parametrize("code, spoil, fragment", PARAM_CASES, ids=[c[0] for c in PARAM_CASES])
def test_param_file_code(tmp_path, code, spoil, fragment):
    doc, topo = _good_params(tmp_path)
    bad = spoil(doc)
    path = tmp_path / "bad.json"
    path.write_text(bad if isinstance(bad, str) else json.dumps(bad))
    with pytest.raises(reflexdsl.ReflexError) as err:
        reflexdsl.read_params(path, topo)
    d = err.value.diagnostics[0]
    assert d.code == code and fragment in d.message and d.file == str(path)


# SCONE import: (code, the controller's states and body, message fragment)
SCONE_HEAD = "GaitStateController { symmetric = 1 ConditionalControllers { ConditionalController { states = "
GOOD_SCONE = '"Swing" ReflexController { MuscleReflex { target = soleus delay = 0.02 KF = 1 } } } } }'
SCONE_CASES = [
    ("E801", GOOD_SCONE.replace('"Swing"', '"Swing Stance"'), "unknown state `Stance`"),
    ("E802", GOOD_SCONE.replace("MuscleReflex { target = soleus delay = 0.02 KF = 1 }",
                                "BodyOrientationReflex { target = soleus }"), "is not translated"),
]


def test_good_scone_imports():
    topo = reflexdsl.loads(import_scone(SCONE_HEAD + GOOD_SCONE, "good.scone"))
    assert topo.muscle_names == ["soleus"]


@pytest.mark.parametrize("code, body, fragment", SCONE_CASES, ids=[c[0] for c in SCONE_CASES])
def test_scone_code(code, body, fragment):
    with pytest.raises(reflexdsl.ReflexError) as err:
        import_scone(SCONE_HEAD + body, "bad.scone")
    assert any(d.code == code and fragment in d.message for d in err.value.diagnostics), err.value.render()


# codes with no test, and why (empty today: keep it that way, or say why here)
UNTESTED: dict[str, str] = {}
# codes with their own test above rather than a row in a table
OWN_TESTS = {"W601": test_w601_delay_not_multiple_of_dt, "E100": test_e100_non_utf8_file}


def test_every_code_is_exercised_and_documented():
    tested = {c[0] for c in CASES} | {c[0] for c in PARAM_CASES} | {c[0] for c in SCONE_CASES} | set(OWN_TESTS)
    assert set(CODES) - tested - set(UNTESTED) == set(), "codes without a test"
    assert tested & set(UNTESTED) == set(), "tested codes still listed as untested"
    docs = Path(__file__).resolve().parents[2] / "docs" / "LANGUAGE.md"
    documented = set(re.findall(r"\b([EW]\d{3})\b", docs.read_text()))
    assert set(CODES) - documented == set(), "codes missing from docs/LANGUAGE.md"


# codes reported outside the check rules, and where
NOT_FROM_RULES = {"E100": "api.read_source, frontend.syntax", "E101": "frontend.syntax", "E102": "frontend.syntax",
                  "E103": "frontend.syntax", "E105": "frontend.syntax", "E106": "frontend.syntax",
                  "E107": "frontend.syntax, frontend.build", "E211": "frontend.build", "W601": "backend.lower",
                  **{c: "tools.paramfile" for c in CODES if c.startswith("E7")},
                  **{c: "tools.scone" for c in CODES if c.startswith("E8")}}


def test_registry_has_one_rule_per_check_code():
    codes = [r.code for r in RULES]
    assert len(codes) == len(set(codes)), "a code with two rules"
    assert set(codes) == set(CODES) - set(NOT_FROM_RULES)


@pytest.mark.parametrize("text", [c[1] for c in CASES] + [BASE], ids=[f"{c[0]}-{i}" for i, c in enumerate(CASES)] + ["BASE"])
def test_each_rule_reports_only_its_code(text):
    topo, diagnostics = analyse(text, "case.reflex")
    if topo is None:
        return  # a syntax error: no rule ran
    for rule in RULES:
        if rule.stage == SLOTS:
            if any(d.is_error for d in diagnostics):
                continue
            subject = slots_of(resolve(topo))
            found = [] if subject is None else list(rule.check(subject))
        else:
            found = list(rule.check(topo))
        assert {d.code for d in found} <= {rule.code}, rule.check.__name__
