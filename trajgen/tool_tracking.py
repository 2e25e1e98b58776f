"""The tool checked where it is: a tool-space motion's measured tool against the
commanded tool, on every tick of its run.

The plan's deviation (:meth:`trajgen.tool.ToolPlan.checked`) proves the setpoints put
the tool on the intended path; this checks that the arm follows them.  On every tick of
the motion the streamer hands :meth:`ToolTracking.check` the measured joints; forward
kinematics on the robot's MJCF (MuJoCo, the plan's own model, its other joints at the
initial state) gives the measured tool site, compared with the FK of the setpoint sent
on the same tick, the commanded tool: their distance (mm) and the angle of the rotation
between them (deg).  Beyond the motion's ``tracking`` tolerance (default 10 mm, 5 deg)
is a fault naming the time (the motion's clock: the file's keyframe times) and both
figures; the streamer stops the run there as on a joint's path tolerance, with the
backend's stop policy.  A tick where a joint was not read is not checked.

:meth:`ToolTracking.summary` is the ``tool`` section of ``trajgen run --json``.  The
measured tool's distance from the intended path is at most the measured figure plus
the planned one (the triangle inequality), both in the summary.
"""

from __future__ import annotations

import math

import numpy as np

from trajgen.piecewise import PiecewiseCubic
from trajgen.tool import ToolPlan, rotation_angle_deg


class ToolTracking:
    """The per-tick check of one run of a tool-space motion.

    plan: the motion's :class:`~trajgen.tool.ToolPlan` (its model, its ``tracking``
    tolerance (mm, deg)); trajectory: the joint trajectory as played (the gate's, maybe
    retimed), whose t0 starts the motion's clock; rate_hz: the stream's rate.  After a
    run ``position_mm`` and ``orientation_deg`` (M,) hold the figures of the motion's
    ticks (NaN where not checked), ``times`` (M,) s their motion times.
    """

    def __init__(self, plan: ToolPlan, trajectory: PiecewiseCubic, rate_hz: float):
        self.plan = plan
        self.trajectory = trajectory
        self.rate_hz = float(rate_hz)
        self.tolerance = (float(plan.tracking[0]), float(plan.tracking[1]))
        # its own MjData: the plan's may be in use in another thread (the editor's)
        self._data = plan.kinematics.new_data()
        self._data.qpos[:] = plan.kinematics.q0
        self._xyz = np.empty((0, 3))
        self._quat = np.empty((0, 4))
        self.times = np.empty(0)
        self.position_mm = np.empty(0)
        self.orientation_deg = np.empty(0)

    def prepare(self, commanded: np.ndarray) -> None:
        """The motion's setpoints (M, J) rad, one per tick from its first: their tool
        poses (the commanded tool), computed once before the stream."""
        commanded = np.atleast_2d(np.asarray(commanded, dtype=float))
        self._xyz, self._quat = self.plan.kinematics.forward(commanded, self._data)
        m = len(commanded)
        duration = float(self.trajectory.duration)
        self.times = float(self.trajectory.t0) + np.minimum(np.arange(m) / self.rate_hz,
                                                            duration)
        self.position_mm = np.full(m, np.nan)
        self.orientation_deg = np.full(m, np.nan)

    def check(self, i: int, measured: np.ndarray) -> str | None:
        """Tick ``i`` of the motion (0: its first setpoint) measured at joints (J,) rad:
        the fault (one line: the time, mm, deg and the tolerance) when the measured tool
        is beyond the tracking tolerance of the commanded one, else None."""
        if not 0 <= i < len(self.times) or not np.isfinite(measured).all():
            return None
        xyz, quat = self.plan.kinematics.forward(measured, self._data)
        mm = float(np.linalg.norm(xyz[0] - self._xyz[i])) * 1e3
        deg = float(rotation_angle_deg(quat[0], self._quat[i]))
        self.position_mm[i], self.orientation_deg[i] = mm, deg
        tol_mm, tol_deg = self.tolerance
        if mm <= tol_mm and deg <= tol_deg:
            return None
        return (f"tool tracking: the measured tool is {mm:.2f} mm and {deg:.2f} deg from "
                f"the commanded tool at t={self.times[i]:.3f} s (tracking tolerance "
                f"{tol_mm:g} mm, {tol_deg:g} deg)")

    def worst(self) -> int | None:
        """The checked tick nearest its tolerance (the largest of mm / tolerance and
        deg / tolerance), or None when no tick was checked."""
        seen = np.flatnonzero(np.isfinite(self.position_mm))
        if not seen.size:
            return None
        ratio = np.maximum(self.position_mm[seen] / self.tolerance[0],
                           self.orientation_deg[seen] / self.tolerance[1])
        return int(seen[int(np.argmax(ratio))])

    def summary(self) -> dict:
        """The ``tool`` section of the run summary: ``tracking`` and ``tolerance``
        {position_mm, orientation_deg}; ``planned``, the plan's largest deviation from the
        intended path; ``measured``, the largest and RMS distance (mm) and angle (deg) of
        the measured tool from the commanded one over the ticks checked (null when none
        was), and ``ticks`` checked; ``worst``, the tick nearest its tolerance: {time
        (s, the motion's clock), position_mm, orientation_deg}, or null."""
        out = planned_summary(self.plan, self.trajectory)
        seen = np.isfinite(self.position_mm)
        out["ticks"] = int(seen.sum())
        if seen.any():
            p, o = self.position_mm[seen], self.orientation_deg[seen]
            out["measured"] = {"position_mm": float(p.max()),
                               "orientation_deg": float(o.max()),
                               "rms_mm": float(math.sqrt(np.mean(p ** 2))),
                               "rms_deg": float(math.sqrt(np.mean(o ** 2)))}
            w = self.worst()
            out["worst"] = {"time": float(self.times[w]),
                            "position_mm": float(self.position_mm[w]),
                            "orientation_deg": float(self.orientation_deg[w])}
        return out


def planned_summary(plan: ToolPlan, trajectory: PiecewiseCubic) -> dict:
    """The ``tool`` section of a run that streamed nothing (refused, interrupted): the
    tolerances and the plan's deviation, nothing measured."""
    dev = plan.deviation(trajectory)
    return {"tracking": {"position_mm": float(plan.tracking[0]),
                         "orientation_deg": float(plan.tracking[1])},
            "tolerance": {"position_mm": float(plan.tolerance[0]),
                          "orientation_deg": float(plan.tolerance[1])},
            "planned": {"position_mm": dev.max_mm, "orientation_deg": dev.max_deg},
            "measured": None, "ticks": 0, "worst": None}
