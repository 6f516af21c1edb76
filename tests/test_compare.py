"""What compare proves, end to end on tiny configurations: the files and the report; the
emitter-mode error falls with resolution; the sphere map's error gathers where the
lecture says; raster aliasing orders mipmap < bilinear < nearest; clear errors."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from mi_envmap import compare
from mi_envmap.cli import main
from mi_envmap.errors import InputError

ROOT = Path(__file__).resolve().parent.parent
MIRROR = str(ROOT / "scenes" / "mirror_sphere.xml")


def settings(tmp_path, **kw):
    base = dict(scene=MIRROR, out=str(tmp_path / "out"), source="builtin:test", res=8, spp=4,
                width=32, height=32, frames=2, direction_samples=20_000, params=("cube", "sphere"),
                modes=("emitter", "reflectmap"))
    base.update(kw)
    return compare.Settings(**base)


# 1. end to end ---------------------------------------------------------------------------
def test_1_compare_writes_renders_heatmaps_and_report(tmp_path):
    outcome = compare.run(settings(tmp_path))
    out = tmp_path / "out"
    report = json.loads((out / "report.json").read_text())
    assert {c["name"] for c in report["configurations"]} == {
        "cube-emitter", "sphere-emitter", "cube-reflectmap", "sphere-reflectmap"}
    for c in report["configurations"]:
        for key in ("rmse", "relmse", "smape", "psnr", "flip", "ciede2000_mean", "ciede2000_p95",
                    "ciede2000_max", "rmse@seam", "raster_aliasing", "flicker_excess", "error_flicker",
                    "direction_rmse"):
            assert key in c["metrics"], (c["name"], key)
        for rel in c["images"].values():
            assert (out / rel).is_file()
        # equal stored texel count: that of a cube of 8 x 8 per face, give or take rounding
        assert abs(c["texels"] - 6 * 8 * 8) <= 0.25 * 6 * 8 * 8
    assert set(report["versions"]) >= {"mitsuba", "drjit", "variant"}
    assert "rmse" in report["noise_floor"]
    for name in ("report.csv", "report.html", "contact_sheet.png", "reference.exr", "reference_seed2.exr"):
        assert (out / name).is_file()
    assert outcome.paths["report"] == out / "report.html"


def test_1b_dynamic_mode_captures_from_the_object(tmp_path):
    compare.run(settings(tmp_path, modes=("dynamic",), params=("cube",)))
    out = tmp_path / "out"
    assert list((out / "captures").glob("ball_cube_*.exr"))
    report = json.loads((out / "report.json").read_text())
    # a lone mirror: the captured map is the environment, so the error is that of the map
    assert report["configurations"][0]["metrics"]["rmse"] < 2 * report["noise_floor"]["rmse"] + 1.0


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
            errors[c["param"]].append(c["metrics"]["rmse"])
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
                                   width=96, height=96, res=64, spp=16))
    m = {c["param"]: c["metrics"] for c in outcome.results["configurations"]}
    concentration = {p: m[p]["seam_error_share"] / m[p]["seam_pixel_share"] for p in m}
    assert 0 < m["sphere"]["seam_pixel_share"] < 0.5
    # measured 2.7 for the sphere map, 0.4 for the cube map's edges
    assert concentration["sphere"] > 2.0, concentration
    assert concentration["sphere"] > 2.0 * concentration["cube"], concentration


# 4. aliasing ordering ------------------------------------------------------------------------
def test_4_raster_aliasing_orders_the_filters(tmp_path):
    figures = {}
    for filt in ("nearest", "bilinear", "mipmap"):
        out = tmp_path / filt
        outcome = compare.run(settings(tmp_path, out=str(out), filter=filt, params=("cube",),
                                       modes=("reflectmap",), res=64, width=48, height=48, spp=16))
        figures[filt] = outcome.results["configurations"][0]["metrics"]["raster_aliasing"]
    assert figures["mipmap"] < figures["bilinear"] < figures["nearest"], figures


# 5. mistakes -----------------------------------------------------------------------------------
def test_5_bad_input_is_one_clear_error(tmp_path, capsys):
    cases = [
        (["compare", str(tmp_path / "missing.xml"), "--out", str(tmp_path / "o1")], "no such scene file"),
        (["compare", MIRROR, "--out", str(tmp_path / "o2"), "--params", "mercator"], "invalid choice"),
        (["compare", MIRROR, "--out", str(tmp_path / "o3"), "--modes", "raytrace"], "invalid choice"),
        (["compare", MIRROR, "--out", str(tmp_path / "o4"), "--source", "builtin:moon"], "unknown builtin"),
    ]
    for argv, message in cases:
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert message in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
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
    blank, its metric table drawn, and its renders loaded through their relative links
    (the contact sheet's dark-sky pixels appear on the page)."""
    import subprocess

    import numpy as np
    from PIL import Image

    from test_report import _chromium

    browser = _chromium()
    if browser is None:
        pytest.skip("no chromium on PATH (`make test` installs it via scripts/ensure-chromium.sh)")
    compare.run(settings(tmp_path))
    out = tmp_path / "out"
    shot = tmp_path / "shot.png"
    cmd = [browser, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
           "--disable-background-networking", "--disable-component-update", "--disable-sync",
           "--hide-scrollbars", f"--user-data-dir={tmp_path / 'profile'}", f"--screenshot={shot}",
           "--window-size=1200,1600", (out / "report.html").as_uri()]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert shot.is_file(), proc.stderr[-2000:]
    with Image.open(shot) as im:
        px = np.asarray(im.convert("RGB")).astype(int)
    assert px.std() > 20, "the screenshot is blank"
    header = np.abs(px[:600] - np.array([0x24, 0x32, 0x4A])).sum(axis=2) < 20
    assert header.sum() > 2000, "no metric table drawn"
    # the renders reached the page: the light blue of builtin:test's sky (measured: 62,000
    # such pixels with the images, 1,000 - page chrome - with every PNG deleted)
    r, g, b = px[..., 0], px[..., 1], px[..., 2]
    sky = (b > 200) & (g > 140) & (r > 60) & (r < 200) & (g < b - 20)
    assert sky.sum() > 10_000, "no render image on the page"
