"""``mi-envmap compare-texturing SCENE --out DIR``: texture atlas / UV against cube-map
texturing of a scene's shapes (:func:`mi_envmap.texturing.compare_texturing`)."""

from __future__ import annotations

from .common import add_defines, add_output_folder, positive_int


def add_parser(sub) -> None:
    p = sub.add_parser(
        "compare-texturing", help="texture atlas / UV against cube-map texturing of a scene's shapes",
        description="For every shape of SCENE textured by a 'bitmap' (through its uv) or a "
                    "'cubemap_texture': texel density over the surface (max/min, heatmap on the "
                    "surface), colour jumps across the seams against the neighbouring-texel "
                    "jump, and wasted texels. Writes EXR + PNG heatmaps, report.json/csv/html "
                    "and prints a table.")
    p.add_argument("scene", metavar="SCENE", help="Mitsuba scene file (XML), e.g. scenes/texturing.xml")
    add_output_folder(p, "output folder")
    p.add_argument("--spp", type=positive_int, default=None,
                   help="samples per pixel of the render (default: the scene's own)")
    p.add_argument("--samples", type=positive_int, default=1 << 16,
                   help="surface points for the texel density (default 65536)")
    add_defines(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from ..texturing import compare_texturing, print_texturing_table

    results = compare_texturing(args.scene, args.out, spp=args.spp, samples=args.samples,
                                force=args.force, scene_params=dict(args.defines))
    print_texturing_table(results)
    print(f"report, heatmaps and renders: {args.out}")
    return 0
