"""Benchmark: the tool checked where it is (issue 20 item 2), figures in one run.

1. What the shipped tool-space motions measure on MuJoCo: each run once through
   ``trajgen run --json`` from a copy whose ``tracking`` is the loosest allowed (so it
   runs to the end), its measured tool against the commanded tool per tick, the largest
   mm and deg, from the summary's ``tool`` section and, as a check, from forward
   kinematics of the log by MuJoCo directly; beside the default tracking tolerance (10
   mm, 5 deg, which the shipped files use) and issue 20's target with feed-forward (2
   mm, 1 deg).
2. The cost of the check per tick: :meth:`ToolTracking.check` (one FK and the compare)
   against its peer in the same loop, the MuJoCo backend's lockstep ``write`` (one
   tick's physics), medians over ``--ticks`` ticks, and as a fraction of the period at
   200 Hz and 1 kHz.

    python benchmarks/bench_tool_tracking.py [--ticks N]
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from trajgen.backends.mujoco import MujocoBackend  # noqa: E402
from trajgen.gate import pass_gate  # noqa: E402
from trajgen.log import MOTION, TickLog  # noqa: E402
from trajgen.motion import load_motion  # noqa: E402
from trajgen.tool import MAX_TRACKING_DEG, MAX_TRACKING_MM, rotation_angle_deg  # noqa: E402
from trajgen.tool_tracking import ToolTracking  # noqa: E402

SHIPPED = ["vx300s_tool_line", "vx300s_tool_circle", "wx250s_tool_arc", "wx250s_tool_pick"]
TARGET_MM, TARGET_DEG = 2.0, 1.0


def shipped_figures(folder: Path) -> None:
    print("measured tool vs commanded tool, MuJoCo backend, max over the motion's ticks")
    print(f"{'motion':22s} {'exit':>4s} {'mm':>8s} {'deg':>7s} {'FK mm':>8s} {'FK deg':>7s} "
          f"{'worst t':>8s}  default 10 mm / 5 deg   target {TARGET_MM:g} mm / {TARGET_DEG:g} deg")
    for name in SHIPPED:
        src = ROOT / "configs" / "motions" / f"{name}.toml"
        text = src.read_text().replace('robot = "../robots/',
                                       f'robot = "{ROOT / "configs" / "robots"}/')
        text = re.sub(r"^tracking = .*\n", "", text, flags=re.M)
        text = text.replace("tolerance = {", f"tracking = {{ position_mm = {MAX_TRACKING_MM}, "
                            f"orientation_deg = {MAX_TRACKING_DEG} }}\ntolerance = {{", 1)
        copy = folder / f"{name}.toml"
        copy.write_text(text)
        log = folder / f"{name}.npz"
        proc = subprocess.run([sys.executable, "-m", "trajgen", "run", str(copy), "--json",
                               "--quiet", "--no-plot", "--log", str(log)],
                              capture_output=True, text=True)
        tool = json.loads(proc.stdout)["tool"]
        motion = load_motion(copy)
        rows = TickLog.load(log)
        moving = rows["phase"] == MOTION
        kin = motion.tool.kinematics
        cxyz, cq = kin.forward(rows["commanded"][moving])
        mxyz, mq = kin.forward(rows["measured"][moving])
        mm = np.linalg.norm(mxyz - cxyz, axis=1).max() * 1e3
        deg = rotation_angle_deg(mq, cq).max()
        m = tool["measured"]
        default = "within" if m["position_mm"] <= 10 and m["orientation_deg"] <= 5 else "BEYOND"
        target = ("within" if m["position_mm"] <= TARGET_MM and m["orientation_deg"] <= TARGET_DEG
                  else "beyond")
        print(f"{name:22s} {proc.returncode:4d} {m['position_mm']:8.2f} "
              f"{m['orientation_deg']:7.2f} {mm:8.2f} {deg:7.2f} {tool['worst']['time']:8.3f}"
              f"  {default:22s} {target}")


def check_cost(ticks: int) -> None:
    motion = load_motion(ROOT / "configs" / "motions" / "wx250s_tool_arc.toml")
    gated = pass_gate(motion)
    robot = motion.robot
    traj = gated.trajectory
    t = traj.t0 + np.arange(ticks) / robot.rate_hz % traj.duration
    q = traj(t)
    tracking = ToolTracking(motion.tool, traj, robot.rate_hz)
    tracking.prepare(q)
    noisy = q + 1e-3
    check_s = np.empty(ticks)
    for i in range(ticks):
        a = time.perf_counter()
        tracking.check(i, noisy[i])
        check_s[i] = time.perf_counter() - a
    arm = MujocoBackend(robot, rate_hz=robot.rate_hz, clock="lockstep")
    write_s = np.empty(ticks)
    with arm:
        for i in range(ticks):
            a = time.perf_counter()
            arm.write(q[i])
            write_s[i] = time.perf_counter() - a
    c, w = float(np.median(check_s)) * 1e6, float(np.median(write_s)) * 1e6
    print(f"\nper tick, median of {ticks}: ToolTracking.check {c:.1f} us, MuJoCo lockstep "
          f"write (peer) {w:.1f} us: ratio {c / w:.2f}; the check is {c / 5000:.2%} of a "
          f"200 Hz period, {c / 1000:.2%} of a 1 kHz one")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ticks", type=int, default=2000)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        shipped_figures(Path(tmp))
    check_cost(args.ticks)


if __name__ == "__main__":
    main()
