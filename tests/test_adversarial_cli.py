"""Adversarial corpus, hand-written: a table of bad command lines, motion files and robot
configs for every command (check, plot, run on MuJoCo in lockstep, emulate, scan,
bus-budget), each mutating ONE thing of a valid input, and the rules of issue 9 each must
keep (see tests/adversarial/corpus.py): exactly exit 2, one ``trajgen: error:`` line that
names the file and the key or option, no traceback or Python warning, one JSON object
under --json, no backend opened, no file written.  Rows marked ``any`` are inputs that
may be accepted (or refused as a violation): they must still end cleanly.

Every case runs in a fork of one prepared process (tests/adversarial/sandbox.py): in
process speed, with a memory and a time limit, so a case that would allocate 15 GiB or
never end fails as itself instead of taking the suite down.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "adversarial"))
from corpus import (DROP, MJCF_FILE, ROOT, assert_bad_input, assert_clean,  # noqa: E402
                    motion_doc, mutate, robot_doc, to_toml, untimed_doc)

BAD, ANY = "bad", "any"
LONG = "n" * 300                      # a file name longer than NAME_MAX (255)


# ---------------------------------------------------------------------------- motion files
# (id, path in the motion document, new value, what the error line names, expectation);
# the file name (motion.toml) is always among the needles.
TIME1 = ("keyframes", 1, "time")
POS1 = ("keyframes", 1, "positions")
MOTION_ROWS = [
    ("kind-int", ("kind",), 3, ["kind"], BAD),
    ("kind-empty", ("kind",), "", ["kind"], BAD),
    ("kind-unknown", ("kind",), "spline", ["kind"], BAD),
    ("kind-unicode", ("kind",), "caté\u202emull", ["kind"], BAD),
    ("ends-int", ("ends",), 1, ["ends"], BAD),
    ("ends-unknown", ("ends",), "open", ["ends"], BAD),
    ("tension-string", ("tension",), "x", ["tension"], BAD),
    ("tension-2", ("tension",), 2.0, ["tension"], BAD),
    ("tension-nan", ("tension",), float("nan"), ["tension"], BAD),
    ("tension-inf", ("tension",), float("inf"), ["tension"], BAD),
    ("tension-1e308", ("tension",), 1e308, ["tension"], BAD),
    ("held-bool", ("held_joints",), True, ["held_joints"], BAD),
    ("held-unknown", ("held_joints",), "freeze", ["held_joints"], BAD),
    ("units-unknown", ("units",), "grad", ["units"], BAD),
    ("units-int", ("units",), 0, ["units"], BAD),
    ("playback-unknown", ("playback",), "reverse", ["playback"], BAD),
    ("playback-int", ("playback",), 1, ["playback"], BAD),
    ("cycles-once", ("cycles",), 3, ["cycles"], BAD),
    ("speed-timed", ("speed",), 0.5, ["speed"], BAD),
    ("robot-int", ("robot",), 1, ["robot"], BAD),
    ("robot-missing", ("robot",), "missing.toml", ["robot"], BAD),
    ("robot-empty", ("robot",), "", ["robot"], BAD),
    ("robot-dir", ("robot",), ".", ["robot"], BAD),
    ("robot-too-long", ("robot",), LONG + ".toml", [("robot", LONG[:40])], BAD),
    ("robot-nul", ("robot",), "robot\x00.toml", ["robot"], BAD),
    ("description-int", ("description",), 5, ["description"], BAD),
    ("unknown-key", ("foo",), 1, ["foo"], BAD),
    ("unknown-unicode-key", ("kéy\u00a0",), 1, ["unknown"], BAD),
    ("keyframes-empty", ("keyframes",), [], ["keyframes"], BAD),
    ("keyframes-int", ("keyframes",), 3, ["keyframes"], BAD),
    ("keyframes-missing", ("keyframes",), DROP, ["keyframes"], BAD),
    ("keyframes-strings", ("keyframes",), ["a", "b"], ["keyframes"], BAD),
    ("time-string", TIME1, "0.5", ["keyframes[1].time"], BAD),
    ("time-bool", TIME1, True, ["keyframes[1].time"], BAD),
    ("time-nan", TIME1, float("nan"), ["keyframes[1].time"], BAD),
    ("time-inf", TIME1, float("inf"), ["keyframes[1].time"], BAD),
    ("time-negative", TIME1, -1.0, ["keyframes[1].time"], BAD),
    ("time-equal", TIME1, 0.0, ["keyframes[1].time"], BAD),
    ("time-missing", TIME1, DROP, ["keyframes[1].time"], BAD),
    ("time-array", TIME1, [0.5], ["keyframes[1].time"], BAD),
    ("time-huge-int", TIME1, 2 ** 70, ["keyframes"], BAD),
    ("last-time-1e308", ("keyframes", 2, "time"), 1e308, [("time", "duration", "keyframes")], BAD),
    ("last-time-1e7", ("keyframes", 2, "time"), 1e7, [("time", "duration", "keyframes")], BAD),
    ("last-time-1e-300", ("keyframes", 1, "time"), 1e-300, ["keyframes"], BAD),
    ("positions-short", POS1, [1, 2], ["keyframes[1].positions"], BAD),
    ("positions-long", POS1, [0] * 7, ["keyframes[1].positions"], BAD),
    ("positions-strings", POS1, ["a"] * 6, ["keyframes[1].positions"], BAD),
    ("positions-nan", POS1, [float("nan")] + [0] * 5, ["keyframes[1].positions"], BAD),
    ("positions-inf", POS1, [0, float("-inf"), 0, 0, 0, 0], ["keyframes[1].positions"], BAD),
    ("positions-nested", POS1, [[1]] * 6, ["keyframes[1].positions"], BAD),
    ("positions-bool", POS1, [True] * 6, ["keyframes[1].positions"], BAD),
    ("positions-int", POS1, 5, ["keyframes[1].positions"], BAD),
    ("positions-missing", POS1, DROP, ["keyframes[1].positions"], BAD),
    ("positions-unknown-joint", POS1, {"wrist": 1.0}, ["keyframes[1].positions"], BAD),
    ("positions-joint-string", POS1, {"waist": "1"}, ["keyframes[1].positions.waist"], BAD),
    ("positions-joint-unicode", POS1, {"wäist\u200b": 1.0}, ["keyframes[1].positions"], BAD),
    ("positions-first-partial", ("keyframes", 0, "positions"), {"waist": 0}, ["keyframes[0].positions"], BAD),
    ("positions-1e308", POS1, [1e308] * 6, [], ANY),
    ("positions-huge-int", POS1, [2 ** 70] * 6, [], ANY),
    ("positions-1e-308", POS1, [1e-308] * 6, [], ANY),
    ("velocities-catmull", ("keyframes", 1, "velocities"), [0] * 6, ["velocities"], BAD),
    ("keyframe-unknown-key", ("keyframes", 1, "speed"), 1, ["keyframes[1].speed"], BAD),
    ("kind-hermite-no-velocities", ("kind",), "hermite", ["velocities"], BAD),
]
PINGPONG_ROWS = [
    # (id, playback, cycles, needles, expectation)
    ("pingpong-1e9", "pingpong", 1_000_000_000, ["cycles"], BAD),
    ("loop-1e9", "loop", 1_000_000_000, ["cycles"], BAD),
    ("pingpong-huge-int", "pingpong", 2 ** 70, ["cycles"], BAD),
    ("pingpong-zero", "pingpong", 0, ["cycles"], BAD),
    ("pingpong-negative", "pingpong", -1, ["cycles"], BAD),
    ("pingpong-float", "pingpong", 2.7, ["cycles"], BAD),
    ("pingpong-string", "pingpong", "3", ["cycles"], BAD),
    ("pingpong-1e6", "pingpong", 1_000_000, ["cycles"], BAD),
    ("pingpong-3", "pingpong", 3, [], ANY),
]
UNTIMED_ROWS = [
    ("speed-zero", ("speed",), 0.0, ["speed"], BAD),
    ("speed-negative", ("speed",), -0.5, ["speed"], BAD),
    ("speed-2", ("speed",), 2.0, ["speed"], BAD),
    ("speed-nan", ("speed",), float("nan"), ["speed"], BAD),
    ("speed-string", ("speed",), "fast", ["speed"], BAD),
    ("speed-1e-300", ("speed",), 1e-300, ["speed"], BAD),
    ("hold-zero", ("hold",), 0.0, ["hold"], BAD),
    ("hold-1e308", ("hold",), 1e308, ["hold"], BAD),
    ("hold-string", ("hold",), "long", ["hold"], BAD),
    ("untimed-kind-linear", ("kind",), "linear", ["keyframes"], ANY),
    ("untimed-tension", ("tension",), 0.5, [("tension", "keyframes")], BAD),
]
# raw texts that are not a motion document at all
RAW_MOTIONS = [
    ("empty", b"", ["motion.toml"]),
    ("invalid-toml", b"kind = \n", ["motion.toml"]),
    ("unclosed-array", b"robot = 'robot.toml'\n[[keyframes]]\npositions = [1, 2", ["motion.toml"]),
    ("duplicate-key", b"robot = 'robot.toml'\nkind = 'linear'\nkind = 'hermite'\n", ["motion.toml"]),
    ("duplicate-table", b"[a]\nx = 1\n[a]\nx = 2\n", ["motion.toml"]),
    ("not-utf8", b"robot = 'robot.toml'\ndescription = '\xff\xfe\xfa'\n", ["motion.toml"]),
    ("binary", bytes(range(256)) * 8, ["motion.toml"]),
    ("nul-bytes", b"\x00" * 1000, ["motion.toml"]),
    ("bom", "\ufeffrobot = 'robot.toml'\n".encode(), ["motion.toml"]),
    ("utf16", "robot = 'robot.toml'\n".encode("utf-16"), ["motion.toml"]),
    ("deep-nesting", b"a = " + b"[" * 5000 + b"]" * 5000 + b"\n", ["motion.toml"]),
    ("deep-inline-tables", b"a = " + b"{b = " * 3000 + b"1" + b"}" * 3000 + b"\n", ["motion.toml"]),
    ("top-level-array", b"keyframes = 5\nrobot = 'robot.toml'\n", ["motion.toml", "keyframes"]),
    ("only-comments", b"# nothing\n" * 1000, ["motion.toml"]),
    ("huge-int-literal", b"robot = 'robot.toml'\ncycles = " + b"9" * 5000 + b"\n", ["motion.toml"]),
]

# ---------------------------------------------------------------------------- robot configs
JOINT0 = ("joints", 0)
SERVO0 = ("joints", 0, "servo")
ROBOT_ROWS = [
    # (id, path, value, needles (robot.toml always added), expectation, commands)
    ("name-int", ("name",), 1, ["name"], BAD, "cr"),
    ("description-list", ("description",), [1], ["description"], BAD, "cr"),
    ("rate-string", ("rate_hz",), "fast", ["rate_hz"], BAD, "cre"),
    ("rate-zero", ("rate_hz",), 0, ["rate_hz"], BAD, "cre"),
    ("rate-negative", ("rate_hz",), -200, ["rate_hz"], BAD, "cre"),
    ("rate-nan", ("rate_hz",), float("nan"), ["rate_hz"], BAD, "cre"),
    ("rate-inf", ("rate_hz",), float("inf"), ["rate_hz"], BAD, "cre"),
    ("rate-1e-9", ("rate_hz",), 1e-9, ["rate_hz"], BAD, "cre"),
    ("rate-1e308", ("rate_hz",), 1e308, ["rate_hz"], BAD, "cre"),
    ("rate-bool", ("rate_hz",), True, ["rate_hz"], BAD, "cre"),
    ("rate-huge-int", ("rate_hz",), 2 ** 70, ["rate_hz"], BAD, "cre"),
    ("bus-not-table", ("bus",), 3, ["bus"], BAD, "cre"),
    ("baud-string", ("bus", "baud"), "fast", ["bus.baud"], BAD, "cre"),
    ("baud-zero", ("bus", "baud"), 0, ["bus.baud"], BAD, "cre"),
    ("baud-negative", ("bus", "baud"), -1, ["bus.baud"], BAD, "cre"),
    ("baud-float", ("bus", "baud"), 1e6, ["bus.baud"], BAD, "cre"),
    ("baud-odd", ("bus", "baud"), 12345, ["bus.baud"], BAD, "e"),
    ("baud-huge", ("bus", "baud"), 2 ** 63, ["bus.baud"], BAD, "cre"),
    ("port-int", ("bus", "port"), 5, ["bus.port"], BAD, "cre"),
    ("port-list", ("bus", "port"), ["/dev/ttyUSB0"], ["bus.port"], BAD, "cre"),
    ("port-bool", ("bus", "port"), True, ["bus.port"], BAD, "cre"),
    ("bus-unknown-key", ("bus", "parity"), "even", ["bus.parity"], BAD, "cre"),
    ("model-not-table", ("model",), "wx250s.xml", ["model"], BAD, "cr"),
    ("mjcf-int", ("model", "mjcf"), 5, ["model.mjcf"], BAD, "cr"),
    ("mjcf-missing", ("model", "mjcf"), "missing.xml", ["model.mjcf"], BAD, "r"),
    ("mjcf-not-xml", ("model", "mjcf"), "NOTXML", ["model.mjcf"], BAD, "r"),
    ("mjcf-broken-xml", ("model", "mjcf"), "BROKENXML", ["model.mjcf"], BAD, "r"),
    ("mjcf-directory", ("model", "mjcf"), ".", ["model.mjcf"], BAD, "r"),
    ("mjcf-empty", ("model", "mjcf"), "", ["model.mjcf"], BAD, "r"),
    ("mjcf-dev-null", ("model", "mjcf"), "/dev/null", ["model.mjcf"], BAD, "r"),
    ("mjcf-too-long", ("model", "mjcf"), LONG + ".xml", ["model.mjcf"], BAD, "r"),
    ("model-unknown-key", ("model", "scale"), 2, ["model.scale"], BAD, "cr"),
    ("unknown-key", ("colour",), "red", ["colour"], BAD, "cre"),
    ("joints-empty", ("joints",), [], ["joints"], BAD, "cre"),
    ("joints-int", ("joints",), 1, ["joints"], BAD, "cre"),
    ("joints-missing", ("joints",), DROP, ["joints"], BAD, "cre"),
    ("joint-name-missing", JOINT0 + ("name",), DROP, ["joints[0].name"], BAD, "cr"),
    ("joint-name-int", JOINT0 + ("name",), 7, ["joints[0].name"], BAD, "cr"),
    ("joint-name-duplicate", ("joints", 1, "name"), "waist", ["joints[1].name"], BAD, "cr"),
    ("lower-above-upper", JOINT0 + ("lower",), 4.0, ["joints[0].lower"], BAD, "cr"),
    ("lower-string", JOINT0 + ("lower",), "-3", ["joints[0].lower"], BAD, "cr"),
    ("lower-nan", JOINT0 + ("lower",), float("nan"), ["joints[0].lower"], BAD, "cr"),
    ("upper-inf", JOINT0 + ("upper",), float("inf"), ["joints[0].upper"], BAD, "cr"),
    ("upper-missing", JOINT0 + ("upper",), DROP, ["joints[0].upper"], BAD, "cr"),
    ("limits-1e308", JOINT0 + ("lower",), -1e308, [], ANY, "cr"),
    ("vmax-zero", JOINT0 + ("max_velocity",), 0, ["joints[0].max_velocity"], BAD, "cr"),
    ("vmax-negative", JOINT0 + ("max_velocity",), -3.0, ["joints[0].max_velocity"], BAD, "cr"),
    ("vmax-1e-300", JOINT0 + ("max_velocity",), 1e-300, [], ANY, "cr"),
    ("vmax-1e308", JOINT0 + ("max_velocity",), 1e308, [], ANY, "cr"),
    ("amax-zero", JOINT0 + ("max_acceleration",), 0.0, ["joints[0].max_acceleration"], BAD, "cr"),
    ("amax-string", JOINT0 + ("max_acceleration",), "8", ["joints[0].max_acceleration"], BAD, "cr"),
    ("joint-unknown-key", JOINT0 + ("gear",), 2, ["joints[0].gear"], BAD, "cr"),
    ("servo-int", SERVO0, 5, ["joints[0].servo"], BAD, "cre"),
    ("servo-id-negative", SERVO0 + ("id",), -1, ["joints[0].servo.id"], BAD, "cre"),
    ("servo-id-253", SERVO0 + ("id",), 253, ["joints[0].servo.id"], BAD, "cre"),
    ("servo-id-huge", SERVO0 + ("id",), 2 ** 64, ["joints[0].servo.id"], BAD, "cre"),
    ("servo-id-string", SERVO0 + ("id",), "1", ["joints[0].servo.id"], BAD, "cre"),
    ("servo-id-float", SERVO0 + ("id",), 1.5, ["joints[0].servo.id"], BAD, "cre"),
    ("servo-id-missing", SERVO0 + ("id",), DROP, ["joints[0].servo.id"], BAD, "cre"),
    ("servo-id-duplicate", ("joints", 1, "servo", "id"), 1, ["joints[1].servo.id"], BAD, "cre"),
    ("servo-model-int", SERVO0 + ("model",), 1020, ["joints[0].servo.model"], BAD, "cre"),
    ("servo-model-unknown", SERVO0 + ("model",), "AX-12A", ["servo.model"], BAD, "e"),
    ("servo-model-missing", SERVO0 + ("model",), DROP, ["joints[0].servo.model"], BAD, "cre"),
    ("servo-offset-string", SERVO0 + ("offset",), "2048", ["joints[0].servo.offset"], BAD, "cre"),
    ("servo-offset-2-63", SERVO0 + ("offset",), 2 ** 63, ["joints[0].servo.offset"], BAD, "cre"),
    ("servo-offset-negative-huge", SERVO0 + ("offset",), -(2 ** 40), ["joints[0].servo.offset"], BAD, "cre"),
    ("servo-offset-float", SERVO0 + ("offset",), 2048.5, ["joints[0].servo.offset"], BAD, "cre"),
    ("servo-direction-zero", SERVO0 + ("direction",), 0, ["joints[0].servo.direction"], BAD, "cre"),
    ("servo-direction-string", SERVO0 + ("direction",), "-1", ["joints[0].servo.direction"], BAD, "cre"),
    ("servo-unknown-key", SERVO0 + ("gain",), 800, ["joints[0].servo.gain"], BAD, "cre"),
]


def _write(path: Path, data) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    if isinstance(data, bytes):
        path.write_bytes(data)
    else:
        path.write_text(data if isinstance(data, str) else to_toml(data))
    return path


def _base(tmp: Path, motion=None, robot=None) -> tuple[Path, Path, Path]:
    """(motion, robot, cwd) in ``tmp``: valid unless given; cwd is an empty folder."""
    r = _write(tmp / "robot.toml", robot if robot is not None else robot_doc())
    m = _write(tmp / "motion.toml", motion if motion is not None else motion_doc())
    cwd = tmp / "cwd"
    cwd.mkdir()
    return m, r, cwd


def _commands(motion: Path, cwd: Path, which="CcPR") -> list[tuple[str, list]]:
    """The motion under check, check --json, plot and run --json (defaults: out/ in cwd)."""
    out = []
    if "c" in which:
        out.append(("check", ["check", motion]))
    if "C" in which:
        out.append(("check-json", ["check", motion, "--json"]))
    if "P" in which:
        out.append(("plot", ["plot", motion, "-o", cwd / "plot.png"]))
    if "R" in which:
        out.append(("run-json", ["run", motion, "--json", "--quiet"]))
    return out


def _files_made(cwd: Path) -> list[Path]:
    return [p for p in cwd.rglob("*") if p.is_file()]


#: seconds a case may take: a refusal at the door takes milliseconds (4 s leaves room for a
#: loaded machine); an accepted input may run its 1 s motion and plot it
BAD_TIMEOUT, ANY_TIMEOUT, EMULATE_TIMEOUT = 3.0, 30.0, 2.0


def _judge(sandbox, argv, cwd, needles, expect, timeout=None, written=(), port_opens=False):
    """Run one case and apply its rules.  ``port_opens``: the bad input is a serial port,
    which only the backend's open can find missing (its open may start, nothing is sent)."""
    if timeout is None:
        timeout = BAD_TIMEOUT if expect == BAD else ANY_TIMEOUT
    answer = sandbox.cli(argv, cwd, timeout=timeout)
    if port_opens:
        answer = dict(answer, opened=[])
    if expect == BAD:
        assert_bad_input(argv, answer, needles, files_written=[*written, *_files_made(cwd)])
    else:
        assert_clean(argv, answer)
    return answer


