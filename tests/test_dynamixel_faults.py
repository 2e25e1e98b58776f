"""The fault matrix through backend + streamer: the real dynamixel-sdk against
the emulated WidowX chain on a pty, each fault injected mid-run.

Every fault must be detected within 3 ticks of its injection, stop the run with the
configured stop policy, name the joint, and leave a complete log (one row per tick up to
and including the faulted one).  Lost statuses at a low rate are not faults: they are
retried within the tick and counted.
"""

import math

import numpy as np
import pytest

from trajgen.commands.emulate import chain_for_robot
from sim.dynamixel.faults import OVERHEATING, OVERLOAD, Faults
from trajgen import check_overshoot
from trajgen.backends.dynamixel import DynamixelBackend
from trajgen.motion import load_motion
from trajgen.robot import load_robot
from trajgen.log import FAULT, LATE, TickLog
from trajgen.stream import Streamer

# The chain steps in lockstep with the goal writes, but the SDK's timeouts (34 ms per
# attempt, 4 attempts) and the Bus Watchdog keep wall-clock time.  A test whose outcome a
# pause of a busy CPU could change (realtime streaming, a 28 ms delay against a 34 ms
# timeout, a 60 ms watchdog, an exact count of drops or retries) runs while no other test
# does under xdist (tests/conftest.py); one that a pause could only make slower, or add a
# retry the assertion allows, runs beside the others.
wall_clock = pytest.mark.realtime

ROBOT = "configs/robots/wx250s.toml"
RATE = 200.0
#: The emulator checks a servo's Bus Watchdog when its thread runs, before it reads the
#: packets waiting on the pty; a test host starved for 100 ms (the backend's default) by
#: other load would see expiries the host never caused.  The watchdog tests set their own.
WATCHDOG_MS = 1000
INJECT_AT = 60                       # motion tick after whose write the fault is injected


def _motion_file(tmp_path, duration, name="motion.toml"):
    """A smooth out-and-back motion of every joint over ``duration`` s (Catmull-Rom), within
    the joint limits (amplitudes scaled down for short motions)."""
    path = tmp_path / name
    scale = min(1.0, (duration / 8.0) ** 2) ** 0.5 * 0.8 if duration < 8 else 1.0
    q = [[round(scale * x, 3) for x in row] for row in
         [[0, 0, 0, 0, 0, 0], [25, -10, -20, 20, -20, 40], [0, -15, -30, 0, -30, 0],
          [-25, -10, -20, -20, -20, -40], [0, 0, 0, 0, 0, 0]]]
    frames = "".join(f"[[keyframes]]\ntime = {duration * i / 4:.6f}\npositions = {row}\n"
                     for i, row in enumerate(q))
    root = __import__("pathlib").Path(__file__).resolve().parents[1]
    path.write_text(f'robot = "{root / ROBOT}"\nkind = "catmull_rom"\nunits = "deg"\n{frames}')
    return load_motion(path)


def _report(motion):
    r = motion.robot
    return check_overshoot(motion.trajectory, r.lower, r.upper, r.max_velocity,
                           r.max_acceleration)


@pytest.fixture
def arm():
    """(robot, chain, make_backend): the chain in lockstep (one 5 ms step per goal write)."""
    robot = load_robot(ROBOT)
    chain = chain_for_robot(robot, return_delay=0, clock="lockstep", lockstep_dt=1 / RATE,
                            faults=Faults(seed=3))
    chain.start()
    made = []

    def make(**options):
        options.setdefault("latency_timer_ms", 16)     # the SDK's, as on an FTDI adapter
        options.setdefault("watchdog_ms", WATCHDOG_MS)
        b = DynamixelBackend(robot, rate_hz=RATE, clock="lockstep", port=chain.port_path,
                             **options)
        made.append(b)
        return b

    yield robot, chain, make
    for b in made:
        b.close()
    chain.stop()


def _stream(backend, robot, motion, inject=None, log_path=None):
    """Stream ``motion``; ``inject(chain)`` runs after the write of motion tick INJECT_AT."""
    fired = {}

    def progress(k, n, error, lateness):
        if inject is not None and k == INJECT_AT and not fired:
            fired["k"] = k
            inject()

    with backend:
        result = Streamer(backend, robot, progress=progress, progress_every=1).run(
            motion.trajectory, _report(motion), log_path=log_path)
    return result, fired.get("k")


def _fault_row(result):
    rows = result.log.rows()
    (faulted,) = np.flatnonzero(rows["status"] == FAULT)
    return rows, int(faulted)


