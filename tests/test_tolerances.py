"""Tracking tolerances (ros2_control joint_trajectory_controller's path, goal and goal-time
tolerances) on the real MuJoCo arm: a held-back arm faults on the path, an arm that
cannot settle faults on the goal time, a move-to-start that never arrives keeps the
motion from starting; margins in the summary; bad config and command-line values are bad
input (exit 2, one line)."""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path

import numpy as np
import pytest

import trajgen

from trajgen.backends.mujoco import MujocoBackend
from trajgen.cli import main
from trajgen.errors import ConfigError, InputError
from trajgen.log import FAULT, MOTION, MOVE_TO_START, SETTLE, TickLog
from trajgen.motion import load_motion
from trajgen.robot import (DEFAULT_GOAL_TIME, DEFAULT_GOAL_TOLERANCE,
                           DEFAULT_PATH_TOLERANCE, load_robot)
from trajgen.stream import Streamer

ROOT = Path(__file__).resolve().parents[1]
WAVE = ROOT / "configs" / "motions" / "wave_hello.toml"
ROBOT = ROOT / "configs" / "robots" / "wx250s.toml"


def run(capsys, *extra):
    """``trajgen run WAVE --json`` with ``extra``: (exit code, summary or None, stderr).
    Without the feed-forward: the tolerances are tested on the servo alone, which sags
    and lags (trajgen.feedforward would hold it on the plan)."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        code = main(["run", str(WAVE), "--json", "--quiet", "--no-plot", "--no-feedforward",
                     *map(str, extra)])
    out, err = capsys.readouterr()
    return code, (json.loads(out) if out.strip() else None), err


class Stops(MujocoBackend):
    """The real MuJoCo backend, noting each stop it applies (its policy)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.stops = []

    def stop(self):
        self.stops.append(self.stop_policy)
        return super().stop()


def stream(**kwargs):
    """wave_hello streamed on a :class:`Stops` arm; ``kwargs`` split between the backend
    (``position_p_gain``, ``stop_policy``) and the streamer."""
    motion = load_motion(WAVE)
    backend_keys = {"position_p_gain", "stop_policy"}
    arm = Stops(motion.robot, rate_hz=200, clock="lockstep", feedforward=False,
                **{k: v for k, v in kwargs.items() if k in backend_keys})
    traj = motion.trajectory
    r = motion.robot
    report = trajgen.check_overshoot(traj, lower=r.lower, upper=r.upper, max_velocity=r.max_velocity,
                             max_acceleration=r.max_acceleration)
    with arm:
        result = Streamer(arm, motion.robot,
                          **{k: v for k, v in kwargs.items() if k not in backend_keys}
                          ).run(traj, report)
    return arm, result


def test_the_shipped_config_sets_every_tolerance():
    robot = load_robot(ROBOT)
    text = ROBOT.read_text()
    assert text.count("path_tolerance =") == text.count("goal_tolerance =") == robot.n_joints
    assert "goal_time =" in text and robot.goal_time == 1.0
    assert (robot.path_tolerance > 0).all() and (robot.goal_tolerance > 0).all()


def test_a_clean_run_shows_each_joints_margins(capsys, tmp_path):
    code, summary, err = run(capsys, "--log", tmp_path / "log.npz")
    assert code == 0, err
    robot = load_robot(ROBOT)
    for j, name in enumerate(robot.joint_names):
        margin = summary["margin"][name]
        assert margin["path"] == pytest.approx(robot.path_tolerance[j]
                                               - summary["tracking"][name]["max"])
        assert 0 < margin["goal"] <= robot.goal_tolerance[j]
        assert summary["tolerance"]["joints"][name] == {
            "path": robot.path_tolerance[j], "goal": robot.goal_tolerance[j]}
    assert summary["tolerance"]["goal_time"] == robot.goal_time


def test_the_text_summary_has_margin_columns(capsys, tmp_path, monkeypatch):
    monkeypatch.setenv("COLUMNS", "200")          # one line per row
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        code = main(["run", str(WAVE), "--quiet", "--no-plot", "--log", str(tmp_path / "l.csv")])
    out = capsys.readouterr().out
    assert code == 0 and "path margin" in out and "goal margin" in out


