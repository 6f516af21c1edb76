""".. _plugin-cubemap_texture:

Cube-map surface texture (:monosp:`cubemap_texture`)
-----------------------------------------------------

.. pluginparameters::

 * - filename
   - |string|
   - A map file (EXR, HDR, PNG, JPEG; any layout ``mi_envmap.io`` reads). It must be a
     cube map unless ``parameterization`` names another one. Relative paths are
     resolved next to the scene file. Give exactly one of ``filename``, ``bitmap`` and
     ``source``.

 * - bitmap
   - |bitmap|
   - From Python, instead of ``filename``: one image of the map, converted as
     Mitsuba's ``envmap`` converts its ``bitmap`` and read as a file of it
     (``mi_envmap.mitsuba.toolkit.map_from_properties``).

 * - layout
   - |string|
   - Layout of a ``filename`` or ``bitmap`` whose header does not record it
     (``cross-h``, ``strip``, ``faces``, ...). (Default: from the file)

 * - source
   - |string|
   - Anything ``mi-envmap convert`` accepts (``builtin:test``, a map file in any
     parameterization), baked at load time into ``parameterization`` at face edge
     ``resolution``.

 * - resolution
   - |int|
   - Face edge N of the baked ``source``. (Required with ``source``)

 * - samples
   - |int|
   - Area samples per texel along each axis for that bake. (Default: 4)

 * - parameterization
   - |string|
   - Any of the package's parameterizations (``mi_envmap.param.PARAMETERIZATIONS``):
     the map's parameterization (with ``filename``: what the file must hold; with
     ``source``: what it is baked into). (Default: cube)

 * - coordinate
   - |string|
   - ``position``: (s, t, r) = object-space position minus ``center``; ``normal``:
     (s, t, r) = object-space shading normal. (Default: position)

 * - center
   - |point|
   - Centre of the projection, in object space (``position`` only).
     (Default: (0, 0, 0))

 * - to_world
   - |transform|
   - Object frame to world frame (give the shape's own ``to_world`` so that the texture
     moves with the shape; normals go through its inverse transpose).
     (Default: identity)

 * - filter
   - |string|
   - ``nearest``, ``bilinear`` or ``mipmap`` (trilinear over a solid-angle-weighted mip
     chain, at the footprint of the camera's ray cone, see below). (Default: bilinear)

 * - seamless
   - |bool|
   - Filter across the cube's edges (each face padded with its neighbours' texels, as
     ``GL_TEXTURE_CUBE_MAP_SEAMLESS``); false filters each face alone, clamped to its
     own edge, as cube maps were before seamless filtering (the seams show).
     (Default: true)

 * - pixel_angle
   - |float|
   - Full angle (rad) of one camera pixel, for ``mipmap``.
     ``mi_envmap.texturing.set_pixel_angle(scene)`` sets it from the scene's camera
     (2 tan(fov/2) / width). 0 reads level 0 (bilinear). (Default: 0)
   - |exposed|

 * - data
   - |tensor|
   - The texels (faces, H, W, 3), linear RGB, in the map's parameterization (spectral
     variants: (faces, H, W, 4), their coefficients and scales as the emitters' ``data``
     holds them there, as ``envmap``'s). Writing it through ``mi.traverse`` rebuilds the
     storage (``parameters_changed``); gradients flow through every filter, seam, pad
     texel and mip level into it.
     (Default: from the map)
   - |exposed|, |differentiable|, |discontinuous|

A texture looked up, like ``glTexCoord3f``, with a 3-D texture coordinate
(s, t, r): by default the object-space position of the shading point relative to a
``center``, or the shading normal. The coordinate is normalised to a direction and
read from a cube map (or a map in any of the package's parameterizations) with
nearest, bilinear or mip-mapped filtering. Across the cube's edges the lookup is
seamless (each face is padded with its neighbours' texels), so a closed object
around ``center`` is textured without a seam and with no texel left unused.

The coordinate is a vector of the object frame, which is Mitsuba's frame (+Y up):
a direction d reads the texel that an environment map of the package shows in
direction d (the OpenGL (s, t, r) of the cube-map specification is (-x, y, z) of it,
as for every cube map of the package; see ``mi_envmap.param.cube``). A coordinate that
is no direction, (s, t, r) = 0 or NaN (the centre itself, a degenerate normal), reads
the texel of +Y.

Mip-map footprint (a ray cone, Akenine-Moller et al., "Texture Level of Detail
Strategies for Real-Time Ray Tracing", Ray Tracing Gems 2019): the pixel's cone is
``pixel_angle * si.t`` wide at the hit, it covers ``(pixel_angle si.t)^2 / |cos θ_v|``
of surface (θ_v between the view direction and the normal), and that patch subtends
``area |n · q̂| / |q|^2`` steradians seen from the centre (q = hit - centre): the solid
angle handed to the mip-mapped lookup. It is exact for ``position``; for ``normal``
the same formula assumes the surface bends like a sphere about ``center``. A texture
evaluated with no hit distance (si.t = 0) reads level 0.

``eval_1`` returns the luminance, ``mean`` the luminance of the map's mean over
directions (the mean over a sphere about the centre), ``max`` the largest channel
of any texel.

Register it with ``mi_envmap.register()`` (it is found through the module's
``mitsuba_plugins``) or load scenes with ``mi_envmap.load_file``; any JIT variant
(spectral: the texels upsampled as ``envmap`` does, without its D65; mono: the
luminance; ``eval_3`` stays RGB), or a scalar one (through its JIT twin, one call at a time).

.. tabs::

    .. code-tab:: xml

        <shape type="ply">
            <string name="filename" value="texturing/rounded_box.ply"/>
            <bsdf type="diffuse">
                <texture type="cubemap_texture" name="reflectance">
                    <string name="filename" value="texturing/pattern_cube.exr"/>
                    <point name="center" x="0" y="0" z="0"/>
                    <string name="filter" value="bilinear"/>
                </texture>
            </bsdf>
        </shape>

    .. code-tab:: python

        import mi_envmap

        mi_envmap.set_variant("llvm_ad_rgb")
        shape = mi_envmap.load_dict({
            "type": "sphere",
            "bsdf": {"type": "diffuse",
                     "reflectance": {"type": "cubemap_texture", "source": "builtin:test",
                                     "resolution": 32, "filter": "bilinear"}},
        })
"""

