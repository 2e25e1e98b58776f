"""Feed-forward from the model (trajgen.feedforward): the inverse dynamics against
independent computations (a hand-computed pendulum, MuJoCo's recursive Newton-Euler),
the MuJoCo servo law against the actuator force MuJoCo computes, the offsets' slew bound,
the runs on the simulated arm and through the emulated bus with and without, and the
refusals (exit 2, the joint named, nothing sent)."""

import dataclasses
import json
import re
import shutil
from pathlib import Path

import mujoco
import numpy as np
import pytest

from trajgen import check_overshoot
from trajgen.backends.dynamixel import DynamixelBackend
from trajgen.backends.mujoco import MujocoBackend
from trajgen.backends.mujoco.model import JointMap
from trajgen.cli import main
from trajgen.commands.emulate import chain_for_robot
from trajgen.errors import BackendError, ConfigError
from trajgen.feedforward import (OFFSET_RATE, Feedforward, FeedforwardRefused,
                                 InverseDynamics, MujocoLaw, check_feedforward, slew)
from trajgen.log import MOTION
from trajgen.motion import load_motion
from trajgen.robot import Robot, load_robot
from trajgen.stream import Streamer

ROOT = Path(__file__).resolve().parents[1]
MOTIONS = ROOT / "configs" / "motions"
WX250S = ROOT / "configs" / "robots" / "wx250s.toml"

# One link about y: a point-like mass m at x = l, damping b, armature Ia, a position
# actuator of gear 2 with kp and kv (general form), a velocity feed-forward gear b.
M, L, B, IA, IYY, KP, KV, GEAR = 0.7, 0.3, 0.4, 0.01, 2e-4, 12.0, 0.3, 2.0
PENDULUM = f"""
<mujoco>
  <compiler angle="radian"/>
  <option gravity="0 0 -9.81"/>
  <worldbody>
    <body name="link">
      <joint name="hinge" type="hinge" axis="0 1 0" damping="{B}" armature="{IA}"
             range="-3 3"/>
      <inertial pos="{L} 0 0" mass="{M}" diaginertia="{IYY} {IYY} {IYY}"/>
    </body>
  </worldbody>
  <actuator>
    <general name="hinge" joint="hinge" gear="{GEAR}" gainprm="{KP}" biastype="affine"
             biasprm="0 {-KP} {-KV}" ctrlrange="-6 6" ctrllimited="true"/>
    <motor name="hinge_ff" joint="hinge" gear="{B}" ctrlrange="-10 10"/>
  </actuator>
</mujoco>
"""


def pendulum():
    model = mujoco.MjModel.from_xml_string(PENDULUM)
    return model, JointMap(model, ["hinge"])


def test_the_inverse_dynamics_of_a_pendulum_is_the_hand_computed_torque():
    model, jm = pendulum()
    rng = np.random.default_rng(1)
    q, v, a = (rng.uniform(-2, 2, (20, 1)) for _ in range(3))
    tau = InverseDynamics(model, jm).torque(q, v, a)
    # (m l^2 + I + armature) qddot + b qdot - m g l cos q: the gravity torque about +y of
    # a mass at (l cos q, 0, -l sin q) is +m g l cos q, which the actuator must cancel
    hand = (M * L ** 2 + IYY + IA) * a + B * v - M * 9.81 * L * np.cos(q)
    np.testing.assert_allclose(tau, hand, rtol=1e-9, atol=1e-9)


def test_the_ff_share_is_the_velocity_actuators_gear_times_the_clipped_velocity():
    model, jm = pendulum()
    dyn = InverseDynamics(model, jm)
    np.testing.assert_allclose(dyn.ff_share([[2.0], [-30.0]]), [[2.0 * B], [-10.0 * B]])


