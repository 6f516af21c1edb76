"""``mi-envmap fit SCENE.xml --out DIR``: the environment recovered from renders, per
parameterization and texel budget, with intervals over independent fits."""

from __future__ import annotations

from .common import add_cached_folder, add_workers, param_names, positive_float, positive_int, progress_bar


def add_parser(sub) -> None:
    from ..inverse.fit import INTEGRATORS, Settings

    names = param_names()
    d = Settings(scene="", out="")
    p = sub.add_parser("fit", help="recover the environment from renders: every parameterization at each budget",
                       description="Render the scene under the true environment (--source) from --views cameras "
                       "(its own and views on a sphere around it; --holdout of them held out), then fit each "
                       "parameterization's texels at the texel count of a cube map of --res per face edge, from a "
                       "constant map, for each --res, with Adam through the integrator, --seeds times; write report.json/csv, "
                       "loss_curves.png and maps.png with every figure's 95 % interval over the fits.")
    p.add_argument("scene", metavar="SCENE.xml")
    add_cached_folder(p, "fit")
    p.add_argument("--params", nargs="+", choices=names, default=list(d.params), metavar="P",
                   help=f"parameterizations (default all: {', '.join(names)})")
    p.add_argument("--source", metavar="SRC", help="the true environment (default: the scene's): a map file, "
                   "builtin:test or builtin:sunsky[?...]")
    p.add_argument("--res", type=positive_int, nargs="+", default=list(d.res), metavar="N",
                   help="texel budgets: each that of a cube map of N x N per face (default "
                   f"{' '.join(map(str, d.res))})")
    for flag, default, text in (("--views", d.views, "cameras: the scene's own, the others on a sphere"),
                                ("--holdout", d.holdout, "views held out of the fits, for validation"),
                                ("--steps", d.steps, "Adam steps of every fit"),
                                ("--spp", d.spp, "samples per pixel of every fit step"),
                                ("--ref-spp", d.ref_spp, "samples per pixel of the references"),
                                ("--eval-spp", d.eval_spp, "samples per pixel of the fitted maps' renders"),
                                ("--seeds", d.seeds, "independent fits per parameterization, >= 2"),
                                ("--max-depth", d.max_depth, "the integrator's max_depth"),
                                ("--width", d.width, "image width"), ("--height", d.height, "image height")):
        p.add_argument(flag, type=positive_int, default=default, metavar="N", help=f"{text} (default {default})")
    p.add_argument("--seed", type=int, default=d.seed, metavar="S", help="which block of Mitsuba seeds "
                   f"(default {d.seed})")
    p.add_argument("--lr", type=positive_float, default=d.lr, help="learning rate at step 0, relative to the "
                   f"start's radiance; cosine decay to 5 %% of it (default {d.lr})")
    p.add_argument("--target-error", type=positive_float, default=d.target_error, metavar="E",
                   help="the relative direction error of 'steps to reach E' and of the texels-needed table "
                   f"(default {d.target_error})")
    p.add_argument("--target-loss", type=positive_float, default=d.target_loss, metavar="F",
                   help=f"'steps to reach' a training loss below F x the first step's (default {d.target_loss})")
    p.add_argument("--precondition", action="store_true", help="also fit every parameterization with each "
                   "texel's step scaled by its solid angle (both reported)")
    p.add_argument("--integrator", choices=INTEGRATORS, default=d.integrator, help=f"default {d.integrator}")
    add_workers(p, d.jobs, "fits")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..inverse import fit, fit_cells

    settings = fit.Settings(scene=args.scene, out=args.out, params=tuple(args.params), res=tuple(args.res), views=args.views,
                            holdout=args.holdout, steps=args.steps, spp=args.spp, ref_spp=args.ref_spp,
                            eval_spp=args.eval_spp, seeds=args.seeds, seed=args.seed, lr=args.lr,
                            target_error=args.target_error, target_loss=args.target_loss,
                            precondition=args.precondition, integrator=args.integrator, max_depth=args.max_depth,
                            width=args.width, height=args.height, source=args.source, force=args.force,
                            variant=args.variant, jobs=args.jobs, scheduler=args.scheduler)
    with progress_bar() as bar:
        task = bar.add_task("fits", total=len(settings.res) * len(settings.params)
                            * (1 + settings.precondition) * settings.seeds)
        results = fit_cells.run(settings, progress=lambda label: bar.update(task, advance=1, description=label))
    for c in results["cells"]:
        print(c["name"], " ".join(f"{name} {e['value']:.3g} [{e['low']:.3g}, {e['high']:.3g}]"
                                  for name, e in c["figures"].items()))
    for budget, by_figure in results["rankings"].items():
        for name in ("image_mse_heldout", "direction_error_truth"):
            if name in by_figure:
                print(f"--res {budget}, {name}: {by_figure[name]['text']}")
    print(f"report: {results['paths']['json']}")
    return 0
