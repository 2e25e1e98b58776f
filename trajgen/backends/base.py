"""The backend protocol: what the streamer needs from a robot, real or simulated.

A backend is built for one robot (a :class:`trajgen.robot.Robot`) and used as a context
manager::

    with MujocoBackend(robot, clock="lockstep", rate_hz=500) as arm:
        state = arm.read()                      # JointState, positions (J,) rad
        result = arm.write(q, dq)               # one setpoint; CycleResult, never raises
        if result.status is Status.FAULT: ...
    # __exit__ stops with the backend's stop policy, then closes

Joint order is always the robot's ``joint_names``; units are rad and rad/s (m and m/s
for a prismatic joint).  Mapping to servo ticks, MJCF joint ids or anything else is the
backend's business.

In the hot path (:meth:`Backend.read`, :meth:`Backend.write`) a backend reports trouble
as a value, Ruckig-style: a :class:`CycleResult` with ``Status.OK``, ``Status.LATE`` (the
cycle completed but took longer than the backend can sustain) or ``Status.FAULT`` with a
one-line reason (a servo error, a lost bus).  Exceptions are for :meth:`open` (bad port,
bad model: raise :class:`trajgen.errors.BackendError`) and for programming errors.
"""

from __future__ import annotations

import abc
import math
import enum
import sys
import threading
from collections.abc import Sequence
from typing import ClassVar, NamedTuple

import numpy as np

from trajgen.bounds import check_rate
from trajgen.errors import BackendError
from trajgen.robot import Robot

STOP_POLICIES = ("hold", "torque_off")

#: The interpreter's switch interval (s) while any backend is open: a thread that streams
#: (the live session's, a bus's worker) waiting for the GIL while another thread plans
#: waits at most this long, not Python's default 5 ms (longer than a 500 Hz tick: the
#: planning thread starved the stream into stall faults).  Restored when the last one
#: closes.
SWITCH_INTERVAL_S = 0.0002


class _SwitchInterval:
    """The switch interval lowered while anyone holds it; counted, so backends open at
    once (several buses, tests) may close in any order."""

    def __init__(self, interval: float):
        self.interval = interval
        self._lock = threading.Lock()
        self._users = 0
        self._saved: float | None = None

    def hold(self) -> None:
        with self._lock:
            if self._users == 0:
                self._saved = sys.getswitchinterval()
                sys.setswitchinterval(min(self._saved, self.interval))
            self._users += 1

    def release(self) -> None:
        with self._lock:
            self._users -= 1
            if self._users == 0 and self._saved is not None:
                sys.setswitchinterval(self._saved)
                self._saved = None


#: held by every backend from its ``__enter__`` to its ``__exit__``
SWITCHING = _SwitchInterval(SWITCH_INTERVAL_S)


class Status(enum.IntEnum):
    """Outcome of one control cycle."""

    OK = 0
    LATE = 1
    FAULT = 2


class CycleResult(NamedTuple):
    """What one :meth:`Backend.write` (or :meth:`Backend.stop`) did.

    ``reason`` is empty for ``OK`` and a one-line explanation otherwise.
    """

    status: Status
    reason: str = ""

    @property
    def ok(self) -> bool:
        return self.status is not Status.FAULT


#: The result a backend returns on every good cycle (one shared object, no allocation).
OK = CycleResult(Status.OK)


def option_number(value: object) -> float | None:
    """``value`` (a number, or a string from ``--option``) as a finite float, else None.

    The one parser of every backend's numeric options: :func:`int_option` and
    :func:`float_option` raise a BackendError (exit 2) naming the option, "not a number"
    for what is none and "out of range" for a number outside its range."""
    if isinstance(value, bool):
        return None
    try:
        v = float(value.strip() if isinstance(value, str) else value)
    except (TypeError, ValueError, OverflowError):
        return None
    return v if math.isfinite(v) else None


def int_option(name: str, value: object, lo: int, hi: int) -> int:
    """Option ``name`` as an integer in ``lo..hi``; a BackendError (exit 2) naming it."""
    v = option_number(value)
    if v is None or v != int(v):
        raise BackendError("not an integer", key=name, value=value,
                           expected=f"an integer in {lo}..{hi}")
    if not lo <= v <= hi:
        raise BackendError("out of range", key=name, value=value, expected=f"{lo}..{hi}")
    return int(v)


def float_option(name: str, value: object, lo: float, hi: float, *, unit: str = "",
                  above: bool = False) -> float:
    """Option ``name`` as a finite number in ``[lo, hi]`` (``(lo, hi]`` when ``above``)."""
    v = option_number(value)
    if v is None:
        raise BackendError("not a number", key=name, value=value, expected="a finite number")
    if not ((v > lo if above else v >= lo) and v <= hi):
        span = f"> {lo:g} and <= {hi:g}" if above else f"{lo:g}..{hi:g}"
        raise BackendError("out of range", key=name, value=value, expected=f"{span}{unit}")
    return v


