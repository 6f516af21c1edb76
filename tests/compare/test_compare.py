"""What compare proves, end to end on tiny configurations: the files, the report and its
table; K seed pairs with disjoint seeds; the pixels that see a sun; the unbiased
estimator recovers a known added error where the plain RMSE does not; rankings and
values agree across two disjoint seed sets; the emitter-mode error falls with
resolution; the sphere map's error gathers where the lecture says; raster aliasing
orders mipmap < bilinear < nearest; clear errors."""

from __future__ import annotations

import json
import math
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from mi_envmap import compare
from mi_envmap.measure.stats import student_t_quantile
from mi_envmap.cli import main
from mi_envmap.errors import InputError
from support import ROOT, screenshot

MIRROR = str(ROOT / "scenes" / "mirror_sphere.xml")
TINY = ["--res", "8", "--spp", "4", "--width", "32", "--height", "32", "--frames", "2",
        "--params", "cube", "sphere", "--modes", "emitter", "reflectmap"]


def settings(tmp_path, **kw):
    base = dict(scene=MIRROR, out=str(tmp_path / "out"), source="builtin:test", res=8, spp=4,
                width=32, height=32, frames=2, params=("cube", "sphere"), modes=("emitter", "reflectmap"))
    base.update(kw)
    return compare.Settings(**base)


def _is_interval(e):
    """An estimate as the results give it; an unbiased one with its signed estimate, its
    reading never below 0."""
    base = {"value", "low", "high", "kind", "unbiased", "verdict", "reason"}
    keys = base | {"signed", "below_noise"} if e.get("unbiased") else base
    ordered = float(e["low"]) <= float(e["value"]) <= float(e["high"])
    return set(e) == keys and ordered and e["verdict"] in ("resolved", "indistinguishable", "unresolved") \
        and (not e["unbiased"] or (float(e["low"]) >= 0.0 and e["below_noise"] == (e["signed"]["value"] <= 0.0)))


# 1. end to end, through the CLI -----------------------------------------------------------
def test_1_compare_writes_renders_heatmaps_report_and_a_table_of_100_columns(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["compare", MIRROR, "--out", str(out), "--source", "builtin:test", *TINY]) == 0
    printed = capsys.readouterr().out
    report = json.loads((out / "report.json").read_text())
    assert report["schema"] == "mi-envmap-report/2"
    stats = report["statistics"]
    assert stats["pairs"] == 4 and stats["method"] == "jackknife" and stats["level"] == 0.95
    assert not set(stats["seeds"]) & set(stats["floor_seeds"])
    # builtin:test's sun is seen in the mirror: a few pixels, all the others the rest
    regions = stats["regions"]
    assert 0 < regions["concentrated"]["pixels"] < 0.1 * 32 * 32
    assert regions["concentrated"]["pixels"] + regions["rest"]["pixels"] == 32 * 32
    assert {c["name"] for c in report["configurations"]} == {
        "cube-emitter", "sphere-emitter", "cube-reflectmap", "sphere-reflectmap"}
    for c in report["configurations"]:
        assert {"param", "mode", "filter", "resolution", "texels", "estimates", "direction"} <= set(c)
        for region in compare.REGIONS:
            for name in compare.IMAGE_FIGURES:
                assert _is_interval(c["estimates"][region][name]), (c["name"], region, name)
        total = c["estimates"]["total"]
        assert total["rmse"]["kind"] == "squared_bias" and total["rmse"]["unbiased"]
        assert total["relmse"]["kind"] == "relative_squared_bias" and total["relmse"]["unbiased"]
        assert total["flip"]["kind"] == "pair_mean" and not total["flip"]["unbiased"]
        assert _is_interval(total["raster_aliasing"]) and total["raster_aliasing"]["unbiased"]
        assert _is_interval(total["flicker_excess"]) and total["flicker_excess"]["kind"] == "pair_values"
        assert _is_interval(total["error_flicker"]) and total["error_flicker"]["kind"] == "squared_bias"
        assert _is_interval(c["estimates"]["seam"]["rmse"])
        # the direction-space error: the cones' part and the rest add up to the total
        d = c["direction"]
        assert d["total"]["squared_error"] == pytest.approx(
            d["concentrated"]["squared_error"] + d["rest"]["squared_error"], rel=1e-12)
        assert d["concentrated"]["squared_error"] > d["rest"]["squared_error"]  # a 2-degree sun at 200
        # the bake's own error, apart: its map against a converged bake, far below the total
        m = c["metrics"]
        assert 0 <= m["bake_error_rel"] < 0.3 * d["total"]["relative"] and 0 <= m["bake_error_share"] < 0.1
        for rel in c["images"].values():
            assert (out / rel).is_file()
        # equal stored texel count: that of a cube of 8 x 8 per face, give or take rounding
        assert abs(c["texels"] - 6 * 8 * 8) <= 0.25 * 6 * 8 * 8
    # the noise floor: truth against truth holds no bias; its plain RMSE is the noise
    floor = report["noise_floor"]["estimates"]["total"]
    assert floor["rmse"]["signed"]["low"] <= 0.0 <= floor["rmse"]["signed"]["high"]
    assert floor["rmse_plain"]["value"] > 0
    # a ranking per mode, region and headline metric, over that mode's configurations
    for mode in ("emitter", "reflectmap"):
        for region in compare.REGIONS:
            for name in compare.HEADLINE:
                r = report["rankings"][mode][region][name]
                assert sorted(m for g in r["groups"] for m in g["members"]) == [f"cube-{mode}", f"sphere-{mode}"]
    assert set(report["versions"]) >= {"mitsuba", "drjit", "variant"}
    header = (out / "report.csv").read_text().splitlines()[0].split(",")
    assert {"rmse", "rmse.low", "rmse.high", "flip@concentrated.high", "direction_rmse@rest",
            "bake_error_rel", "bake_error_share"} <= set(header)
    assert "bake_error_rel" in (out / "report.html").read_text()
    for name in ("report.html", "contact_sheet.png", "reference.exr", "concentrated_mask.png"):
        assert (out / name).is_file()
    # the table: its headline figures with intervals and ranks within 100 columns, uncut
    lines = printed.splitlines()
    assert max(len(line) for line in lines) <= 100
    table = "\n".join(lines[:lines.index(next(line for line in lines if line.startswith("K = 4")))])
    assert "…" not in table
    for word in ("rmse", "relmse", "flip", "ciede2000_mean", "noise floor", "cube-reflectmap", "["):
        assert word in table, word
    assert "emitter rmse: " in printed and "reflectmap flip: " in printed
    assert "bake error (map vs a converged bake of its grid)" in printed


