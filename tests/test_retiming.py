"""retime (and `trajgen check --retime`): the least stretch that makes a timed motion
meet its velocity / acceleration limits; motion files without times."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

import trajgen
from trajgen.cli import main
from trajgen.errors import InputError
from trajgen.check import check_overshoot, check_robot
from trajgen.motion import load_motion, retime_motion
from trajgen.robot import load_robot
from trajgen.retiming import retime, segment_stretch

ROOT = Path(__file__).resolve().parents[1]
ROBOT = ROOT / "configs" / "robots" / "wx250s.toml"
MOTIONS = sorted((ROOT / "configs" / "motions").glob("*.toml"))

FAST = f"""
robot = "{ROBOT}"
kind = "catmull_rom"
units = "deg"
[[keyframes]]
time = 0.0
positions = [0, 0, 0, 0, 0, 0]
[[keyframes]]
time = 0.3
positions = [40, -20, 30, 0, 20, 10]
[[keyframes]]
time = 0.5
positions = [50, -25, 20, 0, 25, 10]
[[keyframes]]
time = 2.0
positions = [-30, 10, -20, 10, 0, 0]
[[keyframes]]
time = 3.0
positions = [-30, 10, -20, 10, 10, 0]
"""

UNTIMED = f"""
robot = "{ROBOT}"
kind = "{{kind}}"
units = "deg"
{{extra}}
[[keyframes]]
positions = [0, 0, 0, 0, 0, 0]
[[keyframes]]
positions = [40, -20, 30, 0, 20, 10]
[[keyframes]]
positions = [40, -20, 30, 0, 20, 10]
[[keyframes]]
positions = [-30, 10, -20, 10, 0, 0]
"""


@pytest.fixture
def robot():
    return load_robot(ROBOT)


def write(tmp_path, text, name="m.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def hard_velocity_acceleration(traj, robot):
    rep = check_robot(traj, robot)
    return rep.count("velocity") + rep.count("acceleration")


def test_retime_fixes_a_too_fast_motion_and_keeps_its_keyframes(tmp_path, robot):
    motion = load_motion(write(tmp_path, FAST))
    assert hard_velocity_acceleration(motion.trajectory, robot) > 0
    before = segment_stretch(motion.trajectory, robot.max_velocity,
                              robot.max_acceleration)
    r, retimed = retime_motion(motion)
    assert r.report.count("velocity") == r.report.count("acceleration") == 0
    assert hard_velocity_acceleration(retimed.trajectory, robot) == 0
    np.testing.assert_allclose(r.trajectory(r.new_times), motion.positions, atol=1e-12)
    assert np.all(r.stretch >= 1.0) and r.changed
    # Only the violating segments (and, through the Catmull-Rom tangents, at most their
    # neighbours) are stretched; the last segment was far inside its limits.
    assert np.all(before[r.stretch > 1.0 + 1e-12] > 0.7)
    assert r.stretch[-1] == 1.0
    # Slowest-necessary: some segment is exactly at a limit afterwards.
    after = segment_stretch(r.trajectory, robot.max_velocity, robot.max_acceleration)
    assert np.isclose(after[r.stretch > 1.0].max(), 1.0, rtol=1e-9)
    assert retimed.times.tolist() == r.new_times.tolist()


def test_an_isolated_segment_is_stretched_by_the_exact_factor():
    # Linear segments: velocity = slope, so stretching by peak/vmax is exact in one step.
    traj = trajgen.linear([0.0, 1.0, 1.5, 3.0], [[0.0], [1.0], [3.0], [3.5]])
    r = retime(traj, max_velocity=2.0, max_acceleration=1.0)
    np.testing.assert_allclose(r.stretch, [1.0, 2.0, 1.0], rtol=1e-9)
    np.testing.assert_allclose(r.new_times, [0.0, 1.0, 2.0, 3.5], rtol=1e-9)


def test_hermite_keyframe_velocities_scale_with_their_segments(robot):
    t = np.array([0.0, 0.2, 1.5])
    p = np.array([[0.0] * 6, [0.6] * 6, [0.9] * 6])
    v = np.array([[0.0] * 6, [1.0] * 6, [0.0] * 6])
    traj = trajgen.hermite(t, p, v)
    assert hard_velocity_acceleration(traj, robot) > 0
    r = retime(traj, robot)
    assert r.report.count("velocity") == r.report.count("acceleration") == 0
    assert r.stretch[0] > 1.0
    # the shared keyframe's velocity is divided by the larger adjacent stretch
    np.testing.assert_allclose(r.velocities[1], 1.0 / r.stretch.max(), rtol=1e-9)


def test_a_keyframe_velocity_above_the_limit_is_slowed_with_its_segment():
    traj = trajgen.hermite([0, 1, 2], [[0.0], [1.0], [1.5]], [[0.0], [9.0], [0.0]])
    r = retime(traj, max_velocity=3.0, max_acceleration=5.0)
    assert r.report.count("velocity") == r.report.count("acceleration") == 0
    assert abs(r.velocities[1, 0]) <= 3.0 + 1e-9          # the checker's slack


def test_retime_of_a_planned_motion_keeps_its_short_pieces_exact():
    # A planned Hermite trajectory has switch knots microseconds apart; rebuilding
    # those pieces through p1 - p0 would turn rounding into huge accelerations.
    wp = np.random.default_rng(0).uniform(-1, 1, size=(40, 6))
    amax = np.array([8, 6, 6, 10, 10, 12.0])
    planned = trajgen.plan_times(wp, 3.14, amax, "hermite")
    assert np.diff(planned.times).min() < 1e-6
    r = retime(planned, max_velocity=3.14, max_acceleration=amax)
    assert not r.changed and np.array_equal(r.trajectory.coeffs, planned.coeffs)
    slower = retime(planned, max_velocity=2.5, max_acceleration=amax)
    assert slower.report.count("velocity") == slower.report.count("acceleration") == 0
    assert slower.trajectory.duration <= 3.14 / 2.5 * planned.duration * (1 + 1e-9)


def test_retime_of_a_periodic_catmull_rom_loop(robot):
    t = np.array([0.0, 0.3, 0.6, 0.9])
    p = np.array([[0.0] * 6, [0.8] * 6, [-0.5] * 6, [0.0] * 6])
    traj = trajgen.catmull_rom(t, p, "loop")
    r = retime(traj, robot)
    assert r.trajectory.periodic
    assert r.report.count("velocity") == r.report.count("acceleration") == 0


@pytest.mark.parametrize("path", MOTIONS, ids=lambda p: p.stem)
def test_example_motions_within_limits_are_left_alone(path):
    motion = load_motion(path)
    r, retimed = retime_motion(motion)
    # None of the examples breaks a velocity or acceleration limit (their violations
    # are bracket / position ones, which timing does not touch): nothing is stretched.
    assert not r.changed and retimed.trajectory is motion.trajectory
    assert r.new_times.tolist() == motion.times.tolist()
    assert r.report.count("velocity") == r.report.count("acceleration") == 0


def test_compressed_example_motion_is_retimed(robot):
    motion = load_motion(ROOT / "configs" / "motions" / "wave_overshoot.toml")
    fast = trajgen.catmull_rom(motion.times * 0.3, motion.positions)
    assert hard_velocity_acceleration(fast, robot) > 0
    r = retime(fast, robot)
    assert hard_velocity_acceleration(r.trajectory, robot) == 0
    assert r.trajectory.duration <= motion.trajectory.duration / 0.3


def test_retime_bad_input(robot):
    with pytest.raises(InputError) as exc:
        retime("not a trajectory", robot)
    assert exc.value.key == "traj"
    traj = trajgen.linear([0, 1], [[0.0], [1.0]])
    with pytest.raises(InputError) as exc:
        retime(traj)
    assert exc.value.key == "robot"
    with pytest.raises(InputError) as exc:
        retime(traj, max_velocity=-1.0, max_acceleration=1.0)
    assert exc.value.key == "max_velocity[0]"


# ------------------------------------------------------------------ motion files
@pytest.mark.parametrize("kind", ["catmull_rom", "hermite"])
def test_motion_without_times_is_planned_from_the_robot_limits(tmp_path, robot, kind):
    m = load_motion(write(tmp_path, UNTIMED.format(kind=kind, extra="hold = 0.75")))
    rep = check_overshoot(m.trajectory, robot.lower, robot.upper, robot.max_velocity,
                          robot.max_acceleration)
    assert rep.count("velocity") == rep.count("acceleration") == 0
    assert m.times.size == 4 and np.isclose(m.times[2] - m.times[1], 0.75)
    np.testing.assert_allclose(m.trajectory(m.times), m.positions, atol=1e-12)
    slow = load_motion(write(tmp_path, UNTIMED.format(kind=kind, extra="speed = 0.5"),
                             "slow.toml"))
    full = load_motion(write(tmp_path, UNTIMED.format(kind=kind, extra=""), "full.toml"))
    moving = full.trajectory.duration - 0.5             # default hold: 0.5 s
    assert np.isclose(slow.trajectory.duration, 2 * moving + 0.5, rtol=1e-9)
    cli = load_motion(write(tmp_path, UNTIMED.format(kind=kind, extra="speed = 0.5"),
                            "cli.toml"), speed=1.0)
    assert np.isclose(cli.trajectory.duration, full.trajectory.duration)


def test_retime_of_a_planned_motion_file_reports_its_keyframes(tmp_path, robot):
    m = load_motion(write(tmp_path, UNTIMED.format(kind="hermite", extra="")))
    assert m.trajectory.times.size > m.times.size            # switch knots
    r, _ = retime_motion(m)
    assert not r.changed and r.old_times.tolist() == m.times.tolist()
    assert r.stretch.tolist() == [1.0] * 3 and r.velocities.shape == (4, 6)
    slower = dataclasses.replace(robot, joints=tuple(dataclasses.replace(j, max_velocity=1.0)
                                                     for j in robot.joints))
    slow, _ = retime_motion(dataclasses.replace(m, robot=slower))
    assert slow.changed and slow.new_times.size == 4
    assert slow.report.count("velocity") == slow.report.count("acceleration") == 0
    np.testing.assert_allclose(slow.trajectory(slow.new_times), m.positions, atol=1e-12)


@pytest.mark.parametrize("extra, kind, key", [
    ("speed = 1.5", "hermite", "speed"),
    ("speed = 0", "catmull_rom", "speed"),
    ("hold = -1", "hermite", "hold"),
    ("", "monotone", "keyframes"),
    ('ends = "natural"', "catmull_rom", "keyframes"),
])
def test_bad_untimed_motion_files_exit_2_with_one_line(tmp_path, capsys, extra, kind, key):
    path = write(tmp_path, UNTIMED.format(kind=kind, extra=extra))
    assert main(["check", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and str(path) in err and key in err


def test_untimed_waypoint_outside_joint_limits_exits_2(tmp_path, capsys):
    text = UNTIMED.format(kind="hermite", extra="").replace("[40, -20, 30", "[40, -20, 95")
    assert main(["check", str(write(tmp_path, text))]) == 2
    err = capsys.readouterr().err
    assert "outside the joint limits of elbow" in err and "positions[1][2]" in err


@pytest.mark.parametrize("name", ["wave_hello", "wave_overshoot", "pick_and_place",
                                  "c2_reach", "bimanual_mirror"])
def test_speed_stretches_a_timed_motion_exactly(name):
    """--speed S on timed keyframes: the same path, every time from the first times 1 / S:
    positions equal at the stretched times, velocities x S, accelerations x S^2, and the
    curve is timing.stretch's, coefficient by coefficient."""
    path = ROOT / "configs" / "motions" / f"{name}.toml"
    full, slow = load_motion(path), load_motion(path, speed=0.4)
    assert full.time_speed is None and slow.time_speed == 0.4 and slow.timed
    f = 1 / 0.4
    t0 = full.times[0]
    np.testing.assert_array_equal(slow.times, t0 + (full.times - t0) * f)
    assert slow.trajectory.duration == pytest.approx(full.trajectory.duration * f, rel=1e-15)
    ref = trajgen.timing.stretch(full.trajectory, f)
    np.testing.assert_array_equal(slow.trajectory.coeffs, ref.coeffs)
    ts = np.linspace(0.0, full.trajectory.duration, 97)
    for d, power in ((0, 0), (1, 1), (2, 2)):
        np.testing.assert_allclose(slow.trajectory(t0 + (ts - t0) * f, derivative=d)
                                   * f ** power, full.trajectory(ts, derivative=d),
                                   rtol=1e-12, atol=1e-12)
    if full.velocities is not None:
        np.testing.assert_allclose(slow.velocities * f, full.velocities, rtol=1e-15)


