"""Jerk-limited timing (plan with max_jerk, kind "hermite"): every plan passes the exact
checker with its velocity, acceleration and jerk limits and zero acceleration jumps, is
C2 and monotone between waypoints; rest-to-rest moves against Ruckig; retiming, motion
files and bad input."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from ruckig import InputParameter, Result, Ruckig, Trajectory

import trajgen
from trajgen.check import check_trajectory, limit_stretch
from trajgen.cli import main
from trajgen.errors import InputError
from trajgen.motion import load_motion
from trajgen.retiming import retime
from trajgen.scurve import pulse_time, rest_to_rest_time
from trajgen.timing import plan, plan_times

ROOT = Path(__file__).resolve().parents[1]
ROBOT = ROOT / "configs" / "robots" / "wx250s.toml"


def ruckig_duration(p0, p1, vmax, amax, jmax):
    """Ruckig's time-synchronised rest-to-rest duration under the same limits."""
    J = len(p0)
    inp = InputParameter(J)
    inp.current_position, inp.target_position = list(p0), list(p1)
    inp.current_velocity = inp.current_acceleration = [0.0] * J
    inp.target_velocity = inp.target_acceleration = [0.0] * J
    inp.max_velocity, inp.max_acceleration = list(vmax), list(amax)
    inp.max_jerk = list(jmax)
    out = Trajectory(J)
    assert Ruckig(J).calculate(inp, out) in (Result.Working, Result.Finished)
    return out.duration


def assert_jerk_plan(p, vmax, amax, jmax, result):
    """Exact check (limits, jerk, zero acceleration jumps, from rest), through every
    waypoint, C2 and within each keyframe bracket by dense sampling, at rest at the
    ends."""
    traj = result.trajectory
    assert traj.kind == "jerk_limited"
    rep = check_trajectory(traj, None, None, vmax, amax, max_jerk=jmax,
                           max_acceleration_jump=0.0, from_rest=True)
    assert rep.ok, rep.table()
    scale = 1.0 + np.abs(p).max()
    np.testing.assert_allclose(traj(result.times), p, atol=1e-9 * scale)
    for derivative in (1, 2):
        ends = traj(np.array([traj.times[0], traj.times[-1]]), derivative)
        np.testing.assert_allclose(ends, 0.0, atol=1e-9 * scale)
    t = np.linspace(traj.times[0], traj.times[-1], 20001)
    dt = t[1] - t[0]
    acc = traj(t, 2)
    # acceleration continuous: it can change by at most jmax dt between samples
    assert (np.abs(np.diff(acc, axis=0)) <= jmax * dt * (1 + 1e-6) + 1e-9).all()
    assert (np.abs(acc) <= amax + 1e-9).all()
    assert (np.abs(traj(t, 1)) <= vmax + 1e-9).all()
    k = np.clip(np.searchsorted(result.times, t, side="right") - 1, 0, len(p) - 2)
    q = traj(t)
    lo, hi = np.minimum(p[k], p[k + 1]), np.maximum(p[k], p[k + 1])
    assert ((q >= lo - 1e-9 * scale) & (q <= hi + 1e-9 * scale)).all()


@st.composite
def waypoint_problems(draw):
    K = draw(st.integers(2, 30))
    J = draw(st.integers(1, 7))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    steps = rng.normal(size=(K - 1, J)) * rng.uniform(0.01, 3.0)
    steps *= rng.random((K - 1, J)) > 0.2                   # joints that keep their value
    p = np.vstack([rng.uniform(-1, 1, J), np.cumsum(steps, axis=0)])
    if K > 3 and draw(st.booleans()):
        i = int(rng.integers(1, K - 1))
        p[i + 1] = p[i]                                    # a hold
    if K > 3 and draw(st.booleans()):
        # a long run one way (free knots at full speed) and reversals
        p[:, 0] = np.cumsum(np.abs(rng.normal(size=K)) * np.sign(np.sin(np.arange(K))))
    vmax = rng.uniform(0.2, 5.0, J)
    amax = rng.uniform(0.5, 20.0, J)
    jmax = amax * rng.uniform(2.0, 20.0, J)
    return p, vmax, amax, jmax


@settings(max_examples=150, suppress_health_check=[HealthCheck.too_slow])
@given(waypoint_problems())
def test_every_jerk_limited_plan_is_proven_c2_and_within_brackets(problem):
    p, vmax, amax, jmax = problem
    result = plan(p, vmax, amax, "hermite", max_jerk=jmax)
    assert_jerk_plan(p, vmax, amax, jmax, result)


