"""`trajgen export MOTION --to ros2 OUT.yaml|OUT_BAG_DIR`: a motion as a ROS 2
JointTrajectory.

The motion passes the gate as ``trajgen run`` would pass it (``--retime``, ``--repair``,
``--allow-overshoot``; refused: exit 1, nothing written).  The message has a point at
every knot with positions and velocities (and accelerations for a quintic), so
joint_trajectory_controller's spline through them is trajgen's curve
(:mod:`trajgen.bridges.ros2`); a curve whose velocity jumps at a knot is refused (exit
2), as the motion writer refuses it.  ``OUT.yaml`` is what ``ros2 topic echo`` prints
(``ros2 topic pub --once TOPIC trajectory_msgs/msg/JointTrajectory "$(cat OUT.yaml)"``
without its last ``---``); any other path is a new bag folder (MCAP), which must not
exist yet, with the message on ``/trajgen/trajectory``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from trajgen.bridges import ros2
from trajgen.commands.arguments import (add_motion_arguments, add_policy_arguments,
                                        motion_from_args, policy_from_args)
from trajgen.commands.inputs import command_inputs
from trajgen.commands.outputs import check_outputs
from trajgen.errors import InputError
from trajgen.gate import pass_gate

FORMATS = ("ros2",)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_motion_arguments(parser)
    parser.add_argument("--to", required=True, choices=FORMATS, help="the format: ros2")
    parser.add_argument("output", type=Path, metavar="OUT.yaml|OUT_BAG_DIR",
                        help="echo YAML (.yaml, .yml), or a bag folder to create")
    add_policy_arguments(parser, overshoot=True)
    parser.add_argument("--json", action="store_true", help="print the result as JSON")


def run(args: argparse.Namespace) -> int:
    out = args.output
    yaml = out.suffix.lower() in ros2.YAML_SUFFIXES
    if not yaml:
        ros2.check_bag_folder(out, "OUT_BAG_DIR")
    policy = policy_from_args(args)
    motion = motion_from_args(args)
    inputs = command_inputs(motion=motion)
    if yaml:
        check_outputs({"OUT.yaml": out}, inputs=inputs)
    else:
        check_outputs({f"OUT_BAG_DIR ({p.name})": p for p in ros2.bag_files(out)},
                      inputs=inputs)
        out.rmdir()                      # probed (empty): rosbags makes the folder itself
    gated = pass_gate(motion, policy)
    if gated.refusal is not None:
        if args.json:
            print(json.dumps({"ok": False, "written": None, "refusal": gated.refusal,
                              "violations": gated.report.to_dict()["violations"]}))
        else:
            print(gated.report.table())
        print(f"trajgen: {args.motion}: refusing to export: {gated.refusal}",
              file=sys.stderr)
        return 1
    msg = ros2.message_from_trajectory(gated.trajectory, file=args.motion)
    try:
        if yaml:
            ros2.write_yaml(out, msg)
        else:
            ros2.write_trajectory_bag(out, msg)
    except OSError as exc:
        raise InputError(f"cannot write ({exc.strerror or exc})", file=out) from None
    shape = (f"{msg.times_ns.size} points x {len(msg.joint_names)} joints, "
             f"{msg.times[-1] - msg.times[0]:.3f} s, {msg.spline} spline")
    if args.json:
        print(json.dumps({"ok": True, "written": str(out), "format": "ros2",
                          "points": int(msg.times_ns.size), "joints": list(msg.joint_names),
                          "spline": msg.spline, "duration": float(msg.times[-1] - msg.times[0]),
                          "topic": None if yaml else ros2.PLAN_TOPIC}))
    else:
        where = "" if yaml else f" (topic {ros2.PLAN_TOPIC})"
        print(f"wrote {out}{where}: {shape}")
    return 0
