"""Dual paraboloid map (Heidrich & Seidel 1998): two discs, front (+Z) and back (-Z).

Map frame: face 0 (front) holds z >= 0, face 1 (back) z < 0. A direction d of face f
lands on the paraboloid's image plane at

    front: (x, y) = (-d_x, d_y) / (1 + d_z),      back: (x, y) = (d_x, d_y) / (1 - d_z),

inside the unit disc (radius tan(θ/2), θ from the face's axis); u = (x + 1)/2,
v = (1 - y)/2. Each face is what a camera at the centre looking along the face's axis
with +Y up sees, the world to the camera's right on the right (as the cube's faces and
the lat-long panorama, whose centre is the front face's axis); checked against a
Mitsuba camera render (tests/param/test_param.py). Heidrich & Seidel's formulas, (d_x, d_y) /
(1 + d_z) on the front, give the mirror image of that: the paraboloid reflector
photographed from outside, as a sphere map is the photograph of a mirror ball. The two
rims meet on the z = 0 circle.
Beyond the rim the same formulas continue into the other hemisphere, which is what
fills the texels outside each disc: a bilinear lookup next to the rim interpolates
towards what lies beyond it on the sphere, never towards black. The two discs' texel
grids do not line up along the equator, though, so the two reconstructions still
differ there by up to about one texel step: the dual paraboloid's seam. Jacobian: dω/(dx dy) = 4 / (1 + r²)², so dω = 16 / (1 + r²)² du dv;
the density ratio over a face is 4 (centre vs rim).

Files: mi-envmap 0.1.0 wrote each face mirrored (Heidrich & Seidel's image). Files written
now record ``mi_envmap_paraboloid_faces = camera`` (:data:`HEADER_FACES`); a paraboloid file
with our header but without that attribute is one of 0.1.0, and its faces are mirrored
back on reading, with one warning. Files without our header are read as camera faces.
"""

from __future__ import annotations

import drjit as dr
import mitsuba as mi
import numpy as np

from ..errors import InputError, warn
from .disc import DiscMap, disc_valid, texel_disc_integrals
from .layouts import FACES, Cell, Layout

#: Header attribute (string) of paraboloid files: how each face is oriented.
HEADER_FACES = "mi_envmap_paraboloid_faces"
#: Its value in the files written since mi-envmap 0.2.0: each face as a camera at the
#: centre sees it. (0.1.0 wrote no such attribute, and mirrored faces.)
FACES_CAMERA = "camera"

#: The two faces side by side in one image, front on the left (2N x N).
SIDE_BY_SIDE = Layout("side-by-side", rows=1, cols=2, cells=(Cell(0, 0, 0), Cell(1, 0, 1)))


def direction_to_paraboloid(d: mi.Vector3f) -> tuple[mi.UInt32, mi.Point2f]:
    """Unit directions (map frame) -> (face, uv); face 0 for z >= 0, face 1 for z < 0."""
    back = d.z < 0.0
    inv = dr.rcp(1.0 + dr.abs(d.z))
    x = dr.select(back, d.x, -d.x) * inv
    y = d.y * inv
    return dr.select(back, mi.UInt32(1), mi.UInt32(0)), mi.Point2f(0.5 * (x + 1.0), 0.5 * (1.0 - y))


def paraboloid_to_direction(face: mi.UInt32, uv: mi.Point2f) -> mi.Vector3f:
    """(face, uv) -> unit directions; outside the disc the formula continues past the rim."""
    x = 2.0 * uv.x - 1.0
    y = 1.0 - 2.0 * uv.y
    r2 = dr.square(x) + dr.square(y)
    inv = dr.rcp(1.0 + r2)
    back = face == 1
    dz = (1.0 - r2) * inv
    return mi.Vector3f(dr.select(back, 2.0 * x, -2.0 * x) * inv, 2.0 * y * inv, dr.select(back, -dz, dz))


def paraboloid_edge_integral(p, t):
    """∫_0^t G(p / cos φ) dφ for G(ρ) = 2ρ² / (1 + ρ²) (density 4 / (1 + r²)²)."""
    q = np.sqrt(1.0 + p * p)
    return (2.0 * p / q) * np.arctan(p * np.tan(t) / q)


