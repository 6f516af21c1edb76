"""Analytic environment (:monosp:`analytic_envmap`)
================================================

The ground truth of ``mi-envmap compare`` for procedural sources: the radiance is the
source function itself, evaluated exactly in every direction (no texels, no filter),
while directions are importance sampled from an area-filtered lat-long bake of it, as
``latlong_envmap`` samples (the pdf is that bake's; the weight is the exact radiance over
it, so the estimate is unbiased wherever the bake's pdf is positive - everywhere, for the
built-in test environment).

.. list-table::
   :header-rows: 1

   * - Parameter
     - Type
     - Meaning
     - Default
   * - source
     - string
     - A built-in source that is a function of direction: ``builtin:test``
       (``builtin:sunsky`` is Mitsuba's own ``sunsky`` emitter: use that)
     - (required)
   * - resolution
     - integer
     - Rows of the lat-long bake the sampling follows
     - 512
   * - samples
     - integer
     - Area samples per texel along each axis, for that bake
     - 4
   * - scale, to_world
     - float, transform
     - As for the ``*_envmap`` emitters
     - 1, identity

.. code-block:: xml

    <emitter type="analytic_envmap">
        <string name="source" value="builtin:test"/>
    </emitter>
"""

from __future__ import annotations

import drjit as dr
import mitsuba as mi

from mi_envmap.errors import InputError
from mi_envmap.plugins import envmap_emitter

PLUGIN = "analytic_envmap"
DEFAULT_RESOLUTION = 512

_classes: dict[str, type] = {}


def analytic_class() -> type:
    """The plugin class under the active variant (a lat-long emitter whose radiance is exact)."""
    variant = envmap_emitter.check_variant()
    if variant not in _classes:
        base = envmap_emitter.emitter_class("latlong")

        def _configure(self, props):
            from mi_envmap.sources import is_builtin, parse_builtin
            spec = props.get("source", None) if "source" in props else None
            if spec is None or not is_builtin(str(spec)):
                raise InputError(f"{PLUGIN}: 'source' must be a built-in procedural source "
                                 "such as builtin:test")
            source = parse_builtin(str(spec))
            function = getattr(source, "full", source)
            if not callable(function) or isinstance(function, mi.Emitter):
                raise InputError(f"{PLUGIN}: {spec} is not a function of direction; for the sky "
                                 "use Mitsuba's own sunsky emitter")
            if not "resolution" in props:
                props["resolution"] = DEFAULT_RESOLUTION
            base._configure(self, props)
            self._exact = function

        # the source is a function of map-frame directions; to_world turns it
        def _radiance(self, face, uv, active):
            d = self._param.map_to_direction(face, uv)
            return dr.select(active, self._exact(d) * self._scale, 0.0)

        def eval(self, si, active=True):
            d = self._to_map(dr.normalize(-si.wi))
            return dr.select(active, self._exact(d) * self._scale, 0.0)

        _classes[variant] = type("AnalyticEnvMapEmitter", (base,), {
            "PLUGIN": PLUGIN, "_configure": _configure, "_radiance": _radiance, "eval": eval,
            "__module__": __name__, "__doc__": "``analytic_envmap``"})
    return _classes[variant]


def mitsuba_plugins():
    """Plugin name -> (kind, constructor), for ``mi_envmap.register()``."""
    return {PLUGIN: ("emitter", analytic_class())}
