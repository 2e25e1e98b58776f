"""The run summary's "jerk" and "acceleration_jump": per joint, the largest |jerk| and
acceleration jump of what was sent, exact from the pieces over the span streamed; checked
against the exact checker's own report and dense sampling."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import trajgen
from trajgen.backends.mujoco import MujocoBackend
from trajgen.cli import main
from trajgen.gate import Policy, pass_gate
from trajgen.log import MOTION
from trajgen.motion import load_motion
from trajgen.stream import Streamer, sent_jerk

from test_stream import Recorder

ROOT = Path(__file__).resolve().parents[1]
WAVE = ROOT / "configs" / "motions" / "wave_hello.toml"
NAMES = ("a", "b", "c")
ROBOT = trajgen.Robot.from_limits(NAMES, lower=-2.0, upper=2.0, max_velocity=[2.0, 2.0, 3.0],
                                  max_acceleration=8.0, name="three")
RATE = 100


class Faulting(Recorder):
    """A perfect servo whose read reports a fault once ``fault_at`` writes were made."""

    def __init__(self, robot, *, fault_at=None, **kwargs):
        super().__init__(robot, **kwargs)
        self.fault_at = fault_at

    def read(self):
        state = super().read()
        if self.fault_at is not None and len(self.writes) >= self.fault_at:
            return state._replace(fault="overload")
        return state


def checker_figures(traj, names, *, before=np.inf):
    """Per joint, from the exact checker: the largest |jerk| over the segments starting
    before ``before`` (s) and the largest acceleration jump at the knots before it (the
    start from rest included; the end only when ``before`` is past it)."""
    J = traj.n_joints
    rep = trajgen.check_trajectory(traj, max_jerk=np.full(J, 1e-300),
                                   max_acceleration_jump=np.zeros(J), from_rest=True,
                                   brackets=False)
    jerk, jump = np.zeros(J), np.zeros(J)
    for v in rep.violations:
        if v.kind == "jerk" and traj.times[v.segment] < before:
            jerk[v.joint] = max(jerk[v.joint], abs(v.value))
        elif v.kind == "acceleration_jump" and (v.time < before or v.time == traj.t0):
            jump[v.joint] = max(jump[v.joint], v.value)
    return dict(zip(names, jerk)), dict(zip(names, jump))


def sampled_jerk(traj, before=np.inf):
    """(J,) the largest |a(t + dt) - a(t)| / dt sampled densely inside each segment."""
    out = np.zeros(traj.n_joints)
    for t0, t1 in zip(traj.times[:-1], traj.times[1:]):
        if t0 >= before:
            break
        t = np.linspace(t0, t1, 202)[1:-1]
        a = traj(t, derivative=2)
        out = np.maximum(out, np.abs(np.diff(a, axis=0) / np.diff(t)[:, None]).max(axis=0))
    return out


def growing():
    """A catmull_rom wave whose swings, and so its jerks, grow segment by segment."""
    t = np.arange(7) * 0.8
    q = np.array([[0, 0, 0], [0.02, -0.01, 0.01], [-0.04, 0.03, -0.02], [0.1, -0.08, 0.05],
                  [-0.25, 0.2, -0.12], [0.5, -0.4, 0.3], [0, 0, 0]])
    traj = trajgen.catmull_rom(t, q, joint_names=list(NAMES))
    assert not trajgen.check_trajectory(traj, ROBOT.lower, ROBOT.upper, ROBOT.max_velocity,
                                        ROBOT.max_acceleration, from_rest=True).hard
    return traj


def rep(traj):
    return trajgen.check_overshoot(traj, ROBOT.lower, ROBOT.upper, ROBOT.max_velocity,
                                   ROBOT.max_acceleration)


# -- a whole run on the simulated arm -------------------------------------------------------
def test_a_catmull_rom_run_on_mujoco_reports_the_exact_jerk_and_jump(tmp_path, capsys):
    motion = load_motion(WAVE)
    assert motion.trajectory.kind == "catmull_rom"
    traj = pass_gate(motion, Policy(), rate_hz=RATE).trajectory
    code = main(["run", str(WAVE), "--json", "--rate", str(RATE), "--no-plot",
                 "--log", str(tmp_path / "run.csv")])
    summary = json.loads(capsys.readouterr().out)
    assert code == 0 and summary["ticks"] == 6 * RATE + 1      # no move-to-start
    names = list(motion.robot.joint_names)
    jerk, jump = checker_figures(traj, names)
    assert set(summary["jerk"]) == set(summary["acceleration_jump"]) == set(names)
    for name in names:
        assert summary["jerk"][name] == pytest.approx(jerk[name], rel=1e-12, abs=1e-12)
        assert summary["acceleration_jump"][name] == pytest.approx(jump[name], rel=1e-12,
                                                                   abs=1e-12)
    # the exact figure against dense sampling (a cubic's acceleration is linear in t)
    np.testing.assert_allclose([summary["jerk"][n] for n in names], sampled_jerk(traj),
                               rtol=1e-6, atol=1e-9)
    # the wave really jerks and jumps (the C1 keyframes): not a vacuous zero
    assert max(summary["jerk"].values()) > 1.0 and max(summary["acceleration_jump"].values()) > 1.0

    code = main(["run", str(WAVE), "--rate", str(RATE), "--no-plot",
                 "--log", str(tmp_path / "run.csv")])
    out = capsys.readouterr().out
    j = max(jerk, key=jerk.get)
    a = max(jump, key=jump.get)
    assert code == 0
    assert (f"largest jerk {jerk[j]:.4g} rad/s^3 ({j}), acceleration jump {jump[a]:.4g} "
            f"rad/s^2 ({a}) of what was sent") in " ".join(out.split())


def test_the_streamer_on_mujoco_agrees_with_the_checker(tmp_path):
    motion = load_motion(WAVE)
    gated = pass_gate(motion, Policy(), rate_hz=RATE)
    with MujocoBackend(motion.robot, rate_hz=RATE, clock="lockstep") as arm:
        result = Streamer(arm, motion.robot).run(gated.trajectory, gated.report)
    assert result.stopped == "done" and result.move_to_start is None
    jerk, jump = checker_figures(gated.trajectory, list(motion.robot.joint_names))
    assert result.jerk == pytest.approx(jerk, rel=1e-12, abs=1e-12)
    assert result.acceleration_jump == pytest.approx(jump, rel=1e-12, abs=1e-12)


# -- a run that ended early ---------------------------------------------------------------
@pytest.mark.parametrize("fault_at", [60, 150, 250])
def test_a_run_stopped_by_a_fault_reports_only_what_was_sent(fault_at):
    traj = growing()
    arm = Faulting(ROBOT, rate_hz=RATE, clock="lockstep", fault_at=fault_at)
    with arm:
        result = Streamer(arm, ROBOT).run(traj, rep(traj))
    assert result.stopped == "fault" and "overload" in result.fault
    assert len(arm.writes) == fault_at
    t_last = (fault_at - 1) / RATE                      # the last tick sent
    jerk, jump = checker_figures(traj, NAMES, before=t_last)
    assert result.jerk == pytest.approx(jerk, rel=1e-12, abs=1e-12)
    assert result.acceleration_jump == pytest.approx(jump, rel=1e-12, abs=1e-12)
    np.testing.assert_allclose(list(result.jerk.values()), sampled_jerk(traj, t_last),
                               rtol=1e-6, atol=1e-9)
    # the motion's later segments jerk harder: the whole motion's figure is not reported
    whole, whole_jump = checker_figures(traj, NAMES)
    assert all(result.jerk[n] < 0.8 * whole[n] for n in NAMES)
    assert all(result.acceleration_jump[n] < 0.8 * whole_jump[n] for n in NAMES)
    assert result.summary()["jerk"] == result.jerk


def test_a_move_to_start_counts_and_a_refusal_sends_nothing():
    traj = growing()
    start = np.array([0.6, -0.5, 0.4])
    # 40 ticks of the motion after the move-to-start, then a fault
    arm = Faulting(ROBOT, rate_hz=RATE, clock="lockstep", start=start, fault_at=95 + 40)
    with arm:
        streamer = Streamer(arm, ROBOT)
        result = streamer.run(traj, rep(traj))
        mts, _ = streamer.plan_move_to_start(start, traj(traj.t0))
    assert result.stopped == "fault" and result.move_to_start is not None
    assert mts.duration == result.move_to_start.duration == 0.95
    m0 = int(np.flatnonzero(result.log.rows()["phase"] == MOTION)[0])
    c = mts.coeffs[0]
    mts_jump = np.maximum(np.abs(2 * c[2]), np.abs(mts(mts.t_end, derivative=2)))
    jerk, jump = checker_figures(traj, NAMES, before=(len(arm.writes) - 1 - m0) / RATE)
    for j, n in enumerate(NAMES):
        assert result.jerk[n] == pytest.approx(max(jerk[n], abs(6 * c[3, j])), rel=1e-12)
        assert result.acceleration_jump[n] == pytest.approx(max(jump[n], mts_jump[j]),
                                                            rel=1e-12)
    # the move-to-start's rest-to-rest cubic jerks harder than this gentle start
    assert any(abs(6 * c[3, j]) > jerk[n] for j, n in enumerate(NAMES))

    # a stream the guard refuses sent nothing: zeros
    coeffs = np.zeros((2, 4, 3))
    coeffs[1, 0, 1] = 0.004
    stepped = trajgen.PiecewiseCubic([0.0, 0.5, 1.0], coeffs, joint_names=NAMES)
    arm = Faulting(ROBOT, rate_hz=RATE, clock="lockstep")
    with arm:
        result = Streamer(arm, ROBOT).run(stepped, trajgen.check_trajectory(stepped,
                                                                           brackets=False))
    assert result.stopped == "fault" and arm.writes == []
    assert result.jerk == {n: 0.0 for n in NAMES} == result.acceleration_jump


def test_sent_jerk_of_spans():
    traj = growing()
    names = list(NAMES)
    assert sent_jerk([(traj, -np.inf)], names) == ({n: 0.0 for n in names},) * 2
    assert sent_jerk([(traj, traj.t0)], names) == ({n: 0.0 for n in names},) * 2
    full = sent_jerk([(traj, traj.t_end)], names)
    assert full == sent_jerk([(traj, np.inf)], names)
    assert full[0] == pytest.approx(checker_figures(traj, names)[0], rel=1e-12)
    assert full[1] == pytest.approx(checker_figures(traj, names)[1], rel=1e-12)


# -- the JSON objects -------------------------------------------------------------------------
def test_a_refused_run_has_the_keys_with_zeros(capsys):
    code = main(["run", str(ROOT / "configs" / "motions" / "wave_overshoot.toml"), "--json",
                 "--no-plot"])
    summary = json.loads(capsys.readouterr().out)
    assert code == 1 and summary["stopped"] == "refused"
    assert summary["jerk"] == {n: 0.0 for n in summary["tracking"]}
    assert summary["acceleration_jump"] == summary["jerk"]


def test_the_live_summary_has_every_key_of_run_json(tmp_path, capsys):
    code = main(["run", str(WAVE), "--json", "--rate", "200", "--no-plot",
                 "--log", str(tmp_path / "run.csv")])
    run_keys = set(json.loads(capsys.readouterr().out))
    assert code == 0 and {"jerk", "acceleration_jump"} <= run_keys
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    lines = "\n".join(json.dumps(x) for x in (
        {"cmd": "move_to", "positions": [0.1, -0.1, 0.1, 0.0, 0.1, 0.0]},
        {"cmd": "wait", "ticks": 300})) + "\n"
    proc = subprocess.run([sys.executable, "-m", "trajgen", "live",
                           str(ROOT / "configs" / "robots" / "wx250s.toml"), "--clock",
                           "lockstep", "--log", str(tmp_path / "live.csv")],
                          input=lines, capture_output=True, text=True, cwd=ROOT, env=env,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout.splitlines()[-1])
    assert summary["event"] == "summary"
    assert run_keys - {"violations"} <= set(summary), run_keys - set(summary)
    # the figures of what the session sent (exact: tests/test_live_jerk.py), per joint
    for key in ("jerk", "acceleration_jump"):
        assert set(summary[key]) == set(summary["tracking"]), key
        assert all(isinstance(x, float) and x >= 0 for x in summary[key].values())
    assert max(summary["acceleration_jump"].values()) > 0     # it moved: it jumped
