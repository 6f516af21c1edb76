"""What the sweep proves: slopes and "texels needed" on synthetic data with known
answers, the mean over environments, the one reader of compare's results, cache keys
that follow the content, the output folder's rules (resume, --force, leftovers), every
mistake one line; a tiny sweep end to end (plots drawn from the data in report.json, a
rerun computes nothing); and (slow) parallel runs equal to the serial one bit for bit,
a killed sweep resuming where it stopped, the report in headless Chromium."""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from mi_envmap import io as mio
from mi_envmap.io import atomic as io_atomic
from mi_envmap import sweep
from mi_envmap.cli import main
from mi_envmap.errors import InputError
from mi_envmap.measure.stats import student_t_quantile
from mi_envmap.jobs import keys as job_keys
from mi_envmap.jobs import keys as jobs_keys
from mi_envmap.sweep import cells as sweep_cells
from mi_envmap.sweep import curves
from mi_envmap.sweep import pages as sweep_pages
from mi_envmap.sweep.folder import SweepFolder
from support import ROOT, screenshot

MIRROR = str(ROOT / "scenes" / "mirror_sphere.xml")
#: The tiny sweep: 2 cells of 2 configurations, 8 x 8 pixels, 2 spp.
TINY = dict(scenes=(MIRROR,), res=(4, 8), params=("cube", "sphere"), modes=("emitter",),
            sources=("builtin:test",), spp=2, width=8, height=8, frames=2)
#: matplotlib's line colours of the tiny sweep's parameterizations (their registry
#: positions: sphere C1, cube C3).
COLOURS = {"sphere": (0xFF, 0x7F, 0x0E), "cube": (0xD6, 0x27, 0x28)}


def tiny(out, **kw) -> sweep.SweepSettings:
    return sweep.SweepSettings(out=str(out), **{**TINY, **kw})


# 1. slopes --------------------------------------------------------------------------------
BUDGETS = np.array([96.0, 384.0, 1536.0, 6144.0, 24576.0])


def _fits(seed, trials, claimed, actual, slope=-0.5):
    """Slope fits of ``trials`` power laws C t^slope over :data:`BUDGETS`, with log-normal
    noise of sd ``actual`` and 95 % intervals that claim sd ``claimed``."""
    rng = np.random.default_rng(seed)
    for _ in range(trials):
        e = 3.0 * BUDGETS ** slope * np.exp(rng.normal(0.0, actual, BUDGETS.size))
        yield curves.fit_slope(BUDGETS, e, e * np.exp(-1.96 * claimed), e * np.exp(1.96 * claimed))


def test_1_fit_slope_recovers_a_known_slope():
    exact = curves.fit_slope(BUDGETS, 3.0 * BUDGETS ** -0.5)
    assert exact.slope == pytest.approx(-0.5, abs=1e-12) and exact.high - exact.low < 1e-9
    fits = list(_fits(1, 400, claimed=0.1, actual=0.1))
    covered = sum(f.low <= -0.5 <= f.high for f in fits)
    assert 0.91 <= covered / 400 <= 0.99, covered  # nominal 95 % (the chi-square scaling widens a few)
    assert sum(not f.low <= -0.6 <= f.high for f in fits) / 400 > 0.5  # a wrong slope is excluded


def test_1b_scatter_beyond_the_intervals_widens_the_slope_interval():
    """Points that scatter 4 times more than their intervals say: the reduced chi-square
    scaling keeps the coverage; the unscaled interval (the negative control) loses it."""
    fits = list(_fits(2, 300, claimed=0.025, actual=0.1))
    x = np.log(BUDGETS)
    unscaled_half = 1.96 / math.sqrt(((x - x.mean()) ** 2).sum() / 0.025 ** 2)
    assert sum(f.low <= -0.5 <= f.high for f in fits) / 300 >= 0.9
    assert sum(abs(f.slope + 0.5) <= unscaled_half for f in fits) / 300 < 0.6


