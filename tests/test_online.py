"""Online planning on Ruckig (trajgen/online.py, issue 21): the converted curve sampled
densely against Ruckig's own ``at_time``, closed-form time-optimal (bang-bang) moves,
the limits (the exact checker, a state beyond them brought in), the new targets
(velocity, acceleration, duration, synchronization, the velocity interface, jog) and
the live protocol's new fields over `trajgen live` in lockstep."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import ruckig

from trajgen.check import check_trajectory
from trajgen.errors import InputError
from trajgen.live import (LiveTrajectory, Refused, State, least_time, plan_jerk_brake,
                          plan_stop, plan_to_goal, plan_to_goal_jerk, plan_to_velocity)
from trajgen.online import plan_jog, to_cubic
from trajgen.robot import load_robot

ROOT = Path(__file__).resolve().parents[1]
ROBOT = ROOT / "configs" / "robots" / "wx250s.toml"
ENV = dict(os.environ, PYTHONPATH=str(ROOT))
SYNC = {"time": ruckig.Synchronization.Time, "phase": ruckig.Synchronization.Phase,
        "none": ruckig.Synchronization.No}


def ruckig_trajectory(p0, v0, a0, vmax, amax, jmax, *, goal=None, vf, af, sync="time"):
    J = len(v0)
    inp = ruckig.InputParameter(J)
    if goal is None:
        inp.control_interface = ruckig.ControlInterface.Velocity
    else:
        inp.target_position = list(goal)
    inp.current_position, inp.current_velocity = list(p0), list(v0)
    inp.current_acceleration = list(a0) if jmax is not None else [0.0] * J
    inp.target_velocity, inp.target_acceleration = list(vf), list(af)
    inp.max_velocity, inp.max_acceleration = list(vmax), list(amax)
    inp.max_jerk = [math.inf] * J if jmax is None else list(jmax)
    inp.synchronization = SYNC[sync]
    tr = ruckig.Trajectory(J)
    try:
        res = ruckig.Ruckig(J).calculate(inp, tr)
    except ruckig.RuckigError:
        return None
    return tr if res in (ruckig.Result.Working, ruckig.Result.Finished) else None


def draw(rng, second):
    """Ruckig's position-random-3 distribution (test/test_target.cpp), with numpy."""
    J = 3

    def fill_or_zero(p):
        return np.where(rng.uniform(size=J) < p, rng.normal(0.0, 0.8, J), 0.0)
    p0, g = rng.normal(0.0, 4.0, J), rng.normal(0.0, 4.0, J)
    v0, a0, vf, af = fill_or_zero(0.9), fill_or_zero(0.8), fill_or_zero(0.7), fill_or_zero(0.6)
    if second:
        a0, af = np.zeros(J), np.zeros(J)
    vmax = rng.uniform(0.08, 16.0, J) + np.abs(vf)
    amax = rng.uniform(0.08, 16.0, J) + np.abs(af)
    return p0, v0, a0, g, vf, af, vmax, amax, None if second else rng.uniform(0.08, 16.0, J)


@pytest.mark.parametrize("second", [False, True])
def test_the_converted_curve_is_ruckigs_at_time_sampled_densely(second):
    rng = np.random.default_rng(21)
    done = 0
    while done < 60:
        p0, v0, a0, g, vf, af, vmax, amax, jmax = draw(rng, second)
        sync = ("time", "phase", "none")[done % 3]
        velocity = done % 4 == 3
        tr = ruckig_trajectory(p0, v0, a0, vmax, amax, jmax, goal=None if velocity else g,
                               vf=vf, af=af, sync=sync)
        if tr is None:
            continue
        done += 1
        curve = to_cubic(tr)
        assert curve.t_end == tr.duration
        knots = curve.times[1:-1]
        t = np.concatenate([np.linspace(0.0, tr.duration, 500), knots,
                            np.clip(knots - 1e-7, 0, None), knots + 1e-7])
        t = t[t <= tr.duration]
        scale = 1.0 + np.abs(p0).max() + np.abs(g).max()
        for x in t.tolist():
            p, v, a = (np.array(y) for y in tr.at_time(x))
            assert np.abs(curve(x) - p).max() <= 1e-9 * scale
            assert np.abs(curve(x, 1) - v).max() <= 1e-9 * scale
            if jmax is not None:
                assert np.abs(curve(x, 2) - a).max() <= 1e-9 * scale
        if jmax is None:
            assert np.all(curve.coeffs[:, 3] == 0.0)      # second order: no cubic term


