"""Mitsuba's own emitter test suite for ``envmap`` (mitsuba3 v3.9.1,
src/emitters/tests/test_envmap.py), ported to our plugins: our own code, upstream's
images and bounds.

``latlong_envmap`` is Mitsuba's map: it takes upstream's very files (100 x 10, 8 x 16,
64 x 8, 3 x 2 ...: the grid follows the file) and must give envmap's numbers, sample for
sample. Every other plugin takes what applies to it, on upstream's maps baked into its
parameterization (N = 32) or on a map of the same idea in its own grid:

01. chi2 (sparse 100 x 10, constant 100 x 100 and 3 x 2): the stock harness accepts;
02. sampling weights (sparse map): weight == eval / pdf_direction == eval_direction /
    ds.pdf, within upstream's bounds (0.018, 0.02); sample_ray's weights ==
    eval / pdf * pi R^2 (R: the bounding sphere; ours 1e6 before set_scene, documented,
    envmap's after set_scene on the same scene);
03. (the ``bitmap`` parameter: tested with that parameter, not here);
04. parameters_changed on a 191 x 23 map: data set to ones reads back ones, renders 1;
05. an update with 4 channels is refused with envmap's sentence, the old map stays;
06. pixel shift: a ramp reads back its texel-centre coordinate, no shift;
07. seam continuity: across the phi seam (lat-long) and every seam of the others;
08. pole clamp: the poles read their own rows (no wrap to the other pole);
09. (data gradients: tests/maps/test_gradients.py, in RGB and spectral variants);
10. pad_to: envmap pads a 1 x 2 image to 2 x 3 with black; ours refuses it with one line
    that says so (padding with black would be another map than the file's).
11. every variant (the ``variants_all`` fixture: rgb, mono, spectral, polarized): lat-long is
    envmap sample for sample (directions, pdfs, weights, radiance at the sampled wavelengths,
    sample_ray's wavelengths); upstream's test04 and test05 (``data`` of envmap's channels,
    4 coefficients and scale in spectral variants; the other count refused with envmap's
    sentence); every other
    emitter agrees with envmap on the same panorama, point by point and in its integral.
12. the scalar variants (``variants_scalar``: scalar_rgb, scalar_spectral,
    scalar_spectral_polarized; the plugin runs its JIT code in the llvm_ad_* twin): 11 one
    call at a time on 48 samples, upstream 04 (05: Mitsuba's SceneParameters itself refuses a
    scalar tensor of another shape, for envmap too), 11d on 64 directions and 512 samples
    (cube only unless slow tests run), 11e at 8 x 8 pixels and 4 spp.
"""

from __future__ import annotations


import drjit as dr
import mitsuba as mi
import numpy as np
import pytest
from mitsuba.python.chi2 import ChiSquareTest, EmitterAdapter, SphericalDomain

from mi_envmap import io
from mi_envmap.maps.envmap import EnvMap, bake
from mi_envmap.errors import InputError
from mi_envmap.param import PARAMETERIZATIONS, get
from mi_envmap.plugins import envmap_emitter
from mi_envmap.measure.sample_weights import sparse_map
from mi_envmap.mitsuba.scene import load_dict
from mi_envmap.mitsuba.twin import in_twin
from support import in_fresh_process

NAMES = list(PARAMETERIZATIONS)
OTHERS = [n for n in NAMES if n != "latlong"]
#: Face edge of the bakes of upstream's maps.
BAKE_N = 32
#: Upstream's sample count (mi.PCG32(size=102400)).
COUNT = 102400
#: Upstream's tolerance of its weight checks: dr.allclose(rtol=1e-3), whose atol is 1e-5.
WEIGHT_TOL = {"rtol": 1e-3, "atol": 1e-5}


pytestmark = pytest.mark.usefixtures("registered")


def image_file(tmp_path, image, name="out.exr"):
    """``image`` (H, W, 3) written by mi.Bitmap, as upstream writes its maps."""
    path = str(tmp_path / name)
    mi.Bitmap(np.ascontiguousarray(image, dtype=np.float32)).write(path)
    return path


def envmap_of(image):
    return mi.load_dict({"type": "envmap", "bitmap": mi.Bitmap(np.ascontiguousarray(image, dtype=np.float32))})


def envmap_of_ones(h, w):
    """envmap whose ``data`` (h, 1 + w + 1, C) was written all ones, as upstream's test 04
    writes it: radiance 1 in RGB and mono variants, coefficients and scales of 1 in
    spectral ones (what the same write into our ``data`` must render)."""
    ref = envmap_of(np.zeros((h, w, 3), np.float32))
    params = mi.traverse(ref)
    params["data"] = mi.TensorXf(np.ones(tuple(params["data"].shape), np.float32))
    params.update()
    return ref


def plugin_on(name, tmp_path, image, **props):
    """Our ``<name>_envmap`` on upstream's lat-long ``image``: the file itself for
    lat-long, its bake at BAKE_N (area filter) for the others."""
    if name == "latlong":
        return load_dict({"type": "latlong_envmap", "filename": image_file(tmp_path, image), **props})
    with in_twin():  # the bake is JIT code: in a scalar variant, that of its twin
        texels = bake(EnvMap("latlong", image[None]), name, BAKE_N).texels
    path = str(tmp_path / f"{name}.exr")
    io.write_map(path, name, texels)
    return load_dict({"type": f"{name}_envmap", "filename": path, **props})


