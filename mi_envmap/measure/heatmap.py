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
import threading
from collections import OrderedDict
from pathlib import Path
from typing import Sequence, Union

import numpy as np

from .. import io as mio
from .. import param as params
from ..param.base import Parameterization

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


#: The figure's layout, in inches: its width, the margins around the image, the colour
#: bar's gap, width and room for its tick labels and units, the tallest image drawn.
#: Fixed (no layout engine, which measured every text twice and took half of a
#: heatmap's time) and wide enough for the longest tick label and a one-line title.
FIGURE_WIDTH = 8.0
_LEFT, _BOTTOM, _TITLE = 0.15, 0.15, 0.45
_BAR_GAP, _BAR_WIDTH, _BAR_LABELS = 0.3, 0.25, 1.0
_MAX_IMAGE_HEIGHT = 9.2
_MIN_FIGURE_HEIGHT = 2.5
_SUPERSCRIPTS = str.maketrans("0123456789-\u2212", "\u2070\u00b9\u00b2\u00b3\u2074\u2075\u2076\u2077\u2078\u2079\u207b\u207b")


def _plain_log_label(label: str) -> str:
    """A label of matplotlib's LogFormatterSciNotation (mathtext, e.g. ``$\\mathdefault
    {2\\times10^{-4}}$``) as plain text with Unicode superscripts (``2×10⁻⁴``): the same
    text without the mathtext parser, which cost a log colour bar a tenth of a second."""
    body = label.removeprefix("$\\mathdefault{").removesuffix("}$") if label.startswith("$") else label
    base, _, exponent = body.partition("^{")
    return base.replace("\\times", "\u00d7") + exponent.removesuffix("}").translate(_SUPERSCRIPTS)


def _plain_log_formatter(inner):
    """A tick formatter that gives ``inner``'s labels as :func:`_plain_log_label`."""
    from matplotlib import ticker

    class PlainLogFormatter(ticker.Formatter):
        def set_axis(self, axis):
            super().set_axis(axis)
            inner.set_axis(axis)

        def set_locs(self, locs):
            super().set_locs(locs)
            inner.set_locs(locs)

        def __call__(self, x, pos=None):
            return _plain_log_label(inner(x, pos))

    formatter = PlainLogFormatter()
    formatter.plain_log = True
    return formatter


def _plain_log_ticks(bar) -> None:
    """The log colour bar's tick formatters wrapped in :func:`_plain_log_formatter`, where
    matplotlib has (re)set them."""
    axis = bar.ax.yaxis
    for get, put in ((axis.get_major_formatter, axis.set_major_formatter),
                     (axis.get_minor_formatter, axis.set_minor_formatter)):
        if not getattr(get(), "plain_log", False):
            put(_plain_log_formatter(get()))


def _figure_boxes(h: int, w: int) -> tuple[tuple[float, float], tuple, tuple]:
    """The figure size and the image's and colour bar's boxes (figure fractions) for an
    (h, w) image: the image as wide as the figure allows, at most
    :data:`_MAX_IMAGE_HEIGHT` tall, its pixels square; the bar beside it, 0.9 of its
    height (at least 1.5 in), centred."""
    aspect = w / max(h, 1)
    image_w = FIGURE_WIDTH - _LEFT - _BAR_GAP - _BAR_WIDTH - _BAR_LABELS
    image_h = image_w / aspect
    if image_h > _MAX_IMAGE_HEIGHT:
        image_h, image_w = _MAX_IMAGE_HEIGHT, _MAX_IMAGE_HEIGHT * aspect
    fig_h = max(_MIN_FIGURE_HEIGHT, image_h + _BOTTOM + _TITLE)
    bottom = _BOTTOM + 0.5 * (fig_h - _BOTTOM - _TITLE - image_h)
    bar_h = min(max(0.9 * image_h, 1.5), fig_h - _BOTTOM - _TITLE)
    bar_bottom = bottom + 0.5 * (image_h - bar_h)
    image_box = (_LEFT / FIGURE_WIDTH, bottom / fig_h, image_w / FIGURE_WIDTH, image_h / fig_h)
    bar_box = ((_LEFT + image_w + _BAR_GAP) / FIGURE_WIDTH, bar_bottom / fig_h, _BAR_WIDTH / FIGURE_WIDTH,
               bar_h / fig_h)
    return (FIGURE_WIDTH, fig_h), image_box, bar_box


