"""What the *_envmap emitter plugins prove.

1. the six plugins register once per variant, expose exactly ``data`` and ``scale``,
   and print their parameters;
2. Mitsuba's chi-square harness accepts the sampling of every plugin on a non-trivial
   map, and
3. rejects it when the pdf is deliberately wrong (scaled, Jacobian dropped);
4. sampling weight == eval / pdf, pdf_direction == the sampled pdf, pdf > 0 wherever
   the radiance is, no sample lost or off the disc;
5. white furnace per parameterization (path, volpath, direct, ptracer);
6. agreement with Mitsuba's envmap: error falls with resolution, within 2x the noise
   floor at 512 (slow); ``latlong_envmap`` on the same texels is ``envmap``;
7. bad input: a clear message naming the plugin and the parameter, no crash;
8. the loaders set the bounding sphere: a floor under a roof is not lit through it;
9. traverse / parameters_changed, to_world, the scene file and ``render_file``.
"""

from __future__ import annotations

import gc
import os

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest
from mitsuba.python.chi2 import ChiSquareTest, EmitterAdapter, SphericalDomain

from mi_envmap import io
from mi_envmap.maps.envmap import bake
from mi_envmap.errors import InputError
from mi_envmap.param import PARAMETERIZATIONS, get
from mi_envmap.mitsuba.registry import EMITTER_PLUGINS, plugin_module, register
from mi_envmap.mitsuba.scene import load_dict, load_file
from mi_envmap.maps.envmap import load_source
from support import ROOT

NAMES = list(PARAMETERIZATIONS)
T = mi.ScalarTransform4f


pytestmark = pytest.mark.usefixtures("registered")


def emitter(name, **kw):
    return load_dict({"type": f"{name}_envmap", **kw})


def write(tmp_path, name, texels, fname=None):
    path = tmp_path / (fname or f"{name}.exr")
    io.write_map(path, name, texels)
    return str(path)


def constant_texels(name, n, value=1.0):
    p = get(name)
    tex = np.full((*p.shape(n), 3), value, dtype=np.float32)
    tex[~p.texel_valid(n)] = 0.0
    return tex


def uniform_samples(n, seed=0):
    rng = np.random.default_rng(seed)
    return mi.Point2f(rng.random(n).astype(np.float32), rng.random(n).astype(np.float32))


def radiance(em, d):
    si = dr.zeros(mi.SurfaceInteraction3f, dr.width(d))
    si.wi = -d
    return np.array(em.eval(si))


def pdf_of(em, d):
    ds = dr.zeros(mi.DirectionSample3f, dr.width(d))
    ds.d = d
    return np.array(em.pdf_direction(dr.zeros(mi.Interaction3f, dr.width(d)), ds))


def furnace_scene(em, integrator="path", spp=64, size=32):
    integ = {"type": integrator} if integrator == "direct" else {"type": integrator, "max_depth": 8}
    return load_dict({**furnace_scene_dict(em, spp, size), "integrator": integ})


def furnace_scene_dict(em, spp=64, size=32):
    return {
        "type": "scene",
        "sensor": {"type": "perspective", "fov": 30, "to_world": T().look_at([0, 0, 4], [0, 0, 0], [0, 1, 0]),
                   "film": {"type": "hdrfilm", "width": size, "height": size, "rfilter": {"type": "box"}},
                   "sampler": {"type": "independent", "sample_count": spp}},
        "sphere": {"type": "sphere", "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": [1, 1, 1]}}},
        "env": em}


# 1. registration, traverse, to_string ----------------------------------------------------------
def test_1_register_six_plugins_once_per_variant():
    assert register() == EMITTER_PLUGINS
    assert register() == EMITTER_PLUGINS  # idempotent
    assert set(EMITTER_PLUGINS) == {f"{n}_envmap" for n in NAMES}
    module = plugin_module()
    classes = module.emitter_classes()
    assert module.emitter_classes() == classes  # one class per variant and plugin
    for name in NAMES:
        em = emitter(name, source="builtin:test", resolution=8)
        assert module.is_envmap_emitter(em) and type(em) is classes[f"{name}_envmap"]
        assert em.is_environment()
        params = mi.traverse(em)
        assert sorted(params.keys()) == ["data", "scale", "to_world"]
        assert tuple(params["data"].shape) == (*get(name).shape(8), 3)
        text = str(em)
        for item in (f"{name}_envmap", f"parameterization = {name}", 'source = "builtin:test"',
                     "resolution = 8", "filter = bilinear", "scale = 1.0", "to_world"):
            assert item in text, (item, text)