def test_plan_durations_are_ruckigs_from_moving_states_beyond_the_limits_too():
    rng = np.random.default_rng(3)
    beyond = 0
    for _ in range(80):
        p0, v0, a0, g, vf, af, vmax, amax, jmax = draw(rng, False)
        ref = ruckig_trajectory(p0, v0, a0, vmax, amax, jmax, goal=g, vf=vf, af=af)
        if ref is None:
            continue
        beyond += bool(np.any(np.abs(v0) > vmax) or np.any(np.abs(a0) > amax))
        ours = plan_to_goal_jerk(State(p0, v0, a0), g, vmax, amax, jmax, target_velocity=vf,
                                 target_acceleration=af)
        assert ours.duration == pytest.approx(ref.duration, rel=1e-12)
        np.testing.assert_allclose(ours(ours.t_end), g, atol=1e-9)
        np.testing.assert_allclose(ours(ours.t_end, 1), vf, atol=1e-9)
        np.testing.assert_allclose(ours(ours.t_end, 2), af, atol=1e-9)
        np.testing.assert_allclose(ours(0.0, 2), a0, atol=1e-12)   # C2 from the state
    assert beyond > 5                          # the distribution has states beyond them


@pytest.mark.parametrize("d, vmax, amax, expected", [
    (0.25, 2.0, 8.0, 2 * math.sqrt(0.25 / 8.0)),          # bang-bang: never at vmax
    (4.0, 2.0, 8.0, 4.0 / 2.0 + 2.0 / 8.0),               # with a cruise at vmax
])
def test_rest_to_rest_without_a_jerk_limit_is_the_bang_bang_optimum(d, vmax, amax, expected):
    traj = plan_to_goal(np.zeros(1), [d], vmax, amax)
    assert traj.duration == pytest.approx(expected, rel=1e-12)
    assert least_time(np.zeros(1), [d], vmax, amax) == pytest.approx(expected, rel=1e-12)
    t = np.linspace(0, traj.duration, 1001)
    a = traj(t, 2)[:, 0]
    inner = a[(t > 1e-9) & (t < traj.duration - 1e-9)]
    # the acceleration is +amax, 0 or -amax throughout
    assert np.all(np.isclose(np.abs(inner), amax) | np.isclose(inner, 0.0))


def test_rest_to_rest_with_a_jerk_limit_is_the_closed_form_optimum():
    # neither amax nor vmax reached: four pulses of +-jmax of tau = (d / 2 jmax)^(1/3)
    d, jmax = 0.1, 50.0
    tau = (d / (2.0 * jmax)) ** (1.0 / 3.0)
    traj = plan_to_goal_jerk(np.zeros(1), [d], 10.0, 100.0, jmax)
    assert traj.duration == pytest.approx(4.0 * tau, rel=1e-12)
    # amax reached: jerk tj = amax / jmax, then d = amax (tj^2 + 3 tj ta + ta^2) ... the
    # duration of the 7-phase profile without cruise: 4 tj + 2 ta
    amax = 2.0
    tj = amax / jmax
    d2 = 1.0
    # d = amax ta^2 + 3 amax tj ta + 2 amax tj^2: solve for ta >= 0
    ta = (-3 * amax * tj + math.sqrt(9 * amax ** 2 * tj ** 2 - 4 * amax * (2 * amax * tj ** 2 - d2))) / (2 * amax)
    traj = plan_to_goal_jerk(np.zeros(1), [d2], 10.0, amax, jmax)
    assert traj.duration == pytest.approx(4 * tj + 2 * ta, rel=1e-10)


