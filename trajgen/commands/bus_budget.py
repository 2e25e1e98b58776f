"""`trajgen bus-budget --servos N --baud B`: wire time of one control cycle, highest rate.

``trajgen bus-budget --robot CONFIG`` gives the same figures for each bus of a robot
config (its servos on that bus, the bus's baud; ``--baud B`` sets every bus's,
``--baud NAME=B`` one bus's): a robot on several buses runs them at once, so its highest
rate is the slowest bus's.  ``--json`` then prints ``{"ok", "robot", "buses": {NAME:
{"servos", "baud", ...the figures of one bus...}}, "max_rate_hz": {...the slowest
bus's...}, "run_rate_hz": ...the slowest bus's...}``.

A cycle is one Sync Write of Goal Position plus one read of Present Position (Sync Read,
or Fast Sync Read), 4 bytes per servo, 10 bits per byte; see
:class:`trajgen.backends.dynamixel.BusBudget` for the packet sizes.  ``--health-every N``
adds the Dynamixel backend's read of Bus Watchdog (1 byte per servo, by the same kind of
read) every N-th tick, as its ``health_every`` option does; the cycle is then the mean
over N ticks.  A real bus also loses time in the USB adapter (its latency timer) and the
host; this is the wire's limit.  Only bauds the Dynamixel backend can open are accepted.

``run_rate_hz`` is what ``trajgen run`` itself takes as the bus's limit (the one
computation, :meth:`BusBudget.stream_rate_hz`, its warning uses): the read it will choose
(Fast Sync Read where every servo's model has it, the firmware assumed recent until the
open pings it) and its Bus Watchdog read (every tick, or ``--health-every``).  With
``--servos N`` no model is known: ``run_read`` is then Fast Sync Read, and
``run_assumes`` says so.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import TYPE_CHECKING

from trajgen.errors import InputError, TrajgenError

from trajgen.backends.dynamixel.budget import (DEFAULT_READ_EVERY, HEALTH_BYTES,
                                               reads_fast)

if TYPE_CHECKING:
    from trajgen.backends.dynamixel import BusBudget


_READS = (("sync_read", "Sync Read", False), ("fast_sync_read", "Fast Sync Read", True))
#: what ``run_rate_hz`` takes for granted when only a servo count is given
ASSUMES = ("every servo has Fast Sync Read (X430/X540 firmware 45+, X330 46+; not "
           "2XL430/2XC430: give --robot CONFIG to know)")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--servos", type=int, metavar="N",
                        help="servos on the bus (or --robot)")
    parser.add_argument("--baud", action="append", metavar="B|NAME=B",
                        help="bits per second; with --robot every bus's, or NAME=B one "
                        "bus's (repeatable; default: the config's)")
    parser.add_argument("--robot", type=Path, metavar="CONFIG",
                        help="a robot config instead of --servos: the figures of each of "
                        "its buses")
    parser.add_argument("--return-delay-us", type=float, default=0.0, metavar="US",
                        help="Return Delay Time of each servo in us (default 0; factory 500)")
    parser.add_argument("--health-every", type=int, default=None, metavar="N",
                        help="also read Bus Watchdog every N-th tick, as the dynamixel "
                        "backend's health_every option (its default: 1); default: not "
                        "in the cycle figures, every tick in run_rate_hz")
    parser.add_argument("--fast-read", action="store_true",
                        help="the rate to plan with is the Fast Sync Read one")
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")


def figures(budget: BusBudget, health_every: int = 0) -> dict:
    """The figures of one bus: :meth:`BusBudget.as_dict`, unchanged for ``health_every``
    0; otherwise with ``health_every`` and ``health_read_bytes`` added, and ``cycle_ms``
    (mean wire time per tick) and ``max_rate_hz`` including the Bus Watchdog read."""
    out = budget.as_dict()
    if not health_every:
        return out
    out["health_every"] = health_every
    out["health_read_bytes"] = {key: budget.read_bytes(fast, HEALTH_BYTES)
                                for key, _, fast in _READS}
    for key, _, fast in _READS:
        rate = budget.max_rate_hz(fast, 1, health_every, HEALTH_BYTES)
        out["cycle_ms"][key] = 1e3 / rate
        out["max_rate_hz"][key] = rate
    return out


def _run_figures(budget: BusBudget, fast: bool, health_every: int) -> dict:
    """What ``trajgen run`` takes as this bus's limit: ``run_rate_hz`` and ``run_read``."""
    return {"run_rate_hz": budget.stream_rate_hz(fast, DEFAULT_READ_EVERY, health_every),
            "run_read": "fast_sync_read" if fast else "sync_read"}


def _robot_buses(path: Path, bauds: list[str] | None) -> list[tuple[str, int, int, bool]]:
    """(bus name, servos, baud, Fast Sync Read) of each bus of robot config ``path`` that
    has servos; ``bauds``: the --baud items (B, or NAME=B)."""
    from trajgen.backends.dynamixel import check_baud
    from trajgen.backends.dynamixel.tables import joint_model
    from trajgen.backends.dynamixel.backend import per_bus
    from trajgen.robot import load_robot

    robot = load_robot(path)
    try:
        given = per_bus("baud", bauds, robot.bus_names, plain_for_all=True)
    except TrajgenError as exc:
        raise exc.at("--baud") from None
    out = []
    for bus in robot.buses:
        indices = robot.joints_on_bus(bus.name)
        servos = len(indices)
        if not servos:
            continue
        models = [joint_model(robot.joints[i], path) for i in indices]
        if bus.name in given:
            text = given[bus.name]
            if not (text.isascii() and text.isdigit()):
                raise InputError("not an integer", key="--baud", value=text,
                                 expected="a baud rate in bits per second")
            baud, where = int(text), dict(key="--baud")
        else:
            several = len(robot.buses) > 1
            baud = bus.baud or 1_000_000
            where = dict(file=path, key=f"buses.{bus.name}.baud" if several else "bus.baud")
        check_baud(baud, **where)
        out.append((bus.name, servos, baud, reads_fast(models)))
    if not out:
        raise InputError("no servos on any bus", key="--robot", value=str(path),
                         expected="a robot config whose joints have servo tables")
    return out


