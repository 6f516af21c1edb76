"""Image metrics on HDR linear RGB images: the error a configuration costs, pixel by pixel.

Every metric compares an ``image`` (the configuration's render) with a ``reference``
(the ground truth), both float arrays of shape ``(H, W, 3)``, linear RGB radiance, as
Mitsuba renders them. Each metric is a per-pixel quantity ``m[y, x]`` (a *pixel map*,
an ``(H, W)`` array that a heatmap can show) and a reduction of it over the pixels;
the reduction over a subset of the pixels (a boolean mask) is the metric restricted
to those pixels (:func:`masked`). Sums over colour channels are means over the three
channels ``c``; ``N`` is the number of pixels reduced over; ``a`` is the image, ``b``
the reference.

A metric is defined once, as an entry of :data:`METRICS` (name -> :class:`Metric`: its
pixel map, its reduction, its definition, range and unit, which way is better); the
entry makes the metric's function (``rmse(image, reference)``, ...: module attributes
of the same names, with docstrings made from the entry) and the table of definitions
at the end of this docstring. :func:`compute_metrics` evaluates any of them at once,
sharing the expensive pixel maps (FLIP, CIEDE2000).

The constants are the rendering literature's: ``RELMSE_EPS = 1e-2`` (Rousselle et al.
2011, and the denoising literature after it) keeps the relative error finite on black
reference pixels; ``SMAPE_EPS = 1e-2`` likewise.

**Tone map** (PSNR and CIEDE2000). The display image is ``D(x) = clip(2^E x, 0, 1)``
(exposure ``E`` stops, default 0, then clamp to the display range: what the PNG files
of this project show), and ``T(x) = sRGB(D(x))`` its sRGB encoding (IEC 61966-2-1:
``12.92 v`` for ``v <= 0.0031308``, else ``1.055 v^(1/2.4) - 0.055``). PSNR is taken
on ``T`` with peak 1 and is ``+inf`` for identical images. CIEDE2000 converts ``D``
(display-linear sRGB primaries, D65 white) to CIE XYZ and then to CIE L*a*b* with the
D65 white point, L* in [0, 100], and takes CIEDE2000 (Sharma, Wu and Dalal 2005) per
pixel: colour-science's ``XYZ_to_Lab`` and ``delta_E(..., method='CIE 2000')``, computed
here in numpy (the same numbers to rounding, without colour-science's seconds of import).

**HDR-FLIP** is NVIDIA's FLIP (Andersson et al. 2020, 2021) from the
``flip-evaluator`` package, HDR mode, reference ``b`` and test ``a``: FLIP's own
exposure range from the reference's luminance, ACES tone mapper, FLIP's default viewing
condition (a 0.7 m wide 3840-pixel monitor at 0.7 m: 67.02 pixels per degree). Values lie in [0, 1]. Negative input values are
clamped to 0 first (FLIP takes non-negative radiance); a reference whose largest
luminance is below ``FLIP_BLACK = 1e-6`` gets the fixed exposure range [0, 0] (FLIP
cannot derive one from a black image and would end the process).
Because FLIP filters the image spatially, its pixel map is computed on the whole image
and only then restricted by a mask. FLIP runs on OpenMP threads, which by default spin
while they wait: on a machine whose cores other work (a second worker, Dr.Jit) keeps
busy, a spinning thread holds a core its partner needs and one 96 x 96 HDR-FLIP took
seconds instead of a tenth of one. :func:`flip_map` therefore imports FLIP with
``OMP_WAIT_POLICY=PASSIVE`` (waiting threads sleep) unless the environment names a
policy; the numbers are the same either way.

**Noise floor.** :func:`noise_floor` is a metric between two references rendered with
different seeds: the error that pure Monte Carlo noise makes. A configuration's error
not clearly above it is not a measured difference.

Inputs must be finite; any mistake in them raises
:class:`~mi_envmap.errors.InputError`.

The metrics:

"""

from __future__ import annotations

import inspect
import os
from dataclasses import dataclass, field
from typing import Callable, Mapping, Sequence, Union

import numpy as np

