"""Guards that keep every gather and scatter of the package in range by construction.

A float coordinate cast to ``mi.UInt32`` is undefined outside the integer range: NaN
(from a zero vector normalised, a degenerate triangle's barycentrics) becomes about
2^31, and the gather reads memory it does not own (or crashes on some CPUs). ``dr.clip``
does not help, since ``dr.clip(NaN, lo, hi)`` is NaN. So every index is made here, in
float, with NaN selected away before the cast; and the lookups give a direction that
names no texel (zero, NaN or infinite) a defined result through :func:`is_direction`.
"""

from __future__ import annotations

import drjit as dr
import mitsuba as mi

#: How a texel grid is looked up (maps, textures, tables): the one list of the names.
FILTERS = ("nearest", "bilinear", "mipmap")
#: The filters a map is looked up with when it is the source of a bake or a quadrature.
SOURCE_FILTERS = ("nearest", "bilinear")


def index_in_range(x, count) -> mi.UInt32:
    """The integer part of ``x`` as an index into ``count`` items, in range whatever x is.

    Parameters
    ----------
    x : mi.Float
        Any float, NaN and ±inf included; >= 0 in normal use.
    count : int or mi.UInt32
        Number of items (>= 1), one per lane or for all.

    Returns
    -------
    mi.UInt32
        ``floor(x)`` clamped to ``0 .. count - 1``; NaN gives 0.
    """
    # x >= 0 is False for NaN; a cast truncates, which is floor for x >= 0
    return mi.UInt32(dr.select(x >= 0.0, dr.minimum(x, mi.Float(count - 1)), 0.0))


def opaque_uint32(*values: int) -> tuple:
    """Each value (an int >= 0) as an opaque mi.UInt32: a kernel reads it as a parameter,
    not as a constant, so that one kernel serves every value (sizes, offsets, counts)."""
    out = tuple(mi.UInt32(v) for v in values)
    dr.make_opaque(*out)
    return out


def is_direction(d: mi.Vector3f) -> mi.Bool:
    """Whether ``d`` names a direction: finite and non-zero (its squared norm in (0, inf)).

    A zero vector (a degenerate normal), a NaN or an infinite component is not one.
    """
    r2 = dr.squared_norm(d)
    return (r2 > 0.0) & (r2 < dr.inf)


def mip_levels(lod: mi.Float, levels: int) -> tuple[mi.UInt32, mi.UInt32, mi.Float]:
    """The two mip levels a trilinear lookup at level of detail ``lod`` blends, and the
    weight of the coarser: ``(lo, hi, t)``, lo and hi in ``0 .. levels - 1``, t in [0, 1].
    lod below 0 or NaN reads level 0, above the last level the last."""
    lo = index_in_range(lod, levels)
    hi = dr.minimum(lo + 1, levels - 1)
    return lo, hi, dr.select(lod >= 0.0, dr.minimum(lod - mi.Float(lo), 1.0), 0.0)
