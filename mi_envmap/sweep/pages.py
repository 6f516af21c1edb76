"""The report of a sweep: ``report.json``, ``report.csv``, ``report.html`` and the plots
under ``plots/``, written all or nothing; and its summary in the terminal.

``report.json`` (schema :data:`SCHEMA`)::

    {"schema", "settings", "versions",
     "environments": [{"name", "scene", "source"}],
     "cells":  [{"key", "environment", "res", "filter", "texel_count", "report"}],
     "points": [{"scope", "mode", "filter", "metric", "param", "res", "texels",
                 "value", "low", "high", "kind", "unbiased", "resolved", "below_noise", "signed"}],
     "slopes": [{"scope", "mode", "filter", "metric", "param", "points",
                 "resolved_points", "fit": {"slope", "low", "high", ...} or null}],
     "texels_needed": [{"scope", "mode", "filter", "metric", "unit", "targets",
                        "rows": [{"param", "needed": [{"target", "largest", "value", "low", "high"}]}]}],
     "plots":  [{"file", "scope", "mode", "filter", "metric", "unit", "params"}],
     "run":    {"out", "jobs", "scheduler", "computed", "cached", "seconds", "hosts"}}

``scope`` is an environment's name or ``"all environments"`` (their mean, where there
are several). Each plot is drawn from the points of its (scope, mode, filter, metric),
one line per parameterization of ``params``. Everything but ``run`` depends only on
the cells' content: a sweep computed serially, with ``--jobs`` or on Dask gives the same.
``report.csv`` holds the points, one per row. A point ``below_noise`` (an unbiased
estimate <= 0) is its upper bound ``high``: a downward triangle in the plots, never a
point on the curve; ``signed`` keeps the estimate as estimated (squared units, for
averaging).
"""

from __future__ import annotations

import csv
import html
import io as _text_io
import json
import math
import re

from .. import report as compare_report
from . import curves as C

#: Schema tag of a sweep's report.json.
SCHEMA = "mi-envmap-sweep/1"
#: The point columns of report.csv, in order.
POINT_FIELDS = ("scope", "mode", "filter", "metric", "param", "res", "texels", "value", "low", "high",
                "kind", "unbiased", "resolved", "below_noise", "signed")


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "-", text.replace("@", "-at-")).strip("-")


def _param_order(name: str) -> int:
    from ..param import PARAMETERIZATIONS

    names = list(PARAMETERIZATIONS)
    return names.index(name) if name in names else len(names)


def _colour(param: str) -> str:
    """A parameterization's line colour, the same in every plot (matplotlib's cycle)."""
    return f"C{_param_order(param) % 10}"


