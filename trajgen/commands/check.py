"""`trajgen check MOTION`: the exact bracket and limit report; exit 0 clean, 1 not.

The motion goes through the same gate as ``trajgen run`` (:mod:`trajgen.gate`): checked
from rest, retimed and repaired when asked.  ``--write FILE.toml`` writes the motion as
checked (retimed, repaired) to a file that loads back to the same curve.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from trajgen.commands.arguments import (add_motion_arguments, add_policy_arguments,
                                        motion_from_args, policy_from_args)
from trajgen.commands.inputs import command_inputs
from trajgen.commands.outputs import check_outputs
from trajgen.errors import InputError
from trajgen.gate import Gated, check_motion, pass_gate
from trajgen.motion import load_motion, write_motion
from trajgen.repair import TangentChange



def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_motion_arguments(parser)
    add_policy_arguments(parser, overshoot=False)
    parser.add_argument("--write", type=Path, metavar="FILE.toml",
                        help="write the motion as checked (retimed, repaired) to a motion "
                             "file that loads back to the same curve")
    parser.add_argument("--json", action="store_true", help="print the report as JSON")
    parser.add_argument("--rows", type=int, default=50, metavar="N",
                        help="rows of the text table (default 50; 0: all)")


def _change_table(changes: list[TangentChange]) -> str:
    lines = [f"repaired {len(changes)} keyframe tangents (rad/s):",
             f"{'joint':<16}{'keyframe':>9}{'time s':>10}{'old':>12}{'new':>12}"]
    for c in changes:
        old = c.old_out if c.old_in == c.old_out else c.old_in
        lines.append(f"{c.joint_name or c.joint:<16}{c.keyframe:>9}{c.time:>10.4f}"
                     f"{old:>12.5g}{c.new:>12.5g}")
    broken: dict[str, set[int]] = {}
    for c in changes:
        broken.setdefault(str(c.joint_name or c.joint), set()).update(c.acceleration_breaks)
    gave_up = [f"{name} {', '.join(map(str, sorted(k)))}" for name, k in broken.items() if k]
    if gave_up:
        lines.append("acceleration no longer continuous (C2 given up) at keyframes: "
                     + "; ".join(gave_up))
    return "\n".join(lines)


def _written(gated: Gated, path: Path) -> tuple[Path, str]:
    """Write the gated motion; (path, the written file's own check summary)."""
    flags = [f for f, on in (("--retime", gated.policy.retime),
                             ("--repair", gated.policy.repair)) if on]
    note = " ".join(["written by trajgen check", *flags, "from", str(gated.motion.path)])
    out = write_motion(path, gated.motion, gated.trajectory, note=note)
    again = load_motion(out)
    report = check_motion(again, tolerance=gated.policy.tolerance)
    return out, report.summary()


def check_text(gated: Gated, rows: int, *, advice: bool = True) -> str:
    """The report `trajgen check` prints for a gated motion (``rows`` table rows, 0: all);
    advice: with the refusal's line (the flags that fix it: found by more gate passes)."""
    lines = [gated.motion.describe()]
    if gated.retiming is not None:
        lines.append("before retiming: " + gated.first_report.summary())
        lines.append(gated.retiming.table())
    if gated.policy.repair:
        if gated.retiming is None:
            lines.append("before repair: " + gated.first_report.summary())
        lines.append(_change_table(gated.changes) if gated.changes else
                     "nothing to repair: no keyframe causes bracket overshoot")
    if gated.retiming is not None or gated.policy.repair:
        lines.append("after:")
    lines.append(gated.report.table(limit=rows or None))
    if not advice:
        pass
    elif gated.refusal is not None:
        lines.append(f"trajgen run would refuse it: {gated.refusal}")
    else:
        lines += [f"note: {h}" for h in gated.hints]
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    if args.rows < 0:
        raise InputError("must be >= 0", key="--rows", value=args.rows,
                         expected="a row count, 0 for all")
    if args.write is not None and args.write.suffix.lower() != ".toml":
        raise InputError("a motion file is TOML", key="--write", value=str(args.write),
                         expected="a path ending in .toml")
    policy = policy_from_args(args)
    motion = motion_from_args(args)
    check_outputs({"--write": args.write}, inputs=command_inputs(motion=motion))
    gated = pass_gate(motion, policy)
    written = _written(gated, args.write) if args.write is not None else None
    if args.json:
        out = gated.to_dict()
        if written is not None:
            out["written"] = {"path": str(written[0]), "check": written[1]}
        print(json.dumps(out, indent=2))
    else:
        print(check_text(gated, args.rows))
        if written is not None:
            print(f"wrote {written[0]}: {written[1]}")
    return 0 if gated.report.ok else 1
