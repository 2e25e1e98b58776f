"""The fixed-rate streamer against a small recording backend (no physics needed here).

The physics runs (MuJoCo tracking, move-to-start on the simulated arm, the CLI under
SIGINT) are in test_stream_mujoco.py.
"""

from __future__ import annotations

import math
import os
import signal
import time

import numpy as np
import pytest

import trajgen
from trajgen.backends.base import OK, Backend, JointState, fault
from trajgen.errors import CheckFailed, InputError
from trajgen.log import FAULT, LATE, MOTION, MOVE_TO_START, SENT, SKIPPED, TickLog
from trajgen.stream import Streamer
from trajgen.timing import rest_to_rest_duration

NAMES = ("a", "b", "c")
ROBOT = trajgen.Robot.from_limits(NAMES, lower=-2.0, upper=2.0, max_velocity=[2.0, 2.0, 3.0],
                                  max_acceleration=8.0, name="three")


class FakeClock:
    """A deterministic stand-in for the ``time`` module in the streamer's realtime path.

    ``sleep`` advances it by exactly the time asked and every reading by 1 us (so the
    streamer's final spin ends).  Tests of the skip/late logic use it because the shared
    machine stalls the real clock for tens of milliseconds at random, which skips ticks
    the test did not plan.
    """

    def __init__(self):
        self.now = 100.0

    def perf_counter(self):
        self.now += 1e-6
        return self.now

    def sleep(self, seconds):
        self.now += max(0.0, seconds)


@pytest.fixture
def fake_clock(monkeypatch):
    clock = FakeClock()
    monkeypatch.setattr("trajgen.stream.time", clock)
    return clock


class Recorder(Backend):
    """A perfect servo: read() returns the last setpoint; every write is recorded."""

    name = "recorder"
    clocks = ("lockstep", "realtime")

    def __init__(self, robot, *, rate_hz, clock=None, stop_policy="hold", start=None,
                 stall=None, timer=time):
        super().__init__(robot, rate_hz=rate_hz, clock=clock, stop_policy=stop_policy)
        self.q = np.zeros(self.n_joints) if start is None else np.asarray(start, float)
        self.stall = stall or {}        # write index -> seconds the write blocks
        self.timer = timer              # the time module, or a FakeClock
        self.writes, self.write_times, self.stops = [], [], []

    def open(self):
        self.is_open = True

    def close(self):
        self.is_open = False

    def read(self):
        return JointState(self.q.copy(), None, self.timer.perf_counter())

    def write(self, positions, velocities=None):
        self.write_times.append(self.timer.perf_counter())
        self.writes.append(np.array(positions))
        self.q = np.array(positions)
        delay = self.stall.get(len(self.writes) - 1)
        if delay:
            self.timer.sleep(delay)
        return OK

    def stop(self, policy=None):
        self.stops.append(policy or self.stop_policy)
        return OK


def wave(duration=4.0, amplitude=0.4):
    """A clean 3-joint cubic trajectory from rest at zero."""
    t = np.linspace(0.0, duration, 5)
    q = amplitude * np.array([[0, 0, 0], [1, -1, 0.5], [0, 0.5, 1], [-1, 1, 0.5], [0, 0, 0]])
    return trajgen.catmull_rom(t, q, joint_names=list(NAMES))


def report(traj):
    return trajgen.check_overshoot(traj, ROBOT.lower, ROBOT.upper, ROBOT.max_velocity,
                                   ROBOT.max_acceleration)


def test_the_test_trajectories_are_clean():
    for traj in (wave(), wave(1.0, 0.05), wave(0.8, 0.03)):
        assert not report(traj).hard


