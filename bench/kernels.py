"""Kernel benchmark: how many kernels a sweep over texel budgets compiles, and their share of its time.

Each run is a fresh process with an empty Dr.Jit kernel cache (``DRJIT_CACHE_DIR``, a new
folder) that, for one plugin, renders a small scene ``--renders`` times per budget (seeds): a diffuse sphere on a
floor under ``<plugin>_envmap`` baked from ``builtin:test`` at that budget, each budget with
its own map rotation (``to_world``), ``scale`` and seed, as a sweep's cells and a flicker
run's frames differ. Dr.Jit's kernel history (``dr.JitFlag.KernelHistory``) counts the
kernels compiled (cache misses, neither in memory nor on disk) and their compile time
(code generation + LLVM back end), split into the loads (bake, storage, sampling
distribution) and the renders.

For each plugin a 1-budget and a ``--budgets``-budget run; goals: the renders of both
compile the same number of kernels, and the compile time of the long run is under 10 %
of its wall time.

    python bench/kernels.py [--plugins cube,latlong,...] [--budgets 5] [--size 64] [--spp 4] [--renders 1]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

#: Texel budgets, the first 6 x 16² (a cube of N = 16); each plugin takes the nearest N.
BUDGETS = (1536, 3456, 6144, 13824, 24576, 55296)
COMPILE_SHARE_GOAL = 0.10


def scene_dict(emitter: dict, size: int, spp: int) -> dict:
    import mitsuba as mi
    T = mi.ScalarTransform4f
    return {
        "type": "scene",
        "integrator": {"type": "path", "max_depth": 3},
        "sensor": {"type": "perspective", "fov": 40, "to_world": T().look_at([0, 1.5, 5], [0, 0.6, 0], [0, 1, 0]),
                   "film": {"type": "hdrfilm", "width": size, "height": size, "rfilter": {"type": "box"}},
                   "sampler": {"type": "independent", "sample_count": spp}},
        "sphere": {"type": "sphere", "center": [0, 1, 0], "radius": 1, "bsdf": {"type": "diffuse"}},
        "floor": {"type": "rectangle", "to_world": T().scale(10).rotate([1, 0, 0], -90), "bsdf": {"type": "diffuse"}},
        "env": emitter,
    }


def _compiled(history) -> tuple[int, float]:
    """(kernels compiled, their compile time in s) among the launches of ``history``."""
    import drjit as dr
    new = [k for k in history if k["type"] == dr.KernelType.JIT and not k["cache_hit"] and not k["cache_disk"]]
    return len(new), sum(k["codegen_time"] + k["backend_time"] for k in new) / 1000.0


def child(plugin: str, budgets: int, size: int, spp: int, renders: int) -> dict:
    """The sweep of one plugin over the first ``budgets`` budgets, in this process."""
    from mi_envmap import _runtime
    _runtime.set_variant(None)
    import drjit as dr
    import mitsuba as mi

    from mi_envmap.param import get
    from mi_envmap.mitsuba.scene import load_dict

    dr.set_flag(dr.JitFlag.KernelHistory, True)
    totals = {"load_kernels": 0, "load_compile_s": 0.0, "render_kernels": 0, "render_compile_s": 0.0}
    start = time.perf_counter()
    for k, texels in enumerate(BUDGETS[:budgets]):
        emitter = {"type": f"{plugin}_envmap", "source": "builtin:test",
                   "resolution": get(plugin).resolution_for_texel_count(texels), "scale": 1.0 + 0.25 * k,
                   "to_world": mi.ScalarTransform4f().rotate([0, 1, 0], 17.0 * (k + 1))}
        scene = load_dict(scene_dict(emitter, size, spp))
        dr.sync_thread()
        count, seconds = _compiled(dr.kernel_history())
        totals["load_kernels"] += count
        totals["load_compile_s"] += seconds
        for seed in range(renders):
            dr.eval(mi.render(scene, seed=k * renders + seed))
        dr.sync_thread()
        count, seconds = _compiled(dr.kernel_history())
        totals["render_kernels"] += count
        totals["render_compile_s"] += seconds
        del scene
    totals["wall_s"] = time.perf_counter() - start
    return totals


def run(plugin: str, budgets: int, size: int, spp: int, renders: int) -> dict:
    """:func:`child` in a fresh process with an empty kernel cache."""
    with tempfile.TemporaryDirectory(prefix="mi-envmap-bench-kernels-") as cache:
        env = dict(os.environ, DRJIT_CACHE_DIR=cache)
        proc = subprocess.run([sys.executable, __file__, "--child", plugin, str(budgets), str(size), str(spp), str(renders)],
                              env=env, capture_output=True, text=True, cwd=ROOT)
    if proc.returncode != 0:
        sys.exit(f"bench/kernels.py: the {plugin} run failed (status {proc.returncode}):\n{proc.stderr[-3000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    if argv is None and sys.argv[1:2] == ["--child"]:
        plugin, budgets, size, spp, renders = sys.argv[2], *map(int, sys.argv[3:7])
        print(json.dumps(child(plugin, budgets, size, spp, renders)))
        return 0
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plugins", default="latlong,sphere,paraboloid,cube,octahedral,equiarea,angular")
    parser.add_argument("--budgets", type=int, default=5, help=f"budgets of the long run, 2 .. {len(BUDGETS)}")
    parser.add_argument("--size", type=int, default=64, help="image edge in pixels (default 64)")
    parser.add_argument("--spp", type=int, default=4, help="samples per pixel (default 4)")
    parser.add_argument("--renders", type=int, default=1, help="renders per budget, one seed each (default 1)")
    args = parser.parse_args(argv)
    if not 2 <= args.budgets <= len(BUDGETS):
        parser.error(f"--budgets must be 2 .. {len(BUDGETS)}")
    print(f"{args.size}x{args.size} px, {args.spp} spp, {args.renders} render(s) a budget, {os.cpu_count()} cores, "
          f"load average {os.getloadavg()[0]:.1f}, empty kernel cache per run; "
          "kernels compiled: loads / renders")
    print(f"| plugin | 1 budget | {args.budgets} budgets | compile share of the {args.budgets}-budget wall |")
    print("|---|---|---|---|")
    missed = []
    for plugin in args.plugins.split(","):
        one, many = (run(plugin, count, args.size, args.spp, args.renders) for count in (1, args.budgets))
        share = (many["load_compile_s"] + many["render_compile_s"]) / many["wall_s"]
        print(f"| {plugin}_envmap | {one['load_kernels']} / {one['render_kernels']} | "
              f"{many['load_kernels']} / {many['render_kernels']} | {share:.1%} of {many['wall_s']:.1f} s |",
              flush=True)
        if many["render_kernels"] != one["render_kernels"]:
            missed.append(f"{plugin}: renders compile {many['render_kernels']} against {one['render_kernels']}")
        if share >= COMPILE_SHARE_GOAL:
            missed.append(f"{plugin}: compile share {share:.1%}")
    print("all goals met" if not missed else "missed: " + "; ".join(missed))
    return 0


if __name__ == "__main__":
    sys.exit(main())
