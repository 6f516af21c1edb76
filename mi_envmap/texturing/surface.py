"""A textured shape, the interface of a texturing method, and the surface queries that
every method's measures share (rays cast in the shape's scene, uniform surface points).

A *method* (:class:`Method`) is one way to put a texture on a surface: Mitsuba's
``bitmap`` through the shape's uv (:mod:`.uv`), ``cubemap_texture`` (:mod:`.cubemap`).
It knows which textures are its own, how many texels per area it gives at a point, what
it returns with nearest lookups, where its seams lie and which texels the surface
reads; :mod:`.measure` holds the registry of methods and the measures built on them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import drjit as dr
import mitsuba as mi
import numpy as np

__all__ = ["TexturedShape", "Method", "flags", "vec", "arr", "matrix", "bounds", "cast", "take",
           "sample_surface", "on_surface"]


@dataclass
class TexturedShape:
    """A shape of a scene and the texture its BSDF reads (see :func:`.measure.textured_shapes`)."""

    name: str
    shape: object
    texture: object
    #: the method's name in :data:`.measure.METHODS` ('uv': Mitsuba's bitmap, 'cubemap':
    #: cubemap_texture)
    kind: str
    #: one line: how the texture is mapped
    mapping: str
    #: stored texels
    texels: int
    #: bitmap: (H, W, 3) texels; cube map: (F, N, N, 3)
    data: np.ndarray
    #: bitmap: the 3 x 3 uv transform
    to_uv: np.ndarray = field(default_factory=lambda: np.eye(3))
    #: world-space centre (cube map: the projection centre; uv: the bounding box's)
    center: np.ndarray = field(default_factory=lambda: np.zeros(3))
    #: the shape's bounding-box diagonal (length scale of offsets)
    size: float = 1.0
    #: the scene the shape belongs to (rays are traced in it; hits on other shapes miss)
    scene: object = None


class Method:
    """One way to texture a surface: what :mod:`.measure` asks of it (one instance per
    method, registered in :data:`.measure.METHODS` under :attr:`kind`)."""

    #: Registry name; the :attr:`TexturedShape.kind` of the shapes it textures.
    kind: str = ""

    def matches(self, node) -> bool:
        """Whether a texture node of a scene is one of this method's."""
        raise NotImplementedError

    def textured_shape(self, name: str, shape, node, params, prefix: str, scene) -> TexturedShape:
        """The :class:`TexturedShape` of ``shape`` textured by ``node`` (``params``: the
        traversed BSDF, ``prefix``: the node's key in it)."""
        raise NotImplementedError

    def texel_density(self, tx: TexturedShape, si) -> np.ndarray:
        """Texels per unit surface area (world units) at surface interactions ``si``,
        (n,) float64 in (0, inf]."""
        raise NotImplementedError

    def nearest(self, tx: TexturedShape, si) -> np.ndarray:
        """The texture's values (n, 3) at ``si`` with nearest lookups (the texel that
        holds each point)."""
        raise NotImplementedError

    def seam_samples(self, tx: TexturedShape, per_edge: int, along: int):
        """Points on the seams, their normals and the tangents across them, (p, n, a)
        (k, 3) each; None where the seams are not known."""
        raise NotImplementedError

    def used_texels(self, tx: TexturedShape) -> np.ndarray:
        """Mask of the stored texels that some surface point reads (the shape of the
        texture's texel array without its channels)."""
        raise NotImplementedError

    def save_usage(self, tx: TexturedShape, used: np.ndarray, path: Path, title: str) -> list[Path]:
        """Write the heatmap of ``used`` (1 used, 0 wasted), laid out as the texture is."""
        raise NotImplementedError


# --------------------------------------------------------------- queries
def flags():
    """Ray flags of every query here: all, and the shading normal's derivatives."""
    return mi.RayFlags.All | mi.RayFlags.dNSdUV


def vec(x: np.ndarray) -> mi.Vector3f:
    """(n, 3) numpy -> mi.Vector3f."""
    return mi.Vector3f(np.ascontiguousarray(np.asarray(x, dtype=np.float32).T))


def arr(x) -> np.ndarray:
    """A Dr.Jit 3-vector (or 2-vector) of n lanes -> (n, 3) float64."""
    return np.array(x, dtype=np.float64).T


def matrix(value) -> np.ndarray:
    """A Mitsuba transform (scalar or one JIT lane) as its float64 matrix."""
    m = np.array(value.matrix, dtype=np.float64)
    return m.reshape(m.shape[0], m.shape[1]) if m.ndim == 3 else m


def bounds(shape) -> tuple[np.ndarray, np.ndarray, float]:
    """The shape's bounding box: (min, max) corners, float64, and its diagonal."""
    bbox = shape.bbox()
    lo = np.array(bbox.min, dtype=np.float64).ravel()
    hi = np.array(bbox.max, dtype=np.float64).ravel()
    return lo, hi, float(np.linalg.norm(hi - lo))


def cast(tx: TexturedShape, origins: np.ndarray, dirs: np.ndarray):
    """Trace rays in the shape's scene; (si, mask of the rays whose first hit is the shape)."""
    ray = mi.Ray3f(mi.Point3f(vec(origins)), vec(dirs))
    si = tx.scene.ray_intersect(ray, flags(), False)
    return si, np.array(si.is_valid() & (si.shape == mi.ShapePtr(tx.shape)), dtype=bool)


def take(si, keep: np.ndarray):
    """The lanes of ``si`` (any Dr.Jit struct) where ``keep`` (n,) is True (a gather)."""
    idx = mi.UInt32(np.nonzero(keep)[0].astype(np.uint32))
    return dr.gather(type(si), si, idx)


def sample_surface(tx: TexturedShape, count: int, seed: int = 0):
    """``count`` points uniform over the shape's area, as surface interactions (found by
    casting a ray back onto each sampled point along its normal); (si, p, n)."""
    rng = np.random.default_rng(seed)
    u = rng.random((count, 2)).astype(np.float32)
    ps = tx.shape.sample_position(0.0, mi.Point2f(u[:, 0], u[:, 1]))
    p, n = arr(ps.p), arr(ps.n)
    delta = 1e-3 * tx.size
    si, hit = cast(tx, p + delta * n, -n)
    return take(si, hit), p[hit], n[hit]


def on_surface(tx: TexturedShape, points: np.ndarray):
    """Surface interactions at the surface points nearest ``points``, found by rays from
    the shape's centre towards them (well conditioned for any star-shaped object; a hit
    farther than 1 % of the shape's size from its target counts as a miss)."""
    d = points - tx.center
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-300)
    si, hit = cast(tx, np.tile(tx.center, (len(d), 1)), d)
    near = np.linalg.norm(arr(si.p) - points, axis=1) < 0.01 * tx.size
    return si, hit & near
