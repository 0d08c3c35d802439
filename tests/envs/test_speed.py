"""Speed schedules (envs/speed.py) and speed families (reflexdsl.params-family/1) in the env, the vector env,
the recorder and `reflexdsl walk`: short episodes only."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from reflexdsl.cli import main
from reflexdsl.envs.speed import SpeedChange, SpeedSchedule, tracking

REPO = Path(__file__).resolve().parents[2]

FAMILY = REPO / "topologies" / "h0918_rs2.speeds.params.json"
PER_SPEED = {v: REPO / "topologies" / f"h0918_rs2.speed{v}.params.json" for v in ("0.8", "1.0", "1.2")}


# ------------------------------------------------------------------------------------------------ the schedule
def test_profiles_parse_into_steps_and_ramps():
    s = SpeedSchedule.parse("0.8@0,1.2@10~2,0.8@20~2")
    assert s.changes == (SpeedChange(0, 0.8), SpeedChange(10, 1.2, 2), SpeedChange(20, 0.8, 2))
    assert SpeedSchedule.parse(s.text()) == s and SpeedSchedule.parse("0.8, 1.2 @ 10") == SpeedSchedule.parse(
        "0.8@0,1.2@10")
    assert [s.at(t) for t in (0, 9.999, 10, 11, 12, 15, 21, 22, 29)] == pytest.approx(
        [0.8, 0.8, 0.8, 1.0, 1.2, 1.2, 1.0, 0.8, 0.8])
    steps = SpeedSchedule.parse("0.8@0,1.2@10,0.8@20")
    assert steps.at(10 - 0.005) == 0.8 and steps.at(10.0) == 1.2 and steps.at(19.995) == 1.2 and steps.at(20) == 0.8
    assert s.speeds == (0.8, 1.2) and s.end_s == 22 and not s.is_constant


def test_a_constant_schedule_is_the_speed_itself():
    for v in (0.8, 1.2, 1.0000000000000002):
        s = SpeedSchedule.of(v)
        assert s.is_constant and all(s.at(t) == v for t in (0.0, 3.3, 1e3))
    assert SpeedSchedule.parse("1.2").at(7.0) == 1.2 and SpeedSchedule.parse("1.2").text() == "1.2"


@pytest.mark.parametrize("profile, message", [
    ("", "SPEED[@TIME[~RAMP]]"), ("0.8@1", "at 0 s"), ("0.8@0~1", "without a ramp"), ("0.8,1.2", "needs its time"),
    ("0.8@0,1.2@x", "not a number"), ("0.8@0,nan@3", "finite"), ("0.8@0,1.2@5,1.0@4", "time order"),
    ("0.8@0,1.2@5~3,1.0@7", "ended its ramp"), ("0.8@0,1.2@5~-1", "negative"), ("0.8@0,4@5", "outside (0, 3]"),
    ("0.8@0,0@5", "outside (0, 3]"), ("0.8@@3", "is not SPEED"), ("0.8@0,1.2@5,1.2@5", "time order")])
def test_bad_profiles_say_what_is_wrong(profile, message):
    with pytest.raises(ValueError, match=message.replace("[", r"\[").replace("(", r"\(")):
        SpeedSchedule.parse(profile)


def test_a_profile_must_fit_the_walk_and_the_range():
    s = SpeedSchedule.parse("0.8@0,1.2@10~2")
    s.check_within(12.5, 0.8, 1.2)
    with pytest.raises(ValueError, match="ends its ramp at 12 s, not before the end of the 12-s walk"):
        s.check_within(12.0)
    with pytest.raises(ValueError, match="outside the family"):
        s.check_within(30, 0.9, 1.2, "the family")


def test_tracking_reads_the_window_three_seconds_after_each_change():
    s = SpeedSchedule.parse("1.0@0,1.2@2~1")
    t = np.arange(0, 8, 0.005)
    x = np.cumsum(np.full(len(t), 1.1 * 0.005))  # a constant 1.1 m/s
    row, = tracking(s, t, x)
    assert row["at_s"] == 6 and row["target"] == 1.2 and row["realized"] == pytest.approx(1.1)
    assert row["error"] == pytest.approx(-0.1)
    assert tracking(s, t[t < 6.5], x[t < 6.5])[0]["realized"] is None  # the walk ended inside the window


# ------------------------------------------------------------------------------------------------ the env
def _roll(env, steps=40, seed=3):
    obs, _ = env.reset(seed=seed)
    out, rewards = [obs], []
    for _ in range(steps):
        obs, r, term, trunc, _ = env.step(np.zeros(env.action_space.shape))
        out.append(obs)
        rewards.append(r)
        if term or trunc:
            break
    return np.array(out), np.array(rewards)


def test_a_constant_schedule_equals_the_plain_target_speed(make_env):
    """The promise that keeps every result without a schedule bit for bit: exact."""
    kw = dict(mode="residual", params=PER_SPEED["1.2"], position_noise=0.02, velocity_noise=0.1)
    plain = _roll(make_env(target_speed=1.2, **kw))
    for target in ("1.2", SpeedSchedule.constant(1.2), "1.2@0"):
        same = _roll(make_env(target_speed=target, **kw))
        assert (same[0] == plain[0]).all() and (same[1] == plain[1]).all()


def test_a_per_speed_file_is_a_family_of_one_knot(make_env, tmp_path):
    """A family file holding one knot, the 1.2 m/s file's values, walks exactly as the file (and a schedule does
    not move a one-knot family's parameters)."""
    import reflexdsl
    from reflexdsl.lang.tools.paramfile import read_family, write_family

    topo = reflexdsl.load(REPO / "topologies" / "h0918_rs2.reflex")
    one = read_family(PER_SPEED["1.2"], topo)
    assert not one.varies and one.speeds == (1.2,) and one.speed_range is None
    write_family(tmp_path / "one.speeds.params.json", topo, one.knots)
    kw = dict(position_noise=0.02, velocity_noise=0.1)
    a = _roll(make_env(params=PER_SPEED["1.2"], target_speed=1.2, **kw))
    b = _roll(make_env(params=tmp_path / "one.speeds.params.json", target_speed=1.2, **kw))
    assert (a[0] == b[0]).all() and (a[1] == b[1]).all()
    env = make_env(params=tmp_path / "one.speeds.params.json", target_speed="1.2@0,0.8@0.2")
    _roll(env, 10)
    assert (env.kernel.params == one.knots[0].values).all()


