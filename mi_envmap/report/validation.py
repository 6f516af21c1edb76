"""The check of a results structure (:func:`validate_results`) before anything is written."""

from __future__ import annotations

import os
from pathlib import Path, PurePosixPath
from typing import Mapping, Sequence

import numpy as np

from ..errors import InputError
from .columns import CONFIG_RESERVED, FIGURE_KEYS, NON_FINITE


def is_number(v) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)


def _is_value(v) -> bool:
    """A number, or a non-finite one as report.json writes it."""
    return is_number(v) or v in NON_FINITE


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
        if not any(k in c for k in FIGURE_KEYS):
            raise InputError(f"results: {where} has no figures (metrics, estimates or direction)")
        _check_figures(c, where)
        _check_images(c.get("images", {}), f"{where}['images']", root)
        for k, v in c.items():
            if k not in CONFIG_RESERVED and not (v is None or isinstance(v, (str, bool))
                                                  or is_number(v)):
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
        if not is_number(v):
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
