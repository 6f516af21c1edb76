"""``mi-envmap fit`` (issue 21, first cut).

1. On the mirror sphere from six views, a cube map fit whose truth is a cube map of that
   very grid: the training loss falls well below its start, every face's texels and the
   direction-space error come near the truth; control: with the steps of face 0 cut (its
   step weight 0), face 0 stays at its start, and its error, the direction-space error
   and the loss stay above the plain fit's.
2. Preconditioning: the step weights are the texel solid angles over their mean (equal
   area: all 1; lat-long: unequal), and 1 without it. 2b: the held-out views are distinct,
   spread over the list and never the scene's own camera.
3. The CLI end to end on a tiny fit: report.json holds every figure of every cell with a
   95 % interval that is the t interval of the K fits' values, report.csv a row per cell
   and figure, loss_curves.png and maps.png; control: two fits with different seeds
   differ, so the interval is not a point; equal area's preconditioned fits agree with
   its plain ones within the interval. 3b (slow): the figures of two disjoint seed sets
   (--seed 0 and 1, K = 3 each) agree within their intervals.
4. Bad input gets one line and exit status 2: steps < 1, a budget a parameterization
   cannot hold, a scene without shapes, a held-out share that leaves no training view;
   4b: an output folder holding a file of the user's is refused and left as it was.
5. The best map a grid can hold (mi_envmap.measure.projection): of a truth baked into that
   very grid, that map (error ~0; control: 0.9 x it reads 0.1); 5b: of a finer map file,
   no worse than the bake (and any other map of the grid worse); 5c: the linear
   quadrature's errors are direction_error's (total, and the rest outside a sun's cones).
   5d: with a sun, the best map of the rest is best outside the cones, not over the sphere.
6. Steps to reach a target (inf when never; the cell's value inf then), rankings with ties
   (6b: cells whose fits do not separate share a group; a cell that never reaches a step
   target is named apart), and the texels-needed table (6c: the smallest budget below E).
7. Preconditioning (Adam's update x solid angle / mean): lat-long's preconditioned fit
   parts from its plain one (control), equal-area's is the same fit.
"""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest

from mi_envmap.inverse import fit, fit_cells, fit_results
from mi_envmap import io
from mi_envmap.measure import stats
from mi_envmap import param as params
from mi_envmap.maps.envmap import EnvMap, bake, load_source
from mi_envmap.measure import projection
from mi_envmap.measure.directions import direction_error
from support import ROOT, run_cli, assert_one_error_line


SCENES = ROOT / "scenes"
#: Steps of the convergence test (its loss falls about 10x in 30 steps at lr 0.2).
STEPS = 24


@pytest.fixture(scope="module")
def baked_truth_fit(tmp_path_factory):
    """A prepared fit of the mirror sphere whose truth is a random cube map of the grid
    the fit uses (4 x 4 per face), with its references: (Fit, references, truth texels)."""
    folder = tmp_path_factory.mktemp("fit")
    truth = (0.2 + np.random.default_rng(0).uniform(0.0, 1.0, params.get("cube").shape(4) + (3,))).astype(np.float32)
    io.write_map(folder / "truth.exr", "cube", truth)
    settings = fit.Settings(scene=f"{SCENES}/mirror_sphere.xml", out=str(folder / "out"), params=("cube",), res=(4,),
                            views=6, holdout=1, steps=STEPS, spp=2, ref_spp=64, eval_spp=4, seeds=2, width=16,
                            height=16, lr=0.2, source=str(folder / "truth.exr"))
    prepared = fit.prepare(settings)
    with prepared.folder:
        refs = fit.render_references(prepared)[0]
    return prepared, refs, truth


def _face_errors(texels, truth):
    return np.sqrt(np.mean((texels - truth) ** 2, axis=(1, 2, 3)))


def _direction_error(texels, truth):
    return direction_error(EnvMap("cube", texels), EnvMap("cube", truth), grid=64).total.relative


@pytest.fixture(scope="module")
def plain_result(baked_truth_fit):
    prepared, refs, _ = baked_truth_fit
    return fit.run_fit(prepared, refs, fit.fit_scene(prepared, prepared.cells[0]), prepared.cells[0], 0)


def test_1_a_fit_recovers_a_truth_its_grid_holds(baked_truth_fit, plain_result):
    prepared, refs, truth = baked_truth_fit
    start = np.full_like(truth, refs[prepared.training].mean())
    losses = np.array(plain_result["losses"])
    assert losses[-3:].mean() < 0.25 * losses[0]
    assert (_face_errors(plain_result["texels"], truth) < 0.6 * _face_errors(start, truth)).all()
    assert _direction_error(plain_result["texels"], truth) < 0.5 * _direction_error(start, truth)


