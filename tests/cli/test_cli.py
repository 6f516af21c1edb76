"""What the command line proves: analyze's figures and JSON schema, convert end to end,
heatmap files, and that every mistake is one line on stderr with exit status 2."""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys

import numpy as np
import pytest

from mi_envmap.measure import analysis, heatmap
from mi_envmap import cli
from mi_envmap.cli import analyze as cli_analyze
from mi_envmap import io as mio
from mi_envmap.errors import InputError
from mi_envmap.param import PARAMETERIZATIONS, get
from support import run_cli, run_process, assert_one_error_line

NAMES = list(PARAMETERIZATIONS)
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


# -------------------------------------------------------- 1: analyze
def test_1_analyze_json_at_512_has_the_published_figures(capsys):
    status, out, err = run_cli(capsys, "analyze", "--res", 512, "--json")
    assert status == 0, err
    data = json.loads(out)  # the whole of stdout is one JSON object
    assert list(data) == NAMES
    for name, figures in data.items():
        assert set(figures) == set(analysis.JSON_KEYS), name
        assert figures["resolution"] == 512
        assert figures["texel_count"] == get(name).texel_count(512)
    three_sqrt3 = 3 * math.sqrt(3)
    assert data["cube"]["solid_angle_max_over_min"] == pytest.approx(three_sqrt3, rel=0.02)
    assert data["octahedral"]["solid_angle_max_over_min"] == pytest.approx(three_sqrt3, rel=0.02)
    assert data["paraboloid"]["solid_angle_max_over_min"] == pytest.approx(4.0, rel=0.02)
    assert data["equiarea"]["solid_angle_max_over_min"] <= 1.01
    assert data["sphere"]["solid_angle_max_over_min"] <= 1.01
    assert data["sphere"]["anisotropy_max"] > 50
    assert data["latlong"]["anisotropy_max"] is None  # unbounded: JSON has no infinity
    assert data["angular"]["solid_angle_max_over_min"] > 400  # unbounded towards the rim
    assert data["angular"]["anisotropy_max"] > 400
    for name in NAMES:
        usage = math.pi / 4 if get(name).invalid_region == "disc" else 1.0
        assert data[name]["texel_usage"] == pytest.approx(usage, rel=1e-9)


def test_1b_analyze_table_names_every_parameterization(capsys):
    status, out, err = run_cli(capsys, "analyze", "--res", 16, "--params", "cube", "sphere")
    assert status == 0, err
    assert "cube" in out and "sphere" in out and "latlong" not in out
    from mi_envmap.measure.analysis import analyze

    cube = analyze("cube", 16)
    row = next(line for line in out.splitlines() if " cube " in line)
    assert f"{cube.solid_angle_max_over_min:.4f}" in row and f"{cube.anisotropy_max:.2f}" in row
    assert err == ""


def test_1c_analyze_json_alone_on_stdout_of_a_real_process():
    result = run_process("analyze", "--res", 8, "--params", "equiarea", "--json")
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout)["equiarea"]["texel_count"] == 64


def test_1d_analyze_writes_heatmaps(capsys, tmp_path):
    status, out, err = run_cli(capsys, "analyze", "--res", 16, "--params", "cube", "latlong", "sphere",
                               "--out", tmp_path)
    assert status == 0, err
    for name, image_shape in (("cube", (48, 64)), ("latlong", (16, 32)), ("sphere", (16, 16))):
        for quantity in ("solid_angle", "anisotropy"):
            for view, shape in (("", image_shape), ("_sphere", (analysis.VIEW_ROWS, 2 * analysis.VIEW_ROWS))):
                png = tmp_path / f"{name}_{quantity}{view}.png"
                assert png.read_bytes()[:8] == PNG_MAGIC
                raw = mio.read_image(png.with_suffix(".exr"))
                assert raw.shape == (*shape, 3), png
    # raw values: the cube's solid angles on its cross, empty cells NaN
    raw = mio.read_image(tmp_path / "cube_solid_angle.exr")[..., 0]
    omega = get("cube").texel_solid_angles(16)
    np.testing.assert_allclose(raw[16:32, 16:32], omega[4], rtol=1e-6)  # +Z in the centre
    assert np.all(np.isnan(raw[:16, :16]))
    # the sphere map's off-disc corners are masked, its lat-long pole rows of anisotropy inf
    assert np.isnan(mio.read_image(tmp_path / "sphere_anisotropy.exr")[0, 0, 0])
    assert np.all(np.isinf(mio.read_image(tmp_path / "latlong_anisotropy.exr")[0, :, 0]))
    assert not list(tmp_path.glob(".*tmp*"))


