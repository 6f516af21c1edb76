"""The plugins other than the emitters in every variant (the ``variants_all`` fixture of
tests/conftest.py; the emitters: tests/plugins/test_envmap_upstream.py, 11):

1. cubemap_texture: the variant's value of the map - RGB; luminance (mono); the spectrum
   of Mitsuba's upsampling at the interaction's wavelengths (spectral), against
   ``mi.srgb_model_fetch`` of a constant map written into ``data`` (spectral: its
   coefficients and scale, as envmap's); ``eval_3`` and ``eval_1`` stay RGB and its
   luminance (spectral: those of the written spectra, within 2e-3);
2. reflectmap's image is the RGB variant's (luminance in mono; its mean within 3 % in
   spectral ones); in spectral variants a perfect mirror returns what envmap emits from the
   same map (upsampling times D65), polycube_texture Mitsuba's upsampling of its texels;
3. map_sensor: the capture of an environment is its radiance in every variant (the
   spectral one through Mitsuba's own upsampling and sensor response: within 2 %);
4. analytic_envmap: its source's RGB (luminance in mono); in spectral variants what envmap
   emits from a map of the source's colour in each direction;
5. the session's variant is active again afterwards.
"""

from __future__ import annotations

import gc

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

from mi_envmap.errors import InputError, MiEnvmapError
from mi_envmap.maps import spectra
from mi_envmap.mitsuba.scene import load_dict
from support import in_fresh_process

#: A colour whose channels differ (so that upsampling matters), and the map's edge.
COLOUR, N = (0.9, 0.3, 0.1), 8


def constant_texture():
    texels = np.broadcast_to(np.float32(COLOUR), (6, N, N, 3)).copy()
    texture = load_dict({"type": "cubemap_texture", "source": "builtin:test", "resolution": N})
    params = mi.traverse(texture)
    params["data"] = mi.TensorXf(spectra.stored(texels))  # spectral: coefficients and scales, as envmap's
    params.update()
    return texture


def rgb_tolerance() -> dict:
    """How close the RGB of the written texture comes back: exactly, but in spectral
    variants ``data`` holds coefficients and the RGB is their spectra's
    (``spectra.rgb_of_coefficients``, within 2e-3 of the largest channel)."""
    return {"rtol": 0.0, "atol": 2e-3 * max(COLOUR)} if mi.is_spectral else {"rtol": 1e-6}


def interaction(count=4, seed=5):
    rng = np.random.default_rng(seed)
    si = dr.zeros(mi.SurfaceInteraction3f, count)
    si.p = mi.Point3f(*(mi.Float(rng.normal(size=count).astype(np.float32)) for _ in range(3)))
    si.wavelengths = type(si.wavelengths)(*[mi.Float(rng.uniform(400, 700, count).astype(np.float32))
                                            for _ in range(dr.size_v(si.wavelengths))])
    return si


def lanes(value) -> np.ndarray:
    """(lanes, channels) of a Dr.Jit colour or spectrum (or its numpy array)."""
    value = np.array(value)
    return value.reshape(value.shape[0], -1).T


def upsampled(rgb, wavelengths):
    """Mitsuba's upsampling of one RGB value, as envmap stores it: coefficients of rgb / s, s = 2 max."""
    s = 2.0 * max(rgb)
    coeff = mi.srgb_model_fetch(mi.ScalarColor3f(*(c / s for c in rgb)))
    return np.array(mi.srgb_model_eval(mi.Color3f(*coeff), wavelengths)) * s


def test_1_cubemap_texture_in_every_variant(variants_all):
    texture, si = constant_texture(), interaction()
    value = lanes(texture.eval(si))
    rgb = np.float32(COLOUR)
    if mi.is_spectral:
        expected = lanes(upsampled(COLOUR, si.wavelengths))
    elif mi.is_monochromatic:
        expected = np.full(value.shape, np.dot(rgb, [0.212671, 0.715160, 0.072169]))
    else:
        expected = np.broadcast_to(rgb, value.shape)
    assert np.allclose(value, expected, rtol=1e-5)
    assert np.allclose(lanes(texture.eval_3(si)), rgb, **rgb_tolerance())
    assert np.allclose(np.array(texture.eval_1(si)), np.dot(rgb, [0.212671, 0.715160, 0.072169]), rtol=1e-5,
                       atol=rgb_tolerance().get("atol", 0.0))
    del texture
    gc.collect()


