"""Benchmark: trajgen's timing planner against TOPP-RA on random waypoints.

Six joints with the WidowX 250 (wx250s) velocity and acceleration limits; 5, 20 and 100
random waypoints (fixed seed) drawn inside the middle half of each joint's range.
TOPP-RA (toppra, benchmark-only extra) times its SplineInterpolator path through the same
waypoints under JointVelocityConstraint and JointAccelerationConstraint; trajgen plans
``kind="hermite"`` and ``kind="catmull_rom"``.  Printed per case and kind: the duration
ratio trajgen / TOPP-RA (targets: hermite <= 1.15, catmull_rom <= 1.35), the ratio of
median compute times over several alternating runs (target <= 0.1; TOPP-RA's time is
measured again next to each kind), and the worst limit excess of
each: trajgen's by its exact checker, TOPP-RA's by dense sampling (1 ms grid).

    python benchmarks/bench_timing_toppra.py [--runs N] [--seed S]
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
from trajgen.robot import load_robot  # noqa: E402

ROBOT = Path(__file__).resolve().parents[1] / "configs" / "robots" / "wx250s.toml"
CASES = (5, 20, 100)
KINDS = ("hermite", "catmull_rom")
TARGET = {"hermite": 1.15, "catmull_rom": 1.35}


def waypoints(rng, n, lower, upper):
    """(n, J) uniform in the middle half of each joint range."""
    mid, half = 0.5 * (lower + upper), 0.25 * (upper - lower)
    return rng.uniform(mid - half, mid + half, size=(n, lower.size))


def toppra_plan(wp, vmax, amax):
    import toppra as ta
    import toppra.algorithm as algo
    import toppra.constraint as constraint

    path = ta.SplineInterpolator(np.linspace(0.0, 1.0, wp.shape[0]), wp)
    vel = constraint.JointVelocityConstraint(np.column_stack([-vmax, vmax]))
    acc = constraint.JointAccelerationConstraint(np.column_stack([-amax, amax]))
    inst = algo.TOPPRA([vel, acc], path, parametrizer="ParametrizeConstAccel")
    return inst.compute_trajectory(0.0, 0.0)


def sampled_excess(traj, vmax, amax, step=1e-3):
    """Worst limit excess of a toppra trajectory on a dense grid: (velocity, accel)."""
    ts = np.linspace(0.0, traj.duration, int(traj.duration / step) + 2)
    ev = np.max(np.abs(traj(ts, 1)) - vmax)
    ea = np.max(np.abs(traj(ts, 2)) - amax)
    return max(float(ev), 0.0), max(float(ea), 0.0)


def timed_pair(fa, fb, runs, clock=time.perf_counter):
    """Median times of fa and fb on ``clock`` (wall time by default; time.process_time
    counts only this process's CPU, steadier on a loaded machine), run alternately so
    machine load hits both alike: (result a, seconds a, result b, seconds b)."""
    ta, tb = [], []
    for _ in range(runs):
        t0 = clock()
        a = fa()
        t1 = clock()
        b = fb()
        t2 = clock()
        ta.append(t1 - t0)
        tb.append(t2 - t1)
    return a, statistics.median(ta), b, statistics.median(tb)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=9, help="runs per timing median")
    ap.add_argument("--seed", type=int, default=20261213)
    args = ap.parse_args(argv)
    logging.getLogger("toppra").setLevel(logging.ERROR)
    robot = load_robot(ROBOT)
    vmax, amax = robot.max_velocity, robot.max_acceleration
    lower, upper = robot.lower, robot.upper
    rng = np.random.default_rng(args.seed)
    print(f"robot {robot.name}: vmax {vmax.tolist()} rad/s, amax {amax.tolist()} rad/s^2; "
          f"seed {args.seed}, {args.runs} runs per median")
    header = (f"{'waypoints':>9} {'kind':<12} {'T trajgen':>10} {'T toppra':>10} "
              f"{'T ratio':>8} {'ms trajgen':>11} {'ms toppra':>10} {'cpu ratio':>10} "
              f"{'excess trajgen (v, a)':>24} {'excess toppra (v, a)':>24}")
    print(header)
    print("-" * len(header))
    worst = {k: 0.0 for k in KINDS}
    worst_cpu = 0.0
    for n in CASES:
        wp = waypoints(rng, n, lower, upper)
        for kind in KINDS:
            tp, tp_time, tr, tr_time = timed_pair(
                lambda: toppra_plan(wp, vmax, amax),
                lambda: trajgen.plan_times(wp, vmax, amax, kind=kind, lower=lower,
                                           upper=upper), args.runs)
            tp_ex = sampled_excess(tp, vmax, amax)
            rep = trajgen.check_overshoot(tr, None, None, vmax, amax, brackets=False)
            ratio, cpu = tr.duration / tp.duration, tr_time / tp_time
            worst[kind] = max(worst[kind], ratio)
            worst_cpu = max(worst_cpu, cpu)
            print(f"{n:>9} {kind:<12} {tr.duration:>10.3f} {tp.duration:>10.3f} "
                  f"{ratio:>8.3f} {tr_time * 1e3:>11.2f} {tp_time * 1e3:>10.2f} "
                  f"{cpu:>10.3f} "
                  f"{rep.worst('velocity'):>11.2e}, {rep.worst('acceleration'):>10.2e} "
                  f"{tp_ex[0]:>11.2e}, {tp_ex[1]:>10.2e}")
    met = all(worst[k] <= TARGET[k] for k in KINDS) and worst_cpu <= 0.1
    print(f"worst duration ratio: hermite {worst['hermite']:.3f} (target <= 1.15), "
          f"catmull_rom {worst['catmull_rom']:.3f} (target <= 1.35); worst compute "
          f"ratio {worst_cpu:.3f} (target <= 0.1): {'targets met' if met else 'MISSED'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
