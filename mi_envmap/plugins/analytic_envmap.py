""".. _plugin-analytic_envmap:

Analytic environment (:monosp:`analytic_envmap`)
-------------------------------------------------

.. pluginparameters::

 * - source
   - |string|
   - A built-in source that is a function of direction: ``builtin:test``
     (``builtin:sunsky`` is Mitsuba's own ``sunsky`` emitter: use that). (Required)

 * - resolution
   - |int|
   - Face edge N of the bake the sampling follows (lat-long: N rows). (Default: 512)

 * - samples
   - |int|
   - Area samples per texel along each axis, for that bake. (Default: 4)

 * - scale
   - |float|
   - Factor on the radiance, as for the ``*_envmap`` emitters. (Default: 1)

 * - to_world
   - |transform|
   - Map frame to world frame, as for the ``*_envmap`` emitters. (Default: identity)

The ground truth of ``mi-envmap compare`` for procedural sources: the radiance is the
source function itself, evaluated exactly in every direction (no texels, no filter),
while directions are importance sampled from an area-filtered bake of it into the
parameterization that is Mitsuba's own ``envmap`` (lat-long), as that map's emitter samples
(the pdf is that bake's; the weight is the exact radiance over it, so the estimate is
unbiased wherever the bake's pdf is positive - everywhere, for the built-in test
environment).

A vector that names no direction (zero, NaN, infinite) has radiance 0, as for the
``*_envmap`` emitters.

Variants: every JIT variant and the scalar ones (through their JIT twin). In spectral
variants the source's RGB in each direction is upsampled as envmap upsamples a texel of
that colour, times D65: Mitsuba's model coefficients looked up bilinearly in a table of
Mitsuba's own (``spectra.upsampling_table``, 129² colours per largest channel; within 0.06 %
of the mean of the spectrum for 99 % of random colours, 1 % at worst, next to saturated ones).

.. tabs::

    .. code-tab:: xml

        <emitter type="analytic_envmap">
            <string name="source" value="builtin:test"/>
        </emitter>

    .. code-tab:: python

        import mi_envmap

        mi_envmap.set_variant("llvm_ad_rgb")
        emitter = mi_envmap.load_dict({"type": "analytic_envmap", "source": "builtin:test"})
"""

from __future__ import annotations

import drjit as dr
import mitsuba as mi

from mi_envmap import param as params
from mi_envmap.maps import spectra
from mi_envmap.errors import InputError
from mi_envmap.kernels import is_direction
from mi_envmap.mitsuba.toolkit import get_string, plugin_class
from mi_envmap.plugins.envmap_emitter import EnvMapEmitterImpl

PLUGIN = "analytic_envmap"
DEFAULT_RESOLUTION = 512


class AnalyticEnvMapImpl(EnvMapEmitterImpl):
    """An environment emitter whose radiance is the source function itself; sampling and
    everything else are those of the emitter it is built on."""

    PLUGIN = PLUGIN
    #: the texels only steer the sampling: the radiance does not depend on them
    DATA_FLAGS = mi.ParamFlags.NonDifferentiable

    def configure(self, props):
        from mi_envmap.maps.sources import is_builtin, parse_builtin
        spec = get_string(PLUGIN, props, "source", what="a built-in source such as builtin:test")
        if spec is None or not is_builtin(spec):
            raise InputError(f"{PLUGIN}: 'source' must be a built-in procedural source such as builtin:test")
        source = parse_builtin(spec)
        function = getattr(source, "full", source)
        if not callable(function) or isinstance(function, mi.Emitter):
            raise InputError(f"{PLUGIN}: {spec} is not a function of direction; for the sky "
                             "use Mitsuba's own sunsky emitter")
        if "resolution" not in props:
            props["resolution"] = DEFAULT_RESOLUTION
        EnvMapEmitterImpl.configure(self, props)
        self._exact = function
        # spectral variants: Mitsuba's upsampling of any colour, looked up per lane
        self._table = spectra.upsampling_table() if mi.is_spectral else None

    # the source is a function of map-frame directions; to_world turns it
    def radiance(self, face, uv, active, wavelengths):
        d = self.param.map_to_direction(face, uv)
        return self._exact_radiance(d, active, wavelengths)

    def eval(self, si, active=True):
        d = self.to_map(dr.normalize(-si.wi))
        active = active & is_direction(d)
        value = self._exact_radiance(d, active, si.wavelengths)
        if mi.is_spectral:
            value = value * spectra.whitepoint(si.wavelengths, active)
        return spectra.emitted(value)

    def _exact_radiance(self, d, active, wavelengths):
        rgb = dr.select(active, self._exact(d) * self.scale, 0.0)
        if wavelengths is None:
            return rgb
        if mi.is_spectral:
            return spectra.upsampled_rgb(self._table, dr.maximum(rgb, 0.0), wavelengths)
        return spectra.from_rgb(rgb)


def analytic_class() -> type:
    """The plugin class under the active variant (built on the emitter of Mitsuba's own
    ``envmap`` map, whose radiance it makes exact)."""
    base = next(p for p in params.PARAMETERIZATIONS.values() if p.mitsuba_envmap)
    return plugin_class(AnalyticEnvMapImpl, "emitter", "AnalyticEnvMapEmitter", PARAM=base.name,
                        __doc__=f"``{PLUGIN}``")


def mitsuba_plugins():
    """Plugin name -> (kind, class), for ``mi_envmap.register()``."""
    return {PLUGIN: ("emitter", analytic_class())}
