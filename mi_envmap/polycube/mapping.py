"""The map from a mesh onto its polycube surface, its fold-overs and its distortion.

Every mesh vertex gets a point on the polycube surface (grid coordinates): first where
the line through it along its normal meets the surface (the nearer hit, forwards or
backwards, within 1.5 cells; else the closest point of the surface; a *stray*, more
than :data:`STRAY` from its neighbours' mean because its normal met another sheet of
the surface, takes the closest point to that mean instead), then Laplacian
relaxation constrained to the surface: a vertex moves halfway to the mean of its
neighbours' points and back onto the surface (by the projection below, which is
continuous where such means lie): a few rounds for every vertex; then each polycube
vertex shared by 5 or 6 squares gets a mesh vertex pinned to it and the mesh around it
a Tutte embedding in the cone there (``cones``), the other vertices a few more rounds;
then, while triangles fold, the vertices of folded triangles and of their two rings
relax again (the cones' regions re-embedded after each round), until none folds or
every folded triangle lies in a cone's region (nothing left to move). Inside a triangle the
map is the linear interpolation of its three points projected onto the surface
(:meth:`Surface.project`), which is exactly what a renderer does with the
interpolated per-vertex coordinate.

A triangle *folds* where that map reverses orientation or collapses: the determinant
of d(s, t) / d(b1, b2) (local square coordinates against the triangle's barycentrics,
counter-clockwise seen from outside on both sides) is at most :data:`COLLAPSE` of its
mean over the triangle, or the projection is undefined, at any of its test points (:data:`TEST_BARYCENTRICS`: the centroids of the
25 triangles of its 5 x 5 subdivision, the centroid among them; 7 points along each
edge and one at each corner, 1 % inside; the points a tenth in from the corners). A determinant of exactly 0 is a collapse, not a rounding: the projection
takes whole regions of space onto a polycube edge (a wedge beside a notch's bare edge;
the octants that touch bare edges only; the quarter of a grid plane beside a concave
corner, in which a triangle whose vertices lie on that plane stays), and the texel
density there is 0. Such regions meet a triangle mostly in a sliver along an edge or
at a corner, which a centroid and three points near the corners missed.
The vertices of folded triangles that relaxation leaves are moved by ``untangle``.
"""

from __future__ import annotations

import drjit as dr
import mitsuba as mi
import numpy as np
from scipy import sparse
from scipy.spatial import cKDTree

from . import cones
from .surface import Surface
from .voxelize import Mesh

__all__ = ["closest_points", "normal_points", "onto_surface", "vertex_adjacency", "map_vertices", "TEST_BARYCENTRICS",
           "CENTROID", "euler_characteristic", "map_jacobians", "test_determinants", "COLLAPSE", "folded_points", "folded_triangles", "distortion"]


def _subdivision_centroids(n: int) -> np.ndarray:
    """Barycentrics (n², 3) of the centroids of the n² triangles of an n x n subdivision."""
    up = [(i + 1 / 3, j + 1 / 3) for i in range(n) for j in range(n - i)]
    down = [(i + 2 / 3, j + 2 / 3) for i in range(n - 1) for j in range(n - 1 - i)]
    b12 = np.array(up + down) / n
    return np.column_stack([1.0 - b12.sum(axis=1), b12])


def _near_boundary(n: int, inset: float) -> np.ndarray:
    """Barycentrics (3 n + 3, 3): ``n`` points along each edge and one at each corner,
    ``inset`` (barycentric) inside the triangle."""
    along = np.arange(1, n + 1) / (n + 1)
    edges = [np.roll(np.column_stack([np.full(n, inset), (1 - inset) * along, (1 - inset) * (1 - along)]), k, axis=1)
             for k in range(3)]
    corners = np.full((3, 3), inset) + (1.0 - 3.0 * inset) * np.eye(3)
    return np.concatenate(edges + [corners])


#: Barycentric test points (b0, b1, b2) of every triangle (module docstring).
TEST_BARYCENTRICS = np.concatenate([_subdivision_centroids(5), _near_boundary(7, 0.01),
                                    np.full((3, 3), 0.1) + 0.7 * np.eye(3)])
