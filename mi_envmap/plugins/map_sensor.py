""".. _plugin-map_sensor:

Environment-map sensor (:monosp:`map_sensor`)
----------------------------------------------

.. pluginparameters::

 * - parameterization
   - |string|
   - Any of the package's parameterizations (``mi_envmap.param.PARAMETERIZATIONS``).
     (Default: cube)

 * - resolution
   - |int|
   - Face edge N of the map; the film must be ``faces * W`` x ``H`` of it. (Required)

 * - origin
   - |point|
   - Where the map is captured from (world space). (Default: 0, 0, 0)

 * - to_world
   - |transform|
   - The map's frame (a rotation about ``origin``), as the emitters take it.
     (Default: identity)

 * - film
   - |film|
   - As for any sensor; use a box reconstruction filter so that pixels are texels.
     (Default: hdrfilm)

 * - sampler
   - |sampler|
   - As for any sensor. (Default: independent)

Renders the scene outward from one point straight into the texels of an environment
map: the film is the map's faces side by side (``faces x W`` by ``H`` pixels), and each
film sample becomes a ray from ``origin`` in the direction of the point of the map at the
same place inside that texel (texel bounds as the parameterization defines them). A
pixel converges to the mean radiance over its texel's area in map space (as a perspective
pixel averages over its face area), which differs from the solid-angle mean that
``mi-envmap convert`` bakes only to second order in the texel size. On the disc layouts a
rim texel averages over the part inside the disc (samples outside weigh 0, those inside
the inverse of the part's share) and texels off the disc stay black. ``mi-envmap
capture`` uses it for every parameterization.

.. tabs::

    .. code-tab:: xml

        <sensor type="map_sensor">
            <string name="parameterization" value="cube"/>
            <integer name="resolution" value="64"/>
            <point name="origin" x="0" y="1" z="0"/>
            <film type="hdrfilm">
                <integer name="width" value="384"/>
                <integer name="height" value="64"/>
                <rfilter type="box"/>
            </film>
        </sensor>

    .. code-tab:: python

        import mi_envmap

        mi_envmap.set_variant("llvm_ad_rgb")
        sensor = mi_envmap.load_dict({
            "type": "map_sensor",
            "parameterization": "cube",
            "resolution": 64,
            "origin": [0, 1, 0],
            "film": {"type": "hdrfilm", "width": 384, "height": 64, "rfilter": {"type": "box"}},
        })

Variants: any JIT variant, or a scalar one (through its JIT twin, one call at a time); in
spectral ones the wavelengths are drawn as Mitsuba's own sensors draw them
(``mi.sample_rgb_spectrum``).
"""

from __future__ import annotations

import drjit as dr
import mitsuba as mi
import numpy as np

from mi_envmap.maps import spectra
from mi_envmap import param as params
from mi_envmap.kernels import index_in_range
from mi_envmap.mitsuba.toolkit import PluginImpl, fail, get_enum, get_int, get_point, plugin_class, within

PLUGIN = "map_sensor"


def film_size(param, resolution: int) -> tuple[int, int]:
    """(width, height) of the film that holds the map's faces side by side."""
    faces, h, w = param.shape(resolution)
    return faces * w, h


class MapSensorImpl(PluginImpl):
    """See the module docstring (the class is made by :func:`sensor_class`)."""

    PLUGIN = PLUGIN

    def configure(self, props: mi.Properties):
        name = get_enum(PLUGIN, props, "parameterization", tuple(params.PARAMETERIZATIONS), default=params.DEFAULT)
        self.param = params.get(name)
        self.resolution = get_int(PLUGIN, props, "resolution")
        if self.resolution is None:
            raise fail(PLUGIN, "'resolution' is required")
        with within(PLUGIN):
            self.param.check_resolution(self.resolution)
        want = film_size(self.param, self.resolution)
        size = tuple(int(c) for c in self.film().size())
        if size != want:
            raise fail(PLUGIN, f"the film must be {want[0]} x {want[1]} for {name} at "
                               f"resolution {self.resolution}, got {size[0]} x {size[1]}")
        self.origin = mi.Point3f(*get_point(PLUGIN, props, "origin"))
        self.frame = mi.Transform4f(props.get("to_world", mi.ScalarTransform4f()))
        from mi_envmap.measure.analysis import texel_valid_area
        faces, h, w = self.param.shape(self.resolution)
        ub, vb = self.param.texel_bounds((h, w))
        share = texel_valid_area(self.param, self.resolution)
        self._inv_share = mi.Float(np.where(share > 0, 1.0 / np.maximum(share, 1e-300), 0.0).ravel())
        self._u0, self._du = mi.Float(ub[:-1]), mi.Float(np.diff(ub))
        self._v0, self._dv = mi.Float(vb[:-1]), mi.Float(np.diff(vb))
        self._faces, self._h, self._w = faces, h, w
        dr.make_opaque(self.origin, self.frame)

    def _texel_ray(self, time, film_sample, wavelength_sample, active):
        # film pixel (face * W + col, row) is texel (face, row, col); the position inside
        # the pixel becomes the same relative position inside the texel's uv bounds
        x = film_sample.x * (self._faces * self._w)
        y = film_sample.y * self._h
        px = index_in_range(x, self._faces * self._w)
        row = index_in_range(y, self._h)
        face, col = px // self._w, px % self._w
        uv = mi.Point2f(dr.gather(mi.Float, self._u0, col) + (x - mi.Float(px)) * dr.gather(mi.Float, self._du, col),
                        dr.gather(mi.Float, self._v0, row) + (y - mi.Float(row)) * dr.gather(mi.Float, self._dv, row))
        d = dr.normalize(self.frame @ self.param.map_to_direction(face, uv))
        inv = dr.gather(mi.Float, self._inv_share, (face * self._h + row) * self._w + col, active)
        weight = dr.select(self.param.valid(face, uv), inv, 0.0)
        wavelengths, spectral_weight = spectra.sensor_wavelengths(wavelength_sample, active)
        return mi.Ray3f(self.origin, d, time, wavelengths), spectra.emitted(spectral_weight * weight)

    def sample_ray(self, time, sample1, sample2, sample3, active=True):
        return self._texel_ray(time, sample2, sample1, active)

    def sample_ray_differential(self, time, sample1, sample2, sample3, active=True):
        ray, weight = self._texel_ray(time, sample2, sample1, active)
        return mi.RayDifferential3f(ray), weight

    def sample_wavelengths(self, si, sample, active=True):
        wavelengths, weight = spectra.sensor_wavelengths(sample, active)
        return wavelengths, spectra.emitted(weight)

    def bbox(self):
        return mi.ScalarBoundingBox3f(mi.ScalarPoint3f(dr.ravel(self.origin)[0], dr.ravel(self.origin)[1],
                                                       dr.ravel(self.origin)[2]))

    def traverse(self, callback):
        pass

    def to_string(self):
        return (f"MapSensor[parameterization={self.param.name}, resolution={self.resolution}, "
                f"film={self.film()}]")


def sensor_class() -> type:
    """The sensor class for the active variant (made once per variant)."""
    return plugin_class(MapSensorImpl, "sensor", "MapSensor")


def mitsuba_plugins():
    """Plugin name -> (kind, class), for ``mi_envmap.register()``."""
    return {PLUGIN: ("sensor", sensor_class())}