def _ids(rows, verbs):
    return [pytest.param(row, verb, id=f"{row[0]}-{verb}") for row in rows for verb in verbs]


@pytest.mark.parametrize("row, verb", _ids(MOTION_ROWS, ["check-json", "plot", "run-json"]))
def test_motion_file_mutation(sandbox, tmp_path, row, verb):
    name, path, value, needles, expect = row
    motion, _, cwd = _base(tmp_path, motion=mutate(motion_doc(), path, value))
    argv = dict(_commands(motion, cwd))[verb]
    _judge(sandbox, argv, cwd, ["motion.toml", *needles] if expect == BAD else [], expect)


@pytest.mark.parametrize("row, verb", [
    pytest.param(row, verb, id=f"{row[0]}-{verb}") for row in PINGPONG_ROWS
    for verb in (["check", "plot", "run-json"] if row[0] in ("pingpong-1e9", "pingpong-3")
                 else ["check"])])
def test_playback_cycles(sandbox, tmp_path, row, verb):
    name, playback, cycles, needles, expect = row
    doc = dict(motion_doc(), playback=playback, cycles=cycles)
    motion, _, cwd = _base(tmp_path, motion=doc)
    argv = dict(_commands(motion, cwd))[verb]
    _judge(sandbox, argv, cwd, ["motion.toml", *needles] if expect == BAD else [], expect)