def test_1b_dynamic_mode_captures_from_the_object_for_every_pair(tmp_path):
    outcome = compare.run(settings(tmp_path, modes=("dynamic",), params=("cube",)))
    out = tmp_path / "out"
    captures = sorted((out / "captures").glob("ball_cube_*.exr"))
    # one map per pair and frame angle (the first frame is the render's angle): 4 x 2
    assert len(captures) == 4 * 2
    from mi_envmap.io import read_map
    first, second = (read_map(str(p)).texels for p in captures[:2])
    assert not np.array_equal(first, second)   # independent captures
    report = json.loads((out / "report.json").read_text())
    assert report["statistics"]["capture_seeds"] == compare.pair_seeds(settings(tmp_path), "capture")
    assert outcome.results["configurations"][0]["name"] == "cube-dynamic"
    config = report["configurations"][0]
    assert config["direction"] is None
    # a lone mirror: the captured map is the environment, so the error is that of the map
    floor = report["noise_floor"]["estimates"]["total"]["rmse_plain"]["value"]
    assert config["estimates"]["total"]["rmse_plain"]["value"] < 2 * floor + 1.0


# 2. errors fall with resolution ------------------------------------------------------------
@pytest.mark.slow
def test_2_emitter_mode_error_falls_with_resolution(tmp_path):
    names = ("latlong", "sphere", "paraboloid", "cube", "octahedral", "equiarea")
    errors = {n: [] for n in names}
    for res in (8, 32, 128):
        out = tmp_path / f"r{res}"
        outcome = compare.run(settings(tmp_path, out=str(out), res=res, params=names, modes=("emitter",),
                                       spp=16, width=48, height=48))
        for c in outcome.results["configurations"]:
            errors[c["param"]].append(c["estimates"]["rest"]["rmse"]["value"])
        shutil.rmtree(out)
    for name, e in errors.items():
        assert e[0] > e[1] > e[2], (name, e)


# 3. the sphere map's error is where the lecture says ------------------------------------------
SKY_VIEW = """<scene version="3.0.0">
    <sensor type="perspective">
        <float name="fov" value="110"/>
        <transform name="to_world"><lookat origin="0, 0, 0" target="0, 0, -1" up="0, 1, 0"/></transform>
        <film type="hdrfilm"><integer name="width" value="96"/><integer name="height" value="96"/></film>
    </sensor>
    <emitter type="latlong_envmap">
        <string name="source" value="builtin:test"/><integer name="resolution" value="64"/>
    </emitter>
</scene>"""


def test_3_sphere_map_error_gathers_near_its_singular_direction(tmp_path):
    """A sphere-map environment seen by a wide camera that looks down -Z: the pixels whose
    direction lies near the map's singular direction (0, 0, -1), where one direction is
    smeared over the whole rim, carry a share of the error far above their share of the
    pixels; the cube map's error there is no larger than elsewhere. (Reflection-mapping a
    mirror ball seen from +Z would not show it: a sphere map is exactly what a mirror ball
    looks like from there, rim included.)"""
    scene = tmp_path / "sky.xml"
    scene.write_text(SKY_VIEW)
    outcome = compare.run(settings(tmp_path, scene=str(scene), params=("sphere", "cube"), modes=("emitter",),
                                   width=64, height=64, res=64, spp=4))
    m = {c["param"]: c["metrics"] for c in outcome.results["configurations"]}
    concentration = {p: m[p]["seam_error_share"] / m[p]["seam_pixel_share"] for p in m}
    assert 0 < m["sphere"]["seam_pixel_share"] < 0.5
    # measured 2.9 for the sphere map, 0.5 for the cube map's edges
    assert concentration["sphere"] > 2.0, concentration
    assert concentration["sphere"] > 2.0 * concentration["cube"], concentration


# 4. aliasing ordering ------------------------------------------------------------------------
def test_4_raster_aliasing_orders_the_filters(tmp_path):
    """Raster aliasing without the noise (the squared bias over the pairs of each pair's
    pixel-centre render minus its supersampled render), reflection-mapped from a cube map
    of 64 x 64 a face: mipmap < bilinear < nearest."""
    figures = {}
    for filt in ("nearest", "bilinear", "mipmap"):
        out = tmp_path / filt
        outcome = compare.run(settings(tmp_path, out=str(out), filter=filt, params=("cube",),
                                       modes=("reflectmap",), res=64, spp=8))
        figures[filt] = outcome.results["configurations"][0]["estimates"]["rest"]["raster_aliasing"]
    # away from the sun, whose few pixels 8 samples mostly miss, the intervals separate them
    # (the pixel-centre renders of every pair: all 8 samples through the centre)
    assert figures["mipmap"]["high"] < figures["bilinear"]["low"], figures
    assert figures["bilinear"]["high"] < figures["nearest"]["low"], figures