def test_the_inverse_dynamics_leaves_the_backends_model_alone_and_serves_two_threads():
    """A live session asks for torques on its planning thread and its streaming thread
    while the backend steps the same model: the inverse dynamics works on a copy of its
    own (contacts off there, not in the physics) with one MjData per thread.  Sharing
    them crashed mj_makeConstraint (nefc under-allocation) and could leave the
    physics' contacts off."""
    import threading

    robot = load_robot(WX250S)
    model = mujoco.MjModel.from_xml_path(str(robot.mjcf))
    flags = model.opt.disableflags
    dyn = InverseDynamics(model, JointMap(model, robot.mjcf_joint_names))
    rng = np.random.default_rng(7)
    q = rng.uniform(-0.5, 0.5, (200, 6))
    v, a = rng.uniform(-2, 2, (200, 6)), rng.uniform(-5, 5, (200, 6))
    want = dyn.torque(q, v, a)
    data = mujoco.MjData(model)
    results, errors = {}, []

    def ask(name):
        try:
            for _ in range(20):
                results[name] = dyn.torque(q, v, a)
        except Exception as exc:          # noqa: BLE001 - the failure is the finding
            errors.append(exc)

    def step():
        for _ in range(2000):
            mujoco.mj_step(model, data)

    threads = [threading.Thread(target=ask, args=(n,)) for n in "ab"]
    threads.append(threading.Thread(target=step))
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == [] and model.opt.disableflags == flags
    for got in results.values():
        np.testing.assert_array_equal(got, want)


def test_the_mujoco_law_makes_the_actuator_give_the_share_on_the_plan():
    """The setpoint offset from gain, bias and gear: MuJoCo's own actuator force at
    ctrl = gear (q + offset), with the joint at q moving at v, is the share asked for."""
    model, jm = pendulum()
    law = MujocoLaw(model, jm)
    d = mujoco.MjData(model)
    for q, v, share in [(0.3, 0.0, 1.0), (-1.0, 2.0, -0.5), (2.0, -1.5, 0.25)]:
        off = law.offset(np.array([share]), np.array([q]), np.array([v]))[0]
        d.qpos[0], d.qvel[0] = q, v
        d.ctrl[:] = [GEAR * (q + off), 0.0]
        mujoco.mj_forward(model, d)
        assert d.actuator_force[0] * GEAR == pytest.approx(share, abs=1e-12)
    assert law.lower[0] == -3.0 and law.upper[0] == 3.0        # ctrlrange / gear


def test_the_arms_inverse_dynamics_matches_newton_euler_plus_armature_and_damping():
    """On the WidowX (6 joints, the upper arm's products of inertia): mj_inverse through
    the joint map against mj_rne (bodies only) + armature qddot + damping qdot, friction
    loss and contacts off so that nothing but rigid-body dynamics is left."""
    robot = load_robot(WX250S)
    model = mujoco.MjModel.from_xml_path(str(robot.mjcf))
    model.dof_frictionloss[:] = 0.0
    model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    jm = JointMap(model, robot.mjcf_joint_names)
    rng = np.random.default_rng(7)
    q = rng.uniform(robot.lower / 2, robot.upper / 2, (10, 6))
    v, a = rng.uniform(-3, 3, (10, 6)), rng.uniform(-8, 8, (10, 6))
    tau = InverseDynamics(model, jm).torque(q, v, a)
    d = mujoco.MjData(model)
    rne = np.zeros(model.nv)
    for i in range(10):
        d.qpos[:], d.qvel[:], d.qacc[:] = q[i], v[i], a[i]
        mujoco.mj_kinematics(model, d)
        mujoco.mj_comPos(model, d)
        mujoco.mj_comVel(model, d)
        mujoco.mj_rne(model, d, 1, rne)
        expect = rne + model.dof_armature * a[i] + model.dof_damping * v[i]
        np.testing.assert_allclose(tau[i], expect, rtol=1e-9, atol=1e-9)


def test_the_offsets_are_slew_limited_and_centred_on_a_jump():
    x = np.zeros((40, 1))
    x[20:] = 1.0                     # a jump of 1 at row 20
    rate = np.array([0.1])
    fwd, bwd = slew(x, np.zeros(1), rate), slew(x, None, rate, backward=True)
    assert np.abs(np.diff(fwd, axis=0)).max() <= 0.1 + 1e-12
    assert fwd[19, 0] == 0.0 and fwd[29, 0] == pytest.approx(1.0)      # ramps after
    assert bwd[20, 0] == 1.0 and bwd[10, 0] == pytest.approx(0.0)      # ramps before
    centred = 0.5 * (fwd + bwd)
    assert centred[19, 0] + centred[20, 0] == pytest.approx(1.0)     # symmetric about it


