"""Maps whose faces hold the sphere on the disc inscribed in the face, and exact
integrals over the part of a square texel that lies inside that disc.

:class:`DiscMap` is the base of such parameterizations (the sphere map, the dual
paraboloid's faces): its valid region is the disc ``(2u - 1)² + (2v - 1)² <= 1`` of
every face, ``invalid_region = "disc"``.

Each stores the sphere on the unit disc of a plane (x = 2u - 1, y = 1 - 2v) with a
radially symmetric solid-angle density j(r). With
G(ρ) = ∫_0^ρ j(r) r dr, the solid angle of a region star-shaped from the origin is
∫ G(ρ_max(φ)) dφ, and along a straight edge x = p (0 <= φ <= t) this integral has a
closed form ``edge(p, t)``. A texel's value then follows by inclusion-exclusion over
the four origin-anchored rectangles of its corners. All float64 numpy.
"""

from __future__ import annotations

import drjit as dr
import mitsuba as mi
import numpy as np

from .base import Parameterization, dilate_invalid


def _quadrant_integral(a, b, edge, g1):
    """∫ j dA over [0, a] x [0, b] ∩ unit disc, for a, b >= 0.

    ``edge(p, t)`` is ∫_0^t G(p / cos φ) dφ and ``g1`` is G(1).
    """
    a = np.minimum(a, 1.0)
    b = np.minimum(b, 1.0)
    corner_inside = a * a + b * b <= 1.0
    # corner inside: split at the corner's angle
    phi_c = np.arctan2(b, a)
    inside = edge(a, phi_c) + edge(b, np.pi / 2 - phi_c)
    # corner outside: edge x = a up to the circle, the arc, then edge y = b
    alpha = np.arccos(a)
    beta = np.arcsin(b)
    outside = edge(a, alpha) + g1 * (beta - alpha) + edge(b, np.pi / 2 - beta)
    return np.where(corner_inside, inside, outside)


def _signed_corner_integral(x, y, edge, g1):
    """Signed integral over the rectangle spanned by the origin and (x, y), inside the disc."""
    return np.sign(x) * np.sign(y) * _quadrant_integral(np.abs(x), np.abs(y), edge, g1)


def rectangle_disc_integral(x0, x1, y0, y1, edge, g1):
    """∫ j dA over [x0, x1] x [y0, y1] ∩ unit disc (arrays broadcast), float64."""
    return (_signed_corner_integral(x1, y1, edge, g1) - _signed_corner_integral(x0, y1, edge, g1)
            - _signed_corner_integral(x1, y0, edge, g1) + _signed_corner_integral(x0, y0, edge, g1))


def texel_disc_integrals(n: int, edge, g1) -> np.ndarray:
    """The integral for every texel of an N x N face whose square [0,1]^2 holds the disc
    (x = 2u - 1, y = 1 - 2v); shape (N, N), rows top to bottom."""
    xs = np.linspace(-1.0, 1.0, n + 1)
    ys = np.linspace(1.0, -1.0, n + 1)  # row 0 at the top: y decreasing
    x0, x1 = xs[None, :-1], xs[None, 1:]
    y1, y0 = ys[:-1, None], ys[1:, None]
    integral = rectangle_disc_integral(x0, x1, y0, y1, edge, g1)
    # texels that miss the disc are exactly 0 (inclusion-exclusion leaves round-off there)
    nearest_x = np.clip(0.0, x0, x1)
    nearest_y = np.clip(0.0, y0, y1)
    touches = nearest_x ** 2 + nearest_y ** 2 < 1.0
    return np.where(touches, np.maximum(integral, 0.0), 0.0)


def texels_wholly_in_disc(n: int) -> np.ndarray:
    """Texels all of whose corners lie inside the unit disc, (N, N) bool."""
    e = np.linspace(-1.0, 1.0, n + 1)
    far = np.maximum(np.abs(e[:-1]), np.abs(e[1:]))  # farthest corner coordinate per column/row
    return far[None, :] ** 2 + far[:, None] ** 2 <= 1.0


def _unit_density_edge(p, t):
    """∫_0^t G(p / cos φ) dφ for the unit density, G(ρ) = ρ² / 2."""
    return 0.5 * p * p * np.tan(t)


def texel_disc_area_fractions(n: int) -> np.ndarray:
    """Fraction of each texel's area inside the disc, (N, N) float64 in [0, 1], exact."""
    # in (x, y) = (2u - 1, 1 - 2v) a texel has area 4 / N²
    area = texel_disc_integrals(n, _unit_density_edge, 0.5) / (4.0 / (n * n))
    return np.clip(area, 0.0, 1.0)


def disc_valid(uv: mi.Point2f) -> mi.Bool:
    """Inside the disc inscribed in the face (rim included)."""
    return dr.square(2.0 * uv.x - 1.0) + dr.square(2.0 * uv.y - 1.0) <= 1.0


#: The disc radius (1 at the rim) that :func:`onto_disc` pulls a point back to: float32 uv
#: of a point at this radius test inside the disc whatever the rounding (tests/param/test_param.py).
RIM_RADIUS = 1.0 - 2.0 ** -21


def onto_disc(uv: mi.Point2f) -> mi.Point2f:
    """uv as it is where :func:`disc_valid`, else pulled back along its radius to
    :data:`RIM_RADIUS`: for points that float32 rounding put a hair outside the rim."""
    x, y = 2.0 * uv.x - 1.0, 2.0 * uv.y - 1.0
    r2 = dr.square(x) + dr.square(y)
    pull = RIM_RADIUS * dr.rsqrt(dr.maximum(r2, 1.0))
    outside = r2 > 1.0
    return mi.Point2f(dr.select(outside, 0.5 * x * pull + 0.5, uv.x), dr.select(outside, 0.5 * y * pull + 0.5, uv.y))


class DiscMap(Parameterization):
    """A parameterization whose every face holds its part of the sphere on the face's
    inscribed disc; the texels off the disc hold nothing. Its padding (and the texels off
    the disc) takes the mean of the valid neighbours, two rings deep, so that no texel
    off the disc darkens a bilinear lookup next to the rim."""

    invalid_region = "disc"

    def pad(self, texels):
        n = texels.shape[1]
        valid = np.pad(self.texel_valid(n), ((0, 0), (1, 1), (1, 1)))
        padded = np.pad(texels, ((0, 0), (1, 1), (1, 1), (0, 0)))
        return dilate_invalid(padded, valid, iterations=2)

    def valid(self, face, uv):
        return disc_valid(uv)

    def onto_valid(self, face, uv):
        return onto_disc(uv)

    def texel_valid(self, resolution):
        return self.texel_solid_angles(resolution) > 0.0

    def texel_valid_fraction(self, resolution):
        return np.broadcast_to(texel_disc_area_fractions(resolution), self.shape(resolution)).copy()

    def texel_wholly_valid(self, resolution):
        return np.broadcast_to(texels_wholly_in_disc(resolution), self.shape(resolution)).copy()
