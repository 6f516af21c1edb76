""".. _plugin-polycube_texture:

Polycube-map surface texture (:monosp:`polycube_texture`)
----------------------------------------------------------

.. pluginparameters::

 * - polycube
   - |string|
   - The polycube description (``polycube.json`` written by ``mi-envmap polycube``).
     Relative paths are resolved next to the scene file. (Required)

 * - filename
   - |string|
   - The packed texture (EXR, HDR, PNG, JPEG): the tiles of the squares, in the
     description's order, on the grid of ``mi_envmap.polycube.tiles.tile_grid``.
     (Required)

 * - attribute
   - |string|
   - The mesh attribute holding the polycube coordinate (grid units).
     (Default: vertex_polycube)

 * - scale_attribute
   - |string|
   - The face attribute holding polycube area per mesh area (``mipmap`` only).
     (Default: face_polycube_scale)

 * - filter
   - |string|
   - ``nearest``, ``bilinear`` or ``mipmap`` (trilinear over the tiles' mip chain at the
     camera's ray-cone footprint). (Default: bilinear)

 * - seamless
   - |bool|
   - Filter across the squares' edges; false filters each tile alone, clamped to its
     own border (the seams show: the negative control). (Default: true)

 * - pixel_angle
   - |float|
   - Full angle (rad) of one camera pixel, for ``mipmap``; 0 reads level 0.
     (Default: 0)
   - |exposed|

 * - data
   - |tensor|
   - The tiles, (squares, T, T, 3) (spectral variants: (squares, T, T, 4), their
     coefficients and scales as the emitters' ``data`` holds them there, as ``envmap``'s);
     gradients flow through the borders, corners and mip levels into them. (Default: from
     ``filename``)
   - |exposed|, |differentiable|, |discontinuous|

A texture on a mesh of any genus through its polycube map (Tarini et al.,
"PolyCube-Maps", SIGGRAPH 2004; ``mi_envmap.polycube``): the mesh carries a per-vertex
3-D polycube coordinate (the PLY vertex properties ``polycube_0 .. polycube_2`` that
``mi-envmap polycube`` writes, loaded by Mitsuba as the attribute ``vertex_polycube``);
at a hit it is interpolated over the triangle, projected onto the polycube surface
(``Surface.project``) and read from the packed texture: one T x T tile per surface
square. Lookups are ``nearest``, ``bilinear`` or ``mipmap``; bilinear filtering and
every mip level are seamless across the squares' edges (each tile padded with its
neighbours' texels), so the texture has no seam, on a torus as on a sphere. A
coordinate that projects onto no square (off the polycube's grid, or NaN) reads 0.

Mip-map footprint (a ray cone, Akenine-Moller et al., Ray Tracing Gems 2019, as
``cubemap_texture``): the pixel's cone covers ``(pixel_angle si.t)^2 / |cos θ_v|`` of
surface; times the face attribute (polycube cell areas per unit of mesh area, as the
mesh is stored: a scaling ``to_world`` of the shape is not accounted for) and T², the
level-0 texels that one lookup stands for.

Register it with ``mi_envmap.register()`` (variants: below). ``mi-envmap
polycube MESH --out DIR`` writes the mesh with its coordinates (``MESH_polycube.ply``)
and ``polycube.json``; ``mi-envmap compare-texturing MESH --out DIR`` also writes a
texture and a ``scene.xml`` that uses this plugin.

.. tabs::

    .. code-tab:: xml

        <shape type="ply">
            <string name="filename" value="torus_polycube.ply"/>
            <bsdf type="diffuse">
                <texture type="polycube_texture" name="reflectance">
                    <string name="polycube" value="polycube.json"/>
                    <string name="filename" value="torus_pattern.exr"/>
                    <string name="filter" value="bilinear"/>
                </texture>
            </bsdf>
        </shape>

    .. code-tab:: python

        import mi_envmap

        mi_envmap.set_variant("llvm_ad_rgb")
        shape = mi_envmap.load_dict({
            "type": "ply",
            "filename": "torus_polycube.ply",
            "bsdf": {"type": "diffuse",
                     "reflectance": {"type": "polycube_texture", "polycube": "polycube.json",
                                     "filename": "torus_pattern.exr", "filter": "bilinear"}},
        })

Register it with ``mi_envmap.register()``; any JIT variant, polarized or not (spectral: each
texel upsampled as Mitsuba's ``envmap`` upsamples it, at the ray's wavelengths, without its
D65; mono: the luminance). Scalar variants are refused (the lookup reads the shape's polycube
coordinate attribute, which their JIT twin does not get).
"""

from __future__ import annotations

import drjit as dr
import mitsuba as mi
import numpy as np

from mi_envmap.kernels import FILTERS
from mi_envmap.maps import spectra
from mi_envmap.mitsuba.twin import scalar_caller
from mi_envmap.mitsuba.toolkit import TextureImpl, check_parameters, check_texels, fail, get_bool, get_enum, get_string, is_plugin, plugin_class, resolve_path, within

PLUGIN = "polycube_texture"
#: Every parameter the plugin takes.
PARAMETERS = ("polycube", "filename", "attribute", "scale_attribute", "filter", "seamless",
              "pixel_angle")


