"""From cells to curves: what one compare report says of each configuration (the one
adapter, :func:`cell_figures`), the mean over environments, the convergence slope in
log-log and the stored texels needed to reach an error.

A *point* is one configuration's value of one metric at one texel budget, with its 95 %
interval where compare gives one, and whether it is *resolved*: measurably above zero
error (see :func:`cell_figures`). Only resolved points enter a slope or a "texels
needed" figure: an error the renders cannot tell from zero has no place on a log-log
line.
"""

from __future__ import annotations

import math
from collections import defaultdict
from dataclasses import dataclass
from statistics import NormalDist

import numpy as np

from ..errors import InputError
from ..measure.figures import CURVES

#: The metrics a sweep draws, fits and tabulates (where a cell has them): the errors
#: whose entries in the figure registry ask for a curve.
HEADLINE_METRICS = CURVES
#: Scope of the curves averaged over every environment.
ALL = "all environments"
#: Target errors per "texels needed" table.
TARGET_COUNT = 3
#: The point fields that name a curve (all but the budget and the figures).
CURVE_FIELDS = ("scope", "mode", "filter", "metric", "param")


def _number(v) -> float:
    """A report value as a float ('inf', 'nan' strings included); NaN for None."""
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def cell_figures(report_doc: dict) -> list[dict]:
    """Every (configuration, figure) of one compare ``report.json`` (schema
    ``mi-envmap-report/2``): the one place that reads compare's schema.

    A figure of a region other than the total is named ``FIGURE@REGION`` (``rmse@seam``,
    ``relmse@concentrated``). The estimates keep compare's value, 95 % interval, kind
    and unbiasedness; a value is resolved where its interval lies above 0 (where it has
    one) or, without one, where it is finite and above 0. The direction-space error of
    each region (``direction_rmse``, a deterministic quadrature: no interval) is resolved
    where it is finite and above 0.

    Parameters
    ----------
    report_doc : dict
        The parsed ``report.json`` of :func:`mi_envmap.compare.run`.

    Returns
    -------
    list of dict
        ``{"param", "mode", "filter", "texels", "metric", "value", "low", "high",
        "kind", "unbiased", "resolved", "below_noise", "signed"}``; values are floats
        (NaN where missing), ``low <= value <= high`` where given; ``below_noise``: an
        unbiased estimate <= 0, whose figure is its upper bound ``high``; ``signed``: that
        estimate as estimated (squared units), None where compare gives none.
    """
    out = []

    def add(c: dict, metric: str, e: dict, kind: str, unbiased: bool) -> None:
        value = _number(e.get("value"))
        low, high = e.get("low"), e.get("high")
        low, high = (None, None) if low is None or high is None else (_number(low), _number(high))
        bottom = value if low is None else low
        resolved = math.isfinite(value) and math.isfinite(bottom) and bottom > 0
        signed = e.get("signed")
        out.append({"param": c["param"], "mode": c["mode"], "filter": c["filter"],
                    "texels": int(c["texels"]), "metric": metric, "value": value, "low": low,
                    "high": high, "kind": kind, "unbiased": bool(unbiased), "resolved": bool(resolved),
                    "below_noise": bool(e.get("below_noise", False)),
                    "signed": None if signed is None else _number(signed.get("value"))})

    for c in report_doc["configurations"]:
        for region, figures in (c.get("estimates") or {}).items():
            for figure, e in (figures or {}).items():
                name = figure if region == "total" else f"{figure}@{region}"
                add(c, name, e, e["kind"], e["unbiased"])
        for region, d in (c.get("direction") or {}).items():
            if d is not None:
                name = "direction_rmse" if region == "total" else f"direction_rmse@{region}"
                add(c, name, {"value": d["rmse"]}, "quadrature", True)
    return out


# ------------------------------------------------------------- aggregation
def mean_over_environments(points: list[dict], environments: int) -> list[dict]:
    """The mean of each (mode, filter, metric, parameterization, budget) over the
    environments, where every one of them has the point.

    The interval of the mean: each side's half-width added in quadrature over the
    environments, divided by their count (exact for independent normal errors sharing
    one quantile; the t quantiles of few seed pairs make it err on the wide side,
    seeds shared across environments on the narrow side). Resolved where every
    environment's point is and the mean's interval excludes 0.
    """
    groups = defaultdict(list)
    for p in points:
        groups[(p["mode"], p["filter"], p["metric"], p["param"], p["res"])].append(p)
    out = []
    for (mode, filt, metric, param, res), members in groups.items():
        if len(members) != environments:
            continue
        values = np.array([m["value"] for m in members])
        value = float(values.mean())
        low = high = None
        if all(m["low"] is not None and m["high"] is not None for m in members):
            below = np.array([m["value"] - m["low"] for m in members])
            above = np.array([m["high"] - m["value"] for m in members])
            low = value - float(np.sqrt((below ** 2).sum())) / environments
            high = value + float(np.sqrt((above ** 2).sum())) / environments
        kinds = {m["kind"] for m in members}
        out.append({"scope": ALL, "mode": mode, "filter": filt, "metric": metric, "param": param,
                    "res": res, "texels": members[0]["texels"], "value": value, "low": low, "high": high,
                    "kind": kinds.pop() if len(kinds) == 1 else "mixed",
                    "unbiased": all(m["unbiased"] for m in members),
                    "resolved": all(m["resolved"] for m in members) and (low is None or low > 0),
                    "below_noise": all(m.get("below_noise", False) for m in members),
                    "signed": None if any(m.get("signed") is None for m in members)
                    else float(np.mean([m["signed"] for m in members]))})
    return out


