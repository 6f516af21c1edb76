"""Differentiable texels (issue 19 item 2) and light tracing with Mitsuba's own loaders (item 3).

1. Upstream's test09 ported to ``latlong_envmap``: AD against finite differences at an
   interior texel and both edge columns, and the gradient equal to ``envmap``'s.
2. Every emitter, the textures and ``reflectmap``: the texel gradient of a weighted sum of
   lookups agrees with finite differences at interior, edge (seam, padding, fold) and
   disc-rim texels, and mip levels; detached lookups or a storage derivative that ignores
   the padding fail the same check.
3. ``path``, ``prb``, ``prb_projective`` and ``direct_projective`` give a positive gradient
   of the image mean, equal to ``envmap``'s on the same map within noise.
4. A 25-step Adam fit of a 16 x 8 lat-long map: the loss falls as ``envmap``'s does.
5. ``to_world`` is exposed as ``envmap``'s and an update turns the map.
6. ``ptracer`` on a scene loaded by ``mi.load_dict`` or ``mi.load_string``: the mean equals
   ``envmap``'s within noise; without the scene's bounds it is black, and a warning says so once.
7. Spectral variants (``variants_spectral``): ``data`` is envmap's coefficients and scales,
   flagged as envmap's; latlong_envmap's data gradient equals envmap's (a probe of lookups,
   and ``prb``'s render); every emitter, ``cubemap_texture``, ``reflectmap`` and the polycube
   tiles agree with finite differences in a texel's scale and constant coefficient at
   interior, edge, rim texels and mip levels.

Each check's control makes it fail: the lookups detached (in spectral variants too), the
padding's derivative dropped, the scene's bounds not found.
"""

from __future__ import annotations

import warnings

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

from mi_envmap.maps import differentiable, spectra
from mi_envmap.maps.envmap import EnvMap
from mi_envmap.param import PARAMETERIZATIONS, get
from mi_envmap.polycube import Surface
from mi_envmap.polycube.tiles import PackedTexture
from mi_envmap.polycube.voxelize import Voxels

NAMES = list(PARAMETERIZATIONS)
#: Face edge of the small maps (the sphere map needs room for its disc rim).
SMALL_N = {"sphere": 8, "angular": 8}
#: Relative agreement of AD and finite differences (the lookups are linear in the texels:
#: only float32 round-off separates them).
FD_RTOL = 2e-3


pytestmark = pytest.mark.usefixtures("registered")


def unit_directions(count: int, seed: int = 0) -> mi.Vector3f:
    v = np.random.default_rng(seed).normal(size=(count, 3))
    return mi.Vector3f((v / np.linalg.norm(v, axis=1, keepdims=True)).T.astype(np.float32))


def probe_weights(count: int, seed: int = 1) -> mi.Color3f:
    return mi.Color3f(np.random.default_rng(seed).uniform(0.5, 1.5, (3, count)).astype(np.float32))


def emitter_probe(emitter, count: int = 512):
    """A weighted sum of the emitter's radiance over ``count`` fixed directions."""
    si = dr.zeros(mi.SurfaceInteraction3f, count)
    si.wi = -unit_directions(count)
    weights = probe_weights(count)
    return lambda: dr.sum(dr.sum(emitter.eval(si) * weights))


def ad_and_fd(obj, probe, texels_to_check, channel: int = 0, step: float = 0.25, central: bool = False):
    """(AD gradient, FD gradient) of ``probe()`` at the given texels (face, row, col) of
    ``obj``'s ``data``, channel ``channel``. FD is a forward difference where the probe is
    linear in that channel (RGB texels, a spectral texel's scale; a backward step could
    clamp a texel at 0), a central one (``central``) where it is not (a spectral texel's
    coefficients, which the sigmoid model bends)."""
    params = mi.traverse(obj)
    base = np.array(params["data"])
    leaf = mi.TensorXf(base)
    dr.enable_grad(leaf)
    params["data"] = leaf
    params.update()
    dr.backward(probe())
    grad = np.array(dr.grad(leaf))

    def value(texels):
        params["data"] = mi.TensorXf(texels)
        params.update()
        return float(dr.slice(probe()))

    def moved(index, by):
        texels = base.copy()
        texels[(*index, channel)] += by
        return value(texels)

    at_base = None if central else value(base)
    fd = [(moved(i, step) - (moved(i, -step) if central else at_base)) / (2 * step if central else step)
          for i in texels_to_check]
    return np.array([grad[(*i, channel)] for i in texels_to_check]), np.array(fd)


