"""Peak memory of ``selfdrive sim``: the resident set size at its highest, per run.

    python benchmarks/bench_sim_memory.py [--scenario full-mission] [--detector onnx] [--video]

Runs ``selfdrive sim --no-video`` (or with the video) in a child process, once per detector
asked for, and prints the child's peak RSS (``ru_maxrss`` of the waited-for child: the most
memory it ever held resident) and its wall time. Target: at most 200 MB with the shipped model.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time


def peak_rss_mb(args: list[str]) -> tuple[float, float, int]:
    """(peak RSS in MB, wall seconds, exit code) of ``python -m selfdrive.cli ARGS`` run alone."""
    t0 = time.perf_counter()
    # a fresh process per measurement: ru_maxrss of RUSAGE_CHILDREN is the largest of all
    # children waited for, so each run is measured from a new parent too
    code = (
        "import resource, subprocess, sys\n"
        "rc = subprocess.call([sys.executable, '-m', 'selfdrive.cli', *sys.argv[1:]],"
        " stdout=subprocess.DEVNULL)\n"
        "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss, rc)\n"
    )
    out = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, check=True)
    kb, rc = out.stdout.split()
    return int(kb) / 1024.0, time.perf_counter() - t0, int(rc)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="full-mission")
    parser.add_argument("--detector", action="append", default=None, help="onnx, oracle or a model path")
    parser.add_argument("--video", action="store_true", help="write run.mp4 as well")
    args = parser.parse_args()
    print(f"machine: {os.cpu_count()} cpus, load average {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    for det in args.detector or ["onnx", "oracle"]:
        with tempfile.TemporaryDirectory() as out:
            shown = ["sim", "--scenario", args.scenario, "--detector", det] + ([] if args.video else ["--no-video"])
            mb, wall_s, rc = peak_rss_mb([*shown, "--out", out])
        print(f"selfdrive {' '.join(shown)}: peak RSS {mb:.0f} MB, {wall_s:.1f} s, "
              f"exit {rc} (target <= 200 MB)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
