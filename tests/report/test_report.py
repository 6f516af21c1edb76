"""Tests of mi_envmap.report: the files written, report.json's schema, report.csv's
columns, report.html's content and links, atomic writing under a failure, the contact
sheet and the terminal table; and (slow) report.html opened in headless Chromium."""

from __future__ import annotations

import csv
import io
import json
import math
import os
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

from mi_envmap import report as R
from mi_envmap.errors import InputError
from mi_envmap.io import write_image
from support import screenshot

METRIC_NAMES = ["rmse", "relmse", "smape", "psnr", "flip", "ciede2000_mean",
                "ciede2000_p95", "ciede2000_max"]


def _png(path: Path, colour, size=(48, 64)) -> None:
    img = np.zeros(size + (3,))
    img[...] = colour
    img[size[0] // 3: 2 * size[0] // 3, size[1] // 3: 2 * size[1] // 3] = 0.05
    write_image(path, img)


def _interval(value, half, kind="pair_mean", unbiased=False):
    return {"value": value, "low": value - half, "high": value + half, "kind": kind, "unbiased": unbiased}


def _ranking(text, groups):
    return {"text": text, "level": 0.95, "method": "jackknife", "estimates": {}, "comparisons": [],
            "groups": [{"members": list(m), "indistinguishable": i, "reason": ""} for m, i in groups]}


@pytest.fixture
def results(tmp_path):
    """A results structure of three configurations, its images written in tmp_path: flat
    metrics, estimates with intervals in three regions, the direction-space split, rankings."""
    _png(tmp_path / "reference.png", (1.0, 0.0, 0.0))
    configs = []
    for i, (param, colour) in enumerate([("latlong", (0.0, 1.0, 0.0)),
                                         ("cube", (0.0, 0.0, 1.0)),
                                         ("sphere", (1.0, 1.0, 0.0))]):
        _png(tmp_path / param / "render.png", colour)
        _png(tmp_path / param / "abs_error.png", (0.2, 0.2, 0.2))
        metrics = {n: 0.01 * (i + 1) * (k + 1) for k, n in enumerate(METRIC_NAMES) if n not in ("rmse", "flip")}
        metrics["psnr"] = 40.0 - 5 * i
        metrics["rmse@seam"] = 0.1 * (i + 1)
        metrics["raster_aliasing"] = 0.003 * (i + 1)
        metrics["custom_figure"] = 7.0
        estimates = {region: {"rmse": _interval(scale * 0.02 * (i + 1), 0.004, "squared_bias", True),
                              "flip": _interval(scale * 0.1 * (i + 1), 0.01)}
                     for region, scale in (("total", 1.0), ("concentrated", 10.0), ("rest", 0.5))}
        direction = {region: {"rmse": scale * (i + 1), "relative": 0.1 * (i + 1), "solid_angle": omega}
                     for region, scale, omega in (("total", 1.0, 12.57), ("concentrated", 50.0, 1e-4),
                                                  ("rest", 0.8, 12.57))}
        configs.append({"name": f"{param}-emitter", "param": param, "mode": "emitter",
                        "res": 64, "filter": "bilinear", "metrics": metrics, "estimates": estimates,
                        "direction": direction,
                        "images": {"render": f"{param}/render.png",
                                   "abs error": f"{param}/abs_error.png"}})
    configs[0]["metrics"]["relmse"] = 0.0015         # below the noise floor
    configs[2]["metrics"]["ciede2000_max"] = float("inf")
    configs[2]["metrics"]["smape"] = float("nan")
    ranked = [(("latlong-emitter",), True), (("cube-emitter", "sphere-emitter"), False)]
    res = {
        "settings": {"scene": "scenes/mirror_sphere.xml", "spp": 64, "seed": 0,
                     "params": ["latlong", "cube", "sphere"]},
        "versions": {"mitsuba": "3.9.0", "drjit": "1.5.0", "variant": "llvm_ad_rgb"},
        "timings": {"reference": 1.25, "total": 3.5},
        "statistics": {"pairs": 4, "method": "jackknife", "level": 0.95, "headline": ["rmse", "flip"],
                       "regions": {"total": {"pixels": 3072},
                                   "concentrated": {"pixels": 12, "sun_texels": 2.0, "cones_from": "source",
                                                    "cones": [{"axis": [0.0, 1.0, 0.0], "half_angle_deg": 2.0}]},
                                   "rest": {"pixels": 3060}}},
        "definitions": {"rmse": {"description": "RMSE without the noise", "unit": "image units",
                                 "better": "lower"}},
        "noise_floor": {"metrics": {"rmse": 0.001, "relmse": 0.002, "psnr": 45.0, "rmse@seam": 0.004},
                        "estimates": {"total": {"rmse": _interval(0.0, 0.03, "squared_bias", True),
                                                "flip": _interval(0.12, 0.01)}}},
        "ground_truth": {"metrics": {"raster_aliasing": 0.002},
                         "images": {"render": "reference.png"}},
        "configurations": configs,
        "rankings": {"emitter": {"total": {
            "rmse": _ranking("{latlong-emitter} ~ truth | cube-emitter ~ sphere-emitter", ranked),
            "flip": _ranking("latlong-emitter < cube-emitter < sphere-emitter",
                             [(("latlong-emitter",), False), (("cube-emitter",), False),
                              (("sphere-emitter",), False)])}}},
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
#    timings, each configuration's metrics, estimates, direction figures and images, the
#    rankings, and the description of every figure (the results' definitions first).
def test_2_json_schema(results, tmp_path):
    R.write_report(results, tmp_path)

    def no_constants(name):
        raise AssertionError(f"non-strict JSON constant {name}")

    doc = json.loads((tmp_path / "report.json").read_text(), parse_constant=no_constants)
    assert doc["schema"] == R.SCHEMA == "mi-envmap-report/2"
    for key in ("settings", "versions", "timings", "statistics", "definitions", "rankings"):
        assert doc[key] == results[key], key
    assert doc["contact_sheet"] == "contact_sheet.png"
    assert [c["name"] for c in doc["configurations"]] == ["latlong-emitter", "cube-emitter",
                                                          "sphere-emitter"]
    sphere = doc["configurations"][2]
    assert sphere["metrics"]["ciede2000_max"] == "inf" and sphere["metrics"]["smape"] == "nan"
    assert float(sphere["metrics"]["ciede2000_max"]) == math.inf
    assert sphere["metrics"]["relmse"] == results["configurations"][2]["metrics"]["relmse"]
    assert sphere["estimates"] == results["configurations"][2]["estimates"]
    assert sphere["direction"] == results["configurations"][2]["direction"]
    assert sphere["images"] == {"render": "sphere/render.png", "abs error": "sphere/abs_error.png"}
    info = doc["metric_info"]
    assert set(info) == set(R.metric_columns(results))
    assert {"rmse@concentrated", "flip@rest", "direction_rmse", "direction_rmse_rel@concentrated"} <= set(info)
    assert info["psnr"] == {"description": info["psnr"]["description"], "unit": "dB",
                            "better": "higher"}
    assert info["rmse"]["description"] == "RMSE without the noise"          # the definitions win
    assert info["rmse@rest"]["description"].startswith("RMSE without the noise, over")
    assert info["rmse@seam"]["unit"] == "image units" and "seam" in info["rmse@seam"]["description"]
    assert info["raster_aliasing"]["unit"] == "image units"
    assert info["custom_figure"] == {"description": "", "unit": "", "better": "lower"}
    # the document read back is a valid results structure again
    R.validate_results(doc, tmp_path)


# 3. report.csv: one row per configuration, name, the configuration fields, then one
#    column per figure (the definitions' order, then the registry's), three (value, low,
#    high) for a figure with an interval; values read back exactly.
def test_3_csv_columns(results, tmp_path):
    R.write_report(results, tmp_path)
    rows = list(csv.reader(io.StringIO((tmp_path / "report.csv").read_text())))
    header, body = rows[0], rows[1:]
    assert header[:5] == ["name", "param", "mode", "res", "filter"]
    assert header[5:8] == ["rmse", "rmse.low", "rmse.high"]          # the definitions' first
    assert set(header[8:15]) == {"rmse@seam", "rmse@concentrated", "rmse@concentrated.low",
                                 "rmse@concentrated.high", "rmse@rest", "rmse@rest.low", "rmse@rest.high"}
    assert header[15] == "relmse" and "rmse@seam.low" not in header
    assert [r[0] for r in body] == [c["name"] for c in results["configurations"]]
    for row, c in zip(body, results["configurations"]):
        values = dict(zip(header, row))
        assert values["param"] == c["param"] and values["res"] == "64"
        for m, v in c["metrics"].items():
            if f"{m}.low" in header:    # the flat metric gives way to the estimate's interval
                continue
            got = float(values[m])
            assert (math.isnan(got) and math.isnan(v)) or got == v, m
        for region, by_name in c["estimates"].items():
            for m, e in by_name.items():
                key = m if region == "total" else f"{m}@{region}"
                assert [float(values[key + k]) for k in ("", ".low", ".high")] == [e["value"], e["low"], e["high"]]
        assert float(values["direction_rmse@concentrated"]) == c["direction"]["concentrated"]["rmse"]


# 4. report.html: one page, no scripts, no external links; how the estimates were made;
#    per region a table of the headline figures with intervals and ranks; the rankings;
#    the direction-space split; the table of every figure with the noise floor next to the
#    errors (the values not above it, or indistinguishable from the truth, marked); every
#    image as a relative link that resolves.
def test_4_html_content(results, tmp_path):
    R.write_report(results, tmp_path)
    text = (tmp_path / "report.html").read_text()
    parser = _Links()
    parser.feed(text)
    assert parser.scripts == 0 and "<link" not in text and "http" not in text
    assert parser.tags.count("table") >= 6       # 3 regions, direction, every figure, settings...
    for m in R.metric_columns(results):
        assert f">{m}<" in text, m
    for c in results["configurations"]:
        assert f">{c['name']}<" in text
    for words in ("K = 4 independent seed pairs", "jackknife", "Headline figures", "<h3>concentrated</h3>",
                  "<h3>rest</h3>", "Direction space", "Rankings",
                  "emitter, total, rmse: {latlong-emitter} ~ truth | cube-emitter ~ sphere-emitter",
                  "emitter, total, flip: latlong-emitter &lt; cube-emitter &lt; sphere-emitter"):
        assert words in text, words
    assert "<span class='rank'>~</span>" in text and text.count("<span class='rank'>#2</span>") == 1
    assert "[0.016, 0.024]" in text                # latlong's rmse interval
    assert ">50<" in text                          # latlong's direction-space error in the sun's cones
    assert "noise floor" in text and "floor 0.002<" in text and "floor 45<" in text
    # greyed: latlong's rmse (ranked ~ truth; its interval's top 0.024 below the floor's 0.03) and
    # flip (interval top 0.11 below the floor's 0.13), in the headline table and in the table
    # of every figure; its relmse 0.0015 below the floor 0.002
    assert text.count("class='noise'") == 5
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

    monkeypatch.setattr(R.writing, "draw_contact_sheet", broken)
    with pytest.raises(type(failure)):
        R.write_report(results, tmp_path)
    for name, content in old.items():
        assert (tmp_path / name).read_text() == content
    assert not (tmp_path / R.CONTACT_SHEET).exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]

    # a failure in the last file written: none of the others is replaced either
    monkeypatch.undo()
    real = R.writing.text_writer

    def failing_writer(text):
        if text.startswith("<!DOCTYPE html>"):
            def write(tmp):
                Path(tmp).write_text(text[:100])
                raise OSError("no space left on device")
            return write
        return real(text)

    monkeypatch.setattr(R.writing, "text_writer", failing_writer)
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
    (lambda r: r["configurations"][0]["estimates"]["total"]["rmse"].pop("kind"), "needs 'kind'"),
    (lambda r: r["configurations"][0]["estimates"]["rest"]["flip"].update(low="low"), r"\['low'\]"),
    (lambda r: r["configurations"][0]["estimates"].update(total=[1]), "dict of figure name"),
    (lambda r: r["configurations"][1]["direction"].update(rest={"rmse": "big"}), r"direction'\]\['rest'\]"),
    (lambda r: r["noise_floor"]["estimates"]["total"].update(rmse=0.1), "interval dict"),
    (lambda r: r["rankings"]["emitter"]["total"]["rmse"]["groups"][0]["members"].append("moon-emitter"),
     "'moon-emitter', which is no configuration"),
    (lambda r: r["rankings"]["emitter"]["total"].update(flip="a < b"), "must be a ranking"),
    (lambda r: [c.pop(k) for c in r["configurations"] for k in ("metrics", "estimates", "direction")],
     "has no figures"),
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


# 8. The terminal table: the headline figures by default, each with its rank over its
#    interval, within 100 columns; the noise floor's row; the rankings under it; any other
#    figures on demand, the ground truth's row where it has them.
def test_8_print_table(results):
    from rich.console import Console

    console = Console(file=io.StringIO(), width=100, color_system=None)
    table = R.print_table(results, console=console)
    out = console.file.getvalue()
    assert table.row_count == 1 + len(results["configurations"])    # no headline figure of the truth's
    assert max(len(line) for line in out.splitlines()) <= 100 and "…" not in out
    for c in results["configurations"]:
        assert c["name"] in out
    for word in ("noise floor", "rmse", "flip", "0.02 ~", "0.04 #1", "0.3 #3", "[0.016, 0.024]",
                 "K = 4 seed pairs", "emitter rmse: {latlong-emitter} ~ truth | cube-emitter ~ sphere-emitter",
                 "emitter flip: latlong-emitter < cube-emitter < sphere-emitter"):
        assert word in out, word
    console = Console(file=io.StringIO(), width=400, color_system=None)
    table = R.print_table(results, console=console, metrics=["relmse", "rmse@seam", "psnr", "raster_aliasing"])
    out = console.file.getvalue()
    assert table.row_count == 2 + len(results["configurations"])
    for word in ("ground truth", "rmse@seam", "(dB)", "0.0015"):
        assert word in out, word
    assert "emitter rmse:" not in out           # no ranking of these figures


# 9. report.html in a real browser: headless Chromium renders the page, the screenshot
#    has content; the tables' dark headers are on it, one for each table (the headline
#    figures of three regions, the direction-space split, every figure), the first near
#    the top; and the linked images (the red reference, the green latlong render).
@pytest.mark.slow
def test_9_html_in_headless_chromium(results, tmp_path):
    R.write_report(results, tmp_path)
    px = screenshot(tmp_path / "report.html", tmp_path, 1200, 3000)
    assert px.std() > 20, "the screenshot is blank"
    # the headline table lies in the top part of the page: non-white, with its header colour
    top = px[:600]
    assert (np.abs(top - 255).sum(axis=2) > 60).mean() > 0.05, "the table region is white"
    header = np.abs(px - np.array([0x24, 0x32, 0x4A])).sum(axis=2) < 20
    assert header[:600].sum() > 2000, "no table header drawn near the top"
    rows = np.flatnonzero(header.sum(axis=1) > 100)     # rows crossed by a table's header
    tables = 1 + np.count_nonzero(np.diff(rows) > 40)
    assert tables >= 5, f"{tables} table headers drawn"
    # the images loaded through their relative links
    for colour in ([255, 0, 0], [0, 255, 0]):
        assert (np.abs(px - colour).sum(axis=2) < 40).sum() > 200, f"no {colour} image on the page"


# 10. An unbiased estimate below zero is shown as its upper bound, never as a negative
# error: in the terminal, in report.html; report.json and report.csv keep the signed
# estimate beside it; an unresolved verdict is marked, its reason the cell's title.
# Control: the same estimate not flagged below the noise prints its value.
def test_10_a_negative_estimate_reads_as_its_upper_bound(results, tmp_path):
    from rich.console import Console

    below = {"value": 0.0, "low": 0.0, "high": 0.34, "kind": "squared_bias", "unbiased": True,
             "signed": {"value": -0.28, "low": -0.6, "high": 0.1156}, "below_noise": True,
             "verdict": "unresolved", "reason": "interval [-0.6, 0.116] holds 0: more seed pairs would resolve it"}
    results["configurations"][1]["estimates"]["total"]["rmse"] = below
    R.write_report(results, tmp_path)
    page = (tmp_path / "report.html").read_text()
    assert "&lt; 0.34, below the noise" in page and "-0.53" not in page and "-0.28" not in page
    assert "more seed pairs would resolve it" in page and ">unresolved<" in page
    console = Console(record=True, width=200)
    R.print_table(results, console=console, metrics=["rmse"])
    printed = console.export_text()
    table = printed.split("K = 4")[0]
    assert "< 0.34" in table and "below the noise" in table and "unresolved" in table
    assert "-0.28" not in printed
    doc = json.loads((tmp_path / "report.json").read_text())
    assert doc["configurations"][1]["estimates"]["total"]["rmse"]["signed"]["value"] == -0.28
    rows = {r["name"]: r for r in csv.DictReader(io.StringIO((tmp_path / "report.csv").read_text()))}
    assert float(rows["cube-emitter"]["rmse.signed"]) == -0.28 and rows["cube-emitter"]["rmse.verdict"] == "unresolved"
    assert float(rows["cube-emitter"]["rmse"]) == 0.0
    # control: not below the noise, the value itself
    results["configurations"][1]["estimates"]["total"]["rmse"] = dict(below, below_noise=False, value=0.2)
    console = Console(record=True, width=200)
    R.print_table(results, console=console, metrics=["rmse"])
    table = console.export_text().split("K = 4")[0]
    assert "below the noise" not in table and "0.2" in table
