"""Checks of map texels shared by the file readers, the writers and the plugins.

Texels are float arrays ``(faces, H, W, 3)`` of linear RGB radiance: they must be
finite, and a negative value (which radiance cannot be) is clamped to 0.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError, warn

__all__ = ["nonfinite_texels", "check_texels"]


def nonfinite_texels(texels: np.ndarray) -> tuple[int, tuple[int, int, int]] | None:
    """How many texels of ``texels`` (F, H, W, C) have a NaN or infinite channel, and
    the first of them as (face, row, col); None if there is none."""
    bad = ~np.isfinite(texels).all(axis=-1)
    if not bad.any():
        return None
    f, r, c = (int(i) for i in np.argwhere(bad)[0])
    return int(bad.sum()), (f, r, c)


def check_texels(texels: np.ndarray, source: str) -> np.ndarray:
    """Validate map texels: reject NaN/Inf, clamp negative values to 0 with one warning
    (:class:`~mi_envmap.errors.InputWarning`, at the caller's line outside the package).

    Parameters
    ----------
    texels : numpy.ndarray
        Shape ``(faces, H, W, 3)``.
    source : str
        What to name in messages (a file name).

    Returns
    -------
    numpy.ndarray
        float32 texels, all finite and >= 0 (a copy where values were clamped).

    Raises
    ------
    InputError
        If any texel is NaN or infinite: the message gives their count and the first
        one as (face, row, col).
    """
    texels = np.asarray(texels, dtype=np.float32)
    found = nonfinite_texels(texels)
    if found is not None:
        count, (f, r, c) = found
        raise InputError(f"{source}: {count} texel(s) are NaN or infinite; "
                         f"the first at (face {f}, row {r}, col {c})")
    negative = (texels < 0).any(axis=-1)
    if negative.any():
        warn(f"{source}: {int(negative.sum())} texel(s) had negative values (the lowest "
             f"{float(texels.min()):.3g}), clamped to 0")
        texels = np.maximum(texels, 0.0)
    return texels