def test_a_held_back_arm_faults_on_the_path_tolerance(capsys, tmp_path):
    """A weak loop (Position P Gain 130 of 800) sags 0.34 rad at the shoulder and trails
    further once the arm moves, past a 0.36 rad path tolerance; the goal tolerance is
    loosened so that the start is reached."""
    log = tmp_path / "log.npz"
    code, summary, err = run(capsys, "--option", "position_p_gain=130", "--goal-tolerance",
                             "0.7", "--path-tolerance", "0.36", "--log", log)
    assert code == 1 and summary["stopped"] == "fault"
    fault = summary["fault"]
    assert fault.startswith("path tolerance: shoulder ") and "(tolerance 0.36 rad)" in fault
    assert f"trajgen: fault: {fault}" in err
    t = float(fault.split("at t=")[1].split(" s")[0])
    error = float(fault.split("shoulder ")[1].split(" rad")[0])
    assert 0 < t < 6.0 and error >= 0.36     # (printed to 3 decimals)
    assert summary["margin"]["shoulder"]["path"] < 0
    rows = TickLog.load(log)
    assert rows["status"][-1] == FAULT and rows["phase"][-1] == MOTION


def test_the_path_fault_applies_the_stop_policy():
    arm, result = stream(position_p_gain=130, goal_tolerance=0.7, path_tolerance=0.36,
                         stop_policy="torque_off")
    assert result.stopped == "fault" and result.fault.startswith("path tolerance: shoulder")
    assert arm.stops[0] == "torque_off"
    rows = result.log.rows()
    k = len(rows["tick"]) - 1
    assert rows["status"][k] == FAULT and (rows["status"][:k] != FAULT).all()


def test_a_goal_the_arm_cannot_settle_in_faults_after_the_goal_time(capsys, tmp_path):
    """The shoulder sags about 0.05 rad under gravity: a 0.01 rad goal tolerance is never
    met, and after 0.25 s of holding the end pose the run faults."""
    log = tmp_path / "log.npz"
    code, summary, err = run(capsys, "--goal-tolerance", "0.01", "--goal-time", "0.25",
                             "--log", log)
    assert code == 1, err
    fault = summary["fault"]
    assert fault.startswith("goal tolerance: ") and "after the end of the motion" in fault
    assert "(goal_time 0.25 s, tolerance 0.01 rad)" in fault
    rows = TickLog.load(log)
    settle = rows["phase"] == SETTLE
    assert settle.sum() == 51 and rows["status"][-1] == FAULT    # 0.25 s at 200 Hz, + 1
    assert (rows["phase"][:-51] == MOTION).all()
    assert any(m["goal"] < 0 for m in summary["margin"].values())


def test_a_goal_reached_in_time_ends_the_run_at_once(capsys, tmp_path):
    arm, result = stream()
    rows = result.log.rows()
    assert result.stopped == "done" and (rows["phase"] == MOTION).all()
    assert result.goal_error is not None and (result.goal_error <= 0.15).all()


def test_a_move_to_start_that_never_arrives_faults_before_the_motion(capsys, tmp_path):
    """With Position P Gain 30 the arm cannot lift itself to the first keyframe: the
    move-to-start's goal is held for goal_time and the motion never starts.  (Its sag
    is beyond the shoulder's path tolerance from the first tick, which the path check
    of the move-to-start would catch first: a path tolerance of 3 rad leaves the goal.)"""
    log = tmp_path / "log.npz"
    code, summary, err = run(capsys, "--option", "position_p_gain=30", "--initial",
                             "0.3,0,0,0,0,0", "--goal-time", "0.5", "--log", log,
                             "--path-tolerance", "3")
    assert code == 1, err
    fault = summary["fault"]
    assert fault.startswith("move-to-start did not arrive: shoulder ")
    assert fault.endswith("the motion did not start") and "goal_time 0.5 s" in fault
    rows = TickLog.load(log)
    assert not (rows["phase"] == MOTION).any()
    assert (rows["phase"] == MOVE_TO_START).any() and (rows["phase"] == SETTLE).sum() == 101


def test_a_move_to_start_that_arrives_leaves_no_hold_rows_behind(tmp_path, capsys):
    log = tmp_path / "log.npz"
    code, summary, err = run(capsys, "--initial", "0.3,0,0,0,0,0", "--log", log)
    assert code == 0, err
    rows = TickLog.load(log)
    phase = rows["phase"]
    # move-to-start, then perhaps a few ticks of settling, then the motion to the end
    first_motion = int(np.flatnonzero(phase == MOTION)[0])
    assert (phase[first_motion:] == MOTION).all()
    assert (phase[:first_motion] != MOTION).all()
    assert (phase == SETTLE).sum() < 200             # arrived well within goal_time