class BackendOption(NamedTuple):
    """One ``--option KEY=VALUE`` of a backend, as ``--option help`` and docs/cli.md list
    it: ``value`` the form it takes (``N``, ``MS``, ``auto|on|off``), ``unit`` of a number
    ("" for none), ``default`` as shown (a value, or where it comes from)."""

    meaning: str
    value: str
    unit: str
    default: str


def option_rows(options: dict) -> list[tuple[str, BackendOption]]:
    """(key, BackendOption) of a backend's ``options``, in its order; a plug-in's plain
    one-line help (``{key: text}``) is a meaning with no form, unit or default stated."""
    return [(key, spec if isinstance(spec, BackendOption) else
             BackendOption(str(spec), "VALUE", "", "")) for key, spec in options.items()]


def late(reason: str) -> CycleResult:
    return CycleResult(Status.LATE, reason)


def fault(reason: str) -> CycleResult:
    return CycleResult(Status.FAULT, reason)


class JointState(NamedTuple):
    """Measured joint state.

    positions  (J,) rad, in the robot's joint order
    velocities (J,) rad/s, or None when the backend does not measure them
    time       s, on the backend's clock (simulation time, or monotonic seconds)
    fault      "" when healthy, else a one-line reason (the read itself failed)
    """

    positions: np.ndarray
    velocities: np.ndarray | None
    time: float
    fault: str = ""


