"""Angular map (Debevec's light-probe map): the mirror ball's view, with the distance
from the centre proportional to the angle from the centre direction.

Map frame: as the sphere map's, the viewer looks down -Z at the ball, +Y up and +X to the
right in the image; the centre of the disc is +Z, the direction back to the camera that
photographed the ball. A unit direction d at angle θ = acos(d_z) from +Z lands at

    (x, y) = (θ / π) (d_x, d_y) / sqrt(d_x² + d_y²),    u = (x + 1) / 2,  v = (1 - y) / 2,

so the disc radius is r = θ / π where the sphere map's is sin(θ/2): a mirror-ball
photograph warped radially from sin(θ/2) to θ/π is an angular map of the same scene. The
rim is the one direction behind the ball, (0, 0, -1), as for the sphere map:
``direction_to_angular`` sends it to the rim point (1/2, 1) and ``angular_to_direction``
of any rim point returns it.

Jacobian: dω = sin θ dθ dφ with θ = π r, so dω/(dx dy) = π sin(π r) / r = π² sin θ / θ,
and dω = 4 π² sin θ / θ du dv: 4 π² at the centre, falling to 0 at the rim (texel solid
angle max/min grows without bound with N). Anisotropy: the radial stretch is π per unit
r, the tangential one π sin θ / θ, so texels stretch by θ / sin θ, without bound towards
the rim. Texel solid angles are exact integrals of the density over each texel's part
inside the disc (``param.disc``): the edge integral ∫_0^t G(p / cos φ) dφ with
G(ρ) = 1 - cos(π ρ) has no elementary form; with p / cos φ = p cosh w it is the integral
of the smooth G(p cosh w) / cosh w over w in [0, asinh(tan t)], done by Gauss-Legendre
quadrature to float64 rounding (1e-14 against adaptive quadrature).
"""

from __future__ import annotations

import math

import drjit as dr
import mitsuba as mi
import numpy as np
from scipy import optimize

from .base import STRETCHED_ANISOTROPY
from .disc import DiscMap, disc_valid, onto_disc, texel_disc_integrals
from .layouts import single

_LEGENDRE = np.polynomial.legendre.leggauss(32)
#: Gauss-Legendre nodes and weights on [0, 1] for the edge integrals.
_NODES, _WEIGHTS = 0.5 * (_LEGENDRE[0] + 1.0), 0.5 * _LEGENDRE[1]

#: Taylor coefficients in x² of sin(π x) / x and of cos(π x), for |x| <= 1/2: the first
#: terms left out are below 1e-9 and 7e-9 there.
_SIN_PI_OVER_X = tuple((-1) ** k * math.pi ** (2 * k + 1) / math.factorial(2 * k + 1) for k in range(7))
_COS_PI = tuple((-1) ** k * math.pi ** (2 * k) / math.factorial(2 * k) for k in range(7))


def _even_poly(coefficients, x2):
    """sum_k c_k x^(2k) from x² (Horner)."""
    acc = coefficients[-1]
    for c in reversed(coefficients[:-1]):
        acc = dr.fma(acc, x2, c)
    return acc


def _from_nearer_end(r):
    """(beyond, δ) for r in [0, 1.5]: δ = r up to 1/2, else 1 - r (exact in float32),
    |δ| <= 1/2, so that sin(π r) = sin(π δ) and cos(π r) = ±cos(π δ)."""
    beyond = r > 0.5
    return beyond, dr.select(beyond, 1.0 - r, r)


def _sin_pi_over_r(r):
    """sin(π r) / r for r in (0, 1.5] (π at r = 0), to float32 round-off relative to the
    value also next to r = 1, where it vanishes (dr.sin(dr.pi * r) is -8.7e-8 at r = 1)."""
    beyond, delta = _from_nearer_end(r)
    return _even_poly(_SIN_PI_OVER_X, dr.square(delta)) * dr.select(beyond, delta * dr.rcp(r), 1.0)


def _cos_pi(r):
    """cos(π r) for r in [0, 1.5]."""
    beyond, delta = _from_nearer_end(r)
    cos = _even_poly(_COS_PI, dr.square(delta))
    return dr.select(beyond, -cos, cos)


def direction_to_angular(d: mi.Vector3f) -> mi.Point2f:
    """Unit directions (map frame) -> uv in the disc of radius 1/2 around (1/2, 1/2)."""
    # the azimuth from (d_x, d_y) scaled by their largest: squares of tiny components
    # would be float32 denormals, with too few digits next to +Z and -Z
    big = dr.maximum(dr.abs(d.x), dr.abs(d.y))
    axis = big < 1e-30  # on the axis to float32 precision (1 / big would overflow below 3e-39)
    inv_big = dr.select(axis, 0.0, dr.rcp(big))
    ax, ay = d.x * inv_big, d.y * inv_big
    norm = dr.sqrt(dr.square(ax) + dr.square(ay))  # in [1, sqrt 2] off the axis
    theta = dr.atan2(big * norm, d.z)
    k = dr.select(axis, 0.0, theta * dr.inv_pi * dr.rcp(norm))  # r / |(ax, ay)|
    x = ax * k
    y = dr.select(axis & (d.z < 0.0), -1.0, ay * k)  # behind the ball: the rim's bottom
    # rounding puts some directions next to the one behind the ball a hair outside the rim
    return onto_disc(mi.Point2f(0.5 * x + 0.5, 0.5 - 0.5 * y))


