"""Adversarial corpus of the bridges (issue 23): every new verb and flag against bad
files, wrong topics and indices, missing joints, outputs that are inputs, and refused
commands that must touch no servo.  Each case runs in the fork server of
tests/adversarial/sandbox.py with a spy on every backend's open: bad input is exit 2, one
line naming what was wrong, --json one object, nothing opened and nothing written."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rosbags")
pytest.importorskip("pyarrow")
sys.path.insert(0, str(Path(__file__).resolve().parent / "adversarial"))
from corpus import ROOT, assert_bad_input, assert_clean  # noqa: E402

from lerobot_fixture import koch_episode, write_calibration, write_dataset  # noqa: E402

ROBOT = ROOT / "configs" / "robots" / "wx250s.toml"
KOCH = ROOT / "configs" / "robots" / "koch_v1_1.toml"
WAVE = ROOT / "configs" / "motions" / "wave_hello.toml"


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    """A bag (two JointTrajectory messages and a JointState topic), echo YAML, a
    dataset and its calibration, made once."""
    from test_bridges_ros2 import JOINTS, TS, moveit_like, write_bag

    from trajgen.bridges import ros2

    tmp = tmp_path_factory.mktemp("bridges")
    state = TS.types[ros2.JOINT_STATE](header=ros2._header(TS, 0), name=["a"],
                                       position=np.zeros(1), velocity=np.empty(0),
                                       effort=np.empty(0))
    two = write_bag(tmp / "two", [(JOINTS, moveit_like()), (JOINTS, moveit_like(seed=1))],
                    extra=[("/joint_states", ros2.JOINT_STATE, state)])
    one = write_bag(tmp / "one", [(JOINTS, moveit_like())])
    grip = write_bag(tmp / "grip", [(JOINTS + ["gripper"], [
        (t, list(p) + [0.0], list(v) + [0.0], list(a) + [0.0])
        for t, p, v, a in moveit_like()])])
    yaml = tmp / "plan.yaml"
    yaml.write_text(ros2.yaml_text(ros2.read_joint_trajectory(one)))
    ds = write_dataset(tmp / "ds", [koch_episode(2.0, 30.0, 0)])
    cal = write_calibration(tmp / "cal.json")
    (tmp / "meta.png").symlink_to(one / "metadata.yaml")      # an output that is an input
    return {"meta_png": tmp / "meta.png", "tmp": tmp, "two": two, "one": one, "grip": grip, "yaml": yaml, "ds": ds,
            "cal": cal}


def _text(tmp: Path, name: str, text: str) -> Path:
    path = tmp / name
    path.write_text(text)
    return path


def ros_cases(w):
    tmp = w["tmp"]
    r = ["--robot", str(ROBOT)]
    truncated = _text(tmp, "cut.yaml", w["yaml"].read_text().replace(
        "  - 0.0\n", "  - '...'\n", 1))
    return [
        (["check", str(w["one"])], ["--robot"]),                        # no robot
        (["check", str(w["two"]), *r], ["--index"]),                    # two messages
        (["check", str(w["two"]), *r, "--index", "7"], ["--index", "0..1"]),
        (["check", str(w["two"]), *r, "--index", "-1"], ["--index"]),
        (["check", str(w["two"]), *r, "--topic", "/joint_states", "--index", "0"],
         ["JointState"]),
        (["check", str(w["two"]), *r, "--topic", "/nope"], ["/nope"]),
        (["check", str(w["yaml"]), *r, "--topic", "/x"], ["--topic"]),
        (["check", str(w["grip"]), *r], ["gripper", "--ignore-joints"]),
        (["check", str(w["grip"]), *r, "--ignore-joints", "waist"], ["waist"]),
        (["check", str(WAVE), "--topic", "/x"], ["--topic"]),          # not a ROS source
        (["check", str(truncated), *r], ["--full-length"]),
        (["check", str(_text(tmp, "bad.yaml", "points: [1, 2\n")), *r], ["YAML"]),
        (["check", str(_text(tmp, "list.yaml", "- 1\n- 2\n")), *r], ["JointTrajectory"]),
        (["check", str(_text(tmp, "junk.mcap", "not a bag")), *r], ["bag"]),
        (["check", str(tmp / "missing.mcap"), *r], ["no such file"]),
        (["check", str(tmp), *r], ["directory"]),                      # a folder, no bag
        (["check", str(_text(tmp, "back.yaml", w["yaml"].read_text().replace(
            "sec: 0\n    nanosec: 0\n- positions", "sec: 0\n    nanosec: 0\n- positions", 1)
            .replace("nanosec: 166", "nanosec: -166", 1))), *r], []),
        (["plot", str(w["one"]), *r, "-o", str(w["meta_png"])], ["the same file"]),
        (["run", str(w["one"]), *r, "--json", "--log", str(w["one"] / "one.mcap")],
         ["the same file"]),
        (["run", str(WAVE), "--json", "--bag", str(w["one"])], ["exists already"]),
        (["run", str(WAVE), "--json", "--bag", str(tmp / "newbag"), "--log",
          str(tmp / "newbag" / "log.csv")], ["inside the bag folder"]),
        (["run", str(WAVE), "--json", "--rerun", str(tmp / "x.txt")], [".rrd"]),
        (["run", str(WAVE), "--json", "--rerun", str(WAVE.with_suffix(".rrd")),
          "--log", str(WAVE.with_suffix(".rrd"))], ["same file"]),
        (["export", str(WAVE), "--to", "ros2", str(w["one"])], ["exists already"]),
        (["export", str(WAVE), "--to", "ros2", str(WAVE.with_suffix(".yaml")),
          "--robot", str(ROBOT), "--topic", "/x"], ["--topic"]),
        (["export", str(w["yaml"]), *r, "--to", "ros2", str(w["yaml"])], ["same file"]),
        (["check", str(w["one"]), *r, "--write", str(tmp / "q.toml")], ["cubic"]),
    ]


def dataset_cases(w):
    tmp = w["tmp"]
    base = ["--robot", str(KOCH), "--calibration", str(w["cal"])]
    old = write_dataset(tmp / "old", [koch_episode(1.0, 30.0, 0)], version="v2.1")
    nan = write_dataset(tmp / "nan", [np.full((30, 6), np.nan, np.float32)])
    info = w["ds"] / "meta" / "info.json"
    return [
        (["dataset", "check", str(old), *base, "--json"], ["v3"]),
        (["dataset", "check", str(nan), *base, "--json"], ["finite"]),
        (["dataset", "check", str(tmp / "none"), *base], ["folder"]),
        (["dataset", "check", str(w["ds"]), "--robot", str(KOCH), "--json"],
         ["--calibration"]),
        (["dataset", "check", str(w["ds"]), *base, "--episode", "4"], ["--episode"]),
        (["dataset", "check", str(w["ds"]), "--robot", str(ROBOT), "--calibration",
          str(w["cal"])], ["waist"]),                                   # joints missing
        (["dataset", "check", str(w["ds"]), *base, "--calibration",
          str(_text(tmp, "c.json", "{"))], ["--calibration"]),
        (["dataset", "import", str(w["ds"]), *base, "--episode", "0", "-o", str(info)],
         ["same file", "info.json"]),
        (["dataset", "import", str(w["ds"]), *base, "--episode", "0", "-o",
          str(w["cal"])], ["same file"]),
        (["dataset", "import", str(w["ds"]), *base, "--episode", "0", "-o",
          str(tmp / "m.txt")], [".toml"]),
        (["dataset", "import", str(w["ds"]), *base, "--episode", "0", "-o",
          str(tmp / "t.toml"), "--fit-tolerance", "nan"], ["--fit-tolerance"]),
    ]


def test_bad_input_to_the_bridges_is_one_line_and_opens_nothing(sandbox, world):
    for argv, needles in ros_cases(world) + dataset_cases(world):
        if "--json" not in argv and argv[0] in ("check", "dataset"):
            argv = argv + ["--json"]
        answer = sandbox.cli(argv, cwd=world["tmp"])
        if not needles:                    # an input whose answer may be 1 or 2
            assert_clean(argv, answer)
            assert not answer["opened"]
            continue
        assert_bad_input(argv, answer, needles)


def test_a_refused_ros_trajectory_touches_no_servo(sandbox, world, tmp_path):
    """Linear points jump in velocity: refused, exit 1, no backend opened, no bag."""
    from test_bridges_ros2 import JOINTS, write_bag

    lin = write_bag(tmp_path / "lin", [(JOINTS, [(int(k * 5e8), [0.1 * k] * 6, [], [])
                                                 for k in range(3)])])
    argv = ["run", str(lin), "--robot", str(ROBOT), "--json", "--bag", str(tmp_path / "b"),
            "--log", str(tmp_path / "l.csv")]
    answer = sandbox.cli(argv, cwd=tmp_path)
    assert answer["rc"] == 1 and not answer["opened"], answer["stderr"]
    assert_clean(argv, answer)
    assert not (tmp_path / "b").exists()


@pytest.mark.realtime
def test_sigterm_during_a_run_with_a_bag_and_a_recording_leaves_both(sandbox, tmp_path):
    """A signal mid-stream: exit 143, the bag and the recording written up to there."""
    import signal
    import threading
    import time

    pidfile = tmp_path / "pid"
    argv = ["run", str(WAVE), "--clock", "realtime", "--json", "--no-plot", "--log",
            str(tmp_path / "l.csv"), "--bag", str(tmp_path / "bag"), "--rerun",
            str(tmp_path / "r.rrd")]

    def kill():
        for _ in range(400):
            if pidfile.exists() and pidfile.read_text().strip():
                break
            time.sleep(0.01)
        time.sleep(1.5)                    # into the stream (6 s of motion)
        os.kill(int(pidfile.read_text()), signal.SIGTERM)

    threading.Thread(target=kill, daemon=True).start()
    answer = sandbox.cli(argv, cwd=tmp_path, pidfile=pidfile, timeout=30)
    assert answer["rc"] == 143, answer["stderr"]
    assert (tmp_path / "bag" / "metadata.yaml").exists() and (tmp_path / "r.rrd").exists()
    from rosbags.highlevel import AnyReader

    with AnyReader([tmp_path / "bag"]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert 0 < counts["/trajgen/commanded"] < 1201
