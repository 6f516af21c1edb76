"""The scenes in scenes/: every one loads and renders (tiny), the meshes are what
scripts/make_scenes.py makes, each shows what its comment says, and the CLI's render
and compare run on them."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

import mi_envmap
from mi_envmap import cli, compare
from support import ROOT

SCENES = ROOT / "scenes"
MESHES = SCENES / "meshes"
ALL_SCENES = sorted(SCENES.glob("*.xml"))
#: the scenes that say what they show and how to render them, with $ parameters that shrink them
NEW_SCENES = ["glossy_objects", "tessellated_spheres", "interreflection", "room_parallax", "fit_spheres"]
#: how every scene is shrunk for a test: the $ parameters it declares, of these
TINY = {"width": 16, "height": 16, "spp": 2, "res": 16}


def defaults(path: Path) -> dict[str, str]:
    """The scene's ``<default name=... value=...>`` parameters."""
    return {d.get("name"): d.get("value") for d in ET.parse(path).getroot().findall("default")}


def tiny(path: Path, **extra) -> dict:
    """The TINY overrides the scene declares (Mitsuba refuses unused parameters)."""
    declared = defaults(path)
    return {k: v for k, v in {**TINY, **extra}.items() if k in declared}


def render(path: Path, seed: int = 0, **kwargs) -> np.ndarray:
    scene = mi_envmap.load_file(path, **tiny(path, **kwargs))
    return np.array(mi.render(scene, seed=seed), dtype=np.float32)[..., :3]


def load_make_scenes():
    spec = importlib.util.spec_from_file_location("make_scenes", ROOT / "scripts" / "make_scenes.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def read_ply(path: Path) -> dict[str, np.ndarray]:
    """A binary little-endian PLY of float vertex properties and triangle lists:
    ``{property name: (V,) float32, 'faces': (F, 3) int64}``."""
    data = path.read_bytes()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:end].decode("ascii").splitlines()
    assert header[0] == "ply" and header[1] == "format binary_little_endian 1.0", header[:2]
    elements, current = [], None
    for line in header[2:]:
        words = line.split()
        if words[0] == "element":
            current = (words[1], int(words[2]), [])
            elements.append(current)
        elif words[0] == "property":
            current[2].append(words[1:])
    out, offset = {}, end
    for name, count, props in elements:
        if name == "vertex":
            assert all(p[0] == "float" for p in props), props
            dtype = np.dtype([(p[1], "<f4") for p in props])
            table = np.frombuffer(data, dtype, count, offset)
            out.update({p[1]: table[p[1]].copy() for p in props})
        elif name == "face":
            assert props == [["list", "uchar", "int", "vertex_indices"]] or \
                props == [["list", "uchar", "uint", "vertex_indices"]], props
            dtype = np.dtype([("n", "u1"), ("i", "<i4", (3,))])
            table = np.frombuffer(data, dtype, count, offset)
            assert (table["n"] == 3).all(), "triangles only"
            out["faces"] = table["i"].astype(np.int64)
        else:  # pragma: no cover - the scripts write nothing else
            raise AssertionError(f"unexpected PLY element {name!r}")
        offset += dtype.itemsize * count
    assert offset == len(data), "trailing bytes"
    return out


# 1. every scene loads and renders ---------------------------------------------------------------
@pytest.mark.parametrize("path", ALL_SCENES, ids=lambda p: p.stem)
def test_1_every_scene_loads_and_renders_tiny(path):
    img = render(path)
    assert img.shape == (16, 16, 3)
    assert np.isfinite(img).all()
    assert img.mean() > 1e-3 and (img.max(axis=2) > 0).mean() > 0.1, "black image"


def test_1b_the_scene_list_is_complete():
    names = {p.stem for p in ALL_SCENES}
    assert {"mirror_sphere", *NEW_SCENES} <= names


@pytest.mark.parametrize("name", NEW_SCENES)
def test_1c_new_scenes_say_what_they_show_and_can_be_shrunk(name):
    path = SCENES / f"{name}.xml"
    text = path.read_text(encoding="utf-8")
    head = text[:text.index("<scene")]
    assert "<!--" in head and "Render:" in head and f"mi-envmap render scenes/{name}.xml" in head
    assert {"source", "res", "spp", "width", "height"} <= set(defaults(path))


