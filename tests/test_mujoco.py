"""The MuJoCo arm model and backend: the model matches the config, the servo model behaves
as its gains say, the clocks and the stop policies do what they claim, bad models fail
with a clear message."""

from __future__ import annotations

import json
import re
import time
from pathlib import Path

import mujoco
import numpy as np
import pytest

from trajgen.backends import get_backend
from trajgen.backends.mujoco import JointMap, MujocoBackend, load_model, tool_path
from trajgen.errors import BackendError
from trajgen.robot import load_robot

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "robots" / "wx250s.toml"
MJCF = ROOT / "sim" / "models" / "wx250s.xml"


@pytest.fixture(scope="module")
def robot():
    return load_robot(CONFIG)


@pytest.fixture(scope="module")
def model():
    return load_model(MJCF)


def test_the_config_names_this_model(robot):
    assert Path(robot.mjcf).resolve() == MJCF
    assert get_backend("mujoco") is MujocoBackend


def test_joints_and_ranges_equal_the_config(robot, model):
    # the MJCF's joint ranges are the servos' published ranges (the config's servo.range);
    # the config's joint limits are inside them by the range rule's margins
    from trajgen.range_rule import servo_range

    names = [model.joint(i).name for i in range(model.njnt)]
    assert names == list(robot.joint_names)
    ranges = np.array([model.jnt_range[i] for i in range(model.njnt)])
    low, high = servo_range(robot)
    assert np.array_equal(ranges[:, 0], low) and np.array_equal(ranges[:, 1], high)
    assert (ranges[:, 0] < robot.lower).all() and (robot.upper < ranges[:, 1]).all()
    assert all(model.jnt_limited)


def test_primitive_geoms_gravity_and_tool_site(model):
    mesh = int(mujoco.mjtGeom.mjGEOM_MESH)
    assert model.nmesh == 0 and all(int(t) != mesh for t in model.geom_type)
    assert np.allclose(model.opt.gravity, [0, 0, -9.81])
    assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "tool_tip") >= 0


def test_servo_actuators_resemble_x_series(robot, model):
    jm = JointMap(model, robot.joint_names)
    kp = model.actuator_gainprm[np.arange(model.nu)[jm.position_act], 0]
    single, dual, xl = 21.1, 42.2, 7.7
    assert np.allclose(kp, [single, dual, dual, single, single, xl])
    # Torque limits are the stall torques: XM430-W350 4.1 N m (two on shoulder and elbow),
    # XL430-W250 1.5 N m on wrist_rotate.
    assert np.allclose(model.jnt_actfrcrange[:, 1], [4.1, 8.2, 8.2, 4.1, 4.1, 1.5])
    assert jm.velocity_act is not None
    # The feed-forward gear equals the joint damping, so ctrl = velocity cancels it.
    ff = np.arange(model.nu)[jm.velocity_act]
    assert np.allclose(model.actuator_gear[ff, 0], model.dof_damping)


def test_forward_kinematics_of_the_zero_pose_matches_the_description(robot, model):
    jm = JointMap(model, robot.joint_names)
    tip = tool_path(model, jm, np.zeros((1, 6)))[0]
    # x: elbow offset + forearm + lower forearm + wrist + gripper to ee_gripper_link;
    # z: waist height + shoulder height + upper arm (Interbotix wx250s description).
    x = 0.04975 + 0.175 + 0.075 + 0.065 + 0.043 + 0.023 + 0.027575
    assert np.allclose(tip, [x, 0.0, 0.072 + 0.03865 + 0.25], atol=1e-9)


