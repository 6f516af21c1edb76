"""Tests of mi_envmap.measure.directions: the direction-space error without noise.

1. No randomness: two calls give the same numbers, bit for bit.
2. A constant source against the map scaled by (1 + eps): eps^2 mean_c L_c^2 4 pi.
3. A cone source against a map without the cone: the cone's squared radiance times its
   solid angle, all of it in the concentrated part; Monte Carlo directions (the
   negative control) miss or overweight such a 0.3-degree sun from seed to seed. A wide
   cone, a map unlike the sky: each part exactly its own.
4. A source linear in y against a constant map: a^2 4 pi / 3 (the grid's weights, plain
   and refined).
5. Converged: halving every step changes the total and each part by < 1 % (builtin:test
   and builtin:sunsky; a few parameterizations here, all of them in the slow test), also
   for a map of 4 texels a face, whose refinement the budget cuts.
6. Agrees with a Monte Carlo estimate over uniform directions where there is no sun,
   within its standard error.
7. The heatmap: its bins integrate back to the total; the sun's bin is the brightest.
8. Mistakes raise InputError.
9. A map file's concentrated light: bright_cones finds a baked sun as one cone around its
   direction and nothing in a sunless sky; two suns apart are two cones, two touching
   ones one. Given as cones, they take the error of a map that lacks the sun into the
   concentrated part, the total unchanged.
10. texel_angle: a cube map's texel at a face centre is 2 / N across, at a corner 3^(-3/4) of that.
11. The rule for concentrated light on synthetic panoramas: a sun sky's sun is one cone; an
    overcast sky, a window-lit interior, a city of many lamps and a studio have none; a dim
    sun and one lamp bright enough are the rule's boundary (controls).
12. Regions that add up on a real-like panorama (a cathedral's window), relative errors
    below 1; control: the two-quadrature split it replaces leaves the rest below 0.
13. A region without directions is None, not 0.
"""

from __future__ import annotations

import math

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

from mi_envmap.maps import sampling
from mi_envmap.measure import aliasing, directions as Q
from mi_envmap import param as params
from mi_envmap.maps import sources
from mi_envmap.maps.envmap import EnvMap, bake, load_source
from mi_envmap.errors import InputError
from mi_envmap.maps.sources import Cone, ConcentratedSource

COARSE = dict(grid=256, cone_grid=(32, 64))


def _constant(rgb):
    value = [float(c) for c in rgb]
    return lambda d: dr.full(mi.Color3f, value, dr.width(d))


def _constant_map(param, n, rgb):
    p = params.get(param)
    return EnvMap(p, np.broadcast_to(np.asarray(rgb, dtype=np.float32), (*p.shape(n), 3)).copy())


def _compare_resolution(param, cube_res):
    """The resolution compare gives a parameterization: a cube map's texel count."""
    return params.get(param).resolution_for_texel_count(params.get("cube").texel_count(cube_res))


# 1. The same numbers on every call.
def test_1_deterministic():
    src = load_source("builtin:sunsky")
    env = bake(src, "octahedral", 16)
    a, b = (Q.direction_error(env, src, **COARSE) for _ in range(2))
    assert a.to_dict() == b.to_dict()
    np.testing.assert_array_equal(a.heatmap, b.heatmap)


# 2. Constant source, map scaled by (1 + eps): eps^2 mean_c L_c^2 4 pi, all in the rest.
@pytest.mark.parametrize("param", ["latlong", "sphere", "cube", "paraboloid"])
def test_2_constant_source_scaled_map(param):
    rgb, eps = np.array([1.0, 2.0, 3.0]), 0.1
    q = Q.direction_error(_constant_map(param, 8, (1 + eps) * rgb), _constant(rgb), **COARSE)
    expected = eps ** 2 * np.mean(rgb ** 2) * 4 * math.pi
    assert q.total.squared_error == pytest.approx(expected, rel=1e-5)
    assert q.total.rmse == pytest.approx(eps * math.sqrt(np.mean(rgb ** 2)), rel=1e-5)
    assert q.total.relative == pytest.approx(eps, rel=1e-5)
    assert q.rest.squared_error == q.total.squared_error
    assert q.concentrated.squared_error == 0.0 and math.isnan(q.concentrated.rmse)


