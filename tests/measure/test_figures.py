"""The one registry of figures (mi_envmap.measure.figures): every figure compare measures is an
entry, read the same way by compare, the reports and the sweep; a new image metric is one
Metric entry, and a figure outside the registry is refused, never dropped."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from mi_envmap import compare, report
from mi_envmap.measure import figures, metrics, stats
from mi_envmap.sweep import curves


def pairs(k: int = 4, shape=(6, 5), seed: int = 1) -> compare.Pairs:
    rng = np.random.default_rng(seed)
    truths = rng.uniform(0.2, 1.0, (k, *shape, 3))
    return compare.Pairs(truths + rng.normal(0.05, 0.1, truths.shape), truths)


def test_1_every_image_metric_is_a_figure_compare_estimates():
    """Each metric of METRICS has a figure; compare has its estimate and reading; the
    registry orders them as reports show them."""
    for name in metrics.METRICS:
        f = figures.FIGURES[name]
        assert f.metric == name and f.scope == "region"
        assert name in compare.IMAGE_FIGURES
    assert list(figures.FIGURES)[:3] == ["rmse", "relmse", "rmse_plain"]
    assert figures.RANKED == compare.HEADLINE == ("rmse", "relmse", "flip", "ciede2000_mean")
    assert curves.HEADLINE_METRICS == figures.CURVES == ("rmse", "relmse", "flip", "direction_rmse")


def test_1b_a_new_metric_is_one_entry():
    """A Metric added to the table becomes a figure by itself: a pixel mean over pairs
    when its reduction is the mean, one value per pair otherwise. Control: the registry
    built without it has no such figure."""
    base = dict(metrics.METRICS)
    worst = metrics.Metric("worst_abs", metrics.abs_error_map, lambda v: float(np.max(v)) if v.size else math.nan,
                           "largest absolute error", "image units", "max |a - b|", "in [0, inf)")
    mean_smape = dataclasses.replace(base["smape"], name="smape_again")
    built = figures.registry({**base, worst.name: worst, mean_smape.name: mean_smape})
    assert "worst_abs" not in figures.registry(base)
    assert built["worst_abs"].estimate == "pair_mean" and built["smape_again"].estimate == "pixel_mean"
    assert built["worst_abs"].description == "largest absolute error, mean over pairs (noise included)"
    names = list(built)
    assert names.index("smape_again") < names.index("raster_aliasing")  # with the image metrics


def test_2_compare_measures_exactly_the_registered_image_figures():
    """measure_pairs gives one summary per image figure, each the figure's estimate: the
    pixel means equal the mean over pairs of the metric itself; the squared bias is
    stats' own."""
    p = pairs()
    mask = np.ones(p.truths.shape[1:3], dtype=bool)
    mask[0] = False
    measured = compare.measure_pairs(p, {"total": mask, "empty": None})
    assert measured["empty"] is None
    assert list(measured["total"]) == list(compare.IMAGE_FIGURES)
    for name in ("smape", "flip"):
        direct = np.mean([metrics.METRICS[name](c, g, mask=mask) for c, g in zip(p.images, p.truths)])
        assert measured["total"][name].value == pytest.approx(direct, rel=1e-9)
    p95 = np.mean([metrics.METRICS["ciede2000_p95"](c, g, mask=mask) for c, g in zip(p.images, p.truths)])
    assert measured["total"]["ciede2000_p95"].value == pytest.approx(p95, rel=1e-9)
    assert measured["total"]["rmse"].value == pytest.approx(
        stats.squared_bias(p.images, p.truths, mask=mask).value, rel=1e-12)


def test_2b_readings_follow_the_registry():
    """rmse is read as a root, psnr as PSNR of the mean squared error (its ends swap), a
    name outside the registry is refused (KeyError), not read as something else."""
    p = pairs()
    mask = np.ones(p.truths.shape[1:3], dtype=bool)
    measured = compare.measure_pairs(p, {"total": mask})["total"]
    rmse = compare.reading("rmse", measured["rmse"])
    assert rmse["value"] == pytest.approx(math.sqrt(max(measured["rmse"].value, 0.0)))
    psnr = compare.reading("psnr", measured["psnr"])
    assert psnr["value"] == pytest.approx(10 * math.log10(1 / measured["psnr"].value))
    assert psnr["low"] <= psnr["value"] <= psnr["high"]
    with pytest.raises(KeyError):
        compare.reading("rmse_typo", measured["rmse"])


def test_3_reports_describe_every_figure_from_the_registry():
    """report.metric_info reads the registry (no definitions given); compare's
    definitions cover every figure; a figure with an unknown estimate is refused."""
    for name, f in figures.FIGURES.items():
        info = report.metric_info(name)
        assert info == {"description": f.description, "unit": f.unit, "better": f.better}
    assert report.metric_info("psnr@seam")["better"] == "higher"
    assert set(compare.figure_definitions()) == set(figures.FIGURES)
    with pytest.raises(ValueError, match="'guess' is none of"):
        figures.Figure("x", "x", "1", estimate="guess")
