"""`trajgen` command line: one verb per module in :mod:`trajgen.commands`.

Each command module exposes ``add_arguments(parser)`` and ``run(args) -> int``; its
name and one-line help are in :data:`COMMANDS`.  Errors derived from
:class:`trajgen.errors.TrajgenError` become a single ``trajgen: error: ...`` line on
stderr and the error's exit code (2 for bad input), never a traceback; with ``--json``
stdout also gets one object, ``{"ok": false, "error": ..., "exit_code": ...}``, so a
script reading it always gets one.  Command-line mistakes argparse catches are handled
the same way (:class:`ArgumentParser`), exit 2.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import signal
import sys

from trajgen import __version__, signals
from trajgen.errors import TrajgenError

# Order is the order of `trajgen --help`: the verb, its module, its one-line help.  A new
# verb is a new module plus one entry here.  The help lives here, not in the module, so
# that `trajgen --help` and `trajgen --version` import no verb (and with them numpy and
# MuJoCo: most of a second); a command line imports only the verb it names.
COMMANDS = [
    ("check", "trajgen.commands.check",
     "exact overshoot and limit check of a motion (exit 0 clean, 1 violation, 2 bad input)"),
    ("plot", "trajgen.commands.plot",
     "draw position, velocity and acceleration per joint, with limits and overshoot"),
    ("run", "trajgen.commands.run",
     "stream a checked motion to a backend (default: the simulated arm), report tracking"),
    ("live", "trajgen.commands.live",
     "stream a live session: JSON-line commands change the motion while it runs"),
    ("emulate", "trajgen.commands.emulate",
     "serve the emulated Dynamixel chain(s) of a robot config on ptys (the path on line "
     "1; NAME PATH per bus for several buses)"),
    ("teach", "trajgen.commands.teach",
     "move the arm by hand and capture keyframes (or --auto) into a checked motion file"),
    ("identify", "trajgen.commands.identify",
     "measure each joint's servo stiffness, lag and the limits the arm tracks, by test "
     "motions; write a robot config with them"),
    ("edit", "trajgen.commands.edit",
     "edit a motion's keyframe curves in the browser, checked as you drag"),
    ("scan", "trajgen.commands.scan", "list the servos on a Dynamixel bus: ids, models, firmware"),
    ("bus-budget", "trajgen.commands.bus_budget",
     "wire time per control cycle and the highest rate, for N servos at a baud rate"),
    ("export", "trajgen.commands.export",
     "write a motion as a ROS 2 JointTrajectory (echo YAML or a bag folder)"),
    ("dataset", "trajgen.commands.dataset",
     "LeRobot datasets (v3.0): import an episode as a motion, check every episode"),
]
#: the verbs' modules, in help order
COMMAND_MODULES = [module for _, module, _ in COMMANDS]


class ArgumentParser(argparse.ArgumentParser):
    """An argparse parser whose errors follow the bad-input rule: ONE line on stderr,
    ``PROG: error: MESSAGE (see PROG --help)``, exit 2; no usage block.

    Subparsers inherit the class (``add_subparsers`` uses ``type(self)``), so one parser
    covers every verb.  Arguments no parser knows are reported by the verb they followed
    (``trajgen run: error: unrecognized arguments: ...``), not by the top-level parser as
    argparse does, so the ``--help`` pointed at is the one that lists the options.
    """

    #: set by :func:`main` when the command line asks for --json
    json_errors = False

    def error(self, message: str):
        message = " ".join(str(message).splitlines())
        text = f"{self.prog}: error: {message} (see {self.prog} --help)"
        if ArgumentParser.json_errors:
            print(json.dumps({"ok": False, "error": text, "exit_code": 2}))
        self.exit(2, text + "\n")

    def parse_args(self, args=None, namespace=None):
        namespace, extra = self.parse_known_args(args, namespace)
        if extra:
            owner = getattr(namespace, "verb_parser", None) or self
            owner.error(f"unrecognized arguments: {' '.join(extra)}")
        return namespace


def build_parser(only: str | None = None) -> ArgumentParser:
    """The whole command line's parser; with ``only`` (a verb) the other verbs are
    listed with their help but their modules are not imported, nor their options added
    (what a command line needs: see :func:`named_verb`)."""
    parser = ArgumentParser(prog="trajgen", description="Plan, check and stream servo trajectories.")
    parser.add_argument("--version", action="version", version=f"trajgen {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name, module_name, text in COMMANDS:
        cmd = sub.add_parser(name, help=text, description=text)
        if only is None or name == only:
            module = importlib.import_module(module_name)
            module.add_arguments(cmd)
            cmd.set_defaults(handler=module.run, verb_parser=cmd)
    return parser


def named_verb(argv: list[str]) -> str:
    """The verb a command line names: its first word not an option ("" for none, as in
    ``trajgen --version``).  The top-level parser's only options take no value."""
    return next((arg for arg in argv if not arg.startswith("-")), "")


