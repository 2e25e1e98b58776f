"""A robot that bounds jerk or acceleration jumps on any joint gets S-curves wherever
trajgen plans motion itself: the move-to-start of `trajgen run` and every live change,
not only untimed waypoints (joints without max_jerk at DEFAULT_JERK_PER_S x their
acceleration limit).  What was sent is proven by the run's own exact figures."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from test_live_jerk import RATE, Recorder, middle
from trajgen.check import check_trajectory
from trajgen.cli import main
from trajgen.live import LiveTrajectory
from trajgen.robot import DEFAULT_JERK_PER_S, load_robot

ROOT = Path(__file__).resolve().parents[1]
WX250S = ROOT / "configs" / "robots" / "wx250s.toml"


def _robot(tmp_path: Path, extra: str, first_only: bool = False) -> Path:
    text = WX250S.read_text().replace(
        'mjcf = "../../sim/models/wx250s.xml"',
        f'mjcf = "{(ROOT / "sim" / "models" / "wx250s.xml").as_posix()}"')
    text = re.sub(r"(max_acceleration = [0-9.]+[^\n]*\n)", r"\1" + extra + "\n", text,
                  count=1 if first_only else 0)
    path = tmp_path / "smooth.toml"
    path.write_text(text)
    return path


def _motion(tmp_path: Path, robot: Path) -> Path:
    path = tmp_path / "sweep.toml"
    path.write_text(f'robot = "{robot}"\nkind = "hermite"\nunits = "deg"\n' + "".join(
        f"[[keyframes]]\npositions = {row}\n" for row in
        ([0, 0, 0, 0, 0, 0], [30, 10, -20, 0, 30, 0], [30, 25, 0, 0, 40, 60])))
    return path


@pytest.mark.parametrize("extra", ["max_jerk = 4.0\nmax_acceleration_jump = 0.5",
                                   "max_acceleration_jump = 0.5"])
def test_the_move_to_start_of_a_run_keeps_the_jerk_and_jump_bounds(tmp_path, capsys, extra):
    robot_path = _robot(tmp_path, extra)
    robot = load_robot(robot_path)
    # (the servo alone: timed at the shipped limits, wrist_rotate needs 1.52 N m of its
    # 1.5, which the feed-forward refuses; issue 20 item 4 revisits those limits)
    code = main(["run", str(_motion(tmp_path, robot_path)), "--clock", "lockstep",
                 "--no-plot", "--initial", "0.5,0.3,0.2,0,0,0", "--json",
                 "--no-feedforward", "--log", str(tmp_path / "run.csv")])
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and out["stopped"] == "done", out["fault"]
    jerk = np.array([out["jerk"][n] for n in robot.joint_names])
    jump = np.array([out["acceleration_jump"][n] for n in robot.joint_names])
    assert (jerk <= robot.planning_jerk * (1 + 1e-9)).all(), jerk
    assert (jump <= 0.5 + 1e-9).all(), jump
    assert jerk.max() > 0                      # it moved, as S-curves


def test_a_robot_with_a_jump_bound_alone_plans_live_changes_jerk_limited(tmp_path):
    robot = load_robot(_robot(tmp_path, "max_acceleration_jump = 0.5", first_only=True))
    lt = LiveTrajectory(robot, RATE, 0.5 * (robot.lower + robot.upper))
    np.testing.assert_allclose(lt.jmax, DEFAULT_JERK_PER_S * robot.max_acceleration)
    rng = np.random.default_rng(3)
    rec = Recorder(lt)
    for _ in range(5):
        rec.change("move_to", middle(rng, robot))
        rec.run(int(rng.integers(10, 60)))
    rec.change("stop")
    rec.run(600)
    rep = check_trajectory(rec.stitched(), robot.lower, robot.upper, robot.max_velocity,
                           robot.max_acceleration, brackets=False, max_jerk=lt.jmax,
                           max_acceleration_jump=robot.max_acceleration_jump,
                           from_rest=True)
    assert rep.ok, rep.table()
    _, jump = lt.sent_jerk()
    assert max(jump.values()) < 1e-6
