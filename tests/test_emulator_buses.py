"""A robot on several buses: one emulated chain per bus, each on its own pty at its own
baud (`trajgen emulate` prints ``NAME PATH`` per bus), fault options by ``NAME:ID``, and
with MuJoCo physics one world that every chain drives (the shared-shafts view)."""

import argparse
import contextlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from dynamixel_sdk import COMM_SUCCESS, GroupSyncWrite, PacketHandler

from sim.dynamixel import options
from sim.dynamixel.control_table import RAD_PER_TICK
from sim.dynamixel.shared_shafts import SharedShafts
from sim.dynamixel.shafts import ProfileShafts
from trajgen.backends.dynamixel import open_port
from trajgen.commands import emulate
from trajgen.commands.emulate import chains_for_robot
from trajgen.errors import ConfigError, InputError
from trajgen.robot import load_robot

ROOT = Path(__file__).resolve().parents[1]
GOAL, PRESENT, TORQUE = 116, 132, 64

#: two one-joint "arms", one per bus, in one MuJoCo world
PAIR_MJCF = """<mujoco model="pair">
  <option timestep="0.002"/>
  <worldbody>
    <body name="left_link" pos="0 0.3 0">
      <joint name="left_j" type="hinge" axis="0 0 1" damping="0.5"/>
      <geom type="capsule" fromto="0 0 0 0.2 0 0" size="0.02" mass="0.3"/>
    </body>
    <body name="right_link" pos="0 -0.3 0">
      <joint name="right_j" type="hinge" axis="0 0 1" damping="0.5"/>
      <geom type="capsule" fromto="0 0 0 0.2 0 0" size="0.02" mass="0.3"/>
    </body>
  </worldbody>
  <actuator>
    <position name="left_j" joint="left_j" kp="20" forcerange="-4 4"/>
    <position name="right_j" joint="right_j" kp="20" forcerange="-4 4"/>
  </actuator>
</mujoco>
"""

JOINT = """
[[joints]]
name = "{name}"
lower = -1.5
upper = 1.5
max_velocity = 3
max_acceleration = 10
bus = "{bus}"
servo = {{ id = {id}, model = "XM430-W350", offset = 2048, direction = 1 }}
"""


def _robot(tmp_path, joints, right_baud, name):
    """A robot on buses left (1 Mbps) and right (``right_baud``): ``joints`` (name, bus,
    id), on the two-joint MJCF."""
    (tmp_path / "pair.xml").write_text(PAIR_MJCF)
    # the MJCF carries left_j and right_j only: a robot with other joints has no model
    # (load_robot refuses a model that lacks a robot joint)
    in_model = {j for j, _, _ in joints} <= {"left_j", "right_j"}
    model = '[model]\nmjcf = "pair.xml"\n' if in_model else ""
    text = (f'name = "pair"\nrate_hz = 200\n{model}'
            f'[buses.left]\nbaud = 1000000\n[buses.right]\nbaud = {right_baud}\n')
    text += "".join(JOINT.format(name=j, bus=b, id=i) for j, b, i in joints)
    path = tmp_path / name
    path.write_text(text)
    return path


def _pair(tmp_path):
    """Buses left (1 Mbps, ids 1, 2) and right (57600, ids 1, 3)."""
    return _robot(tmp_path, [("left_j", "left", 1), ("left_k", "left", 2),
                             ("right_j", "right", 1), ("right_k", "right", 3)], 57_600,
                  "pair.toml")


def _one_joint_pair(tmp_path):
    """The MJCF's two joints, one per bus at 1 Mbps, for the MuJoCo world."""
    return _robot(tmp_path, [("left_j", "left", 1), ("right_j", "right", 1)], 1_000_000,
                  "pair1.toml")


