"""The report of a comparison: ``report.json``, ``report.csv``, ``report.html``, a contact
sheet, and a table in the terminal; and the terminal tables of ``analyze`` and ``lut``.

The results structure (a plain dict; :func:`validate_results` checks it) is::

    {
      "settings":   {...},                      # every setting of the run (JSON values)
      "versions":   {"mitsuba": "3.x", "drjit": "1.x", "variant": "llvm_ad_rgb", ...},
      "timings":    {"reference": 1.2, ...},    # seconds
      "noise_floor": {"rmse": 0.001, ...},      # optional: metric between two references
      "ground_truth": {                         # optional: the reference's own figures
          "metrics": {"raster_aliasing": 0.01, ...},
          "images":  {"render": "reference.png", ...}},
      "configurations": [
        {"name": "cube-emitter", "param": "cube", "mode": "emitter", ...,  # scalars
         "metrics": {"rmse": 0.02, "rmse@seam": 0.05, ...},
         "images":  {"render": "cube/render.png", "error": "cube/abs_error.png", ...}},
        ...]
    }

Image paths are relative to the output folder (the folder the report is written to),
with ``/`` separators, and must exist there. Metric names are those of
:data:`mi_envmap.metrics.METRICS` and :data:`mi_envmap.aliasing.MEASURES`, ``name@mask``
for a metric over the pixels of a mask, or any other name (shown without a unit).

Files (:func:`write_report`):

* ``report.json``: the results as given, plus ``"schema": "mi-envmap-report/1"``,
  ``"metric_info"`` (description, unit, which way is better, for every metric present)
  and ``"contact_sheet"`` (its path, when one is drawn). Strict JSON: non-finite numbers
  are written as the strings ``"inf"``, ``"-inf"``, ``"nan"`` (``float()`` reads them back).
* ``report.csv``: one row per configuration: ``name``, the configuration's other scalar
  fields, then one column per metric (registry order first). Numbers in full precision,
  non-finite ones as in the JSON, a missing value empty.
* ``report.html``: one page, with its style inline and no scripts: versions and
  settings, a table of every metric with the noise floor next to each error (a value not
  above its floor is greyed), timings, every image as an ``<img>`` relative link, and the
  contact sheet.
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
    "validate_results",
    "to_json_document",
    "write_report",
    "contact_sheet",
    "print_table",
    "print_stats_table",
    "print_lut_tables",
]

#: Schema tag written into report.json.
SCHEMA = "mi-envmap-report/1"
#: Names of the report files in the output folder.
REPORT_FILES = ("report.json", "report.csv", "report.html")
#: Name of the contact sheet drawn by :func:`write_report`.
CONTACT_SHEET = "contact_sheet.png"

_CONFIG_RESERVED = ("name", "metrics", "images")
#: How report.json writes the non-finite numbers (and what validation takes for them).
_NON_FINITE = ("inf", "-inf", "nan")


# ----------------------------------------------------------------- metrics
def metric_info(name: str) -> dict[str, str]:
    """Description, unit and better direction of a metric name.

    Parameters
    ----------
    name : str
        A name of :data:`mi_envmap.metrics.METRICS` or :data:`mi_envmap.aliasing.MEASURES`,
        ``name@mask`` for a masked metric, or any other name.

    Returns
    -------
    dict
        ``{"description": str, "unit": str, "better": "lower" | "higher"}``; unknown
        names get an empty description and unit and ``"lower"``.
    """
    from .aliasing import MEASURES
    from .metrics import METRICS

    base, _, mask = name.partition("@")
    if base in METRICS:
        m = METRICS[base]
        info = {"description": m.description, "unit": m.unit, "better": m.better}
    elif base in MEASURES:
        description, unit = MEASURES[base]
        info = {"description": description, "unit": unit, "better": "lower"}
    else:
        info = {"description": "", "unit": "", "better": "lower"}
    if mask:
        info["description"] = (f"{info['description']}, " if info["description"] else "") + \
            f"over the pixels of mask '{mask}'"
    return info


def metric_columns(results: Mapping) -> list[str]:
    """Every metric name in the results, in report order: the registry's order
    (:data:`~mi_envmap.metrics.METRICS`, then :data:`~mi_envmap.aliasing.MEASURES`),
    each followed by its masked variants, then the other names as first seen."""
    from .aliasing import MEASURES
    from .metrics import METRICS

    seen: list[str] = []
    sources = [c.get("metrics", {}) for c in results.get("configurations", [])]
    sources.append(results.get("noise_floor") or {})
    sources.append((results.get("ground_truth") or {}).get("metrics", {}))
    for metrics in sources:
        for k in metrics:
            if k not in seen:
                seen.append(k)
    order = {n: i for i, n in enumerate(list(METRICS) + list(MEASURES))}
    first = {n: i for i, n in enumerate(seen)}

    def key(name: str):
        base, _, mask = name.partition("@")
        rank = order.get(base, len(order) + first.get(base, first[name]))
        return (rank, bool(mask), first[name])

    return sorted(seen, key=key)


# -------------------------------------------------------------- validation
def _is_number(v) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)


def _check_metrics(metrics, where: str) -> None:
    if not isinstance(metrics, Mapping):
        raise InputError(f"results: {where} must be a dict of metric name to number")
    for k, v in metrics.items():
        if not isinstance(k, str) or not k:
            raise InputError(f"results: {where} has a metric name that is not a string: {k!r}")
        if v is not None and not _is_number(v) and v not in _NON_FINITE:
            raise InputError(f"results: {where}[{k!r}] must be a number, None or one of "
                             f"'inf', '-inf', 'nan', got {v!r}")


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
    for key in ("mitsuba", "drjit", "variant"):
        if not isinstance(results["versions"].get(key), str):
            raise InputError(f"results: versions['{key}'] must be a string")
    for k, v in results["timings"].items():
        if not _is_number(v):
            raise InputError(f"results: timings[{k!r}] must be a number of seconds, got {v!r}")
    if results.get("noise_floor") is not None:
        _check_metrics(results["noise_floor"], "noise_floor")
    gt = results.get("ground_truth")
    if gt is not None:
        if not isinstance(gt, Mapping):
            raise InputError("results: 'ground_truth' must be a dict")
        _check_metrics(gt.get("metrics", {}), "ground_truth['metrics']")
        _check_images(gt.get("images", {}), "ground_truth['images']", root)
    configs = results.get("configurations")
    if not isinstance(configs, Sequence) or isinstance(configs, (str, bytes)):
        raise InputError("results: 'configurations' must be a list")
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
        _check_metrics(c.get("metrics"), f"{where}['metrics']")
        _check_images(c.get("images", {}), f"{where}['images']", root)
        for k, v in c.items():
            if k not in _CONFIG_RESERVED and not (v is None or isinstance(v, (str, bool))
                                                  or _is_number(v)):
                raise InputError(f"results: {where}[{k!r}] must be a scalar "
                                 f"(string, number, bool or None), got {type(v).__name__}")


# ------------------------------------------------------------------ values
def _plain(v: Any) -> Any:
    """JSON-ready copy: numpy scalars and arrays to Python, paths to str, non-finite
    floats to 'inf' / '-inf' / 'nan'."""
    if isinstance(v, Mapping):
        return {str(k): _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple, np.ndarray)):
        return [_plain(x) for x in (v.tolist() if isinstance(v, np.ndarray) else v)]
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
    try:
        return float(v)
    except (TypeError, ValueError):
        return None


def _csv_value(v) -> str:
    if v is None:
        return ""
    p = _plain(v)
    return repr(p) if isinstance(p, float) else str(p)


def _fmt(v) -> str:
    f = _as_float(v)
    if f is None:
        return "–" if v is None else str(v)
    if math.isnan(f):
        return "nan"
    if math.isinf(f):
        return "∞" if f > 0 else "-∞"
    return f"{f:.4g}"


def _within_noise(value, floor, better: str) -> bool:
    v, f = _as_float(value), _as_float(floor)
    if v is None or f is None or not (math.isfinite(v) and math.isfinite(f)):
        return False
    return v >= f if better == "higher" else v <= f


# -------------------------------------------------------------- documents
def to_json_document(results: Mapping, contact_sheet_path: str | None = None) -> dict:
    """The content of ``report.json``: the results made JSON-ready, plus ``schema``,
    ``metric_info`` and (when given) ``contact_sheet``."""
    doc = {"schema": SCHEMA}
    doc.update(_plain(results))
    doc["metric_info"] = {m: metric_info(m) for m in metric_columns(results)}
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
    metrics = metric_columns(results)
    buf = _text_io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(["name"] + fields + metrics)
    for c in results["configurations"]:
        writer.writerow([c["name"]] + [_csv_value(c.get(f)) for f in fields]
                        + [_csv_value(c["metrics"].get(m)) for m in metrics])
    return buf.getvalue()


_CSS = """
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
span.unit { display: block; font-weight: 400; font-size: 11px; color: #d7deea; }
table.kv td { text-align: left; }
div.images { display: flex; flex-wrap: wrap; gap: 12px; margin-bottom: 16px; }
figure { margin: 0; }
figure img { width: 256px; height: auto; image-rendering: pixelated; border: 1px solid #ccc;
             display: block; }
div.scroll { overflow-x: auto; max-width: 100%; }
figcaption { font-size: 12px; color: #444; }
img.sheet { max-width: 100%; border: 1px solid #ccc; }
"""


def _kv_table(d: Mapping) -> str:
    rows = "".join(f"<tr><td class='row'>{html.escape(str(k))}</td>"
                   f"<td>{html.escape(json.dumps(_plain(v)) if not isinstance(v, str) else v)}"
                   f"</td></tr>" for k, v in d.items())
    return f"<table class='kv'>{rows}</table>"


def _src(rel) -> str:
    return html.escape(quote(Path(rel).as_posix(), safe="/"), quote=True)


def _figures(title: str, images: Mapping) -> str:
    if not images:
        return ""
    figs = "".join(f"<figure><img src='{_src(p)}' alt='{html.escape(title)}: "
                   f"{html.escape(label)}'><figcaption>{html.escape(label)}</figcaption></figure>"
                   for label, p in images.items())
    return f"<h3>{html.escape(title)}</h3><div class='images'>{figs}</div>"


def _metrics_table(results: Mapping, metrics: Sequence[str], info: Mapping) -> str:
    """The HTML table of every metric: the noise floor's row, the ground truth's, then one
    row per configuration (its scalar fields first; a value not above the floor greyed)."""
    floor = results.get("noise_floor") or {}
    gt = results.get("ground_truth") or {}
    fields = _config_fields(results)
    head = "<tr><th class='row'>configuration</th>" + "".join(
        f"<th class='row'>{html.escape(f)}</th>" for f in fields) + "".join(
        f"<th title='{html.escape(info[m]['description'])}'>{html.escape(m)}"
        f"<span class='unit'>{html.escape(info[m]['unit']) or '&nbsp;'}"
        f"{' ↑' if info[m]['better'] == 'higher' else ''}</span></th>" for m in metrics) + "</tr>"
    body = []
    blanks = "".join("<td></td>" for _ in fields)
    if floor:
        body.append("<tr class='floor'><td class='row'>noise floor (reference vs reference)"
                    f"</td>{blanks}" + "".join(f"<td>{_fmt(floor.get(m))}</td>"
                                                for m in metrics) + "</tr>")
    if gt.get("metrics"):
        body.append(f"<tr class='truth'><td class='row'>ground truth</td>{blanks}" + "".join(
            f"<td>{_fmt(gt['metrics'].get(m))}</td>" for m in metrics) + "</tr>")
    for c in results["configurations"]:
        cells = []
        for m in metrics:
            v = c["metrics"].get(m)
            f = floor.get(m)
            cls = " class='noise' title='not above the noise floor'" \
                if _within_noise(v, f, info[m]["better"]) else ""
            fl = f"<span class='floor'>floor {_fmt(f)}</span>" if m in floor else ""
            cells.append(f"<td{cls}>{_fmt(v)}{fl}</td>")
        body.append(f"<tr><td class='row'>{html.escape(c['name'])}</td>" + "".join(
            f"<td class='row'>{html.escape(_fmt(c.get(f)) if _is_number(c.get(f)) else str(c.get(f, '')))}"
            "</td>" for f in fields) + "".join(cells) + "</tr>")
    return (f"<div class='scroll'><table class='metrics'><thead>{head}</thead>"
            f"<tbody>{''.join(body)}</tbody></table></div>")


def _html_text(results: Mapping, sheet: str | None) -> str:
    metrics = metric_columns(results)
    info = {m: metric_info(m) for m in metrics}
    gt = results.get("ground_truth") or {}
    versions = results["versions"]
    subtitle = ", ".join(f"{k} {v}" for k, v in versions.items())
    parts = [
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
        "<title>mi-envmap comparison report</title>",
        f"<style>{_CSS}</style></head><body>",
        "<h1>mi-envmap comparison report</h1>",
        f"<p>{html.escape(subtitle)}</p>",
        "<h2>Metrics</h2>",
        "<p>Each error with the noise floor under it: the same metric between two "
        "references rendered with different seeds. Greyed: not above the floor. "
        "↑: higher is better.</p>",
        _metrics_table(results, metrics, info),
    ]
    if sheet:
        parts += ["<h2>Contact sheet</h2>",
                  f"<img class='sheet' src='{_src(sheet)}' alt='contact sheet'>"]
    parts.append("<h2>Images</h2>")
    parts.append(_figures("ground truth", gt.get("images", {})))
    parts += [_figures(c["name"], c.get("images", {})) for c in results["configurations"]]
    parts += ["<h2>Settings</h2>", _kv_table(results["settings"]),
              "<h2>Versions</h2>", _kv_table(versions),
              "<h2>Timings (s)</h2>", _kv_table({k: round(float(v), 3) for k, v in
                                                 results["timings"].items()}),
              "<h2>Metric definitions</h2>",
              _kv_table({m: f"{info[m]['description']} [{info[m]['unit']}]" for m in metrics}),
              "</body></html>\n"]
    return "\n".join(p for p in parts if p)


# ----------------------------------------------------------- contact sheet
def _draw_contact_sheet(png_paths: Sequence[Path], labels: Sequence[str], target: Path,
                        columns: int | None, title: str | None) -> None:
    from PIL import Image

    from .heatmap import pyplot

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
def print_table(results: Mapping, console=None, metrics: Sequence[str] | None = None):
    """Print the metric table with rich: the noise floor and the ground truth's own
    figures first, then one row per configuration (values not above the floor dim).

    Parameters
    ----------
    results : dict
        The results structure.
    console : rich.console.Console, optional
        Where to print; default a new ``Console()`` (standard output).
    metrics : sequence of str, optional
        Which columns; default every metric (:func:`metric_columns`).

    Returns
    -------
    rich.table.Table
        The table printed.
    """
    from rich.console import Console
    from rich.table import Table
    from rich.text import Text

    validate_results(results)
    cols = list(metrics) if metrics is not None else metric_columns(results)
    info = {m: metric_info(m) for m in cols}
    floor = results.get("noise_floor") or {}
    gt = (results.get("ground_truth") or {}).get("metrics", {})
    table = Table(title="mi-envmap compare", header_style="bold")
    table.add_column("configuration", style="bold", no_wrap=True)
    for m in cols:
        unit = info[m]["unit"]
        arrow = " ↑" if info[m]["better"] == "higher" else ""
        table.add_column(Text(f"{m}\n({unit}){arrow}" if unit else f"{m}{arrow}"),
                         justify="right")
    if floor:
        table.add_row(Text("noise floor"), *[Text(_fmt(floor.get(m))) for m in cols],
                      style="yellow")
    if gt:
        table.add_row(Text("ground truth"), *[Text(_fmt(gt.get(m))) for m in cols],
                      style="green")
    for c in results["configurations"]:
        cells = []
        for m in cols:
            v = c["metrics"].get(m)
            dim = _within_noise(v, floor.get(m), info[m]["better"])
            cells.append(Text(_fmt(v), style="dim" if dim else ""))
        table.add_row(Text(c["name"]), *cells)
    (console or Console()).print(table)
    return table


# ------------------------------------------------- other commands' tables
def _number(x: float, digits: int = 4) -> str:
    return "inf" if math.isinf(x) else f"{x:.{digits}f}"


def print_stats_table(stats: Mapping, file=None) -> None:
    """``{name: TexelStats}`` (mi_envmap.analysis) as a rich table (on stdout unless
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
    """The rows of :func:`mi_envmap.lut.normalization_error_table` and
    :func:`mi_envmap.lut.albedo_error_table` as rich tables (on stdout unless ``file``)."""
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