def test_defaults_when_a_config_gives_none(tmp_path):
    text = ROBOT.read_text().replace('mjcf = "../../', f'mjcf = "{ROOT}/')
    text = "\n".join(line for line in text.splitlines()
                     if not line.startswith(("path_tolerance", "goal_tolerance", "goal_time")))
    path = tmp_path / "robot.toml"
    path.write_text(text)
    robot = load_robot(path)
    assert (robot.path_tolerance == DEFAULT_PATH_TOLERANCE).all()
    assert (robot.goal_tolerance == DEFAULT_GOAL_TOLERANCE).all()
    assert robot.goal_time == DEFAULT_GOAL_TIME


def _robot_with(tmp_path, old, new):
    text = ROBOT.read_text().replace('mjcf = "../../', f'mjcf = "{ROOT}/')
    assert old in text
    path = tmp_path / "robot.toml"
    path.write_text(text.replace(old, new, 1))
    return path


@pytest.mark.parametrize("old, new, key", [
    ("path_tolerance = 0.3", "path_tolerance = 0", "joints[0].path_tolerance"),
    ("path_tolerance = 0.4", "path_tolerance = -0.1", "joints[1].path_tolerance"),
    ("path_tolerance = 0.3", "path_tolerance = nan", "joints[0].path_tolerance"),
    ("path_tolerance = 0.3", 'path_tolerance = "0.3"', "joints[0].path_tolerance"),
    ("path_tolerance = 0.3", "path_tolerance = true", "joints[0].path_tolerance"),
    ("goal_tolerance = 0.1", "goal_tolerance = 0.0", "joints[0].goal_tolerance"),
    ("goal_tolerance = 0.1", "goal_tolerance = inf", "joints[0].goal_tolerance"),
    ("goal_tolerance = 0.1", "goal_tolerance = 11", "joints[0].goal_tolerance"),
    ("goal_time = 1.0", "goal_time = -1", "goal_time"),
    ("goal_time = 1.0", "goal_time = nan", "goal_time"),
    ("goal_time = 1.0", 'goal_time = "1 s"', "goal_time"),
    ("goal_time = 1.0", "goal_time = 1e9", "goal_time"),
])
def test_a_bad_tolerance_in_the_config_is_one_line_exit_2(tmp_path, capsys, old, new, key):
    robot = _robot_with(tmp_path, old, new)
    with pytest.raises(ConfigError) as info:
        load_robot(robot)
    assert info.value.key == key
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        code = main(["run", str(WAVE), "--robot", str(robot), "--quiet", "--no-plot",
                     "--log", str(tmp_path / "log.csv")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1, err
    assert err[0].startswith("trajgen: error: ") and f"{key} = " in err[0]
    assert "expected" in err[0] and not (tmp_path / "log.csv").exists()


@pytest.mark.parametrize("flag, value", [
    ("--path-tolerance", "0"), ("--path-tolerance", "-0.1"), ("--path-tolerance", "nan"),
    ("--path-tolerance", "inf"), ("--path-tolerance", "x"), ("--goal-tolerance", "0"),
    ("--goal-tolerance", "1e308"), ("--goal-time", "-1"), ("--goal-time", "nan"),
    ("--goal-time", "61"),
])
def test_a_bad_tolerance_on_the_command_line_is_one_line_exit_2(tmp_path, capsys, flag,
                                                                 value):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            code = main(["run", str(WAVE), "--quiet", "--no-plot", "--log",
                         str(tmp_path / "log.csv"), flag, value])
        except SystemExit as exc:            # argparse's own: not a number at all
            code = exc.code
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1, err
    assert err[0].startswith(("trajgen: error: ", "trajgen run: error: ")) and flag in err[0]
    assert not (tmp_path / "log.csv").exists()


def test_the_command_line_overrides_every_joint(capsys, tmp_path):
    code, summary, err = run(capsys, "--path-tolerance", "0.9", "--goal-tolerance", "0.2",
                             "--goal-time", "2", "--log", tmp_path / "log.csv")
    assert code == 0, err
    tolerance = summary["tolerance"]
    assert tolerance["goal_time"] == 2.0
    assert all(t == {"path": 0.9, "goal": 0.2} for t in tolerance["joints"].values())


def test_the_streamer_refuses_a_bad_tolerance():
    motion = load_motion(WAVE)
    arm = MujocoBackend(motion.robot, rate_hz=200, clock="lockstep")
    for kwargs in ({"path_tolerance": 0.0}, {"goal_tolerance": math.nan},
                   {"goal_time": -1.0}, {"path_tolerance": [0.1] * 5}):
        with pytest.raises((InputError, ValueError)):
            Streamer(arm, motion.robot, **kwargs)
