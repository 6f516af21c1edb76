"""mi-envmap: environment maps in the classic parameterizations as Mitsuba 3 plugins,
and what each parameterization costs in error and aliasing.

Import this package before ``mitsuba`` or ``drjit``: its first import picks a libLLVM
>= 16 for Dr.Jit's LLVM backend (see :mod:`mi_envmap._runtime`). Then choose a variant
with :func:`set_variant` (default ``llvm_ad_rgb``, or ``MI_ENVMAP_VARIANT``).
"""

from __future__ import annotations

from importlib import metadata

from . import _runtime  # first: it must run before drjit loads a libLLVM
from ._runtime import set_variant
from .errors import InputError, MiEnvmapError, SetupError

try:  # pyproject.toml holds the one literal; an installed package's metadata carries it
    __version__ = metadata.version("mi-envmap")
except metadata.PackageNotFoundError:  # a source checkout that is not installed
    __version__ = "0+unknown"

#: Names resolved on first use, so that importing the package needs no variant.
_LAZY = {
    "EnvMap": ("maps.envmap", "EnvMap"),
    "bake": ("maps.envmap", "bake"),
    "PARAMETERIZATIONS": ("param", "PARAMETERIZATIONS"),
    "load_source": ("maps.envmap", "load_source"),
    "register": ("mitsuba.registry", "register"),
    "load_file": ("mitsuba.scene", "load_file"),
    "load_dict": ("mitsuba.scene", "load_dict"),
    "load_string": ("mitsuba.scene", "load_string"),
}


def __getattr__(name):
    if name in _LAZY:
        import importlib
        module, attr = _LAZY[name]
        return getattr(importlib.import_module(f".{module}", __name__), attr)
    raise AttributeError(f"module 'mi_envmap' has no attribute {name!r}")


__all__ = ["set_variant", "InputError", "MiEnvmapError", "SetupError", *_LAZY]
