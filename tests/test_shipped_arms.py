"""The shipped arms (configs/robots/*.toml with their MJCF and example motion): each
example checks clean and runs on MuJoCo within every joint's tolerances; each MJCF
compiles, has the tool site and the "home" keyframe, declares the Position P Gain its kp
stand for, and holds the config's joint limits; servo models are known to the backend and
ids unique per bus; a single-bus arm's example streams through dynamixel-sdk to its
emulated chain within its tolerances."""

from __future__ import annotations

import json
import subprocess
import sys
import warnings
from pathlib import Path

import mujoco
import numpy as np
import pytest

from sim.dynamixel.control_table import get_model as emulated_model
from trajgen.backends.dynamixel.tables import MODELS
from trajgen.cli import main
from trajgen.gate import pass_gate
from trajgen.commands.emulate import chain_for_robot
from trajgen.motion import load_motion
from trajgen.robot import load_robot

ROOT = Path(__file__).resolve().parents[1]
ROBOTS = ROOT / "configs" / "robots"
MOTIONS = ROOT / "configs" / "motions"

#: Every shipped robot config and its example motion
SHIPPED = {
    "wx250s": "wave_hello.toml",
    "vx300s": "vx300s_reach.toml",
    "koch_v1_1": "koch_pick.toml",
    "open_manipulator_x": "omx_wave.toml",
    "aloha_vx300s": "bimanual_mirror.toml",
    "wx250s_smooth": "c2_reach.toml",         # the WidowX with jerk limits: a c2 motion
}
#: A Bus Watchdog a loaded machine's pauses do not fire (the default is 100 ms): these
#: tests are of tracking, not of the watchdog
WATCHDOG = ("--option", "watchdog_ms=1000")
#: The XM430-W350's kp at the factory Position P Gain (sim/models/wx250s.xml) and its stall torque
XM430_KP, XM430_STALL = 21.1, 4.1


def _robot(name):
    return load_robot(ROBOTS / f"{name}.toml")


def test_every_robot_config_is_in_the_list():
    assert sorted(p.stem for p in ROBOTS.glob("*.toml")) == sorted(SHIPPED)


def _cli(capsys, *args):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        code = main([*map(str, args)])
    out, err = capsys.readouterr()
    return code, json.loads(out), err


@pytest.mark.parametrize("name", SHIPPED)
def test_the_example_checks_clean(name, capsys):
    motion = MOTIONS / SHIPPED[name]
    assert load_motion(motion).robot.name == name
    code, report, _ = _cli(capsys, "check", motion, "--json")
    assert code == 0 and report["ok"] and report["violations"] == []


@pytest.mark.parametrize("name", SHIPPED)
@pytest.mark.parametrize("feedforward", [True, False], ids=["feedforward", "servo_alone"])
def test_the_example_runs_on_mujoco_within_its_tolerances(name, capsys, tmp_path,
                                                          feedforward):
    robot = _robot(name)
    code, summary, err = _cli(capsys, "run", MOTIONS / SHIPPED[name], "--backend", "mujoco",
                              "--clock", "lockstep", "--json", "--quiet", "--no-plot",
                              "--log", tmp_path / "run.csv",
                              *(() if feedforward else ("--no-feedforward",)))
    assert code == 0, err
    assert summary["stopped"] == "done" and summary["fault"] is None
    assert set(summary["margin"]) == set(robot.joint_names)
    for joint in robot.joints:
        margin = summary["margin"][joint.name]
        assert margin["path"] > 0 and margin["goal"] > 0, (joint.name, margin)
        # nor so loose that they would pass anything: within 10x of what the joint trails
        # by (or of 0.03 rad, for a joint that hardly moves) without the feed-forward, the
        # arm the shipped tolerances were set for
        tracked = summary["tracking"][joint.name]["max"]
        if not feedforward:
            assert joint.path_tolerance <= 10 * max(tracked, 0.03), (joint.name, tracked)


def _model(name):
    robot = _robot(name)
    return robot, mujoco.MjModel.from_xml_path(str(robot.mjcf))


@pytest.mark.parametrize("name", SHIPPED)
def test_the_mjcf_has_the_tool_site_and_a_home_keyframe_without_contacts(name):
    robot, model = _model(name)
    sites = [model.site(i).name for i in range(model.nsite)]
    assert robot.tool_site in sites
    if name == "aloha_vx300s":      # two arms: a tool site per arm, named as its joints are
        assert {"left/tool_tip", "right/tool_tip"} <= set(sites)
    keys = [model.key(i).name for i in range(model.nkey)]
    data = mujoco.MjData(model)
    if name not in ("wx250s", "wx250s_smooth"):   # wx250s.xml (kept as it was) starts at qpos0
        assert "home" in keys
        mujoco.mj_resetDataKeyframe(model, data, keys.index("home"))
    mujoco.mj_forward(model, data)
    assert data.ncon == 0                      # nothing touches at home
    assert model.opt.gravity[2] == pytest.approx(-9.81)


