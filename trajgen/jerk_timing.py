"""Jerk-limited timing through waypoints (``plan_times(..., max_jerk=...)``): the state
each joint passes each waypoint in, and Ruckig's time-synchronised move per segment.

A joint passes an inner waypoint in one of three states (signed, rad/s and rad/s^2):

- at rest (v = 0, a = 0): at the ends, at a hold, and beside a segment where it keeps its
  value;
- turning (its steps on either side have opposite signs): v = 0 with an acceleration of
  up to ``amax`` pointing back into both segments: it arrives braking and leaves speeding
  up, the peak (or trough) of its path, so it never waits at zero acceleration;
- passing (it keeps its direction): a speed along the motion, zero acceleration, or
  (the joint that sets the time of one segment beside it, below vmax) speeding up
  into that segment or braking out of it at :data:`PASS_ACCELERATION` x amax.

Each segment is Ruckig's time-synchronised jerk-limited move from the states at its start
to those at its end: every joint arrives together, as soon as the slowest can.  A joint
whose move in a segment is not one way (its velocity changes sign, so it could leave the
segment's bracket [min(p_k, p_k+1), max(p_k, p_k+1)]), whose phases do not reach its
target to 1e-11 when integrated here, or that Ruckig cannot plan, has the states at both
its knots scaled by :data:`BACKOFF` (below :data:`FLOOR` of the start: to rest) and the
segments beside them are planned again.  Rest to rest is always one way, so this ends.

Starting states: ``amax`` at a turn; at a passing knot min(vmax, 2 sqrt(u_k-1 u_k)), u
the joint's mean speed over each neighbouring segment when that segment takes its
rest-to-rest time (the slowest joint's); where the joint is that slowest one in one of
the two segments (it sets that segment's time), the speed from which it could stop within
the other segment's step less the far knot's state's stopping distance (it waits there),
at most vmax, and the acceleration above (a boost: its first failure falls back to the
plain state, not a scaling); then, for a joint that will slow down in a
segment (see :data:`NEAR_SLOWEST`), scaled so that it could stop from both ends' states
within the segment's step (:func:`trajgen.scurve.stop_distance`), which spares most of
the rounds of planning again.  Nothing here is proven: the caller proves the
plan (limits, jerk, continuity, brackets) and falls back to the zero-acceleration planner
of :mod:`trajgen.scurve` where this returns None.
"""

from __future__ import annotations

import threading

import numpy as np
from ruckig import InputParameter, Result, Ruckig, RuckigError, Trajectory

import trajgen.scurve as scurve

#: The factor a failing joint's knot states are scaled by, and the fraction of its
#: starting state below which it goes to rest.
BACKOFF = 0.7
FLOOR = 0.03
#: Rounds of planning again at most (each scales some state down; 0.7^10 < FLOOR).
_ROUNDS = 200
#: A joint whose rest-to-rest time in a segment is below this fraction of the slowest
#: joint's starts with states it can stop from within the segment (scaled by
#: sqrt(step / stopping distances), a few rounds).
NEAR_SLOWEST = 0.8
_PRESCALE_ROUNDS = 3
#: The acceleration (a fraction of amax, along the motion or against it) a joint that
#: sets one segment's time starts with where it passes a knot below its velocity limit.
PASS_ACCELERATION = 0.5
#: Relative tolerances of the one-way check (velocity) and of the integrated end state.
_V_TOL = 1e-12
_END_TOL = 1e-11
_PHASES = 7