def test_a_shipped_motion_tracks_five_times_better_with_feed_forward():
    motion = load_motion(MOTIONS / "wave_hello.toml")
    robot = motion.robot
    report = check_overshoot(motion.trajectory, robot.lower, robot.upper,
                             robot.max_velocity, robot.max_acceleration)
    errors, offsets = {}, {}
    for ff in (False, True):
        with MujocoBackend(robot, rate_hz=robot.rate_hz, clock="lockstep",
                           feedforward=ff) as arm:
            result = Streamer(arm, robot).run(motion.trajectory, report)
        assert result.stopped == "done", result.fault
        rows = result.log.rows()
        use = rows["phase"] == MOTION
        errors[ff] = np.abs(rows["measured"][use] - rows["commanded"][use]).max()
        offsets[ff] = result.feedforward
    assert errors[True] <= 0.2 * errors[False], errors
    assert offsets[False] is None
    sent = offsets[True]["joints"]
    assert set(sent) == set(robot.joint_names)
    # the shoulder holds about 1.8 N m of gravity over kp 42.2 N m/rad
    assert 0.03 < sent["shoulder"]["offset_max"] < 0.1
    assert 1.0 < sent["shoulder"]["torque_max"] < 8.2


def test_the_held_pose_does_not_sag_and_held_setpoint_stays_the_plans():
    robot = load_robot(WX250S)
    with MujocoBackend(robot, rate_hz=200, clock="lockstep") as arm:
        measured = arm.read().positions
        held = arm.held_setpoint()
        offset = arm.held_offset()
    np.testing.assert_allclose(held, np.zeros(6), atol=1e-12)      # the keyframe's pose
    assert np.abs(measured).max() < 1e-3                            # not the 0.045 rad sag
    assert offset[1] == pytest.approx(-0.0438, abs=0.002)        # -gravity / kp, shoulder


def test_the_emulated_bus_with_the_mjcfs_stiffness_tracks_better():
    """The offset law through the real SDK to the emulated chain on the MuJoCo arm, with
    each joint's stiffness its MJCF kp (what identify finds there): feed-forward on
    against off (no stiffness in the config: off, with the one line saying so)."""
    motion = load_motion(MOTIONS / "wx250s_tool_arc.toml")
    robot = motion.robot
    kp = [21.1, 42.2, 42.2, 21.1, 21.1, 7.7]
    stiff = dataclasses.replace(robot, joints=tuple(
        dataclasses.replace(j, stiffness=k) for j, k in zip(robot.joints, kp)))
    traj = motion.trajectory
    report = check_overshoot(traj, robot.lower, robot.upper, robot.max_velocity,
                             robot.max_acceleration)
    errors = {}
    for config in (robot, stiff):
        chain = chain_for_robot(config, physics="mujoco", clock="lockstep",
                                lockstep_dt=1 / 200, return_delay=0)
        chain.start()
        try:
            arm = DynamixelBackend(config, rate_hz=200, clock="lockstep",
                                   port=chain.port_path, watchdog_ms=1000)
            if config is robot:
                assert arm.feedforward is None
                assert arm.feedforward_note.startswith("feed-forward off: no stiffness")
                assert "waist, shoulder, elbow" in arm.feedforward_note
            else:
                assert arm.feedforward is not None
            with arm:
                result = Streamer(arm, config).run(traj, report)
        finally:
            chain.stop()
        assert result.stopped == "done", result.fault
        mts = result.move_to_start
        if config is stiff:
            # the bus opened holding the sagged pose: lifted onto the plan first
            assert mts is not None and mts.lift and mts.duration >= 0.3
        rows = result.log.rows()
        use = rows["phase"] == MOTION
        errors[config is stiff] = np.abs(rows["measured"][use]
                                         - rows["commanded"][use]).max(axis=0)
    # the servo's own lag remains (read before the tick's write, the firmware's
    # velocity feed-forward from finite differences of the goals)
    assert errors[True].max() <= 0.2 * errors[False].max(), errors


def _wx250s_copy(tmp_path, mjcf_edit, robot_edit=lambda s: s):
    """A copy of the wx250s config and MJCF in tmp_path, edited; its path."""
    xml = (ROOT / "sim" / "models" / "wx250s.xml").read_text()
    (tmp_path / "arm.xml").write_text(mjcf_edit(xml))
    toml = WX250S.read_text().replace('mjcf = "../../sim/models/wx250s.xml"',
                                      'mjcf = "arm.xml"')
    (tmp_path / "arm.toml").write_text(robot_edit(toml))
    return tmp_path / "arm.toml"


def _motion(tmp_path, robot, keyframes):
    lines = [f'robot = "{robot}"', 'kind = "catmull_rom"', ""]
    for t, q in keyframes:
        lines += ["[[keyframes]]", f"time = {t}", f"positions = {q}", ""]
    path = tmp_path / "m.toml"
    path.write_text("\n".join(lines))
    return path


