"""Environment emitters in six parameterizations, importance sampled (one implementation).

.. _emitter-mi-envmap:

Environment emitters (:monosp:`latlong_envmap`, :monosp:`sphere_envmap`,
:monosp:`paraboloid_envmap`, :monosp:`cube_envmap`, :monosp:`octahedral_envmap`,
:monosp:`equiarea_envmap`)
----------------------------------------------------------------------------------

.. pluginparameters::

 * - filename
   - |string|
   - A map file in the plugin's parameterization: EXR, HDR, PNG or JPEG, in any layout
     that ``mi_envmap.io`` reads (a cube cross or strip, six face files, a mirror ball,
     a side-by-side dual paraboloid, ...). Relative paths are resolved like Mitsuba's
     own (next to the scene file). Give exactly one of ``filename`` and ``source``.

 * - layout
   - |string|
   - Layout of a ``filename`` whose header does not record it, e.g. ``cross-h``,
     ``strip``, ``faces``, ``disc``, ``side-by-side``. (Default: from the file header or
     the image size)

 * - source
   - |string|
   - Anything ``mi-envmap convert`` accepts: a map file in *any* parameterization,
     ``builtin:test`` or ``builtin:sunsky[?elevation=..&azimuth=..&turbidity=..]``.
     It is baked at load time into this plugin's parameterization with the area
     filter of ``mi_envmap.bake``. Needs ``resolution``.

 * - resolution
   - |int|
   - Face edge N of the baked map, 1 .. 16384 as far as the parameterization allows
     (lat-long: N rows and 2N columns, N >= 3; octahedral and equal-area: N even;
     others N >= 2). Only with ``source``; a file keeps its own resolution.

 * - samples
   - |int|
   - Samples per texel along each axis when baking a ``source``. (Default: 4)

 * - filter
   - |string|
   - Reconstruction of the radiance between texel centres: ``bilinear`` (seamless
     across faces, folds and the lat-long seam) or ``nearest``. (Default: bilinear)

 * - scale
   - |float|
   - Factor applied to the radiance of the map, finite and >= 0. (Default: 1.0)
   - |exposed|, |differentiable|

 * - to_world
   - |transform|
   - Map frame to world frame, a rotation (a mirror is allowed; translation is
     ignored). (Default: none, i.e. map frame = world frame, +Y up)

 * - data
   - |tensor|
   - The texels, a tensor of shape (faces, H, W, 3): linear RGB in the plugin's
     parameterization (lat-long (1, N, 2N, 3), sphere (1, N, N, 3), dual paraboloid
     (2, N, N, 3), cube (6, N, N, 3), octahedral and equal-area (1, N, N, 3)). Writing it
     through ``mi.traverse`` rebuilds the padded storage and the sampling
     distribution (``parameters_changed``); N may change, the face count may not.
     Bad data (another shape, NaN or infinite texels) raises an InputError and the
     emitter keeps rendering its previous map. Not differentiable: the padded
     storage and the distribution are rebuilt on the host.
   - |exposed|

``traverse`` exposes exactly ``data`` and ``scale``.

The emitter is an infinitely distant environment (flags ``Infinite |
SpatiallyVarying``): it becomes the scene's ``environment()`` and works with the
stock ``path``, ``direct``, ``volpath`` and ``ptracer`` integrators, with multiple
importance sampling. Directions are sampled in proportion to the bilinear
reconstruction of texel luminance times the solid-angle density, so that the pdf
follows the looked-up radiance (it is > 0 wherever that radiance is), converted to
solid angle with the parameterization's Jacobian. Lat-long uses Mitsuba's own warp
(``Hierarchical2D0`` on luminance times sin(theta), exactly as ``envmap``); the
others sample the cells between texel centres of all faces with the bilinear
luminance times the bilinear interpolant of the Jacobian, so that sample weights
stay flat (see ``mi_envmap.sampling``). On the disc layouts (sphere, paraboloid)
the rim cells are sampled on their part inside the disc only: no sample is lost.
An all-black map renders black (it is sampled by solid angle).

Mitsuba does not call ``set_scene`` on emitters written in Python, so the scene's
bounding sphere (which sizes shadow rays and light-tracing rays) is set by the
package's loaders, ``mi_envmap.load_file`` and ``mi_envmap.load_dict``. Before that
the emitter assumes a bounding sphere of radius 1e6 around the origin (shadow rays
long enough for any common scene; light tracing inefficient but unbiased).

Register the plugins with ``mi_envmap.register()`` after choosing a JIT RGB variant
(``llvm_ad_rgb``, ``cuda_ad_rgb``, ...).

.. tabs::
    .. code-tab:: xml
        :name: cube-envmap-light

        <emitter type="cube_envmap">
            <string name="source" value="builtin:sunsky"/>
            <integer name="resolution" value="256"/>
        </emitter>

        <emitter type="latlong_envmap">
            <string name="filename" value="textures/museum.exr"/>
            <float name="scale" value="2"/>
            <transform name="to_world">
                <rotate y="1" angle="90"/>
            </transform>
        </emitter>

    .. code-tab:: python

        'type': 'cube_envmap',
        'source': 'builtin:sunsky',
        'resolution': 256
"""