class _SegmentPlanner:
    """One Ruckig instance (and its input and output) for moves of J joints under fixed
    limits (J,), reused for every segment: each from the states at its start knot to
    those at its end knot, lasting at least ``least`` s."""

    def __init__(self, J, vmax, amax, jmax, least):
        self.ruckig = Ruckig(J)
        self.inp = InputParameter(J)
        self.inp.max_velocity = vmax.tolist()
        self.inp.max_acceleration = amax.tolist()
        self.inp.max_jerk = jmax.tolist()
        self.inp.minimum_duration = least
        self.out = Trajectory(J)
        self.J = J
        self.zeros = [0.0] * (2 * _PHASES * J)

    def segments(self, p, v, a, todo):
        """The segments ``todo`` (indices k, from knot k to k + 1) of knot states p, v, a
        (lists of K rows of J floats): durations (n,) s, phases (n, J, 2, 7) (each
        joint's seven durations, then jerks) and planned (n,): whether Ruckig planned
        every joint without a brake pre-profile (a refused segment: duration 0, zeros,
        not planned); one Ruckig call per segment into flat Python lists."""
        inp, ruckig, out = self.inp, self.ruckig, self.out
        ok = (Result.Working, Result.Finished)
        dur, flat, planned = [], [], []
        for k in todo:
            inp.current_position, inp.current_velocity = p[k], v[k]
            inp.current_acceleration = a[k]
            inp.target_position, inp.target_velocity = p[k + 1], v[k + 1]
            inp.target_acceleration = a[k + 1]
            try:
                result = ruckig.calculate(inp, out)
            except RuckigError:
                result = None
            if result not in ok:
                dur.append(0.0)
                flat.extend(self.zeros)
                planned.append(False)
                continue
            dur.append(out.duration)
            braked = False
            for pr in out.profiles[0]:
                flat.extend(pr.t)
                flat.extend(pr.j)
                braked = braked or bool(pr.brake.duration)
            planned.append(not braked)
        phases = np.array(flat).reshape(len(dur), self.J, 2, _PHASES)
        return dur, phases, planned


_PLANNERS = threading.local()


def _planner(J, vmax, amax, jmax, least):
    """The :class:`_SegmentPlanner` for these limits, kept per thread for the next plan
    under the same limits (a live session plans many): building Ruckig's instance and
    setting its limits costs as much as a plan."""
    key = (J, vmax.tobytes(), amax.tobytes(), jmax.tobytes(), float(least))
    kept = getattr(_PLANNERS, "kept", None)
    if kept is None or kept[0] != key:
        kept = _PLANNERS.kept = (key, _SegmentPlanner(J, vmax, amax, jmax, least))
    return kept[1]


