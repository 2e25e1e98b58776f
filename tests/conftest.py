"""Shared test settings.

Hypothesis runs without per-example deadlines (the CI machine is shared: a stall of tens
of milliseconds is not a failure of ours) and derandomised under CI=true, so a CI run
explores the same examples every time; locally it keeps searching new ones.

The adversarial corpus's fork server is one per test process (``sandbox``).
"""

import os
import signal
import sys

import pytest
from hypothesis import settings

# Compiled bytecode is cached as Python does by default (__pycache__, git-ignored), also
# when the environment says not to (PYTHONDONTWRITEBYTECODE, set on some shared and CI
# machines): without the cache every worker compiles and assertion-rewrites all ~100
# test modules (~10 s of CPU each), and every `python -m trajgen` a test starts compiles
# trajgen's modules anew (~0.3 s each, hundreds of times).  The processes tests start
# inherit the environment without it.
if os.environ.pop("PYTHONDONTWRITEBYTECODE", None):
    sys.dont_write_bytecode = False

settings.register_profile("ci", deadline=None, derandomize=True, print_blob=True)
settings.register_profile("dev", deadline=None, print_blob=True)
settings.load_profile("ci" if os.environ.get("CI") else "dev")


@pytest.fixture(scope="session")
def sandbox():
    """The adversarial corpus's fork server (tests/adversarial/sandbox.py), one per test
    process (per xdist worker): started once, it has imported trajgen, MuJoCo and
    matplotlib, and each case runs in a fresh fork of it, so sharing it shares nothing
    between cases."""
    from adversarial.sandbox import Sandbox

    box = Sandbox()
    yield box
    box.close()


def pytest_configure(config):
    # An xdist worker starts with SIGINT ignored, and every process a test starts would
    # inherit that (a `trajgen` process signalled before it installs its handlers would
    # then carry on, and the streamer's "previous handler" would be SIG_IGN): the worker
    # takes Python's own handler, as a test process run without xdist has.
    if (os.environ.get("PYTEST_XDIST_WORKER") is not None
            and signal.getsignal(signal.SIGINT) is signal.SIG_IGN):
        signal.signal(signal.SIGINT, signal.default_int_handler)
    config.addinivalue_line(
        "markers", "realtime: streams on the wall clock (or times itself); under xdist it "
                   "runs alone, with the other workers waiting (see exclusive_realtime)")


def pytest_collection_modifyitems(session, config, items):
    """The tests marked ``realtime`` first, each group in collection order otherwise.

    Under xdist a realtime test waits until the other worker's current test ends: placed
    among the others it could wait a minute and more behind a long one, with its own
    worker idle.  At the front, both workers start on them, so a realtime test waits at
    most for the other's realtime test, which it could not share the CPUs with anyway;
    the rest of the run is then all side by side.  A realtime test that lets the others
    in before it ends (``realtime_lock.share()``) comes last among them: the other worker
    then has tests to run beside what is left of it, not another realtime test waiting
    for it to end.  The same sort on every worker (xdist needs one collection order)."""
    items.sort(key=lambda item: (item.get_closest_marker("realtime") is None,
                                 "realtime_lock" in item.fixturenames))


class _RealtimeLock:
    """The lock a test holds under xdist (see :func:`exclusive_realtime`)."""

    def __init__(self, file=None, exclusive: bool = False):
        self.file, self.exclusive = file, exclusive

    def share(self) -> None:
        """The test's wall-clock part is over: it holds the shared lock from now on, so
        the other worker's tests run beside what is left of it (rendering a video,
        drawing a plot, reading files back).  Without xdist, or called again: nothing.
        The exclusive lock becomes a shared one in one step (Linux converts a flock
        without letting a waiting exclusive lock in between)."""
        if self.file is not None and self.exclusive:
            import fcntl

            fcntl.flock(self.file, fcntl.LOCK_SH)
            self.exclusive = False


@pytest.fixture(autouse=True)
def exclusive_realtime(request, tmp_path_factory):
    """Under pytest-xdist, a test marked ``realtime`` holds an exclusive lock and every
    other test a shared one, on one file all workers see: a wall-clock test never shares
    the 2 CPUs with another worker's test (its ticks would come late for no fault of
    ours); tests that keep no time run side by side.  A realtime test whose wall-clock
    part ends before it does lets the others in with ``realtime_lock.share()``.
    Fixtures of a wider scope (a module's emulator, the sandbox) are set up before the
    lock is taken.  Without xdist: nothing."""
    worker = os.environ.get("PYTEST_XDIST_WORKER")
    if worker is None:
        yield _RealtimeLock()
        return
    import fcntl

    # every worker's basetemp is a folder of the same run's root
    lock = tmp_path_factory.getbasetemp().parent / "realtime.lock"
    exclusive = request.node.get_closest_marker("realtime") is not None
    with open(lock, "a") as f:
        fcntl.flock(f, fcntl.LOCK_EX if exclusive else fcntl.LOCK_SH)
        try:
            yield _RealtimeLock(f, exclusive)
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


@pytest.fixture
def realtime_lock(exclusive_realtime):
    """This test's lock (:class:`_RealtimeLock`): ``realtime_lock.share()`` once its
    wall-clock part is over."""
    return exclusive_realtime
