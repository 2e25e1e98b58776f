"""Start-up of the `trajgen` command (issue 22, item 7): `trajgen --version` and
`trajgen --help` should take at most 0.5 s, the median of 5 fresh processes with the OS
file cache warm.

Each command is run once to warm the cache, then 5 times; the peer, measured in the same
run, is `python -c pass` of the same interpreter (what no program can go below).  Also
measured: the console script (``.venv/bin/trajgen``) against ``python -m trajgen``, and a
verb's own ``--help`` (``trajgen run --help``, which imports the verb and with it numpy
and MuJoCo) for scale.

    .venv/bin/python benchmarks/bench_startup.py [--repeat 5]

Measured 2026-12-25 09:20 UTC (load 3-5 on 2 shared CPUs): python -c pass 21 ms;
trajgen --version 50 ms (2.4x), --help 42 ms (2.0x), python -m trajgen --version 40 ms,
trajgen run --help 266 ms (12.9x).  main before this change, the same minute: --version
586 ms, --help 455 ms (this branch: 51 ms, 63 ms).
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TARGET_S = 0.5


def median_wall(argv: list[str], repeat: int) -> float:
    """Median wall time (s) of ``repeat`` fresh processes of ``argv``, after one warm-up."""
    subprocess.run(argv, cwd=ROOT, capture_output=True, check=True)
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        subprocess.run(argv, cwd=ROOT, capture_output=True, check=True)
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    script = Path(sys.executable).with_name("trajgen")
    console = [str(script)] if script.exists() else [shutil.which("trajgen") or ""]
    cases = {
        "python -c pass": [sys.executable, "-c", "pass"],
        "trajgen --version": [*console, "--version"],
        "trajgen --help": [*console, "--help"],
        "python -m trajgen --version": [sys.executable, "-m", "trajgen", "--version"],
        "trajgen run --help": [*console, "run", "--help"],
    }
    figures = {name: median_wall(argv, args.repeat) for name, argv in cases.items()}
    peer = figures["python -c pass"]
    print(f"median of {args.repeat} fresh processes, file cache warm "
          f"(peer: python -c pass = {peer * 1e3:.0f} ms)")
    for name, seconds in figures.items():
        mark = ""
        if name in ("trajgen --version", "trajgen --help"):
            mark = "  ok" if seconds <= TARGET_S else f"  OVER the {TARGET_S} s target"
        print(f"  {name:30s} {seconds * 1e3:7.0f} ms  {seconds / peer:5.1f}x python -c pass"
              f"{mark}")
    return 0 if all(figures[n] <= TARGET_S for n in ("trajgen --version",
                                                        "trajgen --help")) else 1


if __name__ == "__main__":
    sys.exit(main())
