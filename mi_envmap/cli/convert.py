"""``mi-envmap convert IN OUT --to P --res N``: bake a map file or a built-in source into
a parameterization and write it."""

from __future__ import annotations

from .common import add_replace_file, param_names, positive_int, status


def add_parser(sub) -> None:
    from ..kernels import FILTERS
    from ..maps.sources import BUILTINS

    names = param_names()
    sources = "; ".join(f"builtin:{k} ({v})" for k, v in BUILTINS.items())
    p = sub.add_parser("convert", help="resample a map or a built-in source into a parameterization",
                       description="Bake IN into the parameterization --to at resolution --res "
                                   "(area-filtered, samples x samples per texel) and write OUT "
                                   f"(.exr or .png) atomically. IN: a map file, or {sources}.")
    p.add_argument("input", metavar="IN", help="map file or builtin:NAME[?key=value&...]")
    p.add_argument("output", metavar="OUT", help="output file (.exr, or .png for an 8-bit preview)")
    p.add_argument("--to", required=True, choices=names, metavar="P",
                   help=f"target parameterization: {', '.join(names)}")
    p.add_argument("--res", required=True, type=positive_int, metavar="N",
                   help="face edge N (latlong: N rows, 2N columns)")
    p.add_argument("--layout", metavar="L", help="file layout of OUT (default: the first of the "
                   "parameterization's layouts, e.g. cross-h for cube)")
    p.add_argument("--samples", type=positive_int, default=4, metavar="S",
                   help="area samples per texel along each axis (S x S per texel; default 4)")
    p.add_argument("--filter", choices=[f for f in FILTERS if f != "mipmap"], default="bilinear",
                   help="lookup of a source map file during the bake (default bilinear)")
    p.add_argument("--in-param", choices=names, metavar="P",
                   help="parameterization of IN, if its header does not say")
    p.add_argument("--in-layout", metavar="L", help="layout of IN, if its header does not say")
    p.add_argument("--no-bake-check", action="store_true",
                   help="skip the check of the bake against a converged bake (4 x the samples per axis)")
    add_replace_file(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from ..maps.convert import convert

    env, files, layout = convert(args.input, args.output, args.to, args.res, args.layout, args.samples,
                                 args.filter, args.in_param, args.in_layout, progress=status,
                                 force=args.force)
    f, h, w = env.shape
    power = env.power()
    print(f"wrote {', '.join(str(x) for x in files)}: {args.to} ({layout}), N = {args.res}")
    print(f"texels: {env.texel_count} ({f} x {h} x {w})")
    print(f"power (sum of texel radiance x solid angle, RGB): "
          f"{power[0]:.6g} {power[1]:.6g} {power[2]:.6g}")
    if not args.no_bake_check:
        from ..maps.envmap import bake_check, load_source

        source = load_source(args.input, param=args.in_param, layout=args.in_layout)
        with status("checking the bake against a converged one"):
            check = bake_check(env, source, args.samples, args.filter)
        print(f"bake error against a converged bake ({check['reference_samples']} x "
              f"{check['reference_samples']} samples per texel): relative RMS {check['relative_rms']:.3g}, "
              f"largest texel {check['max_relative']:.3g}, power {check['power']:.2g}")
    return 0
