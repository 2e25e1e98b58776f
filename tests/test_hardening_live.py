"""The hostile corpus of `trajgen live` (issue 19): every flag and file refused before any
port opens (in the sandbox, whose spy sees every backend's open), and real client
processes on each channel (a stdin pipe, a Unix socket, TCP) that stall, flood,
disconnect mid-line and connect twice, with SIGINT / SIGTERM at each phase (the backend's
open, a client connected and not reading, a brake, a followed stream being planned), and
the session's planning process killed, stopped, or outliving a killed session (it must
not).  Each must end within a bounded time
(a hang detector, not a timing target) with the right exit code and the arm at rest,
read from the tick log.
"""

from __future__ import annotations

import json
import math
import os
import re
import select
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

from adversarial.corpus import (ROBOT_FILE, assert_bad_input, children, process_gone,
                               wait_gone)
from trajgen.log import REST, TickLog, load_events
from trajgen.robot import load_robot

ROOT = Path(__file__).resolve().parents[1]
ENV = dict(os.environ, PYTHONPATH=str(ROOT))
ROBOT = load_robot(ROBOT_FILE)
GOAL = [0.6, -0.3, 0.4, 0.2, 0.3, 0.5]
BUSY = {"ok": False, "error": "busy: another client is connected"}
#: a hang detector: every case here ends in a few seconds
ENDS_WITHIN_S = 30


# ---------------------------------------------------------------------------- flags
@pytest.fixture
def served(tmp_path):
    """A Unix socket someone answers on (as another live session would)."""
    folder = Path(tempfile.mkdtemp(dir="/tmp"))
    path = folder / "served.sock"
    server = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    server.bind(str(path))
    server.listen(4)
    yield path
    server.close()
    path.unlink(missing_ok=True)
    folder.rmdir()


BAD_FLAGS = [
    # A2: the flag was refused only after the bus opened and torque was on
    (["--lookahead", "100"], ["--lookahead", "[0, 10]"]),
    (["--lookahead", "nan"], ["--lookahead"]),
    (["--lookahead", "-0.01"], ["--lookahead"]),
    (["--lookahead", "inf"], ["--lookahead"]),
    (["--backend", "dynamixel", "--port", "/dev/ttyNOPE", "--lookahead", "11"],
     ["--lookahead"]),
    # C: a non-ASCII digit was a traceback
    (["--listen", "127.0.0.1:\u00b2"], ["--listen", "TCP port"]),
    (["--listen", "127.0.0.1:\u0663"], ["--listen"]),
    (["--listen", "127.0.0.1:\uff10"], ["--listen"]),
    (["--listen", "127.0.0.1:65536"], ["--listen"]),
    (["--listen", "127.0.0.1:"], ["--listen"]),
    (["--listen", "10.1.2.3:5000"], ["--listen", "this machine only"]),
    (["--listen", "[::1]:5000"], ["--listen"]),
    # C: a socket under a regular file, or on the log, was a traceback
    (["--socket", "FILE/arm.sock"], ["--socket", "FILE", "not a folder"]),
    (["--socket", "same.csv", "--log", "same.csv"], ["--socket", "--log"]),
    (["--socket", "s.events.csv", "--log", "s.csv"], ["--socket", "--log"]),
    (["--socket", "s.partial.csv", "--log", "s.npz"], ["--socket", "--log"]),
    (["--socket", "p.png", "--plot", "p.png"], ["--socket", "--plot"]),
    (["--socket", "v.gif", "--video", "v.gif"], ["--socket", "--video"]),
    (["--socket", "FILE"], ["--socket", "not a socket"]),
    (["--socket", "NODIR/arm.sock"], ["--socket", "does not exist"]),
    (["--socket", "x.sock", "--lookahead", "20"], ["--lookahead"]),
    (["--video", "FILE/v.gif"], ["--video"]),
]


