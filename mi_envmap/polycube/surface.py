"""The polycube surface: unit squares, their frames, their neighbours across edges,
and the projection of 3-D polycube coordinates onto the surface.

A *square* is the face of a solid cell ``(i, j, k)`` across ``axis`` (0, 1, 2 = x, y, z)
on side ``sign`` (+1 / -1) whose neighbouring cell there is empty. Its local frame:
with ``b = (axis + 1) % 3`` and ``c = (axis + 2) % 3``, ``u = e_b, v = e_c`` for sign +1
and ``u = e_c, v = e_b`` for -1, so that ``u x v`` is the outward normal; the point of
local coordinates (s, t) in [0, 1]² is ``origin + s u + t v`` (grid coordinates), with
``origin`` the square's corner of least u and v coordinates.

Edges of a square: 0 is s = 0, 1 is s = 1, 2 is t = 0, 3 is t = 1. Across edge k lies
exactly one neighbour square (the surface is a 2-manifold, see ``voxelize``):
coplanar (the next cell's square), around a convex edge (the same cell's square across
the edge's direction) or around a concave edge (the diagonal cell's square).
``rotation[q, k]`` is r in 0..3: unfold the neighbour into this square's plane about
the shared edge and its u axis points along this square's frame turned by r quarter
turns counter-clockwise (u -> v -> -u ...). A point of the unfolded neighbour at
this square's coordinates (x, y) has the neighbour's coordinates
``(1/2, 1/2) + turn(-r) ((x, y) - centre_k)``, centre_k the centre of the unit square
beyond edge k: (-1/2, 1/2), (3/2, 1/2), (1/2, -1/2), (1/2, 3/2).

Projection (:meth:`Surface.project`), after Tarini et al. (PolyCube-Maps, 2004): the
interpolated 3-D coordinate of a point inside a mesh triangle lies off the surface
where the triangle spans a polycube edge (inside the solid at convex edges, outside at
concave ones). It is taken onto the surface by a projection that depends on the
configuration of the 2 x 2 x 2 block of cells around the nearest grid vertex V: q lies
in the eighth of one of these cells at V (its *octant*; :meth:`Surface.octant_table`),
w = |q - V| per axis in [0, 1/2]³. The surface touches the octant in its *squares*
(those of its three faces through V that are squares, axes A) and in its *bare edges*
(the grid edges from V along axis k that lie on the surface although neither of the
octant's faces beside them is a square: the concave edge of a notch seen from the solid
cell diagonal to it, or a convex edge seen from the empty cell diagonal to it, axes X).
Up to symmetry the 2 x 2 x 2 configurations give an octant one of four cases:

* squares only (X empty): in the subspace of A, central projection from the cell's
  centre (1/2 there) onto the nearest square; the other coordinates stay (one square:
  the orthogonal projection; two or three: convex or concave edges and corners);
* one square, across k, and the bare edge along k at right angles to it (the cells
  beside a notch, whose vertex has 5 squares): with rho the larger of the two other w
  (the distance from the edge), central projection from (1/2, 1/2) in the half-plane
  of (rho, w_k): onto the square, the two other coordinates scaled about the edge, or
  onto the edge;
* bare edges only: the coordinates along no bare edge go to 0, then the point goes
  onto the bare edge of the largest w, that w moved by the central projection from 1/2
  over its distance from the edge (the larger other w along a bare edge);
* neither (the octant touches the surface at V alone: outside a convex corner, inside
  a concave one): invalid.

On each octant face through V that is not a square every case reduces to one rule that
depends on that face alone (central projection onto its two edges where both lie on
the surface, orthogonal onto one, nothing with none), and on each face between blocks
(a mid-plane of a cell) to the rule of that cross-section: the two sides of every
octant face agree, so the projection is continuous wherever a point lies within half a
cell (L∞) of the surface, where chords of a mapped mesh lie; deeper in a cell it may
jump, and an invalid octant is reported. Points that :meth:`Surface.project` takes to a
square come, in each of the two octants beside it, from one segment
(:func:`preimage_end`): what the inverse map for baking follows.
"""

from __future__ import annotations

from dataclasses import dataclass

import drjit as dr
import mitsuba as mi
import numpy as np

from .voxelize import Voxels

__all__ = ["Surface", "square_frames", "face_entry", "EDGE_CENTRES", "CORNERS"]

