"""Resampling that keeps power by construction: every source texel's power lands, exactly,
in the target texels whose strata its footprint meets.

A map file's power is ``sum over texels of radiance x exact texel solid angle``
(:meth:`~mi_envmap.maps.envmap.EnvMap.power`). :func:`resample_map` is a *conservative gather*:

1. Every target texel is cut into ``samples x samples`` strata; stratum ``j`` has the solid
   angle ``ω_j`` (the target's analytic Jacobian at its centre times its uv area, 0 off the
   valid region) and looks the source up at its centre's direction: the taps ``n`` of the
   source's filter (bilinear: the 4 texels around it with weights ``β_n(j)``; nearest: one).
2. Pass one: every source texel adds up the solid angle it meets, ``W_n = sum_j β_n(j) ω_j``.
3. Pass two: stratum ``j`` brings ``sum_n β_n(j) ω_j P_n / W_n`` to its target texel, where
   ``P_n = L_n Ω_n`` is texel ``n``'s power (``Ω_n`` its exact solid angle). Summed over the
   strata, texel ``n`` gives away ``P_n`` exactly, shared in proportion to how much of each
   stratum its footprint (its filter's support) holds.
   Both passes read the source's padded storage (:meth:`~mi_envmap.maps.envmap.EnvMap.taps`) as
   it stands: pass one adds into its entries, which then add into the texels they stand for
   (:func:`padded_owners`); pass two reads ``P_n / W_n`` from every entry, four floats to an
   entry so that a tap is one packet gather.
   ``W_n`` adds up in one entry per texel (its *tally*), which the other entries standing
   for it (borders) join.
4. A texel that no stratum meets (``W_n = 0``: far smaller than a stratum) puts its power at
   its centre's direction (:class:`PowerGrid`), onto the rim for a disc's rim texel.

A source level with :data:`LEVEL_TEXELS_PER_STRATUM` texels per stratum or more (a fine
source into a small target) skips the passes: every texel puts its power at its centre (4.),
as about three in four of its texels would anyway (its strata's taps meet at most four texels
each); the bake error against a converged bake stayed the same to two digits
(``bench/bake.py --part error``), and the time is one kernel over the source's texels.
One with more than :data:`PUSH_TEXELS_PER_STRATUM` texels per stratum, into a target without a
disc (:data:`PUSH_TEXELS_PER_STRATUM_FOLDED` into a folded one), is pushed where it has at most
:data:`PUSH_CARRIERS_PER_STRATUM` carriers per stratum (:mod:`mi_envmap.maps.push`: each texel,
or 2 x 2 block of texels that agree, puts its power into the texels its footprint overlaps):
the passes would read each of its texels twice and leave many unmet (cube N = 32 from a
1024 x 512 panorama: 39 % of its texels met no stratum). A source with detail everywhere (few
blocks) keeps the passes. Against a converged bake the push's error is smaller: relative RMS
on the five panoramas of ``bench/bake.py`` and builtin:test at cube N = 64 (1.3 texels per
stratum), 8.7e-4 to 2.4e-2 against the passes' 8.6e-3 to 1.0e-1 (a 20 % noise panorama,
every texel a carrier: 1.7e-3 against 1.6e-2, and faster); lat-long N = 100, 1.1e-3 to
1.0e-2 against 2.0e-2 to 1.3e-1. Into the folded octahedral maps at 1-4 texels per stratum
single texels came out up to 10 x too bright next to small bright windows and lamps (the
passes: at most 2.2 x), so those keep the passes there. Near a disc's rim, where the map's
Jacobian changes fast, the push was not better (angular, paraboloid at N = 64), so discs
keep the passes.

A target texel's radiance is the power it received over its exact solid angle, so the power
of the result is the source's to float rounding, whatever ``samples``; as ``samples`` grows
the result converges to the area-filtered bake of the source's reconstruction (for a smooth
map, where ``W_n`` tends to ``Ω_n``). The source is read at the coarsest level of its mip
chain (solid-angle-weighted, so it keeps every texel's power in the coarser texels that cover
it) that still has :data:`LEVEL_TEXELS_PER_STRATUM` texels per stratum of the bake
(:func:`source_level`): a bright texel spreads over at most about a quarter of a stratum, and the
bake's cost follows the target, not the source.

Target texels off the valid region (a disc's corners) hold no power: their directions do
not exist. What :class:`PowerGrid` splats (step 4, the cones of built-in suns) lands in the
texel that holds its direction, and a disc's rim texel with less than
:data:`RECEIVER_FRACTION` of its area on the disc pools with the nearest texel that has
more, sharing its radiance (a sliver's tiny solid angle would turn one splat into a spike).
"""

