"""Texturing method ``uv``: Mitsuba's ``bitmap`` read through the shape's own uv.

The ``sphere`` shape's lat-long uv (u = φ / 2π, v = θ / π about its local z) or a mesh's
uv (e.g. the per-face atlas of :func:`.assets.rounded_box`); the bitmap's ``to_uv``
transform applies. Seams: the mesh edges whose two sides have different uv; the
sphere's meridian u = 0 and its poles.
"""

from __future__ import annotations

from pathlib import Path

import mitsuba as mi
import numpy as np

from .surface import Method, TexturedShape, arr, bounds, matrix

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
        from ..heatmap import save_heatmap

        return save_heatmap(path, used, title, "1 used, 0 wasted", vmin=0.0, vmax=1.0, cmap="cividis")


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
