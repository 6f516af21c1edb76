"""What the reflectmap BSDF proves: on a lone mirror it is the path-traced conductor; it
ignores what real reflections show (occluders); per-vertex texgen converges to per-pixel
with tessellation; mipmapping cuts aliasing; glossy lookups are exact where the split sum
is (a constant environment); the sphere map can follow the camera."""

from __future__ import annotations

import mitsuba as mi
import numpy as np
import pytest

import mi_envmap
from mi_envmap import io
from mi_envmap.mitsuba import meshes
from mi_envmap.maps.envmap import bake
from mi_envmap.errors import InputError
from mi_envmap.param import PARAMETERIZATIONS
from mi_envmap.maps.sources import builtin_test_environment

NAMES = list(PARAMETERIZATIONS)


@pytest.fixture(scope="module")
def env_file(tmp_path_factory):
    """The test environment as a lat-long EXR, 128 rows."""
    path = tmp_path_factory.mktemp("env") / "test_env.exr"
    io.write_map(path, "latlong", bake(builtin_test_environment, "latlong", 128, samples=4).texels)
    return str(path)


def camera(origin=(0, 0, 6), size=64, spp=4, fov=22.0, jitter=True):
    sampler = {"type": "stratified", "sample_count": spp, "jitter": jitter}
    return {"type": "perspective", "fov": fov,
            "to_world": mi.ScalarTransform4f().look_at(origin=list(origin), target=[0, 0, 0], up=[0, 1, 0]),
            "film": {"type": "hdrfilm", "width": size, "height": size, "rfilter": {"type": "box"}},
            "sampler": sampler}


def scene(objects: dict, environment: dict, **cam) -> dict:
    return {"type": "scene", "integrator": {"type": "path", "max_depth": 6},
            "sensor": camera(**cam), "environment": environment, **objects}


def render(d: dict, spp=None, seed=0) -> np.ndarray:
    s = mi_envmap.load_dict(d)
    img = mi.render(s, seed=seed) if spp is None else mi.render(s, spp=spp, seed=seed)
    return np.array(img, dtype=np.float64)


def rel_rms(a, b, mask=None):
    if mask is not None:
        a, b = a[mask], b[mask]
    return float(np.sqrt(np.mean((a - b) ** 2)) / np.sqrt(np.mean(b ** 2)))


def envmap_emitter(path):
    return {"type": "envmap", "filename": path}


# 1. a lone mirror is the path-traced conductor ---------------------------------------------
@pytest.mark.parametrize("material", ["none", "Au"])
def test_1_lone_mirror_equals_path_traced_conductor(env_file, material):
    env = envmap_emitter(env_file)
    real = render(scene({"ball": {"type": "sphere", "bsdf": {"type": "conductor", "material": material}}}, env))
    mapped = render(scene({"ball": {"type": "sphere", "bsdf": {
        "type": "reflectmap", "parameterization": "latlong", "filename": env_file, "material": material}}}, env))
    # same texels, same lookup as Mitsuba's envmap, same pixel samples: equal to float noise
    assert rel_rms(mapped, real) < 1e-3


@pytest.mark.parametrize("name", NAMES)
def test_1b_lone_mirror_in_every_parameterization_converges(env_file, name):
    """Baked into any parameterization from the same lat-long, the error against the
    path-traced mirror falls as the map gets finer (the test environment's checkers and
    zone plate keep it large at these sizes: it is made to be hard)."""
    env = envmap_emitter(env_file)
    real = render(scene({"ball": {"type": "sphere", "bsdf": {"type": "conductor", "material": "none"}}}, env))
    errors = []
    for n in (16, 32, 64):
        mapped = render(scene({"ball": {"type": "sphere", "bsdf": {
            "type": "reflectmap", "parameterization": name, "source": env_file, "resolution": n}}}, env))
        errors.append(rel_rms(mapped, real))
    assert errors[0] > errors[1] > errors[2]
    assert errors[2] < 0.6 * errors[0]


