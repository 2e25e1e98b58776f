"""The tick log of a run: one row per tick, written however the run ended.

Rows hold the tick, its phase (move-to-start, motion, settle, rest), its status (sent,
late, skipped, fault), the scheduled and actual times, and the commanded and measured
joints.  Saved as CSV (one line per tick, a header naming the joints) or NPZ (the arrays).

A live session (:mod:`trajgen.live_stream`) has no known end: its :class:`LiveLog` grows
as it goes and a :class:`LogWriter` appends its rows to the CSV as they complete (flushed
every few ticks), so the file survives a fault, a signal or a crash.  Its events (every
switch, refusal and stop of the live trajectory) go to a side file next to the log,
``<stem>.events.csv``, one line ``tick,kind,accepted,note`` each, written and flushed as
they happen and put in tick order when the log is closed; a ``.npz`` log is written at the end (its rows meanwhile go to
``<stem>.partial.csv``, removed once the ``.npz`` is on disk) and holds the events as the
arrays ``event_tick``, ``event_kind``, ``event_accepted``, ``event_note``.
"""

from __future__ import annotations

import csv
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from trajgen.errors import InputError

#: the formats a tick log is written in, by file suffix
LOG_FORMATS = (".csv", ".npz")

# Row status codes in the tick log.
SENT, LATE, SKIPPED, FAULT = 0, 1, 2, 3
STATUS_NAMES = ("sent", "late", "skipped", "fault")
# Phase codes in the tick log: SETTLE holds a goal (the first setpoint after a
# move-to-start, the last one after the motion) until the arm is within its goal tolerance.
MOVE_TO_START, MOTION, SETTLE = 0, 1, 2
# REST (a live session only): the arm settled at a goal, holding it until the next change.
REST = 3
PHASE_NAMES = ("move_to_start", "motion", "settle", "rest")