@pytest.mark.parametrize("J", [1, 6])
def test_rest_to_rest_equals_ruckig(J):
    rng = np.random.default_rng(12 + J)
    worst = 0.0
    for _ in range(200):
        p0, p1 = rng.uniform(-3, 3, J), rng.uniform(-3, 3, J)
        if rng.random() < 0.2:
            p1 = p0 + rng.uniform(-1e-3, 1e-3, J)           # short moves: no amax plateau
        vmax, amax = rng.uniform(0.5, 4, J), rng.uniform(1, 12, J)
        jmax = amax * rng.uniform(2, 20, J)
        ours = plan(np.vstack([p0, p1]), vmax, amax, "hermite", max_jerk=jmax)
        theirs = ruckig_duration(p0, p1, vmax, amax, jmax)
        worst = max(worst, abs(ours.duration / theirs - 1.0))
        rep = check_trajectory(ours.trajectory, None, None, vmax, amax, max_jerk=jmax,
                               max_acceleration_jump=0.0, from_rest=True)
        assert rep.ok, rep.table()
    assert worst <= 1e-6


def test_rest_to_rest_time_closed_form_matches_pulses():
    # 0 -> vc -> 0 with no cruise covers vc t(vc); at vmax a cruise fills the rest
    vmax, amax, jmax = 2.0, 5.0, 35.0
    for vc in (0.01, 0.5, 0.7, 1.5):
        d = vc * pulse_time(vc, amax, jmax)
        assert rest_to_rest_time(np.array([d]), vmax, amax, jmax)[0] == pytest.approx(
            2 * pulse_time(vc, amax, jmax), rel=1e-12)
    d = 10.0
    expect = 2 * pulse_time(vmax, amax, jmax) + (d - vmax * pulse_time(vmax, amax, jmax)) / vmax
    assert rest_to_rest_time(np.array([d]), vmax, amax, jmax)[0] == pytest.approx(expect)


def test_holds_and_speed():
    p = np.array([[0.0, 0.0], [1.0, -0.5], [1.0, -0.5], [0.2, 0.4], [0.3, 0.5]])
    vmax, amax, jmax = np.array([1.0, 2.0]), np.array([3.0, 4.0]), np.array([20.0, 50.0])
    full = plan(p, vmax, amax, "hermite", max_jerk=jmax, hold=0.7)
    assert_jerk_plan(p, vmax, amax, jmax, full)
    assert full.times[2] - full.times[1] == pytest.approx(0.7)
    slow = plan(p, vmax, amax, "hermite", 0.5, max_jerk=jmax, hold=0.7)
    assert_jerk_plan(p, 0.5 * vmax, 0.25 * amax, 0.125 * jmax, slow)
    moving = full.duration - 0.7
    assert slow.duration - 0.7 == pytest.approx(moving / 0.5, rel=1e-9)
    assert plan_times(p, vmax, amax, "hermite", max_jerk=jmax).kind == "jerk_limited"


def test_no_jerk_limit_keeps_the_planners():
    p = np.array([[0.0], [1.0], [3.0], [2.0]])
    for kind in ("hermite", "catmull_rom"):
        a = plan(p, 1.0, 2.0, kind)
        b = plan(p, 1.0, 2.0, kind, max_jerk=None)
        assert a.trajectory.kind == kind
        np.testing.assert_array_equal(a.trajectory.coeffs, b.trajectory.coeffs)
        np.testing.assert_array_equal(a.trajectory.times, b.trajectory.times)


def test_a_stiff_jerk_limit_approaches_the_acceleration_only_plan():
    # Bound: within 10 % of the acceleration-only plan at a jerk limit 2e4 x amax (the
    # jerk planner's fallback speeds are more cautious: w t(w) per end, not w^2 / 2a).
    rng = np.random.default_rng(3)
    p = rng.uniform(-1, 1, (10, 3))
    hermite = plan(p, 2.0, 5.0, "hermite").duration
    stiff = plan(p, 2.0, 5.0, "hermite", max_jerk=1e5).duration
    soft = plan(p, 2.0, 5.0, "hermite", max_jerk=10.0).duration
    assert hermite * 0.9 <= stiff <= hermite * 1.1 < soft


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf"), [1.0, 2.0, 3.0],
                                 [1.0, -2.0]])
def test_bad_max_jerk(bad):
    p = np.array([[0.0, 0.0], [1.0, 1.0]])
    with pytest.raises(InputError) as info:
        plan(p, 1.0, 2.0, "hermite", max_jerk=bad)
    assert info.value.key.startswith("max_jerk")


