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

from cli_inprocess import run_trajgen

ROOT = Path(__file__).resolve().parents[1]
ROBOT = ROOT / "configs" / "robots" / "wx250s.toml"
MOTION = ROOT / "configs" / "motions" / "wave_hello.toml"

#: actions whose default is not a value the user chooses (a switch's False, --help)
_NO_VALUE = (argparse._HelpAction, argparse._VersionAction, argparse._StoreTrueAction,
             argparse._StoreFalseAction, argparse._StoreConstAction, argparse._CountAction)


def run_cli(*args, timeout=None):
    """trajgen in this process (tests/cli_inprocess.py): exit code, stdout, stderr."""
    return run_trajgen(*args)


def run_process(*args, timeout=120):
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


# --- row 3: the robot as --robot CONFIG beside live's and teach's ROBOT -----------------

def _session(*args, lines="", timeout=120):
    proc = subprocess.run([sys.executable, "-m", "trajgen", "live", *map(str, args)],
                          capture_output=True, text=True, cwd=ROOT, input=lines,
                          timeout=timeout)
    return proc.returncode, proc.stdout, proc.stderr


@pytest.mark.parametrize("robot_args", [["--robot", ROBOT], [ROBOT, "--robot", ROBOT]],
                         ids=["flag", "both-the-same"])
def test_live_takes_the_robot_as_a_flag(tmp_path, robot_args):
    import json

    log = tmp_path / "s.csv"
    code, out, err = _session(*robot_args, "--clock", "lockstep", "--log", log,
                              lines='{"cmd": "state"}\n')
    assert code == 0, err
    state, summary = (json.loads(line) for line in out.splitlines())
    assert state["ok"] and state["cmd"] == "state" and len(state["commanded"]) == 6
    assert summary["event"] == "summary" and summary["log"] == str(log)


def test_live_names_its_log_after_the_robot_given_by_flag(tmp_path):
    import shutil

    robot = shutil.copy(ROBOT, tmp_path / "myarm.toml")
    text = Path(robot).read_text()
    # the copy's relative model path is made absolute: it loads from its new folder
    mjcf = (ROOT / "configs" / "robots").resolve()
    Path(robot).write_text(re.sub(r'mjcf = "([^"]+)"',
                                  lambda m: f'mjcf = "{(mjcf / m.group(1)).resolve()}"', text))
    proc = subprocess.run([sys.executable, "-m", "trajgen", "live", "--robot", robot,
                           "--clock", "lockstep"], capture_output=True, text=True,
                          cwd=tmp_path, input="", timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "out" / "myarm-live.csv").exists()


@pytest.mark.parametrize("verb", ["live", "teach", "identify"])
def test_two_different_robots_are_bad_input(tmp_path, verb):
    other = ROOT / "configs" / "robots" / "vx300s.toml"
    written = tmp_path / "taught.toml"
    extra = (["-o", written] if verb in ("teach", "identify") else
             ["--log", written.with_suffix(".csv")])
    code, out, err = run_cli(verb, ROBOT, "--robot", other, *extra)
    assert code == 2 and out == ""
    assert err == (f"trajgen: error: --robot = {str(other)!r}: two different robot configs; "
                   f"expected ROBOT or --robot CONFIG, one robot (ROBOT is {ROBOT})\n")
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("verb", ["live", "teach", "identify"])
def test_no_robot_at_all_is_bad_input(tmp_path, verb):
    import json

    extra = ["-o", tmp_path / "t.toml"] if verb == "teach" else ["--json"]
    code, out, err = run_cli(verb, *extra)
    assert code == 2
    assert err.count("\n") == 1 and "no robot config given" in err
    assert f"trajgen {verb} --robot CONFIG" in err
    if verb != "teach":                 # teach has no --json
        assert json.loads(out)["exit_code"] == 2


