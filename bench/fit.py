"""Demo-sized ``mi-envmap fit``: every parameterization at two texel budgets, K = 4 fits each,
on ``scenes/fit_spheres.xml`` (mirror, rough metal and diffuse spheres on a floor) under
``builtin:test``, in under 10 minutes on 2 cores.

Prints, per budget and cell: the stored texels, the held-out image error and the
direction-space error against the truth outside the sun's cone (``direction_error_truth_rest``:
builtin:test's sun of a few texels is no coarse grid's to hold; mean over the K fits, 95 % interval), each
cell's rank group in that budget's ranking of the figure (a shared number: tied), the
direction error's ratio to the best map the cell's grid can hold (the anchor, measured in
the same run: 1 would be a perfect fit), seconds per step and its ratio to the cube map's
(the anchor of time, same run); then the texels-needed table, the run's wall time and
the load average before and after.

    python bench/fit.py [--out DIR] [--res 4 8] [--seeds 4] [--steps 12] [--views 4]
                        [--width 24] [--height 18] [--spp 2] [--ref-spp 64] [--eval-spp 8] [--target-error 0.6]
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

from mi_envmap import _runtime  # noqa: E402  (before drjit: picks a libLLVM >= 16)


def _interval(e: dict) -> str:
    return f"{e['value']:.3g} [{e['low']:.3g}, {e['high']:.3g}]"


def _labels(ranking: dict) -> dict:
    labels, number = {}, 0
    for g in ranking["groups"]:
        number += 0 if g["indistinguishable"] else 1
        labels.update({m: "~truth" if g["indistinguishable"] else str(number) for m in g["members"]})
    return labels


def print_table(results: dict, anchor: str) -> None:
    """The per-cell table (module docstring) of one run's results."""
    print(f"{'cell':<16} {'texels':>6}  {'image_mse_heldout':<28} {'rk':>2}  {'direction_error_truth_rest':<26} "
          f"{'rk':>2} {'/best':>6}  {'s/step':>6} {'/' + anchor:>6}")
    for budget, rankings in results["rankings"].items():
        cells = [c for c in results["cells"] if str(c["budget"]) == budget]
        held, error = (_labels(rankings[f]) for f in ("image_mse_heldout", "direction_error_truth_rest"))
        anchor_step = next(c for c in cells if c["param"] == anchor)["figures"]["seconds_per_step"]["value"]
        for c in cells:
            f = c["figures"]
            print(f"{c['name']:<16} {c['texels']:>6}  {_interval(f['image_mse_heldout']):<28} "
                  f"{held.get(c['name'], ''):>2}  {_interval(f['direction_error_truth_rest']):<26} "
                  f"{error.get(c['name'], ''):>2} {f['direction_error_truth_rest']['value'] / c['grid']['best']['rest']:6.2f}"
                  f"  {f['seconds_per_step']['value']:6.3f} {f['seconds_per_step']['value'] / anchor_step:6.2f}")
        for name in ("image_mse_heldout", "direction_error_truth_rest"):
            print(f"  --res {budget} ranking of {name}: {rankings[name]['text']}")


def print_texels_needed(table: dict) -> None:
    print(f"texels needed to recover the environment to direction error E = {table['target']:g} "
          f"(budgets --res {' '.join(map(str, table['budgets']))}; '-': none of them):")

    def cell(hit):
        return f"{hit['texels']}" if hit else "-"

    print(f"  {'param':<14} {'fits (interval)':>16} {'fits (mean)':>12} {'best map':>9}")
    for r in table["rows"]:
        print(f"  {r['param']:<14} {cell(r['fit']):>16} {cell(r['fit_mean']):>12} {cell(r['grid']):>9}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", help="output folder (default: a temporary one)")
    parser.add_argument("--res", type=int, nargs="+", default=[4, 8], help="budgets (default 4 8)")
    for flag, default in (("--seeds", 4), ("--steps", 12), ("--views", 4), ("--width", 24), ("--height", 18),
                          ("--spp", 2), ("--ref-spp", 64), ("--eval-spp", 8)):
        parser.add_argument(flag, type=int, default=default, help=f"default {default}")
    parser.add_argument("--target-error", type=float, default=0.6,
                        help="E of steps-to-reach and of the texels-needed table (default 0.6: demo fits reach "
                        "0.55-0.65, chosen after a first run so that the table is not empty)")
    parser.add_argument("--jobs", type=int, default=1, help="fits at a time in local worker processes (default 1)")
    args = parser.parse_args()
    _runtime.set_variant()
    from mi_envmap import param as params
    from mi_envmap.inverse import fit, fit_cells
    from mi_envmap.param.cube import CubeMap

    out = args.out or os.path.join(tempfile.mkdtemp(prefix="bench-fit-"), "out")
    settings = fit.Settings(scene=str(ROOT / "scenes" / "fit_spheres.xml"), out=out,
                            params=tuple(params.PARAMETERIZATIONS), res=tuple(args.res), views=args.views,
                            steps=args.steps, spp=args.spp, ref_spp=args.ref_spp, eval_spp=args.eval_spp,
                            seeds=args.seeds, width=args.width, height=args.height, source="builtin:test",
                            target_error=args.target_error, jobs=args.jobs)
    load = os.getloadavg()[0]
    began = time.perf_counter()
    results = fit_cells.run(settings, progress=lambda label: print(f"  {time.perf_counter() - began:6.0f} s  {label}",
                                                             file=sys.stderr, flush=True))
    seconds = time.perf_counter() - began
    print(f"fit of {settings.scene} under builtin:test: {len(settings.params)} parameterizations x budgets "
          f"--res {' '.join(map(str, args.res))} x K = {args.seeds} fits, {args.steps} steps, {args.views} views "
          f"({args.views - settings.holdout} training), {args.width} x {args.height} px, spp {args.spp}")
    print_table(results, CubeMap.name)
    print_texels_needed(results["texels_needed"])
    print(f"wall time {seconds:.0f} s; load average {load:.1f} before, {os.getloadavg()[0]:.1f} after "
          f"({os.cpu_count()} cores); report: {results['paths']['html']}")


if __name__ == "__main__":
    main()
