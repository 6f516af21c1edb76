"""Area-filtered bakes of radiance functions (Mitsuba emitters, the builtins' smooth parts,
callables), refined where radiance varies steeply.

Every target texel averages ``samples x samples`` point samples at the centres of a regular
grid of strata, weighted by the Jacobian and the valid-region mask
(:func:`mi_envmap.maps.envmap.bake`).
Point samples misplace the power of a step or a steep gradient by up to the share of a stratum
it crosses: a Mitsuba sunsky's sky, which is 0 below its horizon and brightest just above it,
lost 0.2-0.9 % of its power at cube N = 8 with 4 x 4 strata. So, with ``refine``, a texel where radiance
varies steeply is baked again with :data:`REFINE_FACTOR` times the strata per axis, and again,
up to :data:`REFINE_LEVELS` times (at most :data:`REFINE_MAX_SAMPLES` per axis): one whose
luminance differs from a neighbour's in its face (its first bake) by more than
:data:`REFINE_TOLERANCE` of the larger of its own and 1 % of the map's mean, or whose refined
samples still spread (largest minus smallest) by more than that. The sample budget: each level
bakes again at most :data:`REFINE_BUDGET` samples' worth of texels, the ones that differ most
(a cap of a quarter of the texels instead left 0.1-4 % of a sunsky's power at N = 4 in
cube, lat-long and sphere maps, where most texels are steep). The
first bake is the plain one (``refine`` False gives it alone).
"""

from __future__ import annotations

import drjit as dr
import mitsuba as mi
import numpy as np

from ..kernels import opaque_uint32
from ..param.base import Parameterization

__all__ = ["REFINE_TOLERANCE", "REFINE_FACTOR", "REFINE_LEVELS", "REFINE_MAX_SAMPLES", "REFINE_BUDGET",
           "refined", "texel_boxes"]

#: A texel is refined where its samples' luminance spreads over more than this share of its mean.
REFINE_TOLERANCE = 0.05
#: Each refinement multiplies the strata per axis by this.
REFINE_FACTOR = 4
#: Refinements at most (4 x 4 strata become 16 x 16, then 64 x 64).
REFINE_LEVELS = 2
#: Strata per axis of a refined texel at most.
REFINE_MAX_SAMPLES = 64
#: Each refinement bakes again at most as many texels as take this many samples.
REFINE_BUDGET = 1 << 21


#: Rec. 709 luminance weights (mi.luminance's).
_LUMINANCE = np.array([0.212671, 0.715160, 0.072169])


def _luminance(c: mi.Color3f) -> mi.Float:
    return 0.212671 * c.x + 0.715160 * c.y + 0.072169 * c.z


