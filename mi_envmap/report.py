"""The report of a comparison: ``report.json``, ``report.csv``, ``report.html``, a contact
sheet, and a table in the terminal; and the terminal tables of ``analyze`` and ``lut``.

The results structure (a plain dict; :func:`validate_results` checks it) is::

    {
      "settings":   {...},                      # every setting of the run (JSON values)
      "versions":   {"mitsuba": "3.x", "drjit": "1.x", "variant": "llvm_ad_rgb", ...},
      "timings":    {"reference": 1.2, ...},    # seconds
      "statistics": {...},                      # optional: how the estimates were made (shown)
      "definitions": {NAME: {"description", "unit", "better"}},   # optional, see metric_info
      "noise_floor": FIGURES,                   # optional: the truth against the truth
      "ground_truth": FIGURES + {"images": {"render": "reference.png", ...}},   # optional
      "configurations": [
        {"name": "cube-emitter", "param": "cube", "mode": "emitter", ...,  # scalars
         **FIGURES,
         "images":  {"render": "cube/render.png", "error": "cube/abs_error.png", ...}},
        ...],
      "rankings": {MODE: {REGION: {NAME: Ranking}}},   # optional (mi_envmap.measure.stats.Ranking.to_dict)
    }

    FIGURES = {"metrics":    {NAME: number, "NAME@mask": number, ...},     # each optional
               "estimates":  {REGION: {NAME: E, ...} or None, ...},
               "direction":  {REGION: {"rmse": x, "relative": x, ...}} or None}
    E = {"value": x, "low": x, "high": x, "kind": str, "unbiased": bool,  # an interval
         "verdict": "resolved" | "indistinguishable" | "unresolved", "reason": str,   # optional
         "signed": {"value", "low", "high"}, "below_noise": bool}   # optional, unbiased ones
    # signed: the unbiased (squared) estimate as estimated, for averaging; below_noise: it
    # is <= 0, and the figure is shown as its upper bound ("< 0.34, below the noise")

A FIGURES holder's figures are read as one flat table (:func:`figures`): ``metrics`` as
they are, ``estimates[REGION][NAME]`` as ``NAME`` for the region ``total`` and
``NAME@REGION`` otherwise (with their intervals), ``direction[REGION]`` as
``direction_rmse`` and ``direction_rmse_rel`` likewise. ``None`` stands for a region
without pixels. Image paths are relative to the output folder (the folder the report is
written to), with ``/`` separators, and must exist there. A name is described by
``definitions``, else by :data:`mi_envmap.measure.figures.FIGURES` (``name@mask``: over the
pixels of a mask), else shown without a unit.

Files (:func:`write_report`):

* ``report.json``: the results as given, plus ``"schema": "mi-envmap-report/2"``,
  ``"metric_info"`` (description, unit, which way is better, for every figure present)
  and ``"contact_sheet"`` (its path, when one is drawn). Strict JSON: non-finite numbers
  are written as the strings ``"inf"``, ``"-inf"``, ``"nan"`` (``float()`` reads them back).
* ``report.csv``: one row per configuration: ``name``, the configuration's other scalar
  fields, then one column per figure (registry order first), and for a figure with an
  interval two more, ``NAME.low`` and ``NAME.high``, and where it has them
  ``NAME.signed`` (the signed unbiased estimate) and ``NAME.verdict``. Numbers in full precision,
  non-finite ones as in the JSON, a missing value empty.
* ``report.html``: one page, with its style inline and no scripts: versions and
  settings, how the estimates were made, per region a table of the headline figures
  (``statistics["headline"]``) with their intervals and ranks, the rankings with their
  ties, the direction-space error split into its regions, a table of every figure with
  the noise floor next to each (a value not above its floor, or ranked
  indistinguishable from the truth, is greyed), timings, every image as an ``<img>``
  relative link, and the contact sheet.
* ``contact_sheet.png``: the ground truth's render and each configuration's, side by side
  (:func:`contact_sheet`).

All the files are written to temporary files beside their targets and renamed over them
only once every one of them is complete; on any failure, an interrupt included, the
temporary files are removed and no target is touched: no half-written report.
"""

from __future__ import annotations

import csv
import html
import io as _text_io
import json
import math
import os
import sys
from pathlib import Path, PurePosixPath
from typing import Any, Callable, Mapping, Sequence
from urllib.parse import quote

import numpy as np

from .errors import InputError
from .io import write_atomic

__all__ = [
    "SCHEMA",
    "REPORT_FILES",
    "CONTACT_SHEET",
    "metric_info",
    "metric_columns",
    "figures",
    "validate_results",
    "to_json_document",
    "write_report",
    "contact_sheet",
    "print_table",
    "print_stats_table",
    "print_lut_tables",
    "json_ready",
    "csv_value",
    "kv_table_html",
    "html_src",
    "REPORT_CSS",
]