def categories(param, shape):
    """Texels of each kind a lookup can reach them through: ``interior`` (read directly),
    ``edge`` (the face's border ring: seams, padding copies, folds) and ``rim`` (disc
    layouts: valid texels next to the invalid corner region)."""
    faces, h, w = shape
    face, row, col = np.meshgrid(np.arange(faces), np.arange(h), np.arange(w), indexing="ij")
    edge = (row == 0) | (col == 0) | (row == h - 1) | (col == w - 1)
    kinds = {"interior": ~edge, "edge": edge}
    valid = param.texel_valid(param.resolution_of(shape))
    if not valid.all():
        near_invalid = np.zeros_like(valid)
        for dy in (-1, 0, 1):
            for dx in (-1, 0, 1):
                near_invalid |= ~np.roll(np.roll(valid, dy, axis=1), dx, axis=2)
        kinds = {"interior": valid & ~near_invalid, "edge": edge & valid, "rim": valid & near_invalid}
    return {k: np.argwhere(m) for k, m in kinds.items() if m.any()}


def pick(indices, count: int = 4):
    step = max(1, len(indices) // count)
    return [tuple(int(x) for x in i) for i in indices[::step][:count]]


def small_emitter(name):
    n = SMALL_N.get(name, 4)
    return mi.load_dict({"type": get(name).plugin_name, "source": "builtin:test", "resolution": n})


def check_fd(obj, probe, param, channel: int = 0, rtol: float = FD_RTOL, **fd):
    """:func:`ad_and_fd` at a few texels of every kind (:func:`categories`) of ``channel``:
    (AD, FD, agreement within ``rtol`` + 1e-4, the texels picked by kind)."""
    shape = tuple(np.array(mi.traverse(obj)["data"]).shape[:3])
    kinds = categories(param, shape)
    picked = {k: pick(v) for k, v in kinds.items()}
    ad, fd = ad_and_fd(obj, probe, [i for v in picked.values() for i in v], channel, **fd)
    ok = np.abs(ad - fd) <= rtol * np.abs(fd) + 1e-4
    return ad, fd, ok, picked


# ----------------------------------------------------------------------- 1 test09
def _latlong_eval(emitter, u, v):
    phi, theta = u * 2 * np.pi, v * np.pi
    d = np.stack([np.sin(phi) * np.sin(theta), np.cos(theta), -np.cos(phi) * np.sin(theta)], axis=1)
    si = dr.zeros(mi.SurfaceInteraction3f, len(u))
    si.wi = mi.Vector3f((-d).T.astype(np.float32))
    return emitter.eval(si)


def test_1_upstream_test09_data_gradient_matches_fd_and_envmap():
    w, h = 8, 6
    img = np.random.default_rng(0).uniform(0.1, 1.0, (h, w, 3)).astype(np.float32)
    ours = mi.load_dict({"type": "latlong_envmap", "bitmap": mi.Bitmap(img)})
    # near the seam (u ~ 1): the bilinear footprint reads the copy of column 0
    seam = lambda: dr.sum(_latlong_eval(ours, np.array([0.999]), np.array([0.5]))[0])
    ad, fd = ad_and_fd(ours, seam, [(0, 2, 3), (0, 3, 0), (0, 2, w - 1)])
    assert np.allclose(ad, fd, atol=1e-3) and np.all(ad[1:] > 0.0)
    # the same probes on envmap (W + 2 columns, one halo each side): equal gradients
    rng = np.random.default_rng(2)
    u, v = rng.uniform(size=256), rng.uniform(size=256)
    u[:2] = 0.999, 0.001
    weights = mi.Float(rng.uniform(size=256).astype(np.float32))
    grads = []
    for emitter in (ours, mi.load_dict({"type": "envmap", "bitmap": mi.Bitmap(img)})):
        params = mi.traverse(emitter)
        leaf = mi.TensorXf(params["data"])
        dr.enable_grad(leaf)
        params["data"] = leaf
        params.update()
        dr.backward(dr.sum(_latlong_eval(emitter, u, v)[0] * weights))
        grads.append(np.array(dr.grad(leaf)))
    assert grads[0].shape == (1, h, w, 3) and grads[1].shape == (h, w + 2, 3)
    assert np.allclose(grads[0][0], grads[1][:, 1:-1], rtol=1e-4, atol=1e-4)
    assert np.abs(grads[0][0, :, [0, w - 1], 0]).min() > 0.0


def test_1b_traverse_flags_data_as_envmaps():
    ours = mi.traverse(small_emitter("cube"))
    stock = mi.traverse(mi.load_dict({"type": "envmap", "bitmap": mi.Bitmap(np.ones((4, 8, 3), np.float32))}))
    for key in ("data", "scale", "to_world"):
        assert ours.flags(key) == stock.flags(key), key
    assert ours.flags("to_world") != stock.flags("data")  # the comparison can fail


# --------------------------------------------------------------- 2 every plugin
@pytest.mark.parametrize("name", NAMES)
def test_2_every_emitters_texel_gradient_is_the_finite_difference(name):
    emitter = small_emitter(name)
    ad, fd, ok, picked = check_fd(emitter, emitter_probe(emitter), get(name))
    assert ok.all(), (picked, ad, fd)
    assert np.abs(fd).min() > 0.0  # every picked texel is read by some probe


@pytest.mark.parametrize("name", ["cube", "paraboloid"])
def test_2b_detached_lookups_or_a_derivative_without_padding_fail(name, monkeypatch):
    # control 1: the storage's derivative ignores the padding (borders read as 0)
    def zero_border_pad(self):
        levels = [level.shape[:3] for level in self._levels]
        return differentiable.mip_storage_matrix(
            levels, lambda t: np.pad(t[:, 1:-1, 1:-1], ((0, 0), (2, 2), (2, 2), (0, 0))), self.param.downsample)

    monkeypatch.setattr(differentiable, "_entries", type(differentiable._entries)())
    monkeypatch.setattr(EnvMap, "_storage_matrix", zero_border_pad)
    emitter = small_emitter(name)
    ad, fd, ok, picked = check_fd(emitter, emitter_probe(emitter), get(name))
    assert not ok.all()
    # control 2: no derivative at all
    monkeypatch.undo()
    monkeypatch.setattr(EnvMap, "attach", lambda self, tensor: None)
    emitter = small_emitter(name)
    with pytest.raises(RuntimeError):
        check_fd(emitter, emitter_probe(emitter), get(name))


def _surface_interaction(directions: mi.Vector3f, t: float = 0.0):
    count = dr.width(directions)
    si = dr.zeros(mi.SurfaceInteraction3f, count)
    si.p = mi.Point3f(directions)
    si.n = mi.Normal3f(directions)
    si.sh_frame = mi.Frame3f(si.n)
    si.wi = mi.Vector3f(0.0, 0.0, 1.0)
    si.t = mi.Float(t)
    return si


@pytest.mark.parametrize("name, flt, t", [("cube", "bilinear", 0.0), ("octahedral", "nearest", 0.0),
                                          ("cube", "mipmap", 2.0), ("sphere", "mipmap", 3.0)])
def test_2c_cubemap_textures_gradient_through_filters_folds_and_mip_levels(name, flt, t):
    n = 8 if name == "sphere" else 4
    tex = mi.load_dict({"type": "cubemap_texture", "parameterization": name, "source": "builtin:test",
                        "resolution": n, "filter": flt, "pixel_angle": 0.3, "coordinate": "normal"})
    si = _surface_interaction(unit_directions(512), t)
    weights = probe_weights(512)
    probe = lambda: dr.sum(dr.sum(tex.eval(si) * weights))
    ad, fd, ok, picked = check_fd(tex, probe, get(name))
    assert ok.all(), (picked, ad, fd)
    assert np.abs(fd).min() > 0.0
    if flt == "mipmap":  # the footprints reach past level 0
        env = tex.env
        h0, w0 = env.shape[1:]
        texel_omega = 4.0 * np.pi / (env.shape[0] * h0 * w0)
        assert (0.3 * t) ** 2 > 2.0 * texel_omega and len(env.mip_chain()) > 1


@pytest.mark.parametrize("flt", ["bilinear", "mipmap"])
def test_2d_reflectmaps_own_map_is_differentiable(flt):
    bsdf = mi.load_dict({"type": "reflectmap", "parameterization": "cube", "source": "builtin:test",
                         "resolution": 4, "filter": flt})
    assert set(mi.traverse(bsdf).keys()) == {"roughness", "data"}
    directions = unit_directions(512)
    si = _surface_interaction(directions, 1.0)
    si.wi = mi.Vector3f(0.3, 0.2, 0.93)
    active = mi.Bool(True)
    weights = probe_weights(512)
    probe = lambda: dr.sum(dr.sum(bsdf.radiance(si, active) * weights))
    ad, fd, ok, picked = check_fd(bsdf, probe, get("cube"))
    assert ok.all(), (picked, ad, fd)


def _two_cubes() -> Surface:
    """The polycube of two cubes side by side: 10 squares, corners of 3 and 4 squares."""
    solid = np.zeros((4, 3, 3), dtype=bool)
    solid[1:3, 1, 1] = True
    return Surface.from_voxels(Voxels(solid, solid.astype(float), np.zeros(3), 1.0, {}))


def test_2e_polycube_tiles_gradient_through_borders_corners_and_levels():
    surface = _two_cubes()
    tiles = np.random.default_rng(3).uniform(0.2, 1.0, (surface.count, 4, 4, 3)).astype(np.float32)
    rng = np.random.default_rng(4)
    square = mi.UInt32(rng.integers(0, surface.count, 2048).astype(np.uint32))
    st = mi.Point2f(rng.uniform(size=(2, 2048)).astype(np.float32))
    footprint = mi.Float(rng.uniform(0.5, 16.0, 2048).astype(np.float32))
    weights = probe_weights(2048)

    def probe_of(texels, attach=True):
        texture = PackedTexture(surface, np.array(texels))
        if attach:
            texture.attach(texels)
        return dr.sum(dr.sum(texture.lookup(square, st, "mipmap", footprint) * weights))

    leaf = mi.TensorXf(tiles)
    dr.enable_grad(leaf)
    dr.backward(probe_of(leaf))
    grad = np.array(dr.grad(leaf))
    checked = [(0, 0, 0), (0, 3, 3), (1, 1, 2), (surface.count - 1, 0, 3), (2, 3, 0)]
    base = float(dr.slice(probe_of(mi.TensorXf(tiles))))
    for index in checked:
        moved = tiles.copy()
        moved[(*index, 0)] += 0.25
        fd = (float(dr.slice(probe_of(mi.TensorXf(moved)))) - base) / 0.25
        assert abs(grad[(*index, 0)] - fd) <= FD_RTOL * abs(fd) + 1e-4, (index, grad[(*index, 0)], fd)
    # control: without attach the lookups do not depend on the tiles
    leaf = mi.TensorXf(tiles)
    dr.enable_grad(leaf)
    with pytest.raises(RuntimeError):
        dr.backward(probe_of(leaf, attach=False))


def test_2g_a_derivative_that_skips_the_mip_levels_fails(monkeypatch):
    def no_mip_levels(self):
        levels = [level.shape[:3] for level in self._levels]
        return differentiable.mip_storage_matrix(levels, self.param.pad, lambda t: 0.0 * self.param.downsample(t))

    monkeypatch.setattr(differentiable, "_entries", type(differentiable._entries)())
    monkeypatch.setattr(EnvMap, "_storage_matrix", no_mip_levels)
    tex = mi.load_dict({"type": "cubemap_texture", "source": "builtin:test", "resolution": 4, "filter": "mipmap",
                        "pixel_angle": 0.3, "coordinate": "normal"})
    si = _surface_interaction(unit_directions(512), 2.0)
    probe = lambda: dr.sum(dr.sum(tex.eval(si) * probe_weights(512)))
    assert not check_fd(tex, probe, get("cube"))[2].all()


def test_2f_detached_texture_and_reflectmap_lookups_give_no_gradient(monkeypatch):
    monkeypatch.setattr(EnvMap, "attach", lambda self, tensor: None)
    tex = mi.load_dict({"type": "cubemap_texture", "source": "builtin:test", "resolution": 4,
                        "coordinate": "normal"})
    bsdf = mi.load_dict({"type": "reflectmap", "parameterization": "cube", "source": "builtin:test",
                         "resolution": 4})
    si = _surface_interaction(unit_directions(64))
    for obj, probe in ((tex, lambda: dr.sum(dr.sum(tex.eval(si)))),
                       (bsdf, lambda: dr.sum(dr.sum(bsdf.radiance(si, mi.Bool(True)))))):
        with pytest.raises(RuntimeError):
            ad_and_fd(obj, probe, [(0, 0, 0)])


# ------------------------------------------------------------------ 3 integrators
def _scene(emitter: dict, integrator: str, size: int = 16):
    T = mi.ScalarTransform4f
    return mi.load_dict({
        "type": "scene", "integrator": {"type": integrator, "max_depth": 3},
        "sensor": {"type": "perspective", "fov": 60, "to_world": T().look_at([0, 0, 3.5], [0, 0, 0], [0, 1, 0]),
                   "film": {"type": "hdrfilm", "width": size, "height": size, "rfilter": {"type": "box"}}},
        "sphere": {"type": "sphere", "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": 0.6}}},
        "environment": emitter})


