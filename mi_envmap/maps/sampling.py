"""Importance sampling of environment maps, one sampler per parameterization.

Lat-long maps use Mitsuba's own warp (:class:`LatLongSampler`), sample for sample
what Mitsuba's ``envmap`` draws. Every other parameterization uses
:class:`CellSampler`:

* Its *cells* are those of the dual grid (corners on the texel centres) of every face,
  clipped to the face and split along the Jacobian's kinks (``param.kink_lines``).
  Inside a cell the bilinear radiance lookup is one bilinear patch, so its
  luminance ``L`` is the bilinear interpolant of the cell's corner values.
* The density in uv is ``p = L D / total`` on the valid region, where ``D`` is the
  bilinear interpolant of the Jacobian at the cell's corners
  (``param.jacobian_continued``). A sample's weight, radiance over the density per
  steradian, is then ``rgb / L * total * J / D``: its luminance ``total * J / D``
  varies only with the Jacobian's curvature inside a cell, whatever the map holds.
* One ``DiscreteDistribution2D`` picks a cell by its exact mass; the point inside it
  inverts the marginal CDF along one axis and then the conditional one along the
  other (polynomials, inverted with a few safeguarded Newton steps), so the density
  of the samples is ``p`` to float32 round-off.
* On the disc layouts (sphere, dual paraboloid) a cell on the rim holds only its part
  inside the disc: its mass integrates L D over the valid part of each smooth piece
  of its σ range (Gauss-Legendre, 12 nodes: float64 round-off; the tests check closed
  forms). Sampling one takes a symbolic branch that other cells skip: the conditional
  range ends on the circle, and the marginal CDF is that of the polynomial through the
  piece's marginal at 4 Gauss nodes (within 7e-6 of the cell's mass at N = 2, 2e-7 at
  N >= 8). No sample falls outside the disc.
* A disc map whose Jacobian vanishes on the rim (``param.jacobian_rim_factor``: J =
  (1 - r²) times a smooth rest, which ``jacobian_continued`` gives) has the density
  ``L D (1 - r²)``, D the bilinear interpolant of the rest: the factor is exact, so the
  density per steradian stays bounded next to the rim (with D alone it would grow as
  1 / (1 - r) there). A cell wholly on the disc is sampled as any whole cell, from the
  explicit coefficients of its marginal (degree 4) and conditional (degree 4) densities,
  with the few Newton steps of a Jacobian D (1 - r²) that varies by at most 30 % over
  its corners (float32 round-off, ``tests/maps/test_sampling.py``); the cells next to the rim
  where it varies more (it falls to 0 on the rim) take the rim cells' way, with 6 steps:
  the conditional CDF a quintic, the marginal that of the polynomial through 6 Gauss
  nodes (exact on a whole cell).

MIS compensation (``mis_compensation``, Karlik et al. 2019, as Mitsuba's ``envmap``
has it): the sampled luminance is the map's minus its mean, clamped at 0, and the
density renormalised, so that light samples leave the dim parts to BSDF sampling.
Lat-long subtracts, as envmap, the plain mean of its texels' luminance; the cell
sampler the mean per steradian of its bilinear luminance (``∫ L D / ∫ D``) from its
corner values. Either leaves a nearly constant map alone (:func:`compensation_offset`).

Measured (``bench/sampling.py``): on Mitsuba's sparse test map baked at N = 32 the
weights' max/min is 1.0002 (sphere, equal-area) to 1.019 (octahedral, whose Jacobian
also kinks along the inner diamond, diagonally through cells); envmap's is 1.022.

Coordinates: a cell's local ``(s, t)`` in [0, 1]^2 run along u and v. A cell is
sampled in *canonical* coordinates ``(σ, ρ)``, a flip or swap of ``(s, t)``: on the
disc layouts ρ runs outwards along the axis where the cell's centre is farther from
the disc's centre, so that at most one circle bound ends the conditional range;
elsewhere ``(σ, ρ) = (s, t)``.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import drjit as dr
import mitsuba as mi
import numpy as np

from ..errors import InputError, SetupError
from ..kernels import index_in_range, opaque_uint32
from ..param.disc import onto_disc

# Rec. 709 luminance, as mitsuba's luminance() for RGB
_LUMINANCE = np.array([0.212671, 0.715160, 0.072169], dtype=np.float32)

#: Safeguarded Newton steps of an inversion from the inverse of L alone (exact where D
#: is constant), which is within O(1/N) of the root: 2 reach float32 round-off (~1e-6 of
#: a cell) while D varies by at most 30 % inside a cell, 3 while by a factor 2 (N = 2);
#: a rim piece starts from a linear density and takes 3.
_NEWTON_STEPS, _FEW_NEWTON_STEPS, _FEW_STEPS_DENSITY_RATIO = 3, 2, 1.3
#: Newton steps of the quintic conditional CDF with the rim factor, in the cells that
#: take the rim cells' way.
_RIM_FACTOR_STEPS = 6


#: MIS compensation leaves a map alone whose luminance spread, (mean - min) / mean, is at
#: most this (a nearly constant map), as Mitsuba's envmap does.
_COMPENSATION_MIN_SPREAD = 0.01


def compensation_offset(mean: float, least: float) -> float:
    """What MIS compensation (Karlik et al. 2019, "MIS Compensation: Optimizing Sampling
    Techniques in Multiple Importance Sampling") subtracts from a map's luminance before
    it is clamped at 0: its ``mean`` (>= 0), or 0 when the map is nearly constant (its
    least luminance ``least`` within 1 % of the mean)."""
    return 0.0 if mean - least <= _COMPENSATION_MIN_SPREAD * mean else float(mean)


def luminance(texels: np.ndarray) -> np.ndarray:
    """Rec. 709 luminance of (..., 3) float32 RGB, computed in float32 like Mitsuba; a
    (..., 1) array is a luminance already (spectral variants sample what
    :func:`mi_envmap.maps.spectra.sampled_luminance` gives)."""
    if texels.shape[-1] == 1:
        return texels[..., 0].astype(np.float32)
    return (texels.astype(np.float32) @ _LUMINANCE).astype(np.float32)


# ------------------------------------------------------------------ the cell grid
@dataclass(frozen=True)
class CellGrid:
    """The sampler's cells on every face of a map: lines in u and in v (float64, from
    0 to 1), and the kink lines that are not texel centres (Python floats, for the
    cell index of a point)."""

    lines_u: np.ndarray
    lines_v: np.ndarray
    extra_u: tuple[float, ...]
    extra_v: tuple[float, ...]
    width: int
    height: int

    @property
    def shape(self) -> tuple[int, int]:
        """Cells per face, (rows, columns)."""
        return len(self.lines_v) - 1, len(self.lines_u) - 1


def cell_grid(param, resolution: int) -> CellGrid:
    """The cell grid of ``param`` at face edge N (not lat-long)."""
    _, h, w = param.shape(resolution)

    def lines(count, kinks):
        centres = (np.arange(count) + 0.5) / count
        extra = tuple(float(k) for k in kinks if not np.any(centres == k))
        return np.unique(np.concatenate([[0.0, 1.0], centres, extra])), extra

    ku, kv = param.kink_lines
    lu, eu = lines(w, ku)
    lv, ev = lines(h, kv)
    return CellGrid(lu, lv, eu, ev, w, h)


def node_luminance(param, texels: np.ndarray, grid: CellGrid) -> np.ndarray:
    """Luminance of the bilinear radiance lookup at the cell corners of every face.

    Parameters
    ----------
    param : Parameterization
        With a one-texel padding on every side.
    texels : numpy.ndarray
        (F, H, W, 3) float32, >= 0.
    grid : CellGrid

    Returns
    -------
    numpy.ndarray
        float64, (F, rows + 1, columns + 1), >= 0: at a texel centre that texel's
        luminance, on a face edge or a kink line the mean of the two nodes beside it,
        read from the padded storage as the lookup reads it.
    """
    lum = np.maximum(luminance(param.pad(texels)).astype(np.float64), 0.0)
    _, hp, wp = lum.shape

    def weights(lines, count, size):
        x = lines * count + 0.5  # padded texel coordinates (texel i centred at i + 1)
        x0 = np.clip(np.floor(x), 0, size - 2).astype(np.int64)
        return x0, x - x0

    y0, fy = weights(grid.lines_v, grid.height, hp)
    x0, fx = weights(grid.lines_u, grid.width, wp)
    rows = lum[:, y0] * (1.0 - fy)[None, :, None] + lum[:, y0 + 1] * fy[None, :, None]
    return rows[:, :, x0] * (1.0 - fx) + rows[:, :, x0 + 1] * fx


@functools.lru_cache(maxsize=16)
def density_nodes(param, resolution: int) -> np.ndarray:
    """The Jacobian at the cell corners, (1 or F, rows + 1, columns + 1), float64, > 0
    (one face when every face has the same Jacobian); cached, read-only."""
    grid = cell_grid(param, resolution)
    u, v = np.meshgrid(grid.lines_u, grid.lines_v)
    faces = []
    for f in range(param.face_count):
        jac = param.jacobian_continued(dr.full(mi.UInt32, f, u.size), mi.Point2f(u.ravel(), v.ravel()))
        faces.append(np.array(jac, dtype=np.float64).reshape(u.shape))
    same = all(np.array_equal(faces[0], other) for other in faces[1:])
    out = np.stack(faces[:1] if same else faces)
    out.flags.writeable = False
    return out


# ------------------------------------------------------ the density inside a cell
class _Xp:
    """Whole-array operations on numpy (tables) or Dr.Jit (sampling) arrays."""

    def __init__(self, jit: bool):
        self.sqrt = dr.sqrt if jit else np.sqrt
        self.select = dr.select if jit else np.where
        self.maximum = dr.maximum if jit else np.maximum
        self.clip = dr.clip if jit else np.clip


_NP, _DR = _Xp(False), _Xp(True)


def _poly(c, x):
    """sum_k c_k x^k (Horner)."""
    acc = c[-1]
    for ck in reversed(c[:-1]):
        acc = ck + x * acc
    return acc


def _poly_mul(p, q):
    """Coefficients of the product of two polynomials (coefficient lists, lowest first)."""
    out = [None] * (len(p) + len(q) - 1)
    for i, a in enumerate(p):
        for j, b in enumerate(q):
            out[i + j] = a * b if out[i + j] is None else out[i + j] + a * b
    return out


def _poly_add(p, q):
    """Coefficients of the sum of two polynomials."""
    short, long = sorted((p, q), key=len)
    return [a + b for a, b in zip(short, long)] + list(long[len(short):])


def _poly_integral(c, x):
    """∫_0^x sum_k c_k y^k dy (Horner)."""
    acc = c[-1] * (1.0 / len(c))
    for k in range(len(c) - 2, -1, -1):
        acc = c[k] * (1.0 / (k + 1)) + x * acc
    return x * acc


class _Patch:
    """The density ``L D`` over a cell in canonical coordinates (σ, ρ) in [0, 1]^2,
    from the corner values ``l`` and ``d`` ((σ, ρ) = 00, 10, 01, 11); at fixed σ it is
    ``F0 + F1 ρ + F2 ρ²``, and the luminance alone ``L0 + L1 ρ``. With ``rim`` (a
    :class:`_Rim`, for maps of ``jacobian_rim_factor``) the density is ``L D (1 - a² - b²)``,
    of degree 4 in ρ."""

    def __init__(self, l, d, rim=None):
        l00, l10, l01, l11 = l
        d00, d10, d01, d11 = d
        self.lum = ((l00, l10 - l00), (l01 - l00, l11 - l10 - l01 + l00))
        self.dens = ((d00, d10 - d00), (d01 - d00, d11 - d10 - d01 + d00))
        self.rim = rim

    @staticmethod
    def _rows(pair, s):
        (a0, a1), (b0, b1) = pair
        return a0 + a1 * s, b0 + b1 * s

    def luminance_rows(self, s):
        """(L0, L1) at σ = s."""
        return self._rows(self.lum, s)

    def rows(self, s):
        """Coefficients (F0, F1, ...) in ρ of the density at σ = s."""
        l0, l1 = self._rows(self.lum, s)
        d0, d1 = self._rows(self.dens, s)
        f = [l0 * d0, l0 * d1 + l1 * d0, l1 * d1]
        if self.rim is None:
            return f
        q = self.rim.factor_rows(s)
        return [sum(f[i] * q[k - i] for i in range(3) if 0 <= k - i < 3) for k in range(5)]

    def marginal(self, s, extent=1.0):
        """∫_0^extent density dρ at σ = s."""
        return _poly_integral(self.rows(s), extent)

    def whole_marginal(self):
        """Coefficients in σ of ∫_0^1 density dρ, the marginal of a cell whose whole ρ
        range is valid: degree 2, or 4 with the rim factor."""
        lum, dens = [list(c) for c in self.lum], [list(c) for c in self.dens]
        f = [_poly_mul(lum[0], dens[0]), _poly_add(_poly_mul(lum[0], dens[1]), _poly_mul(lum[1], dens[0])),
             _poly_mul(lum[1], dens[1])]  # in ρ, each a polynomial in σ
        if self.rim is not None:
            q = self.rim.factor_coefficients()
            f = [functools.reduce(_poly_add, [_poly_mul(f[i], q[k - i]) for i in range(3) if 0 <= k - i < 3])
                 for k in range(5)]
        return functools.reduce(_poly_add, [[c * (1.0 / (k + 1)) for c in fk] for k, fk in enumerate(f)])

    def whole_cdf(self, s):
        """∫_0^s ∫_0^1 density dρ dσ (the whole cell valid)."""
        return _poly_integral(self.whole_marginal(), s)


class _Rim:
    """A cell of a disc layout in canonical coordinates: the marginal axis a(σ) =
    a0 + σ ha and the outward axis b(ρ) = b_in + ρ hb (disc coordinates, b_in >= 0
    wherever the circle crosses the cell); the valid part is a² + b² <= 1."""

    def __init__(self, a0, ha, b_in, hb, xp: _Xp):
        self.a0, self.ha, self.b_in, self.hb, self.xp = a0, ha, b_in, hb, xp

    def extent(self, s):
        """The valid ρ range [0, extent] at σ = s, in [0, 1]."""
        xp = self.xp
        a = self.a0 + s * self.ha
        return xp.clip((xp.sqrt(xp.maximum(1.0 - a * a, 0.0)) - self.b_in) * (1.0 / self.hb), 0.0, 1.0)

    def breakpoints(self):
        """σ where the circle enters, fills, leaves filling and leaves the cell:
        the extent is 0 on [0, s1], between 0 and 1 on [s1, s2] and [s3, s4], 1 on
        [s2, s3] and 0 on [s4, 1]."""
        xp = self.xp
        outer = xp.sqrt(xp.maximum(1.0 - self.b_in * self.b_in, 0.0))
        b_out = self.b_in + self.hb
        inner = xp.sqrt(xp.maximum(1.0 - b_out * b_out, 0.0))
        inv = 1.0 / self.ha

        def at(a):
            return xp.clip((a - self.a0) * inv, 0.0, 1.0)

        return at(-outer), at(-inner), at(inner), at(outer)

    def marginal(self, patch: _Patch, s):
        """∫_0^extent L D dρ at σ = s."""
        return patch.marginal(s, self.extent(s))

    def factor_coefficients(self):
        """The rim factor 1 - a² - b² (>= 0 on the valid part) as coefficients in ρ, each
        a polynomial in σ."""
        return ([1.0 - self.a0 * self.a0 - self.b_in * self.b_in, -2.0 * self.a0 * self.ha, -self.ha * self.ha],
                [-2.0 * self.b_in * self.hb], [-self.hb * self.hb])

    def factor_rows(self, s):
        """Coefficients in ρ of the rim factor at σ = s."""
        return [_poly(c, s) for c in self.factor_coefficients()]


class _PieceRule:
    """Gauss-Legendre rule with k nodes on a piece [lo, hi] of a cell's σ range, and
    the CDF of the polynomial through the marginal at those nodes (in Legendre form).

    Where the marginal is a polynomial of degree < k (the whole cell; a rim cell's
    piece where the extent is 1) that CDF is exact; on a piece that the circle bounds
    the marginal is analytic: 4 nodes integrate it to 7e-6 of the cell's mass at N = 2,
    1e-6 at N = 4 and 2e-7 at N = 8, 12 nodes to float64 round-off.
    """

    def __init__(self, k: int):
        x, w = np.polynomial.legendre.leggauss(k)
        self.k = k
        self.nodes = tuple(float(v) for v in 0.5 * (x + 1.0))
        self.weights = tuple(float(v) for v in 0.5 * w)
        # Legendre coefficients a_j = (2j + 1)/2 sum_i w_i P_j(x_i) m_i of the interpolant
        vander = np.polynomial.legendre.legvander(x, k - 1)
        self.transform = tuple(tuple(float(v) for v in (j + 0.5) * w * vander[:, j]) for j in range(k))

    def values(self, marginal, lo, hi):
        """The marginal at the nodes of [lo, hi]."""
        return [marginal(lo + (hi - lo) * x) for x in self.nodes]

    def integral(self, values, lo, hi):
        """∫_lo^hi of the marginal (from its node values)."""
        return sum(w * v for w, v in zip(self.weights, values)) * (hi - lo)

    def invert(self, values, fraction, steps: int):
        """ξ in [0, 1] (position in the piece) where the CDF of the interpolant of the
        node values reaches ``fraction`` of the piece's integral (Dr.Jit), from the
        inverse of the linear density through its two ends (exact if it is linear)."""
        coeffs = [sum(t * v for t, v in zip(row, values)) for row in self.transform]

        def cdf(xi):
            x = 2.0 * xi - 1.0
            legendre = [1.0, x]
            for j in range(1, self.k):
                legendre.append(((2 * j + 1) * x * legendre[j] - j * legendre[j - 1]) * (1.0 / (j + 1)))
            density = sum(c * p for c, p in zip(coeffs, legendre))
            # ∫_{-1}^x P_j = (P_{j+1} - P_{j-1}) / (2j + 1) for j >= 1; the ξ range is half of x's
            value = coeffs[0] * (x + 1.0) + sum(
                coeffs[j] * (legendre[j + 1] - legendre[j - 1]) * (1.0 / (2 * j + 1)) for j in range(1, self.k))
            return 0.5 * value, density

        ends = (sum(c * (-1.0) ** j for j, c in enumerate(coeffs)), sum(coeffs))
        start = _linear_inverse(ends[0], ends[1] - ends[0], 1.0, fraction)
        return _solve(cdf, fraction * coeffs[0], mi.Float(0.0), mi.Float(1.0), start, steps)


#: The rules for the pieces of rim cells: sampling, and the cell masses; with the rim
#: factor a whole cell's marginal has degree 4, which 6 nodes interpolate exactly.
_RIM_RULE, _RIM_FACTOR_RULE, _RIM_MASS_RULE = _PieceRule(4), _PieceRule(6), _PieceRule(12)


_CASES = ("x+", "x-", "y+", "y-")


def _to_local(case: str, sigma, rho):
    """Local (s, t) of canonical (σ, ρ) for one of the four orientations: ρ along +x,
    -x, +y or -y of the disc (x = 2u - 1, y = 1 - 2v)."""
    return {"x+": (rho, 1.0 - sigma), "x-": (1.0 - rho, 1.0 - sigma),
            "y+": (sigma, 1.0 - rho), "y-": (sigma, rho)}[case]


def _corner(case: str, i: int, j: int) -> int:
    """Index (s + 2 t) of the local corner at canonical corner (σ, ρ) = (i, j)."""
    s, t = _to_local(case, i, j)
    return int(round(s)) + 2 * int(round(t))


def _orient(u0, u1, v0, v1, xp: _Xp):
    """Orientation masks (one per case) and the canonical geometry of disc cells."""
    x0, x1 = 2.0 * u0 - 1.0, 2.0 * u1 - 1.0
    y_lo, y_hi = 1.0 - 2.0 * v1, 1.0 - 2.0 * v0
    xc, yc = 0.5 * (x0 + x1), 0.5 * (y_lo + y_hi)
    along_x = abs(xc) >= abs(yc)
    positive = xp.select(along_x, xc >= 0.0, yc >= 0.0)
    masks = {"x+": along_x & positive, "x-": along_x & ~positive,
             "y+": ~along_x & positive, "y-": ~along_x & ~positive}
    a0 = xp.select(along_x, y_lo, x0)
    ha = xp.select(along_x, y_hi - y_lo, x1 - x0)
    hb = xp.select(along_x, x1 - x0, y_hi - y_lo)
    b_in = xp.select(along_x, xp.select(positive, x0, -x1), xp.select(positive, y_lo, -y_hi))
    return masks, _Rim(a0, ha, b_in, hb, xp)


def _canonical(corners, masks, xp: _Xp):
    """Canonical corner values (00, 10, 01, 11) from local ones, per orientation."""
    out = []
    for i, j in ((0, 0), (1, 0), (0, 1), (1, 1)):
        value = corners[_corner("y-", i, j)]
        for case in _CASES[:-1]:
            value = xp.select(masks[case], corners[_corner(case, i, j)], value)
        out.append(value)
    return out


def piece_masses(param, grid: CellGrid, lum: np.ndarray, dens: np.ndarray) -> np.ndarray:
    """Integral of ``L D`` in uv over the valid part of every cell, split into the
    three pieces of its σ range that :meth:`_Rim.breakpoints` bounds.

    Parameters
    ----------
    param : Parameterization
    grid : CellGrid
    lum : numpy.ndarray
        (F, rows + 1, columns + 1) luminance at the cell corners (:func:`node_luminance`).
    dens : numpy.ndarray
        (1 or F, rows + 1, columns + 1) Jacobian at the cell corners (:func:`density_nodes`).

    Returns
    -------
    numpy.ndarray
        float64, (F, rows, columns, 3), >= 0: pieces 0 and 2 lie where the circle
        bounds a rim cell (0 on square faces and inside the disc), piece 1 where the
        cell's whole ρ range is valid.
    """
    du, dv = np.diff(grid.lines_u), np.diff(grid.lines_v)

    def corners(a):
        return [a[:, :-1, :-1], a[:, :-1, 1:], a[:, 1:, :-1], a[:, 1:, 1:]]  # local 00, 10, 01, 11

    lc = corners(lum)
    dc = [np.broadcast_to(c, lc[0].shape) for c in corners(dens)]
    area = dv[None, :, None] * du[None, None, :]
    if param.invalid_region is None:
        whole = _Patch(lc, dc).whole_cdf(1.0)
        zero = np.zeros_like(whole)
        return np.stack([zero, whole, zero], axis=-1) * area[..., None]
    u0, v0 = np.meshgrid(grid.lines_u[:-1], grid.lines_v[:-1])
    u1, v1 = np.meshgrid(grid.lines_u[1:], grid.lines_v[1:])
    masks, rim = _orient(u0, u1, v0, v1, _NP)
    bounds = rim.breakpoints()
    if np.any(((bounds[0] < bounds[1]) | (bounds[2] < bounds[3])) & (rim.b_in < 0.0)):
        raise SetupError(f"{param.name}: a rim cell straddles the disc's axis")  # the orientation rule prevents it
    patch = _Patch(_canonical(lc, masks, _NP), _canonical(dc, masks, _NP),
                   rim if param.jacobian_rim_factor else None)

    def marginal(s):
        return rim.marginal(patch, s)

    pieces = [_RIM_MASS_RULE.integral(_RIM_MASS_RULE.values(marginal, lo, hi), lo, hi)
              for lo, hi in zip(bounds[:-1], bounds[1:])]
    return np.maximum(np.stack(pieces, axis=-1), 0.0) * area[..., None]


def _cell_corner_ratio(nodes: np.ndarray) -> np.ndarray:
    """max / min over the four corners of every cell of node values (..., rows + 1,
    columns + 1) >= 0: (..., rows, columns), inf or nan where a corner is 0."""
    corners = np.stack([nodes[..., :-1, :-1], nodes[..., :-1, 1:], nodes[..., 1:, :-1], nodes[..., 1:, 1:]])
    with np.errstate(divide="ignore", invalid="ignore"):
        return corners.max(axis=0) / corners.min(axis=0)


# -------------------------------------------------------------------- inversion
def _solve(cdf, target, lo, hi, x, steps: int):
    """x in [lo, hi] with cdf(x) = target, for an increasing cdf(x) -> (value,
    slope): Newton steps that fall back to bisection when a step leaves the bracket."""
    for _ in range(steps):
        value, slope = cdf(x)
        below = value < target
        lo = dr.select(below, x, lo)
        hi = dr.select(below, hi, x)
        step = x - (value - target) / slope
        x = dr.select((slope > 0.0) & (step >= lo) & (step <= hi), step, 0.5 * (lo + hi))
    return x


def _linear_inverse(a, b, extent, fraction):
    """x in [0, extent] with ∫_0^x (a + b y) dy = fraction ∫_0^extent (a + b y) dy,
    for a, a + b extent >= 0 (the stable root)."""
    q = fraction * extent * (a + 0.5 * b * extent)
    den = a + dr.sqrt(dr.maximum(a * a + 2.0 * b * q, 0.0))
    return dr.clip(dr.select(den > 0.0, 2.0 * q / den, fraction * extent), 0.0, extent)


# --------------------------------------------------------------- picking a cell
#: Buckets of a guide table per entry of the CDF it guides, and the relative margin of a
#: bucket's bounds (float32 rounding of the kernel's bucket is below 1.2e-7 relative).
_GUIDE_BUCKETS_PER_ENTRY, _GUIDE_MARGIN = 1, 1e-6


def _first_above(cdf, start, end, x, active):
    """Per lane, the first index i in ``start .. end - 1`` with ``cdf[i] > x`` (``end``
    where there is none), ``cdf`` non-decreasing there: a binary search whose bounds are
    arrays, so that its kernel does not depend on the sizes."""

    def halve(lo, hi):
        mid = (lo + hi) >> 1
        right = dr.gather(mi.Float, cdf, mid, active) <= x
        return dr.select(right, mid + 1, lo), dr.select(right, hi, mid)

    lo, hi = dr.while_loop(state=(mi.UInt32(start), mi.UInt32(end)),
                           cond=lambda lo, hi: active & (lo < hi), body=halve, label="cell search")
    return lo


def _guide_table(cdf: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Guide tables of the rows of a (rows, n) float32 array, non-decreasing along each
    row (the cutpoint method of Chen and Asau, 1974): with K = n buckets per row and the
    row's scale s = K / total (0 for a row without mass), a lane whose x falls in bucket
    k = floor(x s) finds the first index above x in ``lo_k .. hi_k`` of that row, so
    that its binary search takes one or two steps where it took log2(n) (see
    :func:`_guided_first_above`). Returns the (rows, K, 2) uint32 bounds (lo, hi) and
    the (rows,) float32 scales."""
    rows, n = cdf.shape
    buckets = n * _GUIDE_BUCKETS_PER_ENTRY
    total = cdf[:, -1]
    with np.errstate(divide="ignore"):
        scale = np.where(total > 0.0, np.float32(buckets) / total, np.float32(0.0)).astype(np.float32)
    # each entry in bucket units; lo_k counts the entries <= k (1 - m), hi_k those <= (k + 1) (1 + m)
    units = cdf.astype(np.float64) * scale.astype(np.float64)[:, None]
    first = np.clip(np.ceil(units / (1.0 - _GUIDE_MARGIN)), 0, buckets).astype(np.int64)
    last = np.clip(np.ceil(units / (1.0 + _GUIDE_MARGIN)) - 1.0, 0, buckets).astype(np.int64)
    offset = np.arange(rows, dtype=np.int64)[:, None] * (buckets + 1)

    def counts(bucket):
        found = np.bincount((offset + bucket).ravel(), minlength=rows * (buckets + 1))
        return np.cumsum(found.reshape(rows, buckets + 1), axis=1)[:, :buckets]

    lo, hi = counts(first), counts(last)
    hi[:, -1] = n  # an x at or above the top of its range (rounding): none found
    return np.stack([lo, hi], axis=-1).astype(np.uint32), scale


