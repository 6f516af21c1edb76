"""What an environment emitter's ``sample_direction`` returns: the spread of its sample
weights (radiance over density, flat when the density follows the radiance) and the
share of samples it wastes, for Mitsuba's ``envmap`` and every ``<name>_envmap`` plugin
on the same maps (``bench/sampling.py`` prints the table).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import drjit as dr
import mitsuba as mi
import numpy as np

from ..errors import InputError

#: Mitsuba's sparse test map (src/emitters/tests/test_envmap.py upstream): 100 rows of
#: 10 texels, one texel (row 40, column 5) at 1, the rest black.
SPARSE_MAP_SHAPE, SPARSE_MAP_TEXEL = (100, 10), (40, 5)


def sparse_map() -> np.ndarray:
    """Upstream's sparse lat-long image, (100, 10, 3) float32."""
    img = np.zeros((*SPARSE_MAP_SHAPE, 3), dtype=np.float32)
    img[SPARSE_MAP_TEXEL] = 1.0
    return img


@dataclass(frozen=True)
class WeightStatistics:
    """What ``sample_direction`` returns for ``count`` uniform sample pairs."""

    #: max / min of the weights' luminance over the samples with a nonzero weight
    spread: float
    #: fraction of the samples with a zero weight (lost samples, on a map without black)
    wasted: float
    count: int


def weight_statistics(emitter, count: int = 102400) -> WeightStatistics:
    """Sample weights of an environment emitter, from the origin, for the first
    ``count`` pairs of ``mi.PCG32(size=count)`` (as Mitsuba's own envmap test draws
    them)."""
    rng = mi.PCG32(size=count)
    sample = mi.Point2f(rng.next_float32(), rng.next_float32())
    _, weight = emitter.sample_direction(dr.zeros(mi.SurfaceInteraction3f), sample)
    lum = np.array(mi.luminance(weight), dtype=np.float64)
    lit = lum > 0.0
    spread = float(lum[lit].max() / lum[lit].min()) if lit.any() else math.nan
    return WeightStatistics(spread, float(1.0 - lit.mean()), count)


#: The maps :func:`weight_table` measures on.
WEIGHT_MAPS = ("sparse", "constant")


def weight_table(kind: str = "sparse", resolution: int = 32, count: int = 102400) -> dict[str, WeightStatistics]:
    """Sample weights of Mitsuba's ``envmap`` and of every ``<name>_envmap`` plugin.

    Parameters
    ----------
    kind : {'sparse', 'constant'}
        ``sparse``: upstream's sparse map (:func:`sparse_map`); ``envmap`` takes the image
        itself, each plugin the bake of that ``envmap`` (``mi_envmap.bake``, default
        samples) into its parameterization at ``resolution``. ``constant``: ones at
        ``resolution`` (0 off the disc; ``envmap``: 2N x N), every direction lit, so that
        ``wasted`` counts the samples an emitter loses.
    resolution : int
        Face edge N; plugins whose parameterization cannot take it are left out.
    count : int
        Samples per emitter (:func:`weight_statistics`).

    Returns
    -------
    dict
        emitter name -> WeightStatistics.
    """
    import gc
    import os
    import tempfile

    from .. import io
    from ..maps.envmap import bake
    from ..param import PARAMETERIZATIONS
    from ..mitsuba.registry import register
    from ..mitsuba.scene import load_dict

    if kind not in WEIGHT_MAPS:
        raise ValueError(f"kind must be one of {WEIGHT_MAPS}, got {kind!r}")
    register()
    image = sparse_map() if kind == "sparse" else np.ones((resolution, 2 * resolution, 3), dtype=np.float32)
    anchor = mi.load_dict({"type": "envmap", "bitmap": mi.Bitmap(image)})
    rows = {"envmap": weight_statistics(anchor, count)}
    with tempfile.TemporaryDirectory(prefix="mi-envmap-weights-") as folder:
        for name, param in PARAMETERIZATIONS.items():
            try:
                param.check_resolution(resolution)
            except InputError:
                continue
            if kind == "sparse":
                texels = bake(anchor, param, resolution).texels
            else:
                texels = np.ones((*param.shape(resolution), 3), dtype=np.float32)
                texels[~param.texel_valid(resolution)] = 0.0
            path = os.path.join(folder, f"{name}.exr")
            io.write_map(path, name, texels)
            emitter = load_dict({"type": f"{name}_envmap", "filename": path})
            rows[f"{name}_envmap"] = weight_statistics(emitter, count)
            del emitter
    del anchor
    gc.collect()
    return rows
