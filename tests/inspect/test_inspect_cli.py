"""`reflexdsl inspect`: the activity table end to end, recordings, sensitivity, and the bad inputs a user types."""

import json

import numpy as np
import pytest

from reflexdsl.cli import main

RS2 = "topologies/h0918_rs2.reflex"
GH2010 = "topologies/h0918_gh2010.reflex"
RS2_12 = "policies/residual_h0918_rs2_speed1.2_plain/nominal.params.json"  # the plain 1.2 file: its a1 is silent
GH_12 = "topologies/h0918_gh2010.speed1.2.params.json"


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    out = tmp_path_factory.mktemp("inspect")
    code = main(["inspect", RS2, "--params", RS2_12, "--duration", "3", "--save-inputs", str(out / "rs2.npz"),
                 "--out", str(out / "report")])
    assert code == 0
    return out


def test_activity_table_figure_and_warnings(recording, capsys):
    report = recording / "report"
    assert (report / "pathways.png").stat().st_size > 10_000
    payload = json.loads((report / "pathways.json").read_text())
    slots = {s["slot"]: s for s in payload["slots"]}
    assert slots["a1"]["silent"] and not slots["a3"]["silent"]
    assert any(w.startswith("silent residual slot a1") for w in payload["warnings"])
    assert payload["meta"]["speed_target"] == 1.2 and payload["meta"]["walked_s"] == pytest.approx(3.0)
    table = (report / "pathways.md").read_text()
    assert "| sw | hamstrings | hamstrings | length | `sw.hamstrings.KL` | a1 | 0.0 % |" in table
    # authority: the silent a1 moves nothing; a2, the threshold slot on an always-active term, moves the most
    assert slots["a1"]["authority"] == 0.0
    assert slots["a2"]["authority"] > 5 * max(slots[s]["authority"] for s in ("a1", "a3", "a4"))
    assert "| slot | parameter | terms | active | reaching | authority | |" in table


def test_a_recording_replays_to_the_same_table(recording, capsys):
    capsys.readouterr()
    assert main(["inspect", RS2, "--inputs", str(recording / "rs2.npz"), "--json"]) == 0
    captured = capsys.readouterr()
    replay = json.loads(captured.out)
    walked = json.loads((recording / "report" / "pathways.json").read_text())
    assert replay["terms"] == walked["terms"] and replay["slots"] == walked["slots"]
    assert "warning: silent residual slot a1" in captured.err


def test_a_recording_from_another_topology_is_refused(recording, capsys):
    assert main(["inspect", GH2010, "--inputs", str(recording / "rs2.npz")]) == 1
    assert "recorded with another topology" in capsys.readouterr().err


def test_a_file_that_is_not_a_recording_is_refused(tmp_path, capsys):
    bad = tmp_path / "x.npz"
    bad.write_bytes(b"not a zip")
    assert main(["inspect", RS2, "--inputs", str(bad)]) == 1
    assert "not a kernel-inputs recording" in capsys.readouterr().err
    other = tmp_path / "y.npz"
    np.savez(other, header=np.array(json.dumps({"format": "something else"})))
    assert main(["inspect", RS2, "--inputs", str(other)]) == 1
    assert "format 'something else'" in capsys.readouterr().err


def test_a_topology_without_slots_says_so(capsys):
    assert main(["inspect", GH2010, "--params", GH_12, "--duration", "2"]) == 0
    err = capsys.readouterr().err
    assert "no residual slots" in err


@pytest.mark.parametrize(("argv", "message", "code"), [
    (["--inputs", "missing.npz"], "no such file", 1),
    (["--inputs", "rec.sto"], "an .npz file", 2),
    (["--step", "2", "--sensitivity"], "--step must be in (0, 1)", 2),
    (["--only", "st.vasti.KF"], "belong to --sensitivity", 2),
    (["--sensitivity", "--only", "st.vasty.KF", "--speed", "1.2"], "unknown parameter 'st.vasty.KF'", 2),
    (["--speed", "nan"], "--speed expected a finite number", 2),
    (["--duration", "1e9"], "--duration must be ≤ 600", 2),
    (["--save-inputs", "no/such/dir/x.npz"], "the folder does not exist", 2),
    (["--readiness", "--probes", "ou,ou-some"], "unknown kind(s) ou-some", 2),
    (["--readiness", "--white-std", "0"], "--white-std must be in (0, 1]", 2),
])
def test_bad_inputs(argv, message, code, capsys):
    assert main(["inspect", RS2, "--params", RS2_12, *argv]) == code
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_missing_topology(capsys):
    assert main(["inspect", "nope.reflex"]) == 1
    assert "no such topology file" in capsys.readouterr().err