def _guided_first_above(cdf, guide, scale, buckets, row, start, x, active):
    """:func:`_first_above` over row ``row`` of a CDF (``start``, its first entry in
    ``cdf``) through that row's guide table (:func:`_guide_table`; ``scale`` the row's)."""
    at = 2 * (row * buckets + index_in_range(x * scale, buckets))
    # two scalar gathers: Dr.Jit makes a Vector2u gather a packet one for some table sizes
    # only, which would give maps of other sizes another kernel
    lo, hi = (dr.gather(mi.UInt32, guide, at + k, active) for k in (0, 1))
    return _first_above(cdf, start + lo, start + hi, x, active)


def _last_rises(cdf: np.ndarray) -> np.ndarray:
    """Per row of a non-decreasing (rows, n) array, the last index where it rises above
    the entry before it (0 before the first), or n - 1 where it never does."""
    rises = np.diff(cdf, axis=1, prepend=0.0) > 0.0
    n = cdf.shape[1]
    return np.where(rises.any(axis=1), n - 1 - np.argmax(rises[:, ::-1], axis=1), n - 1).astype(np.uint32)


class CellPicker:
    """Picks a cell of a (rows, columns) grid of masses in proportion to its mass, as
    ``mi.DiscreteDistribution2D.sample`` does, but with the grid's sizes as opaque values:
    Mitsuba's compiles them into the kernel as constants, one kernel per map size. Its
    searches start from guide tables (:func:`_guide_table`): the same cell, in a step or
    two per search."""

    def __init__(self, mass: np.ndarray):
        mass = np.asarray(mass, dtype=np.float64)
        rows, cols = mass.shape
        row_cdf = np.cumsum(mass.sum(axis=1)).astype(np.float32)
        cdf = np.cumsum(mass, axis=1).astype(np.float32)  # within each row
        # where a sample at the top of a range finds nothing above it: the last row (the
        # last column of each row) whose range is not empty
        last_row, last_col = _last_rises(row_cdf[None])[0], _last_rises(cdf)
        row_guide, row_scale = _guide_table(row_cdf[None])
        col_guide, col_scale = _guide_table(cdf)
        self._row_cdf = mi.Float(row_cdf)
        self._cdf = mi.Float(cdf.ravel())
        self._total = mi.Float(float(row_cdf[-1]))
        self._row_scale = mi.Float(float(row_scale[0]))
        self._col_scale = mi.Float(col_scale)
        dr.make_opaque(self._row_cdf, self._cdf, self._total, self._row_scale, self._col_scale)
        self._last_col = mi.UInt32(last_col)
        self._row_guide = mi.UInt32(row_guide.ravel())
        self._col_guide = mi.UInt32(col_guide.ravel())
        dr.make_opaque(self._last_col, self._row_guide, self._col_guide)
        self._rows, self._cols, self._last_row = opaque_uint32(rows, cols, int(last_row))
        self._row_buckets, self._col_buckets = opaque_uint32(row_guide.shape[1], col_guide.shape[1])

    @staticmethod
    def _reuse(cdf, index, start, x, active):
        """Where ``x`` lies in the range of ``index`` (first of its run at ``start``), in [0, 1)."""
        below = dr.select(index > start, dr.gather(mi.Float, cdf, dr.maximum(index, 1) - 1, active & (index > start)),
                          0.0)
        width = dr.gather(mi.Float, cdf, index, active) - below
        return dr.clip(dr.select(width > 0.0, (x - below) / width, 0.0), 0.0, dr.one_minus_epsilon(mi.Float))

    def sample(self, sample: mi.Point2f, active=True):
        """Uniform ``sample`` -> (cell (column, row), None, the sample reused in [0, 1)²):
        the row from ``sample.y``, the column in it from ``sample.x``."""
        y = sample.y * self._total
        row = dr.minimum(_guided_first_above(self._row_cdf, self._row_guide, self._row_scale, self._row_buckets,
                                             mi.UInt32(0), mi.UInt32(0), y, active), self._last_row)
        start = row * self._cols
        row_total = dr.gather(mi.Float, self._cdf, start + self._cols - 1, active)
        x = sample.x * row_total
        scale = dr.gather(mi.Float, self._col_scale, row, active)
        index = dr.minimum(_guided_first_above(self._cdf, self._col_guide, scale, self._col_buckets, row, start, x,
                                               active),
                           start + dr.gather(mi.UInt32, self._last_col, row, active))
        reused = mi.Point2f(self._reuse(self._cdf, index, start, x, active),
                            self._reuse(self._row_cdf, row, 0, y, active))
        return mi.Vector2u(index - start, row), None, reused