# The Interbotix wx250s description's inertials: link -> [(mass, com xyz, inertia-frame
# rpy, (ixx, iyy, izz, ixy, ixz, iyz)), ...] in the link frame (several parts: the passive
# gripper links ride on gripper_link; the fingers at +-25 mm, as the model's finger geoms).
PUBLISHED_INERTIALS = {
    "shoulder_link": [(0.480879, (0.0000223482, 0.0000414609, 0.0066287), (0, 0, np.pi / 2),
                       (0.000379, 0.0005557, 0.0005889, 0.0000000022, -0.0000003561,
                        0.0000012245))],
    "upper_arm_link": [(0.430811, (0.0171605, 0.0000002725, 0.191323), (0, 0, np.pi / 2),
                        (0.003463, 0.003587, 0.0004566, -0.0000000001, -0.0000000002,
                         0.0004272))],
    "upper_forearm_link": [(0.234589, (0.107963, 0.000115876, 0), (0, 0, 0),
                            (0.00003971, 0.0008878, 0.000888, 0.0000023528, 0, 0))],
    "lower_forearm_link": [(0.220991, (0.0374395, 0.00522252, 0), (np.pi, 0, 0),
                            (0.00006369, 0.0001677, 0.0001834, -0.00002292, 0, 0))],
    "wrist_link": [(0.084957, (0.04236, -0.000010663, 0.010577), (0, 0, np.pi / 2),
                    (0.00003082, 0.00002822, 0.00003152, 0.0000000191, 0.0000000023,
                     0.0000025481))],
    "gripper_link": [
        (0.072885, (0.021631, 0.0000002516, 0.01141), (0, 0, np.pi / 2),
         (0.00002537, 0.00001836, 0.00001674, 0, 0, 0.000000434)),
        (0.034199, (0.043 + 0.009687, 0.0000008177, 0.004962), (0, 0, np.pi / 2),
         (0.0000074125, 0.00002843, 0.0000286, -0.0000000008, -0.0000000006, -0.0000013889)),
        (0.016246, (0.066 + 0.013816, 0.025, 0), (np.pi, np.pi, np.pi / 2),
         (0.000004731, 0.0000015506, 0.0000037467, -0.000000456, 0, 0)),
        (0.016246, (0.066 + 0.013816, -0.025, 0), (0, np.pi, np.pi / 2),
         (0.000004731, 0.0000015506, 0.0000037467, 0.000000456, 0, 0)),
    ],
}


def _rpy(roll, pitch, yaw):
    """URDF rpy (fixed axes x, y, z) as a rotation matrix."""
    c, s = np.cos, np.sin
    rx = np.array([[1, 0, 0], [0, c(roll), -s(roll)], [0, s(roll), c(roll)]])
    ry = np.array([[c(pitch), 0, s(pitch)], [0, 1, 0], [-s(pitch), 0, c(pitch)]])
    rz = np.array([[c(yaw), -s(yaw), 0], [s(yaw), c(yaw), 0], [0, 0, 1]])
    return rz @ ry @ rx


def test_inertials_are_the_published_ones(model):
    # Mass, centre of mass and the full inertia tensor (products of inertia included) of
    # each body, against the description's numbers; the gripper body is the composite of
    # its parts (parallel axes).  The model had dropped the products (the upper arm's
    # ixz is as large as its izz) and put the gripper's centre of mass 8 mm short.
    for name, parts in PUBLISHED_INERTIALS.items():
        mass = sum(m for m, *_ in parts)
        com = sum(m * np.array(x) for m, x, *_ in parts) / mass
        tensor = np.zeros((3, 3))
        for m, x, rpy, (ixx, iyy, izz, ixy, ixz, iyz) in parts:
            r = _rpy(*rpy)
            local = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
            d = np.array(x) - com
            tensor += r @ local @ r.T + m * (d @ d * np.eye(3) - np.outer(d, d))
        b = model.body(name)
        frame = np.empty(9)
        mujoco.mju_quat2Mat(frame, b.iquat)
        frame = frame.reshape(3, 3)
        got = frame @ np.diag(b.inertia) @ frame.T
        assert b.mass[0] == pytest.approx(mass, rel=1e-6), name
        assert np.allclose(b.ipos, com, atol=1e-6), (name, b.ipos, com)
        assert np.allclose(got, tensor, rtol=0, atol=1e-9), (name, got, tensor)


