"""Cube map: six faces in OpenGL order and orientation.

Faces 0..5 are +X, -X, +Y, -Y, +Z, -Z of the OpenGL major-axis table (cube map
specification, table 3.27 of GL 4.x):

    face  ma   sc    tc          face  ma   sc    tc
    +X    rx   -rz   -ry         -X    rx   +rz   -ry
    +Y    ry   +rx   +rz         -Y    ry   +rx   -rz
    +Z    rz   +rx   -ry         -Z    rz   -rx   -ry

    s = (sc / |ma| + 1) / 2,   t = (tc / |ma| + 1) / 2,   u = s, v = t (row 0 = t 0).

That table lives in a left-handed frame. The map frame is Mitsuba's right-handed
+Y-up world, and a GL direction is that direction with x negated:
r = (-d_x, d_y, d_z). So seen from inside, every face reads like a photograph (not
mirrored) with +Y up, +Z is the face a lat-long panorama has in its centre, and a
horizontal cross made by py360convert or cmft from a panorama (centre face +Z,
the one to its right +X) shows the same world as Mitsuba's ``envmap`` of that
panorama. The price is that the GL "+X" face holds the world's -X direction.

Jacobian: with face coordinates a = 2u - 1, b = 2v - 1,
dω = 4 / (1 + a² + b²)^(3/2) du dv; max/min over the cube is 3 sqrt(3).
Borders: each face is padded by one texel copied from the neighbouring face (the
cube unfolded across the edge), and the three texels at each cube corner are
averaged into the border's corner, so bilinear lookups are continuous over edges
and corners.
"""

from __future__ import annotations

import functools

import drjit as dr
import mitsuba as mi
import numpy as np

from .base import Parameterization, select_chain
from .layouts import FACES, Cell, Layout

FACE_NAMES = ("+X", "-X", "+Y", "-Y", "+Z", "-Z")
#: File-name suffixes of the faces in face order: ours (written), then py360convert's and cmft's.
FACE_SUFFIXES = (("posx", "negx", "posy", "negy", "posz", "negz"), ("px", "nx", "py", "ny", "pz", "nz"))

# The layouts place the faces as stored, unrotated unless a cell says so.
#: Horizontal cross (4N x 3N): +Y above +Z; -X, +Z, +X, -Z on the middle row; -Y below +Z.
CROSS_H = Layout("cross-h", rows=3, cols=4, cells=(
    Cell(2, 0, 1), Cell(1, 1, 0), Cell(4, 1, 1), Cell(0, 1, 2), Cell(5, 1, 3), Cell(3, 2, 1)))
#: Vertical cross (3N x 4N): as the horizontal one, with -Z below -Y turned by 180 degrees.
CROSS_V = Layout("cross-v", rows=4, cols=3, cells=(
    Cell(2, 0, 1), Cell(1, 1, 0), Cell(4, 1, 1), Cell(0, 1, 2), Cell(3, 2, 1), Cell(5, 3, 1, rotated=True)))
#: The six faces left to right (6N x N) and top to bottom (N x 6N), in face order.
STRIP = Layout("strip", rows=1, cols=6, cells=tuple(Cell(f, 0, f) for f in range(6)))
STRIP_V = Layout("strip-v", rows=6, cols=1, cells=tuple(Cell(f, f, 0) for f in range(6)))


def _gl_face_point(face, a, b, xp):
    """Point on the GL cube for face coordinates a (s axis) and b (t axis) in [-1, 1].

    ``xp`` is a small namespace with ``select`` so that the table serves Dr.Jit and numpy.
    """
    one = a * 0.0 + 1.0
    gx = xp.chain(face, [one, -one, a, a, a, -a])
    gy = xp.chain(face, [-b, -b, one, -one, -b, -b])
    gz = xp.chain(face, [-a, a, b, -b, one, -one])
    return gx, gy, gz


class _DrOps:
    chain = staticmethod(select_chain)


class _NpOps:
    @staticmethod
    def chain(index, values):
        return np.choose(index, [np.broadcast_to(v, np.shape(index)) for v in values])


def direction_to_cube(d: mi.Vector3f) -> tuple[mi.UInt32, mi.Point2f]:
    """Unit (or any non-zero) directions -> (face in 0..5, uv in [0, 1]^2)."""
    gx, gy, gz = -d.x, d.y, d.z
    ax, ay, az = dr.abs(gx), dr.abs(gy), dr.abs(gz)
    is_x = (ax >= ay) & (ax >= az)
    # dr.select, not ~is_x & ...: in scalar_rgb the masks are Python bools, whose ~ is an int
    is_y = dr.select(is_x, False, ay >= az)
    neg = dr.select(is_x, gx < 0, dr.select(is_y, gy < 0, gz < 0))
    axis = dr.select(is_x, mi.UInt32(0), dr.select(is_y, mi.UInt32(1), mi.UInt32(2)))
    face = 2 * axis + dr.select(neg, mi.UInt32(1), mi.UInt32(0))
    ma = dr.select(is_x, ax, dr.select(is_y, ay, az))
    sc = select_chain(face, [-gz, gz, gx, gx, gx, -gx])
    tc = select_chain(face, [-gy, -gy, gz, -gz, -gy, -gy])
    inv = dr.rcp(ma)
    return face, mi.Point2f(0.5 * (sc * inv + 1.0), 0.5 * (tc * inv + 1.0))


def cube_to_direction(face: mi.UInt32, uv: mi.Point2f) -> mi.Vector3f:
    """(face, uv) -> unit directions."""
    gx, gy, gz = _gl_face_point(face, 2.0 * uv.x - 1.0, 2.0 * uv.y - 1.0, _DrOps)
    return dr.normalize(mi.Vector3f(-gx, gy, gz))