@pytest.mark.parametrize("verb", ["teach", "identify"])
def test_teach_and_identify_read_the_robot_given_by_flag(tmp_path, verb):
    # the robot loads (its joints are known) and the next check refuses: nothing opened
    code, _, err = run_cli(verb, "--robot", ROBOT, "-o", tmp_path / "t.toml", "--joints",
                           "nosuch")
    assert code == 2 and err.count("\n") == 1
    assert "--joints" in err and "waist" in err
    assert not (tmp_path / "t.toml").exists()


# --- row 4: one spelling per unit: --return-delay-us, --latency-timer-ms ----------------

RETURN_DELAY_DEPRECATED = ("trajgen: warning: --return-delay is deprecated and goes in the "
                           "next release; use --return-delay-us {us} (the same delay in us)\n")
LATENCY_DEPRECATED = ("trajgen: warning: --option latency_timer_ms is deprecated and goes in "
                      "the next release; use --latency-timer-ms MS\n")


def _return_delay_time(*flags):
    """Return Delay Time (register 9, x 2 us) of servo 1 of `trajgen emulate --robot
    wx250s *flags`, read through dynamixel-sdk; and the emulator's exit code and stderr."""
    import signal

    from dynamixel_sdk import COMM_SUCCESS, PacketHandler, PortHandler

    proc = subprocess.Popen([sys.executable, "-m", "trajgen", "emulate", "--robot", ROBOT,
                             *flags], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        path = proc.stdout.readline().strip()
        port = PortHandler(path)
        assert port.openPort(), path
        value, result, error = PacketHandler(2.0).read1ByteTxRx(port, 1, 9)
        port.closePort()
        assert (result, error) == (COMM_SUCCESS, 0)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return value, proc.returncode, err


def test_emulate_takes_the_return_delay_in_us():
    value, code, err = _return_delay_time("--return-delay-us", "40")
    assert (value, code, err) == (20, 143, "")


def test_emulate_return_delay_in_register_units_still_works_with_a_deprecation_line():
    value, code, err = _return_delay_time("--return-delay", "20")
    assert (value, code) == (20, 143)
    assert err == RETURN_DELAY_DEPRECATED.format(us=40)


@pytest.mark.parametrize("flags, words", [
    (["--return-delay-us", "40", "--return-delay", "20"], ["not allowed with argument"]),
    (["--return-delay-us", "509"], ["--return-delay-us = 509", "0..508"]),
    (["--return-delay-us", "nan"], ["--return-delay-us = nan"]),
    (["--return-delay-us", "-2"], ["--return-delay-us = -2"]),
])
def test_bad_return_delays_are_one_line_exit_2(flags, words):
    code, out, err = run_cli("emulate", "--robot", ROBOT, *flags)
    assert code == 2 and out == ""          # no pty printed: nothing served
    assert err.count("\n") == 1
    assert all(w in err for w in words), err


def test_an_old_return_delay_out_of_range_keeps_its_exit_code_and_says_both():
    code, out, err = run_cli("emulate", "--robot", ROBOT, "--return-delay", "255")
    assert code == 2 and out == ""
    warning, error = err.splitlines(keepends=True)
    assert warning == RETURN_DELAY_DEPRECATED.format(us=510)
    assert error.startswith("trajgen: error: --return-delay = 255: out of range")


def _run_emulated(*extra, tmp_path):
    """``run --emulate``: trajgen starts its emulator as a child, so a process of its own."""
    return run_process("run", MOTION, "--emulate", "--clock", "lockstep", "--no-plot", "--quiet",
                   "--log", tmp_path / "run.csv", "--json", *extra)


def test_run_takes_the_latency_timer_as_scan_spells_it(tmp_path):
    import json

    code, out, err = _run_emulated("--latency-timer-ms", "32", tmp_path=tmp_path)
    assert code == 0, err
    assert json.loads(out)["stopped"] == "done" and "deprecated" not in err


def test_the_latency_timer_as_an_option_still_works_with_a_deprecation_line(tmp_path):
    import json

    code, out, err = _run_emulated("--option", "latency_timer_ms=32", tmp_path=tmp_path)
    assert code == 0, err
    assert json.loads(out)["stopped"] == "done"
    assert err.splitlines(keepends=True)[0] == LATENCY_DEPRECATED


def test_the_flag_and_the_parsed_option_are_the_same_backend_argument(capsys):
    from trajgen.backends import get_backend
    from trajgen.commands.arguments import backend_options

    cls = get_backend("dynamixel")
    parser = build_parser(only="run")
    flag = parser.parse_args(["run", str(MOTION), "--latency-timer-ms", "8"])
    option = parser.parse_args(["run", str(MOTION), "--option", "latency_timer_ms=8"])
    assert backend_options(flag, cls) == {"latency_timer_ms": 8.0}
    assert capsys.readouterr().err == ""
    assert backend_options(option, cls) == {"latency_timer_ms": "8"}
    assert capsys.readouterr().err == LATENCY_DEPRECATED


@pytest.mark.parametrize("extra, words", [
    (["--latency-timer-ms", "300"], ["--latency-timer-ms = 300", "0..255"]),
    (["--latency-timer-ms", "nan"], ["--latency-timer-ms"]),
    (["--option", "latency_timer_ms=300"], ["--option latency_timer_ms = '300'", "0..255"]),
    (["--latency-timer-ms", "4", "--option", "latency_timer_ms=4"],
     ["given twice", "--latency-timer-ms MS"]),
])
def test_bad_latency_timers_are_one_error_line_exit_2_before_the_port_opens(tmp_path, extra,
                                                                            words):
    code, out, err = run_cli("run", MOTION, "--backend", "dynamixel", "--port", "/dev/null",
                             "--no-plot", "--log", tmp_path / "run.csv", *extra)
    assert code == 2 and out == ""
    errors = [line for line in err.splitlines() if not line.startswith("trajgen: warning:")]
    assert len(errors) == 1 and all(w in errors[0] for w in words), err
    assert not (tmp_path / "run.csv").exists()
    if "--option" in extra and "--latency-timer-ms" not in extra:
        assert err.splitlines(keepends=True)[0] == LATENCY_DEPRECATED


def test_the_latency_flag_is_dynamixel_s(tmp_path):
    code, _, err = run_cli("run", MOTION, "--latency-timer-ms", "4", "--no-plot", "--log",
                           tmp_path / "run.csv")
    assert code == 2 and err.count("\n") == 1
    assert "'latency_timer_ms'" in err and "mujoco" in err


# --- row 5: --fit-tolerance, the fit's largest deviation (teach --auto, dataset) --------

FIT_DEPRECATED = ("trajgen: warning: --tolerance (the fit's) is deprecated and goes in the "
                  "next release; use --fit-tolerance RAD\n")


@pytest.mark.parametrize("verb", [["teach"], ["dataset", "import"], ["dataset", "check"]])
def test_the_fit_tolerance_has_its_own_name_and_the_old_one_parses_to_it(verb):
    from trajgen.commands.arguments import fit_tolerance_from_args

    parser = build_parser(only=verb[0])
    rest = {"teach": [str(ROBOT), "-o", "t.toml", "--auto"],
            "dataset": ["DIR", "--robot", str(ROBOT)]}[verb[0]]
    if verb == ["dataset", "import"]:
        rest += ["-o", "t.toml", "--episode", "0"]
    new = parser.parse_args([*verb, *rest, "--fit-tolerance", "0.02"])
    old = parser.parse_args([*verb, *rest, "--tolerance", "0.02"])
    default = parser.parse_args([*verb, *rest])
    assert fit_tolerance_from_args(new) == (0.02, "--fit-tolerance")
    assert fit_tolerance_from_args(old) == (0.02, "--tolerance")
    assert fit_tolerance_from_args(default) == (0.01, "--fit-tolerance")


def test_check_keeps_tolerance_as_the_bracket_slack():
    code, _, err = run_cli("check", MOTION, "--fit-tolerance", "0.01")
    assert code == 2 and "unrecognized arguments: --fit-tolerance" in err


@pytest.mark.parametrize("flags", [["--fit-tolerance", "0.01", "--tolerance", "0.01"]])
@pytest.mark.parametrize("verb", [["teach", str(ROBOT), "--auto"], ["dataset", "check", "DIR",
                                                                     "--robot", str(ROBOT)]])
def test_both_spellings_of_the_fit_tolerance_are_bad_input(tmp_path, verb, flags):
    extra = ["-o", tmp_path / "t.toml"] if verb[0] == "teach" else []
    code, out, err = run_cli(*verb, *extra, *flags)
    assert code == 2 and out == "" and err.count("\n") == 1
    assert "not allowed with argument --fit-tolerance" in err
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("flag", ["--fit-tolerance", "--tolerance"])
def test_a_fit_tolerance_out_of_range_names_the_spelling_given(tmp_path, flag):
    code, out, err = run_cli("teach", ROBOT, "-o", tmp_path / "t.toml", "--auto", flag, "-1")
    assert code == 2 and out == ""
    lines = err.splitlines(keepends=True)
    if flag == "--tolerance":
        assert lines.pop(0) == FIT_DEPRECATED
    assert lines == [f"trajgen: error: {flag} = -1.0: out of range; expected rad in (0, 0.1]\n"]
    assert not (tmp_path / "t.toml").exists()


def test_dataset_import_with_the_old_fit_spelling_still_imports_and_says_so(tmp_path):
    import json

    data = ROOT / "tests" / "data" / "lerobot_koch_v3"
    robot = ROOT / "configs" / "robots" / "koch_v1_1.toml"
    args = ["dataset", "import", data, "--episode", "0", "--robot", robot, "--json"]
    calibration = sorted(data.glob("*.json"))
    if calibration:
        args += ["--calibration", calibration[0]]
    new = run_cli(*args, "-o", tmp_path / "new.toml", "--fit-tolerance", "0.02")
    old = run_cli(*args, "-o", tmp_path / "old.toml", "--tolerance", "0.02")
    assert new[0] == old[0] and new[2] == "", new
    assert old[2] == FIT_DEPRECATED
    assert json.loads(new[1])["keyframes"] == json.loads(old[1])["keyframes"]
    assert (tmp_path / "new.toml").read_text() == (tmp_path / "old.toml").read_text().replace(
        "old.toml", "new.toml")


# --- row 6: plot has a default output, as run has ---------------------------------------

def _in(cwd, *args):
    """trajgen in this process with ``cwd`` as its working folder."""
    return run_trajgen(*args, cwd=cwd)


def test_plot_without_o_writes_out_motion_png(tmp_path):
    code, out, err = _in(tmp_path, "plot", MOTION)
    assert code == 0, err
    written = tmp_path / "out" / f"{MOTION.stem}.png"
    assert out == f"wrote {Path('out') / written.name}\n"
    assert written.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == [written.name]


def test_plot_and_run_defaults_do_not_overwrite_each_other(tmp_path):
    from trajgen.commands.plot import default_output

    assert default_output(MOTION) == Path("out") / f"{MOTION.stem}.png"
    assert default_output(MOTION) != Path("out") / f"{MOTION.stem}-run.png"


def test_plot_of_a_tool_space_motion_without_o_writes_both_figures(tmp_path):
    motion = ROOT / "configs" / "motions" / "wx250s_tool_arc.toml"
    code, out, err = _in(tmp_path, "plot", motion)
    assert code == 0, err
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == [
        f"{motion.stem}-joints.png", f"{motion.stem}.png"]


def test_plot_s_default_folder_that_is_a_file_is_bad_input(tmp_path):
    (tmp_path / "out").write_text("not a folder")
    code, out, err = _in(tmp_path, "plot", MOTION)
    assert code == 2 and out == "" and err.count("\n") == 1
    assert "--output" in err and "out" in err and "Traceback" not in err
    assert (tmp_path / "out").read_text() == "not a folder"


def test_plot_with_o_still_writes_there(tmp_path):
    code, _, err = _in(tmp_path, "plot", MOTION, "-o", tmp_path / "mine.svg")
    assert code == 0, err
    assert (tmp_path / "mine.svg").exists() and not (tmp_path / "out").exists()
