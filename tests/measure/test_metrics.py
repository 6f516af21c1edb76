"""Tests of mi_envmap.measure.metrics: each metric against hand-computed values, FLIP and
CIEDE2000 against the flip-evaluator and colour-science packages called directly, the
masked metrics, the per-pixel maps, the registry and the noise floor."""

from __future__ import annotations

import inspect
import math

import numpy as np
import pytest

from mi_envmap.measure import metrics as M
from mi_envmap.errors import InputError


def _rng_images(shape=(24, 32, 3), seed=0):
    rng = np.random.default_rng(seed)
    b = rng.gamma(2.0, 0.4, size=shape)
    a = b * rng.uniform(0.7, 1.3, size=shape) + rng.normal(0.0, 0.05, size=shape)
    return np.maximum(a, 0.0), b


# 1. RMSE: sqrt of the mean over pixels and channels.
def test_1_rmse_hand_value():
    a = np.zeros((1, 2, 3))
    b = np.array([[[1.0, 2.0, 2.0], [0.0, 0.0, 0.0]]])
    assert M.rmse(a, b) == pytest.approx(math.sqrt(9.0 / 6.0), rel=1e-15)
    assert M.rmse(b, a) == M.rmse(a, b)


# 2. relMSE with eps = 1e-2, relative to the reference only.
def test_2_relmse_hand_value_and_eps():
    a = np.array([[[1.0, 1.0, 1.0]]])
    b = np.array([[[0.0, 1.0, 2.0]]])
    expected = (1.0 / 0.01 + 0.0 / 1.01 + 1.0 / 4.01) / 3.0
    assert M.RELMSE_EPS == 1e-2
    assert M.relmse(a, b) == pytest.approx(expected, rel=1e-14)
    assert M.relmse(b, a) == pytest.approx((1 / 1.01 + 0 + 1 / 1.01) / 3.0, rel=1e-14)


# 3. SMAPE: symmetric, eps = 1e-2, below 2.
def test_3_smape_hand_value_and_range():
    a = np.array([[[1.0, 0.0, 3.0]]])
    b = np.array([[[0.0, 0.0, 1.0]]])
    expected = (2.0 / 1.01 + 0.0 + 4.0 / 4.01) / 3.0
    assert M.smape(a, b) == pytest.approx(expected, rel=1e-14)
    assert M.smape(b, a) == pytest.approx(expected, rel=1e-14)
    big = np.full((2, 2, 3), 1e6)
    assert M.smape(big, np.zeros((2, 2, 3))) < 2.0


# 4. The tone map: exposure, clamp, sRGB encoding; PSNR with peak 1.
def test_4_tonemap_and_psnr_hand_values():
    assert M.tonemap(np.array(0.5)) == pytest.approx(1.055 * 0.5 ** (1 / 2.4) - 0.055, rel=1e-14)
    assert M.tonemap(np.array(0.002)) == pytest.approx(12.92 * 0.002, rel=1e-14)
    assert M.tonemap(np.array(4.0), exposure=-3.0) == M.tonemap(np.array(0.5))
    np.testing.assert_allclose(M.tonemap(np.array([-1.0, 7.0])), [0.0, 1.0], rtol=0, atol=1e-15)
    # half the pixels white (T = 1) against black (T = 0): MSE 1/2, PSNR 10 log10 2
    a = np.zeros((2, 2, 3))
    a[0] = 5.0
    assert M.psnr(a, np.zeros_like(a)) == pytest.approx(10.0 * math.log10(2.0), rel=1e-14)
    # exposure matters: at -4 stops 5.0 -> 0.3125, T = 0.6...
    t = 1.055 * (5.0 / 16) ** (1 / 2.4) - 0.055
    assert M.psnr(a, np.zeros_like(a), exposure=-4.0) == pytest.approx(
        10.0 * math.log10(1.0 / (t * t / 2.0)), rel=1e-12)
    assert M.psnr(a, a) == math.inf


