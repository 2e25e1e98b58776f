"""`trajgen plot MOTION [-o FILE.png]`: position, velocity and acceleration per joint
(default output: out/<motion>.png, beside run's out/<motion>-run.png).

The curve drawn is the one the gate (:mod:`trajgen.gate`) passes, retimed and repaired
as asked, with its exact report: violations are marked, nothing is refused.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from trajgen.commands.arguments import (add_motion_arguments, add_policy_arguments,
                                        motion_from_args, policy_from_args)
from trajgen.commands.inputs import command_inputs
from trajgen.commands.outputs import check_outputs
from trajgen.commands.work import Work
from trajgen.errors import InputError
from trajgen.gate import Gated, pass_gate



def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_motion_arguments(parser)
    parser.add_argument("-o", "--output", type=Path, metavar="FILE.png",
                        help="image to write (.png, .svg, .pdf, ...: what matplotlib writes; "
                             "default: out/<motion>.png)")
    add_policy_arguments(parser, overshoot=False)


def run(args: argparse.Namespace) -> int:
    from trajgen.plotting import check_plot_path, plot_trajectory

    if args.output is None:
        args.output = default_output(args.motion)
    check_plot_path(args.output, "--output")
    motion = motion_from_args(args)
    policy = policy_from_args(args)
    check_outputs({"--output": args.output,
                   "--output (its joints' figure)": None if motion.tool is None
                   else tool_plot_path(args.output)},
                  inputs=command_inputs(motion=motion))
    gated = pass_gate(motion, policy)
    motion, robot = gated.motion, gated.motion.robot
    changed = [w for w, on in (("retimed", gated.retiming is not None),
                               ("repaired", bool(gated.changes))) if on]
    try:
        with Work(f"writing the plot {args.output}", sys.stderr.isatty()) as work:
            work.start()
            out = plot_trajectory(gated.trajectory, args.output, report=gated.report,
                                  lower=robot.lower, upper=robot.upper,
                                  max_velocity=robot.max_velocity,
                                  max_acceleration=robot.max_acceleration,
                                  max_jerk=robot.max_jerk,
                                  timing_speed=motion.speed,
                                  keyframes=_keyframes(gated),
                                  title=motion.describe() + (f" ({', '.join(changed)})"
                                                             if changed else ""))
            if motion.tool is not None:        # the tool path in 3D; the joints beside it
                out = _tool_plot(gated, args.output, out)
    except OSError as exc:
        raise InputError(f"cannot write the plot ({exc.strerror or exc})",
                         file=args.output, key="--output",
                         expected="a writable path") from None
    print(f"wrote {out}")
    return 0


def default_output(motion: Path) -> Path:
    """Where ``plot`` writes without ``-o``: out/<motion's stem>.png (run's plot is
    out/<stem>-run.png, so the two do not overwrite each other)."""
    return Path("out") / f"{Path(motion).stem}.png"


def tool_plot_path(path: Path) -> Path:
    """Where the joints' figure of a tool-space motion goes, beside the tool figure."""
    return path.with_name(f"{path.stem}-joints{path.suffix}")


def _tool_plot(gated: Gated, output: Path, joints: Path) -> str:
    """A tool-space motion's plot: the tool figure at ``output``, the joint figure
    (already written there) moved beside it; both paths, for the message."""
    from trajgen.plot_tool import plot_tool

    moved = joints.replace(tool_plot_path(output))
    plot_tool(gated.motion.tool, output, gated.trajectory, title=gated.motion.describe())
    return f"{output} (tool path) and {moved} (joints)"


def _keyframes(gated: Gated) -> tuple:
    """(times, positions) of the keyframes on the plotted curve (retiming moves them)."""
    motion = gated.retimed if gated.retimed is not None else gated.motion
    return motion.times, motion.positions