def cube_jacobian(uv: mi.Point2f) -> mi.Float:
    """dω/(du dv) = 4 / (1 + a² + b²)^(3/2) with a = 2u - 1, b = 2v - 1."""
    r2 = 1.0 + dr.square(2.0 * uv.x - 1.0) + dr.square(2.0 * uv.y - 1.0)
    return 4.0 * dr.rsqrt(r2) / r2


def _face_rectangle_solid_angle(a0, a1, b0, b1):
    """Exact solid angle of [a0, a1] x [b0, b1] on the plane at distance 1 (float64)."""
    def corner(a, b):
        return np.arctan2(a * b, np.sqrt(a * a + b * b + 1.0))
    return corner(a1, b1) - corner(a0, b1) - corner(a1, b0) + corner(a0, b0)


class CubeMap(Parameterization):
    name = "cube"
    face_count = 6
    description = "cube map, OpenGL face order and orientation (6 x N x N)"
    face_names = FACE_NAMES
    face_suffixes = FACE_SUFFIXES
    layouts = (CROSS_H, CROSS_V, STRIP, STRIP_V, FACES)
    # an image of a cross's or a strip's aspect without a header is a cube map
    inferred_layouts = ("cross-h", "cross-v", "strip", "strip-v")
    perspective_faces = True
    invalid_region = None
    mitsuba_envmap = False
    follows_viewer = False
    singular_directions = np.zeros((0, 3))
    singular_zone = 0.0
    jacobian_rim_factor = False
    conventions = {}
    kink_lines = ((), ())
    folded = False
    min_mip_resolution = 1
    padding = (1, 1, 1, 1)

    def direction_to_map(self, d):
        return direction_to_cube(d)

    def map_to_direction(self, face, uv):
        return cube_to_direction(face, uv)

    def jacobian(self, face, uv):
        return cube_jacobian(uv)

    def seam_distance(self, d):
        """The cube's edges: the nearest is the plane |major| = |second largest| component."""
        ax, ay, az = dr.abs(d.x), dr.abs(d.y), dr.abs(d.z)
        major = dr.maximum(ax, dr.maximum(ay, az))
        second = ax + ay + az - major - dr.minimum(ax, dr.minimum(ay, az))
        return dr.safe_asin((major - second) * (1.0 / np.sqrt(2.0)))

    def texel_solid_angles(self, resolution):
        e = np.linspace(-1.0, 1.0, resolution + 1)
        face = _face_rectangle_solid_angle(e[None, :-1], e[None, 1:], e[:-1, None], e[1:, None])
        return np.broadcast_to(face, self.shape(resolution)).copy()

    def pad(self, texels):
        n = texels.shape[1]
        out = np.pad(texels, ((0, 0), (1, 1), (1, 1), (0, 0)))
        border, source = _border_sources(n)
        out[border] = texels[source]
        # border corners: the mean of the three texels that meet at the cube's corner
        for (ry, rx), (cy, cx) in {(0, 0): (1, 1), (0, n + 1): (1, n), (n + 1, 0): (n, 1),
                                   (n + 1, n + 1): (n, n)}.items():
            out[:, ry, rx] = (out[:, cy, cx] + out[:, ry, cx] + out[:, cy, rx]) / 3.0
        return out


@functools.lru_cache(maxsize=8)
def _border_sources(n: int):
    """Index arrays (face, row, col) of the padded border texels along the edges (corners
    excluded) and of the neighbouring-face texels they copy."""
    ring = np.arange(1, n + 1)
    rows = np.concatenate([np.zeros(n, int), np.full(n, n + 1), ring, ring])
    cols = np.concatenate([ring, ring, np.zeros(n, int), np.full(n, n + 1)])
    faces = np.repeat(np.arange(6), rows.size)
    rows, cols = np.tile(rows, 6), np.tile(cols, 6)
    # face coordinates of those texel centres: one of them lies half a texel past the edge
    a = (cols - 0.5) / n * 2.0 - 1.0
    b = (rows - 0.5) / n * 2.0 - 1.0
    depth = np.maximum(np.abs(a) - 1.0, 0.0) + np.maximum(np.abs(b) - 1.0, 0.0)
    # fold the point over the edge onto the neighbouring face: it lands at the same
    # distance from the edge, on a texel centre
    edge_point = np.stack(_gl_face_point(faces, np.clip(a, -1, 1), np.clip(b, -1, 1), _NpOps))
    major = np.stack(_gl_face_point(faces, np.zeros_like(a), np.zeros_like(b), _NpOps))
    return (faces, rows, cols), _gl_to_texel(edge_point - major * depth, n)


def _gl_to_texel(p: np.ndarray, n: int):
    """Nearest texel (face, row, col) of GL-frame cube points (3, K), numpy."""
    gx, gy, gz = p
    ax, ay, az = np.abs(gx), np.abs(gy), np.abs(gz)
    is_x = (ax >= ay) & (ax >= az)
    is_y = ~is_x & (ay >= az)
    neg = np.where(is_x, gx < 0, np.where(is_y, gy < 0, gz < 0))
    face = 2 * np.where(is_x, 0, np.where(is_y, 1, 2)) + neg
    ma = np.where(is_x, ax, np.where(is_y, ay, az))
    sc = np.choose(face, [-gz, gz, gx, gx, gx, -gx])
    tc = np.choose(face, [-gy, -gy, gz, -gz, -gy, -gy])
    col = np.clip(np.floor((sc / ma + 1.0) * 0.5 * n), 0, n - 1).astype(int)
    row = np.clip(np.floor((tc / ma + 1.0) * 0.5 * n), 0, n - 1).astype(int)
    return face, row, col
