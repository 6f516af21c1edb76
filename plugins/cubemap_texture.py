"""Cube-map surface texture (:monosp:`cubemap_texture`)
=====================================================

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
as for every cube map of the package; see ``mi_envmap.param.cube``).

.. list-table::
   :header-rows: 1

   * - Parameter
     - Type
     - Meaning
     - Default
   * - filename
     - string
     - A map file (EXR, HDR, PNG, JPEG; any layout ``mi_envmap.io`` reads). It must be a
       cube map unless ``parameterization`` names another one. Relative paths are
       resolved next to the scene file.
     - none
   * - layout
     - string
     - Layout of a ``filename`` whose header does not record it (``cross-h``, ``strip``,
       ``faces``, ...)
     - from the file
   * - source, resolution, samples
     - string, integer, integer
     - Anything ``mi-envmap convert`` accepts (``builtin:test``, a map file in any
       parameterization), baked at load time into ``parameterization`` at face edge
       ``resolution`` with ``samples`` x ``samples`` area samples per texel. Give
       exactly one of ``filename`` and ``source``.
     - none, -, 4
   * - parameterization
     - string
     - cube, latlong, sphere, paraboloid, octahedral or equiarea: the map's
       parameterization (with ``filename``: what the file must hold; with ``source``:
       what it is baked into)
     - cube
   * - coordinate
     - string
     - ``position``: (s, t, r) = object-space position minus ``center``;
       ``normal``: (s, t, r) = object-space shading normal
     - position
   * - center
     - point
     - Centre of the projection, in object space (``position`` only)
     - (0, 0, 0)
   * - to_world
     - transform
     - Object frame to world frame (give the shape's own ``to_world`` so that the texture
       moves with the shape; normals go through its inverse transpose)
     - identity
   * - filter
     - string
     - ``nearest``, ``bilinear`` or ``mipmap`` (trilinear over a solid-angle-weighted mip
       chain, at the footprint of the camera's ray cone, see below)
     - bilinear
   * - seamless
     - boolean
     - Filter across the cube's edges (each face padded with its neighbours' texels, as
       ``GL_TEXTURE_CUBE_MAP_SEAMLESS``); false filters each face alone, clamped to its
       own edge, as cube maps were before seamless filtering (the seams show)
     - true
   * - pixel_angle
     - float
     - Full angle (rad) of one camera pixel, for ``mipmap``. ``mi_envmap.texturing.
       set_pixel_angle(scene)`` sets it from the scene's camera (2 tan(fov/2) / width).
       0 reads level 0 (bilinear).
     - 0
   * - data
     - tensor
     - The texels (faces, H, W, 3), linear RGB, in the map's parameterization. Writing
       it through ``mi.traverse`` rebuilds the storage (``parameters_changed``).
     - (from the map)

``traverse`` exposes exactly ``data`` and ``pixel_angle``.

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

.. code-block:: xml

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

Register it with ``mi_envmap.register()`` (it is found through :func:`mitsuba_plugins`)
or load scenes with ``mi_envmap.scene.load_file``; the variant must be a JIT RGB one.
"""

from __future__ import annotations

import math

import drjit as dr
import mitsuba as mi
import numpy as np

from mi_envmap import param as params
from mi_envmap.envmap import FILTERS, EnvMap
from mi_envmap.errors import InputError, MiEnvmapError

PLUGIN = "cubemap_texture"
#: The texture-coordinate modes, as ``coordinate`` takes them.
COORDINATES = ("position", "normal")
#: Every parameter the plugin takes.
PARAMETERS = ("filename", "layout", "source", "resolution", "samples", "parameterization",
              "coordinate", "center", "to_world", "filter", "seamless", "pixel_angle")
#: The parameterization a map must have unless ``parameterization`` says otherwise.
DEFAULT_PARAMETERIZATION = "cube"
#: Mitsuba's luminance weights of linear RGB (``mi.luminance``).
_LUMINANCE = np.array([0.212671, 0.715160, 0.072169])
#: Grazing views: the cosine below which the footprint stops growing.
MIN_COS_VIEW = 1e-3


