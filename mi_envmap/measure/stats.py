"""Errors smaller than the noise: estimates over K seed pairs, their intervals, rankings with ties.

The working note ``/work/shared/measurement.md`` sets out the statistics; this module
is its implementation, numpy only, whole-array. Notation: K *seed pairs* k = 0 .. K-1,
each a configuration render ``c_k`` and a ground-truth render ``g_k`` made with the same
seed (common random numbers), arrays of shape (K, H, W, C); per pixel p and channel
``d_k = c_k - g_k = b + n_k``, the configuration's bias ``b`` plus noise ``n_k`` of mean 0,
independent across pairs. Means over channels are taken per pixel, then over pixels
(or over the pixels of a mask).

**Estimators** (each returns a :class:`Summary`, a few numbers per configuration from
which every interval and every paired comparison below is computed):

* :func:`squared_bias` ``S = mean_p mean_c mean_{k<l} d_k d_l``: unbiased for
  ``mean_p mean_c b^2``, since ``E[d_k d_l] = b^2`` for independent pairs (the noise
  cancels in expectation). It is negative when the bias is far below the noise.
* :func:`relative_squared_bias` ``S_rel = mean_p mean_c mean_{k<l, m not in {k, l}}
  d_k d_l / (g_m^2 + eps)``: the relMSE analogue, whose denominator comes from a pair
  not in the product, so that it is unbiased for ``mean_p mean_c b^2 E[1 / (g^2 + eps)]``.
* :func:`pair_mean` ``mean_k mean_p m_k(p)`` for any per-pixel metric map ``m_k`` of
  pair k (relMSE, FLIP, CIEDE2000, or the plain squared error): *not* unbiased for the
  configuration's error (the noise of each pair enters it), only a seed-averaged value.
* :func:`pair_values` ``mean_k v_k`` for a figure that is one number per pair (a
  percentile, an aliasing figure): not unbiased either; it has no pixel map, so only
  the jackknife applies (which is then the classical t interval of the K values).
* :func:`noise_floor`: the same on two sets of ground truths with different seeds.

**Intervals** (:func:`interval`): ``value +- q se`` with ``q`` Student's t quantile, so
that intervals and the p-values of paired tests agree and Holm's correction applies:

* ``"jackknife"`` (the default) over seed pairs: leave each pair out in turn; standard
  error ``sqrt((K-1)/K sum_j (S_-j - mean S_-j)^2)``, K - 1 degrees of freedom. It
  measures what the answer is uncertain about, the seeds, with the image and its pixels
  held fixed; it needs no model of how neighbouring pixels correlate (a reflected sun,
  a captured map shared by many pixels); and it works for a mask of a few pixels. For
  these U-statistics its variance errs on the large side (Efron-Stein): about right
  where the bias dominates the noise, up to ``2 (K-1) / (K-2)`` times too large (3 at
  K = 4) where the noise dominates, so the interval is conservative there (measured
  coverage 98-99 % for a nominal 95 %). It needs K >= 3 (K >= 4 for ``S_rel``).
* ``"bootstrap"`` over blocks of ``block x block`` pixels (default 8): resample the n
  blocks that hold masked pixels with replacement (``resamples`` times, numpy's
  generator seeded with ``seed``: reproducible); standard error of the resampled
  estimates times ``sqrt(n / (n - 1))``, n - 1 degrees of freedom (for equal blocks:
  the t interval of the block means). It treats the pixels as a sample of blocks, so its
  spread also holds the spatial variation of the bias itself, which is not uncertainty
  about this image: too wide where the error concentrates (a sun), useless for a mask
  of one or two blocks, and too narrow where noise is correlated beyond a block. Use it
  where K is too small for the jackknife.

**Readings.** :func:`rms_reading` maps an estimate of a squared error and its interval
through ``sqrt(max(S, 0))`` (monotone, so the interval maps to the interval; a negative
estimate is no negative error: it reads as its upper bound, "< sqrt(high), below the
noise", and the signed ``S`` is kept beside it for averaging); :func:`clamped_reading`
is the same without the root.

**Verdicts** (:func:`verdict`), three, not two: *resolved* (an unbiased interval that
excludes 0; a pair mean above its noise floor's interval), *indistinguishable from the
truth* (an unbiased interval whose upper end lies below a stated threshold, such as
(1 % of the truth's RMS)^2), *unresolved* (neither: the interval is merely wide, with
the factor of seed pairs x spp that would at least be needed to resolve it).

**Rankings** (:func:`compare`, :func:`rank`): configurations measured on the same seed
pairs (and the same mask) are compared through the difference of their estimates,
whose replicates are the differences of theirs (the jackknife and bootstrap are linear
in the pixel maps), so the noise common to both cancels. ``A < B`` is stated only where
the difference is significant after Holm's correction over the comparisons made; a
configuration indistinguishable from the truth (its verdict) is not ranked; an
unresolved one is ranked by its paired differences like the others.
:func:`kendall_tau` (tau-b, ties allowed) measures how far two rankings agree.

Every mistake in the input raises :class:`~mi_envmap.errors.InputError`.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass
from statistics import NormalDist
from typing import Callable, Mapping, Sequence

import numpy as np

from ..errors import InputError, unknown_choice
from .metrics import RELMSE_EPS

__all__ = [
    "METHODS",
    "DEFAULT_METHOD",
    "DEFAULT_LEVEL",
    "DEFAULT_BLOCK",
    "DEFAULT_RESAMPLES",
    "Summary",
    "Estimate",
    "NoiseFloor",
    "Comparison",
    "RankGroup",
    "Ranking",
    "squared_bias_map",
    "relative_squared_bias_map",
    "squared_bias",
    "relative_squared_bias",
    "pair_mean",
    "pair_values",
    "noise_floor",
    "difference",
    "interval",
    "clamped_reading",
    "rms_reading",
    "mapped_reading",
    "Verdict",
    "verdict",
    "compare",
    "holm",
    "rank",
    "kendall_tau",
    "ranking_tau",
    "student_t_cdf",
    "student_t_quantile",
]

#: Interval methods, the default first.
METHODS = ("jackknife", "bootstrap")
DEFAULT_METHOD = "jackknife"
#: Confidence level of every interval unless one is given.
DEFAULT_LEVEL = 0.95
#: Edge in pixels of the blocks the bootstrap resamples.
DEFAULT_BLOCK = 8
#: Bootstrap resamples (the standard error's own relative error is ~ 1 / sqrt(2 R): 1.6 %).
DEFAULT_RESAMPLES = 2000


# ------------------------------------------------------------------ results
@dataclass(frozen=True, eq=False)  # arrays: no element-wise ==
class Summary:
    """What an estimator keeps of one configuration's K seed pairs: its value and the
    replicates that intervals and paired comparisons are computed from.

    Attributes
    ----------
    kind : str
        ``'squared_bias'``, ``'relative_squared_bias'``, ``'pair_mean'``,
        ``'pair_values'`` or ``'difference'`` (of two summaries).
    value : float
        The estimate over all pairs and the pixels of the mask.
    leave_one_out : numpy.ndarray
        (K,) the estimate without pair j, or (0,) where K is too small for it.
    block_sums : numpy.ndarray
        (B,) sum of the pixel map over the masked pixels of each block (row-major
        blocks of ``block x block`` pixels); (0,) for :func:`pair_values`.
    block_counts : numpy.ndarray
        (B,) masked pixels in each block; (0,) for :func:`pair_values`.
    pairs : int
        K.
    unbiased : bool
        Whether ``value`` is unbiased for a quantity that is 0 for the truth itself
        (squared biases and their differences), so that an interval holding 0 means
        "indistinguishable from the truth".
    mask_digest : str
        Fingerprint of the pixel mask (summaries compared must share it).
    """

    kind: str
    value: float
    leave_one_out: np.ndarray
    block_sums: np.ndarray
    block_counts: np.ndarray
    pairs: int
    unbiased: bool
    mask_digest: str

    def to_dict(self) -> dict:
        """JSON-ready form (lists for arrays); :meth:`from_dict` reads it back."""
        return {"kind": self.kind, "value": self.value, "leave_one_out": self.leave_one_out.tolist(),
                "block_sums": self.block_sums.tolist(), "block_counts": self.block_counts.tolist(),
                "pairs": self.pairs, "unbiased": self.unbiased, "mask_digest": self.mask_digest}

    @classmethod
    def from_dict(cls, data: Mapping) -> "Summary":
        return cls(kind=str(data["kind"]), value=float(data["value"]),
                   leave_one_out=np.asarray(data["leave_one_out"], dtype=np.float64),
                   block_sums=np.asarray(data["block_sums"], dtype=np.float64),
                   block_counts=np.asarray(data["block_counts"], dtype=np.int64),
                   pairs=int(data["pairs"]), unbiased=bool(data["unbiased"]),
                   mask_digest=str(data["mask_digest"]))


@dataclass(frozen=True)
class Estimate:
    """A value with its confidence interval.

    Attributes
    ----------
    value, low, high : float
        The estimate and its interval (``low <= value <= high``).
    standard_error : float
        Of ``value`` (NaN after :func:`rms_reading`, which is not linear).
    level : float
        Confidence level in (0, 1).
    method : str
        One of :data:`METHODS`.
    """

    value: float
    low: float
    high: float
    standard_error: float
    level: float
    method: str

    def includes(self, x: float) -> bool:
        return self.low <= x <= self.high

    def to_dict(self) -> dict:
        return {"value": self.value, "low": self.low, "high": self.high,
                "standard_error": self.standard_error, "level": self.level, "method": self.method}


@dataclass(frozen=True)
class NoiseFloor:
    """What pure Monte Carlo noise reads as, from ground truths with different seeds.

    Attributes
    ----------
    squared_bias : Summary
        :func:`squared_bias` of the truth differences: its expectation is 0, its
        interval the smallest squared bias these renders can resolve without common
        random numbers.
    noise : Summary
        :func:`pair_mean` of their plain squared error ``mean_c (a_k - b_k)^2``: twice
        the per-pixel noise variance of one render, what the plain MSE of a perfect
        configuration rendered with other seeds would read.
    """

    squared_bias: Summary
    noise: Summary


@dataclass(frozen=True)
class Comparison:
    """A paired comparison of two configurations on the same seed pairs.

    Attributes
    ----------
    a, b : str
        The configurations' names.
    difference : Estimate
        Of ``estimate(a) - estimate(b)``, with its (unadjusted) interval.
    p_value : float
        Two-sided p-value of "no difference", in [0, 1].
    p_holm : float
        ``p_value`` after Holm's correction over the comparisons of one ranking (equal
        to ``p_value`` for a lone comparison).
    significant : bool
        ``p_holm <= 1 - level``: ``a < b`` if the difference is negative, ``a > b`` if positive.
    """

    a: str
    b: str
    difference: Estimate
    p_value: float
    p_holm: float
    significant: bool

    def to_dict(self) -> dict:
        return {"a": self.a, "b": self.b, "difference": self.difference.to_dict(),
                "p_value": self.p_value, "p_holm": self.p_holm, "significant": self.significant}


@dataclass(frozen=True)
class RankGroup:
    """Configurations that the data do not order among themselves.

    Attributes
    ----------
    members : tuple of str
        In ascending order of their estimates (the order means nothing more).
    indistinguishable : bool
        True for the group of configurations indistinguishable from the truth (first,
        and not ranked).
    reason : str
        Why these are together and why the group stands where it does.
    """

    members: tuple[str, ...]
    indistinguishable: bool
    reason: str

    def to_dict(self) -> dict:
        return {"members": list(self.members), "indistinguishable": self.indistinguishable,
                "reason": self.reason}


@dataclass(frozen=True)
class Ranking:
    """Configurations in ordered groups of ties, lowest (best) estimate first.

    Attributes
    ----------
    groups : tuple of RankGroup
        The indistinguishable-from-the-truth group first (when there is one), then
        the ranked groups: every member of a later ranked group is significantly
        above every member of each earlier ranked group.
    estimates : dict of str to Estimate
        Every configuration's estimate and interval.
    comparisons : tuple of Comparison
        The paired comparisons the ranked groups rest on (all pairs of ranked
        configurations), Holm-corrected together.
    level : float
    method : str
    verdicts : dict of str to Verdict
        Every configuration's (:func:`verdict`).
    """

    groups: tuple[RankGroup, ...]
    estimates: dict
    comparisons: tuple[Comparison, ...]
    level: float
    method: str
    verdicts: dict

    def positions(self) -> dict[str, int]:
        """Name -> index of its group (0 first); tied configurations share it."""
        return {name: g for g, group in enumerate(self.groups) for name in group.members}

    def text(self) -> str:
        """One line: ``'{a, b} ~ truth | c < d ~ e'`` ('~' a tie, '<' significant)."""
        parts, ranked = [], []
        for group in self.groups:
            if group.indistinguishable:
                parts.append("{" + ", ".join(group.members) + "} ~ truth")
            else:
                ranked.append(" ~ ".join(group.members))
        if ranked:
            parts.append(" < ".join(ranked))
        return " | ".join(parts)

    def to_dict(self) -> dict:
        return {"text": self.text(), "level": self.level, "method": self.method,
                "groups": [g.to_dict() for g in self.groups],
                "estimates": {k: v.to_dict() for k, v in self.estimates.items()},
                "comparisons": [c.to_dict() for c in self.comparisons],
                "verdicts": {k: v.to_dict() for k, v in self.verdicts.items()}}


# ------------------------------------------------------------------- inputs
def _stack(x, what: str) -> np.ndarray:
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim != 4 or 0 in arr.shape:
        raise InputError(f"{what}: expected K renders of shape (K, H, W, C), got {arr.shape}")
    if not np.isfinite(arr).all():
        raise InputError(f"{what}: {int((~np.isfinite(arr)).sum())} value(s) are NaN or infinite")
    return arr


def _differences(config, truth, minimum: int) -> np.ndarray:
    c = _stack(config, "configuration renders")
    g = _stack(truth, "ground-truth renders")
    if c.shape != g.shape:
        raise InputError(f"configuration and ground-truth renders differ in shape: {c.shape} vs {g.shape}")
    if c.shape[0] < minimum:
        raise InputError(f"this estimate needs at least {minimum} seed pairs, got {c.shape[0]}")
    return c - g


def _pixel_mask(mask, shape: tuple[int, int]) -> np.ndarray:
    if mask is None:
        return np.ones(shape, dtype=bool)
    m = np.asarray(mask)
    if m.dtype != np.bool_ or m.shape != tuple(shape):
        raise InputError(f"mask: expected a boolean array of shape {tuple(shape)}, got {m.dtype} {m.shape}")
    if not m.any():
        raise InputError("mask: selects no pixel")
    return m


def _check_level(level: float) -> None:
    if not 0.0 < level < 1.0:
        raise InputError(f"level: expected a confidence level in (0, 1), got {level}")


# --------------------------------------------------------------- pixel maps
def _couple_mean(d: np.ndarray) -> np.ndarray:
    """(K, H, W, C) -> (H, W): mean over channels and couples k < l of d_k d_l, from
    sum_{k<l} d_k d_l = ((sum d)^2 - sum d^2) / 2."""
    k = d.shape[0]
    total = d.sum(axis=0)
    return ((np.square(total) - np.square(d).sum(axis=0)) / (k * (k - 1))).mean(axis=-1)


def _triple_mean(d: np.ndarray, weight: np.ndarray) -> np.ndarray:
    """(K, H, W, C) twice -> (H, W): mean over channels and triples (k < l, m not in
    {k, l}) of d_k d_l w_m, as sum_m w_m (sum over couples of the other pairs)."""
    k = d.shape[0]
    total, squares = d.sum(axis=0), np.square(d).sum(axis=0)
    couples_without = 0.5 * (np.square(total - d) - (squares - np.square(d)))
    return ((weight * couples_without).sum(axis=0) / (k * (k - 1) * (k - 2) / 2)).mean(axis=-1)


def _relative_terms(config, truth, eps: float) -> tuple[np.ndarray, np.ndarray]:
    """The differences d_k and the weights 1 / (g_k^2 + eps) of the relative estimate."""
    if not eps > 0:
        raise InputError(f"eps: expected a positive number, got {eps}")
    d = _differences(config, truth, 3)
    return d, 1.0 / (np.square(np.asarray(truth, dtype=np.float64)) + eps)


def squared_bias_map(config, truth) -> np.ndarray:
    """Per-pixel unbiased estimate of the squared bias.

    Parameters
    ----------
    config, truth : array-like
        (K, H, W, C) renders of K >= 2 seed pairs (pair k: both with seed k), finite.

    Returns
    -------
    numpy.ndarray
        (H, W) ``mean_c mean_{k<l} d_k d_l``, in squared image units, in (-inf, inf):
        unbiased for ``mean_c b^2`` per pixel (a noisy map; its mean over pixels is
        :func:`squared_bias`).
    """
    return _couple_mean(_differences(config, truth, 2))


def relative_squared_bias_map(config, truth, eps: float = RELMSE_EPS) -> np.ndarray:
    """Per-pixel unbiased estimate of the relative squared bias (relMSE without noise).

    Parameters
    ----------
    config, truth : array-like
        (K, H, W, C) renders of K >= 3 seed pairs, finite.
    eps : float
        Added to the squared truth, > 0 (default 1e-2, relMSE's).

    Returns
    -------
    numpy.ndarray
        (H, W) ``mean_c mean_{k<l, m != k, l} d_k d_l / (g_m^2 + eps)``, dimensionless,
        in (-inf, inf): unbiased for ``mean_c b^2 E[1 / (g^2 + eps)]``.
    """
    return _triple_mean(*_relative_terms(config, truth, eps))


# ---------------------------------------------------------------- summaries
def _blocks(shape: tuple[int, int], block: int) -> tuple[np.ndarray, int]:
    if int(block) != block or block < 1:
        raise InputError(f"block: expected a positive integer (pixels), got {block!r}")
    h, w = shape
    across = -(-w // block)
    rows, cols = np.indices(shape)
    return (rows // block) * across + cols // block, -(-h // block) * across


def _digest(mask: np.ndarray) -> str:
    return hashlib.sha1(np.packbits(mask).tobytes() + repr(mask.shape).encode()).hexdigest()[:16]


def _summarise(pixel_map: Callable[[np.ndarray], np.ndarray], pairs: int, jackknife_minimum: int,
               mask, block: int, kind: str, unbiased: bool) -> Summary:
    """Summary of an estimator given as ``pixel_map(indices of the pairs used) -> (H, W)``."""
    everything = pixel_map(np.arange(pairs))
    m = _pixel_mask(mask, everything.shape)
    index, count = _blocks(everything.shape, block)
    if pairs >= jackknife_minimum:
        loo = np.array([pixel_map(np.delete(np.arange(pairs), j))[m].mean() for j in range(pairs)])
    else:
        loo = np.zeros(0)
    return Summary(kind=kind, value=float(everything[m].mean()), leave_one_out=loo,
                   block_sums=np.bincount(index[m], weights=everything[m], minlength=count),
                   block_counts=np.bincount(index[m], minlength=count),
                   pairs=pairs, unbiased=unbiased, mask_digest=_digest(m))


def squared_bias(config, truth, mask=None, block: int = DEFAULT_BLOCK) -> Summary:
    """The squared bias of a configuration, without the noise.

    Parameters
    ----------
    config, truth : array-like
        (K, H, W, C) renders of K >= 2 seed pairs (pair k: configuration and truth both
        rendered with seed k), linear radiance, finite. The jackknife needs K >= 3.
    mask : numpy.ndarray of bool, optional
        (H, W): the pixels to average over (default all).
    block : int
        Block edge in pixels for the bootstrap.

    Returns
    -------
    Summary
        ``value = S = mean_{p in mask} mean_c mean_{k<l} d_k d_l`` in squared image
        units, in (-inf, inf), unbiased for ``mean_p mean_c b^2`` (the MSE a noise-free
        render would show); ``unbiased`` True.
    """
    d = _differences(config, truth, 2)
    return _summarise(lambda used: _couple_mean(d[used]), d.shape[0], 3, mask, block,
                      "squared_bias", True)


def relative_squared_bias(config, truth, mask=None, eps: float = RELMSE_EPS,
                          block: int = DEFAULT_BLOCK) -> Summary:
    """The relative squared bias (relMSE without the noise).

    Parameters
    ----------
    config, truth : array-like
        (K, H, W, C) renders of K >= 3 seed pairs, finite; the jackknife needs K >= 4.
    mask : numpy.ndarray of bool, optional
        (H, W) pixels to average over.
    eps : float
        > 0, added to the squared truth (default relMSE's 1e-2).
    block : int
        Block edge in pixels for the bootstrap.

    Returns
    -------
    Summary
        ``value = mean_{p in mask} mean_c mean_{k<l, m != k, l} d_k d_l / (g_m^2 + eps)``,
        dimensionless, in (-inf, inf): the denominator never reuses the samples of the
        product, so the value is unbiased for ``mean_p mean_c b^2 E[1 / (g^2 + eps)]``.
    """
    d, weight = _relative_terms(config, truth, eps)
    return _summarise(lambda used: _triple_mean(d[used], weight[used]), d.shape[0], 4, mask, block,
                      "relative_squared_bias", True)


def pair_mean(pixel_maps, mask=None, block: int = DEFAULT_BLOCK) -> Summary:
    """The mean over seed pairs of any per-pixel metric, for the metrics that have no
    unbiased form (relMSE, FLIP, CIEDE2000, SMAPE) and the plain squared error.

    The value holds each pair's noise as well as the configuration's error: it is a
    seed-averaged figure whose interval says how much it moves with the seeds, *not* an
    unbiased estimate of the error (use :func:`squared_bias` for that).

    Parameters
    ----------
    pixel_maps : array-like
        (K, H, W) the metric's pixel map of each pair (e.g. ``metrics.flip_map(c_k,
        g_k)``), K >= 1; the jackknife needs K >= 2. Only metrics whose reduction over
        pixels is the mean (not PSNR, not percentiles).
    mask : numpy.ndarray of bool, optional
        (H, W) pixels to average over.
    block : int
        Block edge in pixels for the bootstrap.

    Returns
    -------
    Summary
        ``value = mean_k mean_{p in mask} m_k(p)`` in the metric's unit; ``unbiased``
        False.
    """
    maps = np.asarray(pixel_maps, dtype=np.float64)
    if maps.ndim != 3 or 0 in maps.shape:
        raise InputError(f"pixel maps: expected shape (K, H, W), got {maps.shape}")
    if not np.isfinite(maps).all():
        raise InputError(f"pixel maps: {int((~np.isfinite(maps)).sum())} value(s) are NaN or infinite")
    return _summarise(lambda used: maps[used].mean(axis=0), maps.shape[0], 2, mask, block,
                      "pair_mean", False)


#: The mask fingerprint of :func:`pair_values` summaries (they have no pixels).
_NO_PIXELS = "no pixels"


def pair_values(values) -> Summary:
    """The mean over seed pairs of a figure that is one number per pair (a percentile of
    a pixel map, an aliasing figure, a PSNR): what :func:`pair_mean` is for pixel maps.

    Parameters
    ----------
    values : array-like
        (K,) the figure of each pair, finite, K >= 1; the jackknife needs K >= 2.

    Returns
    -------
    Summary
        ``value = mean_k v_k`` in the figure's unit; ``unbiased`` False; no blocks (the
        bootstrap refuses it), and its jackknife is the classical t interval of the K
        values. Compared only with other ``pair_values`` summaries.
    """
    v = np.asarray(values, dtype=np.float64)
    if v.ndim != 1 or v.size == 0:
        raise InputError(f"pair values: expected shape (K,), got {v.shape}")
    if not np.isfinite(v).all():
        raise InputError(f"pair values: {int((~np.isfinite(v)).sum())} value(s) are NaN or infinite")
    k = v.size
    loo = (v.sum() - v) / (k - 1) if k >= 2 else np.zeros(0)
    return Summary(kind="pair_values", value=float(v.mean()), leave_one_out=loo,
                   block_sums=np.zeros(0), block_counts=np.zeros(0, dtype=np.int64), pairs=k,
                   unbiased=False, mask_digest=_NO_PIXELS)


def noise_floor(truth_a, truth_b, mask=None, block: int = DEFAULT_BLOCK) -> NoiseFloor:
    """The noise floor: the estimators on ground truths rendered with different seeds.

    Parameters
    ----------
    truth_a, truth_b : array-like
        (K, H, W, C) ground-truth renders, all 2K seeds different (with K truths only,
        pass ``truths[0::2], truths[1::2]``); K >= 2, the jackknife needs K >= 3.
    mask : numpy.ndarray of bool, optional
        (H, W) pixels to average over.
    block : int
        Block edge in pixels for the bootstrap.

    Returns
    -------
    NoiseFloor
        ``squared_bias`` (expectation 0) and ``noise`` (plain squared error, 2 sigma^2).
    """
    d = _differences(truth_a, truth_b, 2)
    return NoiseFloor(squared_bias=squared_bias(truth_a, truth_b, mask, block),
                      noise=pair_mean(np.square(d).mean(axis=-1), mask, block))


def difference(a: Summary, b: Summary) -> Summary:
    """The summary of ``estimate(a) - estimate(b)`` on the same seed pairs and mask:
    every replicate is the difference of the two (the estimators are linear in the
    pixel maps), so the noise common to both cancels in its interval.

    Raises
    ------
    InputError
        Different numbers of pairs, kinds, or masks.
    """
    if a.pairs != b.pairs or a.mask_digest != b.mask_digest or a.block_counts.shape != b.block_counts.shape:
        raise InputError("paired comparison: the two estimates must come from the same seed pairs and the "
                         "same pixel mask")
    if a.kind != b.kind:
        raise InputError(f"paired comparison: cannot compare a {a.kind} with a {b.kind}")
    return Summary(kind="difference", value=a.value - b.value,
                   leave_one_out=a.leave_one_out - b.leave_one_out,
                   block_sums=a.block_sums - b.block_sums, block_counts=a.block_counts,
                   pairs=a.pairs, unbiased=a.unbiased and b.unbiased, mask_digest=a.mask_digest)


# ---------------------------------------------------------------- intervals
def _spread(s: Summary, method: str, resamples: int, seed: int) -> tuple[float, float]:
    """(standard error, degrees of freedom) of a summary's value."""
    if method == "jackknife":
        if s.leave_one_out.size == 0:
            raise InputError(f"the jackknife of a {s.kind} needs more seed pairs than {s.pairs}; "
                             "render more seeds or use the bootstrap")
        k = s.pairs
        return float(np.sqrt((k - 1) / k * np.square(s.leave_one_out - s.leave_one_out.mean()).sum())), k - 1
    if method == "bootstrap":
        if int(resamples) != resamples or resamples < 2:
            raise InputError(f"resamples: expected an integer >= 2, got {resamples!r}")
        if s.block_counts.size == 0:
            raise InputError("a figure of one number per seed pair has no pixel blocks to resample; "
                             "use the jackknife")
        used = s.block_counts > 0
        blocks = int(used.sum())
        if blocks < 2:
            raise InputError("the block bootstrap needs a mask that covers at least 2 blocks; "
                             "use the jackknife")
        draws = np.random.default_rng(seed).multinomial(blocks, np.full(blocks, 1.0 / blocks),
                                                        size=int(resamples))
        values = (draws @ s.block_sums[used]) / (draws @ s.block_counts[used])
        # the bootstrap variance of a mean of n blocks is (n - 1) / n of the unbiased one:
        # undo that and read it with n - 1 degrees of freedom, as for a mean of n block means
        return float(values.std(ddof=1) * math.sqrt(blocks / (blocks - 1))), blocks - 1
    raise InputError(unknown_choice("interval method", method, METHODS))


