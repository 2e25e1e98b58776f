"""Dynamixel in the loop: the emulated chain coupled to the MuJoCo arm, through the SDK."""

import math
import time

import numpy as np
import pytest
from dynamixel_sdk import COMM_SUCCESS, GroupSyncRead, GroupSyncWrite, PacketHandler

from trajgen.commands.emulate import chain_for_robot
from sim.dynamixel.control_table import RAD_PER_TICK
from trajgen.backends.dynamixel import open_port
from trajgen.robot import load_robot

ROBOT = "configs/robots/wx250s.toml"
DT = 0.005


@pytest.fixture
def arm():
    robot = load_robot(ROBOT)
    chain = chain_for_robot(robot, physics="mujoco", clock="lockstep", lockstep_dt=DT,
                            return_delay=0)
    chain.start()
    port = open_port(chain.port_path, 1_000_000)     # not the raw SDK port: see Chain
    yield robot, chain, port, PacketHandler(2.0)
    port.closePort()
    chain.stop()


def _ticks(servo, q):
    return int(round(servo.offset + servo.direction * q / RAD_PER_TICK))


def _angle(servo, ticks):
    if ticks >= 2**31:
        ticks -= 2**32
    return servo.direction * (ticks - servo.offset) * RAD_PER_TICK


def test_streamed_motion_tracks_through_the_physics(arm):
    robot, chain, port, ph = arm
    servos = [j.servo for j in robot.joints]
    for s in servos:
        assert ph.write1ByteTxRx(port, s.id, 64, 1) == (COMM_SUCCESS, 0)
    writer = GroupSyncWrite(port, ph, 116, 4)
    reader = GroupSyncRead(port, ph, 132, 4)
    for s in servos:
        reader.addParam(s.id)
    amplitude = np.array([0.6, 0.3, -0.3, 0.5, 0.4, 0.8])
    ticks = 400
    errors = []
    retries = 0
    for k in range(ticks):
        t = k * DT
        q = amplitude * math.sin(2 * math.pi * 0.25 * t) ** 2  # from rest, out and back
        writer.clearParam()
        for s, qi in zip(servos, q):
            writer.addParam(s.id, list(_ticks(s, qi).to_bytes(4, "little", signed=True)))
        assert writer.txPacket() == COMM_SUCCESS
        for _attempt in range(3):          # bounded retries, as a backend does
            if reader.fastSyncRead() == COMM_SUCCESS:
                break
            retries += 1
        else:
            pytest.fail("three fast sync reads in a row failed")
        present = np.array([_angle(s, reader.getData(s.id, 132, 4)) for s in servos])
        errors.append(present - q)
    errors = np.abs(np.array(errors))
    assert retries <= 4
    # lockstep: one control period of physics per Sync Write, whatever the wall clock did
    assert chain.shafts.time == pytest.approx(ticks * DT, abs=1e-9)
    # the position loop's lag: (gravity + inertia * acceleration) / kp, worst on the shoulder
    assert errors.max() < 0.1, errors.max(axis=0)
    assert errors[50:].mean() < 0.03
    assert errors.max() > 0.002            # it is physics answering, not an echo of the goal
    assert np.abs(chain.shafts.joint_positions() - present).max() < 1e-3


def test_torque_off_lets_gravity_win(arm):
    robot, chain, port, ph = arm
    servos = [j.servo for j in robot.joints]
    shoulder = servos[1]
    for s in servos:
        ph.write1ByteTxRx(port, s.id, 64, 1)
    for _ in range(200):                                                # 1 s of lockstep
        ph.write4ByteTxRx(port, shoulder.id, 116, _ticks(shoulder, 0.0))  # upright
    held = _angle(shoulder, ph.read4ByteTxRx(port, shoulder.id, 132)[0])
    assert held == pytest.approx(0.0, abs=0.08)  # the forearm's weight: ~0.045 rad of sag
    ph.write1ByteTxRx(port, shoulder.id, 64, 0)
    for _ in range(100):
        ph.write4ByteTxRx(port, shoulder.id, 116, _ticks(shoulder, 0.0))
    fallen = _angle(shoulder, ph.read4ByteTxRx(port, shoulder.id, 132)[0])
    assert fallen > held + 0.2               # limp: only damping and friction left


@pytest.mark.realtime
def test_realtime_clock_follows_the_wall_clock():
    with chain_for_robot(ROBOT, physics="mujoco", return_delay=0) as chain:
        port = open_port(chain.port_path, 1_000_000)
        ph = PacketHandler(2.0)
        for i in (1, 2, 4, 6, 7, 8):
            ph.write1ByteTxRx(port, i, 64, 1)
        start, wall = chain.shafts.time, time.monotonic()
        ph.write4ByteTxRx(port, 1, 116, 2048 + 500)                    # waist: a 0.77 rad step
        time.sleep(1.2)
        assert abs(ph.read4ByteTxRx(port, 1, 132)[0] - 2548) <= 10        # settled (underdamped)
        simulated, wall = chain.shafts.time - start, time.monotonic() - wall
        # the physics never runs ahead of the wall clock; it may lag by the chain thread's
        # stalls (each advance is capped at 0.1 s), not by much more
        assert wall - 0.3 < simulated <= wall + 0.01
        port.closePort()
