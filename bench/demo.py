"""Demo benchmark: the wall time of ``mi-envmap demo`` with an empty kernel cache.

Each run is ``python -m mi_envmap demo --out TMP`` in a fresh process whose Dr.Jit
kernel cache is a new empty folder (``DRJIT_CACHE_DIR``, which Dr.Jit reads at start-up
in place of ``~/.drjit``: the user's cache is neither emptied nor used), so every kernel
compiles again, as on a first run. ``--warm`` gives every run the same cache folder,
filled by one untimed run first (the time of a demo whose kernels are cached).

    python bench/demo.py [--runs 3] [--warm]

Prints each run's wall time, its CPU time (user + system of the demo and its workers,
which other work on a shared machine does not inflate the way it does the wall time: on
an otherwise idle machine the wall time is about the CPU time over the cores the demo
keeps busy), the load average around it, the median and the spread (min-max) of both.
Goal: median wall time < 60 s on 2 cores.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
GOAL = 60.0


def _children_cpu() -> float:
    """CPU seconds (user + system) of this process's finished children so far."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def run_demo(cache: Path, out: Path) -> tuple[float, float]:
    """One demo in a fresh process with ``cache`` as its kernel cache; its wall time and
    CPU time (s), the CPU time of its worker processes included."""
    env = dict(os.environ, DRJIT_CACHE_DIR=str(cache),
               PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    cpu, start = _children_cpu(), time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "mi_envmap", "demo", "--out", str(out), "--force"], cwd=ROOT,
                          env=env, capture_output=True, text=True)
    seconds = time.perf_counter() - start
    if proc.returncode != 0:
        sys.exit(f"bench/demo.py: the demo failed (status {proc.returncode}):\n{proc.stderr[-3000:]}")
    return seconds, _children_cpu() - cpu


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3, help="timed runs (default 3)")
    parser.add_argument("--warm", action="store_true", help="one kernel cache for all runs, filled first")
    args = parser.parse_args(argv)
    times, cpus = [], []
    with tempfile.TemporaryDirectory(prefix="mi-envmap-bench-demo-") as tmp:
        tmp = Path(tmp)
        shared = tmp / "cache-warm"
        if args.warm:
            shared.mkdir()
            run_demo(shared, tmp / "out")
        for k in range(args.runs):
            cache = shared if args.warm else tmp / f"cache-{k}"
            cache.mkdir(exist_ok=True)
            before = os.getloadavg()[0]
            seconds, cpu = run_demo(cache, tmp / "out")
            kernels = sum(1 for _ in cache.iterdir())
            times.append(seconds)
            cpus.append(cpu)
            print(f"run {k + 1}: {seconds:.1f} s wall, {cpu:.1f} s CPU ({kernels} cached kernels after it; load average "
                  f"{before:.2f} before, {os.getloadavg()[0]:.2f} after)", flush=True)
    cache_state = "warm kernel cache" if args.warm else "empty kernel cache"
    print(f"demo, {cache_state}, {os.cpu_count()} cores: median {statistics.median(times):.1f} s, "
          f"spread {min(times):.1f}-{max(times):.1f} s over {len(times)} runs (goal < {GOAL:.0f} s); CPU time: "
          f"median {statistics.median(cpus):.1f} s, spread {min(cpus):.1f}-{max(cpus):.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
