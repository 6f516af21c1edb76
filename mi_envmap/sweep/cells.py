"""A sweep's cells: what each one is, the content hash that names its results, and the
function that computes one (in this process, a local worker or a Dask worker).

A cell is one :func:`mi_envmap.compare.run`: one scene under one source at one texel
budget (``--res``) and one filter, with every parameterization and mode of the sweep.
That is compare's own unit of work: its ground truth is rendered once and shared by all
its configurations, so only the ground truth (about one render in 13 at six
parameterizations and two modes) repeats across budgets and filters; finer cells would
repeat it for every parameterization, coarser ones would lose the independence that
resuming and running in parallel rest on.
"""

from __future__ import annotations

import dataclasses
import os
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import InputError, MiEnvmapError, warn
from ..jobs.folder import record_text, stored_fault
from ..jobs.pool import CellOutput, check_workers
from ..jobs.keys import cell_key, code_digest, file_digest, runtime_inputs, scene_files, source_inputs

#: Bumped when what a cell folder holds, or how its key is made, changes (2: the
#: record holds its files' checksums; the key covers every file the scene reaches).
CELL_FORMAT = 2
#: Compare settings that are not part of a cell's key: where it writes, how it may
#: replace files, and the variant (in the key's runtime part).
_NOT_IN_KEY = ("scene", "source", "out", "force", "variant")


@dataclass(frozen=True)
class SweepSettings:
    """Every setting of a sweep (the CLI's options).

    ``sources`` None: each scene under its own environment; otherwise every scene under
    every source. ``seeds`` None: compare's default number of seed pairs. Each cell
    uses the same seeds (``seed`` first): common random numbers across budgets too.
    ``jobs`` local worker processes, or ``scheduler`` the address of a Dask scheduler.
    """

    scenes: tuple[str, ...]
    out: str
    res: tuple[int, ...] = (8, 16, 32, 64, 128)
    params: tuple[str, ...] | None = None
    modes: tuple[str, ...] | None = None
    filters: tuple[str, ...] = ("bilinear",)
    sources: tuple[str, ...] | None = None
    seeds: int | None = None
    seed: int = 0
    spp: int | None = None
    width: int | None = None
    height: int | None = None
    frames: int | None = None
    jobs: int = 1
    scheduler: str | None = None
    force: bool = False
    variant: str | None = None

    def as_dict(self) -> dict:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in dataclasses.asdict(self).items()}


@dataclass(frozen=True)
class Environment:
    """A scene under a source: one curve per parameterization and metric."""

    name: str
    scene: str
    source: str


@dataclass(frozen=True)
class Cell:
    """One comparison of the sweep.

    Attributes
    ----------
    key : str
        Content hash of :attr:`inputs` (the folder name under ``DIR/cells/``).
    environment : Environment
    res : int
        The texel budget: that of a cube map of ``res`` x ``res`` per face.
    filter : str
    compare : dict
        :class:`mi_envmap.compare.Settings` keywords, all but ``out`` and ``force``.
    inputs : dict
        What the key hashes: file digests, settings, versions (JSON values).
    """

    key: str
    environment: Environment
    res: int
    filter: str
    compare: dict
    inputs: dict = field(repr=False)


# ------------------------------------------------------------------ plan
def _environments(s: SweepSettings) -> list[Environment]:
    from .. import compare
    from ..maps import sources
    from ..mitsuba.scene import read_scene_xml

    if not s.scenes:
        raise InputError("sweep: no scene given")
    if len(set(s.scenes)) != len(s.scenes):
        raise InputError("sweep: a scene is given twice")
    pairs = []
    for scene in s.scenes:
        root = read_scene_xml(scene)
        specs = s.sources if s.sources is not None else (compare.scene_source(root, scene),)
        for spec in specs:
            sources.check_source(spec)
            pairs.append((os.path.abspath(scene), spec if sources.is_builtin(spec) else os.path.abspath(spec)))
    labels = [f"{Path(scene).stem} · {spec if sources.is_builtin(spec) else Path(spec).name}"
              for scene, spec in pairs]
    repeated = {label for label in labels if labels.count(label) > 1}
    seen: dict[str, int] = {}
    out = []
    for (scene, spec), label in zip(pairs, labels):
        if label in repeated:
            seen[label] = seen.get(label, 0) + 1
            label = f"{label} ({seen[label]})"
        out.append(Environment(label, scene, spec))
    return out