def _cone_source(axis, half_angle, sky, sun):
    axis_v = mi.Vector3f(*axis)

    def full(d):
        return dr.select(dr.dot(d, axis_v) >= math.cos(half_angle), _constant(np.add(sky, sun))(d),
                         _constant(sky)(d))
    # the cone itself a little wider than the sun, as the builtins make it
    return ConcentratedSource(smooth=_constant(sky), cones=[Cone(axis, half_angle * 1.05, None)], full=full)


# 3. A 0.3-degree sun the map lacks: exactly the sun's square times its solid angle,
# all in the concentrated part; random directions miss it or overweight it.
def test_3_sun_missing_from_the_map():
    axis = sources.direction_from_angles(60.0, 30.0)
    half_angle, sky, sun = math.radians(0.3), (0.5, 0.6, 0.7), (3e4, 2.8e4, 2.5e4)
    src = _cone_source(axis, half_angle, sky, sun)
    q = Q.direction_error(_constant_map("cube", 16, sky), src, **COARSE)
    expected = np.mean(np.square(sun)) * 2 * math.pi * (1 - math.cos(half_angle))
    assert q.concentrated.squared_error == pytest.approx(expected, rel=2e-3)
    assert q.rest.squared_error == pytest.approx(0.0, abs=1e-9 * expected)
    assert q.total.squared_error == q.concentrated.squared_error + q.rest.squared_error
    # negative control: today's uniform random directions, 200 000 of them
    monte_carlo = []
    for seed in range(4):
        d = sampling.uniform_directions(200_000, seed=seed)
        dj = mi.Vector3f(*(mi.Float(d[:, k].astype(np.float32)) for k in range(3)))
        monte_carlo.append(np.square(np.array(src.full(dj)).T - sky).mean() * 4 * math.pi)
    assert max(abs(m / expected - 1.0) for m in monte_carlo) > 0.5


# 3b. A wide cone and a map that differs from the sky everywhere: each part its own
# constant times its own solid angle (the grid's share inside the cone taken out).
def test_3b_wide_cone_split_exactly():
    axis, half_angle = (0.0, 0.6, 0.8), math.radians(20.0)
    sky, sun, held = np.array([0.5, 0.6, 0.7]), np.array([9.0, 8.0, 7.0]), np.array([1.5, 1.0, 0.2])
    q = Q.direction_error(_constant_map("octahedral", 8, held), _cone_source(axis, half_angle, sky, sun),
                          **COARSE)
    cone = 2 * math.pi * (1 - math.cos(half_angle * 1.05))
    sun_cap = 2 * math.pi * (1 - math.cos(half_angle))
    inside = np.mean(np.square(held - sky - sun)) * sun_cap + np.mean(np.square(held - sky)) * (cone - sun_cap)
    assert q.concentrated.squared_error == pytest.approx(inside, rel=2e-3)
    assert q.rest.squared_error == pytest.approx(np.mean(np.square(held - sky)) * (4 * math.pi - cone), rel=1e-6)
    assert q.concentrated.solid_angle == pytest.approx(cone, rel=1e-12)


# 4. A source linear in y against a constant map: integral of (a y)^2 = a^2 4 pi / 3; near
# a cone the grid's cells are refined (everywhere, for a map of 2 texels a face edge); the
# cone's rim is an edge of the grid's nodes (each counted by its centre), hence 1e-4 at a
# grid of 64.
@pytest.mark.parametrize("map_resolution, tolerance", [(64, 1e-3), (2, 1e-4)])
def test_4_linear_source(map_resolution, tolerance):
    a = 0.8

    def linear(d):
        return mi.Color3f(1.0 + a * d.y)
    src = ConcentratedSource(smooth=linear, cones=[Cone((0.0, 1.0, 0.0), math.radians(10.0), None)], full=linear)
    q = Q.direction_error(_constant_map("cube", map_resolution, (1.0, 1.0, 1.0)), src, grid=64, cone_grid=(64, 128))
    assert q.total.squared_error == pytest.approx(a * a * 4 * math.pi / 3, rel=tolerance)
    assert abs(q.total.squared_error / (a * a * 4 * math.pi / 3) - 1) > 1e-6  # the grid, not a formula


def _parts(q):
    return np.array([q.total.squared_error, q.concentrated.squared_error, q.rest.squared_error])


