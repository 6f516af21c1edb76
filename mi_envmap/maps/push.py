"""Pushing a fine source's power into a target: each *carrier* (a source texel, or a 2 x 2
block of texels whose radiance agrees) puts its power, exactly, into the at most four target
texels that its filter's footprint overlaps.

Where a source level has at least a texel per stratum of the bake, a pull over the strata
(:func:`mi_envmap.maps.resample.resample_map`'s passes) meets only some of its texels and
reads all of them twice; a push reads each carrier once, and is the area-filtered bake of the
source's reconstruction to the shape of the footprint:

* A carrier's footprint is its filter's over its texels: for ``bilinear`` the tent of half-width
  one texel along each of its two axes (``e1``, ``e2``: the vectors across it, in its map frame),
  for ``nearest`` the box of half a texel. Mapped into the target's cells by the target's local
  Jacobian (finite differences one cell over), its extent along each cell axis is the root sum
  of squares of the two axes' (the variance of a sum), at most half a cell.
* Along each cell axis the footprint leaves the carrier's cell on the nearer side only; its
  share there is the tent's (box's) mass beyond the edge, in closed form. The two axes' shares
  multiply into the four texels around the carrier's centre: the shares sum to 1 in the lane,
  so the carrier's power lands whole. A neighbour cell off the face (a cube face's edge, a pole)
  is found by its direction; one that has none (off a disc) gives its share to the centre's.
* A 2 x 2 block of texels is one carrier (its power the sum, its centre their solid-angle
  weighted mean direction, its axes twice theirs) where every texel's radiance lies within
  :data:`CARRIER_TOLERANCE` of the block's in every channel: a smooth region is pushed at half
  the resolution, a sun, a lamp or an edge texel by texel. Which blocks are whole depends on the
  source only, so the carriers are made once per source (:func:`carriers_of`).
"""

from __future__ import annotations

import weakref

import drjit as dr
import mitsuba as mi
import numpy as np

from ..kernels import is_direction, opaque_uint32
from ..param.base import Parameterization

__all__ = ["CARRIER_TOLERANCE", "MAX_HALF_WIDTH", "Carriers", "carriers_of", "push"]

#: A 2 x 2 block is one carrier where each texel's radiance is within this share of the block's.
CARRIER_TOLERANCE = 0.02
#: A footprint's half-width along a cell axis is at most this many cells (it then overlaps at
#: most two cells per axis).
MAX_HALF_WIDTH = 0.5

#: Rec. 709 luminance weights (mi.luminance's): a block's centre weights its texels by them.
_LUMINANCE = np.array([0.212671, 0.715160, 0.072169])

_CARRIERS = weakref.WeakKeyDictionary()


class Carriers:
    """A source's power carriers (module docstring), in its map frame: ``centre``, ``e1``,
    ``e2`` (mi.Vector3f) and ``power`` (mi.Color3f, radiance x sr) per carrier; ``count``."""

    def __init__(self, centre: np.ndarray, e1: np.ndarray, e2: np.ndarray, power: np.ndarray):
        def vector(a):
            return mi.Vector3f(*(mi.Float(a[:, c].astype(np.float32)) for c in range(3)))
        self.count = len(power)
        self.centre, self.e1, self.e2 = vector(centre), vector(e1), vector(e2)
        self.power = mi.Color3f(*(mi.Float(power[:, c].astype(np.float32)) for c in range(3)))
        dr.eval(self.centre, self.e1, self.e2, self.power)


