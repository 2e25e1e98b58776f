"""Jerk-limited (S-curve) motion of one joint between waypoints, vectorised over
(segments, joints).

Every waypoint is passed at zero acceleration.  A velocity change from v0 to v1 (both
>= 0, one way) at zero acceleration at both ends, under amax (rad/s^2) and jmax
(rad/s^3), is the symmetric acceleration pulse: jerk +-jmax, then (where the change is
larger than amax^2 / jmax) a stretch at amax, then jerk -+jmax.  It takes

    t(dv) = 2 sqrt(dv / jmax)        if dv <= amax^2 / jmax
          = dv / amax + amax / jmax  otherwise

and covers (v0 + v1) / 2 * t (the pulse is symmetric).  A segment of distance d >= 0 and
duration T, entered at speed w0 and left at w1, is one of

    A: ramp w0 -> vc, cruise at vc, ramp vc -> w1        (vc <= min(w0, w1) or >= max)
    B: cruise at w0, ramp w0 -> w1, cruise at w1         (distances between those ends)

For fixed T the covered distance is increasing in vc wherever the cruise time is >= 0
(its slope is the cruise time plus t/4 or amax / 2 jmax per ramp), and B joins the two
branches of A linearly, so the synchronising profile is unique; it is found by a
vectorised safeguarded Newton iteration (closed form for B).  Each profile is made of at
most eight pieces of constant jerk, which become :class:`PiecewiseCubic` segments with
coefficients written directly: the pieces up to the cruise anchored at the waypoint
before, the second ramp at the waypoint after, so short pieces stay exact.
"""

from __future__ import annotations

import numpy as np

from trajgen.piecewise import PiecewiseCubic, as_times

#: Switch times closer than this (s) to a knot are merged into it (the Hermite planner's
#: bang-bang knots; the S-curves merge only switch times that coincide in float64).
KNOT_MERGE = 1e-11
#: Safeguarded Newton: rounds at most, and the relative step that counts as converged.
_ROOT_ROUNDS = 100
_ROOT_TOL = 4e-16


# ---------------------------------------------------------------------------- pulses
def pulse_time(dv, amax, jmax):
    """Duration (s) of a velocity change by dv >= 0 (rad/s) starting and ending at zero
    acceleration, |a| <= amax, |jerk| <= jmax; broadcasts."""
    with np.errstate(all="ignore"):
        return _pulse(dv, amax, jmax, False)


def _pulse(dv, amax, jmax, slopes=True):
    """(t, t', e) of pulses by dv >= 0: the duration t(dv), its slope t'(dv) (inf at 0)
    and e = (t - dv t') / 2 >= 0, what a ramp adds to the slope of the covered distance
    in vc at fixed T (t / 4 for a short pulse, amax / 2 jmax for a long one); t alone
    where not ``slopes``.

    With r = sqrt(dv / jmax) and the peak acceleration min(amax, jmax r), the two cases
    are one formula: t = max(dv / amax, r) + min(amax / jmax, r)."""
    dv = np.maximum(dv, 0.0)
    r = np.sqrt(dv / jmax)
    aj = amax / jmax
    t = np.maximum(dv / amax, r)
    t += np.minimum(aj, r)
    if not slopes:
        return t
    rate = np.maximum(1.0 / amax, 1.0 / (r * jmax))
    excess = 0.5 * np.minimum(r, aj)
    return t, rate, excess


def _pulse_shape(dv, amax, jmax):
    """(tj, ta, ap) of a pulse by dv >= 0: jerk phases of tj, a plateau of ta at peak
    acceleration ap (ap = jmax tj, ap (tj + ta) = dv)."""
    dv = np.maximum(dv, 0.0)
    with np.errstate(all="ignore"):
        tj = np.minimum(np.sqrt(dv / jmax), amax / jmax)
        ap = np.minimum(np.sqrt(dv * jmax), amax)
        ta = np.maximum(dv / amax - amax / jmax, 0.0)
    return tj, ta, ap


