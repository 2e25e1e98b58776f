"""Robot configs (TOML) into a typed :class:`Robot`: joints in order, their limits, their
servos and the bus.  Knows nothing of motion files; the streamer and the backends take a
:class:`Robot`.

A robot config lists the joints in order::

    name = "wx250s"
    rate_hz = 200                      # default streaming rate, Hz
    [bus]                              # Dynamixel bus (optional)
    port = "/dev/ttyDXL"
    baud = 1000000
    [model]
    mjcf = "../../sim/models/wx250s.xml"   # relative to this file (optional)
    [[joints]]
    name = "waist"
    lower = -3.14                      # rad (m for a prismatic joint)
    upper = 3.14
    max_velocity = 3.14                # rad/s
    max_acceleration = 8.0             # rad/s^2
    servo = { id = 1, model = "XM430-W350", offset = 2048, direction = 1 }
    path_tolerance = 0.3               # rad: |measured - commanded| allowed while moving
    goal_tolerance = 0.1               # rad: |measured - goal| to arrive within
    max_jerk = 80.0                    # rad/s^3 (optional): checked on every segment;
                                       # at most MAX_JERK_PER_S x max_acceleration
    max_acceleration_jump = 2.0        # rad/s^2 (optional): the jump allowed at a knot

and, at the top level, ``goal_time = 1.0`` (s to settle within goal_tolerance).

Feed-forward (:mod:`trajgen.feedforward`): ``feedforward = true`` (the default) at the top
level lets a backend offset its setpoints by the torque the planned motion needs, from
the MJCF; a joint's ``stiffness`` (N m/rad, > 0: what ``trajgen identify`` measures) is
what a servo chain needs for it (the Dynamixel backend feeds forward only when every
joint has one).

A user's own MJCF is used unchanged: ``[model]`` may give ``joint_prefix`` (the MJCF
joint of robot joint ``j`` is ``joint_prefix + j``), ``keyframe`` (the initial state, a
keyframe name or index; by default the one named "home", else the only one, else
qpos0) and ``tool_site`` (default "tool_tip"); a joint's ``mjcf_joint`` names its MJCF
joint outright.

A servo may run in another operating mode: ``mode = "position"`` (the default),
``"extended_position"`` (multi-turn) or ``"current_position"`` (current-based position,
with ``goal_current`` in mA, as grippers and compliant joints use).  In Position mode its
``range = [min, max]`` (rad, holding the joint's [lower, upper]; default the joint's own)
is the Min/Max Position Limit the Dynamixel backend sets: the goals it takes, plan +
feed-forward offset (see :mod:`trajgen.range_rule`).

A robot on several buses (one adapter per arm) names them instead of one ``[bus]``::

    [buses.left]
    port = "/dev/ttyUSB0"
    baud = 1000000
    [buses.right]
    port = "/dev/ttyUSB1"

and each joint with a servo says which: ``bus = "left"``.  Servo ids are unique per bus.

The tolerances are ros2_control joint_trajectory_controller's path, goal and goal-time
tolerances: the streamer faults when a joint trails its setpoint by more than its path
tolerance during the motion, or has not settled within its goal tolerance ``goal_time``
s after the last setpoint of a move-to-start or of the motion.

Every problem raises :class:`~trajgen.errors.ConfigError` naming the file, the key and
what was valid.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from trajgen.bounds import check_rate, finite_number
from trajgen.errors import BackendError, ConfigError, InputError
from trajgen.tomlfile import Table, read_toml, resolve_path, write_text

#: Ticks a servo position can take: Extended Position mode's goal range, +-1,048,575
#: (trajgen.backends.dynamixel.tables.EXTENDED_LIMIT; not imported, as the backend
#: package imports this module).  A servo's offset and its joint's whole range must map
#: inside it.
SERVO_TICK_LIMIT = 1_048_575
#: The magnitudes a joint limit may have: position (rad or m), velocity (rad/s or m/s),
#: acceleration (rad/s^2 or m/s^2).  Far wider than any arm; beyond them the planner's
#: squares and quotients leave the floats (a velocity limit of 1e300 overflows them).
LIMIT_RANGES = {"position": (0.0, 1e5), "max_velocity": (1e-6, 1e6),
                "max_acceleration": (1e-6, 1e9), "max_jerk": (1e-6, 1e12),
                "max_acceleration_jump": (0.0, 1e9)}
#: Baud rates a bus may have: the slowest and fastest X-series bauds (9600 bps, 4.5 Mbps)
BAUD_RANGE = (9_600, 4_500_000)
#: The path and goal tolerances a joint may have (rad or m): above 0, at most 10
TOLERANCE_RANGE = (0.0, 10.0)
#: The goal times a robot may have (s)
GOAL_TIME_RANGE = (0.0, 60.0)
#: Defaults when a config does not give them: loose enough for the WidowX 250 on MuJoCo
#: and on the emulated chain with its gravity sag (the largest tracking error of the
#: shipped examples is 0.10 rad, at the shoulder; its sag at rest is about 0.05 rad).
DEFAULT_PATH_TOLERANCE = 0.5
DEFAULT_GOAL_TOLERANCE = 0.15
DEFAULT_GOAL_TIME = 1.0
#: Servo operating modes a joint may use (the Dynamixel backend writes Operating Mode)
SERVO_MODES = ("position", "extended_position", "current_position")
#: Goal currents a current-based position servo may have (mA); a model's own Current
#: Limit is the Dynamixel backend's to check.
GOAL_CURRENT_RANGE = (0.0, 10_000.0)
#: 1/s: the jerk limit (rad/s^3) trajgen's own S-curves give a joint without ``max_jerk``,
#: per rad/s^2 of its ``max_acceleration``, on a robot that bounds jerk or acceleration
#: jumps on some joint (its acceleration then ramps from zero to the limit in 0.1 s).
DEFAULT_JERK_PER_S = 10.0
#: 1/s: the most ``max_jerk`` (rad/s^3) a joint may give per rad/s^2 of its
#: ``max_acceleration``: its acceleration then ramps to the limit in no less than 1 ms.
#: Past it the S-curves' pulses shrink until float64 cannot keep a long plan continuous
#: (a jerk of 3000 x the acceleration is refused at some plan of a few minutes); 1 ms is
#: one tick of a 1 kHz servo loop, and a shorter ramp is a step to the servo anyway.
MAX_JERK_PER_S = 1000.0
#: The name of the one bus of a config with ``[bus]`` (or no bus table at all)
DEFAULT_BUS = "bus"
#: What a bus name may contain: it appears in ``--port NAME=PATH`` and ``NAME PATH`` lines
BUS_NAME_PATTERN = r"[A-Za-z0-9_][A-Za-z0-9_.-]{0,63}"
#: The default tool site of an MJCF (the end effector's reference point)
DEFAULT_TOOL_SITE = "tool_tip"
#: Ticks per radian of an X-series servo (4096 per revolution).
_TICKS_PER_RAD = 4096 / (2 * np.pi)


@dataclass(frozen=True)
class Servo:
    """A Dynamixel servo driving one joint.  offset: Present Position (ticks, 4096 per
    revolution) at joint angle 0; direction: +1 when a positive angle means more ticks."""

    id: int
    model: str
    offset: int = 2048
    direction: int = 1
    mode: str = "position"              #: one of SERVO_MODES
    goal_current: float | None = None   #: mA, for mode "current_position" only
    #: rad: (min, max) of the goals the servo takes in Position mode, its Min/Max Position
    #: Limit (None: the joint's [lower, upper]); it holds the joint's range
    range: tuple[float, float] | None = None


@dataclass(frozen=True)
class Joint:
    """One joint: limits in rad, rad/s, rad/s^2 (m, m/s, m/s^2 for a prismatic joint)."""

    name: str
    lower: float
    upper: float
    max_velocity: float
    max_acceleration: float
    servo: Servo | None = None
    path_tolerance: float = DEFAULT_PATH_TOLERANCE    # rad: |measured - commanded| moving
    goal_tolerance: float = DEFAULT_GOAL_TOLERANCE    # rad: |measured - goal| to arrive
    mjcf_joint: str | None = None   #: its MJCF joint when not joint_prefix + name
    bus: str | None = None          #: the bus of its servo (None: the robot's only bus)
    max_jerk: float | None = None   #: rad/s^3; None: jerk not limited
    #: rad/s^2: the largest jump of acceleration allowed at a knot where the velocity is
    #: continuous (and at a start or stop from rest); None: not checked
    max_acceleration_jump: float | None = None
    #: N m/rad: the servo's position-loop stiffness (None: not measured)
    stiffness: float | None = None

    @property
    def servo_span(self) -> tuple[float, float]:
        """(min, max) rad: the goals its servo takes in Position mode, its Min/Max
        Position Limit (the servo's ``range``, else the joint's [lower, upper])."""
        span = None if self.servo is None else self.servo.range
        return (self.lower, self.upper) if span is None else span


@dataclass(frozen=True)
class Bus:
    """A serial bus of a robot's servos: device path and baud rate, when the config
    names them (the command line may give them instead), and its name (``[buses.NAME]``,
    or DEFAULT_BUS for the one ``[bus]``)."""

    port: str | None = None
    baud: int | None = None
    name: str = DEFAULT_BUS


@dataclass(frozen=True)
class Robot:
    """A robot config.  Array properties are (J,) in joint order.

    ``bus`` is the one bus of a single-bus robot; ``buses`` every bus, in config order
    (empty when built without: then ``(bus,)``).  A robot on several buses has an empty
    ``bus`` (no port, no baud) and each servo joint's ``bus`` names one of ``buses``.
    """

    name: str
    joints: tuple[Joint, ...]
    rate_hz: float = 100.0
    bus: Bus = field(default_factory=Bus)
    mjcf: Path | None = None
    path: Path | None = None
    description: str = ""
    goal_time: float = DEFAULT_GOAL_TIME    # s to settle within goal_tolerance
    buses: tuple[Bus, ...] = ()
    joint_prefix: str = ""                  # MJCF joint = joint_prefix + robot joint name
    keyframe: str | int | None = None       # MJCF keyframe of the initial state
    tool_site: str = DEFAULT_TOOL_SITE      # MJCF site of the tool
    feedforward: bool = True                # backends feed forward the model's torque

    def __post_init__(self):
        # a single-bus robot's one bus is ``bus`` (also after dataclasses.replace(robot,
        # bus=...), which copies the old ``buses``)
        if not self.buses or (len(self.buses) == 1 and self.buses[0].name == self.bus.name):
            object.__setattr__(self, "buses", (self.bus,))

    @property
    def mjcf_joint_names(self) -> tuple[str, ...]:
        """The MJCF joint of each robot joint: its ``mjcf_joint``, else joint_prefix +
        its name."""
        return tuple(j.mjcf_joint if j.mjcf_joint is not None else self.joint_prefix + j.name
                     for j in self.joints)

    @property
    def bus_names(self) -> tuple[str, ...]:
        return tuple(b.name for b in self.buses)

    def bus_named(self, name: str) -> Bus:
        """The bus called ``name``; InputError listing the buses when there is none."""
        for b in self.buses:
            if b.name == name:
                return b
        raise InputError("unknown bus", key="bus", value=name,
                         expected=f"one of {list(self.bus_names)}")

    def joints_on_bus(self, name: str) -> tuple[int, ...]:
        """Indices (in joint order) of the joints whose servos are on bus ``name``."""
        self.bus_named(name)
        single = len(self.buses) == 1
        return tuple(i for i, j in enumerate(self.joints) if j.servo is not None
                     and (j.bus == name or (j.bus is None and single)))

    @property
    def n_joints(self) -> int:
        return len(self.joints)

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)

    @property
    def lower(self) -> np.ndarray:
        return np.array([j.lower for j in self.joints])

    @property
    def upper(self) -> np.ndarray:
        return np.array([j.upper for j in self.joints])

    @property
    def max_velocity(self) -> np.ndarray:
        return np.array([j.max_velocity for j in self.joints])

    @property
    def max_acceleration(self) -> np.ndarray:
        return np.array([j.max_acceleration for j in self.joints])

    @property
    def max_jerk(self) -> np.ndarray | None:
        """(J,) rad/s^3, inf for a joint without a jerk limit; None when no joint has one."""
        return _optional_limits([j.max_jerk for j in self.joints])

    @property
    def planning_jerk(self) -> np.ndarray | None:
        """(J,) rad/s^3 for the motion trajgen plans itself (untimed Hermite waypoints, the
        move-to-start, live changes): each joint's max_jerk, else DEFAULT_JERK_PER_S x its
        max_acceleration, when any joint gives max_jerk or max_acceleration_jump: then
        those plans are S-curves, continuous in acceleration.  None otherwise: they are
        acceleration-limited, as without these keys."""
        jerk, jump = self.max_jerk, self.max_acceleration_jump
        if jerk is None and jump is None:
            return None
        default = DEFAULT_JERK_PER_S * self.max_acceleration
        return default if jerk is None else np.where(np.isfinite(jerk), jerk, default)

    @property
    def max_acceleration_jump(self) -> np.ndarray | None:
        """(J,) rad/s^2, inf for a joint without the bound; None when no joint has one."""
        return _optional_limits([j.max_acceleration_jump for j in self.joints])

    @property
    def stiffness(self) -> np.ndarray:
        """(J,) N m/rad: each joint's servo stiffness, NaN where the config gives none."""
        return np.array([np.nan if j.stiffness is None else j.stiffness for j in self.joints])

    @property
    def path_tolerance(self) -> np.ndarray:
        """(J,) rad: the most a joint may trail its setpoint during a motion."""
        return np.array([j.path_tolerance for j in self.joints])

    @property
    def goal_tolerance(self) -> np.ndarray:
        """(J,) rad: how near its goal a joint must settle within ``goal_time``."""
        return np.array([j.goal_tolerance for j in self.joints])

    def joint_index(self, name: str, *, file: Any = None, key: str | None = None,
                    value: Any = None) -> int:
        """Index of joint ``name``; an unknown one is a ConfigError at ``key`` (whose
        ``value`` is what the file gave for it, the name itself by default)."""
        for i, j in enumerate(self.joints):
            if j.name == name:
                return i
        raise ConfigError(f"unknown joint {name!r}", file=file, key=key,
                          value=name if value is None else value,
                          expected=f"one of {list(self.joint_names)}")

    @classmethod
    def from_limits(cls, joint_names, lower, upper, max_velocity, max_acceleration, *,
                    name: str = "robot", rate_hz: float = 100.0) -> Robot:
        """A robot without servos or model, from (J,) limits (scalars broadcast); each
        limit within LIMIT_RANGES, lower < upper, rate_hz within bounds.RATE_RANGE_HZ,
        else InputError naming the argument."""
        if isinstance(joint_names, str) or not all(isinstance(n, str) for n in joint_names):
            raise InputError("joint names must be strings", key="joint_names",
                             value=joint_names, expected="a sequence of names")
        names = tuple(joint_names)
        arrays = []
        for key, kind, a in (("lower", "position", lower), ("upper", "position", upper),
                             ("max_velocity", "max_velocity", max_velocity),
                             ("max_acceleration", "max_acceleration", max_acceleration)):
            try:
                arr = np.broadcast_to(np.asarray(a, dtype=float), (len(names),))
            except (TypeError, ValueError):
                raise InputError("not a number or one per joint", key=key, value=a,
                                 expected=f"a number or {len(names)} numbers") from None
            if not np.isfinite(arr).all() or isinstance(a, str) or np.asarray(a).dtype.kind \
                    not in "biuf":
                raise InputError("not finite real numbers", key=key, value=a,
                                 expected=f"a number or {len(names)} finite numbers")
            arrays.append([check_limit(float(x), kind, key=key) for x in arr])
        for i, n in enumerate(names):
            if not arrays[0][i] < arrays[1][i]:
                raise InputError(f"lower must be below upper (joint {n!r})", key="lower",
                                 value=arrays[0][i], expected=f"< {arrays[1][i]}")
        joints = tuple(Joint(n, *(a[i] for a in arrays)) for i, n in enumerate(names))
        return cls(name, joints, check_rate(rate_hz, key="rate_hz"))


