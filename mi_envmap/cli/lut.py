"""``mi-envmap lut``: the errors of direction look-up tables (:mod:`mi_envmap.optics.lut`): the
normalization cube map against exact normalisation, and BSDF albedo tables against
direct Monte Carlo."""

from __future__ import annotations

import json
import sys

from .common import positive_int


def add_parser(sub) -> None:
    p = sub.add_parser("lut", help="errors of direction look-up tables (normalization cube map, "
                       "BSDF albedo)", description="Tabulate the normalization cube map at each "
                       "--res and measure its angular and length error against exact "
                       "normalisation (nearest, bilinear, mipmap) at --count uniform directions; "
                       "tabulate directional albedo tables at each --albedo-res and measure them "
                       "against direct Monte Carlo. Prints tables (or one JSON object).")
    p.add_argument("--res", type=positive_int, nargs="+", default=[8, 16, 32, 64, 128, 256], metavar="N",
                   help="normalization map resolutions (default 8 16 32 64 128 256)")
    p.add_argument("--bits", type=positive_int, default=None, metavar="B",
                   help="quantise the normalization maps to this many bits per channel")
    p.add_argument("--count", type=positive_int, default=1 << 18, metavar="C",
                   help="directions (default 262144)")
    p.add_argument("--albedo-res", type=positive_int, nargs="*", default=[4, 8, 16, 32], metavar="N",
                   help="albedo table resolutions (default 4 8 16 32; none: skip)")
    p.add_argument("--json", action="store_true", help="print JSON instead of tables")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..optics.lut import albedo_error_table, normalization_error_table
    from ..report import print_lut_tables

    norm = normalization_error_table(args.res, count=args.count, bits=args.bits)
    albedo = albedo_error_table(args.albedo_res) if args.albedo_res else []
    if args.json:
        sys.stdout.write(json.dumps({"normalization": norm, "albedo": albedo}, indent=2) + "\n")
    else:
        print_lut_tables(norm, albedo)
    return 0
