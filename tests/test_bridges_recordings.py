"""`--bag` and `--rerun` on `run`, `live` and `teach` (commands/recordings.py): read back
with the libraries' own readers (rosbags' Reader, the pinned rerun-sdk's RrdReader).

- live: the recording covers the whole session (every switch and refusal an event, each
  accepted change's plan on /trajgen/trajectory), written whole at quit, at a fault and
  at SIGINT / SIGTERM (130 / 143); a bag folder that exists, or an output inside it, is
  bad input before any port opens;
- teach: the keyframes taken are events, the measured curves and the arm on every tick;
- signals at every phase of `run`: before the motion (no bag, no recording, stated),
  during it and during the final write (both written whole, exit 130 / 143), never a
  partial file under the asked name;
- the files appear only once complete (a failed write leaves neither the bag nor its
  staging folder, neither the .rrd nor its .partial), and rerun-sdk is imported by the
  writer's own process, not the command's.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rerun")
pytest.importorskip("rosbags")
from rerun.chunk import RrdReader  # noqa: E402
from rosbags.rosbag2 import Reader  # noqa: E402

from trajgen.cli import main  # noqa: E402
from trajgen.log import LATE, TickLog  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
ROBOT = ROOT / "configs" / "robots" / "wx250s.toml"
OMX = ROOT / "configs" / "robots" / "open_manipulator_x.toml"
WAVE = ROOT / "configs" / "motions" / "wave_hello.toml"
JOINTS = ["waist", "shoulder", "elbow", "forearm_roll", "wrist_angle", "wrist_rotate"]
ENV = dict(os.environ, PYTHONPATH=str(ROOT), MPLBACKEND="Agg")
ENV.pop("DISPLAY", None)


def rrd_contents(path: Path) -> tuple[Counter, list[str]]:
    """(rows per entity, the event texts in order) of a .rrd, by rerun-sdk's reader."""
    rows, events = Counter(), []
    for chunk in RrdReader(str(path)).stream():
        rows[chunk.entity_path] += chunk.num_rows
        if chunk.entity_path == "/events":
            batch = chunk.to_record_batch()
            for name in batch.schema.names:
                if name.endswith(":text"):
                    events += [t for cell in batch.column(name).to_pylist() for t in cell]
    return rows, events


def bag_counts(path: Path) -> dict[str, int]:
    """Messages per topic of a bag folder, every one deserialised by rosbags."""
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    counts: Counter = Counter()
    with Reader(path) as reader:
        for connection, _, raw in reader.messages():
            ts.deserialize_cdr(raw, connection.msgtype)
            counts[connection.topic] += 1
    return dict(counts)


def no_leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(".partial"))


def live_lines(*commands) -> str:
    return "".join(json.dumps(c) + "\n" for c in commands)


ROBOT_HEAD = ROBOT.read_text()[:200]
MOVE = {"cmd": "move_to", "positions": [0.3, -0.2, 0.25, 0, 0.15, 0]}