#: The centroid's barycentrics.
CENTROID = np.full(3, 1.0 / 3.0)


def closest_points(surface: Surface, g: np.ndarray, candidates: int = 16) -> np.ndarray:
    """Closest points (k, 3) of the polycube surface to grid points ``g`` (k, 3), among
    the ``candidates`` squares with the nearest centres."""
    centres = surface.origin + 0.5 * (surface.u + surface.v)
    k = min(candidates, surface.count)
    _, idx = cKDTree(centres).query(g, k=k)
    idx = idx.reshape(len(g), k)
    o, u, v = surface.origin[idx], surface.u[idx], surface.v[idx]
    rel = g[:, None, :] - o
    s = np.clip((rel * u).sum(-1), 0.0, 1.0)
    t = np.clip((rel * v).sum(-1), 0.0, 1.0)
    p = o + s[..., None] * u + t[..., None] * v
    best = np.argmin(((p - g[:, None, :]) ** 2).sum(-1), axis=1)
    return p[np.arange(len(g)), best]


#: Farthest a vertex may lie from its polycube point along its normal (cells).
NORMAL_REACH = 1.5
#: Start of the normal rays behind each vertex (cells).
_BEHIND = 1e-3


def normal_points(surface: Surface, g: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Polycube points (k, 3) of grid points ``g`` along unit ``normals`` (module
    docstring): the nearer surface hit along +n or -n within ``NORMAL_REACH``, else
    the closest point."""
    from ..mitsuba.meshes import mitsuba_mesh
    verts, faces = surface.triangles()
    scene = mi.load_dict({"type": "scene", "polycube": mitsuba_mesh(verts, faces)})
    best = np.full(len(g), np.inf)
    out = closest_points(surface, g)
    for direction in (1.0, -1.0):
        # from a hair behind the vertex: a vertex that lies on the surface meets it there
        d = direction * normals
        ray = mi.Ray3f(mi.Point3f((g - _BEHIND * d).T.astype(np.float32)), mi.Vector3f(d.T.astype(np.float32)))
        ray.maxt = NORMAL_REACH + _BEHIND
        si = scene.ray_intersect(ray)
        t = np.where(np.array(si.is_valid(), dtype=bool), np.array(si.t, dtype=np.float64) - _BEHIND, np.inf)
        nearer = np.abs(t) < best
        out[nearer] = np.array(si.p, dtype=np.float64).T[nearer]
        best = np.minimum(best, np.abs(t))
    return out


def vertex_adjacency(faces: np.ndarray, count: int) -> sparse.csr_matrix:
    """Symmetric 0/1 vertex adjacency of a triangle mesh."""
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    a = sparse.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(count, count)).tocsr()
    a = ((a + a.T) > 0).astype(np.float64)
    return a.tocsr()


def map_jacobians(surface: Surface, images: np.ndarray, faces: np.ndarray, bary: np.ndarray):
    """The map at barycentrics ``bary`` ((3,) for every triangle, or (F, 3), one row per
    triangle) of the triangles ``faces`` (F, 3): (square (F,), st (F, 2), jacobian
    (F, 2, 2) = d(s, t) / d(b1, b2), valid (F,))."""
    c = images[faces]                                  # (F, 3, 3)
    e1 = mi.Vector3f((c[:, 1] - c[:, 0]).T.astype(np.float32))
    e2 = mi.Vector3f((c[:, 2] - c[:, 0]).T.astype(np.float32))
    bary = np.broadcast_to(bary, (len(faces), 3))
    base = mi.Point3f(np.einsum("fij,fi->fj", c, bary).T.astype(np.float32))
    out = []
    for edge in (e1, e2):
        h = mi.Float(0.0)
        dr.enable_grad(h)
        square, st, valid = surface.project(base + edge * h)
        dr.forward_from(h)
        out.append(np.stack([np.array(dr.grad(st.x)), np.array(dr.grad(st.y))], axis=1))
    jac = np.stack(out, axis=2).astype(np.float64)      # columns: d/db1, d/db2
    return (np.array(square, dtype=np.int64), np.array(dr.detach(st), dtype=np.float64).T,
            jac, np.array(valid, dtype=bool))


def test_determinants(surface: Surface, corners: np.ndarray) -> np.ndarray:
    """Determinants (F, P) of d(s, t) / d(b1, b2) (square areas per barycentric area,
    x 2) at the P test points of triangles whose vertices' polycube points are
    ``corners`` (F, 3, 3): <= 0 where the triangle folds there, -inf where the
    projection is undefined (module docstring)."""
    count = len(TEST_BARYCENTRICS)
    c = corners[np.repeat(np.arange(len(corners)), count)].reshape(-1, 3)
    faces = np.arange(len(c)).reshape(-1, 3)
    _, _, jac, valid = map_jacobians(surface, c, faces, np.tile(TEST_BARYCENTRICS, (len(corners), 1)))
    return np.where(valid, np.linalg.det(jac), -np.inf).reshape(len(corners), count)


#: A test point whose determinant is at most this share of its triangle's mean
#: |determinant| counts as collapsed: a density a thousandth of the triangle's own is
#: the edge of a collapsed wedge (measured: a coarse torus, 24 x 12 quads, mapped with
#: a least density 1e-18 of the mean where only <= 0 counted).
COLLAPSE = 1e-3


def folded_points(det: np.ndarray) -> np.ndarray:
    """Mask (F, P) of the test points that fold or collapse, from their determinants
    (:func:`test_determinants`)."""
    return det <= COLLAPSE * np.abs(np.where(np.isfinite(det), det, 0.0)).mean(axis=1, keepdims=True)


def folded_triangles(surface: Surface, images: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Mask (F,) of the triangles that fold (module docstring)."""
    return folded_points(test_determinants(surface, images[faces])).any(axis=1)


def onto_surface(surface: Surface, g: np.ndarray) -> np.ndarray:
    """Points of the polycube surface (k, 3) for grid points ``g`` near it: the
    projection of interpolated coordinates (:meth:`Surface.project`), or the closest
    point where that is undefined."""
    if not len(g):                                     # Dr.Jit arrays of size 0 do not mix with scalars
        return g.copy()
    square, st, valid = surface.project(mi.Point3f(g.T.astype(np.float32)))
    out = surface.point(np.array(square, dtype=np.int64), np.array(st, dtype=np.float64).T)
    bad = ~np.array(valid, dtype=bool)
    if bad.any():
        out[bad] = closest_points(surface, g[bad])
    return out


#: Distance (cells) from its neighbours' mean beyond which a vertex's first point is
#: taken for a stray. Measured (``scripts/polycube_folds.py``): without it the torus
#: folds at cell 0.4 (24 triangles), with it not.
STRAY = 0.75


def map_vertices(mesh: Mesh, surface: Surface, smoothing: int = 10, max_rounds: int = 200,
                 alpha: float = 0.5):
    """Polycube points (V, 3, grid coordinates) of the mesh vertices, the number of fold
    relaxation rounds run and the pinned vertices ((k, 2): lattice point, mesh vertex)
    (module docstring): after the normal projection, ``smoothing`` rounds of relaxation
    of every vertex, the cones pinned, ``smoothing`` rounds of every other vertex, the
    cones' regions embedded, then rounds on the vertices near folded triangles
    (:func:`_relax_folds`). :func:`mi_envmap.polycube.untangle.map_without_folds` untangles
    the folds left."""
    g = surface.voxels.to_grid(mesh.vertices)
    images = normal_points(surface, g, mesh.normals)
    adj = vertex_adjacency(mesh.faces, len(g))
    degree = np.asarray(adj.sum(axis=1)).ravel()
    # a normal that met the wrong sheet of the surface: the closest point to its
    # neighbours' points instead
    mean = (adj @ images) / degree[:, None]
    stray = np.linalg.norm(images - mean, axis=1) > STRAY
    images[stray] = closest_points(surface, mean[stray])

    def relax(move):
        mean = (adj @ images) / degree[:, None]
        images[move] = onto_surface(surface, images[move] + alpha * (mean[move] - images[move]))

    everything = np.ones(len(g), dtype=bool)
    for _ in range(smoothing):
        relax(everything)
    pins = cones.cone_vertices(surface, images, degree)
    images[pins[:, 1]] = surface.lattice[pins[:, 0]]
    free = np.ones(len(g), dtype=bool)
    free[pins[:, 1]] = False
    for _ in range(smoothing):
        relax(free)
    regions = cones.cone_regions(surface, images, adj, pins, mesh.faces)
    for region in regions:
        free[region.inner] = False
    cones.embed_regions(images, adj, regions)
    rounds = _relax_folds(surface, images, mesh.faces, adj, free, regions, relax, max_rounds)
    return images, rounds, pins


def euler_characteristic(faces: np.ndarray, vertices: int) -> int:
    """V - E + F of a closed triangle mesh (E = 3 F / 2)."""
    return int(vertices - 3 * len(faces) // 2 + len(faces))


#: Relaxation rounds on folds without fewer folds after which they stop (the rest is
#: ``untangle``'s): measured (``scripts/polycube_folds.py``), the folds that 5 rounds
#: leave are those that 200 leave (on the torus of the issue: 8 triangles after 200
#: rounds, 90 s).
PATIENCE = 5


def _relax_folds(surface, images, faces, adj, free, regions, relax, max_rounds: int) -> int:
    """Rounds of relaxation of the free vertices near folded triangles (two rings), the
    cones' regions re-embedded after each, until none folds, none of them is free,
    :data:`PATIENCE` rounds have not lowered the count of folds, or ``max_rounds`` have
    run; the rounds run."""
    fewest, since = np.inf, 0
    for rounds in range(max_rounds):
        folded = folded_triangles(surface, images, faces)
        if folded.sum() < fewest:
            fewest, since = folded.sum(), 0
        since += 1
        move = np.zeros(len(images), dtype=bool)
        move[faces[folded].ravel()] = True
        for _ in range(2):
            move |= (adj @ move.astype(np.float64)) > 0
        move &= free
        if not move.any() or since > PATIENCE:         # none, or all in the cones' regions
            return rounds
        relax(move)
        cones.embed_regions(images, adj, regions)
    return max_rounds


def distortion(mesh: Mesh, surface: Surface, images: np.ndarray) -> dict:
    """Per-triangle distortion of the mesh -> polycube map, at each centroid.

    Returns
    -------
    dict
        ``area_ratio`` (F,): polycube area per mesh area (square side = 1 cell, mesh
        area in world units), divided by its mean over the surface (total polycube
        area / mesh area), so 1 is an equiareal map; ``anisotropy`` (F,): σ1 / σ2 of the
        map's Jacobian (1 is conformal); ``scale`` (F,): polycube area per world area
        (not normalised); ``square``, ``st``: where each centroid lands.
    """
    v, f = mesh.vertices, mesh.faces
    square, st, jac_b, _ = map_jacobians(surface, images, f, CENTROID)
    e1, e2 = v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]
    # an orthonormal frame of each triangle: x along e1
    x = e1 / np.linalg.norm(e1, axis=1, keepdims=True)
    nrm = np.cross(e1, e2)
    area = 0.5 * np.linalg.norm(nrm, axis=1)
    y = np.cross(nrm / (2 * area)[:, None], x)
    frame = np.stack([np.stack([(e1 * x).sum(1), (e1 * y).sum(1)], 1),
                      np.stack([(e2 * x).sum(1), (e2 * y).sum(1)], 1)], axis=2)  # columns e1, e2
    jac = jac_b @ np.linalg.inv(frame)                 # d(s, t) / d(x, y), world units
    sv = np.linalg.svd(jac, compute_uv=False)
    scale = np.abs(np.linalg.det(jac))
    mean_scale = surface.count / area.sum()
    return {"area_ratio": scale / mean_scale, "anisotropy": sv[:, 0] / np.maximum(sv[:, 1], 1e-300),
            "scale": scale, "mesh_area": area, "square": square, "st": st}
