"""Streaming a live trajectory: a background thread that sends one setpoint per tick.

:class:`LiveStreamer` drives an open backend at its fixed rate from a
:class:`~trajgen.live.LiveTrajectory` that other threads change meanwhile (``move_to``,
``replace``, ``append``, ``follow``, ``stop``).  Tick k is due at ``t0 + k / rate`` on the
monotonic clock (``realtime``: a tick found more than one period late is counted and
skipped, never bursted) or, on the ``lockstep`` clock, whenever the caller lets the clock
advance (:meth:`LiveStreamer.advance`, the ``wait`` command): time moves only when told,
so tick numbers are deterministic.

Every setpoint passes the guards of :class:`~trajgen.stream.Streamer` (reused, not
copied): inside the joint limits, within one tick's step budget of the last one sent
(``gap`` budgets after ``gap - 1`` skipped ticks, and no gap longer than ``max_gap_s``),
and within its acceleration budget of the two before (their divided second difference
at the ticks sent, :meth:`~trajgen.stream.Streamer.acceleration_breach`; the live plans
are C1 and within max_acceleration, so only a bug trips it).
While the commanded state moves, each joint's |measured - commanded| must stay within its
path tolerance; when it comes to rest (log phase SETTLE) the arm must arrive within the
goal tolerance within ``goal_time`` (then phase REST).  A breach, a backend fault or an
exception is a fault: the stream ends at that tick and the backend's stop policy is
applied.  The tick log grows as the session goes and is written incrementally
(:class:`~trajgen.log.LogWriter`), with every switch, refusal and stop in its events.

:func:`live` is the context manager of the Python API (:class:`Arm`).
"""

from __future__ import annotations

import contextlib
import math
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import numpy as np
import numpy.typing as npt

from trajgen.backends.base import Backend, Status
from trajgen.errors import InputError, TrajgenError
from trajgen.log import (FAULT, LATE, MOTION, REST, SETTLE, SKIPPED, LiveLog, LogWriter,
                         in_tick_order)
from trajgen.realtime import (NORMAL, Scheduling, ceiling, frozen_heap, permitted,
                              realtime_priority)
from trajgen.robot import Robot
from trajgen.stream import StopSignals, StreamResult, StreamStats, Streamer, wait_until

#: ticks between two flushes of the incremental log (0.1 s at 500 Hz)
FLUSH_EVERY = 50
#: the longest a session may take to come to rest once asked to end (s)
REST_TIMEOUT_S = 30.0
#: the longest a realtime session waits for its planning process to start before its
#: first tick (s): its start (an interpreter and the imports, 0.2-0.4 s of one CPU here)
#: then takes no CPU from the stream; past it, changes are planned in the session's
#: process until it is ready
PLANNER_START_WAIT_S = 2.0


class StreamFault(TrajgenError):
    """The live stream has stopped (a fault: a guard, a tolerance, the backend); further
    changes are refused.  ``reason`` is the fault's one line."""

    exit_code = 1

    def __init__(self, reason: str):
        super().__init__(f"the live stream stopped: {reason}")
        self.reason = reason


@dataclass(frozen=True)
class ArmState:
    """What :meth:`Arm.state` returns: the latest tick's commanded and measured state.

    tick       the last tick streamed (-1 before the first)
    time       s, ``tick / rate``
    commanded  (J,) rad; velocity (J,) rad/s, acceleration (J,) rad/s^2: commanded
    measured   (J,) rad (NaN before the first read)
    moving     the commanded state is not at rest (or a plan is still ahead)
    """

    tick: int
    time: float
    commanded: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    measured: np.ndarray
    moving: bool