def _map_image():
    return np.random.default_rng(5).uniform(0.2, 1.0, (8, 16, 3)).astype(np.float32)


def _mean_gradient(scene, spp: int = 16):
    params = mi.traverse(scene)
    leaf = mi.TensorXf(params["environment.data"])
    dr.enable_grad(leaf)
    params["environment.data"] = leaf
    params.update()
    image = mi.render(scene, params, spp=spp, seed=3)
    dr.backward(dr.mean(image, axis=None))
    return np.array(dr.grad(leaf))


@pytest.mark.parametrize("integrator", ["path", "prb", "prb_projective", "direct_projective"])
def test_3_integrators_give_envmaps_gradient(integrator):
    bitmap = mi.Bitmap(_map_image())
    ours = _mean_gradient(_scene({"type": "latlong_envmap", "bitmap": bitmap}, integrator))[0]
    stock = _mean_gradient(_scene({"type": "envmap", "bitmap": bitmap}, integrator))[:, 1:-1]
    assert ours.sum() > 0.0 and ours.min() >= -1e-6 * ours.max()
    assert abs(ours.sum() / stock.sum() - 1.0) < 0.05
    assert np.corrcoef(ours.ravel(), stock.ravel())[0, 1] > 0.9


def test_3b_detached_lookups_give_integrators_nothing(monkeypatch):
    monkeypatch.setattr(EnvMap, "attach", lambda self, tensor: None)
    scene = _scene({"type": "latlong_envmap", "bitmap": mi.Bitmap(_map_image())}, "prb")
    with pytest.raises(RuntimeError):
        _mean_gradient(scene)


