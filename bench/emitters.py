"""Emitter benchmark: our seven *_envmap plugins against Mitsuba's C++ ``envmap``.

The scene: 256 x 256 pixels, ``path`` with max_depth 4, a rough gold sphere
(``roughconductor``, alpha 0.2) over a diffuse floor, lit by the environment alone.
The environment is Mitsuba's ``sunsky`` (``builtin:sunsky``: zenith +Y, sun 30 degrees
up, a disc of about 0.54 degrees whose texels reach ~5e4).

Part 1, time: Mitsuba's ``envmap`` on the sky baked to lat-long 512 x 256 against each
of ours at equal texel count (``param.resolution_for_texel_count(512 * 256)``; lat-long
256 rows is the very same texels), 64 spp. Every emitter renders once to warm up
(kernel compilation), then the emitters take turns for ``--runs`` rounds; the median
wall time per render and its ratio to ``envmap`` are printed. Only one scene is alive
at a time: Dr.Jit compiles every live emitter into a render's kernel, so keeping all
seven scenes loaded would time all seven emitters in each render.

Part 2, sampling quality at equal spp (16 and 64): relMSE = mean((x - ref)^2 /
(ref^2 + 1e-2)) against a converged reference of the same emitter (``--ref-spp``),
averaged over ``--seeds`` independent renders, and its ratio to the relMSE of
Mitsuba's ``envmap`` on the lat-long 512 x 256 bake (the anchor; ``latlong_envmap``
has the very same texels). Our maps are baked from ``builtin:sunsky`` at the part-1
resolution with the default 4 x 4 samples per texel for the sky; the sub-texel sun is
integrated exactly by ``bake`` (a cone splatted into its texels), so every bake keeps
its power: the column ``power`` is the map's luminance integral over the anchor's.

Part 3 (``--part mis``), MIS compensation (``mis_compensation``, Karlik et al. 2019)
on the same scene: relMSE at ``MIS_SPP`` spp of every emitter without and with it, for
``--seeds`` seeds (common to both), against the emitter's converged reference without
it (the same expectation). Per emitter: the median relMSE without and with, and the
per-seed ratio with / without: median and range. Compensation "helps ours as much as
envmap" when the median ratio of each of ours is within the range of envmap's.

Part 4 (``--part blocks``), time on a many-mesh scene with a real panorama: the scene of
``bench/compare_cost.py`` (``--meshes`` diffuse boxes on a floor, Mitsuba's ``envmap`` on
the Radiance panorama ``scenes/diffuse_blocks/sky.hdr``, 512 x 256 with a sun 1 degree
across, scaled and turned), 128 x 128 px, 64 spp; Mitsuba's ``envmap`` on the panorama
against each of ours on its bake at equal texel count (``latlong_envmap``: the very
file), with the same scale and to_world; warm-up, then ``--runs`` rounds taking turns,
medians and their ratio to ``envmap``'s.

    python bench/emitters.py [--runs 5] [--seeds 8] [--ref-spp 4096] [--size 256]
                             [--part time|relmse|mis|blocks|all] [--meshes 400]

Goals: time ratio <= 1.0 (> 1.10 is a defect), relMSE ratio <= 1.1.
"""

from __future__ import annotations

import argparse
import gc
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from mi_envmap import _runtime  # noqa: E402  (before drjit: picks a libLLVM >= 16)

NAMES = ("latlong", "sphere", "paraboloid", "cube", "octahedral", "equiarea", "angular")
ANCHOR_ROWS = 256  # Mitsuba envmap 512 x 256
SIZE = 256
TIME_SPP = 64
QUALITY_SPP = (16, 64)
MIS_SPP = 16
#: per axis and texel, for the sky (bake integrates the sun's cone exactly)
BAKE_SAMPLES = 4
GOAL_TIME, DEFECT_TIME, GOAL_RELMSE = 1.0, 1.10, 1.1


def scene_dict(emitter: dict, spp: int, size: int = SIZE) -> dict:
    import mitsuba as mi
    T = mi.ScalarTransform4f
    return {
        "type": "scene",
        "integrator": {"type": "path", "max_depth": 4},
        "sensor": {
            "type": "perspective", "fov": 40,
            "to_world": T().look_at([0, 1.5, 5], [0, 0.6, 0], [0, 1, 0]),
            "film": {"type": "hdrfilm", "width": size, "height": size, "rfilter": {"type": "box"}},
            "sampler": {"type": "independent", "sample_count": spp},
        },
        "sphere": {"type": "sphere", "center": [0, 1, 0], "radius": 1,
                   "bsdf": {"type": "roughconductor", "material": "Au", "alpha": 0.2}},
        "floor": {"type": "rectangle", "to_world": T().scale(10).rotate([1, 0, 0], -90),
                  "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": 0.5}}},
        "env": emitter,
    }


