"""The map around polycube vertices shared by five or six squares: cone points.

The polycube surface around such a vertex V is a cone of angle Φ = 450° or 540°
(90° per square), which a mesh triangle whose image spans V cannot cover without
folding: its chords pass V on one side. So one mesh vertex is *pinned* to V (the one
whose image is nearest, :func:`cone_vertices`), and the mesh vertices around it are
placed by a Tutte embedding in the cone's *chart*: the squares around V in their
counter-clockwise order (seen from outside), unfolded by polar coordinates about V
with every angle scaled by 360° / Φ (:class:`ConeChart`). The pinned vertex sits at the
chart's origin, the ring of mesh vertices around the region at their images' chart
points, every other vertex of the region at the mean of its neighbours (uniform
weights: Tutte's barycentric embedding, fold-free in the chart where the ring is
convex), then back onto the squares. Consecutive neighbours of the pinned vertex
then lie less than 180° apart on the cone (a vertex of 4 or more neighbours spread
evenly), so that no chord of its triangles passes V on the wrong side.

The region of a cone (:func:`cone_regions`): the mesh vertices whose images lie on V's
squares within :data:`REGION_REACH` of V and are joined to the pinned vertex through
such vertices. Its ring of fixed vertices (their neighbours outside it) may lie beyond
V's squares: a ring point there takes the angle of its closest point on them and its
distance from V, which keeps the ring around the origin in the order it has on the
surface, so that the mesh around a cone is embedded whatever the size of its triangles
against the cells (a ring confined to V's squares left no region at all where mesh
edges are about a cell long).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import sparse
from scipy.sparse import linalg as splinalg
from scipy.spatial import cKDTree

from .surface import Surface

__all__ = ["CONE_SQUARES", "REGION_REACH", "ConeChart", "cone_vertices", "cone_regions", "embed_regions"]

#: Polycube vertices shared by this many squares or more are cone points.
CONE_SQUARES = 5
#: Distance (grid units) within which a point counts as lying on a square's plane.
_ON_PLANE = 1e-5
#: Farthest (grid units) a region's vertex lies from its cone point: three quarters of
#: the way to the next polycube vertex, so that neighbouring cones' regions (cone points
#: 1 apart) keep a band of relaxed vertices between them. Measured
#: (``scripts/polycube_folds.py``): of 0.5, 0.6, 0.75, 0.9 and 1.0 the one that leaves
#: the committed shapes and the torus at every cell fold-free (0.9 and 1.0 fold the
#: genus-2 shape at 0.2: 12 and 2 triangles; 0.5 and 0.6 fold the box at 0.1: 14 and 8
#: against 5).
REGION_REACH = 0.75


@dataclass
class ConeChart:
    """The squares around a polycube vertex, unfolded (module docstring).

    Attributes
    ----------
    vertex : (3,) int64
        The polycube vertex V (grid coordinates).
    squares : (k,) int64
        Its squares, counter-clockwise seen from outside.
    first, second : (k, 3) float64
        Unit directions of each square's two edges from V, in that order: square i
        spans the angles i 90° .. (i + 1) 90° about V, from ``first`` to ``second``.
    """

    vertex: np.ndarray
    squares: np.ndarray
    first: np.ndarray
    second: np.ndarray

    @property
    def angle(self) -> float:
        """The cone angle Φ (radians)."""
        return 0.5 * np.pi * len(self.squares)

    def to_chart(self, g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Chart points (m, 2) of grid points ``g`` (m, 3) and a mask of those that lie on
        one of the chart's squares. A point off them (on the surface beyond the chart's
        squares) gets the angle of its closest point on them and its distance from V."""
        rel = g[:, None, :] - self.vertex[None, None, :]
        a = (rel * self.first[None]).sum(-1)                          # (m, k)
        b = (rel * self.second[None]).sum(-1)
        normal = np.cross(self.first, self.second)
        off = np.abs((rel * normal[None]).sum(-1))
        inside = (off < _ON_PLANE) & (a > -_ON_PLANE) & (b > -_ON_PLANE) & \
            (a < 1 + _ON_PLANE) & (b < 1 + _ON_PLANE)
        on = inside.any(axis=1)
        a, b = np.clip(a, 0.0, 1.0), np.clip(b, 0.0, 1.0)
        closest = a[..., None] * self.first[None] + b[..., None] * self.second[None]
        i = np.argmin(((rel - closest) ** 2).sum(-1), axis=1)
        rows = np.arange(len(g))
        a, b = a[rows, i], b[rows, i]
        theta = (0.5 * np.pi * i + np.arctan2(b, a)) * (2.0 * np.pi / self.angle)
        r = np.linalg.norm(rel[:, 0], axis=1)
        return np.stack([r * np.cos(theta), r * np.sin(theta)], axis=1), on

    def from_chart(self, xy: np.ndarray) -> np.ndarray:
        """Grid points (m, 3) on the chart's squares of chart points ``xy`` (m, 2)."""
        phi = np.mod(np.arctan2(xy[:, 1], xy[:, 0]), 2.0 * np.pi) * (self.angle / (2.0 * np.pi))
        i = np.minimum((phi // (0.5 * np.pi)).astype(np.int64), len(self.squares) - 1)
        alpha = phi - 0.5 * np.pi * i
        r = np.hypot(xy[:, 0], xy[:, 1])
        a = np.clip(r * np.cos(alpha), 0.0, 1.0)
        b = np.clip(r * np.sin(alpha), 0.0, 1.0)
        return self.vertex[None, :] + a[:, None] * self.first[i] + b[:, None] * self.second[i]

    @classmethod
    def around(cls, surface: Surface, lattice_vertex: int) -> "ConeChart":
        """The chart of :attr:`Surface.lattice` vertex ``lattice_vertex``."""
        squares, corner = np.nonzero(surface.corner_vertex == lattice_vertex)
        u, v = surface.u[squares], surface.v[squares]
        # the edges from the corner, counter-clockwise (u x v is the outward normal)
        first = np.select([corner[:, None] == c for c in range(3)], [u, v, -v], -u)
        second = np.select([corner[:, None] == c for c in range(3)], [v, -u, u], -v)
        order = [0]
        for _ in range(len(squares) - 1):
            nxt = np.nonzero(np.all(np.isclose(first, second[order[-1]]), axis=1))[0]
            order.append(int(nxt[0]))
        order = np.array(order)
        return cls(surface.lattice[lattice_vertex].astype(np.float64), squares[order], first[order],
                   second[order])


#: Fewest neighbours of a pinned mesh vertex, where the nearest candidates have them.
PIN_DEGREE = 6
#: Candidates (nearest images) for the pinned vertex of each cone.
_CANDIDATES = 8


def cone_vertices(surface: Surface, images: np.ndarray, degree: np.ndarray) -> np.ndarray:
    """(k, 2) pairs (lattice vertex, mesh vertex): each cone point and, of the mesh
    vertices with the :data:`_CANDIDATES` nearest images, the nearest with
    :data:`PIN_DEGREE` neighbours or more (the nearest of all where none has), each mesh
    vertex at most once, nearest pairs first."""
    valence = np.bincount(surface.corner_vertex.ravel(), minlength=len(surface.lattice))
    cones = np.nonzero(valence >= CONE_SQUARES)[0]
    if not len(cones):
        return np.zeros((0, 2), dtype=np.int64)
    k = min(_CANDIDATES, len(images))
    dist, idx = cKDTree(images).query(surface.lattice[cones].astype(np.float64), k=k)
    dist, idx = dist.reshape(len(cones), k), idx.reshape(len(cones), k)
    few = degree[idx] < PIN_DEGREE
    dist = np.where(few & ~few.all(axis=1, keepdims=True), dist + np.inf, dist)
    pairs, taken_cone, taken_vertex = [], np.zeros(len(cones), bool), set()
    for flat in np.argsort(dist, axis=None, kind="stable"):
        c, j = divmod(int(flat), k)
        if not taken_cone[c] and int(idx[c, j]) not in taken_vertex:
            taken_cone[c] = True
            taken_vertex.add(int(idx[c, j]))
            pairs.append((cones[c], idx[c, j]))
    return np.array(pairs, dtype=np.int64)


@dataclass
class ConeRegion:
    """The mesh vertices a cone's Tutte embedding places: ``inner`` (k,), its ``ring``
    of fixed vertices (r,), the ``pinned`` mesh vertex, its neighbours in their cyclic
    order around it (``fan``) and the ``chart``."""

    chart: ConeChart
    pinned: int
    inner: np.ndarray
    ring: np.ndarray
    fan: np.ndarray


def _fan(faces: np.ndarray, vertex: int) -> np.ndarray:
    """The neighbours of ``vertex`` of a closed mesh in their cyclic order around it."""
    around = faces[(faces == vertex).any(axis=1)]
    first = np.argmax(around == vertex, axis=1)
    rows = np.arange(len(around))
    following = dict(zip(around[rows, (first + 1) % 3].tolist(), around[rows, (first + 2) % 3].tolist()))
    fan = [next(iter(following))]
    while len(fan) < len(following):
        fan.append(following[fan[-1]])
    return np.array(fan, dtype=np.int64)


def cone_regions(surface: Surface, images: np.ndarray, adj: sparse.csr_matrix, pins: np.ndarray,
                 faces: np.ndarray) -> list:
    """The :class:`ConeRegion` of every pinned cone (module docstring); a vertex belongs
    to one region at most (the first cone's that reaches it)."""
    regions, claimed = [], np.zeros(len(images), dtype=bool)
    claimed[pins[:, 1]] = True
    for lattice_vertex, pinned in pins:
        chart = ConeChart.around(surface, lattice_vertex)
        _, on = chart.to_chart(images)
        inside = on & ~claimed & (np.linalg.norm(images - chart.vertex, axis=1) < REGION_REACH)
        region = np.zeros(len(images), dtype=bool)
        region[pinned] = True
        while True:
            grown = region | (((adj @ region.astype(np.float64)) > 0) & inside)
            if (grown == region).all():
                break
            region = grown
        region[pinned] = False
        if not region.any():
            continue
        claimed |= region
        ring = ((adj @ region.astype(np.float64)) > 0) & ~region
        ring[pinned] = False
        regions.append(ConeRegion(chart, int(pinned), np.nonzero(region)[0], np.nonzero(ring)[0],
                                  _fan(faces, int(pinned))))
    return regions


def spread(xy: np.ndarray, movable: np.ndarray) -> np.ndarray:
    """Chart points (n, 2) of a fan in its counter-clockwise order (that of the mesh and
    of the chart, both seen from outside), with its ``movable`` ones (n,) bool moved to
    their mean distance from the origin and to equal angles: all n turned to lie nearest
    their own angles where all move, else each run of movable points spread evenly
    between the fixed points at its ends."""
    n = len(xy)
    angle = np.arctan2(xy[:, 1], xy[:, 0])
    if not movable.any():
        return xy
    radius = np.linalg.norm(xy[movable], axis=1).mean()
    if movable.all():
        step = 2.0 * np.pi * np.arange(n) / n
        target = np.angle(np.exp(1j * (angle - step)).mean()) + step
    else:
        # from each fixed point counter-clockwise to the next (a whole turn for one alone)
        fixed = np.nonzero(~movable)[0]
        ends = np.append(fixed, fixed[0] + n)
        gap = np.mod(np.diff(angle[ends % n]), 2 * np.pi)
        gap[gap == 0.0] = 2 * np.pi * (len(fixed) == 1)
        target = angle.copy()
        for i, j, g in zip(ends[:-1], ends[1:], gap):
            run = np.arange(i + 1, j)
            target[run % n] = angle[i] + g * (run - i) / (j - i)
    out = xy.copy()
    out[movable] = radius * np.stack([np.cos(target), np.sin(target)], axis=1)[movable]
    return out


def embed_regions(images: np.ndarray, adj: sparse.csr_matrix, regions: list) -> None:
    """Place the inner vertices of every region (module docstring), in ``images`` (in
    place) by the Tutte embedding; where two consecutive vertices of the pinned
    vertex's fan lie farther apart in the chart than one square's angle (their triangle
    may span three squares, whose chord leaves the cone's surface: a fold, or a collapse
    onto a polycube edge), first the fan at equal chart angles (:func:`spread`; its
    vertices outside the region stay), fixed with the ring."""
    for region in regions:
        chart = region.chart
        xy = np.zeros((len(images), 2))
        xy[region.ring] = chart.to_chart(images[region.ring])[0]   # the pinned vertex: the origin
        fan_xy = chart.to_chart(images[region.fan])[0]
        angle = np.arctan2(fan_xy[:, 1], fan_xy[:, 0])
        inner = region.inner
        if np.mod(np.roll(angle, -1) - angle, 2 * np.pi).max() > 2 * np.pi / len(chart.squares):
            movable = np.isin(region.fan, region.inner)
            inner = np.setdiff1d(region.inner, region.fan)
            xy[region.fan] = spread(fan_xy, movable)
            images[region.fan[movable]] = chart.from_chart(xy[region.fan[movable]])
        if not len(inner):
            continue
        sub = adj[inner][:, inner]
        degree = np.asarray(adj[inner].sum(axis=1)).ravel()
        system = sparse.diags(degree) - sub
        rhs = adj[inner] @ xy                              # the fixed neighbours' sum
        solved = np.stack([splinalg.spsolve(system.tocsc(), rhs[:, k]) for k in range(2)], axis=1)
        images[inner] = chart.from_chart(solved)
