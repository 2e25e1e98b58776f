"""Tool-space motions (trajgen.tool): the tool of the shipped arms along a line and a
circle within the stated deviation, checked by MuJoCo's own forward kinematics against
the geometry; slerp and the C1 blend against their closed forms about a fixed axis; the
eased parameter starting and ending at rest; a path that swings past a keyframe on an
axis reported and refused; an unreachable keyframe refused with its residual; every bad
input one line, exit 2; and the run on MuJoCo, whose measured tool stays within the
deviation plus what its joints' tracking error moves it."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import mujoco
import numpy as np
import pytest

from trajgen.backends.mujoco import MujocoBackend, tool_path
from trajgen.backends.mujoco.model import robot_model
from trajgen.cli import main
from trajgen.gate import Policy, pass_gate
from trajgen.log import MOTION
from trajgen.motion import load_motion
from trajgen.splines import catmull_rom
from trajgen.stream import Streamer
from trajgen.tool import ToolPath, ease, quat_from_rpy, rotation_angle_deg

ROOT = Path(__file__).resolve().parents[1]
ROBOTS = ROOT / "configs" / "robots"
MOTIONS = ROOT / "configs" / "motions"
TOL_MM, TOL_DEG = 1.0, 1.0
#: the tracking tolerance of the motions written here: above the 20-26 mm the arm sags
#: without feed-forward (the shipped motions at the default are in test_tool_tracking.py)
TRACKING = "tracking = { position_mm = 40.0, orientation_deg = 15.0 }"
#: where each arm draws: a point in front of it at a comfortable height, tool pitch (deg)
ARMS = {"vx300s": ((0.40, 0.0, 0.25), 50.0), "wx250s": ((0.32, 0.0, 0.20), 50.0)}


def _keyframe(t, xyz, rpy=None, quat=None) -> str:
    lines = ["[[keyframes]]"]
    if t is not None:
        lines.append(f"time = {t!r}")
    lines.append(f"position = [{', '.join(repr(float(v)) for v in xyz)}]")
    if rpy is not None:
        lines.append(f"rpy = [{', '.join(repr(float(v)) for v in rpy)}]")
    if quat is not None:
        lines.append(f"orientation = [{', '.join(repr(float(v)) for v in quat)}]")
    return "\n".join(lines) + "\n"


def _motion_file(tmp_path: Path, arm: str, keyframes: list[str], *, kind="catmull_rom",
                 extra: str = "", name="tool.toml", robot: Path | None = None) -> Path:
    robot = robot or ROBOTS / f"{arm}.toml"
    text = (f'robot = "{robot}"\nspace = "tool"\nkind = "{kind}"\nunits = "deg"\n'
            f"tolerance = {{ position_mm = {TOL_MM}, orientation_deg = {TOL_DEG} }}\n"
            f"{TRACKING}\n{extra}\n" + "\n".join(keyframes))
    path = tmp_path / name
    path.write_text(text)
    return path


def _yaw(x, y) -> float:
    return math.degrees(math.atan2(y, x))


def _line(arm: str, tmp_path: Path) -> tuple[Path, np.ndarray, np.ndarray]:
    (x, y, z), pitch = ARMS[arm]
    a, b = np.array([x, y - 0.12, z - 0.04]), np.array([x, y + 0.12, z + 0.04])
    frames = [_keyframe(0.0, a, [0, pitch, _yaw(*a[:2])]),
              _keyframe(3.0, b, [0, pitch, _yaw(*b[:2])])]
    return _motion_file(tmp_path, arm, frames, kind="linear", name=f"{arm}_line.toml"), a, b


CIRCLE_R, CIRCLE_KEYS, CIRCLE_T = 0.06, 24, 0.33


def _circle(arm: str, tmp_path: Path) -> tuple[Path, np.ndarray]:
    (x, y, z), pitch = ARMS[arm]
    centre = np.array([x, y, z])
    frames = []
    for k in range(CIRCLE_KEYS + 1):
        a = 2 * math.pi * k / CIRCLE_KEYS
        p = centre + CIRCLE_R * np.array([0.0, math.sin(a), math.cos(a)])
        frames.append(_keyframe(CIRCLE_T * k, p, [0, pitch, _yaw(*p[:2])]))
    return _motion_file(tmp_path, arm, frames, extra='orientation_blend = "c1"',
                        name=f"{arm}_circle.toml"), centre


def _mujoco_fk(robot, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Tool positions (N, 3) by the backend's FK and rotation matrices (N, 3, 3) by
    MuJoCo directly: an oracle apart from trajgen.tool's."""
    model, jmap = robot_model(robot)
    xyz = tool_path(model, jmap, q)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, max(jmap.keyframe, 0))
    mats = np.empty((len(q), 3, 3))
    for n, row in enumerate(q):
        data.qpos[jmap.qpos] = row
        mujoco.mj_kinematics(model, data)
        mats[n] = data.site_xmat[jmap.tool_site].reshape(3, 3)
    return xyz, mats