class LiveStreamer:
    """The background thread streaming ``trajectory`` to an open ``backend``.

    backend       an open :class:`~trajgen.backends.base.Backend` (rate and clock from it)
    robot         the robot whose limits and tolerances guard every setpoint
    trajectory    a :class:`~trajgen.live.LiveTrajectory` at the backend's rate
    log_path      .csv or .npz, written as the session goes (None: kept in memory only)
    flush_every   ticks between two appends to the log file
    step_margin, max_gap_s, path_tolerance, goal_tolerance, goal_time, late_tolerance,
    spin_s        as for :class:`~trajgen.stream.Streamer` (no spin under SCHED_FIFO)
    realtime_priority  on the realtime clock, the thread asks for SCHED_FIFO where the
                  backend allows it (:attr:`~trajgen.backends.base.Backend.realtime_scheduling`)
                  and the system permits it (:func:`trajgen.realtime.realtime_priority`);
                  what it got is :attr:`scheduling`
    """

    def __init__(self, backend: Backend, robot: Robot, trajectory, *,
                 log_path: str | Path | None = None, flush_every: int = FLUSH_EVERY,
                 step_margin: float = 0.05, max_gap_s: float = 0.1, path_tolerance=None,
                 goal_tolerance=None, goal_time: float | None = None,
                 late_tolerance: float = 0.25, spin_s: float = 0.001,
                 realtime_priority: bool = True):
        self.checks = Streamer(backend, robot, step_margin=step_margin, max_gap_s=max_gap_s,
                               path_tolerance=path_tolerance, goal_tolerance=goal_tolerance,
                               goal_time=goal_time, late_tolerance=late_tolerance,
                               spin_s=spin_s, move_to_start=False)
        self.backend = backend
        self.robot = robot
        self.trajectory = trajectory
        self.joint_names = list(robot.joint_names)
        self.rate_hz = backend.rate_hz
        self.period = 1.0 / self.rate_hz
        self.lockstep = backend.clock == "lockstep"
        self.log = LiveLog(self.joint_names, self.rate_hz)
        self.writer = None if log_path is None else LogWriter(log_path, self.log)
        self.flush_every = max(1, int(flush_every))
        self.realtime_priority = bool(realtime_priority)
        #: how the streaming thread is scheduled (:class:`~trajgen.realtime.Scheduling`),
        #: set when it starts
        self.scheduling: Scheduling = NORMAL
        self._cond = threading.Condition()
        self._allowed = 0            # lockstep: ticks below this may be streamed
        self._ending = False         # come to rest, then end
        self._abort = False          # end at the next tick
        self.done = 0                # ticks streamed (sent or skipped) so far
        self.finished = False
        self.stopped = "done"
        self.fault: str | None = None
        self.error: BaseException | None = None
        self.signal: int | None = None
        self.result: StreamResult | None = None
        self.goal_error: np.ndarray | None = None
        self.phase = SETTLE
        self._events_seen = 0
        self._t0: float | None = None
        #: (J,) rad: the latest measured pose (NaN before the first read)
        self.measured = np.full(len(self.joint_names), np.nan)
        self._thread = threading.Thread(target=self._run, name="trajgen-live", daemon=True)
        self._heap = contextlib.ExitStack()     # what start() holds until the thread ends

    # -- control from other threads ----------------------------------------------------
    def start(self) -> None:
        # realtime: no full garbage collection of the session's heap between ticks.  The
        # collection before the freeze (tens of ms to seconds in a big process) runs here,
        # before the stream's clock starts, not in the streaming thread's first tick.
        if not self.lockstep:
            self._heap.enter_context(frozen_heap())
        try:
            self._thread.start()
        except BaseException:
            self._heap.close()
            raise

    def now_tick(self) -> int:
        """The tick due now: realtime, from the wall clock (the stream may not have asked
        for its setpoint yet); lockstep, the last one streamed."""
        if self.lockstep or self._t0 is None:
            return self.done - 1
        return int(math.floor((time.perf_counter() - self._t0) * self.rate_hz))

    def advance(self, ticks: int) -> None:
        """Lockstep: let the clock advance ``ticks`` more ticks (no-op in realtime)."""
        with self._cond:
            self._allowed += int(ticks)
            self._cond.notify_all()

    def wait(self, ticks: int, timeout: float | None = None) -> int:
        """Let ``ticks`` more ticks happen (lockstep: advance the clock by them) and block
        until they have been streamed or the stream ended; the ticks streamed so far."""
        with self._cond:
            target = self.done + int(ticks)
            if self.lockstep:
                self._allowed = max(self._allowed, target)
                self._cond.notify_all()
            self._cond.wait_for(lambda: self.done >= target or self.finished, timeout)
            return self.done

    def end(self, *, rest: bool = True, timeout: float | None = None) -> StreamResult:
        """End the session: brake to rest first (``rest``; on the lockstep clock the
        clock then runs freely until the arm settled), else at the next tick; then the
        backend's stop policy.  Blocks until the thread is done; the run's result."""
        if rest and not self.finished and self.fault is None:   # a fault brakes itself
            try:
                if self.trajectory.moving:
                    self.trajectory.stop()
            except TrajgenError:
                pass                          # the stream faulted meanwhile: no brake
        with self._cond:
            if rest:
                self._ending = True
            else:
                self._abort = True
            self._cond.notify_all()
        self._thread.join(timeout)
        if self._thread.is_alive():            # did not come to rest in time: cut it
            with self._cond:
                self._abort = True
                self._cond.notify_all()
            self._thread.join()
        return self.result

    def check(self) -> None:
        """Raise what ended the stream: the thread's exception (itself), or
        :class:`StreamFault`; nothing while it runs."""
        if self.error is not None:
            raise self.error
        if self.fault is not None:
            raise StreamFault(self.fault)

    @property
    def alive(self) -> bool:
        return not self.finished

    def between_ticks(self) -> None:
        """Under SCHED_FIFO on the realtime clock: block until the streaming thread has
        just sent a tick (at most two periods), so that what the calling thread does next
        with the interpreter's lock (a command's checks, reading its plan: a few 0.1 ms)
        is done while the stream sleeps to its next deadline, not when that is due (the
        stream would wait for the lock: late ticks).  Otherwise it returns at once."""
        if self.lockstep or self.finished or not self.scheduling.realtime:
            return
        if threading.current_thread() is self._thread:
            return
        with self._cond:
            k = self.done
            self._cond.wait_for(lambda: self.done != k or self.finished, 2 * self.period)

    def command_priority(self):
        """A context for a command run by another thread of this process while the
        stream runs: under SCHED_FIFO just below the streaming thread's priority when
        that has it (:func:`trajgen.realtime.ceiling`: a preempted thread holding the
        interpreter's lock would hold up the ticks), else nothing changes."""
        sched = self.scheduling
        if not sched.realtime or self.finished:
            return contextlib.nullcontext(False)
        return ceiling(max(1, sched.priority - 1))

    # -- the thread ------------------------------------------------------------------
    def _schedule(self) -> None:
        """On the realtime clock, this thread under SCHED_FIFO where the backend and the
        system allow it (:mod:`trajgen.realtime`: on a busy machine the normal policy
        leaves it waiting for a CPU past its ticks, planning or not)."""
        if self.lockstep:
            self.scheduling = Scheduling("normal", None, "normal scheduling: the lockstep "
                                                         "clock has no deadlines")
        elif not self.realtime_priority:
            self.scheduling = Scheduling("normal", None, "normal scheduling: realtime "
                                                         "priority not asked for")
        elif not getattr(self.backend, "realtime_scheduling", False):
            self.scheduling = Scheduling(
                "normal", None, f"normal scheduling: backend {self.backend.name!r} does "
                                "not take realtime priority (its reads and writes may poll)")
        else:
            self.scheduling = realtime_priority()

    def _run(self) -> None:
        try:
            self._schedule()
            self._loop()
        except BaseException as exc:          # a bug or an unexpected backend exception
            self.error = exc
            self.stopped = "fault"
            self.fault = f"exception in the streaming thread: {type(exc).__name__}: {exc}"
        finally:
            try:
                self._finish()
            finally:
                self._heap.close()                              # thawed (see start)
                with self._cond:
                    self.finished = True
                    self._cond.notify_all()

    def _note_events(self) -> None:
        events = self.trajectory.events
        if self.writer is not None:
            while self._events_seen < len(events):
                self.writer.event(*events[self._events_seen])
                self._events_seen += 1

    def _loop(self) -> None:
        backend, checks, traj, log = self.backend, self.checks, self.trajectory, self.log
        read, write = backend.read, backend.write
        period, lockstep = self.period, self.lockstep
        perf, sleep = time.perf_counter, time.sleep
        # under SCHED_FIFO the sleep ends on time; a spin would hold a CPU from everyone
        spin = 0.0 if self.scheduling.realtime else checks.spin_s
        late_after = checks.late_tolerance * period
        budget = checks.step_budget
        path_tol, goal_tol = checks.path_tolerance, checks.goal_tolerance
        goal_ticks = int(math.ceil(checks.goal_time * self.rate_hz - 1e-9))
        max_gap_ticks = max(1, int(math.floor(checks.max_gap_s / period + 1e-9)))
        rest_ticks = int(REST_TIMEOUT_S * self.rate_hz)
        held = backend.held_setpoint()
        last_q = None if held is None else np.asarray(held, dtype=float)
        # the feed-forward (trajgen.feedforward): each tick's offset from its commanded
        # state, within its slew bound of the last one sent (from what the backend holds)
        ff = getattr(backend, "feedforward", None)
        held_offset = backend.held_offset() if ff is not None else None
        last_offset = (np.zeros(len(self.joint_names)) if held_offset is None
                       else np.asarray(held_offset, dtype=float))
        offset = None
        last = -1                           # the last tick sent (-1: none yet)
        # the last two (tick, setpoint) sent, for the acceleration guard: the session
        # starts at rest at the held setpoint (or at its first setpoint)
        recent = [] if last_q is None else [(-2, last_q), (-1, last_q)]
        settle_from = 0
        ending_from = None
        sent_state = None                   # the State of the last tick sent
        braking = False                     # after a stall fault: braking from it to rest
        lateness = []
        signals = StopSignals.active()
        sent = late = skipped = 0
        t0 = self._t0 = perf()
        k = -1
        while True:
            k += 1
            with self._cond:
                self.done = k
                self._cond.notify_all()
                if lockstep:
                    self._cond.wait_for(lambda: k < self._allowed or self._ending
                                        or self._abort)
                abort, ending = self._abort, self._ending
            if abort:
                break
            if braking and self.phase == REST and not traj.moving:
                break                         # braked to rest after the stall
            if ending:
                if ending_from is None:
                    ending_from = k
                if self.phase == REST and not traj.moving:
                    break
                if k - ending_from > rest_ticks:
                    self._fault(k, f"the arm did not come to rest within {REST_TIMEOUT_S:g} s "
                                "of the end of the session")
                    break
            if signals is not None and signals.signum is not None and self.signal is None:
                self.signal = signals.signum      # the caller brakes and ends the session
            log.row(k)
            log.n = k
            log.scheduled[k] = k * period
            behind = 0.0
            if not lockstep:
                deadline = t0 + k * period
                wait_until(deadline, spin, perf, sleep)
                behind = perf() - deadline
                if behind > period:
                    log.status[k] = SKIPPED
                    log.phase[k] = self.phase
                    skipped += 1
                    continue
            st = traj.setpoint(k)
            q, v = np.asarray(st.position, dtype=float), np.asarray(st.velocity, dtype=float)
            log.commanded[k] = q
            breach = checks._guard_rows(q[None, :], None, k)
            if breach is None and last_q is not None:
                gap = max(1, k - last)
                steps = np.abs(q - last_q)
                over = steps > gap * budget
                if gap > max_gap_ticks:
                    breach = (f"stall: no setpoint sent for {gap * period * 1e3:.0f} ms (limit "
                              f"max_gap {checks.max_gap_s * 1e3:.0f} ms)")
                elif over.any():
                    j = int(np.argmax(steps - gap * budget))
                    breach = (f"step guard: tick {k}: {self.joint_names[j]} step "
                              f"{steps[j]:.4f} rad > budget {gap * budget[j]:.4f} rad "
                              f"(max_velocity {checks.max_velocity[j]:g} rad/s at "
                              f"{self.rate_hz:g} Hz + {checks.step_margin:.0%})")
            if breach is None and recent:
                breach = checks.acceleration_breach(
                    [recent[0][0], recent[1][0], k], np.array([recent[0][1], recent[1][1], q]))
            if breach is None and ff is not None:
                # a torque or a setpoint beyond the servo's: this tick is not sent
                offset, breach = ff.step(q, v, np.asarray(st.acceleration, dtype=float),
                                         last_offset, k)
            if breach is not None:
                if braking or not breach.startswith("stall") or not self._brake_after_stall(
                        k, breach, sent_state):
                    self._fault(k, breach, braking)
                    break
                # resumed from what was sent last as though the stall had not been: the
                # brake starts there at tick k, the guards' history moves with it
                braking, shift = True, k - last
                last += shift
                recent = [(t + shift, r) for t, r in recent]
                continue
            state = read()
            log.measured[k] = state.positions
            self.measured = log.measured[k].copy()
            if state.fault:
                self._fault(k, f"backend fault at tick {k}: {state.fault}", braking)
                break
            err = np.abs(log.measured[k] - q)
            moving = bool(np.any(v != 0.0) or np.any(np.asarray(st.acceleration) != 0.0))
            if moving:
                self.phase = MOTION
            elif self.phase == MOTION:
                self.phase, settle_from = SETTLE, k
            log.phase[k] = self.phase
            if self.phase == SETTLE:
                if (err <= goal_tol).all():
                    self.phase = log.phase[k] = REST           # arrived at this tick
                    self.goal_error = err
                elif k - settle_from >= goal_ticks:
                    j = checks._goal_breach(err)
                    self.goal_error = err
                    self._fault(k, f"goal tolerance: {self.joint_names[j]} {err[j]:.3f} rad off "
                                f"its goal {(k - settle_from) * period:.2f} s after it came to "
                                f"rest (goal_time {checks.goal_time:g} s, tolerance "
                                f"{goal_tol[j]:g} rad)", braking)
                    break
            else:
                over = err > path_tol                          # NaN: not measured
                if over.any():
                    j = int(np.argmax(np.where(over, err - path_tol, -np.inf)))
                    self._fault(k, f"path tolerance: {self.joint_names[j]} {err[j]:.3f} rad "
                                f"off at tick {k} (t={k * period:.2f} s, tolerance "
                                f"{path_tol[j]:g} rad)", braking)
                    break
            result = write(q, v) if offset is None else write(q, v, offset)
            log.actual[k] = perf() - t0
            if offset is not None:
                last_offset = offset
            if not lockstep:
                lateness.append(behind)
                if behind > late_after:
                    log.status[k] = LATE
            if result.status == Status.FAULT:
                self._fault(k, f"backend fault at tick {k}: {result.reason}", braking)
                break
            if result.status:
                log.status[k] = LATE
            late += log.status[k] == LATE
            sent += 1
            last, last_q, sent_state = k, q, st
            recent = [recent[-1] if recent else (k - 1, q), (k, q)]
            log.n = k + 1
            if k % self.flush_every == 0:
                self._note_events()
                if self.writer is not None:
                    self.writer.flush()
        self.stats = self._stats(sent, int(late), skipped, lateness)

    def _fault(self, k: int, reason: str, after: bool = False) -> None:
        """The stream ends at tick ``k`` for ``reason`` (``after``: while braking from an
        earlier fault, which stays the first named)."""
        self.log.status[k] = FAULT
        self.log.phase[k] = self.phase
        self.log.n = k + 1
        self.stopped = "fault"
        self.fault = f"{self.fault}; then, braking: {reason}" if after else reason

    def _brake_after_stall(self, k: int, breach: str, sent) -> bool:
        """A stall is a fault, but the stream can go on: brake from the state sent last
        (the trajectory's :meth:`~trajgen.live.LiveTrajectory.brake_from`, proven, from
        tick ``k``), so the arm comes to rest within its limits instead of stopping dead
        at a stale setpoint.  Whether the brake was taken (else the stream ends here)."""
        brake_from = getattr(self.trajectory, "brake_from", None)
        if brake_from is None or sent is None:
            return False
        from trajgen.live import Refused, State

        start = State(np.asarray(sent.position, dtype=float),
                      np.asarray(sent.velocity, dtype=float),
                      np.asarray(sent.acceleration, dtype=float))
        try:
            brake_from(start, k, f"the stream stopped: {breach}")
        except (Refused, InputError):
            return False
        self.log.status[k] = FAULT            # this tick was not sent: the stall's row
        self.log.phase[k] = self.phase
        self.stopped = "fault"
        self.fault = breach
        return True

    def _stats(self, sent, late, skipped, lateness) -> StreamStats:
        stats = StreamStats(ticks=sent, late=late, skipped=skipped)
        if lateness:
            used = np.asarray(lateness) * 1e6
            stats.lateness_us = {"p50": float(np.percentile(used, 50)),
                                 "p99": float(np.percentile(used, 99)),
                                 "max": float(np.max(used))}
            tail = used[-max(1, int(round(self.rate_hz))):]
            stats.drift_ticks = float(np.median(tail) * 1e-6 / self.period)
        return stats

    def _finish(self) -> None:
        """The stop policy, the log on disk, the result; whatever ended the stream."""
        stats = getattr(self, "stats", None) or StreamStats()
        stopped = self.stopped
        if stopped == "done" and self.signal is not None:
            stopped = "signal"
        result = self.checks._result(stopped, self.fault, stats, self.log, None,
                                     signal=self.signal, goal_error=self.goal_error)
        # None where the trajectory does not know its pieces (a scripted stand-in)
        sent_jerk = getattr(self.trajectory, "sent_jerk", None)
        if sent_jerk is not None:
            result.jerk, result.acceleration_jump = sent_jerk()
        try:
            stop = self.backend.stop()
            if stop.status == Status.FAULT:
                result.add_fault(f"stop failed: {stop.reason}")
        finally:
            # the planning process ends with the stream, whatever ended it
            close = getattr(self.trajectory, "close", None)
            if close is not None:
                close()
            if self.writer is not None:
                try:
                    self._note_events()
                    result.log_path = self.writer.close()
                except OSError as exc:
                    result.add_fault(f"writing the log {self.writer.path} failed: "
                                     f"{exc.strerror or exc}")
            self.result = result