# 2. the meshes ---------------------------------------------------------------------------------
def test_2_committed_meshes_are_what_make_scenes_makes():
    from mi_envmap.polycube import shapes
    module = load_make_scenes()
    polycube_shapes = [f for name in shapes.SHAPES for f in shapes.shape_files(name)]
    assert sorted(p.name for p in MESHES.glob("*.ply")) == sorted([*module.MESHES, *polycube_shapes])
    for name, (v, n, f) in module.all_arrays().items():
        ply = read_ply(MESHES / name)
        got_v = np.stack([ply["x"], ply["y"], ply["z"]], 1)
        got_n = np.stack([ply["nx"], ply["ny"], ply["nz"]], 1)
        assert got_v.shape == v.shape and ply["faces"].shape == f.shape, name
        # values, not bytes: libm's sin/cos may differ in the last bit between machines
        np.testing.assert_allclose(got_v, v, rtol=0, atol=1e-6, err_msg=name)
        np.testing.assert_allclose(got_n, n, rtol=0, atol=1e-6, err_msg=name)
        np.testing.assert_array_equal(ply["faces"], f.astype(np.int64), err_msg=name)
        np.testing.assert_allclose(np.linalg.norm(got_n, axis=1), 1.0, atol=1e-5, err_msg=name)


def test_2b_make_scenes_writes_the_same_files(tmp_path):
    module = load_make_scenes()
    written = module.write_all(tmp_path)
    assert sorted(p.name for p in written) == sorted(module.MESHES)
    for path in written:
        fresh, committed = read_ply(path), read_ply(MESHES / path.name)
        assert fresh.keys() == committed.keys()
        for key in fresh:
            np.testing.assert_allclose(fresh[key], committed[key], rtol=0, atol=1e-6, err_msg=path.name)


def test_2c_every_mesh_a_scene_names_exists():
    for path in ALL_SCENES:
        for element in ET.parse(path).getroot().iter("string"):
            if element.get("name") == "filename" and element.get("value", "").endswith(".ply"):
                assert (path.parent / element.get("value")).is_file(), (path.name, element.get("value"))



def test_2d_diffuse_blocks_parts_are_what_make_scenes_makes(tmp_path):
    """diffuse_blocks/blocks.xml is the script's text; sky.hdr its panorama (RGBE keeps 8
    bits of mantissa: values agree to 1/128); the panorama's sun keeps the disc's power
    (2 pi (1 - cos r) times its radiance, to 2 %: its texels are counted on 4 x 4 points)."""
    module = load_make_scenes()
    written = module.write_diffuse_blocks(tmp_path)
    assert [p.relative_to(tmp_path).as_posix() for p in written] == ["diffuse_blocks/blocks.xml",
                                                                     "diffuse_blocks/sky.hdr"]
    committed = SCENES / "diffuse_blocks"
    assert written[0].read_text() == (committed / "blocks.xml").read_text()
    fresh, kept = (np.array(mi.Bitmap(str(p)), dtype=np.float64) for p in (written[1], committed / "sky.hdr"))
    np.testing.assert_allclose(fresh, kept, rtol=1 / 128, atol=1e-6)
    sky = module.SKY
    h, w = sky["height"], sky["width"]
    texel = (2 * np.pi / w) * (np.cos(np.pi * np.arange(h) / h) - np.cos(np.pi * np.arange(1, h + 1) / h))
    disc = 2 * np.pi * (1 - np.cos(np.radians(sky["sun_radius"]))) * (sky["sun"][0] - sky["horizon"][0])

    def sun_power(subsamples):
        plain = module.sky_panorama(**{**sky, "sun": sky["horizon"]}, subsamples=subsamples)
        return ((module.sky_panorama(**sky, subsamples=subsamples) - plain)[..., 0] * texel[:, None]).sum()

    assert sun_power(4) == pytest.approx(disc, rel=0.02)   # measured: -0.1 %
    assert sun_power(2) != pytest.approx(disc, rel=0.02)   # control, 2 x 2 points: +16 %