def rest_to_rest_time(distance, vmax, amax, jmax):
    """Least time (s) of a jerk-limited rest-to-rest move over |distance| (..., J) per
    joint (same shape; limits broadcast): accelerate to the peak speed and back."""
    ad = np.abs(np.asarray(distance, dtype=float))
    with np.errstate(all="ignore"):
        t_top = _pulse(vmax, amax, jmax, False)
        d_top = vmax * t_top                       # 0 -> vmax -> 0 with no cruise
        cruise = 2.0 * t_top + (ad - d_top) / vmax
        peak = 2.0 * _pulse(_rest_peak(ad, amax, jmax), amax, jmax, False)
    return np.where(ad >= d_top, cruise, peak)


def stop_distance(speed, acceleration, amax, jmax, moving=None):
    """Distance (rad, >= 0) a joint covers before it is at rest, braking within amax and
    jmax, from a state moving forward: speed |speed| at zero acceleration, or at rest
    with |acceleration| forward (a turn's state leaving it; arriving is the same in
    reverse): w t(w) / 2 for the first; alpha^3 / 3 jmax^2 + u t(u) / 2, u = alpha^2 /
    2 jmax, for the second (the acceleration ramped down, then the pulse that stops u:
    at least the least).  Broadcasts.  moving (bool, the states' shape): where given,
    each state is one or the other (True: the first), so one pulse per state serves
    (the other term is an exact zero: the same values)."""
    w, al = np.abs(speed), np.abs(acceleration)
    with np.errstate(all="ignore"):
        u = al * al / (2.0 * jmax)
        if moving is not None:
            t = _pulse(np.where(moving, w, u), amax, jmax, False)
            return np.where(moving, 0.5 * w * t, al ** 3 / (3.0 * jmax * jmax) + 0.5 * u * t)
        turn = al ** 3 / (3.0 * jmax * jmax) + 0.5 * u * _pulse(u, amax, jmax, False)
        return 0.5 * w * _pulse(w, amax, jmax, False) + turn



def stopping_speed(distance, amax, jmax):
    """Largest speed (rad/s, >= 0) at zero acceleration from which a joint stops within
    |distance| (rad) under amax and jmax (positive): the inverse of
    :func:`stop_distance`'s first form, w t(w) / 2 = distance (w^1.5 / sqrt(jmax) for a
    short pulse, w^2 / 2 amax + w amax / 2 jmax for a long one).  Broadcasts."""
    R = np.abs(distance)
    w0 = amax * amax / jmax                         # the longest short pulse's change
    short = np.cbrt(R * R * jmax)
    long_ = np.sqrt(w0 * w0 + 8.0 * amax * R)
    long_ -= w0
    long_ *= 0.5
    return np.where(short <= w0, short, long_)


