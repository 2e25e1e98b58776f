"""`trajgen dataset import|check DIR`: LeRobot datasets (format v3.0) as motions.

``import DIR --episode N --robot ROBOT -o MOTION.toml`` reads one episode's motor
positions (``--columns action`` by default, or ``observation.state``), turns LeRobot's
normalised values into rad (``--norm degrees|range_m100_100``, the gripper
``range_0_100``, with ``--calibration`` the arm's LeRobot calibration file), fits
keyframes within ``--fit-tolerance`` with the fitter ``teach --auto`` uses, writes the motion
file and passes it through the gate: exit 0 when it would run, 1 when the gate refuses
it (the file is written, and the refusal named), 2 bad input.

``check DIR --robot ROBOT`` checks every episode (or those ``--episode`` names): the
recorded samples' central differences at the dataset's fps against the position,
velocity, acceleration and jerk limits (a sampled check, as the output says), and with
``--fit`` the fitted curve's exact check, from rest.  Exit 0 when every episode is
within, 1 when some break a limit (each named with its times), 2 bad input; ``--json``
one object with the per-episode results.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from trajgen.bridges import lerobot
from trajgen.commands.arguments import add_fit_tolerance_argument, fit_tolerance_from_args
from trajgen.commands.inputs import command_inputs
from trajgen.commands.outputs import check_outputs
from trajgen.errors import InputError
from trajgen.gate import MAX_TOLERANCE

#: what a sampled check is, said wherever its result is
SAMPLED = ("sampled: central differences of the recorded frames at the dataset's fps, "
           "not trajgen's exact check (--fit adds that, on the fitted curve)")


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("dataset", type=Path, metavar="DIR", help="LeRobot dataset folder (v3.0)")
    p.add_argument("--robot", type=Path, required=True, help="robot config (TOML)")
    p.add_argument("--columns", default="action", choices=lerobot.COLUMNS,
                   help="which positions: the commanded action or the observed state "
                        "(default action)")
    p.add_argument("--norm", default="range_m100_100", choices=lerobot.NORMS,
                   help="LeRobot's normalisation of the arm's joints (the gripper is "
                        "range_0_100; default range_m100_100)")
    p.add_argument("--calibration", type=Path, metavar="FILE.json",
                   help="the arm's LeRobot calibration file (ranges; needed by the range "
                        "modes)")
    add_fit_tolerance_argument(p, "how far the fitted curve may pass from a frame")
    p.add_argument("--kind", default="monotone", choices=("monotone", "catmull_rom", "linear"),
                   help="the fitted curve (default monotone: it never leaves a keyframe "
                        "bracket, which noisy frames make Catmull-Rom do)")
    p.add_argument("--json", action="store_true", help="print the result as JSON")


#: rows of violations the text output shows per episode and check
SHOWN = 8


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="dataset_verb", metavar="import|check", required=True)
    imp = sub.add_parser("import", help="one episode as a motion file",
                         description="one episode as a motion file, fitted and gated")
    _common(imp)
    imp.add_argument("--episode", type=int, required=True, metavar="N",
                     help="the episode_index to import")
    imp.add_argument("-o", "--output", type=Path, required=True, metavar="MOTION.toml",
                     help="the motion file to write")
    imp.set_defaults(handler=run_import, verb_parser=imp)
    chk = sub.add_parser("check", help="every episode against the robot's limits",
                         description="every episode against the robot's limits")
    _common(chk)
    chk.add_argument("--episode", type=int, action="append", metavar="N",
                     help="check only this episode (repeatable; default: all)")
    chk.add_argument("--fit", action="store_true",
                     help="also fit each episode and check the curve exactly")
    chk.set_defaults(handler=run_check, verb_parser=chk)


def run(args: argparse.Namespace) -> int:          # the handler is the sub-verb's
    return args.handler(args)


def _setup(args):
    from trajgen.robot import load_robot

    args.tolerance, flag = fit_tolerance_from_args(args)
    if not (0.0 < args.tolerance <= MAX_TOLERANCE):
        raise InputError("out of range", key=flag, value=args.tolerance,
                         expected=f"a distance in rad in (0, {MAX_TOLERANCE:g}]")
    robot = load_robot(args.robot)
    ds = lerobot.open_dataset(args.dataset)
    calibration = (None if args.calibration is None
                   else lerobot.load_calibration(args.calibration))
    return robot, ds, calibration


def _episode(ds, index, args, robot, calibration):
    times, values = lerobot.episode_values(ds, index, args.columns)
    q = lerobot.to_radians(values, ds.names(args.columns), robot, args.norm, calibration,
                           file=ds.root / "meta" / "info.json")
    return times, q


def _fit_and_gate(robot, times, q, out: Path, tolerance: float, note: str, kind: str):
    """Fit keyframes within tolerance, write them to ``out`` and gate the file: (the
    fit, the gated motion)."""
    from trajgen.gate import pass_gate
    from trajgen.motion import load_motion
    from trajgen.teach import fit_keyframes, write_taught

    fit = fit_keyframes(times, q, kind=kind, tolerance=tolerance)
    path = write_taught(out, robot, times[fit.indices], q[fit.indices],
                        kind=kind, units="deg", note=note)
    return fit, pass_gate(load_motion(path))


def run_import(args: argparse.Namespace) -> int:
    robot, ds, calibration = _setup(args)
    inputs = command_inputs(robot=robot, files={
        **{f"{p} (of the dataset)": p for p in ds.files()},
        "the --calibration file": args.calibration})
    check_outputs({"--output": args.output}, inputs=inputs)
    if args.output.suffix.lower() != ".toml":
        raise InputError("a motion file is TOML", key="--output", value=str(args.output),
                         expected="a path ending in .toml")
    times, q = _episode(ds, args.episode, args, robot, calibration)
    note = (f"imported by trajgen dataset import from {args.dataset}, episode "
            f"{args.episode}, {args.columns} ({args.norm}), fitted within "
            f"{args.tolerance:g} rad")
    fit, gated = _fit_and_gate(robot, times, q, args.output, args.tolerance, note,
                               args.kind)
    result = {"ok": gated.refusal is None, "written": str(args.output),
              "episode": args.episode, "frames": int(times.size),
              "keyframes": int(fit.indices.size), "fit_error": float(fit.error),
              "report": gated.report.to_dict(), "refusal": gated.refusal}
    if args.json:
        print(json.dumps(result))
    else:
        print(f"wrote {args.output}: episode {args.episode}, {times.size} frames -> "
              f"{fit.indices.size} keyframes; {gated.report.summary()}")
    if gated.refusal is not None:
        print(f"trajgen: {args.output}: trajgen run would refuse it: {gated.refusal}",
              file=sys.stderr)
        return 1
    return 0


def run_check(args: argparse.Namespace) -> int:
    import tempfile

    robot, ds, calibration = _setup(args)
    chosen = sorted(ds.episodes) if not args.episode else list(dict.fromkeys(args.episode))
    results = []
    with tempfile.TemporaryDirectory(prefix="trajgen-dataset-") as tmp:
        for index in chosen:
            times, q = _episode(ds, index, args, robot, calibration)
            rows = lerobot.sampled_check(times, q, robot, ds.fps)
            entry = {"episode": index, "frames": int(times.size),
                     "duration": float(times[-1]), "sampled": {"ok": not rows,
                                                               "violations": rows},
                     "fit": None}
            ok = not rows
            if args.fit:
                # the motion file is written beside the robot config's name (a temporary
                # folder), read back and gated as `trajgen check` would
                fit, gated = _fit_and_gate(robot, times, q, Path(tmp) / f"episode_{index}.toml",
                                           args.tolerance, f"episode {index}", args.kind)
                hard = [v.to_dict() for v in gated.report.hard]
                entry["fit"] = {"ok": not hard, "keyframes": int(fit.indices.size),
                                "error": float(fit.error), "violations": hard,
                                "bracket": gated.report.count("bracket")}
                ok = ok and not hard
            entry["ok"] = ok
            results.append(entry)
    bad = [e for e in results if not e["ok"]]
    if args.json:
        print(json.dumps({"ok": not bad, "dataset": str(args.dataset), "fps": ds.fps,
                          "columns": args.columns, "checked": SAMPLED,
                          "episodes": results}))
    else:
        print(f"{args.dataset}: {len(results)} episode(s) at {ds.fps:g} fps, "
              f"{args.columns}; {SAMPLED}")
        for e in results:
            state = "within" if e["ok"] else "BREAKS A LIMIT"
            print(f"  episode {e['episode']:>4}: {e['frames']} frames, "
                  f"{e['duration']:.2f} s, {state}")
            rows = e["sampled"]["violations"]
            for v in rows[:SHOWN]:
                print(f"      sampled {v['kind']:<13}{v['joint']:<16} worst {v['value']:.4g} "
                      f"(bound {v['bound']:.4g}) at t = {v['time']:.3f} s, "
                      f"{v['samples']} sample(s)")
            if len(rows) > SHOWN:
                print(f"      ... and {len(rows) - SHOWN} more (--json lists them all)")
            if e["fit"] is not None:
                rows = e["fit"]["violations"]
                print(f"      fitted: {e['fit']['keyframes']} keyframes within "
                      f"{e['fit']['error']:.3g} rad; exact check: "
                      f"{len(rows)} hard violation(s)")
                for v in rows[:SHOWN]:
                    print(f"      exact   {v['kind']:<13}{v['joint']:<16} {v['value']:.4g} "
                          f"(bound {v['bound']:.4g}) at t = {v['time']:.3f} s")
                if len(rows) > SHOWN:
                    print(f"      ... and {len(rows) - SHOWN} more (--json lists them all)")
        print(f"{len(results) - len(bad)} within, {len(bad)} breaking a limit")
    return 1 if bad else 0
