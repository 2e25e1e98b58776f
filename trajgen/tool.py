"""Tool-space motion: a path of the tool site (position and orientation) into joint motion.

A tool-space motion file (``space = "tool"``, read by :func:`read_tool_motion`) gives
keyframes of the tool site: ``position = [x, y, z]`` (m, the MJCF's world frame) and
``orientation = [w, x, y, z]`` (a unit quaternion) or ``rpy = [roll, pitch, yaw]`` (the
file's ``units``; R = Rz(yaw) Ry(pitch) Rx(roll)).  From them:

1. :class:`ToolPath`, the intended path.  Position (``kind``): ``catmull_rom``
   (time-aware, clamped), ``monotone`` (Fritsch-Carlson) or ``linear`` (straight
   segments, eased) through the keyframe positions, all as one (K, 3)
   :class:`PiecewiseCubic`; or ``bezier``: the keyframe positions are the control points
   of one Bezier curve (de Casteljau, :func:`trajgen.kernels.bezier`), times on the first
   and last keyframe only.  Orientation (``orientation_blend``): ``slerp`` between
   consecutive keyframes (shortest arc) with its parameter eased by the cubic Hermite
   warp u(s) = 3 s^2 - 2 s^3 of each segment's time fraction s, so the tool turns from
   rest to rest at every keyframe; ``c1``: the cumulative cubic Hermite on the quaternion
   log (Kim, Kim & Shin 1995) with Catmull-Rom angular velocities (zero at the ends),
   C1 across keyframes; slerp is its special case with zero angular velocities.  With
   ``bezier`` the orientation is the spherical Bezier of the keyframe quaternions (de
   Casteljau with slerp in place of lerp), and position and orientation share the eased
   parameter u((t - t0) / T): the tool starts and ends at rest.
2. :func:`solve_path`: inverse kinematics with mink (daqp) on the robot's MJCF at
   :data:`IK_RATE_HZ` samples and at every keyframe, each seeded from the previous
   solution, the robot's joints bounded by its limits, the MJCF's other joints frozen at
   the initial keyframe and never bounded (a keyframe may leave them just past their own
   range, and they do not move).  A sample whose residual stays above the tolerance is
   :class:`UnreachablePose` (exit 1).
3. The fit: a monotone (Fritsch-Carlson) joint trajectory with knots at the IK samples,
   clamped: it never leaves a bracket between two samples, so the joint check finds no
   overshoot the IK did not put there.  :class:`ToolPlan` holds it, and
   :meth:`ToolPlan.checked` adds to the joint report what the tool path adds: bracket
   overshoot of the position path per axis (rows ``tool.x``..., segment = the keyframe
   it leaves from) and the tool's deviation from the intended path (FK of the played
   joint trajectory at the robot's rate, mm and deg) beyond ``tolerance``
   (kind ``tool_deviation``, hard).
4. ``tracking`` (mm, deg; default :data:`DEFAULT_TRACKING_MM`,
   :data:`DEFAULT_TRACKING_DEG`): how far the measured tool may be from the commanded
   tool on a tick of the run, checked by :mod:`trajgen.tool_tracking`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from trajgen.check import VIOLATION_KINDS, CheckReport, check_trajectory
from trajgen.errors import BackendError, CheckFailed, ConfigError, InputError
from trajgen.kernels import MAX_BEZIER_ORDER, bezier, slerp
from trajgen.piecewise import PiecewiseCubic
from trajgen.robot import LIMIT_RANGES, Robot
from trajgen.splines import build as build_spline
from trajgen.splines import hermite, monotone

#: Position path kinds of a tool-space motion file.
PATH_KINDS = ("catmull_rom", "monotone", "linear", "bezier")
#: Orientation blends between keyframes (see the module docstring).
BLENDS = ("slerp", "c1")
#: IK samples per second of motion (plus every keyframe): the fit's knots.
IK_RATE_HZ = 50.0
#: Default tool deviation tolerance: mm, deg.
DEFAULT_POSITION_MM = 1.0
DEFAULT_ORIENTATION_DEG = 1.0
#: The loosest tool tolerances a file may give (mm, degrees)
MAX_POSITION_MM = 50.0
MAX_ORIENTATION_DEG = 30.0
#: Default tracking tolerance of the measured tool against the commanded tool: mm, deg.
DEFAULT_TRACKING_MM = 10.0
DEFAULT_TRACKING_DEG = 5.0
#: The loosest tracking tolerances a file may give (mm, degrees): beyond them a tool
#: that left the path entirely would still pass
MAX_TRACKING_MM = 500.0
MAX_TRACKING_DEG = 90.0
#: How far from 1 a file's quaternion norm may be.
UNIT_NORM_TOLERANCE = 1e-6
#: Names of the tool's rows in a report, after the robot's joints.
AXES = ("tool.x", "tool.y", "tool.z")
DEVIATION_ROWS = ("tool position (mm)", "tool orientation (deg)")
#: IK iterations: from the seed to the first sample, and from one sample to the next.
FIRST_ITERATIONS = 300
NEXT_ITERATIONS = 40
#: Weight of the IK's pull toward the previous sample's joints (the pose task's is 1).
POSTURE_COST = 1e-3
#: IK stops once the residual is this fraction of the tolerance.
CONVERGED = 0.01


class UnreachablePose(CheckFailed):
    """A pose of the tool path that IK cannot reach within the tolerance (exit 1)."""


# -------------------------------------------------------------------------- quaternions
def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a b of quaternions (..., 4) (w, x, y, z)."""
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack([aw * bw - ax * bx - ay * by - az * bz,
                     aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw], axis=-1)