def test_1b_control_a_face_without_steps_is_not_recovered(baked_truth_fit, plain_result, monkeypatch):
    prepared, refs, truth = baked_truth_fit
    plain = fit.step_weights

    def face_0_cut(p, resolution, preconditioned):
        weights = plain(p, resolution, preconditioned).copy()
        weights[0] = 0.0
        return weights

    monkeypatch.setattr(fit, "step_weights", face_0_cut)
    result = fit.run_fit(prepared, refs, fit.fit_scene(prepared, prepared.cells[0]), prepared.cells[0], 0)
    start = np.float32(refs[prepared.training].mean())
    assert np.all(result["texels"][0] == start)
    assert _face_errors(result["texels"], truth)[0] > 2.0 * _face_errors(plain_result["texels"], truth)[0]
    assert _direction_error(result["texels"], truth) > 1.5 * _direction_error(plain_result["texels"], truth)
    assert np.mean(result["losses"][-3:]) > np.mean(plain_result["losses"][-3:])


def test_2_preconditioning_weights_are_relative_solid_angles():
    for name in ("latlong", "equiarea", "cube"):
        n = 8
        plain = fit.step_weights(name, n, False)
        weights = fit.step_weights(name, n, True)[..., 0]
        omega = params.get(name).texel_solid_angles(n)
        assert np.all(plain == 1.0)
        np.testing.assert_allclose(weights, omega / omega[omega > 0].mean(), rtol=1e-6)
        assert weights[omega > 0].mean() == pytest.approx(1.0, rel=1e-6)
    equal_area = fit.step_weights("equiarea", 8, True)
    assert np.ptp(equal_area) < 1e-5
    assert np.ptp(fit.step_weights("latlong", 8, True)) > 0.5  # control: lat-long's do differ