@pytest.mark.parametrize("json_flag", [False, True])
@pytest.mark.parametrize("flags, needles", BAD_FLAGS,
                         ids=[" ".join(f) for f, _ in BAD_FLAGS])
def test_every_flag_and_file_is_checked_before_any_port_opens(sandbox, tmp_path, flags,
                                                              needles, json_flag):
    (tmp_path / "FILE").write_text("a regular file\n")
    argv = ["live", ROBOT_FILE, "--clock", "lockstep", *flags, *(["--json"] if json_flag else [])]
    answer = sandbox.cli(argv, tmp_path)
    assert_bad_input(argv, answer, needles,
                     files_written=[tmp_path / "same.csv", tmp_path / "s.csv",
                                    tmp_path / "x.sock"])
    assert not (tmp_path / "out").exists()                  # no default log either


@pytest.mark.realtime
def test_the_spy_sees_a_realtime_session_start_its_planning_process(sandbox, tmp_path):
    # what makes "nothing opened" above mean no planning process either
    answer = sandbox.cli(["live", ROBOT_FILE, "--clock", "realtime", "--log",
                          tmp_path / "live.csv"], tmp_path)
    assert answer["rc"] == 0, answer["stderr"]
    assert answer["opened"] == ["mujoco", "planning_process"], answer["opened"]


def test_a_socket_another_session_serves_is_not_taken_over(sandbox, tmp_path, served):
    # A5: it unlinked the path and bound its own; now exit 2 naming the path
    argv = ["live", ROBOT_FILE, "--socket", served]
    answer = sandbox.cli(argv, tmp_path)
    assert_bad_input(argv, answer, [str(served), "another live session"])
    assert served.exists()                                  # still the other one's


# ---------------------------------------------------------------------------- sessions
class LiveProcess:
    """`trajgen live` in its own process (bytes on its stdin/stdout); ``started`` once
    its announcement is on stderr."""

    def __init__(self, tmp_path, *args, stdin=subprocess.PIPE, group=False):
        self.log = tmp_path / "live.csv"
        self.stderr_path = tmp_path / "live.err"
        self._err = open(self.stderr_path, "wb")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "trajgen", "live", str(ROBOT_FILE), "--log",
             str(self.log), *map(str, args)], cwd=ROOT, env=ENV, stdin=stdin,
            stdout=subprocess.PIPE, stderr=self._err, start_new_session=group)

    @property
    def stderr(self) -> str:
        return self.stderr_path.read_text()

    def started(self) -> str:
        """Wait for the announcement; the line."""
        end = time.monotonic() + ENDS_WITHIN_S
        while time.monotonic() < end:
            m = re.search(r"trajgen: live on .*", self.stderr)
            if m:
                return m.group(0)
            assert self.proc.poll() is None, self.stderr
            time.sleep(0.05)
        raise AssertionError("the session never started: " + self.stderr)

    def ask(self, obj) -> dict:
        self.proc.stdin.write((json.dumps(obj) + "\n").encode())
        self.proc.stdin.flush()
        return json.loads(self.proc.stdout.readline())

    def flood(self, n: int = 1000) -> None:
        """``n`` state commands, their replies (some 300 KB) left unread."""
        self.proc.stdin.write(b'{"cmd": "state"}\n' * n)
        self.proc.stdin.flush()

    def wait(self) -> int:
        try:
            return self.proc.wait(timeout=ENDS_WITHIN_S)
        finally:
            self.kill()

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
        self._err.close()
        for f in (self.proc.stdin, self.proc.stdout):
            if f is not None:
                f.close()


@pytest.fixture
def live_process():
    made = []

    def start(*args, **kw):
        made.append(LiveProcess(*args, **kw))
        return made[-1]

    yield start
    for p in made:
        p.kill()