def test_1c_fit_slope_without_intervals_and_bad_input():
    t = np.array([100.0, 400.0, 1600.0])
    rng = np.random.default_rng(3)
    e = t ** -1.0 * np.exp(rng.normal(0, 0.05, 3))
    fit = curves.fit_slope(t, e)
    x, y = np.log(t), np.log(e)
    residual = y - np.polyval(np.polyfit(x, y, 1), x)
    se = math.sqrt((residual ** 2).sum() / 1 / ((x - x.mean()) ** 2).sum())
    assert fit.slope == pytest.approx(np.polyfit(x, y, 1)[0])
    assert fit.high - fit.slope == pytest.approx(student_t_quantile(0.975, 1) * se)
    two = curves.fit_slope(t[:2], e[:2])
    assert math.isnan(two.low) and "no uncertainty" in two.method
    for args in (([1.0], [1.0]), ([1.0, 2.0], [1.0, -1.0]), ([4.0, 4.0], [1.0, 2.0])):
        with pytest.raises(InputError):
            curves.fit_slope(*args)


# 2. texels needed -----------------------------------------------------------------------------
def test_2_texels_needed_interpolates_in_log_log():
    t = np.array([100.0, 400.0, 1600.0])
    e = t ** -0.5  # 0.1, 0.05, 0.025: log-log interpolation of a power law is exact
    assert curves.texels_needed(t, e, 0.07).texels == pytest.approx(0.07 ** -2)
    assert curves.texels_needed(t, e, 0.05).texels == pytest.approx(400.0)
    first = curves.texels_needed(t, e, 0.2)
    assert first.at_most and first.texels == 100.0
    assert curves.texels_needed(t, e, 0.01).texels is None
    bumpy = curves.texels_needed(t, np.array([0.1, 0.04, 0.06]), 0.05)  # the first crossing
    assert 100.0 < bumpy.texels < 400.0
    points = [{"texels": x, "value": v, "low": v / 2, "high": v * 2, "resolved": True} for x, v in zip(t, e)]
    row = curves.needed_row(points, 0.03)  # the interval's ends: half and twice the value
    assert row["value"]["texels"] == pytest.approx(0.03 ** -2)
    assert row["low"]["texels"] == pytest.approx(0.06 ** -2)  # the lower error needs fewer texels
    assert row["high"]["texels"] is None
    assert sweep_pages.needed_cell(row) == "1,111 (278 – not reached (> 1,600))"
    with pytest.raises(InputError):
        curves.texels_needed(t[::-1], e, 0.07)


def test_2b_target_errors_lie_inside_the_data():
    for values in ([0.23, 0.25, 0.28, 0.32], [1e-3, 0.5], [0.0123, 3.4], [1.0, 100.0]):
        targets = curves.target_errors(values)
        assert 1 <= len(targets) <= curves.TARGET_COUNT and targets == sorted(targets, reverse=True)
        assert all(min(values) <= x <= max(values) for x in targets), (values, targets)
    assert curves.target_errors([1.0, 100.0]) == [20.0, 10.0, 2.0]
    assert curves.target_errors([-1.0, math.nan]) == []


# 3. the mean over environments ----------------------------------------------------------------
def _point(scope, value, half=None, res=4, resolved=True):
    return {"scope": scope, "mode": "emitter", "filter": "bilinear", "metric": "rmse", "param": "cube",
            "res": res, "texels": 96, "value": value, "low": None if half is None else value - half,
            "high": None if half is None else value + half, "kind": "k", "unbiased": True, "resolved": resolved}


def test_3_mean_over_environments():
    mean = curves.mean_over_environments([_point("a", 1.0, 0.3), _point("b", 3.0, 0.4)], 2)
    assert len(mean) == 1 and mean[0]["scope"] == curves.ALL
    assert mean[0]["value"] == 2.0 and mean[0]["high"] - 2.0 == pytest.approx(0.25)  # sqrt(.09 + .16) / 2
    assert mean[0]["resolved"]
    # an environment without the point: no mean; one unresolved: the mean is not either
    assert curves.mean_over_environments([_point("a", 1.0), _point("b", 3.0, res=8)], 2) == []
    assert not curves.mean_over_environments([_point("a", 1.0), _point("b", 3.0, resolved=False)], 2)[0]["resolved"]