@pytest.mark.parametrize("views, holdout", [(2, 1), (6, 1), (6, 2), (7, 6)])
def test_2b_held_out_views_are_distinct_spread_and_never_the_scenes_camera(views, holdout):
    layout = fit.Fit(settings=SimpleNamespace(holdout=holdout), root=None, environment=None, spec="", source=None,
                     resolutions={}, folder=None, sensors=[None] * views, integrator=None)
    heldout, training = layout.heldout, layout.training
    assert len(set(heldout)) == holdout and 0 not in heldout
    assert sorted(heldout + training) == list(range(views))
    if holdout == 1:
        assert heldout == [views // 2]  # control: not simply the last view


def test_3_cli_writes_every_figure_with_its_interval(capsys, tmp_path):
    out = tmp_path / "out"
    status, stdout, err = run_cli(capsys, "fit", f"{SCENES}/fit_spheres.xml", "--out", out, "--params", "cube",
                                  "equiarea", "--res", 2, 3, "--views", 2, "--steps", 2, "--seeds", 2, "--width", 8,
                                  "--height", 6, "--ref-spp", 8, "--eval-spp", 2, "--spp", 1, "--precondition",
                                  "--target-error", 10)
    assert status == 0, err
    report = json.loads((out / "report.json").read_text())
    names = [c["name"] for c in report["cells"]]
    assert names == [f"{p}@{r}{pre}" for r in (2, 3) for p in ("cube", "equiarea") for pre in ("", "-preconditioned")]
    for cell in report["cells"]:
        assert set(cell["figures"]) == set(fit.FIGURES)
        assert len(cell["losses"]) == 2 and all(len(curve) == 2 for curve in cell["losses"])
        assert len(cell["errors"]) == 2 and all(len(curve) == 2 for curve in cell["errors"])
        assert cell["figures"]["steps_to_error"]["fits"] == [1.0, 1.0]  # E = 10: reached at once
        for name, figure in cell["figures"].items():
            if "inf" in figure["fits"]:
                assert figure["value"] == figure["high"] == "inf"
                continue
            again = stats.interval(stats.pair_values(figure["fits"]))
            assert figure["low"] <= figure["value"] <= figure["high"]
            assert (figure["value"], figure["low"], figure["high"]) == pytest.approx(
                (again.value, again.low, again.high))
        errors = cell["figures"]["image_mse_train"]["fits"]
        assert errors[0] != errors[1]  # control: the fits' seeds differ, so does their error
        assert cell["grid"]["best"]["total"] <= cell["grid"]["bake"]["total"] + 1e-6
    by_name = {c["name"]: c["figures"] for c in report["cells"]}
    for name in ("image_mse_train", "direction_error_truth", "direction_error_bake"):
        plain, pre = by_name["equiarea@2"][name], by_name["equiarea@2-preconditioned"][name]
        assert pre["low"] <= plain["value"] <= pre["high"]  # equal area: its step weights are all 1
    assert set(report["rankings"]) == {"2", "3"}
    ranked = report["rankings"]["2"]["direction_error_truth"]
    assert sorted(m for g in ranked["groups"] for m in g["members"]) == sorted(names[:4])
    table = report["texels_needed"]
    assert table["target"] == 10 and table["budgets"] == [2, 3] and len(table["rows"]) == 4
    assert all(row["grid"]["budget"] == 2 for row in table["rows"])  # E = 10: the smallest budget holds it
    rows = (out / "report.csv").read_text().splitlines()
    assert len(rows) == 1 + 8 * len(fit.FIGURES)
    assert all((out / name).read_bytes().startswith(b"\x89PNG") for name in ("loss_curves.png", "maps.png"))
    page = (out / "report.html").read_text()
    assert "loss_curves.png" in page and "maps.png" in page and "Texels needed" in page
    assert ranked["text"] in page.replace("&lt;", "<")
    assert "report:" in stdout and "--res 2, direction_error_truth:" in stdout


@pytest.mark.slow
def test_3b_two_disjoint_seed_sets_agree_within_their_intervals(tmp_path):
    runs = [fit_cells.run(fit.Settings(scene=str(ROOT / "scenes" / "fit_spheres.xml"), out=str(tmp_path / f"seed{seed}"),
                                 params=("cube", "latlong"), res=(2,), views=3, steps=6, spp=2, ref_spp=32, eval_spp=4,
                                 seeds=3, seed=seed, width=12, height=8))
            for seed in (0, 1)]
    first, second = ({c["name"]: c["figures"] for c in r["cells"]} for r in runs)
    for cell, figures in first.items():
        for name in set(fit.FIGURES) - {"seconds_per_step"}:  # wall time is the machine's, not the fit's
            a, b = figures[name], second[cell][name]
            assert a["low"] <= b["high"] and b["low"] <= a["high"], (cell, name, a, b)
            if not name.startswith("steps_to"):  # step counts are integers, often alike
                assert a["fits"] != b["fits"]  # control: the seed sets are disjoint, the fits differ


def _no_shapes_scene(tmp_path):
    path = tmp_path / "empty.xml"
    path.write_text("""<scene version="3.0.0">
    <sensor type="perspective"><film type="hdrfilm"><integer name="width" value="8"/>
        <integer name="height" value="8"/></film></sensor>
    <emitter type="latlong_envmap"><string name="source" value="builtin:test"/>
        <integer name="resolution" value="8"/></emitter>
</scene>""")
    return path


@pytest.mark.parametrize("case, pattern", [
    (["--steps", "0"], "--steps"),
    (["--res", "100000", "--params", "latlong"], "latlong cannot hold"),
    (["--views", "2", "--holdout", "2"], "no training view"),
    (["--res", "4", "2", "4"], "--res: 4 given twice"),
    ("no shapes", "no shapes"),
])
def test_4_bad_input_is_one_line_and_status_2(capsys, tmp_path, case, pattern):
    scene = _no_shapes_scene(tmp_path) if case == "no shapes" else f"{SCENES}/fit_spheres.xml"
    extra = [] if case == "no shapes" else case
    status, _, err = run_cli(capsys, "fit", scene, "--out", tmp_path / "out", *extra)
    assert_one_error_line(status, err, pattern)
    assert not (tmp_path / "out").exists()


def test_4b_a_folder_holding_the_users_file_is_refused_and_left_as_it_was(capsys, tmp_path):
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "notes.txt").write_text("mine")
    status, _, err = run_cli(capsys, "fit", ROOT / "scenes" / "fit_spheres.xml", "--out", tmp_path / "out")
    assert_one_error_line(status, err, "notes.txt, which mi-envmap did not write")
    assert [p.name for p in (tmp_path / "out").iterdir()] == ["notes.txt"]
    assert (tmp_path / "out" / "notes.txt").read_text() == "mine"


