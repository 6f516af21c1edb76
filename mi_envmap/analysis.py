"""What a parameterization costs in texels: solid-angle spread, anisotropy and usage.

For a parameterization and a resolution N this module measures, over whole arrays
(Dr.Jit and numpy, no Python loop over texels):

* **texel solid angle** - the exact ``texel_solid_angles(N)`` of the parameterization,
  summarised over the texels that lie wholly inside the valid region
  (``texel_wholly_valid``) as ``max / min`` and ``max / mean``;
* **anisotropy** - how much a texel is stretched on the sphere: the ratio
  ``σ_max / σ_min`` of the singular values of the 3 x 2 Jacobian
  ``J = [∂d/∂u, ∂d/∂v]`` of ``map_to_direction`` at the texel centre. The two columns
  are exact derivatives from Dr.Jit's forward-mode AD (one forward pass from ``u``,
  one from ``v``); the singular values follow from the 2 x 2 Gram matrix ``JᵀJ``
  (``σ_max² σ_min² = det JᵀJ = |∂d/∂u × ∂d/∂v|²``). 1 is a square texel, and the
  value is a property of the map, independent of N;
* **texel usage** - the fraction of the stored texel area that holds the sphere:
  π/4 for the disc layouts (sphere map, each paraboloid face), 1 otherwise. It is
  computed exactly, texel by texel, from the valid region (:func:`texel_valid_area`).

As a consistency check the AD Jacobian's area element ``|∂d/∂u × ∂d/∂v|`` must equal
the parameterization's analytic ``jacobian(face, uv)`` (dω / du dv):
:func:`jacobian_agreement`.

:func:`latlong_view` shows any per-texel quantity as the sphere sees it: every
direction of a lat-long grid is mapped to ``(face, uv)``, then to the texel that
holds it, whose value it takes.

Reference figures, N = 512, over wholly-valid texels (``mi-envmap analyze``):
solid angle max/min 5.18 for cube (3 sqrt 3 = 5.196 as N grows), 5.16 octahedral,
3.98 paraboloid (4), 1.000 sphere and equiarea; anisotropy > 50 for the sphere
map, whose texels stretch without bound towards the rim; lat-long unbounded in both
(its first and last rows sit on the poles).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Iterable, Union

import drjit as dr
import mitsuba as mi
import numpy as np

from . import param as params
from .param.base import Parameterization
from .param.disc import texel_disc_integrals

__all__ = [
    "SINGULAR_RATIO",
    "FOLD_TOLERANCE",
    "FOLD_STEP",
    "TexelStats",
    "texel_centers",
    "direction_derivatives",
    "ad_jacobian",
    "jacobian_agreement",
    "anisotropy_from_columns",
    "texel_anisotropy",
    "texel_valid_area",
    "texel_usage",
    "solid_angle_stats",
    "analyze",
    "analyze_all",
    "latlong_directions",
    "texel_index",
    "latlong_view",
]

#: Anisotropy above this counts as singular (reported as ``inf``): the smaller
#: derivative column is then below what float32 directions resolve next to the larger.
SINGULAR_RATIO = 2.0 ** 20

ParamLike = Union[str, Parameterization]


def _param(p: ParamLike) -> Parameterization:
    return params.get(p) if isinstance(p, str) else p


# ------------------------------------------------------------ texel centres
def texel_centers(param: ParamLike, resolution: int) -> tuple[mi.UInt32, mi.Point2f]:
    """``(face, uv)`` of every texel centre, as Dr.Jit arrays in (face, row, col) order.

    Parameters
    ----------
    param : str or Parameterization
    resolution : int
        Face edge N.

    Returns
    -------
    (mi.UInt32, mi.Point2f)
        Width ``param.texel_count(N)``; face in ``0 .. F - 1``, uv in [0, 1]².
    """
    p = _param(param)
    f, h, w = p.shape(resolution)
    u, v = p.texel_centers_uv((h, w))
    face = np.repeat(np.arange(f, dtype=np.uint32), h * w)
    uv = mi.Point2f(mi.Float(np.tile(u.ravel(), f)), mi.Float(np.tile(v.ravel(), f)))
    return mi.UInt32(face), uv


# --------------------------------------------------------- AD derivatives
def _derivative(p: Parameterization, face, u, v, wrt: int) -> np.ndarray:
    """One column of d(direction)/d(u, v) by forward-mode AD, (3, K) float64."""
    u, v = mi.Float(u), mi.Float(v)
    dr.enable_grad(u, v)
    d = p.map_to_direction(face, mi.Point2f(u, v))
    dr.forward_from(u if wrt == 0 else v)  # grad 1 on that input, propagated to d
    column = np.array(dr.grad(d), dtype=np.float64).reshape(3, -1)
    return column


def direction_derivatives(param: ParamLike, face, uv) -> tuple[np.ndarray, np.ndarray]:
    """Exact columns ``∂d/∂u`` and ``∂d/∂v`` of ``map_to_direction`` (Dr.Jit forward AD).

    Parameters
    ----------
    param : str or Parameterization
    face : mi.UInt32 or array-like of int
        Faces, in ``0 .. F - 1``.
    uv : mi.Point2f or (2, K) array-like
        Texture coordinates in [0, 1]².

    Returns
    -------
    (numpy.ndarray, numpy.ndarray)
        Two (3, K) float64 arrays (computed in the variant's precision), per unit u and v.
    """
    p = _param(param)
    face = mi.UInt32(face)
    u, v = (uv.x, uv.y) if isinstance(uv, mi.Point2f) else (np.asarray(uv[0]), np.asarray(uv[1]))
    u, v = dr.detach(mi.Float(u)), dr.detach(mi.Float(v))
    return _derivative(p, face, u, v, 0), _derivative(p, face, u, v, 1)


def ad_jacobian(param: ParamLike, face, uv) -> np.ndarray:
    """Area element ``|∂d/∂u × ∂d/∂v|`` (sr per unit uv area) from the AD columns, (K,) float64."""
    a, b = direction_derivatives(param, face, uv)
    return np.linalg.norm(np.cross(a, b, axis=0), axis=0)


def jacobian_agreement(param: ParamLike, face, uv) -> np.ndarray:
    """Relative difference between the AD and the analytic Jacobian, (K,) float64.

    ``| |∂d/∂u × ∂d/∂v| - jacobian(face, uv) | / jacobian(face, uv)``; NaN where the
    analytic Jacobian is 0 (outside the valid region).
    """
    p = _param(param)
    face = mi.UInt32(face)
    uv_jit = uv if isinstance(uv, mi.Point2f) else mi.Point2f(mi.Float(np.asarray(uv[0])),
                                                              mi.Float(np.asarray(uv[1])))
    ad = ad_jacobian(p, face, uv_jit)
    analytic = np.array(p.jacobian(face, uv_jit), dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(analytic > 0.0, np.abs(ad - analytic) / analytic, np.nan)


def anisotropy_from_columns(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``σ_max / σ_min`` of the 3 x 2 matrices ``[a, b]`` (columns (3, K)), (K,) float64.

    With the Gram matrix ``G = [[a·a, a·b], [a·b, b·b]]``, ``σ_max² = λ_max(G)`` and
    ``σ_max σ_min = sqrt(det G) = |a × b|``, so the ratio is ``λ_max / |a × b|``, which
    stays accurate where the matrix is nearly singular. Range [1, inf]; ``inf`` where
    the ratio exceeds :data:`SINGULAR_RATIO` (a singular point such as a lat-long pole).
    """
    aa = np.einsum("ik,ik->k", a, a)
    bb = np.einsum("ik,ik->k", b, b)
    ab = np.einsum("ik,ik->k", a, b)
    half_trace = 0.5 * (aa + bb)
    lam_max = half_trace + np.sqrt(np.square(0.5 * (aa - bb)) + np.square(ab))
    area = np.linalg.norm(np.cross(a, b, axis=0), axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.maximum(lam_max / area, 1.0)
    return np.where(ratio > SINGULAR_RATIO, np.inf, ratio)


#: Relative disagreement between the AD and the analytic area element beyond which
#: :func:`texel_anisotropy` takes the one-sided derivative next to the centre instead.
FOLD_TOLERANCE = 1e-3
#: How far (in texel widths, along +u) that one-sided derivative is taken.
FOLD_STEP = 2.0 ** -10


def texel_anisotropy(param: ParamLike, resolution: int) -> np.ndarray:
    """Anisotropy ``σ_max / σ_min`` at every texel centre, (F, H, W) float64.

    NaN where the centre lies outside the valid region (corners of disc layouts);
    ``inf`` at singular centres (the lat-long poles, where dω/du dv is 0).

    Centres that lie exactly on a fold of a piecewise map (the equator diagonal of
    the equal-area octahedral map, hit by 2N centres at even N) can defeat the chain
    rule: Dr.Jit differentiates ``abs`` at 0 as 0, although the map itself is smooth
    there. Such centres are recognised by an AD area element ``|∂d/∂u × ∂d/∂v|`` that
    disagrees with the analytic ``jacobian`` (relative :data:`FOLD_TOLERANCE`), and
    take the derivative :data:`FOLD_STEP` texels to the right (one-sided) instead.
    """
    p = _param(param)
    face, uv = texel_centers(p, resolution)
    a, b = direction_derivatives(p, face, uv)
    analytic = np.array(p.jacobian(face, uv), dtype=np.float64)
    area = np.linalg.norm(np.cross(a, b, axis=0), axis=0)
    fold = (analytic > 0.0) & (np.abs(area - analytic) > FOLD_TOLERANCE * analytic)
    if fold.any():
        lanes = np.flatnonzero(fold)
        step = FOLD_STEP / p.shape(resolution)[2]
        u = np.array(uv.x, dtype=np.float64)[lanes] + step
        v = np.array(uv.y, dtype=np.float64)[lanes]
        a[:, lanes], b[:, lanes] = direction_derivatives(p, np.array(face)[lanes], (u, v))
    ratio = anisotropy_from_columns(a, b)
    inside = np.array(p.valid(face, uv), dtype=bool)
    return np.where(inside, ratio, np.nan).reshape(p.shape(resolution))


# ------------------------------------------------------------ texel usage
def _disc_area_edge(p, t):
    """∫_0^t G(p / cos φ) dφ for the unit density, G(ρ) = ρ² / 2 (see param.disc)."""
    return 0.5 * p * p * np.tan(t)


def texel_valid_area(param: ParamLike, resolution: int) -> np.ndarray:
    """Fraction of each texel's uv area inside the valid region, (F, H, W) float64 in [0, 1].

    1 everywhere for parameterizations without invalid texels. The disc layouts
    (sphere map, paraboloid faces) hold the sphere on the disc inscribed in the face,
    ``(2u - 1)² + (2v - 1)² <= 1``; their fractions are exact integrals of the unit
    density over the disc part of each texel. A parameterization with some other
    valid region raises NotImplementedError (checked at the texel centres).
    """
    p = _param(param)
    shape = p.shape(resolution)
    if not p.has_invalid_texels:
        return np.ones(shape)
    # the exact disc integral holds only if the valid region is that disc: check it
    face, uv = texel_centers(p, resolution)
    x, y = 2.0 * np.array(uv.x, dtype=np.float64) - 1.0, 2.0 * np.array(uv.y, dtype=np.float64) - 1.0
    r2 = x * x + y * y
    clear = np.abs(r2 - 1.0) > 1e-4  # away from the rim, where float32 may round either way
    if not np.array_equal(np.array(p.valid(face, uv), dtype=bool)[clear], (r2 <= 1.0)[clear]):
        raise NotImplementedError(f"{p.name}: valid region is not the inscribed disc; "
                                  "texel_valid_area has no exact formula for it")
    _, h, w = shape
    # in (x, y) = (2u - 1, 1 - 2v) a texel has area 4 / (H W)
    area = texel_disc_integrals(resolution, _disc_area_edge, 0.5) / (4.0 / (h * w))
    return np.broadcast_to(np.clip(area, 0.0, 1.0), shape).copy()


def texel_usage(param: ParamLike, resolution: int) -> float:
    """Fraction of the stored texel area that holds the sphere, in (0, 1].

    π/4 for the sphere map and the paraboloid faces (a disc in a square), 1 otherwise.
    """
    return float(np.mean(texel_valid_area(param, resolution)))


# ------------------------------------------------------ solid-angle stats
def solid_angle_stats(param: ParamLike, resolution: int) -> tuple[float, float]:
    """``(max / min, max / mean)`` of the exact texel solid angles over the texels
    that lie wholly inside the valid region."""
    p = _param(param)
    omega = p.texel_solid_angles(resolution)[p.texel_wholly_valid(resolution)]
    mean = math.fsum(omega) / omega.size  # exact sum: a constant map gives exactly 1
    return float(omega.max() / omega.min()), max(float(omega.max() / mean), 1.0)


# --------------------------------------------------------------- summary
@dataclass(frozen=True)
class TexelStats:
    """What :func:`analyze` measures for one parameterization at one resolution.

    Attributes
    ----------
    param : str
        Parameterization name.
    resolution : int
        Face edge N.
    texel_count : int
        Stored texels (unused disc corners included).
    solid_angle_max_over_min, solid_angle_max_over_mean : float
        Over the wholly-valid texels; >= 1.
    anisotropy_max : float
        Largest σ_max / σ_min at a wholly-valid texel's centre; >= 1, ``inf`` if singular.
    texel_usage : float
        Fraction of the stored texel area holding the sphere, in (0, 1].
    """

    param: str
    resolution: int
    texel_count: int
    solid_angle_max_over_min: float
    solid_angle_max_over_mean: float
    anisotropy_max: float
    texel_usage: float

    def as_dict(self) -> dict:
        """The figures (all but ``param``) as a dict of plain numbers."""
        d = asdict(self)
        d.pop("param")
        return d


def analyze(param: ParamLike, resolution: int = 512, anisotropy: np.ndarray | None = None) -> TexelStats:
    """Measure one parameterization at face edge N (see the module docstring).

    Parameters
    ----------
    param : str or Parameterization
    resolution : int
        Face edge N (>= 2; even for octahedral; >= 3 for latlong).
    anisotropy : numpy.ndarray, optional
        :func:`texel_anisotropy` of the same map, if the caller has it already.

    Raises
    ------
    ValueError
        If N does not suit the parameterization (``check_resolution``).
    """
    p = _param(param)
    p.check_resolution(resolution)
    ratio_min, ratio_mean = solid_angle_stats(p, resolution)
    aniso = texel_anisotropy(p, resolution) if anisotropy is None else anisotropy
    return TexelStats(
        param=p.name,
        resolution=int(resolution),
        texel_count=p.texel_count(resolution),
        solid_angle_max_over_min=ratio_min,
        solid_angle_max_over_mean=ratio_mean,
        anisotropy_max=float(np.max(aniso[p.texel_wholly_valid(resolution)])),
        texel_usage=texel_usage(p, resolution),
    )


def analyze_all(names: Iterable[str] | None = None, resolution: int = 512) -> dict[str, TexelStats]:
    """:func:`analyze` for each name (default: every registered parameterization)."""
    return {n: analyze(n, resolution) for n in (names or params.PARAMETERIZATIONS)}


# ------------------------------------------------------- lat-long view
def latlong_directions(height: int) -> mi.Vector3f:
    """Directions of a lat-long grid of ``height`` rows and ``2 height`` columns, row by
    row: the texel centres of the ``latlong`` parameterization (Mitsuba's envmap)."""
    ll = params.get("latlong")
    u, v = ll.texel_centers_uv(ll.face_shape(height))
    uv = mi.Point2f(mi.Float(u.ravel()), mi.Float(v.ravel()))
    return ll.map_to_direction(dr.zeros(mi.UInt32, dr.width(uv)), uv)


def texel_index(param: ParamLike, resolution: int, face, uv) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Index ``(face, row, col)`` of the texel that contains each ``(face, uv)``, numpy int arrays."""
    p = _param(param)
    _, h, w = p.shape(resolution)
    ub, vb = p.texel_bounds((h, w))
    u = np.array(uv.x, dtype=np.float64)
    v = np.array(uv.y, dtype=np.float64)
    col = np.clip(np.searchsorted(ub, u, side="right") - 1, 0, w - 1)
    row = np.clip(np.searchsorted(vb, v, side="right") - 1, 0, h - 1)
    return np.array(face, dtype=np.int64), row, col


def latlong_view(param: ParamLike, values: np.ndarray, height: int = 256) -> np.ndarray:
    """A per-texel quantity as the sphere sees it, on a lat-long grid.

    Parameters
    ----------
    param : str or Parameterization
    values : numpy.ndarray
        Shape ``param.shape(N)`` (F, H, W): one value per texel.
    height : int
        Rows of the view (its width is ``2 height``), in Mitsuba's lat-long
        convention: +Y on the top row, +Z in the centre column (``param.latlong``).

    Returns
    -------
    numpy.ndarray
        (height, 2 height): each direction's value is that of the texel holding it.
    """
    p = _param(param)
    values = np.asarray(values)
    n = values.shape[1]
    if values.shape != p.shape(n):
        raise ValueError(f"{p.name}: values of shape {values.shape} are not one per texel "
                         f"(resolution {n} has {p.shape(n)})")
    face, uv = p.direction_to_map(latlong_directions(height))
    f, r, c = texel_index(p, n, face, uv)
    return values[f, r, c].reshape(height, 2 * height)