from __future__ import annotations

import collections
import math
import threading

import drjit as dr
import mitsuba as mi
import numpy as np

from mi_envmap import param as params
from mi_envmap.errors import InputError, MiEnvmapError, SetupError
from mi_envmap.limits import MAX_RESOLUTION, MAX_SAMPLES, check_grid
from mi_envmap.sampling import make_sampler

#: Plugin name -> parameterization name.
PLUGINS = {f"{name}_envmap": name for name in params.PARAMETERIZATIONS}
#: Filters the emitters accept (the first is the default).
FILTERS = ("bilinear", "nearest")
#: Bounding-sphere radius assumed until ``set_scene`` is called (see the doc block).
DEFAULT_BSPHERE_RADIUS = 1e6
#: Parameters the constructor reads.
PARAMETERS = ("filename", "layout", "source", "resolution", "samples", "filter",
              "scale", "to_world")

# Errors raised by constructors, so that the package's loaders can re-raise them as
# they are (Mitsuba's parser turns them into a RuntimeError with a traceback text).
_recent_errors: collections.deque = collections.deque(maxlen=16)
_errors_lock = threading.Lock()


def pop_plugin_error(message: str):
    """The error raised by one of these plugins whose text appears in ``message``
    (a Mitsuba parser error), or None. Removes it from the record."""
    with _errors_lock:
        for err in reversed(_recent_errors):
            if str(err) and str(err) in message:
                _recent_errors.remove(err)
                return err
    return None


def _record(err: Exception) -> Exception:
    # keep a copy without traceback: the frames of a failed constructor hold the
    # half-built plugin, and any live plugin object is compiled into the next render
    with _errors_lock:
        _recent_errors.append(type(err)(*err.args))
    return err


def _no_wavelengths(width: int):
    """The (empty) wavelength array of an RGB variant's rays and interactions."""
    return dr.zeros(type(dr.zeros(mi.Ray3f, 1).wavelengths), width)


# ----------------------------------------------------------------- validation
def _transform(matrix) -> "mi.ScalarTransform4f":
    """A scalar float32 transform from a 4 x 4 matrix (any float type)."""
    return mi.ScalarTransform4f(np.ascontiguousarray(np.asarray(matrix, dtype=np.float64), dtype=np.float32))


def _fail(plugin: str, message: str) -> InputError:
    return InputError(f"{plugin}: {message}")


