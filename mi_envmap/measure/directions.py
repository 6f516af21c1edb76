"""Direction-space error without noise: a fixed quadrature of |map - source|^2 over the sphere.

A map ``m`` (an :class:`~mi_envmap.maps.envmap.EnvMap` looked up with a filter) against the
exact radiance ``L`` of its source, per unit direction ``w`` (world frame, +Y up)::

    E(R) = integral over R of (1/3) sum_c (m_c(w) - L_c(w))^2 dw       (radiance^2 sr)

over the whole sphere and over its two parts: the *concentrated* directions, inside the
cones of a :class:`~mi_envmap.maps.sources.ConcentratedSource` (suns), and the *rest*.
A sun of 0.5 degrees covers 6e-5 sr at 3e4: random directions either miss it or let it
decide the figure, so here nothing is random and the cones are integrated apart:

* **Grid.** The equal-area octahedral map's ``grid x grid`` cells (each exactly
  ``4 pi / grid^2`` sr, ``EquiArea.texel_solid_angles``), one direction at each cell's
  centre: the midpoint rule. Around a cone the map holds the sun's power in texels far
  brighter than anything else, whose edges the grid cuts: the cells within
  :data:`CAP_TEXELS` of the map's texels of a cone are integrated with ``refine x
  refine`` directions each instead (sub-cells of equal solid angle, since the map is
  equal-area), fewer where that would exceed :data:`REFINE_BUDGET` directions (a map of
  a few texels a face, whose caps cover much of the sphere: its texels are then hundreds
  of cells across, and their edges cost little without it). Of these, the directions
  inside a cone are dropped (the cone's own cells stand for them) and the others share
  the cells' solid angle less the cones'.
* **Cones.** Each cone of half-angle ``alpha`` is cut into ``rings x sectors`` cells of
  equal solid angle (uniform in ``cos theta`` and in azimuth about the axis), one
  direction at each cell's centre, each standing for ``2 pi (1 - cos alpha) /
  (rings sectors)`` sr.

So the nodes and their (positive) weights form **one partition**: every node is in the
concentrated part (a cone's cells) or in the rest (grid directions outside every cone),
never both, and each part's figures are sums of non-negative terms over its own nodes::

    E(concentrated) = C[(m - L)^2]      E(rest) = G_out[(m - L)^2]
    E(total)        = E(concentrated) + E(rest)     (also for solid angle and L^2)

with ``L`` the exact radiance (a ConcentratedSource's smooth part plus its suns). A
sun is counted once, exactly where it is; the rest's solid angle is exactly ``4 pi``
less the cones'. A source without cones has an empty concentrated part (solid angle 0,
reported as None). Every RMS is ``sqrt(E(R) / solid angle of R)``: ``total.rmse`` is the
quantity the Monte Carlo ``aliasing.direction_space_error`` estimates with uniform
directions. Every relative figure is ``sqrt(E(R) / integral over the sphere of L^2)``:
the parts add in quadrature to the total. The heatmap bins the same integrands in a
lat-long view (rows ``h``, columns ``2 h``, ``aliasing.directions_to_latlong_uv``'s
orientation) and shows the RMS error of each bin, NaN where no direction falls.
Directions are evaluated in batches of :data:`BATCH` lanes; sums are float64.

A map file states no cones: :func:`bright_cones` finds them by a stated rule (a cone of
at most :data:`CONCENTRATED_HALF_ANGLE` holding at least :data:`CONCENTRATED_SHARE` of
the power).

Convergence (``tests/measure/test_directions.py``): halving every step (``grid`` and
``cone_grid``; ``refine`` is relative to the grid) from the defaults changes the total and
each part by less than 1 % for builtin:test and builtin:sunsky, every parameterization,
nearest and bilinear. At the defaults a call takes about 1.5 s on 2 cores.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import drjit as dr
import mitsuba as mi
import numpy as np

from .. import param as params
from ..maps.envmap import EnvMap, source_function
from ..errors import InputError, unknown_choice
from ..kernels import SOURCE_FILTERS, index_in_range
from ..param.equiarea import EquiArea
from ..param.latlong import LatLong

__all__ = ["DEFAULT_GRID", "DEFAULT_CONE_GRID", "DEFAULT_REFINE", "CAP_TEXELS", "REFINE_BUDGET", "BATCH",
           "CONCENTRATED_SHARE", "CONCENTRATED_HALF_ANGLE", "CORE_FRACTION", "concentration_rule",
           "RegionError", "QuadratureError", "direction_error", "cone_cells", "bright_cones", "texel_angle"]

#: Equal-area grid cells per side (grid^2 directions, 0.1 degrees apart).
DEFAULT_GRID = 2048
#: Cells of each cone: (rings, sectors).
DEFAULT_CONE_GRID = (256, 512)
#: Grid cells near a cone get refine x refine directions each.
DEFAULT_REFINE = 8
#: Cells within this many of the map's texels of a cone are refined.
CAP_TEXELS = 4.0
#: At most this many refined directions: a map of few, large texels (whose caps cover
#: much of the sphere) has texels far larger than a cell, and gets fewer per cell.
REFINE_BUDGET = 1 << 22
#: Directions evaluated per Dr.Jit launch.
BATCH = 1 << 20
#: A map file's light is concentrated where a cone of at most CONCENTRATED_HALF_ANGLE
#: holds at least this share of its power (bright_cones).
CONCENTRATED_SHARE = 0.10
#: The widest cone of concentrated light, rad (5 degrees: 0.024 sr, 0.19 % of the sphere).
CONCENTRATED_HALF_ANGLE = math.radians(5.0)
#: A concentrated cone's core holds its texels brighter than this fraction of its brightest.
CORE_FRACTION = 0.01


def concentration_rule() -> str:
    """The rule of :func:`bright_cones`, in words, for reports."""
    return (f"a cone of at most {math.degrees(CONCENTRATED_HALF_ANGLE):g} degrees holding at least "
            f"{100 * CONCENTRATED_SHARE:g} % of the map's power (luminance x solid angle); its region the cone of "
            f"its texels brighter than {100 * CORE_FRACTION:g} % of its brightest")


#: Rec. 709 luminance weights.
_LUMINANCE = np.array([0.2126, 0.7152, 0.0722])


@dataclass(frozen=True)
class RegionError:
    """The error over one region of the sphere.

    Attributes
    ----------
    solid_angle : float
        Of the region, sr, in [0, 4 pi]; 0 for an empty region.
    squared_error : float
        ``integral over the region of (1/3) sum_c (m - L)^2 dw``, radiance^2 sr, >= 0.
    squared_radiance : float
        ``integral over the region of (1/3) sum_c L^2 dw``, radiance^2 sr, >= 0.
    sphere_squared_radiance : float
        The same over the whole sphere, the denominator of :attr:`relative`.
    """

    solid_angle: float
    squared_error: float
    squared_radiance: float
    sphere_squared_radiance: float

    @property
    def empty(self) -> bool:
        """Whether the region holds no direction."""
        return self.solid_angle <= 0.0

    @property
    def rmse(self) -> float:
        """RMS error over the region's directions, radiance; NaN for an empty region."""
        return math.sqrt(self.squared_error / self.solid_angle) if not self.empty else math.nan

    @property
    def relative(self) -> float:
        """``sqrt(squared_error / sphere_squared_radiance)``: the region's error relative
        to the whole source's squared radiance, so that the parts add in quadrature to the
        total (``relative_total^2 = relative_concentrated^2 + relative_rest^2``) and a
        region of faint light next to a sun's leak is not divided by its own faintness.
        In [0, 2] for a map whose integral of m^2 does not exceed the source's; NaN for
        an empty region or a black source."""
        if self.empty or self.sphere_squared_radiance <= 0.0:
            return math.nan
        return math.sqrt(self.squared_error / self.sphere_squared_radiance)

    def to_dict(self) -> dict | None:
        """JSON-ready figures; None for an empty region (it has no figures, not 0)."""
        if self.empty:
            return None
        return {"solid_angle": self.solid_angle, "squared_error": self.squared_error,
                "squared_radiance": self.squared_radiance, "rmse": self.rmse, "relative": self.relative}