def test_1b_register_in_a_scalar_variant_makes_classes_that_forward_to_the_jit_twin():
    from mi_envmap.mitsuba import twin
    current = mi.variant()
    try:
        mi.set_variant("scalar_rgb")
        assert register() == EMITTER_PLUGINS
        em = load_dict({"type": "cube_envmap", "source": "builtin:test", "resolution": 4})
        assert twin.is_twin(em) and type(em.twin).__name__ == type(em).__name__
        assert isinstance(em, mi.Emitter) and "cube_envmap" in str(em)
        del em
    finally:
        gc.collect()
        mi.set_variant(current)
    assert register() == EMITTER_PLUGINS


# 2. chi-square: accepted ------------------------------------------------------------------------
def chi2_test(name, pdf_transform=None, seed=0):
    """Mitsuba's chi-square harness on builtin:test baked at 16: EmitterAdapter's pdf
    functor, SphericalDomain; samples are weighted 1, or 0 where sample_direction
    rejected them (a rim cell of a disc layout: zero weight, zero pdf), since those
    are not samples of the returned pdf. 4M samples, 16^2 integration points per cell
    (the sun disc, 2 degrees at 200x the sky, is sharp at this resolution)."""
    spec = {"type": f"{name}_envmap", "source": "builtin:test", "resolution": 16}
    _, pdf_func = EmitterAdapter(f"{name}_envmap", spec)
    em = load_dict(spec)

    def sample_func(sample):
        ds, _ = em.sample_direction(dr.zeros(mi.Interaction3f), sample)
        return ds.d, mi.Float(dr.select(ds.pdf > 0.0, 1.0, 0.0))

    pdf = pdf_func if pdf_transform is None else (lambda wo: pdf_transform(em, wo, pdf_func(wo)))
    chi2 = ChiSquareTest(domain=SphericalDomain(), sample_func=sample_func, pdf_func=pdf,
                         sample_dim=2, sample_count=4_000_000, res=101, ires=16, seed=seed)
    ok = chi2.run(significance_level=0.01, test_count=len(NAMES), quiet=True)
    return ok, chi2


@pytest.mark.parametrize("name", NAMES)
def test_2_chi2_accepts_the_sampling(name):
    ok, chi2 = chi2_test(name)
    assert ok, chi2.messages
    assert chi2.p_value > 0.01 / len(NAMES)


# 3. chi-square: a wrong pdf is rejected -----------------------------------------------------------
def _scaled(em, wo, pdf):
    return pdf * 1.3


def _no_jacobian(em, wo, pdf):
    """The density in uv handed out as if it were per steradian."""
    d = wo if em._w2m is None else em._w2m @ wo
    face, uv = em.param.direction_to_map(d)
    return em.sampler.eval(face, uv)


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("wrong", [_scaled, _no_jacobian], ids=["scaled_1.3", "jacobian_dropped"])
def test_3_chi2_rejects_a_wrong_pdf(name, wrong):
    ok, chi2 = chi2_test(name, wrong)
    assert not ok
    assert chi2.p_value < 1e-6


# 4. weights, pdfs, support ------------------------------------------------------------------------
@pytest.mark.parametrize("name", NAMES)
def test_4_weight_is_eval_over_pdf_and_pdf_direction_matches(name):
    em = emitter(name, source="builtin:test", resolution=32, scale=2.0)
    n = 200_000
    it = dr.zeros(mi.Interaction3f, n)
    ds, w = em.sample_direction(it, uniform_samples(n, 3))
    pdf = np.array(ds.pdf)
    ok = pdf > 0
    assert ok.all()  # no sample is lost, on the disc layouts' rims either
    assert np.allclose(np.array(dr.norm(ds.d))[ok], 1.0, atol=1e-5)
    w, ev = np.array(w), radiance(em, ds.d)
    assert np.all(w[:, ~ok] == 0.0)
    assert np.allclose(w[:, ok], ev[:, ok] / pdf[ok], rtol=1e-3, atol=0)
    pdf_dir = pdf_of(em, ds.d)
    assert np.allclose(pdf_dir[ok], pdf[ok], rtol=1e-3, atol=0)
    assert np.all(np.array(ds.dist) > 0) and not np.any(np.array(ds.delta))
    # the pdf is > 0 wherever the looked-up radiance is (uniform directions)
    d = mi.warp.square_to_uniform_sphere(uniform_samples(n, 4))
    lum = radiance(em, d).max(axis=0)
    assert lum.min() > 0.0  # builtin:test has no black direction
    assert np.all(pdf_of(em, d) > 0.0)