def test_plans_from_states_within_the_limits_pass_the_exact_checker():
    rng = np.random.default_rng(8)
    n = 0
    while n < 60:
        p0, v0, a0, g, vf, af, vmax, amax, jmax = draw(rng, n % 2 == 1)
        peak = v0 if jmax is None else v0 + a0 * np.abs(a0) / (2 * jmax)
        if np.any(np.abs(v0) > vmax) or np.any(np.abs(a0) > amax) or np.any(
                np.abs(peak) > vmax):
            continue
        try:
            traj = (plan_to_goal(State(p0, v0, a0), g, vmax, amax, target_velocity=vf)
                    if jmax is None else
                    plan_to_goal_jerk(State(p0, v0, a0), g, vmax, amax, jmax,
                                      target_velocity=vf, target_acceleration=af))
        except InputError:
            continue                                         # Ruckig: no plan either
        n += 1
        rep = check_trajectory(traj, None, None, vmax, amax, brackets=False, max_jerk=jmax,
                               max_acceleration_jump=0.0 if jmax is not None else None)
        inside = [v for v in rep.hard if traj.t0 < v.time < traj.t_end]
        assert not inside, inside


def test_a_state_beyond_the_limits_is_brought_into_them_and_kept_there():
    st = State(np.zeros(2), np.array([3.0, -0.2]), np.array([6.0, 0.0]))
    vmax, amax, jmax = np.array([1.0, 1.0]), np.array([2.0, 2.0]), np.array([5.0, 5.0])
    traj = plan_to_goal_jerk(st, [4.0, 0.5], vmax, amax, jmax)
    t = np.linspace(0, traj.duration, 20001)
    v, a = traj(t, 1), traj(t, 2)
    inside = (np.abs(v) <= vmax * (1 + 1e-9)) & (np.abs(a) <= amax * (1 + 1e-9))
    first = np.argmax(inside.all(axis=1))
    assert first > 0 and inside[first:].all()                # in, then never out again
    np.testing.assert_allclose(traj(traj.t_end), [4.0, 0.5], atol=1e-9)
    # the old planner returned a brake that ends moving (0.868 rad/s in Ruckig's 05):
    brake = plan_jerk_brake(st, amax, jmax)
    np.testing.assert_allclose(brake(brake.t_end, 1), 0.0, atol=1e-12)
    np.testing.assert_allclose(brake(brake.t_end, 2), 0.0, atol=1e-12)


def test_duration_is_met_exactly_refused_when_too_short_and_late_ok_gives_the_least():
    st = State(np.array([0.0, 0.0, 0.5]), np.array([0.0, -2.2, -0.5]),
               np.array([0.0, 2.5, -0.5]))
    limits = ([3.0, 1.0, 3.0], [3.0, 2.0, 1.0], [4.0, 3.0, 2.0])
    least = plan_to_goal_jerk(st, [-5.0, -2.0, -3.5], *limits)
    assert least.duration == pytest.approx(3.893388, abs=1e-6)   # Ruckig's example 07
    five = plan_to_goal_jerk(st, [-5.0, -2.0, -3.5], *limits, duration=5.0)
    assert five.duration == 5.0
    np.testing.assert_allclose(five(5.0), [-5.0, -2.0, -3.5], atol=1e-9)
    with pytest.raises(InputError, match="too short"):
        plan_to_goal_jerk(st, [-5.0, -2.0, -3.5], *limits, duration=3.0)
    late = plan_to_goal_jerk(st, [-5.0, -2.0, -3.5], *limits, duration=3.0, late_ok=True)
    np.testing.assert_array_equal(late.coeffs, least.coeffs)