def angular_to_direction(uv: mi.Point2f) -> mi.Vector3f:
    """uv in the disc -> unit directions; points on or outside the rim give (0, 0, -1)."""
    x = 2.0 * uv.x - 1.0
    y = 1.0 - 2.0 * uv.y
    r = dr.minimum(dr.sqrt(dr.square(x) + dr.square(y)), 1.0)
    k = dr.select(r < 1.0, _sin_pi_over_r(r), 0.0)  # sin θ / r
    return mi.Vector3f(k * x, k * y, _cos_pi(r))


def angular_density(r):
    """dω/(du dv) = 4 π sin(π r) / r at disc radius r in [0, 1] (4 π² at the centre, 0 on
    the rim, as 1 - r² vanishes there)."""
    return 4.0 * dr.pi * dr.maximum(_sin_pi_over_r(r), 0.0)


def angular_density_rest(r):
    """The density over its rim factor, 4 π sin(π r) / (r (1 - r²)), for r in [0, sqrt 2]:
    smooth and > 0, 2 π² on the rim and continued past it. Beyond r = 1/2 it is written
    with δ = 1 - r as 4 π (sin(π δ) / δ) / (r (1 + r))."""
    beyond, delta = _from_nearer_end(r)
    sin_over = _even_poly(_SIN_PI_OVER_X, dr.square(delta))  # sin(π δ) / δ
    return 4.0 * dr.pi * sin_over * dr.rcp(dr.select(beyond, r * (1.0 + r), 1.0 - dr.square(r)))


def angular_edge_integral(p, t):
    """∫_0^t G(p / cos φ) dφ for G(ρ) = 1 - cos(π ρ) (density π sin(π r) / r per unit disc
    area, G(1) = 2), for p >= 0 and 0 <= t <= π/2 (arrays that broadcast), float64."""
    p, t = np.broadcast_arrays(np.asarray(p, dtype=np.float64), np.asarray(t, dtype=np.float64))
    span = np.where(p > 0.0, np.arcsinh(np.tan(np.minimum(t, 0.5 * np.pi))), 0.0)
    total = np.zeros(p.shape)
    for node, weight in zip(_NODES, _WEIGHTS):  # 32 nodes, each over the whole arrays
        c = np.cosh(node * span)
        total += weight * (1.0 - np.cos(np.pi * p * c)) / c
    return span * total


class AngularMap(DiscMap):
    name = "angular"
    face_count = 1
    description = "angular map / light probe, Debevec (N x N disc, radius proportional to angle)"
    face_names = ("angular",)
    layouts = (single("disc", aliases=("angular", "light-probe")),)
    follows_viewer = True
    jacobian_rim_factor = True
    mitsuba_envmap = False
    perspective_faces = False
    #: behind the ball: the one direction that maps to the whole rim
    singular_directions = np.array([[0.0, 0.0, -1.0]])
    #: the texels' anisotropy θ / sin θ ~ π / ε about the singular direction exceeds 16
    #: within the root of (π - ε) / sin ε = 16 (10.6 degrees)
    singular_zone = float(optimize.brentq(lambda e: (math.pi - e) / math.sin(e) - STRETCHED_ANISOTROPY,
                                          1e-6, 1.0))
    conventions = {}
    kink_lines = ((), ())
    folded = False
    min_mip_resolution = 1
    padding = (1, 1, 1, 1)

    def direction_to_map(self, d):
        return dr.zeros(mi.UInt32, dr.width(d)), direction_to_angular(d)

    def map_to_direction(self, face, uv):
        return angular_to_direction(uv)

    def _radius(self, uv):
        return dr.sqrt(dr.square(2.0 * uv.x - 1.0) + dr.square(2.0 * uv.y - 1.0))

    def jacobian(self, face, uv):
        return dr.select(disc_valid(uv), angular_density(self._radius(uv)), 0.0)

    def jacobian_continued(self, face, uv):
        return angular_density_rest(self._radius(uv))

    def seam_distance(self, d):
        """The singular direction (0, 0, -1), behind the ball."""
        return dr.atan2(dr.sqrt(dr.square(d.x) + dr.square(d.y)), -d.z)

    def texel_solid_angles(self, resolution):
        return texel_disc_integrals(resolution, angular_edge_integral, 2.0)[None]