# --------------------------------------------------------------------- samplers
def _check_cell_param(param) -> None:
    """Refuse a parameterization the cell sampler cannot serve (SetupError, one line)."""
    if tuple(param.padding) != (1, 1, 1, 1):
        raise SetupError(f"{param.name}: the cell sampler needs a one-texel padding")
    if param.invalid_region not in (None, "disc"):
        raise SetupError(f"{param.name}: the cell sampler knows no valid region of kind "
                         f"{param.invalid_region!r}")
    if param.jacobian_rim_factor and param.invalid_region != "disc":
        raise SetupError(f"{param.name}: a rim factor needs the disc as valid region")


class CellSampler:
    """Sampling density ``L D / total`` over the cells of every face (module
    docstring). ``eval`` and ``sample`` give densities in uv, per face."""

    def __init__(self, param, texels: np.ndarray, mis_compensation: bool = False):
        _check_cell_param(param)
        self.param = param
        #: Whether the faces hold the sphere on their inscribed discs (rim cells, pieces).
        self.disc = param.invalid_region == "disc"
        #: Whether the density carries the Jacobian's factor 1 - r² (every cell sampled
        #: as a rim cell, in its canonical frame).
        self.rim_factor = bool(param.jacobian_rim_factor)
        self.faces = param.face_count
        self.grid = grid = cell_grid(param, texels.shape[1])
        self.rows, self.cols = grid.shape
        # the same sizes as opaque values for the kernels: one kernel serves every N
        self._rows, self._cols, self._width, self._height = opaque_uint32(self.rows, self.cols, grid.width, grid.height)
        dens = density_nodes(param, texels.shape[1])
        lum, pieces = self._luminance_and_pieces(node_luminance(param, texels, grid), dens, mis_compensation)
        mass = pieces.sum(axis=-1)
        self._shared_density = dens.shape[0] == 1
        steep = self._choose_newton_steps(dens)
        self._lum = mi.Float(lum.astype(np.float32).ravel())
        self._dens = mi.Float(dens.astype(np.float32).ravel())
        self._lines_u = mi.Float(grid.lines_u.astype(np.float32))
        self._lines_v = mi.Float(grid.lines_v.astype(np.float32))
        self._distr = CellPicker(mass.reshape(self.faces * self.rows, self.cols))
        self._inv_total = mi.Float(1.0 / self.total)
        dr.make_opaque(self._lum, self._dens, self._lines_u, self._lines_v, self._inv_total)
        if self.disc:
            self._set_pieces(pieces, mass, steep)

    def _luminance_and_pieces(self, lum: np.ndarray, dens: np.ndarray, mis_compensation: bool):
        """The corner luminances the density follows and their piece masses, after MIS
        compensation (``self.compensation``) and with a black map sampled by solid angle
        (``self.black``); sets ``self.total``, the masses' sum (> 0)."""
        param, grid = self.param, self.grid
        pieces = piece_masses(param, grid, lum, dens)
        #: What MIS compensation subtracted from the corner luminances (0: none).
        self.compensation = 0.0
        if mis_compensation:
            # the mean per steradian of the bilinear luminance: its integral over that of 1
            solid_angle = float(piece_masses(param, grid, np.ones_like(lum), dens).sum())
            self.compensation = compensation_offset(float(pieces.sum()) / solid_angle, float(lum.min()))
            if self.compensation > 0.0:
                lum = np.maximum(lum - self.compensation, 0.0)
                pieces = piece_masses(param, grid, lum, dens)
        total = float(pieces.sum())
        self.black = not (total > 0.0 and math.isfinite(total))
        if self.black:
            # nothing to importance sample: sample by solid angle (weights are 0 anyway)
            lum = np.ones_like(lum)
            pieces = piece_masses(param, grid, lum, dens)
            total = float(pieces.sum())
        self.total = total
        return lum, pieces

    def _choose_newton_steps(self, dens: np.ndarray):
        """Set the Newton steps of the cells' inverses from how much the Jacobian ``dens``
        varies over a cell; the mask of the cells too steep for the few steps (rim factor
        only; else False)."""
        if self.rim_factor:
            # whole cells where the Jacobian D (1 - r²) varies by more than the few steps
            # allow (next to the rim) take the rim cells' way, with its steps
            x, y = 2.0 * self.grid.lines_u - 1.0, 1.0 - 2.0 * self.grid.lines_v
            jac = dens * np.maximum(1.0 - x[None, None, :] ** 2 - y[None, :, None] ** 2, 0.0)
            self._steps, self._rim_steps = _FEW_NEWTON_STEPS, _RIM_FACTOR_STEPS
            return ~(_cell_corner_ratio(jac) <= _FEW_STEPS_DENSITY_RATIO)  # a corner on the rim: inf or nan
        ratio = float(_cell_corner_ratio(dens).max())
        # a constant Jacobian (sphere, equal-area) leaves L alone, whose inverses are exact
        self._steps = (0 if ratio == 1.0 else _FEW_NEWTON_STEPS if ratio <= _FEW_STEPS_DENSITY_RATIO
                       else _NEWTON_STEPS)
        self._rim_steps = self._steps
        return False

    def _set_pieces(self, pieces: np.ndarray, mass: np.ndarray, steep) -> None:
        """Where each disc cell's first two pieces end, as fractions of its mass, and which
        cells take the rim cells' way (on the rim, or ``steep``)."""
        ends = np.cumsum(pieces, axis=-1)[..., :2] / np.maximum(mass, 1e-300)[..., None]
        ends = ends.astype(np.float32)
        self._piece_ends = [mi.Float(ends[..., k].ravel()) for k in range(2)]
        long_way = (ends[..., 0] > 0.0) | (ends[..., 1] < 1.0) | np.broadcast_to(steep, mass.shape)
        self._long_way = mi.Bool(long_way.ravel())
        dr.make_opaque(*self._piece_ends, self._long_way)

    # ------------------------------------------------------------ cell data
    def _corners(self, face, ci, cj, active):
        """Local corner values (00, 10, 01, 11) of L and D for cell (ci, cj) of ``face``."""
        stride = self._cols + 1
        node = cj * stride + ci
        base = face * ((self._rows + 1) * stride) + node
        dbase = node if self._shared_density else base
        offsets = (0, 1, stride, stride + 1)
        lum = [dr.gather(mi.Float, self._lum, base + k, active) for k in offsets]
        dens = [dr.gather(mi.Float, self._dens, dbase + k, active) for k in offsets]
        return lum, dens

    def _cell_bounds(self, ci, cj, active):
        return (dr.gather(mi.Float, self._lines_u, ci, active), dr.gather(mi.Float, self._lines_u, ci + 1, active),
                dr.gather(mi.Float, self._lines_v, cj, active), dr.gather(mi.Float, self._lines_v, cj + 1, active))

    @staticmethod
    def _cell_index(x, count, extra, cells):
        """Cell column (or row) of x in [0, 1]: texel centres and extra lines at or below x
        (0 for a NaN x)."""
        index = index_in_range(x * count + 0.5, count + 1)
        for line in extra:
            index += dr.select(x >= line, mi.UInt32(1), mi.UInt32(0))
        return dr.minimum(index, cells - 1)

    # ---------------------------------------------------------------- eval
    def eval(self, face, uv: mi.Point2f, active=True, near=None) -> mi.Float:
        """Density in uv of :meth:`sample` at (face, uv), face in 0 .. F - 1 and uv in
        [0, 1]^2; 0 off the valid region, for another face and where uv is NaN or infinite.
        ``near`` (:meth:`sample_direction`'s): a cell's (face, ci, cj, corners, bounds),
        whose values lanes inside that very cell take instead of gathering them again."""
        active = active & (face < self.faces) & dr.isfinite(uv.x) & dr.isfinite(uv.y)
        g = self.grid
        ci = self._cell_index(uv.x, self._width, g.extra_u, self._cols)
        cj = self._cell_index(uv.y, self._height, g.extra_v, self._rows)
        if near is None:
            bounds = self._cell_bounds(ci, cj, active)
            lum, dens = self._corners(face, ci, cj, active)
        else:
            near_face, near_ci, near_cj, (near_lum, near_dens), near_bounds = near
            same = (face == near_face) & (ci == near_ci) & (cj == near_cj)
            other = active & ~same
            bounds = [dr.select(same, a, b) for a, b in zip(near_bounds, self._cell_bounds(ci, cj, other))]
            lum, dens = ([dr.select(same, a, b) for a, b in zip(mine, gathered)]
                         for mine, gathered in zip((near_lum, near_dens), self._corners(face, ci, cj, other)))
        u0, u1, v0, v1 = bounds
        s = dr.clip((uv.x - u0) / (u1 - u0), 0.0, 1.0)
        t = dr.clip((uv.y - v0) / (v1 - v0), 0.0, 1.0)

        def bilinear(c):
            return dr.lerp(dr.lerp(c[0], c[1], s), dr.lerp(c[2], c[3], s), t)

        value = bilinear(lum) * bilinear(dens) * self._inv_total
        if self.rim_factor:
            value *= dr.maximum(1.0 - dr.square(2.0 * uv.x - 1.0) - dr.square(2.0 * uv.y - 1.0), 0.0)
        if self.disc:
            active = active & self.param.valid(face, uv)
        return dr.select(active, value, 0.0)

    # -------------------------------------------------------------- sample
    def sample(self, sample: mi.Point2f, active=True):
        """Uniform ``sample`` -> (face, uv, density in uv); uv always valid."""
        return self._sample(sample, active)[:3]

    def sample_direction(self, sample: mi.Point2f, active=True):
        """As :meth:`LatLongSampler.sample_direction`; the density at the direction's
        (face, uv) comes from the sampled cell's values wherever that point lies in the
        same cell (all lanes but those ~1e-7 from a cell edge): :meth:`eval`'s, bit for bit."""
        face, uv, value, near = self._sample(sample, active)
        d, found_face, found_uv = _direction_of(self.param, face, uv)
        return found_face, found_uv, d, self.eval(found_face, found_uv, active & (value > 0.0), near)

    def _sample(self, sample: mi.Point2f, active):
        """:meth:`sample` and the sampled cell's (face, ci, cj, corners, bounds)."""
        cell, _, rs = self._distr.sample(sample, active)
        # lanes that a symbolic call masks read its opaque values as 0: no division by 0
        face = cell.y // dr.maximum(self._rows, 1)
        cj = cell.y - face * self._rows
        ci = cell.x
        lum, dens = self._corners(face, ci, cj, active)
        u0, u1, v0, v1 = self._cell_bounds(ci, cj, active)
        if self.disc:
            # rim cells take the longer way, and only they (a symbolic branch skips it elsewhere)
            index = (face * self._rows + cj) * self._cols + ci
            s, t, value = dr.if_stmt(
                args=(), cond=dr.gather(mi.Bool, self._long_way, index, active),
                true_fn=lambda: self._sample_rim_cell(lum, dens, (u0, u1, v0, v1), index, rs),
                false_fn=lambda: self._sample_whole_cell(_Patch(lum, dens, self._local_rim(u0, u1, v0, v1)), rs),
                rv_labels=("s", "t", "value"), label="rim cell")
        else:
            s, t, value = self._sample_whole_cell(_Patch(lum, dens), rs)
        uv = mi.Point2f(dr.fma(s, u1 - u0, u0), dr.fma(t, v1 - v0, v0))
        if self.disc:
            uv = onto_disc(uv)  # where float32 rounding put it a hair outside
        return face, uv, value * self._inv_total, (face, ci, cj, (lum, dens), (u0, u1, v0, v1))

    def _local_rim(self, u0, u1, v0, v1):
        """The rim factor's geometry in a cell's local (s, t), for maps of
        ``jacobian_rim_factor`` (None otherwise): a = x along s, b = y along t."""
        if not self.rim_factor:
            return None
        return _Rim(2.0 * u0 - 1.0, 2.0 * (u1 - u0), 1.0 - 2.0 * v0, -2.0 * (v1 - v0), _DR)

    def _sample_whole_cell(self, patch: _Patch, rs):
        """(s, t, density there) in a cell whose whole area is valid, in its local (s, t):
        the marginal CDF (a cubic, a quintic with the rim factor), then the conditional
        one, each from the inverse of L alone."""
        (a0, a1), (b0, b1) = patch.lum
        marginal = patch.whole_marginal()
        start = _linear_inverse(a0 + 0.5 * b0, a1 + 0.5 * b1, 1.0, rs.x)
        s = _solve(lambda x: (_poly_integral(marginal, x), _poly(marginal, x)), rs.x * _poly_integral(marginal, 1.0),
                   mi.Float(0.0), mi.Float(1.0), start, self._steps)
        t, value = _conditional(patch, s, mi.Float(1.0), rs.y, self._steps)
        return s, t, value

    def _sample_rim_cell(self, lum, dens, bounds, index, rs):
        """(s, t, density there) in rim cell ``index`` (or a steep one), in its canonical
        frame (module docstring)."""
        ends = [dr.gather(mi.Float, e, index) for e in self._piece_ends]
        masks, rim = _orient(*bounds, _DR)
        patch = _Patch(_canonical(lum, masks, _DR), _canonical(dens, masks, _DR), rim if self.rim_factor else None)
        lo, hi, fraction = self._piece(rim.breakpoints(), ends, rs.x)
        rule = _RIM_FACTOR_RULE if self.rim_factor else _RIM_RULE
        values = rule.values(lambda x: rim.marginal(patch, x), lo, hi)
        sigma = lo + (hi - lo) * rule.invert(values, fraction, _NEWTON_STEPS)
        rho, value = _conditional(patch, sigma, rim.extent(sigma), rs.y, self._rim_steps)
        s, t = _to_local("y-", sigma, rho)
        for case in _CASES[:-1]:
            cs, ct = _to_local(case, sigma, rho)
            s, t = dr.select(masks[case], cs, s), dr.select(masks[case], ct, t)
        return s, t, value

    @staticmethod
    def _piece(bounds, ends, x):
        """The piece of a rim cell's σ range that the fraction x of its mass falls in:
        (lo, hi, fraction of that piece's mass)."""
        first, second = ends
        s1, s2, s3, s4 = bounds
        in_first = x < first
        in_second = ~in_first & (x < second)
        lo = dr.select(in_first, s1, dr.select(in_second, s2, s3))
        hi = dr.select(in_first, s2, dr.select(in_second, s3, s4))
        below = dr.select(in_first, 0.0, dr.select(in_second, first, second))
        above = dr.select(in_first, first, dr.select(in_second, second, 1.0))
        width = above - below
        return lo, hi, dr.select(width > 0.0, dr.clip((x - below) / width, 0.0, 1.0), 0.5)


