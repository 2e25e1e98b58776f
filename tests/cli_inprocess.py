"""``trajgen`` run inside the test process: the function ``python -m trajgen`` calls
(:func:`trajgen.cli.main`) with an argv, its stdout and stderr captured, its exit code
returned (a ``SystemExit`` from argparse included), and whatever process-wide state a
command may change put back afterwards, so tests stay independent of their order.

A fresh ``python -m trajgen`` costs ~0.4 s of CPU before it does anything (the
interpreter, numpy, MuJoCo, the command modules); in process a command costs only its
work.  Use a subprocess instead where the process is the point: signals, stdin or a tty,
"no traceback" of a fresh process, import time and cold start, child processes
(``--emulate``, the planning process), environment variables read at start.

Put back after each call: stdin, the working folder, ``os.environ``, ``sys.argv``, ``sys.path``,
the handlers of every signal, :data:`trajgen.signals.received`, the warning filters,
the root logger's handlers and level, and, when matplotlib is loaded, its backend, its
rcParams, and the figures the command left open closed (the test's own stay).
"""

from __future__ import annotations

import contextlib
import io
import logging
import os
import signal
import sys
import tempfile
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

_SIGNALS = tuple(s for s in signal.Signals
                 if s not in (signal.SIGKILL, signal.SIGSTOP))


def _handlers() -> dict:
    out = {}
    for s in _SIGNALS:
        try:
            out[s] = signal.getsignal(s)
        except (ValueError, OSError):
            pass
    return out


def _put_back_handlers(saved: dict) -> None:
    for s, handler in saved.items():
        if handler is None:             # installed outside Python: nothing to put back
            continue
        try:
            if signal.getsignal(s) is not handler:
                signal.signal(s, handler)
        except (ValueError, OSError):
            pass


def run_trajgen(*args, cwd: str | Path | None = ROOT) -> tuple[int, str, str]:
    """``trajgen ARGS`` in process, in ``cwd`` (default: the repository, as the
    subprocess helpers ran it; None: the current folder), stdin an empty file (no tty):
    (exit code, stdout, stderr).  Arguments are str()-ed.  Not for ``live`` on stdin,
    which needs real file descriptors (a subprocess is)."""
    from trajgen import signals
    from trajgen.cli import main

    argv = [str(a) for a in args]
    out, err = io.StringIO(), io.StringIO()
    stdin = tempfile.TemporaryFile("r")
    saved_stdin = sys.stdin
    saved_cwd = os.getcwd()
    saved_env = dict(os.environ)
    saved_argv, saved_path = list(sys.argv), list(sys.path)
    saved_handlers = _handlers()
    root = logging.getLogger()
    saved_log = (list(root.handlers), root.level)
    mpl = sys.modules.get("matplotlib")
    saved_mpl = (mpl.get_backend(), mpl.rcParams.copy()) if mpl is not None else None
    plt = sys.modules.get("matplotlib.pyplot")
    saved_figures = set(plt.get_fignums()) if plt is not None else set()
    try:
        if cwd is not None:
            os.chdir(cwd)
        sys.argv = ["trajgen", *argv]
        sys.stdin = stdin
        with warnings.catch_warnings(), contextlib.redirect_stdout(out), \
                contextlib.redirect_stderr(err):
            try:
                code = main(argv)
            except SystemExit as exc:   # argparse: --help, --version, usage errors
                code = exc.code if isinstance(exc.code, int) else int(exc.code is not None)
    finally:
        sys.stdin = saved_stdin
        stdin.close()
        os.chdir(saved_cwd)
        if os.environ != saved_env:
            os.environ.clear()
            os.environ.update(saved_env)
        sys.argv, sys.path[:] = saved_argv, saved_path
        _put_back_handlers(saved_handlers)
        signals.received = None
        root.handlers[:] = saved_log[0]
        root.setLevel(saved_log[1])
        plt = sys.modules.get("matplotlib.pyplot")
        if plt is not None:             # the figures the command left open, not the test's
            for number in set(plt.get_fignums()) - saved_figures:
                plt.close(number)
        mpl = sys.modules.get("matplotlib")
        if mpl is not None:
            if saved_mpl is not None:
                backend, rc = saved_mpl
                if mpl.get_backend().lower() != backend.lower():
                    mpl.use(backend)
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    mpl.rcParams.update({k: v for k, v in rc.items() if k != "backend"})
    return code, out.getvalue(), err.getvalue()
