"""What the ``cubemap_texture`` plugin and ``compare-texturing`` prove.

1. the plugin registers through ``mi_envmap.register()``, exposes exactly ``data`` and
   ``pixel_angle``, and prints its parameters;
2. ``position``: the texel of the direction of (object position - centre), through
   ``to_world`` (translation, rotation, scale), whatever the distance; ``normal``: the
   texel of the object-space shading normal (inverse transpose); any parameterization;
3. filters: nearest is a stored texel, mipmap reads the ray-cone footprint (exact on a
   sphere about the centre) and level 0 without a pixel angle; it renders in a scene
   as a BSDF's reflectance;
4. bad input: unknown coordinate mode, a map that is not a cube map (named), and the
   other mistakes give one clear InputError naming the plugin;
5. the comparison scene: all four textures show the same pattern; the mesh is closed;
   the committed assets are what the script writes;
6. a cube-map-textured object shows no jump across the cube edges above the
   neighbouring-texel jump (in fact none at all), the atlas-textured mesh shows its
   seams (about one texel step), and a cube map with one face turned fails the same
   test (it can fail);
7. texel density: the analytic figures (cube map on a sphere max/min 3√3 and least
   density π/6 of uniform, lat-long 2/π and unbounded), and ∫ density dA = texels used;
   wasted texels: the atlas's gutters exactly, none for the cube maps;
8. ``mi-envmap compare-texturing``: every output file, a refused non-empty folder,
   and one-line errors with exit status 2.
"""

from __future__ import annotations

import json

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

from mi_envmap import io, texturing
from mi_envmap.mitsuba.camera import camera_hits
from mi_envmap.cli import main
from mi_envmap.maps.envmap import bake
from mi_envmap.errors import InputError
from mi_envmap.mitsuba.registry import register, registered_plugins
from mi_envmap.mitsuba.scene import load_dict, load_file
from mi_envmap.maps.envmap import load_source
from support import ROOT

SCENE = ROOT / "scenes" / "texturing.xml"
T = mi.ScalarTransform4f


pytestmark = pytest.mark.usefixtures("registered")


def texture(**kw):
    kw.setdefault("source", "builtin:test")
    kw.setdefault("resolution", 16)
    return load_dict({"type": "cubemap_texture", **kw})


def interaction(p, n=None, t=None, wi=None):
    p = np.asarray(p, dtype=np.float32)
    si = dr.zeros(mi.SurfaceInteraction3f, len(p))
    si.p = mi.Point3f(p.T)
    nn = mi.Normal3f(np.asarray(n if n is not None else p, dtype=np.float32).T)
    si.n = dr.normalize(nn)
    si.sh_frame = mi.Frame3f(si.n)
    if t is not None:
        si.t = mi.Float(np.asarray(t, dtype=np.float32))
    if wi is not None:
        si.wi = mi.Vector3f(np.asarray(wi, dtype=np.float32).T)
    return si


