"""Robot configs: the keys of a user's own MJCF, servo modes and several buses.

Each bad config is refused with one line naming the file, the key, the value and what was
valid (exit 2 through the command line), before anything else happens.
"""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest

from trajgen.cli import main
from trajgen.errors import ConfigError, InputError
from trajgen.robot import DEFAULT_BUS, Robot, load_robot

ROOT = Path(__file__).resolve().parent.parent
WX250S = ROOT / "configs" / "robots" / "wx250s.toml"
MOTION = ROOT / "configs" / "motions" / "wave_hello.toml"


def _joint(name: str, *, bus: str | None = None, servo: str | None = None,
           extra: str = "") -> str:
    lines = [f'[[joints]]\nname = "{name}"\nlower = -1.0\nupper = 1.0\n'
             "max_velocity = 2.0\nmax_acceleration = 5.0\n"]
    if bus is not None:
        lines.append(f'bus = "{bus}"\n')
    if servo is not None:
        lines.append(f"servo = {{ {servo} }}\n")
    return "".join(lines) + extra


TWO_BUSES = textwrap.dedent("""\
    name = "pair"
    [model]
    mjcf = "pair.xml"
    joint_prefix = "left/"
    keyframe = "home"
    tool_site = "left/tool_tip"
    [buses.left]
    port = "/dev/ttyUSB0"
    baud = 1000000
    [buses.right]
    port = "/dev/ttyUSB1"
    baud = 57600
    """) + _joint("a", bus="left", servo='id = 1, model = "XM430-W350"') \
    + _joint("b", bus="right", servo='id = 1, model = "XM430-W350", '
             'mode = "current_position", goal_current = 300',
             extra='mjcf_joint = "right/a"\n')


#: TWO_BUSES's MJCF: joints left/a, right/a and left/c, each with a position actuator,
#: ranges [-2, 2] rad, three keyframes ("home" first), site left/tool_tip
PAIR_XML = """<mujoco>
  <compiler angle="radian"/>
  <worldbody>
    <body name="left">
      <joint name="left/a" type="hinge" axis="0 0 1" range="-2 2"/>
      <geom type="capsule" size="0.02" fromto="0 0 0 0.2 0 0" mass="0.3"/>
      <body name="left/c" pos="0.2 0 0">
        <joint name="left/c" type="hinge" axis="0 0 1" range="-2 2"/>
        <geom type="capsule" size="0.02" fromto="0 0 0 0.2 0 0" mass="0.2"/>
        <site name="left/tool_tip" pos="0.2 0 0"/>
      </body>
    </body>
    <body name="right" pos="0 0.5 0">
      <joint name="right/a" type="hinge" axis="0 0 1" range="-2 2"/>
      <geom type="capsule" size="0.02" fromto="0 0 0 0.2 0 0" mass="0.3"/>
    </body>
  </worldbody>
  <actuator>
    <position joint="left/a" kp="5"/><position joint="left/c" kp="5"/>
    <position joint="right/a" kp="5"/>
  </actuator>
  <keyframe><key name="home"/><key name="up" qpos="0.5 0 0"/><key name="down"/></keyframe>
</mujoco>"""


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "robot.toml"
    path.write_text(text)
    (tmp_path / "pair.xml").write_text(PAIR_XML)
    return path


def test_a_single_bus_config_has_one_bus_carrying_every_servo():
    robot = load_robot(WX250S)
    assert robot.bus_names == (DEFAULT_BUS,)
    assert robot.buses[0] == robot.bus
    assert robot.bus.port == "/dev/ttyDXL" and robot.bus.baud == 1_000_000
    assert robot.joints_on_bus(DEFAULT_BUS) == tuple(range(robot.n_joints))
    assert robot.mjcf_joint_names == robot.joint_names
    assert robot.keyframe is None and robot.tool_site == "tool_tip"
    assert all(j.servo.mode == "position" and j.servo.goal_current is None
               for j in robot.joints)


