"""Texturing method ``polycube``: the ``polycube_texture`` plugin (Tarini et al.,
"PolyCube-Maps", SIGGRAPH 2004; :mod:`mi_envmap.polycube`).

The mesh carries a 3-D polycube coordinate per vertex; at a point it is interpolated,
projected onto the polycube's surface and read from one square tile per surface square
(seamless across the squares' edges, every level of the mip chain included). Its seams
would be the squares' edges (where an atlas would cut); its texels are those of the
tiles, each read by the mesh unless the map leaves it uncovered.

Every measure reads the map as the plugin does: the mesh's vertices (world), its
polycube coordinates (asked of the texture at each vertex) and the polycube surface of
the texture, as one :class:`mi_envmap.polycube.PolycubeResult` (:func:`mapped_mesh`).
"""

from __future__ import annotations

from pathlib import Path

import drjit as dr
import mitsuba as mi
import numpy as np

from .shapes import SHARE_DISTANCE, Method, TexturedShape, arr, bounds, mesh_barycentrics

__all__ = ["PolycubeMapping", "mapped_mesh"]

#: Stratum points per texel axis of the texel-usage test.
_USAGE_STRATA = 2


def _plugin():
    from ..mitsuba.registry import plugin_module

    return plugin_module("polycube_texture")


def mapped_mesh(shape, texture):
    """The :class:`~mi_envmap.polycube.PolycubeResult` of a mesh ``shape`` textured by a
    ``polycube_texture``: the mesh as loaded (world vertices), the polycube coordinate
    the texture reads at each vertex, the texture's polycube surface."""
    from ..polycube import Mesh, mapped

    mp = mi.traverse(shape)
    v = np.array(mp["vertex_positions"], dtype=np.float64).reshape(-1, 3)
    f = np.array(mp["faces"], dtype=np.int64).reshape(-1, 3)
    n = np.array(mp["vertex_normals"], dtype=np.float64).reshape(-1, 3) if shape.has_vertex_normals() \
        else np.zeros_like(v)
    # each vertex as the corner of one of its triangles: the texture's own coordinate there
    corner = np.full(len(v), -1, dtype=np.int64)
    corner[f.ravel()[::-1]] = np.arange(f.size)[::-1]
    si = dr.zeros(mi.SurfaceInteraction3f, len(v))
    si.p = mi.Point3f(v.T.astype(np.float32))
    si.prim_index = mi.UInt32((corner // 3).astype(np.uint32))
    si.shape = mi.ShapePtr(shape)
    images = arr(texture.texcoord(si))
    mesh = Mesh(v, f, n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300), shape.id())
    return mapped(mesh, texture.texture.surface, images)


class PolycubeMapping(Method):
    """A ``polycube_texture`` on a mesh."""

    kind = "polycube"

    def matches(self, node) -> bool:
        return _plugin().is_polycube_texture(node)

    def textured_shape(self, name, shape, node, params, prefix, scene) -> TexturedShape:
        from ..errors import InputError

        if not isinstance(shape, mi.Mesh):
            raise InputError(f"{name}: a polycube_texture needs a mesh with polycube coordinates, "
                             f"not a {shape.class_name()}")
        lo, hi, size = bounds(shape)
        packed = node.texture
        tile = packed.tile_size
        return TexturedShape(
            name, shape, node, self.kind,
            f"polycube {packed.surface.count} squares x {tile}², {node.filter}"
            f"{'' if packed.seamless else ', not seamless'}",
            packed.texel_count, packed.tiles, center=0.5 * (lo + hi), size=size, scene=scene,
            mapped=mapped_mesh(shape, node))

    def texel_density(self, tx, si) -> np.ndarray:
        """T² times the map's exact area scale at each point (cell areas per world
        area; :meth:`~mi_envmap.polycube.PolycubeResult.texel_density`)."""
        tri, bary = mesh_barycentrics(tx.shape, si)
        return tx.mapped.texel_density(tx.texture.texture.tile_size, tri, bary)

    def _lookup(self, tx, si, filter, level=None) -> np.ndarray:
        value, _ = tx.texture.texture.lookup_point(tx.texture.texcoord(si), filter, level=level)
        return arr(value)

    def nearest(self, tx, si) -> np.ndarray:
        return self._lookup(tx, si, "nearest")

    def seam_samples(self, tx, per_edge, along):
        """Mesh points whose polycube point lies on a square's edge, ``per_edge`` per
        edge on average (:meth:`~mi_envmap.polycube.PolycubeResult.edge_samples`)."""
        return tx.mapped.edge_samples(2 * tx.mapped.surface.count * per_edge)

    def used_texels(self, tx) -> np.ndarray:
        """(squares, T, T): texels any of whose 2 x 2 stratum points on the polycube has a
        mesh point (the inverse map finds a triangle there)."""
        from ..polycube.tiles import inverse_map, stratum_points

        r = tx.mapped
        size = tx.texture.texture.tile_size
        square, st, texel = stratum_points(r.surface.count, size, _USAGE_STRATA)
        triangle, _, _ = inverse_map(r.surface, r.images, r.mesh.faces, square, st)
        used = np.zeros(r.surface.count * size * size, dtype=bool)
        used[texel[triangle >= 0]] = True
        return used.reshape(r.surface.count, size, size)

    def save_usage(self, tx, used, path: Path, title: str) -> list[Path]:
        from ..measure.heatmap import save_heatmap
        from ..polycube.tiles import pack_tiles

        return save_heatmap(path, pack_tiles(used), title, "1 used, 0 wasted (tiles as packed)",
                            vmin=0.0, vmax=1.0, cmap="cividis")

    def mip_levels(self, tx) -> int:
        return len(tx.texture.texture.levels)

    def level_values(self, tx, si, level, nearest=False) -> np.ndarray:
        return self._lookup(tx, si, "nearest" if nearest else "bilinear", level)

    def shared(self, tx, si, p) -> np.ndarray:
        """Points whose polycube point the inverse map finds on two sheets of the mesh (a
        fold) or at a mesh point farther than :data:`SHARE_DISTANCE` of the size away."""
        from ..polycube.tiles import inverse_map

        r = tx.mapped
        square, st, _ = r.surface.project(tx.texture.texcoord(si))
        triangle, bary, double = inverse_map(r.surface, r.images, r.mesh.faces,
                                             np.array(square, dtype=np.int64),
                                             np.array(st, dtype=np.float64).T)
        there = np.einsum("ki,kij->kj", bary, r.mesh.vertices[r.mesh.faces[np.maximum(triangle, 0)]])
        far = (triangle >= 0) & (np.linalg.norm(there - p, axis=1) > SHARE_DISTANCE * tx.size)
        return double | far

    def extras(self, tx) -> dict:
        """Squares, tile size and the map's fold-overs."""
        return {"squares": tx.mapped.surface.count, "tile": tx.texture.texture.tile_size,
                "fold_overs": int(tx.mapped.folded.sum())}
