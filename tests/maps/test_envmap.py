"""What EnvMap and bake prove: agreement with Mitsuba's envmap, power conservation,
texel reproduction, seamless bilinear lookups, no darkening from outside a disc,
mip chains that keep the power."""

from __future__ import annotations

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

from mi_envmap.maps.envmap import EnvMap, bake, build_mip_chain
from mi_envmap.errors import InputError
from mi_envmap.param import PARAMETERIZATIONS, get

NAMES = list(PARAMETERIZATIONS)


def to_vec(a) -> mi.Vector3f:
    a = np.asarray(a, dtype=np.float32)
    return mi.Vector3f(a[:, 0], a[:, 1], a[:, 2])


def rgb(c) -> np.ndarray:
    return np.stack([np.array(c.x), np.array(c.y), np.array(c.z)], axis=1).astype(np.float64)


def random_directions(n, seed=0):
    v = np.random.default_rng(seed).normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def smooth_source(d):
    """A smooth environment with a known integral (see SMOOTH_POWER)."""
    return mi.Color3f(1.0 + 0.5 * d.x + 0.3 * d.y * d.y, 2.0 + d.z, 0.5 + 0.25 * dr.sin(3.0 * d.x) * d.y)


#: ∫ over the sphere: ∫1 = 4π, ∫x = ∫z = 0, ∫y² = 4π/3, ∫ sin(3x) y = 0 (odd in y).
SMOOTH_POWER = np.array([4 * np.pi * (1 + 0.3 / 3), 8 * np.pi, 2 * np.pi])


def random_map(name, n, seed=0, lo=0.1, hi=2.0):
    p = get(name)
    texels = np.random.default_rng(seed).uniform(lo, hi, size=(*p.shape(n), 3)).astype(np.float32)
    texels[~p.texel_valid(n)] = 0.0
    return EnvMap(p, texels)


# 1. lat-long lookups are Mitsuba's envmap ----------------------------------------------------
def test_1_latlong_bilinear_equals_mitsuba_envmap():
    h = 32
    img = np.random.default_rng(0).uniform(0.1, 2.0, size=(h, 2 * h, 3)).astype(np.float32)
    anchor = mi.load_dict({"type": "envmap", "bitmap": mi.Bitmap(img)})
    ours = EnvMap("latlong", img[None])
    rng = np.random.default_rng(1)
    d = random_directions(200_000)
    seam = np.stack([rng.uniform(-1e-4, 1e-4, 2000), rng.uniform(-1, 1, 2000), -np.ones(2000)], 1)
    seam /= np.linalg.norm(seam, axis=1, keepdims=True)
    d = np.concatenate([d, seam])
    si = dr.zeros(mi.SurfaceInteraction3f, len(d))
    si.wi = -to_vec(d)
    theirs = rgb(anchor.eval(si))
    mine = rgb(ours.eval(to_vec(d)))
    rel = np.abs(mine / theirs - 1).max(axis=1)
    # Mitsuba computes θ = acos(y), which in float32 loses precision next to the poles;
    # ours uses atan2 (exact inverse pair). Away from the poles they agree to 1e-4.
    near_pole = np.abs(d[:, 1]) > np.cos(np.radians(1.0))
    assert rel[~near_pole].max() < 1e-4
    assert rel[near_pole].max() < 2e-3
    assert rel[-2000:].max() < 1e-4  # the seam


# 2. bake conserves power ----------------------------------------------------------------------
@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("n", [16, 64])
def test_2_bake_conserves_power_of_smooth_sources(name, n):
    baked = bake(smooth_source, name, n, samples=4)
    assert np.abs(baked.power() / SMOOTH_POWER - 1).max() < 1e-3


