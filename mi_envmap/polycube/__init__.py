"""Polycube maps (Tarini, Hormann, Cignoni and Montani, "PolyCube-Maps", SIGGRAPH 2004):
seamless, mip-mappable textures on meshes of any genus.

:func:`build` makes, from a closed triangle mesh and a cell size, the polycube (unit
cells on a grid, repaired into a 2-manifold surface of squares: ``voxelize``,
``surface``) and the map of every mesh vertex onto it (``mapping``), and measures the
map (fold-overs, distortion). :class:`PolycubeResult` holds it all;
:meth:`PolycubeResult.write` writes its files (``files``). ``tiles`` packs one square
texture tile per surface square into one image, bakes content into it through the
inverse map and looks it up (nearest, bilinear seamless across square edges, mip-mapped);
``shapes`` makes the test meshes; ``command`` is ``mi-envmap polycube``.

Measured (``scripts/polycube_folds.py``): 0 fold-overs on the committed shapes
(``scenes/meshes/shape_*.ply``, cells 0.2 / 0.25 / 0.2) and on the torus at every cell
from 0.1 to 0.4; at some cells of the other shapes a few triangles next to polycube
vertices shared by 5 or 6 squares still fold, and the report lists them.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import files, mapping, tiles, untangle
from .surface import Surface
from .tiles import BakeReport, PackedTexture, bake, inverse_map
from ..errors import InputError
from .voxelize import Mesh, Voxels, read_mesh, voxelize

__all__ = ["build", "fold_free", "CELL_FACTORS", "mapped", "default_cell", "DEFAULT_CELL_SHARE", "PolycubeResult", "Mesh", "Voxels",
           "Surface", "PackedTexture", "BakeReport",
           "read_mesh", "voxelize", "bake", "inverse_map", "files", "mapping", "tiles"]


def _stats(x: np.ndarray, weights: np.ndarray | None = None) -> dict:
    out = {"min": float(x.min()), "p1": float(np.percentile(x, 1)),
           "median": float(np.median(x)), "p99": float(np.percentile(x, 99)), "max": float(x.max())}
    if weights is not None:
        out["area_weighted_mean"] = float(np.average(x, weights=weights))
    return out


@dataclass
class PolycubeResult:
    """A mesh, its polycube and the map between them.

    Attributes
    ----------
    mesh : Mesh
    surface : Surface (its ``voxels`` the cells)
    images : (V, 3) float64
        Polycube point of every mesh vertex (grid coordinates).
    relax_rounds : int
        Relaxation and untangling rounds run (:func:`untangle.map_without_folds`).
    folded : (F,) bool
        Triangles that still fold.
    distortion : dict
        :func:`mapping.distortion` (per-triangle arrays).
    timings : dict
        Seconds per stage.
    cells_that_fold : list of float
        Cells tried before this one by :func:`fold_free`, whose maps folded.
    """

    mesh: Mesh
    surface: Surface
    images: np.ndarray
    relax_rounds: int
    folded: np.ndarray
    distortion: dict
    timings: dict = field(default_factory=dict)
    cells_that_fold: list = field(default_factory=list)

    @property
    def voxels(self) -> Voxels:
        return self.surface.voxels

    def bake(self, fn, tile_size: int, samples: int = 4, domain: str = "mesh"):
        """:func:`tiles.bake` for this map: (tiles (n, T, T, 3), BakeReport)."""
        return bake(self.surface, self.images, self.mesh, fn, tile_size, samples, domain)

    def texel_density(self, tile_size: int, triangle: np.ndarray, bary: np.ndarray) -> np.ndarray:
        """Level-0 texels per unit mesh area (world units) at mesh points (triangle (k,),
        barycentrics (k, 3)), for tiles of ``tile_size``²: T² times the map's exact
        area scale there (cell areas per world area)."""
        _, _, jac_b, _ = mapping.map_jacobians(self.surface, self.images, self.mesh.faces[triangle], bary)
        v = self.mesh.vertices[self.mesh.faces[triangle]]
        double_area = np.linalg.norm(np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]), axis=1)
        return tile_size ** 2 * np.abs(np.linalg.det(jac_b)) / double_area

    def surface_samples(self, count: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """``count`` mesh points uniform over the mesh's area: (triangle (k,), bary (k, 3))."""
        rng = np.random.default_rng(seed)
        area = self.distortion["mesh_area"]
        triangle = rng.choice(len(area), size=count, p=area / area.sum())
        r1, r2 = np.sqrt(rng.random(count)), rng.random(count)
        return triangle, np.stack([1 - r1, r1 * (1 - r2), r1 * r2], axis=1)

    def mesh_points(self, square: np.ndarray, st: np.ndarray):
        """Mesh points of polycube points (square (k,), st (k, 2)) through the inverse
        map: (triangle (k,), -1 where none; bary (k, 3); world points (k, 3); unit
        interpolated normals (k, 3))."""
        triangle, bary, _ = inverse_map(self.surface, self.images, self.mesh.faces, square, st)
        f = self.mesh.faces[np.maximum(triangle, 0)]
        p = np.einsum("ki,kij->kj", bary, self.mesh.vertices[f])
        n = np.einsum("ki,kij->kj", bary, self.mesh.normals[f])
        return triangle, bary, p, n / np.linalg.norm(n, axis=1, keepdims=True)

    def edge_samples(self, count: int, seed: int = 0, eps: float = 1e-3):
        """Mesh points whose polycube image lies on a square edge (the seams a texture
        atlas would have there), for seam-jump measures on the mesh: (p, n, a), each
        (k, 3) world, a the unit tangent across the edge (from the square to its
        neighbour); points whose two sides were not both found are left out."""
        sa, sta, sb, stb = tiles.edge_points(self.surface, count, eps, seed)
        ta, _, pa, na = self.mesh_points(sa, sta)
        tb, _, pb, nb = self.mesh_points(sb, stb)
        ok = (ta >= 0) & (tb >= 0)
        n = na[ok] + nb[ok]
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        a = pb[ok] - pa[ok]
        a -= (a * n).sum(1)[:, None] * n
        a /= np.maximum(np.linalg.norm(a, axis=1, keepdims=True), 1e-300)
        return 0.5 * (pa[ok] + pb[ok]), n, a

    def report(self) -> dict:
        """Plain figures (JSON-ready) of the polycube and its map."""
        s = self.surface
        valence = np.bincount(s.corner_vertex.ravel(), minlength=len(s.lattice))
        chi = s.euler_characteristic()
        d = self.distortion
        area = d["mesh_area"]
        folded = np.nonzero(self.folded)[0]
        centroids = self.mesh.vertices[self.mesh.faces[folded]].mean(axis=1)
        return {
            "mesh": {"path": self.mesh.path, "vertices": int(len(self.mesh.vertices)),
                     "triangles": int(len(self.mesh.faces)), "area": float(area.sum())},
            "cell_size": self.voxels.cell_size, "cells_that_fold": list(self.cells_that_fold),
            "grid_shape": list(self.voxels.solid.shape),
            "cells": int(self.voxels.solid.sum()), "repairs": self.voxels.repairs,
            "squares": s.count, "polycube_vertices": int(len(s.lattice)),
            "squares_per_vertex": {str(k): int(c) for k, c in enumerate(np.bincount(valence)) if c},
            "euler_characteristic": chi, "genus": (2 - chi) // 2, "manifold": s.is_manifold(),
            "relax_rounds": self.relax_rounds,
            "fold_overs": int(len(folded)), "folded_triangles": folded[:1000].tolist(),
            "folded_centroids": centroids[:1000].tolist(),
            "area_distortion": _stats(d["area_ratio"], area),
            "angle_distortion": _stats(d["anisotropy"], area),
            "timings": dict(self.timings),
        }

    def file_contents(self) -> dict[str, bytes]:
        """The bytes of ``<stem>_polycube.ply``, ``<stem>_surface.ply``, ``polycube.json``
        and ``report.json`` (see ``files``), by file name."""
        from ..mitsuba.meshes import ply_bytes
        stem = Path(self.mesh.path).stem or "mesh"
        m = self.mesh
        vprops = {f"n{c}": m.normals[:, k] for k, c in enumerate("xyz")}
        vprops.update({f"polycube_{k}": self.images[:, k] for k in range(3)})
        points, triangles = self.surface.triangles()
        return {
            f"{stem}_polycube.ply": ply_bytes(m.vertices, m.faces, vprops,
                                                    {"polycube_scale_0": self.distortion["scale"]}),
            f"{stem}_surface.ply": ply_bytes(self.voxels.to_world(points), triangles,
                                                   comment="mi-envmap polycube surface"),
            "polycube.json": (json.dumps(files.describe(self.surface), indent=1) + "\n").encode(),
            "report.json": (json.dumps(self.report(), indent=1) + "\n").encode(),
        }

    def write(self, out_dir, force: bool = False) -> list[Path]:
        """Write :meth:`file_contents` into ``out_dir``, all or nothing, through an
        :class:`~mi_envmap.io.OutputFolder` (a non-empty folder only with ``force``, and
        then only an earlier run's files are replaced). Returns the paths written."""
        from ..io import OutputFolder, write_atomic
        folder = OutputFolder(out_dir, force=force, inputs=[self.mesh.path])
        jobs = [(folder.path / name, lambda tmp, data=data: tmp.write_bytes(data))
                for name, data in self.file_contents().items()]
        with folder:
            return write_atomic(jobs)


