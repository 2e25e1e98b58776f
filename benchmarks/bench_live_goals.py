"""Benchmark: random in-limit live goals on each shipped single-arm robot (issue 20).

For each shipped single-arm robot config in configs/robots (every one but
``aloha_vx300s``, the bimanual pair: two arms on two buses, whose arm is vx300s's), N
sessions (``--sessions``, default 5) of the real command line, ``trajgen live CONFIG
--clock realtime --socket PATH`` (the MuJoCo backend, feed-forward on), each driven over
its socket with the JSON-lines protocol: ``--goals`` (default 20) ``move_to``s to random
goals drawn uniformly inside the joint limits (seeded: the same goals for every variant),
each followed by a ``wait`` for its duration and a settle, then a ``state``.  A goal is
drawn again where the arm at it, or on the straight joint-space line to it from the goal
before, would be in the floor (the MJCF's contacts, checked at 24 points): the floor is
no joint limit, and a live move into it is blocked, not followed.  While the sessions
run, ``--burners`` (default 1) busy-looping processes keep one CPU busy each.

Counted per robot and variant: tolerance faults (the session ended on its path or goal
tolerance), refusals of the in-limit goals (``{"ok": false}`` to a move_to, with the
reasons), goals reached (``state`` after the settle: every joint within its
goal_tolerance of the goal) and the worst tracking error (the summary's per-joint max)
as a fraction of the joint's path tolerance.  The peer, in the same run, on the same
goals: the same sessions with ``--no-feedforward`` (``--peer-sessions``, default as many;
0: none).  The figure (issue 20): with feed-forward 0 tolerance faults and 0 refusals in 5
sessions each.

Measured with the range rule (issue 20, 2026-12-25, branch i20-range: the joint limits
inset from the servos' ranges, trajgen/range_rule.py; ``--sessions 2 --peer-sessions 0``,
one robot at a time, twice: A before the heap freeze of trajgen.realtime.frozen_heap, B
with it; 20 goals, 1 busy process, the 2-CPU machine shared with other jobs, 1-min load
4.5-8.7 in A, 7.4-8.7 in B):

* refusals of in-limit goals: 0 of the 244 goals sent (A: koch 2, vx300s 22, wx250s 36,
  wx250s_smooth 30, omx 40; B: 20, 25, 23, 36, 10); none for the servo's range;
* tolerance faults, A / B of 2 sessions: koch 2 / 1, vx300s 1 / 1, wx250s 0 / 0,
  wx250s_smooth 0 / 0, omx 0 / 2; stall faults (no setpoint for 105 ms) A / B: koch 0 / 1,
  vx300s 1 / 0, wx250s 1 / 1, wx250s_smooth 1 / 2, omx 0 / 0.  Every tolerance fault but
  one came within 0.3 s after late or skipped ticks; the one that did not: vx300s waist
  0.091 rad (tolerance 0.08) in B, one late tick in that session (not explained);
* the skipped ticks come in runs of 19-20 (95-100 ms), also in a live session with no
  client and no motion (2 runs in 29 s at load 7), with the streaming thread under
  SCHED_FIFO 49 and hardly waiting for a CPU (5 ms of run-queue wait in 6 s).  In an
  idle 40 s session watched by a separate process sampling every thread's state every
  ~50 ms, the stream's 19-tick stall and its 2-tick one fell on gaps of 183 and 150 ms
  in the watcher's own samples (times matched to about 0.3 s; one more watcher gap,
  139 ms, came with no stall, and three single skipped ticks with no gap): the whole
  machine stopped there (the VM's CPUs not running, most likely: steal time in
  /proc/stat grows in bursts), which no priority inside it can overcome.  A full garbage collection was one cause of trajgen's own: 26 ms in
  the streaming thread, 4 skipped ticks; the session's heap is now frozen while it
  streams.

Before the range rule (issue 20, 2026-12-25, the shipped limits from the torque rule, 5 sessions with
feed-forward and 1 without per robot, 20 goals, 1 busy process, the 2-CPU machine shared
with other jobs: 1-min load 9-11 for koch and omx, 3.7-4.9 for the rest; koch and omx from a
first run that stopped at vx300s, the rest from a second):

* refusals of in-limit goals with feed-forward: 0 for the torque (the feed-forward's torque
  check refused 9-10 of 20 on wx250s and 4 on vx300s at the old limits, lockstep); 2 left
  for the servo's range: koch shoulder_lift setpoint -0.6022 beyond its ctrlrange -0.6 and
  wx250s_smooth elbow -2.1479 beyond -2.1467 (a goal within the gravity offset of a
  limit; see docs/feedforward.md);
* tolerance faults with feed-forward: koch 4/5, omx 2/5, vx300s 2/5, wx250s 0/5,
  wx250s_smooth 0/5; all but one within 0.3 s after late or skipped ticks of the stream
  (20-231 a session), and the stall faults (no setpoint for 105 ms: koch 1, omx 3,
  wx250s 2, wx250s_smooth 1) are the machine's; one koch shoulder_pan fault (0.124 rad,
  tolerance 0.08) came with no late tick within 0.3 s and did not come again on a rerun of
  those goals, which faulted after late ticks instead (not explained);
* the worst tracking error outside 0.3 s after a late tick, with / without feed-forward
  (x path tolerance): koch 0.17 (1.54 with the fault above) / 0.79, omx 0.11 / 0.58,
  vx300s 0.40 / 0.69, wx250s 0.09 / 0.27, wx250s_smooth 0.12 / 0.29; in lockstep (no late
  ticks) with feed-forward 0.02-0.09 x, without 0.27-0.79 x (0.05-0.12x of it).

So on this machine the realtime figure is decided by the stream's late ticks, not by the
limits: in lockstep, 2 sessions each, the same goals give 0 faults and, but for the one
koch range refusal, 0 refusals.

    python benchmarks/bench_live_goals.py [--sessions 5] [--goals 20]
        [--robots wx250s,koch_v1_1] [--peer-sessions N] [--clock realtime|lockstep]
        [--burners 1] [--seed 0] [--only-session I] [--keep-logs DIR]
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from trajgen.robot import load_robot  # noqa: E402

ROBOTS_DIR = ROOT / "configs" / "robots"
#: configs that are not one arm (the bimanual pair's arm is vx300s.toml's)
NOT_SINGLE_ARM = {"aloha_vx300s": "two arms on two buses (each one vx300s.toml's arm)"}
#: s waited after a move's duration before its state is read (then, not there yet, up to
#: the robot's goal_time more)
SETTLE_S = 0.25
#: points on the line to a goal checked for floor contact
LINE_POINTS = 24
#: s after a late or skipped tick in which a tracking error (or a fault) is counted as the
#: stream's lateness, not the arm's: the servo held a stale setpoint while the plan went on
LATE_WINDOW_S = 0.3


def single_arm_configs() -> list[Path]:
    """The shipped robot configs of one arm (see NOT_SINGLE_ARM)."""
    return [p for p in sorted(ROBOTS_DIR.glob("*.toml")) if p.stem not in NOT_SINGLE_ARM]


def _burn(stop) -> None:
    x = 0
    while not stop.is_set():
        x = (x * 1103515245 + 12345) & 0xFFFFFFFF


class Floor:
    """Whether the arm of ``robot`` touches anything (the floor) at a pose: MuJoCo's
    contacts of its MJCF at q (J,) rad, the other joints at the initial keyframe."""

    def __init__(self, robot):
        import mujoco

        from trajgen.backends.mujoco.model import reset_to_keyframe, robot_model

        self.mujoco = mujoco
        self.model, self.map = robot_model(robot)
        self.data = mujoco.MjData(self.model)
        reset_to_keyframe(self.model, self.data, self.map.keyframe)
        self.qpos = np.array(self.data.qpos)

    def touches(self, q) -> bool:
        d = self.data
        d.qpos[:] = self.qpos
        d.qpos[self.map.qpos] = q
        self.mujoco.mj_forward(self.model, d)
        return d.ncon > 0


def goals(robot, floor: Floor, start, n: int, rng) -> np.ndarray:
    """(n, J) rad: goals uniform inside the joint limits, none (nor the straight line to
    it from the one before) in the floor."""
    out, prev = [], np.asarray(start, dtype=float)
    s = np.linspace(0.0, 1.0, LINE_POINTS)
    while len(out) < n:
        g = rng.uniform(robot.lower, robot.upper)
        if any(floor.touches(prev + x * (g - prev)) for x in s):
            continue
        out.append(g)
        prev = g
    return np.array(out)


class Client:
    """One JSON-lines client of a live session's Unix socket."""

    def __init__(self, path: Path, timeout: float = 120.0):
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        self.sock.settimeout(timeout)
        self.sock.connect(str(path))
        self.buf = b""
        self.summary = None

    def ask(self, cmd: dict) -> dict | None:
        """Send one command, return its answer (None: the session ended; the summary is
        then :attr:`summary`)."""
        if self.summary is not None:
            return None
        try:
            self.sock.sendall((json.dumps(cmd) + "\n").encode())
        except OSError:
            return None
        while True:
            line = self._line()
            if line is None:
                return None
            reply = json.loads(line)
            if reply.get("event") == "summary":
                self.summary = reply
                return None
            if "cmd" in reply or "ok" in reply:
                return reply

    def _line(self) -> str | None:
        while b"\n" not in self.buf:
            try:
                chunk = self.sock.recv(1 << 16)
            except OSError:
                return None
            if not chunk:
                return None
            self.buf += chunk
        line, self.buf = self.buf.split(b"\n", 1)
        return line.decode()

    def finish(self) -> dict | None:
        """quit, and the session's summary."""
        if self.summary is None:
            self.ask({"cmd": "quit"})
        while self.summary is None:
            line = self._line()
            if line is None:
                break
            reply = json.loads(line)
            if reply.get("event") == "summary":
                self.summary = reply
        self.sock.close()
        return self.summary


