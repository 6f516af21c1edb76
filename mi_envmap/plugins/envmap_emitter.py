""".. _plugin-envmap:

Environment emitters (:monosp:`<name>_envmap`)
-----------------------------------------------

.. pluginparameters::

 * - filename
   - |string|
   - A map file in the plugin's parameterization: EXR, HDR, PNG or JPEG, in any layout
     that ``mi_envmap.io`` reads (a cube cross or strip, six face files, a mirror ball,
     a side-by-side dual paraboloid, ...). Relative paths are resolved like Mitsuba's
     own (next to the scene file). Give exactly one of ``filename``, ``bitmap`` and
     ``source``. A lat-long file may have any size from 2 x 3 (width x height) on, as
     Mitsuba's ``envmap`` reads it: the texel grid is the file's.

 * - bitmap
   - |bitmap|
   - A ``mi.Bitmap`` holding the map in one image (Python only, as ``envmap``'s
     ``bitmap``): converted as ``envmap`` converts it (linear float RGB: grey
     replicated, alpha dropped, 8-bit sRGB decoded), then read as a file of that image
     (its metadata as the header; ``layout`` applies).

 * - layout
   - |string|
   - Layout of a ``filename`` or ``bitmap`` whose header does not record it, e.g. ``cross-h``,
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
     (its ``min_resolution``, and an even N where it needs one; lat-long: N rows and
     2N columns). Only with ``source``; a file keeps its own resolution.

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
   - |exposed| (the map frame: ``to_world`` with the ``convention``'s axes); an update
     turns the map, as ``envmap``'s

 * - convention
   - |string|
   - Whose frame the map's texels are in: ``mitsuba`` (this package's map frame) or,
     for ``equiarea_envmap``, ``pbrt`` (pbrt-v4's equal-area images, +Z up: its light
     transform is then the ``to_world``). (Default: mitsuba)

 * - mis_compensation
   - |bool|
   - Sample the luminance minus its mean, clamped at 0 (Karlik et al. 2019, as
     Mitsuba's ``envmap``), so that BSDF sampling takes the dim parts under multiple
     importance sampling; the emitter's own samples then miss those parts, so use it
     with integrators that combine both (``path``, ``volpath``). A nearly constant
     map is sampled as without. (Default: false)

 * - data
   - |tensor|
   - The texels, a tensor of shape (faces, H, W, 3): linear RGB in the plugin's
     parameterization (``param.shape(N)``: lat-long (1, H, W, 3), any H >= 3 and
     W >= 2, cube (6, N, N, 3), ...). In spectral variants, as ``envmap``'s there,
     (faces, H, W, 4): each texel's sRGB-model coefficients of rgb / s and its scale
     s = 2 max(rgb) (``mi_envmap.maps.spectra.stored``), the coefficients ``envmap`` holds
     for the same texels; a 3-channel tensor is refused there, as ``envmap`` refuses it.
     Writing it through ``mi.traverse`` rebuilds the
     padded storage and the sampling distribution (``parameters_changed``); N (lat-long:
     H and W) may change, the face count may not.
     Bad data (another shape, NaN or infinite texels) raises an InputError and the
     emitter keeps rendering its previous map. Differentiable as ``envmap``'s: the
     gradient of the radiance flows through the lookup (nearest or bilinear, the seams,
     folds, padding and disc rims) into these texels (in spectral variants into the
     coefficients and scales, as in ``envmap``), while the sampling distribution is
     rebuilt from their detached values (negative texels, or scales, are read and
     sampled as 0).
   - |exposed|, |differentiable|, |discontinuous|

One emitter per parameterization of ``mi_envmap.param.PARAMETERIZATIONS``, named by its
``plugin_name``: ``latlong_envmap``, ``sphere_envmap``, ``paraboloid_envmap``,
``cube_envmap``, ``octahedral_envmap``, ``equiarea_envmap``, ``angular_envmap``, one
implementation for all.

The emitter is an infinitely distant environment (flags ``Infinite |
SpatiallyVarying``): it becomes the scene's ``environment()`` and works with the
stock ``path``, ``direct``, ``volpath`` and ``ptracer`` integrators, with multiple
importance sampling. Directions are sampled in proportion to the bilinear
reconstruction of texel luminance times the solid-angle density, so that the pdf
follows the looked-up radiance (it is > 0 wherever that radiance is), converted to
solid angle with the parameterization's Jacobian. Lat-long, which is Mitsuba's own
``envmap`` map, uses Mitsuba's own warp (``Hierarchical2D0`` on luminance times
sin(theta), exactly as ``envmap``); the others sample the cells between texel centres
of all faces with the bilinear luminance times the bilinear interpolant of the
Jacobian, so that sample weights stay flat (see ``mi_envmap.maps.sampling``). On the disc
layouts the rim cells are sampled on their part inside the disc only: no sample is lost.
An all-black map renders black (it is sampled by solid angle). A vector that names no
direction (zero, or with a NaN or infinite component) has radiance 0 and pdf 0.

Mitsuba does not call ``set_scene`` on emitters written in Python, so the scene's
bounding sphere (which sizes shadow rays and light-tracing rays) is set by the
package's loaders, ``mi_envmap.load_file`` and ``mi_envmap.load_dict`` (or by calling
``set_scene(scene)`` on the emitter); with Mitsuba's own loaders the emitter takes it
from the scene being rendered when first sampled (``mi.render`` or
``integrator.render`` called from Python hold that scene: the emitter looks for it
among the calling frames' locals). From then on ``sample_direction`` and
``sample_ray`` are Mitsuba's envmap's for the same scene. Before that (the emitter
sampled where no Python frame holds its scene; a ``sample_ray`` then warns once) the emitter
assumes a bounding sphere of radius R = 1e6 around the origin, where Mitsuba's envmap
assumes the unit sphere (which its scene always replaces): shadow rays are then long
enough for any common scene loaded by ``mi.load_file`` or ``mi.load_dict``, and light
tracing is unbiased but inefficient. So, before ``set_scene``, ``sample_ray`` gives
envmap's ray directions, origins ``(offset - d) R`` instead of ``offset - d`` and
weights R² times envmap's (``pi R² L / pdf``); ``sample_direction``'s weights and pdfs
are envmap's, its ``ds.dist`` is ``2 max(R, |p|)``.

Register the plugins with ``mi_envmap.register()`` after choosing a JIT variant: RGB,
mono (the luminance), spectral (RGB texels upsampled as ``envmap`` does: Mitsuba's sRGB
model per texel at the sampled wavelengths, times D65; sampled on ``srgb_model_mean`` x
scale) or polarized (unpolarized emission); or a scalar variant (``scalar_rgb``,
``scalar_spectral``, ...), where the same code runs in its JIT twin of the same colour model,
one call at a time (slow: milliseconds a call; ``mi_envmap.mitsuba.twin``).

.. tabs::

    .. code-tab:: xml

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

        import mi_envmap

        mi_envmap.set_variant("llvm_ad_rgb")
        emitter = mi_envmap.load_dict({
            "type": "cube_envmap",
            "source": "builtin:sunsky",
            "resolution": 256,
        })

        import mitsuba as mi

        emitter = mi_envmap.load_dict({
            "type": "latlong_envmap",
            "filename": "textures/museum.exr",
            "scale": 2.0,
            "to_world": mi.ScalarTransform4f().rotate(axis=[0, 1, 0], angle=90),
        })
"""