# ---------------------------------------------------------------------- 4 Adam
def _fit_losses(kind: str, steps: int = 25):
    T = mi.ScalarTransform4f
    target = _map_image()
    scene = mi.load_dict({
        "type": "scene", "integrator": {"type": "prb", "max_depth": 2},
        "sensor": {"type": "perspective", "fov": 120, "to_world": T().look_at([0, 0, 0], [0, 0, -1], [0, 1, 0]),
                   "film": {"type": "hdrfilm", "width": 32, "height": 24, "rfilter": {"type": "box"}}},
        "environment": {"type": kind, "bitmap": mi.Bitmap(target)}})
    reference = mi.render(scene, spp=8, seed=0)
    params = mi.traverse(scene)
    params["environment.data"] = dr.full(mi.TensorXf, 0.5, params["environment.data"].shape)
    params.update()
    opt = mi.ad.Adam(lr=0.05)
    opt["environment.data"] = params["environment.data"]
    params.update(opt)
    losses = []
    for step in range(steps):
        image = mi.render(scene, params, spp=4, seed=step + 1)
        loss = dr.mean(dr.square(image - reference), axis=None)
        dr.backward(loss)
        opt.step()
        opt["environment.data"] = dr.clip(opt["environment.data"], 0.0, 10.0)
        params.update(opt)
        losses.append(float(np.array(loss)))
    return np.array(losses)