def stepped(at=0.5, jump=0.3, joint=1, duration=1.0, base=(0.0, 0.0, 0.0)):
    """A deliberately bad setpoint stream: at rest at ``base``, then a jump of ``jump``
    rad of one joint at ``at`` s: a PiecewiseCubic may hold segments that do not join,
    and no check kind looks for a position step: only the streamer's guard stops it."""
    coeffs = np.zeros((2, 4, 3))
    coeffs[:, 0] = base
    coeffs[1, 0, joint] += jump
    return trajgen.PiecewiseCubic([0.0, at, duration], coeffs, joint_names=NAMES)


def unchecked(traj):
    """A report that looked for nothing but velocity jumps (none in a stepped stream)."""
    return trajgen.check_trajectory(traj, brackets=False)


def test_one_log_row_per_tick_on_the_tick_schedule(tmp_path):
    traj = wave()
    arm = Recorder(ROBOT, rate_hz=250, clock="lockstep")
    with arm:
        result = Streamer(arm, ROBOT).run(traj, report(traj), log_path=tmp_path / "log.npz")
        assert arm.stops == ["hold"]           # the streamer stops; so does the with-exit
    n = int(np.floor(traj.duration * 250 + 1e-9)) + 1
    rows = result.log.rows()
    assert result.stopped == "done" and result.fault is None
    assert result.stats.ticks == len(arm.writes) == len(rows["tick"]) == n
    assert np.array_equal(rows["tick"], np.arange(n))
    assert np.allclose(rows["scheduled"], np.arange(n) / 250)
    # Sample k is q(k / rate): the setpoint is a function of the tick index only.
    assert np.allclose(np.array(arm.writes), traj(np.arange(n) / 250))
    assert (rows["status"] == SENT).all() and (rows["phase"] == MOTION).all()


def test_the_last_setpoint_is_the_end_of_the_motion_off_the_tick_grid():
    # 1.003 s at 100 Hz: tick 100 is at 1.0 s, 3 ms short of the end; the streamer adds the
    # end itself as tick 101 (a step shorter than a period) instead of stopping short.
    t = [0.0, 0.5, 1.003]
    traj = trajgen.catmull_rom(t, [[0, 0, 0], [0.3, 0.2, 0.1], [0.5, 0.4, 0.2]],
                               joint_names=list(NAMES))
    assert not report(traj).hard
    arm = Recorder(ROBOT, rate_hz=100, clock="lockstep")
    with arm:
        result = Streamer(arm, ROBOT).run(traj, report(traj))
    assert result.stopped == "done" and len(arm.writes) == result.log.n == 102
    assert not np.allclose(traj(1.0), traj(1.003))     # the last tick really moves
    assert np.allclose(arm.writes[-1], traj(1.003), rtol=0, atol=1e-12)
    assert np.allclose(np.array(arm.writes[:-1]), traj(np.arange(101) / 100))


@pytest.mark.parametrize("suffix", [".csv", ".npz"])
def test_log_round_trips(tmp_path, suffix):
    arm = Recorder(ROBOT, rate_hz=100, clock="lockstep")
    with arm:
        result = Streamer(arm, ROBOT).run(wave(), report(wave()), log_path=tmp_path / f"log{suffix}")
    back = TickLog.load(result.log_path)
    rows = result.log.rows()
    assert len(back["tick"]) == result.log.n == 401
    for key in ("scheduled", "commanded", "measured"):
        assert np.allclose(back[key], rows[key], atol=1e-6)
    assert list(back["joint_names"]) == list(NAMES)


@pytest.mark.parametrize("suffix", [".csv", ".npz"])
def test_a_log_without_rows_round_trips(tmp_path, suffix):
    # A run refused before its first tick still writes its (empty) log; the CSV one could
    # not be read back (IndexError).
    arm = Recorder(ROBOT, rate_hz=200, clock="lockstep", start=[0.5, 0, 0])
    with arm:
        result = Streamer(arm, ROBOT, move_to_start=False).run(
            wave(), report(wave()), log_path=tmp_path / f"log{suffix}")
    assert result.stopped == "fault" and result.log.n == 0
    back = TickLog.load(result.log_path)
    assert len(back["tick"]) == 0 and back["commanded"].shape == (0, 3)
    assert back["measured"].shape == (0, 3) and list(back["joint_names"]) == list(NAMES)


