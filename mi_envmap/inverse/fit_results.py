"""What ``mi-envmap fit`` makes of its cells: intervals, rankings with ties, steps to reach a
target, the texels needed to reach one, and the files it writes.

A *cell* here is the dict :func:`mi_envmap.inverse.fit_cells.run` makes of its K fits: its ``name``,
``param``, ``budget`` (``--res``), ``preconditioned``, ``texels`` (stored), ``grid`` (the
errors of the best map its grid can hold), ``figures`` (name -> :func:`summarise` of its K
fits), ``losses`` and ``errors`` (per fit, per step). Fit k of every cell uses the same
seeds (common random numbers), so the cells of one budget are compared pairwise, fit
against fit.

* :func:`summarise`: the mean of the K fits' values with its 95 % t interval
  (:func:`mi_envmap.measure.stats.pair_values`, :func:`~mi_envmap.measure.stats.interval`).
  A step count is ``inf`` where a fit never reached its target: if any fit did not, the
  cell's value and upper end are ``inf`` and its lower end the smallest of the fits'.
* :func:`rank_cells`: per budget and figure, :func:`mi_envmap.measure.stats.rank` over the
  cells (lower is better; a tie where the paired differences are not significant after
  Holm's correction), as compare ranks its configurations; cells with a fit that never
  reached a step target are left out of that figure's ranking and named after it.
* :func:`texels_needed`: per parameterization (and preconditioning), the smallest budget
  of the run whose ``direction_error_truth_rest`` (concentrated light apart: a sun of a
  few texels is no coarse grid's to hold) interval lies wholly below the target E, the
  smallest whose mean does, and the smallest whose grid can hold the truth to E at all
  (its best map's error outside the cones below E).
"""

from __future__ import annotations

import csv
import html
import io as text_io
import json
import math
from pathlib import Path

import numpy as np

from .. import io, report
from ..measure import stats

__all__ = ["summarise", "first_below", "rank_cells", "texels_needed", "csv_text", "html_text", "write_outputs",
           "FILES"]

#: What :func:`write_outputs` writes, by key.
FILES = {"json": "report.json", "csv": "report.csv", "html": "report.html", "curves": "loss_curves.png",
         "maps": "maps.png"}


def summarise(values) -> dict:
    """The mean of K fits' values of one figure with its 95 % t interval over the fits.

    Parameters
    ----------
    values : sequence of float
        K >= 2 values, finite or +inf (a step target never reached).

    Returns
    -------
    dict
        :meth:`mi_envmap.measure.stats.Estimate.to_dict` and ``fits`` (the values); with an
        infinite value: ``value`` and ``high`` inf, ``low`` the smallest value, NaN
        standard error.
    """
    v = [float(x) for x in values]
    if all(math.isfinite(x) for x in v):
        return {**stats.interval(stats.pair_values(v)).to_dict(), "fits": v}
    return {"value": math.inf, "low": min(v), "high": math.inf, "standard_error": math.nan,
            "level": stats.DEFAULT_LEVEL, "method": "never reached by every fit", "fits": v}


def first_below(curve, threshold: float) -> float:
    """The first step (1-based) whose value in ``curve`` (per step) is below ``threshold``;
    inf where none is."""
    below = np.flatnonzero(np.asarray(curve, dtype=np.float64) < threshold)
    return float(below[0] + 1) if below.size else math.inf


def rank_cells(cells: list, figures) -> dict:
    """Per budget (str of ``--res``) and figure, the ranking of its cells.

    Returns
    -------
    dict
        ``{budget: {figure: Ranking.to_dict() + {"never": [names]}}}``; a figure none of
        whose cells has every fit finite is left out.
    """
    out = {}
    for budget in dict.fromkeys(c["budget"] for c in cells):
        mine = [c for c in cells if c["budget"] == budget]
        out[str(budget)] = {}
        for f in figures:
            finite = {c["name"]: stats.pair_values(c["figures"][f]["fits"]) for c in mine
                      if all(math.isfinite(v) for v in c["figures"][f]["fits"])}
            if finite:
                never = [c["name"] for c in mine if c["name"] not in finite]
                out[str(budget)][f] = {**stats.rank(finite).to_dict(), "never": never}
    return out