def _starting_states(p, d, sgn, vmax, amax, jmax, each=None):
    """(v, a, movable, (boosted, plain)): the states to try first (K, J), signed; where
    they may be scaled (turning and passing knots, (K, J) bool); where a knot's state is
    a boost (the joint sets a segment beside it) and the plain passing state (K, J) its
    first failure falls back to (both None where nothing is boosted).  each (S, J): the
    joints' rest-to-rest times (computed here where not given)."""
    K, J = p.shape
    # steps of opposite signs on either side: a turn; of the same sign: passing
    side = sgn[:-1] * sgn[1:]
    turn = np.zeros((K, J), dtype=bool)
    np.less(side, 0.0, out=turn[1:-1])
    passing = np.zeros((K, J), dtype=bool)
    np.greater(side, 0.0, out=passing[1:-1])
    ad = np.abs(d)
    with np.errstate(all="ignore"):
        if each is None:
            each = scurve.rest_to_rest_time(ad, vmax, amax, jmax)             # (S, J)
        rest = each.max(axis=1, keepdims=True)                                # (S, 1)
        u = np.where(rest > 0, ad / rest, 0.0)
        v = np.zeros((K, J))
        a = np.zeros((K, J))
        w = np.minimum(vmax, 2.0 * np.sqrt(u[:-1] * u[1:]))
        v[1:-1] = np.where(passing[1:-1], sgn[1:] * w, 0.0)
        a[1:-1] = np.where(turn[1:-1], -sgn[:-1] * amax, 0.0)
        # The joint that sets a segment's time passes the knots beside it as fast as it
        # could still stop within the segment it does not set (it waits there), less
        # what the far knot's state needs to stop (a turn's acceleration, a speed), at
        # a knot between two it sets within the shorter step; below vmax speeding up
        # through a knot into the segment it sets, braking out of one.
        sets = each >= rest                                                   # (S, J)
        after, before = sets[1:] & passing[1:-1], sets[:-1] & passing[1:-1]
        boost = after | before
        boosted = plain = stop = None
        if np.count_nonzero(boost):
            far = scurve.stop_distance(v, a, amax, jmax, passing)              # (K, J)
            room = np.where(after, ad[:-1] - far[:-2], ad[1:] - far[2:])
            both = after & before
            np.copyto(room, np.minimum(ad[:-1], ad[1:]), where=both)
            np.maximum(room, 0.0, out=room)
            fast = scurve.stopping_speed(room, amax, jmax)
            np.minimum(fast, vmax, out=fast)
            boost &= fast > w
            boosted = np.zeros((K, J), dtype=bool)
            boosted[1:-1] = boost
            plain = v.copy()
            w = np.where(boost, fast, w)
            v[1:-1] = np.where(passing[1:-1], sgn[1:] * w, 0.0)
            # along the motion into the segment it sets, against it out of it
            ramp = np.where(boost & (w < vmax) & ~both, PASS_ACCELERATION * amax, 0.0)
            ramp *= sgn[1:]
            np.negative(ramp, out=ramp, where=before)
            a[1:-1] += ramp
            # the stopping distances of these states, for the first round below: a
            # boosted speed's is its room (where vmax capped it, more than its own)
            stop = far
            np.copyto(stop[1:-1], room, where=boost)
        # A joint well below its segment's slowest will slow down there: it needs room
        # to stop from the states at both ends (the slowest ones hardly slow down).
        slow = each < NEAR_SLOWEST * rest
        for _ in range(_PRESCALE_ROUNDS):
            if stop is None:
                stop = scurve.stop_distance(v, a, amax, jmax, passing)      # (K, J)
            need = stop[:-1] + stop[1:]
            stop = None
            over = slow & (need > ad * (1.0 + 1e-12))
            if not np.count_nonzero(over):
                break
            f = np.where(over, np.sqrt(ad / need), 1.0)
            g = np.empty((K, J))
            g[:-1] = f
            g[-1] = 1.0
            np.minimum(g[1:], f, out=g[1:])
            v *= g
            a *= g
            if plain is not None:
                plain *= g
    return v, a, turn | passing, (boosted, plain)


def _one_way_failures(d, sgn, v0, a0, v1, a1, t, j, vmax, amax):
    """Phase states (x, v, a) (n, J, 8) of n segments' moves, phases t, j (n, J, 7) from
    the states v0, a0 (n, J), x from the segment's start; and (n, J) True where a joint
    moves against the segment's direction sgn (n, J) or misses the end state (d, v1, a1)
    by more than rounding (Ruckig's own precision is 1e-8 in position)."""
    states = scurve.phase_states(v0, a0, t, j)
    x, v, a = states
    s = sgn[..., None]
    low = scurve.lowest_velocity(s * v, s * a, t, s * j)
    # the end states (x, v, a) against (d, v1, a1), each to its tolerance, in one grid
    n, J = d.shape
    miss = np.subtract(states[..., -1], (d, v1, a1))
    np.abs(miss, out=miss)
    tol = np.empty((3, n, J))
    np.abs(d, out=tol[0])
    tol[0] += 1.0
    tol[0] *= _END_TOL
    tol[1] = _END_TOL * (1.0 + vmax)
    tol[2] = _END_TOL * (1.0 + amax)
    bad = np.greater(miss, tol).any(axis=0)
    bad |= (low < -_V_TOL * (1.0 + vmax)) | ~np.isfinite(low)
    bad &= sgn != 0
    return states, bad


