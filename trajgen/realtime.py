"""Realtime scheduling of a streaming thread, where the operating system permits it.

On a loaded machine the ordinary scheduler shares the CPUs fairly, and a thread that
needs 0.2 ms every 2 ms waits behind whatever else runs: measured here (issue 19, A4)
with one busy process and the machine loaded 8-13, a 500 Hz live session's streaming
thread was runnable but not running 50-80 % of the time, and 60-75 % of its ticks were
late or skipped, with or without planning beside it.  That is the cause of the late ticks
and of the stall faults; the planning process (niced, :mod:`trajgen.planning_process`)
took about 2.5 % of the thread's waiting.  Nothing at normal priority can fix it: a
thread under ``SCHED_FIFO`` runs as soon as it wakes, ahead of every normal one (the
planning process, the caller's other threads, other programs), so its ticks come on time
whatever else the CPUs do (ros2_control's controller manager does the same).

:func:`realtime_priority` asks for it for the calling thread only (Linux: policy and
priority are per thread), with ``SCHED_RESET_ON_FORK`` so that nothing it starts inherits
it.  It is permitted to root, to a process with ``CAP_SYS_NICE``, and to a user whose
``RLIMIT_RTPRIO`` (``ulimit -r``, ``rtprio`` in /etc/security/limits.conf) allows a
priority: at most that one is asked for.  Where it is refused the thread keeps the normal
policy and the returned :class:`Scheduling` says why.

A thread at realtime priority must not spin: its sleep ends on time (no timer slack for
realtime threads), and a spin would take the CPU from every normal thread meanwhile.

One lock is left between the streaming thread and the others of its process: the
interpreter's.  A normal thread preempted while it holds it (by the burner, by any other
program) keeps the realtime thread waiting as long as it is preempted, tens of ms on a
busy machine: the ticks a follow stream's commands cost.  :func:`ceiling` raises a
thread to just below the streaming thread's priority while it runs a command of the
session (bounded work: check, send to the planning process, wait asleep, commit), so
that whoever holds the lock then is never preempted by a normal thread, and gives the
lock up at the streaming thread's request within the switch interval.
"""

from __future__ import annotations

import contextlib
import gc
import os
import threading
from dataclasses import dataclass
from typing import Iterator

#: The SCHED_FIFO priority asked for (1..99): one below the 50 at which a PREEMPT_RT
#: kernel runs its threaded interrupt handlers, whose work (a serial port's) a stream
#: may wait for.
PRIORITY = 49


@dataclass(frozen=True)
class Scheduling:
    """How a thread is scheduled: ``policy`` "fifo" (``SCHED_FIFO`` at ``priority``) or
    "normal" (the ordinary policy; ``priority`` None), and one line saying so (why not
    realtime, for "normal")."""

    policy: str
    priority: int | None
    note: str

    @property
    def realtime(self) -> bool:
        return self.policy == "fifo"

    def to_dict(self) -> dict:
        return {"policy": self.policy, "priority": self.priority, "note": self.note}


#: what a thread that did not ask has
NORMAL = Scheduling("normal", None, "normal scheduling: not asked for realtime")


def realtime_priority(priority: int = PRIORITY) -> Scheduling:
    """Put the calling thread under SCHED_FIFO at ``priority`` (at most what
    ``RLIMIT_RTPRIO`` allows, for a user without the privilege), its children reset to
    the normal policy; where that is not permitted or not available, leave it as it is.
    What it got."""
    fifo = getattr(os, "SCHED_FIFO", None)
    if fifo is None or not hasattr(os, "sched_setscheduler"):
        return Scheduling("normal", None, "normal scheduling: no SCHED_FIFO on this platform")
    top = os.sched_get_priority_max(fifo)
    asked = max(os.sched_get_priority_min(fifo), min(int(priority), top))
    tries = [asked]
    limit = _rtprio_limit()
    if limit is not None and 0 < limit < asked:
        tries.append(limit)                   # what the user's limit allows
    flags = fifo | getattr(os, "SCHED_RESET_ON_FORK", 0)
    for p in tries:
        try:
            os.sched_setscheduler(0, flags, os.sched_param(p))
        except PermissionError:
            continue
        except OSError as exc:
            return Scheduling("normal", None, f"normal scheduling: SCHED_FIFO failed: "
                                              f"{exc.strerror or exc}")
        return Scheduling("fifo", p, f"SCHED_FIFO priority {p}")
    shown = "unlimited" if limit is None else str(limit)
    return Scheduling("normal", None, f"normal scheduling: SCHED_FIFO not permitted "
                                      f"(RLIMIT_RTPRIO {shown}, no CAP_SYS_NICE): late "
                                      "ticks when the CPUs are busy")