def test_2b_area_filter_keeps_the_power_of_a_small_bright_disc():
    """A 3-degree disc of radiance 100 on a cube of 16 (texels of ~5 degrees): the 4 x 4
    area filter keeps its power, while point sampling at texel centres misses it."""
    axis = np.array([0.3, 0.8, 0.52])
    axis /= np.linalg.norm(axis)
    cos_r = np.cos(np.radians(3.0))

    def disc(d):
        inside = dr.dot(d, mi.Vector3f(*[float(c) for c in axis])) >= cos_r
        return dr.select(inside, mi.Color3f(100.0), mi.Color3f(0.0))

    exact = 100.0 * 2 * np.pi * (1 - cos_r)
    filtered = bake(disc, "cube", 16, samples=8).power()[0]
    point = bake(disc, "cube", 16, samples=1).power()[0]
    assert abs(filtered / exact - 1) < 0.02
    assert abs(point / exact - 1) > 0.1


def test_2c_bake_from_mitsuba_emitters():
    """Mitsuba's own emitters are sources: `constant` bakes to its value, `envmap` to
    what our lat-long lookup of the same image gives."""
    const = bake(mi.load_dict({"type": "constant", "radiance": {"type": "rgb", "value": [0.5, 1.0, 2.0]}}),
                 "octahedral", 8, samples=2)
    assert np.allclose(const.texels, [0.5, 1.0, 2.0], rtol=1e-5)
    img = np.random.default_rng(5).uniform(0.1, 2.0, size=(16, 32, 3)).astype(np.float32)
    via_mitsuba = bake(mi.load_dict({"type": "envmap", "bitmap": mi.Bitmap(img)}), "cube", 8, samples=2)
    via_ours = bake(EnvMap("latlong", img[None]), "cube", 8, samples=2)
    assert np.allclose(via_mitsuba.texels, via_ours.texels, rtol=1e-3)


def test_2d_nearest_source_filter_copies_texels_at_equal_grids():
    """Baking a map into its own parameterization and resolution with one sample per
    texel and a nearest lookup of the source gives the texels back (to float32 rounding)."""
    env = random_map("cube", 16)
    again = bake(env, "cube", 16, samples=1, filter="nearest")
    assert np.allclose(again.texels, env.texels, rtol=1e-6, atol=0)


# 3. baking, then looking up at texel centres, gives the texels back -----------------------------
@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("filter", ["nearest", "bilinear"])
def test_3_lookup_at_texel_centres_reproduces_texels(name, filter):
    p = get(name)
    n = 16
    env = random_map(name, n)
    faces, h, w = p.shape(n)
    u, v = p.texel_centers_uv((h, w))
    f = np.repeat(np.arange(faces), h * w)
    uv = mi.Point2f(np.tile(u.ravel(), faces), np.tile(v.ravel(), faces))
    d = p.map_to_direction(mi.UInt32(f.astype(np.uint32)), uv)
    got = rgb(env.lookup(d, filter)).reshape(faces, h, w, 3)
    want = env.texels.astype(np.float64)
    # disc layouts: texels whose centre lies outside the disc have no direction of their own
    keep = p.texel_valid(n)
    if p.invalid_region is not None:
        c = (np.arange(n) + 0.5) / n * 2 - 1
        keep &= (c[None, :] ** 2 + c[:, None] ** 2 < 0.999)[None]
    if name == "latlong":
        keep[:, [0, -1], :] = False  # the pole rows: one direction for a whole row
    assert np.allclose(got[keep], want[keep], rtol=1e-4, atol=1e-5)


