"""``report.html``: one page with its style inline and no scripts (:data:`REPORT_CSS`,
:func:`kv_table_html` and :func:`html_src` are shared with the other commands' pages)."""

from __future__ import annotations

import html
import json
from pathlib import Path
from typing import Callable, Mapping, Sequence
from urllib.parse import quote

from .columns import figures, metric_columns, metric_info, rank_labels, rank_of, suffixed_name
from .documents import config_fields
from .validation import is_number
from .values import (
    VERDICT_MARKS, format_interval, format_value, indistinguishable_text, json_ready, verdict_mark,
    within_noise)


REPORT_CSS = """
body { font-family: system-ui, -apple-system, 'Segoe UI', Helvetica, Arial, sans-serif;
       margin: 24px; color: #1a1a1a; background: #ffffff; }
h1 { font-size: 22px; margin: 0 0 8px 0; }
h2 { font-size: 17px; margin: 28px 0 8px 0; border-bottom: 1px solid #ccc; }
table { border-collapse: collapse; font-size: 13px; margin: 6px 0; }
th, td { border: 1px solid #b8bec8; padding: 4px 8px; text-align: right; vertical-align: top;
         white-space: nowrap; }
th { background: #24324a; color: #ffffff; font-weight: 600; }
th.row, td.row { text-align: left; }
td.row { background: #e8ecf3; font-weight: 600; }
tr.floor td { background: #fff4d6; }
tr.truth td { background: #e3f1e6; }
td.noise { color: #8a8a8a; background: #f1f1f1; }
span.floor { display: block; color: #8a6d1f; font-size: 11px; }
span.ci { display: block; color: #555; font-size: 11px; }
span.rank { color: #24324a; font-weight: 600; margin-left: 4px; }
span.unit { display: block; font-weight: 400; font-size: 11px; color: #d7deea; }
ul.rankings { font-family: ui-monospace, 'SF Mono', Menlo, Consolas, monospace; font-size: 13px; }
table.kv td { text-align: left; }
div.images { display: flex; flex-wrap: wrap; gap: 12px; margin-bottom: 16px; }
figure { margin: 0; }
figure img { width: 256px; height: auto; image-rendering: pixelated; border: 1px solid #ccc;
             display: block; }
div.scroll { overflow-x: auto; max-width: 100%; }
figcaption { font-size: 12px; color: #444; }
img.sheet { max-width: 100%; border: 1px solid #ccc; }
"""


def kv_table_html(d: Mapping) -> str:
    """An HTML table of ``d``'s keys and values (non-strings as JSON), escaped."""
    rows = "".join(f"<tr><td class='row'>{html.escape(str(k))}</td>"
                   f"<td>{html.escape(json.dumps(json_ready(v)) if not isinstance(v, str) else v)}"
                   f"</td></tr>" for k, v in d.items())
    return f"<table class='kv'>{rows}</table>"


def html_src(rel) -> str:
    """A relative path as an escaped, URL-quoted ``src`` / ``href`` attribute value."""
    return html.escape(quote(Path(rel).as_posix(), safe="/"), quote=True)


def _image_figures(title: str, images: Mapping) -> str:
    if not images:
        return ""
    figs = "".join(f"<figure><img src='{html_src(p)}' alt='{html.escape(title)}: "
                   f"{html.escape(label)}'><figcaption>{html.escape(label)}</figcaption></figure>"
                   for label, p in images.items())
    return f"<h3>{html.escape(title)}</h3><div class='images'>{figs}</div>"


def _header_cell(name: str, info: Mapping) -> str:
    return (f"<th title='{html.escape(info['description'])}'>{html.escape(name)}"
            f"<span class='unit'>{html.escape(info['unit']) or '&nbsp;'}"
            f"{' ↑' if info['better'] == 'higher' else ''}</span></th>")


def _value_cell(v, floor=None, better: str = "lower", rank: str | None = None, show_floor: bool = True) -> str:
    """A table cell: the value (an estimate below the noise as its upper bound), its
    interval under it, its rank, its verdict where not resolved (its reason the cell's
    title); greyed where not above the floor or indistinguishable from the truth."""
    grey = rank == "~" or within_noise(v, floor, better) or verdict_mark(v) == VERDICT_MARKS["indistinguishable"]
    reason = v.get("reason") if isinstance(v, Mapping) else None
    title = reason or ("not above the noise floor" if grey else None)
    cls = (" class='noise'" if grey else "") + (f" title='{html.escape(title)}'" if title else "")
    ci = f"<span class='ci'>{html.escape(format_interval(v))}</span>" if isinstance(v, Mapping) else ""
    if verdict_mark(v):
        ci += f"<span class='ci'>{html.escape(verdict_mark(v))}</span>"
    mark = f"<span class='rank'>{html.escape(rank)}</span>" if rank else ""
    fl = f"<span class='floor'>floor {format_value(floor)}</span>" if show_floor and floor is not None else ""
    return f"<td{cls}>{html.escape(format_value(v))}{mark}{ci}{fl}</td>"