def _rtprio_limit() -> int | None:
    """The soft RLIMIT_RTPRIO (None: unlimited or unknown)."""
    try:
        import resource

        soft, _ = resource.getrlimit(resource.RLIMIT_RTPRIO)
    except (ImportError, AttributeError, OSError, ValueError):
        return None
    return None if soft == resource.RLIM_INFINITY else int(soft)


def permitted() -> bool:
    """Whether this process may put a thread under SCHED_FIFO (asked of the kernel by a
    thread started for it, which ends at once: the policy is per thread)."""
    if getattr(os, "SCHED_FIFO", None) is None or not hasattr(os, "sched_setscheduler"):
        return False
    got: list[bool] = []
    probe = threading.Thread(target=lambda: got.append(realtime_priority(1).realtime),
                             name="trajgen-realtime-probe", daemon=True)
    probe.start()
    probe.join()
    return bool(got and got[0])


@contextlib.contextmanager
def ceiling(priority: int) -> Iterator[bool]:
    """The calling thread under SCHED_FIFO at ``priority`` for the block (unless it is
    already realtime at that or higher), then back to the policy it had; where that is
    not permitted it runs as it is.  Yields whether it was raised."""
    fifo = getattr(os, "SCHED_FIFO", None)
    try:
        policy = os.sched_getscheduler(0)
        before = os.sched_getparam(0).sched_priority
    except (AttributeError, OSError):
        yield False
        return
    reset = getattr(os, "SCHED_RESET_ON_FORK", 0)
    if policy & ~reset in (fifo, getattr(os, "SCHED_RR", None)) and before >= priority:
        yield False
        return
    if not _set_scheduler(fifo | reset, int(priority)):
        yield False
        return
    try:
        yield True
    finally:
        _set_scheduler(policy, before)


def _set_scheduler(policy: int, priority: int) -> bool:
    """The calling thread's policy and priority, set with the interpreter's lock
    released (libc through ctypes, which releases it for the call): a thread put back to
    the normal policy is preempted at once on a busy machine, and must not hold the lock
    then.  Whether it was set."""
    libc = _libc()
    if libc is None:
        try:
            os.sched_setscheduler(0, policy, os.sched_param(priority))
        except OSError:
            return False
        return True
    import ctypes

    param = ctypes.c_int(priority)
    return libc.sched_setscheduler(0, policy, ctypes.byref(param)) == 0


_LIBC: list = []


def _libc():
    """libc through ctypes (None where there is none to load)."""
    if not _LIBC:
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            libc.sched_setscheduler.argtypes = (ctypes.c_int, ctypes.c_int,
                                                ctypes.POINTER(ctypes.c_int))
            libc.sched_setscheduler.restype = ctypes.c_int
        except (ImportError, OSError, AttributeError):
            libc = None
        _LIBC.append(libc)
    return _LIBC[0]


@contextlib.contextmanager
def frozen_heap() -> Iterator[None]:
    """While the block runs, the objects the process holds at its start are out of the
    cyclic garbage collector's reach (one collection first, then ``gc.freeze``; thawed at
    the end).  A full collection of a live session's heap (MuJoCo, the modules, the
    model: about 52,000 objects) took 55-75 ms here, in whichever thread allocated when
    it came: in the streaming thread it skipped 4-15 ticks (measured: a 26 ms one, 4
    skipped ticks, in an idle live session at load 7); frozen, a collection looks at the
    stream's own new objects only (0.01 ms)."""
    gc.collect()
    gc.freeze()
    try:
        yield
    finally:
        gc.unfreeze()