def test_1c_an_occluder_shows_in_the_real_mirror_only(env_file):
    """A red ball beside the mirror: the path-traced mirror reflects it, the reflection-
    mapped one does not - measured on the mirror pixels where the ball appears."""
    env = envmap_emitter(env_file)
    mirror = {"type": "sphere", "bsdf": {"type": "conductor", "material": "none"}}
    mapped_mirror = {"type": "sphere", "bsdf": {"type": "reflectmap", "parameterization": "latlong",
                                                "filename": env_file}}
    red = {"type": "sphere", "radius": 0.5, "to_world": mi.ScalarTransform4f().translate([1.6, 0.0, 1.2]),
           "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.9, 0.05, 0.05]}}}
    real_without = render(scene({"ball": mirror}, env))
    real_with = render(scene({"ball": mirror, "red": red}, env))
    mapped_with = render(scene({"ball": mapped_mirror, "red": red}, env))
    # where the red ball shows in the real mirror (not where it is seen directly)
    red_itself = render(scene({"red": red}, {"type": "constant", "radiance": {"type": "rgb", "value": 0.0}}))
    reflected = (np.abs(real_with - real_without).max(axis=2) > 0.05) & (red_itself.max(axis=2) == 0)
    assert reflected.sum() > 20
    assert rel_rms(mapped_with, real_without, reflected) < 1e-3
    assert rel_rms(mapped_with, real_with, reflected) > 0.2


def test_1d_the_rest_of_the_scene_keeps_its_lighting_and_noise(env_file):
    """A diffuse floor beside the ball is lit as it is beside the real mirror: light
    sampling never picks the hook, and floor paths that hit the ball get what the mirror
    would reflect (without the floor's own reflection). Measured on the floor away from
    the ball: the difference to the real mirror's scene is within the noise, and the noise
    (against a second seed) is the same."""
    env = envmap_emitter(env_file)
    floor = {"type": "rectangle", "bsdf": {"type": "diffuse"},
             "to_world": mi.ScalarTransform4f().translate([0, -1.0, 0]).rotate([1, 0, 0], -90).scale(6)}
    ball_at = mi.ScalarTransform4f().translate([1.2, 0, -2])
    real = {"type": "sphere", "to_world": ball_at, "bsdf": {"type": "conductor", "material": "none"}}
    mapped = {"type": "sphere", "to_world": ball_at, "bsdf": {"type": "reflectmap", "parameterization": "latlong",
                                                              "filename": env_file}}
    kw = dict(origin=(0, 2, 6), size=48, spp=16)
    with_real = [render(scene({"floor": floor, "ball": real}, env, **kw), seed=s) for s in (0, 1)]
    with_map = [render(scene({"floor": floor, "ball": mapped}, env, **kw), seed=s) for s in (0, 1)]
    far = np.zeros(with_real[0].shape[:2], bool)
    far[30:, :20] = True  # the floor's near left corner, away from the ball (upper right)
    noise_real = rel_rms(with_real[1], with_real[0], far)
    noise_map = rel_rms(with_map[1], with_map[0], far)
    assert rel_rms(with_map[0], with_real[0], far) < noise_real
    assert noise_map == pytest.approx(noise_real, rel=0.1)


# 2. per-vertex texgen ---------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["sphere", "cube"])
def test_2_per_vertex_converges_to_per_pixel_with_tessellation(tmp_path, name):
    env = {"type": "constant", "radiance": {"type": "rgb", "value": 0.0}}
    differences = []
    for rings in (6, 12, 24, 48):
        path = str(tmp_path / f"sphere_{rings}.ply")
        meshes.uv_sphere(rings, 2 * rings).write_ply(path)
        imgs = []
        for texgen in ("per_pixel", "per_vertex"):
            bsdf = {"type": "reflectmap", "parameterization": name, "source": "builtin:test",
                    "resolution": 128, "texgen": texgen}
            imgs.append(render(scene({"ball": {"type": "ply", "filename": path, "bsdf": bsdf}}, env)))
        differences.append(rel_rms(imgs[1], imgs[0]))
    assert differences[0] > 0.2  # coarse: measurably different
    assert all(b < a for a, b in zip(differences, differences[1:]))


# 3. mipmapping cuts raster aliasing ---------------------------------------------------------------
@pytest.mark.parametrize("name", NAMES)
def test_3_mipmap_cuts_aliasing_against_bilinear(name):
    """1 sample per pixel at pixel centres against 64 jittered samples, same configuration,
    on the test environment's checkers and zone plate, on a small mirror ball."""
    env = {"type": "constant", "radiance": {"type": "rgb", "value": 0.0}}
    aliasing = {}
    for filt in ("bilinear", "mipmap"):
        bsdf = {"type": "reflectmap", "parameterization": name, "source": "builtin:test",
                "resolution": 256, "filter": filt}
        objects = {"ball": {"type": "sphere", "bsdf": bsdf}}
        one = render(scene(objects, env, size=48, spp=1, jitter=False))
        ss = render(scene(objects, env, size=48, spp=64))
        aliasing[filt] = rel_rms(one, ss)
    assert aliasing["mipmap"] < aliasing["bilinear"]


# 4. glossy ---------------------------------------------------------------------------------------
def test_4_glossy_in_a_constant_environment_equals_the_rough_conductor(tmp_path):
    """Where L is constant the split sum is exact: E(μ) L."""
    path = str(tmp_path / "white.exr")
    io.write_map(path, "cube", np.ones((6, 8, 8, 3), np.float32))
    env = {"type": "constant", "radiance": {"type": "rgb", "value": 1.0}}
    rough = {"ball": {"type": "sphere", "bsdf": {
        "type": "roughconductor", "material": "Cu", "distribution": "ggx", "alpha": 0.3}}}
    real = render(scene(rough, env), spp=256)
    second = render(scene(rough, env), spp=256, seed=7)
    # same spp and seed: the same pixel samples, so silhouettes cover the same
    mapped = render(scene({"ball": {"type": "sphere", "bsdf": {
        "type": "reflectmap", "filename": path, "material": "Cu", "roughness": 0.3}}}, env), spp=256)
    # the ball's pixels (the background reads 1), silhouettes left out
    ball = real.max(axis=2) < 0.999
    ball = ball & np.roll(ball, 1, 0) & np.roll(ball, -1, 0) & np.roll(ball, 1, 1) & np.roll(ball, -1, 1)
    noise = rel_rms(second, real, ball)
    # no farther from the reference than a second, independent reference is
    assert rel_rms(mapped, real, ball) < noise


# 5. the view-dependent sphere map -------------------------------------------------------------
def test_5_view_dependent_sphere_map_follows_the_camera():
    env = {"type": "constant", "radiance": {"type": "rgb", "value": 0.0}}
    def ball(view_dependent):
        return {"ball": {"type": "sphere", "bsdf": {"type": "reflectmap", "parameterization": "sphere",
                                                    "source": "builtin:test", "resolution": 64,
                                                    "view_dependent": view_dependent}}}
    front, side = (0, 0, 6), (6, 0, 0)
    follows = [render(scene(ball(True), env, origin=o)) for o in (front, side)]
    fixed = [render(scene(ball(False), env, origin=o)) for o in (front, side)]
    assert rel_rms(follows[1], follows[0]) < 1e-3
    assert rel_rms(fixed[1], fixed[0]) > 0.05


# 6. bad input ------------------------------------------------------------------------------------
@pytest.mark.parametrize("bsdf, message", [
    ({"parameterization": "mercator", "source": "builtin:test", "resolution": 8}, "unknown parameterization .mercator."),
    ({"source": "builtin:test", "resolution": 8, "filter": "cubic"}, "unknown filter"),
    ({"source": "builtin:test", "resolution": 8, "texgen": "per_face"}, "unknown texgen"),
    ({"parameterization": "cube", "source": "builtin:test", "resolution": 8, "view_dependent": True},
     "view_dependent needs a sphere map"),
    ({"source": "builtin:test"}, "needs 'resolution'"),
    ({"source": "builtin:test", "resolution": 8, "texgen": "per_vertex"}, "needs a triangle mesh"),
    ({}, "no map given"),
])
def test_6_bad_input_is_one_clear_error(bsdf, message):
    env = {"type": "constant", "radiance": {"type": "rgb", "value": 1.0}}
    d = scene({"ball": {"type": "sphere", "bsdf": {"type": "reflectmap", **bsdf}}}, env)
    with pytest.raises(InputError, match=message):
        mi_envmap.load_dict(d)


def test_6b_per_vertex_needs_vertex_normals(tmp_path):
    path = str(tmp_path / "ball.ply")
    meshes.uv_sphere(6, 12).write_ply(path)
    env = {"type": "constant", "radiance": {"type": "rgb", "value": 1.0}}
    bsdf = {"type": "reflectmap", "source": "builtin:test", "resolution": 8, "texgen": "per_vertex"}
    faceted = {"ball": {"type": "ply", "filename": path, "face_normals": True, "bsdf": bsdf}}
    with pytest.raises(InputError, match="without vertex normals"):
        mi_envmap.load_dict(scene(faceted, env))
