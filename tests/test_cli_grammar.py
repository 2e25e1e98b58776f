"""The one CLI grammar (docs/cli-grammar.md) applied to every verb: defaults shown as
values, backend options listed, the robot named one way, one flag per concept and unit
(the old spellings working for a release with a deprecation line), outputs with defaults."""

import argparse
import re
import subprocess
import sys
from pathlib import Path

import pytest

from trajgen.cli import build_parser

ROOT = Path(__file__).resolve().parents[1]
ROBOT = ROOT / "configs" / "robots" / "wx250s.toml"
MOTION = ROOT / "configs" / "motions" / "wave.toml"

#: actions whose default is not a value the user chooses (a switch's False, --help)
_NO_VALUE = (argparse._HelpAction, argparse._VersionAction, argparse._StoreTrueAction,
             argparse._StoreFalseAction, argparse._StoreConstAction, argparse._CountAction)


def run_cli(*args, timeout=120):
    """The real console entry point in a subprocess: exit code, stdout, stderr."""
    proc = subprocess.run([sys.executable, "-m", "trajgen", *map(str, args)],
                          capture_output=True, text=True, cwd=ROOT, timeout=timeout)
    return proc.returncode, proc.stdout, proc.stderr


def _parsers(parser):
    yield parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for child in action.choices.values():
                yield from _parsers(child)


def _options():
    """(prog, flag, action) of every option of every verb (and sub-verb)."""
    for parser in _parsers(build_parser()):
        for action in parser._actions:
            if action.option_strings and not isinstance(action, _NO_VALUE):
                yield parser.prog, action.option_strings[-1], action


def _shown(value) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


def test_every_option_with_a_default_says_its_value():
    missing = [f"{prog} {flag} (default {action.default!r}): {action.help!r}"
               for prog, flag, action in _options()
               if action.default is not None and action.default != []
               and not ("default" in (action.help or "")
                        and _shown(action.default) in action.help)]
    assert not missing, "\n".join(missing)


def test_no_help_names_a_constant_instead_of_its_value():
    constant = re.compile(r"\b(trajgen|sim)(\.[a-z_]+)*\.[A-Z][A-Z0-9_]+\b")
    named = [f"{prog} {flag}: {action.help}" for prog, flag, action in _options()
             if constant.search(action.help or "")]
    assert not named, "\n".join(named)


def test_live_lookahead_help_shows_the_number():
    from trajgen.live import DEFAULT_LOOKAHEAD_S

    code, out, _ = run_cli("live", "--help")
    assert code == 0
    assert f"(default {DEFAULT_LOOKAHEAD_S:g})" in " ".join(out.split())
    assert "DEFAULT_LOOKAHEAD_S" not in out


def test_the_walk_sees_every_verb():
    from trajgen.cli import COMMANDS

    progs = {prog for prog, _, _ in _options()}
    for name, _, _ in COMMANDS:
        assert any(p == f"trajgen {name}" or p.startswith(f"trajgen {name} ")
                   for p in progs), name