# ---------------------------------------------------------------------------- roots
def _increasing_root(F, lo, hi, *args, guess=None):
    """x in [lo, hi] with F(x, *args) = 0 for F increasing in x, elementwise over the
    broadcast shape (lo where F(lo) >= 0, hi where F(hi) <= 0); F -> (value, slope).

    Newton steps from the newest point; where one leaves the bracket (a convex F
    overshoots from the left, a concave one from the right), the Newton step from the
    bracket's other end, which stays on its side of the root; bisection where both
    leave it.  The first point is ``guess`` (the closed form of a likely regime) where it
    lies inside the bracket, else the secant.  Converged entries drop out."""
    shape = np.broadcast_shapes(np.shape(lo), np.shape(hi), *(np.shape(a) for a in args))

    def flat(v):
        if not (isinstance(v, np.ndarray) and v.shape == shape):
            v = np.broadcast_to(np.asarray(v, dtype=float), shape)
        return v.ravel()
    lo, hi = flat(lo), flat(hi)
    args = [flat(v) for v in args]
    f_lo, d_lo = F(lo, *args)
    f_hi, d_hi = F(hi, *args)
    out = np.where(f_lo >= 0, lo, hi)
    act = np.flatnonzero((f_lo < 0) & (f_hi > 0))
    if not act.size:
        return out.reshape(shape)
    a, b, fa, fb, da, db = (v[act] for v in (lo, hi, f_lo, f_hi, d_lo, d_hi))
    tol = _ROOT_TOL * np.maximum(np.abs(a), np.abs(b))
    x = a - fa * (b - a) / (fb - fa)
    if guess is not None:
        g = flat(guess)[act]
        x = np.where((g > a) & (g < b), g, x)
    bad = ~((x > a) & (x < b))
    x[bad] = 0.5 * (a[bad] + b[bad])
    P = [p[act] for p in args]
    for _ in range(_ROOT_ROUNDS):
        f, df = F(x, *P)
        pos = f > 0
        neg = ~pos
        # the newest point replaces its side of the bracket; the other end is kept
        other = np.where(pos, a, b)
        alt = other - np.where(pos, fa / da, fb / db)
        b[pos], fb[pos], db[pos] = x[pos], f[pos], df[pos]
        a[neg], fa[neg], da[neg] = x[neg], f[neg], df[neg]
        newton = x - f / df
        # a Newton step within the tolerance (or below one ulp of x) is convergence
        done = (np.abs(newton - x) <= tol) | (b - a <= tol) | (f == 0)
        nx = newton
        out_ = ~((nx > a) & (nx < b))
        nx[out_] = alt[out_]
        out_ &= ~((alt > a) & (alt < b))
        nx[out_] = 0.5 * (a[out_] + b[out_])
        if done.any():
            fin = done & np.isfinite(newton)
            x[done] = np.where(fin, np.clip(x - f / df, a, b), x)[done]
            out[act[done]] = x[done]
            keep = ~done
            if not keep.any():
                break
            act, a, b, fa, fb, da, db, tol = (v[keep] for v in
                                              (act, a, b, fa, fb, da, db, tol))
            x = nx[keep]
            P = [p[keep] for p in P]
        else:
            x = nx
    else:
        out[act] = x
    return out.reshape(shape)


# ---------------------------------------------------------------------------- timing
def _peak_distance(vc, w0, w1, ad, amax, jmax):
    """Distance (minus ad) and its slope in vc of w0 -> vc -> w1 with no cruise
    (vc >= max(w0, w1))."""
    t0, r0, _ = _pulse(vc - w0, amax, jmax)
    t1, r1, _ = _pulse(vc - w1, amax, jmax)
    d = 0.5 * ((w0 + vc) * t0 + (vc + w1) * t1)
    slope = 0.5 * (t0 + t1 + (w0 + vc) * r0 + (vc + w1) * r1)
    return d - ad, slope


def _limits(shape, *limits):
    return [np.broadcast_to(np.asarray(x, dtype=float), shape) for x in limits]


def least_time(ad, w0, w1, vmax, amax, jmax):
    """Least time (S, J) to cover ad >= 0 from speed w0 to w1 (0 <= w <= vmax) moving one
    way at zero acceleration at both ends; ok (S, J) False where the speed cannot change
    from w0 to w1 within ad (a single pulse w0 -> w1 already covers more)."""
    ad, w0, w1 = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (ad, w0, w1)))
    vmax, amax, jmax = _limits(ad.shape, vmax, amax, jmax)
    with np.errstate(all="ignore"):
        lo, hi = np.minimum(w0, w1), np.maximum(w0, w1)
        ts = _pulse(hi - lo, amax, jmax, False)
        ok = 0.5 * (lo + hi) * ts <= ad * (1.0 + 1e-12) + 1e-300
        t0 = _pulse(vmax - w0, amax, jmax, False)
        t1 = _pulse(vmax - w1, amax, jmax, False)
        d_top = 0.5 * ((w0 + vmax) * t0 + (vmax + w1) * t1)
        cruise = t0 + t1 + (ad - d_top) / vmax
        reach = d_top <= ad
        if reach.all():
            return np.where(ok, cruise, ts), ok
        vc = _rest_peak(ad, amax, jmax)
        moving = ~reach & ((w0 != 0) | (w1 != 0))
        if moving.any():
            m = np.flatnonzero(moving.ravel())
            g = lambda a: a.ravel()[m]  # noqa: E731
            W0, W1, AD, AM, JM = g(w0), g(w1), g(ad), g(amax), g(jmax)
            # both pulses long: vc^2 / a + vc a / j + C = 0
            aj = AM / JM
            C = 0.5 * (W0 + W1) * aj - 0.5 * (W0 * W0 + W1 * W1) / AM - AD
            guess = 0.5 * AM * (np.sqrt(aj * aj - 4.0 * C / AM) - aj)
            vc.ravel()[m] = _increasing_root(_peak_distance, g(hi), g(vmax), W0, W1, AD,
                                             AM, JM, guess=guess)
        tri = _pulse(vc - w0, amax, jmax, False) + _pulse(vc - w1, amax, jmax, False)
    T = np.where(reach, cruise, tri)
    return np.where(ok, T, ts), ok


