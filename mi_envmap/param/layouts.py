"""File layouts: how the faces of a map are placed in image files.

A :class:`Layout` is either one image holding a grid of face cells (each cell one
face, stored as it is or turned by 180 degrees), or one file per face (:data:`FACES`).
Each parameterization lists its own layouts (``Parameterization.layouts``); the
placements are pure array placement of the faces as stored, no resampling.
All numpy; sizes are ``(height, width)`` in texels.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..errors import InputError, unknown_choice


@dataclass(frozen=True)
class Cell:
    """Face ``face`` at grid position (``row``, ``col``), turned by 180 degrees if ``rotated``."""

    face: int
    row: int
    col: int
    rotated: bool = False


@dataclass(frozen=True)
class Layout:
    """A file layout: a ``rows x cols`` grid of face cells in one image, or one file per
    face (``per_face_files``).

    Attributes
    ----------
    name : str
        The name used everywhere (CLI, XML, file headers).
    rows, cols : int
        Grid size in faces (one image).
    cells : tuple of Cell
        Where each face sits; grid positions without a cell hold 0.
    aliases : tuple of str
        Other names accepted for it.
    per_face_files : bool
        One file per face instead of one image.
    """

    name: str
    rows: int = 1
    cols: int = 1
    cells: tuple[Cell, ...] = (Cell(0, 0, 0),)
    aliases: tuple[str, ...] = ()
    per_face_files: bool = False

    def names(self) -> tuple[str, ...]:
        """The name, then the aliases."""
        return (self.name, *self.aliases)

    def image_shape(self, face_shape: tuple[int, int]) -> tuple[int, int]:
        """Shape ``(height, width)`` of each file for faces of ``face_shape`` (H, W)."""
        fh, fw = face_shape
        return (fh, fw) if self.per_face_files else (self.rows * fh, self.cols * fw)

    def pack(self, texels: np.ndarray) -> list[np.ndarray]:
        """The image(s) of ``texels`` (F, H, W, C): one image, or one a face."""
        texels = np.asarray(texels)
        if self.per_face_files:
            return [np.ascontiguousarray(f) for f in texels]
        _, fh, fw, c = texels.shape
        image = np.zeros((self.rows * fh, self.cols * fw, c), dtype=texels.dtype)
        for cell in self.cells:
            face = texels[cell.face]
            image[cell.row * fh:(cell.row + 1) * fh, cell.col * fw:(cell.col + 1) * fw] = (
                face[::-1, ::-1] if cell.rotated else face)
        return [image]

    def unpack(self, images: Sequence[np.ndarray], face_shape: tuple[int, int]) -> np.ndarray:
        """Inverse of :meth:`pack`: the (F, H, W, C) texels of images whose faces are
        ``face_shape`` (H, W) (the caller has checked the sizes)."""
        if self.per_face_files:
            return np.stack([np.asarray(im) for im in images])
        (image,) = images
        fh, fw = face_shape
        out = np.empty((len(self.cells), fh, fw, image.shape[2]), dtype=image.dtype)
        for cell in self.cells:
            block = image[cell.row * fh:(cell.row + 1) * fh, cell.col * fw:(cell.col + 1) * fw]
            out[cell.face] = block[::-1, ::-1] if cell.rotated else block
        return out


def single(name: str, aliases: tuple[str, ...] = ()) -> Layout:
    """The layout of a one-face map stored as its one image."""
    return Layout(name, aliases=aliases)


#: One file per face, for maps of several faces.
FACES = Layout("faces", per_face_files=True)


def size_text(shape_at_one: tuple[int, int]) -> str:
    """An image size at N = 1, ``(height, width)``, as 'width x height' in terms of N."""
    h, w = shape_at_one

    def term(k: int) -> str:
        return "N" if k == 1 else f"{k}N"

    return f"{term(w)} x {term(h)}"


def unknown_layout(layout: str, known: Sequence[str]) -> InputError:
    """The error for a layout name that nothing knows."""
    return InputError(unknown_choice("layout", layout, sorted(set(known))))
