"""Benchmark: jerk-limited timing (plan with max_jerk) against Ruckig and TOPP-RA, ratios
in one run.

Six joints with the WidowX 250 (wx250s) velocity and acceleration limits and a jerk limit
per joint of 5-10 x its acceleration limit (drawn once, fixed seed).

1. Rest-to-rest moves to random targets (middle half of each range): duration trajgen /
   Ruckig (pip ``ruckig``, time-synchronised, the same three limits), median (target
   <= 1.02) and worst.
2. 5, 20 and 100 random untimed waypoints: trajgen's jerk-limited plan through them
   against Ruckig visiting them one state-to-state move at a time through rest (target
   <= 0.90 at each size: trajgen keeps moving through waypoints and turns at full
   acceleration), against the zero-acceleration plan (every waypoint passed at zero
   acceleration, the planner before turns kept theirs; also the fallback), against
   trajgen's own acceleration-only Hermite plan (the price of the jerk limit), and
   TOPP-RA's duration printed beside as a reference (velocity and acceleration limits on
   its spline path, as in bench_timing_toppra.py: optimal on its own path only, not a
   bound).  Compute time trajgen / TOPP-RA, medians over alternating runs, in wall time
   and in process CPU time (steadier when other jobs load the machine); target <= 0.1 at
   5 waypoints.  Every plan passes the exact checker (limits, jerk, no acceleration
   jumps) and the exact waypoint-bracket check before it counts.

    python benchmarks/bench_jerk.py [--runs N] [--moves N] [--seed S] [--segments]

--segments also prints, per segment (5 and 20 waypoints; the sums at 100), trajgen's
time, Ruckig's through rest and a lower bound for any plan that keeps every joint one way
between waypoints (:func:`segment_bounds`), and the joint that sets the segment's time.
The limits are read from configs/robots/wx250s.toml.

Compute is also timed with both in the same cache state: each right after a call of its
own (warm) and each right after a 64 MB write (cold); the alternation above lets
TOPP-RA find the caches as it left them (trajgen's plan is small) and trajgen find them
emptied by TOPP-RA.

Measured on the shipped limits (the torque rule of issue 20: shoulder 0.689 rad/s, 2.63
rad/s^2; Ruckig 0.19.4, 2-CPU machine at load 7-8 from other jobs; branch i21-through):
rest to rest 1.000000 median and worst; through waypoints / Ruckig through rest 0.888,
0.906, 0.896 at 5, 20, 100 (main before the boost of the joint that sets a segment's
time: 0.904, 0.906, 0.897; / zero acceleration 0.947, 0.929, 0.924); the lower bound
for one-way plans / Ruckig through rest 0.885, 0.897, 0.890, so the 0.90 target has at
most 0.3 % to spare at 20 waypoints for any one-way plan on this draw.  Compute at 5
waypoints / TOPP-RA in CPU time, two runs each alternating with main's code at load 4-7:
alternating 0.107, 0.094 (main 0.097, 0.093), warm 0.091, 0.065 (0.059, 0.066), cold
0.123, 0.111 (0.104, 0.101): about 5 % slower than main (the boost's array block).  At 20
and 100 waypoints 0.04 x and 0.02 x.
Before issue 20's limits (shoulder 2.51 rad/s, 4.8 rad/s^2): through rest 0.878, 0.873,
0.861 (/ zero acceleration 0.931, 0.897, 0.886); compute at 5 waypoints 0.088-0.113 x
in CPU time alternating (i21-compute, i21-compute2; docs/jerk-timing.md).
"""

from __future__ import annotations

import argparse
import logging
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import trajgen  # noqa: E402
from benchmarks.bench_timing_toppra import timed_pair, toppra_plan, waypoints  # noqa: E402
from trajgen import scurve  # noqa: E402
from trajgen.robot import load_robot  # noqa: E402
from trajgen.timing import _hold_segments, _plan_jerk_limited, within_brackets  # noqa: E402

ROBOT = Path(__file__).resolve().parents[1] / "configs" / "robots" / "wx250s.toml"
CASES = (5, 20, 100)


def ruckig_move(p0, p1, vmax, amax, jmax):
    """Ruckig's duration of one rest-to-rest move."""
    from ruckig import InputParameter, Result, Ruckig, Trajectory

    J = len(p0)
    inp = InputParameter(J)
    inp.current_position, inp.target_position = list(p0), list(p1)
    inp.current_velocity = inp.current_acceleration = [0.0] * J
    inp.target_velocity = inp.target_acceleration = [0.0] * J
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = (list(vmax), list(amax),
                                                            list(jmax))
    out = Trajectory(J)
    if Ruckig(J).calculate(inp, out) not in (Result.Working, Result.Finished):
        raise RuntimeError("ruckig refused a rest-to-rest move")
    return out.duration


