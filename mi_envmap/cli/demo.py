"""``mi-envmap demo``: the main job on the built-in scene, :func:`mi_envmap.compare.run`
under ``builtin:sunsky`` and ``builtin:test`` (:func:`mi_envmap.compare.demo_settings`)."""

from __future__ import annotations

import time
from pathlib import Path

from .common import add_output_folder
from .compare import run_compare


def add_parser(sub) -> None:
    p = sub.add_parser("demo", help="the main job on a built-in scene: compare all six "
                       "parameterizations under builtin:sunsky and builtin:test",
                       description="mi-envmap compare on scenes/mirror_sphere.xml lit by "
                                   "builtin:sunsky and by builtin:test, all six parameterizations "
                                   "in the emitter and reflectmap modes at equal texel count, into "
                                   "DIR/sunsky and DIR/test; prints the tables and the reports.")
    add_output_folder(p, "output folder (default out/demo)", required=False, default="out/demo")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..compare import demo_settings

    start = time.perf_counter()
    reports = []
    for settings in demo_settings(args.out, args.force, args.variant):  # both folders checked first
        print(f"compare {Path(settings.scene).name} under {settings.source}:")
        reports.append(run_compare(settings).paths["report"])
    for r in reports:
        print(f"report: {r}")
    print(f"demo done in {time.perf_counter() - start:.1f} s")
    return 0
