"""Untangling: the folds that relaxation and the cones' embedding leave, removed by
moving single vertices on the polycube surface.

Relaxation moves vertices towards their neighbours' mean whatever that does to the
triangles around them, and the cones' Tutte embedding is fold-free in the cone's chart
but not always under the projection of interpolated coordinates (a triangle at the
pinned vertex whose other two vertices lie on squares that share no edge through it:
its chords cross the wedge that the projection takes onto a notch's bare edge, where
the texel density is 0). This step looks at the map as the renderer reads it.

At each test point of a triangle (:func:`mapping.test_determinants`), the determinant
over twice its mesh area (grid units) is the map's area scale; over the mean area scale
(polycube area / mesh area) it is the point's *quality*: 1 the mean density, <= 0 a
fold. A triangle's quality is the least of its points'; it folds where
:func:`mapping.folded_points` says so.
While triangles fold, a set of their vertices, no two
in one triangle (so that each vertex's triangles are its own), moves at once: each
vertex tries :data:`_TRIES` points on the surface (towards its neighbours' mean, and
around where it is in its square's plane, at a half and a quarter of its mean edge
length; next to a cone point, turned about it in its chart by :data:`_TURNS`: the
fan of triangles around a pinned vertex must spread over the cone, each triangle on two
squares at most that share an edge through it, and single moves across the squares
fold its neighbours first), taken onto the surface by :func:`mapping.onto_surface`, and keeps the best
for its own triangles: fewest test points folded (a graded count: a fold or a
collapsed wedge shrinks point by point as the vertex moves), then the largest least
quality (up to :data:`TARGET`), where that is better than where it is. A vertex pinned to a cone
point never moves. A vertex that found nothing better waits until some vertex has
moved (so that the other vertices of its folded triangles get their turn); when every
candidate waits, the candidates grow by one ring around the folded triangles (up to
:data:`_RINGS`). It stops when no triangle folds, when every candidate at the farthest
ring waits, or after ``rounds``.
"""

from __future__ import annotations

import mitsuba as mi
import numpy as np
from scipy import sparse

from . import cones, mapping
from .surface import Surface

__all__ = ["TARGET", "untangle"]

#: Least quality (area scale / mean area scale) the untangling aims for: above 0 by a
#: margin, so that a triangle does not graze a collapsed wedge between test points.
TARGET = 0.05
#: Directions tried around a vertex, at each of two distances.
_DIRECTIONS = 8
#: Turns (chart radians) about a cone point tried by the vertices joined to it.
_TURNS = np.radians([-30.0, -12.0, 12.0, 30.0])
#: Points tried per vertex and round: 2 towards its neighbours' mean, 2 x 8 around it,
#: the turns.
_TRIES = 2 + 2 * _DIRECTIONS + len(_TURNS)
#: Rings beyond the low triangles' own vertices that a stuck round moves too.
_RINGS = 2


def _triangles(surface, corners, double_area, mean_scale):
    """(folded (F,) bool, least quality (F,)) of triangles whose vertices' polycube points
    are ``corners`` (F, 3, 3) (module docstring; folded: :func:`mapping.folded_points`)."""
    det = mapping.test_determinants(surface, corners)
    return mapping.folded_points(det).any(axis=1), det.min(axis=1) / (double_area * mean_scale)


def _independent(candidates: np.ndarray, adj: sparse.csr_matrix) -> np.ndarray:
    """Of ``candidates`` (in order), those taken greedily so that no two are neighbours."""
    taken, blocked = [], set()
    for v in candidates:
        if v not in blocked:
            taken.append(v)
            blocked.update(adj.indices[adj.indptr[v]:adj.indptr[v + 1]].tolist())
            blocked.add(v)
    return np.array(taken, dtype=np.int64)


def _turned(images: np.ndarray, adj: sparse.csr_matrix, movers: np.ndarray, charts: dict) -> list:
    """Points (k, 3) of each mover turned about a cone point it is joined to by each angle
    of :data:`_TURNS` in that cone's chart (its own point where it is joined to none)."""
    out = [images[movers].copy() for _ in _TURNS]
    for pinned, chart in charts.items():
        near = np.nonzero(np.isin(movers, adj.indices[adj.indptr[pinned]:adj.indptr[pinned + 1]]))[0]
        if not len(near):
            continue
        xy, _ = chart.to_chart(images[movers[near]])
        for k, angle in enumerate(_TURNS):
            c, s = np.cos(angle), np.sin(angle)
            out[k][near] = chart.from_chart(xy @ np.array([[c, s], [-s, c]]))
    return out


def _tries(surface: Surface, images: np.ndarray, adj: sparse.csr_matrix, movers: np.ndarray,
           charts: dict) -> np.ndarray:
    """Points (_TRIES, k, 3) on the surface that each mover tries (module docstring)."""
    degree = np.asarray(adj[movers].sum(axis=1)).ravel()
    here = images[movers]
    mean = (adj[movers] @ images) / degree[:, None]
    nb = adj[movers].tocoo()
    reach = np.bincount(nb.row, np.linalg.norm(images[nb.col] - here[nb.row], axis=1), len(movers)) / degree
    square = np.array(surface.project(mi.Point3f(here.T.astype(np.float32)))[0], dtype=np.int64)
    u, v = surface.u[square], surface.v[square]
    angle = 2.0 * np.pi * np.arange(_DIRECTIONS) / _DIRECTIONS
    around = np.cos(angle)[:, None, None] * u[None] + np.sin(angle)[:, None, None] * v[None]
    points = [here + 0.5 * (mean - here), mean]
    for step in (0.5, 0.25):
        points.extend(here + step * reach[:, None] * around)
    points = np.stack(points + _turned(images, adj, movers, charts))          # (_TRIES, k, 3)
    return mapping.onto_surface(surface, points.reshape(-1, 3)).reshape(points.shape)