def _assert_stopped_in_time(result, injected, log_path, *words):
    assert result.stopped == "fault", result.fault
    rows, k = _fault_row(result)
    assert injected is not None and 1 <= k - injected <= 3, (injected, k, result.fault)
    for word in words:
        assert word in result.fault, result.fault
    # log complete: every row up to the fault is there, on disk too, sent before the fault
    assert len(rows["tick"]) == k + 1 and (rows["status"][:k] <= LATE).all()
    saved = TickLog.load(log_path)
    assert len(saved["tick"]) == k + 1 and saved["status"][-1] == FAULT
    assert np.isfinite(saved["measured"][:k]).all()


# ------------------------------------------------------------------------ lost statuses
def test_one_percent_dropped_statuses_for_60_s_end_without_fault_all_counted(arm, tmp_path):
    # 60 s of motion at 100 Hz in lockstep (faster than real time); every status the
    # emulator drops is one the backend counts, and the retry within the tick recovers it.
    robot, chain, _ = arm
    motion = _motion_file(tmp_path, 60.0)
    # (5 retries: the run is long enough for a loaded test host to stall it once for
    # longer than 4 attempts of 34 ms; that would be a correct fault, but not this test's)
    backend = DynamixelBackend(robot, rate_hz=100.0, clock="lockstep", port=chain.port_path,
                               latency_timer_ms=16, watchdog_ms=WATCHDOG_MS, retries=5)
    chain.lockstep_dt = 0.01
    with backend:
        chain.faults.drop_replies(0.01, seed=5)
        result = Streamer(backend, robot).run(motion.trajectory, _report(motion),
                                              log_path=tmp_path / "drops.csv")
    dropped = chain.faults.counters["dropped"]
    c = backend.counters
    assert result.stopped == "done", result.fault
    assert result.stats.ticks == 6001 and result.log.n == 6001
    assert dropped > 60                        # 1 % of ~12000 status packets
    # each dropped status was seen as one drop (a stalled host could only add some)
    assert dropped <= c["drops"] <= dropped + 6, (c, dropped)
    assert 0 < c["retries"] <= c["drops"]
    assert np.isfinite(result.log.rows()["measured"]).all()   # every tick measured


@wall_clock
def test_dropped_statuses_in_realtime_skip_ticks_and_the_run_resumes(tmp_path):
    # In realtime a lost status costs the SDK's 34 ms timeout: ~7 ticks at 200 Hz are
    # skipped while the retry recovers it, and the stream resumes from the gap (each one
    # well under the 0.1 s max_gap) instead of faulting on the jump back onto the curve.
    # (2.5 s at 3 %: about 20 drops, as many as 5 s at 2 % gave)
    robot = load_robot(ROBOT)
    motion = _motion_file(tmp_path, 2.5)
    chain = chain_for_robot(robot, return_delay=0, faults=Faults(seed=11))
    chain.start()
    try:
        backend = DynamixelBackend(robot, rate_hz=RATE, clock="realtime", port=chain.port_path,
                                   latency_timer_ms=16, watchdog_ms=WATCHDOG_MS, retries=5)
        with backend:
            chain.faults.drop_replies(0.03, seed=4)
            result = Streamer(backend, robot).run(motion.trajectory, _report(motion))
    finally:
        chain.stop()
    assert result.stopped == "done", result.fault
    assert backend.counters["drops"] >= chain.faults.counters["dropped"] > 5
    assert result.stats.skipped >= 5 * chain.faults.counters["dropped"]


def test_dropped_statuses_with_plain_sync_read_are_retried_per_servo(arm, tmp_path):
    robot, chain, make = arm
    motion = _motion_file(tmp_path, 2.0)
    backend = make(fast_read="off")
    with backend:
        assert not backend.fast_read
        chain.faults.drop_replies(0.02, seed=9)
        result = Streamer(backend, robot).run(motion.trajectory, _report(motion))
    dropped = chain.faults.counters["dropped"]
    assert result.stopped == "done", result.fault
    assert dropped > 20 and dropped <= backend.counters["drops"] <= dropped + 6


@wall_clock
def test_a_dropped_status_costs_a_retry_not_a_fault_and_is_in_the_json(arm, tmp_path):
    robot, chain, make = arm
    motion = _motion_file(tmp_path, 2.0)
    backend = make()
    result, injected = _stream(backend, robot, motion,
                               inject=lambda: chain.faults.drop_replies(1.0, count=1))
    assert result.stopped == "done" and injected == INJECT_AT
    assert 1 <= backend.counters["drops"] <= 2 and 1 <= backend.counters["retries"] <= 2


