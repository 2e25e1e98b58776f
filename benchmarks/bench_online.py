"""Benchmark: online planning on Ruckig (issue 21), against Ruckig itself in the same run.

1. From moving states, on the random distributions of Ruckig's own test suite
   (test/test_target.cpp, "position-random-3" and "position-second-random-3": positions
   N(0, 4), velocities and accelerations N(0, 0.8) or zero with probability 0.1 / 0.2
   (targets 0.3 / 0.4), limits U(0.08, 16) plus the target's magnitude, half phase- and
   half time-synchronised; drawn here with numpy, not Ruckig's generator), 3 joints,
   joint limits at +-12 rad (starts and targets inside): trajgen's duration / Ruckig's,
   jerk-limited (plan_to_goal_jerk) and not (plan_to_goal); the cases where Ruckig's
   plan leaves a joint limit and trajgen brakes first (or refuses) are counted and listed.
   Every plan is sampled densely (4000 points and both sides of every knot): joint
   limits, velocity and acceleration limits once the brake pre-profile has brought the
   state into them (before: never further out than the start), and no velocity jump
   (nor, jerk-limited, acceleration jump) between samples beyond what the limits allow.
2. Ruckig's examples 01, 02 (with symmetric limits: trajgen's are), 05 and 06 (velocity
   interface; 06 stops after 1 s of 01 with its jerk limits) and 07 (5 s minimum
   duration; and its least time with the target at rest): trajgen's duration / Ruckig's.
3. Follow: a 30 Hz stamped target stream with 0-10 ms arrival jitter at 500 Hz on the
   wx250s, acceleration-only and with jerk limits (max_jerk 8 x max_acceleration): the
   tracking lag (look-ahead included: the delay that best aligns the setpoints with the
   sent signal) and the RMS jerk of the setpoints, against linear interpolation in the
   same run and against the figures measured on main before this change (commit aea8056,
   benchmarks/bench_live.py's stream, same seed: 105 ms at 11.63 rad/s^3; with jerk
   limits 299 ms at 64.34 rad/s^3).
4. Plan and prove a live change (move_to from a moving state, jog, follow target): p50 /
   p99 ms against the look-ahead; and with a thread streaming on the wall clock at 200
   and 500 Hz, the share of move_to changes that made their switch tick.

    python benchmarks/bench_online.py [--seed S] [--n N]

Measured here (seed 2026, --n 2000, 2 CPUs shared, load 5): 1. jerk-limited 1937 direct
plans, median and worst 1.000000000x Ruckig, 0 brake-then-move, 63 refused (the brake
alone leaves a joint limit, or the target state needs to pass one), 12 skipped; without
jerk limit 1997 direct, 1.000000000x, 1 brake-then-move (1.001x), 3 refused; dense
sampling 0 limit violations, 0 velocity / acceleration jumps; the exact checker finds
nothing in any plan from a state within the limits.  2. every example's duration equals
Ruckig's (01/02 3.438711 s, 05 1.5 s, 06 1.229153 s, 07 5 s and 3.893388 s at rest).
3. follow lag 30 ms both ways (main 105 / 299 ms, linear interpolation 39 ms), RMS jerk
0.78x main's without jerk limits, 0.15x with (seeds 1-4: lag 29-30 ms, RMS jerk 7-14
rad/s^3 either way).  4. plan and prove p99 6.7-14.7 ms (look-ahead 20 ms), 100 % of
move_to on time at 200 and 500 Hz; at load 11 the p99 rose to 22-47 ms.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import threading
import time
from pathlib import Path

import numpy as np
import ruckig

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from trajgen.check import check_trajectory  # noqa: E402
from trajgen.errors import InputError  # noqa: E402
from trajgen.live import DEFAULT_LOOKAHEAD_S, LiveTrajectory, Refused, State  # noqa: E402
from trajgen.online import (BRAKE_THEN_MOVE, plan_jerk_brake, plan_to_goal,  # noqa: E402
                            plan_to_goal_jerk, plan_to_velocity)
from trajgen.robot import load_robot  # noqa: E402

ROBOT = Path(__file__).resolve().parents[1] / "configs" / "robots" / "wx250s.toml"
#: the figures of main before this change (bench_live.py's follow stream, seed 2026)
MAIN_FOLLOW = {"acc": (0.105, 11.63), "jerk": (0.299, 64.34)}
LIMIT = 12.0
SYNC = {"time": ruckig.Synchronization.Time, "phase": ruckig.Synchronization.Phase,
        "none": ruckig.Synchronization.No}


# ---------------------------------------------------------------------------- Ruckig
def ruckig_plan(p0, v0, a0, vmax, amax, jmax, *, goal=None, vf, af, sync="time",
                min_T=None):
    """Ruckig's trajectory (None where it finds none)."""
    J = len(v0)
    inp = ruckig.InputParameter(J)
    if goal is None:
        inp.control_interface = ruckig.ControlInterface.Velocity
    else:
        inp.target_position = list(goal)
    inp.current_position, inp.current_velocity = list(p0), list(v0)
    inp.current_acceleration = list(a0) if jmax is not None else [0.0] * J
    inp.target_velocity, inp.target_acceleration = list(vf), list(af)
    inp.max_velocity, inp.max_acceleration = list(vmax), list(amax)
    inp.max_jerk = [math.inf] * J if jmax is None else list(jmax)
    inp.synchronization = SYNC[sync]
    if min_T is not None:
        inp.minimum_duration = min_T
    tr = ruckig.Trajectory(J)
    try:
        res = ruckig.Ruckig(J).calculate(inp, tr)
    except (ruckig.RuckigError, RuntimeError, ValueError):
        return None
    return tr if res in (ruckig.Result.Working, ruckig.Result.Finished) else None


