"""Benchmark: late ticks of a realtime live session at 500 Hz with and without planning,
while other processes use the CPUs (issue 19, A4).

The WidowX 250 (wx250s) with jerk limits (max_jerk = 8 x max_acceleration, as the jerk
tests use), the MuJoCo arm on the realtime clock at 500 Hz.  Per session, 4 s of ticks,
in one of four variants:

* ``without``: no command (the streaming thread alone);
* ``process``: the main thread follows a 30 Hz target stream (a slow sine on every joint,
  each target a jerk-limited plan proven before it switches in), planned in the
  session's planning process (what a realtime session does);
* ``here``: the same stream planned in the streaming process (``planning_process=False``:
  the behaviour before, for comparison);
* ``moving``: no command in the window, the arm moving through it on one plan made
  before (the stream's own cost of a motion, without planning).

``--burners`` busy-looping processes (default 1) load the machine for the whole run.  The
variants take turns, session by session (``--sessions`` rounds, default 5), so a change of
the machine's other load reaches them alike.  Prints per variant the late and skipped
ticks of each session, their total and median, the lateness p99, and for the planned
ones where the plans were made: with planning there should be no more late+skipped ticks
than without.  A session waits for its planning process before its first tick; with
``--wait-ready`` the stream starts only once it is ready even past that wait's limit
(the other variants then stream alone 0.3 s first, so that all count alike).

The streaming thread asks for SCHED_FIFO as a live session's does (``--no-realtime``:
the normal policy, as before).  A *sentinel* on each CPU (a lone process sleeping to a
2 ms deadline at the stream's policy, sharing no lock) notes its wake-ups more than 10 ms
late: stalls of that CPU itself, which no priority inside the machine avoids (on this VM
the host stops a vCPU for ~100 ms now and then: 50 ticks at once).  Each variant's
late+skipped ticks are also given outside those stalls.

Measured (issue 19, A4), 5 rounds of 4 s, 1 busy process, the 2-CPU machine loaded 11-14
by other jobs (per-session late+skipped, without / planning process / here):

* normal policy (``--no-realtime``, the state before): 465 1479 1759 868 1671 / 1629 317
  1203 1805 2003 / 1948 435 1850 840 1862; totals 6242 / 6957 / 6935, medians 1479 /
  1629 / 1850; 2 stall faults in every variant; the niced planner answered 65 plans (2
  made here).  Profiled (perf sched, /proc/<tid>/schedstat): the streaming thread was
  runnable but not running 50-80 % of the time, planning or not; the planner took ~2.5 %
  of that waiting, the main thread's Python ~1 % of the ticks.
* SCHED_FIFO, commands at the ceiling between two ticks (this code), 3 runs: totals
  without / process 204 / 263, 42 / 140, 179 / 268; outside the CPUs' stalls 54 / 13,
  42 / 26, 29 / 18 (per-session medians 0 / 3, 7 / 3, 5 / 5); lateness p99 (median of
  the sessions) 63-102 us without, 164-179 us with planning.  The last run in full,
  without / process / here / moving: 52 9 4 55 59 / 6 105 51 56 50 / 125 243 61 190 71 /
  7 57 0 3 1 (medians 52 / 51 / 125 / 3), outside the stalls 2 9 4 5 9 / 6 5 1 6 0 / 125
  143 10 90 71 / 7 6 0 3 1; 508 plans in the planning process, 0 here; every stall fault
  (2 planned in the process, 1 planned here, 1 moving) in a CPU's stall.
* on the way there (SCHED_FIFO, 5 runs each): commands at the ceiling at any instant:
  outside the stalls 49 / 42, 19 / 58, 17 / 43, 16 / 53, 41 / 61, lateness p99 340-400
  us (a command's 0.5 ms of Python met the stream's wake-up and the stream waited for the
  interpreter lock); without the ceiling 17 / 134 (a command preempted holding the lock).

Last run, quiet machine (load 1.3 + the burner), with the feed-forward's inverse dynamics
on a model and MjData of its own (sharing them crashed this benchmark's moving variant):
without / process / here / moving 205 / 188 / 613 / 64 (medians 23 / 8 / 88 / 3), so the
raw figure is met; outside the 6 stalls 168 / 188, not met there this time (one session
with planning had 164); lateness p99 473 / 279 us; 601 plans, all in the planning process.

So, outside the CPUs' stalls, late+skipped with planning <= without: met in all 3 runs.
The raw totals are not: the CPUs' stalls (~100 ms, 50 ticks each, 0-3 a session at
random, planning or not) decide them, and no priority inside the machine avoids them
(the sentinels see them too).  Planned in the streaming process (``here``), the
12 ms plans still hold the interpreter lock from the stream (439 outside the stalls).

    python benchmarks/bench_live_load.py [--sessions 5] [--seconds 4] [--burners 1]
        [--spin 0.001] [--variants without,process,here,moving] [--interval 0.0002]
        [--wait-ready] [--no-realtime]
"""

from __future__ import annotations