# 3. each scene holds what its comment says --------------------------------------------------------
def shiny_shapes(root: ET.Element) -> list[tuple[ET.Element, ET.Element]]:
    """(shape, bsdf) of the shapes compare counts as shiny (inline conductor BSDFs)."""
    return [(s, b) for s in root.iter("shape") for b in s if b.tag == "bsdf" and b.get("type") in compare.SHINY_TYPES]


def alpha(bsdf: ET.Element) -> float | None:
    return next((float(c.get("value")) for c in bsdf if c.get("name") == "alpha"), None)


@pytest.mark.parametrize("name", ["glossy_objects", "interreflection", "room_parallax"])
def test_3_comparable_scenes_have_an_environment_and_shiny_objects(name):
    path = SCENES / f"{name}.xml"
    root = ET.parse(path).getroot()
    assert compare.scene_source(root, str(path)).startswith("builtin:sunsky")
    assert shiny_shapes(root)
    if name != "glossy_objects":  # the dynamic mode captures from each, by id
        assert all(s.get("id") for s, _ in shiny_shapes(root))


def test_3b_glossy_objects_a_glossy_mesh_and_a_rough_builtin():
    root = ET.parse(SCENES / "glossy_objects.xml").getroot()
    by_alpha = {alpha(b): s for s, b in shiny_shapes(root) if b.get("type") == "roughconductor"}
    assert set(by_alpha) == {0.05, 0.3}
    assert by_alpha[0.05].get("type") == "ply" and by_alpha[0.3].get("type") == "sphere"
    floors = [s for s in root.iter("shape") if any(b.get("type") == "diffuse" for b in s if b.tag == "bsdf")]
    assert floors
    env = next(e for e in root if e.tag == "emitter")
    assert env.get("type").endswith("_envmap")


def test_3c_interreflection_objects_see_each_other():
    """At least three shiny objects, each seen in another: camera rays that hit one
    shiny object and are mirrored about its normal hit each of the others."""
    path = SCENES / "interreflection.xml"
    shiny = [s.get("id") for s, _ in shiny_shapes(ET.parse(path).getroot())]
    assert len(shiny) >= 3
    scene = mi_envmap.load_file(path, width=96, height=64, spp=1, res=16)
    sensor = scene.sensors()[0]
    w, h = sensor.film().crop_size()
    x, y = np.meshgrid((np.arange(w) + 0.5) / w, (np.arange(h) + 0.5) / h)
    rays, _ = sensor.sample_ray(0.0, 0.5, mi.Point2f(x.ravel(), y.ravel()), mi.Point2f(0.5))
    si = scene.ray_intersect(rays)
    n = si.sh_frame.n
    mirrored = si.spawn_ray(rays.d - 2.0 * dr.dot(rays.d, n) * n)
    seen = scene.ray_intersect(mirrored, si.is_valid())
    shapes = {s.id(): s for s in scene.shapes()}

    def on(hit, name):
        return np.array(hit.is_valid() & (hit.shape == mi.ShapePtr(shapes[name])))

    for name in shiny:
        in_others = np.logical_or.reduce([on(si, other) for other in shiny if other != name]) & on(seen, name)
        assert in_others.sum() >= 3, f"{name} is not seen in the other shiny objects"