def _estimate(s: Summary, method: str, level: float, resamples: int, seed: int) -> tuple[Estimate, float]:
    """The estimate with its interval, and its degrees of freedom."""
    _check_level(level)
    se, dof = _spread(s, method, resamples, seed)
    half = student_t_quantile(0.5 + level / 2.0, dof) * se
    return Estimate(value=s.value, low=s.value - half, high=s.value + half, standard_error=se,
                    level=level, method=method), dof


def interval(summary: Summary, method: str = DEFAULT_METHOD, level: float = DEFAULT_LEVEL,
             resamples: int = DEFAULT_RESAMPLES, seed: int = 0) -> Estimate:
    """The estimate of a summary with its confidence interval.

    Parameters
    ----------
    summary : Summary
    method : {'jackknife', 'bootstrap'}
        Jackknife over seed pairs (t with K - 1 degrees of freedom) or bootstrap over
        pixel blocks (t with n - 1 for n blocks); see the module docstring for which to use.
    level : float
        Confidence level in (0, 1), default 0.95.
    resamples : int
        Bootstrap resamples (>= 2).
    seed : int
        Seed of the bootstrap's generator: the same seed gives the same interval, and
        the same resampled blocks for every summary of a paired comparison.

    Returns
    -------
    Estimate
        ``value +- q se`` with ``q`` the two-sided quantile of the level.
    """
    return _estimate(summary, method, level, resamples, seed)[0]