#: Centres of the unit squares beyond edges 0..3, in a square's (s, t).
EDGE_CENTRES = np.array([[-0.5, 0.5], [1.5, 0.5], [0.5, -0.5], [0.5, 1.5]])
#: Corners of a square in (s, t), in the order of :attr:`Surface.corner_vertex`.
CORNERS = np.array([[0, 0], [1, 0], [0, 1], [1, 1]])
#: The two edges through each corner (s edge, t edge).
_CORNER_EDGES = np.array([[0, 2], [1, 2], [0, 3], [1, 3]])


def square_frames(cells: np.ndarray, axis: np.ndarray, sign: np.ndarray):
    """(origin, u, v, normal) of squares, each (n, 3) float64, grid coordinates."""
    eye = np.eye(3)
    b, c = (axis + 1) % 3, (axis + 2) % 3
    plus = sign > 0
    u = np.where(plus[:, None], eye[b], eye[c])
    v = np.where(plus[:, None], eye[c], eye[b])
    origin = cells.astype(np.float64)
    origin[np.arange(len(cells)), axis] += plus
    return origin, u, v, sign[:, None] * eye[axis]


def _clamp(x, lo: float, hi: float):
    """x clamped to [lo, hi] with x's own derivative at the bounds (dr.clip's is 0
    there, which would flatten the map along every square edge)."""
    return dr.select(x < lo, lo, dr.select(x > hi, hi, x))


def face_entry(axis: np.ndarray, cells: np.ndarray, sign: np.ndarray):
    """Index tuple into :attr:`Surface.face_square` of the faces of ``cells`` (k, 3)
    across ``axis`` on side ``sign``: the face's plane replaces the cell index."""
    idx = cells.copy()
    idx[np.arange(len(cells)), axis] += sign > 0
    return axis, idx[:, 0], idx[:, 1], idx[:, 2]