def _best_moves(surface, images, faces, star, movers, tries, double_area, mean_scale):
    """For each mover: the index of its best try and whether it beats staying (module
    docstring), from the qualities of its own triangles."""
    star = star[movers].tocoo()                                    # (mover, triangle) pairs
    options = np.concatenate([images[movers][None], tries])       # option 0: stay
    count = len(options)
    f = faces[star.col]
    corners = np.repeat(images[f][None], count, axis=0)            # (count, pairs, 3, 3)
    corner = np.argmax(f == movers[star.row][:, None], axis=1)
    pairs = np.arange(len(star.row))
    corners[:, pairs, corner] = options[:, star.row]
    det = mapping.test_determinants(surface, corners.reshape(-1, 3, 3))
    bad = mapping.folded_points(det).reshape(count, len(pairs), -1)
    q = (det / (np.tile(double_area[star.col], count) * mean_scale)[:, None]).reshape(count, len(pairs), -1)
    folded = np.zeros((count, len(movers)))
    least = np.full((count, len(movers)), np.inf)
    for k in range(count):
        np.add.at(folded[k], star.row, bad[k].sum(axis=1))
        np.minimum.at(least[k], star.row, q[k].min(axis=1))
    # fewest folded test points first, then the largest least quality up to the target
    score = -folded * 1e6 + np.minimum(least, TARGET)
    best = np.argmax(score, axis=0)
    cols = np.arange(len(movers))
    return best, score[best, cols] > score[0, cols]


def untangle(surface: Surface, images: np.ndarray, faces: np.ndarray, adj: sparse.csr_matrix,
             charts: dict, double_area: np.ndarray, rounds: int = 60) -> tuple[np.ndarray, int]:
    """Move vertices off folds (module docstring).

    Parameters
    ----------
    surface : Surface
    images : (V, 3) float64
        Polycube points of the mesh vertices (grid coordinates), on the surface.
    faces : (F, 3) int64
    adj : (V, V) csr_matrix
        Vertex adjacency (:func:`mapping.vertex_adjacency`).
    charts : dict
        Mesh vertex pinned to a cone point -> its :class:`cones.ConeChart`: these never
        move, and their neighbours also try turns about them.
    double_area : (F,) float64
        Mesh triangle areas x 2, grid units² (> 0).
    rounds : int
        Most rounds.

    Returns
    -------
    (images (V, 3), a new array; rounds run).
    """
    images = images.copy()
    fixed = np.zeros(len(images), dtype=bool)
    fixed[list(charts)] = True
    star = sparse.csr_matrix((np.ones(faces.size), (faces.ravel(), np.repeat(np.arange(len(faces)), 3))),
                             shape=(len(images), len(faces)))
    mean_scale = surface.count / (0.5 * double_area.sum())
    low, q = _triangles(surface, images[faces], double_area, mean_scale)
    ring, stuck = 0, np.zeros(len(images), dtype=bool)
    for done in range(rounds):
        if not low.any():
            return images, done
        near = np.zeros(len(images), dtype=bool)
        near[faces[low].ravel()] = True
        for _ in range(ring):
            near |= (adj @ near.astype(np.float64)) > 0
        worst = np.full(len(images), np.inf)
        np.minimum.at(worst, faces[low].ravel(), np.repeat(q[low], 3))
        candidates = np.nonzero(near & ~fixed & ~stuck)[0]
        if not len(candidates):
            if ring == _RINGS:
                return images, done
            ring, stuck[:] = ring + 1, False
            continue
        movers = _independent(candidates[np.argsort(worst[candidates], kind="stable")], adj)
        tries = _tries(surface, images, adj, movers, charts)
        best, better = _best_moves(surface, images, faces, star, movers, tries, double_area, mean_scale)
        stuck[movers[~better]] = True
        if better.any():
            ring, stuck[:] = 0, False
            moved = movers[better]
            images[moved] = tries[best[better] - 1, np.nonzero(better)[0]]
            touched = np.unique(star[moved].indices)
            low[touched], q[touched] = _triangles(surface, images[faces[touched]], double_area[touched],
                                                  mean_scale)
    return images, rounds


def map_without_folds(mesh, surface: Surface, max_rounds: int = 200) -> tuple[np.ndarray, int]:
    """Polycube points (V, 3, grid coordinates) of the mesh vertices and the rounds run:
    :func:`mapping.map_vertices`, then :func:`untangle` on the folds left, every vertex but
    the pinned ones free, where the polycube has the mesh's genus (where it has not, as
    when cells close a hole, every map folds)."""
    images, rounds, pins = mapping.map_vertices(mesh, surface, max_rounds=max_rounds)
    g = surface.voxels.to_grid(mesh.vertices)
    if surface.euler_characteristic() != mapping.euler_characteristic(mesh.faces, len(g)):
        return images, rounds                          # another genus: no map without folds
    v = g[mesh.faces]
    double_area = np.linalg.norm(np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]), axis=1)
    charts = {int(m): cones.ConeChart.around(surface, int(c)) for c, m in pins}
    adj = mapping.vertex_adjacency(mesh.faces, len(g))
    images, untangled = untangle(surface, images, mesh.faces, adj, charts, double_area)
    return images, rounds + untangled