def test_held_pose_sags_by_gravity_over_kp(robot):
    """The position loop is a spring of stiffness kp: it holds a pose against gravity with
    an error of gravity torque / kp (the basis of the tracking bounds); without the
    feed-forward, which holds it where it is."""
    arm = MujocoBackend(robot, rate_hz=200, clock="lockstep", feedforward=False)
    with arm:
        sagged = arm.read().positions
        d = mujoco.MjData(arm.model)
        mujoco.mj_forward(arm.model, d)           # zero pose, at rest
        predicted = -d.qfrc_bias / arm.model.actuator_gainprm[:6, 0]
    assert abs(predicted[1]) > 0.03                 # the shoulder does sag visibly
    frictionloss = arm.model.dof_frictionloss / arm.model.actuator_gainprm[:6, 0]
    assert np.all(np.abs(sagged - predicted) <= 0.1 * np.abs(predicted) + frictionloss + 1e-4)


def test_a_stiffer_position_p_gain_scales_kp_and_cuts_the_sag(robot):
    with MujocoBackend(robot, rate_hz=200, clock="lockstep", feedforward=False) as soft:
        sag_800 = soft.read().positions
    with MujocoBackend(robot, rate_hz=200, clock="lockstep", position_p_gain="3200",
                       feedforward=False) as stiff:
        sag_3200 = stiff.read().positions
        kp = stiff.model.actuator_gainprm[:6, 0]
        assert np.allclose(stiff.model.actuator_biasprm[:6, 1], -kp)
    assert np.allclose(kp, 4 * np.array([21.1, 42.2, 42.2, 21.1, 21.1, 7.7]))
    assert sag_3200[1] == pytest.approx(sag_800[1] / 4, rel=0.15)
    with pytest.raises(BackendError, match=r"position_p_gain = 0: out of range; expected > 0 "
                                           r"and <= 16383 \(the Position P Gain register\)"):
        MujocoBackend(robot, rate_hz=200, position_p_gain=0)


def test_lockstep_advances_exactly_one_period_per_write(robot):
    for rate in (200, 500, 333):
        arm = MujocoBackend(robot, rate_hz=rate, clock="lockstep")
        assert arm.substeps * arm.model.opt.timestep == pytest.approx(1 / rate, rel=1e-12)
        assert arm.model.opt.timestep <= 0.002 + 1e-12
        with arm:
            q = arm.read().positions
            for _ in range(37):
                assert arm.write(q).ok
            assert arm.read().time == pytest.approx(37 / rate, abs=1e-9)


@pytest.mark.realtime
def test_realtime_follows_the_wall_clock(robot):
    arm = MujocoBackend(robot, rate_hz=200, clock="realtime")
    with arm:
        start = time.perf_counter()
        time.sleep(0.25)
        t_sim = arm.read().time
        elapsed = time.perf_counter() - start
    assert 0.2 <= t_sim <= elapsed + 0.05


def test_stop_policies(robot):
    def after_stop(policy):
        arm = MujocoBackend(robot, rate_hz=200, clock="lockstep", initial=[0, 0.5, -0.5, 0, 0, 0])
        with arm:
            q0 = arm.read().positions
            arm.stop(policy)
            mujoco.mj_step(arm.model, arm.data, 250)   # 0.5 s of physics after the stop
            return arm.read().positions - q0

    assert np.max(np.abs(after_stop("hold"))) < 1e-3
    assert abs(after_stop("torque_off")[1]) > 0.2          # the shoulder falls


def test_initial_pose_and_its_length(robot):
    arm = MujocoBackend(robot, rate_hz=200, clock="lockstep", initial="0.3,0,0,0,0,-0.4")
    with arm:
        q = arm.read().positions
    assert q[0] == pytest.approx(0.3, abs=5e-3) and q[5] == pytest.approx(-0.4, abs=5e-3)
    with pytest.raises(BackendError, match="initial"):
        MujocoBackend(robot, rate_hz=200, initial=[0, 0])


