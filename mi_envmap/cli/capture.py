"""``mi-envmap capture SCENE.xml (--at X,Y,Z | --object ID) --to P --res N -o OUT``: a
dynamic environment map, the scene rendered outward from a point."""

from __future__ import annotations

import time

from .common import add_replace_file, param_names, point, positive_int, status


def add_parser(sub) -> None:
    names = param_names()
    p = sub.add_parser("capture", help="render a scene outward from a point into an environment map",
                       description="A dynamic environment map: the scene seen from --at or from the "
                                   "centre of --object (left out of the capture), written as a map "
                                   "file that reflectmap and the <name>_envmap emitters load.")
    p.add_argument("scene", metavar="SCENE.xml")
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--at", type=point, metavar="X,Y,Z", help="capture point, world space")
    where.add_argument("--object", metavar="ID", help="capture from the centre of this shape (by id)")
    p.add_argument("--to", required=True, choices=names, metavar="P", help=f"parameterization: {', '.join(names)}")
    p.add_argument("--res", required=True, type=positive_int, metavar="N", help="face edge N")
    p.add_argument("--spp", type=positive_int, default=64, metavar="S", help="samples per texel (default 64)")
    p.add_argument("--method", choices=["texels", "cube-passes"], default="texels",
                   help="texels: one ray bundle per texel (any P); cube-passes: six 90-degree "
                        "perspective renders (cube only)")
    p.add_argument("--seed", type=int, default=0, metavar="K")
    p.add_argument("-o", "--output", required=True, metavar="OUT", help="map file (.exr)")
    add_replace_file(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from .. import io as mio
    from ..optics.capture import capture, capture_point, check_capture
    from ..mitsuba.scene import reached_files

    check_capture(args.to, args.res, args.spp, args.method, args.seed)  # before loading the scene
    mio.check_output_path(args.output)
    mio.check_replaceable(args.output, args.force, reached_files(args.scene))
    start = time.perf_counter()
    with status(f"capturing {args.scene}"):
        where, scene = capture_point(args.scene, at=args.at, object_id=args.object)
        env = capture(scene, where, args.to, args.res, spp=args.spp, method=args.method, seed=args.seed)
        written = mio.write_map(args.output, args.to, env.texels)
    at = ", ".join(f"{float(c):.4g}" for c in where)
    print(f"{', '.join(str(w) for w in written)}: {args.to} N={args.res} ({env.texel_count:,} texels) "
          f"seen from ({at}), {args.spp} spp, {time.perf_counter() - start:.1f} s")
    return 0
