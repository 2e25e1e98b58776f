"""Adversarial corpus, the bus: ``trajgen run --backend dynamixel`` against the emulated
WidowX chain (the real dynamixel-sdk on a pty, tests/adversarial/sandbox.py or a real
subprocess for signals) with the emulator's fault injection, at open and during the run.

What issue 9 expects: a contradiction of the config (a servo of another model, a missing
id that answers nothing to a broadcast ping either) is bad input, exit 2; the bus
misbehaving (no reply after the retries, corrupt replies, a servo in hardware error) is a
fault, exit 1, with its cause named; a failed stop is a fault naming the stop, never exit
0; SIGINT -> 130 and SIGTERM -> 143 with the stop policy applied, proven by the
emulator's own state.  Never a traceback, always one JSON object under --json.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "adversarial"))
from corpus import (ROOT, assert_bad_input, assert_clean, describe, finish,  # noqa: E402
                    motion_doc, mutate, robot_doc, to_toml)

from sim.dynamixel.faults import OVERLOAD, Faults  # noqa: E402
from trajgen.commands.emulate import chain_for_robot  # noqa: E402
from trajgen.log import TickLog  # noqa: E402
from trajgen.robot import load_robot  # noqa: E402

IDS = (1, 2, 4, 6, 7, 8)
#: a 1 s Bus Watchdog: a loaded host must not see expiries the host never caused
SLOW_WATCHDOG = ["--option", "watchdog_ms=1000"]
#: "the cause named": words a fault about lost or bad statuses uses
NO_REPLY = re.compile(r"no (status|reply)|not answer|timed? ?out|lost|drop|attempts", re.I)


@pytest.fixture
def files(tmp_path):
    """(motion, robot, cwd): a 1 s motion for the corpus robot."""
    robot = tmp_path / "robot.toml"
    robot.write_text(to_toml(robot_doc()))
    motion = tmp_path / "motion.toml"
    motion.write_text(to_toml(motion_doc(duration=1.0)))
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    return motion, robot, cwd


@pytest.fixture
def chain():
    c = chain_for_robot(load_robot(ROOT / "configs/robots/wx250s.toml"), return_delay=0,
                        faults=Faults(seed=7))
    c.start()
    yield c
    c.stop()


def _run_argv(motion, chain_or_path, *extra, log=None):
    port = chain_or_path if isinstance(chain_or_path, str) else chain_or_path.port_path
    argv = ["run", motion, "--backend", "dynamixel", "--port", port, "--clock", "lockstep",
            "--json", "--quiet", "--no-plot", *SLOW_WATCHDOG, *extra]
    return argv + (["--log", log] if log is not None else [])


def _when(predicate, action, timeout=30.0):
    """Run ``action()`` once, in a thread, as soon as ``predicate()`` holds."""
    done = threading.Event()

    def watch():
        deadline = time.monotonic() + timeout
        while not done.is_set() and time.monotonic() < deadline:
            if predicate():
                action()
                return
            time.sleep(0.0005)

    thread = threading.Thread(target=watch, daemon=True)
    thread.start()
    return done


def _streaming(chain):
    """True once goals that are not the start pose reach the waist (the stream runs)."""
    return lambda: chain.servo(1).torque and chain.servo(1).get_stored("Goal Position") > 2052


def _fault_line(stderr: str) -> str:
    lines = [l for l in stderr.splitlines() if l.startswith(("trajgen: fault:", "trajgen: error:"))]
    return "\n".join(lines)


def _assert_fault(argv, answer, *patterns):
    """Exit 1, the cause named on stderr (and in --json's fault), no traceback."""
    why = describe(argv, answer)
    assert_clean(argv, answer)
    assert answer["rc"] == 1, f"exit {answer['rc']}, not 1 (a fault of the bus)" + why
    line = _fault_line(answer["stderr"])
    assert line, "no 'trajgen: fault:' or 'trajgen: error:' line" + why
    obj = json.loads(answer["stdout"])
    assert obj.get("ok") is False, "--json says ok" + why
    for pattern in patterns:
        assert re.search(pattern, line, re.I), f"the fault does not name {pattern!r}" + why


def _assert_log_complete(log, obj, argv, answer):
    """One row per tick up to the stop (the faulted tick's own row included)."""
    rows = TickLog.load(log)
    n = len(rows["tick"])
    assert n > 0 and n - (obj["ticks"] + obj["skipped"]) in (0, 1), \
        f"log of {n} rows for {obj['ticks']} + {obj['skipped']} ticks" + describe(argv, answer)
    assert np.array_equal(rows["tick"], np.arange(n)), "log rows missing" + describe(argv, answer)


# ---------------------------------------------------------------------------- at open
def test_a_missing_id_that_no_broadcast_ping_finds_is_bad_input(sandbox, files, chain):
    motion, robot, cwd = files
    robot.write_text(to_toml(mutate(robot_doc(), ("joints", 5, "servo", "id"), 9)))
    argv = _run_argv(motion, chain, "--robot", robot)
    answer = sandbox.cli(argv, cwd)
    assert answer["rc"] == 2, describe(argv, answer)
    line = _fault_line(answer["stderr"])
    assert "id 9" in line or "9" in line.split("no reply from")[-1], describe(argv, answer)
    assert_clean(argv, answer)


def test_a_servo_of_another_model_is_bad_input(sandbox, files, chain):
    motion, robot, cwd = files
    robot.write_text(to_toml(mutate(robot_doc(), ("joints", 5, "servo", "model"),
                                    "XM430-W350")))
    argv = _run_argv(motion, chain, "--robot", robot)
    answer = sandbox.cli(argv, cwd)
    assert answer["rc"] == 2, describe(argv, answer)
    assert "XL430-W250" in answer["stderr"] and "wrist_rotate" in answer["stderr"], \
        describe(argv, answer)
    assert_clean(argv, answer)


@pytest.mark.parametrize("inject, cause", [
    (lambda f: f.drop_replies(0.9, seed=3), NO_REPLY.pattern),
    # its own four pings lost, its answer to the broadcast ping heard: it is there (a
    # servo whose every status is lost, broadcast included, is a missing id: exit 2)
    (lambda f: f.drop_replies(1.0, ids=4, count=4), NO_REPLY.pattern),
    (lambda f: f.corrupt_crc(), r"crc|corrupt"),
    (lambda f: f.corrupt_crc(rate=0.7, seed=2), r"crc|corrupt"),
], ids=["90%-replies-lost", "own-pings-of-id-4-lost", "every-reply-corrupt",
        "70%-replies-corrupt"])
def test_bus_trouble_at_open_is_a_fault_with_its_cause(sandbox, files, chain, inject, cause):
    # the servos are there (they answer a broadcast ping), the bus loses or breaks their
    # statuses: not "the chain does not match the config", not bad input
    motion, _, cwd = files
    inject(chain.faults)
    argv = _run_argv(motion, chain)
    answer = sandbox.cli(argv, cwd, timeout=60)
    _assert_fault(argv, answer, cause)
    assert "does not match the robot config" not in answer["stderr"], describe(argv, answer)


def test_a_servo_already_in_hardware_error_is_a_fault(sandbox, files, chain):
    motion, _, cwd = files
    chain.faults.hardware_error(4, OVERLOAD)
    argv = _run_argv(motion, chain)
    answer = sandbox.cli(argv, cwd, timeout=60)
    _assert_fault(argv, answer, r"hardware error", r"elbow|id 4")


def test_a_port_whose_emulator_was_killed(sandbox, files):
    motion, robot, cwd = files
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen([sys.executable, "-m", "trajgen", "emulate", "--robot", robot,
                             "--return-delay-us", "0"], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    path = proc.stdout.readline().strip()
    proc.kill()
    proc.wait()
    argv = _run_argv(motion, path)
    answer = sandbox.cli(argv, cwd)
    assert_clean(argv, answer)
    assert answer["rc"] in (1, 2) and path in answer["stderr"], describe(argv, answer)
    assert not [p for p in cwd.rglob("*") if p.is_file()], describe(argv, answer)


# ---------------------------------------------------------------------------- during the run
@pytest.mark.parametrize("fault, words", [
    (lambda c: c.faults.vanish(4), (r"elbow \(id 4\)", NO_REPLY.pattern)),
    (lambda c: c.faults.hardware_error(7, OVERLOAD), (r"wrist_angle \(id 7\)", r"overload")),
    (lambda c: c.faults.corrupt_crc(), (r"crc|corrupt",)),
], ids=["servo-vanishes", "overload", "replies-turn-corrupt"])
@pytest.mark.parametrize("policy", ["hold", "torque_off"])
def test_a_fault_during_the_run(sandbox, files, chain, fault, words, policy):
    motion, _, cwd = files
    log = cwd / "log.csv"
    stop = _when(_streaming(chain), lambda: fault(chain))
    argv = _run_argv(motion, chain, "--stop-policy", policy, log=log)
    try:
        answer = sandbox.cli(argv, cwd, timeout=60)
    finally:
        stop.set()
    _assert_fault(argv, answer, *words)
    obj = json.loads(answer["stdout"])
    assert obj["stopped"] == "fault", describe(argv, answer)
    _assert_log_complete(log, obj, argv, answer)
    reachable = [i for i in IDS if i not in (4, 7)]
    if policy == "torque_off":
        assert not any(chain.servo(i).torque for i in reachable), \
            "torque_off: torque still on after the fault" + describe(argv, answer)


def test_torque_off_unconfirmed_at_the_stop_is_a_fault(sandbox, files, chain):
    # The stream itself reads nothing (read_every beyond the motion, no health reads), so
    # a servo that stops replying mid-run is noticed only by the stop's read-back of
    # Torque Enable: the run went to its end, the stop did not.  Issue 9: exit 0, nothing
    # on stderr, "stopped": "done" beside the fault.
    motion, _, cwd = files
    stop = _when(_streaming(chain), lambda: chain.faults.silence(4))
    argv = _run_argv(motion, chain, "--stop-policy", "torque_off", "--option",
                     "read_every=100000", "--option", "health_every=0")
    try:
        answer = sandbox.cli(argv, cwd, timeout=60)
    finally:
        stop.set()
    why = describe(argv, answer)
    assert_clean(argv, answer)
    obj = json.loads(answer["stdout"])
    assert chain.faults.counters["silenced"] > 0, "the silence never took effect" + why
    assert answer["rc"] == 1, f"a failed stop exited {answer['rc']}" + why
    assert obj["ok"] is False and obj["stopped"] != "done", "--json calls it done" + why
    assert re.search(r"torque off|stop", obj["fault"] or "", re.I), why
    assert re.search(r"trajgen: fault:.*(torque off|stop)", answer["stderr"], re.I), \
        "the failed stop is not on stderr" + why
    assert "elbow" in answer["stderr"], why


# ---------------------------------------------------------------------------- signals
def _subprocess_run(argv, cwd):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.Popen([sys.executable, "-m", "trajgen", *map(str, argv)], cwd=cwd,
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_during_the_stream_stops_with_the_policy(files, chain, signum):
    motion, _, cwd = files
    motion.write_text(to_toml(motion_doc(duration=3.0)))
    log = cwd / "log.csv"
    argv = _run_argv(motion, chain, "--stop-policy", "torque_off", log=log)
    argv[argv.index("lockstep")] = "realtime"
    proc = _subprocess_run(argv, cwd)
    sent = threading.Event()
    watcher = _when(_streaming(chain), lambda: (time.sleep(0.2), proc.send_signal(signum),
                                                sent.set()))
    answer = finish(proc)
    watcher.set()
    why = describe(argv, answer)
    assert sent.is_set(), "the stream never started" + why
    assert "Traceback" not in answer["stderr"], why
    assert answer["rc"] == 128 + signum, f"exit {answer['rc']}, not {128 + signum}" + why
    obj = json.loads(answer["stdout"])
    assert obj["stopped"] == "signal" and obj["fault"] is None, why
    assert not any(chain.servo(i).torque for i in IDS), "torque_off was not applied" + why
    _assert_log_complete(log, obj, argv, answer)


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_while_the_backend_opens_ends_cleanly(files, chain, signum):
    # every reply 20 ms late (inside the SDK's timeout): the open takes seconds, and the
    # signal lands in it, after the first packets
    motion, _, cwd = files
    chain.faults.latency_spike(20, count=100_000)
    argv = _run_argv(motion, chain, "--stop-policy", "torque_off")
    proc = _subprocess_run(argv, cwd)
    sent = threading.Event()
    watcher = _when(lambda: chain.stats["packets"] >= 12,
                    lambda: (proc.send_signal(signum), sent.set()))
    answer = finish(proc)
    watcher.set()
    why = describe(argv, answer)
    assert sent.is_set(), "the open never started" + why
    assert "Traceback" not in answer["stderr"], "traceback" + why
    assert answer["rc"] == 128 + signum, f"exit {answer['rc']}, not {128 + signum}" + why
    try:
        obj = json.loads(answer["stdout"])
    except ValueError:
        obj = None
    assert isinstance(obj, dict), "--json: not one JSON object" + why
    assert not any(chain.servo(i).torque for i in IDS), "torque_off was not applied" + why


def test_a_killed_emulator_during_the_stream_is_a_fault(files):
    motion, robot, cwd = files
    motion.write_text(to_toml(motion_doc(duration=3.0)))
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    emulator = subprocess.Popen([sys.executable, "-m", "trajgen", "emulate", "--robot", robot,
                                 "--return-delay-us", "0"], cwd=ROOT, env=env,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        path = emulator.stdout.readline().strip()
        log = cwd / "log.csv"
        argv = _run_argv(motion, path, log=log)
        argv[argv.index("lockstep")] = "realtime"
        proc = _subprocess_run(argv, cwd)
        line = proc.stderr.readline()
        while line and "streaming" not in line:
            line = proc.stderr.readline()
        time.sleep(0.3)
        emulator.kill()
        answer = finish(proc)
    finally:
        if emulator.poll() is None:
            emulator.kill()
        emulator.wait()
    _assert_fault(argv, answer)
    obj = json.loads(answer["stdout"])
    assert obj["stopped"] == "fault", describe(argv, answer)
    _assert_log_complete(log, obj, argv, answer)