def test_the_shipped_family_follows_a_step_at_its_rates(make_env):
    env = make_env(params=FAMILY, target_speed="0.8@0,1.2@0.1", duration_s=0.5)
    assert env.family.transition_rate == 0.2 and env.family.deceleration_rate == 0.15
    _roll(env, 20)  # to 0.5 s: the controller at 0.8 + 0.2 m/s per s x 0.4 s (one control step ahead)
    assert env.follower.speed == pytest.approx(0.8 + 0.2 * 0.4, abs=0.002)
    np.testing.assert_allclose(env.kernel.params, env.family.vector(env.follower.speed), rtol=0, atol=0)


def test_the_family_interpolates_between_its_knots_and_holds_outside():
    import reflexdsl
    from reflexdsl.lang.tools.paramfile import read_family

    topo = reflexdsl.load(REPO / "topologies" / "h0918_rs2.reflex")
    family = read_family(FAMILY, topo)
    knots = {f"{k.speed:g}": k for k in family.knots}
    assert family.varies and family.speed_range == (0.8, 1.2)
    files = {v: reflexdsl.read_params(p, topo) for v, p in PER_SPEED.items()}
    for v, f in files.items():  # the knots are the per-speed files, exactly
        assert (family.vector(float(v)) == f.vector()).all()
        assert knots[f"{float(v):g}"].init_offsets == f.extra["init_offsets"]
    np.testing.assert_allclose(family.vector(0.9), (files["0.8"].vector() + files["1.0"].vector()) / 2, atol=1e-12)
    assert (family.vector(0.5) == files["0.8"].vector()).all() and (family.vector(2) == files["1.2"].vector()).all()
    h = family.start(1.1)["pelvis_height_offset"]
    assert h == pytest.approx((files["1.0"].extra["pelvis_height_offset"]
                               + files["1.2"].extra["pelvis_height_offset"]) / 2)


def _without_rates(tmp_path):
    """The shipped family without its transition rates: the parameters follow the target at once."""
    doc = json.loads(FAMILY.read_text())
    doc.pop("transition_rate_m_s2", None)
    doc.pop("deceleration_rate_m_s2", None)
    path = tmp_path / "instant.speeds.params.json"
    path.write_text(json.dumps(doc))
    return path