from __future__ import annotations

import drjit as dr
import mitsuba as mi
import numpy as np

from mi_envmap import param as params
from mi_envmap.maps import spectra
from mi_envmap.maps.envmap import EnvMap
from mi_envmap.kernels import FILTERS
from mi_envmap.mitsuba.toolkit import MAP_PARAMETERS, TextureImpl, check_parameters, check_texels, fail, get_bool, get_enum, get_point, get_transform, is_plugin, map_from_properties, plugin_class

PLUGIN = "cubemap_texture"
#: The texture-coordinate modes, as ``coordinate`` takes them.
COORDINATES = ("position", "normal")
#: Every parameter the plugin takes.
PARAMETERS = (*MAP_PARAMETERS, "parameterization", "coordinate", "center", "to_world", "filter",
              "seamless", "pixel_angle")

_clamped: dict[type, type] = {}


def _pad_own_edges(self, texels: np.ndarray) -> np.ndarray:
    top, bottom, left, right = self.padding
    return np.pad(texels, ((0, 0), (top, bottom), (left, right), (0, 0)), mode="edge")


def face_clamped(param):
    """``param`` with every face padded by copies of its own edge texels instead of its
    neighbours': bilinear lookups then clamp at each face's edge (``seamless`` = false)."""
    cls = type(param)
    if cls not in _clamped:
        _clamped[cls] = type(f"{cls.__name__}FaceClamped", (cls,), {
            "pad": _pad_own_edges, "__doc__": f"{cls.__name__}, each face filtered alone"})
    return _clamped[cls]()