def time_blocks(meshes: int, runs: int) -> int:
    """Part 4: median render times on the many-mesh scene, each emitter against envmap."""
    import drjit as dr
    import mitsuba as mi

    from compare_cost import write_scene
    from mi_envmap import io
    from mi_envmap.maps.envmap import bake, load_source
    from mi_envmap.param import get
    from mi_envmap.mitsuba.scene import load_file

    with tempfile.TemporaryDirectory(prefix="mi-envmap-bench-blocks-") as tmp:
        tmp = Path(tmp)
        text = write_scene(tmp, meshes).read_text(encoding="utf-8")
        start, end = text.index('<emitter type="envmap"'), text.index("</emitter>") + len("</emitter>")
        panorama = ROOT / "scenes" / "diffuse_blocks" / "sky.hdr"
        source = load_source(str(panorama))
        files = {"envmap": ("envmap", str(panorama)), "latlong": ("latlong_envmap", str(panorama))}
        for name in NAMES[1:]:
            files[name] = (f"{name}_envmap", str(tmp / f"{name}.exr"))
            io.write_map(files[name][1], name, bake(source, name,
                                                   get(name).resolution_for_texel_count(source.texel_count)).texels)
        del source
        gc.collect()
        scenes = {}
        for key, (plugin, path) in files.items():
            emitter = (f'<emitter type="{plugin}" id="sky"><string name="filename" value="{path}"/>'
                       '<float name="scale" value="$scale"/><transform name="to_world">'
                       '<rotate y="1" angle="$angle"/></transform></emitter>')
            scenes[key] = tmp / f"scene_{key}.xml"
            scenes[key].write_text(text[:start] + emitter + text[end:], encoding="utf-8")

        def render(key, seed):
            scene = load_file(str(scenes[key]), width=128, height=128, spp=TIME_SPP)
            dr.sync_thread()
            begin = time.perf_counter()
            dr.eval(mi.render(scene, seed=seed))
            dr.sync_thread()
            seconds = time.perf_counter() - begin
            del scene
            gc.collect()
            return seconds

        for key in files:
            render(key, 0)  # warm-up: kernel compilation
        times = {key: [] for key in files}
        for r in range(runs):
            for key in files:
                times[key].append(render(key, r + 1))
    base = statistics.median(times["envmap"])
    print(f"{meshes} boxes, 128x128, {TIME_SPP} spp, path max_depth 4, panorama {panorama.name} (512 x 256), "
          f"medians of {runs} after a warm-up, {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f}")
    print("| emitter | time (s) | ratio |")
    print("|---|---|---|")
    for key, values in times.items():
        name = "Mitsuba `envmap`" if key == "envmap" else f"`{key}_envmap`"
        print(f"| {name} | {statistics.median(values):.3f} | {statistics.median(values) / base:.2f} |")
    return 0


def bake_maps(tmp: str):
    """builtin:sunsky baked into every parameterization at the anchor's texel count, written
    under ``tmp``: (texel count, resolutions, files, the anchor's lat-long texels, luminance
    powers). In a function, so that the sunsky emitter is gone before anything is timed:
    every live emitter is compiled into a render's kernel."""
    import numpy as np

    from mi_envmap import io
    from mi_envmap.maps.envmap import bake, load_source
    from mi_envmap.param import get

    sky = load_source("builtin:sunsky")
    anchor = bake(sky, "latlong", ANCHOR_ROWS, samples=BAKE_SAMPLES)
    count = anchor.texel_count
    res = {name: (ANCHOR_ROWS if name == "latlong" else get(name).resolution_for_texel_count(count))
           for name in NAMES}
    files, power = {}, {}
    lum = np.array([0.212671, 0.715160, 0.072169])
    for name in NAMES:
        files[name] = os.path.join(tmp, f"{name}.exr")
        env = anchor if name == "latlong" else bake(sky, name, res[name], samples=BAKE_SAMPLES)
        io.write_map(files[name], name, env.texels)
        power[name] = float(env.power() @ lum)
    power["envmap"] = power["latlong"]
    return count, res, files, np.array(anchor.texels[0]), power