def _optional_limits(values: list) -> np.ndarray | None:
    if all(v is None for v in values):
        return None
    return np.array([np.inf if v is None else v for v in values], dtype=float)


_ROBOT_KEYS = {"name", "description", "rate_hz", "bus", "buses", "model", "joints",
               "goal_time", "feedforward"}
_BUS_KEYS = {"port", "baud"}
_MODEL_KEYS = {"mjcf", "joint_prefix", "keyframe", "tool_site"}
_JOINT_KEYS = {"name", "lower", "upper", "max_velocity", "max_acceleration", "servo",
               "path_tolerance", "goal_tolerance", "mjcf_joint", "bus", "max_jerk",
               "max_acceleration_jump", "stiffness"}
_SERVO_KEYS = {"id", "model", "offset", "direction", "mode", "goal_current", "range"}


def check_limit(value: Any, kind: str, *, file: Any = None, key: str | None = None
                ) -> float:
    """``value`` as a float within LIMIT_RANGES[kind] (in magnitude for "position"),
    else a ConfigError at ``key``."""
    low, high = LIMIT_RANGES[kind]
    number = float(value)
    ok = abs(number) <= high if kind == "position" else low <= number <= high
    error = ConfigError if file is not None else InputError
    if not ok:
        span = (f"a position within +-{high:g}" if kind == "position"
                else f"a limit in [{low:g}, {high:g}]")
        raise error("out of range", file=file, key=key, value=value,
                    expected=f"{span} (rad or m, per s, per s^2)")
    return number


