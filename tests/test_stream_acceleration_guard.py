"""The streamer's acceleration guard: every second difference of the planned setpoint
stream within max_acceleration / rate^2 (plus rounding), checked before the first write,
across skipped ticks under the --max-gap rule, and per tick in the live streamer."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import trajgen
from trajgen.gate import Policy, pass_gate
from trajgen.live import State
from trajgen.live_stream import LiveStreamer
from trajgen.log import MOTION, MOVE_TO_START, SKIPPED
from trajgen.motion import load_motion
from trajgen.stream import Streamer

# the same three-joint robot at the same 200 Hz as the streamer's own tests
from test_stream import Recorder, _fast_c, _stalled_run, fake_clock  # noqa: F401  (a fixture)

ROOT = Path(__file__).resolve().parents[1]
MOTIONS = sorted((ROOT / "configs" / "motions").glob("*.toml"))
NAMES = ("a", "b", "c")
ROBOT = trajgen.Robot.from_limits(NAMES, lower=-2.0, upper=2.0, max_velocity=[2.0, 2.0, 3.0],
                                  max_acceleration=8.0, name="three")
RATE = 200
A_BUDGET = 8.0 / RATE ** 2           # rad: amax h^2 at 200 Hz


def report(traj, robot=ROBOT):
    return trajgen.check_overshoot(traj, robot.lower, robot.upper, robot.max_velocity,
                                   robot.max_acceleration)


def bang_bang():
    """A hermite plan_times result: constant-acceleration pieces at exactly 8 rad/s^2
    (test_stream's fast plan, c at its speed limit)."""
    return _fast_c()[0]


def stream_rows(traj, rate=RATE):
    """The motion's setpoints as the streamer samples them, (N, J) rad."""
    n = trajgen.bounds.tick_count(traj.duration, rate)
    return traj(traj.t0 + np.minimum(np.arange(n) / rate, traj.duration))


def second_differences(q):
    """|q[k+1] - 2 q[k] + q[k-1]| of rows q (N, J), the rows as sent (no rest assumed)."""
    return np.abs(q[2:] - 2.0 * q[1:-1] + q[:-2])


# -- refused before the first write ------------------------------------------------------
def test_a_position_step_under_the_step_budget_is_refused_before_the_first_write():
    # 0.004 rad in one tick is under b's 0.0105 rad step budget but 20 x amax h^2: a
    # velocity of 0.8 rad/s for one tick, from rest and back.  No check kind looks for a
    # position step, so the report is clean: only the acceleration guard stops it.
    coeffs = np.zeros((2, 4, 3))
    coeffs[1, 0, 1] = 0.004
    traj = trajgen.PiecewiseCubic([0.0, 0.5, 1.0], coeffs, joint_names=NAMES)
    rep = trajgen.check_trajectory(traj, brackets=False)
    assert not rep.hard
    arm = Recorder(ROBOT, rate_hz=RATE, clock="lockstep")
    with arm:
        streamer = Streamer(arm, ROBOT)
        assert streamer.guard(stream_rows(traj)[:, :]) is not None
        result = streamer.run(traj, rep)
        assert arm.writes == [] and arm.stops == []            # the backend saw nothing
    assert result.stopped == "fault" and result.stats.ticks == 0
    assert result.fault.startswith("acceleration guard: tick 99: b second difference 0.004 rad"), \
        result.fault
    assert "max_acceleration 8 rad/s^2 at 200 Hz" in result.fault


def test_a_linear_motion_run_with_its_velocity_jumps_allowed_is_refused():
    # A linear motion moves at once from rest and turns at every keyframe: the checker's
    # velocity jumps, which the gate never lets through.  Handed to the streamer with a
    # report that left them out (as an allow flag would), the stream is still refused,
    # at its first tick: it leaves rest with a whole step.
    traj = trajgen.linear([0.0, 1.0, 2.0], [[0, 0, 0], [0.3, 0.2, 0.1], [0.0, 0.0, 0.0]],
                          joint_names=list(NAMES))
    full = report(traj)
    assert {v.kind for v in full.hard} == {"velocity_jump"}
    allowed = full.select("bracket")
    arm = Recorder(ROBOT, rate_hz=RATE, clock="lockstep")
    with arm:
        result = Streamer(arm, ROBOT).run(traj, allowed)
        assert arm.writes == []
    assert result.stopped == "fault" and result.fault.startswith(
        "acceleration guard: tick 0: a second difference 0.0015 rad"), result.fault
    # its steps are well within the velocity guard: that guard alone lets it through
    streamer = Streamer(Recorder(ROBOT, rate_hz=RATE, clock="lockstep"), ROBOT)
    steps = np.abs(np.diff(stream_rows(traj), axis=0))
    assert (steps < 0.2 * streamer.step_budget).all()


def test_a_velocity_jump_inside_a_hand_made_trajectory_is_named_at_its_tick():
    # At rest for 0.5 s, then a ramp at 0.2 rad/s and a cubic that brakes it back to rest
    # within the limits: the only breach is the turn at the knot, tick 100.
    coeffs = np.zeros((3, 4, 3))
    coeffs[1, 1, 2] = 0.2                                 # c: q = 0.2 (t - 0.5)
    # brake: q = 0.1 + 0.2 tau - 0.2 tau^2, v = 0.2 - 0.4 tau: at rest after 0.5 s
    coeffs[2, 0, 2], coeffs[2, 1, 2], coeffs[2, 2, 2] = 0.1, 0.2, -0.2
    traj = trajgen.PiecewiseCubic([0.0, 0.5, 1.0, 1.5], coeffs, joint_names=NAMES)
    assert abs(traj(1.5, 1)[2]) < 1e-12
    streamer = Streamer(Recorder(ROBOT, rate_hz=RATE, clock="lockstep"), ROBOT)
    q = stream_rows(traj)
    breach = streamer.guard(q, at_rest=True)
    assert breach.startswith("acceleration guard: tick 100: c second difference 0.001 rad")
    # the oracle: the first second difference beyond amax h^2, by plain numpy
    d2 = second_differences(np.vstack([q[:1], q]))
    assert int(np.argwhere(d2 > A_BUDGET)[0][0]) == 100


@settings(max_examples=60, deadline=None)
@given(st.integers(3, 40), st.integers(0, 2), st.floats(0.0, 3.0), st.integers(0, 2**32 - 1))
def test_the_guard_refuses_exactly_the_streams_numpy_finds_over_budget(n, joint, scale, seed):
    # Random small-step streams (inside the limits and the step guard), some of whose
    # second differences pass amax h^2: the guard names the first one numpy finds.
    rng = np.random.default_rng(seed)
    q = np.cumsum(rng.uniform(-1, 1, (n, 3)) * scale * A_BUDGET, axis=0)
    streamer = Streamer(Recorder(ROBOT, rate_hz=RATE, clock="lockstep"), ROBOT)
    d2 = second_differences(q)
    over = np.argwhere(d2 > streamer.acceleration_budget)
    breach = streamer.guard(q)
    if over.size == 0:
        assert breach is None
    else:
        k, j = over[0]
        assert breach.startswith(f"acceleration guard: tick {k + 1}: {NAMES[j]} "), breach


@pytest.mark.parametrize("row", [Streamer.GUARD_ROWS - 1, Streamer.GUARD_ROWS,
                                 Streamer.GUARD_ROWS + 1, Streamer.GUARD_ROWS + 7])
def test_the_second_differences_are_checked_across_the_guards_blocks(row):
    # a ramp that starts at tick `row` at half a step budget per tick: within the step
    # guard, a velocity jump at `row - 1` (where the ramp leaves rest)
    streamer = Streamer(Recorder(ROBOT, rate_hz=RATE, clock="lockstep"), ROBOT)
    q = np.zeros((Streamer.GUARD_ROWS + 10, 3))
    q[row:, 0] = 0.005 * (np.arange(len(q) - row) + 1)
    assert streamer.guard(q).startswith(f"acceleration guard: tick {row - 1}: a "), \
        streamer.guard(q)


# -- accepted: what the planners make ----------------------------------------------------
@pytest.mark.parametrize("path", MOTIONS, ids=lambda p: p.stem)
def test_every_shipped_motion_streams_through_the_guard(path):
    motion = load_motion(path)
    robot = motion.robot
    gated = pass_gate(motion, Policy(), rate_hz=robot.rate_hz)
    if gated.refusal is not None:                 # shipped to show a refusal: as fixed
        flags = gated.fix()
        gated = pass_gate(motion, Policy(**{f.lstrip("-").replace("-", "_"): True
                                            for f in flags}), rate_hz=robot.rate_hz)
    assert gated.refusal is None
    traj = gated.trajectory
    arm = Recorder(robot, rate_hz=robot.rate_hz, clock="lockstep", start=traj(traj.t0))
    with arm:
        result = Streamer(arm, robot).run(traj, gated.report)
    assert result.stopped == "done", result.fault
    assert result.move_to_start is None
    # what the backend got, from rest and back: every second difference within amax h^2
    sent = np.array(arm.writes)
    sent = np.vstack([sent[:1], sent, sent[-1:]])
    assert (second_differences(sent) <= robot.max_acceleration / robot.rate_hz ** 2
            * (1 + 1e-9) + 1e-12).all()


@pytest.mark.parametrize("start", [[0.5, -0.6, 0.3], [-1.5, 1.5, 1.9]])
def test_the_move_to_start_and_its_joint_with_the_motion_pass(start):
    traj = bang_bang()
    arm = Recorder(ROBOT, rate_hz=RATE, clock="lockstep", start=start)
    with arm:
        result = Streamer(arm, ROBOT).run(traj, report(traj))
    assert result.stopped == "done", result.fault
    assert result.move_to_start is not None
    rows = result.log.rows()
    assert (rows["phase"] == MOVE_TO_START).any() and (rows["phase"] == MOTION).any()
    sent = np.vstack([[start], np.array(arm.writes)])      # from rest at the start
    sent = np.vstack([sent[:1], sent])
    assert (second_differences(sent) <= A_BUDGET * (1 + 1e-9) + 1e-12).all()


def test_a_curve_exactly_at_its_acceleration_limit_is_not_refused(monkeypatch):
    # The hermite plan runs its pieces at exactly amax: on those spans the second
    # difference is amax h^2 itself, up to rounding (above it by ~1e-12 relative).  The
    # margin is what lets it through; without it the same stream is refused.
    traj = bang_bang()
    q = stream_rows(traj)
    ratio = second_differences(q).max() / A_BUDGET
    assert abs(ratio - 1.0) < 1e-9
    arm = Recorder(ROBOT, rate_hz=RATE, clock="lockstep")
    with arm:
        assert Streamer(arm, ROBOT).run(traj, report(traj)).stopped == "done"
    assert len(arm.writes) > 100
    monkeypatch.setattr("trajgen.stream.ACCELERATION_MARGIN", 0.0)
    monkeypatch.setattr("trajgen.stream.ACCELERATION_ROUNDING", 0.0)
    monkeypatch.setattr("trajgen.stream.LIMIT_SLACK", 0.0)
    arm = Recorder(ROBOT, rate_hz=RATE, clock="lockstep")
    with arm:
        result = Streamer(arm, ROBOT).run(traj, report(traj))
    assert result.stopped == "fault" and "acceleration guard" in result.fault
    assert arm.writes == []


@pytest.mark.parametrize("rate", [100, 250, 500, 1000])
def test_the_margin_holds_at_every_rate(rate):
    traj = bang_bang()
    streamer = Streamer(Recorder(ROBOT, rate_hz=rate, clock="lockstep"), ROBOT)
    assert streamer.guard(stream_rows(traj, rate), at_rest=True) is None


# -- skipped ticks: the --max-gap rule -----------------------------------------------------
def _peak_acceleration_tick(traj):
    """A tick inside c's first constant-acceleration span, where it brakes from speed."""
    t = np.arange(tick_total(traj)) / RATE
    a, v = traj(t, derivative=2)[:, 2], traj(t, derivative=1)[:, 2]
    k = np.flatnonzero((np.abs(a) > 7.99) & (np.abs(v) > 1.0))
    return int(k[len(k) // 2])


def tick_total(traj):
    return trajgen.bounds.tick_count(traj.duration, RATE)


def test_a_skipped_tick_resumption_within_max_gap_is_accepted(fake_clock):
    # Four ticks skipped while c brakes at its full 8 rad/s^2: the robot gets q[k] after
    # q[k - 5].  As the docstring argues, the setpoints at the ticks they were sent have
    # divided second differences within amax h^2 too, so the run goes on (the gap's
    # length is the rule, 27.5 ms < 100 ms).
    traj = bang_bang()
    k_stall = _peak_acceleration_tick(traj)
    arm, result = _stalled_run(fake_clock, traj, k_stall, 5.5)
    assert result.stopped == "done", result.fault
    rows = result.log.rows()
    assert result.stats.skipped == 4
    sent_ticks = np.flatnonzero(rows["status"] != SKIPPED)[:len(arm.writes)]
    q = np.array(arm.writes)
    a, b, c = sent_ticks[:-2], sent_ticks[1:-1], sent_ticks[2:]
    divided = np.abs(2 * ((q[2:] - q[1:-1]) / (c - b)[:, None]
                          - (q[1:-1] - q[:-2]) / (b - a)[:, None]) / (c - a)[:, None])
    assert (divided <= A_BUDGET * (1 + 1e-9) + 1e-12).all()
    # ...while the jump itself is several ticks' worth: not within one tick's q'' budget
    i = int(np.flatnonzero(np.diff(sent_ticks) > 1)[0])
    assert np.abs(q[i + 1] - 2 * q[i] + q[i - 1]).max() > 10 * A_BUDGET
    # the streamer's own helper agrees across the gap
    streamer = Streamer(Recorder(ROBOT, rate_hz=RATE, clock="lockstep"), ROBOT)
    assert streamer.acceleration_breach(sent_ticks[i - 1:i + 2], q[i - 1:i + 2]) is None


def test_a_gap_beyond_max_gap_is_the_stall_fault_as_before(fake_clock):
    traj = bang_bang()
    k_stall = _peak_acceleration_tick(traj)
    arm, result = _stalled_run(fake_clock, traj, k_stall, 12.5, max_gap_s=0.05)
    assert result.stopped == "fault" and result.fault.startswith(
        "stall: no setpoint sent for 60 ms"), result.fault
    assert len(arm.writes) == k_stall + 1                    # the resumption never went out


def test_the_divided_second_difference_matches_a_parabola():
    # samples of q = A t^2 / 2 (A = amax, in tick units) at uneven ticks: exactly at the
    # budget, whatever the gaps; 1e-6 more is a breach named at the last tick
    streamer = Streamer(Recorder(ROBOT, rate_hz=RATE, clock="lockstep"), ROBOT)
    for ticks in ([0, 1, 2], [3, 4, 9], [10, 17, 18], [0, 5, 12]):
        t = np.asarray(ticks, float)
        rows = (A_BUDGET * t ** 2 / 2)[:, None] * np.ones(3)
        assert streamer.acceleration_breach(ticks, rows) is None
        rows[:, 1] *= 1 + 1e-6
        assert streamer.acceleration_breach(ticks, rows).startswith(
            f"acceleration guard: tick {ticks[2]}: b ")


# -- the live streamer ------------------------------------------------------------------------
class Scripted:
    """A stand-in for LiveTrajectory: setpoint(k) from a function of the tick."""

    def __init__(self, position):
        self.position = position
        self.events = []
        self.moving = False

    def setpoint(self, tick):
        return State(self.position(tick), np.zeros(3), np.zeros(3))

    def stop(self):
        pass


def _live(position, ticks):
    arm = Recorder(ROBOT, rate_hz=RATE, clock="lockstep")
    with arm:
        streamer = LiveStreamer(arm, ROBOT, Scripted(position))
        streamer.start()
        streamer.wait(ticks, timeout=30)
        result = streamer.end(rest=False, timeout=30)
    return arm, result


def test_the_live_streamer_refuses_a_velocity_jump_at_its_tick():
    # at rest until tick 5, then 0.5 step budgets a tick: within the step guard, a jump
    step = 0.005

    def ramp(k):
        return np.array([0.0, max(0, k - 5) * step, 0.0])

    arm, result = _live(ramp, 40)
    assert result.stopped == "fault" and result.fault.startswith(
        "acceleration guard: tick 6: b second difference 0.005 rad"), result.fault
    assert len(arm.writes) == 6                             # ticks 0..5, not the jump


def test_the_live_streamer_passes_a_curve_at_its_acceleration_limit():
    # at amax from rest for 20 ticks, at -amax for 20 more, then held: every second
    # difference is +-amax h^2 or 0
    def parabola(k):
        k = min(k, 40)
        q = A_BUDGET * k ** 2 / 2 if k <= 20 else A_BUDGET * (400 - (40 - k) ** 2 / 2)
        return np.array([0.0, 0.0, q])

    arm, result = _live(parabola, 60)
    assert result.stopped == "done" and result.fault is None, result.fault
    assert len(arm.writes) >= 60
    q = np.array(arm.writes)[:, 2]
    assert abs(np.abs(np.diff(q, 2)).max() / A_BUDGET - 1) < 1e-9