# 4. bilinear lookups are continuous across every seam --------------------------------------------
def seam_pairs(name, n, k=4000, seed=2):
    """Pairs of directions a hair (1e-5 rad) apart on either side of the seams of ``name``."""
    rng = np.random.default_rng(seed)
    p = get(name)
    if name == "cube":  # points on cube edges
        t = rng.uniform(-1, 1, k)
        s = rng.choice([-1.0, 1.0], size=(k, 2))
        axis = rng.integers(0, 3, k)
        on = np.zeros((k, 3))
        for a in range(3):
            m = axis == a
            on[m, a] = t[m]
            on[m, (a + 1) % 3] = s[m, 0]
            on[m, (a + 2) % 3] = s[m, 1]
    elif name in ("octahedral", "equiarea"):  # the square's border folds
        t = rng.uniform(0, 1, k)
        side = rng.integers(0, 4, k)
        uv = np.where(side[:, None] == 0, np.stack([t * 0, t], 1),
             np.where(side[:, None] == 1, np.stack([t * 0 + 1, t], 1),
             np.where(side[:, None] == 2, np.stack([t, t * 0], 1), np.stack([t, t * 0 + 1], 1))))
        on = rgb_to_np(p.map_to_direction(mi.UInt32(np.zeros(k, np.uint32)), mi.Point2f(uv[:, 0], uv[:, 1])))
    elif name == "paraboloid":  # the equator, where the two discs meet
        phi = rng.uniform(0, 2 * np.pi, k)
        on = np.stack([np.cos(phi), np.sin(phi), np.zeros(k)], 1)
    elif name == "latlong":  # the seam at u = 0
        y = rng.uniform(-0.95, 0.95, k)
        on = np.stack([np.zeros(k), y, -np.sqrt(1 - y * y)], 1)
    else:
        raise ValueError(name)
    on /= np.linalg.norm(on, axis=1, keepdims=True)
    step = np.cross(on, rng.normal(size=(k, 3)))
    step /= np.linalg.norm(step, axis=1, keepdims=True)
    return on + 1e-5 * step, on - 1e-5 * step


def rgb_to_np(v):
    return np.stack([np.array(c, dtype=np.float64) for c in (v.x, v.y, v.z)], axis=1)


def max_jump(env, a, b):
    return np.abs(rgb(env.lookup(to_vec(a))) - rgb(env.lookup(to_vec(b)))).max()


def neighbour_texel_jump(env):
    t = env.texels.astype(np.float64)
    return max(np.abs(np.diff(t, axis=1)).max(), np.abs(np.diff(t, axis=2)).max())


@pytest.mark.parametrize("name", ["cube", "octahedral", "equiarea", "latlong"])
def test_4_bilinear_is_continuous_across_seams(name):
    n = 32
    env = random_map(name, n)
    a, b = seam_pairs(name, n)
    jump = max_jump(env, a, b)
    # a hair of 1e-5 rad is ~1e-4 texel: the jump must be tiny against a texel-to-texel step
    assert jump < 0.01 * neighbour_texel_jump(env)


def test_4c_paraboloid_seam_is_at_most_a_texel_step():
    """The two discs' texel grids do not line up along the equator, so their bilinear
    reconstructions differ there: the dual paraboloid's seam. Its jump stays within one
    neighbouring-texel step, and on a smooth source it is small."""
    a, b = seam_pairs("paraboloid", 32)
    noisy = random_map("paraboloid", 32)
    assert max_jump(noisy, a, b) <= neighbour_texel_jump(noisy)
    smooth = bake(smooth_source, "paraboloid", 32)
    assert max_jump(smooth, a, b) <= 0.5 * neighbour_texel_jump(smooth)


def test_4b_seam_test_catches_a_broken_border(monkeypatch):
    """The same measure fails when the cube's border is filled by clamping to the face."""
    p = get("cube")
    monkeypatch.setattr(p, "pad", lambda t: np.pad(t, ((0, 0), (1, 1), (1, 1), (0, 0)), mode="edge"))
    env = random_map("cube", 32)
    a, b = seam_pairs("cube", 32)
    assert max_jump(env, a, b) > 0.1 * neighbour_texel_jump(env)


# 5. nothing outside a disc darkens a lookup -----------------------------------------------
@pytest.mark.parametrize("name", ["sphere", "paraboloid"])
@pytest.mark.parametrize("filter", ["nearest", "bilinear", "mipmap"])
def test_5_constant_disc_map_reads_constant_everywhere(name, filter):
    n = 32
    env = bake(lambda d: mi.Color3f(1.0), name, n, samples=2)
    d = np.concatenate([random_directions(100_000), [[0, 0, -1.0]]])
    # directions grazing the rims
    phi = np.random.default_rng(3).uniform(0, 2 * np.pi, 20_000)
    for z in (-0.9999, -1e-4, 1e-4):
        r = np.sqrt(1 - z * z)
        d = np.concatenate([d, np.stack([r * np.cos(phi), r * np.sin(phi), np.full_like(phi, z)], 1)])
    footprint = mi.Float(np.full(len(d), 1e-3, np.float32)) if filter == "mipmap" else None
    got = rgb(env.lookup(to_vec(d), filter, footprint))
    assert np.allclose(got, 1.0, atol=1e-5)


