"""`trajgen scan --port PATH [--baud B]`: the servos on a bus, by broadcast ping.

Every servo answers a broadcast ping with its model number and firmware version; the
table lists id, model and firmware.  ``--json`` prints one object, ``{"ok": bool, "port",
"baud", "servos": [{"id", "model", "model_number", "firmware"}, ...]}``; ``ok`` is false
(exit 1) when no servo answered.  A bus that misbehaves (a lost port, corrupt statuses) is
a fault, exit 1; bad arguments exit 2 before the port opens.
"""

from __future__ import annotations

import argparse
import json
import math

from trajgen.errors import InputError, TrajgenError



def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--port", required=True, metavar="PATH",
                        help="serial device (or the path trajgen emulate printed)")
    parser.add_argument("--baud", type=int, default=1_000_000, metavar="B",
                        help="baud rate (default 1000000)")
    parser.add_argument("--latency-timer-ms", type=float, default=16.0, metavar="MS",
                        help="USB latency timer the timeouts assume (default 16)")
    parser.add_argument("--json", action="store_true", help="print the servos as JSON")


def scan(port: str, baud: int = 1_000_000, latency_timer_ms: float = 16.0) -> list[dict]:
    """[{"id", "model", "model_number", "firmware"}, ...] in id order, by broadcast ping."""
    from trajgen.backends.dynamixel import (PORT_ERRORS, BusFault, PacketHandler,
                                            broadcast_ping, check_baud, model_name, open_port)

    check_baud(baud, key="--baud")
    if not (math.isfinite(latency_timer_ms) and 0 <= latency_timer_ms <= 255):
        raise InputError("out of range", key="--latency-timer-ms", value=latency_timer_ms,
                         expected="0..255 ms (an FTDI latency timer)")
    handle = open_port(port, baud, latency_timer_ms)
    ph = PacketHandler()
    try:
        found, corrupt = broadcast_ping(ph, handle)
    except PORT_ERRORS as exc:
        raise BusFault(f"serial port lost during the scan: {exc}", key="--port",
                       value=port) from None
    finally:
        try:
            handle.closePort()
        except PORT_ERRORS:
            pass
    if corrupt:
        heard = sorted(found) or "none"
        raise BusFault(f"{corrupt} corrupt status(es) (CRC) in the broadcast ping: a servo "
                       f"answered but cannot be listed (heard: {heard})", key="--port",
                       value=port, expected="a bus whose statuses come through (check the "
                       "cable, its termination and the baud)")
    servos = []
    for i, reply in sorted(found.items()):
        number = reply.data[0] | reply.data[1] << 8
        servos.append({"id": i, "model": model_name(number), "model_number": number,
                       "firmware": reply.data[2]})
    return servos


def run(args: argparse.Namespace) -> int:
    try:
        servos = scan(args.port, args.baud, args.latency_timer_ms)
    except TrajgenError as exc:
        if exc.key == "port" and exc.file is None:
            raise exc.at("--port") from None        # the flag that named the port
        raise
    if args.json:
        print(json.dumps({"ok": bool(servos), "port": args.port, "baud": args.baud,
                          "servos": servos}))
        return 0 if servos else 1
    if not servos:
        print(f"no servo answered on {args.port} at {args.baud} baud")
        return 1
    print(f"{len(servos)} servo(s) on {args.port} at {args.baud} baud")
    print(f"{'id':>4}  {'model':<12} {'number':>6}  firmware")
    for s in servos:
        print(f"{s['id']:>4}  {s['model']:<12} {s['model_number']:>6}  {s['firmware']:>8}")
    return 0
