"""Benchmark: jerk-limited timing (plan with max_jerk) against Ruckig and TOPP-RA, ratios
in one run.

Six joints with the WidowX 250 (wx250s) velocity and acceleration limits and a jerk limit
per joint of 5-10 x its acceleration limit (drawn once, fixed seed).

1. Rest-to-rest moves to random targets (middle half of each range): duration trajgen /
   Ruckig (pip ``ruckig``, time-synchronised, the same three limits), median (target
   <= 1.02) and worst.
2. 5, 20 and 100 random untimed waypoints: trajgen's jerk-limited plan against Ruckig
   visiting them one state-to-state move at a time through rest (trajgen should be
   shorter: it keeps moving through waypoints), against trajgen's own acceleration-only
   Hermite plan (the price of the jerk limit), and TOPP-RA's duration printed beside as
   a reference (velocity and acceleration limits on its spline path, as in
   bench_timing_toppra.py: optimal on its own path only, not a bound); compute time
   trajgen / TOPP-RA, medians over alternating runs (target <= 0.1).

    python benchmarks/bench_jerk.py [--runs N] [--moves N] [--seed S]
"""

from __future__ import annotations

import argparse
import logging
import statistics
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import trajgen  # noqa: E402
from benchmarks.bench_timing_toppra import timed_pair, toppra_plan, waypoints  # noqa: E402
from trajgen.robot import load_robot  # noqa: E402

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


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=9, help="runs per timing median")
    ap.add_argument("--moves", type=int, default=300, help="rest-to-rest moves")
    ap.add_argument("--seed", type=int, default=20261215)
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

    header = (f"{'waypoints':>9} {'T jerk':>9} {'T ruckig':>9} {'/ruckig':>8} "
              f"{'T hermite':>10} {'/hermite':>9} {'T toppra':>9} {'/toppra':>8} "
              f"{'ms jerk':>8} {'ms toppra':>10} {'cpu ratio':>10}")
    print(header)
    print("-" * len(header))
    worst_cpu = 0.0
    for n in CASES:
        wp = waypoints(rng, n, lower, upper)
        tp, tp_time, tr, tr_time = timed_pair(
            lambda: toppra_plan(wp, vmax, amax),
            lambda: trajgen.plan_times(wp, vmax, amax, "hermite", lower=lower, upper=upper,
                                       max_jerk=jmax), args.runs)
        rep = trajgen.check_overshoot(tr, None, None, vmax, amax, max_jerk=jmax,
                                      max_acceleration_jump=0.0, from_rest=True)
        if not rep.ok:
            raise RuntimeError(f"jerk-limited plan fails its check:\n{rep.table()}")
        through_rest = sum(ruckig_move(a, b, vmax, amax, jmax) for a, b in zip(wp, wp[1:]))
        hermite = trajgen.plan_times(wp, vmax, amax, "hermite").duration
        cpu = tr_time / tp_time
        worst_cpu = max(worst_cpu, cpu)
        print(f"{n:>9} {tr.duration:>9.3f} {through_rest:>9.3f} "
              f"{tr.duration / through_rest:>8.3f} {hermite:>10.3f} "
              f"{tr.duration / hermite:>9.3f} {tp.duration:>9.3f} "
              f"{tr.duration / tp.duration:>8.3f} {tr_time * 1e3:>8.2f} "
              f"{tp_time * 1e3:>10.2f} {cpu:>10.3f}")
    met = med <= 1.02 and worst_cpu <= 0.1
    print(f"rest-to-rest median {med:.4f} (target <= 1.02); worst compute ratio "
          f"{worst_cpu:.3f} (target <= 0.1): {'targets met' if met else 'MISSED'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