@pytest.mark.parametrize("name", ["sphere", "paraboloid"])
def test_4b_no_sample_lands_off_the_disc(name):
    n = 16
    em = emitter(name, source="builtin:test", resolution=n)
    p = get(name)
    face, uv, pdf_uv = em.sampler.sample(uniform_samples(100_000, 5))
    face, u, v, pdf_uv = np.array(face), np.array(uv.x), np.array(uv.y), np.array(pdf_uv)
    valid = np.array(p.valid(mi.UInt32(face), mi.Point2f(u, v)))
    ds, w = em.sample_direction(dr.zeros(mi.Interaction3f, len(u)), uniform_samples(100_000, 5))
    active = np.array(ds.pdf) > 0
    assert valid.all() and active.all() and np.all(pdf_uv > 0)  # every sample on the disc
    col = np.clip((u * n).astype(int), 0, n - 1)
    row = np.clip((v * n).astype(int), 0, n - 1)
    assert np.all(p.texel_valid(n)[face, row, col])
    # negative control: the sampler's density is 0 off the disc
    assert np.all(np.array(em.sampler.eval(mi.UInt32(face), mi.Point2f(np.full_like(u, 0.02), np.full_like(v, 0.02)))) == 0)


def test_4c_to_world_rotates_lookups_and_sampling():
    rot = T().rotate([0, 1, 0], 90) @ T().rotate([1, 0, 0], 30)
    plain = emitter("cube", source="builtin:test", resolution=16)
    turned = emitter("cube", source="builtin:test", resolution=16, to_world=rot)
    d_map = mi.warp.square_to_uniform_sphere(uniform_samples(10_000, 6))
    d_world = mi.Transform4f(rot) @ d_map
    assert np.allclose(radiance(turned, d_world), radiance(plain, d_map), rtol=1e-4, atol=1e-5)
    assert np.allclose(pdf_of(turned, d_world), pdf_of(plain, d_map), rtol=1e-4)
    ds_p, w_p = plain.sample_direction(dr.zeros(mi.Interaction3f, 1000), uniform_samples(1000, 7))
    ds_t, w_t = turned.sample_direction(dr.zeros(mi.Interaction3f, 1000), uniform_samples(1000, 7))
    assert np.allclose(np.array(ds_t.d), np.array(mi.Transform4f(rot) @ ds_p.d), atol=1e-5)
    assert np.allclose(np.array(w_t), np.array(w_p), rtol=1e-5)


# 5. white furnace ---------------------------------------------------------------------------------
@pytest.mark.parametrize("name", NAMES)
def test_5_white_furnace(name, tmp_path):
    path = write(tmp_path, name, constant_texels(name, 16))
    for integrator, tol, spp in (("path", 0.01, 64), ("volpath", 0.01, 64), ("direct", 0.01, 64),
                                 ("ptracer", 0.05, 512)):  # light tracing: noisier, sample_ray
        scene = furnace_scene({"type": f"{name}_envmap", "filename": path}, integrator, spp=spp)
        img = np.array(mi.render(scene, seed=1))
        centre = img[8:24, 8:24, :3]  # on the sphere
        assert abs(centre.mean() - 1.0) < tol, (integrator, centre.mean())
        if integrator != "ptracer":
            assert abs(img[..., :3].mean() - 1.0) < tol
            assert np.abs(centre - 1.0).max() < 0.25
        del scene