def _matrix(q: np.ndarray) -> np.ndarray:
    out = np.empty((len(q), 3, 3))
    for n, row in enumerate(q):
        m = np.empty(9)
        mujoco.mju_quat2Mat(m, row)
        out[n] = m.reshape(3, 3)
    return out


def _angle_deg(r1: np.ndarray, r2: np.ndarray) -> np.ndarray:
    cos = (np.einsum("nij,nij->n", r1, r2) - 1.0) / 2.0
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def _times(traj, n=997) -> np.ndarray:
    return np.random.default_rng(3).uniform(traj.t0, traj.t_end, n)


# ------------------------------------------------------------------ line and circle
def _traced(path: Path):
    """A tool motion that passes the gate clean, and MuJoCo's FK of its played joint
    trajectory at random times: (motion, times (N,), positions (N, 3), rotations)."""
    motion = load_motion(path)
    gated = pass_gate(motion)
    assert gated.report.ok and gated.refusal is None, gated.report.table()
    t = _times(motion.trajectory)
    return (motion, t, *_mujoco_fk(motion.robot, motion.trajectory(t)))


@pytest.mark.parametrize("arm", ["vx300s", "wx250s"])
def test_line_is_traced_within_the_tolerance(arm, tmp_path):
    path, a, b = _line(arm, tmp_path)
    motion, t, xyz, mats = _traced(path)
    # distance to the segment a-b, from MuJoCo's FK of the played joint trajectory
    d = b - a
    s = np.clip((xyz - a) @ d / (d @ d), 0.0, 1.0)
    off_line = np.linalg.norm(xyz - (a + s[:, None] * d), axis=1) * 1e3
    assert off_line.max() <= TOL_MM, off_line.max()
    # the whole line is covered, end to end, and the ends are the keyframes
    ends, _ = _mujoco_fk(motion.robot, motion.trajectory([0.0, 3.0]))
    assert np.linalg.norm(ends - [a, b], axis=1).max() * 1e3 <= TOL_MM
    angle = _angle_deg(mats, _matrix(motion.tool.path.orientation(t)))
    assert angle.max() <= TOL_DEG
    dev = motion.tool.deviation()
    assert dev.max_mm <= TOL_MM and dev.max_deg <= TOL_DEG


@pytest.mark.parametrize("arm", ["vx300s", "wx250s"])
def test_circle_is_traced_within_the_tolerance(arm, tmp_path):
    path, centre = _circle(arm, tmp_path)
    motion, t, xyz, mats = _traced(path)
    rel = xyz - centre
    # off the circle: out of its plane (x = centre x), and off its radius in the plane
    radial = np.hypot(rel[:, 1], rel[:, 2]) - CIRCLE_R
    off = np.hypot(rel[:, 0], radial) * 1e3
    assert off.max() <= TOL_MM, off.max()
    # it goes all the way round: every 15-degree sector of the circle is visited
    sector = np.floor(np.degrees(np.arctan2(rel[:, 1], rel[:, 2])) % 360 / 15).astype(int)
    assert set(sector) == set(range(24))
    angle = _angle_deg(mats, _matrix(motion.tool.path.orientation(t)))
    assert angle.max() <= TOL_DEG