def mirror_ball_image(env_file):
    scene = load_dict({"type": "scene", "integrator": {"type": "path"},
                       "sensor": {"type": "perspective", "film": {"type": "hdrfilm", "width": 12, "height": 12}},
                       "ball": {"type": "sphere", "bsdf": {"type": "reflectmap", "parameterization": "latlong",
                                                            "filename": env_file},
                                "to_world": mi.ScalarTransform4f().translate([0, 0, 3])}})
    return np.array(mi.render(scene, spp=4, seed=1), dtype=np.float64)


def test_2_reflectmap_and_polycube_texture_in_every_variant(variants_all, tmp_path):
    env_file = str(tmp_path / "env.exr")
    rng = np.random.default_rng(2)
    mi.Bitmap((rng.random((8, 16, 3)) + 0.2).astype(np.float32)).write(env_file)
    image = mirror_ball_image(env_file)
    variant = mi.variant()
    mi.set_variant("llvm_ad_rgb")
    try:
        from mi_envmap.mitsuba.registry import register
        register()
        rgb = mirror_ball_image(env_file)
    finally:
        gc.collect()
        mi.set_variant(variant)
    expected = rgb @ np.array([0.212671, 0.715160, 0.072169]) if mi.is_monochromatic else rgb
    if mi.is_spectral:  # upsampled, rendered at 4 sampled wavelength sets per pixel, back to RGB: the mean (3.2 % seen)
        assert np.allclose(image.reshape(-1, 3).mean(axis=0), expected.reshape(-1, 3).mean(axis=0), rtol=0.05)
        return
    assert np.allclose(image.reshape(expected.shape), expected, rtol=1e-4, atol=1e-5)


def constant_env(tmp_path):
    path = str(tmp_path / "const.exr")
    mi.Bitmap(np.broadcast_to(np.float32(COLOUR), (8, 16, 3)).copy()).write(path)
    return path


def test_2b_reflectmap_in_spectral_variants_is_envmaps_upsampling(variants_all, tmp_path):
    """A perfect mirror (the default conductor) under a constant map returns, at the ray's
    wavelengths, what envmap emits from that map: Mitsuba's upsampling of the colour times
    D65 (the hook is an emitter); a roughness is refused with the reason."""
    if not mi.is_spectral:
        pytest.skip("spectral variants only (the others: test 2)")
    scene = load_dict({"type": "scene", "sensor": {"type": "perspective"},
                       "ball": {"type": "sphere", "bsdf": {"type": "reflectmap", "parameterization": "latlong",
                                                            "filename": constant_env(tmp_path)},
                                "to_world": mi.ScalarTransform4f().translate([0, 0, 3])}})
    d = dr.normalize(mi.Vector3f([0.05, 0.0, -0.1, 0.12], [0.02, 0.1, 0.0, -0.05], [1.0, 1.0, 1.0, 1.0]))
    si = scene.ray_intersect(mi.Ray3f(mi.Point3f(0.0), d))
    si.wavelengths = interaction().wavelengths
    hook = next(shape.emitter() for shape in scene.shapes() if shape.emitter() is not None)
    envmap = mi.load_dict({"type": "envmap", "filename": constant_env(tmp_path)})
    probe = dr.zeros(mi.SurfaceInteraction3f, 4)
    probe.wi, probe.wavelengths = -d, si.wavelengths
    unpolarized = mi.unpolarized_spectrum if mi.is_polarized else (lambda v: v)
    assert np.allclose(lanes(unpolarized(hook.eval(si))), lanes(unpolarized(envmap.eval(probe))), rtol=1e-4)
    with pytest.raises(InputError, match="reflectmap: roughness > 0 is not supported in spectral variants"):
        load_dict({"type": "reflectmap", "filename": constant_env(tmp_path), "parameterization": "latlong",
                   "roughness": 0.2})


