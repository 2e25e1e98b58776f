"""Hardening of the bus (issue 9): the Dynamixel backend's open under bus faults, its
options, an open that fails partway, and the emulator's arguments.

The real dynamixel-sdk talks to the emulated WidowX chain on a pty, in process.  Rules:
what only the wire can tell is exit 2 when it contradicts the config (another model, an id
nobody answers for, not even a broadcast ping) and exit 1 when the bus misbehaves (no
status after the retries, corrupt statuses, a servo in hardware error); every transaction
of the open retries alike; bad options and emulator arguments are one line, exit 2.
"""

import io
import json
import sys
import time
import warnings

import pytest
from hypothesis import given, settings, strategies as st

import sim.dynamixel.__main__ as emulator_main
import sim.dynamixel.options as emulator_options
from sim.dynamixel.faults import INPUT_VOLTAGE, OVERHEATING, OVERLOAD, Faults
from trajgen.backends.dynamixel import BusFault, DynamixelBackend
from trajgen.backends.dynamixel.link import BusLink
from trajgen.cli import main
from trajgen.commands.emulate import chain_for_robot
from trajgen.errors import BackendError, TrajgenError
from trajgen.robot import load_robot

ROBOT = "configs/robots/wx250s.toml"
MOTION = "configs/motions/wave_hello.toml"
IDS = (1, 2, 4, 6, 7, 8)


@pytest.fixture
def robot():
    return load_robot(ROBOT)


@pytest.fixture
def chain(robot):
    """The WidowX chain, replying at once (Return Delay 0), realtime shafts."""
    chain = chain_for_robot(robot, return_delay=0, faults=Faults(seed=3))
    chain.start()
    yield chain
    chain.stop()


def _backend(robot, chain, **options):
    # the SDK's 16 ms: a status late under load (a shared CI machine) is not lost
    options.setdefault("latency_timer_ms", 16)
    options.setdefault("watchdog_ms", 1000)
    return DynamixelBackend(robot, rate_hz=200, port=chain.port_path, **options)


def _open_fails(backend) -> TrajgenError:
    with pytest.raises(TrajgenError) as info:
        backend.open()
    assert "\n" not in str(info.value)
    assert backend.port is None and not backend.is_open      # the port is released
    return info.value


# ------------------------------------------------------------------------ 1: retries at open
def test_a_ping_lost_three_times_is_retried_like_every_read(robot, chain):
    chain.faults.drop_replies(1.0, ids=4, count=3)           # two tries were the old limit
    backend = _backend(robot, chain)
    with backend:
        assert backend.firmware[4] == 48
    assert chain.faults.counters["dropped"] == 3


def test_a_lost_read_back_of_status_return_level_is_retried(robot, chain):
    """The flake "Status Return Level could not be set" under load: one lost read back."""
    chain.servo(4).set("Status Return Level", 0)              # answers pings only
    # id 4's statuses: the ping, the write of level 2 (discarded), then the read back
    chain.faults.drop_replies(1.0, ids=4, skip=2, count=1)
    with _backend(robot, chain):
        assert chain.servo(4).get_stored("Status Return Level") == 2
    assert chain.faults.counters["dropped"] == 1


def test_a_setup_write_without_status_after_the_retries_is_a_bus_fault(robot, chain):
    # id 4's statuses: the ping, the Status Return Level probe, then Torque Enable 0 x 4
    chain.faults.drop_replies(1.0, ids=4, skip=2, count=4)
    error = _open_fails(_backend(robot, chain))
    assert isinstance(error, BusFault) and error.exit_code == 1
    assert "elbow (id 4): writing Torque Enable (64) failed: no status after 4 attempts" \
        in str(error)


