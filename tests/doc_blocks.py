"""The code blocks of the README and the docs pages, and how the tests run them.

A block is a fenced block (```LANG ... ```), with the HTML comment marker on the line
before it (blank lines and a ``!!! note`` admonition between them allowed).  What each
kind of block is held to (tests/test_docs.py, tests/test_readme.py):

- ``sh``: run as one bash script in a sandbox folder (``configs/``, ``sim/``, ``tests/``,
  ``docs/examples`` of the repository; ``out/`` empty) with the venv on PATH; each
  logical command's exit status is the one its comment says (``# ... exit N``), 0 when it
  says none.  A line that ends with ``\\``, ``|`` or ``&&`` goes on on the next; one
  whose comment says ``serves until Ctrl-C`` is started, given SIGINT once it has printed
  something, and ends with the status its comment says.
  Marker ``hardware`` (a visible "Needs hardware" note beside it): each ``trajgen``
  command is parsed by trajgen's own argparse parser and the rest by ``bash -n``, not
  run.  Marker ``by-hand``: the same, and every ``benchmarks/*.py`` it names exists and
  compiles.  Lines starting ``python3 -m venv`` or ``pip install`` are the install,
  which CI runs (``.ci/run``): parsed, not run.
- ``python``: executed on its own, in the repository folder.
- ``toml``: parsed; one with ``robot`` and ``[[keyframes]]`` is loaded as a motion file
  in ``configs/motions/`` and passes the gate clean.
- ``xml``: parsed.  ``c``: compiled and run by tests/test_live_cli.py.
- ``text``: marker ``output-of: COMMAND``: what COMMAND prints, exactly.
  Marker ``sample``: an illustration (a formula, a line a fault or a run prints
  with values of its own), shown, not run.  Marker ``layout``: the module layout of
  how-it-works.md, whose file names must exist.
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FENCE = re.compile(r"^```(\w*)\n(.*?)^```", re.S | re.M)
MARKER = re.compile(r"<!--\s*(.*?)\s*-->")


@dataclass
class Block:
    page: Path
    line: int            # 1-based line of the opening fence
    lang: str
    text: str
    marker: str          # the comment before it ("" when none)

    @property
    def id(self) -> str:
        return f"{self.page.relative_to(ROOT)}:{self.line}"


def blocks(page: Path) -> list[Block]:
    text = page.read_text()
    out = []
    for m in FENCE.finditer(text):
        before = text[:m.start()]
        line = before.count("\n") + 1
        # the marker: the last comment among the lines before the fence, up to a
        # paragraph of prose
        tail = before.rstrip("\n").rsplit("\n\n\n", 1)[-1].split("\n")
        marker = ""
        for prev in reversed(tail[-8:]):
            found = MARKER.fullmatch(prev.strip())
            if found:
                marker = found.group(1)
                break
            if prev.strip() and not prev.startswith(("!!!", "    ")):
                break
        out.append(Block(page, line, m.group(1), m.group(2), marker))
    return out


def commands(text: str) -> list[tuple[str, int]]:
    """The block's logical commands and the exit status each says it ends with."""
    out, current = [], ""
    for raw in text.splitlines():
        if not raw.strip() or (raw.lstrip().startswith("#") and not current):
            continue
        current = f"{current}\n{raw}" if current else raw
        code = raw.split(" #", 1)[0].rstrip()
        if code.endswith(("\\", "|", "&&")):
            continue
        comment = "".join(part.split(" #", 1)[1] for part in current.splitlines()
                          if " #" in part)
        found = re.search(r"exit (\d+)", comment)
        out.append((current, int(found.group(1)) if found else 0))
        current = ""
    assert not current, f"a command left open at the end: {current}"
    return out


def is_install(command: str) -> bool:
    return command.lstrip().startswith(("python3 -m venv", "pip install"))