# 6. mip chains ------------------------------------------------------------------------------
@pytest.mark.parametrize("name", NAMES)
def test_6_mip_levels_keep_the_power(name):
    p = get(name)
    n = 32
    env = bake(smooth_source, name, n, samples=2)
    levels = build_mip_chain(p, env.texels)
    assert len(levels) >= 3
    powers = [np.einsum("fhwc,fhw->c", lvl.astype(np.float64), p.texel_solid_angles(lvl.shape[1]))
              for lvl in levels]
    for pw in powers[1:]:
        assert np.allclose(pw, powers[0], rtol=1e-5)


@pytest.mark.parametrize("name", NAMES)
def test_6b_mipmap_tiny_footprint_is_bilinear_and_huge_is_the_coarsest_level(name):
    env = random_map(name, 32)
    d = random_directions(5000, seed=4)
    if get(name).invalid_region is not None:
        d = d[np.abs(d[:, 2]) < 0.9]  # away from the sphere map's singular rim
    dv = to_vec(d)
    tiny = mi.Float(np.full(len(d), 1e-12, np.float32))
    assert np.allclose(rgb(env.lookup(dv, "mipmap", tiny)), rgb(env.lookup(dv, "bilinear")), rtol=1e-5)
    huge = mi.Float(np.full(len(d), 100.0, np.float32))
    coarse = env.mip_chain()[-1]
    got = rgb(env.lookup(dv, "mipmap", huge))
    assert got.min() >= coarse.min() - 1e-5 and got.max() <= coarse.max() + 1e-5


def test_6c_mipmap_level_follows_the_footprint():
    """A footprint of k² level-0 texels reads level log2(k): a checker averages to grey."""
    n = 64
    p = get("equiarea")
    i, j = np.meshgrid(np.arange(n), np.arange(n))
    texels = np.repeat(((i + j) % 2).astype(np.float32)[None, ..., None], 3, axis=3)
    env = EnvMap(p, texels)
    d = random_directions(2000, seed=5)
    texel = 4 * np.pi / n ** 2
    for k, contrast_max in ((1, 1.01), (8, 0.05)):
        got = rgb(env.lookup(to_vec(d), "mipmap", mi.Float(np.full(len(d), texel * k * k, np.float32))))
        assert np.abs(got - 0.5).max() <= contrast_max / 2 + 1e-6


# 7. errors ------------------------------------------------------------------------------------
def test_7_bad_inputs():
    with pytest.raises(InputError, match="do not fit"):
        EnvMap("cube", np.zeros((1, 8, 8, 3), np.float32))
    with pytest.raises(InputError, match="samples"):
        bake(smooth_source, "cube", 8, samples=0)
    with pytest.raises(InputError, match="resolution"):
        bake(smooth_source, "octahedral", 7)
    with pytest.raises(InputError, match="unknown filter"):
        random_map("cube", 4).lookup(to_vec([[0, 0, 1]]), "cubic")
    with pytest.raises(InputError, match="footprint"):
        random_map("cube", 4).lookup(to_vec([[0, 0, 1]]), "mipmap")
    with pytest.raises(InputError, match="cannot bake"):
        bake(42, "cube", 4)


# 8. to_world rotates the map ------------------------------------------------------------------
def test_8_to_world_rotates_lookups():
    rot = mi.ScalarTransform4f().rotate([0, 1, 0], 90)
    env = bake(smooth_source, "cube", 32, samples=2)
    turned = EnvMap("cube", env.texels, to_world=rot)
    d = random_directions(1000, seed=6)
    d_map = np.array(rot.matrix)[:3, :3] @ d.T
    assert np.allclose(rgb(turned.eval(to_vec(d_map.T))), rgb(env.eval(to_vec(d))), rtol=1e-5)