def main(argv: list[str] | None = None) -> int:
    """Run one command line (default: the process's); its exit status.  Called without
    ``argv`` it is the process (the console entry): a signal after the answer leaves with
    the answer's status; with ``argv`` (a test, a script) the signal handlers it installs
    are put back on return."""
    process = argv is None
    # First, before any numeric module loads (build_parser imports the verb, and with
    # it numpy and MuJoCo: most of a command's first half second): SIGINT / SIGTERM
    # from here on end the command as 130 / 143, never a traceback or a bare -15.
    saved = signals.install()
    argv = sys.argv[1:] if argv is None else list(argv)
    code = 1
    try:
        try:
            code = _command(argv)
        except SystemExit as exc:        # argparse's --help, --version and errors
            code = exc.code if isinstance(exc.code, int) else int(exc.code is not None)
            raise
        except BaseException as exc:
            signum = signals.received
            if signum is None:
                if not isinstance(exc, (KeyboardInterrupt, signals.Interrupted)):
                    raise                # not a signal's: a bug, shown as one
                signum = signals.signal_number(exc)
            code = _interrupted(argv, signum)
        if process:
            try:
                sys.stdout.flush()
                sys.stderr.flush()
            except (BrokenPipeError, ValueError):
                pass
            signals.hold_off()           # answered: the exit status is the answer's
    except (KeyboardInterrupt, signals.Interrupted) as exc:    # a second one, or late
        code = 128 + signals.signal_number(exc)
        if process:                      # nothing more reaches stdout: exit cannot block
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    finally:
        if process:
            signals.hold_off()
        else:
            signals.restore(saved)
    return code


def _command(argv: list[str]) -> int:
    if any(arg == "--rerun" or arg.startswith("--rerun=") for arg in argv):
        # the recording's writer first: it imports rerun-sdk while this process imports
        # the verb (trajgen.bridges.rerun_process.early)
        from trajgen.bridges.rerun_process import early

        with early(argv):
            return _verb(argv)
    return _verb(argv)


def _verb(argv: list[str]) -> int:
    parser = build_parser(only=named_verb(argv))
    ArgumentParser.json_errors = "--json" in argv
    try:
        args = parser.parse_args(argv)
    finally:
        ArgumentParser.json_errors = False
    try:
        return int(args.handler(args) or 0)
    except TrajgenError as exc:
        if signals.received is not None:
            raise                        # a signal's exception, wrapped on its way here
        if getattr(args, "json", False):
            print(json.dumps({"ok": False, "error": str(exc), "exit_code": exc.exit_code}))
        print(f"trajgen: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except BrokenPipeError:
        # The reader went away (`trajgen check ... | head`): not an error of ours.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


def _interrupted(argv: list[str], signum: int) -> int:
    """Report a command a signal ended before it could report itself (an import, the
    parsing, a check under way): 128 + signal number; with --json one object.  Further
    signals are ignored from here (the report is not cut in two); the caller settles
    them."""
    signals.hold_off()
    name = signal.Signals(signum).name
    code = 128 + signum
    try:
        if "--json" in argv:
            print(json.dumps({"ok": False, "error": f"interrupted by {name}",
                              "exit_code": code, "signal": name}), flush=True)
        print(f"trajgen: interrupted by {name}", file=sys.stderr, flush=True)
    except (BrokenPipeError, ValueError):
        pass
    return code


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
