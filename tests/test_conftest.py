"""The suite's own machinery (tests/conftest.py) under pytest-xdist: a test marked
``realtime`` runs while no other test does, on any worker; other tests run side by side;
a process a test starts gets SIGINT as Python gives it (xdist's workers ignore it); the
realtime tests are run first; once a realtime test calls ``realtime_lock.share()`` the
others run beside the rest of it.
Checked on a small suite of its own, run by pytest -n 2 in a subprocess with this
conftest."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

SUITE = '''
import os, time
import pytest

def _stay(tmp_path_factory, name, seconds):
    start = time.monotonic()
    time.sleep(seconds)
    end = time.monotonic()
    out = tmp_path_factory.getbasetemp().parent.parent / "intervals"
    with open(out, "a") as f:
        f.write(f"{name} {os.environ['PYTEST_XDIST_WORKER']} {start} {end}\\n")

@pytest.mark.parametrize("i", range(6))
def test_plain(tmp_path_factory, i):
    _stay(tmp_path_factory, f"plain{i}", 0.3)

@pytest.mark.realtime
@pytest.mark.parametrize("i", range(3))
def test_realtime(tmp_path_factory, i):
    _stay(tmp_path_factory, f"realtime{i}", 0.3)

def test_a_process_a_test_starts_takes_sigint_as_python_does():
    import subprocess, sys
    code = "import signal; print(signal.getsignal(signal.SIGINT) is signal.default_int_handler)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True).stdout
    assert out.strip() == "True", out
'''


def _run_suite(tmp_path, suite_text, passed):
    """Run ``suite_text`` with this conftest under pytest -n 2: the spans its tests
    recorded, (name, worker, start, end)."""
    suite = tmp_path / "suite"
    suite.mkdir()
    shutil.copy(ROOT / "tests" / "conftest.py", suite / "conftest.py")
    (suite / "test_timing.py").write_text(suite_text)
    (tmp_path / "base").mkdir()
    base = tmp_path / "base" / "temp"
    proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                           "-n", "2", "--basetemp", str(base), str(suite)], cwd=suite,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert f"{passed} passed" in proc.stdout, proc.stdout
    rows = [line.split() for line in (tmp_path / "base" / "intervals").read_text().splitlines()]
    return [(name, worker, float(a), float(b)) for name, worker, a, b in rows]


def _overlap(x, y):
    return x[2] < y[3] and y[2] < x[3]


def test_realtime_tests_run_alone_and_the_others_in_parallel(tmp_path):
    spans = _run_suite(tmp_path, SUITE, 10)
    assert len(spans) == 9 and {w for _, w, _, _ in spans} == {"gw0", "gw1"}, spans
    overlap = _overlap

    for rt in (s for s in spans if s[0].startswith("realtime")):
        assert not [s for s in spans if s is not rt and overlap(rt, s)], (rt, spans)
    # and the plain ones did share the time: some pair of them overlapped
    plain = [s for s in spans if s[0].startswith("plain")]
    assert any(overlap(a, b) for i, a in enumerate(plain) for b in plain[i + 1:]), spans
    # the realtime ones run first (the suite defines them after the plain ones): on each
    # worker every realtime test ended before its first plain test began
    for worker in ("gw0", "gw1"):
        mine = [s for s in spans if s[1] == worker]
        ends = [s[3] for s in mine if s[0].startswith("realtime")]
        starts = [s[2] for s in mine if s[0].startswith("plain")]
        assert not ends or not starts or max(ends) <= min(starts), (worker, spans)


SHARING = SUITE.split("@pytest.mark.parametrize")[0] + '''
@pytest.mark.parametrize("i", range(4))
def test_plain(tmp_path_factory, i):
    _stay(tmp_path_factory, f"plain{i}", 0.3)

@pytest.mark.realtime
def test_realtime_then_shared(tmp_path_factory, realtime_lock):
    _stay(tmp_path_factory, "alone", 0.5)
    realtime_lock.share()
    realtime_lock.share()                       # again: nothing
    # the rest: until the other worker has run a plain test beside it (10 s at most)
    out = tmp_path_factory.getbasetemp().parent.parent / "intervals"
    start, me = time.monotonic(), os.environ["PYTEST_XDIST_WORKER"]
    while time.monotonic() - start < 10 and not any(
            line.startswith("plain") and line.split()[1] != me and float(line.split()[2]) > start
            for line in out.read_text().splitlines()):
        time.sleep(0.05)
    with open(out, "a") as f:
        f.write(f"shared {me} {start} {time.monotonic()}\\n")
'''


def test_a_realtime_test_lets_the_others_in_once_it_shares(tmp_path):
    spans = _run_suite(tmp_path, SHARING, 5)
    (alone,) = [s for s in spans if s[0] == "alone"]
    (shared,) = [s for s in spans if s[0] == "shared"]
    plain = [s for s in spans if s[0].startswith("plain")]
    assert not [s for s in plain if _overlap(alone, s)], spans
    assert shared[3] - shared[2] < 9, spans    # a plain test of the other worker began
    assert any(_overlap(shared, s) for s in plain if s[1] != shared[1]), spans