from __future__ import annotations

import functools
import math
import operator
import weakref

import drjit as dr
import mitsuba as mi
import numpy as np
from scipy import ndimage

from ..kernels import opaque_uint32
from ..param.base import Parameterization
from .area_filter import texel_boxes
from .push import carriers_of, push

__all__ = ["RECEIVER_FRACTION", "REFERENCE_FACTOR", "PowerGrid", "resample_map", "source_level", "padded_owners",
           "bake_error", "LEVEL_TEXELS_PER_STRATUM", "PUSH_TEXELS_PER_STRATUM",
           "PUSH_TEXELS_PER_STRATUM_FOLDED", "PUSH_CARRIERS_PER_STRATUM"]

#: A target texel with less of its area on the valid region than this pools its power with
#: the nearest texel that has more.
RECEIVER_FRACTION = 0.5
#: The source's mip level read has at least this many texels per stratum of the bake (so
#: that a bright texel spreads over at most about a quarter of a stratum across; a texel that
#: no stratum meets lands at its centre).
LEVEL_TEXELS_PER_STRATUM = 16
#: A source level with more than this many texels per stratum of the bake (and fewer than
#: LEVEL_TEXELS_PER_STRATUM) is pushed into a target without a disc (module docstring), or
#: with more than PUSH_TEXELS_PER_STRATUM_FOLDED into a folded one, unless footprints too wide
#: for the push hold a share of the power (:func:`mi_envmap.maps.push.push`: then the passes)...
PUSH_TEXELS_PER_STRATUM = 1
PUSH_TEXELS_PER_STRATUM_FOLDED = 4
#: ... where it has at most this many carriers per stratum (a carrier costs about a third of a
#: stratum's two passes: texel by texel the push took 3.05 x the point-sampled bake at cube
#: N = 32, 5.3 carriers per stratum, the passes 2.3 x, with 2 x 2 blocks, 1.3 per stratum, 0.94 x).
PUSH_CARRIERS_PER_STRATUM = 3
#: How the strata add into the source entries they meet: plain atomics (on the CPU backend
#: measured faster than a per-thread copy, Expand, or a reduction within a packet, Local).
_SCATTER_MODE = dr.ReduceMode.Direct
#: A power grid of at most this many float64 entries adds splats into a copy per thread
#: (ReduceMode.Expand): at N = 4 the centre splat of 32,768 source texels into 96 texels took
#: 21 ms of contended atomics (kernel history), a copy per thread far less. (A splat compiles
#: once per grid size: with the texel lookup's sizes opaque the kernel history's hashes still
#: differed per size, Expand's copies the likely cause; Local was 1.7-6 x slower at N = 8-64.)
_EXPAND_ENTRIES = 1 << 20
#: A bake's passes over the strata run on at least this many lanes per CPU thread where the
#: target has fewer texels (the LLVM backend cuts a launch of up to 32768 lanes per thread into
#: one block per thread, so a few packets each fill every thread; each further lane per texel
#: costs: a stratum's atomics of pass one merge only within a lane. Cube N = 16-128, random
#: 2:1 sources, 2 threads: 1 lane per texel took 0.90-1.04 x the time of 2, 0.79-0.99 x of 4).
MIN_LANES_PER_THREAD = 1024
#: ... and on the CUDA backend this many in all (not measured: no GPU was at hand).
MIN_LANES_CUDA = 65536
#: No entry of a padded storage: what a lane of pass one has pending before its first stratum.
_NO_ENTRY = 0xFFFFFFFF
#: Rec. 709 luminance weights (mi.luminance's).
_LUMINANCE = np.array([0.212671, 0.715160, 0.072169])