# ------------------------------------------------------------------ orientation
AXIS = np.array([1.0, 2.0, -2.0]) / 3.0
ANGLES = np.radians([0.0, 40.0, 100.0, 170.0, 120.0])
KEY_TIMES = np.array([0.0, 0.7, 1.5, 3.0, 3.4])


def _about_axis(theta: np.ndarray) -> np.ndarray:
    return np.column_stack([np.cos(theta / 2), np.sin(theta / 2)[:, None] * AXIS])


def _axis_path(blend: str) -> ToolPath:
    positions = np.column_stack([np.linspace(0.3, 0.4, 5), np.zeros(5), np.full(5, 0.2)])
    return ToolPath("catmull_rom", blend, KEY_TIMES, positions, _about_axis(ANGLES))


def test_slerp_equals_the_closed_form_about_a_fixed_axis():
    path = _axis_path("slerp")
    t = np.linspace(0.0, 3.4, 1001)
    i = np.clip(np.searchsorted(KEY_TIMES, t, side="right") - 1, 0, 3)
    s = (t - KEY_TIMES[i]) / (KEY_TIMES[i + 1] - KEY_TIMES[i])
    u = 3 * s ** 2 - 2 * s ** 3                                  # the stated warp
    theta = ANGLES[i] + (ANGLES[i + 1] - ANGLES[i]) * u
    got = path.orientation(t)
    want = _about_axis(theta)
    assert np.abs(np.abs(np.sum(got * want, axis=1)) - 1.0).max() < 1e-12
    assert rotation_angle_deg(got, want).max() < 1e-5


def test_c1_blend_equals_catmull_rom_of_the_angle_about_a_fixed_axis():
    # about one axis rotations commute: the cumulative Hermite on the quaternion log is
    # the time-aware, clamped Catmull-Rom curve of the angle
    path = _axis_path("c1")
    t = np.linspace(0.0, 3.4, 1001)
    theta = catmull_rom(KEY_TIMES, ANGLES)(t)[:, 0]
    assert rotation_angle_deg(path.orientation(t), _about_axis(theta)).max() < 1e-5


def _quat_rate(a: np.ndarray, b: np.ndarray, dt: float) -> np.ndarray:
    """Angular speed (deg/s) from unit quaternions a -> b over dt: |w| = 2 |dq/dt| (no
    arccos, which loses half the digits near 1)."""
    b = np.where(np.sum(a * b, axis=-1, keepdims=True) < 0, -b, b)
    return np.degrees(2.0 * np.linalg.norm(b - a, axis=-1) / dt)


def _angular_speed(path: ToolPath, t: np.ndarray, h=1e-5) -> np.ndarray:
    """deg/s by central differences."""
    return _quat_rate(path.orientation(t - h), path.orientation(t + h), 2 * h)


def test_slerp_rests_at_keyframes_and_c1_keeps_turning_through_them():
    inner = KEY_TIMES[1:-1]
    # eased: the angle leaves a keyframe as theta'' h^2 / 2, so its rate over +-h is
    # O(h), against tens of deg/s between keyframes
    slerp = _axis_path("slerp")
    slerp_rate = _angular_speed(slerp, inner, h=1e-3)
    middle = _angular_speed(slerp, (KEY_TIMES[1:] + KEY_TIMES[:-1]) / 2)
    assert slerp_rate.max() < 1e-2 * middle.min()
    c1 = _axis_path("c1")
    want = np.degrees(np.abs(catmull_rom(KEY_TIMES, ANGLES)(inner, 1)[:, 0]))
    # C1: the one-sided rates on both sides of a keyframe agree, and are Catmull-Rom's
    h = 1e-7
    left = _quat_rate(c1.orientation(inner - h), c1.orientation(inner), h)
    right = _quat_rate(c1.orientation(inner), c1.orientation(inner + h), h)
    np.testing.assert_allclose(left, want, rtol=1e-4)
    np.testing.assert_allclose(right, want, rtol=1e-4)
    # while slerp's one-sided rates are zero on both sides of a keyframe: no jump either
    assert _quat_rate(slerp.orientation(inner - h), slerp.orientation(inner), h).max() < 1e-2