def check_tolerance(value: Any, *, file: Any = None, key: str | None = None) -> float:
    """A path or goal tolerance: a number of rad (m) in (0, 10], else a ConfigError at
    ``key`` (an InputError without a file)."""
    number = finite_number(value)
    low, high = TOLERANCE_RANGE
    if number is None or not low < number <= high:
        error = ConfigError if file is not None else InputError
        raise error("not a tolerance" if number is None else "out of range", file=file,
                    key=key, value=value,
                    expected=f"a number of rad (m) > {low:g} and <= {high:g}")
    return number


def check_goal_time(value: Any, *, file: Any = None, key: str | None = None) -> float:
    """A goal time: a number of s in [0, 60], else a ConfigError at ``key`` (an
    InputError without a file)."""
    number = finite_number(value)
    low, high = GOAL_TIME_RANGE
    if number is None or not low <= number <= high:
        error = ConfigError if file is not None else InputError
        raise error("not a goal time" if number is None else "out of range", file=file,
                    key=key, value=value, expected=f"a number of s in [{low:g}, {high:g}]")
    return number


def _bus(table: Table, name: str = DEFAULT_BUS) -> Bus:
    table.unknown_keys(_BUS_KEYS)
    port = table.string("port") if table.has("port") else None
    if port is not None and (not port.strip() or "\0" in port):
        raise table.error("port", port, "not a device path",
                          "the serial device, e.g. '/dev/ttyUSB0'")
    baud = table.number("baud", integer=True, positive=True) if table.has("baud") else None
    if baud is not None and not BAUD_RANGE[0] <= baud <= BAUD_RANGE[1]:
        # the exact X-series set is the Dynamixel backend's to check (port.check_baud)
        raise table.error("baud", baud, "out of range",
                          f"a baud rate in [{BAUD_RANGE[0]}, {BAUD_RANGE[1]}] "
                          "(an X-series baud: 57600, 1000000, ...)")
    return Bus(port, baud, name)