def _first(rows: list, ok) -> dict | None:
    hit = next((r for r in rows if ok(r)), None)
    return None if hit is None else {"budget": hit["budget"], "texels": hit["texels"]}


def texels_needed(cells: list, target: float) -> dict:
    """The table "texels needed to recover the environment to error E" (module docstring).

    Returns
    -------
    dict
        ``target`` (E), ``budgets`` (the run's, ascending) and per row (parameterization,
        preconditioned): ``fit`` (interval wholly below E), ``fit_mean`` (mean below E),
        ``grid`` (best map below E), each ``{"budget", "texels"}`` of the smallest such
        budget or None where no budget of the run reaches it.
    """
    rows = []
    for key in dict.fromkeys((c["param"], c["preconditioned"]) for c in cells):
        mine = sorted((c for c in cells if (c["param"], c["preconditioned"]) == key), key=lambda c: c["texels"])
        error = [dict(budget=c["budget"], texels=c["texels"], e=c["figures"]["direction_error_truth_rest"],
                      best=c["grid"]["best"]["rest"]) for c in mine]
        rows.append({"param": key[0], "preconditioned": key[1],
                     "fit": _first(error, lambda r: r["e"]["high"] < target),
                     "fit_mean": _first(error, lambda r: r["e"]["value"] < target),
                     "grid": _first(error, lambda r: r["best"] < target)})
    return {"target": target, "budgets": sorted({c["budget"] for c in cells}), "rows": rows}


def csv_text(results: dict, figures) -> str:
    """report.csv: one row per cell and figure."""
    out = text_io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(["cell", "param", "budget", "preconditioned", "resolution", "texels", "figure", "value", "low",
                     "high"])
    for c in results["cells"]:
        for name in figures:
            e = c["figures"][name]
            writer.writerow([c["name"], c["param"], c["budget"], c["preconditioned"], c["resolution"], c["texels"],
                             name, *(report.csv_value(e[x]) for x in ("value", "low", "high"))])
    return out.getvalue()


def _pyplot():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def draw_curves(results: dict, target) -> None:
    """loss_curves.png: per budget (columns), the mean training loss and the mean
    ``direction_error_truth_rest`` of every cell per step (rows; log scale), band: the K
    fits' range (min to max)."""
    plt = _pyplot()
    budgets = list(dict.fromkeys(c["budget"] for c in results["cells"]))
    fig, axes = plt.subplots(2, len(budgets), figsize=(6.5 * len(budgets), 8), dpi=100, squeeze=False)
    for col, budget in enumerate(budgets):
        for row, (key, label) in enumerate((("losses", "training loss (MSE)"),
                                            ("errors", "direction_error_truth_rest"))):
            ax = axes[row, col]
            for c in (c for c in results["cells"] if c["budget"] == budget):
                curves = np.asarray(c[key], dtype=np.float64)
                steps = np.arange(1, curves.shape[1] + 1)
                line, = ax.plot(steps, curves.mean(axis=0), label=c["name"], lw=1.2)
                ax.fill_between(steps, curves.min(axis=0), curves.max(axis=0), color=line.get_color(), alpha=0.15)
            ax.set(xlabel="step", ylabel=label, yscale="log", title=f"--res {budget}: {label} (band: K fits)")
            ax.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(target, format="png")
    plt.close(fig)