import argparse
import math
import multiprocessing
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import trajgen.backends.base as base  # noqa: E402
from trajgen.backends.mujoco import MujocoBackend  # noqa: E402
from trajgen.live import Refused  # noqa: E402
from trajgen.live_stream import StreamFault, live  # noqa: E402
from trajgen.log import LATE, SKIPPED  # noqa: E402
from trajgen.robot import load_robot  # noqa: E402

RATE = 500.0
FOLLOW_HZ = 30.0
VARIANTS = ("without", "process", "here", "moving")
#: a wake-up of the sentinel this late (s) is a stall of the machine
STALL_S = 0.01


def _burn(stop) -> None:
    x = 0
    while not stop.is_set():
        x = (x * 1103515245 + 12345) & 0xFFFFFFFF


def _sentinel(conn, realtime: bool, cpu: int) -> None:
    """The peer: a lone process on CPU ``cpu`` that only sleeps to a 2 ms deadline (under
    SCHED_FIFO like the stream, where permitted), noting each wake-up more than STALL_S late as
    (deadline, woken) on the monotonic clock, which every process shares: a stall of the
    CPU (here: the host not running that vCPU, ~100 ms at a time) that no priority
    inside the machine can avoid.  It
    shares no lock with anyone (the burners' stop event has one: it ends when ``conn``
    has a message)."""
    os.sched_setaffinity(0, {cpu})
    if realtime:
        from trajgen.realtime import realtime_priority

        realtime_priority()
    gaps = []
    t0 = time.perf_counter()
    k = 0
    while not conn.poll():
        k += 1
        deadline = t0 + k * 0.002
        wait = deadline - time.perf_counter()
        if wait > 0:
            time.sleep(wait)
        now = time.perf_counter()
        if now - deadline > STALL_S:
            gaps.append((deadline, now))
            k = int((now - t0) / 0.002)
    conn.send(gaps)


def in_stalls(times: np.ndarray, gaps) -> np.ndarray:
    """(N,) bool: which of ``times`` (s, monotonic) fall inside one of the sentinel's
    stalls (each widened by one period, the tick that was then due too)."""
    out = np.zeros(len(times), dtype=bool)
    for a, b in gaps:
        out |= (times >= a - 1 / RATE) & (times <= b)
    return out