# 5. Identical images: every error is 0 (PSNR +inf).
def test_5_identical_images_give_zero():
    _, b = _rng_images()
    values = M.compute_metrics(b, b)
    for name, v in values.items():
        if M.METRICS[name].better == "higher":
            assert v == math.inf, name
        else:
            assert v == 0.0, name


# 6. HDR-FLIP: the same numbers as flip_evaluator called directly.
def test_6_flip_matches_flip_evaluator():
    import flip_evaluator

    a, b = _rng_images(seed=3)
    direct_map, direct_mean, _ = flip_evaluator.evaluate(
        b.astype(np.float32), a.astype(np.float32), "HDR", applyMagma=False)
    ours = M.flip_map(a, b)
    assert ours.shape == a.shape[:2]
    np.testing.assert_allclose(ours, direct_map[..., 0], rtol=0, atol=1e-7)
    assert M.flip(a, b) == pytest.approx(direct_mean, rel=1e-5)
    assert 0.0 < M.flip(a, b) < 1.0
    # another viewing condition changes the value and is passed through
    _, mean_30, _ = flip_evaluator.evaluate(b.astype(np.float32), a.astype(np.float32), "HDR",
                                            applyMagma=False, parameters={"ppd": 30.0})
    assert M.flip(a, b, ppd=30.0) == pytest.approx(mean_30, rel=1e-5)
    assert M.flip(a, b, ppd=30.0) != pytest.approx(M.flip(a, b), rel=1e-3)


# 7. FLIP on a black reference: a value, not the end of the process (FLIP exits there).
def test_7_flip_black_reference_and_negative_values():
    b = np.zeros((8, 8, 3))
    a = np.full((8, 8, 3), 0.5)
    v = M.flip(a, b)
    assert 0.0 < v <= 1.0
    assert M.flip(b, b) == 0.0
    # nearly black (FLIP's own exposure range fails below FLT_EPSILON = 1.19e-7)
    tiny = b.copy()
    tiny[2, 2] = 1e-7
    assert 0.0 < M.flip(a, tiny) <= 1.0
    # negative radiance is clamped to 0 before FLIP
    assert M.flip(-a, b) == 0.0


# 7b. FLIP's OpenMP threads sleep while they wait (OMP_WAIT_POLICY=PASSIVE, which the
# OpenMP runtime reports with OMP_DISPLAY_ENV when FLIP loads it), unless the user
# named a policy: then that one (the negative control, which shows the check reads it).
@pytest.mark.parametrize("user_policy, seen", [(None, "PASSIVE"), ("ACTIVE", "ACTIVE")])
def test_7b_flip_threads_wait_passively(user_policy, seen):
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}
    env["OMP_DISPLAY_ENV"] = "TRUE"
    if user_policy:
        env["OMP_WAIT_POLICY"] = user_policy
    code = ("import numpy as np; from mi_envmap.measure import metrics as M; "
            "a = np.ones((8, 8, 3)); print(M.flip_map(1.5 * a, a).max() > 0)")
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.strip() == "True"
    assert f"OMP_WAIT_POLICY = '{seen}'" in proc.stderr


# 8. CIEDE2000 by hand: white against black is dE00 = 100; 18 % grey against black
#    follows the lightness term alone (S_L of Sharma et al. 2005).
def test_8_ciede2000_hand_values():
    white, black = np.ones((2, 2, 3)), np.zeros((2, 2, 3))
    assert M.ciede2000_mean(white, black) == pytest.approx(100.0, abs=1e-6)
    assert M.ciede2000_max(8.0 * white, black) == pytest.approx(100.0, abs=1e-6)  # clamped
    grey = np.full((1, 1, 3), 0.18)
    L = 116.0 * 0.18 ** (1 / 3) - 16.0
    Lbar = L / 2.0
    S_L = 1.0 + 0.015 * (Lbar - 50.0) ** 2 / math.sqrt(20.0 + (Lbar - 50.0) ** 2)
    assert M.ciede2000_mean(grey, np.zeros_like(grey)) == pytest.approx(L / S_L, rel=1e-4)