def session(config: Path, robot, targets: np.ndarray, clock: str, feedforward: bool,
            tmp: Path, keep: Path | None = None) -> dict:
    """One live session over its socket: every goal of ``targets`` (G, J) in turn."""
    sock = tmp / "live.sock"
    if sock.exists():
        sock.unlink()
    cmd = [sys.executable, "-m", "trajgen", "live", str(config), "--clock", clock,
           "--socket", str(sock), "--log", str(tmp / "live.csv")]
    if not feedforward:
        cmd.append("--no-feedforward")
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, cwd=ROOT)
    deadline = time.monotonic() + 60.0
    while not sock.exists():
        if proc.poll() is not None or time.monotonic() > deadline:
            out, err = proc.communicate(timeout=10)
            raise RuntimeError(f"live did not start: {err.strip()[-400:]}")
        time.sleep(0.05)
    client = Client(sock)
    rate = float(robot.rate_hz)
    refused, reasons, reached, missed, sent = 0, [], 0, [], 0
    tol = robot.goal_tolerance
    for g in targets:
        reply = client.ask({"cmd": "move_to", "positions": [float(x) for x in g]})
        if reply is None:
            break
        sent += 1
        if not reply.get("ok"):
            refused += 1
            reasons.append(reply.get("error", ""))
            continue
        wait = float(reply.get("duration", 0.0)) + SETTLE_S
        if client.ask({"cmd": "wait", "ticks": int(math.ceil(wait * rate))}) is None:
            break
        there, err = False, None
        for _ in range(2):
            state = client.ask({"cmd": "state"})
            if state is None:
                break
            m = np.array([np.nan if x is None else x for x in state["measured"]])
            err = np.abs(m - g)
            if np.all(err <= tol):
                there = True
                break
            if client.ask({"cmd": "wait",
                           "ticks": int(math.ceil(robot.goal_time * rate))}) is None:
                break
        if there:
            reached += 1
        elif client.summary is None and err is not None:
            j = int(np.nanargmax(err / tol))
            missed.append(f"{robot.joint_names[j]} {err[j]:.3f} rad off")
    summary = client.finish() or {}
    try:
        proc.wait(timeout=60)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
    fault = summary.get("fault")
    late = lateness(tmp / "live.csv", robot, fault)
    if keep is not None:
        keep.mkdir(parents=True, exist_ok=True)
        name = f"{config.stem}-{'ff' if feedforward else 'noff'}-{len(list(keep.iterdir()))}"
        for suffix in (".csv", ".events.csv"):
            src = tmp / f"live{suffix}"
            if src.exists():
                (keep / f"{name}{suffix}").write_bytes(src.read_bytes())
    tracking = summary.get("tracking") or {}
    ratios = {n: tracking[n]["max"] / float(robot.joints[i].path_tolerance)
              for i, n in enumerate(robot.joint_names) if n in tracking}
    worst = max(ratios, key=ratios.get) if ratios else None
    return {"sent": sent, "refused": refused, "reasons": reasons, "reached": reached,
            "missed": missed, "fault": fault,
            # a stall (no setpoint for longer than max_gap: the machine) is another fault,
            # even where the brake after it then trails
            "tolerance_fault": str(fault).startswith(("path tolerance", "goal tolerance")),
            "worst_joint": worst, "worst_ratio": ratios.get(worst, math.nan),
            "worst_error": tracking.get(worst, {}).get("max", math.nan),
            "late": summary.get("late", 0), "skipped": summary.get("skipped", 0),
            "p99_us": (summary.get("lateness_us") or {}).get("p99", math.nan),
            "exit": proc.returncode, **late}