def relmse(image, ref) -> float:
    """mean((x - ref)^2 / (ref^2 + 1e-2)) over the pixels and channels."""
    import numpy as np
    return float(np.mean((image - ref) ** 2 / (ref ** 2 + 1e-2)))


def label(key: str) -> str:
    return "Mitsuba `envmap`" if key == "envmap" else f"`{key}_envmap`"


class SunskyBench:
    """Parts 1-3 on the gold sphere under builtin:sunsky: the emitters, one render at a
    time (kernel cache misses counted), the converged references, and the table rows."""

    def __init__(self, args):
        import drjit as dr

        from mi_envmap.param import get
        from mi_envmap.mitsuba.registry import register

        register()
        self.args = args
        self.texels, self.res, self.files, self.bitmap, self.power = bake_maps(tempfile.mkdtemp(prefix="mi-envmap-bench-"))
        gc.collect()
        self.misses: dict[str, int] = {}
        self.refs: dict = {}
        dr.set_flag(dr.JitFlag.KernelHistory, True)
        self.keys = ["envmap", *NAMES]
        self.rows = {k: {} for k in self.keys}
        for k in self.keys:
            self.rows[k]["texels"] = self.texels if k in ("envmap", "latlong") else get(k).texel_count(self.res[k])
            self.rows[k]["res"] = (f"{2 * ANCHOR_ROWS}x{ANCHOR_ROWS}" if k == "envmap"
                                   else "x".join(map(str, get(k).shape(self.res[k]))))

    def emitter(self, key, compensation=False) -> dict:
        import mitsuba as mi
        if key == "envmap":
            return {"type": "envmap", "bitmap": mi.Bitmap(self.bitmap), "mis_compensation": compensation}
        return {"type": f"{key}_envmap", "filename": self.files[key], "mis_compensation": compensation}

    def render(self, key, spp, seed, compensation=False):
        """One render of the scene under emitter ``key``: (RGB float64 image, seconds)."""
        import drjit as dr
        import mitsuba as mi
        import numpy as np

        from mi_envmap.mitsuba.scene import load_dict
        scene = load_dict(scene_dict(self.emitter(key, compensation), spp, self.args.size))
        dr.sync_thread()
        dr.kernel_history()  # clears it
        start = time.perf_counter()
        image = mi.render(scene, spp=spp, seed=seed)
        dr.eval(image)
        dr.sync_thread()
        seconds = time.perf_counter() - start
        self.misses[key] = self.misses.get(key, 0) + sum(
            1 for k in dr.kernel_history() if k["type"] == dr.KernelType.JIT and not k.get("cache_hit"))
        out = np.array(image, dtype=np.float64)[..., :3]
        del scene, image
        gc.collect()
        return out, seconds

    def reference(self, key):
        if key not in self.refs:
            self.refs[key] = self.render(key, self.args.ref_spp, 10_000)[0]
        return self.refs[key]

    def time_part(self) -> None:
        """Part 1: warm-up, then ``--runs`` rounds taking turns; medians and ratios."""
        times = {k: [] for k in self.keys}
        for k in self.keys:
            self.render(k, TIME_SPP, 0)  # warm-up: kernel compilation
        self.misses.clear()
        for r in range(max(1, self.args.runs)):
            for k in self.keys:
                times[k].append(self.render(k, TIME_SPP, r + 1)[1])
        base = statistics.median(times["envmap"])
        for k in self.keys:
            self.rows[k]["time"] = statistics.median(times[k])
            self.rows[k]["time_ratio"] = self.rows[k]["time"] / base
        # a timed render that compiled a kernel (a cache miss) was not timing the kernel
        compiled = {k: n for k, n in self.misses.items() if n}
        print("kernel cache misses in timed renders: "
              + (", ".join(f"{k} {n}" for k, n in compiled.items()) if compiled else "none"))

    def relmse_part(self) -> None:
        """Part 2: relMSE at each of QUALITY_SPP, mean over ``--seeds``, and its ratio to envmap's."""
        import numpy as np
        for spp in QUALITY_SPP:
            for k in self.keys:
                errs = [relmse(self.render(k, spp, 100 + s)[0], self.reference(k))
                        for s in range(max(1, self.args.seeds))]
                self.rows[k][f"relmse{spp}"] = float(np.mean(errs))
            for k in self.keys:
                self.rows[k][f"relmse{spp}_ratio"] = self.rows[k][f"relmse{spp}"] / self.rows["envmap"][f"relmse{spp}"]

    def mis_part(self) -> None:
        """Part 3: relMSE without and with MIS compensation, per seed, and their ratio."""
        import numpy as np
        print(f"MIS compensation: relMSE at {MIS_SPP} spp, {max(1, self.args.seeds)} seeds, reference "
              f"{self.args.ref_spp} spp without it")
        print("| emitter | relMSE without (median) | relMSE with (median) | ratio with/without: median | range |")
        print("|---|---|---|---|---|")
        for k in self.keys:
            pairs = [[relmse(self.render(k, MIS_SPP, 200 + s, c)[0], self.reference(k)) for c in (False, True)]
                     for s in range(max(1, self.args.seeds))]
            off, on = np.array(pairs).T
            ratio = on / off
            print(f"| {label(k)} | {np.median(off):.4g} | {np.median(on):.4g} | {np.median(ratio):.3f} | "
                  f"{ratio.min():.3f} .. {ratio.max():.3f} |")

    def print_table(self) -> None:
        """The table of parts 1 and 2 (the columns measured), then the goals missed."""
        rows = self.rows
        header, rule = "| emitter | texels (shape) | power |", "|---|---|---|"
        if "time" in rows["envmap"]:
            header += f" time {TIME_SPP} spp (s) | ratio |"
            rule += "---|---|"
        for spp in QUALITY_SPP:
            if f"relmse{spp}" in rows["envmap"]:
                header += f" relMSE {spp} spp | ratio |"
                rule += "---|---|"
        print(header)
        print(rule)
        for k in self.keys:
            line = f"| {label(k)} | {rows[k]['texels']} ({rows[k]['res']}) | {self.power[k] / self.power['envmap']:.3f} |"
            if "time" in rows[k]:
                line += f" {rows[k]['time']:.3f} | {rows[k]['time_ratio']:.2f} |"
            for spp in QUALITY_SPP:
                if f"relmse{spp}" in rows[k]:
                    line += f" {rows[k][f'relmse{spp}']:.4g} | {rows[k][f'relmse{spp}_ratio']:.2f} |"
            print(line)
        print(f"goals: time ratio <= {GOAL_TIME} (> {DEFECT_TIME} a defect), relMSE ratio <= {GOAL_RELMSE}")
        missed = self.missed_goals()
        print("all goals met" if not missed else "missed: " + "; ".join(missed))

    def missed_goals(self) -> list[str]:
        bad = []
        for k in NAMES:
            row = self.rows[k]
            if row.get("time_ratio", 0.0) > DEFECT_TIME:
                bad.append(f"{k}_envmap time ratio {row['time_ratio']:.2f} > {DEFECT_TIME}")
            for spp in QUALITY_SPP:
                if row.get(f"relmse{spp}_ratio", 0.0) > GOAL_RELMSE:
                    bad.append(f"{k}_envmap relMSE ratio at {spp} spp {row[f'relmse{spp}_ratio']:.2f} > {GOAL_RELMSE}")
        return bad


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=5, help="timed rounds (default 5)")
    parser.add_argument("--seeds", type=int, default=8, help="renders averaged per relMSE (default 8)")
    parser.add_argument("--ref-spp", type=int, default=4096, help="spp of the references (default 4096)")
    parser.add_argument("--size", type=int, default=SIZE, help=f"image edge in pixels (default {SIZE})")
    parser.add_argument("--part", choices=("time", "relmse", "mis", "blocks", "all"), default="all")
    parser.add_argument("--meshes", type=int, default=400, help="boxes of --part blocks (default 400)")
    parser.add_argument("--variant", default=None, help="Mitsuba variant (default llvm_ad_rgb)")
    args = parser.parse_args(argv)
    variant = _runtime.set_variant(args.variant)
    if args.part == "blocks":
        return time_blocks(args.meshes, max(1, args.runs))
    bench = SunskyBench(args)
    print(f"variant {variant}; scene {args.size}x{args.size}, path max_depth 4, rough gold sphere over a "
          f"diffuse floor; builtin:sunsky; anchor Mitsuba envmap {2 * ANCHOR_ROWS}x{ANCHOR_ROWS} "
          f"({bench.texels} texels)")
    if args.part in ("time", "all"):
        bench.time_part()
    if args.part in ("relmse", "all"):
        bench.relmse_part()
    if args.part in ("mis", "all"):
        bench.mis_part()
    if args.part != "mis":
        bench.print_table()
    return 0


if __name__ == "__main__":
    sys.exit(main())