def clamped_reading(estimate: Estimate) -> Estimate:
    """An unbiased estimate of a quantity >= 0 (a squared error) as reported: ``max(x, 0)``
    of the value and of both ends (a negative estimate is no negative error: its reading
    is 0 and its upper end the bound; keep the signed estimate for averaging).

    Returns
    -------
    Estimate
        Same level, method and standard error; every field in [0, inf).
    """
    return Estimate(value=max(estimate.value, 0.0), low=max(estimate.low, 0.0), high=max(estimate.high, 0.0),
                    standard_error=estimate.standard_error, level=estimate.level, method=estimate.method)


def rms_reading(estimate: Estimate) -> Estimate:
    """An estimate of a squared error read in image units: ``sqrt(max(x, 0))`` of the
    value and of both ends of its interval (monotone, so the interval maps to the
    interval; a lower end below 0 becomes 0).

    Returns
    -------
    Estimate
        Same level and method, every field in [0, inf); ``standard_error`` NaN (the map
        is not linear).
    """
    return mapped_reading(clamped_reading(estimate), math.sqrt)


def mapped_reading(estimate: Estimate, f, decreasing: bool = False) -> Estimate:
    """``estimate`` read through the monotone map ``f`` (its ends swapped where ``f``
    decreases); ``standard_error`` NaN (the map is not linear)."""
    low, high = (estimate.high, estimate.low) if decreasing else (estimate.low, estimate.high)
    return Estimate(value=f(estimate.value), low=f(low), high=f(high), standard_error=math.nan,
                    level=estimate.level, method=estimate.method)


