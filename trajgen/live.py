"""Live motion: a trajectory that changes while it streams (issue 11).

The pieces:

* :func:`plan_to_goal`: the state-to-goal planner.  From a commanded state (position,
  velocity; the acceleration may jump, as the double integrator's does) to a goal at rest,
  each joint follows the time-optimal profile of the double integrator under its
  ``max_velocity`` and ``max_acceleration`` (acceleration +-amax or 0): change speed to a
  cruise velocity, cruise, brake to rest.  The slowest joint sets the duration T; every
  other joint is stretched to T by lowering its cruise velocity, which keeps |a| = amax
  on its ramps (for a fixed T the distance a joint covers grows monotonically with its
  cruise velocity, and the reachable range only widens as T grows, so every T at or above
  a joint's least time has exactly one such profile: no blocked intervals).  A start
  moving toward the goal too fast to stop brakes past it and comes back; a start above
  max_velocity first brakes to it.  Every piece has constant acceleration, so the plan is
  a :class:`~trajgen.piecewise.PiecewiseCubic` with a zero cubic term: exact.
* :func:`plan_stop`: brake along the current direction of motion, every joint decelerating
  in proportion so that all stop together (a straight line in joint space).
* :class:`LiveTrajectory`: the stitched timeline the streamer samples once per tick,
  changed between ticks from any thread by ``move_to``, ``replace``, ``append``,
  ``follow`` and ``stop``.  Every change is planned from the commanded state at its switch
  tick and proven by the exact checker (:func:`trajgen.check.check_trajectory`: joint
  limits, velocity, acceleration) before it takes effect; a change that cannot be proven
  raises :class:`Refused` and the stream goes on bit-for-bit as before.

* Jerk limits: on a robot whose joints all give ``max_jerk`` every change is planned
  from the full state at its switch tick, acceleration included, and is jerk-limited and
  C2 (:func:`plan_to_goal_jerk`, :func:`plan_jerk_brake`, the jerk-limited timing of
  :mod:`trajgen.timing` for keyframes), proven with the jerk limits and no acceleration
  jump; elsewhere the acceleration-only plans above.

Units: rad, rad/s, rad/s^2 (rad/s^3 for jerk); arrays are (J,) in robot joint order.
"""

from __future__ import annotations

import math
import threading
import time as _time
from dataclasses import dataclass
from typing import Callable

import numpy as np
from numpy.typing import ArrayLike

from trajgen.check import check_trajectory, reached_maxima
from trajgen.errors import InputError, TrajgenError
from trajgen.piecewise import PiecewiseCubic
from trajgen.planning_process import PlanningProcess, Unavailable
from trajgen.robot import Robot
import trajgen.scurve as scurve
from trajgen.splines import hermite
from trajgen.timing import per_joint_limit, plan_jerk_limited_from, rest_to_rest_duration
from trajgen.validate import describe, real_array, real_number

#: Default look-ahead (s) between a change's arrival and its switch tick.  Measured here
#: (benchmarks/bench_live.py, wx250s, a 2-CPU machine shared with other jobs): planning
#: and proving a 6-joint replacement through three untimed waypoints from a moving state
#: takes 0.8 ms at p50 and 1.1 ms at p99 when the machine is quiet, 1.3 ms and 3.6 ms at
#: load 6 (1.2-1.4x a plain plan_times call on the same waypoints); 20 ms covers the
#: loaded p99 more than five times over (4 ticks
#: at 200 Hz, 10 at 500 Hz: every benchmarked change made it at both rates), leaving room
#: for interpreter pauses, while a person or a policy barely notices 20 ms.
DEFAULT_LOOKAHEAD_S = 0.02
#: The longest look-ahead a session accepts (s).
MAX_LOOKAHEAD_S = 10.0
#: Default follow delay (s): a followed target is reached this long after it was sent,
#: so the setpoints run through the recent targets; three frames of a 30 Hz stream.
DEFAULT_FOLLOW_DELAY_S = 0.1
#: Default follow gap (s): when no target has come for this long the arm brakes to rest.
DEFAULT_FOLLOW_GAP_S = 0.15
#: Times (s) closer than this in one plan are one knot.
_KNOT_MERGE_S = 1e-9
#: How often a change that missed its switch tick is replanned before it is refused.
_MAX_REPLANS = 8
#: Follow: tries of a later arrival (each h times _FOLLOW_GROWTH) before braking to the
#: target at rest.
_FOLLOW_TRIES = 14
_FOLLOW_GROWTH = 1.25
#: Continuity at a switch: |position jump| and |velocity jump| allowed, rad and rad/s
#: (relative to 1 + |value|): rounding only, the new plan starts at the state itself.
SWITCH_TOLERANCE = 1e-9
#: The event kind of the planning process's condition (it ended, stalled, answers again):
#: neither a switch nor a refusal.
PLANNER = "planner"
#: Planning methods that always run in this process: a brake waits for no other process.
_PLANNED_HERE = frozenset({"_brake_plan"})


def check_lookahead(value, key: str = "lookahead_s") -> float:
    """The look-ahead ``value`` s, finite in [0, MAX_LOOKAHEAD_S], else InputError naming
    ``key`` (``--lookahead`` on the command line, checked before any port opens)."""
    return real_number(value, key, low=0.0, high=MAX_LOOKAHEAD_S,
                       expected=f"seconds in [0, {MAX_LOOKAHEAD_S:g}]")


# ---------------------------------------------------------------------------- results
@dataclass(frozen=True)
class State:
    """One tick's commanded state: ``position`` (J,) rad, ``velocity`` (J,) rad/s,
    ``acceleration`` (J,) rad/s^2."""

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray


@dataclass(frozen=True)
class Switch:
    """The reply to an accepted change.

    kind: "move_to" | "replace" | "append" | "stop" | "follow"; tick: the switch tick,
    the first tick whose setpoint comes from the change; delayed: planning overran the
    look-ahead and the switch moved later; note: one line (why it was delayed, the lag of a
    follow target, how a stop braked); duration: s from the switch tick until the new plan
    comes to rest (inf while following)."""

    kind: str
    tick: int
    delayed: bool = False
    note: str = ""
    duration: float = 0.0

    def to_dict(self) -> dict:
        return {"kind": self.kind, "tick": self.tick, "delayed": self.delayed,
                "note": self.note,
                "duration": self.duration if math.isfinite(self.duration) else None}


class Refused(TrajgenError):
    """A change that cannot be proven within the limits: ``reason`` is one line.  The
    running motion goes on untouched."""

    exit_code = 1

    def __init__(self, reason: str, *, kind: str = ""):
        self.reason = " ".join(str(reason).split())
        self.kind = kind
        super().__init__(self.reason)


# ---------------------------------------------------------------------------- planner
def _profile(d: float, v0: float, vmax: float, amax: float, T: float | None):
    """One joint's constant-acceleration pieces from velocity v0 over displacement d to
    rest: a list of (duration s, acceleration rad/s^2).  T None: the least time; else the
    profile lasting exactly T (T at least the least time).  Returns (pieces, least time)."""
    if d < 0.0 or (d == 0.0 and v0 < 0.0):
        pieces, tmin = _profile(-d, -v0, vmax, amax, T)
        return [(h, -a) for h, a in pieces], tmin
    a = amax
    tmin = _least(d, v0, vmax, a)
    if T is None:
        T = tmin
    T = max(T, tmin)
    vc = _cruise(d, v0, vmax, a, T)
    t1 = abs(vc - v0) / a
    t3 = abs(vc) / a
    tc = max(0.0, T - t1 - t3)
    pieces = [(t1, math.copysign(a, vc - v0)), (tc, 0.0), (t3, -math.copysign(a, vc))]
    return [(h, acc) for h, acc in pieces if h > 0.0], tmin


def _least(d: float, v0: float, vmax: float, a: float) -> float:
    """One joint's least time (s) from velocity v0 over displacement d to rest."""
    if d < 0.0 or (d == 0.0 and v0 < 0.0):
        d, v0 = -d, -v0
    if v0 < 0.0:                                      # moving away: brake, then come back
        return -v0 / a + _rest_to_rest_time(d + v0 * v0 / (2.0 * a), vmax, a)
    d0 = v0 * v0 / (2.0 * a)                          # distance to brake from v0 >= 0
    if d < d0:                                        # must brake past it and come back
        return v0 / a + _rest_to_rest_time(d0 - d, vmax, a)
    if v0 > vmax:                                     # brake to vmax first
        return (v0 - vmax) / a + vmax / a + (d - d0) / vmax
    vp = math.sqrt(a * d + 0.5 * v0 * v0)             # the peak of accelerate-brake
    if vp <= vmax:
        return (2.0 * vp - v0) / a
    return (vmax - v0) / a + vmax / a + (d - (2 * vmax * vmax - v0 * v0) / (2.0 * a)) / vmax


def _rest_to_rest_time(d: float, vmax: float, a: float) -> float:
    d = abs(d)
    if d <= vmax * vmax / a:
        return 2.0 * math.sqrt(d / a)
    return d / vmax + vmax / a


