"""OpenGL sphere map (the image of a mirror ball seen from far away).

Map frame: the viewer looks down -Z at the ball, +Y is up in the image and +X to the
right. For a unit direction r (the reflected direction),

    m = sqrt(r_x² + r_y² + (r_z + 1)²) = 2 cos(θ/2),  θ = angle between r and +Z,
    s = r_x / (2m) + 1/2,   t = r_y / (2m) + 1/2,

(GL_SPHERE_MAP). Files store the top row first, so ``u = s`` and ``v = 1 - t``.
The disc radius of r is sin(θ/2): this is Lambert's azimuthal equal-area projection,
so the Jacobian is constant, dω = 16 du dv, inside the disc of radius 1/2 around
(1/2, 1/2); 78.5 % (π/4) of the texels are used.

The singular direction: r = (0, 0, -1), straight behind the ball, maps to the whole
rim. ``direction_to_sphere`` sends it (and any r whose m underflows) to the rim point
(1/2, 1) - the bottom of the disc - so it stays inside [0, 1]²; ``sphere_to_direction``
of any rim point returns (0, 0, -1). Next to that direction float32 uv cannot resolve
directions: at angle ε from it the disc radius is 1 - ε²/8, and one float32 step of u
there (6e-8) is 4.8e-7 / ε rad. The round trip's error is at most about 1.1e-6 / ε rad
(measured), below 1e-5 rad beyond 6 degrees; the tests hold it to that bound.
Rounding would also put some of those directions a hair outside the disc (a sixth of
the float32 directions within 1e-3 rad of it: Jacobian 0 there, so an emitter's pdf 0
for directions its sampler draws); those are pulled back to the disc radius
:data:`~mi_envmap.param.disc.RIM_RADIUS`, which keeps every direction inside.
"""

from __future__ import annotations

import math

import drjit as dr
import mitsuba as mi
import numpy as np

from .base import STRETCHED_ANISOTROPY
from .disc import DiscMap, disc_valid, onto_disc, texel_disc_integrals
from .layouts import single


def direction_to_sphere(d: mi.Vector3f) -> mi.Point2f:
    """Unit directions (map frame) -> uv in the disc of radius 1/2 around (1/2, 1/2)."""
    # m² = 2 (1 + r_z) for unit r; the sum of squares keeps precision where r_z ~ -1
    m = dr.sqrt(dr.square(d.x) + dr.square(d.y) + dr.square(d.z + 1.0))
    singular = m < 1e-30
    inv_2m = dr.select(singular, 0.0, 0.5 * dr.rcp(m))
    u = d.x * inv_2m + 0.5
    v = 1.0 - dr.select(singular, 0.0, d.y * inv_2m + 0.5)
    # rounding puts some directions next to the singular one a hair outside the rim
    return onto_disc(mi.Point2f(u, v))


def sphere_to_direction(uv: mi.Point2f) -> mi.Vector3f:
    """uv in the disc -> unit directions; points on or outside the rim give (0, 0, -1)."""
    x = 2.0 * uv.x - 1.0
    y = 1.0 - 2.0 * uv.y
    rho2 = dr.minimum(dr.square(x) + dr.square(y), 1.0)
    # disc radius ρ = sin(θ/2): r = (2 x cos(θ/2), 2 y cos(θ/2), 1 - 2 ρ²)
    k = 2.0 * dr.safe_sqrt(1.0 - rho2)
    return mi.Vector3f(k * x, k * y, 1.0 - 2.0 * rho2)


def sphere_edge_integral(p, t):
    """∫_0^t G(p / cos φ) dφ for G(ρ) = 2ρ² (density 4 per unit disc area)."""
    return 2.0 * p * p * np.tan(t)


class SphereMap(DiscMap):
    name = "sphere"
    face_count = 1
    description = "OpenGL sphere map / mirror ball (N x N disc)"
    face_names = ("sphere",)
    layouts = (single("disc", aliases=("mirror-ball",)),)
    follows_viewer = True
    mitsuba_envmap = False
    perspective_faces = False
    #: behind the ball: the one direction that maps to the whole rim
    singular_directions = np.array([[0.0, 0.0, -1.0]])
    #: the texels' anisotropy 1 / cos²(θ/2) ~ 4 / ε² about the singular direction exceeds
    #: 16 within ε = 2 asin(1/4) (29 degrees)
    singular_zone = 2.0 * math.asin(1.0 / math.sqrt(STRETCHED_ANISOTROPY))
    conventions = {}
    jacobian_rim_factor = False  # equal-area: dω/dA = 4 up to the rim
    kink_lines = ((), ())
    folded = False
    min_mip_resolution = 1
    padding = (1, 1, 1, 1)

    def direction_to_map(self, d):
        return dr.zeros(mi.UInt32, dr.width(d)), direction_to_sphere(d)

    def map_to_direction(self, face, uv):
        return sphere_to_direction(uv)

    def jacobian(self, face, uv):
        return dr.select(disc_valid(uv), 16.0, 0.0)

    def jacobian_continued(self, face, uv):
        return dr.full(mi.Float, 16.0, dr.width(uv))

    def seam_distance(self, d):
        """The singular direction (0, 0, -1), behind the ball."""
        return dr.atan2(dr.sqrt(dr.square(d.x) + dr.square(d.y)), -d.z)

    def texel_solid_angles(self, resolution):
        return texel_disc_integrals(resolution, sphere_edge_integral, 2.0)[None]
