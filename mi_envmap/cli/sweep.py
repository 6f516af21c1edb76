"""``mi-envmap sweep SCENE... --out DIR --res N...``: compare at several texel budgets;
error against stored texels per parameterization, slopes, texels needed, report."""

from __future__ import annotations

import sys

from .common import add_cached_folder, add_workers, param_names, positive_int


def add_parser(sub) -> None:
    from ..compare import MODES, Settings
    from ..kernels import FILTERS
    from ..sweep import SweepSettings

    names = param_names()
    compare_defaults, defaults = Settings(scene="", out=""), SweepSettings(scenes=(), out="")
    p = sub.add_parser("sweep", help="compare at several texel budgets: error against stored texels, "
                       "slopes, texels needed", description="One comparison (mi-envmap compare) per cell: "
                       "each scene under each source at each --res and --filters value, every --params "
                       "and --modes configuration in it. Cells are cached in DIR/cells (a rerun into DIR "
                       "resumes and recomputes nothing; --force starts over) and run in parallel with "
                       "--jobs or on a Dask cluster with --scheduler. Writes log-log plots of each error "
                       "against the stored texel count, the fitted slopes, the texels needed to reach "
                       "an error, report.json/csv/html.")
    p.add_argument("scenes", nargs="+", metavar="SCENE.xml")
    add_cached_folder(p, "sweep")
    p.add_argument("--res", nargs="+", type=positive_int, default=list(defaults.res), metavar="N",
                   help="texel budgets: those of cube maps of N x N per face, at least two "
                        f"(default {' '.join(map(str, defaults.res))})")
    p.add_argument("--params", nargs="+", choices=names, default=list(compare_defaults.params), metavar="P",
                   help=f"parameterizations (default all: {', '.join(names)})")
    p.add_argument("--modes", nargs="+", choices=MODES, default=list(compare_defaults.modes), metavar="M",
                   help=f"{', '.join(MODES)} (default: {' '.join(compare_defaults.modes)})")
    p.add_argument("--filters", nargs="+", choices=FILTERS, default=list(defaults.filters), metavar="F",
                   help=f"{', '.join(FILTERS)} (default: {' '.join(defaults.filters)})")
    p.add_argument("--sources", nargs="+", metavar="SRC", help="environments, each scene under each "
                   "(default: each scene's own): map files, builtin:test, builtin:sunsky[?...]")
    p.add_argument("--seeds", type=positive_int, metavar="K", help="seed pairs per configuration "
                   "(default: compare's)")
    p.add_argument("--seed", type=int, default=defaults.seed, metavar="K",
                   help=f"first seed, the same in every cell (default {defaults.seed})")
    p.add_argument("--spp", type=positive_int, default=compare_defaults.spp, metavar="S",
                   help=f"samples per pixel of every render (default {compare_defaults.spp})")
    p.add_argument("--width", type=positive_int, metavar="W", help="image width (default: the scene's)")
    p.add_argument("--height", type=positive_int, metavar="H", help="image height (default: the scene's)")
    p.add_argument("--frames", type=positive_int, default=compare_defaults.frames, metavar="K",
                   help=f"frames of the rotating environment for the flicker measure "
                        f"(default {compare_defaults.frames})")
    add_workers(p, defaults.jobs, "cells")
    p.set_defaults(func=run)


def settings_from(args):
    """The SweepSettings of parsed arguments."""
    from ..sweep import SweepSettings

    return SweepSettings(scenes=tuple(args.scenes), out=args.out, res=tuple(args.res),
                         params=tuple(args.params), modes=tuple(args.modes), filters=tuple(args.filters),
                         sources=tuple(args.sources) if args.sources else None, seeds=args.seeds,
                         seed=args.seed, spp=args.spp, width=args.width, height=args.height,
                         frames=args.frames, jobs=args.jobs, scheduler=args.scheduler, force=args.force,
                         variant=args.variant)


def run_sweep(settings):
    """:func:`mi_envmap.sweep.run` with a line per cell on stderr, and one saying how
    many cells were computed."""
    from .. import sweep

    def step(done, total, cell, seconds):
        how = "from the cache" if seconds is None else f"computed in {seconds:.1f} s"
        print(f"[{done}/{total}] {cell.environment.name}, res {cell.res}, {cell.filter}: {how}",
              file=sys.stderr, flush=True)

    outcome = sweep.run(settings, progress=step)
    print(f"{len(outcome.computed)} cell(s) computed, {len(outcome.cached)} from the cache")
    return outcome


def run(args) -> int:
    from rich.console import Console

    from ..sweep.pages import print_summary

    outcome = run_sweep(settings_from(args))
    print_summary(outcome.report, console=Console(width=100))
    print(f"report: {outcome.paths['html']}")
    return 0
