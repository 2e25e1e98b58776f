"""The tool checked where it is (trajgen.tool_tracking): a tool-space motion's measured
tool against the commanded tool on every tick of its run, on the real MuJoCo arm.

A held-back arm (the WidowX 250's MJCF with a block on the table where its pick goes
down) faults at exit 1 naming the time, the mm and the deg, the stream stopped at that
tick; the same motion on the arm's own model passes.  The ``tool`` section of ``run
--json`` is checked against forward kinematics of the log computed here with MuJoCo
directly; the tool figure draws the measured deviation on an axis of its own whose
scale covers it, the legend outside every axis; the editor's runs check the tool too;
bad ``tracking`` values are bad input.  And the shipped tool motions at the default
tracking tolerance (10 mm, 5 deg): without feed-forward (issue 20 item 1) the arm sags
20-26 mm and they fault, which the last test states until trajgen.feedforward exists.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import re
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

from trajgen.backends.mujoco.model import robot_model
from trajgen.cli import main
from trajgen.gate import pass_gate
from trajgen.log import FAULT, MOTION, TickLog
from trajgen.motion import load_motion

ROOT = Path(__file__).resolve().parents[1]
ROBOTS = ROOT / "configs" / "robots"
MOTIONS = ROOT / "configs" / "motions"
#: the tracking tolerance of the test copies: above the 20-26 mm the arm sags without
#: feed-forward, far below the block's hold
TRACK_MM, TRACK_DEG = 40.0, 15.0
#: the block: a box on the table under the pick (x, y, half sizes), its top in m
BLOCK_TOP = 0.14
BLOCK = (f'<geom name="block" type="box" pos="0.30 0 {BLOCK_TOP / 2}" size="0.04 0.04 '
         f'{BLOCK_TOP / 2}" contype="0" conaffinity="1" rgba="0.6 0.3 0.2 1"/>')
FAULT_LINE = re.compile(r"tool tracking: the measured tool is ([0-9.]+) mm and ([0-9.]+) deg "
                        r"from the commanded tool at t=([0-9.]+) s \(tracking tolerance "
                        r"([0-9.]+) mm, ([0-9.]+) deg\)")


def _pick(tmp_path: Path, *, block: bool, tracking=(TRACK_MM, TRACK_DEG),
          name: str = "pick") -> Path:
    """A copy of the shipped wx250s_tool_pick with ``tracking``, on the arm's own MJCF
    or (block) on a copy of it with the block on the table."""
    folder = tmp_path / name
    folder.mkdir()
    mjcf = (ROOT / "sim" / "models" / "wx250s.xml").resolve()
    if block:
        xml = mjcf.read_text()
        end = xml.index("\n", xml.index('<geom name="floor"'))
        mjcf = folder / "wx250s_block.xml"
        mjcf.write_text(xml[:end] + "\n    " + BLOCK + xml[end:])
    robot = (ROBOTS / "wx250s.toml").read_text().replace(
        'mjcf = "../../sim/models/wx250s.xml"', f'mjcf = "{mjcf}"')
    (folder / "robot.toml").write_text(robot)
    text = (MOTIONS / "wx250s_tool_pick.toml").read_text()
    text = text.replace('robot = "../robots/wx250s.toml"', 'robot = "robot.toml"')
    line = "tolerance = { position_mm = 1.0, orientation_deg = 1.0 }"
    assert line in text
    text = text.replace(line, line + "\ntracking = { position_mm = %r, orientation_deg = %r }"
                        % tracking)
    path = folder / "pick.toml"
    path.write_text(text)
    return path


def _run(path: Path, capsys, *extra) -> tuple[int, dict, str, dict]:
    """``trajgen run PATH --json`` with an .npz log: (exit code, the JSON object, stderr,
    the log's arrays)."""
    log = path.with_name("run.npz")
    code = main(["run", str(path), "--json", "--quiet", "--log", str(log), *extra])
    captured = capsys.readouterr()
    return code, json.loads(captured.out), captured.err, TickLog.load(log)


def _fk(robot, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Tool site positions (N, 3) m and rotation matrices (N, 3, 3) of joints (N, J), by
    MuJoCo directly (not trajgen.tool's FK): the oracle."""
    model, jmap = robot_model(robot)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, max(jmap.keyframe, 0))
    xyz, mats = np.empty((len(q), 3)), np.empty((len(q), 3, 3))
    for n, row in enumerate(q):
        data.qpos[jmap.qpos] = row
        mujoco.mj_kinematics(model, data)
        xyz[n] = data.site_xpos[jmap.tool_site]
        mats[n] = data.site_xmat[jmap.tool_site].reshape(3, 3)
    return xyz, mats


def _oracle(robot, log: dict, trajectory) -> dict:
    """From the log alone: per motion tick its time (s, the motion's clock), the
    measured tool's distance (mm) and angle (deg) from the commanded tool, and the
    rows' status and measured tool positions."""
    motion = np.flatnonzero(log["phase"] == MOTION)
    cxyz, cmat = _fk(robot, log["commanded"][motion])
    mxyz, mmat = _fk(robot, log["measured"][motion])
    mm = np.linalg.norm(mxyz - cxyz, axis=1) * 1e3
    cos = (np.einsum("nij,nij->n", cmat, mmat) - 1.0) / 2.0
    deg = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
    rate = float(log["rate_hz"])
    t = trajectory.t0 + np.minimum(np.arange(motion.size) / rate, trajectory.duration)
    return {"t": t, "mm": mm, "deg": deg, "status": log["status"][motion], "xyz": mxyz,
            "rows": motion}


@pytest.fixture(scope="module")
def free_run(tmp_path_factory):
    """The pick on the arm's own model, tracking 40 mm / 15 deg, run once with its plot:
    (motion, the JSON object, the log, the plot's folder)."""
    tmp_path = tmp_path_factory.mktemp("free")
    path = _pick(tmp_path, block=False)
    log = tmp_path / "run.npz"
    plot = tmp_path / "run.png"
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
        code = main(["run", str(path), "--json", "--quiet", "--log", str(log),
                     "--plot", str(plot)])
    return code, load_motion(path), json.loads(out.getvalue()), TickLog.load(log), tmp_path


# ------------------------------------------------------------- the held-back arm
def test_a_held_back_arm_faults_naming_the_time_and_the_distance(tmp_path, capsys):
    path = _pick(tmp_path, block=True)
    code, out, err, log = _run(path, capsys, "--no-plot")
    assert code == 1 and out["stopped"] == "fault" and out["ok"] is False
    found = FAULT_LINE.fullmatch(out["fault"])
    assert found, out["fault"]
    assert f"trajgen: fault: {out['fault']}" in err
    mm, deg, t = (float(found.group(n)) for n in (1, 2, 3))
    assert (float(found.group(4)), float(found.group(5))) == (TRACK_MM, TRACK_DEG)
    motion = load_motion(path)
    gated = pass_gate(motion)
    seen = _oracle(motion.robot, log, gated.trajectory)
    # the stream stopped at the tick that breached: the last row of the log, a fault
    assert seen["status"][-1] == FAULT and seen["rows"][-1] == len(log["tick"]) - 1
    assert (seen["status"][:-1] != FAULT).all()
    n_planned = round(gated.trajectory.duration * motion.robot.rate_hz) + 1
    assert seen["rows"].size < n_planned
    # its figures, from the log by MuJoCo directly, are the message's
    assert seen["mm"][-1] == pytest.approx(mm, abs=0.006)
    assert seen["deg"][-1] == pytest.approx(deg, abs=0.006)
    assert seen["t"][-1] == pytest.approx(t, abs=6e-4)
    assert seen["mm"][-1] > TRACK_MM or seen["deg"][-1] > TRACK_DEG
    # every tick before it was within the tolerance, so it is the first breach
    assert (seen["mm"][:-1] <= TRACK_MM).all() and (seen["deg"][:-1] <= TRACK_DEG).all()
    # what held it back is the block: the tool stays above its top while the commanded
    # one goes down through it
    assert seen["xyz"][:, 2].min() >= BLOCK_TOP - 0.003
    assert t < 1.5                                  # before the bottom of the pick
    # the summary's tool section names the same tick as the worst
    assert out["tool"]["worst"] == pytest.approx(
        {"time": t, "position_mm": seen["mm"][-1], "orientation_deg": seen["deg"][-1]},
        abs=1e-6)


def test_the_stream_stops_at_the_breach_with_the_backends_stop_policy(tmp_path):
    """The streamer itself, on the MuJoCo arm held back by the block: nothing is sent
    after the tick that breached, and the stop policy (torque_off here) is applied."""
    from trajgen.backends.mujoco import MujocoBackend
    from trajgen.stream import Streamer
    from trajgen.tool_tracking import ToolTracking

    motion = load_motion(_pick(tmp_path, block=True))
    gated = pass_gate(motion)
    robot = motion.robot
    arm = MujocoBackend(robot, rate_hz=robot.rate_hz, clock="lockstep",
                        stop_policy="torque_off")
    tool = ToolTracking(motion.tool, gated.trajectory, robot.rate_hz)
    with arm:
        result = Streamer(arm, robot).run(gated.trajectory, gated.report, tool=tool)
        rows = result.log.rows()
        assert result.stopped == "fault" and FAULT_LINE.fullmatch(result.fault)
        assert rows["status"][-1] == FAULT and rows["phase"][-1] == MOTION
        # the last setpoint the arm got is the one before the breach; its torque is off
        assert np.allclose(arm.held_setpoint(), rows["commanded"][-2], atol=1e-12)
        assert (arm.model.actuator_gainprm[arm.map.position_act, 0] == 0.0).all()
    assert result.tool is tool and tool.summary()["worst"]["position_mm"] > TRACK_MM


def test_the_fault_names_the_time_on_the_motions_clock(tmp_path, capsys):
    """The same held-back pick with every keyframe 1 s later faults at the same tick,
    named 1 s later: the time is the file's keyframe times' clock."""
    times = []
    for shift in (0.0, 1.0):
        path = _pick(tmp_path, block=True, name=f"shift{shift:g}")
        text = re.sub(r"^time = ([0-9.]+)$", lambda m: f"time = {float(m.group(1)) + shift}",
                      path.read_text(), flags=re.M)
        path.write_text(text)
        code, out, _, _ = _run(path, capsys, "--no-plot")
        assert code == 1, out["fault"]
        times.append(float(FAULT_LINE.fullmatch(out["fault"]).group(3)))
    assert times[1] == pytest.approx(times[0] + 1.0, abs=1e-9)


def test_the_same_pick_on_the_free_arm_passes(free_run):
    code, motion, out, log, _ = free_run
    assert code == 0 and out["stopped"] == "done", out["fault"]
    assert out["tool"]["measured"]["position_mm"] <= TRACK_MM


# ------------------------------------------------------------- the summary's section
def test_the_tool_section_is_forward_kinematics_of_the_log(free_run, capsys):
    code, motion, out, log, _ = free_run
    tool = out["tool"]
    assert set(tool) == {"tracking", "tolerance", "planned", "measured", "ticks", "worst"}
    assert tool["tracking"] == {"position_mm": TRACK_MM, "orientation_deg": TRACK_DEG}
    assert tool["tolerance"] == {"position_mm": 1.0, "orientation_deg": 1.0}
    gated = pass_gate(motion)
    seen = _oracle(motion.robot, log, gated.trajectory)
    assert tool["ticks"] == seen["rows"].size
    assert tool["measured"] == pytest.approx({
        "position_mm": seen["mm"].max(), "orientation_deg": seen["deg"].max(),
        "rms_mm": math.sqrt(np.mean(seen["mm"] ** 2)),
        "rms_deg": math.sqrt(np.mean(seen["deg"] ** 2))}, rel=1e-6, abs=1e-6)
    w = int(np.argmax(np.maximum(seen["mm"] / TRACK_MM, seen["deg"] / TRACK_DEG)))
    assert tool["worst"] == pytest.approx({"time": seen["t"][w], "position_mm": seen["mm"][w],
                                           "orientation_deg": seen["deg"][w]}, abs=1e-6)
    # planned: the plan's deviation from the intended path, as check --json reports it
    assert main(["check", str(motion.path), "--json"]) == 0
    checked = json.loads(capsys.readouterr().out)["tool"]
    assert tool["planned"] == pytest.approx(checked["deviation"], rel=1e-9)
    assert checked["tracking"] == tool["tracking"]
    # and the measured tool is within planned + measured of the intended path
    intended = motion.tool.path.position(seen["t"])
    miss = np.linalg.norm(seen["xyz"] - intended, axis=1) * 1e3
    assert miss.max() <= tool["planned"]["position_mm"] + tool["measured"]["position_mm"] + 1e-6


def test_the_human_summary_has_a_tool_line(tmp_path, capsys):
    path = _pick(tmp_path, block=True)
    assert main(["run", str(path), "--quiet", "--no-plot", "--log",
                 str(tmp_path / "r.csv")]) == 1
    out = capsys.readouterr().out
    line = next(ln for ln in out.splitlines() if ln.startswith("tool: "))
    assert "from the commanded tool (tracking 40 mm, 15 deg" in line, line


def test_a_refused_tool_motion_reports_its_plan_and_nothing_measured(tmp_path, capsys):
    path = _pick(tmp_path, block=False)
    # five times faster: beyond the joints' limits, the gate refuses the run
    text = path.read_text()
    for before, after in (("1.5", "0.3"), ("2.8", "0.6"), ("4.8", "0.9")):
        text = text.replace(f"time = {before}\n", f"time = {after}\n")
    path.write_text(text)
    code = main(["run", str(path), "--json", "--quiet", "--no-plot",
                 "--log", str(tmp_path / "r.csv")])
    out = json.loads(capsys.readouterr().out)
    assert code == 1 and out["stopped"] == "refused", out
    tool = out["tool"]
    assert tool["measured"] is None and tool["worst"] is None and tool["ticks"] == 0
    assert tool["tracking"] == {"position_mm": TRACK_MM, "orientation_deg": TRACK_DEG}
    assert tool["planned"]["position_mm"] > 0.0


# ------------------------------------------------------------------- the figure
def test_the_figure_draws_the_measured_deviation_on_its_own_axis(free_run):
    from trajgen.plot_tool import PLANNED, TRACKED, TRACKED_MAX, tool_figure

    code, motion, out, log, folder = free_run
    assert (folder / "run-tool.png").stat().st_size > 10_000
    gated = pass_gate(motion)
    seen = _oracle(motion.robot, log, gated.trajectory)
    quat = np.empty((seen["rows"].size, 4))
    model, jmap = robot_model(motion.robot)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, max(jmap.keyframe, 0))
    for n, row in enumerate(log["measured"][seen["rows"]]):
        data.qpos[jmap.qpos] = row
        mujoco.mj_kinematics(model, data)
        mujoco.mju_mat2Quat(quat[n], data.site_xmat[jmap.tool_site])
    import matplotlib.pyplot as plt

    alone = tool_figure(motion.tool, gated.trajectory)     # the plan without a run
    alone.canvas.draw()
    planned_ylim = [ax.get_ylim() for ax in alone.axes if ax.name != "3d"]
    plt.close(alone)
    fig = tool_figure(motion.tool, gated.trajectory,
                      measured=(seen["t"], seen["xyz"], quat))
    try:
        fig.canvas.draw()
        lines = {(ax, line.get_label()): line for ax in fig.axes for line in ax.get_lines()}
        planned_axes = [ax for ax, label in lines if label == PLANNED and ax.name != "3d"]
        tracked_axes = [ax for ax, label in lines if label == TRACKED]
        assert len(planned_axes) == 2 and len(tracked_axes) == 2
        renderer = fig.canvas.get_renderer()
        legend_boxes = [leg.get_window_extent(renderer) for leg in fig.legends]
        assert legend_boxes
        for n, (planned, tracked, oracle) in enumerate(zip(planned_axes, tracked_axes,
                                                           (seen["mm"], seen["deg"]))):
            # its own y axis, on the same time axis as the planned deviation
            assert tracked is not planned
            assert tracked.get_shared_x_axes().joined(tracked, planned)
            assert tracked.get_yscale() == "linear"
            y = lines[(tracked, TRACKED)].get_ydata()
            assert np.allclose(y, oracle, atol=1e-6)          # the checked figures
            top = lines[(tracked, TRACKED_MAX)]                # its largest one marked
            assert top.get_marker() == "o" and top.get_ydata()[0] == pytest.approx(y.max())
            low, high = tracked.get_ylim()
            assert low <= 0.0 and high >= max(y.max(), (TRACK_MM, TRACK_DEG)[n])
            # the planned axis keeps its own scale: the measured curve does not change it
            assert planned.get_ylim() == pytest.approx(planned_ylim[n])
            # no legend over either axis's plotting area
            for box in legend_boxes:
                for ax in (planned, tracked):
                    assert not box.overlaps(ax.get_window_extent(renderer))
    finally:
        plt.close(fig)


# ------------------------------------------------------------------- a real bus
def test_on_the_emulated_chain_the_shipped_pick_tracks_within_the_default(tmp_path):
    """The real dynamixel-sdk over a pty to the emulator (first-order shafts, no gravity,
    lockstep): the measured joints are the servos' Present Position; the shipped pick at
    the default 10 mm / 5 deg runs to the end, its tool section FK of the log."""
    from test_dynamixel_cli import WATCHDOG, emulate

    log = tmp_path / "run.npz"
    with emulate("--clock", "lockstep") as (proc, port):
        done = subprocess.run([sys.executable, "-m", "trajgen", "run",
                               str(MOTIONS / "wx250s_tool_pick.toml"), "--backend",
                               "dynamixel", "--port", port, "--clock", "lockstep", "--json",
                               "--quiet", "--no-plot", "--log", str(log), *WATCHDOG],
                              capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    out = json.loads(done.stdout)
    tool = out["tool"]
    assert tool["tracking"] == {"position_mm": 10.0, "orientation_deg": 5.0}
    motion = load_motion(MOTIONS / "wx250s_tool_pick.toml")
    seen = _oracle(motion.robot, TickLog.load(log), pass_gate(motion).trajectory)
    assert tool["ticks"] == seen["rows"].size > 900
    assert tool["measured"]["position_mm"] == pytest.approx(seen["mm"].max(), abs=1e-6)
    assert tool["measured"]["orientation_deg"] == pytest.approx(seen["deg"].max(), abs=1e-6)
    assert 0.0 < tool["measured"]["position_mm"] <= 10.0


# ------------------------------------------------------------------- the editor
def test_the_editors_run_checks_the_tool_too(tmp_path):
    from trajgen.edit import runner

    motion = load_motion(_pick(tmp_path, block=True))
    gated = pass_gate(motion)
    result = runner.Run(gated, "mujoco", {}, "lockstep")()
    assert result["stopped"] == "fault" and FAULT_LINE.fullmatch(result["fault"])
    assert result["summary"]["tool"]["worst"]["position_mm"] > TRACK_MM


# ------------------------------------------------------------------- bad input
@pytest.mark.parametrize("value, needle", [
    ("{ position_mm = 0.0 }", "tracking.position_mm"),
    ("{ position_mm = -1.0 }", "tracking.position_mm"),
    ("{ orientation_deg = nan }", "tracking.orientation_deg"),
    ("{ position_mm = 1e9 }", "tracking.position_mm"),
    ("{ orientation_deg = 91 }", "tracking.orientation_deg"),
    ('{ position_mm = "10" }', "tracking.position_mm"),
    ("{ position_m = 10 }", "tracking.position_m"),
    ("10", "tracking"),
])
def test_a_bad_tracking_tolerance_is_one_line_exit_2(tmp_path, capsys, value, needle):
    path = _pick(tmp_path, block=False)
    path.write_text(re.sub(r"tracking = \{.*\}", f"tracking = {value}", path.read_text()))
    assert main(["run", str(path), "--json", "--quiet", "--no-plot",
                 "--log", str(tmp_path / "r.csv")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("trajgen: error: ") and needle in err[0], err
    assert str(path) in err[0]
    assert not (tmp_path / "r.csv").exists()


def test_the_default_tracking_tolerance_is_10_mm_and_5_deg(tmp_path):
    path = _pick(tmp_path, block=False)
    path.write_text(re.sub(r"tracking = \{.*\}\n", "", path.read_text()))
    assert load_motion(path).tool.tracking == (10.0, 5.0)


# ------------------------------------------------------- the shipped tool motions
SHIPPED = ["vx300s_tool_line", "vx300s_tool_circle", "wx250s_tool_arc", "wx250s_tool_pick"]


# with the feed-forward on (the default); without it the arm sags 20-26 mm, past 10 mm
@pytest.mark.parametrize("name", SHIPPED)
def test_the_shipped_tool_motions_track_within_the_default_tolerance(name, tmp_path, capsys):
    code = main(["run", str(MOTIONS / f"{name}.toml"), "--json", "--quiet", "--no-plot",
                 "--log", str(tmp_path / "r.csv")])
    out = json.loads(capsys.readouterr().out)
    assert out["tool"]["tracking"] == {"position_mm": 10.0, "orientation_deg": 5.0}
    assert code == 0 and out["stopped"] == "done", out["fault"]