def _random_map(name, n, seed):
    shape = params.get(name).shape(n) + (3,)
    return (0.2 + np.random.default_rng(seed).uniform(0.0, 1.0, shape)).astype(np.float32)


@pytest.mark.parametrize("name, n", [("cube", 4), ("latlong", 4), ("octahedral", 6)])
def test_5_the_best_map_of_a_truth_the_grid_holds_is_that_map(name, n):
    truth = _random_map(name, n, 1)
    quadrature = projection.linear_quadrature(EnvMap(name, truth), name, n, grid=96, cone_grid=(16, 32))
    best = quadrature.projection()
    valid = params.get(name).texel_solid_angles(n) > 0
    np.testing.assert_allclose(best[valid], truth[valid], rtol=1e-5, atol=1e-6)
    assert quadrature.relative_errors(best)["total"] < 1e-5
    assert quadrature.relative_errors(0.9 * truth)["total"] == pytest.approx(0.1, rel=1e-4)  # control


@pytest.mark.parametrize("name, n", [("cube", 4), ("latlong", 4), ("sphere", 6)])
def test_5b_the_best_map_beats_the_bake_of_a_finer_map_file(name, n):
    source = EnvMap(params.get("cube").name, _random_map("cube", 12, 2))
    quadrature = projection.linear_quadrature(source, name, n, grid=96, cone_grid=(16, 32))
    best = quadrature.relative_errors(quadrature.projection())["total"]
    baked = quadrature.relative_errors(bake(source, name, n, samples=8).texels)["total"]
    free = quadrature.relative_errors(quadrature.projection(nonnegative=False))["total"]
    assert 0.05 < best <= baked  # the grid cannot hold this truth; the bake is one of its maps
    assert free <= best * (1 + 1e-6)  # the bound can only cost
    other = _random_map(name, n, 3)  # control: any other map of the grid is worse
    assert quadrature.relative_errors(other)["total"] > best


@pytest.mark.parametrize("source", ["builtin:test", "map"])
def test_5c_the_linear_quadrature_is_direction_errors(source):
    """relative_errors of a map is direction_error's relative total and the fit's rest
    figure, on a source with a sun (its cones) and on a map file; control: other texels differ."""
    truth = load_source(source) if source != "map" else EnvMap("cube", _random_map("cube", 8, 4))
    texels = _random_map("latlong", 4, 5)
    quadrature = projection.linear_quadrature(truth, "latlong", 4, grid=64, cone_grid=(16, 32))
    error = direction_error(EnvMap("latlong", texels), truth, grid=64, cone_grid=(16, 32))
    region = error.rest if source != "map" else error.total
    rest = (region.squared_error / region.squared_radiance) ** 0.5
    got = quadrature.relative_errors(texels)
    assert got["total"] == pytest.approx(error.total.relative, rel=1e-5)
    assert got["rest"] == pytest.approx(rest, rel=1e-5)
    assert quadrature.has_cones == (source != "map")
    assert quadrature.relative_errors(1.5 * texels)["total"] != pytest.approx(error.total.relative, rel=1e-3)


def _cell(name, budget, texels, values, best=0.1, preconditioned=False):
    figures = {f: fit_results.summarise(values) for f in ("direction_error_truth", "direction_error_truth_rest")}
    return {"name": f"{name}@{budget}", "param": name, "budget": budget, "preconditioned": preconditioned,
            "texels": texels, "figures": figures, "grid": {"best": {"total": best, "rest": best}}}


def test_6_steps_to_a_target_and_never():
    assert fit_results.first_below([1.0, 0.6, 0.4, 0.3], 0.5) == 3.0
    assert fit_results.first_below([1.0, 0.6], 0.5) == float("inf")  # control: never below
    finite = fit_results.summarise([3.0, 5.0, 4.0])
    assert finite["low"] < finite["value"] == 4.0 < finite["high"]
    never = fit_results.summarise([3.0, float("inf"), 4.0])
    assert never["value"] == never["high"] == float("inf") and never["low"] == 3.0


def test_6b_rankings_tie_what_the_fits_do_not_separate():
    cells = [_cell("a", 4, 96, [0.10, 0.11, 0.12, 0.11]), _cell("b", 4, 96, [0.30, 0.32, 0.31, 0.33]),
             _cell("c", 4, 96, [0.28, 0.40, 0.25, 0.36]), _cell("d", 4, 96, [0.2, 0.3, float("inf"), 0.2])]
    ranking = fit_results.rank_cells(cells, ("direction_error_truth",))["4"]["direction_error_truth"]
    positions = {m: g for g, group in enumerate(ranking["groups"]) for m in group["members"]}
    assert positions["a@4"] < positions["b@4"]  # separated: every fit of a below every fit of b
    assert positions["c@4"] == positions["b@4"]  # control: c's fits do not separate it from b's
    assert ranking["never"] == ["d@4"] and "d@4" not in positions


