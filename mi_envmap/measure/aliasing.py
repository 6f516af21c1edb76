"""Aliasing measures: raster aliasing and temporal flicker.

Pure functions on arrays; the renders they take are made elsewhere (``compare``).
Images are linear RGB float arrays ``(H, W, 3)``; ``N`` is the number of pixels, ``c``
runs over the three channels, and every "RMS" is the root of a mean over pixels and
channels.

**(a) Raster aliasing** (:func:`raster_aliasing`). A render with one sample per pixel
at the pixel centres ``C`` (what a rasterizer computes) against the supersampled
render ``S`` of the same configuration (the pixel's area average)::

    A = sqrt( (1 / 3N) sum_{p,c} (C - S)^2 )          (image units)
    A_rel = A / sqrt( (1 / 3N) sum_{p,c} S^2 )         (dimensionless)
    map[p] = sqrt( (1 / 3) sum_c (C - S)^2 )

Geometric aliasing (silhouettes) is common to every configuration, the ground truth
included; the ground truth's own ``A`` is the baseline to read a configuration's
against.

**(b) Temporal flicker** (:func:`temporal_flicker`). Over ``K >= 2`` frames
``f_0 .. f_{K-1}`` of a slowly rotating environment (all rendered with the same seed,
so that noise does not flicker)::

    F = (1 / (K - 1)) sum_{k=0}^{K-2} sqrt( (1 / 3N) sum_{p,c} (f_{k+1} - f_k)^2 )
    map[p] = sqrt( (1 / 3(K - 1)) sum_k sum_c (f_{k+1} - f_k)^2[p] )

The smooth motion of the reflection changes the frames of the ground truth as well;
:func:`flicker_excess` is the configuration's flicker minus the ground truth's,
``F(config) - F(truth)`` (it can be negative, for a blurrier map than the truth).
:func:`error_flicker` is the flicker of the error
sequence ``e_k = config_k - truth_k``, ``F(e)``: the motion common to both cancels
exactly, a constant bias counts zero, and the result is never negative.

The direction-space error of a map (no rendering, no noise) is
:func:`mi_envmap.measure.directions.direction_error`, a fixed quadrature over the sphere;
:func:`directions_to_latlong_uv` is the orientation of its heatmap.

These functions read single renders, so their figures hold the renders' Monte Carlo
noise as well; ``mi-envmap compare`` removes it as it does for the errors, with squared
biases over independent seed pairs of the same deviations (:func:`frame_steps` for the
flicker; their entries in :data:`mi_envmap.measure.figures.FIGURES`), so that the truth's own
against a second truth is 0 within its interval. Every mistake in the input raises
:class:`~mi_envmap.errors.InputError`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..errors import InputError
from .metrics import as_image

__all__ = [
    "AliasingFigure",
    "FlickerFigure",
    "raster_aliasing",
    "temporal_flicker",
    "flicker_excess",
    "error_flicker",
    "frame_steps",
    "directions_to_latlong_uv",
]

@dataclass(frozen=True)
class AliasingFigure:
    """Raster aliasing of one configuration.

    Attributes
    ----------
    rms : float
        ``A``, image units.
    relative : float
        ``A_rel`` (NaN when the supersampled render is black).
    map : numpy.ndarray
        (H, W) per-pixel RMS over the channels.
    """

    rms: float
    relative: float
    map: np.ndarray


@dataclass(frozen=True)
class FlickerFigure:
    """Temporal flicker of a frame sequence.

    Attributes
    ----------
    value : float
        ``F``, image units.
    per_step : numpy.ndarray
        (K - 1,) ``RMS(f_{k+1} - f_k)`` of each step.
    map : numpy.ndarray
        (H, W) per-pixel RMS over steps and channels.
    """

    value: float
    per_step: np.ndarray
    map: np.ndarray


def _ratio(num: float, den: float) -> float:
    return float(num / den) if den > 0 else float("nan")


# ------------------------------------------------------------ (a) raster
def raster_aliasing(one_spp_centres: np.ndarray, supersampled: np.ndarray) -> AliasingFigure:
    """Raster aliasing: a pixel-centre render against the supersampled one.

    Parameters
    ----------
    one_spp_centres : numpy.ndarray
        (H, W, 3) linear RGB, one sample per pixel at the pixel centres (``C``).
    supersampled : numpy.ndarray
        (H, W, 3) linear RGB, the same configuration at many samples per pixel (``S``).

    Returns
    -------
    AliasingFigure
        ``rms = sqrt(mean_{p,c} (C - S)^2)`` in [0, inf), ``relative = rms /
        sqrt(mean_{p,c} S^2)``, ``map[p] = sqrt(mean_c (C - S)^2)``.
    """
    c = as_image(one_spp_centres, "one-spp render")
    s = as_image(supersampled, "supersampled render")
    if c.shape != s.shape:
        raise InputError(f"one-spp and supersampled renders differ in shape: "
                         f"{c.shape} vs {s.shape}")
    sq = np.square(c - s).mean(axis=2)
    rms = float(np.sqrt(sq.mean()))
    return AliasingFigure(rms=rms, relative=_ratio(rms, float(np.sqrt(np.square(s).mean()))),
                          map=np.sqrt(sq))


# ----------------------------------------------------------- (b) flicker
def _frames(frames: np.ndarray | Sequence[np.ndarray], what: str) -> np.ndarray:
    arr = np.asarray(frames, dtype=np.float64)
    if arr.ndim != 4 or arr.shape[3] != 3:
        raise InputError(f"{what}: expected frames of shape (K, H, W, 3), got {arr.shape}")
    if arr.shape[0] < 2:
        raise InputError(f"{what}: flicker needs at least 2 frames, got {arr.shape[0]}")
    for k in range(arr.shape[0]):
        as_image(arr[k], f"{what}, frame {k}")
    return arr


def _flicker(arr: np.ndarray) -> FlickerFigure:
    step_sq = np.square(np.diff(arr, axis=0)).mean(axis=3)      # (K-1, H, W)
    per_step = np.sqrt(step_sq.mean(axis=(1, 2)))
    return FlickerFigure(value=float(per_step.mean()), per_step=per_step,
                         map=np.sqrt(step_sq.mean(axis=0)))


def temporal_flicker(frames: np.ndarray | Sequence[np.ndarray]) -> FlickerFigure:
    """Frame-to-frame flicker of a sequence.

    Parameters
    ----------
    frames : numpy.ndarray or sequence of numpy.ndarray
        (K, H, W, 3) linear RGB frames ``f_k``, K >= 2.

    Returns
    -------
    FlickerFigure
        ``value = (1 / (K-1)) sum_k sqrt(mean_{p,c} (f_{k+1} - f_k)^2)`` in [0, inf),
        0 for a static sequence; ``per_step`` the K - 1 terms; ``map[p] =
        sqrt(mean_{k,c} (f_{k+1} - f_k)^2[p])``.
    """
    return _flicker(_frames(frames, "frames"))


def _pair_frames(config, truth) -> tuple[np.ndarray, np.ndarray]:
    c = _frames(config, "configuration frames")
    t = _frames(truth, "ground-truth frames")
    if c.shape != t.shape:
        raise InputError(f"configuration and ground-truth frames differ in shape: "
                         f"{c.shape} vs {t.shape}")
    return c, t


def flicker_excess(config_frames: np.ndarray | Sequence[np.ndarray],
                   truth_frames: np.ndarray | Sequence[np.ndarray]) -> float:
    """The configuration's flicker minus the ground truth's.

    Parameters
    ----------
    config_frames, truth_frames : numpy.ndarray
        (K, H, W, 3) each, the same K frames of the same rotation.

    Returns
    -------
    float
        ``F(config) - F(truth)`` in image units, in (-inf, inf): > 0 where the
        configuration flickers more than the truth.
    """
    c, t = _pair_frames(config_frames, truth_frames)
    return _flicker(c).value - _flicker(t).value


def error_flicker(config_frames: np.ndarray | Sequence[np.ndarray],
                  truth_frames: np.ndarray | Sequence[np.ndarray]) -> FlickerFigure:
    """Flicker of the error sequence: how much the error changes from frame to frame.

    Parameters
    ----------
    config_frames, truth_frames : numpy.ndarray
        (K, H, W, 3) each, the same K frames of the same rotation.

    Returns
    -------
    FlickerFigure
        :func:`temporal_flicker` of ``e_k = config_k - truth_k``: ``value = (1 / (K-1))
        sum_k sqrt(mean_{p,c} (e_{k+1} - e_k)^2)`` in [0, inf); 0 for a constant error.
    """
    c, t = _pair_frames(config_frames, truth_frames)
    return _flicker(c - t)


def frame_steps(frames) -> np.ndarray:
    """Each seed pair's frame-to-frame steps, stacked as rows of one image, for a squared
    bias over the pairs (:func:`mi_envmap.measure.stats.squared_bias` of a configuration's steps
    against the truth's: the error flicker without the noise).

    Parameters
    ----------
    frames : numpy.ndarray
        (K, F, H, W, 3) F >= 2 frames of each of K seed pairs.

    Returns
    -------
    numpy.ndarray
        (K, (F - 1) H, W, 3): pair k's ``f_{j+1} - f_j`` for j = 0 .. F-2, one above the other.
    """
    arr = np.asarray(frames, dtype=np.float64)
    if arr.ndim != 5 or arr.shape[1] < 2:
        raise InputError(f"frames: expected (K, F >= 2, H, W, C) frames of K seed pairs, got {arr.shape}")
    steps = np.diff(arr, axis=1)
    return steps.reshape(arr.shape[0], -1, *arr.shape[3:])


# ------------------------------------------------------------ directions
def directions_to_latlong_uv(directions: np.ndarray) -> np.ndarray:
    """Unit directions -> lat-long (u, v) in Mitsuba's ``envmap`` convention.

    Parameters
    ----------
    directions : numpy.ndarray
        (n, 3) unit vectors, +Y up.

    Returns
    -------
    numpy.ndarray
        (n, 2): ``u = atan2(x, -z) / 2 pi mod 1`` in [0, 1), ``v = theta / pi`` in
        [0, 1] with ``theta`` the angle from +Y.
    """
    d = np.asarray(directions, dtype=np.float64)
    u = np.arctan2(d[:, 0], -d[:, 2]) / (2.0 * np.pi)
    u = u - np.floor(u)
    v = np.arctan2(np.hypot(d[:, 0], d[:, 2]), d[:, 1]) / np.pi
    return np.stack([u, v], axis=1)
