"""Repair of keyframe-bracket overshoot: the offending tangents, and only those, limited.

Catmull-Rom overshoots where a keyframe's neighbours are uneven; :func:`repair_overshoot`
gives the keyframes whose tangent causes it the Fritsch-Carlson (PCHIP) tangent and keeps
every other tangent as it was.  A C2 curve (kind "c2") overshoots more, and a limited
tangent reshapes the segment on each side of its keyframe, so the acceleration is no
longer continuous at that keyframe and its two neighbours: each change names those
keyframes (:attr:`TangentChange.acceleration_breaks`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from trajgen.check import check_trajectory
from trajgen.validate import real_number
from trajgen.piecewise import PiecewiseCubic, as_trajectory
from trajgen.splines import monotone_tangents, pchip_end_tangent


@dataclass(frozen=True)
class TangentChange:
    """One keyframe tangent replaced by :func:`repair_overshoot` (rad/s).

    acceleration_breaks: the keyframes (this one or a neighbour) where this joint's
    acceleration was continuous before the repair and jumps after it, because this
    tangent reshaped the segments on both sides; empty for a curve that was not C2
    there (Catmull-Rom's acceleration jumps at every keyframe anyway)."""

    joint: int
    joint_name: str | None
    keyframe: int
    time: float
    old_in: float
    old_out: float
    new: float
    acceleration_breaks: tuple[int, ...] = ()

    def to_dict(self) -> dict:
        return {"joint": self.joint_name if self.joint_name is not None else str(self.joint),
                "keyframe": self.keyframe, "time": self.time, "old_in": self.old_in,
                "old_out": self.old_out, "new": self.new,
                "acceleration_breaks": list(self.acceleration_breaks)}


def _limited_tangents(traj: PiecewiseCubic) -> np.ndarray:
    """Fritsch-Carlson tangents at every keyframe of traj, (K, J); neighbours wrap
    around for a periodic trajectory; the ends of an open one keep the PCHIP end rule
    (zero when they were clamped)."""
    t, p = traj.times, traj.positions
    if traj.periodic and t.size >= 3:
        # Extend by one keyframe on each side so the wrap knot has real neighbours.
        h_first, h_last = t[1] - t[0], t[-1] - t[-2]
        tt = np.concatenate([[t[0] - h_last], t, [t[-1] + h_first]])
        pp = np.vstack([p[-2:-1], p, p[1:2]])
        m = monotone_tangents(tt, pp)[1:-1]
        m[-1] = m[0]
        return m
    m = monotone_tangents(t, p)
    v_start, v_end = traj.velocities_out[0], traj.velocities_in[-1]
    with np.errstate(over="ignore", invalid="ignore"):
        h, delta = np.diff(t), np.diff(p, axis=0) / np.diff(t)[:, None]
    # The end velocity is evaluated from the last cubic: a clamped end is zero only to
    # rounding, and must stay at rest.
    rest = 1e-9 * (1.0 + np.abs(delta).max(axis=0))
    if t.size > 2:
        m[0] = np.where(np.abs(v_start) <= rest, 0.0,
                        pchip_end_tangent(h[0], h[1], delta[0], delta[1]))
        m[-1] = np.where(np.abs(v_end) <= rest, 0.0,
                         pchip_end_tangent(h[-1], h[-2], delta[-1], delta[-2]))
    return m


def _outside_box(m, delta):
    """True where a tangent m is outside [0, 3] x delta (the region where a Hermite
    segment with both end tangents inside cannot leave its bracket)."""
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        ratio = m / delta               # a subnormal delta overflows: flat below anyway
    flat = np.abs(delta) <= 1e-15
    return np.where(flat, np.abs(m) > 1e-12, (ratio < -1e-12) | (ratio > 3 + 1e-12))


def repair_overshoot(traj: PiecewiseCubic, *, tolerance: float = 1e-9):
    """Remove keyframe-bracket overshoot by limiting tangents where they cause it.

    For every segment and joint that leaves its bracket, each end keyframe whose tangent
    lies outside the Fritsch-Carlson box for that segment gets the monotone-limited
    (PCHIP) tangent, on both of its sides; all other tangents stay.  Re-checks and
    repeats until clean (each round replaces at least one tangent and an all-PCHIP curve
    is monotone, so it ends in at most K rounds).

    The repaired curve is kind "hermite" (its tangents follow no one rule any more).  A
    limited tangent of a C2 curve gives up continuous acceleration at its keyframe and
    the two next to it: each change lists the keyframes where that happened
    (:attr:`TangentChange.acceleration_breaks`, found by the exact checker).

    Returns (repaired trajectory, list of :class:`TangentChange`).
    """
    traj = as_trajectory(traj)
    tolerance = real_number(tolerance, "tolerance", low=0.0,
                            expected="a bracket tolerance: a finite distance >= 0 (rad)")
    v_in = traj.velocities_in.copy()
    v_out = traj.velocities_out.copy()
    old_in, old_out = v_in.copy(), v_out.copy()
    limited = _limited_tangents(traj)
    t, p = traj.times, traj.positions
    with np.errstate(over="ignore", invalid="ignore"):     # inf: _outside_box is False
        delta = np.diff(p, axis=0) / np.diff(t)[:, None]
    K, J = p.shape
    changed = np.zeros((K, J), bool)
    current = traj
    for _ in range(K + 1):
        report = check_trajectory(current, tolerance=tolerance).select("bracket")
        if report.ok:
            break
        bad = np.zeros((K - 1, J), bool)
        bad[report.column("segment"), report.column("joint")] = True
        seg, joint = np.nonzero(bad)
        start_out = _outside_box(v_out[seg, joint], delta[seg, joint])
        end_out = _outside_box(v_in[seg + 1, joint], delta[seg, joint])
        neither = ~(start_out | end_out)
        # Numerically on the box edge: limit both ends of that segment.
        start_out |= neither
        end_out |= neither
        fix = np.zeros((K, J), bool)
        fix[seg[start_out], joint[start_out]] = True
        fix[seg[end_out] + 1, joint[end_out]] = True
        fix &= ~changed
        if not fix.any():
            fix[seg, joint] = ~changed[seg, joint]
            fix[seg + 1, joint] |= ~changed[seg + 1, joint]
            if not fix.any():
                break
        if traj.periodic:
            # The first and last keyframe are the same point of a loop.
            both = fix[0] | fix[-1]
            fix[0], fix[-1] = both, both
        v_in[fix] = limited[fix]
        v_out[fix] = limited[fix]
        changed |= fix
        # Its tangents do not follow the rule of traj.kind: a Hermite curve, so that
        # rebuilding it (retime) keeps them instead of recomputing the overshoot.
        current = PiecewiseCubic.from_hermite(t, p, v_out, v_in, joint_names=traj.joint_names,
                                              periodic=traj.periodic, kind="hermite")
    names = traj.joint_names
    broken = _jumping_knots(current) & ~_jumping_knots(traj) if changed.any() else changed
    changes = [TangentChange(int(j), names[j] if names else None, int(k), float(t[k]),
                             float(old_in[k, j]), float(old_out[k, j]), float(v_out[k, j]),
                             _near(broken[:, j], int(k), traj.periodic))
               for k, j in zip(*np.nonzero(changed))
               if not (traj.periodic and k == K - 1)]
    return current, changes


def _jumping_knots(traj: PiecewiseCubic) -> np.ndarray:
    """(K, J) True where the acceleration jumps at a knot between two segments (any jump
    the exact checker reports beyond rounding; the ends from rest excluded, the wrap knot
    of a loop included as knot 0)."""
    K = traj.times.size
    jumps = check_trajectory(traj, brackets=False,
                             max_acceleration_jump=0.0).select("acceleration_jump")
    knot = np.searchsorted(traj.times, jumps.column("time"))
    joint = jumps.column("joint")
    between = (knot > 0) & (knot < K - 1) if not traj.periodic else knot < K - 1
    out = np.zeros((K, traj.n_joints), bool)
    out[knot[between], joint[between]] = True
    return out


def _near(broken: np.ndarray, k: int, periodic: bool) -> tuple[int, ...]:
    """The keyframes among k - 1, k, k + 1 (wrapping in a loop) marked in broken (K,)."""
    K = broken.size
    if periodic:
        around = sorted({(k + d) % (K - 1) for d in (-1, 0, 1)})
    else:
        around = [i for i in (k - 1, k, k + 1) if 0 <= i < K]
    return tuple(i for i in around if broken[i])
