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
import hashlib
import importlib.util
import json
import os
import re
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import InputError, MiEnvmapError, warn

#: Bumped when what a cell folder holds, or how its key is made, changes (2: the
#: record holds its files' checksums; the key covers every file the scene reaches).
CELL_FORMAT = 2
#: The file that marks a cell folder complete (written last, all or nothing).
CELL_RECORD = "cell.json"
#: Hex digits of the key that name a cell folder (80 bits).
KEY_DIGITS = 20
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


# ------------------------------------------------------------------ digests
def file_digest(path) -> str:
    """SHA-256 of a file's bytes (hex)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _package_folders() -> list[Path]:
    folders = []
    for name in ("mi_envmap", "mi_envmap.plugins"):
        spec = importlib.util.find_spec(name)
        folders += [Path(p) for p in (spec.submodule_search_locations or [])]
    return folders


_code_digest: list[str] = []


def code_digest() -> str:
    """SHA-256 of this installation's Python sources (``mi_envmap`` and its plugins):
    results computed by other code are other results, whatever the version says."""
    if not _code_digest:
        h = hashlib.sha256()
        for folder in _package_folders():
            for path in sorted(folder.rglob("*.py")):
                h.update(path.relative_to(folder).as_posix().encode() + b"\0")
                h.update(path.read_bytes() + b"\0")
        _code_digest.append(h.hexdigest())
    return _code_digest[0]


def scene_files(scene: str) -> dict[str, str]:
    """Every file the scene reaches but itself (:func:`mi_envmap.mitsuba.scene.reached_files`:
    its includes and every file they name, recursively, meshes, textures and maps),
    by path relative to the scene's folder, -> its digest."""
    from ..mitsuba.scene import reached_files

    base = os.path.dirname(os.path.abspath(scene))
    return {os.path.relpath(path, base): file_digest(path) for path in reached_files(scene)[1:]}


def source_inputs(spec: str) -> dict:
    """What a source contributes to a key: a builtin's specification, or a file's name
    and digest (its name can decide its layout)."""
    from ..maps import sources

    if sources.is_builtin(spec):
        return {"builtin": spec}
    return {"file": os.path.basename(spec), "sha256": file_digest(spec)}


def runtime_inputs(variant: str) -> dict:
    """The versions a result depends on."""
    import drjit as dr
    import mitsuba as mi

    from .. import __version__

    return {"mi_envmap": __version__, "code": code_digest(), "mitsuba": mi.__version__,
            "drjit": dr.__version__, "variant": variant}


def cell_key(inputs: dict) -> str:
    """The key of a cell: SHA-256 of its inputs as canonical JSON, first :data:`KEY_DIGITS`."""
    text = json.dumps(inputs, sort_keys=True, separators=(",", ":"), ensure_ascii=True)
    return hashlib.sha256(text.encode()).hexdigest()[:KEY_DIGITS]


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
    if s.jobs < 1:
        raise InputError(f"--jobs must be >= 1, got {s.jobs}")
    if s.jobs > 1 and s.scheduler:
        raise InputError("--jobs and --scheduler: choose one (the scheduler's workers run the cells)")
    if s.scheduler:
        from .cluster import check_address
        check_address(s.scheduler)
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
@dataclass(frozen=True)
class CellOutput:
    """What computing a cell returns: its files and how it went."""

    key: str
    #: path relative to the cell folder -> content
    files: dict
    seconds: float
    code: str
    host: str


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
    """The text of a complete cell's :data:`CELL_RECORD`: its key, what it hashes, and
    the SHA-256 of each of its ``files`` (path relative to the cell folder -> bytes),
    which :func:`stored_cell_fault` checks before the cell is reused."""
    checksums = {rel: hashlib.sha256(data).hexdigest() for rel, data in files.items()}
    return json.dumps({"key": cell.key, "environment": cell.environment.name, "res": cell.res,
                       "filter": cell.filter, "inputs": cell.inputs, "sha256": checksums},
                      indent=1, sort_keys=True) + "\n"


def stored_cell_fault(cell: Cell, folder: Path) -> str | None:
    """Why the cell stored in ``folder`` cannot be reused, or None: its record must be
    readable and name its key, and every file it lists must be there with the bytes
    whose checksum it holds (a report edited by hand, truncated or removed is not)."""
    try:
        record = json.loads((folder / CELL_RECORD).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return f"its record {CELL_RECORD} is missing or unreadable"
    checksums = record.get("sha256") if isinstance(record, dict) else None
    if not isinstance(checksums, dict) or record.get("key") != cell.key or "report.json" not in checksums:
        return f"its record {CELL_RECORD} is not this cell's"
    for rel, digest in sorted(checksums.items()):
        path = folder / rel
        if not path.is_file():
            return f"{rel} is missing"
        if file_digest(path) != digest:
            return f"{rel} does not match its checksum (edited or truncated)"
    return None


def is_key(name: str) -> bool:
    return re.fullmatch(f"[0-9a-f]{{{KEY_DIGITS}}}", name) is not None