def _conditional(patch: _Patch, sigma, extent, fraction, steps: int):
    """ρ in [0, extent] at σ where the conditional CDF of the density reaches
    ``fraction``, and the density there."""
    f = patch.rows(sigma)
    l0, l1 = patch.luminance_rows(sigma)

    def cdf(r):
        return _poly_integral(f, r), _poly(f, r)

    start = _linear_inverse(l0, l1, extent, fraction)
    rho = _solve(cdf, fraction * cdf(extent)[0], mi.Float(0.0), extent, start, steps)
    return rho, _poly(f, rho)


class LatLongSampler:
    """Mitsuba's own ``envmap`` warp: ``Hierarchical2D0`` over the padded (W + 1) x H
    grid of luminance x sin(theta_j), shifted by half a texel in u. With
    ``mis_compensation`` the luminance is first that minus its mean over the W x H texels
    (:func:`compensation_offset`), clamped at 0, as envmap computes it."""

    def __init__(self, param, texels: np.ndarray, mis_compensation: bool = False):
        self.param = param
        h, w = texels.shape[1:3]
        self.h, self.w = h, w
        lum = np.maximum(luminance(param.pad(texels))[0], 0.0)  # (H, W + 1)
        #: What MIS compensation subtracted from the luminance (0: none).
        self.compensation = 0.0
        if mis_compensation:
            real = lum[:, :w]  # the padded column repeats column 0
            mean = float(np.float32(real.astype(np.float64).mean()))
            self.compensation = compensation_offset(mean, float(real.min()))
            lum = np.maximum(lum - np.float32(self.compensation), np.float32(0.0))
        theta_scale = np.float32(1.0) / np.float32(h - 1) * np.float32(np.pi)
        sin_theta = np.sin(np.arange(h, dtype=np.float32) * theta_scale).astype(np.float32)
        data = lum * sin_theta[:, None]
        total = float(data.astype(np.float64).sum())
        self.black = not (total > 0.0 and math.isfinite(total))
        if self.black:
            data = np.broadcast_to(sin_theta[:, None], lum.shape)
        self._warp = mi.Hierarchical2D0(np.ascontiguousarray(data, dtype=np.float32))
        self.half_texel = 0.5 / w

    def sample(self, sample: mi.Point2f, active=True):
        uv, pdf = self._warp.sample(sample, active=active)
        uv = mi.Point2f(uv.x + self.half_texel, uv.y)
        return dr.zeros(mi.UInt32, dr.width(uv)), uv, pdf

    def sample_direction(self, sample: mi.Point2f, active=True):
        """What an emitter samples: uniform ``sample`` -> (face, uv, unit map direction,
        density in uv). face, uv and the density are those of the direction, as an
        emitter's ``eval`` and ``pdf_direction`` find them (``param.direction_to_map`` of
        it, then :meth:`eval` there), not of the sampled point that float32 round-off puts
        ~1e-7 away from it: where the bilinear density is steep that moves it by up to 3e-3
        relative, and upstream's check weight == eval / pdf_direction (1e-3) would see it.
        The density is 0 where the sampled one is."""
        face, uv, pdf = self.sample(sample, active)
        d, found_face, found_uv = _direction_of(self.param, face, uv)
        return found_face, found_uv, d, self.eval(found_face, found_uv, active & (pdf > 0.0))

    def eval(self, face, uv: mi.Point2f, active=True) -> mi.Float:
        """Density in uv at uv in [0, 1]^2 (u wraps); 0 where uv is NaN or infinite."""
        known = dr.isfinite(uv.x) & dr.isfinite(uv.y)
        u = uv.x - self.half_texel
        u = dr.select(known, u - dr.floor(u), 0.0)
        v = dr.select(known, dr.clip(uv.y, 0.0, 1.0), 0.0)
        return dr.select(known, self._warp.eval(mi.Point2f(u, v), active=active & known), 0.0)


