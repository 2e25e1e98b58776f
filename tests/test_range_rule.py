"""The range rule (trajgen.range_rule): its margins against a hand computation on a
pendulum, every shipped robot config keeping it (a limit put back at the ctrlrange breaks
it), and the refusal it removes: a live goal at a joint limit that gravity loads outwards
asked for a setpoint beyond the servo's range (koch_v1_1 shoulder_lift -0.6022 rad
against its ctrlrange -0.6, vx300s elbow -1.7635 against -1.7628)."""

import dataclasses
import math
import re
from pathlib import Path

import numpy as np
import pytest

from test_torque_rule import B, F, IA, IYY, L, M, _live, pendulum
from trajgen.range_rule import HEADROOM, RangeModel, servo_range
from trajgen.robot import load_robot

ROOT = Path(__file__).resolve().parents[1]
ROBOTS = sorted((ROOT / "configs" / "robots").glob("*.toml"))
KP = 12.0          # the pendulum's <position kp>; its ctrlrange is its range [-1, 1]


def test_the_margins_on_a_pendulum_are_the_hand_computed_offsets(tmp_path):
    robot = pendulum(tmp_path, 2.0, 5.0)
    model = RangeModel(robot)
    b = model.mujoco()
    # the link is horizontal at 0; holding it at q takes -m g l cos q (qfrc_bias): at the
    # lower end -1 gravity pulls out of the range, at the upper end +1 into it
    hold = M * 9.81 * L * math.cos(1.0)
    assert model.out_lower[0] == pytest.approx(hold, rel=1e-9)
    assert model.out_upper[0] == pytest.approx(-hold, rel=1e-9)
    inertia = (M * L ** 2 + IYY + IA) * 5.0
    # the <joint>_ff motor carries the damping (gear = B): no velocity term on MuJoCo
    assert model.mujoco_velocity[0] == pytest.approx(0.0, abs=1e-12)
    assert b.margin_lower[0] == pytest.approx((hold + F + inertia) / KP, rel=1e-9)
    assert b.margin_upper[0] == pytest.approx(max(0.0, -hold + F + inertia) / KP, abs=1e-12)
    assert not b.ok_lower[0] and b.ok_upper[0]           # its lower limit is the ctrlrange
    lo, hi = b.allowed()
    assert lo[0] == pytest.approx(-1.0 + (1 + HEADROOM) * b.margin_lower[0], abs=1e-3)
    assert lo[0] >= -1.0 + (1 + HEADROOM) * b.margin_lower[0] and hi[0] == 1.0
    assert re.match(r"hinge lower -1 rad is within 0\.\d{4} rad .* ctrlrange -1: at most "
                    r"lower -0\.\d+$", b.breaches()[0])
    # on a bus: no velocity feed-forward (factory) and half a tick of rounding
    bus = model.dynamixel([-1.0], [1.0])
    c = B / KP
    assert bus.margin_lower[0] == pytest.approx(b.margin_lower[0] + c * c * 5.0 / 2
                                                + math.pi / 4096, rel=1e-9)


@pytest.mark.parametrize("config", ROBOTS, ids=[p.stem for p in ROBOTS])
def test_every_shipped_robot_keeps_its_range_rule(config):
    robot = load_robot(config)
    model = RangeModel(robot)
    b = model.mujoco()
    assert b.ok.all(), b.breaches()
    # on a bus: each servo's range in the config (its Min/Max Position Limit), which is
    # the MJCF's ctrlrange in Position mode (a multi-turn servo has none)
    bus = model.dynamixel()
    assert bus.ok.all(), bus.breaches()
    lo, hi = servo_range(robot)
    position = np.isfinite(lo)
    np.testing.assert_array_equal(lo[position], model.ctrlrange[0][position])
    np.testing.assert_array_equal(hi[position], model.ctrlrange[1][position])
    # a limit put back at the ctrlrange (the shipped limits before the rule) breaks it
    # wherever the offset there is not 0
    lo, hi = model.ctrlrange
    back = dataclasses.replace(robot, joints=tuple(
        dataclasses.replace(j, lower=float(lo[i]), upper=float(hi[i]))
        for i, j in enumerate(robot.joints)))
    again = RangeModel(back).mujoco()
    assert not again.ok_lower[again.margin_lower > 0].any()
    assert not again.ok_upper[again.margin_upper > 0].any()
    assert (again.margin_lower > 0).any()


