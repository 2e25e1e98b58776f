"""The README runs as written: each Python example on its own, the motion-file example,
the tour's commands in a fresh shell with only the venv activated (the quick start's
tour too), and the two commands are what CI runs; it is short and links into the docs
(whose blocks tests/test_docs.py runs)."""

import os
import re
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

from doc_blocks import on_the_wall_clock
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


def test_there_is_a_python_example():
    assert len(PYTHON_BLOCKS) >= 1 and "import trajgen" in PYTHON_BLOCKS[0]


def test_the_motion_file_example_checks_clean(tmp_path):
    pattern = re.search(r"A motion file is a robot and keyframes:\n+```toml\n(.*?)```", README,
                        re.S).group(1)
    robot = ROOT / "configs" / "robots" / "wx250s.toml"
    path = tmp_path / "pattern.toml"
    path.write_text(pattern.replace('"../robots/wx250s.toml"', f'"{robot}"'))
    motion = load_motion(path)
    gated = pass_gate(motion)
    assert gated.report.ok and gated.refusal is None, gated.report.table()
    # "the others hold": the joints the second keyframe leaves out stay where they were
    held = [i for i, n in enumerate(motion.robot.joint_names) if n not in ("waist", "elbow")]
    np.testing.assert_array_equal(motion.positions[1, held], motion.positions[0, held])


def test_the_readme_is_short_and_links_into_the_docs():
    assert README.count("\n") <= 200
    links = re.findall(r"\]\((docs/[^)#]+)", README)
    assert len(set(links)) >= 15
    for link in links:
        assert (ROOT / link).is_file(), link
    nav = (ROOT / "mkdocs.yml").read_text()
    for link in {l for l in links if l.endswith(".md")}:
        assert link.removeprefix("docs/") in nav, link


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


TOUR_PAGES = ["README.md", "docs/quickstart.md"]


def _tour(page: str) -> list[str]:
    """The tour's lines on ``page`` (the first activates the venv)."""
    text = (ROOT / page).read_text().split("<!-- tour -->", 1)[1]
    lines = re.search(r"```sh\n(.*?)```", text, re.S).group(1).strip().splitlines()
    assert lines[0] == ". .venv/bin/activate"
    return lines


def _talks_to_a_bus(line: str) -> bool:
    return "emulate" in line.partition("#")[0]


def _run_line(activate: str, command: str, env: dict, cwd: Path,
              streamed=None) -> subprocess.CompletedProcess:
    """``command`` in a fresh shell after ``activate``; ``streamed()`` is called once the
    stream is over (the first of trajgen's announcements after "trajgen: streaming": the
    log, the video, the plot being written), else when the command ends."""
    proc = subprocess.Popen(["bash", "-c", f"{activate} && {command}"], env=env, cwd=cwd,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    out: list[str] = []
    reader = threading.Thread(target=lambda: out.extend(proc.stdout), daemon=True)
    reader.start()
    err, streaming = [], False
    timer = threading.Timer(300, proc.kill)
    timer.start()
    try:
        for line in proc.stderr:
            err.append(line)
            if streamed is not None and line.startswith("trajgen: "):
                if streaming:
                    streamed()
                    streamed = None
                streaming = streaming or line.startswith("trajgen: streaming")
        proc.wait()
        reader.join()
    finally:
        timer.cancel()
    if streamed is not None:
        streamed()
    return subprocess.CompletedProcess(proc.args, proc.returncode, "".join(out), "".join(err))


def _run_tour(lines: list[str], tmp_path: Path, streamed=None) -> None:
    """Each line in a fresh shell with only the venv activated, in a folder that sees the
    repository's configs/ and sim/ (tests/doc_blocks.py's sandbox: the tour's out/ is
    its own, not the repository's nor the other page's); exit codes as the comments say.
    ``streamed()`` is called once the last line on the wall clock has streamed."""
    from doc_blocks import sandbox

    env = {k: v for k, v in os.environ.items() if k not in ("VIRTUAL_ENV", "PYTHONPATH")}
    env["PATH"] = "/usr/local/bin:/usr/bin:/bin"        # no trajgen until activated
    cwd = sandbox(tmp_path)
    plain = subprocess.run(["bash", "-c", "command -v trajgen"], env=env, cwd=cwd,
                           capture_output=True, text=True)
    assert plain.returncode != 0, "trajgen is on PATH without the venv"
    activate = f". {_venv()}/bin/activate"
    last = max((i for i, line in enumerate(lines) if on_the_wall_clock(line)), default=None)
    for i, line in enumerate(lines):
        command = line.partition("#")[0].strip()
        proc = _run_line(activate, command, env, cwd, streamed if i == last else None)
        assert proc.returncode == _expected_exit(line), (line, proc.stdout[-2000:],
                                                         proc.stderr[-2000:])
        if "--version" in command:
            assert re.fullmatch(r"trajgen \d+\.\d+\.\d+\n", proc.stdout)


@pytest.mark.parametrize("page", TOUR_PAGES)
def test_the_tour_runs_in_a_fresh_shell_with_the_venv_activated(page, tmp_path):
    _run_tour([line for line in _tour(page)[1:]
               if not on_the_wall_clock(line) and not _talks_to_a_bus(line)], tmp_path)


@pytest.mark.parametrize("page", [
    pytest.param(p, marks=[pytest.mark.realtime] if any(map(on_the_wall_clock, _tour(p)))
                 else []) for p in TOUR_PAGES if any(
        on_the_wall_clock(line) or _talks_to_a_bus(line) for line in _tour(p))])
def test_the_tours_bus_and_wall_clock_lines_run_on_their_own(page, tmp_path, realtime_lock):
    # they use nothing the other lines write: run on their own, they pass on their own.
    # The lines on the wall clock first, alone (tests/conftest.py); once the last has
    # streamed, its video and plot and the lockstep lines through an emulated bus run
    # beside other tests.
    lines = _tour(page)[1:]
    _run_tour([line for line in lines if on_the_wall_clock(line)]
              + [line for line in lines if _talks_to_a_bus(line)
                 and not on_the_wall_clock(line)], tmp_path, streamed=realtime_lock.share)


def test_the_two_commands_are_there_and_ci_runs_the_test_one():
    main = _block_after("<!-- main-command -->")
    tests = _block_after("<!-- test-command -->")
    assert "trajgen run" in main and "pip install" in main
    assert "pytest" in tests and "pip install" in tests
    assert re.search(r"pytest -n (2|auto)\b", tests), tests     # pytest-xdist, two CPUs
    assert "test-command" in (ROOT / ".ci" / "run").read_text()