# -------------------------------------------------------- 2: convert
@pytest.mark.parametrize("to, layout, files", [
    ("cube", None, ["env.exr"]),
    ("cube", "strip", ["env.exr"]),
    ("paraboloid", "faces", ["env_front.exr", "env_back.exr"]),
    ("sphere", None, ["env.exr"]),
    ("latlong", None, ["env.exr"]),
])
def test_2_convert_builtin_end_to_end(capsys, tmp_path, to, layout, files):
    n = 16
    argv = ["convert", "builtin:test", tmp_path / "env.exr", "--to", to, "--res", n, "--samples", 2]
    if layout:
        argv += ["--layout", layout]
    status, out, err = run_cli(capsys, *argv)
    assert status == 0, err
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(files)
    m = mio.read_map(tmp_path / files[0])
    assert m.param == to and m.layout == (layout or mio.layouts_for(to)[0])
    assert m.texels.shape == (*get(to).shape(n), 3)
    texels = get(to).texel_count(n)
    assert f"texels: {texels} " in out
    power = [float(x) for x in re.search(r"RGB\): (\S+) (\S+) (\S+)", out).groups()]
    expected = np.einsum("fhwc,fhw->c", m.texels.astype(np.float64), get(to).texel_solid_angles(n))
    np.testing.assert_allclose(power, expected, rtol=1e-5)


def test_2b_convert_a_file_with_options(capsys, tmp_path):
    # a foreign square file (no header) needs --in-param; the nearest source filter at
    # equal grids copies the texels
    n = 16
    status, _, err = run_cli(capsys, "convert", "builtin:test", tmp_path / "oct.exr", "--to", "octahedral",
                             "--res", n)
    assert status == 0, err
    source = mio.read_map(tmp_path / "oct.exr").texels
    mio.write_image(tmp_path / "foreign.exr", source[0])
    status, _, err = run_cli(capsys, "convert", tmp_path / "foreign.exr", tmp_path / "copy.exr",
                             "--to", "octahedral", "--res", n, "--in-param", "octahedral",
                             "--filter", "nearest", "--samples", 1)
    assert status == 0, err
    np.testing.assert_allclose(mio.read_map(tmp_path / "copy.exr").texels, source, rtol=1e-6)
    status, _, err = run_cli(capsys, "convert", tmp_path / "foreign.exr", tmp_path / "copy2.exr",
                             "--to", "cube", "--res", 8)
    assert_one_error_line(status, err, "octahedral|param|square")  # a square file says nothing


def test_2c_convert_sunsky(capsys, tmp_path):
    status, out, err = run_cli(capsys, "convert", "builtin:sunsky?elevation=45&turbidity=4",
                               tmp_path / "sky.exr", "--to", "equiarea", "--res", 16)
    assert status == 0, err
    texels = mio.read_map(tmp_path / "sky.exr").texels
    assert texels.max() > 0


