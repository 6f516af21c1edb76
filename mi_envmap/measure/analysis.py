"""What a parameterization costs in texels: solid-angle spread, anisotropy and usage.

For a parameterization and a resolution N this module measures, over whole arrays
(Dr.Jit and numpy, no Python loop over texels):

* **texel solid angle** - the exact ``texel_solid_angles(N)`` of the parameterization,
  summarised over the texels that lie wholly inside the valid region
  (``texel_wholly_valid``) as ``max / min`` and ``max / mean``;
* **anisotropy** - how much a texel is stretched on the sphere: the ratio
  ``σ_max / σ_min`` of the singular values of the 3 x 2 Jacobian
  ``J = [∂d/∂x, ∂d/∂y]`` of ``map_to_direction`` per texel step (x, y the texel
  coordinates: a 2N x N lat-long texel on the equator is square, 1) at the texel
  centre. The two columns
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
from contextlib import nullcontext
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable, ContextManager, Iterable, Union

import drjit as dr
import mitsuba as mi
import numpy as np

from .. import param as params
from ..param.base import Parameterization
from ..param.disc import texel_disc_area_fractions
from ..param.latlong import LatLong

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
    "latlong_view",
    "VIEW_ROWS",
    "JSON_KEYS",
    "stats_json",
    "write_analysis_heatmaps",
    "run_analysis",
]

#: Anisotropy above this counts as singular (reported as ``inf``): the smaller
#: derivative column is then below what float32 directions resolve next to the larger.
SINGULAR_RATIO = 2.0 ** 20

ParamLike = Union[str, Parameterization]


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
    p = params.resolve(param)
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
    p = params.resolve(param)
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
    p = params.resolve(param)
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


def _texel_steps(p: Parameterization, resolution: int) -> tuple[float, float]:
    """(du, dv) of one texel step: the inverse slopes of the (affine) ``uv_to_texel``."""
    shape = p.face_shape(resolution)
    lo, hi = (p.uv_to_texel(mi.Point2f(t, t), shape) for t in (0.25, 0.75))
    return 0.5 / (hi.x[0] - lo.x[0]), 0.5 / (hi.y[0] - lo.y[0])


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
    p = params.resolve(param)
    face, uv = texel_centers(p, resolution)
    a, b = direction_derivatives(p, face, uv)
    texel_steps = _texel_steps(p, resolution)
    analytic = np.array(p.jacobian(face, uv), dtype=np.float64)
    area = np.linalg.norm(np.cross(a, b, axis=0), axis=0)
    fold = (analytic > 0.0) & (np.abs(area - analytic) > FOLD_TOLERANCE * analytic)
    if fold.any():
        lanes = np.flatnonzero(fold)
        step = FOLD_STEP / p.shape(resolution)[2]
        u = np.array(uv.x, dtype=np.float64)[lanes] + step
        v = np.array(uv.y, dtype=np.float64)[lanes]
        a[:, lanes], b[:, lanes] = direction_derivatives(p, np.array(face)[lanes], (u, v))
    ratio = anisotropy_from_columns(a * texel_steps[0], b * texel_steps[1])
    inside = np.array(p.valid(face, uv), dtype=bool)
    return np.where(inside, ratio, np.nan).reshape(p.shape(resolution))


# ------------------------------------------------------------ texel usage
def texel_valid_area(param: ParamLike, resolution: int) -> np.ndarray:
    """Fraction of each texel's uv area inside the valid region, (F, H, W) float64 in [0, 1].

    1 everywhere for parameterizations without invalid texels. A parameterization whose
    ``invalid_region`` is ``"disc"`` holds the sphere on the disc inscribed in each face,
    ``(2u - 1)² + (2v - 1)² <= 1``; its fractions are exact integrals of the unit
    density over the disc part of each texel (``param.disc``). Any other valid region,
    or a ``valid`` that is not that disc (checked at the texel centres), raises
    NotImplementedError.
    """
    p = params.resolve(param)
    shape = p.shape(resolution)
    if p.invalid_region is None:
        return np.ones(shape)
    if p.invalid_region != "disc":
        raise NotImplementedError(f"{p.name}: no exact valid area for a valid region of kind "
                                  f"{p.invalid_region!r}")
    # the exact disc integral holds only if the valid region is that disc: check it
    face, uv = texel_centers(p, resolution)
    x, y = 2.0 * np.array(uv.x, dtype=np.float64) - 1.0, 2.0 * np.array(uv.y, dtype=np.float64) - 1.0
    r2 = x * x + y * y
    clear = np.abs(r2 - 1.0) > 1e-4  # away from the rim, where float32 may round either way
    if not np.array_equal(np.array(p.valid(face, uv), dtype=bool)[clear], (r2 <= 1.0)[clear]):
        raise NotImplementedError(f"{p.name}: valid region is not the inscribed disc; "
                                  "texel_valid_area has no exact formula for it")
    return np.broadcast_to(texel_disc_area_fractions(resolution), shape).copy()


def texel_usage(param: ParamLike, resolution: int) -> float:
    """Fraction of the stored texel area that holds the sphere, in (0, 1].

    π/4 for the disc layouts (a disc in a square), 1 otherwise.
    """
    return float(np.mean(texel_valid_area(param, resolution)))


# ------------------------------------------------------ solid-angle stats
def solid_angle_stats(param: ParamLike, resolution: int) -> tuple[float, float]:
    """``(max / min, max / mean)`` of the exact texel solid angles over the texels
    that lie wholly inside the valid region."""
    p = params.resolve(param)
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
    InputError
        If N does not suit the parameterization (``check_resolution``).
    """
    p = params.resolve(param)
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
    ll = LatLong()
    u, v = ll.texel_centers_uv(ll.face_shape(height))
    uv = mi.Point2f(mi.Float(u.ravel()), mi.Float(v.ravel()))
    return ll.map_to_direction(dr.zeros(mi.UInt32, dr.width(uv)), uv)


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
    p = params.resolve(param)
    values = np.asarray(values)
    n = values.shape[1]
    if values.shape != p.shape(n):
        raise ValueError(f"{p.name}: values of shape {values.shape} are not one per texel "
                         f"(resolution {n} has {p.shape(n)})")
    face, uv = p.direction_to_map(latlong_directions(height))
    row, col = p.texel_index(np.array(uv.x, dtype=np.float64), np.array(uv.y, dtype=np.float64), values.shape[1:])
    return values[np.array(face, dtype=np.int64), row, col].reshape(height, 2 * height)