# 4. the one reader of compare's results -----------------------------------------------------
def test_4_cell_figures_reads_compare_reports():
    def e(value, low=None, high=None, kind="squared_bias"):
        return {"value": value, "low": low, "high": high, "kind": kind, "unbiased": kind != "pair_values"}

    doc = {"configurations": [
        {"param": "cube", "mode": "emitter", "filter": "bilinear", "texels": 384,
         "estimates": {"total": {"rmse": e(0.3, 0.2, 0.4), "flip": e("nan", kind="pair_values")},
                       "concentrated": None, "seam": {"rmse": e(0.5, 0.1, 0.9)}},
         "direction": {"total": {"rmse": 0.01}, "concentrated": None, "rest": {"rmse": 0.0}}},
        {"param": "sphere", "mode": "emitter", "filter": "bilinear", "texels": 400,
         "estimates": {"total": {"rmse": e(0.1, -0.05, 0.25)}}, "direction": None}]}
    figures = {(f["param"], f["metric"]): f for f in curves.cell_figures(doc)}
    assert set(figures) == {("cube", "rmse"), ("cube", "flip"), ("cube", "rmse@seam"), ("cube", "direction_rmse"),
                            ("cube", "direction_rmse@rest"), ("sphere", "rmse")}
    assert figures[("cube", "rmse")]["resolved"] and figures[("cube", "direction_rmse")]["resolved"]
    assert figures[("cube", "rmse@seam")]["resolved"] and figures[("cube", "rmse@seam")]["low"] == 0.1
    assert not figures[("sphere", "rmse")]["resolved"]  # its interval reaches 0
    assert not figures[("cube", "direction_rmse@rest")]["resolved"]  # no error at all
    assert not figures[("cube", "flip")]["resolved"] and math.isnan(figures[("cube", "flip")]["value"])
    assert figures[("cube", "rmse")]["texels"] == 384 and figures[("cube", "rmse")]["high"] == 0.4
    assert figures[("cube", "flip")]["kind"] == "pair_values" and not figures[("cube", "flip")]["unbiased"]


# 5. keys follow the content -----------------------------------------------------------------
def _scene_with_map(folder: Path, values=(0.5, 0.25, 0.125)) -> Path:
    """The mirror sphere lit by a small lat-long map file beside it."""
    folder.mkdir(parents=True, exist_ok=True)
    texels = np.ones((1, 8, 16, 3), dtype=np.float32) * np.asarray(values, dtype=np.float32)
    mio.write_map(folder / "sky.exr", "latlong", texels)
    text = Path(MIRROR).read_text().replace('value="$source"', 'value="sky.exr"')
    (folder / "scene.xml").write_text(text)
    return folder / "scene.xml"


def _keys(settings) -> list[str]:
    return [c.key for c in sweep_cells.plan(settings, "llvm_ad_rgb")[1]]


def test_5_cell_keys_follow_the_content(tmp_path):
    scene = _scene_with_map(tmp_path / "a")
    base = dict(scenes=(str(scene),), out=str(tmp_path / "out"), res=(4, 8), params=("cube",), modes=("emitter",))
    keys = _keys(sweep.SweepSettings(**base))
    assert len(set(keys)) == 2 and all(jobs_keys.is_key(k) for k in keys)
    # where it is written and how it is run are no part of the content
    assert _keys(sweep.SweepSettings(**{**base, "out": str(tmp_path / "x"), "jobs": 3, "force": True})) == keys
    # a setting, a budget, the scene's bytes, the bytes of the map file it names
    assert _keys(sweep.SweepSettings(**{**base, "spp": 3}))[0] != keys[0]
    assert _keys(sweep.SweepSettings(**{**base, "res": (4, 16)})) == [keys[0], _keys(sweep.SweepSettings(
        **{**base, "res": (16, 32)}))[0]]
    scene.write_text(scene.read_text() + "\n")
    changed_scene = _keys(sweep.SweepSettings(**base))
    _scene_with_map(tmp_path / "a", values=(0.5, 0.25, 0.126))
    changed_map = _keys(sweep.SweepSettings(**base))
    assert len({keys[0], changed_scene[0], changed_map[0]}) == 3
    inputs = sweep_cells.plan(sweep.SweepSettings(**base), "llvm_ad_rgb")[1][0].inputs
    assert "sky.exr" in inputs["scene"]["files"] and inputs["source"]["file"] == "sky.exr"
    assert inputs["runtime"]["code"] == jobs_keys.code_digest()


