"""Texturing method ``uv``: Mitsuba's ``bitmap`` read through the shape's own uv.

The ``sphere`` shape's lat-long uv (u = φ / 2π, v = θ / π about its local z) or a mesh's
uv (e.g. the per-face atlas of :func:`.assets.rounded_box`); the bitmap's ``to_uv``
transform applies. Seams: the mesh edges whose two sides have different uv; the
sphere's meridian u = 0 and its poles.

Mitsuba's ``bitmap`` has no mip-mapping; the mip levels measured here are a GPU's
(``glGenerateMipmap``): each texel the mean of the 2 x 2 below it while both image
sides are even, read bilinearly with the bitmap's wrap mode (``repeat``, or clamped to
the image's edge), so that an atlas's charts bleed into their gutters and into each
other at coarse levels.
"""

from __future__ import annotations

from pathlib import Path

import mitsuba as mi
import numpy as np

import drjit as dr

from .shapes import SHARE_DISTANCE, Method, TexturedShape, arr, bounds, matrix, mesh_barycentrics

__all__ = ["UVMapping"]


class UVMapping(Method):
    """A ``bitmap`` texture through the shape's uv."""

    kind = "uv"

    def matches(self, node) -> bool:
        return isinstance(node, mi.Texture) and node.class_name().startswith("BitmapTexture")

    def textured_shape(self, name, shape, node, params, prefix, scene) -> TexturedShape:
        lo, hi, size = bounds(shape)
        data = np.array(params[f"{prefix}.data"], dtype=np.float32)
        to_uv = matrix(params[f"{prefix}.to_uv"]) if f"{prefix}.to_uv" in params.keys() else np.eye(3)
        kind_of_uv = "lat-long uv of the sphere" if shape.class_name() == "Sphere" else (
            "mesh uv (atlas)" if isinstance(shape, mi.Mesh) else f"{shape.class_name()} uv")
        return TexturedShape(name, shape, node, self.kind, f"bitmap {data.shape[1]} x {data.shape[0]}, {kind_of_uv}",
                             int(data.shape[0] * data.shape[1]), data[..., :3], to_uv=to_uv,
                             center=0.5 * (lo + hi), size=size, scene=scene)

    def texel_density(self, tx, si) -> np.ndarray:
        """W H |det to_uv| / |dp/du x dp/dv| (inf where the uv is degenerate)."""
        jac = np.linalg.norm(np.cross(arr(si.dp_du), arr(si.dp_dv)), axis=1)
        h, w = tx.data.shape[:2]
        det = abs(np.linalg.det(tx.to_uv[:2, :2]))
        with np.errstate(divide="ignore"):
            return np.where(jac > 0, h * w * det / np.maximum(jac, 1e-300), np.inf)

    def nearest(self, tx, si) -> np.ndarray:
        """The texel that holds each point's (transformed) uv, wrapping as ``repeat`` does."""
        uv = arr(si.uv)
        uvw = np.concatenate([uv, np.ones((len(uv), 1))], axis=1) @ tx.to_uv.T
        h, w = tx.data.shape[:2]
        col = np.floor(uvw[:, 0] * w).astype(np.int64) % w
        row = np.floor(uvw[:, 1] * h).astype(np.int64) % h
        return tx.data[row, col].astype(np.float64)

    def seam_samples(self, tx, per_edge, along):
        """Mesh: ``per_edge`` points along every edge whose two triangles give its end
        points different uv; sphere: the meridian u = 0 (``along`` points) and both
        poles (8 directions across each); other shapes: None."""
        if isinstance(tx.shape, mi.Mesh):
            return _mesh_seam_samples(tx, per_edge)
        if tx.shape.class_name() == "Sphere":
            return _sphere_seam_samples(tx, along)
        return None

    def used_texels(self, tx, samples_per_texel: int = 16, seed: int = 2) -> np.ndarray:
        """(H, W): on a mesh the texels that the uv triangles cover, found with about
        ``samples_per_texel`` uniform points per texel of uv area in each triangle (at
        least one per triangle); on another shape all (its uv fills [0, 1]²)."""
        h, w = tx.data.shape[:2]
        if not isinstance(tx.shape, mi.Mesh):
            return np.ones((h, w), dtype=bool)
        mp = mi.traverse(tx.shape)
        uv = np.array(mp["vertex_texcoords"], dtype=np.float64).reshape(-1, 2)
        uv = np.concatenate([uv, np.ones((len(uv), 1))], axis=1) @ tx.to_uv.T
        f = np.array(mp["faces"], dtype=np.int64).reshape(-1, 3)
        tri = uv[f][..., :2] * np.array([w, h])
        e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
        area = 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
        counts = np.maximum(1, np.ceil(area * samples_per_texel)).astype(np.int64)
        rng = np.random.default_rng(seed)
        owner = np.repeat(np.arange(len(f)), counts)
        r1, r2 = np.sqrt(rng.random(owner.size)), rng.random(owner.size)
        bary = np.stack([1 - r1, r1 * (1 - r2), r1 * r2], -1)
        pts = np.einsum("ki,kij->kj", bary, tri[owner])  # interior points only: a texel
        # that a triangle merely touches along its border is not read by it
        col = np.clip(np.floor(pts[:, 0]).astype(np.int64), 0, w - 1)
        row = np.clip(np.floor(pts[:, 1]).astype(np.int64), 0, h - 1)
        used = np.zeros((h, w), dtype=bool)
        used[row, col] = True
        return used

    def save_usage(self, tx, used, path: Path, title: str) -> list[Path]:
        from ..measure.heatmap import save_heatmap

        return save_heatmap(path, used, title, "1 used, 0 wasted", vmin=0.0, vmax=1.0, cmap="cividis")

    def mip_levels(self, tx) -> int:
        return len(mip_chain(tx.data))

    def level_values(self, tx, si, level, nearest=False) -> np.ndarray:
        """The level's texels at each point's uv: bilinear between the four nearest texel
        centres, or the texel that holds it; wrapping as the bitmap does (module
        docstring)."""
        image = mip_chain(tx.data)[level]
        h, w = image.shape[:2]
        uv = _texture_uv(tx, arr(si.uv))
        index = (lambda i, n: i % n) if _repeats(tx) else (lambda i, n: np.clip(i, 0, n - 1))
        if nearest:
            col = index(np.floor(uv[:, 0] * w).astype(np.int64), w)
            row = index(np.floor(uv[:, 1] * h).astype(np.int64), h)
            return image[row, col].astype(np.float64)
        x, y = uv[:, 0] * w - 0.5, uv[:, 1] * h - 0.5
        x0, y0 = np.floor(x), np.floor(y)
        fx, fy = (x - x0)[:, None], (y - y0)[:, None]
        c0, c1 = index(x0.astype(np.int64), w), index(x0.astype(np.int64) + 1, w)
        r0, r1 = index(y0.astype(np.int64), h), index(y0.astype(np.int64) + 1, h)
        top = (1 - fx) * image[r0, c0] + fx * image[r0, c1]
        bottom = (1 - fx) * image[r1, c0] + fx * image[r1, c1]
        return ((1 - fy) * top + fy * bottom).astype(np.float64)

    def shared(self, tx, si, p) -> np.ndarray | None:
        """Mesh: points whose uv another triangle's uv also covers, at a surface point
        farther than :data:`SHARE_DISTANCE` of the size (overlapping charts); the
        ``sphere``'s lat-long uv: none (one point per uv but on the seam and the poles);
        other shapes: None."""
        if isinstance(tx.shape, mi.Mesh):
            return _uv_overlaps(tx, si, p)
        return np.zeros(len(p), dtype=bool) if tx.shape.class_name() == "Sphere" else None


