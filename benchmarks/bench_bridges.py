"""The figures of issue 23, measured here:

1. ROS round trip: trajgen motion -> JointTrajectory (whole nanoseconds) -> the
   controller's cubic rule -> trajgen, the largest difference at knots and between.
2. `dataset check`: episodes of 30 s at 30 fps, 6 joints, checked per second by the
   command on one process (--jobs 1) and on two (--jobs 2, its worker pool).
3. `--rerun`: a lockstep run of wave_hello at 500 Hz, the command's wall and CPU time
   with and without the recording; realtime 500 Hz late ticks with and without it,
   measured alternately in the same run; and the recording writer's CPU time before
   the realtime stream and during it (read from /proc: what it could take from the
   stream, a figure the load does not move as it moves the late ticks).
   Measured at load 6-9 on 2 CPUs (the closing note of issue 23 for a quiet machine):
   before this writer (main e1c5315: `import rerun` in a child started before the
   motion loads, waited for to its exit) lockstep x2.22 and x2.50 wall in two runs,
   x2.46 / x2.75 CPU, and 0.30-0.42 s of the writer's CPU inside the realtime stream;
   after (rerun-sdk's native layer only, the child started as the command line is
   read, leaving once the file is renamed) x1.04 and x1.44 wall (pairs x1.05 / x1.26),
   x1.34 / x1.53 CPU, 0.00-0.06 s inside the stream.  Late ticks at that load are the
   load's, with or without.

`python benchmarks/bench_bridges.py [REPS] [--only=ros|dataset|rerun]` (default 5 of
each, every part; the load average is printed beside each figure: the machine is
shared).
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
TRAJGEN = [sys.executable, "-m", "trajgen"]
#: the commands' environment: bytecode cached even where the shell says not to
#: (PYTHONDONTWRITEBYTECODE: each command would compile trajgen again, ~0.3 s of CPU,
#: and the writer's process too), as an installed trajgen runs
CHILD_ENV = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}


def round_trip():
    """trajgen motion -> JointTrajectory (whole nanoseconds) -> a bag on disk -> read back
    by trajgen as the controller reads it; the curve read back and the controller's own
    rule (term by term, ros2.controller_sample) against the original, at every knot and
    at 200,001 times between."""
    from trajgen.bridges import ros2
    from trajgen.motion import load_motion

    worst_rule = worst_read = 0.0
    with tempfile.TemporaryDirectory() as tmp:
        for name in ("wave_hello", "pick_and_place", "vx300s_reach", "untimed_sweep"):
            motion = load_motion(ROOT / "configs" / "motions" / f"{name}.toml")
            traj = motion.trajectory
            msg = ros2.message_from_trajectory(traj)
            bag = ros2.write_trajectory_bag(Path(tmp) / name, msg)
            back = ros2.load_ros_motion(bag, motion.robot).trajectory
            t = np.concatenate([np.linspace(traj.t0, traj.t_end, 200001), traj.times])
            pos, _, _ = ros2.controller_sample(msg, t)
            worst_rule = max(worst_rule, float(np.abs(pos - traj(t)).max()))
            worst_read = max(worst_read, float(np.abs(back(t) - traj(t)).max()))
    print(f"ROS round trip (4 motions through a bag, every knot and 200,001 times between): "
          f"max |difference| {worst_read:.2e} rad read back by trajgen, {worst_rule:.2e} rad "
          "by the controller's rule (target <= 1e-8)")


def _load() -> str:
    return "load average %.1f %.1f %.1f" % os.getloadavg()


def dataset_rate(reps: int):
    """`dataset check` of 20 episodes (30 s at 30 fps, 6 joints), --jobs 1 against --jobs 2
    (the same command, its worker pool), sampled and --fit; the command's wall time,
    interpreter start included, and the same with the start taken out (a check of one
    episode, measured alike)."""
    from lerobot_fixture import koch_episode, write_calibration, write_dataset

    with tempfile.TemporaryDirectory() as tmp:
        n = 20
        ds = write_dataset(Path(tmp) / "ds", [koch_episode(30.0, 30.0, s) for s in range(n)])
        cal = write_calibration(Path(tmp) / "cal.json")
        base = TRAJGEN + ["dataset", "check", str(ds), "--robot",
                          str(ROOT / "configs" / "robots" / "koch_v1_1.toml"),
                          "--calibration", str(cal), "--json"]

        def timed(argv) -> float:
            t0 = time.perf_counter()
            subprocess.run(argv, stdout=subprocess.DEVNULL)
            return time.perf_counter() - t0

        for fit in (False, True):
            extra = ["--fit"] if fit else []
            t = {1: [], 2: [], "start": []}
            for _ in range(reps):
                for jobs in (1, 2):
                    t[jobs].append(timed(base + extra + ["--jobs", str(jobs)]))
                t["start"].append(timed(base + extra + ["--jobs", "1", "--episode", "0"]))
            one, two = statistics.median(t[1]), statistics.median(t[2])
            start = statistics.median(t["start"])      # the command with one episode
            if start < min(one, two):
                net = (f"without the command's start (its run on one episode, {start:.2f} s): "
                       f"{(n - 1) / (one - start):.1f} and {(n - 1) / (two - start):.1f} "
                       f"episodes/s, x{(one - start) / (two - start):.2f}")
            else:
                net = (f"the command's start ({start:.2f} s on one episode) is not separable "
                       "from the work at this load")
            print(f"dataset check{' --fit' if fit else ''}: {n} episodes of 30 s x 30 fps x 6 "
                  f"joints: 1 process {n / one:.1f} episodes/s ({one:.2f} s), 2 processes "
                  f"(--jobs 2, 2 cores) {n / two:.1f} episodes/s ({two:.2f} s): x{one / two:.2f}; "
                  f"{net} (medians of {reps}; {_load()})")


def rerun_overhead(reps: int):
    """--rerun on a lockstep run (the command's wall time, and its CPU time with the
    writer's process, with and without, alternated after one untimed run of each), and
    realtime 500 Hz late / skipped ticks with and without (alternated)."""
    motion = ROOT / "configs" / "motions" / "wave_hello.toml"
    with tempfile.TemporaryDirectory() as tmp:
        def run(extra, clock="lockstep"):
            before = os.times()
            t0 = time.perf_counter()
            out = subprocess.run(TRAJGEN + ["run", str(motion), "--rate", "500", "--clock",
                                            clock, "--json", "--no-plot", "--quiet", "--log",
                                            f"{tmp}/l.csv", *extra],
                                 capture_output=True, text=True, env=CHILD_ENV)
            wall = time.perf_counter() - t0
            after = os.times()
            cpu = (after.children_user - before.children_user
                   + after.children_system - before.children_system)
            summary = json.loads(out.stdout)
            if clock == "lockstep" and (summary["stopped"] != "done"
                                        or (extra and "rerun" not in summary["files"])):
                raise SystemExit(f"the run did not end done with its files: {out.stderr}")
            return wall, cpu, summary

        run([])                              # untimed: the bytecode written, files cached
        run(["--rerun", f"{tmp}/warm.rrd"])
        plain, rec = [], []
        load = [os.getloadavg()[0]]
        for i in range(reps):
            plain.append(run([])[:2])
            rec.append(run(["--rerun", f"{tmp}/r{i}.rrd"])[:2])
            load.append(os.getloadavg()[0])
        a = statistics.median(w for w, _ in plain)
        b = statistics.median(w for w, _ in rec)
        ca = statistics.median(c for _, c in plain)
        cb = statistics.median(c for _, c in rec)
        pairs = statistics.median(r[0] / p[0] for p, r in zip(plain, rec))
        print(f"--rerun on a lockstep 500 Hz run of wave_hello (3001 ticks): command {a:.2f} s "
              f"without, {b:.2f} s with: x{b / a:.2f} wall (target <= 1.3; median of the "
              f"{reps} alternated pairs' ratios x{pairs:.2f}, +{b - a:.2f} s); CPU {ca:.2f} s "
              f"and {cb:.2f} s (the writer's process included): x{cb / ca:.2f} "
              f"(medians of {reps}; 1-min load {min(load):.1f}-{max(load):.1f}; {_load()})")
        late = {"without": [], "with": []}
        for i in range(reps):
            for label, extra in (("without", []), ("with", ["--rerun", f"{tmp}/rt{i}.rrd"])):
                summary = run(extra, "realtime")[2]
                late[label].append((summary["late"], summary["skipped"],
                                    summary["stopped"]))
        med = {k: (statistics.median(x[0] for x in v), statistics.median(x[1] for x in v))
               for k, v in late.items()}
        print(f"realtime 500 Hz late / skipped ticks of 3001 (each run: late, skipped, how "
              f"it ended): without {late['without']}, with {late['with']}; medians "
              f"{med['without']} and {med['with']} ({_load()})")
        spans = [writer_cpu(motion, f"{tmp}/w{i}.rrd", f"{tmp}/l.csv") for i in range(reps)]
        print(f"realtime 500 Hz with --rerun, the writer's CPU time: before the stream "
              f"{statistics.median(s[0] for s in spans):.2f} s, during it "
              f"{statistics.median(s[1] for s in spans):.2f} s (each run: "
              f"{[tuple(round(x, 2) for x in s) for s in spans]}; medians of {reps}; the "
              f"late ticks above move with the load, this does not; {_load()})")


#: the command run in-process, with the writer's CPU time read (/proc) as the stream
#: starts and as the recording is sent: (before, during) s on one line
_WRITER_CPU = """
import os, sys
import trajgen.bridges.rerun_process as rp
marks = {}
def cpu():
    f = open(f"/proc/{marks['pid']}/stat").read().rsplit(")", 1)[1].split()
    return (int(f[11]) + int(f[12])) / os.sysconf("SC_CLK_TCK")
start, write = rp.RecordingProcess.start, rp.RecordingProcess.write
spawn = getattr(rp.RecordingProcess, "_spawn", None)     # the early start (none before)
def spawned(self):
    spawn(self); marks["pid"] = self.proc.pid; return self
def started(self, **kw):
    start(self, **kw)
    marks.setdefault("pid", self.proc.pid)
    import trajgen.stream as st
    stream = st.Streamer._stream
    def streaming(s, *a, **k):
        marks["start"] = cpu(); return stream(s, *a, **k)
    st.Streamer._stream = streaming
    return self
def written(self, *a, **k):
    marks["end"] = cpu(); return write(self, *a, **k)
if spawn is not None:
    rp.RecordingProcess._spawn = spawned
rp.RecordingProcess.start = started
rp.RecordingProcess.write = written
from trajgen.cli import main
rc = main(sys.argv[1:])
print(rc, marks["start"], marks["end"] - marks["start"], file=sys.stderr)
"""


def writer_cpu(motion: Path, rrd: str, log: str) -> tuple[float, float]:
    """The writer's CPU time (s) before a realtime 500 Hz stream and during it (to the
    moment the recording is sent), by /proc: what it could take from the stream."""
    out = subprocess.run([sys.executable, "-c", _WRITER_CPU, "run", str(motion), "--rate",
                          "500", "--clock", "realtime", "--no-plot", "--quiet", "--log", log,
                          "--rerun", rrd], capture_output=True, text=True, env=CHILD_ENV)
    rc, before, during = out.stderr.split("\n")[-2].split()
    return float(before), float(during)


PARTS = {"ros": lambda reps: round_trip(), "dataset": dataset_rate, "rerun": rerun_overhead}


if __name__ == "__main__":
    args = sys.argv[1:]
    only = [a.split("=", 1)[1] for a in args if a.startswith("--only=")]
    numbers = [a for a in args if not a.startswith("--only=")]
    reps = int(numbers[0]) if numbers else 5
    for name in only or list(PARTS):
        PARTS[name](reps)