@pytest.mark.parametrize("row, verb", _ids(UNTIMED_ROWS, ["check-json", "plot", "run-json"]))
def test_untimed_motion_mutation(sandbox, tmp_path, row, verb):
    name, path, value, needles, expect = row
    motion, _, cwd = _base(tmp_path, motion=mutate(untimed_doc(), path, value))
    argv = dict(_commands(motion, cwd))[verb]
    _judge(sandbox, argv, cwd, ["motion.toml", *needles] if expect == BAD else [], expect)


@pytest.mark.parametrize("row, verb", _ids(RAW_MOTIONS, ["check-json", "plot", "run-json"]))
def test_motion_file_that_is_not_a_motion(sandbox, tmp_path, row, verb):
    name, data, needles = row
    motion, _, cwd = _base(tmp_path)
    motion.write_bytes(data)
    argv = dict(_commands(motion, cwd))[verb]
    _judge(sandbox, argv, cwd, needles, BAD)


def _robot_value(value, tmp: Path):
    if value == "NOTXML":
        return str(_write(tmp / "notxml.xml", "this is not XML\n"))
    if value == "BROKENXML":
        return str(_write(tmp / "broken.xml", "<mujoco><worldbody>"))
    return value


@pytest.mark.parametrize("row, verb", [
    pytest.param(row, verb, id=f"{row[0]}-{verb}") for row in ROBOT_ROWS
    for verb, letter in (("check-json", "c"), ("run-json", "r"), ("emulate", "e"))
    if letter in row[5]])
