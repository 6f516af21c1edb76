"""The best map a grid can hold, and direction-space errors of the maps of that grid as linear algebra.

A map of a grid looked up bilinearly is linear in its texels: at the nodes ``w_i`` of
:func:`mi_envmap.measure.directions.direction_error`'s quadrature (weights ``a_i``, sr,
the solid angles the nodes stand for) the lookup of texels ``x`` (one channel, flat) is
``L x`` (:func:`lookup_matrix`). So for the grid of ``(param, resolution)`` and a source
``f`` (:func:`linear_quadrature`)::

    E(x) = sum_i a_i (L x - f)_i^2 = || A x - b ||^2,   A = diag(sqrt a) L,  b = sqrt(a) f

per channel, which is that quadrature's squared error of the map ``x`` (times 3: the
quadrature averages the channels, which cancels in every relative figure), and

* :meth:`LinearQuadrature.projection`: the **best map the grid can hold** of the source,
  ``argmin over x >= 0 of E(x)`` (non-negative: the fits clamp their texels to >= 0, so
  this is the best a fit can reach; ``nonnegative=False`` drops the bound), solved by
  :func:`scipy.optimize.lsq_linear` (trust-region reflective with LSMR) on A's columns
  scaled to unit norm, so that texels of every solid angle (1300x apart on a lat-long
  grid) converge alike. Texels no node reads (outside a disc layout's valid region) are
  0. Its error is at most that of every other non-negative map of the grid (the bake of
  the source among them), to the solver's tolerance :data:`TOLERANCE`.
* :meth:`LinearQuadrature.relative_errors`: a map's relative RMS error over the sphere
  against the source, or against another map of the grid (the best one), in one sparse
  product: cheap enough to be taken at every step of a fit.

The nodes are those of ``direction_error`` for a map of this grid (its caps depend on the
grid's texel size), so ``relative_errors(x)["total"]`` is ``direction_error(EnvMap(param,
x), source, ...).total.relative`` to rounding (tests/test_fit.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import drjit as dr
import mitsuba as mi
import numpy as np
import scipy.sparse as sp

from .. import param as params
from ..errors import InputError
from ..kernels import is_direction
from ..maps.differentiable import sparse_matrix
from ..maps.envmap import EnvMap
from ..maps.sources import source_function
from . import directions

__all__ = ["TOLERANCE", "lookup_matrix", "LinearQuadrature", "linear_quadrature"]

#: Relative change of the cost at which :meth:`LinearQuadrature.projection` stops.
TOLERANCE = 1e-10


def lookup_matrix(env: EnvMap, d: mi.Vector3f) -> sp.csr_matrix:
    """The bilinear lookup of ``env``'s grid as a matrix.

    Parameters
    ----------
    env : EnvMap
        Its grid (parameterization, resolution) and frame; its texels are not read.
    d : mi.Vector3f
        World directions (n of them).

    Returns
    -------
    scipy.sparse.csr_matrix
        (n, faces * H * W), float64: row i times the flat texels of one channel (row
        major, faces x H x W) is ``env.eval(d[i], 'bilinear')`` of that channel: the four
        taps into the padded storage (:meth:`EnvMap.taps`) times the pad's own matrix
        (:func:`mi_envmap.maps.differentiable.sparse_matrix`); a row of zeros where
        ``d[i]`` names no direction, as the lookup reads 0 there.
    """
    local = d if env.to_world is None else mi.Transform4f(env.to_world).inverse() @ d
    face, uv = env.param.direction_to_map(local)
    active = np.array(is_direction(local) & (face < env.shape[0]) & dr.isfinite(uv.x) & dr.isfinite(uv.y),
                      dtype=bool)
    indices, weights = env.taps(face, uv, "bilinear")
    pad = sparse_matrix(env.param.pad, env.shape)
    count = dr.width(d)
    values = np.concatenate([np.where(active, np.array(w, dtype=np.float64), 0.0) for w in weights])
    columns = np.concatenate([np.array(i, dtype=np.int64) for i in indices])
    taps = sp.csr_matrix((values, (np.tile(np.arange(count), len(indices)), columns)), shape=(count, pad.shape[0]))
    return (taps @ pad).tocsr()


@dataclass(frozen=True, eq=False)
class LinearQuadrature:
    """One source's quadrature for the maps of one grid (module docstring).

    Attributes
    ----------
    param : str
        The parameterization.
    resolution : int
        Its N.
    matrix : scipy.sparse.csr_matrix
        A = diag(sqrt(a)) L: (nodes, texels), float64.
    target : numpy.ndarray
        b = sqrt(a) f: (nodes, 3), float64, the source's RGB at the nodes.
    concentrated : numpy.ndarray
        (nodes,) bool: the node lies in a cone of concentrated light.
    """

    param: str
    resolution: int
    matrix: sp.csr_matrix
    target: np.ndarray
    concentrated: np.ndarray

    @property
    def shape(self) -> tuple:
        """(faces, H, W, 3): the texel array of a map of this grid."""
        return params.get(self.param).shape(self.resolution) + (3,)

    def lookups(self, texels) -> np.ndarray:
        """sqrt(a) times the map's lookups at the nodes: (nodes, 3) for texels (faces, H, W, 3)."""
        x = np.asarray(texels, dtype=np.float64)
        if x.shape != self.shape:
            raise InputError(f"linear quadrature: expected texels of shape {self.shape}, got {x.shape}")
        return self.matrix @ x.reshape(-1, 3)

    def relative_errors(self, texels, reference=None) -> dict:
        """The map's relative RMS errors over the sphere.

        Parameters
        ----------
        texels : array-like
            (faces, H, W, 3), the map measured.
        reference : array-like, optional
            Another map of the grid to measure against (the best one); default the source.

        Returns
        -------
        dict
            ``total``: sqrt(E / integral of the reference's squared radiance), as
            :attr:`RegionError.relative` of the whole sphere; ``rest``: the same outside
            the concentrated cones, relative to that region's own squared radiance (the
            whole sphere where there are no cones). Each >= 0; NaN for a black reference.
        """
        target = self.target if reference is None else self.lookups(reference)
        residual = np.square(self.lookups(texels) - target).sum(axis=1)
        signal = np.square(target).sum(axis=1)
        rest = ~self.concentrated if self.concentrated.any() and not self.concentrated.all() else slice(None)

        def ratio(error: float, power: float) -> float:
            return math.sqrt(error / power) if power > 0.0 else math.nan

        return {"total": ratio(residual.sum(), signal.sum()), "rest": ratio(residual[rest].sum(), signal[rest].sum())}

    def projection(self, nonnegative: bool = True, tolerance: float = TOLERANCE) -> np.ndarray:
        """The texels (faces, H, W, 3), float64, of the best map the grid can hold:
        ``argmin E(x)`` over ``x >= 0`` (all x without ``nonnegative``), per channel; 0
        where no node reads a texel (module docstring)."""
        from scipy.optimize import lsq_linear

        norms = np.sqrt(np.asarray(self.matrix.multiply(self.matrix).sum(axis=0)).ravel())
        read = norms > 0.0
        scaled = (self.matrix[:, read] @ sp.diags(1.0 / norms[read])).tocsr()
        bounds = (0.0, np.inf) if nonnegative else (-np.inf, np.inf)
        texels = np.zeros((read.size, 3))
        for c in range(3):
            solved = lsq_linear(scaled, self.target[:, c], bounds=bounds, lsq_solver="lsmr", tol=tolerance)
            texels[read, c] = solved.x / norms[read]
        if nonnegative:
            texels = np.maximum(texels, 0.0)
        return texels.reshape(self.shape)


