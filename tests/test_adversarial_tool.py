"""Adversarial corpus for tool-space motion files (``space = "tool"``, trajgen.tool): each
case mutates ONE thing of a valid tool motion of the WidowX 250 (positions, orientations
and rpy, times, the tolerance, the tracking tolerance, the seed, the path kind, the
orientation blend) and runs ``check --json``, ``plot`` and ``run --json`` in the
adversarial sandbox
(tests/adversarial): bad input exits 2 with one line naming motion.toml and the key, no
traceback or Python warning, one JSON object, no backend opened, no file written; a
target out of reach (or absurdly far) is refused at exit 1 naming its keyframe, in
time, with nothing opened.  Rows marked ``any`` must only end cleanly."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "adversarial"))
from corpus import (DROP, assert_bad_input, assert_clean, describe, mutate,  # noqa: E402
                    robot_doc, to_toml)

BAD, ANY, FAR = "bad", "any", "far"
NAN, INF = float("nan"), float("inf")


def tool_doc() -> dict:
    """A short clean tool-space line of the WidowX 250's tool tip (deg for rpy)."""
    return {
        "robot": "robot.toml", "space": "tool", "kind": "catmull_rom", "units": "deg",
        "tolerance": {"position_mm": 1.0, "orientation_deg": 1.0},
        # above the 20-26 mm the arm sags without feed-forward (issue 20 item 1)
        "tracking": {"position_mm": 40.0, "orientation_deg": 15.0},
        "keyframes": [
            {"time": 0.0, "position": [0.32, -0.04, 0.20], "rpy": [0, 50, 0]},
            {"time": 1.0, "position": [0.32, 0.0, 0.22], "rpy": [0, 50, 0]},
            {"time": 2.0, "position": [0.32, 0.04, 0.20], "rpy": [0, 50, 0]},
        ],
    }