def _path(props, key: str) -> str:
    if key not in props:
        raise fail(PLUGIN, f"parameter '{key}' is required")
    return resolve_path(get_string(PLUGIN, props, key, what="a file name"))


class PolycubeTextureImpl(TextureImpl):
    """The implementation (see :func:`texture_class`)."""

    PLUGIN = PLUGIN

    def configure(self, props):
        from mi_envmap import io
        from mi_envmap.polycube import files, tiles
        check_parameters(PLUGIN, props, PARAMETERS)
        if scalar_caller():
            raise fail(PLUGIN, f"{scalar_caller()} is not supported: the lookup reads the polycube "
                               "coordinate attribute of the shape the ray hit, which a scalar variant's call "
                               "does not carry over to the JIT twin the plugins run in; use a JIT variant")
        self._filter = get_enum(PLUGIN, props, "filter", FILTERS, default="bilinear")
        self._seamless = get_bool(PLUGIN, props, "seamless", True)
        self.set_pixel_angle(props.get("pixel_angle", 0.0))
        polycube, filename = _path(props, "polycube"), _path(props, "filename")
        with within(PLUGIN):
            surface = files.read_surface(polycube)
            image = io.read_image(filename)
            texels = tiles.PackedTexture.tiles_from_image(image[..., :3], surface.count)
        self._surface = surface
        self._attribute = get_string(PLUGIN, props, "attribute", "vertex_polycube", what="an attribute name")
        self._scale_attribute = get_string(PLUGIN, props, "scale_attribute", "face_polycube_scale",
                                           what="an attribute name")
        self._origin = (str(props["polycube"]), str(props["filename"]))
        stored = spectra.stored(check_texels(PLUGIN, texels, "the tiles"))  # upsampled if spectral: checked first
        self._data = mi.TensorXf(stored)
        self.rebuild(texels, stored)

    def rebuild(self, texels: np.ndarray, stored: np.ndarray):
        """The packed texture (padded tiles, mip chain) from tiles (n, T, T, 3) and the same
        tiles as ``data`` stores them (:func:`mi_envmap.maps.spectra.stored`); used by the
        constructor and by ``parameters_changed``."""
        from mi_envmap.polycube.tiles import PackedTexture
        texels = np.asarray(texels, dtype=np.float32)
        if texels.ndim != 4 or texels.shape[0] != self._surface.count:
            raise fail(PLUGIN, f"data must have shape ({self._surface.count}, T, T, 3), got {texels.shape}")
        texels = check_texels(PLUGIN, texels, "the tiles")
        self._texture = PackedTexture(self._surface, texels, self._seamless,
                                      coefficients=stored if mi.is_spectral else None)
        self._texture.attach(self._data)  # gradients of eval reach the exposed tiles
        # the squares have equal areas: the mean over the surface is the mean of the texels
        self.set_texel_summary(texels.reshape(-1, texels.shape[-1]).mean(axis=0),
                               texels.max() if texels.size else 0.0)

    # -------------------------------------------------------- properties
    @property
    def texture(self):
        """The :class:`mi_envmap.polycube.tiles.PackedTexture` the plugin reads."""
        return self._texture

    @property
    def filter(self) -> str:
        return self._filter

    def texcoord(self, si: mi.SurfaceInteraction3f) -> mi.Point3f:
        """The interpolated polycube coordinate (grid units) at ``si``."""
        return mi.Point3f(si.shape.eval_attribute_3(self._attribute, si))

    def footprint_texels(self, si: mi.SurfaceInteraction3f) -> mi.Float:
        """Level-0 texels covered by the camera pixel's ray cone at ``si`` (0 where si.t
        is 0 or infinite)."""
        scale = si.shape.eval_attribute_1(self._scale_attribute, si)
        return self.footprint_area(si) * scale * float(self._texture.tile_size ** 2)

    # ------------------------------------------------------- evaluation
    def eval_color(self, si, active, wavelengths):
        texels = self.footprint_texels(si) if self._filter == "mipmap" else None
        value, valid = self._texture.lookup_point(self.texcoord(si), self._filter, texels, wavelengths=wavelengths)
        return dr.select(active & valid, value, 0.0)

    def to_string(self):
        return (f"PolycubeTexture[polycube={self._origin[0]!r}, filename={self._origin[1]!r}, "
                f"squares={self._surface.count}, tile={self._texture.tile_size}, "
                f"filter={self._filter}, seamless={self._seamless}, attribute={self._attribute!r}, "
                f"pixel_angle={self.pixel_angle:g}]")


def texture_class() -> type:
    """The texture class for the active variant (made once per variant)."""
    return plugin_class(PolycubeTextureImpl, "texture", "PolycubeTexture")


def is_polycube_texture(obj) -> bool:
    """Whether ``obj`` is a ``polycube_texture``."""
    return is_plugin(obj, PolycubeTextureImpl)


def mitsuba_plugins() -> dict:
    """What ``mi_envmap.register()`` registers from this module."""
    return {PLUGIN: ("texture", texture_class())}
