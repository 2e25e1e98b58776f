"""`trajgen plot MOTION -o FILE.png`: position, velocity and acceleration per joint.

The curve drawn is the one the gate (:mod:`trajgen.gate`) passes, retimed and repaired
as asked, with its exact report: violations are marked, nothing is refused.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from trajgen.commands.arguments import (add_motion_arguments, add_policy_arguments,
                                        motion_from_args, policy_from_args)
from trajgen.commands.outputs import check_outputs
from trajgen.errors import InputError
from trajgen.gate import Gated, pass_gate

NAME = "plot"
HELP = "draw position, velocity and acceleration per joint, with limits and overshoot"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_motion_arguments(parser)
    parser.add_argument("-o", "--output", type=Path, required=True, metavar="FILE.png",
                        help="image to write (.png, .svg, .pdf, ...: what matplotlib writes)")
    add_policy_arguments(parser, overshoot=False)


def run(args: argparse.Namespace) -> int:
    from trajgen.plotting import check_plot_path, plot_trajectory

    check_plot_path(args.output, "--output")
    check_outputs({"--output": args.output})
    gated = pass_gate(motion_from_args(args), policy_from_args(args))
    motion, robot = gated.motion, gated.motion.robot
    changed = [w for w, on in (("retimed", gated.retiming is not None),
                               ("repaired", bool(gated.changes))) if on]
    try:
        out = plot_trajectory(gated.trajectory, args.output, report=gated.report,
                              lower=robot.lower, upper=robot.upper,
                              max_velocity=robot.max_velocity,
                              max_acceleration=robot.max_acceleration,
                              max_jerk=robot.max_jerk,
                              timing_speed=motion.speed,
                              keyframes=_keyframes(gated),
                              title=motion.describe() + (f" ({', '.join(changed)})"
                                                         if changed else ""))
    except OSError as exc:
        raise InputError(f"cannot write the plot ({exc.strerror or exc})",
                         file=args.output, key="--output",
                         expected="a writable path") from None
    print(f"wrote {out}")
    return 0


def _keyframes(gated: Gated) -> tuple:
    """(times, positions) of the keyframes on the plotted curve (retiming moves them)."""
    motion = gated.retimed if gated.retimed is not None else gated.motion
    return motion.times, motion.positions