@dataclass(frozen=True)
class Verdict:
    """What an estimate says about a configuration against the truth.

    Attributes
    ----------
    kind : str
        ``'resolved'`` (an unbiased interval that excludes 0, or a pair mean above the
        noise floor's interval), ``'indistinguishable'`` (an unbiased interval whose upper
        end lies below the threshold: the error is below the stated fraction of the
        signal) or ``'unresolved'`` (neither: the interval is merely wide, or a pair mean
        lies within the noise).
    reason : str
        Why, and for ``'unresolved'`` what would resolve it.
    """

    kind: str
    reason: str

    def to_dict(self) -> dict:
        return {"kind": self.kind, "reason": self.reason}


def verdict(estimate: Estimate, unbiased: bool, threshold: float = math.nan,
            floor: Estimate | None = None) -> Verdict:
    """The three verdicts of an estimate (:class:`Verdict`).

    Parameters
    ----------
    estimate : Estimate
        The estimate as estimated (a squared bias signed, not its reading).
    unbiased : bool
        Whether it is unbiased for a quantity that is 0 for the truth itself.
    threshold : float
        In the estimate's units, >= 0: an unbiased estimate whose upper end lies below it
        is indistinguishable from the truth (e.g. ``(0.01 RMS(truth))^2`` for a squared
        error: 1 % of the truth's RMS). NaN: never.
    floor : Estimate, optional
        The noise floor of a pair mean (the same figure between two truths).

    Returns
    -------
    Verdict
    """
    lo, hi = estimate.low, estimate.high
    if unbiased:
        if hi < threshold:
            return Verdict("indistinguishable", f"upper end {hi:.3g} below {threshold:.3g}")
        if lo > 0.0:
            return Verdict("resolved", f"interval [{lo:.3g}, {hi:.3g}] excludes 0")
        # the half-width shrinks as 1 / (K spp) where the noise dominates, as
        # 1 / sqrt(K spp) where the error does: the factor is a lower bound
        margin = estimate.value if estimate.value >= threshold else threshold - max(estimate.value, 0.0)
        half = 0.5 * (hi - lo)
        need = f"at least {half / margin:.2g} x the seed pairs x spp" if margin > 0 and math.isfinite(margin) \
            else "more seed pairs (--seeds) or samples (--spp)"
        reach = f" and reaches above {threshold:.3g}" if math.isfinite(threshold) else ""
        return Verdict("unresolved", f"interval [{lo:.3g}, {hi:.3g}] holds 0{reach}: {need} would resolve it")
    if floor is not None and lo <= floor.high:
        return Verdict("unresolved", f"interval [{lo:.3g}, {hi:.3g}] within the noise floor's "
                       f"[{floor.low:.3g}, {floor.high:.3g}] (noise included): more samples (--spp) lower the floor")
    return Verdict("resolved", "above the noise floor" if floor is not None else "no floor to compare with")