def _fail(message: str) -> InputError:
    return InputError(f"{PLUGIN}: {message}")


def _resolve(path: str) -> str:
    try:
        return str(mi.file_resolver().resolve(path))
    except Exception:  # pragma: no cover - no file resolver
        return path


def _int(props, key: str, default):
    if key not in props:
        return default
    value = props[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or int(value) != value:
        raise _fail(f"parameter '{key}' must be an integer, got {value!r}")
    return int(value)


def _scalar_transform(t) -> "mi.ScalarTransform4f":
    m = np.array(t.matrix, dtype=np.float64)
    if not np.all(np.isfinite(m)) or abs(np.linalg.det(m[:3, :3])) < 1e-12:
        raise _fail(f"parameter 'to_world' must be an invertible transform, got {m.tolist()}")
    return mi.ScalarTransform4f(m.astype(np.float32))


def read_texture_map(filename: str, name: str | None, layout: str | None):
    """(parameterization name, texels) of a map file for the texture.

    Without ``name`` the file must hold a cube map; a file that holds another
    parameterization is an InputError that says which one it is.
    """
    from mi_envmap import io
    path = _resolve(filename)
    try:
        mf = io.read_map(path, param=name, layout=layout)
    except MiEnvmapError as first:
        if name is not None:
            raise _fail(f"parameter 'filename': {first}") from None
        try:  # a file that says nothing of itself, read as the default
            mf = io.read_map(path, param=DEFAULT_PARAMETERIZATION, layout=layout)
        except MiEnvmapError:
            raise _fail(f"parameter 'filename': {first}") from None
    if name is None and mf.param != DEFAULT_PARAMETERIZATION:
        raise _fail(f"parameter 'filename': {filename} holds a {mf.param} map (layout "
                    f"{mf.layout}), not a cube map; set parameterization = '{mf.param}' to "
                    "use it as it is, or give it as 'source' with 'resolution' to resample "
                    "it into a cube map")
    return mf.param, mf.texels


def _bake_source(spec: str, name: str, resolution: int, samples: int) -> np.ndarray:
    from mi_envmap.envmap import bake
    from mi_envmap.sources import is_builtin, load_source
    try:
        env = bake(load_source(spec if is_builtin(spec) else _resolve(spec)), name,
                   resolution, samples=samples)
    except MiEnvmapError as e:
        raise _fail(f"parameter 'source': {e}") from None
    return env.texels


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
class CubeMapTextureImpl:
    """The implementation; its methods become those of a subclass of the active
    variant's ``mi.Texture`` (see :func:`texture_class`)."""

    #: Marks instances of this texture (see :func:`is_cubemap_texture`).
    MI_ENVMAP_TEXTURE = True

    def __init__(self, props):
        mi.Texture.__init__(self, props)
        try:
            self._configure(props)
        except Exception:
            # a live plugin object may be traced into the next render: leave it harmless
            self._make_inert()
            raise

    # ------------------------------------------------------------ set-up
    def _configure(self, props):
        unknown = [k for k in props.keys() if k not in PARAMETERS]
        if unknown:
            raise _fail(f"unknown parameter(s) {', '.join(repr(k) for k in unknown)}; "
                        f"{PLUGIN} takes {', '.join(PARAMETERS)}")
        coordinate = str(props.get("coordinate", COORDINATES[0]))
        if coordinate not in COORDINATES:
            raise _fail(f"unknown coordinate {coordinate!r}; choose one of: "
                        f"{', '.join(COORDINATES)}")
        flt = str(props.get("filter", "bilinear"))
        if flt not in FILTERS:
            raise _fail(f"unknown filter {flt!r}; choose one of: {', '.join(FILTERS)}")
        name = str(props["parameterization"]) if "parameterization" in props else None
        if name is not None and name not in params.PARAMETERIZATIONS:
            raise _fail(f"unknown parameterization {name!r}; choose one of: "
                        f"{', '.join(params.PARAMETERIZATIONS)}")
        pixel_angle = props.get("pixel_angle", 0.0)
        if isinstance(pixel_angle, bool) or not isinstance(pixel_angle, (int, float)) \
                or not math.isfinite(pixel_angle) or pixel_angle < 0:
            raise _fail(f"parameter 'pixel_angle' must be a finite angle >= 0 (rad), "
                        f"got {pixel_angle!r}")
        center = props.get("center", None)
        center = (0.0, 0.0, 0.0) if center is None else tuple(float(c) for c in center)
        if coordinate == "normal" and "center" in props:
            raise _fail("parameter 'center' applies to coordinate = 'position' only")
        to_world = props.get("to_world", None)
        to_world = mi.ScalarTransform4f() if to_world is None else _scalar_transform(to_world)
        seamless = props.get("seamless", True)
        if not isinstance(seamless, bool):
            raise _fail(f"parameter 'seamless' must be a boolean, got {seamless!r}")

        has_file, has_source = "filename" in props, "source" in props
        if has_file and has_source:
            raise _fail("give either 'filename' or 'source', not both")
        if not has_file and not has_source:
            raise _fail("give 'filename' (a cube map file) or 'source' (with 'resolution'); "
                        "neither was given")
        resolution = _int(props, "resolution", None)
        samples = _int(props, "samples", None)
        layout = props.get("layout", None)
        if has_file:
            for key, value in (("resolution", resolution), ("samples", samples)):
                if value is not None:
                    raise _fail(f"parameter '{key}' applies to 'source' only; a 'filename' "
                                "keeps its own resolution (give the file as 'source' to "
                                "resample it)")
            name, texels = read_texture_map(str(props["filename"]), name,
                                            None if layout is None else str(layout))
            self._origin = ("filename", str(props["filename"]))
        else:
            if layout is not None:
                raise _fail("parameter 'layout' applies to 'filename' only")
            if resolution is None:
                raise _fail("parameter 'source' needs 'resolution' (the face edge of the "
                            "baked map, in texels)")
            name = name or DEFAULT_PARAMETERIZATION
            from mi_envmap.plugins.envmap_emitter import check_resolution
            check_resolution(PLUGIN, params.get(name), resolution)
            samples = 4 if samples is None else samples
            if not 1 <= samples <= 64:
                raise _fail(f"parameter 'samples' must lie in 1 .. 64, got {samples}")
            texels = _bake_source(str(props["source"]), name, resolution, samples)
            self._origin = ("source", str(props["source"]))
        self._finish(params.get(name), texels, coordinate, flt, center, to_world, pixel_angle,
                     seamless)

    def _finish(self, param, texels, coordinate, flt, center, to_world, pixel_angle,
                seamless=True):
        self._param = param
        self._seamless = seamless
        self._coordinate = coordinate
        self._filter = flt
        self._center_object = mi.ScalarPoint3f(*center)
        self._to_world_scalar = to_world
        self._to_object = mi.Transform4f(to_world.inverse())
        self._center = mi.Point3f(self._center_object)
        self._center_world = mi.Point3f(to_world @ self._center_object)
        self._pixel_angle = mi.Float(float(pixel_angle))
        dr.make_opaque(self._to_object, self._center, self._center_world, self._pixel_angle)
        self._data = mi.TensorXf(np.ascontiguousarray(texels, dtype=np.float32))
        self._rebuild(texels)

    def _make_inert(self):
        self._origin = ("source", "<failed to load>")
        cube = params.get(DEFAULT_PARAMETERIZATION)
        self._finish(cube, np.zeros((*cube.shape(2), 3), np.float32), COORDINATES[0],
                     "bilinear", (0.0, 0.0, 0.0), mi.ScalarTransform4f(), 0.0)

    def _rebuild(self, texels: np.ndarray):
        """The EnvMap (padded storage, mip chain for ``mipmap``) from texels (F, H, W, 3);
        used by the constructor and by ``parameters_changed``."""
        from mi_envmap.plugins.envmap_emitter import check_texels
        texels = check_texels(PLUGIN, self._param, texels, "the map's texels")
        env = EnvMap(self._param if self._seamless else face_clamped(self._param), texels)
        if self._filter == "mipmap":
            env.mip_chain()
        env._upload()  # now, not inside a traced call
        self._env = env
        self._mean = env.power() / (4.0 * np.pi)
        self._max = float(texels.max()) if texels.size else 0.0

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
        """The unit map-frame direction read at ``si``; +Y where (s, t, r) = 0."""
        q = self.texcoord(si)
        r2 = dr.squared_norm(q)
        return dr.select(r2 > 0.0, q * dr.rsqrt(dr.maximum(r2, 1e-30)), mi.Vector3f(0.0, 1.0, 0.0))

    def footprint(self, si: mi.SurfaceInteraction3f) -> mi.Float:
        """Solid angle (sr) of the camera pixel's footprint seen from the centre (ray cone;
        see the module docstring); 0 where si.t is 0 or infinite."""
        q = si.p - self._center_world
        r2 = dr.maximum(dr.squared_norm(q), 1e-20)
        cos_n = dr.abs(dr.dot(si.sh_frame.n, q)) * dr.rsqrt(r2)
        has_view = dr.squared_norm(si.wi) > 0.0
        cos_v = dr.select(has_view, dr.maximum(dr.abs(si.wi.z), MIN_COS_VIEW), 1.0)
        t = dr.select(dr.isfinite(si.t), si.t, 0.0)
        width = self._pixel_angle * t
        return dr.square(width) * cos_n / (cos_v * r2)

    # ------------------------------------------------------- evaluation
    def eval(self, si, active=True):
        d = self.direction(si)
        fp = self.footprint(si) if self._filter == "mipmap" else None
        value = self._env.lookup(d, self._filter, fp)
        return dr.select(active, value, 0.0)

    def eval_3(self, si, active=True):
        return self.eval(si, active)

    def eval_1(self, si, active=True):
        return mi.luminance(self.eval(si, active))

    def mean(self):
        return mi.Float(float(np.dot(_LUMINANCE, self._mean)))

    def max(self):
        return mi.Float(self._max)

    def is_spatially_varying(self):
        return True

    # ------------------------------------------------------- parameters
    def traverse(self, callback):
        callback.put("data", self._data, mi.ParamFlags.NonDifferentiable)
        callback.put("pixel_angle", self._pixel_angle, mi.ParamFlags.NonDifferentiable)

    def parameters_changed(self, keys=None):
        keys = list(keys or [])
        if not keys or "data" in keys:
            data = self._data
            texels = np.array(data, dtype=np.float32).reshape(tuple(data.shape))
            self._rebuild(texels)
        if not keys or "pixel_angle" in keys:
            value = float(dr.ravel(self._pixel_angle)[0])
            if not math.isfinite(value) or value < 0:
                raise _fail(f"parameter 'pixel_angle' must be a finite angle >= 0 (rad), got {value}")
            dr.make_opaque(self._pixel_angle)

    def to_string(self):
        c = self._center_object
        return (f"CubeMapTexture[{self._origin[0]}={self._origin[1]!r}, map={self._env!r}, "
                f"coordinate={self._coordinate}, center=[{c[0]:g}, {c[1]:g}, {c[2]:g}], "
                f"filter={self._filter}, seamless={self._seamless}, pixel_angle={float(dr.ravel(self._pixel_angle)[0]):g}, "
                f"to_world={np.array(self._to_world_scalar.matrix).round(6).tolist()}]")


_classes: dict[str, type] = {}


def texture_class() -> type:
    """The texture class for the active variant (made once per variant)."""
    from mi_envmap.plugins.envmap_emitter import check_variant
    variant = check_variant()
    if variant not in _classes:
        table = {k: v for k, v in vars(CubeMapTextureImpl).items()
                 if k not in ("__dict__", "__weakref__")}
        table["__module__"] = __name__
        _classes[variant] = type("CubeMapTexture", (mi.Texture,), table)
    return _classes[variant]


def is_cubemap_texture(obj) -> bool:
    """Whether ``obj`` is a ``cubemap_texture``."""
    return bool(getattr(type(obj), "MI_ENVMAP_TEXTURE", False))


def mitsuba_plugins() -> dict:
    """What ``mi_envmap.register()`` registers from this module."""
    return {PLUGIN: ("texture", texture_class())}
