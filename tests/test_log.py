"""The tick log (trajgen.log): decimated saving, its progress and its size estimate,
on the log of a real lockstep run of the simulated arm."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from trajgen.log import TickLog

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def run_log() -> TickLog:
    """The in-memory log of wave_hello streamed on the MuJoCo arm (lockstep, 200 Hz)."""
    from trajgen.backends.mujoco import MujocoBackend
    from trajgen.gate import pass_gate
    from trajgen.motion import load_motion
    from trajgen.stream import Streamer

    gated = pass_gate(load_motion(ROOT / "configs" / "motions" / "wave_hello.toml"))
    robot = gated.motion.robot
    with MujocoBackend(robot, rate_hz=200.0, clock="lockstep") as backend:
        result = Streamer(backend, robot).run(gated.trajectory, gated.report)
    assert result.stopped == "done" and result.log.n > 1000
    return result.log


@pytest.mark.parametrize("suffix", [".csv", ".npz"])
@pytest.mark.parametrize("every", [1, 3, 50])
def test_save_every_keeps_row_zero_and_every_nth(run_log, tmp_path, suffix, every):
    calls = []
    path = run_log.save(tmp_path / f"log{suffix}", every=every,
                        progress=lambda done, total: calls.append((done, total)))
    back = TickLog.load(path)
    rows = run_log.rows()
    np.testing.assert_array_equal(back["tick"], rows["tick"][::every])
    for key in ("phase", "status", "scheduled", "commanded"):
        np.testing.assert_allclose(back[key], rows[key][::every], atol=5e-7, err_msg=key)
    total = len(rows["tick"][::every])
    assert calls[0] == (0, total) and calls[-1] == (total, total)
    assert all(a[0] <= b[0] for a, b in zip(calls, calls[1:]))


def test_a_csv_is_written_in_chunks_with_progress_between(run_log, tmp_path, monkeypatch):
    monkeypatch.setattr(TickLog, "CSV_CHUNK", 100)
    calls = []
    path = run_log.save(tmp_path / "chunks.csv", progress=lambda d, t: calls.append(d))
    n = run_log.n
    assert calls == [0, *range(100, n, 100), n, n]
    one = run_log.save(tmp_path / "one.csv")
    assert path.read_text() == one.read_text().replace("one.csv", "chunks.csv")


@pytest.mark.parametrize("suffix", [".csv", ".npz"])
def test_the_size_estimate_is_near_the_file_written(run_log, tmp_path, suffix):
    path = run_log.save(tmp_path / f"size{suffix}")
    estimate = TickLog.estimated_bytes(run_log.n, len(run_log.joint_names), run_log.rate_hz,
                                       path)
    assert 0.85 < estimate / path.stat().st_size < 1.2, (estimate, path.stat().st_size)
    assert TickLog.estimated_bytes(run_log.n, 6, 200.0, path, every=10) == pytest.approx(
        estimate / 10, rel=0.01)