from __future__ import annotations

import sys

import drjit as dr
import mitsuba as mi
import numpy as np

from mi_envmap import param as params
from mi_envmap.maps import spectra
from mi_envmap.maps.envmap import EnvMap
from mi_envmap.errors import warn
from mi_envmap.kernels import SOURCE_FILTERS, is_direction
from mi_envmap.mitsuba.toolkit import MAP_PARAMETERS, SAMPLING_PARAMETERS, PluginImpl, check_data, check_parameters, get_enum, get_float, get_map_transform, get_sampling, get_transform, is_plugin, map_from_properties, plugin_class, recorded
from mi_envmap.maps.sampling import make_sampler
from mi_envmap.maps.sources import scalar_transform

#: Bounding-sphere radius assumed until ``set_scene`` is called (see the doc block).
DEFAULT_BSPHERE_RADIUS = 1e6
#: Parameters the constructor reads.
PARAMETERS = (*MAP_PARAMETERS, "filter", "scale", "to_world", "convention", *SAMPLING_PARAMETERS)


def _jit_transform(matrix: np.ndarray) -> "mi.Transform4f":
    """An opaque JIT transform of a 4 x 4 float64 matrix."""
    t = mi.Transform4f(mi.ScalarTransform4f(np.ascontiguousarray(matrix, dtype=np.float32)))
    dr.make_opaque(t)
    return t


