"""`trajgen live`: JSON lines over a pipe, a Unix socket and localhost TCP, driving the
MuJoCo arm (lockstep) and the emulated Dynamixel chain (realtime); bad lines; a client
that disconnects; signals; the incremental log; the README's C client, compiled here."""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

from test_dynamixel_cli import WATCHDOG, emulate
from test_hardening_live import _connect
from trajgen.log import TickLog, load_events

ROOT = Path(__file__).resolve().parents[1]
ROBOT = ROOT / "configs" / "robots" / "wx250s.toml"
ENV = dict(os.environ, PYTHONPATH=str(ROOT))
GOAL = [0.3, -0.2, 0.25, 0.0, 0.15, 0.0]


class Live:
    """`trajgen live ROBOT *args` in its own process, spoken to over its stdin/stdout."""

    def __init__(self, *args):
        self.proc = subprocess.Popen([sys.executable, "-m", "trajgen", "live", str(ROBOT),
                                      *map(str, args)], cwd=ROOT, env=ENV,
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True, bufsize=1)

    def ask(self, obj) -> dict:
        line = obj if isinstance(obj, str) else json.dumps(obj)
        self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()
        return json.loads(self.proc.stdout.readline())

    def finish(self, timeout=60) -> tuple[int, list[dict], str]:
        """Close stdin (end of input) and collect: exit code, the remaining lines, stderr."""
        out, err = self.proc.communicate(timeout=timeout)
        return self.proc.returncode, [json.loads(x) for x in out.splitlines()], err

    def kill(self):
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()


@pytest.fixture
def session():
    made = []

    def start(*args):
        made.append(Live(*args))
        return made[-1]

    yield start
    for s in made:
        s.kill()


def test_pipe_session_on_the_mujoco_arm_with_bad_lines_and_a_replacement(session, tmp_path):
    log = tmp_path / "live.csv"
    s = session("--clock", "lockstep", "--log", log, "--plot", tmp_path / "live.png")
    first = s.ask({"cmd": "move_to", "positions": GOAL})
    assert first["ok"] and first["cmd"] == "move_to" and first["tick"] == 3   # -1 + 0.02 s at 200 Hz
    assert s.ask({"cmd": "wait", "ticks": 30}) == {"ok": True, "cmd": "wait", "tick": 29}
    bad = {"{not json": None, '{"cmd": "dance"}': "dance",
           '{"cmd": "move_to", "positions": [1, 2]}': "move_to",
           '{"cmd": "move_to", "positions": [NaN, 0, 0, 0, 0, 0]}': None,
           '{"cmd": "move_to", "positions": [1e999, 0, 0, 0, 0, 0]}': "move_to",
           '{"cmd": "move_to", "positions": {"waist": 0.1, "elbo": 0}}': "move_to",
           '{"cmd": "move_to", "positions": [9, 0, 0, 0, 0, 0]}': "move_to",
           '{"cmd": "stop", "now": true}': "stop", "[1, 2]": None,
           '{"cmd": "wait", "ticks": -3}': "wait",
           # a cmd that is no name, nesting beyond the parser, a flag among numbers,
           # and a line over the 1 MiB limit (one reply, its tail no command)
           '{"cmd": [1]}': None, '{"cmd": {}}': None,
           "[" * 100_000 + "]" * 100_000: None,
           '{"cmd": "move_to", "positions": [true, 0, 0, 0, 0, 0]}': "move_to",
           '{"cmd": "state", "x": "' + "y" * 2_500_000 + '"} {"cmd": "stop"}': None}
    for line, cmd in bad.items():
        reply = s.ask(line)
        assert reply["ok"] is False and reply["cmd"] == cmd, (line, reply)
        assert isinstance(reply["error"], str) and "\n" not in reply["error"]
    during = s.ask({"cmd": "state"})
    assert during["moving"] and during["tick"] == 29          # the bad lines moved nothing
    new_goal = [-0.2, 0.1, 0.1, 0.2, -0.1, 0.3]
    rep = s.ask({"cmd": "replace", "keyframes": [{"positions": GOAL[:3] + [0.1, 0.0, 0.1]},
                                                 {"time": 1.5, "positions": new_goal}]})
    assert rep["ok"] and rep["tick"] == 33, rep
    assert s.ask({"cmd": "wait", "ticks": 100})["tick"] == 129
    rows = TickLog.load(log)                                  # written as it goes
    assert len(rows["tick"]) >= 100
    s.ask({"cmd": "wait", "ticks": 400})
    state = s.ask({"cmd": "state"})
    assert set(state) == {"ok", "cmd", "tick", "time", "commanded", "measured", "velocity",
                          "moving"}
    assert not state["moving"] and state["time"] == pytest.approx(state["tick"] / 200)
    np.testing.assert_allclose(state["commanded"], new_goal, atol=1e-9)
    assert np.abs(np.subtract(state["measured"], new_goal)).max() < 0.15
    code, lines, err = s.finish()
    assert code == 0, err
    summary = lines[-1]
    assert summary["event"] == "summary" and summary["stopped"] == "done" and summary["ok"]
    ev = summary["events"]
    # every bad line is a refusal, counted and logged, whatever refused it (the JSON
    # parser, the command table, the joint names, the limits)
    assert (ev["switches"], ev["stops"], ev["refusals"], ev["drops"]) == (2, 0, len(bad), 0)
    kinds = [e["kind"] for e in ev["list"]]
    assert kinds == ["move_to"] + [c if c not in (None, "dance") else "line"
                                   for c in bad.values()] + ["replace"]
    assert [e["accepted"] for e in ev["list"]] == [True] + [False] * len(bad) + [True]
    assert summary["files"]["plot"].endswith("live.png") and Path(summary["files"]["plot"]).stat().st_size
    assert [(e[0], e[1]) for e in load_events(log)] == [(e["tick"], e["kind"]) for e in ev["list"]]
    assert len(TickLog.load(log)["tick"]) == summary["ticks"]


