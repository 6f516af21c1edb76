"""Latitude-longitude (equirectangular) map, exactly Mitsuba's ``envmap`` convention.

Map frame: +Y up. A direction with polar angle θ from +Y and azimuth φ has

    u = φ / 2π,  φ = atan2(x, -z) mod 2π,      v = θ / π,

so the image centre (u = 1/2) looks along +Z and the top row is the +Y pole.
Texel grid (Mitsuba's): a map of H rows and W columns has column i centred at
u = (i + 1/2) / W and row j centred at v = j / (H - 1), i.e. the first and last rows
sit on the poles. The grid is the file's (*free aspect*): as Mitsuba's ``envmap``,
any image of at least 3 rows and 2 columns is a lat-long map (100 x 10, 8 x 16, ...);
N is its row count, and a map made at resolution N (a bake) is N x 2N. Row j covers θ in [(j - 1/2) π / (H - 1), (j + 1/2) π / (H - 1)]
clipped to [0, π]. Horizontally the map wraps; one column (a copy of column 0) pads
the right edge, as Mitsuba's plugin stores it.

Jacobian: dω = sin θ dθ dφ = 2π² sin θ du dv.
"""

from __future__ import annotations

import math

import drjit as dr
import mitsuba as mi
import numpy as np

from .base import STRETCHED_ANISOTROPY, Parameterization, flat_texel_index, texel_row_col
from .layouts import single


def direction_to_latlong(d: mi.Vector3f) -> mi.Point2f:
    """Unit directions (map frame) -> uv in [0, 1]^2 (u wraps at 1)."""
    u = dr.atan2(d.x, -d.z) * dr.inv_two_pi
    u = u - dr.floor(u)
    # atan2 of the horizontal radius keeps full precision next to the poles
    v = dr.atan2(dr.sqrt(dr.square(d.x) + dr.square(d.z)), d.y) * dr.inv_pi
    return mi.Point2f(u, v)


def latlong_to_direction(uv: mi.Point2f) -> mi.Vector3f:
    """uv in [0, 1]^2 -> unit directions (map frame)."""
    sin_theta, cos_theta = dr.sincos(uv.y * dr.pi)
    sin_phi, cos_phi = dr.sincos(uv.x * dr.two_pi)
    return mi.Vector3f(sin_phi * sin_theta, cos_theta, -cos_phi * sin_theta)


def latlong_jacobian(uv: mi.Point2f) -> mi.Float:
    """dω/(du dv) = 2π² sin(π v), in sr."""
    return 2.0 * dr.square(dr.pi) * dr.sin(uv.y * dr.pi)