#: Schema tag written into report.json.
SCHEMA = "mi-envmap-report/2"
#: Names of the report files in the output folder.
REPORT_FILES = ("report.json", "report.csv", "report.html")
#: Name of the contact sheet drawn by :func:`write_report`.
CONTACT_SHEET = "contact_sheet.png"

#: The keys of a FIGURES holder.
_FIGURE_KEYS = ("metrics", "estimates", "direction")
_CONFIG_RESERVED = ("name", "images") + _FIGURE_KEYS
#: How report.json writes the non-finite numbers (and what validation takes for them).
_NON_FINITE = ("inf", "-inf", "nan")
#: The region whose figures go without a suffix.
_TOTAL = "total"
#: direction[REGION]'s entries shown, by the names they go by.
_DIRECTION_FIGURES = {"rmse": "direction_rmse", "relative": "direction_rmse_rel"}


# ----------------------------------------------------------------- metrics
def metric_info(name: str, definitions: Mapping | None = None) -> dict[str, str]:
    """Description, unit and better direction of a figure's name.

    Parameters
    ----------
    name : str
        A name of ``definitions`` or :data:`mi_envmap.measure.figures.FIGURES`, ``name@mask``
        for a figure over the pixels of a mask or region, or any other name.
    definitions : mapping, optional
        The results' ``definitions`` (name -> description, unit, better): first choice.

    Returns
    -------
    dict
        ``{"description": str, "unit": str, "better": "lower" | "higher"}``; unknown
        names get an empty description and unit and ``"lower"``.
    """
    from .measure.figures import FIGURES

    base, _, mask = name.partition("@")
    if definitions and base in definitions:
        d = definitions[base]
        info = {"description": str(d.get("description", "")), "unit": str(d.get("unit", "")),
                "better": str(d.get("better", "lower"))}
    elif base in FIGURES:
        f = FIGURES[base]
        info = {"description": f.description, "unit": f.unit, "better": f.better}
    else:
        info = {"description": "", "unit": "", "better": "lower"}
    if mask:
        info["description"] = (f"{info['description']}, " if info["description"] else "") + \
            f"over the pixels of mask '{mask}'"
    return info


def _suffixed(name: str, region: str) -> str:
    return name if region == _TOTAL else f"{name}@{region}"


def figures(holder: Mapping | None) -> dict[str, Any]:
    """A FIGURES holder's figures as one flat table (module docstring): name -> number,
    or an interval dict E."""
    holder = holder or {}
    out: dict[str, Any] = dict(holder.get("metrics") or {})
    for region, by_name in (holder.get("estimates") or {}).items():
        for name, e in (by_name or {}).items():
            out[_suffixed(name, region)] = e
    for region, d in (holder.get("direction") or {}).items():
        for key, name in _DIRECTION_FIGURES.items():
            if d is not None and key in d:
                out[_suffixed(name, region)] = d[key]
    return out


def _holders(results: Mapping) -> list[Mapping]:
    return [*results.get("configurations", []), results.get("noise_floor") or {},
            results.get("ground_truth") or {}]


def metric_columns(results: Mapping) -> list[str]:
    """Every figure's name in the results, in report order: the order of
    ``definitions``, then of :data:`~mi_envmap.measure.figures.FIGURES`, each followed by its
    masked variants, then the
    other names as first seen."""
    from .measure.figures import FIGURES

    seen: list[str] = []
    for holder in _holders(results):
        for k in figures(holder):
            if k not in seen:
                seen.append(k)
    registry = list(results.get("definitions") or {}) + list(FIGURES)
    order = {n: i for i, n in reversed(list(enumerate(registry)))}
    first = {n: i for i, n in enumerate(seen)}

    def key(name: str):
        base, _, mask = name.partition("@")
        rank = order.get(base, len(order) + first.get(base, first[name]))
        return (rank, bool(mask), first[name])

    return sorted(seen, key=key)


# -------------------------------------------------------------- validation
def _is_number(v) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)


def _is_value(v) -> bool:
    """A number, or a non-finite one as report.json writes it."""
    return _is_number(v) or v in _NON_FINITE


def _check_metrics(metrics, where: str) -> None:
    if not isinstance(metrics, Mapping):
        raise InputError(f"results: {where} must be a dict of metric name to number")
    for k, v in metrics.items():
        if not isinstance(k, str) or not k:
            raise InputError(f"results: {where} has a metric name that is not a string: {k!r}")
        if v is not None and not _is_value(v):
            raise InputError(f"results: {where}[{k!r}] must be a number, None or one of "
                             f"'inf', '-inf', 'nan', got {v!r}")


