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
concave ones). It is taken onto the surface within the eighth of a cell ("octant")
that holds it: with V the nearest grid vertex, w = |q - V| per axis in [0, 1/2]³, and
A the axes across which the octant's cell has a surface square through V, q moves in
the subspace of A along the line from the cell's centre through q (central
projection) until it meets the nearest of those squares; the other coordinates stay.
With one axis in A that is the orthogonal projection; with two or three, at convex
edges and corners, lines through the cell centre. On every octant face inside a cell
the two sides agree (exactly), so the projection is continuous in the shell where
chords of the surface lie; an octant with A empty has no square to reach and is
reported invalid.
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
        shape = solid.shape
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
        cells, axis, sign = cells[order], axis[order], sign[order]
        n = len(cells)
        face_square = np.full((3,) + tuple(k + 1 for k in shape), -1, dtype=np.int64)
        face_square[face_entry(axis, cells, sign)] = np.arange(n)
        origin, u, v, normal = square_frames(cells, axis, sign)

        def solid_at(c):
            inside = np.all((c >= 0) & (c < np.array(shape)), axis=-1)
            cc = np.clip(c, 0, np.array(shape) - 1)
            return inside & solid[cc[..., 0], cc[..., 1], cc[..., 2]]

        neighbour = np.zeros((n, 4), dtype=np.int64)
        rotation = np.zeros((n, 4), dtype=np.int64)
        nb_edge = np.zeros((n, 4), dtype=np.int64)
        nvec = normal.astype(np.int64)
        for k in range(4):
            m = (-u, u, -v, v)[k].astype(np.int64)
            c_m, c_mn = cells + m, cells + m + nvec
            concave, flat = solid_at(c_mn), solid_at(c_m)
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
            neighbour[:, k] = np.where(mirrored, -1, q)
            rotation[:, k] = r
            # the neighbour's edge: where the shared edge's midpoint lies in its frame
            mid = origin + 0.5 * (u + v) + 0.5 * m
            rel = mid - origin[q]
            st = np.stack([(rel * u[q]).sum(1), (rel * v[q]).sum(1)], 1)
            nb_edge[:, k] = np.select([st[:, 0] < 0.25, st[:, 0] > 0.75, st[:, 1] < 0.25], [0, 1, 2], 3)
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
    def _jit_tables(self):
        """Dr.Jit copies of ``face_square`` and of the frames (flat), made once."""
        if getattr(self, "_tables", None) is None:
            self._tables = (mi.Int32(self.face_square.ravel().astype(np.int32)),
                            *(mi.Float(a.astype(np.float32).ravel())
                              for a in (self.origin, self.u, self.v)))
        return self._tables

    def faces_through(self, vertex, cell) -> list:
        """The squares (mi.Int32, -1 for none) through grid vertex ``vertex`` across axes
        0, 1, 2 at the octant of cell ``cell`` around it (each a list of 3 mi.Int32):
        the faces in the planes of the vertex, at the cell's other two indices."""
        table = self._jit_tables()[0]
        nx, ny, nz = self.face_square.shape[1:]
        dims = (nx - 1, ny - 1, nz - 1)
        cell = [dr.clip(cell[k], 0, dims[k] - 1) for k in range(3)]
        plane = [dr.clip(vertex[k], 0, dims[k]) for k in range(3)]
        size = nx * ny * nz
        out = []
        for k in range(3):
            idx = [plane[j] if j == k else cell[j] for j in range(3)]
            out.append(dr.gather(mi.Int32, table, k * size + (idx[0] * ny + idx[1]) * nz + idx[2]))
        return out

    def project(self, q: mi.Point3f):
        """Polycube coordinates (grid units) -> (square mi.UInt32, (s, t) mi.Point2f in
        [0, 1]², valid mi.Bool): the projection of the module docstring, whole-array."""
        flat_origin, flat_u, flat_v = self._jit_tables()[1:]
        V = [dr.round(q.x), dr.round(q.y), dr.round(q.z)]
        d = [q.x - V[0], q.y - V[1], q.z - V[2]]
        w = [dr.abs(dk) for dk in d]
        vertex = [mi.Int32(vk) for vk in V]
        # a point on an edge or at a vertex of the grid touches several octants; the
        # projection agrees on all that have a square, so take the first that does
        pos, sq, has = None, None, None
        for flips in range(8):
            p_try = [(d[k] >= 0.0) ^ (w[k] == 0.0) if (flips >> k) & 1 else d[k] >= 0.0
                     for k in range(3)]
            cell = [vertex[k] - dr.select(p_try[k], 0, 1) for k in range(3)]
            s_try = self.faces_through(vertex, cell)
            h_try = [s_k >= 0 for s_k in s_try]
            if pos is None:
                pos, sq, has = p_try, s_try, h_try
                continue
            take = ~(has[0] | has[1] | has[2]) & (h_try[0] | h_try[1] | h_try[2])
            pos = [dr.select(take, a, b) for a, b in zip(p_try, pos)]
            sq = [dr.select(take, a, b) for a, b in zip(s_try, sq)]
            has = [dr.select(take, a, b) for a, b in zip(h_try, has)]
        # |q - V| on the octant's side (not dr.abs: its derivative at 0 is 0)
        w = [dr.select(pos[k], d[k], -d[k]) for k in range(3)]
        big = mi.Float(dr.inf)
        wa = [dr.select(has[k], w[k], big) for k in range(3)]
        m = dr.minimum(wa[0], dr.minimum(wa[1], wa[2]))
        exit_x = has[0] & (wa[0] == m)
        exit_y = ~exit_x & has[1] & (wa[1] == m)
        exit_axis = dr.select(exit_x, 0, dr.select(exit_y, 1, 2))
        valid = has[0] | has[1] | has[2]
        scale = 0.5 / dr.maximum(0.5 - dr.select(valid, m, 0.0), 1e-6)
        x = []
        for k in range(3):
            moved = 0.5 + (w[k] - 0.5) * scale
            xk = dr.select(has[k], moved, w[k])
            xk = dr.select(exit_axis == k, 0.0, xk)
            x.append(_clamp(xk, 0.0, 0.5))
        g = mi.Point3f(*[V[k] + dr.select(pos[k], x[k], -x[k]) for k in range(3)])
        square = dr.select(exit_axis == 0, sq[0], dr.select(exit_axis == 1, sq[1], sq[2]))
        square = mi.UInt32(dr.maximum(dr.select(valid, square, 0), 0))
        o = dr.gather(mi.Vector3f, flat_origin, square)
        u = dr.gather(mi.Vector3f, flat_u, square)
        v = dr.gather(mi.Vector3f, flat_v, square)
        rel = g - o
        st = mi.Point2f(_clamp(dr.dot(rel, u), 0.0, 1.0), _clamp(dr.dot(rel, v), 0.0, 1.0))
        return square, st, valid