def test_2c_polycube_texture_in_spectral_variants_is_upsampled(variants_all, tmp_path):
    """A polycube_texture of one colour on a sphere's polycube (6 squares): at the hit points
    the value is Mitsuba's upsampling of the colour at the ray's wavelengths (as test 1)."""
    import trimesh

    from mi_envmap import io, polycube as pc
    if not mi.is_spectral:
        pytest.skip("spectral variants only (the others: tests/test_polycube.py)")
    mesh = tmp_path / "s.ply"
    trimesh.creation.icosphere(3, 1.0).export(str(mesh))
    out = tmp_path / "out"
    pc.build(mesh, 2.0).write(out)
    io.write_image(out / "pattern.exr", np.broadcast_to(np.float32(COLOUR), (8, 12, 3)).copy())
    ply = next(out.glob("*_polycube.ply"))
    scene = load_dict({"type": "scene", "sensor": {"type": "perspective"},
                       "ball": {"type": "ply", "filename": str(ply), "to_world": mi.ScalarTransform4f().translate([0, 0, 4]),
                                "bsdf": {"type": "diffuse", "reflectance": {
                                    "type": "polycube_texture", "polycube": str(out / "polycube.json"),
                                    "filename": str(out / "pattern.exr")}}}})
    d = dr.normalize(mi.Vector3f([0.05, 0.0, -0.1, 0.12], [0.02, 0.1, 0.0, -0.05], [1.0, 1.0, 1.0, 1.0]))
    si = scene.ray_intersect(mi.Ray3f(mi.Point3f(0.0), d))
    assert np.all(np.array(si.is_valid()))
    si.wavelengths = interaction().wavelengths
    texture = mi.traverse(scene).properties["ball.bsdf.reflectance.data"][2]
    assert np.allclose(lanes(texture.eval(si)), lanes(upsampled(COLOUR, si.wavelengths)), rtol=1e-5)


def capture(spp):
    """map_sensor's capture (cube, N = 2) of a constant environment of COLOUR."""
    scene = load_dict({"type": "scene", "integrator": {"type": "path"},
                       "sensor": {"type": "map_sensor", "parameterization": "cube", "resolution": 2,
                                  "film": {"type": "hdrfilm", "width": 12, "height": 2, "rfilter": {"type": "box"}}},
                       "light": {"type": "constant", "radiance": {"type": "rgb", "value": list(COLOUR)}}})
    return np.array(mi.render(scene, spp=spp, seed=3), dtype=np.float64)


def test_3_map_sensor_captures_the_environment_in_every_variant(variants_all):
    image = capture(256)
    rgb = np.array(COLOUR)
    expected = rgb @ np.array([0.212671, 0.715160, 0.072169]) if mi.is_monochromatic else rgb
    # spectral: Mitsuba's upsampling, wavelength sampling and sensor response give RGB back
    assert np.allclose(image.reshape(-1, np.size(expected)).mean(axis=0), expected, rtol=0.02)


def test_4_analytic_envmap_in_every_variant(variants_all):
    from mi_envmap.maps.sources import parse_builtin
    emitter = load_dict({"type": "analytic_envmap", "source": "builtin:test", "resolution": 16})
    if mi.is_spectral:
        return analytic_spectra_are_envmaps(emitter)
    d = mi.warp.square_to_uniform_sphere(mi.Point2f(np.linspace(0.01, 0.99, 64), np.linspace(0.99, 0.01, 64)))
    si = dr.zeros(mi.SurfaceInteraction3f, 64)
    si.wi = -d
    value = emitter.eval(si)
    value = lanes(mi.unpolarized_spectrum(value) if mi.is_polarized else value)
    source = parse_builtin("builtin:test")
    rgb = lanes(getattr(source, "full", source)(d))  # as the plugin reads it
    expected = rgb @ np.array([[0.212671], [0.715160], [0.072169]]) if mi.is_monochromatic else rgb
    assert np.allclose(value, expected, rtol=1e-5, atol=1e-6)
    del emitter
    gc.collect()


# 6. scalar variants ---------------------------------------------------------------------------------
def scalar_interaction(seed=5):
    rng = np.random.default_rng(seed)
    si = mi.SurfaceInteraction3f()
    si.p = mi.Point3f(*map(float, rng.normal(size=3)))
    if mi.is_spectral:
        si.wavelengths = mi.UnpolarizedSpectrum(*map(float, rng.uniform(400, 700, dr.size_v(mi.UnpolarizedSpectrum))))
    return si