# ----------------------------------------------------- 3: error paths
ERRORS = [
    (["convert", "builtin:test", "{out}", "--to", "globe", "--res", "8"], r"choose from .*latlong.*equiarea"),
    (["convert", "builtin:test", "{out}", "--to", "cube", "--res", "0"], r"--res.*>= 1"),
    (["convert", "builtin:test", "{out}", "--to", "cube", "--res", "big"], r"--res.*whole number"),
    (["convert", "builtin:test", "{out}", "--to", "octahedral", "--res", "9"], r"even"),
    (["convert", "builtin:test", "{out}", "--to", "cube", "--res", "8", "--samples", "0"], r"--samples"),
    (["convert", "{missing}", "{out}", "--to", "cube", "--res", "8"], r"no such file"),
    (["convert", "builtin:test", "{dir}/env.jpg", "--to", "cube", "--res", "8"], r"\.jpg.*\.exr"),
    (["convert", "builtin:test", "{out}", "--to", "cube", "--res", "8", "--layout", "disc"], r"cross-h"),
    (["convert", "builtin:moon", "{out}", "--to", "cube", "--res", "8"], r"builtin:test"),
    (["convert", "builtin:sunsky?turbidity=40", "{out}", "--to", "cube", "--res", "8"], r"turbidity"),
    (["convert", "builtin:test", "{out}", "--to", "cube", "--res", "8", "--in-param", "cube"], r"map file"),
    (["convert", "builtin:test", "{out}", "--to", "cube", "--res", "8", "--filter", "cubic"], r"nearest"),
    (["convert", "builtin:test", "{out}", "--res", "8"], r"--to"),
    (["analyze", "--params", "globe"], r"choose from .*octahedral"),
    (["analyze", "--res", "1", "--params", "cube"], r">= 2"),
    (["--variant", "nope", "analyze"], r"variant 'nope'.*llvm_ad_rgb"),
    (["render", "{dir}/scene.xml", "-D", "nonsense"], r"-D/--define: expected NAME=VALUE"),
    (["lut", "--count", "0"], r"--count: must be >= 1"),
    (["frobnicate"], r"invalid choice"),
    ([], r"required"),
]


@pytest.mark.parametrize("argv, pattern", ERRORS, ids=[" ".join(a[:1] + a[3:5]) or "none" for a, _ in ERRORS])
def test_3_every_mistake_is_one_line_and_status_2(capsys, tmp_path, argv, pattern):
    out = tmp_path / "out.exr"
    argv = [a.format(out=out, dir=tmp_path, missing=tmp_path / "missing.exr") for a in argv]
    status, stdout, err = run_cli(capsys, *argv)
    assert_one_error_line(status, err, pattern)
    assert list(tmp_path.iterdir()) == []  # no output, no temporary file


def test_3b_variant_from_the_environment(capsys, monkeypatch):
    monkeypatch.setenv("MI_ENVMAP_VARIANT", "nope")
    status, _, err = run_cli(capsys, "analyze", "--res", 4)
    assert_one_error_line(status, err, "nope")


def test_3c_an_error_inside_a_kernel_is_shown_by_its_cause(capsys, tmp_path, monkeypatch):
    import mi_envmap.maps.envmap

    def broken_source(d):
        raise InputError("the source is broken here")

    monkeypatch.setattr(mi_envmap.maps.envmap, "load_source", lambda spec, **kw: broken_source)
    status, _, err = run_cli(capsys, "convert", "builtin:test", tmp_path / "x.exr", "--to", "cube", "--res", 4)
    assert_one_error_line(status, err, "the source is broken here$")
    assert list(tmp_path.iterdir()) == []


def test_3d_a_bug_is_one_line_with_status_1(capsys, monkeypatch):
    def bug(args):
        raise ZeroDivisionError("oops")

    monkeypatch.setattr(cli_analyze, "run", bug)
    status = cli.main(["analyze"])
    err = capsys.readouterr().err
    assert status == 1 and err.count("\n") == 1 and "ZeroDivisionError: oops" in err


def test_3e_a_real_process_prints_no_traceback(tmp_path):
    result = run_process("convert", tmp_path / "missing.exr", tmp_path / "out.exr", "--to", "cube",
                         "--res", 8)
    assert_one_error_line(result.returncode, result.stderr, "no such file")
    assert result.stdout == ""


