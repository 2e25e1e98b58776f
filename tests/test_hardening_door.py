"""Issue 9, the door: motion files, robot configs and the gate refuse absurd or malformed
input with one line naming the file, the key and the bound (exit 2), raise no Python
warning, load linearly, and ``--retime`` leaves a motion within its limits unchanged."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest

import trajgen
from trajgen.bounds import MAX_DURATION_S, MAX_SEGMENTS
from trajgen.errors import BackendError, ConfigError, InputError, TrajgenError
from trajgen.gate import MAX_TOLERANCE, Policy, check_motion, pass_gate
from trajgen.motion import load_motion
from trajgen.robot import SERVO_TICK_LIMIT, Robot, load_robot

from cli_inprocess import run_trajgen

ROOT = Path(__file__).resolve().parents[1]
MOTIONS = ROOT / "configs" / "motions"
ROBOT = ROOT / "configs" / "robots" / "wx250s.toml"
ZERO = "[0, 0, 0, 0, 0, 0]"
# the waist's limit lines as the shipped config writes them (the values follow the torque
# rule and change with it; robot_file asserts the text is there)
WAIST = tomllib.loads(ROBOT.read_text())["joints"][0]
WAIST_LIMITS = (f"max_velocity = {WAIST['max_velocity']!r}\n"
                f"max_acceleration = {WAIST['max_acceleration']!r}")

pytestmark = pytest.mark.filterwarnings("error")      # item 5: no warning from any input


def motion_file(tmp_path, keyframes, head="", robot=ROBOT, name="m.toml"):
    """A motion file of (time or None, positions text) keyframes."""
    lines = [f'robot = "{robot}"', head]
    for t, p in keyframes:
        lines += ["[[keyframes]]"] + ([f"time = {t}"] if t is not None else []) + \
                 [f"positions = {p}"]
    path = tmp_path / name
    path.write_text("\n".join(lines) + "\n")
    return path


def robot_file(tmp_path, old, new, name="r.toml"):
    text = ROBOT.read_text()
    assert old in text
    text = text.replace(old, new).replace("../../sim", str(ROOT / "sim"))
    path = tmp_path / name
    path.write_text(text)
    return path


def cli(*args, capsys):
    """trajgen in process (tests/cli_inprocess.py, in the current folder): (exit code,
    stdout, stderr)."""
    capsys.readouterr()
    return run_trajgen(*args, cwd=None)


def one_line_error(code, err, *needles):
    assert code == 2 and "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("trajgen: error: "), err
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])


# ------------------------------------------------------------ 1. bounds at the door
@pytest.mark.parametrize("t", ["1e308", "1e7", "86400.5"])
def test_a_keyframe_time_past_a_day_is_refused_at_its_key(tmp_path, t, capsys):
    path = motion_file(tmp_path, [(0.0, ZERO), (1.0, ZERO.replace("0,", "0.1,", 1)),
                                  (t, ZERO)])
    with pytest.raises(InputError, match=r"keyframes\[2\]\.time.*at most 86400 s"):
        load_motion(path)
    code, out, err = cli("check", path, capsys=capsys)
    one_line_error(code, err, str(path), "keyframes[2].time", "86400")


@pytest.mark.parametrize("playback, cycles", [("pingpong", 10**9), ("pingpong", 3_000_000),
                                              ("loop", 600_000)])
def test_cycles_past_the_segment_bound_are_refused_before_unrolling(tmp_path, playback,
                                                                      cycles):
    head = f'playback = "{playback}"\ncycles = {cycles}'
    path = motion_file(tmp_path, [(0.0, ZERO), (0.001, "[0.1, 0, 0, 0, 0, 0]")], head)
    start = time.perf_counter()
    with pytest.raises(ConfigError, match=r"cycles = .*too many segments.*1,000,000"):
        load_motion(path)
    assert time.perf_counter() - start < 10.0         # refused, not expanded (minutes)
    untimed = motion_file(tmp_path, [(None, ZERO), (None, "[0.1, 0, 0, 0, 0, 0]")], head,
                          name="u.toml")
    with pytest.raises(ConfigError, match="cycles"):
        load_motion(untimed)


def test_cycles_past_a_day_are_refused_at_cycles(tmp_path):
    head = 'playback = "pingpong"\ncycles = 50000'     # 100,000 segments of 1 s
    path = motion_file(tmp_path, [(0.0, ZERO), (1.0, "[0.1, 0, 0, 0, 0, 0]")], head)
    with pytest.raises(ConfigError, match=r"cycles = 50000: motion too long"):
        load_motion(path)


def test_keyframes_closer_than_a_microsecond_are_refused(tmp_path):
    path = motion_file(tmp_path, [(0.0, ZERO), ("5e-324", "[0.1, 0, 0, 0, 0, 0]")],
                       'kind = "linear"')
    with pytest.raises(ConfigError, match=r"keyframes\[1\]\.time.*at least 1e-06 s"):
        load_motion(path)


@pytest.mark.parametrize("value, key", [("1e200", "positions"), ("-1e308", "positions"),
                                        ("1e200", "velocities")])
def test_magnitudes_that_overflow_a_cubic_are_refused_at_their_key(tmp_path, value, key):
    rows = {"positions": ["[0, 0, 0, 0, 0, 0]", f"[{value}, 0, 0, 0, 0, 0]"],
            "velocities": ["[0, 0, 0, 0, 0, 0]", f"[{value}, 0, 0, 0, 0, 0]"]}
    other = "velocities" if key == "positions" else "positions"
    rows[other] = ["[0, 0, 0, 0, 0, 0]", "[0.1, 0, 0, 0, 0, 0]" if other == "positions"
                   else "[0, 0, 0, 0, 0, 0]"]
    text = f'robot = "{ROBOT}"\nkind = "hermite"\n' + "".join(
        f"[[keyframes]]\ntime = {k}.0\npositions = {rows['positions'][k]}\n"
        f"velocities = {rows['velocities'][k]}\n" for k in range(2))
    path = tmp_path / "m.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=rf"keyframes\[1\]\.{key} \(waist\).*out of range"):
        load_motion(path)


UNTIMED = [(None, ZERO), (None, "[0.5, 0.3, 0, 0, 0, 0]"), (None, "[0.5, 0.3, 0, 0, 0, 0]"),
           (None, "[0, 0.6, 0.2, 0, 0, 0]")]


@pytest.mark.parametrize("kind", ["catmull_rom", "hermite"])
@pytest.mark.parametrize("speed", [1e-300, 1e-160, 1e-20, 1e-6])
def test_a_speed_factor_that_stretches_past_a_day_is_refused(tmp_path, kind, speed):
    path = motion_file(tmp_path, UNTIMED, f'kind = "{kind}"')
    with pytest.raises(ConfigError, match=r"speed = .*motion too long.*a speed of at least"):
        load_motion(path, speed=speed)
    in_file = motion_file(tmp_path, UNTIMED, f'kind = "{kind}"\nspeed = {speed!r}',
                          name="s.toml")
    with pytest.raises(ConfigError, match=rf"{in_file}: speed = "):
        load_motion(in_file)


def test_the_least_speed_the_refusal_names_is_accepted(tmp_path):
    path = motion_file(tmp_path, UNTIMED)
    with pytest.raises(ConfigError) as info:
        load_motion(path, speed=1e-9)
    least = float(str(info.value).rsplit("at least ", 1)[1])
    assert load_motion(path, speed=least).trajectory.duration <= MAX_DURATION_S


def test_cli_speed_of_1e_300_is_one_line_without_a_warning():
    path = MOTIONS / "untimed_sweep.toml"
    proc = subprocess.run([sys.executable, "-W", "error", "-m", "trajgen", "check",
                           str(path), "--speed", "1e-300"], capture_output=True,
                          text=True, cwd=ROOT, timeout=120)
    one_line_error(proc.returncode, proc.stderr, "speed = 1e-300", "86400")


def test_a_subnormal_step_between_untimed_keyframes_repairs_without_a_warning(tmp_path,
                                                                             capsys):
    # found by the fuzz below: a step of 2.2e-313 rad overflowed the tangent / step
    # ratio of the overshoot repair (a RuntimeWarning, a traceback under -W error)
    rows = [ZERO, "[0, 0, 2.2250738585e-313, 0, 0, 0]", "[0, 0, 1.0, 0, 0, 0]"]
    path = motion_file(tmp_path, [(None, row) for row in rows])
    motion = load_motion(path)
    for policy in (Policy(), Policy(retime=True, repair=True)):
        pass_gate(motion, policy).to_dict()
    code, out, err = cli("check", path, "--repair", capsys=capsys)
    assert code in (0, 1) and "Traceback" not in err and "Warning" not in err, err


def test_the_gate_applies_the_bounds_to_a_motion_built_in_python():
    motion = load_motion(MOTIONS / "wave_hello.toml")
    long = trajgen.catmull_rom([0.0, 1e7], np.zeros((2, 6)))
    with pytest.raises(InputError, match="86400"):
        pass_gate(dataclasses.replace(motion, trajectory=long))
    with pytest.raises(InputError, match="86400"):
        check_motion(motion, long)
    many = trajgen.linear(np.arange(MAX_SEGMENTS + 2) * 1e-3, np.zeros((MAX_SEGMENTS + 2, 6)))
    with pytest.raises(InputError, match="segments"):
        check_motion(motion, many)
    slow = dataclasses.replace(motion.robot, rate_hz=1e-9)
    with pytest.raises(InputError, match="rate_hz = 1e-09.*Hz in"):
        pass_gate(dataclasses.replace(motion, robot=slow))
    with pytest.raises(InputError, match="motion"):
        pass_gate(None)
    with pytest.raises(InputError, match="policy"):
        pass_gate(motion, "retime")


@pytest.mark.parametrize("tolerance", [float("nan"), float("inf"), -1.0, 1e308, "1e-9",
                                       True, MAX_TOLERANCE * 2])
def test_a_tolerance_out_of_range_is_refused_in_python_and_on_the_command_line(
        tolerance, capsys):
    with pytest.raises(InputError, match="tolerance"):
        Policy(tolerance=tolerance)
    if isinstance(tolerance, float):
        code, _, err = cli("check", MOTIONS / "wave_overshoot.toml", "--tolerance",
                           repr(tolerance), capsys=capsys)
        one_line_error(code, err, "--tolerance")


def test_a_tolerance_within_range_still_works(capsys):
    code, _, _ = cli("check", MOTIONS / "wave_hello.toml", "--tolerance",
                     str(MAX_TOLERANCE), capsys=capsys)
    assert code == 0


# ------------------------------------------------------------ 2. where, in robot configs
@pytest.mark.parametrize("old, new, key", [
    ("rate_hz = 200", 'rate_hz = "fast"', "rate_hz"),
    ("rate_hz = 200", "rate_hz = 1e-9", "rate_hz"),
    ("rate_hz = 200", "rate_hz = 1e9", "rate_hz"),
    ("baud = 1000000", 'baud = "fast"', "bus.baud"),
    ("baud = 1000000", "baud = -5", "bus.baud"),
    ("baud = 1000000", "baud = 1.5", "bus.baud"),
    ('port = "/dev/ttyDXL"', "port = 5", "bus.port"),
    ('port = "/dev/ttyDXL"', 'port = ""', "bus.port"),
    ("id = 1, model = \"XM430-W350\", offset = 2048",
     "id = 1, model = \"XM430-W350\", offset = 9223372036854775807", "joints[0].servo.offset"),
    ("id = 1, model = \"XM430-W350\", offset = 2048",
     "id = 1, model = \"XM430-W350\", offset = -9223372036854775808", "joints[0].servo.offset"),
    ("id = 1, model = \"XM430-W350\", offset = 2048",
     "id = 1, model = \"XM430-W350\", offset = 1.5", "joints[0].servo.offset"),
    ("id = 1, model = \"XM430-W350\", offset = 2048",
     f"id = 1, model = \"XM430-W350\", offset = {SERVO_TICK_LIMIT}", "joints[0].servo.offset"),
    (WAIST_LIMITS, f"max_velocity = 1e300\nmax_acceleration = {WAIST['max_acceleration']!r}",
     "joints[0].max_velocity"),
    (WAIST_LIMITS, f"max_velocity = {WAIST['max_velocity']!r}\nmax_acceleration = 1e-300",
     "joints[0].max_acceleration"),
    ("lower = -3.023  ", "lower = -1e300  ", "joints[0].lower"),
])
def test_a_bad_robot_config_value_names_its_file_and_key(tmp_path, old, new, key, capsys):
    robot = robot_file(tmp_path, old, new)
    with pytest.raises(InputError) as info:
        load_robot(robot)
    assert str(info.value).startswith(f"{robot}: {key} = ")
    path = motion_file(tmp_path, [(0.0, ZERO), (1.0, "[0.1, 0, 0, 0, 0, 0]")], robot=robot)
    code, _, err = cli("check", path, capsys=capsys)
    one_line_error(code, err, f"{robot}: {key} = ")


def test_a_servo_offset_inside_the_tick_range_is_accepted(tmp_path):
    robot = robot_file(tmp_path, "id = 1, model = \"XM430-W350\", offset = 2048",
                       "id = 1, model = \"XM430-W350\", offset = -5000")
    assert load_robot(robot).joints[0].servo.offset == -5000


def test_the_servo_tick_limit_is_the_backends():
    from trajgen.backends.dynamixel.tables import EXTENDED_LIMIT
    assert SERVO_TICK_LIMIT == EXTENDED_LIMIT


@pytest.mark.parametrize("case", ["missing", "broken", "renamed"])
def test_an_mjcf_error_names_the_robot_config_key_and_the_xml(tmp_path, case):
    from trajgen.backends.mujoco import MujocoBackend, robot_tool_path
    xml = tmp_path / f"{case}.xml"
    source = (ROOT / "sim" / "models" / "wx250s.xml").read_text()
    if case == "broken":
        xml.write_text("<mujoco><bad")
    elif case == "renamed":
        xml.write_text(source.replace('name="waist"', 'name="hips"'))
    path = robot_file(tmp_path, 'mjcf = "../../sim/models/wx250s.xml"', f'mjcf = "{xml}"')
    with pytest.raises(ConfigError) as info:        # at load: every verb refuses it
        load_robot(path)
    assert str(info.value).startswith(f"{path}: model.mjcf: {xml}: ")
    # a Robot made in Python skips load_robot: the backend and the plot's FK say the same
    mjcf = 'mjcf = "../../sim/models/wx250s.xml"'
    robot = dataclasses.replace(load_robot(robot_file(tmp_path, mjcf, mjcf, "good.toml")),
                                mjcf=xml)
    with pytest.raises(BackendError) as info:
        MujocoBackend(robot, rate_hz=100, clock="lockstep")
    text = str(info.value)
    assert text.startswith(f"{robot.path}: model.mjcf: {xml}: ") and "\n" not in text
    with pytest.raises(BackendError, match="model.mjcf"):
        robot_tool_path(robot, np.zeros((1, 6)))


# ------------------------------------------------------------ 2. where, in paths
def _special_paths(tmp_path):
    fifo = tmp_path / "fifo.toml"
    os.mkfifo(fifo)
    (tmp_path / "dir.toml").mkdir()
    (tmp_path / "binary.toml").write_bytes(b"\xff\xfe\x00robot")
    (tmp_path / "bad.toml").write_text("robot = = 3\n")
    (tmp_path / "deep.toml").write_text("a = " + "[" * 5000 + "]" * 5000 + "\n")
    return {"too long": tmp_path / ("a" * 300 + ".toml"), "fifo": fifo,
            "directory": tmp_path / "dir.toml", "not UTF-8": tmp_path / "binary.toml",
            "not TOML": tmp_path / "bad.toml", "nested": tmp_path / "deep.toml",
            "device": Path("/dev/zero")}


@pytest.mark.parametrize("role", ["motion", "--robot", "robot key"])
def test_every_unreadable_path_is_one_line(tmp_path, role, capsys):
    good = motion_file(tmp_path, [(0.0, ZERO), (1.0, "[0.1, 0, 0, 0, 0, 0]")], name="g.toml")
    for what, path in _special_paths(tmp_path).items():
        if role == "motion":
            args = ["check", path]
        elif role == "--robot":
            args = ["check", good, "--robot", path]
        else:
            args = ["check", motion_file(tmp_path, [(0.0, ZERO), (1.0, ZERO)], robot=path,
                                         name="k.toml")]
        code, out, err = cli(*args, capsys=capsys)
        one_line_error(code, err)
        assert out == "", what


def test_a_robot_key_with_a_nul_byte_is_one_line(tmp_path, capsys):
    path = tmp_path / "m.toml"
    path.write_text('robot = "a\\u0000b"\n[[keyframes]]\ntime = 0.0\npositions = [0]\n'
                    '[[keyframes]]\ntime = 1.0\npositions = [0]\n')
    code, _, err = cli("check", path, capsys=capsys)
    one_line_error(code, err, "robot = ")


def test_a_fifo_is_refused_without_waiting_for_a_writer(tmp_path):
    fifo = tmp_path / "motion.toml"
    os.mkfifo(fifo)
    proc = subprocess.run([sys.executable, "-W", "error", "-m", "trajgen", "check",
                           str(fifo)], capture_output=True, text=True, cwd=ROOT, timeout=60)
    one_line_error(proc.returncode, proc.stderr, "not a regular file")


# ------------------------------------------------------------ 3. --retime changes nothing
def _within_limits(motion):
    report = check_motion(motion)
    return not (report.count("velocity") or report.count("acceleration"))


def _generated_motions(tmp_path, count=40):
    """Timed and untimed Catmull-Rom and Hermite motions with held keyframes and held
    joints (the planner's still-holds rule), within the limits by construction or by
    the planner."""
    rng = np.random.default_rng(9)
    for n in range(count):
        K = int(rng.integers(3, 7))
        p = rng.uniform(-0.6, 0.6, (K, 6))
        for k in range(1, K):
            r = rng.random()
            if r < 0.3:
                p[k] = p[k - 1]                        # a held keyframe
            elif r < 0.6:
                keep = rng.random(6) < 0.5
                p[k, keep] = p[k - 1, keep]            # held joints
        kind = "catmull_rom" if n % 3 else "hermite"
        timed = kind == "catmull_rom" and n % 4 == 1
        head = [f'kind = "{kind}"']
        if kind == "catmull_rom":
            head.append(f'held_joints = "{"swing" if n % 5 == 0 else "still"}"')
        if not timed and n % 2:
            head.append(f"speed = {float(rng.uniform(0.3, 1.0))!r}")
        times = np.arange(K) * 3.0 if timed else [None] * K
        frames = [(None if t is None else float(t),
                   "[" + ", ".join(repr(float(x)) for x in row) + "]")
                  for t, row in zip(times, p)]
        yield motion_file(tmp_path, frames, "\n".join(head), name=f"g{n}.toml")


def test_retime_of_a_motion_within_its_limits_is_the_same_curve(tmp_path):
    paths = sorted(MOTIONS.glob("*.toml")) + list(_generated_motions(tmp_path))
    checked = 0
    for path in paths:
        motion = load_motion(path)
        if not _within_limits(motion):
            continue
        checked += 1
        before = pass_gate(motion)
        after = pass_gate(motion, Policy(retime=True))
        assert not after.retiming.changed, path
        assert np.array_equal(after.trajectory.times, motion.trajectory.times), path
        assert np.array_equal(after.trajectory.coeffs, motion.trajectory.coeffs), path
        assert after.report.to_dict() == before.report.to_dict(), path
    assert checked >= 30


def test_check_retime_of_an_untimed_held_catmull_rom_stays_clean(tmp_path, capsys):
    path = motion_file(tmp_path, UNTIMED, 'kind = "catmull_rom"')
    assert cli("check", path, capsys=capsys)[0] == 0
    code, out, _ = cli("check", path, "--retime", "--json", capsys=capsys)
    import json
    data = json.loads(out)
    assert code == 0 and data["ok"] and set(data["retimed"]["stretch"]) == {1.0}


# ------------------------------------------------------------ 4. linear loading
def test_thirty_thousand_timed_keyframes_load_exactly(tmp_path):
    """The vectorised loader on a large file (the speed is benchmarks/bench_load.py's to
    measure, not a unit test's): every time and position as the file gives them."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        from bench_load import write_motion_file
    finally:
        sys.path.remove(str(ROOT / "benchmarks"))
    path = write_motion_file(tmp_path, 30_000)
    motion = load_motion(path)
    raw = tomllib.loads(path.read_text())["keyframes"]
    assert np.array_equal(motion.times, [k["time"] for k in raw])
    assert np.array_equal(motion.positions, [k["positions"] for k in raw])


def test_the_vectorised_checks_name_the_same_keyframe_keys(tmp_path):
    rows = [(float(k), "[0, 0, 0, 0, 0, 0]") for k in range(50)]
    for bad, key in [("[0, 0, true, 0, 0, 0]", r"keyframes\[31\]\.positions\[2\]"),
                     ('[0, 0, "1", 0, 0, 0]', r"keyframes\[31\]\.positions\[2\]"),
                     ("[0, 0, 0, 0, 0]", r"keyframes\[31\]\.positions = "),
                     ("[0, 0, nan, 0, 0, 0]", r"keyframes\[31\]\.positions\[2\]")]:
        frames = rows[:31] + [(31.0, bad)] + rows[32:]
        with pytest.raises(ConfigError, match=key):
            load_motion(motion_file(tmp_path, frames))
    for bad, match in [("30.0", r"keyframes\[31\]\.time = 30.0: times must be strictly"),
                       ("nan", r"keyframes\[31\]\.time = nan"),
                       ('"31"', r"keyframes\[31\]\.time = '31': wrong type")]:
        frames = rows[:31] + [(bad, rows[31][1])] + rows[32:]
        with pytest.raises(ConfigError, match=match):
            load_motion(motion_file(tmp_path, frames))


# ------------------------------------------------------------ 5. no warnings
@pytest.mark.parametrize("kind", ["catmull_rom", "hermite", "monotone", "linear"])
@pytest.mark.parametrize("value", ["1e308", "1e20", "1e-300", "-0.0", "9223372036854775807"])
def test_extreme_values_load_and_gate_without_a_warning(tmp_path, kind, value):
    vel = "\nvelocities = [0, 0, 0, 0, 0, 0]" if kind == "hermite" else ""
    rows = [ZERO, f"[{value}, 0, 0, 0, 0, 0]", ZERO]
    paths = [motion_file(tmp_path, [(float(k), r + vel) for k, r in enumerate(rows)],
                         f'kind = "{kind}"', name="t.toml")]
    if kind in ("catmull_rom", "hermite"):
        paths.append(motion_file(tmp_path, [(None, r) for r in rows], f'kind = "{kind}"',
                                 name="u.toml"))
    for path in paths:
        try:
            motion = load_motion(path)
        except TrajgenError:
            continue
        for policy in (Policy(), Policy(retime=True), Policy(retime=True, repair=True)):
            gated = pass_gate(motion, policy)
            gated.refusal, gated.to_dict()


# ------------------------------------------------------------ fuzz: any file, one door
from hypothesis import HealthCheck, given, settings, strategies as st  # noqa: E402

_NUMBERS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True), st.integers(-2**63, 2**63 - 1),
    st.sampled_from([0.0, -0.0, 1e-300, 5e-324, 1e-7, 1e7, 1e308, 86400.0, 0.5]),
    st.booleans(), st.text(max_size=3))