def _texel_geometry(env) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per texel (storage order, float64): its centre's direction and the vectors across it
    (right edge's midpoint minus left's, bottom's minus top's), in its map frame."""
    p, (faces, h, w) = env.param, env.shape
    face, row, col = np.unravel_index(np.arange(faces * h * w), (faces, h, w))
    ub, vb = p.texel_bounds((h, w))
    f = mi.UInt32(face.astype(np.uint32))
    uc, vc = 0.5 * (ub[col] + ub[col + 1]), 0.5 * (vb[row] + vb[row + 1])

    def direction(u, v, onto_valid=False):
        uv = mi.Point2f(mi.Float(u.astype(np.float32)), mi.Float(v.astype(np.float32)))
        return np.array(p.map_to_direction(f, p.onto_valid(f, uv) if onto_valid else uv), dtype=np.float64).T

    centre = direction(uc, vc, onto_valid=True)
    e1 = direction(ub[col + 1], vc) - direction(ub[col], vc)
    e2 = direction(uc, vb[row + 1]) - direction(uc, vb[row])
    return centre, e1, e2


def _blocks(env, power: np.ndarray, omega: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per texel its 2 x 2 block (flat index over the blocks of every face), and per block
    whether it is one carrier (CARRIER_TOLERANCE; a block without solid angle is not)."""
    faces, h, w = env.shape
    face, row, col = np.unravel_index(np.arange(faces * h * w), (faces, h, w))
    bh, bw = -(-h // 2), -(-w // 2)
    block = (face * bh + row // 2) * bw + col // 2
    count = faces * bh * bw
    block_power = np.stack([np.bincount(block, power[:, c], count) for c in range(3)], -1)
    block_omega = np.bincount(block, omega, count)
    mean = block_power / np.maximum(block_omega, 1e-300)[:, None]
    radiance = power / np.maximum(omega, 1e-300)[:, None]
    off = np.abs(radiance - mean[block]) > CARRIER_TOLERANCE * np.abs(mean[block])
    off &= (omega > 0)[:, None]
    whole = (np.bincount(block, off.any(axis=1), count) == 0) & (block_omega > 0)
    return block, whole


def carriers_of(env) -> Carriers:
    """The power carriers of EnvMap ``env`` (module docstring), made on first use."""
    if env in _CARRIERS:
        return _CARRIERS[env]
    omega = env.solid_angles().ravel()
    power = env.texels.reshape(-1, 3).astype(np.float64) * omega[:, None]
    centre, e1, e2 = _texel_geometry(env)
    block, whole = _blocks(env, power, omega)
    alone = ~whole[block] & (power.max(axis=1) > 0.0)
    grouped = whole[block]
    count = whole.size

    def block_sum(a):
        return np.stack([np.bincount(block[grouped], a[grouped, c], count) for c in range(a.shape[1])],
                        -1).astype(np.float64)[whole]

    # a block's centre is its power's (luminance's) centroid, so that a gradient inside it
    # keeps its first moment; a dark block takes its solid angle's
    weight = power @ _LUMINANCE + 1e-30 * omega
    b_centre = block_sum(centre * weight[:, None])
    b_centre /= np.maximum(np.linalg.norm(b_centre, axis=1, keepdims=True), 1e-300)
    members = np.bincount(block[grouped], minlength=count)[whole][:, None]
    # a block is two texels across where it has four (an odd edge's block has fewer)
    b_e1, b_e2 = (block_sum(e) * (2.0 / members) for e in (e1, e2))
    carriers = Carriers(np.concatenate([b_centre, centre[alone]]), np.concatenate([b_e1, e1[alone]]),
                        np.concatenate([b_e2, e2[alone]]), np.concatenate([block_sum(power), power[alone]]))
    _CARRIERS[env] = carriers
    return carriers


def _beyond_edge(frac, half, tent: bool):
    """Along one cell axis: the share of a footprint of ``half`` cells (<= 0.5) centred at
    ``frac`` in [0, 1) of its cell that lies in the nearer neighbour cell, and that cell's side."""
    right = frac > 0.5
    over = dr.maximum(half - dr.select(right, 1.0 - frac, frac), 0.0)
    share = dr.square(over) / (2.0 * dr.square(half)) if tent else over / (2.0 * half)
    return dr.select(half > 0.0, share, 0.0), dr.select(right, 1.0, -1.0)


def _cell_extent(t_u, t_v, per_uv, e):
    """Target cells spanned along each axis by the map-frame vector ``e`` at a point with
    tangents ``t_u``, ``t_v`` (directions per unit of u, v): least squares on the tangent plane."""
    a11, a12, a22 = dr.dot(t_u, t_u), dr.dot(t_u, t_v), dr.dot(t_v, t_v)
    inv_det = dr.rcp(a11 * a22 - a12 * a12)
    bu, bv = dr.dot(t_u, e), dr.dot(t_v, e)
    return (a22 * bu - a12 * bv) * inv_det * per_uv.x, (a11 * bv - a12 * bu) * inv_det * per_uv.y


def push(grid, carriers: Carriers, p: Parameterization, resolution: int, to_target=None,
         filter: str = "bilinear") -> None:
    """Add every carrier's power into PowerGrid ``grid`` of ``p`` at face edge N (module
    docstring); ``to_target`` rotates the carriers' map frame into the target's (None: the same)."""
    rotate = (lambda v: v) if to_target is None else (lambda v: to_target @ v)
    jit_shape = opaque_uint32(*p.shape(resolution)[1:])  # one kernel for every size
    d = rotate(carriers.centre)
    face, uv = p.direction_to_map(d)
    cell = p.uv_to_texel(uv, jit_shape) + 0.5
    per_uv = 2.0 * (p.uv_to_texel(mi.Point2f(0.75), jit_shape) - p.uv_to_texel(mi.Point2f(0.25), jit_shape))
    frac = cell - dr.floor(cell)
    side = mi.Point2f(dr.select(frac.x > 0.5, 1.0, -1.0), dr.select(frac.y > 0.5, 1.0, -1.0)) / per_uv
    d_u = p.map_to_direction(face, mi.Point2f(uv.x + side.x, uv.y))  # one cell over, each axis
    d_v = p.map_to_direction(face, mi.Point2f(uv.x, uv.y + side.y))
    t_u, t_v = (d_u - d) / side.x, (d_v - d) / side.y
    x1, y1 = _cell_extent(t_u, t_v, per_uv, rotate(carriers.e1))
    x2, y2 = _cell_extent(t_u, t_v, per_uv, rotate(carriers.e2))
    scale = 1.0 if filter == "bilinear" else 0.5

    def half(a, b):
        h = dr.sqrt(dr.square(a) + dr.square(b)) * scale
        return dr.select(dr.isfinite(h), dr.minimum(h, MAX_HALF_WIDTH), 0.0)

    mx, _ = _beyond_edge(frac.x, half(x1, x2), filter == "bilinear")
    my, _ = _beyond_edge(frac.y, half(y1, y2), filter == "bilinear")

    def neighbour(q, d_q, share):
        # in the face: the texel there; off it: the texel of its direction; none: the centre's
        inside = (q.x >= 0.0) & (q.x <= 1.0) & (q.y >= 0.0) & (q.y <= 1.0)
        found = inside | is_direction(d_q)
        slot = dr.select(inside, grid.slot_of_map(face, q), grid.slot_of(dr.select(found, d_q, d)))
        grid.add_to_slot(slot, carriers.power * share, found & (share > 0.0))
        return dr.select(found, share, 0.0)

    q_uv = mi.Point2f(uv.x + side.x, uv.y + side.y)
    given = (neighbour(mi.Point2f(uv.x + side.x, uv.y), d_u, mx * (1.0 - my))
             + neighbour(mi.Point2f(uv.x, uv.y + side.y), d_v, (1.0 - mx) * my)
             + neighbour(q_uv, p.map_to_direction(face, q_uv), mx * my))
    grid.add_to_slot(grid.slot_of_map(face, uv), carriers.power * (1.0 - given))