# ------------------------------------------------------ the analyze command
#: Rows of the lat-long views of per-texel quantities in the heatmaps.
VIEW_ROWS = 256
#: The keys of each parameterization's figures in ``analyze --json``.
JSON_KEYS = ("solid_angle_max_over_min", "solid_angle_max_over_mean", "anisotropy_max",
             "texel_usage", "texel_count", "resolution")


def _json_value(x):
    """JSON has no infinity: an unbounded figure is null."""
    return None if isinstance(x, float) and not math.isfinite(x) else x


def stats_json(stats: dict) -> dict:
    """``{name: TexelStats}`` -> the ``analyze --json`` object (:data:`JSON_KEYS` each)."""
    return {name: {k: _json_value(s.as_dict()[k]) for k in JSON_KEYS} for name, s in stats.items()}


def write_analysis_heatmaps(out_dir: Path, p: Parameterization, resolution: int, anisotropy) -> list[Path]:
    """Heatmaps of texel solid angle and anisotropy of ``p`` at N, on the map and on
    a lat-long view of the sphere (PNG + EXR each); returns the files written."""
    from .heatmap import save_heatmap, save_texel_heatmap

    omega = p.texel_solid_angles(resolution)
    shown = p.texel_valid(resolution)
    # the colour range of the statistics: texels wholly inside the valid region (the
    # slivers on a disc's rim, down to 1e-15 sr, fall below it)
    whole = omega[p.texel_wholly_valid(resolution)]
    omega_range = dict(vmin=float(whole.min()), vmax=float(whole.max()))
    where = f"{p.name}, N = {resolution}"
    written = []
    written += save_texel_heatmap(out_dir / f"{p.name}_solid_angle.png", p, omega,
                                  f"Texel solid angle, {where}", "sr per texel", mask=shown, log=True,
                                  **omega_range)
    written += save_heatmap(out_dir / f"{p.name}_solid_angle_sphere.png",
                            latlong_view(p, np.where(shown, omega, np.nan), VIEW_ROWS),
                            f"Texel solid angle seen from the sphere (lat-long), {where}",
                            "sr per texel", log=True, **omega_range)
    written += save_texel_heatmap(out_dir / f"{p.name}_anisotropy.png", p, anisotropy,
                                  f"Texel anisotropy, {where}", "σ_max / σ_min",
                                  mask=~np.isnan(anisotropy), log=True)
    written += save_heatmap(out_dir / f"{p.name}_anisotropy_sphere.png",
                            latlong_view(p, anisotropy, VIEW_ROWS),
                            f"Texel anisotropy seen from the sphere (lat-long), {where}",
                            "σ_max / σ_min", log=True)
    return written


def run_analysis(names, resolution: int, out_dir: Path | None = None,
                 progress: Callable[[str], ContextManager] = nullcontext
                 ) -> tuple[dict[str, TexelStats], list[Path]]:
    """:func:`analyze` each named parameterization at ``resolution`` (all checked first),
    writing :func:`write_analysis_heatmaps` under ``out_dir`` if given.

    ``progress(label)`` is a context manager around each one's work (a spinner, say).
    Returns ``({name: TexelStats}, files written)``.
    """
    from ..limits import check_grid

    todo = [check_grid(name, resolution, work="analysis") for name in names]  # before any work
    stats, written = {}, []
    for p in todo:
        with progress(f"analysing {p.name} at N = {resolution}"):
            anisotropy = texel_anisotropy(p, resolution)
            stats[p.name] = analyze(p, resolution, anisotropy=anisotropy)
            if out_dir is not None:
                written += write_analysis_heatmaps(out_dir, p, resolution, anisotropy)
    return stats, written
