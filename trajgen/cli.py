"""`trajgen` command line: one verb per module in :mod:`trajgen.commands`.

Each command module exposes ``NAME``, ``HELP``, ``add_arguments(parser)`` and
``run(args) -> int``.  Errors derived from :class:`trajgen.errors.TrajgenError` become a
single ``trajgen: error: ...`` line on stderr and the error's exit code (2 for bad input),
never a traceback; with ``--json`` stdout also gets one object, ``{"ok": false, "error":
..., "exit_code": ...}``, so a script reading it always gets one.  Command-line mistakes
argparse catches are handled the same way (:class:`ArgumentParser`), exit 2.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import sys

from trajgen import __version__
from trajgen.errors import TrajgenError

# Order is the order of `trajgen --help`.  A new verb is a new module plus one entry here.
COMMAND_MODULES = [
    "trajgen.commands.check",
    "trajgen.commands.plot",
    "trajgen.commands.run",
    "trajgen.commands.live",
    "trajgen.commands.emulate",
    "trajgen.commands.teach",
    "trajgen.commands.scan",
    "trajgen.commands.bus_budget",
]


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


def build_parser() -> ArgumentParser:
    parser = ArgumentParser(prog="trajgen", description="Plan, check and stream servo trajectories.")
    parser.add_argument("--version", action="version", version=f"trajgen {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for module_name in COMMAND_MODULES:
        module = importlib.import_module(module_name)
        cmd = sub.add_parser(module.NAME, help=module.HELP, description=module.HELP)
        module.add_arguments(cmd)
        cmd.set_defaults(handler=module.run, verb_parser=cmd)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser()
    ArgumentParser.json_errors = "--json" in argv
    try:
        args = parser.parse_args(argv)
    finally:
        ArgumentParser.json_errors = False
    try:
        return int(args.handler(args) or 0)
    except TrajgenError as exc:
        if getattr(args, "json", False):
            print(json.dumps({"ok": False, "error": str(exc), "exit_code": exc.exit_code}))
        print(f"trajgen: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("trajgen: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # The reader went away (`trajgen check ... | head`): not an error of ours.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