def _cruise(d: float, v0: float, vmax: float, a: float, T: float) -> float:
    """The cruise velocity of the profile (v0 -> vc at +-a, cruise, vc -> 0 at +-a) that
    covers d in exactly T; the distance is monotone in vc (its derivative is the cruise
    time), so the one solution is picked per branch."""
    if v0 < 0.0:
        # Same algebra mirrored: solve with w0 = -v0 >= 0 toward -d.
        return -_cruise(-d, -v0, vmax, a, T)
    d0 = v0 * v0 / (2.0 * a)
    tp = T - v0 / a                                   # >= 0: T covers braking from v0
    if d >= d0:
        low = min(v0, vmax)
        if d <= d0 + low * tp:                        # 0 <= vc <= v0: linear in vc
            return (d - d0) / tp if tp > 0.0 else 0.0
        # vc > v0: vc^2 / a - vc (T + v0 / a) + (d + v0^2 / 2a) = 0, the smaller root.
        b = T + v0 / a
        disc = max(0.0, b * b - 4.0 * (d + d0) / a)
        return min(vmax, 0.5 * a * (b - math.sqrt(disc)))
    # vc < 0: vc^2 / a + vc tp + (d0 - d) = 0, the root nearer zero.
    disc = max(0.0, tp * tp - 4.0 * (d0 - d) / a)
    return max(-vmax, 0.5 * a * (-tp + math.sqrt(disc)))


def _merged_knots(switches, T, merge) -> np.ndarray:
    """Knots 0, the sorted switch times inside (0, T) more than ``merge`` s from the
    knot before them and from T, and T."""
    knots = [0.0]
    for t in np.sort(switches).tolist():
        if t - knots[-1] > merge and T - t > merge:
            knots.append(t)
    knots.append(T)
    return np.array(knots)


def _pieces_to_cubic(p0, v0, profiles, T, joint_names=None, kind="plan_to_goal"):
    """Merge per-joint constant-acceleration profiles [(h, a), ...] (at most 3 pieces
    each) into one PiecewiseCubic over [0, T] with shared knots (the union of every
    joint's switch times); positions and velocities at each knot come from each joint's
    own profile, the acceleration of a knot interval from its midpoint."""
    J = len(profiles)
    n = max(1, max(len(pr) for pr in profiles))
    h = np.zeros((J, n))
    acc = np.zeros((J, n))
    for j, pr in enumerate(profiles):
        for i, (hh, aa) in enumerate(pr):
            h[j, i], acc[j, i] = hh, aa
    ends = np.cumsum(h, axis=1)                                 # (J, n)
    starts = ends - h
    # Position and velocity at each piece's start, per joint.
    v_start = v0[:, None] + np.concatenate([np.zeros((J, 1)),
                                            np.cumsum(acc * h, axis=1)[:, :-1]], axis=1)
    dp = v_start * h + 0.5 * acc * h * h
    p_start = p0[:, None] + np.concatenate([np.zeros((J, 1)),
                                            np.cumsum(dp, axis=1)[:, :-1]], axis=1)
    t = _merged_knots(ends[(ends > 0.0) & (ends < T)], T, _KNOT_MERGE_S)
    mids = 0.5 * (t[:-1] + t[1:])

    def piece(times):                                           # (K, J) piece index
        return np.minimum((times[:, None, None] >= ends[None]).sum(-1), n - 1)

    rows = np.arange(J)[None, :]
    i_at, i_mid = piece(t[:-1]), piece(mids)
    s = np.clip(t[:-1][:, None] - starts[rows, i_at], 0.0, None)
    a_at = acc[rows, i_at]
    inside = t[:-1][:, None] < ends[rows, i_at]                 # past the end: at rest
    pe = p_start[:, -1] + v_start[:, -1] * h[:, -1] + 0.5 * acc[:, -1] * h[:, -1] ** 2
    pos = np.where(inside, p_start[rows, i_at] + v_start[rows, i_at] * s
                   + 0.5 * a_at * s * s, pe[None])
    vel = np.where(inside, v_start[rows, i_at] + a_at * s, 0.0)
    a_mid = np.where(mids[:, None] < ends[rows, i_mid], acc[rows, i_mid], 0.0)
    c = np.zeros((t.size - 1, 4, J))
    c[:, 0], c[:, 1], c[:, 2] = pos, vel, 0.5 * a_mid
    return PiecewiseCubic._checked(t, c, joint_names=joint_names, kind=kind)


def least_time(state, goal: ArrayLike, max_velocity: ArrayLike,
               max_acceleration: ArrayLike) -> float:
    """The least duration (s) of a move from ``state`` to ``goal`` at rest within the
    limits: the slowest joint's time-optimal profile (the duration of
    :func:`plan_to_goal`)."""
    _, _, d, v0, vmax, amax = _goal_arguments(state, goal, max_velocity, max_acceleration)
    return max(_least(float(d[j]), float(v0[j]), float(vmax[j]), float(amax[j]))
               for j in range(v0.size))


def _goal_arguments(state, goal, max_velocity, max_acceleration):
    """Validated (goal, p0, goal - p0, v0, vmax, amax), each (J,)."""
    g = real_array(goal, "goal").reshape(-1)
    J = g.size
    p0, v0 = _state_arrays(state, J)
    vmax = per_joint_limit(max_velocity, J, "max_velocity", "rad/s")
    amax = per_joint_limit(max_acceleration, J, "max_acceleration", "rad/s^2")
    return g, p0, g - p0, v0, vmax, amax


def _state_arrays(state, J):
    if isinstance(state, State):
        p, v = state.position, state.velocity
    else:
        p, v = state, np.zeros(J)
    p = real_array(p, "state.position").reshape(-1)
    v = real_array(v, "state.velocity").reshape(-1)
    for key, a in (("state.position", p), ("state.velocity", v)):
        if a.size != J:
            raise InputError("wrong number of joints", key=key, value=a.size,
                             expected=f"{J} values")
    return p, v


def plan_to_goal(state, goal: ArrayLike, max_velocity: ArrayLike,
                 max_acceleration: ArrayLike, lower: ArrayLike | None = None,
                 upper: ArrayLike | None = None, *, duration: float | None = None,
                 joint_names=None) -> PiecewiseCubic:
    """The synchronised, time-optimal move from a commanded state to a goal at rest.

    state: a :class:`State` (its acceleration is not used: the double integrator's
    acceleration may jump) or a (J,) position at rest.  goal (J,) rad.  max_velocity
    (rad/s), max_acceleration (rad/s^2): scalar or (J,), positive.  duration: s, at least
    the least time (else InputError); None: the least time.  lower, upper: joint limits;
    a plan that would leave them (a fast start braking past a limit) is :class:`Refused`.
    Returns a PiecewiseCubic from t = 0 (the state) to its duration (at the goal, at
    rest); every piece has constant acceleration.  See the module docstring.
    """
    g, p0, d, v0, vmax, amax = _goal_arguments(state, goal, max_velocity,
                                               max_acceleration)
    J = g.size
    tmins = [_least(float(d[j]), float(v0[j]), float(vmax[j]), float(amax[j]))
             for j in range(J)]
    T = max(tmins)
    if duration is not None:
        dur = real_number(duration, "duration", low=0.0, high=1e6,
                          expected="seconds, finite and >= 0")
        if dur < T * (1.0 - 1e-12):
            raise InputError("too short for the limits", key="duration", value=dur,
                             expected=f">= {T:.6g} s (the least time from this state)")
        T = max(T, dur)
    if T <= 0.0:                                     # at the goal, at rest
        T = 1e-6
    profiles = [_profile(float(d[j]), float(v0[j]), float(vmax[j]), float(amax[j]), T)[0]
                for j in range(J)]
    traj = _pieces_to_cubic(p0, v0, profiles, T, joint_names)
    if lower is not None or upper is not None:
        bad = _position_breach(traj, lower, upper)
        if bad:
            raise Refused(bad, kind="move_to")
    return traj


def _position_breach(traj, lower, upper) -> str:
    report = check_trajectory(traj, lower, upper, brackets=False)
    pos = [v for v in report.violations if v.kind == "position"]
    if not pos:
        return ""
    v = max(pos, key=lambda v: v.excess)
    return (f"joint {v.joint} would reach {v.value:.6g} rad at t = {v.time:.4g} s, past its "
            f"limit {v.bound:.6g}")


def plan_stop(state, max_velocity: ArrayLike, max_acceleration: ArrayLike, *,
              joint_names=None) -> PiecewiseCubic:
    """Brake along the current direction of motion: a(t) = -v0 / T with
    T = max_j |v0_j| / amax_j, so every joint decelerates in proportion, within its
    max_acceleration, and all stop together at p0 + v0 T / 2 (a straight line in joint
    space, one quadratic piece).  state: a :class:`State`; at rest: a tiny hold."""
    if not isinstance(state, State):
        raise InputError("expected a State", key="state", value=describe(state),
                         expected="a trajgen.live.State")
    J = np.asarray(state.position).size
    p0, v0 = _state_arrays(state, J)
    amax = per_joint_limit(max_acceleration, J, "max_acceleration", "rad/s^2")
    T = float(np.max(np.abs(v0) / amax))
    if T <= 0.0:
        c = np.zeros((1, 4, J))
        c[0, 0] = p0
        return PiecewiseCubic([0.0, 1e-6], c, joint_names=joint_names, kind="stop")
    c = np.zeros((1, 4, J))
    c[0, 0], c[0, 1], c[0, 2] = p0, v0, -0.5 * v0 / T
    return PiecewiseCubic([0.0, T], c, joint_names=joint_names, kind="stop")


def plan_brake(state, max_acceleration: ArrayLike, *, joint_names=None) -> PiecewiseCubic:
    """Each joint brakes at its own max_acceleration (shortest braking distance, not a
    straight line): the fallback of a stop whose straight line would leave a joint limit.
    A plan proven within the limits can always brake this way without leaving them."""
    J = np.asarray(state.position).size
    p0, v0 = _state_arrays(state, J)
    amax = per_joint_limit(max_acceleration, J, "max_acceleration", "rad/s^2")
    profiles = [[(abs(float(v0[j])) / amax[j], -math.copysign(amax[j], v0[j]))]
                if v0[j] != 0.0 else [] for j in range(J)]
    T = max([h for pr in profiles for h, _ in pr] + [1e-6])
    return _pieces_to_cubic(p0, v0, profiles, T, joint_names, kind="stop")