# -------------------------------------------------------------------- emitter
class EnvMapEmitterImpl(PluginImpl):
    """The shared implementation: one class per parameterization (see :func:`emitter_class`)
    sets ``PARAM`` and ``PLUGIN``.

    Public hooks for emitters built on it (``analytic_envmap``): :meth:`configure`,
    :meth:`radiance` (the map's radiance at map coordinates, ``scale`` applied),
    :meth:`to_map` and the attributes ``param`` and ``scale``.
    """

    PARAM = ""
    #: Flags of ``data`` in traverse: differentiable as envmap's, where the radiance is the texels'.
    DATA_FLAGS = mi.ParamFlags.Differentiable | mi.ParamFlags.Discontinuous

    # ------------------------------------------------------------ set-up
    def configure(self, props):
        plugin = self.PLUGIN
        self.param = params.get(self.PARAM)
        check_parameters(plugin, props, PARAMETERS)
        self._filter = get_enum(plugin, props, "filter", SOURCE_FILTERS, default="bilinear")
        scale = get_float(plugin, props, "scale", 1.0, minimum=0.0, why="a negative scale makes negative radiance")
        self._to_world = get_map_transform(plugin, props, self.param)
        self._to_world_param = mi.Transform4f(self._to_world)
        self._sampling = get_sampling(plugin, props)
        found = map_from_properties(plugin, props, self.param, fixed=True)
        self._origin = found.origin
        self._finish(found.texels, scale)

    def _finish(self, texels: np.ndarray, scale: float):
        """Scale, default bounding sphere, flags, the ``data`` tensor and what derives from it."""
        self.scale = mi.Float(float(scale))
        dr.make_opaque(self.scale)
        self._bs_center = mi.Point3f(0.0)
        self._bs_radius = mi.Float(DEFAULT_BSPHERE_RADIUS)
        dr.make_opaque(self._bs_center, self._bs_radius)
        self._scene_set = False
        self._warned_bounds = False
        self.m_flags = mi.EmitterFlags.Infinite | mi.EmitterFlags.SpatiallyVarying
        spectra.prepare()
        stored = spectra.stored(texels)
        self._data = mi.TensorXf(stored)
        self._rebuild(texels, stored)

    def make_inert(self):
        """A black map at the smallest resolution, the default bounding sphere."""
        self.param = params.get(self.PARAM)
        self._filter = "bilinear"
        self._origin = ("source", "<failed to load>")
        self._to_world = mi.ScalarTransform4f()
        self._to_world_param = mi.Transform4f(self._to_world)
        self._sampling = {}
        self._finish(np.zeros((*self.param.shape(self.param.smallest_resolution()), 3), dtype=np.float32), 0.0)

    def _rebuild(self, texels: np.ndarray, stored: np.ndarray):
        """Radiance storage and sampling distribution from texels (F, H, W, 3) and the same
        texels as ``data`` stores them (:func:`mi_envmap.maps.spectra.stored`); used by the
        constructor and by ``parameters_changed``."""
        env = EnvMap(self.param, texels, to_world=self._to_world, coefficients=stored if mi.is_spectral else None)
        env.attach(self._data)  # gradients of the radiance reach the exposed texels
        env.upload()
        self._env = env
        # from detached values, as envmap: the luminance of RGB, or srgb_model_mean x scale
        self._sampler = make_sampler(self.param, spectra.sampled_luminance(stored), **self._sampling)
        self._resolution = int(texels.shape[1])
        # map frame <-> world frame, as opaque JIT transforms (None: identity)
        lin = np.array(self._to_world.matrix, dtype=np.float64)
        lin[:3, 3] = 0.0
        identity = np.array_equal(lin[:3, :3], np.eye(3))
        self._m2w = None if identity else _jit_transform(lin)
        self._w2m = None if identity else _jit_transform(np.linalg.inv(lin))

    def to_map(self, d):
        """World directions -> map-frame directions."""
        return d if self._w2m is None else self._w2m @ d

    def _to_world_dir(self, d):
        return d if self._m2w is None else self._m2w @ d

    def radiance(self, face, uv, active, wavelengths):
        """Radiance of the map at ``(face, uv)`` times ``scale``, in the variant's colour
        model at ``wavelengths`` (:mod:`mi_envmap.maps.spectra`, no white point); 0 where not
        ``active``."""
        return self._env.lookup_map(face, uv, self._filter, active=active, wavelengths=wavelengths) * self.scale

    def _emission(self, face, uv, active, wavelengths):
        """What the emitter returns towards ``(face, uv)``: :meth:`radiance`, times D65 in
        spectral variants (as envmap), unpolarized in polarized ones."""
        value = self.radiance(face, uv, active, wavelengths)
        if mi.is_spectral:
            value = value * spectra.whitepoint(wavelengths, active)
        return spectra.emitted(value)

    # ------------------------------------------------------- parameters
    def traverse(self, callback):
        # as Mitsuba's envmap: the texels and scale differentiable, the frame not
        callback.put("data", self._data, self.DATA_FLAGS)
        callback.put("scale", self.scale, mi.ParamFlags.Differentiable)
        callback.put("to_world", self._to_world_param, mi.ParamFlags.NonDifferentiable)

    def parameters_changed(self, keys=None):
        keys = list(keys or [])
        texels = None
        if not keys or "to_world" in keys:
            with recorded():
                frame = {"to_world": scalar_transform(self._to_world_param)}
                self._to_world = get_transform(self.PLUGIN, frame, "to_world")
            texels = self._env.texels
            stored = self._env.coefficients if mi.is_spectral else texels
        if not keys or "data" in keys:
            with recorded():
                texels, stored = check_data(self.PLUGIN, self._data, "parameter 'data'", self.param)
        if texels is not None:
            self._rebuild(texels, stored)
        if not keys or "scale" in keys:
            # in place: mi.traverse holds this very object for the next update
            dr.make_opaque(self.scale)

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

    def _seek_scene_bounds(self, light_paths: bool = False):
        """Before each use of the bounding sphere until ``set_scene``: the scene being
        rendered, found among the locals of the calling Python frames (``mi.render``'s
        ``scene``, whose environment is this emitter), gives its bounding sphere, as
        Mitsuba's ``set_scene`` would. Where none is found, a ``sample_ray`` (light paths,
        which miss the scene from a sphere of R = 1e6) warns once how to give it."""
        if self._scene_set:
            return
        frame = sys._getframe(1)
        while frame is not None:
            for value in list(frame.f_locals.values()):
                if isinstance(value, mi.Scene) and value.environment() is self:
                    self.set_scene(value)
                    return
            frame = frame.f_back
        if light_paths and not self._warned_bounds:
            self._warned_bounds = True
            warn(f"{self.PLUGIN}: the scene's bounds are unknown (Mitsuba does not call set_scene on "
                 "Python emitters), so light paths from it miss the scene (ptracer renders black): "
                 "call scene.environment().set_scene(scene), or load with mi_envmap.load_file/load_dict")

    # ------------------------------------------------------ evaluation
    def _map_coordinates(self, d_world, active):
        """(face, uv, active) of world directions; lanes whose vector names no direction
        (zero, NaN, infinite) become inactive: radiance and pdf 0 there."""
        d = self.to_map(d_world)
        face, uv = self.param.direction_to_map(d)
        return face, uv, active & is_direction(d)

    def eval(self, si, active=True):
        return self._emission(*self._map_coordinates(-si.wi, active), si.wavelengths)

    def eval_direction(self, it, ds, active=True):
        return self._emission(*self._map_coordinates(ds.d, active), it.wavelengths)

    def _solid_angle_pdf(self, face, uv, pdf_uv, active):
        """The sampling density ``pdf_uv`` in uv at map coordinates ``(face, uv)`` in solid angle."""
        jac = self.param.jacobian(face, uv)
        return dr.select(active & (jac > 0.0), pdf_uv / jac, 0.0)

    def pdf_direction(self, it, ds, active=True):
        face, uv, active = self._map_coordinates(ds.d, active)
        return self._solid_angle_pdf(face, uv, self._sampler.eval(face, uv, active), active)

    def _sample_map(self, sample, active):
        """(face, uv, unit map direction, pdf in solid angle, active) of sampled directions:
        face, uv and pdf those of the direction, as ``eval`` and ``pdf_direction`` find them
        (the sampler's ``sample_direction``)."""
        face, uv, d_map, pdf_uv = self._sampler.sample_direction(sample, active)
        pdf = self._solid_angle_pdf(face, uv, pdf_uv, active)
        return face, uv, d_map, pdf, active & (pdf > 0.0)

    def sample_direction(self, it, sample, active=True):
        self._seek_scene_bounds()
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
        value = self._emission(face, uv, active, it.wavelengths)
        weight = dr.select(active, value * dr.rcp(dr.maximum(pdf, 1e-38)), 0.0)
        return ds, weight

    def sample_ray(self, time, sample1, sample2, sample3, active=True):
        self._seek_scene_bounds(light_paths=True)
        offset = mi.warp.square_to_uniform_disk_concentric(sample2)
        face, uv, d_map, pdf, active = self._sample_map(sample3, active)
        d = self._to_world_dir(d_map)  # towards the environment; the ray goes along -d
        perpendicular = mi.Frame3f(d).to_world(mi.Vector3f(offset.x, offset.y, 0.0))
        origin = self._bs_center + (perpendicular + d) * self._bs_radius
        wavelengths, value = self._sampled_radiance(sample1, face, uv, active)
        weight = value * (dr.pi * dr.square(self._bs_radius)) * dr.rcp(dr.maximum(pdf, 1e-38))
        ray = mi.Ray3f(origin, -d, time, wavelengths)
        return ray, spectra.emitted(dr.select(active, weight, 0.0))

    def _sampled_radiance(self, sample, face, uv, active):
        """(wavelengths, radiance over their density) at ``(face, uv)``: wavelengths drawn
        from D65 in spectral variants (as envmap), none in the others."""
        if not mi.is_spectral:
            wavelengths = spectra.no_wavelengths(dr.width(sample))
            return wavelengths, self.radiance(face, uv, active, wavelengths)
        wavelengths, weight = spectra.sample_wavelengths(sample, active)
        return wavelengths, weight * self.radiance(face, uv, active, wavelengths)

    def sample_wavelengths(self, si, sample, active=True):
        # the weight is the radiance towards -si.wi over the wavelengths' density
        wavelengths, weight = self._sampled_radiance(sample, *self._map_coordinates(-si.wi, active))
        return wavelengths, spectra.emitted(weight)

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

    def scaled_envmap(self):
        """The map's texels times ``scale``, as an EnvMap (the same object when scale is 1)."""
        scale = float(dr.slice(self.scale))
        if scale == 1.0:
            return self._env
        return EnvMap(self._env.param, self._env.texels * scale, to_world=self._env.to_world)

    @property
    def sampler(self):
        return self._sampler

    def to_string(self):
        kind, value = self._origin
        shape = tuple(self._data.shape)
        m = np.array(self._to_world.matrix)
        scale = float(dr.slice(self.scale)) if dr.width(self.scale) == 1 else self.scale
        black = " (all black: by solid angle)" if self._sampler.black else ""
        if self._sampler.compensation > 0.0:
            black += f" (MIS compensation: luminance - {self._sampler.compensation:.6g})"
        where = "scene" if self._scene_set else "default"
        centre = [float(c) for c in np.array(self._bs_center).ravel()]
        lines = [
            f"{type(self).__name__}[",
            f"  plugin = {self.PLUGIN},",
            f"  parameterization = {self.param.name},",
            f'  {kind} = "{value}",',
            f"  resolution = {self._resolution},",
            f"  data = TensorXf{shape},",
            f"  filter = {self._filter},",
            f"  scale = {scale},",
            f"  to_world = {np.round(m, 6).tolist()},",
            f"  sampling = {type(self._sampler).__name__}{black},",
            f"  bsphere = {where} (center {centre}, radius {float(dr.slice(self._bs_radius))})",
            "]",
        ]
        return "\n".join(lines)

    def __repr__(self):
        return self.to_string()


def emitter_class(name: str) -> type:
    """The emitter class of the parameterization ``name`` under the active variant
    (made once per variant), e.g. ``CubeEnvMapEmitter`` for ``cube_envmap``."""
    p = params.get(name)
    return plugin_class(EnvMapEmitterImpl, "emitter", p.plugin_class_name, PARAM=p.name,
                        PLUGIN=p.plugin_name, __doc__=f"``{p.plugin_name}``")


def emitter_classes() -> dict[str, type]:
    """Plugin name -> class, for every parameterization, under the active variant."""
    return {p.plugin_name: emitter_class(name) for name, p in params.PARAMETERIZATIONS.items()}


def is_envmap_emitter(obj) -> bool:
    """Whether ``obj`` is one of these emitters (or one built on them)."""
    return is_plugin(obj, EnvMapEmitterImpl)


def mitsuba_plugins() -> dict:
    """What ``mi_envmap.register()`` registers from this module: ``<name>_envmap`` for
    every parameterization."""
    return {plugin: ("emitter", cls) for plugin, cls in emitter_classes().items()}