def test_robot_config_mutation(sandbox, tmp_path, row, verb):
    name, path, value, needles, expect, _ = row
    robot = mutate(robot_doc(), path, _robot_value(value, tmp_path))
    motion, robot_path, cwd = _base(tmp_path, robot=robot)
    if verb == "emulate":
        # a config the emulator accepted would serve forever: still running is "accepted"
        argv = ["emulate", "--robot", robot_path]
        answer = sandbox.cli(argv, cwd, timeout=EMULATE_TIMEOUT)
        assert_bad_input(argv, answer, ["robot.toml", *needles])
        return
    argv = dict(_commands(motion, cwd))[verb]
    _judge(sandbox, argv, cwd, ["robot.toml", *needles] if expect == BAD else [], expect)


# ---------------------------------------------------------------------------- paths
def _special(kind: str, tmp: Path) -> Path:
    """A path that is not a usable file of the given kind."""
    if kind == "directory":
        (tmp / "adir").mkdir(exist_ok=True)
        return tmp / "adir"
    if kind == "fifo":
        fifo = tmp / "fifo.toml"
        if not fifo.exists():
            os.mkfifo(fifo)
        return fifo
    if kind == "missing-folder":
        return tmp / "no" / "such" / "folder" / "x.toml"
    if kind == "too-long":
        return tmp / (LONG + ".toml")
    if kind == "under-a-file":
        _write(tmp / "plain.txt", "x")
        return tmp / "plain.txt" / "x.toml"
    if kind == "unicode":
        return tmp / "mötiön\u202e.toml"
    return Path({"dev-full": "/dev/full", "dev-null": "/dev/null", "dev-zero": "/dev/zero",
                 "empty-string": "", "proc": "/proc/self/mem"}[kind])


INPUT_PATHS = ["directory", "fifo", "missing-folder", "too-long", "under-a-file", "unicode",
               "dev-full", "dev-null", "dev-zero", "empty-string", "proc"]


@pytest.mark.parametrize("kind, verb", [
    (kind, verb) for kind in INPUT_PATHS
    for verb in ["check-json", "plot", "run-json", "robot-flag"]
    if kind != "fifo" or verb in ("check-json", "robot-flag")])   # a FIFO: readers block
def test_input_path_that_is_not_a_file(sandbox, tmp_path, kind, verb):
    motion, robot, cwd = _base(tmp_path)
    bad = _special(kind, tmp_path)
    if verb == "robot-flag":
        argv = ["check", motion, "--robot", bad, "--json"]
    else:
        argv = dict(_commands(bad, cwd))[verb]
    _judge(sandbox, argv, cwd, [], BAD)


OUTPUT_PATHS = ["directory", "fifo", "too-long", "under-a-file", "dev-full", "empty-string",
                "proc"]


def _output(kind: str, tmp: Path, suffix: str) -> Path:
    path = _special(kind, tmp)
    return path if kind in ("directory", "dev-full", "empty-string", "proc", "fifo") \
        else path.with_suffix(suffix)


@pytest.mark.parametrize("kind, option", [
    (kind, option) for kind in OUTPUT_PATHS
    for option in ["--log", "--plot", "--video", "plot -o", "check --write"]
    if kind != "fifo" or option in ("--log", "plot -o")])    # a FIFO: writers block
def test_output_path_that_cannot_be_written(sandbox, tmp_path, kind, option):
    # checked before anything moves: nothing opened, no other output written
    motion, _, cwd = _base(tmp_path)
    suffix = {"--log": ".csv", "--plot": ".png", "--video": ".gif", "plot -o": ".png",
              "check --write": ".toml"}[option]
    bad = _output(kind, tmp_path, suffix)
    if option == "plot -o":
        argv = ["plot", motion, "-o", bad]
    elif option == "check --write":
        argv = ["check", motion, "--write", bad, "--json"]
    else:
        argv = ["run", motion, "--json", "--quiet", option, bad]
    flag = option.split()[-1]
    # the option, or the path itself (its name, cut as messages cut long values)
    needles = [(flag, flag.lstrip("-") + " =", str(bad)[:40])]
    _judge(sandbox, argv, cwd, needles, BAD)


@pytest.mark.parametrize("a, b", [("--log", "--plot"), ("--log", "--video"),
                                  ("--plot", "--video")])
def test_two_outputs_on_one_path(sandbox, tmp_path, a, b):
    motion, _, cwd = _base(tmp_path)
    same = tmp_path / "same.png"
    argv = ["run", motion, "--json", "--quiet", a, same, b, same]
    _judge(sandbox, argv, cwd, [(a, b)], BAD, written=[same])


def test_log_and_plot_on_one_path_through_a_symlink(sandbox, tmp_path):
    motion, _, cwd = _base(tmp_path)
    (tmp_path / "real.png").touch()
    os.symlink(tmp_path / "real.png", tmp_path / "link.png")
    argv = ["run", motion, "--json", "--quiet", "--log", tmp_path / "link.png", "--plot",
            tmp_path / "real.png"]
    _judge(sandbox, argv, cwd, [("--log", "--plot")], BAD)


