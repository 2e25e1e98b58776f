"""The editor's runs: the checked draft streamed to the simulated arm (MuJoCo, lockstep),
or to the bus the command line named, through the same gate and streamer as
``trajgen run``; what was commanded and measured comes back for the page.

A tool-space motion's run checks its measured tool every tick, as ``trajgen run`` does
(:mod:`trajgen.tool_tracking`); the summary sent back has its ``tool`` section.

A run happens in a worker thread.  A stop signal the editor receives while one streams
is handed to it (:meth:`Run.stop`): the stream ends at its next tick with the backend's
stop policy, as ``trajgen run`` does on SIGINT.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field

import numpy as np

from trajgen.backends import get_backend
from trajgen.gate import Gated
from trajgen.log import MOTION
from trajgen.stream import StopSignals, Streamer

#: most samples per joint sent back to the page
MAX_POINTS = 1500


@dataclass
class Bus:
    """The real backend the command line named: its name and options (``--port``...)."""

    backend: str
    options: dict = field(default_factory=dict)

    def describe(self) -> str:
        port = self.options.get("port")
        return f"{self.backend} on {port}" if port else self.backend


class Run:
    """One stream of a gated motion on a backend (``name``, ``options``, ``clock``)."""

    def __init__(self, gated: Gated, name: str, options: dict, clock: str):
        self.gated, self.name, self.options, self.clock = gated, name, options, clock
        self._signals = StopSignals(abort=False)
        self.result = None
        self.error: str | None = None

    def stop(self, signum: int) -> None:
        """End the stream at its next tick, with the stop policy (a signal's stop)."""
        if self._signals.signum is None:
            self._signals.signum = signum

    def __call__(self) -> dict:
        """Stream (blocking; call it in a worker thread) and say what happened."""
        motion = self.gated.motion
        robot = motion.robot
        cls = get_backend(self.name)
        backend = cls(robot, rate_hz=robot.rate_hz, clock=self.clock, stop_policy="hold",
                      **self.options)
        # The streamer takes the active StopSignals as its own (none is installed outside
        # the main thread): this run's, so stop() reaches it.
        previous, StopSignals._active = StopSignals._active, self._signals
        tool = None
        if motion.tool is not None:        # a tool-space motion: its tool checked too
            from trajgen.tool_tracking import ToolTracking

            tool = ToolTracking(motion.tool, self.gated.trajectory, robot.rate_hz)
        try:
            with backend:
                result = Streamer(backend, robot, move_to_start=True).run(
                    self.gated.trajectory, self.gated.report, tool=tool)
        finally:
            StopSignals._active = previous
        self.result = result
        return _described(result, robot.joint_names)


def _described(result, names) -> dict:
    """The run for the page: the summary of ``trajgen run --json`` and, on the motion's
    ticks, time (N,) s from its start, commanded and measured (J, N) rad."""
    rows = result.log.rows()
    motion = rows["phase"] == MOTION
    t = rows["scheduled"][motion]
    t = t - t[0] if t.size else t
    step = max(1, int(np.ceil(t.size / MAX_POINTS)))
    commanded = rows["commanded"][motion][::step]
    measured = rows["measured"][motion][::step]

    def clean(a):
        return [[None if not np.isfinite(x) else float(x) for x in col] for col in a.T]

    return {"summary": result.summary(), "stopped": result.stopped, "fault": result.fault,
            "time": t[::step].tolist(), "commanded": clean(commanded),
            "measured": clean(measured), "joints": list(names)}


def start(run: Run, done) -> threading.Thread:
    """Run ``run`` in a daemon thread; ``done(result dict or None, error or None)``."""
    def work():
        try:
            out = run()
        except Exception as exc:          # a backend's fault, named for the page
            run.error = str(exc) or type(exc).__name__
            done(None, run.error)
            return
        done(out, None)

    thread = threading.Thread(target=work, name="trajgen-edit-run", daemon=True)
    thread.start()
    return thread