def test_several_buses_joint_map_and_modes_are_read(tmp_path):
    robot = load_robot(_write(tmp_path, TWO_BUSES))
    assert robot.bus_names == ("left", "right")
    assert robot.bus_named("right").baud == 57_600
    assert robot.bus.port is None and robot.bus.baud is None
    assert robot.joints_on_bus("left") == (0,) and robot.joints_on_bus("right") == (1,)
    # the same id on two buses is two servos
    assert [j.servo.id for j in robot.joints] == [1, 1]
    assert robot.mjcf_joint_names == ("left/a", "right/a")
    assert robot.keyframe == "home" and robot.tool_site == "left/tool_tip"
    assert robot.joints[1].servo.mode == "current_position"
    assert robot.joints[1].servo.goal_current == 300.0
    with pytest.raises(InputError, match="unknown bus.*'left', 'right'"):
        robot.bus_named("middle")


def test_a_keyframe_may_be_an_index(tmp_path):
    robot = load_robot(_write(tmp_path, TWO_BUSES.replace('keyframe = "home"',
                                                          "keyframe = 2")))
    assert robot.keyframe == 2


def test_a_robot_built_in_python_has_its_one_bus():
    robot = Robot.from_limits(["a", "b"], -1, 1, 1, 1)
    assert robot.buses == (robot.bus,)
    assert robot.joints_on_bus(DEFAULT_BUS) == ()     # no servos


BAD = [
    # (what to replace, with what, key in the message, words in the message)
    ('bus = "right"', 'bus = "left"', "joints[1].servo.id",
     "servo id listed twice on bus 'left'"),
    ('bus = "right"', 'bus = "middle"', "joints[1].bus", "no such bus"),
    ('bus = "right"\n', "", "joints[1].bus", "missing"),
    ("goal_current = 300", "goal_current = 0", "joints[1].servo.goal_current",
     "out of range"),
    ("goal_current = 300", "goal_current = nan", "joints[1].servo.goal_current",
     "not a goal current"),
    ('mode = "current_position", ', "", "joints[1].servo.goal_current",
     "needs mode 'current_position'"),
    (", goal_current = 300", "", "joints[1].servo.goal_current", "missing"),
    ('mode = "current_position"', 'mode = "velocity"', "joints[1].servo.mode",
     "unknown value"),
    ('"right/a"', '"left/a"', "joints[1].mjcf_joint", "mapped twice"),
    ('"right/a"', '""', "joints[1].mjcf_joint", "not an MJCF name"),
    ('keyframe = "home"', "keyframe = 1.5", "model.keyframe", "not a keyframe"),
    ('keyframe = "home"', "keyframe = -1", "model.keyframe", "not a keyframe"),
    ('keyframe = "home"', "keyframe = true", "model.keyframe", "not a keyframe"),
    ('tool_site = "left/tool_tip"', "tool_site = 3", "model.tool_site", "wrong type"),
    ('joint_prefix = "left/"', 'joint_prefix = "a\\tb"', "model.joint_prefix",
     "not printable"),
    ("[buses.right]", "[buses.'right arm']", "buses.right arm", "not a bus name"),
    ("[buses.left]", "[bus]\n[buses.left]", "bus", "[bus] and [buses] both given"),
    ("baud = 57600", "baud = 12", "buses.right.baud", "out of range"),
    ("[model]", 'mode = 1\n[model]', "mode", "unknown key"),
    # a servo's range (its Min/Max Position Limit) holds the joint's [-1, 1]
    ('id = 1, model = "XM430-W350" }', 'id = 1, model = "XM430-W350", range = [-0.5, 1.2] }',
     "joints[0].servo.range", "does not hold the joint's range [-1, 1] rad"),
    ('id = 1, model = "XM430-W350" }', 'id = 1, model = "XM430-W350", range = [1.2, -1.2] }',
     "joints[0].servo.range", "not a range"),
    ('id = 1, model = "XM430-W350" }', 'id = 1, model = "XM430-W350", range = [-1.2] }',
     "joints[0].servo.range", "not a range"),
    ('id = 1, model = "XM430-W350" }', 'id = 1, model = "XM430-W350", range = "wide" }',
     "joints[0].servo.range", "not a range"),
    ("goal_current = 300", "goal_current = 300, range = [-1.2, 1.2]",
     "joints[1].servo.range", "not used in mode 'current_position'"),
    ('id = 1, model = "XM430-W350" }', 'id = 1, model = "XM430-W350", range = [-1.2, 9e5] }',
     "joints[0].servo.offset", "outside the servo's"),
]


