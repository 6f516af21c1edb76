#!/usr/bin/env python3
"""Write the assets of scenes/texturing.xml into scenes/texturing/ (run from the repo root):

  rounded_box.ply          the closed rounded box with its per-face atlas uv
  rounded_box_atlas.exr    the atlas (3 x 2 charts of 30², 1-texel gutters: 96 x 64)
  sphere_latlong.exr       the lat-long texture of the sphere's own uv (112 x 56)
  pattern_cube.exr         the cube map of the same content (6 x 32², horizontal cross)

All from mi_envmap.texturing.pattern, a smooth colour function of the direction from
the object's centre, area-filtered (4 x 4 samples per texel; the cube map refined with
more where the colour varies steeply, as every bake of a function is).

    .venv/bin/python scripts/make_texturing_scene.py [FOLDER]
"""

import sys
from pathlib import Path

import mi_envmap
from mi_envmap import texturing


def main() -> int:
    folder = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parent.parent / "scenes" / "texturing"
    mi_envmap.set_variant()
    for path in texturing.write_scene_assets(folder):
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
