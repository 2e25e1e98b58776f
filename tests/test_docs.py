"""The documentation site runs as written: `mkdocs build --strict` passes; every code
block of every page is run (or, needing hardware or hours, parsed) as tests/doc_blocks.py
says; the figures are the ones the documented commands draw; the CLI reference is what
the parsers say; the nav lists every page."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import tomllib
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from doc_blocks import (ROOT, Block, blocks, commands, is_install, on_the_wall_clock, parse_only,
                        run_sh, sandbox)

DOCS = ROOT / "docs"
PAGES = sorted(DOCS.rglob("*.md"))
#: blocks tests/test_docs_bridges.py runs (by their marker)
BRIDGE_MARKERS = {"ros2-example", "rerun-example", "lerobot-example"}
#: blocks run by the tests named (their own assertions are finer than an exit status)
ELSEWHERE = {"c": "tests/test_live_cli.py (compiled and run against a socket session)"}


def _all_blocks() -> list[Block]:
    return [b for page in PAGES for b in blocks(page)]


def _kind(block: Block) -> str:
    if block.page == DOCS / "cli.md":
        return "generated"               # docs/gen_cli.py --check (below)
    if block.lang == "sh":
        if block.marker in BRIDGE_MARKERS:
            return "bridges"
        if block.marker in ("hardware", "by-hand", "main-command", "test-command"):
            return "parse"
        if block.marker == "figures":
            return "figures"
        if block.marker == "tour":
            return "tour"                # tests/test_readme.py, in a fresh shell
        return "run"
    return block.lang


# A block with a command on the wall clock runs while no other test does
# (tests/conftest.py); the lockstep ones through an emulated bus run beside other tests,
# as tests/test_emulated.py's do (doc_blocks.on_the_wall_clock).
SH = [pytest.param(b, id=b.id, marks=[pytest.mark.realtime] if any(
          on_the_wall_clock(c) for c, _ in commands(b.text)) else [])
      for b in _all_blocks() if _kind(b) == "run"]
PARSED = [pytest.param(b, id=b.id) for b in _all_blocks() if _kind(b) == "parse"]


def test_every_block_is_of_a_kind_the_tests_run():
    known = {"run", "parse", "figures", "bridges", "python", "toml", "xml", "c", "text",
             "generated", "tour", "json"}
    for block in _all_blocks():
        assert _kind(block) in known, f"{block.id}: ```{block.lang} is run by no test"
        if _kind(block) == "text" and block.marker not in ("layout", "sample"):
            assert block.marker.startswith("output-of: "), block.id
        if block.lang == "c":
            assert block.page == DOCS / "live.md", block.id


def test_the_site_builds_strictly(tmp_path):
    done = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-q", "-d",
                           str(tmp_path / "site")], cwd=ROOT, capture_output=True, text=True,
                          timeout=600, env=dict(os.environ, NO_MKDOCS_2_WARNING="1"))
    assert done.returncode == 0, done.stderr[-4000:]
    api = (tmp_path / "site" / "api" / "index.html").read_text()
    # mkdocstrings rendered the docstrings, not just the names
    assert "doc-heading" in api and "Read, validate and plan a motion file" in api


def test_the_nav_lists_every_page():
    nav = (ROOT / "mkdocs.yml").read_text()
    listed = set(re.findall(r":\s*([\w/.-]+\.md)\s*$", nav, re.M))
    assert listed == {str(p.relative_to(DOCS)) for p in PAGES}


@pytest.mark.parametrize("block", SH)
def test_each_shell_block_runs_as_written(block, tmp_path):
    cwd = sandbox(tmp_path)
    (cwd / ".venv").symlink_to(sys.prefix)        # `. .venv/bin/activate` of the tour
    run_sh(block, cwd)
    assert not list(cwd.glob("*.pty")), "an emulator's link outlived it"


@pytest.mark.parametrize("block", PARSED)
def test_blocks_not_run_still_parse(block):
    parse_only(block)
    if block.marker == "hardware":                # with the note a reader sees
        before = block.page.read_text().splitlines()[max(0, block.line - 12):block.line]
        assert any('!!! note "Needs hardware"' in line for line in before) or \
            "Needs hardware" in block.page.read_text(), block.id


def test_the_two_commands_of_the_quick_start_are_the_readme_s():
    readme = {b.marker: b.text for b in blocks(ROOT / "README.md")}
    mine = {b.marker: b.text for b in blocks(DOCS / "quickstart.md")}
    for marker in ("main-command", "test-command"):
        assert mine[marker] == readme[marker]


@pytest.mark.parametrize("block", [pytest.param(b, id=b.id) for b in _all_blocks()
                                   if b.lang == "python"])
def test_each_python_block_runs_on_its_own(block, monkeypatch, capsys):
    monkeypatch.chdir(ROOT)
    exec(compile(block.text, block.id, "exec"), {"__name__": "__docs__"})


@pytest.mark.parametrize("block", [pytest.param(b, id=b.id) for b in _all_blocks()
                                   if b.lang == "toml"])
def test_each_toml_block_parses_and_each_motion_checks_clean(block, tmp_path):
    data = tomllib.loads(block.text)
    if "robot" not in data or "keyframes" not in data:
        return
    from trajgen.gate import pass_gate
    from trajgen.motion import load_motion

    robot = (ROOT / "configs" / "motions" / data["robot"]).resolve()
    path = tmp_path / "block.toml"
    path.write_text(block.text.replace(f'"{data["robot"]}"', f'"{robot}"'))
    gated = pass_gate(load_motion(path))
    assert gated.refusal is None and gated.report.ok, (block.id, gated.report.table())


@pytest.mark.parametrize("block", [pytest.param(b, id=b.id) for b in _all_blocks()
                                   if b.lang == "json"])
def test_each_json_block_parses(block):
    """A JSON object, or (a summary's excerpt) entries "KEY": VALUE, each one parsing."""
    try:
        json.loads(block.text)
        return
    except json.JSONDecodeError:
        pass
    entries = re.split(r'\n(?=")', block.text.strip())
    assert entries and all(json.loads("{" + e + "}") for e in entries), block.id


@pytest.mark.parametrize("block", [pytest.param(b, id=b.id) for b in _all_blocks()
                                   if b.lang == "xml"])
def test_each_xml_block_parses(block):
    assert ET.fromstring(block.text).tag == "mujoco"


def test_the_layout_names_modules_that_exist():
    (block,) = [b for b in _all_blocks() if b.marker == "layout"]
    names = set(re.findall(r"\b([a-z_]+\.py)\b", block.text))
    assert len(names) > 20
    have = {p.name for p in (ROOT / "trajgen").rglob("*.py")}
    assert names <= have, names - have


@pytest.mark.parametrize("block", [pytest.param(b, id=b.id) for b in _all_blocks()
                                   if _kind(b) == "text" and b.marker not in ("layout", "sample")])
def test_each_output_block_is_what_its_command_prints(block):
    command = block.marker.removeprefix("output-of: ")
    done = subprocess.run(["bash", "-c", command], cwd=ROOT, capture_output=True, text=True,
                          env=dict(os.environ, PATH=f"{Path(sys.executable).parent}:"
                                   f"{os.environ['PATH']}"), timeout=120)
    assert (done.stdout + done.stderr).strip() == block.text.strip()


def _figures() -> Block:
    (block,) = [b for b in _all_blocks() if b.marker == "figures"]
    return block


def test_the_figures_are_what_the_documented_commands_draw(tmp_path):
    import matplotlib.image as mpimg

    block = _figures()
    cwd = sandbox(tmp_path)
    run_sh(block, cwd)
    drawn = sorted(p.name for p in (cwd / "docs" / "img").iterdir())
    committed = sorted(p.name for p in (DOCS / "img").iterdir())
    assert drawn == committed            # every committed figure is drawn by the block
    for name in drawn:
        new, old = mpimg.imread(cwd / "docs" / "img" / name), mpimg.imread(DOCS / "img" / name)
        assert new.shape == old.shape, name
        # the same figure up to anti-aliasing: regenerate with the block when it moved
        assert float(np.abs(new - old).mean()) < 0.01, name


def test_every_figure_of_the_pages_is_committed_and_used():
    used = set()
    for page in PAGES + [ROOT / "README.md"]:
        for ref in re.findall(r"!\[[^\]]*\]\(([^)]+\.png)\)", page.read_text()):
            path = (page.parent / ref).resolve()
            assert path.is_file(), (page, ref)
            used.add(path)
    assert {p.resolve() for p in (DOCS / "img").iterdir()} <= used


def test_the_cli_reference_is_what_the_parsers_say():
    done = subprocess.run([sys.executable, str(DOCS / "gen_cli.py"), "--check"], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    page = (DOCS / "cli.md").read_text()
    for verb in ("check", "plot", "run", "live", "emulate", "teach", "scan", "bus-budget"):
        assert f"\n## trajgen {verb}\n" in page


def test_the_lecture_notes_are_cited_by_title_and_author():
    seed = next((ROOT.parent.parent / "shared" / "seed").glob("*.txt"), None) \
        if (ROOT.parent.parent / "shared" / "seed").is_dir() else None
    for page in (DOCS / "index.md", ROOT / "README.md"):
        text = page.read_text()
        assert "Daniel S. Buckstein" in text
        assert "Curves, Splines & Interpolation Algorithms" in text
    if seed is not None:                 # the notes themselves, where this machine has them
        notes = seed.read_text()
        assert "Daniel S. Buckstein" in notes and "Curves, Splines & Interpolation" in notes


def test_the_shell_commands_name_files_that_exist():
    # a path a documented command reads is in the repository (outputs go to out/)
    for block in _all_blocks():
        if block.lang != "sh" or block.marker in ("hardware",):
            continue
        for command, _ in commands(block.text):
            if is_install(command):
                continue
            for word in re.findall(r"(?:configs|docs/examples|tests/data)/[\w/.-]+", command):
                assert (ROOT / word).exists(), (block.id, word)
