"""Tests of mi_envmap.measure.aliasing: raster aliasing and temporal flicker on synthetic inputs
whose values are known by hand (a checker against its blur, static and flickering frame
sequences); the lat-long orientation of the direction-space heatmaps; uniform directions."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mi_envmap.maps import sampling
from mi_envmap.measure import aliasing as A
from mi_envmap.errors import InputError


def _checker(h, w, cell):
    y, x = np.mgrid[0:h, 0:w]
    c = (((y // cell) + (x // cell)) % 2).astype(np.float64)
    return np.repeat(c[..., None], 3, axis=2)


def _centres_and_box(fine, factor):
    """What a 1-spp pixel-centre render and a supersampled render see of a fine image:
    the sub-pixel at each pixel's centre, and the pixel's box average."""
    h, w = fine.shape[0] // factor, fine.shape[1] // factor
    centres = fine[factor // 2::factor, factor // 2::factor]
    box = fine.reshape(h, factor, w, factor, 3).mean(axis=(1, 3))
    return centres, box


# 1. A checker of one-pixel cells against its blur (0.5 everywhere): RMS 0.5 exactly,
#    relative 1, and the map is 0.5 at every pixel.
def test_1_raster_aliasing_of_a_checker_hand_value():
    checker = _checker(8, 12, 1)
    blur = np.full_like(checker, 0.5)
    fig = A.raster_aliasing(checker, blur)
    assert fig.rms == pytest.approx(0.5, rel=1e-15)
    assert fig.relative == pytest.approx(1.0, rel=1e-15)
    np.testing.assert_allclose(fig.map, 0.5, rtol=1e-15)
    assert fig.map.shape == (8, 12)
    assert A.raster_aliasing(blur, blur).rms == 0.0


# 2. Finer detail than a pixel aliases; detail several pixels wide only at its edges:
#    sub-pixel checker >> coarse checker > smooth gradient (~0).
def test_2_raster_aliasing_orders_by_frequency():
    factor = 8
    fine = _checker(32 * factor, 32 * factor, 3)          # 3/8 of a pixel per cell
    coarse = _checker(32 * factor, 32 * factor, 4 * factor + 3)
    yy, xx = np.mgrid[0:32 * factor, 0:32 * factor] / (32.0 * factor)
    smooth = np.repeat((0.3 + 0.4 * xx * yy)[..., None], 3, axis=2)
    figures = {name: A.raster_aliasing(*_centres_and_box(img, factor))
               for name, img in (("fine", fine), ("coarse", coarse), ("smooth", smooth))}
    assert figures["fine"].rms > 2 * figures["coarse"].rms
    assert figures["coarse"].rms > 10 * figures["smooth"].rms
    assert figures["smooth"].rms < 1e-3
    # the coarse checker's aliasing lies on its cell edges only
    m = figures["coarse"].map
    assert (m == 0).mean() > 0.5


# 3. Temporal flicker: 0 for a static sequence; an alternating +-0.1 flicker steps by
#    0.2 each frame, so F = 0.2; the map shows where.
def test_3_flicker_static_and_alternating():
    rng = np.random.default_rng(3)
    base = rng.uniform(0.2, 0.8, size=(6, 10, 3))
    static = np.stack([base] * 5)
    assert A.temporal_flicker(static).value == 0.0
    flick = np.stack([base + 0.1 * (-1) ** k for k in range(5)])
    fig = A.temporal_flicker(flick)
    assert fig.value == pytest.approx(0.2, rel=1e-12)
    np.testing.assert_allclose(fig.per_step, 0.2, rtol=1e-12)
    np.testing.assert_allclose(fig.map, 0.2, rtol=1e-12)
    # flicker confined to a quarter of the pixels: RMS over pixels sqrt(1/4) as large
    part = np.stack([base] * 5)
    part[1::2, :3, :5] += 0.2
    assert A.temporal_flicker(part).value == pytest.approx(0.2 * math.sqrt(15 / 60), rel=1e-12)
    assert A.temporal_flicker(part).map[4, 7] == 0.0


# 4. Against the ground truth: smooth motion (common to both) and a constant bias do
#    not count as error flicker; the configuration's own flicker does.
def test_4_flicker_against_ground_truth():
    k = np.arange(8)[:, None, None, None]
    x = np.linspace(0, 1, 16)[None, None, :, None]
    truth = np.broadcast_to(0.5 + 0.3 * np.sin(2 * np.pi * (x + 0.02 * k)), (8, 4, 16, 3)).copy()
    biased = truth + 0.05
    assert A.error_flicker(biased, truth).value == pytest.approx(0.0, abs=1e-15)
    assert A.flicker_excess(biased, truth) == pytest.approx(0.0, abs=1e-12)
    flickering = truth + 0.02 * (-1.0) ** k
    assert A.error_flicker(flickering, truth).value == pytest.approx(0.04, rel=1e-12)
    excess = A.flicker_excess(flickering, truth)
    assert excess == pytest.approx(A.temporal_flicker(flickering).value
                                   - A.temporal_flicker(truth).value, rel=1e-15)
    assert excess > 0.0
    # a configuration that blurs the motion away flickers less than the truth
    assert A.flicker_excess(np.stack([truth.mean(axis=0)] * 8), truth) < 0.0


# 5. The lat-long orientation of the heatmaps is Mitsuba's envmap: u = atan2(x, -z) / 2 pi,
#    v = theta / pi (+Y top, +Z centre), the same as mi_envmap.param.latlong.
def test_5_latlong_convention_matches_param(variant):
    import mitsuba as mi

    from mi_envmap.param.latlong import direction_to_latlong

    uv = A.directions_to_latlong_uv(np.array([[0, 0, 1.0], [0, 1.0, 0], [0, -1.0, 0],
                                              [1.0, 0, 0], [0, 0, -1.0]]))
    np.testing.assert_allclose(uv[:3, 1], [0.5, 0.0, 1.0], atol=1e-15)   # u: any at a pole
    assert uv[0, 0] == 0.5
    np.testing.assert_allclose(uv[3:], [[0.25, 0.5], [0.0, 0.5]], atol=1e-15)
    d = sampling.uniform_directions(2000, seed=7)
    theirs = direction_to_latlong(mi.Vector3f(d[:, 0], d[:, 1], d[:, 2]))
    ours = A.directions_to_latlong_uv(d)
    du = np.abs(ours[:, 0] - np.asarray(theirs.x))
    np.testing.assert_array_less(np.minimum(du, 1 - du), 1e-5)
    np.testing.assert_allclose(ours[:, 1], np.asarray(theirs.y), atol=1e-5)


# 6. Uniform directions are unit vectors, reproducible, with no preferred side.
def test_6_uniform_directions():
    d = sampling.uniform_directions(100000, seed=1)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0, rtol=1e-12)
    np.testing.assert_array_equal(d[:10], sampling.uniform_directions(10, seed=1))
    assert np.abs(d.mean(axis=0)).max() < 0.01
    np.testing.assert_allclose(np.square(d).mean(axis=0), 1 / 3, atol=0.01)


# 7. Bad input is an InputError that says what is wrong.
def test_7_input_errors():
    img = np.zeros((4, 4, 3))
    with pytest.raises(InputError, match="differ in shape"):
        A.raster_aliasing(img, np.zeros((4, 5, 3)))
    with pytest.raises(InputError, match="at least 2 frames"):
        A.temporal_flicker(img[None])
    with pytest.raises(InputError, match=r"\(K, H, W, 3\)"):
        A.temporal_flicker(img)
    frames = np.stack([img, img])
    frames[1, 0, 0, 0] = np.inf
    with pytest.raises(InputError, match="frame 1"):
        A.temporal_flicker(frames)
    with pytest.raises(InputError, match="differ in shape"):
        A.error_flicker(np.zeros((3, 4, 4, 3)), np.zeros((2, 4, 4, 3)))
    with pytest.raises(InputError, match="positive integer"):
        sampling.uniform_directions(0)
