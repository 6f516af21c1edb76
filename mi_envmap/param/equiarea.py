"""Equal-area octahedral map (Clarberg 2008, "Fast equal-area mapping of the (hemi)sphere
using SIMD"), the map pbrt-v4 uses for its environment lights.

Map frame: +Y is the pole; square coordinates (p, q) = (2u - 1, 2v - 1) run along
the map frame's x and z. With a = |p|, b = |q| and the signed distance s = 1 - a - b
to the inner diamond's edge, r = 1 - |s| is the radius of the concentric ring and

    φ = π/4 ((b - a) / r + 1)   (in the quadrant),   y = sgn(s) (1 - r²),
    (x, z) = r sqrt(2 - r²) (sgn p cos φ, sgn q sin φ).

The upper hemisphere fills the inner diamond and the lower folds out into the corners,
with the same border fold as the octahedral map (texel (-1, j) is texel (0, N-1-j)).
Every texel of an N x N map covers exactly 4π / N² sr: dω = 4π du dv.

The inverse uses r = sqrt((x² + z²) / (1 + |y|)) rather than sqrt(1 - |y|), which loses
half of float32's digits next to the poles.

pbrt-v4's equal-area images (``EqualAreaSquareToSphere``: +Z the pole, u along x and v
along y, row 0 at v = 0 as here) hold the same texels in another frame: its direction
(x, y, z) is this map frame's (x, z, y). They load texel for texel with ``to_world =``
:data:`PBRT_TO_WORLD`, a mirror, or with the emitter's ``convention = "pbrt"``, which puts it
on the right of ``to_world`` (then pbrt's own light transform is the ``to_world``); a
rotation (such as the usual z-up to y-up turn) shows a mirrored environment
(tests/param/test_conventions.py, tests/param/test_file_conventions.py).
"""

from __future__ import annotations

import drjit as dr
import mitsuba as mi
import numpy as np

from .base import Parameterization
from .octahedral import SQUARE, square_fold_pad, square_fold_seam_distance


def direction_to_equiarea(d: mi.Vector3f) -> mi.Point2f:
    """Unit directions (map frame, +Y pole) -> uv in [0, 1]^2."""
    ax, az = dr.abs(d.x), dr.abs(d.z)
    r = dr.sqrt((dr.square(d.x) + dr.square(d.z)) * dr.rcp(1.0 + dr.abs(d.y)))
    phi = dr.atan2(az, ax)  # [0, π/2]
    b = r * phi * (2.0 / dr.pi)
    a = r - b
    lower = d.y < 0.0
    a, b = dr.select(lower, 1.0 - b, a), dr.select(lower, 1.0 - a, b)
    p = dr.select(d.x >= 0.0, a, -a)
    q = dr.select(d.z >= 0.0, b, -b)
    return mi.Point2f(0.5 * (p + 1.0), 0.5 * (q + 1.0))


def equiarea_to_direction(uv: mi.Point2f) -> mi.Vector3f:
    """uv in [0, 1]^2 -> unit directions."""
    p, q = 2.0 * uv.x - 1.0, 2.0 * uv.y - 1.0
    a, b = dr.abs(p), dr.abs(q)
    s = 1.0 - (a + b)
    r = 1.0 - dr.abs(s)
    phi = dr.select(r > 0.0, ((b - a) * dr.rcp(r) + 1.0) * (dr.pi / 4.0), dr.pi / 4.0)
    y = dr.select(s >= 0.0, 1.0 - dr.square(r), dr.square(r) - 1.0)
    sin_phi, cos_phi = dr.sincos(phi)
    k = r * dr.safe_sqrt(2.0 - dr.square(r))
    x = dr.select(p >= 0.0, k * cos_phi, -k * cos_phi)
    z = dr.select(q >= 0.0, k * sin_phi, -k * sin_phi)
    return mi.Vector3f(x, y, z)


#: ``to_world`` (4 x 4) of an ``equiarea`` map that holds a pbrt-v4 equal-area image: from
#: this map frame to pbrt's light frame, y and z exchanged (determinant -1). Put pbrt's own
#: light transform on its left: ``to_world = light_to_world @ PBRT_TO_WORLD``.
PBRT_TO_WORLD = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]])


class EquiArea(Parameterization):
    name = "equiarea"
    face_count = 1
    description = "equal-area octahedral map, Clarberg 2008 / pbrt-v4 (N x N)"
    face_names = ("equiarea",)
    layouts = (SQUARE,)
    conventions = {"pbrt": PBRT_TO_WORLD}
    invalid_region = None
    perspective_faces = False
    mitsuba_envmap = False
    follows_viewer = False
    singular_directions = np.zeros((0, 3))
    singular_zone = 0.0
    jacobian_rim_factor = False
    kink_lines = ((), ())
    folded = True
    min_mip_resolution = 1
    padding = (1, 1, 1, 1)

    def direction_to_map(self, d):
        return dr.zeros(mi.UInt32, dr.width(d)), direction_to_equiarea(d)

    def map_to_direction(self, face, uv):
        return equiarea_to_direction(uv)

    def jacobian(self, face, uv):
        return dr.full(mi.Float, 4.0 * dr.pi, dr.width(uv))

    def texel_solid_angles(self, resolution):
        return np.full(self.shape(resolution), 4.0 * np.pi / resolution ** 2)

    def seam_distance(self, d):
        return square_fold_seam_distance(d)

    def pad(self, texels):
        return square_fold_pad(texels)
