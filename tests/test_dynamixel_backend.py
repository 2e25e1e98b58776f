"""The Dynamixel backend against the emulated chain, through the real dynamixel-sdk on a
pty: open (ping, model and firmware checks, servo configuration), radians <-> ticks, read
cadence, stop policies, the wire budget, and every class of bad input (one line, nothing
sent)."""

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, strategies as st

from sim.dynamixel.bus import Chain, ServoSpec
from trajgen.commands.emulate import chain_for_robot
from trajgen.backends import get_backend
from trajgen.backends.dynamixel import (RAD_PER_TICK, BusBudget, DynamixelBackend, TickMap,
                                        decode_hardware_error, open_port)
from trajgen.errors import BackendError, ConfigError
from trajgen.range_rule import servo_range
from trajgen.robot import Bus, Joint, Servo, load_robot

ROBOT = "configs/robots/wx250s.toml"
IDS = (1, 2, 4, 6, 7, 8)


@pytest.fixture
def robot():
    return load_robot(ROBOT)


def _chain(specs, **kw):
    chain = Chain(specs, **kw)
    chain.start()
    return chain


@pytest.fixture
def bus(robot):
    """The WidowX chain at its factory Return Delay Time (250 x 2 us), realtime shafts."""
    chain = chain_for_robot(robot)
    chain.start()
    yield chain
    chain.stop()


def _backend(robot, chain, **kw):
    return DynamixelBackend(robot, rate_hz=200, port=chain.port_path, **kw)


# ------------------------------------------------------------------------ open
def test_registered_and_open_configures_every_servo(robot, bus):
    assert get_backend("dynamixel") is DynamixelBackend
    with _backend(robot, bus, return_delay_us=0) as arm:
        assert arm.fast_read and arm.firmware == dict.fromkeys(IDS, 48)
        # the servos' range (the config's servo.range, wider than the joint limits by the
        # range rule's margins: trajgen.range_rule), which the feed-forward's goals use
        lower, upper = servo_range(robot)
        assert (lower < robot.lower).all() and (upper > robot.upper).all()
        lo, hi = arm.ticks.tick_range(lower, upper)
        np.testing.assert_allclose(arm.servo_range(), (lower, upper), atol=RAD_PER_TICK / 2)
        for k, i in enumerate(IDS):
            s = bus.servo(i)
            assert s.torque
            assert s.get_stored("Operating Mode") == 3          # position mode
            assert s.get_stored("Return Delay Time") == 0
            assert s.get_stored("Min Position Limit") == lo[k] >= 0
            assert s.get_stored("Max Position Limit") == hi[k] <= 4095
            assert s.get_stored("Profile Velocity") == s.get_stored("Profile Acceleration") == 0
            assert s.get_stored("Bus Watchdog") == 0             # not yet: no goal sent
        assert np.allclose(arm.read().positions, 0.0, atol=RAD_PER_TICK)
        assert arm.write(np.zeros(6)).ok
        assert not arm.read().fault               # a round trip: the write was processed
        assert {bus.servo(i).get_stored("Bus Watchdog") for i in IDS} == {5}   # 100 ms


def test_servos_left_at_a_low_status_return_level_are_set_to_reply(robot, bus):
    # Another program left the shoulder answering pings only and the elbow reads only:
    # every write of the open would then look lost ("There is no status packet").
    import dynamixel_sdk as sdk

    port = open_port(bus.port_path, 1_000_000)   # in-process chain: see Chain
    ph = sdk.PacketHandler(2.0)
    for dxl_id, level in ((2, 0), (4, 1)):
        ph.write1ByteTxOnly(port, dxl_id, 68, level)
    _, result, _ = ph.read1ByteTxRx(port, 2, 68)
    assert result != sdk.COMM_SUCCESS                     # level 0: silent to reads too
    port.closePort()
    with _backend(robot, bus) as arm:
        assert arm.write(np.zeros(6)).ok and not arm.read().fault
    assert {bus.servo(i).get_stored("Status Return Level") for i in IDS} == {2}
    assert all(bus.servo(i).torque for i in IDS)


def test_held_setpoint_is_the_goal_the_servos_hold(robot):
    # the MuJoCo arm sags under gravity at torque on; the servos hold the copied goal
    chain = chain_for_robot(robot, physics="mujoco", clock="lockstep", lockstep_dt=0.005,
                            return_delay=0)
    chain.start()
    try:
        with DynamixelBackend(robot, rate_hz=200, clock="lockstep", port=chain.port_path,
                              watchdog_ms=1000) as arm:
            goals = [chain.servo(i).get_stored("Goal Position") for i in IDS]
            held = arm.held_setpoint()
            assert held == pytest.approx(arm.ticks.to_radians(goals), abs=1e-12)
            for _ in range(100):                          # the arm sags for 0.5 s
                arm.write(held)
            measured = arm.read().positions
            assert np.abs(measured - held).max() > 2 * RAD_PER_TICK   # sag: not the goal
            q = held + 0.0123
            assert arm.write(q).ok
            assert arm.held_setpoint() == pytest.approx(arm.ticks.to_radians(arm.ticks.to_ticks(q)))
        assert arm.held_setpoint() is None                # closed: nothing is known
    finally:
        chain.stop()


