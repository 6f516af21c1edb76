"""Registration of the package's Mitsuba plugins under the active variant.

:data:`PLUGIN_MODULES` lists the plugin modules of ``mi_envmap.plugins``; each exports one function, ``mitsuba_plugins() -> dict[str,
tuple[str, type]]``: registered name -> (kind, class), kind one of ``emitter``, ``bsdf``,
``sensor``, ``texture``, ``shape``, ``integrator``, ``film``, ``sampler``, ``medium``,
``phase``, ``rfilter``, the classes made for the active variant (see
:func:`mi_envmap.mitsuba.toolkit.plugin_class`). :func:`register` calls each once per
variant (Mitsuba keeps one plugin table per variant; registering a name twice would
silently replace the first class). The emitters, ``<name>_envmap``, are one per
parameterization of :data:`mi_envmap.param.PARAMETERIZATIONS`.

Nothing here runs at package import.
"""

from __future__ import annotations

import importlib
import threading

from .. import param as params
from ..errors import SetupError

#: The plugin modules, in registration order.
PLUGIN_MODULES = ("envmap_emitter", "analytic_envmap", "cubemap_texture", "polycube_texture", "reflectmap",
                  "reflectmap_hook", "map_sensor")
#: The emitter plugins, one per parameterization, in registry order.
EMITTER_PLUGINS = tuple(p.plugin_name for p in params.PARAMETERIZATIONS.values())
_KINDS = ("emitter", "bsdf", "sensor", "texture", "shape", "integrator", "film", "sampler",
          "medium", "phase", "rfilter")

#: variant -> every plugin name registered under it, in registration order
_registered: dict[str, tuple[str, ...]] = {}
_lock = threading.Lock()


def plugin_module(name: str = "envmap_emitter"):
    """The plugin module ``mi_envmap.plugins.<name>`` (imported on first use, under the
    active variant)."""
    return importlib.import_module(f"mi_envmap.plugins.{name}")


def register(variant: str | None = None) -> tuple[str, ...]:
    """Register the package's plugins with Mitsuba: those of every module of
    :data:`PLUGIN_MODULES`.

    Parameters
    ----------
    variant : str, optional
        Activate this variant first (see :func:`mi_envmap.set_variant`). Default: the
        active variant, or the package default (``llvm_ad_rgb`` or
        ``MI_ENVMAP_VARIANT``) if none is active.

    Returns
    -------
    tuple of str
        The emitter plugins (:data:`EMITTER_PLUGINS`). Calling it again under the same
        variant does nothing.

    Raises
    ------
    SetupError
        The variant is not a JIT variant (the plugins need an ``llvm_*`` or ``cuda_*``
        one: RGB, mono, spectral, polarized or not), the machine cannot run it, or a
        plugin module fails to load.
    """
    from .. import _runtime
    from .toolkit import check_variant
    import mitsuba as mi

    if variant is not None or mi.variant() is None:
        _runtime.set_variant(variant, plugins_only=True)
    with _lock:
        active = check_variant()
        if active not in _registered:
            done = []
            for name in PLUGIN_MODULES:
                done += _register_module(name, active)
            _registered[active] = tuple(done)
    return EMITTER_PLUGINS


def _register_module(name: str, variant: str) -> list[str]:
    """Register what ``mi_envmap.plugins.<name>.mitsuba_plugins()`` returns."""
    import mitsuba as mi
    try:
        table = plugin_module(name).mitsuba_plugins()
    except SetupError:
        raise
    except Exception as e:
        raise SetupError(f"plugin module mi_envmap.plugins.{name} failed to load under "
                         f"{variant}: {type(e).__name__}: {e}") from e
    for plugin, (kind, cls) in table.items():
        if kind not in _KINDS:
            raise SetupError(f"mi_envmap.plugins.{name}: plugin {plugin!r} has unknown kind "
                             f"{kind!r}; kinds are {', '.join(_KINDS)}")
        getattr(mi, f"register_{kind}")(plugin, cls)
    return list(table)


def registered_plugins(variant: str | None = None) -> tuple[str, ...]:
    """Every plugin name :func:`register` registered under ``variant`` (default: the
    active one): the emitters first."""
    import mitsuba as mi
    return _registered.get(variant or mi.variant(), ())


def registered_variants() -> frozenset[str]:
    """Variants under which :func:`register` has registered the plugins."""
    return frozenset(_registered)
