"""compare's estimates: the figures of :mod:`mi_envmap.measure.figures` estimated from K seed pairs
over the pixels of each region, and how each is read and judged."""

from __future__ import annotations

import math

import numpy as np

from ..measure import metrics, stats
from ..measure.figures import FIGURES, RANKED, in_scope
from .settings import INDISTINGUISHABLE, INTERVAL, LEVEL


class Pairs:
    """K seed pairs of a configuration (or of the second truths) and their ground truths,
    (K, H, W, 3) each, with the per-pair pixel maps of :mod:`mi_envmap.measure.metrics` computed
    once (FLIP and CIEDE2000 are the costly ones)."""

    def __init__(self, images: np.ndarray, truths: np.ndarray):
        self.images, self.truths = images, truths
        self._maps: dict = {}

    def maps(self, metric: str) -> np.ndarray:
        """(K, H, W) the pixel map of ``metric`` (a METRICS name) of every pair."""
        pixel_map = metrics.METRICS[metric].pixel_map
        if pixel_map not in self._maps:
            self._maps[pixel_map] = np.stack([pixel_map(c, g) for c, g in zip(self.images, self.truths)])
        return self._maps[pixel_map]

    def reductions(self, metric: str, mask: np.ndarray) -> np.ndarray:
        """(K,) the metric of every pair over the pixels of ``mask``."""
        reduce = metrics.METRICS[metric].reduce
        return np.array([reduce(m[mask]) for m in self.maps(metric)])


def _psnr_reading(estimate: stats.Estimate) -> stats.Estimate:
    """A mean tone-mapped squared error read as PSNR (decreasing: the ends swap)."""
    def psnr(x: float) -> float:
        return math.inf if x <= 0 else 10.0 * math.log10(1.0 / x)

    return stats.mapped_reading(estimate, psnr, decreasing=True)


#: How an estimate is read for the report, by :data:`mi_envmap.measure.figures.READINGS` name.
_READ = {"as_estimated": lambda e: e, "root": stats.rms_reading, "clamped": stats.clamped_reading,
         "psnr": _psnr_reading}
#: How an image metric's figure is estimated from K seed pairs over the pixels of a mask,
#: by :data:`mi_envmap.measure.figures.ESTIMATES` name: ``(figure, pairs, mask) -> stats.Summary``.
_SUMMARISE = {
    "squared_bias": lambda f, p, m: stats.squared_bias(p.images, p.truths, mask=m),
    "relative_squared_bias": lambda f, p, m: stats.relative_squared_bias(p.images, p.truths, mask=m),
    "pixel_mean": lambda f, p, m: stats.pair_mean(p.maps(f.metric), m),
    "pair_mean": lambda f, p, m: stats.pair_values(p.reductions(f.metric, m)),
}
#: The image-metric figures compare estimates from the pairs over each region, in report
#: order (the aliasing figures come from the pixel-centre and frame renders instead).
IMAGE_FIGURES = {name: f for name, f in in_scope("region").items() if f.metric is not None}
HEADLINE = RANKED


def reading(name: str, summary: stats.Summary, threshold: float = math.nan,
             floor: stats.Summary | None = None) -> dict:
    """A summary as the results give it: {value, low, high, kind, unbiased, verdict,
    reason}, and for an unbiased estimate ``signed`` (the squared estimate and its
    interval as estimated, for averaging) and ``below_noise`` (it is <= 0: shown as its
    upper bound). ``threshold``: of :func:`mi_envmap.measure.stats.verdict`, in the summary's units."""
    raw = stats.interval(summary, INTERVAL, LEVEL)
    e = _READ[FIGURES[name].reading](raw)
    verdict = stats.verdict(raw, summary.unbiased, threshold,
                            None if floor is None or floor.unbiased else stats.interval(floor, INTERVAL, LEVEL))
    out = {"value": e.value, "low": e.low, "high": e.high, "kind": summary.kind, "unbiased": summary.unbiased,
           "verdict": verdict.kind, "reason": verdict.reason}
    if summary.unbiased:
        out.update(signed={"value": raw.value, "low": raw.low, "high": raw.high}, below_noise=raw.value <= 0.0)
    return out


def measure_pairs(pairs: Pairs, regions: dict) -> dict:
    """Every figure of :data:`IMAGE_FIGURES` over each region.

    Parameters
    ----------
    pairs : Pairs
    regions : dict of str to numpy.ndarray or None
        Region name -> (H, W) bool mask, None for a region without pixels.

    Returns
    -------
    dict
        Region -> {name: stats.Summary}, or None for a region without pixels.
    """
    return {region: None if mask is None else
            {name: _SUMMARISE[f.estimate](f, pairs, mask) for name, f in IMAGE_FIGURES.items()}
            for region, mask in regions.items()}


def readings(summaries: dict, thresholds: dict | None = None, floor: dict | None = None) -> dict:
    """:func:`measure_pairs`'s summaries as the results give them (region -> name -> E),
    their verdicts against ``thresholds`` (:func:`verdict_thresholds`) and, for the pair
    means, the noise ``floor``'s summaries (region -> name -> Summary)."""
    thresholds, floor = thresholds or {}, floor or {}
    return {region: None if by_name is None else
            {name: reading(name, s, (thresholds.get(region) or {}).get(name, math.nan),
                            (floor.get(region) or {}).get(name)) for name, s in by_name.items()}
            for region, by_name in summaries.items()}


def verdict_thresholds(truths: np.ndarray, regions: dict) -> dict:
    """Region -> figure -> the threshold below which an unbiased estimate's upper end is
    "indistinguishable from the truth": (:data:`INDISTINGUISHABLE` x the truth's RMS over
    the region)^2 for the squared errors in image units (the truth's mean square without
    its noise: the cross-seed mean of g_k g_l), :data:`INDISTINGUISHABLE`^2 for relmse."""
    out = {}
    for region, mask in regions.items():
        if mask is None:
            continue
        signal = max(stats.squared_bias(truths, np.zeros_like(truths), mask=mask).value, 0.0)
        absolute = INDISTINGUISHABLE ** 2 * signal
        out[region] = {"rmse": absolute, "raster_aliasing_excess": absolute, "error_flicker": absolute,
                       "relmse": INDISTINGUISHABLE ** 2}
    return out