def test_missing_ids_are_named_and_nothing_is_configured(robot):
    chain = _chain([ServoSpec(j.servo.id, j.servo.model) for j in robot.joints
                    if j.servo.id not in (7, 8)])
    try:
        with pytest.raises(BackendError, match=r"no reply from wrist_angle \(id 7\), "
                                               r"wrist_rotate \(id 8\)") as info:
            _backend(robot, chain).open()
        assert "\n" not in str(info.value)
        assert not any(s.torque for s in chain.servos.values())
        assert {s.get_stored("Return Delay Time") for s in chain.servos.values()} == {250}
        # pings only: 4 tries per missing id (1 + retries), then 4 broadcast pings
        assert chain.stats["packets"] == 4 + 2 * 4 + 4
    finally:
        chain.stop()


def test_model_mismatch_is_named(robot):
    specs = [ServoSpec(j.servo.id, "XM430-W350") for j in robot.joints]   # 8 is no XL430
    chain = _chain(specs)
    try:
        with pytest.raises(BackendError, match=r"wrist_rotate \(id 8\) is a XM430-W350 "
                                               r"\(1020\), the config says XL430-W250 \(1060\)"):
            _backend(robot, chain).open()
        assert not any(s.torque for s in chain.servos.values())
    finally:
        chain.stop()


def test_old_firmware_gets_the_plain_sync_read(robot):
    specs = [ServoSpec(j.servo.id, j.servo.model, firmware=44 if j.servo.id == 4 else None)
             for j in robot.joints]
    chain = _chain(specs, return_delay=0)
    try:
        with _backend(robot, chain) as arm:
            assert not arm.fast_read
            assert arm.write(np.full(6, 0.01)).ok and not arm.read().fault
        with pytest.raises(BackendError, match=r"Fast Sync Read .* elbow \(id 4\)"):
            _backend(robot, chain, fast_read="on").open()
    finally:
        chain.stop()


def _one_joint_robot(robot, lower, upper, offset, direction, model="XM430-W350",
                     mode="position"):
    joint = Joint("j", lower, upper, 3.0, 10.0, Servo(1, model, offset, direction, mode))
    return replace(robot, joints=(joint,))


def test_multi_turn_joint_runs_in_extended_position_mode(robot):
    # +-1.3 turns around tick 100: Position mode cannot hold it, the config says so
    with pytest.raises(ConfigError, match=r"joints\[0\]\.servo\.mode = 'position'.*"
                                          r"extended_position"):
        DynamixelBackend(_one_joint_robot(robot, -8.0, 8.0, 100, -1), rate_hz=200,
                         port="/dev/null")
    one = _one_joint_robot(robot, -8.0, 8.0, 100, -1, mode="extended_position")
    chain = _chain([ServoSpec(1, "XM430-W350", position=100)], return_delay=0)
    try:
        with DynamixelBackend(one, rate_hz=200, port=chain.port_path) as arm:
            assert bool(arm.extended[0]) and chain.servo(1).get_stored("Operating Mode") == 4
            assert arm.write(np.array([7.5])).ok
            assert not arm.read().fault               # a round trip: the write was processed
            expected = round(100 - 7.5 * 4096 / (2 * math.pi))          # -4789: no wrap
            assert chain.servo(1).get_stored("Goal Position") == expected
    finally:
        chain.stop()


# ------------------------------------------------------------------------ ticks
@given(st.integers(0, 4095), st.sampled_from([1, -1]), st.integers(-1_000_000, 1_000_000))
def test_ticks_to_radians_to_ticks_is_the_identity(offset, direction, ticks):
    m = TickMap([offset], [direction])
    assert m.to_ticks(m.to_radians([ticks]))[0] == ticks


@given(st.integers(0, 4095), st.sampled_from([1, -1]),
       st.floats(-50.0, 50.0, allow_nan=False))
def test_radians_to_ticks_to_radians_is_within_half_a_tick(offset, direction, q):
    m = TickMap([offset], [direction])
    back = m.to_radians(m.to_ticks([q]))[0]
    assert abs(back - q) <= RAD_PER_TICK / 2 + 1e-12


@given(st.integers(0, 4095), st.sampled_from([1, -1]), st.floats(-10.0, 10.0),
       st.floats(0.0, 10.0), st.floats(0.0, 1.0))