def test_5b_furnace_fails_without_the_jacobian(tmp_path, monkeypatch):
    """Negative control: with emitter sampling alone (direct, no BSDF samples), a pdf
    that forgets the Jacobian breaks the furnace."""
    path = write(tmp_path, "cube", constant_texels("cube", 16))
    module = plugin_module()
    cls = module.emitter_classes()["cube_envmap"]
    real = cls._sample_map

    def broken(self, sample, active):
        face, uv, d, pdf, active = real(self, sample, active)
        return face, uv, d, pdf * self.param.jacobian(face, uv), active

    def emitter_only():
        scene = load_dict({**furnace_scene_dict({"type": "cube_envmap", "filename": path}),
                           "integrator": {"type": "direct", "emitter_samples": 4, "bsdf_samples": 0}})
        img = np.array(mi.render(scene, seed=1))[8:24, 8:24, :3]
        del scene
        gc.collect()
        return float(img.mean())

    assert abs(emitter_only() - 1.0) < 0.01
    monkeypatch.setattr(cls, "_sample_map", broken)
    assert abs(emitter_only() - 1.0) > 0.1


# 6. agreement with Mitsuba's envmap ----------------------------------------------------------------
def agreement_scene(em, spp, size=64):
    return load_dict({
        "type": "scene", "integrator": {"type": "path", "max_depth": 3},
        "sensor": {"type": "perspective", "fov": 60, "to_world": T().look_at([3, 1.2, 1.5], [0, 0.8, 0], [0, 1, 0]),
                   "film": {"type": "hdrfilm", "width": size, "height": size, "rfilter": {"type": "box"}},
                   "sampler": {"type": "independent", "sample_count": spp}},
        "mirror": {"type": "sphere", "center": [0, 1, 0], "radius": 0.8, "bsdf": {"type": "conductor"}},
        "ball": {"type": "sphere", "center": [0.5, 0.3, 1.2], "radius": 0.3, "bsdf": {"type": "diffuse"}},
        "floor": {"type": "rectangle", "to_world": T().rotate([1, 0, 0], -90).scale(3), "bsdf": {"type": "diffuse"}},
        "env": em})


def render_with(em, spp, seed, size=64):
    scene = agreement_scene(em, spp, size)
    img = np.array(mi.render(scene, seed=seed), dtype=np.float64)[..., :3]
    del scene
    gc.collect()
    return img


def rmse(a, b):
    return float(np.sqrt(np.mean((a - b) ** 2)))


@pytest.fixture(scope="module")
def lit_by_envmap(tmp_path_factory):
    """Test 6's source and reference: builtin:test baked to a lat-long map of 512 rows, its
    file, and Mitsuba's envmap on those texels rendered at 256 spp with seed 1 (the
    reference) and seed 2 (a second one: the noise floor is their RMSE), once for every
    parameterization's test."""
    lat = bake(load_source("builtin:test"), "latlong", 512, samples=4)
    src = write(tmp_path_factory.mktemp("agreement"), "latlong", lat.texels, "source.exr")
    anchor = {"type": "envmap", "bitmap": mi.Bitmap(lat.texels[0])}
    ref = render_with(anchor, 256, 1)
    return src, ref, rmse(ref, render_with(anchor, 256, 2))


@pytest.mark.slow
@pytest.mark.parametrize("name", NAMES)
def test_6_error_falls_with_resolution_and_meets_the_noise_floor(lit_by_envmap, name):
    """A lat-long map (builtin:test at 512 rows) lit by Mitsuba's envmap: the reference
    (256 spp, seed 1) and a second one (seed 2) give the noise floor. Each of ours,
    baked from that map at 64 .. 512, renders with the reference's seed (common random
    numbers: camera, BSDF and Russian-roulette samples coincide), so the error shows
    the map's resolution: it must fall at every step and end within 2x the floor.
    Seen: 2.2-3.3 floors at 64, 0.15-0.52 at 512. (One test per parameterization, so
    that test processes share them out.)"""
    src, ref, floor = lit_by_envmap
    errors = [rmse(render_with({"type": f"{name}_envmap", "source": src, "resolution": n}, 256, 1), ref)
              for n in (64, 128, 256, 512)]
    ratios = [round(e / floor, 3) for e in errors]
    assert all(a > b for a, b in zip(ratios, ratios[1:])), ratios
    assert ratios[-1] < 2.0, ratios
    assert ratios[0] > 1.0, ratios  # the test can see a coarse map