# ---------------------------------------------------------------------------- 1.
def draw(rng, second):
    """One case of Ruckig's position-random-3 / position-second-random-3 distributions."""
    J = 3

    def fill_or_zero(p):
        return np.where(rng.uniform(size=J) < p, rng.normal(0.0, 0.8, J), 0.0)
    while True:
        p0, g = rng.normal(0.0, 4.0, J), rng.normal(0.0, 4.0, J)
        if np.all(np.abs(p0) < LIMIT) and np.all(np.abs(g) < LIMIT):
            break
    v0, a0 = fill_or_zero(0.9), fill_or_zero(0.8)
    vf, af = fill_or_zero(0.7), fill_or_zero(0.6)
    if second:
        a0, af = np.zeros(J), np.zeros(J)
    vmax = rng.uniform(0.08, 16.0, J) + np.abs(vf)
    amax = rng.uniform(0.08, 16.0, J) + np.abs(af)
    jmax = None if second else rng.uniform(0.08, 16.0, J)
    return p0, v0, a0, g, vf, af, vmax, amax, jmax


def dense_faults(traj, st, vmax, amax, jmax):
    """(limit violations, velocity jumps, acceleration jumps) of ``traj`` sampled densely:
    4000 points and both sides of every knot.  A start beyond the velocity or
    acceleration limit may stay beyond it until it is first brought in (Ruckig's brake
    pre-profile and first phases); from then on, per joint, it must stay in."""
    eps = 1e-9 * max(1.0, traj.duration)
    knots = traj.times[1:-1]
    t = np.unique(np.concatenate([np.linspace(0.0, traj.duration, 4000), knots - eps,
                                  knots + eps, knots]))
    t = t[(t >= 0.0) & (t <= traj.duration)]
    p, v, a = traj(t), traj(t, 1), traj(t, 2)
    tol = 1e-9
    lim = int(np.sum(np.abs(p) > LIMIT + tol))
    # brought in: velocity and acceleration within their limits and the velocity the
    # acceleration leads to (at the jerk limit) too; from then on it must stay in
    peak = v if jmax is None else v + a * np.abs(a) / (2.0 * jmax)
    safe = ((np.abs(v) <= vmax * (1 + tol) + tol) & (np.abs(a) <= amax * (1 + tol) + tol)
            & (np.abs(peak) <= vmax * (1 + tol) + tol))
    first_in = np.where(safe.any(axis=0), safe.argmax(axis=0), safe.shape[0])
    later = np.arange(safe.shape[0])[:, None] >= first_in[None]
    for x, bound in ((v, vmax), (a, amax)):
        lim += int(np.sum((np.abs(x) > bound * (1 + tol) + tol) & later))
    dt = np.diff(t)[:, None]
    ab = np.maximum(amax, np.abs(a).max(axis=0))      # within the largest seen, no step
    vjump = int(np.sum(np.abs(np.diff(v, axis=0)) > ab * dt * (1 + 1e-6) + 1e-9))
    ajump = 0
    if jmax is not None:
        ajump = int(np.sum(np.abs(np.diff(a, axis=0)) > jmax * dt * (1 + 1e-6) + 1e-9))
    return lim, vjump, ajump