# 5. mistakes -----------------------------------------------------------------------------------
def test_5_bad_input_is_one_clear_error(tmp_path, capsys):
    cases = [
        (["compare", str(tmp_path / "missing.xml"), "--out", str(tmp_path / "o1")], "no such scene file"),
        (["compare", MIRROR, "--out", str(tmp_path / "o2"), "--params", "mercator"], "invalid choice"),
        (["compare", MIRROR, "--out", str(tmp_path / "o3"), "--modes", "raytrace"], "invalid choice"),
        (["compare", MIRROR, "--out", str(tmp_path / "o4"), "--source", "builtin:moon"], "unknown builtin"),
        (["compare", MIRROR, "--out", str(tmp_path / "o5"), "--seeds", "1"], "--seeds must lie in 4 .."),
        (["compare", MIRROR, "--out", str(tmp_path / "o6"), "--seeds", "3"], "at least 4 independent seed pairs"),
        (["compare", MIRROR, "--out", str(tmp_path / "o7"), "--seed", "-1"], "--seed must lie in 0 .."),
    ]
    for argv, message in cases:
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert message in err and "Traceback" not in err and len(err.strip().splitlines()) == 1, err
        assert not Path(argv[3]).exists()
    full = tmp_path / "full"
    full.mkdir()
    (full / "keep.txt").write_text("x")
    assert main(["compare", MIRROR, "--out", str(full)]) == 2
    assert "not empty" in capsys.readouterr().err
    assert (full / "keep.txt").read_text() == "x"


def test_5b_a_scene_without_a_shiny_object(tmp_path):
    scene = tmp_path / "matte.xml"
    scene.write_text(Path(MIRROR).read_text().replace(
        '<bsdf type="conductor">\n            <string name="material" value="none"/>\n        </bsdf>',
        '<bsdf type="diffuse"/>'))
    with pytest.raises(InputError, match="no reflective object"):
        compare.run(settings(tmp_path, scene=str(scene)))
    # nothing was written
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_6_the_compare_report_opens_in_headless_chromium(tmp_path):
    """The report.html of a real (tiny) comparison, rendered by headless Chromium: not
    blank, its tables drawn (the headline tables of each region, the direction-space
    table and the table of every figure: their dark headers), and its renders loaded
    through their relative links (the contact sheet's sky pixels appear on the page)."""

    compare.run(settings(tmp_path))
    out = tmp_path / "out"
    text = (out / "report.html").read_text()
    for words in ("Headline figures", "Rankings", "Direction space", "concentrated", "rest",
                  "~ truth", "jackknife"):
        assert words in text, words
    px = screenshot(out / "report.html", tmp_path, 1200, 3200)
    assert px.std() > 20, "the screenshot is blank"
    header = np.abs(px - np.array([0x24, 0x32, 0x4A])).sum(axis=2) < 20
    rows = np.flatnonzero(header.sum(axis=1) > 300)   # rows crossed by a table's header
    tables = 1 + np.count_nonzero(np.diff(rows) > 40)
    assert tables >= 5, f"{tables} table headers drawn (3 regions, direction space, every figure)"
    # the renders reached the page: the light blue of builtin:test's sky (measured: 62,000
    # such pixels with the images, 1,000 - page chrome - with every PNG deleted)
    r, g, b = px[..., 0], px[..., 1], px[..., 2]
    sky = (b > 200) & (g > 140) & (r > 60) & (r < 200) & (g < b - 20)
    assert sky.sum() > 10_000, "no render image on the page"


# 7. the pixels that see a sun ------------------------------------------------------------------
def test_7_the_concentrated_region_holds_the_suns_reflection(tmp_path):
    """On the mirror sphere under builtin:test, the mask from the sun's cone holds every
    pixel where a well-sampled ground truth is as bright as the sun's reflection (the sky
    and ground stay below 2), and at a texel budget of 64 a face little more (measured: 6
    pixels for 4); maps of 8 texels a face spread the sun over their far larger texels, and
    the mask grows with them; the same mask from a cone turned away holds none of the
    sun's pixels (the negative control)."""
    from mi_envmap.maps.sources import Cone

    c = compare.prepare(settings(tmp_path, width=48, height=48, res=64))
    scene = c.renderer.load(c.truth())
    truth = c.renderer.render(c.truth(), [7], spp=256)[0].mean(axis=-1)
    sunlit = truth > 2.0
    regions = compare.image_regions(c, scene)
    sun = regions["concentrated"]
    assert sunlit.sum() >= 2 and sun[sunlit].all()
    assert sun.sum() <= 2 * sunlit.sum() and np.array_equal(regions["rest"], ~sun)
    coarse = compare.image_regions(compare.prepare(settings(tmp_path, width=48, height=48, res=8)), scene)
    assert coarse["concentrated"][sun].all() and coarse["concentrated"].sum() > 4 * sun.sum()
    cone = c.cones[0]
    away = Cone((-cone.axis[0], cone.axis[1], -cone.axis[2]), cone.half_angle, cone.radiance)
    assert not compare.concentrated_mask(scene, [away], [0.0])[sunlit].any()