_VALUE = st.recursive(_NUMBERS, lambda inner: st.lists(inner, max_size=7), max_leaves=10)


def _toml(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return {"nan": "nan", "inf": "inf", "-inf": "-inf"}.get(repr(value), repr(value))
    if isinstance(value, str):
        return '"' + value.encode("unicode_escape").decode().replace('"', '\\"') + '"'
    if isinstance(value, list):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    return repr(value)


_TOP = st.fixed_dictionaries({}, optional={
    "kind": st.sampled_from(["catmull_rom", "hermite", "monotone", "linear", "c2", 3]),
    "ends": st.sampled_from(["clamped", "natural", "loop"]),
    "playback": st.sampled_from(["once", "loop", "pingpong"]),
    "cycles": _NUMBERS, "speed": _NUMBERS, "hold": _NUMBERS, "tension": _NUMBERS,
    "units": st.sampled_from(["rad", "deg", "grad"])})
_FRAME = st.fixed_dictionaries({}, optional={
    "time": _NUMBERS, "positions": _VALUE, "velocities": _VALUE})


@settings(max_examples=200, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                   HealthCheck.too_slow])
@given(top=_TOP, rows=st.lists(st.lists(st.floats(-4, 4), min_size=6, max_size=6),
                               min_size=2, max_size=5),
       timed=st.booleans(), wild=st.lists(st.tuples(st.integers(0, 4), _FRAME), max_size=2))