def test_written_motion_onto_its_own_source(sandbox, tmp_path):
    motion, _, cwd = _base(tmp_path)
    before = motion.read_bytes()
    argv = ["check", motion, "--write", motion, "--retime", "--json"]
    answer = sandbox.cli(argv, cwd)
    assert_clean(argv, answer)
    assert answer["rc"] == 2 or motion.read_bytes() != b"", "the source motion was emptied"
    if answer["rc"] == 2:
        assert motion.read_bytes() == before


# ---------------------------------------------------------------------------- option values
NUMBERS = ["nan", "inf", "-inf", "-0", "1e308", "-1e308", "1e-320", "", "x", "١٢",
           "99999999999999999999999999999"]
# option -> which values are bad (the rest may be accepted: ANY)
CHECK_OPTIONS = {
    "--speed": {"nan", "inf", "-inf", "-0", "1e308", "-1e308", "1e-320", "", "x", "١٢",
                "99999999999999999999999999999"},
    "--tolerance": {"nan", "inf", "-inf", "-1e308", "", "x"},      # (Python reads ١٢ as 12)
    "--rows": {"nan", "inf", "-inf", "1e308", "-1e308", "1e-320", "", "x"},   # -0 is 0: all
}
RUN_OPTIONS = {
    "--rate": set(NUMBERS) - {"١٢"},
    "--start-tolerance": {"nan", "inf", "-inf", "-1e308", "", "x"},
    "--max-gap": {"nan", "inf", "-inf", "-1e308", "", "x"},
    "--tolerance": {"nan", "inf", "-inf", "-1e308", "", "x"},
    # tracking tolerances: in (0, 10] rad, a goal time in [0, 60] s (Python reads ١٢ as 12)
    "--path-tolerance": set(NUMBERS) - {"1e-320"},
    "--goal-tolerance": set(NUMBERS) - {"1e-320"},
    "--goal-time": {"nan", "inf", "-inf", "1e308", "-1e308", "", "x",
                    "99999999999999999999999999999"},
    "--baud": set(NUMBERS),
}


def _option_rows(table):
    return [pytest.param(opt, v, v in bad, id=f"{opt}={v!r}") for opt, bad in table.items()
            for v in NUMBERS]


@pytest.mark.parametrize("option, value, bad", _option_rows(CHECK_OPTIONS))
def test_check_option_value(sandbox, tmp_path, option, value, bad):
    motion, _, cwd = _base(tmp_path, motion=untimed_doc() if option == "--speed" else None)
    argv = ["check", motion, option, value, "--json"]
    _judge(sandbox, argv, cwd, [option], BAD if bad else ANY)


@pytest.mark.parametrize("option, value, bad", _option_rows(RUN_OPTIONS))
def test_run_option_value(sandbox, tmp_path, option, value, bad):
    motion, _, cwd = _base(tmp_path)
    argv = ["run", motion, option, value, "--json", "--quiet", "--no-plot"]
    # --baud is the dynamixel backend's: on mujoco the backend's option is named
    _judge(sandbox, argv, cwd, ["baud" if option == "--baud" else option], BAD if bad else ANY)


RUN_FLAGS = [
    # (id, extra argv, needles); every one is bad input
    ("backend-empty", ["--backend", ""], ["backend"]),
    ("backend-unknown", ["--backend", "nope"], ["backend"]),
    ("backend-unicode", ["--backend", "müjoco\u202e"], ["backend"]),
    ("clock-unknown", ["--clock", "sundial"], ["--clock"]),
    ("stop-policy-unknown", ["--stop-policy", "brake"], ["--stop-policy"]),
    ("initial-short", ["--initial", "0,0"], ["initial"]),
    ("initial-nan", ["--initial", "nan,0,0,0,0,0"], ["initial"]),
    ("initial-inf", ["--initial", "0,inf,0,0,0,0"], ["initial"]),
    ("initial-1e308", ["--initial", "1e308,0,0,0,0,0"], ["initial"]),
    ("initial-empty", ["--initial", ""], ["initial"]),
    ("initial-holes", ["--initial", "0,,0,0,0,0"], ["initial"]),
    ("initial-unicode", ["--initial", "٠,٠,٠,٠,٠,٠x"], ["initial"]),
    ("initial-outside-limits", ["--initial", "100,0,0,0,0,0"], ["initial"]),
    ("option-no-equals", ["--option", "novalue"], ["--option"]),
    ("option-empty", ["--option", "="], ["--option"]),
    ("option-unknown", ["--option", "nope=1"], ["nope"]),
    ("option-port-on-mujoco", ["--port", "/dev/ttyUSB0"], ["port"]),
    ("option-baud-on-mujoco", ["--baud", "1000000"], ["baud"]),
    ("mjcf-missing", ["--mjcf", "MISSING"], ["--mjcf"]),
    ("mjcf-directory", ["--mjcf", "DIR"], ["--mjcf"]),
    ("mjcf-not-xml", ["--mjcf", "NOTXML"], ["--mjcf"]),
    ("mjcf-dev-null", ["--mjcf", "/dev/null"], ["--mjcf"]),
    ("mjcf-too-long", ["--mjcf", "LONG"], ["--mjcf"]),
    ("video-unknown-format", ["--video", "OUT/run.xyz"], ["video"]),
    ("video-no-suffix", ["--video", "OUT/run"], ["video"]),
    ("plot-unknown-format", ["--plot", "OUT/run.xyz"], ["--plot"]),
    ("log-unknown-format", ["--log", "OUT/run.xyz"], ["--log"]),
    ("speed-on-timed-above-1", ["--speed", "1.5"], ["speed"]),
    ("rate-1e-9", ["--rate", "1e-9"], ["--rate"]),
    ("rate-1e7", ["--rate", "1e7"], ["--rate"]),
    ("unknown-flag", ["--bogus"], ["--bogus"]),
    ("dynamixel-without-port", ["--backend", "dynamixel", "--robot", "NOPORT"], ["port"]),
    ("dynamixel-missing-port", ["--backend", "dynamixel", "--port", "/dev/ttyNOPE9"], ["port"]),
    ("dynamixel-port-directory", ["--backend", "dynamixel", "--port", "DIR"], ["port"]),
    ("dynamixel-port-regular-file", ["--backend", "dynamixel", "--port", "PLAIN"], ["port"]),
    ("dynamixel-port-empty", ["--backend", "dynamixel", "--port", ""], ["port"]),
    ("dynamixel-baud-huge", ["--backend", "dynamixel", "--port", "/dev/null", "--baud",
                             str(2 ** 63)], ["baud"]),
    ("dynamixel-option-retries-nan", ["--backend", "dynamixel", "--port", "/dev/null",
                                      "--option", "retries=nan"], ["retries"]),
    ("dynamixel-option-watchdog-1e308", ["--backend", "dynamixel", "--port", "/dev/null",
                                         "--option", "watchdog_ms=1e308"], ["watchdog_ms"]),
    ("dynamixel-option-latency-inf", ["--backend", "dynamixel", "--port", "/dev/null",
                                      "--option", "latency_timer_ms=inf"], ["latency_timer_ms"]),
    ("dynamixel-option-stall-nan", ["--backend", "dynamixel", "--port", "/dev/null",
                                    "--option", "stall_ms=nan"], ["stall_ms"]),
    ("dynamixel-latency-flag-inf", ["--backend", "dynamixel", "--port", "/dev/null",
                                    "--latency-timer-ms", "inf"], ["--latency-timer-ms"]),
    ("dynamixel-latency-flag-256", ["--backend", "dynamixel", "--port", "/dev/null",
                                    "--latency-timer-ms", "256"], ["--latency-timer-ms"]),
    ("dynamixel-latency-flag-text", ["--backend", "dynamixel", "--port", "/dev/null",
                                     "--latency-timer-ms", "x"], ["--latency-timer-ms"]),
    ("dynamixel-latency-flag-and-option", ["--backend", "dynamixel", "--port", "/dev/null",
                                           "--latency-timer-ms", "16", "--option",
                                           "latency_timer_ms=16"], ["given twice"]),
    ("latency-flag-on-mujoco", ["--latency-timer-ms", "16"], ["latency_timer_ms"]),
    ("option-help-unknown-backend", ["--backend", "nope", "--option", "help"], ["backend"]),
]


