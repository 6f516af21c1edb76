"""Surface texturing measured: texture atlas (UV with seams) against cube map, and any
other way of putting one texture on a closed object (``mi-envmap compare-texturing``).

Two ways today, each a *method* of :data:`~.measure.METHODS`:

* **uv** (:mod:`.uv`): Mitsuba's ``bitmap`` texture read through the shape's own uv:
  the ``sphere`` shape's lat-long uv, or a mesh's per-face atlas
  (:func:`~.assets.rounded_box`);
* **cubemap** (:mod:`.cubemap`): ``cubemap_texture``, the object-space position relative
  to the object's centre looked up in a cube map (seamless over cube edges).

The package, by job:

* :mod:`.assets`: the scene's content (:func:`pattern`), the rounded box and the baked
  textures of ``scenes/texturing.xml``;
* :mod:`.surface`: a textured shape, the :class:`Method` interface and the surface
  queries every method shares;
* :mod:`.measure`: the registry of methods; texel density, seam jumps, used texels;
* :mod:`.report`: images, the terminal table and :func:`compare_texturing`, the run.
"""

from __future__ import annotations

from .assets import (SCENE_ASSETS, SCENE_SETTINGS, bake_atlas, bake_sphere_latlong, eval_directions,
                     pattern, rounded_box, write_scene_assets)
from .measure import (METHODS, SEAM_EPS, analyze_shape, eval_texture, seam_jumps, seam_samples,
                      set_pixel_angle, texel_density, textured_shapes, used_texels)
from .report import compare_texturing, print_texturing_table
from .surface import Method, TexturedShape, sample_surface, take

__all__ = ["pattern", "eval_directions", "rounded_box", "bake_atlas", "bake_sphere_latlong",
           "write_scene_assets", "SCENE_ASSETS", "SCENE_SETTINGS", "Method", "METHODS",
           "TexturedShape", "textured_shapes", "set_pixel_angle", "sample_surface", "take",
           "texel_density", "eval_texture", "seam_samples", "SEAM_EPS", "seam_jumps", "used_texels",
           "analyze_shape", "compare_texturing", "print_texturing_table"]
