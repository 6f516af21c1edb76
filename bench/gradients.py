"""Gradient-render benchmark: the time of one differentiable render (primal + backward pass
w.r.t. the emitter's ``data``) of our emitters against Mitsuba's C++ ``envmap``.

The scene: ``--size`` squared pixels, ``prb`` with max_depth 3, a diffuse sphere lit by a
lat-long map of ``--rows`` x 2 ``--rows`` random texels (``envmap`` and ``latlong_envmap``
the same texels; the other parameterizations ``builtin:test`` at an equal texel count). Per emitter: one warm-up (kernel compilation and, for
ours, the storage's derivative matrix), then ``--runs`` timed renders of ``mi.render`` +
``dr.backward`` of the image mean; the median and its ratio to ``envmap`` are printed.

    python bench/gradients.py [--runs 3] [--size 128] [--spp 16] [--rows 64] [--variant V]
"""

from __future__ import annotations

import argparse
import gc
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from mi_envmap import _runtime  # noqa: E402  (before drjit: picks a libLLVM >= 16)

NAMES = ("latlong", "cube", "octahedral", "sphere")


def scene_of(emitter: dict, size: int):
    import mitsuba as mi
    T = mi.ScalarTransform4f
    return mi.load_dict({
        "type": "scene", "integrator": {"type": "prb", "max_depth": 3},
        "sensor": {"type": "perspective", "fov": 50, "to_world": T().look_at([0, 0, 3.5], [0, 0, 0], [0, 1, 0]),
                   "film": {"type": "hdrfilm", "width": size, "height": size}},
        "sphere": {"type": "sphere", "bsdf": {"type": "diffuse"}},
        "environment": emitter})


def gradient_render_time(scene, spp: int, seed: int) -> float:
    import drjit as dr
    import mitsuba as mi
    params = mi.traverse(scene)
    leaf = mi.TensorXf(params["environment.data"])
    dr.enable_grad(leaf)
    params["environment.data"] = leaf
    params.update()
    start = time.perf_counter()
    image = mi.render(scene, params, spp=spp, seed=seed)
    dr.backward(dr.mean(image, axis=None))
    dr.eval(dr.grad(leaf))
    dr.sync_thread()
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=3, help="timed renders per emitter (default 3)")
    parser.add_argument("--size", type=int, default=128, help="image edge in pixels (default 128)")
    parser.add_argument("--spp", type=int, default=16, help="samples per pixel (default 16)")
    parser.add_argument("--rows", type=int, default=64, help="rows of the lat-long map (default 64)")
    parser.add_argument("--variant", default=None,
                        help="any JIT variant the plugins run in (default MI_ENVMAP_VARIANT, else llvm_ad_rgb)")
    args = parser.parse_args()
    variant = _runtime.set_variant(args.variant, plugins_only=True)
    import mitsuba as mi
    import numpy as np
    import mi_envmap
    from mi_envmap import param as params
    mi_envmap.register()
    texels = np.random.default_rng(0).uniform(0.2, 1.0, (args.rows, 2 * args.rows, 3)).astype(np.float32)
    bitmap = mi.Bitmap(texels)
    setups = {"Mitsuba `envmap`": {"type": "envmap", "bitmap": bitmap},
              "`latlong_envmap`": {"type": "latlong_envmap", "bitmap": bitmap}}
    for name in NAMES[1:]:
        p = params.get(name)
        n = p.resolution_for_texel_count(texels.shape[0] * texels.shape[1])
        setups[f"`{p.plugin_name}`"] = {"type": p.plugin_name, "source": "builtin:test", "resolution": n}
    times = {}
    for label, emitter in setups.items():
        scene = scene_of(emitter, args.size)
        gradient_render_time(scene, args.spp, 0)  # warm-up
        times[label] = statistics.median(gradient_render_time(scene, args.spp, 1 + r) for r in range(args.runs))
        del scene
        gc.collect()
    anchor = times["Mitsuba `envmap`"]
    print(f"{variant}, prb max_depth 3, {args.size}x{args.size}, {args.spp} spp, map {2 * args.rows}x{args.rows} texels; "
          f"median of {args.runs} (render + backward)")
    print("| emitter | time (s) | ratio |\n|---|---|---|")
    for label, t in times.items():
        print(f"| {label} | {t:.3f} | {t / anchor:.2f} |")


if __name__ == "__main__":
    main()
