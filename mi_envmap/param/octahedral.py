"""Octahedral map (Engelhardt & Dachsbacher 2008) and the square fold both octahedral
maps share.

Map frame: +Y is the pole. A unit direction d is projected onto the octahedron
|x| + |y| + |z| = 1; its (x, z) are the square coordinates (p, q) in [-1, 1]² for the
upper hemisphere (the inner diamond |p| + |q| <= 1), and the lower hemisphere is
folded out into the four corner triangles:

    (p, q) = (x, z) / (|x| + |y| + |z|)                       if y >= 0
    (p, q) = ((1 - |q'|) sgn p', (1 - |p'|) sgn q')           if y < 0  (p', q' as above)

with u = (p + 1) / 2 along the columns and v = (q + 1) / 2 along the rows (+Z down).
All four corners are the -Y pole. The map is continuous inside the square; its
border folds onto itself (texel (-1, j) is texel (0, N - 1 - j), and so on), which is
how the one-texel padding is filled.

Jacobian: a point P on the octahedron has dω = dA_pq / |P|³, so
dω = 4 / |P|³ du dv, from 4 at the poles to 12 sqrt(3) at the face centres:
max/min = 3 sqrt(3). Texel solid angles are exact: every texel is split along the
diagonal parallel to its quadrant's fold into two triangles, each flat on one
octahedron face, whose solid angle is that of a spherical triangle (Van Oosterom &
Strackee 1983). This needs an even N, so that no texel straddles an axis.
"""

from __future__ import annotations

import drjit as dr
import mitsuba as mi
import numpy as np

from .base import Parameterization
from .layouts import single

#: The one layout of the square maps (octahedral, equal-area): the face as its image.
SQUARE = single("square")


def _sign(x):
    return dr.select(x >= 0.0, 1.0, -1.0)


def direction_to_octahedral(d: mi.Vector3f) -> mi.Point2f:
    """Unit directions (map frame, +Y pole) -> uv in [0, 1]^2."""
    inv = dr.rcp(dr.abs(d.x) + dr.abs(d.y) + dr.abs(d.z))
    p, q = d.x * inv, d.z * inv
    lower = d.y < 0.0
    p, q = (dr.select(lower, (1.0 - dr.abs(q)) * _sign(p), p),
            dr.select(lower, (1.0 - dr.abs(p)) * _sign(q), q))
    return mi.Point2f(0.5 * (p + 1.0), 0.5 * (q + 1.0))


def octahedral_point(uv):
    """uv -> point on the octahedron |x| + |y| + |z| = 1 (unnormalised direction)."""
    p, q = 2.0 * uv.x - 1.0, 2.0 * uv.y - 1.0
    y = 1.0 - dr.abs(p) - dr.abs(q)
    lower = y < 0.0
    x = dr.select(lower, (1.0 - dr.abs(q)) * _sign(p), p)
    z = dr.select(lower, (1.0 - dr.abs(p)) * _sign(q), q)
    return mi.Vector3f(x, y, z)


def octahedral_to_direction(uv: mi.Point2f) -> mi.Vector3f:
    """uv in [0, 1]^2 -> unit directions."""
    return dr.normalize(octahedral_point(uv))


def octahedral_jacobian(uv: mi.Point2f) -> mi.Float:
    """dω/(du dv) = 4 / |P|³, P the octahedron point."""
    r2 = dr.squared_norm(octahedral_point(uv))
    return 4.0 * dr.rsqrt(r2) / r2


def _octahedral_point_np(p, q):
    y = 1.0 - np.abs(p) - np.abs(q)
    sp, sq = np.where(p >= 0, 1.0, -1.0), np.where(q >= 0, 1.0, -1.0)
    x = np.where(y < 0, (1.0 - np.abs(q)) * sp, p)
    z = np.where(y < 0, (1.0 - np.abs(p)) * sq, q)
    return np.stack([x, y, z], axis=-1)


def spherical_triangle_solid_angle(a, b, c):
    """Solid angle of the triangles (a, b, c) seen from the origin, (..., 3) arrays, float64."""
    la, lb, lc = (np.linalg.norm(v, axis=-1) for v in (a, b, c))
    num = np.abs(np.einsum("...i,...i", a, np.cross(b, c)))
    den = (la * lb * lc + np.einsum("...i,...i", a, b) * lc + np.einsum("...i,...i", a, c) * lb
           + np.einsum("...i,...i", b, c) * la)
    return 2.0 * np.arctan2(num, den)