def test_any_motion_file_loads_and_gates_or_is_one_trajgen_error(tmp_path, top, rows,
                                                                 timed, wild):
    """Generated motion files (plausible rows, some keys given wild values):
    load_motion and the gate either succeed or raise the trajgen family, never numpy's
    or Python's own error and never a warning (pytestmark turns warnings into errors)."""
    frames = [{"positions": row} | ({"time": float(k)} if timed else {})
              for k, row in enumerate(rows)]
    for k, frame in wild:
        frames[k % len(frames)].update(frame)
    lines = [f'robot = "{ROBOT}"'] + [f"{k} = {_toml(v)}" for k, v in top.items()]
    for frame in frames:
        lines.append("[[keyframes]]")
        lines += [f"{k} = {_toml(v)}" for k, v in frame.items()]
    path = tmp_path / "fuzz.toml"
    path.write_text("\n".join(lines) + "\n")
    try:
        motion = load_motion(path)
    except TrajgenError as exc:
        assert "\n" not in str(exc)
        return
    for policy in (Policy(), Policy(retime=True, repair=True)):
        try:
            gated = pass_gate(motion, policy)
            gated.refusal, gated.to_dict()
        except TrajgenError as exc:
            assert "\n" not in str(exc)


_JOINT_KEYS = ["lower", "upper", "max_velocity", "max_acceleration"]
_SERVO_KEYS = ["id", "offset", "direction", "model"]