def test_hard_violation_is_refused_before_any_write():
    t = [0.0, 1.0, 2.0]
    traj = trajgen.catmull_rom(t, [[0, 0, 0], [2.5, 0, 0], [0, 0, 0]], joint_names=list(NAMES))
    report = trajgen.check_overshoot(traj, ROBOT.lower, ROBOT.upper, ROBOT.max_velocity,
                                     ROBOT.max_acceleration)
    assert report.hard
    arm = Recorder(ROBOT, rate_hz=100, clock="lockstep")
    with arm, pytest.raises(CheckFailed, match="hard violation"):
        Streamer(arm, ROBOT).run(traj, report)
    assert arm.writes == []


def test_no_report_no_stream():
    arm = Recorder(ROBOT, rate_hz=100, clock="lockstep")
    with arm, pytest.raises(CheckFailed):
        Streamer(arm, ROBOT).run(wave(), None)
    assert arm.writes == []


def test_step_guard_trips_on_a_jump_and_nothing_is_sent(tmp_path):
    arm = Recorder(ROBOT, rate_hz=200, clock="lockstep")
    with arm:
        traj = stepped(at=0.5, jump=0.3)
        result = Streamer(arm, ROBOT).run(traj, unchecked(traj), log_path=tmp_path / "log.csv")
        assert arm.writes == [] and arm.stops == []
    assert result.stopped == "fault"
    assert "step guard" in result.fault and "tick 100" in result.fault and " b " in result.fault
    assert result.log_path.exists()


def test_step_guard_allows_the_budget_and_its_margin():
    # 2 rad/s at 200 Hz is 0.01 rad per tick; 4 % over passes the 5 % margin, 6 % does not.
    arm = Recorder(ROBOT, rate_hz=200, clock="lockstep")
    streamer = Streamer(arm, ROBOT, step_margin=0.05)
    ramp = np.zeros((3, 3))
    ramp[1, 0], ramp[2, 0] = 0.0104, 0.0208
    assert streamer.guard(ramp) is None
    ramp[2, 0] = 0.0104 + 0.0106
    assert "step guard: tick 2: a" in streamer.guard(ramp)


@pytest.mark.parametrize("row", [Streamer.GUARD_ROWS - 1, Streamer.GUARD_ROWS,
                                 Streamer.GUARD_ROWS + 5])
def test_the_guard_names_the_tick_across_its_blocks(row):
    # the guard checks long streams block by block: a breach at or after a block's edge
    # keeps its tick number, and the step into a block is checked from the one before
    streamer = Streamer(Recorder(ROBOT, rate_hz=200, clock="lockstep"), ROBOT)
    q = np.zeros((Streamer.GUARD_ROWS + 10, 3))
    q[row:, 1] = 0.05                                     # 5 x the 0.01 rad step budget
    assert streamer.guard(q).startswith(f"step guard: tick {row}: b step 0.0500 rad")
    assert streamer.guard(q, previous=np.zeros(3)).startswith(f"step guard: tick {row}: b")
    q[:, 1] = 0.0
    q[row, 2] = np.inf
    assert streamer.guard(q) == f"limit guard: tick {row}: c setpoint is inf"


def test_limit_guard_trips_even_with_a_clean_report():
    outside = stepped(jump=0.0, base=(0.0, 0.0, 2.05))      # beyond upper = 2.0, no step
    arm = Recorder(ROBOT, rate_hz=100, clock="lockstep", start=[0, 0, 2.05])
    with arm:
        result = Streamer(arm, ROBOT).run(outside, unchecked(outside))
    assert result.stopped == "fault" and "limit guard: tick 0: c" in result.fault
    assert arm.writes == []