def _check_interval(e, where: str) -> None:
    if not isinstance(e, Mapping):
        raise InputError(f"results: {where} must be an interval dict (value, low, high, kind, unbiased)")
    for key in ("value", "low", "high"):
        if not _is_value(e.get(key)):
            raise InputError(f"results: {where}[{key!r}] must be a number, got {e.get(key)!r}")
    if not isinstance(e.get("kind"), str) or not isinstance(e.get("unbiased"), bool):
        raise InputError(f"results: {where} needs 'kind' (a string) and 'unbiased' (a bool)")


def _check_regions(regions, where: str, check_entry) -> None:
    if regions is None:
        return
    if not isinstance(regions, Mapping):
        raise InputError(f"results: {where} must be a dict of region to figures (or None)")
    for region, entry in regions.items():
        if entry is not None:
            check_entry(entry, f"{where}[{region!r}]")


def _check_estimates(by_name, where: str) -> None:
    if not isinstance(by_name, Mapping):
        raise InputError(f"results: {where} must be a dict of figure name to interval")
    for name, e in by_name.items():
        _check_interval(e, f"{where}[{name!r}]")


def _check_figures(holder: Mapping, where: str) -> None:
    if "metrics" in holder:
        _check_metrics(holder["metrics"], f"{where}['metrics']")
    _check_regions(holder.get("estimates"), f"{where}['estimates']", _check_estimates)
    _check_regions(holder.get("direction"), f"{where}['direction']",
                   lambda d, w: _check_metrics(d, w))


def _check_images(images, where: str, out_dir: Path | None) -> None:
    if not isinstance(images, Mapping):
        raise InputError(f"results: {where} must be a dict of label to relative path")
    for label, rel in images.items():
        if not isinstance(label, str) or not isinstance(rel, (str, os.PathLike)):
            raise InputError(f"results: {where} must map labels to paths, got {label!r}: {rel!r}")
        p = PurePosixPath(Path(rel).as_posix())
        if p.is_absolute() or ".." in p.parts or str(p) in ("", "."):
            raise InputError(f"results: {where}[{label!r}] = {str(rel)!r} must be a path "
                             "relative to the output folder, inside it")
        if out_dir is not None and not (out_dir / p).is_file():
            raise InputError(f"results: {where}[{label!r}]: {out_dir / p} does not exist")


def _check_rankings(rankings, names: set[str]) -> None:
    if not isinstance(rankings, Mapping):
        raise InputError("results: 'rankings' must be a dict of mode to region to figure to ranking")
    for mode, regions in rankings.items():
        for region, by_name in (regions or {}).items():
            for name, r in (by_name or {}).items():
                where = f"rankings[{mode!r}][{region!r}][{name!r}]"
                if not isinstance(r, Mapping) or not isinstance(r.get("text"), str) \
                        or not isinstance(r.get("groups"), Sequence):
                    raise InputError(f"results: {where} must be a ranking (text, groups)")
                for g in r["groups"]:
                    unknown = set(g.get("members", [])) - names
                    if unknown:
                        raise InputError(f"results: {where} ranks {sorted(unknown)[0]!r}, which is no configuration")


def _check_configurations(configs: Sequence, root: Path | None) -> set[str]:
    """Check each configuration of the results (a dict with a unique name, figures, images
    and scalar extras); returns their names."""
    names: set[str] = set()
    for i, c in enumerate(configs):
        where = f"configurations[{i}]"
        if not isinstance(c, Mapping):
            raise InputError(f"results: {where} must be a dict")
        name = c.get("name")
        if not isinstance(name, str) or not name:
            raise InputError(f"results: {where} needs a 'name' (a non-empty string)")
        if name in names:
            raise InputError(f"results: two configurations are named {name!r}")
        names.add(name)
        if not any(k in c for k in _FIGURE_KEYS):
            raise InputError(f"results: {where} has no figures (metrics, estimates or direction)")
        _check_figures(c, where)
        _check_images(c.get("images", {}), f"{where}['images']", root)
        for k, v in c.items():
            if k not in _CONFIG_RESERVED and not (v is None or isinstance(v, (str, bool))
                                                  or _is_number(v)):
                raise InputError(f"results: {where}[{k!r}] must be a scalar "
                                 f"(string, number, bool or None), got {type(v).__name__}")
    return names