def quat_conjugate(q: np.ndarray) -> np.ndarray:
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quat_log(q: np.ndarray) -> np.ndarray:
    """Rotation vector (..., 3), rad (angle x axis), of unit quaternions (..., 4)."""
    q = np.where(q[..., :1] < 0.0, -q, q)
    v = q[..., 1:]
    s = np.linalg.norm(v, axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(s, q[..., :1])
    # angle / s -> 2 as s -> 0 (sin(angle/2) ~ angle/2)
    scale = np.where(s > 1e-12, angle / np.where(s > 1e-12, s, 1.0), 2.0)
    return v * scale


def quat_exp(r: np.ndarray) -> np.ndarray:
    """Unit quaternion (..., 4) of a rotation vector (..., 3), rad."""
    angle = np.linalg.norm(r, axis=-1, keepdims=True)
    half = 0.5 * angle
    sinc = np.where(angle > 1e-12, np.sin(half) / np.where(angle > 1e-12, angle, 1.0), 0.5)
    return np.concatenate([np.cos(half), r * sinc], axis=-1)


def quat_from_rpy(rpy: ArrayLike) -> np.ndarray:
    """Quaternion (..., 4) of [roll, pitch, yaw] (..., 3) rad: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r = np.asarray(rpy, dtype=float)
    zero = np.zeros(r.shape[:-1])

    def about(axis: int, angle):
        q = [np.cos(angle / 2), zero, zero, zero]
        q[1 + axis] = np.sin(angle / 2)
        return np.stack(q, axis=-1)

    return quat_multiply(quat_multiply(about(2, r[..., 2]), about(1, r[..., 1])),
                         about(0, r[..., 0]))


def rotation_angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle (deg) of the rotation between unit quaternions a and b (..., 4)."""
    dot = np.clip(np.abs(np.sum(a * b, axis=-1)), 0.0, 1.0)
    return np.degrees(2.0 * np.arccos(dot))


def _same_hemisphere(q: np.ndarray) -> np.ndarray:
    """Keyframe quaternions (K, 4) with signs flipped so each is within 90 deg of the one
    before: the shortest arc between neighbours."""
    out = q.copy()
    for k in range(1, len(out)):
        if np.dot(out[k - 1], out[k]) < 0.0:
            out[k] = -out[k]
    return out


def ease(s: np.ndarray) -> np.ndarray:
    """The time warp u(s) = 3 s^2 - 2 s^3 on [0, 1]: u(0) = 0, u(1) = 1, u'(0) = u'(1) = 0."""
    return s * s * (3.0 - 2.0 * s)


# ------------------------------------------------------------------------- the path
@dataclass
class ToolPath:
    """The intended tool path.  times (K,) s (bezier: the first and last only, the rest
    NaN), positions (K, 3) m, quaternions (K, 4) unit (w, x, y, z), kind, blend;
    ``curve`` the (K, 3) position curve (None for bezier)."""

    kind: str
    blend: str
    times: np.ndarray
    positions: np.ndarray
    quaternions: np.ndarray
    curve: PiecewiseCubic | None = None
    _omega: np.ndarray | None = field(default=None, repr=False)

    def __post_init__(self):
        self.quaternions = _same_hemisphere(self.quaternions)
        if self.kind != "bezier":
            self.curve = _position_curve(self.kind, self.times, self.positions)
            if self.blend == "c1":
                self._omega = _catmull_rom_rates(self.times, self.quaternions)

    @property
    def t0(self) -> float:
        return float(self.times[0])

    @property
    def t_end(self) -> float:
        return float(self.times[-1])

    @property
    def keyframe_times(self) -> np.ndarray:
        """The times the path passes through a keyframe pose: every keyframe's, or for a
        Bezier curve its two ends."""
        return self.times[np.isfinite(self.times)]

    def _bezier_parameter(self, t: np.ndarray) -> np.ndarray:
        s = np.clip((t - self.t0) / (self.t_end - self.t0), 0.0, 1.0)
        return ease(s)

    def position(self, t: ArrayLike) -> np.ndarray:
        """Tool position (N, 3) m at times (N,) s."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        if self.curve is not None:
            return self.curve(np.clip(t, self.t0, self.t_end))
        return bezier(self.positions, self._bezier_parameter(t))

    def orientation(self, t: ArrayLike) -> np.ndarray:
        """Tool orientation (N, 4), unit quaternions (w, x, y, z), at times (N,) s."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        q = self.quaternions
        if self.kind == "bezier":
            return _spherical_bezier(q, self._bezier_parameter(t))
        tk = self.times
        i = np.clip(np.searchsorted(tk, t, side="right") - 1, 0, tk.size - 2)
        h = tk[i + 1] - tk[i]
        s = np.clip((t - tk[i]) / h, 0.0, 1.0)
        if self.blend == "slerp":
            return slerp(q[i], q[i + 1], ease(s))
        # cumulative Hermite: q_i exp(h10 h w_i) exp(h01 L_i) exp(h11 h w_i+1)
        s2, s3 = s * s, s * s * s
        h10, h01, h11 = s - 2 * s2 + s3, 3 * s2 - 2 * s3, s3 - s2
        rel = quat_log(quat_multiply(quat_conjugate(q[i]), q[i + 1]))
        w = self._omega
        out = quat_multiply(q[i], quat_exp((h10 * h)[:, None] * w[i]))
        out = quat_multiply(out, quat_exp(h01[:, None] * rel))
        out = quat_multiply(out, quat_exp((h11 * h)[:, None] * w[i + 1]))
        return out / np.linalg.norm(out, axis=-1, keepdims=True)

    def bracket_report(self, tolerance: float = 1e-9) -> CheckReport | None:
        """The exact bracket check of the position curve per axis (joints x, y, z), or
        None for a Bezier curve (inside its control points' convex hull by
        construction, and through no keyframe but its ends)."""
        if self.curve is None:
            return None
        return check_trajectory(self.curve, tolerance=tolerance)


def _position_curve(kind: str, times: np.ndarray, positions: np.ndarray) -> PiecewiseCubic:
    """The (K, 3) position curve of a kind; ``linear`` is the notes' LERP with the eased
    parameter: a Hermite curve with zero tangents, straight from rest to rest."""
    if kind == "linear":
        return hermite(times, positions, np.zeros_like(positions), joint_names=AXES)
    if kind == "monotone":
        return monotone(times, positions, joint_names=AXES)
    return build_spline(kind, times, positions, joint_names=AXES)


def _catmull_rom_rates(times: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Body angular velocities (K, 3) rad/s at the keyframes: the time-aware Catmull-Rom
    rule on the quaternion log, w_i = (L_i-1 + L_i) / (t_i+1 - t_i-1), L_i =
    log(q_i^-1 q_i+1) (a relative rotation's axis is the same in both frames); zero at
    the ends (clamped)."""
    rel = quat_log(quat_multiply(quat_conjugate(q[:-1]), q[1:]))         # (K-1, 3)
    w = np.zeros((len(q), 3))
    w[1:-1] = (rel[:-1] + rel[1:]) / (times[2:] - times[:-2])[:, None]
    return w


def _spherical_bezier(q: np.ndarray, u: np.ndarray) -> np.ndarray:
    """De Casteljau with slerp in place of lerp: (n+1, 4) control quaternions, (N,) u."""
    level = np.broadcast_to(q[:, None, :], (len(q), u.size, 4))
    for _ in range(len(q) - 1):
        level = slerp(level[:-1], level[1:], u[None, :])
    return level[0]


# -------------------------------------------------------------------------- kinematics
class ToolKinematics:
    """The robot's MJCF for IK and FK of its tool site.  ``q0`` (nq,) is the initial
    state (the MJCF keyframe the MuJoCo backend starts from); ``qpos`` / ``dof`` index
    the robot's joints in qpos / qvel."""

    def __init__(self, robot: Robot):
        from trajgen.backends.mujoco.model import import_mujoco, robot_model, site_names

        mujoco = import_mujoco()

        if robot.mjcf is None:
            raise ConfigError("a tool-space motion needs the robot's MJCF model (for IK)",
                              file=robot.path, key="model.mjcf",
                              expected="[model] mjcf = the path of the arm's MJCF file")
        model, joint_map = robot_model(robot)
        if joint_map.tool_site < 0:
            raise ConfigError(f"no site named {robot.tool_site!r} in {robot.mjcf.name}",
                              file=robot.path, key="model.tool_site",
                              value=robot.tool_site,
                              expected=f"one of the MJCF's sites {site_names(model)}")
        self.robot, self.model, self.joint_map = robot, model, joint_map
        self.site = robot.tool_site
        self.site_id = joint_map.tool_site
        self.qpos = np.atleast_1d(np.arange(model.nq)[joint_map.qpos])
        self.dof = np.atleast_1d(np.arange(model.nv)[joint_map.dof])
        self.data = mujoco.MjData(model)
        if joint_map.keyframe >= 0:
            mujoco.mj_resetDataKeyframe(model, self.data, joint_map.keyframe)
        else:
            mujoco.mj_resetData(model, self.data)
        self.q0 = self.data.qpos.copy()
        #: IK steps taken (QP solves), for benchmarks
        self.solves = 0

    @property
    def initial(self) -> np.ndarray:
        """The robot's joints (J,) rad in the initial state."""
        return self.q0[self.qpos].copy()

    def new_data(self):
        """A MuJoCo MjData of the model of its own (for :meth:`forward` in another
        thread than the plan's)."""
        from trajgen.backends.mujoco.model import import_mujoco

        return import_mujoco().MjData(self.model)

    def forward(self, positions: np.ndarray, data=None) -> tuple[np.ndarray, np.ndarray]:
        """Tool site (N, 3) m and (N, 4) quaternions for joint positions (N, J) rad; the
        MJCF's other joints at the initial state.  data: the MjData to compute in (default:
        this object's own)."""
        from trajgen.backends.mujoco.model import import_mujoco

        mujoco = import_mujoco()
        positions = np.atleast_2d(positions)
        xyz = np.empty((len(positions), 3))
        quat = np.empty((len(positions), 4))
        data = self.data if data is None else data
        model, site = self.model, self.site_id
        data.qpos[:] = self.q0
        for n, q in enumerate(positions):
            data.qpos[self.qpos] = q
            mujoco.mj_kinematics(model, data)
            xyz[n] = data.site_xpos[site]
            mujoco.mju_mat2Quat(quat[n], data.site_xmat[site])
        return xyz, quat

    def solve(self, times: np.ndarray, xyz: np.ndarray, quat: np.ndarray,
              seed: np.ndarray, tolerance: tuple[float, float]
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """IK at every sample, in order, each seeded from the one before (the first from
        ``seed`` (J,)).  Returns joints (N, J) rad and residuals (N,) mm and (N,) deg
        after convergence: the residual below CONVERGED x ``tolerance`` (mm, deg), or the
        iterations spent."""
        from trajgen.backends.mujoco.model import import_mujoco

        mujoco = import_mujoco()
        import mink

        model = self.model
        reached = np.empty(4)
        config = mink.Configuration(model)
        full = self.q0.copy()
        # a seed outside the robot's limits (a keyframe past them) starts at the nearest
        # pose inside: the limit's rows would have no step to offer from outside
        full[self.qpos] = np.clip(seed, self.robot.lower, self.robot.upper)
        config.update(full)
        task = mink.FrameTask(self.site, "site", position_cost=1.0, orientation_cost=1.0)
        # A faint pull toward the starting guess (the seed, then each sample's
        # extrapolation) keeps the joints where the pose leaves them free or nearly so
        # (forearm roll against wrist rotate with the wrist straight), so they do not
        # wander there; it is weak (POSTURE_COST^2 against 1) and pulls toward a guess
        # within a step of the solution, so the pose still converges.
        posture = mink.PostureTask(model, cost=POSTURE_COST)
        posture.set_target(full)
        tasks = [task, posture]
        # Only the robot's joints are bounded, by the robot's limits: a joint trajgen
        # does not drive is frozen where the keyframe left it, which may be just
        # outside its own range (a knob settled past its stop), and a bound on it
        # would make every step infeasible.
        limit = _robot_joint_limit(mink, model.nv, self.qpos, self.dof, self.robot.lower,
                                   self.robot.upper)
        frozen = np.setdiff1d(np.arange(model.nv), self.dof)
        constraints = [mink.DofFreezingTask(model, frozen.tolist())] if frozen.size else []
        stop_mm, stop_rad = CONVERGED * tolerance[0], math.radians(CONVERGED * tolerance[1])
        out = np.empty((len(times), self.qpos.size))
        res_mm, res_deg = np.empty(len(times)), np.empty(len(times))
        for n in range(len(times)):
            target = mink.SE3.from_rotation_and_translation(mink.SO3(quat[n]), xyz[n])
            task.set_target(target)
            if n >= 1:      # start where the previous solutions were heading
                full[self.qpos] = np.clip(_extrapolate(times, out, n), self.robot.lower,
                                          self.robot.upper)
                config.update(full)
                posture.set_target(full)
            for _ in range(FIRST_ITERATIONS if n == 0 else NEXT_ITERATIONS):
                err = task.compute_error(config)
                if (np.linalg.norm(err[:3]) * 1e3 <= stop_mm
                        and np.linalg.norm(err[3:]) <= stop_rad):
                    break
                try:
                    v = mink.solve_ik(config, tasks, 1.0, "daqp", damping=1e-3,
                                      limits=[limit], constraints=constraints)
                    self.solves += 1
                except mink.NoSolutionFound:
                    break
                if not np.any(v):
                    break
                config.integrate_inplace(v, 1.0)
            # the residual as the tool's distance and angle from the target (the task's
            # error is a twist, whose translation part is not the distance)
            data = config.data
            mujoco.mju_mat2Quat(reached, data.site_xmat[self.site_id])
            res_mm[n] = np.linalg.norm(data.site_xpos[self.site_id] - xyz[n]) * 1e3
            res_deg[n] = rotation_angle_deg(reached, quat[n])
            out[n] = config.q[self.qpos]
        return out, res_mm, res_deg


#: The fraction of the distance to a joint limit one IK step may cover (mink's default)
LIMIT_GAIN = 0.95


def _robot_joint_limit(mink, nv: int, qpos: np.ndarray, dof: np.ndarray,
                       lower: np.ndarray, upper: np.ndarray):
    """A mink limit that bounds the robot's joints alone: qpos indices ``qpos`` (J,) and
    their dofs ``dof`` (J,) (hinges and slides: one each) within [lower, upper] (J,)
    rad, each step covering at most LIMIT_GAIN of the distance left.  Unlike
    ``mink.ConfigurationLimit`` it has no rows for the model's other joints."""

    class RobotJointLimit(mink.Limit):
        def __init__(self):
            self.G = np.vstack([np.eye(nv)[dof], -np.eye(nv)[dof]])

        def compute_qp_inequalities(self, configuration, dt):
            del dt
            q = configuration.q[qpos]
            return mink.Constraint(G=self.G, h=LIMIT_GAIN * np.concatenate(
                [upper - q, q - lower]))

    return RobotJointLimit()


def _extrapolate(times: np.ndarray, solved: np.ndarray, n: int) -> np.ndarray:
    """A guess for sample n: the polynomial through the last (up to) three solutions
    ``solved[:n]`` (N, J), evaluated at times[n] (Lagrange weights)."""
    k = np.arange(max(0, n - 3), n)
    tk = times[k]
    diff = tk[:, None] - tk[None, :]
    np.fill_diagonal(diff, 1.0)
    near = np.broadcast_to(times[n] - tk, diff.shape).copy()
    np.fill_diagonal(near, 1.0)
    weights = np.prod(near / diff, axis=1)
    return weights @ solved[k]


# ---------------------------------------------------------------------------- the plan
@dataclass(frozen=True)
class Deviation:
    """The tool's deviation from the intended path along a joint trajectory: times (N,)
    s, planned positions (N, 3) m and quaternions (N, 4), and the distance (N,) mm and
    angle (N,) deg to the intended pose at the same time."""

    times: np.ndarray
    positions: np.ndarray
    quaternions: np.ndarray
    position_mm: np.ndarray
    orientation_deg: np.ndarray

    @property
    def max_mm(self) -> float:
        return float(self.position_mm.max())

    @property
    def max_deg(self) -> float:
        return float(self.orientation_deg.max())


@dataclass
class ToolPlan:
    """A tool path solved into joint motion.  path: the intended :class:`ToolPath`;
    tolerance: (mm, deg); sample_times (N,) s and sample_joints (N, J) rad: the IK
    solutions; residual_mm / residual_deg (N,): their residuals; trajectory: the
    monotone joint fit through them; kinematics: the model for FK; rate_hz: how densely
    the deviation is sampled (the robot's rate); tracking: (mm, deg) how far the measured
    tool may be from the commanded tool on a tick of a run."""

    path: ToolPath
    tolerance: tuple[float, float]
    sample_times: np.ndarray
    sample_joints: np.ndarray
    residual_mm: np.ndarray
    residual_deg: np.ndarray
    trajectory: PiecewiseCubic
    kinematics: ToolKinematics
    rate_hz: float
    tracking: tuple[float, float] = (DEFAULT_TRACKING_MM, DEFAULT_TRACKING_DEG)
    _deviations: dict = field(default_factory=dict, repr=False)

    def deviation(self, trajectory: PiecewiseCubic | None = None) -> Deviation:
        """FK of ``trajectory`` (default: the fit) at the robot's rate against the
        intended path.  A retimed trajectory (same knots, other times) is compared
        knot for knot: its time maps back to the fit's piecewise linearly, as the
        retiming stretched each segment."""
        traj = self.trajectory if trajectory is None else trajectory
        key = id(traj)
        cached = self._deviations.get(key)
        if cached is not None and cached[0] is traj:
            return cached[1]
        t = _dense(traj.t0, traj.t_end, self.rate_hz)
        if traj is self.trajectory or traj.times.size != self.trajectory.times.size:
            t_path = t
        else:
            t_path = np.interp(t, traj.times, self.trajectory.times)
        xyz, quat = self.kinematics.forward(traj(t))
        want_xyz, want_q = self.path.position(t_path), self.path.orientation(t_path)
        dev = Deviation(t, xyz, quat, np.linalg.norm(xyz - want_xyz, axis=1) * 1e3,
                        rotation_angle_deg(quat, want_q))
        self._deviations = {key: (traj, dev)}
        return dev

    def checked(self, trajectory: PiecewiseCubic, report: CheckReport,
                bracket_tolerance: float = 1e-9) -> CheckReport:
        """``report`` (the joint check of ``trajectory``) with the tool's rows added:
        bracket overshoot of the position path per axis and deviation beyond the
        tolerance (kind ``tool_deviation``)."""
        J = report.n_joints
        names = tuple(report.joint_names or [str(j) for j in range(J)])
        names_of = ("kind", "joint", "segment", "time", "value", "bound", "excess")
        cols = {k: [report.column(k)] for k in names_of}
        bracket = self.path.bracket_report(bracket_tolerance)
        if bracket is not None and len(bracket):
            for k in cols:
                b = bracket.column(k)
                cols[k].append(b + J if k == "joint" else b)
        dev = self.deviation(trajectory)
        code = VIOLATION_KINDS.index("tool_deviation")
        for row, values, bound in ((3, dev.position_mm, self.tolerance[0]),
                                   (4, dev.orientation_deg, self.tolerance[1])):
            n = int(np.argmax(values))
            if values[n] > bound:
                seg = int(np.clip(np.searchsorted(trajectory.times, dev.times[n]) - 1, 0,
                                  trajectory.n_segments - 1))
                new = {"kind": code, "joint": J + row, "segment": seg,
                       "time": dev.times[n], "value": values[n], "bound": bound,
                       "excess": values[n] - bound}
                for k in cols:
                    cols[k].append(np.array([new[k]], dtype=cols[k][0].dtype))
        merged = {k: np.concatenate(v) for k, v in cols.items()}
        checked = report.checked + tuple(k for k in ("tool_deviation",)
                                         if k not in report.checked)
        return CheckReport(merged, names + AXES + DEVIATION_ROWS, J, report.n_segments,
                           checked)

    def describe(self, trajectory: PiecewiseCubic | None = None) -> str:
        """The path, the IK and the deviation reached, in one phrase."""
        dev = self.deviation(trajectory)
        path = self.path
        keys = len(path.times)
        blend = "spherical Bezier" if path.kind == "bezier" else f"{path.blend} orientation"
        return (f"tool space: {path.kind} path, {blend}, {keys} keyframes; IK at "
                f"{self.sample_times.size} samples, monotone joint fit; deviation max "
                f"{dev.max_mm:.3f} mm, {dev.max_deg:.3f} deg (tolerance "
                f"{self.tolerance[0]:g} mm, {self.tolerance[1]:g} deg; tracking "
                f"{self.tracking[0]:g} mm, {self.tracking[1]:g} deg)")

    def to_dict(self, trajectory: PiecewiseCubic | None = None) -> dict:
        dev = self.deviation(trajectory)
        return {"kind": self.path.kind, "orientation_blend": self.path.blend,
                "keyframes": int(len(self.path.times)),
                "ik_samples": int(self.sample_times.size),
                "deviation": {"position_mm": dev.max_mm, "orientation_deg": dev.max_deg},
                "tolerance": {"position_mm": self.tolerance[0],
                              "orientation_deg": self.tolerance[1]},
                "tracking": {"position_mm": self.tracking[0],
                             "orientation_deg": self.tracking[1]},
                "ik_residual": {"position_mm": float(self.residual_mm.max()),
                                "orientation_deg": float(self.residual_deg.max())}}


def _dense(t0: float, t1: float, rate_hz: float) -> np.ndarray:
    """t0 + k / rate up to t1, and t1 itself."""
    n = int(math.floor((t1 - t0) * rate_hz + 1e-9))
    t = t0 + np.arange(n + 1) / rate_hz
    return t if t[-1] >= t1 - 1e-12 else np.append(t, t1)


def sample_times(path: ToolPath, rate_hz: float) -> np.ndarray:
    """IK sample times: a uniform grid at ``rate_hz`` (as near as whole steps between
    consecutive keyframes allow) through every keyframe time, so the fit passes through
    every keyframe pose."""
    keys = path.keyframe_times
    parts = []
    for a, b in zip(keys[:-1], keys[1:]):
        n = max(1, int(math.ceil((b - a) * rate_hz - 1e-9)))
        parts.append(a + (b - a) * np.arange(n) / n)
    parts.append(keys[-1:])
    return np.concatenate(parts)


def solve_path(robot: Robot, path: ToolPath, *, tolerance: tuple[float, float] = (
        DEFAULT_POSITION_MM, DEFAULT_ORIENTATION_DEG), seed: ArrayLike | None = None,
        ik_rate_hz: float | None = None, file: Any = None,
        kinematics: ToolKinematics | None = None,
        tracking: tuple[float, float] = (DEFAULT_TRACKING_MM, DEFAULT_TRACKING_DEG)
        ) -> ToolPlan:
    """IK along ``path`` and the monotone joint fit (see the module docstring).

    tolerance: (mm, deg) the IK residual and the tool's deviation may reach; tracking:
    (mm, deg) the measured tool's distance from the commanded tool a run allows; seed (J,)
    rad: where IK starts (default: the robot's initial state); ik_rate_hz: IK samples per
    second (default :data:`IK_RATE_HZ`).  An unreachable sample is
    :class:`UnreachablePose` naming the keyframe (or the time) and the residual.
    """
    kin = ToolKinematics(robot) if kinematics is None else kinematics
    seed = kin.initial if seed is None else np.asarray(seed, dtype=float)
    t = sample_times(path, IK_RATE_HZ if ik_rate_hz is None else ik_rate_hz)
    q, res_mm, res_deg = kin.solve(t, path.position(t), path.orientation(t), seed,
                                   tolerance)
    bad = np.flatnonzero((res_mm > tolerance[0]) | (res_deg > tolerance[1]))
    if bad.size:
        n = int(bad[0])
        at, mm, deg = float(t[n]), float(res_mm[n]), float(res_deg[n])
        # the path leaves the arm's reach on its way to a keyframe: name that keyframe
        # when it is out of reach itself (solved from the last pose reached)
        later = path.keyframe_times[path.keyframe_times >= at]
        if later.size and later[0] != at:
            start = q[n - 1] if n else seed
            one = np.array([later[0]])
            _, k_mm, k_deg = kin.solve(one, path.position(one), path.orientation(one),
                                       start, tolerance)
            if k_mm[0] > tolerance[0] or k_deg[0] > tolerance[1]:
                at, mm, deg = float(later[0]), float(k_mm[0]), float(k_deg[0])
        raise UnreachablePose(
            f"unreachable tool pose at {_where(path, at)}: IK residual "
            f"{mm:.3g} mm, {deg:.3g} deg after convergence",
            file=file, key=_key(path, at),
            value=[round(float(x), 6) for x in path.position([at])[0]],
            expected=f"a pose the arm reaches within {tolerance[0]:g} mm, "
                     f"{tolerance[1]:g} deg (move it nearer the base or change its "
                     "orientation)")
    traj = monotone(t, q, joint_names=robot.joint_names)
    return ToolPlan(path, tolerance, t, q, res_mm, res_deg, traj, kin, float(robot.rate_hz),
                    tracking=(float(tracking[0]), float(tracking[1])))


def _keyframe_at(path: ToolPath, t: float) -> int | None:
    near = np.flatnonzero(np.abs(path.times - t) <= 1e-9)
    return int(near[0]) if near.size else None


def _where(path: ToolPath, t: float) -> str:
    k = _keyframe_at(path, t)
    if k is not None:
        return f"keyframe {k} (t = {t:.4g} s)"
    times = path.keyframe_times
    i = int(np.searchsorted(times, t)) - 1
    return f"t = {t:.4g} s (between keyframes {i} and {i + 1})" if path.kind != "bezier" \
        else f"t = {t:.4g} s (along the Bezier curve)"


def _key(path: ToolPath, t: float) -> str:
    k = _keyframe_at(path, t)
    return f"keyframes[{k}]" if k is not None else "keyframes"


# ------------------------------------------------------------------------ motion files
#: Top-level keys of a tool-space motion file, and of its keyframes.
TOOL_MOTION_KEYS = {"robot", "space", "kind", "units", "orientation_blend", "tolerance",
                    "tracking", "seed", "keyframes", "description"}
TOOL_KEYFRAME_KEYS = {"time", "position", "orientation", "rpy"}


def _numbers(kt, key: str, n: int, scale: float = 1.0, most: float | None = None,
             unit: str = "") -> np.ndarray:
    """``kt``'s ``key``: a list of ``n`` finite numbers (each within +-``most``), times
    ``scale``; else a ConfigError at the entry."""
    v = kt.raw(key)
    if not isinstance(v, list) or len(v) != n:
        raise kt.error(key, v, "wrong value", f"a list of {n} numbers")
    for i, x in enumerate(v):
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
            raise ConfigError("wrong value", file=kt.file, key=f"{kt.key(key)}[{i}]",
                              value=x, expected="a finite number")
        if most is not None and abs(x) > most:
            raise ConfigError("out of range", file=kt.file, key=f"{kt.key(key)}[{i}]",
                              value=x, expected=f"a coordinate within +-{most:g} {unit}")
    return np.array(v, dtype=float) * scale


def _orientation(kt, scale: float) -> np.ndarray:
    has_q, has_rpy = kt.has("orientation"), kt.has("rpy")
    one = ("exactly one of orientation = [w, x, y, z] (a unit quaternion) or "
           "rpy = [roll, pitch, yaw]")
    if has_q and has_rpy:
        raise kt.error("rpy", kt.raw("rpy"), "both orientation and rpy are given", one)
    if not has_q and not has_rpy:
        raise kt.missing("orientation", one)
    if has_rpy:
        return quat_from_rpy(_numbers(kt, "rpy", 3, scale))
    q = _numbers(kt, "orientation", 4)
    big = float(np.abs(q).max())           # scaled first: a norm of 1e308s overflows
    norm = big * float(np.linalg.norm(q / big)) if big > 0.0 else 0.0
    if abs(norm - 1.0) > UNIT_NORM_TOLERANCE:
        raise kt.error("orientation", kt.raw("orientation"),
                       f"not a unit quaternion (norm {norm:.9g})",
                       f"[w, x, y, z] of norm 1 (within {UNIT_NORM_TOLERANCE:g})")
    return q / norm


def _tolerance(top, key: str = "tolerance", defaults=(DEFAULT_POSITION_MM,
               DEFAULT_ORIENTATION_DEG), most=(MAX_POSITION_MM, MAX_ORIENTATION_DEG)
               ) -> tuple[float, float]:
    """The (mm, deg) table ``key`` of a tool-space motion file: ``tolerance`` (the plan's
    deviation and the IK residual) or, with its defaults and bounds, ``tracking`` (the
    measured tool against the commanded tool)."""
    tt = top.table(key)
    tt.unknown_keys({"position_mm", "orientation_deg"})
    mm = tt.number("position_mm", default=defaults[0], positive=True)
    deg = tt.number("orientation_deg", default=defaults[1], positive=True)
    # IK converges to a fraction of the tolerance: a huge one would let it stop at the
    # seed pose and call any path "within tolerance"; a huge tracking tolerance would
    # pass an arm that never left its start
    for name, value, bound, unit in (("position_mm", mm, most[0], "mm"),
                                     ("orientation_deg", deg, most[1], "deg")):
        if value > bound:
            raise tt.error(name, value, "too loose to mean anything",
                           f"a tolerance in (0, {bound:g}] {unit}")
    return float(mm), float(deg)


def _times(frames, kind: str, keyframe_times) -> np.ndarray:
    from trajgen.bounds import check_duration

    if kind == "bezier":
        for kt in (frames[0], frames[-1]):
            if not kt.has("time"):
                raise kt.missing("time", "a time on the first and the last Bezier "
                                 "control point")
        for kt in frames[1:-1]:
            if kt.has("time"):
                raise kt.error("time", kt.raw("time"), "a Bezier control point between "
                               "the ends has no time (the curve does not pass through it)",
                               "no time, or a kind that passes every keyframe")
        ends = keyframe_times([frames[0], frames[-1]])
        t = np.full(len(frames), np.nan)
        t[0], t[-1] = ends
    else:
        untimed = [kt for kt in frames if not kt.has("time")]
        if untimed:
            raise untimed[0].missing("time", "a time on every keyframe of a tool-space "
                                     "motion (bezier: on the first and last only)")
        t = keyframe_times(frames)
    check_duration(float(t[-1] - t[0]), file=frames[0].file, key="keyframes")
    return t


def read_tool_motion(top, path: Path, robot: Robot, scale: float, keyframe_times
                     ) -> ToolPlan:
    """A tool-space motion file (its top-level :class:`~trajgen.tomlfile.Table`) solved
    for ``robot``: its keys checked (ConfigError naming file, key and value), the path
    built, IK run and fitted.  scale: rad per unit of the file (rpy and seed);
    keyframe_times: the motion files' reader of keyframe times (keyframe tables ->
    (K,) s, strictly increasing), so both spaces read times alike."""
    top.unknown_keys(TOOL_MOTION_KEYS)
    kind = top.string("kind", default="catmull_rom", choices=PATH_KINDS)
    blend = top.string("orientation_blend", default="slerp", choices=BLENDS)
    if top.has("orientation_blend") and kind == "bezier":
        raise top.error("orientation_blend", blend, "has no meaning for kind 'bezier' (its "
                        "orientation is the spherical Bezier of the keyframes)",
                        "no orientation_blend with kind = 'bezier'")
    tolerance = _tolerance(top)
    tracking = _tolerance(top, "tracking", (DEFAULT_TRACKING_MM, DEFAULT_TRACKING_DEG),
                          (MAX_TRACKING_MM, MAX_TRACKING_DEG))
    frames = top.array_of_tables("keyframes")
    if len(frames) < 2:
        raise top.error("keyframes", len(frames), "too few keyframes", "at least 2")
    if kind == "bezier" and len(frames) > MAX_BEZIER_ORDER + 1:
        raise top.error("keyframes", len(frames), "too many Bezier control points",
                        f"at most {MAX_BEZIER_ORDER + 1}")
    for kt in frames:
        kt.unknown_keys(TOOL_KEYFRAME_KEYS)
        if not kt.has("position"):
            raise kt.missing("position", "[x, y, z] of the tool site, m")
    times = _times(frames, kind, keyframe_times)
    # no arm reaches 100 km; beyond it the path's cubics overflow (as LIMIT_RANGES says
    # of joint positions)
    most = LIMIT_RANGES["position"][1]
    xyz = np.array([_numbers(kt, "position", 3, most=most, unit="m") for kt in frames])
    quats = np.array([_orientation(kt, scale) for kt in frames])
    seed = _numbers(top, "seed", robot.n_joints, scale) if top.has("seed") else None
    if seed is not None:
        out = np.flatnonzero((seed < robot.lower) | (seed > robot.upper))
        if out.size:
            j = int(out[0])
            raise ConfigError("outside the joint limits", file=path, key=f"seed[{j}]",
                              value=float(seed[j]) / scale,
                              expected=f"{robot.joint_names[j]} within [{robot.lower[j]:g}, "
                                       f"{robot.upper[j]:g}] rad")
    try:
        tool_path = ToolPath(kind, blend, times, xyz, quats)
    except InputError as exc:
        raise ConfigError(exc.problem, file=path, key="keyframes", value=exc.value,
                          expected=exc.expected) from None
    try:
        kin = ToolKinematics(robot)
    except BackendError as exc:
        raise ConfigError(exc.problem, file=exc.file, key=exc.key, value=exc.value,
                          expected=exc.expected) from None
    return solve_path(robot, tool_path, tolerance=tolerance, seed=seed, file=path,
                      kinematics=kin, tracking=tracking)