def _buses(top: Table) -> tuple[Bus, tuple[Bus, ...]]:
    """(bus, buses): the one ``[bus]``, or every ``[buses.NAME]`` (then an empty bus)."""
    if not top.has("buses"):
        bus = _bus(top.table("bus"))
        return bus, (bus,)
    if top.has("bus"):
        raise top.error("bus", top.data["bus"], "[bus] and [buses] both given",
                        "one [bus], or [buses.NAME] tables for a robot on several buses")
    table = top.table("buses")
    if not table.data:
        raise top.error("buses", {}, "no buses", "[buses.NAME] tables with port and baud")
    buses = []
    for name in table.data:
        if not re.fullmatch(BUS_NAME_PATTERN, name):
            raise table.error(name, name, "not a bus name",
                              "letters, digits, '_', '.' or '-' (it appears in "
                              "--port NAME=PATH), at most 64")
        buses.append(_bus(table.table(name), name))
    return Bus(name=""), tuple(buses)


def _joint_bus(jt: Table, buses: tuple[Bus, ...], has_servo: bool) -> str | None:
    """The bus a joint's servo is on: its ``bus`` key, which must name a declared bus;
    required when the robot has several buses."""
    names = [b.name for b in buses]
    if not jt.has("bus"):
        if has_servo and len(buses) > 1:
            raise jt.missing("bus", f"the bus of this joint's servo, one of {names}")
        return buses[0].name if has_servo else None
    name = jt.string("bus")
    if name not in names:
        raise jt.error("bus", name, "no such bus", f"one of {names} (declared as "
                       + ("[buses.NAME])" if len(buses) > 1 or names != [DEFAULT_BUS]
                          else "[buses.NAME], or leave bus out with one [bus])"))
    if not has_servo:
        raise jt.error("bus", name, "joint has no servo",
                       "a servo = { ... } table for the bus to carry, or no bus key")
    return name


