""".. _plugin-reflectmap_hook:

The surface emitter behind ``reflectmap`` (:monosp:`reflectmap_hook`)
----------------------------------------------------------------------

.. pluginparameters::

 * - bsdf
   - |bsdf|
   - The shape's ``reflectmap`` BSDF (a reference). (Required)

 * - sampling_weight
   - |float|
   - 0, so that light sampling never picks it; the loader gives 1 only when the hooks
     are the scene's only emitters (Mitsuba refuses a total weight of 0). (Default: 0)

Mitsuba's BSDFs cannot emit light, but classic reflection mapping *returns* a looked-up
radiance instead of tracing the reflection. ``mi_envmap.load_file`` / ``load_dict``
attach this emitter to every shape whose BSDF is a ``reflectmap`` and leave the rest of
the scene as it was. It returns the BSDF's looked-up radiance
(``ReflectMapBSDF.radiance``) wherever a path hits the shape (camera rays and secondary
rays alike), and it is never sampled as a light (sampling weight 0, pdf 0), so the
lighting and noise of other objects do not change. You do not write it in scenes
yourself: the examples show what the loader makes of a shape with a ``reflectmap``.

.. tabs::

    .. code-tab:: xml

        <bsdf type="reflectmap" id="chrome"> ... </bsdf>
        <shape type="sphere">
            <ref id="chrome"/>
            <emitter type="reflectmap_hook">
                <ref name="bsdf" id="chrome"/>
                <float name="sampling_weight" value="0"/>
            </emitter>
        </shape>

    .. code-tab:: python

        import mi_envmap

        mi_envmap.set_variant("llvm_ad_rgb")
        mi_envmap.register()
        import mitsuba as mi

        # what mi_envmap.load_dict makes of a sphere whose BSDF is a reflectmap
        chrome = mi.load_dict({"type": "reflectmap", "source": "builtin:test", "resolution": 64})
        shape = mi.load_dict({
            "type": "sphere",
            "bsdf": chrome,
            "hook": {"type": "reflectmap_hook", "bsdf": chrome, "sampling_weight": 0.0},
        })
"""

from __future__ import annotations

import drjit as dr
import mitsuba as mi

from mi_envmap.maps import spectra
from mi_envmap.mitsuba.toolkit import PluginImpl, fail, plugin_class
from mi_envmap.plugins.reflectmap import is_reflectmap

PLUGIN = "reflectmap_hook"


class ReflectMapHookImpl(PluginImpl):
    """See the module docstring (the class is made by :func:`hook_class`)."""

    PLUGIN = PLUGIN

    def configure(self, props: mi.Properties):
        bsdf = props.get("bsdf") if "bsdf" in props else None
        if not is_reflectmap(bsdf):
            raise fail(PLUGIN, "parameter 'bsdf' must reference a reflectmap BSDF")
        self.bsdf = bsdf
        self.m_flags = mi.EmitterFlags.Surface
        spectra.prepare()  # the D65 texture, now (not inside a traced call)

    def eval(self, si, active=True):
        # the map in the variant's colour model (spectral: upsampled at si.wavelengths, times
        # D65 as envmap's emission), unpolarized
        value = self.bsdf.radiance(si, active, si.wavelengths)
        if mi.is_spectral:
            value = value * spectra.whitepoint(si.wavelengths, active)
        return spectra.emitted(value)

    # never sampled as a light: zero pdf and weight everywhere
    def sample_direction(self, it, sample, active=True):
        return dr.zeros(mi.DirectionSample3f), mi.Spectrum(0.0)

    def pdf_direction(self, it, ds, active=True):
        return mi.Float(0.0)

    def eval_direction(self, it, ds, active=True):
        return mi.Spectrum(0.0)

    def sample_ray(self, time, sample1, sample2, sample3, active=True):
        return dr.zeros(mi.Ray3f), mi.Spectrum(0.0)

    def sample_position(self, time, sample, active=True):
        return dr.zeros(mi.PositionSample3f), mi.Float(0.0)

    def pdf_position(self, ps, active=True):
        return mi.Float(0.0)

    def sample_wavelengths(self, si, sample, active=True):
        return spectra.no_wavelengths(dr.width(sample)), mi.Spectrum(0.0)

    def pdf_wavelengths(self, wavelengths, active=True):
        return mi.Spectrum(0.0)

    def bbox(self):
        return mi.ScalarBoundingBox3f()

    def traverse(self, callback):
        pass

    def to_string(self):
        return f"ReflectMapHook[bsdf={self.bsdf.to_string()}]"


def hook_class() -> type:
    """The emitter class for the active variant (made once per variant)."""
    return plugin_class(ReflectMapHookImpl, "emitter", "ReflectMapHook")


def mitsuba_plugins():
    """Plugin name -> (kind, class), for ``mi_envmap.register()``."""
    return {PLUGIN: ("emitter", hook_class())}