@wall_clock
@pytest.mark.parametrize("fast_read, count", [("on", 3), ("off", 1)])
def test_a_late_status_of_another_request_is_skipped_not_read_as_positions(arm, tmp_path,
                                                                           fast_read, count):
    # Before the next reply (the position read after a write), the previous status comes
    # again: the Bus Watchdog read's, 1 byte per servo, late past an earlier timeout.  Cut
    # at a position read's steps its bytes read as positions of tens of thousands of rad.
    # Fast Sync Read, 3 times: the next watchdog read gets a stale position packet too.
    # (A plain Sync Read's next status would get its neighbour's: same size, not pending.)
    robot, chain, make = arm
    motion = _motion_file(tmp_path, 2.0)
    backend = make(fast_read=fast_read)
    result, injected = _stream(backend, robot, motion,
                               inject=lambda: chain.faults.stale_status(count=count))
    assert result.stopped == "done" and injected == INJECT_AT, result.fault
    assert chain.faults.counters["stale"] == count
    assert backend.counters["stale"] == count and backend.counters["drops"] == 0
    rows = result.log.rows()
    assert np.abs(rows["measured"] - rows["commanded"]).max() < 0.05


# ------------------------------------------------------------------------ faults that stop
@pytest.mark.parametrize("policy", ["hold", "torque_off"])
def test_no_reply_from_an_id(arm, tmp_path, policy):
    robot, chain, make = arm
    motion = _motion_file(tmp_path, 2.0)
    result, injected = _stream(make(), robot, motion, log_path=tmp_path / "log.csv",
                               inject=lambda: chain.faults.silence(4)) if policy == "hold" \
        else _stream(make(stop_policy="torque_off"), robot, motion,
                     log_path=tmp_path / "log.csv", inject=lambda: chain.faults.silence(4))
    _assert_stopped_in_time(result, injected, tmp_path / "log.csv", "elbow (id 4)",
                            "no status", "4 attempts")
    torque = {i: chain.servo(i).torque for i in (1, 2, 4, 6, 7, 8)}
    if policy == "hold":
        assert all(torque.values())            # hold: torque kept, last goal held
        goal = chain.servo(2).get_stored("Goal Position")
        rows, k = _fault_row(result)
        last_sent = rows["commanded"][k - 1, 1]
        assert goal == round(2048 + last_sent * 4096 / (2 * math.pi))
    else:
        assert not any(torque.values())        # a silent servo still hears the broadcast


@pytest.mark.parametrize("fast_read, ids, joint", [
    ("off", 6, "forearm_roll (id 6)"),
    # one combined packet: its last CRC is the packet's, the segments before it check out
    ("auto", None, "wrist_rotate (id 8)")])
def test_corrupted_crc_on_every_status(arm, tmp_path, fast_read, ids, joint):
    robot, chain, make = arm
    motion = _motion_file(tmp_path, 2.0)
    backend = make(stop_policy="torque_off", fast_read=fast_read)
    result, injected = _stream(backend, robot, motion, log_path=tmp_path / "log.csv",
                               inject=lambda: chain.faults.corrupt_crc(ids=ids))
    _assert_stopped_in_time(result, injected, tmp_path / "log.csv", joint, "CRC")
    assert backend.counters["crc_errors"] >= 4
    assert not chain.servo(1).torque


@wall_clock
def test_one_corrupted_status_is_retried(arm, tmp_path):
    robot, chain, make = arm
    motion = _motion_file(tmp_path, 2.0)
    backend = make()
    result, _ = _stream(backend, robot, motion,
                        inject=lambda: chain.faults.corrupt_crc(count=1))
    assert result.stopped == "done"
    assert backend.counters["crc_errors"] == 1 and 1 <= backend.counters["retries"] <= 2


@wall_clock
@pytest.mark.parametrize("fast_read", ["auto", "off"])
def test_corrupted_statuses_are_crc_errors_not_also_drops(arm, tmp_path, fast_read):
    # the --json "bus" counts: a status that came with a bad CRC was counted twice, as a
    # crc_error and as a drop ("a status that never came")
    robot, chain, make = arm
    motion = _motion_file(tmp_path, 1.0)
    backend = make(fast_read=fast_read)
    result, _ = _stream(backend, robot, motion,
                        inject=lambda: chain.faults.corrupt_crc(count=3))
    c = backend.counters
    assert result.stopped == "done", result.fault
    assert chain.faults.counters["corrupted"] == c["crc_errors"] == 3
    assert c["drops"] == 0 and 1 <= c["retries"] <= 3, c


@pytest.mark.parametrize("bits, words", [(OVERLOAD, "overload (0x20)"),
                                         (OVERHEATING, "overheating (0x04)")])
