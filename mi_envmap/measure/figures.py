"""The one registry of the figures the package reports: :data:`FIGURES`.

A *figure* is a number compare, sweep and their reports give per configuration: its
name (the key in report.json, the CSV column, the HTML heading), what it is, its unit,
which way is better, and how compare estimates it from K seed pairs (:data:`ESTIMATES`:
unbiased cross-seed products without the noise, a mean over the pairs with the noise,
or a deterministic computation without any). compare measures, the readers and the
writers label, rank and draw, each from the same entry; a figure left out of the
registry is refused (KeyError at the first use), never dropped without a word.

The image metrics of :data:`mi_envmap.measure.metrics.METRICS` are figures by themselves: each
one the registry does not list with an estimate of its own (``rmse`` and ``relmse``,
estimated without the noise; ``psnr``, read from the mean squared error) is the mean of
its per-pair value over the pairs, noise included. Adding an image metric is therefore
one :class:`~mi_envmap.measure.metrics.Metric` entry (and its test); any other figure is one
:class:`Figure` entry here, plus the code that computes it.
"""

from __future__ import annotations

from dataclasses import dataclass

from .metrics import METRICS

#: How compare estimates a figure from K seed pairs: name -> what the report says.
ESTIMATES = {
    "squared_bias": "unbiased: the squared bias over seed pairs, mean of d_k d_l over k < l (the noise of "
                    "independent pairs cancels); read as sqrt(max(S, 0)), S <= 0 as its upper bound",
    "relative_squared_bias": "unbiased: the relative squared bias over seed pairs, d_k d_l / (g_m^2 + 1e-2) "
                             "(m another pair); S <= 0 read as its upper bound",
    "pixel_mean": "mean over the pairs and the pixels of the metric's pixel map (noise included)",
    "pair_mean": "mean over the pairs of one value per pair (noise included)",
    "deterministic": "computed once, without noise",
}
#: How a figure's estimate and interval are read for the report: name -> meaning.
READINGS = {
    "as_estimated": "the estimate itself",
    "root": "the square root of a non-negative squared estimate (its interval's ends too)",
    "clamped": "a squared estimate clamped at 0, the upper end kept",
    "psnr": "a mean tone-mapped squared error read as PSNR, 10 log10(1 / x) (the ends swap)",
}
#: Where a figure is measured.
SCOPES = {
    "region": "the pixels of each image region (total, concentrated, rest, seam)",
    "image": "the whole image",
    "directions": "direction space: the map against the exact radiance over the sphere",
    "configuration": "one value per configuration",
}


@dataclass(frozen=True)
class Figure:
    """One reported figure.

    Attributes
    ----------
    name : str
        Its name in report.json, the CSV and the HTML (``name@region`` over a region).
    description : str
        One line for the reports.
    unit : str
        ``'1'`` for a dimensionless figure.
    better : {'lower', 'higher'}
    estimate : str
        A key of :data:`ESTIMATES`.
    reading : str
        A key of :data:`READINGS`.
    scope : str
        A key of :data:`SCOPES`.
    metric : str or None
        The :data:`~mi_envmap.measure.metrics.METRICS` entry whose pixel map an image figure
        reads (None: not an image metric's).
    ranked : bool
        compare ranks the configurations by it (its headline figures).
    curve : bool
        sweep draws, fits and tabulates its error curve.
    """

    name: str
    description: str
    unit: str
    better: str = "lower"
    estimate: str = "pair_mean"
    reading: str = "as_estimated"
    scope: str = "region"
    metric: str | None = None
    ranked: bool = False
    curve: bool = False

    def __post_init__(self):
        for value, table in ((self.estimate, ESTIMATES), (self.reading, READINGS), (self.scope, SCOPES)):
            if value not in table:
                raise ValueError(f"figure {self.name!r}: {value!r} is none of {', '.join(table)}")
        if self.better not in ("lower", "higher"):
            raise ValueError(f"figure {self.name!r}: better is 'lower' or 'higher', not {self.better!r}")


_NOISE = ", mean over pairs (noise included)"

#: The figures with an estimate or a meaning of their own, in report order.
_OWN = (
    Figure("rmse", "RMSE without the noise: sqrt(max(S, 0)), S the unbiased squared bias over seed pairs "
           "(mean over pixels of d_k d_l, k < l); S <= 0 reads as its upper bound, below the noise",
           "image units", estimate="squared_bias", reading="root", metric="rmse", ranked=True, curve=True),
    Figure("relmse", "relMSE without the noise: unbiased relative squared bias (d_k d_l / (g_m^2 + 1e-2), "
           "m another pair)", "1", estimate="relative_squared_bias", reading="clamped", metric="relmse",
           ranked=True, curve=True),
    Figure("rmse_plain", "plain RMSE, noise included: root of the mean over pairs of each pair's MSE",
           "image units", estimate="pixel_mean", reading="root", metric="rmse"),
    Figure("psnr", "PSNR of the mean over pairs of the tone-mapped MSE (noise included)", "dB", better="higher",
           estimate="pixel_mean", reading="psnr", metric="psnr"),
)
#: Headline image metrics beyond the two above.
_RANKED_METRICS = ("flip", "ciede2000_mean")
_CURVE_METRICS = ("flip",)


