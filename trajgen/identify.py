"""Measuring what the arm does: each joint's servo stiffness, its lag at several speeds
and the largest velocity and acceleration it tracks within its path tolerance, from test
motions streamed to any open backend (``trajgen identify``).

The test motions (:func:`trials`) move one joint at a time about a ``pose`` (the
others held there), inside an envelope: ``fraction`` of the joint's range, half each
side (moved inwards near a limit).  Each stops at its waypoints
(:func:`trajgen.timing.plan`), is proven by the exact check against the robot's own
limits and is streamed by the :class:`~trajgen.stream.Streamer` like any run:

* ``static``: an S-curve at the slowest level, to +A/2 from below, held; to +A and back to +A/2
  from above, held; to -A/2 from above, held; to -A and back to -A/2 from below, held;
  back to the pose.  Each pose held from both sides, so the friction band cancels in the
  mean of the two errors.
* ``level L`` for each level L (fractions of the joint's ``max_velocity`` and
  ``max_acceleration``, stepped up; the first one the arm does not track within its path
  tolerance ends the joint's series): pose -> +A -> -A -> pose, with the profile trajgen
  plans the robot's own moves with (live, move-to-start, untimed waypoints): at the full
  acceleration up to the velocity limit, or the robot's S-curve where it bounds jerk.

A position servo holds ``tau = k (setpoint - measured)``, ``k`` its stiffness (N m/rad;
in MuJoCo ``kp * gear^2`` of each position actuator on the joint, summed).  What ``k``
must supply is read from the robot's MJCF (:class:`ArmModel`):

* where gravity loads the joint (the model's gravity torque at the held pose,
  ``qfrc_bias`` at rest, is more than the friction band shows): ``k = tau_g . e / e . e``
  over the held poses, each error the mean of its two approaches (:func:`gravity_fit`);
* elsewhere (a vertical axis: waist, shoulder_pan, joint1, and a wrist rotation whose
  gravity torque is below its friction), from the accelerations of the slow levels: the
  rigid-body torque ``M(q) q'' + c(q, q')`` of the measured motion (the inertia from the
  model's mass matrix) against ``k e + d e' - f sign(q') + c0`` by least squares
  (:func:`inertia_fit`; ``d`` the damping the velocity feed-forward leaves, ``f`` the
  friction), the measured derivatives from a Savitzky-Golay filter.

A servo that does not behave as a spring (the emulator's first-order physics, which
lands on every goal: no sag under any gravity torque, an error that does not follow the
torque) has no stiffness: it is reported as None with the reason, never as a number.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from trajgen.arm_model import ArmModel
from trajgen.backends.base import Backend
from trajgen.check import check_trajectory
from trajgen.errors import InputError
from trajgen.log import MOTION, TickLog
from trajgen.piecewise import PiecewiseCubic
from trajgen.range_rule import RangeModel
from trajgen.robot import DEFAULT_JERK_PER_S, TOLERANCE_RANGE, Robot
from trajgen.stream import StreamResult, StreamStats, Streamer
from trajgen.timing import plan
from trajgen.torque_rule import TorqueModel, round_down, round_down_figures

#: How a level the feed-forward refused (its torque beyond the servo's) is reported
REFUSED = "feed-forward refused"
#: The levels' profile: True, S-curves (acceleration ramped in 0.1 s); False, the one
#: trajgen plans the robot's own moves with (see :func:`_levelled`)
SMOOTH_LEVELS = False
#: s the pose is held with the feed-forward before the levels (see :func:`identify`)
LIFT_S = 1.0
#: The envelope's default: the test motions span this fraction of each joint's range
DEFAULT_FRACTION = 0.2
#: The default levels: fractions of each joint's max_velocity and max_acceleration
DEFAULT_LEVELS = (0.25, 0.5, 0.75, 1.0)
#: s each pose of the static test is held; the last HOLD_WINDOW of it is averaged
DEFAULT_HOLD_S = 1.5
HOLD_WINDOW = 0.4
#: The levels whose motions the inertia fit uses (at most this fraction of the limits:
#: above it the actuators may saturate, where the error no longer follows the torque;
#: a joint that keeps the torque rule at its limits (:mod:`trajgen.torque_rule`) cannot
#: saturate at any level, and its fit uses every level)
FIT_LEVEL = 0.5
#: N m: a joint whose model gravity torque stays below this at the held poses carries
#: none (a vertical axis); it is measured from its accelerations
GRAVITY_MIN = 1e-3
#: The static test's mean sag must exceed this many times its friction half-band, else
#: friction hides gravity there and the joint is measured from its accelerations
BAND_RATIO = 2.0
#: The inertia fit leaves out the ticks below this fraction of the joint's peak speed,
#: where friction turns over and is no step
SLOW_FRACTION = 0.1
#: The least R^2, and the largest relative standard error of the slope, of an inertia
#: fit whose stiffness is reported (a spring read through a 4096-tick encoder fits with
#: R^2 0.86-0.99; the first-order emulator's servo, no spring, with 0.1)
MIN_R2 = 0.5
MAX_RELATIVE_SE = 0.02
#: Savitzky-Golay window (s) and polynomial order for the measured derivatives
SG_WINDOW_S = 0.05
SG_ORDER = 3
#: Safety factors of the recommendations: the path tolerance over the worst error at the
#: recommended limits (plus the sag the rest of the range adds), the goal tolerance over
#: the worst static error over the range (sag and friction band)
PATH_MARGIN = 2.0
GOAL_MARGIN = 1.5
#: The least tolerance recommended, rad (m)
MIN_TOLERANCE = 0.01


@dataclass(frozen=True)
class Envelope:
    """Where and how hard the test motions go: ``fraction`` of each joint's range (the
    whole span, half each side of the pose), ``levels`` (fractions in (0, 1] of its
    velocity and acceleration limits, increasing) and ``hold_s`` (s each static pose is
    held)."""

    fraction: float = DEFAULT_FRACTION
    levels: tuple[float, ...] = DEFAULT_LEVELS
    hold_s: float = DEFAULT_HOLD_S

    def __post_init__(self):
        if not (math.isfinite(self.fraction) and 0 < self.fraction <= 1):
            raise InputError("the envelope is a fraction of each joint's range",
                             key="--envelope", value=self.fraction,
                             expected="a number in (0, 1]")
        levels = tuple(float(x) for x in self.levels)
        if not levels or not all(math.isfinite(x) and 0 < x <= 1 for x in levels) or any(
                b <= a for a, b in zip(levels, levels[1:])):
            raise InputError("levels are fractions of the limits, stepped up",
                             key="--levels", value=",".join(f"{x:g}" for x in self.levels),
                             expected="increasing numbers in (0, 1], e.g. 0.25,0.5,0.75,1")
        object.__setattr__(self, "levels", levels)
        if not (math.isfinite(self.hold_s) and 0.2 <= self.hold_s <= 10):
            raise InputError("the hold of a static pose is out of range", key="--hold",
                             value=self.hold_s, expected="a number of s in [0.2, 10]")


@dataclass(frozen=True)
class Trial:
    """One test motion of joint ``joint`` (index): ``kind`` "static", "level" or "fit"
    (a level streamed without feed-forward, for the stiffness alone),
    ``level`` its fraction of the limits, the trajectory (s from 0) and, for the static
    test, the hold windows (start, end) s over which the held error is averaged, with the
    side each was approached from (+1 from below, -1 from above) and its pose's index."""

    joint: int
    kind: str
    level: float
    trajectory: PiecewiseCubic
    holds: tuple[tuple[float, float, int, int], ...] = ()
    #: streamed with the backend's feed-forward (else with it off)
    feedforward: bool = False

    @property
    def name(self) -> str:
        return self.kind if self.kind in ("static", "lift") else f"{self.kind} {self.level:g}"