class Backend(abc.ABC):
    """Base class of every backend; subclass it and register it (see :mod:`trajgen.backends`).

    Class attributes a backend sets:

    name         registry name, e.g. ``"mujoco"``
    clocks       clocks it supports, the first is its default: ``"lockstep"`` (each write
                 advances the robot by exactly one control period; only a simulation can)
                 and/or ``"realtime"`` (the robot runs on the wall clock)
    max_rate_hz  the highest control rate it can sustain (bus budget, physics step); a
                 backend that knows it only per instance (servo count, baud) sets
                 ``self.max_rate_hz`` before calling ``super().__init__``, which checks it

    Constructor: ``Backend(robot, *, rate_hz, clock=None, stop_policy="hold", **options)``;
    unknown options raise :class:`TypeError` (the CLI passes only what a backend declares
    in ``options``).
    """

    name: ClassVar[str] = ""
    clocks: ClassVar[tuple[str, ...]] = ("realtime",)
    max_rate_hz: ClassVar[float] = 1000.0
    #: option name -> its :class:`BackendOption` (what the constructor's keyword of that
    #: name takes), for the CLI's ``--option KEY=VALUE``; plain one-line help strings are
    #: accepted from plug-ins
    options: ClassVar[dict[str, BackendOption | str]] = {}

    def __init__(self, robot: Robot, *, rate_hz: float, clock: str | None = None,
                 stop_policy: str = "hold"):
        self.robot = robot
        self.joint_names = tuple(robot.joint_names)
        self.n_joints = len(self.joint_names)
        clock = self.clocks[0] if clock is None else clock
        if clock not in self.clocks:
            raise BackendError(f"backend {self.name!r} does not support this clock",
                               key="clock", value=clock, expected=f"one of {list(self.clocks)}")
        try:
            rate = float(rate_hz)
        except (TypeError, ValueError):
            rate = float("nan")
        if not (np.isfinite(rate) and 0 < rate <= self.max_rate_hz):
            raise BackendError(f"backend {self.name!r} cannot run at this rate", key="rate_hz",
                               value=rate_hz, expected=f"0 < rate <= {self.max_rate_hz:g} Hz")
        # below RATE_RANGE_HZ a period is absurd (1e-9 Hz: 1e9 s of physics per tick)
        rate_hz = check_rate(rate, key="rate_hz")
        if stop_policy not in STOP_POLICIES:
            raise BackendError("unknown stop policy", key="stop_policy", value=stop_policy,
                               expected=f"one of {list(STOP_POLICIES)}")
        self.clock = clock
        self.rate_hz = rate_hz
        self.period = 1.0 / rate_hz
        self.stop_policy = stop_policy
        self.is_open = False

    # -- lifecycle -------------------------------------------------------------------
    @abc.abstractmethod
    def open(self) -> None:
        """Connect (port, model), enable torque; raise BackendError on failure."""

    @abc.abstractmethod
    def close(self) -> None:
        """Release everything :meth:`open` took; safe to call twice."""

    # -- hot path --------------------------------------------------------------------
    @abc.abstractmethod
    def read(self) -> JointState:
        """The measured joint state now (lockstep: after the last write's period)."""

    @abc.abstractmethod
    def write(self, positions: np.ndarray, velocities: np.ndarray | None = None) -> CycleResult:
        """Send one setpoint: positions (J,) rad, optional velocities (J,) rad/s.

        Lockstep: the robot then advances one control period.  Never raises for a robot
        problem; returns a :class:`CycleResult`.  A backend with a :attr:`feedforward`
        also takes ``offset=`` (J,) rad, added to the positions as sent (the plan stays
        ``positions``: :meth:`held_setpoint` is in the plan's terms).
        """

    #: the backend's :class:`~trajgen.feedforward.Feedforward` (the torque the plan needs
    #: as a setpoint offset), or None: the streamers send the plan unchanged
    feedforward = None
    #: one line on why a backend that could feed forward does not ("" when it does)
    feedforward_note: str = ""

    def held_offset(self) -> np.ndarray | None:
        """The feed-forward offset (J,) rad in the setpoint held now (None: none)."""
        return None

    @abc.abstractmethod
    def stop(self, policy: str | None = None) -> CycleResult:
        """Stop motion: ``"hold"`` the last setpoint, or ``"torque_off"``."""

    # -- optional --------------------------------------------------------------------
    def held_setpoint(self) -> np.ndarray | None:
        """The position setpoint (J,) rad the robot is holding now (the last one written,
        or the pose :meth:`open` holds), when the backend knows it; else None.

        The streamer guards its first step from it and starts a move-to-start there; a
        position servo holding against gravity sits off this setpoint by its sag, so the
        measured pose is not the step's origin.
        """
        return None

    #: whether a realtime stream may take realtime priority for its thread
    #: (:mod:`trajgen.realtime`): only where :meth:`read` and :meth:`write` never wait
    #: by spinning on another process or a driver (dynamixel-sdk busy-polls its port: at
    #: realtime priority that poll would keep the CPU from the one that answers)
    realtime_scheduling: ClassVar[bool] = False
    #: whether :meth:`release` can take the torque off joints (``trajgen teach``)
    can_release: ClassVar[bool] = False
    #: the read positions are whole steps of a turn / this from each joint's zero (a
    #: servo's ticks), or None: what ``trajgen teach`` writes them as
    steps_per_turn: ClassVar[int | None] = None

    def release(self, joints: Sequence[int]) -> CycleResult:
        """Take the torque off ``joints`` (indices in the robot's joint order) so a hand
        can move them (or a compliant hold, where the config asks for one); the others
        keep holding.  A backend that cannot returns a fault and moves nothing."""
        return fault(f"backend {self.name!r} cannot release torque")

    def hold_present(self) -> CycleResult:
        """Torque back on holding the pose the arm is in now: goal = the present position
        first, then torque on (never a jump to an earlier setpoint)."""
        return fault(f"backend {self.name!r} cannot release torque")

    def tool_position(self) -> np.ndarray | None:
        """Tool-tip position (3,) m in the world frame, when the backend knows it."""
        return None

    def tool_path(self, positions: np.ndarray) -> np.ndarray | None:
        """Tool-tip positions (N, 3) m for joint positions (N, J) rad, when the backend
        knows its kinematics; else None."""
        return None

    @property
    def bus_limit_hz(self) -> float | None:
        """The highest control rate the backend's bus allows (Hz), or None without a bus."""
        return None

    def describe_bus(self) -> str:
        """One line on the bus the budget is for ("" without a bus)."""
        return ""

    @property
    def counters(self) -> dict[str, int] | None:
        """Counts of the bus's retries, drops, errors (``trajgen run`` reports them), or
        None for a backend without a bus."""
        return None

    def bus_limits(self) -> dict[str, tuple[float, str]]:
        """Each bus's highest control rate (Hz) and one line on it, by bus name; {}
        without a bus (by default the one bus of :attr:`bus_limit_hz`, named "bus")."""
        limit = self.bus_limit_hz
        return {} if limit is None else {"bus": (limit, self.describe_bus())}

    @property
    def bus_counters(self) -> dict[str, dict[str, int]] | None:
        """:attr:`counters` of each bus, by bus name, or None without a bus (by default
        the one bus's, named "bus")."""
        counters = self.counters
        return None if counters is None else {"bus": counters}

    #: after an open cut short, what the stop policy did at what the open reached
    #: (None: the open finished, or nothing had been reached)
    aborted_stop: CycleResult | None = None
    #: what the stop on leaving the ``with`` block did (None: not left, or never open)
    final_stop: CycleResult | None = None

    def __enter__(self):
        self._hold_switching()
        try:
            self.open()
        except BaseException:
            # an open cut short (a signal, a bus fault): stop what it reached, release it
            try:
                self.aborted_stop = self.stop_after_aborted_open()
            finally:
                try:
                    self.close()
                finally:
                    self._release_switching()
            raise
        return self

    # the switch interval is the streaming's: one door, every backend (SWITCH_INTERVAL_S)
    _switching_held = False

    def _hold_switching(self) -> None:
        if not self._switching_held:
            SWITCHING.hold()
            self._switching_held = True

    def _release_switching(self) -> None:
        if self._switching_held:
            self._switching_held = False
            SWITCHING.release()

    def stop_after_aborted_open(self) -> CycleResult | None:
        """The stop policy applied after :meth:`open` raised; None when there was nothing
        to stop.  A backend whose open stops what it reached itself returns that result."""
        return self.stop() if self.is_open else None

    def __exit__(self, *exc_info):
        try:
            if self.is_open:
                self.final_stop = self.stop()
        finally:
            try:
                self.close()
            finally:
                self._release_switching()
        return False

    def __repr__(self) -> str:
        return (f"<{type(self).__name__} {self.name!r} joints={list(self.joint_names)} "
                f"rate={self.rate_hz:g} Hz clock={self.clock}>")