@pytest.mark.parametrize("initial, message", [
    ("a,b,c,d,e,f", "not a list of numbers"),      # not a ValueError traceback
    ("0,0,0,0,0,nan", "outside the model's joint range"),  # not a NaN qpos, MuJoCo reset
    ([0, 0, 0, 0, 0, 5.0], "wrist_rotate is outside the model's joint range"),
])
def test_a_bad_initial_pose_is_a_backend_error(robot, initial, message):
    with pytest.raises(BackendError, match=message) as err:
        MujocoBackend(robot, rate_hz=200, initial=initial)
    assert err.value.exit_code == 2 and "\n" not in str(err.value)


def test_a_position_p_gain_that_is_not_a_number_is_a_backend_error(robot):
    # "not a number", as every backend option says it (it said "out of range")
    with pytest.raises(BackendError, match="position_p_gain = 'abc': not a number"):
        MujocoBackend(robot, rate_hz=200, position_p_gain="abc")


def _edited_model(tmp_path, old, new, name="edited.xml"):
    source = tmp_path / name
    text = source.read_text() if source.exists() else MJCF.read_text()
    assert re.search(old, text)
    path = tmp_path / name
    path.write_text(re.sub(old, new, text))
    return path


def test_joint_mismatch_lists_both_sets(robot, tmp_path):
    path = _edited_model(tmp_path, r'name="elbow"', 'name="elbow_pitch"')
    with pytest.raises(BackendError) as err:
        MujocoBackend(robot, rate_hz=200, mjcf=path)
    message = str(err.value)
    assert str(path) in message and "'elbow'" in message and "'elbow_pitch'" in message
    assert "\n" not in message


def test_an_mjcf_that_does_not_load_gives_mujocos_message_and_the_path(robot, tmp_path):
    path = tmp_path / "broken.xml"
    path.write_text("<mujoco><worldbody><body><joint name='waist'/></body></worldbod></mujoco>")
    with pytest.raises(BackendError) as err:
        MujocoBackend(robot, rate_hz=200, mjcf=path)
    assert str(path) in str(err.value) and "MuJoCo could not load" in str(err.value)
    with pytest.raises(BackendError, match="not found"):
        MujocoBackend(robot, rate_hz=200, mjcf=tmp_path / "missing.xml")


def test_a_joint_without_position_actuator_is_refused(robot, tmp_path):
    path = _edited_model(tmp_path, r'<position name="elbow"[^>]*/>', "")
    with pytest.raises(BackendError, match="'elbow' has no position actuator"):
        MujocoBackend(robot, rate_hz=200, mjcf=path)


def test_a_position_actuator_with_a_gear_gets_gear_times_the_setpoint(robot, tmp_path):
    # ctrl is the actuator length, gear x angle: sent unchanged with gear 2 the waist went
    # to half of every setpoint.  Now ctrl = gear x setpoint, and a ctrlrange that lets
    # only half the angles through is refused.
    path = _edited_model(tmp_path, r'(<position name="waist" joint="waist")', r'\1 gear="2"')
    with pytest.raises(BackendError, match="'waist' clamps setpoints to .* gear 2") as err:
        MujocoBackend(robot, rate_hz=200, mjcf=path)
    assert str(path) in str(err.value)
    path = _edited_model(tmp_path, r'(<position name="waist" joint="waist" gear="2" '
                                   r'class="xm430") ctrlrange="[^"]*"',
                         r'\1 ctrlrange="-6.3 6.3"')
    with MujocoBackend(robot, rate_hz=200, clock="lockstep", mjcf=path) as arm:
        q = arm.read().positions
        q[0] = 0.4
        for _ in range(400):
            arm.write(q)
        assert arm.read().positions[0] == pytest.approx(0.4, abs=0.01)
        assert arm.held_setpoint()[0] == pytest.approx(0.4)


def test_a_ctrlrange_inside_the_joint_limits_is_refused(robot, tmp_path):
    # MuJoCo clamps ctrl to ctrlrange: setpoints the streamer proved inside the limits
    # would be clipped silently.
    path = _edited_model(tmp_path, r'ctrlrange="-1.88496 1.98968"', 'ctrlrange="-1.5 1.5"')
    with pytest.raises(BackendError, match="'shoulder' clamps setpoints"):
        MujocoBackend(robot, rate_hz=200, mjcf=path)


