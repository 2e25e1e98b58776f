"""Adversarial corpus, several buses and the emulator: `trajgen run` on the bimanual robot
(configs/robots/aloha_vx300s.toml, one bus per arm) with one bus's port bad or lost, and
`trajgen emulate` itself (its flags, its signals at every phase), each as a real process.

What issue 19 expects: a command refused as bad input touches no servo on any bus (the
other arm's Torque Enable still 0, read back from its emulator over the wire); a bus that
vanishes mid-run is a fault (exit 1) that stops both arms with the policy; the emulator
keeps the exit codes every command keeps (2 bad input on one line, nothing on stdout;
130 / 143 on SIGINT / SIGTERM, whatever it was doing), never a traceback.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from dynamixel_sdk import COMM_SUCCESS, PacketHandler

sys.path.insert(0, str(Path(__file__).resolve().parent / "adversarial"))
from corpus import ROOT, describe, finish  # noqa: E402

from sim.dynamixel.bus import Chain, ServoSpec  # noqa: E402
from trajgen.backends.dynamixel import open_port  # noqa: E402
from trajgen.robot import load_robot  # noqa: E402

ALOHA = ROOT / "configs" / "robots" / "aloha_vx300s.toml"
MIRROR = ROOT / "configs" / "motions" / "bimanual_mirror.toml"
WIDOWX = ROOT / "configs" / "robots" / "wx250s.toml"
SLOW_WATCHDOG = ["--option", "watchdog_ms=1000"]
TORQUE_ENABLE, OPERATING_MODE = 64, 11


def _trajgen(*argv, **kw):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.Popen([sys.executable, "-m", "trajgen", *map(str, argv)], cwd=ROOT,
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, **kw)


@contextlib.contextmanager
def _emulating(robot, *args):
    """`trajgen emulate --robot ROBOT` in its own process: (process, {bus: pty path})."""
    proc = _trajgen("emulate", "--robot", robot, "--return-delay-us", "0", *args)
    try:
        n = len(load_robot(robot).buses)
        lines = [proc.stdout.readline().split() for _ in range(n)]
        assert all(lines), proc.stderr.read() if proc.poll() is not None else lines
        yield proc, ({"bus": lines[0][0]} if n == 1 else dict(lines))
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait()


def _read_each(path: str, ids, address: int) -> dict[int, int]:
    """Item ``address`` (1 byte) of each servo, read over the wire from its emulator."""
    port = open_port(path, 1_000_000)
    try:
        ph = PacketHandler(2.0)
        out = {}
        for i in ids:
            value, result, error = ph.read1ByteTxRx(port, i, address)
            assert result == COMM_SUCCESS and error == 0, (i, result, error)
            out[i] = value
        return out
    finally:
        port.closePort()


# ------------------------------------------------------------------ one bus's port bad
LEFT_IDS = [j.servo.id for j in load_robot(ALOHA).joints if j.bus == "left"]


@pytest.mark.parametrize("right", ["missing", "no such device", "a folder", "a regular file",
                                   "/dev/null", "the left arm's port"])
def test_a_bad_port_on_one_bus_leaves_the_other_arm_untouched(tmp_path, right):
    with _emulating(ALOHA) as (emulator, ports):
        before = _read_each(ports["left"], LEFT_IDS, OPERATING_MODE)
        bad = {"missing": [],
               "no such device": ["--port", f"right={tmp_path / 'ttyUSB7'}"],
               "a folder": ["--port", f"right={tmp_path}"],
               "a regular file": ["--port", f"right={MIRROR}"],
               "/dev/null": ["--port", "right=/dev/null"],
               "the left arm's port": ["--port", f"right={ports['left']}"]}[right]
        argv = ["run", MIRROR, "--backend", "dynamixel", "--port", f"left={ports['left']}",
                *bad, "--json", "--quiet", "--no-plot", "--log", tmp_path / "log.csv",
                *SLOW_WATCHDOG]
        answer = finish(_trajgen(*argv))
        why = describe(argv, answer)
        assert answer["rc"] == 2, why
        lines = answer["stderr"].strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("trajgen: error: "), why
        assert "right" in lines[0], "the refusal does not name the bus" + why
        assert isinstance(json.loads(answer["stdout"]), dict), why
        assert not (tmp_path / "log.csv").exists(), why
        # the left arm, whose bus opened and answered: never torqued, never configured
        assert set(_read_each(ports["left"], LEFT_IDS, TORQUE_ENABLE).values()) == {0}, why
        assert _read_each(ports["left"], LEFT_IDS, OPERATING_MODE) == before, why
        assert emulator.poll() is None


# ------------------------------------------------------------------ a bus that vanishes
def _arm_chain(robot, bus):
    specs = [ServoSpec(j.servo.id, j.servo.model, j.servo.offset)
             for j in robot.joints if j.bus == bus]
    chain = Chain(specs, return_delay=0)
    chain.start()
    return chain


def test_a_bus_that_vanishes_mid_run_stops_both_arms(tmp_path):
    robot = load_robot(ALOHA)
    chains = {bus: _arm_chain(robot, bus) for bus in robot.bus_names}
    try:
        argv = ["run", MIRROR, "--backend", "dynamixel", "--clock", "realtime",
                "--stop-policy", "torque_off", "--json", "--quiet", "--no-plot",
                "--log", tmp_path / "log.csv", *SLOW_WATCHDOG,
                *[a for b, c in chains.items() for a in ("--port", f"{b}={c.port_path}")]]
        proc = _trajgen(*argv)
        left = chains["left"].servo(LEFT_IDS[0])
        deadline = time.monotonic() + 60
        while not (left.torque and chains["left"].stats["writes"] > 200):
            assert proc.poll() is None and time.monotonic() < deadline, finish(proc)
            time.sleep(0.01)
        chains["right"].stop()                    # the right arm's adapter unplugged
        answer = finish(proc)
    finally:
        for chain in chains.values():
            chain.stop()
    why = describe(argv, answer)
    assert "Traceback" not in answer["stderr"], why
    assert answer["rc"] == 1, why
    obj = json.loads(answer["stdout"])
    assert obj["stopped"] == "fault" and "right" in obj["fault"], why
    assert not any(s.torque for s in chains["left"].servos.values()), \
        "the left arm kept its torque" + why


# ------------------------------------------------------------------ emulate itself
@pytest.mark.parametrize("args, words", [
    (["--robot", "/nonexistent/robot.toml"], ["/nonexistent/robot.toml"]),
    (["--robot", ALOHA, "--baud", "12345"], ["--baud", "12345"]),
    (["--robot", ALOHA, "--silence", "9"], ["--silence", "left:", "right:"]),
    (["--robot", ALOHA, "--position", "left:1=99999999"], ["--position"]),
    (["--robot", ALOHA, "--hand", "/nonexistent/hand.csv"], ["/nonexistent/hand.csv"]),
    (["--robot", ALOHA, "--lockstep-dt", "-1"], ["lockstep"]),
    (["--robot", ALOHA, "--drop-rate", "nan"], ["--drop-rate"]),
])
def test_emulate_refuses_bad_flags_on_one_line(args, words):
    answer = finish(_trajgen("emulate", *args), timeout=30)
    why = describe(["emulate", *args], answer)
    assert answer["rc"] == 2 and answer["stdout"] == "", why
    lines = answer["stderr"].strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("trajgen: error: "), why
    for word in words:
        assert word in lines[0], f"{word!r} not named" + why


def _stream_until_moving(ports, tmp_path):
    """A `trajgen run` of the WidowX's wave on the emulator, returned once it streams."""
    proc = _trajgen("run", ROOT / "configs" / "motions" / "wave_hello.toml", "--backend",
                    "dynamixel", "--port", ports["bus"], "--clock", "realtime", "--quiet",
                    "--no-plot", "--log", tmp_path / "log.csv", *SLOW_WATCHDOG)
    line = proc.stderr.readline()
    while line and "streaming" not in line:
        line = proc.stderr.readline()
    return proc


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
@pytest.mark.parametrize("phase", ["serving", "a client streaming", "two buses"])
def test_emulate_exits_128_plus_the_signal_whatever_it_was_doing(tmp_path, signum, phase):
    robot = ALOHA if phase == "two buses" else WIDOWX
    client = None
    with _emulating(robot) as (emulator, ports):
        if phase == "a client streaming":
            client = _stream_until_moving(ports, tmp_path)
            time.sleep(0.2)
        emulator.send_signal(signum)
        answer = finish(emulator, timeout=20)
    if client is not None:
        client_answer = finish(client)
        # the client lost its bus: a fault, not a hang nor a traceback
        assert client_answer["rc"] == 1 and "Traceback" not in client_answer["stderr"], \
            client_answer["stderr"][-2000:]
    why = describe(["emulate", "--robot", robot], answer)
    assert answer["rc"] == 128 + signum, f"exit {answer['rc']}" + why
    assert answer["stderr"] == "", why
    for path in ports.values():
        assert not os.path.exists(path) or not os.access(path, os.R_OK | os.W_OK) or \
            _pty_is_closed(path), f"{path} still served" + why


