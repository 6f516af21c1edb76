"""Demo benchmark: the wall time of ``mi-envmap demo`` with an empty kernel cache.

Each run is ``python -m mi_envmap demo --out TMP`` in a fresh process whose Dr.Jit
kernel cache is a new empty folder (``DRJIT_CACHE_DIR``, which Dr.Jit reads at start-up
in place of ``~/.drjit``: the user's cache is neither emptied nor used), so every kernel
compiles again, as on a first run. ``--warm`` gives every run the same cache folder,
filled by one untimed run first (the time of a demo whose kernels are cached).

    python bench/demo.py [--runs 3] [--warm]

Prints each run's wall time, the load average around it (other work on the machine
slows the demo), the median and the spread (min-max). Goal: median < 60 s on 2 cores.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
GOAL = 60.0


def run_demo(cache: Path, out: Path) -> float:
    """One demo in a fresh process with ``cache`` as its kernel cache; its wall time (s)."""
    env = dict(os.environ, DRJIT_CACHE_DIR=str(cache),
               PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    start = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "mi_envmap", "demo", "--out", str(out), "--force"], cwd=ROOT,
                          env=env, capture_output=True, text=True)
    seconds = time.perf_counter() - start
    if proc.returncode != 0:
        sys.exit(f"bench/demo.py: the demo failed (status {proc.returncode}):\n{proc.stderr[-3000:]}")
    return seconds


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3, help="timed runs (default 3)")
    parser.add_argument("--warm", action="store_true", help="one kernel cache for all runs, filled first")
    args = parser.parse_args(argv)
    times = []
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
            seconds = run_demo(cache, tmp / "out")
            kernels = sum(1 for _ in cache.iterdir())
            times.append(seconds)
            print(f"run {k + 1}: {seconds:.1f} s ({kernels} cached kernels after it; load average "
                  f"{before:.2f} before, {os.getloadavg()[0]:.2f} after)", flush=True)
    cache_state = "warm kernel cache" if args.warm else "empty kernel cache"
    print(f"demo, {cache_state}, {os.cpu_count()} cores: median {statistics.median(times):.1f} s, "
          f"spread {min(times):.1f}-{max(times):.1f} s over {len(times)} runs (goal < {GOAL:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