def versus_ruckig(rng, n, second):
    ratios, btm, refused, skipped, faults, listed = [], 0, 0, 0, [0, 0, 0], []
    unchecked = 0
    while len(ratios) + refused < n:
        p0, v0, a0, g, vf, af, vmax, amax, jmax = draw(rng, second)
        sync = "phase" if (len(ratios) + refused) % 2 == 0 else "time"
        ref = ruckig_plan(p0, v0, a0, vmax, amax, jmax, goal=g, vf=vf, af=af, sync=sync)
        if ref is None:
            skipped += 1                         # Ruckig's validate_input refuses it too
            continue
        st = State(p0, v0, a0)
        info = {}
        try:
            if jmax is None:
                ours = plan_to_goal(st, g, vmax, amax, -LIMIT, LIMIT, target_velocity=vf,
                                    synchronization=sync, info=info)
            else:
                ours = plan_to_goal_jerk(st, g, vmax, amax, jmax, -LIMIT, LIMIT,
                                         target_velocity=vf, target_acceleration=af,
                                         synchronization=sync, info=info)
        except Refused:
            refused += 1
            continue
        except InputError:
            skipped += 1
            continue
        ratio = ours.duration / ref.duration if ref.duration > 0 else 1.0
        if ours.kind == BRAKE_THEN_MOVE:
            btm += 1
            if len(listed) < 5:
                listed.append(f"{ratio:.3f}x")
        else:
            ratios.append(ratio)
        f = dense_faults(ours, st, vmax, amax, jmax)
        faults = [x + y for x, y in zip(faults, f)]
        peak = v0 if jmax is None else v0 + a0 * np.abs(a0) / (2.0 * jmax)
        inside = (np.all(np.abs(v0) <= vmax) and np.all(np.abs(a0) <= amax)
                  and np.all(np.abs(peak) <= vmax))
        if inside:
            rep = check_trajectory(ours, -LIMIT, LIMIT, vmax, amax, brackets=False,
                                   max_jerk=jmax,
                                   max_acceleration_jump=0.0 if jmax is not None else None)
            # the end is the target state, moving or not: no jump there
            unchecked += int(any(v.time > ours.t0 and not (
                v.time == ours.t_end and v.kind.endswith("_jump")) for v in rep.hard))
    return np.array(ratios), btm, refused, skipped, faults, listed, unchecked


# ---------------------------------------------------------------------------- 2.
EX_STATE = ([0.0, 0.0, 0.5], [0.0, -2.2, -0.5], [0.0, 2.5, -0.5])
EX_LIMITS = ([3.0, 1.0, 3.0], [3.0, 2.0, 1.0], [4.0, 3.0, 2.0])


