"""Tests of mi_envmap.report: the files written, report.json's schema, report.csv's
columns, report.html's content and links, atomic writing under a failure, the contact
sheet and the terminal table; and (slow) report.html opened in headless Chromium."""

from __future__ import annotations

import csv
import io
import json
import math
import os
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

from mi_envmap import report as R
from mi_envmap.errors import InputError
from mi_envmap.io import write_image

METRIC_NAMES = ["rmse", "relmse", "smape", "psnr", "flip", "ciede2000_mean",
                "ciede2000_p95", "ciede2000_max"]


def _png(path: Path, colour, size=(48, 64)) -> None:
    img = np.zeros(size + (3,))
    img[...] = colour
    img[size[0] // 3: 2 * size[0] // 3, size[1] // 3: 2 * size[1] // 3] = 0.05
    write_image(path, img)


@pytest.fixture
def results(tmp_path):
    """A results structure of three configurations, its images written in tmp_path."""
    _png(tmp_path / "reference.png", (1.0, 0.0, 0.0))
    configs = []
    for i, (param, colour) in enumerate([("latlong", (0.0, 1.0, 0.0)),
                                         ("cube", (0.0, 0.0, 1.0)),
                                         ("sphere", (1.0, 1.0, 0.0))]):
        _png(tmp_path / param / "render.png", colour)
        _png(tmp_path / param / "abs_error.png", (0.2, 0.2, 0.2))
        metrics = {n: 0.01 * (i + 1) * (k + 1) for k, n in enumerate(METRIC_NAMES)}
        metrics["psnr"] = 40.0 - 5 * i
        metrics["rmse@seam"] = 0.1 * (i + 1)
        metrics["raster_aliasing"] = 0.003 * (i + 1)
        metrics["custom_figure"] = 7.0
        configs.append({"name": f"{param}-emitter", "param": param, "mode": "emitter",
                        "res": 64, "filter": "bilinear", "metrics": metrics,
                        "images": {"render": f"{param}/render.png",
                                   "abs error": f"{param}/abs_error.png"}})
    configs[0]["metrics"]["rmse"] = 0.0005           # below the noise floor
    configs[2]["metrics"]["ciede2000_max"] = float("inf")
    configs[2]["metrics"]["flip"] = float("nan")
    res = {
        "settings": {"scene": "scenes/mirror_sphere.xml", "spp": 64, "seed": 0,
                     "params": ["latlong", "cube", "sphere"]},
        "versions": {"mitsuba": "3.9.0", "drjit": "1.5.0", "variant": "llvm_ad_rgb"},
        "timings": {"reference": 1.25, "total": 3.5},
        "noise_floor": {"rmse": 0.001, "relmse": 0.002, "psnr": 45.0, "rmse@seam": 0.004},
        "ground_truth": {"metrics": {"raster_aliasing": 0.002},
                         "images": {"render": "reference.png"}},
        "configurations": configs,
    }
    return res


class _Links(HTMLParser):
    def __init__(self):
        super().__init__()
        self.imgs, self.tags, self.scripts, self.hrefs = [], [], 0, []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        self.tags.append(tag)
        if tag == "img":
            self.imgs.append(a.get("src"))
        if tag == "script":
            self.scripts += 1
        if "href" in a:
            self.hrefs.append(a["href"])


# 1. write_report writes the three report files and the contact sheet, and says where.
def test_1_files_written(results, tmp_path):
    written = R.write_report(results, tmp_path)
    assert set(written) == {"json", "csv", "html", "contact_sheet"}
    for name in R.REPORT_FILES + (R.CONTACT_SHEET,):
        assert (tmp_path / name).is_file() and (tmp_path / name).stat().st_size > 0
    assert written["html"] == tmp_path / "report.html"
    assert not list(tmp_path.glob(".*tmp*"))
    # without images to show there is no contact sheet
    bare = dict(results, ground_truth=None,
                configurations=[dict(c, images={}) for c in results["configurations"]])
    out = tmp_path / "bare"
    assert set(R.write_report(bare, out)) == {"json", "csv", "html"}


# 2. report.json: strict JSON with the schema tag, every setting, the versions, the
#    timings, each configuration's metrics and images, and the metric descriptions.
def test_2_json_schema(results, tmp_path):
    R.write_report(results, tmp_path)

    def no_constants(name):
        raise AssertionError(f"non-strict JSON constant {name}")

    doc = json.loads((tmp_path / "report.json").read_text(), parse_constant=no_constants)
    assert doc["schema"] == R.SCHEMA == "mi-envmap-report/1"
    assert doc["settings"] == results["settings"]
    assert doc["versions"] == results["versions"]
    assert doc["timings"] == results["timings"]
    assert doc["contact_sheet"] == "contact_sheet.png"
    assert [c["name"] for c in doc["configurations"]] == ["latlong-emitter", "cube-emitter",
                                                          "sphere-emitter"]
    sphere = doc["configurations"][2]
    assert sphere["metrics"]["ciede2000_max"] == "inf" and sphere["metrics"]["flip"] == "nan"
    assert float(sphere["metrics"]["ciede2000_max"]) == math.inf
    assert sphere["metrics"]["rmse"] == results["configurations"][2]["metrics"]["rmse"]
    assert sphere["images"] == {"render": "sphere/render.png", "abs error": "sphere/abs_error.png"}
    info = doc["metric_info"]
    assert set(info) == set(R.metric_columns(results))
    assert info["psnr"] == {"description": info["psnr"]["description"], "unit": "dB",
                            "better": "higher"}
    assert info["rmse@seam"]["unit"] == "image units" and "seam" in info["rmse@seam"]["description"]
    assert info["raster_aliasing"]["unit"] == "image units"
    assert info["custom_figure"] == {"description": "", "unit": "", "better": "lower"}
    # the document read back is a valid results structure again
    R.validate_results(doc, tmp_path)


# 3. report.csv: one row per configuration, name, the configuration fields, then one
#    column per metric in registry order; values read back exactly.
def test_3_csv_columns(results, tmp_path):
    R.write_report(results, tmp_path)
    rows = list(csv.reader(io.StringIO((tmp_path / "report.csv").read_text())))
    header, body = rows[0], rows[1:]
    assert header == (["name", "param", "mode", "res", "filter"] + ["rmse", "rmse@seam"]
                      + METRIC_NAMES[1:] + ["raster_aliasing", "custom_figure"])
    assert [r[0] for r in body] == [c["name"] for c in results["configurations"]]
    for row, c in zip(body, results["configurations"]):
        values = dict(zip(header, row))
        assert values["param"] == c["param"] and values["res"] == "64"
        for m, v in c["metrics"].items():
            got = float(values[m])
            assert (math.isnan(got) and math.isnan(v)) or got == v, m


# 4. report.html: one page, no scripts, no external links; the metric table with every
#    metric, every configuration, the noise floor next to the errors (and the values
#    not above it marked); every image as a relative link that resolves.
def test_4_html_content(results, tmp_path):
    R.write_report(results, tmp_path)
    text = (tmp_path / "report.html").read_text()
    parser = _Links()
    parser.feed(text)
    assert parser.scripts == 0 and "<link" not in text and "http" not in text
    assert parser.tags.count("table") >= 1
    for m in R.metric_columns(results):
        assert f">{m}<" in text, m
    for c in results["configurations"]:
        assert f">{c['name']}<" in text
    assert "noise floor" in text and "floor 0.001<" in text and "floor 45<" in text
    assert text.count("class='noise'") == 1      # latlong's rmse 0.0005 <= 0.001
    assert "ground truth" in text and ">0.002<" in text
    assert "∞" in text and "nan" in text
    expected = {"reference.png", "contact_sheet.png"} | {
        p for c in results["configurations"] for p in c["images"].values()}
    assert set(parser.imgs) == expected
    for src in parser.imgs:
        assert not os.path.isabs(src) and (tmp_path / src).is_file()
    for v in ("3.9.0", "1.5.0", "llvm_ad_rgb", "scenes/mirror_sphere.xml", "1.25"):
        assert v in text


# 5. A failure while writing (here the contact sheet, half drawn) leaves the report as
#    it was: the old files untouched, no new ones, no temporary files; an interrupt too.
@pytest.mark.parametrize("failure", [RuntimeError("disk full"), KeyboardInterrupt()])
def test_5_atomic_under_failure(results, tmp_path, monkeypatch, failure):
    old = {name: f"old {name}\n" for name in R.REPORT_FILES}
    for name, content in old.items():
        (tmp_path / name).write_text(content)

    def broken(paths, labels, target, columns, title):
        Path(target).write_bytes(b"\x89PNG half")
        raise failure

    monkeypatch.setattr(R, "_draw_contact_sheet", broken)
    with pytest.raises(type(failure)):
        R.write_report(results, tmp_path)
    for name, content in old.items():
        assert (tmp_path / name).read_text() == content
    assert not (tmp_path / R.CONTACT_SHEET).exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]

    # a failure in the last file written: none of the others is replaced either
    monkeypatch.undo()
    real = R._text_writer

    def failing_writer(text):
        if text.startswith("<!DOCTYPE html>"):
            def write(tmp):
                Path(tmp).write_text(text[:100])
                raise OSError("no space left on device")
            return write
        return real(text)

    monkeypatch.setattr(R, "_text_writer", failing_writer)
    with pytest.raises(OSError, match="no space"):
        R.write_report(results, tmp_path)
    for name, content in old.items():
        assert (tmp_path / name).read_text() == content
    assert not (tmp_path / R.CONTACT_SHEET).exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