def _mjcf_name(table: Table, key: str) -> str:
    """An MJCF element name: non-empty text without control characters."""
    name = table.string(key)
    if not name or not name.isprintable():
        raise table.error(key, name, "not an MJCF name", "the name of an element of the "
                          "MJCF (printable, not empty)")
    return name


def _model(path: Path, model: Table) -> dict[str, Any]:
    """The ``[model]`` table as Robot keyword arguments."""
    model.unknown_keys(_MODEL_KEYS)
    # the file itself is read once the robot is built (check_model)
    out: dict[str, Any] = {
        "mjcf": (resolve_path(path.parent / model.string("mjcf"), file=path,
                              key="model.mjcf") if model.has("mjcf") else None)}
    if model.has("joint_prefix"):
        prefix = model.string("joint_prefix")
        if not prefix.isprintable():
            raise model.error("joint_prefix", prefix, "not printable",
                              "the text before each robot joint name in the MJCF")
        out["joint_prefix"] = prefix
    if model.has("tool_site"):
        out["tool_site"] = _mjcf_name(model, "tool_site")
    if model.has("keyframe"):
        value = model.raw("keyframe")
        if isinstance(value, str):
            out["keyframe"] = _mjcf_name(model, "keyframe")
        elif isinstance(value, int) and not isinstance(value, bool) and 0 <= value < 2**31:
            out["keyframe"] = value
        else:
            raise model.error("keyframe", value, "not a keyframe",
                              "a keyframe name of the MJCF, or its index (0, 1, ...)")
    return out


