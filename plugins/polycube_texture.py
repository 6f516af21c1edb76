"""Polycube-map surface texture (:monosp:`polycube_texture`)
==========================================================

A texture on a mesh of any genus through its polycube map (Tarini et al.,
"PolyCube-Maps", SIGGRAPH 2004; ``mi_envmap.polycube``): the mesh carries a per-vertex
3-D polycube coordinate (the PLY vertex properties ``polycube_0 .. polycube_2`` that
``mi-envmap polycube`` writes, loaded by Mitsuba as the attribute ``vertex_polycube``);
at a hit it is interpolated over the triangle, projected onto the polycube surface
(``Surface.project``) and read from the packed texture: one T x T tile per surface
square. Lookups are ``nearest``, ``bilinear`` or ``mipmap``; bilinear filtering and
every mip level are seamless across the squares' edges (each tile padded with its
neighbours' texels), so the texture has no seam, on a torus as on a sphere.

.. list-table::
   :header-rows: 1

   * - Parameter
     - Type
     - Meaning
     - Default
   * - polycube
     - string
     - The polycube description (``polycube.json`` written by ``mi-envmap polycube``).
       Relative paths are resolved next to the scene file.
     - none
   * - filename
     - string
     - The packed texture (EXR, HDR, PNG, JPEG): the tiles of the squares, in the
       description's order, on the grid of ``mi_envmap.polycube.tiles.tile_grid``.
     - none
   * - attribute
     - string
     - The mesh attribute holding the polycube coordinate (grid units)
     - vertex_polycube
   * - scale_attribute
     - string
     - The face attribute holding polycube area per mesh area (``mipmap`` only)
     - face_polycube_scale
   * - filter
     - string
     - ``nearest``, ``bilinear`` or ``mipmap`` (trilinear over the tiles' mip chain at the
       camera's ray-cone footprint)
     - bilinear
   * - seamless
     - boolean
     - Filter across the squares' edges; false filters each tile alone, clamped to its
       own border (the seams show: the negative control)
     - true
   * - pixel_angle
     - float
     - Full angle (rad) of one camera pixel, for ``mipmap``; 0 reads level 0
     - 0

``traverse`` exposes exactly ``data`` (the tiles, (squares, T, T, 3)) and
``pixel_angle``.

Mip-map footprint (a ray cone, Akenine-Moller et al., Ray Tracing Gems 2019, as
``cubemap_texture``): the pixel's cone covers ``(pixel_angle si.t)^2 / |cos θ_v|`` of
surface; times the face attribute (polycube cell areas per unit of mesh area, as the
mesh is stored: a scaling ``to_world`` of the shape is not accounted for) and T², the
level-0 texels that one lookup stands for.

.. code-block:: xml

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

Register it with ``mi_envmap.register()``; the variant must be a JIT RGB one.
"""

from __future__ import annotations

import math

import drjit as dr
import mitsuba as mi
import numpy as np

from mi_envmap.errors import InputError, MiEnvmapError
from mi_envmap.plugins.cubemap_texture import CubeMapTextureImpl

PLUGIN = "polycube_texture"
#: Every parameter the plugin takes.
PARAMETERS = ("polycube", "filename", "attribute", "scale_attribute", "filter", "seamless",
              "pixel_angle")
#: Grazing views: the cosine below which the footprint stops growing.
MIN_COS_VIEW = 1e-3


def _fail(message: str) -> InputError:
    return InputError(f"{PLUGIN}: {message}")


def _path(props, key: str) -> str:
    if key not in props:
        raise _fail(f"parameter '{key}' is required")
    try:
        return str(mi.file_resolver().resolve(str(props[key])))
    except Exception:  # pragma: no cover - no file resolver
        return str(props[key])


