"""Teaching by hand: the emulator's scripted hand moves servos without torque (first-order
shafts and MuJoCo joints); `trajgen teach` over the real dynamixel-sdk on a pty captures
keyframes at the hand's poses (lockstep clock, key script), `--auto` reproduces the
recording within its tolerance with few keyframes, the file written checks and runs, the
torque comes back holding the present pose, and bad input is exit 2 with nothing sent."""

import math
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sim.dynamixel.control_table import RAD_PER_TICK
from sim.dynamixel.hand import Hand, load_hand
from sim.dynamixel.protocol import Instruction
from trajgen.backends import get_backend
from trajgen.cli import main
from trajgen.commands.emulate import chain_for_robot, chains_for_robot
from trajgen.errors import ConfigError
from trajgen.motion import load_motion
from trajgen.robot import load_robot
from trajgen.teach import (KeyPress, ScriptedKeys, every_kth_error, fit_keyframes,
                           load_keys)

ROOT = Path(__file__).resolve().parents[1]
OMX = ROOT / "configs" / "robots" / "open_manipulator_x.toml"
IDS = (11, 12, 13, 14)
RATE = 200.0


def _hand_file(tmp_path, rows, ids=IDS, name="hand.csv"):
    path = tmp_path / name
    path.write_text("time," + ",".join(map(str, ids)) + "\n"
                    + "".join(",".join(repr(float(x)) for x in row) + "\n" for row in rows))
    return path


def _corner_hand(tmp_path):
    """Straight pieces between poses 0.6 s apart (ticks), held at the start and end."""
    rows = [(0.0, 2048, 2048, 2048, 2048), (0.3, 2048, 2048, 2048, 2048),
            (0.9, 2300, 1900, 2150, 2048), (1.5, 2200, 2150, 1950, 2250),
            (2.1, 1900, 2000, 2048, 2100), (2.6, 1900, 2000, 2048, 2100)]
    return _hand_file(tmp_path, rows)


def _smooth_hand(tmp_path, seconds=4.0):
    """A slow wave on every joint, from rest to rest (a smooth envelope, 1 s each way),
    20 rows a second."""
    t = np.arange(0.0, seconds + 1e-9, 0.05)
    ramp = np.sin(0.5 * np.pi * np.clip(np.minimum(t, seconds - t), 0, 1)) ** 2
    cols = [2048 + ramp * a * np.sin(2 * np.pi * f * t + p)
            for a, f, p in ((300, 0.4, 0), (200, 0.3, 1), (150, 0.5, 2), (250, 0.25, 0.5))]
    return _hand_file(tmp_path, np.column_stack([t, *cols]))


def _keys(tmp_path, text, name="keys.txt"):
    path = tmp_path / name
    path.write_text(text)
    return path


def _chain(hand_path, physics="first-order", robot=OMX):
    return chain_for_robot(load_robot(robot), clock="lockstep", lockstep_dt=1 / RATE,
                           hand=load_hand(hand_path), physics=physics, return_delay=0)


def _open_offset(hand_path, physics="first-order"):
    """The hand's clock when a backend has just opened (its goal-area writes at the open,
    Profile Velocity and Acceleration, advance the lockstep clock too)."""
    with _chain(hand_path, physics) as chain:
        backend = get_backend("dynamixel")(load_robot(OMX), rate_hz=RATE, clock="lockstep",
                                           port=chain.port_path)
        with backend:
            return chain.hand_time


def _hand_rad(hand: Hand, t: float) -> np.ndarray:
    return np.array([(hand.ticks((None, i), t) - 2048) * RAD_PER_TICK for i in IDS])


def _teach(chain, out, *extra):
    return main(["teach", str(OMX), "--port", chain.port_path, "--clock", "lockstep",
                 "-o", str(out), *map(str, extra)])