@pytest.mark.parametrize("rows", [16, 64])
def test_6b_latlong_envmap_is_mitsubas_envmap_on_the_same_texels(rows, tmp_path):
    texels = bake(load_source("builtin:test"), "latlong", rows, samples=2).texels
    anchor = {"type": "envmap", "bitmap": mi.Bitmap(texels[0])}
    ours_spec = {"type": "latlong_envmap", "filename": write(tmp_path, "latlong", texels)}
    # point-wise: the same radiance, the same pdf, the same samples
    ours, theirs = load_dict(ours_spec), mi.load_dict(anchor)
    d = mi.warp.square_to_uniform_sphere(uniform_samples(100_000, 8))
    # (v from atan2 here, from acos in envmap: a few lanes differ by ~1e-4 relative)
    assert np.allclose(radiance(ours, d), radiance(theirs, d), rtol=1e-3, atol=1e-5)
    # within 0.8 degrees of a pole envmap's acos(d.y) loses float32 digits: skip there
    off_pole = np.abs(np.array(d.y)) < 0.9999
    assert np.allclose(pdf_of(ours, d)[off_pole], pdf_of(theirs, d)[off_pole], rtol=1e-3, atol=1e-7)
    it = dr.zeros(mi.Interaction3f, 100_000)
    s = uniform_samples(100_000, 9)
    (ds_o, w_o), (ds_t, w_t) = ours.sample_direction(it, s), theirs.sample_direction(it, s)
    assert np.allclose(np.array(ds_o.d), np.array(ds_t.d), atol=1e-4)
    # next to the sun's texels the bilinear pdf is steep: the float32 difference of the two
    # direction -> uv paths (atan2 here, acos there) moves it by up to 2e-3 relative
    assert np.allclose(np.array(ds_o.pdf), np.array(ds_t.pdf), rtol=5e-3)
    assert np.allclose(np.array(w_o), np.array(w_t), rtol=1e-3, atol=1e-5)
    del ours, theirs
    gc.collect()
    # rendered: within noise of envmap (common random numbers make them near-identical)
    ref, ref2 = render_with(anchor, 64, 1, 32), render_with(anchor, 64, 2, 32)
    floor = rmse(ref, ref2)
    assert rmse(render_with(ours_spec, 64, 1, 32), ref) < 0.5 * floor
    assert rmse(render_with(ours_spec, 64, 2, 32), ref) < 1.3 * floor


# 7. bad input ---------------------------------------------------------------------------------------
BAD = [
    ("cube", {"filename": "x.exr", "source": "builtin:test", "resolution": 8},
     "cube_envmap: give either 'filename' or 'source', not both"),
    ("sphere", {}, "sphere_envmap: give 'filename' (a sphere map file), 'bitmap' (a mi.Bitmap) or 'source' "
                   "(with 'resolution'); none was given"),
    ("cube", {"source": "builtin:test", "resolution": 8, "filter": "cubic"},
     "cube_envmap: unknown filter 'cubic'; choose one of: nearest, bilinear"),
    ("cube", {"source": "builtin:test", "resolution": 0},
     "cube_envmap: parameter 'resolution' must lie in 1 .. 16384, got 0"),
    ("octahedral", {"source": "builtin:test", "resolution": 20000},
     "octahedral_envmap: parameter 'resolution' must lie in 1 .. 16384, got 20000"),
    ("octahedral", {"source": "builtin:test", "resolution": 7},
     "octahedral_envmap: parameter 'resolution': octahedral: resolution must be even"),
    ("latlong", {"source": "builtin:test", "resolution": 2},
     "latlong_envmap: parameter 'resolution': latlong: resolution must be an integer >= 3"),
    ("cube", {"source": "builtin:test"},
     "cube_envmap: parameter 'source' needs 'resolution'"),
    ("cube", {"source": "builtin:nothing", "resolution": 8},
     "cube_envmap: parameter 'source': unknown builtin source 'builtin:nothing'"),
    ("cube", {"source": "builtin:test", "resolution": 8, "scale": float("nan")},
     "cube_envmap: parameter 'scale' must be a finite number, got nan"),
    ("cube", {"source": "builtin:test", "resolution": 8, "colour": 1.0},
     "cube_envmap: unknown parameter(s) 'colour'"),
    ("cube", {"source": "builtin:test", "resolution": 8, "to_world": T().scale([1, 2, 1])},
     "cube_envmap: parameter 'to_world' must be a rotation"),
    ("cube", {"filename": "/nonexistent/sky.exr"},
     "cube_envmap: parameter 'filename': /nonexistent/sky.exr: no such file"),
]


