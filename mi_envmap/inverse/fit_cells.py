"""A fit's units of work, cached and run in parallel as a sweep's cells are
(:mod:`mi_envmap.jobs`): one unit (:class:`Job`) per cell of the fit (a parameterization
at one budget, plain or preconditioned) and fit index k.

A unit's results depend on the unit alone: its references are fit k's (seeds
:func:`mi_envmap.inverse.fit.seeds_of` of k), its steps and evaluation renders fit k's,
whatever the order or the worker, so ``--jobs N``, ``--scheduler ADDRESS`` and one
process give the same figures, to float32 rounding (the gradient's sums are atomic adds
in any order: one process twice differs as much). A worker renders fit k's references once per process and
keeps them (:data:`KEPT`) for the other cells of that k it runs. Each unit's files
(``report.json``: its curves and figures; ``texels.npy``: its recovered map) are stored
under ``DIR/cells/KEY/`` (:class:`mi_envmap.inverse.fit.FitFolder`), KEY the hash of everything they depend
on; a rerun into the folder of an earlier fit reuses every unit it finished.
"""

from __future__ import annotations

import dataclasses
import json
import os
import platform
import threading
import time
from dataclasses import dataclass, field
from io import BytesIO

import numpy as np

from ..jobs import keys
from ..jobs.cluster import client_of
from ..jobs.folder import CELLS, record_text, store, stored_fault
from ..jobs.pool import CellOutput, check_workers, outputs
from ..errors import warn

__all__ = ["FORMAT", "KEPT", "Job", "plan", "run_job", "run"]

#: Bumped when what a unit's folder holds, or how its key is made, changes.
FORMAT = 1
#: Fits' references a worker keeps (per settings and k), the latest first out.
KEPT = 8
#: Settings that are not part of a unit's key: where it writes and how, the units it
#: belongs with (its own cell and k are), the variant (in the runtime part), the files
#: (their digests are).
_NOT_IN_KEY = ("scene", "source", "out", "force", "variant", "jobs", "scheduler", "params", "res", "seeds",
               "precondition")
#: One unit at a time per process (a Dask worker with several threads runs tasks side by side).
_ONE_UNIT = threading.Lock()
#: Per process: the prepared fits (settings -> Fit) and references ((settings, k) -> array).
_FITS: dict = {}
_REFERENCES: dict = {}


@dataclass(frozen=True)
class Job:
    """One fit: fit ``k`` of ``cell``, with the settings every unit of the run shares
    (paths absolute, the variant resolved, no output folder)."""

    key: str
    cell: object
    k: int
    settings: object = field(repr=False)
    inputs: dict = field(repr=False)


def _settings_text(s) -> str:
    return json.dumps(s.as_dict(), sort_keys=True, default=str)


def plan(fit, variant: str) -> list[Job]:
    """The units of a prepared fit (:func:`mi_envmap.inverse.fit.prepare`), cell by cell
    (:attr:`Fit.cells <mi_envmap.inverse.fit.Fit.cells>`), k by k."""
    s = fit.settings
    shared = dataclasses.replace(s, scene=os.path.abspath(s.scene), source=fit.spec, out="", force=False, jobs=1,
                                 scheduler=None, variant=variant)
    common = {"format": FORMAT, "scene": {"sha256": keys.file_digest(shared.scene),
                                          "files": keys.scene_files(shared.scene)},
              "source": keys.source_inputs(fit.spec),
              "settings": {k: v for k, v in s.as_dict().items() if k not in _NOT_IN_KEY},
              "runtime": keys.runtime_inputs(variant)}
    jobs = []
    for cell in fit.cells:
        for k in range(s.seeds):
            inputs = {**common, "cell": dataclasses.asdict(cell), "k": k}
            jobs.append(Job(keys.cell_key(inputs), cell, k, shared, inputs))
    return jobs


def _prepared(s):
    """This process's prepared fit of the settings ``s`` (loaded once)."""
    from . import fit

    text = _settings_text(s)
    if text not in _FITS:
        _FITS.clear()
        _FITS[text] = fit.load(s)
    return _FITS[text]


def _references(prepared, k: int) -> np.ndarray:
    """Fit k's references (:func:`mi_envmap.inverse.fit.render_references`), rendered once
    per process and kept while :data:`KEPT` others are not newer."""
    from . import fit

    at = (_settings_text(prepared.settings), k)
    if at not in _REFERENCES:
        while len(_REFERENCES) >= KEPT:
            del _REFERENCES[next(iter(_REFERENCES))]
        _REFERENCES[at] = fit.render_references(prepared, [k])[0]
    return _REFERENCES[at]