def _rest_peak(ad, amax, jmax):
    """Peak speed vc of 0 -> vc -> 0 with no cruise covering ad: vc t(vc) = ad, in
    closed form (2 vc^1.5 / sqrt(jmax) for a short pulse, a quadratic for a long one)."""
    aj = amax / jmax
    short = ad <= 2.0 * amax * aj * aj
    vs = np.cbrt(0.25 * ad * ad * jmax)                  # (ad sqrt(jmax) / 2)^(2/3)
    vl = 0.5 * amax * (np.sqrt(aj * aj + 4.0 * ad / amax) - aj)
    return np.where(short, vs, vl)


def _profile_distance(vc, w0, w1, T, ad, amax, jmax):
    """Distance (minus ad) and slope in vc of profile A (w0 -> vc, cruise, vc -> w1)
    lasting T."""
    t0, _, e0 = _pulse(np.abs(vc - w0), amax, jmax)
    t1, _, e1 = _pulse(np.abs(vc - w1), amax, jmax)
    tc = T - t0 - t1
    d = 0.5 * ((w0 + vc) * t0 + (vc + w1) * t1) + vc * tc
    return d - ad, tc + e0 + e1


def _ramps_fit(vc, w0, w1, T, side, amax, jmax):
    """side (t(|vc - w0|) + t(|vc - w1|) - T) and its slope, increasing in vc for
    side = +1 above max(w0, w1) and side = -1 below min(w0, w1)."""
    t0, r0, _ = _pulse(np.abs(vc - w0), amax, jmax)
    t1, r1, _ = _pulse(np.abs(vc - w1), amax, jmax)
    return side * (t0 + t1 - T), r0 + r1