# 6. A malformed results structure is refused before anything is written.
@pytest.mark.parametrize("break_it, message", [
    (lambda r: r.pop("versions"), "'versions' must be a dict"),
    (lambda r: r["versions"].pop("variant"), r"versions\['variant'\]"),
    (lambda r: r["timings"].update(total="long"), r"timings\['total'\]"),
    (lambda r: r["configurations"][1].update(name="latlong-emitter"), "two configurations"),
    (lambda r: r["configurations"][0]["metrics"].update(rmse="big"), r"\['rmse'\]"),
    (lambda r: r["configurations"][0]["images"].update(x="/abs/x.png"), "relative"),
    (lambda r: r["configurations"][0]["images"].update(x="../x.png"), "relative"),
    (lambda r: r["configurations"][0]["images"].update(x="missing.png"), "does not exist"),
    (lambda r: r["configurations"][0].update(extra=[1, 2]), "must be a scalar"),
])
def test_6_validation(results, tmp_path, break_it, message):
    break_it(results)
    with pytest.raises(InputError, match=message):
        R.write_report(results, tmp_path)
    assert not any((tmp_path / n).exists() for n in R.REPORT_FILES + (R.CONTACT_SHEET,))


# 7. The contact sheet: a grid of the images with their titles.
def test_7_contact_sheet(results, tmp_path):
    from PIL import Image

    paths = [tmp_path / "reference.png"] + [tmp_path / c["images"]["render"]
                                            for c in results["configurations"]]
    out = R.contact_sheet(paths, ["a", "b", "c", "d"], tmp_path / "sheet" / "s.png", columns=2)
    with Image.open(out) as im:
        w, h = im.size
        pixels = np.asarray(im.convert("RGB")).astype(int)
    assert w >= 2 * 64 and h >= 2 * 48 and abs(w - h) < 0.2 * w       # 2 x 2 grid
    # the images are there: red, green, blue and yellow pixels
    for colour in ([255, 0, 0], [0, 255, 0], [0, 0, 255], [255, 255, 0]):
        assert (np.abs(pixels - colour).sum(axis=2) < 30).sum() > 100, colour
    with pytest.raises(InputError, match="labels"):
        R.contact_sheet(paths, ["a"], tmp_path / "x.png")
    with pytest.raises(InputError, match="does not exist"):
        R.contact_sheet([tmp_path / "nope.png"], ["a"], tmp_path / "x.png")


