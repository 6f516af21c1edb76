"""``mi-envmap compare SCENE.xml --out DIR``: ground truth against every
parameterization and mode; metrics, heatmaps, report."""

from __future__ import annotations

from .common import add_output_folder, param_names, positive_int, progress_bar

#: Width of the table printed after a comparison (its headline figures fit it; the
#: others go to report.html and report.csv).
TABLE_WIDTH = 100


def add_parser(sub) -> None:
    from ..compare import MIN_SEEDS, MODES, Settings
    from ..kernels import FILTERS

    names = param_names()
    defaults = Settings(scene="", out="")
    p = sub.add_parser("compare", help="ground truth against every parameterization: metrics, "
                       "heatmaps, report", description="Render the ground truth (stock path, real "
                       "conductors, the exact environment) and every configuration (--params x "
                       "--modes at the texel count of a cube map of --res texels along a face edge) "
                       "with common random numbers, for --seeds independent seed pairs; write "
                       "EXR/PNG renders, error, FLIP, aliasing and seam heatmaps, report.json/csv/html "
                       "with every figure's 95 % interval and the rankings with their ties.")
    p.add_argument("scene", metavar="SCENE.xml")
    add_output_folder(p, "output folder")
    p.add_argument("--params", nargs="+", choices=names, default=list(defaults.params), metavar="P",
                   help=f"parameterizations (default all: {', '.join(names)})")
    p.add_argument("--modes", nargs="+", choices=MODES, default=list(defaults.modes), metavar="M",
                   help=f"{', '.join(MODES)} (default: {' '.join(defaults.modes)})")
    p.add_argument("--res", type=positive_int, default=defaults.res, metavar="N",
                   help="texel budget: that of a cube map of N x N per face, disc corners counted "
                        f"(default {defaults.res})")
    p.add_argument("--filter", choices=FILTERS, default=defaults.filter)
    p.add_argument("--spp", type=positive_int, default=defaults.spp, metavar="S",
                   help=f"samples per pixel of every render (default {defaults.spp})")
    p.add_argument("--seed", type=int, default=defaults.seed, metavar="S",
                   help="which seeds: each value owns its own block of Mitsuba seeds, so two values "
                        f"never share one (default {defaults.seed})")
    p.add_argument("--seeds", type=positive_int, default=defaults.seeds, metavar="K",
                   help="independent seed pairs (truth and configuration with the same seed) the "
                        f"errors and their intervals are estimated from, >= {MIN_SEEDS} "
                        f"(default {defaults.seeds})")
    p.add_argument("--source", metavar="SRC", help="the environment (default: the scene's): a map "
                   "file, builtin:test or builtin:sunsky[?...]")
    p.add_argument("--width", type=positive_int, metavar="W", help="image width (default: the scene's)")
    p.add_argument("--height", type=positive_int, metavar="H", help="image height (default: the scene's)")
    p.add_argument("--frames", type=positive_int, default=defaults.frames, metavar="F",
                   help=f"frames of the rotating environment for the flicker measure (default {defaults.frames})")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..compare import Settings

    settings = Settings(scene=args.scene, out=args.out, params=tuple(args.params), modes=tuple(args.modes),
                        res=args.res, filter=args.filter, spp=args.spp, seed=args.seed, seeds=args.seeds,
                        source=args.source,
                        width=args.width, height=args.height, frames=args.frames, force=args.force,
                        variant=args.variant)
    outcome = run_compare(settings)
    print(f"report: {outcome.paths['report']}")
    return 0


def run_compare(settings):
    """:func:`mi_envmap.compare.run` with a progress bar on stderr, then its table of the
    headline figures and the rankings, :data:`TABLE_WIDTH` columns wide."""
    from rich.console import Console

    from .. import compare
    from ..report import print_table

    with progress_bar() as bar:
        task = bar.add_task("rendering", total=None)

        def step(done, total, label):
            bar.update(task, completed=done, total=total, description=label)

        outcome = compare.run(settings, progress=step)
    console = Console(width=TABLE_WIDTH)
    print_table(outcome.results, console=console)
    baked = [c for c in outcome.results["configurations"] if "bake_error_rel" in c.get("metrics", {})]
    if baked:
        console.print("bake error (map vs a converged bake of its grid) / direction-space error, relative RMS: "
                      + ", ".join(f"{c['name']} {c['metrics']['bake_error_rel']:.2g} / "
                                  f"{c['direction']['total']['relative']:.2g}" for c in baked), highlight=False)
    return outcome