def examples():
    """[(name, trajgen's duration, Ruckig's)] of Ruckig's examples."""
    p0, v0, a0 = (np.array(x) for x in EX_STATE)
    vmax, amax, jmax = (np.array(x) for x in EX_LIMITS)
    st = State(p0, v0, a0)
    out = []
    g, vf, af = np.array([5.0, -2.0, -3.5]), np.array([0.0, -0.5, -2.0]), np.array(
        [0.0, 0.0, 0.5])
    ours = plan_to_goal_jerk(st, g, vmax, amax, jmax, target_velocity=vf,
                             target_acceleration=af)
    ref = ruckig_plan(p0, v0, a0, vmax, amax, jmax, goal=g, vf=vf, af=af)
    out.append(("01 position", ours.duration, ref.duration))
    out.append(("02 offline (symmetric limits)", ours.duration, ref.duration))
    # 02's state at 1 s, as its example asks at_time(1.0)
    p1, v1, a1 = ref.at_time(1.0)
    err = float(np.max(np.abs(ours(1.0) - p1)) + np.max(np.abs(ours(1.0, 1) - v1)))
    out.append(("02 state at 1 s |trajgen - at_time|", err, 0.0))
    v5, vf5, af5 = np.array([3.0, -2.2, -0.5]), np.array([0.0, -0.5, -1.5]), np.array(
        [0.0, 0.0, 0.5])
    j5 = np.array([6.0, 6.0, 4.0])
    ours = plan_to_velocity(State(p0, v5, a0), vf5, np.maximum(vmax, 10.0), amax, j5,
                            acceleration=af5)
    ref = ruckig_plan(p0, v5, a0, np.maximum(vmax, 10.0), amax, j5, vf=vf5, af=af5)
    out.append(("05 velocity", ours.duration, ref.duration))
    ref01 = ruckig_plan(p0, v0, a0, vmax, amax, jmax, goal=g, vf=vf, af=af)
    ps, vs, as_ = (np.array(x) for x in ref01.at_time(1.0))
    j6 = np.array([12.0, 10.0, 8.0])
    ours = plan_jerk_brake(State(ps, vs, as_), amax, j6)
    ref = ruckig_plan(ps, vs, as_, np.maximum(np.abs(vs), 1.0), amax, j6,
                      vf=np.zeros(3), af=np.zeros(3), sync="none")
    out.append(("06 stop after 1 s", ours.duration, ref.duration))
    g7 = np.array([-5.0, -2.0, -3.5])
    ours = plan_to_goal_jerk(st, g7, vmax, amax, jmax, target_velocity=vf,
                             target_acceleration=af, duration=5.0)
    ref = ruckig_plan(p0, v0, a0, vmax, amax, jmax, goal=g7, vf=vf, af=af, min_T=5.0)
    out.append(("07 minimum duration 5 s", ours.duration, ref.duration))
    ours = plan_to_goal_jerk(st, g7, vmax, amax, jmax, duration=5.0)
    ref = ruckig_plan(p0, v0, a0, vmax, amax, jmax, goal=g7, vf=np.zeros(3),
                      af=np.zeros(3), min_T=5.0)
    out.append(("07 at rest, 5 s", ours.duration, ref.duration))
    ours = plan_to_goal_jerk(st, g7, vmax, amax, jmax)
    ref = ruckig_plan(p0, v0, a0, vmax, amax, jmax, goal=g7, vf=np.zeros(3),
                      af=np.zeros(3))
    out.append(("07 at rest, least time", ours.duration, ref.duration))
    return out


