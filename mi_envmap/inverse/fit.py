"""``mi-envmap fit``: which parameterization recovers an environment best from images.

Given a Mitsuba scene with an environment:

* **references**: the scene rendered under the true environment (``--source``, anything
  compare accepts; default the scene's own, through the scene's environment frame and
  scale, as compare's ground truth) from V views (:func:`view_sensors`: the scene's own
  camera, then V - 1 cameras on a sphere around the scene's bounds, all looking at its
  centre), twice per view with independent seeds at ``ref_spp``, anew for each of the K
  fits; ``holdout`` views, spread over the list (:attr:`Fit.heldout`), are held out of
  the fits for validation;
* **fits**, one cell (:class:`Cell`) per budget and parameterization (and, with
  ``precondition``, a second one with per-texel steps): the environment replaced by
  ``<param>_envmap`` at the same stored texel count (:func:`mi_envmap.compare.resolutions`:
  that of a cube map of ``res`` texels per face edge, for each ``res`` of the budgets), its ``data`` set to a constant (the training references' mean
  pixel value), then ``steps`` steps of ``mi.ad.Adam`` through ``integrator`` (``prb``)
  on the mean squared pixel error over the training views at ``spp`` samples, each
  view's gradient accumulated before the step; after each step the texels are clamped to
  >= 0. Learning rate at step t of S: ``lr * start * (FLOOR + (1 - FLOOR) * (1 + cos(pi
  t / S)) / 2)`` (:func:`learning_rate`; ``start`` the constant, so ``lr`` is relative
  to the radiance). Preconditioned: Adam's *update* of each texel is scaled by its solid
  angle over the mean solid angle of the valid texels (:func:`step_weights`). Adam divides
  each texel's gradient by its running RMS, so the gradient's own solid-angle scale (a
  texel's share of every pixel) is gone and scaling the gradient would change nothing;
  scaling the update puts back the solid-angle scale plain gradient descent has, at the
  same mean step (equal-area maps: the plain fit). K = ``seeds`` independent fits per cell, fit k with the same render seeds in
  every cell (common random numbers).

**Figures** per fit, then their mean over the K fits with a 95 % t interval
(:func:`mi_envmap.measure.stats.pair_values`, :func:`mi_envmap.measure.stats.interval`):

* ``image_mse_train``, ``image_mse_heldout``: the unbiased squared bias of the fitted
  map's renders against the references (:func:`mi_envmap.measure.stats.squared_bias`, two seed
  pairs per view, at ``eval_spp``), averaged over the views; noise cancels in expectation
  (it can come out below 0 when the bias is far below the noise);
* ``direction_error_truth``: the recovered map's relative RMS error over the sphere
  against the true environment (:func:`mi_envmap.measure.directions.direction_error`, grid
  :data:`DIRECTION_GRID`), concentrated light included, and ``_rest`` outside the
  concentrated cones, relative to that region's own squared radiance (a sun's few
  texels dominate the total);
* ``direction_error_bake``: the same against the best map the grid can hold, the
  non-negative least-squares projection of the truth onto the grid's bilinear
  reconstruction over that very quadrature
  (:meth:`mi_envmap.measure.projection.LinearQuadrature.projection`; a bake of a map
  file blurs it: a cube map baked into its own grid is not that map), on the truth's
  nodes and relative to the best map's squared radiance: what the fit failed to find,
  apart from what the grid cannot store; ``_rest`` against the best map for the rest
  (the projection over the nodes outside the cones only: the sphere's best map spreads
  a sun's power into the texels around it). Each cell's ``grid`` entry holds that best
  map's own error against the truth (the floor no fit of the grid goes below) and, for
  comparison, the exact bake's (:func:`mi_envmap.maps.envmap.bake`, :data:`BAKE_SAMPLES`
  strata per texel axis);
* ``steps_to_loss``: the first step whose training loss is below ``target_loss`` times
  the first step's; ``steps_to_error``: the first step after which the map's
  ``direction_error_truth_rest`` (concentrated light apart; taken after every step, :meth:`LinearQuadrature.relative_errors
  <mi_envmap.measure.projection.LinearQuadrature.relative_errors>`) is below
  ``target_error``; inf where a fit never gets there (:func:`mi_envmap.inverse.fit_results.summarise`);
* ``seconds_per_step``: the median wall time of a step after the first (which compiles).

Per budget and figure the cells are ranked with ties (:func:`mi_envmap.inverse.fit_results.rank_cells`),
and the table "texels needed to recover the environment to error E" (E = ``target_error``,
on ``direction_error_truth_rest``: a sun of a few texels is no grid's to hold at these budgets;
:func:`mi_envmap.inverse.fit_results.texels_needed`) reads the budgets. :func:`run` writes
``report.json`` (settings, rules, per cell its figures with intervals and every fit's
values and curves, the rankings, the table), ``report.csv`` (one row per cell and figure),
``report.html``, ``loss_curves.png`` (per budget, training loss and direction error per
step, band: the K fits' range) and ``maps.png`` (lat-long previews of the truth and of
each cell's first recovered map) into a :class:`FitFolder`,
atomically. Each fit (a cell and k) is a unit of work (:mod:`mi_envmap.inverse.fit_cells`):
cached under ``DIR/cells/`` (a rerun into the folder reuses what it finished) and run in
this process, in ``jobs`` local worker processes or on the Dask cluster of ``scheduler``,
with the same figures wherever it runs (its seeds are fit k's); :func:`mi_envmap.inverse.fit_cells.run`
runs a fit.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field

import drjit as dr
import mitsuba as mi
import numpy as np

from .. import compare
from . import fit_results
from ..measure import directions, projection, stats
from .. import param as params
from ..maps.envmap import EnvMap, bake
from ..errors import InputError, unknown_choice
from ..param.cube import CubeMap
from ..param.latlong import LatLong
from ..limits import check_grid
from ..jobs.folder import CellFolder

#: Equal-area cells per side of the direction-space quadrature of every recovered map.
DIRECTION_GRID = 256
#: (rings, sectors) of each concentrated cone in that quadrature (compare's default is
#: 4 x finer along each: a fit's maps are coarse, and the quadrature runs twice per fit).
DIRECTION_CONE_GRID = (64, 128)
#: Directions per side of a grid cell near a cone in that quadrature (compare's default is
#: 8: a fit's coarse maps have caps that cover much of the sphere, 16x the directions).
DIRECTION_REFINE = 4
#: Strata per texel axis of the exact bake the recovered maps are measured against.
BAKE_SAMPLES = 8
#: The learning rate's floor, as a share of its start (cosine schedule).
FLOOR = 0.05
#: Rows of the lat-long previews of the truth and the recovered maps (maps.png).
PREVIEW_ROWS = 32
#: Mitsuba seeds per role (references, fit steps, evaluation renders) and per ``--seed``.
SEED_BLOCK = 1 << 22
#: Mitsuba seeds of one fit in one role (its steps x training views must fit), and the
#: fits per cell that a role's quarter of the block holds.
SEEDS_PER_FIT = 1 << 14
MAX_FITS = SEED_BLOCK // 4 // SEEDS_PER_FIT
#: Field of view (degrees) of the views on the sphere around the scene.
VIEW_FOV = 40.0
#: The figures of every cell, in report order.
FIGURES = ("image_mse_train", "image_mse_heldout", "direction_error_truth", "direction_error_truth_rest",
           "direction_error_bake", "direction_error_bake_rest", "steps_to_loss", "steps_to_error",
           "seconds_per_step")
INTEGRATORS = ("prb", "path", "prb_projective", "direct_projective")


class FitFolder(CellFolder):
    """A fit's output folder: its manifest says ``"command": "fit"``; a rerun into it
    resumes (:class:`mi_envmap.jobs.folder.CellFolder`)."""

    command = "fit"


@dataclass
class Settings:
    """Every setting of a fit (the CLI's options)."""

    scene: str
    out: str
    params: tuple = tuple(params.PARAMETERIZATIONS)
    res: tuple = (8,)
    views: int = 6
    holdout: int = 1
    steps: int = 50
    spp: int = 4
    ref_spp: int = 256
    eval_spp: int = 16
    seeds: int = 4
    seed: int = 0
    lr: float = 0.2
    target_error: float = 0.5
    target_loss: float = 0.25
    precondition: bool = False
    integrator: str = "prb"
    max_depth: int = 4
    width: int = 48
    height: int = 36
    source: str | None = None
    force: bool = False
    variant: str | None = None
    jobs: int = 1
    scheduler: str | None = None

    def __post_init__(self):
        self.res = (self.res,) if isinstance(self.res, int) else tuple(self.res)  # one budget, or several

    def as_dict(self):
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.__dict__.items()}


