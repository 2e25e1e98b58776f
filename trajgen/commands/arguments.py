"""Command-line arguments that several verbs share: the motion and its robot, the gate's
policy flags (retime, repair, allow overshoot), and a backend's flags and options (`run`
and `live`), each with one help text."""

from __future__ import annotations

import argparse
import math
import textwrap
from pathlib import Path

from trajgen.backends import Backend
from trajgen.bounds import check_rate
from trajgen.errors import BackendError, InputError, TrajgenError
from trajgen.gate import DEFAULT_TOLERANCE, MAX_TOLERANCE, Policy, check_tolerance
from trajgen.motion import Motion, load_motion
from trajgen.robot import check_goal_time
from trajgen.robot import check_tolerance as check_joint_tolerance


def add_motion_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("motion", type=Path,
                        help="motion file (TOML), or a ROS 2 JointTrajectory: a bag folder, "
                             "a .mcap or .db3 bag file, or the YAML `ros2 topic echo` "
                             "prints (with --robot)")
    parser.add_argument("--robot", type=Path, default=None,
                        help="robot config (TOML) instead of the motion file's `robot` "
                             "(required for a JointTrajectory)")
    parser.add_argument("--topic", default=None, metavar="NAME",
                        help="ROS 2 bag: the JointTrajectory topic (default: the only one)")
    parser.add_argument("--index", type=int, default=None, metavar="N",
                        help="ROS 2 bag or YAML: which message, 0 the first (default: the "
                             "only one)")
    parser.add_argument("--ignore-joints", nargs="+", default=[], metavar="JOINT",
                        help="ROS 2: joints of the message the robot lacks (a gripper), "
                             "left out instead of refused")


def add_robot_arguments(parser: argparse.ArgumentParser) -> None:
    """The robot of a verb that takes one (live, teach): positional ``ROBOT`` or
    ``--robot CONFIG``, the same robot config; :func:`robot_from_args` settles them."""
    # str, not Path: Path("") is ".", and an empty value is refused as itself
    parser.add_argument("robot", nargs="?", metavar="ROBOT",
                        help="robot config (TOML); or --robot CONFIG")
    parser.add_argument("--robot", dest="robot_config", metavar="CONFIG",
                        help="robot config (TOML), as ROBOT is (give one of the two)")


def robot_from_args(args: argparse.Namespace, verb: str) -> Path:
    """The robot config ROBOT or --robot CONFIG names (``args.robot`` set to it); bad
    input when neither is given or both name different files."""
    for key, given in (("ROBOT", args.robot), ("--robot", args.robot_config)):
        if given is not None and not given.strip():
            raise InputError("empty path", key=key, value=given,
                             expected="a robot config (TOML) path")
    positional, flag = (None if given is None else Path(given)
                        for given in (args.robot, args.robot_config))
    if positional is None and flag is None:
        raise InputError("no robot config given", key="ROBOT",
                         expected=f"trajgen {verb} ROBOT or trajgen {verb} --robot CONFIG")
    if positional is not None and flag is not None and \
            positional.resolve() != flag.resolve():
        raise InputError("two different robot configs", key="--robot", value=str(flag),
                         expected=f"ROBOT or --robot CONFIG, one robot (ROBOT is "
                                  f"{positional})")
    args.robot = positional if positional is not None else flag
    return args.robot


#: the default of --fit-tolerance (teach --auto, dataset): rad
DEFAULT_FIT_TOLERANCE = 0.01


def add_fit_tolerance_argument(parser: argparse.ArgumentParser, what: str) -> None:
    """``--fit-tolerance RAD``, the fit's largest deviation from the recording (``what``
    says of what), and its old spelling ``--tolerance`` (which check, plot and run keep
    for a keyframe bracket's slack); :func:`fit_tolerance_from_args` reads them."""
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--fit-tolerance", type=float, default=DEFAULT_FIT_TOLERANCE,
                       metavar="RAD", help=f"{what}, rad (default {DEFAULT_FIT_TOLERANCE:g})")
    group.add_argument("--tolerance", dest="old_fit_tolerance", type=float, metavar="RAD",
                       help="deprecated: --fit-tolerance")


def fit_tolerance_from_args(args: argparse.Namespace) -> tuple[float, str]:
    """(the fit tolerance in rad, the flag that gave it); the old spelling says it is
    deprecated on stderr."""
    if args.old_fit_tolerance is not None:
        deprecated("--tolerance (the fit's)", "--fit-tolerance RAD")
        return args.old_fit_tolerance, "--tolerance"
    return args.fit_tolerance, "--fit-tolerance"


