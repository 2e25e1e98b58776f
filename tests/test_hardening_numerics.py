"""Issue 19, slice "numerics": the hostile corpus of the curves and the planners, through
the command line, in the fork sandbox (tests/adversarial/sandbox.py) that spies on every
backend's open.

Loops whose closing keyframe is off at a scale of its own, loops closed to rounding, C2
knots a microsecond apart, keyframes far from zero, untimed waypoints at extreme speeds
and holds, and acceleration-jump bounds that --retime can meet or cannot: each ends as
the rules say (exit 2 with one line naming file and key for bad input; otherwise 0 or 1
with one JSON object under --json, no traceback, no Python warning), and a refused run
opens no backend.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "adversarial"))
from corpus import (assert_bad_input, assert_clean, describe, motion_doc,  # noqa: E402
                    robot_doc, to_toml, untimed_doc)

#: seconds a case may take (a refusal takes milliseconds; a run plays a few seconds)
TIMEOUT = 30.0


def _keyframes(times, first_joint, units_rest=0.0):
    return [{"time": t, "positions": [q, units_rest, 0, 0, 0, 0]}
            for t, q in zip(times, first_joint)]


def _doc(kind="catmull_rom", ends="clamped", units="rad", times=(0.0, 1.0, 2.0),
         first=(0.0, 0.1, 0.0)):
    doc = dict(motion_doc(), kind=kind, ends=ends, units=units)
    doc["keyframes"] = _keyframes(times, first)
    return doc


def _robot(**per_joint):
    doc = robot_doc()
    for joint in doc["joints"]:
        joint.update(per_joint)
    return doc


def _case(tmp: Path, motion: dict, robot: dict | None = None) -> tuple[Path, Path]:
    (tmp / "robot.toml").write_text(to_toml(robot if robot is not None else robot_doc()))
    path = tmp / "motion.toml"
    path.write_text(to_toml(motion))
    cwd = tmp / "cwd"
    cwd.mkdir()
    return path, cwd


# (id, motion document, robot document or None, needles of the error line)
BAD_MOTIONS = [
    # a 3e-12 gap at a 1e-12 scale was taken for rounding and the loop jumped at the wrap
    ("loop-gap-at-its-own-scale-c2", _doc("c2", "loop", times=(0, 1, 2, 3),
                                          first=(0.0, 1e-12, -1e-12, 3e-12)), None,
     ["motion.toml", "positions"]),
    ("loop-gap-at-its-own-scale-cr", _doc("catmull_rom", "loop", times=(0, 1, 2, 3),
                                          first=(0.0, 1e-12, -1e-12, 3e-12)), None,
     ["motion.toml", "positions"]),
    # 2e-9 in a motion of 0.15 rad near 3 rad passed as 1e-9 of |p|
    ("loop-gap-far-from-zero", _doc("c2", "loop", times=(0, 1, 2, 3),
                                    first=(3.0, 3.1, 2.95, 3.0 + 2e-9)), None,
     ["motion.toml", "positions"]),
]
ANY_MOTIONS = [
    ("loop-closed-to-rounding", _doc("c2", "loop", times=(0, 1, 2, 3),
                                     first=(0.1 + 0.2, 0.5, 0.1, 0.3)), None),
    ("c2-knots-a-microsecond-apart", _doc("c2", times=(0.0, 2e-6, 1.0, 1.000002, 2.0),
                                          first=(0.0, 1e-7, 0.05, 0.0500001, 0.0)), None),
    ("c2-natural-far-from-zero", _doc("c2", "natural", times=(0, 0.5, 1.5, 2.0),
                                      first=(3.0, 3.01, 2.99, 3.0)), None),
    ("untimed-speed-1e-4", dict(untimed_doc(), speed=1e-4), None),
    ("untimed-tiny-hold", dict(untimed_doc(), hold=1e-9, keyframes=[
        {"positions": [0, 0, 0, 0, 0, 0]}, {"positions": [0, 0, 0, 0, 0, 0]},
        {"positions": [5, 0, 0, 0, 0, 0]}]), None),
]


@pytest.mark.parametrize("verb", ["check", "plot", "run"])
@pytest.mark.parametrize("row", BAD_MOTIONS, ids=[r[0] for r in BAD_MOTIONS])
def test_a_bad_loop_is_bad_input_on_every_verb(sandbox, tmp_path, row, verb):
    name, motion, robot, needles = row
    path, cwd = _case(tmp_path, motion, robot)
    argv = {"check": ["check", path, "--json"], "plot": ["plot", path, "-o", cwd / "p.png"],
            "run": ["run", path, "--json", "--quiet"]}[verb]
    answer = sandbox.cli(argv, cwd, timeout=TIMEOUT)
    assert_bad_input(argv, answer, needles, files_written=list(cwd.rglob("*")))


@pytest.mark.parametrize("row", ANY_MOTIONS, ids=[r[0] for r in ANY_MOTIONS])
def test_hard_numbers_end_cleanly(sandbox, tmp_path, row):
    name, motion, robot = row
    path, cwd = _case(tmp_path, motion, robot)
    argv = ["check", path, "--json"]
    answer = sandbox.cli(argv, cwd, timeout=TIMEOUT)
    assert_clean(argv, answer)
    assert answer["rc"] in (0, 1), describe(argv, answer)      # a motion, not bad input


#: out and back: it leaves and arrives at rest with 4.8 rad/s^2 (inside the limits),
#: a jump from and to rest, and nowhere overshoots
JUMPY = _doc("catmull_rom", times=(0.0, 0.5, 1.0), first=(0.0, 0.2, 0.0))


def test_retime_meets_an_acceleration_jump_bound(sandbox, tmp_path):
    path, cwd = _case(tmp_path, JUMPY, _robot(max_acceleration_jump=2.0))
    answer = sandbox.cli(["check", path, "--json"], cwd, timeout=TIMEOUT)
    assert answer["rc"] == 1 and "--retime makes it pass" in json.loads(
        answer["stdout"])["refusal"], describe(["check"], answer)
    argv = ["run", path, "--retime", "--json", "--quiet"]
    answer = sandbox.cli(argv, cwd, timeout=TIMEOUT)
    assert_clean(argv, answer)
    assert answer["rc"] == 0 and json.loads(answer["stdout"])["stopped"] == "done", \
        describe(argv, answer)


@pytest.mark.parametrize("extra", [[], ["--retime"], ["--retime", "--repair"]])
def test_a_jump_bound_no_stretch_meets_is_refused_and_touches_nothing(sandbox, tmp_path,
                                                                      extra):
    # max_acceleration_jump = 0 asks a jumping curve for an endless stretch: the advice
    # search (and --retime itself) exited 2, "motion too long", as if the file were bad.
    path, cwd = _case(tmp_path, JUMPY, _robot(max_acceleration_jump=0.0))
    for argv in (["check", path, "--json", *extra], ["run", path, "--json", *extra]):
        answer = sandbox.cli(argv, cwd, timeout=TIMEOUT)
        assert_clean(argv, answer)
        assert answer["rc"] == 1, describe(argv, answer)
        assert not answer["opened"], "a refused run opened a backend" + describe(argv, answer)
        out = json.loads(answer["stdout"])
        refusal = out.get("refusal") or out.get("fault") or answer["stderr"]
        assert "no flag makes it pass" in refusal, describe(argv, answer)
    assert not [p for p in cwd.rglob("*") if p.is_file()]