def test_6c_texels_needed_reads_the_smallest_budget_below_e():
    cells = [_cell("a", 4, 96, [0.6, 0.62, 0.61], best=0.3), _cell("a", 8, 384, [0.2, 0.22, 0.21], best=0.1),
             _cell("b", 4, 96, [0.45, 0.9, 0.1], best=0.5), _cell("b", 8, 384, [0.7, 0.72, 0.71], best=0.45)]
    rows = {r["param"]: r for r in fit_results.texels_needed(cells, 0.4)["rows"]}
    assert rows["a"]["fit"] == {"budget": 8, "texels": 384} and rows["a"]["grid"] == {"budget": 4, "texels": 96}
    assert rows["b"]["fit"] is None and rows["b"]["grid"] is None  # control: no budget gets b below 0.4
    assert rows["b"]["fit_mean"] is None and rows["a"]["fit_mean"]["budget"] == 8


@pytest.fixture(scope="module")
def two_grid_fit(tmp_path_factory):
    """A prepared fit of the mirror sphere at one budget on the lat-long and the equal-area
    grids (truth builtin:test), with fit 0's references."""
    folder = tmp_path_factory.mktemp("fit2")
    settings = fit.Settings(scene=f"{SCENES}/mirror_sphere.xml", out=str(folder / "out"), params=("latlong", "equiarea"),
                            res=(3,), views=4, holdout=1, steps=6, spp=2, ref_spp=16, eval_spp=2, seeds=2, width=12,
                            height=12, source="builtin:test")
    prepared = fit.prepare(settings)
    with prepared.folder:
        refs = fit.render_references(prepared)[0]
    return prepared, refs


@pytest.mark.parametrize("name, differ", [("latlong", True), ("equiarea", False)])
def test_7_preconditioned_and_plain_differ_on_latlong_and_agree_on_equal_area(two_grid_fit, name, differ):
    """Preconditioning scales Adam's update per texel by its solid angle over the mean: on
    lat-long (solid angles unequal) the fits part, on equal-area (all alike) they are the
    same fit; the control is the lat-long case."""
    prepared, refs = two_grid_fit
    n = prepared.resolutions[3][name]
    plain, pre = fit.Cell(name, 3, n, False), fit.Cell(name, 3, n, True)
    results = [fit.run_fit(prepared, refs, fit.fit_scene(prepared, c), c, 0)["texels"] for c in (plain, pre)]
    valid = params.get(name).texel_solid_angles(n) > 0
    change = np.abs(results[1] - results[0])[valid].max() / np.abs(results[0][valid]).max()
    assert (change > 0.05) if differ else (change < 1e-3), change


def test_5d_the_best_map_of_the_rest_is_best_outside_the_sun():
    """With a sun, the projection over the rest beats the sphere's best map on the rest
    figure, and loses to it over the sphere (each is best for its own region)."""
    quadrature = projection.linear_quadrature(load_source("builtin:test"), "cube", 4, grid=64, cone_grid=(16, 32))
    whole, rest = (quadrature.relative_errors(quadrature.projection(region=r)) for r in ("total", "rest"))
    assert rest["rest"] < 0.9 * whole["rest"]
    assert whole["total"] < rest["total"]


# 8. the fits as cached units of work (mi_envmap.jobs), wherever they run -----------------------
def _tiny(out, **kw):
    base = dict(scene=str(SCENES / "fit_spheres.xml"), out=str(out), params=("cube", "equiarea"), res=(2,), views=2,
                steps=2, spp=1, ref_spp=8, eval_spp=2, seeds=2, width=8, height=6)
    return fit.Settings(**{**base, **kw})


def _figures(results) -> dict:
    """Every cell's figures and curves but wall times (the machine's, not the fit's)."""
    return {c["name"]: ({f: v for f, v in c["figures"].items() if f != "seconds_per_step"}, c["losses"],
                        c["errors"], c["grid"]) for c in results["cells"]}


def _numbers(tree) -> list:
    if isinstance(tree, dict):
        return [x for k in sorted(tree) for x in [k, *_numbers(tree[k])]]
    if isinstance(tree, (list, tuple)):
        return [x for v in tree for x in _numbers(v)]
    return [tree]


