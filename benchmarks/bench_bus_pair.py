"""Loop rate of the Dynamixel backend on two buses against one: several buses, one clock.

Two emulated WidowX chains (``trajgen emulate --wire-timing --return-delay-us 0 --poll
select``), each in its own process on its own pty, 6 servos at 1 Mbps: one is the
single-bus robot's (the shipped wx250s config), both are a two-arm robot's (the same six
joints twice, ``[buses.left]`` and ``[buses.right]``, the same ids on both).  Both
emulators wait in select(), not spinning, so the host's threads get the CPUs: this is
measured on a small machine and says how many CPUs it has.

Each cycle is what the streamer does per tick: one read (Fast Sync Read of Present
Position on every bus) and one write (Sync Write of Goal Position on every bus), as fast
as the loop goes.  Three cases, measured in the same way, interleaved round by round so
that other load on the machine hits them alike:

  one bus     the wx250s robot on one chain
  two buses   the two-arm robot, the second bus's reads in the backend's worker thread
  serial      the same robot with the worker stopped, so each read waits for the other
              (what the cycle would cost without concurrency: about 0.5x)

Printed: cycles per second (best and median of the rounds), the wire limit of one bus
(BusBudget), and the ratios two-bus / one-bus and serial / one-bus (target >= 0.8).

    python benchmarks/bench_bus_pair.py [--cycles 2000] [--rounds 5]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench_bus_loop import ROBOT, run_cli, start_emulator, stop_emulator  # noqa: E402
from trajgen.backends.dynamixel import BusBudget, DynamixelBackend  # noqa: E402
from trajgen.robot import load_robot  # noqa: E402

BAUD = 1_000_000


def pair_config(directory: Path) -> Path:
    """The wx250s joints twice, ``left_*`` on bus left and ``right_*`` on bus right."""
    single = load_robot(ROBOT)
    text = 'name = "wx250s-pair"\nrate_hz = 200\n'
    for bus in ("left", "right"):
        text += f"[buses.{bus}]\nbaud = {BAUD}\n"
    for bus in ("left", "right"):
        for j in single.joints:
            s = j.servo
            text += (f'[[joints]]\nname = "{bus}_{j.name}"\nbus = "{bus}"\nlower = {j.lower}\n'
                     f"upper = {j.upper}\nmax_velocity = {j.max_velocity}\n"
                     f"max_acceleration = {j.max_acceleration}\n"
                     f'servo = {{ id = {s.id}, model = "{s.model}", offset = {s.offset}, '
                     f"direction = {s.direction} }}\n")
    path = directory / "pair.toml"
    path.write_text(text)
    return path


def loop(robot, port, cycles: int, serial: bool = False) -> float:
    """Cycles per second of read + write on ``robot`` (Fast Sync Read, no health read)."""
    arm = DynamixelBackend(robot, rate_hz=1000, clock="lockstep", port=port,
                           fast_read="on", health_every=0, return_delay_us=0)
    q0 = np.zeros(robot.n_joints)
    wiggle = 0.01 * np.sin(np.linspace(0, 2 * np.pi, cycles))
    with arm:
        if serial:
            arm._close_workers()          # every bus's read in this thread, one by one
        for _ in range(200):              # warm up
            arm.read(), arm.write(q0)
        t0 = time.perf_counter()
        for k in range(cycles):
            state = arm.read()
            result = arm.write(q0 + wiggle[k])
            if state.fault or not result.ok:
                raise SystemExit(f"bench_bus_pair: fault: {state.fault or result.reason}")
        return cycles / (time.perf_counter() - t0)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--cycles", type=int, default=2000, help="cycles per run")
    parser.add_argument("--rounds", type=int, default=5, help="rounds of the three cases")
    args = parser.parse_args()
    emulators = [start_emulator(BAUD, False, "select") for _ in range(2)]
    try:
        with tempfile.TemporaryDirectory() as tmp:
            single = load_robot(ROBOT)
            pair = load_robot(pair_config(Path(tmp)))
            ports = [f"left={emulators[0][1]}", f"right={emulators[1][1]}"]
            limit = BusBudget(6, BAUD, 0.0).max_rate_hz(True)
            print(f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f}; 6 emulated "
                  f"servos per bus at {BAUD} baud, wire timing, return delay 0, emulators "
                  f"polling with select; Fast Sync Read + Sync Write, {args.cycles} cycles "
                  f"x {args.rounds} rounds, interleaved")
            rates: dict[str, list[float]] = {"one bus": [], "two buses": [], "serial": []}
            for _ in range(args.rounds):
                rates["one bus"].append(loop(single, emulators[0][1], args.cycles))
                rates["two buses"].append(loop(pair, ports, args.cycles))
                rates["serial"].append(loop(pair, ports, args.cycles, serial=True))
            best = {k: max(v) for k, v in rates.items()}
            median = {k: float(np.median(v)) for k, v in rates.items()}
            print(f"{'case':<12}{'best/s':>9}{'median/s':>10}{'/ wire':>8}{'/ one bus':>11}"
                  f"{'(median)':>10}")
            for case in rates:
                print(f"{case:<12}{best[case]:>9.0f}{median[case]:>10.0f}"
                      f"{best[case] / limit:>8.3f}{best[case] / best['one bus']:>11.3f}"
                      f"{median[case] / median['one bus']:>10.3f}")
            print(f"wire limit of one bus {limit:.0f} Hz; two buses / one bus: "
                  f"{median['two buses'] / median['one bus']:.3f} (target >= 0.8), serial "
                  f"would be {median['serial'] / median['one bus']:.3f}")
    finally:
        for proc, _ in emulators:
            stop_emulator(proc)
    return 0


if __name__ == "__main__":
    run_cli(main, "bench_bus_pair")