def _check_rotation(plugin: str, transform) -> np.ndarray:
    m = np.array(transform.matrix, dtype=np.float64)
    r = m[:3, :3]
    if not np.all(np.isfinite(m)) or not np.allclose(r @ r.T, np.eye(3), atol=1e-4):
        raise _fail(plugin, "parameter 'to_world' must be a rotation (or a mirror); it "
                            f"has the linear part {np.round(r, 4).tolist()}")
    return r


def _get_int(plugin: str, props, key: str, default=None):
    if key not in props:
        return default
    value = props[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or int(value) != value:
        raise _fail(plugin, f"parameter '{key}' must be an integer, got {value!r}")
    return int(value)


def check_scale(plugin: str, props) -> float:
    """The ``scale`` property (default 1): a finite number >= 0 (InputError otherwise;
    a negative scale would make negative radiance, which the texels may not hold)."""
    scale = props.get("scale", 1.0)
    if isinstance(scale, bool) or not isinstance(scale, (int, float)) or not math.isfinite(scale):
        raise _fail(plugin, f"parameter 'scale' must be a finite number, got {scale!r}")
    if scale < 0:
        raise _fail(plugin, f"parameter 'scale' must be >= 0 (a negative scale makes negative "
                            f"radiance), got {scale!r}")
    return float(scale)


def check_name(plugin: str, props, key: str) -> str:
    """A file name or source property, which may not be empty."""
    value = str(props[key])
    if not value.strip():
        raise _fail(plugin, f"parameter '{key}' is empty; give "
                            + ("the path of a map file" if key == "filename" else
                               "a map file or builtin:NAME"))
    return value


def check_resolution(plugin: str, param, resolution) -> int:
    """Validate a face edge for ``param`` and that a bake at it fits in memory; InputError
    naming the plugin and the parameter."""
    if resolution < 1 or resolution > MAX_RESOLUTION:
        raise _fail(plugin, f"parameter 'resolution' must lie in 1 .. {MAX_RESOLUTION}, "
                            f"got {resolution}")
    try:
        check_grid(param, resolution)
    except InputError as e:
        raise _fail(plugin, f"parameter 'resolution': {e}") from None
    return resolution


def check_texels(plugin: str, param, texels: np.ndarray, what: str) -> np.ndarray:
    """Shape, NaN/Inf and sign checks of texels (F, H, W, 3); returns float32 texels."""
    texels = np.asarray(texels, dtype=np.float32)
    n = texels.shape[1] if texels.ndim == 4 else 0
    if texels.ndim != 4 or texels.shape[-1] != 3 or n < 1 or texels.shape[:3] != param.shape(n):
        want = "(1, N, 2N, 3)" if param.name == "latlong" else f"({param.face_count}, N, N, 3)"
        raise _fail(plugin, f"{what} must have shape {want} for {param.name}, got {texels.shape}")
    try:
        param.check_resolution(n)
    except ValueError as e:
        raise _fail(plugin, f"{what}: {e}") from None
    bad = ~np.isfinite(texels).all(axis=-1)
    if bad.any():
        f, r, c = (int(i) for i in np.argwhere(bad)[0])
        raise _fail(plugin, f"{what} holds {int(bad.sum())} NaN or infinite texel(s), the "
                            f"first at (face {f}, row {r}, col {c})")
    if (texels < 0).any():
        texels = np.maximum(texels, 0.0)
    return np.ascontiguousarray(texels)


def _resolve(path: str) -> str:
    """A path resolved like Mitsuba resolves its own file names (scene folder first)."""
    try:
        return str(mi.file_resolver().resolve(path))
    except Exception:  # pragma: no cover - file resolver unavailable
        return path


def read_plugin_file(plugin: str, param, filename: str, layout=None) -> np.ndarray:
    """Texels of a map file for ``plugin``; InputError if it holds another parameterization."""
    from mi_envmap import io
    path = _resolve(filename)
    try:
        mf = io.read_map(path, layout=layout) if layout is None else None
    except MiEnvmapError:
        mf = None  # the file does not say; read it as this plugin's parameterization
    if mf is not None and mf.header.get(io.HEADER_PARAMETERIZATION) not in (None, param.name):
        raise _fail(plugin, f"parameter 'filename': {filename} holds a {mf.param} map "
                            f"(layout {mf.layout}), not a {param.name} map; use "
                            f"{mf.param}_envmap, or give it as 'source' (with 'resolution') "
                            f"to resample it")
    if mf is None or mf.param != param.name:
        try:
            mf = io.read_map(path, param=param.name, layout=layout)
        except MiEnvmapError as e:
            raise _fail(plugin, f"parameter 'filename': {e}") from None
    return check_texels(plugin, param, mf.texels, f"parameter 'filename': {filename}")


# -------------------------------------------------------------------- emitter
class EnvMapEmitterImpl:
    """The shared implementation. Its methods become those of a subclass of the active
    variant's ``mi.Emitter`` (nanobind classes take one base, so this is a method
    table, not a mixin), and one subclass per parameterization sets ``PARAM`` and
    ``PLUGIN``; see :func:`emitter_class`."""

    PARAM = ""
    PLUGIN = ""
    #: Marks instances of these emitters (see :func:`is_envmap_emitter`).
    MI_ENVMAP_EMITTER = True

    def __init__(self, props):
        mi.Emitter.__init__(self, props)
        try:
            self._configure(props)
        except Exception as e:
            # the object may outlive the error (a traceback holds it) and any live
            # emitter is traced into the next render: leave it black and harmless
            self._make_inert()
            if isinstance(e, MiEnvmapError):
                raise _record(e)
            raise

    # ------------------------------------------------------------ set-up
    def _configure(self, props):
        plugin, param = self.PLUGIN, params.get(self.PARAM)
        self._param = param
        unknown = [k for k in props.keys() if k not in PARAMETERS]
        if unknown:
            raise _fail(plugin, f"unknown parameter(s) {', '.join(repr(k) for k in unknown)}; "
                                f"{plugin} takes {', '.join(PARAMETERS)}")
        has_file, has_source = "filename" in props, "source" in props
        if has_file and has_source:
            raise _fail(plugin, "give either 'filename' or 'source', not both")
        if not has_file and not has_source:
            raise _fail(plugin, f"give 'filename' (a {param.name} map file) or 'source' "
                                "(with 'resolution'); neither was given")
        flt = str(props.get("filter", FILTERS[0]))
        if flt not in FILTERS:
            raise _fail(plugin, f"parameter 'filter' must be one of {', '.join(FILTERS)}, "
                                f"got {flt!r}")
        self._filter = flt
        scale = check_scale(plugin, props)
        to_world = props.get("to_world", None)
        self._to_world = _transform(np.eye(4) if to_world is None else np.array(to_world.matrix))
        _check_rotation(plugin, self._to_world)
        resolution = _get_int(plugin, props, "resolution")
        samples = _get_int(plugin, props, "samples")
        layout = props.get("layout", None)

        if has_file:
            self._origin = ("filename", check_name(plugin, props, "filename"))
            for key, value in (("resolution", resolution), ("samples", samples)):
                if value is not None:
                    raise _fail(plugin, f"parameter '{key}' applies to 'source' only; a "
                                        "'filename' keeps its own resolution (give the file "
                                        "as 'source' to resample it)")
            texels = read_plugin_file(plugin, param, self._origin[1],
                                      None if layout is None else str(layout))
        else:
            self._origin = ("source", check_name(plugin, props, "source"))
            if layout is not None:
                raise _fail(plugin, "parameter 'layout' applies to 'filename' only")
            if resolution is None:
                raise _fail(plugin, "parameter 'source' needs 'resolution' (the face edge "
                                    "of the baked map, in texels)")
            check_resolution(plugin, param, resolution)
            samples = 4 if samples is None else samples
            if not 1 <= samples <= MAX_SAMPLES:
                raise _fail(plugin, f"parameter 'samples' must lie in 1 .. {MAX_SAMPLES}, got {samples}")
            texels = self._bake(plugin, param, self._origin[1], resolution, samples)

        self._finish(texels, scale)

    def _finish(self, texels: np.ndarray, scale: float):
        """Scale, default bounding sphere, flags, the ``data`` tensor and what derives from it."""
        self._scale = mi.Float(float(scale))
        dr.make_opaque(self._scale)
        self._bs_center = mi.Point3f(0.0)
        self._bs_radius = mi.Float(DEFAULT_BSPHERE_RADIUS)
        dr.make_opaque(self._bs_center, self._bs_radius)
        self._scene_set = False
        self.m_flags = mi.EmitterFlags.Infinite | mi.EmitterFlags.SpatiallyVarying
        self._data = mi.TensorXf(texels)
        self._rebuild(texels)

    def _make_inert(self):
        """A black map at the smallest resolution, the default bounding sphere."""
        param = params.get(self.PARAM)
        self._param = param
        n = 4 if param.name == "latlong" else 2
        self._filter = FILTERS[0]
        self._origin = ("source", "<failed to load>")
        self._to_world = mi.ScalarTransform4f()
        self._finish(np.zeros((*param.shape(n), 3), dtype=np.float32), 0.0)

    @staticmethod
    def _bake(plugin, param, spec, resolution, samples) -> np.ndarray:
        from mi_envmap.envmap import bake
        from mi_envmap.sources import is_builtin, load_source
        try:
            source = load_source(spec if is_builtin(spec) else _resolve(spec))
            env = bake(source, param, resolution, samples=samples)
        except MiEnvmapError as e:
            raise _fail(plugin, f"parameter 'source': {e}") from None
        return check_texels(plugin, param, env.texels, f"parameter 'source' ({spec})")

    def _rebuild(self, texels: np.ndarray):
        """Radiance storage and sampling distribution from texels (F, H, W, 3); used by
        the constructor and by ``parameters_changed``."""
        from mi_envmap.envmap import EnvMap
        env = EnvMap(self._param, texels, to_world=self._to_world)
        env._upload()
        dr.make_opaque(env._data)
        self._env = env
        self._sampler = make_sampler(self._param, texels)
        self._resolution = int(texels.shape[1])
        # map frame <-> world frame, as opaque JIT transforms (None: identity)
        identity = np.allclose(np.array(self._to_world.matrix)[:3, :3], np.eye(3), rtol=0.0, atol=0.0)
        if identity:
            self._m2w = self._w2m = None
        else:
            lin = np.array(self._to_world.matrix, dtype=np.float64)
            lin[:3, 3] = 0.0
            self._m2w = mi.Transform4f(_transform(lin))
            self._w2m = mi.Transform4f(_transform(np.linalg.inv(lin)))
            dr.make_opaque(self._m2w, self._w2m)

    def _to_map(self, d):
        return d if self._w2m is None else self._w2m @ d

    def _to_world_dir(self, d):
        return d if self._m2w is None else self._m2w @ d

    def _radiance(self, face, uv, active):
        value = self._env.lookup_map(face, uv, self._filter)
        return dr.select(active, value * self._scale, 0.0)

    # ------------------------------------------------------- parameters
    def traverse(self, callback):
        callback.put("data", self._data, mi.ParamFlags.NonDifferentiable)
        callback.put("scale", self._scale, mi.ParamFlags.Differentiable)

    def parameters_changed(self, keys=None):
        keys = list(keys or [])
        try:
            if not keys or "data" in keys:
                data = self._data
                texels = np.array(data, dtype=np.float32).reshape(tuple(data.shape))
                texels = check_texels(self.PLUGIN, self._param, texels, "parameter 'data'")
                self._rebuild(texels)
        except MiEnvmapError as e:
            raise _record(e)
        if not keys or "scale" in keys:
            # in place: mi.traverse holds this very object for the next update
            dr.make_opaque(self._scale)

    def set_scene(self, scene):
        """Take the scene's bounding sphere (as Mitsuba's envmap does in set_scene)."""
        bbox = scene.bbox()
        if bbox.valid():
            sphere = bbox.bounding_sphere()
            center = mi.ScalarPoint3f(sphere.center)
            radius = max(float(mi.math.RayEpsilon), float(sphere.radius) * (1.0 + float(mi.math.RayEpsilon)))
        else:
            center, radius = mi.ScalarPoint3f(0.0), float(mi.math.RayEpsilon)
        self._bs_center = mi.Point3f(center)
        self._bs_radius = mi.Float(radius)
        dr.make_opaque(self._bs_center, self._bs_radius)
        self._scene_set = True

    # ------------------------------------------------------ evaluation
    def eval(self, si, active=True):
        d = self._to_map(-si.wi)
        face, uv = self._param.direction_to_map(d)
        return self._radiance(face, uv, active)

    def eval_direction(self, it, ds, active=True):
        face, uv = self._param.direction_to_map(self._to_map(ds.d))
        return self._radiance(face, uv, active)

    def pdf_direction(self, it, ds, active=True):
        face, uv = self._param.direction_to_map(self._to_map(ds.d))
        pdf_uv = self._sampler.eval(face, uv, active)
        jac = self._param.jacobian(face, uv)
        return dr.select(active & (jac > 0.0), pdf_uv / jac, 0.0)

    def _sample_map(self, sample, active):
        """(face, uv, unit map direction, pdf in solid angle, active)."""
        face, uv, pdf_uv = self._sampler.sample(sample, active)
        jac = self._param.jacobian(face, uv)
        active = active & (pdf_uv > 0.0) & (jac > 0.0)
        pdf = dr.select(active, pdf_uv / jac, 0.0)
        return face, uv, self._param.map_to_direction(face, uv), pdf, active

    def sample_direction(self, it, sample, active=True):
        face, uv, d_map, pdf, active = self._sample_map(sample, active)
        d = self._to_world_dir(d_map)
        radius = dr.maximum(self._bs_radius, dr.norm(it.p - self._bs_center))
        dist = 2.0 * radius
        ds = dr.zeros(mi.DirectionSample3f, dr.width(pdf))
        ds.p = it.p + d * dist
        ds.n = -d
        ds.uv = uv
        ds.time = it.time
        ds.pdf = pdf
        ds.delta = False
        ds.emitter = mi.EmitterPtr(self)
        ds.d = d
        ds.dist = dist
        value = self._radiance(face, uv, active)
        weight = dr.select(active, value * dr.rcp(dr.maximum(pdf, 1e-38)), 0.0)
        return ds, mi.Spectrum(weight)

    def sample_ray(self, time, sample1, sample2, sample3, active=True):
        offset = mi.warp.square_to_uniform_disk_concentric(sample2)
        face, uv, d_map, pdf, active = self._sample_map(sample3, active)
        d = self._to_world_dir(d_map)  # towards the environment; the ray goes along -d
        perpendicular = mi.Frame3f(d).to_world(mi.Vector3f(offset.x, offset.y, 0.0))
        origin = self._bs_center + (perpendicular + d) * self._bs_radius
        value = self._radiance(face, uv, active)
        weight = value * (dr.pi * dr.square(self._bs_radius)) * dr.rcp(dr.maximum(pdf, 1e-38))
        ray = mi.Ray3f(origin, -d, time, _no_wavelengths(dr.width(pdf)))
        return ray, mi.Spectrum(dr.select(active, weight, 0.0))

    def sample_wavelengths(self, si, sample, active=True):
        # RGB variants carry no wavelengths; the weight is the radiance towards -si.wi
        return _no_wavelengths(dr.width(sample)), self.eval(si, active)

    def pdf_wavelengths(self, wavelengths, active=True):
        return dr.zeros(mi.Spectrum, dr.width(wavelengths))

    def sample_position(self, time, sample, active=True):
        # an environment has no positions; Mitsuba's envmap returns NaN here in JIT variants
        return dr.zeros(mi.PositionSample3f, dr.width(sample)), dr.full(mi.Float, dr.nan, dr.width(sample))

    def pdf_position(self, ps, active=True):
        return dr.zeros(mi.Float, dr.width(ps.pdf))

    def bbox(self):
        return mi.ScalarBoundingBox3f()  # invalid: no extent

    # ------------------------------------------------------------ info
    @property
    def envmap(self):
        """The EnvMap holding the texels (radiance lookups without ``scale``)."""
        return self._env

    @property
    def sampler(self):
        return self._sampler

    def to_string(self):
        kind, value = self._origin
        shape = tuple(self._data.shape)
        m = np.array(self._to_world.matrix)
        scale = float(dr.slice(self._scale)) if dr.width(self._scale) == 1 else self._scale
        lines = [
            f"{type(self).__name__}[",
            f"  plugin = {self.PLUGIN},",
            f"  parameterization = {self._param.name},",
            f'  {kind} = "{value}",',
            f"  resolution = {self._resolution},",
            f"  data = TensorXf{shape},",
            f"  filter = {self._filter},",
            f"  scale = {scale},",
            f"  to_world = {np.round(m, 6).tolist()},",
            f"  sampling = {type(self._sampler).__name__}{' (all black: by solid angle)' if self._sampler.black else ''},",
            f"  bsphere = {'scene' if self._scene_set else 'default'} "
            f"(center {[float(c) for c in np.array(self._bs_center).ravel()]}, radius {float(dr.slice(self._bs_radius))})",
            "]",
        ]
        return "\n".join(lines)

    def __repr__(self):
        return self.to_string()


_classes: dict[tuple[str, str], type] = {}
_bases: dict[str, type] = {}


def _class_name(param_name: str) -> str:
    return {"latlong": "LatLong", "sphere": "Sphere", "paraboloid": "Paraboloid", "cube": "Cube",
            "octahedral": "Octahedral", "equiarea": "EquiArea"}[param_name] + "EnvMapEmitter"


def check_variant() -> str:
    """The active variant, if the plugins can run in it (JIT, RGB, unpolarized)."""
    variant = mi.variant()
    if variant is None:
        raise SetupError("no Mitsuba variant is active: call mi_envmap.set_variant() first")
    if not dr.is_jit_v(mi.Float) or not mi.is_rgb or mi.is_polarized:
        raise SetupError(f"the mi_envmap emitter plugins need a JIT RGB variant (llvm_ad_rgb, "
                         f"llvm_rgb, cuda_ad_rgb, cuda_rgb); the active variant is {variant}")
    return variant


def emitter_class(param_name: str) -> type:
    """The emitter class for ``param_name`` under the active variant (made once per variant)."""
    variant = check_variant()
    key = (variant, param_name)
    if key not in _classes:
        params.get(param_name)
        if variant not in _bases:
            table = {k: v for k, v in vars(EnvMapEmitterImpl).items()
                     if k not in ("__dict__", "__weakref__")}
            _bases[variant] = type("EnvMapEmitter", (mi.Emitter,), table)
        _classes[key] = type(_class_name(param_name), (_bases[variant],),
                             {"PARAM": param_name, "PLUGIN": f"{param_name}_envmap",
                              "__module__": __name__, "__doc__": f"``{param_name}_envmap``"})
    return _classes[key]


def emitter_classes() -> dict[str, type]:
    """Plugin name -> class, for every parameterization, under the active variant."""
    return {plugin: emitter_class(param_name) for plugin, param_name in PLUGINS.items()}


def is_envmap_emitter(obj) -> bool:
    """Whether ``obj`` is one of these emitters."""
    return bool(getattr(type(obj), "MI_ENVMAP_EMITTER", False))
