"""Every report file written at once (:func:`write_report`): all or none."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Callable, Mapping

from ..io import write_atomic
from .columns import CONTACT_SHEET
from .contact_sheet import draw_contact_sheet, sheet_args, sheet_entries
from .documents import csv_text, to_json_document
from .html_page import html_text
from .validation import validate_results


def text_writer(text: str) -> Callable[[Path], None]:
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
        paths, labels = sheet_entries(results, out)
        if paths:
            sheet_rel = CONTACT_SHEET
            paths, labels = sheet_args(paths, labels, None)
            jobs.append((out / CONTACT_SHEET, lambda tmp: draw_contact_sheet(
                paths, labels, tmp, None, "ground truth and configurations")))
    doc = to_json_document(results, sheet_rel)
    json_text = json.dumps(doc, indent=2, allow_nan=False, ensure_ascii=False) + "\n"
    jobs += [(out / "report.json", text_writer(json_text)),
             (out / "report.csv", text_writer(csv_text(results))),
             (out / "report.html", text_writer(html_text(results, sheet_rel)))]
    written = write_atomic(jobs)
    keys = (["contact_sheet"] if sheet_rel else []) + ["json", "csv", "html"]
    return dict(zip(keys, written))