class TickLog:
    """One row per tick: preallocated arrays, filled in place by the streamer.

    tick (N,) int, phase (N,) int8 (0 move-to-start, 1 motion, 2 settle), status (N,) int8 (see
    ``STATUS_NAMES``), scheduled (N,) s and actual (N,) s since t0 (actual is wall time,
    NaN for a skipped tick), commanded (N, J) rad, measured (N, J) rad (NaN when not read).
    ``n`` rows are valid.
    """

    def __init__(self, n_ticks: int, joint_names, rate_hz: float):
        j = len(joint_names)
        self.joint_names = list(joint_names)
        self.rate_hz = float(rate_hz)
        self.tick = np.arange(n_ticks)
        self.phase = np.full(n_ticks, MOTION, dtype=np.int8)
        self.status = np.zeros(n_ticks, dtype=np.int8)
        self.scheduled = np.empty(n_ticks)
        self.actual = np.full(n_ticks, np.nan)
        self.commanded = np.empty((n_ticks, j))
        self.measured = np.full((n_ticks, j), np.nan)
        self.n = 0

    def rows(self) -> dict[str, np.ndarray]:
        n = self.n
        return {"tick": self.tick[:n], "phase": self.phase[:n], "status": self.status[:n],
                "scheduled": self.scheduled[:n], "actual": self.actual[:n],
                "commanded": self.commanded[:n], "measured": self.measured[:n]}

    @staticmethod
    def check_path(path: Path, key: str) -> Path:
        """``path`` if it ends in a log format (.csv, .npz), else an InputError at ``key``."""
        if path.suffix.lower() not in LOG_FORMATS:
            raise InputError("unknown log format", key=key, value=str(path),
                             expected=f"a file ending in {' or '.join(LOG_FORMATS)}")
        return path

    def csv_header(self) -> str:
        """The CSV's first line (no newline): tick, phase, status, scheduled, actual, then
        ``cmd_JOINT`` and ``meas_JOINT`` per joint."""
        header = ["tick", "phase", "status", "scheduled", "actual"]
        header += [f"cmd_{n}" for n in self.joint_names] + [f"meas_{n}" for n in self.joint_names]
        return ",".join(header)

    def write_csv_rows(self, f, start: int, stop: int, every: int = 1) -> None:
        """Append rows ``start:stop`` (every ``every``-th of them) to the open text file
        ``f`` as CSV lines."""
        if stop <= start:
            return
        r = slice(start, stop, every)
        table = np.column_stack([self.tick[r], self.phase[r], self.status[r],
                                 self.scheduled[r], self.actual[r], self.commanded[r],
                                 self.measured[r]])
        fmt = ["%d", "%d", "%d", "%.6f", "%.6f"] + ["%.6f"] * (2 * len(self.joint_names))
        np.savetxt(f, table, fmt=fmt, delimiter=",")

    #: rows written per step of a CSV (a progress report between steps)
    CSV_CHUNK = 50_000

    def save(self, path: str | Path, events=None, every: int = 1, progress=None) -> Path:
        """Write the valid rows as ``.npz`` (arrays) or ``.csv`` (one line per tick);
        ``events`` (tick, kind, accepted, note) tuples go into the ``.npz`` (a CSV's
        events are its side file, see :class:`LogWriter`).  ``every`` > 1 keeps the
        first row and every ``every``-th after it (ticks keep their numbers);
        ``progress(rows written, rows)`` is called as the file is written."""
        path = Path(path)
        rows = self.rows()
        total = len(range(0, self.n, every))
        if progress is not None:
            progress(0, total)
        if path.suffix.lower() == ".npz":
            extra = {} if events is None else _event_arrays(events)
            np.savez(path, joint_names=np.array(self.joint_names), rate_hz=self.rate_hz,
                     **{k: v[::every] for k, v in rows.items()}, **extra)
        else:
            step = self.CSV_CHUNK * every
            with open(path, "w") as f:
                f.write(self.csv_header() + "\n")
                for start in range(0, self.n, step):
                    self.write_csv_rows(f, start, min(start + step, self.n), every)
                    if progress is not None:
                        progress(len(range(0, min(start + step, self.n), every)), total)
        if progress is not None:
            progress(total, total)
        return path

    @staticmethod
    def estimated_bytes(n_rows: int, n_joints: int, rate_hz: float, path: str | Path,
                        every: int = 1) -> int:
        """About how many bytes :meth:`save` writes for ``n_rows`` ticks of ``n_joints``
        at ``rate_hz`` to ``path``, keeping every ``every``-th (.npz: the arrays' bytes;
        .csv: the characters of typical rows)."""
        rows = len(range(0, n_rows, every))
        if Path(path).suffix.lower() == ".npz":
            return rows * (8 + 1 + 1 + 8 + 8 + 16 * n_joints)
        # tick, phase, status and 6 commas; two times to 6 decimals; 2J angles like -0.123456
        time_digits = len(f"{n_rows / rate_hz:.6f}")
        return rows * (len(str(max(n_rows, 1))) + 4 + 2 * time_digits + 2 + 2 * n_joints * 10)

    @staticmethod
    def load(path: str | Path) -> dict[str, Any]:
        """Read a log written by :meth:`save` back as a dict of arrays."""
        path = Path(path)
        if path.suffix.lower() == ".npz":
            with np.load(path) as z:
                return {k: z[k] for k in z.files}
        with open(path) as f:
            header = f.readline().strip().split(",")
        with warnings.catch_warnings():     # a run that sent nothing has a header only
            warnings.simplefilter("ignore", UserWarning)
            data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
        data = data.reshape(-1, len(header))
        j = (len(header) - 5) // 2
        return {"tick": data[:, 0].astype(int), "phase": data[:, 1].astype(int),
                "status": data[:, 2].astype(int), "scheduled": data[:, 3],
                "actual": data[:, 4], "commanded": data[:, 5:5 + j],
                "measured": data[:, 5 + j:], "joint_names": [h[4:] for h in header[5:5 + j]]}


class LiveLog(TickLog):
    """A :class:`TickLog` of unknown length: :meth:`row` grows the arrays (doubling) so
    row ``k`` exists; rows before ``n`` are complete."""

    def __init__(self, joint_names, rate_hz: float, capacity: int = 1024):
        super().__init__(capacity, joint_names, rate_hz)
        # a skipped tick commands nothing: NaN, as in the rows row() grows (the first
        # rows were uninitialised memory, a skipped tick logged as commanded 0)
        self.commanded.fill(np.nan)

    def row(self, k: int) -> None:
        """Make row ``k`` (and every row before it) exist."""
        size = len(self.tick)
        if k < size:
            return
        new = max(2 * size, k + 1)
        self.tick = np.arange(new)
        for name, fill in (("phase", None), ("status", None), ("scheduled", None),
                           ("actual", np.nan), ("commanded", np.nan), ("measured", np.nan)):
            old = getattr(self, name)
            grown = np.zeros((new,) + old.shape[1:], dtype=old.dtype) if fill is None \
                else np.full((new,) + old.shape[1:], fill, dtype=old.dtype)
            grown[:size] = old
            setattr(self, name, grown)