def random_dirs(count, seed=0):
    v = np.random.default_rng(seed).normal(size=(count, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def values(x):
    return np.array(x, dtype=np.float64).T


# ------------------------------------------------------------ 1 registration
def test_1_registered_and_traversable():
    assert "cubemap_texture" in registered_plugins()
    tex = texture()
    p = mi.traverse(tex)
    assert set(p.keys()) == {"data", "pixel_angle"}
    assert tuple(p["data"].shape) == (6, 16, 16, 3)
    text = str(tex)
    for part in ("CubeMapTexture", "builtin:test", "coordinate=position", "filter=bilinear"):
        assert part in text
    env = tex.env
    assert float(tex.mean()[0]) == pytest.approx(
        float(np.dot([0.212671, 0.715160, 0.072169], env.power() / (4 * np.pi))), rel=1e-5)
    assert float(tex.max()[0]) == pytest.approx(float(env.texels.max()))


def test_1b_data_and_pixel_angle_update():
    tex = texture(filter="mipmap")
    si = interaction([[0, 0, 2]], t=[10.0], wi=[[0, 0, 1]])
    assert float(tex.footprint(si)[0]) == 0.0
    p = mi.traverse(tex)
    p["pixel_angle"] = 0.01
    p["data"] = mi.TensorXf(np.full((6, 8, 8, 3), 0.25, np.float32))
    p.update()
    assert float(tex.footprint(si)[0]) == pytest.approx((0.01 * 10) ** 2 / 4, rel=1e-5)
    assert np.allclose(values(tex.eval(si)), 0.25)
    assert tex.env.resolution == 8


# ------------------------------------------------------------- 2 coordinates
def test_2_position_reads_the_direction_from_the_centre_through_to_world():
    to_world = T().translate([1.0, -2.0, 0.5]) @ T().rotate([0.3, 1.0, 0.2], 40.0) @ T().scale(2.5)
    center = np.array([0.2, 0.1, -0.3])
    tex = texture(to_world=to_world, center=mi.ScalarPoint3f(*center))
    d = random_dirs(2048)
    m = np.array(to_world.matrix)
    for radius in (0.3, 1.0, 7.0):
        obj = center + radius * d
        world = obj @ m[:3, :3].T + m[:3, 3]
        got = values(tex.eval(interaction(world)))
        want = values(tex.env.lookup(mi.Vector3f(d.T.astype(np.float32))))
        assert np.all(np.abs(got - want) <= 1e-4 * (1.0 + want)), radius  # float32 rounding


def test_2b_normal_reads_the_object_space_normal():
    to_world = T().rotate([0.0, 1.0, 0.0], 90.0) @ T().scale([1.0, 3.0, 1.0])
    tex = texture(coordinate="normal", to_world=to_world)
    d = random_dirs(1024, seed=1)
    m = np.array(to_world.matrix)[:3, :3]
    n_world = d @ np.linalg.inv(m)           # an object normal d in world: (L^-1)^T d
    p = np.random.default_rng(2).normal(size=d.shape) * 5.0  # the position does not matter
    got = values(tex.eval(interaction(p, n_world)))
    want = values(tex.env.lookup(mi.Vector3f(d.T.astype(np.float32))))
    assert np.all(np.abs(got - want) <= 1e-4 * (1.0 + want))


@pytest.mark.parametrize("name", ["latlong", "octahedral", "equiarea"])
def test_2c_any_parameterization(name):
    tex = texture(parameterization=name)
    assert tex.env.param.name == name
    d = random_dirs(512, seed=3)
    got = values(tex.eval(interaction(3.0 * d)))
    env = bake(load_source("builtin:test"), name, 16)
    want = values(env.lookup(mi.Vector3f(d.T.astype(np.float32))))
    assert np.all(np.abs(got - want) <= 1e-4 * (1.0 + want))


# ---------------------------------------------------------------- 3 filters
def test_3_nearest_returns_stored_texels():
    tex = texture(filter="nearest")
    got = values(tex.eval(interaction(random_dirs(512, seed=4))))
    stored = tex.env.texels.reshape(-1, 3).astype(np.float64)
    assert np.abs(got[:, None, :] - stored[None, :, :]).sum(-1).min(axis=1).max() < 1e-6
    bilinear = values(texture().eval(interaction(random_dirs(512, seed=4))))
    assert np.abs(bilinear[:, None, :] - stored[None, :, :]).sum(-1).min(axis=1).max() > 1e-3


def test_3b_mipmap_footprint_is_the_ray_cone_on_a_sphere():
    tex = texture(filter="mipmap", pixel_angle=0.002)
    d = random_dirs(256, seed=5)
    r, t = 2.0, 50.0
    cos_v = np.random.default_rng(6).uniform(0.2, 1.0, len(d))
    wi = np.stack([np.sqrt(1 - cos_v ** 2), np.zeros_like(cos_v), cos_v], -1)
    si = interaction(r * d, t=np.full(len(d), t), wi=wi)
    fp = np.array(tex.footprint(si), dtype=np.float64)
    assert np.allclose(fp, (0.002 * t) ** 2 / (cos_v * r * r), rtol=1e-4)
    # a tiny footprint reads level 0 (bilinear); a huge one the coarsest level
    bil = texture(filter="bilinear")
    zero = texture(filter="mipmap")
    si0 = interaction(r * d, t=np.full(len(d), t), wi=wi)
    assert np.allclose(values(zero.eval(si0)), values(bil.eval(si0)), atol=1e-6)
    huge = texture(filter="mipmap", pixel_angle=10.0)
    coarse = values(huge.eval(si0))
    top = huge.env.mip_chain()[-1].reshape(-1, 3)       # 6 faces of 1 texel
    assert np.all((coarse >= top.min(axis=0) - 1e-5) & (coarse <= top.max(axis=0) + 1e-5))
    assert coarse.std(axis=0).max() < 0.5 * values(bil.eval(si0)).std(axis=0).min()


def test_3c_renders_as_a_bsdf_reflectance():
    scene = load_dict({
        "type": "scene",
        "integrator": {"type": "direct", "emitter_samples": 0, "bsdf_samples": 1},
        "sensor": {"type": "perspective", "fov": 30,
                   "to_world": T().look_at([0, 0, 5], [0, 0, 0], [0, 1, 0]),
                   "film": {"type": "hdrfilm", "width": 32, "height": 32, "rfilter": {"type": "box"}}},
        "emitter": {"type": "constant"},
        "ball": {"type": "sphere", "bsdf": {"type": "diffuse", "reflectance": {
            "type": "cubemap_texture", "source": "builtin:test", "resolution": 16}}},
    })
    image = np.array(mi.render(scene, spp=16), dtype=np.float64)
    hits, _ = camera_hits(scene)
    on = np.array(hits.is_valid(), dtype=bool)
    tex = mi.traverse(scene).properties["ball.bsdf.reflectance.data"][2]
    want = np.zeros((on.size, 3))
    want[on] = values(tex.eval(texturing.take(hits, on)))
    centre = on.reshape(32, 32)
    # pixels well inside the disc: the render is the texture (box filter, 16 samples)
    inner = np.zeros_like(centre)
    inner[10:22, 10:22] = True
    diff = np.abs(image[..., :3] - want.reshape(32, 32, 3))[inner & centre]
    assert np.median(diff) < 0.03


# ------------------------------------------------------------------ 4 errors
@pytest.mark.parametrize("props, message", [
    (dict(coordinate="uv"), "unknown coordinate 'uv'; choose one of: position, normal"),
    (dict(filter="cubic"), "unknown filter 'cubic'"),
    (dict(parameterization="dodecahedron"), "unknown parameterization 'dodecahedron'"),
    (dict(pixel_angle=-1.0), "pixel_angle"),
    (dict(coordinate="normal", center=mi.ScalarPoint3f(1, 0, 0)), "'center' applies"),
    (dict(samples=0), "samples"),
    (dict(resolution=1), "resolution"),
    (dict(scale=2.0), "unknown parameter(s) 'scale'"),
])
def test_4_bad_input(props, message):
    with pytest.raises(InputError) as e:
        texture(**props)
    assert str(e.value).startswith("cubemap_texture: ") and message in str(e.value)


def test_4b_a_map_that_is_not_a_cube_map(tmp_path):
    env = bake(texturing.pattern, "latlong", 8)
    path = tmp_path / "pano.exr"
    io.write_map(path, "latlong", env.texels)
    with pytest.raises(InputError, match="holds a latlong map .*not a cube map; set "
                                         "parameterization = 'latlong'"):
        load_dict({"type": "cubemap_texture", "filename": str(path)})
    ok = load_dict({"type": "cubemap_texture", "filename": str(path), "parameterization": "latlong"})
    assert ok.env.param.name == "latlong"
    with pytest.raises(InputError, match="cubemap_texture: parameter 'filename'"):
        load_dict({"type": "cubemap_texture", "filename": str(path), "parameterization": "cube"})


def test_4c_missing_and_conflicting_sources(tmp_path):
    for props, message in (({}, "none was given"),
                           ({"filename": "a.exr", "source": "builtin:test"}, "not both"),
                           ({"source": "builtin:test"}, "needs 'resolution'"),
                           ({"filename": str(tmp_path / "none.exr")}, "parameter 'filename'")):
        with pytest.raises(InputError, match=message):
            load_dict({"type": "cubemap_texture", **props})


# ------------------------------------------------------------ 5 the scene
@pytest.fixture(scope="module")
def scene():
    register()
    return load_file(SCENE, width=96, height=80)


@pytest.fixture(scope="module")
def shapes(scene):
    return {t.name: t for t in texturing.textured_shapes(scene)}


@pytest.fixture(scope="module")
def figures(shapes):
    return {name: texturing.analyze_shape(t, 1 << 15) for name, t in shapes.items()}


def test_5_the_scene_has_four_textured_shapes(shapes):
    assert {n: t.kind for n, t in shapes.items()} == {
        "sphere_uv": "uv", "box_uv": "uv", "sphere_cube": "cubemap", "box_cube": "cubemap"}
    assert shapes["box_uv"].texels == shapes["box_cube"].texels == 6144
    assert shapes["sphere_uv"].texels == 6272


def test_5b_all_four_show_the_same_pattern(shapes):
    for name, tx in shapes.items():
        si, p, _ = texturing.sample_surface(tx, 4096, seed=7)
        d = p - tx.center
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        exact = texturing.eval_directions(texturing.pattern, d)
        got = texturing.eval_texture(tx, si)
        err = np.abs(got - exact)
        assert err.mean() < 0.02, (name, err.mean())
        assert np.percentile(err, 95) < 0.06, (name, np.percentile(err, 95))


def test_5c_rounded_box_is_closed():
    box = texturing.rounded_box()
    v, f = box["vertices"], box["faces"].astype(np.int64)
    _, pid = np.unique(v, axis=0, return_inverse=True)
    pid = pid.ravel()
    edges = np.sort(np.concatenate([pid[f[:, [0, 1]]], pid[f[:, [1, 2]]], pid[f[:, [2, 0]]]]), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    assert np.all(counts == 2)                                   # every edge: two triangles
    assert pid.max() + 1 - len(counts) + len(f) == 2             # Euler: a sphere
    assert np.allclose(np.linalg.norm(box["normals"], axis=1), 1.0, atol=1e-6)
    cross = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    assert np.all(np.einsum("ij,ij->i", cross, v[f].mean(axis=1)) > 0)   # outward (convex)


def test_5d_committed_assets_are_what_the_script_writes(tmp_path):
    written = texturing.write_scene_assets(tmp_path)
    assert len(written) == 4
    folder = SCENE.parent / "texturing"
    assert (tmp_path / "rounded_box.ply").read_bytes() == (folder / "rounded_box.ply").read_bytes()
    for name in ("rounded_box_atlas.exr", "sphere_latlong.exr"):
        assert np.abs(io.read_image(tmp_path / name) - io.read_image(folder / name)).max() < 1e-6
    a = io.read_map(tmp_path / "pattern_cube.exr").texels
    assert np.abs(a - io.read_map(folder / "pattern_cube.exr").texels).max() < 1e-6


# ------------------------------------------------------------------ 6 seams
def test_6_no_jump_across_cube_edges(figures):
    for name in ("sphere_cube", "box_cube"):
        f = figures[name]
        assert f["seam_points"] >= 700, name
        assert f["seam_jump_max_over_texel_jump"] <= 1.0, (name, f)     # no jump above a texel step
        assert f["seam_jump_over_texel_jump"] < 0.01, (name, f)         # and in fact none
        assert f["seam_jump_mean"] < 3 * f["interior_jump_mean"], (name, f)


def test_6b_the_atlas_shows_its_seams(figures):
    f = figures["box_uv"]
    assert f["seam_points"] >= 700
    assert f["seam_jump_over_texel_jump"] > 0.5, f
    assert f["seam_jump_mean"] > 50 * f["interior_jump_mean"], f
    assert f["seam_jump_mean"] > 50 * figures["box_cube"]["seam_jump_mean"]


def test_6c_a_cube_map_filtered_face_by_face_fails_the_same_test(tmp_path):
    """Cube maps before seamless filtering (GL_TEXTURE_CUBE_MAP_SEAMLESS) clamped each
    face to its own edge: the same measurement then shows the seams."""
    scene = load_file(SCENE, width=32, height=24)
    p = mi.traverse(scene)
    # the same map, each face filtered alone
    path = tmp_path / "cube.exr"
    io.write_map(path, "cube", np.array(p["box_cube.bsdf.reflectance.data"], dtype=np.float32))
    clamped = load_dict({"type": "scene", "box": {
        "type": "ply", "filename": str(SCENE.parent / "texturing" / "rounded_box.ply"),
        "bsdf": {"type": "diffuse", "reflectance": {"type": "cubemap_texture",
                                                     "filename": str(path), "seamless": False}}}})
    (tx,) = texturing.textured_shapes(clamped)
    f = texturing.analyze_shape(tx, 4096)
    assert f["seam_jump_over_texel_jump"] > 0.5, f
    assert f["seam_jump_mean"] > 50 * f["interior_jump_mean"], f


# ---------------------------------------------------------------- 7 density
def test_7_texel_density_reference_figures(figures):
    cube = figures["sphere_cube"]
    # sampled: the extremes (face centres, cube corners) are approached from inside
    assert 0.95 * 3 * np.sqrt(3) < cube["texel_density_max_over_min"] <= 1.001 * 3 * np.sqrt(3)
    assert 0.9999 * np.pi / 6 <= cube["min_density_over_uniform"] < 1.01 * np.pi / 6
    ll = figures["sphere_uv"]
    assert 0.9999 * 2 / np.pi <= ll["min_density_over_uniform"] < 1.01 * 2 / np.pi
    assert ll["texel_density_max_over_min"] > 30                     # unbounded at the poles
    assert figures["box_cube"]["texel_density_max_over_min"] < cube["texel_density_max_over_min"]


def test_7b_density_integrates_to_the_texels_used(shapes, figures):
    for name, tx in shapes.items():
        si, _, _ = texturing.sample_surface(tx, 1 << 15, seed=9)
        rho = texturing.texel_density(tx, si)
        integral = np.mean(rho[np.isfinite(rho)]) * figures[name]["area"]
        assert integral == pytest.approx(figures[name]["texels_used"], rel=0.05), name


def test_7c_normal_mode_density_on_a_sphere_equals_position_mode():
    scene = load_dict({"type": "scene", "ball": {"type": "sphere", "radius": 2.0, "bsdf": {
        "type": "diffuse", "reflectance": {"type": "cubemap_texture", "source": "builtin:test",
                                           "resolution": 16, "coordinate": "normal"}}}})
    (tx,) = texturing.textured_shapes(scene)
    si, p, _ = texturing.sample_surface(tx, 2048)
    d = p / np.linalg.norm(p, axis=1, keepdims=True)
    face, uv = tx.texture.env.param.direction_to_map(mi.Vector3f(d.T.astype(np.float32)))
    jac = np.array(tx.texture.env.param.jacobian(face, uv), dtype=np.float64)
    assert np.allclose(texturing.texel_density(tx, si), 256 / jac / 4.0, rtol=1e-3)


def test_7d_wasted_texels(figures):
    assert figures["box_uv"]["wasted_texels"] == pytest.approx(1 - 6 * 30 ** 2 / (96 * 64))
    for name in ("sphere_uv", "sphere_cube", "box_cube"):
        assert figures[name]["wasted_texels"] == 0.0


# --------------------------------------------------------------------- 8 CLI
def test_8_cli_writes_everything(tmp_path, capsys):
    out = tmp_path / "out"
    args = ["compare-texturing", str(SCENE), "--out", str(out), "-D", "width=64", "-D",
            "height=48", "--samples", "8192", "--spp", "2"]
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "compare-texturing" in text and "box_uv" in text and "wasted" in text
    for f in ("report.json", "report.csv", "report.html", "contact_sheet.png",
              "scene_render.exr", "scene_render.png"):
        assert (out / f).is_file(), f
    doc = json.loads((out / "report.json").read_text())
    assert {c["name"] for c in doc["configurations"]} == {"sphere_uv", "box_uv", "sphere_cube", "box_cube"}
    for c in doc["configurations"]:
        for rel in c["images"].values():
            assert (out / rel).is_file()
        assert (out / c["name"] / "texel_density.exr").is_file()
        assert (out / c["name"] / "texel_usage.exr").is_file()
    dens = io.read_image(out / "box_uv" / "texel_density.exr")
    assert np.nanmax(dens) > 1.0 > np.nanmin(dens) > 0.0
    # a non-empty folder is refused, --force writes into it
    assert main(args) == 2
    assert "not empty; use --force" in capsys.readouterr().err
    assert main(args + ["--force"]) == 0


@pytest.mark.parametrize("args, message", [
    (["nothere.xml"], "no such scene file"),
    (["SCENE", "-D", "nonsense"], "expected NAME=VALUE"),
    (["SCENE", "--samples", "0"], "must be >= 1"),
    (["PLAIN"], "no shape of the scene is textured"),
])
def test_8b_cli_errors_are_one_line_with_status_2(tmp_path, capsys, args, message):
    plain = tmp_path / "plain.xml"
    plain.write_text('<scene version="3.0.0"><sensor type="perspective"/>'
                     '<shape type="sphere"/></scene>')
    args = [{"SCENE": str(SCENE), "PLAIN": str(plain)}.get(a, a) for a in args]
    assert main(["compare-texturing", *args, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("mi-envmap: error: ") and message in err