def run_job(job: Job, scratch: str | None = None) -> CellOutput:
    """Compute one unit in this process (a worker's task): its fit, its figures and, for
    k = 0, what its grid can hold; returned as files (``scratch`` is unused: nothing is
    written). Sets the variant of the settings in this process first."""
    from .. import _runtime
    from . import fit

    _runtime.set_variant(job.settings.variant)
    with _ONE_UNIT:
        start = time.perf_counter()
        prepared = _prepared(job.settings)
        refs = _references(prepared, job.k)
        loaded = fit.fit_scene(prepared, job.cell)
        result = fit.run_fit(prepared, refs, loaded, job.cell, job.k)
        doc = {"losses": result["losses"], "errors": result["errors"], "seconds": result["seconds"],
               "figures": fit.fit_figures(prepared, refs, loaded, job.cell, result, job.k)}
        if job.k == 0:
            doc["grid"] = fit.grid_figures(prepared, job.cell)
        texels = BytesIO()
        np.save(texels, result["texels"], allow_pickle=False)
        files = {"report.json": (json.dumps(doc, indent=1, sort_keys=True) + "\n").encode(),
                 "texels.npy": texels.getvalue()}
        seconds = time.perf_counter() - start
    return CellOutput(job.key, files, seconds, keys.code_digest(), platform.node())


def _read(folder, job: Job) -> dict:
    where = folder.path / CELLS / job.key
    doc = json.loads((where / "report.json").read_text(encoding="utf-8"))
    return {**doc, "texels": np.load(where / "texels.npy", allow_pickle=False)}


def _cell_of(cell, units: list) -> dict:
    """A cell's entry of the report from its K units (:func:`_read`'s, in k order)."""
    from .. import param as params
    from ..param.cube import CubeMap
    from . import fit, fit_results

    return {"name": cell.name, "param": cell.param, "budget": cell.budget,
            "budget_texels": params.get(CubeMap.name).texel_count(cell.budget),
            "preconditioned": cell.preconditioned, "resolution": cell.resolution,
            "texels": params.get(cell.param).texel_count(cell.resolution), "grid": units[0]["grid"],
            "figures": {f: fit_results.summarise([u["figures"][f] for u in units]) for f in fit.FIGURES},
            "losses": [u["losses"] for u in units], "errors": [u["errors"] for u in units],
            "maps": [u["texels"] for u in units]}


def _intact(folder, jobs) -> set[str]:
    """The keys of the units the folder holds complete and intact (a warning for each
    that an earlier run completed but that is no longer intact: computed again)."""
    complete = folder.complete_cells()
    intact = set()
    for job in (j for j in jobs if j.key in complete):
        fault = stored_fault(job.key, folder.path / CELLS / job.key)
        if fault is None:
            intact.add(job.key)
        else:
            warn(f"{folder.path / CELLS / job.key}: {fault}; computing {job.cell.name}, fit {job.k + 1} again")
    return intact


def run(settings, progress=None) -> dict:
    """Run a fit (:mod:`mi_envmap.inverse.fit`): every unit not in the folder yet, stored
    as it finishes, then the outputs. ``progress(label)`` after each unit. Returns the
    results (report.json's)."""
    from .. import _runtime
    from . import fit, fit_results

    began = time.perf_counter()
    variant = _runtime.set_variant(settings.variant)
    check_workers(settings.jobs, settings.scheduler, "fits")
    prepared = fit.prepare(settings)
    try:
        jobs = plan(prepared, variant)
        done = _intact(prepared.folder, jobs)
        todo = [j for j in jobs if j.key not in done]
        by_key = {j.key: j for j in jobs}
        for job in jobs:
            if job.key in done and progress:
                progress(f"{job.cell.name}, fit {job.k + 1} (cached)")
        with client_of(settings.scheduler if todo else None) as client, prepared.folder:
            for output in outputs(todo, run_job, settings.jobs, settings.scheduler, client):
                job = by_key[output.key]
                store(prepared.folder, job.key, output.files,
                      record_text(job.key, {"cell": job.cell.name, "k": job.k, "inputs": job.inputs}, output.files),
                      output.code, output.host)
                if progress:
                    progress(f"{job.cell.name}, fit {job.k + 1}")
            cells = [_cell_of(cell, [_read(prepared.folder, j) for j in jobs if j.cell == cell])
                     for cell in prepared.cells]
            results = fit.results_of(prepared, cells, time.perf_counter() - began)
            results["run"] = {"jobs": settings.jobs, "scheduler": settings.scheduler,
                              "computed": [j.key for j in todo], "cached": sorted(done)}
            written = fit_results.write_outputs(results, fit.latlong_previews(prepared, cells),
                                                prepared.folder.path, fit.FIGURES)
            results["paths"] = {k: str(v) for k, v in written.items()}
    finally:
        prepared.folder.release()
    return results