def test_max_jerk_needs_the_hermite_planner():
    with pytest.raises(InputError) as info:
        plan_times(np.array([[0.0], [1.0]]), 1.0, 2.0, "catmull_rom", max_jerk=10.0)
    assert info.value.key == "max_jerk"
    assert "hermite" in str(info.value.expected)


def test_limit_stretch_knows_jerk():
    p = np.array([[0.0], [1.0]])
    traj = plan(p, 1.0, 2.0, "hermite", max_jerk=10.0).trajectory
    assert limit_stretch(traj, 1.0, 2.0, 10.0) == 1.0
    assert limit_stretch(traj, 1.0, 2.0) == 1.0
    # half the jerk limit: the cube root of 2, nothing else binds
    assert limit_stretch(traj, 10.0, 20.0, 5.0) == pytest.approx(2 ** (1 / 3), rel=1e-12)
    assert limit_stretch(traj, 10.0, 20.0, [np.inf]) == 1.0


def test_retime_stretches_each_rest_to_rest_run_uniformly():
    rng = np.random.default_rng(4)
    p = np.cumsum(rng.normal(size=(12, 3)), axis=0)
    p[5] = p[4]                                              # a hold splits two runs
    vmax, amax = np.array([1.0, 2.0, 1.5]), np.array([3.0, 5.0, 4.0])
    jmax = 8 * amax
    traj = plan(p, vmax, amax, "hermite", max_jerk=jmax).trajectory
    r = retime(traj, max_velocity=vmax, max_acceleration=amax, max_jerk=jmax / 4)
    assert r.changed and r.trajectory.kind == "jerk_limited"
    rep = check_trajectory(r.trajectory, None, None, vmax, amax, max_jerk=jmax / 4,
                           max_acceleration_jump=0.0, from_rest=True)
    assert rep.ok, rep.table()
    # uniform per run: the same stretch on every moving segment of a run, cbrt(4) at most
    factors = np.unique(np.round(r.stretch, 9))
    assert factors.max() <= 4 ** (1 / 3) * (1 + 1e-9)
    np.testing.assert_allclose(r.trajectory(r.new_times), traj(traj.times), atol=1e-12)
    # inside the limits: unchanged
    same = retime(traj, max_velocity=vmax, max_acceleration=amax, max_jerk=jmax)
    assert not same.changed and same.trajectory is traj


def test_retime_honours_a_jerk_limit_on_other_kinds():
    rng = np.random.default_rng(5)
    traj = trajgen.catmull_rom(np.arange(6.0) * 0.5, rng.normal(size=(6, 2)))
    r = retime(traj, max_velocity=2.0, max_acceleration=5.0, max_jerk=10.0)
    rep = check_trajectory(r.trajectory, None, None, 2.0, 5.0, max_jerk=10.0,
                           brackets=False)
    assert rep.ok, rep.table()
    assert r.report.count("jerk") == 0
    assert not check_trajectory(traj, max_jerk=10.0, brackets=False).ok


# ------------------------------------------------------------------ motion files
def robot_with_jerk(tmp_path, jerk_for=None, factor=8.0):
    """A copy of the wx250s config with max_jerk = factor * max_acceleration on the
    joints ``jerk_for`` (indices; all by default)."""
    text = ROBOT.read_text()
    text = text.replace('mjcf = "../../sim/models/wx250s.xml"',
                        f'mjcf = "{(ROOT / "sim" / "models" / "wx250s.xml").as_posix()}"')
    count = iter(range(100))

    def add(m):
        i = next(count)
        if jerk_for is not None and i not in jerk_for:
            return m.group(0)
        return m.group(0) + f"max_jerk = {float(m.group(1)) * factor}\n"
    text = re.sub(r"max_acceleration = ([0-9.]+)[^\n]*\n", add, text)
    path = tmp_path / "wx250s_jerk.toml"
    path.write_text(text)
    return path


def motion_file(tmp_path, robot, kind="hermite"):
    path = tmp_path / f"sweep_{kind}.toml"
    path.write_text(f'robot = "{robot.name}"\nkind = "{kind}"\nunits = "deg"\n'
                    "speed = 0.8\nhold = 0.4\n" + "".join(
                        f"[[keyframes]]\npositions = {row}\n" for row in
                        ([0, 0, 0, 0, 0, 0], [45, 10, -20, 0, 30, 0],
                         [45, 25, 0, 0, 40, 90], [45, 25, 0, 0, 40, 90],
                         [-45, 10, -20, 0, 30, 0], [0, 0, 0, 0, 0, 0])))
    return path


