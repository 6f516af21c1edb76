#!/usr/bin/env python3
"""Fold-over counts of the polycube map of five shapes at five cell sizes (run from the
repo root): the torus, the L bracket, the genus-2 shape, the sphere mesh and the rounded
box, at cells 0.1, 0.15, 0.2, 0.25 and 0.4 (world units; the shapes are about 2 units
across). Prints one row per shape: the triangles that still fold
(``mi_envmap.polycube.build(mesh, cell).report()["fold_overs"]``; "-" where no cell
is mostly inside the mesh), and the seconds taken.

Only ``build`` and its report are used, so that the same script measures an older
checkout's code: ``PYTHONPATH=/path/to/checkout .venv/bin/python scripts/polycube_folds.py``.

    .venv/bin/python scripts/polycube_folds.py [--cells 0.1 0.15 ...] [--shapes torus ...]
"""

import argparse
import sys
import time
from pathlib import Path

import mi_envmap

mi_envmap.set_variant()
from mi_envmap import InputError, polycube  # noqa: E402  (after the variant)

ROOT = Path(__file__).resolve().parent.parent
SHAPES = {"torus": "scenes/meshes/shape_torus.ply", "bracket": "scenes/meshes/shape_bracket.ply",
          "double_torus": "scenes/meshes/shape_double_torus.ply", "sphere": "scenes/meshes/sphere_64x128.ply",
          "box": "scenes/texturing/rounded_box.ply"}
CELLS = [0.1, 0.15, 0.2, 0.25, 0.4]


def fold_overs(mesh: Path, cell: float) -> str:
    """The fold-over count of the mesh's polycube map at ``cell``, or "-" where no
    polycube is made (no cell mostly inside the mesh)."""
    try:
        return str(polycube.build(mesh, cell).report()["fold_overs"])
    except InputError:
        return "-"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cells", type=float, nargs="+", default=CELLS)
    parser.add_argument("--shapes", nargs="+", choices=list(SHAPES), default=list(SHAPES))
    args = parser.parse_args()
    print(f"mi_envmap from {Path(mi_envmap.__file__).parent}")
    print(f"{'shape':<14}" + "".join(f"{c:>8g}" for c in args.cells) + "   seconds")
    for name in args.shapes:
        start = time.perf_counter()
        folds = [fold_overs(ROOT / SHAPES[name], cell) for cell in args.cells]
        print(f"{name:<14}" + "".join(f"{f:>8}" for f in folds) + f"   {time.perf_counter() - start:7.1f}",
              flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
