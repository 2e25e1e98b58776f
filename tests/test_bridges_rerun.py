"""`run --rerun OUT.rrd`: the recording opened with the pinned rerun-sdk's own reader
(rerun.chunk.RrdReader) has every entity, one row per tick of the log on each joint
curve, the events and the arm posed on every tick, and its footer; --rerun alone without
a display is bad input before anything opens.  The writer (rerun-sdk's native layer,
not ``import rerun``) writes what rerun-sdk's own API writes, chunk by chunk."""

from __future__ import annotations

import json
import subprocess
import sys
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rerun")
from rerun.chunk import RrdReader  # noqa: E402

from trajgen.cli import main  # noqa: E402
from trajgen.log import TickLog  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
WAVE = ROOT / "configs" / "motions" / "wave_hello.toml"
JOINTS = ["waist", "shoulder", "elbow", "forearm_roll", "wrist_angle", "wrist_rotate"]


def rows_by_entity(path: Path) -> tuple[Counter, list]:
    rows, events = Counter(), []
    for chunk in RrdReader(str(path)).stream():
        rows[chunk.entity_path] += chunk.num_rows
        if chunk.entity_path == "/events":
            batch = chunk.to_record_batch()
            for name in batch.schema.names:
                if name.endswith(":text"):
                    events += [t for cell in batch.column(name).to_pylist() for t in cell]
    return rows, events


def test_the_recording_has_every_entity_and_one_row_per_tick(tmp_path, capsys):
    rrd = tmp_path / "run.rrd"
    rc = main(["run", str(WAVE), "--json", "--no-plot", "--log", str(tmp_path / "r.csv"),
               "--rerun", str(rrd)])
    summary = json.loads(capsys.readouterr().out)
    assert rc == 0 and summary["files"]["rerun"] == str(rrd)
    log = TickLog.load(tmp_path / "r.csv")
    ticks = len(log["tick"])
    rows, events = rows_by_entity(rrd)
    for name in JOINTS:
        for curve in ("commanded", "measured", "planned", "tolerance/low", "tolerance/high"):
            assert rows[f"/joints/{name}/{curve}"] == ticks, (name, curve)
    assert rows["/arm/bodies"] == ticks and rows["/arm/links"] == ticks
    assert rows["/tool/commanded"] == 1 and rows["/tool/measured"] == 1
    assert events[0] == "phase motion"
    assert sum(e.startswith("keyframe ") for e in events) == 7
    import rerun_bindings

    assert rerun_bindings.check_for_rrd_footer(str(rrd))


