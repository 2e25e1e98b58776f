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
MOTION = ROOT / "configs" / "motions" / "wave_hello.toml"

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


# --- row 2: every backend option listed, from the backend's own table -----------------

BACKENDS = ("mujoco", "dynamixel")
#: constructor keywords every backend has (not --option keys) and the MuJoCo backend's
#: settle_s, a library argument the command line does not pass
_NOT_OPTIONS = {"robot", "rate_hz", "clock", "stop_policy", "settle_s"}


@pytest.mark.parametrize("name", BACKENDS)
def test_the_option_table_is_the_constructors_keywords_with_their_defaults(name):
    import inspect

    from trajgen.backends import get_backend
    from trajgen.backends.base import BackendOption

    cls = get_backend(name)
    params = {k: p for k, p in inspect.signature(cls.__init__).parameters.items()
              if k != "self" and k not in _NOT_OPTIONS}
    assert sorted(cls.options) == sorted(params)        # the same keys
    for key, spec in cls.options.items():
        assert isinstance(spec, BackendOption) and spec.meaning and spec.value, key
        assert spec.default, key
        default = params[key].default
        if default is not None and not isinstance(default, bool):
            assert spec.default == _shown(default), (key, spec.default, default)


@pytest.mark.parametrize("verb", ["run", "live", "teach"])
@pytest.mark.parametrize("name", BACKENDS)
def test_option_help_lists_every_key_with_meaning_unit_and_default(verb, name, tmp_path):
    from trajgen.backends import get_backend

    log = tmp_path / "never.csv"
    code, out, err = run_cli(verb, "--backend", name, "--log", log, "--option", "help")
    assert (code, err) == (0, "")
    text = " ".join(out.split())
    assert out.splitlines()[0] == f"{name} backend: --option KEY=VALUE, repeatable"
    for key, spec in get_backend(name).options.items():
        assert f"{key}={spec.value}" in out
        assert " ".join(spec.meaning.split()) in text
        assert f"default: {' '.join(spec.default.split())}" in text
        if spec.unit:
            assert f"unit: {spec.unit}" in text
    assert not log.exists()


def test_option_help_with_a_motion_and_a_port_reads_and_opens_nothing(tmp_path):
    port, log = tmp_path / "ttyNONE", tmp_path / "run.csv"
    code, out, err = run_cli("run", MOTION, "--backend", "dynamixel", "--port", port,
                             "--log", log, "--option", "help")
    assert (code, err) == (0, "")
    assert "latency_timer_ms=MS" in out and "return_delay_us=US" in out
    assert not port.exists() and not log.exists()
    assert not (ROOT / "out" / f"{MOTION.stem}-run.csv.partial").exists()


def test_option_help_without_a_backend_lists_every_backend():
    code, out, _ = run_cli("run", "--option", "help")
    assert code == 0
    assert "mujoco backend: --option" in out and "dynamixel backend: --option" in out


def test_option_help_of_an_unknown_backend_is_bad_input():
    code, out, err = run_cli("run", "--backend", "nope", "--option", "help")
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and "unknown backend" in err and "Traceback" not in err


def test_an_unknown_option_key_still_names_the_valid_ones(tmp_path):
    code, _, err = run_cli("run", MOTION, "--option", "nope=1", "--log", tmp_path / "l.csv",
                           "--no-plot")
    assert code == 2 and err.count("\n") == 1 and "'video_title'" in err