def test_4_adam_recovers_a_16_x_8_map_as_envmap_does():
    ours, stock = _fit_losses("latlong_envmap"), _fit_losses("envmap")
    assert ours[-1] < 0.25 * ours[0] and stock[-1] < 0.25 * stock[0]
    assert 0.67 < ours[-1] / stock[-1] < 1.5


def test_4b_without_derivatives_the_fit_cannot_start(monkeypatch):
    monkeypatch.setattr(EnvMap, "attach", lambda self, tensor: None)
    with pytest.raises(RuntimeError):
        _fit_losses("latlong_envmap", steps=1)


# ------------------------------------------------------------------- 5 to_world
def test_5_to_world_is_exposed_and_turns_the_map():
    rotation = mi.ScalarTransform4f().rotate([0, 1, 0], 70)
    img = mi.Bitmap(_map_image())
    emitters = [mi.load_dict({"type": kind, "bitmap": img}) for kind in ("latlong_envmap", "envmap")]
    probes = [emitter_probe(e) for e in emitters]
    for emitter in emitters:
        params = mi.traverse(emitter)
        params["to_world"] = mi.Transform4f(rotation)
        params.update()
    a, b = (float(dr.slice(p())) for p in probes)
    assert abs(a / b - 1.0) < 1e-3
    unturned = float(dr.slice(emitter_probe(mi.load_dict({"type": "latlong_envmap", "bitmap": img}))()))
    assert abs(unturned / a - 1.0) > 1e-2  # control: the turn changes the probe
    turned = mi.load_dict({"type": "latlong_envmap", "bitmap": img, "to_world": rotation})
    assert abs(float(dr.slice(emitter_probe(turned)())) / a - 1.0) < 1e-5
    params = mi.traverse(emitters[0])
    params["to_world"] = mi.Transform4f(mi.ScalarTransform4f().scale(2.0))
    with pytest.raises(Exception, match="must be a rotation"):
        params.update()