class Arm:
    """The arm of a live session (:func:`live`): changes take effect at their switch tick.

    Positions are (J,) rad in the robot's joint order, or a ``{joint: rad}`` dict.  Each
    change returns the :class:`~trajgen.live.Switch` (its tick, whether it was delayed,
    its duration) or raises :class:`~trajgen.live.Refused` (the running motion goes on);
    after the stream stopped every call raises :class:`StreamFault` (or the thread's
    exception).
    """

    def __init__(self, streamer: LiveStreamer):
        self._streamer = streamer
        self.trajectory = streamer.trajectory
        self.joint_names = streamer.joint_names
        self.rate_hz = streamer.rate_hz

    def _change(self, kind: str, *args, **options):
        """Call the live trajectory's ``kind`` with ``args`` (it validates them and records
        every refusal, bad input included, as an event)."""
        try:
            self._streamer.check()
        except StreamFault as exc:
            if not self._streamer.finished:     # braking after a stall: still logged
                self.trajectory.record_refusal(kind, str(exc))
            raise
        # the new keyword arguments only where given: an old call is made as before
        options = {k: v for k, v in options.items() if v is not None}
        with self._streamer.command_priority():
            self._streamer.between_ticks()
            return getattr(self.trajectory, kind)(*args, **options)

    def move_to(self, positions: npt.ArrayLike | dict, duration: float | None = None, *,
                velocities=None, accelerations=None, sync: str | None = None):
        """Go to ``positions`` and come to rest there, from the state at the switch tick;
        ``duration`` s (None: as fast as the limits allow).  A ``{joint: rad}`` dict that
        leaves joints out holds them at their current goal.  ``velocities`` (rad/s) and
        ``accelerations`` (rad/s^2, jerk-limited robots): pass the goal so, then brake to
        rest; ``sync``: "time" | "phase" | "none" (see
        :meth:`trajgen.live.LiveTrajectory.move_to`)."""
        return self._change("move_to", positions, duration, velocities=velocities,
                            accelerations=accelerations, sync=sync)

    def replace(self, keyframes, *, sync: str | None = None):
        """Replace the motion from the switch tick with ``keyframes`` [(time s from the
        switch tick or None, positions)], ending at rest; a keyframe's ``{joint: rad}``
        that leaves joints out holds them where the keyframe before (the first: the
        current goal) leaves them."""
        return self._change("replace", keyframes, sync=sync)

    def jog(self, velocities: npt.ArrayLike | dict, *, sync: str | None = None):
        """Hold ``velocities`` (rad/s) until the next change, braking to rest in time for
        the first joint limit in the way."""
        return self._change("jog", velocities, sync=sync)

    def append(self, keyframes):
        """Extend the motion's tail with ``keyframes`` (times from the end of the tail)."""
        return self._change("append", keyframes)

    def follow(self, positions: npt.ArrayLike | dict, stamp: float | None = None, *,
               follow_delay_s: float | None = None):
        """One target of a stream (``stamp``: the sender's clock, s; ``follow_delay_s``:
        the delay for this target, default chosen from the measured jitter)."""
        return self._change("follow", positions, stamp, follow_delay_s=follow_delay_s)

    def stop(self):
        """Brake to rest within the limits along the current direction of motion."""
        return self._change("stop")

    def refused(self, kind: str, note: str) -> None:
        """Record a command refused before it reached the arm (a bad line, an unknown
        command) as a refusal event, as the arm records its own."""
        self.trajectory.record_refusal(kind, note)

    def wait(self, ticks: int = 1, timeout: float | None = None) -> ArmState:
        """Let ``ticks`` ticks pass (lockstep: the clock advances by them; realtime: wait
        for them); the state after them."""
        from trajgen.validate import integer

        self._streamer.wait(integer(ticks, "ticks", low=0), timeout)
        self._streamer.check()
        return self.state()

    def wait_until_rest(self, timeout_s: float = 60.0) -> ArmState:
        """Let the clock run until the commanded state is at rest and the arm settled
        (lockstep: in steps of 0.1 s of ticks), at most ``timeout_s`` of stream time."""
        step = max(1, int(round(0.1 * self.rate_hz)))
        for _ in range(int(math.ceil(timeout_s * self.rate_hz / step))):
            if self.at_rest:
                break
            self.wait(step)
        return self.state()

    @property
    def at_rest(self) -> bool:
        """The commanded state is at rest with no plan ahead and the arm has settled
        within its goal tolerance."""
        return not self.trajectory.moving and self._streamer.phase == REST

    def state(self) -> ArmState:
        """The latest tick's commanded and measured state."""
        s = self._streamer
        tick = self.trajectory.last_tick
        cmd = self.trajectory.state()
        measured = s.measured.copy()
        return ArmState(tick=tick, time=max(tick, 0) / self.rate_hz,
                        commanded=np.asarray(cmd.position, dtype=float).copy(),
                        velocity=np.asarray(cmd.velocity, dtype=float).copy(),
                        acceleration=np.asarray(cmd.acceleration, dtype=float).copy(),
                        measured=measured, moving=bool(self.trajectory.moving))

    @property
    def events(self) -> list:
        """Every switch, refusal, stop and dropped client so far, in tick order:
        (tick, kind, accepted, note)."""
        return in_tick_order(self.trajectory.events)

    @property
    def result(self) -> StreamResult | None:
        """The run's result once the session ended (None before)."""
        return self._streamer.result


