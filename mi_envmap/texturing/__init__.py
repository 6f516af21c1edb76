"""Surface texturing measured: texture atlas (UV with seams), cube map and polycube map,
and any other way of putting one texture on a closed object (``mi-envmap
compare-texturing``).

Three ways today, each a *method* of :data:`~.measure.METHODS`:

* **uv** (:mod:`.uv`): Mitsuba's ``bitmap`` texture read through the shape's own uv:
  the ``sphere`` shape's lat-long uv, or a mesh's atlas (the per-face atlas of
  :func:`~.assets.rounded_box`, one by xatlas: :mod:`.atlas`);
* **cubemap** (:mod:`.cubemap`): ``cubemap_texture``, the object-space position relative
  to the object's centre looked up in a cube map (seamless over cube edges);
* **polycube** (:mod:`.polycube`): ``polycube_texture``, the mesh's polycube map
  (Tarini et al. 2004; :mod:`mi_envmap.polycube`), seamless over the squares' edges.

The package, by job:

* :mod:`.assets`: the content (:func:`pattern` of the direction, :func:`position_pattern`
  of the position), the rounded box and the baked textures of ``scenes/texturing.xml``;
* :mod:`.atlas`: xatlas's atlas of a mesh at a texel budget, baking into a mesh's uv;
* :mod:`.bare`: a bare mesh textured every way at one budget (its scenes and assets);
* :mod:`.surface`: a textured shape, the :class:`Method` interface and the surface
  queries every method shares;
* :mod:`.measure`: the registry of methods; texel density, seam jumps (also at a coarse
  mip level), used texels, shared texels;
* :mod:`.report`: images, the terminal and lecture tables and :func:`compare_texturing`,
  the run.
"""

from __future__ import annotations

from .assets import (SCENE_ASSETS, SCENE_SETTINGS, bake_atlas, bake_sphere_latlong, eval_directions,
                     pattern, position_pattern, rounded_box, write_scene_assets)
from .measure import (METHODS, MIP_LEVEL, SEAM_EPS, analyze_shape, eval_texture, seam_jumps, seam_samples,
                      set_pixel_angle, shared_area, texel_density, textured_shapes, used_texels)
from .pages import compare_texturing, lecture_table, print_texturing_table
from .shapes import Method, TexturedShape, sample_surface, take

__all__ = ["pattern", "position_pattern", "eval_directions", "rounded_box", "bake_atlas",
           "bake_sphere_latlong", "write_scene_assets", "SCENE_ASSETS", "SCENE_SETTINGS", "Method",
           "METHODS", "TexturedShape", "textured_shapes", "set_pixel_angle", "sample_surface", "take",
           "texel_density", "eval_texture", "seam_samples", "SEAM_EPS", "MIP_LEVEL", "seam_jumps",
           "used_texels", "shared_area", "analyze_shape", "compare_texturing", "print_texturing_table",
           "lecture_table"]