@pytest.mark.parametrize("name, extra, needles", RUN_FLAGS, ids=[r[0] for r in RUN_FLAGS])
def test_run_flag(sandbox, tmp_path, name, extra, needles):
    robot = robot_doc()
    if "NOPORT" in extra:
        del robot["bus"]["port"]
    motion, robot_path, cwd = _base(tmp_path, robot=robot)
    (tmp_path / "DIR").mkdir()
    _write(tmp_path / "PLAIN", "x")
    subst = {"MISSING": str(tmp_path / "missing.xml"), "DIR": str(tmp_path / "DIR"),
             "NOTXML": str(_write(tmp_path / "n.xml", "not xml")),
             "LONG": str(tmp_path / (LONG + ".xml")), "NOPORT": str(robot_path),
             "PLAIN": str(tmp_path / "PLAIN")}
    extra = [subst.get(e, e.replace("OUT", str(cwd))) for e in extra]
    argv = ["run", motion, "--json", "--quiet", *extra]
    _judge(sandbox, argv, cwd, needles, BAD, port_opens=name.startswith("dynamixel-"))


EMULATE_FLAGS = [
    ("baud-zero", ["--baud", "0"], ["--baud"]),
    ("baud-odd", ["--baud", "12345"], ["--baud"]),
    ("baud-huge", ["--baud", str(2 ** 63)], ["--baud"]),
    ("baud-string", ["--baud", "fast"], ["--baud"]),
    ("drop-rate-nan", ["--drop-rate", "nan"], ["--drop-rate"]),
    ("drop-rate-2", ["--drop-rate", "2"], ["--drop-rate"]),
    ("drop-rate-negative", ["--drop-rate", "-0.5"], ["--drop-rate"]),
    ("corrupt-rate-inf", ["--corrupt-rate", "inf"], ["--corrupt-rate"]),
    ("garbage-rate-nan", ["--garbage-rate", "nan"], ["--garbage-rate"]),
    ("lockstep-dt-zero", ["--lockstep-dt", "0"], ["--lockstep-dt"]),
    ("lockstep-dt-nan", ["--lockstep-dt", "nan"], ["--lockstep-dt"]),
    ("lockstep-dt-1e308", ["--lockstep-dt", "1e308"], ["--lockstep-dt"]),
    ("return-delay-negative", ["--return-delay", "-1"], ["--return-delay"]),
    ("return-delay-255", ["--return-delay", "255"], ["--return-delay"]),
    ("return-delay-huge", ["--return-delay", str(2 ** 63)], ["--return-delay"]),
    ("return-delay-us-nan", ["--return-delay-us", "nan"], ["--return-delay-us"]),
    ("return-delay-us-inf", ["--return-delay-us", "inf"], ["--return-delay-us"]),
    ("return-delay-us-negative", ["--return-delay-us", "-1"], ["--return-delay-us"]),
    ("return-delay-us-509", ["--return-delay-us", "509"], ["--return-delay-us"]),
    ("return-delay-us-1e308", ["--return-delay-us", "1e308"], ["--return-delay-us"]),
    ("return-delay-us-text", ["--return-delay-us", "fast"], ["--return-delay-us"]),
    ("return-delay-both-spellings", ["--return-delay-us", "0", "--return-delay", "0"],
     ["--return-delay"]),
    ("silence-unknown-id", ["--silence", "99"], ["--silence"]),
    ("silence-not-int", ["--silence", "x"], ["--silence"]),
    ("silence-empty", ["--silence", ""], ["--silence"]),
    ("vanish-nan", ["--vanish", "4@nan"], ["--vanish"]),
    ("vanish-inf", ["--vanish", "4@inf"], ["--vanish"]),
    ("vanish-negative", ["--vanish", "4@-1"], ["--vanish"]),
    ("vanish-1e308", ["--vanish", "4@1e308"], ["--vanish"]),
    ("vanish-unknown-id", ["--vanish", "99"], ["--vanish"]),
    ("vanish-huge-id", ["--vanish", str(2 ** 63)], ["--vanish"]),
    ("hardware-error-bits-0x1ff", ["--hardware-error", "2:0x1ff"], ["--hardware-error"]),
    ("hardware-error-bits-negative", ["--hardware-error", "2:-1"], ["--hardware-error"]),
    ("hardware-error-bits-huge", ["--hardware-error", f"2:{2 ** 63}"], ["--hardware-error"]),
    ("hardware-error-no-bits", ["--hardware-error", "2"], ["--hardware-error"]),
    ("hardware-error-bits-text", ["--hardware-error", "2:x"], ["--hardware-error"]),
    ("hardware-error-unknown-id", ["--hardware-error", "99:0x20"], ["--hardware-error"]),
    ("hardware-error-at-nan", ["--hardware-error", "2:0x20@nan"], ["--hardware-error"]),
    ("latency-spike-nan", ["--latency-spike", "nan"], ["--latency-spike"]),
    ("latency-spike-negative", ["--latency-spike", "-5"], ["--latency-spike"]),
    ("latency-spike-1e308", ["--latency-spike", "1e308"], ["--latency-spike"]),
    ("latency-spike-at-nan", ["--latency-spike", "5@nan"], ["--latency-spike"]),
    ("expire-watchdog-unknown", ["--expire-watchdog", "99"], ["--expire-watchdog"]),
    ("expire-watchdog-at-inf", ["--expire-watchdog", "2@inf"], ["--expire-watchdog"]),
    ("physics-unknown", ["--physics", "quantum"], ["--physics"]),
    ("clock-unknown", ["--clock", "x"], ["--clock"]),
    ("poll-unknown", ["--poll", "x"], ["--poll"]),
    ("mjcf-missing", ["--physics", "mujoco", "--mjcf", "MISSING"], ["mjcf"]),
    ("mjcf-not-xml", ["--physics", "mujoco", "--mjcf", "NOTXML"], ["mjcf"]),
    ("seed-text", ["--seed", "x"], ["--seed"]),
    ("robot-missing", ["--robot", "MISSING"], ["missing.toml"]),
    ("robot-directory", ["--robot", "DIR"], ["DIR"]),
    ("robot-empty-file", ["--robot", "EMPTY"], ["empty.toml"]),
]