def add_policy_arguments(parser: argparse.ArgumentParser, *, overshoot: bool) -> None:
    """--retime, --repair and (``overshoot``) --allow-overshoot, --tolerance, --speed."""
    parser.add_argument("--retime", action="store_true",
                        help="stretch the segments that break velocity or acceleration "
                             "limits by the least exact factor (before --repair)")
    parser.add_argument("--repair", action="store_true",
                        help="limit the tangents at the keyframes that cause bracket "
                             "overshoot")
    if overshoot:
        parser.add_argument("--allow-overshoot", action="store_true",
                            help="run a motion that leaves its keyframe brackets (inside "
                                 "every limit) instead of refusing it")
    parser.add_argument("--speed", type=float, default=None, metavar="S",
                        help="speed factor in (0, 1]: keyframes without times are timed "
                             "at it (default: the file's `speed`, else 1); timed keyframes "
                             "play exactly 1/S times slower (every time stretched)")
    parser.add_argument("--tolerance", type=float, default=DEFAULT_TOLERANCE, metavar="RAD",
                        help="how far the curve may leave a keyframe bracket "
                             f"(default {DEFAULT_TOLERANCE:g}, at most {MAX_TOLERANCE:g})")


def policy_from_args(args: argparse.Namespace) -> Policy:
    tol = check_tolerance(args.tolerance, key="--tolerance")
    return Policy(retime=args.retime, repair=args.repair,
                  allow_overshoot=getattr(args, "allow_overshoot", False), tolerance=tol)


def motion_from_args(args: argparse.Namespace) -> Motion:
    """The motion the command line names: a motion file, or a ROS 2 JointTrajectory
    (:mod:`trajgen.bridges.ros2`) read for ``--robot``; the one door every verb that
    reads a motion goes through."""
    from trajgen.bridges.ros2 import is_ros_source, load_ros_motion

    ros_flags = [f for f, on in (("--topic", args.topic is not None),
                                 ("--index", args.index is not None),
                                 ("--ignore-joints", bool(args.ignore_joints))) if on]
    if is_ros_source(args.motion):
        if args.robot is None:
            raise InputError("a JointTrajectory names no robot", file=args.motion,
                             key="--robot", expected="--robot CONFIG.toml (its joints are "
                                                     "matched by name)")
        if getattr(args, "speed", None) is not None:
            raise InputError("a speed factor only times keyframes without times",
                             key="--speed", value=args.speed,
                             expected="no --speed with a JointTrajectory (its points "
                                      "have times)")
        from trajgen.robot import load_robot

        return load_ros_motion(args.motion, load_robot(args.robot), topic=args.topic,
                               index=args.index, ignore_joints=args.ignore_joints)
    if ros_flags:
        raise InputError("only for a ROS 2 JointTrajectory (a bag or echo YAML)",
                         key=ros_flags[0], file=args.motion,
                         expected="no ROS flags with a motion file")
    speed = args.speed
    if speed is not None and not (math.isfinite(speed) and 0 < speed <= 1):
        raise InputError("speed factor out of range", key="--speed", value=speed,
                         expected="a number in (0, 1]")
    try:
        return load_motion(args.motion, robot=args.robot, speed=speed)
    except InputError as exc:
        if speed is not None and exc.key == "speed" and exc.file is None:
            raise exc.at("--speed", file=args.motion) from None     # it came from here
        raise