@pytest.mark.parametrize("kind", ["catmull_rom", "monotone", "linear", "bezier"])
def test_the_eased_path_starts_and_ends_at_rest(kind):
    positions = np.array([[0.30, -0.1, 0.2], [0.35, 0.0, 0.3], [0.33, 0.1, 0.25]])
    times = np.array([0.0, 1.0, 2.5]) if kind != "bezier" else np.array([0.0, np.nan, 2.5])
    quats = quat_from_rpy(np.radians([[0, 40, -10], [10, 50, 0], [0, 60, 15]]))
    for blend in (("slerp",) if kind == "bezier" else ("slerp", "c1")):
        path = ToolPath(kind, blend, times, positions, quats)
        h = 1e-4
        for t_end, inward in ((0.0, h), (2.5, -h)):
            step = np.linalg.norm(path.position(t_end + inward) - path.position(t_end))
            assert step / h < 1e-3                       # m/s: zero speed at the end
            turn = _quat_rate(path.orientation(t_end), path.orientation(t_end + inward), h)
            assert turn[0] < 1e-2                        # deg/s
        middle = np.linalg.norm(path.position(1.2 + h) - path.position(1.2 - h)) / (2 * h)
        assert middle > 0.01                            # and it does move between


def test_the_planned_joints_start_and_end_at_rest():
    motion = load_motion(MOTIONS / "vx300s_tool_circle.toml")
    traj = motion.trajectory
    assert np.abs(traj([traj.t0, traj.t_end], 1)).max() < 1e-12      # rad/s: rounding


def test_rpy_is_z_y_x():
    roll, pitch, yaw = np.radians([20.0, -35.0, 70.0])

    def rot(axis, a):
        c, s = math.cos(a), math.sin(a)
        m = {"x": [[1, 0, 0], [0, c, -s], [0, s, c]], "y": [[c, 0, s], [0, 1, 0], [-s, 0, c]],
             "z": [[c, -s, 0], [s, c, 0], [0, 0, 1]]}[axis]
        return np.array(m)

    want = rot("z", yaw) @ rot("y", pitch) @ rot("x", roll)
    got = _matrix(quat_from_rpy(np.array([[roll, pitch, yaw]])))[0]
    np.testing.assert_allclose(got, want, atol=1e-12)


# ------------------------------------------------------------------ path brackets
def _swing_file(tmp_path: Path, kind: str) -> Path:
    # y rises to 0.1 and the tool stays there while it turns: Catmull-Rom gives
    # keyframe 1 the slope of its other neighbour, so y swings past 0.1 between
    # keyframes 1 and 2 (x and z never change)
    frames = [_keyframe(0.0, [0.40, -0.05, 0.25], [0, 50, -7]),
              _keyframe(1.5, [0.40, 0.10, 0.25], [0, 50, 14]),
              _keyframe(3.0, [0.40, 0.10, 0.25], [0, 40, 30])]
    return _motion_file(tmp_path, "vx300s", frames, kind=kind, name=f"swing_{kind}.toml")


def test_a_path_that_swings_past_a_keyframe_is_reported_and_refused(tmp_path, capsys):
    path = _swing_file(tmp_path, "catmull_rom")
    assert main(["check", str(path), "--json"]) == 1
    out = json.loads(capsys.readouterr().out)
    rows = [v for v in out["violations"] if v["joint"].startswith("tool.")]
    assert rows and all(v["kind"] == "bracket" for v in rows)
    assert {(v["joint"], v["segment"]) for v in rows} == {("tool.y", 1)}
    assert rows[0]["value"] > 0.10 and rows[0]["bound"] == pytest.approx(0.10)
    assert "--allow-overshoot" in out["refusal"]
    # refused like a joint's bracket overshoot; --allow-overshoot runs it
    assert main(["run", str(path), "--no-plot", "--log", str(tmp_path / "r.csv")]) == 1
    assert "refusing to run" in capsys.readouterr().err
    assert main(["run", str(path), "--no-plot", "--allow-overshoot", "--quiet",
                 "--log", str(tmp_path / "r.csv")]) == 0
    # the monotone path through the same keyframes stays inside its brackets
    assert main(["check", str(_swing_file(tmp_path, "monotone"))]) == 0