def test_a_nan_setpoint_is_a_fault():
    # No PiecewiseCubic holds a NaN, so the guard is asked directly.
    streamer = Streamer(Recorder(ROBOT, rate_hz=100, clock="lockstep"), ROBOT)
    q = np.zeros((10, 3))
    q[7, 0] = np.nan
    assert streamer.guard(q) == "limit guard: tick 7: a setpoint is nan"


def test_move_to_start_is_planned_within_limits_and_announced():
    start = np.array([0.5, -0.6, 0.3])
    messages = []
    arm = Recorder(ROBOT, rate_hz=200, clock="lockstep", start=start)
    with arm:
        result = Streamer(arm, ROBOT, announce=messages.append).run(wave(), report(wave()))
    mts = result.move_to_start
    assert result.stopped == "done" and mts is not None
    assert any(m.startswith("move to start") for m in messages)
    rows = result.log.rows()
    phase0 = rows["phase"] == MOVE_TO_START
    assert phase0.sum() == mts.ticks > 0 and (rows["phase"][mts.ticks:] == MOTION).all()
    q = np.array(arm.writes)
    assert np.allclose(q[0], start) and np.allclose(q[mts.ticks], wave()(0.0))
    # Within move_speed (0.5) of the limits: steps well inside the per-tick budget.
    steps = np.abs(np.diff(np.vstack([start, q[: mts.ticks + 1]]), axis=0))
    assert (steps <= 0.5 * ROBOT.max_velocity / 200 + 1e-9).all()
    shortest = rest_to_rest_duration(wave()(0.0) - start, 0.5 * ROBOT.max_velocity,
                                     0.5 * ROBOT.max_acceleration)
    assert mts.duration == math.ceil(shortest * 200) / 200


class Holding(Recorder):
    """A servo that knows its goal: it holds `held` while it reads `start` (its sag)."""

    def __init__(self, *args, held=None, **kwargs):
        super().__init__(*args, **kwargs)
        self.held = np.asarray(held, float)

    def held_setpoint(self):
        return self.held.copy()

    def write(self, positions, velocities=None):
        self.held = np.array(positions)
        return super().write(positions, velocities)


def test_the_first_step_is_guarded_from_the_held_setpoint():
    # The arm reads as being at the first setpoint (within the start tolerance), but its
    # servo holds a goal 0.06 rad away (6 tick budgets at 200 Hz): sending the first
    # setpoint would be that jump.  A move-to-start from the held goal comes first.
    held = np.array([0.06, 0.0, 0.0])
    arm = Holding(ROBOT, rate_hz=200, clock="lockstep", start=[0.0, 0.0, 0.0], held=held)
    with arm:
        result = Streamer(arm, ROBOT).run(wave(), report(wave()))
    assert result.stopped == "done" and result.move_to_start is not None
    assert np.allclose(result.move_to_start.start, held)
    steps = np.abs(np.diff(np.vstack([held, arm.writes]), axis=0))
    assert (steps <= ROBOT.max_velocity / 200 * 1.05 + 1e-9).all()

    arm = Holding(ROBOT, rate_hz=200, clock="lockstep", start=[0.0, 0.0, 0.0], held=held)
    with arm:
        result = Streamer(arm, ROBOT, move_to_start=False).run(wave(), report(wave()))
    assert result.stopped == "fault" and "held setpoint" in result.fault
    assert arm.writes == []


def test_move_to_start_refused_is_a_fault_before_any_write():
    arm = Recorder(ROBOT, rate_hz=200, clock="lockstep", start=[0.5, 0, 0])
    with arm:
        result = Streamer(arm, ROBOT, move_to_start=False).run(wave(), report(wave()))
    assert result.stopped == "fault" and "move-to-start was refused" in result.fault
    assert arm.writes == []