def _direction_of(param, face, uv):
    """(unit map direction, and its face and uv) of sampled map coordinates ``(face, uv)``."""
    d = param.map_to_direction(face, uv)
    found_face, found_uv = param.direction_to_map(d)
    return d, found_face, found_uv


def make_sampler(param, texels: np.ndarray, mis_compensation: bool = False):
    """The sampler for a parameterization: Mitsuba's warp for Mitsuba's own lat-long
    (``param.mitsuba_envmap``), cells otherwise; ``mis_compensation`` samples the
    luminance minus its mean, clamped at 0 (:func:`compensation_offset`)."""
    if param.mitsuba_envmap:
        return LatLongSampler(param, texels, mis_compensation)
    return CellSampler(param, texels, mis_compensation)


# ------------------------------------------------------------ random directions
def uniform_directions(n: int, seed: int = 0) -> np.ndarray:
    """``n`` directions uniform over the unit sphere (normalised Gaussian vectors).

    Parameters
    ----------
    n : int
        How many, > 0.
    seed : int
        Seed of numpy's default generator (the same seed gives the same directions).

    Returns
    -------
    numpy.ndarray
        (n, 3) float64 unit vectors.
    """
    if int(n) != n or n < 1:
        raise InputError(f"n: expected a positive integer, got {n!r}")
    g = np.random.default_rng(seed).standard_normal((int(n), 3))
    return g / np.linalg.norm(g, axis=1, keepdims=True)
