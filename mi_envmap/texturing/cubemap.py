"""Texturing method ``cubemap``: the ``cubemap_texture`` plugin.

The object-space position relative to the object's centre (``coordinate`` =
``position``) or the shading normal (``normal``), looked up in a map of any
parameterization, a cube map by default: seamless over the cube's edges.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

import mitsuba as mi

from .shapes import SHARE_DISTANCE, Method, TexturedShape, arr, bounds, cast, matrix, sample_surface, vec

__all__ = ["CubeMapping"]


def _plugin():
    from ..mitsuba.registry import plugin_module

    return plugin_module("cubemap_texture")


class CubeMapping(Method):
    """A ``cubemap_texture``: a map looked up by the direction from the centre (or of
    the normal)."""

    kind = "cubemap"

    def matches(self, node) -> bool:
        return _plugin().is_cubemap_texture(node)

    def textured_shape(self, name, shape, node, params, prefix, scene) -> TexturedShape:
        _, _, size = bounds(shape)
        env = node.env
        return TexturedShape(
            name, shape, node, self.kind,
            f"{env.param.name} map {env.resolution}² x {env.param.face_count}, "
            f"{node.coordinate}, {node.filter}", env.texel_count, env.texels,
            center=np.array(node.center_world, dtype=np.float64).ravel(), size=size, scene=scene)

    def texel_density(self, tx, si) -> np.ndarray:
        """N² / J(face, uv) times dω/dA: for ``position`` |n · q̂| / |q|² seen from the
        centre (in object space, q the offset from the centre), for ``normal`` the
        normal map's Jacobian |(dn/du x dn/dv) · n| / |dp/du x dp/dv|."""
        n = arr(si.n)
        tex = tx.texture
        env = tex.env
        h, w = env.param.face_shape(env.resolution)
        lin = matrix(tex.to_world)[:3, :3]
        if tex.coordinate == "position":
            inv = np.linalg.inv(lin)
            q = (arr(si.p) - tx.center) @ inv.T                       # object-space offset
            n_obj = n @ lin                                           # L^T n (unnormalised)
            area = abs(np.linalg.det(inv)) * np.linalg.norm(n_obj, axis=1)  # dA_obj / dA_world
            r = np.linalg.norm(q, axis=1)
            d = q / np.maximum(r, 1e-300)[:, None]
            n_hat = n_obj / np.linalg.norm(n_obj, axis=1, keepdims=True)
            domega = np.abs(np.einsum("ij,ij->i", n_hat, d)) / np.maximum(r, 1e-300) ** 2 * area
        else:
            num = np.abs(np.einsum("ij,ij->i", np.cross(arr(si.dn_du), arr(si.dn_dv)), n))
            den = np.linalg.norm(np.cross(arr(si.dp_du), arr(si.dp_dv)), axis=1)
            domega = num / np.maximum(den, 1e-300)
            d = arr(tex.direction(si))
        face, uv = env.param.direction_to_map(vec(d))
        jac = np.array(env.param.jacobian(face, uv), dtype=np.float64)
        return h * w / jac * domega

    def nearest(self, tx, si) -> np.ndarray:
        return arr(tx.texture.env.lookup(tx.texture.direction(si), "nearest"))

    def seam_samples(self, tx, per_edge, along):
        """``position``: the 12 cube edges (``along`` points each), cast from the centre
        onto the shape; ``normal``: None."""
        return _cube_edge_samples(tx, along) if tx.texture.coordinate == "position" else None

    def used_texels(self, tx, seed: int = 2) -> np.ndarray:
        """(F, N, N): ``position``: texels any of whose 2 x 2 stratum directions, cast from
        the centre, hits the shape; ``normal``: texels read at 64 uniform surface points
        per texel."""
        from ..param.base import texel_points

        env = tx.texture.env
        p = env.param
        if tx.texture.coordinate == "position":
            face, uv = texel_points(p, env.resolution, 2)
            d = arr(p.map_to_direction(face, uv)) @ matrix(tx.texture.to_world)[:3, :3].T
            d /= np.linalg.norm(d, axis=1, keepdims=True)
            _, hit = cast(tx, np.tile(tx.center, (len(d), 1)), d)
            return hit.reshape(*p.shape(env.resolution), 4).any(axis=-1)
        si, _, _ = sample_surface(tx, 64 * env.texel_count, seed)
        face, uv = p.direction_to_map(tx.texture.direction(si))
        faces, h, w = p.shape(env.resolution)
        uvn = arr(uv)
        row, col = p.texel_index(uvn[:, 0], uvn[:, 1], (h, w))
        used = np.zeros((faces, h, w), dtype=bool)
        used[np.array(face, dtype=np.int64), row, col] = True
        return used

    def save_usage(self, tx, used, path: Path, title: str) -> list[Path]:
        from ..measure.heatmap import save_texel_heatmap

        return save_texel_heatmap(path, tx.texture.env.param, used, title, "1 used, 0 wasted",
                                  vmin=0.0, vmax=1.0, cmap="cividis")

    def mip_levels(self, tx) -> int:
        return len(tx.texture.env.mip_chain())

    def level_values(self, tx, si, level, nearest=False) -> np.ndarray:
        """Bilinear: the map's own mip-mapped lookup at a footprint of exactly 4^level
        level-0 texels (seamless across the cube's edges as the texture is); nearest:
        the level's texel that holds each direction."""
        env = tx.texture.env
        levels = env.mip_chain()
        face, uv = env.param.direction_to_map(tx.texture.direction(si))
        if nearest:
            texels = levels[level]
            uvn = arr(uv)
            row, col = env.param.texel_index(uvn[:, 0], uvn[:, 1], texels.shape[1:3])
            return texels[np.array(face, dtype=np.int64), row, col].astype(np.float64)
        h, w = levels[0].shape[1:3]
        jac = np.maximum(np.array(env.param.jacobian(face, uv), dtype=np.float64), 1e-6)
        footprint = mi.Float((4.0 ** level * jac / (h * w)).astype(np.float32))
        return arr(env.lookup_map(face, uv, "mipmap", footprint))

    def shared(self, tx, si, p) -> np.ndarray | None:
        """``position``: points whose ray from the centre meets the shape again, farther
        than :data:`SHARE_DISTANCE` of the size from them (one direction, one texel, for
        both); ``normal``: None."""
        if tx.texture.coordinate != "position":
            return None
        return _second_hits(tx, p)


