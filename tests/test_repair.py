"""The tangent repair of bracket overshoot (trajgen.repair): only the offending tangents
change, the result is clean, C1 and keeps its ends."""

import numpy as np
import pytest

import trajgen as tg


def test_repair_changes_only_the_offending_keyframes_and_ends_clean():
    t = np.arange(7.0)
    # joint 0: an overshoot near keyframe 2 (an almost-flat step); joint 1 smooth and clean
    p = np.array([[0.0, 0.0], [1.0, 1.0], [1.05, 2.0], [3.0, 3.0], [4.0, 2.0],
                  [5.0, 1.0], [6.0, 0.0]])
    traj = tg.catmull_rom(t, p)
    before = tg.check_overshoot(traj)
    assert before.count("bracket") > 0
    assert set(before.select("bracket").column("joint")) == {0}
    fixed, changes = tg.repair_overshoot(traj)
    assert tg.check_overshoot(fixed).ok
    changed = {(c.joint, c.keyframe) for c in changes}
    assert changed and all(j == 0 for j, _ in changed)
    untouched = [k for k in range(7) if (0, k) not in changed]
    np.testing.assert_allclose(fixed.velocities_out[untouched, 0],
                               traj.velocities_out[untouched, 0])
    np.testing.assert_allclose(fixed.velocities_out[:, 1], traj.velocities_out[:, 1])
    np.testing.assert_allclose(fixed(t), p, atol=1e-12)            # still through every key
    for c in changes:
        assert c.new == pytest.approx(fixed.velocities_out[c.keyframe, c.joint])


def test_repair_of_random_walks_is_always_clean_and_c1():
    rng = np.random.default_rng(9)
    for trial in range(30):
        K = rng.integers(3, 40)
        t = np.cumsum(rng.uniform(0.05, 2.0, K))
        p = np.round(np.cumsum(rng.normal(size=(K, 4)), axis=0), 1)
        for ends in ("clamped", "natural"):
            fixed, changes = tg.repair_overshoot(tg.catmull_rom(t, p, ends))
            report = tg.check_overshoot(fixed)
            assert report.count("bracket") == 0, (trial, ends, report.table())
            np.testing.assert_allclose(fixed.velocities_in[1:-1], fixed.velocities_out[1:-1],
                                       atol=1e-9)


def test_repair_of_a_loop_keeps_it_periodic():
    t = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    p = np.array([[0.0], [1.0], [1.1], [-1.0], [0.0]])
    fixed, changes = tg.repair_overshoot(tg.catmull_rom(t, p, "loop"))
    assert fixed.periodic
    report = tg.check_overshoot(fixed)
    assert report.ok, report.table()


def test_repair_keeps_a_clamped_end_at_rest():
    # The end velocity of a clamped curve is ~1e-15, not 0: its "limited" end tangent was
    # the PCHIP one (7 rad/s here), so a repair that touched the end knot left it moving.
    from trajgen.repair import _limited_tangents

    traj = tg.catmull_rom([0.0, 0.3, 0.7, 1.0], [[0.0], [1.3], [0.4], [1.7]])
    assert traj.velocities_in[-1, 0] != 0.0
    np.testing.assert_array_equal(_limited_tangents(traj)[[0, -1]], 0.0)
    natural = tg.catmull_rom([0.0, 0.3, 0.7, 1.0], [[0.0], [1.3], [0.4], [1.7]], "natural")
    assert np.all(_limited_tangents(natural)[[0, -1]] != 0.0)


def _c2_walk(seed, K, J, ends):
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.2, 2.0, K))
    p = np.round(np.cumsum(rng.normal(size=(K, J)), axis=0), 1)
    if ends == "loop":
        p[-1] = p[0]
    return t, p


def _inner_jumps(traj):
    """{(knot, joint)} where the exact checker finds any acceleration jump between two
    segments (the ends from rest left out; a loop's wrap knot is knot 0)."""
    from trajgen.check import check_trajectory

    K = traj.times.size
    jumps = check_trajectory(traj, brackets=False,
                             max_acceleration_jump=0.0).select("acceleration_jump")
    knots = np.searchsorted(traj.times, jumps.column("time"))
    return {(int(k), int(j)) for k, j in zip(knots, jumps.column("joint"))
            if (0 < k < K - 1) or (traj.periodic and k == 0)}


@pytest.mark.parametrize("ends", ["clamped", "natural", "loop"])
def test_c2_overshoots_more_than_catmull_rom_and_repair_names_where_it_gives_up_c2(ends):
    more = 0
    for seed in range(12):
        t, p = _c2_walk(seed, 14, 3, ends)
        c2 = tg.c2_spline(t, p, ends)
        more += tg.check_overshoot(c2).count("bracket") - \
            tg.check_overshoot(tg.catmull_rom(t, p, ends)).count("bracket")
        assert not _inner_jumps(c2)
        fixed, changes = tg.repair_overshoot(c2)
        assert tg.check_overshoot(fixed).count("bracket") == 0
        assert fixed.kind == "hermite" and fixed.periodic == (ends == "loop")
        np.testing.assert_allclose(fixed(t), p, atol=1e-12)
        # Exactly the knots next to a changed tangent (its own and its neighbours')
        # now jump in acceleration, and the changes say so.
        named = {(k, c.joint) for c in changes for k in c.acceleration_breaks}
        assert named == _inner_jumps(fixed)
        K = t.size
        near = set()
        for c in changes:
            for k in (c.keyframe - 1, c.keyframe, c.keyframe + 1):
                if ends == "loop":
                    near.add((k % (K - 1), c.joint))
                elif 0 < k < K - 1:
                    near.add((k, c.joint))
        assert named == near
        for c in changes:
            assert set(c.acceleration_breaks) <= {(c.keyframe + d) % (K - 1) if ends == "loop"
                                                  else c.keyframe + d for d in (-1, 0, 1)}
            assert c.to_dict()["acceleration_breaks"] == list(c.acceleration_breaks)
    assert more > 0          # C2 is global: it overshoots more brackets


def test_a_catmull_rom_repair_breaks_no_continuity_it_did_not_have():
    t, p = _c2_walk(3, 12, 3, "clamped")
    fixed, changes = tg.repair_overshoot(tg.catmull_rom(t, p))
    assert changes and all(c.acceleration_breaks == () for c in changes)