def _metrics_table(results: Mapping, names: Sequence[str], info: Mapping, region: str | None = None) -> str:
    """An HTML table of figures: the noise floor's row, the ground truth's, then one row per
    configuration (its scalar fields first; a value not above the floor greyed). With a
    ``region``, ``names`` are base names read in that region, each with its rank, and the
    configurations go by their names alone."""
    floor = figures(results.get("noise_floor"))
    gt = figures(results.get("ground_truth"))
    fields = [] if region else config_fields(results)
    labels = rank_labels(results)
    keys = [suffixed_name(n, region) if region else n for n in names]
    head = "<tr><th class='row'>configuration</th>" + "".join(
        f"<th class='row'>{html.escape(f)}</th>" for f in fields) + "".join(
        _header_cell(n, info[k]) for n, k in zip(names, keys)) + "</tr>"
    body = []
    blanks = "".join("<td></td>" for _ in fields)
    if any(k in floor for k in keys):
        body.append("<tr class='floor'><td class='row'>noise floor (truth vs truth, other seeds)"
                    f"</td>{blanks}" + "".join(_value_cell(floor.get(k), show_floor=False) for k in keys) + "</tr>")
    if any(k in gt for k in keys):
        body.append(f"<tr class='truth'><td class='row'>ground truth</td>{blanks}" + "".join(
            _value_cell(gt.get(k), show_floor=False) for k in keys) + "</tr>")
    for c in results["configurations"]:
        values = figures(c)
        cells = [_value_cell(values.get(k), floor.get(k), info[k]["better"],
                             rank_of(labels, c, region, n) if region else None, show_floor=not region)
                 for n, k in zip(names, keys)]
        body.append(f"<tr><td class='row'>{html.escape(c['name'])}</td>" + "".join(
            f"<td class='row'>{html.escape(format_value(c.get(f)) if is_number(c.get(f)) else str(c.get(f, '')))}"
            "</td>" for f in fields) + "".join(cells) + "</tr>")
    return (f"<div class='scroll'><table class='metrics'><thead>{head}</thead>"
            f"<tbody>{''.join(body)}</tbody></table></div>")


def _pixels_text(region: Mapping | None) -> str:
    pixels = (region or {}).get("pixels")
    return (region or {}).get("empty", "no pixels") if pixels is None else f"{pixels} pixels"


def _statistics_text(results: Mapping) -> str:
    """One paragraph: the pairs, the intervals, what is unbiased, the verdicts, the regions."""
    s = results.get("statistics")
    if not s:
        return ""
    regions = s.get("regions") or {}
    sun = regions.get("concentrated") or {}
    cones = ", ".join(f"{c['half_angle_deg']:.3g}° about ({', '.join(f'{a:.3f}' for a in c['axis'])})"
                      for c in sun.get("cones", []))
    parts = [f"K = {s.get('pairs')} independent seed pairs (truth and configuration share a pair's seed: "
             f"common random numbers); the noise floor compares each pair's truth with a second truth "
             f"of its own seed. Intervals: {100 * float(s.get('level', 0)):g} % {s.get('method')} over the "
             "seed pairs (Student's t, K - 1 degrees of freedom). rmse, relmse, raster_aliasing, "
             "raster_aliasing_excess and error_flicker are unbiased (their noise cancels in expectation); "
             "raster_aliasing is the render's own (silhouettes included: the truth's is the baseline), the "
             "excess and error flicker what the configuration adds to the truth's, so that the truth's "
             "against a second truth is 0 in expectation. An estimate that comes out <= 0 "
             "is shown as its upper bound ('< x, below the noise'; report.json and report.csv keep the "
             "signed estimate); every other image figure is a mean over the pairs, noise included (not "
             "unbiased). Direction-space figures are a fixed quadrature: no noise, the same for every seed.",
             "Verdicts: resolved (an unbiased interval that excludes 0, or a mean above its noise floor); "
             f"indistinguishable from the truth ('~', '≈ truth': the upper end below "
             f"{indistinguishable_text(s)}); unresolved (neither: the interval is merely wide, or a mean lies "
             "within the noise floor; the cell's title says what would resolve it).",
             f"Regions: total ({_pixels_text(regions.get('total'))}); concentrated "
             f"({_pixels_text(sun)} whose environment direction lies in a cone of a "
             f"concentrated source widened by {sun.get('sun_texels', '?')} texels and the pixel's "
             f"footprint; cones from the {sun.get('cones_from', '?')}: {cones or 'none'}); rest "
             f"({_pixels_text(regions.get('rest'))}). '#g': ranked group g (ties share it)."]
    return "".join(f"<p>{html.escape(p)}</p>" for p in parts)