def synchronise(ad, w0, w1, T, vmax, amax, jmax):
    """The profile (S, J) covering ad >= 0 in exactly T (S, 1) s from w0 to w1: (c0, vc)
    with c0 the cruise at w0 before the first ramp (B; else 0) and vc the speed the first
    ramp reaches (w1 for B); ok (S, J) False where that needs a reversal (the slowest
    profile covers more than ad).  T must be at least each joint's :func:`least_time`."""
    ad, w0, w1 = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (ad, w0, w1)))
    T = np.broadcast_to(np.asarray(T, float), ad.shape)
    vmax, amax, jmax = _limits(ad.shape, vmax, amax, jmax)
    with np.errstate(all="ignore"):
        lo, hi = np.minimum(w0, w1), np.maximum(w0, w1)
        ts = _pulse(hi - lo, amax, jmax, False)
        mid = 0.5 * (lo + hi) * ts
        tb = np.maximum(T - ts, 0.0)
        d_lo, d_hi = lo * tb + mid, hi * tb + mid
        above, below = ad >= d_hi, ad < d_lo
        c0 = np.zeros_like(ad)
        vc = np.where(above, hi, np.where(below, lo, w1))
        ok = np.ones(ad.shape, dtype=bool)
        moving = above | below
        if moving.any():
            # The edge of the family for T: the highest vc whose ramps fit in T (at most
            # vmax) above hi, the lowest (at least 0) below lo; then the vc between that
            # edge and hi (lo) covering ad.  Both sides in one solve each.
            m = np.flatnonzero(moving.ravel())
            g = lambda a: a.ravel()[m]  # noqa: E731
            W0, W1, TT, AD, VM, AM, JM, LO, HI = map(g, (w0, w1, T, ad, vmax, amax, jmax,
                                                         lo, hi))
            up = g(above)
            side = np.where(up, 1.0, -1.0)
            aj = AM / JM
            # both pulses long: (2 vc - w0 - w1) / a + 2 a / j = T (above), mirrored below
            guess = np.where(up, 0.5 * (AM * (TT - 2.0 * aj) + W0 + W1),
                             0.5 * (W0 + W1 - AM * (TT - 2.0 * aj)))
            edge = _increasing_root(_ramps_fit, np.where(up, HI, 0.0), np.where(up, VM, LO),
                                    W0, W1, TT, side, AM, JM, guess=guess)
            d_edge = _profile_distance(edge, W0, W1, TT, AD, AM, JM)[0]
            reach = up & (d_edge <= 0)                 # the edge itself covers ad
            fine = ~up & (d_edge < 0)
            ok.ravel()[m] = up | (d_edge <= AD * 1e-12 + 1e-300)
            # both long: above vc^2 - a B vc - a (C0 - ad) = 0, the smaller root; below
            # vc^2 + a B vc + a (C1 - ad) = 0, the larger root
            B_up = TT + (W0 + W1) / AM - aj
            C_up = 0.5 * (W0 + W1) * aj - 0.5 * (W0 * W0 + W1 * W1) / AM - AD
            B_dn = TT - (W0 + W1) / AM - aj
            C_dn = 0.5 * (W0 * W0 + W1 * W1) / AM + 0.5 * (W0 + W1) * aj - AD
            guess = np.where(up, 0.5 * (AM * B_up - np.sqrt(AM * AM * B_up * B_up
                                                            + 4.0 * AM * C_up)),
                             0.5 * (np.sqrt(AM * AM * B_dn * B_dn - 4.0 * AM * C_dn)
                                    - AM * B_dn))
            v = _increasing_root(_profile_distance,
                                 np.where(up, HI, np.where(fine, edge, LO)),
                                 np.where(up, np.where(reach, HI, edge), LO),
                                 W0, W1, TT, AD, AM, JM, guess=guess)
            vc.ravel()[m] = np.where(up, np.where(reach, edge, v), np.where(fine, v, edge))
        between = ~above & ~below
        if between.any():
            # B: c0 at w0, the ramp, Tb - c0 at w1 cover w1 Tb + mid - (w1 - w0) c0
            gap = w1 - w0
            c = np.where(gap != 0, (w1 * tb + mid - ad) / np.where(gap != 0, gap, 1.0), 0.0)
            c0 = np.where(between, np.clip(c, 0.0, tb), 0.0)
    return c0, np.clip(vc, 0.0, vmax), ok


# ---------------------------------------------------------------------------- waypoints
def safe_speeds(ad, free, vmax, amax, jmax):
    """Waypoint speeds (K, J) that every segment (S, J) can meet one way at any duration
    T >= its least time: w0 t(w0) + w1 t(w1) <= d suffices (the slowest one-way profile,
    down to the lowest speed the ramps allow in T, never covers more).  vmax at every
    free knot, scaled down pairwise by a common factor per segment."""
    w = np.where(free, vmax, 0.0)
    w0, w1 = w[:-1], w[1:]

    def need(f):
        return _safe_excess(f, w0, w1, ad, amax, jmax)[0] + ad

    with np.errstate(all="ignore"):
        over = need(np.ones_like(ad)) > ad
        f = np.ones_like(ad)
        if over.any():
            root = _increasing_root(_safe_excess, 0.0, 1.0, w0, w1, ad, amax, jmax)
            f = np.where(over, root * (1.0 - 1e-12), 1.0)
    g = np.ones_like(w)
    g[:-1] = f
    g[1:] = np.minimum(g[1:], f)
    return w * g