def _receiving_slots(p: Parameterization, resolution: int) -> np.ndarray:
    """Flat texel index -> the flat index of the texel that collects its power: itself where
    at least RECEIVER_FRACTION of it is valid, else the nearest such texel of its face."""
    faces, h, w = p.shape(resolution)
    keep = p.texel_valid_fraction(resolution) >= RECEIVER_FRACTION
    slot = np.arange(faces * h * w).reshape(faces, h, w)
    for f in range(faces):
        if not keep[f].all():
            rows, cols = ndimage.distance_transform_edt(~keep[f], return_distances=False, return_indices=True)
            slot[f] = (f * h + rows) * w + cols
    return slot.ravel()


@functools.lru_cache(maxsize=8)
def _receivers(p: Parameterization, resolution: int) -> tuple:
    """What every power grid of ``p`` at N shares, made once: the receiving slot of each texel
    (mi.UInt32, :func:`_receiving_slots`) and the factor (mi.Float64) that turns its slot's
    power into its radiance (1 / the slot's solid angle; 0 off the valid region)."""
    omega = p.texel_solid_angles(resolution).ravel()
    slot = _receiving_slots(p, resolution)
    slot_omega = np.bincount(slot, weights=omega, minlength=slot.size)
    per_power = np.where(omega > 0, 1.0 / np.maximum(slot_omega[slot], 1e-300), 0.0)
    return mi.UInt32(slot.astype(np.uint32)), mi.Float64(per_power)


class PowerGrid:
    """Power (radiance x sr) collected into the texels of ``p`` at face edge N.

    Parameters
    ----------
    p : Parameterization
    resolution : int
        Face edge N.
    """

    def __init__(self, p: Parameterization, resolution: int):
        self.param = p
        self.shape = p.shape(resolution)
        self._slot, self._per_power = _receivers(p, resolution)
        # per texel four float64 (RGB, the fourth unused): one packet scatter adds a colour
        self._power = dr.zeros(mi.Float64, 4 * dr.width(self._slot))

    def _texel(self, d_map: mi.Vector3f) -> mi.UInt32:
        face, uv = self.param.direction_to_map(d_map)
        return self.param.texel_at(face, uv, self.shape[1:])

    def slot_of_map(self, face: mi.UInt32, uv: mi.Point2f) -> mi.UInt32:
        """The receiving texel (flat index) that collects the power at map coordinates (face, uv)."""
        return dr.gather(mi.UInt32, self._slot, self.param.texel_at(face, uv, self.shape[1:]))

    def slot_of(self, d_map: mi.Vector3f) -> mi.UInt32:
        """The receiving texel (flat index) that collects the power of map-frame directions."""
        return dr.gather(mi.UInt32, self._slot, self._texel(d_map))

    def add_to_slot(self, slot: mi.UInt32, power: mi.Color3f, active=True) -> None:
        """Add ``power`` (radiance x sr, per channel) to receiving texels ``slot`` (from :meth:`slot_of`)."""
        # a small grid takes a copy per thread: thousands of splats into a few texels contend
        mode = dr.ReduceMode.Expand if dr.width(self._power) <= _EXPAND_ENTRIES else _SCATTER_MODE
        dr.scatter_reduce(dr.ReduceOp.Add, self._power, mi.Vector4d(power.x, power.y, power.z, 0.0), slot, active,
                          mode=mode)

    def add(self, d_map: mi.Vector3f, power: mi.Color3f, active=True) -> None:
        """Add ``power`` (radiance x sr, per channel) at unit map-frame directions ``d_map``."""
        self.add_to_slot(self.slot_of(d_map), power, active)

    def add_per_texel(self, power: mi.Color3f) -> None:
        """Add ``power`` (one Color3f per texel, storage order) to the texels, pooled as
        :meth:`add` pools."""
        self.add_to_slot(self._slot, power)

    def radiance(self) -> np.ndarray:
        """Texels (faces, H, W, 3) float64: each texel's share of its slot's power over the
        slot's solid angle; 0 off the valid region. Their sum times the exact texel solid
        angles is the power added."""
        value = dr.gather(mi.Vector4d, self._power, self._slot) * self._per_power
        return value.numpy()[:3].T.reshape(*self.shape, 3)