def envelope(a0, vmax, amax, jmax, dt, n):
    """Distance (rad) (n,) covered by t = 0, dt, ... of one joint's fastest one-way motion
    from rest in velocity at acceleration a0 >= 0 (a turn's state leaving it; 0: at
    rest): Ruckig's velocity interface to vmax at zero acceleration, then vmax.  By the
    time it has covered any distance, no one-way motion from that state has covered more
    (its velocity is the most at every instant)."""
    from ruckig import ControlInterface, InputParameter, Result, Ruckig, Trajectory

    inp = InputParameter(1)
    inp.control_interface = ControlInterface.Velocity
    inp.current_position, inp.current_velocity, inp.current_acceleration = [0.0], [0.0], [a0]
    inp.target_velocity, inp.target_acceleration = [vmax], [0.0]
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = [vmax], [amax], [jmax]
    out = Trajectory(1)
    if Ruckig(1).calculate(inp, out) not in (Result.Working, Result.Finished):
        raise RuntimeError("ruckig refused a velocity ramp")
    pr = out.profiles[0][0]
    t, j = np.array(pr.t), np.array(pr.j)
    x, v, a = scurve.phase_states(np.array(0.0), np.array(a0), t, j)
    start = np.concatenate([[0.0], np.cumsum(t)])
    tau = np.arange(n) * dt
    k = np.clip(np.searchsorted(start, tau, side="right") - 1, 0, t.size)
    jj = np.append(j, 0.0)[k]
    h = tau - start[k]
    return x[k] + h * (v[k] + h * (0.5 * a[k] + h * jj / 6.0))


def segment_bounds(wp, vmax, amax, jmax, dt=1e-4):
    """(S,) s: a lower bound on each segment's duration for any plan that keeps every
    joint one way between waypoints (the bracket guarantee), at rest at the ends: per
    joint, the fastest it could cover its step leaving and entering the waypoints in
    their best states, max over the joints.  A turn: zero velocity at amax into the
    step (:func:`envelope`); the ends: rest; passing: at most c = min(vmax,
    sqrt(2 amax x)) (x the distance back to where its run one way began and on to where
    it ends: no motion within amax is faster after or before x), then accelerating at
    amax up to vmax (jerk ignored there).  Each joint alone, the states of neighbouring
    segments not tied together: a bound, not a plan (to dt)."""
    K, J = wp.shape
    step = np.diff(wp, axis=0)
    d, sgn = np.abs(step), np.sign(step)
    turn = np.zeros((K, J), dtype=bool)
    turn[1:-1] = sgn[:-1] * sgn[1:] < 0
    passing = np.zeros((K, J), dtype=bool)
    passing[1:-1] = sgn[:-1] * sgn[1:] > 0
    at = np.arange(K)[:, None]
    last = np.maximum.accumulate(np.where(passing, 0, at), axis=0)
    nxt = np.minimum.accumulate(np.where(passing, K - 1, at)[::-1], axis=0)[::-1]
    cols = np.arange(J)[None, :]
    run = np.minimum(np.abs(wp - wp[last, cols]), np.abs(wp[nxt, cols] - wp))
    cap = np.minimum(vmax, np.sqrt(2.0 * amax * run))
    n = int(np.ceil((1.0 + 2.0 * d.max(initial=0.0) / vmax.min()) / dt)) + 1
    tau = np.arange(n) * dt
    rest_env = [envelope(0.0, vmax[j], amax[j], jmax[j], dt, n) for j in range(J)]
    turn_env = [envelope(amax[j], vmax[j], amax[j], jmax[j], dt, n) for j in range(J)]

    def ends(k, j):
        if k in (0, K - 1) or not (turn[k, j] or passing[k, j]):
            return rest_env[j]
        if turn[k, j]:
            return turn_env[j]
        c = cap[k, j]
        ramp = (vmax[j] - c) / amax[j]
        return np.where(tau <= ramp, c * tau + 0.5 * amax[j] * tau ** 2,
                        c * ramp + 0.5 * amax[j] * ramp ** 2 + vmax[j] * (tau - ramp))

    out = np.zeros(K - 1)
    for k in range(K - 1):
        for j in range(J):
            if d[k, j] == 0.0:
                continue
            F, B = ends(k, j), ends(k + 1, j)
            lo, hi = 0, n - 1          # the most distance in m steps: min_s F(s) + B(m - s)
            while hi - lo > 1:
                m = (lo + hi) // 2
                s = np.arange(m + 1)
                if (F[s] + B[m - s]).min() >= d[k, j]:
                    hi = m
                else:
                    lo = m
            out[k] = max(out[k], lo * dt)
    return out


