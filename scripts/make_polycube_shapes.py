#!/usr/bin/env python3
"""Write the polycube test shapes into scenes/meshes/ (run from the repo root):

  shape_torus.ply, shape_torus_xatlas.ply                 genus 1
  shape_bracket.ply, shape_bracket_xatlas.ply             an L-shaped rounded bracket
  shape_double_torus.ply, shape_double_torus_xatlas.ply   genus 2

Each a closed 2-manifold with vertex normals (mi_envmap.polycube.shapes: level sets of
signed distance functions, meshed by manifold3d), and beside it the same surface with
an atlas made by xatlas (vertices split at chart borders, uv per vertex).

    .venv/bin/python scripts/make_polycube_shapes.py [FOLDER]
"""

import sys
from pathlib import Path

from mi_envmap.polycube import shapes


def main() -> int:
    folder = Path(sys.argv[1]) if len(sys.argv) > 1 else \
        Path(__file__).resolve().parent.parent / "scenes" / "meshes"
    for path in shapes.write_shapes(folder):
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
