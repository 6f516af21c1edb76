"""What the power-keeping resampling of map files proves: a sun at a random sub-texel
position keeps its power in every parameterization (today's point-sampled bake, the control,
does not), a smooth map agrees with the converged area-filtered bake, a round trip keeps the
power, a disc's corners get none and its rim slivers no spikes, every index stays in range; a
sunsky's sky, refined where it is steep, keeps its power; a pushed constant map stays constant."""

from __future__ import annotations

import math

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

from mi_envmap.maps.envmap import EnvMap, bake
from mi_envmap.param import PARAMETERIZATIONS, get
from mi_envmap.maps.sources import sun_panorama_texels

NAMES = list(PARAMETERIZATIONS)
SUN_RADIANCE = 3e4
SUN_HALF_ANGLE = math.radians(0.25)  # a 0.5-degree sun


def sun_panorama(rows: int, seed: int, sky: float = 1.0) -> tuple[EnvMap, np.ndarray]:
    """A lat-long map of a uniform sky with a 0.5-degree sun of 3e4 at a random direction
    (:func:`mi_envmap.maps.sources.sun_panorama_texels`); and the sun's axis."""
    axis = np.random.default_rng(seed).normal(size=3)
    axis /= np.linalg.norm(axis)
    return EnvMap("latlong", sun_panorama_texels(rows, axis, SUN_RADIANCE, SUN_HALF_ANGLE, sky)), axis


def today(env: EnvMap, name: str, n: int, samples: int = 4) -> EnvMap:
    """The bake before this module: point samples of the bilinear lookup (unrefined)."""
    return bake(env.radiance_function("bilinear"), name, n, samples=samples, refine=False)


def relative_power_error(baked: EnvMap, source: EnvMap) -> float:
    return float(np.abs(baked.power() / source.power() - 1).max())


# 1. a sun at a random sub-texel position keeps its power -------------------------------------
@pytest.mark.parametrize("name", NAMES)
def test_1_sun_keeps_its_power_in_every_parameterization(name):
    env, _ = sun_panorama(256, seed=hash(name) % 1000)
    assert env.texels.max() > 1000  # the sun is there
    for n in (4, 8, 16):
        assert relative_power_error(bake(env, name, n), env) < 1e-3, n


def test_1b_todays_point_sampled_bake_fails_the_same_figure():
    """The control: 4 x 4 samples of the lookup per texel lose or invent the sun's power."""
    env, _ = sun_panorama(256, seed=3)
    worst = max(relative_power_error(today(env, name, n), env) for name in NAMES for n in (4, 8, 16))
    assert worst > 1e-2


# 2. a smooth map agrees with the converged bake of before --------------------------------------
def smooth(d):
    return mi.Color3f(1.0 + 0.5 * d.x + 0.3 * d.y * d.y, 2.0 + d.z, 0.5 + 0.25 * dr.sin(3.0 * d.x) * d.y)


@pytest.mark.parametrize("name", NAMES)
def test_2_smooth_map_converges_to_the_area_filter(name):
    """Against today's bake with 32 x 32 samples (converged): the relative RMS texel error
    is below 5 % at 4 x 4 strata and below 3 % at 16 x 16, falling with the strata unless
    already below 0.2 % (a disc's rim texels converge slowest)."""
    source = bake(smooth, "cube", 48, samples=4)
    converged = today(source, name, 16, samples=32)
    valid = get(name).texel_valid(16)

    def rms(samples):
        rel = (bake(source, name, 16, samples=samples).texels - converged.texels)[valid] / converged.texels[valid]
        return float(np.sqrt(np.mean(rel ** 2)))

    coarse, fine = rms(4), rms(16)
    assert coarse < 0.05 and fine < 0.03 and (fine < 0.8 * coarse or coarse < 2e-3), (coarse, fine)


# 3. round trip ------------------------------------------------------------------------------
@pytest.mark.parametrize("name", NAMES)
def test_3_round_trip_keeps_the_power(name):
    env, _ = sun_panorama(128, seed=11)
    there = bake(env, name, 24 if get(name).even_resolution else 23)
    back = bake(there, "latlong", 128)
    assert relative_power_error(there, env) < 1e-5
    assert relative_power_error(back, env) < 1e-5