@pytest.mark.parametrize("name", SHIPPED)
def test_the_example_touches_nothing_on_its_way(name):
    """The planned motion, every 10 ms, posed on the MJCF: no geom touches the floor or
    (the pair) the other arm."""
    robot, model = _model(name)
    gated = pass_gate(load_motion(MOTIONS / SHIPPED[name]))
    data = mujoco.MjData(model)
    if model.nkey:
        mujoco.mj_resetDataKeyframe(model, data, 0)
    qpos = [model.joint(j).qposadr[0] for j in robot.mjcf_joint_names]
    traj = gated.trajectory
    for q in traj(np.arange(0.0, traj.duration, 0.01)):
        data.qpos[qpos] = q
        mujoco.mj_forward(model, data)
        assert data.ncon == 0, [(model.geom(c.geom1).name or c.geom1,
                                 model.geom(c.geom2).name or c.geom2) for c in data.contact]


def test_the_bimanual_arms_collide_at_qpos0_so_home_is_needed():
    _, model = _model("aloha_vx300s")
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    assert data.ncon > 0


@pytest.mark.parametrize("name", SHIPPED)
def test_each_joint_has_a_servo_position_actuator_and_feed_forward(name):
    robot, model = _model(name)
    for mj in robot.mjcf_joint_names:
        jid = model.joint(mj).id
        acts = [a for a in range(model.nu) if model.actuator_trnid[a, 0] == jid]
        position = [a for a in acts if model.actuator_biastype[a] == mujoco.mjtBias.mjBIAS_AFFINE]
        assert len(position) == 1, mj
        kp = model.actuator_gainprm[position[0], 0]
        assert kp > 0 and model.actuator_biasprm[position[0], 1] == -kp
        assert model.actuator(f"{mj}_ff").trnid[0] == jid


@pytest.mark.parametrize("name", SHIPPED)
def test_the_mjcf_declares_the_p_gain_and_kp_scales_with_stall_torque(name):
    robot, model = _model(name)
    if name not in ("wx250s", "wx250s_smooth"):   # wx250s.xml gains its numeric on the MuJoCo backend's branch
        assert model.numeric("trajgen_position_p_gain").data[0] == 800
    for joint, mj in zip(robot.joints, robot.mjcf_joint_names):
        jid = model.joint(mj).id
        act = next(a for a in range(model.nu) if model.actuator_trnid[a, 0] == jid
                   and model.actuator_biastype[a] == mujoco.mjtBias.mjBIAS_AFFINE)
        kp = model.actuator_gainprm[act, 0]
        # one servo's stall torque, or two on a dual joint (full torque also for a
        # current-based joint: the emulated servo scales it by Goal Current / Current Limit)
        stall = model.jnt_actfrcrange[jid, 1]
        # kp / stall torque is the XM430's (the XL430 on wx250s.xml rounds it)
        assert kp / stall == pytest.approx(XM430_KP / XM430_STALL, rel=0.01), mj


@pytest.mark.parametrize("name", SHIPPED)
def test_config_joint_limits_lie_within_the_mjcf_ranges(name):
    robot, model = _model(name)
    for joint, mj in zip(robot.joints, robot.mjcf_joint_names):
        jid = model.joint(mj).id
        assert model.jnt_limited[jid]
        low, high = model.jnt_range[jid]
        assert low <= joint.lower < joint.upper <= high, joint.name


@pytest.mark.parametrize("name", SHIPPED)
def test_servo_models_are_known_and_ids_unique_per_bus(name):
    robot = _robot(name)
    for joint in robot.joints:
        assert joint.servo.model in MODELS                # the backend's table
        emulated_model(joint.servo.model)                 # the emulator's: raises if unknown
        assert joint.bus in robot.bus_names
    for bus in robot.bus_names:
        ids = [robot.joints[i].servo.id for i in robot.joints_on_bus(bus)]
        assert len(ids) == len(set(ids)), bus


def test_the_koch_gripper_is_current_based_with_a_goal_current():
    robot = _robot("koch_v1_1")
    servo = robot.joints[robot.joint_names.index("gripper")].servo
    assert (servo.mode, servo.model) == ("current_position", "XL330-M288")
    assert 0 < servo.goal_current < 1470      # under the XL330-M288's stall current
    # LeRobot's koch_follower: XL430-W250 on the first two joints, XL330-M288 on the rest
    assert [j.servo.model for j in robot.joints] == ["XL430-W250"] * 2 + ["XL330-M288"] * 4


