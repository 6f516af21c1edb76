"""``mi-envmap analyze``: texel solid angle, anisotropy and usage of each
parameterization, as a table, one JSON object, and heatmaps in an output folder."""

from __future__ import annotations

import json
import math
import sys
from contextlib import nullcontext
from pathlib import Path

from .common import add_output_folder, param_names, positive_int, status

#: Rows of the lat-long views of per-texel quantities.
VIEW_ROWS = 256
#: The ``analyze --json`` keys of each parameterization.
JSON_KEYS = ("solid_angle_max_over_min", "solid_angle_max_over_mean", "anisotropy_max",
             "texel_usage", "texel_count", "resolution")


def add_parser(sub) -> None:
    names = param_names()
    p = sub.add_parser("analyze", help="texel solid angle, anisotropy and usage of each parameterization",
                       description="Per parameterization at face edge N: texel solid angle max/min "
                                   "and max/mean and the anisotropy max over the texels wholly "
                                   "inside the valid region, and the fraction of texel area used.")
    p.add_argument("--res", type=positive_int, default=512, metavar="N", help="face edge N (default 512)")
    p.add_argument("--params", nargs="+", choices=names, metavar="P",
                   help=f"parameterizations to analyse (default all: {', '.join(names)})")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object (name -> figures) and nothing else; null = unbounded")
    add_output_folder(p, "also write heatmaps (PNG + EXR) of texel solid angle and anisotropy, on "
                         "the map and on a lat-long view of the sphere, into this folder", required=False)
    p.set_defaults(func=run)


def run(args) -> int:
    from ..io import OutputFolder
    from ..report import print_stats_table

    names = args.params or param_names()
    folder = OutputFolder(args.out, args.force) if args.out else None  # checked before any work
    with folder or nullcontext():
        stats, written = run_analysis(names, args.res, folder.path if folder else None)
    if args.json:
        sys.stdout.write(json.dumps(stats_json(stats), indent=2) + "\n")
    else:
        print_stats_table(stats)
        if folder is not None:
            print(f"heatmaps: {len(written)} files under {args.out}")
    return 0


def _json_value(x):
    """JSON has no infinity: an unbounded figure is null."""
    return None if isinstance(x, float) and not math.isfinite(x) else x


def stats_json(stats: dict) -> dict:
    """``{name: TexelStats}`` -> the ``analyze --json`` object."""
    return {name: {k: _json_value(s.as_dict()[k]) for k in JSON_KEYS} for name, s in stats.items()}


def write_analysis_heatmaps(out_dir: Path, p, resolution: int, anisotropy) -> list[Path]:
    """Heatmaps of texel solid angle and anisotropy of ``p`` at N, on the map and on
    a lat-long view of the sphere (PNG + EXR each); returns the files written."""
    import numpy as np

    from ..analysis import latlong_view
    from ..heatmap import save_heatmap, save_texel_heatmap

    omega = p.texel_solid_angles(resolution)
    shown = p.texel_valid(resolution)
    # the colour range of the statistics: texels wholly inside the valid region (the
    # slivers on a disc's rim, down to 1e-15 sr, fall below it)
    whole = omega[p.texel_wholly_valid(resolution)]
    omega_range = dict(vmin=float(whole.min()), vmax=float(whole.max()))
    where = f"{p.name}, N = {resolution}"
    written = []
    written += save_texel_heatmap(out_dir / f"{p.name}_solid_angle.png", p, omega,
                                  f"Texel solid angle, {where}", "sr per texel", mask=shown, log=True,
                                  **omega_range)
    written += save_heatmap(out_dir / f"{p.name}_solid_angle_sphere.png",
                            latlong_view(p, np.where(shown, omega, np.nan), VIEW_ROWS),
                            f"Texel solid angle seen from the sphere (lat-long), {where}",
                            "sr per texel", log=True, **omega_range)
    written += save_texel_heatmap(out_dir / f"{p.name}_anisotropy.png", p, anisotropy,
                                  f"Texel anisotropy, {where}", "σ_max / σ_min",
                                  mask=~np.isnan(anisotropy), log=True)
    written += save_heatmap(out_dir / f"{p.name}_anisotropy_sphere.png",
                            latlong_view(p, anisotropy, VIEW_ROWS),
                            f"Texel anisotropy seen from the sphere (lat-long), {where}",
                            "σ_max / σ_min", log=True)
    return written


def run_analysis(names, resolution: int, out_dir: Path | None = None) -> tuple[dict, list[Path]]:
    """Analyse each parameterization at ``resolution``, writing heatmaps under ``out_dir``
    if given."""
    from ..analysis import analyze, texel_anisotropy
    from ..limits import check_grid

    todo = [(check_grid(name, resolution, work="analysis"), resolution) for name in names]  # before any work
    stats, written = {}, []
    for p, n in todo:
        name = p.name
        with status(f"analysing {name} at N = {n}"):
            anisotropy = texel_anisotropy(p, n)
            stats[name] = analyze(p, n, anisotropy=anisotropy)
            if out_dir is not None:
                written += write_analysis_heatmaps(out_dir, p, n, anisotropy)
    return stats, written