def test_a_torque_beyond_the_actuators_is_refused_before_anything_moves(tmp_path, capsys):
    # the shoulder's two servos limited to 1 N m: holding the arm out needs more
    robot = _wx250s_copy(tmp_path, lambda x: x.replace(
        'actuatorfrcrange="-8.2 8.2"', 'actuatorfrcrange="-1.0 1.0"'))
    motion = _motion(tmp_path, robot, [(0, [0, 0, 0, 0, 0, 0]), (1.5, [0, 0.6, 0, 0, 0, 0]),
                                       (3, [0, 0, 0, 0, 0, 0])])
    log = tmp_path / "run.csv"
    code = main(["run", str(motion), "--json", "--no-plot", "--log", str(log)])
    out = json.loads(capsys.readouterr().out)
    assert code == 2 and out["ok"] is False and out["exit_code"] == 2
    m = re.search(r"feed-forward: (\w+) needs (-?[0-9.]+) N m at t=([0-9.]+) s, beyond its "
                  r"actuator force range (-?[0-9.]+) N m", out["error"])
    assert m and m.group(1) in ("shoulder", "elbow"), out["error"]
    assert abs(float(m.group(2))) > 1.0 and "nothing was sent" in out["error"]
    assert not log.exists()                              # the backend never opened
    # without the feed-forward the same motion runs (the servo saturates and sags)
    assert main(["run", str(motion), "--no-plot", "--no-feedforward", "--path-tolerance",
                 "3", "--goal-tolerance", "3", "--log", str(log)]) == 0