def run(args: argparse.Namespace) -> int:
    from trajgen.backends.dynamixel import BusBudget, check_baud
    from trajgen.backends.dynamixel.backend import MAX_EVERY
    from trajgen.backends.dynamixel.budget import DEFAULT_HEALTH_EVERY

    if args.robot is not None:
        if args.servos is not None:
            raise InputError("--servos and --robot both given", key="--servos",
                             value=args.servos, expected="--servos N --baud B, or --robot "
                             "CONFIG (the servos of each of its buses)")
        buses = _robot_buses(args.robot, args.baud)
    else:
        if args.servos is None or not args.baud:
            raise InputError("missing", key="--servos" if args.servos is None else "--baud",
                             expected="--servos N --baud B, or --robot CONFIG")
        if len(args.baud) > 1 or not (args.baud[0].isascii() and args.baud[0].isdigit()):
            raise InputError("not one integer", key="--baud", value=" ".join(args.baud),
                             expected="one baud rate in bits per second (NAME=B needs "
                             "--robot)")
        if not 1 <= args.servos <= 253:
            raise InputError("out of range", key="--servos", value=args.servos,
                             expected="1..253 servos")
        buses = [(None, args.servos, int(args.baud[0]), True)]
        check_baud(buses[0][2], key="--baud")     # only what the backend could open
    rd = args.return_delay_us
    if not (math.isfinite(rd) and 0 <= rd <= 508):
        raise InputError("out of range", key="--return-delay-us", value=rd,
                         expected="0..508 us (Return Delay Time 0..254 x 2 us)")
    health = args.health_every
    if health is not None and not 0 <= health <= MAX_EVERY:
        raise InputError("out of range", key="--health-every", value=health,
                         expected=f"a tick count in 0..{MAX_EVERY} (0: no Bus Watchdog read)")
    run_health = DEFAULT_HEALTH_EVERY if health is None else health
    health = health or 0
    chosen = "fast_sync_read" if args.fast_read else "sync_read"
    every = (f", Bus Watchdog read {_every(health)} (cycle: the mean per tick)"
             if health else "")
    if buses[0][0] is None:
        budget = BusBudget(args.servos, buses[0][2], rd)
        data = {**figures(budget, health), **_run_figures(budget, True, run_health),
                "run_assumes": ASSUMES}
        if args.json:
            print(json.dumps({"ok": True, **data}))
            return 0
        _print_bus(f"{args.servos} servos at {buses[0][2]} baud", args.servos, data, rd,
                   health, every, chosen, run_health, assumes=ASSUMES)
        return 0
    per = {}
    for name, n, baud, fast in buses:
        budget = BusBudget(n, baud, rd)
        per[name] = {"servos": n, "baud": baud, **figures(budget, health),
                     **_run_figures(budget, fast, run_health)}
    slowest = {key: min(d["max_rate_hz"][key] for d in per.values()) for key, _, _ in _READS}
    run_rate = min(d["run_rate_hz"] for d in per.values())
    if args.json:
        print(json.dumps({"ok": True, "robot": str(args.robot), "buses": per,
                          "max_rate_hz": slowest, "run_rate_hz": run_rate}))
        return 0
    for name, d in per.items():
        title = f"{d['servos']} servos at {d['baud']} baud"
        _print_bus(f"bus {name}: {title}" if len(per) > 1 else title, d["servos"], d, rd,
                   health, every, chosen, run_health)
    if len(per) > 1:
        print(f"the buses run at once: at most {slowest[chosen]:.0f} Hz (the slowest bus); "
              f"trajgen run at most {run_rate:.0f} Hz")
    return 0


def _plural(n: int, word: str) -> str:
    return f"{n} {word}" + ("" if n == 1 else "s")


def _every(n: int) -> str:
    return "every tick" if n == 1 else f"every {n} ticks"


def _print_bus(title: str, servos: int, data: dict, rd: float, health: int, every: str,
               chosen: str, run_health: int, assumes: str = "") -> None:
    print(f"{title}, return delay {rd:g} us, 4-byte position per servo{every}")
    print(f"  Sync Write: {data['sync_write_bytes']} bytes")
    for key, label, fast in _READS:
        delays = 1 if fast else servos
        mark = " <-" if key == chosen else ""
        watchdog = (f"; Bus Watchdog {data['health_read_bytes'][key]} bytes + "
                    f"{_plural(delays, 'return delay')} {_every(health)}" if health else "")
        print(f"  {label}: {data[key + '_bytes']} bytes + {_plural(delays, 'return delay')}"
              f"{watchdog}: cycle {data['cycle_ms'][key]:.3f} ms, at most "
              f"{data['max_rate_hz'][key]:.0f} Hz{mark}")
    read = dict((k, label) for k, label, _ in _READS)[data["run_read"]]
    watchdog = f"Bus Watchdog read {_every(run_health)}" if run_health else "no Bus Watchdog read"
    print(f"  trajgen run: at most {data['run_rate_hz']:.0f} Hz ({read}, {watchdog})"
          + (f", assuming {assumes}" if assumes else ""))
