"""Parameter files: round trip, validation (E701–E705), the structure hash, and `reflexdsl params`."""

import json

import numpy as np
import pytest

import reflexdsl
from reflexdsl.cli import main


def test_round_trip_kernel_and_topology(tmp_path, rs2):
    kernel = reflexdsl.compile(rs2)
    values = kernel.params.copy()
    values[kernel.param_index("S11111.soleus.KF")] = 0.8759
    kernel.params = values
    path = reflexdsl.write_params(tmp_path / "p.json", kernel, extra={"speed": 1.2, "generations": 40})
    doc = json.loads(path.read_text())
    assert doc["format"] == "reflexdsl.params/1" and doc["topology"] == "h0918_rs2"
    assert doc["topology_hash"] == reflexdsl.structure_hash(rs2) and list(doc["params"]) == list(kernel.param_names)
    pf = reflexdsl.read_params(path, rs2)
    assert pf.extra == {"speed": 1.2, "generations": 40} and pf.values["all.soleus.KF"] == 0.8759
    fresh = reflexdsl.compile(rs2, n_envs=3)
    pf.apply(fresh)
    np.testing.assert_array_equal(fresh.params, values)
    # from a topology, with a mapping in any accepted spelling
    nominal = {name: v for name, v in zip(kernel.param_names, reflexdsl.compile(rs2).params, strict=True)}
    nominal["S11111.soleus.KF"] = nominal.pop("all.soleus.KF") * 0.5
    reflexdsl.write_params(tmp_path / "q.json", rs2, values=nominal)
    assert reflexdsl.read_params(tmp_path / "q.json", rs2).values["all.soleus.KF"] == 0.5


def test_tuning_a_literal_keeps_the_hash_structure_changes_it(rs2, shipped_text):
    text = shipped_text("h0918_rs2")
    tuned = reflexdsl.loads(text.replace("gain 0.63 in [0, 10]", "gain 0.7 in [0, 10]"))
    assert reflexdsl.structure_hash(tuned) == reflexdsl.structure_hash(rs2)
    formatted = reflexdsl.loads(text.replace("  soleus ", "  soleus  ", 1))
    assert reflexdsl.structure_hash(formatted) == reflexdsl.structure_hash(rs2)
    for old, new in [("gain 0.63 in [0, 10]", "gain 0.63 in [0, 9]"), ("let $ankle = 35 ms", "let $ankle = 40 ms"),
                     ("ref -0.105)", "ref -0.1)"), ("clip length velocity", "clip velocity"),
                     ("legs r l symmetric", "legs r l")]:
        changed = reflexdsl.loads(text.replace(old, new, 1).split("# The paper's Table 1")[0]
                                  if "symmetric" in old else text.replace(old, new, 1))
        assert reflexdsl.structure_hash(changed) != reflexdsl.structure_hash(rs2), old


def _write(tmp_path, doc) -> str:
    path = tmp_path / "p.json"
    path.write_text(doc if isinstance(doc, str) else json.dumps(doc))
    return str(path)


def _good(rs2):
    kernel = reflexdsl.compile(rs2)
    return {"format": "reflexdsl.params/1", "topology": "h0918_rs2", "topology_hash": reflexdsl.structure_hash(rs2),
            "params": dict(zip(kernel.param_names, kernel.params.tolist(), strict=True)), "extra": {}}


@pytest.mark.parametrize("mutate, code, fragment", [
    (lambda d: "{not json", "E701", "not valid JSON"),
    (lambda d: {**d, "format": "other/2"}, "E702", "not a reflexdsl parameter file"),
    (lambda d: [1, 2], "E702", "not a reflexdsl parameter file"),
    (lambda d: {**d, "topology": "h0918_gh2010"}, "E703", "is for topology"),
    (lambda d: {**d, "topology_hash": "0" * 64}, "E703", "another structure"),
    (lambda d: {**d, "params": {**d["params"], "all.solues.KF": 1.0}}, "E704", "unknown names: all.solues.KF"),
    (lambda d: {**d, "params": {k: v for k, v in d["params"].items() if k != "all.soleus.KF"}}, "E704",
     "missing names: all.soleus.KF"),
    (lambda d: {**d, "params": {**d["params"], "all.soleus.KF": 11.0}}, "E705", "outside its bounds"),
    (lambda d: {**d, "params": {**d["params"], "all.soleus.KF": "1"}}, "E705", "not a finite number"),
])
def test_validation(tmp_path, rs2, mutate, code, fragment):
    path = _write(tmp_path, mutate(_good(rs2)))
    with pytest.raises(reflexdsl.ReflexError) as err:
        reflexdsl.read_params(path, rs2)
    d = err.value.diagnostics[0]
    assert d.code == code and fragment in d.message and d.file == path
    assert err.value.exit_code == 1


def test_missing_file(tmp_path, rs2):
    with pytest.raises(reflexdsl.ReflexError, match="no such parameter file"):
        reflexdsl.read_params(tmp_path / "none.json", rs2)


def test_params_command(tmp_path, rs2, capsys, topologies):
    assert main(["params", str(topologies / "h0918_rs2.reflex")]) == 0
    out = capsys.readouterr().out
    row = next(line for line in out.splitlines() if "all.soleus.KF" in line)
    assert row.startswith("a3") and "S11111.soleus.KF" in row and "all.soleus.force.gain" in row and "[-10, 10]" in row
    assert "46 parameters" in out and "λ = 0.5" in out
    good = _good(rs2)
    good["params"]["all.soleus.KF"] = 0.8759
    path = _write(tmp_path, good)
    assert main(["params", str(topologies / "h0918_rs2.reflex"), "--params", path, "--json",
                 "--residual", "S00011.vasti.KF"]) == 0
    doc = json.loads(capsys.readouterr().out)
    rows = {r["name"]: r for r in doc["parameters"]}
    assert rows["all.soleus.KF"]["value"] == 0.8759 and rows["all.soleus.KF"]["slot"] is None
    assert rows["st.vasti.KF"]["slot"] == "a1"
    # bad inputs a user will type
    assert main(["params", str(topologies / "h0918_gh2010.reflex"), "--params", path]) == 1
    assert "E703" in capsys.readouterr().err
    assert main(["params", str(topologies / "h0918_rs2.reflex"), "--residual", "sw.soleus.KF"]) == 1
    assert "did you mean" in capsys.readouterr().err
    assert main(["params", str(topologies / "h0918_rs2.reflex"), "--residual", ","]) == 2