# ---------------------------------------------------------------------------- jerk-limited
def _ramp_pieces(a0: float, jmax: float) -> list:
    """[(duration, jerk)]: the acceleration a0 ramped to zero at jmax."""
    return [(abs(a0) / jmax, -math.copysign(jmax, a0))] if a0 != 0.0 else []


def _brake_pieces(v0: float, a0: float, amax: float, jmax: float) -> list:
    """[(duration, jerk)] of one joint from (v0, a0) to rest at zero acceleration: the
    velocity brought to zero as fast as |a| <= amax, |jerk| <= jmax allow where the
    acceleration can be brought back to zero in time (jerk to the peak deceleration
    ap = sqrt(a0^2 / 2 + jmax v0), clipped at amax with a plateau, then back to zero);
    where it cannot (decelerating so hard that the velocity crosses zero before the
    acceleration is back at zero), the acceleration is ramped to zero first and the small
    reverse velocity braked by a pulse."""
    s = math.copysign(1.0, v0) if v0 != 0.0 else (-math.copysign(1.0, a0) if a0 else 0.0)
    if s == 0.0:
        return []
    V, A = s * v0, s * a0                            # moving forward (or at rest), A any
    if A >= 0.0 or V >= A * A / (2.0 * jmax):
        ap = math.sqrt(0.5 * A * A + jmax * V)
        if ap <= amax:
            pieces = [((A + ap) / jmax, -jmax), (ap / jmax, jmax)]
        else:
            plateau = (V + (A * A - 2.0 * amax * amax) / (2.0 * jmax)) / amax
            pieces = [((A + amax) / jmax, -jmax), (max(plateau, 0.0), 0.0),
                      (amax / jmax, jmax)]
    else:
        back = A * A / (2.0 * jmax) - V              # the reverse speed after the ramp
        tj, ta, _ = scurve._pulse_shape(back, amax, jmax)
        pieces = [(-A / jmax, jmax), (float(tj), jmax), (float(ta), 0.0), (float(tj), -jmax)]
    return [(h, s * jk) for h, jk in pieces if h > 0.0]


def _jerk_pieces_to_cubic(p0, v0, a0, profiles, T, joint_names=None, kind="stop"):
    """Per-joint pieces of constant jerk [(duration, jerk), ...] from (p0, v0, a0) (J,),
    each joint coasting at zero acceleration after its last piece (its velocity is then
    what the pieces left: zero for a brake), as one PiecewiseCubic over [0, T] whose
    knots are the union of every joint's switch times."""
    J = len(profiles)
    ends = [np.cumsum([h for h, _ in pr]) if pr else np.zeros(0) for pr in profiles]
    # merged only when a few ulps apart (as scurve.to_cubic): a merged piece of jerk j
    # costs an acceleration jump of j times its length at the next knot, which a fixed
    # merge distance makes visible once j is large (1e-12 s at 1e4 rad/s^3: 1e-8 rad/s^2)
    t = _merged_knots(np.concatenate([e for e in ends] + [np.zeros(0)]), T,
                      8.0 * float(np.spacing(max(float(T), 1.0))))
    mids = 0.5 * (t[:-1] + t[1:])
    c = np.zeros((t.size - 1, 4, J))
    for j, pr in enumerate(profiles):
        # state at each piece start of this joint, integrated exactly piece by piece
        states = [(float(p0[j]), float(v0[j]), float(a0[j]))]
        for h, jk in pr:
            p, v, a = states[-1]
            states.append((p + h * (v + h * (0.5 * a + h * jk / 6.0)),
                           v + h * (a + 0.5 * h * jk), a + h * jk))
        last = len(pr)
        p, v, _ = states[-1]
        states[-1] = (p, v, 0.0)                       # coasting: no acceleration
        starts = np.concatenate([[0.0], ends[j]]) if pr else np.zeros(1)
        jerks = np.array([jk for _, jk in pr] + [0.0])
        at = np.clip(np.searchsorted(starts, t[:-1], side="right") - 1, 0, last)
        mid = np.clip(np.searchsorted(starts, mids, side="right") - 1, 0, last)
        for k in range(t.size - 1):
            i = int(at[k])
            p, v, a = states[i]
            jk = float(jerks[i])
            dt = t[k] - starts[i]
            # the exact state at the knot, then the jerk of the piece it starts
            c[k, 0, j] = p + dt * (v + dt * (0.5 * a + dt * jk / 6.0))
            c[k, 1, j] = v + dt * (a + 0.5 * dt * jk)
            c[k, 2, j] = 0.5 * (a + dt * jk)
            c[k, 3, j] = jerks[int(mid[k])] / 6.0
    return PiecewiseCubic._checked(t, c, joint_names=joint_names, kind=kind)


def _joined(parts, joint_names, kind):
    """PiecewiseCubics, each starting at local time 0, played one after the other."""
    times, coeffs, t0 = [0.0], [], 0.0
    for tr in parts:
        for end, c in zip((tr.times[1:] - tr.times[0] + t0).tolist(), tr.coeffs):
            if end > times[-1]:             # a piece below one ulp of t0 vanishes
                times.append(end)
                coeffs.append(c)
        t0 += tr.duration
    return PiecewiseCubic(np.array(times), np.array(coeffs), joint_names=joint_names,
                          kind=kind)


def plan_jerk_brake(state, max_acceleration: ArrayLike, max_jerk: ArrayLike, *,
                    joint_names=None) -> PiecewiseCubic:
    """Each joint brakes from the state (position, velocity, acceleration) to rest at
    zero acceleration as fast as its max_acceleration and max_jerk allow
    (:func:`_brake_pieces`); the ones that stop first wait there.  The jerk-limited stop."""
    if not isinstance(state, State):
        raise InputError("expected a State", key="state", value=describe(state),
                         expected="a trajgen.live.State")
    J = np.asarray(state.position).size
    p0, v0 = _state_arrays(state, J)
    a0 = real_array(state.acceleration, "state.acceleration").reshape(-1)
    amax = per_joint_limit(max_acceleration, J, "max_acceleration", "rad/s^2")
    jmax = per_joint_limit(max_jerk, J, "max_jerk", "rad/s^3")
    profiles = [_brake_pieces(float(v0[j]), float(a0[j]), float(amax[j]), float(jmax[j]))
                for j in range(J)]
    T = max([sum(h for h, _ in pr) for pr in profiles] + [1e-6])
    return _jerk_pieces_to_cubic(p0, v0, a0, profiles, T, joint_names, kind="stop")


def _segment_to(p1, v1, goal, vmax, amax, jmax, min_T, joint_names):
    """The zero-acceleration S-curve segment (:mod:`trajgen.scurve`) from p1 moving at
    v1 (toward the goal in every moving joint) to ``goal`` at rest, lasting at least
    min_T: a PiecewiseCubic, or None where some joint would have to reverse."""
    if np.array_equal(p1, goal) and not np.any(v1):
        c = np.zeros((1, 4, p1.size))
        c[0, 0] = goal
        return PiecewiseCubic([0.0, max(min_T, 1e-6)], c, joint_names=joint_names,
                              kind="hold")
    plan = plan_jerk_limited_from(np.vstack([p1, goal]), v1, vmax, amax, jmax,
                                  min_durations=np.array([min_T]), joint_names=joint_names)
    return None if plan is None else plan.trajectory


def plan_to_goal_jerk(state, goal: ArrayLike, max_velocity: ArrayLike,
                      max_acceleration: ArrayLike, max_jerk: ArrayLike,
                      lower: ArrayLike | None = None, upper: ArrayLike | None = None, *,
                      duration: float | None = None, late_ok: bool = False,
                      joint_names=None) -> PiecewiseCubic:
    """A jerk-limited move from a commanded state (position, velocity, acceleration) to
    a goal at rest, C2 from the state on.

    Direct where it can be: every joint ramps its acceleration to zero at max_jerk
    (together: the others coast at zero acceleration until the slowest ramp ends), then
    one S-curve segment of :mod:`trajgen.scurve` from that speed to the goal at rest,
    synchronised across joints.  Where a joint's velocity then points away from its goal,
    the goal is within its braking distance, or the direct move leaves a joint limit:
    every joint first brakes to rest (:func:`plan_jerk_brake`), then a synchronised
    rest-to-rest S-curve to the goal.  duration: s, the whole move lasts at least that
    (the last segment is slowed); None: as fast as this construction allows.  A duration
    too short for the limits is refused, or (``late_ok``) the fastest move is returned
    (planned once: a followed target asks for its arrival time and takes what it gets).
    Refused where even the brake-first move leaves a joint limit."""
    g, p0, d, v0, vmax, amax = _goal_arguments(state, goal, max_velocity,
                                               max_acceleration)
    J = g.size
    jmax = per_joint_limit(max_jerk, J, "max_jerk", "rad/s^3")
    a0 = (np.zeros(J) if not isinstance(state, State) else
          real_array(state.acceleration, "state.acceleration").reshape(-1))
    if duration is not None:
        duration = real_number(duration, "duration", low=0.0, high=1e6,
                               expected="seconds, finite and >= 0")
    st = State(p0, v0, a0)
    candidates = []
    # direct: ramp the acceleration to zero, then one segment
    ramps = [_ramp_pieces(float(a0[j]), float(jmax[j])) for j in range(J)]
    tau = max([sum(h for h, _ in pr) for pr in ramps] + [0.0])
    first = (_jerk_pieces_to_cubic(p0, v0, a0, ramps, tau, joint_names, "move_to")
             if tau > 0.0 else None)
    p1 = p0 if first is None else first(first.t_end)
    v1 = v0 + a0 * np.abs(a0) / (2.0 * jmax)
    rest = duration - tau if duration is not None else 0.0
    seg = _segment_to(p1, v1, g, vmax, amax, jmax, rest, joint_names)
    if seg is not None:
        candidates.append([first, seg] if first is not None else [seg])
    # brake first
    brake = plan_jerk_brake(st, amax, jmax, joint_names=joint_names)
    stop = brake(brake.t_end)
    rest = duration - brake.duration if duration is not None else 0.0
    seg = _segment_to(stop, np.zeros(J), g, vmax, amax, jmax, rest, joint_names)
    candidates.append([brake, seg])
    best, late, reason = None, None, ""
    for parts in candidates:
        traj = _joined(parts, joint_names, "move_to")
        too_late = duration is not None and traj.duration > duration * (1.0 + 1e-9) + 1e-9
        if too_late and not late_ok:
            continue                                 # cannot make it in that time
        bad = (_position_breach(traj, lower, upper)
               if lower is not None or upper is not None else "")
        if bad:
            reason = bad
            continue
        if too_late:
            # too slow to be on time: then at its least time (no segment was stretched)
            if late is None or traj.duration < late.duration:
                late = traj
        elif best is None or traj.duration < best.duration:
            best = traj
    if best is None and late is not None:
        return late
    if best is None:
        if reason:
            raise Refused(reason, kind="move_to")
        least = min(_joined(parts, joint_names, "move_to").duration for parts in candidates)
        raise InputError("too short for the limits", key="duration", value=duration,
                         expected=f">= {least:.6g} s (the least time from this state)")
    return best