def test_5b_the_code_digest_is_part_of_the_key(tmp_path, monkeypatch):
    base = tiny(tmp_path / "out")
    keys = _keys(base)
    monkeypatch.setattr(job_keys, "_code_digest", ["0" * 64])
    assert not set(_keys(base)) & set(keys)


# 6. the output folder -----------------------------------------------------------------------------
def _earlier_run(folder: Path, files: dict, command="sweep", temporaries=None) -> None:
    for rel, text in files.items():
        (folder / rel).parent.mkdir(parents=True, exist_ok=True)
        (folder / rel).write_text(text)
    manifest = {"written_by": "mi-envmap", "files": sorted(files)} | ({"command": command} if command else {})
    (folder / mio.RUN_MANIFEST).write_text(json.dumps(manifest | ({"temporaries": temporaries} if temporaries else {})))


def _write(folder: SweepFolder, rel: str, text: str) -> None:
    with folder:
        mio.write_atomic([(folder.path / rel, lambda tmp: tmp.write_text(text))])


def test_6_folder_resumes_an_earlier_sweep_and_force_starts_over(tmp_path):
    key = "0123456789abcdef0123"
    record = json.dumps({"key": key})
    out = tmp_path / "out"
    assert SweepFolder(out).mode == "new"
    scratch = io_atomic.SCRATCH_PREFIX + "0123456789abcdef"
    _earlier_run(out, {f"cells/{key}/cell.json": record, f"cells/{key}/report.json": "{}",
                       f"cells/{'f' * 20}/report.json": "{}", "report.html": "old"}, temporaries=scratch)
    # what a killed write left in the earlier run's private subfolder (its manifest names it) is mi-envmap's
    (out / scratch).mkdir()
    (out / scratch / "89abcdef01234567.json").write_text("half")
    folder = SweepFolder(out)
    assert folder.mode == "resume"
    assert folder.complete_cells() == {key}  # the other cell has no record: incomplete
    _write(folder, "report.html", "new")
    assert not (out / scratch).exists() and (out / f"cells/{key}/cell.json").read_text() == record
    assert json.loads((out / mio.RUN_MANIFEST).read_text())["command"] == "sweep"
    assert f"cells/{key}/cell.json" in json.loads((out / mio.RUN_MANIFEST).read_text())["files"]
    # --force: every file of the earlier sweep goes, its cells too
    forced = SweepFolder(out, force=True)
    assert forced.mode == "replace" and forced.complete_cells() == set()
    forced.begin()  # before writing into a folder that starting removes
    _write(forced, f"cells/{key}/report.json", "newer")
    assert sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()) == [
        mio.RUN_MANIFEST, f"cells/{key}/report.json"]


def test_6b_folder_refuses_what_is_not_an_earlier_sweep(tmp_path):
    compare_run = tmp_path / "compare"
    _earlier_run(compare_run, {"report.html": "x"}, command=None)
    with pytest.raises(InputError, match="holds no earlier sweep; use --force"):
        SweepFolder(compare_run)
    assert SweepFolder(compare_run, force=True).mode == "replace"
    mixed = tmp_path / "mixed"
    _earlier_run(mixed, {"report.html": "x"})
    (mixed / "notes.txt").write_text("mine")
    for force in (False, True):
        with pytest.raises(InputError, match="holds notes.txt, which mi-envmap did not write"):
            SweepFolder(mixed, force=force)
    stranger = tmp_path / "stranger"
    stranger.mkdir()
    (stranger / ".report.json.0123abcd.tmp.json").write_text("no listed target")
    with pytest.raises(InputError, match="did not write"):
        SweepFolder(stranger, force=True)
    assert (mixed / "notes.txt").read_text() == "mine"