def events_path(path: str | Path) -> Path:
    """The side file of a live log's events: ``<stem>.events.csv`` next to ``path``."""
    path = Path(path)
    return path.with_name(f"{path.stem}.events.csv")


def live_log_paths(path: str | Path) -> list[Path]:
    """Every file a live log at ``path`` writes: the log, its events side file and, for a
    ``.npz``, the ``<stem>.partial.csv`` its rows go to until the end."""
    path = Path(path)
    paths = [path, events_path(path)]
    if path.suffix.lower() == ".npz":
        paths.append(path.with_name(f"{path.stem}.partial.csv"))
    return paths


def in_tick_order(events) -> list:
    """(tick, kind, accepted, note) events sorted by tick, those of one tick as they
    came (a change arriving later may switch earlier than one already accepted)."""
    return sorted(events, key=lambda e: e[0])


def _event_arrays(events) -> dict[str, np.ndarray]:
    events = list(events)
    return {"event_tick": np.array([int(e[0]) for e in events], dtype=int),
            "event_kind": np.array([str(e[1]) for e in events], dtype=str),
            "event_accepted": np.array([bool(e[2]) for e in events], dtype=bool),
            "event_note": np.array([str(e[3]) for e in events], dtype=str)}


def load_events(path: str | Path) -> list[tuple[int, str, bool, str]]:
    """The events of a live log at ``path`` (.csv: its side file; .npz: its arrays), as
    (tick, kind, accepted, note) tuples; [] when it has none."""
    path = Path(path)
    if path.suffix.lower() == ".npz":
        with np.load(path) as z:
            if "event_tick" not in z.files:
                return []
            return [(int(t), str(k), bool(a), str(n)) for t, k, a, n in
                    zip(z["event_tick"], z["event_kind"], z["event_accepted"], z["event_note"])]
    side = events_path(path)
    if not side.exists():
        return []
    with open(side, newline="") as f:
        reader = csv.reader(f)
        next(reader, None)
        return [(int(r[0]), r[1], r[2] == "1", r[3]) for r in reader if len(r) == 4]


class LogWriter:
    """Writes a :class:`LiveLog` as the session goes: :meth:`flush` appends the rows
    completed since the last call to the CSV (``path``, or ``<stem>.partial.csv`` for a
    ``.npz`` log) and flushes the file; :meth:`event` appends one line to the events side
    file and flushes it; :meth:`close` writes what is left (the ``.npz`` at the end)."""

    def __init__(self, path: str | Path, log: LiveLog):
        self.path = Path(path)
        self.log = log
        self.npz = self.path.suffix.lower() == ".npz"
        paths = live_log_paths(self.path)
        self.events_path = paths[1]
        self.rows_path = paths[2] if self.npz else self.path
        self.written = 0
        self.events: list[tuple[int, str, bool, str]] = []
        self._rows = open(self.rows_path, "w")
        self._rows.write(log.csv_header() + "\n")
        self._rows.flush()
        self._events = open(self.events_path, "w", newline="")
        self._events_csv = csv.writer(self._events)
        self._events_csv.writerow(["tick", "kind", "accepted", "note"])
        self._events.flush()

    def flush(self) -> None:
        """Append the rows completed since the last flush and flush the file."""
        n = self.log.n
        if n > self.written:
            self.log.write_csv_rows(self._rows, self.written, n)
            self.written = n
            self._rows.flush()

    def event(self, tick: int, kind: str, accepted: bool, note: str) -> None:
        """Record one event (a switch, a refusal, a stop) now."""
        self.events.append((int(tick), str(kind), bool(accepted), str(note)))
        self._events_csv.writerow([int(tick), kind, int(bool(accepted)), note])
        self._events.flush()

    def close(self) -> Path:
        """Write the remaining rows (and the ``.npz``), the events in tick order; the
        log's path."""
        try:
            self.flush()
        finally:
            self._rows.close()
            self._events.close()
        ordered = in_tick_order(self.events)
        if ordered != self.events:
            self.events = ordered
            with open(self.events_path, "w", newline="") as f:
                out = csv.writer(f)
                out.writerow(["tick", "kind", "accepted", "note"])
                out.writerows([t, k, int(a), n] for t, k, a, n in ordered)
        if self.npz:
            self.log.save(self.path, events=self.events)
            self.rows_path.unlink(missing_ok=True)
        return self.path