def test_phase_synchronization_is_a_straight_line_in_joint_space():
    g = np.array([1.0, -0.5, 0.25])
    traj = plan_to_goal_jerk(np.zeros(3), g, 2.0, 4.0, 20.0, synchronization="phase")
    t = np.linspace(0, traj.duration, 501)
    p = traj(t)
    np.testing.assert_allclose(p, np.outer(p[:, 0] / g[0], g), atol=1e-12)
    none = plan_to_goal_jerk(np.zeros(3), g, 2.0, 4.0, 20.0, synchronization="none")
    assert none.duration == pytest.approx(traj.duration, rel=1e-12)   # the slowest joint
    assert np.abs(none(0.5 * none.duration) - 0.5 * g).max() > 1e-3   # not a line
    with pytest.raises(InputError, match="sync"):
        plan_to_goal(np.zeros(3), g, 2.0, 4.0, synchronization="fast")


def test_plan_to_velocity_and_the_straight_line_stop():
    st = State(np.zeros(3), np.array([3.0, -2.2, -0.5]), np.array([0.0, 2.5, -0.5]))
    traj = plan_to_velocity(st, [0.0, -0.5, -1.5], 10.0, [3.0, 2.0, 1.0], [6.0, 6.0, 4.0],
                            acceleration=[0.0, 0.0, 0.5])
    ref = ruckig_trajectory(st.position, st.velocity, st.acceleration, [10.0] * 3,
                            [3.0, 2.0, 1.0], [6.0, 6.0, 4.0], vf=[0.0, -0.5, -1.5],
                            af=[0.0, 0.0, 0.5])
    assert traj.duration == pytest.approx(ref.duration, rel=1e-12)       # example 05
    np.testing.assert_allclose(traj(traj.t_end, 1), [0.0, -0.5, -1.5], atol=1e-9)
    v0 = np.array([1.0, -1.5, 0.5])
    stop = plan_stop(State(np.zeros(3), v0, np.zeros(3)), 2.0, 8.0)
    assert stop.duration == pytest.approx(1.5 / 8.0)
    p = stop(np.linspace(0, stop.duration, 101))
    np.testing.assert_allclose(p, np.outer(p @ v0 / (v0 @ v0), v0), atol=1e-12)


def test_a_plan_leaving_a_joint_limit_is_refused_and_a_bad_target_named():
    st = State(np.array([2.5]), np.array([2.0]), np.zeros(1))     # 0.25 rad to brake
    with pytest.raises(Refused, match="past its limit"):
        plan_to_goal_jerk(st, [0.0], 2.0, 8.0, 80.0, -3.0, 2.6)
    ok = plan_to_goal_jerk(st, [0.0], 2.0, 8.0, 80.0, -3.0, 3.0)
    rep = check_trajectory(ok, -3.0, 3.0, brackets=False)
    assert not [v for v in rep.violations if v.kind == "position"]
    with pytest.raises(InputError, match=r"target_velocity\[0\]"):
        plan_to_goal(np.zeros(1), [1.0], 2.0, 8.0, target_velocity=[3.0])
    with pytest.raises(InputError, match="needs max_jerk"):
        plan_to_goal_jerk(np.zeros(1), [1.0], 2.0, 8.0, None)


def test_jog_holds_the_velocity_and_brakes_in_time_for_the_joint_limit():
    traj, note = plan_jog(State(np.zeros(2), np.zeros(2), np.zeros(2)), [0.5, -0.2],
                          1.0, 2.0, 5.0, -2.0, 2.0)
    assert "joint 0" in note
    t = np.linspace(0, traj.duration, 20001)
    p, v = traj(t), traj(t, 1)
    assert p.max() <= 2.0 + 1e-9 and p.min() >= -2.0 - 1e-9
    np.testing.assert_allclose(traj(traj.t_end, 1), 0.0, atol=1e-12)
    assert traj(traj.t_end)[0] == pytest.approx(2.0, abs=1e-6)     # stopped at the limit
    held = (t > 1.0) & (t < 3.0)
    np.testing.assert_allclose(v[held], np.tile([0.5, -0.2], (held.sum(), 1)), atol=1e-12)


