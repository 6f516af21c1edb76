"""``mi-envmap render SCENE.xml``: render a Mitsuba scene that may use the package's plugins."""

from __future__ import annotations

from .common import add_defines, add_replace_file, positive_int, status


def add_parser(sub) -> None:
    p = sub.add_parser("render", help="render a Mitsuba scene that may use the package's plugins",
                       description="Load SCENE with the package's plugins (reflectmap hooks, "
                                   "emitter bounding spheres) and write the image.")
    p.add_argument("scene", metavar="SCENE.xml")
    p.add_argument("-o", "--output", metavar="OUT", help="image (.exr/.hdr linear, .png/.jpg "
                   "8-bit sRGB; default SCENE with .exr)")
    p.add_argument("--spp", type=positive_int, metavar="S", help="samples per pixel (default: the scene's)")
    p.add_argument("--seed", type=int, default=0, metavar="K")
    add_defines(p)
    add_replace_file(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from ..mitsuba.render import render_file

    with status(f"rendering {args.scene}"):
        result = render_file(args.scene, args.output, spp=args.spp, seed=args.seed, params=dict(args.defines),
                             force=args.force)
    print(f"{result.path} ({result.width} x {result.height}, {result.spp} spp, {result.seconds:.1f} s)")
    return 0