@pytest.mark.parametrize("first", ["fault", "nan"])
def test_an_unknown_start_pose_is_a_fault_before_any_write(first):
    # The arm is 0.5 rad from the first setpoint, but the first read failed (stale
    # positions that happen to equal the first setpoint) or returned no number: no
    # move-to-start can be planned from that, so nothing may be sent.
    class Unsure(Recorder):
        def read(self):
            state = super().read()
            if self.writes or getattr(self, "_read_once", False):
                return state
            self._read_once = True
            if first == "fault":
                return state._replace(positions=np.zeros(3), fault="no status from servo 2")
            return state._replace(positions=np.array([np.nan, 0.0, 0.0]))

    arm = Unsure(ROBOT, rate_hz=200, clock="lockstep", start=[0.5, 0, 0])
    with arm:
        result = Streamer(arm, ROBOT).run(wave(), report(wave()))
    assert result.stopped == "fault" and arm.writes == [], result.fault
    assert ("no status from servo 2" if first == "fault" else "start pose is unknown") \
        in result.fault


def test_move_to_start_lasts_the_rest_to_rest_time_in_whole_ticks():
    d = np.array([1.0, 0.1, 0.0])
    # At half the limits (the move-to-start's speed) joint 0 needs 1.5 d / (0.5 vmax)
    # = 1.5 s for its velocity and sqrt(6 d / (0.5 amax)) = 1.22 s for its acceleration:
    # the move takes the longer, in whole ticks.  At the full limits the acceleration
    # bound, sqrt(6 / 8) s, is the longer.
    streamer = Streamer(Recorder(ROBOT, rate_hz=1000, clock="lockstep"), ROBOT)
    _, duration = streamer.plan_move_to_start(np.zeros(3), d)
    assert duration == pytest.approx(1.5)
    assert rest_to_rest_duration(d, ROBOT.max_velocity, ROBOT.max_acceleration) == \
        pytest.approx(np.sqrt(0.75))


@pytest.mark.realtime
def test_realtime_ticks_are_never_early_and_time_indexed():
    arm = Recorder(ROBOT, rate_hz=200, clock="realtime")
    traj = wave(duration=1.0, amplitude=0.05)
    with arm:
        result = Streamer(arm, ROBOT).run(traj, report(traj))
    rows = result.log.rows()
    sent = rows["status"] != SKIPPED
    assert result.stats.ticks + result.stats.skipped == len(rows["tick"]) == 201
    # A tick is sent at or after its deadline, never before.
    t0 = arm.write_times[0] - rows["actual"][0]
    deadlines = t0 + rows["scheduled"][sent]
    assert (np.array(arm.write_times) >= deadlines - 1e-4).all()
    assert np.allclose(np.array(arm.writes), traj(rows["scheduled"][sent]))
    assert result.stats.lateness_us["max"] >= result.stats.lateness_us["p50"] >= 0


RATE = 200
BUDGET = ROBOT.max_velocity / RATE * 1.05 + 1e-9       # the streamer's step budget (rad)


def _stalled_run(clock, traj, k_stall, periods, backend=Recorder, **streamer):
    """Stream ``traj`` in realtime on ``clock`` with the write of tick ``k_stall``
    blocking for ``periods`` control periods: (backend, result)."""
    arm = backend(ROBOT, rate_hz=RATE, clock="realtime", stall={k_stall: periods / RATE},
                  timer=clock)
    with arm:
        result = Streamer(arm, ROBOT, **streamer).run(traj, report(traj))
    return arm, result