# 4. disc maps: nothing off the disc, no spikes on the rim ----------------------------------------
@pytest.mark.parametrize("name", [n for n in NAMES if get(n).invalid_region])
def test_4_constant_map_stays_constant_on_a_disc(name):
    source = EnvMap("cube", np.ones((6, 16, 16, 3), np.float32))
    for n in (8, 31 if not get(name).even_resolution else 32):
        baked = bake(source, name, n)
        valid = get(name).texel_valid(n)
        assert np.all(baked.texels[~valid] == 0.0)
        assert np.abs(baked.texels[valid] - 1.0).max() < 0.25, n
        assert relative_power_error(baked, source) < 1e-5


# 5. rotated frames keep the power -------------------
def test_5_rotated_frames_keep_the_power():
    env, _ = sun_panorama(128, seed=5)
    turned = EnvMap("latlong", env.texels, to_world=mi.ScalarTransform4f().rotate([1, 1, 0], 37))
    baked = bake(turned, "octahedral", 16, to_world=mi.ScalarTransform4f().rotate([0, 0, 1], 11))
    assert relative_power_error(baked, env) < 1e-5


# 6. every gather and scatter index in range -------------------------------------------------
@pytest.mark.slow
def test_6_indices_in_range_under_jit_debug():
    """Dr.Jit's debug mode checks every index: a bake of every parameterization into others
    reports none out of range, nor a pushed bake (rotated, both filters) nor a refined one; the
    control, an out-of-range gather, is reported."""
    env, _ = sun_panorama(32, seed=2)
    fine, _ = sun_panorama(128, seed=2)  # five texels per stratum at cube N = 8: pushed

    def horizon(d):
        return dr.select(d.y > 0.2, mi.Color3f(1.0), mi.Color3f(0.1))  # refined where it steps

    dr.set_flag(dr.JitFlag.Debug, True)
    try:
        for name in NAMES:
            baked = bake(env, name, 6)
            dr.eval(bake(baked, "sphere", 5).texels.sum(), bake(baked, "latlong", 7, filter="nearest").texels.sum())
        for filter in ("bilinear", "nearest"):
            bake(fine, "cube", 8, filter=filter, to_world=mi.ScalarTransform4f().rotate([1, 2, 0], 25))
        bake(horizon, "sphere", 5), bake(horizon, "cube", 6)
        with pytest.raises(RuntimeError, match="out-of-bounds"):
            dr.eval(dr.gather(mi.Float, mi.Float([1.0, 2.0]), mi.UInt32(5)))
    finally:
        dr.set_flag(dr.JitFlag.Debug, False)


# 7. a Mitsuba sunsky emitter keeps its sun ---------------------------------------------------
def sunsky_dict(axis, aperture: float) -> dict:
    """A sunsky turned away from builtin:sunsky's frame, with its own sun and sky."""
    return {"type": "sunsky", "to_world": mi.ScalarTransform4f().rotate([1, 0, 0], -70).rotate([0, 0, 1], 20),
            "sun_direction": [float(c) for c in axis], "sun_aperture": aperture, "turbidity": 4.0,
            "albedo": {"type": "rgb", "value": [0.2, 0.3, 0.4]}}


def converged_power(sky, sun, axis, half_angle: float) -> np.ndarray:
    """The sky baked with 8 x 8 strata into a lat-long map of 256 rows (refined where steep),
    plus the uniform sun: the radiance inside its disc (of ``half_angle`` about ``axis``) times
    the disc's solid angle."""
    from mi_envmap.maps.sources import source_function

    r = 0.9 * half_angle * np.sqrt((np.arange(64) + 0.5) / 64)  # rings of equal area, off the rim
    phi = 2.0 * math.pi * (np.arange(64) + 0.5) / 64
    radius, angle = (a.ravel() for a in np.meshgrid(r, phi))
    local = np.stack([np.sin(radius) * np.cos(angle), np.sin(radius) * np.sin(angle), np.cos(radius)])
    frame = mi.Frame3f(mi.Vector3f(*(float(c) for c in axis)))
    inside = np.array(source_function(sun)(frame.to_world(mi.Vector3f(*local.astype(np.float32))))).mean(axis=1)
    disc = 4 * math.pi * math.sin(half_angle / 2) ** 2
    return bake(source_function(sky), "latlong", 256, samples=8).power() + inside * disc


def converged_sunsky_power(axis, aperture: float) -> np.ndarray:
    """:func:`converged_power` of the sunsky of :func:`sunsky_dict`."""
    sky = mi.load_dict({**sunsky_dict(axis, aperture), "sun_scale": 0.0})
    sun = mi.load_dict({**sunsky_dict(axis, aperture), "sky_scale": 0.0})
    return converged_power(sky, sun, axis, math.radians(aperture / 2.0))