def test_a_servo_range_is_read_and_defaults_to_the_joint_range(tmp_path):
    robot = load_robot(_write(tmp_path, TWO_BUSES.replace(
        'id = 1, model = "XM430-W350" }', 'id = 1, model = "XM430-W350", range = [-1.2, 1.5] }',
        1)))
    assert robot.joints[0].servo.range == (-1.2, 1.5)
    assert robot.joints[1].servo.range is None


@pytest.mark.parametrize("old, new, key, words", BAD,
                         ids=[f"{b[2]}:{b[3]}" for b in BAD])
def test_a_bad_config_is_one_line_at_its_key(tmp_path, capsys, old, new, key, words):
    assert old in TWO_BUSES
    path = _write(tmp_path, TWO_BUSES.replace(old, new, 1))
    with pytest.raises(ConfigError) as info:
        load_robot(path)
    assert info.value.key == key and words in str(info.value)
    # the command line refuses it at exit 2 with the same one line, no traceback
    assert main(["check", str(MOTION), "--robot", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and str(path) in err and key in err and words in err


def test_an_empty_buses_table_is_refused(tmp_path):
    text = TWO_BUSES.split("[buses.left]")[0] + "[buses]\n" + _joint("a")
    with pytest.raises(ConfigError, match="no buses"):
        load_robot(_write(tmp_path, text))


def test_a_bus_on_a_joint_without_a_servo_is_refused(tmp_path):
    text = TWO_BUSES + _joint("c", bus="left")
    with pytest.raises(ConfigError) as info:
        load_robot(_write(tmp_path, text))
    assert info.value.key == "joints[2].bus" and "no servo" in str(info.value)


def test_a_joint_without_a_servo_needs_no_bus(tmp_path):
    robot = load_robot(_write(tmp_path, TWO_BUSES + _joint("c")))
    assert robot.joints[2].bus is None
    assert 2 not in robot.joints_on_bus("left") + robot.joints_on_bus("right")


def test_one_bus_named_bus_explicitly_is_the_single_bus(tmp_path):
    text = WX250S.read_text().replace('name = "waist"\n', 'name = "waist"\nbus = "bus"\n')
    path = _write(tmp_path, text.replace('"../../sim', f'"{ROOT}/sim'))
    assert load_robot(path).joints[0].bus == DEFAULT_BUS
    bad = _write(tmp_path, text.replace('bus = "bus"', 'bus = "left"'))
    with pytest.raises(ConfigError, match=r"no such bus.*\['bus'\].*leave bus out"):
        load_robot(bad)


def test_replacing_the_bus_of_a_single_bus_robot_replaces_its_one_bus():
    import dataclasses

    from trajgen.robot import Bus

    robot = load_robot(WX250S)
    moved = dataclasses.replace(robot, bus=Bus("/dev/ttyUSB3", 57_600))
    assert moved.buses == (moved.bus,) and moved.bus_named(DEFAULT_BUS).port == "/dev/ttyUSB3"


# ------------------------------------------------------------ max_jerk: accepted = planned
def _jerk_robot(tmp_path: Path, ratio: float, name: str = "jerk.toml") -> Path:
    """wx250s.toml with max_jerk = ratio x max_acceleration on every joint."""
    import re

    text = WX250S.read_text().replace("../../sim", str(ROOT / "sim"))
    text = re.sub(r"^max_acceleration = ([0-9.]+).*$",
                  lambda m: f"max_acceleration = {m.group(1)}\n"
                            f"max_jerk = {float(m.group(1)) * ratio!r}", text, flags=re.M)
    path = tmp_path / name
    path.write_text(text)
    return path


def _sweep(tmp_path: Path, robot: Path, n: int = 400, seed: int = 3) -> Path:
    """n untimed Hermite waypoints within +-40 deg: a jerk-limited plan of minutes."""
    import random

    rng = random.Random(seed)
    lines = [f'robot = "{robot}"', 'kind = "hermite"', 'units = "deg"']
    for _ in range(n):
        lines += ["[[keyframes]]", "positions = [%s]" % ", ".join(
            str(round(rng.uniform(-40, 40), 1)) for _ in range(6))]
    path = tmp_path / "sweep.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def test_a_max_jerk_no_plan_could_keep_is_refused_at_its_key(tmp_path, capsys):
    """max_jerk was accepted up to 1e12 while from about 1e7 (a million times the
    acceleration) every plan was refused, at "keyframes (max_jerk) = 'array of shape
    (6,)'".  Beyond MAX_JERK_PER_S x max_acceleration it is refused where it is written,
    with its value and the range; at the bound, a plan of minutes is proven continuous."""
    from trajgen.check import check_robot
    from trajgen.motion import load_motion
    from trajgen.robot import MAX_JERK_PER_S

    path = _jerk_robot(tmp_path, 1e7)
    a0 = float(load_robot(WX250S).max_acceleration[0])   # the waist's
    with pytest.raises(ConfigError) as info:
        load_robot(path)
    assert info.value.key == "joints[0].max_jerk" and info.value.value == a0 * 1e7
    assert f"(0, {a0 * 1000:g}] rad/s^3" in str(info.value)
    assert main(["check", str(_sweep(tmp_path, path, n=3))]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and f"joints[0].max_jerk = {a0 * 1e7!r}" in err
    assert "array of shape" not in err and "keyframes (max_jerk)" not in err
    at_bound = _jerk_robot(tmp_path, MAX_JERK_PER_S, "bound.toml")
    motion = load_motion(_sweep(tmp_path, at_bound))
    assert motion.trajectory.duration > 120.0
    report = check_robot(motion.trajectory, motion.robot, from_rest=True,
                         max_acceleration_jump=0.0)
    assert report.ok, report.table()


def test_a_planner_refusing_the_robot_limits_names_the_robot_config_key(tmp_path):
    """The planner's "limits too far apart in scale" names the robot config's key and
    value, not the motion file's keyframes and an array's shape."""
    import numpy as np

    from trajgen import hermite
    from trajgen.motion import _at_robot_limit
    from trajgen.timing import _prove_continuous

    robot = load_robot(_jerk_robot(tmp_path, 100.0))
    broken = hermite([0.0, 1.0, 2.0], np.array([[0.0], [0.5], [1.0]]),
                     np.array([[0.0], [0.5], [0.0]]))    # acceleration jumps at t = 1
    with pytest.raises(InputError) as info:
        _prove_continuous(broken, robot.max_velocity, robot.max_acceleration,
                          robot.max_jerk)
    assert info.value.key == "max_jerk" and "array of shape" in str(info.value)
    moved = _at_robot_limit(info.value, robot)
    assert moved.file == str(robot.path) and moved.key == "joints[0].max_jerk"
    a0 = float(robot.max_acceleration[0])                # the waist's
    assert moved.value == a0 * 100 and "array of shape" not in str(moved)
    assert "joint 'waist'" in str(moved) and f"max_jerk {a0 * 100:g}" in str(moved)


def test_live_plans_every_change_at_the_largest_accepted_jerk(tmp_path):
    """At 1e8 rad/s^3 (accepted then) live refused every move_to and replace and took
    only stop; at the largest jerk now accepted each of them is planned."""
    import json
    import os
    import subprocess
    import sys

    from trajgen.robot import MAX_JERK_PER_S

    robot = _jerk_robot(tmp_path, MAX_JERK_PER_S)
    commands = [{"cmd": "move_to", "positions": [0.3, 0, 0, 0, 0, 0]},
                {"cmd": "wait", "ticks": 100},
                {"cmd": "replace", "keyframes": [{"positions": [-0.2, 0.1, 0, 0, 0, 0]},
                                                 {"positions": [0.1, 0, 0, 0, 0, 0]}]},
                {"cmd": "wait", "ticks": 30},
                {"cmd": "move_to", "positions": [0.5, 0.2, 0.1, 0, 0, 0]},
                {"cmd": "wait", "ticks": 300}, {"cmd": "stop"}, {"cmd": "quit"}]
    env = dict(os.environ, PYTHONPATH=str(ROOT), MUJOCO_GL="egl")
    proc = subprocess.run([sys.executable, "-m", "trajgen", "live", str(robot), "--clock",
                           "lockstep", "--log", str(tmp_path / "live.csv")],
                          input="".join(json.dumps(c) + "\n" for c in commands), env=env,
                          capture_output=True, text=True, timeout=120, cwd=tmp_path)
    replies = [json.loads(line) for line in proc.stdout.splitlines()]
    answers = [r for r in replies if r.get("event") != "summary"]
    assert [r["cmd"] for r in answers] == [c["cmd"] for c in commands], proc.stderr
    assert all(r["ok"] for r in answers), [r for r in answers if not r["ok"]]
    assert proc.returncode == 0, proc.stderr