def _halving_change(spec, param, filter, grid, cone_grid):
    src = load_source(spec)
    env = bake(src, param, _compare_resolution(param, 32))
    coarse = _parts(Q.direction_error(env, src, filter, grid=grid, cone_grid=cone_grid))
    fine = _parts(Q.direction_error(env, src, filter, grid=2 * grid,
                                    cone_grid=(2 * cone_grid[0], 2 * cone_grid[1])))
    return np.abs(fine - coarse) / np.abs(fine)


# 5a. Converged: one step below the defaults, two parameterizations, the harder filter.
@pytest.mark.parametrize("spec", ["builtin:test", "builtin:sunsky"])
@pytest.mark.parametrize("param", ["latlong", "cube"])
def test_5a_halving_the_step_changes_little(spec, param):
    change = _halving_change(spec, param, "nearest", Q.DEFAULT_GRID // 2,
                             (Q.DEFAULT_CONE_GRID[0] // 2, Q.DEFAULT_CONE_GRID[1] // 2))
    assert (change < 0.01).all(), change


# 5b. Converged at the defaults, every parameterization and filter.
@pytest.mark.slow
@pytest.mark.parametrize("spec", ["builtin:test", "builtin:sunsky"])
@pytest.mark.parametrize("param", list(params.PARAMETERIZATIONS))
@pytest.mark.parametrize("filter", ["nearest", "bilinear"])
def test_5b_converged_at_the_defaults(spec, param, filter):
    change = _halving_change(spec, param, filter, Q.DEFAULT_GRID, Q.DEFAULT_CONE_GRID)
    assert (change < 0.01).all(), change


# 5c. A map of 4 texels a face, whose caps around the sun cover much of the sphere: the
# refinement is cut to REFINE_BUDGET directions, and the result still converged (its
# texels are hundreds of cells across).
def test_5c_few_large_texels_refine_within_the_budget():
    src = load_source("builtin:sunsky")
    env = bake(src, "cube", 4)
    coarse = Q.direction_error(env, src, "nearest")
    assert 1 <= coarse.refine < Q.DEFAULT_REFINE
    fine = Q.direction_error(env, src, "nearest", grid=2 * Q.DEFAULT_GRID,
                             cone_grid=tuple(2 * n for n in Q.DEFAULT_CONE_GRID))
    assert (np.abs(_parts(fine) - _parts(coarse)) / np.abs(_parts(fine)) < 0.01).all()


# 6. Without a sun, the Monte Carlo estimate over 2^20 uniform directions agrees within 4
# standard errors.
def test_6_agrees_with_monte_carlo_without_a_sun():
    sky = sources.test_source().smooth
    env = bake(sky, "cube", 16)
    q = Q.direction_error(env, sky, grid=1024)
    d = sampling.uniform_directions(1 << 20, seed=6)
    dj = mi.Vector3f(*(mi.Float(d[:, k].astype(np.float32)) for k in range(3)))
    per_direction = np.square(np.array(env.eval(dj)) - np.array(sky(dj))).mean(axis=0)
    mc = per_direction.mean() * 4 * math.pi
    se = per_direction.std() / math.sqrt(len(per_direction)) * 4 * math.pi
    assert abs(q.total.squared_error - mc) < 4 * se
    assert se < 0.01 * mc  # a test that can tell a 4 % mistake
    assert q.total.rmse == pytest.approx(math.sqrt(per_direction.mean()), rel=0.02)


# 7. The heatmap integrates back to the total; the sun sits in the brightest bin.
def test_7_heatmap():
    src = load_source("builtin:sunsky")
    env = bake(src, "cube", 16)
    h = 32
    q = Q.direction_error(env, src, grid=512, cone_grid=(32, 64), heatmap_height=h)
    assert q.heatmap.shape == (h, 2 * h) and np.isfinite(q.heatmap).all()
    theta = np.linspace(0.0, math.pi, h + 1)
    bin_solid_angle = (np.cos(theta[:-1]) - np.cos(theta[1:]))[:, None] * (math.pi / h)
    assert np.sum(np.square(q.heatmap) * bin_solid_angle) == pytest.approx(q.total.squared_error, rel=2e-2)
    row, col = np.unravel_index(np.argmax(q.heatmap), q.heatmap.shape)
    sun_uv = aliasing.directions_to_latlong_uv(np.array([src.cones[0].axis]))[0]
    assert (row, col) == (int(sun_uv[1] * h), int(sun_uv[0] * 2 * h))


# 8. Mistakes: one clear InputError each.
def test_8_input_errors():
    src = load_source("builtin:test")
    env = bake(src, "cube", 8)
    with pytest.raises(InputError, match="mipmap"):
        Q.direction_error(env, src, "mipmap")
    with pytest.raises(InputError, match="EnvMap"):
        Q.direction_error(src, src)
    with pytest.raises(InputError, match="grid"):
        Q.direction_error(env, src, grid=0)
    twin = ConcentratedSource(smooth=src.smooth, cones=[src.cones[0], src.cones[0]], full=src.full)
    with pytest.raises(InputError, match="overlap"):
        Q.direction_error(env, twin)


def _latlong_file(src, n):
    """A lat-long map of ``src`` as a map file holds it (an EnvMap, no cones)."""
    return bake(src, "latlong", n)


# 9a. A sun baked into a lat-long map: one cone at its direction, a little wider than the
# sun (the texels it touches); a sunless sky: none; two suns: two cones, or one where
# they touch.
def test_9a_bright_cones_of_a_map_file():
    sunsky = load_source("builtin:sunsky")
    cones = Q.bright_cones(_latlong_file(sunsky, 128))
    assert len(cones) == 1
    axis = np.array(sunsky.cones[0].axis)
    texel = math.pi / 128
    assert math.acos(min(1.0, float(np.dot(cones[0].axis, axis)))) < 0.5 * texel
    assert sources.SUNSKY_SUN_HALF_ANGLE < cones[0].half_angle < 3 * texel
    assert Q.bright_cones(_latlong_file(sunsky.smooth, 128)) == []   # negative control: the sky alone
    sky = (0.5, 0.6, 0.7)

    def two_suns(separation_deg):
        a = sources.direction_from_angles(60.0, 30.0)
        b = sources.direction_from_angles(60.0 + separation_deg, 30.0)
        return _cone_source(b, math.radians(1.0), sky, (3e3,) * 3).full, a, b

    full, a, b = two_suns(40.0)
    one = _cone_source(a, math.radians(1.0), sky, (3e3,) * 3).full
    env = _latlong_file(lambda d: one(d) + full(d) - _constant(sky)(d), 128)
    found = sorted(Q.bright_cones(env), key=lambda c: c.axis[0])
    assert len(found) == 2
    for cone, want in zip(sorted(found, key=lambda c: -np.dot(c.axis, a)), (a, b)):
        assert math.degrees(math.acos(min(1.0, float(np.dot(cone.axis, want))))) < 0.5
    full, a, b = two_suns(1.5)
    env = _latlong_file(lambda d: _cone_source(a, math.radians(1.0), sky, (3e3,) * 3).full(d) + full(d)
                        - _constant(sky)(d), 128)
    assert len(Q.bright_cones(env)) == 1


# 9b. The cones of a map file, given to direction_error: the error of a map without the
# sun lands in the concentrated part; the total is the one without cones (the same
# integral); a ConcentratedSource with cones given is refused.
def test_9b_direction_error_with_the_cones_of_a_map_file():
    sunsky = load_source("builtin:sunsky")
    file = _latlong_file(sunsky, 256)
    cones = Q.bright_cones(file)
    env = bake(sunsky.smooth, "cube", 16)
    split = Q.direction_error(env, file, cones=cones, **COARSE)
    plain = Q.direction_error(env, file, grid=1024)
    assert split.concentrated.squared_error > 0.99 * split.total.squared_error
    assert split.concentrated.solid_angle == pytest.approx(2 * math.pi * (1 - math.cos(cones[0].half_angle)))
    assert split.total.squared_error == pytest.approx(plain.total.squared_error, rel=0.03)
    assert plain.concentrated.squared_error == 0.0
    with pytest.raises(InputError, match="own cones"):
        Q.direction_error(env, sunsky, cones=cones)


# 10. A cube map's texel at the centre of a face: 2 / N across (its solid angle (2 / N)^2).
def test_10_texel_angle():
    assert Q.texel_angle("cube", 64, (0.0, 0.0, 1.0)) == pytest.approx(2 / 64, rel=1e-3)
    # at a corner the Jacobian is 3^(-3/2) of the centre's
    assert Q.texel_angle("cube", 64, (1.0, 1.0, 1.0)) == pytest.approx(2 / 64 * 3 ** -0.75, rel=1e-3)


# ---------------------------------------------------------------- synthetic panoramas
def _panorama(radiance, rows: int = 256, sub: int = 4) -> EnvMap:
    """A lat-long map file of ``radiance`` ((n, 3) unit directions -> (n, 3) RGB, numpy),
    each texel the mean of ``sub x sub`` directions across it (a sub-texel sun keeps
    about its power)."""
    p = params.get("latlong")
    h, w = rows, 2 * rows
    rows_, cols = np.meshgrid((np.arange(h * sub) + 0.5) / (h * sub), (np.arange(w * sub) + 0.5) / (w * sub),
                              indexing="ij")
    d = p.map_to_direction(dr.zeros(mi.UInt32, rows_.size),
                           mi.Point2f(cols.ravel().astype(np.float32), rows_.ravel().astype(np.float32)))
    rgb = radiance(np.array(d, dtype=np.float64).T).reshape(h, sub, w, sub, 3).mean(axis=(1, 3))
    return EnvMap(p, rgb[None].astype(np.float32))


def _disc(d, axis, half_angle_deg, value):
    """``value`` inside the cone, 0 outside: (n, 1)."""
    return np.where(d @ (np.asarray(axis) / np.linalg.norm(axis)) >= math.cos(math.radians(half_angle_deg)),
                    value, 0.0)[:, None]


def _sky(d):
    up = np.clip(d[:, 1:2], 0.0, 1.0)
    return np.where(d[:, 1:2] > 0, np.array([0.3, 0.45, 0.7]) * (0.5 + up), 0.1)


def _sun_sky(sun=3e4):
    return lambda d: _sky(d) + _disc(d, SUN, 0.25, sun)


def _overcast(d):
    return np.where(d[:, 1:2] > 0, (1.0 + 2.0 * np.clip(d[:, 1:2], 0, 1)) / 3.0, 0.2) * np.ones(3)


def _interior(d):
    """Walls 0.05; a window 60 x 40 degrees at 20 (most of the power, far wider than 5 degrees)."""
    azimuth, elevation = np.degrees(np.arctan2(d[:, 0], d[:, 2])), np.degrees(np.arcsin(np.clip(d[:, 1], -1, 1)))
    window = (np.abs(azimuth - 40.0) < 30.0) & (np.abs(elevation - 15.0) < 20.0)
    return np.where(window, 20.0, 0.05)[:, None] * np.ones(3)


def _lamp_directions(count, seed=3):
    rng = np.random.default_rng(seed)
    azimuth, elevation = rng.uniform(-math.pi, math.pi, count), rng.uniform(-0.5, 0.05, count)
    return np.stack([np.cos(elevation) * np.sin(azimuth), np.sin(elevation), np.cos(elevation) * np.cos(azimuth)], 1)


def _city(brightest=2e3):
    """A night city: a dark sky and 300 lamps of 0.2 degrees at 2e3; the first at ``brightest``."""
    lamps = _lamp_directions(300)

    value = np.where(np.arange(len(lamps)) == 0, brightest, 2e3)

    def radiance(d):
        from scipy.spatial import cKDTree
        nearest, lamp = cKDTree(lamps).query(d, distance_upper_bound=2 * math.sin(math.radians(0.2)))
        lit = np.isfinite(nearest)
        out = np.where(d[:, 1:2] > 0, 0.005, 0.02) * np.ones(3)
        out[lit] += value[lamp[lit], None] * np.array([1.0, 0.8, 0.5])
        return out
    return radiance, lamps[0]


def _studio(d):
    """Three soft boxes of 25 degrees at 15 over a grey floor, black walls."""
    boxes = [(1.0, 0.6, 0.3), (-1.0, 0.5, 0.4), (0.0, 1.0, -0.2)]
    return np.where(d[:, 1:2] < 0, 0.3, 0.0) + sum(_disc(d, b, 25.0, 15.0) for b in boxes) * np.ones(3)


SUN = (0.3, 0.5, 0.812404)


# 11. The rule for concentrated light on synthetic panoramas: the sun of a sun sky is one
# cone at the sun; an overcast sky, a window-lit interior, a city of many lamps and a
# studio of soft boxes have none. Controls (the rule's boundary): the same sun at a tenth
# of its radiance holds less than the share (none), and one lamp of the city made bright
# enough to hold it is found (one cone, at that lamp).
@pytest.mark.parametrize("case", ["sun", "overcast", "interior", "city", "studio", "dim sun", "one bright lamp"])
def test_11_the_rule_for_concentrated_light(case):
    city, first_lamp = _city()
    bright_city, _ = _city(brightest=2e5)
    radiance, axis = {"sun": (_sun_sky(), SUN), "overcast": (_overcast, None), "interior": (_interior, None),
                      "city": (city, None), "studio": (_studio, None), "dim sun": (_sun_sky(3e3), None),
                      "one bright lamp": (bright_city, first_lamp)}[case]
    cones = Q.bright_cones(_panorama(radiance))
    if axis is None:
        assert cones == []
        return
    assert len(cones) == 1
    texel = math.pi / 256
    assert math.acos(min(1.0, float(np.dot(cones[0].axis, np.asarray(axis) / np.linalg.norm(axis))))) < texel
    assert cones[0].half_angle < Q.CONCENTRATED_HALF_ANGLE


# 12. Regions that add up, on a real-like panorama (a cathedral: a dim textured interior and
# one bright window of tracery, as found by the rule): each part >= 0 and concentrated +
# rest = total to rounding, solid angles included; the relative errors stay below 1. Control: the split the module used to
# make, the grid over the whole sphere less the cone's own cells, gives a rest whose squared
# radiance is below 0 on the same panorama (as on the real cathedral of issue 18).
def test_12_regions_add_up_on_a_real_like_panorama():
    rng = np.random.default_rng(7)
    texture = rng.uniform(0.02, 0.3, (64, 128))

    def cathedral(d):
        azimuth, elevation = np.arctan2(d[:, 0], d[:, 2]), np.arcsin(np.clip(d[:, 1], -1, 1))
        row = np.clip(((0.5 - elevation / math.pi) * 64).astype(int), 0, 63)
        col = np.clip(((azimuth / (2 * math.pi) + 0.5) * 128).astype(int), 0, 127)
        a, e = np.degrees(azimuth) - 20.0, np.degrees(elevation) - 35.0
        window = (np.abs(a) < 1.5) & (np.abs(e) < 3.0) & (np.abs(np.sin(np.radians(a) * 400.0)) > 0.3)
        return (texture[row, col] + np.where(window, 3e3, 0.0))[:, None] * np.array([1.0, 0.9, 0.7])

    file = _panorama(cathedral)
    cones = Q.bright_cones(file)
    assert len(cones) == 1
    env = bake(file, "cube", 16)
    q = Q.direction_error(env, file, cones=cones, **COARSE)
    for region in (q.concentrated, q.rest):
        assert region.squared_error >= 0.0 and region.squared_radiance >= 0.0 and region.solid_angle > 0.0
    for key in ("squared_error", "squared_radiance", "solid_angle"):
        parts = getattr(q.concentrated, key) + getattr(q.rest, key)
        assert getattr(q.total, key) == pytest.approx(parts, rel=1e-12)
    assert q.total.solid_angle == pytest.approx(4 * math.pi, rel=1e-9)
    assert q.concentrated.squared_error <= q.total.squared_error
    assert q.total.relative ** 2 == pytest.approx(q.concentrated.relative ** 2 + q.rest.relative ** 2, rel=1e-12)
    # relative errors that stay meaningful: over the sphere's squared radiance, the rest's
    # (the window's leak into the dim interior) is a fraction; over its own region's, the
    # definition it replaces, it reads tens (measured 0.23 against 48)
    assert q.rest.relative < 1.0 < 10.0 < math.sqrt(q.rest.squared_error / q.rest.squared_radiance)
    # control: two quadratures of the cone's directions subtracted
    whole_grid = Q.direction_error(env, file, **COARSE).total
    assert whole_grid.squared_radiance - q.concentrated.squared_radiance < 0.0


# 13. A region without directions is empty: None in the results, NaN figures, not 0.
def test_13_an_empty_region_is_none():
    q = Q.direction_error(_constant_map("cube", 8, (1.0, 1.0, 1.0)), _constant((0.5, 0.6, 0.7)), **COARSE)
    assert q.concentrated.empty and q.to_dict()["concentrated"] is None
    assert math.isnan(q.concentrated.rmse) and math.isnan(q.concentrated.relative)
    assert q.to_dict()["rest"]["rmse"] == pytest.approx(q.total.rmse)   # control: the rest is all of it
