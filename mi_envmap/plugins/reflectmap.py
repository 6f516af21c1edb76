""".. _plugin-reflectmap:

Reflection-mapped conductor (:monosp:`reflectmap`)
---------------------------------------------------

.. pluginparameters::

 * - parameterization
   - |string|
   - Any of the package's parameterizations (``mi_envmap.param.PARAMETERIZATIONS``): the
     map's parameterization (with ``filename``: what the file must hold; with ``source``:
     what it is baked into). (Default: the file's own; cube for a ``source``)

 * - filename
   - |string|
   - A map file (any layout the files module reads). Give at most one of ``filename``,
     ``bitmap`` and ``source``; none: the scene's environment map, when the scene's
     environment is one of the package's ``*_envmap`` emitters.

 * - bitmap
   - |bitmap|
   - From Python, instead of ``filename``: one image of the map, read as a file of that
     image (as the emitters' ``bitmap``).

 * - layout
   - |string|
   - Layout of a ``filename`` or ``bitmap`` whose header does not say it.
     (Default: from the file)

 * - source
   - |string|
   - Anything ``mi-envmap convert`` accepts (``builtin:test``, ``builtin:sunsky``, a
     file), baked at load time into ``parameterization`` at ``resolution``.

 * - resolution
   - |int|
   - Face edge N of the baked ``source``. (Required with ``source``)

 * - samples
   - |int|
   - Area samples per texel along each axis for that bake. (Default: 4)

 * - to_world
   - |transform|
   - The map's frame (a rotation), as the emitters take it; not for the scene's own map
     (which has the emitter's). (Default: identity)

 * - scale
   - |float|
   - Factor on the map's radiance (finite, >= 0); not for the scene's own map.
     (Default: 1)

 * - filter
   - |string|
   - ``nearest``, ``bilinear`` or ``mipmap`` (trilinear, at the footprint of the
     reflected ray cone). (Default: bilinear)

 * - roughness
   - |float|
   - GGX alpha; above 0 the lookup reads maps prefiltered with the GGX lobe (split sum)
     and the reflectance is the rough conductor's directional albedo. (Default: 0)

 * - texgen
   - |string|
   - ``per_pixel``, or ``per_vertex``: reflection vectors and texture coordinates made at
     the triangle's vertices (eye at the camera) and interpolated in map space, as the
     fixed-function pipeline did (needs a mesh with vertex normals). (Default: per_pixel)

 * - view_dependent
   - |bool|
   - Sphere maps (and any map of ``follows_viewer``) only: the map's frame follows the
     camera (eye-space GL_SPHERE_MAP). (Default: false)

 * - material, eta, k, specular_reflectance
   - |string|, |spectrum|
   - The conductor, as Mitsuba's ``conductor`` takes them (``material`` = none: a
     perfect mirror). (Default: none, -, -, 1)

 * - data
   - |tensor|
   - For a map of its own only: its texels (faces, H, W, 3) times ``scale`` (spectral
     variants: (faces, H, W, 4), their coefficients and scales as the emitters' ``data``
     holds them there, as ``envmap``'s); gradients flow through every filter, seam and mip
     level into them (roughness 0; a rough
     lookup reads prefiltered copies, rebuilt on update but not differentiated). With
     the scene's map, the emitter's ``data`` takes the gradients.
   - |exposed|, |differentiable|, |discontinuous|

Classic reflection mapping: the radiance towards the viewer is the specular reflectance
times the environment map looked up with the reflection vector. No ray is traced for
the reflection, so there is no occlusion, no inter-reflection and no parallax: right
for one point and a distant environment, wrong elsewhere - which is what ``compare``
measures against the path-traced conductor.

Load such scenes through ``mi_envmap.load_file`` / ``load_dict`` (or ``mi-envmap
render``): they attach to each such shape the ``reflectmap_hook`` emitter that returns
the looked-up radiance (Mitsuba's BSDFs cannot emit), with sampling weight 0 so that
light sampling elsewhere is unchanged. The BSDF itself reflects nothing.

Where the reflection vector is no direction (NaN, from a degenerate shading normal)
the BSDF returns 0; with ``per_vertex`` texgen, so does a triangle that makes no texture
coordinate (a zero vertex normal, or zero area: NaN barycentrics).

.. tabs::

    .. code-tab:: xml

        <shape type="sphere">
            <bsdf type="reflectmap">
                <string name="parameterization" value="sphere"/>
                <string name="source" value="builtin:test"/>
                <integer name="resolution" value="256"/>
                <string name="filter" value="mipmap"/>
                <string name="material" value="Au"/>
            </bsdf>
        </shape>

    .. code-tab:: python

        import mi_envmap

        mi_envmap.set_variant("llvm_ad_rgb")
        import mitsuba as mi

        scene = mi_envmap.load_dict({
            "type": "scene",
            "integrator": {"type": "path"},
            "sensor": {"type": "perspective",
                       "to_world": mi.ScalarTransform4f().look_at(origin=[0, 0, 4], target=[0, 0, 0], up=[0, 1, 0]),
                       "film": {"type": "hdrfilm", "width": 64, "height": 64}},
            "ball": {"type": "sphere",
                     "bsdf": {"type": "reflectmap", "parameterization": "sphere", "source": "builtin:test",
                              "resolution": 256, "filter": "mipmap", "material": "Au"}},
        })
        image = mi.render(scene, spp=16)

Variants: any JIT variant, polarized or not: RGB; mono (the luminance of the RGB result);
spectral (the map's texels upsampled as ``envmap`` upsamples them, evaluated at the ray's
wavelengths, times the conductor's spectral reflectance there; ``roughness`` > 0 is refused,
its albedo table being RGB). Scalar variants are refused (the lookup reads the shape the ray
hit, which the scalar variants' JIT twin does not get).
"""

