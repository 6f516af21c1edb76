"""Texels in the active Mitsuba variant's colour model: RGB, monochrome or spectral.

The package reads and bakes every map as linear RGB texels. What a plugin stores, exposes
and returns depends on the variant, exactly as Mitsuba's ``envmap`` does it:

* RGB variants: the bilinear RGB.
* Monochrome variants: the luminance of the bilinear RGB (= the bilinear luminance).
* Spectral variants: each texel holds the coefficients of Mitsuba's sRGB upsampling
  model of ``rgb / s`` and the scale ``s = 2 max(rgb)`` (:func:`upsampling_coefficients`),
  and these 4 channels are what a plugin exposes as ``data`` (:func:`stored`), as envmap
  does: gradients land in them; :func:`rgb_of_coefficients` gives the RGB back;
  a lookup evaluates the model at the ray's wavelengths at every tap and interpolates the
  spectra and the scales apart, ``(sum w_i S_i(lambda)) (sum w_i s_i)``; an emitter
  multiplies by the D65 white point (:func:`whitepoint`). Sampling weighs texels by
  ``srgb_model_mean(coefficients) s`` (:func:`sampled_luminance`).
* Polarized variants: the same emission, unpolarized (:func:`emitted`).
* Colours made per lane (``analytic_envmap``'s source): :func:`upsampled_rgb`, Mitsuba's
  coefficients looked up in :func:`upsampling_table` (``mi.srgb_model_fetch`` takes one
  scalar colour at a time).

Everything here runs in the active variant; a JIT variant is assumed for the lookups.
"""

from __future__ import annotations

import drjit as dr
import mitsuba as mi
import numpy as np

from ..kernels import index_in_range

__all__ = ["upsampling_coefficients", "stored", "stored_channels", "rgb_of_coefficients", "upsampling_table", "upsampled_rgb", "TABLE_STEPS", "sampled_luminance", "upsampled_spectrum", "whitepoint",
           "emitted", "from_rgb", "no_wavelengths", "prepare", "sample_wavelengths", "sensor_wavelengths"]

#: Columns of the bitmap through which :func:`upsampling_coefficients` hands texels to envmap.
_ROW = 1024