# 8. seeds ------------------------------------------------------------------------------------------
def test_8_seed_pairs_are_disjoint_across_roles_and_values_of_seed():
    seen = set()
    for seed in (0, 1, 7, compare.MAX_SEED):
        s = compare.Settings(scene="", out="", seed=seed, seeds=compare.SEED_BLOCK // 4)
        for role in ("pair", "capture", "floor"):
            seeds = compare.pair_seeds(s, role)
            assert len(seeds) == s.seeds and not seen & set(seeds), (seed, role)
            seen |= set(seeds)
    assert max(seen) < 2 ** 32
    with pytest.raises(InputError, match="--seeds must lie in"):
        compare.prepare(compare.Settings(scene=MIRROR, out="x", seeds=compare.SEED_BLOCK // 4 + 1))


# 9. the unbiased estimator recovers a known added error ---------------------------------------------
def test_9_a_known_added_error_is_recovered_where_the_plain_rmse_is_not(tmp_path, monkeypatch):
    """The configuration is the ground truth with its environment 10 % brighter (its
    ``scale``): with common random numbers each pair's difference is 0.1 g_k, the error
    without noise 0.1 mu per pixel (mu: the truth without noise, from a 4096-spp render).
    Over the pixels that do not see the sun, the unbiased RMSE's interval holds
    0.1 sqrt(mean mu^2); the plain RMSE, which also holds 0.1^2 times the noise variance
    of a 1-spp render, lies above it. (Over the few pixels of the sun, which 4 pairs of 1
    sample each mostly miss, no estimate from them can be trusted: that is why they are
    apart.)"""
    eps = 0.1

    def scaled(c, p, mode, angle=0.0, pair=0):
        truth = c.truth(angle)
        [scale] = [p for e in truth if e.tag == "emitter" for p in e if p.get("name") == "scale"]
        scale.set("value", repr(1.0 + eps))
        return truth

    monkeypatch.setattr(compare.stages, "configuration_scene", scaled)
    s = settings(tmp_path, params=("cube",), modes=("emitter",), spp=1, width=24, height=24)
    outcome = compare.run(s)
    c = compare.prepare(settings(tmp_path, out=str(tmp_path / "mu"), width=24, height=24))
    mu = c.renderer.render(c.truth(), [compare.SEED_BLOCK - 1], spp=4096)[0].astype(np.float64)
    rest = compare.image_regions(c, c.renderer.load(c.truth()))["rest"]
    target = eps * math.sqrt(np.square(mu[rest]).mean())
    e = outcome.results["configurations"][0]["estimates"]["rest"]
    assert e["rmse"]["low"] <= target <= e["rmse"]["high"], (target, e["rmse"])
    assert e["rmse_plain"]["low"] > target, (target, e["rmse_plain"])


# 10. answers that survive a change of seed ----------------------------------------------------------
def _sun_panorama(folder: Path) -> str:
    """builtin:sunsky baked into a 128-row lat-long EXR: a panorama with a sun, as a file."""
    from mi_envmap import io
    from mi_envmap.maps.envmap import bake, load_source

    path = folder / "sunsky_latlong.exr"
    io.write_map(path, "latlong", bake(load_source("builtin:sunsky"), "latlong", 128).texels)
    return str(path)


def _reversals(first: dict, second: dict) -> list[str]:
    """The pairs that one ranking orders strictly one way and the other the other way."""
    def order(r):
        ranked = [g["members"] for g in r["groups"] if not g["indistinguishable"]]
        return {(a, b) for i, g in enumerate(ranked) for a in g for h in ranked[i + 1:] for b in h}
    a, b = order(first), order(second)
    return [f"{x} < {y}" for x, y in a if (y, x) in b]


@pytest.mark.slow
@pytest.mark.parametrize("source", ["builtin:test", "panorama"])
def test_10_rankings_and_values_agree_across_disjoint_seed_sets(tmp_path, source):
    """Two disjoint seed sets (--seed 0 and --seed 1, 4 pairs each): no ranking orders two
    configurations one way in one set and the other way in the other, in any region; over
    the pixels without the sun every headline figure agrees between the sets within the
    interval of its difference (Bonferroni over the figures compared). Not vacuous: in
    that region the data do order the configurations (at least two ranked groups)."""
    spec = _sun_panorama(tmp_path) if source == "panorama" else source
    runs = [compare.run(settings(tmp_path, out=str(tmp_path / f"s{seed}"), source=spec, seed=seed, spp=8,
                                 params=("latlong", "cube", "sphere"), modes=("emitter",))).results
            for seed in (0, 1)]
    assert not set(runs[0]["statistics"]["seeds"]) & set(runs[1]["statistics"]["seeds"])
    assert runs[0]["statistics"]["regions"]["concentrated"]["pixels"] > 0
    for region in compare.REGIONS:
        for name in compare.HEADLINE:
            first, second = (r["rankings"]["emitter"][region][name] for r in runs)
            assert not _reversals(first, second), (region, name, first["text"], second["text"])
    # each 95 % interval is value +- t(0.975, K - 1) se over K = 4 pairs; the two sets' values
    # agree where their difference lies within its own interval, Bonferroni-corrected over
    # the comparisons made (plain overlap of 12 intervals fails by chance about once in 15)
    pairs = 4
    pairs_of_sets = [(a, b, name) for name in compare.HEADLINE for a, b in zip(*(r["configurations"] for r in runs))]
    q = student_t_quantile(0.975, pairs - 1)
    q_family = student_t_quantile(1.0 - 0.025 / len(pairs_of_sets), pairs - 1)
    for a, b, name in pairs_of_sets:
        ea, eb = a["estimates"]["rest"][name], b["estimates"]["rest"][name]
        se = math.hypot(ea["high"] - ea["low"], eb["high"] - eb["low"]) / (2.0 * q)
        assert abs(ea["value"] - eb["value"]) <= q_family * se, (a["name"], name, ea, eb)
        for r in runs:
            groups = r["rankings"]["emitter"]["rest"][name]["groups"]
            assert sum(not g["indistinguishable"] for g in groups) >= 2, (name, groups)


# 8. aliasing without the noise -----------------------------------------------------------------
DIFFUSE_BALL = '''    <shape type="sphere">
        <transform name="to_world"><scale value="0.5"/><translate x="1.2" y="-0.4"/></transform>
        <bsdf type="diffuse"/>
    </shape>
</scene>'''


def test_8_the_truths_aliasing_against_itself_is_zero_within_its_interval(tmp_path):
    """On a scene with a diffuse object (path-tracing noise in every pixel), the ground
    truth's raster-aliasing excess and error flicker (a second truth against the truth,
    cross-seed products) hold 0 within their intervals, in every region. Control: the plain mean over
    pairs of the squared difference of the same deviations, which keeps the noise (as the
    truth's 0.29 on the diffuse LEGO scene did), reads far above that interval's upper end."""
    from mi_envmap.measure import stats

    scene = tmp_path / "diffuse.xml"
    scene.write_text(Path(MIRROR).read_text().replace("</scene>", DIFFUSE_BALL))
    c = compare.prepare(settings(tmp_path, scene=str(scene), params=("cube",), modes=("reflectmap",),
                                 width=24, height=24))
    refs = compare.render_references(c)
    truth = compare.reference_results(c, refs)["ground_truth"]["estimates"]
    for region, figures in truth.items():
        if figures is None:
            continue
        names = ("raster_aliasing_excess", "error_flicker") if region == "total" else ("raster_aliasing_excess",)
        for name in names:
            signed = figures[name]["signed"]
            assert signed["low"] <= 0.0 <= signed["high"], (region, name, signed)
    rest = refs.regions["rest"]
    plain = stats.pair_mean(np.square((refs.floor_centres - refs.floor_images)
                                      - (refs.centres - refs.images)).mean(axis=-1), rest)
    assert plain.value > 10.0 * (truth["rest"]["raster_aliasing_excess"]["signed"]["high"])  # measured: 0.24, 0.0026


# 9. seam masks hold pixels that see the environment ----------------------------------------------
def test_9_seam_masks_hold_no_hidden_background(tmp_path):
    """With the integrator hiding the emitters (a black background), the emitter mode's seam
    mask of the cube map holds only mirror pixels; control: the scene as it is (the
    environment seen) puts background pixels near the cube's edges into it."""
    # looking along a cube edge (between -X and -Z), so the background lies near a seam
    diagonal = Path(MIRROR).read_text().replace('origin="0, 0.6, 6"', 'origin="4.2, 0.4, 4.2"')
    seen, hidden = tmp_path / "seen.xml", tmp_path / "hidden.xml"
    seen.write_text(diagonal)
    hidden.write_text(diagonal.replace('<integer name="max_depth" value="8"/>',
                                       '<integer name="max_depth" value="8"/><boolean name="hide_emitters" value="true"/>'))
    share = {}
    for name, path in (("hidden", hidden), ("seen", seen)):
        c = compare.prepare(settings(tmp_path, scene=str(path), out=str(tmp_path / name), params=("cube",),
                                     modes=("emitter",), width=48, height=48))
        scene = c.renderer.load(c.truth())
        _, shiny, background = compare.environment_directions(scene)
        angles = {"cube": math.sqrt(4 * math.pi / (6 * 8 * 8))}
        mask = compare.seam_masks(scene, ("cube",), angles, compare.emitters_visible(c.root))["cube"]
        assert mask.any() and not (mask & ~shiny & ~background).any()
        share[name] = (mask & background).sum()
    assert share["hidden"] == 0 and share["seen"] > 0


# 11. the scene as written ---------------------------------------------------------------------------
#: The environments of :func:`_turned_scene`, each scaled by $scale and turned by $angle about
#: +Y then tilted 12 degrees about X, in a file of their own that the scene includes.
_ENVIRONMENTS = {
    "envmap": '<emitter type="envmap" id="sky"><string name="filename" value="sky.hdr"/>{frame}'
              '<float name="scale" value="$scale"/></emitter>',
    "analytic": '<emitter type="analytic_envmap" id="sky"><string name="source" value="builtin:test"/>'
                '<integer name="resolution" value="64"/>{frame}<float name="scale" value="$scale"/></emitter>',
    # an equal-area map in pbrt-v4's frame (+Z up): the convention goes into the frame
    "pbrt": '<emitter type="equiarea_envmap" id="sky"><string name="filename" value="sky_equiarea.exr"/>'
            '<string name="convention" value="pbrt"/>{frame}<float name="scale" value="$scale"/></emitter>',
    # sunsky: +Z up, turned to +Y first; the sun (world space) 35 degrees up
    "sunsky": '<emitter type="sunsky" id="sky"><vector name="sun_direction" x="0.45" y="0.57" z="-0.69"/>'
              '<float name="turbidity" value="4"/><float name="sun_scale" value="$scale"/>'
              '<float name="sky_scale" value="$scale"/>{frame}</emitter>',
}
_FRAME = ('<transform name="to_world">{zenith}<rotate y="1" angle="$angle"/><rotate x="1" angle="12"/>'
          '</transform>')


def _sky_file(folder: Path) -> Path:
    """A 64 x 32 lat-long Radiance .hdr: a sky gradient over a dark ground, a sun of 2 x 2 texels;
    beside it the same baked into a 32 x 32 equal-area map (its header says so)."""
    import mitsuba as mi
    y = np.linspace(1.0, -1.0, 32)[:, None, None] * np.ones((32, 64, 1))
    sky = np.where(y > 0, np.array([0.4, 0.6, 1.0]) * (0.5 + y), np.array([0.2, 0.15, 0.1]))
    sky[8:10, 40:42] = 50.0
    path = folder / "sky.hdr"
    mi.Bitmap(sky.astype(np.float32)).write(str(path))
    from mi_envmap import io
    from mi_envmap.maps.envmap import bake, load_source
    io.write_map(folder / "sky_equiarea.exr", "equiarea", bake(load_source(str(path)), "equiarea", 32).texels)
    return path


def _turned_scene(folder: Path, kind: str, frame: str | None = None, floor: bool = True, **extra) -> Path:
    """A mirror ball over a diffuse floor (a referenced BSDF; none without ``floor``) under
    environment ``kind`` (:data:`_ENVIRONMENTS`), 24 x 24 pixels at 8 spp; ``extra`` are more
    ``<default>``s."""
    _sky_file(folder)
    zenith = '<rotate x="1" angle="-90"/>' if kind == "sunsky" else ""
    frame = _FRAME.format(zenith=zenith) if frame is None else frame
    (folder / "environment.xml").write_text(
        f'<scene version="3.0.0">{_ENVIRONMENTS[kind].format(frame=frame)}</scene>')
    defaults = {"scale": "0.5", "angle": "20", **extra}
    path = folder / f"turned_{kind}.xml"
    path.write_text(f"""<scene version="3.0.0">
    {''.join(f'<default name="{k}" value="{v}"/>' for k, v in defaults.items())}
    <integrator type="path"><integer name="max_depth" value="4"/></integrator>
    <sensor type="perspective">
        <float name="fov" value="40"/>
        <transform name="to_world"><lookat origin="0, 1.2, 5" target="0, 0, 0" up="0, 1, 0"/></transform>
        <sampler type="independent"><integer name="sample_count" value="8"/></sampler>
        <film type="hdrfilm"><integer name="width" value="24"/><integer name="height" value="24"/>
            <rfilter type="box"/></film>
    </sensor>
    <include filename="environment.xml"/>
    <bsdf type="diffuse" id="floor_bsdf"><rgb name="reflectance" value="0.5"/></bsdf>
    <shape type="sphere" id="ball"><bsdf type="conductor"><string name="material" value="none"/></bsdf></shape>
    {_FLOOR if floor else ""}
</scene>""")
    return path


_FLOOR = """<shape type="rectangle">
        <transform name="to_world"><scale value="4"/><rotate x="1" angle="-90"/><translate y="-1"/></transform>
        <ref id="floor_bsdf"/>
    </shape>"""


def _as_written(path: Path, seed: int) -> np.ndarray:
    """The scene rendered as ``mi-envmap render`` renders it."""
    import mitsuba as mi
    import mi_envmap
    return np.array(mi.render(mi_envmap.load_file(path), seed=seed), dtype=np.float64)[..., :3]


@pytest.mark.parametrize("kind", list(_ENVIRONMENTS))
def test_11_the_ground_truth_is_the_scene_as_written(tmp_path, kind):
    """A scene whose environment (in an included file, with an id) is scaled by 0.5 and
    turned 20 degrees about Y and 12 about X, through ``$`` parameters: compare's ground
    truth renders what the scene renders, pixel for pixel with the same seed (the same
    emitter, its frame written as one matrix; a pbrt-frame map's convention in it); the
    controls, the environment as compare wrote it before (frame and scale dropped), with
    its scale only, and the pbrt map's frame without its convention, do not."""
    path = _turned_scene(tmp_path, kind)
    c = compare.prepare(compare.Settings(scene=str(path), out=str(tmp_path / "out"), spp=8, params=("cube",),
                                         modes=("emitter",)))
    seed = compare.pair_seeds(c.settings)[0]
    written = _as_written(path, seed)
    truth = c.renderer.render(c.truth(), [seed])[0].astype(np.float64)
    assert written.mean() > 0 and np.isfinite(truth).all()
    close = np.abs(truth - written) <= 1e-3 * np.abs(written) + 1e-6
    assert truth.mean() == pytest.approx(written.mean(), rel=1e-4) and close.mean() > 0.99, \
        (truth.mean(), written.mean(), close.mean())
    controls = [compare.SceneEnvironment(), compare.SceneEnvironment(scale=c.environment.scale)]
    if kind == "pbrt":  # the map's to_world without its convention
        [env] = [e for e in c.root if e.tag == "emitter"]
        env.remove(next(p for p in env if p.get("name") == "convention"))
        controls.append(compare.scene_environment(c.root, str(path)))
    for control in controls:
        dropped = compare.replace_environment(c.root, compare.ground_truth_environment(c.spec, control), control)
        old = c.renderer.render(dropped, [seed])[0].astype(np.float64)
        assert np.abs(old - written).mean() > 0.05 * written.mean(), (kind, control)


def _to_world(scene) -> np.ndarray:
    import mitsuba as mi
    return np.array(mi.traverse(scene.environment())["to_world"].matrix, dtype=np.float64).reshape(4, 4)[:3, :3]


def test_11b_flicker_frames_turn_the_environment_about_the_worlds_up_axis(tmp_path):
    """A flicker frame turns the scene's environment by its angle about world +Y after the
    scene's own to_world (R_y(a) T), the same turn whatever the map's tilt; the control, a
    turn in the map's frame (T R_y(a)), is another frame."""
    import mi_envmap
    path = _turned_scene(tmp_path, "envmap")
    c = compare.prepare(compare.Settings(scene=str(path), out=str(tmp_path / "out"), params=("cube",),
                                         modes=("emitter",)))
    written = _to_world(mi_envmap.load_file(path))
    a = math.radians(30.0)
    turn = np.array([[math.cos(a), 0, math.sin(a)], [0, 1, 0], [-math.sin(a), 0, math.cos(a)]])
    frame = _to_world(c.renderer.load(c.truth(30.0)))
    np.testing.assert_allclose(frame, turn @ written, atol=1e-5)
    assert np.abs(frame - written @ turn).max() > 0.05


def test_11c_every_configuration_keeps_the_frame_and_scale(tmp_path):
    """The emitter and reflectmap configurations (a cube map of 16 texels a face) render the
    turned, scaled scene within a few per cent of its ground truth (the ball alone, which
    reflection mapping gets right but for its map); the same configurations with the frame
    and scale dropped are off by far more (the scale alone halves them)."""
    path = _turned_scene(tmp_path, "envmap", floor=False)
    c = compare.prepare(compare.Settings(scene=str(path), out=str(tmp_path / "out"), spp=8, res=16,
                                         params=("cube",), modes=("emitter", "reflectmap")))
    seeds = compare.pair_seeds(c.settings)[:2]
    truth = c.renderer.render(c.truth(), seeds).mean()
    dropped = replace(c, environment=compare.SceneEnvironment())
    for mode in ("emitter", "reflectmap"):
        kept = c.renderer.render(compare.configuration_scene(c, "cube", mode), seeds).mean()
        old = c.renderer.render(compare.configuration_scene(dropped, "cube", mode), seeds).mean()
        assert kept == pytest.approx(truth, rel=0.05), (mode, kept, truth)
        assert abs(old - truth) > 0.2 * truth, (mode, old, truth)


@pytest.mark.parametrize("kind", list(_ENVIRONMENTS))
def test_11f_a_turned_frame_renders_what_its_scene_loaded_renders(tmp_path, kind):
    """A flicker frame, an XML that differs from the kept scene's only in its environment's
    to_world, turns the kept scene through mi.traverse (the same scene object; sunsky, whose
    sun direction turns with it, loads again): the truth and a cube configuration at 10 and
    25 degrees render what the same XML loaded anew renders, with the same seed and the
    frames' spp (equal for our emitters, but for the float32 rounding of a bake from a map
    file done again; for Mitsuba's envmap, whose loaded frame is a literal of the kernel and the turned one an opaque value, as close as test 11's scene as
    written: float32 rounding, and the odd path it sends another way). Control:
    the unturned scene renders otherwise."""
    from mi_envmap.compare.renders import Renderer
    path = _turned_scene(tmp_path, kind)
    c = compare.prepare(compare.Settings(scene=str(path), out=str(tmp_path / "out"), spp=8, res=8,
                                         params=("cube",), modes=("emitter",)))
    seed = compare.pair_seeds(c.settings)[0]
    for name, make in (("truth", c.truth), ("cube", lambda a: compare.configuration_scene(c, "cube", "emitter", a))):
        kept = c.renderer.load(make(0.0))
        unturned = c.renderer.render(make(0.0), [seed], spp=4)[0]
        for angle in (10.0, 25.0):
            turned = c.renderer.render(make(angle), [seed], spp=4)[0]
            assert (c.renderer.load(make(angle)) is kept) == (kind != "sunsky" or name != "truth"), (name, angle)
            fresh = Renderer(str(path), c.settings)
            loaded = fresh.render(make(angle), [seed], spp=4)[0]
            fresh.release()
            kept = c.renderer.load(make(angle))
            if name == "cube" and kind in ("envmap", "pbrt"):
                # baked again from the map file: the bake's float64 atomic sums add in an order
                # that varies, and a texel may round to another float32 (7e-7 relative seen)
                np.testing.assert_allclose(turned, loaded, rtol=2e-6, atol=0, err_msg=f"{name} at {angle}")
            elif name != "truth" or kind in ("analytic", "pbrt"):
                np.testing.assert_array_equal(turned, loaded, err_msg=f"{name} at {angle}")
            else:  # as test 11: a path that rounding sends another way is another sample
                close = np.abs(turned - loaded) <= 1e-3 * np.abs(loaded) + 1e-6
                assert close.mean() > 0.99 and turned.mean() == pytest.approx(loaded.mean(), rel=1e-4), angle
            assert np.abs(unturned - loaded).max() > 1e-3 * loaded.max(), (name, angle)
    c.renderer.release()
    c.folder.release()


@pytest.mark.parametrize("kind, frame, extra, message", [
    ("envmap", '<float name="sampling_weight" value="2"/>', {}, "cannot carry the envmap environment's "
     "'sampling_weight' over"),
    ("envmap", '<transform name="to_world"><scale value="2"/></transform>', {}, "is not a rotation"),
    ("envmap", '<transform name="to_world"><rotate y="1" angle="$turn"/></transform>', {},
     "environment's transform 'to_world'"),
    ("sunsky", '<float name="hour" value="10"/>', {}, "has its 'hour'"),
])
def test_11d_what_compare_cannot_carry_over_is_one_line_and_exit_2(tmp_path, capsys, kind, frame, extra, message):
    path = _turned_scene(tmp_path, kind, frame, **extra)
    if kind == "sunsky":  # sun_direction and hour together: Mitsuba refuses them; hour alone
        text = (tmp_path / "environment.xml").read_text()
        (tmp_path / "environment.xml").write_text(text.replace(
            '<vector name="sun_direction" x="0.45" y="0.57" z="-0.69"/>', ""))
    assert main(["compare", str(path), "--out", str(tmp_path / "out"), *TINY]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "out").exists()


def test_11e_bad_environments_in_scenes_are_one_line_and_exit_2(tmp_path, capsys):
    """An emitter type compare does not know (Mitsuba's timed_sunsky), a missing .hdr, sunsky
    scales it cannot make one, two environments, a square sphere map whose file does not
    say it is one (which ``sphere_envmap`` reads, and compare's sources would not), an
    ``<include>`` of a missing file: one line each, exit 2, nothing written."""
    import mitsuba as mi
    path = _turned_scene(tmp_path, "envmap")
    mi.Bitmap(np.ones((32, 32, 3), dtype=np.float32)).write(str(tmp_path / "ball.hdr"))
    text = path.read_text()
    env = (tmp_path / "environment.xml").read_text()
    cases = [
        (text.replace('<include filename="environment.xml"/>', '<emitter type="timed_sunsky"/>'),
         env, "does not know the emitter type 'timed_sunsky'"),
        (text, env.replace("sky.hdr", "missing.hdr"), "missing.hdr: no such map file"),
        (text, _ENVIRONMENTS["sunsky"].format(frame="").replace('name="sky_scale" value="$scale"',
                                                                'name="sky_scale" value="1"'),
         "sun_scale 0.5 and sky_scale 1 differ"),
        (text.replace("<include", '<emitter type="constant"/><include'), env, "2 environment emitters"),
        (text, '<emitter type="sphere_envmap"><string name="filename" value="ball.hdr"/></emitter>',
         "compare reads the environment's map by its header or size alone"),
        (text.replace('"environment.xml"', '"nowhere.xml"'), env, "nowhere.xml does not exist"),
    ]
    for k, (scene_text, env_text, message) in enumerate(cases):
        path.write_text(scene_text)
        (tmp_path / "environment.xml").write_text(f'<scene version="3.0.0">{env_text}</scene>'
                                                  if not env_text.startswith("<scene") else env_text)
        out = tmp_path / f"out{k}"
        assert main(["compare", str(path), "--out", str(out), *TINY]) == 2
        err = capsys.readouterr().err
        assert message in err and "Traceback" not in err and len(err.strip().splitlines()) == 1, (message, err)
        assert not out.exists()


def test_11f_a_constant_environment_is_replaced_in_place_under_its_id(tmp_path):
    """A ``constant`` environment (no frame, no scale) with ``--source``: the ground truth's and
    a configuration's emitter take its place in the file and its id, in the world's frame."""
    path = _turned_scene(tmp_path, "envmap")
    (tmp_path / "environment.xml").write_text(
        '<scene version="3.0.0"><emitter type="constant" id="sky"><rgb name="radiance" value="0.5"/>'
        '</emitter></scene>')
    c = compare.prepare(compare.Settings(scene=str(path), out=str(tmp_path / "out"), source="builtin:test",
                                         params=("cube",), modes=("emitter",)))
    assert c.environment.kind == "constant" and c.environment.scale == 1.0
    np.testing.assert_array_equal(c.environment.frame, np.eye(3))
    place = [e.tag for e in c.root].index("emitter")
    for root in (c.truth(), compare.configuration_scene(c, "cube", "emitter")):
        emitters = [e for e in root if e.tag == "emitter"]
        assert len(emitters) == 1 and emitters[0].get("id") == "sky" and list(root).index(emitters[0]) == place
        assert emitters[0].get("type") in ("analytic_envmap", "cube_envmap")


def test_11g_a_source_under_a_sunsky_takes_the_skys_frame_and_scale(tmp_path):
    """``--source`` under a sunsky: the source's +Y goes where the sunsky's zenith (+Z of its
    frame) goes. The scene's sunsky turns +Z to +Y (rotate x -90), then 20 degrees about Y and
    12 about X: the source's frame is R_x(12) R_y(20), its scale the sky's 0.5; the control,
    the sunsky's to_world itself (without the zenith's turn), is another frame."""
    path = _turned_scene(tmp_path, "sunsky")
    c = compare.prepare(compare.Settings(scene=str(path), out=str(tmp_path / "out"), source="builtin:test",
                                         params=("cube",), modes=("emitter",)))
    y, x = math.radians(20.0), math.radians(12.0)
    r_y = np.array([[math.cos(y), 0, math.sin(y)], [0, 1, 0], [-math.sin(y), 0, math.cos(y)]])
    r_x = np.array([[1, 0, 0], [0, math.cos(x), -math.sin(x)], [0, math.sin(x), math.cos(x)]])
    np.testing.assert_allclose(c.environment.frame, r_x @ r_y, atol=1e-6)
    assert c.environment.scale == 0.5 and c.spec == "builtin:test"
    to_world = r_x @ r_y @ np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0]])
    assert np.abs(to_world - c.environment.frame).max() > 0.5