def lateness(log: Path, robot, fault) -> dict:
    """From the session's tick log: whether the fault came within LATE_WINDOW_S after a
    late or skipped tick (``fault_after_late``), and the worst |commanded - measured| over
    path tolerance outside those windows (``clear_ratio``, its joint ``clear_joint``)."""
    import re

    from trajgen.log import LATE, SKIPPED

    try:
        rows = np.genfromtxt(log, delimiter=",", names=True)
    except (OSError, ValueError):
        return {"fault_after_late": None, "clear_ratio": math.nan, "clear_joint": None}
    rows = np.atleast_1d(rows)
    status = rows["status"].astype(int)
    bad = np.flatnonzero((status == LATE) | (status == SKIPPED))
    window = int(round(LATE_WINDOW_S * robot.rate_hz))
    near = np.zeros(len(rows), dtype=bool)
    for k in bad:
        near[k:k + window + 1] = True
    names = robot.joint_names
    err = np.column_stack([np.abs(rows[f"cmd_{n}"] - rows[f"meas_{n}"]) for n in names])
    ratio = err / np.array([j.path_tolerance for j in robot.joints])
    clear = np.where(near[:, None] | ~np.isfinite(ratio), 0.0, ratio)
    j = int(np.argmax(clear.max(axis=0)))
    after = None
    m = re.search(r"at tick (\d+)", str(fault or ""))
    if m:
        tick = int(m.group(1))
        after = bool(((bad <= tick) & (bad >= tick - window)).any())
    return {"fault_after_late": after, "clear_ratio": float(clear[:, j].max()),
            "clear_joint": names[j]}