# -------------------------------------------------------------------- 6 ptracer
def _ptracer_means(kind: str, seeds=(0, 1, 2, 3)):
    scene = _scene({"type": kind, "bitmap": mi.Bitmap(_map_image())}, "ptracer", size=24)
    return np.array([float(np.mean(mi.render(scene, spp=32, seed=s))) for s in seeds])


def _ptracer_means_from_xml(kind: str, path, seeds=(0, 1, 2, 3)):
    mi.Bitmap(_map_image()).write(str(path))
    scene = mi.load_string(f"""<scene version="3.0.0">
        <integrator type="ptracer"><integer name="max_depth" value="3"/></integrator>
        <sensor type="perspective"><float name="fov" value="60"/>
            <transform name="to_world"><lookat origin="0, 0, 3.5" target="0, 0, 0" up="0, 1, 0"/></transform>
            <film type="hdrfilm"><integer name="width" value="24"/><integer name="height" value="24"/>
                <rfilter type="box"/></film></sensor>
        <shape type="sphere"><bsdf type="diffuse"><rgb name="reflectance" value="0.6"/></bsdf></shape>
        <emitter type="{kind}"><string name="filename" value="{path}"/></emitter>
    </scene>""")
    return np.array([float(np.mean(mi.render(scene, spp=32, seed=s))) for s in seeds])


@pytest.mark.parametrize("loader", ["load_dict", "load_string"])
def test_6_ptracer_with_mitsubas_loader_renders_what_envmap_renders(loader, tmp_path):
    if loader == "load_dict":
        ours, stock = _ptracer_means("latlong_envmap"), _ptracer_means("envmap")
    else:
        ours = _ptracer_means_from_xml("latlong_envmap", tmp_path / "ours.exr")
        stock = _ptracer_means_from_xml("envmap", tmp_path / "stock.exr")
    spread = np.std(np.concatenate([ours, stock]))
    assert stock.mean() > 0.1
    assert abs(ours.mean() - stock.mean()) < 4.0 * spread / np.sqrt(len(ours)) + 1e-3 * stock.mean()


def test_6b_without_the_scenes_bounds_light_paths_miss_and_a_warning_says_so():
    emitter = mi.load_dict({"type": "latlong_envmap", "bitmap": mi.Bitmap(_map_image())})
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for _ in range(2):  # no scene holds it: warned once
            emitter.sample_ray(0.0, 0.5, mi.Point2f(0.3, 0.4), mi.Point2f(0.2, 0.7))
    assert len([w for w in caught if "set_scene" in str(w.message)]) == 1
    # control: bounds taken as known without the scene's: R = 1e6, every light path misses
    scene = _scene({"type": "latlong_envmap", "bitmap": mi.Bitmap(_map_image())}, "ptracer", size=24)
    scene.environment()._scene_set = True
    assert float(np.mean(mi.render(scene, spp=32, seed=0))) < 1e-3


# ---------------------------------------------------------------- 7 spectral variants
#: Central-difference step and agreement for a spectral texel's constant coefficient (the
#: sigmoid model bends the probe: the step's O(h²) error and float32 round-off, 1.3e-3 seen).
COEFF_STEP, COEFF_RTOL = 0.05, 1e-2
#: Channels of a spectral texel: the sRGB model's constant coefficient and the scale.
CONSTANT, SCALE = 2, 3


def spectral_interaction(count: int, seed: int = 6):
    """Interactions at ``count`` fixed directions (``-wi``, ``p`` and ``n`` along them), at
    random visible wavelengths."""
    si = _surface_interaction(unit_directions(count))
    si.wi = -unit_directions(count)
    rng = np.random.default_rng(seed)
    si.wavelengths = type(si.wavelengths)(*[mi.Float(rng.uniform(400, 700, count).astype(np.float32))
                                            for _ in range(dr.size_v(si.wavelengths))])
    return si


