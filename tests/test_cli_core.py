"""`trajgen check` and `trajgen plot` on the example motions, and every bad-input class:
one line naming file, key and what was expected; exit 2; no traceback."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import trajgen as tg
from trajgen.cli import main
from trajgen.motion import load_motion
from trajgen.robot import load_robot

from cli_inprocess import run_trajgen

ROOT = Path(__file__).resolve().parents[1]
MOTIONS = ROOT / "configs" / "motions"
ROBOT = ROOT / "configs" / "robots" / "wx250s.toml"


def run_process(*args):
    """The real console entry point in a subprocess: exit code, stdout, stderr."""
    proc = subprocess.run([sys.executable, "-m", "trajgen", *map(str, args)],
                          capture_output=True, text=True, cwd=ROOT, timeout=120)
    return proc.returncode, proc.stdout, proc.stderr


#: the same command in this process (tests/cli_inprocess.py): what a command prints and
#: its exit code do not need a fresh interpreter; the console entry point's own tests
#: (an argparse error, --version) keep one
run_cli = run_trajgen


def test_robot_config_is_the_widowx_250():
    robot = load_robot(ROBOT)
    assert robot.joint_names == ("waist", "shoulder", "elbow", "forearm_roll", "wrist_angle",
                                 "wrist_rotate")
    # the published ranges are the servos' (their Min/Max Position Limit); the joint
    # limits are inside them by the range rule's margins (trajgen.range_rule)
    lower, upper = (np.array(x) for x in zip(*(j.servo.range for j in robot.joints)))
    np.testing.assert_allclose(np.degrees(upper), [180, 114, 92, 180, 123, 180], atol=0.1)
    np.testing.assert_allclose(np.degrees(lower), [-180, -108, -123, -180, -100, -180],
                               atol=0.1)
    assert (lower < robot.lower).all() and (robot.upper < upper).all()
    # every servo range maps inside the servo's 0..4095 position range
    for joint in robot.joints:
        for angle in joint.servo.range:
            ticks = joint.servo.offset + joint.servo.direction * angle * 4096 / (2 * np.pi)
            assert 0 <= round(ticks) <= 4095, (joint.name, angle, ticks)
    assert [j.servo.id for j in robot.joints] == [1, 2, 4, 6, 7, 8]
    assert robot.mjcf.name == "wx250s.xml"


def test_clean_example_exits_0():
    code, out, err = run_cli("check", MOTIONS / "wave_hello.toml")
    assert code == 0, out + err
    assert "clean" in out


def test_overshoot_example_exits_1_and_repair_fixes_it():
    code, out, _ = run_cli("check", MOTIONS / "wave_overshoot.toml", "--json")
    assert code == 1
    data = json.loads(out)
    assert data["ok"] is False and data["violations"]
    assert {v["kind"] for v in data["violations"]} == {"bracket"}
    code, out, _ = run_cli("check", MOTIONS / "wave_overshoot.toml", "--json", "--repair")
    assert code == 0
    data = json.loads(out)
    assert data["ok"] is True and data["violations"] == []
    assert data["repaired"] and data["before"]["ok"] is False
    code, out, _ = run_cli("check", MOTIONS / "wave_overshoot.toml", "--repair")
    assert code == 0 and "repaired" in out and "keyframe" in out


def test_limit_example_reports_the_position_violation():
    code, out, _ = run_cli("check", MOTIONS / "elbow_limit.toml", "--json")
    assert code == 1
    rows = json.loads(out)["violations"]
    pos = [r for r in rows if r["kind"] == "position"]
    assert pos and pos[0]["joint"] == "elbow"
    upper = load_robot(ROOT / "configs" / "robots" / "wx250s.toml").upper[2]   # elbow
    assert pos[0]["bound"] == pytest.approx(upper) and pos[0]["value"] > upper
    code, out, _ = run_cli("check", MOTIONS / "elbow_limit.toml")
    assert code == 1 and "position" in out and "elbow" in out


def test_untimed_example_is_timed_from_the_limits_and_clean():
    code, out, err = run_cli("check", MOTIONS / "untimed_sweep.toml")
    assert code == 0, out + err
    assert "6 keyframes" in out and "clean" in out


def test_every_example_motion_loads():
    for path in sorted(MOTIONS.glob("*.toml")):
        m = load_motion(path)
        np.testing.assert_allclose(m.trajectory(m.times), m.positions, atol=1e-12)


def test_plot_writes_a_png(tmp_path):
    out = tmp_path / "p.png"
    assert main(["plot", str(MOTIONS / "wave_overshoot.toml"), "-o", str(out)]) == 0
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 50_000


def _plotted_figure(monkeypatch, tmp_path, motion):
    """`trajgen plot motion`, keeping the matplotlib figure it drew."""
    import trajgen.plotting as plotting

    figures = []
    draw = plotting.trajectory_figure

    def keep(*args, **kwargs):
        figures.append(draw(*args, **kwargs))
        return figures[-1]

    monkeypatch.setattr(plotting, "trajectory_figure", keep)
    assert main(["plot", str(motion), "-o", str(tmp_path / "p.png")]) == 0
    (fig,) = figures
    return fig


def _timing_lines(ax):
    return sorted(line.get_ydata()[0] for line in ax.get_lines()
                  if line.get_label().startswith("timing limit"))


def test_plot_of_an_untimed_motion_draws_the_limits_it_was_timed_to(monkeypatch, tmp_path):
    # untimed_sweep is timed at speed = 0.8, i.e. to 0.8 vmax and 0.64 amax: with only the
    # full limits drawn one could not see where the timing is tight.
    fig = _plotted_figure(monkeypatch, tmp_path, MOTIONS / "untimed_sweep.toml")
    robot = load_robot(ROBOT)
    axes = np.array(fig.axes[:3 * robot.n_joints]).reshape(robot.n_joints, 3)
    for j in range(robot.n_joints):
        v, a = robot.max_velocity[j], robot.max_acceleration[j]
        assert _timing_lines(axes[j, 0]) == []
        np.testing.assert_allclose(_timing_lines(axes[j, 1]), [-0.8 * v, 0.8 * v])
        np.testing.assert_allclose(_timing_lines(axes[j, 2]), [-0.64 * a, 0.64 * a])
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    assert "timing limit (speed 0.8: 0.8·vmax, 0.64·amax)" in legend and "limit" in legend
    # and the curve is timed to them: the waist's accelerations sit on the line
    m = load_motion(MOTIONS / "untimed_sweep.toml")
    ts = np.linspace(0, m.trajectory.duration, 4001)
    peak = np.abs(m.trajectory(ts, 2)[:, 0]).max()
    assert peak == pytest.approx(0.64 * robot.max_acceleration[0], rel=1e-6)


@pytest.mark.parametrize("motion", ["wave_hello", "untimed at full speed"])
def test_plot_draws_no_timing_limit_without_a_speed_below_1(monkeypatch, tmp_path, motion):
    if motion == "wave_hello":
        path = MOTIONS / "wave_hello.toml"          # timed keyframes: not timed by trajgen
    else:
        path = tmp_path / "full.toml"               # no speed key: timed to the full limits
        path.write_text(f'robot = "{ROBOT}"\nkind = "hermite"\n'
                        '[[keyframes]]\npositions = [0, 0, 0, 0, 0, 0]\n'
                        '[[keyframes]]\npositions = [0.5, 0, 0, 0, 0, 0]\n')
    fig = _plotted_figure(monkeypatch, tmp_path, path)
    assert all(_timing_lines(ax) == [] for ax in fig.axes)
    assert not any(t.get_text().startswith("timing")
                   for t in fig.legends[0].get_texts())


def test_degrees_names_and_held_joints(tmp_path):
    f = tmp_path / "m.toml"
    f.write_text(f'''robot = "{ROBOT}"
units = "deg"
kind = "monotone"
[[keyframes]]
time = 0
positions = [0, 0, 0, 0, 0, 0]
[[keyframes]]
time = 1
positions = {{ elbow = 45 }}
[[keyframes]]
time = 2.5
positions = {{ waist = -90 }}
''')
    m = load_motion(f)
    np.testing.assert_allclose(m.positions[:, 0], np.radians([0, 0, -90]))
    np.testing.assert_allclose(m.positions[:, 2], np.radians([0, 45, 45]))
    assert m.kind == "monotone" and tg.check_overshoot(m.trajectory).ok


HELD = """robot = "{robot}"
kind = "catmull_rom"
units = "deg"
{extra}
[[keyframes]]
time = 0
positions = [0, 0, 0, 0, 0, 0]
[[keyframes]]
time = 1.5
positions = {{ waist = 30, elbow = -40 }}
[[keyframes]]
time = 2.5
positions = {{ elbow = -80 }}
[[keyframes]]
time = 4
positions = {{ waist = 0 }}
"""


@pytest.mark.parametrize("extra, clean", [("", True), ('held_joints = "still"', True),
                                          ('held_joints = "swing"', False)])
def test_a_joint_a_keyframe_leaves_out_is_held_still_by_default(tmp_path, extra, clean):
    # The README's motion-file pattern (keyframes that name only what changes) with the
    # default kind: the waist is held at 30 deg from 1.5 s to 2.5 s, the elbow at -80 deg
    # from 2.5 s to 4 s.  Plain Catmull-Rom ("swing") carries both past their holds and
    # back, bracket overshoot; the default keeps them still.
    path = tmp_path / "m.toml"
    path.write_text(HELD.format(robot=ROBOT, extra=extra))
    m = load_motion(path)
    report = tg.check_robot(m.trajectory, m.robot, from_rest=True)
    assert report.ok is clean
    waist = m.trajectory(np.linspace(1.5, 2.5, 21))[:, 0]
    if clean:
        np.testing.assert_allclose(waist, np.radians(30), rtol=0, atol=1e-15)
    else:
        assert {v.joint_name for v in report} == {"waist", "elbow"}
        assert waist.max() > np.radians(30)


def test_held_joints_is_a_catmull_rom_setting(tmp_path, capsys):
    path = tmp_path / "m.toml"
    path.write_text(HELD.format(robot=ROBOT, extra='held_joints = "still"')
                    .replace('kind = "catmull_rom"', 'kind = "monotone"'))
    assert main(["check", str(path)]) == 2
    err = capsys.readouterr().err
    assert "held_joints" in err and "monotone" in err and err.count("\n") == 1


def test_playback_pingpong_from_a_motion_file(tmp_path):
    f = tmp_path / "m.toml"
    f.write_text(f'''robot = "{ROBOT}"
playback = "pingpong"
cycles = 2
[[keyframes]]
time = 0
positions = [0, 0, 0, 0, 0, 0]
[[keyframes]]
time = 1
positions = [0.5, 0, 0, 0, 0, 0]
[[keyframes]]
time = 2
positions = [1.0, 0, 0, 0, 0, 0]
''')
    m = load_motion(f)
    assert m.trajectory.duration == pytest.approx(8.0)
    np.testing.assert_allclose(m.positions[:, 0], [0, .5, 1, .5, 0, .5, 1, .5, 0])


GOOD_HEAD = f'robot = "{ROBOT}"\n'
KF = "[[keyframes]]\ntime = {t}\npositions = {p}\n"
ZERO = "[0, 0, 0, 0, 0, 0]"


@pytest.mark.parametrize("name,text,needles", [
    ("nan", GOOD_HEAD + KF.format(t=0, p=ZERO) + KF.format(t=1, p="[0, nan, 0, 0, 0, 0]"),
     ["keyframes[1].positions[1]", "nan", "finite"]),
    ("inf_time", GOOD_HEAD + KF.format(t=0, p=ZERO) + KF.format(t="inf", p=ZERO),
     ["keyframes[1].time", "finite"]),
    ("not_increasing", GOOD_HEAD + KF.format(t=1, p=ZERO) + KF.format(t=1, p=ZERO),
     ["keyframes[1].time", "strictly increasing"]),
    ("one_keyframe", GOOD_HEAD + KF.format(t=0, p=ZERO), ["keyframes", "at least 2"]),
    ("shape", GOOD_HEAD + KF.format(t=0, p=ZERO) + KF.format(t=1, p="[0, 0, 0]"),
     ["keyframes[1].positions", "6 values"]),
    ("unknown_joint", GOOD_HEAD + KF.format(t=0, p=ZERO) + KF.format(t=1, p="{ knee = 1 }"),
     ["keyframes[1].positions.knee = 1:", "unknown joint 'knee'", "waist"]),
    ("missing_positions", GOOD_HEAD + KF.format(t=0, p=ZERO) + "[[keyframes]]\ntime = 1\n",
     ["keyframes[1].positions", "missing"]),
    ("wrong_type", GOOD_HEAD + KF.format(t=0, p=ZERO) + KF.format(t='"soon"', p=ZERO),
     ["keyframes[1].time", "'soon'", "a number"]),
    ("unknown_kind", GOOD_HEAD + 'kind = "bspline"\n' + KF.format(t=0, p=ZERO)
     + KF.format(t=1, p=ZERO), ["kind", "bspline", "catmull_rom"]),
    ("no_robot", 'robot = "nowhere.toml"\n' + KF.format(t=0, p=ZERO) + KF.format(t=1, p=ZERO),
     ["robot", "nowhere.toml", "not found"]),
    ("missing_robot_key", KF.format(t=0, p=ZERO) + KF.format(t=1, p=ZERO),
     ["robot", "missing"]),
    ("not_toml", "robot = [unclosed\n", ["not valid TOML"]),
    ("unknown_key", GOOD_HEAD + "speeed = 2\n" + KF.format(t=0, p=ZERO)
     + KF.format(t=1, p=ZERO), ["speeed", "unknown key"]),
    ("hermite_without_velocities", GOOD_HEAD + 'kind = "hermite"\n' + KF.format(t=0, p=ZERO)
     + KF.format(t=1, p=ZERO), ["velocities", "hermite"]),
    ("loop_not_closed", GOOD_HEAD + 'ends = "loop"\n' + KF.format(t=0, p=ZERO)
     + KF.format(t=1, p="[1, 0, 0, 0, 0, 0]") + KF.format(t=2, p="[2, 0, 0, 0, 0, 0]"),
     ["must end where it starts"]),
    # cycles without a repeating playback would play the motion once whatever it said
    ("cycles_without_playback", GOOD_HEAD + "cycles = 3\n" + KF.format(t=0, p=ZERO)
     + KF.format(t=1, p="[1, 0, 0, 0, 0, 0]"),
     ["cycles = 3", "playback 'once'", "'loop' or 'pingpong'"]),
    ("cycles_with_playback_once", GOOD_HEAD + 'playback = "once"\ncycles = 2\n'
     + KF.format(t=0, p=ZERO) + KF.format(t=1, p="[1, 0, 0, 0, 0, 0]"),
     ["cycles = 2", "'loop' or 'pingpong'"]),
    ("cycles_untimed_once", GOOD_HEAD + "cycles = 2\n[[keyframes]]\npositions = " + ZERO
     + "\n[[keyframes]]\npositions = [1, 0, 0, 0, 0, 0]\n",
     ["cycles = 2", "'loop' or 'pingpong'"]),
])
def test_bad_motion_files(tmp_path, name, text, needles):
    f = tmp_path / f"{name}.toml"
    f.write_text(text)
    code, out, err = run_cli("check", f)
    assert code == 2, (out, err)
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    assert str(f) in lines[0]
    for needle in needles:
        assert needle in lines[0], lines[0]
    with pytest.raises(tg.ConfigError):                    # same family in the Python API
        load_motion(f)


def test_unreadable_and_missing_files(tmp_path):
    code, _, err = run_cli("check", tmp_path / "absent.toml")
    assert code == 2 and "no such file" in err and "Traceback" not in err
    code, _, err = run_cli("check", tmp_path)
    assert code == 2 and "directory" in err
    binary = tmp_path / "b.toml"
    binary.write_bytes(b"\xff\xfe\x00garbage")
    code, _, err = run_cli("check", binary)
    assert code == 2 and str(binary) in err and "Traceback" not in err


@pytest.mark.parametrize("edit,needles", [
    (("max_velocity = 1.28", "max_velocity = -1.0"), ["joints[0].max_velocity", "positive"]),
    (('name = "waist"', 'name = "shoulder"'), ["joints[1].name", "listed twice"]),
    (("id = 2,", "id = 1,"), ["joints[1].servo.id", "listed twice"]),
    (("lower = -3.023  ", "lower = 4.0  "), ["joints[0].lower", "below"]),
    (("max_acceleration = 6.56", 'max_acceleration = "high"'),
     ["joints[0].max_acceleration", "a number"]),
])
def test_bad_robot_configs(tmp_path, edit, needles):
    text = ROBOT.read_text()
    assert edit[0] in text
    bad = tmp_path / "robot.toml"
    bad.write_text(text.replace(edit[0], edit[1], 1))
    code, out, err = run_cli("check", MOTIONS / "wave_hello.toml", "--robot", bad)
    assert code == 2, out + err
    line = err.strip()
    assert "\n" not in line and str(bad) in line
    for needle in needles:
        assert needle in line, line


def test_plot_writes_what_matplotlib_writes_and_rejects_the_rest(tmp_path):
    code, _, err = run_cli("plot", MOTIONS / "wave_hello.toml", "-o", tmp_path / "x.xyz")
    assert code == 2 and "--output" in err and "unknown plot format" in err and "'png'" in err
    code, out, _ = run_cli("plot", MOTIONS / "wave_hello.toml", "-o", tmp_path / "x.svg")
    assert code == 0 and (tmp_path / "x.svg").read_text().lstrip().startswith("<?xml")


@pytest.mark.parametrize("args,needle", [(("--tolerance", "nan"), "--tolerance"),
                                         (("--tolerance", "-1"), "--tolerance"),
                                         (("--rows", "-3"), "--rows")])
def test_check_rejects_bad_options(args, needle):
    # --tolerance nan would silence the bracket check (NaN compares false).
    code, out, err = run_cli("check", MOTIONS / "wave_overshoot.toml", *args)
    assert code == 2 and out == "" and "Traceback" not in err, (out, err)
    assert needle in err and len(err.strip().splitlines()) == 1


def test_pingpong_reverses_hermite_velocities_on_the_way_back(tmp_path):
    # The return leg plays the keyframes backwards: a keyframe passed at +0.3 rad/s going
    # out is passed at -0.3 rad/s coming back (+0.3 there would overshoot it).
    f = tmp_path / "m.toml"
    kf = "[[keyframes]]\ntime = {}\npositions = [{}, 0, 0, 0, 0, 0]\n" \
         "velocities = [{}, 0, 0, 0, 0, 0]\n"
    f.write_text(f'robot = "{ROBOT}"\nkind = "hermite"\nplayback = "pingpong"\ncycles = 2\n'
                 + kf.format(0, 0, 0) + kf.format(1, 0.5, 0.3) + kf.format(2, 1.0, 0))
    m = load_motion(f)
    np.testing.assert_allclose(m.positions[:, 0], [0, .5, 1, .5, 0, .5, 1, .5, 0])
    np.testing.assert_allclose(m.velocities[:, 0], [0, .3, 0, -.3, 0, .3, 0, -.3, 0])
    assert tg.check_robot(m.trajectory, m.robot).ok


@pytest.mark.parametrize("ends", ["natural"])
def test_hermite_rejects_an_end_condition_it_cannot_honour(tmp_path, ends):
    kf = "[[keyframes]]\ntime = {}\npositions = [{}, 0, 0, 0, 0, 0]\n" \
         "velocities = [0, 0, 0, 0, 0, 0]\n"
    f = tmp_path / "m.toml"
    f.write_text(f'robot = "{ROBOT}"\nkind = "hermite"\nends = "{ends}"\n'
                 + kf.format(0, 0) + kf.format(1, 0.5) + kf.format(2, 0))
    code, out, err = run_cli("check", f)
    assert code == 2 and out == "" and "Traceback" not in err, (out, err)
    assert str(f) in err and "ends" in err and repr(ends) in err


def test_a_hermite_loop_is_periodic_and_must_close(tmp_path):
    kf = "[[keyframes]]\ntime = {}\npositions = [{}, 0, 0, 0, 0, 0]\n" \
         "velocities = [{}, 0, 0, 0, 0, 0]\n"
    f = tmp_path / "m.toml"
    head = f'robot = "{ROBOT}"\nkind = "hermite"\nends = "loop"\n'
    f.write_text(head + kf.format(0, 0, 0.1) + kf.format(1, 0.5, 0) + kf.format(2, 0, 0.1))
    m = load_motion(f)
    assert m.trajectory.periodic
    np.testing.assert_allclose(m.trajectory(2.5), m.trajectory(0.5), atol=1e-15)
    f.write_text(head + kf.format(0, 0, 0.1) + kf.format(1, 0.5, 0) + kf.format(2, 0, 0.2))
    code, _, err = run_cli("check", f)
    assert code == 2 and "velocities[-1]" in err and "end as it starts" in err


def test_a_segment_too_short_to_represent_is_one_clean_line(tmp_path):
    # times 0 and 1e-300 are strictly increasing, but the cubic overflows: numpy's
    # overflow warnings went to stderr and the message named no keyframe time.
    f = tmp_path / "m.toml"
    f.write_text(GOOD_HEAD + KF.format(t=0, p=ZERO)
                 + KF.format(t="1e-300", p="[1, 0, 0, 0, 0, 0]"))
    code, out, err = run_cli("check", f)
    assert code == 2 and out == "", (out, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Warning" not in err, err
    # named at the file's own key since the door refuses steps under a microsecond
    assert str(f) in lines[0] and "keyframes[1].time" in lines[0] and "1e-300" in lines[0]


def test_plot_to_an_unwritable_path_is_one_clean_line(tmp_path):
    # A directory named x.png, or a file standing where the parent directory should be:
    # one line and exit 2, not an OSError traceback.
    (tmp_path / "x.png").mkdir()
    (tmp_path / "file").write_text("")
    for out_path in (tmp_path / "x.png", tmp_path / "file" / "y.png"):
        code, out, err = run_cli("plot", MOTIONS / "wave_hello.toml", "-o", out_path)
        assert code == 2 and "Traceback" not in err, err
        assert "--output" in err and str(out_path) in err and len(err.strip().splitlines()) == 1


def test_cycles_with_a_repeating_playback_still_repeats(tmp_path):
    f = tmp_path / "m.toml"
    for playback, duration in (("loop", 6.0), ("pingpong", 6.0)):
        f.write_text(GOOD_HEAD + f'playback = "{playback}"\ncycles = 3\n'
                     + KF.format(t=0, p=ZERO) + KF.format(t=1, p="[1, 0, 0, 0, 0, 0]"))
        assert load_motion(f).trajectory.duration == pytest.approx(duration), playback


# ------------------------------------------------------------------------ argparse errors
WAVE = MOTIONS / "wave_hello.toml"


@pytest.mark.parametrize("argv, prog, words", [
    (["run", WAVE, "--rate", "abc"], "trajgen run",
     ["argument --rate: invalid float value: 'abc'"]),
    (["run", WAVE, "--clock", "wallclock"], "trajgen run",
     ["argument --clock: invalid choice: 'wallclock'", "'lockstep', 'realtime'"]),
    (["scan"], "trajgen scan", ["the following arguments are required: --port"]),
    (["check"], "trajgen check", ["the following arguments are required: motion"]),
    (["check", WAVE, "--rows", "many"], "trajgen check", ["--rows", "'many'"]),
    (["plot"], "trajgen plot", ["the following arguments are required: motion"]),
    (["plot", WAVE, "-o"], "trajgen plot", ["argument -o/--output: expected one argument"]),
    (["bus-budget", "--servos", "six", "--baud", "1000000"], "trajgen bus-budget",
     ["argument --servos: invalid int value: 'six'"]),
    (["emulate", "--robot", ROBOT, "--physics", "spring"], "trajgen emulate",
     ["argument --physics: invalid choice: 'spring'"]),
    # argparse itself blamed the top-level parser ("trajgen: error: ...") for these
    (["run", WAVE, "--bogus", "1"], "trajgen run", ["unrecognized arguments: --bogus 1"]),
    (["frob"], "trajgen", ["argument COMMAND: invalid choice: 'frob'", "'bus-budget'"]),
    ([], "trajgen", ["the following arguments are required: COMMAND"]),
])
def test_argparse_errors_are_one_line_naming_the_verb(argv, prog, words, capsys):
    with pytest.raises(SystemExit) as stop:
        main([str(a) for a in argv])
    assert stop.value.code == 2
    out, err = capsys.readouterr()
    assert out == "" and err.count("\n") == 1 and "usage:" not in err, err
    line = err.rstrip("\n")
    assert line.startswith(f"{prog}: error: ") and line.endswith(f" (see {prog} --help)"), line
    for word in words:
        assert word in line, line


def test_argparse_error_through_the_console_entry_point():
    """In a fresh process (``python -m trajgen``): the console entry's exit status."""
    code, out, err = run_process("run", WAVE, "--rate", "abc")
    assert code == 2 and out == ""
    assert err == ("trajgen run: error: argument --rate: invalid float value: 'abc' "
                   "(see trajgen run --help)\n")


def test_help_is_still_the_full_usage(capsys):
    with pytest.raises(SystemExit) as stop:
        main(["run", "--help"])
    assert stop.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: trajgen run") and "--rate HZ" in out


def test_version():
    """In a fresh process, as a user asks it."""
    code, out, _ = run_process("--version")
    assert code == 0 and out == f"trajgen {tg.__version__}\n"


def test_a_robot_config_not_found_shows_the_resolved_paths_tried(tmp_path):
    f = tmp_path / "m.toml"
    f.write_text('robot = "../robots/arm"\n' + KF.format(t=0, p=ZERO) + KF.format(t=1, p=ZERO))
    code, _, err = run_cli("check", f)
    tried = [str((tmp_path / "../robots/arm").resolve()),
             str((tmp_path / "../robots/arm.toml").resolve())]
    assert code == 2 and all(t in err for t in tried) and "/../" not in err
    code, _, err = run_cli("check", MOTIONS / "wave_hello.toml", "--robot", "no/such.toml")
    assert code == 2 and str((ROOT / "no" / "such.toml").resolve()) in err