#: Default cell size: this share of the longest side of the mesh's bounding box.
DEFAULT_CELL_SHARE = 0.1


def default_cell(mesh: Mesh) -> float:
    """The default cell size of a mesh (world units): :data:`DEFAULT_CELL_SHARE` of the
    longest side of its bounding box."""
    return float((mesh.vertices.max(axis=0) - mesh.vertices.min(axis=0)).max()) * DEFAULT_CELL_SHARE


def build(mesh_path, cell_size: float, samples: int = 3, max_rounds: int = 200) -> PolycubeResult:
    """The polycube of a closed mesh and the map onto it.

    Parameters
    ----------
    mesh_path : path
        A closed triangle mesh (PLY, OBJ, ...; see :func:`voxelize.read_mesh`).
    cell_size : float
        Edge of the polycube's cells, world units (> 0).
    samples : int
        Inside tests per cell axis for the occupancy.
    max_rounds : int
        Most relaxation rounds for fold-overs.

    Returns
    -------
    PolycubeResult
    """
    timings = {}
    start = time.perf_counter()
    mesh = read_mesh(mesh_path)
    timings["read"] = time.perf_counter() - start
    start = time.perf_counter()
    surface = Surface.from_voxels(voxelize(mesh, cell_size, samples))
    timings["polycube"] = time.perf_counter() - start
    start = time.perf_counter()
    images, rounds = untangle.map_without_folds(mesh, surface, max_rounds=max_rounds)
    result = mapped(mesh, surface, images, rounds)
    timings["map"] = time.perf_counter() - start
    result.timings.update(timings)
    return result