def test_a_user_model_without_feed_forward_still_runs(robot, tmp_path):
    path = _edited_model(tmp_path, r'<motor name="\w+_ff"[^>]*/>', "")
    arm = MujocoBackend(robot, rate_hz=200, clock="lockstep", mjcf=path)
    assert arm.map.velocity_act is None
    with arm:
        q = arm.read().positions
        assert arm.write(q, np.ones(6)).ok


def test_rate_and_clock_are_validated(robot):
    with pytest.raises(BackendError, match="cannot run at this rate"):
        MujocoBackend(robot, rate_hz=0)
    with pytest.raises(BackendError, match="cannot run at this rate"):
        MujocoBackend(robot, rate_hz=MujocoBackend.max_rate_hz * 2)
    with pytest.raises(BackendError, match="clock"):
        MujocoBackend(robot, rate_hz=200, clock="sundial")
    with pytest.raises(BackendError, match="stop policy"):
        MujocoBackend(robot, rate_hz=200, stop_policy="brake")


@pytest.mark.parametrize("clock", ["lockstep", "realtime"])
def test_divergence_is_a_fault_not_an_exception(robot, tmp_path, monkeypatch, clock):
    monkeypatch.chdir(tmp_path)          # MuJoCo appends its warning to ./MUJOCO_LOG.TXT
    # An absurd gain without a torque limit makes the explicit position loop blow up.
    path = _edited_model(tmp_path, r'<position kp="21.1"/>', '<position kp="1e12"/>')
    path = _edited_model(tmp_path, r'actuatorfrcrange="-4.1 4.1"', "")
    arm = MujocoBackend(robot, rate_hz=200, clock=clock, mjcf=path, settle_s=0.0)
    with arm:
        q = np.array([1.0, 0, 0, 0, 0, 0])
        results = []
        for _ in range(50):
            results.append(arm.write(q))
            if clock == "realtime":
                time.sleep(0.002)
        if clock == "realtime":
            # Latched: once diverged, no call integrates again (each would restart from
            # MuJoCo's reset at t=0 and re-simulate all the wall time since open).
            t_after = arm.data.time
            time.sleep(0.01)
            assert not arm.write(q).ok and not arm.write(q).ok
            assert arm.data.time == t_after
    faults = [r for r in results if not r.ok]
    assert faults and "diverged" in faults[0].reason
    first = results.index(faults[0])
    assert all(not r.ok for r in results[first:])