def _turn(r: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Turn 2-D vectors (n, 2) by r (n,) quarter turns counter-clockwise."""
    out = np.array(xy, dtype=np.float64)
    r = np.asarray(r) % 4
    x, y = xy[..., 0], xy[..., 1]
    cos = np.choose(r, [1, 0, -1, 0])
    sin = np.choose(r, [0, 1, 0, -1])
    out[..., 0] = cos * x - sin * y
    out[..., 1] = sin * x + cos * y
    return out


def _boundary_squares(solid: np.ndarray):
    """The faces between a solid cell and an empty one: their cells ``(n, 3)``, axes and signs
    (the side of the cell, -1 or 1), sorted by cell, then axis, then sign."""
    cells, axes, signs = [], [], []
    for a in range(3):
        for s in (-1, 1):
            nb = np.roll(solid, -s, axis=a)  # the neighbour cell across (a, s)
            face = solid & ~nb
            idx = np.argwhere(face)
            cells.append(idx)
            axes.append(np.full(len(idx), a))
            signs.append(np.full(len(idx), s))
    cells = np.concatenate(cells)
    axis = np.concatenate(axes)
    sign = np.concatenate(signs)
    order = np.lexsort((sign, axis, cells[:, 2], cells[:, 1], cells[:, 0]))
    return cells[order], axis[order], sign[order]


def _solid_at(solid: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Whether the cells ``c`` (``(..., 3)``, any integers) are inside the grid and solid."""
    shape = np.array(solid.shape)
    inside = np.all((c >= 0) & (c < shape), axis=-1)
    cc = np.clip(c, 0, shape - 1)
    return inside & solid[cc[..., 0], cc[..., 1], cc[..., 2]]


def _across_edge(k: int, solid, face_square, cells, axis, sign, origin, u, v, normal):
    """Every square's neighbour across its edge ``k`` (-u, +u, -v, +v): the neighbour's index
    (-1 where it is missing or unfolds mirrored), the quarter turns of its frame, and which of
    its edges is the shared one."""
    n = len(cells)
    nvec = normal.astype(np.int64)
    m = (-u, u, -v, v)[k].astype(np.int64)
    c_m, c_mn = cells + m, cells + m + nvec
    concave, flat = _solid_at(solid, c_mn), _solid_at(solid, c_m)
    m_axis = np.argmax(np.abs(m), axis=1)
    m_sign = m[np.arange(n), m_axis]
    # neighbour cell, axis, sign; direction into the neighbour from the edge
    nc = np.where(concave[:, None], c_mn, np.where(flat[:, None], c_m, cells))
    na = np.where(concave, m_axis, np.where(flat, axis, m_axis))
    ns = np.where(concave, -m_sign, np.where(flat, sign, m_sign))
    d_in = np.where(concave[:, None], nvec, np.where(flat[:, None], m, -nvec))
    q = face_square[face_entry(na, nc, ns)]
    # unfold the neighbour's u about the edge: R w = (w.e) e + (w.d_in) m
    e = np.cross(normal, m)
    uq = u[q]
    ru = (uq * e).sum(1)[:, None] * e + (uq * d_in).sum(1)[:, None] * m
    x, y = (ru * u).sum(1), (ru * v).sum(1)
    r = np.select([x > 0.5, y > 0.5, x < -0.5], [0, 1, 2], 3)
    vq = v[q]
    rv = (vq * e).sum(1)[:, None] * e + (vq * d_in).sum(1)[:, None] * m
    # on cells that are not a 2-manifold (not repaired) a neighbour may be missing
    # or unfold mirrored: it is -1 then
    mirrored = ~np.all(np.isclose(np.stack([(rv * u).sum(1), (rv * v).sum(1)], 1),
                                  _turn(np.ones_like(r), np.stack([x, y], 1))), axis=1)
    # the neighbour's edge: where the shared edge's midpoint lies in its frame
    mid = origin + 0.5 * (u + v) + 0.5 * m
    rel = mid - origin[q]
    st = np.stack([(rel * u[q]).sum(1), (rel * v[q]).sum(1)], 1)
    edge = np.select([st[:, 0] < 0.25, st[:, 0] > 0.75, st[:, 1] < 0.25], [0, 1, 2], 3)
    return np.where(mirrored, -1, q), r, edge


@dataclass
class Surface:
    """The squares of a polycube (see the module docstring).

    Attributes
    ----------
    cells, axis, sign : (n, 3), (n,), (n,) int64
        Each square's solid cell, axis and side.
    origin, u, v, normal : (n, 3) float64
        Frames, grid coordinates.
    neighbour, rotation, neighbour_edge : (n, 4) int64
        Across each edge: the neighbour square, the rotation r and the neighbour's edge
        (meaningful on a 2-manifold only, see :meth:`is_manifold`: on cells that are not
        repaired a neighbour may be missing, -1).
    corner_vertex : (n, 4) int64
        Index into :attr:`lattice` of each corner (order of ``CORNERS``).
    lattice : (m, 3) int64
        Grid vertices on the surface.
    face_square : (3, nx + 1, ny + 1, nz + 1) int64
        Square on each grid face, -1 where there is none: entry (k, i, j, l) is the
        face across axis k in the plane of coordinate k = its index there, at the
        cell given by the other two indices (see :func:`face_entry`).
    """

    voxels: Voxels
    cells: np.ndarray
    axis: np.ndarray
    sign: np.ndarray
    origin: np.ndarray
    u: np.ndarray
    v: np.ndarray
    normal: np.ndarray
    neighbour: np.ndarray
    rotation: np.ndarray
    neighbour_edge: np.ndarray
    corner_vertex: np.ndarray
    lattice: np.ndarray
    face_square: np.ndarray

    # ---------------------------------------------------------------- building
    @classmethod
    def from_voxels(cls, voxels: Voxels) -> "Surface":
        """The boundary squares of ``voxels.solid`` and their adjacency."""
        solid = voxels.solid
        cells, axis, sign = _boundary_squares(solid)
        n = len(cells)
        face_square = np.full((3,) + tuple(k + 1 for k in solid.shape), -1, dtype=np.int64)
        face_square[face_entry(axis, cells, sign)] = np.arange(n)
        origin, u, v, normal = square_frames(cells, axis, sign)
        neighbour = np.zeros((n, 4), dtype=np.int64)
        rotation = np.zeros((n, 4), dtype=np.int64)
        nb_edge = np.zeros((n, 4), dtype=np.int64)
        for k in range(4):
            neighbour[:, k], rotation[:, k], nb_edge[:, k] = _across_edge(
                k, solid, face_square, cells, axis, sign, origin, u, v, normal)
        corners = origin[:, None, :] + CORNERS[None, :, 0, None] * u[:, None, :] + \
            CORNERS[None, :, 1, None] * v[:, None, :]
        lattice, corner_vertex = np.unique(np.rint(corners).astype(np.int64).reshape(-1, 3),
                                           axis=0, return_inverse=True)
        return cls(voxels, cells, axis, sign, origin, u, v, normal, neighbour, rotation, nb_edge,
                   corner_vertex.reshape(n, 4), lattice, face_square)

    # -------------------------------------------------------------- topology
    @property
    def count(self) -> int:
        """Number of squares."""
        return len(self.cells)

    def edge_keys(self) -> np.ndarray:
        """(n, 4, 2) lattice vertex pairs (sorted) of every square edge."""
        cv = self.corner_vertex
        ends = np.stack([cv[:, [0, 2]], cv[:, [1, 3]], cv[:, [0, 1]], cv[:, [2, 3]]], axis=1)
        return np.sort(ends, axis=2)

    def euler_characteristic(self) -> int:
        """V - E + F of the square surface (2 for a sphere, 0 for a torus, -2 genus 2)."""
        edges = np.unique(self.edge_keys().reshape(-1, 2), axis=0)
        return int(len(self.lattice) - len(edges) + self.count)

    def edge_valence(self) -> np.ndarray:
        """Squares per distinct edge (2 everywhere on a 2-manifold)."""
        _, counts = np.unique(self.edge_keys().reshape(-1, 2), axis=0, return_counts=True)
        return counts

    def vertex_fans(self) -> tuple[np.ndarray, np.ndarray]:
        """(squares around each lattice vertex, length of the cycle of squares found by
        walking across edges around it from one of them): equal everywhere on a
        2-manifold, where the squares around every vertex form a single fan."""
        n = self.count
        valence = np.bincount(self.corner_vertex.ravel(), minlength=len(self.lattice))
        start = np.zeros(len(self.lattice), dtype=np.int64)
        flat = np.arange(4 * n)
        start[self.corner_vertex.ravel()[::-1]] = flat[::-1] // 4  # the first square of each
        vert = np.arange(len(self.lattice))
        corner = np.argmax(self.corner_vertex[start] == vert[:, None], axis=1)
        q, edge = start.copy(), _CORNER_EDGES[corner, 0]
        length = np.zeros(len(vert), dtype=np.int64)
        done = np.zeros(len(vert), dtype=bool)
        for _ in range(12):
            q_next = self.neighbour[q, edge]
            k_in = self.neighbour_edge[q, edge]
            c_next = np.argmax(self.corner_vertex[q_next] == vert[:, None], axis=1)
            e_next = np.where(_CORNER_EDGES[c_next, 0] == k_in, _CORNER_EDGES[c_next, 1],
                              _CORNER_EDGES[c_next, 0])
            length += ~done
            done |= q_next == start
            q, edge = np.where(done, q, q_next), np.where(done, edge, e_next)
        return valence, np.where(done, length, -1)

    def is_manifold(self) -> bool:
        """Every edge in exactly two squares and every vertex a single fan."""
        if np.any(self.neighbour < 0) or np.any(self.edge_valence() != 2):
            return False
        valence, cycle = self.vertex_fans()
        return bool(np.all(valence == cycle))

    def triangles(self) -> tuple[np.ndarray, np.ndarray]:
        """The squares as a triangle mesh: vertices (:attr:`lattice`, grid coordinates,
        float64) and faces (2n, 3), square q's two triangles at rows 2q and 2q + 1,
        counter-clockwise seen from outside."""
        cv = self.corner_vertex
        faces = np.stack([cv[:, [0, 1, 3]], cv[:, [0, 3, 2]]], axis=1).reshape(-1, 3)
        return self.lattice.astype(np.float64), faces

    # -------------------------------------------------------- coordinates
    def point(self, square: np.ndarray, st: np.ndarray) -> np.ndarray:
        """Grid coordinates (k, 3) of local coordinates ``st`` (k, 2) on ``square`` (k,)."""
        return self.origin[square] + st[:, :1] * self.u[square] + st[:, 1:] * self.v[square]

    def local(self, square: np.ndarray, g: np.ndarray) -> np.ndarray:
        """Local (s, t) (k, 2) of grid points ``g`` (k, 3) in the planes of ``square``."""
        rel = g - self.origin[square]
        return np.stack([(rel * self.u[square]).sum(1), (rel * self.v[square]).sum(1)], 1)

    def across(self, square: np.ndarray, xy: np.ndarray):
        """The square and its (s, t) of points given in ``square``'s unfolded plane just
        beyond one edge ((x, y) outside [0, 1]² in one coordinate only)."""
        x, y = xy[:, 0], xy[:, 1]
        k = np.select([x < 0, x > 1, y < 0], [0, 1, 2], 3)
        q = self.neighbour[square, k]
        r = self.rotation[square, k]
        st = 0.5 + _turn(-r, xy - EDGE_CENTRES[k])
        return q, st

    # -------------------------------------------------------- projection
    def octant_table(self):
        """The surface as each octant of the cells around every lattice vertex sees it
        (module docstring), made once: (vertex_id, faces, edges, touches).

        ``vertex_id`` (nx + 1, ny + 1, nz + 1) int64: the :attr:`lattice` index of each
        grid vertex, -1 off the surface. Octant o of a vertex lies on the + side of it
        along axis k where bit k of o is set (its cell's index there is the vertex's),
        else on the - side. ``faces`` (m, 8, 3): the square through the vertex across
        axis k that bounds the octant, -1 for none; ``edges`` (m, 8, 3): a square
        holding the grid edge from the vertex along axis k on the octant's side, -1
        where that edge is not on the surface; ``touches`` (m,): bit o set where octant
        o has a square or an edge (the others touch the surface at the vertex alone).
        """
        if getattr(self, "_octants", None) is None:
            vertex_id = np.full(self.face_square.shape[1:], -1, dtype=np.int64)
            vertex_id[tuple(self.lattice.T)] = np.arange(len(self.lattice))
            octant = np.arange(8)
            side = (octant[:, None] >> np.arange(3)) & 1                  # (8, 3)
            cells = self.lattice[:, None, :] + side[None] - 1             # (m, 8, 3)
            hi = np.array(self.voxels.solid.shape) - 1
            cells = np.clip(cells, 0, hi)
            faces = np.empty(cells.shape, dtype=np.int64)
            for k in range(3):
                idx = [cells[..., j] for j in range(3)]
                idx[k] = np.broadcast_to(self.lattice[:, None, k], idx[k].shape)
                faces[..., k] = self.face_square[k][tuple(idx)]
            edges = np.empty_like(faces)
            for k in range(3):
                i, j = (k + 1) % 3, (k + 2) % 3
                # the four quarter faces around the edge: the octant's own two, and those
                # of its neighbours across i and across j that meet on the edge
                around = np.stack([faces[:, :, i], faces[:, :, j], faces[:, octant ^ (1 << i), j],
                                   faces[:, octant ^ (1 << j), i]], axis=-1)
                first = np.argmax(around >= 0, axis=-1)
                edges[..., k] = np.take_along_axis(around, first[..., None], axis=-1)[..., 0]
            touches = ((edges >= 0).any(axis=2) << octant[None]).sum(axis=1)
            self._octants = (vertex_id, faces, edges, touches)
        return self._octants

    def octants(self, vertex: np.ndarray, cell: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(faces, edges) (k, 3) of :meth:`octant_table` for the octants of cells ``cell``
        (k, 3) at grid vertices ``vertex`` (k, 3), both on the surface."""
        vertex_id, faces, edges, _ = self.octant_table()
        v = vertex_id[tuple(vertex.T)]
        o = ((cell == vertex).astype(np.int64) << np.arange(3)).sum(axis=1)
        return faces[v, o], edges[v, o]

    def _jit_tables(self):
        """Dr.Jit copies of :meth:`octant_table` (the faces and edges of each octant
        interleaved, 6 per octant) and of the frames (flat), made once."""
        if getattr(self, "_tables", None) is None:
            vertex_id, faces, edges, touches = self.octant_table()
            record = np.concatenate([faces, edges], axis=2)
            self._tables = (mi.Int32(vertex_id.ravel().astype(np.int32)),
                            mi.UInt32(touches.astype(np.uint32)),
                            mi.Int32(record.ravel().astype(np.int32)),
                            *(mi.Float(a.astype(np.float32).ravel())
                              for a in (self.origin, self.u, self.v)))
        return self._tables

    def project(self, q: mi.Point3f):
        """Polycube coordinates (grid units) -> (square mi.UInt32, (s, t) mi.Point2f in
        [0, 1]², valid mi.Bool): the projection of the module docstring, whole-array. A q
        off the grid or with a NaN component is not valid (square 0)."""
        vertex_table, touch_table, record, flat_origin, flat_u, flat_v = self._jit_tables()
        dims = self.face_square.shape[1:]
        V = [dr.round(q.x), dr.round(q.y), dr.round(q.z)]
        d = [q.x - V[0], q.y - V[1], q.z - V[2]]
        # in float, before the cast: False for NaN (a cast of NaN or of a huge value is undefined)
        inside = (V[0] >= 0.0) & (V[1] >= 0.0) & (V[2] >= 0.0) & \
            (V[0] < dims[0]) & (V[1] < dims[1]) & (V[2] < dims[2])
        vi = [mi.Int32(dr.select(inside, vk, 0.0)) for vk in V]
        flat = (vi[0] * dims[1] + vi[1]) * dims[2] + vi[2]
        vid = dr.select(inside, dr.gather(mi.Int32, vertex_table, flat), -1)
        touches = dr.select(vid >= 0, dr.gather(mi.UInt32, touch_table, mi.UInt32(dr.maximum(vid, 0))),
                            mi.UInt32(0))
        # the octant of q; a point on a plane through V (some d = 0) lies in several:
        # the first of them that touches the surface (the projection agrees on all)
        octant, valid = mi.UInt32(0), mi.Bool(False)
        for flips in range(8):
            o = mi.UInt32(0)
            for k in range(3):
                plus = d[k] >= 0.0
                if (flips >> k) & 1:
                    plus = plus ^ (d[k] == 0.0)
                o = o | dr.select(plus, mi.UInt32(1 << k), mi.UInt32(0))
            ok = ((touches >> o) & 1) != 0
            octant = dr.select(~valid & ok, o, octant) if flips else o
            valid = valid | ok
        plus = [((octant >> k) & 1) != 0 for k in range(3)]
        base = (mi.UInt32(dr.maximum(vid, 0)) * 8 + octant) * 6
        faces = [dr.gather(mi.Int32, record, base + k) for k in range(3)]
        edges = [dr.gather(mi.Int32, record, base + 3 + k) for k in range(3)]
        # |q - V| on the octant's side (not dr.abs: its derivative at 0 is 0)
        w = [dr.select(plus[k], d[k], -d[k]) for k in range(3)]
        x, square = _octant_projection(w, faces, edges)
        g = mi.Point3f(*[V[k] + dr.select(plus[k], x[k], -x[k]) for k in range(3)])
        square = mi.UInt32(dr.maximum(dr.select(valid, square, 0), 0))
        o = dr.gather(mi.Vector3f, flat_origin, square)
        u = dr.gather(mi.Vector3f, flat_u, square)
        v = dr.gather(mi.Vector3f, flat_v, square)
        rel = g - o
        st = mi.Point2f(_clamp(dr.dot(rel, u), 0.0, 1.0), _clamp(dr.dot(rel, v), 0.0, 1.0))
        return square, st, valid


def _first(flags: list) -> list:
    """One-hot masks of the first true flag of three (all false where none is)."""
    return [flags[0], ~flags[0] & flags[1], ~flags[0] & ~flags[1] & flags[2]]


def _pick(masks: list, values: list):
    """The value of the set mask of three one-hot masks (``values[2]`` where none is)."""
    return dr.select(masks[0], values[0], dr.select(masks[1], values[1], values[2]))


def _away_from_centre(w, reach):
    """Coordinate w in [0, 1/2] moved along the line from the octant's far corner (1/2
    in it) through the point until the coordinate that is ``reach`` reaches 0: the
    central projection's factor, 1/2 - (1/2 - w) / (1 - 2 reach)."""
    return 0.5 + (w - 0.5) * (0.5 / dr.maximum(0.5 - reach, 1e-6))


def _octant_projection(w: list, faces: list, edges: list):
    """The projection within one octant (module docstring), per lane.

    Parameters
    ----------
    w : list of 3 mi.Float
        |q - V| per axis, in [0, 1/2].
    faces, edges : lists of 3 mi.Int32
        The octant's square across each axis and a square holding its edge along each
        axis, -1 for none (:meth:`Surface.octant_table`).

    Returns
    -------
    (x, square): the projected point's |g - V| per axis (list of 3 mi.Float) and a
    square it lies on (mi.Int32).
    """
    square = [f >= 0 for f in faces]
    edge = [e >= 0 for e in edges]
    # edges along k that none of the octant's own squares holds
    bare = [edge[k] & ~square[(k + 1) % 3] & ~square[(k + 2) % 3] for k in range(3)]
    squares = mi.UInt32(0)
    for k in range(3):
        squares += dr.select(square[k], mi.UInt32(1), mi.UInt32(0))
    with_edge = bare[0] | bare[1] | bare[2]
    # squares only: central projection in the subspace of the squares' axes
    reach = dr.minimum(dr.select(square[0], w[0], dr.inf),
                       dr.minimum(dr.select(square[1], w[1], dr.inf), dr.select(square[2], w[2], dr.inf)))
    exit_axis = _first([square[k] & (w[k] == reach) for k in range(3)])
    central = [dr.select(exit_axis[k], 0.0, dr.select(square[k], _away_from_centre(w[k], reach), w[k]))
               for k in range(3)]
    central_square = _pick(exit_axis, faces)
    # bare edges only: across them to 0, then onto the one of the largest w
    far = dr.maximum(dr.select(bare[0], w[0], -1.0),
                     dr.maximum(dr.select(bare[1], w[1], -1.0), dr.select(bare[2], w[2], -1.0)))
    keep = _first([bare[k] & (w[k] == far) for k in range(3)])
    rest = dr.maximum(dr.select(bare[0] & ~keep[0], w[0], 0.0),
                      dr.maximum(dr.select(bare[1] & ~keep[1], w[1], 0.0),
                                 dr.select(bare[2] & ~keep[2], w[2], 0.0)))
    along = [dr.select(keep[k], _away_from_centre(w[k], rest), 0.0) for k in range(3)]
    along_square = _pick(keep, edges)
    # one square and the bare edge at right angles to it: central projection in the
    # half-plane of (rho, w_k), rho the distance from the edge (the larger other w)
    w_k = _pick(square, w)
    rho = dr.maximum(dr.select(square[0], 0.0, w[0]),
                     dr.maximum(dr.select(square[1], 0.0, w[1]), dr.select(square[2], 0.0, w[2])))
    onto_square = w_k <= rho
    scale = _away_from_centre(rho, w_k) / dr.maximum(rho, 1e-12)
    up = _away_from_centre(w_k, rho)
    notch = [dr.select(square[k], dr.select(onto_square, 0.0, up), dr.select(onto_square, w[k] * scale, 0.0))
              for k in range(3)]
    notch_square = dr.select(onto_square, _pick(square, faces), _pick(square, edges))
    is_notch = with_edge & (squares == 1)
    is_along = with_edge & (squares == 0)
    x = [_clamp(dr.select(is_notch, notch[k], dr.select(is_along, along[k], central[k])), 0.0, 0.5)
         for k in range(3)]
    return x, dr.select(is_notch, notch_square, dr.select(is_along, along_square, central_square))


def preimage_end(w: np.ndarray, faces: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """The far end (k, 3), as |q - V| per axis, of the segment of the points of an
    octant that :meth:`Surface.project` takes to a point of one of its squares (``w``
    (k, 3): the point's |g - V|, 0 across that square; ``faces``, ``edges`` (k, 3): the
    octant's, :meth:`Surface.octant_table`). The segment runs from the point to that
    end: the inverse of the projection's cases with a square (module docstring)."""
    square = faces >= 0
    bare = (edges >= 0) & ~np.roll(square, -1, axis=1) & ~np.roll(square, -2, axis=1)
    # squares only: towards 1/2 along the squares' axes (the cell centre's coordinates)
    central = np.where(square, 0.5, w)
    # a square and the bare edge at right angles to it: the other coordinates scaled
    # about the edge until the larger reaches 1/2
    rho = np.where(square, 0.0, w).max(axis=1, keepdims=True)
    notch = np.where(square, 0.5, w * 0.5 / np.maximum(rho, 1e-12))
    is_notch = bare.any(axis=1, keepdims=True) & (square.sum(axis=1, keepdims=True) == 1)
    return np.where(is_notch, notch, central)
