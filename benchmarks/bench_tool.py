"""Benchmark: planning a tool-space motion (issue 13), ratios in one run.

For each shipped tool-space example (configs/motions/*_tool_*.toml, the vx300s and the
wx250s at their 200 Hz rate): seconds of motion planned per second of compute, from the
file to a proven trajectory (read and validate, the tool path, mink IK with daqp at
50 Hz and at every keyframe, the monotone joint fit, the gate's exact check and the
tool's deviation by FK at the robot's rate), against real time (target >= 20x), with
the deviation reached; and the same plan with IK at every tick of the robot's rate (the
plain way: one IK solution per setpoint, no fit between) as the peer, its compute and
deviation in the same run.  Best of ``--repeat`` runs each, after one warm-up (imports,
MJCF compile caches).

    python benchmarks/bench_tool.py [--repeat N]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import trajgen.tool as tool  # noqa: E402
from trajgen.gate import pass_gate  # noqa: E402
from trajgen.motion import load_motion  # noqa: E402

MOTIONS = sorted((Path(__file__).resolve().parents[1] / "configs" / "motions")
                 .glob("*_tool_*.toml"))


def plan_once(path: Path):
    """(CPU seconds, wall seconds, motion, gated) of one plan from the file to the gate's
    verdict.  The ratio is taken on this process's CPU time, which other work on a
    shared machine does not stretch (the wall time is printed beside it)."""
    cpu, wall = time.process_time(), time.perf_counter()
    motion = load_motion(path)
    gated = pass_gate(motion)
    return time.process_time() - cpu, time.perf_counter() - wall, motion, gated


def best(path: Path, repeat: int):
    runs = [plan_once(path) for _ in range(repeat)]
    return min(runs, key=lambda r: r[0])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    plan_once(MOTIONS[0])                      # warm-up
    print(f"{'motion':<22}{'s':>6}{'IK':>6}{'cpu s':>8}{'(wall)':>8}{'x real time':>13}"
          f"{'dev mm':>9}{'dev deg':>9} | {'per-tick IK':>12}{'cpu s':>8}{'x real time':>13}"
          f"{'dev mm':>9}  ours vs per-tick")
    worst = worst_wall = float("inf")
    failed = []
    for path in MOTIONS:
        secs, wall, motion, gated = best(path, args.repeat)
        if gated.refusal is not None:
            failed.append(f"{path.name}: {gated.refusal}")
        duration = motion.trajectory.duration
        dev = motion.tool.deviation(gated.trajectory)
        rate = motion.robot.rate_hz
        saved = tool.IK_RATE_HZ
        try:            # the peer: one IK solution per tick at the robot's rate
            tool.IK_RATE_HZ = rate
            peer_secs, _, peer, _ = best(path, args.repeat)
        finally:
            tool.IK_RATE_HZ = saved
        peer_dev = peer.tool.deviation()
        worst = min(worst, duration / secs)
        worst_wall = min(worst_wall, duration / wall)
        print(f"{path.stem:<22}{duration:>6.1f}{motion.tool.sample_times.size:>6}"
              f"{secs:>8.3f}{wall:>8.3f}{duration / secs:>12.1f}x{dev.max_mm:>9.4f}"
              f"{dev.max_deg:>9.4f} | {peer.tool.sample_times.size:>12}{peer_secs:>8.3f}"
              f"{duration / peer_secs:>12.1f}x{peer_dev.max_mm:>9.4f}"
              f"  {peer_secs / secs:>5.2f}x faster")
    print(f"worst: {worst:.1f}x real time on CPU time (target >= 20x): "
          f"{'met' if worst >= 20 else 'NOT met'}; {worst_wall:.1f}x on wall time")
    for line in failed:
        print(f"refused: {line}")
    return 0 if worst >= 20 and not failed else 1


if __name__ == "__main__":
    sys.exit(main())
