"""Loop rate of the Dynamixel backend on a 6-servo bus at 1 Mbps, against the wire limit.

The emulated WidowX chain (``trajgen emulate --wire-timing --return-delay-us 0 --poll spin``)
runs in its own process, so it does not share this process's interpreter lock, and busy-polls
the pty: a servo's MCU answers within microseconds of the wire time, and the emulator's own
OS wake-ups (~0.05 ms each, twice a cycle) are not something a host sees on a real bus
(``--emulator-poll select`` shows them).  This process runs the backend's hot path as fast
as it can: one Sync Write of Goal Position and one read of Present Position per cycle, Sync
Read or Fast Sync Read.  Printed per read kind: cycles per
second, the wire limit computed here from the packet sizes (BusBudget: bytes x 10 bits /
baud + one Return Delay Time per status packet), their ratio (target >= 0.9), this
process's CPU time per cycle (with ``--poll spin``, dynamixel-sdk's busy poll, that is
about the wall time; the default ``select`` sleeps while the wire is busy), and "host":
the wall time per cycle minus the wire time, i.e. what the host, the emulator and the
pty add.

    python benchmarks/bench_bus_loop.py [--cycles 3000] [--repeat 3] [--baud 1000000]
                                        [--poll spin] [--emulator-poll select] [--rt]
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from trajgen.backends.dynamixel import BusBudget, DynamixelBackend  # noqa: E402
from trajgen.errors import TrajgenError  # noqa: E402
from trajgen.robot import load_robot  # noqa: E402

ROBOT = ROOT / "configs" / "robots" / "wx250s.toml"


def realtime_priority() -> None:
    """SCHED_FIFO for the calling process (needs root or CAP_SYS_NICE); the kernel's RT
    throttling still leaves 5 % of each CPU to everything else."""
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(10))


def start_emulator(baud: int, rt: bool, emulator_poll: str):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen([sys.executable, "-m", "trajgen", "emulate", "--robot", str(ROBOT),
                             "--wire-timing", "--return-delay-us", "0", "--baud", str(baud),
                             "--poll", emulator_poll],
                            cwd=ROOT, env=env, stdout=subprocess.PIPE, text=True,
                            preexec_fn=realtime_priority if rt else None)
    return proc, proc.stdout.readline().strip()


def stop_emulator(proc) -> None:
    proc.send_signal(signal.SIGTERM)
    proc.wait(timeout=5)


def run_cli(main, name: str) -> None:
    """Exit with ``main()``'s code; a TrajgenError is one line on stderr and exit 2."""
    try:
        sys.exit(main())
    except TrajgenError as exc:
        print(f"{name}: error: {exc}", file=sys.stderr)
        sys.exit(2)


def loop(port: str, baud: int, fast: bool, cycles: int, poll: str) -> dict:
    robot = load_robot(ROBOT)
    arm = DynamixelBackend(robot, rate_hz=1000, clock="lockstep", port=port, baud=baud,
                           fast_read="on" if fast else "off", health_every=0,
                           return_delay_us=0, poll=poll)
    q0 = np.zeros(robot.n_joints)
    wiggle = np.linspace(0, 2 * np.pi, cycles)
    with arm:
        for _ in range(200):                     # warm up
            arm.read(), arm.write(q0)
        before = dict(arm.counters)
        wall0, cpu0 = time.perf_counter(), time.process_time()
        for k in range(cycles):
            arm.read()
            arm.write(q0 + 0.01 * np.sin(wiggle[k]))
        wall = time.perf_counter() - wall0
        cpu = time.process_time() - cpu0
        retries = arm.counters["retries"] - before["retries"]
    budget = BusBudget(robot.n_joints, baud, 0.0)
    limit = budget.max_rate_hz(fast)
    rate = cycles / wall
    return {"read": "Fast Sync Read" if fast else "Sync Read", "rate": rate, "limit": limit,
            "ratio": rate / limit, "cpu_us": cpu / cycles * 1e6,
            "host_us": (wall / cycles - budget.cycle_ms(fast) / 1e3) * 1e6,
            "retries": retries}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--cycles", type=int, default=3000, help="cycles per run")
    parser.add_argument("--repeat", type=int, default=3, help="runs per read kind")
    parser.add_argument("--baud", type=int, default=1_000_000)
    parser.add_argument("--poll", choices=("select", "spin"), default="select",
                        help="the backend's wait for status bytes (default select)")
    parser.add_argument("--rt", action="store_true",
                        help="run host and emulator with SCHED_FIFO priority (root), so "
                        "other load on the machine does not preempt them")
    parser.add_argument("--emulator-poll", choices=("select", "spin"), default="spin",
                        help="the emulator's wait for instructions and wire time (default "
                        "spin: a servo answers within microseconds, so the figure is the "
                        "host's, not the emulator's OS wake-ups)")
    args = parser.parse_args()
    if args.rt and args.poll == "spin":
        parser.error("--rt with --poll spin: a busy-polling SCHED_FIFO host starves the "
                     "emulator on a small machine; use --rt with the default select")
    if args.rt:
        realtime_priority()
    proc, port = start_emulator(args.baud, args.rt, args.emulator_poll)
    try:
        load = os.getloadavg()[0]
        print(f"6 emulated servos (WidowX 250), {args.baud} baud, wire timing on, return "
              f"delay 0, {args.cycles} cycles each; Sync Write of Goal Position + read of "
              f"Present Position; {os.cpu_count()} CPUs, load average {load:.2f}"
              f"{', SCHED_FIFO' if args.rt else ''}, poll {args.poll}, emulator poll "
              f"{args.emulator_poll}")
        print(f"best of {args.repeat} runs (median ratio alongside: the spread is other "
              "load on the machine)")
        print(f"{'read':<16}{'cycles/s':>10}{'wire limit':>12}{'ratio':>8}{'median':>8}"
              f"{'CPU/cycle':>12}{'host':>10}{'retries':>9}")
        for fast in (False, True):
            runs = [loop(port, args.baud, fast, args.cycles, args.poll)
                    for _ in range(args.repeat)]
            r = max(runs, key=lambda x: x["ratio"])
            median = float(np.median([x["ratio"] for x in runs]))
            print(f"{r['read']:<16}{r['rate']:>10.0f}{r['limit']:>10.0f}Hz{r['ratio']:>8.3f}"
                  f"{median:>8.3f}{r['cpu_us']:>10.0f}us{r['host_us']:>8.0f}us"
                  f"{sum(x['retries'] for x in runs):>9d}")
    finally:
        stop_emulator(proc)
    return 0


if __name__ == "__main__":
    run_cli(main, "bench_bus_loop")