def session(robot, seconds: float, variant: str, spin: float, wait_ready: bool,
            realtime: bool) -> dict:
    backend = MujocoBackend(robot, rate_hz=RATE, clock="realtime")
    mid = 0.5 * (robot.lower + robot.upper)
    amp = 0.08 * (robot.upper - robot.lower)
    fault = None
    refused = 0
    try:
        with live(backend, robot, max_gap_s=0.1, spin_s=spin, realtime_priority=realtime,
                  planning_process=variant == "process") as arm:
            worker = arm.trajectory.planning_process
            if wait_ready and worker is not None:
                worker.wait_ready()
            elif wait_ready:
                time.sleep(0.3)                # alike: the stream alone as long
            if variant == "moving":
                # the stream's motion, planned once before the window: moving, no planning
                arm.move_to(mid - amp * np.sin(np.arange(6)), duration=seconds + 1.0)
            t0 = time.perf_counter()
            first = arm._streamer.now_tick()
            k = 0
            while time.perf_counter() - t0 < seconds:
                if variant in ("process", "here"):
                    t = k / FOLLOW_HZ
                    try:
                        arm.follow(mid + amp * np.sin(2 * math.pi * 0.3 * t + np.arange(6)))
                    except Refused:
                        refused += 1
                k += 1
                time.sleep(max(0.0, t0 + k / FOLLOW_HZ - time.perf_counter()))
            last = arm._streamer.now_tick()
    except StreamFault as exc:
        fault = exc.reason
        last = arm._streamer.now_tick()
    log = arm.result.log
    status = log.status[:log.n]
    window = status[first:last]                # the followed stream's ticks only
    t0 = arm._streamer._t0
    bad = np.flatnonzero((window == LATE) | (window == SKIPPED)) + first
    before = status[:first]
    late = [(x == LATE).sum() for x in (window, before)]
    skipped = [(x == SKIPPED).sum() for x in (window, before)]
    return {"ticks": int(last - first), "late": int(late[0]), "skipped": int(skipped[0]),
            "bad_deadlines": t0 + bad / RATE,
            "start": int(late[1] + skipped[1]), "start_ticks": int(first),
            "p99_us": arm.result.stats.lateness_us["p99"],
            "fault": fault, "refused": refused, "plans": arm.trajectory.planning_summary(),
            "scheduling": arm._streamer.scheduling.note}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sessions", type=int, default=5)
    parser.add_argument("--seconds", type=float, default=4.0)
    parser.add_argument("--burners", type=int, default=1,
                        help="busy-looping processes beside the session (default 1)")
    parser.add_argument("--spin", type=float, default=0.001,
                        help="s the streaming thread spins before each deadline (the "
                             "live streamer's default 0.001)")
    parser.add_argument("--variants", default=",".join(VARIANTS),
                        help=f"which of {', '.join(VARIANTS)} (default: all)")
    parser.add_argument("--interval", type=float, default=base.SWITCH_INTERVAL_S,
                        help="the switch interval while the backend is open, s (default: "
                             "trajgen's; 0.005 is Python's)")
    parser.add_argument("--no-realtime", action="store_true",
                        help="keep the streaming thread at normal priority (by default it "
                             "asks for SCHED_FIFO, as a live session does)")
    parser.add_argument("--wait-ready", action="store_true",
                        help="follow only once the planning process is ready (even past "
                             "the session's own wait for it)")
    args = parser.parse_args()
    variants = [v for v in args.variants.split(",") if v]
    unknown = [v for v in variants if v not in VARIANTS]
    if unknown:
        parser.error(f"unknown variant {unknown[0]!r}: one of {', '.join(VARIANTS)}")
    from test_jerk_timing import robot_with_jerk

    with tempfile.TemporaryDirectory() as tmp:
        robot = load_robot(robot_with_jerk(Path(tmp)))
    base.SWITCHING.interval = args.interval
    stop = multiprocessing.Event()
    burners = [multiprocessing.Process(target=_burn, args=(stop,), daemon=True)
               for _ in range(args.burners)]
    for p in burners:
        p.start()
    pipes = [multiprocessing.Pipe() for _ in sorted(os.sched_getaffinity(0))]
    sentinels = [multiprocessing.Process(target=_sentinel, args=(there, not args.no_realtime,
                                                                 cpu), daemon=True)
                 for cpu, (_, there) in zip(sorted(os.sched_getaffinity(0)), pipes)]
    for p in sentinels:
        p.start()
    print(f"{args.burners} busy processes on {os.cpu_count()} CPUs (load average "
          f"{os.getloadavg()[0]:.1f}); {args.sessions} rounds of {args.seconds:g} s sessions "
          f"at {RATE:g} Hz (follow at {FOLLOW_HZ:g} Hz), spin {args.spin * 1e3:g} ms, switch "
          f"interval {args.interval * 1e3:g} ms", flush=True)
    rows = {v: [] for v in variants}
    try:
        for i in range(args.sessions):
            for v in variants[i % len(variants):] + variants[:i % len(variants)]:
                rows[v].append(session(robot, args.seconds, v, args.spin, args.wait_ready,
                                       not args.no_realtime))
    finally:
        stop.set()
        for p in burners:
            p.join(5)
    gaps = []
    for here, _ in pipes:
        here.send("stop")
        gaps += here.recv() if here.poll(5) else []
    for p in sentinels:
        p.join(5)
    notes = sorted({x["scheduling"] for r in rows.values() for x in r})
    print(f"streaming thread: {'; '.join(notes)}")
    print(f"the sentinels (a lone sleeper on each CPU, the stream's policy) saw {len(gaps)} "
          f"stalls of a CPU > {STALL_S * 1e3:g} ms, {sum(b - a for a, b in gaps) * 1e3:.0f} ms "
          "in all")
    totals, rests = {}, {}
    for v in variants:
        r = rows[v]
        each = [x["late"] + x["skipped"] for x in r]
        totals[v] = sum(each)
        faults = [x["fault"] for x in r if x["fault"]]
        refused = sum(x["refused"] for x in r)
        plans = ""
        if v in ("process", "here"):
            here = sum(x["plans"]["here"] for x in r)
            there = sum(x["plans"]["process"] for x in r)
            plans = f"; plans here {here}, in the planning process {there}"
        start = sum(x["start"] for x in r)
        machine = [int(in_stalls(x["bad_deadlines"], gaps).sum()) for x in r]
        rest = [e - m for e, m in zip(each, machine)]
        rests[v] = sum(rest)
        print(f"{v:>8}: late {[x['late'] for x in r]} skipped {[x['skipped'] for x in r]} "
              f"of ~{r[0]['ticks']} ticks; late+skipped total {totals[v]}, median "
              f"{int(np.median(each))}; lateness p99 (median) "
              f"{np.median([x['p99_us'] for x in r]):.0f} us (whole session); before the stream "
              f"(~{int(np.median([x['start_ticks'] for x in r]))} ticks) {start}{plans}"
              + (f"; {refused} targets refused" if refused else "")
              + (f"; faults: {faults}" if faults else ""))
        print(f"{'':>8}  of them in a CPU's stalls (the sentinels') {machine}; the rest "
              f"{rest}, total {rests[v]}, median {int(np.median(rest))}")
    if "without" in totals:
        for v in variants:
            if v != "without":
                what = {"process": "planned in the planning process", "here": "planned here",
                        "moving": "moving, planned before"}[v]
                print(f"  -> {what} / without planning: {totals[v]} vs {totals['without']} "
                      f"({'no more' if totals[v] <= totals['without'] else 'MORE'}); outside "
                      f"the CPUs' stalls {rests[v]} vs {rests['without']} "
                      f"({'no more' if rests[v] <= rests['without'] else 'MORE'})")


if __name__ == "__main__":
    main()
