"""trajgen.plotting (the trajectory and run figures) and the MuJoCo backend's video: every
mark drawn is explained once in the legend, red joint names are explained, the 3D panel's
labels stay inside the figure, a joint that barely moves is not blown up to look like it
moves a lot, and the video shows the time and frames the arm."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import trajgen as tg
import trajgen.plotting as plotting
from trajgen.cli import main
from trajgen.log import MOTION, MOVE_TO_START, TickLog
from trajgen.robot import load_robot

ROOT = Path(__file__).resolve().parents[1]
MOTIONS = ROOT / "configs" / "motions"
ROBOT = ROOT / "configs" / "robots" / "wx250s.toml"
RED = plotting._COLORS["limit"]


def _kept(monkeypatch, name):
    """Wrap plotting.<name> so the figures it draws are kept; returns the list."""
    figures = []
    draw = getattr(plotting, name)

    def keep(*args, **kwargs):
        figures.append(draw(*args, **kwargs))
        return figures[-1]

    monkeypatch.setattr(plotting, name, keep)
    return figures


def _plotted(monkeypatch, tmp_path, motion):
    """`trajgen plot motion`, keeping the figure it drew."""
    figures = _kept(monkeypatch, "trajectory_figure")
    assert main(["plot", str(motion), "-o", str(tmp_path / "p.png")]) == 0
    (fig,) = figures
    return fig


def _marks(fig):
    """Every mark drawn on the figure's axes (lines, fills, bands, markers): (label, artist)."""
    return [(artist.get_label(), artist) for ax in fig.axes
            for artist in [*ax.lines, *ax.collections, *ax.patches]]


def _legend(fig) -> list[str]:
    (legend,) = fig.legends
    return [t.get_text() for t in legend.get_texts()]


def _assert_legend_explains_every_mark(fig):
    legend = _legend(fig)
    assert len(legend) == len(set(legend)), legend                     # once each
    unexplained = {lab for lab, _ in _marks(fig) if lab.startswith("_") or lab not in legend}
    assert not unexplained, unexplained
    drawn = {lab for lab, _ in _marks(fig)}
    assert set(legend) - drawn <= {plotting.RED_NAME}                  # nothing undrawn


def _fast_motion(tmp_path, kind):
    """Three keyframes too fast for the waist and past the elbow's upper limit."""
    path = tmp_path / f"fast_{kind}.toml"
    path.write_text(f'robot = "{ROBOT}"\nkind = "{kind}"\n'
                    '[[keyframes]]\ntime = 0.0\npositions = [0, 0, 0, 0, 0, 0]\n'
                    '[[keyframes]]\ntime = 0.4\npositions = [1.5, 0, 0.5, 0, 0, 0]\n'
                    '[[keyframes]]\ntime = 1.0\npositions = [0, 0, 1.7, 0, 0, 0]\n')
    return path


# ------------------------------------------------------------------ trajectory figure
@pytest.mark.parametrize("motion", ["wave_overshoot", "elbow_limit", "untimed_sweep",
                                    "wave_hello", "fast catmull_rom", "fast linear"])
def test_every_mark_of_the_trajectory_figure_is_in_its_legend_once(monkeypatch, tmp_path,
                                                                   motion):
    # Every line, shading and marker, down to the keyframe time lines, the dotted bracket
    # lines and the red shading where a velocity or acceleration limit is crossed, has
    # exactly one legend entry, and the legend names nothing that is not drawn.
    path = (_fast_motion(tmp_path, motion.split()[1]) if motion.startswith("fast")
            else MOTIONS / f"{motion}.toml")
    fig = _plotted(monkeypatch, tmp_path, path)
    _assert_legend_explains_every_mark(fig)
    legend = _legend(fig)
    assert {plotting.TRAJECTORY, plotting.KEYFRAME, plotting.KEYFRAME_TIME,
            plotting.LIMIT} <= set(legend)
    if motion == "wave_overshoot":
        assert {plotting.BRACKET, plotting.OVERSHOOT, plotting.BRACKET_PEAK} <= set(legend)