def _servo(st: Table, seen_ids: dict[int, str], lower: float, upper: float,
           bus: str | None = None, several_buses: bool = False) -> Servo:
    """A joint's servo; its offset (ticks at angle 0) and the ticks of the joint's range
    [lower, upper] rad must lie within +-SERVO_TICK_LIMIT.  ``seen_ids`` holds the ids
    already on the same bus."""
    st.unknown_keys(_SERVO_KEYS)
    sid = st.number("id", integer=True)
    if not 0 <= sid <= 252:
        raise st.error("id", sid, "out of range", "an id in 0..252")
    if sid in seen_ids:
        on = f" on bus {bus!r}" if several_buses else ""
        raise st.error("id", sid, f"servo id listed twice{on} (also {seen_ids[sid]})",
                       "one id per servo on a bus")
    seen_ids[sid] = st.key("id")
    mode = st.string("mode", default="position", choices=SERVO_MODES)
    goal_current = None
    if st.has("goal_current"):
        if mode != "current_position":
            raise st.error("goal_current", st.raw("goal_current"),
                           f"a goal current needs mode 'current_position', not {mode!r}",
                           "mode = \"current_position\", or no goal_current")
        goal_current = finite_number(st.raw("goal_current"))
        low, high = GOAL_CURRENT_RANGE
        if goal_current is None or not low < goal_current <= high:
            raise st.error("goal_current", st.raw("goal_current"),
                           "not a goal current" if goal_current is None else "out of range",
                           f"a current in mA > {low:g} and <= {high:g}")
    elif mode == "current_position":
        raise st.missing("goal_current", "the goal current in mA (the most the servo "
                         "may draw while holding its position)")
    direction = st.number("direction", default=1, integer=True)
    if direction not in (1, -1):
        raise st.error("direction", direction, "invalid", "1 or -1")
    offset = st.number("offset", default=2048, integer=True)
    lim = SERVO_TICK_LIMIT
    if not -lim <= offset <= lim:
        raise st.error("offset", offset, "out of the servo's tick range",
                       f"ticks in [{-lim:,}, {lim:,}] (2048: the middle of one turn)")
    span = _servo_range(st, lower, upper, mode)
    low, high = (lower, upper) if span is None else span
    ends = [offset + direction * _TICKS_PER_RAD * q for q in (low, high)]
    if not all(-lim - 0.5 <= e <= lim + 0.5 for e in ends):
        raise st.error("offset", offset, f"puts the joint range [{low:g}, {high:g}] rad "
                       f"at ticks [{min(ends):.0f}, {max(ends):.0f}], outside the servo's",
                       f"a joint range within ticks [{-lim:,}, {lim:,}]")
    return Servo(sid, st.string("model"), offset, direction, mode, goal_current, span)