# -------------------------------------------------------- 4: heatmaps
def test_4_save_heatmap_writes_png_and_raw_exr(tmp_path):
    values = np.outer(np.linspace(1, 100, 30), np.ones(40))
    values[0, 0] = np.inf
    mask = np.ones_like(values, dtype=bool)
    mask[5:10, 5:10] = False
    files = heatmap.save_heatmap(tmp_path / "h.png", values, "A title", "units", log=True, mask=mask,
                                 cmap="magma")
    assert files == [tmp_path / "h.png", tmp_path / "h.exr"]
    assert (tmp_path / "h.png").read_bytes()[:8] == PNG_MAGIC
    raw = mio.read_image(tmp_path / "h.exr")[..., 0]
    assert np.all(np.isnan(raw[5:10, 5:10]))
    np.testing.assert_allclose(raw[mask & np.isfinite(values)], values[mask & np.isfinite(values)], rtol=1e-6)
    assert np.isinf(raw[0, 0])
    from PIL import Image

    with Image.open(tmp_path / "h.png") as im:
        assert im.size[0] > 400
    heatmap.save_heatmap(tmp_path / "flat.png", np.full((4, 4), 3.0), "flat", "sr", exr=False)
    assert not (tmp_path / "flat.exr").exists() and (tmp_path / "flat.png").exists()
    with pytest.raises(ValueError):
        heatmap.save_heatmap(tmp_path / "bad.png", np.zeros(5), "t", "u")


@pytest.mark.parametrize("shape", [(96, 96), (64, 128), (1, 100), (300, 20), (3, 4)])
def test_4c_heatmap_layout_keeps_pixels_square_and_the_bar_beside(shape):
    h, w = shape
    (fig_w, fig_h), image, bar = heatmap._figure_boxes(h, w)
    for x, y, bw, bh in (image, bar):
        assert 0.0 <= x and 0.0 <= y and x + bw <= 1.0 and y + bh <= 1.0 and bw > 0 and bh > 0
    assert (image[2] * fig_w) / (image[3] * fig_h) == pytest.approx(w / h, rel=1e-12)
    assert bar[0] > image[0] + image[2]  # right of the image, not over it
    assert bar[3] * fig_h >= min(1.5, 0.9 * image[3] * fig_h)
    # room above the image for the title
    assert (1.0 - image[1] - image[3]) * fig_h >= heatmap._TITLE - 1e-9


def test_4d_log_colour_bar_labels_are_plain_text():
    from matplotlib import ticker

    assert heatmap._plain_log_label(r"$\mathdefault{10^{-4}}$") == "10\u207b\u2074"
    assert heatmap._plain_log_label(r"$\mathdefault{2\times10^{3}}$") == "2\u00d710\u00b3"
    assert heatmap._plain_log_label("") == ""
    inner = ticker.LogFormatterSciNotation()
    plain = heatmap._plain_log_formatter(inner)
    assert [plain(x) for x in (1e-12, 0.01, 1.0, 20.0)] == ["10\u207b\u00b9\u00b2", "10\u207b\u00b2",
                                                          "10\u2070", "2\u00d710\u00b9"]
    assert all("$" not in plain(x) for x in np.geomspace(1e-5, 1e5, 23))


def test_4e_a_reused_heatmap_figure_draws_what_a_new_one_draws(tmp_path):
    """Heatmaps of one kind (shape, scale, colour map, bar arrows) are drawn on one kept
    figure (heatmap._figure); each draws the pixels that a new figure draws: every case
    drawn after the others of its kind (labels, other titles, ranges, arrows before it)
    equals the same case drawn first on a new figure. Control: another title differs."""
    from PIL import Image

    rng = np.random.default_rng(3)
    v = rng.random((24, 30)) ** 4
    cases = [dict(values2d=v, title="log a", units="radiance", log=True, vmin=1e-4),
             dict(values2d=7.0 * v, title="log b", units="sr", log=True, vmin=1e-4, labels=[(5.0, 6.0, "+X")]),
             dict(values2d=np.where(v > 0.8, np.inf, v), title="inf", units="u", mask=v > 0.05),
             dict(values2d=3.0 * v, title="linear", units="FLIP", vmin=0.0, vmax=1.0),
             dict(values2d=v + 1.0, title="auto range", units="u", labels=[(2.0, 2.0, "-Z")])]

    def drawn(name, case):
        heatmap.save_heatmap(tmp_path / name, exr=False, **case)
        with Image.open(tmp_path / name) as im:
            return np.asarray(im).copy()

    fresh = []
    for k, case in enumerate(cases):
        heatmap._figures.clear()
        fresh.append(drawn(f"fresh{k}.png", case))
    for k, case in reversed(list(enumerate(cases + cases))):
        k %= len(cases)
        np.testing.assert_array_equal(drawn(f"kept{k}.png", cases[k]), fresh[k], err_msg=cases[k]["title"])
    assert not np.array_equal(drawn("other.png", {**cases[0], "title": "log c"}), fresh[0])


