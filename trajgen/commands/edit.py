"""`trajgen edit MOTION`: the keyframe curve editor in the browser.

Serves a page on 127.0.0.1 (``--listen 127.0.0.1:PORT``; port 0, the default, picks a
free one) and prints its URL, ``http://127.0.0.1:N/?token=...``, alone on the first
line of stdout (a browser is opened where there is a display, unless --no-browser).
Every edit on the page is checked by trajgen's own check; the page saves the motion file
in place.  No bus opens unless the command line names one (``--port``), and then each
run is confirmed on the page.

Exit status: 130 / 143 on SIGINT / SIGTERM (the server's only way to end), after the
unsaved edits are kept in the recovery file beside the motion (``MOTION.recovery``,
offered at the next start); 2 bad input (nothing served, no port opened); 1 when the
unsaved edits could not be kept.
"""

from __future__ import annotations

import argparse
import os
import socket
import sys
from pathlib import Path

from trajgen.commands.arguments import add_motion_arguments
from trajgen.commands.inputs import command_inputs
from trajgen.commands.live import parse_listen
from trajgen.commands.outputs import check_outputs
from trajgen.errors import ConfigError, InputError



def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_motion_arguments(parser)
    parser.add_argument("--listen", metavar="127.0.0.1:PORT", default="127.0.0.1:0",
                        help="where to serve the page, this machine only (default "
                             "127.0.0.1:0: port 0 picks a free one)")
    parser.add_argument("--no-browser", action="store_true",
                        help="print the URL only, open no browser")
    parser.add_argument("--port", metavar="PATH",
                        help="a Dynamixel bus (serial device) the page may run the motion "
                             "on, each run confirmed on the page (default: none, only the "
                             "simulated arm)")
    parser.add_argument("--baud", type=int, metavar="BAUD",
                        help="the bus's baud rate (default: the robot config's)")


def _has_display() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")) or \
        sys.platform in ("darwin", "win32")


def _bind(value: str) -> socket.socket:
    host, port = parse_listen(value, "edit")
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    try:
        sock.bind((host, port))
    except OSError as exc:
        sock.close()
        raise InputError(f"cannot listen there: {exc.strerror or exc}", key="--listen",
                         value=value, expected="a free port") from None
    sock.listen(16)
    sock.setblocking(False)
    return sock


def run(args: argparse.Namespace) -> int:
    try:
        from trajgen.edit.server import Editor
        from trajgen.edit.runner import Bus
        from trajgen.edit.session import EditSession
    except ImportError as exc:
        raise InputError(f"the editor needs its web server ({exc.name} is not installed)",
                         key="edit", value=exc.name,
                         expected="pip install 'trajgen[edit]'") from None
    parse_listen(args.listen, "edit")
    if args.baud is not None and args.port is None:
        raise InputError("a baud rate without a bus", key="--baud", value=args.baud,
                         expected="--port PATH with it")
    session = EditSession(args.motion, args.robot)
    inputs = command_inputs(motion=session.base)
    check_outputs({"the recovery file": session.recovery}, inputs=inputs)
    others = {what: path for what, path in inputs.items() if what != "the motion file"}
    check_outputs({"the motion file (saved)": args.motion}, inputs=others)
    bus = None
    if args.port is not None:
        options = {"port": args.port}
        if args.baud is not None:
            options["baud"] = args.baud
        bus = Bus("dynamixel", options)
    editor = Editor(session, bus=bus)
    sock = _bind(args.listen)

    def ready():
        url = editor.url()
        print(url, flush=True)
        if session.recovery_offer is not None:
            print(f"trajgen: unsaved edits from an earlier session are in "
                  f"{session.recovery}: the page offers them", file=sys.stderr, flush=True)
        if not args.no_browser and _has_display():
            import webbrowser

            webbrowser.open(url)

    try:
        signum = editor.serve(sock, on_ready=ready)
    finally:
        sock.close()
    from trajgen import signals

    signals.hold_off()                   # ending: the edits are kept, not cut in two
    if signum is None:                   # only a signal ends it: this is a fault
        print("trajgen: fault: the editor's server stopped by itself", file=sys.stderr)
        code = 1
    else:
        signals.note_signal(signum)
        code = 128 + signum
    try:
        kept = session.write_recovery()
    except ConfigError as exc:
        print(f"trajgen: error: {exc}", file=sys.stderr)
        return 1
    if kept is not None:
        print(f"trajgen: unsaved edits kept in {kept}", file=sys.stderr)
    return code
