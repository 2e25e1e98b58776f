"""Jerk-limited timing through waypoints (``plan_times(..., max_jerk=...)``): the state
each joint passes each waypoint in, and Ruckig's time-synchronised move per segment.

A joint passes an inner waypoint in one of three states (signed, rad/s and rad/s^2):

- at rest (v = 0, a = 0): at the ends, at a hold, and beside a segment where it keeps its
  value;
- turning (its steps on either side have opposite signs): v = 0 with an acceleration of
  up to ``amax`` pointing back into both segments: it arrives braking and leaves speeding
  up, the peak (or trough) of its path, so it never waits at zero acceleration;
- passing (it keeps its direction): a speed along the motion, zero acceleration.

Each segment is Ruckig's time-synchronised jerk-limited move from the states at its start
to those at its end: every joint arrives together, as soon as the slowest can.  A joint
whose move in a segment is not one way (its velocity changes sign, so it could leave the
segment's bracket [min(p_k, p_k+1), max(p_k, p_k+1)]), whose phases do not reach its
target to 1e-11 when integrated here, or that Ruckig cannot plan, has the states at both
its knots scaled by :data:`BACKOFF` (below :data:`FLOOR` of the start: to rest) and the
segments beside them are planned again.  Rest to rest is always one way, so this ends.

Starting states: ``amax`` at a turn; at a passing knot min(vmax, 2 sqrt(u_k-1 u_k)), u
the joint's mean speed over each neighbouring segment when that segment takes its
rest-to-rest time (the slowest joint's).  Nothing here is proven: the caller proves the
plan (limits, jerk, continuity, brackets) and falls back to the zero-acceleration planner
of :mod:`trajgen.scurve` where this returns None.
"""

from __future__ import annotations

import numpy as np
from ruckig import InputParameter, Result, Ruckig, RuckigError, Trajectory

import trajgen.scurve as scurve

#: The factor a failing joint's knot states are scaled by, and the fraction of its
#: starting state below which it goes to rest.
BACKOFF = 0.7
FLOOR = 0.03
#: Rounds of planning again at most (each scales some state down; 0.7^10 < FLOOR).
_ROUNDS = 200
#: Relative tolerances of the one-way check (velocity) and of the integrated end state.
_V_TOL = 1e-12
_END_TOL = 1e-11
_PHASES = 7


class _SegmentPlanner:
    """One Ruckig instance for moves of J joints under fixed limits (J,); each call plans
    one segment from (p0, v0, a0) to (p1, v1, a1), lasting at least ``least`` s."""

    def __init__(self, J, vmax, amax, jmax, least):
        self.J = J
        self.ruckig = Ruckig(J)
        self.inp = InputParameter(J)
        self.inp.max_velocity = vmax.tolist()
        self.inp.max_acceleration = amax.tolist()
        self.inp.max_jerk = jmax.tolist()
        self.inp.minimum_duration = least
        self.out = Trajectory(J)

    def __call__(self, p0, v0, a0, p1, v1, a1):
        """(T, t (J, 7), j (J, 7), planned (J,) bool) or None where Ruckig refuses."""
        inp = self.inp
        inp.current_position, inp.current_velocity = p0.tolist(), v0.tolist()
        inp.current_acceleration = a0.tolist()
        inp.target_position, inp.target_velocity = p1.tolist(), v1.tolist()
        inp.target_acceleration = a1.tolist()
        try:
            result = self.ruckig.calculate(inp, self.out)
        except RuckigError:
            return None
        if result not in (Result.Working, Result.Finished):
            return None
        profiles = self.out.profiles[0]
        t = np.array([pr.t for pr in profiles])
        j = np.array([pr.j for pr in profiles])
        planned = np.array([pr.brake.duration == 0.0 for pr in profiles])
        return self.out.duration, t, j, planned


