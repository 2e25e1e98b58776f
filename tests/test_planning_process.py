"""The planning process (issue 19, A4): a live trajectory's changes planned and proven in
a worker process give the same plans, bit for bit, as planning in the streaming process;
realtime sessions plan there (the worker's CPU time grows, the session's own planner
calls stay at zero); a worker that dies, stalls or cannot start makes the change planned
in this process instead, an event, never a hang; the worker ends with the session on
every path, and with its parent when that is killed."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from adversarial.corpus import process_gone, wait_gone
from test_jerk_timing import robot_with_jerk
from test_live_api import Servo, robot3
from trajgen.errors import InputError
from trajgen.live import PLANNER, LiveTrajectory, Refused
from trajgen.live_stream import StreamFault, live
from trajgen.planning_process import PlanningProcess, Unavailable
from trajgen.robot import Robot, load_robot

ROOT = Path(__file__).resolve().parents[1]
RATE = 200.0
#: a hang detector, not a timing target
WITHIN_S = 20.0


def plain_robot():
    return Robot.from_limits([f"j{i}" for i in range(6)], -3.0, 3.0,
                             [2.0, 1.5, 3.0, 2.5, 1.0, 2.0], [8.0, 5.0, 12.0, 6.0, 4.0, 10.0],
                             rate_hz=RATE)


@pytest.fixture(params=["plain", "jerk"])
def robot(request, tmp_path):
    return plain_robot() if request.param == "plain" else load_robot(robot_with_jerk(tmp_path))


def scenario(lt: LiveTrajectory, between=None) -> list:
    """Every kind of change on a lockstep timeline, a refused one among them, and the
    setpoints of every tick: what it returned and streamed, to compare bit for bit.
    ``between(i)`` runs before change i."""
    rng = np.random.default_rng(7)
    mid, half = 0.5 * (lt.lower + lt.upper), 0.2 * (lt.upper - lt.lower)

    def q():
        return rng.uniform(mid - half, mid + half)

    changes = [
        lambda: lt.move_to(q()),
        lambda: lt.replace([(None, q()), (None, q())]),
        lambda: lt.replace([(0.8, q()), (1.9, q())]),
        lambda: lt.append([(None, q())]),
        lambda: lt.move_to(q(), duration=0.01),                      # refused: too short
        lambda: lt.move_to({lt.joint_names[0]: float(mid[0])}),
    ]
    changes += [lambda i=i: lt.follow(mid + half * np.sin(0.4 * i + np.arange(lt.J)),
                                      stamp=i / 30.0) for i in range(12)]
    changes += [lambda: lt.follow(q()), lambda: lt.stop()]
    out, k = [], 0
    for i, change in enumerate(changes):
        if between is not None:
            between(i)
        try:
            out.append(change().to_dict())
        except (Refused, InputError) as exc:
            out.append((type(exc).__name__, str(exc)))
        for _ in range(7 if i >= 6 else 25):
            s = lt.setpoint(k)
            out.append(np.concatenate([s.position, s.velocity, s.acceleration]))
            k += 1
    while lt.moving and k < 20 * RATE:
        s = lt.setpoint(k)
        out.append(np.concatenate([s.position, s.velocity, s.acceleration]))
        k += 1
    return out


def assert_same(a: list, b: list) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b):
        if isinstance(x, np.ndarray):
            assert np.array_equal(x, y)              # bit for bit, not approximately
        else:
            assert x == y


def with_worker(robot, **options) -> LiveTrajectory:
    lt = LiveTrajectory(robot, RATE, 0.5 * (robot.lower + robot.upper))
    assert lt.start_planning_process(**options).wait_ready(WITHIN_S)
    return lt


def test_planned_in_the_process_the_plans_are_the_same_bit_for_bit(robot):
    here = LiveTrajectory(robot, RATE, 0.5 * (robot.lower + robot.upper))
    there = with_worker(robot)
    try:
        expected = scenario(here)
        assert_same(scenario(there), expected)
        assert any(isinstance(x, tuple) for x in expected)          # a refusal among them
        calls = there.plan_calls
        assert calls["process"] >= 18 and calls["here"] == 0 and calls["brakes"] == 1
        assert here.plan_calls["process"] == 0 and here.plan_calls["here"] >= 18
        assert there.planning_process.cpu_s > 0.0
        assert there.events == here.events                        # no planner event
    finally:
        there.close()
    wait_gone(there.planning_process.pid)


def test_a_worker_killed_mid_session_is_replaced_by_planning_here(robot):
    here = LiveTrajectory(robot, RATE, 0.5 * (robot.lower + robot.upper))
    there = with_worker(robot)
    pid = there.planning_process.pid

    def kill(i):
        if i == 4:
            os.kill(pid, signal.SIGKILL)
    try:
        assert_same(scenario(there, kill), scenario(here))
    finally:
        there.close()
    planner = [e for e in there.events if e[1] == PLANNER]
    assert len(planner) == 1 and not planner[0][2]
    assert "killed by SIGKILL" in planner[0][3] and "planning in this process" in planner[0][3]
    assert there.plan_calls["process"] >= 4 and there.plan_calls["here"] >= 14
    assert [e for e in there.events if e[1] != PLANNER] == here.events


def test_a_stalled_worker_times_out_then_is_used_again_once_it_answers():
    robot = plain_robot()
    here = LiveTrajectory(robot, RATE, np.zeros(6))
    there = with_worker(robot, timeout_s=0.3)
    pid = there.planning_process.pid

    def stall(i):
        if i == 2:
            os.kill(pid, signal.SIGSTOP)
        if i == 4:
            os.kill(pid, signal.SIGCONT)
            # its late answer comes (not before the next call, on a loaded machine)
            assert there.planning_process.wait_answering(WITHIN_S)
    try:
        t0 = time.monotonic()
        assert_same(scenario(there, stall), scenario(here))
        assert time.monotonic() - t0 < WITHIN_S
    finally:
        os.kill(pid, signal.SIGCONT)
        there.close()
    notes = [(e[2], e[3]) for e in there.events if e[1] == PLANNER]
    assert [ok for ok, _ in notes] == [False, True], notes
    assert "did not answer within 0.3 s" in notes[0][1] and "answers again" in notes[1][1]
    assert there.plan_calls["here"] == 2                # changes 2 and 3
    assert there.plan_calls["process"] >= 16


class Napper:
    """A planner for the worker: ``nap`` sleeps, ``echo`` returns its argument."""

    def __init__(self, tag):
        self.tag = tag

    def nap(self, seconds):
        time.sleep(seconds)
        return self.tag

    def echo(self, x):
        return x

    def bad(self):
        raise InputError("not a nap", key="seconds", value=-1, expected="> 0")

    def broken(self):
        raise ZeroDivisionError("a bug")

    def unpicklable(self):
        return threading.Lock()


def failing_factory():
    raise RuntimeError("no planner today")


def test_the_worker_answers_raises_and_reports_what_it_cannot_send():
    events = []
    with PlanningProcess(Napper, ("napper",), notify=lambda *e: events.append(e)) as w:
        assert w.wait_ready(WITHIN_S)
        assert w.call("nap", 0.0) == "napper"
        big = np.arange(300_000, dtype=float)           # more than a socket buffer holds
        assert np.array_equal(w.call("echo", big), big)
        with pytest.raises(InputError, match="seconds = -1: not a nap"):
            w.call("bad")
        with pytest.raises(Unavailable, match="failed: ZeroDivisionError: a bug"):
            w.call("broken")
        with pytest.raises(Unavailable, match="cannot be pickled"):
            w.call("unpicklable")
        with pytest.raises(Unavailable, match="cannot be sent"):
            w.call("echo", lambda: 0)
        os.kill(w.pid, signal.SIGINT)                   # Ctrl-C is the caller's to handle
        assert w.call("echo", 3) == 3
        assert w.answered == 6
    wait_gone(w.pid)
    assert events == []


def test_a_worker_that_cannot_start_says_so_once():
    events = []
    w = PlanningProcess(failing_factory, notify=lambda *e: events.append(e))
    assert not w.wait_ready(WITHIN_S)
    with pytest.raises(Unavailable, match="could not start: RuntimeError: no planner today"):
        w.call("echo", 1)
    with pytest.raises(Unavailable):
        w.call("echo", 1)
    w.close()
    assert events == [(False, "the planning process could not start: RuntimeError: "
                              "no planner today")]


def test_a_worker_killed_during_a_call_is_noticed_at_once_not_at_the_timeout():
    events = []
    w = PlanningProcess(Napper, ("x",), timeout_s=60.0, notify=lambda *e: events.append(e))
    assert w.wait_ready(WITHIN_S)
    threading.Timer(0.3, os.kill, (w.pid, signal.SIGKILL)).start()
    t0 = time.monotonic()
    with pytest.raises(Unavailable, match="killed by SIGKILL"):
        w.call("nap", 30.0)
    assert time.monotonic() - t0 < WITHIN_S
    with pytest.raises(Unavailable, match="killed by SIGKILL"):
        w.call("echo", 1)                               # and stays so, quietly
    w.close()
    assert len(events) == 1 and "killed by SIGKILL" in events[0][1]


def test_close_ends_a_stopped_worker_and_a_waiting_call():
    w = PlanningProcess(Napper, ("x",), timeout_s=60.0)
    assert w.wait_ready(WITHIN_S)
    os.kill(w.pid, signal.SIGSTOP)
    caught = []
    t = threading.Thread(target=lambda: caught.append(pytest.raises(Unavailable, w.call,
                                                                    "echo", 1)))
    t.start()
    time.sleep(0.2)
    w.close()
    t.join(WITHIN_S)
    assert not t.is_alive() and caught
    wait_gone(w.pid)


KILLED_PARENT = """
import sys, time
sys.path[:0] = [{root!r}, {tests!r}]
from test_planning_process import Napper
from trajgen.planning_process import PlanningProcess
w = PlanningProcess(Napper, ("x",))
assert w.wait_ready(20)
print(w.pid, flush=True)
w.call("nap", 1.0) if sys.argv[1] == "busy" else None
time.sleep(60)
"""


@pytest.mark.parametrize("busy", ["idle", "busy"])
def test_sigkill_of_the_parent_leaves_no_worker_behind(busy):
    code = KILLED_PARENT.format(root=str(ROOT), tests=str(ROOT / "tests"))
    parent = subprocess.Popen([sys.executable, "-c", code, busy], stdout=subprocess.PIPE,
                              text=True)
    try:
        pid = int(parent.stdout.readline())
        assert not process_gone(pid)
        time.sleep(0.3)                 # busy: killed in the middle of the call
        parent.kill()
        parent.wait(WITHIN_S)
        wait_gone(pid)                 # busy: once its call is done (its parent gone)
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait()
        parent.stdout.close()


# ---------------------------------------------------------------------------- sessions
def _follow_for(arm, n, robot):
    mid = 0.5 * (robot.lower + robot.upper)
    for i in range(n):
        arm.follow(mid + 0.1 * np.sin(0.3 * i + np.arange(robot.n_joints)))
        time.sleep(1 / 30)


@pytest.mark.realtime
def test_a_realtime_session_plans_in_its_planning_process():
    robot = robot3()
    with live(Servo(robot, clock="realtime"), robot) as arm:
        worker = arm.trajectory.planning_process
        assert worker is not None and worker.wait_ready(WITHIN_S)
        _follow_for(arm, 15, robot)
        assert worker.cpu_s > 0.0
    calls = arm.trajectory.plan_calls
    assert calls["process"] >= 15 and calls["here"] == 0
    assert arm.result.stopped == "done"
    assert not [e for e in arm.events if e[1] == PLANNER]
    wait_gone(worker.pid)                                  # ended with the session


def test_a_lockstep_session_plans_here():
    robot = robot3()
    with live(Servo(robot), robot) as arm:
        arm.move_to([0.5, 0.2, -0.3])
        arm.wait_until_rest()
    assert arm.trajectory.planning_process is None
    assert arm.trajectory.plan_calls["here"] == 1


def test_the_worker_killed_mid_session_the_session_goes_on_and_ends_at_rest():
    robot = robot3()
    with live(Servo(robot, clock="realtime"), robot) as arm:
        worker = arm.trajectory.planning_process
        assert worker.wait_ready(WITHIN_S)
        _follow_for(arm, 5, robot)
        os.kill(worker.pid, signal.SIGKILL)
        _follow_for(arm, 5, robot)
        arm.move_to([0.5, 0.2, -0.3])
        arm.wait_until_rest()
        assert arm.at_rest
    calls = arm.trajectory.plan_calls
    assert calls["process"] >= 5 and calls["here"] >= 6
    planner = [e for e in arm.events if e[1] == PLANNER]
    assert len(planner) == 1 and "killed by SIGKILL" in planner[0][3]
    assert arm.result.stopped == "done"
    wait_gone(worker.pid)


def test_a_session_that_faults_ends_its_planning_process():
    robot = robot3()
    backend = Servo(robot, clock="realtime", fail_at=40)
    with pytest.raises(StreamFault):
        with live(backend, robot) as arm:
            worker = arm.trajectory.planning_process
            arm.move_to([0.5, 0.2, -0.3])
            arm.wait(100)
    wait_gone(worker.pid)


def test_a_bad_planning_process_flag_is_refused_before_the_backend_opens():
    robot = robot3()

    class Counted(Servo):
        opened = 0

        def open(self):
            Counted.opened += 1
            super().open()

    for bad in ("yes", 1, None.__class__):
        with pytest.raises(InputError, match="planning_process"):
            with live(Counted(robot, clock="realtime"), robot, planning_process=bad):
                pass
    assert Counted.opened == 0


def test_no_interpreter_to_start_plans_here_and_says_so(monkeypatch):
    robot = plain_robot()
    monkeypatch.setattr(sys, "executable", str(ROOT / "no-such-python"))
    here = LiveTrajectory(robot, RATE, np.zeros(6))
    there = LiveTrajectory(robot, RATE, np.zeros(6))
    assert not there.start_planning_process().wait_ready(1.0)
    assert_same(scenario(there), scenario(here))
    (event,) = [e for e in there.events if e[1] == PLANNER]
    assert not event[2] and "could not start: No such file or directory" in event[3]
    assert there.plan_calls["process"] == 0 and there.plan_calls["here"] >= 18
    there.close()


def test_the_worker_yields_the_cpus_to_its_caller():
    from trajgen.planning_process import NICE

    with PlanningProcess(Napper, ("x",)) as w:
        assert w.wait_ready(WITHIN_S)
        # a session of its own: where Linux groups processes by session for the CPU
        # (autogroup) the worker's time is not taken from the caller's group
        assert os.getsid(w.pid) == w.pid != os.getsid(0)
        mine = os.getpriority(os.PRIO_PROCESS, 0)
        assert os.getpriority(os.PRIO_PROCESS, w.pid) == min(19, mine + NICE)
        group = Path(f"/proc/{w.pid}/autogroup")
        if group.exists():
            assert group.read_text().split()[-1] == str(NICE)


def test_a_worker_found_dead_when_a_call_is_sent_says_how_it_ended():
    events = []
    w = PlanningProcess(Napper, ("x",), notify=lambda *e: events.append(e))
    assert w.wait_ready(WITHIN_S)
    os.kill(w.pid, signal.SIGKILL)
    wait_gone(w.pid)                                  # its end of the socket is closed
    with pytest.raises(Unavailable, match="killed by SIGKILL"):
        w.call("echo", np.zeros(100_000))             # the send meets the closed socket
    w.close()
    assert len(events) == 1 and "killed by SIGKILL" in events[0][1], events
