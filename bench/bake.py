"""Bake benchmark: the power-keeping bake of map files (mi_envmap.maps.resample) against today's
point-sampled bake (4 x 4 bilinear lookups per texel, ``bake(env.radiance_function(...),
refine=False)``),
and ours against py360convert.

Parts (``--part``, default all but ``py360``):

* ``power``: synthetic lat-long panoramas 1024 x 512 (a sky of 1; a 0.5-degree sun of 3e4 at a
  random direction, 3 seeds; small windows of 1e3; 200 lamps of 3e3 a texel each) baked into
  every parameterization at N = 4 .. 128 per face (``--big``: 256 and 512 too): the largest
  relative power error (RGB) of each method, per parameterization and N. Power is the sum of
  texel radiance x exact texel solid angle (``EnvMap.power``, checked in tests/param/test_param.py).
* ``time``: the sun panorama into a cube (``--params``: those parameterizations) at N = 4 ..
  512: the two methods alternate for ``--runs`` rounds after a warm-up; medians and their ratio.
* ``error``: per parameterization at the demo's budgets (cube-equivalent 8 and 32) on the sun
  panorama and builtin:test: the bake's error (its map against a converged bake of the same
  grid, mi_envmap.maps.envmap.bake_check) next to the parameterization's direction-space error
  (mi_envmap.measure.directions.direction_error), both relative RMS over the sphere.
* ``py360``: lat-long 2048 x 1024 -> cube 6 x 512^2, ours against py360convert.e2c.

    python bench/bake.py [--part power time error py360] [--runs 5] [--big] [--params cube ...]
"""

from __future__ import annotations

import argparse
import math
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


SUN = (3e4, math.radians(0.25))
BUDGETS = (4, 8, 16, 32, 64, 128)
BIG_BUDGETS = (256, 512)
TIME_BUDGETS = (4, 8, 16, 32, 64, 128, 256, 512)


def panoramas(rows: int = 512) -> dict:
    """name -> lat-long texels (1, rows, 2 rows, 3) float32 (module docstring)."""
    import numpy as np

    from mi_envmap.maps.sources import sun_panorama_texels

    out = {}
    for seed in range(3):
        axis = np.random.default_rng(seed).normal(size=3)
        out[f"sun {seed}"] = sun_panorama_texels(rows, axis / np.linalg.norm(axis), *SUN)
    rng = np.random.default_rng(7)
    windows = np.ones((1, rows, 2 * rows, 3), np.float32)
    for _ in range(6):
        r, c = rng.integers(0, rows - 6), rng.integers(0, 2 * rows - 4)
        windows[0, r:r + rng.integers(2, 6), c:c + rng.integers(1, 4)] = 1e3
    out["windows"] = windows
    lamps = np.ones((1, rows, 2 * rows, 3), np.float32)
    lamps[0, rng.integers(0, rows, 200), rng.integers(0, 2 * rows, 200)] = 3e3
    out["lamps"] = lamps
    return out


def part_power(big: bool) -> None:
    import numpy as np

    from mi_envmap.maps.envmap import EnvMap, bake
    from mi_envmap.param import PARAMETERIZATIONS, get

    budgets = BUDGETS + (BIG_BUDGETS if big else ())
    sources = {name: EnvMap("latlong", t) for name, t in panoramas().items()}
    print(f"power: largest |baked / source - 1| over {len(sources)} panoramas ({', '.join(sources)}), "
          "new (today)")
    print("param".ljust(11) + "".join(f"N={n}".rjust(22) for n in budgets))
    for name in PARAMETERIZATIONS:
        cells = []
        for n in budgets:
            n = n + 1 if get(name).even_resolution and n % 2 else n
            worst = [0.0, 0.0]
            for env in sources.values():
                start = time.perf_counter()
                worst[0] = max(worst[0], float(np.abs(bake(env, name, n).power() / env.power() - 1).max()))
                seconds = time.perf_counter() - start
                old = bake(env.radiance_function("bilinear"), name, n, refine=False)
                worst[1] = max(worst[1], float(np.abs(old.power() / env.power() - 1).max()))
            cells.append(f"{worst[0]:.1e} ({worst[1]:.1e})" + (f" {seconds:.1f}s" if n > 128 else ""))
        print(name.ljust(11) + "".join(c.rjust(22) for c in cells), flush=True)