class DualParaboloid(DiscMap):
    name = "paraboloid"
    face_count = 2
    description = "dual paraboloid, Heidrich & Seidel 1998 (2 x N x N discs)"
    face_names = ("front", "back")
    face_suffixes = (("front", "back"),)
    layouts = (SIDE_BY_SIDE, FACES)
    mitsuba_envmap = False
    follows_viewer = False
    singular_directions = np.zeros((0, 3))
    singular_zone = 0.0
    jacobian_rim_factor = False
    perspective_faces = False
    conventions = {}
    kink_lines = ((), ())
    folded = False
    min_mip_resolution = 1
    padding = (1, 1, 1, 1)

    def direction_to_map(self, d):
        return direction_to_paraboloid(d)

    def map_to_direction(self, face, uv):
        return paraboloid_to_direction(face, uv)

    def jacobian(self, face, uv):
        return dr.select(disc_valid(uv), self.jacobian_continued(face, uv), 0.0)

    def jacobian_continued(self, face, uv):
        r2 = dr.square(2.0 * uv.x - 1.0) + dr.square(2.0 * uv.y - 1.0)
        return 16.0 * dr.square(dr.rcp(1.0 + r2))

    def file_attributes(self):
        return {HEADER_FACES: FACES_CAMERA}

    def texels_from_file(self, texels, header, source):
        """Faces of a 0.1.0 file (no :data:`HEADER_FACES`) mirrored back, with a warning."""
        faces = header.get(HEADER_FACES)
        if faces is None:
            warn(f"{source}: a paraboloid map written by mi-envmap 0.1.0 (its header has no "
                 f"'{HEADER_FACES}'): its mirrored faces are read mirrored back")
            return np.ascontiguousarray(texels[:, :, ::-1])
        if str(faces).strip().lower() != FACES_CAMERA:
            raise InputError(f"{source}: unknown header attribute {HEADER_FACES} = {faces!r}; "
                             f"mi-envmap writes {FACES_CAMERA!r}")
        return texels

    def seam_distance(self, d):
        """The rims, where the two discs meet (the z = 0 circle)."""
        return dr.safe_asin(dr.abs(d.z))

    def texel_solid_angles(self, resolution):
        face = texel_disc_integrals(resolution, paraboloid_edge_integral, 1.0)
        return np.stack([face, face])

    def pad(self, texels):
        """Border and outside-disc texels take the other face's value in their direction."""
        n = texels.shape[1]
        own = super().pad(texels)  # each face's own texels, dilated past its rim
        # texel centres of the padded faces, continued past the rim into the other hemisphere
        c = (np.arange(-1, n + 1) + 0.5) / n
        u, v = np.meshgrid(c, c)
        x, y = 2.0 * u - 1.0, 1.0 - 2.0 * v
        r2 = x * x + y * y
        outside = r2 > 1.0
        # the other face sees that direction at (-x, y) / r²: the inversion in the unit
        # circle, mirrored since the faces look in opposite directions
        xo, yo = -x / np.maximum(r2, 1e-12), y / np.maximum(r2, 1e-12)
        out = own.copy()
        for f in (0, 1):
            other = own[1 - f]
            vals = _bilinear_numpy(other, (xo + 1.0) * 0.5 * n + 0.5, (1.0 - yo) * 0.5 * n + 0.5)
            out[f][outside] = vals[outside]
        return out


def _bilinear_numpy(img: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Bilinear sample of a face (H, W, C) at texel coordinates (texel i centred at i)."""
    h, w = img.shape[:2]
    x = np.clip(x, 0.0, w - 1.0)
    y = np.clip(y, 0.0, h - 1.0)
    x0 = np.minimum(np.floor(x).astype(int), w - 2)
    y0 = np.minimum(np.floor(y).astype(int), h - 2)
    fx, fy = (x - x0)[..., None], (y - y0)[..., None]
    return ((img[y0, x0] * (1 - fx) + img[y0, x0 + 1] * fx) * (1 - fy)
            + (img[y0 + 1, x0] * (1 - fx) + img[y0 + 1, x0 + 1] * fx) * fy)