def validate_results(results: Mapping, out_dir: str | os.PathLike | None = None) -> None:
    """Check a results structure (see the module's docstring).

    Parameters
    ----------
    results : dict
        The results.
    out_dir : path-like, optional
        When given, every image path must name an existing file inside it.

    Raises
    ------
    InputError
        What is missing or wrong, named by its place in the structure.
    """
    if not isinstance(results, Mapping):
        raise InputError(f"results: expected a dict, got {type(results).__name__}")
    root = Path(out_dir) if out_dir is not None else None
    for key in ("settings", "versions", "timings"):
        if not isinstance(results.get(key), Mapping):
            raise InputError(f"results: '{key}' must be a dict")
    for key in ("statistics", "definitions"):
        if results.get(key) is not None and not isinstance(results[key], Mapping):
            raise InputError(f"results: '{key}' must be a dict")
    for key in ("mitsuba", "drjit", "variant"):
        if not isinstance(results["versions"].get(key), str):
            raise InputError(f"results: versions['{key}'] must be a string")
    for k, v in results["timings"].items():
        if not _is_number(v):
            raise InputError(f"results: timings[{k!r}] must be a number of seconds, got {v!r}")
    for key in ("noise_floor", "ground_truth"):
        holder = results.get(key)
        if holder is None:
            continue
        if not isinstance(holder, Mapping):
            raise InputError(f"results: '{key}' must be a dict")
        _check_figures(holder, key)
        _check_images(holder.get("images", {}), f"{key}['images']", root)
    configs = results.get("configurations")
    if not isinstance(configs, Sequence) or isinstance(configs, (str, bytes)):
        raise InputError("results: 'configurations' must be a list")
    names = _check_configurations(configs, root)
    if results.get("rankings") is not None:
        _check_rankings(results["rankings"], names)


# ------------------------------------------------------------------ values
def json_ready(v: Any) -> Any:
    """JSON-ready copy: numpy scalars and arrays to Python, paths to str, non-finite
    floats to 'inf' / '-inf' / 'nan'."""
    if isinstance(v, Mapping):
        return {str(k): json_ready(x) for k, x in v.items()}
    if isinstance(v, (list, tuple, np.ndarray)):
        return [json_ready(x) for x in (v.tolist() if isinstance(v, np.ndarray) else v)]
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        f = float(v)
        if math.isnan(f):
            return "nan"
        if math.isinf(f):
            return "inf" if f > 0 else "-inf"
        return f
    if isinstance(v, os.PathLike):
        return Path(v).as_posix()
    return v


def _as_float(v) -> float | None:
    if v is None:
        return None
    if isinstance(v, Mapping):
        return _as_float(v.get("value"))
    try:
        return float(v)
    except (TypeError, ValueError):
        return None


def csv_value(v) -> str:
    """A CSV cell: empty for None, floats as ``repr`` (every digit), else :func:`json_ready`'s text."""
    if v is None:
        return ""
    p = json_ready(v)
    return repr(p) if isinstance(p, float) else str(p)


def _short(x) -> str:
    f = _as_float(x)
    return _fmt(x) if f is None or not math.isfinite(f) else f"{f:.3g}"


def _fmt(v) -> str:
    """A number, 4 significant digits; an estimate below the noise as its upper bound."""
    if isinstance(v, Mapping) and v.get("below_noise"):
        return f"< {_short(v.get('high'))}, below the noise"
    f = _as_float(v)
    if f is None:
        return "–" if v is None else str(v)
    if math.isnan(f):
        return "nan"
    if math.isinf(f):
        return "∞" if f > 0 else "-∞"
    return f"{f:.4g}"


def _fmt_interval(e: Mapping) -> str:
    """``[low, high]`` of an interval dict, 3 significant digits."""
    return f"[{_short(e.get('low'))}, {_short(e.get('high'))}]"


#: How a verdict other than "resolved" is marked beside a value.
_VERDICT_MARKS = {"indistinguishable": "≈ truth", "unresolved": "unresolved"}


def _verdict_mark(v) -> str:
    return _VERDICT_MARKS.get(v.get("verdict"), "") if isinstance(v, Mapping) else ""


def _within_noise(value, floor, better: str) -> bool:
    """A value not above the floor: a number at or below it, or an interval whose upper
    end is at or below the floor's (for ``better == 'higher'``: the other way round)."""
    if isinstance(value, Mapping) and isinstance(floor, Mapping):
        v, f = (_as_float(value.get("high")), _as_float(floor.get("high"))) if better == "lower" else \
               (_as_float(value.get("low")), _as_float(floor.get("low")))
    else:
        v, f = _as_float(value), _as_float(floor)
    if v is None or f is None or not (math.isfinite(v) and math.isfinite(f)):
        return False
    return v >= f if better == "higher" else v <= f


# ---------------------------------------------------------------- rankings
def _rank_labels(results: Mapping) -> dict[tuple[str, str, str], dict[str, str]]:
    """(mode, region, figure) -> configuration name -> its place in that ranking: ``'~'``
    (indistinguishable from the truth) or ``'#g'``, g the 1-based ranked group (ties share it)."""
    out = {}
    for mode, regions in (results.get("rankings") or {}).items():
        for region, by_name in (regions or {}).items():
            for name, r in (by_name or {}).items():
                labels, g = {}, 0
                for group in r["groups"]:
                    if not group.get("indistinguishable"):
                        g += 1
                    for member in group["members"]:
                        labels[member] = "~" if group.get("indistinguishable") else f"#{g}"
                out[(mode, region, name)] = labels
    return out


