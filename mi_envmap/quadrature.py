"""Direction-space error without noise: a fixed quadrature of |map - source|^2 over the sphere.

A map ``m`` (an :class:`~mi_envmap.envmap.EnvMap` looked up with a filter) against the
exact radiance ``L`` of its source, per unit direction ``w`` (world frame, +Y up)::

    E(R) = integral over R of (1/3) sum_c (m_c(w) - L_c(w))^2 dw       (radiance^2 sr)

over the whole sphere and over its two parts: the *concentrated* directions, inside the
cones of a :class:`~mi_envmap.sources.ConcentratedSource` (suns), and the *rest*.
A sun of 0.5 degrees covers 6e-5 sr at 3e4: random directions either miss it or let it
decide the figure, so here nothing is random and the cones are integrated apart:

* **Grid.** The equal-area octahedral map's ``grid x grid`` cells (each exactly
  ``4 pi / grid^2`` sr, ``EquiArea.texel_solid_angles``), one direction at each cell's
  centre: the midpoint rule. It integrates the *smooth* part ``s`` of the source
  everywhere, cones included, so its integrand has no edge at a cone's rim. Around a
  cone the map holds the sun's power in texels far brighter than anything else, whose
  edges the grid cuts: the cells within :data:`CAP_TEXELS` of the map's texels of a
  cone are integrated with ``refine x refine`` directions each instead (sub-cells of
  equal solid angle, since the map is equal-area), so that their edges cost no more
  than the others'; fewer where that would exceed :data:`REFINE_BUDGET` directions
  (a map of a few texels a face, whose caps cover much of the sphere: its texels are
  then hundreds of cells across, and their edges cost little without it).
* **Cones.** Each cone of half-angle ``alpha`` is cut into ``rings x sectors`` cells of
  equal solid angle (uniform in ``cos theta`` and in azimuth about the axis), one
  direction at each cell's centre, each standing for ``2 pi (1 - cos alpha) /
  (rings sectors)`` sr. There the exact radiance ``L`` (smooth part plus sun) is known.

Then, with ``G[f]`` the grid sum and ``C[f]`` the sum over the cones' cells::

    E(concentrated) = C[(m - L)^2]
    E(rest)         = G[(m - s)^2] - C[(m - s)^2]
    E(total)        = E(concentrated) + E(rest)

so a sun is counted once, exactly where it is. A source without cones (a map file, an
emitter) has only the grid term. The same for ``integral L^2``, the denominator of the
relative figure. Every RMS is ``sqrt(E(R) / solid angle of R)``: ``total.rmse`` is the
quantity the Monte Carlo ``aliasing.direction_space_error`` estimates with uniform
directions. The heatmap bins the same integrands in a lat-long view (rows ``h``,
columns ``2 h``, ``aliasing.directions_to_latlong_uv``'s orientation) and shows the RMS
error of each bin, NaN where no grid direction falls. Directions are evaluated in
batches of :data:`BATCH` lanes; sums are float64.

Convergence (``tests/test_quadrature.py``): halving every step (``grid`` and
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

from . import param as params
from .envmap import EnvMap, source_function
from .errors import InputError
from .kernels import index_in_range
from .param.equiarea import EquiArea
from .param.latlong import LatLong

__all__ = ["DEFAULT_GRID", "DEFAULT_CONE_GRID", "DEFAULT_REFINE", "CAP_TEXELS", "REFINE_BUDGET", "BATCH",
           "BRIGHT_MULTIPLE",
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
#: A map file's texel is concentrated light where its luminance exceeds this multiple of
#: the median luminance of the map's lit texels (weighted by solid angle).
BRIGHT_MULTIPLE = 100.0
#: Bright texels whose centres lie closer than this many texel edges are one source.
BRIGHT_NEIGHBOUR = 1.5
#: Rec. 709 luminance weights.
_LUMINANCE = np.array([0.2126, 0.7152, 0.0722])


@dataclass(frozen=True)
class RegionError:
    """The error over one region of the sphere.

    Attributes
    ----------
    solid_angle : float
        Of the region, sr, in [0, 4 pi].
    squared_error : float
        ``integral over the region of (1/3) sum_c (m - L)^2 dw``, radiance^2 sr, >= 0 up
        to the quadrature's error.
    squared_radiance : float
        ``integral over the region of (1/3) sum_c L^2 dw``, radiance^2 sr.
    """

    solid_angle: float
    squared_error: float
    squared_radiance: float

    @property
    def rmse(self) -> float:
        """RMS error over the region's directions, radiance; NaN for an empty region."""
        return math.sqrt(max(self.squared_error, 0.0) / self.solid_angle) if self.solid_angle > 0 else math.nan

    @property
    def relative(self) -> float:
        """``sqrt(squared_error / squared_radiance)``, dimensionless; NaN where the source is black."""
        return (math.sqrt(max(self.squared_error, 0.0) / self.squared_radiance)
                if self.squared_radiance > 0 else math.nan)

    def to_dict(self) -> dict:
        return {"solid_angle": self.solid_angle, "squared_error": self.squared_error,
                "squared_radiance": self.squared_radiance, "rmse": self.rmse, "relative": self.relative}