def assert_at_rest(log: Path) -> list:
    """The session's tick log ends at rest (settled, the commanded velocity braked to
    zero), its events in tick order; the events."""
    rows = TickLog.load(log)
    assert len(rows["tick"]) > 1
    assert rows["phase"][-1] == REST, rows["phase"][-5:]
    sent = np.isfinite(rows["commanded"]).all(axis=1)       # realtime skips some ticks
    q, t, k = rows["commanded"][sent], rows["scheduled"][sent], rows["tick"][sent]
    # the last step is a braked one: from a velocity of at most max_acceleration x dt
    dt = t[-1] - t[-2]
    last = np.abs(q[-1] - q[-2])
    assert (last <= ROBOT.max_acceleration * dt * dt * 1.05 + 1e-9).all(), last
    # braked, no jump: per tick, across the ticks a loaded machine skipped
    assert (np.abs(np.diff(q, axis=0)) / np.diff(k)[:, None]).max() < 0.05
    events = load_events(log)
    ticks = [e[0] for e in events]
    assert ticks == sorted(ticks)                            # in tick order
    return events


def _moving(p: LiveProcess) -> None:
    assert p.ask({"cmd": "move_to", "positions": GOAL})["ok"]
    assert p.ask({"cmd": "wait", "ticks": 40})["ok"]
    assert p.ask({"cmd": "state"})["moving"]


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_while_the_stdin_client_does_not_read_ends_at_rest(live_process, tmp_path,
                                                                     sig):
    # A3: the session hung in a reply write until the client went away
    p = live_process(tmp_path, "--clock", "lockstep")
    p.started()
    _moving(p)
    p.flood()                                                # stdout's pipe fills up
    time.sleep(0.5)
    p.proc.send_signal(sig)
    assert p.wait() == 128 + sig, p.stderr
    assert f"interrupted by {signal.Signals(sig).name}" in p.stderr
    events = assert_at_rest(p.log)
    assert events[-1][1] == "stop" and events[-1][2]


def test_a_stdin_client_that_does_not_read_is_dropped_and_the_arm_rests(live_process,
                                                                        tmp_path):
    p = live_process(tmp_path, "--clock", "lockstep")
    p.started()
    _moving(p)
    p.flood()
    assert p.wait() == 1, p.stderr                           # its replies were lost
    assert "client on stdin dropped: no reply read for 2 s" in p.stderr
    events = assert_at_rest(p.log)
    kinds = [(e[1], e[2]) for e in events]
    assert kinds[-2:] == [("drop", False), ("stop", True)]


def _connect(where, timeout=ENDS_WITHIN_S):
    end = time.monotonic() + timeout
    while True:
        try:
            if isinstance(where, Path):
                c = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
                c.connect(str(where))
            else:
                c = socket.create_connection(("127.0.0.1", where))
            c.settimeout(ENDS_WITHIN_S)
            return c
        except OSError:
            c.close()
            if time.monotonic() > end:
                raise
            time.sleep(0.05)


def _wait_for(p: LiveProcess, words: str) -> None:
    end = time.monotonic() + ENDS_WITHIN_S
    while words not in p.stderr:
        assert time.monotonic() < end, p.stderr
        time.sleep(0.05)


def _ask(f, obj) -> dict:
    f.write((json.dumps(obj) + "\n").encode())
    f.flush()
    return json.loads(f.readline())


def _channel(p: LiveProcess, kind: str, folder: Path):
    """Where the session listens (a socket path, or the TCP port it announced)."""
    line = p.started()
    if kind == "unix":
        return folder / "arm.sock"
    return int(re.search(r"127\.0\.0\.1:(\d+)", line).group(1))