def test_limit_crossings_are_shaded_and_explained_on_the_velocity_and_acceleration_panels(
        monkeypatch, tmp_path):
    fig = _plotted(monkeypatch, tmp_path, _fast_motion(tmp_path, "catmull_rom"))
    axes = np.array(fig.axes).reshape(-1, 3)
    for ax in axes[0, 1:]:                      # the waist's velocity and acceleration
        shaded = [c for c in ax.collections if c.get_label() == plotting.LIMIT_CROSSED]
        peaks = [line for line in ax.lines if line.get_label() == plotting.LIMIT_PEAK]
        assert shaded and peaks
    assert {plotting.LIMIT_CROSSED, plotting.LIMIT_PEAK} <= set(_legend(fig))
    fig = _plotted(monkeypatch, tmp_path, _fast_motion(tmp_path, "linear"))
    assert plotting.VELOCITY_JUMP in _legend(fig)


def _jerk_robot(tmp_path, limited=("waist", "elbow"), jerk=30.0, jump=2.0):
    """wx250s with max_jerk and max_acceleration_jump on the joints ``limited``."""
    text = ROBOT.read_text().replace('"../../sim/', f'"{(ROOT / "sim").as_posix()}/')
    for name in limited:
        head = f'name = "{name}"\n'
        assert head in text
        text = text.replace(head, head + f"max_jerk = {jerk}\nmax_acceleration_jump = {jump}\n")
    path = tmp_path / "jerk_robot.toml"
    path.write_text(text)
    return path


def _jerk_plotted(monkeypatch, tmp_path, motion, robot):
    figures = _kept(monkeypatch, "trajectory_figure")
    assert main(["plot", str(motion), "--robot", str(robot), "-o",
                 str(tmp_path / "p.png")]) == 0
    (fig,) = figures
    return fig


def test_a_robot_with_a_jerk_limit_gets_a_jerk_panel_with_its_violations(monkeypatch,
                                                                           tmp_path):
    robot = _jerk_robot(tmp_path)
    motion = _fast_motion(tmp_path, "catmull_rom")
    fig = _jerk_plotted(monkeypatch, tmp_path, motion, robot)
    _assert_legend_explains_every_mark(fig)
    axes = np.array(fig.axes).reshape(-1, 4)
    assert axes[0, 3].get_title(loc="left").startswith("jerk")
    traj = tg.catmull_rom([0.0, 0.4, 1.0], np.array([[0, 0, 0, 0, 0, 0],
                                                     [1.5, 0, 0.5, 0, 0, 0],
                                                     [0, 0, 1.7, 0, 0, 0]], float))
    for j, limited in enumerate([True, False, True, False, False, False]):
        ax = axes[j, 3]
        (steps,) = [p for p in ax.patches if p.get_label() == plotting.TRAJECTORY]
        # the step heights are the exact jerk 6 c3 of each segment
        np.testing.assert_allclose(steps.get_data().values, 6 * traj.coeffs[:, 3, j],
                                   atol=1e-9)
        lines = [line for line in ax.lines if line.get_label() == plotting.LIMIT]
        peaks = [line for line in ax.lines if line.get_label() == plotting.LIMIT_PEAK]
        shaded = [c for c in ax.collections if c.get_label() == plotting.LIMIT_CROSSED]
        over = bool(np.any(np.abs(6 * traj.coeffs[:, 3, j]) > 30.0))
        assert bool(lines) == limited and bool(peaks) == (limited and over)
        assert bool(shaded) == (limited and over)
        # acceleration jumps above the bound are marked where the robot bounds them
        jumps = [c for c in axes[j, 2].collections
                 if c.get_label() == plotting.ACCELERATION_JUMP]
        assert bool(jumps) == (limited and bool(np.any(traj.coeffs[:, :, j])))
    assert {plotting.ACCELERATION_JUMP, plotting.LIMIT_PEAK} <= set(_legend(fig))
    # without a jerk limit the figure keeps its three columns
    fig = _plotted(monkeypatch, tmp_path, motion)
    assert len(fig.axes) == 3 * 6 and plotting.ACCELERATION_JUMP not in _legend(fig)