#: Most figures kept for reuse (:func:`_figure`), the least recently used dropped first.
_KEPT_FIGURES = 8
_figures: "OrderedDict[tuple, tuple]" = OrderedDict()
_figures_lock = threading.Lock()


def _figure(shape: tuple[int, int], log: bool, cmap: str, extend: str, dpi: int) -> tuple:
    """(figure, image axes, image, colour bar) of a heatmap of ``shape`` pixels: a
    matplotlib Figure of its own (no pyplot state) laid out by :func:`_figure_boxes`, made
    once per shape, scale, colour map, colour-bar arrows and resolution and then reused
    (its axes, ticks and bar built again took most of a heatmap's time). Every heatmap
    sets all that it shows on it (:func:`_render_png`), so a reused figure draws what a
    new one draws."""
    key = (tuple(shape), log, cmap, extend, dpi)
    if key in _figures:
        _figures.move_to_end(key)
        return _figures[key]
    pyplot()  # the Agg backend
    from matplotlib import colormaps, colors
    from matplotlib.figure import Figure

    size, image_box, bar_box = _figure_boxes(*shape)
    fig = Figure(figsize=size, dpi=dpi)
    ax = fig.add_axes(image_box)
    norm = colors.LogNorm(vmin=1.0, vmax=10.0) if log else colors.Normalize(vmin=0.0, vmax=1.0)
    colour_map = colormaps[cmap].with_extremes(bad=BAD_COLOUR, over=OVER_COLOUR)
    image = ax.imshow(np.ma.masked_all(shape), cmap=colour_map, norm=norm, interpolation="nearest")
    ax.set_xticks([])
    ax.set_yticks([])
    bar = fig.colorbar(image, cax=fig.add_axes(bar_box), extend=extend)
    _figures[key] = (fig, ax, image, bar)
    while len(_figures) > _KEPT_FIGURES:
        _figures.popitem(last=False)
    return _figures[key]


def _colour_range(values: np.ndarray, finite: np.ndarray, log: bool, vmin, vmax) -> tuple[float, float]:
    """The colour range: ``vmin``/``vmax`` where given, else that of the shown values,
    widened around its middle where it is flat (:data:`FLAT_RANGE`)."""
    shown = values[finite]
    lo = float(vmin) if vmin is not None else (float(shown.min()) if shown.size else (1.0 if log else 0.0))
    hi = float(vmax) if vmax is not None else (float(shown.max()) if shown.size else lo + 1.0)
    if hi - lo <= FLAT_RANGE * max(abs(lo), abs(hi)):  # constant up to rounding: centre it
        mid = 0.5 * (lo + hi)
        lo, hi = (mid / 1.01, mid * 1.01) if log else (mid - max(abs(mid) * 0.01, 1e-12),
                                                      mid + max(abs(mid) * 0.01, 1e-12))
    return lo, hi


def _render_png(values: np.ndarray, show: np.ndarray, title: str, units: str, log: bool,
                vmin, vmax, cmap: str, labels, dpi: int) -> bytes:
    """The figure as PNG bytes, drawn on :func:`_figure`'s figure for its kind."""
    finite = show & np.isfinite(values)
    over = show & np.isposinf(values)
    if log:
        finite &= values > 0.0
    lo, hi = _colour_range(values, finite, log, vmin, vmax)
    data = np.where(finite, values, np.nan)
    data = np.where(over, np.inf, data)
    masked = np.ma.masked_where(~(finite | over), data)
    below, above = (finite & (values < lo)).any(), over.any() | (finite & (values > hi)).any()
    extend = {(False, False): "neither", (True, False): "min", (False, True): "max",
              (True, True): "both"}[(bool(below), bool(above))]
    with _figures_lock:
        fig, ax, image, bar = _figure(values.shape, log, cmap, extend, dpi)
        image.set_data(masked)
        image.set_clim(lo, hi)
        if log:
            _plain_log_ticks(bar)
        ax.set_title(title)
        for text in list(ax.texts):
            text.remove()
        for (y, x, text) in labels:
            ax.text(x, y, text, color="white", ha="center", va="center", fontsize=9,
                    bbox=dict(facecolor="black", alpha=0.45, linewidth=0, pad=1.5))
        bar.set_label(units)
        buffer = _bytes_io.BytesIO()
        fig.savefig(buffer, format="png", dpi=dpi)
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