def test_a_stall_is_skipped_not_bursted(fake_clock):
    # The write of tick 20 blocks for 4.5 periods: ticks 21..23 are more than a period late
    # and skipped, tick 24 goes out half a period late (counted late) with its own setpoint;
    # no tick is sent twice and no stale setpoint is sent to catch up.
    traj = wave(duration=0.8, amplitude=0.03)
    arm, result = _stalled_run(fake_clock, traj, 20, 4.5)
    rows = result.log.rows()
    skipped = np.flatnonzero(rows["status"] == SKIPPED)
    assert result.stats.skipped == len(skipped) >= 3
    assert set(range(21, 24)) <= set(skipped) and 20 not in skipped
    assert rows["status"][24] in (LATE, SKIPPED) and result.stats.late >= 1
    sent_ticks = rows["tick"][rows["status"] != SKIPPED]
    assert len(arm.writes) == len(sent_ticks) == len(rows["tick"]) - len(skipped)
    assert np.allclose(np.array(arm.writes), traj(sent_ticks / RATE))
    # Nothing goes out early to catch up: every write is at or after its own deadline.
    t0 = arm.write_times[0] - rows["actual"][0]
    assert (np.array(arm.write_times) >= t0 + sent_ticks / RATE - 1e-4).all()
    assert arm.write_times[21] - arm.write_times[20] >= 4.4 / RATE


def _fast_c():
    """A hermite plan with joint c at its 3 rad/s limit, and the tick of c's peak speed."""
    traj = trajgen.plan_times(np.array([[0, 0, 0], [0.5, 0.5, 1.8], [-0.5, -0.5, -1.8],
                                        [0, 0, 0]]), ROBOT.max_velocity,
                              ROBOT.max_acceleration, kind="hermite")
    traj = getattr(traj, "trajectory", traj)
    assert not report(traj).hard
    return traj, int(np.argmax(np.abs(traj(np.arange(400) / RATE, derivative=1)[:, 2])))


def test_a_short_gap_during_fast_motion_resumes_within_the_velocity_limit(fake_clock):
    # A stall of 5.5 periods (27.5 ms, under the 100 ms max_gap) at c's peak speed skips
    # 4 ticks: the next setpoint is ~5 budgets from the last one the robot got, 5 periods
    # earlier, so on average over the gap the joint stays within its velocity limit.
    traj, k_stall = _fast_c()
    arm, result = _stalled_run(fake_clock, traj, k_stall, 5.5)
    assert result.stopped == "done", result.fault
    rows = result.log.rows()
    sent = np.flatnonzero(rows["status"] != SKIPPED)
    assert result.stats.skipped == 4 and (rows["status"][k_stall + 1:k_stall + 5] == SKIPPED).all()
    steps = np.abs(np.diff(np.array(arm.writes), axis=0))
    assert (steps <= np.diff(sent)[:, None] * BUDGET).all()
    assert steps[k_stall, 2] > 4 * ROBOT.max_velocity[2] / RATE         # a real jump of c


def test_a_gap_beyond_max_gap_is_a_stall_fault_before_the_jump_is_sent(fake_clock):
    traj, k_stall = _fast_c()
    arm, result = _stalled_run(fake_clock, traj, k_stall, 12.5, max_gap_s=0.05)
    assert arm.stops == ["hold", "hold"]          # the streamer's, then the with-block's
    assert result.stopped == "fault" and result.fault.startswith("stall: no setpoint sent "
                                                                 "for 60 ms"), result.fault
    assert f"ticks {k_stall + 1}..{k_stall + 11} skipped" in result.fault
    assert "limit max_gap 50 ms" in result.fault and "resuming would move c" in result.fault
    rows = result.log.rows()
    k = result.log.n - 1
    assert k == k_stall + 12 and rows["status"][k] == FAULT
    assert len(arm.writes) == k_stall + 1                        # the jump was never sent
    steps = np.abs(np.diff(np.array(arm.writes), axis=0))
    assert (steps <= BUDGET).all()
    # max_gap_s=0: no skip is resumed from
    _, result = _stalled_run(fake_clock, traj, k_stall, 2.5, max_gap_s=0)
    assert result.stopped == "fault" and "no setpoint sent for 10 ms" in result.fault