def upsampling_coefficients(rgb: np.ndarray) -> np.ndarray:
    """Mitsuba's spectral upsampling of linear RGB texels, computed by its own ``envmap``.

    Parameters
    ----------
    rgb : np.ndarray
        (..., 3) float32 linear RGB, >= 0 and finite.

    Returns
    -------
    np.ndarray
        (..., 4) float32: the three coefficients of ``mi.srgb_model_fetch(rgb / s)`` and
        ``s = 2 max(rgb)``, as envmap stores them (the active variant must be spectral).
    """
    flat = np.asarray(rgb, dtype=np.float32).reshape(-1, 3)
    rows = max(3, -(-len(flat) // _ROW))  # envmap's smallest map has 3 rows
    grid = np.zeros((rows * _ROW, 3), dtype=np.float32)
    grid[:len(flat)] = flat
    emitter = mi.load_dict({"type": "envmap", "bitmap": mi.Bitmap(grid.reshape(rows, _ROW, 3))})
    data = np.array(mi.traverse(emitter)["data"], dtype=np.float32)  # (rows, 1 + W + 1, 4): halo columns
    return data[:, 1:_ROW + 1].reshape(-1, 4)[:len(flat)].reshape(*np.shape(rgb)[:-1], 4)


def stored_channels() -> int:
    """Channels of a texel as plugins store and expose it in the active variant: 4 in
    spectral variants (:func:`stored`), 3 (linear RGB) in the others."""
    return 4 if mi.is_spectral else 3


def stored(rgb: np.ndarray) -> np.ndarray:
    """Texels as plugins store and expose them (``data``) in the active variant.

    Parameters
    ----------
    rgb : np.ndarray
        (..., 3) float32 linear RGB, >= 0 and finite.

    Returns
    -------
    np.ndarray
        ``rgb`` itself (RGB and monochrome variants), or (spectral)
        :func:`upsampling_coefficients` of it, (..., 4) float32: what Mitsuba's envmap
        stores and exposes, so that gradients land where they land in envmap's ``data``.
    """
    return upsampling_coefficients(rgb) if mi.is_spectral else np.asarray(rgb, dtype=np.float32)


#: Wavelengths (nm) and step of :func:`rgb_of_coefficients`' quadrature (that of the CIE tables).
_QUADRATURE = np.arange(360.0, 830.0 + 2.5, 5.0), 5.0
#: Texels per block of :func:`rgb_of_coefficients` (bounds its host memory).
_BLOCK = 1 << 16


def rgb_of_coefficients(coefficients: np.ndarray) -> np.ndarray:
    """Linear RGB of stored spectral texels: ``s`` times the sRGB of the model's spectrum
    lit by D65, the colour whose :func:`upsampling_coefficients` they are (to the model's
    fit: within 2e-3 of the largest channel on random colours).

    Parameters
    ----------
    coefficients : np.ndarray
        (..., 4) float32, finite, as :func:`upsampling_coefficients` makes them.

    Returns
    -------
    np.ndarray
        (..., 3) float32 linear RGB (a channel may dip slightly below 0 for saturated
        colours, as the model's fit does).
    """
    flat = np.asarray(coefficients, dtype=np.float64).reshape(-1, 4)
    lam, step = _QUADRATURE
    weights = _lit_colour_matching(lam) * step             # (L, 3): D65 x the colour matching functions
    weights /= weights[:, 1].sum()                         # Y of D65 itself is 1
    # Mitsuba's XYZ -> linear sRGB matrix, its columns the images of the unit vectors
    to_srgb = np.array(mi.xyz_to_srgb(mi.Color3f([1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0])), dtype=np.float64)
    out = np.empty((len(flat), 3))
    for start in range(0, len(flat), _BLOCK):
        c = flat[start:start + _BLOCK]
        x = (c[:, :1] * lam + c[:, 1:2]) * lam + c[:, 2:3]   # Mitsuba's srgb_model_eval
        model = 0.5 + 0.5 * x / np.sqrt(1.0 + x * x)
        out[start:start + _BLOCK] = (model @ weights) @ to_srgb.T * c[:, 3:4]
    return out.astype(np.float32).reshape(*np.shape(coefficients)[:-1], 3)


def _lit_colour_matching(lam: np.ndarray) -> np.ndarray:
    """(L, 3) float64: Mitsuba's D65 (scale 1) times its CIE 1931 colour matching functions at ``lam`` (nm)."""
    wavelengths = mi.Float(lam.astype(np.float32))
    d65 = whitepoint(mi.UnpolarizedSpectrum(wavelengths))[0]
    return np.array(mi.cie1931_xyz(wavelengths) * d65, dtype=np.float64).T


def sampled_luminance(texels: np.ndarray) -> np.ndarray:
    """What importance sampling weighs a texel by, in the active variant, as envmap.

    Parameters
    ----------
    texels : np.ndarray
        (..., C) float32 texels as :func:`stored` makes them: (..., 3) linear RGB, >= 0,
        or (spectral) (..., 4) coefficients and scale.

    Returns
    -------
    np.ndarray
        (..., 3) RGB texels (RGB and monochrome variants, whose sampled luminance is that
        of RGB), or (..., 1) float32 ``srgb_model_mean(coefficients) s`` (spectral).
    """
    if not mi.is_spectral:
        return texels
    coeff = np.asarray(texels, dtype=np.float32).reshape(-1, 4)
    mean = mi.srgb_model_mean(mi.Color3f(coeff[:, 0], coeff[:, 1], coeff[:, 2])) * mi.Float(coeff[:, 3])
    return np.array(mean, dtype=np.float32).reshape(*np.shape(texels)[:-1], 1)


def upsampled_spectrum(coefficients: "mi.Float", indices, weights, wavelengths) -> "mi.UnpolarizedSpectrum":
    """The spectral lookup of taps: ``(sum w_i S_i(lambda)) (sum w_i s_i)``.

    Parameters
    ----------
    coefficients : mi.Float
        Flat storage of 4 floats per texel (:func:`upsampling_coefficients`).
    indices, weights : list
        Texel indices (in range) and their weights, one pair per tap.
    wavelengths : mi.Spectrum
        The wavelengths (nm) of each lane.
    """
    spectrum = dr.zeros(mi.UnpolarizedSpectrum, dr.width(wavelengths))
    scale = dr.zeros(mi.Float, dr.width(wavelengths))
    for index, weight in zip(indices, weights):
        texel = dr.gather(mi.Vector4f, coefficients, index)
        spectrum += mi.srgb_model_eval(mi.Color3f(texel.x, texel.y, texel.z), wavelengths) * weight
        scale += texel.w * weight
    return spectrum * scale


#: Steps of :func:`upsampling_table` along each ratio of a smaller channel to the largest.
TABLE_STEPS = 128


def upsampling_table(steps: int = TABLE_STEPS) -> "mi.Float":
    """Mitsuba's upsampling coefficients (:func:`upsampling_coefficients`, made by envmap) of
    every colour whose largest channel is ``c`` and whose next two channels, ``(c + 1) % 3``
    and ``(c + 2) % 3``, are ``a`` and ``b`` times it, on a ``(steps + 1)²`` grid of ``(a, b)``
    in [0, 1]² (the coefficients do not depend on the colour's scale).

    Returns
    -------
    mi.Float
        Flat storage of 3 x (steps + 1) x (steps + 1) x 3 coefficients, for
        :func:`upsampled_rgb`.
    """
    a, b = np.meshgrid(np.linspace(0.0, 1.0, steps + 1), np.linspace(0.0, 1.0, steps + 1), indexing="ij")
    blocks = []
    for c in range(3):
        rgb = np.empty((steps + 1, steps + 1, 3), dtype=np.float32)
        rgb[..., c], rgb[..., (c + 1) % 3], rgb[..., (c + 2) % 3] = 1.0, a, b
        blocks.append(upsampling_coefficients(rgb)[..., :3])
    return mi.Float(np.ascontiguousarray(np.stack(blocks), dtype=np.float32).ravel())


def upsampled_rgb(table: "mi.Float", rgb: "mi.Color3f", wavelengths) -> "mi.UnpolarizedSpectrum":
    """Linear RGB values (>= 0, one per lane) as spectra at ``wavelengths``, as envmap
    upsamples a texel of that colour (no white point): the model's coefficients of the
    colour, bilinear in :func:`upsampling_table`'s grid, times ``s = 2 max(rgb)``.

    Parameters
    ----------
    table : mi.Float
        :func:`upsampling_table`'s storage.
    rgb : mi.Color3f
    wavelengths : mi.Spectrum
    """
    steps = int(round((dr.width(table) // 9) ** 0.5)) - 1
    m = dr.maximum(dr.maximum(rgb.x, rgb.y), rgb.z)
    c = dr.select(rgb.x >= m, mi.UInt32(0), dr.select(rgb.y >= m, mi.UInt32(1), mi.UInt32(2)))
    inv = dr.select(m > 0.0, dr.rcp(dr.maximum(m, 1e-30)), 0.0)
    a = dr.select(c == 0, rgb.y, dr.select(c == 1, rgb.z, rgb.x)) * inv * steps
    b = dr.select(c == 0, rgb.z, dr.select(c == 1, rgb.x, rgb.y)) * inv * steps
    i, j = index_in_range(a, steps), index_in_range(b, steps)
    fa, fb = dr.clip(a - mi.Float(i), 0.0, 1.0), dr.clip(b - mi.Float(j), 0.0, 1.0)
    row = (c * (steps + 1) + i) * (steps + 1) + j
    coeff = (dr.gather(mi.Color3f, table, row) * ((1.0 - fa) * (1.0 - fb))
             + dr.gather(mi.Color3f, table, row + steps + 1) * (fa * (1.0 - fb))
             + dr.gather(mi.Color3f, table, row + 1) * ((1.0 - fa) * fb)
             + dr.gather(mi.Color3f, table, row + steps + 2) * (fa * fb))
    return mi.srgb_model_eval(coeff, wavelengths) * (2.0 * m)


def whitepoint(wavelengths, active=True) -> "mi.UnpolarizedSpectrum":
    """Mitsuba's D65 illuminant (scale 1) at ``wavelengths``, as envmap multiplies its emission."""
    si = dr.zeros(mi.SurfaceInteraction3f, dr.width(wavelengths))
    si.wavelengths = wavelengths
    return _d65().eval(si, active)


def prepare() -> None:
    """Make what the spectral functions use (the D65 texture) now: a plugin made inside a
    traced call breaks its kernel. Emitters call it when built."""
    if mi.is_spectral:
        _d65()


def _d65():
    """The D65 texture, one per variant."""
    variant = mi.variant()
    if variant not in _D65:
        _D65[variant] = mi.Texture.D65(1.0)
    return _D65[variant]


_D65: dict = {}


def from_rgb(rgb: "mi.Color3f") -> "mi.UnpolarizedSpectrum":
    """An RGB value in a non-spectral variant: itself (RGB) or its luminance (monochrome)."""
    if mi.is_monochromatic:
        return mi.UnpolarizedSpectrum(mi.luminance(rgb))
    return rgb


def emitted(value) -> "mi.Spectrum":
    """An unpolarized spectrum as the variant's ``Spectrum`` (a depolarizer when polarized)."""
    return mi.depolarizer(value) if mi.is_polarized else mi.Spectrum(value)


def no_wavelengths(width: int):
    """The wavelength array of ``width`` lanes of a non-spectral variant (empty in RGB,
    zeros otherwise)."""
    return dr.zeros(type(dr.zeros(mi.Ray3f, 1).wavelengths), width)


def sample_wavelengths(sample: "mi.Float", active=True):
    """Wavelengths of a spectral variant drawn from D65 as envmap draws them (stratified
    shifts of ``sample``), and the sampling weight (D65 / its density).

    Returns
    -------
    (mi.Spectrum, mi.UnpolarizedSpectrum)
    """
    si = dr.zeros(mi.SurfaceInteraction3f, dr.width(sample))
    return _d65().sample_spectrum(si, _shifted(sample), active)


def sensor_wavelengths(sample: "mi.Float", active=True):
    """A sensor's wavelengths and their weight, as Mitsuba's own sensors draw them: in
    spectral variants ``mi.sample_rgb_spectrum`` of stratified shifts of ``sample``; none and
    weight 1 otherwise.

    Returns
    -------
    (wavelengths, mi.UnpolarizedSpectrum)
    """
    width = dr.width(sample)
    if not mi.is_spectral:
        return no_wavelengths(width), dr.full(mi.UnpolarizedSpectrum, 1.0, width)
    return mi.sample_rgb_spectrum(_shifted(sample))


def _shifted(sample):
    """One wavelength sample per spectral channel: ``sample`` shifted by i / count, wrapped."""
    count = dr.size_v(mi.UnpolarizedSpectrum)
    return mi.UnpolarizedSpectrum(*[_wrap(sample + i / count) for i in range(count)])


def _wrap(x):
    return x - dr.floor(x)