# 9. CIEDE2000 mean / p95 / max: colour-science called directly on the tone-mapped
#    images (through the sRGB-encoded route, decoding again).
def test_9_ciede2000_matches_colour_science():
    import colour

    a, b = _rng_images(seed=5)
    exposure = -1.0

    def lab(x):
        encoded = M.tonemap(x, exposure)
        return colour.XYZ_to_Lab(colour.sRGB_to_XYZ(encoded, apply_cctf_decoding=True),
                                 colour.CCS_ILLUMINANTS["CIE 1931 2 Degree Standard Observer"]["D65"])

    direct = colour.delta_E(lab(a), lab(b), method="CIE 2000")
    ours = M.ciede2000_map(a, b, exposure=exposure)
    np.testing.assert_allclose(ours, direct, rtol=1e-6, atol=1e-6)
    assert M.ciede2000_mean(a, b, exposure) == pytest.approx(direct.mean(), rel=1e-6)
    assert M.ciede2000_p95(a, b, exposure) == pytest.approx(np.percentile(direct, 95), rel=1e-6)
    assert M.ciede2000_max(a, b, exposure) == pytest.approx(direct.max(), rel=1e-6)


# 10. Per-pixel maps: hand values, and their means are the metrics.
def test_10_pixel_maps():
    a = np.zeros((1, 2, 3))
    b = np.array([[[1.0, 2.0, 3.0], [0.0, 0.0, -3.0]]])
    np.testing.assert_allclose(M.abs_error_map(a, b), [[2.0, 1.0]])
    np.testing.assert_allclose(M.rel_squared_error_map(a, b),
                               [[(1 / 1.01 + 4 / 4.01 + 9 / 9.01) / 3, 9 / 9.01 / 3]])
    a, b = _rng_images(seed=7)
    assert M.rel_squared_error_map(a, b).mean() == pytest.approx(M.relmse(a, b), rel=1e-14)
    assert np.sqrt(M.squared_error_map(a, b).mean()) == pytest.approx(M.rmse(a, b), rel=1e-14)
    assert M.smape_map(a, b).mean() == pytest.approx(M.smape(a, b), rel=1e-14)


# 11. Masked metrics: the error of the selected pixels only; FLIP's map is taken on
#     the whole image first.
def test_11_masked():
    a, b = _rng_images(seed=9)
    mask = np.zeros(a.shape[:2], dtype=bool)
    mask[4:10, 6:20] = True
    sub_a, sub_b = a[4:10, 6:20], b[4:10, 6:20]
    for name in ("rmse", "relmse", "smape", "psnr", "ciede2000_mean", "ciede2000_max"):
        assert M.masked(name, mask)(a, b) == pytest.approx(M.METRICS[name](sub_a, sub_b),
                                                           rel=1e-12), name
    assert M.masked(M.rmse, mask)(a, b) == M.masked("rmse", mask)(a, b)
    assert M.masked("flip", mask)(a, b) == pytest.approx(M.flip_map(a, b)[mask].mean(), rel=1e-12)
    # an error confined to the masked pixels shows there in full
    c = b.copy()
    c[mask] += 0.5
    assert M.masked("rmse", mask)(c, b) == pytest.approx(0.5, rel=1e-12)
    assert M.masked("rmse", ~mask)(c, b) == 0.0
    assert math.isnan(M.masked("rmse", np.zeros_like(mask))(a, b))
    with pytest.raises(InputError, match="shape"):
        M.masked("rmse", mask[:, :5])(a, b)
    with pytest.raises(InputError, match="boolean"):
        M.masked("rmse", mask.astype(int))