@dataclass(frozen=True, eq=False)
class QuadratureError:
    """The direction-space error of a map, whole and split.

    Attributes
    ----------
    total, concentrated, rest : RegionError
        The whole sphere; the directions inside the source's cones; the others.
        ``total.squared_error = concentrated.squared_error + rest.squared_error``.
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

    def to_dict(self) -> dict:
        """JSON-ready figures (the heatmap left out)."""
        return {"total": self.total.to_dict(), "concentrated": self.concentrated.to_dict(),
                "rest": self.rest.to_dict(), "grid": self.grid, "cone_grid": list(self.cone_grid),
                "refine": self.refine}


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


def _mean_square(x: mi.Color3f) -> np.ndarray:
    sq = dr.square(x)
    return np.array((sq[0] + sq[1] + sq[2]) / 3.0, dtype=np.float64)


class _Accumulator:
    """Weighted sums of the integrands, whole and per heatmap bin."""

    def __init__(self, height: int):
        self.height = height
        self.sums = {"error_smooth": 0.0, "radiance_smooth": 0.0, "error_full": 0.0, "radiance_full": 0.0}
        self.bins = np.zeros(2 * height * height)       # error integral per bin
        self.bin_solid_angle = np.zeros(2 * height * height)

    def bin_of(self, d: mi.Vector3f) -> np.ndarray:
        """The lat-long bin of each direction (the lat-long parameterization's uv, which is
        aliasing.directions_to_latlong_uv's), in Dr.Jit: these are millions."""
        _, uv = params.get(LatLong.name).direction_to_map(d)
        width = 2 * self.height
        col = index_in_range(uv.x * width, width)
        row = index_in_range(uv.y * self.height, self.height)
        return np.array(row * width + col, dtype=np.int64)

    def add(self, key: str, values: np.ndarray, weight, bins: np.ndarray | None = None, sign: float = 1.0):
        self.sums[key] += sign * float(np.sum(values * weight))
        if bins is not None:
            self.bins += sign * np.bincount(bins, weights=values * weight, minlength=self.bins.size)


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
        The same numbers for every call: no randomness.
    """
    from .sources import ConcentratedSource
    if not isinstance(env, EnvMap):
        raise InputError(f"direction_error: expected an EnvMap, got {type(env).__name__}")
    if filter not in ("nearest", "bilinear"):
        raise InputError(f"unknown direction-space filter {filter!r}; choose nearest or bilinear "
                         "(bilinear is the mipmap filter's finest level)")
    grid = _positive_int(grid, "grid")
    rings, sectors = (_positive_int(n, "cone grid") for n in cone_grid)
    refine = _positive_int(refine, "refine")
    height = _positive_int(heatmap_height, "heatmap height")
    concentrated = isinstance(source, ConcentratedSource)
    if concentrated and cones is not None:
        raise InputError("direction_error: a ConcentratedSource brings its own cones; give cones "
                         "only for another source")
    cones = list(source.cones) if concentrated else list(cones or [])
    smooth = source_function(source.smooth if concentrated else source)
    full = source_function(source)
    _check_disjoint(cones)
    acc = _Accumulator(height)
    # caps around the cones, where the map holds a sun's power in texels whose edges
    # the plain grid would cut: (unit axis, cos of the cap's radius)
    caps = [(np.asarray(c.axis, dtype=np.float64) / np.linalg.norm(c.axis),
             math.cos(min(math.pi, c.half_angle + CAP_TEXELS * _map_texel_angle(env, c.axis)))) for c in cones]

    def integrate(d: mi.Vector3f, weight: np.ndarray, keep: np.ndarray | None = None) -> None:
        looked_up, radiance = env.eval(d, filter), smooth(d)
        dr.eval(looked_up, radiance)
        weight = weight if keep is None else weight * keep
        bins = acc.bin_of(d)
        acc.add("error_smooth", _mean_square(looked_up - radiance), weight, bins)
        acc.add("radiance_smooth", _mean_square(radiance), weight)
        acc.bin_solid_angle += np.bincount(bins, weights=weight, minlength=acc.bins.size)

    equiarea = params.get(EquiArea.name)
    cell = 4.0 * math.pi / (grid * grid)  # EquiArea.texel_solid_angles: every cell alike
    count = grid * grid
    near = []  # indices of the cells near a cone, integrated finer below
    for start in range(0, count, BATCH):
        idx = dr.arange(mi.UInt32, min(BATCH, count - start)) + dr.opaque(mi.UInt32, start)
        d = _grid_directions(equiarea, grid, idx, 1, 0)
        in_cap = dr.zeros(mi.Bool, dr.width(idx))
        for axis, cos_radius in caps:
            in_cap |= dr.dot(d, mi.Vector3f(*(float(c) for c in axis))) >= cos_radius
        in_cap = np.array(in_cap, dtype=bool)
        near.append(np.flatnonzero(in_cap) + start)
        integrate(d, np.full(in_cap.size, cell), ~in_cap)
    near = np.concatenate(near).astype(np.uint32)
    refine = max(1, min(refine, math.isqrt(REFINE_BUDGET // max(near.size, 1))))
    per_cell = refine * refine
    for start in range(0, near.size * per_cell, BATCH):
        lane = dr.arange(mi.UInt32, min(BATCH, near.size * per_cell - start)) + dr.opaque(mi.UInt32, start)
        idx = dr.gather(mi.UInt32, mi.UInt32(near), lane // per_cell)
        d = _grid_directions(equiarea, grid, idx, refine, lane % per_cell)
        integrate(d, np.full(dr.width(lane), cell / per_cell))

    cone_solid_angle = 0.0
    for cone in cones:
        d, weight = cone_cells(cone.axis, cone.half_angle, rings, sectors)
        looked_up, exact, radiance = env.eval(d, filter), full(d), smooth(d)
        dr.eval(looked_up, exact, radiance)
        bins = acc.bin_of(d)
        acc.add("error_full", _mean_square(looked_up - exact), weight, bins)
        acc.add("radiance_full", _mean_square(exact), weight)
        acc.add("error_smooth", _mean_square(looked_up - radiance), weight, bins, sign=-1.0)
        acc.add("radiance_smooth", _mean_square(radiance), weight, sign=-1.0)
        cone_solid_angle += _cone_solid_angle(cone.half_angle)

    s = acc.sums
    concentrated = RegionError(cone_solid_angle, s["error_full"], s["radiance_full"])
    rest = RegionError(4.0 * math.pi - cone_solid_angle, s["error_smooth"], s["radiance_smooth"])
    total = RegionError(4.0 * math.pi, concentrated.squared_error + rest.squared_error,
                        concentrated.squared_radiance + rest.squared_radiance)
    with np.errstate(invalid="ignore", divide="ignore"):
        # a bin's grid and cone sums of the smooth error cancel up to the quadrature's
        # error: a bin with (almost) none left reads 0, not the root of a tiny negative
        heat = np.where(acc.bin_solid_angle > 0,
                        np.sqrt(np.maximum(acc.bins, 0.0) / acc.bin_solid_angle), np.nan)
    return QuadratureError(total=total, concentrated=concentrated, rest=rest,
                           heatmap=heat.reshape(height, 2 * height), grid=grid, cone_grid=(rings, sectors),
                           refine=refine)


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


def bright_cones(env: EnvMap, multiple: float = BRIGHT_MULTIPLE) -> list:
    """The concentrated light of a map file (suns, lamps) as cones, for a source that
    does not state its own (a :class:`~mi_envmap.sources.ConcentratedSource` does).

    A texel is bright where its Rec. 709 luminance exceeds ``multiple`` times the median
    luminance of the map's lit (non-black) texels, weighted by texel solid angle: half
    of the lit sphere is darker. (A sky over a black ground is judged by the sky.) Bright texels whose centres lie within :data:`BRIGHT_NEIGHBOUR`
    texel edges of each other are one source: its cone's axis is the mean of their
    centres weighted by luminance times solid angle, its half-angle reaches past the
    farthest of them by half a texel diagonal. Cones that overlap are merged; a group
    wider than a hemisphere is no concentrated light and is left out.

    Parameters
    ----------
    env : EnvMap
        The map (its ``to_world`` applies).
    multiple : float
        > 0.

    Returns
    -------
    list of Cone
        World frame; each cone's radiance is the map's inside it, 0 outside. Empty for
        a map without concentrated light.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    if not multiple > 0:
        raise InputError(f"bright_cones: the multiple must be positive, got {multiple}")
    p, n = env.param, env.resolution
    omega = p.texel_solid_angles(n)
    luminance = env.texels.astype(np.float64) @ _LUMINANCE
    lit = (omega > 0) & (luminance > 0)
    if not lit.any():
        return []
    order = np.argsort(luminance[lit], kind="stable")
    cumulative = np.cumsum(omega[lit][order])
    median = luminance[lit][order][np.searchsorted(cumulative, 0.5 * cumulative[-1])]
    face, row, col = np.nonzero(lit & (luminance > multiple * median))
    if face.size == 0:
        return []
    h, w = p.face_shape(n)
    local = p.map_to_direction(mi.UInt32(face.astype(np.uint32)),
                               mi.Point2f(((col + 0.5) / w).astype(np.float32), ((row + 0.5) / h).astype(np.float32)))
    d = np.array(mi.Transform4f(env.to_world) @ local, dtype=np.float64).T
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    edge = np.sqrt(omega[face, row, col])
    power = luminance[face, row, col] * omega[face, row, col]
    near = cKDTree(d).query_pairs(BRIGHT_NEIGHBOUR * float(edge.max()), output_type="ndarray")
    if near.size:
        chord = np.linalg.norm(d[near[:, 0]] - d[near[:, 1]], axis=1)
        near = near[chord < BRIGHT_NEIGHBOUR * np.maximum(edge[near[:, 0]], edge[near[:, 1]])]
    graph = coo_matrix((np.ones(len(near)), (near[:, 0], near[:, 1])), shape=(len(d), len(d))) \
        if near.size else coo_matrix((len(d), len(d)))
    count, label = connected_components(graph, directed=False)
    axes = np.stack([np.bincount(label, weights=power * d[:, k], minlength=count) for k in range(3)], axis=1)
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    reach = np.arccos(np.clip(np.sum(d * axes[label], axis=1), -1.0, 1.0)) + edge / math.sqrt(2.0)
    half = np.zeros(count)
    np.maximum.at(half, label, reach)
    groups = list(zip(axes, half.tolist(), np.bincount(label, weights=power, minlength=count).tolist()))
    return [_map_cone(env, axis, angle) for axis, angle, _ in _merge_overlapping(groups) if angle < 0.5 * math.pi]


def _merge_overlapping(groups: list) -> list:
    """(axis, half-angle, power) cones, overlapping ones merged into one that holds both
    (axis the power-weighted mean), until none overlap."""
    groups = list(groups)
    merged = True
    while merged:
        merged = False
        for i, (a, alpha, pa) in enumerate(groups):
            for j in range(i + 1, len(groups)):
                b, beta, pb = groups[j]
                if math.acos(float(np.clip(a @ b, -1.0, 1.0))) < alpha + beta:
                    axis = pa * a + pb * b
                    axis = axis / np.linalg.norm(axis) if np.linalg.norm(axis) > 0 else a
                    reach = max(math.acos(float(np.clip(axis @ a, -1.0, 1.0))) + alpha,
                                math.acos(float(np.clip(axis @ b, -1.0, 1.0))) + beta)
                    groups[i] = (axis, min(reach, math.pi), pa + pb)
                    del groups[j]
                    merged = True
                    break
            if merged:
                break
    return groups


def _map_cone(env: EnvMap, axis: np.ndarray, half_angle: float):
    """A Cone whose radiance is the map's inside it."""
    from .sources import Cone

    unit = mi.Vector3f(*(float(c) for c in axis))
    cos_half = math.cos(half_angle)

    def radiance(d: mi.Vector3f) -> mi.Color3f:
        return dr.select(dr.dot(d, unit) >= cos_half, env.eval(d, "bilinear"), 0.0)

    return Cone(tuple(float(c) for c in axis), half_angle, radiance)