def test_4b_texel_layout_follows_the_file_layout():
    n = 4
    p = get("cube")
    values = np.broadcast_to(np.arange(6.0)[:, None, None], p.shape(n))
    image, keep, labels = heatmap.layout_texels(p, values)
    (cross,) = mio.pack_layout("cube", "cross-h", np.repeat(values[..., None] + 1.0, 3, axis=-1))
    np.testing.assert_array_equal(image[keep], cross[..., 0][keep] - 1.0)
    assert keep.sum() == 6 * n * n
    assert [t for _, _, t in labels] == list(p.face_names)
    image, keep, labels = heatmap.layout_texels("paraboloid", np.ones((2, n, n)))
    assert image.shape == (n, 2 * n) and keep.all() and len(labels) == 2
    with pytest.raises(ValueError):
        heatmap.layout_texels("cube", np.ones((1, n, n)))


# ------------------------------------------------------------ 5: demo
@pytest.mark.slow
def test_5_demo_compares_every_parameterization(capsys, tmp_path):
    """The demo is a sweep of the mirror sphere under builtin:test at two texel budgets:
    at the larger, a compare of every parameterization in the emitter mode; it prints the
    compare report and the sweep's."""
    status, out, err = run_cli(capsys, "demo", "--out", tmp_path / "demo")
    assert status == 0, err
    sweep_doc = json.loads((tmp_path / "demo" / "report.json").read_text())
    assert str(tmp_path / "demo" / "report.html") in out
    assert sorted(c["res"] for c in sweep_doc["cells"]) == [8, 32]
    cell, = [c for c in sweep_doc["cells"] if c["res"] == 32 and c["environment"].endswith("test")]
    folder = tmp_path / "demo" / "cells" / cell["key"]
    report = json.loads((folder / "report.json").read_text())
    assert report["settings"]["source"] == "builtin:test"
    assert report["statistics"]["regions"]["concentrated"]["pixels"] > 0  # the sun is apart
    names = {(c["param"], c["mode"]) for c in report["configurations"]}
    assert names == {(p, "emitter") for p in NAMES}
    texels = {c["texels"] for c in report["configurations"]}
    assert max(texels) / min(texels) < 1.05  # equal texel count
    assert str(folder / "report.html") in out


# A signal while the program is still importing its command line (a second or more on a
# busy machine): the import is made to receive SIGINT, deterministically.
_SIGNAL_DURING_IMPORT = """
import importlib.abc, os, signal, sys, time
class SignalOnImport(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path, target=None):
        if name == "mi_envmap.cli":
            os.kill(os.getpid(), signal.SIG{sig})
            time.sleep(0.5)
        return None
sys.meta_path.insert(0, SignalOnImport())
sys.argv = ["mi-envmap", "--help"]
{entry}
"""


@pytest.mark.parametrize("sig, status, word", [("INT", 130, "interrupted"), ("TERM", 143, "terminated")])
def test_signal_while_the_program_starts_is_one_line(sig, status, word):
    """The program's entry point (mi_envmap.entry, what ``mi-envmap`` and ``python -m
    mi_envmap`` run) ends a signal during start-up with the one line and its status.
    Control: calling mi_envmap.cli.main the old way shows Python's traceback instead."""
    def run(entry):
        code = _SIGNAL_DURING_IMPORT.format(sig=sig, entry=entry)
        return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)

    r = run("from mi_envmap.entry import main; main()")
    assert (r.returncode, r.stderr) == (status, f"mi-envmap: error: {word}\n")
    old = run("from mi_envmap.cli import main; sys.exit(main())")
    assert old.returncode != status and f"mi-envmap: error: {word}" not in old.stderr
