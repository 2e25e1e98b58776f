"""The README runs as written: each Python example on its own, the motion-file pattern,
the tour's commands in a fresh shell with only the venv activated, and the two commands
are what CI runs."""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from trajgen.gate import pass_gate
from trajgen.motion import load_motion

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()
PYTHON_BLOCKS = re.findall(r"```python\n(.*?)```", README, re.S)


def _block_after(marker: str, lang: str = "sh") -> str:
    tail = README.split(marker, 1)[1]
    return re.search(rf"```{lang}\n(.*?)```", tail, re.S).group(1).strip()


@pytest.mark.parametrize("index", range(len(PYTHON_BLOCKS)))
def test_each_python_example_runs_on_its_own(index, monkeypatch, capsys):
    monkeypatch.chdir(ROOT)
    namespace = {"__name__": "__readme__"}            # nothing from another block
    exec(compile(PYTHON_BLOCKS[index], f"README.md block {index}", "exec"), namespace)
    out = capsys.readouterr().out
    if "report.table()" in PYTHON_BLOCKS[index]:
        assert "bracket" in out and namespace["changes"]
    if "Streamer" in PYTHON_BLOCKS[index]:
        assert namespace["result"].stopped == "done" and out.startswith("done")


def test_there_are_python_examples_for_the_api_and_for_streaming():
    assert len(PYTHON_BLOCKS) >= 2
    assert any("Streamer" in b for b in PYTHON_BLOCKS)


def test_the_motion_file_pattern_checks_clean_as_the_readme_says(tmp_path):
    pattern = re.search(r"### Motion files\n+```toml\n(.*?)```", README, re.S).group(1)
    robot = ROOT / "configs" / "robots" / "wx250s.toml"
    path = tmp_path / "pattern.toml"
    path.write_text(pattern.replace('"../robots/wx250s.toml"', f'"{robot}"'))
    gated = pass_gate(load_motion(path))
    assert gated.report.ok and gated.refusal is None, gated.report.table()
    # and it is the default that keeps it clean: the plain rule swings past the holds
    swing = tmp_path / "swing.toml"
    swing.write_text(path.read_text().replace('units = "deg"',
                                              'units = "deg"\nheld_joints = "swing"'))
    assert pass_gate(load_motion(swing)).report.count("bracket") > 0


def _venv() -> Path:
    """The venv the README's commands made (.venv), else the one running the tests."""
    venv = ROOT / ".venv"
    if not (venv / "bin" / "activate").exists():
        venv = Path(sys.prefix)
    assert (venv / "bin" / "activate").exists(), "tests must run inside a venv"
    return venv


def _expected_exit(line: str) -> int:
    found = re.search(r"exit (\d)", line.partition("#")[2])
    return int(found.group(1)) if found else 0


@pytest.mark.realtime
def test_the_tour_runs_in_a_fresh_shell_with_the_venv_activated():
    lines = _block_after("<!-- tour -->").splitlines()
    assert lines[0] == ". .venv/bin/activate"
    env = {k: v for k, v in os.environ.items() if k not in ("VIRTUAL_ENV", "PYTHONPATH")}
    env["PATH"] = "/usr/local/bin:/usr/bin:/bin"        # no trajgen until activated
    plain = subprocess.run(["bash", "-c", "command -v trajgen"], env=env, cwd=ROOT,
                           capture_output=True, text=True)
    assert plain.returncode != 0, "trajgen is on PATH without the venv"
    activate = f". {_venv()}/bin/activate"
    for line in lines[1:]:
        command = line.partition("#")[0].strip()
        proc = subprocess.run(["bash", "-c", f"{activate} && {command}"], env=env, cwd=ROOT,
                              capture_output=True, text=True, timeout=300)
        assert proc.returncode == _expected_exit(line), (line, proc.stdout[-2000:],
                                                         proc.stderr[-2000:])
        if "--version" in command:
            assert re.fullmatch(r"trajgen \d+\.\d+\.\d+\n", proc.stdout)


@pytest.mark.realtime
def test_the_emulator_example_runs_with_the_path_it_prints():
    serve, run = _block_after("<!-- emulator -->").splitlines()
    assert serve.partition("#")[0].rstrip().endswith("&") and "/dev/pts/N" in run
    env = {k: v for k, v in os.environ.items() if k not in ("VIRTUAL_ENV", "PYTHONPATH")}
    env["PATH"] = f"{_venv()}/bin:/usr/local/bin:/usr/bin:/bin"
    emulator = subprocess.Popen(["bash", "-c", "exec " + serve.partition("&")[0]], env=env,
                                cwd=ROOT, stdout=subprocess.PIPE, text=True)
    try:
        pty = emulator.stdout.readline().strip()
        assert pty.startswith("/dev/pts/"), pty
        proc = subprocess.run(["bash", "-c", run.replace("/dev/pts/N", pty)], env=env,
                              cwd=ROOT, capture_output=True, text=True, timeout=300)
        assert proc.returncode == 0, proc.stderr[-2000:]
        assert re.search(r"ticks \d+, late \d+, skipped \d+", proc.stdout), proc.stdout
    finally:
        emulator.terminate()
        assert emulator.wait(timeout=30) == 143      # SIGTERM ends the server: 128 + 15


def test_the_two_commands_are_there_and_ci_runs_the_test_one():
    main = _block_after("<!-- main-command -->")
    tests = _block_after("<!-- test-command -->")
    assert "trajgen run" in main and "pip install" in main
    assert "pytest" in tests and "pip install" in tests
    assert re.search(r"pytest -n (2|auto)\b", tests), tests     # pytest-xdist, two CPUs
    assert "test-command" in (ROOT / ".ci" / "run").read_text()