from __future__ import annotations

import drjit as dr
import mitsuba as mi
import numpy as np

from mi_envmap import param as params
from mi_envmap.optics import reflection
from mi_envmap.mitsuba.camera import pixel_angle
from mi_envmap.maps.envmap import EnvMap
from mi_envmap.kernels import FILTERS
from mi_envmap.kernels import index_in_range
from mi_envmap.maps import spectra
from mi_envmap.mitsuba.twin import scalar_caller
from mi_envmap.mitsuba.toolkit import PluginImpl, check_data, fail, get_bool, get_enum, get_float, get_transform, is_plugin, map_from_properties, plugin_class, recorded

PLUGIN = "reflectmap"
_CONDUCTOR_KEYS = ("material", "eta", "k", "specular_reflectance")


def _fail(message: str):
    raise fail(PLUGIN, message)


class ReflectMapImpl(PluginImpl):
    """See the module docstring (the class is made by :func:`bsdf_class`)."""

    PLUGIN = PLUGIN

    def configure(self, props: mi.Properties):
        if scalar_caller():
            _fail(f"{scalar_caller()} is not supported: the lookup reads the shape the ray hit (its "
                  "curvature and the scene it belongs to), which a scalar variant's call does not carry "
                  "over to the JIT twin the plugins run in; use a JIT variant (llvm_ad_rgb ...)")
        self._data = None
        self.filter = get_enum(PLUGIN, props, "filter", FILTERS, default="bilinear")
        self.texgen = get_enum(PLUGIN, props, "texgen", reflection.TEXGEN_MODES)
        self.roughness = get_float(PLUGIN, props, "roughness", 0.0)
        if not 0.0 <= self.roughness <= 1.0:
            _fail(f"roughness must lie in [0, 1], got {self.roughness}")
        if self.roughness > 0.0 and mi.is_spectral:
            _fail("roughness > 0 is not supported in spectral variants yet: the rough conductor's "
                  "albedo table is made in RGB; use roughness 0 or an RGB or mono variant")
        self.view_dependent = get_bool(PLUGIN, props, "view_dependent", False)
        conductor = {"type": "conductor"}
        for key in _CONDUCTOR_KEYS:
            if key in props:
                conductor[key] = props.get(key)
        try:
            self._conductor = mi.load_dict(conductor)
        except RuntimeError as e:  # an unknown material, a bad eta or k file
            from mi_envmap.mitsuba.scene import mitsuba_reason
            given = ", ".join(f"{k} {v!r}" for k, v in conductor.items() if k != "type")
            _fail(f"Mitsuba's conductor refused {given or 'its defaults'}: {mitsuba_reason(e)}")
        self._albedo = None
        if self.roughness > 0.0:
            self._albedo = _rough_albedo_table(conductor, self.roughness)
        self._levels = {}
        self._spread = 0.0
        self._eye = None
        self._eye_frame = None
        self._shapes = []  # Mitsuba's parser may give one BSDF to several shapes
        named = (get_enum(PLUGIN, props, "parameterization", tuple(params.PARAMETERIZATIONS))
                 if "parameterization" in props else None)
        found = map_from_properties(PLUGIN, props, params.get(named) if named else None, any_file=True,
                                    required=False)
        for key in ("to_world", "scale"):
            if key in props and found is None:
                _fail(f"'{key}' is for a map of its own; the scene's environment keeps its own")
        scale = get_float(PLUGIN, props, "scale", 1.0, minimum=0.0, why="a negative scale makes negative radiance")
        # its own map's texels (scale applied), exposed as 'data'; None for the scene's map
        texels = None if found is None else found.texels * np.float32(scale)
        self._data = None if found is None else mi.TensorXf(spectra.stored(texels))
        self.env = None if found is None else self._own_map(found.param, texels, np.array(self._data),
                                                            get_transform(PLUGIN, props, "to_world"))
        self._check_map()
        flags = mi.BSDFFlags.DeltaReflection | mi.BSDFFlags.FrontSide
        self.m_components = [flags]
        self.m_flags = flags

    def _own_map(self, param, texels, stored, to_world) -> EnvMap:
        """The BSDF's own map of texels (F, H, W, 3), stored in ``data`` as ``stored``
        (:func:`mi_envmap.maps.spectra.stored`), its lookups differentiable in ``data``."""
        env = EnvMap(param, texels, to_world=to_world, coefficients=stored if mi.is_spectral else None)
        env.attach(self._data)
        return env

    def _check_map(self):
        """Validate the map and build, outside any render, all it will be read through."""
        if self.env is None:
            return
        if self.view_dependent and not self.env.param.follows_viewer:
            _fail(f"view_dependent needs a sphere map (a map of a mirror ball seen by the viewer), "
                  f"not {self.env.param.name}")
        if self.filter == "mipmap":
            self.env.mip_chain()
        for alpha, weight in self._glossy_levels():
            self._level(alpha).upload()
        self.env.upload()

    # ------------------------------------------------------------------ set-up
    def attach(self, scene, shape, sensor, env_map):
        """Called after loading: the camera, the shape, and the default map."""
        if self.env is None:
            if env_map is None:
                _fail("no map given, and the scene's environment is not one of the package's "
                      "*_envmap emitters: give 'filename' or 'source' + 'resolution'")
            self.env = env_map
            self._check_map()
        if self.texgen == "per_vertex":
            if not isinstance(shape, mi.Mesh) or not shape.has_vertex_normals():
                _fail(f"texgen per_vertex needs a triangle mesh with vertex normals; shape "
                      f"{shape.id()!r} is a {shape.class_name()}"
                      + ("" if not isinstance(shape, mi.Mesh) else " without vertex normals"))
        if all(shape is not other for other in self._shapes):
            self._shapes.append(shape)
        if sensor is not None:
            to_world = sensor.world_transform()
            self._eye = mi.Point3f(to_world @ mi.ScalarPoint3f(0.0, 0.0, 0.0))
            # the camera frame: Mitsuba's camera looks down +Z with +Y up; eye space
            # (GL) looks down -Z, so the sphere map's frame is the camera's turned about Y
            turn = mi.ScalarTransform4f().rotate([0, 1, 0], 180)
            self._eye_frame = mi.Transform4f((to_world @ turn).inverse())
            dr.make_opaque(self._eye, self._eye_frame)
            self._spread = pixel_angle(sensor)

    # ------------------------------------------------------------------ radiance
    def radiance(self, si: mi.SurfaceInteraction3f, active: mi.Bool, wavelengths=None) -> mi.Color3f:
        """Reflection-mapped radiance leaving ``si`` towards ``si.wi``: linear RGB, or with
        ``wavelengths`` (``si.wavelengths``) the variant's unpolarized spectrum (spectral: the
        map upsampled as ``envmap`` does, times the conductor's spectral reflectance at
        them; mono: the luminance of the RGB)."""
        if wavelengths is not None and not mi.is_spectral:
            return spectra.from_rgb(self.radiance(si, active))
        spectral = wavelengths
        wi = si.to_world(si.wi)
        n = si.sh_frame.n
        active = active & (mi.Frame3f.cos_theta(si.wi) > 0.0)
        frame = self._eye_frame if self.view_dependent else None
        if self.texgen == "per_vertex":
            lookup = "bilinear" if self.filter == "mipmap" else self.filter

            def per_vertex(mesh, on_mesh):
                reflections, pos = reflection.vertex_reflections(mesh, si.prim_index, self._eye, on_mesh)
                bary = reflection.barycentrics(si.p, *pos)
                return reflection.per_vertex_lookup(self.env, frame, reflections, bary, lookup, on_mesh, spectral)

            value = self._per_shape(si, active, per_vertex)
        else:
            r = reflection.reflect(wi, n)
            if frame is not None:
                r = frame @ r
                value = self._lookup_map_frame(r, si, active, spectral)
            else:
                value = self._lookup(r, si, active, spectral)
        return dr.select(active, self._reflectance(si, active, spectral is not None) * value, 0.0)

    def _per_shape(self, si, active, function):
        """``function(shape, mask)`` evaluated for the shape each lane hit (one pass per shape
        that shares this BSDF)."""
        if len(self._shapes) == 1:
            return function(self._shapes[0], active)
        result = None
        for shape in self._shapes:
            on = active & (si.shape == mi.ShapePtr(shape))
            value = function(shape, on)
            result = value if result is None else dr.select(on, value, result)
        return result

    def _footprint(self, si, active):
        meshes = [s for s in self._shapes if isinstance(s, mi.Mesh)]
        if meshes and len(meshes) == len(self._shapes):
            # only lanes on the mesh: another shape's prim_index may exceed its triangles
            curvature = self._per_shape(si, active, lambda mesh, on: reflection.triangle_curvature(mesh, si.prim_index, on))
        else:
            curvature = _analytic_curvature(si)
        angle = reflection.reflected_cone_angle(mi.Float(self._spread), si.t, curvature)
        return reflection.cone_solid_angle(angle)

    def _lookup(self, r_world, si, active, wavelengths=None):
        if self.roughness > 0.0:
            return self._glossy(r_world)
        footprint = self._footprint(si, active) if self.filter == "mipmap" else None
        return self.env.eval(r_world, self.filter, footprint, wavelengths)

    def _lookup_map_frame(self, r_map, si, active, wavelengths=None):
        footprint = self._footprint(si, active) if self.filter == "mipmap" else None
        return self.env.lookup(r_map, self.filter, footprint, wavelengths)

    def _glossy_levels(self):
        """The prefiltered levels that bracket the roughness, with their blend weights."""
        if self.roughness == 0.0:
            return []
        alphas = reflection.PREFILTER_ALPHAS
        k = min(int(np.searchsorted(alphas, self.roughness, side="right")) - 1, len(alphas) - 2)
        lo, hi = alphas[k], alphas[k + 1]
        t = (self.roughness - lo) / (hi - lo)
        return [(a, w) for a, w in ((lo, 1.0 - t), (hi, t)) if w > 0.0]

    def _glossy(self, r_world):
        value = None
        for alpha, weight in self._glossy_levels():
            term = self._level(alpha).eval(r_world, "bilinear") * weight
            value = term if value is None else value + term
        return value

    def _level(self, alpha):
        if alpha == 0.0:
            return self.env
        if alpha not in self._levels:
            self._levels[alpha] = reflection.prefilter_ggx(self.env, alpha)
        return self._levels[alpha]

    def _reflectance(self, si, active, spectral=False):
        """The conductor's reflectance at ``si``: RGB, or (``spectral``) the spectral
        variant's at ``si.wavelengths``."""
        if self._albedo is None:
            ctx = mi.BSDFContext()
            _, weight = self._conductor.sample(ctx, si, 0.0, mi.Point2f(0.5), active)
            weight = mi.unpolarized_spectrum(weight) if mi.is_polarized else weight
            if spectral:
                return weight
            # mono variants: the conductor's one channel for all three
            return mi.Color3f(weight.x) if mi.is_monochromatic else mi.Color3f(weight)
        # the table runs uniformly in the angle of incidence, denser where E(μ) changes fast
        count = dr.width(self._albedo) // 3
        x = dr.safe_acos(dr.clip(mi.Frame3f.cos_theta(si.wi), 0.0, 1.0)) * ((count - 1) / (0.5 * dr.pi))
        i0 = index_in_range(x, count - 1)
        t = x - mi.Float(i0)
        return dr.lerp(dr.gather(mi.Color3f, self._albedo, i0), dr.gather(mi.Color3f, self._albedo, i0 + 1), t)

    # ------------------------------------------------------------------ BSDF interface
    def sample(self, ctx, si, sample1, sample2, active=True):
        bs = dr.zeros(mi.BSDFSample3f)
        return bs, mi.Spectrum(0.0)

    def eval(self, ctx, si, wo, active=True):
        return mi.Spectrum(0.0)

    def pdf(self, ctx, si, wo, active=True):
        return mi.Float(0.0)

    def eval_pdf(self, ctx, si, wo, active=True):
        return mi.Spectrum(0.0), mi.Float(0.0)

    def traverse(self, callback):
        callback.put("roughness", self.roughness, mi.ParamFlags.NonDifferentiable)
        if self._data is not None:
            callback.put("data", self._data, mi.ParamFlags.Differentiable | mi.ParamFlags.Discontinuous)

    def parameters_changed(self, keys=None):
        if self._data is not None and (not keys or "data" in keys):
            with recorded():
                texels, stored = check_data(PLUGIN, self._data, "parameter 'data'", self.env.param)
            self.env = self._own_map(self.env.param, texels, stored, self.env.to_world)
            self._levels = {}
            self._check_map()

    def to_string(self):
        env = "the scene's environment" if self.env is None else repr(self.env)
        return (f"ReflectMapBSDF[map={env}, filter={self.filter}, texgen={self.texgen}, "
                f"roughness={self.roughness}, view_dependent={self.view_dependent}, "
                f"conductor={self._conductor}]")