def test_the_parameters_and_the_reward_follow_the_schedule(make_env, tmp_path):
    env = make_env(params=_without_rates(tmp_path), target_speed="0.8@0,1.2@0.1~0.2", duration_s=0.5, record=True)
    _roll(env, 20)
    knot = env.family.knots[-1]
    assert (env.kernel.params == knot.values).all()  # at 1.2 m/s from 0.3 s: the 1.2 knot
    assert env.walker.gait.thresholds.stance_load_threshold == knot.values[0]
    traj = env.trajectory()
    target = traj["target_speed"]
    assert target[0] == 0.8 and target[19] == 0.8 and target[30] == pytest.approx(0.9) and target[40] == pytest.approx(1.0) and target[-1] == 1.2
    assert traj.meta["speed_profile"] == "0.8@0,1.2@0.1~0.2"
    obs, _ = env.reset(seed=3)  # a reset goes back to the start speed's parameters
    assert (env.kernel.params == env.family.knots[0].values).all()


def test_the_reward_uses_the_current_target(make_env):
    """r_v = exp(-(v - v*)^2) below v*: with v* stepping up to 3 m/s the speed reward drops to what v* says."""
    from reflexdsl.envs.reward import RewardWeights

    env = make_env(params=PER_SPEED["1.2"], target_speed="1.2@0,3@0.1", duration_s=0.3)
    env.reset(seed=0)
    w = RewardWeights().speed
    for _ in range(8):
        _, _, _, _, info = env.step(np.zeros(0))
    v = info["speed"]
    assert info["reward/speed"] == pytest.approx(w * np.exp(-(v - 3.0) ** 2))


def test_a_schedule_outside_the_family_is_refused(make_env):
    with pytest.raises(ValueError, match=r"0.6–1.2 m/s, outside the knots of the speed family"):
        make_env(params=FAMILY, target_speed="0.6@0,1.2@0.5")
    with pytest.raises(ValueError, match="outside the knots"):
        make_env(params=FAMILY, target_speed=1.4)
    with pytest.raises(ValueError, match="not before the end of the 1-s walk"):
        make_env(params=FAMILY, target_speed="0.8@0,1.2@2")
    make_env(params=PER_SPEED["1.2"], target_speed=1.4)  # a per-speed file takes any target, as before


def test_the_vector_env_follows_the_schedule_as_the_env(make_env):
    from gymnasium.vector import AutoresetMode

    from reflexdsl.envs import make_vector

    profile = "0.8@0,1.2@0.1~0.2"
    env = make_env(params=FAMILY, target_speed=profile, duration_s=0.5, record=True, position_noise=0.02,
                   velocity_noise=0.1)
    obs, rewards = _roll(env, 20, seed=5)
    venv = make_vector("reflex", 2, params=FAMILY, target_speed=profile, duration_s=0.5, record=True,
                       position_noise=0.02, velocity_noise=0.1, per_env=[{}, {"target_speed": 1.0}],
                       autoreset_mode=AutoresetMode.DISABLED)
    vobs, _ = venv.reset(seed=[5, 5])
    assert (vobs[0] == obs[0]).all()
    got = []
    for _ in range(20):
        vobs, r, _, _, _ = venv.step(None)
        got.append(r[0])
    assert (vobs[0] == obs[-1]).all() and (np.array(got) == rewards).all()
    assert (venv.trajectory(0)["target_speed"] == env.trajectory()["target_speed"]).all()
    assert (venv.trajectory(1)["target_speed"] == 1.0).all()
    assert (venv.kernel.params[0] == env.kernel.params).all()
    assert np.allclose(venv.kernel.params[1], env.family.vector(1.0), atol=0, rtol=0)


def test_direct_mode_on_a_family_under_a_schedule_steps_as_the_vector_env(make_env, topology_path):
    """Direct mode has no controller to put on the family's parameters: the env follows the target (the speed
    layout's entries) without touching the walker's missing kernel, as the vector env does, bit for bit."""
    from gymnasium.vector import AutoresetMode

    from reflexdsl.envs import make_vector

    common = dict(params=FAMILY, target_speed="0.8@0,1.2@0.1~0.2", duration_s=0.5, observation="speed")
    env = make_env("direct", **common)
    venv = make_vector("direct", 1, topology=topology_path, autoreset_mode=AutoresetMode.DISABLED, **common)
    obs, _ = env.reset(seed=4)
    vobs, _ = venv.reset(seed=[4])
    assert (vobs[0] == obs).all()
    action = np.full(env.action_space.shape, 0.05)
    for _ in range(16):
        obs, reward, terminated, truncated, _ = env.step(action)
        vobs, vrewards, vterminated, _, _ = venv.step(action[None])
        assert (vobs[0] == obs).all() and vrewards[0] == reward and vterminated[0] == terminated
        if terminated or truncated:
            break


