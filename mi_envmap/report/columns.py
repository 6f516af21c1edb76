"""What a report shows: its files' names, the description, unit and direction of each figure
(:func:`metric_info`), a holder's figures as one flat table (:func:`figures`), the columns
(:func:`metric_columns`) and the rank labels of the rankings."""

from __future__ import annotations

from typing import Any, Mapping




#: Schema tag written into report.json.
SCHEMA = "mi-envmap-report/2"
#: Names of the report files in the output folder.
REPORT_FILES = ("report.json", "report.csv", "report.html")
#: Name of the contact sheet drawn by :func:`write_report`.
CONTACT_SHEET = "contact_sheet.png"

#: The keys of a FIGURES holder.
FIGURE_KEYS = ("metrics", "estimates", "direction")
CONFIG_RESERVED = ("name", "images") + FIGURE_KEYS
#: How report.json writes the non-finite numbers (and what validation takes for them).
NON_FINITE = ("inf", "-inf", "nan")
#: The region whose figures go without a suffix.
TOTAL_REGION = "total"
#: direction[REGION]'s entries shown, by the names they go by.
_DIRECTION_FIGURES = {"rmse": "direction_rmse", "relative": "direction_rmse_rel"}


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
    from ..measure.figures import FIGURES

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


def suffixed_name(name: str, region: str) -> str:
    return name if region == TOTAL_REGION else f"{name}@{region}"


def figures(holder: Mapping | None) -> dict[str, Any]:
    """A FIGURES holder's figures as one flat table (module docstring): name -> number,
    or an interval dict E."""
    holder = holder or {}
    out: dict[str, Any] = dict(holder.get("metrics") or {})
    for region, by_name in (holder.get("estimates") or {}).items():
        for name, e in (by_name or {}).items():
            out[suffixed_name(name, region)] = e
    for region, d in (holder.get("direction") or {}).items():
        for key, name in _DIRECTION_FIGURES.items():
            if d is not None and key in d:
                out[suffixed_name(name, region)] = d[key]
    return out


def _holders(results: Mapping) -> list[Mapping]:
    return [*results.get("configurations", []), results.get("noise_floor") or {},
            results.get("ground_truth") or {}]


def metric_columns(results: Mapping) -> list[str]:
    """Every figure's name in the results, in report order: the order of
    ``definitions``, then of :data:`~mi_envmap.measure.figures.FIGURES`, each followed by its
    masked variants, then the
    other names as first seen."""
    from ..measure.figures import FIGURES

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


def rank_labels(results: Mapping) -> dict[tuple[str, str, str], dict[str, str]]:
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


def rank_of(labels: Mapping, config: Mapping, region: str, name: str) -> str | None:
    return labels.get((config.get("mode"), region, name), {}).get(config["name"])
