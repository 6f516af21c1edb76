"""Heatmaps of per-pixel and per-texel quantities: a PNG to look at, an EXR to compute with.

:func:`save_heatmap` draws any 2-D array with a perceptual colour map (viridis by
default, magma or any matplotlib name), linear or logarithmic, with a colour bar
labelled with the units and a title, and writes the raw values beside it as a
single-channel-grey EXR (``mi_envmap.io.write_image``; masked values are NaN there).
Masked pixels are drawn grey; ``+inf`` values (a singular point) and values above
``vmax`` in the "over" colour, white; values below ``vmin`` in the colour map's lowest
colour; the colour bar gets an arrow for each of these.

:func:`save_texel_heatmap` lays out a per-texel array of a parameterization the way
its map file is laid out (cube: horizontal cross, +Y above +Z; paraboloid: front and
back side by side; the others: their single face), with each face named and the
unused cells and invalid texels masked.

Both write atomically: nothing is left at a target path unless it is complete.
Matplotlib runs with the Agg backend (no display needed).
"""

from __future__ import annotations

import io as _bytes_io
import os
from pathlib import Path
from typing import Sequence, Union

import numpy as np

from . import io as mio
from . import param as params
from .param.base import Parameterization

__all__ = ["DEFAULT_CMAP", "BAD_COLOUR", "OVER_COLOUR", "FLAT_RANGE", "pyplot", "save_heatmap",
           "texel_layout", "layout_texels", "save_texel_heatmap"]

#: Colour map used unless one is named.
DEFAULT_CMAP = "viridis"
#: Colour of masked (invalid) pixels.
BAD_COLOUR = "0.55"
#: Colour of +inf pixels.
OVER_COLOUR = "white"
#: A colour range narrower than this, relative to the values, is drawn as a constant
#: (in the middle of a +-1 % range) rather than stretched over rounding noise.
FLAT_RANGE = 1e-6