# --------------------------------------------------------------- document
def build(environments, cells, reports: dict, settings: dict, versions: dict) -> dict:
    """The report document (all but ``run``) from the cells' compare reports.

    Parameters
    ----------
    environments : list of Environment
    cells : list of Cell
    reports : dict
        Cell key -> its parsed compare ``report.json``.
    settings, versions : dict
        What the cells were computed with.
    """
    from ..param import get
    from ..param.cube import CubeMap

    by_name = {e.name: e for e in environments}
    points = []
    for cell in cells:
        for f in C.cell_figures(reports[cell.key]):
            points.append({"scope": cell.environment.name, "res": cell.res, **f})
    if len(environments) > 1:
        points += C.mean_over_environments(points, len(environments))
    points = [{k: p[k] for k in POINT_FIELDS} for p in points]
    headline = [p for p in points if p["metric"] in C.HEADLINE_METRICS]
    grouped = C.curves(headline)
    slopes = []
    for (scope, mode, filt, metric, param), pts in grouped.items():
        resolved = [p for p in pts if p["resolved"]]
        fit = None
        if len({p["texels"] for p in resolved}) >= 2:
            fit = C.fit_slope([p["texels"] for p in resolved], [p["value"] for p in resolved],
                              _ends(resolved, "low"), _ends(resolved, "high")).to_dict()
        slopes.append({"scope": scope, "mode": mode, "filter": filt, "metric": metric, "param": param,
                       "points": len(pts), "resolved_points": len(resolved), "fit": fit})
    plots, tables = [], []
    scopes = [e.name for e in environments] + ([C.ALL] if len(environments) > 1 else [])
    for scope in scopes:
        slug = "all" if scope == C.ALL else f"env{list(by_name).index(scope) + 1}"
        for key in sorted({k[1:4] for k in grouped if k[0] == scope}, key=_panel_order):
            mode, filt, metric = key
            params = sorted((k[4] for k in grouped if k[:4] == (scope, *key)), key=_param_order)
            unit = compare_report.metric_info(metric)["unit"]
            where = {"scope": scope, "mode": mode, "filter": filt, "metric": metric}
            plots.append({"file": f"plots/{slug}/{mode}_{filt}_{_slug(metric)}.png", **where, "unit": unit,
                          "params": params})
            values = [p["value"] for p in headline if p["resolved"] and _at(p, where)]
            targets = C.target_errors(values)
            rows = [{"param": param, "needed": [C.needed_row(grouped[(scope, *key, param)], t) for t in targets]}
                    for param in params]
            tables.append({**where, "unit": unit, "targets": targets, "rows": rows})
    return {"schema": SCHEMA, "settings": settings, "versions": versions,
            "environments": [{"name": e.name, "scene": e.scene, "source": e.source} for e in environments],
            "cells": [{"key": c.key, "environment": c.environment.name, "res": c.res, "filter": c.filter,
                       "texel_count": get(CubeMap.name).texel_count(c.res),
                       "report": f"cells/{c.key}/report.html"} for c in cells],
            "points": points, "slopes": slopes, "texels_needed": tables, "plots": plots}


def _positive(x) -> bool:
    return x is not None and math.isfinite(x) and x > 0


def _ends(points, side):
    ends = [p[side] for p in points]
    return None if any(x is None for x in ends) else ends


def _at(point, where) -> bool:
    return all(point[k] == v for k, v in where.items())


def _panel_order(key):
    mode, filt, metric = key
    order = list(C.HEADLINE_METRICS)
    base = metric.partition("@")[0]
    return (mode, filt, order.index(base) if base in order else len(order), metric)


def plot_points(doc: dict, plot: dict) -> dict[str, list[dict]]:
    """The points a plot of ``doc`` is drawn from: parameterization -> its curve."""
    where = {k: plot[k] for k in ("scope", "mode", "filter", "metric")}
    chosen = [p for p in doc["points"] if _at(p, where)]
    return {param: sorted((p for p in chosen if p["param"] == param), key=lambda p: p["texels"])
            for param in plot["params"]}


def plot_series(points: list[dict]) -> tuple[list[dict], list[dict], list[dict]]:
    """A curve's points as drawn: (resolved, on the line; unresolved above 0, hollow; below
    the noise with an upper bound above 0, drawn at that bound). Points with nothing
    above 0 to show are not drawn."""
    resolved = [p for p in points if p["resolved"]]
    unresolved = [p for p in points if not p["resolved"] and not p.get("below_noise") and _positive(p["value"])]
    bounds = [p for p in points if not p["resolved"] and p.get("below_noise") and _positive(p["high"])]
    return resolved, unresolved, bounds


def _fit_of(doc, plot, param):
    for s in doc["slopes"]:
        if _at(s, {k: plot[k] for k in ("scope", "mode", "filter", "metric")}) and s["param"] == param:
            return s["fit"]
    return None


def _slope_text(fit) -> str:
    if fit is None:
        return "no slope (fewer than 2 resolved points)"
    if math.isnan(float(fit["low"])):
        return f"{fit['slope']:.2f} (no interval)"
    return f"{fit['slope']:.2f} [{fit['low']:.2f}, {fit['high']:.2f}]"