K1 = ("keyframes", 1)
# (id, path in the document, new value, what the error line names, expectation)
ROWS = [
    ("position-string", (*K1, "position"), "0.3, 0, 0.2", ["keyframes[1].position"], BAD),
    ("position-short", (*K1, "position"), [0.3, 0.0], ["keyframes[1].position"], BAD),
    ("position-long", (*K1, "position"), [0.3, 0.0, 0.2, 1.0], ["keyframes[1].position"], BAD),
    ("position-nan", (*K1, "position"), [0.3, NAN, 0.2], ["keyframes[1].position[1]"], BAD),
    ("position-inf", (*K1, "position"), [INF, 0.0, 0.2], ["keyframes[1].position[0]"], BAD),
    ("position-bool", (*K1, "position"), [True, 0.0, 0.2], ["keyframes[1].position[0]"], BAD),
    ("position-nested", (*K1, "position"), [[0.3], [0.0], [0.2]], ["keyframes[1].position"], BAD),
    ("position-missing", (*K1, "position"), DROP, ["keyframes[1].position"], BAD),
    ("position-1e308", (*K1, "position"), [1e308, 0.0, 0.2], ["keyframes[1].position[0]"],
     BAD),
    ("position-1e6", (*K1, "position"), [0.3, 1e6, 0.2], ["keyframes[1].position[1]"], BAD),
    ("position-1e4", (*K1, "position"), [1e4, 1e4, 1e4], ["keyframes[1]"], FAR),
    ("position-behind", (*K1, "position"), [-2.0, 0.0, 0.2], ["keyframes[1]"], FAR),
    ("position-huge-int", (*K1, "position"), [2 ** 70, 0, 0], ["keyframes[1].position[0]"],
     BAD),
    ("rpy-nan", (*K1, "rpy"), [0, NAN, 0], ["keyframes[1].rpy[1]"], BAD),
    ("rpy-inf", (*K1, "rpy"), [0, 0, -INF], ["keyframes[1].rpy[2]"], BAD),
    ("rpy-short", (*K1, "rpy"), [0, 50], ["keyframes[1].rpy"], BAD),
    ("rpy-string", (*K1, "rpy"), ["0", "50", "0"], ["keyframes[1].rpy[0]"], BAD),
    ("rpy-1e308", (*K1, "rpy"), [0, 1e308, 0], ["keyframes[1]"], ANY),
    ("rpy-720", (*K1, "rpy"), [720, 50, -720], [], ANY),
    ("rpy-and-orientation", (*K1, "orientation"), [1, 0, 0, 0], ["keyframes[1].rpy"], BAD),
    ("no-orientation", (*K1, "rpy"), DROP, ["keyframes[1].orientation"], BAD),
    ("unknown-keyframe-key", (*K1, "positions"), [0] * 6, ["keyframes[1].positions"], BAD),
    ("time-missing", (*K1, "time"), DROP, ["keyframes[1].time"], BAD),
    ("time-backwards", (*K1, "time"), 3.0, ["keyframes"], BAD),
    ("time-nan", (*K1, "time"), NAN, ["keyframes[1].time"], BAD),
    ("time-1e308", ("keyframes", 2, "time"), 1e308, [("keyframes", "duration")], BAD),
    ("keyframes-one", ("keyframes",), [{"time": 0.0, "position": [0.3, 0, 0.2],
                                        "rpy": [0, 50, 0]}], ["keyframes"], BAD),
    ("tolerance-zero", ("tolerance", "position_mm"), 0.0, ["tolerance.position_mm"], BAD),
    ("tolerance-negative", ("tolerance", "orientation_deg"), -1.0,
     ["tolerance.orientation_deg"], BAD),
    ("tolerance-nan", ("tolerance", "position_mm"), NAN, ["tolerance.position_mm"], BAD),
    ("tolerance-inf", ("tolerance", "position_mm"), INF, ["tolerance.position_mm"], BAD),
    ("tolerance-huge", ("tolerance", "position_mm"), 1e9, ["tolerance.position_mm"], BAD),
    ("tolerance-string", ("tolerance", "position_mm"), "1", ["tolerance.position_mm"], BAD),
    ("tolerance-unknown", ("tolerance", "position_m"), 1.0, ["tolerance.position_m"], BAD),
    ("tolerance-tiny", ("tolerance", "position_mm"), 1e-300, [], ANY),
    ("tracking-zero", ("tracking", "position_mm"), 0.0, ["tracking.position_mm"], BAD),
    ("tracking-negative", ("tracking", "orientation_deg"), -5.0,
     ["tracking.orientation_deg"], BAD),
    ("tracking-nan", ("tracking", "position_mm"), NAN, ["tracking.position_mm"], BAD),
    ("tracking-inf", ("tracking", "orientation_deg"), INF, ["tracking.orientation_deg"], BAD),
    ("tracking-huge", ("tracking", "position_mm"), 1e9, ["tracking.position_mm"], BAD),
    ("tracking-string", ("tracking", "position_mm"), "10", ["tracking.position_mm"], BAD),
    ("tracking-unknown", ("tracking", "position_m"), 10.0, ["tracking.position_m"], BAD),
    ("tracking-not-a-table", ("tracking",), 10.0, ["tracking"], BAD),
    ("tracking-tiny", ("tracking", "position_mm"), 1e-300, [], ANY),
    ("seed-short", ("seed",), [0, 0], ["seed"], BAD),
    ("seed-nan", ("seed",), [0, NAN, 0, 0, 0, 0], ["seed[1]"], BAD),
    ("seed-string", ("seed",), "home", ["seed"], BAD),
    ("seed-outside", ("seed",), [0, 0, 170, 0, 0, 0], ["seed[2]"], BAD),
    ("seed-1e308", ("seed",), [1e308, 0, 0, 0, 0, 0], ["seed[0]"], BAD),
    ("kind-unknown", ("kind",), "spline", ["kind"], BAD),
    ("kind-hermite", ("kind",), "hermite", ["kind"], BAD),
    ("blend-unknown", ("orientation_blend",), "squad", ["orientation_blend"], BAD),
    ("space-unknown", ("space",), "cartesian", ["space"], BAD),
    ("units-unknown", ("units",), "grad", ["units"], BAD),
    ("joint-key", ("playback",), "loop", ["playback"], BAD),
]
#: the Bezier form: times on the ends only, the orientation its own
BEZIER_ROWS = [
    ("bezier-middle-time", (*K1, "time"), 1.0, ["keyframes[1].time"], BAD),
    ("bezier-end-no-time", ("keyframes", 2, "time"), DROP, ["keyframes[2].time"], BAD),
    ("bezier-blend", ("orientation_blend",), "c1", ["orientation_blend"], BAD),
    ("bezier-far-control", (*K1, "position"), [5.0, 0.0, 0.2], ["keyframes"], FAR),
]