@dataclass(frozen=True)
class Cell:
    """One cell of a fit: a parameterization at one budget, plain or preconditioned.

    Attributes
    ----------
    param : str
        The parameterization.
    budget : int
        The ``--res`` of the budget: the stored-texel count of a cube map of that edge.
    resolution : int
        The parameterization's N nearest that budget (:func:`mi_envmap.compare.resolutions`).
    preconditioned : bool
        Adam's update scaled per texel (:func:`step_weights`).
    """

    param: str
    budget: int
    resolution: int
    preconditioned: bool = False

    @property
    def name(self) -> str:
        """``param@budget``, with ``-preconditioned`` where it is."""
        return f"{self.param}@{self.budget}" + ("-preconditioned" if self.preconditioned else "")


@dataclass
class Fit:
    """A fit whose checks are done: the scene, the source, the views, the output folder."""

    settings: Settings
    root: object
    environment: compare.SceneEnvironment
    spec: str
    source: object
    resolutions: dict
    folder: FitFolder | None  # None in a worker
    sensors: list
    integrator: object
    #: per (parameterization, N), the truth's quadrature for its grid and its best map (:func:`best_map`)
    grids: dict = field(default_factory=dict)

    @property
    def heldout(self) -> list[int]:
        """The held-out views: ``holdout`` of them spread evenly over the list (view
        ``(i + 1) V / (holdout + 1)``, distinct since holdout < V), never the scene's own."""
        v, h = len(self.sensors), self.settings.holdout
        return [(i + 1) * v // (h + 1) for i in range(h)]

    @property
    def training(self) -> list[int]:
        return [i for i in range(len(self.sensors)) if i not in self.heldout]

    @property
    def cells(self) -> list[Cell]:
        """Every cell: per budget, per parameterization, plain (then preconditioned)."""
        s = self.settings
        return [Cell(p, r, self.resolutions[r][p], pre) for r in s.res for p in s.params
                for pre in ((False, True) if s.precondition else (False,))]


def seeds_of(s: Settings, role: str, k: int, count: int) -> list[int]:
    """``count`` Mitsuba seeds of fit ``k`` in ``role`` ('reference', 'step' or 'eval'),
    inside ``--seed``'s own block: never shared between roles, fits or values of ``--seed``,
    and fit k's the same whatever K is."""
    offset = {"reference": 0, "step": 1, "eval": 2}[role] * (SEED_BLOCK // 4)
    return [s.seed * SEED_BLOCK + offset + k * SEEDS_PER_FIT + i for i in range(count)]


# ------------------------------------------------------------------------ checks
def check_settings(s: Settings) -> None:
    """InputError (one line) for any setting out of its range, before anything is loaded."""
    for p in s.params:
        params.get(p)
    compare.check_unique("params", s.params)
    compare.check_unique("res", [str(r) for r in s.res])
    if s.integrator not in INTEGRATORS:
        raise InputError(unknown_choice("integrator", s.integrator, INTEGRATORS))
    for name, v, lo in (("res", min(s.res), 2), ("views", s.views, 2), ("holdout", s.holdout, 1), ("steps", s.steps, 1),
                        ("spp", s.spp, 1), ("ref-spp", s.ref_spp, 1), ("eval-spp", s.eval_spp, 1),
                        ("seeds", s.seeds, 2), ("max-depth", s.max_depth, 1), ("width", s.width, 1),
                        ("height", s.height, 1), ("seed", s.seed, 0)):
        if v < lo:
            raise InputError(f"--{name} must be >= {lo}, got {v}")
    if s.holdout >= s.views:
        raise InputError(f"--holdout {s.holdout} leaves no training view of --views {s.views}")
    for name, v in (("lr", s.lr), ("target-error", s.target_error), ("target-loss", s.target_loss)):
        if not (math.isfinite(v) and v > 0.0):
            raise InputError(f"--{name} must be a positive number, got {v}")
    for r in s.res:
        check_budget(s, r)


def check_budget(s: Settings, res: int) -> None:
    """InputError unless every parameterization can hold the budget of ``--res res``
    (within 2x of it)."""
    if s.seeds > MAX_FITS or s.steps * s.views > SEEDS_PER_FIT or s.seed >= (1 << 32) // SEED_BLOCK:
        raise InputError(f"--seeds must be <= {MAX_FITS}, --steps x --views <= {SEEDS_PER_FIT} and --seed < "
                         f"{(1 << 32) // SEED_BLOCK} (each fit owns a block of Mitsuba seeds), got {s.seeds}, "
                         f"{s.steps} x {s.views} and {s.seed}")
    budget = params.get(CubeMap.name).texel_count(res)
    for name, n in compare.resolutions(s.params, res).items():
        try:
            check_grid(name, n)
        except InputError as e:
            raise InputError(f"--res {res}: a budget of {budget} texels that {name} cannot hold ({e})") from None
        if not budget / 2 <= params.get(name).texel_count(n) <= 2 * budget:
            raise InputError(f"--res {res}: {name}'s nearest grid ({n}) stores {params.get(name).texel_count(n)} "
                             f"texels, not within 2x of the budget of {budget}")


def _scene_camera(scene, s: Settings):
    """The scene's own camera (its frame and field of view) with the fit's film."""
    found = mi.traverse(scene.sensors()[0])
    fov = float(dr.ravel(found["x_fov"])[0]) if "x_fov" in found else VIEW_FOV
    matrix = np.array(found["to_world"].matrix, dtype=np.float64).reshape(4, 4, -1)[..., 0]
    return _camera(mi.ScalarTransform4f(matrix), fov, s)


def _camera(to_world, fov: float, s: Settings):
    return mi.load_dict({"type": "perspective", "fov": fov, "fov_axis": "x", "to_world": to_world,
                         "film": {"type": "hdrfilm", "width": s.width, "height": s.height,
                                  "rfilter": {"type": "box"}},
                         "sampler": {"type": "independent", "sample_count": s.spp}})


def sphere_directions(count: int) -> np.ndarray:
    """``count`` unit vectors spread evenly over the sphere (a Fibonacci lattice), (count, 3),
    the first nearest the +Y pole."""
    i = np.arange(count) + 0.5
    y = 1.0 - 2.0 * i / count
    r = np.sqrt(np.maximum(0.0, 1.0 - y * y))
    phi = i * math.pi * (3.0 - math.sqrt(5.0))
    return np.stack([r * np.cos(phi), y, r * np.sin(phi)], axis=1)


def view_sensors(scene, s: Settings) -> list:
    """The scene's camera, then ``views - 1`` cameras on a sphere around the scene's bounds
    (far enough that the bounding sphere fills :data:`VIEW_FOV`), each looking at its centre."""
    sphere = scene.bbox().bounding_sphere()
    centre, radius = np.array(sphere.center, dtype=np.float64), float(sphere.radius)
    distance = 1.1 * radius / math.sin(math.radians(VIEW_FOV) / 2.0)
    cameras = [_scene_camera(scene, s)]
    for d in sphere_directions(s.views - 1):
        up = [0.0, 0.0, 1.0] if abs(d[1]) > 0.99 else [0.0, 1.0, 0.0]
        origin = centre + distance * d
        cameras.append(_camera(mi.ScalarTransform4f().look_at(origin.tolist(), centre.tolist(), up), VIEW_FOV, s))
    return cameras


def check_views_see_shapes(scene, sensors, scene_path: str) -> None:
    """InputError unless some pixel centre of some view hits a shape of the scene."""
    from ..mitsuba.camera import camera_rays
    if not any(bool(dr.any(scene.ray_intersect(camera_rays(sensor)[0]).is_valid())) for sensor in sensors):
        raise InputError(f"{scene_path}: no view sees a shape of the scene; a fit through light transport needs "
                         "surfaces that reflect the environment")


def views_of(scene, s: Settings) -> list:
    """:func:`view_sensors`, after checking that the scene has shapes and that the views see one."""
    if not scene.shapes():
        raise InputError(f"{s.scene}: the scene has no shapes; a fit through light transport needs surfaces "
                         "that reflect the environment")
    sensors = view_sensors(scene, s)
    check_views_see_shapes(scene, sensors, s.scene)
    return sensors


def load(settings: Settings, folder=None) -> Fit:
    """Every check of a fit but its output folder's, and what it loads: the settings, the
    scene, the source, the views; ``folder`` the output folder if there is one (a
    worker's fit has none). Paths are resolved against the working directory here."""
    from ..maps import sources
    from ..maps.envmap import load_source
    from ..mitsuba.registry import register
    from ..mitsuba.scene import load_xml, read_scene_xml

    check_settings(settings)
    register()
    root = read_scene_xml(settings.scene)
    environment = compare.scene_environment(root, settings.scene)
    spec = compare.scene_source(root, settings.scene) if settings.source is None else settings.source
    sources.check_source(spec)
    source = load_source(spec)
    if not sources.is_builtin(spec):
        spec = os.path.abspath(spec)
    scene = load_xml(compare.replace_environment(root, compare.ground_truth_environment(spec, environment),
                                                 environment), settings.scene)
    sensors = views_of(scene, settings)
    integrator = mi.load_dict({"type": settings.integrator, "max_depth": settings.max_depth})
    resolutions = {r: compare.resolutions(settings.params, r) for r in settings.res}
    return Fit(settings, root, environment, spec, source, resolutions, folder, sensors, integrator)


def prepare(settings: Settings) -> Fit:
    """Every check of a fit, before the first render (:func:`load`), then its output folder
    (:class:`FitFolder`: an earlier fit's folder is resumed)."""
    from ..maps import sources

    fit = load(settings)
    fit.folder = FitFolder(settings.out, settings.force,  # last: nothing after it can fail
                           inputs=[settings.scene] + ([] if sources.is_builtin(fit.spec) else [fit.spec]))
    return fit


def _load(fit: Fit, environment_element):
    from ..mitsuba.scene import load_xml
    return load_xml(compare.replace_environment(fit.root, environment_element, fit.environment), fit.settings.scene)


def render_views(fit: Fit, scene, views, seeds, spp: int) -> np.ndarray:
    """(len(views), len(seeds), H, W, 3) float32: each view rendered with each seed."""
    return np.stack([np.stack([np.array(mi.render(scene, sensor=fit.sensors[v], integrator=fit.integrator, spp=spp,
                                                  seed=seed), dtype=np.float32)[..., :3] for seed in seeds])
                     for v in views])


def render_references(fit: Fit, ks=None) -> list:
    """Per fit k (of ``ks``, default every fit), its references: the truth from every view, two independent seeds each,
    (V, 2, H, W, 3). Each fit has its own, so that the K fits are independent replicates
    of the whole measurement and their interval holds the references' noise too."""
    scene = _load(fit, compare.ground_truth_environment(fit.spec, fit.environment))
    return [render_views(fit, scene, range(len(fit.sensors)), seeds_of(fit.settings, "reference", k, 2),
                         fit.settings.ref_spp) for k in (range(fit.settings.seeds) if ks is None else ks)]


# -------------------------------------------------------------------------- fits
def learning_rate(s: Settings, start: float, step: int) -> float:
    """The cosine schedule: ``lr * start`` at step 0, down to ``FLOOR`` of it at step S."""
    return s.lr * start * (FLOOR + (1.0 - FLOOR) * 0.5 * (1.0 + math.cos(math.pi * step / s.steps)))


def step_weights(p: str, resolution: int, preconditioned: bool) -> np.ndarray:
    """Per texel (faces, H, W, 1), the factor on Adam's update: 1 everywhere, or with
    ``preconditioned`` the texel's solid angle over the mean of the valid texels' (0 for
    a texel outside the valid region, which no direction reads)."""
    param = params.get(p)
    shape = param.shape(resolution)
    if not preconditioned:
        return np.ones((*shape, 1), dtype=np.float32)
    omega = param.texel_solid_angles(resolution)
    return (omega / omega[omega > 0].mean()).astype(np.float32)[..., None]


def fit_scene(fit: Fit, cell: Cell):
    """The scene with the cell's ``<param>_envmap`` at its resolution, and its traversed parameters."""
    scene = _load(fit, compare.configuration_environment(fit.spec, cell.param, cell.resolution, "bilinear",
                                                         fit.environment))
    return scene, mi.traverse(scene.environment())


def run_fit(fit: Fit, refs: np.ndarray, loaded, cell: Cell, k: int) -> dict:
    """Fit ``k`` of ``cell`` to its references ``refs`` in ``loaded`` (:func:`fit_scene`'s,
    its texels set anew): ``{"texels", "losses", "errors", "seconds"}``: the final texels
    (faces, H, W, 3) >= 0; per step, the training loss (before the step), the map's
    ``direction_error_truth_rest`` (after it: concentrated light apart) and its wall seconds."""
    s = fit.settings
    scene, found = loaded
    start = float(refs[fit.training].mean())
    found["data"] = dr.full(mi.TensorXf, start, found["data"].shape)
    found.update()
    quadrature = best_map(fit, cell.param, cell.resolution)[0]
    weights = mi.TensorXf(np.broadcast_to(step_weights(cell.param, cell.resolution, cell.preconditioned),
                                          found["data"].shape).copy())
    targets = [mi.TensorXf(refs[v, 0]) for v in fit.training]
    opt = mi.ad.Adam(lr=learning_rate(s, start, 0))
    opt["data"] = found["data"]
    found.update(opt)
    seeds = seeds_of(s, "step", k, s.steps * len(fit.training))
    losses, errors, seconds = [], [], []
    for step in range(s.steps):
        began = time.perf_counter()
        opt.set_learning_rate(learning_rate(s, start, step))
        loss = 0.0
        for i, v in enumerate(fit.training):
            image = mi.render(scene, found, sensor=fit.sensors[v], integrator=fit.integrator, spp=s.spp,
                              seed=seeds[step * len(fit.training) + i])
            view_loss = dr.mean(dr.square(image[..., :3] - targets[i]), axis=None) / len(fit.training)
            dr.backward(view_loss)
            loss += float(dr.ravel(view_loss)[0])
        before = dr.detach(opt["data"])
        opt.step()
        opt["data"] = dr.maximum(before + weights * (opt["data"] - before), 0.0)
        found.update(opt)
        losses.append(loss)
        seconds.append(time.perf_counter() - began)
        errors.append(quadrature.relative_errors(np.array(opt["data"], dtype=np.float64))["rest"])
    texels = np.array(found["data"], dtype=np.float32)
    found["data"] = mi.TensorXf(texels)  # detached: the figures' renders record no derivatives
    found.update()
    del opt
    return {"texels": texels, "losses": losses, "errors": errors, "seconds": seconds}


# ---------------------------------------------------------------------- figures
def best_map(fit: Fit, p: str, resolution: int) -> tuple[projection.LinearQuadrature, dict]:
    """The truth's quadrature for p's grid at ``resolution`` and the best maps that grid
    can hold (its non-negative projections: region 'total' -> texels over the sphere,
    'rest' outside the concentrated cones), once per grid."""
    if (p, resolution) not in fit.grids:
        cones = directions.bright_cones(fit.source) if isinstance(fit.source, EnvMap) else None
        quadrature = projection.linear_quadrature(fit.source, p, resolution, grid=DIRECTION_GRID,
                                                  cone_grid=DIRECTION_CONE_GRID, refine=DIRECTION_REFINE,
                                                  cones=cones or None)
        fit.grids[p, resolution] = (quadrature, {r: quadrature.projection(region=r) for r in ("total", "rest")})
    return fit.grids[p, resolution]


def grid_figures(fit: Fit, cell: Cell) -> dict:
    """What the cell's grid can hold: the relative direction errors (total, rest) of its
    best map and of the exact bake of the truth, against the truth."""
    quadrature, best = best_map(fit, cell.param, cell.resolution)
    baked = bake(fit.source, cell.param, cell.resolution, samples=BAKE_SAMPLES).texels
    return {"best": {r: quadrature.relative_errors(best[r])[r] for r in best},
            "bake": quadrature.relative_errors(baked)}


def image_error(fit: Fit, refs: np.ndarray, scene, views, k: int) -> float:
    """The unbiased squared bias of ``scene``'s renders against the references, two seed
    pairs per view (:func:`mi_envmap.measure.stats.squared_bias`), averaged over ``views``."""
    renders = render_views(fit, scene, views, seeds_of(fit.settings, "eval", k, 2), fit.settings.eval_spp)
    return float(np.mean([stats.squared_bias(renders[i], refs[v]).value for i, v in enumerate(views)]))


def _relative_errors(name: str, errors: dict) -> dict:
    """``name``: the relative RMS error over the sphere; ``name_rest``: outside the
    concentrated cones (the whole sphere where there are none), relative to that region's
    own squared radiance, which a sun does not swamp
    (:meth:`~mi_envmap.measure.projection.LinearQuadrature.relative_errors`)."""
    return {name: errors["total"], f"{name}_rest": errors["rest"]}


def fit_figures(fit: Fit, refs: np.ndarray, loaded, cell: Cell, result: dict, k: int) -> dict:
    """One fit's figures (:data:`FIGURES`), ``loaded`` holding its final texels: image errors
    on the training and held-out views, direction-space errors against the truth and
    against the best map of the grid, the steps to reach the targets, seconds per step."""
    scene, found = loaded
    quadrature, best = best_map(fit, cell.param, cell.resolution)
    s = fit.settings
    later = result["seconds"][1:] or result["seconds"]
    figures = {"image_mse_train": image_error(fit, refs, scene, fit.training, k),
               "image_mse_heldout": image_error(fit, refs, scene, fit.heldout, k),
               **_relative_errors("direction_error_truth", quadrature.relative_errors(result["texels"])),
               "direction_error_bake": quadrature.relative_errors(result["texels"], best["total"])["total"],
               "direction_error_bake_rest": quadrature.relative_errors(result["texels"], best["rest"])["rest"],
               "steps_to_loss": fit_results.first_below(result["losses"], s.target_loss * result["losses"][0]),
               "steps_to_error": fit_results.first_below(result["errors"], s.target_error),
               "seconds_per_step": float(np.median(later))}
    return figures


def results_of(fit: Fit, cells: list, seconds: float) -> dict:
    """The JSON document: the settings, the views, the stated rules, every cell (without
    its texels), the rankings per budget and figure, the texels-needed table."""
    s = fit.settings
    return {"command": "fit", "settings": {**s.as_dict(), "source": fit.spec},
            "views": {"training": fit.training, "heldout": fit.heldout},
            "rules": {"start": "constant: the training references' mean pixel value",
                      "schedule": f"lr * start * ({FLOOR} + {1 - FLOOR} * (1 + cos(pi t / S)) / 2)",
                      "clamp": "texels >= 0 after every step",
                      "preconditioning": "Adam's update (not its gradient, whose scale Adam removes) x texel "
                                         "solid angle / mean valid texel solid angle, then the clamp",
                      "interval": "95 % t interval over the K fits (mi_envmap.measure.stats.pair_values)",
                      "steps_to_loss": f"first step whose training loss is below {s.target_loss:g} x step 1's",
                      "steps_to_error": f"first step after which direction_error_truth_rest is below "
                                        f"{s.target_error:g}",
                      "never": "inf where a fit never reaches it; the cell's value and upper end then inf",
                      "direction_grid": DIRECTION_GRID,
                      "direction_cone_grid": list(DIRECTION_CONE_GRID), "bake_samples": BAKE_SAMPLES,
                      "direction_refine": DIRECTION_REFINE,
                      "best_map": "argmin over texels >= 0 of the quadrature's squared error against the truth "
                                  "(its normal equations, Jacobi-scaled, dense Cholesky, scipy nnls)"},
            "seconds": seconds,
            "cells": [{k: v for k, v in c.items() if k != "maps"} for c in cells],
            "rankings": fit_results.rank_cells(cells, FIGURES),
            "texels_needed": fit_results.texels_needed(cells, s.target_error)}


def latlong_previews(fit: Fit, cells: list) -> dict:
    """Name -> (PREVIEW_ROWS, 2 PREVIEW_ROWS, 3) lat-long texels: the truth, then the
    first fit's recovered map of every cell, each baked into one lat-long grid."""
    previews = {"truth": bake(fit.source, LatLong.name, PREVIEW_ROWS).texels[0]}
    for c in cells:
        previews[c["name"]] = bake(EnvMap(c["param"], c["maps"][0]), LatLong.name, PREVIEW_ROWS).texels[0]
    return previews
