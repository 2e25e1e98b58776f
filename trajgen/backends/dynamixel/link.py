"""One Protocol 2.0 bus of a Dynamixel robot: its port, its servos, their open and
configuration, the Sync Write of Goal Position, the (Fast) Sync Read of Present Position,
the Bus Watchdog read and the stop policy (:class:`BusLink`).

:class:`~trajgen.backends.dynamixel.backend.DynamixelBackend` owns one link per bus of the
robot (``Robot.buses``) and runs them on one clock; everything that talks to one port is
here.  A link knows its joints by their index in the robot's joint order, so the faults it
tells name the joint (and the bus, on a robot with several).

Operating modes (the joint's ``servo.mode``):

* ``position``: Operating Mode 3, Min/Max Position Limit (52/48) set to the servo's
  ``range`` (default the joint's range) rounded to the nearest ticks; a range that does not fit the model's Position range
  (0..4095) is a config error suggesting ``extended_position``;
* ``extended_position``: Operating Mode 4, goals within +-1,048,575 ticks (about +-256
  turns), the position limits unused;
* ``current_position``: Operating Mode 5 (current-based position, multi-turn as mode 4),
  with Goal Current (102, 2 bytes, the model's current unit) from ``servo.goal_current``
  mA; refused for a model without current sensing (XL430, 2XL430, XC430, 2XC430) and for a
  goal current above the model's Current Limit.

A multi-turn joint (modes 4 and 5) whose Present Position at open, before torque is
enabled, is half a turn or more outside its range, i.e. off by one or more whole turns
(the nearest whole number is named), is refused: a power-cycled servo forgets its turn
count.  It is a BackendError, exit 2, like a servo of another model: the config and the
hardware disagree, nothing has moved (no torque yet), and the fix is the user's (re-home
the servo, or set the offset); a reading just outside the range (sag, a nudge) is left
to the move-to-start.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass

import dynamixel_sdk as sdk
import numpy as np

from trajgen.backends.base import OK, CycleResult, fault
from trajgen.backends.dynamixel.budget import (DEFAULT_FAST_READ, DEFAULT_HEALTH_EVERY,
                                               DEFAULT_READ_EVERY, BusBudget, reads_fast)
from trajgen.backends.dynamixel.retry import BusFault, Outcome, transact
from trajgen.backends.dynamixel.port import (PORT_ERRORS, PacketHandler, Port, broadcast_ping,
                                             open_port)
from trajgen.backends.dynamixel.status import (Reply, Verdict, parse_status,
                                               split_fast_status)
from trajgen.backends.dynamixel.tables import (ALERT, CONTROL_TABLE, CURRENT_POSITION_MODE,
                                               ERROR_NUMBER, EXTENDED_LIMIT,
                                               EXTENDED_POSITION_MODE, FEEDFORWARD_GAINS,
                                               GOAL_POSITION,
                                               POSITION_BYTES, POSITION_MODE,
                                               PRESENT_POSITION, REPLY_TO_ALL, Item,
                                               ModelInfo, decode_hardware_error,
                                               joint_model, model_name, status_error_name)
from trajgen.backends.dynamixel.ticks import RAD_PER_TICK, TICKS_PER_REV, TickMap
from trajgen.errors import BackendError, ConfigError, TrajgenError
from trajgen.robot import Joint

TORQUE_ENABLE = CONTROL_TABLE["Torque Enable"]
BUS_WATCHDOG = CONTROL_TABLE["Bus Watchdog"]
HARDWARE_ERROR = CONTROL_TABLE["Hardware Error Status"]
STATUS_RETURN_LEVEL = CONTROL_TABLE["Status Return Level"]

#: Operating Mode (11) of each ``servo.mode``
MODE_NUMBERS = {"position": POSITION_MODE, "extended_position": EXTENDED_POSITION_MODE,
                "current_position": CURRENT_POSITION_MODE}
#: the modes whose Present Position counts turns (and forgets them at a power cycle)
MULTI_TURN = ("extended_position", "current_position")

#: What a group read collects: id -> the servo's reply (id, error byte, data)
Readings = dict[int, Reply]

COUNTER_KEYS = ("reads", "writes", "retries", "drops", "crc_errors", "status_errors",
                "noise_bytes", "stale", "hardware_errors", "stalls")


@dataclass(frozen=True)
class LinkSettings:
    """The backend's options every link of a robot shares (already validated; raw servo
    units where the servo has them)."""

    period: float                  #: control period, s
    stop_policy: str
    read_every: int = DEFAULT_READ_EVERY
    health_every: int = DEFAULT_HEALTH_EVERY
    fast_read: str = DEFAULT_FAST_READ        #: auto | on | off
    poll: str = "select"
    retries: int = 3
    latency_timer_ms: float = 16.0
    return_delay: int = 0          #: Return Delay Time, 2 us units
    profile_velocity: int = 0
    profile_acceleration: int = 0
    watchdog: int = 5              #: Bus Watchdog, 20 ms units (0: off)
    stall_ms: float | None = None  #: None: the default of the backend's docstring


def servo_modes(joints: Sequence[Joint], indices: Sequence[int], models: Sequence[ModelInfo],
                ticks: TickMap, source) -> tuple[np.ndarray, np.ndarray, list[int | None]]:
    """(tick_lo, tick_hi, goal_current) of joints ``indices`` (robot joint order) from
    their ``servo.mode``: position limits in ticks (the servo's ``range`` in Position mode,
    the joint's range where it gives none; the Extended Position goal range otherwise) and Goal Current in the model's units
    (None but in current-based position mode).  A ConfigError at
    ``joints[i].servo.mode`` / ``.goal_current`` for what the model cannot do."""
    lower, upper = np.array([joints[i].servo_span for i in indices],
                            dtype=float).reshape(-1, 2).T
    lo, hi = ticks.tick_range(lower, upper)
    tick_lo, tick_hi = lo.copy(), hi.copy()
    currents: list[int | None] = []
    for k, (i, m) in enumerate(zip(indices, models)):
        j = joints[i]
        servo = j.servo
        mode = servo.mode
        key = f"joints[{i}].servo"
        current = None
        if mode == "position":
            first, last = m.position_range
            if lo[k] < first or hi[k] > last:
                what = "servo range" if servo.range is not None else "range"
                raise ConfigError(
                    f"joint {j.name!r}: its {what} [{lower[k]:g}, {upper[k]:g}] rad is ticks "
                    f"{int(lo[k])}..{int(hi[k])}, outside Position mode's {first}..{last}",
                    file=source, key=f"{key}.range" if servo.range is not None
                    else f"{key}.mode", value=list(servo.range) if servo.range is not None
                    else mode,
                    expected='mode = "extended_position" (multi-turn), or a range and '
                             "offset within one turn")
        else:
            tick_lo[k], tick_hi[k] = -EXTENDED_LIMIT, EXTENDED_LIMIT
        if mode == "current_position":
            if m.current_unit_ma is None or m.current_limit is None:
                raise ConfigError(
                    f"joint {j.name!r}: the {m.name} has no current sensing, so no "
                    "current-based position mode", file=source, key=f"{key}.mode",
                    value=mode, expected='"position" or "extended_position" on this model, '
                    "or a model with current control (XM430, XM540, XH, XW, X330)")
            current = int(round(servo.goal_current / m.current_unit_ma))
            most = m.current_limit * m.current_unit_ma
            if current > m.current_limit:
                raise ConfigError(
                    f"joint {j.name!r}: above the {m.name}'s Current Limit", file=source,
                    key=f"{key}.goal_current", value=servo.goal_current,
                    expected=f"a current in mA > 0 and <= {most:g} ({m.current_limit} x "
                             f"{m.current_unit_ma:g} mA)")
            current = max(1, current)
        currents.append(current)
    return tick_lo, tick_hi, currents


#: How long :meth:`BusLink.hold_present` keeps trying the servos it could not hold yet,
#: s, and how long it waits between tries
HOLD_PATIENCE_S = 1.0
HOLD_RETRY_S = 0.05

#: The most Goal Current (a fraction of the model's Current Limit) a current-based
#: position joint may hold with and still count as a compliant hold while taught by hand
COMPLIANT_CURRENT_FRACTION = 0.25


class BusLink:
    """The servos of one bus (see the module docstring and the backend's): ``indices``
    are their joints' places in the robot's joint order."""

    def __init__(self, name: str, joints: Sequence[Joint], indices: Sequence[int], *,
                 port_name: str, port_where: dict, baud: int, settings: LinkSettings,
                 several: bool, source=None):
        self.name = name
        self.indices = list(indices)
        self.several = several
        self.settings = settings
        self.source = source
        servos = [joints[i].servo for i in self.indices]
        self.joint_names = [joints[i].name for i in self.indices]
        self.n = len(self.indices)
        ids = [int(s.id) for s in servos]
        twice = sorted({i for i in ids if ids.count(i) > 1})
        bus_key = f"buses.{name}" if several else "bus"
        if twice:
            raise BackendError("servo id listed twice" + (f" on bus {name!r}" if several
                                                          else ""),
                               file=source, key="joints.servo.id", value=twice,
                               expected="each id once on a bus")
        bad = [i for i in ids if not 0 <= i <= sdk.MAX_ID]
        if bad:
            raise BackendError("servo id out of range", file=source, key="joints.servo.id",
                               value=bad, expected=f"0..{sdk.MAX_ID}")
        models = [joint_model(joints[i], source) for i in self.indices]
        self.ids: list[int] = ids
        self.models: list[ModelInfo] = models
        self.modes = [s.mode for s in servos]
        self.ticks = TickMap([s.offset for s in servos], [s.direction for s in servos])
        self.lower = np.array([joints[i].lower for i in self.indices])
        self.upper = np.array([joints[i].upper for i in self.indices])
        self.tick_lo, self.tick_hi, self.goal_current = servo_modes(
            joints, self.indices, models, self.ticks, source)
        self.multi_turn = np.array([m in MULTI_TURN for m in self.modes], dtype=bool)
        self.port_name = port_name
        self._port_where = port_where
        #: the port in messages ("left=/dev/ttyUSB0" on a robot with several buses), and
        #: " on bus left" after what a message names without a joint
        self.port_label = f"{name}={port_name}" if several else port_name
        self.on_bus = f" on bus {name}" if several else ""
        self.bus_key = bus_key
        self.baud = baud
        s = settings
        self.read_every, self.health_every, self.retries = (s.read_every, s.health_every,
                                                            s.retries)
        self.fast_read_setting, self.poll = s.fast_read, s.poll
        self.latency_timer_ms = s.latency_timer_ms
        self.return_delay, self.watchdog = s.return_delay, s.watchdog
        self.profile_velocity, self.profile_acceleration = (s.profile_velocity,
                                                            s.profile_acceleration)
        self.period, self.stop_policy = s.period, s.stop_policy
        self.budget = BusBudget(len(ids), self.baud, 2.0 * self.return_delay)
        # One read attempt may wait the SDK's timeout; a tick that needs every retry must
        # not count as a stall, or a lost status would stop the arm.
        attempt = self.budget.sdk_read_timeout_ms(self.latency_timer_ms) / 1e3
        self.stall_s = (max(3 * self.period, 0.020, 1.5 * (1 + self.retries) * attempt)
                        if s.stall_ms is None else s.stall_ms / 1e3)
        #: s: the longest one tick's reads can take, every retry waiting its timeout
        #: (a position and a health read), with a second to spare
        self.longest_read_s = 2 * (1 + self.retries) * attempt + 1.0
        # what auto promises before the pings tell the firmware (settled by open())
        self.fast_read = reads_fast(self.models, self.fast_read_setting)
        self._counters = dict.fromkeys(COUNTER_KEYS, 0)
        self.port: Port | None = None
        self.firmware: dict[int, int] = {}
        self._held: np.ndarray | None = None     # goal ticks the servos hold, once open
        #: (n, 2): Feedforward 2nd Gain (88) and 1st Gain (90) of each servo, read at open
        #: (None before)
        self.feedforward_gains: np.ndarray | None = None
        self._stop_after_open: CycleResult | None = None   # see open()
        self._enabled: list[int] = []
        self._released: list[int] = []           # ids release() took the torque off
        self._disabled: list[int] = []           # ids the open sent Torque Enable 0
        self._had_torque: set[int] = set()       # ids with torque on before the open
        self._index = {dxl_id: k for k, dxl_id in enumerate(self.ids)}
        self._offset = self.ticks.offset.tolist()
        self._direction = self.ticks.direction.tolist()
        self._armed = not self.watchdog
        self._read_s = 0.0
        self.slow_read = 0.0
        self.is_open = False
        self.last = np.full(self.n, np.nan)      # Present Position (n,) rad, last read

    # -- budget ----------------------------------------------------------------------
    @property
    def counters(self) -> dict[str, int]:
        return self._counters

    @property
    def bus_limit_hz(self) -> float:
        """Highest rate the wire allows for this bus and read cadence (see BusBudget)."""
        return self.budget.stream_rate_hz(self.fast_read, self.read_every, self.health_every)

    def describe_bus(self) -> str:
        read = "Fast Sync Read" if self.fast_read else "Sync Read"
        every = "" if self.read_every == 1 else f" every {self.read_every} ticks"
        health = (f", Bus Watchdog read every {self.health_every} tick(s)"
                  if self.health_every else "")
        return (f"{len(self.ids)} servos at {self.baud} baud, Sync Write + {read}{every}"
                f"{health}, return delay {2 * self.return_delay} us")

    def _joint(self, dxl_id: int) -> str:
        """'elbow (id 4)', or 'elbow (bus left, id 4)' on a robot with several buses."""
        on = f"bus {self.name}, " if self.several else ""
        return f"{self.joint_names[self.ids.index(dxl_id)]} ({on}id {dxl_id})"

    def _joints(self, ids: Iterable[int]) -> str:
        return ", ".join(self._joint(i) for i in ids)

    # -- lifecycle -------------------------------------------------------------------
    def open(self) -> None:
        """:meth:`connect`, :meth:`configure`, then :meth:`enable`: the one bus's open
        (a robot on several buses takes each step on every bus before the next)."""
        self.connect()
        self.configure()
        self.enable()

    def connect(self) -> None:
        """Open the port, ping and check the chain: reads only, nothing is written, so a
        port that is missing or wrong, or a chain that is not the config's, is refused
        before any servo of any bus is touched.  Whatever stops a step (a fault, bad
        input the wire tells, a signal raised out of it), the port is released and the
        servos already given torque get the stop policy; :meth:`stop` then returns that
        stop's result."""
        self._enabled: list[int] = []        # ids sent Torque Enable 1 by this open
        self._disabled, self._had_torque = [], set()
        self._stop_after_open: CycleResult | None = None
        self.fast_read = False               # until every firmware is known
        self._write_done = 0.0               # when the last Sync Write's bytes are out
        self._write_s = self.budget.write_ms() / 1e3
        self._parsed = 0
        self._armed = not self.watchdog      # the Bus Watchdog goes on with the stream
        self.last = np.full(self.n, np.nan)
        self._step(self._connect)

    def configure(self) -> None:
        """Every servo's items with torque off, and the turn check (see :meth:`connect`
        for what a failure does)."""
        self._step(self._configure)

    def enable(self) -> None:
        """Torque Enable at each servo, then the first read of where they are."""
        self._step(self._enable)
        self.is_open = True

    def _connect(self) -> None:
        try:
            self.port = open_port(self.port_name, self.baud, self.latency_timer_ms,
                                  wait=self.poll == "select")
        except BackendError as exc:
            # on the command line, the bus's name with its path: "right=/dev/ttyUSB1"
            on_line = self._port_where.get("key") == "port"
            raise exc.at(**self._port_where,
                         value=self.port_label if on_line else self.port_name) from None
        self.ph: PacketHandler = PacketHandler()
        self._check_chain()

    def _enable(self) -> None:
        for dxl_id in self.ids:
            # counted before it is sent: an abort while it is on the wire stops it too
            self._enabled.append(dxl_id)
            self._write_item(dxl_id, "Torque Enable", 1)
        self._setup_groups()
        self._first_read()

    def _step(self, step: Callable[[], None]) -> None:
        """Run one step of the open; on any exception, :meth:`_abort_open` and the error
        told as a BusFault (the port lost), as it is (trajgen's), or re-raised (a signal:
        stop() tells the stop)."""
        try:
            step()
        except BaseException as exc:
            stopped = self._abort_open()
            if isinstance(exc, PORT_ERRORS):          # the adapter or the emulator went away
                error: TrajgenError = BusFault(
                    f"serial port lost during the open: {' '.join(str(exc).split())}",
                    key="port", value=self.port_label)
            elif isinstance(exc, TrajgenError):
                error = exc
            else:
                raise
            if not stopped.ok:
                error = BusFault(f"{error}; then {stopped.reason}")
            raise error from None

    def _first_read(self) -> None:
        """Present Position, then the Goal Position the servos hold (torque on copied
        Present Position into it); a BusFault when either fails after the retries."""
        state = self._read_now()
        if not state:
            got, missing, _ = self._group_read(GOAL_POSITION, self.ids)
            if missing:
                state = "; ".join(f"{why} from {self._joint(i)} after {1 + self.retries} "
                                  "attempts (Goal Position read)" for i, why in missing.items())
            else:
                self._held = np.array([int.from_bytes(got[i].data, "little", signed=True)
                                       for i in self.ids], dtype=np.int64)
        if state:
            raise BusFault(f"bus fault at open: first read of the servos failed: {state}",
                           key="port", value=self.port_label)

    def _abort_open(self) -> CycleResult:
        """After an open that did not finish: the stop policy for the servos it gave
        torque; with ``hold``, the servos that had torque before the open and lost it to
        the open's Torque Enable 0 get it back through the hold (goal = present, then
        torque on, :meth:`_hold`); then the port released.  The stop's result is kept for
        :meth:`stop`."""
        self.is_open = False
        port = self.port
        enabled = list(self._enabled) if port is not None else []
        restore = ([i for i in self._disabled if i in self._had_torque and i not in enabled]
                   if port is not None and self.stop_policy == "hold" else [])
        # what stands if the stop itself is cut short (a second signal)
        result = (fault(f"stop interrupted at {self._joints(enabled + restore)}")
                  if enabled or restore else OK)
        try:
            if port is not None:
                # a transaction the abort cut short is dead (the open runs in this
                # thread): its port is free, its late bytes are dropped
                port.is_using = False
                if port.ser is not None:
                    port.ser.reset_input_buffer()
            result = self._stop_servos(self.stop_policy, enabled) if enabled else OK
            if restore:
                not_held, _ = self._hold(restore)
                held = [i for i in restore if i not in not_held]
                if held and self.watchdog:
                    self._arm_watchdog(held)
                if not_held:
                    reason = self._not_held(not_held, held)
                    result = fault(reason if result.ok else f"{result.reason}; {reason}")
        except PORT_ERRORS as exc:
            result = fault(f"the stop of {self._joints(enabled + restore)} failed: serial "
                           f"port lost: {' '.join(str(exc).split())}")
        finally:
            self._stop_after_open = result
            self.close()
        return result

    def close(self) -> None:
        if self.port is not None:
            try:
                if self.port.ser is not None and self.port.is_open:
                    self.port.closePort()
            except OSError:
                pass
            self.port = None
        self.is_open = False

    # -- open: the chain -------------------------------------------------------------
    def _attempts(self) -> int:
        return 1 + self.retries

    def _ping_status(self, dxl_id: int) -> tuple[Reply | None, int, int]:
        """One ping of ``dxl_id``: (its status, SDK result, error byte)."""
        tx = [0] * 10
        tx[sdk.PKT_ID], tx[sdk.PKT_LENGTH_L], tx[sdk.PKT_LENGTH_H] = dxl_id, 3, 0
        tx[sdk.PKT_INSTRUCTION] = sdk.INST_PING
        rx, result, error = self.ph.txRxPacket(self.port, tx)
        if result != sdk.COMM_SUCCESS:
            return None, result, 0
        reply = parse_status(rx, 3, crc_checked=True).reply
        if reply is None or len(reply.data) < 3:
            return None, sdk.COMM_RX_CORRUPT, 0
        return reply, result, reply.error

    def _check_chain(self) -> None:
        """Ping every configured id (with retries), confirm an id that never answers with
        broadcast pings, and tell the config's mistakes (exit 2: another model, an id
        nobody answers for on a bus that otherwise answered cleanly) from the bus's (a
        BusFault: statuses lost or corrupt, a servo in hardware error)."""
        attempts = self._attempts()
        found: dict[int, Reply] = {}
        lost: dict[int, Outcome] = {}
        retried = corrupt_seen = 0
        for dxl_id in self.ids:
            outcome = transact(lambda: self._ping_status(dxl_id), attempts)
            corrupt_seen += outcome.corrupt
            if outcome.answered:
                found[dxl_id] = outcome.value
                retried += outcome.attempts - 1         # statuses lost on the way
            else:
                lost[dxl_id] = outcome
        heard_late: dict[int, Outcome] = {}
        for _ in range(attempts if lost else 0):
            heard, corrupt = broadcast_ping(self.ph, self.port, max(self.ids))
            corrupt_seen += corrupt
            for dxl_id in [i for i in lost if i in heard]:
                found[dxl_id] = heard[dxl_id]
                heard_late[dxl_id] = lost.pop(dxl_id)
            if not lost:
                break
        trouble = [f"{self._joint(i)} answered a broadcast ping but none of its {o.attempts} "
                   f"own pings ({o.cause()})" for i, o in heard_late.items()]
        corrupt_ids = [i for i, o in lost.items() if o.corrupt]
        by_cause: dict[str, list[int]] = {}
        for dxl_id in corrupt_ids:
            by_cause.setdefault(lost[dxl_id].cause(), []).append(dxl_id)
        trouble += [f"{cause} from {self._joints(ids)} after {attempts} pings"
                    for cause, ids in by_cause.items()]
        absent = [i for i in lost if i not in corrupt_ids]
        # an id that never answered is the config's mistake only on a bus that lost nothing
        clean = not (retried or corrupt_seen or heard_late)
        numbers = {i: r.data[0] | r.data[1] << 8 for i, r in found.items()}
        wrong = [f"{self._joint(i)} is a {model_name(numbers[i])} ({numbers[i]}), the config "
                 f"says {m.name} ({m.number})" for i, m in zip(self.ids, self.models)
                 if i in numbers and numbers[i] != m.number]
        if absent and not clean:
            trouble.append(f"no status from {self._joints(absent)} after {attempts} pings "
                           f"and {attempts} broadcast pings, on a bus that also lost or "
                           f"corrupted {retried + corrupt_seen} other status(es)")
        mismatch = list(wrong)
        if absent and clean:
            if found:
                mismatch.insert(0, f"no reply from {self._joints(absent)} (to {attempts} "
                                "pings each, nor to a broadcast ping)")
            else:
                mismatch.insert(0, f"no servo answers at all ({attempts} pings of each id "
                                f"and {attempts} broadcast pings): check the power, the "
                                "cable, the port and the baud")
        if mismatch:
            also = f" (and the bus: {'; '.join(trouble)})" if trouble else ""
            raise BackendError(f"servo chain does not match the robot config: "
                               f"{'; '.join(mismatch)}{also}", key="port",
                               value=f"{self.port_label} at {self.baud} baud",
                               expected="every configured id answering with its model "
                               "(trajgen scan --port ... lists what is there)")
        if trouble:
            raise BusFault(f"bus fault at open: {'; '.join(trouble)}", key="port",
                           value=f"{self.port_label} at {self.baud} baud",
                           expected="a bus whose statuses come through (check the cable, "
                           "its termination and the baud; trajgen scan --port ...)")
        alerted = [i for i in self.ids if found[i].error & ALERT]
        if alerted:
            raise BusFault(f"servo in hardware error at open: {self._hardware_errors(alerted)}"
                           " (the servo keeps it until rebooted: remove the cause, then "
                           "power-cycle it)", key="port", value=self.port_label)
        self.firmware = {i: found[i].data[2] for i in self.ids}
        capable = all(m.fast_read_firmware is not None and
                      self.firmware[i] >= m.fast_read_firmware
                      for i, m in zip(self.ids, self.models))
        if self.fast_read_setting == "on" and not capable:
            old = [self._joint(i) for i, m in zip(self.ids, self.models)
                   if m.fast_read_firmware is None or self.firmware[i] < m.fast_read_firmware]
            raise BackendError(f"Fast Sync Read asked for but not supported by {', '.join(old)}",
                               key="fast_read", value="on", expected="auto or off")
        self.fast_read = reads_fast(self.models, self.fast_read_setting,
                                    [self.firmware[i] for i in self.ids])

    def _hardware_errors(self, alerted: list[int]) -> str:
        """'elbow (id 4): overload (0x20); ...' from each servo's Hardware Error Status."""
        parts = []
        for dxl_id in alerted:
            outcome = transact(lambda: self.ph.read1ByteTxRx(self.port, dxl_id,
                                                             HARDWARE_ERROR.address),
                               self._attempts())
            if not outcome.answered:
                parts.append(f"{self._joint(dxl_id)}: alert, Hardware Error Status unreadable "
                             f"({outcome.cause()} after {outcome.attempts} attempts)")
                continue
            self.counters["hardware_errors"] += 1
            parts.append(f"{self._joint(dxl_id)}: {decode_hardware_error(outcome.value)}")
        return "; ".join(parts)

    # -- open: the configuration -----------------------------------------------------
    def _txrx(self, dxl_id: int, what: str, call) -> Outcome:
        """One transaction with the retries; a BusFault naming the joint, ``what`` and
        the cause when no intact status came."""
        outcome = transact(call, self._attempts())
        if not outcome.answered:
            raise BusFault(f"bus fault at open: {self._joint(dxl_id)}: {what} failed: "
                           f"{outcome.cause()} after {outcome.attempts} attempts", key="port",
                           value=self.port_label)
        return outcome

    def _write_item(self, dxl_id: int, name: str, value: int,
                    only_if_different: bool = False) -> None:
        """Write control-table item ``name`` of one servo, with retries: a BusFault when
        no status comes, a BackendError naming the joint and the item when the servo
        refuses the value."""
        ph, port = self.ph, self.port
        address, size = CONTROL_TABLE[name]
        raw = value & (1 << 8 * size) - 1
        if only_if_different:
            reader = {1: ph.read1ByteTxRx, 2: ph.read2ByteTxRx, 4: ph.read4ByteTxRx}[size]
            current = self._txrx(dxl_id, f"reading {name} ({address})",
                                 lambda: reader(port, dxl_id, address))
            if not current.refused and current.value == raw:
                return
        writer = {1: ph.write1ByteTxRx, 2: ph.write2ByteTxRx, 4: ph.write4ByteTxRx}[size]
        outcome = self._txrx(dxl_id, f"writing {name} ({address})",
                             lambda: (None, *writer(port, dxl_id, address, raw)))
        if outcome.refused:
            raise BackendError(f"{self._joint(dxl_id)}: the servo refused {name} ({address}) "
                               f"= {value}: {status_error_name(outcome.error)}",
                               key="port", value=self.port_label)

    def _reply_to_everything(self, dxl_id: int) -> None:
        """Status Return Level 2, so every write of the open and the stop is acknowledged.

        A servo left at 0 (ping only) or 1 (reads only) by another program would make the
        first write look lost.  It is a RAM item: set here without a status, read back
        (each attempt: write, then read back), and it lasts until the servo's next power
        cycle."""
        ph, port = self.ph, self.port
        address = STATUS_RETURN_LEVEL.address

        def read():
            return ph.read1ByteTxRx(port, dxl_id, address)

        # a probe only: at level 0 a read is never answered, and any failure here leads
        # to the set-and-read-back below, which has the retries
        level = transact(read, 1)
        if level.answered and level.value == REPLY_TO_ALL:
            return

        def set_and_read():
            ph.write1ByteTxOnly(port, dxl_id, address, REPLY_TO_ALL)
            # Whether that write is acknowledged (at the level before or after it) is not
            # settled; discard any status it drew, so the read back gets its own.
            time.sleep(0.005)
            port.ser.reset_input_buffer()
            value, result, error = read()
            if result == sdk.COMM_SUCCESS and value != REPLY_TO_ALL:
                result = sdk.COMM_RX_FAIL       # not set: another attempt
            return value, result, error

        outcome = transact(set_and_read, self._attempts())
        if not outcome.answered:
            cause = ("it reads back Status Return Level "
                     f"{outcome.value}" if outcome.result == sdk.COMM_RX_FAIL
                     else f"{outcome.cause()}")
            raise BusFault(f"bus fault at open: {self._joint(dxl_id)}: Status Return Level "
                           f"could not be set to 2 after {outcome.attempts} attempts: {cause}",
                           key="port", value=self.port_label)

    def _configure(self) -> None:
        """Every servo's items with torque off, then the turn check of the multi-turn
        joints."""
        w = self._write_item
        for dxl_id in self.ids:
            self._reply_to_everything(dxl_id)
        # which servos hold now (an open cut short gives them their torque back)
        got, _, _ = self._group_read(TORQUE_ENABLE, self.ids)
        self._had_torque = {i for i, r in got.items() if r.data[:1] == b"\x01"}
        self._read_feedforward_gains()
        for k, dxl_id in enumerate(self.ids):
            self._disabled.append(dxl_id)          # counted before it is sent, as below
            w(dxl_id, "Torque Enable", 0)
            w(dxl_id, "Bus Watchdog", 0)                       # clears a watchdog error
            w(dxl_id, "Operating Mode", MODE_NUMBERS[self.modes[k]], only_if_different=True)
            w(dxl_id, "Return Delay Time", self.return_delay, only_if_different=True)
            if not self.multi_turn[k]:
                w(dxl_id, "Max Position Limit", int(self.tick_hi[k]), only_if_different=True)
                w(dxl_id, "Min Position Limit", int(self.tick_lo[k]), only_if_different=True)
            if self.goal_current[k] is not None:
                w(dxl_id, "Goal Current", self.goal_current[k])
            w(dxl_id, "Profile Acceleration", self.profile_acceleration)
            w(dxl_id, "Profile Velocity", self.profile_velocity)
        self._check_turns()

    def _read_feedforward_gains(self) -> None:
        """Feedforward 2nd Gain (88) and 1st Gain (90) of every servo, in one Sync Read
        of the 4 bytes from 88, into :attr:`feedforward_gains`; a BusFault when a servo
        does not answer after the retries (the feed-forward law needs them)."""
        got, missing, _ = self._group_read(FEEDFORWARD_GAINS, self.ids)
        if missing:
            raise BusFault("bus fault at open: reading Feedforward 2nd/1st Gain (88, 90) "
                           "failed: " + "; ".join(f"{why} from {self._joint(i)} after "
                                                   f"{1 + self.retries} attempts"
                                                   for i, why in missing.items()),
                           key="port", value=self.port_label)
        self.feedforward_gains = np.array(
            [[int.from_bytes(got[i].data[0:2], "little"),
              int.from_bytes(got[i].data[2:4], "little")] for i in self.ids], dtype=int)

    def _check_turns(self) -> None:
        """Refuse (a BackendError, exit 2, before any torque) a multi-turn joint whose
        Present Position is half a turn or more outside its range: the config's offset
        and the servo's turn count disagree by whole turns, as after a power cycle."""
        address = PRESENT_POSITION.address
        for k, dxl_id in enumerate(self.ids):
            if not self.multi_turn[k]:
                continue
            outcome = self._txrx(dxl_id, f"reading Present Position ({address})",
                                 lambda: self.ph.read4ByteTxRx(self.port, dxl_id, address))
            if outcome.refused or outcome.value is None:
                raise BackendError(f"{self._joint(dxl_id)}: the servo refused reading "
                                   f"Present Position ({address}): "
                                   f"{status_error_name(outcome.error)}",
                                   key="port", value=self.port_label)
            ticks = int(outcome.value)
            ticks -= (ticks >> 31 & 1) << 32                    # signed 4 bytes
            q = float(self.ticks.to_radians([ticks])[0])
            lo, hi = float(self.lower[k]), float(self.upper[k])
            off = q - min(max(q, lo), hi)
            if abs(off) < math.pi:
                continue
            turns = int(math.floor(off / (2 * math.pi) + 0.5))
            i = self.indices[k]
            offset = int(self.ticks.offset[k] + self.ticks.direction[k] * turns * TICKS_PER_REV)
            raise BackendError(
                f"{self._joint(dxl_id)} reads {q:.3f} rad (tick {ticks}), {turns:+d} "
                f"turn(s) from its range [{lo:g}, {hi:g}] rad: a power-cycled servo in "
                f"{self.modes[k]} mode forgets its turn count; nothing was moved",
                file=self.source, key=f"joints[{i}].servo.offset",
                value=int(self.ticks.offset[k]),
                expected=f"the servo re-homed ({-turns:+d} turn(s)), or offset = {offset} "
                "if it really is there")

    def _setup_groups(self) -> None:
        self.writer = sdk.GroupSyncWrite(self.port, self.ph, *GOAL_POSITION)
        for dxl_id in self.ids:
            self.writer.addParam(dxl_id, bytes(GOAL_POSITION.size))
        self.reader = sdk.GroupSyncRead(self.port, self.ph, *PRESENT_POSITION)
        for dxl_id in self.ids:
            self.reader.addParam(dxl_id)
        self._index = {dxl_id: k for k, dxl_id in enumerate(self.ids)}
        self._offset = self.ticks.offset.tolist()
        self._direction = self.ticks.direction.tolist()

    # -- reading ---------------------------------------------------------------------
    def _receive(self, want: list[int], length: int, fast: bool, got: Readings,
                 why: dict[int, str]) -> None:
        """Collect the statuses of ``want`` into ``got`` (id -> Reply) until all came
        or the SDK's timeout; ``why`` (id -> reason) records corrupt ones.  The SDK reads
        each packet off the port; :mod:`~trajgen.backends.dynamixel.status` says what it
        is.  A whole packet of another request's size (STALE: a status that came after an
        earlier read's timeout) is skipped and the wait goes on for this one's: its bytes
        cut at this request's steps would be read as positions."""
        ph, port, counters = self.ph, self.port, self._counters
        if fast:
            while True:
                rx, result = ph.rxPacket(port, True)
                self._parsed += len(rx)
                if result != sdk.COMM_SUCCESS and not rx:
                    break
                split = split_fast_status(rx, len(want), length,
                                          crc_checked=result == sdk.COMM_SUCCESS)
                if split.verdict is Verdict.STALE:
                    counters["stale"] += 1
                    continue
                if split.verdict is Verdict.CORRUPT:
                    counters["crc_errors"] += 1
                    if split.corrupt_id is not None:
                        why.setdefault(split.corrupt_id, "corrupt status (CRC)")
                # INTACT: every segment; cut short or corrupt: those proven by their CRC
                for reply in split.replies:
                    if reply.id in want:
                        got.setdefault(reply.id, reply)
                break
            port.is_using = False
            return
        pending = set(want) - set(got)
        while pending:
            rx, result = ph.rxPacket(port, False)
            if result == sdk.COMM_SUCCESS:
                status = parse_status(rx, length, crc_checked=True)
            elif result == sdk.COMM_RX_CORRUPT and rx:
                status = parse_status(rx, length)
            else:
                break
            self._parsed += len(rx)
            if status.verdict is Verdict.INTACT:
                if status.id in pending:
                    pending.discard(status.id)
                    got[status.id] = status.reply
            elif status.verdict is Verdict.STALE:
                counters["stale"] += 1
            else:
                if status.id in pending:
                    why[status.id] = "corrupt status (CRC)"
                counters["crc_errors"] += 1
                if port.packet_timeout == 0:   # the SDK marks an expired timeout so
                    break
        port.is_using = False

    def _group_read(self, item: Item, ids: list[int]
                    ) -> tuple[Readings, dict[int, str], tuple[int, float] | None]:
        """Read control-table ``item`` from ``ids`` with retries: (got, missing, stall)
        where got maps id -> Reply, missing id -> reason for the ids without a
        clean status, and stall is (first late id, seconds) for a read slower than
        ``stall_ms``, else None."""
        ph, port, counters = self.ph, self.port, self._counters
        address, length = item
        got: Readings = {}
        why: dict[int, str] = {}
        fast = self.fast_read
        t0 = time.monotonic()
        for attempt in range(1 + self.retries):
            want = [i for i in ids if i not in got or got[i].error & ERROR_NUMBER]
            if not want:
                break
            if attempt:
                counters["retries"] += 1
            for i in want:
                got.pop(i, None)
            before = port.bytes_in
            self._parsed = 0
            # when the last status byte is due on the wire (behind a Sync Write still
            # going out): the port sleeps until shortly before, then spins
            now = time.monotonic()
            port.spin_from = (max(now, self._write_done) - port.SPIN_S / 2
                              + self.budget.read_ms(fast, length) * 1e-3)
            if item == PRESENT_POSITION and len(want) == len(ids) and ids is self.ids:
                result = (self.reader.fastSyncReadTxPacket() if fast
                          else self.reader.txPacket())
            else:
                result = ph.syncReadTx(port, address, length, want, len(want), fast)
            if result != sdk.COMM_SUCCESS:
                port.is_using = False
                return got, {i: f"port write failed ({ph.getTxRxResult(result)})"
                             for i in want}, None
            corrupt: dict[int, str] = {}
            self._receive(want, length, fast, got, corrupt)
            why.update(corrupt)
            counters["noise_bytes"] += max(0, port.bytes_in - before - self._parsed)
            lost = [i for i in want if i not in got]
            # a drop is a status packet that never came: one per servo, or the one
            # combined packet of a Fast Sync Read that brought nothing; a status that came
            # with a bad CRC is a crc_error, not also a drop
            never = [i for i in lost if i not in corrupt]
            counters["drops"] += (1 if fast and never and len(never) == len(want)
                                  else len(never))
            for i in want:
                if i not in got:
                    why.setdefault(i, "no status")
                elif got[i].error & ERROR_NUMBER:
                    counters["status_errors"] += 1
                    why[i] = status_error_name(got[i].error)
        missing = {i: why.get(i, "no status") for i in ids
                   if i not in got or got[i].error & ERROR_NUMBER}
        elapsed = self._read_s = time.monotonic() - t0
        stall = None
        if elapsed > self.stall_s:
            stall = ((list(missing) or ids)[0], elapsed)
        return got, missing, stall

    def _hardware_fault(self, alerted: list[int]) -> str:
        return "hardware error: " + self._hardware_errors(alerted)

    def _read_now(self) -> str:
        """Read Present Position into ``self.last``; '' or a fault reason."""
        self.counters["reads"] += 1
        self._read_s = 0.0
        try:
            got, missing, stall = self._group_read(PRESENT_POSITION, self.ids)
        except PORT_ERRORS as exc:
            self.last[:] = np.nan
            return f"serial port lost{self.on_bus}: {exc}"
        last = self.last
        alerted = []
        for dxl_id, (_, error, data) in got.items():
            if len(data) == POSITION_BYTES:
                k = self._index[dxl_id]
                ticks = int.from_bytes(data, "little", signed=True)
                last[k] = (ticks - self._offset[k]) * self._direction[k] * RAD_PER_TICK
            if error & ALERT:
                alerted.append(dxl_id)
        for dxl_id in missing:
            last[self._index[dxl_id]] = np.nan
        if stall is not None:
            self.counters["stalls"] += 1
            dxl_id, dt = stall
            what = f"no status from {self._joint(dxl_id)}" if missing else \
                f"the read of Present Position{self.on_bus}"
            return (f"bus stall: {what} for {dt * 1e3:.0f} ms (limit {self.stall_s * 1e3:.0f} "
                    f"ms, {1 + self.retries} attempts)")
        if missing:
            attempts = 1 + self.retries
            by_reason: dict[str, list[int]] = {}
            for dxl_id, reason in missing.items():
                by_reason.setdefault(reason, []).append(dxl_id)
            return "; ".join(f"{reason} from {self._joints(ids)} after {attempts} attempts "
                             f"({self._read_s * 1e3:.0f} ms)" for reason, ids in by_reason.items())
        if alerted:
            return self._hardware_fault(alerted)
        return ""

    def _check_health(self) -> str:
        try:
            got, missing, _ = self._group_read(BUS_WATCHDOG, self.ids)
        except PORT_ERRORS as exc:
            return f"serial port lost{self.on_bus}: {exc}"
        if missing:
            return "; ".join(f"{reason} from {self._joint(i)} (Bus Watchdog read)"
                             for i, reason in missing.items())
        expired = [i for i, r in got.items() if r.data and r.data[0] == 0xFF]
        if expired:
            return (f"bus watchdog expired on {self._joints(expired)}: the servo stopped and "
                    "refuses goals")
        alerted = [i for i, r in got.items() if r.error & ALERT]
        return self._hardware_fault(alerted) if alerted else ""

    def read_positions(self, health: bool) -> str:
        """One tick's read: Present Position into :attr:`last` and, when ``health``, the
        Bus Watchdog; '' or the fault.  :attr:`slow_read` is then the read's duration
        when it needed retries and overran the control period (the tick is late), else
        0."""
        retries = self._counters["retries"]
        reason = self._read_now()
        self.slow_read = self._read_s if (self._read_s > self.period and
                                          self._counters["retries"] > retries) else 0.0
        if not reason and health:
            reason = self._check_health()
        return reason

    def health(self) -> str:
        """The Bus Watchdog read alone (a tick without a position read): '' or the fault."""
        self.slow_read = 0.0
        return self._check_health()

    # -- writing ---------------------------------------------------------------------
    def check_ticks(self, positions: np.ndarray) -> tuple[np.ndarray, str]:
        """Goal ticks (n,) of ``positions`` (n,) rad, and '' or the fault of the first one
        outside its joint's ticks (never clipped)."""
        ticks = self.ticks.to_ticks(positions)
        bad = (ticks < self.tick_lo) | (ticks > self.tick_hi)
        if not bad.any():
            return ticks, ""
        j = int(np.argmax(bad))
        return ticks, (f"setpoint {float(positions[j]):.4f} rad of "
                       f"{self._joint(self.ids[j])} is tick {int(ticks[j])}, outside "
                       f"{int(self.tick_lo[j])}..{int(self.tick_hi[j])}")

    def write_ticks(self, ticks: np.ndarray) -> str:
        """One Sync Write of Goal Position ``ticks`` (n,) (checked by
        :meth:`check_ticks`): '' or the fault."""
        self._held = ticks
        data = self.writer.data_dict
        for dxl_id, value in zip(self.ids, ticks.tolist()):
            data[dxl_id] = (value & 0xFFFFFFFF).to_bytes(4, "little")
        self.writer.is_param_changed = True
        try:
            if not self._armed:
                self._arm_watchdog()
            result = self.writer.txPacket()
            self._write_done = time.monotonic() + self._write_s
        except PORT_ERRORS as exc:
            return f"serial port lost{self.on_bus}: {exc}"
        if result != sdk.COMM_SUCCESS:
            self.port.is_using = False
            return f"Sync Write failed{self.on_bus}: {self.ph.getTxRxResult(result)}"
        self._counters["writes"] += 1
        return ""

    @property
    def held_ticks(self) -> np.ndarray | None:
        """The goal ticks (n,) the servos hold: the last written, else the Goal Position
        read at open; None before."""
        return self._held

    def torque_fraction(self) -> np.ndarray:
        """(n,): the share of its full (stall) torque each servo can give: Goal Current /
        Current Limit in current-based position mode (the e-manual: Goal Current limits
        the current there), 1 elsewhere."""
        out = np.ones(len(self.ids))
        for k, current in enumerate(self.goal_current):
            limit = self.models[k].current_limit
            if self.modes[k] == "current_position" and current is not None and limit:
                out[k] = min(1.0, current / limit)
        return out

    # -- teaching by hand --------------------------------------------------------------
    def compliant(self, k: int) -> bool:
        """Whether joint ``k`` of this link is held compliantly while taught: current-based
        position at a Goal Current of at most COMPLIANT_CURRENT_FRACTION of its model's
        Current Limit."""
        limit = self.models[k].current_limit
        return (self.modes[k] == "current_position" and self.goal_current[k] is not None
                and limit is not None
                and self.goal_current[k] <= COMPLIANT_CURRENT_FRACTION * limit)

    def release(self, ks: Sequence[int]) -> CycleResult:
        """Torque Enable 0 at the servos of this bus's joints ``ks`` (indices into this
        link's joints), each confirmed by its status, with the retries; a
        ``current_position`` joint with a low Goal Current (at most
        COMPLIANT_CURRENT_FRACTION of its model's Current Limit) keeps its torque: that
        is the compliant hold the config asks for, which a hand overpowers; one with a
        higher Goal Current would hold stiff, so it is released like the others.  The
        servos released are remembered for :meth:`hold_present`."""
        ids = [self.ids[k] for k in ks if not self.compliant(k)]
        self._released = sorted(set(self._released) | set(ids))
        try:
            failed = self._set_torque(ids, 0)
        except PORT_ERRORS as exc:
            return fault(f"torque off failed, serial port lost{self.on_bus}: {exc}")
        return fault(failed) if failed else OK

    def hold_present(self) -> CycleResult:
        """Hold the pose the arm is in at every servo that answers (:meth:`_hold`): each
        servo not held is tried again until HOLD_PATIENCE_S has passed (a bus out for a
        moment, as after the fault that ended teaching, still gets the arm held), then
        the Bus Watchdog is armed again at those that hold.  A servo that never answers,
        whose present position stays outside its joint's ticks, or whose goal does not
        take keeps its torque as it was (off where released: never a jump to another
        pose); the fault names each with its reason and the servos that do hold."""
        deadline = time.monotonic() + HOLD_PATIENCE_S
        pending = list(self.ids)
        holding: list[int] = []
        while True:
            not_held, lost = self._hold(pending)
            holding += [i for i in pending if i not in not_held]
            pending = [i for i in pending if i in not_held]
            if not pending or lost or time.monotonic() > deadline:
                break
            time.sleep(HOLD_RETRY_S)
        if self.watchdog and holding and not lost:
            try:
                self._arm_watchdog(sorted(holding))
            except PORT_ERRORS:
                pass                      # the goals hold; only the watchdog is not armed
        self._released = [i for i in self._released if i in not_held]
        return fault(self._not_held(not_held, holding)) if not_held else OK

    def _not_held(self, not_held: dict[int, str], holding: list[int]) -> str:
        """'torque not restored at elbow (id 4): why (holding the present pose: ...)'."""
        by_reason: dict[str, list[int]] = {}
        for dxl_id in self.ids:
            if dxl_id in not_held:
                by_reason.setdefault(not_held[dxl_id], []).append(dxl_id)
        said = "; ".join(f"{self._joints(ids)}: {why}" for why, ids in by_reason.items())
        others = (f" (holding the present pose: {self._joints(sorted(holding))})" if holding
                  else " (no servo of this bus holds)")
        return f"torque not restored at {said}{others}"

    def _hold(self, ids: list[int]) -> tuple[dict[int, str], bool]:
        """One try of the hold at ``ids``: read Present Position, clear any Bus Watchdog
        error (it makes goals read-only), Sync Write the present position as Goal
        Position, read it back, Torque Enable 1 and read that back.  (id -> why, for each
        servo not held; whether the port was lost)."""
        not_held: dict[int, str] = {}
        goals: dict[int, int] = {}
        try:
            got, missing, _ = self._group_read(PRESENT_POSITION, ids)
            for dxl_id, why in missing.items():
                not_held[dxl_id] = f"{why} (Present Position read)"
            for dxl_id in ids:
                if dxl_id in not_held:
                    continue
                k = self._index[dxl_id]
                if len(got[dxl_id].data) != POSITION_BYTES:
                    not_held[dxl_id] = "a short status (Present Position read)"
                    continue
                # Goal and Present Position count the same ticks
                goal = int.from_bytes(got[dxl_id].data, "little", signed=True)
                if not self.tick_lo[k] <= goal <= self.tick_hi[k]:
                    q = (goal - self._offset[k]) * self._direction[k] * RAD_PER_TICK
                    not_held[dxl_id] = (f"present position {q:.4f} rad is tick {goal}, outside "
                                        f"{int(self.tick_lo[k])}..{int(self.tick_hi[k])}: move "
                                        "the joint back within its limits")
                    continue
                goals[dxl_id] = goal
            if not goals:
                return not_held, False
            if self.watchdog:
                self._sync_write(BUS_WATCHDOG, dict.fromkeys(goals, 0))
            self._sync_write(GOAL_POSITION, goals)
            back, lost, _ = self._group_read(GOAL_POSITION, list(goals))
            for dxl_id in goals:
                if dxl_id in lost:
                    not_held[dxl_id] = f"Goal Position = present not confirmed: {lost[dxl_id]}"
                elif int.from_bytes(back[dxl_id].data, "little", signed=True) != goals[dxl_id]:
                    not_held[dxl_id] = "Goal Position = present did not take"
            confirmed = [i for i in goals if i not in not_held]
            failed = self._torque_writes(confirmed, 1)
            not_held.update({i: f"Torque Enable 1 not confirmed: {why}"
                             for i, why in failed.items()})
            asked = [i for i in confirmed if i not in failed]
            on, lost, _ = self._group_read(TORQUE_ENABLE, asked)
            for dxl_id in asked:
                if dxl_id in lost:
                    not_held[dxl_id] = f"Torque Enable not read back: {lost[dxl_id]}"
                elif not on[dxl_id].data or on[dxl_id].data[0] != 1:
                    not_held[dxl_id] = ("Torque Enable reads 0 after it was set (a hardware "
                                        "error shutdown?)")
        except PORT_ERRORS as exc:
            why = f"serial port lost{self.on_bus}: {' '.join(str(exc).split())}"
            return {i: not_held.get(i, why) for i in ids}, True
        if self._held is not None:
            held = np.array(self._held, dtype=np.int64)
            for dxl_id, goal in goals.items():
                if dxl_id not in not_held:
                    held[self._index[dxl_id]] = goal
            self._held = held
        return not_held, False

    def _sync_write(self, item: Item, values: dict[int, int]) -> None:
        """One Sync Write of control-table ``item`` to the servos of ``values`` (id ->
        value; no status comes back); OSError when the port is lost."""
        address, size = item
        group = sdk.GroupSyncWrite(self.port, self.ph, address, size)
        for dxl_id, value in values.items():
            group.addParam(dxl_id, list((value & (1 << 8 * size) - 1).to_bytes(size, "little")))
        if group.txPacket() != sdk.COMM_SUCCESS:
            self.port.is_using = False

    def _torque_writes(self, ids: Sequence[int], value: int) -> dict[int, str]:
        """Torque Enable ``value`` at ``ids``, one acknowledged write each with the
        retries: id -> the cause, for each servo that did not confirm it."""
        ph, port, address = self.ph, self.port, TORQUE_ENABLE.address
        failed = {}
        for dxl_id in ids:
            outcome = transact(lambda: (None, *ph.write1ByteTxRx(port, dxl_id, address, value)),
                               self._attempts())
            if not outcome.answered or outcome.refused:
                failed[dxl_id] = f"{outcome.cause()} after {outcome.attempts} attempts"
        return failed

    def _set_torque(self, ids: Sequence[int], value: int) -> str:
        """Torque Enable ``value`` at ``ids`` (:meth:`_torque_writes`): '' or what was not
        confirmed."""
        failed = self._torque_writes(ids, value)
        return (f"Torque Enable {value} not confirmed at "
                f"{'; '.join(f'{self._joint(i)}: {why}' for i, why in failed.items())}"
                if failed else "")

    def _arm_watchdog(self, ids: list[int] | None = None) -> None:
        """Bus Watchdog on at every servo (or ``ids``) with one Sync Write (98, 1 byte),
        just before the first goal: armed at open, it would fire while the streamer plans."""
        arm = sdk.GroupSyncWrite(self.port, self.ph, *BUS_WATCHDOG)
        for dxl_id in self.ids if ids is None else ids:
            arm.addParam(dxl_id, [self.watchdog])
        arm.txPacket()
        self._armed = True

    def stop_after_aborted_open(self) -> CycleResult | None:
        """The stop :meth:`open` applied to the servos it had given torque when it did not
        finish (it stops them itself, before it releases the port)."""
        stopped, self._stop_after_open = self._stop_after_open, None
        return stopped

    def stop(self, policy: str | None = None) -> CycleResult:
        """The stop policy at every servo (see the module docstring); after an open that
        did not finish, the result of the stop it applied to the servos it had given
        torque (none: OK)."""
        if self.port is None:
            stopped, self._stop_after_open = self._stop_after_open, None
            return stopped or OK
        try:
            return self._stop_servos(policy or self.stop_policy, self.ids)
        except PORT_ERRORS as exc:
            return fault(f"torque off failed, serial port lost{self.on_bus}: {exc}")

    def _stop_servos(self, policy: str, ids: list[int]) -> CycleResult:
        """``hold``: the Bus Watchdog armed at ``ids`` if the stream never did, so they
        stop by themselves once the host is silent; ``torque_off``: Torque Enable 0 by
        broadcast, read back at ``ids``, with the retries."""
        ph, port = self.ph, self.port
        if policy == "hold":
            if not self._armed:
                self._arm_watchdog(ids)
            return OK
        unconfirmed: list[int] = []
        on: list[int] = []
        for _ in range(self._attempts()):
            ph.write1ByteTxOnly(port, sdk.BROADCAST_ID, TORQUE_ENABLE.address, 0)
            got, _, _ = self._group_read(TORQUE_ENABLE, ids)
            on = [i for i, r in got.items() if r.data and r.data[0]]
            unconfirmed = [i for i in ids if i not in got]
            if not on and not unconfirmed:
                return OK
        if on:
            return fault(f"torque still on at {self._joints(on)}")
        # unreachable servos: said, not hidden (their own watchdog stops them)
        return fault(f"torque off unconfirmed at {self._joints(unconfirmed)} (no status after "
                     f"{self._attempts()} attempts)")