from ..errors import InputError, unknown_choice
from ..io import linear_to_srgb

#: eps of relMSE, (a - b)^2 / (b^2 + eps).
RELMSE_EPS = 1e-2
#: eps of SMAPE, 2 |a - b| / (|a| + |b| + eps).
SMAPE_EPS = 1e-2
#: Exposure (stops) of the tone map of PSNR and CIEDE2000 unless one is given.
DEFAULT_EXPOSURE = 0.0
#: A reference whose largest luminance is below this is black to FLIP: it gets the fixed
#: exposure range [0, 0] (FLIP cannot derive one there and would end the process).
FLIP_BLACK = 1e-6
#: Pixels per degree of visual angle assumed by FLIP unless one is given: None, FLIP's
#: own default (a 0.7 m wide, 3840-pixel monitor seen from 0.7 m: about 67.02).
FLIP_PPD = None

ArrayLike = Union[np.ndarray, Sequence]


# ------------------------------------------------------------------ inputs
def as_image(x: ArrayLike, what: str = "image") -> np.ndarray:
    """Check an RGB image and return it as float64.

    Parameters
    ----------
    x : array-like
        (H, W, 3), finite values.
    what : str
        Name of the image in error messages.

    Returns
    -------
    numpy.ndarray
        (H, W, 3) float64.

    Raises
    ------
    InputError
        Wrong shape, empty, or NaN / infinite values (the message counts them and
        names the first).
    """
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 3 or x.shape[2] != 3:
        raise InputError(f"{what}: expected an RGB image of shape (H, W, 3), got {x.shape}")
    if x.shape[0] == 0 or x.shape[1] == 0:
        raise InputError(f"{what}: the image is empty, shape {x.shape}")
    bad = ~np.isfinite(x)
    if bad.any():
        y, xx = np.argwhere(bad.any(axis=2))[0]
        raise InputError(f"{what}: {int(bad.any(axis=2).sum())} pixel(s) are NaN or infinite, "
                         f"the first at (row {y}, col {xx})")
    return x