# 7. mistakes ----------------------------------------------------------------------------------------
MISTAKES = [
    ([], "required: SCENE.xml"),
    (["/no/such/scene.xml"], "no such scene file"),
    ([MIRROR, "--res", "8"], "at least two budgets"),
    ([MIRROR, "--res", "8", "8"], "given twice"),
    ([MIRROR, "--res", "1", "8"], ">= 2"),
    ([MIRROR, "--res", "x", "8"], "expected a whole number"),
    ([MIRROR, "--jobs", "0"], "must be >= 1"),
    ([MIRROR, "--seeds", "3"], "--seeds must lie in 4 .."),
    ([MIRROR, "--jobs", "2", "--scheduler", "tcp://127.0.0.1:9"], "choose one"),
    ([MIRROR, "--sources", "builtin:moon"], "unknown builtin"),
    ([MIRROR, "--filters", "mipmap", "--modes", "emitter"], "no mipmap filter"),
    ([MIRROR, "--res", "4", "8", "--params", "cube", "--modes", "emitter", "--scheduler", "tcp://127.0.0.1:9"],
     "no Dask scheduler answered within"),
]


@pytest.mark.parametrize("argv, message", MISTAKES, ids=[m for _, m in MISTAKES])
def test_7_every_mistake_is_one_line_and_status_2(tmp_path, capsys, argv, message):
    start = time.perf_counter()
    status = main(["sweep", *argv, "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert status == 2, err
    assert len(err.strip().splitlines()) == 1 and message in err and "Traceback" not in err, err
    assert time.perf_counter() - start < sweep.SCHEDULER_TIMEOUT + 10  # no hang
    assert not (tmp_path / "out").exists()


# 8. a tiny sweep end to end -----------------------------------------------------------------------
@pytest.fixture(scope="module")
def tiny_sweep(tmp_path_factory):
    out = tmp_path_factory.mktemp("tiny") / "sweep"
    outcome = sweep.run(tiny(out))
    return out, outcome, (out / "report.json").read_text()


def _pixels_near(png: Path, colour, tolerance=40) -> int:
    from PIL import Image

    with Image.open(png) as im:
        px = np.asarray(im.convert("RGB")).astype(int)
    return int((np.abs(px - np.asarray(colour)).sum(axis=2) < tolerance).sum())


def test_8_tiny_sweep_writes_its_report_and_plots(tiny_sweep):
    out, outcome, _ = tiny_sweep
    doc = json.loads((out / "report.json").read_text())
    assert doc["schema"] == sweep_pages.SCHEMA and len(doc["cells"]) == 2
    assert sorted(outcome.computed) == sorted(c["key"] for c in doc["cells"]) and outcome.cached == []
    reports = {c["key"]: json.loads((out / "cells" / c["key"] / "report.json").read_text()) for c in doc["cells"]}
    res_of = {c["key"]: c["res"] for c in doc["cells"]}
    assert {m for p in doc["plots"] for m in [p["metric"]]} == set(curves.HEADLINE_METRICS)
    for plot in doc["plots"]:
        png = out / plot["file"]
        assert png.is_file() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        lines = sweep_pages.plot_points(doc, plot)
        assert sorted(lines) == ["cube", "sphere"]
        for param, points in lines.items():
            # each line is the cells' own figures, budget by budget
            want = sorted((res_of[k], f["value"]) for k, r in reports.items() for f in curves.cell_figures(r)
                          if f["param"] == param and f["metric"] == plot["metric"])
            assert [(p["res"], p["value"]) for p in points] == want
            assert _pixels_near(png, COLOURS[param]) > 30, (plot["file"], param)
    # the negative control of the colour check: a colour no line has
    assert _pixels_near(out / doc["plots"][0]["file"], (0x94, 0x67, 0xBD)) < 5
    slopes = [s for s in doc["slopes"] if s["metric"] == "direction_rmse"]
    assert all(s["fit"] is not None for s in slopes)
    rows = (out / "report.csv").read_text().splitlines()
    assert rows[0].split(",") == list(sweep_pages.POINT_FIELDS) and len(rows) == len(doc["points"]) + 1
    html = (out / "report.html").read_text()
    for c in doc["cells"]:
        assert f"cells/{c['key']}/report.html" in html and (out / c["report"]).is_file()
    for plot in doc["plots"]:
        assert plot["file"] in html


def test_8b_a_rerun_computes_nothing(tiny_sweep, capsys):
    out, first, first_report = tiny_sweep
    again = sweep.run(tiny(out))
    assert again.computed == [] and sorted(again.cached) == sorted(first.computed)
    strip = lambda text: {k: v for k, v in json.loads(text).items() if k != "run"}  # noqa: E731
    assert strip((out / "report.json").read_text()) == strip(first_report)


# 9. slow: parallel = serial, resume after a kill, the browser --------------------------------------
def _same_results(a: Path, b: Path) -> None:
    """Two sweep folders hold the same results: report.json but for 'run', and every
    cell file byte for byte, but for the compare reports' timings and temporary folder
    (and so their checksums in cell.json)."""
    strip = lambda d: {k: v for k, v in d.items() if k != "run"}  # noqa: E731
    assert strip(json.loads((a / "report.json").read_text())) == strip(json.loads((b / "report.json").read_text()))
    files = sorted(p.relative_to(a).as_posix() for p in (a / "cells").rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(b).as_posix() for p in (b / "cells").rglob("*") if p.is_file())
    for rel in files:
        if rel.endswith("/report.json"):
            docs = [json.loads((x / rel).read_text()) for x in (a, b)]
            for d in docs:
                d.pop("timings")
                d["settings"].pop("out")
            assert docs[0] == docs[1], rel
        elif rel.endswith("/cell.json"):  # the checksums of the two files above differ with them
            docs = [json.loads((x / rel).read_text()) for x in (a, b)]
            for d in docs:
                d["sha256"] = {k: v for k, v in d["sha256"].items() if k not in ("report.json", "report.html")}
            assert docs[0] == docs[1], rel
        elif not rel.endswith("/report.html"):  # report.html shows the timings
            assert (a / rel).read_bytes() == (b / rel).read_bytes(), rel


@pytest.mark.slow
def test_9_parallel_runs_equal_the_serial_one_bit_for_bit(tiny_sweep, tmp_path):
    from distributed import LocalCluster

    serial = tiny_sweep[0]
    jobs = sweep.run(tiny(tmp_path / "jobs", jobs=2))
    assert sorted(jobs.computed) == sorted(c["key"] for c in jobs.report["cells"])
    _same_results(serial, tmp_path / "jobs")
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        dask_run = sweep.run(tiny(tmp_path / "dask", scheduler=cluster.scheduler_address))
    assert len(dask_run.computed) == 2
    _same_results(serial, tmp_path / "dask")
    # the negative control: another seed is another result
    other = sweep.run(tiny(tmp_path / "seed", seed=1))
    with pytest.raises(AssertionError):
        _same_results(serial, tmp_path / "seed")
    assert other.computed


@pytest.mark.slow
def test_9b_a_killed_sweep_resumes_where_it_stopped(tmp_path):
    out = tmp_path / "out"
    argv = [sys.executable, "-m", "mi_envmap", "sweep", MIRROR, "--out", str(out), "--res", "4", "8", "16",
            "--params", "cube", "sphere", "--modes", "emitter", "--sources", "builtin:test", "--spp", "2",
            "--width", "8", "--height", "8", "--frames", "2"]
    proc = subprocess.Popen(argv, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 240
    while not list(out.glob("cells/*/cell.json")) and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    done = {p.parent.name for p in out.glob("cells/*/cell.json")}
    assert 1 <= len(done) < 3, proc.stderr.read().decode()[-2000:]
    settings = sweep.SweepSettings(scenes=(MIRROR,), out=str(out), res=(4, 8, 16), params=("cube", "sphere"),
                                   modes=("emitter",), sources=("builtin:test",), spp=2, width=8, height=8,
                                   frames=2)
    resumed = sweep.run(settings)
    assert set(resumed.cached) == done and len(resumed.computed) == 3 - len(done)
    assert not set(resumed.computed) & done
    again = sweep.run(settings)
    assert again.computed == [] and len(again.cached) == 3


@pytest.mark.slow
def test_9c_the_sweep_report_opens_in_headless_chromium(tiny_sweep, tmp_path):
    """The sweep's report.html rendered by headless Chromium: its tables drawn, and its
    plots loaded through their relative links (the lines' colours on the page)."""

    out = tiny_sweep[0]
    px = screenshot(out / "report.html", tmp_path, 1000, 2400)
    assert px.std() > 20, "the screenshot is blank"
    header = np.abs(px - np.array([0x24, 0x32, 0x4A])).sum(axis=2) < 20
    assert header.sum() > 2000, "no table drawn"
    for param, colour in COLOURS.items():
        assert (np.abs(px - np.asarray(colour)).sum(axis=2) < 40).sum() > 100, f"no {param} line on the page"
    # the negative control: the same page without its plot files has no such lines
    bare = tmp_path / "bare"
    shutil.copytree(out, bare)
    shutil.rmtree(bare / "plots")
    px = screenshot(bare / "report.html", bare, 1000, 2400)
    assert (np.abs(px - np.asarray(COLOURS["cube"])).sum(axis=2) < 40).sum() < 100


# 8c. Every unbiased estimate below zero (issue 17's --spp 4 sweep): the log-scale plot is
# drawn, each point a downward triangle at its upper bound, the CSV keeps the signed
# estimate, the order says "unresolved" with the bounds. Control: points with no bound
# above 0 either draw nothing but the legend in the line's colour (and the plot is still
# written, where the log axis used to raise "Data cannot be log-scaled").
def test_8c_points_below_the_noise_plot_as_upper_bounds(tmp_path):
    def point(param, res, high):
        return {"scope": "env", "mode": "emitter", "filter": "bilinear", "metric": "rmse", "param": param,
                "res": res, "texels": 6 * res * res, "value": 0.0, "low": 0.0, "high": high, "kind": "squared_bias",
                "unbiased": True, "resolved": False, "below_noise": True, "signed": -0.25 * high ** 2}

    plot = {"file": "plots/x.png", "scope": "env", "mode": "emitter", "filter": "bilinear", "metric": "rmse",
            "unit": "image units", "params": ["cube", "sphere"]}
    drawn = {}
    for name, high in (("bounds", 0.3), ("nothing", 0.0)):
        doc = {"points": [point(p, r, high / r / k) for k, p in ((1, "cube"), (3, "sphere")) for r in (8, 16)],
               "slopes": []}
        png = tmp_path / f"{name}.png"
        sweep_pages.draw_plot(doc, plot, png)
        drawn[name] = _pixels_near(png, COLOURS["cube"])
        assert sweep_pages.plot_series(doc["points"][:2])[2] == (doc["points"][:2] if high else [])
    assert drawn["bounds"] > drawn["nothing"] + 30, drawn   # the triangles, beyond the legend's line
    rows = sweep_pages.csv_text(doc).splitlines()
    assert rows[0].endswith("below_noise,signed") and rows[1].endswith("True,-0.0")
    bounded = [point("cube", 8, 0.3), point("sphere", 8, 0.1)]
    assert sweep_pages.order_text(bounded) == "unresolved {cube < 0.3, sphere < 0.1}"