def test_rerun_alone_without_a_display_is_bad_input(tmp_path, monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    rc = main(["run", str(WAVE), "--json", "--no-plot", "--log", str(tmp_path / "r.csv"),
               "--rerun"])
    out = json.loads(capsys.readouterr().out)
    assert rc == 2 and out["exit_code"] == 2 and "display" in out["error"]
    assert not (tmp_path / "r.csv").exists()
    rc = main(["run", str(WAVE), "--no-plot", "--rerun", str(tmp_path / "x.png")])
    assert rc == 2


# ------------------------------------------------------------ the writer against the SDK
def sdk_recording(path: Path, cols: dict) -> None:
    """The recording of ``cols`` written through rerun-sdk's own API (``rr.send_columns``
    with its archetypes' columns, ``rr.log`` for the static tool paths): the oracle."""
    import rerun as rr

    rec = rr.RecordingStream("trajgen", send_properties=False)
    rec.save(str(path))

    def columns(entity, ticks, times, archetype_columns):
        rr.send_columns(entity, indexes=[rr.TimeColumn("tick", sequence=ticks),
                                         rr.TimeColumn("time", duration=times)],
                        columns=archetype_columns, recording=rec, strict=True)

    for entity, ticks, times, values in cols["curves"]:
        columns(entity, ticks, times, rr.Scalars.columns(scalars=values))
    k = np.array([e[0] for e in cols["events"]], np.int64)
    columns("events", k, k / cols["rate_hz"],
            rr.TextLog.columns(text=[e[1] for e in cols["events"]]))
    for entity, xyz in cols["tool"]:
        rec.log(entity, rr.LineStrips3D([xyz]), static=True, strict=True)
    ticks, times, points, parent = cols["arm"]
    n, nb = points.shape[:2]
    ends = np.concatenate([np.zeros((n, 1, 3)), points], axis=1)[:, parent]
    segments = np.stack([points, ends], axis=2).reshape(-1, 2, 3)
    lengths = np.full(n, nb)
    columns("arm/bodies", ticks, times,
            rr.Points3D.columns(positions=points.reshape(-1, 3)).partition(lengths))
    columns("arm/links", ticks, times,
            rr.LineStrips3D.columns(strips=segments).partition(lengths))
    rec.flush()
    rec.disconnect()


def chunks(path: Path) -> dict:
    """entity -> [(static, [(field, arrow type, metadata)], {field: values})] of every
    chunk, by rerun-sdk's reader (row ids left out: they are unique per row logged)."""
    out: dict = {}
    for chunk in RrdReader(str(path)).stream():
        batch = chunk.to_record_batch()
        fields = [f for f in batch.schema if f.name != "rerun.controls.RowId"]
        out.setdefault(chunk.entity_path, []).append((
            chunk.is_static, [(f.name, str(f.type), dict(f.metadata or {})) for f in fields],
            {f.name: (batch.column(f.name).cast("int64") if str(f.type).startswith("duration")
                      else batch.column(f.name)).to_pylist() for f in fields}))
    return out


def test_the_writer_writes_what_the_sdk_writes(tmp_path):
    from trajgen.bridges.rerun import write_columns

    rng = np.random.default_rng(3)
    n, rate = 700, 250.0
    ticks = np.arange(n, dtype=np.int64) + 5
    times = ticks / rate
    sent = rng.random(n) > 0.1                       # some ticks have no row
    cols = {"rate_hz": rate, "names": ["a", "b"], "curves": [
        (f"joints/{j}/{label}", ticks[sent], times[sent], rng.normal(size=sent.sum()))
        for j in ("a", "b") for label in ("commanded", "tolerance/low")],
        "events": [(5, "phase motion"), (90, "keyframe 1"), (90, "refused move: no"),
                   (704, "signal SIGINT")],
        "tool": [("tool/commanded", rng.normal(size=(n, 3))),
                 ("tool/measured", rng.normal(size=(40, 3)))],
        "arm": (ticks, times, rng.normal(size=(n, 4, 3)), np.array([0, 1, 2, 2]))}
    ours = write_columns(tmp_path / "ours.rrd", cols)
    sdk_recording(tmp_path / "sdk.rrd", cols)
    theirs, mine = chunks(tmp_path / "sdk.rrd"), chunks(ours)
    assert sorted(mine) == sorted(theirs) and len(mine) == 9
    for entity in theirs:
        assert mine[entity] == theirs[entity], entity
    assert sum(len(c[2]["tick"]) for c in mine["/arm/links"] if "tick" in c[2]) == n


def test_the_writer_needs_no_import_of_rerun_and_refuses_a_bad_shape(tmp_path):
    # a file needs rerun-sdk's native layer only (``import rerun`` builds every archetype
    # class first: the larger part of the writer's start)
    code = ("import sys, numpy as np; from pathlib import Path; "
            "from trajgen.bridges.rerun import teach_columns, write_columns; "
            "cols = teach_columns(['a'], 100.0, np.arange(9) / 100.0, np.zeros((9, 1))); "
            f"write_columns(Path({str(tmp_path / 'r.rrd')!r}), cols); "
            "print('rerun' in sys.modules)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          cwd=ROOT, timeout=120)
    assert done.stdout.split() == ["False"], done.stderr
    rows, _ = rows_by_entity(tmp_path / "r.rrd")
    assert rows["/joints/a/measured"] == 9
    from trajgen.bridges.rerun import partial_path, teach_columns, write_columns

    cols = teach_columns(["a"], 100.0, np.arange(9) / 100.0, np.zeros((9, 1)))
    for bad, what in ((dict(cols, tool=[("tool/measured", np.zeros((3, 2)))]), "3D"),
                      (dict(cols, curves=[cols["curves"][0][:3] + (np.zeros(8),)]),
                       "one row per tick")):
        with pytest.raises(ValueError, match=what):
            write_columns(tmp_path / "bad.rrd", bad)
        assert not (tmp_path / "bad.rrd").exists()
        assert not partial_path(tmp_path / "bad.rrd").exists()