def part_time(runs: int, names: list) -> None:
    from mi_envmap.maps.envmap import EnvMap, bake

    env = EnvMap("latlong", panoramas()["sun 0"])
    today = env.radiance_function("bilinear")
    for name in names:
        print(f"time: the sun panorama 1024 x 512 -> {name}, median of {runs} (s)")
        for n in TIME_BUDGETS:
            bake(env, name, n), bake(today, name, n, refine=False)  # warm-up: compiles the kernels
            times = {"new": [], "today": []}
            for _ in range(runs):
                for label, source in (("new", env), ("today", today)):
                    start = time.perf_counter()
                    bake(source, name, n, refine=False)
                    times[label].append(time.perf_counter() - start)
            new, old = statistics.median(times["new"]), statistics.median(times["today"])
            print(f"  {name} N={n}: new {new:.3f}  today {old:.3f}  ratio {new / old:.2f}", flush=True)


def part_error() -> None:
    from mi_envmap.measure import directions
    from mi_envmap.compare import resolutions
    from mi_envmap.maps.envmap import EnvMap, bake, bake_check, load_source
    from mi_envmap.param import PARAMETERIZATIONS
    from mi_envmap.sweep import demo_settings

    sources = {"sun panorama": EnvMap("latlong", panoramas()["sun 0"]), "builtin:test": load_source("builtin:test")}
    budgets = demo_settings("unused").res
    print("error: bake error (map vs a converged bake of its grid) / parameterization error "
          "(map vs source over the sphere), relative RMS")
    print("| source | budget | " + " | ".join(PARAMETERIZATIONS) + " |")
    print("|---|---|" + "---|" * len(PARAMETERIZATIONS))
    for label, source in sources.items():
        for res in budgets:
            cells = []
            for name, n in resolutions(list(PARAMETERIZATIONS), res).items():
                env = bake(source, name, n)
                cones = directions.bright_cones(source) if isinstance(source, EnvMap) else None
                direction = directions.direction_error(env, source, "bilinear", cones=cones)
                cells.append(f"{bake_check(env, source)['relative_rms']:.2g} / {direction.total.relative:.2g}")
            print(f"| {label} | {res} | " + " | ".join(cells) + " |", flush=True)


def part_py360(runs: int) -> None:
    """Lat-long 2048 x 1024 -> cube 6 x 512^2: ours (4 x 4 strata) against py360convert.e2c."""
    import drjit as dr
    import numpy as np
    import py360convert

    from mi_envmap.maps.envmap import EnvMap, bake, load_source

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
    print(f"bake: lat-long {2 * ROWS}x{ROWS} -> cube 6x{FACE}^2, "
          f"{threads} threads, median of {runs}")
    print(f"  ours (mi_envmap.maps.envmap.bake, {SAMPLES * SAMPLES} samples/texel): {t_ours:.4f} s")
    print(f"  py360convert.e2c (1 bilinear sample/texel):  {t_theirs:.4f} s")
    print(f"  ratio ours / py360convert: {ratio:.3f} (goal <= {GOAL_RATIO})")
    print(f"  our texel samples per second: {rate / 1e6:.0f} M/s (goal >= {GOAL_RATE / 1e6:.0f} M/s)")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--part", nargs="+", choices=("power", "time", "error", "py360"),
                        default=["power", "time", "error"])
    parser.add_argument("--runs", type=int, default=5, help="timed rounds (>= 3; default 5)")
    parser.add_argument("--big", action="store_true", help="power at N = 256 and 512 too")
    parser.add_argument("--variant", default=None, help="Mitsuba variant (default llvm_ad_rgb)")
    parser.add_argument("--params", nargs="+", default=["cube"], metavar="NAME",
                        help="the time part's targets (default cube; 'all': every parameterization)")
    args = parser.parse_args(argv)
    variant = _runtime.set_variant(args.variant)
    print(f"variant {variant}")
    runs = max(3, args.runs)
    from mi_envmap.param import PARAMETERIZATIONS

    names = list(PARAMETERIZATIONS) if args.params == ["all"] else args.params
    unknown = sorted(set(names) - set(PARAMETERIZATIONS))
    if unknown:
        parser.error(f"unknown parameterization {unknown[0]!r}; choose from {', '.join(PARAMETERIZATIONS)} or all")
    for part in args.part:
        {"power": lambda: part_power(args.big), "time": lambda: part_time(runs, names), "error": part_error,
         "py360": lambda: part_py360(runs)}[part]()
    return 0


if __name__ == "__main__":
    sys.exit(main())
