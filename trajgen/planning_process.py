"""A planning process: a worker that runs one planner's calls away from the streaming one.

A live session streams from a thread of its own process; planning a change there (numpy
root solves, the exact check: hundreds of small numpy calls) holds the interpreter's GIL
for long stretches, and on a loaded machine the planning thread, preempted while it holds
it, keeps the streaming thread from its tick.  :class:`PlanningProcess` moves the work to a
child process: the caller names a *factory* (any picklable callable: a module-level
function or class) and its arguments, sent once; the child builds the planner object with
them and then answers calls ``(method name, arguments)`` with what the method returns (or
the :class:`~trajgen.errors.TrajgenError` it raised, raised again in the caller), all
pickled.  It knows nothing of what it runs: a planner of another module only names
another factory.

The caller's thread waits on a socket for the answer, holding no lock the stream needs
and not the GIL.  A worker that cannot answer (still starting, ended, killed, stalled past
``timeout_s``, broken) makes :meth:`PlanningProcess.call` raise :class:`Unavailable` at
once or after the timeout, never hang: the caller then plans in its own process.  Each
change of that condition (ended, stalled, answering again) is reported once to the
``notify`` callback.  The worker ends with the caller: :meth:`PlanningProcess.close`, its
socket closing (the caller exited or was killed) or its parent gone, whichever comes
first; it ignores SIGINT (a terminal's Ctrl-C is the caller's to handle), reads no stdin
and writes nothing to stdout or stderr.

The child is a fresh interpreter (``sys.executable``), started with the caller's
``sys.path``: no fork of a process that has threads, and no re-import of the caller's
``__main__`` (which multiprocessing's spawn and forkserver do: a user's script without a
main guard would run again in the child).  It runs in a session of its own, at a lower
priority (:data:`NICE`) once it has started, so that it takes the CPUs only when the
caller's threads leave them.  Start-up costs the interpreter and the
imports of the factory's module (0.2-0.4 s of one CPU here, made at the caller's
priority); calls made before it is ready raise :class:`Unavailable` without an event.
"""

from __future__ import annotations

import os
import pickle
import signal
import socket
import struct
import subprocess
import sys
import threading
import time
import weakref
from pathlib import Path
from typing import Any, Callable

from trajgen.errors import TrajgenError

#: How long (s) a call waits for the worker's answer before it is planned by the caller
#: instead (a jerk-limited follow target takes 7 ms to plan here, a 3-waypoint replacement
#: 1 ms: this is 70 times the slowest on a quiet machine, and a human barely notices it).
ANSWER_TIMEOUT_S = 0.5
#: The worker's niceness, and that of its own scheduling group where Linux groups
#: processes by session (autogroup, a desktop's default: the worker is in a session of
#: its own, so the CPU it takes is not taken from the caller's group alone): the
#: caller's threads (a stream's ticks) come first when both want a CPU, and the worker
#: plans with what they leave.
NICE = 10
#: How long (s) a worker may take to start before it is given up.
START_TIMEOUT_S = 20.0
#: How often (s) an idle worker looks whether its parent is still there.
PARENT_POLL_S = 0.5
_HEADER = struct.Struct("!Q")
#: the code the child runs: SIGINT ignored first, the folder holding trajgen, then the
#: worker's loop
_BOOT = ("import signal, sys\n"
         "signal.signal(signal.SIGINT, signal.SIG_IGN)\n"
         "sys.path.insert(0, sys.argv[2])\n"
         "from trajgen.planning_process import _serve\n"
         "_serve(int(sys.argv[1]), int(sys.argv[3]))")


class Unavailable(Exception):
    """The worker cannot answer this call (``reason``: one line); plan it elsewhere."""