def _robot_toml(data) -> str:
    lines = [f"{k} = {_toml(v)}" for k, v in data.items() if not isinstance(v, (dict, list))]
    for table in ("bus", "model"):
        if table in data:
            lines += [f"[{table}]"] + [f"{k} = {_toml(v)}" for k, v in data[table].items()]
    for joint in data["joints"]:
        lines.append("[[joints]]")
        for k, v in joint.items():
            if isinstance(v, dict):
                v = "{ " + ", ".join(f"{a} = {_toml(b)}" for a, b in v.items()) + " }"
                lines.append(f"{k} = {v}")
            else:
                lines.append(f"{k} = {_toml(v)}")
    return "\n".join(lines) + "\n"


@settings(max_examples=150, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(rate=st.one_of(st.none(), _NUMBERS), port=st.one_of(st.none(), _NUMBERS),
       baud=st.one_of(st.none(), _NUMBERS),
       joint=st.tuples(st.integers(0, 5), st.sampled_from(_JOINT_KEYS), _NUMBERS),
       servo=st.tuples(st.integers(0, 5), st.sampled_from(_SERVO_KEYS), _NUMBERS))
def test_any_robot_config_loads_or_is_one_line_at_its_key(tmp_path, rate, port, baud,
                                                          joint, servo):
    """Generated robot configs (one wild value per group): load_robot, a motion for it
    and the gate succeed or raise the trajgen family naming the config, never a
    warning."""
    data = tomllib.loads(ROBOT.read_text())
    data["model"]["mjcf"] = str(ROOT / "sim" / "models" / "wx250s.xml")
    for key, value in (("rate_hz", rate), ("port", port), ("baud", baud)):
        if value is not None:
            (data if key == "rate_hz" else data["bus"])[key] = value
    data["joints"][joint[0]][joint[1]] = joint[2]
    data["joints"][servo[0]]["servo"][servo[1]] = servo[2]
    robot = tmp_path / "robot.toml"
    robot.write_text(_robot_toml(data))
    path = motion_file(tmp_path, [(0.0, ZERO), (2.0, "[0.1, 0.1, 0, 0, 0, 0]")],
                       robot=robot)
    try:
        motion = load_motion(path)
    except TrajgenError as exc:
        assert str(exc).startswith(str(robot)) and "\n" not in str(exc), str(exc)
        return
    gated = pass_gate(motion)
    gated.refusal, gated.to_dict()


@pytest.mark.parametrize("args, key", [
    ((["a"], "x", 1, 1, 1), "lower"), ((["a"], -1, 1, 1e300, 1), "max_velocity"),
    ((["a"], 1, -1, 1, 1), "lower"), ((["a"], -1, 1, [1, 2], 1), "max_velocity"),
    ((["a"], -1, 1, 1j, 1), "max_velocity"), ((["a"], -1, 1, None, 1), "max_velocity"),
    (("ab", -1, 1, 1, 1), "joint_names"), ((["a"], -1, 1, 1, float("nan")),
                                           "max_acceleration")])
def test_robot_from_limits_names_the_bad_argument(args, key):
    with pytest.raises(InputError, match=rf"^{key} = "):
        Robot.from_limits(*args)
    with pytest.raises(InputError, match=r"^rate_hz = "):
        Robot.from_limits(["a"], -1, 1, 1, 1, rate_hz=1e-9)


@pytest.mark.parametrize("speed", ["1e308", "nan", "inf", "-1", "0", "-inf"])
def test_cli_speed_out_of_range_is_one_line(speed, capsys):
    code, _, err = cli("check", MOTIONS / "untimed_sweep.toml", f"--speed={speed}",
                       capsys=capsys)
    one_line_error(code, err, "--speed")


# ------------------------------------------------------------ issue 19 C: no warning ever
def test_keyframe_times_of_minus_and_plus_1e308_are_refused_without_a_warning(tmp_path):
    # the span 1e308 - (-1e308) overflows: the duration bound is checked without it
    path = motion_file(tmp_path, [(-1e308, ZERO), (0.0, ZERO), (1e308, ZERO)])
    with pytest.raises(ConfigError, match=r"keyframes\[1\]\.time.*motion too long"):
        load_motion(path)


@pytest.mark.parametrize("q", ["[1e308, 0, 0, 0]", "[1e308, 1e308, 1e308, 1e308]",
                               "[-1.7976931348623157e308, 0, 0, 1e-320]", "[0, 0, 0, 0]"])
def test_a_huge_quaternion_is_not_a_unit_one_without_a_warning(tmp_path, q):
    path = tmp_path / "tool.toml"
    path.write_text(f'robot = "{ROBOT}"\nspace = "tool"\nkind = "linear"\n'
                    "[[keyframes]]\ntime = 0.0\nposition = [0.3, 0.0, 0.2]\n"
                    f"orientation = {q}\n"
                    "[[keyframes]]\ntime = 1.0\nposition = [0.3, 0.0, 0.2]\n"
                    "orientation = [1, 0, 0, 0]\n")
    with pytest.raises(ConfigError, match=r"keyframes\[0\]\.orientation.*not a unit "
                                          r"quaternion"):
        load_motion(path)