@dataclass(frozen=True, eq=False)
class QuadratureError:
    """The direction-space error of a map, whole and split.

    Attributes
    ----------
    total, concentrated, rest : RegionError
        The whole sphere; the directions inside the source's cones; the others: one
        partition of the quadrature's nodes, so each is >= 0 and
        ``total = concentrated + rest`` (solid angle, squared error, squared radiance)
        to rounding. A region without directions is empty (``solid_angle`` 0).
    heatmap : numpy.ndarray
        (h, 2h) lat-long view, RMS error per bin (radiance), NaN in empty bins.
    grid : int
        Equal-area cells per side.
    cone_grid : tuple of int
        (rings, sectors) per cone.
    refine : int
        Directions per side of a grid cell near a cone (as used).
    """

    total: RegionError
    concentrated: RegionError
    rest: RegionError
    heatmap: np.ndarray
    grid: int
    cone_grid: tuple[int, int]
    refine: int

    def regions(self) -> dict:
        """Region name -> its :meth:`RegionError.to_dict` (None where empty)."""
        return {name: getattr(self, name).to_dict() for name in ("total", "concentrated", "rest")}

    def to_dict(self) -> dict:
        """JSON-ready figures (the heatmap left out)."""
        return {**self.regions(), "grid": self.grid, "cone_grid": list(self.cone_grid), "refine": self.refine}