@pytest.mark.parametrize("name,props,message", BAD, ids=[m.split(":")[1][:40] for _, _, m in BAD])
def test_7_bad_input_names_plugin_and_parameter(name, props, message):
    with pytest.raises(InputError) as e:
        emitter(name, **props)
    assert str(e.value).startswith(message), str(e.value)
    # through Mitsuba directly: the same message inside the parser's error
    with pytest.raises(RuntimeError, match=message.split(": ", 1)[1][:30].replace("(", r"\(")
                       .replace(")", r"\)").replace(".", r"\.").replace("?", r"\?")):
        mi.load_dict({"type": f"{name}_envmap", **props})


def test_7b_file_of_another_parameterization(tmp_path):
    path = write(tmp_path, "latlong", constant_texels("latlong", 8))
    with pytest.raises(InputError) as e:
        emitter("cube", filename=path)
    assert str(e.value) == (f"cube_envmap: parameter 'filename': {path} holds a latlong map (layout "
                            "latlong), not a cube map; use latlong_envmap, or give it as 'source' "
                            "(with 'resolution') to resample it")
    # as a source it is resampled, and 'resolution' with a filename is refused
    assert tuple(mi.traverse(emitter("cube", source=path, resolution=4))["data"].shape) == (6, 4, 4, 3)
    with pytest.raises(InputError, match="latlong_envmap: parameter 'resolution' applies to 'source' only"):
        emitter("latlong", filename=path, resolution=8)


def test_7c_nan_texels_in_a_file_and_in_data(tmp_path):
    img = np.ones((8, 16, 3), dtype=np.float32)
    img[3, 5, 1] = np.nan
    path = str(tmp_path / "nan.exr")
    mi.Bitmap(img).write(path)
    with pytest.raises(InputError) as e:
        emitter("latlong", filename=path)
    assert str(e.value).startswith(f"latlong_envmap: parameter 'filename': {path}: 1 texel(s) are NaN "
                                   "or infinite; the first at (face 0, row 3, col 5)")
    em = emitter("latlong", source="builtin:test", resolution=8)
    params = mi.traverse(em)
    bad = np.array(params["data"])
    bad[0, 2, 4, 0] = np.inf
    params["data"] = mi.TensorXf(bad)
    with pytest.raises(InputError) as e:
        params.update()
    assert str(e.value) == ("latlong_envmap: parameter 'data' holds 1 NaN or infinite texel(s), the first "
                            "at (face 0, row 2, col 4)")
    params["data"] = mi.TensorXf(np.ones((1, 8, 16, 4), np.float32))
    with pytest.raises(InputError, match=r"^latlong_envmap: parameter 'data': Environment map data has 4 channels, "
                                         r"expected 3 \(linear RGB, in RGB and mono variants\)$"):
        params.update()


@pytest.mark.parametrize("name", NAMES)
def test_7d_all_black_map_renders_black(name, tmp_path):
    path = write(tmp_path, name, constant_texels(name, 8, 0.0))
    em = emitter(name, filename=path)
    assert em.sampler.black and "all black" in str(em)
    ds, w = em.sample_direction(dr.zeros(mi.Interaction3f, 1000), uniform_samples(1000))
    assert np.all(np.isfinite(np.array(ds.pdf))) and np.all(np.array(w) == 0.0)
    del em, ds, w
    scene = furnace_scene({"type": f"{name}_envmap", "filename": path}, "path", spp=4, size=8)
    img = np.array(mi.render(scene))
    assert np.all(img == 0.0)


def test_7e_loader_errors_come_back_as_input_errors(tmp_path):
    xml = tmp_path / "bad.xml"
    xml.write_text('<scene version="3.0.0"><emitter type="cube_envmap">'
                   '<string name="source" value="builtin:test"/><integer name="resolution" value="-3"/>'
                   '</emitter></scene>')
    with pytest.raises(InputError, match=r"^cube_envmap: parameter 'resolution' must lie in 1 \.\. 16384, got -3$"):
        load_file(xml)
    with pytest.raises(InputError, match="no such scene file"):
        load_file(tmp_path / "missing.xml")
    # the process and the next render are fine
    scene = furnace_scene({"type": "cube_envmap", "source": "builtin:test", "resolution": 4}, spp=2, size=8)
    assert np.all(np.isfinite(np.array(mi.render(scene))))