def spectral_probe(evaluate, count: int = 512):
    """A weighted sum over wavelengths and lanes of ``evaluate(si)`` at
    :func:`spectral_interaction` (unpolarized part in polarized variants)."""
    si = spectral_interaction(count)
    rng = np.random.default_rng(1)
    weights = mi.UnpolarizedSpectrum(*[mi.Float(rng.uniform(0.5, 1.5, count).astype(np.float32))
                                       for _ in range(dr.size_v(mi.UnpolarizedSpectrum))])
    return lambda: dr.sum(dr.sum(mi.unpolarized_spectrum(evaluate(si)) * weights))


def check_spectral_fd(obj, probe, param):
    """:func:`check_fd` on a spectral texel's scale (the lookup is linear in it) and its
    constant coefficient (central differences); the scale's and the coefficient's (AD, FD,
    ok, picked)."""
    return (check_fd(obj, probe, param, SCALE),
            check_fd(obj, probe, param, CONSTANT, COEFF_RTOL, step=COEFF_STEP, central=True))


def _data_gradient(emitter, probe):
    params = mi.traverse(emitter)
    leaf = mi.TensorXf(params["data"])
    dr.enable_grad(leaf)
    params["data"] = leaf
    params.update()
    dr.backward(probe())
    return np.array(dr.grad(leaf))


def test_7_spectral_latlong_data_is_envmaps_coefficients_and_its_gradient_envmaps(variants_spectral, monkeypatch):
    w, h = 8, 6
    img = np.random.default_rng(0).uniform(0.1, 1.0, (h, w, 3)).astype(np.float32)
    ours, stock = (mi.load_dict({"type": kind, "bitmap": mi.Bitmap(img)}) for kind in ("latlong_envmap", "envmap"))
    ours_params, stock_params = mi.traverse(ours), mi.traverse(stock)
    assert ours_params.flags("data") == stock_params.flags("data")
    assert np.array_equal(np.array(ours_params["data"])[0], np.array(stock_params["data"])[:, 1:-1])
    rng = np.random.default_rng(2)
    u, v = rng.uniform(size=256), rng.uniform(size=256)
    u[:2] = 0.999, 0.001  # both sides of the seam
    weights = mi.Float(rng.uniform(size=256).astype(np.float32))
    wavelengths = mi.UnpolarizedSpectrum(*[mi.Float(rng.uniform(400, 700, 256).astype(np.float32))
                                           for _ in range(dr.size_v(mi.UnpolarizedSpectrum))])

    def probe_of(emitter):
        def probe():
            si = dr.zeros(mi.SurfaceInteraction3f, 256)
            si.wi = _latlong_eval_directions(u, v)
            si.wavelengths = wavelengths
            return dr.sum(dr.sum(mi.unpolarized_spectrum(emitter.eval(si))) * weights)
        return probe

    grads = [_data_gradient(e, probe_of(e)) for e in (ours, stock)]
    assert grads[0].shape == (1, h, w, 4) and grads[1].shape == (h, w + 2, 4)
    scale = np.abs(grads[1]).max(axis=(0, 1))  # per channel: the coefficients' differ by orders
    error = np.abs(grads[0][0] - grads[1][:, 1:-1]).max(axis=(0, 1)) / scale
    assert np.all(error <= 5e-5), error  # float32 round-off: 4.9e-6 seen
    assert np.all(np.abs(grads[0][0, :, [0, w - 1]]).max(axis=(0, 1)) > 0.0)  # the seam's texels, every channel
    # control: lookups detached from the coefficients (as they were) give no gradient
    monkeypatch.setattr(EnvMap, "attach", lambda self, tensor: None)
    detached = mi.load_dict({"type": "latlong_envmap", "bitmap": mi.Bitmap(img)})
    with pytest.raises(RuntimeError):
        _data_gradient(detached, probe_of(detached))


def _latlong_eval_directions(u, v):
    phi, theta = u * 2 * np.pi, v * np.pi
    d = np.stack([np.sin(phi) * np.sin(theta), np.cos(theta), -np.cos(phi) * np.sin(theta)], axis=1)
    return mi.Vector3f((-d).T.astype(np.float32))