def _positive_int(value, what: str) -> int:
    if int(value) != value or value < 1:
        raise InputError(f"{what}: expected a positive integer, got {value!r}")
    return int(value)


def cone_cells(axis, half_angle: float, rings: int, sectors: int) -> tuple[mi.Vector3f, float]:
    """The centres of a cone's ``rings x sectors`` cells of equal solid angle.

    Parameters
    ----------
    axis : sequence of 3 float
        The cone's axis (world frame; normalised here).
    half_angle : float
        In (0, pi), radians.
    rings, sectors : int
        Cells along ``cos theta`` (uniform in ``1 - cos theta``, in float64 so that a
        0.3-degree cone keeps its precision) and around the axis.

    Returns
    -------
    (mi.Vector3f, float)
        ``rings * sectors`` unit directions and the solid angle each stands for, sr.
    """
    if not 0.0 < half_angle < math.pi:
        raise InputError(f"cone half-angle must lie in (0, pi), got {half_angle}")
    versine = 2.0 * math.sin(0.5 * half_angle) ** 2  # 1 - cos(alpha)
    ring = (np.arange(rings) + 0.5) / rings * versine
    phi = (np.arange(sectors) + 0.5) / sectors * (2.0 * math.pi)
    one_minus_cos, phi = (a.ravel() for a in np.meshgrid(ring, phi, indexing="ij"))
    sin_theta = np.sqrt(one_minus_cos * (2.0 - one_minus_cos))
    local = mi.Vector3f(*(mi.Float(c.astype(np.float32)) for c in
                          (sin_theta * np.cos(phi), sin_theta * np.sin(phi), 1.0 - one_minus_cos)))
    frame = mi.Frame3f(dr.normalize(mi.Vector3f(*(float(c) for c in axis))))
    return dr.normalize(frame.to_world(local)), _cone_solid_angle(half_angle) / (rings * sectors)


def _cone_solid_angle(half_angle: float) -> float:
    """2 pi (1 - cos alpha), sr, written without the cancellation of 1 - cos for small alpha."""
    return 4.0 * math.pi * math.sin(0.5 * half_angle) ** 2


def _mean_square(x: mi.Color3f) -> mi.Float:
    """The mean over the channels of the square, in Dr.Jit (evaluated by the caller)."""
    sq = dr.square(x)
    return (sq[0] + sq[1] + sq[2]) / 3.0