@pytest.mark.parametrize("kind", ["unix", "tcp"])
def test_socket_clients_busy_flooding_and_leaving_mid_line(live_process, tmp_path, kind):
    folder = Path(tempfile.mkdtemp(dir="/tmp"))
    where = ["--socket", folder / "arm.sock"] if kind == "unix" else ["--listen", "127.0.0.1:0"]
    p = live_process(tmp_path, "--clock", "lockstep", *where, stdin=subprocess.DEVNULL)
    at = _channel(p, kind, folder)
    a = _connect(at)
    fa = a.makefile("rwb")
    assert _ask(fa, {"cmd": "move_to", "positions": GOAL})["ok"]
    assert _ask(fa, {"cmd": "wait", "ticks": 40})["ok"]
    # A5: a second client got no reply at all; now exactly one line, then the end
    with _connect(at) as b, b.makefile("rwb") as fb:
        try:
            b.sendall(b'{"cmd": "stop"}\n')
        except (BrokenPipeError, ConnectionResetError):
            pass                      # told busy and closed before the line went out
        assert json.loads(fb.readline()) == BUSY
        assert fb.readline() == b""
    assert _ask(fa, {"cmd": "state"})["moving"]             # the first is still served
    # A client that floods and never reads is dropped; the arm comes to rest
    try:
        a.sendall(b'{"cmd": "state"}\n' * 20000)          # 6 MB of replies
    except (BrokenPipeError, ConnectionResetError):
        pass                                                 # dropped before the end of it
    _wait_for(p, "dropped")
    # the next client (waiting in the backlog while the arm comes to rest)
    with _connect(at) as c, c.makefile("rwb") as fc:
        state = _ask(fc, {"cmd": "state"})
        assert state["ok"] and not state["moving"], state
        rest = state["commanded"]
        # a line cut by the client's going away is not a command
        fc.write(json.dumps({"cmd": "move_to", "positions": [0.0] * 6}).encode())
        fc.flush()
    fa.close()
    a.close()
    with _connect(at) as d, d.makefile("rwb") as fd:
        state = _ask(fd, {"cmd": "state"})
        np.testing.assert_allclose(state["commanded"], rest, atol=1e-12)
        assert _ask(fd, {"cmd": "quit"})["ok"]
        summary = json.loads(fd.readline())
    assert p.wait() == 0, p.stderr
    ev = summary["events"]
    assert ev["drops"] == 1 and ev["refusals"] == 0
    kinds = [e["kind"] for e in ev["list"]]
    assert kinds == ["move_to", "drop", "stop"], kinds
    assert "more than 1 MiB" in ev["list"][1]["note"] or "2 s" in ev["list"][1]["note"]
    assert_at_rest(p.log)
    if kind == "unix":
        assert not (folder / "arm.sock").exists()
    folder.rmdir()


def test_sigterm_while_a_socket_client_is_connected_and_not_reading(live_process, tmp_path):
    folder = Path(tempfile.mkdtemp(dir="/tmp"))
    p = live_process(tmp_path, "--clock", "lockstep", "--socket", folder / "arm.sock",
                     stdin=subprocess.DEVNULL)
    at = _channel(p, "unix", folder)
    with _connect(at) as a, a.makefile("rwb") as fa:
        assert _ask(fa, {"cmd": "move_to", "positions": GOAL})["ok"]
        assert _ask(fa, {"cmd": "wait", "ticks": 40})["ok"]
        fa.write(b'{"cmd": "state"}\n' * 3000)              # replies left unread
        fa.flush()
        time.sleep(0.3)
        p.proc.send_signal(signal.SIGTERM)
        assert p.wait() == 143, p.stderr
    events = assert_at_rest(p.log)
    assert events[-1][1] == "stop"
    assert not (folder / "arm.sock").exists()
    folder.rmdir()