def _at_limit(name: str, joint: str, others: dict[str, float], config: Path) -> np.ndarray:
    """The goal with ``joint`` at its lower limit in ``config`` and ``others`` set (rad),
    the rest at 0."""
    robot = load_robot(config)
    goal = np.zeros(robot.n_joints)
    for n, v in others.items():
        goal[robot.joint_names.index(n)] = v
    goal[robot.joint_names.index(joint)] = robot.lower[robot.joint_names.index(joint)]
    return goal


def _old_limit(tmp_path: Path, name: str, joint: str) -> Path:
    """A copy of the shipped config with ``joint``'s lower limit back at the ctrlrange."""
    shipped = ROOT / "configs" / "robots" / f"{name}.toml"
    robot = load_robot(shipped)
    lo = RangeModel(robot).ctrlrange[0][robot.joint_names.index(joint)]
    text = shipped.read_text().replace('mjcf = "../../sim/models/',
                                       f'mjcf = "{ROOT}/sim/models/')
    text, n = re.subn(rf'(name = "{joint}"\nlower = )\S+', rf"\g<1>{float(lo)!r}", text)
    assert n == 1
    (tmp_path / f"{name}.toml").write_text(text)
    return tmp_path / f"{name}.toml"


# a pose where gravity pulls the joint out of its range at its lower end
CASES = [("koch_v1_1", "shoulder_lift", {"elbow_flex": 0.5}),
         ("vx300s", "elbow", {"shoulder": 1.2})]


@pytest.mark.parametrize("name,joint,others", CASES, ids=[c[0] for c in CASES])
def test_a_live_goal_at_the_limit_is_reached_where_the_old_limit_was_refused(
        name, joint, others, tmp_path):
    shipped = ROOT / "configs" / "robots" / f"{name}.toml"
    robot = load_robot(shipped)
    j = robot.joint_names.index(joint)
    # at the new limit: accepted, reached, no fault (MuJoCo, feed-forward on)
    goal = _at_limit(name, joint, others, shipped)
    replies = _live(shipped, goal[None, :], robot.rate_hz, tmp_path)
    move = [r for r in replies if r.get("cmd") == "move_to"][0]
    assert move["ok"], move
    summary = replies[-1]
    assert summary["fault"] is None, summary["fault"]
    with open(tmp_path / "live.csv") as f:
        head = f.readline().strip().split(",")
        last = f.readlines()[-1].strip().split(",")
    measured = float(last[head.index(f"meas_{joint}")])
    assert measured == pytest.approx(robot.lower[j], abs=robot.joints[j].goal_tolerance)
    assert measured >= robot.lower[j] - 0.01     # held there, not sagged past the limit
    # at the old limit (the ctrlrange) the same goal is refused for the servo's range
    old = _old_limit(tmp_path, name, joint)
    goal_old = _at_limit(name, joint, others, old)
    replies = _live(old, goal_old[None, :], robot.rate_hz, tmp_path)
    move = [r for r in replies if r.get("cmd") == "move_to"][0]
    assert not move["ok"]
    assert re.search(rf"feed-forward: {joint} setpoint -\d\.\d{{4}} rad \(plan \+ offset\) "
                     rf"at t=\d+\.\d+ s after the switch is beyond its ctrlrange "
                     rf"{RangeModel(robot).ctrlrange[0][j]:.4f} rad",
                     move["error"]), move["error"]
