"""The Rerun recording written by a child process that imports rerun-sdk meanwhile.

rerun-sdk's import takes most of a second of CPU (0.45-1.0 s here), more than a
lockstep run of a few seconds of motion; threads would not overlap it (the import holds
the GIL).  So the child is started as early as the command line shows a recording is
asked for: :func:`early`, around the whole command, before the command's own modules
(numpy, MuJoCo) load; :meth:`RecordingProcess.start` takes that child over (or starts
one) once the command's outputs are settled.  The child imports what a file needs of
rerun-sdk (its native layer, ``rerun_bindings``, and pyarrow: 0.2-0.3 s, see
:func:`trajgen.bridges.rerun.write_columns`) on another core while the command loads,
plans and streams, then waits.
:meth:`RecordingProcess.write` sends it the columns
(:func:`trajgen.bridges.rerun.run_columns`, pickled down its stdin) and waits for the
file; the child writes ``OUT.rrd.partial``, renames it to ``OUT.rrd`` once complete,
answers and leaves at once (``os._exit``: the interpreter's and rerun-sdk's teardown
took 0.2-0.4 s with the file already whole; a spawned viewer's child exits normally, so
rerun-sdk's shutdown delivers what is in flight).

The child is in a session of its own (a terminal's Ctrl-C goes to the command, which
stops the arm first and then has the recording written) and dies with its parent
(PR_SET_PDEATHSIG).  On the realtime clock it runs at a lower priority (nice 10, every
thread of it), so its import takes no CPU the stream needs.  Where the child cannot be
used (it failed to start or its import failed) the recording is written in the
command's process.
"""

from __future__ import annotations

import contextlib
import os
import pickle
import subprocess
import sys
from pathlib import Path

from trajgen.errors import TrajgenError

#: how long the child may take to write a recording once it has the columns (s)
WRITE_TIMEOUT_S = 300.0
#: the child's niceness on the realtime clock
REALTIME_NICE = 10
#: the commands with ``--rerun``
RECORDING_VERBS = ("run", "live", "teach")

_early: "RecordingProcess | None" = None      # started by early(), not yet taken over


@contextlib.contextmanager
def early(argv: list[str]):
    """Around a whole command line: when it is one of :data:`RECORDING_VERBS` with
    ``--rerun``, start the writer now (its import overlaps the command's); on leaving,
    end it unless :meth:`RecordingProcess.start` took it over.  Only a head start: a
    command line it misreads gets its writer from :meth:`RecordingProcess.start`."""
    global _early
    verb = next((arg for arg in argv if not arg.startswith("-")), "")
    wanted = verb in RECORDING_VERBS and any(
        arg == "--rerun" or arg.startswith("--rerun=") for arg in argv)
    if wanted and _early is None:
        _early = RecordingProcess()._spawn()
    try:
        yield
    finally:
        process, _early = _early, None
        if process is not None:
            process.close()


class RecordingFailed(TrajgenError):
    """The child could not write the recording: its one line."""

    exit_code = 1