# ------------------------------------------------------------------ the hand file
def test_hand_file_interpolates_linearly_and_holds_after_the_last_row(tmp_path):
    hand = load_hand(_hand_file(tmp_path, [(0.5, 100, 0, 0, 0), (1.5, 300, 0, 0, 0)]))
    assert hand.ticks((None, 11), 0.0) == 100          # before the first row: the first
    assert hand.ticks((None, 11), 1.0) == 200
    assert hand.ticks((None, 11), 9.0) == 300          # after the last: held
    assert hand.velocity((None, 11), 1.0) == pytest.approx(200.0)
    assert hand.velocity((None, 11), 2.0) == 0.0
    multi = tmp_path / "multi.csv"
    multi.write_text("# two buses\ntime,left:1,right:1\n0,10,20\n")
    assert load_hand(multi).servos() == [("left", 1), ("right", 1)]


@pytest.mark.parametrize("text, words", [
    ("", "empty hand file"),
    ("t,11\n0,1\n", "bad header"),
    ("time,eleven\n0,1\n", "not a servo column"),
    ("time,11,11\n0,1,2\n", "servo column given twice"),
    ("time,11\n0,1,2\n", "3 values"),
    ("time,11\n0,abc\n", "not a number"),
    ("time,11\n0,1\n0,2\n", "strictly increasing"),
    ("time,11\n-1,1\n", "time before the start"),
    ("time,11\n0,nan\n", "not a finite number"),
    ("time,11\n0,5000000\n", "ticks out of range"),
    ("time,11\n", "no rows"),
])
def test_bad_hand_files_name_the_file_and_the_line(tmp_path, text, words):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(ConfigError) as err:
        load_hand(path)
    assert words in str(err.value) and str(path) in str(err.value)


