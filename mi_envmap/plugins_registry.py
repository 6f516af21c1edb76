"""Registration of the package's Mitsuba plugins under the active variant.

Python plugin classes subclass the classes of the Mitsuba variant that is active
when they are made, so nothing here runs at package import: :func:`register`
imports the plugin module (``mi_envmap.plugins.envmap_emitter``) on first use,
makes the classes for the active variant and registers them with Mitsuba, once
per variant (Mitsuba keeps one plugin table per variant; registering a name twice
would silently replace the first class).

In a source checkout that is not installed, ``mi_envmap.plugins`` (which the wheel
maps to the top-level ``plugins/`` folder) is not importable as such; the folder
is then loaded from the checkout under that name.

Other plugin modules take part by defining, at module level,
``mitsuba_plugins() -> dict[str, tuple[str, callable]]``: registered name ->
(kind, constructor), kind one of ``emitter``, ``bsdf``, ``sensor``, ``texture``,
``shape``, ``integrator``, ``film``, ``sampler``, ``medium``, ``phase``,
``rfilter``, called under the active variant. :func:`register` finds the modules of
``plugins/`` whose source defines that function (it imports no other module), imports
each once per variant (a module imported under another variant is reloaded, so that
module-level classes subclass the active variant's) and registers what it returns.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
import threading
from pathlib import Path

from .errors import SetupError

#: The plugin names :func:`register` registers, in parameterization order.
EMITTER_PLUGINS = ("latlong_envmap", "sphere_envmap", "paraboloid_envmap", "cube_envmap",
                   "octahedral_envmap", "equiarea_envmap")

_registered: set[str] = set()
_lock = threading.Lock()


def plugin_module(name: str = "envmap_emitter"):
    """Import ``mi_envmap.plugins.<name>`` (from the checkout's ``plugins/`` if need be)."""
    full = f"mi_envmap.plugins.{name}"
    try:
        return importlib.import_module(full)
    except ModuleNotFoundError as e:
        if e.name not in ("mi_envmap.plugins", full):
            raise
    folder = Path(__file__).resolve().parent.parent / "plugins"
    if not (folder / f"{name}.py").is_file():
        raise SetupError(f"cannot find the plugin module {full} (no {folder / (name + '.py')}); "
                         "reinstall mi-envmap")
    if "mi_envmap.plugins" not in sys.modules:
        spec = importlib.util.spec_from_file_location(
            "mi_envmap.plugins", folder / "__init__.py", submodule_search_locations=[str(folder)])
        package = importlib.util.module_from_spec(spec)
        sys.modules["mi_envmap.plugins"] = package
        spec.loader.exec_module(package)
    return importlib.import_module(full)


def register(variant: str | None = None) -> tuple[str, ...]:
    """Register the package's plugins with Mitsuba: the emitters (``latlong_envmap`` ...
    ``equiarea_envmap``) and those of every module in ``plugins/`` that defines
    ``mitsuba_plugins()``.

    Parameters
    ----------
    variant : str, optional
        Activate this variant first (see :func:`mi_envmap.set_variant`). Default: the
        active variant, or the package default (``llvm_ad_rgb`` or
        ``MI_ENVMAP_VARIANT``) if none is active.

    Returns
    -------
    tuple of str
        The registered plugin names. Calling it again under the same variant does
        nothing.

    Raises
    ------
    SetupError
        The variant is not a JIT RGB variant (the plugins need ``llvm_*_rgb`` or
        ``cuda_*_rgb``), or the machine cannot run it.
    """
    from . import _runtime
    import mitsuba as mi

    if variant is not None or mi.variant() is None:
        _runtime.set_variant(variant)
    with _lock:
        active = mi.variant()
        if active in _registered:
            return EMITTER_PLUGINS
        module = plugin_module("envmap_emitter")
        classes = module.emitter_classes()
        for name in EMITTER_PLUGINS:
            mi.register_emitter(name, classes[name])
        for name in plugin_modules():
            if name == "envmap_emitter":
                continue
            _register_module(name, active)
        _registered.add(active)
    return EMITTER_PLUGINS


#: plugin module name -> variant it was last imported (or reloaded) under
_imported_under: dict[str, str] = {}
#: names registered by other plugin modules, per variant
_other_plugins: dict[str, tuple[str, ...]] = {}
_KINDS = ("emitter", "bsdf", "sensor", "texture", "shape", "integrator", "film", "sampler",
          "medium", "phase", "rfilter")


def plugin_modules() -> list[str]:
    """Names of the modules in ``plugins/`` that define ``mitsuba_plugins()`` (from their
    source text: nothing is imported), and ``envmap_emitter``."""
    folder = Path(__file__).resolve().parent.parent / "plugins"
    try:
        import mi_envmap.plugins as package
        folders = [Path(p) for p in getattr(package, "__path__", [])] or [folder]
    except ImportError:
        folders = [folder]
    names = {"envmap_emitter"}
    for f in folders:
        for path in sorted(f.glob("*.py")):
            if path.name.startswith("_"):
                continue
            try:
                text = path.read_text(encoding="utf-8")
            except OSError:
                continue
            if "\ndef mitsuba_plugins(" in text:
                names.add(path.stem)
    return sorted(names)


def _register_module(name: str, variant: str) -> tuple[str, ...]:
    import mitsuba as mi
    try:
        module = plugin_module(name)
        if _imported_under.get(name, variant) != variant:
            module = importlib.reload(module)
        _imported_under[name] = variant
        table = module.mitsuba_plugins()
    except SetupError:
        raise
    except Exception as e:
        raise SetupError(f"plugin module mi_envmap.plugins.{name} failed to load under "
                         f"{variant}: {type(e).__name__}: {e}") from e
    done = []
    for plugin, (kind, constructor) in table.items():
        if kind not in _KINDS:
            raise SetupError(f"mi_envmap.plugins.{name}: plugin {plugin!r} has unknown kind "
                             f"{kind!r}; kinds are {', '.join(_KINDS)}")
        getattr(mi, f"register_{kind}")(plugin, constructor)
        done.append(plugin)
    _other_plugins[variant] = _other_plugins.get(variant, ()) + tuple(done)
    return tuple(done)


def registered_plugins(variant: str | None = None) -> tuple[str, ...]:
    """Every plugin name :func:`register` registered under ``variant`` (default: the
    active one): the emitters, then those of the other plugin modules."""
    import mitsuba as mi
    variant = variant or mi.variant()
    if variant not in _registered:
        return ()
    return EMITTER_PLUGINS + _other_plugins.get(variant, ())


def registered_variants() -> frozenset[str]:
    """Variants under which :func:`register` has registered the plugins."""
    return frozenset(_registered)