def test_one_chain_per_bus_at_its_baud_with_its_servos(tmp_path):
    chains = chains_for_robot(_pair(tmp_path), return_delay=0)
    assert list(chains) == ["left", "right"]
    assert sorted(chains["left"].servos) == [1, 2] and sorted(chains["right"].servos) == [1, 3]
    assert (chains["left"].baud, chains["right"].baud) == (1_000_000, 57_600)
    ph = PacketHandler(2.0)
    for c in chains.values():
        c.start()
    try:
        left = open_port(chains["left"].port_path, 1_000_000)
        right = open_port(chains["right"].port_path, 57_600)
        assert ph.ping(left, 2)[1] == COMM_SUCCESS and ph.ping(left, 3)[1] != COMM_SUCCESS
        assert ph.ping(right, 3)[1] == COMM_SUCCESS and ph.ping(right, 2)[1] != COMM_SUCCESS
        # a goal on one bus moves that bus's servo only
        assert ph.write1ByteTxRx(right, 1, TORQUE, 1)[1] == 0
        assert ph.write4ByteTxRx(right, 1, GOAL, 2348)[1] == 0
        time.sleep(0.3)
        assert ph.read4ByteTxRx(right, 1, PRESENT)[0] == 2348
        assert ph.read4ByteTxRx(left, 1, PRESENT)[0] == 2048
        left.closePort()
        right.closePort()
    finally:
        for c in chains.values():
            c.stop()


def test_the_switch_interval_comes_back_when_the_last_chain_stops(tmp_path):
    before = sys.getswitchinterval()
    chains = list(chains_for_robot(_pair(tmp_path)).values())
    for c in chains:
        c.start()
    assert sys.getswitchinterval() < before
    chains[0].stop()
    assert sys.getswitchinterval() < before           # the other chain still serves
    chains[1].stop()
    assert sys.getswitchinterval() == before


def test_a_single_bus_robot_is_a_dict_of_its_one_chain():
    chains = chains_for_robot(ROOT / "configs/robots/wx250s.toml")
    assert list(chains) == ["bus"] and sorted(chains["bus"].servos) == [1, 2, 4, 6, 7, 8]


def test_chain_for_robot_asks_which_bus_of_several(tmp_path):
    path = _pair(tmp_path)
    with pytest.raises(ConfigError, match="robot on several buses"):
        emulate.chain_for_robot(path)
    assert sorted(emulate.chain_for_robot(path, bus="right").servos) == [1, 3]
    with pytest.raises(InputError, match="unknown bus"):
        emulate.chain_for_robot(path, bus="middle")


def _args(**kw):
    parser = argparse.ArgumentParser()
    options.add_arguments(parser)
    ns = parser.parse_args([])
    for k, v in kw.items():
        setattr(ns, k, v)
    return ns


def test_fault_options_name_a_servo_by_bus_when_the_id_is_on_both(tmp_path):
    chains = chains_for_robot(_pair(tmp_path), seed=0)
    options.arm_faults(chains, _args(vanish=["right:1@0"], silence=["2"],
                                     hardware_error=["right:3:0x20"],
                                     latency_spike=["left:50"]))
    left, right = chains["left"].faults, chains["right"].faults
    assert len(right._scheduled) == 1 and not left._scheduled     # the vanish at 0 s
    assert chains["right"].servo(3).hardware_error == 0x20        # at once
    assert chains["left"].servo(3 - 1).hardware_error == 0
    assert left._reply_faults and not right._reply_faults         # the latency spike
    assert chains["left"].faults.is_silent(2) and not chains["right"].faults.is_silent(2)
    with pytest.raises(InputError) as exc:
        options.arm_faults(chains, _args(vanish=["1@2"]))
    assert str(exc.value) == ("--vanish = '1@2': servo id on several buses; expected "
                              "NAME:ID with NAME one of ['left', 'right']")
    with pytest.raises(InputError, match="no bus of that name"):
        options.arm_faults(chains, _args(silence=["middle:1"]))
    with pytest.raises(InputError, match="no servo with that id on bus left"):
        options.arm_faults(chains, _args(expire_watchdog=["left:3"]))
    with pytest.raises(InputError, match=r"expected one of \['left:1', 'left:2', 'right:1'"):
        options.arm_faults(chains, _args(silence=["9"]))


def _trajgen(*args, **kw):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.Popen([sys.executable, "-m", "trajgen", *map(str, args)], cwd=ROOT,
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            **kw)


