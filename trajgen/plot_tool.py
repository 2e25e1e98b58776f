"""The figure of a tool-space motion: its tool path in 3D and its deviation over time.

The 3D panel draws the intended tool path (:class:`trajgen.tool.ToolPath`), the planned
one (forward kinematics of the joint trajectory that will be played) and, for a run, the
measured one, with every keyframe pose as a small RGB frame (x red, y green, z blue, the
tool site's axes).  Beside it, the planned distance from the intended position, mm, and
angle from the intended orientation, deg, with the motion's tolerance; for a run, on an
axis of its own (right, its scale from 0 to above its largest value and the tracking
tolerance), the measured tool's distance and angle from the commanded tool on the same
tick, what :mod:`trajgen.tool_tracking` checks.  The deviation panels' legend is below
the figure, outside every axis, so it hides no curve.
matplotlib is imported through :mod:`trajgen.plotting` (Agg backend).
"""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np

from trajgen.piecewise import PiecewiseCubic
from trajgen.plotting import _fit_3d, _pyplot, _save
from trajgen.tool import ToolPlan, rotation_angle_deg

INTENDED, PLANNED, MEASURED = "intended", "planned (FK of the joint trajectory)", "measured"
#: the measured tool's deviation from the commanded tool (right axis)
TRACKED = "measured tool − commanded tool (right axis)"
#: the marker on its largest value (seen even when a fault ended the run on its first tick)
TRACKED_MAX = "largest measured (right axis)"
_COLORS = {INTENDED: "0.55", PLANNED: "tab:blue", MEASURED: "tab:orange"}
#: headroom above the largest value of the measured deviation's axis
HEADROOM = 1.1