def test_3d_room_parallax_mirror_off_centre_in_a_closed_room():
    """The mirror sits well away from the room's centre; seen from it the room is closed
    but for the window (a few directions reach the sky); a light inside, the sky outside."""
    path = SCENES / "room_parallax.xml"
    scene = mi_envmap.load_file(path, **tiny(path))
    shapes = {s.id(): s for s in scene.shapes()}  # Mitsuba merges walls that share a BSDF
    floor, mirror = shapes["floor"].bbox(), shapes["mirror"].bbox()
    offset = (np.array(mirror.center()) - np.array(floor.center()))[[0, 2]]
    assert np.linalg.norm(offset) > 0.25 * float(floor.extents()[0]), "the mirror sits off centre"
    # uniform directions from just outside the mirror, on the side each one points to
    rng = np.random.default_rng(0)
    d = rng.normal(size=(4096, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    centre, radius = np.array(mirror.center()), 0.5 * float(mirror.extents()[0])
    o = centre + 1.001 * radius * d
    rays = mi.Ray3f(mi.Point3f(*o.T.astype(np.float32)), mi.Vector3f(*d.T.astype(np.float32)))
    escaped = ~np.array(scene.ray_test(rays))
    assert 0.0 < escaped.mean() < 0.15, escaped.mean()
    assert scene.environment() is not None
    assert any(not e.is_environment() for e in scene.emitters()), "a light inside the room"


def test_3e_per_vertex_artifacts_show_on_the_coarse_sphere_only():
    """tessellated_spheres: per-vertex against per-pixel texgen differs much more on the
    coarse sphere (left half of the image) than on the fine one (right half)."""
    path = SCENES / "tessellated_spheres.xml"
    size = {"width": 64, "height": 32, "spp": 1, "res": 64}
    images = {}
    for texgen in ("per_vertex", "per_pixel"):
        scene = mi_envmap.load_file(path, texgen=texgen, **size)
        # one BSDF per sphere: per-vertex texgen reads its own shape's vertices
        assert len({id(s.bsdf()) for s in scene.shapes()}) == len(scene.shapes()) == 2
        images[texgen] = np.array(mi.render(scene, seed=0), dtype=np.float32)[..., :3]
    diff = np.abs(images["per_vertex"] - images["per_pixel"]).mean(axis=2)
    coarse, fine = diff[:, :32].mean(), diff[:, 32:].mean()
    assert coarse > 3.0 * fine and coarse > 0.01, (coarse, fine)



def test_3f_diffuse_blocks_a_tutorial_style_scene():
    """diffuse_blocks: three dozen boxes from an included file, every surface diffuse by a
    referenced BSDF, a ground that fills the view (the camera sees no background), and
    Mitsuba's envmap on a Radiance .hdr, scaled by 0.5 and turned 20 degrees about +Y, which
    compare carries over as that frame and scale."""
    from mi_envmap.mitsuba.camera import camera_rays
    from mi_envmap.mitsuba.scene import read_scene_xml

    path = SCENES / "diffuse_blocks.xml"
    root = read_scene_xml(path)
    shapes = list(root.iter("shape"))
    bsdfs = {b.get("id"): b.get("type") for b in root.iter("bsdf")}
    assert len(shapes) >= 36 and root.find("include") is None
    assert all([c.tag for c in s if c.tag in ("bsdf", "ref")] == ["ref"] for s in shapes)
    assert {bsdfs[r.get("id")] for s in shapes for r in s if r.tag == "ref"} == {"diffuse"}
    env = compare.scene_environment(root, str(path))
    a = np.radians(20.0)
    np.testing.assert_allclose(env.frame, [[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]],
                               atol=1e-6)
    assert env.kind == "envmap" and env.scale == 0.5
    assert compare.scene_source(root, str(path)).endswith(".hdr")
    scene = mi_envmap.load_file(path, width=48, height=36, spp=1)
    ray, _ = camera_rays(scene.sensors()[0])
    assert np.array(scene.ray_intersect(ray).is_valid()).all(), "the camera sees the background"
    # control: the mirror sphere's camera does see it
    other = mi_envmap.load_file(SCENES / "mirror_sphere.xml", width=16, height=16, spp=1, res=16)
    ray, _ = camera_rays(other.sensors()[0])
    assert not np.array(other.ray_intersect(ray).is_valid()).all()

# 4. the CLI --------------------------------------------------------------------------------------
def cli_command() -> list[str]:
    script = Path(sys.executable).parent / "mi-envmap"
    return [str(script)] if script.is_file() else [sys.executable, "-m", "mi_envmap"]


def test_4_mi_envmap_render_writes_the_image(tmp_path):
    out = tmp_path / "glossy.exr"
    args = ["render", str(SCENES / "glossy_objects.xml"), "-o", str(out), "--spp", "2",
            "-D", "width=16", "-D", "height=12", "-D", "res=16"]
    result = subprocess.run(cli_command() + args, capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert out.is_file() and out.stat().st_size > 0
    img = np.array(mi.Bitmap(str(out)), dtype=np.float32)
    assert img.shape[:2] == (12, 16) and np.isfinite(img).all() and img.max() > 0


@pytest.mark.slow
@pytest.mark.parametrize("name", ["interreflection", "room_parallax"])
def test_4b_mi_envmap_compare_writes_the_report(tmp_path, name, capsys):
    """compare in the reflectmap and dynamic modes, on the built-in test environment:
    with the scenes' own builtin:sunsky, loading the configurations beside Mitsuba's
    sunsky emitter (the ground truth) failed now and then ('failed to instantiate
    emitter plugin of type "sunsky": std::bad_alloc') while the loaders swapped
    Mitsuba's global file resolver around each load."""
    out = tmp_path / "out"
    status = cli.main(["compare", str(SCENES / f"{name}.xml"), "--out", str(out), "--source", "builtin:test",
                       "--res", "8", "--spp", "4", "--width", "24", "--height", "24", "--frames", "2",
                       "--params", "cube", "--modes", "reflectmap", "dynamic"])
    assert status == 0, capsys.readouterr().err
    report = json.loads((out / "report.json").read_text())
    configs = {c["name"]: c for c in report["configurations"]}
    assert set(configs) == {"cube-reflectmap", "cube-dynamic"}
    for c in configs.values():
        assert np.isfinite(c["estimates"]["total"]["rmse"]["value"]) and (out / c["images"]["render"]).is_file()
    if name == "room_parallax":  # the captured map holds the room, the sky's map does not
        rmse = {k: c["estimates"]["total"]["rmse"]["value"] for k, c in configs.items()}
        assert rmse["cube-dynamic"] < rmse["cube-reflectmap"], rmse
    assert any((out / "captures").glob("*.exr"))


def test_4c_compare_on_the_tutorial_style_scene(tmp_path, capsys):
    """compare on diffuse_blocks (a scene it has never seen), tiny: it runs; its ground truth
    (pair 0, seed 0) is the scene as ``mi-envmap render`` renders it with that seed (control:
    the same render with the environment's scale left at 1, as compare once did, is far
    off); every figure is finite, the plain errors and the direction-space squared errors
    are >= 0; no pixel sees the sun (diffuse surfaces, no background), and each region is
    either measured with pixels or reported empty."""
    out = tmp_path / "out"
    size = ["--spp", "4", "--width", "32", "--height", "32"]
    status = cli.main(["compare", str(SCENES / "diffuse_blocks.xml"), "--out", str(out), "--res", "8",
                       "--frames", "2", "--params", "cube", "sphere", "--modes", "emitter", *size])
    assert status == 0, capsys.readouterr().err
    report = json.loads((out / "report.json").read_text())
    truth = np.array(mi.Bitmap(str(out / "reference.exr")), dtype=np.float64)[..., :3]
    path = SCENES / "diffuse_blocks.xml"
    written, unscaled = (np.array(mi.render(mi_envmap.load_file(path, width=32, height=32, spp=4, **extra), seed=0),
                                  dtype=np.float64)[..., :3] for extra in ({}, {"scale": 1}))
    assert truth.mean() > 0 and truth.mean() == pytest.approx(written.mean(), rel=1e-4)
    assert unscaled.mean() > 1.5 * truth.mean()
    regions = report["statistics"]["regions"]
    assert not regions["concentrated"]["pixels"]
    for c in report["configurations"]:
        estimates = c["estimates"]
        for region in compare.REGIONS:
            if estimates[region] is None:
                assert not regions[region]["pixels"], (c["name"], region)
                continue
            assert regions[region]["pixels"] > 0
            for name, e in estimates[region].items():
                assert all(np.isfinite(e[k]) for k in ("value", "low", "high")), (c["name"], region, name)
        for name in ("rmse_plain", "smape", "flip", "ciede2000_mean"):
            assert estimates["total"][name]["low"] >= 0.0, (c["name"], name)
        for region, d in c["direction"].items():
            assert d["squared_error"] >= 0.0 and d["squared_radiance"] >= 0.0, (c["name"], region)
        # the error of a map of 6 x 8 x 8 texels, not of a wrong scene: well below the signal
        assert estimates["total"]["rmse_plain"]["value"] < 0.5 * np.sqrt(np.square(truth).mean())