@contextlib.contextmanager
def _emulating(*args):
    """`trajgen emulate *args` serving until the test ends: its (NAME, PATH) lines for two
    buses, then SIGTERM must end it with exit 143; killed if the test failed first."""
    proc = _trajgen("emulate", *args)
    try:
        yield proc, [proc.stdout.readline().split() for _ in range(2)]
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=10) == 143
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def _cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def test_emulate_prints_a_line_per_bus_serves_both_idles_cheaply_and_ends_on_sigterm(tmp_path):
    with _emulating("--robot", _pair(tmp_path), "--return-delay-us", "0",
                    "--vanish", "right:3") as (proc, lines):
        assert [name for name, _ in lines] == ["left", "right"]
        paths = dict(lines)
        ph = PacketHandler(2.0)
        left = open_port(paths["left"], 1_000_000)
        right = open_port(paths["right"], 57_600)
        assert ph.ping(left, 1)[1] == COMM_SUCCESS and ph.ping(right, 1)[1] == COMM_SUCCESS
        assert ph.ping(right, 3)[1] != COMM_SUCCESS            # vanished, on its bus only
        left.closePort()
        right.closePort()
        cpu0, t0 = _cpu_seconds(proc.pid), time.monotonic()
        time.sleep(2.0)
        idle = (_cpu_seconds(proc.pid) - cpu0) / (time.monotonic() - t0)
        print(f"two idle chains: {idle:.1%} of a CPU")
        assert idle < 0.25                                     # select, no spinning


@pytest.mark.parametrize("args, message", [
    (["--vanish", "1"], "--vanish = '1': servo id on several buses; expected NAME:ID "
                        "with NAME one of ['left', 'right']"),
    (["--hardware-error", "1:0x20"], "--hardware-error = '1:0x20': servo id on several "
                                     "buses"),
    (["--silence", "up:1"], "--silence = 'up:1': no bus of that name"),
    (["--latency-spike", "up:5"], "--latency-spike = 'up:5': no bus of that name"),
    (["--position", "1=100"], "--position = '1=100': servo id on several buses"),
    (["--position", "right:3=9999999"], "--position = 'right:3=9999999': ticks out of range"),
    (["--position", "left:3=100"], "--position = 'left:3=100': no servo with that id"),
    (["--position", "3"], "--position = '3': not a start position"),
    (["--seed", "-1"], "--seed = -1: seed out of range; expected an integer in 0..4294967295"),
    (["--position", "right:3=4000", "--physics", "mujoco"],
     "--position = 'right:3=4000': start positions given with --physics mujoco"),
])
def test_emulate_refuses_an_ambiguous_or_bad_servo_in_one_line(tmp_path, args, message):
    proc = _trajgen("emulate", "--robot", _pair(tmp_path), *args)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and message in err, err


def test_a_start_position_a_turn_off(tmp_path):
    chains = chains_for_robot(_pair(tmp_path), positions=emulate._positions(
        load_robot(_pair(tmp_path)), ["right:3=6144", "2=100"]))
    assert chains["right"].servo(3).get("Present Position") == 6144
    assert chains["left"].servo(2).get("Present Position") == 100
    assert chains["left"].servo(1).get("Present Position") == 2048


# ---------------------------------------------------------------- one shared world
def _sync_goal(port, ph, dxl_id, ticks):
    group = GroupSyncWrite(port, ph, GOAL, 4)
    group.addParam(dxl_id, int(ticks).to_bytes(4, "little", signed=True))
    assert group.txPacket() == COMM_SUCCESS


def _run_pair(path, ticks=100, order=("right", "left")):
    """Both arms on their chains, lockstep: per tick one Sync Write on each bus, in
    ``order``, then the joint angles of the world."""
    chains = chains_for_robot(path, physics="mujoco", clock="lockstep", lockstep_dt=0.005,
                              return_delay=0)
    shared = chains["left"].shafts.shared
    for c in chains.values():
        c.start()
    ph = PacketHandler(2.0)
    ports = {n: open_port(c.port_path, 1_000_000) for n, c in chains.items()}
    try:
        for port in ports.values():
            assert ph.write1ByteTxRx(port, 1, TORQUE, 1)[1] == 0
        trace = []
        for k in range(ticks):
            goal = 2048 + min(k, 50) * 8
            for name in order:
                _sync_goal(ports[name], ph, 1, goal if name == "left" else 4096 - goal)
            deadline = time.monotonic() + 2.0
            while shared.time < (k + 1) * 0.005 - 1e-9 and time.monotonic() < deadline:
                time.sleep(0.0002)
            trace.append(shared.world.joint_positions())
        return np.array(trace), shared
    finally:
        for port in ports.values():
            port.closePort()
        for c in chains.values():
            c.stop()


