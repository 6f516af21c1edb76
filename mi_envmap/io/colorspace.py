"""Colour primaries of EXR files, converted to Mitsuba's linear Rec. 709 as ``mi.Bitmap`` does.

An EXR file may carry a ``chromaticities`` attribute: the CIE xy of its red, green and
blue primaries and of its white (OpenEXR's Python module reads it as 8 floats). Its RGB
values are then in that space, not in Rec. 709. Mitsuba's ``mi.Bitmap`` (its EXR reader,
``src/core/bitmap.cpp``) handles such a file as follows, and so does :func:`exr_to_rec709`:

* no ``chromaticities`` attribute, or a file without R, G, B channels (Y alone): the
  values are taken as they are;
* chromaticities within 1e-6 (sum of the squared xy differences of the four points) of
  Rec. 709's (OpenEXR's default, white D65): no conversion;
* otherwise ``rgb_709 = XYZ_to_RGB(Rec. 709) . RGB_to_XYZ(file) . rgb``, both matrices
  normalised so that the white has Y = 1, with *no* chromatic adaptation: a file whose
  white is not D65 (ACES: D60) keeps its white's chromaticity (Mitsuba's XYZ files,
  primaries (1, 0), (0, 1), (0, 0) and white (1/3, 1/3), are this same case);
* a half-float file stores the converted values back as halves (Bitmap converts in
  place): the result is rounded to float16.

Checked against ``mi.Bitmap`` of files written with Rec. 709, Display P3, Adobe RGB,
ACES AP0 and AP1 primaries (tests/io/test_colorspace.py): within 6e-7 of each texel's
largest channel (float files; 2e-6 half), where a Bradford adaptation would put an
ACES file 9 % off.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError

#: Mitsuba's (OpenEXR's default) primaries and white: Rec. 709 / sRGB, D65, as
#: (red x, y, green x, y, blue x, y, white x, y).
REC709_CHROMATICITIES = (0.64, 0.33, 0.30, 0.60, 0.15, 0.06, 0.3127, 0.3290)

#: Header key recording a conversion: the file's chromaticities that were converted.
HEADER_CONVERTED_FROM = "mi_envmap_converted_from"

#: The EXR attribute (as OpenEXR's Python module names it).
EXR_CHROMATICITIES = "chromaticities"


def _as_chromaticities(value, source: str) -> np.ndarray:
    try:
        c = np.asarray(value, dtype=np.float64).ravel()
    except (TypeError, ValueError):
        c = np.array([])
    if c.size != 8 or not np.all(np.isfinite(c)):
        raise InputError(f"{source}: the EXR attribute 'chromaticities' must hold 8 finite numbers "
                         f"(red, green, blue and white x, y), got {value!r}")
    return c


def _rgb_to_xyz(c: np.ndarray, source: str) -> np.ndarray:
    """RGB -> XYZ matrix of primaries and white ``c`` (white maps to Y = 1)."""
    import colour
    primaries, white = c[:6].reshape(3, 2), c[6:]
    if abs(white[1]) < 1e-12 or abs(np.linalg.det(np.column_stack([primaries, np.ones(3)]))) < 1e-9:
        raise InputError(f"{source}: the EXR chromaticities {np.round(c, 6).tolist()} are degenerate "
                         "(collinear primaries or a white with y = 0)")
    return colour.normalised_primary_matrix(primaries, white)


def is_rec709(chromaticities) -> bool:
    """Whether chromaticities are Rec. 709's, with Bitmap's tolerance (squared xy
    differences of the four points summing to < 1e-6)."""
    c = np.asarray(chromaticities, dtype=np.float64).ravel()
    return float(np.sum((c - np.asarray(REC709_CHROMATICITIES)) ** 2)) < 1e-6


def conversion_matrix(chromaticities, source: str = "file") -> np.ndarray | None:
    """The matrix ``M`` with ``rgb_709 = M @ rgb`` for RGB in the given primaries, or None
    when they are Rec. 709's already.

    Parameters
    ----------
    chromaticities : sequence of 8 floats
        Red, green, blue and white CIE xy.
    source : str
        Names the file in error messages.

    Returns
    -------
    numpy.ndarray or None
        (3, 3) float64.

    Raises
    ------
    InputError
        Not 8 finite numbers, or degenerate primaries.
    """
    c = _as_chromaticities(chromaticities, source)
    if is_rec709(c):
        return None
    target = _rgb_to_xyz(np.asarray(REC709_CHROMATICITIES), source)
    return np.linalg.solve(target, _rgb_to_xyz(c, source))


def exr_to_rec709(rgb: np.ndarray, header: dict, half: bool, source: str) -> tuple[np.ndarray, dict]:
    """An EXR file's RGB texels in Mitsuba's Rec. 709, as ``mi.Bitmap`` reads them.

    Parameters
    ----------
    rgb : numpy.ndarray
        (H, W, 3) float32, the file's R, G, B channels.
    header : dict
        The file's header as OpenEXR's Python module reads it.
    half : bool
        Whether the channels are stored as half floats (the result is rounded to them).
    source : str
        Names the file in error messages.

    Returns
    -------
    (numpy.ndarray, dict)
        float32 (H, W, 3) texels and the header; after a conversion the header has no
        ``chromaticities`` and :data:`HEADER_CONVERTED_FROM` holds them (a string).
    """
    if EXR_CHROMATICITIES not in header:
        return rgb, header
    matrix = conversion_matrix(header[EXR_CHROMATICITIES], source)
    if matrix is None:
        return rgb, header
    out = (rgb.astype(np.float64) @ matrix.T).astype(np.float32)
    if half:
        out = out.astype(np.float16).astype(np.float32)
    return np.ascontiguousarray(out), converted_header(header, source)


def converted_header(header: dict, source: str) -> dict:
    """The header of an EXR file whose texels were taken to Rec. 709 (by
    :func:`exr_to_rec709` or by ``mi.Bitmap``): ``chromaticities`` moved to
    :data:`HEADER_CONVERTED_FROM`; the header as it is when they are Rec. 709's or absent."""
    if EXR_CHROMATICITIES not in header or conversion_matrix(header[EXR_CHROMATICITIES], source) is None:
        return header
    header = dict(header)
    original = _as_chromaticities(header.pop(EXR_CHROMATICITIES), source)
    header[HEADER_CONVERTED_FROM] = "chromaticities " + " ".join(f"{v:.6g}" for v in original)
    return header