def student_t_cdf(t: float, dof: float) -> float:
    """CDF of Student's t with an integer number of degrees of freedom (or inf: the
    standard normal), in closed form (Abramowitz & Stegun 26.7.3-4).

    Parameters
    ----------
    t : float
    dof : int >= 1, or math.inf

    Returns
    -------
    float
        P(T <= t), in [0, 1].
    """
    if math.isinf(dof):
        return NormalDist().cdf(t)
    n = int(dof)
    if n != dof or n < 1:
        raise InputError(f"degrees of freedom: expected an integer >= 1 or inf, got {dof!r}")
    theta = math.atan2(t, math.sqrt(n))
    s, c2 = math.sin(theta), math.cos(theta) ** 2
    # A = P(|T| < t), signed like t: a finite series in cos(theta), its form set by n's parity
    if n % 2 == 0:  # sin(theta) (1 + 1/2 c^2 + 1.3/(2.4) c^4 + ... up to c^(n-2))
        term = series = 1.0
        for j in range(1, n // 2):
            term *= c2 * (2 * j - 1) / (2 * j)
            series += term
        a = s * series
    else:  # 2/pi (theta + sin(theta) (c + 2/3 c^3 + ... up to c^(n-2)))
        term = math.cos(theta)
        series = term if n > 1 else 0.0
        for j in range(1, (n - 1) // 2):
            term *= c2 * (2 * j) / (2 * j + 1)
            series += term
        a = 2.0 / math.pi * (theta + s * series)
    return 0.5 + 0.5 * a


def student_t_quantile(p: float, dof: float) -> float:
    """Inverse of :func:`student_t_cdf`: the t with P(T <= t) = p, p in (0, 1)."""
    if not 0.0 < p < 1.0:
        raise InputError(f"probability: expected a value in (0, 1), got {p}")
    if math.isinf(dof):
        return NormalDist().inv_cdf(p)
    lo, hi = -1.0, 1.0
    while student_t_cdf(lo, dof) > p:
        lo *= 2.0
    while student_t_cdf(hi, dof) < p:
        hi *= 2.0
    for _ in range(200):  # bisection to float precision
        mid = 0.5 * (lo + hi)
        if mid in (lo, hi):
            break
        lo, hi = (mid, hi) if student_t_cdf(mid, dof) < p else (lo, mid)
    return 0.5 * (lo + hi)


# ----------------------------------------------------------------- rankings
def _test(diff: Summary, method: str, level: float, resamples: int, seed: int) -> tuple[Estimate, float]:
    """Interval of a difference and its two-sided p-value for "no difference"."""
    est, dof = _estimate(diff, method, level, resamples, seed)
    if est.standard_error > 0:
        p = 2.0 * (1.0 - student_t_cdf(abs(diff.value) / est.standard_error, dof))
    else:  # the replicates agree exactly: no spread to test against
        p = 1.0 if diff.value == 0 else 0.0
    return est, min(1.0, max(0.0, p))


def compare(a: Summary, b: Summary, names: tuple[str, str] = ("A", "B"), method: str = DEFAULT_METHOD,
            level: float = DEFAULT_LEVEL, resamples: int = DEFAULT_RESAMPLES, seed: int = 0) -> Comparison:
    """A paired comparison of two configurations measured on the same seed pairs.

    Parameters
    ----------
    a, b : Summary
        Of the same kind, seed pairs and mask.
    names : (str, str)
        Their names, for the result.
    method, level, resamples, seed
        As :func:`interval`.

    Returns
    -------
    Comparison
        The difference ``a - b`` with its interval and p-value; ``significant`` at the
        level without correction (:func:`rank` corrects over all its comparisons).
    """
    est, p = _test(difference(a, b), method, level, resamples, seed)
    return Comparison(names[0], names[1], est, p, p, p <= 1.0 - level)


def holm(p_values: Sequence[float]) -> np.ndarray:
    """Holm's step-down adjustment of p-values (strong control of the family-wise error).

    Parameters
    ----------
    p_values : sequence of float
        In [0, 1].

    Returns
    -------
    numpy.ndarray
        The adjusted p-values, same order, in [0, 1]: ``max_{j <= i} min(1, (m - j + 1)
        p_(j))`` for the i-th smallest; reject where <= alpha.
    """
    p = np.asarray(p_values, dtype=np.float64)
    if p.ndim != 1 or ((p < 0) | (p > 1) | ~np.isfinite(p)).any():
        raise InputError("p-values: expected a 1-D array of values in [0, 1]")
    order = np.argsort(p, kind="stable")
    m = p.size
    stepped = np.maximum.accumulate(np.minimum(1.0, (m - np.arange(m)) * p[order]))
    out = np.empty_like(p)
    out[order] = stepped
    return out


def _pairwise_comparisons(summaries: Mapping[str, Summary], ranked: list[str], method: str, level: float,
                          resamples: int, seed: int) -> tuple[Comparison, ...]:
    """Every couple ``(a, b)`` of ``ranked`` with ``a`` before ``b``: the paired difference,
    its p-value, Holm's adjustment over all the couples, and whether it is significant."""
    couples = [(a, b) for i, a in enumerate(ranked) for b in ranked[i + 1:]]
    tests = [_test(difference(summaries[a], summaries[b]), method, level, resamples, seed) for a, b in couples]
    adjusted = holm([p for _, p in tests]) if tests else np.zeros(0)
    alpha = 1.0 - level
    return tuple(Comparison(a, b, est, p, float(q), bool(q <= alpha))
                 for (a, b), (est, p), q in zip(couples, tests, adjusted))


def _separated_groups(ranked: list[str], comparisons: Sequence[Comparison], alpha: float) -> list[RankGroup]:
    """Step 3 of :func:`rank`: in the order of ``ranked``, a configuration starts a new group
    where it is significantly above every one before it, else it joins the current group."""
    by_couple = {(c.a, c.b): c for c in comparisons}
    groups: list[RankGroup] = []
    current: list[str] = []
    notes: list[str] = []
    for i, n in enumerate(ranked):
        earlier = [by_couple[(e, n)] for e in ranked[:i]]
        ties = [c for c in earlier if not c.significant]
        if current and ties:
            worst = max(ties, key=lambda c: c.p_holm)
            current.append(n)
            notes.append(f"{n} tied with {worst.a} (difference [{worst.difference.low:.4g}, "
                         f"{worst.difference.high:.4g}], Holm-adjusted p = {worst.p_holm:.3g})")
            continue
        if current:
            groups.append(RankGroup(tuple(current), False, "; ".join(notes)))
        current = [n]
        notes = [f"{n}: above every configuration ranked before it (Holm-adjusted p <= {alpha:.3g})"
                 if i else f"{n}: lowest estimate"]
    if current:
        groups.append(RankGroup(tuple(current), False, "; ".join(notes)))
    return groups


def rank(summaries: Mapping[str, Summary], floor: Summary | None = None, method: str = DEFAULT_METHOD,
         level: float = DEFAULT_LEVEL, resamples: int = DEFAULT_RESAMPLES, seed: int = 0,
         threshold: float = math.nan) -> Ranking:
    """Rank configurations (lower estimate is better) with ties where the data do not
    separate them.

    1. A configuration is *indistinguishable from the truth* where its summary is
       unbiased (its value is 0 for the truth) and its interval's upper end lies below
       ``threshold`` (:func:`verdict`). These form the first group and are not ranked.
       An interval that merely holds 0 is unresolved, and ranked like the others.
    2. The others are compared pairwise (paired differences on the same seed pairs),
       with Holm's correction over all these comparisons.
    3. In ascending order of their estimates, each configuration starts a new group
       if it is significantly above every configuration before it, and otherwise
       joins the current group (tied with the one it is not separated from).

    So every "A < B" the result implies is a significant paired difference.

    Parameters
    ----------
    summaries : mapping of str to Summary
        Name -> summary, all of one kind, the same seed pairs and mask.
    floor : Summary, optional
        The noise floor of the same estimator, for the verdicts of pair means.
    method, level, resamples, seed
        As :func:`interval`.
    threshold : float
        In the summaries' units (:func:`verdict`); NaN: none is indistinguishable.

    Returns
    -------
    Ranking
        With every configuration's :class:`Verdict`.
    """
    if not summaries:
        raise InputError("rank: no configuration to rank")
    names = list(summaries)
    if floor is not None and floor.kind != summaries[names[0]].kind:
        raise InputError(f"rank: the noise floor is a {floor.kind}, the configurations' estimates "
                         f"a {summaries[names[0]].kind}")
    estimates = {n: interval(summaries[n], method, level, resamples, seed) for n in names}
    floor_est = interval(floor, method, level, resamples, seed) if floor is not None else None
    verdicts = {n: verdict(estimates[n], summaries[n].unbiased, threshold, floor_est) for n in names}
    lost = {n: f"{n}: {v.reason}" for n, v in verdicts.items() if v.kind == "indistinguishable"}
    ranked = sorted((n for n in names if n not in lost), key=lambda n: summaries[n].value)

    comparisons = _pairwise_comparisons(summaries, ranked, method, level, resamples, seed)

    groups: list[RankGroup] = []
    if lost:
        members = tuple(sorted(lost, key=lambda n: summaries[n].value))
        groups.append(RankGroup(members, True, "indistinguishable from the truth: "
                                + "; ".join(lost[n] for n in members)))
    groups += _separated_groups(ranked, comparisons, 1.0 - level)
    return Ranking(groups=tuple(groups), estimates=estimates, comparisons=comparisons,
                   level=level, method=method, verdicts=verdicts)


def kendall_tau(x: Sequence[float], y: Sequence[float]) -> float:
    """Kendall's tau-b between two orderings of the same items (ties allowed).

    Parameters
    ----------
    x, y : sequence of float
        (n,) scores or ranks of the same n >= 2 items; equal values are ties.

    Returns
    -------
    float
        ``(concordant - discordant) / sqrt((n0 - ties_x)(n0 - ties_y))`` over the
        n0 = n(n-1)/2 item pairs, in [-1, 1] (1: the same order; one swapped pair among
        six distinct items: 0.87); NaN where either ordering ties every item.
    """
    a, b = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    if a.ndim != 1 or a.shape != b.shape or a.size < 2:
        raise InputError(f"kendall_tau: expected two 1-D sequences of the same length >= 2, "
                         f"got {a.shape} and {b.shape}")
    upper = np.triu_indices(a.size, k=1)
    sx = np.sign(a[:, None] - a[None, :])[upper]
    sy = np.sign(b[:, None] - b[None, :])[upper]
    denominator = math.sqrt(float(np.count_nonzero(sx)) * float(np.count_nonzero(sy)))
    return float(np.sum(sx * sy) / denominator) if denominator > 0 else math.nan


def ranking_tau(first: Ranking, second: Ranking) -> float:
    """:func:`kendall_tau` of two rankings' group positions over the configurations they
    share (tied configurations share a position)."""
    p, q = first.positions(), second.positions()
    common = [n for n in p if n in q]
    if len(common) < 2:
        raise InputError("ranking_tau: the rankings share fewer than 2 configurations")
    return kendall_tau([p[n] for n in common], [q[n] for n in common])