def check_resolutions(res, params) -> tuple[int, ...]:
    """The texel budgets of a sweep, ascending: whole numbers in 2 ..
    :data:`~mi_envmap.limits.MAX_RESOLUTION`, at least two that give each of ``params``
    a resolution of its own (:func:`mi_envmap.compare.resolutions`). A budget that
    gives every parameterization the maps of a larger one (a cube's N is even: --res 3
    is the cube of --res 4) is dropped with a warning; one that gives only some of them
    the same resolution is refused (a curve needs distinct points)."""
    from ..compare import resolutions
    from ..limits import MAX_RESOLUTION

    values = tuple(res)
    typed = " ".join(map(str, values))
    if len(values) < 2:
        raise InputError(f"--res: a curve needs at least two budgets, got {len(values)}")
    if len(set(values)) != len(values):
        raise InputError(f"--res: a budget is given twice: {typed}")
    if min(values) < 2:
        raise InputError(f"--res: every budget must be >= 2, got {min(values)}")
    if max(values) > MAX_RESOLUTION:
        raise InputError(f"--res: every budget must be at most {MAX_RESOLUTION}, got {max(values)}")
    kept: dict[int, dict] = {}
    dropped = []
    for n in sorted(values, reverse=True):  # the larger of two is kept: a cube's N rounds up to even
        maps = resolutions(params, n)
        same = next((k for k, m in kept.items() if m == maps), None)
        if same is None:
            kept[n] = maps
        else:
            dropped.append((n, same))
    maps_of = lambda n: ", ".join(f"{p} N = {k}" for p, k in kept[n].items())  # noqa: E731
    if len(kept) < 2:
        raise InputError(f"--res {typed}: every budget gives the same maps ({maps_of(max(values))}); "
                         "a curve needs at least two budgets that differ")
    for p in params:
        first: dict[int, int] = {}  # resolution -> the budget that gave it
        for n, m in sorted(kept.items()):
            if m[p] in first:
                raise InputError(f"--res {first[m[p]]} and {n} give {p} the same resolution N = {m[p]}; "
                                 "choose budgets further apart")
            first[m[p]] = n
    for n, same in dropped:
        warn(f"--res {n} gives the maps of --res {same} ({maps_of(same)}): computed once, as --res {same}")
    return tuple(sorted(kept))


def _compare_keywords(s: SweepSettings, environment: Environment, res: int, filt: str, variant: str) -> dict:
    """The compare settings of one cell (all but ``out`` and ``force``): the sweep's,
    and compare's defaults for the others."""
    from .. import compare

    chosen = {"params": s.params, "modes": s.modes, "spp": s.spp, "width": s.width, "height": s.height,
              "frames": s.frames, "seeds": s.seeds}
    kw = {k: v for k, v in chosen.items() if v is not None}
    defaults = compare.Settings(scene=environment.scene, out="", source=environment.source, res=res,
                                filter=filt, seed=s.seed, variant=variant, **kw)
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in defaults.as_dict().items()
            if k not in ("out", "force")}