class _Accumulator:
    """Weighted sums of the integrands per region (each quadrature node in exactly one),
    and of the error per heatmap bin."""

    def __init__(self, height: int):
        self.height = height
        self.sums = {(region, key): 0.0 for region in ("concentrated", "rest")
                     for key in ("error", "radiance", "solid_angle")}
        self.bins = np.zeros(2 * height * height)       # error integral per bin
        self.bin_solid_angle = np.zeros(2 * height * height)

    def bin_of(self, d: mi.Vector3f) -> mi.UInt32:
        """The lat-long bin of each direction (the lat-long parameterization's uv, which is
        aliasing.directions_to_latlong_uv's), in Dr.Jit: these are millions."""
        _, uv = params.get(LatLong.name).direction_to_map(d)
        width = 2 * self.height
        col = index_in_range(uv.x * width, width)
        row = index_in_range(uv.y * self.height, self.height)
        return row * width + col

    def add(self, region: str, d: mi.Vector3f, looked_up: mi.Color3f, exact: mi.Color3f, weight: np.ndarray):
        """Nodes ``d`` of ``region`` with their weights (sr, >= 0)."""
        squared_error, squared_radiance, bins = _mean_square(looked_up - exact), _mean_square(exact), self.bin_of(d)
        dr.eval(squared_error, squared_radiance, bins)  # one kernel for the three
        error = np.array(squared_error, dtype=np.float64) * weight
        bins = np.array(bins, dtype=np.int64)
        self.sums[region, "error"] += float(np.sum(error))
        self.sums[region, "radiance"] += float(np.sum(np.array(squared_radiance, dtype=np.float64) * weight))
        self.sums[region, "solid_angle"] += float(np.sum(weight))
        self.bins += np.bincount(bins, weights=error, minlength=self.bins.size)
        self.bin_solid_angle += np.bincount(bins, weights=weight, minlength=self.bins.size)

    def region(self, name: str) -> RegionError:
        sphere = self.sums["concentrated", "radiance"] + self.sums["rest", "radiance"]
        return RegionError(self.sums[name, "solid_angle"], self.sums[name, "error"], self.sums[name, "radiance"],
                           sphere)


def _integrate_grid(integrate, env: EnvMap, equiarea, grid: int, cones: list, cell: float) -> np.ndarray:
    """Integrate the equal-area grid's cells (``cell`` sr each) into the ``rest`` region,
    all but those inside a cap around a cone; returns the indices of those (uint32), which
    the caller integrates finer."""
    # caps around the cones, where the map holds a sun's power in texels whose edges
    # the plain grid would cut: (axis, cos of the cap's radius)
    caps = [(_vector(c.axis), math.cos(min(math.pi, c.half_angle + CAP_TEXELS * _map_texel_angle(env, c.axis))))
            for c in cones]
    count = grid * grid
    near = []
    for start in range(0, count, BATCH):
        idx = dr.arange(mi.UInt32, min(BATCH, count - start)) + dr.opaque(mi.UInt32, start)
        d = _grid_directions(equiarea, grid, idx, 1, 0)
        in_cap = np.array(_inside(d, caps), dtype=bool)
        near.append(np.flatnonzero(in_cap) + start)
        integrate("rest", d, np.where(in_cap, 0.0, cell))
    return np.concatenate(near).astype(np.uint32)


def _quadrature_error(acc: _Accumulator, height: int, grid: int, cone_grid: tuple[int, int],
                      refine: int) -> QuadratureError:
    """The accumulated sums as a :class:`QuadratureError` (total = concentrated + rest; the
    heatmap the RMS error per lat-long bin, NaN in a bin no node fell in)."""
    concentrated, rest = acc.region("concentrated"), acc.region("rest")
    total = RegionError(concentrated.solid_angle + rest.solid_angle, concentrated.squared_error + rest.squared_error,
                        concentrated.squared_radiance + rest.squared_radiance, rest.sphere_squared_radiance)
    with np.errstate(invalid="ignore", divide="ignore"):
        heat = np.where(acc.bin_solid_angle > 0, np.sqrt(acc.bins / acc.bin_solid_angle), np.nan)
    return QuadratureError(total=total, concentrated=concentrated, rest=rest,
                           heatmap=heat.reshape(height, 2 * height), grid=grid, cone_grid=cone_grid,
                           refine=refine)