def _ask(f, obj):
    f.write(json.dumps(obj) + "\n")
    f.flush()
    return json.loads(f.readline())


def test_the_video_of_a_session_is_among_its_files(tmp_path):
    video, log = tmp_path / "live.gif", tmp_path / "v.csv"
    lines = "\n".join([json.dumps({"cmd": "move_to", "positions": GOAL}),
                       '{"cmd": "wait", "ticks": 40}']) + "\n"
    out = subprocess.run([sys.executable, "-m", "trajgen", "live", str(ROBOT), "--clock",
                          "lockstep", "--video", str(video), "--log", str(log)],
                         cwd=ROOT, env=dict(ENV, MUJOCO_GL="egl"), input=lines,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    summary = json.loads(out.stdout.splitlines()[-1])
    assert summary["files"] == {"log": str(log), "video": str(video)}
    assert video.stat().st_size > 0


def test_socket_session_disconnect_brings_the_arm_to_rest(session, tmp_path):
    path = Path(tempfile.mkdtemp(dir="/tmp")) / "arm.sock"
    s = session("--clock", "lockstep", "--socket", path, "--log", tmp_path / "s.csv")
    with _connect(path) as c, c.makefile("rw") as f:
        assert _ask(f, {"cmd": "move_to", "positions": GOAL})["ok"]
        moving = _ask(f, {"cmd": "wait", "ticks": 40})
        assert moving["ok"]
    with _connect(path) as c, c.makefile("rw") as f:           # the next client
        state = _ask(f, {"cmd": "state"})
        assert not state["moving"] and np.abs(state["velocity"]).max() == 0
        assert np.abs(np.subtract(state["commanded"], GOAL)).max() > 0.01   # braked
        assert _ask(f, {"cmd": "quit"})["cmd"] == "quit"
        summary = json.loads(f.readline())
    assert summary["event"] == "summary" and summary["events"]["stops"] == 1
    code, lines, err = s.finish()
    assert code == 0, err
    assert lines[-1]["ticks"] == summary["ticks"]               # stdout gets it too
    assert not path.exists()
    shutil.rmtree(path.parent, ignore_errors=True)


@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_a_signal_brakes_the_arm_and_ends_with_the_summary(session, tmp_path, sig, code):
    log = tmp_path / "sig.csv"
    s = session("--clock", "lockstep", "--log", log)
    assert s.ask({"cmd": "move_to", "positions": GOAL})["ok"]
    assert s.ask({"cmd": "wait", "ticks": 30})["ok"]
    s.proc.send_signal(sig)
    rc, lines, err = s.finish()
    assert rc == code, err
    summary = lines[-1]
    assert summary["event"] == "summary" and summary["stopped"] == "signal"
    assert summary["signal"] == signal.Signals(sig).name
    rows = TickLog.load(log)
    assert len(rows["tick"]) == summary["ticks"] > 30
    step = np.abs(np.diff(rows["commanded"], axis=0)).max()
    assert step < 0.05                                      # braked, no jump
    assert load_events(log)[-1][1] == "stop"


def test_listen_refuses_other_hosts_and_bad_input_is_one_line_exit_2(tmp_path):
    for args, words in ((["--listen", "0.0.0.0:5000"], "this machine only"),
                        (["--listen", "127.0.0.1:x"], "TCP port"),
                        (["--lookahead", "-1"], "--lookahead"),
                        (["--log", tmp_path / "x.txt"], "--log")):
        out = subprocess.run([sys.executable, "-m", "trajgen", "live", str(ROBOT), *map(str, args)],
                             cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=60,
                             stdin=subprocess.DEVNULL)
        assert out.returncode == 2, out.stderr
        assert len(out.stderr.strip().splitlines()) == 1 and words in out.stderr
        assert out.stdout == ""


def test_tcp_on_localhost(session, tmp_path):
    s = session("--clock", "lockstep", "--listen", "127.0.0.1:0", "--log", tmp_path / "t.csv")
    port = None
    for _ in range(50):
        line = s.proc.stderr.readline()
        m = re.search(r"127\.0\.0\.1:(\d+)", line)
        if m:
            port = int(m.group(1))
            break
    assert port
    with socket.create_connection(("127.0.0.1", port), timeout=30) as c, c.makefile("rw") as f:
        assert _ask(f, {"cmd": "follow", "positions": GOAL})["cmd"] == "follow"
        assert _ask(f, {"cmd": "wait", "ticks": 20})["tick"] == 19
        assert _ask(f, {"cmd": "quit"})["ok"]
        assert json.loads(f.readline())["event"] == "summary"
    assert s.proc.wait(timeout=60) == 0


@pytest.mark.realtime
def test_the_emulated_dynamixel_chain_in_realtime(session, tmp_path):
    with emulate() as (emu, port):
        # a shared machine stalls for tens of ms: a generous gap, as the run tests allow
        s = session("--backend", "dynamixel", "--port", port, *WATCHDOG, "--max-gap", "0.5",
                    "--log", tmp_path / "dxl.csv")
        small = [0.1, -0.05, 0.05, 0.0, 0.05, 0.1]
        assert s.ask({"cmd": "move_to", "positions": small})["ok"]
        s.ask({"cmd": "wait", "ticks": 200})            # realtime: 1 s of ticks
        state = s.ask({"cmd": "state"})
        assert state["ok"], state
        assert not state["moving"] and state["tick"] >= 199
        np.testing.assert_allclose(state["commanded"], small, atol=1e-9)
        assert np.abs(np.subtract(state["measured"], small)).max() < 0.05
        code, lines, err = s.finish()
    assert code == 0, err
    assert lines[-1]["stopped"] == "done" and "bus" in lines[-1]


def _readme_c_client() -> str:
    """The C client of docs/live.md (the README's before the docs site)."""
    text = (ROOT / "docs" / "live.md").read_text()
    return re.search(r"```c\n(.*?)```", text, re.S).group(1)


def test_the_readme_c_client_drives_a_socket_session(session, tmp_path):
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler here: the README's C client is not tested")
    exe = tmp_path / "live_client"
    src = tmp_path / "live_client.c"
    src.write_text(_readme_c_client())
    subprocess.run([cc, "-O1", "-Wall", "-Werror", "-o", str(exe), str(src)], check=True,
                   timeout=60)
    path = Path(tempfile.mkdtemp(dir="/tmp")) / "c.sock"
    s = session("--clock", "lockstep", "--socket", path, "--log", tmp_path / "c.csv")
    for _ in range(200):
        if path.exists():
            break
        time.sleep(0.05)
    out = subprocess.run([str(exe), str(path), json.dumps({"cmd": "move_to", "positions": GOAL}),
                          '{"cmd": "wait", "ticks": 300}', '{"cmd": "state"}', '{"cmd": "quit"}'],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    replies = [json.loads(x) for x in out.stdout.splitlines()]
    assert [r.get("cmd") for r in replies[:4]] == ["move_to", "wait", "state", "quit"]
    np.testing.assert_allclose(replies[2]["commanded"], GOAL, atol=1e-9)
    assert replies[-1]["event"] == "summary"
    assert s.proc.wait(timeout=60) == 0
    shutil.rmtree(path.parent, ignore_errors=True)