def _check_pixel_angle(value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or not math.isfinite(value) or value < 0:
        raise _fail(f"parameter 'pixel_angle' must be a finite angle >= 0 (rad), got {value!r}")
    return float(value)


class PolycubeTextureImpl(CubeMapTextureImpl):
    """The implementation; its methods (with those it shares with ``cubemap_texture``:
    ``eval_3``, ``eval_1``, ``mean``, ``max``, ``is_spatially_varying``, ``traverse``)
    become those of a subclass of the active variant's ``mi.Texture`` (see
    :func:`texture_class`)."""

    #: Marks instances of this texture (see :func:`is_polycube_texture`); not a
    #: ``cubemap_texture`` although it shares its methods.
    MI_ENVMAP_POLYCUBE_TEXTURE = True
    MI_ENVMAP_TEXTURE = False

    def __init__(self, props):
        mi.Texture.__init__(self, props)
        from mi_envmap.polycube import files, tiles
        unknown = [k for k in props.keys() if k not in PARAMETERS]
        if unknown:
            raise _fail(f"unknown parameter(s) {', '.join(repr(k) for k in unknown)}; "
                        f"{PLUGIN} takes {', '.join(PARAMETERS)}")
        flt = str(props.get("filter", "bilinear"))
        if flt not in tiles.FILTERS:
            raise _fail(f"unknown filter {flt!r}; choose one of: {', '.join(tiles.FILTERS)}")
        seamless = props.get("seamless", True)
        if not isinstance(seamless, bool):
            raise _fail(f"parameter 'seamless' must be a boolean, got {seamless!r}")
        pixel_angle = _check_pixel_angle(props.get("pixel_angle", 0.0))
        try:
            surface = files.read_surface(_path(props, "polycube"))
            from mi_envmap import io
            image = io.read_image(_path(props, "filename"))
            texels = tiles.PackedTexture.tiles_from_image(image[..., :3], surface.count)
        except MiEnvmapError as e:
            raise _fail(str(e)) from None
        self._surface = surface
        self._filter = flt
        self._seamless = seamless
        self._attribute = str(props.get("attribute", "vertex_polycube"))
        self._scale_attribute = str(props.get("scale_attribute", "face_polycube_scale"))
        self._origin = (str(props["polycube"]), str(props["filename"]))
        self._pixel_angle = mi.Float(pixel_angle)
        dr.make_opaque(self._pixel_angle)
        self._data = mi.TensorXf(np.ascontiguousarray(texels, dtype=np.float32))
        self._rebuild(texels)

    def _rebuild(self, texels: np.ndarray):
        """The packed texture (padded tiles, mip chain) from tiles (n, T, T, 3); used by the
        constructor and by ``parameters_changed``."""
        from mi_envmap.polycube.tiles import PackedTexture
        texels = np.asarray(texels, dtype=np.float32)
        if not np.isfinite(texels).all() or (texels < 0).any():
            raise _fail("the texels must be finite and >= 0")
        self._texture = PackedTexture(self._surface, texels, self._seamless)
        self._mean = texels.reshape(-1, texels.shape[-1]).mean(axis=0)  # squares have equal areas
        self._max = float(texels.max()) if texels.size else 0.0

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
        has_view = dr.squared_norm(si.wi) > 0.0
        cos_v = dr.select(has_view, dr.maximum(dr.abs(si.wi.z), MIN_COS_VIEW), 1.0)
        t = dr.select(dr.isfinite(si.t), si.t, 0.0)
        area = dr.square(self._pixel_angle * t) / cos_v
        scale = si.shape.eval_attribute_1(self._scale_attribute, si)
        return area * scale * float(self._texture.tile_size ** 2)

    # ------------------------------------------------------- evaluation
    def eval(self, si, active=True):
        texels = self.footprint_texels(si) if self._filter == "mipmap" else None
        value, valid = self._texture.lookup_point(self.texcoord(si), self._filter, texels)
        return dr.select(active & valid, value, 0.0)

    # ------------------------------------------------------- parameters
    def parameters_changed(self, keys=None):
        keys = list(keys or [])
        if not keys or "data" in keys:
            data = self._data
            texels = np.array(data, dtype=np.float32).reshape(tuple(data.shape))
            if texels.ndim != 4 or texels.shape[0] != self._surface.count:
                raise _fail(f"data must have shape ({self._surface.count}, T, T, 3), got {texels.shape}")
            self._rebuild(texels)
        if not keys or "pixel_angle" in keys:
            _check_pixel_angle(float(dr.ravel(self._pixel_angle)[0]))
            dr.make_opaque(self._pixel_angle)

    def to_string(self):
        return (f"PolycubeTexture[polycube={self._origin[0]!r}, filename={self._origin[1]!r}, "
                f"squares={self._surface.count}, tile={self._texture.tile_size}, "
                f"filter={self._filter}, seamless={self._seamless}, attribute={self._attribute!r}, "
                f"pixel_angle={float(dr.ravel(self._pixel_angle)[0]):g}]")


_classes: dict[str, type] = {}


def texture_class() -> type:
    """The texture class for the active variant (made once per variant)."""
    from mi_envmap.plugins.envmap_emitter import check_variant
    variant = check_variant()
    if variant not in _classes:
        table = {k: v for cls in reversed(PolycubeTextureImpl.__mro__[:-1])
                 for k, v in vars(cls).items() if k not in ("__dict__", "__weakref__")}
        table["__module__"] = __name__
        _classes[variant] = type("PolycubeTexture", (mi.Texture,), table)
    return _classes[variant]


def is_polycube_texture(obj) -> bool:
    """Whether ``obj`` is a ``polycube_texture``."""
    return bool(getattr(type(obj), "MI_ENVMAP_POLYCUBE_TEXTURE", False))


def mitsuba_plugins() -> dict:
    """What ``mi_envmap.register()`` registers from this module."""
    return {PLUGIN: ("texture", texture_class())}