def test_two_chains_drive_one_mujoco_world_once_per_tick_deterministically(tmp_path):
    path = _one_joint_pair(tmp_path)
    trace, shared = _run_pair(path)
    assert shared.steps == 100 and shared.time == pytest.approx(0.5)
    target = 400 * RAD_PER_TICK
    assert trace[-1] == pytest.approx([target, -target], abs=0.05)   # both arms moved
    again, _ = _run_pair(path, order=("left", "right"))   # whichever bus writes first
    assert np.array_equal(trace, again)


def test_lockstep_world_waits_for_every_bus_then_goes_on_alone():
    world = ProfileShafts()
    shared = SharedShafts(world, clock="lockstep", lockstep_wait=0.05)
    a, b = shared.view(), shared.view()
    ia, ib = a.add(0.0, 5.0, 50.0), b.add(0.0, 5.0, 50.0)
    a.set_torque(ia, True)
    a.set_goal(ia, 1.0)
    b.advance(0.01)                     # waits for a, which never writes: goes on alone
    assert shared.time == pytest.approx(0.01) and shared.steps == 1
    t = time.monotonic()
    b.advance(0.01)                     # a is no longer waited for
    assert time.monotonic() - t < 0.04 and shared.time == pytest.approx(0.02)
    a.advance(0.01)                     # a writes again: caught up, waited for again
    assert a.time == pytest.approx(0.02) and shared.time == pytest.approx(0.02)
    t = time.monotonic()
    a.advance(0.01)                     # a is ahead: waits 0.05 s for b, then goes on
    assert time.monotonic() - t >= 0.04 and shared.time == pytest.approx(0.03)
    b.advance(0.01)                     # b is back: caught up with a, no step
    assert shared.time == pytest.approx(0.03) and shared.steps == 3
    assert a.position(ia) > 0 and b.position(ib) == 0.0


def test_lockstep_world_steps_once_both_buses_wrote_the_tick():
    import threading

    shared = SharedShafts(ProfileShafts(), clock="lockstep", lockstep_wait=5.0)
    a, b = shared.view(), shared.view()
    done = threading.Event()
    threading.Thread(target=lambda: (a.advance(0.005), done.set()), daemon=True).start()
    time.sleep(0.05)
    assert not done.is_set() and shared.steps == 0      # a waits for b's tick
    b.advance(0.005)
    assert done.wait(1.0) and shared.steps == 1 and shared.time == pytest.approx(0.005)


@pytest.mark.realtime
def test_realtime_world_follows_the_latest_chain():
    shared = SharedShafts(ProfileShafts(), clock="realtime")
    a, b = shared.view(), shared.view()
    a.advance(0.02)
    b.advance(0.01)                     # b starts from the world's time
    assert shared.time == pytest.approx(0.03) and shared.steps == 2
    a.advance(0.005)                    # behind the latest: no step
    assert shared.time == pytest.approx(0.03) and shared.steps == 2


def test_emulate_with_mujoco_serves_both_arms_of_one_world(tmp_path):
    with _emulating("--robot", _one_joint_pair(tmp_path), "--physics", "mujoco",
                    "--return-delay-us", "0") as (_, lines):
        paths = dict(lines)
        ph = PacketHandler(2.0)
        ports = {n: open_port(p, 1_000_000) for n, p in paths.items()}
        for name, goal in (("left", 2348), ("right", 1748)):
            assert ph.write1ByteTxRx(ports[name], 1, TORQUE, 1) == (COMM_SUCCESS, 0)
            assert ph.write4ByteTxRx(ports[name], 1, GOAL, goal) == (COMM_SUCCESS, 0)
        time.sleep(1.0)                    # realtime: the world runs on the wall clock
        reached = {n: ph.read4ByteTxRx(p, 1, PRESENT)[0] for n, p in ports.items()}
        assert reached["left"] == pytest.approx(2348, abs=30)
        assert reached["right"] == pytest.approx(1748, abs=30)
        for port in ports.values():
            port.closePort()