def _pair(image: ArrayLike, reference: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    a = as_image(image, "image")
    b = as_image(reference, "reference")
    if a.shape != b.shape:
        raise InputError(f"image and reference differ in shape: {a.shape} vs {b.shape}")
    return a, b


def _mask(mask: ArrayLike, shape: tuple[int, int]) -> np.ndarray:
    m = np.asarray(mask)
    if m.dtype != np.bool_:
        raise InputError(f"mask: expected a boolean array, got dtype {m.dtype}")
    if m.shape != tuple(shape):
        raise InputError(f"mask: shape {m.shape} does not match the image's {tuple(shape)}")
    return m


# --------------------------------------------------------------- tone map
def display_linear(x: ArrayLike, exposure: float = DEFAULT_EXPOSURE) -> np.ndarray:
    """The display image of an HDR image: exposure, then clamp.

    Parameters
    ----------
    x : numpy.ndarray
        Linear RGB, any real values, any shape.
    exposure : float
        Exposure ``E`` in stops.

    Returns
    -------
    numpy.ndarray
        ``D(x) = clip(2^E x, 0, 1)``, display-linear values in [0, 1], float64.
    """
    return np.clip(np.asarray(x, dtype=np.float64) * 2.0 ** float(exposure), 0.0, 1.0)


def tonemap(x: ArrayLike, exposure: float = DEFAULT_EXPOSURE) -> np.ndarray:
    """The tone map of PSNR: exposure, clamp, sRGB encoding.

    Parameters
    ----------
    x : numpy.ndarray
        Linear RGB, any real values, any shape.
    exposure : float
        Exposure ``E`` in stops.

    Returns
    -------
    numpy.ndarray
        ``T(x) = sRGB(clip(2^E x, 0, 1))`` in [0, 1], with the IEC 61966-2-1 encoding
        ``12.92 v`` (``v <= 0.0031308``) or ``1.055 v^(1/2.4) - 0.055``.
    """
    return linear_to_srgb(display_linear(x, exposure))


# -------------------------------------------------------------- pixel maps
def abs_error_map(image: ArrayLike, reference: ArrayLike) -> np.ndarray:
    """Absolute error per pixel, for heatmaps.

    Parameters
    ----------
    image, reference : numpy.ndarray
        (H, W, 3) linear RGB, finite.

    Returns
    -------
    numpy.ndarray
        (H, W), ``mean_c |a - b|`` in image units, in [0, inf).
    """
    a, b = _pair(image, reference)
    return np.abs(a - b).mean(axis=2)


def squared_error_map(image: ArrayLike, reference: ArrayLike) -> np.ndarray:
    """Squared error per pixel (the pixel map of RMSE).

    Parameters
    ----------
    image, reference : numpy.ndarray
        (H, W, 3) linear RGB, finite.

    Returns
    -------
    numpy.ndarray
        (H, W), ``mean_c (a - b)^2`` in squared image units, in [0, inf).
    """
    a, b = _pair(image, reference)
    return np.square(a - b).mean(axis=2)


def rel_squared_error_map(image: ArrayLike, reference: ArrayLike,
                          eps: float = RELMSE_EPS) -> np.ndarray:
    """Relative squared error per pixel (the pixel map of relMSE), for heatmaps.

    Parameters
    ----------
    image, reference : numpy.ndarray
        (H, W, 3) linear RGB, finite.
    eps : float
        Added to the squared reference; default :data:`RELMSE_EPS` = 1e-2.

    Returns
    -------
    numpy.ndarray
        (H, W), ``mean_c (a - b)^2 / (b^2 + eps)``, dimensionless, in [0, inf).
    """
    a, b = _pair(image, reference)
    return (np.square(a - b) / (np.square(b) + eps)).mean(axis=2)


def smape_map(image: ArrayLike, reference: ArrayLike, eps: float = SMAPE_EPS) -> np.ndarray:
    """Symmetric absolute percentage error per pixel (the pixel map of SMAPE).

    Parameters
    ----------
    image, reference : numpy.ndarray
        (H, W, 3) linear RGB, finite.
    eps : float
        Added to the denominator; default :data:`SMAPE_EPS` = 1e-2.

    Returns
    -------
    numpy.ndarray
        (H, W), ``mean_c 2 |a - b| / (|a| + |b| + eps)``, dimensionless, in [0, 2).
    """
    a, b = _pair(image, reference)
    return (2.0 * np.abs(a - b) / (np.abs(a) + np.abs(b) + eps)).mean(axis=2)


def tonemapped_squared_error_map(image: ArrayLike, reference: ArrayLike,
                                 exposure: float = DEFAULT_EXPOSURE) -> np.ndarray:
    """Squared error of the tone-mapped images per pixel (the pixel map of PSNR).

    Parameters
    ----------
    image, reference : numpy.ndarray
        (H, W, 3) linear RGB, finite.
    exposure : float
        Exposure of the tone map :func:`tonemap`, in stops.

    Returns
    -------
    numpy.ndarray
        (H, W), ``mean_c (T(a) - T(b))^2``, in [0, 1].
    """
    a, b = _pair(image, reference)
    return np.square(tonemap(a, exposure) - tonemap(b, exposure)).mean(axis=2)


def _flip_inputs(a: np.ndarray, b: np.ndarray,
                 ppd: float | None) -> tuple[np.ndarray, np.ndarray, dict]:
    test = np.ascontiguousarray(np.maximum(a, 0.0), dtype=np.float32)
    ref = np.ascontiguousarray(np.maximum(b, 0.0), dtype=np.float32)
    parameters: dict = {}
    if ppd is not None:
        # FLIP itself ends the process on a bad value: check it here
        if not (isinstance(ppd, (int, float, np.number)) and np.isfinite(ppd) and ppd > 0):
            raise InputError(f"flip: pixels per degree must be a positive number, got {ppd!r}")
        parameters["ppd"] = float(ppd)
    # FLIP derives its exposure range from the reference's luminance, from
    # log2(x / max) to log2(x / max(median, FLT_EPSILON)), and ends the process when
    # the first exceeds the second (a maximum below FLT_EPSILON): give it one there.
    luminance = ref @ np.array([0.2126, 0.7152, 0.0722], dtype=np.float32)
    if not luminance.max() >= FLIP_BLACK:
        parameters.update(startExposure=0.0, stopExposure=0.0)
    return test, ref, parameters


def _flip_evaluator():
    """The ``flip_evaluator`` module, its OpenMP runtime (loaded with it, which reads the
    variable then) told to let waiting threads sleep, not spin, unless the user chose."""
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    import flip_evaluator

    return flip_evaluator


def flip_map(image: ArrayLike, reference: ArrayLike, ppd: float | None = FLIP_PPD) -> np.ndarray:
    """HDR-FLIP error map (NVIDIA FLIP, package ``flip-evaluator``).

    Parameters
    ----------
    image, reference : numpy.ndarray
        (H, W, 3) linear RGB, finite; negative values are clamped to 0.
    ppd : float, optional
        Pixels per degree of visual angle; default FLIP's own (about 67.02).

    Returns
    -------
    numpy.ndarray
        (H, W), the FLIP error of each pixel, in [0, 1]: ``flip_evaluator.evaluate(
        reference, image, 'HDR', applyMagma=False)``, with FLIP's exposure range from the
        reference (or [0, 0] for a reference whose luminance stays below 1e-6).
    """
    a, b = _pair(image, reference)
    test, ref, parameters = _flip_inputs(a, b, ppd)
    error, _, _ = _flip_evaluator().evaluate(ref, test, "HDR", applyMagma=False,
                                          computeMeanError=False, parameters=parameters)
    return np.asarray(error, dtype=np.float64).reshape(a.shape[:2])


def ciede2000_map(image: ArrayLike, reference: ArrayLike,
                  exposure: float = DEFAULT_EXPOSURE) -> np.ndarray:
    """CIEDE2000 colour difference per pixel of the tone-mapped images.

    Parameters
    ----------
    image, reference : numpy.ndarray
        (H, W, 3) linear RGB (sRGB primaries), finite.
    exposure : float
        Exposure of the display image :func:`display_linear`, in stops.

    Returns
    -------
    numpy.ndarray
        (H, W), ``dE00(Lab(D(a)), Lab(D(b)))`` in [0, ~100+), where ``Lab`` is
        colour-science's ``XYZ_to_Lab(RGB_to_XYZ(D, 'sRGB'), D65)`` (no sRGB
        decoding: ``D`` is linear) and ``dE00`` is ``colour.delta_E(..., method='CIE
        2000')``, both computed in numpy (:func:`_delta_e00`).
    """
    a, b = _pair(image, reference)
    return _delta_e00(display_linear(a, exposure), display_linear(b, exposure))


#: sRGB (IEC 61966-2-1) linear RGB -> CIE XYZ, the standard's four-digit matrix (colour-science's
#: ``RGB_COLOURSPACES['sRGB'].matrix_RGB_to_XYZ``), and its D65 white point (CIE 1931 2 degree xy).
SRGB_TO_XYZ = np.array([[0.4124, 0.3576, 0.1805], [0.2126, 0.7152, 0.0722], [0.0193, 0.1192, 0.9505]])
D65_XY = (0.3127, 0.3290)


def _lab(display: np.ndarray) -> np.ndarray:
    """(..., 3) display-linear sRGB -> CIE 1976 L*a*b* with the D65 white (CIE 15:2004:
    ``f(t) = t^(1/3)`` above ``(6/29)^3``, else ``t (29/6)^2 / 3 + 4/29``)."""
    x, y = D65_XY
    white = np.array([x / y, 1.0, (1.0 - x - y) / y])
    t = (np.asarray(display, dtype=np.float64) @ SRGB_TO_XYZ.T) / white
    f = np.where(t > (6.0 / 29.0) ** 3, np.cbrt(t), t * (841.0 / 108.0) + 16.0 / 116.0)
    return np.stack([116.0 * f[..., 1] - 16.0, 500.0 * (f[..., 0] - f[..., 1]), 200.0 * (f[..., 1] - f[..., 2])],
                    axis=-1)


def _hue_terms(h1: np.ndarray, h2: np.ndarray, chroma_product: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """CIEDE2000's hue difference dh' and mean hue h' (degrees) of hues in [0, 360), the
    shorter way round (Sharma, Wu and Dalal 2005, eqs. 10 and 14); 0 and h1 + h2 where a
    chroma is 0."""
    d = h2 - h1
    dh = np.where(d > 180.0, d - 360.0, np.where(d < -180.0, d + 360.0, d))
    total = h1 + h2
    mean = np.where(np.abs(d) <= 180.0, 0.5 * total,
                    np.where(total < 360.0, 0.5 * (total + 360.0), 0.5 * (total - 360.0)))
    zero = chroma_product == 0.0
    return np.where(zero, 0.0, dh), np.where(zero, total, mean)


def _delta_e00(display_a: np.ndarray, display_b: np.ndarray) -> np.ndarray:
    """CIEDE2000 (kL = kC = kH = 1; Sharma, Wu and Dalal 2005, eqs. 1-22) between the
    L*a*b* of two display images: (...,) float64, equal to colour-science's
    ``delta_E(..., method='CIE 2000')`` to rounding (tests/test_metrics.py 9)."""
    (l1, a1, b1), (l2, a2, b2) = (np.moveaxis(_lab(d), -1, 0) for d in (display_a, display_b))
    c7 = (0.5 * (np.hypot(a1, b1) + np.hypot(a2, b2))) ** 7
    g = 0.5 * (1.0 - np.sqrt(c7 / (c7 + 25.0 ** 7)))
    a1, a2 = (1.0 + g) * a1, (1.0 + g) * a2
    c1, c2 = np.hypot(a1, b1), np.hypot(a2, b2)
    h1, h2 = (np.degrees(np.arctan2(b, a)) % 360.0 for a, b in ((a1, b1), (a2, b2)))
    dh, h = _hue_terms(h1, h2, c1 * c2)
    dl, dc = l2 - l1, c2 - c1
    d_big_h = 2.0 * np.sqrt(c1 * c2) * np.sin(np.radians(0.5 * dh))
    lm, cm = 0.5 * (l1 + l2), 0.5 * (c1 + c2)
    t = (1.0 - 0.17 * np.cos(np.radians(h - 30.0)) + 0.24 * np.cos(np.radians(2.0 * h))
         + 0.32 * np.cos(np.radians(3.0 * h + 6.0)) - 0.20 * np.cos(np.radians(4.0 * h - 63.0)))
    dtheta = 30.0 * np.exp(-(((h - 275.0) / 25.0) ** 2))
    rc = 2.0 * np.sqrt(cm ** 7 / (cm ** 7 + 25.0 ** 7))
    sl = 1.0 + 0.015 * (lm - 50.0) ** 2 / np.sqrt(20.0 + (lm - 50.0) ** 2)
    sc, sh = 1.0 + 0.045 * cm, 1.0 + 0.015 * cm * t
    rt = -np.sin(np.radians(2.0 * dtheta)) * rc
    terms = (dl / sl) ** 2 + (dc / sc) ** 2 + (d_big_h / sh) ** 2 + rt * (dc / sc) * (d_big_h / sh)
    return np.sqrt(np.maximum(terms, 0.0))


# -------------------------------------------------------------- reductions
def _mean(values: np.ndarray) -> float:
    return float(np.mean(values)) if values.size else float("nan")


def _root_mean(values: np.ndarray) -> float:
    return float(np.sqrt(np.mean(values))) if values.size else float("nan")


def _psnr_of_mse(values: np.ndarray) -> float:
    if not values.size:
        return float("nan")
    mse = float(np.mean(values))
    return float("inf") if mse == 0.0 else float(10.0 * np.log10(1.0 / mse))


def _p95(values: np.ndarray) -> float:
    return float(np.percentile(values, 95.0)) if values.size else float("nan")


def _max(values: np.ndarray) -> float:
    return float(np.max(values)) if values.size else float("nan")


# ---------------------------------------------------------------- registry
#: The keyword options a metric may take: (type, meaning) for its docstring.
OPTIONS = {
    "exposure": ("float", "Exposure ``E`` of the tone map, in stops (default 0)."),
    "ppd": ("float, optional", "Pixels per degree of visual angle; default FLIP's own (about 67.02)."),
}


@dataclass(frozen=True)
class Metric:
    """A registered metric: everything about it, in one place.

    Attributes
    ----------
    name : str
        Registry name (CLI, report columns) and the name of its function here.
    pixel_map : callable
        ``pixel_map(image, reference, **options) -> (H, W)`` array whose reduction is
        the metric.
    reduce : callable
        Reduction of the pixel map's selected values (a 1-D array) to the metric.
    description : str
        One line, for tables and ``--help``.
    unit : str
        Unit of the value (``'1'``: dimensionless).
    definition : str
        The formula, in the notation of the module docstring.
    value_range : str
        Where the value lies (and what it is for identical images).
    better : str
        ``'lower'`` or ``'higher'``.
    options : tuple of str
        Keyword options the metric takes (of :data:`OPTIONS`).
    function : callable
        ``function(image, reference, *options) -> float``, made from the entry (the
        module attribute ``name``).
    """

    name: str
    pixel_map: Callable[..., np.ndarray]
    reduce: Callable[[np.ndarray], float]
    description: str
    unit: str
    definition: str
    value_range: str
    better: str = "lower"
    options: tuple[str, ...] = ()
    function: Callable[..., float] = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        object.__setattr__(self, "function", _metric_function(self))

    @property
    def is_pixel_mean(self) -> bool:
        """Whether the metric is the plain mean of its pixel map (so that a mean over
        pairs of images is the mean of one map over the pairs and the pixels)."""
        return self.reduce is _mean

    def __call__(self, image: ArrayLike, reference: ArrayLike, mask: ArrayLike | None = None,
                 **options) -> float:
        """The metric of ``image`` against ``reference``, over the pixels of ``mask``
        (all pixels when None; NaN when the mask selects none)."""
        _check_options(options)
        values = self.pixel_map(image, reference, **self._options(options))
        if mask is not None:
            values = values[_mask(mask, values.shape)]
        return self.reduce(np.ravel(values))

    def _options(self, options: Mapping) -> dict:
        return {k: v for k, v in options.items() if k in self.options}


def _metric_function(metric: Metric) -> Callable[..., float]:
    """The function of a metric entry: its pixel map's signature cut to the image, the
    reference and the metric's options; its reduction of the pixel map; a numpydoc
    docstring made from the entry."""
    full = inspect.signature(metric.pixel_map)
    kept = [p for name, p in full.parameters.items()
            if name in ("image", "reference") or name in metric.options]
    signature = full.replace(parameters=kept, return_annotation="float")

    def function(*args, **kwargs) -> float:
        bound = signature.bind(*args, **kwargs)
        return metric.reduce(np.ravel(metric.pixel_map(*bound.args, **bound.kwargs)))

    options = "".join(f"{name} : {OPTIONS[name][0]}\n    {OPTIONS[name][1]}\n" for name in metric.options)
    function.__name__ = function.__qualname__ = metric.name
    function.__module__ = __name__
    function.__signature__ = signature
    function.__doc__ = (f"{metric.description[0].upper()}{metric.description[1:]} "
                        f"(unit: {metric.unit}; {metric.better} is better).\n\n"
                        "Parameters\n----------\nimage, reference : numpy.ndarray\n"
                        f"    (H, W, 3) linear RGB, finite.\n{options}\n"
                        f"Returns\n-------\nfloat\n    ``{metric.definition}``, {metric.value_range}.\n")
    return function


#: The metrics, by name, in the order of the report's columns.
METRICS: dict[str, Metric] = {m.name: m for m in (
    Metric("rmse", squared_error_map, _root_mean,
           "root mean squared error of the linear images", "image units",
           "sqrt( (1 / 3N) sum_{p,c} (a - b)^2 )", "in [0, inf); 0 for identical images"),
    Metric("relmse", rel_squared_error_map, _mean,
           "mean of (a - b)^2 / (b^2 + 1e-2), relative squared error", "1",
           "(1 / 3N) sum_{p,c} (a - b)^2 / (b^2 + 1e-2)",
           "in [0, inf); not symmetric in its arguments (b is the reference)"),
    Metric("smape", smape_map, _mean,
           "mean of 2|a - b| / (|a| + |b| + 1e-2), symmetric relative error", "1",
           "(1 / 3N) sum_{p,c} 2 |a - b| / (|a| + |b| + 1e-2)", "in [0, 2)"),
    Metric("psnr", tonemapped_squared_error_map, _psnr_of_mse,
           "PSNR of the tone-mapped images, sRGB(clip(2^E x)), peak 1", "dB",
           "10 log10( 1 / ((1 / 3N) sum_{p,c} (T(a) - T(b))^2) )",
           "in [0, inf]; +inf for images identical after tone mapping",
           better="higher", options=("exposure",)),
    Metric("flip", flip_map, _mean,
           "mean HDR-FLIP error (NVIDIA FLIP, 67 pixels per degree)", "1",
           "(1 / N) sum_p FLIP(b, a)[p]", "in [0, 1]; 0 for identical images", options=("ppd",)),
    Metric("ciede2000_mean", ciede2000_map, _mean,
           "mean CIEDE2000 difference of the tone-mapped images", "dE00",
           "(1 / N) sum_p dE00(Lab(D(a)), Lab(D(b)))[p]", "in [0, ~100+)", options=("exposure",)),
    Metric("ciede2000_p95", ciede2000_map, _p95,
           "95th percentile of the CIEDE2000 difference", "dE00",
           "numpy.percentile(dE00(Lab(D(a)), Lab(D(b))), 95)",
           "in [0, ~100+) (linear interpolation between the order statistics)", options=("exposure",)),
    Metric("ciede2000_max", ciede2000_map, _max,
           "largest CIEDE2000 difference", "dE00",
           "max_p dE00(Lab(D(a)), Lab(D(b)))[p]", "in [0, ~100+)", options=("exposure",)),
)}
# the per-metric functions (rmse(image, reference), ...), made by their entries
globals().update({name: m.function for name, m in METRICS.items()})


def _definitions_table() -> str:
    """The table of :data:`METRICS` for the module docstring (reStructuredText)."""
    rows = [(f"``{m.name}``", m.definition, m.unit) for m in METRICS.values()]
    widths = [max(len(r[k]) for r in rows + [("name", "definition", "unit")]) for k in range(3)]
    rule = "  ".join("=" * w for w in widths)
    cells = [("name", "definition", "unit")] + rows
    lines = ["  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in cells]
    return "\n".join([rule, lines[0], rule, *lines[1:], rule, ""])


__doc__ += _definitions_table()

__all__ = ["RELMSE_EPS", "SMAPE_EPS", "DEFAULT_EXPOSURE", "FLIP_PPD", "FLIP_BLACK", "OPTIONS",
           "Metric", "METRICS", "as_image", "display_linear", "tonemap", "abs_error_map",
           "squared_error_map", "rel_squared_error_map", "smape_map", "tonemapped_squared_error_map",
           "flip_map", "ciede2000_map", *METRICS, "get_metric", "masked", "compute_metrics",
           "noise_floor"]


def _check_options(options: Mapping) -> None:
    known = {o for m in METRICS.values() for o in m.options}
    unknown = set(options) - known
    if unknown:
        raise InputError(f"unknown metric option(s) {', '.join(sorted(unknown))}; "
                         f"known: {', '.join(sorted(known))}")


def get_metric(metric: Union[str, Metric, Callable]) -> Metric:
    """The registered :class:`Metric` for a name, a Metric, or one of this module's
    metric functions (e.g. :func:`rmse`).

    Raises
    ------
    InputError
        An unknown name or function.
    """
    if isinstance(metric, Metric):
        return metric
    if isinstance(metric, str):
        try:
            return METRICS[metric]
        except KeyError:
            raise InputError(unknown_choice("metric", metric, METRICS)) from None
    for m in METRICS.values():
        if m.function is metric:
            return m
    raise InputError(f"{metric!r} is not a registered metric; choose from {', '.join(METRICS)}")


def masked(metric: Union[str, Metric, Callable], mask: ArrayLike) -> Callable[..., float]:
    """The metric restricted to the pixels of a mask.

    For "the error in the pixels whose reflected directions lie near a seam": the
    metric's pixel map is computed on the whole image (FLIP needs the neighbourhood)
    and reduced over the pixels where ``mask`` is True only.

    Parameters
    ----------
    metric : str, Metric or metric function
        Which metric (see :data:`METRICS`).
    mask : numpy.ndarray of bool
        (H, W), True for the pixels to count.

    Returns
    -------
    callable
        ``f(image, reference, **options) -> float``; NaN when the mask selects no pixel.
    """
    m = get_metric(metric)
    mask = np.asarray(mask)
    if mask.dtype != np.bool_ or mask.ndim != 2:
        raise InputError(f"mask: expected a boolean (H, W) array, got {mask.dtype} {mask.shape}")

    def restricted(image: ArrayLike, reference: ArrayLike, **options) -> float:
        return m(image, reference, mask=mask, **options)

    restricted.__name__ = f"masked_{m.name}"
    restricted.__doc__ = f"{m.name} over the pixels of a mask ({int(mask.sum())} pixels)."
    return restricted


def compute_metrics(image: ArrayLike, reference: ArrayLike,
                    names: Sequence[str] | None = None,
                    masks: Mapping[str, ArrayLike] | None = None,
                    **options) -> dict[str, float]:
    """Several metrics at once, sharing the pixel maps (one FLIP, one CIEDE2000 map).

    Parameters
    ----------
    image, reference : numpy.ndarray
        (H, W, 3) linear RGB, finite.
    names : sequence of str, optional
        Metric names; default all of :data:`METRICS`, in registry order.
    masks : mapping of str to numpy.ndarray of bool, optional
        Named (H, W) masks; for each mask ``k`` and metric ``n`` the result also holds
        ``"n@k"``, the metric over the pixels of that mask (NaN for an empty mask).
    **options
        ``exposure`` (tone map of PSNR and CIEDE2000), ``ppd`` (FLIP).

    Returns
    -------
    dict of str to float
        ``name`` (and ``name@mask``) -> value, in the order asked.
    """
    a, b = _pair(image, reference)
    chosen = [get_metric(n) for n in (list(METRICS) if names is None else names)]
    _check_options(options)
    checked = {k: _mask(v, a.shape[:2]) for k, v in (masks or {}).items()}
    cache: dict = {}
    out: dict[str, float] = {}
    for m in chosen:
        opts = m._options(options)
        key = (m.pixel_map, tuple(sorted(opts.items())))
        if key not in cache:
            cache[key] = m.pixel_map(a, b, **opts)
        values = cache[key]
        out[m.name] = m.reduce(values.ravel())
        for k, mk in checked.items():
            out[f"{m.name}@{k}"] = m.reduce(values[mk])
    return out


def noise_floor(ref_a: ArrayLike, ref_b: ArrayLike, metric: Union[str, Metric, Callable],
                mask: ArrayLike | None = None, **options) -> float:
    """The metric between two independent references: the error of pure noise.

    Parameters
    ----------
    ref_a, ref_b : numpy.ndarray
        (H, W, 3) linear RGB renders of the ground truth with different seeds;
        ``ref_b`` takes the reference's place (it matters for relMSE and FLIP).
    metric : str, Metric or metric function
        Which metric (see :data:`METRICS`).
    mask : numpy.ndarray of bool, optional
        (H, W): the floor of the masked metric.

    Returns
    -------
    float
        ``metric(ref_a, ref_b)``. For all metrics at once use
        ``compute_metrics(ref_a, ref_b)``.
    """
    return get_metric(metric)(ref_a, ref_b, mask=mask, **options)
