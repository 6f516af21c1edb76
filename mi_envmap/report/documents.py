"""``report.json`` and ``report.csv``: the documents of a results structure."""

from __future__ import annotations

import csv
import io as _text_io
from typing import Mapping

from .columns import CONFIG_RESERVED, SCHEMA, figures, metric_columns, metric_info
from .values import csv_value, json_ready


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


def config_fields(results: Mapping) -> list[str]:
    fields: list[str] = []
    for c in results["configurations"]:
        for k in c:
            if k not in CONFIG_RESERVED and k not in fields:
                fields.append(k)
    return fields


def csv_text(results: Mapping) -> str:
    fields = config_fields(results)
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