def test_7b_spectral_render_gradient_is_envmaps(variants_spectral):
    """Upstream's test09 in a render: ``path``'s gradient of the image mean in the data of
    latlong_envmap and of envmap on the same map, at the same seed (``path``: Mitsuba's
    ``prb`` does not run in polarized variants)."""
    bitmap = mi.Bitmap(_map_image())
    ours = _mean_gradient(_scene({"type": "latlong_envmap", "bitmap": bitmap}, "path", 8), spp=4)[0]
    stock = _mean_gradient(_scene({"type": "envmap", "bitmap": bitmap}, "path", 8), spp=4)[:, 1:-1]
    scale = np.abs(stock).max(axis=(0, 1))
    assert np.all(scale > 0.0)
    assert np.all(np.abs(ours - stock) <= 1e-5 * scale), np.abs(ours - stock).max(axis=(0, 1)) / scale  # 3.6e-7 seen


@pytest.mark.parametrize("name", NAMES)
def test_7c_spectral_emitters_texel_gradient_is_the_finite_difference(variants_spectral, name):
    emitter = small_emitter(name)
    assert np.array(mi.traverse(emitter)["data"]).shape[-1] == 4
    for ad, fd, ok, picked in check_spectral_fd(emitter, spectral_probe(emitter.eval), get(name)):
        assert ok.all(), (picked, ad, fd)
        assert np.abs(fd).min() > 0.0


@pytest.mark.parametrize("name, flt, t", [("cube", "bilinear", 0.0), ("cube", "mipmap", 2.0)])
def test_7d_spectral_cubemap_texture_and_reflectmap_gradients_are_finite_differences(variants_spectral, name, flt, t):
    tex = mi.load_dict({"type": "cubemap_texture", "parameterization": name, "source": "builtin:test",
                        "resolution": 4, "filter": flt, "pixel_angle": 0.3, "coordinate": "normal"})
    bsdf = mi.load_dict({"type": "reflectmap", "parameterization": name, "source": "builtin:test",
                         "resolution": 4, "filter": flt})

    def at_distance(evaluate):
        def with_t(si):
            si.t = mi.Float(t)
            si.wi = mi.Vector3f(0.3, 0.2, 0.93)  # in front of the mirror (local frame), as test 2d
            return evaluate(si)
        return with_t

    for obj, evaluate in ((tex, tex.eval), (bsdf, lambda si: bsdf.radiance(si, mi.Bool(True), si.wavelengths))):
        for ad, fd, ok, picked in check_spectral_fd(obj, spectral_probe(at_distance(evaluate)), get(name)):
            assert ok.all(), (type(obj).__name__, picked, ad, fd)
            assert np.abs(fd).min() > 0.0


def test_7e_spectral_polycube_tiles_gradient_through_borders_corners_and_levels(variants_spectral):
    surface = _two_cubes()
    tiles = np.random.default_rng(3).uniform(0.2, 1.0, (surface.count, 4, 4, 3)).astype(np.float32)
    stored = spectra.stored(tiles)
    rng = np.random.default_rng(4)
    square = mi.UInt32(rng.integers(0, surface.count, 2048).astype(np.uint32))
    st = mi.Point2f(rng.uniform(size=(2, 2048)).astype(np.float32))
    footprint = mi.Float(rng.uniform(0.5, 16.0, 2048).astype(np.float32))
    si = spectral_interaction(2048)

    def probe_of(coefficients):
        texture = PackedTexture(surface, tiles, coefficients=np.array(coefficients))
        texture.attach(coefficients)
        value = texture.lookup(square, st, "mipmap", footprint, wavelengths=si.wavelengths)
        return dr.sum(dr.sum(value))

    leaf = mi.TensorXf(stored)
    dr.enable_grad(leaf)
    dr.backward(probe_of(leaf))
    grad = np.array(dr.grad(leaf))
    value = lambda texels: float(dr.slice(probe_of(mi.TensorXf(texels))))  # noqa: E731
    for index in [(0, 0, 0), (0, 3, 3), (1, 1, 2), (surface.count - 1, 0, 3), (2, 3, 0)]:
        for channel, step in ((SCALE, 0.25), (CONSTANT, COEFF_STEP)):
            up, down = stored.copy(), stored.copy()
            up[(*index, channel)] += step
            down[(*index, channel)] -= step
            fd = (value(up) - value(down)) / (2 * step)
            rtol = FD_RTOL if channel == SCALE else COEFF_RTOL
            assert fd != 0.0 and abs(grad[(*index, channel)] - fd) <= rtol * abs(fd) + 1e-4, (index, channel, grad[(*index, channel)], fd)