def test_the_fault_behind_a_stall_is_named_not_the_stall(fake_clock):
    # A backend whose read at the resumed tick reports what stalled it (as the Dynamixel
    # backend does with a hardware error): that is the fault, not the gap.
    traj, k_stall = _fast_c()

    class Overloaded(Recorder):
        def read(self):
            state = super().read()
            if len(self.writes) > k_stall:
                return state._replace(fault="hardware error: b (id 2): overload")
            return state

    _, result = _stalled_run(fake_clock, traj, k_stall, 30.5, backend=Overloaded)
    assert result.stopped == "fault" and "overload" in result.fault and "stall" not in \
        result.fault, result.fault


@pytest.mark.realtime
def test_sigint_stops_within_two_ticks_with_the_stop_policy(tmp_path):
    sent_at = []

    def progress(k, n, error, lateness):
        # the first sent tick from 40 on (a loaded machine may skip tick 40 itself, and
        # progress hears only of sent ticks)
        if k >= 40 and not sent_at:
            sent_at.append(k)
            os.kill(os.getpid(), signal.SIGINT)

    arm = Recorder(ROBOT, rate_hz=200, clock="realtime", stop_policy="torque_off")
    with arm:
        result = Streamer(arm, ROBOT, progress=progress, progress_every=1).run(
            wave(), report(wave()), log_path=tmp_path / "log.csv")
        assert arm.stops == ["torque_off"]
    assert result.stopped == "signal" and result.signal == signal.SIGINT
    k = sent_at[0]
    assert k + 1 <= result.log.n <= k + 2 and len(arm.writes) <= k + 2
    assert len(TickLog.load(result.log_path)["tick"]) == result.log.n
    # The previous handler is back.
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


SECOND_SIGNAL = """
import os, signal, sys, time
import numpy as np
import trajgen
from trajgen.backends.base import OK, Backend, JointState
from trajgen.stream import Streamer

robot = trajgen.Robot.from_limits(["a"], -2.0, 2.0, 2.0, 8.0)


class Impatient(Backend):
    # Stopping takes a while (torque off on a bus); the user presses Ctrl-C, then the
    # supervisor sends SIGTERM while the arm is still being stopped.
    name = "impatient"
    clocks = ("realtime",)

    def open(self):
        self.q, self.is_open = np.zeros(1), True

    def close(self):
        self.is_open = False

    def read(self):
        return JointState(self.q.copy(), None, time.perf_counter())

    def write(self, positions, velocities=None):
        self.q = np.array(positions)
        return OK

    def stop(self, policy=None):
        if not getattr(self, "stopped", False):
            self.stopped = True
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.05)
            print("stopped", flush=True)
        return OK


def progress(k, n, error, lateness, sent=[]):
    # (k >= 20: on a loaded machine tick 20 itself may be skipped, and progress only
    # hears of ticks that were sent)
    if k >= 20 and not sent:
        sent.append(k)
        os.kill(os.getpid(), signal.SIGINT)


traj = trajgen.catmull_rom([0.0, 1.0, 2.0], [[0.0], [0.3], [0.0]])
report = trajgen.check_overshoot(traj, robot.lower, robot.upper, robot.max_velocity,
                                 robot.max_acceleration)
with Impatient(robot, rate_hz=200) as arm:
    result = Streamer(arm, robot, progress=progress, progress_every=1).run(
        traj, report, log_path=sys.argv[1])
    print(result.stopped, result.log.n, flush=True)
"""


