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

The package: :mod:`.columns` (the files' names, the figures' descriptions and columns),
:mod:`.validation`, :mod:`.values` (JSON, CSV and table forms of a value), :mod:`.documents`
(JSON and CSV), :mod:`.html_page`, :mod:`.contact_sheet`, :mod:`.writing` (every file at
once) and :mod:`.terminal` (compare's table and those of ``analyze`` and ``lut``). The sweep's,
texturing's and fit's pages use the shared writers named in ``__all__``.
"""

from __future__ import annotations

from .columns import CONTACT_SHEET, REPORT_FILES, SCHEMA, figures, metric_columns, metric_info
from .validation import validate_results
from .values import csv_value, json_ready
from .documents import to_json_document
from .html_page import REPORT_CSS, html_src, kv_table_html
from .contact_sheet import contact_sheet
from .writing import write_report
from .terminal import print_lut_tables, print_stats_table, print_table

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