class _Channel:
    """Length-prefixed pickles over a stream socket, with deadlines.  A receive cut by
    its deadline keeps what arrived (the message completes at a later receive); a send
    cut by its deadline leaves the channel broken (``broken``)."""

    def __init__(self, sock: socket.socket):
        self.sock = sock
        self.buffer = bytearray()
        self.broken = False

    def send(self, obj: Any, timeout: float | None) -> None:
        data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
        self.sock.settimeout(timeout)
        try:
            self.sock.sendall(_HEADER.pack(len(data)) + data)
        except OSError:                        # timed out or reset: partly sent
            self.broken = True
            raise

    def _message(self):
        if len(self.buffer) < _HEADER.size:
            return None
        (n,) = _HEADER.unpack_from(self.buffer)
        if len(self.buffer) < _HEADER.size + n:
            return None
        data = bytes(self.buffer[_HEADER.size:_HEADER.size + n])
        del self.buffer[:_HEADER.size + n]
        return (pickle.loads(data),)

    def receive(self, timeout: float | None):
        """The next message; TimeoutError when none is complete by ``timeout`` s (None:
        wait; 0: only what has arrived), EOFError when the other end closed."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            got = self._message()
            if got is not None:
                return got[0]
            self.sock.settimeout(None if deadline is None else
                                 max(0.0, deadline - time.monotonic()))
            try:
                chunk = self.sock.recv(1 << 16)
            except (BlockingIOError, TimeoutError):
                raise TimeoutError("no message in time") from None
            except (ConnectionResetError, BrokenPipeError):
                chunk = b""
            if not chunk:
                raise EOFError("the other end closed")
            self.buffer += chunk


def _preparation_path() -> list[str]:
    return [p for p in sys.path if isinstance(p, str)]


class PlanningProcess:
    """A worker process holding ``factory(*args)`` and running its methods on request.

    factory, args  picklable; called once in the worker (the planner object: for a live
                   trajectory, its limits and options, sent once, not per call)
    timeout_s      s a call waits for its answer (:data:`ANSWER_TIMEOUT_S`)
    nice           added to the worker's niceness (None: :data:`NICE`)
    notify         ``notify(answering: bool, note: str)``, called once per change of the
                   worker's condition (it ended, stalled, answers again, could not start)

    Thread-safe: calls from several threads take turns.  ``pid`` is the worker's;
    ``cpu_s`` the worker's own CPU time (s) as of its last answer; ``answered`` the
    calls it answered.
    """

    def __init__(self, factory: Callable, args: tuple = (), *,
                 timeout_s: float = ANSWER_TIMEOUT_S, nice: int | None = None,
                 notify: Callable[[bool, str], None] | None = None):
        self.timeout_s = float(timeout_s)
        self._notify = notify
        self._lock = threading.Lock()
        self._seq = 0
        self._pending: int | None = None       # a call that timed out, its answer due
        self._ready = False
        self._gone: str | None = None          # why the worker cannot answer any more
        self._closed = False
        self.answered = 0
        self.cpu_s = 0.0
        self._started = time.monotonic()
        ours, theirs = socket.socketpair()
        self._channel = _Channel(ours)
        root = str(Path(__file__).resolve().parents[1])
        try:
            self._proc = subprocess.Popen(
                [sys.executable, "-c", _BOOT, str(theirs.fileno()), root,
                 str(int(NICE if nice is None else nice))],
                pass_fds=(theirs.fileno(),), stdin=subprocess.DEVNULL,
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, close_fds=True,
                start_new_session=True)
        except OSError as exc:
            self._proc = None
            theirs.close()
            ours.close()
            self._lost(f"the planning process could not start: {exc.strerror or exc}")
            return
        theirs.close()
        self.pid = self._proc.pid
        # a planning process never dropped unclosed outlives its owner (nor warns)
        self._reaper = weakref.finalize(self, _reap, self._proc, ours, 0.2)
        try:
            self._channel.send(_preparation_path(), self.timeout_s)
            self._channel.send((factory, tuple(args)), self.timeout_s)
        except (OSError, pickle.PicklingError, TypeError, AttributeError) as exc:
            self._lost(f"the planning process could not start: {type(exc).__name__}: {exc}")

    pid: int | None = None
    #: called (in the calling thread) once an answer has come, before it is read (built
    #: from its pickle): a live session's stream lets its next tick be sent first
    before_reading: Callable[[], None] | None = None

    # -- condition -------------------------------------------------------------------
    def _say(self, answering: bool, note: str) -> None:
        if self._notify is not None and not self._closed:
            self._notify(answering, note)

    def _lost(self, why: str) -> None:
        """The worker cannot answer any more: say why once, and end it."""
        if self._gone is None:
            self._gone = why
            self._say(False, why)
        self._end_worker(grace=0.0)

    def _ended(self) -> str:
        """Why the worker's socket closed: how it exited ("was killed by SIGKILL")."""
        code = None
        if self._proc is not None:
            try:
                code = self._proc.wait(0.2)
            except subprocess.TimeoutExpired:
                pass
        if code is None:
            return "closed its end"
        if code < 0:
            try:
                name = signal.Signals(-code).name
            except ValueError:
                name = f"signal {-code}"
            return f"was killed by {name}"
        return f"exited with status {code}"

    @property
    def ready(self) -> bool:
        """The worker has built its planner and answers calls."""
        return self._ready and self._gone is None

    def wait_ready(self, timeout: float = START_TIMEOUT_S,
                   cancel: Callable[[], bool] | None = None) -> bool:
        """Block until the worker is ready (True), it failed, ``timeout`` s passed or
        ``cancel()`` (asked every 50 ms) is true."""
        deadline = time.monotonic() + timeout
        while True:
            if cancel is not None and cancel():
                return self.ready
            with self._lock:
                if self._gone is not None or self._closed:
                    return False
                if self._ready:
                    return True
                self._poll_ready(min(0.05, max(0.0, deadline - time.monotonic())))
                if self._ready:
                    return self._gone is None
            if time.monotonic() >= deadline:
                return False

    def _poll_ready(self, timeout: float) -> None:
        """Take the worker's first message if it came within ``timeout`` s (lock held)."""
        try:
            msg = self._channel.receive(timeout)
        except TimeoutError:
            if time.monotonic() - self._started > START_TIMEOUT_S:
                self._lost(f"the planning process did not start within "
                           f"{START_TIMEOUT_S:g} s")
            return
        except (EOFError, OSError):
            self._lost(f"the planning process could not start: it {self._ended()}")
            return
        if msg[0] == "ready":
            self._ready = True
            self.cpu_s = msg[1]
        else:
            self._lost(f"the planning process could not start: {msg[1]}")

    # -- calls -----------------------------------------------------------------------
    def call(self, method: str, *args):
        """``method(*args)`` of the worker's planner: what it returns, or the
        TrajgenError it raised, raised here.  Unavailable when the worker is not ready,
        has ended, is still on a call that timed out, or does not answer within
        ``timeout_s`` (reported to ``notify`` the first time)."""
        if not self._lock.acquire(timeout=self.timeout_s):
            raise Unavailable("the planning process is busy with another call")
        try:
            return self._call(method, args)
        finally:
            self._lock.release()

    def _call(self, method, args):
        if self._closed:
            raise Unavailable("the planning process is closed")
        if self._gone is not None:
            raise Unavailable(self._gone)
        if not self._ready:
            self._poll_ready(0.0)
            if not self._ready or self._gone is not None:
                raise Unavailable(self._gone or "the planning process is starting")
        if self._pending is not None:
            self._take_answer(self._pending, 0.0)           # the late answer, if it came
            if self._pending is not None:
                raise Unavailable("the planning process has not answered a call that "
                                  "timed out")
        self._seq += 1
        seq = self._seq
        try:
            self._channel.send((seq, method, args), self.timeout_s)
        except (OSError, pickle.PicklingError, TypeError, AttributeError) as exc:
            if self._channel.broken:
                how = (f"took no call within {self.timeout_s:g} s"
                       if isinstance(exc, TimeoutError) else self._ended())
                self._lost(f"the planning process {how}: planning in this process")
                raise Unavailable(self._gone) from None
            raise Unavailable(f"the call cannot be sent: {type(exc).__name__}: {exc}") from None
        answer = self._take_answer(seq, self.timeout_s)
        if answer is None:
            self._pending = seq
            self._say(False, f"the planning process did not answer within "
                             f"{self.timeout_s:g} s: planning in this process until it does")
            raise Unavailable("the planning process did not answer in time")
        status, data = answer
        if self.before_reading is not None:
            self.before_reading()
        try:
            payload = pickle.loads(data)
        except Exception as exc:               # noqa: BLE001 - e.g. an exception's class
            raise Unavailable(f"the answer cannot be read: {type(exc).__name__}: "
                              f"{exc}") from None
        if status == "ok":
            return payload
        if status == "raise":
            raise payload
        raise Unavailable(f"the planning process failed: {payload}")

    def _take_answer(self, seq, timeout):
        """Receive until the answer to call ``seq``: its (status, pickled payload); None
        when it did not come within ``timeout`` s.  The late answer of the call that
        timed out clears it (the worker answers again: said once); an ended worker is
        :meth:`_lost`."""
        deadline = time.monotonic() + timeout
        while True:
            try:
                msg = self._channel.receive(max(0.0, deadline - time.monotonic()))
            except TimeoutError:
                return None
            except (EOFError, OSError):
                self._lost(f"the planning process {self._ended()}: planning in this process")
                raise Unavailable(self._gone) from None
            got, status, data, cpu = msg
            self.cpu_s = cpu
            self.answered += 1
            if got == self._pending:
                self._pending = None
                self._say(True, "the planning process answers again: planning there")
            if got == seq:
                return status, data

    def wait_answering(self, timeout: float) -> bool:
        """Block until a worker stalled on a call that timed out has answered it, at
        most ``timeout`` s; whether it takes calls now."""
        if not self._lock.acquire(timeout=timeout):
            return False
        try:
            if self._pending is not None and self._gone is None and not self._closed:
                try:
                    self._take_answer(self._pending, timeout)
                except Unavailable:
                    pass
            return self.ready and self._pending is None
        finally:
            self._lock.release()

    # -- the end ---------------------------------------------------------------------
    def close(self) -> None:
        """End the worker (any thread, any time, more than once; a call waiting for it
        raises Unavailable)."""
        self._closed = True
        self._end_worker(grace=0.2)
        if self._lock.acquire(timeout=1.0):
            try:
                self._channel.sock.close()
            finally:
                self._lock.release()

    def _end_worker(self, grace: float) -> None:
        _reap(self._proc, self._channel.sock, grace)

    def __enter__(self) -> "PlanningProcess":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _reap(proc: subprocess.Popen | None, sock: socket.socket, grace: float) -> None:
    """End the worker: its socket shut (it exits at its next receive), then SIGKILL if
    it has not within ``grace`` s (stopped, or busy: that ends it anyway); reaped."""
    try:
        sock.shutdown(socket.SHUT_RDWR)
    except OSError:
        pass
    if proc is None:
        return
    try:
        proc.wait(grace)
    except subprocess.TimeoutExpired:
        proc.kill()
        try:
            proc.wait(2.0)
        except subprocess.TimeoutExpired:
            pass