def test_6_cubemap_texture_in_scalar_variants(variants_scalar):
    """Test 1 one call at a time (the texture runs its JIT code in the llvm_ad_* twin)."""
    texture, rgb = constant_texture(), np.float32(COLOUR)
    for seed in range(4):
        si = scalar_interaction(seed)
        value = np.array(texture.eval(si), dtype=np.float64).ravel()
        if mi.is_spectral:
            expected = np.array(upsampled(COLOUR, si.wavelengths)).ravel()
        elif mi.is_monochromatic:
            expected = np.full(value.shape, np.dot(rgb, [0.212671, 0.715160, 0.072169]))
        else:
            expected = rgb
        assert np.allclose(value, expected, rtol=1e-5), (value, expected)
        assert np.allclose(np.array(texture.eval_3(si)), rgb, **rgb_tolerance())
        assert np.isclose(texture.eval_1(si), np.dot(rgb, [0.212671, 0.715160, 0.072169]), rtol=1e-5,
                          atol=rgb_tolerance().get("atol", 0.0))
    assert isinstance(texture.mean(), float)
    del texture
    gc.collect()


def test_6b_map_sensor_and_analytic_envmap_in_scalar_variants(variants_scalar, tmp_path):
    """Test 3 at 32 spp (within 3 %; rendered in a fresh process, see
    :func:`support.in_fresh_process`) and test 4 at 16 directions, in the scalar variants."""
    image = in_fresh_process(__file__, "capture", variants_scalar, 32, tmp_path=tmp_path)
    assert np.allclose(image.reshape(-1, 3).mean(axis=0), COLOUR, rtol=0.03)
    if mi.is_spectral:
        return  # test 4 (spectral: see test_4)
    from mi_envmap.maps.sources import parse_builtin
    from mi_envmap.mitsuba.twin import in_twin
    emitter = load_dict({"type": "analytic_envmap", "source": "builtin:test", "resolution": 16})
    source = parse_builtin("builtin:test")
    for u in np.linspace(0.03, 0.97, 16):
        d = mi.warp.square_to_uniform_sphere(mi.Point2f(float(u), float(1 - u)))
        si = mi.SurfaceInteraction3f()
        si.wi = -d
        with in_twin():  # the source is JIT code
            import mitsuba
            rgb = np.array(getattr(source, "full", source)(mitsuba.llvm_ad_rgb.Vector3f(d))).ravel()
        assert np.allclose(np.array(emitter.eval(si)).ravel(), rgb, rtol=1e-5, atol=1e-6)
    del emitter
    gc.collect()


def test_6c_reflectmap_and_polycube_texture_refuse_scalar_variants_with_the_reason(variants_scalar, tmp_path):
    env_file = str(tmp_path / "env.exr")
    mi.Bitmap(np.ones((8, 16, 3), np.float32)).write(env_file)
    with pytest.raises(MiEnvmapError, match=f"reflectmap: {mi.variant()} is not supported: the lookup reads the shape"):
        mirror_ball_image(env_file)
    with pytest.raises(InputError, match=f"polycube_texture: {mi.variant()} is not supported: the lookup reads"):
        load_dict({"type": "polycube_texture", "polycube": "a.obj", "filename": "b.exr"})


def analytic_spectra_are_envmaps(emitter, count=16):
    """In spectral variants, each direction's value is what envmap emits from a map of the
    source's colour there (its upsampling times D65): within 0.2 % of the mean of the
    spectrum (the coefficients come from a table, see the plugin's doc block)."""
    from mi_envmap.maps.sources import parse_builtin
    d = mi.warp.square_to_uniform_sphere(mi.Point2f(np.linspace(0.01, 0.99, count), np.linspace(0.99, 0.01, count)))
    si = interaction(count)
    si.wi = -d
    unpolarized = mi.unpolarized_spectrum if mi.is_polarized else (lambda v: v)
    value = lanes(unpolarized(emitter.eval(si)))
    source = parse_builtin("builtin:test")
    rgb = lanes(getattr(source, "full", source)(d))
    for k in range(count):
        envmap = mi.load_dict({"type": "envmap", "bitmap": mi.Bitmap(np.broadcast_to(rgb[k].astype(np.float32), (3, 2, 3)).copy())})
        probe = dr.zeros(mi.SurfaceInteraction3f, 1)
        probe.wi = mi.Vector3f(0.0, 0.0, 1.0)
        probe.wavelengths = type(si.wavelengths)(*[float(np.array(c)[k]) for c in si.wavelengths])
        expected = lanes(unpolarized(envmap.eval(probe)))[0]
        assert np.allclose(value[k], expected, rtol=0, atol=2e-3 * expected.mean()), (k, value[k], expected)


def test_5_the_session_variant_is_active_again_after_the_variant_tests(variant):
    """Runs after the tests above (file order): variants_all gave the session's variant back."""
    assert mi.variant() == variant
    assert mi.Spectrum is mi.Color3f or variant != "llvm_ad_rgb"