# 12. compute_metrics: every registered metric, the same values as one by one, masks
#     as name@mask.
def test_12_compute_metrics_agrees():
    a, b = _rng_images(seed=11)
    mask = np.zeros(a.shape[:2], dtype=bool)
    mask[::3] = True
    out = M.compute_metrics(a, b, masks={"seam": mask}, exposure=-0.5)
    assert [k for k in out if "@" not in k] == list(M.METRICS)
    assert len(out) == 2 * len(M.METRICS)
    for name, m in M.METRICS.items():
        opts = {"exposure": -0.5} if "exposure" in m.options else {}
        assert out[name] == pytest.approx(m.function(a, b, **opts), rel=1e-12), name
        assert out[f"{name}@seam"] == pytest.approx(M.masked(name, mask)(a, b, **opts),
                                                    rel=1e-12)
    with pytest.raises(InputError, match="unknown metric option"):
        M.compute_metrics(a, b, exposur=1.0)
    with pytest.raises(InputError, match="unknown metric option"):
        M.METRICS["psnr"](a, b, exposur=1.0)
    # an option of another metric is no mistake: PSNR ignores ppd
    assert M.METRICS["psnr"](a, b, ppd=30.0) == M.psnr(a, b)
    with pytest.raises(InputError, match="unknown metric 'mse'"):
        M.compute_metrics(a, b, names=["mse"])


# 13. The noise floor: two references with independent noise; a configuration with
#     common random numbers (the reference's noise) and a small bias sits below it.
def test_13_noise_floor():
    rng = np.random.default_rng(13)
    truth = np.full((64, 64, 3), 1.0)
    sigma = 0.05
    noise_a = rng.normal(0, sigma, truth.shape)
    ref_a = truth + noise_a
    ref_b = truth + rng.normal(0, sigma, truth.shape)
    floor = M.noise_floor(ref_a, ref_b, "rmse")
    assert floor == M.rmse(ref_a, ref_b)
    assert floor == pytest.approx(sigma * math.sqrt(2.0), rel=0.03)
    config = truth + 0.01 + noise_a      # same seed as ref_a: the noise cancels
    assert M.rmse(config, ref_a) == pytest.approx(0.01, rel=1e-9)
    assert M.rmse(config, ref_a) < floor
    assert M.noise_floor(ref_a, ref_b, M.relmse) == M.relmse(ref_a, ref_b)
    mask = np.zeros((64, 64), dtype=bool)
    mask[:8] = True
    assert M.noise_floor(ref_a, ref_b, "smape", mask=mask) == M.smape(ref_a[:8], ref_b[:8])


# 14. The registry: the eight metrics, each function made from its entry and
#     documented with domain, range and unit.
def test_14_registry():
    assert list(M.METRICS) == ["rmse", "relmse", "smape", "psnr", "flip",
                               "ciede2000_mean", "ciede2000_p95", "ciede2000_max"]
    for name, m in M.METRICS.items():
        assert m.name == name and m.description and m.unit and m.better in ("lower", "higher")
        doc = m.function.__doc__
        assert "Parameters" in doc and "Returns" in doc and "in [" in doc, name
        assert M.get_metric(name) is m and M.get_metric(m.function) is m
        assert getattr(M, name) is m.function and f"``{name}``" in M.__doc__  # made by the entry
        assert list(inspect.signature(m.function).parameters) == ["image", "reference", *m.options]
    with pytest.raises(TypeError):
        M.rmse(np.zeros((1, 1, 3)), np.zeros((1, 1, 3)), 0.0)  # rmse takes no option
    assert M.METRICS["psnr"].better == "higher"
    with pytest.raises(InputError, match="unknown metric"):
        M.get_metric("ssim")


# 15. Bad input is an InputError that says what is wrong.
def test_15_input_errors():
    a = np.zeros((4, 4, 3))
    with pytest.raises(InputError, match="differ in shape"):
        M.rmse(a, np.zeros((4, 5, 3)))
    with pytest.raises(InputError, match=r"\(H, W, 3\)"):
        M.rmse(np.zeros((4, 4)), np.zeros((4, 4)))
    bad = a.copy()
    bad[2, 1, 0] = np.nan
    with pytest.raises(InputError, match=r"1 pixel\(s\) are NaN or infinite, the first at "
                                         r"\(row 2, col 1\)"):
        M.smape(bad, a)
    with pytest.raises(InputError, match="pixels per degree"):
        M.flip(a, a, ppd=0.0)