def _assert_same_fits(a, b) -> None:
    """The figures and curves of two runs agree to float32 rounding: the gradient's sums
    are atomic adds of threads in any order (the same run twice differs by ~1e-9
    relative on 16 x 12 images after 6 steps; bit for bit on the tiny ones here)."""
    x, y = _numbers(_figures(a)), _numbers(_figures(b))
    assert [v for v in x if isinstance(v, str)] == [v for v in y if isinstance(v, str)]
    np.testing.assert_allclose([float(v) for v in x if not isinstance(v, str)],
                               [float(v) for v in y if not isinstance(v, str)], rtol=1e-6, atol=1e-9)


@pytest.fixture(scope="module")
def serial_fit(tmp_path_factory):
    out = tmp_path_factory.mktemp("serial") / "out"
    return out, fit_cells.run(_tiny(out))


def test_8_a_rerun_reuses_every_fit_and_more_fits_add_only_theirs(serial_fit, tmp_path):
    out, serial = serial_fit
    assert len(serial["run"]["computed"]) == 4 and serial["run"]["cached"] == []
    again = fit_cells.run(_tiny(out))  # the same folder: resumed, nothing computed
    assert again["run"]["computed"] == [] and sorted(again["run"]["cached"]) == sorted(serial["run"]["computed"])
    assert _figures(again) == _figures(serial)
    more = fit_cells.run(_tiny(out, seeds=3))  # fit k is the same whatever K: only k = 2 is new
    assert len(more["run"]["computed"]) == 2 and len(more["run"]["cached"]) == 4
    for cell in more["cells"]:
        assert cell["losses"][:2] == _figures(serial)[cell["name"]][1]
    other = fit_cells.run(_tiny(tmp_path / "seed", seed=1))  # control: other seeds, other figures
    with pytest.raises(AssertionError):
        _assert_same_fits(other, serial)


@pytest.mark.slow
def test_8a_two_local_jobs_give_the_serial_figures(serial_fit, tmp_path):
    out, serial = serial_fit
    jobs = fit_cells.run(_tiny(tmp_path / "jobs", jobs=2))
    assert sorted(jobs["run"]["computed"]) == sorted(serial["run"]["computed"])
    _assert_same_fits(jobs, serial)
    for key in serial["run"]["computed"]:
        np.testing.assert_allclose(np.load(tmp_path / "jobs" / "cells" / key / "texels.npy"),
                                   np.load(out / "cells" / key / "texels.npy"), rtol=1e-6, atol=1e-9)


@pytest.mark.slow
def test_8b_a_dask_cluster_gives_the_serial_figures(serial_fit, tmp_path):
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                      host="127.0.0.1") as cluster:
        dask_run = fit_cells.run(_tiny(tmp_path / "dask", scheduler=cluster.scheduler_address))
    assert len(dask_run["run"]["computed"]) == 4
    _assert_same_fits(dask_run, serial_fit[1])


def test_8c_a_damaged_cell_is_computed_again(serial_fit, tmp_path):
    import shutil

    out = tmp_path / "copy"
    shutil.copytree(serial_fit[0], out)
    key = serial_fit[1]["run"]["computed"][0]
    (out / "cells" / key / "texels.npy").write_bytes(b"edited")
    with pytest.warns(UserWarning, match="does not match its checksum"):
        again = fit_cells.run(_tiny(out))
    assert again["run"]["computed"] == [key]
    _assert_same_fits(again, serial_fit[1])


@pytest.mark.parametrize("extra, pattern", [
    (["--jobs", "0"], "must be >= 1"),
    (["--jobs", "2", "--scheduler", "tcp://127.0.0.1:9"], "choose one"),
    (["--scheduler", "nonsense://x"], "not a scheduler address"),
    (["--scheduler", "tcp://127.0.0.1:9"], "no Dask scheduler answered"),
])
def test_8d_bad_workers_are_one_line_and_status_2(capsys, tmp_path, extra, pattern):
    status, _, err = run_cli(capsys, "fit", SCENES / "fit_spheres.xml", "--out", tmp_path / "out", "--params", "cube",
                             "--res", 2, "--views", 2, "--steps", 1, "--seeds", 2, "--width", 4, "--height", 4,
                             "--ref-spp", 2, "--eval-spp", 1, "--spp", 1, *extra)
    assert_one_error_line(status, err, pattern)
    assert not (tmp_path / "out" / "cells").exists()