# ------------------------------------------------------------------ plots
def draw_plot(doc: dict, plot: dict, target) -> None:
    """Draw one plot (log-log: error against stored texels, a line per parameterization
    through its resolved points, the band of their intervals, unresolved points hollow,
    points below the noise as downward triangles at their upper bounds) as a PNG at
    ``target``; with nothing above 0 to draw, an empty log axis that says so."""
    from matplotlib.ticker import LogFormatterSciNotation

    from ..measure.heatmap import pyplot

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7.0, 4.6), dpi=100)
    banded, drawn = False, 0
    for param, pts in plot_points(doc, plot).items():
        colour = _colour(param)
        resolved, unresolved, bounds = plot_series(pts)
        fit = _fit_of(doc, plot, param)
        label = f"{param}: slope {_slope_text(fit)}" if fit else f"{param}: {len(resolved)} resolved point(s)"
        t = [p["texels"] for p in resolved]
        ax.plot(t, [p["value"] for p in resolved], "-o", color=colour, label=label, markersize=4)
        lows, highs = _ends(resolved, "low"), _ends(resolved, "high")
        if resolved and lows is not None:
            floor = min(p["value"] for p in resolved) * 1e-3
            ax.fill_between(t, [max(x, floor) for x in lows], highs, color=colour, alpha=0.2, linewidth=0)
            banded = True
        if unresolved:
            ax.plot([p["texels"] for p in unresolved], [p["value"] for p in unresolved], "o", color=colour,
                    markerfacecolor="none", markersize=6)
        if bounds:
            ax.plot([p["texels"] for p in bounds], [p["high"] for p in bounds], "v", color=colour, markersize=7)
        drawn += len(resolved) + len(unresolved) + len(bounds)
    ax.set_xscale("log")
    ax.set_yscale("log")
    if not drawn:  # every estimate at or below 0 without a bound above it: nothing on a log axis
        texels = [p["texels"] for pts in plot_points(doc, plot).values() for p in pts] or [1]
        ax.set_xlim(0.5 * min(texels), 2.0 * max(texels))
        ax.set_ylim(1e-3, 1.0)
        ax.text(0.5, 0.5, "no estimate above 0 (all below the noise)", transform=ax.transAxes, ha="center")
    for axis in (ax.xaxis, ax.yaxis):  # curves often span less than a decade: label 2x and 5x too
        axis.set_minor_formatter(LogFormatterSciNotation(labelOnlyBase=False, minor_thresholds=(2, 0.5)))
    ax.set_xlabel("stored texels (count)")
    ax.set_ylabel(f"{plot['metric']} ({plot['unit']})" if plot["unit"] else plot["metric"])
    with_intervals = any(p["high"] is not None for pts in plot_points(doc, plot).values() for p in pts)
    band = "bands: 95 % intervals" if banded else "no resolved interval" if with_intervals else \
        "no intervals (a deterministic figure)"
    ax.set_title(f"{plot['scope']}: {plot['metric']} against stored texels\n{plot['mode']} mode, "
                 f"{plot['filter']} filter; {band}\nhollow: not resolved; ▼: below the noise, at its upper bound",
                 fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    fig.savefig(target, format="png")
    plt.close(fig)


# ------------------------------------------------------------- csv, html
def csv_text(doc: dict) -> str:
    buf = _text_io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(POINT_FIELDS)
    for p in doc["points"]:
        writer.writerow([compare_report.csv_value(p[k]) for k in POINT_FIELDS])
    return buf.getvalue()


def needed_text(needed: dict | None, largest: float | None, short: bool = False) -> str:
    """A "texels needed" figure as text: '≤ N' (reached at the smallest budget), 'N',
    'not reached (> largest)' ('> largest' if ``short``); '–' where not computed."""
    if needed is None:
        return "–"
    if needed["texels"] is None:
        return f"> {largest:,.0f}" if short else f"not reached (> {largest:,.0f})"
    return f"≤ {needed['texels']:,.0f}" if needed["at_most"] else f"{needed['texels']:,.0f}"


def needed_cell(row: dict) -> str:
    """One table cell of :func:`mi_envmap.sweep.curves.needed_row`: the value's texels,
    with those of the interval's ends where given (the lower error end needs fewer)."""
    text = needed_text(row["value"], row["largest"])
    if row["low"] is not None and row["high"] is not None:
        text += f" ({needed_text(row['low'], row['largest'])} – {needed_text(row['high'], row['largest'])})"
    return text


def _table(head, rows) -> str:
    h = "".join(f"<th class='row'>{html.escape(x)}</th>" for x in head)
    body = "".join("<tr>" + "".join(f"<td class='row'>{c}</td>" for c in r) + "</tr>" for r in rows)
    return f"<div class='scroll'><table><thead><tr>{h}</tr></thead><tbody>{body}</tbody></table></div>"


def _panel_html(doc, plot, table) -> str:
    e = html.escape
    fits = [[e(param), e(_slope_text(_fit_of(doc, plot, param)))] for param in plot["params"]]
    parts = [f"<h4>{e(plot['metric'])} ({e(plot['unit'])})</h4>",
             f"<img class='plot' src='{compare_report.html_src(plot['file'])}' alt='{e(plot['scope'])}: "
             f"{e(plot['metric'])} against stored texels, {e(plot['mode'])}, {e(plot['filter'])}'>",
             _table(["parameterization", "convergence slope [95 %]"], fits)]
    if table["targets"]:
        head = ["parameterization"] + [f"texels for {plot['metric']} ≤ {t:g}" for t in table["targets"]]
        rows = [[e(r["param"])] + [e(needed_cell(n)) for n in r["needed"]] for r in table["rows"]]
        parts.append(_table(head, rows))
    return "".join(parts)


def html_text(doc: dict, run: dict) -> str:
    e = html.escape
    status = {k: "computed" for k in run["computed"]} | {k: "from the cache" for k in run["cached"]}
    cells = [[e(c["environment"]), str(c["res"]), e(c["filter"]), f"{c['texel_count']:,}",
              f"<a href='{compare_report.html_src(c['report'])}'>{e(c['key'])}</a>", e(status.get(c["key"], ""))]
             for c in doc["cells"]]
    parts = ["<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
             "<title>mi-envmap sweep report</title>",
             f"<style>{compare_report.REPORT_CSS} img.plot {{ width: 700px; max-width: 100%; "
             "border: 1px solid #ccc; display: block; }</style></head><body>",
             "<h1>mi-envmap sweep report</h1>",
             f"<p>{e(', '.join(f'{k} {v}' for k, v in doc['versions'].items()))}</p>",
             "<p>Error against stored texel count, one compare per cell (scene, source, texel "
             "budget, filter). A point is resolved where the error is measurably above zero; "
             "slopes and texels needed use the resolved points only (log-log least squares; "
             "log-log interpolation between budgets).</p>",
             "<h2>Cells</h2>",
             _table(["environment", "res", "filter", "stored texels (cube)", "compare report", "this run"], cells)]
    tables = {tuple(t[k] for k in ("scope", "mode", "filter", "metric")): t for t in doc["texels_needed"]}
    scope = panel = None
    for plot in doc["plots"]:
        if plot["scope"] != scope:
            scope = plot["scope"]
            parts.append(f"<h2>{e(scope)}</h2>")
        if (scope, plot["mode"], plot["filter"]) != panel:
            panel = (scope, plot["mode"], plot["filter"])
            parts.append(f"<h3>{e(plot['mode'])} mode, {e(plot['filter'])} filter</h3>")
        parts.append(_panel_html(doc, plot, tables[(*panel, plot["metric"])]))
    parts += ["<h2>Settings</h2>", compare_report.kv_table_html(doc["settings"]),
              "<h2>This run</h2>", compare_report.kv_table_html({k: run[k] for k in ("out", "jobs", "scheduler")}
                                                            | {"computed": len(run["computed"]),
                                                               "from the cache": len(run["cached"])}),
              "</body></html>\n"]
    return "\n".join(p for p in parts if p)


# ------------------------------------------------------------------ write
def _text(text: str):
    def write(tmp):
        tmp.write_text(text, encoding="utf-8")

    return write


def write(folder, doc: dict, run: dict) -> dict:
    """Write the report files and plots into the sweep's (active) folder, all or nothing,
    and remove the plots of an earlier run that this one does not draw; their paths."""
    from ..io import write_atomic

    folder.begin()
    full = compare_report.json_ready({**doc, "run": run})
    out = folder.path
    jobs = [(out / p["file"], lambda tmp, p=p: draw_plot(doc, p, tmp)) for p in doc["plots"]]
    jobs += [(out / "report.json", _text(json.dumps(full, indent=1, allow_nan=False, ensure_ascii=False) + "\n")),
             (out / "report.csv", _text(csv_text(doc))),
             (out / "report.html", _text(html_text(doc, run)))]
    write_atomic(jobs)
    drawn = {p["file"] for p in doc["plots"]}
    folder.remove(sorted(rel for rel in folder.listed_under("plots") if rel not in drawn))
    return {"json": out / "report.json", "csv": out / "report.csv", "html": out / "report.html"}


# --------------------------------------------------------------- terminal
def order_text(points: list[dict]) -> str:
    """The order of one budget's points (one per parameterization), lowest error first:
    '<' between neighbours whose 95 % intervals lie apart, '~' where they overlap; the
    points not resolved above 0 first, as unresolved (below the noise: '< upper bound').
    Without intervals, says that nothing is ordered."""
    resolved = sorted((p for p in points if p["resolved"]), key=lambda p: p["value"])
    if any(p["low"] is None or p["high"] is None for p in resolved):
        return "no intervals: no order is resolved"
    parts = [resolved[0]["param"]] if resolved else []
    for a, b in zip(resolved, resolved[1:]):
        parts += ["<" if a["high"] < b["low"] else "~", b["param"]]
    lost = [p["param"] + (f" < {p['high']:.3g}" if p.get("below_noise") and _positive(p["high"]) else "")
            for p in points if not p["resolved"]]
    head = "unresolved {" + ", ".join(lost) + "}" + (" | " if parts else "") if lost else ""
    return head + " ".join(parts)


def print_summary(doc: dict, console=None) -> None:
    """Per environment, mode and filter, for the first headline metric: each
    parameterization's slope, resolved points and the texels it needs for each target
    error, and the order at the largest budget (:func:`order_text`); tables that fit
    100 columns (the mean over environments is in report.html and report.json)."""
    from rich.console import Console
    from rich.table import Table

    console = console or Console(width=100)
    tables = {tuple(t[k] for k in ("scope", "mode", "filter", "metric")): t for t in doc["texels_needed"]}
    shown = set()
    for plot in doc["plots"]:
        panel = (plot["scope"], plot["mode"], plot["filter"])
        if plot["scope"] == C.ALL or panel in shown:
            continue
        shown.add(panel)
        where = {k: plot[k] for k in ("scope", "mode", "filter", "metric")}
        table = tables[tuple(where.values())]
        t = Table(title=f"{plot['scope']}: {plot['metric']} ({plot['unit']}), {plot['mode']} mode, "
                        f"{plot['filter']} filter", header_style="bold")
        t.add_column("param", no_wrap=True)
        t.add_column("slope", justify="right")
        t.add_column("95 %", justify="right")
        t.add_column("resolved", justify="right")
        for target in table["targets"]:
            t.add_column(f"texels for ≤ {target:g}", justify="right")
        slopes = {s["param"]: s for s in doc["slopes"] if _at(s, where)}
        needed = {r["param"]: r["needed"] for r in table["rows"]}
        for param in plot["params"]:
            s, fit = slopes[param], slopes[param]["fit"]
            interval = "–" if fit is None or math.isnan(float(fit["low"])) else f"[{fit['low']:.2f}, {fit['high']:.2f}]"
            t.add_row(param, "–" if fit is None else f"{fit['slope']:.2f}", interval,
                      f"{s['resolved_points']}/{s['points']}",
                      *[needed_text(n["value"], n["largest"], short=True) for n in needed.get(param, [])])
        console.print(t)
        curves = plot_points(doc, plot)
        top = max(p["res"] for pts in curves.values() for p in pts)
        console.print(f"  order at res {top}: " + order_text([p for pts in curves.values() for p in pts
                                                               if p["res"] == top]))
