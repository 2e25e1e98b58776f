"""`trajgen identify ROBOT`: measure each joint's servo stiffness, its lag at several
speeds and the largest velocity and acceleration it tracks within its path tolerance,
by test motions about a pose on any backend (:mod:`trajgen.identify`); print a table and,
with ``-o NEW.toml``, write the robot config with what was measured.

On anything but the simulation (a real bus, the emulator on a pty) the arm moves only
after a confirmation typed at the terminal, or ``--yes``; without a terminal and without
``--yes`` it is refused as bad input before the port opens.

Exit status: 0 every test motion ran (a level the arm cannot track within its path
tolerance is a finding: that joint's series ends there, the arm held); 1 a test motion
faulted otherwise (the backend, a move that did not arrive) or the output could not be
written; 2 bad input (nothing sent, the backend not opened); 128 + signal number on
SIGINT / SIGTERM (the motion under way stops with the stop policy, the arm holds).
With ``--json`` exactly one JSON object is printed whatever the outcome.
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
from pathlib import Path

import numpy as np

from trajgen.backends import get_backend
from trajgen.commands import emulated
from trajgen.commands.arguments import (add_backend_arguments, add_robot_arguments,
                                        backend_options, check_backend_numbers,
                                        named_by_flag, robot_from_args)
from trajgen.commands.inputs import command_inputs
from trajgen.commands.outputs import check_outputs
from trajgen.errors import BackendError, InputError, TrajgenError
from trajgen.identify import (DEFAULT_FRACTION, DEFAULT_HOLD_S, DEFAULT_LEVELS, REFUSED,
                              ArmModel, Envelope, Identification, amplitudes, check_pose,
                              identify)
from trajgen.robot import Robot, load_robot, render_robot, write_robot_text
from trajgen.torque_rule import TORQUE_SHARE
from trajgen.stream import Interrupted, StopSignals

#: Faults of a test motion that are findings (the arm did not track): its series ends
TRACKING_FAULTS = ("path tolerance", "goal tolerance", REFUSED)
#: The robot config keys -o writes
WRITTEN_KEYS = ("stiffness", "max_velocity", "max_acceleration", "path_tolerance",
                "goal_tolerance", "lower", "upper", "servo_range")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_robot_arguments(parser)
    add_backend_arguments(parser)
    emulated.add_arguments(parser)
    parser.add_argument("--pose", metavar="Q1,Q2,...",
                        help="the pose the test motions are about, rad in joint order "
                             "(default: the MJCF's initial keyframe)")
    parser.add_argument("--envelope", type=float, default=DEFAULT_FRACTION,
                        metavar="FRACTION",
                        help="the test motions span this fraction of each joint's range, "
                             f"half each side of the pose (default {DEFAULT_FRACTION:g})")
    parser.add_argument("--levels", default=",".join(f"{x:g}" for x in DEFAULT_LEVELS),
                        metavar="L1,L2,...",
                        help="fractions of each joint's max_velocity and max_acceleration "
                             "the test motions step up through (default "
                             f"{','.join(f'{x:g}' for x in DEFAULT_LEVELS)})")
    parser.add_argument("--hold", type=float, default=DEFAULT_HOLD_S, metavar="S",
                        help=f"s each static pose is held (default {DEFAULT_HOLD_S:g})")
    parser.add_argument("--joints", metavar="NAME,...",
                        help="measure only these joints (default: every one)")
    parser.add_argument("-o", "--output", type=Path, metavar="NEW.toml",
                        help="write the robot config with the measured stiffness and the "
                             "recommended limits and tolerances set")
    parser.add_argument("--yes", action="store_true",
                        help="move an arm on a bus without asking first")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    parser.add_argument("--quiet", action="store_true",
                        help="no line per test motion on stderr")


def _numbers(text: str | None, key: str, n: int | None = None) -> list[float] | None:
    if text is None:
        return None
    try:
        values = [float(x) for x in text.split(",")]
    except ValueError:
        values = []
    if not values or not all(math.isfinite(v) for v in values) or (
            n is not None and len(values) != n):
        count = f"{n} " if n is not None else ""
        raise InputError("not a list of numbers", key=key, value=text,
                         expected=f"{count}comma-separated finite numbers")
    return values


def _joints(robot: Robot, text: str | None) -> list[int] | None:
    if text is None:
        return None
    names = [x.strip() for x in text.split(",")]
    out = []
    for name in names:
        if name not in robot.joint_names:
            raise InputError("unknown joint", key="--joints", value=name,
                             expected=f"names from {list(robot.joint_names)}")
        out.append(robot.joint_names.index(name))
    return out


def _confirm(args: argparse.Namespace, robot: Robot, amplitude: np.ndarray) -> None:
    """A bus backend moves the arm only once confirmed (or ``--yes``); bad input when
    there is no terminal to ask at."""
    if args.backend == "mujoco" or args.yes or getattr(args, "emulate", False):
        return
    where = ", ".join(args.port) if args.port else (robot.bus.port or "the robot's bus")
    if not sys.stdin.isatty():
        raise InputError("identify moves every joint of a real arm and there is no "
                         "terminal to confirm it at", key="--yes",
                         expected="--yes, or run it in a terminal and answer 'yes'")
    widest = int(np.argmax(amplitude))
    print(f"trajgen identify moves {robot.name} on {where}: each joint in turn, up to "
          f"+-{amplitude[widest]:.2f} rad ({robot.joint_names[widest]}) about the pose, up "
          f"to {max(float(x) for x in args.levels.split(',')):.0%} of its limits.",
          file=sys.stderr)
    print("Keep clear of the arm. Type 'yes' to go on: ", end="", file=sys.stderr,
          flush=True)
    answer = sys.stdin.readline().strip().lower()
    if answer not in ("y", "yes"):
        raise InputError("not confirmed: nothing moved", key="--yes", value=answer or "",
                         expected="'yes' at the prompt, or --yes")


def _fmt(x, spec: str = ".3g") -> str:
    return "-" if x is None or (isinstance(x, float) and not math.isfinite(x)) \
        else format(x, spec)


def print_table(result: Identification, robot: Robot, backend_name: str) -> None:
    """The human table: per joint the stiffness (and the model's), the method, the lag
    and worst error at each level, the level tracked and the recommendations."""
    print(f"identify {robot.name} on {backend_name}: {len(result.runs)} test motions, "
          f"{result.motion_s:.1f} s of motion in {result.elapsed_s:.1f} s; envelope "
          f"{result.envelope.fraction:g} of each range, levels "
          f"{','.join(f'{x:g}' for x in result.envelope.levels)}")
    head = (f"{'joint':<18} {'stiffness':>10} {'model':>8} {'method':<8} "
            f"{'lag mrad@level (ms)':<40} {'tracked':>7} {'max_vel':>7} {'max_acc':>7} "
            f"{'path_tol':>8} {'goal_tol':>8}")
    print(head)
    for r in result.joints:
        if not r.levels and r.stiffness is None and not r.note:
            continue
        lags = " ".join(f"{_fmt(x['lag_rad'] * 1e3, '.1f')}@{x['level']:g}"
                        f"({_fmt(x['lag_ms'], '.0f')})" for x in r.levels)
        rec = r.recommended
        print(f"{r.name:<18} {_fmt(r.stiffness, '.4g') if r.stiffness else 'none':>10} "
              f"{_fmt(r.model_stiffness, '.4g'):>8} {r.method or '-':<8} {lags:<40} "
              f"{_fmt(r.tracked_level, 'g'):>7} {_fmt(rec.get('max_velocity'), 'g'):>7} "
              f"{_fmt(rec.get('max_acceleration'), 'g'):>7} "
              f"{_fmt(rec.get('path_tolerance'), 'g'):>8} "
              f"{_fmt(rec.get('goal_tolerance'), 'g'):>8}")
    for j, r in enumerate(result.joints):
        if r.note:
            print(f"  {r.name}: {r.note}")
        t = r.torque
        if t:
            lowered = (t["max_velocity"] < robot.joints[j].max_velocity
                       or t["max_acceleration"] < robot.joints[j].max_acceleration)
            print(f"  {r.name}: torque rule: needs up to {t['need']:.3g} of {t['limit']:g} N m "
                  f"({t['share']:.2f}, at most {TORQUE_SHARE:g}) at its limits: damping "
                  f"{t['damping']:.3g} + friction {t['friction']:.2g} + gravity "
                  f"{t['gravity']:.3g} + inertia {t['inertia']:.3g} + coupling "
                  f"{t['coupling']:.3g}"
                  + (f"; allows max_velocity {t['max_velocity']:g}, max_acceleration "
                     f"{t['max_acceleration']:g}" if lowered else ""))
        g = r.range
        if g:
            inset = (g["allowed_lower"] > g["lower"] or g["allowed_upper"] < g["upper"])
            print(f"  {r.name}: range rule: the largest feed-forward offset at lower / upper "
                  f"{g['margin_lower']:.4f} / {g['margin_upper']:.4f} rad, inside its "
                  f"{g['range_name']} [{g['servo_lower']:.5g}, {g['servo_upper']:.5g}]"
                  + (f"; allows lower {g['allowed_lower']:g}, upper {g['allowed_upper']:g} "
                     f"(the config's [{g['lower']:g}, {g['upper']:g}])" if inset
                     else f": the config's [{g['lower']:g}, {g['upper']:g}] keeps it"))
        top = r.levels[-1] if r.levels else None
        vmax = robot.joints[j].max_velocity
        if top is not None and top["velocity"] < 0.99 * top["level"] * vmax:
            print(f"  {r.name}: level {top['level']:g} reached {top['velocity']:.3g} of "
                  f"{top['level'] * vmax:.3g} rad/s within the envelope (a wider "
                  "--envelope tests more)")
        for x in r.levels:
            if x["fault"]:
                print(f"  {r.name} level {x['level']:g}: {x['fault']}")


def _written_keys(result: Identification) -> dict[str, dict[str, float]]:
    out = {}
    for r in result.joints:
        keys = {k: v for k, v in r.recommended.items() if k in WRITTEN_KEYS}
        if r.stiffness is not None:
            keys["stiffness"] = float(f"{r.stiffness:.4g}")
        if keys:
            out[r.name] = keys
    return out


def _report(args, robot, result: Identification | None, *, code: int, fault=None,
            written=None, signum=None) -> int:
    if args.json:
        body = {"ok": code == 0, "robot": robot.name if robot else None,
                "backend": args.backend, "exit_code": code, "fault": fault,
                "signal": None if signum is None else signal.Signals(signum).name,
                "written": None if written is None else str(written)}
        if result is not None:
            body.update(result.to_dict())
        else:
            body["stopped"] = "signal" if signum is not None else "fault"
        print(json.dumps(body, default=_json_number))
    elif result is not None:
        print_table(result, robot, args.backend)
        if written is not None:
            print(f"wrote {written}")
    if fault:
        print(f"trajgen: fault: {fault}", file=sys.stderr)
    if signum is not None:
        print(f"trajgen: interrupted by {signal.Signals(signum).name}", file=sys.stderr)
    return code


def _json_number(x):
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    raise TypeError(type(x).__name__)


def run(args: argparse.Namespace) -> int:
    with StopSignals() as stop:
        made: dict = {}
        try:
            return _run(args, stop, made)
        except Interrupted as exc:
            return _report(args, made.get("robot"), None, code=128 + exc.signum,
                           signum=exc.signum)
        finally:
            emulated.stop(made)          # --emulate: its emulator ends with identify


def _run(args: argparse.Namespace, stop: StopSignals, made: dict) -> int:
    robot_from_args(args, "identify")
    emulated.check_arguments(args)
    check_backend_numbers(args)
    try:
        cls = get_backend(args.backend)
    except TrajgenError as exc:
        raise exc.at("--backend") from None
    options = backend_options(args, cls)
    robot = load_robot(args.robot)
    made["robot"] = robot
    levels = _numbers(args.levels, "--levels")
    envelope = Envelope(fraction=args.envelope, levels=tuple(levels), hold_s=args.hold)
    pose = _numbers(args.pose, "--pose", robot.n_joints)
    joints = _joints(robot, args.joints)
    output = None
    if args.output is not None:
        if args.output.suffix != ".toml":
            raise InputError("the robot config is TOML", key="--output",
                             value=str(args.output), expected="a path ending in .toml")
        output = check_outputs({"--output": args.output},
                               inputs=command_inputs(robot=robot))["--output"]
    arm = ArmModel(robot)            # the model is read before anything opens
    if pose is not None:
        pose = check_pose(robot, np.array(pose))
    _confirm(args, robot, amplitudes(robot, envelope.fraction))
    rate = float(args.rate if args.rate is not None else robot.rate_hz)
    backend = emulated.open_backend(args, cls, robot, rate, options, made,
                                    stop_policy=args.stop_policy)
    announce = None if args.quiet or args.json else (
        lambda line: print(f"trajgen: {line}", file=sys.stderr))
    try:
        with backend:
            result = identify(backend, robot, pose=pose, envelope=envelope, joints=joints,
                              announce=announce, arm=arm,
                              path_tolerance=args.path_tolerance,
                              goal_tolerance=args.goal_tolerance, goal_time=args.goal_time)
            stop.abort = False
    except (BackendError, OSError) as exc:
        raise named_by_flag(exc, options) from None
    signum = result.signal if result.stopped == "signal" else stop.signum
    if signum is not None:
        return _report(args, robot, result, code=128 + int(signum), signum=int(signum))
    faults = [f"{robot.joint_names[r.test.joint]} {r.test.name}: {r.result.fault}"
              for r in result.runs if r.result.stopped == "fault"
              and not str(r.result.fault).startswith(TRACKING_FAULTS)]
    final = backend.final_stop
    if final is not None and not final.ok:
        faults.append(f"stop failed: {final.reason}")
    if faults:
        return _report(args, robot, result, code=1, fault="; ".join(faults))
    written = None
    if output is not None:
        note = (f"Written by trajgen identify from {robot.path.name} on {args.backend} "
                f"({backend.clock}, {rate:g} Hz): per joint the measured stiffness (N m/rad)"
                "\nand the recommended max_velocity, max_acceleration, path_tolerance, "
                "goal_tolerance,\nlower and upper (see docs/identify.md).")
        try:
            written = write_robot_text(output, render_robot(robot, output,
                                                            _written_keys(result), note=note))
            load_robot(written)          # it reads as any robot config does
        except TrajgenError as exc:
            return _report(args, robot, result, code=1, fault=f"writing {output}: {exc}")
    return _report(args, robot, result, code=0, written=written)
