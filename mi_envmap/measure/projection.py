"""The best map a grid can hold, and direction-space errors of the maps of that grid as linear algebra.

A map of a grid looked up bilinearly is linear in its texels: at the nodes ``w_i`` of
:func:`mi_envmap.measure.directions.direction_error`'s quadrature (weights ``a_i``, sr,
the solid angles the nodes stand for) the lookup of texels ``x`` (one channel, flat) is
``L x`` (:func:`lookup_matrix`). So for the grid of ``(param, resolution)`` and a source
``f`` (:func:`linear_quadrature`)::

    E(x) = sum_i a_i (L x - f)_i^2 = || A x - b ||^2,   A = diag(sqrt a) L,  b = sqrt(a) f

per channel, which is that quadrature's squared error of the map ``x`` (times 3: the
quadrature averages the channels, which cancels in every relative figure). The nodes are
visited once, batch by batch, and only the normal equations of each region are kept
(:class:`Gram`: ``A^T A``, sparse, texels x texels; ``A^T b``; ``b^T b``), so that

* :meth:`LinearQuadrature.relative_errors`: a map's relative RMS error over the sphere
  against the source, or against another map of the grid (the best one), is
  ``x^T A^T A x - 2 b^T A x + b^T b``: a sparse product over the texels, cheap enough
  to be taken after every step of a fit;
* :meth:`LinearQuadrature.projection`: the **best map the grid can hold** of the source,
  ``argmin over x >= 0 of E(x)`` (over the sphere, or over the rest only) (non-negative: the fits clamp their texels to >= 0, so
  this is the best a fit can reach; ``nonnegative=False`` drops the bound), from the
  normal equations scaled to a unit diagonal (texels of every solid angle, 1300x apart
  on a lat-long grid, alike), a dense Cholesky factor and a non-negative least-squares
  solve (Lawson-Hanson). Texels no node reads (outside a disc layout's valid region) are 0. Its error
  is at most that of every other non-negative map of the grid (the bake of the source
  among them), to rounding.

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
from ..errors import InputError, unknown_choice
from ..limits import check_memory
from ..kernels import is_direction
from ..maps.differentiable import sparse_matrix
from ..maps.envmap import EnvMap
from ..maps.sources import source_function
from . import directions

__all__ = ["NNLS_ITERATIONS", "RIDGE", "lookup_matrix", "Gram", "LinearQuadrature", "linear_quadrature"]

#: Iterations per texel allowed to the bounded solve of :meth:`LinearQuadrature.projection`.
NNLS_ITERATIONS = 10
#: Added to the unit diagonal of the scaled normal equations before their factorisation
#: (a texel read only in a fixed proportion to another would leave them singular).
RIDGE = 1e-12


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


@dataclass(frozen=True)
class Gram:
    """The normal equations of one region's nodes: ``A^T A``, ``A^T b`` and ``b^T b``.

    Attributes
    ----------
    normal : scipy.sparse.csr_matrix
        (texels, texels) ``A^T A``, symmetric, >= 0 definite.
    moment : numpy.ndarray
        (texels, 3) ``A^T b``.
    power : numpy.ndarray
        (3,) ``b^T b`` per channel: the region's integral of the squared radiance, >= 0.
    """

    normal: sp.csr_matrix
    moment: np.ndarray
    power: np.ndarray

    def __add__(self, other: "Gram") -> "Gram":
        return Gram(self.normal + other.normal, self.moment + other.moment, self.power + other.power)

    def squared_error(self, x: np.ndarray) -> float:
        """``||A x - b||^2`` summed over the channels, for flat texels ``x`` (texels, 3); >= 0."""
        return max(float(np.sum(x * (self.normal @ x)) - 2.0 * np.sum(self.moment * x) + self.power.sum()), 0.0)

    def squared_norm(self, x: np.ndarray) -> float:
        """``||A x||^2`` summed over the channels: the region's integral of the map's squared radiance."""
        return max(float(np.sum(x * (self.normal @ x))), 0.0)


@dataclass(frozen=True, eq=False)
class LinearQuadrature:
    """One source's quadrature for the maps of one grid, as the normal equations of its
    two regions (module docstring).

    Attributes
    ----------
    param : str
        The parameterization.
    resolution : int
        Its N.
    rest, concentrated : Gram
        The nodes outside / inside the concentrated cones (the latter empty, all zeros,
        for a source without cones).
    has_cones : bool
        Whether the source has concentrated cones.
    """

    param: str
    resolution: int
    rest: Gram
    concentrated: Gram
    has_cones: bool

    @property
    def shape(self) -> tuple:
        """(faces, H, W, 3): the texel array of a map of this grid."""
        return params.get(self.param).shape(self.resolution) + (3,)

    def _flat(self, texels) -> np.ndarray:
        x = np.asarray(texels, dtype=np.float64)
        if x.shape != self.shape:
            raise InputError(f"linear quadrature: expected texels of shape {self.shape}, got {x.shape}")
        return x.reshape(-1, 3)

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
        x = self._flat(texels)
        total = self.rest + self.concentrated
        rest = self.rest if self.has_cones else total

        def ratio(gram: Gram) -> float:
            if reference is None:
                error, power = gram.squared_error(x), float(gram.power.sum())
            else:
                p = self._flat(reference)
                error, power = gram.squared_norm(x - p), gram.squared_norm(p)
            return math.sqrt(error / power) if power > 0.0 else math.nan

        return {"total": ratio(total), "rest": ratio(rest)}

    def projection(self, nonnegative: bool = True, region: str = "total") -> np.ndarray:
        """The texels (faces, H, W, 3), float64, of the best map the grid can hold:
        ``argmin E(x)`` over ``x >= 0`` (all x without ``nonnegative``), per channel; 0
        where no node of the region reads a texel. ``region`` 'total' (the whole sphere)
        or 'rest' (outside the concentrated cones: the best map for the ``rest``
        figure, which the total's best map is not where a sun's power, spread by the
        bilinear lookup, leaks into the texels around it; the whole sphere where there
        are no cones).

        The normal equations of the texels some node reads, scaled to a unit diagonal
        (Jacobi: texels of every solid angle alike), are factored ``R^T R`` (dense
        Cholesky); then ``E`` is ``||R x - y||^2`` up to a constant, which
        :func:`scipy.optimize.nnls` (Lawson-Hanson's active set, exact for this small
        dense problem) minimises under the bound, or a triangular solve without it.
        """
        from scipy.linalg import cholesky, solve_triangular
        from scipy.optimize import nnls

        if region not in ("total", "rest"):
            raise InputError(unknown_choice("projection region", region, ("total", "rest")))
        gram = self.rest if region == "rest" and self.has_cones else self.rest + self.concentrated
        diagonal = gram.normal.diagonal()
        read = diagonal > 0.0
        count = int(read.sum())
        check_memory(3.0 * 8.0 * count * count, f"the best map of a {self.param} grid of {count} texels")
        scale = 1.0 / np.sqrt(diagonal[read])
        normal = gram.normal[read][:, read].toarray() * scale[:, None] * scale[None, :]
        factor = cholesky(normal + RIDGE * np.eye(count), lower=False)
        y = solve_triangular(factor, gram.moment[read] * scale[:, None], trans="T")
        texels = np.zeros((read.size, 3))
        for c in range(3):
            solved = nnls(factor, y[:, c], maxiter=NNLS_ITERATIONS * count)[0] if nonnegative else \
                solve_triangular(factor, y[:, c])
            texels[read, c] = solved * scale
        return np.maximum(texels, 0.0).reshape(self.shape) if nonnegative else texels.reshape(self.shape)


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
        The normal equations of its two regions, accumulated batch by batch (the nodes
        are not kept).
    """
    for what, n in (("grid", grid), ("cone grid", cone_grid[0]), ("cone grid", cone_grid[1]), ("refine", refine)):
        if isinstance(n, bool) or int(n) != n or n < 1:
            raise InputError(f"{what}: expected a positive integer, got {n!r}")
    name = params.get(param).name
    empty = EnvMap(name, np.zeros(params.get(name).shape(resolution) + (3,), dtype=np.float32))
    exact = source_function(source)
    count = int(np.prod(empty.shape))
    zero = Gram(sp.csr_matrix((count, count)), np.zeros((count, 3)), np.zeros(3))
    grams = {"rest": zero, "concentrated": zero}

    def visit(region: str, d: mi.Vector3f, weight: np.ndarray) -> None:
        keep = weight > 0.0
        if not keep.any():
            return
        root = np.sqrt(weight[keep])
        kept = mi.Vector3f(*(mi.Float(np.array(c, dtype=np.float32)[keep]) for c in d))
        a = (sp.diags(root) @ lookup_matrix(empty, kept)).tocsr()
        b = root[:, None] * np.array(exact(kept), dtype=np.float64).T
        grams[region] = grams[region] + Gram((a.T @ a).tocsr(), a.T @ b, np.square(b).sum(axis=0))

    cones = directions.cones_of(source, cones)
    directions.visit_nodes(visit, empty, cones, int(grid), (int(cone_grid[0]), int(cone_grid[1])), int(refine))
    return LinearQuadrature(name, int(resolution), grams["rest"], grams["concentrated"], bool(cones))
