"""Long work a command does after (or before) the motion, said on stderr as it starts:
``trajgen: writing the plot out/wave-run.png``; on a terminal a progress bar follows it
(rich), counting what the work counts (video frames, log rows) or, when it counts
nothing, the seconds it has taken.  Off a terminal (a pipe, a test, CI) only the line."""

from __future__ import annotations

import sys

#: a log whose size is estimated above this (bytes) is announced before the motion
LARGE_LOG_BYTES = 100_000_000


def announce(message: str) -> None:
    """One ``trajgen: MESSAGE`` line on stderr."""
    print(f"trajgen: {message}", file=sys.stderr, flush=True)


def size_text(n_bytes: float) -> str:
    """``n_bytes`` for a person: ``1.2 GB``, ``350 MB``, ``12 kB`` (powers of 1000)."""
    for unit, scale in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n_bytes >= scale:
            return f"{n_bytes / scale:.3g} {unit}"
    return f"{int(n_bytes)} bytes"


class Work:
    """One long step: ``what`` (``"writing the plot out/x.png"``) announced when it starts,
    a rich progress bar on stderr when ``interactive``.

    Use as a context manager; call it as ``work(done, total)`` (a progress callback: the
    first call starts it, units are the caller's) or :meth:`start` for work that counts
    nothing (a spinner with the elapsed time).  It starts at most once and stops on exit.
    """

    def __init__(self, what: str, interactive: bool, unit: str = ""):
        self.what, self.interactive, self.unit = what, interactive, unit
        self.started = False
        self._bar = None
        self._task = None

    def __enter__(self) -> Work:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def start(self, total: int | None = None) -> None:
        """Announce the work (once) and, on a terminal, show its bar (``total`` None: a
        spinner)."""
        if self.started:
            return
        self.started = True
        counted = f" ({total:,} {self.unit})" if total is not None and self.unit else ""
        announce(f"{self.what}{counted}")
        if not self.interactive:
            return
        from rich.console import Console
        from rich.progress import (BarColumn, MofNCompleteColumn, Progress, SpinnerColumn,
                                   TextColumn, TimeElapsedColumn)

        columns = ([BarColumn(), MofNCompleteColumn()] if total is not None
                   else [SpinnerColumn()])
        self._bar = Progress(TextColumn(self.what), *columns, TimeElapsedColumn(),
                             console=Console(stderr=True), transient=True,
                             refresh_per_second=8)
        self._bar.start()
        self._task = self._bar.add_task(self.what, total=total)

    def __call__(self, done: int, total: int) -> None:
        """Progress: ``done`` of ``total`` (the first call announces the work)."""
        self.start(total)
        if self._bar is not None:
            self._bar.update(self._task, completed=done, total=total)

    def stop(self) -> None:
        if self._bar is not None:
            self._bar.stop()
            self._bar = None