def test_a_setpoint_beyond_the_ctrlrange_is_refused_naming_the_joint(tmp_path, capsys):
    # the shoulder may not go below 0: at 0 the plan is in range, but holding the upper
    # arm up takes a setpoint 0.044 rad below it
    robot = _wx250s_copy(
        tmp_path,
        lambda x: x.replace('ctrlrange="-1.88496 1.98968"', 'ctrlrange="0 1.98968"'),
        lambda t: re.sub(r'(name = "shoulder"\nlower = )\S+', r"\g<1>0.0", t))
    motion = _motion(tmp_path, robot, [(0, [0, 0.3, 0, 0, 0, 0]), (1.5, [0, 0, 0, 0, 0, 0])])
    code = main(["run", str(motion), "--no-plot", "--log", str(tmp_path / "r.csv")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "Traceback" not in err[0]
    assert re.search(r"feed-forward: shoulder setpoint -0\.\d+ rad \(plan \+ offset\) at "
                     r"t=1\.\d+ s is beyond its ctrlrange 0\.0000 rad", err[0]), err
    assert not (tmp_path / "r.csv").exists()


def test_the_streamer_refuses_a_move_to_start_it_cannot_serve(tmp_path):
    """The streamer checks every tick it will send, the move-to-start's too: refused
    (FeedforwardRefused, exit 2) before the first write."""
    path = _wx250s_copy(tmp_path, lambda x: x.replace(
        'actuatorfrcrange="-8.2 8.2"', 'actuatorfrcrange="-2.5 2.5"'))
    robot = load_robot(path)
    motion = _motion(tmp_path, path, [(0, [0, 0, 0, 0, 0, 0]), (1, [0, 0.1, 0, 0, 0, 0])])
    m = load_motion(motion)
    report = check_overshoot(m.trajectory, robot.lower, robot.upper, robot.max_velocity,
                             robot.max_acceleration)
    # the motion alone is servable; from a start with the arm stretched out it is not
    arm = MujocoBackend(robot, rate_hz=200, clock="lockstep", initial=[0, 1.2, 0, 0, 0, 0])
    check_feedforward(arm.feedforward, m.trajectory, 200)
    with arm:
        with pytest.raises(FeedforwardRefused, match=r"shoulder needs -?\d\.\d+ N m at "
                           r"t=-\d") as info:
            Streamer(arm, robot).run(m.trajectory, report)
        assert info.value.exit_code == 2
        assert arm.data.time == 0.0                              # nothing was streamed


def test_no_feedforward_and_the_robot_key_turn_it_off(tmp_path):
    robot = load_robot(WX250S)
    assert robot.feedforward is True and np.isnan(robot.stiffness).all()
    assert MujocoBackend(robot, rate_hz=200).feedforward is not None
    assert MujocoBackend(robot, rate_hz=200, feedforward="off").feedforward is None
    off = load_robot(_wx250s_copy(tmp_path, lambda x: x,
                                  lambda t: t.replace('rate_hz = 200',
                                                      'rate_hz = 200\nfeedforward = false')))
    assert off.feedforward is False
    assert MujocoBackend(off, rate_hz=200).feedforward is None
    with pytest.raises(BackendError, match="feedforward = 'maybe': not on or off"):
        MujocoBackend(robot, rate_hz=200, feedforward="maybe")


def test_stiffness_is_read_per_joint_and_bad_values_name_the_key(tmp_path):
    def with_stiffness(value):
        return lambda t: t.replace("goal_tolerance = 0.15\n", f"goal_tolerance = 0.15\n"
                                   f"stiffness = {value}\n", 1)
    robot = load_robot(_wx250s_copy(tmp_path, lambda x: x, with_stiffness(42.2)))
    assert robot.stiffness[1] == 42.2 and np.isnan(robot.stiffness[[0, 2, 3, 4, 5]]).all()
    for bad, problem in (("-3", "must be positive"), ('"stiff"', "wrong type")):
        with pytest.raises(ConfigError, match=rf"joints\[1\]\.stiffness.*{problem}"):
            load_robot(_wx250s_copy(tmp_path, lambda x: x, with_stiffness(bad)))
    with pytest.raises(ConfigError, match="feedforward.*wrong type.*true or false"):
        load_robot(_wx250s_copy(tmp_path, lambda x: x, lambda t: t.replace(
            'rate_hz = 200', 'rate_hz = 200\nfeedforward = "yes"')))


def test_live_feeds_forward_every_piece(tmp_path):
    """live: each tick's offset from the switching trajectory's q, qdot, qddot: a move_to
    tracks far better with it than without."""
    from trajgen.live_stream import live

    robot = load_robot(WX250S)
    errors = {}
    for ff in (False, True):
        backend = MujocoBackend(robot, rate_hz=200, clock="lockstep", feedforward=ff)
        with live(backend, robot) as arm:
            arm.move_to([0.8, 0.5, -0.4, 0.3, 0.6, 0.5])
            arm.wait_until_rest()
            arm.move_to([0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
            arm.wait_until_rest()
        rows = arm.result.log.rows()
        use = rows["phase"] == MOTION
        errors[ff] = np.abs(rows["measured"][use] - rows["commanded"][use]).max()
    assert errors[True] <= 0.2 * errors[False], errors


def test_the_offset_rate_is_the_stated_fraction_of_the_velocity_limit():
    robot = load_robot(WX250S)
    arm = MujocoBackend(robot, rate_hz=200)
    assert isinstance(arm.feedforward, Feedforward)
    np.testing.assert_allclose(arm.feedforward.rate, OFFSET_RATE * robot.max_velocity / 200)
    motion = load_motion(MOTIONS / "vx300s_reach.toml")        # C1 keyframes: jumps
    vx = MujocoBackend(motion.robot, rate_hz=motion.robot.rate_hz)
    planned = check_feedforward(vx.feedforward, motion.trajectory, motion.robot.rate_hz)
    steps = np.abs(np.diff(np.vstack([np.zeros(motion.robot.n_joints), planned.offset]),
                           axis=0))
    assert (steps <= vx.feedforward.rate + 1e-12).all()


def test_live_refuses_a_change_beyond_the_servos_torque_and_goes_on():
    """A move_to whose waist would need more than its 4.1 N m (3.14 rad/s of damping is
    3.4 N m before any inertia) is refused as it is planned, naming the joint, the time
    after the switch and the torque; the session stays up and takes the next goal.  The
    arm at its old limits (the waist 3.14 rad/s and 8 rad/s^2), beyond the torque rule
    the shipped ones keep (trajgen.torque_rule: at those no move can need it)."""
    from trajgen.live import Refused
    from trajgen.live_stream import live

    robot = load_robot(WX250S)
    old = [(3.14, 8.0), (2.51, 4.8), (3.14, 6.0), (3.14, 10.0), (3.14, 10.0), (2.2, 12.0)]
    robot = dataclasses.replace(robot, joints=tuple(
        dataclasses.replace(j, max_velocity=v, max_acceleration=a)
        for j, (v, a) in zip(robot.joints, old)))
    backend = MujocoBackend(robot, rate_hz=200, clock="lockstep")
    with live(backend, robot) as arm:
        with pytest.raises(Refused, match=r"feed-forward: waist needs 4\.1\d+ N m at "
                           r"t=0\.\d+ s after the switch, beyond its actuator force range "
                           r"4\.1 N m"):
            arm.move_to([3.0, 0.9, 0.6, 0, 0, 0])
        arm.move_to([0.5, 0.3, 0.2, 0, 0, 0])
        state = arm.wait_until_rest()
    np.testing.assert_allclose(state.commanded, [0.5, 0.3, 0.2, 0, 0, 0], atol=1e-9)
    assert np.abs(state.measured - state.commanded).max() < 0.01      # held, no sag
    assert arm.result.stopped == "done"


def _pendulum_stiffness_law(ff_gear):
    """The pendulum's inverse dynamics with a servo of stiffness KP GEAR^2 whose velocity
    feed-forward of gear ``ff_gear`` acts on the goals it is sent."""
    from trajgen.feedforward import StiffnessLaw

    model, jm = pendulum()
    dyn = InverseDynamics(model, jm)
    k = KP * GEAR * GEAR
    law = StiffnessLaw([k], [-3.0], [3.0], [-50.0], [50.0], ff_gear=[ff_gear])
    return Feedforward(dyn, law, ["hinge"], [6.0], 200.0), k


def test_a_servo_feeding_forward_its_goals_gets_the_offset_whose_rate_it_feeds():
    """The Dynamixel law: a servo's velocity feed-forward (gear g) acts on the goal
    stream it is sent, plan and offset, differenced per tick, so the offset solves
    k o_k + g (o_k - o_(k-1)) rate = tau_k - g qdot_k on every tick (a lag of the share
    over k); live's per-tick step gives the same offsets; without a feed-forward on the
    goals (g = 0) it is share / k, tick by tick."""
    t = np.arange(0, 1.5, 1 / 200)
    q = (0.4 * np.sin(3 * t))[:, None]
    v, a = (1.2 * np.cos(3 * t))[:, None], (-3.6 * np.sin(3 * t))[:, None]
    ff, k = _pendulum_stiffness_law(B)
    assert ff.weight[0] == pytest.approx(k / (k + 200 * B))
    start = ff.at_rest(q[0])
    off = ff.plan(q, v, a, start=start).offset[:, 0]
    tau = ff.dynamics.torque(q, v, a)[:, 0]
    prev = np.r_[start[0], off[:-1]]
    np.testing.assert_allclose(k * off + B * (off - prev) * 200, tau - B * v[:, 0],
                               rtol=0, atol=1e-9)
    live, last = [], start.copy()
    for i in range(len(t)):
        last, breach = ff.step(q[i], v[i], a[i], last, i)
        assert breach is None
        live.append(last[0])
    np.testing.assert_allclose(live, off, atol=1e-12)
    plain, _ = _pendulum_stiffness_law(0.0)
    np.testing.assert_allclose(plain.plan(q, v, a, start=start).offset[:, 0],
                               (tau - B * v[:, 0]) / k, atol=1e-12)


class _Recording(DynamixelBackend):
    """The Dynamixel backend, keeping every offset it is sent."""

    def write(self, positions, velocities=None, offset=None):
        self.sent_offsets.append(None if offset is None else offset.copy())
        return super().write(positions, velocities, offset)


def _with_kp_stiffness(robot):
    from trajgen.backends.mujoco.model import robot_model

    model, jm = robot_model(robot)
    kp = [sum(model.actuator_gainprm[a, 0] * g * g for a, g in zip(d.actuators, d.gears))
          for d in jm.drives]
    return dataclasses.replace(robot, joints=tuple(
        dataclasses.replace(j, stiffness=float(s)) for j, s in zip(robot.joints, kp)))


def test_the_emulated_bus_follows_the_tool_within_a_millimetre_and_starts_without_a_kick():
    """vx300s_tool_circle through the real SDK to the emulated chain on the MuJoCo arm,
    stiffness the MJCF's kp: the emulated servo feeds forward the velocity of its goals,
    the offset's included (with share / k sent, the tool was 2.49 mm and a joint 5.2
    mrad off), and the move-to-start's settle runs until the offset has come to the
    motion's first one (cut short, it jumped by several mrad at the motion's first tick
    and kicked the arm)."""
    motion = load_motion(MOTIONS / "vx300s_tool_circle.toml")
    robot = _with_kp_stiffness(motion.robot)
    traj = motion.trajectory
    report = check_overshoot(traj, robot.lower, robot.upper, robot.max_velocity,
                             robot.max_acceleration)
    chain = chain_for_robot(robot, physics="mujoco", clock="lockstep", lockstep_dt=1 / 200,
                            return_delay=0)
    chain.start()
    try:
        arm = _Recording(robot, rate_hz=200, clock="lockstep", port=chain.port_path,
                         watchdog_ms=1000)
        arm.sent_offsets = []
        with arm:
            result = Streamer(arm, robot).run(traj, report)
    finally:
        chain.stop()
    assert result.stopped == "done", result.fault
    rows = result.log.rows()
    use = np.flatnonzero(rows["phase"] == MOTION)
    assert np.abs(rows["measured"][use] - rows["commanded"][use]).max() < 0.0025
    kin, path = motion.tool.kinematics, motion.tool.path
    xyz, _ = kin.forward(rows["measured"][use])
    mm = np.linalg.norm(xyz - path.position(path.t0 + (use - use[0]) / 200), axis=1) * 1e3
    assert mm.max() < 1.5, mm.max()
    sent = np.array(arm.sent_offsets[-len(rows["measured"]):])
    m0 = use[0]
    assert np.abs(sent[m0] - sent[m0 - 1]).max() < 1e-3      # no jump at the switch


def test_goal_current_bounds_the_torque_a_current_based_joint_may_need(tmp_path):
    """koch's gripper runs in current-based position at 300 mA of its XL330's 1750 mA
    Current Limit: the feed-forward's torque bound is that share of the MJCF's stall
    torque, so a 1 s close (up to 0.092 N m, most of it the servo's damping) is refused naming
    the gripper; the shipped 1.25 s close is not."""
    motion = load_motion(MOTIONS / "koch_pick.toml")
    robot = _with_kp_stiffness(motion.robot)
    arm = DynamixelBackend(robot, rate_hz=200, clock="lockstep", port="/dev/null")
    g = robot.joint_names.index("gripper")
    law = arm.feedforward.law
    assert law.torque_hi[g] == pytest.approx(0.52 * 300 / 1750)
    assert law.torque_hi[0] == pytest.approx(1.5)            # the XL430, position mode
    check_feedforward(arm.feedforward, motion.trajectory, 200)        # not refused
    text = (MOTIONS / "koch_pick.toml").read_text().replace(
        'robot = "../robots/', f'robot = "{ROOT / "configs" / "robots"}/')
    fast = text.replace("time = 3.25", "time = 3.0").replace("time = 4.65", "time = 4.4") \
        .replace("time = 5.85", "time = 5.6")
    (tmp_path / "fast.toml").write_text(fast)
    faster = load_motion(tmp_path / "fast.toml")
    with pytest.raises(FeedforwardRefused, match=r"gripper needs -0\.0[89]\d+ N m at t=2\.\d+ "
                                                 r"s, beyond its stall torque .*Goal Current"):
        check_feedforward(arm.feedforward, faster.trajectory, 200)


def _tool_mm(motion, rows) -> float:
    """The largest distance (mm) over the motion's ticks between the tool of the measured
    joints and the commanded tool path."""
    use = np.flatnonzero(rows["phase"] == MOTION)
    kin, path = motion.tool.kinematics, motion.tool.path
    xyz, _ = kin.forward(rows["measured"][use])
    rate = motion.robot.rate_hz
    return float((np.linalg.norm(xyz - path.position(path.t0 + (use - use[0]) / rate),
                                 axis=1) * 1e3).max())


@pytest.mark.parametrize("setting", ["model", "factory"])
def test_the_offset_follows_the_servos_feedforward_gain_and_the_tool_stays_on_path(setting):
    """The emulated servo's velocity feed-forward scales with its Feedforward 1st Gain
    (90): as the MJCF's _ff says (the default) or 0 (a factory servo).  trajgen reads 90
    at open and takes away the share that gain gives, the one the emulator applies (its
    own conversion of the register), so the tool of wx250s_tool_arc stays within 1.5 mm
    either way (with the MJCF's _ff share taken away at gain 0 it was 9.5 mm off)."""
    from sim.dynamixel.control_table import velocity_feedforward

    motion = load_motion(MOTIONS / "wx250s_tool_arc.toml")
    robot = _with_kp_stiffness(motion.robot)
    report = check_overshoot(motion.trajectory, robot.lower, robot.upper,
                             robot.max_velocity, robot.max_acceleration)
    chain = chain_for_robot(robot, physics="mujoco", clock="lockstep", lockstep_dt=1 / 200,
                            return_delay=0, velocity_feedforward=setting)
    chain.start()
    try:
        arm = DynamixelBackend(robot, rate_hz=200, clock="lockstep", port=chain.port_path,
                               watchdog_ms=1000)
        with arm:
            registers = arm.feedforward_registers()
            servos = [chain.servo(j.servo.id) for j in robot.joints]
            emulated = [chain.shafts.velocity_feedforward(s.index) for s in servos]
            ff = arm.feedforward
            np.testing.assert_array_equal(registers[:, 1],
                                          [s.get("Feedforward 1st Gain") for s in servos])
            np.testing.assert_allclose(ff.ff_gear, emulated, rtol=1e-12, atol=1e-12)
            result = Streamer(arm, robot).run(motion.trajectory, report)
    finally:
        chain.stop()
    assert result.stopped == "done", result.fault
    if setting == "factory":
        assert (registers == 0).all()
        assert (ff.ff_gear == 0).all() and (ff.weight == 1).all()     # offset = share / k
        assert arm.feedforward_note.endswith(
            "gain 0 (from address 90) on every joint, none taken away from the torque")
        q, v, a = (np.array([[0.1, 0.2, -0.3, 0.0, 0.4, 0.1]]), np.full((1, 6), 0.5),
                   np.zeros((1, 6)))
        tau, offset = ff.raw(q, v, a)
        np.testing.assert_allclose(offset, tau / ff.law.stiffness, rtol=1e-12)
    else:
        # the register nearest the MJCF's _ff gear at its stall torque (22 on the XM430s,
        # 33 on the XL430 of wrist_rotate)
        np.testing.assert_array_equal(registers[:, 1], [22, 22, 22, 22, 22, 33])
        np.testing.assert_allclose(emulated, [velocity_feedforward(22, 4.1),
                                              velocity_feedforward(22, 8.2),
                                              velocity_feedforward(22, 8.2),
                                              velocity_feedforward(22, 4.1),
                                              velocity_feedforward(22, 4.1),
                                              velocity_feedforward(33, 1.5)])
        assert "gains waist 22, shoulder 22" in arm.feedforward_note
        assert (ff.weight < 1).all()
    assert _tool_mm(motion, result.log.rows()) < 1.5


def test_the_feedforward_gains_are_read_at_open_and_an_acceleration_gain_turns_it_off():
    """Addresses 88 and 90 are read from every servo at open (one Sync Read of the 4
    bytes from 88): what the servos hold, whatever it is; a servo with an acceleration
    feed-forward (88 not 0), which the law does not model, turns the feed-forward off
    with one line naming the joint and the value."""
    robot = _with_kp_stiffness(load_robot(WX250S))
    chain = chain_for_robot(robot, return_delay=0)        # first order: 90 starts at 0
    chain.servo(4).write(90, (17).to_bytes(2, "little"))
    chain.servo(7).write(90, (300).to_bytes(2, "little"))
    chain.start()
    try:
        arm = DynamixelBackend(robot, rate_hz=200, port=chain.port_path)
        assert arm.feedforward_registers() is None              # not before the open
        with arm:
            registers = arm.feedforward_registers()
            gain = arm.feedforward.ff_gear.copy()
            note = arm.feedforward_note
        chain.servo(2).write(88, (5).to_bytes(2, "little"))
        again = DynamixelBackend(robot, rate_hz=200, port=chain.port_path)
        with again:
            off = again.feedforward, again.feedforward_note
    finally:
        chain.stop()
    np.testing.assert_array_equal(registers, [[0, 0], [0, 0], [0, 17], [0, 0], [0, 300],
                                              [0, 0]])
    from trajgen.backends.dynamixel.tables import velocity_feedforward_gain

    np.testing.assert_allclose(gain, [0, 0, velocity_feedforward_gain(17, 8.2), 0,
                                      velocity_feedforward_gain(300, 4.1), 0])
    assert note == ("feed-forward on: goal + torque / stiffness; servo velocity "
                    "feed-forward: gains waist 0, shoulder 0, elbow 17, forearm_roll 0, "
                    "wrist_angle 300, wrist_rotate 0 (from address 90)")
    assert off[0] is None
    assert off[1].startswith("feed-forward off: the servos' acceleration feed-forward "
                             "(Feedforward 2nd Gain, address 88) is shoulder 5, ")