def test_sensitivity_end_to_end(tmp_path, capsys):
    out = tmp_path / "sens"
    code = main(["inspect", RS2, "--params", RS2_12, "--sensitivity", "--only", "st.vasti.KF,S11111.soleus.KF",
                 "--starts", "2", "--episode", "2", "--workers", "1", "--suggest-residual", "1", "--out", str(out)])
    assert code == 0
    payload = json.loads((out / "sensitivity.json").read_text())
    assert {e["name"] for e in payload["effects"]} == {"st.vasti.KF", "all.soleus.KF"}  # aliases resolved
    for e in payload["effects"]:
        assert e["minus"]["starts"] == 2 and np.isfinite(e["effect"])
    assert payload["slots"]["all.soleus.KF"] == "a3"
    assert len(payload["suggested"]) <= 1
    by_name = {e["name"]: e for e in payload["effects"]}
    eligible = [e["name"] for e in payload["effects"] if e["survivable"] and e["effect"] > 0]
    assert payload["suggested"] == eligible[:1]  # the rule: survivable, largest effect first
    assert all(by_name[n]["survivable"] for n in payload["suggested"])
    assert (out / "sensitivity.png").stat().st_size > 5_000
    assert "suggested residual slots:" in capsys.readouterr().err


def test_readiness_end_to_end(tmp_path, capsys):
    out = tmp_path / "ready"
    code = main(["inspect", RS2, "--params", RS2_12, "--readiness", "--starts", "1", "--episode", "2",
                 "--workers", "1", "--out", str(out), "--json"])
    assert code == 0
    payload = json.loads(capsys.readouterr().out)
    labels = [p["probe"]["label"] for p in payload["probes"]]
    assert labels[0] == "a = 0" and "a2 = +0.2" in labels and "a4 = -0.5" in labels
    assert any(label.startswith("OU std 0.2") for label in labels) and len(labels) == 1 + 8 + 1 + 8
    assert payload["settings"]["first_seed"] == 300 and payload["settings"]["duration_s"] == 2
    silent = [p for p in payload["probes"] if p["probe"]["label"] in ("a1 = +0.5", "a1 = -0.5")]
    zero = payload["probes"][0]
    assert all(p["mean_speed"] == zero["mean_speed"] for p in silent)  # a1 is dead: the same walk
    assert "| a2 = +0.2 |" in (out / "readiness.md").read_text()


def test_readiness_needs_slots(capsys):
    assert main(["inspect", GH2010, "--params", GH_12, "--readiness"]) == 2
    assert "has no residual slots to probe" in capsys.readouterr().err


@pytest.mark.parametrize("family", ["ou", "white"])
def test_noise_attribution_probes_mask_the_all_slot_draw(monkeypatch, family):
    """`-each` and `-but` drive the all-slot draw of the same start with the other slots masked; OU is slow,
    white noise is drawn anew every control step (the trainer's exploration)."""
    from reflexdsl.agents import evaluation
    from reflexdsl.optimize import readiness as ready

    settings = ready.ReadinessSettings(RS2, RS2_12, 1.2, starts=1, duration_s=2.0,
                                       kinds=("zero", family, f"{family}-each", f"{family}-but"))
    labels = [p.label for p in ready.probes(settings, ["a1", "a2", "a3", "a4"])]
    assert labels[0] == "a = 0" and len(labels) == 1 + 1 + 4 + 4
    assert any(label.endswith(", a2 alone") for label in labels)
    assert any(label.endswith(", all slots but a2") for label in labels)

    def record(_env, act, seed):
        return {"actions": np.array([act(None) for _ in range(400)]), "fell": False, "return": 0.0,
                "speed": 1.0, "length": 400}

    runner = ready._Runner(settings)
    captured = {}
    monkeypatch.setattr(evaluation, "run_episode",
                        lambda env, act, seed: captured.setdefault("a", record(env, act, seed)))

    def actions(kind, slot):
        captured.clear()
        runner((ready.Probe("", kind, slot, 0.2), 300))
        return captured["a"]["actions"]

    full = actions(family, -1)
    assert np.abs(full).max() > 0.05 and np.all(np.abs(full) <= 1)
    lag1 = np.mean([np.corrcoef(full[1:, i], full[:-1, i])[0, 1] for i in range(4)])
    assert lag1 > 0.9 if family == "ou" else abs(lag1) < 0.15
    for slot in range(4):
        alone, rest = actions(f"{family}-each", slot), actions(f"{family}-but", slot)
        np.testing.assert_array_equal(alone[:, slot], full[:, slot])
        assert not np.delete(alone, slot, axis=1).any() and not rest[:, slot].any()
        np.testing.assert_array_equal(alone + rest, full)