# ------------------------------------------------------------------------ 2: what is to blame
@pytest.mark.parametrize("arm, code, words", [
    # the bus misbehaves: exit 1, the cause named
    (lambda f: f.corrupt_crc(ids=4), 1, ["bus fault at open", "corrupt status (CRC) from "
                                         "elbow (id 4) after 4 pings"]),
    (lambda f: f.corrupt_crc(rate=0.7, seed=1), 1, ["bus fault at open", "corrupt"]),
    (lambda f: f.drop_replies(0.6, seed=3), 1, ["bus fault at open"]),
    (lambda f: f.drop_replies(1.0, ids=4, count=4), 1,
     ["elbow (id 4) answered a broadcast ping but none of its 4 own pings (no status)"]),
    (lambda f: f.hardware_error(4, OVERLOAD), 1,
     ["servo in hardware error at open", "elbow (id 4): overload (0x20)"]),
    (lambda f: f.hardware_error(7, OVERHEATING | INPUT_VOLTAGE), 1,
     ["wrist_angle (id 7): input voltage, overheating (0x05)"]),
    # the config is wrong: exit 2
    (lambda f: f.vanish(4), 2, ["does not match the robot config", "no reply from elbow "
                                "(id 4) (to 4 pings each, nor to a broadcast ping)"]),
    (lambda f: f.silence(8), 2, ["no reply from wrist_rotate (id 8)"]),
])
def test_bus_trouble_at_open_is_classified_and_named(robot, chain, arm, code, words):
    arm(chain.faults)
    error = _open_fails(_backend(robot, chain, stop_policy="torque_off"))
    assert error.exit_code == code, error
    assert isinstance(error, BusFault) == (code == 1)
    for word in words:
        assert word in str(error), error
    if code == 1:
        assert "does not match" not in str(error)
    assert not any(s.torque for s in chain.servos.values())


def test_a_servo_of_another_model_is_the_config_s_mistake(robot):
    specs = [(j.servo.id, "XM430-W350") for j in robot.joints]        # id 8 is an XL430
    from sim.dynamixel.bus import Chain

    with Chain(specs, return_delay=0) as chain:
        error = _open_fails(_backend(robot, chain))
    assert error.exit_code == 2 and not isinstance(error, BusFault)
    assert "wrist_rotate (id 8) is a XM430-W350 (1020), the config says XL430-W250" in str(error)


def test_a_servo_in_hardware_error_at_open_exits_1_with_one_json_object(chain, tmp_path,
                                                                         capsys):
    chain.faults.hardware_error(4, OVERLOAD)
    code = main(["run", MOTION, "--backend", "dynamixel", "--port", chain.port_path, "--json",
                 "--no-plot", "--quiet", "--log", str(tmp_path / "log.csv"),
                 "--latency-timer-ms", "1"])
    out, err = capsys.readouterr()
    assert code == 1
    (line,) = out.splitlines()
    summary = json.loads(line)
    assert summary["ok"] is False and summary["exit_code"] == 1
    assert "elbow (id 4): overload (0x20)" in summary["error"]
    assert err.count("\n") == 1 and err.startswith("trajgen: error: ") and "overload" in err


# ------------------------------------------------------------------------ 4: backend options
@pytest.mark.parametrize("option, value", [
    (key, value) for key in ("read_every", "health_every", "retries", "latency_timer_ms",
                             "return_delay_us", "profile_velocity", "profile_acceleration",
                             "watchdog_ms", "stall_ms")
    for value in ("1e308", "nan", "-1", "abc", "inf", "")] + [
    ("baud", "1e308"), ("baud", "nan"), ("baud", "-1"), ("baud", "fast"), ("baud", "12345"),
    ("baud", "4500000.5"), ("stall_ms", "0"), ("read_every", "0"), ("read_every", "2.5"),
    ("fast_read", "maybe"), ("poll", "busy")])
def test_bad_backend_options_are_one_line_exit_2_before_the_port_opens(option, value, capsys):
    # a port that does not exist: an option checked only at open would say so instead
    code = main(["run", MOTION, "--backend", "dynamixel", "--port", "/nonexistent/tty",
                 "--no-plot", "--option", f"{option}={value}"])
    err = capsys.readouterr().err
    if option == "latency_timer_ms":    # an old spelling: its deprecation line first
        warning, _, err = err.partition("\n")
        assert warning.startswith("trajgen: warning: --option latency_timer_ms is deprecated")
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("trajgen: error: "), err
    assert f"{option} = " in err and "expected" in err and "serial port" not in err, err


@pytest.mark.parametrize("value", [float("nan"), float("inf"), 1e308, -1, True, "x", [],
                                   10 ** 400])
