"""``mi-envmap sweep``: error against stored texel count, the curve a user needs to
choose a parameterization and a memory budget.

Every cell of a sweep is one :func:`mi_envmap.compare.run` (one scene under one source,
at one texel budget and one filter, every parameterization and mode), so the sweep
reports exactly what compare reports; its curves join the cells' figures across budgets.

* :mod:`.cells`: the cells, their content-hash keys, computing one (:func:`run_cell`);
* :mod:`.folder`: the output folder, which is also the cache (resume, ``--force``);
* :mod:`mi_envmap.jobs`: the cache and the workers (local processes, a Dask cluster);
* :mod:`.curves`: the one reader of compare's results (:func:`cell_figures`), the mean
  over environments, slopes, texels needed;
* :mod:`.pages`: report.json/csv/html and the plots.

Cells run in this process, in ``jobs`` local worker processes (spawned: each imports
mi_envmap and sets its Mitsuba variant; each ends when the sweep's process ends, however
it ends: :func:`mi_envmap.jobs.pool.end_with_parent`), or on a Dask cluster (``scheduler``); each
cell's seeds are fixed by its settings, so the three give the same results bit for bit.
A cell's files come back to this process and are written into ``DIR/cells/KEY/`` all
or nothing, its record last: a sweep killed at any point resumes where it stopped.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import InputError, warn
from . import pages
from ..jobs.cluster import SCHEDULER_TIMEOUT, client_of
from ..jobs.folder import store
from ..jobs.pool import CellOutput, outputs
from .cells import Cell, SweepSettings, cell_record, check_cells, plan, run_cell, stored_cell_fault
from .curves import cell_figures, fit_slope, target_errors, texels_needed
from .folder import CELLS, SweepFolder

__all__ = ["SweepSettings", "Outcome", "run", "run_cell", "cell_figures", "fit_slope", "texels_needed",
           "target_errors", "demo_settings", "SCHEDULER_TIMEOUT", "DEMO_SCENE"]

#: The demo's scene, in the repository's scenes/ folder.
DEMO_SCENE = Path(__file__).resolve().parents[2] / "scenes" / "mirror_sphere.xml"


@dataclass
class Outcome:
    """What a sweep did: its report document, its files, which cells it computed."""

    report: dict
    paths: dict
    computed: list[str] = field(default_factory=list)
    cached: list[str] = field(default_factory=list)


# ------------------------------------------------------------------ run
def _store(folder: SweepFolder, cell: Cell, output: CellOutput) -> None:
    """A computed cell's files into its folder (:func:`mi_envmap.jobs.folder.store`)."""
    store(folder, cell.key, output.files, cell_record(cell, output.files), output.code, output.host)


def _verified(folder: SweepFolder, cells) -> set[str]:
    """The keys of the cells the folder holds complete and intact; one warning for each
    cell that an earlier run completed but that is no longer intact (computed again)."""
    complete = folder.complete_cells()
    intact = set()
    for cell in (c for c in cells if c.key in complete):
        where = folder.path / CELLS / cell.key
        fault = stored_cell_fault(cell, where)
        if fault is None:
            intact.add(cell.key)
        else:
            warn(f"{where}: {fault}; computing the cell ({cell.environment.name}, res {cell.res}, "
                 f"{cell.filter}) again")
    return intact


def run(settings: SweepSettings, progress=None) -> Outcome:
    """Run a sweep (see the module docstring): plan and check every cell, compute the
    ones not in the folder yet, write the report.

    Parameters
    ----------
    settings : SweepSettings
    progress : callable, optional
        ``progress(done, total, cell, seconds)`` after each cell; ``seconds`` None for a
        cell found in the cache.

    Returns
    -------
    Outcome
    """
    from .. import _runtime
    from ..maps import sources

    variant = _runtime.set_variant(settings.variant)
    environments, cells = plan(settings, variant)
    inputs = [e.scene for e in environments] + [e.source for e in environments if not sources.is_builtin(e.source)]
    folder = SweepFolder(settings.out, settings.force, inputs)
    try:
        complete = _verified(folder, cells)
        todo = [c for c in cells if c.key not in complete]
        cached = [c.key for c in cells if c.key in complete]
        check_cells(todo)
        return _compute(settings, folder, cells, todo, cached, environments, variant, progress)
    finally:
        folder.release()  # idempotent: leaving ``with folder:`` released it already


def _compute(settings: SweepSettings, folder: SweepFolder, cells, todo, cached, environments, variant,
             progress) -> Outcome:
    """The cells not cached yet, stored as they finish, then the report."""
    from .cells import runtime_inputs

    by_key = {c.key: c for c in cells}
    seconds, hosts = {}, {}
    with client_of(settings.scheduler if todo else None) as client:
        for done, key in enumerate(cached, 1):
            if progress:
                progress(done, len(cells), by_key[key], None)
        with folder:
            for output in outputs(todo, run_cell, settings.jobs, settings.scheduler, client):
                _store(folder, by_key[output.key], output)
                seconds[output.key], hosts[output.key] = round(output.seconds, 3), output.host
                if progress:
                    progress(len(cached) + len(seconds), len(cells), by_key[output.key], output.seconds)
            reports = {c.key: json.loads((folder.path / CELLS / c.key / "report.json").read_text(encoding="utf-8"))
                       for c in cells}
            results = {k: v for k, v in settings.as_dict().items() if k not in ("out", "jobs", "scheduler", "force")}
            doc = pages.build(environments, cells, reports, {**results, "variant": variant}, runtime_inputs(variant))
            run_info = {"out": str(folder.path), "jobs": settings.jobs, "scheduler": settings.scheduler,
                        "computed": list(seconds), "cached": cached, "seconds": seconds, "hosts": hosts}
            paths = pages.write(folder, doc, run_info)
    return Outcome({**doc, "run": run_info}, paths, list(seconds), cached)


def demo_settings(out, force: bool = False, variant: str | None = None) -> SweepSettings:
    """The demo (``mi-envmap demo``): a sweep of :data:`DEMO_SCENE` under
    ``builtin:test`` (a sky with a small sun, so that compare's concentrated/rest split
    shows), every parameterization in the emitter mode, at the texel budgets of cube maps
    of 8² and 32² per face, 96 x 96 pixels, 16 spp, 2 flicker frames, its two cells in
    two worker processes. Its cell at 32² is a full comparison (with its compare report);
    the one at 8² gives each parameterization's curve a second point. builtin:sunsky
    (whose sun, a fraction of a texel at these budgets, makes a total error that grows
    with the texels until the sun is resolved) and the reflectmap mode (which on a lone
    mirror differs from the emitter mode only where the camera sees the sky) are left to
    ``mi-envmap sweep``: each would double the demo's time. ``out`` is a sweep's folder:
    a rerun resumes there, ``force`` starts over."""
    if not DEMO_SCENE.is_file():
        raise InputError(f"{DEMO_SCENE}: the demo scene is missing (run the demo from a checkout of the repository)")
    return SweepSettings(scenes=(str(DEMO_SCENE),), out=str(out), sources=("builtin:test",),
                         res=(8, 32), modes=("emitter",), spp=16, width=96, height=96, frames=2, jobs=2,
                         force=force, variant=variant)