def test_a_second_signal_during_the_brake_still_ends_at_rest(live_process, tmp_path):
    # (the servo alone: at the shipped limits this move needs more than the waist's
    # 4.1 N m, which the feed-forward would refuse; issue 20 item 4 revisits the limits)
    p = live_process(tmp_path, "--clock", "realtime", "--max-gap", "0.5", "--no-feedforward")
    p.started()
    far = [2.8, -0.3, 0.4, 2.5, 0.3, 2.8]                    # some 1.5 s away
    assert p.ask({"cmd": "move_to", "positions": far})["ok"]
    time.sleep(0.3)                                          # moving, on the wall clock
    assert p.ask({"cmd": "state"})["moving"]
    p.proc.send_signal(signal.SIGTERM)
    time.sleep(0.05)                                         # braking now
    p.proc.send_signal(signal.SIGINT)
    assert p.wait() == 143, p.stderr                         # the first signal's code
    events = assert_at_rest(p.log)
    assert events[-1][1] == "stop"


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_while_the_bus_opens_ends_cleanly_and_removes_the_socket(tmp_path, sig):
    # A pty nobody answers and a 255 ms latency timer: the open lasts long (as in
    # test_hardening_run); the signal comes once the first ping is on the wire.
    folder = Path(tempfile.mkdtemp(dir="/tmp"))
    path = folder / "arm.sock"
    master, slave = os.openpty()
    proc = subprocess.Popen(
        [sys.executable, "-m", "trajgen", "live", str(ROBOT_FILE), "--backend", "dynamixel",
         "--port", os.ttyname(slave), "--latency-timer-ms", "255", "--socket",
         str(path), "--log", str(tmp_path / "live.csv")],
        cwd=ROOT, env=ENV, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True)
    try:
        ready, _, _ = select.select([master], [], [], ENDS_WITHIN_S)
        assert ready, "the backend never wrote to the port"
        os.read(master, 4096)
        assert path.exists()                                 # bound before the open
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=ENDS_WITHIN_S)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        os.close(master)
        os.close(slave)
    assert proc.returncode == 128 + sig, err
    (line,) = out.splitlines()
    summary = json.loads(line)
    assert summary["event"] == "summary" and summary["stopped"] == "signal"
    assert summary["ticks"] == 0 and summary["events"]["list"] == []
    assert not path.exists()
    folder.rmdir()


def test_a_stale_socket_is_replaced(live_process, tmp_path):
    folder = Path(tempfile.mkdtemp(dir="/tmp"))
    path = folder / "arm.sock"
    dead = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    dead.bind(str(path))
    dead.close()                                             # the file stays, nobody listens
    p = live_process(tmp_path, "--clock", "lockstep", "--socket", path,
                     stdin=subprocess.DEVNULL)
    p.started()
    with _connect(path) as c, c.makefile("rwb") as f:
        assert _ask(f, {"cmd": "quit"})["ok"]
    assert p.wait() == 0, p.stderr
    assert not path.exists()
    folder.rmdir()


# ---------------------------------------------------------------------------- planning
def _worker(p: LiveProcess) -> int:
    """The session's planning process."""
    end = time.monotonic() + ENDS_WITHIN_S
    while True:
        found = children(p.proc.pid, b"planning_process")
        if found:
            return found[0]
        assert time.monotonic() < end, "no planning process: " + p.stderr
        time.sleep(0.05)


def _follow(p: LiveProcess, seconds: float, start: int = 0) -> int:
    """Follow a 30 Hz target stream for ``seconds``; every target accepted or refused in
    one line (a plan too slow for the look-ahead may be refused); the next index."""
    i = start
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        target = [g + 0.15 * math.sin(0.2 * i + j) for j, g in enumerate(GOAL)]
        reply = p.ask({"cmd": "follow", "positions": target})
        assert reply["cmd"] == "follow" and (reply["ok"] or reply["error"]), reply
        i += 1
        time.sleep(1 / 30)
    return i


def _quit(p: LiveProcess) -> dict:
    assert p.ask({"cmd": "quit"})["ok"]
    return json.loads(p.proc.stdout.readline())