# -------------------------------------------------------------------- texture
class CubeMapTextureImpl(TextureImpl):
    """The implementation (see :func:`texture_class`)."""

    PLUGIN = PLUGIN

    # ------------------------------------------------------------ set-up
    def configure(self, props):
        check_parameters(PLUGIN, props, PARAMETERS)
        coordinate = get_enum(PLUGIN, props, "coordinate", COORDINATES)
        flt = get_enum(PLUGIN, props, "filter", FILTERS, default="bilinear")
        name = get_enum(PLUGIN, props, "parameterization", tuple(params.PARAMETERIZATIONS), default=params.DEFAULT)
        self.set_pixel_angle(props.get("pixel_angle", 0.0))
        if coordinate == "normal" and "center" in props:
            raise fail(PLUGIN, "parameter 'center' applies to coordinate = 'position' only")
        center = get_point(PLUGIN, props, "center")
        to_world = get_transform(PLUGIN, props, "to_world", rotation=False)
        seamless = get_bool(PLUGIN, props, "seamless", True)
        found = map_from_properties(PLUGIN, props, params.get(name))
        self._origin = found.origin
        self._finish(found.param, found.texels, coordinate, flt, center, to_world, seamless)

    def _finish(self, param, texels, coordinate, flt, center, to_world, seamless=True):
        self._param = param
        self._seamless = seamless
        self._coordinate = coordinate
        self._filter = flt
        self._center_object = mi.ScalarPoint3f(*center)
        self._to_world_scalar = to_world
        self._to_object = mi.Transform4f(to_world.inverse())
        self._center = mi.Point3f(self._center_object)
        self._center_world = mi.Point3f(to_world @ self._center_object)
        dr.make_opaque(self._to_object, self._center, self._center_world)
        stored = spectra.stored(texels)
        self._data = mi.TensorXf(stored)
        self.rebuild(texels, stored)

    def make_inert(self):
        self._origin = ("source", "<failed to load>")
        p = params.get(params.DEFAULT)
        self.set_pixel_angle(0.0)
        self._finish(p, np.zeros((*p.shape(p.smallest_resolution()), 3), np.float32), COORDINATES[0],
                     "bilinear", (0.0, 0.0, 0.0), mi.ScalarTransform4f())

    def rebuild(self, texels: np.ndarray, stored: np.ndarray):
        """The EnvMap (padded storage, mip chain for ``mipmap``) from texels (F, H, W, 3)
        and the same texels as ``data`` stores them (:func:`mi_envmap.maps.spectra.stored`);
        used by the constructor and by ``parameters_changed``."""
        texels = check_texels(PLUGIN, texels, "the map's texels", self._param)
        env = EnvMap(self._param if self._seamless else face_clamped(self._param), texels,
                     coefficients=stored if mi.is_spectral else None)
        env.attach(self._data)  # gradients of eval reach the exposed texels
        if self._filter == "mipmap":
            env.mip_chain()
        env.upload()  # now, not inside a traced call
        self._env = env
        self.set_texel_summary(env.power() / (4.0 * np.pi), texels.max() if texels.size else 0.0)

    # -------------------------------------------------------- properties
    @property
    def env(self) -> EnvMap:
        """The map (texels and parameterization) the texture reads."""
        return self._env

    @property
    def coordinate(self) -> str:
        return self._coordinate

    @property
    def filter(self) -> str:
        return self._filter

    @property
    def center(self) -> "mi.ScalarPoint3f":
        """The projection centre, object space."""
        return self._center_object

    @property
    def to_world(self) -> "mi.ScalarTransform4f":
        return self._to_world_scalar

    @property
    def center_world(self) -> "mi.ScalarPoint3f":
        return self._to_world_scalar @ self._center_object

    # ------------------------------------------------------ coordinates
    def texcoord(self, si: mi.SurfaceInteraction3f) -> mi.Vector3f:
        """The 3-D texture coordinate (s, t, r) at ``si``, object frame (not normalised
        for ``position``; unit length for ``normal``)."""
        if self._coordinate == "position":
            return mi.Vector3f(self._to_object @ si.p - self._center)
        n = self._to_object @ mi.Normal3f(si.sh_frame.n)
        return mi.Vector3f(dr.normalize(n))

    def direction(self, si: mi.SurfaceInteraction3f) -> mi.Vector3f:
        """The unit map-frame direction read at ``si``; +Y where (s, t, r) is 0 or NaN."""
        q = self.texcoord(si)
        r2 = dr.squared_norm(q)
        return dr.select(r2 > 0.0, q * dr.rsqrt(dr.maximum(r2, 1e-30)), mi.Vector3f(0.0, 1.0, 0.0))

    def footprint(self, si: mi.SurfaceInteraction3f) -> mi.Float:
        """Solid angle (sr) of the camera pixel's footprint seen from the centre (ray cone;
        see the module docstring); 0 where si.t is 0 or infinite."""
        q = si.p - self._center_world
        r2 = dr.maximum(dr.squared_norm(q), 1e-20)
        cos_n = dr.abs(dr.dot(si.sh_frame.n, q)) * dr.rsqrt(r2)
        return self.footprint_area(si) * cos_n / r2

    # ------------------------------------------------------- evaluation
    def eval_color(self, si, active, wavelengths):
        d = self.direction(si)
        fp = self.footprint(si) if self._filter == "mipmap" else None
        value = self._env.lookup(d, self._filter, fp, wavelengths)
        return dr.select(active, value, 0.0)

    def to_string(self):
        c = self._center_object
        return (f"CubeMapTexture[{self._origin[0]}={self._origin[1]!r}, map={self._env!r}, "
                f"coordinate={self._coordinate}, center=[{c[0]:g}, {c[1]:g}, {c[2]:g}], "
                f"filter={self._filter}, seamless={self._seamless}, pixel_angle={self.pixel_angle:g}, "
                f"to_world={np.array(self._to_world_scalar.matrix).round(6).tolist()}]")


def texture_class() -> type:
    """The texture class for the active variant (made once per variant)."""
    return plugin_class(CubeMapTextureImpl, "texture", "CubeMapTexture")


def is_cubemap_texture(obj) -> bool:
    """Whether ``obj`` is a ``cubemap_texture``."""
    return is_plugin(obj, CubeMapTextureImpl)


def mitsuba_plugins() -> dict:
    """What ``mi_envmap.register()`` registers from this module."""
    return {PLUGIN: ("texture", texture_class())}
