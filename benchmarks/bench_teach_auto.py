"""`trajgen teach --auto` keyframe reduction against keeping every k-th sample.

Records 12 s of a hand teaching the OpenManipulator-X on the emulated chain (the real
dynamixel-sdk on a pty, lockstep clock, 200 Hz): the scripted hand makes minimum-jerk
moves between random poses with pauses, as a person moving an arm does.  Then, for each
kind and tolerance, :func:`trajgen.teach.fit_keyframes` (greedy insertion at the worst
sample, then pruning) keeps its keyframes; the peer keeps every k-th sample with the
largest k whose error is no worse than the fit's.  Prints keyframes per second of
recording, the error reached (rad, at every sample), the fit's compute time, and the
ratio of keyframes (every-k-th / fit: how many times fewer the fit keeps).
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from sim.dynamixel.hand import load_hand
from trajgen.backends import get_backend
from trajgen.commands.emulate import chain_for_robot
from trajgen.robot import load_robot
from trajgen.teach import KeyPress, ScriptedKeys, every_kth_error, fit_keyframes, record

ROOT = Path(__file__).resolve().parents[1]
ROBOT = ROOT / "configs" / "robots" / "open_manipulator_x.toml"
SECONDS = 12.0
RATE = 200.0


def hand_rows(seconds: float, seed: int = 7) -> np.ndarray:
    """(N, 1 + 4) rows of time and ticks: minimum-jerk moves of 0.8-1.6 s to random
    poses within +-0.8 rad, each followed by a 0.2-0.6 s pause, 100 rows a second."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, seconds + 1e-9, 0.01)
    q = np.zeros((t.size, 4))
    pose, at = np.zeros(4), 0.3
    while at < seconds - 0.5:
        duration = rng.uniform(0.8, 1.6)
        target = rng.uniform(-0.8, 0.8, 4)
        s = np.clip((t - at) / duration, 0.0, 1.0)
        blend = 10 * s**3 - 15 * s**4 + 6 * s**5
        moving = t >= at
        q[moving] = pose + blend[moving, None] * (target - pose)
        pose, at = target, at + duration + rng.uniform(0.2, 0.6)
    ticks = 2048 + q / (2 * np.pi / 4096)
    return np.column_stack([t, ticks])


def recording(folder: Path):
    rows = hand_rows(SECONDS)
    path = folder / "hand.csv"
    path.write_text("time,11,12,13,14\n" + "".join(",".join(f"{x:.4f}" for x in r) + "\n"
                                                  for r in rows))
    robot = load_robot(ROBOT)
    chain = chain_for_robot(robot, clock="lockstep", lockstep_dt=1 / RATE,
                            hand=load_hand(path), return_delay=0)
    with chain:
        with get_backend("dynamixel")(robot, rate_hz=RATE, clock="lockstep",
                                      port=chain.port_path) as backend:
            keys = ScriptedKeys([KeyPress(int(SECONDS * RATE), "q")])
            rec = record(backend, range(4), keys)
    assert rec.hold.ok and not rec.fault, (rec.hold, rec.fault)
    return rec.times, rec.positions


def every_kth_for(times, positions, kind, error) -> tuple[int, int, float]:
    """(k, keyframes, error) of the largest k whose every-k-th error <= ``error``."""
    best = (1, times.size, 0.0)
    for k in range(2, times.size):
        kept, err = every_kth_error(times, positions, k, kind=kind)
        if err <= error:
            best = (k, kept, err)
        elif k > 4 * best[0] + 8:            # errors grow with k: far past, stop
            break
    return best


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        times, positions = recording(Path(tmp))
        wall = time.perf_counter() - t0
    seconds = float(times[-1] - times[0])
    print(f"recording: {times.size} samples, {seconds:.2f} s at {RATE:g} Hz on the emulated "
          f"chain ({wall:.2f} s wall)")
    print(f"{'kind':<12}{'tol rad':>8}{'fit kf':>8}{'kf/s':>7}{'error':>10}{'fit ms':>8}"
          f"{'k':>5}{'kth kf':>8}{'kth err':>10}{'ratio':>8}")
    for kind in ("catmull_rom", "monotone", "linear"):
        for tol in (0.005, 0.01, 0.02):
            t1 = time.perf_counter()
            fit = fit_keyframes(times, positions, kind=kind, tolerance=tol)
            ms = (time.perf_counter() - t1) * 1e3
            k, kept, err = every_kth_for(times, positions, kind, fit.error)
            n = fit.indices.size
            print(f"{kind:<12}{tol:>8g}{n:>8}{n / seconds:>7.2f}{fit.error:>10.5f}{ms:>8.1f}"
                  f"{k:>5}{kept:>8}{err:>10.5f}{kept / n:>7.1f}x")


if __name__ == "__main__":
    main()
