"""The command line of the Dynamixel half: `trajgen emulate` in a subprocess (pty path on
the first line) driven by `trajgen run --backend dynamixel --port` and `trajgen scan`;
`trajgen bus-budget`; the run's warning above the bus budget; bad input through the CLI
(one line, exit 2, nothing sent)."""

import ctypes
import contextlib
import json
import os
import signal
import subprocess
import sys
import tty
from pathlib import Path

import pytest

from sim.dynamixel.bus import Chain, ServoSpec
from trajgen.commands.emulate import chain_for_robot
from trajgen.cli import main
from trajgen.log import MOTION, TickLog
from trajgen.robot import load_robot

ROOT = Path(__file__).resolve().parents[1]
ROBOT = ROOT / "configs" / "robots" / "wx250s.toml"
#: a 1 s Bus Watchdog: an emulator starved by other load must not see gaps the host never
#: made (see tests/test_dynamixel_faults.py)
WATCHDOG = ("--option", "watchdog_ms=1000")


def _trajgen(*args, **kw):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-m", "trajgen", *map(str, args)], cwd=ROOT,
                          env=env, capture_output=True, text=True, timeout=120, **kw)


def _short_motion(tmp_path, duration=1.5):
    path = tmp_path / "short.toml"
    path.write_text(f'robot = "{ROBOT}"\nkind = "catmull_rom"\nunits = "deg"\n'
                    "[[keyframes]]\ntime = 0.0\npositions = [0, 0, 0, 0, 0, 0]\n"
                    f"[[keyframes]]\ntime = {duration / 2}\npositions = [6, -3, -4, 3, -4, 8]\n"
                    f"[[keyframes]]\ntime = {duration}\npositions = [0, 0, 0, 0, 0, 0]\n")
    return path