# 8. shadow rays reach the scene's bounding sphere --------------------------------------------------
def roof_scene(em, loader):
    """A white floor under a black roof 3 units up; an orthographic camera looks down at
    the floor near the origin, which only the sky beyond the roof's edge (10 units away)
    lights."""
    return loader({
        "type": "scene", "integrator": {"type": "direct"},
        "sensor": {"type": "orthographic", "to_world": T().look_at([0, 0.5, 0], [0, 0, 0], [0, 0, 1]) @ T().scale([0.5, 0.5, 1]),
                   "film": {"type": "hdrfilm", "width": 8, "height": 8, "rfilter": {"type": "box"}},
                   "sampler": {"type": "independent", "sample_count": 256}},
        "floor": {"type": "rectangle", "to_world": T().rotate([1, 0, 0], -90).scale(10),
                  "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": [1, 1, 1]}}},
        "roof": {"type": "rectangle", "to_world": T().translate([0, 3, 0]).rotate([1, 0, 0], 90).scale(10),
                 "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0, 0, 0]}}},
        "env": em})


def test_8_floor_under_a_roof_is_not_lit_through_it(tmp_path):
    texels = constant_texels("latlong", 16)
    ref = roof_scene({"type": "envmap", "bitmap": mi.Bitmap(texels[0])}, mi.load_dict)
    expected = float(np.array(mi.render(ref, seed=1)).mean())
    del ref
    scene = roof_scene({"type": "latlong_envmap", "filename": write(tmp_path, "latlong", texels)}, load_dict)
    env = scene.environment()
    assert "bsphere = scene" in str(env)
    radius = float(np.array(scene.bbox().bounding_sphere().radius))
    assert abs(float(dr.slice(env._bs_radius)) / radius - 1.0) < 2e-4  # (1 + RayEpsilon)
    ours = float(np.array(mi.render(scene, seed=2)).mean())
    assert 0.03 < expected < 0.1  # mostly shadowed (an unoccluded floor would read 1)
    assert abs(ours / expected - 1.0) < 0.05, (ours, expected)
    # negative control: the unit sphere Mitsuba's envmap starts from, as it stays when
    # set_scene is never called, lets the sky through the roof
    env._bs_center, env._bs_radius = mi.Point3f(0.0), mi.Float(1.0)
    leaked = float(np.array(mi.render(scene, seed=2)).mean())
    assert leaked > 2.0 * expected


# 9. parameters, scene file, render_file ---------------------------------------------------------------
def test_9_traverse_updates_data_and_scale():
    em = emitter("cube", source="builtin:test", resolution=8)
    d = mi.warp.square_to_uniform_sphere(uniform_samples(2000, 10))
    before, pdf_before = radiance(em, d), pdf_of(em, d)
    params = mi.traverse(em)
    params["scale"] = 3.0
    params.update()
    assert np.allclose(radiance(em, d), 3.0 * before, rtol=1e-5)
    params["scale"] = 0.5  # a second update reaches the emitter too
    params.update()
    assert np.allclose(radiance(em, d), 0.5 * before, rtol=1e-5)
    params["scale"] = 3.0
    params.update()
    assert np.allclose(pdf_of(em, d), pdf_before, rtol=1e-6)
    # new texels (and a new resolution): radiance and sampling distribution follow
    p = get("cube")
    tex = np.full((*p.shape(4), 3), 0.1, np.float32)
    tex[2] = 5.0  # the +Y face bright
    params["data"] = mi.TensorXf(tex)
    params.update()
    assert "resolution = 4" in str(em)
    up = mi.Vector3f(0, 1, 0)
    assert np.allclose(radiance(em, up), 15.0, rtol=1e-5)
    params["data"] = mi.TensorXf(tex * 2.0)  # again, in place
    params.update()
    assert np.allclose(radiance(em, up), 30.0, rtol=1e-5)
    params["data"] = mi.TensorXf(tex)
    params.update()
    ds, w = em.sample_direction(dr.zeros(mi.Interaction3f, 10000), uniform_samples(10000, 11))
    assert (np.array(ds.d.y) > 0.5).mean() > 0.8  # samples follow the bright face
    assert np.allclose(np.array(w), radiance(em, ds.d) / np.array(ds.pdf), rtol=1e-3)