def direction_error(env: EnvMap, source, filter: str = "bilinear", grid: int = DEFAULT_GRID,
                    cone_grid: tuple[int, int] = DEFAULT_CONE_GRID, refine: int = DEFAULT_REFINE,
                    heatmap_height: int = 64, cones=None) -> QuadratureError:
    """The map's error against its source over the sphere, by a fixed quadrature.

    Parameters
    ----------
    env : EnvMap
        The map (its ``to_world`` applies).
    source : ConcentratedSource, EnvMap, mitsuba.Emitter or callable
        The exact radiance (``envmap.source_function``); a ConcentratedSource's cones
        are integrated apart (module docstring). Cones must not overlap.
    filter : {'bilinear', 'nearest'}
        The map's lookup (a mip-mapped lookup needs a footprint, which a direction does
        not have: its finest level is the bilinear lookup).
    grid : int
        Equal-area cells per side, >= 1.
    cone_grid : (int, int)
        (rings, sectors) of each cone, >= 1 each.
    refine : int
        Grid cells near a cone are integrated with ``refine x refine`` directions each,
        fewer where that would exceed :data:`REFINE_BUDGET` directions (the result's
        ``refine`` is the one used).
    heatmap_height : int
        Rows of the lat-long heatmap (2x as many columns), >= 1.
    cones : sequence of Cone, optional
        For a source that is not a ConcentratedSource (a map file): the directions to
        count as concentrated (e.g. :func:`bright_cones`), integrated apart like a
        ConcentratedSource's, with the source's own radiance inside them. Not with a
        ConcentratedSource, whose cones are its own.

    Returns
    -------
    QuadratureError
        The same numbers for every call: no randomness. Every part >= 0 and
        ``concentrated + rest = total`` to rounding (one partition of the nodes).
    """
    if not isinstance(env, EnvMap):
        raise InputError(f"direction_error: expected an EnvMap, got {type(env).__name__}")
    if filter not in SOURCE_FILTERS:
        raise InputError(unknown_choice("direction-space filter", filter, SOURCE_FILTERS)
                         + " (bilinear is the mipmap filter's finest level)")
    grid = _positive_int(grid, "grid")
    rings, sectors = (_positive_int(n, "cone grid") for n in cone_grid)
    refine = _positive_int(refine, "refine")
    height = _positive_int(heatmap_height, "heatmap height")
    cones = cones_of(source, cones)
    exact = source_function(source)
    acc = _Accumulator(height)

    def integrate(region: str, d: mi.Vector3f, weight: np.ndarray) -> None:
        acc.add(region, d, env.eval(d, filter), exact(d), weight)

    refine = visit_nodes(integrate, env, cones, grid, (rings, sectors), refine)
    return _quadrature_error(acc, height, grid, (rings, sectors), refine)