def test_a_deviation_beyond_the_tolerance_is_a_hard_violation(tmp_path):
    path, _, _ = _line("vx300s", tmp_path)
    motion = load_motion(path)
    reached = motion.tool.deviation()
    # between IK samples the fit strays a little from the line; a tolerance below what
    # it reached (the IK itself converges within 1% of it) is a hard violation
    motion.tool.tolerance = (reached.max_mm / 2, TOL_DEG)
    gated = pass_gate(motion)
    rows = [v for v in gated.report if v.kind == "tool_deviation"]
    assert [v.joint_name for v in rows] == ["tool position (mm)"]
    assert rows[0].value == pytest.approx(reached.max_mm)
    assert rows[0].bound == reached.max_mm / 2 and rows[0].hard
    assert gated.refusal is not None and "1 tool_deviation" in gated.refusal
    assert gated.to_dict()["tool"]["deviation"]["position_mm"] == pytest.approx(
        reached.max_mm)


# ------------------------------------------------------------------ unreachable
def _residual_mm(err: str) -> float:
    return float(re.search(r"IK residual ([0-9.e+]+) mm", err).group(1))


def test_an_unreachable_keyframe_is_refused_with_its_residual(tmp_path, capsys):
    far = np.array([1.2, 0.0, 0.25])
    frames = [_keyframe(0.0, [0.40, 0.0, 0.25], [0, 50, 0]),
              _keyframe(2.0, [0.45, 0.0, 0.25], [0, 50, 0]),
              _keyframe(4.0, far, [0, 50, 0])]
    path = _motion_file(tmp_path, "vx300s", frames)
    assert main(["check", str(path)]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert "unreachable tool pose at keyframe 2 (t = 4 s)" in err and "keyframes[2]" in err
    # the residual is at least how far the keyframe lies beyond the arm's reach: the
    # tool site's distance from the shoulder with the arm stretched out (qpos 0)
    robot = load_motion(MOTIONS / "vx300s_tool_line.toml").robot
    model, jmap = robot_model(robot)
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    shoulder = data.xanchor[model.joint("shoulder").id]
    reach = np.linalg.norm(data.site_xpos[jmap.tool_site] - shoulder)
    beyond_mm = (np.linalg.norm(far - shoulder) - reach) * 1e3
    assert beyond_mm > 100 and _residual_mm(err) >= beyond_mm - 1e-3
    assert main(["check", str(path), "--json"]) == 1
    out = json.loads(capsys.readouterr().out)
    assert out["ok"] is False and out["exit_code"] == 1 and "keyframes[2]" in out["error"]


def test_a_path_out_of_reach_between_its_keyframes_names_the_time(tmp_path, capsys):
    # both ends in reach, the Bezier control point between them far out: the curve
    # itself leaves the arm's reach
    frames = [_keyframe(0.0, [0.40, -0.05, 0.25], [0, 50, 0]),
              _keyframe(None, [2.0, 0.0, 0.25], [0, 50, 0]),
              _keyframe(3.0, [0.40, 0.05, 0.25], [0, 50, 0])]
    path = _motion_file(tmp_path, "vx300s", frames, kind="bezier")
    assert main(["run", str(path), "--no-plot", "--log", str(tmp_path / "r.csv")]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert re.search(r"unreachable tool pose at t = [0-9.]+ s \(along the Bezier curve\)",
                     err), err
    assert _residual_mm(err) > TOL_MM
    assert not (tmp_path / "r.csv").exists()       # nothing ran


# ------------------------------------------------------------------ bad input
def _good(tmp_path, **changes) -> list[str]:
    frames = [dict(t=0.0, xyz=[0.40, -0.05, 0.25], rpy=[0, 50, 0]),
              dict(t=2.0, xyz=[0.40, 0.05, 0.25], rpy=[0, 50, 0])]
    for k, v in changes.items():
        frames[1][k] = v
    return [_keyframe(f.get("t"), f["xyz"], f.get("rpy"), f.get("quat")) for f in frames]


def _robot_copy(tmp_path: Path, edit, name: str) -> Path:
    text = (ROBOTS / "vx300s.toml").read_text()
    mjcf = (ROOT / "sim" / "models" / "vx300s.xml").resolve()
    text = text.replace('mjcf = "../../sim/models/vx300s.xml"', f'mjcf = "{mjcf}"')
    path = tmp_path / name
    path.write_text(edit(text))
    return path


def _bad_inputs(tmp_path: Path) -> dict[str, tuple[Path, str]]:
    cases = {}
    cases["non-unit quaternion"] = (_motion_file(
        tmp_path, "vx300s", _good(tmp_path, rpy=None, quat=[1.0, 0.0, 0.1, 0.0]),
        name="norm.toml"), "norm 1.00498756")
    cases["both"] = (_motion_file(
        tmp_path, "vx300s", _good(tmp_path, quat=[1.0, 0.0, 0.0, 0.0]), name="both.toml"),
        "both orientation and rpy")
    cases["neither"] = (_motion_file(
        tmp_path, "vx300s", _good(tmp_path, rpy=None), name="neither.toml"),
        "keyframes[1].orientation")
    robot = _robot_copy(tmp_path, lambda t: t.replace("[model]\n", '[model]\ntool_site = "nib"\n'),
                        "robot.toml")
    cases["missing site"] = (_motion_file(tmp_path, "vx300s", _good(tmp_path),
                                          name="site.toml", robot=robot), "'tool_tip'")
    text = _motion_file(tmp_path, "vx300s", _good(tmp_path), name="space.toml")
    text.write_text(text.read_text().replace('space = "tool"', 'space = "cartesian"'))
    cases["unknown space"] = (text, "['joint', 'tool']")
    frames = [_keyframe(0.0, [0.4, -0.05, 0.25], [0, 50, 0]),
              _keyframe(1.0, [0.4, 0.0, 0.35], [0, 50, 0]),
              _keyframe(2.0, [0.4, 0.05, 0.25], [0, 50, 0])]
    cases["bezier middle time"] = (_motion_file(tmp_path, "vx300s", frames, kind="bezier",
                                                name="bezier.toml"), "keyframes[1].time")
    _robot_copy(tmp_path, lambda t: re.sub(r'\[model\]\n(#.*\n)*mjcf = .*\n', "", t),
                "nomodel.toml")
    cases["no MJCF"] = (_motion_file(tmp_path, "vx300s", _good(tmp_path), name="nomjcf.toml",
                                     robot=tmp_path / "nomodel.toml"), "model.mjcf")
    loose = _motion_file(tmp_path, "vx300s", _good(tmp_path), name="loose.toml")
    loose.write_text(re.sub(r"position_mm = [0-9.e+-]+", "position_mm = 1e9",
                            loose.read_text()))
    cases["tolerance too loose"] = (loose, "tolerance.position_mm")
    return cases


BAD = ["non-unit quaternion", "both", "neither", "missing site", "unknown space",
       "bezier middle time", "no MJCF", "tolerance too loose"]


@pytest.mark.parametrize("case", BAD)
@pytest.mark.parametrize("verb", ["check", "plot", "run"])
def test_bad_input_is_one_line_exit_2(case, verb, tmp_path, capsys):
    path, needle = _bad_inputs(tmp_path)[case]
    extra = {"check": [], "plot": ["-o", str(tmp_path / "p.png")],
             "run": ["--no-plot", "--log", str(tmp_path / "r.csv")]}[verb]
    assert main([verb, str(path), *extra]) == 2
    captured = capsys.readouterr()
    err = captured.err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("trajgen: error: "), captured.err
    assert needle in err[0], err[0]
    assert str(path) in err[0] or "robot.toml" in err[0] or "nomodel.toml" in err[0]
    assert not (tmp_path / "r.csv").exists()


# ------------------------------------------------------------------ the run
@pytest.mark.parametrize("name", ["vx300s_tool_line", "vx300s_tool_circle",
                                  "wx250s_tool_arc", "wx250s_tool_pick"])
def test_the_run_on_mujoco_keeps_the_tool_within_deviation_plus_tracking(name):
    motion = load_motion(MOTIONS / f"{name}.toml")
    gated = pass_gate(motion, Policy())
    assert gated.refusal is None and gated.report.ok, gated.report.table()
    robot = motion.robot
    arm = MujocoBackend(robot, rate_hz=robot.rate_hz, clock="lockstep")
    ticks = []

    def recording_write(positions, *args):      # velocities (and a feed-forward offset)
        result = write(positions, *args)
        jids = [arm.model.joint(n).id for n in robot.mjcf_joint_names]
        tip = arm.tool_position()
        lever = np.linalg.norm(tip - arm.data.xanchor[jids], axis=1)   # (J,) m
        q = arm.data.qpos[arm.map.qpos].copy()
        ticks.append((tip, lever, q, np.array(positions, dtype=float)))
        return result

    with arm:
        write = arm.write                  # open() picks the lockstep write
        arm.write = recording_write
        result = Streamer(arm, robot).run(gated.trajectory, gated.report)
    assert result.stopped == "done", result.fault
    rows = result.log.rows()
    assert len(ticks) >= result.log.n
    ticks = ticks[:result.log.n]
    moving = np.flatnonzero(rows["phase"] == MOTION)
    t = rows["scheduled"][moving] - rows["scheduled"][moving[0]] + gated.trajectory.t0
    tip = np.array([ticks[k][0] for k in moving])
    # |tip - intended| <= planned deviation + sum_j lever_j |q_meas - q_cmd| (a revolute
    # joint turned by dq moves the tip at most lever x dq; 5% for the second order)
    tracking = np.array([ticks[k][1] @ np.abs(ticks[k][2] - ticks[k][3]) for k in moving])
    intended = motion.tool.path.position(t)
    miss = np.linalg.norm(tip - intended, axis=1)
    dev = motion.tool.deviation(gated.trajectory)
    assert dev.max_mm <= TOL_MM
    assert np.all(miss <= dev.max_mm * 1e-3 + 1.05 * tracking + 1e-6), (
        (miss - tracking).max())
    assert tracking.max() < 0.05        # and the arm does follow: within 5 cm at worst


def test_check_plot_and_run_plot_of_a_tool_motion(tmp_path, capsys):
    path = MOTIONS / "wx250s_tool_arc.toml"
    assert main(["check", str(path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["tool"]["deviation"]["position_mm"] <= out["tool"]["tolerance"]["position_mm"]
    assert main(["plot", str(path), "-o", str(tmp_path / "arc.png")]) == 0
    assert "arc-joints.png" in capsys.readouterr().out
    assert (tmp_path / "arc.png").stat().st_size > 10_000
    assert (tmp_path / "arc-joints.png").stat().st_size > 10_000
    # run: a copy tracked loosely (test_tool_tracking.py runs the shipped one)
    copy = tmp_path / "arc_copy.toml"
    copy.write_text(path.read_text().replace('"../robots/', f'"{ROBOTS}/').replace(
        "tolerance = {", f"{TRACKING}\ntolerance = {{"))
    assert main(["run", str(copy), "--json", "--quiet", "--plot", str(tmp_path / "run.png"),
                 "--log", str(tmp_path / "run.csv")]) == 0
    files = json.loads(capsys.readouterr().out)["files"]
    assert Path(files["tool_plot"]).stat().st_size > 10_000


def test_the_readme_tool_example_checks_clean(tmp_path):
    readme = (ROOT / "docs" / "tool-space.md").read_text()
    pattern = re.search(r"## Keyframing the tool\n.*?```toml\n(.*?)```", readme, re.S).group(1)
    path = tmp_path / "readme_tool.toml"
    path.write_text(pattern.replace('"../robots/vx300s.toml"', f'"{ROBOTS / "vx300s.toml"}"'))
    motion = load_motion(path)
    gated = pass_gate(motion)
    assert gated.report.ok and gated.refusal is None, gated.report.table()
    dev = motion.tool.deviation()
    assert dev.max_mm <= 0.05 and dev.max_deg <= 0.05       # "about 0.01 mm and 0.01 deg"


def test_a_retimed_tool_motion_follows_the_same_path_knot_for_knot(tmp_path):
    path, a, b = _line("vx300s", tmp_path)
    path.write_text(path.read_text().replace("time = 3.0", "time = 0.6"))   # too fast
    motion = load_motion(path)
    assert pass_gate(motion).report.hard
    gated = pass_gate(motion, Policy(retime=True))
    assert gated.refusal is None and gated.report.ok, gated.report.table()
    traj = gated.trajectory
    assert traj.duration > 0.6 and traj.times.size == motion.trajectory.times.size
    # the retimed knots put the tool where the intended path is at the loaded knots
    xyz, _ = _mujoco_fk(motion.robot, traj(traj.times))
    want = motion.tool.path.position(motion.trajectory.times)
    assert np.linalg.norm(xyz - want, axis=1).max() * 1e3 <= TOL_MM
    assert motion.tool.deviation(traj).max_mm <= TOL_MM


def test_run_refuses_another_mjcf_for_a_tool_space_motion(tmp_path, capsys):
    """IK plans the joints on the robot config's MJCF: simulating another model would
    not trace the path the deviation check proved."""
    code = main(["run", str(MOTIONS / "wx250s_tool_arc.toml"), "--mjcf",
                 str(ROOT / "sim" / "models" / "vx300s.xml"), "--no-plot",
                 "--log", str(tmp_path / "r.csv")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "--mjcf" in err[0], err
    assert not (tmp_path / "r.csv").exists()


# ------------------------------------------------------- joints trajgen does not drive
USER_MJCF = ROOT / "tests" / "user_mjcf"
KNOBS_REACH = USER_MJCF / "aloha_knobs_reach.toml"


def test_joints_trajgen_does_not_drive_never_constrain_the_ik(tmp_path, capsys):
    """gym-aloha's scene, unchanged, with stove knobs whose keyframe leaves them 9.5e-5
    rad past their range (tests/user_mjcf/aloha_knobs.xml): a bound on them made every
    IK step infeasible, and the reach was refused as unreachable.  Only the robot's
    joints are bounded: the reach is solved, checked clean, and traced on MuJoCo."""
    motion = load_motion(KNOBS_REACH)
    kin = motion.tool.kinematics
    model = kin.model
    knobs = [model.joint(f"knob_{i}") for i in (1, 2, 3)]
    assert all(kin.q0[j.qposadr[0]] > j.range[1] for j in knobs)   # past the range
    assert motion.tool.residual_mm.max() <= 0.01 * TOL_MM
    gated = pass_gate(motion)
    assert gated.report.ok, gated.report.table()
    # the knobs stay frozen where the keyframe left them, the arm's joints inside the
    # robot's limits
    q = motion.tool.sample_joints
    assert (q >= motion.robot.lower).all() and (q <= motion.robot.upper).all()
    xyz, _ = _mujoco_fk(motion.robot, q)
    want = motion.tool.path.position(motion.tool.sample_times)
    assert np.linalg.norm(xyz - want, axis=1).max() * 1e3 <= TOL_MM
    code = main(["run", str(KNOBS_REACH), "--no-plot", "--json",
                 "--log", str(tmp_path / "r.csv")])
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and out["stopped"] == "done", out["fault"]