def test_a_c2_motion_marks_no_acceleration_jump_at_its_inner_keyframes(monkeypatch, tmp_path):
    # the largest max_jerk a config may give every joint: 1000 x the smallest
    # max_acceleration, read from the shipped robot (the limits there can change)
    jerk = tg.robot.MAX_JERK_PER_S * float(tg.load_robot(ROBOT).max_acceleration.min())
    robot = _jerk_robot(tmp_path, limited=("waist", "shoulder", "elbow", "forearm_roll",
                                           "wrist_angle", "wrist_rotate"), jerk=jerk,
                        jump=0.0)
    text = (MOTIONS / "wave_overshoot.toml").read_text().replace(
        'kind = "catmull_rom"', 'kind = "c2"').replace('"../robots/', f'"{ROBOT.parent}/')
    motion = tmp_path / "wave_c2.toml"
    motion.write_text(text)
    fig = _jerk_plotted(monkeypatch, tmp_path, motion, robot)
    _assert_legend_explains_every_mark(fig)
    axes = np.array(fig.axes).reshape(-1, 4)
    marked = [c for ax in axes[:, 2] for c in ax.collections
              if c.get_label() == plotting.ACCELERATION_JUMP]
    assert marked                        # it starts and stops from rest with acceleration
    for c in marked:
        # only the start and the end, never an inner keyframe
        xs = sorted({round(float(seg[0][0]), 9) for seg in c.get_segments()})
        assert xs in ([0.0], [5.75], [0.0, 5.75])


def test_a_joint_name_in_red_is_explained_in_red(monkeypatch, tmp_path):
    fig = _plotted(monkeypatch, tmp_path, MOTIONS / "elbow_limit.toml")
    axes = np.array(fig.axes).reshape(-1, 3)
    red = [ax.yaxis.label.get_text().split()[0] for ax in axes[:, 0]
           if ax.yaxis.label.get_color() == RED]
    assert red == ["elbow"]
    (note,) = [t for t in fig.legends[0].get_texts() if t.get_text() == plotting.RED_NAME]
    assert note.get_color() == RED
    # a clean motion has no red name, and no note about one
    fig = _plotted(monkeypatch, tmp_path, MOTIONS / "wave_hello.toml")
    assert all(ax.yaxis.label.get_color() != RED for ax in fig.axes)
    assert plotting.RED_NAME not in _legend(fig)


def test_a_joint_that_barely_moves_is_not_zoomed_in_and_measured_stays_in_view():
    traj = tg.catmull_rom([0.0, 1.0, 2.0], [[0.0, 0.0], [1e-4, 0.5], [0.0, 0.0]])
    ts = np.linspace(0, 2, 50)
    measured = (ts, traj(ts) + [0.0, 0.2])           # the second joint sags 0.2 rad
    fig = plotting.trajectory_figure(traj, measured=measured)
    still, moving = np.array(fig.axes).reshape(-1, 3)[:, 0]
    lo, hi = still.get_ylim()
    assert hi - lo >= plotting.MIN_POSITION_SPAN
    lo, hi = moving.get_ylim()
    assert lo <= measured[1][:, 1].min() and measured[1][:, 1].max() <= hi


def test_a_limit_the_zoom_leaves_out_is_named(monkeypatch, tmp_path):
    fig = _plotted(monkeypatch, tmp_path, MOTIONS / "elbow_limit.toml")
    elbow = np.array(fig.axes).reshape(-1, 3)[2, 0]
    notes = [t.get_text() for t in elbow.texts]
    elbow_joint = load_robot(ROBOT).joints[2]
    lower, upper = elbow_joint.lower, elbow_joint.upper
    assert notes == [f"limit {lower:.2f} rad: off scale"]   # the upper limit is in view
    assert lower < elbow.get_ylim()[0] and upper < elbow.get_ylim()[1]


# ------------------------------------------------------------------------ run figure
@pytest.fixture(scope="module")
def run_fig(tmp_path_factory):
    """`trajgen run wave_hello` from a pose off its start (so with a move-to-start),
    keeping the run figure."""
    tmp = tmp_path_factory.mktemp("run")
    with pytest.MonkeyPatch.context() as mp:
        figures = _kept(mp, "run_figure")
        code = main(["run", str(MOTIONS / "wave_hello.toml"), "--initial", "0.3,0,0,0,0,0",
                     "--log", str(tmp / "run.csv"), "--plot", str(tmp / "run.png"),
                     "--quiet"])
    assert code == 0
    (fig,) = figures
    return fig


def _run_axes(fig):
    """{joint: (position axes, error axes)} and the 3D axes of a run figure."""
    flat = [ax for ax in fig.axes if not hasattr(ax, "zaxis")]
    joints = {ax.get_title(): (ax, err) for ax, err in zip(flat[::2], flat[1::2])}
    tool = [ax for ax in fig.axes if hasattr(ax, "zaxis")]
    return joints, tool[0] if tool else None