def _line(name: str, rows: list[dict], goals_per: int) -> str:
    faults = sum(r["tolerance_fault"] for r in rows)
    other = [r["fault"] for r in rows if r["fault"] and not r["tolerance_fault"]]
    refused = sum(r["refused"] for r in rows)
    reached = sum(r["reached"] for r in rows)
    worst = max(rows, key=lambda r: r["worst_ratio"] if math.isfinite(r["worst_ratio"])
                else -1.0)
    med = float(np.median([r["worst_ratio"] for r in rows]))
    late = sum(r["late"] + r["skipped"] for r in rows)
    after = sum(bool(r["fault_after_late"]) for r in rows if r["tolerance_fault"])
    clear = max(r["clear_ratio"] for r in rows)
    return (f"{name:>16}: tolerance faults {faults}/{len(rows)} sessions, refusals "
            f"{refused}/{sum(r['sent'] for r in rows)} goals sent, reached "
            f"{reached}/{goals_per * len(rows)}; worst tracking {worst['worst_error']:.4f} rad "
            f"= {worst['worst_ratio']:.2f} x path tolerance ({worst['worst_joint']}; median "
            f"of sessions {med:.2f}); outside {LATE_WINDOW_S:g} s after a late tick "
            f"{clear:.2f} x; late+skipped ticks {late}; faults within {LATE_WINDOW_S:g} s "
            f"after a late tick {after}/{faults}"
            + (f"; other faults {other}" if other else ""))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sessions", type=int, default=5)
    parser.add_argument("--peer-sessions", type=int, default=None,
                        help="sessions with --no-feedforward (default: --sessions; 0 none)")
    parser.add_argument("--goals", type=int, default=20)
    parser.add_argument("--robots", default=None,
                        help="config stems, comma-separated (default: every single arm)")
    parser.add_argument("--clock", choices=("realtime", "lockstep"), default="realtime")
    parser.add_argument("--burners", type=int, default=1)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--only-session", type=int, default=None,
                        help="run only this session's goals (its index)")
    parser.add_argument("--keep-logs", type=Path, default=None, metavar="DIR",
                        help="copy each session's tick and event logs here")
    args = parser.parse_args()
    configs = single_arm_configs()
    if args.robots:
        wanted = args.robots.split(",")
        known = {p.stem: p for p in configs}
        bad = [w for w in wanted if w not in known]
        if bad:
            parser.error(f"unknown single-arm robot {bad[0]!r}: one of {sorted(known)}")
        configs = [known[w] for w in wanted]
    peers = args.sessions if args.peer_sessions is None else args.peer_sessions
    stop = multiprocessing.Event()
    burners = [multiprocessing.Process(target=_burn, args=(stop,), daemon=True)
               for _ in range(args.burners)]
    for p in burners:
        p.start()
    skipped = ", ".join(f"{k} ({v})" for k, v in NOT_SINGLE_ARM.items())
    print(f"single-arm robots: {', '.join(p.stem for p in configs)}; not counted: {skipped}")
    print(f"{args.sessions} sessions with feed-forward, {peers} without, {args.goals} goals "
          f"each, clock {args.clock}, {args.burners} busy process(es) on {os.cpu_count()} "
          f"CPUs, load average {os.getloadavg()[0]:.1f} at the start", flush=True)
    loads = []
    results: dict[str, dict[str, list[dict]]] = {}
    try:
        with tempfile.TemporaryDirectory() as tmpdir:
            tmp = Path(tmpdir)
            for config in configs:
                robot = load_robot(config)
                floor = Floor(robot)
                start = floor.qpos[floor.map.qpos]
                res = results[config.stem] = {"with": [], "without": []}
                for i in range(max(args.sessions, peers)):
                    if args.only_session is not None and i != args.only_session:
                        continue
                    rng = np.random.default_rng([args.seed, i, sum(config.stem.encode())])
                    targets = goals(robot, floor, start, args.goals, rng)
                    for variant, count in (("with", args.sessions), ("without", peers)):
                        if i >= count:
                            continue
                        r = session(config, robot, targets, args.clock, variant == "with",
                                    tmp, args.keep_logs)
                        loads.append(os.getloadavg()[0])
                        res[variant].append(r)
                        print(f"  {config.stem} {variant} feed-forward #{i}: fault "
                              f"{r['fault']}; refused {r['refused']} {r['reasons'][:3]}; "
                              f"reached {r['reached']}/{len(targets)} {r['missed'][:3]}; "
                              f"worst {r['worst_error']:.4f} rad ({r['worst_joint']}, "
                              f"{r['worst_ratio']:.2f} x tol; outside the late ticks' "
                              f"windows {r['clear_ratio']:.2f} x, {r['clear_joint']}); late+"
                              f"skipped {r['late'] + r['skipped']}, p99 {r['p99_us']:.0f} us"
                              + ("" if r["fault_after_late"] is None else
                                 f"; fault {'within' if r['fault_after_late'] else 'NOT within'}"
                                 f" {LATE_WINDOW_S:g} s after a late tick"), flush=True)
    finally:
        stop.set()
        for p in burners:
            p.join(5)
    print(f"load average during the run: median {np.median(loads):.1f}, max "
          f"{max(loads):.1f} (1-min, after each session, the burner included)")
    for name, res in results.items():
        print(f"{name}:")
        for variant in ("with", "without"):
            if res[variant]:
                print(_line(f"{variant} ff", res[variant], args.goals))
        w, wo = res["with"], res["without"]
        if w and wo:
            rw = max(r["worst_ratio"] for r in w)
            ro = max(r["worst_ratio"] for r in wo)
            fw = sum(r["tolerance_fault"] for r in w) / len(w)
            fo = sum(r["tolerance_fault"] for r in wo) / len(wo)
            print(f"{'':>16}  -> worst tracking with / without feed-forward {rw / ro:.3f}x; "
                  f"faulted sessions {fw:.0%} / {fo:.0%}")
    ok = all(sum(r["tolerance_fault"] for r in res["with"]) == 0
             and sum(r["refused"] for r in res["with"]) == 0 for res in results.values())
    print(f"figure (0 tolerance faults and 0 refusals with feed-forward): "
          f"{'met' if ok else 'NOT met'}")


if __name__ == "__main__":
    main()
