"""``trajgen emulate --link`` and ``run``/``live``/``teach --emulate``, in real processes:
the link made, replaced when dangling, refused when in use, removed at exit; the child
emulator started on the command's clock, run against through dynamixel-sdk, and gone
however the command ends (done, bad input, SIGINT / SIGTERM while it starts, runs or
stops, the emulator killed under it, the command itself killed)."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import trajgen.commands.emulated as emulated
from trajgen.cli import main

ROOT = Path(__file__).resolve().parents[1]
ROBOTS = ROOT / "configs" / "robots"
MOTIONS = ROOT / "configs" / "motions"
ENV = dict(os.environ, PYTHONPATH=str(ROOT), MPLBACKEND="Agg")


def _robot(tmp_path: Path, name: str = "wx250s") -> Path:
    """A copy of a shipped robot config under ``tmp_path`` (its MJCF path made absolute),
    so the emulator's command line names this test's own file: found in /proc, and by
    nobody else's test."""
    text = (ROBOTS / f"{name}.toml").read_text().replace(
        '"../../sim/models/', f'"{(ROOT / "sim" / "models").as_posix()}/')
    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    return path


def _motion(tmp_path: Path, robot: Path, name: str = "wave_hello") -> Path:
    text = (MOTIONS / f"{name}.toml").read_text()
    text = "\n".join(f'robot = "{robot}"' if line.startswith("robot = ") else line
                     for line in text.splitlines())
    path = tmp_path / f"{name}.toml"
    path.write_text(text + "\n")
    return path


def _emulators(robot: Path) -> list[int]:
    """Pids of the live `trajgen emulate` processes serving ``robot``."""
    pids = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            argv = (entry / "cmdline").read_bytes().split(b"\0")
            state = (entry / "stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if b"emulate" in argv and str(robot).encode() in argv and state != "Z":
            pids.append(int(entry.name))
    return pids


def _gone(robot: Path, timeout: float = 20.0) -> bool:
    deadline = time.monotonic() + timeout
    while _emulators(robot):
        if time.monotonic() > deadline:
            return False
        time.sleep(0.1)
    return True


def _wait_for(predicate, timeout: float = 60.0, what: str = "") -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.02)


@contextlib.contextmanager
def _process(*argv, **kwargs):
    proc = subprocess.Popen([sys.executable, "-m", "trajgen", *map(str, argv)], cwd=ROOT,
                            env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, **kwargs)
    try:
        yield proc
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.communicate()


def _serve(robot: Path, *extra):
    return _process("emulate", "--robot", robot, *extra)


# ------------------------------------------------------------------------------ --link
def test_the_link_points_at_the_pty_and_is_removed_at_exit(tmp_path):
    robot, link = _robot(tmp_path), tmp_path / "arm.pty"
    with _serve(robot, "--link", link) as proc:
        pty = proc.stdout.readline().strip()
        assert pty.startswith("/dev/pts/")               # line 1 is still the pty alone
        _wait_for(link.is_symlink, what="the link")
        assert os.readlink(link) == pty
        # the real SDK through the link: a scan finds the six servos
        found = subprocess.run([sys.executable, "-m", "trajgen", "scan", "--port", str(link),
                                "--json"], cwd=ROOT, env=ENV, capture_output=True,
                               text=True, timeout=120)
        assert found.returncode == 0, found.stderr
        assert sorted(s["id"] for s in json.loads(found.stdout)["servos"]) == [1, 2, 4, 6, 7, 8]
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=30) == 143
    assert not os.path.lexists(link)


def test_a_dangling_link_a_killed_emulator_left_is_replaced(tmp_path):
    robot, link = _robot(tmp_path), tmp_path / "arm.pty"
    with _serve(robot, "--link", link) as first:
        old = first.stdout.readline().strip()
        _wait_for(link.is_symlink, what="the link")
        first.kill()                                     # no clean-up: the link dangles
        first.wait(timeout=30)
    # its pty went with it (its number may be another program's by now: then the link
    # points to a pty newer than itself, which is as stale)
    assert link.is_symlink() and os.readlink(link) == old
    with _serve(robot, "--link", link) as second:
        new = second.stdout.readline().strip()
        assert new.startswith("/dev/pts/"), second.communicate()
        _wait_for(lambda: os.readlink(link) == new, what="the new link")
        second.send_signal(signal.SIGINT)
        assert second.wait(timeout=30) == 130
    assert not os.path.lexists(link)