def draw_maps(previews: dict, target, columns: int = 4) -> None:
    """maps.png: the lat-long previews in a grid, the truth first, at one exposure (the
    truth's 99th percentile maps to white), sRGB."""
    plt = _pyplot()
    white = max(float(np.percentile(previews["truth"], 99.0)), 1e-6)
    rows = -(-len(previews) // columns)
    fig, axes = plt.subplots(rows, columns, figsize=(3.2 * columns, 1.9 * rows), dpi=100, squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for ax, (name, texels) in zip(axes.ravel(), previews.items()):
        ax.imshow(io.linear_to_srgb(np.clip(texels / white, 0.0, None)))
        ax.set_title(name, fontsize=8)
    fig.tight_layout()
    fig.savefig(target, format="png")
    plt.close(fig)


def write_outputs(results: dict, previews: dict, out, figures) -> dict:
    """report.json, report.csv, report.html, loss_curves.png and maps.png (:data:`FILES`),
    all or nothing (:func:`mi_envmap.io.write_atomic`). Returns key -> path."""
    out = Path(out)
    text = json.dumps(report.json_ready(results), indent=1, allow_nan=False) + "\n"
    writers = {"json": lambda tmp: tmp.write_text(text, encoding="utf-8"),
               "csv": lambda tmp: tmp.write_text(csv_text(results, figures), encoding="utf-8"),
               "html": lambda tmp: tmp.write_text(html_text(results, figures), encoding="utf-8"),
               "curves": lambda tmp: draw_curves(results, tmp),
               "maps": lambda tmp: draw_maps(previews, tmp)}
    written = io.write_atomic([(out / FILES[k], w) for k, w in writers.items()])
    return dict(zip(writers, written))


def html_text(results: dict, figures) -> str:
    """report.html, in the style of compare's (:data:`mi_envmap.report.REPORT_CSS`): per
    budget a table of every cell's figures with their intervals and ranks, the rankings,
    the texels-needed table, what each grid can hold, the curves and the maps, the
    settings and rules."""
    s = results["settings"]
    parts = ["<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
             "<title>mi-envmap fit report</title>", f"<style>{report.REPORT_CSS}</style></head><body>",
             "<h1>mi-envmap fit report</h1>",
             f"<p>{html.escape(str(s['scene']))} under {html.escape(str(s['source']))}: K = {s['seeds']} fits per "
             f"cell, {s['steps']} steps, budgets --res {html.escape(' '.join(map(str, s['res'])))}. Each value is "
             "the mean over the K fits with its 95 % t interval under it; the rank after it is its group in that "
             "budget's ranking of the figure (1 best; a shared number: tied, the data do not separate them).</p>"]
    for budget in results["rankings"]:
        parts.append(_figures_table(results, budget, figures))
    parts += [_rankings_list(results), _texels_needed_html(results["texels_needed"]), _grid_table(results),
              "<h2>Curves</h2>", f"<img class='sheet' src='{report.html_src(FILES['curves'])}' alt='loss curves'>",
              "<h2>Maps</h2><p>Lat-long previews of the truth and of each cell's first fit, at one exposure.</p>",
              f"<img class='sheet' src='{report.html_src(FILES['maps'])}' alt='recovered maps'>",
              "<h2>Settings</h2>", report.kv_table_html(s), "<h2>Rules</h2>", report.kv_table_html(results["rules"]),
              "<h2>Views</h2>", report.kv_table_html(results["views"]),
              f"<p>Run time {results['seconds']:.1f} s.</p></body></html>\n"]
    return "\n".join(p for p in parts if p)


def _short(v) -> str:
    f = float(v)
    return "∞" if f == math.inf else ("nan" if math.isnan(f) else f"{f:.3g}")


def _rank_labels(ranking: dict) -> dict:
    """Name -> its group's number (1 first) in a ranking, '≈ truth' for that group."""
    labels, number = {}, 0
    for g in ranking["groups"]:
        if not g["indistinguishable"]:
            number += 1
        for m in g["members"]:
            labels[m] = "≈ truth" if g["indistinguishable"] else str(number)
    return labels


def _figures_table(results: dict, budget: str, figures) -> str:
    """One budget's cells (rows) by figure (columns): value, interval, rank."""
    cells = [c for c in results["cells"] if str(c["budget"]) == budget]
    labels = {f: _rank_labels(r) for f, r in results["rankings"][budget].items()}
    head = "".join(f"<th>{html.escape(f)}</th>" for f in figures)
    rows = []
    for c in cells:
        tds = []
        for f in figures:
            e, rank = c["figures"][f], labels.get(f, {}).get(c["name"], "")
            mark = f"<span class='rank'>{html.escape(rank)}</span>" if rank else ""
            tds.append(f"<td>{_short(e['value'])}{mark}<span class='ci'>[{_short(e['low'])}, "
                       f"{_short(e['high'])}]</span></td>")
        rows.append(f"<tr><td class='row'>{html.escape(c['name'])}<span class='ci'>N = {c['resolution']}, "
                    f"{c['texels']} texels</span></td>{''.join(tds)}</tr>")
    texels = cells[0]["budget_texels"] if cells else 0
    return (f"<h2>Budget --res {html.escape(budget)} ({texels} stored texels)</h2><div class='scroll'><table>"
            f"<tr><th class='row'>cell</th>{head}</tr>{''.join(rows)}</table></div>")


def _rankings_list(results: dict) -> str:
    items = []
    for budget, by_figure in results["rankings"].items():
        for f, r in by_figure.items():
            never = f" (never within the steps: {', '.join(r['never'])})" if r.get("never") else ""
            items.append(f"<li>--res {html.escape(budget)}, {html.escape(f)}: {html.escape(r['text'] + never)}</li>")
    return ("<h2>Rankings</h2><p>'A &lt; B': A's figure is significantly lower (paired difference over the K "
            "fits, which share their seeds across cells; Holm-corrected over the budget's cells); '~': tied. "
            "Lower is better for every figure.</p>" f"<ul class='rankings'>{''.join(items)}</ul>")


def _texels_needed_html(table: dict) -> str:
    def entry(hit) -> str:
        return f"<td>{hit['texels']} (--res {hit['budget']})</td>" if hit else \
            f"<td class='noise'>&gt; {max(table['budgets'])} (--res)</td>"

    rows = "".join(f"<tr><td class='row'>{html.escape(r['param'])}{' preconditioned' if r['preconditioned'] else ''}"
                   f"</td>{entry(r['fit'])}{entry(r['fit_mean'])}{entry(r['grid'])}</tr>" for r in table["rows"])
    return (f"<h2>Texels needed to recover the environment to error E = {_short(table['target'])}</h2>"
            "<p>The smallest budget of this run (stored texels) at which the fits' direction_error_truth_rest "
            "(concentrated light apart) lies below E: its whole 95 % interval, its mean only; and at which the "
            "grid can hold the truth to E at all (its best map's error outside the cones). '&gt;': no budget of "
            "the run.</p>"
            "<table><tr><th class='row'>parameterization</th><th>fits (interval)</th><th>fits (mean)</th>"
            f"<th>best map of the grid</th></tr>{rows}</table>")


def _grid_table(results: dict) -> str:
    rows = "".join(f"<tr><td class='row'>{html.escape(c['name'])}</td>"
                   + "".join(f"<td>{_short(c['grid'][m][r])}</td>" for m in ("best", "bake") for r in ("total", "rest"))
                   + "</tr>" for c in results["cells"])
    return ("<h2>What each grid can hold</h2><p>Relative direction error against the truth of the grid's best "
            "map (the non-negative least-squares projection: no fit of the grid goes below it) and of the exact "
            "bake, over the sphere and outside the concentrated cones.</p><table><tr><th class='row'>cell</th>"
            "<th>best map</th><th>best map, rest</th><th>bake</th><th>bake, rest</th></tr>" f"{rows}</table>")