def _safe_excess(f, w0, w1, ad, amax, jmax):
    """f w0 t(f w0) + f w1 t(f w1) - ad and its slope in the factor f."""
    a, b = f * w0, f * w1
    ta, _, ea = _pulse(a, amax, jmax)
    tb, _, eb = _pulse(b, amax, jmax)
    # d(w t(w))/dw = t + w t' = 2 (t - e)
    return a * ta + b * tb - ad, 2.0 * (w0 * (ta - ea) + w1 * (tb - eb))


# ---------------------------------------------------------------------------- cubic
def switch_knots(starts: np.ndarray, switches: np.ndarray, T: np.ndarray,
                 merge: float = KNOT_MERGE) -> np.ndarray:
    """Knot times: the waypoint times ``starts`` (S + 1,) and every switch time
    (S, n) (local to its segment of duration T (S, 1)) strictly inside its segment,
    sorted, those within ``merge`` s of the previous candidate or of a segment end
    dropped."""
    inner = (switches > merge) & (switches < T - merge)
    cand = (starts[:-1, None] + switches)[inner]
    cand.sort()
    if cand.size:
        keep = np.empty(cand.size, dtype=bool)
        keep[0] = True
        np.greater(cand[1:] - cand[:-1], merge, out=keep[1:])
        cand = cand[keep]
    # The sorted union of the waypoint times and the candidates, as np.union1d makes it.
    knots = np.concatenate([starts, cand])
    knots.sort()
    new = np.empty(knots.size, dtype=bool)
    new[0] = True
    np.not_equal(knots[1:], knots[:-1], out=new[1:])
    return knots[new]


def piece_segments(knots: np.ndarray, starts: np.ndarray) -> tuple:
    """(seg, tau, tau_mid): the segment (N,) of each knot interval and its start and
    midpoint times (N,) local to that segment."""
    t0k, mid = knots[:-1], 0.5 * (knots[:-1] + knots[1:])
    seg = np.searchsorted(starts, mid, side="right") - 1
    np.minimum(np.maximum(seg, 0, out=seg), starts.size - 2, out=seg)   # np.clip's values
    return seg, t0k - starts[seg], mid - starts[seg]


