"""Pushing a fine source's power into a target: each *carrier* (a source texel, or a 2 x 2
block of texels whose radiance agrees) puts its power, exactly, into the target texels (four,
or nine for a wide one) that its filter's footprint overlaps.

Where a source level has at least a texel per stratum of the bake, a pull over the strata
(:func:`mi_envmap.maps.resample.resample_map`'s passes) meets only some of its texels and
reads all of them twice; a push reads each carrier once, and is the area-filtered bake of the
source's reconstruction to the shape of the footprint:

* A carrier's footprint is its filter's over its texels: for ``bilinear`` the tent of half-width
  one texel along each of its two axes (``e1``, ``e2``: the vectors across it, in its map frame),
  for ``nearest`` the box of half a texel; for a block the sum of its texels' (a trapezoid,
  flat out to half a texel, 0 from one and a half: a tent of the block's width left ripples
  in a smooth sky, a tent of its variance blurred a window's edges). Mapped into the
  target's cells by the target's local Jacobian (finite differences one cell over), its
  extent along each cell axis is the root sum of squares of the two axes' (the variance of a
  sum), at most one cell.
* Along each cell axis the footprint's share beyond each edge of the carrier's cell is its
  mass there, in closed form; the two axes' shares multiply into the texels
  around the carrier's centre, so the shares sum to 1 in the lane and the carrier's power lands
  whole. A footprint of at most half a cell leaves its cell on the nearer side only (the four
  texels around the centre, one kernel over every carrier); the few wider ones (2 x 2 blocks
  where the target's texels are small: near a cube face's edge) are pushed into the nine
  texels around them in a second kernel. A neighbour is looked up just across the carrier's
  cell edge, beside the carrier: off a face (a cube face's edge, a pole) by its direction, and
  one that has none (off a disc) gives its share to the centre's. (A point a whole cell over
  on a cube face's plane lands up to a cell away along the edge on the next face: pushed
  there, the rim of a sun across a face edge was 37 % off.)
* A 2 x 2 block of texels is one carrier (its power the sum, its centre their luminance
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

__all__ = ["CARRIER_TOLERANCE", "MAX_HALF_WIDTH", "NARROW_HALF_WIDTH", "MAX_CUT_SHARE", "EDGE_STEP", "Carriers",
           "carriers_of", "push"]

#: A 2 x 2 block is one carrier where each texel's radiance is within this share of the block's.
CARRIER_TOLERANCE = 0.02
#: A footprint's half-width along a cell axis is at most this many cells (it then overlaps at
#: most three cells per axis: its own and both neighbours).
MAX_HALF_WIDTH = 1.0
#: A footprint at most this many cells wide (half-width) along both cell axes leaves its cell
#: on the nearer side only (four texels, the first kernel); a wider one is pushed into nine.
NARROW_HALF_WIDTH = 0.5
#: The push gives way where carriers wider than MAX_HALF_WIDTH hold more than this share of
#: the power (:func:`push`). Where they held less (octahedral and equiarea at N = 64 from the
#: sun panorama: 32 and 56 carriers at the -Y pole's corners, 3.4e-4 of the power), the bakes
#: were those of the push before the limit (footprints cut to half a cell); a smooth cube map
#: into lat-long at N = 16, 3 % of the power next to the poles, was 57 % off there pushed.
MAX_CUT_SHARE = 1e-3
#: A neighbour cell is looked up this many cells across the carrier's cell edge.
EDGE_STEP = 1e-3

#: Rec. 709 luminance weights (mi.luminance's): a block's centre weights its texels by them.
_LUMINANCE = np.array([0.212671, 0.715160, 0.072169])

_CARRIERS = weakref.WeakKeyDictionary()


class Carriers:
    """A source's power carriers (module docstring), in its map frame: ``centre``, ``e1``,
    ``e2`` (mi.Vector3f: the vectors across the carrier), ``power`` (mi.Color3f, radiance x
    sr) and ``across`` (mi.Float: texels across, 1 or 2) per carrier; ``count``."""

    def __init__(self, centre: np.ndarray, e1: np.ndarray, e2: np.ndarray, power: np.ndarray,
                 across: np.ndarray):
        def vector(a):
            return mi.Vector3f(*(mi.Float(a[:, c].astype(np.float32)) for c in range(3)))
        self.count = len(power)
        self.centre, self.e1, self.e2 = vector(centre), vector(e1), vector(e2)
        self.power = mi.Color3f(*(mi.Float(power[:, c].astype(np.float32)) for c in range(3)))
        self.across = mi.Float(across.astype(np.float32))
        dr.eval(self.centre, self.e1, self.e2, self.power, self.across)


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
                        np.concatenate([b_e2, e2[alone]]), np.concatenate([block_sum(power), power[alone]]),
                        np.concatenate([np.full(len(b_centre), 2.0), np.ones(int(alone.sum()))]))
    _CARRIERS[env] = carriers
    return carriers


def _beyond_edges(frac, foot, top):
    """Along one cell axis: the shares of a trapezoid footprint (flat out to ``top`` cells
    from its centre, falling to 0 at ``foot`` <= 1 cells; a tent where ``top`` is 0, a box
    where it is ``foot``) centred at ``frac`` in [0, 1) of its cell that lie in the cell
    before it and in the cell after it."""
    slope = dr.maximum(foot - top, 1e-30)
    area = dr.maximum(foot + top, 1e-30)

    def beyond(distance):
        on_slope = dr.square(dr.maximum(foot - distance, 0.0)) / (2.0 * slope)
        share = dr.select(distance < top, top - distance + 0.5 * (foot - top), on_slope) / area
        return dr.select(foot > 0.0, share, 0.0)

    return beyond(frac), beyond(1.0 - frac)


def _cell_extent(t_u, t_v, per_uv, e):
    """Target cells spanned along each axis by the map-frame vector ``e`` at a point with
    tangents ``t_u``, ``t_v`` (directions per unit of u, v): least squares on the tangent plane."""
    a11, a12, a22 = dr.dot(t_u, t_u), dr.dot(t_u, t_v), dr.dot(t_v, t_v)
    inv_det = dr.rcp(a11 * a22 - a12 * a12)
    bu, bv = dr.dot(t_u, e), dr.dot(t_v, e)
    return (a22 * bu - a12 * bv) * inv_det * per_uv.x, (a11 * bv - a12 * bu) * inv_det * per_uv.y


def push(grid, carriers: Carriers, p: Parameterization, resolution: int, to_target=None,
         filter: str = "bilinear") -> bool:
    """Add every carrier's power into PowerGrid ``grid`` of ``p`` at face edge N (module
    docstring); ``to_target`` rotates the carriers' map frame into the target's (None: the same).

    Returns
    -------
    bool
        False where the carriers whose footprints are wider than MAX_HALF_WIDTH cells (source
        texels wider than a target texel: next to a lat-long target's poles, or at 1 source
        texel per target texel) hold more than MAX_CUT_SHARE of the power (luminance), which
        the push cannot share out as the source spreads it: ``grid`` then holds part of the
        power, to be discarded. Fewer are pushed with their footprints cut to MAX_HALF_WIDTH.
        A folded target's footprints are all cut to NARROW_HALF_WIDTH (the widest there are
        the finite differences across a fold, at the -Y pole's corners: 4-10 cells).
    """
    wide, too_wide = _push(grid, carriers, None, p, resolution, to_target, filter)
    dr.eval(wide, too_wide)
    chosen = dr.compress(wide)  # (the too wide are among them)
    if dr.width(chosen) == 0:  # (Dr.Jit aborts on some operations over empty arrays)
        return True
    brightness = mi.luminance(carriers.power)
    if dr.sum(dr.select(too_wide, brightness, 0.0))[0] > MAX_CUT_SHARE * dr.sum(brightness)[0]:
        return False
    _push(grid, carriers, chosen, p, resolution, to_target, filter)
    return True


def _push(grid, carriers: Carriers, chosen, p: Parameterization, resolution: int, to_target, filter: str):
    """:func:`push` of every carrier whose footprint is at most NARROW_HALF_WIDTH cells wide
    along both cell axes (``chosen`` None; returns the masks of the others, not pushed, and of
    those with power wider than MAX_HALF_WIDTH), or of the carriers ``chosen`` (indices) into
    the nine texels around each."""
    def of_chosen(value):
        return value if chosen is None else dr.gather(type(value), value, chosen)

    rotate = (lambda v: v) if to_target is None else (lambda v: to_target @ v)
    jit_shape = opaque_uint32(*p.shape(resolution)[1:])  # one kernel for every size
    power = of_chosen(carriers.power)
    d = rotate(of_chosen(carriers.centre))
    face, uv = p.direction_to_map(d)
    cell = p.uv_to_texel(uv, jit_shape) + 0.5
    per_uv = 2.0 * (p.uv_to_texel(mi.Point2f(0.75), jit_shape) - p.uv_to_texel(mi.Point2f(0.25), jit_shape))
    frac = cell - dr.floor(cell)
    side = mi.Point2f(dr.select(frac.x > 0.5, 1.0, -1.0), dr.select(frac.y > 0.5, 1.0, -1.0)) / per_uv
    d_u = p.map_to_direction(face, mi.Point2f(uv.x + side.x, uv.y))  # one cell over, each axis
    d_v = p.map_to_direction(face, mi.Point2f(uv.x, uv.y + side.y))
    t_u, t_v = (d_u - d) / side.x, (d_v - d) / side.y
    x1, y1 = _cell_extent(t_u, t_v, per_uv, rotate(of_chosen(carriers.e1)))
    x2, y2 = _cell_extent(t_u, t_v, per_uv, rotate(of_chosen(carriers.e2)))
    # n texels side by side (a block: 2; its vectors across span them): the sum of their
    # footprints, a trapezoid flat out to (n - 1) / 2 texels, 0 from (n + 1) / 2 (nearest: a
    # box of n / 2); along a cell axis, its extents over the carrier's two axes in root sum
    # of squares
    across = of_chosen(carriers.across)
    foot_of, top_of = ((across + 1.0) / (2.0 * across), (across - 1.0) / (2.0 * across)) if filter == "bilinear" \
        else (0.5, 0.5)

    def extent(a, b):
        h = dr.sqrt(dr.square(a) + dr.square(b))
        return dr.select(dr.isfinite(h), h, 0.0)

    h_x, h_y = extent(x1, x2), extent(y1, y2)
    # a folded target's footprints are cut at half a cell: its widest are artefacts of the
    # finite differences across a fold (at the -Y pole's corners), not wide texels
    limit = NARROW_HALF_WIDTH if p.folded else MAX_HALF_WIDTH
    too_wide = (dr.maximum(h_x, h_y) * foot_of > limit) & (dr.max(power) > 0.0) & (not p.folded)
    foot_x, foot_y = dr.minimum(h_x * foot_of, limit), dr.minimum(h_y * foot_of, limit)
    top_x, top_y = dr.minimum(h_x * top_of, foot_x), dr.minimum(h_y * top_of, foot_y)
    narrow = (foot_x <= NARROW_HALF_WIDTH) & (foot_y <= NARROW_HALF_WIDTH)
    active = narrow if chosen is None else mi.Bool(True)
    before_x, after_x = _beyond_edges(frac.x, foot_x, top_x)
    before_y, after_y = _beyond_edges(frac.y, foot_y, top_y)

    def along(frac, before, after):
        # (share, step in cells to just across that edge; None: the cell itself) per cell
        # that the footprint meets along one axis
        back, ahead = -(frac + EDGE_STEP), 1.0 - frac + EDGE_STEP
        if chosen is not None:  # wide: before, in and after the cell
            return ((before, back), (1.0 - before - after, None), (after, ahead))
        later = frac > 0.5  # narrow: the nearer side only
        nearer = dr.select(later, after, before)
        return ((1.0 - nearer, None), (nearer, dr.select(later, ahead, back)))

    def neighbour(q, share):
        # in the face: the texel there; off it: the texel of its direction; none: the centre's
        inside = (q.x >= 0.0) & (q.x <= 1.0) & (q.y >= 0.0) & (q.y <= 1.0)
        d_q = p.map_to_direction(face, q)
        found = inside | is_direction(d_q)
        slot = dr.select(inside, grid.slot_of_map(face, q), grid.slot_of(dr.select(found, d_q, d)))
        grid.add_to_slot(slot, power * share, active & found & (share > 0.0))
        return dr.select(found, share, 0.0)

    given = mi.Float(0.0)
    for share_y, step_y in along(frac.y, before_y, after_y):
        for share_x, step_x in along(frac.x, before_x, after_x):
            if step_x is None and step_y is None:
                continue
            q = mi.Point2f(uv.x if step_x is None else uv.x + step_x / per_uv.x,
                           uv.y if step_y is None else uv.y + step_y / per_uv.y)
            given += neighbour(q, share_x * share_y)
    grid.add_to_slot(grid.slot_of_map(face, uv), power * (1.0 - given), active)
    return ~narrow, too_wide