def print_segments(n, wp, vmax, amax, jmax, times):
    """Per segment (up to 20 waypoints; the sums always): trajgen's time, Ruckig through
    rest, the lower bound, the joint with the longest rest-to-rest move and how it
    passes each end (rest, turn, pass)."""
    T = np.diff(times)
    rr = np.array([ruckig_move(a, b, vmax, amax, jmax) for a, b in zip(wp, wp[1:])])
    lb = segment_bounds(wp, vmax, amax, jmax)
    d = np.diff(wp, axis=0)
    slow = scurve.rest_to_rest_time(d, vmax, amax, jmax).argmax(axis=1)
    side = np.sign(d[:-1]) * np.sign(d[1:])
    how = np.full((len(wp), wp.shape[1]), "rest", dtype=object)
    how[1:-1] = np.where(side < 0, "turn", np.where(side > 0, "pass", "still"))
    print(f"{n} waypoints, per segment: {'T':>7} {'ruckig':>7} {'bound':>7} "
          f"{'/ruckig':>7} {'/bound':>7}  slowest joint, its ends")
    for k in range(len(T) if len(T) < 20 else 0):
        j = slow[k]
        print(f"  {k:>4} {T[k]:>14.3f} {rr[k]:>7.3f} {lb[k]:>7.3f} {T[k] / rr[k]:>7.3f} "
              f"{T[k] / lb[k]:>7.3f}  {j} {how[k, j]}-{how[k + 1, j]}")
    print(f"  sum  {T.sum():>14.3f} {rr.sum():>7.3f} {lb.sum():>7.3f} "
          f"{T.sum() / rr.sum():>7.4f} {T.sum() / lb.sum():>7.4f}  (bound / ruckig "
          f"{lb.sum() / rr.sum():.4f})")


#: bytes written before each cold timing: more than this machine's last-level cache
_FLUSH_BYTES = 64 << 20