def test_every_mark_of_the_run_figure_is_in_its_legend_once(run_fig):
    # One legend for the figure, the grey move-to-start band included; none on a panel.
    _assert_legend_explains_every_mark(run_fig)
    legend = _legend(run_fig)
    assert {plotting.COMMANDED, plotting.MEASURED, plotting.MOVE_TO_START_BAND,
            plotting.ERROR, plotting.START, plotting.END, plotting.BASE} <= set(legend)
    assert all(ax.get_legend() is None for ax in run_fig.axes)


def test_the_tool_tip_panel_labels_are_inside_the_figure(run_fig):
    # The 3D panel is at the figure's right edge, where the z label is easily cut off.
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(run_fig)           # plot_run closed the figure it saved
    canvas.draw()
    renderer = canvas.get_renderer()
    box = run_fig.bbox
    _, tool = _run_axes(run_fig)
    for axis in (tool.xaxis, tool.yaxis, tool.zaxis):
        for extent in (axis.label.get_window_extent(renderer), axis.get_tightbbox(renderer)):
            assert (box.x0 <= extent.x0 and extent.x1 <= box.x1
                    and box.y0 <= extent.y0 and extent.y1 <= box.y1), (axis, extent, box)


def test_a_joint_that_barely_moves_is_not_scaled_to_look_dramatic(run_fig):
    # forearm_roll is commanded 0 and sags about 4e-4 rad: autoscaled to its data, the
    # panel would show commanded and measured a full panel height apart.
    joints, _ = _run_axes(run_fig)
    position, _ = joints["forearm_roll"]
    lo, hi = position.get_ylim()
    assert hi - lo >= plotting.MIN_POSITION_SPAN


def test_the_error_strips_share_one_stated_scale(run_fig):
    joints, _ = _run_axes(run_fig)
    limits = {err.get_ylim() for _, err in joints.values()}
    (limit,) = limits
    scale = limit[1]
    assert limit[0] == -scale and scale >= plotting.MIN_ERROR_SCALE
    errors = np.concatenate([line.get_ydata() for _, err in joints.values()
                             for line in err.lines if line.get_label() == plotting.ERROR])
    assert np.nanmax(np.abs(errors)) <= scale
    assert f"±{scale:.3g} rad" in run_fig._suptitle.get_text()


def _synthetic_log(n_mts=40, n=200, joints=("a", "b", "c"), rate=100.0):
    log = TickLog(n, joints, rate)
    log.scheduled[:] = np.arange(n) / rate
    log.phase[:] = MOTION
    log.phase[:n_mts] = MOVE_TO_START
    log.commanded[:] = np.sin(log.scheduled)[:, None] * [0.5, 0.0, 0.2]
    log.measured[:] = log.commanded + 1e-5
    log.n = n
    return log


def test_the_move_to_start_band_comes_from_the_log_and_a_perfect_run_keeps_the_floor():
    log = _synthetic_log()
    s = np.linspace(0, 1, 50)[:, None]
    path = np.hstack([0.3 * s, 0.1 * np.sin(3 * s), 0.2 + 0.1 * s])
    fig = plotting.run_figure(log, tool_paths=(path, path + 1e-4))
    joints, _ = _run_axes(fig)
    assert list(joints) == ["a", "b", "c"]
    for position, err in joints.values():
        (band,) = [p for p in position.patches if p.get_label() == plotting.MOVE_TO_START_BAND]
        x0, _, width, _ = band.get_bbox().bounds
        assert (x0, width) == pytest.approx((0.0, 0.4))
        assert err.get_ylim() == (-plotting.MIN_ERROR_SCALE, plotting.MIN_ERROR_SCALE)
    _assert_legend_explains_every_mark(fig)


def test_error_scale_ignores_ticks_not_read():
    cmd = np.zeros((4, 2))
    meas = np.array([[0.0, 0.0], [np.nan, np.nan], [0.02, -0.05], [0.0, 0.0]])
    assert plotting.error_scale(cmd, meas) == pytest.approx(0.055)
    assert plotting.error_scale(cmd, cmd) == plotting.MIN_ERROR_SCALE
    assert plotting.error_scale(cmd, np.full_like(cmd, np.nan)) == plotting.MIN_ERROR_SCALE