def _metric_figure(m) -> Figure:
    """An image metric (a :class:`~mi_envmap.measure.metrics.Metric`) as a figure: its per-pair
    value averaged over the pairs."""
    name = m.name
    return Figure(name, f"{m.description}{_NOISE}", m.unit, better=m.better,
                  estimate="pixel_mean" if m.is_pixel_mean else "pair_mean", metric=name,
                  ranked=name in _RANKED_METRICS, curve=name in _CURVE_METRICS)


_AFTER_METRICS = (
    Figure("raster_aliasing", "RMS of the pixel-centre render minus the supersampled render, without the noise: "
           "sqrt(max(S, 0)), S the squared bias over seed pairs of C_k - S_k (every sample of C through the pixel "
           "centre)", "image units", estimate="squared_bias", reading="root"),
    Figure("raster_aliasing_excess", "RMS of the pixel-centre render's deviation from the supersampled render "
           "beyond the truth's, without the noise: sqrt(max(S, 0)), S the squared bias over seed pairs of "
           "(C_k - S_k) - (C_truth,k - S_truth,k)", "image units", estimate="squared_bias", reading="root"),
    Figure("error_flicker", "RMS of the frame-to-frame change beyond the truth's, without the noise: "
           "sqrt(max(S, 0)), S the squared bias over seed pairs of the frame steps", "image units",
           estimate="squared_bias", reading="root", scope="image"),
    Figure("flicker_excess", f"temporal flicker of the configuration minus the ground truth's{_NOISE}",
           "image units", scope="image"),
    Figure("temporal_flicker", f"mean over frames of RMS(frame[k+1] - frame[k]){_NOISE}", "image units",
           scope="image"),
    Figure("direction_rmse", "RMS over the sphere of map minus exact radiance (fixed quadrature, "
           "mi_envmap.measure.directions: no noise)", "image units", estimate="deterministic", scope="directions",
           curve=True),
    Figure("direction_rmse_rel", "direction-space RMS relative to the RMS of the exact radiance over the sphere",
           "1", estimate="deterministic", scope="directions"),
    Figure("bake_error_rel", "RMS over the sphere of the map minus a converged bake of the same grid (4 x the "
           "samples per axis), relative to its RMS radiance: the bake's own error", "1",
           estimate="deterministic", scope="directions"),
    Figure("bake_error_share", "the bake's share of the direction-space squared error, "
           "(bake_error_rel / direction_rmse_rel)^2", "1", estimate="deterministic", scope="directions"),
    Figure("seam_pixel_share", "share of the image's pixels that see the environment across a seam", "1",
           estimate="deterministic", scope="configuration"),
    Figure("seam_error_share", "share of the relMSE terms (mean over pairs) in the seam pixels", "1",
           estimate="pixel_mean", scope="configuration"),
)

def registry(metric_table) -> dict[str, Figure]:
    """Every figure, by name, in report order: those of the image metrics of
    ``metric_table`` (name -> Metric; an entry of their own where the registry has one,
    rmse_plain after relmse), then the others."""
    own = {f.name: f for f in _OWN}
    order = ("rmse", "relmse", "rmse_plain", *(n for n in metric_table if n not in ("rmse", "relmse")))
    return {f.name: f for f in (*(own.get(n) or _metric_figure(metric_table[n]) for n in order), *_AFTER_METRICS)}


#: Every figure, by name, in report order.
FIGURES: dict[str, Figure] = registry(METRICS)
#: compare's headline figures, by which it ranks the configurations.
RANKED = tuple(name for name, f in FIGURES.items() if f.ranked)
#: The figures whose error curves a sweep draws.
CURVES = tuple(name for name, f in FIGURES.items() if f.curve)


def in_scope(scope: str) -> dict[str, Figure]:
    """The figures measured over ``scope`` (a key of :data:`SCOPES`), in report order."""
    return {name: f for name, f in FIGURES.items() if f.scope == scope}


def definition(name: str) -> dict[str, str]:
    """results["definitions"][name]: {description, unit, better, estimate}."""
    f = FIGURES[name]
    return {"description": f.description, "unit": f.unit, "better": f.better, "estimate": ESTIMATES[f.estimate]}


__all__ = ["ESTIMATES", "READINGS", "SCOPES", "Figure", "registry", "FIGURES", "RANKED", "CURVES", "in_scope",
           "definition"]