def test_a_link_to_a_pty_number_reused_since_is_stale_and_replaced(tmp_path):
    robot, link = _robot(tmp_path), tmp_path / "arm.pty"
    for _ in range(50):                  # the kernel gives the lowest free number again
        master, slave = os.openpty()
        number = os.ttyname(slave)
        os.close(master), os.close(slave)
        if link.is_symlink():
            link.unlink()
        link.symlink_to(number)          # a link to a pty that is gone ...
        time.sleep(0.01)
        master, slave = os.openpty()     # ... and its number allocated again, after it
        if os.ttyname(slave) == number:
            break
        os.close(master), os.close(slave)
    else:
        pytest.fail("no pty number was reused in 50 tries")
    try:
        assert link.exists()             # points to a live pty, not the one it was made for
        with _serve(robot, "--link", link) as proc:
            pty = proc.stdout.readline().strip()
            assert pty.startswith("/dev/pts/"), proc.communicate()
            _wait_for(lambda: os.readlink(link) == pty, what="the replaced link")
            proc.send_signal(signal.SIGTERM)
            assert proc.wait(timeout=30) == 143
    finally:
        os.close(master), os.close(slave)
    assert not os.path.lexists(link)


def _refused(argv, needles):
    done = subprocess.run([sys.executable, "-m", "trajgen", *map(str, argv)], cwd=ROOT,
                          env=ENV, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2, done.stderr
    assert done.stdout == "" and done.stderr.count("\n") == 1, done.stderr
    assert "Traceback" not in done.stderr
    for needle in needles:
        assert needle in done.stderr, (needle, done.stderr)
    return done.stderr


def test_a_link_to_a_live_pty_of_another_emulator_is_refused(tmp_path):
    robot, link = _robot(tmp_path), tmp_path / "arm.pty"
    with _serve(robot, "--link", link) as proc:
        pty = proc.stdout.readline().strip()
        _wait_for(link.is_symlink, what="the link")
        _refused(["emulate", "--robot", robot, "--link", link], ["--link", "live pty", pty])
        assert os.readlink(link) == pty                  # left as it was
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=30) == 143


@pytest.mark.parametrize("case", ["regular-file", "folder", "missing-folder",
                                  "link-to-file"])
def test_a_link_path_that_is_not_free_is_refused_and_left_alone(tmp_path, case):
    robot = _robot(tmp_path)
    link = tmp_path / "arm.pty"
    if case == "regular-file":
        link.write_text("keep me")
    elif case == "folder":
        link.mkdir()
    elif case == "missing-folder":
        link = tmp_path / "no" / "such" / "arm.pty"
    else:
        (tmp_path / "data.txt").write_text("keep me")
        link.symlink_to(tmp_path / "data.txt")
    needle = {"regular-file": "not a symlink", "folder": "a folder",
              "missing-folder": "folder does not exist", "link-to-file": "existing file"}[case]
    _refused(["emulate", "--robot", robot, "--link", link], ["--link", needle])
    if case in ("regular-file", "link-to-file"):
        assert link.read_text() == "keep me"
    assert not _emulators(robot)


def test_one_link_per_bus_of_a_robot_on_several_buses(tmp_path):
    robot = _robot(tmp_path, "aloha_vx300s")
    left, right = tmp_path / "left.pty", tmp_path / "right.pty"
    with _serve(robot, "--link", f"left={left}", "--link", f"right={right}") as proc:
        lines = dict(proc.stdout.readline().split() for _ in range(2))
        _wait_for(lambda: left.is_symlink() and right.is_symlink(), what="the links")
        assert os.readlink(left) == lines["left"] and os.readlink(right) == lines["right"]
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=30) == 143
    assert not os.path.lexists(left) and not os.path.lexists(right)


@pytest.mark.parametrize("links, needle", [
    (["PATH"], "several buses"), (["middle=PATH"], "no bus of that name"),
    (["left=PATH", "left=PATH2"], "second link"), (["left=PATH", "right=PATH"], "same path"),
    (["left="], "no path")])
def test_bad_links_of_several_buses_are_one_line(tmp_path, links, needle):
    robot = _robot(tmp_path, "aloha_vx300s")
    argv = ["emulate", "--robot", robot]
    for item in links:
        argv += ["--link", item.replace("PATH2", str(tmp_path / "b")).replace(
            "PATH", str(tmp_path / "a"))]
    _refused(argv, ["--link", needle])
    assert not _emulators(robot)