def mip_chain(image: np.ndarray) -> list[np.ndarray]:
    """Levels of an (H, W, C) image, finest first: each the 2 x 2 mean of the one below,
    while both sides are even."""
    levels = [np.asarray(image, dtype=np.float64)]
    while all(n % 2 == 0 for n in levels[-1].shape[:2]):
        t = levels[-1]
        h, w = t.shape[:2]
        levels.append(t.reshape(h // 2, 2, w // 2, 2, -1).mean(axis=(1, 3)))
    return levels


def _texture_uv(tx: TexturedShape, uv: np.ndarray) -> np.ndarray:
    """Mesh or shape uv (n, 2) -> the bitmap's uv (its ``to_uv`` applied)."""
    return (np.concatenate([uv, np.ones((len(uv), 1))], axis=1) @ tx.to_uv.T)[:, :2]


def _repeats(tx: TexturedShape) -> bool:
    """Whether the bitmap wraps (``repeat``) rather than clamping to its edge: asked of
    the texture itself (Mitsuba does not expose its wrap mode), by a bilinear lookup on
    the image's left edge, where ``repeat`` mixes in the last column by half."""
    data = tx.data.astype(np.float64)
    h, w = data.shape[:2]
    differ = np.abs(data[:, 0] - data[:, -1]).max(axis=1) > 1e-4
    if w < 2 or not differ.any():
        return False                          # both modes read the same
    rows = np.nonzero(differ)[0]
    target = np.stack([np.zeros(len(rows)), (rows + 0.5) / h, np.ones(len(rows))], axis=1)
    uv = target @ np.linalg.inv(tx.to_uv).T
    si = dr.zeros(mi.SurfaceInteraction3f, len(rows))
    si.uv = mi.Point2f(uv[:, :2].T.astype(np.float32))
    got = arr(mi.Color3f(tx.texture.eval(si)))
    wrapped = 0.5 * (data[rows, 0] + data[rows, -1])
    return bool(np.abs(got - wrapped).mean() < np.abs(got - data[rows, 0]).mean())


#: Triangles are lifted to height = their index in the uv-space mesh of
#: :func:`_uv_overlaps`; a ray climbs by this much past each hit.
_LIFT_STEP = 0.5


def _uv_overlaps(tx: TexturedShape, si, p: np.ndarray) -> np.ndarray:
    """Points whose uv lies in another triangle's uv too (at a far surface point): rays
    climb through the uv-space triangles, each lifted to its own height (its index),
    and meet every triangle that holds the point's uv in turn."""
    from ..mitsuba.meshes import mitsuba_mesh
    from .atlas import uv_barycentrics

    if not tx.shape.has_vertex_texcoords():
        return np.zeros(len(p), dtype=bool)
    mp = mi.traverse(tx.shape)
    v = np.array(mp["vertex_positions"], dtype=np.float64).reshape(-1, 3)
    f = np.array(mp["faces"], dtype=np.int64).reshape(-1, 3)
    uv = _texture_uv(tx, np.array(mp["vertex_texcoords"], dtype=np.float64).reshape(-1, 2))
    lifted = np.concatenate([uv[f].reshape(-1, 2), np.repeat(np.arange(len(f)), 3)[:, None]], axis=1)
    scene = mi.load_dict({"type": "scene", "uv": mitsuba_mesh(lifted, np.arange(3 * len(f)).reshape(-1, 3))})
    own, _ = mesh_barycentrics(tx.shape, si)
    point = _texture_uv(tx, arr(si.uv))
    z = np.full(len(p), -_LIFT_STEP)
    shared = np.zeros(len(p), dtype=bool)
    active = np.ones(len(p), dtype=bool)
    while active.any():
        idx = np.nonzero(active)[0]
        ray = mi.Ray3f(mi.Point3f(np.stack([point[idx, 0], point[idx, 1], z[idx]]).astype(np.float32)),
                       mi.Vector3f(0.0, 0.0, 1.0))
        hit = scene.ray_intersect(ray)
        found = np.array(hit.is_valid(), dtype=bool)
        tri = np.array(hit.prim_index, dtype=np.int64)
        other = found & (tri != own[idx])
        if other.any():
            bary = uv_barycentrics(uv[f[tri[other]]], point[idx[other]])
            there = np.einsum("ki,kij->kj", bary, v[f[tri[other]]])
            far = np.linalg.norm(there - p[idx[other]], axis=1) > SHARE_DISTANCE * tx.size
            shared[idx[other][far]] = True
        z[idx] = np.where(found, tri + _LIFT_STEP, z[idx])
        active[idx] = found
    return shared


def _mesh_seam_samples(tx: TexturedShape, per_edge: int):
    mp = mi.traverse(tx.shape)
    v = np.array(mp["vertex_positions"], dtype=np.float64).reshape(-1, 3)
    f = np.array(mp["faces"], dtype=np.int64).reshape(-1, 3)
    if "vertex_texcoords" not in mp.keys():
        return None
    uv = np.array(mp["vertex_texcoords"], dtype=np.float64).reshape(-1, 2)
    # vertices by position (split vertices share one id)
    _, pid = np.unique(np.round(v / (1e-6 * tx.size)).astype(np.int64), axis=0, return_inverse=True)
    pid = pid.ravel()
    ends = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    tri = np.tile(np.arange(len(f)), 3)
    key = np.sort(pid[ends], axis=1)
    order = np.lexsort((key[:, 1], key[:, 0]))
    key, ends, tri = key[order], ends[order], tri[order]
    same = np.all(key[1:] == key[:-1], axis=1)
    i = np.nonzero(same)[0]  # pairs (i, i + 1) share an edge
    e1, e2 = ends[i], ends[i + 1]
    # match the end points by position id, then compare uv
    e2 = np.where((pid[e2[:, 0]] == pid[e1[:, 0]])[:, None], e2, e2[:, ::-1])
    seam = np.any(np.abs(uv[e1] - uv[e2]) > 1e-6, axis=(1, 2))
    if not seam.any():
        return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3))
    e1, t1, t2 = e1[seam], tri[i][seam], tri[i + 1][seam]
    fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    fn /= np.linalg.norm(fn, axis=1, keepdims=True)
    n = fn[t1] + fn[t2]
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    a0, a1 = v[e1[:, 0]], v[e1[:, 1]]
    edge = a1 - a0
    across = np.cross(n, edge)
    across /= np.linalg.norm(across, axis=1, keepdims=True)
    s = (np.arange(per_edge) + 0.5) / per_edge
    p = (a0[:, None, :] + s[None, :, None] * edge[:, None, :]).reshape(-1, 3)
    return p, np.repeat(n, per_edge, axis=0), np.repeat(across, per_edge, axis=0)


def _sphere_seam_samples(tx: TexturedShape, along: int):
    m = matrix(mi.traverse(tx.shape)["to_world"])
    theta = np.pi * (np.arange(along) + 0.5) / along
    local = np.stack([np.sin(theta), np.zeros(along), np.cos(theta)], -1)   # meridian u = 0
    across = np.tile([0.0, 1.0, 0.0], (along, 1))                          # towards +φ
    az = 2.0 * np.pi * np.arange(8) / 8
    for z in (1.0, -1.0):                                                 # the poles
        local = np.concatenate([local, np.tile([0.0, 0.0, z], (8, 1))])
        across = np.concatenate([across, np.stack([np.cos(az), np.sin(az), np.zeros(8)], -1)])
    p = local @ m[:3, :3].T + m[:3, 3]
    n = local @ np.linalg.inv(m[:3, :3])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    a = across @ m[:3, :3].T
    a -= np.einsum("ij,ij->i", a, n)[:, None] * n
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    return p, n, a