# ----------------------------------------------------------------------------- video
def test_the_overlay_shows_both_texts_and_cuts_a_long_name():
    from PIL import Image

    from trajgen.backends.mujoco.video import burn_overlay

    image = burn_overlay(Image.new("RGB", (320, 240), (200, 200, 200)), "x" * 200,
                         "t = 12.34 s")
    pixels = np.asarray(image, dtype=float)
    strip, below = pixels[:12], pixels[40:]
    assert (below == 200).all()                          # only the top strip is drawn on
    assert strip.mean() < 150                            # darkened, for white text
    bright = (strip > 240).all(axis=2)
    assert bright[:, :150].sum() > 20 and bright[:, -60:].sum() > 20    # name and time


VIDEO_RUN = """
import json, sys
import mujoco
import numpy as np
import trajgen.backends.mujoco.video as backend
from trajgen.cli import main

seen = {}
framing = backend.framing_camera

def recording(model, poses, **size):
    seen.update(model=model, poses=list(poses), **size)
    return framing(model, poses, **size)

backend.framing_camera = recording
code = main(["run", sys.argv[1], "--video", sys.argv[2], "--no-plot", "--quiet",
             "--log", sys.argv[3]])
model, w, h = seen["model"], seen["width"], seen["height"]
camera = framing(model, seen["poses"], width=w, height=h)
renderer = mujoco.Renderer(model, height=h, width=w)
renderer.enable_segmentation_rendering()
data = mujoco.MjData(model)
floor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
frames = []
for qpos in seen["poses"]:
    data.qpos[:] = qpos
    mujoco.mj_forward(model, data)
    renderer.update_scene(data, camera=camera)
    seg = renderer.render()
    arm = ((seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM)) & (seg[..., 0] >= 0)
           & (seg[..., 0] != floor))
    ys, xs = np.nonzero(arm)
    frames.append({"fraction": float(arm.mean()), "x": [int(xs.min()), int(xs.max())],
                   "y": [int(ys.min()), int(ys.max())]})
print(json.dumps({"code": code, "size": [w, h], "frames": frames}))
"""


def test_the_video_shows_the_time_and_frames_the_arm(tmp_path):
    # Each frame carries the time (and the run's name), and the camera frames the arm:
    # the model's own overview camera shows it in about a third of the frame.
    from PIL import Image

    motion = tmp_path / "turn.toml"
    motion.write_text(
        f'robot = "{ROBOT}"\nkind = "catmull_rom"\nunits = "deg"\n'
        '[[keyframes]]\ntime = 0.0\npositions = [0, 0, 0, 0, 0, 0]\n'
        '[[keyframes]]\ntime = 0.8\npositions = [30, -10, -20, 0, -10, 20]\n'
        '[[keyframes]]\ntime = 1.6\npositions = [0, 0, 0, 0, 0, 0]\n')
    script, gif = tmp_path / "video.py", tmp_path / "turn.gif"
    script.write_text(VIDEO_RUN)
    env = dict(os.environ, MUJOCO_GL="egl", PYTHONPATH=str(ROOT))
    proc = subprocess.run([sys.executable, str(script), str(motion), str(gif),
                           str(tmp_path / "turn.csv")], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert result["code"] == 0
    w, h = result["size"]
    frames = result["frames"]                # the arm's pixels in every recorded pose
    assert np.median([f["fraction"] for f in frames]) > 0.04, frames
    x0, x1 = min(f["x"][0] for f in frames), max(f["x"][1] for f in frames)
    y0, y1 = min(f["y"][0] for f in frames), max(f["y"][1] for f in frames)
    assert max((x1 - x0) / w, (y1 - y0) / h) > 0.75, (x0, x1, y0, y1)   # fills the frame
    assert 0 < x0 and x1 < w - 1 and 0 < y0 and y1 < h - 1, (x0, x1, y0, y1)  # uncut
    with Image.open(gif) as im:
        frames = []
        for k in range(im.n_frames):
            im.seek(k)
            frames.append(np.asarray(im.convert("RGB"), dtype=float))
    assert frames[0].shape == (h, w, 3) and len(frames) >= 10
    first, last = frames[0][:14], frames[-1][:14]      # the overlay strip
    assert (first > 200).all(axis=2).sum() > 30        # white text on it
    assert np.abs(first[:, : w // 2] - last[:, : w // 2]).mean() < 1.0    # the name stays
    assert np.abs(first[:, -w // 4:] - last[:, -w // 4:]).mean() > 3.0  # the time moves