# ----------------------------------------------------------------------------- live
def test_live_records_the_whole_session_in_the_bag_and_the_recording(tmp_path):
    bag, rrd, log = tmp_path / "session", tmp_path / "session.rrd", tmp_path / "live.csv"
    # the replace back home in 1 s: inside the shipped limits (from MOVE's pose they need
    # at least 0.55 s), so it is the second accepted plan
    lines = live_lines(MOVE, {"cmd": "wait", "ticks": 300},
                       {"cmd": "move_to", "positions": [1, 2]},           # refused
                       {"cmd": "replace", "keyframes": [{"time": 1.0, "positions": [0] * 6}]},
                       {"cmd": "wait", "ticks": 400}, {"cmd": "quit"})
    done = subprocess.run([sys.executable, "-m", "trajgen", "live", str(ROBOT), "--clock",
                           "lockstep", "--log", str(log), "--bag", str(bag), "--rerun",
                           str(rrd)], input=lines, capture_output=True, text=True,
                          env=ENV, cwd=tmp_path, timeout=300)
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout.splitlines()[-1])
    assert summary["files"]["bag"] == str(bag) and summary["files"]["rerun"] == str(rrd)
    ticks = len(TickLog.load(log)["tick"])
    assert bag_counts(bag) == {"/joint_states": ticks, "/trajgen/commanded": ticks,
                               "/trajgen/trajectory": 2}          # the two accepted plans
    rows, events = rrd_contents(rrd)
    for name in JOINTS:
        for curve in ("commanded", "measured", "tolerance/low", "tolerance/high"):
            assert rows[f"/joints/{name}/{curve}"] == ticks, (name, curve)
        assert 0 < rows[f"/joints/{name}/planned"] <= ticks
    assert rows["/arm/bodies"] == ticks and rows["/tool/commanded"] == 1
    assert [e.split(":")[0] for e in events if not e.startswith("phase")] == [
        "move_to", "refused move_to", "replace"]
    assert no_leftovers(tmp_path) == []


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_mid_session_still_writes_both_whole(tmp_path, signum):
    bag, rrd = tmp_path / "b", tmp_path / "r.rrd"
    proc = subprocess.Popen([sys.executable, "-m", "trajgen", "live", str(ROBOT), "--clock",
                             "lockstep", "--log", str(tmp_path / "l.csv"), "--bag", str(bag),
                             "--rerun", str(rrd)], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=ENV, cwd=tmp_path)
    proc.stdin.write(live_lines(MOVE, {"cmd": "wait", "ticks": 200}))
    proc.stdin.flush()
    replies = [json.loads(proc.stdout.readline()) for _ in range(2)]   # the wait is done
    assert [r["cmd"] for r in replies] == ["move_to", "wait"]
    proc.send_signal(signum)                 # stdin stays open: only the signal ends it
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 128 + signum, err
    summary = json.loads(out.splitlines()[-1])
    assert summary["stopped"] == "signal" and set(summary["files"]) >= {"bag", "rerun"}
    ticks = len(TickLog.load(tmp_path / "l.csv")["tick"])
    counts = bag_counts(bag)
    assert counts["/trajgen/commanded"] == ticks and counts["/trajgen/trajectory"] == 1
    rows, events = rrd_contents(rrd)
    assert rows["/joints/waist/measured"] == ticks
    assert events[-1] == f"signal {signal.Signals(signum).name}"
    assert no_leftovers(tmp_path) == []


def test_a_fault_mid_session_is_an_event_and_both_are_written(tmp_path):
    bag, rrd = tmp_path / "b", tmp_path / "r.rrd"
    # a path tolerance no arm meets while moving: the session faults in the move
    done = subprocess.run([sys.executable, "-m", "trajgen", "live", str(ROBOT), "--clock",
                           "lockstep", "--path-tolerance", "1e-9", "--log",
                           str(tmp_path / "l.csv"), "--bag", str(bag), "--rerun", str(rrd)],
                          input=live_lines(MOVE, {"cmd": "wait", "ticks": 300}),
                          capture_output=True, text=True, env=ENV, cwd=tmp_path, timeout=300)
    assert done.returncode == 1, done.stderr
    summary = json.loads(done.stdout.splitlines()[-1])
    assert summary["stopped"] == "fault" and set(summary["files"]) >= {"bag", "rerun"}
    log = TickLog.load(tmp_path / "l.csv")
    sent = int((log["status"] <= LATE).sum())
    assert 0 < sent < len(log["tick"])        # the fault's tick sent nothing
    assert bag_counts(bag)["/trajgen/commanded"] == sent
    rows, events = rrd_contents(rrd)
    assert rows["/joints/waist/commanded"] == sent
    assert events[-1].startswith("fault: ") and "tolerance" in events[-1]


@pytest.mark.parametrize("case", ["bag exists", "log inside the bag", "staging left",
                                  "rrd is a png", "rrd is the robot config"])
def test_live_bad_outputs_are_exit_2_before_any_port_opens(tmp_path, capsys, case):
    bag = tmp_path / "b"
    log = tmp_path / "l.csv"
    extra = ["--bag", str(bag)]
    if case == "bag exists":
        bag.mkdir()
    elif case == "log inside the bag":
        log = bag / "l.csv"
    elif case == "staging left":
        (tmp_path / "b.partial").mkdir()
    elif case == "rrd is a png":
        extra = ["--rerun", str(tmp_path / "r.png")]
    else:                                    # a link to an input: it would be overwritten
        (tmp_path / "r.rrd").symlink_to(ROBOT)
        extra = ["--rerun", str(tmp_path / "r.rrd")]
    # a port that does not exist: reaching the open would be exit 1, not 2
    rc = main(["live", str(ROBOT), "--backend", "dynamixel", "--port", "/dev/nonexistent",
               "--json", "--log", str(log), *extra])
    out = capsys.readouterr().out
    assert rc == 2, out
    assert json.loads(out.splitlines()[-1])["exit_code"] == 2
    assert not log.exists() and not (tmp_path / "r.png").exists()
    assert bag.is_dir() == (case == "bag exists")
    if case == "rrd is the robot config":
        assert "the robot config" in out and ROBOT.read_text().startswith(ROBOT_HEAD)