def test_live_move_to_with_velocity_jog_and_follow_delay():
    robot = load_robot(ROBOT)
    rate = 200.0
    lt = LiveTrajectory(robot, rate, 0.5 * (robot.lower + robot.upper))
    goal = np.array([0.3, -0.2, 0.25, 0.0, 0.15, 0.0])
    vel = np.array([0.5, 0.0, -0.3, 0.0, 0.0, 0.2])
    sw = lt.move_to(goal, velocities=vel)
    pc = lt._pieces[-1]
    # it passes the goal at the velocity, then brakes to rest beyond it
    ts = np.linspace(0, pc.traj.duration, 40001)
    err = np.linalg.norm(pc.traj(ts) - goal, axis=1)
    k = int(np.argmin(err))
    assert err[k] < 1e-3 and np.abs(pc.traj(ts[k], 1) - vel).max() < 1e-2
    assert np.all(pc.traj(pc.traj.t_end, 1) == 0.0) or np.allclose(
        pc.traj(pc.traj.t_end, 1), 0.0, atol=1e-12)
    assert sw.duration == pytest.approx(pc.traj.duration)
    for k in range(0, 200):
        lt.setpoint(k)
    jog = lt.jog({"waist": 0.4})
    assert jog.kind == "jog" and "brakes after" in jog.note
    with pytest.raises(InputError, match="beyond the limit"):
        lt.jog([10.0, 0, 0, 0, 0, 0])
    with pytest.raises(InputError, match="accelerations need jerk limits"):
        lt.move_to(goal, accelerations=[0.1] * 6)
    lt.stop()
    assert lt.follow_delay_s is None                           # chosen once a stream runs
    sw = lt.follow(goal, stamp=0.0, follow_delay_s=0.08)
    assert "delay 80.0 ms" in sw.note and lt.follow_delay_s == pytest.approx(0.08)


def _live(lines, *extra):
    proc = subprocess.run([sys.executable, "-m", "trajgen", "live", str(ROBOT), "--clock",
                           "lockstep", *extra], input="".join(json.dumps(x) + "\n"
                                                              for x in lines),
                          cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=300)
    return proc.returncode, [json.loads(x) for x in proc.stdout.splitlines()], proc.stderr


def test_the_protocols_new_fields_over_trajgen_live():
    goal = [0.3, -0.2, 0.25, 0.0, 0.15, 0.0]
    code, replies, err = _live([
        {"cmd": "move_to", "positions": goal, "velocities": [0.2, 0, 0, 0, 0, 0],
         "sync": "phase"},
        {"cmd": "wait", "ticks": 300},
        {"cmd": "jog", "velocities": {"waist": -0.3}},
        {"cmd": "wait", "ticks": 100},
        {"cmd": "state"},
        {"cmd": "jog", "velocities": [9, 0, 0, 0, 0, 0]},
        {"cmd": "move_to", "positions": goal, "sync": "sideways"},
        {"cmd": "follow", "positions": goal, "stamp": 0.0, "follow_delay_s": 0.05},
        {"cmd": "follow", "positions": goal, "follow_delay_s": -1},
        {"cmd": "stop"}, {"cmd": "wait", "ticks": 200}])
    assert code == 0, err
    first, _, jog, _, state, bad_jog, bad_sync, follow, bad_delay = replies[:9]
    assert first["ok"] and first["cmd"] == "move_to", first
    assert jog["ok"] and jog["kind"] == "jog" and "brakes after" in jog["note"], jog
    assert state["moving"] and state["velocity"][0] == pytest.approx(-0.3, abs=1e-9)
    for bad, key in ((bad_jog, "velocities[0]"), (bad_sync, "sync"),
                     (bad_delay, "follow_delay_s")):
        assert bad["ok"] is False and key in bad["error"], bad
    assert follow["ok"] and "delay 50.0 ms" in follow["note"], follow
    summary = replies[-1]
    assert summary["event"] == "summary" and summary["events"]["refusals"] == 3