#: Cells :func:`fold_free` tries, as factors of the first, where a map folds: the
#: nearest first, finer and coarser in turn (a fold that untangling cannot remove
#: depends on how the cells fall on the mesh, which a small change of cell moves), then
#: coarser ones (mesh triangles larger than half a cell fold: their interpolated
#: coordinate leaves the band around the surface where the projection is continuous).
CELL_FACTORS = (0.95, 1.05, 0.9, 1.1, 0.85, 1.2, 0.75, 1.5, 2.0)


def fold_free(mesh_path, cell_size: float | None = None, search: bool = True, **options) -> PolycubeResult:
    """:func:`build` at ``cell_size`` (default :func:`default_cell`) where its map does
    not fold; else, with ``search``, at the first cell of :data:`CELL_FACTORS` x it whose
    map does not fold (the result's ``cells_that_fold`` lists the cells before it).
    ``options``: :func:`build`'s.

    Raises
    ------
    InputError
        Every cell tried folds (with ``search=False``: the one asked), and the inputs
        :func:`build` refuses.
    """
    first = default_cell(read_mesh(mesh_path)) if cell_size is None else float(cell_size)
    folding = []
    for cell in [first] + ([first * f for f in CELL_FACTORS] if search else []):
        try:
            result = build(mesh_path, cell, **options)
        except InputError:
            if cell == first:
                raise
            continue                                    # a cell too coarse or too fine
        if not result.folded.any():
            result.cells_that_fold = [c for c, _ in folding]
            return result
        folding.append((cell, int(result.folded.sum())))
    tried = ", ".join(f"{c:.4g} ({n})" for c, n in folding)
    raise InputError(f"{mesh_path}: the polycube map folds at {'every cell tried, ' if search else ''}"
                     f"cell (triangles that fold) {tried}; "
                     + ("give another --cell" if search else "give another --cell or none (then cells "
                        "near the default are tried)"))


def mapped(mesh: Mesh, surface: Surface, images: np.ndarray, relax_rounds: int = 0) -> PolycubeResult:
    """The :class:`PolycubeResult` of a mesh whose vertices have their polycube points
    already (``images`` (V, 3), grid coordinates), e.g. a mapped mesh loaded back: its
    fold-overs and distortion measured."""
    folded = mapping.folded_triangles(surface, images, mesh.faces)
    return PolycubeResult(mesh, surface, images, relax_rounds, folded,
                          mapping.distortion(mesh, surface, images))