#: Most crossings of the shape followed along one ray from the centre.
_MAX_CROSSINGS = 16


def _second_hits(tx: TexturedShape, p: np.ndarray) -> np.ndarray:
    """Mask of the points ``p`` whose ray from the centre through them crosses the shape
    at another point farther than SHARE_DISTANCE of the size from them."""
    d = p - tx.center
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-300)
    origin = np.tile(tx.center, (len(p), 1))
    shared = np.zeros(len(p), dtype=bool)
    active = np.ones(len(p), dtype=bool)
    for _ in range(_MAX_CROSSINGS):
        idx = np.nonzero(active)[0]
        if not len(idx):
            break
        ray = mi.Ray3f(mi.Point3f(vec(origin[idx])), vec(d[idx]))
        si = tx.scene.ray_intersect(ray)
        found = np.array(si.is_valid(), dtype=bool)
        mine = found & np.array(si.shape == mi.ShapePtr(tx.shape), dtype=bool)
        q = arr(si.p)
        far = np.linalg.norm(q - p[idx], axis=1) > SHARE_DISTANCE * tx.size
        shared[idx[mine & far]] = True
        origin[idx] = np.where(found[:, None], q + 1e-5 * tx.size * d[idx], origin[idx])
        active[idx] = found
    return shared


def _cube_edge_samples(tx: TexturedShape, along: int):
    lin = matrix(tx.texture.to_world)[:3, :3]
    t = np.linspace(-1.0, 1.0, along + 2)[1:-1]
    dirs, across = [], []
    for axis in range(3):                      # the edge runs along this axis
        i, j = [k for k in range(3) if k != axis]
        for si_ in (1.0, -1.0):
            for sj in (1.0, -1.0):
                d = np.zeros((along, 3))
                d[:, axis] = t
                d[:, i], d[:, j] = si_, sj
                m = np.zeros(3)
                m[i], m[j] = si_, -sj           # from the face of axis j to that of axis i
                dirs.append(d)
                across.append(np.tile(m, (along, 1)))
    d = np.concatenate(dirs)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    m = np.concatenate(across)
    # a hair to one side of the edge: a mesh whose own edges lie in the edge's plane
    # (the atlas's seams do) may let a ray exactly through an edge slip between triangles
    d = d + 1e-7 * m
    dw = d @ lin.T
    dw /= np.linalg.norm(dw, axis=1, keepdims=True)
    si, hit = cast(tx, np.tile(tx.center, (len(dw), 1)), dw)
    p, n = arr(si.p)[hit], arr(si.n)[hit]
    a = (m @ lin.T)[hit]
    a -= np.einsum("ij,ij->i", a, n)[:, None] * n
    norm = np.linalg.norm(a, axis=1)
    ok = norm > 1e-6
    return p[ok], n[ok], a[ok] / norm[ok, None]