# ---------------------------------------------------------------------------- 3.
def follow_stream(robot, rng, seconds=5.0, rate=500.0, hz=30.0):
    """(lag s, RMS jerk rad/s^3, linear's lag, linear's RMS jerk, median reported lag s,
    at rest at the end): bench_live.py's stream."""
    J = robot.n_joints
    f = rng.uniform(0.15, 0.4, J)
    amp = 0.25 * (robot.upper - robot.lower) * 0.5
    centre = 0.5 * (robot.upper + robot.lower)

    def sig(t):
        t = np.asarray(t, dtype=float)[..., None]
        return centre + amp * (1.0 - np.cos(2.0 * np.pi * f * t)) - amp

    lt = LiveTrajectory(robot, rate, sig(0.0))
    stamps = np.arange(int(seconds * hz)) / hz
    ticks = np.ceil((stamps + rng.uniform(0.0, 0.010, stamps.size)) * rate).astype(int)
    K = int(ticks[-1] + rate)
    live, lin, lags, i = [], [], [], 0
    targets = sig(stamps)
    for k in range(K):
        while i < stamps.size and ticks[i] <= k:
            lags.append(float(lt.follow(targets[i], stamp=stamps[i]).note.split()[1]))
            i += 1
        live.append(lt.setpoint(k).position)
        m = i - 1
        if m < 0:
            lin.append(targets[0])
            continue
        prev = targets[m - 1] if m > 0 else targets[0]
        u = min(1.0, (k - ticks[m]) / rate * hz)
        lin.append(prev + (targets[m] - prev) * u)
    live, lin = np.array(live), np.array(lin)
    span = slice(int(ticks[0]), int(ticks[-1]))
    t = np.arange(K) / rate

    def rms_jerk(x):
        return float(np.sqrt(np.mean((np.diff(x[span], 3, axis=0) * rate ** 3) ** 2)))

    def best_lag(x):
        shifts = np.arange(0.0, 0.4, 0.001)
        err = [np.sqrt(np.mean((x[span] - sig(t[span] - s)) ** 2)) for s in shifts]
        return float(shifts[int(np.argmin(err))])

    return (best_lag(live), rms_jerk(live), best_lag(lin), rms_jerk(lin),
            float(np.median(lags)), not lt.moving)


def jerk_robot(robot):
    joints = tuple(dataclasses.replace(j, max_jerk=8.0 * j.max_acceleration)
                   for j in robot.joints)
    return dataclasses.replace(robot, joints=joints)


# ---------------------------------------------------------------------------- 4.
def middle(rng, robot):
    lo, hi = robot.lower, robot.upper
    mid, half = 0.5 * (lo + hi), 0.25 * (hi - lo)
    return rng.uniform(mid - half, mid + half)


def plan_times_ms(robot, rng, n, rate=500.0):
    """Seconds each accepted change took to plan and prove (lockstep, moving states)."""
    lt = LiveTrajectory(robot, rate, middle(rng, robot))
    k = 0
    out = {"move_to": [], "jog": [], "follow": [], "ruckig": []}
    for i in range(n):
        for _ in range(int(rng.integers(5, 40))):
            lt.setpoint(k)
            k += 1
        kind = ("move_to", "jog", "move_to")[i % 3]
        try:
            if kind == "jog":
                lt.jog(rng.uniform(-0.3, 0.3, robot.n_joints) * robot.max_velocity)
            else:
                goal = middle(rng, robot)
                st = lt.state(lt.last_tick + lt.lookahead_ticks)
                t0 = time.perf_counter()           # the peer: Ruckig's plan alone
                ruckig_plan(st.position, st.velocity, st.acceleration, robot.max_velocity,
                            robot.max_acceleration, lt.jmax, goal=goal,
                            vf=np.zeros(robot.n_joints), af=np.zeros(robot.n_joints))
                out["ruckig"].append(time.perf_counter() - t0)
                lt.move_to(goal)
        except Refused:
            continue
        out[kind].append(lt.plan_seconds[-1])
    lt2 = LiveTrajectory(robot, rate, middle(rng, robot))
    q = lt2.current_goal()
    for i in range(n):
        for _ in range(int(rate / 30)):
            lt2.setpoint(k)
            k += 1
        q = np.clip(q + rng.normal(0, 0.01, q.size), robot.lower, robot.upper)
        try:
            lt2.follow(q, stamp=i / 30.0)
        except Refused:
            continue
        out["follow"].append(lt2.plan_seconds[-1])
    return {kk: np.array(v) for kk, v in out.items()}