# 8. The terminal table: every configuration and metric, the floor and ground truth rows.
def test_8_print_table(results):
    from rich.console import Console

    console = Console(file=io.StringIO(), width=400, color_system=None)
    table = R.print_table(results, console=console)
    out = console.file.getvalue()
    assert table.row_count == 2 + len(results["configurations"])
    for c in results["configurations"]:
        assert c["name"] in out
    for word in ("noise floor", "ground truth", "rmse@seam", "(dB)", "0.0005", "∞"):
        assert word in out, word


def _chromium() -> str | None:
    explicit = os.environ.get("MI_ENVMAP_CHROMIUM")
    if explicit:
        return explicit
    for name in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable"):
        found = shutil.which(name)
        if found:
            return found
    return None


# 9. report.html in a real browser: headless Chromium renders the page, the screenshot
#    has content, the metric table's dark header and the linked images (the red
#    reference, the green latlong render) are on it.
@pytest.mark.slow
def test_9_html_in_headless_chromium(results, tmp_path):
    from PIL import Image

    browser = _chromium()
    if browser is None:
        pytest.skip("no chromium on PATH (Debian: apt-get install chromium chromium-driver; "
                    "`make test` installs it via scripts/ensure-chromium.sh)")
    R.write_report(results, tmp_path)
    shot = tmp_path / "shot.png"
    profile = tmp_path / "profile"
    cmd = [browser, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
           "--no-first-run", "--disable-background-networking", "--disable-component-update",
           "--disable-sync", "--hide-scrollbars", f"--user-data-dir={profile}",
           f"--screenshot={shot}", "--window-size=1200,1400",
           (tmp_path / "report.html").as_uri()]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert shot.is_file(), f"chromium wrote no screenshot (exit {proc.returncode}):\n{proc.stderr[-2000:]}"
    with Image.open(shot) as im:
        assert im.size == (1200, 1400)
        px = np.asarray(im.convert("RGB")).astype(int)
    assert px.std() > 20, "the screenshot is blank"
    # the metric table lies in the top part of the page: non-white, with its header colour
    top = px[:500]
    assert (np.abs(top - 255).sum(axis=2) > 60).mean() > 0.05, "the table region is white"
    header = np.abs(top - np.array([0x24, 0x32, 0x4A])).sum(axis=2) < 20
    assert header.sum() > 2000, "no table header drawn"
    # the images loaded through their relative links
    for colour in ([255, 0, 0], [0, 255, 0]):
        assert (np.abs(px - colour).sum(axis=2) < 40).sum() > 200, f"no {colour} image on the page"