def test_untimed_hermite_on_a_robot_with_jerk_limits_is_jerk_limited(tmp_path, capsys):
    robot = robot_with_jerk(tmp_path)
    motion = load_motion(motion_file(tmp_path, robot))
    traj = motion.trajectory
    assert traj.kind == "jerk_limited"
    r = motion.robot
    rep = check_trajectory(traj, r.lower, r.upper, r.max_velocity, r.max_acceleration,
                           max_jerk=r.max_jerk, max_acceleration_jump=0.0, from_rest=True)
    assert rep.ok, rep.table()
    assert main(["check", str(motion_file(tmp_path, robot)), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["ok"] is True


def test_a_joint_without_max_jerk_gets_the_default_jerk_per_second(tmp_path, capsys):
    """On a robot that limits jerk on some joints, the planner bounds the others by
    DEFAULT_JERK_PER_S x their acceleration limit: every joint is an S-curve, C2."""
    from trajgen.robot import DEFAULT_JERK_PER_S

    robot = robot_with_jerk(tmp_path, jerk_for={0, 1, 2, 4, 5})
    path = motion_file(tmp_path, robot)
    motion = load_motion(path)
    r = motion.robot
    assert np.isinf(r.max_jerk[3])
    assert r.planning_jerk[3] == DEFAULT_JERK_PER_S * r.max_acceleration[3]
    assert motion.trajectory.kind == "jerk_limited"
    rep = check_trajectory(motion.trajectory, r.lower, r.upper, r.max_velocity,
                           r.max_acceleration, max_jerk=r.planning_jerk,
                           max_acceleration_jump=0.0, from_rest=True)
    assert rep.ok, rep.table()
    assert main(["check", str(path)]) == 0


def test_a_jump_bound_alone_makes_the_plan_an_s_curve(tmp_path):
    """max_acceleration_jump without max_jerk: the acceleration-only plan would jump by
    up to 2 amax at its switches; the S-curve at the default jerk does not jump."""
    text = ROBOT.read_text().replace(
        'mjcf = "../../sim/models/wx250s.xml"',
        f'mjcf = "{(ROOT / "sim" / "models" / "wx250s.xml").as_posix()}"')
    text = re.sub(r"(max_acceleration = [0-9.]+[^\n]*\n)", r"\1max_acceleration_jump = 0.0\n",
                  text)
    robot = tmp_path / "jump_only.toml"
    robot.write_text(text)
    motion = load_motion(motion_file(tmp_path, robot))
    assert motion.robot.max_jerk is None and motion.trajectory.kind == "jerk_limited"
    assert not trajgen.check_robot(motion.trajectory, motion.robot, from_rest=True).hard


def test_catmull_rom_on_a_jerk_robot_is_checked_for_jerk(tmp_path, capsys):
    robot = robot_with_jerk(tmp_path, factor=0.5)          # a jerk limit it breaks
    motion = load_motion(motion_file(tmp_path, robot, "catmull_rom"))
    assert motion.trajectory.kind == "catmull_rom"
    assert main(["check", str(motion_file(tmp_path, robot, "catmull_rom")), "--json"]) == 1
    kinds = {v["kind"] for v in json.loads(capsys.readouterr().out)["violations"]}
    assert "jerk" in kinds
    r = motion.robot
    fixed = retime(motion.trajectory, r)
    assert fixed.report.count("jerk") == 0
    assert check_trajectory(fixed.trajectory, max_jerk=r.max_jerk, brackets=False).ok


def test_jerk_limited_motion_runs_on_mujoco(tmp_path, capsys, monkeypatch):
    robot = robot_with_jerk(tmp_path)
    monkeypatch.chdir(tmp_path)
    code = main(["run", str(motion_file(tmp_path, robot)), "--backend", "mujoco",
                 "--clock", "lockstep", "--json", "--no-plot", "--quiet",
                 "--log", str(tmp_path / "run.csv")])
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert code == 0, summary
    assert summary["stopped"] == "done" and summary["violations"] == []


def test_stiff_jerk_limits_keep_the_acceleration_continuous():
    # Short jerk phases (jerk 50-200 x amax: ramps of 5-20 ms) are pieces of their own,
    # not merged into a neighbour, so no acceleration jump passes the checker's slack.
    rng = np.random.default_rng(21)
    for _ in range(60):
        K, J = int(rng.integers(2, 30)), int(rng.integers(1, 7))
        p = np.cumsum(rng.normal(size=(K, J)) * rng.uniform(1e-4, 3)
                      * (rng.random((K, J)) > 0.2), axis=0)
        vmax, amax = rng.uniform(0.2, 5, J), rng.uniform(0.5, 40, J)
        jmax = amax * rng.choice([50.0, 200.0], J)
        result = plan(p, vmax, amax, "hermite", max_jerk=jmax)
        rep = check_trajectory(result.trajectory, None, None, vmax, amax, max_jerk=jmax,
                               max_acceleration_jump=0.0, from_rest=True)
        assert rep.ok, rep.table()


def test_limits_too_far_apart_to_stay_continuous_are_refused_not_planned():
    """At vmax 1e-3 against amax 1e9 and jmax 1e12 (each inside the config ranges) the
    pulses last nanoseconds at knot times of hours: float64 cannot keep the velocity
    continuous there, so the planner refuses rather than return a plan its own checker
    would refuse; limits of physical size plan clean."""
    p = np.random.default_rng(5).uniform(-1, 1, (6, 3))
    with pytest.raises(InputError) as info:
        plan_times(p, 1e-3, 1e9, max_jerk=1e12, kind="hermite")
    assert info.value.key == "max_jerk" and "float64" in str(info.value)
    traj = plan_times(p, 2.0, 5.0, max_jerk=5e4, kind="hermite")
    assert check_trajectory(traj, None, None, 2.0, 5.0, max_jerk=5e4,
                            max_acceleration_jump=0.0, from_rest=True).ok


# ------------------------------------------------------------------ through waypoints
def zero_acceleration_duration(p, vmax, amax, jmax):
    """The jerk-limited plan with every waypoint passed at zero acceleration (the
    planner before turns kept their acceleration), for comparison."""
    from trajgen.timing import _hold_segments, _plan_jerk_limited

    p = np.asarray(p, dtype=float)
    J = p.shape[1]
    lim = [np.broadcast_to(np.asarray(x, float), (J,)).copy() for x in (vmax, amax, jmax)]
    with np.errstate(all="ignore"):
        return _plan_jerk_limited(p, *lim, _hold_segments(p), 0.5, None)[2].duration


def through_rest(p, vmax, amax, jmax):
    """Ruckig visiting the waypoints one rest-to-rest move at a time (s)."""
    J = p.shape[1]
    lim = [np.broadcast_to(np.asarray(x, float), (J,)) for x in (vmax, amax, jmax)]
    return sum(ruckig_duration(a, b, *lim) for a, b in zip(p, p[1:]) if np.any(a != b))


def assert_one_way(p, result, n=20001):
    """Dense sampling: between waypoints every joint's velocity keeps the sign of its
    step (zero where it keeps its value)."""
    traj = result.trajectory
    t = np.linspace(traj.times[0], traj.times[-1], n)
    k = np.clip(np.searchsorted(result.times, t, side="right") - 1, 0, len(p) - 2)
    sgn = np.sign(np.diff(p, axis=0))[k]
    v = traj(t, 1)
    scale = 1e-9 * (1.0 + np.abs(v).max())
    assert (sgn * v >= -scale).all()
    assert (np.abs(v[sgn == 0]) <= scale).all()


@st.composite
def through_problems(draw):
    """Waypoint sets with turns: random, zig-zags (every joint turns at every waypoint),
    collinear evenly spaced points (no joint turns), and either with holds and joints
    that keep their value."""
    shape = draw(st.sampled_from(["random", "zigzag", "collinear", "mixed"]))
    K = draw(st.integers(3, 25))
    J = draw(st.integers(1, 6))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    if shape == "collinear":
        direction = rng.normal(size=J)
        p = rng.uniform(-1, 1, J) + np.outer(np.arange(K), direction) * rng.uniform(0.01, 1)
    elif shape == "zigzag":
        amp = rng.uniform(0.001, 2.0, J)
        p = np.outer((-1.0) ** np.arange(K), amp) * rng.uniform(0.5, 1.0, (K, J))
    else:
        steps = rng.normal(size=(K - 1, J)) * rng.uniform(0.01, 3.0)
        if shape == "mixed":
            steps *= rng.random((K - 1, J)) > 0.3               # joints that keep still
        p = np.vstack([rng.uniform(-1, 1, J), rng.uniform(-1, 1, J) + np.cumsum(steps, 0)])
    if K > 4 and draw(st.booleans()):
        i = int(rng.integers(1, K - 2))
        p[i + 1] = p[i]                                          # a hold
    vmax = rng.uniform(0.2, 5.0, J)
    amax = rng.uniform(0.5, 20.0, J)
    jmax = amax * rng.uniform(2.0, 30.0, J)
    return p, vmax, amax, jmax


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(through_problems())
def test_through_waypoints_is_proven_one_way_and_within_the_limits(problem):
    """Every plan: the exact checker (velocity, acceleration, jerk, no jumps, from rest),
    the waypoint brackets exactly, and dense sampling against the limits, the brackets
    and the direction of each step."""
    from trajgen.timing import within_brackets

    p, vmax, amax, jmax = problem
    result = plan(p, vmax, amax, "hermite", max_jerk=jmax)
    assert_jerk_plan(p, vmax, amax, jmax, result)
    assert within_brackets(result.trajectory, result.times, p)
    assert_one_way(p, result)


def test_a_joint_turns_at_full_acceleration_and_zero_velocity():
    """A zig-zag: the joint passes every inner waypoint at rest in velocity but braking /
    speeding up at amax (jerk-limited, so the acceleration is continuous through it),
    which the zero-acceleration planner cannot: at least 10 % shorter than it and than
    Ruckig through rest."""
    p = np.array([[0.0], [1.0], [0.2], [1.1], [0.0]])
    vmax, amax, jmax = 4.0, 3.0, 15.0
    result = plan(p, vmax, amax, "hermite", max_jerk=jmax)
    assert_jerk_plan(p, vmax, amax, jmax, result)
    traj = result.trajectory
    inner = result.times[1:-1]
    np.testing.assert_allclose(traj(inner, 1), 0.0, atol=1e-12)
    acc = traj(inner, 2)[:, 0]
    turn = -np.sign(np.diff(p[:, 0]))[:-1]              # back into the segments
    np.testing.assert_allclose(acc, turn * amax, rtol=1e-9)
    assert result.duration <= 0.9 * zero_acceleration_duration(p, vmax, amax, jmax)
    assert result.duration <= 0.9 * through_rest(p, vmax, amax, jmax)


def test_collinear_evenly_spaced_points_pass_at_speed():
    """Collinear, evenly spaced: no joint turns, so every inner waypoint is passed
    moving; one way, within the brackets, far shorter than stopping at each."""
    p = np.outer(np.arange(8.0), [0.3, -0.2, 0.1])
    vmax, amax, jmax = np.array([1.0, 2.0, 1.5]), np.array([4.0, 5.0, 6.0]), 40.0
    result = plan(p, vmax, amax, "hermite", max_jerk=jmax)
    assert_jerk_plan(p, vmax, amax, jmax, result)
    assert_one_way(p, result)
    assert (np.abs(result.velocities[1:-1]) > 0).all()
    assert result.duration <= 0.7 * through_rest(p, vmax, amax, jmax)


def test_random_waypoints_beat_ruckig_through_rest():
    """The benchmark's setting (the wx250s limits, random waypoints in the middle half
    of each range), smaller: a median under 0.922 x Ruckig through rest (0.926 before
    the joint that sets a segment's time passed its knots boosted) and never slower
    than the zero-acceleration plan by more than 2 %."""
    from trajgen.robot import load_robot

    robot = load_robot(ROBOT)
    vmax, amax = robot.max_velocity, robot.max_acceleration
    rng = np.random.default_rng(7)
    jmax = amax * rng.uniform(5.0, 10.0, amax.size)
    mid, half = 0.5 * (robot.lower + robot.upper), 0.25 * (robot.upper - robot.lower)
    ratios = []
    for _ in range(12):
        p = rng.uniform(mid - half, mid + half, (int(rng.integers(4, 12)), amax.size))
        result = plan(p, vmax, amax, "hermite", max_jerk=jmax)
        assert_jerk_plan(p, vmax, amax, jmax, result)
        ratios.append(result.duration / through_rest(p, vmax, amax, jmax))
        assert result.duration <= 1.02 * zero_acceleration_duration(p, vmax, amax, jmax)
    assert np.median(ratios) <= 0.922


def test_ruckig_phases_become_the_cubic_ruckig_samples():
    """scurve.phases_to_cubic against Ruckig's own at_time, densely: moves from turning
    and passing states, every joint's phases in one PiecewiseCubic."""
    from trajgen.scurve import phase_states, phases_to_cubic

    from ruckig import RuckigError

    rng = np.random.default_rng(11)
    J = 4
    vmax, amax = np.full(J, 3.0), np.array([4.0, 6.0, 8.0, 10.0])
    jmax = 8.0 * amax
    compared = 0
    for _ in range(30):
        p0, step = rng.uniform(-1, 1, J), rng.normal(size=J) * rng.uniform(0.05, 2.0)
        s = np.sign(step)
        v0 = s * rng.uniform(0, 1, J) * vmax * (rng.random(J) < 0.5)
        a0 = np.where(v0 == 0, s * rng.uniform(0, 1, J) * amax, 0.0)
        v1 = s * rng.uniform(0, 1, J) * vmax * (rng.random(J) < 0.5)
        a1 = np.where(v1 == 0, -s * rng.uniform(0, 1, J) * amax, 0.0)
        inp = InputParameter(J)
        inp.current_position, inp.current_velocity = p0.tolist(), v0.tolist()
        inp.current_acceleration = a0.tolist()
        inp.target_position, inp.target_velocity = (p0 + step).tolist(), v1.tolist()
        inp.target_acceleration = a1.tolist()
        inp.max_velocity, inp.max_acceleration = vmax.tolist(), amax.tolist()
        inp.max_jerk = jmax.tolist()
        out = Trajectory(J)
        try:
            if Ruckig(J).calculate(inp, out) not in (Result.Working, Result.Finished):
                continue
        except RuckigError:                  # states Ruckig refuses (beyond vmax)
            continue
        t = np.array([pr.t for pr in out.profiles[0]])[None]
        j = np.array([pr.j for pr in out.profiles[0]])[None]
        states = phase_states(v0[None], a0[None], t, j)
        traj = phases_to_cubic(np.vstack([p0, p0 + step]), states, t, j,
                               np.array([0.0, out.duration]), None)
        ts = np.linspace(0.0, out.duration, 2001)
        theirs = np.array([out.at_time(x) for x in ts])            # (N, 3, J)
        for derivative in range(3):
            np.testing.assert_allclose(traj(ts, derivative), theirs[:, derivative],
                                       atol=1e-9 * (1 + np.abs(theirs[:, derivative]).max()))
        compared += 1
    assert compared >= 20


def test_stop_distance_bounds_ruckigs_brake():
    """scurve.stop_distance against Ruckig braking to rest (its velocity interface):
    equal from a speed at zero acceleration, at least Ruckig's from a turn's state."""
    from ruckig import ControlInterface

    from trajgen.scurve import stop_distance

    rng = np.random.default_rng(5)
    for _ in range(200):
        amax = rng.uniform(0.5, 20.0)
        jmax = amax * rng.uniform(2.0, 30.0)
        w = rng.uniform(0, 3.0) if rng.random() < 0.5 else 0.0
        alpha = rng.uniform(0, amax) if w == 0.0 else 0.0
        inp = InputParameter(1)
        inp.control_interface = ControlInterface.Velocity
        inp.current_position, inp.current_velocity = [0.0], [w]
        inp.current_acceleration = [alpha]
        inp.target_velocity, inp.target_acceleration = [0.0], [0.0]
        inp.max_velocity, inp.max_acceleration, inp.max_jerk = [10.0], [amax], [jmax]
        out = Trajectory(1)
        assert Ruckig(1).calculate(inp, out) in (Result.Working, Result.Finished)
        theirs = out.at_time(out.duration)[0][0]
        ours = float(stop_distance(w, alpha, amax, jmax))
        if alpha == 0.0:
            assert ours == pytest.approx(theirs, rel=1e-9, abs=1e-15)
        else:
            assert theirs <= ours * (1 + 1e-9) + 1e-15


def test_within_brackets_is_exact_between_switch_knots():
    """A piece leaving its waypoints' bracket inside (an interior peak) or a switch knot
    outside it is found; a curve that touches the bracket is not."""
    from trajgen.timing import within_brackets

    times, p = np.array([0.0, 1.0]), np.array([[0.0], [1.0]])
    knots = np.array([0.0, 0.5, 1.0])
    inside = trajgen.hermite(knots, np.array([[0.0], [0.6], [1.0]]), np.ones((3, 1)))
    assert within_brackets(inside, times, p)
    knot_out = trajgen.hermite(knots, np.array([[0.0], [1.001], [1.0]]),
                               np.zeros((3, 1)))
    assert not within_brackets(knot_out, times, p)
    peak = trajgen.hermite(knots, np.array([[0.0], [0.99], [1.0]]),
                           np.array([[0.0], [1.0], [0.0]]))         # peaks near 1.02
    assert peak(np.linspace(0.5, 1.0, 1001)).max() > 1.0
    assert not within_brackets(peak, times, p)


def test_timings_are_at_most_those_stored_before_the_boost():
    """180 seeded waypoint sets (tests/data/make_jerk_through_times.py: random, zig-zag,
    collinear, still joints, stiff jerk limits, holds, speed < 1; 47 of them re-plan some
    segments, 106 Ruckig refusals among them), against the waypoint times the planner
    gave before the boost of the joint that sets a segment's time (its compute tuning
    kept those to 1e-12): every plan still proven, at least 40 of them shorter (63
    when the boost came), none more than 0.5 % longer (2 of 180 are, by at most 0.2 %:
    a boost that plans but leaves a neighbour slower), and all of them shorter in sum."""
    from trajgen.timing import within_brackets

    cases = json.loads((ROOT / "tests" / "data" / "jerk_through_times.json").read_text())
    assert len(cases) == 180
    ratios = []
    for c in cases:
        p, vmax, amax, jmax = (np.array(c[k]) for k in ("p", "vmax", "amax", "jmax"))
        result = plan(p, vmax, amax, "hermite", c["speed"], max_jerk=jmax)
        stored = np.array(c["times"])
        ratios.append(result.times[-1] / stored[-1])
        rep = check_trajectory(result.trajectory, None, None, vmax * c["speed"],
                               amax * c["speed"] ** 2, max_jerk=jmax * c["speed"] ** 3,
                               max_acceleration_jump=0.0, from_rest=True)
        assert rep.ok, rep.table()
        assert within_brackets(result.trajectory, result.times, p)
    ratios = np.array(ratios)
    assert ratios.max() <= 1.005
    assert np.count_nonzero(ratios < 1.0 - 1e-9) >= 40
    assert np.mean(ratios) < 0.998


def test_the_joint_that_sets_a_segment_passes_its_knot_speeding_up():
    """Joint 0 steps 0.1 rad, then 1.5 rad the same way (it sets the second segment's
    time); joint 1 sets the first one.  Joint 0 passes the knot between them speeding up
    at half its acceleration limit, 1.3 x faster than the mean-speed guess 2 sqrt(u0 u1)
    (u: its step over each segment's rest-to-rest time; the planner before passed it at
    that guess and zero acceleration), and the plan is proven, one way and under 0.93 x
    Ruckig through rest (0.925; 0.941 before)."""
    p = np.array([[0.0, 0.0], [0.1, 1.2], [1.6, 1.0]])
    vmax, amax, jmax = np.array([1.0, 1.0]), np.array([3.0, 3.0]), np.array([20.0, 20.0])
    result = plan(p, vmax, amax, "hermite", max_jerk=jmax)
    assert_jerk_plan(p, vmax, amax, jmax, result)
    assert_one_way(p, result)
    traj = result.trajectory
    knot = result.times[1:2]
    assert traj(knot, 2)[0, 0] == pytest.approx(0.5 * amax[0], rel=1e-9)
    rest = rest_to_rest_time(np.diff(p, axis=0), vmax, amax, jmax).max(axis=1)
    guess = 2.0 * np.sqrt(0.1 / rest[0] * 1.5 / rest[1])
    assert traj(knot, 1)[0, 0] > 1.3 * guess
    assert result.duration <= 0.93 * through_rest(p, vmax, amax, jmax)


def test_stopping_speed_inverts_stop_distance():
    """scurve.stopping_speed(distance): the speed at zero acceleration whose
    stop_distance is that distance, short pulses and long ones, and 0 at 0."""
    from trajgen.scurve import stop_distance, stopping_speed

    rng = np.random.default_rng(8)
    amax = rng.uniform(0.5, 20.0, 400)
    jmax = amax * rng.uniform(2.0, 30.0, 400)
    R = rng.uniform(0.0, 2.0, 400) ** 3
    w = stopping_speed(R, amax, jmax)
    np.testing.assert_allclose(stop_distance(w, 0.0, amax, jmax), R, rtol=1e-12,
                               atol=1e-15)
    short = w <= amax * amax / jmax
    assert 50 < np.count_nonzero(short) < 350                  # both forms exercised
    assert stopping_speed(0.0, 3.0, 20.0) == 0.0


def test_stop_distance_of_states_that_either_move_or_turn_is_the_same_bits():
    """stop_distance(..., moving): one pulse per state where each either moves (speed,
    no acceleration) or turns (acceleration, no speed) or rests: the same numbers as
    the general form, bit for bit."""
    from trajgen.scurve import stop_distance

    rng = np.random.default_rng(3)
    amax, jmax = rng.uniform(0.5, 20, 6), rng.uniform(5, 400, 6)
    kind = rng.integers(0, 3, (50, 6))                      # 0 rest, 1 moving, 2 turning
    v = np.where(kind == 1, rng.normal(size=(50, 6)) * 3, 0.0)
    a = np.where(kind == 2, rng.normal(size=(50, 6)) * amax, 0.0)
    general = stop_distance(v, a, amax, jmax)
    assert np.array_equal(stop_distance(v, a, amax, jmax, kind == 1), general)
    assert (general[kind == 0] == 0).all() and (general[kind != 0] > 0).all()