def _servo_range(st: Table, lower: float, upper: float,
                 mode: str) -> tuple[float, float] | None:
    """A servo's ``range = [min, max]`` rad (its Min/Max Position Limit in Position mode),
    which must hold the joint's [lower, upper]; None when not given."""
    if not st.has("range"):
        return None
    value = st.raw("range")
    if mode != "position":
        raise st.error("range", value, f"a servo range is Position mode's Min/Max Position "
                       f"Limit, not used in mode {mode!r}", 'mode = "position", or no range')
    pair = ([finite_number(x) for x in value] if isinstance(value, list) else [])
    if len(pair) != 2 or None in pair or not pair[0] < pair[1]:
        raise st.error("range", value, "not a range", "[min, max] in rad, min < max")
    lo, hi = float(pair[0]), float(pair[1])
    if lo > lower or hi < upper:
        raise st.error("range", value, f"does not hold the joint's range [{lower:g}, "
                       f"{upper:g}] rad", f"min <= {lower:g} and max >= {upper:g}")
    return lo, hi


def load_robot(path: str | Path) -> Robot:
    """Read and validate a robot config (TOML)."""
    path = Path(path)
    top = Table(read_toml(path), path)
    top.unknown_keys(_ROBOT_KEYS)
    name = top.string("name", default=path.stem)
    rate = check_rate(top.number("rate_hz", default=100.0), file=path, key="rate_hz")
    bus, buses = _buses(top)
    model = _model(path, top.table("model"))
    prefix = model.get("joint_prefix", "")
    joints: list[Joint] = []
    seen_names: dict[str, str] = {}
    seen_mjcf: dict[str, str] = {}
    seen_ids: dict[str, dict[int, str]] = {b.name: {} for b in buses}
    for jt in top.array_of_tables("joints"):
        jt.unknown_keys(_JOINT_KEYS)
        jname = jt.string("name")
        if jname in seen_names:
            raise jt.error("name", jname, f"joint listed twice (also {seen_names[jname]})",
                           "unique joint names")
        seen_names[jname] = jt.key("name")
        lower, upper = (check_limit(jt.number(k), "position", file=path, key=jt.key(k))
                        for k in ("lower", "upper"))
        if lower >= upper:
            raise jt.error("lower", lower, "must be below upper", f"< {upper}")
        mjcf_joint = _mjcf_name(jt, "mjcf_joint") if jt.has("mjcf_joint") else None
        in_mjcf = mjcf_joint if mjcf_joint is not None else prefix + jname
        if in_mjcf in seen_mjcf:
            key = "mjcf_joint" if mjcf_joint is not None else "name"
            raise jt.error(key, jt.raw(key), f"MJCF joint {in_mjcf!r} mapped twice (also "
                           f"{seen_mjcf[in_mjcf]})", "one robot joint per MJCF joint")
        seen_mjcf[in_mjcf] = jt.key("name")
        jbus = _joint_bus(jt, buses, jt.has("servo"))
        servo = (_servo(jt.table("servo"), seen_ids[jbus], lower, upper, jbus,
                        len(buses) > 1) if jt.has("servo") else None)
        vmax, amax = (check_limit(jt.number(k, positive=True), k, file=path, key=jt.key(k))
                      for k in ("max_velocity", "max_acceleration"))
        tolerances = [check_tolerance(jt.data[k], file=path, key=jt.key(k)) if jt.has(k)
                      else default for k, default in
                      (("path_tolerance", DEFAULT_PATH_TOLERANCE),
                       ("goal_tolerance", DEFAULT_GOAL_TOLERANCE))]
        jerk = (check_limit(jt.number("max_jerk", positive=True), "max_jerk", file=path,
                            key=jt.key("max_jerk")) if jt.has("max_jerk") else None)
        if jerk is not None and jerk > MAX_JERK_PER_S * amax:
            raise jt.error("max_jerk", jt.raw("max_jerk"), "too large for the joint's "
                           f"max_acceleration {amax:g} (its acceleration would ramp in "
                           f"{amax / jerk * 1e3:.3g} ms, and trajgen plans no S-curve "
                           "ramping in less than 1 ms)",
                           f"a jerk in (0, {MAX_JERK_PER_S * amax:g}] rad/s^3 "
                           f"({MAX_JERK_PER_S:g} x max_acceleration)")
        jump = (check_limit(jt.number("max_acceleration_jump"), "max_acceleration_jump",
                            file=path, key=jt.key("max_acceleration_jump"))
                if jt.has("max_acceleration_jump") else None)
        stiffness = (jt.number("stiffness", positive=True) if jt.has("stiffness")
                     else None)
        joints.append(Joint(jname, lower, upper, vmax, amax, servo, *tolerances,
                            mjcf_joint=mjcf_joint, bus=jbus, max_jerk=jerk,
                            max_acceleration_jump=jump, stiffness=stiffness))
    if not joints:
        raise top.error("joints", [], "no joints", "at least one [[joints]] entry")
    goal_time = (check_goal_time(top.data["goal_time"], file=path, key="goal_time")
                 if top.has("goal_time") else DEFAULT_GOAL_TIME)
    feedforward = top.raw("feedforward", True)
    if not isinstance(feedforward, bool):
        raise top.error("feedforward", feedforward, "wrong type", "true or false")
    robot = Robot(name, tuple(joints), float(rate), bus, path=path,
                  description=top.string("description", default=""), goal_time=goal_time,
                  buses=buses, feedforward=feedforward, **model)
    if robot.mjcf is not None:
        check_model(robot)
    return robot


