"""What ``compare-texturing`` proves about the polycube map against the atlas and the cube
map, on bare meshes (mi_envmap.texturing: bare, atlas, polycube, measure).

1. equal budgets: the polycube takes the largest power-of-two tile within --texels, the
   cube map and the atlas at most its texel count and not far below it;
2. the lookups the measures read: the atlas's levels are Mitsuba's bitmap at level 0
   (its wrap mode found, repeat or clamp; the wrong one differs), the cube map's level
   L is the texel of its mip chain;
3. the polycube map on the torus: no seam jump above the interior control, and no seam
   point that breaks (a jump over a quarter of a texel step), while its seamless=false
   control jumps by a texel step at nearly every seam point; texel density p99/p1
   within the bound measured by the polycube core; zero wasted texels; no fold-over;
4. shared texels (where a method fails): the cube map on the torus shares most of the
   surface's texels, on the sphere and the box none; an atlas whose charts overlap
   shares them, its proper atlas does not;
5. MIP-mapping: at the coarse mip level the atlas's seams jump (its charts bleed), the
   cube map's and the polycube's do not;
6. ``mi-envmap compare-texturing MESH``: every output file and every report row; the
   seam-jump map shows the atlas's seams and little of the polycube's, and is 0 where
   a texture follows its content;
7. every user mistake is one line with exit status 2, and writes nothing (a --cell whose
   polycube map folds among them);
8. (slow) the bracket and the genus-2 shape: the polycube map works where the cube map
   fails, with no seam point that breaks (its seamless=false control breaks).
"""

from __future__ import annotations

import json
from pathlib import Path

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

from mi_envmap import io
from mi_envmap.cli import main
from mi_envmap.mitsuba.meshes import write_ply
from mi_envmap.mitsuba.scene import load_file
from mi_envmap.texturing import bare, measure, pages, uv
from mi_envmap.texturing.shapes import sample_surface
from support import ROOT

MESHES = ROOT / "scenes" / "meshes"
TORUS = MESHES / "shape_torus.ply"
SCENE = ROOT / "scenes" / "texturing.xml"
#: The polycube core's bound on the torus at cell 0.2 (tests/polycube/test_polycube.py: measured
#: p99/p1 7.6-7.9): p99/p1 rather than max/min, whose extremes sit on a handful of
#: stretched triangles at the polycube's corners and grow with the number of samples.
TORUS_DENSITY_P99_OVER_P1 = 10.0
#: The tiny run: 240 squares of 4² texels.
TEXELS = 3840
TINY = {"width": "64", "height": "48"}


pytestmark = pytest.mark.usefixtures("collected")


@pytest.fixture(scope="module")
def torus_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("torus") / "out"
    results = main_results(out, [str(TORUS), "--texels", str(TEXELS), "--cell", "0.2"])
    return out, results


def main_results(out: Path, args: list[str]) -> dict:
    assert main(["compare-texturing", *args, "--out", str(out), "--samples", "8192", "--spp", "1",
                 *[a for k, v in TINY.items() for a in ("-D", f"{k}={v}")]]) == 0
    return json.loads((out / "report.json").read_text())


def rows(results: dict) -> dict:
    return {c["name"]: c for c in results["configurations"]}


def breaks(jumps: dict) -> int:
    """Seam points whose jump exceeds :data:`measure.SEAM_BREAK` (a quarter) of the mean
    neighbouring-texel step."""
    return int((jumps["seam"] > measure.SEAM_BREAK * jumps["seam_texel"].mean()).sum())


def shape_of(xml: Path, **params):
    scene = load_file(xml, **params)
    measure.set_pixel_angle(scene)
    (tx,) = measure.textured_shapes(scene)
    return tx


