"""Reading a closed mesh and voxelizing its solid into a 2-manifold polycube.

Grid convention: *grid coordinates* g = (p - origin) / cell_size (world point p); cell
(i, j, k) is the unit cube [i, i+1] x [j, j+1] x [k, k+1]. The grid keeps at least two
empty cells around the solid, so that every surface cell has in-range neighbours.

Occupancy is the solid's volume fraction in each cell, estimated by an inside test
at ``samples``³ stratum centres of the cell (parity of ray crossings along +x through
the mesh, traced with Mitsuba); a cell is kept when its fraction exceeds 1/2.

Repair, deterministic, by *adding* cells only (so that thin parts are never cut; it
ends, at the latest, with a box): fill enclosed cavities, then, while any 2 x 2 cell block around a grid edge holds two
diagonal solid cells and two empty ones (two cubes touching along an edge only), fill
the one of its two empty cells with the larger volume fraction (ties: the first);
when no such edge is left but a 2 x 2 x 2 block around a grid vertex has its solid or
its empty cells split into several face-connected parts (cubes touching at a vertex
only, and the like), fill the empty cell of that block with the largest fraction;
last, keep the largest face-connected solid part (the others touch it nowhere). The
boundary is then a closed 2-manifold made of unit squares: every edge is shared
by exactly two squares and the squares around every vertex form one fan.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import ndimage

from ..errors import InputError
from ..limits import BYTES_PER_INSIDE_TEST, check_memory

__all__ = ["Mesh", "read_mesh", "Voxels", "voxelize", "occupancy_fractions", "repair",
           "nonmanifold_edges", "nonmanifold_blocks"]


@dataclass
class Mesh:
    """A closed triangle mesh: ``vertices`` (V, 3) float64, ``faces`` (F, 3) int64
    (counter-clockwise seen from outside), ``normals`` (V, 3) unit vertex normals."""

    vertices: np.ndarray
    faces: np.ndarray
    normals: np.ndarray
    path: str = ""

    @property
    def size(self) -> float:
        """Bounding-box diagonal (world units)."""
        return float(np.linalg.norm(self.vertices.max(axis=0) - self.vertices.min(axis=0)))


def read_mesh(path) -> Mesh:
    """Read a closed triangle mesh (PLY, OBJ, STL, ... anything trimesh reads).

    Vertices that coincide are merged (an atlas's split vertices), so that the mesh
    is one connected surface; vertex normals are trimesh's area-weighted ones of the
    merged mesh.

    Raises
    ------
    InputError
        Missing or unreadable file, no triangles, or a mesh that is not closed (an
        edge not shared by exactly two triangles): a solid needs a closed surface.
    """
    import trimesh

    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such mesh file")
    try:
        loaded = trimesh.load(str(path), force="mesh", process=False)
    except Exception as e:  # trimesh raises many types for a bad file
        raise InputError(f"{path}: cannot read the mesh ({type(e).__name__}: {e})") from None
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise InputError(f"{path}: holds no triangles")
    mesh = trimesh.Trimesh(loaded.vertices, loaded.faces, process=True, validate=False)
    edges = np.sort(mesh.edges, axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    if np.any(counts != 2):
        raise InputError(f"{path}: the mesh is not closed ({int(np.sum(counts != 2))} edges not "
                         "shared by exactly two triangles); a polycube needs a closed solid")
    normals = np.asarray(mesh.vertex_normals, dtype=np.float64)
    return Mesh(np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces, dtype=np.int64),
                normals / np.linalg.norm(normals, axis=1, keepdims=True), str(path))


@dataclass
class Voxels:
    """The polycube's cells: ``solid`` (nx, ny, nz) bool, ``fraction`` the solid's volume
    fraction per cell in [0, 1], ``origin`` (world point of grid coordinate 0) and
    ``cell_size`` (world units); ``repairs``: what the repair changed."""

    solid: np.ndarray
    fraction: np.ndarray
    origin: np.ndarray
    cell_size: float
    repairs: dict

    def to_grid(self, p: np.ndarray) -> np.ndarray:
        """World points (..., 3) -> grid coordinates."""
        return (np.asarray(p, dtype=np.float64) - self.origin) / self.cell_size

    def to_world(self, g: np.ndarray) -> np.ndarray:
        """Grid coordinates (..., 3) -> world points."""
        return self.origin + np.asarray(g, dtype=np.float64) * self.cell_size


#: Empty cells kept around the solid's bounding box on every side.
MARGIN = 2
#: Irrational offsets of the inside-test rays (grid units): no ray runs exactly along a
#: mesh edge or through a vertex of an axis-aligned mesh.
_RAY_JITTER = (0.0, 1.0e-4 * (np.sqrt(5.0) - 1.0), 1.0e-4 * (np.sqrt(3.0) - 1.0))


def occupancy_fractions(mesh: Mesh, origin: np.ndarray, cell_size: float, shape, samples: int):
    """Volume fraction of the solid in each cell of a grid (float64, ``shape``).

    Rays along +x at every (y, z) stratum centre cross the mesh; a stratum centre is
    inside where an odd number of crossings lies before it (whole-array: every ray is
    advanced past its next crossing at once, as many times as the deepest ray needs).
    """
    import drjit as dr
    import mitsuba as mi

    from ..mitsuba.meshes import mitsuba_mesh

    nx, ny, nz = shape
    st = (np.arange(samples) + 0.5) / samples
    ys = (np.arange(ny)[:, None] + st[None, :]).ravel() + _RAY_JITTER[1]
    zs = (np.arange(nz)[:, None] + st[None, :]).ravel() + _RAY_JITTER[2]
    yy, zz = np.meshgrid(ys, zs, indexing="ij")
    g = (mesh.vertices - origin) / cell_size
    scene = mi.load_dict({"type": "scene", "solid": mitsuba_mesh(g, mesh.faces)})
    count = yy.size
    org = np.stack([np.full(count, -1.0), yy.ravel(), zz.ravel()], axis=1)
    ray_o = mi.Point3f(org.T.astype(np.float32))
    ray_d = mi.Vector3f(1.0, 0.0, 0.0)
    crossings = []  # x of each crossing per ray, +inf past the last
    active = mi.Bool(True)
    pos = mi.Float(-1.0)
    while True:
        ray = mi.Ray3f(mi.Point3f(pos, ray_o.y, ray_o.z), ray_d)
        si = scene.ray_intersect(ray, active)
        hit = active & si.is_valid()
        x = dr.select(hit, pos + si.t, dr.inf)
        crossings.append(np.array(x, dtype=np.float64))
        if not dr.any(hit):
            break
        pos = dr.select(hit, x + 1e-5, pos)
        active = hit
    xs = np.stack(crossings, axis=1)  # (rays, k), increasing
    cx = (np.arange(nx)[:, None] + st[None, :]).ravel() + _RAY_JITTER[0]
    before = (xs[:, None, :] < cx[None, :, None]).sum(axis=2)  # (rays, x samples)
    inside = (before % 2 == 1).reshape(ny, samples, nz, samples, nx, samples)
    return inside.mean(axis=(1, 3, 5)).transpose(2, 0, 1).astype(np.float64)


def voxelize(mesh: Mesh, cell_size: float, samples: int = 3) -> Voxels:
    """The repaired polycube cells of ``mesh`` at ``cell_size`` (world units, > 0).

    ``samples``: inside tests per cell axis (``samples``³ per cell; an odd count never
    gives a fraction of exactly 1/2).
    """
    if not (np.isfinite(cell_size) and cell_size > 0):
        raise InputError(f"cell size must be a finite length > 0, got {cell_size}")
    if int(samples) != samples or samples < 1:
        raise InputError(f"samples per cell axis must be an integer >= 1, got {samples}")
    lo, hi = mesh.vertices.min(axis=0), mesh.vertices.max(axis=0)
    cells = np.ceil((hi - lo) / cell_size).astype(np.int64)
    if np.prod(cells + 2 * MARGIN) > 4_000_000:
        raise InputError(f"cell size {cell_size} makes {int(np.prod(cells))} cells; give a larger one")
    if np.max(cells) < 1:
        raise InputError(f"cell size {cell_size} is larger than the mesh")
    shape = tuple(int(c) + 2 * MARGIN for c in cells)
    check_memory(float(np.prod(shape)) * float(samples) ** 3 * BYTES_PER_INSIDE_TEST,
                 f"the occupancy of {int(np.prod(shape)):,} cells at {samples}^3 inside tests each (--samples)")
    origin = 0.5 * (lo + hi) - 0.5 * cell_size * np.asarray(shape, dtype=np.float64)
    fraction = occupancy_fractions(mesh, origin, cell_size, shape, samples)
    solid, repairs = repair(fraction > 0.5, fraction)
    if not solid.any():
        raise InputError(f"no cell of size {cell_size} is more than half inside the mesh; "
                         "give a smaller cell size")
    return Voxels(solid, fraction, origin, float(cell_size), repairs)


# ------------------------------------------------------------------- repair
def _block_tables():
    """For the 256 solid/empty patterns of a 2 x 2 x 2 block (bit 4x + 2y + z): whether
    the boundary around the block's centre vertex is a single fan (solid cells and
    empty cells each face-connected inside the block, or the block uniform)."""
    corners = list(itertools.product((0, 1), repeat=3))
    good = np.zeros(256, dtype=bool)
    for pattern in range(256):
        solid = [bool(pattern >> (4 * x + 2 * y + z) & 1) for x, y, z in corners]
        ok = True
        for value in (True, False):
            members = [c for c, s in zip(corners, solid) if s == value]
            if not members:
                continue
            seen, stack = {members[0]}, [members[0]]
            while stack:
                c = stack.pop()
                for m in members:
                    if m not in seen and sum(abs(a - b) for a, b in zip(c, m)) == 1:
                        seen.add(m)
                        stack.append(m)
            ok &= len(seen) == len(members)
        good[pattern] = ok
    return good


_GOOD_VERTEX = _block_tables()


def nonmanifold_edges(solid: np.ndarray) -> np.ndarray:
    """The two empty cells (k, 2, 3) around every grid edge whose other two cells are
    solid and touch along that edge only."""
    found = []
    for axis in range(3):
        a = np.moveaxis(solid, axis, 0)
        c00, c10, c01, c11 = a[:, :-1, :-1], a[:, 1:, :-1], a[:, :-1, 1:], a[:, 1:, 1:]
        for hit, pair in ((c00 & c11 & ~c10 & ~c01, ((1, 0), (0, 1))),
                          (c10 & c01 & ~c00 & ~c11, ((0, 0), (1, 1)))):
            idx = np.argwhere(hit)                        # (layer, lower corner in the plane)
            # back to (x, y, z): moveaxis put ``axis`` first
            order = np.argsort([axis] + [k for k in range(3) if k != axis])
            found.append(np.stack([(idx + np.array([0, di, dj]))[:, order] for di, dj in pair], axis=1))
    return np.concatenate(found)


def nonmanifold_blocks(solid: np.ndarray) -> np.ndarray:
    """Lower corners (k, 3) of the 2 x 2 x 2 blocks whose centre vertex is not a single
    fan of the boundary (solid or empty cells split into parts inside the block)."""
    s = solid.astype(np.int64)
    pattern = np.zeros(tuple(n - 1 for n in solid.shape), dtype=np.int64)
    for x, y, z in itertools.product((0, 1), repeat=3):
        pattern |= s[x:x + pattern.shape[0], y:y + pattern.shape[1], z:z + pattern.shape[2]] \
            << (4 * x + 2 * y + z)
    return np.argwhere(~_GOOD_VERTEX[pattern])


def _fill_cavities(solid: np.ndarray) -> tuple[np.ndarray, int]:
    empty, count = ndimage.label(~solid)
    outside = empty[0, 0, 0]
    cavity = (empty != outside) & ~solid
    return solid | cavity, int(cavity.sum())


def repair(solid: np.ndarray, fraction: np.ndarray) -> tuple[np.ndarray, dict]:
    """The repaired cells (see the module docstring) and what was changed:
    ``dropped_component_cells`` (cells of smaller solid parts removed),
    ``cavity_cells`` and ``manifold_cells`` (cells added), ``manifold_rounds``."""
    solid, cavities = _fill_cavities(solid)
    added, rounds = 0, 0
    offsets = np.array(list(itertools.product((0, 1), repeat=3)))
    inner = np.zeros(solid.shape, dtype=bool)
    inner[1:-1, 1:-1, 1:-1] = True
    # cells on the grid's outer layer are never filled (the surface keeps empty cells
    # around it), unless nothing else is left
    score = np.where(inner, fraction, fraction - 2.0)
    while True:
        edges = nonmanifold_edges(solid)
        if len(edges):                                    # edges first: one of their two cells
            cells = edges
        else:
            blocks = nonmanifold_blocks(solid)
            if not len(blocks):
                break
            cells = blocks[:, None, :] + offsets[None, :, :]      # (k, 8, 3)
        rounds += 1
        frac = score[cells[..., 0], cells[..., 1], cells[..., 2]]
        full = solid[cells[..., 0], cells[..., 1], cells[..., 2]]
        # the empty cell with the largest fraction (the first of equals)
        best = np.argmax(np.where(full, -np.inf, frac), axis=1)
        chosen = cells[np.arange(len(cells)), best]
        flat = np.unique(np.ravel_multi_index(chosen.T, solid.shape))
        solid = solid.copy()
        solid.flat[flat] = True
        added += len(flat)
        solid, more = _fill_cavities(solid)
        cavities += more
    # parts that touch nothing else, not even along an edge (those were joined above)
    labels, count = ndimage.label(solid)
    dropped = 0
    if count > 1:
        sizes = ndimage.sum(solid, labels, index=np.arange(1, count + 1))
        keep = 1 + int(np.argmax(sizes))
        dropped = int(solid.sum() - sizes[keep - 1])
        solid = labels == keep
    return solid, {"dropped_component_cells": dropped, "cavity_cells": cavities,
                   "manifold_cells": added, "manifold_rounds": rounds}