def test_speed_on_the_command_line_slows_a_timed_motion(tmp_path, capsys):
    path = write(tmp_path, FAST)
    assert main(["check", str(path), "--json"]) == 1        # too fast for the elbow
    fast = json.loads(capsys.readouterr().out)
    assert any(v["kind"] == "acceleration" for v in fast["violations"])
    assert main(["check", str(path), "--speed", "0.3", "--json"]) == 1   # brackets remain
    slow = json.loads(capsys.readouterr().out)
    assert not [v for v in slow["violations"] if v["kind"] in ("velocity", "acceleration")]
    out = tmp_path / "slow.toml"                # the stretch is a file: its times written
    assert main(["check", str(path), "--speed", "0.3", "--repair", "--write", str(out)]) == 0
    capsys.readouterr()
    written = load_motion(out)
    np.testing.assert_allclose(written.times, [0.0, 1.0, 5 / 3, 20 / 3, 10.0], rtol=1e-12)
    assert main(["check", str(out)]) == 0


@pytest.mark.parametrize("speed, needle", [("0", "(0, 1]"), ("1.5", "(0, 1]"),
                                           ("nan", "(0, 1]"), ("1e-9", "one day")])
def test_a_bad_speed_on_a_timed_motion_is_one_line_exit_2(tmp_path, capsys, speed, needle):
    assert main(["check", str(write(tmp_path, FAST)), "--speed", speed]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "--speed" in err and needle in err


def test_the_files_speed_key_still_only_times_untimed_keyframes(tmp_path, capsys):
    path = write(tmp_path, FAST.replace('units = "deg"', 'units = "deg"\nspeed = 0.5'))
    assert main(["check", str(path)]) == 2
    err = capsys.readouterr().err
    assert "speed" in err and "--speed" in err and str(path) in err


# ------------------------------------------------------------------ CLI
def test_check_retime_prints_old_and_new_times(tmp_path, capsys):
    path = write(tmp_path, FAST)
    assert main(["check", str(path)]) == 1
    capsys.readouterr()
    code = main(["check", str(path), "--retime"])
    out = capsys.readouterr().out
    assert "old time s" in out and "new time s" in out and "before retiming" in out
    assert code == 1                                     # brackets are still overshot
    assert "velocity " not in out.split("after:")[1]
    code = main(["check", str(path), "--retime", "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert {"ok", "violations", "retimed", "before"} <= doc.keys()
    assert not [v for v in doc["violations"] if v["kind"] in ("velocity", "acceleration")]
    assert any(v["kind"] == "acceleration" for v in doc["before"]["violations"])
    assert len(doc["retimed"]["old_times"]) == len(doc["retimed"]["new_times"]) == 5


def test_check_retime_and_repair_together(tmp_path, capsys):
    # Repair limits tangents, which raised the elbow's acceleration past its limit again;
    # the repaired curve is retimed once more, keeping its tangents: clean.
    code = main(["check", str(write(tmp_path, FAST)), "--retime", "--repair"])
    out = capsys.readouterr().out
    assert "before retiming" in out and "repaired 5 keyframe tangents" in out
    assert out.rstrip().endswith("checked (bracket, position, velocity, acceleration, "
                                 "velocity_jump)") and code == 0


def test_untimed_motion_checks_clean(tmp_path, capsys):
    path = write(tmp_path, UNTIMED.format(kind="hermite", extra=""))
    assert main(["check", str(path)]) == 0
    assert main(["check", str(path), "--speed", "0.5", "--json"]) == 0


def test_retime_of_a_clamped_curve_still_starts_and_ends_at_rest():
    # The end velocity of a clamped curve is zero only to rounding (it is evaluated from
    # the last cubic); retime read that as natural ends and the retimed curve started and
    # stopped in motion.
    t = np.array([0.0, 0.3, 0.7, 1.0])
    p = np.array([[0.0], [1.3], [0.4], [1.7]])
    traj = trajgen.catmull_rom(t, p)
    assert traj.velocities_in[-1, 0] != 0.0 and check_overshoot(traj).count("velocity_jump") == 0
    out = retime(traj, max_velocity=2.0, max_acceleration=5.0)
    assert out.changed
    report = check_overshoot(out.trajectory, None, None, 2.0, 5.0)
    assert report.hard_ok and report.count("velocity_jump") == 0
    np.testing.assert_allclose(out.trajectory.velocities_out[0], 0.0, atol=1e-12)
    np.testing.assert_allclose(out.trajectory.velocities_in[-1], 0.0, atol=1e-9)


def test_retime_settles_tight_where_coupled_tangents_oscillate():
    # The plain step h <- max(old h, h * factor) flipped between a too-short and a slack
    # duration here and stopped on the slack one (factor 0.64: far from the
    # slowest-necessary change); every stretched segment must end exactly tight.
    traj = trajgen.catmull_rom(
        np.array([0.14968107537721667, 0.8032221467658156, 1.0161253246560917]),
        np.array([[0.9011780861270188], [0.48978072242948373], [0.21288065724861616]]),
        "natural")
    vmax, amax = 1.270528158158357, 3.1386568361365423
    out = retime(traj, max_velocity=vmax, max_acceleration=amax)
    # natural ends start and stop moving (velocity jumps from rest); the limits hold
    assert out.changed and out.report.count("velocity") == out.report.count("acceleration") == 0
    f = segment_stretch(out.trajectory, vmax, amax)
    assert np.all(f[out.stretch > 1.0] > 1.0 - 1e-6), (f, out.stretch)


def test_retiming_a_repaired_curve_keeps_the_repair():
    # The repaired curve still said kind "catmull_rom", so retime rebuilt Catmull-Rom
    # tangents from the new times and the bracket overshoot came back.
    t = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    p = np.array([[0.0], [1.0], [1.1], [0.0], [0.5]])
    repaired, changes = trajgen.repair_overshoot(trajgen.catmull_rom(t, p))
    assert changes and check_overshoot(repaired).ok
    out = retime(repaired, max_velocity=0.5, max_acceleration=0.5)
    assert out.changed
    assert check_overshoot(out.trajectory, None, None, 0.5, 0.5).ok


# ---------------------------------------------------------------------------- jump bounds
def _robot_with_jump(tmp_path, bound, velocity=None):
    """wx250s.toml with max_acceleration_jump = bound on every joint (and, when given,
    max_velocity = velocity), its MJCF path made absolute so the copy loads."""
    import re
    text = re.sub(r'mjcf = "([^"]+)"',
                  lambda m: f'mjcf = "{(ROBOT.parent / m.group(1)).resolve()}"',
                  ROBOT.read_text())
    text = text.replace("[[joints]]\n", f"[[joints]]\nmax_acceleration_jump = {bound}\n")
    if velocity is not None:
        text = re.sub(r"max_velocity = [0-9.]+", f"max_velocity = {velocity}", text)
    path = tmp_path / "robot.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize("kind", ["catmull_rom", "hermite", "c2"])
def test_retime_stretches_acceleration_jumps_down_to_their_bound(kind):
    # A stretch by s divides the jumps by s^2 as it does the accelerations: retime took
    # no bound on them and left every jump in place.
    rng = np.random.default_rng(4)
    t = np.cumsum(rng.uniform(0.3, 1.0, 8)) - 0.3
    p = rng.normal(size=(8, 3))
    traj = trajgen.splines.build(kind, t, p, velocities=rng.normal(size=(8, 3)))
    bound = np.array([0.5, 2.0, np.inf])
    before = check_overshoot(traj, brackets=False, max_acceleration_jump=bound)
    assert before.count("acceleration_jump")
    out = retime(traj, max_velocity=100.0, max_acceleration=100.0,
                 max_acceleration_jump=bound)
    assert out.changed and out.report.count("acceleration_jump") == 0, out.report.table()
    after = check_overshoot(out.trajectory, brackets=False,
                            max_acceleration_jump=bound * (1 - 1e-6))
    assert after.count("acceleration_jump")          # tight: not stretched for nothing
    np.testing.assert_allclose(out.trajectory(out.new_times), p, atol=1e-9)


def test_check_retime_meets_a_jump_bound_and_plain_check_names_it(tmp_path, capsys):
    path = _robot_with_jump(tmp_path, 2.0)
    wave = ROOT / "configs" / "motions" / "wave_hello.toml"
    assert main(["check", str(wave), "--robot", str(path), "--json"]) == 1
    out = json.loads(capsys.readouterr().out)
    assert "--retime makes it pass" in out["refusal"]     # it said no flag helps
    assert main(["check", str(wave), "--robot", str(path), "--retime", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["ok"] and out["before"]["violations"] and out["refusal"] is None


@pytest.mark.parametrize("bound, velocity", [(0.0, None), (2.0, 1e-5)])
def test_a_retime_past_a_day_is_refused_as_a_violation_not_as_bad_input(tmp_path, capsys,
                                                                       bound, velocity):
    # A jump bound of 0 asks any curve that jumps for an endless stretch, a velocity
    # limit of 1e-5 rad/s a stretch of days: the advice search and --retime itself then
    # exited 2 with "motion too long", as if the motion file were bad.
    path = _robot_with_jump(tmp_path, bound, velocity)
    wave = ROOT / "configs" / "motions" / "wave_hello.toml"
    for extra in ([], ["--retime"]):
        assert main(["check", str(wave), "--robot", str(path), "--json", *extra]) == 1
        out = json.loads(capsys.readouterr().out)
        assert not out["ok"] and "no flag makes it pass" in out["refusal"]
        said = "--retime cannot make it pass: retimed, motion too long"
        assert (said in out["refusal"]) == bool(extra)
    assert main(["run", str(wave), "--robot", str(path), "--retime", "--backend", "mujoco",
                 "--clock", "lockstep"]) == 1
    err = capsys.readouterr().err
    assert "refusing to run" in err and "--retime cannot make it pass" in err
