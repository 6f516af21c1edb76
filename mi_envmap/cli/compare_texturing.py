"""``mi-envmap compare-texturing INPUT... --out DIR``: texture atlas, cube map and polycube
map measured on a scene's textured shapes, or on bare meshes textured every way at one
texel budget (:func:`mi_envmap.texturing.compare_texturing`)."""

from __future__ import annotations

from .common import add_defines, add_output_folder, positive_float, positive_int


def add_parser(sub) -> None:
    from ..texturing.bare import DEFAULT_TEXELS, MESH_METHODS
    from ..texturing.measure import MIP_LEVEL

    p = sub.add_parser(
        "compare-texturing",
        help="texture atlas, cube map and polycube map on a scene's shapes or on bare meshes",
        description="INPUT is one Mitsuba scene (XML), whose shapes textured by a 'bitmap' (through "
                    "their uv), a 'cubemap_texture' or a 'polycube_texture' are measured, or one or "
                    "more closed meshes (PLY, OBJ, ...), each textured by every method of --methods "
                    "at one texel budget, with a position pattern and a camera chosen for it. "
                    "Measures: texel density over the surface (max/min, p99/p1, least/uniform, "
                    "heatmap on the surface), colour jumps across the seams against the "
                    "neighbouring-texel jump, the same at a coarse mip level, wasted texels, and "
                    "the surface whose texels another part shares (where a method fails). Writes "
                    "EXR + PNG images, report.json/csv/html (and for meshes texturing_table.md "
                    "and each textured mesh's scene.xml) and prints a table.")
    p.add_argument("inputs", metavar="INPUT", nargs="+",
                   help="a scene file (e.g. scenes/texturing.xml), or closed mesh files")
    add_output_folder(p, "output folder")
    p.add_argument("--methods", nargs="+", choices=MESH_METHODS, default=None, metavar="METHOD",
                   help=f"meshes: methods to compare, of {', '.join(MESH_METHODS)} (default all; 'atlas' "
                        "is xatlas's atlas and, where the mesh has uv, its own)")
    p.add_argument("--texels", type=positive_int, default=None, metavar="T",
                   help=f"meshes: texel budget of every method (default {DEFAULT_TEXELS}; the polycube "
                        "takes the largest power-of-two tile within it, the others its texel count)")
    p.add_argument("--cell", type=positive_float, nargs="+", default=None, metavar="S",
                   help="meshes: polycube cell size, one for all meshes or one per mesh (default a "
                        "tenth of each mesh's bounding box's longest side)")
    p.add_argument("--mip-level", type=positive_int, default=MIP_LEVEL, metavar="L",
                   help=f"the coarse mip level of the MIP-mapping figures (default {MIP_LEVEL})")
    p.add_argument("--spp", type=positive_int, default=None,
                   help="samples per pixel of the renders (default: each scene's own)")
    p.add_argument("--samples", type=positive_int, default=1 << 16,
                   help="surface points for the texel density and the shared texels (default 65536)")
    add_defines(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from ..texturing import compare_texturing, print_texturing_table

    results = compare_texturing(args.inputs, args.out, methods=args.methods, texels=args.texels,
                                cells=args.cell, spp=args.spp, samples=args.samples, force=args.force,
                                scene_params=dict(args.defines), mip_level=args.mip_level)
    print_texturing_table(results)
    print(f"report, heatmaps and renders: {args.out}")
    return 0