def _pty_is_closed(path: str) -> bool:
    """A pty slave whose master end is gone: opening it fails, or reading it says EIO."""
    try:
        fd = os.open(path, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
    except OSError:
        return True
    try:
        os.read(fd, 1)
    except BlockingIOError:
        return False
    except OSError:
        return True
    finally:
        os.close(fd)
    return True


def test_a_second_signal_while_emulate_stops_still_exits_once_cleanly():
    with _emulating(WIDOWX) as (emulator, ports):
        emulator.send_signal(signal.SIGTERM)
        emulator.send_signal(signal.SIGINT)
        answer = finish(emulator, timeout=20)
    assert answer["rc"] in (130, 143) and "Traceback" not in answer["stderr"], answer


def test_emulate_serves_a_second_client_after_the_first_left(tmp_path):
    # a client that dies without closing cleanly must not take the emulator with it
    with _emulating(WIDOWX) as (emulator, ports):
        first = _stream_until_moving(ports, tmp_path)
        first.kill()
        first.wait()
        ids = [j.servo.id for j in load_robot(WIDOWX).joints]
        assert len(_read_each(ports["bus"], ids, TORQUE_ENABLE)) == len(ids)
        assert emulator.poll() is None
        emulator.send_signal(signal.SIGTERM)
        assert finish(emulator, timeout=20)["rc"] == 143


def test_threads_left_running_do_not_block_the_exit():
    # nothing of the emulator outlives its exit (no thread keeps the process alive)
    with _emulating(ALOHA) as (emulator, ports):
        stopper = threading.Timer(0.3, emulator.send_signal, (signal.SIGTERM,))
        stopper.start()
        t = time.monotonic()
        answer = finish(emulator, timeout=20)
        stopper.join()
    assert answer["rc"] == 143 and time.monotonic() - t < 10, answer