# ---------------------------------------------------------------- 1 budgets
def test_1_equal_budgets(torus_run):
    _, results = torus_run
    r = rows(results)
    poly = r["shape_torus-polycube"]
    assert poly["squares"] == 240 and poly["tile"] == 4 and poly["texels"] == TEXELS
    for name in ("shape_torus-xatlas", "shape_torus-cube"):
        assert 0.85 * TEXELS <= r[name]["texels"] <= TEXELS, name
    assert results["settings"]["budgets"] == {"shape_torus": TEXELS}


def test_1b_power_of_two_tile():
    case = bare.prepare(TORUS, ("polycube",), 240 * 64 - 1, 0.2)     # just below T = 8
    assert case.tile == 4 and case.budget == 240 * 16
    case = bare.prepare(TORUS, ("polycube",), 240 * 64, 0.2)
    assert case.tile == 8 and case.budget == 240 * 64


# ----------------------------------------------------------------- 2 lookups
@pytest.fixture(scope="module")
def scene_shapes():
    scene = load_file(SCENE)
    measure.set_pixel_angle(scene)
    return {t.name: t for t in measure.textured_shapes(scene)}


@pytest.mark.parametrize("name, repeats", [("sphere_uv", True), ("box_uv", False)])
def test_2_atlas_level_0_is_mitsubas_bitmap(scene_shapes, name, repeats):
    tx = scene_shapes[name]
    assert uv._repeats(tx) is repeats
    si, _, _ = sample_surface(tx, 4096, seed=3)
    method = measure.method_of(tx)
    assert np.abs(method.level_values(tx, si, 0) - measure.eval_texture(tx, si)).max() < 1e-4
    near = method.level_values(tx, si, 0, nearest=True)
    assert np.abs(near - method.nearest(tx, si)).max() == 0.0


def test_2a_the_wrong_wrap_mode_differs(scene_shapes, monkeypatch):
    """The sphere's lat-long wraps in u (its meridian): read clamped, the lookups that
    reach across the image's edge differ (the box's charts never reach it)."""
    tx = scene_shapes["sphere_uv"]
    si, _, _ = sample_surface(tx, 4096, seed=3)
    monkeypatch.setattr(uv, "_repeats", lambda t: False)
    got = measure.method_of(tx).level_values(tx, si, 0)
    assert np.abs(got - measure.eval_texture(tx, si)).max() > 0.01


def test_2b_atlas_mip_levels_are_box_means(scene_shapes):
    tx = scene_shapes["box_uv"]
    levels = uv.mip_chain(tx.data)
    assert [lv.shape[:2] for lv in levels[:3]] == [(64, 96), (32, 48), (16, 24)]
    assert np.allclose(levels[1][3, 5], tx.data[6:8, 10:12].mean(axis=(0, 1)))
    assert measure.method_of(tx).mip_levels(tx) == 6        # 64 x 96 ... 2 x 3 (odd)


def test_2c_cube_level_reads_its_mip_chain(scene_shapes):
    tx = scene_shapes["sphere_cube"]
    env = tx.texture.env
    level = 2
    texels = env.mip_chain()[level]
    from mi_envmap.param.base import texel_points
    face, uv_ = texel_points(env.param, texels.shape[1], 1)          # level-2 texel centres
    d = np.array(env.param.map_to_direction(face, uv_), dtype=np.float64).T
    si = dr.zeros(mi.SurfaceInteraction3f, len(d))
    si.p = mi.Point3f((np.array(tx.texture.center_world) + d).T.astype(np.float32))
    got = measure.method_of(tx).level_values(tx, si, level)
    assert np.abs(got - texels.reshape(-1, 3)).max() < 1e-4
    assert np.abs(got - env.mip_chain()[0].reshape(-1, 3)[:len(got)]).max() > 0.05   # not level 0
    near = measure.method_of(tx).level_values(tx, si, level, nearest=True)
    assert np.abs(near - texels.reshape(-1, 3)).max() < 1e-6