# ---------------------------------------------------------------------------- --emulate
def test_run_emulate_streams_to_its_own_emulator_and_stops_it(tmp_path):
    robot = _robot(tmp_path)
    motion = _motion(tmp_path, robot)
    done = subprocess.run([sys.executable, "-m", "trajgen", "run", str(motion), "--emulate",
                           "--clock", "lockstep", "--json", "--no-plot", "--log",
                           str(tmp_path / "run.csv")], cwd=ROOT, env=ENV,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    assert summary["stopped"] == "done" and summary["ticks"] > 1000
    assert summary["bus"]["writes"] >= summary["ticks"]         # the Dynamixel backend's
    assert "Traceback" not in done.stderr and _gone(robot, timeout=1)


def test_live_emulate_over_a_pipe(tmp_path):
    robot = _robot(tmp_path)
    lines = "".join(json.dumps(c) + "\n" for c in (
        {"cmd": "move_to", "positions": [0.3, -0.2, 0.25, 0, 0.15, 0]},
        {"cmd": "wait", "ticks": 300}, {"cmd": "state"}))
    done = subprocess.run([sys.executable, "-m", "trajgen", "live", str(robot), "--emulate",
                           "--clock", "lockstep", "--log", str(tmp_path / "live.csv")],
                          cwd=ROOT, env=ENV, input=lines, capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr
    replies = [json.loads(line) for line in done.stdout.splitlines()]
    state = next(r for r in replies if r.get("cmd") == "state")
    assert state["ok"] and state["commanded"][0] == pytest.approx(0.3, abs=1e-9)
    assert state["measured"][0] == pytest.approx(0.3, abs=0.02)     # the emulated servo
    assert replies[-1]["event"] == "summary" and replies[-1]["stopped"] == "done"
    assert _gone(robot, timeout=1)


def test_the_emulator_gets_the_commands_clock_and_its_arguments(tmp_path):
    robot = _robot(tmp_path)
    args = type("A", (), {"emulate_arg": ["--physics=mujoco", "--seed", "3"]})()
    argv = emulated.emulator_argv(args, robot, "lockstep", 250.0)
    assert argv[1:4] == ["-m", "trajgen", "emulate"]
    assert argv[4:] == ["--robot", str(robot), "--clock", "lockstep", "--lockstep-dt",
                        repr(1 / 250), "--physics=mujoco", "--seed", "3"]
    assert "--lockstep-dt" not in emulated.emulator_argv(args, robot, "realtime", 250.0)


@pytest.mark.parametrize("extra, needles", [
    (["--emulate-arg=--drop-rate=2"], ["--emulate-arg", "--drop-rate"]),
    (["--emulate-arg=--bogus"], ["--emulate-arg", "--bogus"]),
    (["--emulate-arg=--robot=x.toml"], ["--emulate-arg", "set by the command"]),
    (["--emulate-arg=--clock=realtime"], ["--emulate-arg", "--clock"]),
    (["--emulate-arg=--hand=missing.csv"], ["--emulate-arg", "missing.csv"]),
    (["--port", "/dev/null"], ["--port", "--emulate"]),
    (["--backend", "mujoco"], ["--backend", "dynamixel"]),
    (["--speed", "2"], ["--speed"]),
    (["--log", "out.xyz"], ["--log"]),
])
def test_bad_input_is_refused_before_the_emulator_starts(tmp_path, monkeypatch, capsys,
                                                         extra, needles):
    started = []
    real = subprocess.Popen

    def watched(*a, **k):                 # the real Popen, its starts recorded
        started.append(a[0])
        return real(*a, **k)

    monkeypatch.setattr(emulated.subprocess, "Popen", watched)
    robot = _robot(tmp_path)
    code = main(["run", str(_motion(tmp_path, robot)), "--emulate", "--no-plot", *extra])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1, err
    assert all(n in err for n in needles), err
    assert started == []


def test_an_emulate_arg_without_emulate_is_bad_input(tmp_path, capsys):
    robot = _robot(tmp_path)
    assert main(["run", str(_motion(tmp_path, robot)), "--emulate-arg=--physics=mujoco"]) == 2
    assert "--emulate-arg" in capsys.readouterr().err


def test_an_emulator_that_refuses_its_arguments_is_one_line_exit_2(tmp_path):
    robot = _robot(tmp_path)
    done = subprocess.run([sys.executable, "-m", "trajgen", "run",
                           str(_motion(tmp_path, robot)), "--emulate", "--no-plot",
                           "--emulate-arg=--hardware-error=99:0x20", "--json"], cwd=ROOT,
                          env=ENV, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and done.stderr.count("\n") == 1, done.stderr
    assert "99:0x20" in done.stderr and json.loads(done.stdout)["exit_code"] == 2
    assert _gone(robot, timeout=1)


def _started(robot: Path, proc) -> bool:
    assert proc.poll() is None, proc.communicate()
    return bool(_emulators(robot))


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
@pytest.mark.parametrize("phase", ["starting", "running", "stopping"])
def test_a_signal_at_each_phase_stops_the_emulator_too(tmp_path, sig, phase):
    robot = _robot(tmp_path)
    motion = _motion(tmp_path, robot)
    # lockstep: a loaded machine's pause cannot fault the run before the signal comes;
    # slowed while a signal is to come in the middle of it
    slow = ["--speed", "0.1"] if phase == "running" else []
    argv = ["run", motion, "--emulate", "--clock", "lockstep", "--json", "--no-plot",
            "--log", tmp_path / "run.csv", *slow]
    with _process(*argv) as proc:
        if phase == "starting":          # the child exists, its pty not printed yet
            _wait_for(lambda: _started(robot, proc), what="the emulator process")
        elif phase == "running":
            _wait_for(lambda: "streaming" in _peek(proc, "stderr"), what="streaming")
        else:                            # the summary is out: the run is stopping its emulator
            _wait_for(lambda: "}" in _peek(proc, "stdout"), what="the summary")
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=120)
    out, err = _peek(proc, "stdout") + out, _peek(proc, "stderr") + err
    assert "Traceback" not in err, err
    summary = json.loads(out.strip().splitlines()[-1])        # one object, whatever
    assert "stopped" in summary, (out, err)
    if phase == "stopping":              # answered: the exit status is the answer's
        assert proc.returncode == 0 and summary["stopped"] == "done", err
    else:
        assert proc.returncode == 128 + sig, err
        assert summary["stopped"] == "signal" and summary["signal"] == sig.name
    assert _gone(robot, timeout=5), _emulators(robot)


_SEEN: dict = {}


def _peek(proc, stream: str) -> str:
    """What ``proc`` wrote on ``stream`` so far (read without blocking; closed: "")."""
    import fcntl

    pipe = getattr(proc, stream)
    key = (proc.pid, stream)
    if pipe.closed:
        return _SEEN.pop(key, "")
    fd = pipe.fileno()
    fcntl.fcntl(fd, fcntl.F_SETFL, fcntl.fcntl(fd, fcntl.F_GETFL) | os.O_NONBLOCK)
    try:
        chunk = os.read(fd, 65536).decode(errors="replace")
    except BlockingIOError:
        chunk = ""
    _SEEN[key] = _SEEN.get(key, "") + chunk
    return _SEEN[key]


def test_the_emulator_killed_mid_run_is_a_fault_named(tmp_path):
    robot = _robot(tmp_path)
    motion = _motion(tmp_path, robot)
    with _process("run", motion, "--emulate", "--clock", "lockstep", "--speed", "0.1",
                  "--json", "--no-plot", "--log", tmp_path / "run.csv") as proc:
        _wait_for(lambda: "streaming" in _peek(proc, "stderr"), what="streaming")
        (child,) = _emulators(robot)
        time.sleep(0.5)
        os.kill(child, signal.SIGKILL)
        out, err = proc.communicate(timeout=120)
    err = _peek(proc, "stderr") + err
    assert proc.returncode == 1, err
    assert json.loads(out)["stopped"] == "fault"
    assert "the emulator ended during the command (killed by SIGKILL)" in err
    assert "Traceback" not in err


def test_a_command_killed_outright_takes_its_emulator_with_it(tmp_path):
    robot = _robot(tmp_path)
    with _process("run", _motion(tmp_path, robot), "--emulate", "--clock", "lockstep",
                  "--speed", "0.1", "--no-plot", "--log", tmp_path / "run.csv") as proc:
        _wait_for(lambda: "streaming" in _peek(proc, "stderr"), what="streaming")
        assert _emulators(robot)
        proc.kill()                                  # no clean-up of its own at all
        proc.wait(timeout=30)
    assert _gone(robot, timeout=20), _emulators(robot)


def test_teach_emulate_with_a_scripted_hand(tmp_path):
    robot = _robot(tmp_path, "open_manipulator_x")
    out = tmp_path / "taught.toml"
    done = subprocess.run([sys.executable, "-m", "trajgen", "teach", str(robot), "--emulate",
                           "--clock", "lockstep",
                           f"--emulate-arg=--hand={ROOT / 'configs/teach/omx_hand.csv'}",
                           "--keys", str(ROOT / "configs/teach/omx_keys.txt"), "--kind",
                           "monotone", "-o", str(out)], cwd=ROOT, env=ENV,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert out.read_text().count("[[keyframes]]") == 4
    assert _gone(robot, timeout=1)


def test_a_robot_the_emulator_cannot_serve_is_one_line_exit_2(tmp_path):
    robot = tmp_path / "noservo.toml"          # a joint without a servo table
    robot.write_text('name = "noservo"\nrate_hz = 200\n[[joints]]\nname = "elbow"\n'
                     "lower = -1.0\nupper = 1.5\nmax_velocity = 3.0\nmax_acceleration = 12.0\n")
    done = subprocess.run([sys.executable, "-m", "trajgen", "run",
                           str(ROOT / "docs/examples/overshoot.toml"), "--robot", str(robot),
                           "--repair", "--emulate", "--no-plot"], cwd=ROOT, env=ENV,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and done.stderr.count("\n") == 1, done.stderr
    assert "--emulate" in done.stderr and "joints.elbow.servo" in done.stderr
    assert _gone(robot, timeout=1)