def check_model(robot: Robot) -> None:
    """The one door of the rules between a robot config and its ``[model]`` MJCF, which
    :func:`load_robot` passes every robot through, so ``check``, ``plot``, ``run``,
    ``live`` and ``teach`` refuse the same configs: the MJCF compiles; each joint maps to
    a hinge or slide driven by a position actuator (not motor-only, not moved through
    mocap); ``keyframe`` and ``tool_site`` exist; the joint limits lie inside the MJCF
    joint ranges and the actuators' ctrlranges
    (:func:`trajgen.backends.mujoco.model.robot_model` states them).  A ConfigError at
    the config's key; a robot without ``[model]`` costs nothing."""
    from trajgen.backends.mujoco.model import robot_model

    try:
        robot_model(robot)
    except BackendError as exc:
        # the same error, as a config's: a bad value, exit 2, whatever the verb
        error = ConfigError.__new__(ConfigError)
        error.__dict__.update(exc.__dict__)
        error.args = exc.args
        raise error from None


def render_robot(robot: Robot, path: str | Path, joints: dict[str, dict[str, float]], *,
                 note: str = "") -> str:
    """The text of ``robot``'s config (its file, read again: comments and layout kept)
    to be written at ``path``, with each joint's keys in ``joints`` (``{joint: {key:
    value}}``, numbers; ``servo_range``: [min, max] rad, set as its servo's ``range``) set
    in its ``[[joints]]`` table and ``[model] mjcf`` made
    relative to ``path``'s folder; ``note`` as comment lines first.  The one tomlkit
    writer's helpers (:mod:`trajgen.tomlfile`) keep every value written as it was where
    it reads back unchanged."""
    import os

    import tomlkit

    from trajgen.tomlfile import set_item, set_number

    if robot.path is None:
        raise ConfigError("the robot was not read from a file, so its config cannot be "
                          "written again", key="robot", value=robot.name,
                          expected="a robot loaded with load_robot")
    try:
        doc = tomlkit.parse(Path(robot.path).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"cannot read the robot config again ({exc})",
                          file=robot.path) from None
    path = Path(path)
    if robot.mjcf is not None and "model" in doc and "mjcf" in doc["model"]:
        relative = Path(os.path.relpath(Path(robot.mjcf).resolve(), path.resolve().parent))
        if (path.resolve().parent / doc["model"]["mjcf"]).resolve() != Path(
                robot.mjcf).resolve():
            set_item(doc["model"], "mjcf", relative.as_posix())
    tables = {str(t.get("name")): t for t in doc["joints"]}
    for name, keys in joints.items():
        table = tables[name]
        for key, value in keys.items():
            if key == "servo_range":          # [min, max] rad: the servo table's range
                table["servo"]["range"] = [float(x) for x in value]
            else:
                set_number(table, key, float(value))
    text = tomlkit.dumps(doc)
    if note:
        text = "".join(f"# {line}\n" if line else "#\n" for line in note.splitlines()) \
            + "\n" + text
    return text


def write_robot_text(path: str | Path, text: str) -> Path:
    """Write a robot config's ``text`` at ``path`` (folders made); a ConfigError naming
    the file when it cannot be written."""
    return write_text(path, text, "the robot config")