# ------------------------------------------------------------- 3 the torus
def test_3_polycube_torus_has_no_seam_jump_and_its_control_does(torus_run):
    out, results = torus_run
    m = rows(results)["shape_torus-polycube"]["metrics"]
    assert m["seam_jump_over_texel_jump"] < 0.05
    tx = shape_of(out / "shape_torus-polycube" / "scene.xml", **TINY)
    jumps = measure.seam_jumps(tx)
    seam, interior = jumps["seam"], jumps["interior"]
    assert len(seam) > 1000 and jumps["seam_texel"].mean() > 0.05      # the texels do differ there
    # no seam jump above the interior control, at any seam point: none breaks
    assert seam.max() <= 2.0 * interior.max()
    assert breaks(jumps) == 0 and m["seam_breaks"] == 0.0 and m["mip_seam_breaks"] == 0.0
    # the negative control: each tile filtered alone, clamped to its own border
    clamped = shape_of(out / "shape_torus-polycube" / "scene.xml", seamless="false", **TINY)
    c = measure.seam_jumps(clamped)
    assert c["seam"].mean() > 0.5 * c["seam_texel"].mean()
    assert np.median(c["seam"]) > 20 * interior.max()
    assert breaks(c) > 0.9 * len(c["seam"])


def test_3b_polycube_torus_density_waste_and_folds(torus_run):
    _, results = torus_run
    poly = rows(results)["shape_torus-polycube"]
    m = poly["metrics"]
    assert m["texel_density_p99_over_p1"] < TORUS_DENSITY_P99_OVER_P1
    assert m["texel_density_max_over_min"] >= m["texel_density_p99_over_p1"] > 1.5
    assert m["wasted_texels"] == 0.0 and poly["texels_used"] == TEXELS
    assert poly["fold_overs"] == 0 and poly["failure"] is None
    assert m["shared_texel_area"] == 0.0


# ------------------------------------------------------------ 4 shared texels
def test_4_cube_map_on_the_torus_shares_its_texels(torus_run):
    _, results = torus_run
    cube = rows(results)["shape_torus-cube"]
    assert cube["metrics"]["shared_texel_area"] > 0.5
    assert "shares its texels" in cube["failure"]


@pytest.mark.parametrize("name", ["sphere_cube", "box_cube", "sphere_uv", "box_uv"])
def test_4b_sphere_and_box_share_nothing(scene_shapes, name):
    tx = scene_shapes[name]
    si, p, _ = sample_surface(tx, 4096, seed=5)
    assert measure.shared_area(tx, si, p) == 0.0


def test_4c_overlapping_charts_share_their_texels(scene_shapes):
    tx = scene_shapes["box_uv"]
    params = mi.traverse(tx.shape)
    texcoords = np.array(params["vertex_texcoords"], dtype=np.float64).reshape(-1, 2)
    si, p, _ = sample_surface(tx, 2048, seed=6)
    assert measure.shared_area(tx, si, p) == 0.0
    # every chart moved onto the first one's slot (3 x 2 slots of the atlas)
    params["vertex_texcoords"] = mi.Float(np.mod(texcoords, [1 / 3, 1 / 2]).astype(np.float32).ravel())
    params.update()
    try:
        si, p, _ = sample_surface(tx, 2048, seed=6)
        assert measure.shared_area(tx, si, p) > 0.9
    finally:
        params["vertex_texcoords"] = mi.Float(texcoords.astype(np.float32).ravel())
        params.update()


# ------------------------------------------------------------------ 5 MIP
def test_5_atlas_bleeds_at_the_coarse_level_cube_and_polycube_do_not(torus_run):
    _, results = torus_run
    r = rows(results)
    assert results["settings"]["mip_level"] == 2
    atlas = r["shape_torus-xatlas"]["metrics"]
    assert atlas["seam_jump_over_texel_jump"] > 0.5 and atlas["mip_seam_jump_over_texel_jump"] > 0.3
    for name in ("shape_torus-cube", "shape_torus-polycube"):
        m = r[name]["metrics"]
        assert m["mip_seam_jump_over_texel_jump"] < 0.05, name
        assert m["mip_seam_breaks"] < 0.05, name
    assert atlas["mip_seam_breaks"] > 0.5