@pytest.mark.parametrize("name, extra, needles", EMULATE_FLAGS, ids=[e[0] for e in EMULATE_FLAGS])
def test_emulate_flag(sandbox, tmp_path, name, extra, needles):
    _, robot, cwd = _base(tmp_path)
    (tmp_path / "DIR").mkdir()
    subst = {"MISSING": str(tmp_path / ("missing.toml" if "robot" in name else "missing.xml")),
             "NOTXML": str(_write(tmp_path / "n.xml", "not xml")),
             "DIR": str(tmp_path / "DIR"), "EMPTY": str(_write(tmp_path / "empty.toml", ""))}
    extra = [subst.get(e, e) for e in extra]
    argv = ["emulate", *([] if "--robot" in extra else ["--robot", robot]), *extra]
    answer = sandbox.cli(argv, cwd, timeout=EMULATE_TIMEOUT)    # accepted: serves till killed
    assert_bad_input(argv, answer, needles)
    assert not answer["stdout"], "the emulator printed a port for bad input"


# the robot of live and teach: ROBOT, --robot CONFIG, or both naming the same file
ROBOT_CHOICE = [
    # (id, verb, robot argv (R: the robot, OTHER: another robot, MISSING), needles)
    ("live-two-robots", "live", ["R", "--robot", "OTHER"], ["--robot", "two different"]),
    ("live-no-robot", "live", [], ["ROBOT", "no robot config"]),
    ("live-flag-missing", "live", ["--robot", "MISSING"], ["missing.toml"]),
    ("live-flag-empty-value", "live", ["--robot", ""], ["--robot", "empty"]),
    ("live-positional-empty", "live", [""], ["ROBOT", "empty"]),
    ("teach-flag-blank", "teach", ["--robot", " "], ["--robot", "empty"]),
    ("live-flag-twice", "live", ["R", "R", "--robot", "R"], ["unrecognized"]),
    ("teach-two-robots", "teach", ["R", "--robot", "OTHER"], ["--robot", "two different"]),
    ("teach-no-robot", "teach", [], ["ROBOT", "no robot config"]),
    ("teach-flag-missing", "teach", ["--robot", "MISSING"], ["missing.toml"]),
    ("teach-flag-directory", "teach", ["--robot", "DIR"], ["DIR"]),
    # the fit's tolerance (teach --auto), new and old spellings
    *[(f"teach-fit-tolerance-{v}", "teach", ["R", "--auto", "--fit-tolerance", v],
       ["--fit-tolerance"]) for v in ("nan", "inf", "-inf", "0", "-1", "1e308", "0.2", "x")],
    ("teach-old-tolerance-nan", "teach", ["R", "--auto", "--tolerance", "nan"],
     ["--tolerance"]),
    ("teach-both-fit-tolerances", "teach",
     ["R", "--auto", "--fit-tolerance", "0.01", "--tolerance", "0.01"], ["--tolerance"]),
]


@pytest.mark.parametrize("name, verb, robot_argv, needles", ROBOT_CHOICE,
                         ids=[r[0] for r in ROBOT_CHOICE])
def test_robot_of_live_and_teach(sandbox, tmp_path, name, verb, robot_argv, needles):
    _, robot, cwd = _base(tmp_path)
    other = _write(tmp_path / "other.toml", robot_doc())
    (tmp_path / "DIR").mkdir()
    subst = {"R": str(robot), "OTHER": str(other), "MISSING": str(tmp_path / "missing.toml"),
             "DIR": str(tmp_path / "DIR")}
    argv = [verb, *[subst.get(a, a) for a in robot_argv],
            *(["-o", str(cwd / "taught.toml")] if verb == "teach" else
              ["--json", "--clock", "lockstep"])]
    _judge(sandbox, argv, cwd, needles, BAD)


SCAN_FLAGS = [
    ("port-missing", ["--port", "/dev/ttyNOPE9"], ["port"], BAD),
    ("port-empty", ["--port", ""], ["port"], BAD),
    ("port-directory", ["--port", "DIR"], ["port"], BAD),
    ("port-regular-file", ["--port", "PLAIN"], ["port"], BAD),
    ("port-too-long", ["--port", "LONG"], ["port"], BAD),
    ("port-dev-null", ["--port", "/dev/null"], [], ANY),
    ("baud-zero", ["--port", "/dev/null", "--baud", "0"], ["--baud"], BAD),
    ("baud-negative", ["--port", "/dev/null", "--baud", "-1"], ["--baud"], BAD),
    ("baud-text", ["--port", "/dev/null", "--baud", "fast"], ["--baud"], BAD),
    ("baud-huge", ["--port", "/dev/null", "--baud", str(2 ** 63)], ["--baud"], BAD),
    ("baud-float", ["--port", "/dev/null", "--baud", "1e6"], ["--baud"], BAD),
    ("latency-nan", ["--port", "/dev/null", "--latency-timer-ms", "nan"], ["--latency-timer-ms"], BAD),
    ("latency-negative", ["--port", "/dev/null", "--latency-timer-ms", "-1"], ["--latency-timer-ms"], BAD),
    ("latency-inf", ["--port", "/dev/null", "--latency-timer-ms", "inf"], ["--latency-timer-ms"], BAD),
    ("latency-1e308", ["--port", "/dev/null", "--latency-timer-ms", "1e308"], ["--latency-timer-ms"], BAD),
    ("no-port", [], ["--port"], BAD),
]


@pytest.mark.parametrize("row", SCAN_FLAGS, ids=[r[0] for r in SCAN_FLAGS])
@pytest.mark.parametrize("json_flag", [[], ["--json"]], ids=["text", "json"])
def test_scan_flag(sandbox, tmp_path, row, json_flag):
    name, extra, needles, expect = row
    (tmp_path / "DIR").mkdir()
    _write(tmp_path / "PLAIN", "x")
    subst = {"DIR": str(tmp_path / "DIR"), "PLAIN": str(tmp_path / "PLAIN"),
             "LONG": str(tmp_path / LONG)}
    argv = ["scan", *[subst.get(e, e) for e in extra], *json_flag]
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    _judge(sandbox, argv, cwd, needles, expect, port_opens=True)


BUDGET_FLAGS = [
    ("servos-zero", ["--servos", "0"], ["--servos"], BAD),
    ("servos-254", ["--servos", "254"], ["--servos"], BAD),
    ("servos-negative", ["--servos", "-6"], ["--servos"], BAD),
    ("servos-huge", ["--servos", str(2 ** 63)], ["--servos"], BAD),
    ("servos-float", ["--servos", "6.0"], ["--servos"], BAD),
    ("servos-empty", ["--servos", ""], ["--servos"], BAD),
    ("baud-zero", ["--baud", "0"], ["--baud"], BAD),
    ("baud-huge", ["--baud", str(2 ** 63)], ["--baud"], BAD),
    ("baud-unicode-digits", ["--baud", "١٠٠٠٠٠٠"], ["--baud"], ANY),
    ("return-delay-nan", ["--return-delay-us", "nan"], ["--return-delay-us"], BAD),
    ("return-delay-inf", ["--return-delay-us", "inf"], ["--return-delay-us"], BAD),
    ("return-delay-negative", ["--return-delay-us", "-1"], ["--return-delay-us"], BAD),
    ("return-delay-509", ["--return-delay-us", "509"], ["--return-delay-us"], BAD),
    ("return-delay-1e308", ["--return-delay-us", "1e308"], ["--return-delay-us"], BAD),
    ("return-delay-minus-zero", ["--return-delay-us", "-0"], [], ANY),
    ("health-negative", ["--health-every", "-1"], ["--health-every"], BAD),
    ("health-huge", ["--health-every", str(2 ** 63)], [], ANY),
    ("health-text", ["--health-every", "often"], ["--health-every"], BAD),
]