def _rotate(transform, d):
    return d if transform is None else transform @ d


def source_level(env, p: Parameterization, resolution: int, samples: int):
    """The level of ``env``'s mip chain that a bake into ``p`` at N with ``samples²`` strata
    per texel reads: the coarsest with at least LEVEL_TEXELS_PER_STRATUM texels per stratum
    of the bake, as an EnvMap in ``env``'s frame."""
    strata = p.texel_count(resolution) * samples * samples
    if env.texel_count <= LEVEL_TEXELS_PER_STRATUM * strata:
        return env
    levels = env.mip_chain()
    chosen = [k for k, level in enumerate(levels) if level.size // 3 >= LEVEL_TEXELS_PER_STRATUM * strata][-1]
    return env.level_map(chosen)


#: What a source's bakes share, once per EnvMap (:class:`_Prepared`).
_PREPARED = weakref.WeakKeyDictionary()


class _Prepared:
    """What every bake of a source level reads, made once. Per texel: ``power`` (mi.Color3f,
    ``L_n Ω_n``), ``lit`` (power in some channel), ``centre`` (mi.Vector3f, its centre
    direction in its map frame, onto the valid region for a disc's rim texel whose centre lies
    off the disc) and ``tally`` (mi.UInt32: the entry of the padded storage, one past its end,
    that adds up what every entry standing for the texel met: its own where it stands for it,
    another that does, or for a texel that none stands for the spare entry past the end, which
    stays 0). Per entry of the padded storage: ``owner_tally`` (the tally of the texel it
    stands for, :func:`padded_owners`) and ``entry_power`` (that texel's power); ``extra``:
    the entries that are not their texel's tally."""

    def __init__(self, env):
        power = env.texels.reshape(-1, 3).astype(np.float64) * env.solid_angles().reshape(-1, 1)
        owner = padded_owners(env)
        p, (faces, h, w) = env.param, env.shape
        face, row, col = np.unravel_index(np.arange(faces * h * w), (faces, h, w))
        top, bottom, left, right = p.padding
        own = (face * (h + top + bottom) + row + top) * (w + left + right) + col + left
        tally = np.full(faces * h * w, owner.size)  # the spare entry
        tally[owner] = np.arange(owner.size)
        tally = np.where(owner[own] == np.arange(own.size), own, tally)
        owner_tally = tally[owner]
        self.tally = mi.UInt32(tally.astype(np.uint32))
        self.owner_tally = mi.UInt32(owner_tally.astype(np.uint32))
        self.extra = mi.UInt32(np.flatnonzero(owner_tally != np.arange(owner.size)).astype(np.uint32))
        self.power = mi.Color3f(*(mi.Float(power[:, c].astype(np.float32)) for c in range(3)))
        self.entry_power = mi.Color3f(*(mi.Float(power[owner, c].astype(np.float32)) for c in range(3)))
        self.lit = mi.Bool(power.max(axis=1) > 0.0)
        ub, vb = p.texel_bounds((h, w))
        f = mi.UInt32(face.astype(np.uint32))
        uv = mi.Point2f(mi.Float(0.5 * (ub[col] + ub[col + 1])), mi.Float(0.5 * (vb[row] + vb[row + 1])))
        self.centre = p.map_to_direction(f, p.onto_valid(f, uv))
        dr.eval(self.tally, self.owner_tally, self.extra, self.power, self.entry_power, self.lit, self.centre)


def _prepared(env) -> _Prepared:
    """:class:`_Prepared` of ``env``, made on its first bake."""
    if env not in _PREPARED:
        _PREPARED[env] = _Prepared(env)
    return _PREPARED[env]


def padded_owners(env) -> np.ndarray:
    """For every entry of ``env``'s padded storage (:meth:`EnvMap.upload`, level 0), the flat
    index of the texel it stands for: the texel a border copies, or for an entry off the valid
    region (a disc's corners and border, which hold averages) the nearest valid texel."""
    faces, h, w = env.shape
    index = np.broadcast_to(np.arange(faces * h * w, dtype=np.float64).reshape(faces, h, w, 1), (faces, h, w, 3))
    padded = env.param.pad(np.ascontiguousarray(index))[..., 0]
    owner = np.clip(np.rint(padded), 0, faces * h * w - 1).astype(np.int64)
    omega = env.solid_angles().ravel()
    good = (np.abs(padded - owner) < 1e-6) & (omega[owner] > 0)
    for f in range(faces):
        if not good[f].all():
            rows, cols = ndimage.distance_transform_edt(~good[f], return_distances=False, return_indices=True)
            owner[f] = owner[f][rows, cols]
    return owner.ravel()


def _fold_over_target_strata(p: Parameterization, resolution: int, samples: int, to_source, step, state):
    """Fold ``state = step(state, d, omega)`` over the ``samples x samples`` strata of every
    target texel, in order: ``d`` the stratum centre's direction in the source's map frame,
    ``omega`` its solid angle (the Jacobian times the stratum's uv area, 0 off the valid
    region). ``state`` holds one lane per texel, or ``split`` lanes per texel for a small
    target: lane ``k`` folds the rows of strata ``k % split, k % split + split, ...`` of texel
    ``k // split``.

    Returns
    -------
    tuple
        The final ``state`` (of ``texels x split`` lanes) and ``split``.
    """
    texels = p.texel_count(resolution)
    # a small target splits each texel's rows of strata over several lanes, so that it
    # fills every thread; the grid's sizes are opaque (one kernel for every N; a row of strata
    # unrolled, as measured faster than one stratum per symbolic iteration: 1.5 against 1.7-2.1 x
    # the point-sampled bake at N = 64-256). The split divides samples: 3 lanes to 4 rows ran
    # two rows in every packet, half its lanes idle in the second.
    lanes = MIN_LANES_CUDA if dr.backend_v(mi.Float) == dr.JitBackend.CUDA else MIN_LANES_PER_THREAD * dr.thread_count()
    wanted = -(-lanes // texels)
    split = next(k for k in range(1, samples + 1) if samples % k == 0 and (k >= wanted or k == samples))
    (jit_split,) = opaque_uint32(split)
    lane = dr.arange(mi.UInt32, texels * split)
    idx = lane // jit_split
    face, (u0, du), (v0, dv) = texel_boxes(p, resolution, idx)
    inv_s = 1.0 / samples
    cell = du * dv * (inv_s * inv_s)

    def row_of_strata(b, state):
        # one symbolic iteration per row of strata, the row itself unrolled
        v = v0 + (mi.Float(b) + 0.5) * inv_s * dv
        for a in range(samples):
            uv = mi.Point2f(u0 + (a + 0.5) * inv_s * du, v)
            omega = dr.select(p.valid(face, uv), p.jacobian(face, uv), 0.0) * cell
            state = step(state, _rotate(to_source, p.map_to_direction(face, uv)), omega)
        return b + jit_split, state

    _, state = dr.while_loop(state=(lane - idx * jit_split, state(dr.width(lane))),
                             cond=lambda b, state: b < samples, body=row_of_strata)
    return state, split


def _over_target_strata(p: Parameterization, resolution: int, samples: int, to_source, per_stratum):
    """Per target texel (storage order), the sum over its ``samples x samples`` strata of the
    Color3f ``per_stratum(d, omega)`` (:func:`_fold_over_target_strata`)."""
    acc, split = _fold_over_target_strata(p, resolution, samples, to_source,
                                          lambda acc, d, omega: acc + per_stratum(d, omega),
                                          lambda width: dr.zeros(mi.Color3f, width))
    if split == 1:
        return acc
    dr.eval(acc)  # one kernel for the three channels, then their sums per texel
    return dr.block_sum(acc, split)


class _SourceTaps:
    """What a stratum reads of the source: the entries of its padded storage that its
    lookup's taps read and their weights."""

    def __init__(self, env, filter: str):
        self.env, self.filter = env, filter

    def __call__(self, d):
        face, uv = self.env.param.direction_to_map(d)
        return self.env.taps(face, uv, self.filter)


def resample_map(env, p: Parameterization, resolution: int, samples: int, to_target=None,
                 filter: str = "bilinear") -> np.ndarray:
    """The texels of EnvMap ``env`` resampled into ``p`` at face edge N, keeping each source
    texel's power exactly (module docstring).

    Parameters
    ----------
    env : EnvMap
        The source (any parameterization and grid).
    p : Parameterization
    resolution : int
        Face edge N of the target.
    samples : int
        Strata per target texel along each axis (>= 1).
    to_target : mi.Transform4f, optional
        Rotation from the source's map frame to the target's (None: the same frame).
    filter : {'bilinear', 'nearest'}
        The source's reconstruction, whose taps share out each texel's power (none where
        the source level is far finer than the strata and every texel lands at its centre).

    Returns
    -------
    numpy.ndarray
        (faces, H, W, 3) float64 radiance, >= 0, 0 off the valid region; its power equals
        the source's to float rounding.
    """
    src = source_level(env, p, resolution, samples)
    grid = PowerGrid(p, resolution)
    strata = p.texel_count(resolution) * samples * samples
    if src.texel_count >= LEVEL_TEXELS_PER_STRATUM * strata:
        # far finer than the strata: every texel at its centre (module docstring)
        prepared = _prepared(src)
        grid.add(_rotate(to_target, prepared.centre), prepared.power)
        return grid.radiance()
    per_stratum = PUSH_TEXELS_PER_STRATUM_FOLDED if p.folded else PUSH_TEXELS_PER_STRATUM
    pushed = src.texel_count > per_stratum * strata and p.invalid_region is None
    if pushed and carriers_of(src).count <= PUSH_CARRIERS_PER_STRATUM * strata:
        if push(grid, carriers_of(src), p, resolution, to_target, filter):
            return grid.radiance()
        grid = PowerGrid(p, resolution)  # a push that gave up holds part of the power
    _pull(grid, src, resolution, samples, to_target, filter)
    return grid.radiance()


def _pull(grid: PowerGrid, src, resolution: int, samples: int, to_target, filter: str) -> None:
    """Steps 1-4 of the module docstring: EnvMap ``src``'s power into ``grid`` over the strata."""
    p = grid.param
    prepared = _prepared(src)
    to_source = None if to_target is None else to_target.inverse()
    taps = _SourceTaps(src, filter)
    # pass one, per padded entry (the spare last): float64, so that the atomic sums' varying
    # order stays below float32 rounding and a bake gives the same texels each time
    met_entry = dr.zeros(mi.Float64, dr.width(prepared.owner_tally) + 1)

    def meet(pending, d, stratum_omega):
        # what a lane's strata add to an entry stays in the lane while its next stratum reads
        # that entry too, and meets it in one atomic when it no longer does (neighbouring
        # strata share taps: the atomics were pass one's cost)
        indices, weights = taps(d)
        held_at, held = pending
        for entry, weight in zip(held_at, held):
            read_again = functools.reduce(operator.or_, (entry == index for index in indices))
            dr.scatter_reduce(dr.ReduceOp.Add, met_entry, weight, entry, ~read_again & (entry != _NO_ENTRY),
                              mode=_SCATTER_MODE)
        carried = [mi.Float64(w * stratum_omega) for w in weights]
        for k, index in enumerate(indices):
            for entry, weight in zip(held_at, held):
                carried[k] += dr.select(entry == index, weight, 0.0)
        return tuple(indices), tuple(carried)

    def nothing_pending(width):
        count = 1 if filter == "nearest" else 4
        return (tuple(dr.full(mi.UInt32, _NO_ENTRY, width) for _ in range(count)),
                tuple(dr.zeros(mi.Float64, width) for _ in range(count)))

    (held_at, held), _ = _fold_over_target_strata(p, resolution, samples, to_source, meet, nothing_pending)
    for entry, weight in zip(held_at, held):
        dr.scatter_reduce(dr.ReduceOp.Add, met_entry, weight, entry, entry != _NO_ENTRY, mode=_SCATTER_MODE)
    # W_n, in texel n's tally: what the other entries standing for it met joins it there
    extra = dr.gather(mi.Float64, met_entry, prepared.extra)
    dr.eval(extra)
    dr.scatter_reduce(dr.ReduceOp.Add, met_entry, extra, dr.gather(mi.UInt32, prepared.owner_tally, prepared.extra),
                      mode=_SCATTER_MODE)
    # P_n / W_n per padded entry, interleaved four to an entry (the fourth unused), so that a
    # stratum reads a tap in one packet gather
    entry_met = mi.Float(dr.gather(mi.Float64, met_entry, prepared.owner_tally))
    per_met = dr.select(entry_met > 0.0, prepared.entry_power / entry_met, 0.0)
    packed = dr.ravel(mi.Vector4f(per_met.x, per_met.y, per_met.z, 0.0))
    dr.eval(packed)

    def share(d, stratum_omega):
        value = dr.zeros(mi.Color3f, dr.width(stratum_omega))
        for index, weight in zip(*taps(d)):
            tap = dr.gather(mi.Vector4f, packed, index)
            value += mi.Color3f(tap.x, tap.y, tap.z) * (weight * stratum_omega)
        return value

    # a texel that no stratum met puts its power at its centre; only those are splatted (a
    # share of the texels that falls from 39 % at cube N = 32 to 2 % at 256)
    missed = dr.compress(prepared.lit & (dr.gather(mi.Float64, met_entry, prepared.tally) <= 0.0))
    grid.add_per_texel(_over_target_strata(p, resolution, samples, to_source, share))
    if dr.width(missed) > 0:  # (Dr.Jit aborts on some operations over empty arrays)
        grid.add(_rotate(to_target, dr.gather(mi.Vector3f, prepared.centre, missed)),
                 dr.gather(mi.Color3f, prepared.power, missed))


#: The converged bake a bake is checked against has this many times its strata per axis.
REFERENCE_FACTOR = 4


def bake_error(baked, reference) -> dict:
    """A bake against a converged bake of the same grid (``REFERENCE_FACTOR`` x its strata
    per axis), texel by texel over the sphere.

    Returns
    -------
    dict
        ``relative_rms``: sqrt(sum Ω |m - r|² / sum Ω |r|²) over texels and channels (the
        map's direction-space RMS error against the converged one, relative to its RMS
        radiance); ``max_relative``: the largest |m - r| / r of a texel whose converged
        luminance is at least 1 % of the map's mean; ``power``: the two maps' relative power
        difference (RGB, largest).
    """
    omega = baked.solid_angles()[..., None]
    m, r = baked.texels.astype(np.float64), reference.texels.astype(np.float64)
    relative_rms = math.sqrt(float(np.sum(omega * (m - r) ** 2)) / max(float(np.sum(omega * r ** 2)), 1e-300))
    lum_r = r @ _LUMINANCE
    mean = float(np.sum(omega[..., 0] * lum_r)) / (4.0 * math.pi)
    lit = (lum_r >= 0.01 * mean) & (omega[..., 0] > 0)
    max_relative = float(np.max(np.abs(m @ _LUMINANCE - lum_r)[lit] / lum_r[lit])) if lit.any() else 0.0
    power = float(np.max(np.abs(baked.power() / np.maximum(reference.power(), 1e-300) - 1.0)))
    return {"relative_rms": relative_rms, "max_relative": max_relative, "power": power}