# ------------------------------------------------------------- 6 end to end
def test_6_bare_mesh_writes_every_output(torus_run):
    out, results = torus_run
    for f in ("report.json", "report.csv", "report.html", "contact_sheet.png", "texturing_table.md",
              io.RUN_MANIFEST):
        assert (out / f).is_file(), f
    assert set(rows(results)) == {"shape_torus-xatlas", "shape_torus-cube", "shape_torus-polycube"}
    for c in results["configurations"]:
        assert set(c["metrics"]) == set(pages.METRIC_KEYS)
        assert c["shape"] == "shape_torus"
        for rel in c["images"].values():
            assert (out / rel).is_file(), rel
        folder = out / c["name"]
        for f in ("scene.xml", "render.png", "texel_density.exr", "texel_usage.exr", "seam_jump.exr",
                  "seam_jump_mip.exr"):
            assert (folder / f).is_file(), (c["name"], f)
    assert (out / "shape_torus-polycube" / "polycube.json").is_file()
    table = (out / "texturing_table.md").read_text()
    assert "| atlas (xatlas) | cube map | polycube map |" in table and "fails: " in table
    csv_text = (out / "report.csv").read_text()
    assert csv_text.count("\n") == 4 and "shared_texel_area" in csv_text


def test_6b_seam_jump_maps_show_the_atlas_seams(torus_run):
    out, _ = torus_run
    share = {}
    for name in ("shape_torus-xatlas", "shape_torus-polycube"):
        jumps = io.read_image(out / name / "seam_jump.exr")[..., 0]
        on = np.isfinite(jumps)
        share[name] = float((jumps[on] > 0.05).mean())
    assert share["shape_torus-xatlas"] > 0.02
    assert share["shape_torus-polycube"] < 0.25 * share["shape_torus-xatlas"]


def test_6b2_filter_parameters_reach_the_cube_map_only(tmp_path):
    """``-D seamless=false`` on a bare mesh: the cube map's seams come back (its
    negative control), the atlas (a bitmap, which has no such parameter) is measured
    as it is; ``--methods`` picks the views."""
    out = tmp_path / "out"
    assert main(["compare-texturing", str(MESHES / "sphere_8x16.ply"), "--out", str(out),
                 "--methods", "cube", "atlas", "--texels", "1536", "--samples", "4096", "--spp", "1",
                 "-D", "width=32", "-D", "height=24", "-D", "seamless=false"]) == 0
    r = rows(json.loads((out / "report.json").read_text()))
    assert set(r) == {"sphere_8x16-xatlas", "sphere_8x16-cube"}
    assert r["sphere_8x16-cube"]["metrics"]["seam_jump_over_texel_jump"] > 0.5
    assert r["sphere_8x16-xatlas"]["metrics"]["seam_jump_over_texel_jump"] > 0.5
    assert 'name="seamless"' not in (out / "sphere_8x16-xatlas" / "scene.xml").read_text()


def test_6c_seam_jump_map_is_the_excess_step():
    h, w = 4, 6
    points = np.stack([*np.meshgrid(np.arange(w), np.arange(h)), np.zeros((h, w))], -1).astype(float)
    content = np.repeat((0.1 * points[..., :1]), 3, axis=-1)              # a ramp along x
    mask = np.ones((h, w), dtype=bool)
    footprint = np.ones((h, w))
    assert np.nanmax(pages.seam_jump_map(content, content, points, footprint, mask)) == 0.0
    stepped = content.copy()
    stepped[:, 3:] += 0.2                                                 # a seam before column 3
    m = pages.seam_jump_map(stepped, content, points, footprint, mask)
    assert np.allclose(m[:, 2], np.linalg.norm([0.3] * 3) - np.linalg.norm([0.1] * 3))
    assert np.allclose(np.delete(m, 2, axis=1), 0.0)
    mask[0, 0] = False
    assert np.isnan(pages.seam_jump_map(stepped, content, points, footprint, mask)[0, 0])