def _rank_of(labels: Mapping, config: Mapping, region: str, name: str) -> str | None:
    return labels.get((config.get("mode"), region, name), {}).get(config["name"])


# -------------------------------------------------------------- documents
def to_json_document(results: Mapping, contact_sheet_path: str | None = None) -> dict:
    """The content of ``report.json``: the results made JSON-ready, plus ``schema``,
    ``metric_info`` and (when given) ``contact_sheet``."""
    doc = {"schema": SCHEMA}
    doc.update(json_ready(results))
    definitions = results.get("definitions")
    doc["metric_info"] = {m: metric_info(m, definitions) for m in metric_columns(results)}
    if contact_sheet_path is not None:
        doc["contact_sheet"] = contact_sheet_path
    return doc


def _config_fields(results: Mapping) -> list[str]:
    fields: list[str] = []
    for c in results["configurations"]:
        for k in c:
            if k not in _CONFIG_RESERVED and k not in fields:
                fields.append(k)
    return fields


def _csv_text(results: Mapping) -> str:
    fields = _config_fields(results)
    names = metric_columns(results)
    rows = [figures(c) for c in results["configurations"]]
    with_interval = {m for m in names if any(isinstance(r.get(m), Mapping) for r in rows)}
    signed = {m for m in names if any(isinstance(r.get(m), Mapping) and "signed" in r[m] for r in rows)}
    judged = {m for m in names if any(isinstance(r.get(m), Mapping) and "verdict" in r[m] for r in rows)}
    header = ["name"] + fields
    for m in names:
        header += [m, f"{m}.low", f"{m}.high"] if m in with_interval else [m]
        header += [f"{m}.signed"] if m in signed else []
        header += [f"{m}.verdict"] if m in judged else []
    buf = _text_io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(header)
    for c, row in zip(results["configurations"], rows):
        cells = [c["name"]] + [csv_value(c.get(f)) for f in fields]
        for m in names:
            v = row.get(m)
            e = v if isinstance(v, Mapping) else {"value": v}
            if m in with_interval:
                cells += [csv_value(e.get(k)) for k in ("value", "low", "high")]
            else:
                cells.append(csv_value(v))
            if m in signed:
                cells.append(csv_value((e.get("signed") or {}).get("value")))
            if m in judged:
                cells.append(csv_value(e.get("verdict")))
        writer.writerow(cells)
    return buf.getvalue()


#: The style sheet of the HTML reports (compare's and sweep's).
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
    grey = rank == "~" or _within_noise(v, floor, better) or _verdict_mark(v) == _VERDICT_MARKS["indistinguishable"]
    reason = v.get("reason") if isinstance(v, Mapping) else None
    title = reason or ("not above the noise floor" if grey else None)
    cls = (" class='noise'" if grey else "") + (f" title='{html.escape(title)}'" if title else "")
    ci = f"<span class='ci'>{html.escape(_fmt_interval(v))}</span>" if isinstance(v, Mapping) else ""
    if _verdict_mark(v):
        ci += f"<span class='ci'>{html.escape(_verdict_mark(v))}</span>"
    mark = f"<span class='rank'>{html.escape(rank)}</span>" if rank else ""
    fl = f"<span class='floor'>floor {_fmt(floor)}</span>" if show_floor and floor is not None else ""
    return f"<td{cls}>{html.escape(_fmt(v))}{mark}{ci}{fl}</td>"


def _metrics_table(results: Mapping, names: Sequence[str], info: Mapping, region: str | None = None) -> str:
    """An HTML table of figures: the noise floor's row, the ground truth's, then one row per
    configuration (its scalar fields first; a value not above the floor greyed). With a
    ``region``, ``names`` are base names read in that region, each with its rank, and the
    configurations go by their names alone."""
    floor = figures(results.get("noise_floor"))
    gt = figures(results.get("ground_truth"))
    fields = [] if region else _config_fields(results)
    labels = _rank_labels(results)
    keys = [_suffixed(n, region) if region else n for n in names]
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
                             _rank_of(labels, c, region, n) if region else None, show_floor=not region)
                 for n, k in zip(names, keys)]
        body.append(f"<tr><td class='row'>{html.escape(c['name'])}</td>" + "".join(
            f"<td class='row'>{html.escape(_fmt(c.get(f)) if _is_number(c.get(f)) else str(c.get(f, '')))}"
            "</td>" for f in fields) + "".join(cells) + "</tr>")
    return (f"<div class='scroll'><table class='metrics'><thead>{head}</thead>"
            f"<tbody>{''.join(body)}</tbody></table></div>")