class LatLong(Parameterization):
    name = "latlong"
    face_count = 1
    description = "latitude-longitude, Mitsuba's envmap convention (any W x H; bakes 2N x N)"
    face_names = ("latlong",)
    layouts = (single("latlong"),)
    # a 2:1 image without a header is a panorama
    inferred_layouts = ("latlong",)
    min_resolution = 3
    #: Fewest columns of a grid (Mitsuba's envmap pads narrower images with black).
    min_columns = 2
    mitsuba_envmap = True
    invalid_region = None
    perspective_faces = False
    follows_viewer = False
    #: the poles, where a texel row shrinks to a point: anisotropy 1 / sin θ exceeds 16
    #: within asin(1/16) (3.6 degrees) of each
    singular_directions = np.array([[0.0, 1.0, 0.0], [0.0, -1.0, 0.0]])
    singular_zone = math.asin(1.0 / STRETCHED_ANISOTROPY)
    conventions = {}
    jacobian_rim_factor = False
    kink_lines = ((), ())
    folded = False
    # one copy of column 0 on the right; rows sit on the poles and need no border
    padding = (0, 0, 0, 1)

    def face_shape(self, resolution):
        return (resolution, 2 * resolution)

    # free aspect: N rows, any number of columns from min_columns on
    def resolution_of(self, shape):
        faces, h, w = (int(k) for k in shape) if len(shape) == 3 else (0, 0, 0)
        return h if faces == 1 and h >= 1 and w >= self.min_columns else None

    def image_face_shape(self, layout, height, width):
        return (height, width) if height >= 1 and width >= self.min_columns else None

    def image_size_text(self, layout):
        return (f"W x H, any from {self.min_columns} x {self.min_resolution} (without a header only "
                "2N x N is taken for lat-long)")

    def shape_text(self, channels: int = 3):
        return f"(1, H, W, {channels}) (H >= {self.min_resolution} rows, W >= {self.min_columns} columns)"

    def direction_to_map(self, d):
        return dr.zeros(mi.UInt32, dr.width(d)), direction_to_latlong(d)

    def map_to_direction(self, face, uv):
        return latlong_to_direction(uv)

    def jacobian(self, face, uv):
        return latlong_jacobian(uv)

    def seam_distance(self, d):
        """The poles and the u = 0 meridian (x = 0, z < 0)."""
        theta = dr.atan2(dr.sqrt(dr.square(d.x) + dr.square(d.z)), d.y)
        to_pole = dr.minimum(theta, dr.pi - theta)
        to_meridian = dr.select(d.z < 0.0, dr.safe_asin(dr.abs(d.x)), dr.inf)
        return dr.minimum(to_pole, to_meridian)

    def uv_to_texel(self, uv, shape):
        h, w = shape
        x = uv.x * w - 0.5
        x = x - dr.floor(x / w) * w  # wrap into [0, W)
        return mi.Point2f(x, uv.y * (h - 1))

    def texel_bounds(self, shape):
        h, w = shape
        v = np.clip((np.arange(h + 1) - 0.5) / (h - 1), 0.0, 1.0)
        return np.linspace(0.0, 1.0, w + 1), v

    def texel_index(self, u, v, shape):
        h, w = shape
        return texel_row_col(np.floor(v * (h - 1) + 0.5), np.floor(u * w), shape)

    def texel_at(self, face, uv, shape):
        h, w = shape
        col = dr.floor(uv.x * w)
        col = col - dr.floor(col / w) * w  # u wraps
        return flat_texel_index(face, dr.floor(uv.y * (h - 1) + 0.5), col, 1, h, w)

    def texel_centers_uv(self, shape):
        h, w = shape
        return np.meshgrid((np.arange(w) + 0.5) / w, np.arange(h) / (h - 1))

    def texel_solid_angles(self, resolution):
        return self.grid_solid_angles(self.shape(resolution))

    def grid_solid_angles(self, shape):
        _, h, w = shape
        _, v = self.texel_bounds((h, w))
        band = np.cos(np.pi * v[:-1]) - np.cos(np.pi * v[1:])  # per row, integral of sin θ dθ
        return np.broadcast_to((2.0 * np.pi / w) * band[:, None], (1, h, w)).copy()

    # rows sit on the poles, so a level has (H - 1) / 2 intervals: resample rows by overlap
    min_mip_resolution = 4

    def downsample(self, texels):
        """Half the rows and columns; rows are weighted by the solid angle they share."""
        f, h, w, c = texels.shape
        cols = 0.5 * (texels[:, :, 0::2] + texels[:, :, 1::2])
        _, v_old = self.texel_bounds((h, w))
        _, v_new = self.texel_bounds((h // 2, w // 2))
        lo = np.maximum(v_new[:-1, None], v_old[None, :-1])
        hi = np.minimum(v_new[1:, None], v_old[None, 1:])
        overlap = np.where(hi > lo, np.cos(np.pi * lo) - np.cos(np.pi * hi), 0.0)
        overlap /= overlap.sum(axis=1, keepdims=True)
        return np.einsum("ij,fjwc->fiwc", overlap, cols)

    def pad(self, texels):
        return np.concatenate([texels, texels[:, :, :1]], axis=2)
