"""Tables in the terminal: compare's (:func:`print_table`) and those of ``analyze`` and ``lut``."""

from __future__ import annotations

import math
import sys
from typing import Mapping, Sequence

from .columns import TOTAL_REGION, figures, metric_columns, metric_info, rank_labels, rank_of, suffixed_name
from .validation import validate_results
from .values import (
    VERDICT_MARKS, format_interval, format_value, indistinguishable_text, verdict_mark,
    within_noise)


def _table_cell(v, rank=None) -> str:
    """A terminal table's cell: the value and its rank, then its interval and verdict mark."""
    text = format_value(v).replace(", below", "\nbelow") + (f" {rank}" if rank else "")
    if not isinstance(v, Mapping):
        return text
    return "\n".join(part for part in (text, format_interval(v), verdict_mark(v)) if part)


def _configuration_cells(c: Mapping, cols, keys, labels, region: str, floor: Mapping, info: Mapping):
    """A configuration's cells of the terminal table, ``(text, dim)`` each: dim where the value
    is not above the noise floor or is indistinguishable from the truth."""
    values = figures(c)
    for m, k in zip(cols, keys):
        rank = rank_of(labels, c, region, m)
        dim = rank == "~" or within_noise(values.get(k), floor.get(k), info[k]["better"]) \
            or verdict_mark(values.get(k)) == VERDICT_MARKS["indistinguishable"]
        yield _table_cell(values.get(k), rank), dim


def _print_table_notes(results: Mapping, console, cols: Sequence[str], region: str) -> None:
    """Under the table: how its figures were estimated, and the rankings of its columns."""
    s = results.get("statistics") or {}
    if s:
        console.print(f"K = {s.get('pairs')} seed pairs, {100 * float(s.get('level', 0)):g} % {s.get('method')} "
                      "intervals; rmse, relmse and the aliasing figures unbiased (noise removed; '< x, below the noise': "
                      "an estimate <= 0, shown as its upper bound), the others means over pairs; #g ranked group, "
                      "~ / ≈ truth: indistinguishable from the truth (upper end below "
                      f"{indistinguishable_text(s)}); unresolved: the interval is merely wide. "
                      "More in report.html.",
                      highlight=False)
    for mode, regions in (results.get("rankings") or {}).items():
        for m in cols:
            r = ((regions or {}).get(region) or {}).get(m)
            if r is not None:
                console.print(f"{mode} {m}: {r['text']}", highlight=False)


def print_table(results: Mapping, console=None, metrics: Sequence[str] | None = None,
                region: str = TOTAL_REGION):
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
    keys = [suffixed_name(m, region) for m in cols]
    definitions = results.get("definitions")
    info = {k: metric_info(k, definitions) for k in keys}
    floor = figures(results.get("noise_floor"))
    gt = figures(results.get("ground_truth"))
    labels = rank_labels(results)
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