#: the event kind of a client dropped for not reading its replies (trajgen live)
DROP = "drop"


def events_summary(events) -> dict:
    """The summary's ``events`` object: counts of switches, refusals, stops, dropped
    clients and the planning process's changes of condition (kind "planner": it ended,
    stalled, answers again), and the list in tick order, each {"tick", "kind",
    "accepted", "note"}."""
    from trajgen.live import PLANNER

    events = in_tick_order(events)
    return {"switches": sum(1 for e in events if e[2] and e[1] not in ("stop", PLANNER)),
            "refusals": sum(1 for e in events if not e[2] and e[1] not in (DROP, PLANNER)),
            "stops": sum(1 for e in events if e[2] and e[1] == "stop"),
            "drops": sum(1 for e in events if e[1] == DROP),
            "planner": sum(1 for e in events if e[1] == PLANNER),
            "list": [{"tick": int(e[0]), "kind": str(e[1]), "accepted": bool(e[2]),
                      "note": str(e[3])} for e in events]}


def start_pose(backend: Backend) -> np.ndarray:
    """(J,) rad the live trajectory starts from: the setpoint the backend holds when it
    knows it (a servo sagging under gravity sits off it), else the measured pose."""
    held = backend.held_setpoint()
    if held is not None:
        held = np.asarray(held, dtype=float)
        if held.shape == (backend.n_joints,) and np.isfinite(held).all():
            return held
    state = backend.read()
    if state.fault:
        raise StreamFault(f"backend fault before the first tick: {state.fault}")
    q = np.asarray(state.positions, dtype=float)
    if not np.isfinite(q).all():
        raise StreamFault("the measured start pose is unknown")
    return q