# ---------------------------------------------------------------------------- the worker
def _lower_priority(nice: int) -> None:
    """Add ``nice`` to this process's niceness and set its session's autogroup's (where
    Linux has autogroups: the worker is alone in its session)."""
    if not nice:
        return
    try:
        os.nice(nice)
    except OSError:
        pass
    try:
        with open("/proc/self/autogroup", "w") as f:
            f.write(str(nice))
    except OSError:
        pass


def _serve(fd: int, nice: int = 0) -> None:
    """The worker: build the planner, lower its priority (its start, mostly imports, is
    made at the caller's: a session waits for it before its first tick), then answer
    calls until the socket closes or the parent is gone."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    parent = os.getppid()
    channel = _Channel(socket.socket(fileno=fd))

    def receive():
        while True:
            try:
                return channel.receive(PARENT_POLL_S)
            except TimeoutError:
                if os.getppid() != parent:
                    raise EOFError("the parent is gone") from None

    try:
        path = receive()
        sys.path[:] = [p for p in path if isinstance(p, str)]
        factory, args = receive()
        planner = factory(*args)
    except EOFError:
        return
    except BaseException as exc:               # noqa: BLE001 - reported to the caller
        _answer(channel, ("failed", f"{type(exc).__name__}: {exc}"))
        return
    _lower_priority(nice)
    _answer(channel, ("ready", time.process_time()))
    while True:
        try:
            seq, method, args = receive()
        except (EOFError, OSError):
            return
        try:
            status, payload = "ok", getattr(planner, method)(*args)
        except TrajgenError as exc:
            status, payload = "raise", exc
        except Exception as exc:               # noqa: BLE001 - the caller plans itself
            status, payload = "error", f"{type(exc).__name__}: {exc}"
        try:
            data = pickle.dumps(payload, protocol=pickle.HIGHEST_PROTOCOL)
        except Exception as exc:               # noqa: BLE001 - said to the caller
            status = "error"
            data = pickle.dumps(f"the answer cannot be pickled: {type(exc).__name__}: {exc}")
        _answer(channel, (seq, status, data, time.process_time()))


def _answer(channel: _Channel, message) -> None:
    """Send ``message`` (a closed socket ends the worker at its next receive)."""
    try:
        channel.send(message, None)
    except OSError:
        pass
