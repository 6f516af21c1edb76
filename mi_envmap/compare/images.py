"""The images a configuration writes: its render and its heatmaps."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..measure import heatmap
from .. import io


def configuration_images(out: Path, name: str, p: str, n: int, image, bias, flip, alias_map, seam,
                          direction) -> dict:
    """A configuration's render (pair 0) and heatmaps under ``out / name``; {label: relative path}."""
    images = {"render": save_render(out, f"{name}/render.exr", image)}
    images["bias"] = save_heatmap(out, f"{name}/bias.png", bias,
                           f"{name}: per-pixel RMS error without the noise, sqrt(max(S, 0))", "radiance",
                           log=True, vmin=1e-4)
    images["flip"] = save_heatmap(out, f"{name}/flip.png", flip, f"{name}: HDR-FLIP (pair 0)", "FLIP", vmin=0.0, vmax=1.0)
    images["raster_aliasing"] = save_heatmap(out, f"{name}/raster_aliasing.png", alias_map,
                                      f"{name}: pixel centres - supersampled, without the noise, "
                                      "sqrt(max(S, 0))", "radiance",
                                      log=True, vmin=1e-4)
    images["seam_mask"] = save_heatmap(out, f"{name}/seam_mask.png", seam.astype(np.float32),
                                f"{name}: pixels that see the environment across a seam of {p}", "in mask",
                                vmin=0.0, vmax=1.0)
    if direction is not None:
        images["direction_error"] = save_heatmap(out, f"{name}/direction_error.png", direction.heatmap,
                                          f"{p} at N={n}: map - source over the sphere (lat-long view)",
                                          "RMS radiance")
    return images


def save_render(out: Path, rel: str, rgb: np.ndarray) -> str:
    io.write_image(out / rel, rgb)
    png = rel[:-4] + ".png"
    io.write_image(out / png, rgb)
    return png


def save_heatmap(out: Path, rel: str, values, title, units, **kwargs) -> str:
    heatmap.save_heatmap(out / rel, np.asarray(values, dtype=np.float64), title, units, **kwargs)
    return rel


def error_share(error_map: np.ndarray, mask: np.ndarray) -> float:
    """The share of a per-pixel error map's sum (relMSE's terms, which a sun's few pixels
    do not swamp) that falls in ``mask``."""
    total = error_map.sum()
    return float(error_map[mask].sum() / total) if total > 0 else 0.0
