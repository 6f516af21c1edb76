"""``mi-envmap polycube MESH --out DIR``: the polycube of a closed mesh and the map of
the mesh onto it (:func:`mi_envmap.polycube.fold_free`: a map that folds is never
written)."""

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
                   help="cell size in mesh units; a cell whose map folds is refused (default: a tenth "
                        "of the bounding box's longest side, or the nearest cell to it whose map does "
                        "not fold)")
    p.add_argument("--samples", type=positive_int, default=3,
                   help="inside tests per cell axis for the occupancy (default 3)")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..io import OutputFolder
    from ..polycube import fold_free

    folder = OutputFolder(args.out, args.force, inputs=[args.mesh])  # checked and locked before any work
    try:
        result = fold_free(args.mesh, args.cell, search=args.cell is None, samples=args.samples)
        result.write(args.out, force=args.force)
    finally:
        folder.release()
    r = result.report()
    area, angle = r["area_distortion"], r["angle_distortion"]
    if r["cells_that_fold"]:
        print(f"cells whose map folds: {', '.join(f'{c:.4g}' for c in r['cells_that_fold'])}; took the next one")
    print(f"polycube of {args.mesh}: cell {r['cell_size']:g}, {r['cells']} cells, {r['squares']} squares, "
          f"Euler characteristic {r['euler_characteristic']} (genus {r['genus']}), "
          f"{'2-manifold' if r['manifold'] else 'NOT a 2-manifold'}")
    print(f"fold-overs: {r['fold_overs']} of {r['mesh']['triangles']} triangles; area distortion "
          f"p1 {area['p1']:.3g} median {area['median']:.3g} p99 {area['p99']:.3g}; angle "
          f"distortion median {angle['median']:.3g} p99 {angle['p99']:.3g}")
    print(f"written: {args.out}")
    return 0