def test_family_files_are_checked(tmp_path):
    import reflexdsl
    from reflexdsl.lang.tools.paramfile import read_family

    topo = reflexdsl.load(REPO / "topologies" / "h0918_rs2.reflex")
    doc = json.loads(FAMILY.read_text())
    bad = tmp_path / "bad.speeds.params.json"
    for change, message in ((lambda d: d["knots"].reverse(), "does not follow"),
                            (lambda d: d["knots"][0].update(speed=-1), "not a speed"),
                            (lambda d: d["knots"][1]["params"].pop("all.soleus.KL"), "missing names"),
                            (lambda d: d.update(topology="other"), "E703|for topology"),
                            (lambda d: d.update(knots=[]), "1 to 64 knots")):
        d = json.loads(json.dumps(doc))
        change(d)
        bad.write_text(json.dumps(d))
        with pytest.raises(reflexdsl.ReflexError, match=message):
            read_family(bad, topo)
    with pytest.raises(reflexdsl.ReflexError, match="E702"):  # a per-speed reader is told it is another format
        reflexdsl.read_params(FAMILY, topo)


# ------------------------------------------------------------------------------------------------ walk
def _walk(capsys, *argv):
    code = main(["walk", *map(str, argv)])
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err
    return code, out, err


@pytest.mark.parametrize("argv, message", [
    (("--speed-profile", "0.8@0,1.4@0.5"), "outside the knots"),
    (("--speed-profile", "0.8@0,1.2@0.6,1.0@0.4"), "time order"),
    (("--speed-profile", "0.8@0,1.2@2"), "not before the end of the 1-s walk"),
    (("--speed-profile", "0.8@0,1.2@0.5", "--speed", "1.0"), "exclude each other"),
    (("--speed-profile", "fast"), "not a number"),
    (("--starts", "2", "--video", "x.mp4"), "--video is for one walk"),
    (("--speed-figure", "x.svg"), "must end in .png")])
def test_walk_refuses_bad_schedules_with_exit_2(capsys, argv, message):
    code, out, err = _walk(capsys, "--params", FAMILY, "--duration", "1", *argv)
    assert code == 2 and message in err


def test_walk_follows_a_profile_from_several_starts(capsys, tmp_path):
    out_json, png = tmp_path / "w.json", tmp_path / "w.png"
    code, out, err = _walk(capsys, "--params", FAMILY, "--duration", "1.5", "--speed-profile", "0.8@0,1.2@0.2~0.1",
                           "--starts", "2", "--noise", "0.02", "0.1", "--json", out_json, "--speed-figure", png)
    assert code == 0, err
    doc = json.loads(out_json.read_text())
    assert doc["summary"]["starts"] == 2 and [s["seed"] for s in doc["starts"]] == [0, 1]
    assert len(doc["starts"][0]["tracking"]) == 1 and doc["starts"][0]["tracking"][0]["at_s"] == pytest.approx(3.3)
    assert doc["starts"][0]["tracking"][0]["realized"] is None  # the 1.5-s walk ends before 3.3 s
    assert png.stat().st_size > 10_000 and "walked        2/2" in out


@pytest.mark.parametrize("policy, params", [
    ("docs/results/speed_conditioned/policy.ckpt", FAMILY),  # a residual policy that sees the target speed
    ("policies/dep_h0918_rs2_speed1.2", None)])  # a policy on the muscles
def test_walk_runs_a_policy_from_several_starts_as_from_each_alone(capsys, tmp_path, monkeypatch, policy, params):
    """--starts N --policy: the policy from N starts side by side, each start's outcome and tracking those of a
    walk from that start alone."""
    monkeypatch.chdir(REPO)
    common = ["--policy", policy, *(["--params", params] if params else []), "--duration", "1.2",
              "--speed-profile", "0.8@0,1.2@0.4~0.2", "--noise", "0.02", "0.1"]
    many, one = tmp_path / "many.json", tmp_path / "one.json"
    code, out, err = _walk(capsys, *common, "--starts", "2", "--seed", "5", "--json", many)
    assert code == 0, err
    assert f"policy        {policy}" in out and "walked        2/2" in out
    code, _, err = _walk(capsys, *common, "--seed", "6", "--json", one)
    assert code == 0, err
    assert json.loads(many.read_text())["starts"][1] == json.loads(one.read_text())["starts"][0]


