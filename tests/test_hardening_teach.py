"""Issue 19, A1: every way out of `trajgen teach` keeps the promises `run` keeps.

SIGINT and SIGTERM at every phase (while the backend opens, while recording, during the
final hold; lockstep and realtime clocks), a servo that stops answering, one in hardware
error, a bus that goes quiet for a moment, a bus that is lost, an open that faults (teach
and run: the one door of the open): afterwards every servo that still answers has Torque
Enable 1 with its goal at its present position, read back from the emulator's control
table (not from trajgen's account), the ones that do not are named on stderr, the file
holds what was taught (or stderr says it was not written), and the exit code is 128 +
signal, or 1 for a fault.  The CLI runs in a fork of the sandbox (one case as its own
``python -m trajgen`` process) against the emulated chain of this process on a pty (the
real dynamixel-sdk); a spy on the chain's packets sends the signal (or arms the fault)
while the CLI waits for a status, i.e. with a transaction in flight.  Bad input is
refused before any port opens (the sandbox's spy on every backend's open).  The hold
itself is also tested in process: no goal to a servo it cannot read, a fired Bus Watchdog
cleared, two buses.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from sim.dynamixel.hand import load_hand
from sim.dynamixel.protocol import Instruction
from trajgen.backends import get_backend
from trajgen.cli import main
from trajgen.commands.emulate import chain_for_robot
from trajgen.motion import load_motion
from trajgen.robot import load_robot

sys.path.insert(0, str(Path(__file__).resolve().parent / "adversarial"))
from corpus import assert_bad_input  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
OMX = ROOT / "configs" / "robots" / "open_manipulator_x.toml"
HAND = ROOT / "configs" / "teach" / "omx_hand.csv"
IDS = (11, 12, 13, 14)
RATE = 200.0
ENV = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
#: three presses at the scripted hand's rests (its first move is from 0.3 to 1.3 s), all
#: before the signal at goal write 340 (1.7 s), q long after
LONG_KEYS = "0.2\n0.3\n1.5\n30 q\n"
#: the same presses, q before any signal: the recording ends by itself
SHORT_KEYS = "0.2\n0.3\n1.5\n1.6 q\n"
#: the goal write (the tick) at which a fault or signal comes while recording
RECORD_TICK = 340


def _is_goal_sync_write(item) -> bool:
    return (getattr(item, "instruction", None) == Instruction.SYNC_WRITE
            and getattr(item, "params", b"")[:2] == bytes((116, 0)))


def _phase(name: str, tick: int = RECORD_TICK):
    """A predicate on the chain's packets that is true once, at the phase ``name`` (for
    "record": at goal write ``tick``)."""
    count = {"n": 0}

    def opening(item):
        # the open's Torque Enable 0 at the second servo: the first is without torque
        return (getattr(item, "instruction", None) == Instruction.WRITE
                and item.id == IDS[1] and item.params == bytes((64, 0, 0)))

    def recording(item):
        count["n"] += _is_goal_sync_write(item)
        return count["n"] == tick

    def holding(item):
        # the hold's second Torque Enable 1 (its goals are written): Torque Enable goes
        # 0 then 1 at each servo in the open, 0 at the release, then 1 in the hold
        if getattr(item, "instruction", None) != Instruction.WRITE or \
                item.params[:2] != bytes((64, 0)):
            return False
        count["n"] += 1
        return count["n"] == 3 * len(IDS) + 2

    return {"open": opening, "record": recording, "hold": holding}[name]


class _Ran:
    """What a teach case did: ``returncode``, ``stdout_text``, ``stderr_text``, and
    ``table`` (:func:`_table` of every servo once it ended)."""


def _teach(sandbox, tmp_path, clock, trigger, act, keys=LONG_KEYS, extra=(),
           torque_on=True, process=False, timeout=60, reader_leaves=False, verb=None):
    """``trajgen teach`` on an emulated OpenManipulator-X (the scripted hand of
    configs/teach), with ``act(chain, pid)`` run on the chain's thread at the first packet
    ``trigger`` accepts, while the CLI waits for its status.  The CLI runs in a fork of
    the sandbox (or, with ``process``, as ``python -m trajgen``, whose stdout is closed
    at once when ``reader_leaves``).  Returns (what it did, the output path, whether the
    trigger fired)."""
    chain = chain_for_robot(load_robot(OMX), clock=clock, lockstep_dt=1 / RATE,
                            hand=load_hand(HAND), return_delay=0)
    if torque_on:                  # an arm that holds, as the last session left it
        for dxl in IDS:
            chain.servo(dxl).write(64, b"\x01")
    pidfile = tmp_path / "teach.pid"
    state = {"fired": False}
    original = chain._replies

    def spy(item, now):
        if not state["fired"] and trigger(item):
            state["fired"] = True
            for _ in range(1000):
                if pidfile.exists():
                    break
                time.sleep(0.01)
            act(chain, int(pidfile.read_text()))
        return original(item, now)

    chain._replies = spy
    keys_file = tmp_path / "keys.txt"
    keys_file.write_text(keys)
    out = tmp_path / "taught.toml"
    argv = (["teach", str(OMX), "--port", None, "--clock", clock, "--keys", str(keys_file),
             "--kind", "monotone", "-o", str(out), *extra] if verb is None else
            [verb[0], verb[1], "--port", None, "--clock", clock, *verb[2:]])
    ran = _Ran()
    chain.start()
    try:
        argv[3] = chain.port_path
        if process:
            proc = subprocess.Popen([sys.executable, "-m", "trajgen", *argv], cwd=ROOT,
                                    env=ENV, stdout=subprocess.PIPE,
                                    stderr=subprocess.PIPE, text=True)
            pidfile.write_text(str(proc.pid))
            if reader_leaves:
                proc.stdout.close()
                proc.stdout = None
            try:
                ran.stdout_text, ran.stderr_text = proc.communicate(timeout=timeout)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.communicate()
                raise
            ran.returncode = proc.returncode
        else:
            answer = sandbox.cli(argv, tmp_path, timeout=timeout, pidfile=pidfile)
            assert not answer["timed_out"], answer["stderr"]
            ran.returncode = (-answer["signal"] if answer["signal"] is not None
                              else answer["rc"])
            ran.stdout_text, ran.stderr_text = answer["stdout"], answer["stderr"]
            assert not answer["warnings"], answer["warnings"]
        ran.table = _table(chain, IDS, "Bus Watchdog")
    finally:
        chain.stop()
    return ran, out, state["fired"]


def _table(chain, ids, *items):
    """What the servos ``ids`` hold now, straight from their control tables (the present
    values refreshed from the shafts): id -> (torque, Goal Position, Present Position,
    then ``items``)."""
    out = {}
    with chain.lock:
        for dxl in ids:
            servo = chain.servo(dxl)
            servo.refresh()
            out[dxl] = (servo.torque, servo.get_stored("Goal Position"),
                        servo.get_stored("Present Position"),
                        *(servo.get_stored(item) for item in items))
    return out


def _kill(signum):
    return lambda chain, pid: os.kill(pid, signum)


def _assert_held(proc, ids=IDS):
    for dxl in ids:
        torque, goal, present = proc.table[dxl][:3]
        assert torque, f"id {dxl} left without torque: {proc.stderr_text}"
        assert abs(goal - present) <= 1, f"id {dxl} goal {goal} present {present}"


def _assert_clean_exit(proc, code):
    assert proc.returncode == code, proc.stderr_text
    assert "Traceback" not in proc.stderr_text and "Warning" not in proc.stderr_text


# ------------------------------------------------------------------ signals at every phase
@pytest.mark.parametrize("phase, clock, signum, process", [
    ("open", "lockstep", signal.SIGINT, False), ("open", "realtime", signal.SIGTERM, False),
    ("record", "lockstep", signal.SIGTERM, False), ("record", "realtime", signal.SIGINT, False),
    ("record", "lockstep", signal.SIGINT, False),
    # one case as its own `python -m trajgen` process, as a user runs it
    ("record", "realtime", signal.SIGTERM, True),
    ("hold", "lockstep", signal.SIGTERM, False), ("hold", "realtime", signal.SIGINT, False),
])
@pytest.mark.realtime
def test_a_signal_at_any_phase_holds_every_servo_and_exits_128_plus_it(
        sandbox, tmp_path, phase, clock, signum, process):
    keys = SHORT_KEYS if phase == "hold" else LONG_KEYS
    proc, out, fired = _teach(sandbox, tmp_path, clock, _phase(phase), _kill(signum),
                              keys=keys, process=process)
    assert fired
    _assert_held(proc)
    _assert_clean_exit(proc, 128 + signum)
    name = signal.Signals(signum).name
    assert proc.stderr_text.rstrip().endswith(f"trajgen: interrupted by {name}")
    assert "torque back on, holding the present pose" in proc.stdout_text
    if phase == "open":
        # the open finished, nothing was released: nothing taught, and said so
        assert not out.exists()
        assert f"{out} not written" in proc.stderr_text
        assert "teaching joint1" not in proc.stdout_text
    else:
        # what was taught before the signal (3 presses by then), or all of it (hold)
        assert load_motion(out).times.size == 3
        assert "wrote" in proc.stdout_text
        if phase == "record":
            assert f"before it was interrupted by {name}" in proc.stdout_text
            assert f"interrupted by {name}" in out.read_text().split("robot =")[0]


def test_a_signal_before_two_keyframes_says_nothing_was_written(sandbox, tmp_path):
    proc, out, fired = _teach(sandbox, tmp_path, "lockstep", _phase("record"),
                              _kill(signal.SIGINT), keys="0.2\n2.0\n3.0\n30 q\n")
    assert fired
    _assert_clean_exit(proc, 130)
    _assert_held(proc)
    assert not out.exists()
    assert (f"trajgen: interrupted by SIGINT: fewer than 2 keyframes (a motion has 2 or "
            f"more): {out} not written") in proc.stderr_text


def test_auto_interrupted_writes_the_fit_of_the_recording_so_far(sandbox, tmp_path):
    # at tick 50, before the hand's first move
    proc, out, fired = _teach(sandbox, tmp_path, "lockstep", _phase("record", 50),
                              _kill(signal.SIGTERM), extra=["--auto"])
    assert fired
    _assert_clean_exit(proc, 143)
    _assert_held(proc)
    motion = load_motion(out)
    # the recording's ticks 0 .. 49 (or 50: the signal comes during the write of 49)
    assert motion.times[-1] == pytest.approx(49.5 / RATE, abs=0.6 / RATE)


# ------------------------------------------------------------------ faults
def test_a_servo_that_stops_answering_is_named_and_the_others_hold(sandbox, tmp_path):
    proc, out, fired = _teach(sandbox, tmp_path, "lockstep", _phase("record"),
                              lambda chain, pid: chain.faults.vanish(13))
    assert fired
    _assert_clean_exit(proc, 1)
    _assert_held(proc, ids=(11, 12, 14))
    err = proc.stderr_text
    assert "teaching stopped: no status from joint3 (id 13)" in err
    assert ("torque not restored at joint3 (id 13): no status (Present Position read) "
            "(holding the present pose: joint1 (id 11), joint2 (id 12), joint4 (id 14))") \
        in err
    assert load_motion(out).times.size == 3          # what was taught before the fault
    assert "before it was stopped by a fault" in proc.stdout_text


@pytest.mark.realtime
def test_a_servo_in_hardware_error_is_named_and_the_others_hold(sandbox, tmp_path):
    # overload at joint2 (id 12): its Shutdown takes the torque and a Torque Enable 1 is
    # accepted without effect; the hold reads it back, names it, holds the others
    proc, out, fired = _teach(sandbox, tmp_path, "lockstep", _phase("record"),
                              lambda chain, pid: chain.faults.hardware_error(12, 0x20),
                              extra=["--joints", "joint1,joint3"])
    assert fired
    _assert_clean_exit(proc, 1)
    _assert_held(proc, ids=(11, 13, 14))
    assert "teaching stopped: hardware error: joint2 (id 12): overload" in proc.stderr_text
    assert ("torque not restored at joint2 (id 12): Torque Enable reads 0 after it was set"
            in proc.stderr_text)
    assert not proc.table[12][0]
    assert load_motion(out).times.size == 3


def test_a_bus_out_for_a_moment_still_gets_every_servo_held(sandbox, tmp_path):
    # one status held back 300 ms, and the emulator with it: the tick's read faults (its
    # retries take ~140 ms);
    # the hold keeps trying until the bus answers again
    proc, out, fired = _teach(sandbox, tmp_path, "lockstep", _phase("record"),
                              lambda chain, pid: chain.faults.latency_spike(300))
    assert fired
    _assert_clean_exit(proc, 1)
    _assert_held(proc)
    assert "teaching stopped: no status from joint1 (id 11)" in proc.stderr_text
    assert "torque back on, holding the present pose" in proc.stdout_text
    assert load_motion(out).times.size == 3


def test_a_lost_bus_names_every_servo_and_keeps_what_was_taught(sandbox, tmp_path):
    def unplug(chain, pid):
        # the adapter pulled out: the pty's master end closes under the CLI
        master, chain._master = chain._master, None
        os.close(master)

    proc, out, fired = _teach(sandbox, tmp_path, "realtime", _phase("record"), unplug)
    assert fired
    _assert_clean_exit(proc, 1)
    err = proc.stderr_text
    assert ("torque not restored at joint1 (id 11), joint2 (id 12), joint3 (id 13), "
            "joint4 (id 14)") in err and "(no servo of this bus holds)" in err
    assert load_motion(out).times.size == 3


# ------------------------------------------------------------------ the open
def test_one_signal_lets_the_open_finish_a_second_abandons_it(tmp_path):
    # A pty nobody answers and a 255 ms latency timer: every ping of the open waits about
    # a second.  One SIGINT is noted (the open would give the torque back); the second
    # abandons the open, as run's first does.
    master, slave = os.openpty()
    out = tmp_path / "never.toml"
    keys = tmp_path / "keys.txt"
    keys.write_text("0.1\n0.5\n1 q\n")
    proc = subprocess.Popen(
        [sys.executable, "-m", "trajgen", "teach", str(OMX), "--port", os.ttyname(slave),
         "--latency-timer-ms", "255", "--keys", str(keys), "-o", str(out)],
        cwd=ROOT, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        import select
        def next_ping():
            ready, _, _ = select.select([master], [], [], 20)
            assert ready, "the backend did not write to the port"
            os.read(master, 4096)

        next_ping()
        proc.send_signal(signal.SIGINT)
        # Two more pings: the main thread came back from its wait on the port and ran
        # the handler (a signal another thread took does not cut that wait short, and two
        # that come within one wait are seen as one)
        next_ping()
        next_ping()
        assert proc.poll() is None                 # still opening
        proc.send_signal(signal.SIGINT)
        t0 = time.monotonic()
        stdout, stderr = proc.communicate(timeout=10)
        took = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        os.close(master)
        os.close(slave)
    assert proc.returncode == 130, stderr
    assert took < 3
    assert stderr.splitlines() == [
        "trajgen: the open was abandoned at a second signal (the servos it had turned off "
        "hold their present pose again where they held before)",
        f"trajgen: nothing taught: {out} not written",
        "trajgen: interrupted by SIGINT"]
    assert not out.exists()


def test_a_signal_before_the_backend_opens_touches_nothing(tmp_path, capsys, monkeypatch):
    # SIGTERM while the key script is read (in this process): nothing opened, 143
    import trajgen.commands.teach as teach_command

    real = teach_command.load_keys
    opened = []

    def load_keys(*args, **kwargs):
        os.kill(os.getpid(), signal.SIGTERM)
        return real(*args, **kwargs)

    monkeypatch.setattr(teach_command, "load_keys", load_keys)
    cls = get_backend("dynamixel")
    monkeypatch.setattr(cls, "open", lambda self: opened.append(1))
    keys = tmp_path / "keys.txt"
    keys.write_text("0.1\n0.5\n1 q\n")
    out = tmp_path / "never.toml"
    code = main(["teach", str(OMX), "--port", "/dev/null", "--keys", str(keys),
                 "-o", str(out)])
    err = capsys.readouterr().err
    assert code == 143 and not opened and not out.exists()
    assert err.splitlines() == [f"trajgen: nothing taught: {out} not written",
                                "trajgen: interrupted by SIGTERM"]


# ------------------------------------------------------------------ bad input: nothing opens

@pytest.fixture(scope="module")
def silent_pty():
    """A pty nobody answers: a case that opened the port would be seen by the spy (and
    would wait out every ping)."""
    master, slave = os.openpty()
    yield os.ttyname(slave)
    os.close(master)
    os.close(slave)


# (id, the command line after ``teach ROBOT``, what the one error line names); KEYS is a
# good key script, OUT the output, ROBOT the robot config, BADROBOT one whose rate_hz is 0
TEACH_ROWS = [
    ("joint-unknown", ["--joints", "joint1,elbow"], ["--joints", "elbow"]),
    ("joint-twice", ["--joints", "joint1,joint1"], ["--joints", "twice"]),
    ("joint-empty", ["--joints", ""], ["--joints"]),
    ("rate-zero", ["--rate", "0"], ["--rate"]),
    ("rate-nan", ["--rate", "nan"], ["--rate"]),
    ("rate-huge", ["--rate", "1e300"], ["--rate"]),
    ("rate-text", ["--rate", "fast"], ["--rate"]),
    ("tolerance-nan", ["--auto", "--fit-tolerance", "nan"], ["--fit-tolerance"]),
    ("tolerance-huge", ["--auto", "--fit-tolerance", "1e9"], ["--fit-tolerance"]),
    ("tolerance-negative", ["--auto", "--fit-tolerance", "-0.1"], ["--fit-tolerance"]),
    ("output-not-toml", ["-o", "OUT.txt"], ["-o", ".toml"]),
    ("output-is-robot", ["-o", "ROBOT"], ["-o"]),
    ("output-is-keys", ["--keys", "KEYS_TOML", "-o", "KEYS_TOML"], ["-o"]),
    ("output-in-a-file", ["-o", "FILE/out.toml"], ["-o"]),
    ("output-is-folder", ["-o", "DIR.toml"], ["-o"]),
    ("keys-missing", ["--keys", "nope.txt"], ["nope.txt"]),
    ("keys-folder", ["--keys", "DIR.toml"], ["key script"]),
    ("keys-not-a-time", ["--keys", "BADKEYS"], ["not a time", "line 2"]),
    ("keys-one-press", ["--keys", "ONEKEY"], ["--keys", "fewer than 2"]),
    ("keys-binary", ["--keys", "BINARY"], ["key script"]),
    ("lockstep-without-keys", ["--clock", "lockstep", "--no-keys"], ["--clock", "--keys"]),
    ("backend-mujoco", ["--backend", "mujoco"], ["--backend", "release torque"]),
    ("backend-unknown", ["--backend", "nosuch"], ["--backend", "nosuch"]),
    ("option-read-every", ["--option", "read_every=2"], ["read_every"]),
    ("option-unknown", ["--option", "bogus=1"], ["bogus"]),
    ("option-retries-text", ["--option", "retries=abc"], ["retries"]),
    ("option-no-equals", ["--option", "retries"], ["--option"]),
    ("baud-unknown", ["--baud", "12345"], ["baud", "12345"]),
    ("port-no-such-bus", ["--port", "left=/dev/null"], ["port", "left"]),
    ("units-unknown", ["--units", "grad"], ["--units"]),
    ("kind-hermite", ["--kind", "hermite"], ["--kind"]),
    ("robot-missing", ["--robot-file", "missing.toml"], ["missing.toml"]),
    ("robot-bad-rate", ["--robot-file", "BADROBOT"], ["rate_hz"]),
]


@pytest.mark.parametrize("case, tail, needles", TEACH_ROWS, ids=[r[0] for r in TEACH_ROWS])
def test_bad_teach_input_is_refused_before_any_port_opens(sandbox, silent_pty, tmp_path,
                                                          case, tail, needles):
    keys = tmp_path / "keys.txt"
    keys.write_text("0.1\n0.5\n1 q\n")
    files = {
        "KEYS_TOML": tmp_path / "keys.toml", "BADKEYS": tmp_path / "bad_keys.txt",
        "ONEKEY": tmp_path / "one_key.txt", "BINARY": tmp_path / "binary.txt",
        "BADROBOT": tmp_path / "bad_robot.toml", "ROBOT": OMX,
        "OUT.txt": tmp_path / "out.txt", "DIR.toml": tmp_path / "dir.toml",
        "FILE/out.toml": tmp_path / "a_file" / "out.toml"}
    files["KEYS_TOML"].write_text("0.1\n0.5\n1 q\n")
    files["BADKEYS"].write_text("0.1\nsoon\n")
    files["ONEKEY"].write_text("0.1\n1 q\n")
    files["BINARY"].write_bytes(b"\xff\xfe\x00\x81" * 64)
    files["BADROBOT"].write_text(OMX.read_text().replace("rate_hz = 200", "rate_hz = 0")
                                 .replace('"../../sim/', f'"{ROOT}/sim/'))
    files["DIR.toml"].mkdir()
    (tmp_path / "a_file").write_text("")
    out = tmp_path / "out.toml"
    tail = [str(files.get(t, t)) for t in tail]
    robot = OMX
    if "--robot-file" in tail:
        i = tail.index("--robot-file")
        robot = Path(tail[i + 1])
        robot = robot if robot.is_absolute() else tmp_path / robot
        del tail[i:i + 2]
    argv = ["teach", str(robot), "--port", silent_pty]
    if "-o" not in tail:
        argv += ["-o", str(out)]
    if "--keys" not in tail and "--no-keys" not in tail:
        argv += ["--keys", str(keys)]
    argv += [t for t in tail if t != "--no-keys"]
    answer = sandbox.cli(argv, tmp_path, timeout=20)
    written = [out, files["OUT.txt"], files["FILE/out.toml"]]
    assert_bad_input(argv, answer, needles=needles, files_written=written)
    assert files["KEYS_TOML"].read_text() == "0.1\n0.5\n1 q\n"      # inputs untouched
    assert "rate_hz = 200" in OMX.read_text()


def test_a_file_that_cannot_be_written_after_teaching_is_a_fault_not_bad_input(sandbox, tmp_path):
    # the output path becomes a folder while the arm is taught: exit 1 (the arm moved),
    # not 2, every servo held
    def block(chain, pid):
        (tmp_path / "taught.toml").mkdir()

    proc, out, fired = _teach(sandbox, tmp_path, "lockstep", _phase("record", 100), block,
                              keys=SHORT_KEYS)
    assert fired
    _assert_held(proc)
    _assert_clean_exit(proc, 1)
    assert "cannot write the motion file" in proc.stderr_text and out.is_dir()


# ------------------------------------------------------------------ the hold, in process
def _koch(tmp_path):
    text = (ROOT / "configs" / "robots" / "koch_v1_1.toml").read_text()
    text = text.replace('mjcf = "', f'mjcf = "{ROOT}/configs/robots/')
    path = tmp_path / "koch.toml"
    path.write_text(text)
    return load_robot(path)


@pytest.mark.realtime
def test_the_hold_writes_no_goal_to_a_servo_it_cannot_read(tmp_path):
    # a servo that hears and executes but never answers: its present position is unknown,
    # so it gets no goal (one would be a jump) and no torque; it is named, the others hold
    robot = load_robot(OMX)
    chain = chain_for_robot(robot, clock="lockstep", lockstep_dt=1 / RATE,
                            hand=load_hand(HAND), return_delay=0)
    goals = []
    original = chain._replies

    def spy(item, now):
        if _is_goal_sync_write(item):
            body = item.params[4:]
            goals.append({body[k]: body[k + 1:k + 5] for k in range(0, len(body), 5)})
        return original(item, now)

    chain._replies = spy
    with chain:
        backend = get_backend("dynamixel")(robot, rate_hz=RATE, clock="lockstep",
                                           port=chain.port_path, retries=1)
        with backend:
            assert backend.release([0, 1, 2, 3]).ok
            for _ in range(400):                   # the hand moves every joint
                q = backend.read().positions
                assert backend.write(q).ok
            backend.read()                  # answered: the chain has seen every write
            chain.faults.silence(13)
            before = len(goals)
            result = backend.hold_present()
            table = _table(chain, IDS)
    assert not result.ok
    assert result.reason.startswith("torque not restored at joint3 (id 13): no status")
    assert result.reason.endswith("(holding the present pose: joint1 (id 11), joint2 "
                                  "(id 12), joint4 (id 14))")
    assert goals[before:] and all(13 not in g for g in goals[before:])
    assert not table[13][0]
    for dxl in (11, 12, 14):
        torque, goal, present = table[dxl]
        assert torque and goal == present


def test_the_hold_clears_a_fired_bus_watchdog_first(tmp_path):
    # a compliant current-based joint keeps its torque while taught; when the Bus
    # Watchdog fired (the host silent too long) its goal is read-only, and the hand moved
    # it on: the hold clears the watchdog, holds it where it is, and arms it again
    koch = _koch(tmp_path)
    ids = [j.servo.id for j in koch.joints]
    hand = tmp_path / "hand.csv"
    hand.write_text("time," + ",".join(map(str, ids)) + "\n0," + ",".join(["2048"] * 6)
                    + "\n0.3," + ",".join(["2048"] * 6) + "\n0.6," + ",".join(["2048"] * 5)
                    + ",2548\n")
    chain = chain_for_robot(koch, clock="realtime", hand=load_hand(hand), return_delay=0)
    with chain:
        with get_backend("dynamixel")(koch, rate_hz=RATE, clock="realtime",
                                      port=chain.port_path) as backend:
            assert backend.release([5]).ok and chain.servo(ids[5]).torque
            assert backend.write(backend.read().positions).ok      # arms the watchdog
            chain.faults.expire_watchdog(ids[5])
            time.sleep(0.8)                                          # the hand moves it
            assert abs(_table(chain, ids[5:])[ids[5]][2] - 2548) <= 2
            result = backend.hold_present()
            backend.read()                  # answered: the chain has seen every write
            torque, goal, present, watchdog = _table(chain, ids[5:], "Bus Watchdog")[ids[5]]
    assert result.ok, result.reason
    assert torque and goal == present and abs(present - 2548) <= 2
    assert watchdog == backend.watchdog                            # armed again


@pytest.mark.realtime
def test_on_two_buses_a_lost_servo_on_one_leaves_both_buses_held_but_it(tmp_path):
    # the bimanual ALOHA arm, one bus per arm: the left elbow (id 4) stops answering while
    # every joint is taught; the hold names it (by bus) and holds every other servo of
    # both buses
    from trajgen.commands.emulate import chains_for_robot

    robot = load_robot(ROOT / "configs" / "robots" / "aloha_vx300s.toml")
    chains = chains_for_robot(robot, clock="lockstep", lockstep_dt=1 / robot.rate_hz,
                              return_delay=0)
    for c in chains.values():
        c.start()
    try:
        ports = [f"{n}={chains[n].port_path}" for n in robot.bus_names]
        with get_backend("dynamixel")(robot, rate_hz=robot.rate_hz, clock="lockstep",
                                      port=ports, retries=1) as backend:
            assert backend.release(list(range(robot.n_joints))).ok
            assert backend.write(backend.read().positions).ok
            chains["left"].faults.vanish(4)
            result = backend.hold_present()
            backend.read()                  # answered: each chain has seen every write
            tables = {n: _table(c, sorted(c.servos)) for n, c in chains.items()}
    finally:
        for c in chains.values():
            c.stop()
    assert not result.ok
    assert result.reason.startswith("torque not restored at left_elbow (bus left, id 4): "
                                    "no status")
    for name, table in tables.items():
        for dxl, (torque, goal, present) in table.items():
            if (name, dxl) != ("left", 4):
                assert torque and goal == present, (name, dxl)
    assert not tables["left"][4][0]


def test_a_reader_that_goes_away_does_not_end_teaching(sandbox, tmp_path):
    # `trajgen teach ... | head`: stdout's reader is gone before the first line; teaching
    # goes on to q, holds, writes the file and exits 0 (it ended at the first line,
    # exit 0 as a broken pipe is, without the file)
    proc, out, fired = _teach(sandbox, tmp_path, "lockstep", _phase("record", 10),
                              lambda chain, pid: None, keys=SHORT_KEYS, process=True,
                              reader_leaves=True)
    assert fired
    _assert_held(proc)
    _assert_clean_exit(proc, 0)
    assert load_motion(out).times.size == 3


@pytest.mark.parametrize("verb", ["teach", "run"])
def test_an_open_that_faults_gives_back_the_torque_it_took(sandbox, tmp_path, verb):
    # The arm holds (torque on, as a session before left it).  The open writes Torque
    # Enable 0 to each servo before it configures it; joint3 (id 13) stops answering at
    # its turn: the open faults (exit 1) and the servos it had turned off get their
    # torque back through the hold at their present pose, the one it never reached
    # (id 14) keeps its own; joint3 is named.  The one door of every verb's open.
    def at_joint3(item):
        return (getattr(item, "instruction", None) == Instruction.WRITE
                and item.id == 13 and item.params == bytes((64, 0, 0)))

    run = None if verb == "teach" else (
        "run", str(ROOT / "configs" / "motions" / "omx_wave.toml"), "--backend",
        "dynamixel", "--no-plot", "--quiet", "--log", str(tmp_path / "log.csv"))
    proc, out, fired = _teach(sandbox, tmp_path, "lockstep", at_joint3,
                              lambda chain, pid: chain.faults.vanish(13), verb=run)
    assert fired
    _assert_held(proc, ids=(11, 12, 14))
    _assert_clean_exit(proc, 1)
    assert "joint3 (id 13)" in proc.stderr_text
    assert not out.exists()


@pytest.mark.parametrize("policy", ["hold", "torque_off"])
def test_a_run_interrupted_mid_open_applies_its_policy_to_every_servo_it_touched(
        sandbox, tmp_path, policy):
    # SIGINT while the open's Torque Enable 1 to joint2 (id 12) waits for its status: run
    # abandons the open there (its first signal aborts), and the transaction it cut must
    # not leave the port "in use" for the stop.  hold: the servos the open had turned off
    # hold again (ids 13, 14) as do those it had enabled, whose Bus Watchdog is armed (it
    # was refused as "port busy", silently); torque_off: those it enabled are off,
    # confirmed.
    def at_joint2_on(item):
        return (getattr(item, "instruction", None) == Instruction.WRITE
                and item.id == 12 and item.params == bytes((64, 0, 1)))

    run = ("run", str(ROOT / "configs" / "motions" / "omx_wave.toml"), "--backend",
           "dynamixel", "--no-plot", "--quiet", "--log", str(tmp_path / "log.csv"),
           "--stop-policy", policy)
    proc, out, fired = _teach(sandbox, tmp_path, "lockstep", at_joint2_on,
                              _kill(signal.SIGINT), verb=run)
    assert fired
    _assert_clean_exit(proc, 130)
    assert proc.stderr_text.splitlines() == ["trajgen: interrupted by SIGINT"]
    if policy == "hold":
        _assert_held(proc)
        assert proc.table[11][3] == proc.table[12][3] == 5          # 100 ms, the default
    else:
        assert not proc.table[11][0] and not proc.table[12][0]
