"""Write docs/cli.md, the command-line reference, from trajgen's argparse parsers.

    python docs/gen_cli.py          # rewrite docs/cli.md
    python docs/gen_cli.py --check  # exit 1 when docs/cli.md is not what the parsers say

tests/test_docs.py runs the check, so a flag added without regenerating the page fails
the tests.  Help is wrapped at a fixed width (COLUMNS=100) so the page does not depend
on the terminal it was made in.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

PAGE = Path(__file__).resolve().parent / "cli.md"
WIDTH = "100"


def _subcommands(parser: argparse.ArgumentParser):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return action.choices
    return {}


def _section(parser: argparse.ArgumentParser, level: int) -> list[str]:
    out = [f"{'#' * level} {parser.prog}", "", "```text", parser.format_help().rstrip(),
           "```", ""]
    for child in _subcommands(parser).values():
        out += _section(child, level + 1)
    return out


def render() -> str:
    """The page's text: `trajgen --help`, then each verb's --help (and its verbs'), then
    each built-in backend's options."""
    os.environ["COLUMNS"] = WIDTH
    root = Path(__file__).resolve().parents[1]
    if str(root) not in sys.path:
        sys.path.insert(0, str(root))
    from trajgen.cli import build_parser

    parser = build_parser()
    lines = ["# Command line", "",
             "Every command's `--help`, generated from its parser by `python "
             "docs/gen_cli.py` (a test fails when this page is stale: run it after "
             "changing a flag). How the flags are named, and where they differ, is on "
             "[The CLI grammar](cli-grammar.md).", "",
             "```text", parser.format_help().rstrip(), "```", ""]
    for child in _subcommands(parser).values():
        lines += _section(child, 2)
    lines += _backend_options()
    return "\n".join(lines).rstrip() + "\n"


def _cell(text: str) -> str:
    text = text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
    return text.replace("|", "\\|") or "-"


def _backend_options() -> list[str]:
    """A table per built-in backend of its ``--option`` keys, from the backend's own
    ``options`` (what ``trajgen run --backend NAME --option help`` prints)."""
    from trajgen.backends import get_backend
    from trajgen.backends.base import option_rows

    out = ["## Backend options", "",
           "`--option KEY=VALUE` of `run`, `live` and `teach`, repeatable; `trajgen run "
           "--backend NAME --option help` prints the same list.", ""]
    for name in ("mujoco", "dynamixel"):
        out += [f"### {name}", "", "| key=value | meaning | unit | default |",
                "|---|---|---|---|"]
        for key, spec in option_rows(get_backend(name).options):
            out.append(f"| `{key}={spec.value}` | {_cell(spec.meaning)} | "
                       f"{_cell(spec.unit)} | {_cell(spec.default)} |")
        out.append("")
    return out


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    text = render()
    if argv == ["--check"]:
        if PAGE.exists() and PAGE.read_text() == text:
            return 0
        print(f"{PAGE} is stale: run python docs/gen_cli.py", file=sys.stderr)
        return 1
    PAGE.write_text(text)
    print(f"wrote {PAGE}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