class RecordingProcess:
    """A child that will write one Rerun recording; :meth:`close` ends it unused."""

    def __init__(self):
        self.proc: subprocess.Popen | None = None

    def start(self, *, nice: bool = False) -> "RecordingProcess":
        """Take over the child :func:`early` started, else start one (it imports
        rerun-sdk at once); ``nice``: at a lower priority from now on."""
        global _early
        if _early is not None:
            self.proc, _early.proc, _early = _early.proc, None, None
        if self.proc is None:
            self._spawn()
        if nice and self.proc is not None:
            lower_priority(self.proc.pid, REALTIME_NICE)
        return self

    def _spawn(self) -> "RecordingProcess":
        from trajgen.signals import death_signal

        try:
            self.proc = subprocess.Popen([sys.executable, "-m", "trajgen.bridges.rerun_process"],
                                         stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                         stderr=subprocess.PIPE, start_new_session=True,
                                         preexec_fn=death_signal())
        except OSError:
            self.proc = None             # written in this process instead
        return self

    def write(self, path: Path | None, cols: dict, application: str = "trajgen"
              ) -> Path | None:
        """Write ``cols`` to ``path`` (None: the spawned viewer) and wait for it:
        RecordingFailed with the child's reason when it could not."""
        from trajgen.bridges.rerun import partial_path, write_columns

        proc, self.proc = self.proc, None
        if proc is not None and proc.poll() is not None:
            proc.communicate()           # it ended before its work (killed): reaped
            proc = None
        if proc is None:
            return write_columns(path, cols, application)
        try:
            out, err = proc.communicate(pickle.dumps((path, cols, application),
                                                     protocol=pickle.HIGHEST_PROTOCOL),
                                        timeout=WRITE_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
            if path is not None:
                partial_path(Path(path)).unlink(missing_ok=True)
            raise RecordingFailed(f"the writer took more than {WRITE_TIMEOUT_S:g} s") from None
        reply = out.decode(errors="replace").strip().splitlines()
        if proc.returncode == 0 and reply and reply[-1] == "ok":
            return path
        if reply and reply[-1].startswith("unavailable"):
            return write_columns(path, cols, application)     # its import failed
        why = reply[-1] if reply else (err.decode(errors="replace").strip().splitlines()
                                       or [f"the writer exited {proc.returncode}"])[-1]
        if path is not None:             # a writer killed mid-file leaves its partial
            partial_path(Path(path)).unlink(missing_ok=True)
        raise RecordingFailed(why.removeprefix("error: "))

    def close(self) -> None:
        """End a child that was not used (the command ended before the recording)."""
        proc, self.proc = self.proc, None
        if proc is not None:
            proc.kill()
            proc.wait()
            for stream in (proc.stdin, proc.stdout, proc.stderr):
                if stream is not None:
                    stream.close()


def lower_priority(pid: int, nice: int) -> None:
    """Add ``nice`` to the niceness of every thread of process ``pid`` (Linux's nice is
    per thread; the main thread first, so the threads it starts later inherit it) and
    set its session's autogroup's (where Linux groups processes by session: the child
    is alone in its session, so without it its threads' nice would only order them
    among themselves).  What cannot be changed (the process ended) is left."""
    tasks = Path(f"/proc/{pid}/task")
    try:
        others = sorted(int(t.name) for t in tasks.iterdir() if int(t.name) != pid)
    except OSError:
        others = []
    for tid in [pid, *others]:
        try:
            now = os.getpriority(os.PRIO_PROCESS, tid)
            os.setpriority(os.PRIO_PROCESS, tid, min(19, now + nice))
        except OSError:
            pass
    try:
        with open(f"/proc/{pid}/autogroup", "w") as f:
            f.write(str(nice))
    except OSError:
        pass


def main(argv: list[str]) -> int:
    """The child: import rerun-sdk, read (path, columns, application) from stdin, write,
    answer ``ok`` (or ``error: ...``, ``unavailable: ...``) on stdout."""
    try:
        # the point: imported while the parent streams (what write_columns needs of
        # rerun-sdk for a file: its native layer, and pyarrow)
        import rerun_bindings  # noqa: F401

        from trajgen.bridges.rerun import prepare, write_columns

        prepare()
    except (ImportError, TrajgenError) as exc:      # its library is not there
        print(f"unavailable: {exc}", flush=True)
        return 1
    data = sys.stdin.buffer.read()
    if not data:
        return 0                         # the parent ended without a recording
    path, cols, application = pickle.loads(data)
    try:
        write_columns(path, cols, application)
    except Exception as exc:             # noqa: BLE001 (one line back to the parent)
        print(f"error: {' '.join(str(exc).split()) or type(exc).__name__}", flush=True)
        return 1
    print("ok", flush=True)
    if path is not None:                 # the file is whole and renamed: no teardown
        sys.stderr.flush()
        os._exit(0)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