def test_every_setpoint_inside_the_joint_range_maps_inside_its_ticks(offset, direction,
                                                                    lower, width, s):
    m = TickMap([offset], [direction])
    upper = lower + width
    lo, hi = m.tick_range([lower], [upper])
    for q in (lower, upper, lower + s * width):
        assert lo[0] <= m.to_ticks([min(max(q, lower), upper)])[0] <= hi[0]


def test_setpoints_at_the_joint_limits_are_sent(robot, bus):
    # the waist's servo range ends at 3.14 rad, tick 4094.96: rounded inwards the limit
    # was 4094 and a setpoint there (tick 4095) a fault
    with _backend(robot, bus, return_delay_us=0) as arm:
        for limit in servo_range(robot)[::-1]:
            arm.read()
            assert arm.write(np.asarray(limit, dtype=float)).ok
            assert not arm.read().fault
            assert [bus.servo(i).get_stored("Goal Position") for i in IDS] == \
                arm.ticks.to_ticks(limit).tolist()


def test_goal_and_present_ticks_on_the_wire_follow_offset_and_direction(robot):
    one = _one_joint_robot(robot, -1.0, 1.0, 1000, -1)
    chain = _chain([ServoSpec(1, "XM430-W350", position=1000)], return_delay=0,
                   clock="lockstep", lockstep_dt=0.005)
    try:
        with DynamixelBackend(one, rate_hz=200, port=chain.port_path) as arm:
            lo, hi = arm.ticks.tick_range(one.lower, one.upper)
            assert (chain.servo(1).get_stored("Min Position Limit"),
                    chain.servo(1).get_stored("Max Position Limit")) == (lo[0], hi[0]) == \
                (round(1000 - 4096 / (2 * math.pi)), round(1000 + 4096 / (2 * math.pi)))
            for _ in range(200):                       # 1 s of lockstep at the goal
                arm.write(np.array([0.5]))
            assert arm.read().positions[0] == pytest.approx(0.5, abs=RAD_PER_TICK / 2)
            assert chain.servo(1).get_stored("Goal Position") == \
                round(1000 - 0.5 * 4096 / (2 * math.pi))
            fault = arm.write(np.array([1.2]))          # outside the joint's ticks: not clipped
            assert not fault.ok and "outside" in fault.reason
    finally:
        chain.stop()


def test_default_stall_limit_covers_every_retry_at_a_low_baud(robot):
    # at 115200 baud, latency timer 1 ms, 70 Hz, 4 attempts may wait 4 x 11.8 ms: the
    # stall limit must cover them (bytes at 10,000 / baud ms each), or a lost status that
    # a retry recovers would be a bus stall fault
    chain = chain_for_robot(robot, baud=115_200, return_delay=0)
    chain.start()
    try:
        with DynamixelBackend(robot, rate_hz=70, port=chain.port_path, baud=115_200,
                              latency_timer_ms=1) as arm:
            arm.port.setPacketTimeout((11 + 4) * len(IDS))     # what one Sync Read waits
            assert arm.stall_s >= 1.5 * (1 + arm.retries) * arm.port.packet_timeout / 1e3
    finally:
        chain.stop()


def test_hardware_error_bits_decode():
    assert decode_hardware_error(0x24) == "overheating, overload (0x24)"
    assert decode_hardware_error(0x42) == "unknown bits 0x42 (0x42)"


# ------------------------------------------------------------------------ cadence, stop
def test_read_every_third_tick(robot, bus):
    with _backend(robot, bus, read_every=3, health_every=0) as arm:
        reads = arm.counters["reads"]
        measured = []
        for _ in range(9):
            measured.append(np.isfinite(arm.read().positions).all())
            arm.write(np.zeros(6))
        assert measured == [True, False, False] * 3
        assert arm.counters["reads"] - reads == 3


@pytest.mark.parametrize("policy", ["hold", "torque_off"])
def test_stop_policies(robot, bus, policy):
    with _backend(robot, bus, stop_policy=policy) as arm:
        arm.write(np.full(6, 0.05))
    torque = {bus.servo(i).torque for i in IDS}
    assert torque == ({True} if policy == "hold" else {False})


def test_a_lost_port_is_a_fault_not_an_exception(robot):
    chain = chain_for_robot(robot, return_delay=0)
    chain.start()
    arm = _backend(robot, chain)
    arm.open()
    try:
        chain.stop()                                   # the adapter is unplugged
        state = arm.read()
        result = arm.write(np.zeros(6))
        assert state.fault and not result.ok and result.reason == state.fault
        assert np.isnan(state.positions).all()
    finally:
        arm.close()