def _indistinguishable_text(statistics: Mapping) -> str:
    """The stated threshold of "indistinguishable from the truth", in words."""
    return (statistics.get("indistinguishable") or {}).get("text", "a stated fraction of the signal")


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
             f"{_indistinguishable_text(s)}); unresolved (neither: the interval is merely wide, or a mean lies "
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
            f"{html.escape(_indistinguishable_text(results.get('statistics') or {}))}; not ranked). "
            "Unresolved configurations are ranked by their paired differences like the others.</p>"
            f"<ul class='rankings'>{''.join(items)}</ul>")


def _direction_cell(d: Mapping | None) -> str:
    if d is None:
        return "<td class='noise'>empty<span class='ci'>no directions</span></td>"
    return f"<td>{_fmt(d.get('rmse'))}<span class='ci'>({_fmt(d.get('relative'))})</span></td>"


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
        names = [_suffixed(n, region) for n in headline]
        parts += [f"<h3>{html.escape(region)}</h3>",
                  _metrics_table(results, headline, {k: info_of(k) for k in names}, region)]
    return "".join(parts)


def _html_text(results: Mapping, sheet: str | None) -> str:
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


# ----------------------------------------------------------- contact sheet
def _draw_contact_sheet(png_paths: Sequence[Path], labels: Sequence[str], target: Path,
                        columns: int | None, title: str | None) -> None:
    from PIL import Image

    from .measure.heatmap import pyplot

    plt = pyplot()
    n = len(png_paths)
    cols = columns or min(n, 4)
    rows = -(-n // cols)
    images = []
    for p in png_paths:
        try:
            with Image.open(p) as im:
                images.append(np.asarray(im.convert("RGB")))
        except (OSError, ValueError) as e:
            raise InputError(f"contact sheet: cannot read {p}: {e}") from None
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 3.2 * rows + (0.4 if title else 0)),
                             squeeze=False)
    try:
        for ax in axes.ravel():
            ax.axis("off")
        for ax, im, label in zip(axes.ravel(), images, labels):
            ax.imshow(im, interpolation="nearest")
            ax.set_title(label, fontsize=10)
        if title:
            fig.suptitle(title, fontsize=12)
        fig.tight_layout()
        fig.savefig(target, format="png", dpi=100)
    finally:
        plt.close(fig)


def _sheet_args(png_paths, labels, columns) -> tuple[list[Path], list[str]]:
    paths = [Path(p) for p in png_paths]
    labels = [str(x) for x in labels]
    if not paths:
        raise InputError("contact sheet: no images given")
    if len(labels) != len(paths):
        raise InputError(f"contact sheet: {len(paths)} images but {len(labels)} labels")
    for p in paths:
        if not p.is_file():
            raise InputError(f"contact sheet: {p} does not exist")
    if columns is not None and (int(columns) != columns or columns < 1):
        raise InputError(f"contact sheet: columns must be a positive integer, got {columns!r}")
    return paths, labels


def contact_sheet(png_paths: Sequence[str | os.PathLike], labels: Sequence[str],
                  out_png: str | os.PathLike, columns: int | None = None,
                  title: str | None = None) -> Path:
    """Draw images side by side in a grid, each with its label as title; atomically.

    Parameters
    ----------
    png_paths : sequence of path-like
        The images (PNG or any format Pillow reads), drawn left to right, top to bottom.
    labels : sequence of str
        One title per image.
    out_png : path-like
        The PNG to write (folders are created).
    columns : int, optional
        Images per row; default ``min(n, 4)``.
    title : str, optional
        A title over the whole sheet.

    Returns
    -------
    pathlib.Path
        ``out_png``.
    """
    paths, labels = _sheet_args(png_paths, labels, columns)
    out = Path(out_png)
    return write_atomic([(out, lambda tmp: _draw_contact_sheet(paths, labels, tmp,
                                                                 columns, title))])[0]


def _sheet_entries(results: Mapping, out_dir: Path) -> tuple[list[Path], list[str]]:
    def pick(images: Mapping):
        if not images:
            return None
        return images.get("render", next(iter(images.values())))

    paths, labels = [], []
    gt = pick((results.get("ground_truth") or {}).get("images", {}))
    if gt is not None:
        paths.append(out_dir / gt)
        labels.append("ground truth")
    for c in results["configurations"]:
        p = pick(c.get("images", {}))
        if p is not None:
            paths.append(out_dir / p)
            labels.append(c["name"])
    return paths, labels


# ------------------------------------------------------------------ writing
def _text_writer(text: str) -> Callable[[Path], None]:
    def write(tmp: Path) -> None:
        tmp.write_text(text, encoding="utf-8")

    return write