#: a refusal at the door takes milliseconds; IK of a 2 s path on a loaded machine ~1 s
BAD_TIMEOUT, ANY_TIMEOUT = 5.0, 30.0


def _case(tmp_path: Path, doc: dict) -> tuple[Path, Path]:
    (tmp_path / "robot.toml").write_text(to_toml(robot_doc()))
    (tmp_path / "motion.toml").write_text(to_toml(doc))
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    return tmp_path / "motion.toml", cwd


def _argv(verb: str, motion: Path, cwd: Path) -> list:
    return {"check-json": ["check", motion, "--json"],
            "plot": ["plot", motion, "-o", cwd / "plot.png"],
            "run-json": ["run", motion, "--json", "--quiet"]}[verb]


def _judge(sandbox, argv, cwd, needles, expect):
    answer = sandbox.cli(argv, cwd, timeout=BAD_TIMEOUT if expect == BAD else ANY_TIMEOUT)
    made = [p for p in cwd.rglob("*") if p.is_file()]
    if expect == BAD:
        assert_bad_input(argv, answer, ["motion.toml", *needles], files_written=made)
    elif expect == FAR:
        # out of reach: a refusal of the motion (exit 1), naming the keyframe, one line
        why = describe(argv, answer)
        assert_clean(argv, answer)
        assert answer["rc"] == 1, "an unreachable target did not exit 1" + why
        assert not answer["opened"] and not made, "something ran" + why
        errors = [ln for ln in answer["stderr"].splitlines() if "error" in ln]
        assert len(errors) == 1 and "unreachable tool pose" in errors[0], why
        for needle in needles:
            assert needle in errors[0], f"the error does not name {needle!r}" + why
    else:
        assert_clean(argv, answer)


#: rows also run through plot and run (every row goes through check --json): the
#: reading of a tool motion is one function for every verb, so a sample of each kind
#: of key keeps the corpus fast
EVERY_VERB = {"position-nan", "position-1e308", "position-1e4", "rpy-inf", "no-orientation",
              "time-backwards", "tolerance-huge", "tracking-huge", "tracking-tiny",
              "seed-outside", "kind-hermite",
              "bezier-middle-time", "bezier-far-control"}


def _params(rows):
    return [pytest.param(row, verb, id=f"{row[0]}-{verb}") for row in rows
            for verb in (("check-json", "plot", "run-json") if row[0] in EVERY_VERB
                         else ("check-json",))]


@pytest.mark.parametrize("row, verb", _params(ROWS))
def test_tool_motion_mutation(sandbox, tmp_path, row, verb):
    name, path, value, needles, expect = row
    motion, cwd = _case(tmp_path, mutate(tool_doc(), path, value))
    _judge(sandbox, _argv(verb, motion, cwd), cwd, needles, expect)


@pytest.mark.parametrize("row, verb", _params(BEZIER_ROWS))
def test_bezier_tool_motion_mutation(sandbox, tmp_path, row, verb):
    name, path, value, needles, expect = row
    doc = mutate(tool_doc(), ("kind",), "bezier")
    del doc["keyframes"][1]["time"]
    motion, cwd = _case(tmp_path, mutate(doc, path, value))
    _judge(sandbox, _argv(verb, motion, cwd), cwd, needles, expect)


def test_the_valid_tool_motion_runs(sandbox, tmp_path):
    """The corpus's base document is clean: check exits 0 and run streams it (exit 0).
    The run without its figures (the tool motion's plots are test_tool_space's; here they
    were most of the case's time, past its 30 s limit on a loaded machine)."""
    motion, cwd = _case(tmp_path, tool_doc())
    for verb in ("check-json", "run-json"):
        argv = _argv(verb, motion, cwd) + (["--no-plot"] if verb == "run-json" else [])
        answer = sandbox.cli(argv, cwd, timeout=ANY_TIMEOUT)
        assert_clean(argv, answer)
        assert answer["rc"] == 0, describe(argv, answer)
