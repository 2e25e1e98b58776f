"""The C2 spline (kind "c2"): scipy's CubicSpline is the oracle for every end condition;
the exact checker finds no acceleration jump at an inner knot; motion files build, refuse
and write it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.interpolate import CubicSpline

import trajgen as tg
from trajgen.check import check_trajectory, knot_accelerations
from trajgen.errors import ConfigError, InputError
from trajgen.motion import load_motion, write_motion

ROBOTS = Path(__file__).resolve().parents[1] / "configs" / "robots"
BC_TYPE = {"clamped": "clamped", "natural": "natural", "loop": "periodic"}


def _keyframes(seed, K, J, ends, spread=(0.05, 2.0)):
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(*spread, K)) - 0.7
    p = rng.normal(size=(K, J)) * 2.0
    if ends == "loop":
        p[-1] = p[0]
    return t, p


def _agrees_with_scipy(t, p, ends):
    traj = tg.c2_spline(t, p, ends)
    oracle = CubicSpline(t, p, bc_type=BC_TYPE[ends])
    ts = np.concatenate([t, np.linspace(t[0], t[-1], 997)])
    for d in range(3):
        ours, theirs = traj(ts, d), oracle(ts, d)
        scale = 1.0 + np.abs(theirs).max()
        np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-12 * scale,
                                   err_msg=f"derivative {d}, ends {ends}")
    return traj


@pytest.mark.parametrize("ends", ["clamped", "natural", "loop"])
@pytest.mark.parametrize("K", [3, 4, 9, 60])
def test_c2_equals_scipy_cubic_spline_with_the_same_end_condition(ends, K):
    t, p = _keyframes(K, K, 7, ends)
    traj = _agrees_with_scipy(t, p, ends)
    assert traj.kind == "c2" and traj.periodic == (ends == "loop")
    np.testing.assert_allclose(traj(t), p, atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), K=st.integers(3, 25), J=st.integers(1, 12),
       ends=st.sampled_from(["clamped", "natural", "loop"]))
def test_c2_equals_scipy_on_random_uneven_keyframes(seed, K, J, ends):
    _agrees_with_scipy(*_keyframes(seed, K, J, ends), ends)


@pytest.mark.parametrize("ends", ["clamped", "natural", "loop"])
def test_the_checker_finds_no_acceleration_jump_at_any_inner_knot(ends):
    t, p = _keyframes(3, 40, 6, ends, spread=(0.01, 3.0))
    traj = tg.c2_spline(t, p, ends)
    jumps = check_trajectory(traj, brackets=False,
                             max_acceleration_jump=0.0).select("acceleration_jump")
    inner = (jumps.column("time") > t[0]) & (jumps.column("time") < t[-1])
    assert not inner.any(), jumps.table()
    if ends == "loop":                  # the wrap knot is continuous too
        assert jumps.ok
    arriving, leaving = knot_accelerations(traj)
    np.testing.assert_allclose(leaving, arriving, atol=1e-9 * (1 + np.abs(arriving).max()))
    # Catmull-Rom through the same keyframes jumps at (nearly) every inner knot.
    cr = check_trajectory(tg.catmull_rom(t, p, ends), brackets=False,
                          max_acceleration_jump=0.0).select("acceleration_jump")
    assert cr.count("acceleration_jump") > 30 * 6


def test_the_ends_mean_what_they_say():
    t, p = _keyframes(5, 8, 3, "clamped")
    clamped, natural = tg.c2_spline(t, p), tg.c2_spline(t, p, "natural")
    np.testing.assert_allclose(clamped(t[[0, -1]], 1), 0.0, atol=1e-12)   # at rest
    np.testing.assert_allclose(natural(t[[0, -1]], 2), 0.0, atol=1e-10)   # no acceleration
    # not Catmull-Rom's "natural" (end tangent = end secant)
    cr = tg.catmull_rom(t, p, "natural")
    assert not np.allclose(natural.velocities_out[0], cr.velocities_out[0])
    closed = tg.c2_spline(t, np.vstack([p[:-1], p[:1]]), "loop")
    np.testing.assert_allclose(closed(t[-1] + 0.3), closed(t[0] + 0.3), atol=1e-12)


def test_a_moved_keyframe_changes_the_whole_c2_curve_but_only_nearby_catmull_rom():
    t, p = _keyframes(8, 12, 1, "clamped")
    moved = p.copy()
    moved[6] += 0.5
    c2_diff = np.abs(tg.c2_spline(t, moved).coeffs - tg.c2_spline(t, p).coeffs).max(axis=(1, 2))
    cr_diff = np.abs(tg.catmull_rom(t, moved).coeffs
                     - tg.catmull_rom(t, p).coeffs).max(axis=(1, 2))
    assert (c2_diff > 1e-9).all()
    assert set(np.flatnonzero(cr_diff > 1e-12)) == {4, 5, 6, 7}


def test_too_few_keyframes_bad_ends_and_open_loops_are_input_errors():
    with pytest.raises(InputError) as err:
        tg.c2_spline([0.0, 1.0], [[0.0], [1.0]])
    assert err.value.key == "keyframes" and err.value.value == 2
    assert "at least 3" in str(err.value)
    with pytest.raises(InputError) as err:
        tg.c2_spline([0.0, 1.0, 2.0], [0.0, 1.0, 0.0], "pinned")
    assert err.value.key == "ends"
    with pytest.raises(InputError) as err:
        tg.c2_spline([0.0, 1.0, 2.0], [0.0, 1.0, 0.5], "loop")
    assert err.value.key == "positions[-1]"
    with pytest.raises(InputError) as err:
        tg.c2_spline([0.0, 1.0, 1.0], [0.0, 1.0, 0.5])
    assert err.value.key.startswith("times")
    with pytest.raises(InputError) as err:
        tg.c2_spline([0.0, 1e-300, 1.0], [0.0, 1e300, 0.5])
    assert err.value.key.startswith("positions")


def _motion(tmp_path, body, name="c2.toml"):
    path = tmp_path / name
    path.write_text(f'robot = "{(ROBOTS / "wx250s.toml").as_posix()}"\n' + body)
    return path


FRAMES = "".join(f"[[keyframes]]\ntime = {t}\npositions = [{q}, 0.1, -0.2, 0, {-q}, 0.3]\n"
                 for t, q in ((0.0, 0.0), (1.0, 0.5), (1.7, 0.2), (3.0, 0.6), (4.0, 0.0)))


@pytest.mark.parametrize("ends", ["clamped", "natural", "loop"])
def test_a_motion_file_with_kind_c2_builds_and_writes_back_as_c2(tmp_path, ends):
    motion = load_motion(_motion(tmp_path, f'kind = "c2"\nends = "{ends}"\n' + FRAMES))
    assert motion.kind == "c2" and motion.trajectory.kind == "c2"
    expected = tg.c2_spline(motion.times, motion.positions, ends)
    np.testing.assert_array_equal(motion.trajectory.coeffs, expected.coeffs)
    written = write_motion(tmp_path / "out.toml", motion)
    assert 'kind = "c2"' in written.read_text()
    assert "velocities" not in written.read_text()
    again = load_motion(written)
    assert again.kind == "c2" and again.ends == ends and again.trajectory.kind == "c2"
    np.testing.assert_array_equal(again.times, motion.times)
    np.testing.assert_allclose(again.trajectory.coeffs, motion.trajectory.coeffs,
                               rtol=0, atol=1e-12)


def test_a_looped_c2_motion_and_playback_build(tmp_path):
    # FRAMES ends where it starts: a closed sequence
    motion = load_motion(_motion(tmp_path, 'kind = "c2"\nends = "loop"\n' + FRAMES))
    assert motion.trajectory.periodic and motion.trajectory.kind == "c2"
    played = load_motion(_motion(tmp_path, 'kind = "c2"\nplayback = "pingpong"\ncycles = 2\n'
                                 + FRAMES, "pp.toml"))
    assert played.trajectory.kind == "c2" and played.times.size == 17


@pytest.mark.parametrize("extra, key, says", [
    ("tension = 0.5\n", "tension", "catmull_rom"),
    ('held_joints = "swing"\n', "held_joints", "catmull_rom"),
])
def test_catmull_rom_settings_with_c2_are_config_errors(tmp_path, extra, key, says):
    with pytest.raises(ConfigError) as err:
        load_motion(_motion(tmp_path, 'kind = "c2"\n' + extra + FRAMES))
    assert err.value.key == key and says in str(err.value)


def test_velocities_and_too_few_keyframes_with_c2_are_config_errors(tmp_path):
    with_vel = FRAMES.replace("positions", "velocities = [0, 0, 0, 0, 0, 0]\npositions")
    with pytest.raises(ConfigError) as err:
        load_motion(_motion(tmp_path, 'kind = "c2"\n' + with_vel))
    assert "hermite" in str(err.value)
    two = "".join(FRAMES.split("[[keyframes]]\n")[i] and "[[keyframes]]\n"
                  + FRAMES.split("[[keyframes]]\n")[i] for i in (1, 2))
    with pytest.raises(ConfigError) as err:
        load_motion(_motion(tmp_path, 'kind = "c2"\n' + two))
    assert err.value.key == "keyframes" and "at least 3" in str(err.value)


def test_untimed_waypoints_with_c2_say_which_kinds_plan_times(tmp_path):
    untimed = "".join(line for line in FRAMES.splitlines(keepends=True)
                      if not line.startswith("time"))
    with pytest.raises(ConfigError) as err:
        load_motion(_motion(tmp_path, 'kind = "c2"\n' + untimed))
    text = str(err.value)
    assert err.value.key == "keyframes" and "catmull_rom" in text and "hermite" in text


def test_c2_spline_is_exported_and_built_by_name():
    from trajgen.splines import SPLINE_KINDS, build

    assert "c2" in SPLINE_KINDS and "c2_spline" in tg.__all__
    t, p = _keyframes(1, 5, 2, "clamped")
    np.testing.assert_array_equal(build("c2", t, p, ends="natural").coeffs,
                                  tg.c2_spline(t, p, "natural").coeffs)


PAGE = (Path(__file__).resolve().parents[1] / "docs" / "smoothness.md").read_text()
SECTION = PAGE.split("## Continuous acceleration: kind = c2", 1)[1].split("\n## ", 1)[0]


def test_the_readme_c2_snippet_builds_a_c2_curve_continuous_at_its_inner_keyframe(tmp_path):
    import re

    snippet = re.search(r"```toml\n(.*?)```", SECTION, re.S).group(1)
    path = tmp_path / "snippet.toml"
    path.write_text(snippet.replace('"../robots/wx250s.toml"',
                                    f'"{(ROBOTS / "wx250s.toml").as_posix()}"'))
    motion = load_motion(path)
    assert motion.trajectory.kind == "c2"
    arriving, leaving = knot_accelerations(motion.trajectory)
    np.testing.assert_allclose(leaving, arriving, atol=1e-12)


def test_the_readme_c2_snippet_checks_clean_and_says_what_holding_a_joint_does(tmp_path,
                                                                              capsys):
    # The example was refused (5 bracket overshoots: its held joints swing under c2) and
    # the README said nothing of it; it now checks clean, and the figures it gives for
    # the same keyframes under catmull_rom and with held joints are the checker's.
    import re

    from trajgen.cli import main
    from trajgen.gate import pass_gate

    snippet = re.search(r"```toml\n(.*?)```", SECTION, re.S).group(1).replace(
        '"../robots/wx250s.toml"', f'"{(ROBOTS / "wx250s.toml").as_posix()}"')
    path = tmp_path / "snippet.toml"
    path.write_text(snippet)
    assert main(["check", str(path)]) == 0
    assert "clean" in capsys.readouterr().out
    motion = load_motion(path)
    cr = tg.catmull_rom(motion.times, motion.positions)
    jumps = check_trajectory(cr, brackets=False, max_acceleration_jump=0.0).select(
        "acceleration_jump")
    inner = (jumps.column("time") > motion.times[0]) & (jumps.column("time") < motion.times[-1])
    said = re.search(r"\((\d+) jumps, up to\s+([\d.]+) rad/s", SECTION)
    assert int(said.group(1)) == inner.sum()
    assert f"{jumps.column('value')[inner].max():.3f}" == said.group(2)
    held_line = re.search(r"`(positions = \{ waist = 20, wrist_rotate = -30 \})`", SECTION)
    held = re.sub(r"positions = \[50, -25, -30, 12, 35, 60\].*", held_line.group(1), snippet)
    path.write_text(held)
    gated = pass_gate(load_motion(path))
    count = int(re.search(r"held from 2 s on\), (\d+) overshoots", SECTION).group(1))
    assert gated.report.count("bracket") == count and not gated.report.hard
    assert "--repair makes it pass" in gated.refusal


def test_the_readme_figures_on_the_wave_motion_are_the_checkers():
    root = Path(__file__).resolve().parents[1]
    wave = load_motion(root / "configs" / "motions" / "wave_overshoot.toml")
    c2 = tg.c2_spline(wave.times, wave.positions, joint_names=wave.robot.joint_names)

    def jumps(traj):
        found = check_trajectory(traj, brackets=False,
                                 max_acceleration_jump=0.0).select("acceleration_jump")
        time = found.column("time")
        inner = (time > traj.times[0]) & (time < traj.times[-1])
        return found, inner

    found, inner = jumps(wave.trajectory)
    worst = int(np.argmax(np.where(inner, found.column("value"), -1.0)))
    assert f"{found.column('value')[worst]:.3f} rad/s²" in SECTION
    assert wave.robot.joint_names[found.column("joint")[worst]] == "wrist_rotate"
    assert f"t = {found.column('time')[worst]:g} s" in SECTION
    assert f"{int(inner.sum())} jumps in all" in SECTION
    found, inner = jumps(c2)
    assert not inner.any()
    assert f"{found.column('value').max():.3f} rad/s² where it stops" in SECTION
    overshoot = {kind: check_trajectory(traj).select("bracket")
                 for kind, traj in (("c2", c2), ("catmull_rom", wave.trajectory))}
    assert (f"brackets {overshoot['c2'].count('bracket')} times (by up to "
            f"{overshoot['c2'].column('excess').max():.3f} rad) against Catmull-Rom's "
            f"{overshoot['catmull_rom'].count('bracket')} "
            f"({overshoot['catmull_rom'].column('excess').max():.3f} rad)") in \
        " ".join(SECTION.split())
    fixed, changes = tg.repair_overshoot(c2)
    assert f"limiting {len(changes)} tangents" in SECTION


def test_check_repair_of_a_c2_motion_says_where_it_gives_up_c2(tmp_path, capsys):
    import json

    from trajgen.cli import main

    root = Path(__file__).resolve().parents[1]
    text = (root / "configs" / "motions" / "wave_overshoot.toml").read_text()
    path = tmp_path / "wave_c2.toml"
    path.write_text(text.replace('kind = "catmull_rom"', 'kind = "c2"').replace(
        '"../robots/', f'"{ROBOTS.as_posix()}/'))
    assert main(["check", str(path)]) == 1
    capsys.readouterr()
    assert main(["check", str(path), "--repair"]) == 0
    out = capsys.readouterr().out
    assert "acceleration no longer continuous (C2 given up) at keyframes: " in out
    assert "wrist_rotate 1, 2, 3, 4" in out
    assert main(["check", str(path), "--repair", "--json"]) == 0
    repaired = json.loads(capsys.readouterr().out)["repaired"]
    fixed, changes = tg.repair_overshoot(load_motion(path).trajectory)
    assert [r["acceleration_breaks"] for r in repaired] == \
        [list(c.acceleration_breaks) for c in changes]
    assert any(r["acceleration_breaks"] for r in repaired)


def test_a_retimed_c2_motion_stays_c2_and_writes_back_as_c2(tmp_path):
    from trajgen.motion import retime_motion

    fast = FRAMES.replace("time = 1.0\n", "time = 0.3\n").replace("time = 1.7\n",
                                                                  "time = 0.5\n")
    motion = load_motion(_motion(tmp_path, 'kind = "c2"\n' + fast))
    assert tg.check_robot(motion.trajectory, motion.robot).count("acceleration")
    result, retimed = retime_motion(motion)
    traj = retimed.trajectory
    assert traj.kind == "c2" and not tg.check_robot(traj, motion.robot).hard
    arriving, leaving = knot_accelerations(traj)
    np.testing.assert_allclose(leaving, arriving, atol=1e-9)
    again = load_motion(write_motion(tmp_path / "retimed.toml", retimed))
    assert again.kind == "c2"
    np.testing.assert_allclose(again.trajectory.coeffs, traj.coeffs, rtol=0, atol=1e-12)