def to_cubic(p, sgn, ad, w, c0, vc, T, starts, amax, jmax, names,
             kind="jerk_limited") -> PiecewiseCubic:
    """The synchronised profiles as one PiecewiseCubic: waypoints p (K, J), motion sign
    sgn and distance ad (S, J), waypoint speeds w (K, J), profiles (c0, vc) (S, J) from
    :func:`synchronise`, segment durations T (S,) starting at ``starts`` (K,)."""
    S, J = ad.shape
    w0, w1 = w[:-1], w[1:]
    TS = T[:, None]
    jm = np.broadcast_to(jmax, ad.shape)
    am = np.broadcast_to(amax, ad.shape)
    s0, s1 = np.sign(vc - w0), np.sign(w1 - vc)
    tj0, ta0, ap0 = _pulse_shape(np.abs(vc - w0), am, jm)
    tj1, ta1, ap1 = _pulse_shape(np.abs(w1 - vc), am, jm)
    r0 = 2.0 * tj0 + ta0
    b1, b4 = c0, c0 + r0
    b2, b3 = c0 + tj0, c0 + tj0 + ta0
    b7 = TS - tj1
    b6 = b7 - ta1
    b5 = np.maximum(b6 - tj1, b4)
    bounds = np.stack([b1, b2, b3, b4, b5, b6, b7], axis=-1)       # (S, J, 7)
    # rounding must not leave the switch times out of order (or past T)
    bounds = np.minimum(np.maximum.accumulate(bounds, axis=-1), TS[..., None])
    # Anchors of the eight phases: time, x, v, a (unsigned, along the motion) and jerk.
    zero = np.zeros_like(ad)
    x1 = w0 * c0
    v2 = w0 + s0 * 0.5 * jm * tj0 * tj0
    x2 = x1 + w0 * tj0 + s0 * jm * tj0 ** 3 / 6.0
    v3 = v2 + s0 * ap0 * ta0
    x3 = x2 + v2 * ta0 + s0 * 0.5 * ap0 * ta0 * ta0
    x4 = x1 + 0.5 * (w0 + vc) * r0
    v6 = w1 - s1 * 0.5 * jm * tj1 * tj1
    x6 = ad - w1 * tj1 + s1 * jm * tj1 ** 3 / 6.0
    v5 = v6 - s1 * ap1 * ta1
    x5 = x6 - v6 * ta1 + s1 * 0.5 * ap1 * ta1 * ta1
    TT = np.broadcast_to(TS, ad.shape)
    at = np.stack([zero, b1, b2, b3, b4, b6, b7, TT], axis=-1)
    ax = np.stack([zero, x1, x2, x3, x4, x5, x6, ad], axis=-1)
    av = np.stack([w0, w0, v2, v3, vc, v5, v6, w1], axis=-1)
    aa = np.stack([zero, zero, s0 * ap0, s0 * ap0, zero, s1 * ap1, s1 * ap1, zero], axis=-1)
    aj = np.stack([zero, s0 * jm, zero, -s0 * jm, zero, s1 * jm, zero, -s1 * jm], axis=-1)
    sw = bounds.reshape(S, 7 * J)
    # Only switch times a few ulps apart are merged (8 ulps of the last time, so a
    # stretch cannot make two knots collide): a merged phase of jerk j and length e
    # costs an acceleration jump of about j e at the next knot.
    knots = switch_knots(starts, sw, TS, merge=8.0 * float(np.spacing(starts[-1])))
    seg, tau, tau_m = piece_segments(knots, starts)
    # each piece from the phase at its midpoint: at its start a switch time may differ
    # from its knot by the rounding of the absolute times
    phase = np.sum(tau_m[:, None, None] >= bounds[seg], axis=-1)       # (N, J)
    idx = (seg[:, None] * J + np.arange(J)[None, :]) * 8 + phase
    pick = lambda a: a.reshape(-1).take(idx)  # noqa: E731  anchor per piece and joint
    dt = tau[:, None] - pick(at)
    X, V, A, Jk = pick(ax), pick(av), pick(aa), pick(aj)
    x = X + dt * (V + dt * (0.5 * A + dt * Jk / 6.0))
    v = V + dt * (A + 0.5 * dt * Jk)
    a = A + dt * Jk
    s = sgn[seg]
    coeffs = np.empty((knots.size - 1, 4, J))
    coeffs[:, 0] = p[:-1][seg] + s * x
    coeffs[:, 1] = s * v
    coeffs[:, 2] = 0.5 * s * a
    coeffs[:, 3] = s * Jk / 6.0
    return PiecewiseCubic(knots, coeffs, joint_names=names, kind=kind)


# ---------------------------------------------------------------------------- phases
def phase_states(v0, a0, t, j):
    """Integrate phases of constant jerk from a start state: v0, a0 (..., ) rad/s and
    rad/s^2, phase durations t and jerks j (..., n) s and rad/s^3 -> (x, v, a) (..., n + 1)
    at every phase boundary (x from 0; the first column is the start), as one array
    (3, ..., n + 1)."""
    out = np.empty((3,) + t.shape[:-1] + (t.shape[-1] + 1,))
    x, v, a = out
    jt = j * t
    a[..., 0] = a0
    np.cumsum(jt, axis=-1, out=a[..., 1:])
    a[..., 1:] += a[..., :1]
    a_in = a[..., :-1]
    v[..., 0] = v0
    np.cumsum(t * (a_in + 0.5 * jt), axis=-1, out=v[..., 1:])
    v[..., 1:] += v[..., :1]
    x[..., 0] = 0.0
    np.cumsum(t * (v[..., :-1] + t * (0.5 * a_in + jt / 6.0)), axis=-1, out=x[..., 1:])
    return out