def plan_through(p, vmax, amax, jmax, holds, hold, least, names, rest=None):
    """Times (K,) s, waypoint velocities (K, J) rad/s and the PiecewiseCubic (kind
    "jerk_limited") through waypoints p (K, J) under the limits (J,), holds (S,) lasting
    ``hold`` s, moving segments at least ``least`` s; None where some joint cannot be
    planned one way even from rest to rest (the caller falls back).  rest (S, J): the
    joints' rest-to-rest times (:func:`trajgen.scurve.rest_to_rest_time`), if known."""
    K, J = p.shape
    S = K - 1
    d = p[1:] - p[:-1]
    sgn = np.sign(d)
    v_start, a_start, movable, (boosted, plain) = _starting_states(p, d, sgn, vmax,
                                                                  amax, jmax, rest)
    scale = None                                 # every state as it starts, until one fails
    planner = _planner(J, vmax, amax, jmax, least)
    p_rows = p.tolist()
    T = np.where(holds, hold, 0.0)
    tj = np.zeros((2, S, J, _PHASES))            # phase durations t and jerks j
    states = np.zeros((3, S, J, _PHASES + 1))    # phase boundary states x, v, a
    failed = np.zeros((S, J), dtype=bool)
    todo = (~holds).nonzero()[0]
    for _ in range(_ROUNDS):
        v, a = (v_start, a_start) if scale is None else (v_start * scale, a_start * scale)
        if todo.size:
            dur, phases, planned = planner.segments(p_rows, v.tolist(), a.tolist(),
                                                    todo.tolist())
            # every segment (the first round, mostly): slices, not gathers
            at, nxt = ((slice(0, S), slice(1, None)) if todo.size == S
                       else (todo, todo + 1))
            T[at] = dur
            tj[:, at] = phases.transpose(2, 0, 1, 3)
            tt, jj = tj[:, at]                                     # (n, J, 7) each
            states[:, at], failed[at] = _one_way_failures(d[at], sgn[at], v[at], a[at],
                                                          v[nxt], a[nxt], tt, jj, vmax,
                                                          amax)
            if not all(planned):
                refused = todo[~np.array(planned)]
                # Ruckig refused the segment (or braked first): the joints not at rest at
                # its ends are to blame, every moving joint where none is
                live = movable if scale is None else movable & (scale > 0)
                blame = live[refused] | live[refused + 1]
                blame |= ~blame.any(axis=1, keepdims=True)
                failed[refused] = blame & (sgn[refused] != 0)
        if not np.count_nonzero(failed):
            break
        if scale is None:
            scale = np.ones((K, J))
        seg, joint = np.nonzero(failed)
        knots = np.concatenate([seg, seg + 1])
        joints = np.concatenate([joint, joint])
        keep = movable[knots, joints] & (scale[knots, joints] > 0)
        if np.count_nonzero(keep[:seg.size] | keep[seg.size:]) < seg.size:
            return None                    # at rest at both knots and still not one way
        knots, joints = knots[keep], joints[keep]
        replan = knots
        if boosted is not None:
            # a failure beside a boosted state: that state back to the plain one, the
            # other knot's kept (the boost is the likelier cause)
            pair = boosted[seg, joint] | boosted[seg + 1, joint]
            if np.count_nonzero(pair):
                back = np.concatenate([pair, pair])[keep]
                kb, jb = knots[back], joints[back]
                hit = boosted[kb, jb]
                kb, jb = kb[hit], jb[hit]
                v_start[kb, jb], a_start[kb, jb] = plain[kb, jb], 0.0
                boosted[kb, jb] = False
                knots, joints = knots[~back], joints[~back]
        scale[knots, joints] *= BACKOFF
        scale[scale < FLOOR] = 0.0
        dirty = np.zeros(S + 1, dtype=bool)
        dirty[replan] = True
        dirty[replan - 1] = True                 # knot 0 never moves: no wrap to -1
        dirty = dirty[:S] & ~holds
        todo = np.flatnonzero(dirty)
    else:
        return None
    # a joint that keeps its value in a segment (every joint, at a hold) stays put
    still = sgn == 0
    if np.count_nonzero(still):
        tj[:, still] = 0.0
        states[:, still] = 0.0
    starts = np.zeros(K)
    np.cumsum(T, out=starts[1:])
    traj = scurve.phases_to_cubic(p, states, tj[0], tj[1], starts, names)
    return starts, v_start if scale is None else v_start * scale, traj