def pyplot():
    """``matplotlib.pyplot`` on the Agg backend (no display needed), imported on first use."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def _render_png(values: np.ndarray, show: np.ndarray, title: str, units: str, log: bool,
                vmin, vmax, cmap: str, labels, dpi: int) -> bytes:
    """The figure as PNG bytes."""
    plt = pyplot()
    from matplotlib import colors

    finite = show & np.isfinite(values)
    over = show & np.isposinf(values)
    if log:
        finite &= values > 0.0
    shown = values[finite]
    lo = float(vmin) if vmin is not None else (float(shown.min()) if shown.size else (1.0 if log else 0.0))
    hi = float(vmax) if vmax is not None else (float(shown.max()) if shown.size else lo + 1.0)
    if hi - lo <= FLAT_RANGE * max(abs(lo), abs(hi)):  # constant up to rounding: centre it
        mid = 0.5 * (lo + hi)
        lo, hi = (mid / 1.01, mid * 1.01) if log else (mid - max(abs(mid) * 0.01, 1e-12),
                                                      mid + max(abs(mid) * 0.01, 1e-12))
    norm = colors.LogNorm(vmin=lo, vmax=hi) if log else colors.Normalize(vmin=lo, vmax=hi)
    colour_map = plt.get_cmap(cmap).with_extremes(bad=BAD_COLOUR, over=OVER_COLOUR)
    data = np.where(finite, values, np.nan)
    data = np.where(over, np.inf, data)
    masked = np.ma.masked_where(~(finite | over), data)

    h, w = values.shape
    aspect = w / max(h, 1)
    fig_w = 8.0
    fig_h = max(2.5, min(0.82 * fig_w / aspect, 10.0) + 0.8)
    fig, ax = plt.subplots(figsize=(fig_w, fig_h), dpi=dpi, layout="constrained")
    image = ax.imshow(masked, cmap=colour_map, norm=norm, interpolation="nearest")
    ax.set_title(title)
    ax.set_xticks([])
    ax.set_yticks([])
    for (y, x, text) in labels:
        ax.text(x, y, text, color="white", ha="center", va="center", fontsize=9,
                bbox=dict(facecolor="black", alpha=0.45, linewidth=0, pad=1.5))
    below, above = (finite & (values < lo)).any(), over.any() | (finite & (values > hi)).any()
    extend = {(False, False): "neither", (True, False): "min", (False, True): "max",
              (True, True): "both"}[(bool(below), bool(above))]
    bar = fig.colorbar(image, ax=ax, extend=extend, shrink=0.9)
    bar.set_label(units)
    buffer = _bytes_io.BytesIO()
    fig.savefig(buffer, format="png", dpi=dpi)
    plt.close(fig)
    return buffer.getvalue()


def save_heatmap(path_png: Union[str, os.PathLike], values2d: np.ndarray, title: str, units: str,
                 log: bool = False, mask: np.ndarray | None = None, vmin: float | None = None,
                 vmax: float | None = None, cmap: str = DEFAULT_CMAP,
                 exr: Union[bool, str, os.PathLike] = True,
                 labels: Sequence[tuple[float, float, str]] = (), dpi: int = 120) -> list[Path]:
    """Draw a 2-D array as a heatmap PNG and write its raw values as EXR.

    Parameters
    ----------
    path_png : str or path-like
        The PNG to write (folders are created).
    values2d : numpy.ndarray
        (H, W) real values. NaN is drawn as masked; +inf in the "over" colour.
    title : str
        Figure title.
    units : str
        Label of the colour bar (e.g. ``'sr'``, ``'ratio'``).
    log : bool
        Logarithmic colour scale; values <= 0 are then masked.
    mask : numpy.ndarray of bool, optional
        (H, W), True where the value is valid; False pixels are drawn grey.
    vmin, vmax : float, optional
        Colour range; default the range of the shown finite values. A range narrower
        than :data:`FLAT_RANGE` of the values is widened to +-1 % around its middle.
    cmap : str
        A matplotlib colour map name; perceptual ones (viridis, magma, ...) suit.
    exr : bool or path-like
        Where to write the raw values: True (default) for ``path_png`` with ``.exr``,
        a path, or False for none. Masked pixels are NaN in the EXR.
    labels : sequence of (row, col, text)
        Text drawn on the image (e.g. face names).
    dpi : int
        Resolution of the PNG.

    Returns
    -------
    list of pathlib.Path
        The files written: the PNG, then the EXR if any.
    """
    path_png = Path(path_png)
    values = np.asarray(values2d, dtype=np.float64)
    if values.ndim != 2:
        raise ValueError(f"{path_png}: heatmap values must be a 2-D array, got shape {values.shape}")
    show = np.ones(values.shape, dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
    if show.shape != values.shape:
        raise ValueError(f"{path_png}: mask of shape {show.shape} does not fit values {values.shape}")
    show = show & ~np.isnan(values)
    png = _render_png(values, show, title, units, log, vmin, vmax, cmap, labels, dpi)
    written = []
    if exr:
        exr_path = path_png.with_suffix(".exr") if exr is True else Path(exr)
        raw = np.where(show, values, np.nan).astype(np.float32)
        written.append(mio.write_image(exr_path, raw, {"mi_envmap_title": title,
                                                        "mi_envmap_units": units}))
    mio.write_bytes_atomic(path_png, png)
    return [path_png, *written]


def texel_layout(p: Parameterization):
    """The layout of ``p``'s per-texel heatmaps: the first of its one-image layouts (the
    cube's horizontal cross, the paraboloid's faces side by side, the one face of the others)."""
    return next(lay for lay in p.layouts if not lay.per_face_files)


def layout_texels(param: Union[str, Parameterization], values: np.ndarray,
                  mask: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, list]:
    """Per-texel values ``(F, H, W)`` placed as in the parameterization's file layout.

    Returns
    -------
    (numpy.ndarray, numpy.ndarray, list)
        The (rows, cols) image of values, its mask (False in empty cells and where
        ``mask`` is False) and face labels ``(row, col, name)`` for multi-face maps.
    """
    p = params.resolve(param)
    values = np.asarray(values, dtype=np.float64)
    keep = np.ones(values.shape, dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
    if values.ndim != 3 or values.shape != p.shape(values.shape[1]) or keep.shape != values.shape:
        raise ValueError(f"{p.name}: per-texel values must have shape (faces, H, W) as "
                         f"{p.shape(2)} at N = 2, got {values.shape} (mask {keep.shape})")
    _, h, w = values.shape
    face_ids = np.broadcast_to(np.arange(p.face_count, dtype=np.float64)[:, None, None], values.shape)
    stacked = np.stack([values, keep.astype(np.float64), face_ids + 1.0], axis=-1)
    (image,) = texel_layout(p).pack(stacked)
    labels = []
    if p.face_count > 1:
        for f, name in enumerate(p.face_names):
            rows, cols = np.nonzero(image[..., 2] == f + 1.0)
            labels.append((0.5 * (rows.min() + rows.max()), 0.5 * (cols.min() + cols.max()), name))
    return image[..., 0], image[..., 1] > 0.5, labels


def save_texel_heatmap(path_png: Union[str, os.PathLike], param: Union[str, Parameterization],
                       values: np.ndarray, title: str, units: str, mask: np.ndarray | None = None,
                       **kwargs) -> list[Path]:
    """:func:`save_heatmap` of per-texel values ``(F, H, W)``, laid out as the map's file.

    ``mask`` (F, H, W) marks the texels to show (e.g. ``param.texel_valid(N)``); the
    other keyword arguments are those of :func:`save_heatmap`.
    """
    image, keep, labels = layout_texels(param, values, mask)
    return save_heatmap(path_png, image, title, units, mask=keep, labels=labels, **kwargs)