def _starting_states(p, d, sgn, vmax, amax, jmax):
    """(v, a, movable) (K, J): the states to try first, signed, and where they may be
    scaled (turning and passing knots)."""
    K, J = p.shape
    turn = np.zeros((K, J), dtype=bool)
    turn[1:-1] = sgn[:-1] * sgn[1:] < 0
    passing = np.zeros((K, J), dtype=bool)
    passing[1:-1] = (sgn[:-1] == sgn[1:]) & (sgn[1:] != 0)
    ad = np.abs(d)
    with np.errstate(all="ignore"):
        rest = scurve.rest_to_rest_time(ad, vmax, amax, jmax).max(axis=1)     # (S,)
        u = np.where(rest[:, None] > 0, ad / rest[:, None], 0.0)
    v = np.zeros((K, J))
    a = np.zeros((K, J))
    w = np.minimum(vmax, 2.0 * np.sqrt(u[:-1] * u[1:]))
    v[1:-1] = np.where(passing[1:-1], sgn[1:] * w, 0.0)
    a[1:-1] = np.where(turn[1:-1], -sgn[:-1] * amax, 0.0)
    return v, a, turn | passing


def _one_way_failures(d, sgn, v0, a0, v1, a1, t, j, vmax, amax):
    """(n, J) True where a joint's phases t, j (n, J, 7) from its start state v0, a0
    (n, J) move against the segment's direction sgn (n, J) or miss the end state
    (d, v1, a1) by more than rounding."""
    x_b, v_b, a_b = scurve.phase_states(v0, a0, t, j)
    s = sgn[..., None]
    low = scurve.lowest_velocity(s * v_b, s * a_b, t, s * j)
    miss = ((np.abs(x_b[..., -1] - d) > _END_TOL * (1.0 + np.abs(d)))
            | (np.abs(v_b[..., -1] - v1) > _END_TOL * (1.0 + vmax))
            | (np.abs(a_b[..., -1] - a1) > _END_TOL * (1.0 + amax)))
    return (sgn != 0) & ((low < -_V_TOL * (1.0 + vmax)) | miss | ~np.isfinite(low))


def plan_through(p, vmax, amax, jmax, holds, hold, least, names):
    """Times (K,) s, waypoint velocities (K, J) rad/s and the PiecewiseCubic (kind
    "jerk_limited") through waypoints p (K, J) under the limits (J,), holds (S,) lasting
    ``hold`` s, moving segments at least ``least`` s; None where some joint cannot be
    planned one way even from rest to rest (the caller falls back)."""
    K, J = p.shape
    S = K - 1
    d = np.diff(p, axis=0)
    sgn = np.sign(d)
    v_start, a_start, movable = _starting_states(p, d, sgn, vmax, amax, jmax)
    scale = np.ones((K, J))
    planner = _SegmentPlanner(J, vmax, amax, jmax, least)
    T = np.where(holds, hold, 0.0)
    t = np.zeros((S, J, _PHASES))
    jk = np.zeros((S, J, _PHASES))
    failed = np.zeros((S, J), dtype=bool)
    dirty = ~holds
    for _ in range(_ROUNDS):
        v, a = v_start * scale, a_start * scale
        todo = np.flatnonzero(dirty)
        for k in todo:
            plan = planner(p[k], v[k], a[k], p[k + 1], v[k + 1], a[k + 1])
            if plan is None:
                failed[k] = sgn[k] != 0
                continue
            T[k], t[k], jk[k], planned = plan
            failed[k] = (sgn[k] != 0) & ~planned
        if todo.size:
            n = todo + 1
            failed[todo] |= _one_way_failures(d[todo], sgn[todo], v[todo], a[todo], v[n],
                                              a[n], t[todo], jk[todo], vmax, amax)
        if not failed.any():
            break
        seg, joint = np.nonzero(failed)
        knots = np.concatenate([seg, seg + 1])
        joints = np.concatenate([joint, joint])
        keep = movable[knots, joints] & (scale[knots, joints] > 0)
        if not (keep[:seg.size] | keep[seg.size:]).all():
            return None                    # at rest at both knots and still not one way
        knots, joints = knots[keep], joints[keep]
        scale[knots, joints] *= BACKOFF
        scale[scale < FLOOR] = 0.0
        dirty = np.zeros(S, dtype=bool)
        dirty[knots[knots < S]] = True
        dirty[knots[knots > 0] - 1] = True
        dirty &= ~holds
    else:
        return None
    v, a = v_start * scale, a_start * scale
    t[holds] = 0.0
    jk[holds] = 0.0
    still = sgn == 0
    t[still] = 0.0
    jk[still] = 0.0
    starts = np.concatenate([[0.0], np.cumsum(T)])
    traj = scurve.phases_to_cubic(p, v, a, t, jk, starts, names)
    return starts, v, traj
