"""Bake benchmark: lat-long 2048 x 1024 -> cube 6 x 512^2, ours against py360convert.

Ours: ``mi_envmap.envmap.bake`` with 4 x 4 = 16 area samples per texel (solid-angle
weighted, bilinear lookups of the source), from the float32 panorama as a numpy array
to the cube texels as a numpy array (the EnvMap made from the array is timed too).
Theirs: ``py360convert.e2c(img, face_w=512, cube_format='dice')``, one bilinear
sample per texel, on the same float32 array. The source is ``builtin:test`` baked to
lat-long 1024 rows (sky, a sun, a checker band, a zone plate).

After one warm-up run each (kernel compilation), the two alternate for ``--runs``
rounds; the medians are compared.

    python bench/bake.py [--runs 7]

Goals: ours / py360convert <= 0.5, and >= 100 M texel samples per second.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from mi_envmap import _runtime  # noqa: E402  (before drjit: picks a libLLVM >= 16)

FACE = 512
SAMPLES = 4  # per axis: 16 per texel
ROWS = 1024  # source: 2048 x 1024
GOAL_RATIO = 0.5
GOAL_RATE = 100e6


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=7, help="timed rounds (>= 5; default 7)")
    parser.add_argument("--variant", default=None, help="Mitsuba variant (default llvm_ad_rgb)")
    args = parser.parse_args(argv)
    runs = max(5, args.runs)
    variant = _runtime.set_variant(args.variant)

    import drjit as dr
    import numpy as np
    import py360convert

    from mi_envmap.envmap import EnvMap, bake
    from mi_envmap.envmap import load_source

    panorama = bake(load_source("builtin:test"), "latlong", ROWS, samples=2).texels  # (1, 1024, 2048, 3)
    image = np.ascontiguousarray(panorama[0], dtype=np.float32)

    def ours():
        return bake(EnvMap("latlong", image[None]), "cube", FACE, samples=SAMPLES).texels

    def theirs():
        return py360convert.e2c(image, face_w=FACE, cube_format="dice")

    cube, dice = ours(), theirs()  # warm-up: compiles the kernel, loads everything
    assert cube.shape == (6, FACE, FACE, 3) and dice.shape == (3 * FACE, 4 * FACE, 3)
    times = {"ours": [], "py360convert": []}
    for _ in range(runs):
        for name, fn in (("ours", ours), ("py360convert", theirs)):
            start = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - start)
    t_ours = statistics.median(times["ours"])
    t_theirs = statistics.median(times["py360convert"])
    samples = 6 * FACE * FACE * SAMPLES * SAMPLES
    ratio = t_ours / t_theirs
    rate = samples / t_ours
    threads = dr.thread_count() if hasattr(dr, "thread_count") else "?"
    print(f"bake: lat-long {2 * ROWS}x{ROWS} -> cube 6x{FACE}^2, variant {variant}, "
          f"{threads} threads, median of {runs}")
    print(f"  ours (mi_envmap.envmap.bake, {SAMPLES * SAMPLES} samples/texel): {t_ours:.4f} s")
    print(f"  py360convert.e2c (1 bilinear sample/texel):  {t_theirs:.4f} s")
    print(f"  ratio ours / py360convert: {ratio:.3f} (goal <= {GOAL_RATIO})")
    print(f"  our texel samples per second: {rate / 1e6:.0f} M/s (goal >= {GOAL_RATE / 1e6:.0f} M/s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
