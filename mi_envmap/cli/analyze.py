"""``mi-envmap analyze``: texel solid angle, anisotropy and usage of each
parameterization, as a table, one JSON object, and heatmaps in an output folder."""

from __future__ import annotations

import json
import sys
from contextlib import nullcontext

from .common import add_output_folder, param_names, positive_int, status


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
    from ..measure.analysis import run_analysis, stats_json
    from ..io import OutputFolder
    from ..report import print_stats_table

    names = args.params or param_names()
    folder = OutputFolder(args.out, args.force) if args.out else None  # checked before any work
    with folder or nullcontext():
        stats, written = run_analysis(names, args.res, folder.path if folder else None, progress=status)
    if args.json:
        sys.stdout.write(json.dumps(stats_json(stats), indent=2) + "\n")
    else:
        print_stats_table(stats)
        if folder is not None:
            print(f"heatmaps: {len(written)} files under {args.out}")
    return 0