# ------------------------------------------------------------------------ budget
def test_bus_budget_reproduces_the_design_figures():
    b = BusBudget(6, 1_000_000)
    assert (b.sync_write_bytes, b.sync_read_bytes, b.fast_sync_read_bytes) == (44, 110, 76)
    assert b.cycle_ms(False) == pytest.approx(1.54) and b.cycle_ms(True) == pytest.approx(1.2)
    assert b.max_rate_hz(True) == pytest.approx(833.33, abs=0.01)
    slow = BusBudget(6, 1_000_000, return_delay_us=500)      # factory Return Delay Time
    assert slow.cycle_ms(False) == pytest.approx(1.54 + 6 * 0.5)
    assert slow.cycle_ms(True) == pytest.approx(1.2 + 0.5)
    # reading every 2nd tick: the write every tick, half the read
    assert b.max_rate_hz(False, read_every=2) == pytest.approx(1e3 / (0.44 + 1.10 / 2))
    # the Bus Watchdog read (1 byte): 58 bytes fast, 20 + 6 x 12 = 92 bytes plain
    assert b.max_rate_hz(True, health_every=1) == pytest.approx(1e3 / (0.44 + 0.76 + 0.58))
    assert b.max_rate_hz(False, health_every=2) == pytest.approx(1e3 / (1.54 + 0.92 / 2))


def test_the_backend_budget_follows_its_settings(robot):
    arm = DynamixelBackend(robot, rate_hz=200, port="/dev/null", health_every=0)
    assert arm.bus_limit_hz == pytest.approx(833.33, abs=0.01)       # fast read assumed
    arm = DynamixelBackend(robot, rate_hz=200, port="/dev/null", fast_read="off",
                           read_every=2, health_every=0, return_delay_us=20)
    assert arm.bus_limit_hz == pytest.approx(1e3 / (0.44 + (1.10 + 6 * 0.02) / 2))


# ------------------------------------------------------------------------ bad input
def test_wrong_port(robot):
    with pytest.raises(BackendError, match="no such serial port") as info:
        DynamixelBackend(robot, rate_hz=200, port="/dev/ttyNOPE9").open()
    assert "/dev/ttyNOPE9" in str(info.value) and "\n" not in str(info.value)


def test_missing_port_falls_back_to_the_config_and_says_so(robot, tmp_path):
    with pytest.raises(BackendError, match="/dev/ttyDXL.*no such serial port"):
        DynamixelBackend(robot, rate_hz=200).open()               # [bus] port of wx250s
    with pytest.raises(BackendError, match="no serial port given"):
        DynamixelBackend(replace(robot, bus=Bus()), rate_hz=200)


def test_a_path_that_is_not_a_serial_port(robot, tmp_path):
    path = tmp_path / "plain-file"
    path.write_text("")
    with pytest.raises(BackendError, match="cannot open the serial port"):
        DynamixelBackend(robot, rate_hz=200, port=str(path)).open()


def test_id_listed_twice(robot, tmp_path):
    twice = replace(robot, joints=(robot.joints[0], replace(robot.joints[1], servo=Servo(
        1, "XM430-W350"))) + robot.joints[2:])
    with pytest.raises(BackendError, match="id = \\[1\\]: servo id listed twice"):
        DynamixelBackend(twice, rate_hz=200, port="/dev/null")
    text = open(ROBOT).read().replace("id = 4,", "id = 2,")
    (tmp_path / "twice.toml").write_text(text)
    with pytest.raises(ConfigError, match="servo id listed twice"):
        load_robot(tmp_path / "twice.toml")


def test_unknown_model_lists_the_known_ones(robot):
    bad = replace(robot, joints=(replace(robot.joints[0], servo=Servo(1, "MX-28")),)
                  + robot.joints[1:])
    with pytest.raises(BackendError, match=r"'MX-28': unknown servo model.*XM430-W350 \(1020\)"
                                           r".*XL330-M288 \(1200\)"):
        DynamixelBackend(bad, rate_hz=200, port="/dev/null")


@pytest.mark.parametrize("baud, message", [
    (4_500_000, r"not accepted by dynamixel-sdk 4\.1.*one of \[9600, 57600, 115200, "
                r"1000000, 2000000, 3000000, 4000000\]"),
    (250_000, "not supported by X-series servos")])
def test_baud_the_sdk_or_the_servo_rejects(robot, baud, message):
    with pytest.raises(BackendError, match=message):
        DynamixelBackend(robot, rate_hz=200, port="/dev/null", baud=baud)


@pytest.mark.parametrize("option, value", [("read_every", "0"), ("retries", "x"),
                                           ("fast_read", "yes"), ("watchdog_ms", "5000"),
                                           ("return_delay_us", "-1"), ("poll", "busy")])
def test_bad_options(robot, option, value):
    with pytest.raises(BackendError, match=option):
        DynamixelBackend(robot, rate_hz=200, port="/dev/null", **{option: value})
