"""tests/cli_inprocess.py: a ``trajgen`` command in the test process answers as the
console entry does (exit code, stdout, stderr) and leaves the process as it found it."""

import os
import signal
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import trajgen  # noqa: E402
from trajgen import signals  # noqa: E402

from cli_inprocess import ROOT, run_trajgen  # noqa: E402

WAVE = ROOT / "configs" / "motions" / "wave_hello.toml"


def test_exit_codes_and_outputs_as_the_console_entry_gives_them():
    assert run_trajgen("--version") == (0, f"trajgen {trajgen.__version__}\n", "")
    code, out, err = run_trajgen("run", "--help")          # argparse's SystemExit(0)
    assert code == 0 and out.startswith("usage: trajgen run") and err == ""
    code, out, err = run_trajgen("run", WAVE, "--rate", "abc")   # argparse's SystemExit(2)
    assert (code, out) == (2, "") and err.startswith("trajgen run: error: argument --rate")
    code, out, err = run_trajgen("check", ROOT / "configs" / "motions" / "wave_overshoot.toml")
    assert code == 1 and "bracket" in out
    code, out, err = run_trajgen("check", "nowhere.toml")           # relative to cwd
    assert code == 2 and out == "" and err.count("\n") == 1 and "nowhere.toml" in err


def test_the_working_folder_is_the_one_given_and_put_back(tmp_path):
    before = os.getcwd()
    code, out, err = run_trajgen("plot", WAVE, cwd=tmp_path)
    assert code == 0, err
    assert (tmp_path / "out" / "wave_hello.png").is_file()      # plot's default, in cwd
    assert os.getcwd() == before


def test_stdin_is_no_terminal_and_is_put_back(tmp_path):
    before = sys.stdin
    code, out, err = run_trajgen("identify", ROOT / "configs" / "robots" / "wx250s.toml",
                                 "--backend", "dynamixel", "--port", tmp_path / "no-tty")
    assert (code, out) == (2, "") and "no terminal to confirm" in err and "--yes" in err
    assert sys.stdin is before


def test_a_run_leaves_handlers_environment_figures_and_argv_as_they_were(tmp_path):
    def mine(signum, frame):
        pass

    previous = {s: signal.signal(s, mine) for s in (signal.SIGINT, signal.SIGTERM)}
    env = dict(os.environ)
    argv, path = list(sys.argv), list(sys.path)
    figure = plt.figure()                       # the test's own figure stays open
    try:
        code, out, err = run_trajgen("run", WAVE, "--rate", "100", "--quiet",
                                     "--log", tmp_path / "r.csv", "--plot", tmp_path / "r.png")
        assert code == 0, err
        assert (tmp_path / "r.png").is_file()
        assert signal.getsignal(signal.SIGINT) is mine
        assert signal.getsignal(signal.SIGTERM) is mine
        assert dict(os.environ) == env
        assert (sys.argv, sys.path) == (argv, path)
        assert plt.get_fignums() == [figure.number]
        assert signals.received is None
    finally:
        plt.close(figure)
        for s, handler in previous.items():
            signal.signal(s, handler)


def test_the_figure_of_an_earlier_command_is_not_in_a_later_one(tmp_path):
    for name in ("a", "b"):
        code, _, err = run_trajgen("plot", WAVE, "-o", tmp_path / f"{name}.png")
        assert code == 0, err
        assert plt.get_fignums() == []
    assert Path(tmp_path / "a.png").read_bytes() == Path(tmp_path / "b.png").read_bytes()