def test_view_without_a_display_is_a_clear_error(robot, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(BackendError, match="needs a display"):
        MujocoBackend(robot, rate_hz=200, view=True)


VIDEO_RENDER_CALLS = """
import sys
import mujoco
import numpy as np
from trajgen.backends.mujoco import MujocoBackend
from trajgen.robot import load_robot

calls = {"in_write": False, "during_write": 0, "total": 0}
for name in ("render", "update_scene"):
    original = getattr(mujoco.Renderer, name)
    def counted(self, *args, _original=original, **kwargs):
        calls["total"] += 1
        calls["during_write"] += calls["in_write"]
        return _original(self, *args, **kwargs)
    setattr(mujoco.Renderer, name, counted)

robot = load_robot(sys.argv[1])
arm = MujocoBackend(robot, rate_hz=200, clock="lockstep", video=sys.argv[2])
with arm:
    q = arm.read().positions
    for k in range(60):
        calls["in_write"] = True
        arm.write(q + np.r_[0.02 * k, np.zeros(5)])
        calls["in_write"] = False
print(calls["during_write"], calls["total"])
"""


def test_recording_a_video_does_not_stall_the_control_loop(tmp_path):
    # Rendering inside write() costs tens of ms per frame with software GL, so a realtime
    # run with --video would skip most of its ticks (850 of 1201 for wave_hello here).
    # No rendering may happen inside write(); the frames are rendered at close.
    # (Counted, not timed: a timed assertion fails whenever the shared machine stalls.)
    import os
    import subprocess
    import sys

    script, gif = tmp_path / "timing.py", tmp_path / "t.gif"
    script.write_text(VIDEO_RENDER_CALLS)
    env = dict(os.environ, MUJOCO_GL="egl", PYTHONPATH=str(ROOT))
    proc = subprocess.run([sys.executable, str(script), str(CONFIG), str(gif)], cwd=tmp_path,
                          env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    during_write, total = map(int, proc.stdout.split())
    assert during_write == 0 and total >= 3
    from PIL import Image

    with Image.open(gif) as im:
        assert im.n_frames >= 3             # 4 captured; the arm turns between them


VIDEO_SHADOW = """
import sys
from trajgen.backends.mujoco import MujocoBackend
from trajgen.robot import load_robot

arm = MujocoBackend(load_robot(sys.argv[1]), rate_hz=200, clock="lockstep", video=sys.argv[2])
with arm:
    print(arm.recorder._renderer._mjr_context.shadowSize, arm.model.vis.quality.shadowsize)
"""


def test_the_video_renders_a_1024_px_shadow_map_and_leaves_the_model_s(tmp_path):
    # MuJoCo's default 4096 px shadow map was most of a frame's cost in software GL
    import os
    import subprocess
    import sys

    script = tmp_path / "shadow.py"
    script.write_text(VIDEO_SHADOW)
    env = dict(os.environ, MUJOCO_GL="egl", PYTHONPATH=str(ROOT))
    proc = subprocess.run([sys.executable, str(script), str(CONFIG), str(tmp_path / "s.gif")],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["1024", "4096"]


def _frames(video: Path) -> list[np.ndarray]:
    """The frames of a .gif (PIL) or .mp4 (imageio-ffmpeg) as (H, W, 3) float arrays."""
    if video.suffix == ".mp4":
        import imageio_ffmpeg

        reader = imageio_ffmpeg.read_frames(str(video))
        meta = reader.__next__()
        width, height = meta["size"]
        return [np.frombuffer(f, np.uint8).reshape(height, width, 3).astype(float)
                for f in reader]
    from PIL import Image

    with Image.open(video) as im:
        frames = []
        for k in range(im.n_frames):
            im.seek(k)
            frames.append(np.asarray(im.convert("RGB"), dtype=float))
        return frames


@pytest.mark.parametrize("user_gl, suffix", [("egl", ".gif"), (None, ".gif"), (None, ".mp4")])
def test_offscreen_video_of_a_short_run(tmp_path, user_gl, suffix):
    """`trajgen run --video out.gif` (or .mp4) renders offscreen: with the user's MUJOCO_GL,
    or, headless and unset (as the README's command runs), with EGL chosen for them."""
    import os
    import subprocess
    import sys

    motion = tmp_path / "nod.toml"
    motion.write_text(
        f'robot = "{CONFIG}"\nkind = "catmull_rom"\nunits = "deg"\n'
        '[[keyframes]]\ntime = 0.0\npositions = [0, 0, 0, 0, 0, 0]\n'
        '[[keyframes]]\ntime = 0.6\npositions = [10, -5, -10, 0, -10, 20]\n'
        '[[keyframes]]\ntime = 1.2\npositions = [0, 0, 0, 0, 0, 0]\n')
    video = tmp_path / f"nod{suffix}"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    for name in ("MUJOCO_GL", "DISPLAY", "WAYLAND_DISPLAY"):
        env.pop(name, None)
    if user_gl:
        env["MUJOCO_GL"] = user_gl
    proc = subprocess.run([sys.executable, "-m", "trajgen", "run", str(motion), "--video", str(video),
                           "--no-plot", "--quiet", "--log", str(tmp_path / "nod.csv")],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    frames = _frames(video)
    assert frames[0].shape == (240, 320, 3) and len(frames) >= 15
    first, middle = frames[0], frames[len(frames) // 2]
    assert first.std() > 10 and np.abs(first - middle).mean() > 0.05     # a picture, and it moves


def test_mp4_without_imageio_ffmpeg_is_a_clear_error(robot, monkeypatch, tmp_path):
    monkeypatch.setitem(__import__("sys").modules, "imageio_ffmpeg", None)   # not installed
    with pytest.raises(BackendError, match=r"imageio-ffmpeg.*trajgen\[video\]"):
        MujocoBackend(robot, rate_hz=200, video=tmp_path / "run.mp4")
    with pytest.raises(BackendError, match=r"\.gif or \.mp4"):
        MujocoBackend(robot, rate_hz=200, video=tmp_path / "run.avi")


VIDEO_CADENCE = """
import sys
import numpy as np
from trajgen.backends.mujoco import MujocoBackend
from trajgen.robot import load_robot

robot = load_robot(sys.argv[1])
rate, ticks = float(sys.argv[3]), int(sys.argv[4])
arm = MujocoBackend(robot, rate_hz=rate, clock="lockstep", video=sys.argv[2])
with arm:
    q = arm.read().positions
    for k in range(ticks):
        arm.write(q + np.r_[0.5 * k / ticks, np.zeros(5)])    # turns in every frame
print(arm.recorder.frame_every, len(arm.recorder.frames))
"""


def _record(tmp_path, video: Path, rate: float, ticks: int) -> tuple[int, int]:
    """Run the backend at rate for ticks with --video, out of process (MUJOCO_GL=egl must
    be set before mujoco is imported); (frame_every, frames captured)."""
    import os
    import subprocess
    import sys

    script = tmp_path / "cadence.py"
    script.write_text(VIDEO_CADENCE)
    env = dict(os.environ, MUJOCO_GL="egl", PYTHONPATH=str(ROOT))
    proc = subprocess.run([sys.executable, str(script), str(CONFIG), str(video), str(rate),
                           str(ticks)], cwd=tmp_path, env=env, capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    every, captured = map(int, proc.stdout.split())
    return every, captured


@pytest.mark.parametrize("rate", [200, 60])
def test_a_gif_plays_in_the_motions_time(tmp_path, rate):
    # A GIF stores frame durations in centiseconds: at 200 Hz a frame every 13 ticks is
    # 65 ms, which PIL wrote as 60 ms, so the GIF played 8 % fast (60 Hz: 66.7 -> 60 ms,
    # 10 %).  Per-frame durations from the rounded cumulative times keep the total right.
    from PIL import Image

    gif = tmp_path / "run.gif"
    every, captured = _record(tmp_path, gif, rate, ticks=40 * round(rate / 15))
    period_ms = 1000.0 * every / rate
    with Image.open(gif) as im:
        durations = []
        for k in range(im.n_frames):
            im.seek(k)
            durations.append(im.info["duration"])
    assert captured == 40 and len(durations) == captured      # no frame merged or lost
    assert abs(sum(durations) - captured * period_ms) <= 10.0, (sum(durations), period_ms)
    assert all(abs(d - period_ms) < 10.0 for d in durations), durations   # evenly paced


def test_an_mp4_plays_at_rate_over_frame_every(tmp_path):
    import subprocess

    import imageio_ffmpeg

    mp4 = tmp_path / "run.mp4"
    every, captured = _record(tmp_path, mp4, 200, ticks=40 * 13)
    fps = 200 / every                                          # 15.3846... frames/s
    reader = imageio_ffmpeg.read_frames(str(mp4))
    meta = reader.__next__()
    n = sum(1 for _ in reader)
    assert n == captured == 40
    assert meta["fps"] == pytest.approx(fps, abs=0.005)       # ffmpeg prints 2 decimals
    # Exactly: the last frame's timestamp is (n - 1) frame periods (ffmpeg's showinfo
    # prints pts_time to the timescale's precision).
    log = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-hide_banner", "-i", str(mp4),
                          "-vf", "showinfo", "-f", "null", "-"], capture_output=True,
                         text=True, timeout=60).stderr
    pts = [float(x) for x in re.findall(r"pts_time:\s*([0-9.]+)", log)]
    assert len(pts) == n
    assert pts[-1] - pts[0] == pytest.approx((n - 1) / fps, abs=1e-4)


def test_run_view_without_a_display_names_the_view_flag(monkeypatch, tmp_path, capsys):
    """The viewer's refusal names --view, the flag the user typed (it said --option
    view); nothing runs."""
    from trajgen.cli import main

    for name in ("DISPLAY", "WAYLAND_DISPLAY"):
        monkeypatch.delenv(name, raising=False)
    log = tmp_path / "v.csv"
    code = main(["run", str(ROOT / "configs" / "motions" / "wave_hello.toml"), "--view",
                 "--no-plot", "--log", str(log)])
    err = capsys.readouterr().err.strip()
    assert code == 2 and err.startswith("trajgen: error: --view: the viewer needs a display")
    assert "--option" not in err and not log.exists()


def test_the_initial_flag_says_its_default_is_the_keyframe():
    from trajgen.cli import build_parser

    parser = build_parser()
    for verb in ("run", "live"):
        sub = parser._subparsers._group_actions[0].choices[verb]
        (action,) = [a for a in sub._actions if "--initial" in a.option_strings]
        text = " ".join(action.help.split())
        assert "default: the model's keyframe" in text and "qpos0" in text, text
        assert text.index("keyframe") < text.index("qpos0")


UNSTABLE_XML = """<mujoco>
  <compiler angle="radian"/>
  <option timestep="0.002"/>
  <worldbody>
    <body name="l1">
      <joint name="a" type="hinge" axis="0 1 0" range="-2 2"/>
      <geom type="capsule" size="0.02" fromto="0 0 0 0.2 0 0" mass="0.3"/>
      <body name="l2" pos="0.2 0 0">
        <joint name="b" type="hinge" axis="0 1 0" range="-2 2"/>
        <geom type="capsule" size="0.02" fromto="0 0 0 0.2 0 0" mass="0.2"/>
      </body>
    </body>
  </worldbody>
  <actuator><position joint="a" kp="5"/><position joint="b" kp="1e6"/></actuator>
  <keyframe><key name="home" qpos="0.3 0.5"/></keyframe>
</mujoco>"""


def test_a_simulation_that_diverges_in_the_settle_is_named(tmp_path, monkeypatch, capsys):
    """kp 1e6 on a 0.2 kg link at a 2 ms step: MuJoCo finds a huge acceleration during
    the settle before time 0, resets the state and counts a warning.  That is the fault,
    named before the first tick (it was a path-tolerance fault of thousands of rad at
    t=0.01 s); MuJoCo's own warning is one trajgen warning line, and no MUJOCO_LOG.TXT
    appears in the working folder."""
    from trajgen.cli import main

    (tmp_path / "arm.xml").write_text(UNSTABLE_XML)
    joints = "".join(f'[[joints]]\nname = "{n}"\nlower = -1.5\nupper = 1.5\n'
                     "max_velocity = 2.0\nmax_acceleration = 8.0\n" for n in "ab")
    (tmp_path / "arm.toml").write_text(f'name = "arm"\n[model]\nmjcf = "arm.xml"\n{joints}')
    (tmp_path / "m.toml").write_text('robot = "arm.toml"\n[[keyframes]]\ntime = 0\n'
                                     "positions = [0.3, 0.5]\n[[keyframes]]\ntime = 1\n"
                                     "positions = [0.5, 0.7]\n")
    monkeypatch.chdir(tmp_path)
    arm = MujocoBackend(load_robot(tmp_path / "arm.toml"), rate_hz=100, clock="lockstep")
    with arm:
        state = arm.read()
        assert state.fault.startswith("simulation diverged during the 2 s settle")
        assert not arm.write(state.positions).ok
    code = main(["run", "m.toml", "--json", "--no-plot", "--log", "l.csv"])
    out, err = capsys.readouterr()
    summary = json.loads(out)
    assert code == 1 and summary["stopped"] == "fault" and summary["ticks"] == 0
    assert summary["fault"].startswith("backend fault before the first tick: simulation "
                                       "diverged during the 2 s settle"), summary["fault"]
    assert "huge acceleration at MJCF joint" in summary["fault"]
    assert "path tolerance" not in summary["fault"]
    assert all(line.startswith("trajgen: ") for line in err.splitlines() if line), err
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()