def on_the_wall_clock(command: str) -> bool:
    """Whether a documented command streams on the wall clock: ``--clock realtime``, or a
    Dynamixel bus (``--emulate``, ``--backend dynamixel``, ``emulate``) with no
    ``--clock lockstep`` (realtime is that backend's default).  Its test runs while no
    other test does (tests/conftest.py); a lockstep command through an emulated bus does
    not need that (the emulator steps with the goal writes; the SDK's 34 ms timeouts and
    the emulated Bus Watchdog of 1 s are far beyond a busy CPU's pauses)."""
    code = command.split(" #", 1)[0]
    if "--clock realtime" in code:
        return True
    bus = "emulate" in code or "--backend dynamixel" in code
    return bus and "--clock lockstep" not in code


def sandbox(tmp_path: Path) -> Path:
    """A folder seeing the repository's configs/, sim/, tests/ and docs/examples; out/
    and docs/img start empty."""
    for name in ("configs", "sim", "tests"):
        (tmp_path / name).symlink_to(ROOT / name)
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "examples").symlink_to(ROOT / "docs" / "examples")
    (tmp_path / "docs" / "img").mkdir()
    return tmp_path


def environment() -> dict:
    bin_dir = Path(sys.executable).parent
    env = {k: v for k, v in os.environ.items() if k not in ("VIRTUAL_ENV", "DISPLAY")}
    env.update(PATH=f"{bin_dir}:/usr/local/bin:/usr/bin:/bin", MPLBACKEND="Agg",
               PYTHONPATH=str(ROOT))
    return env


def run_sh(block: Block, cwd: Path, timeout: float = 600) -> None:
    """Run the block as one script; assert each command's exit status and no traceback."""
    listed = commands(block.text)
    # job control: `kill %1` works, and a background job keeps SIGINT (bash gives an
    # asynchronous command SIGINT ignored without it, which trajgen respects)
    script = ["set -m", "exec 3>.rc"]
    for i, (command, _) in enumerate(listed):
        if is_install(command):
            continue
        if "serves until Ctrl-C" in command:     # a server: stopped as a user would
            line = command.split(" #", 1)[0]
            script += [f"{line} > .serve{i} 2>&1 & pid=$!",
                       f"until [ -s .serve{i} ] || ! kill -0 $pid 2>/dev/null; do sleep 0.1; done",
                       "sleep 0.5; kill -INT $pid; wait $pid", f'echo "{i} $?" >&3']
            continue
        script += [command, f'echo "{i} $?" >&3']
    script.append("wait")
    done = subprocess.run(["bash", "-c", "\n".join(script)], cwd=cwd, env=environment(),
                          capture_output=True, text=True, timeout=timeout)
    rc = dict(line.split() for line in (cwd / ".rc").read_text().splitlines())
    for i, (command, want) in enumerate(listed):
        if is_install(command):
            continue
        got = int(rc.get(str(i), -1))
        assert got == want, (f"{block.id}: {command}\nexit {got}, the page says {want}\n"
                             f"{done.stdout[-3000:]}\n{done.stderr[-3000:]}")
    assert "Traceback" not in done.stderr, f"{block.id}\n{done.stderr[-3000:]}"


def parse_only(block: Block) -> None:
    """A block not run (hardware, by hand, the install): its trajgen commands parse with
    trajgen's parser, the rest with bash -n; the benchmarks it names exist and compile."""
    from trajgen.cli import build_parser

    for command, _ in commands(block.text):
        syntax = subprocess.run(["bash", "-n"], input=command, capture_output=True, text=True)
        assert syntax.returncode == 0, (block.id, command, syntax.stderr)
        words = shlex.split(command.split(" #", 1)[0], comments=True)
        if words and words[0] == "trajgen":
            build_parser().parse_args(words[1:])
        for word in words:
            if word.startswith("benchmarks/") and word.endswith(".py"):
                path = ROOT / word
                assert path.is_file(), (block.id, word)
                compile(path.read_text(), str(path), "exec")
