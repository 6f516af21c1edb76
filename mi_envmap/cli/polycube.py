"""``mi-envmap polycube MESH --out DIR``: the polycube of a closed mesh and the map of
the mesh onto it (:func:`mi_envmap.polycube.build`)."""

from __future__ import annotations

from .common import add_output_folder, positive_float, positive_int


def add_parser(sub) -> None:
    p = sub.add_parser(
        "polycube", help="polycube of a closed mesh and the map of the mesh onto it",
        description="Voxelize the solid of a closed triangle mesh (PLY, OBJ, ...) at cell size S, "
                    "repair the cells into a 2-manifold polycube and map every mesh vertex onto "
                    "its surface. Writes MESH_polycube.ply (vertex attribute polycube_0..2 and "
                    "face attribute polycube_scale_0), MESH_surface.ply, polycube.json and "
                    "report.json (cells, squares, genus, fold-overs, distortion).")
    p.add_argument("mesh", metavar="MESH", help="closed triangle mesh file")
    add_output_folder(p, "output folder")
    p.add_argument("--cell", type=positive_float, default=None, metavar="S",
                   help="cell size in mesh units (default: a tenth of the bounding box's longest side)")
    p.add_argument("--samples", type=positive_int, default=3,
                   help="inside tests per cell axis for the occupancy (default 3)")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..io import OutputFolder
    from ..polycube import build, default_cell, read_mesh

    folder = OutputFolder(args.out, args.force, inputs=[args.mesh])  # checked and locked before any work
    try:
        cell = default_cell(read_mesh(args.mesh)) if args.cell is None else args.cell
        result = build(args.mesh, cell, samples=args.samples)
        result.write(args.out, force=args.force)
    finally:
        folder.release()
    r = result.report()
    area, angle = r["area_distortion"], r["angle_distortion"]
    print(f"polycube of {args.mesh}: cell {cell:g}, {r['cells']} cells, {r['squares']} squares, "
          f"Euler characteristic {r['euler_characteristic']} (genus {r['genus']}), "
          f"{'2-manifold' if r['manifold'] else 'NOT a 2-manifold'}")
    print(f"fold-overs: {r['fold_overs']} of {r['mesh']['triangles']} triangles; area distortion "
          f"p1 {area['p1']:.3g} median {area['median']:.3g} p99 {area['p99']:.3g}; angle "
          f"distortion median {angle['median']:.3g} p99 {angle['p99']:.3g}")
    print(f"written: {args.out}")
    return 0
