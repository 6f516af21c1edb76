"""Compare benchmark: ``mi-envmap compare`` on a many-mesh scene against the renders it needs.

The scene is made in a temporary folder like Mitsuba's LEGO tutorial scene: ``--meshes``
diffuse boxes (``scripts/make_scenes.py``'s ``blocks_xml``, each its own PLY shape) on a
diffuse floor under Mitsuba's ``envmap`` on a Radiance ``.hdr`` panorama
(``scenes/diffuse_blocks/sky.hdr``, a sky with a sun 1 degree across), scaled and turned
about +Y: ``scenes/diffuse_blocks.xml`` with its 36 boxes replaced.

1. ``compare.run`` in emitter mode, timed whole (its stages from its progress calls).
2. In the same process, after it: the bare renders it needs, each scene made untimed
   by compare's renderer (loaded, or a flicker frame turned from the scene before it)
   and then timed as plain ``mi.render`` calls at their spp: the truth's K pair seeds, K floor seeds
   and the frames (K + K seeds each, at the frames' spp); per configuration its K pair
   seeds, the K pixel-centre renders (timed as K more renders at the same spp) and the
   frames (K seeds each).

Prints compare's wall and CPU time (the process's, all threads: other work on a shared
machine inflates it far less than the wall time), the sums of the bare renders and the
ratios (goal: within 1.5x; the LEGO-like case, 400 meshes at the defaults, under 90 s on
2 cores).

    python bench/compare_cost.py [--meshes 400] [--width 96] [--height 96] [--spp 16] [--res 32]
                                 [--params latlong,...] [--seeds 4]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))

GOAL_RATIO, GOAL_SECONDS = 1.5, 90.0


def write_scene(folder: Path, meshes: int) -> Path:
    """The many-mesh scene in ``folder``: the XML of scenes/diffuse_blocks.xml with
    ``meshes`` boxes, every path in it absolute."""
    from make_scenes import BLOCKS, blocks_xml
    scenes = ROOT / "scenes"
    blocks = folder / "blocks.xml"
    text = blocks_xml(meshes, BLOCKS["seed"], BLOCKS["bsdfs"])
    blocks.write_text(text.replace('value="meshes/box.ply"', f'value="{scenes / "meshes" / "box.ply"}"'),
                      encoding="utf-8")
    scene = (scenes / "diffuse_blocks.xml").read_text(encoding="utf-8")
    scene = scene.replace('filename="diffuse_blocks/blocks.xml"', f'filename="{blocks}"')
    scene = scene.replace('value="diffuse_blocks/sky.hdr"', f'value="{scenes / "diffuse_blocks" / "sky.hdr"}"')
    path = folder / "scene.xml"
    path.write_text(scene, encoding="utf-8")
    return path


def timed_compare(settings) -> tuple[float, float, list[tuple[str, float]]]:
    """compare.run's wall and CPU time (s) and (stage label, wall seconds since the previous stage)."""
    from mi_envmap import compare
    stages, last = [], [time.perf_counter()]

    def progress(step, total, label):
        now = time.perf_counter()
        stages.append((label, now - last[0]))
        last[0] = now

    start, cpu = time.perf_counter(), time.process_time()
    compare.run(settings, progress)
    return time.perf_counter() - start, time.process_time() - cpu, stages


def bare_renders(settings) -> tuple[float, float]:
    """Wall and CPU seconds of the plain mi.render calls that the comparison's renders stand for."""
    import drjit as dr
    import mitsuba as mi
    from mi_envmap import compare
    s = settings
    c = compare.prepare(compare.Settings(**{**s.__dict__, "out": s.out + "-bare"}))
    seeds, floor = compare.pair_seeds(s), compare.pair_seeds(s, "floor")
    jobs = [(c.truth(), s.spp, seeds + floor + seeds)]  # pairs, floor pairs, pixel centres
    jobs += [(c.truth(k * s.frame_step), s.frame_spp, seeds + floor) for k in range(s.frames)]
    for p, mode in c.cells:
        jobs.append((compare.configuration_scene(c, p, mode), s.spp, seeds + seeds))  # pairs, pixel centres
        jobs += [(compare.configuration_scene(c, p, mode, k * s.frame_step), s.frame_spp, seeds)
                 for k in range(s.frames)]
    seconds = cpu = 0.0
    for root, spp, job_seeds in jobs:
        scene = c.renderer.load(root)
        for seed in job_seeds:
            start, begin = time.perf_counter(), time.process_time()
            dr.eval(mi.render(scene, seed=seed, spp=spp))
            dr.sync_thread()
            seconds += time.perf_counter() - start
            cpu += time.process_time() - begin
        del scene
    c.renderer.release()
    c.folder.release()
    return seconds, cpu


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--meshes", type=int, default=400)
    parser.add_argument("--width", type=int, default=96)
    parser.add_argument("--height", type=int, default=96)
    parser.add_argument("--spp", type=int, default=16)
    parser.add_argument("--res", type=int, default=32)
    parser.add_argument("--seeds", type=int, default=4, help="K, the seed pairs")
    parser.add_argument("--params", default=None, help="parameterizations (default: all)")
    args = parser.parse_args(argv)
    from mi_envmap import _runtime
    _runtime.set_variant(None)
    from mi_envmap import compare

    with tempfile.TemporaryDirectory(prefix="mi-envmap-bench-compare-") as tmp:
        tmp = Path(tmp)
        scene = write_scene(tmp, args.meshes)
        names = tuple(args.params.split(",")) if args.params else compare.Settings("", "").params
        settings = compare.Settings(str(scene), str(tmp / "out"), params=names, modes=("emitter",), res=args.res,
                                    spp=args.spp, seeds=args.seeds, width=args.width, height=args.height)
        wall, cpu, stages = timed_compare(settings)
        bare, bare_cpu = bare_renders(settings)
    print(f"{args.meshes} boxes, {args.width}x{args.height}, {args.spp} spp, res {args.res}, K = {args.seeds}, "
          f"emitter mode, {len(names)} parameterizations, {os.cpu_count()} cores")
    for label, seconds in stages:
        print(f"  {label}: {seconds:.1f} s")
    print(f"compare {wall:.1f} s wall, {cpu:.1f} s CPU; bare renders {bare:.1f} s wall, {bare_cpu:.1f} s CPU; "
          f"ratio {wall / bare:.2f} wall, {cpu / bare_cpu:.2f} CPU; load average {os.getloadavg()[0]:.1f} "
          f"(goals: ratio <= {GOAL_RATIO}, compare < {GOAL_SECONDS:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
