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

__all__ = ["TexturedShape", "Method", "SHARE_DISTANCE", "flags", "vec", "arr", "matrix", "bounds",
           "cast", "take", "sample_surface", "mesh_barycentrics", "on_surface"]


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
    #: polycube method: the mesh's map (a :class:`mi_envmap.polycube.PolycubeResult`)
    mapped: object = None
    #: what the texture was baked from, where known (world points (n, 3) -> colours
    #: (n, 3), numpy): the reference of the seam-jump maps
    content: object = None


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

    def mip_levels(self, tx: TexturedShape) -> int:
        """How many mip levels the texture has (level 0, the stored texels, included):
        each level halves the texel edge, as a GPU's mip chain does."""
        raise NotImplementedError

    def level_values(self, tx: TexturedShape, si, level: int, nearest: bool = False) -> np.ndarray:
        """The texture's values (n, 3) at ``si`` read at mip ``level`` in
        0 .. :meth:`mip_levels` - 1, bilinear (across seams as the texture filters
        there) or, with ``nearest``, the level's texel that holds each point."""
        raise NotImplementedError

    def extras(self, tx: TexturedShape) -> dict:
        """Figures of this method alone for the shape's report row (plain scalars, by
        name); none by default."""
        return {}

    def shared(self, tx: TexturedShape, si, p: np.ndarray) -> np.ndarray | None:
        """Mask (n,) of the surface points ``p`` (at ``si``) whose texture coordinate
        another part of the surface reads too (a point farther than
        :data:`SHARE_DISTANCE` of the shape's size away): one texel for two places, which
        no texture content can give both their own colour. None where not known."""
        raise NotImplementedError


#: Surface points that read the same texture coordinate count as two places (a
#: self-overlap, :meth:`Method.shared`) when farther apart than this share of the
#: shape's size (bounding-box diagonal).
SHARE_DISTANCE = 0.01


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


def mesh_barycentrics(shape, si) -> tuple[np.ndarray, np.ndarray]:
    """Triangle (n,) and barycentrics (n, 3) of mesh hits ``si`` on ``shape`` (a
    mi.Mesh), from the hit points (Mitsuba 3.9's interactions carry none)."""
    mp = mi.traverse(shape)
    v = np.array(mp["vertex_positions"], dtype=np.float64).reshape(-1, 3)
    f = np.array(mp["faces"], dtype=np.int64).reshape(-1, 3)
    tri = np.array(si.prim_index, dtype=np.int64)
    c = v[f[tri]]
    e1, e2, r = c[:, 1] - c[:, 0], c[:, 2] - c[:, 0], arr(si.p) - c[:, 0]
    d11, d12, d22 = (e1 * e1).sum(1), (e1 * e2).sum(1), (e2 * e2).sum(1)
    r1, r2 = (r * e1).sum(1), (r * e2).sum(1)
    det = np.maximum(d11 * d22 - d12 * d12, 1e-300)
    b1, b2 = (d22 * r1 - d12 * r2) / det, (d11 * r2 - d12 * r1) / det
    return tri, np.stack([1.0 - b1 - b2, b1, b2], axis=1)


def on_surface(tx: TexturedShape, points: np.ndarray, normals: np.ndarray):
    """Surface interactions at the surface points nearest ``points`` (a hair off the
    surface): found by rays from the shape's centre towards them (best conditioned, for
    any point that the centre sees), else by rays cast back along the unit ``normals``
    there from 1e-3 of the shape's size above them (points the centre does not see, on
    shapes that are not star-shaped about it). A hit farther than 1 % of the shape's
    size from its target counts as a miss."""
    def near(si, hit):
        return hit & (np.linalg.norm(arr(si.p) - points, axis=1) < 0.01 * tx.size)

    d = points - tx.center
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-300)
    si, hit = cast(tx, np.tile(tx.center, (len(d), 1)), d)
    ok = near(si, hit)
    if ok.all():
        return si, ok
    delta = 1e-3 * tx.size
    si_n, hit_n = cast(tx, points + delta * normals, -normals)
    ok_n = near(si_n, hit_n)
    return dr.select(mi.Bool(ok), si, si_n), ok | ok_n
