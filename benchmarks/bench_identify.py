"""`trajgen identify` on every shipped robot: the identified stiffness against the MJCF's
own (kp x gear^2 of each joint's position actuators, read from the compiled model), and
the run time, against a peer measured in the same run: the same test motions streamed
by the bare Streamer (no analysis), so the ratio is what the measurement costs beyond the
motions themselves.

    python benchmarks/bench_identify.py              # the simulated arms (lockstep)
    python benchmarks/bench_identify.py --bus        # + the WidowX through the emulated
                                                     #   chain, --physics mujoco and
                                                     #   first-order (about 3 minutes)
    python benchmarks/bench_identify.py --repeat 3   # medians of 3 runs
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import mujoco
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from trajgen.backends.mujoco.backend import MujocoBackend  # noqa: E402
from trajgen.check import check_trajectory  # noqa: E402
from trajgen.identify import ArmModel, Envelope, identify, trials  # noqa: E402
from trajgen.robot import load_robot  # noqa: E402
from trajgen.stream import Streamer  # noqa: E402

ROBOTS = ["wx250s", "vx300s", "koch_v1_1", "open_manipulator_x", "aloha_vx300s"]


def mjcf_stiffness(mjcf: Path, joint: str) -> float:
    """sum of gainprm[0] x gear^2 over the position actuators on ``joint``."""
    m = mujoco.MjModel.from_xml_path(str(mjcf))
    jid = m.joint(joint).id
    return float(sum(m.actuator_gainprm[a, 0] * m.actuator_gear[a, 0] ** 2
                     for a in range(m.nu) if m.actuator_trnid[a, 0] == jid
                     and m.actuator_biastype[a] == mujoco.mjtBias.mjBIAS_AFFINE
                     and m.actuator_biasprm[a, 1] != 0))


def bare_stream(robot) -> float:
    """s to stream identify's test motions with the Streamer alone (the peer)."""
    pose = ArmModel(robot).initial_pose()
    start = time.perf_counter()
    with MujocoBackend(robot, rate_hz=robot.rate_hz, clock="lockstep") as arm:
        feeds = getattr(arm, "feedforward", None) is not None
        for j in range(robot.n_joints):
            for t in trials(robot, pose, j, Envelope(), feedforward=feeds):
                report = check_trajectory(t.trajectory, robot.lower, robot.upper,
                                          robot.max_velocity, robot.max_acceleration)
                streamer = Streamer(arm, robot, start_tolerance=0.02)
                if not t.feedforward and getattr(streamer, "feedforward", None):
                    streamer.feedforward = None
                streamer.run(t.trajectory, report)
    return time.perf_counter() - start


def on_mujoco(name: str, repeat: int) -> list[float]:
    robot = load_robot(ROOT / f"configs/robots/{name}.toml")
    times, peers = [], []
    for _ in range(repeat):
        peers.append(bare_stream(robot))
        t0 = time.perf_counter()
        with MujocoBackend(robot, rate_hz=robot.rate_hz, clock="lockstep") as arm:
            result = identify(arm, robot)
        times.append(time.perf_counter() - t0)
    ratios = []
    print(f"\n{name}: {len(result.runs)} test motions, {result.motion_s:.0f} s of motion; "
          f"identify {statistics.median(times):.2f} s (median of {repeat}), the same "
          f"motions streamed alone {statistics.median(peers):.2f} s: ratio "
          f"{statistics.median(times) / statistics.median(peers):.2f}; feed-forward "
          f"{'on' if result.feedforward else 'off'}")
    print(f"  {'joint':<20} {'identified':>10} {'MJCF':>8} {'ratio':>7}  method")
    for r, mj in zip(result.joints, robot.mjcf_joint_names):
        truth = mjcf_stiffness(robot.mjcf, mj)
        ratio = r.stiffness / truth if r.stiffness else float("nan")
        ratios.append(ratio)
        print(f"  {r.name:<20} {r.stiffness or float('nan'):>10.3f} {truth:>8.3f} "
              f"{ratio:>7.4f}  {r.method}")
    return ratios


def on_bus(physics: str) -> None:
    from trajgen.backends.dynamixel import DynamixelBackend
    from trajgen.commands.emulate import chain_for_robot

    robot = load_robot(ROOT / "configs/robots/wx250s.toml")
    chain = chain_for_robot(robot, physics=physics, clock="lockstep",
                            lockstep_dt=1 / robot.rate_hz, return_delay=0)
    chain.start()
    t0 = time.perf_counter()
    try:
        arm = DynamixelBackend(robot, rate_hz=robot.rate_hz, clock="lockstep",
                               port=chain.port_path, watchdog_ms=1000)
        with arm:
            result = identify(arm, robot)
    finally:
        chain.stop()
    elapsed = time.perf_counter() - t0
    print(f"\nwx250s through the emulated chain, --physics {physics}: {elapsed:.1f} s for "
          f"{result.motion_s:.0f} s of motion (ratio {elapsed / result.motion_s:.2f})")
    for r, mj in zip(result.joints, robot.mjcf_joint_names):
        truth = mjcf_stiffness(robot.mjcf, mj)
        shown = f"{r.stiffness:.3f} ({r.stiffness / truth:.4f})" if r.stiffness else "none"
        print(f"  {r.name:<14} {shown:>18}  MJCF {truth:.3f}  {r.method or ''}  {r.note}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bus", action="store_true", help="also through the emulated chain")
    parser.add_argument("--repeat", type=int, default=1)
    args = parser.parse_args()
    ratios = []
    for name in ROBOTS:
        ratios += on_mujoco(name, max(1, args.repeat))
    worst = max(abs(r - 1) for r in ratios if np.isfinite(r))
    print(f"\nevery shipped joint: worst |identified / MJCF - 1| = {worst:.2%} "
          f"({sum(np.isfinite(ratios))} of {len(ratios)} identified)")
    if args.bus:
        on_bus("mujoco")
        on_bus("first-order")


if __name__ == "__main__":
    main()