@contextlib.contextmanager
def emulate(*options):
    """`trajgen emulate --robot wx250s --return-delay-us 0 *options` in its own process:
    yields (process, pty path); stopped with SIGTERM (killed if it hangs) on the way out."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen([sys.executable, "-m", "trajgen", "emulate", "--robot", str(ROBOT),
                             "--return-delay-us", "0", *options], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        yield proc, proc.stdout.readline().rstrip("\n")
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


@pytest.fixture
def emulator():
    with emulate() as running:
        yield running


def test_emulate_then_run_on_its_port_like_a_usb_adapter(emulator, tmp_path):
    proc, path = emulator
    assert path.startswith("/dev/pts/") and os.path.exists(path)
    log = tmp_path / "run.csv"
    out = _trajgen("run", _short_motion(tmp_path), "--backend", "dynamixel", "--port", path,
                   "--json", "--no-plot", "--log", log, "--quiet", *WATCHDOG)
    assert out.returncode == 0, out.stderr
    summary = json.loads(out.stdout)
    assert summary["stopped"] == "done" and summary["fault"] is None
    # 1.5 s at 200 Hz, and any ticks held at the end goal while the arm settles
    assert (TickLog.load(log)["phase"] == MOTION).sum() == 301
    assert summary["ticks"] + summary["skipped"] <= 301 + 201
    assert summary["log"] == str(log) and log.exists()
    bus = summary["bus"]
    assert bus["writes"] == summary["ticks"] and bus["reads"] >= summary["ticks"]
    assert {"retries", "drops", "crc_errors", "hardware_errors"} <= set(bus)
    # the first-order shafts follow a 200 Hz stream within a few ticks' motion
    assert max(t["max"] for t in summary["tracking"].values()) < 0.05
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=5) == 143


@pytest.mark.realtime
def test_busy_polling_emulator_and_backend_with_wire_timing(tmp_path):
    # --poll spin on both sides (what benchmarks/bench_bus_loop.py measures): the emulator
    # answers as the wire allows and the backend's SDK busy-poll reads it, for a whole run
    with emulate("--poll", "spin", "--wire-timing") as (proc, path):
        out = _trajgen("run", _short_motion(tmp_path), "--backend", "dynamixel", "--port", path,
                       "--json", "--no-plot", "--log", tmp_path / "run.csv", "--quiet",
                       "--clock", "realtime", "--option", "poll=spin", *WATCHDOG)
    assert out.returncode == 0, out.stderr
    summary = json.loads(out.stdout)
    assert summary["stopped"] == "done" and summary["fault"] is None, summary["fault"]
    # one row per tick of the motion; a lagging arm (skipped ticks) may add a few held
    # at the end goal until it is within its goal tolerance (log phase SETTLE)
    rows = TickLog.load(tmp_path / "run.csv")
    assert (rows["phase"] == MOTION).sum() == 301
    assert summary["ticks"] + summary["skipped"] == len(rows["tick"]) <= 301 + 201
    # nothing corrupt; a status the spinning emulator sent after the SDK's timeout (two
    # spinning processes on a loaded 2-CPU machine) is a drop that a retry recovered, as
    # the run finishing clean says
    assert summary["bus"]["crc_errors"] == 0
    assert summary["bus"]["drops"] == 0 or summary["bus"]["retries"] > 0


def test_emulate_with_mujoco_physics_in_lockstep_then_run_through_it(tmp_path):
    # Dynamixel in the loop from the command line: the emulated arm is the MuJoCo model
    with emulate("--physics", "mujoco", "--clock", "lockstep") as (proc, path):
        out = _trajgen("run", ROOT / "configs/motions/wave_hello.toml", "--backend",
                       "dynamixel", "--port", path, "--clock", "lockstep", "--json",
                       "--no-plot", "--log", tmp_path / "log.csv", "--quiet", *WATCHDOG)
        assert out.returncode == 0, out.stderr
        summary = json.loads(out.stdout)
        assert summary["stopped"] == "done" and summary["skipped"] == 0
        tracking = summary["tracking"]
        # the servo loop's lag under gravity (see tests/test_dynamixel_mujoco.py for the
        # per-joint bound): well inside 0.1 rad, and not an echo of the goal
        assert 0.01 < max(t["max"] for t in tracking.values()) < 0.1
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=10) == 143


def test_dropped_statuses_are_counted_in_the_run_summary(tmp_path):
    # the emulator drops 1 % of its status packets (seeded); the run ends done and its
    # --json summary counts the drops and the retries that recovered them (four losses in
    # a row would be a fault, by design: 1e-8 per read at 1 %)
    with emulate("--clock", "lockstep", "--drop-rate", "0.01", "--seed", "4") as (proc, path):
        out = _trajgen("run", ROOT / "configs/motions/wave_hello.toml", "--backend",
                       "dynamixel", "--port", path, "--clock", "lockstep", "--json",
                       "--no-plot", "--log", tmp_path / "log.csv", "--quiet", *WATCHDOG)
        assert out.returncode == 0, out.stderr
        summary = json.loads(out.stdout)
        bus = summary["bus"]
        assert summary["stopped"] == "done" and summary["fault"] is None
        # ~2 x 1200 reads of one combined packet each: 1 % of them lost
        assert 8 <= bus["drops"] <= 60 and 1 <= bus["retries"] <= bus["drops"]
        assert bus["writes"] == summary["ticks"]
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=10) == 143


def test_scan_lists_ids_models_and_firmware(emulator):
    _, path = emulator
    out = _trajgen("scan", "--port", path, "--json")
    assert out.returncode == 0, out.stderr
    found = json.loads(out.stdout)
    assert {k: found[k] for k in ("ok", "port", "baud")} == \
        {"ok": True, "port": path, "baud": 1_000_000}
    assert [(s["id"], s["model"], s["model_number"], s["firmware"]) for s in found["servos"]] == \
        [(i, "XM430-W350", 1020, 48) for i in (1, 2, 4, 6, 7)] + [(8, "XL430-W250", 1060, 48)]
    table = _trajgen("scan", "--port", path)
    assert table.returncode == 0 and "6 servo(s)" in table.stdout and "XL430-W250" in table.stdout


def test_scan_of_an_empty_bus_is_one_object_with_ok_false():
    # a pty nobody answers on: the broadcast ping times out, no servo
    master, slave = os.openpty()
    tty.setraw(slave)
    try:
        path = os.ttyname(slave)
        out = _trajgen("scan", "--port", path, "--json")
        assert out.returncode == 1, out.stderr
        assert json.loads(out.stdout) == {"ok": False, "port": path, "baud": 1_000_000,
                                          "servos": []}
        assert out.stdout.count("\n") == 1
        table = _trajgen("scan", "--port", path)
        assert table.returncode == 1 and "no servo answered" in table.stdout
    finally:
        os.close(master)
        os.close(slave)


def test_scan_refuses_a_baud_in_the_backends_words():
    out = _trajgen("scan", "--port", "/dev/null", "--baud", "4500000", "--json")
    assert out.returncode == 2 and out.stderr.count("\n") == 1
    answer = json.loads(out.stdout)
    assert answer["ok"] is False and answer["exit_code"] == 2
    assert answer["error"].startswith("--baud = 4500000: baud rate not accepted by dynamixel-sdk")
    out = _trajgen("scan", "--port", "/dev/null", "--baud", "500000")
    assert out.returncode == 2 and out.stderr.count("\n") == 1 and "Traceback" not in out.stderr
    assert "--baud = 500000: baud rate not supported by X-series servos" in out.stderr


def test_scan_of_a_missing_port_is_one_line():
    out = _trajgen("scan", "--port", "/dev/ttyNOPE9")
    assert out.returncode == 2 and out.stderr.count("\n") == 1
    assert "no such serial port" in out.stderr and "Traceback" not in out.stderr


def test_bus_budget_json_reproduces_the_design_figures(capsys):
    assert main(["bus-budget", "--servos", "6", "--baud", "1000000", "--json"]) == 0
    figures = json.loads(capsys.readouterr().out)
    assert set(figures) == {"ok", "sync_write_bytes", "sync_read_bytes",
                            "fast_sync_read_bytes", "cycle_ms", "max_rate_hz",
                            "run_rate_hz", "run_read", "run_assumes"}
    # what run streams at most: Fast Sync Read (assumed: no model is known) and the Bus
    # Watchdog read every tick, 44 + 76 + 58 bytes
    assert figures["run_rate_hz"] == pytest.approx(1e3 / 1.78)
    assert figures["run_read"] == "fast_sync_read" and "Fast Sync Read" in figures["run_assumes"]
    assert figures["ok"] is True
    assert (figures["sync_write_bytes"], figures["sync_read_bytes"],
            figures["fast_sync_read_bytes"]) == (44, 110, 76)
    assert figures["cycle_ms"] == pytest.approx({"sync_read": 1.54, "fast_sync_read": 1.2})
    assert figures["max_rate_hz"] == pytest.approx({"sync_read": 649.35, "fast_sync_read": 833.33},
                                                   abs=0.01)
    assert main(["bus-budget", "--servos", "6", "--baud", "1000000", "--return-delay-us",
                 "500", "--json"]) == 0
    slow = json.loads(capsys.readouterr().out)
    assert slow["cycle_ms"] == pytest.approx({"sync_read": 4.54, "fast_sync_read": 1.7})
    assert main(["bus-budget", "--servos", "6", "--baud", "1000000", "--fast-read"]) == 0
    assert "833 Hz <-" in capsys.readouterr().out


def test_bus_budget_bad_input(capsys):
    assert main(["bus-budget", "--servos", "0", "--baud", "1000000"]) == 2
    assert "--servos" in capsys.readouterr().err


# ------------------------------------------------------------------------ run, in process
@pytest.fixture
def chain():
    c = chain_for_robot(load_robot(ROBOT), return_delay=0)
    c.start()
    yield c
    c.stop()


def _run(tmp_path, *extra):
    return main(["run", str(_short_motion(tmp_path)), "--backend", "dynamixel", "--no-plot",
                 "--quiet", "--json", "--log", str(tmp_path / "log.csv"), *extra])


def test_run_warns_when_the_rate_is_above_the_bus_budget(chain, tmp_path, capsys):
    assert _run(tmp_path, "--port", chain.port_path, "--rate", "1000", "--clock", "lockstep",
                "--option", "fast_read=off", "--option", "health_every=0", *WATCHDOG) == 0
    err = capsys.readouterr().err
    assert "warning: 1000 Hz is above the bus budget of 649 Hz" in err
    assert "Sync Write + Sync Read" in err
    assert _run(tmp_path, "--port", chain.port_path, "--rate", "200", "--clock", "lockstep",
                *WATCHDOG) == 0
    assert "warning" not in capsys.readouterr().err


@pytest.mark.realtime
def test_the_bus_budget_warning_follows_the_read_open_settled(tmp_path, capsys):
    # 700 Hz fits the Fast Sync Read budget (833 Hz) that auto promises before the open,
    # not the plain Sync Read's (649 Hz) that the elbow's old firmware forces at the open
    robot = load_robot(ROBOT)
    specs = [ServoSpec(j.servo.id, j.servo.model, j.servo.offset,
                       firmware=44 if j.servo.id == 4 else None) for j in robot.joints]
    with Chain(specs, return_delay=0) as old_elbow:
        assert _run(tmp_path, "--port", old_elbow.port_path, "--rate", "700", "--clock",
                    "lockstep", "--option", "health_every=0", *WATCHDOG) == 0
    err = capsys.readouterr().err
    assert err.count("trajgen: warning") == 1 and "above the bus budget of 649 Hz" in err, err
    assert "Sync Write + Sync Read" in err


def _bad_robot(tmp_path, old, new):
    path = tmp_path / "robot.toml"
    text = ROBOT.read_text().replace('mjcf = "../../sim/models/wx250s.xml"',
                                     f'mjcf = "{ROOT / "sim/models/wx250s.xml"}"')
    assert old in text
    path.write_text(text.replace(old, new))
    return path


@pytest.mark.parametrize("make_args, message", [
    (lambda c, t: ["--port", c.port_path, "--baud", "4500000"],
     "not accepted by dynamixel-sdk 4.1"),
    (lambda c, t: ["--port", "/dev/ttyNOPE9"], "no such serial port"),
    (lambda c, t: ["--port", c.port_path, "--robot",
                   _bad_robot(t, 'model = "XL430-W250"', 'model = "AX-12A"')],
     "unknown servo model"),
    (lambda c, t: ["--port", c.port_path, "--robot", _bad_robot(t, "id = 4,", "id = 2,")],
     "servo id listed twice"),
    (lambda c, t: ["--port", c.port_path, "--option", "fast_read=maybe"],
     "unknown fast_read setting"),
    (lambda c, t: ["--port", c.port_path, "--robot",
                   _bad_robot(t, "baud = 1000000", "baud = 4500000")],
     "robot.toml: bus.baud = 4500000: baud rate not accepted by dynamixel-sdk 4.1"),
    (lambda c, t: ["--port", c.port_path, "--robot",
                   _bad_robot(t, "baud = 1000000", "baud = 12345")],
     "robot.toml: bus.baud = 12345: baud rate not supported by X-series servos"),
])
def test_bad_input_is_one_line_exit_2_and_nothing_sent(chain, tmp_path, capsys, make_args,
                                                       message):
    assert _run(tmp_path, *map(str, make_args(chain, tmp_path))) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1 and err.startswith("trajgen: error:")
    assert chain.stats["packets"] == 0


def _drop_dac_override():
    """In the child: without CAP_DAC_OVERRIDE even root obeys file modes."""
    libc = ctypes.CDLL(None, use_errno=True)
    for cap in (1, 2):                      # CAP_DAC_OVERRIDE, CAP_DAC_READ_SEARCH
        libc.prctl(24, cap, 0, 0, 0)        # PR_CAPBSET_DROP: fails harmlessly if not root


def test_permission_denied_on_the_port(chain, tmp_path):
    os.chmod(chain.port_path, 0)            # as a tty owned by another user would be
    out = _trajgen("run", _short_motion(tmp_path), "--backend", "dynamixel", "--port",
                   chain.port_path, "--no-plot", "--quiet", preexec_fn=_drop_dac_override)
    assert out.returncode == 2, out.stderr
    assert "permission denied" in out.stderr and "dialout" in out.stderr
    assert out.stderr.count("\n") == 1 and chain.stats["packets"] == 0


def test_emulate_bad_input_is_one_line(tmp_path):
    out = _trajgen("emulate", "--robot", tmp_path / "missing.toml")
    assert out.returncode == 2 and out.stderr.count("\n") == 1
    assert "no such file" in out.stderr and out.stdout == ""
    out = _trajgen("emulate", "--robot", _bad_robot(tmp_path, "baud = 1000000", "baud = 12345"))
    assert out.returncode == 2 and out.stderr.count("\n") == 1 and out.stdout == ""
    assert "robot.toml: bus.baud = 12345: baud rate not supported by X-series" in out.stderr


# ------------------------------------------------------------------------ bus-budget bauds
@pytest.mark.parametrize("baud, words", [
    # 4.5 Mbps is an X-series baud, but dynamixel-sdk 4.1 cannot open it: bus-budget
    # refuses it as run and scan do, rather than print a rate no run can reach
    (4_500_000, ["--baud = 4500000", "baud rate not accepted by dynamixel-sdk 4.1",
                 "(PortHandler.setBaudRate refuses it)", "4000000]"]),
    (500_000, ["--baud = 500000", "baud rate not supported by X-series servos", "[9600,"]),
    (0, ["--baud = 0", "not supported by X-series servos"]),
])
def test_bus_budget_refuses_bauds_the_backend_cannot_open(baud, words, capsys):
    assert main(["bus-budget", "--servos", "6", "--baud", str(baud)]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.count("\n") == 1 and err.startswith("trajgen: error: "), err
    for word in words:
        assert word in err, err


def test_bus_budget_refuses_4_5_mbps_in_the_backends_words(capsys):
    from trajgen.backends.dynamixel import DynamixelBackend
    from trajgen.errors import BackendError

    with pytest.raises(BackendError) as backend:
        DynamixelBackend(load_robot(ROBOT), rate_hz=100, port="/dev/null", baud=4_500_000)
    assert main(["bus-budget", "--servos", "6", "--baud", "4500000"]) == 2
    line = capsys.readouterr().err
    assert backend.value.problem in line and backend.value.expected in line


def test_bus_budget_accepts_every_baud_the_backend_opens(capsys):
    from trajgen.backends.dynamixel import usable_bauds

    for baud in usable_bauds():
        assert main(["bus-budget", "--servos", "6", "--baud", str(baud), "--json"]) == 0
        assert json.loads(capsys.readouterr().out)["max_rate_hz"]["sync_read"] > 0


# ------------------------------------------------------------------------ bus-budget health
def test_bus_budget_health_every_reproduces_the_runs_warning(chain, tmp_path, capsys):
    # trajgen run reads Bus Watchdog every tick by default (health_every=1) and warns
    # "above the bus budget of 562 Hz"; bus-budget --health-every 1 prints that figure.  By hand,
    # 6 servos at 1 Mbps (10 us a byte): Sync Write 14 + 6 x 5 = 44 bytes; Fast Sync Read of
    # Present Position 14 + 6 + 8 + 6 x (4 + 4) = 76, of Bus Watchdog 14 + 6 + 8 + 6 x (1 + 4)
    # = 58: 178 bytes, 1.78 ms, 561.8 Hz.  Plain Sync Read: 14 + 6 + 6 x (11 + 4) = 110 and
    # 14 + 6 + 6 x (11 + 1) = 92: 246 bytes, 2.46 ms, 406.5 Hz.
    assert main(["bus-budget", "--servos", "6", "--baud", "1000000", "--health-every", "1",
                 "--json"]) == 0
    figures = json.loads(capsys.readouterr().out)
    assert figures["health_every"] == 1
    assert figures["health_read_bytes"] == {"sync_read": 92, "fast_sync_read": 58}
    assert figures["cycle_ms"] == pytest.approx({"sync_read": 2.46, "fast_sync_read": 1.78})
    assert figures["max_rate_hz"] == pytest.approx({"sync_read": 1e3 / 2.46,
                                                    "fast_sync_read": 1e3 / 1.78})
    assert main(["bus-budget", "--servos", "6", "--baud", "1000000", "--health-every",
                 "1"]) == 0
    text = capsys.readouterr().out
    assert "Bus Watchdog read every tick (cycle: the mean per tick)" in text
    assert "cycle 2.460 ms, at most 407 Hz <-" in text
    assert "cycle 1.780 ms, at most 562 Hz\n" in text
    # the run's own warning, with its defaults (fast_read=auto, health_every=1) ...
    assert _run(tmp_path, "--port", chain.port_path, "--rate", "1000", "--clock", "lockstep",
                *WATCHDOG) == 0
    err = capsys.readouterr().err
    assert "above the bus budget of 562 Hz" in err and "Fast Sync Read" in err, err
    # ... and with plain Sync Read, the backend's figure is bus-budget's 407 Hz
    from trajgen.backends.dynamixel import DynamixelBackend

    backend = DynamixelBackend(load_robot(ROBOT), rate_hz=1000, port=chain.port_path,
                               fast_read="off")
    assert backend.bus_limit_hz == pytest.approx(figures["max_rate_hz"]["sync_read"])


def test_bus_budget_health_every_2_halves_the_watchdog_read(capsys):
    assert main(["bus-budget", "--servos", "6", "--baud", "1000000", "--health-every", "2",
                 "--return-delay-us", "10", "--json"]) == 0
    figures = json.loads(capsys.readouterr().out)
    # Sync Read: 44 + 110 + 92 / 2 bytes, 6 + 6 / 2 delays of 10 us
    assert figures["cycle_ms"]["sync_read"] == pytest.approx(2.00 + 0.09)
    # Fast Sync Read: 44 + 76 + 58 / 2 bytes, 1 + 1 / 2 delays
    assert figures["cycle_ms"]["fast_sync_read"] == pytest.approx(1.49 + 0.015)


def test_bus_budget_without_health_every_keeps_its_json(capsys):
    for extra in ([], ["--health-every", "0"]):
        assert main(["bus-budget", "--servos", "6", "--baud", "1000000", "--json",
                     *extra]) == 0
        figures = json.loads(capsys.readouterr().out)
        assert set(figures) == {"ok", "sync_write_bytes", "sync_read_bytes",
                                "fast_sync_read_bytes", "cycle_ms", "max_rate_hz",
                                "run_rate_hz", "run_read", "run_assumes"}
        assert figures["max_rate_hz"] == pytest.approx({"sync_read": 649.35,
                                                        "fast_sync_read": 833.33}, abs=0.01)
        # run's own figure: a Bus Watchdog read every tick unless --health-every says
        assert figures["run_rate_hz"] == pytest.approx(1e3 / (1.78 if not extra else 1.2))


@pytest.mark.parametrize("health", ["-1", str(10 ** 20)])
def test_bus_budget_refuses_a_health_every_out_of_range(health, capsys):
    assert main(["bus-budget", "--servos", "6", "--baud", "1000000", "--health-every",
                 health]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"--health-every = {health}" in err and "0..100000" in err


# ------------------------------------------------------------------------ bus-budget = run
@pytest.mark.parametrize("config", sorted((ROOT / "configs" / "robots").glob("*.toml")),
                         ids=lambda p: p.stem)
@pytest.mark.parametrize("baud", [None, "57600"])
def test_bus_budget_of_a_robot_reports_the_rate_run_takes(config, baud, capsys):
    # one computation: bus-budget --robot's run_rate_hz is the backend's own bus limit
    # (what run's warning uses: 562 Hz and 32 Hz on the WidowX, where bus-budget alone
    # said 649 and 37), its read choice and its Bus Watchdog read included
    from trajgen.backends.dynamixel import DynamixelBackend

    robot = load_robot(config)
    argv = ["bus-budget", "--robot", str(config), "--json"] + (["--baud", baud] if baud else [])
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    devices = ("/dev/null", "/dev/zero")         # never opened: the limit is known before
    ports = [f"{name}={dev}" for name, dev in zip(robot.bus_names, devices)] \
        if len(robot.buses) > 1 else "/dev/null"
    backend = DynamixelBackend(robot, rate_hz=100, port=ports, baud=baud)
    assert out["run_rate_hz"] == pytest.approx(backend.bus_limit_hz, rel=1e-12)
    for name, (limit, description) in backend.bus_limits().items():
        bus = out["buses"][name]
        assert bus["run_rate_hz"] == pytest.approx(limit, rel=1e-12)
        assert ("Fast Sync Read" in description) == (bus["run_read"] == "fast_sync_read")
    # the figures bus-budget had keep their keys and meaning
    assert set(out["max_rate_hz"]) == {"sync_read", "fast_sync_read"}


def test_bus_budget_of_a_servo_without_fast_sync_read_plans_a_sync_read(tmp_path, capsys):
    # a 2XL430 has no Fast Sync Read: run reads it with Sync Read, and its warning says
    # so before the open as after it (it promised Fast Sync Read until the pings)
    from trajgen.backends.dynamixel import DynamixelBackend

    text = ROBOT.read_text().replace('"XL430-W250"', '"2XL430-W250"')
    assert '"2XL430-W250"' in text
    config = tmp_path / "robot.toml"
    config.write_text(text.replace('mjcf = "', f'mjcf = "{ROBOT.parent}/'))
    assert main(["bus-budget", "--robot", str(config), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["buses"]["bus"]["run_read"] == "sync_read"
    backend = DynamixelBackend(load_robot(config), rate_hz=100, port="/dev/null")
    assert not backend.fast_read and backend.bus_limit_hz == pytest.approx(out["run_rate_hz"])


def test_bus_budget_words(capsys):
    # one bus is not "bus bus:"; no runs of spaces inside a line; --servos N says what it
    # assumes of the models it does not know
    assert main(["bus-budget", "--robot", str(ROBOT)]) == 0
    text = capsys.readouterr().out
    assert "bus bus" not in text and text.startswith(f"{len(load_robot(ROBOT).joints)} servos")
    assert main(["bus-budget", "--servos", "6", "--baud", "57600", "--health-every", "1"]) == 0
    text += capsys.readouterr().out
    assert not [line for line in text.splitlines() if "  " in line.strip()], text
    assert "trajgen run: at most 32 Hz (Fast Sync Read, Bus Watchdog read every tick), " \
        "assuming every servo has Fast Sync Read" in text