def made_switch(robot, rng, rate, n):
    """Share of n move_to changes that made their switch tick (streaming thread)."""
    lt = LiveTrajectory(robot, rate, middle(rng, robot))
    stop = threading.Event()

    def stream():
        t0, k = time.perf_counter(), 0
        while not stop.is_set():
            lt.setpoint(k)
            k += 1
            delay = t0 + k / rate - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
            else:
                k = max(k, int((time.perf_counter() - t0) * rate))
    th = threading.Thread(target=stream, daemon=True)
    th.start()
    delayed = refused = 0
    try:
        time.sleep(0.05)
        for _ in range(n):
            try:
                delayed += lt.move_to(middle(rng, robot)).delayed
            except Refused:
                refused += 1
            time.sleep(float(rng.uniform(0.005, 0.03)))
    finally:
        stop.set()
        th.join(5)
    return (n - delayed - refused) / n, delayed, refused


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("--n", type=int, default=2000, help="random cases per distribution")
    args = ap.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    print(f"online planning benchmark: Ruckig {ruckig.__version__ if hasattr(ruckig, '__version__') else ''}"
          f" in the same run, seed {args.seed}")
    for name, second in (("jerk-limited (position-random-3)", False),
                         ("no jerk limit (position-second-random-3)", True)):
        ratios, btm, refused, skipped, faults, listed, unchecked = versus_ruckig(
            rng, args.n, second)
        print(f"1. {name}: {ratios.size} direct plans: duration / Ruckig median "
              f"{np.median(ratios):.9f} (target <= 1.000001), worst {ratios.max():.9f} "
              f"(<= 1.01); {btm} brake-then-move (a joint limit in Ruckig's way; first "
              f"ratios {', '.join(listed) or '-'}), {refused} refused, {skipped} skipped "
              f"(Ruckig finds no plan either)")
        print(f"   dense sampling: {faults[0]} limit violations, {faults[1]} velocity "
              f"jumps, {faults[2]} acceleration jumps; exact checker: {unchecked} plans "
              f"from states within the limits with a violation")
    print("2. Ruckig's examples (trajgen / Ruckig):")
    for name, ours, ref in examples():
        if ref == 0.0:
            print(f"   {name}: {ours:.2e}")
        else:
            print(f"   {name}: {ours:.6f} s / {ref:.6f} s = {ours / ref:.9f}")
    robot = load_robot(ROBOT)
    for label, rb, key, target in (("acceleration-only", robot, "acc", 0.040),
                                   ("jerk-limited", jerk_robot(robot), "jerk", 0.060)):
        lag, jerk, lag_lin, jerk_lin, reported, rest = follow_stream(
            rb, np.random.default_rng(args.seed))
        main_lag, main_jerk = MAIN_FOLLOW[key]
        print(f"3. follow {label}, 30 Hz, 0-10 ms jitter, 500 Hz: lag {lag * 1e3:.0f} ms "
              f"(target <= {target * 1e3:.0f}; main {main_lag * 1e3:.0f} ms; linear "
              f"interpolation {lag_lin * 1e3:.0f} ms), reported median "
              f"{reported * 1e3:.1f} ms; RMS jerk {jerk:.4g} rad/s^3 = "
              f"{jerk / main_jerk:.2f}x main's {main_jerk} (target <= 2), "
              f"{jerk / jerk_lin:.2e}x linear's; at rest after the stream: {rest}")
    for label, rb in (("acceleration-only", robot), ("jerk-limited", jerk_robot(robot))):
        times = plan_times_ms(rb, np.random.default_rng(args.seed), 300)
        parts = ", ".join(f"{k} p50 {np.percentile(v, 50) * 1e3:.2f} / p99 "
                          f"{np.percentile(v, 99) * 1e3:.2f} ms" for k, v in times.items()
                          if v.size and k != "ruckig")
        r50, r99 = np.percentile(times["ruckig"], [50, 99])
        m50, m99 = np.percentile(times["move_to"], [50, 99])
        print(f"4. plan and prove, {label}: {parts} (look-ahead "
              f"{DEFAULT_LOOKAHEAD_S * 1e3:.0f} ms); Ruckig's plan alone p50 "
              f"{r50 * 1e3:.3f} / p99 {r99 * 1e3:.3f} ms: move_to {m50 / r50:.0f}x / "
              f"{m99 / r99:.0f}x it")
        for rate in (200.0, 500.0):
            share, delayed, refused = made_switch(rb, np.random.default_rng(args.seed),
                                                  rate, 100)
            print(f"   streaming at {rate:.0f} Hz: {share * 100:.1f} % of move_to made "
                  f"their switch tick ({delayed} delayed, {refused} refused)")


if __name__ == "__main__":
    main()