@pytest.mark.slow  # its sky's 16 x 16 strata compile for minutes on a loaded machine
@pytest.mark.parametrize("aperture", [0.5358, 1.5])
def test_7_mitsuba_sunsky_keeps_its_power_at_n8(aperture):
    """Within 0.1 % of its converged power in a cube and a lat-long map at N = 8 with 16 x 16
    strata (its sun exact, its sky point-sampled: 4 x 4 strata lose 0.2-0.9 % at its horizon);
    the control, the same emitter point-sampled as a function (how bake took it before), is off
    by far more."""
    from mi_envmap.maps.sources import source_function

    axis = np.array([0.3, 0.8, -0.52]) / np.linalg.norm([0.3, 0.8, -0.52])
    emitter = mi.load_dict(sunsky_dict(axis, aperture))
    converged = converged_sunsky_power(axis, aperture)
    for name in ("cube", "latlong"):
        assert float(np.abs(bake(emitter, name, 8, samples=16).power() / converged - 1).max()) < 1e-3, name
    before = bake(source_function(emitter), "cube", 8, samples=16, refine=False)
    assert float(np.abs(before.power() / converged - 1).max()) > 1e-2


def test_7b_parts_that_do_not_make_the_emitter_are_refused():
    """The check behind the sun kept apart: the parts of another sunsky (turbidity 2, not 4) fail it."""
    from mi_envmap.errors import InputError
    from mi_envmap.maps.sources import check_sunsky_parts

    axis = [0.0, 1.0, 0.0]
    emitter = mi.load_dict(sunsky_dict(axis, 0.5358))
    parts = [mi.load_dict({**sunsky_dict(axis, 0.5358), "turbidity": t, off: 0.0})
             for t, off in ((4.0, "sun_scale"), (4.0, "sky_scale"), (2.0, "sun_scale"))]
    check_sunsky_parts(emitter, parts[0], parts[1], axis, math.radians(0.5358 / 2))
    with pytest.raises(InputError, match="cannot be kept apart"):
        check_sunsky_parts(emitter, parts[2], parts[1], axis, math.radians(0.5358 / 2))


# 8. a sunsky's sky, refined where it is steep, keeps its power at every budget ----------------
SKY_BUDGETS = (4, 8, 16, 32, 64)
SKY_NAMES = ("cube", "latlong", "sphere")


def sunsky_sources() -> dict:
    """A turned Mitsuba sunsky emitter and builtin:sunsky, with their converged powers."""
    from mi_envmap.maps.envmap import load_source

    axis = np.array([0.3, 0.8, -0.52]) / np.linalg.norm([0.3, 0.8, -0.52])
    builtin = load_source("builtin:sunsky")
    (cone,) = builtin.cones
    return {"emitter": (mi.load_dict(sunsky_dict(axis, 0.5358)), converged_sunsky_power(axis, 0.5358)),
            "builtin": (builtin, converged_power(builtin.smooth, cone.radiance, cone.axis, cone.disc_half_angle))}


@pytest.mark.slow  # about 30 bakes of a sunsky, and their converged powers
def test_8_sunsky_sky_keeps_its_power_with_refinement():
    """With the default 4 x 4 strata, refined where the sky is steep (its horizon, around its
    sun), a Mitsuba sunsky and builtin:sunsky keep their power within 0.1 % of the converged
    power at N = 4 .. 64 in cube, lat-long and sphere maps (their suns exact); the control, the
    same bakes unrefined, is off by more (4 % in a sphere map at N = 4)."""
    worst_plain = 0.0
    for label, (source, converged) in sunsky_sources().items():
        for name in SKY_NAMES:
            for n in SKY_BUDGETS:
                error = float(np.abs(bake(source, name, n).power() / converged - 1).max())
                assert error < 1e-3, (label, name, n, error)
                plain = bake(source, name, n, refine=False)
                worst_plain = max(worst_plain, float(np.abs(plain.power() / converged - 1).max()))
    assert worst_plain > 1e-3


def test_8b_refinement_bakes_again_only_where_radiance_is_steep():
    """A constant function is not refined (the refined bake equals the plain one exactly); a
    step (0 below the horizon, 1 above) is refined in the texels it crosses only, and its power
    comes nearer the exact 2π."""
    def constant(d):
        return mi.Color3f(1.0, 2.0, 3.0)

    def step(d):
        return dr.select(d.y > 0.3, mi.Color3f(1.0), mi.Color3f(0.0))

    assert np.array_equal(bake(constant, "cube", 8).texels, bake(constant, "cube", 8, refine=False).texels)
    exact = 2.0 * math.pi * (1.0 - 0.3)
    refined, plain = bake(step, "cube", 8), bake(step, "cube", 8, refine=False)
    changed = np.any(refined.texels != plain.texels, axis=-1)
    assert 0 < changed.sum() < 0.5 * changed.size
    assert abs(refined.power()[0] / exact - 1) < 0.25 * abs(plain.power()[0] / exact - 1)