# ---------------------------------------------------------------------------- timeline
@dataclass(frozen=True)
class _Limits:
    """What a live trajectory plans with, as its planning process gets it (picklable,
    sent once): joint names, (J,) lower, upper (rad), max_velocity (rad/s),
    max_acceleration (rad/s^2) and planning_jerk (rad/s^3, or None)."""

    joint_names: tuple
    lower: np.ndarray
    upper: np.ndarray
    max_velocity: np.ndarray
    max_acceleration: np.ndarray
    planning_jerk: np.ndarray | None

    @property
    def n_joints(self) -> int:
        return len(self.joint_names)


def _planning_copy(limits: _Limits, rate_hz, lookahead_s, follow_delay_s, follow_gap_s):
    """The planner a planning process holds: a live trajectory with the same limits and
    options (its timeline unused: :meth:`LiveTrajectory.plan_change` reads none)."""
    start = np.clip(np.zeros(limits.n_joints), limits.lower, limits.upper)
    return LiveTrajectory(limits, rate_hz, start, lookahead_s=lookahead_s,
                          follow_delay_s=follow_delay_s, follow_gap_s=follow_gap_s)


@dataclass(frozen=True)
class _Piece:
    start: int                 # the tick of local time 0
    traj: PiecewiseCubic
    kind: str
    end_tick: float            # start + duration * rate: where it comes to rest (inf: never)