def add_backend_arguments(parser: argparse.ArgumentParser) -> None:
    """The backend, its rate and clock, its stop policy, the tracking tolerances and the
    backend options (--mjcf, --port, --option KEY=VALUE, ...)."""
    parser.add_argument("--backend", default=None,
                        help="backend name: mujoco (the default), dynamixel (the default "
                        "with --emulate) or an installed plug-in")
    parser.add_argument("--rate", type=float, metavar="HZ",
                        help="control rate (default: the robot config's rate_hz)")
    parser.add_argument("--clock", choices=["lockstep", "realtime"],
                        help="lockstep: one control period per write, as fast as possible; "
                             "realtime: the wall clock (default: the backend's first clock)")
    parser.add_argument("--stop-policy", choices=["hold", "torque_off"], default="hold",
                        help="what the backend does when the run ends (default: hold)")
    parser.add_argument("--path-tolerance", type=float, metavar="RAD",
                        help="every joint's path tolerance: the most |measured - commanded| "
                             "may reach during the motion (default: the robot config's)")
    parser.add_argument("--goal-tolerance", type=float, metavar="RAD",
                        help="every joint's goal tolerance: how near the end of a "
                             "move-to-start and of the motion it must settle (default: the "
                             "robot config's)")
    parser.add_argument("--goal-time", type=float, metavar="S",
                        help="how long the last setpoint is held for the arm to settle "
                             "within the goal tolerance (default: the robot config's)")
    parser.add_argument("--max-gap", type=float, default=0.1, metavar="S",
                        help="realtime: longest run of skipped ticks the stream resumes "
                        "from, in s (default 0.1; 0: none); a longer one is a fault")
    parser.add_argument("--mjcf", type=Path, help="mujoco: MJCF model instead of the robot's")
    parser.add_argument("--initial", metavar="Q1,Q2,...",
                        help="mujoco: simulated start pose in rad (default: the model's "
                             "keyframe, [model] keyframe, else 'home', else its only one, "
                             "else qpos0)")
    parser.add_argument("--video", type=Path, metavar="OUT.gif|OUT.mp4",
                        help="mujoco: offscreen video of the run (MUJOCO_GL=egl headless; "
                        ".mp4 needs pip install 'trajgen[video]')")
    parser.add_argument("--view", action="store_true", help="mujoco: interactive viewer")
    parser.add_argument("--port", action="append", metavar="PATH|NAME=PATH",
                        help="dynamixel: serial device (default: the robot's [bus] port); "
                        "for a robot on several buses NAME=PATH, once per bus (default: "
                        "[buses.NAME] port)")
    parser.add_argument("--baud", action="append", metavar="BAUD|NAME=BAUD",
                        help="dynamixel: baud rate of every bus, or NAME=BAUD of one "
                        "(repeatable; default: the robot config's)")
    add_latency_argument(parser)
    add_option_argument(parser)


def add_latency_argument(parser: argparse.ArgumentParser) -> None:
    """``--latency-timer-ms MS`` (dynamixel), the spelling of ``scan``; the backend's
    ``latency_timer_ms``."""
    parser.add_argument("--latency-timer-ms", type=float, metavar="MS",
                        help="dynamixel: USB latency timer the timeouts assume, ms (default "
                             "16, the SDK's; was --option latency_timer_ms)")


def deprecated(old: str, new: str) -> None:
    """The one line on stderr an old spelling gets while it still works (one release)."""
    import sys

    print(f"trajgen: warning: {old} is deprecated and goes in the next release; use {new}",
          file=sys.stderr, flush=True)


#: old spellings of backend options: ``--option KEY`` -> the flag to use instead
DEPRECATED_OPTIONS = {"latency_timer_ms": "--latency-timer-ms MS"}


def add_option_argument(parser: argparse.ArgumentParser) -> None:
    """``--option KEY=VALUE`` (repeatable); ``--option help`` lists the keys."""
    parser.add_argument("--option", action=_OptionAction, default=[], metavar="KEY=VALUE",
                        help="backend option, repeatable; --option help lists the keys of "
                             "the --backend named before it (of every backend without one) "
                             "and exits")


def describe_options(cls: type[Backend]) -> str:
    """What ``--option help`` prints for backend ``cls``: each key with the value it
    takes, its meaning, unit and default, from the backend's own ``options`` table."""
    from trajgen.backends.base import option_rows

    lines = [f"{cls.name} backend: --option KEY=VALUE, repeatable"]
    for key, spec in option_rows(cls.options):
        said = [spec.meaning] + ([f"unit: {spec.unit}"] if spec.unit else []) + (
            [f"default: {spec.default}"] if spec.default else [])
        lines.append(textwrap.fill("; ".join(said), width=96, initial_indent="      ",
                                   subsequent_indent="      ")
                     .replace("      ", f"  {key}={spec.value}\n      ", 1))
    return "\n".join(lines)


