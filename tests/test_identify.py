"""`trajgen identify`: the servo stiffness measured on the simulated arm and through the
real dynamixel-sdk on a pty to the emulated chain, against the MJCF's own actuators
(kp x gear^2); the model's torques against MuJoCo's stepped physics; the config it
writes; bad input, the confirmation on a bus and SIGINT."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import mujoco
import numpy as np
import pytest

from trajgen.backends.dynamixel import DynamixelBackend
from trajgen.backends.mujoco.backend import MujocoBackend
from trajgen.cli import main
from trajgen.commands.emulate import chain_for_robot
from trajgen.errors import ConfigError
from trajgen.identify import ArmModel, Envelope, identify, inertia_fit, trials
from trajgen.robot import load_robot

from cli_inprocess import run_trajgen
from test_dynamixel_cli import WATCHDOG, emulate

ROOT = Path(__file__).resolve().parents[1]
WX = ROOT / "configs/robots/wx250s.toml"
ENV = dict(os.environ, PYTHONPATH=str(ROOT))


def _mjcf_kp_gear2(mjcf: Path, joint: str) -> float:
    """The stiffness an MJCF's position actuators give a joint, read here from the XML's
    compiled model directly: sum of gainprm[0] x gear^2 over the position actuators whose
    transmission is that joint (not trajgen's reading of it)."""
    m = mujoco.MjModel.from_xml_path(str(mjcf))
    jid = m.joint(joint).id
    total = 0.0
    for a in range(m.nu):
        if m.actuator_trnid[a, 0] == jid and m.actuator_biastype[a] == \
                mujoco.mjtBias.mjBIAS_AFFINE and m.actuator_biasprm[a, 1] != 0:
            total += m.actuator_gainprm[a, 0] * m.actuator_gear[a, 0] ** 2
    return total


def _identify_mujoco(robot, **kwargs):
    with MujocoBackend(robot, rate_hz=robot.rate_hz, clock="lockstep") as arm:
        return identify(arm, robot, **kwargs)


@pytest.mark.parametrize("config", ["wx250s", "koch_v1_1"])
def test_stiffness_on_mujoco_is_the_mjcf_kp_within_5_percent(config):
    robot = load_robot(ROOT / f"configs/robots/{config}.toml")
    result = _identify_mujoco(robot)
    assert result.stopped == "done"
    for r, mjcf_joint in zip(result.joints, robot.mjcf_joint_names):
        truth = _mjcf_kp_gear2(robot.mjcf, mjcf_joint)
        assert r.stiffness is not None, (r.name, r.note)
        assert r.stiffness == pytest.approx(truth, rel=0.05), (r.name, r.note)
    methods = {r.name: r.method for r in result.joints}
    # a vertical axis carries no gravity: its stiffness comes from its accelerations;
    # the shoulder's from its sag under the model's gravity torque
    vertical = "waist" if config == "wx250s" else "shoulder_pan"
    loaded = "shoulder" if config == "wx250s" else "shoulder_lift"
    assert methods[vertical] == "inertia" and methods[loaded] == "gravity"


def test_a_geared_actuator_is_kp_times_gear_squared(tmp_path):
    # the waist driven through gear 2 at a quarter of the kp: the same 21.1 N m/rad at
    # the joint, and identify finds that, not the kp
    text = (ROOT / "sim/models/wx250s.xml").read_text()
    text, n = re.subn(r'<position name="waist" joint="waist" class="xm430" '
                      r'ctrlrange="-3.14 3.14"/>',
                      '<position name="waist" joint="waist" class="xm430" kp="5.275" '
                      'gear="2" ctrlrange="-6.28 6.28"/>', text)
    assert n == 1
    (tmp_path / "geared.xml").write_text(text)
    config = WX.read_text().replace('mjcf = "../../sim/models/wx250s.xml"',
                                    'mjcf = "geared.xml"')
    (tmp_path / "geared.toml").write_text(config)
    robot = load_robot(tmp_path / "geared.toml")
    assert _mjcf_kp_gear2(robot.mjcf, "waist") == pytest.approx(21.1)
    result = _identify_mujoco(robot, joints=[0], envelope=Envelope(levels=(0.25, 0.5)))
    waist = result.joints[0]
    assert waist.model_stiffness == pytest.approx(21.1)
    assert waist.stiffness == pytest.approx(21.1, rel=0.05), waist.note


def test_rigid_torque_is_what_mujocos_stepped_physics_applied():
    # the model's M(q) q'' + c(q, q') at states of a stepped simulation equals the sum of
    # the forces MuJoCo applied there (actuators, passive, constraints): the torque the
    # inertia fit regresses on is the physics' own
    robot = load_robot(WX)
    arm = ArmModel(robot)
    m, d = arm.model, mujoco.MjData(arm.model)
    mujoco.mj_resetDataKeyframe(m, d, arm.map.keyframe)
    rng = np.random.default_rng(3)
    states, forces = [], []
    for k in range(60):
        d.ctrl[:6] = 0.3 * np.sin(0.2 * k + np.arange(6))
        d.ctrl[6:12] = rng.normal(0, 0.5, 6)
        mujoco.mj_step(m, d)
        mujoco.mj_forward(m, d)
        states.append((d.qpos[:6].copy(), d.qvel[:6].copy(), d.qacc[:6].copy()))
        forces.append(d.qfrc_actuator[:6] + d.qfrc_passive[:6] + d.qfrc_constraint[:6])
    q, qd, qdd = (np.array(x) for x in zip(*states))
    tau = arm.rigid_torque(q, qd, qdd)
    assert np.abs(tau - np.array(forces)).max() < 1e-9
    assert np.abs(np.array(forces)).max() > 0.5        # something was moving
    # and at rest the gravity torque: qfrc_bias with zero velocity
    g = arm.gravity(q[:3])
    assert np.allclose(g, arm.rigid_torque(q[:3], 0 * q[:3], 0 * q[:3]))


def test_test_motions_stay_inside_the_envelope_and_the_limits():
    robot = load_robot(WX)
    env = Envelope(fraction=0.2)
    pose = ArmModel(robot).initial_pose()
    for j in range(robot.n_joints):
        for test in trials(robot, pose, j, env):
            t = np.linspace(test.trajectory.t0, test.trajectory.t_end, 2001)
            q = test.trajectory(t)
            a = 0.2 * (robot.upper[j] - robot.lower[j]) / 2
            assert np.abs(q[:, j] - pose[j]).max() <= a + 1e-9
            others = np.delete(q, j, axis=1)
            assert np.abs(others - np.delete(pose, j)).max() == 0.0
            v = np.abs(test.trajectory(t, derivative=1)).max(axis=0)
            assert np.all(v <= test.level * robot.max_velocity + 1e-9)


def _chain_identify(robot, physics, joints, levels=(0.25, 0.5, 1.0), hold=1.0):
    # up to the limits: at the torque rule's limits (the waist 1.28 rad/s) half of them
    # moves too little for the 2 % bound of the fit through 4096-tick encoders, and a
    # joint that keeps the rule cannot saturate there, so its fit uses every level
    rate = robot.rate_hz
    chain = chain_for_robot(robot, physics=physics, clock="lockstep", lockstep_dt=1 / rate,
                            return_delay=0)
    chain.start()
    try:
        arm = DynamixelBackend(robot, rate_hz=rate, clock="lockstep", port=chain.port_path,
                               watchdog_ms=1000)
        with arm:
            return identify(arm, robot, joints=joints,
                            envelope=Envelope(levels=levels, hold_s=hold))
    finally:
        chain.stop()


def test_through_the_bus_to_the_emulated_mujoco_arm_within_5_percent():
    # the real dynamixel-sdk on a pty, the emulator's shafts the MuJoCo arm: what reads
    # through 4096-tick encoders is the MJCF's kp, from the sag (shoulder) and from the
    # accelerations (waist)
    robot = load_robot(WX)
    result = _chain_identify(robot, "mujoco", joints=[0, 1])
    for j in (0, 1):
        r = result.joints[j]
        assert r.stiffness == pytest.approx(_mjcf_kp_gear2(robot.mjcf, r.name), rel=0.05), \
            r.note
    assert [r.method for r in result.joints[:2]] == ["inertia", "gravity"]


def test_the_first_order_emulator_has_no_stiffness():
    # its servos land on every goal: no sag under gravity, an error that does not follow
    # the inertia torque; identify says so instead of giving a number
    robot = load_robot(WX)
    result = _chain_identify(robot, "first-order", joints=[0, 1])
    for r in result.joints[:2]:
        assert r.stiffness is None and r.method is None
        assert "not identifiable" in r.note
    assert "no sag" in result.joints[1].note
    assert "does not follow" in result.joints[0].note


def test_inertia_fit_refuses_an_error_that_follows_nothing():
    robot = load_robot(WX)
    result = _identify_mujoco(robot, joints=[0], envelope=Envelope(levels=(0.25,)))
    run = next(r for r in result.runs if r.test.kind == "level")
    rng = np.random.default_rng(0)
    run.measured = run.held + rng.normal(0, 0.003, run.held.shape)   # noise, no spring
    k, note = inertia_fit([run], 0, ArmModel(robot), robot.rate_hz)
    assert k is None and "not identifiable" in note


def _trajgen(*args, **kwargs):
    return subprocess.run([sys.executable, "-m", "trajgen", *map(str, args)], cwd=ROOT,
                          env=ENV, capture_output=True, text=True, timeout=600, **kwargs)


def _in_process(*args):
    """``trajgen ARGS`` in this process (tests/cli_inprocess.py), answered as
    :func:`_trajgen` is: returncode, stdout, stderr."""
    code, out, err = run_trajgen(*args)
    return subprocess.CompletedProcess(["trajgen", *map(str, args)], code, out, err)


def test_cli_writes_a_config_load_robot_reads(tmp_path):
    out_path = tmp_path / "sub" / "wx250s_identified.toml"
    out = _in_process("identify", WX, "--joints", "waist,shoulder,wrist_rotate", "-o", out_path,
                   "--json")
    assert out.returncode == 0, out.stderr
    body = json.loads(out.stdout)
    assert body["ok"] and body["written"] == str(out_path)
    robot = load_robot(out_path)
    # [model] mjcf, relative in the source, still names the same model from elsewhere
    assert robot.mjcf == load_robot(WX).mjcf
    text = out_path.read_text()
    assert text.startswith("# Written by trajgen identify")
    assert "# Trossen Robotics WidowX 250 6DOF" in text          # the comments kept
    for name in ("waist", "shoulder", "wrist_rotate"):
        joint = robot.joints[robot.joint_names.index(name)]
        measured = body["joints"][name]
        assert joint.stiffness == pytest.approx(measured["stiffness"], rel=1e-3)
        rec = measured["recommended"]
        assert (joint.max_velocity, joint.max_acceleration, joint.path_tolerance,
                joint.goal_tolerance) == (rec["max_velocity"], rec["max_acceleration"],
                                          rec["path_tolerance"], rec["goal_tolerance"])
        # the shipped limits keep the range rule: recommended as they are
        assert (joint.lower, joint.upper) == (rec["lower"], rec["upper"])
        assert measured["range"]["range_name"] == "ctrlrange"
    untouched = robot.joints[robot.joint_names.index("elbow")]
    assert untouched.stiffness is None
    # and the human table
    table = _in_process("identify", WX, "--joints", "waist", "--levels", "0.25", "--quiet")
    assert table.returncode == 0, table.stderr
    assert re.search(r"^waist\s+2\d\.\d+\s+21\.1\s+inertia", table.stdout, re.M)


@pytest.mark.parametrize("flags, key", [
    (["--envelope", "0"], "--envelope"),
    (["--envelope", "1.5"], "--envelope"),
    (["--levels", "0.5,0.25"], "--levels"),
    (["--levels", "half"], "--levels"),
    (["--levels", "0,1"], "--levels"),
    (["--hold", "0"], "--hold"),
    (["--pose", "0,0,0"], "--pose"),
    (["--pose", "0,0,0,0,0,9"], "--pose"),
    (["--pose", "0,0,nan,0,0,0"], "--pose"),
    (["--joints", "waist,knee"], "--joints"),
    (["-o", "new.yaml"], "--output"),
    (["--rate", "-5"], "--rate"),
])
def test_bad_input_is_one_line_exit_2_and_nothing_moves(flags, key, tmp_path):
    # on a bus that does not exist: the bad input is named before any port is opened
    out = _in_process("identify", WX, "--backend", "dynamixel", "--port",
                      tmp_path / "no-such-tty", "--yes", *flags)
    assert out.returncode == 2, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and key in lines[0] and "Traceback" not in out.stderr, lines
    assert out.stdout == ""


def test_bad_robot_config_and_stiffness_key(tmp_path):
    bad = tmp_path / "bad.toml"
    for value in ("-3.0", "0", "inf", '"stiff"'):
        bad.write_text(WX.read_text().replace("path_tolerance = 0.3\ngoal_tolerance = 0.1\n",
                                              f"path_tolerance = 0.3\ngoal_tolerance = 0.1\n"
                                              f"stiffness = {value}\n", 1))
        with pytest.raises(ConfigError, match=r"joints\[0\]\.stiffness"):
            load_robot(bad)
        out = _in_process("identify", bad, "--json")
        assert out.returncode == 2 and "joints[0].stiffness" in out.stderr
        assert json.loads(out.stdout)["exit_code"] == 2
    good = tmp_path / "good.toml"
    good.write_text(WX.read_text().replace('mjcf = "../../sim/models/', 'mjcf = "'
                                           + str(ROOT / "sim/models") + "/").replace(
        "goal_tolerance = 0.1\n", "goal_tolerance = 0.1\nstiffness = 21.1\n", 1))
    robot = load_robot(good)
    assert robot.joints[0].stiffness == 21.1 and np.isnan(robot.stiffness[1:]).all()


def test_a_bus_is_not_moved_without_confirmation():
    # the emulated chain on a pty; stdin is no terminal and --yes is not given: refused
    # as bad input before the port opens, no servo's torque ever enabled
    robot = load_robot(WX)
    chain = chain_for_robot(robot, physics="first-order", clock="lockstep",
                            lockstep_dt=1 / robot.rate_hz, return_delay=0)
    chain.start()
    try:
        r, w = os.pipe()
        saved = os.dup(0)
        os.dup2(r, 0)
        try:
            code = main(["identify", str(WX), "--backend", "dynamixel", "--port",
                         chain.port_path, "--clock", "lockstep", "--joints", "waist"])
        finally:
            os.dup2(saved, 0)
            os.close(r), os.close(w), os.close(saved)
        assert code == 2
        assert all(s.get("Torque Enable") == 0 for s in chain.servos.values())
    finally:
        chain.stop()


def test_identify_through_trajgen_emulate_on_the_command_line(tmp_path):
    with emulate("--physics", "mujoco", "--clock", "lockstep") as (proc, path):
        out = _trajgen("identify", WX, "--backend", "dynamixel", "--port", path, "--clock",
                       "lockstep", "--yes", "--joints", "shoulder", "--levels", "0.25",
                       "--hold", "1", *WATCHDOG, "--json", "-o", tmp_path / "bus.toml")
    assert out.returncode == 0, out.stderr
    body = json.loads(out.stdout)
    shoulder = body["joints"]["shoulder"]
    assert shoulder["method"] == "gravity"
    assert shoulder["stiffness"] == pytest.approx(42.2, rel=0.05)
    assert load_robot(tmp_path / "bus.toml").joints[1].stiffness == pytest.approx(
        shoulder["stiffness"], rel=1e-3)


def test_sigint_stops_the_motion_holds_and_exits_130():
    # realtime on the simulated arm: once the first test motion has ended, the signal
    # comes during the second; the arm is held (the stop policy) and what was measured
    # so far is printed
    proc = subprocess.Popen([sys.executable, "-m", "trajgen", "identify", str(WX), "--clock",
                             "realtime", "--joints", "waist", "--max-gap", "1"], cwd=ROOT,
                            env=ENV,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        seen = []
        for line in proc.stderr:
            seen.append(line)
            if line.startswith("trajgen: waist "):
                break                       # the first test motion has ended
        assert seen and seen[-1].startswith("trajgen: waist "), seen
        time.sleep(0.5)
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr and "interrupted by SIGINT" in stderr
    assert re.search(r"^trajgen: waist \w+ [\d.]+: signal", stderr, re.M), stderr
    assert re.match(r"identify wx250s on mujoco: [12] test motions", stdout), stdout


def test_a_level_beyond_the_path_tolerance_ends_the_series_and_lowers_the_limits():
    # the waist, the servo alone (no feed-forward, where the backend has one), held to a
    # path tolerance between its worst errors at a quarter and at half its limits
    # (measured first): the half level faults (the arm held), the higher ones are not
    # tried, and the recommendation is the quarter level's limits
    robot = load_robot(WX)
    alone = {"feedforward": False} if "feedforward" in MujocoBackend.options else {}
    with MujocoBackend(robot, rate_hz=robot.rate_hz, clock="lockstep", **alone) as arm:
        first = identify(arm, robot, joints=[0], envelope=Envelope(levels=(0.25, 0.5)))
        e1, e2 = (x["max_error"] for x in first.joints[0].levels)
        assert e1 < e2
        tolerance = robot.path_tolerance
        tolerance[0] = (e1 + e2) / 2
        result = identify(arm, robot, joints=[0], path_tolerance=tolerance)
    assert not result.feedforward
    waist = result.joints[0]
    assert [x["level"] for x in waist.levels] == [0.25, 0.5]
    assert [x["tracked"] for x in waist.levels] == [True, False]
    assert waist.levels[1]["fault"].startswith("path tolerance: ")
    assert waist.tracked_level == 0.25
    rec = waist.recommended
    assert rec["max_velocity"] == pytest.approx(0.25 * robot.max_velocity[0], rel=1e-2)
    assert rec["max_acceleration"] == pytest.approx(0.25 * robot.max_acceleration[0],
                                                    rel=1e-2)
    # 2 x its worst error at that level does not fit the tolerance: the one it needs
    assert rec["path_tolerance"] >= 2 * waist.levels[0]["max_error"]
    assert waist.stiffness == pytest.approx(21.1, rel=0.05)


def test_identify_with_emulate_starts_the_robots_emulator_and_finds_no_spring():
    # --emulate, as run and live take it: the robot's emulated chain as a child (its
    # first-order physics), the Dynamixel backend, no confirmation asked of an emulator
    out = _trajgen("identify", WX, "--emulate", "--clock", "lockstep", "--joints", "shoulder",
                   "--levels", "0.25", "--hold", "1", "--json")
    assert out.returncode == 0, out.stderr
    body = json.loads(out.stdout)
    assert body["backend"] == "dynamixel"
    shoulder = body["joints"]["shoulder"]
    assert shoulder["stiffness"] is None and "no sag" in shoulder["note"]


def _limits_back_at_the_servo_range(tmp_path, joint: str) -> Path:
    """A copy of wx250s.toml with ``joint``'s limits back at its servo range (the MJCF's
    ctrlrange, as before the range rule) and no servo ``range`` of its own."""
    robot = load_robot(WX)
    lo, hi = robot.joints[robot.joint_names.index(joint)].servo.range
    text = WX.read_text().replace('mjcf = "../../sim/models/', f'mjcf = "{ROOT}/sim/models/')
    text, n = re.subn(rf'(name = "{joint}"\nlower = )\S+(.*\nupper = )\S+',
                      rf"\g<1>{lo!r}\g<2>{hi!r}", text)
    text = text.replace(f", range = [{lo:g}, {hi:g}] }}", " }", 1)
    assert n == 1
    path = tmp_path / "wx250s_old.toml"
    path.write_text(text)
    return path


def test_identify_recommends_limits_inside_the_range_rule_and_writes_them(tmp_path):
    # the elbow's limits back at the ctrlrange: a goal there asks a setpoint beyond it
    old = _limits_back_at_the_servo_range(tmp_path, "elbow")
    out_path = tmp_path / "new.toml"
    out = _in_process("identify", old, "--joints", "elbow", "--levels", "0.25", "-o",
                      out_path, "--json")
    assert out.returncode == 0, out.stderr
    body = json.loads(out.stdout)["joints"]["elbow"]
    g, rec = body["range"], body["recommended"]
    assert (g["lower"], g["upper"]) == (-2.14675, 1.6057) and g["range_name"] == "ctrlrange"
    assert g["margin_lower"] > 0.05 and g["margin_upper"] > 0.05
    assert rec["lower"] == g["allowed_lower"] >= g["servo_lower"] + g["margin_lower"]
    assert rec["upper"] == g["allowed_upper"] <= g["servo_upper"] - g["margin_upper"]
    new = load_robot(out_path)
    elbow = new.joint_names.index("elbow")
    assert (new.lower[elbow], new.upper[elbow]) == (rec["lower"], rec["upper"])
    from trajgen.range_rule import RangeModel
    assert RangeModel(new).mujoco().ok.all()
    table = _in_process("identify", old, "--joints", "elbow", "--levels", "0.25", "--quiet")
    assert table.returncode == 0, table.stderr
    assert re.search(r"elbow: range rule: the largest feed-forward offset at lower / upper "
                     r"0\.\d{4} / 0\.\d{4} rad, inside its ctrlrange \[-2\.146\d, 1\.6057\]; "
                     rf"allows lower {rec['lower']:g}, upper {rec['upper']:g}", table.stdout), \
        table.stdout


def test_on_a_bus_the_rule_is_the_servos_range_and_an_inset_keeps_it(tmp_path):
    # a servo without its own range has the joint's as its Min/Max Position Limit: the
    # rule fails at every loaded end, and the inset recommended brings the range along
    from trajgen.identify import JointResult, apply_range_rule
    from trajgen.range_rule import RangeModel

    old = load_robot(_limits_back_at_the_servo_range(tmp_path, "elbow"))
    backend = DynamixelBackend(old, rate_hz=200, port=str(tmp_path / "no-such-tty"))
    results = [JointResult(n) for n in old.joint_names]
    apply_range_rule(old, RangeModel(old), results, [2], backend)
    g, rec = results[2].range, results[2].recommended
    assert g["range_name"] == "Min/Max Position Limit"
    assert g["servo_lower"] == pytest.approx(-2.14675, abs=1e-3)     # to the tick
    assert rec["lower"] > g["servo_lower"] + g["margin_lower"]
    assert rec["servo_range"] == [-2.14675, 1.6057]
    # the shipped config gives the range: nothing to bring
    shipped = load_robot(WX)
    results = [JointResult(n) for n in shipped.joint_names]
    apply_range_rule(shipped, RangeModel(shipped),
                     results, [2], DynamixelBackend(shipped, rate_hz=200, port="/dev/null"))
    assert "servo_range" not in results[2].recommended
    assert results[2].recommended["lower"] == shipped.lower[2]
