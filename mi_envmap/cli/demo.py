"""``mi-envmap demo``: the main job on the built-in scene, a small sweep
(:func:`mi_envmap.sweep.demo_settings`): compare's reports at its largest budget, and
each parameterization's error against stored texels."""

from __future__ import annotations

import json
import time
from pathlib import Path


def add_parser(sub) -> None:
    from .common import add_cached_folder

    p = sub.add_parser("demo", help="the main job on a built-in scene: compare every "
                       "parameterization under builtin:test at two texel budgets",
                       description="A sweep of scenes/mirror_sphere.xml lit by builtin:test (a sky "
                                   "with a small sun): every parameterization in the emitter mode at the "
                                   "texel budgets of cube maps of 8 and 32 texels per face edge. Prints "
                                   "compare's table at 32, the slopes and the texels needed, and the "
                                   "reports.")
    add_cached_folder(p, "sweep", required=False, default="out/demo")
    p.set_defaults(func=run)


def run(args) -> int:
    from rich.console import Console

    from ..report import print_table
    from ..sweep import demo_settings
    from ..sweep.pages import print_summary
    from .compare import TABLE_WIDTH
    from .sweep import run_sweep

    start = time.perf_counter()
    settings = demo_settings(args.out, args.force, args.variant)
    outcome = run_sweep(settings)
    folder = Path(outcome.report["run"]["out"])
    largest = max(settings.res)
    compares = [c for c in outcome.report["cells"] if c["res"] == largest]
    for cell in compares:
        results = json.loads((folder / "cells" / cell["key"] / "report.json").read_text(encoding="utf-8"))
        print(f"compare {cell['environment']} at the texel budget of a cube map of {largest}² per face:")
        print_table(results, console=Console(width=TABLE_WIDTH))
    print_summary(outcome.report, console=Console(width=100))
    for cell in compares:
        print(f"compare report ({cell['environment']}): {folder / cell['report']}")
    print(f"sweep report: {outcome.paths['html']}")
    print(f"demo done in {time.perf_counter() - start:.1f} s")
    return 0
