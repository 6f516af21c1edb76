"""``mi-envmap convert IN OUT --to P --res N``: bake a map file or a built-in source into
a parameterization and write it."""

from __future__ import annotations

from ..errors import InputError
from .common import param_names, positive_int, status


def add_parser(sub) -> None:
    from ..envmap import FILTERS
    from ..sources import BUILTINS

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
    p.set_defaults(func=run)


def run(args) -> int:
    from .. import io as mio
    from ..limits import check_grid

    layout = mio.canonical_layout(args.layout, args.to) if args.layout else mio.layouts_for(args.to)[0]
    check_grid(args.to, args.res, args.samples)  # before reading the source
    outputs = mio.face_file_paths(args.output, args.to) if layout == "faces" else [args.output]
    for output in outputs:
        mio.check_output_path(output)
    source = _load_source(args.input, args.in_param, args.in_layout)
    env, files = bake_and_write(source, args.to, args.res, args.output, layout, args.samples, args.filter)
    f, h, w = env.shape
    power = env.power()
    print(f"wrote {', '.join(str(x) for x in files)}: {args.to} ({layout}), N = {args.res}")
    print(f"texels: {env.texel_count} ({f} x {h} x {w})")
    print(f"power (sum of texel radiance x solid angle, RGB): "
          f"{power[0]:.6g} {power[1]:.6g} {power[2]:.6g}")
    return 0


def _load_source(spec: str, in_param, in_layout):
    from ..sources import is_builtin, load_source

    if is_builtin(spec):
        if in_param or in_layout:
            raise InputError(f"--in-param and --in-layout describe a map file, not {spec}")
        return load_source(spec)
    return load_source(spec, param=in_param, layout=in_layout)


def bake_and_write(source, to: str, resolution: int, output, layout=None, samples: int = 4,
                   filter: str = "bilinear"):
    """Bake ``source`` into ``to`` (an EnvMap source looked up with ``filter``) and
    write it; returns (EnvMap, files written)."""
    from .. import io as mio
    from ..envmap import bake
    from ..limits import check_grid

    p = check_grid(to, resolution, samples)
    layout = mio.canonical_layout(layout, p.name) if layout else None
    with status(f"baking {to} at N = {resolution} ({samples} x {samples} samples per texel)"):
        env = bake(source, p, resolution, samples=samples, filter=filter)
    files = mio.write_map(output, p.name, env.texels, layout=layout)
    return env, files