@pytest.mark.parametrize("row", BUDGET_FLAGS, ids=[r[0] for r in BUDGET_FLAGS])
@pytest.mark.parametrize("json_flag", [[], ["--json"]], ids=["text", "json"])
def test_bus_budget_flag(sandbox, tmp_path, row, json_flag):
    name, extra, needles, expect = row
    args = {"--servos": "6", "--baud": "1000000"}
    rest = list(extra)
    for key in ("--servos", "--baud"):
        if key in rest:
            i = rest.index(key)
            args[key] = rest[i + 1]
            del rest[i:i + 2]
    argv = ["bus-budget", *[x for kv in args.items() for x in kv], *rest, *json_flag]
    _judge(sandbox, argv, tmp_path, needles, expect)


TOP_LEVEL = [
    ("nothing", []), ("unknown-verb", ["nonsense"]), ("unknown-top-flag", ["--bogus"]),
    ("check-no-motion", ["check"]), ("check-no-motion-json", ["check", "--json"]),
    ("plot-no-motion", ["plot"]), ("plot-empty-output", ["plot", "MOTION", "-o", ""]),
    ("run-two-motions", ["run", "MOTION", "MOTION"]),
    ("emulate-no-robot", ["emulate"]), ("bus-budget-no-args", ["bus-budget", "--json"]),
    ("verb-unicode", ["chéck"]), ("empty-verb", [""]),
    ("flag-value-missing", ["run", "MOTION", "--rate"]),
    ("json-after-bad-flag", ["run", "MOTION", "--bogus", "--json"]),
]


@pytest.mark.parametrize("name, argv", TOP_LEVEL, ids=[t[0] for t in TOP_LEVEL])
def test_command_line_shape(sandbox, tmp_path, name, argv):
    motion, _, cwd = _base(tmp_path)
    argv = [str(motion) if a == "MOTION" else a for a in argv]
    _judge(sandbox, argv, cwd, [], BAD)


def test_the_corpus_starts_from_valid_inputs(sandbox, tmp_path):
    # the base documents are clean: every failure above is the one mutation's
    motion, robot, cwd = _base(tmp_path)
    for argv in (["check", motion, "--json"], ["check", _write(tmp_path / "u.toml", untimed_doc())],
                 ["run", motion, "--json", "--quiet", "--no-plot"]):
        answer = sandbox.cli(argv, cwd)
        assert answer["rc"] == 0 and not answer["warnings"], answer


# ---------------------------------------------------------------------------- generated argv
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

#: what option values are drawn from; PATHS and the FOLDER entries are filled in per case
VALUES = ["nan", "inf", "-inf", "-0", "0", "1", "0.5", "200", "1e308", "-1e308", "1e-9",
          "1e7", "-1", str(2 ** 63), "99999999999999999999", "", " ", "x", "ü", "\u202e",
          "1,2,3", "0,0,0,0,0,0", "nan,0,0,0,0,0", "KEY=VALUE", "=", "fast_read=on",
          "retries=nan", "mujoco", "dynamixel", "lockstep", "realtime", "hold",
          "torque_off", "--json", "-", "MOTION", "ROBOT", "DIR", "/dev/null", "/dev/full",
          "OUT/x.png", "OUT/x.csv", "OUT/x.npz", "OUT/x.toml", "OUT/missing/x.png",
          "OUT/x.xyz", "LONG"]
#: verbs fuzzed (emulate serves forever on a good input; --view opens a window; a video
#: renders for seconds: those have their rows in the table above)
FUZZ_VERBS = ["check", "plot", "run", "scan", "bus-budget"]
SKIP_OPTIONS = {"--view", "--video", "-h", "--help"}


def _verb_options() -> dict[str, list[tuple[str, bool]]]:
    """verb -> [(option string, takes a value)] from trajgen's own parser."""
    import argparse

    from trajgen.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    out = {}
    for verb in FUZZ_VERBS:
        options = []
        for action in sub.choices[verb]._actions:
            for opt in action.option_strings:
                if opt not in SKIP_OPTIONS:
                    options.append((opt, action.nargs != 0))
        out[verb] = options
    return out


OPTIONS = _verb_options()


@st.composite
def command_lines(draw):
    verb = draw(st.sampled_from(FUZZ_VERBS))
    argv = [verb]
    if verb in ("check", "plot", "run"):
        argv.append(draw(st.sampled_from(["MOTION", "MOTION", "MOTION", "ROBOT", "DIR",
                                          "/dev/null", "", "LONG"])))
    if verb == "plot" and draw(st.booleans()):
        argv += ["-o", draw(st.sampled_from(["OUT/p.png", "OUT/p.svg", "OUT/p.xyz", "DIR"]))]
    if verb == "run" and draw(st.integers(0, 3)):
        argv += ["--no-plot", "--quiet"]          # most runs: keep them short
    if verb == "bus-budget" and draw(st.integers(0, 3)):
        argv += ["--servos", "6", "--baud", "1000000"]
    if verb == "scan" and draw(st.booleans()):
        argv += ["--port", "/dev/null"]
    for _ in range(draw(st.integers(0, 4))):
        opt, takes = draw(st.sampled_from(OPTIONS[verb]))
        argv.append(opt)
        if takes:
            argv.append(draw(st.one_of(st.sampled_from(VALUES),
                                       st.text(st.characters(blacklist_categories=("Cs",),
                                                             blacklist_characters="\x00"),
                                               max_size=10))))
    if draw(st.integers(0, 3)) == 0:
        argv.append("--json")
    return argv


@pytest.fixture(scope="module")
def fuzz_folder(tmp_path_factory):
    base = tmp_path_factory.mktemp("adversarial-argv")
    _write(base / "robot.toml", robot_doc())
    _write(base / "motion.toml", motion_doc(duration=0.3))
    (base / "DIR").mkdir()
    return base


@settings(max_examples=200, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(argv=command_lines())
def test_generated_command_lines(sandbox, fuzz_folder, argv):
    import tempfile

    cwd = Path(tempfile.mkdtemp(dir=fuzz_folder))
    subst = {"MOTION": str(fuzz_folder / "motion.toml"), "ROBOT": str(fuzz_folder / "robot.toml"),
             "DIR": str(fuzz_folder / "DIR"), "LONG": str(cwd / LONG)}
    argv = [subst.get(a, a.replace("OUT", str(cwd))) for a in argv]
    answer = sandbox.cli(argv, cwd, timeout=ANY_TIMEOUT)
    assert_clean(argv, answer)
    if answer["rc"] == 2:
        from corpus import describe
        assert not answer["opened"], "bad input opened a backend" + describe(argv, answer)
        written = [p for p in cwd.rglob("*") if p.is_file()]
        assert not written, f"bad input wrote {written}" + describe(argv, answer)