def curves(points: list[dict]) -> dict[tuple, list[dict]]:
    """Points grouped by curve (:data:`CURVE_FIELDS`), each curve by ascending texels."""
    out = defaultdict(list)
    for p in points:
        out[tuple(p[f] for f in CURVE_FIELDS)].append(p)
    return {k: sorted(v, key=lambda p: p["texels"]) for k, v in out.items()}


# -------------------------------------------------------------- slope fit
@dataclass(frozen=True)
class SlopeFit:
    """A straight line through points in log-log: ``ln e = intercept + slope ln t``.

    Attributes
    ----------
    slope : float
        d ln(error) / d ln(stored texels); -0.5 is error proportional to one over the
        texels' edge length.
    low, high : float
        Its 95 % interval (NaN where two points without intervals leave none).
    standard_error : float
    intercept : float
    points : int
    method : str
        How the uncertainty was found (see :func:`fit_slope`).
    """

    slope: float
    low: float
    high: float
    standard_error: float
    intercept: float
    points: int
    method: str

    def to_dict(self) -> dict:
        return dict(self.__dict__)


def _log_sigmas(values, low, high, level: float):
    """Per point, the standard error of ln(value) that its interval implies (normal
    quantile), or None if any point lacks a positive interval."""
    if low is None or high is None:
        return None
    lo, hi = np.asarray(low, dtype=np.float64), np.asarray(high, dtype=np.float64)
    if not (np.isfinite(lo).all() and np.isfinite(hi).all() and (lo > 0).all() and (hi > lo).all()):
        return None
    z = NormalDist().inv_cdf(0.5 + level / 2.0)
    return (np.log(hi) - np.log(lo)) / (2.0 * z)


def fit_slope(texels, values, low=None, high=None, level: float = 0.95) -> SlopeFit:
    """Least squares in log-log through ``n >= 2`` points, with the slope's interval.

    With an interval for every point, a weighted fit (weights ``1 / s_i^2``, ``s_i`` the
    standard error of ``ln e_i`` that the interval implies with the normal quantile; a
    t interval of few pairs is wider, so this errs on the wide side): the slope's
    variance ``1 / sum w (x - x_w)^2``, scaled by the reduced chi-square where it
    exceeds 1 (the points scatter more than their intervals say: the power law does not
    hold exactly) and then read with Student's t, n - 2 degrees of freedom. Without
    intervals, ordinary least squares with the residuals' scatter (n >= 3; two such
    points leave no interval).

    Parameters
    ----------
    texels, values : sequence of float
        (n,) stored texel counts and errors, all > 0.
    low, high : sequence of float, optional
        (n,) each error's interval.
    level : float
        Confidence level of the slope's interval, in (0, 1).

    Returns
    -------
    SlopeFit
    """
    from ..measure.stats import student_t_quantile

    t, e = np.asarray(texels, dtype=np.float64), np.asarray(values, dtype=np.float64)
    if t.ndim != 1 or t.shape != e.shape or t.size < 2:
        raise InputError(f"fit_slope: expected two 1-D sequences of the same length >= 2, got {t.shape}, {e.shape}")
    if not ((t > 0).all() and (e > 0).all() and np.isfinite(t).all() and np.isfinite(e).all()):
        raise InputError("fit_slope: texel counts and errors must be finite and > 0")
    if np.unique(t).size < 2:
        raise InputError("fit_slope: the points need at least two different texel counts")
    x, y, n = np.log(t), np.log(e), t.size
    sigmas = _log_sigmas(e, low, high, level)
    w = np.ones(n) if sigmas is None else 1.0 / sigmas ** 2
    xw, yw = (w * x).sum() / w.sum(), (w * y).sum() / w.sum()
    sxx = (w * (x - xw) ** 2).sum()
    slope = float((w * (x - xw) * (y - yw)).sum() / sxx)
    intercept = float(yw - slope * xw)
    residuals = y - intercept - slope * x
    if sigmas is not None:
        variance, q = 1.0 / sxx, NormalDist().inv_cdf(0.5 + level / 2.0)
        method = "weighted by the points' intervals"
        if n >= 3:
            chi2 = float((w * residuals ** 2).sum() / (n - 2))
            if chi2 > 1.0:
                variance, q = variance * chi2, student_t_quantile(0.5 + level / 2.0, n - 2)
                method += f", scaled by the scatter (reduced chi-square {chi2:.3g})"
    elif n >= 3:
        variance = float((residuals ** 2).sum() / (n - 2)) / sxx
        q = student_t_quantile(0.5 + level / 2.0, n - 2)
        method = "least squares, the residuals' scatter"
    else:
        variance, q, method = math.nan, math.nan, "two points without intervals: no uncertainty"
    se = math.sqrt(variance)
    return SlopeFit(slope, slope - q * se, slope + q * se, se, intercept, int(n), method)