class LiveTrajectory:
    """A trajectory that changes while it streams; see the module docstring.

    robot: limits and joint names.  rate_hz: tick k's setpoint is at time k / rate_hz.
    start: (J,) rad, at rest.  lookahead_s: a change arriving when the stream is at tick
    ``last_tick`` takes effect at the switch tick last_tick + max(1, ceil(lookahead_s rate_hz)),
    planned from the commanded state there; default :data:`DEFAULT_LOOKAHEAD_S`.
    follow_delay_s: a followed target is reached this long after it was sent.
    follow_gap_s: with no target for this long the arm has braked to rest.  clock: returns
    the tick the stream is at now (realtime streaming may be ahead of the last setpoint
    asked for); default: :attr:`last_tick`.

    ``setpoint(tick)`` is called by the streaming thread once per tick; every other method
    may be called from any thread.  Planning runs outside the lock, so the stream never
    waits for it; a plan whose switch tick has passed when it is proven is redone from a
    later tick (``Switch.delayed``).
    """

    def __init__(self, robot: Robot, rate_hz: float, start: ArrayLike, *,
                 lookahead_s: float = DEFAULT_LOOKAHEAD_S,
                 follow_delay_s: float = DEFAULT_FOLLOW_DELAY_S,
                 follow_gap_s: float = DEFAULT_FOLLOW_GAP_S,
                 clock: Callable[[], int] | None = None):
        if not all(hasattr(robot, n) for n in ("lower", "upper", "max_velocity",
                                                "max_acceleration", "joint_names")):
            raise InputError("expected a Robot", key="robot", value=type(robot).__name__,
                             expected="a trajgen.Robot (load_robot)")
        self.robot = robot
        self.J = robot.n_joints
        self.lower, self.upper = robot.lower, robot.upper
        self.vmax, self.amax = robot.max_velocity, robot.max_acceleration
        #: (J,) jerk limits (Robot.planning_jerk) where the robot bounds jerk or
        #: acceleration jumps on any joint: every change is then jerk-limited and C2
        #: (see :func:`plan_to_goal_jerk`); else None.
        jerk = getattr(robot, "planning_jerk", None)
        self.jmax = None if jerk is None else np.asarray(jerk, dtype=float)
        self.joint_names = robot.joint_names
        self.rate = real_number(rate_hz, "rate_hz", low=0.0, high=1e5, open_low=True,
                                expected="a rate in (0, 100000] Hz")
        self.lookahead_s = check_lookahead(lookahead_s)
        self.follow_delay_s = real_number(follow_delay_s, "follow_delay_s", low=0.0,
                                          high=10.0, expected="seconds in [0, 10]")
        self.follow_gap_s = real_number(follow_gap_s, "follow_gap_s", low=0.0, high=60.0,
                                        open_low=True, expected="seconds in (0, 60]")
        if clock is not None and not callable(clock):
            raise InputError("must be callable", key="clock", value=describe(clock),
                             expected="a function returning the current tick")
        self._clock = clock
        # at least one tick: the tick the stream is on may already be on its way out
        self.lookahead_ticks = max(1, int(math.ceil(self.lookahead_s * self.rate - 1e-9)))
        p = self._positions(start, "start")
        hold = np.zeros((1, 4, self.J))
        hold[0, 0] = p
        self._lock = threading.Lock()
        self._pieces: list[_Piece] = [_Piece(0, PiecewiseCubic(
            [0.0, 1.0], hold, joint_names=self.joint_names, kind="hold"), "hold", 0.0)]
        self._last_tick = -1
        #: [(J,) rad/s^3, (J,) rad/s^2]: the largest |jerk| and acceleration jump of the
        #: pieces already forgotten (see :meth:`sent_jerk`)
        self._sent = [np.zeros(self.J), np.zeros(self.J)]
        self._version = 0
        #: the latest switch tick of a change but an append: no later change switches
        #: before it (one planned again for a later tick looks further ahead than the
        #: changes after it, which would otherwise undo it unseen)
        self._last_switch = -1
        #: every switch, refusal and stop as it came: (tick, kind, accepted, note); a
        #: change may switch earlier than one accepted before it (an append waits for
        #: the tail), so :func:`trajgen.log.in_tick_order` gives the timeline
        self.events: list = []
        self._follow: dict | None = None
        #: why no change is taken any more (see :meth:`brake_from`), or None
        self._closed: str | None = None
        #: Seconds each accepted change spent planning and proving (for the benchmark).
        self.plan_seconds: list[float] = []
        #: Plans made (replans included) in the planning process ("process"), in this
        #: one for want of it ("here": none started, starting, not answering) and brakes,
        #: always here ("brakes").
        self.plan_calls = {"process": 0, "here": 0, "brakes": 0}
        self._worker: PlanningProcess | None = None
        #: ``check(traj) -> str | None``: a planned change's breach of the backend's
        #: feed-forward bounds (:meth:`trajgen.feedforward.Feedforward.piece_breach`), a
        #: refusal of the change; None: none checked
        self.feedforward_check = None

    # ------------------------------------------------------------------ sampling
    @property
    def last_tick(self) -> int:
        """The last tick setpoint() was asked for (-1 before the first)."""
        return self._last_tick

    def setpoint(self, tick: int) -> State:
        """The commanded state at ``tick`` (ticks increasing; ticks may be skipped)."""
        with self._lock:
            if tick > self._last_tick:
                self._last_tick = int(tick)
            piece = self._piece_at(tick)
            # Forget what no later tick can need (the piece before the active one), once
            # what it sent is counted.
            while len(self._pieces) > 1 and self._pieces[1].start <= self._last_tick:
                self._count_sent(self._pieces[0], self._pieces[1], self._sent)
                self._pieces.pop(0)
            return self._eval(piece, tick)

    def sent_jerk(self) -> tuple[dict[str, float], dict[str, float]]:
        """The largest |jerk| (rad/s^3) and acceleration jump (rad/s^2) per joint of what
        was streamed up to :attr:`last_tick`, exact from the pieces (as
        :func:`trajgen.stream.sent_jerk` for a run): 6 c3 of each segment a tick was
        sampled in, the jumps at the knots crossed, at each switch (the new plan's
        starting acceleration against the old one's there) and where a piece came to
        rest."""
        with self._lock:
            sent = [a.copy() for a in self._sent]
            if self._last_tick >= 0:
                self._count_sent(self._pieces[0], None, sent)
            return ({n: float(x) for n, x in zip(self.joint_names, sent[0])},
                    {n: float(x) for n, x in zip(self.joint_names, sent[1])})

    def _count_sent(self, piece: _Piece, successor: _Piece | None, sent) -> None:
        """Add what ``piece`` sent, from its start tick up to the tick before
        ``successor`` starts (None: up to last_tick), to ``sent`` [(J,) jerk, (J,) jump]."""
        last = (successor.start if successor is not None else self._last_tick + 1) - 1
        if last < piece.start:
            return
        jerk, jump = sent
        j, a = reached_maxima(piece.traj, (last - piece.start) / self.rate)
        np.maximum(jerk, j, out=jerk)
        np.maximum(jump, a, out=jump)
        if successor is not None:
            before = self._eval(piece, successor.start).acceleration
            after = self._eval(successor, successor.start).acceleration
            np.maximum(jump, np.abs(after - before), out=jump)

    def state(self, tick: int | None = None) -> State:
        """The commanded state at ``tick`` (default: the last tick asked for, or 0)."""
        with self._lock:
            return self._state(max(self._last_tick, 0) if tick is None else int(tick))

    @property
    def moving(self) -> bool:
        """True while not at rest at last_tick or a plan still lies ahead."""
        with self._lock:
            k = max(self._last_tick, 0)
            if np.any(self._state(k).velocity != 0.0):
                return True
            # A plan ahead that moves (a hold or a stop at rest does not).
            return any((pc.start > k or pc.end_tick > k) and np.any(pc.traj.coeffs[:, 1:])
                       for pc in self._pieces)

    def _piece_at(self, tick) -> _Piece:
        found = self._pieces[0]
        for pc in self._pieces:
            if pc.start <= tick:
                found = pc
            else:
                break
        return found

    def _eval(self, piece: _Piece, tick) -> State:
        t = (tick - piece.start) / self.rate
        tr = piece.traj
        if t >= tr.t_end:
            p = tr(tr.t_end)
            z = np.zeros(self.J)
            return State(p, z, z.copy())
        t = max(t, 0.0)
        return State(tr(t), tr(t, 1), tr(t, 2))

    def _state(self, tick) -> State:
        return self._eval(self._piece_at(tick), tick)

    def _now(self) -> int:
        if self._clock is not None:
            return max(int(self._clock()), self._last_tick)
        return self._last_tick

    # ------------------------------------------------------------------ validation
    def current_goal(self) -> np.ndarray:
        """(J,) rad where the motion is going: the latest target while following, else
        where the last plan comes to rest.  A ``{joint: rad}`` target that leaves joints
        out holds them here."""
        with self._lock:
            if self._follow is not None and self._follow.get("targets"):
                return np.array(self._follow["targets"][-1][1], dtype=float)
            last = self._pieces[-1]
            return np.asarray(last.traj(last.traj.t_end), dtype=float).copy()

    def _positions(self, value, key, hold=None) -> np.ndarray:
        """(J,) rad from a sequence in joint order or a ``{joint: rad}`` dict; a dict that
        leaves joints out takes them from ``hold`` (J,) (None: every joint is needed), as
        a motion file's keyframe holds the joints it leaves out."""
        if isinstance(value, dict):
            unknown = [k for k in value if k not in self.joint_names]
            if unknown:
                raise InputError("unknown joint", key=key, value=unknown[0],
                                 expected=f"one of {list(self.joint_names)}")
            missing = [n for n in self.joint_names if n not in value]
            if missing and hold is None:
                raise InputError("missing joint", key=key, value=missing[0],
                                 expected=f"every joint of {list(self.joint_names)}")
            arr = np.empty(self.J) if hold is None else np.array(hold, dtype=float)
            for i, n in enumerate(self.joint_names):
                if n in value:
                    arr[i] = real_number(value[n], f"{key}.{n}")
            value = arr
        p = real_array(value, key)
        if p.ndim != 1 or p.size != self.J:
            raise InputError("wrong number of joints", key=key, value=describe(value),
                             expected=f"{self.J} positions (rad), one per joint, or "
                                      f"{{joint: rad}} naming some of {list(self.joint_names)}")
        out = (p < self.lower) | (p > self.upper)
        if out.any():
            j = int(np.flatnonzero(out)[0])
            raise InputError("outside the joint limits", key=f"{key}[{j}]",
                             value=float(p[j]),
                             expected=f"within [{self.lower[j]:g}, {self.upper[j]:g}] rad "
                                      f"(joint {self.joint_names[j]})")
        return p.copy()

    def _keyframes(self, keyframes, key="keyframes"):
        """(times [s or None], (K, J) rad) of a list of (time or None, positions) pairs or
        {"time" (optional), "positions"} objects; a positions object naming some joints
        holds the others where the keyframe before leaves them (the first: at the
        current goal)."""
        if isinstance(keyframes, (str, bytes, dict)) or not hasattr(keyframes, "__len__"):
            raise InputError("must be a list of (time or None, positions)", key=key,
                             value=describe(keyframes), expected="[(t, q), ...]")
        if len(keyframes) == 0:
            raise InputError("needs at least one keyframe", key=key, value=0,
                             expected=">= 1 keyframe")
        times, pos = [], []
        hold = self.current_goal()
        for i, kf in enumerate(keyframes):
            at = f"{key}[{i}]"
            if isinstance(kf, dict):
                extra = [k for k in kf if k not in ("time", "positions")]
                if extra:
                    raise InputError("unknown keyframe key", key=at, value=extra[0],
                                     expected="time, positions")
                if "positions" not in kf:
                    raise InputError("a keyframe needs positions", key=at,
                                     value=describe(kf), expected="{time (optional), positions}")
                t, q = kf.get("time"), kf["positions"]
            else:
                try:
                    t, q = kf
                except (TypeError, ValueError):
                    raise InputError("must be a pair (time or None, positions)",
                                     key=at, value=describe(kf),
                                     expected="(t, q)") from None
            if t is not None:
                t = real_number(t, f"{at}.time", low=0.0, high=1e6, open_low=True,
                                expected="seconds > 0, or None (timed by the limits)")
            times.append(t)
            hold = self._positions(q, f"{at}.positions", hold)
            pos.append(hold)
        prev = 0.0
        for i, t in enumerate(times):
            if t is not None:
                if t <= prev:
                    raise InputError("keyframe times must increase", key=f"{key}[{i}].time",
                                     value=t, expected=f"> {prev:g} s")
                prev = t
        return times, np.array(pos)

    def _checked(self, kind, parse):
        """``parse()``: a change's arguments validated; bad input is a refusal event too
        (every refused change is counted and logged, whatever refused it)."""
        try:
            return parse()
        except InputError as exc:
            self.record_refusal(kind, str(exc))
            raise

    # ------------------------------------------------------------------ the changes
    def move_to(self, positions, duration=None) -> Switch:
        """Go to ``positions`` (J,) rad (or {joint: rad}) and stop there, from the state
        at the switch tick: the synchronised time-optimal move (:func:`plan_to_goal`), or
        one lasting ``duration`` s (refused if shorter than the limits allow)."""
        def parse():
            goal = self._positions(positions, "positions", self.current_goal())
            if duration is None:
                return goal, None
            return goal, real_number(duration, "duration", low=0.0, high=1e6, open_low=True,
                                     expected="seconds > 0, or None (as fast as allowed)")
        goal, duration = self._checked("move_to", parse)
        return self._change("move_to", "_move_plan", (goal, duration))

    def replace(self, keyframes) -> Switch:
        """From the switch tick on, go through ``keyframes`` [(time or None, (J,) rad),
        ...] and stop at the last; times count from the switch tick, None is timed by the
        limits.  Starts from the commanded state there: position and velocity continuous,
        acceleration within limits.  One untimed keyframe is :meth:`move_to`."""
        times, pos = self._checked("replace", lambda: self._keyframes(keyframes))
        return self._change("replace", "_keyframes_plan", (times, pos, "replace"))

    def append(self, keyframes) -> Switch:
        """Extend the tail: after the current plan comes to rest, go through
        ``keyframes`` (times count from the end of the current tail; None: by the
        limits).  A tail already ended starts at the switch tick."""
        times, pos = self._checked("append", lambda: self._keyframes(keyframes))
        return self._change("append", "_keyframes_plan", (times, pos, "append"), append=True)

    def stop(self) -> Switch:
        """Brake to rest within the limits along the current direction of motion (all
        joints in proportion, a straight line: :func:`plan_stop`); if that line would
        leave a joint limit, each joint brakes at its own max_acceleration instead (always
        within the limits from a proven state).  Ends any follow."""
        return self._change("stop", "_brake_plan")

    def _brake_plan(self, state):
        """(the brake to rest from ``state``, its note): see :meth:`stop`."""
        if self.jmax is not None:
            return (plan_jerk_brake(state, self.amax, self.jmax, joint_names=self.joint_names),
                    "jerk-limited brake, each joint as fast as its limits allow")
        traj = plan_stop(state, self.vmax, self.amax, joint_names=self.joint_names)
        note = "straight-line brake"
        if _position_breach(traj, self.lower, self.upper):
            traj = plan_brake(state, self.amax, joint_names=self.joint_names)
            note = "per-joint brake: the straight line would leave a joint limit"
        return traj, note

    def brake_from(self, state: State, tick: int, why: str) -> Switch:
        """The last change: from ``tick`` on, brake to rest from ``state`` (what was sent
        last, resumed after a stall of the stream: ``tick`` is then its time 0), proven as
        :meth:`stop`; every later change is refused with ``why``.  Raises Refused when the
        brake cannot be proven (the caller holds instead)."""
        traj, note, _ = self._plan("stop", "_brake_plan", state, ())
        with self._lock:
            self._commit(int(tick), traj, "stop")
            self._follow = None
            self._closed = " ".join(str(why).split())
        note = f"{self._closed}: {note}"
        self.record("stop", True, note, tick)
        return Switch("stop", int(tick), False, note, traj.duration)

    def follow(self, positions, stamp=None) -> Switch:
        """One target of a stream: reached ``follow_delay_s`` after it was sent (its
        ``stamp`` s on the sender's clock, mapped to ours by the smallest seen offset, or
        its arrival), arriving with the stream's velocity (the slope from the previous
        target), then coasting until ``follow_gap_s`` after it and braking to rest, so a
        stream that stops ends at rest with no timer.  A target too fast to meet in time
        is reached as fast as the limits allow (at rest) and the lag is reported."""
        def parse():
            try:
                goal = self._positions(positions, "positions", self.current_goal())
            except InputError as e:
                if "outside the joint limits" not in e.problem:
                    raise
                raise Refused(f"target outside the joint limits (never clipped): {e}",
                              kind="follow") from None
            if stamp is None:
                return goal, None
            return goal, real_number(stamp, "stamp", expected="the sender's clock, s, finite")
        try:
            follow = self._checked("follow", parse)
        except Refused as e:
            raise self._refuse("follow", None, e.reason) from None
        return self._change("follow", None, follow=follow)

    def _move_plan(self, state, goal, duration):
        """(the move of :meth:`move_to` from ``state``, its note)."""
        return self._goal_plan(state, goal, duration, "move_to"), ""

    def _keyframes_plan(self, state, times, pos, kind):
        """(the plan of :meth:`replace` or :meth:`append` from ``state``, its note)."""
        return self._keyframe_plan(state, times, pos, kind), ""

    # ------------------------------------------------------------------ planning
    def start_planning_process(self, **options) -> PlanningProcess:
        """Plan and prove every change but a brake in a planning process from now on
        (:mod:`trajgen.planning_process`; the limits and options are sent once), so that
        planning never holds this process's GIL from the streaming thread.  While it
        starts, and whenever it cannot answer (it ended, or did not answer within its
        timeout: an event of kind :data:`PLANNER` each time that changes), changes are
        planned here instead, with the same result bit for bit.  Ends with
        :meth:`close`.  ``options``: for :class:`~trajgen.planning_process.PlanningProcess`
        (``timeout_s``, ``nice``).  Returns the process (started once)."""
        if self._worker is None:
            limits = _Limits(tuple(self.joint_names), self.lower, self.upper, self.vmax,
                             self.amax, self.jmax)
            self._worker = PlanningProcess(
                _planning_copy, (limits, self.rate, self.lookahead_s, self.follow_delay_s,
                                 self.follow_gap_s),
                notify=lambda answering, note: self.record(PLANNER, answering, note),
                **options)
        return self._worker

    @property
    def planning_process(self) -> PlanningProcess | None:
        """The planning process (None: every change is planned in this process)."""
        return self._worker

    def planning_summary(self) -> dict:
        """Where the changes were planned: {"process": plans made in the planning
        process, "here": in this one for want of it, "brakes": brakes (always here),
        "pid": the planning process's (None: none started), "cpu_s": its CPU time (s) as
        of its last answer}."""
        worker = self._worker
        return {**self.plan_calls, "pid": None if worker is None else worker.pid,
                "cpu_s": 0.0 if worker is None else round(float(worker.cpu_s), 6)}

    def close(self) -> None:
        """End the planning process, if any (changes are planned here after it)."""
        if self._worker is not None:
            self._worker.close()

    def plan_change(self, kind: str, how: str, state: State, args: tuple = ()):
        """Plan one change from its switch state and prove it: ``how`` names the planning
        method, called as ``how(state, *args)`` (``_move_plan``, ``_keyframes_plan``,
        ``_brake_plan``, ``_follow_plan``, ``_jerk_follow_plan``), and its plan passes
        the exact check (:meth:`_prove`) or is refused.  Returns (the plan, a
        PiecewiseCubic from local time 0 at ``state``; its note; the follow state or
        None); raises Refused or InputError.  What the planning process runs, on its
        copy of this trajectory's limits: the result is the same in either process."""
        out = getattr(self, how)(state, *args)
        traj, note, fstate = out if len(out) == 3 else (out[0], out[1], None)
        self._prove(traj, state, kind)
        return traj, note, fstate

    def _plan(self, kind, how, state, args):
        """:meth:`plan_change`, in the planning process where it answers, else here."""
        if how in _PLANNED_HERE:
            self.plan_calls["brakes"] += 1
        else:
            worker = self._worker
            if worker is not None:
                try:
                    out = worker.call("plan_change", kind, how, state, args)
                except Unavailable:
                    pass                       # reported by the process when it changed
                except TrajgenError:
                    self.plan_calls["process"] += 1        # planned there and refused
                    raise
                else:
                    self.plan_calls["process"] += 1
                    return out
            self.plan_calls["here"] += 1
        return self.plan_change(kind, how, state, args)

    # ------------------------------------------------------------------ machinery
    def _change(self, kind, how, args=(), *, append=False, follow=None):
        """Plan ``how(state, *args)`` (a planning method's name, see :meth:`plan_change`)
        from the state at the switch tick, prove it and commit it there, replanning from
        a later tick if the stream got there first (looking further ahead: half as much
        again as the plan that missed took, so a machine slower than the look-ahead costs
        one replan, not every try and a refusal); a follow target plans itself."""
        replans = 0
        delayed_note = ""
        ahead = self.lookahead_ticks
        while True:
            with self._lock:
                now = self._now()
                switch = max(now + ahead, self._last_switch)
                version = self._version
                if append:
                    tail = self._pieces[-1]
                    if self._follow is not None and tail.end_tick > switch:
                        # a follow stream that has braked to rest is over: append then
                        raise self._refuse(kind, switch, "append while following: stop "
                                           "or move_to first")
                    switch = max(switch, int(math.ceil(tail.end_tick - 1e-9)))
                state = self._state(switch)
                follow_state = dict(self._follow) if self._follow else None
            if follow is not None:
                how = "_jerk_follow_plan" if self.jmax is not None else "_follow_plan"
                args = (switch, follow, follow_state, self._now())
            t0 = _time.perf_counter()
            try:
                traj, note, fstate = self._plan(kind, how, state, args)
            except Refused as e:
                raise self._refuse(kind, switch, e.reason) from None
            except InputError as e:
                raise self._refuse(kind, switch, str(e)) from None
            check = self.feedforward_check
            breach = None if check is None or kind == "follow" else check(traj)
            if breach is not None:
                raise self._refuse(kind, switch, breach)
            elapsed = _time.perf_counter() - t0
            with self._lock:
                closed = self._closed
                if closed is None and self._version == version and self._now() < switch:
                    self._commit(switch, traj, kind, append)
                    # any other change ends a follow stream (an append only comes
                    # once it has ended)
                    self._follow = fstate if follow is not None else None
                    self.plan_seconds.append(elapsed)
                    delayed = replans > 0
                    full = "; ".join(x for x in (delayed_note, note) if x)
                    self.record(kind, True, full, switch)
                    dur = traj.duration if kind != "follow" else math.inf
                    return Switch(kind, switch, delayed, full, dur)
                passed = self._now() >= switch
                took = self._now() - now
            if closed is not None:
                raise self._refuse(kind, switch, closed)
            if passed:
                ahead = min(max(ahead, int(math.ceil(1.5 * took))),
                            max(self.lookahead_ticks, int(MAX_LOOKAHEAD_S * self.rate)))
            replans += 1
            delayed_note = (f"delayed: planning took {elapsed * 1e3:.2f} ms, past the "
                            f"switch tick {switch}" if passed else
                            "delayed: another change took effect first")
            if replans > _MAX_REPLANS:
                raise self._refuse(kind, switch, "could not plan ahead of the stream "
                                   f"after {_MAX_REPLANS} tries ({delayed_note})")

    def record(self, kind: str, accepted: bool, note: str, tick: int | None = None) -> None:
        """Add an event to :attr:`events` at ``tick`` (None: the tick a change arriving
        now would switch at); the note on one line."""
        if tick is None:
            tick = self._now() + self.lookahead_ticks
        self.events.append((int(tick), str(kind), bool(accepted), " ".join(str(note).split())))

    def record_refusal(self, kind: str, note: str, tick: int | None = None) -> None:
        """Add a refused change (or a refused command) to :attr:`events`."""
        self.record(kind, False, note, tick)

    def _refuse(self, kind, tick, reason) -> Refused:
        self.record_refusal(kind, reason, tick)       # list.append is atomic
        return Refused(reason, kind=kind)

    def _commit(self, switch, traj, kind, append=False):
        kept = [pc for pc in self._pieces if pc.start < switch]
        if not kept:
            kept = self._pieces[:1]
        kept.append(_Piece(switch, traj, kind, switch + traj.duration * self.rate
                           if kind != "follow" else switch + traj.duration * self.rate))
        self._pieces = kept
        self._version += 1
        if not append:
            self._last_switch = max(self._last_switch, switch)

    def _prove(self, traj, state, kind):
        """The exact check: joint limits, velocity, acceleration, and no velocity jump
        inside; the start must be the switch state (position and velocity).  With jerk
        limits also the jerk and no acceleration jump inside, and the start's
        acceleration must be the state's."""
        jerk = self.jmax is not None
        report = check_trajectory(traj, self.lower, self.upper, self.vmax, self.amax,
                                  brackets=False, max_jerk=self.jmax,
                                  max_acceleration_jump=0.0 if jerk else None)
        t0 = traj.t0
        for v in report.hard:
            if v.kind in ("velocity_jump", "acceleration_jump") and v.time == t0:
                continue                         # the start: continuity is checked below
            raise Refused(f"{v.kind} limit: joint {v.joint} reaches {v.value:.6g} at "
                          f"t = {v.time - t0:.4g} s after the switch, beyond {v.bound:.6g}",
                          kind=kind)
        p0, v0 = traj(t0), traj(t0, 1)
        pairs = [("position", p0, state.position), ("velocity", v0, state.velocity)]
        if jerk:
            pairs.append(("acceleration", traj(t0, 2), state.acceleration))
        for name, new, old in pairs:
            gap = np.abs(new - old)
            if np.any(gap > SWITCH_TOLERANCE * (1.0 + np.abs(old))):
                j = int(np.argmax(gap))
                raise Refused(f"the plan does not start at the switch state: {name} of "
                              f"joint {self.joint_names[j]} off by {gap[j]:.3g}", kind=kind)

    def _goal_plan(self, state, goal, duration, kind, late_ok=False):
        try:
            if self.jmax is not None:
                return plan_to_goal_jerk(state, goal, self.vmax, self.amax, self.jmax,
                                         self.lower, self.upper, duration=duration,
                                         late_ok=late_ok, joint_names=self.joint_names)
            return plan_to_goal(state, goal, self.vmax, self.amax, self.lower, self.upper,
                                duration=duration, joint_names=self.joint_names)
        except Refused as e:
            raise Refused(e.reason, kind=kind) from None

    def _keyframe_plan(self, state, times, pos, kind):
        """Hermite through [switch state, keyframes]: the first tangent is the state's
        velocity, inner ones Catmull-Rom from the timed neighbours, the last zero.
        Untimed keyframes are timed by the limits (plan_times on the waypoints) and the
        segments that break a limit are stretched until the exact checker passes."""
        if len(pos) == 1 and times[0] is None:
            return self._goal_plan(state, pos[0], None, kind)
        if len(pos) == 1:
            return self._goal_plan(state, pos[0], times[0], kind)
        if self.jmax is not None:
            return self._jerk_keyframe_plan(state, times, pos, kind)
        p = np.vstack([state.position[None], pos])
        free = [t is None for t in times]
        if any(free):
            # Rest-to-rest cubic durations per segment: the start of the search.
            h_guess = rest_to_rest_duration(np.diff(p, axis=0), self.vmax, self.amax)
            # The first segment also needs the time to turn the state's velocity.
            h_guess[0] = max(h_guess[0], least_time(state, pos[0], self.vmax, self.amax))
        t_abs = []
        prev = 0.0
        for i, t in enumerate(times):
            if t is None:
                t = prev + float(h_guess[i])
            elif t <= prev:
                raise Refused(f"keyframe {i} at {t:g} s comes before the untimed ones "
                              f"before it can reach ({prev:.4g} s)", kind=kind)
            t_abs.append(t)
            prev = t
        tt = np.array([0.0] + t_abs)
        if not any(free):
            return self._hermite(tt, p, state.velocity)
        for round_ in range(24):
            traj = self._hermite(tt, p, state.velocity)
            ratio = self._segment_ratios(traj, tt)
            worst = float(ratio.max())
            if worst <= 1.0:
                if _position_breach(traj, self.lower, self.upper):
                    break                        # swings past a joint limit: stop at each
                return traj
            h = np.diff(tt)
            # First the segments that break a limit, each by its own factor; then (the
            # tangents couple neighbours) every untimed segment by the worst factor.
            grow = np.minimum(ratio * 1.01, 2.0) if round_ < 8 else \
                np.full(h.size, min(worst * 1.01, 2.0))
            h = np.where(np.array(free) & (grow > 1.0), h * np.maximum(grow, 1.0), h)
            tt = np.concatenate([[0.0], np.cumsum(h)])
        # Not proven by stretching, or past a joint limit: stop at every keyframe instead
        # (always within the limits from a state that can brake within them).
        return self._chain(state, pos, kind)

    def _jerk_keyframe_plan(self, state, times, pos, kind):
        """Jerk-limited through keyframes: the acceleration ramped to zero (as
        :func:`plan_to_goal_jerk`), then the jerk-limited plan of
        :func:`trajgen.timing.plan` through the keyframes starting at that speed; where a
        joint's velocity points away from its first keyframe (or the plan cannot keep the
        speed, or leaves a joint limit), brake to rest first and plan from rest.  Timed
        keyframes: their segments are slowed to reach them at their time; one that comes
        too soon for the limits is refused."""
        J, names = self.J, self.joint_names
        a0 = np.asarray(state.acceleration, dtype=float)
        ramps = [_ramp_pieces(float(a0[j]), float(self.jmax[j])) for j in range(J)]
        tau = max([sum(h for h, _ in pr) for pr in ramps] + [0.0])
        first = (_jerk_pieces_to_cubic(state.position, state.velocity, a0, ramps, tau,
                                       names, kind) if tau > 0.0 else None)
        starts = []
        if first is not None:
            starts.append((first, first(first.t_end),
                           state.velocity + a0 * np.abs(a0) / (2.0 * self.jmax)))
        else:
            starts.append((None, state.position, state.velocity))
        brake = plan_jerk_brake(state, self.amax, self.jmax, joint_names=names)
        starts.append((brake, brake(brake.t_end), np.zeros(J)))
        reason = "no jerk-limited plan through the keyframes from this state"
        for lead, p1, v1 in starts:
            t_lead = 0.0 if lead is None else lead.duration
            plan = self._timed_through(p1, v1, pos, times, t_lead, kind)
            if plan is None:
                continue
            traj = _joined([lead, plan] if lead is not None else [plan], names, kind)
            bad = _position_breach(traj, self.lower, self.upper)
            if not bad:
                return traj
            reason = bad
        raise Refused(reason, kind=kind)

    def _timed_through(self, p1, v1, pos, times, t_lead, kind):
        """The jerk-limited plan from p1 moving at v1 (zero acceleration) through the
        keyframes, starting t_lead s after the switch, each timed keyframe reached at its
        time (its segment slowed; refused if it is too soon); None where the start speed
        cannot be kept."""
        p = np.vstack([p1[None], pos])
        keep = np.concatenate([[True], np.any(np.diff(p, axis=0) != 0.0, axis=1)])
        if not keep[1] and p.shape[0] == 2:
            keep[1] = True                          # the one keyframe, even at p1
        if not np.all(keep[1:]):
            # a keyframe repeating the one before: no hold while replanning live
            idx = np.flatnonzero(keep)
            p = p[idx]
            times = [times[i - 1] for i in idx[1:]]
        given = np.array([np.nan if t is None else t - t_lead for t in times])
        min_d = np.zeros(len(times))
        for _ in range(4):
            plan = plan_jerk_limited_from(p, v1, self.vmax, self.amax, self.jmax,
                                          min_durations=min_d, joint_names=self.joint_names)
            if plan is None:
                return None
            at = plan.times[1:]
            late = np.nan_to_num(given - at, nan=0.0)
            if np.all(late <= 1e-9 * (1.0 + np.abs(at))):
                break
            i = int(np.flatnonzero(late > 1e-9 * (1.0 + np.abs(at)))[0])
            min_d[i] = (plan.times[i + 1] - plan.times[i]) + late[i]
        early = np.nan_to_num(at - given, nan=0.0)
        if np.any(np.abs(early) > 1e-6):
            i = int(np.argmax(np.abs(early)))
            raise Refused(f"keyframe {i} at {times[i]:g} s is too soon for the jerk limit "
                          f"(reachable at {at[i] + t_lead:.4g} s at the earliest)", kind=kind)
        return plan.trajectory

    def _jerk_follow_plan(self, state, switch, follow, fstate, arrived):
        """A followed target with jerk limits: the jerk-limited move to the target at
        rest (:func:`plan_to_goal_jerk`), arriving ``follow_delay_s`` after it was sent
        where the limits allow (else as fast as they allow, the lag reported); each new
        target replans from the moving state, so the stream stays C2.  ``arrived``: the
        tick the target arrived at."""
        goal, stamp = follow
        t_switch = switch / self.rate
        if fstate is None:
            fstate = {"offset": None, "targets": [], "lag": 0.0}
        fstate = dict(fstate)
        t_sent = self._sent_time(fstate, arrived / self.rate, stamp)
        want = t_sent + self.follow_delay_s - t_switch
        traj = self._goal_plan(state, goal, want if want > 0.0 else None, "follow",
                               late_ok=True)
        lag = t_switch + traj.duration - t_sent
        fstate["lag"] = lag
        fstate["targets"] = [(t_switch + traj.duration, goal, np.zeros(self.J))]
        note = f"lag {lag:.3f} s"
        if lag > self.follow_delay_s + 1.5 / self.rate:
            note += ": the target is too fast, reached at rest as fast as the limits allow"
        return traj, note, fstate

    def _chain(self, state, pos, kind):
        """Time-optimal moves from the state to each keyframe in turn, at rest at each."""
        parts = []
        st = state
        for q in pos:
            tr = self._goal_plan(st, q, None, kind)
            parts.append(tr)
            st = State(tr(tr.t_end), np.zeros(self.J), np.zeros(self.J))
        times, coeffs, t0 = [0.0], [], 0.0
        for tr in parts:
            times.extend((tr.times[1:] + t0).tolist())
            coeffs.append(tr.coeffs)
            t0 += tr.duration
        return PiecewiseCubic(np.array(times), np.concatenate(coeffs),
                              joint_names=self.joint_names, kind=kind)

    def _hermite(self, tt, p, v0):
        m = np.zeros_like(p)
        if p.shape[0] > 2:
            m[1:-1] = (p[2:] - p[:-2]) / (tt[2:] - tt[:-2])[:, None]
        m[0] = v0
        m[-1] = 0.0
        np.clip(m, -self.vmax, self.vmax, out=m)
        return hermite(tt, p, m, joint_names=self.joint_names)

    def _segment_ratios(self, traj, tt=None):
        """Per segment of traj (a keyframe segment of a Hermite plan), max over joints of peak |v| / vmax and
        sqrt(peak |a| / amax): the stretch factor that would fix it if the shape held.
        The peaks are closed-form (|a| is linear: its ends; |v| quadratic: its ends and
        vertex); the exact checker has the last word."""
        c = traj.coeffs                                            # (S, 4, J)
        h = np.diff(traj.times)[:, None]                           # (S, 1)
        c1, c2, c3 = c[:, 1], c[:, 2], c[:, 3]
        v_end = c1 + (2.0 * c2 + 3.0 * c3 * h) * h
        with np.errstate(divide="ignore", invalid="ignore"):
            s_v = np.where(c3 != 0.0, -c2 / (3.0 * c3), 0.0)
        s_v = np.clip(np.nan_to_num(s_v), 0.0, h)
        v_mid = c1 + (2.0 * c2 + 3.0 * c3 * s_v) * s_v
        v_peak = np.maximum(np.maximum(np.abs(c1), np.abs(v_end)), np.abs(v_mid))
        a_peak = np.maximum(np.abs(2.0 * c2), np.abs(2.0 * c2 + 6.0 * c3 * h))
        ratio = np.maximum(v_peak / self.vmax, np.sqrt(a_peak / self.amax))
        return ratio.max(axis=1)

    # ------------------------------------------------------------------ follow
    def _follow_plan(self, state, switch, follow, fstate, arrived):
        """The plan of one followed target.  The reference is a Hermite spline through
        the targets, each reached ``follow_delay_s`` after it was sent, with a tangent
        fixed when it arrives (the slope of the parabola through the last three targets,
        within max_velocity).  The plan runs from the switch state through the targets
        still ahead (so it is the previous plan until the last of them: a Hermite piece
        between the same ends is the same cubic) to the new one, then coasts at its
        tangent until ``follow_gap_s`` after it was sent and brakes to rest in a straight
        line.  A plan that breaks a limit reaches the new target later (the lag, reported
        and recovered gradually); failing that, it goes there at rest as fast as the
        limits allow.  ``arrived``: the tick the target arrived at."""
        goal, stamp = follow
        t_switch = switch / self.rate
        arrival = arrived / self.rate
        if fstate is None:
            fstate = {"offset": None, "targets": [], "lag": 0.0}
        fstate = dict(fstate)
        t_sent = self._sent_time(fstate, arrival, stamp)
        # Recent targets (t_sent, q) for the tangent; older ones are forgotten.
        recent = [(t, q) for t, q in fstate.get("recent", [])
                  if t < t_sent and t_sent - t < self.follow_gap_s]
        recent = (recent + [(t_sent, goal)])[-3:]
        fstate["recent"] = recent
        v_new = self._tangent(recent)
        min_step = 2.0 / self.rate
        ahead = [(t, q, v) for t, q, v in fstate["targets"] if t > t_switch + min_step]
        interval = t_sent - recent[-2][0] if len(recent) > 1 else self.follow_delay_s
        ahead = ahead[-1:]             # only the previous target: a late arm skips ahead
        options = []
        lags = [max(self.follow_delay_s, fstate["lag"] - 0.03 * interval)]
        if fstate["lag"] > lags[0]:
            lags.append(fstate["lag"])
        if ahead and len(recent) == 3:
            # The previous target's tangent, now that its successor is known: the slope
            # of the parabola through it and its two neighbours (Catmull-Rom's rule).
            (t0, q0), (t1, q1), (t2, q2) = recent
            h1, h2 = max(t1 - t0, 1e-3), max(t2 - t1, 1e-3)
            mid = ((q1 - q0) / h1 * h2 + (q2 - q1) / h2 * h1) / (h1 + h2)
            tr, qr, _ = ahead[-1]
            options.append(([(tr, qr, np.clip(mid, -self.vmax, self.vmax))], lags, 4))
        if ahead:
            options.append((ahead, lags, 4))
        # Straight from the switch state: the catching-up lag, then later and later.
        options.append(([], [lags[0]], _FOLLOW_TRIES))
        last = None
        for keep, try_lags, grow in options:
            t_from = keep[-1][0] if keep else t_switch
            hs = [max(t_sent + lag - t_from, min_step, 0.5 * interval) for lag in try_lags]
            for _ in range(grow):
                hs.append(hs[-1] * (_FOLLOW_GROWTH if not keep else 1.1))
            for h in hs:
                coast = max(0.0, t_sent + self.follow_gap_s - (t_from + h))
                for cs in ((coast, 0.0) if coast > 0.0 else (0.0,)):
                    knots = keep + [(t_from + h, goal, v_new)]
                    traj = self._follow_segment(state, t_switch, knots, cs)
                    if self._segment_ratios(traj, None).max() > 1.0 + 1e-9:
                        continue                 # the closed-form peaks already break one
                    try:
                        self._prove(traj, state, "follow")
                    except Refused as e:
                        last = e
                        continue
                    lag = t_from + h - t_sent
                    fstate["lag"] = lag
                    fstate["targets"] = knots
                    note = f"lag {lag:.3f} s"
                    if lag > self.follow_delay_s + 1.5 / self.rate:
                        note += (": the target is too fast, followed as fast as the "
                                 "limits allow")
                    return traj, note, fstate
        # Still too fast: as fast as the limits allow, to rest at the target.
        traj = plan_to_goal(state, goal, self.vmax, self.amax, self.lower, self.upper,
                            joint_names=self.joint_names)
        lag = t_switch + traj.duration - t_sent
        fstate["lag"] = lag
        fstate["targets"] = [(t_switch + traj.duration, goal, np.zeros(self.J))]
        note = (f"lag {lag:.3f} s: the target is too fast, reached at rest as fast as the "
                f"limits allow ({last.reason if last else ''})")
        return traj, note, fstate

    @staticmethod
    def _sent_time(fstate, arrival, stamp):
        """When a target was sent, on our clock (s), smoothed so that the spacing of the
        targets is the sender's and not the jitter of their arrival.  Stamped: the
        stamp plus an offset that follows (arrival - stamp) slowly (gain 0.02, so clock
        drift is followed and one late packet moves it by 2 % of its lateness).  Not
        stamped: a phase-locked estimate, the predicted time (the last plus the mean
        interval) corrected by a tenth of its error, the interval by a hundredth."""
        if stamp is not None:
            off = arrival - stamp
            prev = fstate.get("offset")
            fstate["offset"] = off if prev is None else prev + 0.02 * (off - prev)
            fstate["pll"] = None
            return stamp + fstate["offset"]
        pll = fstate.get("pll")
        if pll is None or arrival - pll[0] > 4.0 * pll[1] + 1.0:
            fstate["pll"] = (arrival, pll[1] if pll else 0.0)
            return arrival
        t_prev, interval = pll
        if interval <= 0.0:                      # the second target: its gap sets it
            interval = arrival - t_prev
            fstate["pll"] = (arrival, interval)
            return arrival
        err = arrival - (t_prev + interval)
        t = t_prev + interval + 0.1 * err
        fstate["pll"] = (t, max(interval + 0.01 * err, 1e-3))
        return t

    def _tangent(self, recent):
        """Velocity (J,) at the last of 1-3 targets [(t, q)]: the slope of the parabola
        through them (the secant for two), within max_velocity."""
        if len(recent) < 2:
            return np.zeros(self.J)
        (t1, q1), (t2, q2) = recent[-2], recent[-1]
        h2 = max(t2 - t1, 1e-3)
        s2 = (q2 - q1) / h2
        if len(recent) == 3:
            t0, q0 = recent[0]
            h1 = max(t1 - t0, 1e-3)
            s1 = (q1 - q0) / h1
            s2 = s2 + (s2 - s1) * h2 / (h1 + h2)
        return np.clip(s2, -self.vmax, self.vmax)

    def _follow_segment(self, state, t_switch, knots, coast):
        """Hermite from the switch state through ``knots`` [(t, q, v)] (absolute times),
        coasting at the last tangent for ``coast`` s, then braking in a straight line to
        rest; local time 0 is the switch."""
        tt = np.array([0.0] + [t - t_switch for t, _, _ in knots])
        p = np.vstack([state.position] + [q for _, q, _ in knots])
        m = np.vstack([state.velocity] + [v for _, _, v in knots])
        seg = hermite(tt, p, m, joint_names=self.joint_names)
        times = tt.tolist()
        coeffs = list(seg.coeffs)
        p_end, vend = p[-1], m[-1]
        if np.any(vend != 0.0):
            if coast > 0.0:
                c = np.zeros((4, self.J))
                c[0], c[1] = p_end, vend
                coeffs.append(c)
                times.append(times[-1] + coast)
                p_end = p_end + vend * coast
            T = float(np.max(np.abs(vend) / self.amax))
            c = np.zeros((4, self.J))
            c[0], c[1], c[2] = p_end, vend, -0.5 * vend / T
            coeffs.append(c)
            times.append(times[-1] + T)
        return PiecewiseCubic(np.array(times), np.array(coeffs),
                              joint_names=self.joint_names, kind="follow")
