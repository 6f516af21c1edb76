#!/usr/bin/env python3
"""Fold-overs and texel density of the polycube map of closed meshes at their default
cell (a tenth of the bounding box's longest side; run from the repo root).

The meshes: the committed ones (``scenes/meshes/*.ply`` but the xatlas copies, which
are the same surfaces, and ``scenes/texturing/rounded_box.ply``) and those made outside
the project's shapes (``mi_envmap.polycube.shapes.user_meshes``: tori of several radii
and tessellations, trimesh's primitives, noisy spheres), written as PLY files into
``--mesh-dir`` when they are not there yet. One row per mesh:

* ``folded``: triangles that fold (``PolycubeResult.folded``) and their share of the
  mesh's area;
* ``zero``: share of ``--samples`` points uniform over the area
  (``PolycubeResult.surface_samples``, seed 0) where the texel density is 0;
* ``max/min``, ``p99/p1``: of the texel density at those points (``texel_density``);
* ``cell``: the cell the map uses (``polycube.fold_free``: the default, or the first
  cell near it whose map does not fold, the cells that fold listed after the row;
  "refused" where every one folds); ``seconds``: the whole search's.

On an older checkout without ``fold_free``, ``build`` at the default cell; only
``build``, ``default_cell``, ``read_mesh`` and the result's ``folded``,
``surface_samples`` and ``texel_density`` are used, so that the same script measures an
older checkout's code on the same files:
``PYTHONPATH=/path/to/checkout .venv/bin/python scripts/polycube_folds.py --mesh-dir DIR``
(DIR written by a run of this checkout).

    .venv/bin/python scripts/polycube_folds.py [--mesh-dir DIR] [--fine] [--only NAME ...]
"""

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import mi_envmap

mi_envmap.set_variant()
from mi_envmap import InputError, polycube  # noqa: E402  (after the variant)

ROOT = Path(__file__).resolve().parent.parent


def mesh_files(mesh_dir: Path, fine: bool) -> dict:
    """Name -> path of every mesh of the set (module docstring)."""
    found = {p.stem: p for p in sorted((ROOT / "scenes" / "meshes").glob("*.ply")) if "xatlas" not in p.stem}
    found["texturing_rounded_box"] = ROOT / "scenes" / "texturing" / "rounded_box.ply"
    try:
        from mi_envmap.polycube.shapes import user_meshes
    except ImportError:                                   # an older checkout: the files must be there
        made = {p.stem: p for p in sorted(mesh_dir.glob("*.ply"))}
    else:
        made = {}
        for name, mesh in user_meshes(fine).items():
            path = made[name] = mesh_dir / f"{name}.ply"
            if not path.exists():
                mesh.export(str(path), encoding="binary", include_attributes=True)
    return {**found, **made}


def measure(path: Path, samples: int) -> str:
    """The row of one mesh (module docstring)."""
    start = time.perf_counter()
    mesh = polycube.read_mesh(path)
    fold_free = getattr(polycube, "fold_free", None)       # an older checkout: build only
    try:
        r = fold_free(path) if fold_free else polycube.build(path, polycube.default_cell(mesh))
    except InputError as e:
        return f"refused: {e}"
    seconds = time.perf_counter() - start
    area = r.distortion["mesh_area"]
    tri, bary = r.surface_samples(samples, seed=0)
    rho = r.texel_density(1, tri, bary)
    with np.errstate(divide="ignore"):
        ratio = rho.max() / rho.min()
    return (f"{len(mesh.faces):>7} {r.voxels.cell_size:>7.3g} {int(r.folded.sum()):>7} "
            f"{100 * area[r.folded].sum() / area.sum():>8.3f} {100 * np.mean(rho <= 0):>8.3f} "
            f"{ratio:>10.4g} {np.percentile(rho, 99) / np.percentile(rho, 1):>8.3g} {seconds:>8.1f}"
            + "".join(f"  (folds at {c:.4g})" for c in getattr(r, "cells_that_fold", [])))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mesh-dir", type=Path, help="folder of the made meshes (default: a temporary one)")
    parser.add_argument("--fine", action="store_true", help="add the 192 x 96 torus (slow)")
    parser.add_argument("--only", nargs="+", help="measure these meshes only (names as printed)")
    parser.add_argument("--samples", type=int, default=65536, help="density points per mesh")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        mesh_dir = args.mesh_dir or Path(tmp)
        mesh_dir.mkdir(parents=True, exist_ok=True)
        files = mesh_files(mesh_dir, args.fine)
        print(f"mi_envmap from {Path(mi_envmap.__file__).parent}; meshes in {mesh_dir}")
        print(f"{'mesh':<26} {'tris':>7} {'cell':>7} {'folded':>7} {'area %':>8} {'zero %':>8} "
              f"{'max/min':>10} {'p99/p1':>8} {'seconds':>8}")
        for name, path in files.items():
            if args.only and name not in args.only:
                continue
            print(f"{name:<26} {measure(path, args.samples)}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
