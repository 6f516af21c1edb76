"""Tests of mi_envmap.measure.stats on synthetic seed pairs whose bias is known.

1. The unbiased squared bias recovers a known added error within its interval where the
   plain MSE is far above it; the relative form likewise, and reusing the product's own
   truth in the denominator (the mistake it avoids) is biased.
2. Coverage of the intervals over 200 repetitions: the bootstrap and, where the bias
   dominates, the jackknife near 95 %; where the noise dominates the jackknife is
   conservative by the factor theory gives, 2 (K - 1) / (K - 2); the bootstrap's
   small-sample form.
3. The noise floor: its squared bias holds 0, its noise level is 2 sigma^2.
4. Rankings: clear biases give the same strict order on two disjoint seed sets; equal
   biases are ties; a bias-free configuration is indistinguishable from the truth; Holm.
5. Kendall's tau-b and Student's t against scipy; the jackknife of a pair mean, and of
   one number per pair, is the classical t interval; summaries survive JSON; mistakes
   raise InputError.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy import stats as scipy_stats

from mi_envmap.measure import stats as S
from mi_envmap.errors import InputError

K = 4
SHAPE = (32, 32, 3)


def _pairs(bias, sigma, rng, k=K, shape=SHAPE):
    """K seed pairs: truth = scene + noise; config = truth + bias + its own noise (common
    random numbers: the truth's noise cancels in the difference)."""
    scene = 1.0 + 0.5 * np.sin(np.arange(shape[1]) / 3.0)[None, :, None] * np.ones(shape)
    truth = scene + 0.5 * rng.standard_normal((k, *shape))
    config = truth + bias + sigma * rng.standard_normal((k, *shape))
    return config, truth


def _perturbation(amplitude, shape=SHAPE):
    rows, cols = np.indices(shape[:2])
    return amplitude * np.cos(rows / 5.0)[..., None] * np.cos(cols / 7.0)[..., None] * np.array([1.0, 0.5, -1.0])


# 1a. A known added error, 30 times below the noise variance, is recovered and resolved
# (its interval excludes 0); the plain MSE lies far above it.
def test_1a_unbiased_estimator_recovers_added_error_where_plain_mse_does_not():
    rng = np.random.default_rng(12)
    shape = (64, 64, 3)
    p = _perturbation(0.2, shape)
    target = float(np.square(p).mean())  # 0.0075
    config, truth = _pairs(p, 0.5, rng, shape=shape)
    est = S.interval(S.squared_bias(config, truth))
    assert est.includes(target) and est.low > 0.0
    plain = S.interval(S.pair_mean(np.square(config - truth).mean(axis=-1)))
    assert plain.low > 25.0 * target  # the noise variance, 0.25, swamps it
    rms = S.rms_reading(est)
    assert rms.low <= math.sqrt(target) <= rms.high
    assert rms.value == pytest.approx(math.sqrt(max(est.value, 0.0)))


# 1b. The same within a mask: the perturbation only where the mask is set.
def test_1b_mask_restricts_the_estimate():
    rng = np.random.default_rng(13)
    mask = np.zeros(SHAPE[:2], dtype=bool)
    mask[8:24, 4:28] = True
    p = np.where(mask[..., None], 0.3, 0.0)
    config, truth = _pairs(p, 1.0, rng)
    inside = S.interval(S.squared_bias(config, truth, mask=mask))
    outside = S.interval(S.squared_bias(config, truth, mask=~mask))
    assert inside.includes(0.09) and inside.low > 0.0
    assert outside.includes(0.0)


# 1c. The relative form: unbiased with a denominator from a third pair; the product's own
# truth in the denominator (correlated with its noise) is biased.
def test_1c_relative_squared_bias_and_the_reused_denominator():
    rng = np.random.default_rng(14)
    shape, k, eps, level, sigma_truth = (64, 64, 3), 8, 1e-2, 0.5, 0.1
    p = 0.05 * (1.2 + _perturbation(1.0, shape))                     # positive, 0.01 .. 0.11
    truth = level + sigma_truth * rng.standard_normal((k, *shape))  # independent noise per pair
    config = level + p + 0.1 * rng.standard_normal((k, *shape))     # no common numbers here
    mean_weight = np.mean(1.0 / (np.square(level + sigma_truth * rng.standard_normal(2_000_000)) + eps))
    target = float(np.square(p).mean() * mean_weight)
    est = S.interval(S.relative_squared_bias(config, truth, eps=eps))
    assert est.includes(target)
    d = config - truth
    reused = np.mean([(d[a] * d[b] / (np.square(truth[a]) + eps)).mean()
                      for a in range(k) for b in range(k) if a != b])
    assert not est.includes(reused) and reused > 1.4 * target
    np.testing.assert_allclose(S.relative_squared_bias_map(config, truth, eps).mean(), est.value, rtol=1e-12)


# 1d. The per-pixel map is the mean over couples, written out.
def test_1d_squared_bias_map_by_hand():
    rng = np.random.default_rng(15)
    c, g = rng.standard_normal((2, 3, 4, 5, 2))
    d = c - g
    by_hand = np.mean([d[a] * d[b] for a in range(3) for b in range(a + 1, 3)], axis=0).mean(axis=-1)
    np.testing.assert_allclose(S.squared_bias_map(c, g), by_hand, rtol=1e-12)


def _coverage(bias, method, seed, reps=200):
    rng = np.random.default_rng(seed)
    target = float(np.square(bias).mean())
    hits, values, variances = 0, [], []
    for _ in range(reps):
        config, truth = _pairs(bias, 1.0, rng)
        est = S.interval(S.squared_bias(config, truth), method)
        hits += est.includes(target)
        values.append(est.value)
        variances.append(est.standard_error ** 2)
    return hits / reps, float(np.mean(variances) / np.var(values))


# 2a. Bias above the noise: both intervals near 95 %, their variances near the truth's.
@pytest.mark.parametrize("method", S.METHODS)
def test_2a_coverage_where_the_bias_dominates(method):
    coverage, ratio = _coverage(np.full(SHAPE, 2.0), method, seed=20)
    assert 0.90 <= coverage <= 0.99
    assert 0.7 <= ratio <= 1.4


# 2b. Bias far below the noise: the bootstrap stays near 95 %; the jackknife covers more,
# its variance 2 (K - 1) / (K - 2) = 3 times the true one (the degenerate U-statistic).
def test_2b_coverage_where_the_noise_dominates():
    bias = _perturbation(0.1)
    coverage, ratio = _coverage(bias, "bootstrap", seed=21)
    assert 0.90 <= coverage <= 0.99 and 0.7 <= ratio <= 1.4
    coverage, ratio = _coverage(bias, "jackknife", seed=22)
    assert 0.95 <= coverage
    assert 2.0 <= ratio <= 4.5  # 3 in theory; 200 repetitions estimate var(S) to ~10 %


# 2c. The bootstrap is reproducible by its seed and uses only blocks that hold masked pixels.
def test_2c_bootstrap_is_reproducible_and_respects_the_mask():
    rng = np.random.default_rng(23)
    config, truth = _pairs(_perturbation(0.5), 1.0, rng)
    s = S.squared_bias(config, truth)
    a, b = S.interval(s, "bootstrap", seed=3), S.interval(s, "bootstrap", seed=3)
    assert (a.low, a.high) == (b.low, b.high)
    assert S.interval(s, "bootstrap", seed=4).low != a.low
    one_block = np.zeros(SHAPE[:2], dtype=bool)
    one_block[:8, :8] = True
    with pytest.raises(InputError, match="at least 2 blocks"):
        S.interval(S.squared_bias(config, truth, mask=one_block), "bootstrap")
    assert S.squared_bias(config, truth, mask=one_block).block_counts.sum() == 64


# 2d. With equal blocks the bootstrap is the classical t interval of the block means:
# standard error s / sqrt(n) (not the plug-in's sqrt((n - 1) / n) of it), n - 1 dof.
def test_2d_bootstrap_is_the_t_interval_of_block_means():
    rng = np.random.default_rng(24)
    config, truth = _pairs(_perturbation(0.5, (16, 16, 3)), 1.0, rng, shape=(16, 16, 3))
    s = S.squared_bias(config, truth)
    block_means = s.block_sums / s.block_counts
    assert block_means.size == 4
    est = S.interval(s, "bootstrap", resamples=40_000)
    assert est.standard_error == pytest.approx(scipy_stats.sem(block_means), rel=0.02)
    assert (est.high - est.value) / est.standard_error == pytest.approx(scipy_stats.t.ppf(0.975, 3), rel=1e-9)


# 3. Truth against truth: no bias, and the plain noise level 2 sigma^2.
def test_3_noise_floor():
    rng = np.random.default_rng(30)
    scene = np.ones((K, *SHAPE))
    a = scene + 0.4 * rng.standard_normal((K, *SHAPE))
    b = scene + 0.4 * rng.standard_normal((K, *SHAPE))
    floor = S.noise_floor(a, b)
    assert S.interval(floor.squared_bias).includes(0.0)
    assert S.interval(floor.noise).includes(2 * 0.16)
    assert floor.noise.unbiased is False and floor.squared_bias.unbiased is True


def _configurations(biases, seed):
    """Configurations on the same seed pairs (one truth), each with its own noise."""
    rng = np.random.default_rng(seed)
    _, truth = _pairs(0.0, 0.0, rng)
    return {name: S.squared_bias(truth + b + 0.5 * rng.standard_normal(truth.shape), truth)
            for name, b in biases.items()}


# 4a. Clearly different biases: one strict order, the same on two disjoint seed sets.
def test_4a_ranking_agrees_across_disjoint_seed_sets():
    biases = {"a": 0.2, "b": 0.3, "c": 0.4, "d": 0.5, "e": 0.6}
    first, second = (S.rank(_configurations(biases, seed)) for seed in (40, 41))
    for r in (first, second):
        assert [g.members for g in r.groups] == [("a",), ("b",), ("c",), ("d",), ("e",)]
        assert all(c.significant for c in r.comparisons) and len(r.comparisons) == 10
    assert S.ranking_tau(first, second) == 1.0
    assert first.text() == "a < b < c < d < e"


# 4b. Equal biases are ties; no bias is indistinguishable from the truth where its
# interval's upper end lies below the threshold, and unresolved (ranked, not set apart)
# where the threshold is below it; a pair mean at the noise floor is unresolved, never
# indistinguishable.
def test_4b_ties_and_indistinguishable():
    biases = {"zero": 0.0, "p": 0.3, "q": 0.3, "r": 0.3, "big": 0.6}
    for seed in (42, 43):
        summaries = _configurations(biases, seed)
        r = S.rank(summaries, threshold=0.02)          # a bias of 0.14 counts as none
        assert r.groups[0].indistinguishable and r.groups[0].members == ("zero",)
        assert "below 0.02" in r.groups[0].reason and r.verdicts["zero"].kind == "indistinguishable"
        assert set(r.groups[1].members) == {"p", "q", "r"} and not r.groups[1].indistinguishable
        assert r.groups[2].members == ("big",)
        assert "tied with" in r.groups[1].reason
        assert all(c.a != "zero" and c.b != "zero" for c in r.comparisons)
        assert {r.verdicts[n].kind for n in ("p", "q", "r", "big")} == {"resolved"}
        # control: a threshold below zero's upper end leaves it unresolved and ranked first
        tight = S.rank(summaries, threshold=1e-9)
        assert not any(g.indistinguishable for g in tight.groups) and "zero" in tight.groups[0].members
        assert tight.verdicts["zero"].kind == "unresolved" and "seed pairs x spp" in tight.verdicts["zero"].reason
    rng = np.random.default_rng(45)
    floor = S.pair_mean(rng.uniform(0.0, 1.0, (K, 32, 32)))
    at_floor = S.pair_mean(rng.uniform(0.0, 1.0, (K, 32, 32)))
    above = S.pair_mean(rng.uniform(0.5, 1.5, (K, 32, 32)))
    r = S.rank({"at": at_floor, "above": above}, floor=floor, threshold=10.0)
    assert not any(g.indistinguishable for g in r.groups)
    assert r.verdicts["at"].kind == "unresolved" and "noise floor" in r.verdicts["at"].reason
    assert r.verdicts["above"].kind == "resolved"


# 4d. The wording rule on constructed intervals: indistinguishable only below the
# threshold, an interval merely wide (holding 0) unresolved with what would resolve it,
# one that excludes 0 resolved. Control: the old rule ("holds 0: indistinguishable")
# calls the merely wide interval indistinguishable, which this rule does not.
@pytest.mark.parametrize("low, value, high, threshold, kind", [
    (-0.5, -0.1, 0.3, 1.0, "indistinguishable"),     # holds 0, whole interval below 1
    (0.005, 0.01, 0.02, 0.1, "indistinguishable"),   # excludes 0 but negligible
    (-5.0, 0.2, 5.0, 0.1, "unresolved"),             # merely wide
    (-0.5, -0.1, 0.3, 0.1, "unresolved"),            # below the noise, not below the threshold
    (0.2, 0.5, 0.8, 0.1, "resolved"),
    (0.2, 0.5, 0.8, math.nan, "resolved"),
    (-0.2, 0.5, 1.2, math.nan, "unresolved"),
])
def test_4d_verdicts_on_constructed_intervals(low, value, high, threshold, kind):
    e = S.Estimate(value, low, high, (high - low) / 4, 0.95, "jackknife")
    v = S.verdict(e, True, threshold)
    assert v.kind == kind
    if kind == "unresolved":
        assert "would resolve it" in v.reason
    old_rule = "indistinguishable" if low <= 0.0 else "resolved"
    if (low, high, threshold) == (-5.0, 5.0, 0.1):
        assert old_rule != v.kind      # control: the rule it replaces reads this backwards
    wide = S.verdict(S.Estimate(0.2, -5.0, 5.0, 2.5, 0.95, "jackknife"), True, 0.1)
    assert "at least 25 x the seed pairs x spp" in wide.reason
    # a negative estimate reads as 0 with its bound, in squared units and as an RMS
    reading = S.rms_reading(S.Estimate(-0.09, -0.25, 0.1156, 0.1, 0.95, "jackknife"))
    assert (reading.value, reading.low) == (0.0, 0.0) and reading.high == pytest.approx(0.34)


# 4c. Holm's adjustment by hand; a lone comparison is not adjusted.
def test_4c_holm_and_compare():
    np.testing.assert_allclose(S.holm([0.01, 0.04, 0.03, 0.005]), [0.03, 0.06, 0.06, 0.02], rtol=1e-12)
    s = _configurations({"a": 0.1, "b": 0.4}, 46)
    c = S.compare(s["a"], s["b"], names=("a", "b"))
    assert c.significant and c.difference.high < 0 and c.p_holm == c.p_value
    assert S.compare(s["a"], s["a"]).p_value == 1.0


# 5a. Kendall's tau-b, ties included, is scipy's.
def test_5a_kendall_tau_against_scipy():
    rng = np.random.default_rng(50)
    for _ in range(20):
        x, y = rng.integers(0, 4, size=9), rng.integers(0, 5, size=9)
        assert S.kendall_tau(x, y) == pytest.approx(scipy_stats.kendalltau(x, y).statistic, abs=1e-12)
    assert S.kendall_tau([1, 2, 3, 4, 5, 6], [1, 2, 3, 4, 6, 5]) == pytest.approx(13 / 15)
    assert math.isnan(S.kendall_tau([1, 1, 1], [1, 2, 3]))


# 5b. Student's t CDF and quantile are scipy's.
@pytest.mark.parametrize("dof", [1, 2, 3, 4, 7, 30, math.inf])
def test_5b_student_t_against_scipy(dof):
    for t in (-6.0, -1.2, 0.0, 0.3, 2.5):
        assert S.student_t_cdf(t, dof) == pytest.approx(scipy_stats.t.cdf(t, dof), abs=1e-12)
    for p in (0.01, 0.5, 0.975):
        assert S.student_t_quantile(p, dof) == pytest.approx(scipy_stats.t.ppf(p, dof), rel=1e-9, abs=1e-12)


# 5c. The jackknife of a mean over pairs is the classical t interval of the pair means.
def test_5c_pair_mean_jackknife_is_the_t_interval():
    rng = np.random.default_rng(51)
    maps = rng.gamma(2.0, 0.1, size=(5, 16, 16))
    est = S.interval(S.pair_mean(maps))
    low, high = scipy_stats.t.interval(0.95, 4, loc=maps.mean(), scale=scipy_stats.sem(maps.mean(axis=(1, 2))))
    assert (est.low, est.high) == pytest.approx((low, high), rel=1e-10)


# 5c'. A figure of one number per pair: its jackknife is the t interval of the K numbers;
# two of them compare pair by pair; the bootstrap, which has no blocks to draw, refuses.
def test_5c_pair_values_jackknife_is_the_t_interval():
    rng = np.random.default_rng(54)
    values = rng.normal(3.0, 0.2, size=6)
    est = S.interval(S.pair_values(values))
    low, high = scipy_stats.t.interval(0.95, 5, loc=values.mean(), scale=scipy_stats.sem(values))
    assert (est.low, est.high) == pytest.approx((low, high), rel=1e-10)
    shifted = values + 0.05 + 1e-3 * rng.standard_normal(6)   # the same pairs, a little above
    c = S.compare(S.pair_values(values), S.pair_values(shifted))
    assert c.significant and c.difference.high < 0
    assert not S.compare(S.pair_values(values), S.pair_values(rng.normal(3.0, 0.2, size=6))).significant
    with pytest.raises(InputError, match="no pixel blocks"):
        S.interval(S.pair_values(values), "bootstrap")
    with pytest.raises(InputError, match="NaN"):
        S.pair_values([1.0, math.inf])
    with pytest.raises(InputError, match="same pixel mask"):
        S.difference(S.pair_values(values), S.pair_mean(rng.random((6, 4, 4))))


# 5d. Summaries survive JSON (sweep caches) with the same intervals.
def test_5d_summary_round_trip():
    s = _configurations({"a": 0.2}, 52)["a"]
    back = S.Summary.from_dict(json.loads(json.dumps(s.to_dict())))
    for method in S.METHODS:
        assert S.interval(back, method).to_dict() == S.interval(s, method).to_dict()


# 5e. Mistakes raise InputError with one line.
def test_5e_input_errors():
    rng = np.random.default_rng(53)
    c, g = _pairs(0.0, 1.0, rng)
    with pytest.raises(InputError, match="differ in shape"):
        S.squared_bias(c, g[:, :-1])
    with pytest.raises(InputError, match="at least 2 seed pairs"):
        S.squared_bias(c[:1], g[:1])
    with pytest.raises(InputError, match="jackknife"):
        S.interval(S.squared_bias(c[:2], g[:2]))
    with pytest.raises(InputError, match="at least 3"):
        S.relative_squared_bias(c[:2], g[:2])
    with pytest.raises(InputError, match="selects no pixel"):
        S.squared_bias(c, g, mask=np.zeros(SHAPE[:2], dtype=bool))
    mask = np.ones(SHAPE[:2], dtype=bool)
    mask[0, 0] = False
    with pytest.raises(InputError, match="same pixel mask"):
        S.difference(S.squared_bias(c, g), S.squared_bias(c, g, mask=mask))
    with pytest.raises(InputError, match="unknown interval method"):
        S.interval(S.squared_bias(c, g), "percentile")
    with pytest.raises(InputError, match="NaN"):
        S.squared_bias(np.where(c > 2.5, np.nan, c), g)
    with pytest.raises(InputError, match="level"):
        S.interval(S.squared_bias(c, g), level=95)