def write_report(results: Mapping, out_dir: str | os.PathLike,
                 sheet: bool = True) -> dict[str, Path]:
    """Write ``report.json``, ``report.csv``, ``report.html`` (and the contact sheet).

    Parameters
    ----------
    results : dict
        The results structure (module docstring); image paths relative to ``out_dir``.
    out_dir : path-like
        The output folder (created if missing).
    sheet : bool
        Draw ``contact_sheet.png`` from the ground truth's and each configuration's
        ``render`` image (else its first image), when there is any image.

    Returns
    -------
    dict of str to pathlib.Path
        ``{"json": ..., "csv": ..., "html": ..., "contact_sheet": ...}`` (the last only
        when drawn).

    Raises
    ------
    InputError
        A malformed results structure or a missing image; nothing is written then.
    """
    out = Path(out_dir)
    validate_results(results, out)
    sheet_rel = None
    jobs: list[tuple[Path, Callable[[Path], None]]] = []
    if sheet:
        paths, labels = _sheet_entries(results, out)
        if paths:
            sheet_rel = CONTACT_SHEET
            paths, labels = _sheet_args(paths, labels, None)
            jobs.append((out / CONTACT_SHEET, lambda tmp: _draw_contact_sheet(
                paths, labels, tmp, None, "ground truth and configurations")))
    doc = to_json_document(results, sheet_rel)
    json_text = json.dumps(doc, indent=2, allow_nan=False, ensure_ascii=False) + "\n"
    jobs += [(out / "report.json", _text_writer(json_text)),
             (out / "report.csv", _text_writer(_csv_text(results))),
             (out / "report.html", _text_writer(_html_text(results, sheet_rel)))]
    written = write_atomic(jobs)
    keys = (["contact_sheet"] if sheet_rel else []) + ["json", "csv", "html"]
    return dict(zip(keys, written))


# -------------------------------------------------------------- terminal
def _table_cell(v, rank=None) -> str:
    """A terminal table's cell: the value and its rank, then its interval and verdict mark."""
    text = _fmt(v).replace(", below", "\nbelow") + (f" {rank}" if rank else "")
    if not isinstance(v, Mapping):
        return text
    return "\n".join(part for part in (text, _fmt_interval(v), _verdict_mark(v)) if part)


def _configuration_cells(c: Mapping, cols, keys, labels, region: str, floor: Mapping, info: Mapping):
    """A configuration's cells of the terminal table, ``(text, dim)`` each: dim where the value
    is not above the noise floor or is indistinguishable from the truth."""
    values = figures(c)
    for m, k in zip(cols, keys):
        rank = _rank_of(labels, c, region, m)
        dim = rank == "~" or _within_noise(values.get(k), floor.get(k), info[k]["better"]) \
            or _verdict_mark(values.get(k)) == _VERDICT_MARKS["indistinguishable"]
        yield _table_cell(values.get(k), rank), dim


def _print_table_notes(results: Mapping, console, cols: Sequence[str], region: str) -> None:
    """Under the table: how its figures were estimated, and the rankings of its columns."""
    s = results.get("statistics") or {}
    if s:
        console.print(f"K = {s.get('pairs')} seed pairs, {100 * float(s.get('level', 0)):g} % {s.get('method')} "
                      "intervals; rmse, relmse and the aliasing figures unbiased (noise removed; '< x, below the noise': "
                      "an estimate <= 0, shown as its upper bound), the others means over pairs; #g ranked group, "
                      "~ / ≈ truth: indistinguishable from the truth (upper end below "
                      f"{_indistinguishable_text(s)}); unresolved: the interval is merely wide. "
                      "More in report.html.",
                      highlight=False)
    for mode, regions in (results.get("rankings") or {}).items():
        for m in cols:
            r = ((regions or {}).get(region) or {}).get(m)
            if r is not None:
                console.print(f"{mode} {m}: {r['text']}", highlight=False)


