"""Timing of untimed waypoints under joint velocity and acceleration limits.

:func:`plan_times` gives untimed waypoints (K, J) the shortest knot times it can find such
that every joint stays within ``max_velocity`` (rad/s) and ``max_acceleration`` (rad/s^2)
everywhere, starting and ending at rest.  Every result is proven by the exact checker's
closed-form peaks, never by sampling.  (Retiming a timed trajectory that breaks its
limits is :mod:`trajgen.retiming`.)

Both rest on the scaling law of a cubic segment: stretching its duration by s with its
tangents fixed per unit of normalised time divides its velocities by s and its
accelerations by s^2, so a segment whose normalised peaks are Vn (rad) and An (rad) needs
exactly ``h = max(Vn / vmax, sqrt(An / amax))``.

A *hold* is a waypoint repeated exactly (every joint): the arm stops there for ``hold``
seconds and the motion on either side starts and ends at rest.

Arguments come in through the door of :mod:`trajgen.kernels`; a plan longer than
:data:`trajgen.bounds.MAX_DURATION_S` is refused before it is computed.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

import trajgen.jerk_timing as jerk_timing
import trajgen.scurve as scurve
from trajgen.bounds import MAX_DURATION_S
from trajgen.check import check_trajectory, clean_from_rest, limit_stretch
from trajgen.errors import InputError
from trajgen.validate import choice, describe, flag, names, real_array, real_number
from trajgen.piecewise import PiecewiseCubic, as_trajectory
from trajgen.splines import catmull_rom_tangents

PLAN_KINDS = ("catmull_rom", "hermite")
#: Default stop at a repeated waypoint, seconds.
DEFAULT_HOLD = 0.5
#: Fixed-point iterations of the Catmull-Rom duration map before the closing stretch.
_CR_ITERATIONS = 100
_CR_TOL = 1e-9
#: Shortest moving segment, s (a move of a few ulps would otherwise take no time).
_MIN_STEP = 1e-6


# ---------------------------------------------------------------------------- input
def per_joint_limit(value: ArrayLike, n_joints: int, key: str, unit: str) -> np.ndarray:
    """A positive, finite limit per joint (J,) from a scalar or (J,); else InputError
    naming ``key`` (and the joint's index) and the ``unit``."""
    a = real_array(value, key, finite=False)
    if a.ndim == 0:
        a = np.full(n_joints, float(a))
    if a.shape != (n_joints,):
        raise InputError("must be a scalar or one value per joint", key=key,
                         value=np.shape(value), expected=f"shape ({n_joints},)")
    if np.count_nonzero((a > 0) & (a < np.inf)) < a.size:    # NaN fails both
        j = int(np.flatnonzero(~np.isfinite(a) | (a <= 0))[0])
        raise InputError("limits must be positive and finite", key=f"{key}[{j}]",
                         value=float(a[j]), expected=f"a finite number > 0 ({unit})")
    return a


def _waypoints(positions) -> np.ndarray:
    """(K, J) real finite waypoints, K >= 2, J >= 1, whose steps are finite too."""
    p = real_array(positions, "positions")
    if p.ndim == 1:
        p = p[:, None]
    if p.ndim != 2 or p.shape[1] < 1:
        raise InputError("must be a (K, J) array", key="positions", value=p.shape,
                         expected="shape (K, J), J >= 1")
    if p.shape[0] < 2:
        raise InputError("needs at least two waypoints", key="positions",
                         value=p.shape[0], expected=">= 2 waypoints")
    with np.errstate(over="ignore", invalid="ignore"):
        steps = np.isfinite(p[1:] - p[:-1])
    if np.count_nonzero(steps) < steps.size:
        k, j = map(int, np.argwhere(~steps)[0])
        raise InputError("waypoints too far apart: the step overflows",
                         key=f"positions[{k + 1}][{j}]", value=float(p[k + 1, j]),
                         expected=f"a finite distance from {float(p[k, j])!r}")
    return p


def _check_inside(p, lower, upper, names):
    J = p.shape[1]
    for bound, side in ((lower, "lower"), (upper, "upper")):
        if bound is None:
            continue
        b = real_array(bound, side)
        b = np.full(J, float(b)) if b.ndim == 0 else b
        if b.shape != (J,):
            raise InputError("must be a scalar or one number per joint", key=side,
                             value=np.shape(bound), expected=f"shape ({J},)")
        out = p < b if side == "lower" else p > b
        if np.count_nonzero(out):
            k, j = map(int, np.argwhere(out)[0])
            name = names[j] if names else str(j)
            bound_text = f">= {b[j]}" if side == "lower" else f"<= {b[j]}"
            raise InputError(f"waypoint outside the joint limits of {name}",
                             key=f"positions[{k}][{j}]", value=float(p[k, j]),
                             expected=f"{bound_text} ({side} limit)")


def _check_length(p, v_lim, a_lim, holds, hold, jerk_times=None) -> None:
    """Refuse a plan longer than MAX_DURATION_S before computing it, from the
    rest-to-rest duration of each move (a plan's own scale; the jerk-limited one too
    where its times (S, J) at these limits are given): a longer one is no motion to
    stream, and its arithmetic could leave float64."""
    with np.errstate(all="ignore"):
        d = (p[1:] - p[:-1])[~holds]
        moves = _rest_to_rest(d, v_lim, a_lim)
        if jerk_times is not None and d.size:
            moves = np.maximum(moves, jerk_times[~holds].max(axis=-1))
        total = float(moves.sum()) + hold * int(np.count_nonzero(holds))
    if not total <= MAX_DURATION_S:
        raise InputError(f"the motion would take about {total:.3g} s", key="positions",
                         value=f"{p.shape[0]} waypoints",
                         expected=f"a plan of at most {MAX_DURATION_S:g} s (one day): "
                                  "higher limits, a higher speed or closer waypoints")


def _hold_segments(p) -> np.ndarray:
    """(S,) True where a waypoint repeats the previous one exactly in every joint."""
    return (p[1:] == p[:-1]).all(axis=1)


# ---------------------------------------------------------------------------- results
@dataclass(frozen=True)
class TimingPlan:
    """What :func:`plan` chose: waypoint ``times`` (K,) s, waypoint ``velocities``
    (K, J) rad/s, and the ``trajectory`` (for ``hermite`` its knots include the switch
    times between waypoints; with a jerk limit its kind is "jerk_limited")."""

    times: np.ndarray
    velocities: np.ndarray
    trajectory: PiecewiseCubic

    @property
    def duration(self) -> float:
        return self.trajectory.duration


def plan_times(positions: ArrayLike, max_velocity: ArrayLike, max_acceleration: ArrayLike,
               kind: str = "catmull_rom", speed: float = 1.0, *,
               lower: ArrayLike | None = None, upper: ArrayLike | None = None,
               hold: float = DEFAULT_HOLD, still_holds: bool = False,
               joint_names: Sequence[str] | None = None,
               max_jerk: ArrayLike | None = None) -> PiecewiseCubic:
    """Time untimed waypoints as fast as the joint limits allow; see :func:`plan`."""
    return plan(positions, max_velocity, max_acceleration, kind, speed, lower=lower,
                upper=upper, hold=hold, still_holds=still_holds,
                joint_names=joint_names, max_jerk=max_jerk).trajectory


def plan(positions: ArrayLike, max_velocity: ArrayLike, max_acceleration: ArrayLike,
         kind: str = "catmull_rom", speed: float = 1.0, *, lower: ArrayLike | None = None,
         upper: ArrayLike | None = None, hold: float = DEFAULT_HOLD,
         still_holds: bool = False,
         joint_names: Sequence[str] | None = None,
         max_jerk: ArrayLike | None = None) -> TimingPlan:
    """Shortest timing of waypoints under velocity and acceleration limits (and jerk
    limits: ``max_jerk``, with kind = "hermite").

    positions: (K, J) waypoints, rad (K >= 2).  max_velocity (rad/s), max_acceleration
    (rad/s^2): scalar or (J,), positive.  speed in (0, 1]: the full-speed plan
    stretched by 1 / speed, coefficient by coefficient (:func:`stretch`: times by
    1 / speed, velocities by speed, accelerations by speed^2; the durations agree with
    the full-speed ones times 1 / speed to rounding, 1e-12).
    lower, upper: joint limits, scalar or (J,); every waypoint must lie inside them.
    hold: seconds spent at a waypoint that repeats the previous one (a stop).
    still_holds (Catmull-Rom): a joint that keeps its value from one waypoint to the
    next has zero tangents at both, as :func:`trajgen.splines.catmull_rom_tangents`
    does (the Hermite planner keeps such a joint still anyway).
    The motion starts and ends at rest and, in exact arithmetic (proven by
    check_overshoot afterwards), breaks no velocity or acceleration limit.

    kind = "catmull_rom": the clamped Catmull-Rom tangent rule through the waypoints;
    only the per-segment durations h are chosen.  Each segment's tangents, per unit of
    normalised time, depend on the ratios h_{i-1} : h_i : h_{i+1} only, so its least
    feasible duration G_i(h) (the scaling law) is a function of the ratios.  The planner
    runs the Jacobi iteration h <- G(h) from the rest-to-rest durations (damped,
    h <- h^(1-w) G(h)^w with w down to 0.3, once the change stops shrinking, since the
    plain iteration can oscillate when joint limits differ widely) until the largest
    relative change is below 1e-9 or 100 rounds have passed.  Any iterate h becomes a
    plan by multiplying the durations of each run between holds by max(G_i / h_i): a
    uniform stretch leaves the ratios, hence G, unchanged, so this one step makes every
    segment feasible exactly and the tightest one tight, whether or not the iteration
    had converged; the planner closes the iterate whose plan is shortest (on evenly
    spaced collinear waypoints the map has no attracting fixed point: a segment between
    two of its own length needs almost no time, and the iterates wander).  The curve
    keeps the Catmull-Rom shape, so it can leave a keyframe bracket; check_overshoot
    reports that.

    kind = "hermite": each joint follows, between waypoints, the time-optimal
    accelerate / cruise / decelerate profile of the double integrator (acceleration
    +-amax or 0, velocity within vmax), synchronised so that all joints reach the next
    waypoint together; the switch times become extra knots.  Every piece is a quadratic,
    i.e. the Hermite cubic of its end positions and velocities; the velocity is
    continuous, the acceleration jumps at switches.  A segment lasts as long as its
    slowest joint needs.  The waypoint speed of a joint is zero where it turns (or at a
    hold) and vmax elsewhere at first; a joint that cannot then meet its segment's
    shared duration moving one way falls back, at both ends of that segment, to safe
    speeds (w_k^2 + w_k+1^2 <= 2 amax d_k, which every duration at or above the
    segment's least time can meet; a knot already at its safe speed stays there while
    the other knot of a failing segment is still at vmax), so the loop ends within
    2 K J rounds.  Each joint moves monotonically between waypoints, so it never leaves
    a keyframe bracket or the joint limits.

    max_jerk (rad/s^3, scalar or (J,), positive and finite; kind = "hermite" only):
    :func:`trajgen.jerk_timing.plan_through`: a joint that turns at a waypoint passes it
    at zero velocity with up to max_acceleration pointing back into both segments, one
    that keeps its direction passes it moving (at zero acceleration, or speeding up into /
    braking out of the segment beside it whose time it sets), and each segment is
    Ruckig's time-synchronised jerk-limited move between those states (states scaled
    down where a joint would not move one way); the acceleration is continuous
    everywhere, |jerk| <= max_jerk, and each joint moves monotonically between waypoints.
    Proven by the exact checker: limits, jerk, no velocity or acceleration jump, and the
    waypoint brackets exactly (:func:`within_brackets`).  Where that proof fails (float64
    at limits of wildly different scale), the zero-acceleration planner runs instead:
    the Hermite planner above with S-curve profiles of :mod:`trajgen.scurve` (every
    waypoint at zero acceleration, each speed change a pulse ramping at +-max_jerk,
    safe speeds w0 t(w0) + w1 t(w1) <= d_k, t the pulse time).  The trajectory's kind is
    "jerk_limited"; the speed factor scales jerks by speed^3.
    """
    p = _waypoints(positions)
    K, J = p.shape
    kind = choice(kind, "kind", PLAN_KINDS)
    vmax = per_joint_limit(max_velocity, J, "max_velocity", "rad/s")
    amax = per_joint_limit(max_acceleration, J, "max_acceleration", "rad/s^2")
    speed = real_number(speed, "speed", low=0.0, high=1.0, open_low=True,
                        expected="a speed factor in (0, 1]")
    hold = real_number(hold, "hold", low=0.0, high=MAX_DURATION_S, open_low=True,
                       expected=f"seconds in (0, {MAX_DURATION_S:g}]")
    still_holds = flag(still_holds, "still_holds")
    joint_names = names(joint_names, J)
    jmax = None
    if max_jerk is not None:
        jmax = per_joint_limit(max_jerk, J, "max_jerk", "rad/s^3")
        if kind != "hermite":
            raise InputError("a jerk limit needs the planner that chooses its own "
                             "waypoint velocities", key="max_jerk", value=describe(max_jerk),
                             expected="kind = 'hermite', the planner that chooses its own "
                                      f"waypoint velocities (not {kind!r})")
    _check_inside(p, lower, upper, joint_names)
    # The limits the result keeps: speed * vmax, speed^2 * amax (and speed^3 * jmax).
    if speed == 1.0:                             # the same numbers
        v_lim, a_lim, j_lim = vmax, amax, jmax
    else:
        with np.errstate(under="ignore"):
            v_lim, a_lim = vmax * speed, amax * speed * speed
            j_lim = None if jmax is None else jmax * speed ** 3
    holds = _hold_segments(p)
    # jerk-limited rest-to-rest times (S, J) at full speed: the length check's (at the
    # speed's limits they are these / speed, the scaling law) and the planner's
    rest = None
    if jmax is not None:
        with np.errstate(all="ignore"):
            rest = scurve.rest_to_rest_time(p[1:] - p[:-1], vmax, amax, jmax)
    _check_length(p, v_lim, a_lim, holds, hold, None if rest is None else rest / speed)
    # The plan is made at full speed and stretched by 1 / speed, coefficient by
    # coefficient: planning at the slower limits is the same in exact arithmetic, but not
    # in float64 (the planners' floors, _MIN_STEP and the knot merges, are absolute, and
    # the Catmull-Rom iteration's rounding differs), and gave 0.7x to 1.8x of the stretch.
    # A hold keeps its seconds: it is stretched back to them below.
    hold_full = float(hold) * speed
    # Limits of wildly different scale (1e308 rad/s against 1 rad/s^2) can take the
    # planners' squares past float64: that shows as a plan that is not a trajectory.
    def planned(planner, *args):
        try:
            with np.errstate(all="ignore"):
                out = planner(p, vmax, amax, *args)
        except InputError:
            raise InputError("limits too far apart in scale to plan in float64",
                             key="max_velocity", value=describe(max_velocity),
                             expected="velocity and acceleration limits of physical size "
                                      f"against {describe(max_acceleration)}") from None
        return out if out is None else _at_speed(*out, speed, v_lim, a_lim, j_lim)

    if kind == "catmull_rom":
        out = planned(_plan_catmull_rom, holds, hold_full, still_holds, joint_names)
    elif jmax is None:
        out = planned(_plan_hermite, holds, hold_full, joint_names)
    else:
        # Through the waypoints at non-zero acceleration where a joint turns, where that
        # plan is proven continuous and within the waypoint brackets; else every waypoint
        # at zero acceleration, as before.
        out = _plan_jerk_through(p, vmax, amax, jmax, holds, hold_full, joint_names, rest)
        if out is not None:
            out = _proven_through(*out, p, speed, v_lim, a_lim, j_lim)
        if out is None:
            out = planned(_plan_jerk_limited, jmax, holds, hold_full, joint_names)
            _prove_continuous(out[2], max_velocity, max_acceleration, max_jerk)
            if not within_brackets(out[2], out[0], p):
                raise RuntimeError("timing: a jerk-limited plan leaves a waypoint "
                                   "bracket; please report")  # pragma: no cover
    return TimingPlan(*out)


def _plan_jerk_through(p, vmax, amax, jmax, holds, hold, names, rest):
    """:func:`trajgen.jerk_timing.plan_through`, or None where it finds no plan (or
    float64 cannot make one)."""
    try:
        return jerk_timing.plan_through(p, vmax, amax, jmax, holds, hold, _MIN_STEP,
                                        names, rest)
    except InputError:
        return None


def _proven_through(times, vel, traj, p, speed, v_lim, a_lim, j_lim):
    """The plan through waypoints p at ``speed``, proven by the exact checker within the
    limits (J,), continuous in velocity and acceleration and inside every waypoint
    bracket; None where it is not (float64 could not keep it so)."""
    try:
        if speed != 1.0:
            f = 1.0 / speed
            times, vel, traj = times * f, vel / f, stretch(traj, f)
        # one exact check: limits, continuity, and each piece within its own ends (at
        # full speed the limits are plan()'s validated arrays: the checker's comparisons
        # without its report, which is built only where they find something)
        clean = speed == 1.0 and clean_from_rest(traj, v_lim, a_lim, j_lim)
        report = None if clean else check_trajectory(traj, None, None, v_lim, a_lim,
                                                     from_rest=True, max_jerk=j_lim,
                                                     max_acceleration_jump=0.0)
        if report is not None and not report.ok:
            if (report.count("velocity_jump") or report.count("acceleration_jump")
                    or report.count("bracket")):
                return None
            if report.hard:                      # a rounding stretch: follow it exactly
                times, vel, traj = _at_speed(times, vel, traj, 1.0, v_lim, a_lim, j_lim)
                if _discontinuity(traj) is not None or not within_brackets(traj, times,
                                                                           p):
                    return None
    except InputError:
        return None
    return (times, vel, traj) if _knots_within(traj, times, p, 1e-9) else None


def _at_speed(times, vel, traj, speed, v_lim, a_lim, j_lim):
    """A full-speed plan stretched by 1 / speed, then proven within the limits (a
    rounding stretch where the exact checker asks for one)."""
    if speed != 1.0:
        f = 1.0 / speed
        times, vel, traj = times * f, vel / f, stretch(traj, f)
    proven = prove_within_limits(traj, v_lim, a_lim, j_lim)
    if proven is not traj:                       # a rounding stretch: follow it exactly
        f = proven.duration / traj.duration
        times, vel, traj = times * f, vel / f, proven
    return times, vel, traj


def _discontinuity(traj: PiecewiseCubic):
    """The first velocity or acceleration jump the exact checker finds (None: C2)."""
    report = check_trajectory(traj, brackets=False, from_rest=True,
                              max_acceleration_jump=0.0)
    return report.hard[0] if report.hard else None


def within_brackets(traj: PiecewiseCubic, times: np.ndarray, positions: np.ndarray,
                    tolerance: float = 1e-9) -> bool:
    """Exactly: every piece of ``traj`` between waypoint times (K,) s stays within its
    waypoints' bracket [min(p_k, p_k+1), max(p_k, p_k+1)] (positions (K, J) rad) to
    ``tolerance`` rad (a trajectory whose knots include switch times between the
    waypoints, as the jerk-limited plans' do): each piece within the range of its own two
    ends (its closed-form extrema, as the checker's "bracket" rows find them), and every
    knot's value within its waypoints' bracket."""
    _, crit = traj.critical_points(0)                              # (2, N, J)
    start, end = traj.planes(0)[0], traj.segment_ends(0)
    slack = tolerance * (1.0 + np.maximum(np.abs(start), np.abs(end)))
    hi = np.maximum(crit[0], crit[1]) <= np.maximum(start, end) + slack
    lo = np.minimum(crit[0], crit[1]) >= np.minimum(start, end) - slack
    return bool(hi.all() and lo.all()) and _knots_within(traj, times, positions, tolerance)


def _knots_within(traj, times, positions, tolerance) -> bool:
    """Every knot value of traj (N + 1, J) within the bracket of the waypoint segment
    (times (K,), positions (K, J)) it lies in, to tolerance (relative to 1 + |p|): with
    each piece within the range of its ends, the whole curve is within the brackets (a
    piece's end is the next one's start, to its rounding, which the slack covers)."""
    seg = np.searchsorted(times, traj.times, side="right") - 1
    np.minimum(np.maximum(seg, 0, out=seg), len(times) - 2, out=seg)   # np.clip's values
    p0, p1 = positions[seg], positions[seg + 1]
    slack = tolerance * (1.0 + np.maximum(np.abs(p0), np.abs(p1)))
    x = traj.positions
    inside = (x >= np.minimum(p0, p1) - slack) & (x <= np.maximum(p0, p1) + slack)
    return np.count_nonzero(inside) == inside.size


def _prove_continuous(traj: PiecewiseCubic, max_velocity, max_acceleration,
                      max_jerk) -> None:
    """A jerk-limited plan is continuous in velocity and acceleration, by the exact
    checker; at limits of wildly different scale (pulses of nanoseconds at knot times of
    hours) float64 cannot keep it so, and that is bad input, not a plan."""
    v = _discontinuity(traj)
    if v is not None:
        size = abs(v.value - v.bound) if v.kind == "velocity_jump" else v.value
        raise InputError(f"limits too far apart in scale to plan continuously in float64 "
                         f"({v.kind} {size:.3g} at t = {v.time:.6g} s)", key="max_jerk",
                         value=describe(max_jerk),
                         expected="jerk, acceleration and velocity limits of physical size "
                                  f"against each other (max_acceleration "
                                  f"{describe(max_acceleration)}, max_velocity "
                                  f"{describe(max_velocity)})")


def prove_within_limits(traj: PiecewiseCubic, vmax: np.ndarray, amax: np.ndarray,
                        jmax: np.ndarray | None = None) -> PiecewiseCubic:
    """traj, or traj stretched uniformly by the exact factor until the exact checker's
    peaks (:func:`trajgen.check.limit_stretch`: what it would report as velocity,
    acceleration or jerk violations, without building the report) break no limit (J,;
    jmax None: jerk not limited, inf: that joint not limited): the rounding of a plan
    or a retiming, a few rounds at most."""
    traj = as_trajectory(traj)
    vmax = per_joint_limit(vmax, traj.n_joints, "vmax", "rad/s")
    amax = per_joint_limit(amax, traj.n_joints, "amax", "rad/s^2")
    for round_ in range(4):
        ratio = limit_stretch(traj, vmax, amax, jmax)
        if ratio == 1.0:
            return traj
        if not ratio < 1e300:
            raise InputError("limits too small for this trajectory: the stretch it "
                             "needs overflows", key="vmax", value=describe(vmax),
                             expected="limits the trajectory can meet within float64")
        # With a jerk limit the rounding of a short piece's end acceleration, jerk times
        # the rounding of its knot times, does not shrink with the stretch: the margin
        # grows each round (1e-12, 1e-10, ...) so it is outgrown.
        margin = 1e-12 if jmax is None else 1e-12 * 100.0 ** round_
        traj = stretch(traj, ratio * (1.0 + margin))
    raise RuntimeError("timing: exact check still fails after stretching; please report")


def stretch(traj: PiecewiseCubic, factor: float) -> PiecewiseCubic:
    """The same path played ``factor`` times slower: knot offsets from t0 times factor,
    velocities / factor, accelerations / factor^2 (exact, coefficient by coefficient)."""
    traj = as_trajectory(traj)
    f = real_number(factor, "factor", low=0.0, open_low=True,
                    expected="a stretch factor > 0")
    t = traj.times
    with np.errstate(all="ignore"):
        times = t[0] + (t - t[0]) * f
        scale = f ** -np.arange(float(traj.ORDER))
        coeffs = traj.coeffs * scale[None, :, None]
        end = (traj.at_end(0), traj.at_end(1) * scale[1])
        if traj.ORDER > 4:           # a quintic's end acceleration was given too
            end += (traj.at_end(2) * scale[2],)
    if not (math.isfinite(float(times[-1]) - float(times[0])) and np.isfinite(coeffs).all()
            and (times[1:] > times[:-1]).all() and np.isfinite(end[1]).all()):
        raise InputError("the stretched trajectory is not representable (its times or "
                         "coefficients leave float64)", key="factor", value=f,
                         expected=f"a factor nearer 1 for a {traj.duration:g} s trajectory")
    # Made here, times increasing and coefficients finite: no second check and copy; its
    # end is the original's end, its velocity scaled as the coefficients are.
    return type(traj)._checked(times, coeffs, joint_names=traj.joint_names,
                               periodic=traj.periodic, kind=traj.kind,
                               continuous_velocity=traj.continuous_velocity, end=end)


# ---------------------------------------------------------------------------- Catmull-Rom
class _CatmullRomRequired:
    """G(h): least feasible duration (S,) of each segment with its normalised tangents
    frozen at durations h, for fixed waypoints p (K, J), clamp (K, J) (tangents held at
    zero) and limits (J,).  The tangents are :func:`trajgen.splines.catmull_rom_tangents`'
    rule, m_i = (p_i+1 - p_i-1) / (h_i-1 + h_i), zero where clamped, written into one
    buffer here (tests check the two agree).

    Normalised Hermite segment with chord d and tangents M0, M1 (rad):
    q'(u) = M0 + b u + c u^2, b = 6 d - 4 M0 - 2 M1, c = -6 d + 3 M0 + 3 M1; its peak
    |q'| (Vn) is at an end or at the vertex u = -b / 2c inside [0, 1], its peak |q''|
    (An) at an end; the scaling law gives G = max over joints of max(Vn / vmax,
    sqrt(An / amax)).  The fixed-point planner calls this every round on a few small
    arrays, so what does not depend on h is computed once here and each call makes as
    few numpy calls as it can."""

    def __init__(self, p, d, clamp, vmax, amax):
        self.m = np.zeros_like(p)                          # tangents; the ends stay 0
        K, J = p.shape
        # (2, S, J) read-only view of m: [m[:-1], m[1:]], each segment's two tangents,
        # so both are scaled (and their multiples formed) in one numpy call.
        self.pairs = np.lib.stride_tricks.as_strided(
            self.m, shape=(2, K - 1, J), strides=(self.m.strides[0],) + self.m.strides,
            writeable=False)
        self.span = p[2:] - p[:-2]
        self.clamp = clamp if clamp[1:-1].any() else None      # the ends are 0 already
        self.d6, self.dm6 = 6.0 * d, -6.0 * d
        self.f42 = np.array([4.0, 2.0])[:, None, None]
        self.vmax, self.amax = vmax, amax

    def __call__(self, h):
        m = self.m
        np.divide(self.span, (h[:-1] + h[1:])[:, None], out=m[1:-1])
        if self.clamp is not None:
            m[self.clamp] = 0.0
        MM = self.pairs * h[:, None]                      # [M0, M1]
        M0 = MM[0]
        f = MM * self.f42                                 # [4 M0, 2 M1]
        b = self.d6 - f[0]
        b -= f[1]                                         # 6 d - 4 M0 - 2 M1
        f = MM * 3.0
        c = self.dm6 + f[0]
        c += f[1]                                         # -6 d + 3 M0 + 3 M1
        nc2 = -2.0 * c
        # vertex u = -b / 2c = b / (-2c) where c != 0, else 0; clamped to [0, 1]
        u = np.zeros_like(c)
        np.divide(b, nc2, out=u, where=c != 0.0)
        np.maximum(u, 0.0, out=u)
        np.minimum(u, 1.0, out=u)
        A = np.abs(MM)
        vn = np.maximum(A[0], A[1])
        q = c * u
        q += b
        q *= u
        q += M0                                           # q'(u) = M0 + u (b + c u)
        np.abs(q, out=q)
        np.maximum(vn, q, out=vn)
        an = np.abs(b)
        q = b - nc2                                       # b + 2 c = q''(1)
        np.abs(q, out=q)
        np.maximum(an, q, out=an)
        vn /= self.vmax
        an /= self.amax
        np.sqrt(an, out=an)
        np.maximum(vn, an, out=vn)
        return vn.max(axis=1)


def rest_to_rest_duration(distance: ArrayLike, max_velocity: ArrayLike,
                          max_acceleration: ArrayLike) -> np.ndarray:
    """Shortest duration (s) of a rest-to-rest cubic over ``distance`` (..., J) rad within
    the limits (J,): the cubic peaks at 1.5 d / T velocity and 6 d / T^2 acceleration, so
    T = max over joints of max(1.5 |d| / vmax, sqrt(6 |d| / amax)).  Shape (...)."""
    d = real_array(distance, "distance")
    if d.ndim == 0 or d.shape[-1] < 1:
        raise InputError("needs a last axis of joints", key="distance", value=d.shape,
                         expected="shape (..., J), J >= 1")
    J = d.shape[-1]
    vmax = per_joint_limit(max_velocity, J, "max_velocity", "rad/s")
    amax = per_joint_limit(max_acceleration, J, "max_acceleration", "rad/s^2")
    with np.errstate(over="ignore"):
        T = _rest_to_rest(d, vmax, amax)
    if np.count_nonzero(np.isfinite(T)) < T.size:
        raise InputError("the duration overflows", key="distance", value="huge",
                         expected="a distance whose time within the limits is finite")
    return T


def _rest_to_rest(d, vmax, amax):
    ad = np.abs(d)
    return np.maximum(1.5 * ad / vmax, np.sqrt(6.0 * ad / amax)).max(axis=-1)


def _runs(holds):
    """Run index (S,) of each segment: runs are separated by hold segments."""
    return np.cumsum(np.concatenate([[0], holds[:-1].astype(int) | holds[1:].astype(int)]))


class _ClosingStretch:
    """The Catmull-Rom planner's closing step, for segment durations h (S,) and the
    ratios g / h (S,) of the least feasible ones g = G(h): the durations of each run
    between holds times max(g_i / h_i) over the run (runs are independent: their ends
    are clamped), never so far down that a moving segment is shorter than _MIN_STEP;
    holds (S,) keep theirs.
    A uniform stretch leaves the duration ratios, hence G, unchanged, so the result is
    feasible exactly and its tightest segment tight."""

    def __init__(self, holds):
        self.move = ~holds
        run = _runs(holds)
        self.starts = np.flatnonzero(np.diff(np.concatenate([[-1], run])))   # run starts
        self.run = run
        self.one_run = not holds.any()             # the usual case, in fewer numpy calls

    def factors(self, h, ratio):
        """(runs,) the stretch of each run."""
        if self.one_run:
            return np.array([max(float(ratio.max()), _MIN_STEP / float(h.min()))])
        move = self.move
        ratio = np.where(move, ratio, 0.0)
        worst = np.maximum.reduceat(ratio, self.starts)
        # shrinking a run that is all slack must keep its shortest segment >= _MIN_STEP
        shortest = np.minimum.reduceat(np.where(move, h, np.inf), self.starts)
        return np.maximum(worst, _MIN_STEP / shortest)

    def total(self, h, ratio) -> float:
        """Seconds of the moving segments once stretched."""
        if self.one_run:
            return float(h.sum()) * max(float(ratio.max()), _MIN_STEP / float(h.min()))
        moving = np.add.reduceat(np.where(self.move, h, 0.0), self.starts)
        return float(np.dot(moving, self.factors(h, ratio)))

    def apply(self, h, ratio, hold):
        return np.where(self.move, h * self.factors(h, ratio)[self.run], hold)


def _plan_catmull_rom(p, vmax, amax, holds, hold, still_holds, names):
    d = np.diff(p, axis=0)
    # tangents held at zero: the ends, every joint at a full hold (a repeated waypoint),
    # and with still_holds each joint where it alone keeps its value
    stop = holds[:, None] | (d == 0.0) if still_holds else np.repeat(holds[:, None],
                                                                     p.shape[1], axis=1)
    clamp = np.zeros(p.shape, dtype=bool)
    clamp[[0, -1]] = True
    clamp[:-1] |= stop
    clamp[1:] |= stop
    move = ~holds
    h = np.maximum(_rest_to_rest(d, vmax, amax), _MIN_STEP)
    h[holds] = hold
    required = _CatmullRomRequired(p, d, clamp, vmax, amax)
    closing = _ClosingStretch(holds)
    omega, last = 1.0, np.inf
    best, best_total = None, np.inf
    for _ in range(_CR_ITERATIONS):
        g = np.maximum(required(h), _MIN_STEP)
        g[holds] = hold
        ratio = g / h
        if omega < 1.0:
            # Every iterate is a plan once closed by its stretch: once the iteration
            # stalls or oscillates, keep the shortest.  On evenly spaced collinear
            # waypoints the map has no attracting fixed point (a segment between two of
            # equal length needs almost no time), and the last iterate was up to 1.8x
            # the shortest one met on the way.
            total = closing.total(h, ratio)
            if total < best_total:
                best, best_total = h, total
        change = np.abs(ratio - 1.0).max()
        if change < _CR_TOL:
            h = g
            break
        if change > 0.9 * last:                  # stalling or oscillating: damp
            omega = max(0.3, 0.7 * omega)
        last = change
        h = g if omega == 1.0 else h ** (1.0 - omega) * g ** omega
    g = required(h)
    if best is not None and closing.total(h, g / h) > best_total:
        h = best
        g = required(h)
    h = closing.apply(h, g / h, hold)
    times = np.concatenate([[0.0], np.cumsum(h)])
    m = catmull_rom_tangents(times, p, "clamped", still_holds=still_holds)
    m[clamp] = 0.0
    traj = PiecewiseCubic.from_hermite(times, p, m, joint_names=names, kind="catmull_rom")
    return times, m, traj


# ---------------------------------------------------------------------------- Hermite
def _min_time(ad, w0, w1, vmax, amax):
    """Least time (S, J) to cover ad >= 0 from speed w0 to w1 (0 <= w <= vmax) moving
    one way, with |a| <= amax, |v| <= vmax; ok (S, J) False where amax cannot change
    the speed within ad."""
    w00, w11, aad, v2 = w0 * w0, w1 * w1, amax * ad, 2.0 * vmax
    ok = aad >= 0.5 * np.abs(w00 - w11) * (1.0 - 1e-12)
    vp = np.sqrt(aad + 0.5 * (w00 + w11))
    tri = (2.0 * vp - w0 - w1) / amax
    trap = (v2 - w0 - w1) / amax + (ad - (v2 * vmax - w00 - w11) / (2.0 * amax)) / vmax
    return np.where(vp <= vmax, tri, trap), ok


def _cruise_speed(ad, w0, w1, T, vmax, amax):
    """Speed vc (S, J) of the profile w0 -> vc at +-amax, cruise at vc, vc -> w1 that
    covers ad in time T (S, 1); ok False where that needs vc < 0 (a reversal).

    Covered distance d(vc) = vc T + s0 (vc - w0)^2 / 2a + s1 (vc - w1)^2 / 2a is
    increasing in vc (its slope is the cruise time), quadratic below min(w0, w1) and
    above max(w0, w1), linear between."""
    a = amax
    a2, aT, aad, half_sq = 2 * a, a * T, a * ad, 0.5 * (w0 * w0 + w1 * w1)
    lo, hi = np.minimum(w0, w1), np.maximum(w0, w1)
    spread = hi - lo
    d_lo = lo * T + ((lo - w0) ** 2 + (lo - w1) ** 2) / a2
    d_hi = hi * T - ((hi - w0) ** 2 + (hi - w1) ** 2) / a2
    # above hi: vc^2 - (aT + w0 + w1) vc + (w0^2 + w1^2)/2 + a d = 0, smaller root
    b3 = aT + w0 + w1
    c3 = half_sq + aad
    vc3 = 2.0 * c3 / (b3 + np.sqrt(np.maximum(b3 * b3 - 4.0 * c3, 0.0)))
    # between: linear, slope = cruise time T - (hi - lo) / a (lo where there is none)
    tc2 = T - spread / a
    vc2 = lo.copy()
    np.divide(ad - spread * (w0 + w1) / a2, tc2, out=vc2, where=tc2 > 0)
    # With almost no cruise time the distance barely depends on vc and the quotient is
    # rounding over rounding (it gave vc outside [lo, hi]: phases longer than T, so the
    # velocity jumped at the switch); any vc in [lo, hi] then covers the same distance.
    vc2 = np.clip(vc2, lo, hi)
    # below lo: vc^2 + (aT - w0 - w1) vc + (w0^2 + w1^2)/2 - a d = 0, larger root
    b1 = aT - w0 - w1
    c1 = half_sq - aad
    disc1 = b1 * b1 - 4.0 * c1
    sq1 = np.sqrt(np.maximum(disc1, 0.0))
    vc1 = 0.5 * (sq1 - b1)
    np.divide(-2.0 * c1, b1 + sq1, out=vc1, where=b1 > 0)
    below = ad < d_lo
    vc = np.where(ad >= d_hi, vc3, np.where(below, vc1, vc2))
    ok = ~below | ((disc1 >= 0) & (vc1 >= -1e-12 * (1.0 + hi)))
    return np.clip(vc, 0.0, vmax), ok


def _safe_speeds(ad, free, vmax, amax):
    """Waypoint speeds (K, J) that every segment can meet one way at any duration
    T >= its least time: w_k^2 + w_k+1^2 <= 2 amax d_k suffices, because a one-way
    profile from w0 to w1 never needs more than (w0^2 + w1^2) / 2 amax of distance
    (brake to rest, wait, speed up).  vmax at every free knot, scaled down pairwise."""
    w = np.where(free, vmax, 0.0)
    s2 = w[:-1] ** 2 + w[1:] ** 2
    room = 2.0 * amax * ad
    f = np.ones_like(room)
    np.divide(room, s2, out=f, where=s2 > room)
    np.sqrt(f, out=f)
    g = np.ones_like(w)
    g[:-1] = f
    g[1:] = np.minimum(g[1:], f)
    return w * g


def _moves(p):
    """Distances and signs (S, J) of the steps between waypoints (K, J), and the free
    knots (K, J): inner ones where a joint keeps its direction."""
    d = np.diff(p, axis=0)
    ad, sgn = np.abs(d), np.sign(d)
    free = np.zeros(p.shape, dtype=bool)
    free[1:-1] = (sgn[:-1] == sgn[1:]) & (sgn[1:] != 0)
    return ad, sgn, free


def _settle_speeds(free, safe, vmax, timed, start=None, end=None):
    """Waypoint speeds (K, J): vmax at every free knot first; where ``timed(w)`` ->
    (T, profiles, bad (S, J)) finds a joint-segment that cannot meet its shared segment
    time one way, its knots not yet settled fall back to their safe speeds, and a pair
    both settled already (rounding) to rest.  Each round settles at least one more knot
    or stops one more, and all-rest is always feasible, so this ends within 2 K J
    rounds.  start (J,): the first knot's
    speeds, kept unless its segment cannot meet them (then it goes to rest; the caller
    sees that); end (J,): the last knot's, likewise.  -> (w, T, profiles)."""
    K, J = free.shape
    w = np.where(free, vmax, 0.0)
    if start is not None:
        w[0] = start
    if end is not None:
        w[-1] = end
    settled = ~free
    for _ in range(2 * K * J + 1):
        T, profiles, bad = timed(w)
        if not bad.any():
            return w, T, profiles
        seg, joint = np.nonzero(bad)
        reset = np.zeros((K, J), dtype=bool)
        reset[seg, joint] = reset[seg + 1, joint] = True
        # A knot already settled stays, unless both knots of its segment are: the other
        # falls back first (sending it to rest instead cascaded along a row of short
        # segments, each round stopping the knot before, 1.8x slower on TOPP-RA's
        # issue26 at a tenth of its limits).
        both = settled[seg, joint] & settled[seg + 1, joint]
        stuck = np.zeros((K, J), dtype=bool)
        stuck[seg[both], joint[both]] = stuck[seg[both] + 1, joint[both]] = True
        w = np.where(reset & ~settled, safe, np.where(stuck, 0.0, w))
        settled |= reset
    raise RuntimeError("timing: waypoint speeds did not settle; please report")  # pragma: no cover


def _plan_hermite(p, vmax, amax, holds, hold, names):
    ad, sgn, free = _moves(p)
    safe = _safe_speeds(ad, free, vmax, amax)

    def timed(w):
        tj, ok = _min_time(ad, w[:-1], w[1:], vmax, amax)
        T = np.where(holds, hold, np.maximum(tj.max(axis=1), _MIN_STEP))
        vc, ok_sync = _cruise_speed(ad, w[:-1], w[1:], T[:, None], vmax, amax)
        return T, vc, ~(ok & ok_sync)
    w, T, vc = _settle_speeds(free, safe, vmax, timed)
    starts = np.concatenate([[0.0], np.cumsum(T)])
    traj = _bang_bang(p, sgn, ad, w, vc, T, starts, amax, names, vmax)
    return starts, _signed(w, sgn), traj


def _plan_jerk_limited(p, vmax, amax, jmax, holds, hold, names, start=None,
                       min_durations=None, end=None):
    """The Hermite planner's waypoint-speed loop with the S-curve profiles of
    :mod:`trajgen.scurve` (zero acceleration at every waypoint).  start, end (J,): speeds
    at the first and last waypoints (else rest; None returned where a segment cannot
    keep them); min_durations (S,): segments last at least that."""
    ad, sgn, free = _moves(p)
    safe = scurve.safe_speeds(ad, free, vmax, amax, jmax)
    if start is not None:
        safe[0] = start
    if end is not None:
        safe[-1] = end
    least = _MIN_STEP if min_durations is None else np.maximum(min_durations, _MIN_STEP)

    def timed(w):
        tj, ok = scurve.least_time(ad, w[:-1], w[1:], vmax, amax, jmax)
        T = np.where(holds, hold, np.maximum(tj.max(axis=1), least))
        c0, vc, ok_sync = scurve.synchronise(ad, w[:-1], w[1:], T[:, None], vmax, amax,
                                             jmax)
        return T, (c0, vc), ~(ok & ok_sync)
    w, T, (c0, vc) = _settle_speeds(free, safe, vmax, timed, start, end)
    if start is not None and not np.array_equal(w[0], start):
        return None
    if end is not None and not np.array_equal(w[-1], end):
        return None
    starts = np.concatenate([[0.0], np.cumsum(T)])
    traj = scurve.to_cubic(p, sgn, ad, w, c0, vc, T, starts, amax, jmax, names)
    return starts, _signed(w, sgn), traj


def plan_jerk_limited_from(positions: np.ndarray, start_velocity: np.ndarray,
                           vmax: np.ndarray, amax: np.ndarray, jmax: np.ndarray, *,
                           min_durations: np.ndarray | None = None,
                           end_velocity: np.ndarray | None = None,
                           joint_names=None) -> TimingPlan | None:
    """The jerk-limited plan through waypoints (K, J) from a start moving at
    ``start_velocity`` (J,) rad/s with zero acceleration (live motion), to the last
    waypoint at rest, or passing it at ``end_velocity`` (J,) rad/s with zero
    acceleration; limits (J,) already validated.  min_durations (S,): each segment lasts
    at least that (s).  None where a joint's start (end) velocity points away from its
    first (last) step, or it moves but that step is zero, or the first (last) segment
    cannot keep that speed: the caller plans otherwise (brakes to rest first; stops at
    the waypoint before the last).  Not proven here: the caller proves its whole plan."""
    p = np.asarray(positions, dtype=float)
    v = np.asarray(start_velocity, dtype=float)
    ends = [(v, np.sign(p[1] - p[0]))]
    if end_velocity is not None:
        end_velocity = np.asarray(end_velocity, dtype=float)
        ends.append((end_velocity, np.sign(p[-1] - p[-2])))
    for vel, step in ends:
        if np.any((vel != 0) & (np.sign(vel) != step)) or np.any(np.abs(vel) > vmax):
            return None
    with np.errstate(all="ignore"):
        out = _plan_jerk_limited(p, vmax, amax, jmax, _hold_segments(p), DEFAULT_HOLD,
                                 joint_names, start=np.abs(v), min_durations=min_durations,
                                 end=None if end_velocity is None else np.abs(end_velocity))
    if out is None:
        return None
    return TimingPlan(*out)


def _signed(w, sgn):
    """Waypoint velocities (K, J) from speeds: the sign of the motion through them."""
    # A non-zero speed only sits between two segments moving the same way, or at the
    # last waypoint in its segment's direction (an end velocity: else it is 0 there).
    return w * np.vstack([sgn, sgn[-1:]])


def _bang_bang(p, sgn, ad, w, vc, T, starts, amax, names, vmax=np.inf):
    """The synchronised accelerate / cruise / decelerate profiles as one PiecewiseCubic
    (quadratic pieces, coefficients written directly, so short pieces stay exact)."""
    w0, w1 = w[:-1], w[1:]
    TS = T[:, None]
    vw0, w1v = vc - w0, w1 - vc
    t1 = np.abs(vw0) / amax
    t3 = np.abs(w1v) / amax
    gap = TS - t1 - t3
    tc = np.maximum(gap, 0.0)
    a1 = np.sign(vw0) * amax
    a3 = np.sign(w1v) * amax
    # A cruise (or overlap) shorter than a knot merge gets no piece of its own, so the
    # second ramp would start at the wrong speed: a velocity jump of amax * |gap| (the
    # cruise speed of the slowest joint is a double root, good to ~1e-8 only).  Where
    # the speed turns at vc, move vc so that the two ramps fill T exactly.
    up, down = (a1 > 0) & (a3 < 0), (a1 < 0) & (a3 > 0)
    fold = (gap != 0.0) & (np.abs(gap) < scurve.KNOT_MERGE) & (up | down)
    if fold.any():
        vc = np.where(fold & up, np.minimum(0.5 * (amax * TS + w0 + w1), vmax),
                      np.where(fold & down, np.maximum(0.5 * (w0 + w1 - amax * TS), 0.0), vc))
        t1 = np.abs(vc - w0) / amax
        t3 = np.abs(w1 - vc) / amax
        tc = np.maximum(TS - t1 - t3, 0.0)
    # Knots: waypoints and every joint's two switch times inside its segment.
    knots = scurve.switch_knots(starts, np.concatenate([t1, t1 + tc], axis=1), TS)
    seg, tau, tau_m = scurve.piece_segments(knots, starts)            # (N,)
    g = lambda a: a[seg]  # noqa: E731  gather per piece
    T1, TC, TT = g(t1), g(tc), T[seg][:, None]
    W0, W1, VC, A1, A3 = g(w0), g(w1), g(vc), g(a1), g(a3)
    tm, tz = tau_m[:, None], tau[:, None]
    ph1, ph2 = tm < T1, tm < T1 + TC
    r = TT - tz
    x1 = W0 * tz + 0.5 * A1 * tz * tz
    x2 = 0.5 * (W0 + VC) * T1 + VC * (tz - T1)
    x3 = g(ad) - W1 * r + 0.5 * A3 * r * r
    x = np.where(ph1, x1, np.where(ph2, x2, x3))
    v = np.where(ph1, W0 + A1 * tz, np.where(ph2, VC, W1 - A3 * r))
    acc = np.where(ph1, A1, np.where(ph2, 0.0, A3))
    s = g(sgn)
    coeffs = np.zeros((knots.size - 1, 4, p.shape[1]))
    coeffs[:, 0] = g(p[:-1]) + s * x
    coeffs[:, 1] = s * v
    coeffs[:, 2] = 0.5 * s * acc
    return PiecewiseCubic(knots, coeffs, joint_names=names, kind="hermite")
