"""Do compare's answers survive a change of seed? Two reports of the same comparison made
with different ``--seed`` (disjoint seed sets), compared figure by figure.

    python bench/compare_stability.py RUN_A/report.json RUN_B/report.json [--region total]

For every figure (the headline ones, and the direction-space RMSE): Kendall's tau-b
between the two runs' rankings of the configurations, and the largest relative change
of a configuration's value between the runs, ``max |b - a| / |a|``. A report of schema
``mi-envmap-report/2`` (K seed pairs) is ranked by its own rankings, ties and "~ truth"
included (``mi_envmap.measure.stats.ranking_tau``), and the share of configurations whose two
intervals overlap is given; a report of schema ``/1`` (one seed pair, mi-envmap 0.1) is
ranked by its plain values. The issue's measurement: the mirror sphere at ``--res 64
--spp 16``, emitter mode, ``--seed 0`` against ``--seed 1``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys

from mi_envmap.measure import stats

#: Figures compared, in order: (name in a /2 report, name in a /1 report).
FIGURES = (("rmse", "rmse"), ("relmse", "relmse"), ("flip", "flip"), ("ciede2000_mean", "ciede2000_mean"),
           ("direction_rmse", "direction_rmse"))


def _value(config: dict, name: str, region: str, schema: str):
    """(value, interval or None) of a figure of one configuration."""
    if schema.endswith("/1"):
        return float(config["metrics"][name]), None
    if name == "direction_rmse":
        d = config.get("direction")
        return (math.nan, None) if d is None else (float(d[region]["rmse"]), None)
    e = (config["estimates"].get(region) or {}).get(name)
    return (math.nan, None) if e is None else (float(e["value"]), (float(e["low"]), float(e["high"])))


def _ranking(report: dict, name: str, region: str):
    """mode -> stats-like positions (name -> group index) from a /2 report's rankings."""
    out = {}
    for mode, regions in report["rankings"].items():
        r = (regions.get(region) or {}).get(name)
        if r is not None:
            out[mode] = {m: g for g, group in enumerate(r["groups"]) for m in group["members"]}
    return out


def compare_runs(a: dict, b: dict, region: str) -> list[dict]:
    """One row per figure: tau, largest relative change, interval overlap share."""
    schema = a["schema"]
    rows = []
    names = [c["name"] for c in a["configurations"]]
    if names != [c["name"] for c in b["configurations"]]:
        sys.exit("the two reports compare different configurations")
    for new, old in FIGURES:
        name = old if schema.endswith("/1") else new
        va, vb = ([_value(c, name, region, schema) for c in r["configurations"]] for r in (a, b))
        changes = [abs(y - x) / abs(x) for (x, _), (y, _) in zip(va, vb) if x != 0 and math.isfinite(x)]
        overlap = [ia[0] <= ib[1] and ib[0] <= ia[1] for (_, ia), (_, ib) in zip(va, vb) if ia and ib]
        if schema.endswith("/1") or name == "direction_rmse":
            values = [[x for x, _ in v] for v in (va, vb)]
            tau = stats.kendall_tau(*values) if all(map(math.isfinite, values[0] + values[1])) else math.nan
        else:
            pa, pb = _ranking(a, name, region), _ranking(b, name, region)
            taus = [stats.kendall_tau([pa[m][n] for n in pa[m]], [pb[m][n] for n in pa[m]]) for m in pa]
            tau = min(taus) if taus else math.nan
        rows.append({"figure": new, "tau": tau, "max_change": max(changes) if changes else math.nan,
                     "overlap": (sum(overlap) / len(overlap)) if overlap else math.nan,
                     "values": [[x for x, _ in va], [x for x, _ in vb]]})
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("first")
    parser.add_argument("second")
    parser.add_argument("--region", default="total", help="total, concentrated or rest (schema /2)")
    args = parser.parse_args(argv)
    a, b = (json.load(open(p)) for p in (args.first, args.second))
    if a["schema"] != b["schema"]:
        sys.exit("the two reports have different schemas")
    print(f"{a['schema']}, region {args.region}: {args.first} vs {args.second}")
    print(f"{'figure':16} {'tau':>6} {'max change':>11} {'intervals overlap':>18}")
    for row in compare_runs(a, b, args.region):
        overlap = "" if math.isnan(row["overlap"]) else f"{100 * row['overlap']:.0f} %"
        print(f"{row['figure']:16} {row['tau']:6.2f} {100 * row['max_change']:10.0f} % {overlap:>18}")
    floor = [r.get("noise_floor") or {} for r in (a, b)]
    if a["schema"].endswith("/1"):
        print("noise floor rmse:", ", ".join(f"{f.get('rmse', math.nan):.3g}" for f in floor))
    else:
        for f in floor:
            e = ((f.get("estimates") or {}).get(args.region) or {})
            print("noise floor:", "; ".join(f"{n} {e[n]['value']:.3g} [{e[n]['low']:.3g}, {e[n]['high']:.3g}]"
                                            for n in ("rmse", "rmse_plain") if n in e))
    return 0


if __name__ == "__main__":
    sys.exit(main())