def print_table(results: Mapping, console=None, metrics: Sequence[str] | None = None,
                region: str = _TOTAL):
    """Print the figure table with rich, and the rankings under it: the noise floor and the
    ground truth's own figures first, then one row per configuration; each cell its value
    and rank (``#g`` its ranked group, ``~`` indistinguishable from the truth) over its
    interval; values not above the floor, or indistinguishable, dim.

    Parameters
    ----------
    results : dict
        The results structure.
    console : rich.console.Console, optional
        Where to print; default a new ``Console()`` (standard output).
    metrics : sequence of str, optional
        Which figures (base names); default ``statistics["headline"]`` where the results
        have one, else every figure (:func:`metric_columns`).
    region : str
        The region the figures are read in (``total``: the whole image).

    Returns
    -------
    rich.table.Table
        The table printed.
    """
    from rich.console import Console
    from rich.table import Table
    from rich.text import Text

    validate_results(results)
    headline = (results.get("statistics") or {}).get("headline")
    cols = list(metrics) if metrics is not None else list(headline) if headline else metric_columns(results)
    keys = [_suffixed(m, region) for m in cols]
    definitions = results.get("definitions")
    info = {k: metric_info(k, definitions) for k in keys}
    floor = figures(results.get("noise_floor"))
    gt = figures(results.get("ground_truth"))
    labels = _rank_labels(results)
    table = Table(title=f"mi-envmap compare ({region})", header_style="bold", pad_edge=False)
    table.add_column("configuration", style="bold", no_wrap=True)
    for m, k in zip(cols, keys):
        unit = info[k]["unit"]
        arrow = " ↑" if info[k]["better"] == "higher" else ""
        table.add_column(Text(f"{m}\n({unit}){arrow}" if unit else f"{m}{arrow}"), justify="right")

    if any(k in floor for k in keys):
        table.add_row(Text("noise floor"), *[Text(_table_cell(floor.get(k))) for k in keys], style="yellow")
    if any(k in gt for k in keys):
        table.add_row(Text("ground truth"), *[Text(_table_cell(gt.get(k))) for k in keys], style="green")
    for c in results["configurations"]:
        cells = [Text(text, style="dim" if dim else "")
                 for text, dim in _configuration_cells(c, cols, keys, labels, region, floor, info)]
        table.add_row(Text(c["name"]), *cells)
    console = console or Console()
    console.print(table)
    _print_table_notes(results, console, cols, region)
    return table


# ------------------------------------------------- other commands' tables
def _number(x: float, digits: int = 4) -> str:
    return "inf" if math.isinf(x) else f"{x:.{digits}f}"


def print_stats_table(stats: Mapping, file=None) -> None:
    """``{name: TexelStats}`` (mi_envmap.measure.analysis) as a rich table (on stdout unless
    ``file`` is given)."""
    from rich.console import Console
    from rich.table import Table

    console = Console(file=file or sys.stdout)
    if not console.is_terminal:
        console = Console(file=file or sys.stdout, width=120)
    table = Table(title="Texel statistics (over texels wholly inside the valid region)")
    for header in ("parameterization", "N", "texels", "solid angle max/min",
                   "solid angle max/mean", "anisotropy max", "usage"):
        table.add_column(header, justify="left" if header == "parameterization" else "right")
    for name, s in stats.items():
        table.add_row(name, str(s.resolution), f"{s.texel_count:,}", _number(s.solid_angle_max_over_min),
                      _number(s.solid_angle_max_over_mean), _number(s.anisotropy_max, 2),
                      _number(s.texel_usage))
    console.print(table)


def print_lut_tables(normalization: list[dict], albedo: list[dict], file=None) -> None:
    """The rows of :func:`mi_envmap.optics.lut.normalization_error_table` and
    :func:`mi_envmap.optics.lut.albedo_error_table` as rich tables (on stdout unless ``file``)."""
    from rich.console import Console
    from rich.table import Table

    console = Console(file=file or sys.stdout)
    if not console.is_terminal:
        console = Console(file=file or sys.stdout, width=140)
    t = Table(title="Normalization cube map against exact normalisation "
                    f"({normalization[0]['directions']:,} uniform directions)" if normalization else "")
    for h in ("N", "filter", "storage", "angle mean (°)", "angle p99 (°)", "angle max (°)",
              "1-|v| mean", "||v|-1| max", "|v| min"):
        t.add_column(h, justify="left" if h in ("filter", "storage") else "right")
    for r in normalization:
        flt = r["filter"] + (f" (lod {r['mip_lod']:g})" if "mip_lod" in r else "")
        storage = "float32" if r["bits"] == "float32" else f"{r['bits']}-bit"
        t.add_row(str(r["resolution"]), flt, storage, f"{r['angle_mean_deg']:.4f}",
                  f"{r['angle_p99_deg']:.4f}", f"{r['angle_max_deg']:.4f}",
                  f"{r['length_error_mean']:.3g}", f"{r['length_error_max']:.3g}",
                  f"{r['length_min']:.6f}")
    if normalization:
        console.print(t)
    if albedo:
        a = Table(title=f"Directional albedo tables (cube map, {albedo[0]['table_spp']} samples "
                        f"per texel) against direct Monte Carlo ({albedo[0]['direct_spp']} "
                        f"samples, {albedo[0]['directions']} directions)")
        for h in ("BSDF", "N", "filter", "|error| mean", "|error| max", "direct std. error",
                  "albedo range"):
            a.add_column(h, justify="left" if h in ("BSDF", "filter") else "right")
        for r in albedo:
            a.add_row(r["bsdf"], str(r["resolution"]), r["filter"], f"{r['abs_error_mean']:.4f}",
                      f"{r['abs_error_max']:.4f}", f"{r['direct_std_error']:.4f}",
                      f"{r['albedo_min']:.3f} .. {r['albedo_max']:.3f}")
        console.print(a)