def test_9b_scene_file_and_render_file(tmp_path):
    from mi_envmap.mitsuba.render import render_file
    xml = ROOT / "scenes" / "emitter_sphere.xml"
    scene = load_file(xml, res=16, spp=4, width=32, height=32)
    env = scene.environment()
    assert type(env).__name__ == "CubeEnvMapEmitter" and "bsphere = scene" in str(env)
    img = np.array(mi.render(scene))
    assert img.shape == (32, 32, 3) and np.all(np.isfinite(img)) and img.mean() > 0.01
    del scene, env
    gc.collect()
    result = render_file(xml, tmp_path / "out.exr", spp=2, seed=3, params={"res": 8, "width": 16, "height": 12})
    assert result.path.is_file() and (result.width, result.height, result.spp, result.seed) == (16, 12, 2, 3)
    back = io.read_image(result.path)
    assert back.shape[:2] == (12, 16) and np.isfinite(back).all()
    with pytest.raises(InputError, match="--spp must be an integer >= 1"):
        render_file(xml, tmp_path / "x.exr", spp=0)
    with pytest.raises(InputError, match="cannot write .tif"):
        render_file(xml, tmp_path / "x.tif")


def test_9c_relative_filename_resolves_next_to_the_scene(tmp_path):
    write(tmp_path, "octahedral", constant_texels("octahedral", 8, 0.5), "sky.exr")
    xml = tmp_path / "scene.xml"
    xml.write_text('<scene version="3.0.0"><emitter type="octahedral_envmap">'
                   '<string name="filename" value="sky.exr"/></emitter></scene>')
    cwd = os.getcwd()
    try:
        os.chdir(ROOT)
        scene = load_file(xml)
    finally:
        os.chdir(cwd)
    assert np.allclose(radiance(scene.environment(), mi.Vector3f(0, 0, 1)), 0.5)


def test_9d_a_new_scale_does_not_recompile_the_render(tmp_path):
    path = write(tmp_path, "equiarea", constant_texels("equiarea", 8))
    scene = furnace_scene({"type": "equiarea_envmap", "filename": path}, "direct", spp=4, size=8)
    first = np.array(mi.render(scene, seed=1))
    params = mi.traverse(scene)
    key = [k for k in params.keys() if k.endswith(".scale") and "env" in k][0]
    params[key] = 2.5
    params.update()
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    try:
        dr.kernel_history()
        second = np.array(mi.render(scene, seed=1))
        compiled = [k for k in dr.kernel_history() if k["type"] == dr.KernelType.JIT and not k.get("cache_hit")]
    finally:
        dr.set_flag(dr.JitFlag.KernelHistory, False)
    assert np.allclose(second, 2.5 * first, rtol=1e-4)
    assert not compiled


def test_9e_a_source_is_baked_once_per_file_state(tmp_path, monkeypatch):
    """A scene loaded again (compare loads every configuration's and every capture's) bakes
    its ``source`` once: the second emitter reads the first's texels; a source file written
    anew between the loads is baked anew (control: its new texels reach the emitter)."""
    from mi_envmap.mitsuba import toolkit
    import mi_envmap.maps.envmap as envmap_module

    baked = []
    monkeypatch.setattr(envmap_module, "bake", lambda *a, **kw: baked.append(a) or bake(*a, **kw))
    monkeypatch.setattr(toolkit, "_BAKES", type(toolkit._BAKES)())
    first, second = (radiance(emitter("cube", source="builtin:test", resolution=8), mi.Vector3f(0.0, 0.0, 1.0))
                     for _ in range(2))
    assert len(baked) == 1 and np.array_equal(first, second)
    path = tmp_path / "source.exr"
    for value, count in ((1.0, 2), (3.0, 3)):
        io.write_map(path, "latlong", np.full((1, 16, 32, 3), value, np.float32))
        os.utime(path, ns=(int(value) * 10**9, int(value) * 10**9))  # a new time, however fast the writes
        looked_up = radiance(emitter("cube", source=str(path), resolution=8), mi.Vector3f(0.0, 0.0, 1.0))
        assert len(baked) == count and np.allclose(looked_up, value, rtol=1e-3)
    radiance(emitter("cube", source=str(path), resolution=8), mi.Vector3f(0.0, 0.0, 1.0))
    assert len(baked) == 3