def test_the_bimanual_pair_is_two_vx300s_on_two_buses():
    pair, single = _robot("aloha_vx300s"), _robot("vx300s")
    assert pair.bus_names == ("left", "right")
    for side in pair.bus_names:
        on_bus = [pair.joints[i] for i in pair.joints_on_bus(side)]
        assert [j.name for j in on_bus] == [f"{side}_{n}" for n in single.joint_names]
        for joint, twin in zip(on_bus, single.joints):
            assert joint.mjcf_joint == f"{side}/{twin.name}"
            assert (joint.servo, joint.lower, joint.upper, joint.path_tolerance,
                    joint.goal_tolerance) == (twin.servo, twin.lower, twin.upper,
                                              twin.path_tolerance, twin.goal_tolerance)


@pytest.mark.realtime
@pytest.mark.parametrize("name", ["vx300s", "koch_v1_1", "open_manipulator_x"])
def test_the_example_streams_to_the_emulated_chain_within_its_tolerances(name, capsys,
                                                                         tmp_path):
    """``trajgen emulate --robot CONFIG --physics mujoco`` and ``trajgen run --backend
    dynamixel --port PATH``, in lockstep: the real dynamixel-sdk, the emulated servos of
    the config's models on the MuJoCo arm."""
    robot = _robot(name)
    chain = chain_for_robot(robot, physics="mujoco", clock="lockstep",
                            lockstep_dt=1 / robot.rate_hz, return_delay=0)
    chain.start()
    try:
        code, summary, err = _cli(capsys, "run", MOTIONS / SHIPPED[name], "--backend",
                                  "dynamixel", "--port", chain.port_path, "--clock",
                                  "lockstep", "--json", "--quiet", "--no-plot",
                                  "--log", tmp_path / "run.csv", *WATCHDOG)
    finally:
        chain.stop()
    assert code == 0, err
    assert summary["stopped"] == "done"
    for joint in robot.joint_names:
        assert summary["margin"][joint]["path"] > 0 and summary["margin"][joint]["goal"] > 0


#: ``trajgen`` as a subprocess, on the interpreter running the tests
TRAJGEN = [sys.executable, "-c", "import sys; from trajgen.cli import main; sys.exit(main())"]


def _emulate_and_run(robot, motion, emulate_args, run_args, lines, tmp_path):
    """``trajgen emulate --robot ROBOT EMULATE_ARGS`` serving, its first ``lines`` lines
    read (the pty path, or "NAME PATH" per bus), then ``trajgen run MOTION --backend
    dynamixel --json`` with ``run_args(lines)``: its summary, after it exits 0."""
    serve = subprocess.Popen([*TRAJGEN, "emulate", "--robot", ROBOTS / robot, *emulate_args],
                             cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        printed = [serve.stdout.readline().split() for _ in range(lines)]
        assert all(printed), serve.stderr.read() if serve.poll() is not None else printed
        run = subprocess.run([*TRAJGEN, "run", MOTIONS / motion, "--backend", "dynamixel",
                              *run_args(printed), "--json", "--quiet", "--no-plot",
                              "--log", tmp_path / "run.csv", *WATCHDOG],
                             cwd=ROOT, capture_output=True, text=True, timeout=180)
    finally:
        serve.terminate()
        serve.communicate(timeout=10)
    assert run.returncode == 0, run.stderr
    summary = json.loads(run.stdout)
    assert summary["stopped"] == "done"
    assert all(m["path"] > 0 and m["goal"] > 0 for m in summary["margin"].values())
    return summary


@pytest.mark.realtime
def test_trajgen_emulate_serves_the_koch_and_run_streams_its_example(tmp_path):
    """The user's two commands, as the README gives them for the WidowX: ``trajgen emulate
    --robot CONFIG`` (first-order shafts, wall clock) prints its pty; ``trajgen run
    --backend dynamixel --port PATH --clock realtime`` streams the example within the
    tolerances, the gripper in current-based position mode."""
    summary = _emulate_and_run("koch_v1_1.toml", "koch_pick.toml", [],
                               lambda lines: ["--port", lines[0][0], "--clock", "realtime"],
                               1, tmp_path)
    assert set(summary["margin"]) == set(_robot("koch_v1_1").joint_names)


def test_the_pair_streams_both_arms_to_two_emulated_chains_on_one_clock(tmp_path):
    """``trajgen emulate --robot aloha_vx300s.toml`` serves one chain per bus ("NAME PATH"
    lines), both on the one MuJoCo world of the pair; ``trajgen run --port left=...
    --port right=...`` streams the one motion file to both, in lockstep, within every
    joint's tolerances."""
    def ports(lines):
        assert sorted(name for name, _ in lines) == ["left", "right"], lines
        return [a for name, path in lines for a in ("--port", f"{name}={path}")] + [
            "--clock", "lockstep"]

    summary = _emulate_and_run("aloha_vx300s.toml", "bimanual_mirror.toml",
                               ["--physics", "mujoco", "--clock", "lockstep"], ports, 2,
                               tmp_path)
    assert set(summary["margin"]) == set(_robot("aloha_vx300s").joint_names)