def test_hardware_error_mid_run(arm, tmp_path, bits, words):
    robot, chain, make = arm
    motion = _motion_file(tmp_path, 2.0)
    backend = make()
    result, injected = _stream(backend, robot, motion, log_path=tmp_path / "log.csv",
                               inject=lambda: chain.faults.hardware_error(7, bits))
    _assert_stopped_in_time(result, injected, tmp_path / "log.csv", "hardware error",
                            "wrist_angle (id 7)", words)
    assert backend.counters["hardware_errors"] == 1
    assert not chain.servo(7).torque          # the servo's Shutdown took its torque


def test_vanished_servo(arm, tmp_path):
    robot, chain, make = arm
    motion = _motion_file(tmp_path, 2.0)
    result, injected = _stream(make(), robot, motion, log_path=tmp_path / "log.csv",
                               inject=lambda: chain.faults.vanish(8))
    _assert_stopped_in_time(result, injected, tmp_path / "log.csv", "wrist_rotate (id 8)",
                            "no status")


def test_latency_spike_longer_than_every_retry(arm, tmp_path):
    # 400 ms of silence outlasts the four 34 ms attempts: the servos are unreachable
    robot, chain, make = arm
    motion = _motion_file(tmp_path, 2.0)
    result, injected = _stream(make(), robot, motion, log_path=tmp_path / "log.csv",
                               inject=lambda: chain.faults.latency_spike(400))
    _assert_stopped_in_time(result, injected, tmp_path / "log.csv", "no status from waist "
                            "(id 1)", "wrist_rotate (id 8)", "after 4 attempts")


@wall_clock
def test_latency_spike_beyond_the_stall_limit(arm, tmp_path):
    # 28 ms: inside the SDK's 34 ms timeout, so the status comes, but too late
    robot, chain, make = arm
    motion = _motion_file(tmp_path, 2.0)
    backend = make(stall_ms=15)
    result, injected = _stream(backend, robot, motion, log_path=tmp_path / "log.csv",
                               inject=lambda: chain.faults.latency_spike(28))
    _assert_stopped_in_time(result, injected, tmp_path / "log.csv", "bus stall",
                            "limit 15 ms")
    assert backend.counters["stalls"] == 1


def test_latency_spike_absorbed_by_a_retry_is_a_late_tick(arm, tmp_path):
    robot, chain, make = arm
    motion = _motion_file(tmp_path, 2.0)
    backend = make()
    result, _ = _stream(backend, robot, motion,
                        inject=lambda: chain.faults.latency_spike(50))
    assert result.stopped == "done", result.fault
    assert backend.counters["retries"] >= 1 and result.stats.late >= 1


def test_watchdog_expiry(arm, tmp_path):
    robot, chain, make = arm
    motion = _motion_file(tmp_path, 2.0)
    backend = make()
    result, injected = _stream(backend, robot, motion, log_path=tmp_path / "log.csv",
                               inject=lambda: chain.faults.expire_watchdog(2))
    _assert_stopped_in_time(result, injected, tmp_path / "log.csv", "bus watchdog expired",
                            "shoulder (id 2)")


@wall_clock
def test_watchdog_fires_when_the_host_goes_silent_and_open_clears_it(arm, tmp_path):
    robot, chain, make = arm
    motion = _motion_file(tmp_path, 2.0)
    backend = make(watchdog_ms=60)
    import time

    result, injected = _stream(backend, robot, motion, log_path=tmp_path / "log.csv",
                               inject=lambda: time.sleep(0.25))     # the host stalls
    _assert_stopped_in_time(result, injected, tmp_path / "log.csv", "bus watchdog expired")
    assert chain.servo(1).get_stored("Bus Watchdog") == -1
    again = make()
    with again:                                # open clears the error, goals work again
        assert chain.servo(1).get_stored("Bus Watchdog") == 0
        assert again.write(np.zeros(6)).ok and not again.read().fault


def test_garbage_bytes_between_packets_are_counted_and_harmless(arm, tmp_path):
    # Noise before a status packet: dynamixel-sdk's header search skips it, the packet is
    # intact, so this is counted (noise_bytes), not a fault; garbage that breaks a packet
    # shows up as a corrupt status (see the CRC tests).
    robot, chain, make = arm
    motion = _motion_file(tmp_path, 2.0)
    backend = make()
    result, _ = _stream(backend, robot, motion,
                        inject=lambda: chain.faults.garbage(16, count=None, rate=1.0))
    assert result.stopped == "done", result.fault
    assert backend.counters["noise_bytes"] == chain.faults.counters["garbage_bytes"] > 0
    rows = result.log.rows()
    assert np.isfinite(rows["measured"]).all()
