"""Parameter files: round trip, validation (E701–E705), the structure hash, and `reflexdsl params`."""

import json

import numpy as np
import pytest

import reflexdsl
from reflexdsl.cli import main
from reflexdsl.lang.model.names import parameter_table
from reflexdsl.lang.passes.pipeline import resolve
from reflexdsl.lang.tools.paramfile import carry_params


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


def test_carry_between_topologies(tmp_path, rs2, topologies):
    """The signed-length RS2 shares every name with RS2: every value and the walker's extras come along."""
    signed = reflexdsl.load(topologies / "h0918_rs2_signed.reflex")
    good = _good(rs2)
    good["params"]["all.soleus.KF"] = 0.8759
    good["extra"] = {"speed": 1.2, "init_offsets": {"hip_flexion_r": 0.1}, "optimization": {"generations": 3}}
    got = carry_params(_write(tmp_path, good), signed)
    assert got.source_topology == "h0918_rs2" and got.values["all.soleus.KF"] == 0.8759
    assert len(got.carried) == len(got.values) and got.from_literals == () and got.dropped == ()
    assert got.extra == {"speed": 1.2, "init_offsets": {"hip_flexion_r": 0.1}}  # the optimizer's record stays behind
    # GH2010 shares a few names: the rest keep its literals, RS2's others are dropped
    gh = reflexdsl.load(topologies / "h0918_gh2010.reflex")
    part = carry_params(_write(tmp_path, good), gh)
    literal = {s.name: s.value for s in parameter_table(resolve(gh)).specs}
    assert part.carried and part.from_literals and part.dropped
    assert all(part.values[n] == literal[n] for n in part.from_literals)
    assert all(part.values[n] == good["params"][n] for n in part.carried)


def test_params_carry_command(tmp_path, rs2, capsys, topologies):
    good = _good(rs2)
    good["params"]["st.iliopsoas.L0"] = 0.71
    src = _write(tmp_path, good)
    out = tmp_path / "signed.params.json"
    signed = str(topologies / "h0918_rs2_signed.reflex")
    assert main(["params", signed, "--carry", src, "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "carried 46 of 46 values" in text and f"wrote {out}" in text
    pf = reflexdsl.read_params(out, reflexdsl.load(signed))  # a valid file of the signed topology
    assert pf.values["st.iliopsoas.L0"] == 0.71 and pf.extra["provenance"]["carried_from"] == src
    # bad inputs: no data is lost, every refusal says why
    before = out.read_bytes()
    assert main(["params", signed, "--carry", src, "--out", str(out)]) == 2
    assert "exists" in capsys.readouterr().err and out.read_bytes() == before
    assert main(["params", signed, "--carry", src, "--params", src]) == 2
    assert "use one" in capsys.readouterr().err
    assert main(["params", signed, "--out", str(tmp_path / "x.json")]) == 2
    assert "add --carry" in capsys.readouterr().err
    assert main(["params", signed, "--carry", str(tmp_path / "none.json")]) == 1
    assert "E701" in capsys.readouterr().err
    wild = _good(rs2)
    wild["params"] = {"no.such.KL": 1.0}
    assert main(["params", signed, "--carry", _write(tmp_path, wild)]) == 1
    assert "E704" in capsys.readouterr().err
    outside = _good(rs2)
    outside["params"]["st.iliopsoas.L0"] = 5.0
    assert main(["params", signed, "--carry", _write(tmp_path, outside)]) == 1
    assert "outside its bounds" in capsys.readouterr().err