class _OptionAction(argparse._AppendAction):
    """--option KEY=VALUE, appended; ``help`` prints the backend's keys (the one --backend
    named before it, else every backend's) and exits 0, before anything is read or
    opened, as --help does."""

    def __call__(self, parser, namespace, values, option_string=None):
        if values.strip() != "help":
            return super().__call__(parser, namespace, values, option_string)
        from trajgen.backends import available_backends, get_backend

        named = getattr(namespace, "backend", None)
        try:
            texts = [describe_options(get_backend(name))
                     for name in ([named] if named else available_backends())]
        except TrajgenError as exc:
            parser.error(str(exc))
        print("\n\n".join(texts))
        parser.exit(0)


def add_feedforward_argument(parser: argparse.ArgumentParser) -> None:
    """``--no-feedforward`` (run, live): send the plan itself, no model feed-forward."""
    parser.add_argument("--no-feedforward", action="store_true",
                        help="send the plan itself as the setpoint: no offset by the torque "
                             "the motion needs from the model (default: the MuJoCo backend "
                             "feeds forward; the dynamixel one where every joint has a "
                             "stiffness; see docs/feedforward.md)")


def check_backend_numbers(args: argparse.Namespace) -> None:
    """Bad input in --rate, --path-tolerance, --goal-tolerance, --goal-time, --max-gap."""
    if args.rate is not None:
        check_rate(args.rate, key="--rate")
    for flag, value, check in (("--path-tolerance", args.path_tolerance, check_joint_tolerance),
                               ("--goal-tolerance", args.goal_tolerance, check_joint_tolerance),
                               ("--goal-time", args.goal_time, check_goal_time)):
        if value is not None:
            check(value, key=flag)
    if not (math.isfinite(args.max_gap) and args.max_gap >= 0):
        raise InputError("the max gap must be a finite number of s >= 0", key="--max-gap",
                         value=args.max_gap)


#: backend options that have a flag of their own taking a value (and --view, a switch):
#: option key -> flag
_FLAG_OPTIONS = {"mjcf": "--mjcf", "initial": "--initial", "video": "--video",
                 "port": "--port", "baud": "--baud", "latency_timer_ms": "--latency-timer-ms"}
_FLAGGED = {**_FLAG_OPTIONS, "view": "--view"}


class BackendOptions(dict):
    """The backend's keyword arguments from the command line; ``by_option``: the keys
    that came from ``--option KEY=VALUE`` rather than a flag of their own."""

    by_option: frozenset = frozenset()


def named_by_flag(exc: BaseException, options: dict) -> BaseException:
    """``exc``, or, when it names a backend option the command line set, the same error
    at the option as it was given (--mjcf, --view, --port, --option KEY)."""
    if isinstance(exc, TrajgenError) and exc.file is None and exc.key in options:
        flagged = exc.key in _FLAGGED and exc.key not in getattr(options, "by_option", ())
        return exc.at(_FLAGGED[exc.key] if flagged else f"--option {exc.key}")
    return exc


def backend_options(args: argparse.Namespace, cls: type[Backend]) -> BackendOptions:
    options = BackendOptions()
    for key in _FLAG_OPTIONS:
        if getattr(args, key, None) is not None:
            options[key] = getattr(args, key)
    if args.view:
        options["view"] = True
    by_option = set()
    for item in args.option:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise InputError("backend option must be KEY=VALUE", key="--option", value=item)
        key, value = key.strip(), value.strip()
        if key in DEPRECATED_OPTIONS and key in cls.options:
            if key in options:
                raise InputError("given twice, by its flag and by --option", key="--option",
                                 value=item, expected=f"only {DEPRECATED_OPTIONS[key]}")
            deprecated(f"--option {key}", DEPRECATED_OPTIONS[key])
        by_option.add(key)
        if key in ("port", "baud") and key in options:
            # one per bus, as --port and --baud are: added to theirs, not replacing them
            previous = options[key]
            options[key] = [*(previous if isinstance(previous, list) else [previous]),
                            value]
        else:
            options[key] = value
    if getattr(args, "no_feedforward", False) and "feedforward" in cls.options:
        options["feedforward"] = False      # a backend without one has none to turn off
    unknown = [k for k in options if k not in cls.options]
    if unknown:
        raise BackendError(f"backend {cls.name!r} has no option {unknown[0]!r}",
                           expected=f"one of {sorted(cls.options)}")
    if "video" in options and "video_title" in cls.options:
        motion = getattr(args, "motion", None) or getattr(args, "robot", None)
        options.setdefault("video_title", Path(motion).name)
    options.by_option = frozenset(by_option & set(DEPRECATED_OPTIONS))
    return options