def upstream_samples():
    """Upstream's two sample sets: the first 2 x 102400 floats of mi.PCG32(size=102400)."""
    rng = mi.PCG32(size=COUNT)
    first = mi.Point2f(rng.next_float32(), rng.next_float32())
    return first, mi.Point2f(rng.next_float32(), rng.next_float32())


def latlong_directions(u, v):
    """Upstream's eval_radiance directions: (u, v) -> (sin phi sin theta, cos theta, -cos phi sin theta)."""
    phi, theta = np.asarray(u, np.float64) * 2 * np.pi, np.asarray(v, np.float64) * np.pi
    d = np.stack([np.sin(phi) * np.sin(theta), np.cos(theta), -np.cos(phi) * np.sin(theta)])
    return mi.Vector3f(*(mi.Float(c.astype(np.float32)) for c in d))


def red(emitter, d):
    return np.array(mi.Color3f(emitter.eval(_miss(d))).x)


def _miss(d):
    si = dr.zeros(mi.SurfaceInteraction3f, dr.width(d))
    si.wi = -d
    return si


# 01. chi2 ---------------------------------------------------------------------------------------
def constant_image(h, w):
    return np.ones((h, w, 3), np.float32)


CHI2_MAPS = {"sparse": sparse_map, "constant-100x100": lambda: constant_image(100, 100),
             "constant-3x2": lambda: constant_image(3, 2)}
CHI2_CASES = [("latlong", m) for m in CHI2_MAPS] + [(n, m) for n in OTHERS for m in ("sparse", "constant-100x100")]