def test_a_plan_in_the_way_of_a_joint_limit_brakes_first_then_moves():
    # a case of Ruckig's position-second-random-3 distribution (bench_online's seed)
    p0 = np.array([5.5541672905437895, -2.3414986201992374, -4.706528435014567])
    v0 = np.array([0.06562317127251266, 1.4006388660463878, 1.7121008235823645])
    g = np.array([-0.7680275473556228, 9.943342626888883, -1.2777050410210569])
    vf = np.array([1.3918424271927603, 0.0, -0.9596133677713857])
    vmax = np.array([2.211766376821246, 0.3095691604979054, 11.918135458807624])
    amax = np.array([1.392713076856064, 12.662388267842122, 15.541763576175507])
    st = State(p0, v0, np.zeros(3))
    direct = plan_to_goal(st, g, vmax, amax, target_velocity=vf, synchronization="phase")
    rep = check_trajectory(direct, -12.0, 12.0, brackets=False)
    assert [v for v in rep.violations if v.kind == "position"]     # Ruckig's: out
    info = {}
    traj = plan_to_goal(st, g, vmax, amax, -12.0, 12.0, target_velocity=vf,
                        synchronization="phase", info=info)
    assert info["brake_then_move"] and traj.kind == "brake_then_move"
    rep = check_trajectory(traj, -12.0, 12.0, brackets=False)
    assert not [v for v in rep.violations if v.kind == "position"]
    np.testing.assert_allclose(traj(traj.t_end), g, atol=1e-9)
    np.testing.assert_allclose(traj(traj.t_end, 1), vf, atol=1e-9)
    assert direct.duration <= traj.duration <= 1.01 * direct.duration


def test_replace_passes_its_last_keyframe_at_the_velocities_given():
    robot = load_robot(ROBOT)                        # no jerk limits
    lt = LiveTrajectory(robot, 200.0, 0.5 * (robot.lower + robot.upper))
    a = np.array([0.2, -0.1, 0.1, 0.0, 0.1, 0.0])
    b = np.array([0.4, -0.2, 0.25, 0.1, 0.15, 0.0])
    vel = np.array([0.3, 0.0, 0.0, 0.0, -0.2, 0.0])
    lt.replace([{"positions": a}, {"positions": b, "velocities": vel}])
    traj = lt._pieces[-1].traj
    k = int(np.argmin(np.abs(traj.times - np.array(
        [t for t in traj.times if np.allclose(traj(t), b, atol=1e-9)][:1] or [np.nan]))))
    t_b = traj.times[k]
    np.testing.assert_allclose(traj(t_b), b, atol=1e-9)
    np.testing.assert_allclose(traj(t_b, 1), vel, atol=1e-9)
    np.testing.assert_allclose(traj(traj.t_end, 1), 0.0, atol=1e-12)   # braked after it
    with pytest.raises(InputError, match="only the last keyframe"):
        lt.replace([{"positions": a, "velocities": vel}, {"positions": b}])


def test_the_closed_form_limit_test_agrees_with_the_exact_checker():
    # online._beyond decides whether Ruckig's plan is retimed: it must see what the exact
    # checker sees (velocity, acceleration, jerk), on curves near and past the limits
    from trajgen.online import _beyond
    from trajgen.piecewise import PiecewiseCubic
    rng = np.random.default_rng(12)
    seen = {True: 0, False: 0}
    for _ in range(300):
        S, J = 4, 2
        c = rng.normal(0.0, 1.0, (S, 4, J))
        times = np.concatenate([[0.0], np.cumsum(rng.uniform(0.2, 1.0, S))])
        traj = PiecewiseCubic(times, c)
        t = np.linspace(0.0, traj.duration, 4001)
        vmax = np.abs(traj(t, 1)).max(axis=0) * rng.uniform(0.985, 1.3, J)
        amax = np.abs(traj(t, 2)).max(axis=0) * rng.uniform(0.985, 1.3, J)
        jmax = np.abs(6.0 * c[:, 3]).max(axis=0) * rng.uniform(0.985, 1.3, J)
        rep = check_trajectory(traj, None, None, vmax, amax, brackets=False, max_jerk=jmax)
        exact = any(v.kind in ("velocity", "acceleration", "jerk") for v in rep.hard)
        assert _beyond(traj, vmax, amax, jmax) == exact
        seen[exact] += 1
    assert min(seen.values()) > 30