def _analytic_curvature(si):
    """Curvature of non-mesh shapes from Mitsuba's own normal derivatives at the hit."""
    ray = mi.Ray3f(si.p + si.to_world(si.wi) * si.t, -si.to_world(si.wi))
    pi = dr.zeros(mi.PreliminaryIntersection3f)
    pi.t = si.t
    pi.prim_index = si.prim_index
    pi.shape = si.shape
    pi.prim_uv = si.uv
    full = si.shape.compute_surface_interaction(ray, pi, mi.RayFlags.All | mi.RayFlags.dNSdUV)
    cu = dr.norm(full.dn_du) * dr.rcp(dr.maximum(dr.norm(full.dp_du), 1e-12))
    cv = dr.norm(full.dn_dv) * dr.rcp(dr.maximum(dr.norm(full.dp_dv), 1e-12))
    return dr.maximum(cu, cv)


def _rough_albedo_table(conductor: dict, alpha: float, angles: int = 64, samples: int = 65536):
    """Directional albedo E(θ) of the rough conductor (GGX, alpha) at θ_i = i / (angles - 1)
    · π/2, by Monte Carlo with Mitsuba's own roughconductor: a flat RGB table (mi.Float)."""
    rough = mi.load_dict({**conductor, "type": "roughconductor", "distribution": "ggx", "alpha": alpha})
    mus = angles
    mu = np.repeat(np.cos(np.linspace(0.0, 0.5 * np.pi, mus)).clip(1e-4, 1.0), samples)
    n = mu.size
    si = dr.zeros(mi.SurfaceInteraction3f, n)
    si.wi = mi.Vector3f(np.sqrt(1 - mu ** 2), np.zeros(n), mu)
    si.sh_frame = mi.Frame3f(mi.Vector3f(0, 0, 1))
    sampler = mi.load_dict({"type": "independent"})
    sampler.seed(0, n)
    _, weight = rough.sample(mi.BSDFContext(), si, sampler.next_1d(), sampler.next_2d())
    w = np.array(weight).reshape(3, mus, samples).mean(axis=2)
    return mi.Float(np.ascontiguousarray(w.T, dtype=np.float32).ravel())


def bsdf_class() -> type:
    """The BSDF class for the active variant (made once per variant)."""
    return plugin_class(ReflectMapImpl, "bsdf", "ReflectMapBSDF")


def is_reflectmap(obj) -> bool:
    """Whether ``obj`` is a ``reflectmap`` BSDF."""
    return is_plugin(obj, ReflectMapImpl)


def mitsuba_plugins():
    """Plugin name -> (kind, class), for ``mi_envmap.register()``."""
    return {PLUGIN: ("bsdf", bsdf_class())}