# --------------------------------------------------------- texels needed
@dataclass(frozen=True)
class Needed:
    """The stored texels at which a curve first reaches an error.

    Attributes
    ----------
    texels : float or None
        Interpolated in log-log between the two budgets around the crossing; None: not
        reached within the budgets measured.
    at_most : bool
        Reached at the smallest budget already: ``texels`` is that budget, an upper bound.
    """

    texels: float | None
    at_most: bool

    def to_dict(self) -> dict:
        return {"texels": self.texels, "at_most": self.at_most}


def texels_needed(texels, values, target: float) -> Needed:
    """The smallest stored texel count at which the piecewise log-log line through the
    points first falls to ``target`` or below.

    Parameters
    ----------
    texels : sequence of float
        (n,) ascending stored texel counts, > 0.
    values : sequence of float
        (n,) errors, > 0.
    target : float
        > 0.

    Returns
    -------
    Needed
    """
    t, e = np.asarray(texels, dtype=np.float64), np.asarray(values, dtype=np.float64)
    if t.ndim != 1 or t.shape != e.shape or t.size < 1 or not ((t > 0).all() and (e > 0).all()) \
            or (np.diff(t) <= 0).any():
        raise InputError("texels_needed: expected ascending texel counts > 0 and errors > 0 of the same length")
    if not target > 0:
        raise InputError(f"texels_needed: the target error must be > 0, got {target}")
    below = np.flatnonzero(e <= target)
    if below.size == 0:
        return Needed(None, False)
    i = int(below[0])
    if i == 0:
        return Needed(float(t[0]), True)
    x0, x1, y0, y1 = np.log(t[i - 1]), np.log(t[i]), np.log(e[i - 1]), np.log(e[i])
    return Needed(float(np.exp(x0 + (np.log(target) - y0) * (x1 - x0) / (y1 - y0))), False)


def _round_numbers(lo: float, hi: float) -> list[float]:
    """The numbers 1, 2 and 5 times a power of ten in [10^lo, 10^hi]."""
    return [m * 10.0 ** k for k in range(math.floor(lo), math.ceil(hi) + 1) for m in (1.0, 2.0, 5.0)
            if lo <= math.log10(m * 10.0 ** k) <= hi]


def target_errors(values, count: int = TARGET_COUNT) -> list[float]:
    """Up to ``count`` target errors spread evenly in log inside the range of ``values``
    (> 0 values only), largest first: at the k-th of ``count`` inner steps, the round
    number (1, 2, 5 times a power of ten) nearest to it if one lies within half a step,
    else the step's value to two significant digits. Inside the range, each target is
    reached by at least the curve that holds the smallest value."""
    v = np.asarray([x for x in values if math.isfinite(x) and x > 0], dtype=np.float64)
    if v.size == 0:
        return []
    lo, hi = math.log10(v.min()), math.log10(v.max())
    if hi == lo:
        return [float(f"{v[0]:.2g}")]
    step = (hi - lo) / (count + 1)
    rounded = _round_numbers(lo, hi)
    targets = set()
    for k in range(1, count + 1):
        at = lo + k * step
        near = min(rounded, key=lambda r: abs(math.log10(r) - at), default=None)
        ok = near is not None and abs(math.log10(near) - at) <= step / 2
        targets.add(float(f"{near:.1g}") if ok else float(f"{10.0 ** at:.2g}"))
    return sorted(targets, reverse=True)


def needed_row(points: list[dict], target: float) -> dict:
    """For one curve's resolved points: the texels needed for ``target`` from the values,
    and from the interval's lower and upper ends (fewer and more texels) where given;
    ``largest``, the largest budget they span (what "not reached" is beyond)."""
    resolved = [p for p in points if p["resolved"]]
    t = [p["texels"] for p in resolved]
    row = {"target": target, "largest": max(t, default=None),
           "value": texels_needed(t, [p["value"] for p in resolved], target).to_dict() if resolved else None}
    for side in ("low", "high"):
        ends = [p[side] for p in resolved]
        ok = resolved and all(x is not None and x > 0 for x in ends)
        row[side] = texels_needed(t, ends, target).to_dict() if ok else None
    return row