def texel_boxes(p: Parameterization, resolution: int, texels: mi.UInt32) -> tuple:
    """The texels of flat indices ``texels`` (storage order) of ``p`` at face edge N as uv boxes:
    ``face`` (mi.UInt32), ``(u0, du)`` and ``(v0, dv)`` (mi.Float: the low edge and the extent),
    the grid's sizes opaque (one kernel for every N)."""
    faces, h, w = p.shape(resolution)
    ub, vb = p.texel_bounds((h, w))
    jit_w, jit_hw = opaque_uint32(w, h * w)
    face = texels // jit_hw
    row = (texels - face * jit_hw) // jit_w
    col = texels - (texels // jit_w) * jit_w
    return (face, (dr.gather(mi.Float, mi.Float(ub[:-1]), col), dr.gather(mi.Float, mi.Float(np.diff(ub)), col)),
            (dr.gather(mi.Float, mi.Float(vb[:-1]), row), dr.gather(mi.Float, mi.Float(np.diff(vb)), row)))


def _strata_mean(p: Parameterization, radiance, resolution: int, samples: int, to_world_jit, texels: mi.UInt32):
    """For the texels of flat indices ``texels``: the Jacobian-weighted mean of ``radiance``
    over their ``samples x samples`` stratum centres, the summed Jacobian and the spread of
    the luminance over the valid strata (one stratum traced, every size opaque)."""
    face, (u0, du), (v0, dv) = texel_boxes(p, resolution, texels)
    jit_s, jit_strata = opaque_uint32(samples, samples * samples)
    inv_s = dr.rcp(mi.Float(jit_s))

    def stratum(k, acc, weight, lo, hi):
        b = k // jit_s
        uv = mi.Point2f(u0 + (mi.Float(k - b * jit_s) + 0.5) * inv_s * du, v0 + (mi.Float(b) + 0.5) * inv_s * dv)
        d = p.map_to_direction(face, uv)
        value = radiance(d if to_world_jit is None else to_world_jit @ d)
        wgt = dr.select(p.valid(face, uv), p.jacobian(face, uv), 0.0)
        lum = _luminance(value)
        return (k + 1, acc + value * wgt, weight + wgt, dr.select(wgt > 0.0, dr.minimum(lo, lum), lo),
                dr.select(wgt > 0.0, dr.maximum(hi, lum), hi))

    n = dr.width(texels)
    _, acc, weight, lo, hi = dr.while_loop(
        state=(mi.UInt32(0), dr.zeros(mi.Color3f, n), dr.zeros(mi.Float, n), dr.full(mi.Float, dr.inf, n),
               dr.full(mi.Float, -dr.inf, n)),
        cond=lambda k, *_: k < jit_strata, body=stratum)
    return dr.select(weight > 0.0, acc * dr.rcp(weight), 0.0), weight, dr.maximum(hi - lo, 0.0)


def _excess(lum: np.ndarray, spread: np.ndarray, floor: float) -> np.ndarray:
    """Per texel: ``spread`` (luminance) over the larger of its luminance and ``floor``."""
    return spread / np.maximum(np.maximum(np.abs(lum), floor), 1e-30)


def _neighbour_spread(lum: np.ndarray, shape: tuple[int, int, int]) -> np.ndarray:
    """Per texel (flat): the largest |luminance difference| to a 4-neighbour in its face."""
    grid = lum.reshape(shape)
    out = np.zeros(shape)
    for axis in (1, 2):
        step = np.abs(np.diff(grid, axis=axis))
        lead = [slice(None)] * 3
        lead[axis] = slice(1, None)
        trail = [slice(None)] * 3
        trail[axis] = slice(None, -1)
        out[tuple(lead)] = np.maximum(out[tuple(lead)], step)
        out[tuple(trail)] = np.maximum(out[tuple(trail)], step)
    return out.ravel()


def _chosen(excess: np.ndarray, among: np.ndarray, samples: int) -> np.ndarray:
    """Flat indices, among ``among``, whose ``excess`` passes REFINE_TOLERANCE, at most
    REFINE_BUDGET / samples² of them (the largest)."""
    over = excess > REFINE_TOLERANCE
    chosen, value = among[over], excess[over]
    budget = max(1, REFINE_BUDGET // (samples * samples))
    if chosen.size > budget:
        chosen = chosen[np.argsort(value)[::-1][:budget]]
    return np.sort(chosen)


def _colours(c: mi.Color3f) -> np.ndarray:
    # channel by channel: converting the Color3f at once compiles a kernel for each size
    return np.stack([np.array(x, dtype=np.float64) for x in c], axis=-1)


def refined(p: Parameterization, radiance, resolution: int, samples: int, to_world_jit,
            value: np.ndarray) -> np.ndarray:
    """``value`` (texels, 3), a plain bake with ``samples`` strata per axis, with its texels
    where radiance varies steeply baked again with more (module docstring)."""
    shape = p.shape(resolution)
    omega = p.texel_solid_angles(resolution).ravel()
    lum = value @ _LUMINANCE
    floor = 0.01 * float(np.sum(omega * np.abs(lum))) / max(float(np.sum(omega)), 1e-300)  # 1 % of the mean
    excess, among, level_samples = _excess(lum, _neighbour_spread(lum, shape), floor), np.arange(lum.size), samples
    for _ in range(REFINE_LEVELS):
        finer = min(level_samples * REFINE_FACTOR, REFINE_MAX_SAMPLES)
        among = _chosen(excess, among, finer)
        if among.size == 0 or finer <= level_samples:
            break
        level_samples = finer
        fine, _, spread = _strata_mean(p, radiance, resolution, level_samples, to_world_jit,
                                       mi.UInt32(among.astype(np.uint32)))
        dr.eval(fine, spread)
        value[among] = _colours(fine)
        excess = _excess(value[among] @ _LUMINANCE, np.array(spread, dtype=np.float64), floor)
    return value