def lowest_velocity(v, a, t, j):
    """Least velocity (...,) over phases of constant jerk whose boundary states are v, a
    (..., n + 1) (from :func:`phase_states`), durations t and jerks j (..., n): the
    boundaries and, inside a phase, the vertex where the acceleration crosses zero."""
    with np.errstate(all="ignore"):
        tau = np.where(j != 0.0, -a[..., :-1] / np.where(j != 0.0, j, 1.0), 0.0)
    # np.minimum / np.maximum, not np.clip: the same values without clip's Python layer
    tau = np.minimum(np.maximum(tau, 0.0, out=tau), t, out=tau)
    vertex = v[..., :-1] + tau * (a[..., :-1] + 0.5 * tau * j)
    return np.minimum(v.min(axis=-1), vertex.min(axis=-1))


def phases_to_cubic(p, states, t, j, starts, names, kind="jerk_limited") -> PiecewiseCubic:
    """Phases of constant jerk between waypoints as one PiecewiseCubic: waypoints p
    (K, J) rad, the phase durations t and jerks j (S, J, n) of each joint's move in each
    segment (Ruckig's seven phases, say) and their boundary states (x, v, a)
    (3, S, J, n + 1) (from :func:`phase_states`, x from the segment's start waypoint; or
    Ruckig's own, absolute, with p zero: :func:`trajgen.online.to_cubic`), segments
    starting at ``starts`` (K,) s.  The knots are the waypoint times and the union of
    every joint's phase boundaries (those a few ulps apart merged); each piece is
    anchored at the start of its joint's phase, integrated from the waypoint before; a
    phase past the segment's end is cut there, and the last one lasts to it."""
    S, J, n = t.shape
    TS = (starts[1:] - starts[:-1])[:, None]
    # each phase's start time (S, J, n + 1), the first 0 and the last phase's end
    # after it: indexed as the boundary states are
    at_time = np.empty((S, J, n + 1))
    at_time[..., 0] = 0.0
    bounds = at_time[..., 1:]                                           # phase ends
    np.cumsum(t, axis=-1, out=bounds)
    np.minimum(bounds, TS[..., None], out=bounds)
    knots = switch_knots(starts, bounds[..., :-1].reshape(S, (n - 1) * J), TS,
                         merge=8.0 * float(np.spacing(starts[-1])))
    seg, tau, tau_m = piece_segments(knots, starts)
    # each piece from the phase at its midpoint (the last phase takes what is left)
    # (counted over a leading axis: numpy sums a short last axis row by row)
    ends = bounds[..., :-1].transpose(2, 0, 1)[:, seg]                  # (n - 1, N, J)
    passed = np.greater_equal(tau_m[None, :, None], ends).view(np.uint8)
    phase = passed.sum(axis=0, dtype=np.uint8).astype(np.intp)            # (N, J)
    row = seg[:, None] * J + np.arange(J)[None, :]                         # (N, J)
    Jk = j.reshape(-1).take(row * n + phase)      # the jerk of each piece's phase
    at = row * (n + 1) + phase                    # ... its start in (S, J, n + 1) arrays
    dt = tau[:, None] - at_time.reshape(-1).take(at)
    X, V, A = np.reshape(states, (3, -1)).take(at, axis=1)
    djk = dt * Jk
    coeffs = np.empty((knots.size - 1, 4, J))
    coeffs[:, 0] = p[:-1][seg] + X + dt * (V + dt * (0.5 * A + djk / 6.0))
    coeffs[:, 1] = V + dt * (A + 0.5 * dt * Jk)
    coeffs[:, 2] = 0.5 * (A + djk)
    coeffs[:, 3] = Jk / 6.0
    if np.count_nonzero(np.isfinite(coeffs)) < coeffs.size:   # the constructor says where
        return PiecewiseCubic(knots, coeffs, joint_names=names, kind=kind)
    # Knots strictly increasing by construction (switch_knots), coefficients finite and
    # made here: what the constructor would check and copy.
    return PiecewiseCubic._checked(as_times(knots), coeffs, joint_names=names, kind=kind)
