"""A run, a live session or a teaching session as a Rerun recording (rerun-sdk, pinned):
``--rerun OUT.rrd``, or ``--rerun`` alone to spawn the viewer where there is a display.

Built from the tick log once the stream has ended (however it ended), so the tick loop
does not pay for it, in two steps: :func:`run_columns` / :func:`teach_columns` gather
every array the recording holds (numpy and MuJoCo only: no rerun-sdk), and
:func:`write_columns` hands them to rerun-sdk's native layer as one chunk per entity
(what ``rr.send_columns`` sends) on two timelines, ``tick`` (the tick index) and
``time`` (its scheduled time, s).  A command writes through
:class:`trajgen.bridges.rerun_process.RecordingProcess`, whose child imports rerun-sdk
while the motion runs.  Entities:

- ``joints/JOINT/planned``, ``.../commanded``, ``.../measured`` (rad), and
  ``.../tolerance/low`` and ``.../tolerance/high``: the commanded setpoint -+ the
  joint's path tolerance, the band the measured curve must stay in; in a live session
  ``planned`` is each accepted change's plan over its own course from its switch tick
  (where a later change cut it short, two rows share a tick);
- ``events``: text at the tick it happened: the phases (move-to-start, motion, settle),
  the keyframes passed, a live session's switches, refusals and dropped clients,
  keyframes taken by teach, the fault or signal that ended it;
- ``tool/commanded`` and ``tool/measured``: the tool tip's path (m), where the model has
  a tool site;
- ``arm/bodies`` and ``arm/links``: the arm in 3D posed on every tick (the measured pose,
  the commanded one where nothing was read): each MJCF body's origin and a segment from
  each body to its parent, by MuJoCo's forward kinematics.  (Rerun's own MJCF loader
  draws meshes but poses the model only through per-joint transforms; the body frames
  of the same model serve here with no second reading of the file.)
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from trajgen.bridges import optional_import, require
from trajgen.errors import InputError

#: what ``--rerun`` without a path means: spawn the viewer
SPAWN = "spawn"
#: the longest a live plan is drawn from its switch tick (ticks past the log's last are
#: not drawn either)
MAX_PLAN_S = 60.0


def check_rerun_output(value, key: str = "--rerun") -> Path | None:
    """The .rrd to write (None: spawn the viewer, which needs a display); the library
    must be installed (found, not imported).  Bad input otherwise."""
    require("rerun", key=key)
    if value == SPAWN:
        if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
            raise InputError("no display to spawn the Rerun viewer on", key=key,
                             expected="--rerun OUT.rrd to write a recording (open it with "
                                      "`rerun OUT.rrd`)")
        return None
    path = Path(value)
    if path.suffix.lower() != ".rrd":
        raise InputError("a Rerun recording is a .rrd file", key=key, value=str(path),
                         expected="a path ending in .rrd")
    return path


def partial_path(path: Path) -> Path:
    """Where the recording of ``path`` is written until it is complete (then renamed):
    ``OUT.rrd.partial``, so a recording cut short never looks like a whole one."""
    return path.with_name(path.name + ".partial")


# ------------------------------------------------------------------ the columns (no sdk)
def _empty(names, rate_hz: float) -> dict:
    return {"rate_hz": float(rate_hz), "names": list(names), "curves": [], "events": [],
            "tool": [], "arm": None}


def _curves(cols: dict, label: str, ticks, times, values) -> None:
    """One curve per joint, ``joints/JOINT/label``: values (N, J) at ticks (N,)."""
    ticks, times = np.asarray(ticks, np.int64), np.asarray(times, float)
    if ticks.size == 0:
        return
    for j, name in enumerate(cols["names"]):
        cols["curves"].append((f"joints/{name}/{label}", ticks, times,
                               np.ascontiguousarray(values[:, j], dtype=float)))


def _arm(cols: dict, arm, ticks, times, q) -> None:
    """Every MJCF body's origin (n, nb, 3) per tick, by forward kinematics of ``q``
    (n, J); ``arm`` = (model, joint_map)."""
    if arm is None or len(q) == 0:
        return
    from trajgen.backends.mujoco.model import import_mujoco, reset_to_keyframe

    mujoco = import_mujoco()
    model, joint_map = arm
    data = mujoco.MjData(model)
    reset_to_keyframe(model, data, joint_map.keyframe)
    points = np.empty((len(q), model.nbody - 1, 3))       # the world body left out
    for i in range(len(q)):
        data.qpos[joint_map.qpos] = q[i]
        mujoco.mj_kinematics(model, data)
        points[i] = data.xpos[1:]
    cols["arm"] = (np.asarray(ticks, np.int64), np.asarray(times, float), points,
                   np.asarray(model.body_parentid[1:], np.int64))


def run_columns(log, *, plans=(), path_tolerance=None, events=(), tool_paths=None,
                arm=None) -> dict:
    """The columns of a run's or a live session's ``log`` (a TickLog).

    plans: (first tick, trajectory, its time at that tick, last tick or None) each,
    sampled at the log's ticks from the first to the last (None: to the trajectory's end)
    as ``planned``; path_tolerance: (J,) rad, the band around the commanded curve;
    events: (tick, text) pairs (the phases are added); tool_paths: (commanded (N, 3),
    measured (M, 3)) m or None; arm: (model, joint_map) of the MJCF, or None."""
    from trajgen.log import LATE, PHASE_NAMES

    rows = log.rows()
    rate = float(log.rate_hz)
    cols = _empty(log.joint_names, rate)
    ticks, times = rows["tick"], rows["scheduled"]
    sent = rows["status"] <= LATE
    read = np.isfinite(rows["measured"]).all(axis=1)
    _curves(cols, "commanded", ticks[sent], times[sent], rows["commanded"][sent])
    _curves(cols, "measured", ticks[read], times[read], rows["measured"][read])
    last = int(ticks[-1]) if ticks.size else -1
    planned_t, planned_k, planned_q = [], [], []
    for first, traj, t_first, until in plans:
        end = first + int(np.ceil(min(traj.t_end - t_first, MAX_PLAN_S) * rate))
        end = min(end if until is None else until, last)
        k = np.arange(int(first), end + 1)
        if k.size:
            planned_k.append(k)
            planned_t.append(k / rate)
            planned_q.append(traj(np.minimum(t_first + (k - first) / rate, traj.t_end)))
    if planned_k:
        _curves(cols, "planned", np.concatenate(planned_k), np.concatenate(planned_t),
                np.concatenate(planned_q))
    if path_tolerance is not None:
        for side, sign in (("low", -1.0), ("high", 1.0)):
            band = rows["commanded"][sent] + sign * np.asarray(path_tolerance, float)
            _curves(cols, f"tolerance/{side}", ticks[sent], times[sent], band)
    phase = rows["phase"]
    texts = [(int(ticks[k]), f"phase {PHASE_NAMES[int(phase[k])]}")
             for k in (np.flatnonzero(np.r_[True, phase[1:] != phase[:-1]])
                       if phase.size else [])]
    cols["events"] = sorted(texts + [(int(k), str(t)) for k, t in events],
                            key=lambda e: e[0])
    if tool_paths is not None:
        for label, xyz in zip(("commanded", "measured"), tool_paths):
            if xyz is not None and len(xyz) > 1:
                cols["tool"].append((f"tool/{label}", np.asarray(xyz, float)))
    q = np.where(read[:, None], rows["measured"], rows["commanded"])
    _arm(cols, arm, ticks, times, q)
    return cols


def teach_columns(names, rate_hz: float, times, positions, events=(), *, tool=None,
                  arm=None) -> dict:
    """The columns of a teaching session: the measured curves (positions (N, J) rad at
    times (N,) s, tick = time x rate), events (tick, text) (the keyframes taken), the
    measured tool path (N, 3) m or None, the arm posed on every tick."""
    cols = _empty(names, rate_hz)
    times = np.asarray(times, float)
    ticks = np.rint(times * rate_hz).astype(np.int64)
    positions = np.asarray(positions, float).reshape(len(times), len(names))
    _curves(cols, "measured", ticks, times, positions)
    cols["events"] = sorted([(int(k), str(t)) for k, t in events], key=lambda e: e[0])
    if tool is not None and len(tool) > 1:
        cols["tool"].append(("tool/measured", np.asarray(tool, float)))
    _arm(cols, arm, ticks, times, positions)
    return cols


# ----------------------------------------------------------------- the sdk (rerun-sdk)
#: what each column is, as rerun-sdk's archetypes describe it: (component, archetype,
#: component type)
SCALARS = ("Scalars:scalars", "rerun.archetypes.Scalars", "rerun.components.Scalar")
TEXT = ("TextLog:text", "rerun.archetypes.TextLog", "rerun.components.Text")
POSITIONS = ("Points3D:positions", "rerun.archetypes.Points3D",
             "rerun.components.Position3D")
STRIPS = ("LineStrips3D:strips", "rerun.archetypes.LineStrips3D",
          "rerun.components.LineStrip3D")


def prepare() -> None:
    """Load now what a first write would load: pyarrow, and what its first conversion
    of a numpy array imports (numpy.ma, 0.05-0.08 s), for a writer that waits."""
    pa = optional_import("pyarrow", key="--rerun")
    pa.array(np.zeros(1), pa.float64())


def write_columns(path: Path | None, cols: dict, application: str = "trajgen") -> Path | None:
    """Write the recording of ``cols`` (:func:`run_columns`) to ``path``, through its
    :func:`partial_path` renamed once its footer is written (None: to a spawned viewer).

    The chunks go straight to rerun-sdk's native layer (``rerun_bindings``, with
    pyarrow: 0.2-0.3 s to import against 0.45-1.0 s for ``import rerun``, which builds
    every archetype class first), built as ``rr.send_columns`` builds them for the
    archetypes named above (a test holds the file equal to the SDK's, chunk by chunk);
    no wrapper that could turn an error into a warning sits between, so whatever
    cannot be logged raises (strict mode).  Spawning the viewer goes through the SDK
    (``rr.RecordingStream.spawn``), which finds and starts the viewer."""
    import uuid

    bindings = optional_import("rerun_bindings", key="--rerun")
    pa = optional_import("pyarrow", key="--rerun")
    partial = None if path is None else partial_path(Path(path))
    if partial is None:
        rr = optional_import("rerun", key="--rerun")
        stream = rr.RecordingStream(application, send_properties=False)
        stream.spawn()
        rec = stream.to_native()
    else:
        rec = bindings.new_recording(application_id=application,
                                     recording_id=uuid.uuid4().hex, make_default=False,
                                     make_thread_default=False, default_enabled=True,
                                     send_properties=False)
        bindings.save(str(partial), None, rec)
    try:
        _send(bindings, pa, rec, cols)
        bindings.flush(recording=rec)
    except BaseException:
        if partial is not None:
            bindings.disconnect(recording=rec)
            partial.unlink(missing_ok=True)     # no recording rather than a cut one
        raise
    bindings.disconnect(recording=rec)          # a file: its footer written, closed
    if partial is None:
        return None
    if not bindings.check_for_rrd_footer(str(partial)):
        partial.unlink(missing_ok=True)
        raise OSError(f"{partial}: rerun-sdk closed the file without its footer")
    os.replace(partial, path)
    return path


def _send(bindings, pa, rec, cols: dict) -> None:
    """Every column of ``cols`` as one chunk per entity on the ``tick`` and ``time``
    timelines (the tool paths static): ValueError naming the entity for an array of
    the wrong shape or length."""
    def component(spec):
        return bindings.ComponentDescriptor(spec[0], archetype=spec[1],
                                            component_type=spec[2])

    def rows(values, lengths=None):
        """One row per tick: ``values`` (an arrow array) split by ``lengths``
        (None: one each), as ``ComponentColumn.partition`` does."""
        n = len(values) if lengths is None else len(lengths)
        offsets = (np.arange(n + 1, dtype=np.int32) if lengths is None else
                   np.concatenate([[0], np.cumsum(lengths)]).astype(np.int32))
        return pa.ListArray.from_arrays(pa.array(offsets, pa.int32()), values)

    vec3_type = pa.list_(pa.field("item", pa.float32(), nullable=False), 3)

    def vec3(entity, xyz):
        xyz = np.asarray(xyz)
        if xyz.ndim != 2 or xyz.shape[1] != 3:
            raise ValueError(f"{entity}: 3D points are (N, 3), got shape {xyz.shape}")
        return pa.FixedSizeListArray.from_arrays(
            pa.array(np.ascontiguousarray(xyz, np.float32).ravel(), pa.float32()),
            type=vec3_type)

    def strips(entity, xyz, points_each):
        """(N * points_each, 3) points as N line strips."""
        n = len(xyz) // points_each
        return pa.ListArray.from_arrays(
            pa.array(np.arange(0, n * points_each + 1, points_each, dtype=np.int32)),
            vec3(entity, xyz),
            type=pa.list_(pa.field("item", vec3_type, nullable=False)))

    def send(entity, ticks, times, spec, column):
        ticks, times = np.asarray(ticks, np.int64), np.asarray(times, float)
        if not (len(ticks) == len(times) == len(column)):
            raise ValueError(f"{entity}: {len(ticks)} ticks, {len(times)} times and "
                             f"{len(column)} rows: one row per tick")
        bindings.send_arrow_chunk(
            entity,
            timelines={"tick": pa.array(ticks, pa.int64()),
                       "time": pa.array((times * 1e9).astype("timedelta64[ns]"),
                                        pa.duration("ns"))},
            components={component(spec): column}, recording=rec)

    for entity, ticks, times, values in cols["curves"]:
        values = np.asarray(values, float)
        if values.ndim != 1:
            raise ValueError(f"{entity}: a curve is one value per tick, got shape "
                             f"{values.shape}")
        send(entity, ticks, times, SCALARS, rows(pa.array(values, pa.float64())))
    if cols["events"]:
        k = np.array([e[0] for e in cols["events"]], np.int64)
        send("events", k, k / cols["rate_hz"], TEXT,
             rows(pa.array([str(e[1]) for e in cols["events"]], pa.string())))
    for entity, xyz in cols["tool"]:
        bindings.log_arrow_msg(entity, components={
            component(STRIPS): strips(entity, xyz, len(xyz))}, static_=True, recording=rec)
    if cols["arm"] is not None:
        ticks, times, points, parent = cols["arm"]
        points = np.asarray(points, float)
        if points.ndim != 3 or points.shape[2] != 3:
            raise ValueError(f"arm/bodies: body origins are (ticks, bodies, 3), got shape "
                             f"{points.shape}")
        n, nb = points.shape[:2]
        ends = np.concatenate([np.zeros((n, 1, 3)), points], axis=1)[:, parent]
        lengths = np.full(n, nb)
        send("arm/bodies", ticks, times, POSITIONS,
             rows(vec3("arm/bodies", points.reshape(-1, 3)), lengths))
        segments = np.stack([points, ends], axis=2).reshape(-1, 3)   # (n * nb * 2, 3)
        send("arm/links", ticks, times, STRIPS,
             rows(strips("arm/links", segments, 2), lengths))


def write_run(path: Path | None, log, *, trajectory=None, path_tolerance=None,
              events=(), tool_paths=None, arm=None, application: str = "trajgen") -> Path | None:
    """Write the recording of a run's ``log`` (a TickLog) to ``path`` (None: the viewer),
    in this process.  trajectory: the plan, sampled at the motion's ticks as
    ``planned``; the rest as :func:`run_columns`."""
    return write_columns(path, run_columns(log, plans=motion_plan(log, trajectory),
                                           path_tolerance=path_tolerance, events=events,
                                           tool_paths=tool_paths, arm=arm), application)


def motion_plan(log, trajectory) -> list:
    """The ``plans`` of :func:`run_columns` for a run: ``trajectory`` over the motion's
    ticks (none without a trajectory or a motion phase)."""
    from trajgen.log import MOTION

    rows = log.rows()
    motion = np.flatnonzero(rows["phase"] == MOTION)
    if trajectory is None or not motion.size:
        return []
    ticks = rows["tick"][motion]
    return [(int(ticks[0]), trajectory, float(trajectory.t0), int(ticks[-1]))]