def timed_same_state(fa, fb, runs, clock, state):
    """Median times (s) of fa and fb on ``clock``, each timed call in the same cache state
    for both: ``state`` "warm" (right after an untimed call of the same function) or
    "cold" (right after writing _FLUSH_BYTES, which evicts both alike); the order of the
    two alternates run by run.  (seconds a, seconds b)."""
    flush = np.zeros(_FLUSH_BYTES // 8) if state == "cold" else None
    times = ([], [])
    for r in range(runs):
        for i in ((0, 1) if r % 2 == 0 else (1, 0)):
            fn = (fa, fb)[i]
            if flush is None:
                fn()
            else:
                flush[:] = r
            t0 = clock()
            fn()
            times[i].append(clock() - t0)
    return statistics.median(times[0]), statistics.median(times[1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=21, help="runs per timing median")
    ap.add_argument("--moves", type=int, default=300, help="rest-to-rest moves")
    ap.add_argument("--seed", type=int, default=20261215)
    ap.add_argument("--segments", action="store_true",
                    help="also print, per segment, trajgen's time against Ruckig through "
                         "rest and a lower bound for any one-way plan (5 and 20 waypoints; "
                         "the sums at 100)")
    args = ap.parse_args(argv)
    logging.getLogger("toppra").setLevel(logging.ERROR)
    robot = load_robot(ROBOT)
    vmax, amax = robot.max_velocity, robot.max_acceleration
    lower, upper = robot.lower, robot.upper
    rng = np.random.default_rng(args.seed)
    jmax = amax * rng.uniform(5.0, 10.0, amax.size)
    print(f"robot {robot.name}: vmax {vmax.tolist()} rad/s, amax {amax.tolist()} rad/s^2, "
          f"jmax {np.round(jmax, 1).tolist()} rad/s^3; seed {args.seed}")

    ratios = []
    for _ in range(args.moves):
        p = waypoints(rng, 2, lower, upper)
        ours = trajgen.plan_times(p, vmax, amax, "hermite", max_jerk=jmax).duration
        ratios.append(ours / ruckig_move(p[0], p[1], vmax, amax, jmax))
    med, worst = statistics.median(ratios), max(ratios)
    print(f"rest-to-rest, {args.moves} moves: duration trajgen / Ruckig median {med:.6f} "
          f"(target <= 1.02), worst {worst:.6f}, best {min(ratios):.6f}")

    header = (f"{'waypoints':>9} {'T jerk':>8} {'T ruckig':>9} {'/ruckig':>8} "
              f"{'T zero-a':>9} {'/zero-a':>8} {'T hermite':>9} {'/hermite':>9} "
              f"{'T toppra':>9} {'ms jerk':>8} {'ms toppra':>9} {'wall ratio':>10} "
              f"{'cpu ms':>7} {'cpu toppra':>10} {'cpu ratio':>9}")
    print(header)
    print("-" * len(header))
    through_ok, cpu5 = True, None
    compute, segments = [], []
    for n in CASES:
        wp = waypoints(rng, n, lower, upper)
        ours = lambda: trajgen.plan_times(wp, vmax, amax, "hermite", lower=lower,  # noqa: E731
                                          upper=upper, max_jerk=jmax)
        tp, tp_time, tr, tr_time = timed_pair(lambda: toppra_plan(wp, vmax, amax), ours,
                                              args.runs)
        _, tp_cpu, _, tr_cpu = timed_pair(lambda: toppra_plan(wp, vmax, amax), ours,
                                          args.runs, clock=time.process_time)
        rep = trajgen.check_overshoot(tr, None, None, vmax, amax, max_jerk=jmax,
                                      max_acceleration_jump=0.0, from_rest=True)
        times = trajgen.timing.plan(wp, vmax, amax, "hermite", max_jerk=jmax).times
        if not rep.ok or not within_brackets(tr, times, wp):
            raise RuntimeError(f"jerk-limited plan fails its check:\n{rep.table()}")
        through_rest = sum(ruckig_move(a, b, vmax, amax, jmax) for a, b in zip(wp, wp[1:]))
        if args.segments:
            segments.append((n, wp, times))
        zero_a = _plan_jerk_limited(wp, vmax, amax, jmax, _hold_segments(wp), 0.5,
                                    None)[2].duration
        hermite = trajgen.plan_times(wp, vmax, amax, "hermite").duration
        ratio = tr.duration / through_rest
        through_ok &= ratio <= 0.90
        if n == 5:
            cpu5 = (tr_time / tp_time, tr_cpu / tp_cpu)
        row = [n, tr_time / tp_time, tr_cpu / tp_cpu]
        for state in ("warm", "cold"):
            for clock in (time.perf_counter, time.process_time):
                a, b = timed_same_state(lambda: toppra_plan(wp, vmax, amax), ours,
                                        args.runs, clock, state)
                row.append(b / a)
        compute.append(row)
        print(f"{n:>9} {tr.duration:>8.3f} {through_rest:>9.3f} {ratio:>8.3f} "
              f"{zero_a:>9.3f} {tr.duration / zero_a:>8.3f} {hermite:>9.3f} "
              f"{tr.duration / hermite:>9.3f} {tp.duration:>9.3f} {tr_time * 1e3:>8.2f} "
              f"{tp_time * 1e3:>9.2f} {tr_time / tp_time:>10.3f} {tr_cpu * 1e3:>7.2f} "
              f"{tp_cpu * 1e3:>10.2f} {tr_cpu / tp_cpu:>9.3f}")
    print("compute trajgen / TOPP-RA (medians of --runs timings): alternating = each "
          "right after the other's call (as above: TOPP-RA finds the caches warm from "
          "trajgen's small plan, trajgen finds them cold); warm = each right after its own "
          "call; cold = each right after a 64 MB write")
    head = (f"{'waypoints':>9} {'alt wall':>9} {'alt cpu':>8} {'warm wall':>10} "
            f"{'warm cpu':>9} {'cold wall':>10} {'cold cpu':>9}")
    print(head)
    print("-" * len(head))
    for n, *r in compute:
        print(f"{n:>9} {r[0]:>9.3f} {r[1]:>8.3f} {r[2]:>10.3f} {r[3]:>9.3f} {r[4]:>10.3f} "
              f"{r[5]:>9.3f}")
    for n, wp, times in segments:
        print_segments(n, wp, vmax, amax, jmax, times)
    met = med <= 1.02 and through_ok and max(cpu5) <= 0.1
    print(f"rest-to-rest median {med:.4f} (target <= 1.02); through waypoints / Ruckig "
          f"through rest {'<=' if through_ok else 'NOT all <='} 0.90; compute at 5 "
          f"waypoints / TOPP-RA: wall {cpu5[0]:.3f}, cpu {cpu5[1]:.3f} (target <= 0.1): "
          f"{'targets met' if met else 'MISSED'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