def test_backend_options_from_python_raise_only_the_trajgen_family(robot, value):
    for option in ("retries", "read_every", "latency_timer_ms", "stall_ms", "baud"):
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            with pytest.raises(BackendError, match=option):
                DynamixelBackend(robot, rate_hz=200, port="/nonexistent", **{option: value})


def test_a_baud_the_servos_do_not_take_on_the_command_line(capsys):
    assert main(["run", MOTION, "--backend", "dynamixel", "--port", "/nonexistent/tty",
                 "--no-plot", "--baud", "250000"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "baud = 250000" in err and "1000000" in err


# ------------------------------------------------------------------------ 5: a partial open
def _abort_at_torque_on(backend, chain, dxl_id, exc, before=None):
    """Make ``backend.open`` stop (raise ``exc``) as it is about to give ``dxl_id``
    torque: the servos before it in the chain are configured and hold torque."""
    write = backend.links[0]._write_item

    def write_item(i, name, value, **kw):
        if i == dxl_id and name == "Torque Enable" and value == 1:
            if before is not None:
                before()
            raise exc
        return write(i, name, value, **kw)

    backend.links[0]._write_item = write_item


@pytest.mark.parametrize("exc", [KeyboardInterrupt(), SystemExit(143),
                                 BusFault("injected fault")])
def test_an_open_stopped_partway_turns_torque_off_at_the_servos_it_enabled(robot, chain, exc):
    backend = _backend(robot, chain, stop_policy="torque_off")
    _abort_at_torque_on(backend, chain, 6, exc)
    with pytest.raises(type(exc)):
        backend.open()
    assert backend.port is None and not backend.is_open
    assert not any(s.torque for s in chain.servos.values())
    assert backend.stop().ok                  # the stop it applied: confirmed everywhere
    backend.close()                           # safe again


def test_an_unconfirmed_torque_off_after_a_partial_open_is_said(robot, chain):
    backend = _backend(robot, chain, stop_policy="torque_off")
    # a signal: elbow's statuses stop at the same moment
    _abort_at_torque_on(backend, chain, 6, KeyboardInterrupt(),
                        before=lambda: chain.faults.silence(4))
    with pytest.raises(KeyboardInterrupt):
        backend.open()
    assert backend.port is None
    result = backend.stop()
    assert not result.ok
    assert result.reason == "torque off unconfirmed at elbow (id 4) (no status after 4 attempts)"
    assert not chain.servo(1).torque and not chain.servo(4).torque   # the broadcast came
    assert backend.stop().ok                  # said once


def test_a_fault_at_open_and_then_a_failed_stop_name_both(robot, chain):
    backend = _backend(robot, chain, stop_policy="torque_off")
    _abort_at_torque_on(backend, chain, 6, BusFault("injected fault"),
                        before=lambda: chain.faults.silence(2))
    error = _open_fails(backend)
    assert error.exit_code == 1
    assert "injected fault; then torque off unconfirmed at shoulder (id 2)" in str(error)


def test_hold_after_a_partial_open_arms_the_watchdog_of_the_servos_it_enabled(robot, chain):
    backend = _backend(robot, chain, stop_policy="hold", watchdog_ms=200)
    _abort_at_torque_on(backend, chain, 6, KeyboardInterrupt())
    with pytest.raises(KeyboardInterrupt):
        backend.open()
    assert backend.port is None
    deadline = time.monotonic() + 2.0         # a Sync Write has no status: wait for it
    while chain.servo(4).get_stored("Bus Watchdog") != 10 and time.monotonic() < deadline:
        time.sleep(0.01)
    for i in (1, 2, 4):                       # configured: torque held, watchdog armed
        assert chain.servo(i).torque and chain.servo(i).get_stored("Bus Watchdog") == 10
    for i in (6, 7, 8):
        assert not chain.servo(i).torque


# ------------------------------------------------------------------------ 3: emulator arguments
SERVOS = ["--servo", "1:XM430-W350", "--servo", "2:XL430-W250"]
MUJOCO = ["--physics", "mujoco", "--mjcf", "sim/models/wx250s.xml", "--servo", "1:XM430-W350"]
#: (arguments, words the one line must hold): each is bad input, exit 2, nothing served
BAD_EMULATOR_ARGUMENTS = [
    (["--hardware-error", "2:0x1ff"], ["--hardware-error = '2:0x1ff'", "0x20 overload"]),
    (["--hardware-error", "2:0x02"], ["'2:0x02'", "not Hardware Error Status bits"]),
    (["--hardware-error", "2:0x40"], ["'2:0x40'"]),
    (["--hardware-error", "2:0"], ["'2:0'", "non-zero"]),
    (["--hardware-error", "2:-1"], ["'2:-1'"]),
    (["--hardware-error", f"2:{2 ** 70}"], ["--hardware-error"]),
    (["--hardware-error", "2:0x20@nan"], ["'2:0x20@nan'", "seconds in [0, 86400]"]),
    (["--hardware-error", "2:0x20@-3"], ["'2:0x20@-3'", "seconds in [0, 86400]"]),
    (["--vanish", "2@nan"], ["--vanish = '2@nan'", "bad trigger time", "seconds in [0, 86400]"]),
    (["--vanish", "2@inf"], ["'2@inf'"]),
    (["--vanish", "2@-1"], ["'2@-1'"]),
    (["--vanish", "9"], ["--vanish = '9'", "no servo with that id"]),
    (["--expire-watchdog", "1@nan"], ["--expire-watchdog = '1@nan'"]),
    (["--latency-spike", "1e308"], ["--latency-spike = '1e308'", "0..60000"]),
    (["--latency-spike", "nan"], ["--latency-spike = 'nan'"]),
    (["--latency-spike", "-5"], ["--latency-spike = '-5'", "MS[@S]"]),
    (["--latency-spike", "5@nan"], ["--latency-spike = '5@nan'", "seconds in [0, 86400]"]),
    (["--drop-rate", "-0.1"], ["--drop-rate = -0.1", "0..1"]),
    (["--drop-rate", "1e308"], ["--drop-rate = 1e+308", "0..1"]),
    (["--drop-rate", "nan"], ["--drop-rate = nan"]),
    (["--corrupt-rate", "inf"], ["--corrupt-rate = inf"]),
    (["--garbage-rate", "-1"], ["--garbage-rate = -1"]),
    (["--baud", "-1"], ["--baud = -1", "1000000"]),
    (["--baud", str(10 ** 30)], ["--baud"]),
    (["--baud", "fast"], ["--baud", "invalid int value"]),
    (["--return-delay-us", "-1"], ["--return-delay-us = -1", "0..508"]),
    (["--return-delay-us", "509"], ["--return-delay-us = 509"]),
    (["--clock", "lockstep", "--lockstep-dt", "1e308"], ["--lockstep-dt = 1e+308", "<= 1"]),
    (["--clock", "lockstep", "--lockstep-dt", "0"], ["--lockstep-dt = 0"]),
    (["--drop-rate", "0.5x"], ["--drop-rate", "invalid float value"]),
]
#: the servos of ``python -m sim.dynamixel`` (``trajgen emulate`` takes them from a config)
BAD_SERVO_ARGUMENTS = [
    (["--servo", "253:XM430-W350"], ["--servo = '253:XM430-W350'", "0..252"]),
    (["--servo", "300:XM430-W350"], ["'300:XM430-W350'", "0..252"]),
    (["--servo", "1:XM999"], ["--servo = '1:XM999'", "unknown servo model"]),
    (["--servo", "1:99999"], ["'1:99999'", "unknown servo model"]),
    (["--servo", "1:XM430-W350:4096"], ["'1:XM430-W350:4096'", "0..4095"]),
    (["--servo", "1:XM430-W350:-1"], ["0..4095"]),
    (["--servo", f"1:XM430-W350:{2 ** 63}"], ["0..4095"]),
    (["--servo", "1:XM430-W350:x"], ["not an integer"]),
    ([*MUJOCO, "--bind", f"1:waist:{2 ** 63}"], [f"--bind = '1:waist:{2 ** 63}'",
                                               "-1048575..1048575"]),
    ([*MUJOCO, "--bind", f"1:waist:-{2 ** 63}"], ["-1048575..1048575"]),
    ([*MUJOCO, "--bind", "1:waist:1048576"], ["'1:waist:1048576'"]),
]


def _refused(run, argv, capsys, monkeypatch, prefix):
    served = []
    # never serve: an argument wrongly accepted fails the test instead of hanging it
    monkeypatch.setattr(emulator_main, "serve", lambda chain, links=None: served.append(chain) or 0)
    monkeypatch.setattr(emulator_options, "serve", lambda chain, links=None: served.append(chain) or 0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            code = run(argv)
        except SystemExit as exc:                     # argparse's own errors
            code = exc.code
    err = capsys.readouterr().err
    assert not served and code == 2, (argv, err)
    assert err.count("\n") == 1 and err.startswith(prefix) and "Traceback" not in err, err
    return err


@pytest.mark.parametrize("args, words", BAD_EMULATOR_ARGUMENTS + BAD_SERVO_ARGUMENTS)
def test_python_m_sim_dynamixel_refuses_out_of_range_arguments(args, words, capsys,
                                                               monkeypatch):
    argv = args if "--servo" in args else [*SERVOS, *args]
    err = _refused(emulator_main.main, argv, capsys, monkeypatch, "python -m sim.dynamixel")
    for word in words:
        assert word in err, err


@pytest.mark.parametrize("args, words", BAD_EMULATOR_ARGUMENTS)
def test_trajgen_emulate_refuses_the_same_arguments(args, words, capsys, monkeypatch):
    err = _refused(main, ["emulate", "--robot", ROBOT, *args], capsys, monkeypatch, "trajgen")
    for word in words:
        assert word in err, err


def test_the_fault_injector_checks_its_arguments_from_python():
    faults = Faults()
    for call in (lambda: faults.drop_replies(float("nan")), lambda: faults.vanish(1, at=-1),
                 lambda: faults.vanish(1, at=float("nan")),
                 lambda: faults.hardware_error(1, 0x1FF), lambda: faults.latency_spike(1e308),
                 lambda: faults.corrupt_crc(rate=2.0), lambda: faults.garbage(10 ** 9),
                 lambda: faults.drop_replies(0.5, count=-1), lambda: faults.stale_status(count=0)):
        with pytest.raises(TrajgenError):
            call()


# ------------------------------------------------------------------------ scan
def test_scan_says_a_corrupt_status_instead_of_leaving_the_servo_out(chain, capsys):
    chain.faults.corrupt_crc(ids=4)
    assert main(["scan", "--port", chain.port_path, "--json"]) == 1
    out, err = capsys.readouterr()
    (line,) = out.splitlines()
    assert json.loads(line)["exit_code"] == 1
    assert "1 corrupt status(es) (CRC) in the broadcast ping" in err
    assert "heard: [1, 2, 6, 7, 8]" in err


@pytest.mark.parametrize("value", ["nan", "-1", "1e308", "inf"])
def test_scan_refuses_a_latency_timer_out_of_range(value, capsys):
    assert main(["scan", "--port", "/nonexistent/tty", "--latency-timer-ms", value]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--latency-timer-ms" in err and "0..255" in err


def test_a_port_lost_partway_through_open_is_a_named_fault_not_an_os_error(robot, chain):
    backend = _backend(robot, chain, stop_policy="torque_off")
    write = backend.links[0]._write_item

    def write_item(i, name, value, **kw):
        if i == 4 and name == "Torque Enable" and value == 1:
            chain.stop()                              # the emulator (the adapter) is gone
        return write(i, name, value, **kw)

    backend.links[0]._write_item = write_item
    error = _open_fails(backend)
    assert isinstance(error, BusFault) and error.exit_code == 1
    assert "serial port lost during the open" in str(error)
    assert "then the stop of waist (id 1), shoulder (id 2), elbow (id 4) failed" in str(error)


# ------------------------------------------------------------------------ 3: fuzzed arguments
_NUMBERISH = (r"-?[0-9]{1,5}|0x[0-9a-f]{1,4}|-?[0-9]{1,3}\.[0-9]{1,3}|-?[0-9]e-?[0-9]{1,3}"
              r"|nan|inf|-inf|9{25}|[a-z_.+]{0,4}")
_FUZZ_OPTIONS = {
    "--hardware-error": rf"(1|2|[0-9]{{1,3}}):({_NUMBERISH})(@({_NUMBERISH}))?",
    "--vanish": rf"(1|2|[0-9]{{1,3}})(@({_NUMBERISH}))?",
    "--expire-watchdog": rf"(1|2|-?[0-9]{{1,3}})(@({_NUMBERISH}))?",
    "--latency-spike": rf"({_NUMBERISH})(@({_NUMBERISH}))?",
    "--silence": _NUMBERISH,
    "--drop-rate": _NUMBERISH, "--corrupt-rate": _NUMBERISH, "--garbage-rate": _NUMBERISH,
    "--baud": _NUMBERISH, "--return-delay-us": _NUMBERISH, "--seed": _NUMBERISH,
    "--lockstep-dt": _NUMBERISH,
    "--servo": rf"({_NUMBERISH}):(XM430-W350|XL430-W250|1020|x|)(:({_NUMBERISH}))?",
}


@pytest.mark.parametrize("option", sorted(_FUZZ_OPTIONS))
@settings(max_examples=60)
@given(data=st.data())
def test_fuzzed_emulator_arguments_serve_or_are_one_line_exit_2(option, data):
    value = data.draw(st.one_of(st.from_regex(_FUZZ_OPTIONS[option], fullmatch=True),
                                st.text(max_size=12)), label=option)
    argv = ["--servo", "1:XM430-W350", "--servo", "2:XL430-W250", "--clock", "lockstep",
            f"{option}={value}"]
    with pytest.MonkeyPatch.context() as mp, warnings.catch_warnings():
        warnings.simplefilter("error")
        mp.setattr(emulator_main, "serve", lambda chain, links=None: 0)
        err = io.StringIO()
        mp.setattr(sys, "stderr", err)
        try:
            code = emulator_main.main(argv)
        except SystemExit as exc:                     # argparse's own errors
            code = exc.code
    text = err.getvalue()
    assert code in (0, 2), (argv, text)
    if code == 2:
        assert text.count("\n") == 1 and text.startswith("python -m sim.dynamixel: error: ")
    else:
        assert text == ""


@pytest.mark.parametrize("silenced, code", [(None, 143), (4, 1)])
def test_sigterm_during_open_applies_the_stop_and_a_failed_one_is_exit_1(
        robot, chain, tmp_path, capsys, monkeypatch, silenced, code):
    # trajgen run, in process: SIGTERM arrives as the open is about to give id 6 torque
    # (1, 2 and 4 hold torque).  The open stops them (torque off) and the run exits 143;
    # when elbow's statuses stop at that moment its torque-off is unconfirmed: exit 1, named.
    import os
    import signal

    write = BusLink._write_item

    def write_item(self, i, name, value, **kw):
        if i == 6 and name == "Torque Enable" and value == 1:
            if silenced is not None:
                chain.faults.silence(silenced)
            os.kill(os.getpid(), signal.SIGTERM)
        return write(self, i, name, value, **kw)

    monkeypatch.setattr(BusLink, "_write_item", write_item)
    exit_code = main(["run", MOTION, "--backend", "dynamixel", "--port", chain.port_path,
                      "--latency-timer-ms", "16", "--stop-policy", "torque_off",
                      "--json", "--quiet", "--no-plot", "--log", str(tmp_path / "log.csv")])
    out, err = capsys.readouterr()
    summary = json.loads(out)
    assert exit_code == code, err
    assert summary["signal"] == "SIGTERM" and summary["ticks"] == 0 and not summary["ok"]
    assert err.splitlines()[0] == "trajgen: interrupted by SIGTERM"
    assert not chain.servo(1).torque and not chain.servo(2).torque
    if silenced is None:
        assert summary["stopped"] == "signal" and summary["fault"] is None
        assert len(err.splitlines()) == 1 and not chain.servo(4).torque
    else:
        assert summary["stopped"] == "fault"
        assert summary["fault"].startswith("stop failed: torque off unconfirmed at elbow (id 4)")
        assert err.splitlines()[1] == f"trajgen: fault: {summary['fault']}"