#: The share of each joint's range kept clear of its limits by the test motions
LIMIT_MARGIN = 0.02


def amplitudes(robot: Robot, fraction: float) -> np.ndarray:
    """(J,) rad: the envelope's half-span: ``fraction`` of each joint's range, halved, at
    most what leaves LIMIT_MARGIN of the range clear at both ends."""
    span = robot.upper - robot.lower
    return np.minimum(fraction, 1.0 - 2.0 * LIMIT_MARGIN) * span / 2.0


def centres(robot: Robot, pose: np.ndarray, fraction: float) -> np.ndarray:
    """(J,) rad: where each joint's test motions are centred: its ``pose`` value, moved
    inwards just enough for the envelope to stay LIMIT_MARGIN of the range clear of its
    limits (a joint held at a limit, like a closed gripper)."""
    span = robot.upper - robot.lower
    a = amplitudes(robot, fraction)
    room = LIMIT_MARGIN * span + a
    return np.clip(pose, robot.lower + room, robot.upper - room)


def _levelled(robot: Robot, level: float,
              smooth: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """(vmax, amax, jerk) (J,) of a level: the limits times ``level``.  ``smooth``: an
    S-curve whose acceleration ramps in 0.1 s (DEFAULT_JERK_PER_S, or the robot's
    max_jerk times level where lower); else the profile trajgen plans for this robot's
    own moves (move-to-start, live, untimed waypoints): its planning jerk times level,
    or None, accelerate / cruise / decelerate at the full acceleration, the hardest on
    the servo."""
    vmax, amax = level * robot.max_velocity, level * robot.max_acceleration
    if not smooth:
        planning = robot.planning_jerk
        return vmax, amax, None if planning is None else level * planning
    jerk = DEFAULT_JERK_PER_S * amax
    if robot.max_jerk is not None:
        jerk = np.minimum(jerk, np.where(np.isfinite(robot.max_jerk),
                                         level * robot.max_jerk, np.inf))
    return vmax, amax, jerk


def _moves(robot: Robot, pose: np.ndarray, j: int, offsets, level: float,
           hold: float | None = None, smooth: bool = True):
    """The motion through pose + offsets[k] on joint j (the others at the pose), stopping
    at each, at ``level`` (see :func:`_levelled`): (trajectory, waypoint times)."""
    points = np.repeat(pose[None, :], len(offsets), axis=0)
    points[:, j] += np.asarray(offsets, dtype=float)
    vmax, amax, jerk = _levelled(robot, level, smooth)
    kwargs = {} if hold is None else {"hold": hold}
    timing = plan(points, vmax, amax, kind="hermite", max_jerk=jerk,
                  joint_names=robot.joint_names, **kwargs)
    return timing.trajectory, np.asarray(timing.times, dtype=float)


def trials(robot: Robot, pose: np.ndarray, j: int, envelope: Envelope, *,
           feedforward: bool = False, fit_level: float = FIT_LEVEL) -> list[Trial]:
    """Joint j's test motions about ``pose`` (J,) rad (joint j at its :func:`centres`
    value, the others held at the pose): the static test, then one per level (see the
    module docstring).  ``feedforward``: the backend feeds forward; then the levels run
    with it (what the arm tracks is with feed-forward) and the stiffness is measured
    without it, by the static test and a "fit" motion at each level up to ``fit_level``."""
    a = amplitudes(robot, envelope.fraction)[j]
    pose = np.array(pose, dtype=float)
    pose[j] = centres(robot, pose, envelope.fraction)[j]
    h = a / 2.0
    # pose, +h (from below), hold, +A, +h (from above), hold, -h (from above), hold,
    # -A, -h (from below), hold, pose
    offsets = [0.0, h, h, a, h, h, -h, -h, -a, -h, -h, 0.0]
    traj, times = _moves(robot, pose, j, offsets, envelope.levels[0], envelope.hold_s)
    holds = []
    for (k, side, which) in ((1, +1, 0), (4, -1, 0), (6, -1, 1), (9, +1, 1)):
        t1 = float(times[k + 1])
        holds.append((t1 - HOLD_WINDOW * envelope.hold_s, t1, side, which))
    out = [Trial(j, "static", envelope.levels[0], traj, tuple(holds))]
    fit = [lv for lv in envelope.levels if lv <= fit_level] or [envelope.levels[0]]
    for kind, levels in ((("fit", fit), ("level", envelope.levels)) if feedforward
                         else (("level", envelope.levels),)):
        for level in levels:
            traj, _ = _moves(robot, pose, j, [0.0, a, -a, 0.0], level, smooth=SMOOTH_LEVELS)
            out.append(Trial(j, kind, level, traj, feedforward=kind == "level"
                             and feedforward))
    return out


def savgol(x: np.ndarray, dt: float, derivative: int, window_s: float = SG_WINDOW_S,
           order: int = SG_ORDER) -> np.ndarray:
    """The Savitzky-Golay estimate of ``x`` (N,) sampled every ``dt`` s, or of its first
    or second derivative (per s, per s^2), NaN within half a window of the ends."""
    half = max(order // 2 + 1, int(round(window_s / dt / 2)))
    k = np.arange(-half, half + 1) * dt
    V = np.vander(k, order + 1, increasing=True)          # (W, order + 1)
    coef = np.linalg.pinv(V)[derivative] * math.factorial(derivative)
    out = np.full(len(x), np.nan)
    if len(x) > 2 * half:
        out[half:-half] = np.convolve(x, coef[::-1], mode="valid")
    return out


@dataclass
class Run:
    """One test motion as streamed: the motion's rows (times s from its start, setpoints
    and measurements (N, J) rad, the setpoint each measurement was taken under, i.e. the
    one before it), and how it ended."""

    test: Trial
    result: StreamResult
    t: np.ndarray
    commanded: np.ndarray
    measured: np.ndarray
    held: np.ndarray

    @classmethod
    def of(cls, test: Trial, result: StreamResult) -> "Run":
        rows = result.log.rows()
        use = np.flatnonzero(rows["phase"] == MOTION)
        use = use[np.isfinite(rows["measured"][use]).all(axis=1)]
        cmd, meas = rows["commanded"], rows["measured"]
        held = cmd[np.maximum(use - 1, 0)]
        t = rows["scheduled"][use] - (rows["scheduled"][use[0]] if use.size else 0.0)
        return cls(test, result, t, cmd[use], meas[use], held)

    @property
    def error(self) -> np.ndarray:
        """(N, J) rad: |measured - commanded| on the tick (what the path tolerance
        bounds)."""
        return np.abs(self.measured - self.commanded)

    @property
    def tracked(self) -> bool:
        return self.result.stopped == "done"


@dataclass
class JointResult:
    """What identify found for one joint (rad, rad/s, rad/s^2, N m/rad, s)."""

    name: str
    stiffness: float | None = None
    method: str | None = None          #: "gravity" | "inertia" | None
    note: str = ""                     #: why there is no stiffness, or the fit's quality
    model_stiffness: float | None = None
    friction_band: float | None = None  #: rad: half the difference of the two approaches
    levels: list[dict] = field(default_factory=list)
    tracked_level: float | None = None  #: the largest level tracked, None: not even one
    recommended: dict = field(default_factory=dict)
    #: the torque rule (:mod:`trajgen.torque_rule`) at the config's limits: its terms N m,
    #: "need", "limit", "share", and the limits it allows ("max_velocity",
    #: "max_acceleration")
    torque: dict = field(default_factory=dict)
    #: the range rule (:mod:`trajgen.range_rule`) at the config's limits, rad: "lower",
    #: "upper", the servo range it is measured against ("servo_lower", "servo_upper",
    #: "range_name"), the margins ("margin_lower", "margin_upper") and the limits it
    #: allows ("allowed_lower", "allowed_upper")
    range: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"stiffness": self.stiffness, "method": self.method, "note": self.note,
                "model_stiffness": self.model_stiffness,
                "friction_band": self.friction_band, "levels": self.levels,
                "tracked_level": self.tracked_level, "recommended": self.recommended,
                "torque": self.torque, "range": self.range}


@dataclass
class Identification:
    """Every joint's :class:`JointResult` (robot order), the pose and envelope, the test
    motions run, the seconds of motion and of wall time, and how it ended
    (``stopped``: "done" | "signal"; ``signal`` its number)."""

    joints: list[JointResult]
    pose: np.ndarray
    amplitude: np.ndarray
    envelope: Envelope
    runs: list[Run]
    motion_s: float
    elapsed_s: float
    stopped: str = "done"
    signal: int | None = None
    #: the levels ran with the backend's feed-forward
    feedforward: bool = False

    def to_dict(self) -> dict:
        return {"pose": [float(x) for x in self.pose],
                "amplitude": [float(x) for x in self.amplitude],
                "envelope": {"fraction": self.envelope.fraction,
                             "levels": list(self.envelope.levels),
                             "hold_s": self.envelope.hold_s},
                "tests": len(self.runs), "motion_s": self.motion_s,
                "elapsed_s": self.elapsed_s, "stopped": self.stopped,
                "feedforward": self.feedforward,
                "joints": {r.name: r.to_dict() for r in self.joints}}


def gravity_fit(run: Run, j: int, arm: ArmModel,
                model_k: float | None = None) -> tuple[float | None, str, float, str]:
    """Joint j's stiffness from its static test: (k N m/rad or None, method, friction
    half-band rad, note).  method "gravity" when k is the gravity fit, "inertia" when the
    joint carries too little gravity for it (the caller measures it from accelerations),
    "" when there is none to report (the note says why).  ``model_k``: the stiffness the
    MJCF stands for, only to judge whether a spring would have sagged visibly."""
    pairs: dict[int, dict[int, tuple[float, np.ndarray]]] = {}
    for t0, t1, side, which in run.test.holds:
        use = (run.t >= t0) & (run.t <= t1)
        if not use.any():
            return None, "", math.nan, "the static test did not reach its holds"
        e = float(np.mean(run.held[use, j] - run.measured[use, j]))
        pairs.setdefault(which, {})[side] = (e, run.measured[use].mean(axis=0))
    if any(len(p) < 2 for p in pairs.values()):
        return None, "", math.nan, "the static test did not reach its holds"
    sag, tau, band = [], [], []
    for p in pairs.values():
        (e_up, q_up), (e_down, q_down) = p[+1], p[-1]
        sag.append((e_up + e_down) / 2.0)
        band.append(abs(e_up - e_down) / 2.0)
        tau.append(float(arm.gravity(np.vstack([q_up, q_down]))[:, j].mean()))
    sag, tau = np.array(sag), np.array(tau)
    friction = float(max(band))
    if np.abs(tau).max() < GRAVITY_MIN:
        return None, "inertia", friction, (f"no gravity torque ({np.abs(tau).max():.2g} N m "
                                           "at the held poses)")
    quantum = _quantum(run.measured[:, j])
    if np.abs(sag).max() <= 2.0 * quantum:
        # no sag: where a spring of the model's own stiffness would sag measurably, the
        # servo is no spring; else the gravity is too small for the encoder to see it
        expected = np.abs(tau).max() / model_k if model_k and model_k > 0 else math.inf
        if expected > 5.0 * quantum:
            return None, "", friction, (f"not identifiable: no sag under the model's "
                                        f"{np.abs(tau).max():.3g} N m of gravity (a spring "
                                        f"of its {model_k:.3g} N m/rad would sag "
                                        f"{expected:.4f} rad: the servo lands on its goal)")
        return None, "inertia", friction, (f"gravity ({np.abs(tau).max():.2g} N m) below "
                                           "the encoder's resolution")
    if np.abs(sag).min() < BAND_RATIO * friction:
        return None, "inertia", friction, (f"gravity ({np.abs(tau).max():.2g} N m) within "
                                           "its friction band")
    k = float(tau @ sag / (sag @ sag))
    if not k > 0:
        return None, "", friction, (f"not identifiable: it sags against the model's "
                                    "gravity torque")
    return k, "gravity", friction, (f"sag {np.abs(sag).max():.4f} rad under "
                                    f"{np.abs(tau).max():.3g} N m")


def _quantum(x: np.ndarray) -> float:
    """The smallest step between distinct values of ``x`` (rad): an encoder's
    resolution; tiny for a simulation."""
    steps = np.diff(np.unique(np.round(x, 12)))
    return float(steps.min()) if steps.size else 0.0


def inertia_fit(runs: list[Run], j: int, arm: ArmModel, rate_hz: float, *,
                slow: float = 0.0) -> tuple[float | None, str]:
    """Joint j's stiffness from the motions of ``runs`` (its slow levels): least squares
    of ``M q'' + c`` (the model, at the measured states) on ``[e, e', -sign(q'), 1]``;
    (k N m/rad or None, note with the fit's R^2)."""
    dt = 1.0 / rate_hz
    ys, xs = [], []
    for run in runs:
        if len(run.t) < 32:
            continue
        q = run.measured
        qd = np.column_stack([savgol(q[:, i], dt, 1) for i in range(q.shape[1])])
        qdd = np.column_stack([savgol(q[:, i], dt, 2) for i in range(q.shape[1])])
        # the setpoint is held for a tick and changes at the sample: a filter symmetric
        # about the sample sees the mean of the setpoints on either side (and of the
        # velocity feed-forward sent with them), not the one held before it
        mid = (run.held[:, j] + run.commanded[:, j]) / 2.0
        e = savgol(mid - q[:, j], dt, 0)
        vh = savgol(mid, dt, 1)
        q0 = np.column_stack([savgol(q[:, i], dt, 0) for i in range(q.shape[1])])
        ok = (np.isfinite(qd).all(axis=1) & np.isfinite(qdd).all(axis=1) & np.isfinite(e)
              & np.isfinite(vh))
        if ok.sum() < 16:
            continue
        tau = arm.rigid_torque(q0[ok], qd[ok], qdd[ok])[:, j]
        speed = qd[ok, j]
        keep = np.abs(speed) >= slow * np.abs(speed).max()
        ys.append(tau[keep])
        xs.append(np.column_stack([e[ok], vh[ok], speed, -np.sign(speed),
                                   np.ones(ok.sum())])[keep])
    if not ys:
        return None, "not identifiable: no motion to fit"
    y, X = np.concatenate(ys), np.vstack(xs)
    coef, *_ = np.linalg.lstsq(X, y, rcond=None)
    fit = X @ coef
    r2 = 1.0 - float(np.sum((y - fit) ** 2) / max(np.sum((y - y.mean()) ** 2), 1e-300))
    k = float(coef[0])
    # the slope's standard error, relative
    sigma2 = float(np.sum((y - fit) ** 2)) / max(1, len(y) - X.shape[1])
    cov = np.linalg.pinv(X.T @ X)
    rel = math.sqrt(max(sigma2 * cov[0, 0], 0.0)) / abs(k) if k else math.inf
    if not (k > 0 and r2 >= MIN_R2 and rel <= MAX_RELATIVE_SE):
        return None, (f"not identifiable: the error does not follow the model's inertia "
                      f"torque (R^2 {r2:.2f}, slope {k:.3g} +- {rel:.0%} N m/rad)")
    return k, f"R^2 {r2:.3f}, +-{rel:.1%} over {len(y)} ticks"


def lag_of(run: Run, j: int) -> dict:
    """Joint j's figures in one level run: the commanded peak velocity and acceleration,
    the lag at the peak velocity (the error, beyond the one at rest at the same pose, over
    the ticks within 5 % of that peak: rad and ms) and the worst |error| of any joint
    (rad) and of j."""
    traj = run.test.trajectory
    v = traj(run.t, derivative=1)[:, j]
    a = traj(run.t, derivative=2)[:, j]
    err = run.held[:, j] - run.measured[:, j]
    peak = float(np.abs(v).max()) if v.size else 0.0
    near = np.abs(v) >= 0.95 * peak if peak > 0 else np.zeros(v.size, bool)
    lag = float(np.median(np.abs(err[near] - np.median(err[np.abs(v) < 1e-9])
                                 if (np.abs(v) < 1e-9).any() else err[near]))) \
        if near.any() else math.nan
    return {"level": run.test.level, "velocity": peak,
            "acceleration": float(np.abs(a).max()) if a.size else 0.0,
            "lag_rad": lag, "lag_ms": lag / peak * 1e3 if peak > 0 else math.nan,
            "max_error": float(run.error[:, j].max()) if run.t.size else math.nan,
            "max_error_any": float(run.error.max()) if run.t.size else math.nan,
            "tracked": run.tracked, "fault": run.result.fault}


def _round_up(x: float, digits: int = 2) -> float:
    """``x`` rounded up to ``digits`` significant figures (as the decimal it reads)."""
    if not x > 0:
        return x
    e = math.floor(math.log10(x)) - digits + 1
    return float(f"{math.ceil(x / 10 ** e - 1e-9) * 10 ** e:.{digits}g}")


def recommend(robot: Robot, j: int, res: JointResult, sag_range: float | None,
              sag_pose: float, path_tolerance: float | None = None, *,
              feedforward: bool = False, goal_error: float | None = None) -> dict:
    """Joint j's recommended limits and tolerances from its results.

    The path tolerance a level needs is PATH_MARGIN x its worst error plus what the sag
    adds over the rest of the joint's range (the model's largest gravity torque over
    the range / the stiffness, less the sag at the test pose).  The limits are the
    largest level tracked whose need fits the joint's path tolerance (``path_tolerance``,
    default the robot's), times its limits, the tolerance kept; when none fits, the
    largest level tracked and the tolerance it needs.  The goal tolerance: GOAL_MARGIN x
    the worst static error over the range (largest sag plus the friction band), or the
    robot's where that is looser.  Tolerances at least MIN_TOLERANCE, at most 10.

    ``feedforward``: the levels ran with the backend's feed-forward, which holds gravity
    itself: the sag adds nothing over the range, and the static error is the one
    measured at the end of those motions (``goal_error``, rad) with the friction band."""
    joint = robot.joints[j]
    tol = joint.path_tolerance if path_tolerance is None else float(path_tolerance)
    extra = 0.0 if feedforward else max(0.0, (sag_range or 0.0) - abs(sag_pose))
    need = {x["level"]: PATH_MARGIN * x["max_error"] + extra for x in res.levels
            if x["tracked"] and math.isfinite(x["max_error"])}
    tracked = [lv for lv in need if res.tracked_level is not None
               and lv <= res.tracked_level]
    high = TOLERANCE_RANGE[1]
    out: dict = {}
    if tracked:
        fits = [lv for lv in tracked if need[lv] <= tol]
        level = max(fits) if fits else max(tracked)
        out["max_velocity"] = round_down_figures(level * joint.max_velocity)
        out["max_acceleration"] = round_down_figures(level * joint.max_acceleration)
        out["path_tolerance"] = (tol if fits else
                                 min(high, max(MIN_TOLERANCE, _round_up(need[level]))))
        out["level"] = level
    static = ((goal_error or 0.0) if feedforward else max(sag_range or 0.0, abs(sag_pose))) \
        + (res.friction_band or 0.0)
    if math.isfinite(static):
        out["goal_tolerance"] = max(joint.goal_tolerance, min(high, max(
            MIN_TOLERANCE, _round_up(GOAL_MARGIN * static))))
    return out


def apply_torque_rule(robot: Robot, model, results: list[JointResult], which) -> None:
    """The torque rule (:mod:`trajgen.torque_rule`) at the robot's limits, into each
    measured joint's ``torque``; the recommended max_velocity and max_acceleration are
    the rule's where they are lower (the tracking levels only test about one pose: the
    rule bounds the whole range).  ``model``: the robot's
    :class:`~trajgen.torque_rule.TorqueModel`."""
    at = model.budget(robot.max_velocity, robot.max_acceleration)
    allowed = model.recommend(robot.max_velocity, robot.max_acceleration)
    v, a = round_down(allowed)
    keep = at.ok                       # a joint that keeps the rule keeps its limits
    v = np.where(keep, robot.max_velocity, v)
    a = np.where(keep, robot.max_acceleration, a)
    for j in which:
        res = results[j]
        res.torque = {"damping": float(at.damping[j]), "friction": float(at.friction[j]),
                      "gravity": float(at.gravity[j]), "inertia": float(at.inertia[j]),
                      "coupling": float(at.coupling[j]), "need": float(at.need[j]),
                      "limit": float(at.limit[j]), "share": float(at.share[j]),
                      "max_velocity": float(v[j]), "max_acceleration": float(a[j])}
        rec = res.recommended
        for key, value in (("max_velocity", v[j]), ("max_acceleration", a[j])):
            rec[key] = float(min(rec.get(key, math.inf), value))


def apply_range_rule(robot: Robot, model: RangeModel, results: list[JointResult], which,
                     backend: Backend) -> None:
    """The range rule (:mod:`trajgen.range_rule`) at the robot's limits, into each
    measured joint's ``range``, against the servo range of the backend measured on (a
    servo chain's Min/Max Position Limit, else MuJoCo's ctrlrange); the recommended
    lower and upper are the limits it allows (never outside them).  On a chain, a joint
    inset whose servo gives no ``range`` (so its Min/Max Position Limit is its joint
    range, and would move in with it) gets ``servo_range``: the range it has now."""
    bus = callable(getattr(backend, "servo_range", None))
    budget = model.dynamixel(*backend.servo_range()) if bus else model.mujoco()
    lo, hi = budget.allowed()
    for j in which:
        res = results[j]
        res.range = {"lower": float(budget.lower[j]), "upper": float(budget.upper[j]),
                     "servo_lower": float(budget.servo_lower[j]),
                     "servo_upper": float(budget.servo_upper[j]),
                     "range_name": budget.range_name,
                     "margin_lower": float(budget.margin_lower[j]),
                     "margin_upper": float(budget.margin_upper[j]),
                     "allowed_lower": float(lo[j]), "allowed_upper": float(hi[j])}
        res.recommended["lower"], res.recommended["upper"] = float(lo[j]), float(hi[j])
        servo = robot.joints[j].servo
        if (bus and servo is not None and servo.mode == "position" and servo.range is None
                and not budget.ok[j]):
            res.recommended["servo_range"] = [float(robot.lower[j]), float(robot.upper[j])]


def check_pose(robot: Robot, pose: np.ndarray) -> np.ndarray:
    """``pose`` as (J,) rad inside the robot's limits, else an InputError at --pose."""
    pose = np.asarray(pose, dtype=float)
    if pose.shape != (robot.n_joints,) or not np.isfinite(pose).all():
        raise InputError("not a pose of the robot", key="--pose", value=pose.tolist(),
                         expected=f"{robot.n_joints} finite numbers of rad")
    outside = np.flatnonzero((pose < robot.lower) | (pose > robot.upper))
    if outside.size:
        i = int(outside[0])
        raise InputError(f"joint {robot.joint_names[i]!r} of the pose is outside its limits",
                         key="--pose", value=float(pose[i]),
                         expected=f"within [{robot.lower[i]:g}, {robot.upper[i]:g}] rad")
    return pose


def identify(backend: Backend, robot: Robot, *, pose=None, envelope: Envelope = Envelope(),
             arm: ArmModel | None = None, announce: Callable[[str], None] | None = None,
             joints=None, path_tolerance=None, goal_tolerance=None,
             goal_time: float | None = None) -> Identification:
    """Run the test motions on the open ``backend`` and measure every joint (or the
    indices ``joints``); see the module docstring.  ``pose`` (J,) rad, default the MJCF's
    initial keyframe; ``arm`` the robot's :class:`ArmModel` (default: read here);
    path_tolerance, goal_tolerance, goal_time: the streamer's, default the robot's.  A
    signal stops the test under way (the backend's stop policy, as in any run) and the
    measurement ends there (``stopped="signal"``)."""
    start = time.perf_counter()
    arm = ArmModel(robot) if arm is None else arm
    pose = check_pose(robot, arm.initial_pose() if pose is None else pose)
    amp = amplitudes(robot, envelope.fraction)
    which = range(robot.n_joints) if joints is None else list(joints)
    say = announce or (lambda message: None)
    model_k = arm.stiffness()
    results = [JointResult(n, model_stiffness=float(model_k[i]) if model_k[i] > 0 else None)
               for i, n in enumerate(robot.joint_names)]
    runs: list[Run] = []
    stopped, signum = "done", None
    feeds = getattr(backend, "feedforward", None) is not None
    rule = TorqueModel(robot, arm)
    keeps = rule.budget(robot.max_velocity, robot.max_acceleration).ok
    fit_level = {j: 1.0 if keeps[j] else FIT_LEVEL for j in which}
    planned = {j: trials(robot, pose, j, envelope, feedforward=feeds,
                         fit_level=fit_level[j]) for j in which}
    # With feed-forward every joint's levels come first, from the pose the backend holds
    # with it, then the motions without it: the offset is dropped once, not slewed back
    # at the start of each joint's levels (which would show as lag)
    order = ([t for j in which for t in planned[j] if t.feedforward]
             + [t for j in which for t in planned[j] if not t.feedforward])
    if feeds:
        # first the pose held LIFT_S with the feed-forward, not measured: an arm held
        # without it (sagged, as after an earlier identify) is lifted onto the plan
        # before the first level, whose lag would show the lift
        hold = PiecewiseCubic.from_hermite([0.0, LIFT_S], np.vstack([pose, pose]),
                                           np.zeros((2, robot.n_joints)),
                                           joint_names=robot.joint_names)
        order.insert(0, Trial(which[0], "lift", 0.0, hold, feedforward=True))
    mine: dict[int, list[Run]] = {j: [] for j in which}
    ended: set[int] = set()              # joints whose level series has ended
    for test in order:
        j = test.joint
        if test.kind == "level" and j in ended:
            continue
        report = check_trajectory(test.trajectory, robot.lower, robot.upper,
                                  robot.max_velocity, robot.max_acceleration,
                                  max_jerk=robot.max_jerk,
                                  max_acceleration_jump=robot.max_acceleration_jump)
        streamer = Streamer(backend, robot, start_tolerance=0.02,
                            path_tolerance=path_tolerance,
                            goal_tolerance=goal_tolerance, goal_time=goal_time)
        if not test.feedforward and getattr(streamer, "feedforward", None) is not None:
            streamer.feedforward = None         # the servo alone: its stiffness
        try:
            result = streamer.run(test.trajectory, report)
        except InputError as exc:
            if not test.feedforward:
                raise
            # the feed-forward refuses a motion whose torque is beyond the servo's
            # before anything moves: that level is not one the arm can follow
            result = StreamResult("fault", f"{REFUSED}: {exc}", StreamStats(),
                                  TickLog(0, robot.joint_names, backend.rate_hz), None)
        run = Run.of(test, result)
        runs.append(run)
        mine[j].append(run)
        say(f"{robot.joint_names[j]} {test.name}: "
            + ("tracked" if run.tracked else f"{result.stopped}: {result.fault}")
            + (f", worst error {run.error[:, j].max():.4f} rad" if run.t.size else ""))
        if test.kind == "lift":
            runs.pop()
            mine[j].pop()
        if result.stopped == "signal":
            stopped, signum = "signal", result.signal
            break
        if test.kind == "level" and not run.tracked:
            ended.add(j)                  # the next level asks more: the series ends here
    for j in which:
        res = results[j]
        static = [r for r in mine[j] if r.test.kind == "static"]
        levels = [r for r in mine[j] if r.test.kind == "level"]
        res.levels = [lag_of(r, j) for r in levels]
        res.tracked_level = None
        for r in levels:                  # the levels tracked in a row from the first
            if not r.tracked:
                break
            res.tracked_level = r.test.level
        if static and static[0].tracked:
            k, method, band, note = gravity_fit(static[0], j, arm, res.model_stiffness)
            res.friction_band = band if math.isfinite(band) else None
            if method == "inertia":
                pool = [r for r in mine[j] if r.test.kind == "fit"] if feeds else levels
                slow = [r for r in pool if r.test.level <= fit_level[j] and r.tracked]
                k, fit_note = inertia_fit(slow or pool[:1], j, arm, backend.rate_hz,
                                          slow=SLOW_FRACTION)
                note = f"{note}; {fit_note}"
                method = "inertia" if k is not None else None
            res.stiffness, res.method, res.note = k, (method or None), note
        elif static:
            res.note = f"the static test did not finish: {static[0].result.fault}"
    # recommendations, with the sag over each joint's whole range from the model
    largest = arm.largest_gravity(robot)
    at_pose = arm.gravity(pose)[0]
    for j in which:
        res = results[j]
        k = res.stiffness
        sag_range = largest[j] / k if k else None
        sag_pose = at_pose[j] / k if k else 0.0
        if not res.levels:
            continue
        tol = None if path_tolerance is None else np.broadcast_to(
            np.asarray(path_tolerance, dtype=float), (robot.n_joints,))[j]
        ends = [float(r.result.goal_error[j]) for r in runs if r.test.joint == j
                and r.test.kind == "level" and r.result.goal_error is not None]
        res.recommended = recommend(robot, j, res, sag_range, sag_pose, tol,
                                    feedforward=feeds, goal_error=max(ends, default=None))
    apply_torque_rule(robot, rule, results, which)
    apply_range_rule(robot, RangeModel(robot, arm, rule), results, which, backend)
    motion_s = float(sum(r.t[-1] if r.t.size else 0.0 for r in runs))
    return Identification(results, pose, amp, envelope, runs, motion_s,
                          time.perf_counter() - start, stopped, signum, feeds)