# 9. a source finer than the strata is pushed, and a constant map stays constant ----------------
def test_9_pushed_constant_map_stays_constant(monkeypatch):
    """A constant 1024 x 512 panorama into a cube at N = 32 (five texels per stratum: pushed,
    mi_envmap.maps.push) holds 1 to 1 % RMS over its texels, its power exact; the control, the
    same bake over the strata (the push switched off), is 3.5 % RMS off."""
    from mi_envmap.maps import resample

    source = EnvMap("latlong", np.ones((1, 512, 1024, 3), np.float32))

    def rms():
        baked = bake(source, "cube", 32)
        assert relative_power_error(baked, source) < 1e-5
        return float(np.sqrt(np.mean((baked.texels - 1.0) ** 2)))

    assert rms() < 1e-2
    monkeypatch.setattr(resample, "PUSH_TEXELS_PER_STRATUM", math.inf)
    assert rms() > 1e-2


def _spy_push(monkeypatch) -> list:
    """Record what every push of the bakes returns (True: pushed; False: gave up)."""
    from mi_envmap.maps import push, resample

    outcomes = []

    def spied(*args, **kwargs):
        outcomes.append(push.push(*args, **kwargs))
        return outcomes[-1]

    monkeypatch.setattr(resample, "push", spied)
    return outcomes


@pytest.mark.parametrize("axis, tolerance", [((1.0, 0.02, 0.03), 6e-3),  # a face's middle
                                             ((1.0, 1.0, 0.3), 1.1e-2),  # across the +X / +Y edge
                                             ((1.0, 0.03, 1.0), 1.1e-2)])  # across the +X / +Z edge
def test_9b_a_disc_across_a_cube_face_edge_is_pushed_as_the_converged_bake(monkeypatch, axis, tolerance):
    """A 3-degree disc of 200 on a sky of 1 (1024 x 512) into a cube at N = 64 (1.3 texels
    per stratum: pushed, in a face's middle and across two face edges) lies within
    ``tolerance`` relative RMS of the converged bake (16 x 16 strata over the passes), its
    power exact. Measured 3.8e-3, 8.7e-3, 3.4e-3 (the passes at 4 x 4 strata: 2.6e-2,
    1.2e-2, 1.5e-2); when a neighbour across a face edge was looked up a whole cell over on
    the face's plane, 5.5e-2 and 5.1e-2 across the edges (a like disc, before the fix)."""
    from mi_envmap.maps import resample

    direction = np.asarray(axis) / np.linalg.norm(axis)
    source = EnvMap("latlong", sun_panorama_texels(512, direction, 200.0, math.radians(1.5), 1.0))
    outcomes = _spy_push(monkeypatch)
    pushed = bake(source, "cube", 64)
    assert outcomes == [True] and relative_power_error(pushed, source) < 1e-5
    with monkeypatch.context() as m:
        m.setattr(resample, "PUSH_TEXELS_PER_STRATUM", math.inf)
        converged = bake(source, "cube", 64, samples=16)
    assert resample.bake_error(pushed, converged)["relative_rms"] < tolerance


def test_9c_a_push_whose_footprints_do_not_fit_gives_way_to_the_passes(monkeypatch):
    """A smooth cube map (N = 48) into lat-long at N = 16 has 1.7 texels per stratum, but next
    to the poles its texels are wider than a lat-long texel: the push gives up and the bake is
    the passes' to the bit (their pole rows within 5 % of a converged bake; pushed anyway, with
    the footprints cut to a cell, 57 % off there)."""
    from mi_envmap.maps import resample

    source = bake(smooth, "cube", 48, samples=4)
    outcomes = _spy_push(monkeypatch)
    baked = bake(source, "latlong", 16)
    assert outcomes == [False]
    with monkeypatch.context() as m:
        m.setattr(resample, "PUSH_TEXELS_PER_STRATUM", math.inf)
        assert np.array_equal(bake(source, "latlong", 16).texels, baked.texels)
    converged = today(source, "latlong", 16, samples=32)
    poles = np.abs(baked.texels / converged.texels - 1.0)[0, [0, -1]]
    assert poles.max() < 0.05, poles.max()
