"""The contact sheet: renders side by side with their labels (:func:`contact_sheet`)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from ..errors import InputError
from ..io import write_atomic


def draw_contact_sheet(png_paths: Sequence[Path], labels: Sequence[str], target: Path,
                        columns: int | None, title: str | None) -> None:
    from PIL import Image

    from ..measure.heatmap import pyplot

    plt = pyplot()
    n = len(png_paths)
    cols = columns or min(n, 4)
    rows = -(-n // cols)
    images = []
    for p in png_paths:
        try:
            with Image.open(p) as im:
                images.append(np.asarray(im.convert("RGB")))
        except (OSError, ValueError) as e:
            raise InputError(f"contact sheet: cannot read {p}: {e}") from None
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 3.2 * rows + (0.4 if title else 0)),
                             squeeze=False)
    try:
        for ax in axes.ravel():
            ax.axis("off")
        for ax, im, label in zip(axes.ravel(), images, labels):
            ax.imshow(im, interpolation="nearest")
            ax.set_title(label, fontsize=10)
        if title:
            fig.suptitle(title, fontsize=12)
        fig.tight_layout()
        fig.savefig(target, format="png", dpi=100)
    finally:
        plt.close(fig)


def sheet_args(png_paths, labels, columns) -> tuple[list[Path], list[str]]:
    paths = [Path(p) for p in png_paths]
    labels = [str(x) for x in labels]
    if not paths:
        raise InputError("contact sheet: no images given")
    if len(labels) != len(paths):
        raise InputError(f"contact sheet: {len(paths)} images but {len(labels)} labels")
    for p in paths:
        if not p.is_file():
            raise InputError(f"contact sheet: {p} does not exist")
    if columns is not None and (int(columns) != columns or columns < 1):
        raise InputError(f"contact sheet: columns must be a positive integer, got {columns!r}")
    return paths, labels


def contact_sheet(png_paths: Sequence[str | os.PathLike], labels: Sequence[str],
                  out_png: str | os.PathLike, columns: int | None = None,
                  title: str | None = None) -> Path:
    """Draw images side by side in a grid, each with its label as title; atomically.

    Parameters
    ----------
    png_paths : sequence of path-like
        The images (PNG or any format Pillow reads), drawn left to right, top to bottom.
    labels : sequence of str
        One title per image.
    out_png : path-like
        The PNG to write (folders are created).
    columns : int, optional
        Images per row; default ``min(n, 4)``.
    title : str, optional
        A title over the whole sheet.

    Returns
    -------
    pathlib.Path
        ``out_png``.
    """
    paths, labels = sheet_args(png_paths, labels, columns)
    out = Path(out_png)
    return write_atomic([(out, lambda tmp: draw_contact_sheet(paths, labels, tmp,
                                                                 columns, title))])[0]


def sheet_entries(results: Mapping, out_dir: Path) -> tuple[list[Path], list[str]]:
    def pick(images: Mapping):
        if not images:
            return None
        return images.get("render", next(iter(images.values())))

    paths, labels = [], []
    gt = pick((results.get("ground_truth") or {}).get("images", {}))
    if gt is not None:
        paths.append(out_dir / gt)
        labels.append("ground truth")
    for c in results["configurations"]:
        p = pick(c.get("images", {}))
        if p is not None:
            paths.append(out_dir / p)
            labels.append(c["name"])
    return paths, labels