def octahedral_texel_solid_angles(n: int) -> np.ndarray:
    """Exact texel solid angles of an N x N octahedral map (N even), (N, N)."""
    e = np.linspace(-1.0, 1.0, n + 1)
    p0, p1 = np.meshgrid(e[:-1], e[:-1])[0], np.meshgrid(e[1:], e[1:])[0]
    q0, q1 = np.meshgrid(e[:-1], e[:-1])[1], np.meshgrid(e[1:], e[1:])[1]
    corners = {k: _octahedral_point_np(p, q) for k, (p, q) in
               {"00": (p0, q0), "10": (p1, q0), "01": (p0, q1), "11": (p1, q1)}.items()}
    # in quadrants where sgn p == sgn q the fold |p| + |q| = 1 runs from (1,0)-(0,1):
    # parallel to the texel diagonal 10-01; elsewhere to the diagonal 00-11
    same_sign = (p0 + p1 > 0) == (q0 + q1 > 0)
    m = same_sign[..., None]
    first = (np.where(m, corners["10"], corners["00"]), np.where(m, corners["01"], corners["11"]))
    other_a = np.where(m, corners["00"], corners["10"])
    other_b = np.where(m, corners["11"], corners["01"])
    return (spherical_triangle_solid_angle(first[0], first[1], other_a)
            + spherical_triangle_solid_angle(first[0], first[1], other_b))


def square_fold_pad(texels: np.ndarray) -> np.ndarray:
    """One-texel border for maps whose square edges fold onto themselves (octahedral, equiarea).

    Texel (-1, j) is texel (0, N-1-j) (mirrored along the edge), and each border corner
    is the diagonally opposite corner texel (all four corners are the same pole).
    """
    out = np.pad(texels, ((0, 0), (1, 1), (1, 1), (0, 0)))
    out[:, 0, 1:-1] = texels[:, 0, ::-1]
    out[:, -1, 1:-1] = texels[:, -1, ::-1]
    out[:, 1:-1, 0] = texels[:, ::-1, 0]
    out[:, 1:-1, -1] = texels[:, ::-1, -1]
    out[:, 0, 0] = texels[:, -1, -1]
    out[:, 0, -1] = texels[:, -1, 0]
    out[:, -1, 0] = texels[:, 0, -1]
    out[:, -1, -1] = texels[:, 0, 0]
    return out


def square_fold_seam_distance(d: mi.Vector3f) -> mi.Float:
    """Octahedral and equal-area maps: their square's edges are the lower half-circles
    x = 0 and z = 0 (y < 0), folded onto themselves; every corner is the -Y pole."""
    ax, az = dr.abs(d.x), dr.abs(d.z)
    below = dr.minimum(dr.safe_asin(ax), dr.safe_asin(az))
    # from the upper hemisphere the nearest points of those half-circles lie on the equator
    above = dr.minimum(dr.safe_acos(ax), dr.safe_acos(az))
    return dr.select(d.y < 0.0, below, above)


class Octahedral(Parameterization):
    name = "octahedral"
    face_count = 1
    description = "octahedral map, Engelhardt & Dachsbacher 2008 (N x N)"
    face_names = ("octahedral",)
    layouts = (SQUARE,)
    even_resolution = "texels may not straddle the square's axes"
    min_mip_resolution = 2
    # |P| has a kink where the octahedron's edges cross the square's axes (and along
    # the inner diamond, which runs diagonally through texels and is not split)
    kink_lines = ((0.5,), (0.5,))
    folded = True
    invalid_region = None
    perspective_faces = False
    mitsuba_envmap = False
    follows_viewer = False
    singular_directions = np.zeros((0, 3))
    singular_zone = 0.0
    jacobian_rim_factor = False
    conventions = {}
    padding = (1, 1, 1, 1)

    def direction_to_map(self, d):
        return dr.zeros(mi.UInt32, dr.width(d)), direction_to_octahedral(d)

    def map_to_direction(self, face, uv):
        return octahedral_to_direction(uv)

    def jacobian(self, face, uv):
        return octahedral_jacobian(uv)

    def texel_solid_angles(self, resolution):
        self.check_resolution(resolution)
        return octahedral_texel_solid_angles(resolution)[None]

    def seam_distance(self, d):
        return square_fold_seam_distance(d)

    def pad(self, texels):
        return square_fold_pad(texels)