def visit_nodes(visit, env: EnvMap, cones: list, grid: int, cone_grid: tuple[int, int], refine: int) -> int:
    """Every node of :func:`direction_error`'s quadrature, in batches.

    Parameters
    ----------
    visit : callable
        ``visit(region, d, weight)``: ``region`` 'rest' or 'concentrated', ``d``
        (mi.Vector3f) unit world directions, ``weight`` (numpy float64, sr, >= 0) their
        solid angles; each node in exactly one call.
    env : EnvMap
        The map measured: its texel size sets the refined caps around ``cones``.
    cones : list of Cone
        Disjoint (checked by the caller).
    grid, cone_grid, refine : int, (int, int), int
        As :func:`direction_error` takes them, >= 1.

    Returns
    -------
    int
        The ``refine`` used (capped by :data:`REFINE_BUDGET`).
    """
    equiarea = params.get(EquiArea.name)
    cell = 4.0 * math.pi / (grid * grid)  # EquiArea.texel_solid_angles: every cell alike
    near = _integrate_grid(visit, env, equiarea, grid, cones, cell)
    refine = max(1, min(refine, math.isqrt(REFINE_BUDGET // max(near.size, 1))))
    _integrate_caps(visit, equiarea, grid, near, refine, cones, cell)
    for cone in cones:
        d, weight = cone_cells(cone.axis, cone.half_angle, *cone_grid)
        visit("concentrated", d, np.full(dr.width(d), weight))
    return refine


def cones_of(source, cones) -> list:
    """The cones a quadrature integrates apart: a ConcentratedSource's own, else ``cones``
    (None: none); checked disjoint."""
    from ..maps.sources import ConcentratedSource
    if isinstance(source, ConcentratedSource):
        if cones is not None:
            raise InputError("direction_error: a ConcentratedSource brings its own cones; give cones "
                             "only for another source")
        cones = source.cones
    cones = list(cones or [])
    _check_disjoint(cones)
    return cones


def _vector(axis) -> mi.Vector3f:
    return dr.normalize(mi.Vector3f(*(float(c) for c in axis)))


def _inside(d: mi.Vector3f, caps) -> mi.Bool:
    """Whether each direction lies within one of ``caps`` ((axis, cos radius) pairs)."""
    hit = dr.zeros(mi.Bool, dr.width(d))
    for axis, cos_radius in caps:
        hit |= dr.dot(d, axis) >= cos_radius
    return hit


def _integrate_caps(integrate, equiarea, grid: int, near: np.ndarray, refine: int, cones, cell: float) -> None:
    """The grid cells ``near`` a cone, ``refine x refine`` directions each, into the rest:
    the directions inside a cone are left to its own cells, and the others weighted
    alike so that they hold exactly the cells' solid angle less the cones' (the cones lie
    inside the caps), which makes the rest's solid angle exactly 4 pi less theirs."""
    per_cell = refine * refine
    cone_caps = [(_vector(c.axis), math.cos(c.half_angle)) for c in cones]
    lanes = near.size * per_cell
    outside = []
    for start in range(0, lanes, BATCH):
        lane = dr.arange(mi.UInt32, min(BATCH, lanes - start)) + dr.opaque(mi.UInt32, start)
        d = _grid_directions(equiarea, grid, dr.gather(mi.UInt32, mi.UInt32(near), lane // per_cell),
                             refine, lane % per_cell)
        outside.append(~np.array(_inside(d, cone_caps), dtype=bool))
    kept = sum(int(o.sum()) for o in outside)
    if kept == 0:
        return
    weight = (near.size * cell - sum(_cone_solid_angle(c.half_angle) for c in cones)) / kept
    for start, keep in zip(range(0, lanes, BATCH), outside):
        lane = dr.arange(mi.UInt32, keep.size) + dr.opaque(mi.UInt32, start)
        d = _grid_directions(equiarea, grid, dr.gather(mi.UInt32, mi.UInt32(near), lane // per_cell),
                             refine, lane % per_cell)
        integrate("rest", d, np.where(keep, max(weight, 0.0), 0.0))


def _grid_directions(equiarea, grid: int, cell, refine: int, sub) -> mi.Vector3f:
    """Directions of the equal-area grid: cell ``cell`` (row-major), at the centre of its
    sub-cell ``sub`` of ``refine x refine`` (uniform in uv, so of equal solid angle)."""
    u = (mi.Float(cell % grid) + (mi.Float(sub % refine) + 0.5) / refine) / grid
    v = (mi.Float(cell // grid) + (mi.Float(sub // refine) + 0.5) / refine) / grid
    return equiarea.map_to_direction(dr.zeros(mi.UInt32, dr.width(cell)), mi.Point2f(u, v))


def texel_angle(param, resolution: int, direction) -> float:
    """The texel edge of a map at a direction of its own frame: the square root of the
    solid angle of the texel there.

    Parameters
    ----------
    param : str or Parameterization
    resolution : int
        The map's N.
    direction : sequence of 3 float
        Any non-zero vector (normalised here), in the map's frame.

    Returns
    -------
    float
        Radians, > 0.
    """
    p = params.get(param) if isinstance(param, str) else param
    face, uv = p.direction_to_map(dr.normalize(mi.Vector3f(*(float(c) for c in direction))))
    h, w = p.face_shape(resolution)
    return math.sqrt(float(p.jacobian(face, uv)[0]) / (h * w))


def _map_texel_angle(env: EnvMap, axis) -> float:
    """:func:`texel_angle` of ``env`` at a world direction."""
    return texel_angle(env.param, env.resolution, env.to_world.inverse() @ mi.ScalarVector3f(*(float(c) for c in axis)))


def _check_disjoint(cones) -> None:
    """InputError where two cones overlap (their directions would count twice)."""
    for i, a in enumerate(cones):
        for b in cones[i + 1:]:
            u, v = (np.asarray(c.axis, dtype=np.float64) / np.linalg.norm(c.axis) for c in (a, b))
            if math.acos(float(np.clip(u @ v, -1.0, 1.0))) < a.half_angle + b.half_angle:
                raise InputError("direction_error: two cones of the source overlap; merge them into one")


def bright_cones(env: EnvMap, share: float = CONCENTRATED_SHARE,
                 max_half_angle: float = CONCENTRATED_HALF_ANGLE) -> list:
    """The concentrated light of a map file (suns, lamps) as cones, for a source that
    does not state its own (a :class:`~mi_envmap.maps.sources.ConcentratedSource` does).

    **The rule.** Light is concentrated where a cone of half-angle at most
    ``max_half_angle`` holds at least ``share`` of the map's power (Rec. 709 luminance
    times solid angle, over the sphere). Such a cone's region is its *core*: about the
    power centroid of the cone's texels, the smallest cone that holds every one of them
    brighter than :data:`CORE_FRACTION` of the brightest, reaching half a texel diagonal
    past the farthest (at most ``max_half_angle``). A sky, an overcast sky, a window or a
    soft box wider than the cone, a city of many lamps none of which holds the share:
    none. Candidates are centred on the brightest texels in turn (each at least
    ``max_half_angle`` from those tried); a candidate that would overlap a core already
    found is left to it.

    Parameters
    ----------
    env : EnvMap
        The map (its ``to_world`` applies).
    share : float
        In (0, 1].
    max_half_angle : float
        In (0, pi / 2), radians.

    Returns
    -------
    list of Cone
        World frame, disjoint; each cone's radiance is the map's inside it, 0 outside.
        Empty for a map without concentrated light.
    """
    from scipy.spatial import cKDTree

    if not 0.0 < share <= 1.0:
        raise InputError(f"bright_cones: the share of the power must lie in (0, 1], got {share}")
    if not 0.0 < max_half_angle < 0.5 * math.pi:
        raise InputError(f"bright_cones: the largest half-angle must lie in (0, pi/2), got {max_half_angle}")
    d, luminance, omega = _texel_directions(env)
    power = luminance * omega
    total = float(power.sum())
    if not total > 0:
        return []
    tree = cKDTree(d)
    chord = 2.0 * math.sin(0.5 * max_half_angle)
    enough = share * total
    tried = np.zeros(luminance.size, dtype=bool)
    cores: list[tuple[np.ndarray, float]] = []
    for seed in np.argsort(-luminance, kind="stable"):
        # no cone whose brightest untried texel is this one can hold the share
        if luminance[seed] * _cone_solid_angle(max_half_angle + float(np.sqrt(omega.max()))) < enough:
            break
        if tried[seed]:
            continue
        around = np.asarray(tree.query_ball_point(d[seed], chord), dtype=np.int64)
        tried[around] = True
        axis = _unit(power[around] @ d[around])
        inside = np.asarray(tree.query_ball_point(axis, chord), dtype=np.int64)
        if power[inside].sum() < enough:
            continue
        core = _core(d[inside], luminance[inside], omega[inside], power[inside], max_half_angle)
        if all(_angle(core[0], a) >= core[1] + alpha for a, alpha in cores):
            cores.append(core)
    return [_map_cone(env, axis, alpha) for axis, alpha in cores]


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    return math.acos(float(np.clip(a @ b, -1.0, 1.0)))


def _core(d, luminance, omega, power, max_half_angle: float) -> tuple[np.ndarray, float]:
    """(axis, half-angle) of the core of a concentrated cone's texels (:func:`bright_cones`)."""
    bright = luminance >= CORE_FRACTION * luminance.max()
    axis = _unit(power[bright] @ d[bright])
    reach = np.arccos(np.clip(d[bright] @ axis, -1.0, 1.0)) + np.sqrt(omega[bright]) / math.sqrt(2.0)
    return axis, min(float(reach.max()), max_half_angle)


def _texel_directions(env: EnvMap) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The map's texels of positive solid angle: (n, 3) world directions of their
    centres, (n,) Rec. 709 luminance (>= 0), (n,) solid angle (sr)."""
    p, n = env.param, env.resolution
    omega = p.texel_solid_angles(n)
    face, row, col = np.nonzero(omega > 0)
    h, w = p.face_shape(n)
    local = p.map_to_direction(mi.UInt32(face.astype(np.uint32)),
                               mi.Point2f(((col + 0.5) / w).astype(np.float32), ((row + 0.5) / h).astype(np.float32)))
    d = np.array(mi.Transform4f(env.to_world) @ local, dtype=np.float64).T
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    luminance = np.maximum(env.texels[face, row, col].astype(np.float64) @ _LUMINANCE, 0.0)
    return d, luminance, omega[face, row, col]


def _map_cone(env: EnvMap, axis: np.ndarray, half_angle: float):
    """A Cone whose radiance is the map's inside it."""
    from ..maps.sources import Cone

    unit = mi.Vector3f(*(float(c) for c in axis))
    cos_half = math.cos(half_angle)

    def radiance(d: mi.Vector3f) -> mi.Color3f:
        return dr.select(dr.dot(d, unit) >= cos_half, env.eval(d, "bilinear"), 0.0)

    return Cone(tuple(float(c) for c in axis), half_angle, radiance)