# ---------------------------------------------------------------------------- teach
def test_teach_records_its_keyframes_as_events(tmp_path):
    rrd = tmp_path / "taught.rrd"
    done = subprocess.run(
        [sys.executable, "-m", "trajgen", "teach", str(OMX), "--emulate", "--clock",
         "lockstep", f"--emulate-arg=--hand={ROOT / 'configs/teach/omx_hand.csv'}",
         "--keys", str(ROOT / "configs/teach/omx_keys.txt"), "--kind", "monotone", "-o",
         str(tmp_path / "taught.toml"), "--rerun", str(rrd)],
        capture_output=True, text=True, env=ENV, cwd=tmp_path, timeout=300)
    assert done.returncode == 0, done.stderr
    ticks = int(done.stdout.split("recorded ")[1].split()[0])
    rows, events = rrd_contents(rrd)
    assert events == [f"keyframe {n} taken" for n in range(1, 5)]
    for name in ("joint1", "joint2", "joint3", "joint4"):
        assert rows[f"/joints/{name}/measured"] == ticks
    assert rows["/arm/bodies"] == ticks and rows["/tool/measured"] == 1


def test_teach_has_no_bag_and_checks_its_recording_at_the_door(tmp_path, capsys):
    out = tmp_path / "t.toml"
    with pytest.raises(SystemExit):          # argparse: teach streams no plan to record
        main(["teach", str(OMX), "-o", str(out), "--bag", str(tmp_path / "b")])
    rc = main(["teach", str(OMX), "--port", "/dev/nonexistent", "-o", str(out),
               "--rerun", str(tmp_path / "x.txt")])
    assert rc == 2 and ".rrd" in capsys.readouterr().err and not out.exists()


# ---------------------------------------------------------------- run: every phase
class Watched:
    """A trajgen process whose stderr lines are collected as they come."""

    def __init__(self, argv, cwd):
        self.proc = subprocess.Popen([sys.executable, "-m", "trajgen", *map(str, argv)],
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                     text=True, env=ENV, cwd=cwd)
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        for line in self.proc.stderr:
            self.lines.append(line)

    def wait_for(self, text: str, timeout: float = 120.0) -> None:
        deadline = time.monotonic() + timeout
        while not any(text in line for line in self.lines):
            assert self.proc.poll() is None, "".join(self.lines)
            assert time.monotonic() < deadline, "".join(self.lines)
            time.sleep(0.002)

    def finish(self) -> tuple[int, str, str]:
        out = self.proc.stdout.read()
        rc = self.proc.wait(timeout=300)
        self._reader.join(timeout=10)
        return rc, out, "".join(self.lines)