def _planning_flag(value) -> bool | None:
    from trajgen.validate import flag

    return None if value is None else flag(value, "planning_process")


def start_session(backend: Backend, robot: Robot, *, lookahead_s: float | None = None,
                  log: str | Path | None = None, planning_process: bool | None = None,
                  **options) -> LiveStreamer:
    """The live trajectory from the pose the open ``backend`` holds and its streaming
    thread, started (see :func:`live` for the arguments).  On the realtime clock the
    trajectory's switch ticks count from the tick due now, not the last one streamed,
    and changes are planned in a planning process
    (:meth:`~trajgen.live.LiveTrajectory.start_planning_process`), waited for before
    the first tick (at most :data:`PLANNER_START_WAIT_S`) and ended with the stream."""
    from trajgen.live import LiveTrajectory

    traj_options = {k: options.pop(k) for k in ("follow_delay_s", "follow_gap_s")
                    if k in options}
    if lookahead_s is not None:
        traj_options["lookahead_s"] = lookahead_s
    box: list[LiveStreamer] = []

    def clock() -> int:
        return box[0].now_tick() if box else -1

    planning_process = _planning_flag(planning_process)
    realtime = backend.clock != "lockstep"
    trajectory = LiveTrajectory(robot, backend.rate_hz, start_pose(backend),
                                clock=clock if realtime else None, **traj_options)
    ff = getattr(backend, "feedforward", None)
    if ff is not None:
        # a change whose torque or setpoints are beyond the servo's is refused as planned
        trajectory.feedforward_check = ff.piece_breach
    if realtime if planning_process is None else planning_process:
        # planning in this process would hold the GIL from the stream: in another one
        # (lockstep sessions wait for their plans anyway, deterministic and fast here).
        # Niced, so that the stream comes first, unless the stream will be under
        # SCHED_FIFO, which puts it first whatever the planner's niceness: a niced
        # planner on a busy machine then only answers too late (past its timeout the
        # plans are made here, measured: half of them at load 12)
        signals = StopSignals.active()
        first = (realtime and options.get("realtime_priority", True)
                 and getattr(backend, "realtime_scheduling", False) and permitted())
        trajectory.start_planning_process(nice=0 if first else None).wait_ready(
            PLANNER_START_WAIT_S,
            cancel=None if signals is None else lambda: signals.signum is not None)
    try:
        streamer = LiveStreamer(backend, robot, trajectory, log_path=log, **options)
        box.append(streamer)
        if trajectory.planning_process is not None:
            # the plan is read between two ticks, as the command is checked (Arm)
            trajectory.planning_process.before_reading = streamer.between_ticks
        streamer.start()
    except BaseException:
        trajectory.close()
        raise
    return streamer


