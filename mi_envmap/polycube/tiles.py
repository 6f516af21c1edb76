"""The packed polycube texture: one T x T tile per surface square, lookups and baking.

Texel (j, i) of tile q covers s in [i, i+1] / T, t in [j, j+1] / T of square q (rows
along t). The tiles sit in one image on a grid of ``columns`` x ``rows`` tiles (tile q
at row q // columns, column q % columns), with no gutter; the grid is the one with the
fewest empty slots (:func:`tile_grid`).

Lookups (Dr.Jit, whole-array) read an internal copy of every tile of every mip level
padded by one texel:

* seamless (default): each border texel is the neighbour square's texel at the same
  distance beyond the shared edge (the neighbour unfolded into the tile's plane,
  ``Surface.across``), and each border corner is ``4 M - A - B - C``: A the tile's own
  corner texel, B and C the two border texels next to it, M the mean of the corner
  texels of all squares around that grid vertex. Bilinear lookups are then continuous
  across every edge and at every vertex, whatever its number of squares (3 squares:
  the cube map's mean of three; 4: the diagonal square's texel);
* ``seamless=False``: each tile padded with copies of its own border (every tile
  filtered alone, clamped at its edges): the negative control.

Mip level l halves T (down to 1): each texel the mean of the 2 x 2 texels below it
(squares are flat, texels of one square have equal areas).

Baking (:func:`bake`): each texel the mean of a function over ``samples``² stratum
centres of its area on the polycube, each carried back to the mesh by the inverse map:
within the octant (see ``surface``) on each side of the square, the points that
project onto a polycube point x form a segment from x (towards
``surface.preimage_end``); the mesh triangle whose image (the interpolation of its
vertices' polycube points) that segment meets holds the mesh point (barycentrics of the
hit).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Callable

import drjit as dr
import mitsuba as mi
import numpy as np

from ..maps import spectra
from ..maps.differentiable import by_identity, mip_storage_matrix, with_derivative
from ..errors import InputError, unknown_choice
from ..kernels import FILTERS, index_in_range, mip_levels
from .surface import CORNERS, Surface, preimage_end

__all__ = ["tile_grid", "pack_tiles", "pad_tiles", "mip_chain", "PackedTexture", "BakeReport",
           "inverse_map", "stratum_points", "bake", "edge_points", "edge_jumps"]


def tile_grid(count: int) -> tuple[int, int]:
    """(columns, rows) for ``count`` tiles: the fewest empty slots, then the squarest."""
    best = None
    for columns in range(1, count + 1):
        rows = -(-count // columns)
        key = (rows * columns - count, abs(math.log(columns / rows)))
        if best is None or key < best[0]:
            best = (key, (columns, rows))
        if columns > 4 * math.isqrt(count) + 4:
            break
    return best[1]


def pack_tiles(tiles: np.ndarray) -> np.ndarray:
    """Tiles (n, T, T, ...) packed into one image (rows T, columns T of
    :func:`tile_grid`; tile q at row q // columns, column q % columns), float32; empty
    slots 0."""
    n, size = tiles.shape[:2]
    columns, rows = tile_grid(n)
    slots = np.zeros((rows * columns,) + tiles.shape[1:], dtype=np.float32)
    slots[:n] = tiles
    return slots.reshape((rows, columns) + tiles.shape[1:]).swapaxes(1, 2).reshape(
        (rows * size, columns * size) + tiles.shape[3:])


def _texel(st: np.ndarray, size: int) -> np.ndarray:
    return np.clip(np.floor(st * size).astype(np.int64), 0, size - 1)


def pad_tiles(surface: Surface, tiles: np.ndarray, seamless: bool = True) -> np.ndarray:
    """Tiles (n, T, T, 3) -> padded tiles (n, T + 2, T + 2, 3) (module docstring)."""
    n, size = tiles.shape[:2]
    if not seamless:
        return np.pad(tiles, ((0, 0), (1, 1), (1, 1), (0, 0)), mode="edge")
    out = np.pad(tiles, ((0, 0), (1, 1), (1, 1), (0, 0)))
    ring = np.arange(1, size + 1)
    rows = np.concatenate([np.zeros(size, int), np.full(size, size + 1), ring, ring])
    cols = np.concatenate([ring, ring, np.zeros(size, int), np.full(size, size + 1)])
    xy = np.stack([(cols - 0.5) / size, (rows - 0.5) / size], axis=1)
    sq = np.repeat(np.arange(n), len(rows))
    q, st = surface.across(sq, np.tile(xy, (n, 1)))
    tex = _texel(st, size)
    out[sq, np.tile(rows, n), np.tile(cols, n)] = tiles[q, tex[:, 1], tex[:, 0]]
    # corners: continuity at the vertex for any number of squares around it
    ci = CORNERS * (size - 1)                              # own corner texel (i, j)
    own = tiles[:, ci[:, 1], ci[:, 0]]                     # (n, 4, 3)
    count = np.bincount(surface.corner_vertex.ravel(), minlength=len(surface.lattice))
    total = np.zeros((len(surface.lattice), tiles.shape[-1]))
    np.add.at(total, surface.corner_vertex.ravel(), own.reshape(-1, tiles.shape[-1]))
    mean = total / count[:, None]
    for c, (ci_s, ci_t) in enumerate(CORNERS):
        pr, pc = ci_t * (size + 1), ci_s * (size + 1)      # padded corner
        ir, ic = 1 + ci_t * (size - 1), 1 + ci_s * (size - 1)
        out[:, pr, pc] = (4.0 * mean[surface.corner_vertex[:, c]] - out[:, ir, ic]
                          - out[:, ir, pc] - out[:, pr, ic])
    return out


def downsample_tiles(tiles: np.ndarray) -> np.ndarray:
    """One mip level up: (n, T, T, C) -> (n, T/2, T/2, C), each texel the 2 x 2 mean below."""
    n, size = tiles.shape[:2]
    return tiles.reshape(n, size // 2, 2, size // 2, 2, -1).mean(axis=(2, 4))


def mip_chain(tiles: np.ndarray) -> list[np.ndarray]:
    """Levels finest first: each the 2 x 2 mean of the level below, down to T = 1."""
    levels = [tiles]
    while levels[-1].shape[1] > 1:
        levels.append(downsample_tiles(levels[-1]).astype(np.float32))
    return levels


class PackedTexture:
    """Texels of every square of a polycube, with Dr.Jit lookups.

    Parameters
    ----------
    surface : Surface
    tiles : numpy.ndarray
        (n, T, T, 3) linear RGB, n = ``surface.count``, T a power of two.
    seamless : bool
        Border filling of the padded copies (module docstring).
    coefficients : numpy.ndarray, optional
        Spectral variants: the same tiles as plugins store them, (n, T, T, 4) coefficients
        and scales (:func:`mi_envmap.maps.spectra.stored`; by default those of ``tiles``),
        padded and mip-mapped as the RGB tiles are (linear in them, as their derivative:
        the corners and coarser levels mix coefficients and scales), read by spectral
        lookups.
    """

    def __init__(self, surface: Surface, tiles: np.ndarray, seamless: bool = True, coefficients=None):
        tiles = np.ascontiguousarray(tiles, dtype=np.float32)
        if tiles.ndim != 4 or tiles.shape[0] != surface.count or tiles.shape[1] != tiles.shape[2]:
            raise InputError(f"polycube texture: tiles must have shape ({surface.count}, T, T, C), "
                             f"got {tiles.shape}")
        size = tiles.shape[1]
        if size < 1 or size & (size - 1):
            raise InputError(f"polycube texture: the tile size must be a power of two, got {size}")
        self.surface = surface
        self.tiles = tiles
        self.seamless = seamless
        self.levels = mip_chain(tiles)
        padded = [pad_tiles(surface, level, seamless) for level in self.levels]
        self._sizes = [level.shape[1] for level in self.levels]
        offsets = np.cumsum([0] + [p.size // p.shape[-1] for p in padded])[:-1]
        self._offsets = [int(o) for o in offsets]
        self._data = mi.Float(np.concatenate([p.ravel() for p in padded]))
        # spectral variants: envmap's upsampling coefficients of the same tiles, padded alike
        self._coefficients = None
        if mi.is_spectral:
            stored = spectra.stored(tiles) if coefficients is None else coefficients
            self._coefficients = mi.Float(np.concatenate(
                [pad_tiles(surface, level, seamless).ravel() for level in mip_chain(stored)]))
        self._tab_offset = mi.UInt32(offsets.astype(np.uint32))
        self._tab_size = mi.UInt32(np.array(self._sizes, dtype=np.uint32))

    def attach(self, tensor: "mi.TensorXf") -> None:
        """Make lookups differentiable in ``tensor``, the tiles a plugin exposes (equal in
        value to ``tiles``, (n, T, T, 3), or in spectral variants to their coefficients and
        scales, (n, T, T, 4), which spectral lookups read): gradients flow through every
        filter, border texel and mip level into it (see
        :mod:`mi_envmap.maps.differentiable`)."""
        shapes = [level.shape[:3] for level in self.levels]
        pad = functools.partial(pad_tiles, self.surface, seamless=self.seamless)
        key = ("polycube", by_identity(self.surface), self.seamless, tuple(shapes))
        matrix = lambda: mip_storage_matrix(shapes, pad, downsample_tiles)  # noqa: E731
        if mi.is_spectral:
            self._coefficients = with_derivative(self._coefficients, tensor, key, matrix)
        else:
            self._data = with_derivative(self._data, tensor, key, matrix)

    @property
    def tile_size(self) -> int:
        return self._sizes[0]

    @property
    def texel_count(self) -> int:
        """Texels of level 0 (tiles only; the packing grid's empty slots excluded)."""
        return int(self.tiles.shape[0] * self.tile_size ** 2)

    def image(self) -> np.ndarray:
        """The tiles packed into one image (:func:`pack_tiles`)."""
        return pack_tiles(self.tiles)

    @staticmethod
    def tiles_from_image(image: np.ndarray, count: int) -> np.ndarray:
        """Inverse of :meth:`image`: (count, T, T, C) tiles of a packed image."""
        columns, rows = tile_grid(count)
        h, w = image.shape[:2]
        if h % rows or w % columns or h // rows != w // columns:
            raise InputError(f"polycube texture: a {w} x {h} image does not hold {count} square "
                             f"tiles on a {columns} x {rows} grid")
        size = h // rows
        grid = image.reshape(rows, size, columns, size, -1).transpose(0, 2, 1, 3, 4)
        return np.ascontiguousarray(grid.reshape(rows * columns, size, size, -1)[:count])

    # -------------------------------------------------------------- lookups
    def _dims(self, level):
        if isinstance(level, int):
            return self._sizes[level], self._offsets[level]
        return dr.gather(mi.UInt32, self._tab_size, level), dr.gather(mi.UInt32, self._tab_offset, level)

    def _nearest(self, square, st, level=0, wavelengths=None):
        size, offset = self._dims(level)
        p = size + 2
        x = index_in_range(st.x * size, size) + 1
        y = index_in_range(st.y * size, size) + 1
        index = offset + (square * p + y) * p + x
        if wavelengths is not None:
            return spectra.upsampled_spectrum(self._coefficients, [index], [mi.Float(1.0)], wavelengths)
        return dr.gather(mi.Color3f, self._data, index)

    def _bilinear(self, square, st, level=0, wavelengths=None):
        size, offset = self._dims(level)
        p = size + 2
        fx, fy = st.x * size + 0.5, st.y * size + 0.5
        x0 = dr.clip(dr.floor(fx), 0.0, mi.Float(size))
        y0 = dr.clip(dr.floor(fy), 0.0, mi.Float(size))
        ax, ay = fx - x0, fy - y0
        i00 = offset + (square * p + index_in_range(y0, size + 1)) * p + index_in_range(x0, size + 1)
        if wavelengths is not None:
            return spectra.upsampled_spectrum(
                self._coefficients, [i00, i00 + 1, i00 + p, i00 + p + 1],
                [(1.0 - ax) * (1.0 - ay), ax * (1.0 - ay), (1.0 - ax) * ay, ax * ay], wavelengths)
        v00 = dr.gather(mi.Color3f, self._data, i00)
        v10 = dr.gather(mi.Color3f, self._data, i00 + 1)
        v01 = dr.gather(mi.Color3f, self._data, i00 + p)
        v11 = dr.gather(mi.Color3f, self._data, i00 + p + 1)
        return dr.lerp(dr.lerp(v00, v10, ax), dr.lerp(v01, v11, ax), ay)

    def lookup(self, square: mi.UInt32, st: mi.Point2f, filter: str = "bilinear",
               texels=None, level: int | None = None, wavelengths=None) -> mi.Color3f:
        """Texture values at local coordinates ``st`` in [0, 1]² of ``square`` (0 .. count - 1).

        Parameters
        ----------
        filter : {'nearest', 'bilinear', 'mipmap'}
        texels : mi.Float, optional
            For ``mipmap``: the level-0 texel area one lookup stands for (its
            footprint times the texel density); level 1/2 log2(texels), trilinear.
        level : int, optional
            Read this mip level (bilinear, or nearest for ``filter='nearest'``)
            instead; 0 .. log2(T).

        wavelengths : optional
            The rays' wavelengths: return the variant's spectrum (spectral: each tap's
            texel upsampled as Mitsuba's ``envmap`` upsamples it, see
            ``mi_envmap.maps.spectra``; mono: the luminance).

        Returns
        -------
        mi.Color3f
            The values (linear RGB, or the variant's spectrum with ``wavelengths``); 0 for
            a square out of range or a NaN or infinite ``st`` (every texel index is in
            range whatever the inputs).
        """
        if filter not in FILTERS:
            raise InputError(unknown_choice("filter", filter, FILTERS))
        if level is not None and not 0 <= level < len(self._sizes):
            raise InputError(f"mip level {level} out of range 0 .. {len(self._sizes) - 1}")
        if filter == "mipmap" and level is None and texels is None:
            raise InputError("the mipmap filter needs a footprint (level-0 texels per lookup)")
        count = self.tiles.shape[0]
        known = (square < count) & dr.isfinite(st.x) & dr.isfinite(st.y)
        square = dr.minimum(square, count - 1)
        spectral = wavelengths if mi.is_spectral else None
        if filter == "nearest":
            value = self._nearest(square, st, level or 0, spectral)
        elif filter == "bilinear" or level is not None:
            value = self._bilinear(square, st, level or 0, spectral)
        else:
            value = self._trilinear(square, st, texels, spectral)
        if wavelengths is not None and spectral is None:
            value = spectra.from_rgb(value)
        return dr.select(known, value, 0.0)

    def _trilinear(self, square, st, texels, wavelengths=None):
        """The mip-mapped lookup at level 1/2 log2(texels)."""
        lod = 0.5 * dr.log2(dr.maximum(mi.Float(texels), 1e-20))
        lo, hi, t = mip_levels(lod, len(self._sizes))  # a NaN footprint reads level 0
        return dr.lerp(self._bilinear(square, st, lo, wavelengths), self._bilinear(square, st, hi, wavelengths), t)

    def lookup_point(self, q: mi.Point3f, filter: str = "bilinear", texels=None,
                     level: int | None = None, wavelengths=None):
        """Texture values at polycube coordinates ``q`` (grid units, projected onto the
        surface first) and the projection's validity mask (``wavelengths``: see :meth:`lookup`)."""
        square, st, valid = self.surface.project(q)
        return dr.select(valid, self.lookup(square, st, filter, texels, level, wavelengths), 0.0), valid


# ---------------------------------------------------------------------- baking
@dataclass
class BakeReport:
    """What baking found: stratum points (``strata``) with no mesh point
    (``uncovered_strata``) or with two (``double_strata``, a fold); texels with no
    covered stratum (``uncovered_texels``, with their (square, j, i) in ``where``)."""

    strata: int
    uncovered_strata: int
    double_strata: int
    uncovered_texels: int
    where: np.ndarray

    def as_dict(self) -> dict:
        return {"strata": self.strata, "uncovered_strata": self.uncovered_strata,
                "double_strata": self.double_strata, "uncovered_texels": self.uncovered_texels,
                "uncovered_texel_list": self.where[:100].tolist()}


#: Ray start behind the polycube point (grid units): triangles lying in the square's
#: own plane are met at the point itself.
_BEHIND = 1e-4


#: In-plane nudges (grid units) of a point whose segment slipped between two mapped
#: triangles (it ran exactly along their shared edge): tried in turn.
_NUDGES = ((3e-6, 1e-6), (-2e-6, 3e-6), (1e-6, -3e-6))


def _octant_hits(scene, surface: Surface, x: np.ndarray, vertex: np.ndarray, cell: np.ndarray):
    """(hit, triangle, hit point) of the inverse-map segments of polycube points ``x``
    within the octants of ``cell`` at grid vertices ``vertex`` (module docstring)."""
    side = np.where(cell == vertex, 1.0, -1.0)          # the octant's side of V, per axis
    faces, edges = surface.octants(vertex, cell)
    hit = np.zeros(len(x), dtype=bool)
    tri = np.full(len(x), -1, dtype=np.int64)
    point = np.zeros_like(x)
    for nudge in ((0.0, 0.0),) + _NUDGES:
        todo = ~hit
        if not todo.any():
            break
        # the nudge moves x within its square: along its two in-plane axes (those of
        # the largest |x - V|; across the square it is 0)
        w = np.abs(x - vertex)
        order = np.argsort(-w, axis=1)
        xn = x.copy()
        rows = np.arange(len(x))
        xn[rows, order[:, 0]] += nudge[0]
        xn[rows, order[:, 1]] += nudge[1]
        w = np.abs(xn - vertex)
        direction = side * (preimage_end(w, faces, edges) - w)
        length = np.linalg.norm(direction, axis=1)
        d = direction / np.maximum(length, 1e-300)[:, None]
        ray = mi.Ray3f(mi.Point3f((xn - _BEHIND * d)[todo].T.astype(np.float32)),
                       mi.Vector3f(d[todo].T.astype(np.float32)))
        ray.maxt = mi.Float((length + 2 * _BEHIND)[todo].astype(np.float32))
        si = scene.ray_intersect(ray)
        found = np.array(si.is_valid(), dtype=bool)
        idx = np.nonzero(todo)[0][found]
        hit[idx] = True
        tri[idx] = np.array(si.prim_index, dtype=np.int64)[found]
        point[idx] = np.array(si.p, dtype=np.float64).T[found]
    return hit, tri, point


def inverse_map(surface: Surface, images: np.ndarray, faces: np.ndarray, square: np.ndarray,
                st: np.ndarray):
    """Mesh triangles and barycentrics of polycube points (module docstring).

    Parameters
    ----------
    images : (V, 3) polycube points of the mesh vertices (grid coordinates)
    faces : (F, 3) mesh triangles
    square, st : (k,), (k, 2) the polycube points

    Returns
    -------
    triangle : (k,) int64, -1 where no triangle maps there
    bary : (k, 3) float64
    double : (k,) bool, points that two different mesh points map to
    """
    from ..mitsuba.meshes import mitsuba_mesh
    scene = mi.load_dict({"type": "scene", "mapped": mitsuba_mesh(images, faces)})
    x = surface.point(square, st)
    normal = surface.normal[square]
    corner = surface.origin[square] + np.rint(st[:, :1]) * surface.u[square] + \
        np.rint(st[:, 1:]) * surface.v[square]
    vertex = np.rint(corner).astype(np.int64)
    cell_in = surface.cells[square]
    hits = []
    for cell in (cell_in, cell_in + normal.astype(np.int64)):
        hits.append(_octant_hits(scene, surface, x, vertex, cell))
    (hit_a, tri_a, p_a), (hit_b, tri_b, p_b) = hits
    double = hit_a & hit_b & (np.linalg.norm(p_a - p_b, axis=1) > 10 * _BEHIND)
    triangle = np.where(hit_a, tri_a, np.where(hit_b, tri_b, -1))
    p = np.where(hit_a[:, None], p_a, p_b)
    c = images[faces[np.maximum(triangle, 0)]]
    e1, e2, r = c[:, 1] - c[:, 0], c[:, 2] - c[:, 0], p - c[:, 0]
    d11, d12, d22 = (e1 * e1).sum(1), (e1 * e2).sum(1), (e2 * e2).sum(1)
    r1, r2 = (r * e1).sum(1), (r * e2).sum(1)
    det = np.maximum(d11 * d22 - d12 * d12, 1e-300)
    b1, b2 = (d22 * r1 - d12 * r2) / det, (d11 * r2 - d12 * r1) / det
    bary = np.stack([1.0 - b1 - b2, b1, b2], axis=1)
    return triangle, bary, double


def stratum_points(count: int, size: int, samples: int):
    """(square (k,), st (k, 2), texel index (k,)) of ``samples``² stratum centres in every
    texel of ``count`` tiles of ``size``²; texel index = (square * size + j) * size + i."""
    s = (np.arange(samples) + 0.5) / samples
    grid = (np.arange(size)[:, None] + s[None, :]).ravel() / size     # size * samples
    tt, ss = np.meshgrid(grid, grid, indexing="ij")
    per = ss.size
    square = np.repeat(np.arange(count), per)
    st = np.tile(np.stack([ss.ravel(), tt.ravel()], axis=1), (count, 1))
    j = np.repeat(np.arange(size), samples)[:, None].repeat(size * samples, axis=1).ravel()
    i = np.tile(np.repeat(np.arange(size), samples), size * samples)
    texel = (square * size + np.tile(j, count)) * size + np.tile(i, count)
    return square, st, texel


def bake(surface: Surface, images: np.ndarray, mesh, fn: Callable, size: int, samples: int = 4,
         domain: str = "mesh"):
    """Area-filtered tiles (n, size, size, 3) of ``fn`` and a :class:`BakeReport`.

    Parameters
    ----------
    images : (V, 3) polycube points of the mesh vertices (grid coordinates)
    mesh : voxelize.Mesh
    fn : callable
        mi.Point3f (world points) -> mi.Color3f.
    size : int
        Tile size T, a power of two.
    samples : int
        Strata per texel axis.
    domain : {'mesh', 'polycube'}
        Evaluate ``fn`` at the mesh point of each stratum, or at the polycube point
        itself (in world units: origin + cell_size * grid point).
    """
    if size < 1 or size & (size - 1):
        raise InputError(f"polycube texture: the tile size must be a power of two, got {size}")
    if int(samples) != samples or samples < 1:
        raise InputError(f"samples must be an integer >= 1, got {samples}")
    if domain not in ("mesh", "polycube"):
        raise InputError(f"unknown bake domain {domain!r}; choose mesh or polycube")
    square, st, texel = stratum_points(surface.count, size, samples)
    triangle, bary, double = inverse_map(surface, images, mesh.faces, square, st)
    covered = triangle >= 0
    if domain == "mesh":
        tri = mesh.vertices[mesh.faces[np.maximum(triangle, 0)]]
        points = np.einsum("ki,kij->kj", bary, tri)
    else:
        points = surface.voxels.to_world(surface.point(square, st))
    values = np.array(fn(mi.Point3f(points.T.astype(np.float32))), dtype=np.float64).T
    total = surface.count * size * size
    acc = np.zeros((total, values.shape[1]))
    np.add.at(acc, texel[covered], values[covered])
    hits = np.bincount(texel[covered], minlength=total)
    tiles = np.where(hits[:, None] > 0, acc / np.maximum(hits, 1)[:, None], 0.0)
    empty = np.nonzero(hits == 0)[0]
    where = np.stack([empty // (size * size), (empty // size) % size, empty % size], axis=1)
    report = BakeReport(int(len(square)), int((~covered).sum()), int(double.sum()), int(len(empty)), where)
    return tiles.reshape(surface.count, size, size, -1).astype(np.float32), report


# -------------------------------------------------------------------- measures
def edge_points(surface: Surface, count: int, eps: float, seed: int = 0):
    """``count`` random points on random square edges, a hair ``eps`` (in square units)
    to either side: (square_a, st_a, square_b, st_b), a on the square's own side, b on
    its neighbour across the edge."""
    rng = np.random.default_rng(seed)
    square = rng.integers(0, surface.count, count)
    edge = rng.integers(0, 4, count)
    along = rng.uniform(0.0, 1.0, count)
    inside = np.select([edge == 0, edge == 1, edge == 2], [eps, 1.0 - eps, eps], 1.0 - eps)
    outside = np.select([edge == 0, edge == 1, edge == 2], [-eps, 1.0 + eps, -eps], 1.0 + eps)
    s_axis = edge < 2
    st_a = np.where(s_axis[:, None], np.stack([inside, along], 1), np.stack([along, inside], 1))
    beyond = np.where(s_axis[:, None], np.stack([outside, along], 1), np.stack([along, outside], 1))
    square_b, st_b = surface.across(square, beyond)
    return square, st_a, square_b, st_b


def _values(texture: PackedTexture, square, st, filter, level) -> np.ndarray:
    return np.array(texture.lookup(mi.UInt32(square.astype(np.uint32)),
                                   mi.Point2f(st.T.astype(np.float32)), filter, level=level),
                    dtype=np.float64).T


def edge_jumps(texture: PackedTexture, count: int = 4096, eps: float = 1e-4, level: int = 0,
               seed: int = 0) -> dict:
    """Colour jumps (Euclidean, linear RGB) across square edges and, as control, inside
    squares, on the polycube surface, at mip ``level``.

    Returns
    -------
    dict
        ``edge``: bilinear jumps between points ``eps`` to either side of random edge
        points; ``edge_texel``: the same with nearest lookups (the step between the two
        texels that meet there); ``interior``: bilinear jumps across random interior
        points along random directions.
    """
    sa, sta, sb, stb = edge_points(texture.surface, count, eps, seed)
    out = {"edge": np.linalg.norm(_values(texture, sa, sta, "bilinear", level)
                                  - _values(texture, sb, stb, "bilinear", level), axis=1),
           "edge_texel": np.linalg.norm(_values(texture, sa, sta, "nearest", level)
                                        - _values(texture, sb, stb, "nearest", level), axis=1)}
    rng = np.random.default_rng(seed + 1)
    square = rng.integers(0, texture.surface.count, count)
    st = rng.uniform(0.05, 0.95, (count, 2))
    angle = rng.uniform(0.0, 2.0 * np.pi, count)
    step = eps * np.stack([np.cos(angle), np.sin(angle)], 1)
    out["interior"] = np.linalg.norm(_values(texture, square, st + step, "bilinear", level)
                                     - _values(texture, square, st - step, "bilinear", level), axis=1)
    return out
