"""Shipped policy bundles (agents/bundle.py, docs/NAMING.md): a policy runs on the nominal copy it carries, whatever
its checkpoint recorded; a bundle whose copy, manifest or topology does not match is refused with a message."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from reflexdsl.agents.bundle import MUSCLE_MODES, BundleError, find_bundle, read_bundle, sha256_file
from reflexdsl.agents.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from reflexdsl.agents.policy import load_policy
from reflexdsl.cli import main

REPO = Path(__file__).resolve().parents[2]
TOPOLOGY = REPO / "topologies" / "h0918_rs2.reflex"
SHIPPED = REPO / "policies" / "residual_h0918_rs2_speed1.2"
SHIPPED_DEP = REPO / "policies" / "dep_h0918_rs2_speed1.2"
OTHER_PARAMS = REPO / "topologies" / "h0918_rs2.hyfydy.params.json"  # same topology, other values


@pytest.fixture
def bundle(tmp_path) -> Path:
    """A copy of the shipped 1.2 m/s bundle whose checkpoint records another parameter file (as one trained on
    a file that was later replaced would): what it runs on must still be its own nominal copy."""
    folder = tmp_path / "residual_h0918_rs2_speed1.2"
    folder.mkdir()
    for name in ("bundle.json", "nominal.params.json", "config.json"):
        shutil.copyfile(SHIPPED / name, folder / name)
    payload = load_checkpoint(SHIPPED / "policy.ckpt")
    payload["env"]["params"] = str(OTHER_PARAMS)
    save_checkpoint(folder / "policy.ckpt", payload)
    return folder


def _manifest(folder: Path, **changes) -> None:
    doc = json.loads((folder / "bundle.json").read_text())
    doc.update(changes)
    (folder / "bundle.json").write_text(json.dumps(doc))


def _changed_topology(tmp_path: Path, old: str, new: str) -> Path:
    text = TOPOLOGY.read_text()
    assert old in text
    tmp_path.mkdir(parents=True, exist_ok=True)
    path = tmp_path / "h0918_rs2.reflex"
    path.write_text(text.replace(old, new, 1))
    return path


def test_every_shipped_policy_is_a_bundle_on_its_own_nominal(monkeypatch):
    monkeypatch.chdir(REPO)
    folders = sorted(p for p in (REPO / "policies").iterdir() if p.is_dir())
    assert len(folders) >= 4
    for folder in folders:
        found = read_bundle(folder)
        policy = load_policy(folder)
        assert policy.bundle == found and policy.source == folder / "policy.ckpt"
        method = {"direct": "e2e"}.get(policy.mode, policy.mode)  # the protocol's method names (docs/NAMING.md)
        assert folder.name.startswith(f"{method}_") and found.mode == policy.mode
        recipe = json.loads((folder / "config.json").read_text())
        assert recipe["env"]["topology"] == found.topology == "topologies/h0918_rs2.reflex"
        if found.mode in MUSCLE_MODES:  # no reflex controller: no nominal copy, the gait thresholds recorded
            assert policy.config["params"] is None and recipe["env"]["params"] is None
            assert not (folder / "nominal.params.json").exists() and found.gait
            continue
        assert Path(policy.config["params"]) == folder / "nominal.params.json"
        assert recipe["env"]["params"] == f"policies/{folder.name}/nominal.params.json"  # train --config retrains it
        assert load_checkpoint(folder / "policy.ckpt")["env"]["params"] == recipe["env"]["params"]


def test_the_bundle_nominal_wins_over_what_the_checkpoint_recorded(bundle):
    policy = load_policy(bundle)
    assert policy.config["params"] == str(bundle / "nominal.params.json")
    assert policy.config["topology"].endswith("topologies/h0918_rs2.reflex")
    assert find_bundle(bundle / "policy.ckpt") == policy.bundle  # a checkpoint inside the folder: the same bundle
    assert load_policy(bundle / "policy.ckpt").config["params"] == str(bundle / "nominal.params.json")
    loose = bundle.parent / "loose.ckpt"  # the same checkpoint outside a bundle: an old-style file, as recorded
    shutil.copyfile(bundle / "policy.ckpt", loose)
    assert find_bundle(loose) is None and load_policy(loose).bundle is None
    assert load_policy(loose).config["params"] == str(OTHER_PARAMS)


def test_a_checkpoint_of_the_folder_besides_policy_ckpt_runs_on_the_same_nominal(monkeypatch):
    monkeypatch.chdir(REPO)
    folder = REPO / "policies" / "residual_h0918_rs2_speed1.2_plain"
    stage1 = load_policy(folder / "stage1.ckpt")
    assert stage1.bundle is not None and Path(stage1.config["params"]) == folder / "nominal.params.json"
    assert stage1.step == 275_000


@pytest.mark.parametrize("damage, message", [
    ("missing nominal", "the nominal parameter file nominal.params.json the policy was trained on is not in"),
    ("edited nominal", "is not the file the policy was trained on"),
    ("nominal of another structure", "was written for topology_hash 000000000000"),
    ("manifest not json", "is not JSON"),
    ("manifest format", "format must be 'reflexdsl.policy-bundle/1'"),
    ("nominal outside the folder", "nominal must name a file of the bundle folder"),
    ("missing checkpoint", "its checkpoint policy.ckpt is not in"),
])
def test_a_damaged_bundle_is_refused_with_a_message(bundle, damage, message):
    nominal = bundle / "nominal.params.json"
    if damage == "missing nominal":
        nominal.unlink()
    elif damage == "edited nominal":
        doc = json.loads(nominal.read_text())
        doc["params"]["st.iliopsoas.L0"] += 0.01
        nominal.write_text(json.dumps(doc))
    elif damage == "nominal of another structure":
        doc = json.loads(nominal.read_text())
        doc["topology_hash"] = "0" * 64
        nominal.write_text(json.dumps(doc))
        _manifest(bundle, nominal_sha256=sha256_file(nominal))
    elif damage == "manifest not json":
        (bundle / "bundle.json").write_text("{not json")
    elif damage == "manifest format":
        _manifest(bundle, format="reflexdsl.policy-bundle/0")
    elif damage == "nominal outside the folder":
        _manifest(bundle, nominal="../nominal.params.json")
    elif damage == "missing checkpoint":
        (bundle / "policy.ckpt").unlink()
    with pytest.raises(BundleError, match="bundle.json") as caught:
        load_policy(bundle)
    assert message in str(caught.value)
    assert isinstance(caught.value, CheckpointError) and caught.value.exit_code == 1


def test_a_topology_of_another_structure_or_other_slots_is_refused(bundle, tmp_path):
    wider = _changed_topology(tmp_path / "a", "gain 0.66 in [0, 10]", "gain 0.66 in [0, 11]")  # a bound: the hash
    with pytest.raises(BundleError, match="structure hash") as caught:
        load_policy(bundle).bundle.check_topology(wider)
    assert "restore the topology" in caught.value.hint
    _manifest(bundle, topology=str(wider))  # the manifest's own topology is checked on every load
    with pytest.raises(BundleError, match="structure hash"):
        load_policy(bundle)
    rescaled = _changed_topology(tmp_path / "b", "residual scale 0.5", "residual scale 0.4")  # not in the hash
    _manifest(bundle, topology=str(rescaled))
    with pytest.raises(BundleError, match=r"declares the residual slots .* \(scale 0.4\)"):
        load_policy(bundle)


def test_the_commands_run_a_bundle_on_its_nominal(bundle, tmp_path, capsys, monkeypatch):
    """evaluate and walk use the bundle's nominal copy: the same numbers as the shipped folder, although this
    checkpoint records another file; an explicit --params runs as asked, with a note."""
    monkeypatch.chdir(REPO)
    ours, shipped = tmp_path / "ours.json", tmp_path / "shipped.json"
    for folder, out in ((bundle, ours), (SHIPPED, shipped)):
        assert main(["evaluate", str(folder), "--episodes", "1", "--duration", "0.5", "--noise", "0", "0",
                     "--json", str(out)]) == 0
    a, b = json.loads(ours.read_text()), json.loads(shipped.read_text())
    assert a["params"] == str(bundle / "nominal.params.json") and a["episodes"] == b["episodes"]
    assert main(["walk", str(TOPOLOGY), "--policy", str(bundle), "--duration", "0.2"]) == 0
    captured = capsys.readouterr()
    assert f"params {bundle / 'nominal.params.json'}" in captured.out and "note:" not in captured.err
    assert main(["walk", str(TOPOLOGY), "--policy", str(bundle), "--params", str(OTHER_PARAMS),
                 "--duration", "0.2"]) == 0
    assert f"note: {OTHER_PARAMS} is not the nominal" in capsys.readouterr().err


def test_init_from_a_bundle_trains_on_its_nominal(bundle, tmp_path, capsys):
    out = tmp_path / "tuned"
    assert main(["train", "--mode", "residual", "--steps", "20", "--envs", "1", "--eval-every", "0",
                 "--no-tensorboard", "--set", "mpo.steps_before_batches=1000", "--init-from", str(bundle),
                 "--out", str(out)]) == 0
    recorded = json.loads((out / "config.json").read_text())["env"]
    assert recorded["params"] == str(bundle / "nominal.params.json")


def test_the_commands_refuse_a_damaged_bundle(bundle, tmp_path, fails):
    (bundle / "nominal.params.json").write_text((bundle / "nominal.params.json").read_text().replace("0.", "1.", 1))
    for argv in (["evaluate", str(bundle), "--episodes", "1", "--duration", "0.1"],
                 ["walk", str(TOPOLOGY), "--policy", str(bundle), "--duration", "0.1"],
                 ["train", "--mode", "residual", "--steps", "10", "--init-from", str(bundle),
                  "--out", str(tmp_path / "run")]):
        fails(argv, 1, "is not the file the policy was trained on", "restore it from git")
    assert not (tmp_path / "run").exists()
    shutil.copyfile(SHIPPED / "nominal.params.json", bundle / "nominal.params.json")
    wider = _changed_topology(tmp_path, "gain 0.66 in [0, 10]", "gain 0.66 in [0, 11]")
    fails(["walk", str(wider), "--policy", str(bundle), "--duration", "0.1"], 1, "structure hash", "was trained on")
    fails(["train", "--mode", "residual", "--topology", str(wider), "--steps", "10", "--init-from", str(bundle),
           "--out", str(tmp_path / "run")], 1, "structure hash")
    assert not (tmp_path / "run").exists()


def test_a_protocol_controller_runs_a_bundle_on_its_nominal_and_refuses_another_structure(bundle, tmp_path):
    from reflexdsl.protocol.episodes import resolve_controller
    from reflexdsl.protocol.spec import Controller

    plain = resolve_controller(0, Controller(label="R", method="residual", speed=1.2, policy=str(bundle)))
    assert plain.missing is None and plain.params == str(bundle / "nominal.params.json")
    wider = _changed_topology(tmp_path, "gain 0.66 in [0, 10]", "gain 0.66 in [0, 11]")
    other = resolve_controller(0, Controller(label="R", method="residual", speed=1.2, policy=str(bundle),
                                             topology=str(wider)))
    assert "structure hash" in other.missing and "was trained on" in other.missing


@pytest.fixture
def dep_bundle(tmp_path) -> Path:
    folder = tmp_path / "dep_h0918_rs2_speed1.2"
    shutil.copytree(SHIPPED_DEP, folder)
    return folder


def test_a_policy_on_the_muscles_is_a_bundle_without_a_nominal(dep_bundle, tmp_path, capsys, monkeypatch):
    """The DEP-RL bundle runs no reflex controller: no nominal copy, the topology's gait thresholds recorded;
    walk and evaluate run it (a --params is ignored with a note), the protocol resolves it."""
    from reflexdsl.protocol.episodes import resolve_controller
    from reflexdsl.protocol.spec import Controller

    monkeypatch.chdir(REPO)
    found = read_bundle(dep_bundle)
    assert found.mode == "dep" and found.nominal_path is None and dict(found.gait)["stance_load_threshold"] == 0.3
    policy = load_policy(dep_bundle)
    assert policy.mode == "dep" and policy.config["params"] is None and policy.bundle == found
    assert main(["walk", str(TOPOLOGY), "--policy", str(dep_bundle), "--params", str(OTHER_PARAMS),
                 "--duration", "0.2"]) == 0
    assert "is a dep policy on the muscles" in capsys.readouterr().err
    out = tmp_path / "eval.json"
    assert main(["evaluate", str(dep_bundle), "--episodes", "1", "--duration", "0.5", "--json", str(out)]) == 0
    assert json.loads(out.read_text())["summary"]["policy"]["survived"] == 1
    resolved = resolve_controller(0, Controller(label="D", method="dep", speed=1.2, policy=str(dep_bundle)))
    assert resolved.missing is None


@pytest.mark.parametrize("damage, message", [
    ("a nominal named", "a dep policy runs on the muscles, without a reflex controller: nominal must be absent"),
    ("no gait", "gait must be an object of the topology's gait thresholds"),
    ("unknown mode", "mode must be one of residual, direct, dep"),
    ("mode of another policy", "the bundle holds a direct policy, its checkpoint a 'dep' one"),
    ("gait edited", "sets other gait thresholds than the ones the policy"),
])
def test_a_damaged_muscle_bundle_is_refused_with_a_message(dep_bundle, damage, message):
    if damage == "a nominal named":
        _manifest(dep_bundle, nominal="nominal.params.json")
    elif damage == "no gait":
        _manifest(dep_bundle, gait=None)
    elif damage == "unknown mode":
        _manifest(dep_bundle, mode="reflex")
    elif damage == "mode of another policy":
        _manifest(dep_bundle, mode="direct")
    elif damage == "gait edited":
        doc = json.loads((dep_bundle / "bundle.json").read_text())
        _manifest(dep_bundle, topology=str(TOPOLOGY), gait={**doc["gait"], "stance_load_threshold": 0.25})
    with pytest.raises(CheckpointError) as caught:
        load_policy(dep_bundle)
    assert message in str(caught.value) and caught.value.exit_code == 1


def test_ship_policy_makes_a_muscle_bundle_and_refuses_params_for_it(tmp_path, capsys):
    import subprocess
    import sys

    folder = tmp_path / "dep_h0918_rs2_speed1.2"
    folder.mkdir()
    shutil.copyfile(SHIPPED_DEP / "policy.ckpt", tmp_path / "run.ckpt")
    tool = [sys.executable, str(REPO / "tools" / "ship_policy.py"), str(folder), "--checkpoint",
            str(tmp_path / "run.ckpt"), "--topology", "topologies/h0918_rs2.reflex"]
    refused = subprocess.run([*tool, "--params", str(OTHER_PARAMS)], capture_output=True, text=True, cwd=REPO)
    assert refused.returncode == 2 and "a dep policy runs on no parameter file" in refused.stderr
    made = subprocess.run(tool, capture_output=True, text=True, cwd=REPO)
    assert made.returncode == 0, made.stderr
    assert json.loads((folder / "bundle.json").read_text()) == json.loads((SHIPPED_DEP / "bundle.json").read_text())