def test_emulate_refuses_a_bad_hand_file_in_one_line(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("time,99\n0,2048\n")                # no servo 99 on the arm
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    out = subprocess.run([sys.executable, "-m", "trajgen", "emulate", "--robot", str(OMX),
                          "--hand", str(bad)], cwd=ROOT, env=env, capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 2 and out.stdout == ""
    assert len(out.stderr.strip().splitlines()) == 1
    assert "no servo of the robot with that id" in out.stderr and "99" in out.stderr


# ------------------------------------------------------------------ the hand moves the chain
@pytest.mark.realtime
@pytest.mark.parametrize("physics", ["first-order", "mujoco"])
def test_the_hand_moves_servos_without_torque_and_not_those_with(tmp_path, physics):
    hand_path = _corner_hand(tmp_path)
    hand = load_hand(hand_path)
    robot = load_robot(OMX)
    with _chain(hand_path, physics) as chain:
        backend = get_backend("dynamixel")(robot, rate_hz=RATE, clock="lockstep",
                                           port=chain.port_path)
        with backend:
            start = backend.read().positions.copy()
            # torque on (the open enabled it): the servos hold while the hand "moves"
            for _ in range(120):
                assert backend.write(start).ok
            held = backend.read().positions
            assert chain.hand_time > 0.6
            assert np.abs(_hand_rad(hand, chain.hand_time) - start).max() > 0.2
            tol = 0.03 if physics == "mujoco" else 1e-9       # MuJoCo sags under gravity
            assert np.abs(held - start).max() <= tol
            # torque off at joints 1 and 3: from the next tick on (the hand was elsewhere)
            # they follow the hand, to the tick; 2 and 4 hold
            assert backend.release([0, 2]).ok
            worst = 0.0
            for n in range(300):
                state = backend.read()
                expected = _hand_rad(hand, chain.hand_time)
                if n:
                    worst = max(worst, float(np.abs(state.positions[[0, 2]]
                                                    - expected[[0, 2]]).max()))
                goal = state.positions.copy()
                goal[[1, 3]] = start[[1, 3]]
                assert backend.write(goal).ok
            assert worst <= 0.5 * RAD_PER_TICK + 1e-12
            assert np.abs(state.positions[[1, 3]] - start[[1, 3]]).max() <= tol
            if physics == "mujoco":                # the MJCF joints themselves moved
                joints = chain.shafts.joint_positions()
                assert np.abs(joints[[0, 2]] - _hand_rad(hand, chain.hand_time)[[0, 2]]
                              ).max() < 2 * RAD_PER_TICK


def test_the_hand_moves_a_compliant_current_based_hold(tmp_path):
    # koch's gripper runs current_position with 300 mA (of the XL330's 1750): a hand
    # overpowers it with torque on; its other joints (position mode) hold
    koch = load_robot(ROOT / "configs" / "robots" / "koch_v1_1.toml")
    ids = [j.servo.id for j in koch.joints]
    rows = [(0.0, *[2048] * 6), (1.0, *[2048] * 5, 2548), (2.0, *[2148] * 5, 2548)]
    hand_path = _hand_file(tmp_path, rows, ids=ids)
    chain = chain_for_robot(koch, clock="lockstep", lockstep_dt=1 / RATE,
                            hand=load_hand(hand_path), return_delay=0)
    with chain:
        with get_backend("dynamixel")(koch, rate_hz=RATE, clock="lockstep",
                                      port=chain.port_path) as backend:
            start = backend.read().positions.copy()
            for _ in range(400):
                state = backend.read()
                goal = start.copy()
                goal[5] = state.positions[5]          # teach's compliant joint: goal = present
                assert backend.write(goal).ok
            assert chain.servo(6).torque
            assert state.positions[5] == pytest.approx(500 * RAD_PER_TICK, abs=1e-9)
            assert np.abs(state.positions[:5] - start[:5]).max() < 1e-9


# ------------------------------------------------------------------ keyframes by key presses
@pytest.mark.parametrize("physics", ["first-order", "mujoco"])
def test_key_presses_capture_keyframes_at_the_hands_poses(tmp_path, capsys, physics):
    hand_path = _corner_hand(tmp_path)
    hand = load_hand(hand_path)
    offset = _open_offset(hand_path, physics)
    keys = _keys(tmp_path, "0.0\n0.6 enter\n180t space\n1.75\n2.4 enter\n2.5 q\n")
    out = tmp_path / "taught.toml"
    with _chain(hand_path, physics) as chain:
        code = _teach(chain, out, "--keys", keys, "--kind", "monotone", "--units", "rad")
        end = chain.hand_time
    text = capsys.readouterr().out
    assert code == 0, text
    ticks = [0, 120, 180, 350, 480]
    # the loop ran 501 ticks (0..500, q at 500) and the hold wrote once more
    assert end == pytest.approx(offset + 502 / RATE)
    motion = load_motion(out)
    assert motion.robot.joint_names == ("joint1", "joint2", "joint3", "joint4")
    np.testing.assert_allclose(motion.times, [(k - ticks[0]) / RATE for k in ticks])
    for k, row in zip(ticks, motion.positions):
        np.testing.assert_allclose(row, _hand_rad(hand, offset + k / RATE),
                                   atol=0.5 * RAD_PER_TICK + 1e-12)
    assert "keyframe 3 at 0.900 s" in text and "wrote" in text and "clean" in text
    assert 'positions = { "joint1" = ' in out.read_text()     # by name


@pytest.mark.realtime
def test_units_deg_write_degrees_and_joints_not_taught_hold(tmp_path):
    hand_path = _corner_hand(tmp_path)
    keys = _keys(tmp_path, "0.2\n1.0\n2.2\n2.3 q\n")
    out = tmp_path / "deg.toml"
    with _chain(hand_path) as chain:
        assert _teach(chain, out, "--keys", keys, "--joints", "joint1,joint3",
                      "--kind", "monotone") == 0
        assert chain.servo(12).torque and chain.servo(14).torque
    motion = load_motion(out)
    assert motion.units == "deg"
    assert np.abs(motion.positions[:, [1, 3]]).max() < 1e-12     # held at their zero
    assert np.ptp(motion.positions[:, 0]) > 0.3                   # taught: it moved
    raw = out.read_text()
    assert 'units = "deg"' in raw
    ticks = motion.positions[:, 0] / RAD_PER_TICK                # whole ticks, read in deg
    np.testing.assert_allclose(ticks, np.round(ticks), atol=1e-9)


def test_taught_catmull_rom_that_overshoots_is_written_and_the_fix_is_named(tmp_path, capsys):
    hand_path = _corner_hand(tmp_path)
    keys = _keys(tmp_path, "0.0\n0.6\n0.9\n1.75\n2.4\n2.5 q\n")
    out = tmp_path / "cr.toml"
    with _chain(hand_path) as chain:
        code = _teach(chain, out, "--keys", keys)
    err = capsys.readouterr().err
    assert code == 1 and out.exists()
    assert "trajgen run would refuse it" in err
    flags = re.search(r"; ((?:--[a-z-]+ ?)+) makes it pass", err).group(1).split()
    assert "--repair" in flags
    assert main(["check", str(out), *flags]) == 0


# ------------------------------------------------------------------ --auto
def test_auto_reproduces_the_recording_within_tolerance_with_few_keyframes(tmp_path, capsys):
    hand_path = _smooth_hand(tmp_path)
    hand = load_hand(hand_path)
    offset = _open_offset(hand_path)
    keys = _keys(tmp_path, "4.2 q\n")
    out = tmp_path / "auto.toml"
    tolerance = 0.01
    with _chain(hand_path) as chain:
        code = _teach(chain, out, "--keys", keys, "--auto", "--fit-tolerance", tolerance,
                      "--units", "rad")
    captured = capsys.readouterr()
    text = captured.out
    # Catmull-Rom through samples of a wave swings past some of them near its crests:
    # written all the same, and the refusal names the flag that fixes it
    assert code == 1 and "trajgen run would refuse it" in captured.err, captured.err
    flags = re.search(r"; ((?:--[a-z-]+ ?)+) makes it pass", captured.err).group(1).split()
    assert "--repair" in flags
    assert main(["check", str(out), *flags]) == 0
    motion = load_motion(out)
    # the recording, independently: the hand's path at each tick, as the servo reads it
    n = 841
    t = np.arange(n) / RATE
    recorded = np.array([np.round([hand.ticks((None, i), offset + s) for i in IDS])
                         for s in t]) - 2048
    recorded = recorded * RAD_PER_TICK
    error = np.abs(motion.trajectory(t) - recorded).max()
    assert error <= tolerance + 1e-9
    assert motion.times.size <= n / 20                 # far fewer than the samples
    assert f"of {n} samples" in text and "error" in text


def test_fit_keyframes_meets_the_tolerance_for_every_kind_and_beats_every_kth():
    t = np.arange(0, 6, 0.005)
    q = np.column_stack([0.5 * np.sin(1.3 * t), 0.3 * np.cos(0.7 * t) * np.tanh(t - 3),
                         np.where(t < 3, 0.0, 0.2 * (t - 3))])
    for kind in ("catmull_rom", "monotone", "linear"):
        fit = fit_keyframes(t, q, kind=kind, tolerance=0.002)
        assert fit.error <= 0.002
        assert np.abs(fit.trajectory(t) - q).max() == pytest.approx(fit.error)
        np.testing.assert_array_equal(fit.trajectory.times, t[fit.indices])
        # every k-th sample with as many keyframes is worse (or barely equal)
        k = int(math.ceil((t.size - 1) / (fit.indices.size - 1)))
        kept, err = every_kth_error(t, q, k, kind=kind)
        assert kept <= fit.indices.size + 1 and err >= 0.9 * fit.error


# ------------------------------------------------------------------ the written file runs
@pytest.mark.realtime
def test_the_taught_file_runs_on_mujoco_and_on_the_emulator(tmp_path):
    hand_path = _corner_hand(tmp_path)
    keys = _keys(tmp_path, "0.0\n0.6\n0.9\n1.5\n2.1\n2.2 q\n")
    out = tmp_path / "run_me.toml"
    with _chain(hand_path) as chain:
        assert _teach(chain, out, "--keys", keys, "--kind", "monotone") == 0
        assert main(["run", str(out), "--backend", "dynamixel", "--port", chain.port_path,
                     "--clock", "lockstep", "--no-plot", "--quiet",
                     "--log", str(tmp_path / "emu.csv")]) == 0
    assert main(["run", str(out), "--backend", "mujoco", "--no-plot", "--quiet",
                 "--log", str(tmp_path / "mj.csv")]) == 0


# ------------------------------------------------------------------ torque comes back holding
def test_torque_returns_only_after_goal_equals_present(tmp_path):
    hand_path = _corner_hand(tmp_path)
    keys = _keys(tmp_path, "0.0\n1.2\n1.3 q\n")          # stops mid-move: the hand is going
    out = tmp_path / "hold.toml"
    events = []
    with _chain(hand_path) as chain:
        original = chain._replies

        def spy(item, now):
            inst = getattr(item, "instruction", None)
            prm = getattr(item, "params", b"")
            if inst == Instruction.SYNC_WRITE and prm[:2] == bytes((116, 0)):
                body = prm[4:]
                for k in range(0, len(body), 5):
                    servo = chain.servo(body[k])
                    events.append(("goal", body[k],
                                   int.from_bytes(body[k + 1:k + 5], "little", signed=True),
                                   servo.get_stored("Present Position")))
            elif inst == Instruction.WRITE and prm[:2] == bytes((64, 0)):
                events.append(("torque", item.id, prm[2], None))
            return original(item, now)

        chain._replies = spy
        before = {i: chain.servo(i).get_stored("Goal Position") for i in IDS}
        assert _teach(chain, out, "--keys", keys, "--kind", "monotone") == 0
        after = {i: chain.servo(i).get_stored("Present Position") for i in IDS}
        assert all(chain.servo(i).torque for i in IDS)
    off = max(n for n, e in enumerate(events) if e[0] == "torque" and e[2] == 0)
    on = [n for n, e in enumerate(events) if e[0] == "torque" and e[2] == 1 and n > off]
    assert sorted(events[n][1] for n in on) == list(IDS)
    for dxl in IDS:
        goals = [e for e in events[off:] if e[0] == "goal" and e[1] == dxl]
        # every goal written while taught, and the hold's, is where the servo is
        assert all(g[2] == g[3] for g in goals)
        first_on = min(n for n in on if events[n][1] == dxl)
        last_goal = [e for e in events[off:first_on] if e[0] == "goal" and e[1] == dxl][-1]
        # the pose it was left in: the hand, still moving, takes it one period further
        # before the torque is on (2 ticks at most at this hand's speed)
        assert abs(last_goal[2] - after[dxl]) <= 3 and last_goal[2] != before[dxl]


# ------------------------------------------------------------------ bad input
@pytest.mark.parametrize("case", ["joint", "keys", "keys_order", "one_key", "output",
                                  "mujoco", "lockstep_live", "tolerance", "read_every"])
def test_bad_input_is_exit_2_in_one_line_and_nothing_is_sent(tmp_path, capsys, case):
    hand_path = _corner_hand(tmp_path)
    good = _keys(tmp_path, "0\n1\n1.5 q\n")
    args = {"joint": ["--keys", good, "--joints", "joint1,elbow"],
            "keys": ["--keys", _keys(tmp_path, "0 enter\nsoon enter\n", "bad.txt")],
            "keys_order": ["--keys", _keys(tmp_path, "1.0\n0.5\n", "order.txt")],
            "one_key": ["--keys", _keys(tmp_path, "1.0\n2 q\n", "one.txt")],
            "output": ["--keys", good],
            "mujoco": ["--keys", good, "--backend", "mujoco"],
            "lockstep_live": [],
            "tolerance": ["--keys", good, "--auto", "--fit-tolerance", "-1"],
            "read_every": ["--keys", good, "--option", "read_every=2"]}[case]
    out = tmp_path / "out.toml"
    if case == "output":                       # a folder that is a file: root cannot either
        (tmp_path / "a_file").write_text("")
        out = tmp_path / "a_file" / "out.toml"
    with _chain(hand_path) as chain:
        code = _teach(chain, out, *args)
        sent = chain.stats["packets"]
    err = capsys.readouterr().err
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1 and err.startswith("trajgen: error:")
    assert sent == 0 and not out.exists()
    expect = {"joint": "elbow", "keys": "not a time", "keys_order": "in time order",
              "one_key": "fewer than 2", "output": "-o", "lockstep_live": "--keys",
              "mujoco": "teach needs a backend that can release torque",
              "tolerance": "--fit-tolerance", "read_every": "read_every"}[case]
    assert expect in err


def test_key_script_forms():
    import tempfile

    with tempfile.NamedTemporaryFile("w", suffix=".txt", delete=False) as f:
        f.write("# script\n0.5\n1.0s space\n300t enter  # ticks\n2 q\n")
    try:
        presses = load_keys(f.name, 200.0)
    finally:
        os.unlink(f.name)
    assert [(p.tick, p.key) for p in presses] == [(100, "enter"), (200, "space"),
                                                  (300, "enter"), (400, "q")]


def test_a_scripted_press_at_a_skipped_tick_comes_at_the_next_one():
    keys = ScriptedKeys([KeyPress(3, "enter"), KeyPress(4, "space"), KeyPress(9, "enter")])
    # realtime ticks 0, 1, 5 (2-4 skipped: late), 6, ... 10
    assert [keys.at(k) for k in (0, 1, 5, 6, 7, 9, 10)] == [None, None, "enter", "space",
                                                            None, "enter", "q"]


def test_teaching_a_robot_on_two_buses_with_one_hand_file(tmp_path):
    robot = load_robot(ROOT / "configs" / "robots" / "aloha_vx300s.toml")
    names = robot.bus_names
    cols = [f"{j.bus}:{j.servo.id}" for j in robot.joints]
    moved = 0
    rows = [(0.0, *[j.servo.offset for j in robot.joints]),
            (1.0, *[j.servo.offset + (100 if k == moved else 0)
                    for k, j in enumerate(robot.joints)])]
    hand_path = _hand_file(tmp_path, rows, ids=cols)
    chains = chains_for_robot(robot, clock="lockstep", lockstep_dt=1 / robot.rate_hz,
                              hand=load_hand(hand_path), return_delay=0)
    for c in chains.values():
        c.start()
    try:
        ports = [f"{n}={chains[n].port_path}" for n in names]
        keys = _keys(tmp_path, "0\n0.5\n1.2\n1.3 q\n")
        out = tmp_path / "two.toml"
        args = ["teach", str(robot.path), "--clock", "lockstep", "-o", str(out), "--keys",
                str(keys), "--kind", "monotone", "--units", "rad"]
        for p in ports:
            args += ["--port", p]
        assert main(args) == 0
    finally:
        for c in chains.values():
            c.stop()
    motion = load_motion(out)
    first = motion.positions[:, moved]
    assert first[-1] == pytest.approx(100 * RAD_PER_TICK * robot.joints[moved]
                                                 .servo.direction, abs=2 * RAD_PER_TICK)
    assert np.abs(motion.positions[:, 1:]).max() < 1e-9


def test_the_docs_teach_example_runs_as_written(tmp_path):
    # docs/teach.md: one command, its emulator (the scripted hand) started and stopped
    # by teach --emulate
    block = (ROOT / "docs" / "teach.md").read_text().split("<!-- teach -->", 1)[1]
    (teach,) = re.search(r"```sh\n(.*?)```", block, re.S).group(1).strip().splitlines()
    assert "--emulate" in teach and "/dev/pts" not in teach
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    env["PATH"] = f"{Path(sys.executable).parent}:{env['PATH']}"
    out = tmp_path / "taught.toml"
    command = teach.replace("out/taught.toml", str(out))
    proc = subprocess.run(["bash", "-c", command], env=env, cwd=ROOT,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    motion = load_motion(out)
    assert motion.times.size == 4 and motion.kind == "monotone"
    # the hand rests at its poses when the keys are pressed: the file holds them, to a tick
    poses = np.array([[0, 0, 0, 0], [0.6, -0.3, 0.4, 0], [0.3, 0.2, -0.2, 0.5],
                      [-0.4, 0.1, 0.1, 0.3]])
    np.testing.assert_allclose(motion.positions, poses, atol=RAD_PER_TICK)
    assert "keyframe 4 at 4.500 s" in proc.stdout and "clean" in proc.stdout


@pytest.mark.realtime
def test_realtime_teaching_takes_key_presses_from_a_pipe(tmp_path):
    # the realtime clock and the keyboard's stand-in: lines on stdin (q finishes)
    import time

    env = dict(os.environ, PYTHONPATH=str(ROOT))
    hand = ROOT / "configs" / "teach" / "omx_hand.csv"
    emulator = subprocess.Popen([sys.executable, "-m", "trajgen", "emulate", "--robot",
                                 str(OMX), "--hand", str(hand), "--return-delay-us", "0"],
                                cwd=ROOT, env=env, stdout=subprocess.PIPE, text=True)
    out = tmp_path / "realtime.toml"
    try:
        pty = emulator.stdout.readline().strip()
        teach = subprocess.Popen([sys.executable, "-m", "trajgen", "teach", str(OMX),
                                  "--port", pty, "--kind", "monotone", "--units", "rad",
                                  "-o", str(out), "--option", "watchdog_ms=1000"],
                                 cwd=ROOT, env=env, stdin=subprocess.PIPE,
                                 stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        assert teach.stdout.readline().startswith("teaching joint1, joint2")
        start = time.monotonic()
        for at in (0.1, 1.0, 2.0):
            time.sleep(max(0.0, start + at - time.monotonic()))
            teach.stdin.write("\n")
            teach.stdin.flush()
        time.sleep(max(0.0, start + 2.3 - time.monotonic()))
        stdout, stderr = teach.communicate("q\n", timeout=60)
    finally:
        emulator.terminate()
        assert emulator.wait(timeout=30) == 143
    assert teach.returncode == 0, stderr
    assert stdout.count("keyframe ") == 3 and "torque back on" in stdout
    motion = load_motion(out)
    np.testing.assert_allclose(np.diff(motion.times), [0.9, 1.0], atol=0.1)
    np.testing.assert_allclose(motion.positions[0], 0.0, atol=RAD_PER_TICK)   # at rest
    assert np.abs(motion.positions[2] - motion.positions[0]).max() > 0.2      # it moved


@pytest.mark.parametrize("goal_current, compliant", [(300, True), (1700, False)])
def test_release_keeps_only_a_low_current_hold(tmp_path, goal_current, compliant):
    """A current-based joint is held compliantly while taught only at a low Goal Current
    (at most a quarter of its Current Limit, 1750 mA on the XL330): at 1700 mA it would
    hold stiff against the hand, so release turns its torque off like the others."""
    text = (ROOT / "configs" / "robots" / "koch_v1_1.toml").read_text()
    text = re.sub(r'mjcf = "([^"]+)"', lambda m: 'mjcf = "' + (
        ROOT / "configs" / "robots" / m.group(1)).resolve().as_posix() + '"', text)
    text = text.replace("goal_current = 300", f"goal_current = {goal_current}")
    path = tmp_path / "koch.toml"
    path.write_text(text)
    koch = load_robot(path)
    assert koch.joints[5].servo.goal_current == goal_current
    ids = [j.servo.id for j in koch.joints]
    hand_path = _hand_file(tmp_path, [(0.0, *[2048] * 6), (1.0, *[2048] * 5, 2548)], ids=ids)
    chain = chain_for_robot(koch, clock="lockstep", lockstep_dt=1 / RATE,
                            hand=load_hand(hand_path), return_delay=0)
    with chain:
        with get_backend("dynamixel")(koch, rate_hz=RATE, clock="lockstep",
                                      port=chain.port_path) as backend:
            assert backend.release([5]).ok
            assert chain.servo(ids[5]).torque is compliant
            start = backend.read().positions.copy()
            for _ in range(300):
                state = backend.read()
                goal = start.copy()
                goal[5] = state.positions[5]
                assert backend.write(goal).ok
            # either way the hand moved it: compliant under torque, or limp without
            assert state.positions[5] == pytest.approx(500 * RAD_PER_TICK, abs=1e-9)
            assert backend.hold_present().ok
            assert chain.servo(ids[5]).torque


@pytest.mark.parametrize("when", ["99999999999999999999t", "1e9", "86401s"])
def test_a_key_press_beyond_a_day_is_refused(tmp_path, when):
    """On the lockstep clock teach runs until the last press: one a day or more away
    would keep it looping, so the script is refused at its line."""
    path = _keys(tmp_path, f"0.5\n{when} q\n")
    with pytest.raises(ConfigError) as info:
        load_keys(path, 200.0)
    assert "longest teaching session" in str(info.value) and "line 2" in str(info.value)


# ------------------------------------------------------------------ the numbers written
def _written_numbers(text: str, key: str) -> list[list[str]]:
    rows = [line.split("=", 1)[1].strip() for line in text.splitlines()
            if line.startswith(f"{key} =")]
    if key == "time":
        return [[r] for r in rows]
    return [[item.split("=")[1].strip() for item in r.strip("{} ").split(",")] for r in rows]


@pytest.mark.parametrize("units", ["deg", "rad"])
def test_taught_times_are_ticks_and_positions_whole_servo_ticks(tmp_path, units):
    # what teach records: tick k at k * (1 / rate) s, from a first tick that is not 0,
    # and Present Positions of whole ticks (261 ticks is 22.939453125 deg)
    from trajgen.teach import write_taught

    robot = load_robot(OMX)
    period = 1.0 / RATE
    ticks = np.array([37, 51, 560, 1213])
    times = ticks * period - ticks[0] * period      # as commands/teach.py passes them
    raw = np.array([[261, -3, 0, 2047], [-261, 100, 4095, -4096],
                    [1, 2, 3, 4], [1200, -1800, 77, 5]])
    positions = raw * RAD_PER_TICK
    out = write_taught(tmp_path / "t.toml", robot, times, positions, units=units,
                       rate_hz=RATE, steps_per_turn=4096)
    text = out.read_text()
    written_t = [float(r[0]) for r in _written_numbers(text, "time")]
    assert written_t == [(k - ticks[0]) / RATE for k in ticks]          # 2.8, not 2.80..03
    assert all(len(r[0]) <= len(repr((k - ticks[0]) / RATE))
               for r, k in zip(_written_numbers(text, "time"), ticks))
    per_turn = {"deg": 360.0, "rad": 2 * math.pi}[units]
    for row, want in zip(_written_numbers(text, "positions"), raw):
        assert [float(v) for v in row] == [float(n * per_turn / 4096) for n in want]
    if units == "deg":
        assert "22.939453125," in text and "22.939453124999996" not in text
    motion = load_motion(out)
    np.testing.assert_allclose(motion.positions, positions, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(np.rint(motion.positions / RAD_PER_TICK), raw)


def test_taught_values_off_the_grid_are_written_to_read_back_exactly(tmp_path):
    from trajgen.teach import write_taught

    robot = load_robot(OMX)
    times = np.array([0.0, 0.123456789, 1.0])
    positions = np.array([[0.1, 0.2, 0.3, 0.4], [0.5, 0.6, 0.7, 0.8], [0.0, 0.0, 0.0, 0.0]])
    out = write_taught(tmp_path / "t.toml", robot, times, positions, units="deg",
                       rate_hz=RATE, steps_per_turn=4096)
    motion = load_motion(out)
    np.testing.assert_array_equal(motion.times, times)
    np.testing.assert_array_equal(motion.positions, positions)
