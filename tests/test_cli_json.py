"""Every `--json` command prints exactly one JSON object on stdout, whatever the outcome:
clean, violations, a refusal, a fault, bad input, an argparse error."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from cli_inprocess import run_trajgen

ROOT = Path(__file__).resolve().parents[1]
MOTIONS = ROOT / "configs" / "motions"


def run_cli(*args, cwd=ROOT):
    """trajgen in this process (tests/cli_inprocess.py): exit code, stdout, stderr."""
    return run_trajgen(*args, cwd=cwd)


def run_process(*args, cwd=ROOT):
    """The console entry point in a fresh process: what reaches the real stdout (fd 1,
    C writes included) and the exit status."""
    proc = subprocess.run([sys.executable, "-m", "trajgen", *map(str, args)],
                          capture_output=True, text=True, cwd=cwd, timeout=300)
    return proc.returncode, proc.stdout, proc.stderr


def one_object(stdout: str) -> dict:
    """The one JSON object stdout holds (json.loads refuses anything after it)."""
    def strict(constant):
        raise ValueError(f"not JSON: {constant}")

    data = json.loads(stdout, parse_constant=strict)
    assert isinstance(data, dict), stdout
    return data


@pytest.mark.parametrize("args, code, check", [
    (["check", MOTIONS / "wave_hello.toml"], 0, lambda d: d["ok"] is True),
    (["check", MOTIONS / "wave_overshoot.toml"], 1,
     lambda d: d["ok"] is False and "--repair" in d["refusal"]),
    (["check", MOTIONS / "nowhere.toml"], 2,
     lambda d: d == {"ok": False, "error": d["error"], "exit_code": 2}
     and "no such file" in d["error"]),
    (["check", MOTIONS / "wave_hello.toml", "--rows", "many"], 2,
     lambda d: d["ok"] is False and "--rows" in d["error"]),
    (["check", MOTIONS / "wave_hello.toml", "--tolerance", "nan"], 2,
     lambda d: "--tolerance" in d["error"]),
    (["bus-budget", "--servos", "6", "--baud", "1000000"], 0,
     lambda d: d["max_rate_hz"]["sync_read"] > 0),
    (["bus-budget", "--servos", "0", "--baud", "1000000"], 2,
     lambda d: "--servos" in d["error"]),
    (["scan", "--port", "/nonexistent/tty", "--baud", "12345"], 2,
     lambda d: d["ok"] is False and d["exit_code"] == 2),
])
def test_one_object_for_every_outcome(args, code, check):
    got, out, err = run_cli(*args, "--json")
    assert got == code, err
    data = one_object(out)
    assert check(data), data
    if code == 2:
        assert err.count("\n") == 1 and err.startswith("trajgen"), err


def test_run_refused_prints_the_refusal_with_its_violations(tmp_path):
    log = tmp_path / "run.csv"
    code, out, err = run_cli("run", MOTIONS / "wave_overshoot.toml", "--json", "--quiet",
                             "--log", log, "--no-plot")
    data = one_object(out)
    assert code == 1 and not log.exists()
    assert data["ok"] is False and data["stopped"] == "refused" and data["ticks"] == 0
    assert data["fault"].startswith("refusing to run: the curve leaves a keyframe bracket")
    assert data["violations"] and {v["kind"] for v in data["violations"]} == {"bracket"}
    assert data["files"] == {} and data["log"] is None
    assert "refusing to run" in err


def test_run_bad_input_prints_one_error_object(tmp_path):
    """The argparse error in a fresh process (one representative of the process's own
    stdout); the other outcomes in this one."""
    code, out, err = run_cli("run", MOTIONS / "wave_hello.toml", "--json", "--rate", "-5",
                             "--log", tmp_path / "run.csv")
    data = one_object(out)
    assert code == 2 and data["exit_code"] == 2 and "--rate" in data["error"]
    assert err.count("\n") == 1
    code, out, _ = run_process("run", MOTIONS / "wave_hello.toml", "--json", "--bogus")
    assert code == 2 and "unrecognized arguments" in one_object(out)["error"]