def _rankings_html(results: Mapping) -> str:
    rankings = results.get("rankings") or {}
    items = []
    for mode, regions in rankings.items():
        for region, by_name in (regions or {}).items():
            for name, r in (by_name or {}).items():
                items.append(f"<li>{html.escape(mode)}, {html.escape(region)}, {html.escape(name)}: "
                             f"{html.escape(r['text'])}</li>")
    if not items:
        return ""
    return ("<h2>Rankings</h2><p>'A &lt; B': A's error is significantly lower (paired difference on "
            "the same seed pairs, Holm-corrected); '~' between names: tied; '{...} ~ truth': "
            "indistinguishable from the truth (upper end below "
            f"{html.escape(indistinguishable_text(results.get('statistics') or {}))}; not ranked). "
            "Unresolved configurations are ranked by their paired differences like the others.</p>"
            f"<ul class='rankings'>{''.join(items)}</ul>")


def _direction_cell(d: Mapping | None) -> str:
    if d is None:
        return "<td class='noise'>empty<span class='ci'>no directions</span></td>"
    return f"<td>{format_value(d.get('rmse'))}<span class='ci'>({format_value(d.get('relative'))})</span></td>"


def _direction_html(results: Mapping) -> str:
    """The direction-space error per configuration, total / concentrated / rest."""
    rows = [c for c in results["configurations"] if c.get("direction")]
    if not rows:
        return ""
    regions = list(rows[0]["direction"])
    head = "<tr><th class='row'>configuration</th>" + "".join(
        f"<th>{html.escape(r)}<span class='unit'>RMS (relative)</span></th>" for r in regions) + "</tr>"
    body = "".join(f"<tr><td class='row'>{html.escape(c['name'])}</td>" + "".join(
        _direction_cell(c["direction"][r]) for r in regions) + "</tr>" for c in rows)
    return ("<h2>Direction space</h2><p>The map against its exact source over the sphere, one "
            "quadrature whose nodes each belong to one region, so the parts add up to the total: "
            "radiance RMS over the region's directions, and in brackets the relative error "
            "sqrt(integral over the region of |m - L|^2 / integral over the sphere of |L|^2), "
            "whose squares add up to the total's. Concentrated = the directions inside the "
            "source's cones; empty where it has none.</p>"
            f"<div class='scroll'><table class='metrics'><thead>{head}</thead><tbody>{body}</tbody></table></div>")


def _headline_html(results: Mapping, info_of: Callable[[str], Mapping]) -> str:
    headline = list((results.get("statistics") or {}).get("headline") or [])
    if not headline:
        return ""
    regions = []
    for c in results["configurations"]:
        for region, by_name in (c.get("estimates") or {}).items():
            if by_name and region not in regions and all(n in by_name for n in headline):
                regions.append(region)
    parts = ["<h2>Headline figures</h2>"]
    for region in regions:
        names = [suffixed_name(n, region) for n in headline]
        parts += [f"<h3>{html.escape(region)}</h3>",
                  _metrics_table(results, headline, {k: info_of(k) for k in names}, region)]
    return "".join(parts)


def html_text(results: Mapping, sheet: str | None) -> str:
    names = metric_columns(results)
    definitions = results.get("definitions")

    def info_of(name: str) -> Mapping:
        return metric_info(name, definitions)

    info = {m: info_of(m) for m in names}
    gt = results.get("ground_truth") or {}
    versions = results["versions"]
    subtitle = ", ".join(f"{k} {v}" for k, v in versions.items())
    parts = [
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
        "<title>mi-envmap comparison report</title>",
        f"<style>{REPORT_CSS}</style></head><body>",
        "<h1>mi-envmap comparison report</h1>",
        f"<p>{html.escape(subtitle)}</p>",
        _statistics_text(results),
        _headline_html(results, info_of),
        _rankings_html(results),
        _direction_html(results),
        "<h2>Metrics</h2>",
        "<p>Every figure, with its interval under it where it has one, and the noise floor "
        "(the same figure between two truths rendered with different seeds) under that. Greyed: "
        "not above the floor. ↑: higher is better.</p>",
        _metrics_table(results, names, info),
    ]
    if sheet:
        parts += ["<h2>Contact sheet</h2>",
                  f"<img class='sheet' src='{html_src(sheet)}' alt='contact sheet'>"]
    parts.append("<h2>Images</h2>")
    parts.append(_image_figures("ground truth", gt.get("images", {})))
    parts += [_image_figures(c["name"], c.get("images", {})) for c in results["configurations"]]
    parts += ["<h2>Settings</h2>", kv_table_html(results["settings"]),
              "<h2>Versions</h2>", kv_table_html(versions),
              "<h2>Timings (s)</h2>", kv_table_html({k: round(float(v), 3) for k, v in
                                                 results["timings"].items()}),
              "<h2>Metric definitions</h2>",
              kv_table_html({m: f"{info[m]['description']} [{info[m]['unit']}]" for m in names}),
              "</body></html>\n"]
    return "\n".join(p for p in parts if p)
