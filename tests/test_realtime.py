"""Realtime scheduling of the streaming thread (issue 19, A4): a realtime live session's
streaming thread asks for SCHED_FIFO where the backend and the system allow it, does
not spin then, its planning process and children keep the normal policy, the commands
of the session run just below it while they hold the interpreter's lock, and a stall
still ends with the arm braked to rest.  Where the system does not permit it (no
privilege, RLIMIT_RTPRIO 0) everything stays at the normal policy and says why.

Whether this machine permits SCHED_FIFO is asked of the kernel by a throwaway thread
(the oracle); the refused case runs in a child that has dropped the privilege, so both
cases run wherever the tests run."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from test_jerk_timing import robot_with_jerk
from test_live_api import Servo, robot3
from trajgen.backends.mujoco import MujocoBackend
from trajgen.live_stream import StreamFault, live
from trajgen.log import LATE, REST, SENT
from trajgen.planning_process import NICE
from trajgen.realtime import PRIORITY, ceiling, realtime_priority
from trajgen.robot import load_robot

ROOT = Path(__file__).resolve().parents[1]
FIFO = os.SCHED_FIFO
RESET = getattr(os, "SCHED_RESET_ON_FORK", 0)


def in_thread(fn):
    """fn() run in a new thread (a thread's policy is its own): what it returned."""
    out = []
    t = threading.Thread(target=lambda: out.append(fn()))
    t.start()
    t.join(20)
    return out[0]


def _try_fifo():
    try:
        os.sched_setscheduler(0, FIFO, os.sched_param(1))
    except PermissionError:
        return False
    return True


#: the oracle: does the kernel let this process put a thread under SCHED_FIFO?
PERMITTED = in_thread(_try_fifo)


def policy_of(tid=0):
    return os.sched_getscheduler(tid) & ~RESET, os.sched_getparam(tid).sched_priority


def test_a_thread_asks_for_fifo_and_nothing_else_gets_it():
    def ask():
        got = realtime_priority()
        child = subprocess.run([sys.executable, "-c",
                                "import os; print(os.sched_getscheduler(0))"],
                               capture_output=True, text=True, timeout=20)
        return got, policy_of(), int(child.stdout)

    got, mine, child = in_thread(ask)
    assert got.realtime == PERMITTED
    if PERMITTED:
        assert got.policy == "fifo" and 1 <= got.priority <= PRIORITY
        assert mine == (FIFO, got.priority)
        assert got.note == f"SCHED_FIFO priority {got.priority}"
    else:
        assert got.priority is None and "not permitted" in got.note
        assert mine == (os.SCHED_OTHER, 0)
    assert child == os.SCHED_OTHER              # reset on fork: a child never inherits it
    assert policy_of() == (os.SCHED_OTHER, 0)   # per thread: this one is untouched


def test_the_ceiling_raises_a_thread_for_the_block_only():
    def run():
        seen = []
        with ceiling(7) as raised:
            seen.append((raised, policy_of()))
        seen.append(policy_of())
        return seen

    (raised, inside), after = in_thread(run)
    assert raised == PERMITTED
    assert inside == ((FIFO, 7) if PERMITTED else (os.SCHED_OTHER, 0))
    assert after == (os.SCHED_OTHER, 0)


@pytest.mark.skipif(not PERMITTED, reason="needs a thread under SCHED_FIFO to start from "
                                          "(the refused case is the child test below)")
def test_the_ceiling_never_lowers_a_thread_already_higher():
    def run():
        os.sched_setscheduler(0, FIFO, os.sched_param(30))
        with ceiling(7) as raised:
            inside = policy_of()
        return raised, inside, policy_of()

    assert in_thread(run) == (False, (FIFO, 30), (FIFO, 30))


CHILD = """
import ctypes, json, os, resource, sys, threading
sys.path.insert(0, sys.argv[1])
from trajgen.realtime import ceiling, realtime_priority
if os.geteuid() == 0:
    os.setgid(65534); os.setuid(65534)          # root without its privilege: nobody
else:
    resource.setrlimit(resource.RLIMIT_RTPRIO, (0, resource.getrlimit(
        resource.RLIMIT_RTPRIO)[1]))
got = realtime_priority()
with ceiling(7) as raised:
    inside = os.sched_getscheduler(0)
print(json.dumps({**got.to_dict(), "raised": raised, "inside": inside,
                  "after": os.sched_getscheduler(0)}))
"""


def test_where_it_is_not_permitted_the_thread_stays_normal_and_says_why():
    out = subprocess.run([sys.executable, "-c", CHILD, str(ROOT)], capture_output=True,
                         text=True, timeout=30, cwd="/")
    assert out.returncode == 0, out.stderr
    got = json.loads(out.stdout)
    assert got["policy"] == "normal" and got["priority"] is None
    assert got["note"].startswith("normal scheduling: SCHED_FIFO not permitted (RLIMIT_RTPRIO")
    assert not got["raised"] and got["inside"] == got["after"] == os.SCHED_OTHER


def spins(monkeypatch):
    """The spin of every wait for a tick of the live streamer, as it calls it."""
    import trajgen.live_stream as ls

    seen = []
    real = ls.wait_until

    def wait_until(deadline, spin, perf, sleep):
        seen.append(spin)
        return real(deadline, spin, perf, sleep)

    monkeypatch.setattr(ls, "wait_until", wait_until)
    return seen


@pytest.fixture
def jerk_robot(tmp_path):
    return load_robot(robot_with_jerk(tmp_path))


COMMANDS = 30


@pytest.mark.realtime          # it times where commands run between ticks
def test_a_realtime_mujoco_session_streams_under_fifo_and_commands_run_between_ticks(
        monkeypatch, jerk_robot):
    robot = jerk_robot
    seen = spins(monkeypatch)
    commands = []
    backend = MujocoBackend(robot, rate_hz=500, clock="realtime")
    mid = 0.5 * (robot.lower + robot.upper)
    with live(backend, robot, max_gap_s=1.0) as arm:
        streamer = arm._streamer
        real_follow = arm.trajectory.follow

        def ahead():
            """s until the tick the stream waits for is due (as a fraction of a period)"""
            due = streamer._t0 + streamer.done * streamer.period
            return (due - time.perf_counter()) / streamer.period

        def follow(*args):                     # the real one, noting how it runs
            commands.append(policy_of())
            starts.append(ahead())
            return real_follow(*args)

        worker_process = arm.trajectory.planning_process
        real_reading = worker_process.before_reading

        def before_reading():
            real_reading()
            readings.append(ahead())

        starts, readings = [], []
        monkeypatch.setattr(arm.trajectory, "follow", follow)
        monkeypatch.setattr(worker_process, "before_reading", before_reading)
        stream = policy_of(streamer._thread.native_id)
        worker = arm.trajectory.planning_process.pid
        worker_policy = os.sched_getscheduler(worker)
        worker_nice = os.getpriority(os.PRIO_PROCESS, worker)
        mine = os.getpriority(os.PRIO_PROCESS, 0)
        # 30 commands: the median of 12 fell to 0.5-0.64 one run in four on a noisy
        # machine (a few commands meeting a stall), the old code's as well as this one's
        for k in range(COMMANDS):
            arm.follow(mid + 0.05 * np.sin(k / 3 + np.arange(6)))
            time.sleep(1 / 30)
        after = policy_of()
    sched = streamer.scheduling
    assert sched.realtime == PERMITTED
    # the planner is niced for the stream to come first, unless the stream's policy puts
    # it first (then a niced planner only answers too late on a busy machine)
    assert worker_policy == os.SCHED_OTHER
    assert worker_nice == (mine if PERMITTED else min(19, mine + NICE))
    assert after == (os.SCHED_OTHER, 0)        # the caller is back to normal
    if PERMITTED:
        assert stream == (FIFO, sched.priority)
        assert set(seen) == {0.0}              # its sleep ends on time: no spin
        # each command ran just below the stream, holding the lock it needs
        assert commands == [(FIFO, sched.priority - 1)] * COMMANDS
        # ... checked and its plan read right after a tick was sent, the stream asleep
        # to its next deadline (at a random instant the median would be ~0.45 period)
        assert len(readings) >= COMMANDS                # a plan made again reads one more
        assert np.median(starts) > 0.65 and np.median(readings) > 0.65, (starts, readings)
    else:
        assert stream == (os.SCHED_OTHER, 0) and set(seen) == {0.001}
        assert commands == [(os.SCHED_OTHER, 0)] * COMMANDS
    assert arm.result.stopped == "done"


@pytest.mark.parametrize("how", ["asked not to", "lockstep", "a backend that polls"])
def test_otherwise_the_stream_keeps_the_normal_policy_and_its_spin(monkeypatch, jerk_robot,
                                                                  how):
    seen = spins(monkeypatch)
    if how == "a backend that polls":
        robot = robot3()
        backend, options = Servo(robot, clock="realtime"), {}
    else:
        robot = jerk_robot
        backend = MujocoBackend(robot, rate_hz=500,
                                clock="lockstep" if how == "lockstep" else "realtime")
        options = {"realtime_priority": False} if how == "asked not to" else {}
    with live(backend, robot, planning_process=False, **options) as arm:
        arm.wait(20)
        stream = policy_of(arm._streamer._thread.native_id)
    sched = arm._streamer.scheduling
    assert stream == (os.SCHED_OTHER, 0) and not sched.realtime
    note = {"asked not to": "realtime priority not asked for",
            "lockstep": "the lockstep clock has no deadlines",
            "a backend that polls": "backend 'servo' does not take realtime priority"}[how]
    assert note in sched.note
    assert set(seen) == (set() if how == "lockstep" else {0.001})


class StallingMujoco(MujocoBackend):
    """The MuJoCo arm on the wall clock whose write number ``at`` (after ``go``) takes
    ``seconds`` of real time: the stream's next tick finds the gap."""

    def __init__(self, robot, at, seconds, **kw):
        super().__init__(robot, **kw)
        self.at, self.seconds, self.count = at, seconds, None
        self.writes = []

    def write(self, positions, velocities=None, offset=None):
        if self.count is not None:
            self.count += 1
            if self.count == self.at:
                time.sleep(self.seconds)
        self.writes.append(np.array(positions))
        return super().write(positions, velocities, offset)


def test_a_stall_of_a_realtime_stream_still_brakes_the_arm_to_rest(jerk_robot):
    robot = jerk_robot
    backend = StallingMujoco(robot, at=100, seconds=0.25, rate_hz=500, clock="realtime")
    mid = 0.5 * (robot.lower + robot.upper)
    with pytest.raises(StreamFault, match="stall"):
        with live(backend, robot) as arm:
            sw = arm.move_to(mid + 0.15 * np.cos(np.arange(6)), duration=3.0)
            backend.count = 0                  # 100 writes after the move started
            arm.wait(1000, timeout=20)
    result = arm.result
    assert result.stopped == "fault" and result.fault.startswith("stall: no setpoint sent")
    assert arm._streamer.scheduling.realtime == PERMITTED
    log = result.log
    n = log.n
    assert log.phase[n - 1] == REST            # braked, then settled
    end = arm.state()
    assert not end.moving and not end.velocity.any()
    kinds = [(e[1], e[2]) for e in arm.events if e[1] != "planner"]
    assert kinds == [("move_to", True), ("stop", True)]
    stop = [e for e in arm.events if e[1] == "stop"][0]
    assert stop[0] > sw.tick and "the stream stopped: stall" in stop[3]
    # braked from what was sent last: the step over the stall is one tick's at most (and
    # every other within its gap's budgets, as the guards hold)
    status = log.status[:n]
    sent = np.flatnonzero((status == SENT) | (status == LATE))
    q, gaps = log.commanded[sent], np.diff(sent)
    budget = robot.max_velocity / 500 * 1.05 + 1e-9
    steps = np.abs(np.diff(q, axis=0))
    assert (steps <= gaps[:, None] * budget).all()
    stall = int(np.argmax(gaps))
    assert gaps[stall] > 0.1 * 500 and (steps[stall] <= budget).all()


@pytest.mark.parametrize("clock", ["realtime", "lockstep"])
def test_a_realtime_stream_runs_with_the_heap_frozen_and_thaws_it_at_the_end(jerk_robot,
                                                                             clock):
    # a full garbage collection of the session's heap took 55-75 ms here: in the
    # streaming thread, up to 15 skipped ticks (trajgen.realtime.frozen_heap)
    import gc

    assert gc.get_freeze_count() == 0
    backend = MujocoBackend(jerk_robot, rate_hz=500, clock=clock)
    # max_gap_s: the point is the freeze, not a stall-free stream on a loaded machine
    with live(backend, jerk_robot, planning_process=False, max_gap_s=1.0) as arm:
        arm.wait(20)
        during = gc.get_freeze_count()
    assert arm.result.stopped == "done"
    if clock == "realtime":
        assert during > 10_000          # the modules, MuJoCo, the model and the session
    else:
        assert during == 0              # no deadlines: nothing changes
    assert gc.get_freeze_count() == 0