def linear_quadrature(source, param: str, resolution: int, grid: int = directions.DEFAULT_GRID,
                      cone_grid: tuple[int, int] = directions.DEFAULT_CONE_GRID,
                      refine: int = directions.DEFAULT_REFINE, cones=None) -> LinearQuadrature:
    """The quadrature of :func:`~mi_envmap.measure.directions.direction_error` for the maps
    of ``param``'s grid at ``resolution`` (identity frame) against ``source``.

    Parameters
    ----------
    source : ConcentratedSource, EnvMap, mitsuba.Emitter or callable
        As direction_error takes it.
    param : str
        A registered parameterization.
    resolution : int
        Its N (checked by the parameterization's shape).
    grid, cone_grid, refine, cones
        As direction_error takes them (``grid`` etc. >= 1).

    Returns
    -------
    LinearQuadrature
        Its nodes of positive weight only.
    """
    for what, n in (("grid", grid), ("cone grid", cone_grid[0]), ("cone grid", cone_grid[1]), ("refine", refine)):
        if isinstance(n, bool) or int(n) != n or n < 1:
            raise InputError(f"{what}: expected a positive integer, got {n!r}")
    name = params.get(param).name
    empty = EnvMap(name, np.zeros(params.get(name).shape(resolution) + (3,), dtype=np.float32))
    exact = source_function(source)
    rows, targets, regions = [], [], []

    def visit(region: str, d: mi.Vector3f, weight: np.ndarray) -> None:
        keep = weight > 0.0
        if not keep.any():
            return
        root = np.sqrt(weight[keep])
        kept = mi.Vector3f(*(mi.Float(np.array(c, dtype=np.float32)[keep]) for c in d))
        rows.append(sp.diags(root) @ lookup_matrix(empty, kept))
        targets.append(root[:, None] * np.array(exact(kept), dtype=np.float64).T)
        regions.append(np.full(root.size, region == "concentrated"))

    directions.visit_nodes(visit, empty, directions.cones_of(source, cones), int(grid),
                           (int(cone_grid[0]), int(cone_grid[1])), int(refine))
    return LinearQuadrature(name, int(resolution), sp.vstack(rows, format="csr"), np.concatenate(targets),
                            np.concatenate(regions))