def plan(s: SweepSettings, variant: str) -> tuple[list[Environment], list[Cell]]:
    """The environments and cells of a sweep, the sweep's own settings checked
    (InputError; :func:`check_cells` makes compare's checks), the cells ordered
    environment by environment, filter by filter, budget by budget."""
    from .. import compare

    params = s.params if s.params is not None else compare.Settings(scene="", out="").params
    compare.check_unique("params", params)  # before the budgets, checked per parameterization
    res = check_resolutions(s.res, params)
    if not s.filters or len(set(s.filters)) != len(s.filters):
        raise InputError("--filters: give each filter once")
    check_workers(s.jobs, s.scheduler, "cells")
    environments = _environments(s)
    runtime = runtime_inputs(variant)
    cells = []
    for env in environments:
        scene = {"sha256": file_digest(env.scene), "files": scene_files(env.scene)}
        source = source_inputs(env.source)
        for filt in s.filters:
            for n in res:
                keywords = _compare_keywords(s, env, n, filt, variant)
                inputs = {"cell_format": CELL_FORMAT, "scene": scene, "source": source,
                          "settings": {k: v for k, v in keywords.items() if k not in _NOT_IN_KEY},
                          "runtime": runtime}
                cells.append(Cell(cell_key(inputs), env, n, filt, keywords, inputs))
    return environments, cells


def check_cells(cells) -> None:
    """Every check compare makes (:func:`mi_envmap.compare.prepare`) on each cell, before
    any runs: a mistake in the last cell must not wait for the first ones."""
    from .. import compare

    with tempfile.TemporaryDirectory(prefix="mi-envmap-sweep-check-") as tmp:
        unused = os.path.join(tmp, "never-written")
        for cell in cells:
            compare.prepare(compare.Settings(**cell.compare, out=unused))


# ------------------------------------------------------------------ work
#: One cell at a time per process: a Dask worker with several threads runs tasks side by
#: side, and a Mitsuba scene render is not to share its process.
_ONE_CELL = threading.Lock()


def _check_inputs(cell: Cell) -> None:
    """The scene and source this process sees are those the key was made from."""
    scene = cell.inputs["scene"]
    if file_digest(cell.environment.scene) != scene["sha256"] or scene_files(cell.environment.scene) != scene["files"]:
        raise MiEnvmapError(f"{cell.environment.scene}: this worker sees another file than the "
                            "sweep was planned with (workers need the inputs at the same paths)")
    source = cell.inputs["source"]
    if "sha256" in source and file_digest(cell.environment.source) != source["sha256"]:
        raise MiEnvmapError(f"{cell.environment.source}: this worker sees another file than the "
                            "sweep was planned with (workers need the inputs at the same paths)")


def run_cell(cell: Cell, scratch: str | None = None) -> CellOutput:
    """Compute one cell: :func:`mi_envmap.compare.run` into a temporary folder (in the
    folder ``scratch``, default the system's temporary folder), whose files are returned
    (the caller writes them into the sweep's folder, all or nothing). Sets the cell's
    Mitsuba variant in this process first."""
    import platform

    from .. import _runtime, compare
    from ..io import RUN_MANIFEST

    _runtime.set_variant(cell.compare["variant"])
    with _ONE_CELL:
        _check_inputs(cell)
        with tempfile.TemporaryDirectory(prefix=f"mi-envmap-cell-{cell.key}-", dir=scratch) as tmp:
            out = Path(tmp) / cell.key
            start = time.perf_counter()
            compare.run(compare.Settings(**cell.compare, out=str(out)))
            seconds = time.perf_counter() - start
            files = {p.relative_to(out).as_posix(): p.read_bytes()
                     for p in sorted(out.rglob("*")) if p.is_file() and p.name != RUN_MANIFEST}
    return CellOutput(cell.key, files, seconds, code_digest(), platform.node())


def cell_record(cell: Cell, files: dict) -> str:
    """The text of a complete cell's record (:func:`mi_envmap.jobs.folder.record_text`)."""
    return record_text(cell.key, {"environment": cell.environment.name, "res": cell.res, "filter": cell.filter,
                                  "inputs": cell.inputs}, files)


def stored_cell_fault(cell: Cell, folder: Path) -> str | None:
    """Why the cell stored in ``folder`` cannot be reused, or None
    (:func:`mi_envmap.jobs.folder.stored_fault`)."""
    return stored_fault(cell.key, folder)