@pytest.mark.parametrize("name,kind", CHI2_CASES, ids=[f"{n}-{m}" for n, m in CHI2_CASES])
def test_01_chi2(name, kind, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # a failing run writes chi2_data.py into the working folder
    emitter = plugin_on(name, tmp_path, CHI2_MAPS[kind](), mis_compensation=False)
    spec = {"type": f"{name}_envmap", "filename": str(tmp_path / ("out.exr" if name == "latlong" else f"{name}.exr")),
            "mis_compensation": False}
    del emitter
    sample_func, pdf_func = EmitterAdapter(f"{name}_envmap", spec)
    chi2 = ChiSquareTest(domain=SphericalDomain(), sample_func=sample_func, pdf_func=pdf_func, sample_dim=2, ires=32)
    assert chi2.run(significance_level=0.01, test_count=len(CHI2_CASES), quiet=True), chi2.messages


@pytest.mark.parametrize("shape", [(100, 10), (8, 16), (64, 8), (3, 2)])
def test_01b_latlong_with_mis_compensation_is_envmaps_sample_for_sample(shape, tmp_path):
    """Upstream's grids, a map far from constant: with compensation on, the same samples and
    pdfs as envmap's with it on; off, envmap's with it off (a control: the two differ)."""
    image = (np.random.default_rng(7).random((*shape, 3)) ** 4).astype(np.float32)
    first, _ = upstream_samples()
    it = dr.zeros(mi.Interaction3f)
    pdfs = {}
    for on in (False, True):
        ours = plugin_on("latlong", tmp_path, image, mis_compensation=on)
        theirs = mi.load_dict({"type": "envmap", "filename": str(tmp_path / "out.exr"), "mis_compensation": on})
        (ds, _), (ds_m, _) = ours.sample_direction(it, first), theirs.sample_direction(it, first)
        # compensated, a few lanes sit where the density has just been clamped to 0: there
        # float32 round-off (envmap's luminance, its halo lookup) moves them (measured: at
        # most 1e-5 of the lanes beyond 2e-4, the 99.9th percentile of the pdf 2.7e-4 apart)
        moved = np.abs(np.array(ds.d) - np.array(ds_m.d)).max(axis=0) > 2e-4
        assert moved.mean() < 1e-4
        apart = np.abs(np.array(ds.pdf) / np.array(ds_m.pdf) - 1.0)
        assert np.percentile(apart, 99.9) < 1e-3
        pdfs[on] = np.array(ds.pdf)
    assert not np.allclose(pdfs[False], pdfs[True], rtol=0.1)


def test_01c_bakes_into_latlong_keep_2n_x_n(tmp_path):
    emitter = load_dict({"type": "latlong_envmap", "source": "builtin:test", "resolution": 12})
    assert tuple(mi.traverse(emitter)["data"].shape) == (1, 12, 24, 3)
    # a file written with our header keeps its own grid, any aspect
    path = str(tmp_path / "wide.exr")
    io.write_map(path, "latlong", np.ones((1, 8, 64, 3), np.float32))
    assert io.read_map(path).texels.shape == (1, 8, 64, 3)


# 02. sampling weights ---------------------------------------------------------------------------
def weights_and_checks(emitter, sample):
    """Upstream's test02 on one emitter: (weights, eval / pdf_direction, eval_direction / ds.pdf)."""
    si = dr.zeros(mi.SurfaceInteraction3f)
    ds, w = emitter.sample_direction(si, sample)
    si.wi = -ds.d
    w2 = emitter.eval(si) / emitter.pdf_direction(si, ds)
    w3 = emitter.eval_direction(si, ds) / ds.pdf
    return (np.array(w), np.array(w2), np.array(w3)), ds


def test_02_latlong_sampling_weights_are_envmaps_sample_for_sample(tmp_path):
    first, _ = upstream_samples()
    (w, w2, w3), ds = weights_and_checks(plugin_on("latlong", tmp_path, sparse_map()), first)
    (wm, _, _), ds_m = weights_and_checks(envmap_of(sparse_map()), first)
    for other in (w2, w3):
        assert np.allclose(w, other, **WEIGHT_TOL)
    assert w[0].min() > 0.018 and w[0].max() < 0.02  # upstream's bounds
    assert np.allclose(np.array(ds.d), np.array(ds_m.d), atol=1e-4)
    # the same directions; radiance and pdf are ours at the direction, envmap's at the
    # sampled uv and from its halo storage: float32 round-off of the lookup position, up to
    # 3e-3 relative where the bilinear hat is ~1e-3 of the lit texel
    assert np.allclose(np.array(ds.pdf), np.array(ds_m.pdf), rtol=5e-3)
    assert np.allclose(w, wm, rtol=5e-3)


@pytest.mark.parametrize("name", OTHERS)
def test_02b_sampling_weights_on_the_sparse_bake(name, tmp_path):
    first, _ = upstream_samples()
    (w, w2, w3), _ = weights_and_checks(plugin_on(name, tmp_path, sparse_map()), first)
    for other in (w2, w3):
        assert np.allclose(w, other, **WEIGHT_TOL)
    # the bake keeps the sparse map's power (the weights' mean): upstream's bounds hold
    assert w[0].min() > 0.018 and w[0].max() < 0.02, (w[0].min(), w[0].max())


def sample_rays(emitter, first, second):
    ray, w = emitter.sample_ray(0.0, 0.0, first, second)
    return ray, np.array(w)


def upstream_ray_check(emitter, ray, w, radius):
    """Upstream's last check: sample_ray's weight == eval / pdf_direction * pi R^2 (in
    units of R^2, where upstream's tolerance applies: its R is 1)."""
    si = dr.zeros(mi.SurfaceInteraction3f)
    si.wi = ray.d
    ds = dr.zeros(mi.DirectionSample3f)
    ds.d = -ray.d
    w4 = np.array(emitter.eval(si) / emitter.pdf_direction(si, ds)) * np.pi
    return np.allclose(w4, w / radius ** 2, **WEIGHT_TOL)


def test_02c_sample_ray_before_set_scene_is_envmaps_on_a_sphere_of_radius_1e6(tmp_path):
    """Documented: before set_scene our bounding sphere has radius R = 1e6 (envmap's: 1),
    so rays go the same way from R times as far, with R^2 times the weight; ours warns."""
    first, second = upstream_samples()
    ours, theirs = plugin_on("latlong", tmp_path, sparse_map()), envmap_of(sparse_map())
    with pytest.warns(UserWarning, match="set_scene"):
        ray, w = sample_rays(ours, first, second)
    ray_m, w_m = sample_rays(theirs, first, second)
    radius = envmap_emitter.DEFAULT_BSPHERE_RADIUS
    assert upstream_ray_check(theirs, ray_m, w_m, 1.0)
    assert upstream_ray_check(ours, ray, w, radius)
    assert not upstream_ray_check(ours, ray, w, 1.0)  # upstream's own check sees the radius
    assert np.allclose(np.array(ray.d), np.array(ray_m.d), atol=1e-4)
    assert np.allclose(np.array(ray.o) / radius, np.array(ray_m.o), atol=1e-4)
    assert np.allclose(w / radius ** 2, w_m, **WEIGHT_TOL)


@pytest.mark.parametrize("name", NAMES)
def test_02d_after_set_scene_sample_ray_and_sample_direction_are_envmaps(name, tmp_path):
    """Given the same scene, both take its bounding sphere: the same rays and weights
    (lat-long sample for sample; every plugin: upstream's ray check at that radius)."""
    first, second = upstream_samples()
    scene = mi.load_dict({"type": "scene", "ball": {"type": "sphere", "center": [1, 2, 3], "radius": 2}})
    radius = float(scene.bbox().bounding_sphere().radius)
    ours, theirs = plugin_on(name, tmp_path, sparse_map()), envmap_of(sparse_map())
    ours.set_scene(scene)
    theirs.set_scene(scene)
    (ray, w), (ray_m, w_m) = sample_rays(ours, first, second), sample_rays(theirs, first, second)
    assert upstream_ray_check(ours, ray, w, radius * (1 + float(mi.math.RayEpsilon)))
    it = dr.zeros(mi.Interaction3f)
    it.p = mi.Point3f(0.5, 1.5, 2.0)
    ds, _ = ours.sample_direction(it, first)
    ds_m, _ = theirs.sample_direction(it, first)
    assert np.allclose(np.array(ds.dist), np.array(ds_m.dist), rtol=1e-5)
    if name == "latlong":
        assert np.allclose(np.array(ray.o), np.array(ray_m.o), atol=1e-3)
        assert np.allclose(np.array(ray.d), np.array(ray_m.d), atol=1e-4)
        assert np.allclose(w, w_m, **WEIGHT_TOL)


# 04. / 05. parameters_changed -------------------------------------------------------------------
def test_04_parameters_changed_on_a_191_x_23_map(tmp_path):
    emitter = plugin_on("latlong", tmp_path, np.zeros((191, 23, 3), np.float32))
    params = mi.traverse(emitter)
    shape = tuple(params["data"].shape)
    assert shape == (1, 191, 23, 3)  # the file's grid, not 2N x N
    params["data"] = mi.TensorXf(np.ones(shape, np.float32))
    params.update()
    assert np.all(np.array(mi.traverse(emitter)["data"]) == 1.0)
    d = mi.warp.square_to_uniform_sphere(upstream_samples()[0])
    assert np.allclose(red(emitter, d), 1.0, atol=1e-6)


@pytest.mark.parametrize("name", OTHERS)
def test_04b_parameters_changed_on_every_plugin(name):
    p = get(name)
    emitter = load_dict({"type": f"{name}_envmap", "source": "builtin:test", "resolution": 8})
    params = mi.traverse(emitter)
    shape = tuple(params["data"].shape)
    params["data"] = mi.TensorXf(np.ones(shape, np.float32))
    params.update()
    assert np.all(np.array(mi.traverse(emitter)["data"]) == 1.0)
    d = mi.warp.square_to_uniform_sphere(upstream_samples()[0])
    assert np.allclose(red(emitter, d), 1.0, atol=1e-5), p.name


@pytest.mark.parametrize("name", NAMES)
def test_05_an_update_with_four_channels_is_refused(name):
    emitter = load_dict({"type": f"{name}_envmap", "source": "builtin:test", "resolution": 8})
    d = mi.warp.square_to_uniform_sphere(upstream_samples()[0])
    before = red(emitter, d)
    params = mi.traverse(emitter)
    shape = tuple(params["data"].shape)
    params["data"] = mi.TensorXf(np.ones((*shape[:3], 4), np.float32))
    with pytest.raises(InputError, match=rf"^{name}_envmap: parameter 'data': Environment map data has 4 "
                                         r"channels, expected 3 \(linear RGB, in RGB and mono variants\)$"):
        params.update()
    assert np.array_equal(red(emitter, d), before)  # the previous map stays


# 06. pixel shift ----------------------------------------------------------------------------------
@pytest.mark.parametrize("axis", ["u", "v"])
def test_06_pixel_shift(axis, tmp_path):
    if axis == "u":
        w, h = 16, 8
        image = np.broadcast_to(np.arange(w, dtype=np.float32)[None, :, None], (h, w, 3))
        t = np.linspace(1.0 / w, 1.0 - 1.0 / w, 50)
        u, v, expected = t, np.full_like(t, 0.5), t * w - 0.5
    else:
        w, h = 8, 16
        image = np.broadcast_to(np.arange(h, dtype=np.float32)[:, None, None], (h, w, 3))
        t = np.linspace(1.0 / h, 1.0 - 1.0 / h, 50)
        u, v, expected = np.zeros_like(t), t, t * (h - 1)
    d = latlong_directions(u, v)
    ours = red(plugin_on("latlong", tmp_path, image), d)
    assert np.max(np.abs(ours - expected)) < 1e-4
    assert np.allclose(ours, red(envmap_of(image), d), atol=1e-4)


@pytest.mark.parametrize("name", OTHERS)
@pytest.mark.parametrize("axis", ["u", "v"])
def test_06b_every_grid_reads_a_ramp_back_at_its_texel_centres(name, axis):
    """The index of a texel, stored in it, reads back at the direction of its centre."""
    p, n = get(name), 16
    faces, h, w = p.shape(n)
    cols, rows = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
    ramp = cols if axis == "u" else rows
    texels = np.repeat(np.broadcast_to(ramp, (faces, h, w))[..., None], 3, axis=-1)
    emitter = load_dict({"type": f"{name}_envmap", "source": "builtin:test", "resolution": n})
    params = mi.traverse(emitter)
    params["data"] = mi.TensorXf(np.ascontiguousarray(texels))
    params.update()
    u, v = p.texel_centers_uv((h, w))
    face = np.repeat(np.arange(faces), u.size)
    uv = mi.Point2f(np.tile(u.ravel(), faces), np.tile(v.ravel(), faces))
    inside = np.asarray(p.texel_wholly_valid(n)).ravel()
    d = p.map_to_direction(mi.UInt32(face.astype(np.uint32)), uv)
    got = red(emitter, d)[inside]
    assert np.max(np.abs(got - np.tile(ramp.ravel(), faces)[inside])) < 2e-3


# 07. seam continuity ------------------------------------------------------------------------------
def test_07_phi_seam_continuity(tmp_path):
    # upstream's cosine plus 1: radiance >= 0 (our files clamp negative texels), same seam
    w, h = 64, 8
    column = 1.0 + np.cos(2 * np.pi * np.arange(w) / w).astype(np.float32)
    image = np.broadcast_to(column[None, :, None], (h, w, 3))
    u = np.linspace(-0.1, 0.1, 201)
    wrapped = u - np.floor(u)
    got = red(plugin_on("latlong", tmp_path, image), latlong_directions(wrapped, np.full_like(u, 0.5)))
    assert np.max(np.abs(got - 1.0 - np.cos(2 * np.pi * (wrapped * w - 0.5) / w))) < 5e-3


def smooth(d):
    """A smooth radiance without symmetry along any seam: linear in x, y, z."""
    return 1.0 + 0.5 * d.x + 0.3 * d.y - 0.4 * d.z


def seam_error(name, n):
    """Max error of the bilinear lookup of a bake of :func:`smooth` (texel-centre values)
    within 1.5 texels of a seam or singular point (``param.seam_distance``)."""
    p = get(name)
    texels = bake(lambda d: mi.Color3f(smooth(d)), name, n, samples=1).texels
    emitter = load_dict({"type": f"{name}_envmap", "source": "builtin:test", "resolution": n})
    params = mi.traverse(emitter)
    params["data"] = mi.TensorXf(texels)
    params.update()
    d = mi.warp.square_to_uniform_sphere(upstream_samples()[0])
    near = np.array(p.seam_distance(d)) < 1.5 * np.pi / n
    return float(np.abs(red(emitter, d) - np.array(smooth(d)))[near].max())


def seam_error_decrease(name):
    """How much the error next to the seams falls from N = 16 to N = 128: a continuous
    reconstruction converges there; a seam that reads the wrong texels keeps an error of
    the function's size."""
    return seam_error(name, 16) / seam_error(name, 128)


@pytest.mark.parametrize("name", OTHERS)
def test_07b_every_seam_is_continuous(name):
    assert seam_error_decrease(name) > 2.5  # measured 3.05 (sphere) to 12.3 (angular)


def test_07c_a_broken_seam_is_seen(monkeypatch):
    """Negative control: the cube map with black padding (no neighbour face across the
    edges) fails the seam check."""
    cube = type(get("cube"))
    monkeypatch.setattr(cube, "pad", lambda self, texels: np.pad(texels, ((0, 0), (1, 1), (1, 1), (0, 0))))
    assert seam_error_decrease("cube") < 2.0  # measured 1.45


# 08. poles ----------------------------------------------------------------------------------------
def test_08_theta_pole_clamp(tmp_path):
    w, h, a, b = 8, 16, 10.0, 20.0
    image = np.zeros((h, w, 3), np.float32)
    image[0], image[h - 1] = a, b
    d = latlong_directions([0.0, 0.0], [0.0, 1.0])
    top, bottom = red(plugin_on("latlong", tmp_path, image), d)
    assert abs(top - a) < 1e-3 and abs(bottom - b) < 1e-3


@pytest.mark.parametrize("name", OTHERS)
def test_08b_the_poles_read_their_own_hemisphere(name):
    """A map of A over the upper hemisphere and B over the lower one reads A at +Y, B at -Y."""
    a, b, n = 10.0, 20.0, 16
    texels = bake(lambda d: mi.Color3f(dr.select(d.y > 0.0, a, b)), name, n, samples=1).texels
    emitter = load_dict({"type": f"{name}_envmap", "source": "builtin:test", "resolution": n})
    params = mi.traverse(emitter)
    params["data"] = mi.TensorXf(texels)
    params.update()
    top, bottom = red(emitter, mi.Vector3f([0.0, 0.0], [1.0, -1.0], [0.0, 0.0]))
    assert abs(top - a) < 1e-3 and abs(bottom - b) < 1e-3, (top, bottom)


# 10. smallest maps --------------------------------------------------------------------------------
def test_10_a_map_below_3_x_2_is_refused(tmp_path):
    """envmap pads a 1 x 2 (width x height) image to 2 x 3 with black; ours says it is too small."""
    with pytest.raises(InputError, match=r"a 1 x 2 image fits no layout of latlong \(latlong W x H, any from 2 x 3.*"
                                         r"Mitsuba's envmap pads a smaller image with black texels, which changes "
                                         r"the map: pad it yourself if that is what you mean\)$"):
        load_dict({"type": "latlong_envmap", "filename": image_file(tmp_path, np.ones((2, 1, 3)))})
    smallest = load_dict({"type": "latlong_envmap", "filename": image_file(tmp_path, np.ones((3, 2, 3)), "s.exr")})
    assert tuple(mi.traverse(smallest)["data"].shape) == (1, 3, 2, 3)


# 11. every variant --------------------------------------------------------------------------------
#: Lanes of the per-variant checks (upstream's first samples).
VARIANT_COUNT = 4096


def variant_interaction(count, seed=3):
    """Interactions of ``count`` lanes at the origin, with wavelengths (nm) in 360 .. 830
    drawn per lane in spectral variants (fixed by ``seed``)."""
    it = dr.zeros(mi.SurfaceInteraction3f, count)
    if mi.is_spectral:
        rng = np.random.default_rng(seed)
        it.wavelengths = mi.UnpolarizedSpectrum(*[mi.Float(rng.uniform(360.0, 830.0, count).astype(np.float32))
                                                  for _ in range(dr.size_v(mi.UnpolarizedSpectrum))])
    return it


def spectrum_values(value) -> np.ndarray:
    """(lanes, channels) of a variant's Spectrum: its unpolarized part in polarized variants."""
    if mi.is_polarized:
        value = mi.unpolarized_spectrum(value)
    return np.array(value, dtype=np.float64).reshape(dr.size_v(mi.UnpolarizedSpectrum), -1).T


def variant_samples(count=VARIANT_COUNT):
    first, second = upstream_samples()
    return tuple(mi.Point2f(dr.gather(mi.Float, s.x, dr.arange(mi.UInt32, count)),
                            dr.gather(mi.Float, s.y, dr.arange(mi.UInt32, count))) for s in (first, second))


def smooth_panorama(h=16, w=32):
    """A smooth coloured lat-long image, > 0, whose channels differ (so that the spectral
    upsampling matters)."""
    v, u = np.meshgrid((np.arange(h) + 0.5) / h, (np.arange(w) + 0.5) / w, indexing="ij")
    return np.stack([1.5 + np.cos(2 * np.pi * u) * np.sin(np.pi * v), 0.5 + v,
                     0.2 + 0.8 * np.sin(2 * np.pi * u) ** 2 * np.sin(np.pi * v)], axis=-1).astype(np.float32)


@pytest.mark.parametrize("image", ["sparse", "smooth"])
def test_11_latlong_is_envmap_sample_for_sample_in_every_variant(variants_all, image, tmp_path):
    picture = sparse_map() if image == "sparse" else smooth_panorama()
    ours, ref = plugin_on("latlong", tmp_path, picture), envmap_of(picture)
    sample, sample2 = variant_samples()
    it = variant_interaction(VARIANT_COUNT)
    ds, w = ours.sample_direction(it, sample)
    ds_m, w_m = ref.sample_direction(it, sample)
    assert np.allclose(np.array(ds.d), np.array(ds_m.d), atol=1e-4)
    assert np.allclose(np.array(ds.pdf), np.array(ds_m.pdf), rtol=5e-3)  # see test_02
    assert np.allclose(spectrum_values(w), spectrum_values(w_m), rtol=5e-3, atol=1e-6)
    si = variant_interaction(VARIANT_COUNT)
    si.wi = -ds_m.d
    # at the same directions: float32 round-off of the lookup position only (2e-5 seen)
    assert np.allclose(spectrum_values(ours.eval(si)), spectrum_values(ref.eval(si)), rtol=1e-3, atol=1e-6)
    assert np.allclose(np.array(ours.pdf_direction(it, ds_m)), np.array(ref.pdf_direction(it, ds_m)),
                       rtol=1e-3, atol=1e-6)
    rays_match(ours, ref, sample, sample2, spectrum_values)


def rays_match(ours, ref, sample, sample2, values):
    """Light tracing: the same wavelengths from the same sample; weights R^2 times envmap's
    (ours assumes R = 1e6 until set_scene, envmap the unit sphere: see test_02c)."""
    (ray, w_ray), (ray_m, w_ray_m) = (e.sample_ray(0.0, sample2.x, sample2, sample) for e in (ours, ref))
    assert np.allclose(np.array(ray.d), np.array(ray_m.d), atol=1e-4)
    assert np.array_equal(np.array(ray.wavelengths), np.array(ray_m.wavelengths))
    radius = envmap_emitter.DEFAULT_BSPHERE_RADIUS
    assert np.allclose(values(w_ray) / radius ** 2, values(w_ray_m), rtol=5e-3, atol=1e-6)


def test_11b_upstream_04_parameters_changed_in_every_variant(variants_all, tmp_path):
    emitter = plugin_on("latlong", tmp_path, np.zeros((191, 23, 3), np.float32))
    params = mi.traverse(emitter)
    params["data"] = mi.TensorXf(np.ones(tuple(params["data"].shape), np.float32))
    params.update()
    assert np.all(np.array(mi.traverse(emitter)["data"]) == 1.0)
    si = variant_interaction(256)
    si.wi = -mi.warp.square_to_uniform_sphere(variant_samples(256)[0])
    ones = envmap_of_ones(191, 23)
    assert np.allclose(spectrum_values(emitter.eval(si)), spectrum_values(ones.eval(si)), rtol=1e-5)


def test_11c_upstream_05_other_channel_counts_refused_with_envmaps_sentence(variants_all):
    """envmap's data holds 3 channels (RGB, mono) or 4 (spectral: coefficients and scale):
    ours too, and the other count is refused with envmap's sentence; a wrong shape is
    refused with the shape of the variant's channels."""
    expected, wrong = (4, 3) if mi.is_spectral else (3, 4)
    emitter = load_dict({"type": "latlong_envmap", "source": "builtin:test", "resolution": 8})
    params = mi.traverse(emitter)
    assert tuple(params["data"].shape) == (1, 8, 16, expected)
    params["data"] = mi.TensorXf(np.ones((*tuple(params["data"].shape)[:3], wrong), np.float32))
    with pytest.raises(InputError, match=rf"^latlong_envmap: parameter 'data': Environment map data has {wrong} "
                                         rf"channels, expected {expected} \("):
        params.update()
    ref = envmap_of(np.zeros((8, 16, 3), np.float32))
    ref_params = mi.traverse(ref)
    ref_params["data"] = mi.TensorXf(np.ones((8, 18, wrong), np.float32))
    with pytest.raises(RuntimeError, match=f"Environment map data has {wrong} channels, expected {expected}"):
        ref_params.update()
    cube = mi.traverse(load_dict({"type": "cube_envmap", "source": "builtin:test", "resolution": 8}))
    cube["data"] = mi.TensorXf(np.ones((5, 8, 8, expected), np.float32))
    with pytest.raises(InputError, match=rf"^cube_envmap: parameter 'data' must have shape \(6, N, N, {expected}\) "
                                         r"for cube, got \(5, 8, 8, " + str(expected) + r"\)$"):
        cube.update()


@pytest.mark.parametrize("name", OTHERS)
def test_11d_every_emitter_agrees_with_envmap_in_every_variant(variants_all, name, tmp_path):
    """The panorama baked at N = 32 against envmap on the panorama itself: radiance at the
    same directions within 1 % of the mean radiance at the median and 5 % at the 98th
    percentile (10 % for the sphere map, whose back direction spreads over its rim: the bake's
    own error, largest there and next to the poles, where envmap clamps its rows), and the
    sampled estimates of the radiance integral (mean weight of upstream's 102400 samples)
    within 4 combined standard errors plus 0.2 % (the bake keeps power)."""
    picture = smooth_panorama(32, 64)
    ours, ref = plugin_on(name, tmp_path, picture), envmap_of(picture)
    sample, _ = variant_samples()
    si = variant_interaction(VARIANT_COUNT)
    si.wi = -mi.warp.square_to_uniform_sphere(sample)
    value, expected = spectrum_values(ours.eval(si)), spectrum_values(ref.eval(si))
    # relative to the mean radiance: a spectrum's dim wavelengths would inflate a plain ratio
    error = np.abs(value - expected) / expected.mean()
    tail = 0.10 if name == "sphere" else 0.05  # behind the ball one texel spans a ring: 6-8 % seen
    assert np.median(error) < 0.01 and np.percentile(error, 98) < tail, (np.median(error), np.percentile(error, 98))
    sample = upstream_samples()[0]
    it = variant_interaction(COUNT)
    ours_w, ref_w = (spectrum_values(e.sample_direction(it, sample)[1]) for e in (ours, ref))
    error = np.sqrt((ours_w.var(axis=0) + ref_w.var(axis=0)) / COUNT)
    assert np.all(np.abs(ours_w.mean(axis=0) - ref_w.mean(axis=0)) <= 4 * error + 2e-3 * ref_w.mean(axis=0))


def ball_renders(integrator, path):
    """Test 12d's two renders (8 x 8 pixels, 4 spp): under latlong_envmap, under envmap."""
    return tuple(ball_render(integrator, emitter, path, 8, 4) for emitter in ("latlong_envmap", "envmap"))


def ball_render(integrator, emitter, path, size, spp):
    """A diffuse ball under ``emitter`` on the map file ``path``: size x size pixels, seed 2."""
    scene = load_dict({"type": "scene", "integrator": {"type": integrator},
                       "sensor": {"type": "perspective", "film": {"type": "hdrfilm", "width": size, "height": size}},
                       "light": {"type": emitter, "filename": path},
                       "ball": {"type": "sphere", "bsdf": {"type": "diffuse"},
                                "to_world": mi.ScalarTransform4f().translate([0, 0, 4])}})
    return np.array(mi.render(scene, spp=spp, seed=2), dtype=np.float64)


@pytest.mark.parametrize("integrator", ["path", "ptracer"])
def test_11e_a_tiny_render_is_envmaps_in_every_variant(variants_all, integrator, tmp_path):
    """latlong_envmap and envmap on one file, a diffuse ball, the same seed: the same image
    to float round-off (path), within the noise of 16 x 16 pixels at 16 spp (ptracer, whose
    paths start on the bounding sphere: ours after set_scene, which the package's loader calls)."""
    path = image_file(tmp_path, smooth_panorama())
    ours, ref = (ball_render(integrator, emitter, path, 16, 16) for emitter in ("latlong_envmap", "envmap"))
    if integrator == "path":
        assert np.allclose(ours, ref, rtol=1e-3, atol=1e-4)
    else:
        assert abs(ours.mean() / ref.mean() - 1.0) < 0.03


# 12. scalar variants -------------------------------------------------------------------------------
#: Lanes of the scalar checks (one Python call each).
SCALAR_COUNT = 48


def scalar_points(count=SCALAR_COUNT, seed=7):
    """``count`` sample points in [0, 1)² as scalar mi.Point2f (fixed by ``seed``)."""
    rng = np.random.default_rng(seed)
    return [mi.Point2f(*map(float, rng.random(2, dtype=np.float32))) for _ in range(count)]


def scalar_interaction(seed=3):
    """A scalar interaction at the origin; wavelengths in 360 .. 830 nm in spectral variants."""
    it = mi.SurfaceInteraction3f()
    if mi.is_spectral:
        rng = np.random.default_rng(seed)
        it.wavelengths = mi.UnpolarizedSpectrum(*map(float, rng.uniform(360.0, 830.0, dr.size_v(mi.UnpolarizedSpectrum))))
    return it


def scalar_values(value) -> np.ndarray:
    """The channels of a scalar variant's Spectrum (its unpolarized part when polarized)."""
    return np.array(mi.unpolarized_spectrum(value) if mi.is_polarized else value, dtype=np.float64).ravel()


def scalar_eval(emitter, d, it):
    si = mi.SurfaceInteraction3f(it)
    si.wi = -d
    return scalar_values(emitter.eval(si))


@pytest.mark.parametrize("image", ["sparse", "smooth"])
def test_12_latlong_is_envmap_sample_for_sample_in_scalar_variants(variants_scalar, image, tmp_path):
    """Test 11 one call at a time, in the scalar variants (the plugin runs its JIT code in
    the llvm_ad_* twin of the same colour model)."""
    picture = sparse_map() if image == "sparse" else smooth_panorama()
    ours, ref = plugin_on("latlong", tmp_path, picture), envmap_of(picture)
    assert type(ours.sample_direction(scalar_interaction(), mi.Point2f(0.5, 0.5))[0]) is mi.DirectionSample3f
    points = scalar_points()
    for sample, sample2 in zip(points, points[::-1]):
        it = scalar_interaction()
        (ds, w), (ds_m, w_m) = ours.sample_direction(it, sample), ref.sample_direction(it, sample)
        assert np.allclose(np.array(ds.d), np.array(ds_m.d), atol=1e-4)
        assert np.isclose(ds.pdf, ds_m.pdf, rtol=5e-3) and ds.emitter is ours
        assert np.allclose(scalar_values(w), scalar_values(w_m), rtol=5e-3, atol=1e-6)
        assert np.allclose(scalar_eval(ours, ds_m.d, it), scalar_eval(ref, ds_m.d, it), rtol=1e-3, atol=1e-6)
        assert np.isclose(ours.pdf_direction(it, ds_m), ref.pdf_direction(it, ds_m), rtol=1e-3, atol=1e-6)
        rays_match(ours, ref, sample, sample2, scalar_values)


def test_12b_upstream_04_and_05_in_scalar_variants(variants_scalar, tmp_path):
    emitter = plugin_on("latlong", tmp_path, np.zeros((191, 23, 3), np.float32))
    params = mi.traverse(emitter)
    assert type(params["data"]) is mi.TensorXf  # the scalar variant's tensor
    params["data"] = mi.TensorXf(np.ones(tuple(params["data"].shape), np.float32))
    params["scale"] = 2.0
    params.update()
    assert np.all(np.array(mi.traverse(emitter)["data"]) == 1.0)
    ones, it = envmap_of_ones(191, 23), scalar_interaction()
    for point in scalar_points(8):
        d = mi.warp.square_to_uniform_sphere(point)
        assert np.allclose(scalar_eval(emitter, d, it), 2.0 * scalar_eval(ones, d, it), rtol=1e-5)
    # upstream 05: in scalar variants Mitsuba's SceneParameters itself refuses a tensor of
    # another shape (its no-op check compares the values), for envmap as for ours
    wrong = 3 if mi.is_spectral else 4  # the other channel count (spectral data: coefficients and scale)
    for node in (emitter, ones):
        with pytest.raises(RuntimeError, match="incompatible shapes"):
            mi.traverse(node)["data"] = mi.TensorXf(np.ones((1, 191, 23, wrong), np.float32))
    assert np.allclose(scalar_eval(emitter, mi.Vector3f(0, 1, 0), it), 2.0 * scalar_eval(ones, mi.Vector3f(0, 1, 0), it))


@pytest.mark.parametrize("name", [n if n == "cube" else pytest.param(n, marks=pytest.mark.slow) for n in OTHERS])
def test_12c_every_emitter_agrees_with_envmap_in_scalar_variants(variants_scalar, name, tmp_path):
    """Test 11d at 64 directions and 512 samples, one call each (the bounds of 11d; the
    integral within 4 combined standard errors plus 0.2 %)."""
    if mi.variant() != "scalar_rgb" and name not in ("cube", "octahedral"):
        pytest.skip("the other spectral checks are test 11d's (the same code, in the twin variant)")
    picture = smooth_panorama(32, 64)
    ours, ref = plugin_on(name, tmp_path, picture), envmap_of(picture)
    it = scalar_interaction()
    dirs = [mi.warp.square_to_uniform_sphere(p) for p in scalar_points(64)]
    value = np.array([scalar_eval(ours, d, it) for d in dirs])
    expected = np.array([scalar_eval(ref, d, it) for d in dirs])
    error = np.abs(value - expected) / expected.mean()
    tail = 0.10 if name == "sphere" else 0.05
    assert np.median(error) < 0.01 and np.percentile(error, 98) < tail, (np.median(error), np.percentile(error, 98))
    points = scalar_points(512, seed=11)
    ours_w, ref_w = (np.array([scalar_values(e.sample_direction(it, p)[1]) for p in points]) for e in (ours, ref))
    error = np.sqrt((ours_w.var(axis=0) + ref_w.var(axis=0)) / len(points))
    assert np.all(np.abs(ours_w.mean(axis=0) - ref_w.mean(axis=0)) <= 4 * error + 2e-3 * ref_w.mean(axis=0))


@pytest.mark.parametrize("integrator", ["path", "ptracer"])
def test_12d_a_tiny_render_is_envmaps_in_scalar_variants(variants_scalar, integrator, tmp_path):
    """Test 11e at 8 x 8 pixels and 4 spp: the same image to float round-off (path: the
    same samples in both renders), the same mean within 3 % (ptracer)."""
    path = image_file(tmp_path, smooth_panorama())
    # in a fresh process: a scalar render fails where Dr.Jit's kernel history was on before
    ours, ref = in_fresh_process(__file__, "ball_renders", variants_scalar, integrator, path, tmp_path=tmp_path)
    if integrator == "path":
        assert np.allclose(ours, ref, rtol=1e-3, atol=1e-4)
    else:
        assert abs(ours.mean() / ref.mean() - 1.0) < 0.03
