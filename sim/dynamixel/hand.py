"""The scripted hand: a recorded path that moves the shafts of servos without torque.

A hand file is CSV: a header ``time,ID,ID,...`` and one row per instant, the time in s
(from the chain's start, strictly increasing, the first >= 0) and each servo's shaft
position in ticks (a number; the Present Position it reads with Homing Offset 0)::

    time,11,12,13,14
    0.0,2048,2048,2048,2048
    1.5,2300,1900,2100,2048

On a robot with several buses a column names its servo ``NAME:ID`` (``left:1``); a bare
``ID`` is fine in a file for one bus.  Between rows the path is linear, before the first
row it is the first row, after the last row it is held.  ``#`` starts a comment line.

A chain given a hand (:class:`sim.dynamixel.bus.Chain`'s ``hand``) puts every servo of
the hand's columns on the path at the chain's clock (the time its physics has advanced:
lockstep, one ``lockstep_dt`` per goal-writing packet; realtime, the wall clock from the
first packet) whenever the servo's Torque Enable is 0, or it is in Current-based Position
mode with a Goal Current of at most :data:`COMPLIANT_FRACTION` of its Current Limit (the
compliant hold a hand overpowers); with torque on otherwise the servo holds and drives as
it would without a hand.  The hand never writes the control table: Present Position reads
the shaft it moved.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from trajgen.errors import ConfigError

#: Current-based Position with Goal Current <= this fraction of Current Limit: the hand
#: moves the shaft although torque is on (a compliant hold, as a hand feels it)
COMPLIANT_FRACTION = 0.25
#: largest |ticks| of a hand row: Goal Position's range in the multi-turn modes
MAX_TICKS = 1_048_575


class Hand:
    """A path of servo positions in time.  ``times`` (N,) s, strictly increasing;
    ``columns`` maps a servo, ``(bus or None, id)``, to its (N,) ticks."""

    def __init__(self, times, columns: dict, source: str | os.PathLike | None = None):
        self.times = np.asarray(times, dtype=float)
        self.columns = {key: np.asarray(v, dtype=float) for key, v in columns.items()}
        self.source = source

    @property
    def duration(self) -> float:
        """Time of the last row, s."""
        return float(self.times[-1])

    def ticks(self, column, t: float) -> float:
        """Position (ticks) of ``column`` at ``t`` s: linear between rows, held outside."""
        return float(np.interp(t, self.times, self.columns[column]))

    def velocity(self, column, t: float) -> float:
        """Slope (ticks/s) of ``column`` at ``t`` s: the row segment's, 0 outside."""
        times = self.times
        if times.size < 2 or t < times[0] or t >= times[-1]:
            return 0.0
        k = int(np.searchsorted(times, t, side="right")) - 1
        ticks = self.columns[column]
        return float((ticks[k + 1] - ticks[k]) / (times[k + 1] - times[k]))

    def for_bus(self, bus: str | None, ids, buses=()) -> dict[int, tuple]:
        """The columns of the servos ``ids`` of bus ``bus`` (None: a single bus), by id:
        ``NAME:ID`` columns of that bus and bare ``ID`` ones.  A bare id that several
        ``buses`` have is refused (ConfigError naming the column)."""
        out = {}
        for key in self.columns:
            name, dxl_id = key
            if name is not None and name != bus:
                continue
            if name is None and len(buses) > 1:
                raise ConfigError("a bare servo id on a robot with several buses",
                                  file=self.source, key="header", value=str(dxl_id),
                                  expected=f"NAME:ID with NAME one of {list(buses)}")
            if dxl_id in ids:
                out[dxl_id] = key
        return out

    def servos(self) -> list[tuple]:
        """Every column's (bus or None, id)."""
        return list(self.columns)


def _column(text: str, path, index: int):
    name, sep, dxl = text.strip().rpartition(":")
    where = dict(file=path, key=f"header[{index}]", value=text)
    if not dxl.strip().isdigit() or (sep and not name.strip()):
        raise ConfigError("not a servo column", **where,
                          expected="ID or NAME:ID, e.g. 11 or left:1")
    dxl_id = int(dxl)
    if not 0 <= dxl_id <= 252:
        raise ConfigError("servo id out of range", **where, expected="an id in 0..252")
    return (name.strip() or None, dxl_id)


def load_hand(path: str | os.PathLike) -> Hand:
    """Read a hand file (see the module docstring); ConfigError naming the file, the row
    or column and what was expected."""
    path = Path(path)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"cannot read the hand file ({getattr(exc, 'strerror', None) or exc})",
                          file=path) from None
    lines = [(n, line) for n, line in enumerate(text.splitlines(), 1)
             if line.strip() and not line.lstrip().startswith("#")]
    if not lines:
        raise ConfigError("empty hand file", file=path,
                          expected="a header time,ID,... and at least one row")
    n, header = lines[0]
    fields = [f.strip() for f in header.split(",")]
    if fields[0].lower() != "time" or len(fields) < 2:
        raise ConfigError("bad header", file=path, key="header", value=header,
                          expected="time,ID,ID,... (NAME:ID on several buses)")
    keys = [_column(f, path, i) for i, f in enumerate(fields[1:], 1)]
    twice = [k for k in keys if keys.count(k) > 1]
    if twice:
        raise ConfigError("servo column given twice", file=path, key="header",
                          value=f"{twice[0][0] + ':' if twice[0][0] else ''}{twice[0][1]}",
                          expected="each servo once")
    rows = []
    for n, line in lines[1:]:
        cells = [c.strip() for c in line.split(",")]
        where = dict(file=path, key=f"line {n}")
        if len(cells) != len(fields):
            raise ConfigError(f"{len(cells)} values", **where, value=line.strip(),
                              expected=f"{len(fields)}: the time and one per servo column")
        try:
            row = [float(c) for c in cells]
        except ValueError:
            raise ConfigError("not a number", **where, value=line.strip(),
                              expected="numbers: time in s, positions in ticks") from None
        if not all(math.isfinite(x) for x in row):
            raise ConfigError("not a finite number", **where, value=line.strip(),
                              expected="finite numbers")
        if rows and not row[0] > rows[-1][0]:
            raise ConfigError("times must be strictly increasing", **where, value=row[0],
                              expected=f"> {rows[-1][0]!r}")
        if not rows and row[0] < 0:
            raise ConfigError("time before the start", **where, value=row[0],
                              expected="a time >= 0 s")
        big = [x for x in row[1:] if abs(x) > MAX_TICKS]
        if big:
            raise ConfigError("ticks out of range", **where, value=big[0],
                              expected=f"positions within +-{MAX_TICKS} ticks")
        rows.append(row)
    if not rows:
        raise ConfigError("no rows", file=path,
                          expected="at least one row after the header")
    table = np.array(rows)
    return Hand(table[:, 0], {k: table[:, i + 1] for i, k in enumerate(keys)}, source=path)