def test_inspect_takes_a_family_at_a_speed_inside_its_knots(capsys):
    topology = REPO / "topologies" / "h0918_rs2.reflex"
    assert main(["inspect", str(topology), "--params", str(FAMILY), "--duration", "2"]) == 2
    assert "is a speed family" in capsys.readouterr().err
    assert main(["inspect", str(topology), "--params", str(FAMILY), "--speed", "1.4", "--duration", "2"]) == 2
    assert "outside the knots" in capsys.readouterr().err


def test_a_transition_rate_turns_a_step_of_the_target_into_a_ramp_of_the_parameters():
    from reflexdsl.envs.speed import SpeedFollower

    class Family:  # what SpeedFollower reads of a ParamFamily
        varies, transition_rate, deceleration_rate = True, 0.4, None

        def vector(self, speed):
            return np.array([speed])

    follower = SpeedFollower(SpeedSchedule.parse("0.8@0,1.2@1,0.8@3"), Family())
    follower.reset()
    speeds = {}
    for k in range(801):  # control steps of 5 ms
        t = k * 0.005
        p = follower.params_at(t)
        speeds[round(t, 3)] = follower.speed
        assert p is None or p[0] == follower.speed
    # 0.4 m/s per s from the step's control step on (one 5-ms step of 0.002 m/s ahead of the clock)
    assert speeds[0.995] == 0.8 and speeds[1.5] == pytest.approx(1.002) and speeds[2.0] == pytest.approx(1.2)
    assert speeds[3.5] == pytest.approx(0.998) and speeds[4.0] == pytest.approx(0.8)
    Family.deceleration_rate = 0.2  # slowing down at its own rate
    follower = SpeedFollower(SpeedSchedule.parse("1.2@0,0.8@1"), Family())
    follower.reset()
    for k in range(301):
        follower.params_at(k * 0.005)
    assert follower.speed == pytest.approx(1.2 - 0.2 * 0.505)
    Family.transition_rate = Family.deceleration_rate = None
    follower = SpeedFollower(SpeedSchedule.parse("0.8@0,1.2@1"), Family())
    follower.reset()
    assert follower.params_at(0.995) is None and follower.params_at(1.0)[0] == 1.2  # at once without a rate


def test_a_family_file_carries_its_transition_rate(tmp_path):
    import reflexdsl
    from reflexdsl.lang.tools.paramfile import read_family, write_family

    topo = reflexdsl.load(REPO / "topologies" / "h0918_rs2.reflex")
    family = read_family(FAMILY, topo)
    write_family(tmp_path / "r.speeds.params.json", topo, family.knots, transition_rate=0.4, deceleration_rate=0.1)
    again = read_family(tmp_path / "r.speeds.params.json", topo)
    assert again.transition_rate == 0.4 and again.deceleration_rate == 0.1
    doc = json.loads((tmp_path / "r.speeds.params.json").read_text())
    doc["transition_rate_m_s2"] = 0
    (tmp_path / "r.speeds.params.json").write_text(json.dumps(doc))
    with pytest.raises(reflexdsl.ReflexError, match="not a rate"):
        read_family(tmp_path / "r.speeds.params.json", topo)


def test_evaluate_runs_a_policy_on_the_family_at_a_speed_inside_its_knots(capsys, tmp_path):
    policy = REPO / "policies" / "residual_h0918_rs2_speed1.0"
    out = tmp_path / "e.json"
    code = main(["evaluate", str(policy), "--params", str(FAMILY), "--speed", "0.9", "--episodes", "1",
                 "--duration", "0.5", "--json", str(out)])
    assert code == 0, capsys.readouterr().err
    assert json.loads(out.read_text())["summary"]
    assert main(["evaluate", str(policy), "--params", str(FAMILY), "--speed", "1.3", "--episodes", "1",
                 "--duration", "0.5"]) == 2
    assert "outside the knots" in capsys.readouterr().err