def _rotation_matrices(q: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotation matrices of unit quaternions (N, 4) (w, x, y, z)."""
    w, x, y, z = q.T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], axis=1)


def _frames(ax, positions: np.ndarray, quaternions: np.ndarray, size: float) -> None:
    """Keyframe poses as RGB axis frames of length ``size`` m."""
    for p, r in zip(positions, _rotation_matrices(quaternions)):
        for axis, color in enumerate("rgb"):
            end = p + size * r[:, axis]
            ax.plot(*np.stack([p, end]).T, color=color, lw=1.6)
    ax.plot([], [], color="k", lw=1.6, label="keyframe pose (x r, y g, z b)")


def tool_figure(plan: ToolPlan, trajectory: PiecewiseCubic | None = None, *,
                measured: tuple | None = None, title: str = ""):
    """The figure (the caller closes it).  trajectory: the joint trajectory as played
    (default: the plan's fit); measured: (times (M,) s on the motion's clock, tool
    positions (M, 3) m[, quaternions (M, 4)]) of a run, or None."""
    plt = _pyplot()
    dev = plan.deviation(trajectory)
    path = plan.path
    t_path = np.linspace(path.t0, path.t_end, 400)
    want = path.position(t_path)
    fig = plt.figure(figsize=(14, 8), layout="constrained")
    grid = fig.add_gridspec(2, 2, width_ratios=(1.25, 1))
    ax3 = fig.add_subplot(grid[:, 0], projection="3d")
    ax3.plot(*want.T, color=_COLORS[INTENDED], lw=4.0, alpha=0.6, label=INTENDED)
    ax3.plot(*dev.positions.T, color=_COLORS[PLANNED], lw=1.2, label=PLANNED)
    tracked = None
    if measured is not None and len(measured[0]):
        ax3.plot(*measured[1].T, color=_COLORS[MEASURED], lw=1.0, ls="--", label=MEASURED,
                 marker="o" if len(measured[1]) < 2 else None, ms=4)  # one tick: a point
        tracked = tracked_deviation(plan, trajectory, *measured)
    pts = np.vstack([want, dev.positions, path.positions] +
                    ([measured[1]] if measured is not None and len(measured[1]) else []))
    centre = (pts.max(axis=0) + pts.min(axis=0)) / 2
    half = max(float(np.max(pts.max(axis=0) - pts.min(axis=0))) / 2, 0.03) * 1.1
    keys = path.positions
    key_q = path.quaternions
    if path.kind != "bezier":
        _frames(ax3, keys, key_q, 0.25 * half)
    else:        # a Bezier curve passes through its end poses only; the rest pull it
        _frames(ax3, keys[[0, -1]], key_q[[0, -1]], 0.25 * half)
        ax3.plot(*keys.T, color="0.3", lw=0.8, ls=":", marker="o", ms=3,
                 label="Bezier control polygon")
    ax3.set_xlim(centre[0] - half, centre[0] + half)
    ax3.set_ylim(centre[1] - half, centre[1] + half)
    ax3.set_zlim(centre[2] - half, centre[2] + half)
    ax3.set_box_aspect((1, 1, 1))
    for set_label, name in ((ax3.set_xlabel, "x"), (ax3.set_ylabel, "y"),
                            (ax3.set_zlabel, "z")):
        set_label(f"{name} (m)", fontsize=8)
    ax3.tick_params(labelsize=7)
    ax3.set_title("tool path (equal scale on x, y, z)", fontsize=9)
    ax3.legend(fontsize=8, loc="upper left")

    mm, deg = plan.tolerance
    ax_p = fig.add_subplot(grid[0, 1])
    ax_p.plot(dev.times, dev.position_mm, color=_COLORS[PLANNED], lw=1.2, label=PLANNED)
    ax_p.axhline(mm, color="tab:red", ls="--", lw=1.0, label=f"tolerance {mm:g} mm")
    ax_p.set_ylabel("planned: distance from the intended position (mm)", fontsize=8)
    ax_o = fig.add_subplot(grid[1, 1], sharex=ax_p)
    ax_o.plot(dev.times, dev.orientation_deg, color=_COLORS[PLANNED], lw=1.2, label=PLANNED)
    ax_o.axhline(deg, color="tab:red", ls="--", lw=1.0, label=f"tolerance {deg:g} deg")
    ax_o.set_ylabel("planned: angle from the intended orientation (deg)", fontsize=8)
    ax_o.set_xlabel("time (s)", fontsize=8)
    titles = [f"position deviation: planned max {dev.max_mm:.3g} mm",
              f"orientation deviation: planned max {dev.max_deg:.3g} deg"]
    for ax in (ax_p, ax_o):
        ax.set_yscale("symlog", linthresh=min(mm, deg) * 1e-2)
        ax.set_ylim(0, None)
        ax.grid(True, alpha=0.25)
        ax.tick_params(labelsize=7)
    axes = [ax_p, ax_o]
    if tracked is not None:
        t, values = tracked[0], tracked[1:]
        for n, (ax, unit) in enumerate(((ax_p, "mm"), (ax_o, "deg"))):
            twin = measured_axis(ax, t, values[n], plan.tracking[n], unit)
            axes.append(twin)
            seen = values[n][np.isfinite(values[n])]
            titles[n] += (f"; measured max {seen.max():.3g} {unit} from the commanded tool"
                          if seen.size else "")
    ax_p.set_title(titles[0], fontsize=9)
    ax_o.set_title(titles[1], fontsize=9)
    _deviation_legend(fig, axes)
    if title:
        fig.suptitle(textwrap.fill(title, 160), fontsize=10)
    _fit_3d(fig, ax3)
    return fig


def tracked_deviation(plan: ToolPlan, trajectory: PiecewiseCubic | None, times: np.ndarray,
                      xyz: np.ndarray, quat: np.ndarray | None = None
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The measured tool against the commanded tool at the same times: times (M,) s on
    the motion's clock, measured tool positions (M, 3) m and quaternions (M, 4) (None:
    no angle) -> (times, mm (M,), deg (M,), NaN without quaternions).  The commanded
    tool is the FK of ``trajectory`` (default: the plan's fit) at those times, held at
    its ends: the setpoint the streamer sent on that tick."""
    traj = plan.trajectory if trajectory is None else trajectory
    times = np.asarray(times, dtype=float)
    cxyz, cquat = plan.kinematics.forward(traj(np.clip(times, traj.t0, traj.t_end)))
    mm = np.linalg.norm(np.asarray(xyz) - cxyz, axis=1) * 1e3
    deg = (np.full(len(times), np.nan) if quat is None
           else rotation_angle_deg(np.asarray(quat), cquat))
    return times, mm, deg


def measured_axis(ax, times: np.ndarray, values: np.ndarray, tracking: float, unit: str):
    """The measured deviation (M,) ``unit`` at ``times`` (M,) s on a y axis of its own
    on the right of ``ax`` (linear, from 0 to HEADROOM x the larger of its largest value
    and the ``tracking`` tolerance, which it draws), its largest value marked: the new
    axis."""
    twin = ax.twinx()
    color = _COLORS[MEASURED]
    twin.plot(times, values, color=color, lw=1.0, ls="--", label=TRACKED)
    twin.axhline(tracking, color=color, ls=":", lw=1.2,
                 label=f"tracking {tracking:g} {unit} (right axis)")
    seen = values[np.isfinite(values)]
    if seen.size:
        i = int(np.nanargmax(values))
        twin.plot([times[i]], [values[i]], color=color, marker="o", ms=5, ls="none",
                  label=TRACKED_MAX)
    top = max(float(seen.max()) if seen.size else 0.0, tracking)
    twin.set_ylim(0.0, HEADROOM * top)
    twin.set_ylabel(f"measured − commanded tool ({unit})", fontsize=8, color=color)
    twin.tick_params(axis="y", labelsize=7, colors=color)
    return twin


def _deviation_legend(fig, axes):
    """One legend for the deviation panels (an entry per label drawn on any of ``axes``,
    once), below the figure: outside every axis, it hides no curve."""
    handles: dict = {}
    for ax in axes:
        for h, label in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(label, h)
    return fig.legend(list(handles.values()), list(handles), loc="outside lower right",
                      ncol=3, fontsize=8)


def plot_tool(plan: ToolPlan, path: str | Path, trajectory: PiecewiseCubic | None = None,
              **kwargs) -> Path:
    """Write :func:`tool_figure` to ``path`` (any format matplotlib writes)."""
    return _save(tool_figure(plan, trajectory, **kwargs), path)