@pytest.mark.parametrize("how", [signal.SIGKILL, signal.SIGSTOP], ids=["SIGKILL", "SIGSTOP"])
def test_the_planning_process_killed_or_stopped_mid_follow(live_process, tmp_path, how):
    p = live_process(tmp_path, "--clock", "realtime", "--max-gap", "0.5")
    p.started()
    worker = _worker(p)
    i = _follow(p, 1.0)
    os.kill(worker, how)
    try:
        _follow(p, 1.5, i)                          # planned here now
        summary = _quit(p)
        assert p.wait() == 0, p.stderr
    finally:
        if how == signal.SIGSTOP and not process_gone(worker):
            os.kill(worker, signal.SIGCONT)
    assert summary["stopped"] == "done" and summary["ok"]
    planning = summary["planning"]
    assert planning["pid"] == worker and planning["here"] > 0, planning
    # planned here, under the ceiling just below a realtime stream where there is one
    from test_realtime import PERMITTED

    assert summary["scheduling"]["policy"] == ("fifo" if PERMITTED else "normal")
    notes = [e["note"] for e in summary["events"]["list"] if e["kind"] == "planner"]
    if how == signal.SIGKILL:
        assert len(notes) == 1 and "SIGKILL" in notes[0], notes
    else:
        assert all("did not answer within" in n for n in notes), notes
    assert summary["events"]["planner"] == len(notes)
    assert_at_rest(p.log)
    wait_gone(worker, ENDS_WITHIN_S)                # a stopped one is killed at the end


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
@pytest.mark.parametrize("group", [False, True], ids=["session", "process-group"])
def test_a_signal_while_a_followed_stream_is_planned(live_process, tmp_path, sig, group):
    # to the whole process group as a terminal's Ctrl-C: the planning process ignores
    # SIGINT (the session brakes and ends it); SIGTERM ends it too, and the session plans
    # the brake itself
    p = live_process(tmp_path, "--clock", "realtime", "--max-gap", "0.5", group=group)
    p.started()
    worker = _worker(p)
    _follow(p, 1.0)
    target = [g + 0.3 for g in GOAL]
    p.proc.stdin.write((json.dumps({"cmd": "follow", "positions": target}) + "\n").encode())
    p.proc.stdin.flush()                            # the signal while it is planned
    if group:
        os.killpg(p.proc.pid, sig)
    else:
        p.proc.send_signal(sig)
    out, _ = p.proc.communicate(timeout=ENDS_WITHIN_S)
    assert p.proc.returncode == 128 + sig, p.stderr
    assert f"interrupted by {signal.Signals(sig).name}" in p.stderr
    assert "Traceback" not in p.stderr
    summary = json.loads(out.splitlines()[-1])
    assert summary["stopped"] == "signal"
    if sig == signal.SIGINT:                        # the planning process ignored it
        assert summary["events"]["planner"] == 0, summary["events"]
    events = assert_at_rest(p.log)
    assert events[-1][1] == "stop" and events[-1][2]
    wait_gone(worker, ENDS_WITHIN_S)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_a_signal_while_the_planning_process_starts(live_process, tmp_path, sig):
    # the session waits for its worker before the first tick (the worker exists, the
    # session has not announced itself): the wait ends at the signal, the session
    # starts, brakes and exits as for any signal
    p = live_process(tmp_path, "--clock", "realtime")
    worker = _worker(p)
    p.proc.send_signal(sig)
    out, _ = p.proc.communicate(timeout=ENDS_WITHIN_S)
    assert p.proc.returncode == 128 + sig, p.stderr
    assert "Traceback" not in p.stderr and f"interrupted by {signal.Signals(sig).name}" \
        in p.stderr
    assert json.loads(out.splitlines()[-1])["stopped"] == "signal"
    wait_gone(worker, ENDS_WITHIN_S)


def test_sigkill_of_the_session_leaves_no_planning_process(live_process, tmp_path):
    p = live_process(tmp_path, "--clock", "realtime")
    p.started()
    worker = _worker(p)
    _follow(p, 0.5)
    p.proc.kill()
    p.proc.wait(ENDS_WITHIN_S)
    wait_gone(worker, ENDS_WITHIN_S)