# ------------------------------------------------------------- 7 mistakes
def _open_mesh(folder: Path) -> Path:
    """A unit cube with its +z side left out (vertex x * 4 + y * 2 + z)."""
    v = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], dtype=np.float32)
    f = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                  [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4]], dtype=np.uint32)
    return write_ply(folder / "open.ply", v, f)


@pytest.mark.parametrize("args, message", [
    (["OPEN"], "the mesh is not closed"),
    (["TORUS", "--methods", "atlas", "sphere"], "invalid choice: 'sphere'"),
    (["TORUS", "--texels", "100", "--cell", "0.2"], "too small for its polycube: 240 squares"),
    (["TORUS", "TORUS2", "--cell", "0.2", "0.3", "0.4"], "one per mesh (2), not 3"),
    (["SCENE", "--methods", "cube"], "apply to bare meshes"),
    (["SCENE", "TORUS"], "give one scene, or one or more meshes"),
    (["nothere.ply"], "no such mesh file"),
    (["TORUS", "TORUS2"], "the same file name"),
    (["TORUS", "--cell", "-1"], "--cell: must be a finite number > 0"),
    # cells that close the genus-2 shape's holes: no map without folds at that cell
    (["GENUS2", "--cell", "0.25", "--methods", "polycube"], "polycube map folds at cell (triangles that fold) 0.25"),
])
def test_7_user_mistakes_are_one_line(tmp_path, capsys, args, message):
    other = tmp_path / "copy"
    other.mkdir()
    (other / TORUS.name).write_bytes(TORUS.read_bytes())
    names = {"OPEN": str(_open_mesh(tmp_path)), "TORUS": str(TORUS), "TORUS2": str(other / TORUS.name),
             "SCENE": str(SCENE), "GENUS2": str(MESHES / "shape_double_torus.ply")}
    out = tmp_path / "o"
    assert main(["compare-texturing", *[names.get(a, a) for a in args], "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("mi-envmap: error: ") and message in err, err
    assert not out.exists()


# ------------------------------------------------------------------ 8 slow
@pytest.mark.slow
def test_8_bracket_and_genus_2(tmp_path):
    out = tmp_path / "out"
    results = main_results(out, [str(MESHES / "shape_bracket.ply"), str(MESHES / "shape_double_torus.ply"),
                                 "--texels", "16384", "--cell", "0.25", "0.2"])
    r = rows(results)
    for shape in ("shape_bracket", "shape_double_torus"):
        poly, cube, atlas = (r[f"{shape}-{m}"] for m in ("polycube", "cube", "xatlas"))
        assert poly["fold_overs"] == 0 and poly["metrics"]["wasted_texels"] == 0.0
        assert poly["metrics"]["shared_texel_area"] == 0.0 and poly["failure"] is None
        assert poly["metrics"]["seam_jump_over_texel_jump"] < 0.05
        assert poly["metrics"]["mip_seam_jump_over_texel_jump"] < 0.05
        # no seam point breaks, at level 0 or at the coarse level; seamless=false does
        assert poly["metrics"]["seam_breaks"] == 0.0 and poly["metrics"]["mip_seam_breaks"] == 0.0
        clamped = measure.seam_jumps(shape_of(out / f"{shape}-polycube" / "scene.xml", seamless="false",
                                              **TINY))
        assert breaks(clamped) > 0.9 * len(clamped["seam"])
        assert cube["metrics"]["shared_texel_area"] > 0.3 and cube["failure"]
        assert atlas["metrics"]["mip_seam_jump_over_texel_jump"] > 0.3
        assert atlas["metrics"]["wasted_texels"] > 0.1