def test_a_second_signal_while_stopping_does_not_lose_the_log(tmp_path):
    import subprocess
    import sys

    script, log = tmp_path / "second_signal.py", tmp_path / "log.csv"
    script.write_text(SECOND_SIGNAL)
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env = dict(os.environ, PYTHONPATH=root + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.run([sys.executable, str(script), str(log)], capture_output=True,
                          text=True, timeout=60, env=env)
    assert proc.returncode == 0, (proc.returncode, proc.stderr)
    lines = proc.stdout.split()
    assert lines[0] == "stopped" and lines[1] == "signal"
    assert len(TickLog.load(log)["tick"]) == int(lines[2]) >= 21


def test_backend_fault_ends_the_run_and_keeps_the_log(tmp_path):
    class Faulty(Recorder):
        def write(self, positions, velocities=None):
            super().write(positions, velocities)
            return fault("servo 4: overload") if len(self.writes) == 30 else OK

    arm = Faulty(ROBOT, rate_hz=100, clock="lockstep")
    with arm:
        result = Streamer(arm, ROBOT).run(wave(), report(wave()), log_path=tmp_path / "log.npz")
        assert arm.stops == ["hold"]
    assert result.stopped == "fault" and "tick 29: servo 4: overload" in result.fault
    assert result.log.n == 30 and result.log.status[29] == FAULT
    assert len(TickLog.load(result.log_path)["tick"]) == 30


def test_a_failed_read_ends_the_run_before_that_tick_is_written():
    class Deaf(Recorder):
        def read(self):
            state = super().read()
            return state._replace(fault="no status from servo 2") if len(self.writes) == 12 \
                else state

    arm = Deaf(ROBOT, rate_hz=100, clock="lockstep")
    with arm:
        result = Streamer(arm, ROBOT).run(wave(), report(wave()))
    assert result.stopped == "fault" and "tick 12: no status from servo 2" in result.fault
    assert len(arm.writes) == 12 and result.log.n == 13 and result.log.status[12] == FAULT


def test_an_exception_in_the_backend_still_stops_and_keeps_the_log(tmp_path):
    class Buggy(Recorder):
        def write(self, positions, velocities=None):
            if len(self.writes) == 10:
                raise RuntimeError("driver bug")
            return super().write(positions, velocities)

    arm = Buggy(ROBOT, rate_hz=100, clock="lockstep")
    with arm, pytest.raises(RuntimeError, match="driver bug"):
        try:
            Streamer(arm, ROBOT).run(wave(), report(wave()), log_path=tmp_path / "log.csv")
        finally:
            assert arm.stops == ["hold"]
    assert len(TickLog.load(tmp_path / "log.csv")["tick"]) == 10
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


@pytest.mark.parametrize("option", ["start_tolerance", "step_margin", "late_tolerance"])
@pytest.mark.parametrize("value", [float("nan"), float("inf"), -0.1])
def test_guard_settings_must_be_finite_and_not_negative(option, value):
    # NaN compares false: start_tolerance = nan would accept any start pose (a 1 rad
    # first step), step_margin = nan would pass every step.
    arm = Recorder(ROBOT, rate_hz=100, clock="lockstep", start=[1.0, 0, 0])
    with arm, pytest.raises(InputError, match=option):
        Streamer(arm, ROBOT, **{option: value}).run(wave(), report(wave()))
    assert arm.writes == []


def test_joint_mismatch_is_input_error():
    arm = Recorder(ROBOT, rate_hz=100, clock="lockstep")
    other = trajgen.catmull_rom([0, 1], [[0, 0, 0], [0.1, 0, 0]], joint_names=["x", "y", "z"])
    with arm, pytest.raises(InputError, match="differ"):
        Streamer(arm, ROBOT).run(other, unchecked(other))


def test_a_velocity_jump_is_refused_like_a_limit():
    # A natural end starts moving at once: a step from rest, an unbounded acceleration.
    traj = trajgen.catmull_rom([0.0, 0.5, 1.0], [[0, 0, 0], [0.3, 0.2, 0.1], [0.5, 0.4, 0.2]],
                               ends="natural", joint_names=list(NAMES))
    assert [v.kind for v in report(traj).hard] == ["velocity_jump"] * 6   # start and stop
    arm = Recorder(ROBOT, rate_hz=100, clock="lockstep")
    with arm, pytest.raises(CheckFailed, match="velocity_jump"):
        Streamer(arm, ROBOT).run(traj, report(traj))
    assert arm.writes == []