def _children(pid: int) -> list[int]:
    try:
        return [int(c) for c in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
    except OSError:
        return []


@pytest.mark.skipif(not Path("/proc/self/task").exists(), reason="reads /proc")
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_before_the_motion_writes_neither_and_says_so(tmp_path, signum):
    from test_emulated import _motion, _robot

    motion = _motion(tmp_path, _robot(tmp_path))
    bag, rrd = tmp_path / "b", tmp_path / "r.rrd"
    # --emulate: the run waits for its emulator's pty, the open, well before a tick
    w = Watched(["run", motion, "--emulate", "--clock", "lockstep", "--no-plot", "--json",
                 "--log", tmp_path / "l.csv", "--bag", bag, "--rerun", rrd], tmp_path)
    deadline = time.monotonic() + 120
    while len(_children(w.proc.pid)) < 2:     # the recording's writer and the emulator
        assert w.proc.poll() is None and time.monotonic() < deadline, "".join(w.lines)
        time.sleep(0.002)
    writer = _children(w.proc.pid)[0]
    # past the fork (a signal in Popen's at-fork handlers is swallowed by logging's
    # _releaseLock: a Python race, not this one), into the wait for the pty
    time.sleep(0.1)
    w.proc.send_signal(signum)
    rc, out, err = w.finish()
    assert rc == 128 + signum, err
    assert "streaming" not in err and "Traceback" not in err
    assert json.loads(out)["files"] == {}
    assert f"no bag written (interrupted by {signal.Signals(signum).name}" in err
    assert "no Rerun recording written" in err
    assert not bag.exists() and not rrd.exists() and no_leftovers(tmp_path) == []
    assert not Path(f"/proc/{writer}").exists() or "Z" in Path(
        f"/proc/{writer}/stat").read_text().rsplit(")", 1)[1].split()[0]


@pytest.mark.parametrize("phase, signum", [("during the motion", signal.SIGINT),
                                           ("during the final write", signal.SIGTERM),
                                           ("during the final write", signal.SIGINT)])
def test_a_signal_during_the_motion_or_the_write_leaves_both_whole(tmp_path, phase, signum):
    bag, rrd, log = tmp_path / "b", tmp_path / "r.rrd", tmp_path / "l.csv"
    # lockstep (a realtime run on a loaded machine may fault on a stall first) at 2000 Hz:
    # the 6 s wave, 12,001 ticks, streams in only 0.2-0.5 s on a quiet machine (a signal
    # 0.2 s after "streaming" could miss it) but writes for a second or two; so the motion
    # phase plays it 10 times slower (--speed 0.1: 60 s, 120,001 ticks, a few seconds of
    # streaming, of which the signal leaves only the first part to write)
    argv = ["--clock", "lockstep", "--rate", "2000"]
    ticks_whole = 12001
    if phase == "during the motion":
        argv, ticks_whole = argv + ["--speed", "0.1"], 120001
    wait = "streaming" if phase == "during the motion" else "writing the bag"
    w = Watched(["run", WAVE, *argv, "--no-plot", "--json", "--log", log, "--bag", bag,
                 "--rerun", rrd], tmp_path)
    w.wait_for(wait)
    if phase == "during the motion":
        time.sleep(0.2)
    w.proc.send_signal(signum)
    rc, out, err = w.finish()
    assert rc == 128 + signum, err
    summary = json.loads(out)
    assert summary["stopped"] == "signal" and summary["signal"] == signal.Signals(signum).name
    assert set(summary["files"]) >= {"log", "bag", "rerun"}
    ticks = len(TickLog.load(log)["tick"])
    assert f"streaming {ticks_whole} ticks" in err
    if phase == "during the motion":
        assert ticks < ticks_whole - 1        # cut short
    counts = bag_counts(bag)
    assert counts["/joint_states"] == counts["/trajgen/commanded"] == ticks
    assert counts["/trajgen/trajectory"] == 1
    rows, events = rrd_contents(rrd)
    assert rows["/joints/waist/commanded"] == ticks and rows["/arm/links"] == ticks
    if phase == "during the motion":
        assert events[-1] == f"signal {signal.Signals(signum).name}"
    assert no_leftovers(tmp_path) == []


# ------------------------------------------------------------- whole files or none
def test_a_bag_that_fails_midway_leaves_no_folder(tmp_path):
    from trajgen.bridges import ros2

    folder = tmp_path / "bag"
    with pytest.raises(Exception):
        # the second message is no JointState: serialising it fails after the first
        ros2.write_bag(folder, [("/x", ros2.JOINT_STATE, [(0, _state()), (1, object())])])
    assert not folder.exists() and not ros2.staging_folder(folder).exists()
    ros2.write_bag(folder, [("/x", ros2.JOINT_STATE, [(0, _state())])])
    assert bag_counts(folder) == {"/x": 1} and no_leftovers(tmp_path) == []


def _state():
    from trajgen.bridges import ros2

    ts = ros2._typestore()
    return ts.types[ros2.JOINT_STATE](header=ros2._header(ts, 0), name=["a"],
                                      position=np.zeros(1), velocity=np.zeros(0),
                                      effort=np.zeros(0))


def test_a_recording_that_fails_midway_leaves_no_file(tmp_path):
    from trajgen.bridges.rerun import partial_path, teach_columns, write_columns

    cols = teach_columns(["a"], 100.0, np.arange(5) / 100.0, np.zeros((5, 1)))
    bad = dict(cols, tool=[("tool/measured", np.zeros((3, 2)))])   # not 3D points
    path = tmp_path / "x.rrd"
    with pytest.raises(Exception):
        write_columns(path, bad)
    assert not path.exists() and not partial_path(path).exists()
    write_columns(path, cols)
    assert rrd_contents(path)[0]["/joints/a/measured"] == 5
    assert no_leftovers(tmp_path) == []


def test_rerun_sdk_is_imported_by_the_writer_not_the_command(tmp_path):
    # the command's process streams and writes its log without rerun-sdk: the writer's
    # child imports it meanwhile (it would add its import to every --rerun run)
    code = ("import sys; from trajgen.cli import main; "
            f"rc = main(['run', {str(WAVE)!r}, '--no-plot', '--quiet', '--log', "
            f"{str(tmp_path / 'l.csv')!r}, '--rerun', {str(tmp_path / 'r.rrd')!r}]); "
            "print(rc, 'rerun' in sys.modules, 'rerun_bindings' in sys.modules)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=ENV, cwd=tmp_path, timeout=300)
    assert done.stdout.split()[-3:] == ["0", "False", "False"], done.stderr
    assert rrd_contents(tmp_path / "r.rrd")[0]["/joints/waist/planned"] > 0


def test_the_writer_process_writes_and_one_that_died_is_done_without(tmp_path):
    from trajgen.bridges.rerun import partial_path, teach_columns
    from trajgen.bridges.rerun_process import RecordingFailed, RecordingProcess

    cols = teach_columns(["a", "b"], 100.0, np.arange(50) / 100.0, np.zeros((50, 2)),
                         [(10, "keyframe 1 taken")])
    writer = RecordingProcess().start()
    pid = writer.proc.pid
    assert writer.write(tmp_path / "one.rrd", cols) == tmp_path / "one.rrd"
    assert not Path(f"/proc/{pid}").exists()          # done, and reaped
    rows, events = rrd_contents(tmp_path / "one.rrd")
    assert rows["/joints/b/measured"] == 50 and events == ["keyframe 1 taken"]
    # killed before its work: the recording is written in this process instead
    writer = RecordingProcess().start()
    writer.proc.kill()
    writer.proc.wait()
    assert writer.write(tmp_path / "two.rrd", cols) == tmp_path / "two.rrd"
    assert rrd_contents(tmp_path / "two.rrd")[0]["/joints/a/measured"] == 50
    # what it cannot write is its one line back, and no file is left
    writer = RecordingProcess().start()
    bad = dict(cols, tool=[("tool/measured", np.zeros((3, 2)))])
    with pytest.raises(RecordingFailed, match="3D"):
        writer.write(tmp_path / "three.rrd", bad)
    assert not (tmp_path / "three.rrd").exists()
    assert not partial_path(tmp_path / "three.rrd").exists()
    # unused: ended
    writer = RecordingProcess().start()
    proc = writer.proc
    writer.close()
    assert proc.returncode is not None


def test_the_writer_starts_before_the_command_loads_and_ends_when_unused(tmp_path,
                                                                         monkeypatch):
    # started as the command line is read, before the verb's modules (numpy, MuJoCo):
    # its import overlaps the command's own
    code = ("import sys; import trajgen.bridges.rerun_process as rp; seen = []\n"
            "spawn = rp.RecordingProcess._spawn\n"
            "def spawned(self):\n"
            "    seen.append('numpy' in sys.modules); return spawn(self)\n"
            "rp.RecordingProcess._spawn = spawned\n"
            "from trajgen.cli import main\n"
            f"rc = main(['run', {str(WAVE)!r}, '--no-plot', '--quiet', '--log', "
            f"{str(tmp_path / 'l.csv')!r}, '--rerun', {str(tmp_path / 'r.rrd')!r}])\n"
            "print(rc, seen)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=ENV, cwd=tmp_path, timeout=300)
    assert done.stdout.split("\n")[-2] == "0 [False]", done.stderr
    assert rrd_contents(tmp_path / "r.rrd")[0]["/joints/waist/planned"] > 0
    # a command that ends before its recording (bad input) ends the writer too
    from trajgen.bridges import rerun_process

    started = []
    spawn = rerun_process.RecordingProcess._spawn

    def spawned(self):
        started.append(spawn(self).proc)
        return self

    monkeypatch.setattr(rerun_process.RecordingProcess, "_spawn", spawned)
    assert main(["run", str(WAVE), "--no-plot", "--rerun", str(tmp_path / "x.png")]) == 2
    assert len(started) == 1 and started[0].poll() is not None
    assert rerun_process._early is None


def test_on_the_realtime_clock_every_thread_of_the_writer_is_niced():
    # Linux's nice is per thread, and the writer is alone in its session (its own
    # autogroup where Linux groups by session): both are lowered, for the stream's sake
    from trajgen.bridges import rerun_process

    mine = os.getpriority(os.PRIO_PROCESS, 0)
    with rerun_process.early(["run", "m.toml", "--rerun", "x.rrd"]):
        child = rerun_process._early.proc
        writer = rerun_process.RecordingProcess().start(nice=True)
        assert writer.proc is child                  # the early one, taken over
    try:
        assert child.poll() is None                  # not ended with the early start
        for _ in range(2):
            tids = [int(t) for t in os.listdir(f"/proc/{child.pid}/task")]
            assert [os.getpriority(os.PRIO_PROCESS, t) for t in tids] == (
                [min(19, mine + rerun_process.REALTIME_NICE)] * len(tids))
            time.sleep(0.5)                          # and the threads started since
        group = Path(f"/proc/{child.pid}/autogroup")
        if group.exists():
            assert group.read_text().split()[-1] == str(rerun_process.REALTIME_NICE)
    finally:
        writer.close()
    assert child.returncode is not None