@contextlib.contextmanager
def live(backend: Backend, robot: Robot, *, lookahead_s: float | None = None,
         log: str | Path | None = None, planning_process: bool | None = None,
         **options) -> Iterator[Arm]:
    """A live session: open ``backend`` (unopened, built for ``robot``), start streaming
    from the pose it holds, yield an :class:`Arm`; on leaving, brake to rest, settle,
    apply the backend's stop policy and close it.

    lookahead_s  s between a change's arrival and its switch tick (default: the live
                 trajectory's, :data:`trajgen.live.DEFAULT_LOOKAHEAD_S`)
    log          tick log path (.csv or .npz), written as the session goes
    planning_process  plan the changes in a planning process (None: on the realtime
                 clock; see :meth:`~trajgen.live.LiveTrajectory.start_planning_process`)
    options      for :class:`LiveStreamer` (path_tolerance, goal_tolerance, goal_time,
                 max_gap_s, step_margin, flush_every, spin_s, realtime_priority) and
                 :class:`~trajgen.live.LiveTrajectory` (follow_delay_s, follow_gap_s)

    An exception in the streaming thread is raised in the caller (at its next call, or
    on leaving the block); a fault is :class:`StreamFault`.
    """
    if list(backend.joint_names) != list(robot.joint_names):
        raise InputError(f"backend joints {list(backend.joint_names)} differ from the "
                         f"robot's {list(robot.joint_names)}")
    _planning_flag(planning_process)                 # before the backend opens
    with backend:
        streamer = start_session(backend, robot, lookahead_s=lookahead_s, log=log,
                                 planning_process=planning_process, **options)
        arm = Arm(streamer)
        try:
            yield arm
        except BaseException:
            streamer.end(rest=True)
            raise
        streamer.end(rest=True)
        streamer.check()
