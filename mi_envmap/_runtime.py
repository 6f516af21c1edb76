"""Mitsuba variant selection and the libLLVM check behind the ``llvm_*`` variants.

Why this module exists
----------------------
Mitsuba's ``llvm_*`` variants JIT-compile through Dr.Jit's LLVM backend, which loads
a system ``libLLVM`` at run time. With libLLVM 14 or 15 (what Debian 12 ships by
default) the first render aborts the whole process with
``LLVM ERROR: Cannot select ... fminimum``; libLLVM >= 16 works.

Dr.Jit loads libLLVM **when ``drjit`` is imported** (``import mitsuba`` imports it),
not when a variant is set: setting ``DRJIT_LIBLLVM_PATH`` after that import has no
effect (checked with Dr.Jit 1.5.0). Its own search is, in order: a libLLVM already
loaded into the process; ``DRJIT_LIBLLVM_PATH`` (if set and unloadable: no LLVM at
all, no fallback); ``dlopen("libLLVM.so")`` (the loader's path, ``LD_LIBRARY_PATH``
included, so ``/usr/lib/llvm-14/lib`` there means LLVM 14); then the newest match of
``/usr/lib/<multiarch>/libLLVM*.so.*``.

So this module, **when it is imported** and before ``drjit`` is, looks for the
newest libLLVM >= 16 in the usual places and sets ``DRJIT_LIBLLVM_PATH`` to it (only
if the variable is unset). Import ``mi_envmap`` (whose ``__init__`` imports this
module first) before ``drjit`` or ``mitsuba``. :func:`set_variant` then checks the
version Dr.Jit really loaded and raises :class:`~mi_envmap.errors.SetupError` with
the fix if it is too old.

``python -m mi_envmap._runtime [--check] [VARIANT]`` prints what was found and
loaded; ``--check`` also compiles and runs a small kernel (``scripts/ensure-llvm.sh``
uses it).
"""

from __future__ import annotations

import glob
import os
import platform
import re
import subprocess
import sys
from dataclasses import dataclass

from .errors import InputError, SetupError

__all__ = [
    "LLVM_MIN_MAJOR",
    "DEFAULT_VARIANT",
    "VARIANT_ENV",
    "LIBLLVM_ENV",
    "LibLLVM",
    "find_libllvm",
    "best_libllvm",
    "configure_libllvm",
    "loaded_libllvm",
    "llvm_version",
    "check_llvm",
    "set_variant",
    "is_package_variant",
    "is_plugin_variant",
    "PACKAGE_VARIANTS",
    "PLUGIN_VARIANTS",
    "SCALAR_TWINS",
    "describe",
]

#: Oldest libLLVM major version that the llvm_* variants run with.
LLVM_MIN_MAJOR = 16
#: Variant used when neither an argument nor ``MI_ENVMAP_VARIANT`` names one.
DEFAULT_VARIANT = "llvm_ad_rgb"
#: Environment variable that picks the variant.
VARIANT_ENV = "MI_ENVMAP_VARIANT"
#: Environment variable through which Dr.Jit is told which libLLVM to load.
LIBLLVM_ENV = "DRJIT_LIBLLVM_PATH"

#: How to fix a missing or too old libLLVM, for messages.
LLVM_FIX = (
    "install Debian's libllvm19 (as root: apt-get install -y libllvm19; `make venv` "
    f"does it), or set {LIBLLVM_ENV} to a libLLVM >= {LLVM_MIN_MAJOR} before Python starts"
)

# libLLVM-19.so, libLLVM-14.0.6.so.1, libLLVM.so.19.1, libLLVM.so (but not libLLVMCore.a)
_LIB_RE = re.compile(r"^libLLVM(?:-(\d+)(?:\.\d+)*)?\.so(?:\.(\d+)(?:\.\d+)*)?$")
_DIR_RE = re.compile(r"/llvm-(\d+)(?:\.\d+)*/")

#: Set by :func:`configure_libllvm` when it chose the library itself.
_configured_by_us: str | None = None


@dataclass(frozen=True)
class LibLLVM:
    """A libLLVM shared library on disk: its real path and major version."""

    path: str
    major: int


def _major_from_path(path: str) -> int | None:
    """Major version told by a libLLVM file name (or by its ``llvm-N`` folder)."""
    m = _LIB_RE.match(os.path.basename(path))
    if not m:
        return None
    if m.group(1):
        return int(m.group(1))
    if m.group(2):
        return int(m.group(2))
    d = _DIR_RE.search(path)
    return int(d.group(1)) if d else None


def _ldconfig_paths() -> list[str]:
    """libLLVM entries of the dynamic loader's cache (``ldconfig -p``)."""
    for exe in ("ldconfig", "/sbin/ldconfig", "/usr/sbin/ldconfig"):
        try:
            out = subprocess.run([exe, "-p"], capture_output=True, text=True,
                                 timeout=10, check=False).stdout
        except (OSError, subprocess.SubprocessError):
            continue
        return [line.split("=>", 1)[1].strip() for line in out.splitlines()
                if "libLLVM" in line and "=>" in line]
    return []


def _search_dirs() -> list[str]:
    machine = platform.machine() or "x86_64"
    dirs = [d for d in os.environ.get("LD_LIBRARY_PATH", "").split(os.pathsep) if d]
    dirs += [f"/usr/lib/{machine}-linux-gnu", f"/lib/{machine}-linux-gnu",
             "/usr/lib64", "/usr/lib", "/usr/local/lib"]
    dirs += sorted(glob.glob("/usr/lib/llvm-*/lib")) + sorted(glob.glob("/usr/lib64/llvm*/lib*"))
    return dirs


def find_libllvm() -> list[LibLLVM]:
    """All libLLVM shared libraries found in the usual places, newest first.

    Looks at ``ldconfig -p``, ``LD_LIBRARY_PATH``, ``/usr/lib/<arch>-linux-gnu``,
    ``/usr/lib64``, ``/usr/local/lib`` and ``/usr/lib/llvm-*/lib``. Links to the same
    file count once (listed by their real path). Files whose name does not tell the
    version are left out.

    Returns
    -------
    list of LibLLVM
        Sorted by major version, highest first; empty if none is found.
    """
    seen: dict[str, int] = {}
    paths = _ldconfig_paths()
    for d in _search_dirs():
        paths += glob.glob(os.path.join(d, "libLLVM*.so*"))
    for p in paths:
        if not os.path.isfile(p):
            continue
        major = _major_from_path(p)
        real = os.path.realpath(p)
        major = major if major is not None else _major_from_path(real)
        if major is None:
            continue
        seen[real] = max(major, seen.get(real, -1))
    return sorted((LibLLVM(p, v) for p, v in seen.items()),
                  key=lambda lib: (lib.major, lib.path), reverse=True)


def best_libllvm(min_major: int = LLVM_MIN_MAJOR) -> LibLLVM | None:
    """The newest libLLVM found whose major version is at least ``min_major``, or None."""
    libs = [lib for lib in find_libllvm() if lib.major >= min_major]
    return libs[0] if libs else None


def configure_libllvm() -> str | None:
    """Point Dr.Jit at the newest libLLVM >= 16, if that can still take effect.

    Sets ``DRJIT_LIBLLVM_PATH`` only when it is unset (or empty) and ``drjit`` has
    not been imported yet (Dr.Jit reads it once, at import). Called when this
    module is imported; calling it again is harmless.

    Returns
    -------
    str or None
        The value of ``DRJIT_LIBLLVM_PATH`` now in force (None if unset).
    """
    global _configured_by_us
    current = os.environ.get(LIBLLVM_ENV) or None
    if current is None and "drjit" not in sys.modules:
        best = best_libllvm()
        if best is not None:
            os.environ[LIBLLVM_ENV] = best.path
            _configured_by_us = current = best.path
    return current


def loaded_libllvm() -> str | None:
    """Path of the libLLVM mapped into this process (Linux ``/proc/self/maps``), or None."""
    try:
        with open("/proc/self/maps", encoding="utf-8", errors="replace") as f:
            for line in f:
                path = line.rstrip("\n").split(maxsplit=5)[-1]
                if "/libLLVM" in path and ".so" in path:
                    return path
    except OSError:
        pass
    return None


def llvm_version() -> tuple[int, int, int]:
    """Version of the libLLVM that Dr.Jit loaded; ``(-1, -1, -1)`` if it loaded none.

    Imports ``drjit`` (which loads libLLVM) if that has not happened yet.
    """
    configure_libllvm()
    import drjit as dr

    return tuple(int(x) for x in dr.detail.llvm_version())


def _llvm_fix() -> str:
    """The one fix to propose, given what is on disk and what is set."""
    best = best_libllvm()
    env = os.environ.get(LIBLLVM_ENV)
    if best is None:
        return LLVM_FIX
    if env and os.path.realpath(env) != best.path:
        return f"set {LIBLLVM_ENV}={best.path} (it is {env!r} now) or unset it"
    return (f"export {LIBLLVM_ENV}={best.path} before starting Python, or import "
            "mi_envmap before drjit/mitsuba so that it can set it")


def check_llvm() -> tuple[int, int, int]:
    """Raise SetupError unless Dr.Jit runs on a libLLVM >= 16; return its version."""
    version = llvm_version()
    if version[0] < 0:
        env = os.environ.get(LIBLLVM_ENV)
        where = f" ({LIBLLVM_ENV}={env!r} could not be loaded)" if env else ""
        raise SetupError(f"Dr.Jit's LLVM backend found no libLLVM{where}; {_llvm_fix()}.")
    if version[0] < LLVM_MIN_MAJOR:
        path = loaded_libllvm() or "an unknown path"
        raise SetupError(
            f"Dr.Jit loaded libLLVM {'.'.join(map(str, version))} from {path}, but the "
            f"llvm_* variants need libLLVM >= {LLVM_MIN_MAJOR} (older ones abort with "
            f"'LLVM ERROR: Cannot select ... fminimum'); {_llvm_fix()}.")
    return version


#: The variants the package's commands run in, for messages (its arrays are Dr.Jit's JIT
#: arrays, its measures RGB).
PACKAGE_VARIANTS = "JIT RGB variant (llvm_ad_rgb, llvm_rgb, cuda_ad_rgb, cuda_rgb)"
#: The variants the plugins run in, for messages.
PLUGIN_VARIANTS = ("JIT variant (llvm_* or cuda_*: rgb, mono, spectral, polarized) or a scalar variant "
                   "whose llvm_ad_* twin of the same colour model this Mitsuba build has")
#: Scalar variant -> the JIT variant that runs the plugins' code for it (same colour model).
SCALAR_TWINS = {f"scalar_{mode}": f"llvm_ad_{mode}" for mode in
                ("rgb", "mono", "spectral", "rgb_polarized", "mono_polarized", "spectral_polarized")}


def is_package_variant(name: str) -> bool:
    """Whether mi_envmap's commands run in the Mitsuba variant ``name``: a JIT (llvm or
    cuda) RGB variant, not polarized (their measures work on whole arrays of RGB; only the
    plugins run in scalar variants, through their JIT twins)."""
    return name.split("_")[0] in ("llvm", "cuda") and name.endswith("_rgb")


def is_plugin_variant(name: str) -> bool:
    """Whether the package's Mitsuba plugins run in the variant ``name``: a JIT (llvm or
    cuda) variant, RGB, monochrome or spectral, polarized or not, or a scalar one whose
    twin (:data:`SCALAR_TWINS`) this Mitsuba build has (the plugins then run their JIT code
    there, one call at a time: ``mi_envmap.mitsuba.twin``)."""
    if name in SCALAR_TWINS:
        import mitsuba as mi
        return SCALAR_TWINS[name] in mi.variants()
    return name.split("_")[0] in ("llvm", "cuda")


def set_variant(name: str | None = None, plugins_only: bool = False) -> str:
    """Activate a Mitsuba variant, checking first that this machine can run it.

    Parameters
    ----------
    name : str, optional
        A variant of this Mitsuba build (``mi.variants()``). Default: the
        environment variable ``MI_ENVMAP_VARIANT``, else ``'llvm_ad_rgb'``.
    plugins_only : bool
        Whether only the plugins will run (:func:`is_plugin_variant`: any JIT variant)
        rather than the package's commands (:func:`is_package_variant`).

    Returns
    -------
    str
        The variant now active. Asking for the active variant again does nothing.

    Raises
    ------
    InputError
        The name is not a variant of this Mitsuba build (the message lists them), or
        not one the package (or with ``plugins_only`` its plugins) runs in.
    SetupError
        An ``llvm_*`` variant without libLLVM >= 16, or a ``cuda_*`` variant
        without a CUDA device; the message names the fix.
    """
    name = (name or os.environ.get(VARIANT_ENV, "") or DEFAULT_VARIANT).strip()
    configure_libllvm()
    import mitsuba as mi

    if mi.variant() == name:
        return name
    if name not in mi.variants():
        raise InputError(f"unknown Mitsuba variant {name!r}; this Mitsuba build has: "
                         f"{', '.join(mi.variants())}")
    if not (is_plugin_variant(name) if plugins_only else is_package_variant(name)):
        needs = f"mi_envmap's plugins need a {PLUGIN_VARIANTS}" if plugins_only else \
            f"mi_envmap needs a {PACKAGE_VARIANTS}"
        raise InputError(f"Mitsuba variant {name!r}: {needs}")
    if name.startswith("llvm_") or (plugins_only and name in SCALAR_TWINS):
        check_llvm()
    elif name.startswith("cuda_"):
        import drjit as dr

        if not dr.has_backend(dr.JitBackend.CUDA):
            raise SetupError(
                f"variant {name!r} needs an NVIDIA GPU and its driver, and Dr.Jit found "
                f"no CUDA device; use llvm_ad_rgb (--variant or {VARIANT_ENV}).")
    try:
        mi.set_variant(name)
    except ImportError as e:  # backend failed to initialise
        raise SetupError(f"cannot activate Mitsuba variant {name!r}: {e}") from e
    return name


def describe() -> str:
    """Several lines on the libLLVM situation: found, configured, loaded."""
    lines = ["libLLVM found: " + (", ".join(f"{lib.major} ({lib.path})" for lib in find_libllvm())
                                  or "none")]
    env = os.environ.get(LIBLLVM_ENV)
    how = "set by mi_envmap" if env and env == _configured_by_us else "set by the environment"
    lines.append(f"{LIBLLVM_ENV}: {env} ({how})" if env else f"{LIBLLVM_ENV}: unset")
    version = llvm_version()
    if version[0] < 0:
        lines.append("Dr.Jit loaded: no libLLVM")
    else:
        lines.append(f"Dr.Jit loaded: libLLVM {'.'.join(map(str, version))} "
                     f"({loaded_libllvm() or 'path unknown'})")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """``python -m mi_envmap._runtime [--check] [VARIANT]``: report; 0 if usable."""
    args = list(sys.argv[1:] if argv is None else argv)
    run_kernel = "--check" in args
    names = [a for a in args if not a.startswith("-")]
    print(describe())
    try:
        variant = set_variant(names[0] if names else None)
    except (SetupError, InputError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    print(f"variant: {variant}")
    if run_kernel:
        import drjit as dr
        import mitsuba as mi

        # min/max are what LLVM < 16 cannot compile (the 'fminimum' abort)
        x = dr.arange(mi.Float, 16) - 4.0
        y = dr.maximum(dr.minimum(x, 8.0), 0.0) * 0.5
        total = float(dr.sum(y)[0])
        if abs(total - 30.0) > 1e-5:
            print(f"error: kernel check gave {total}, expected 30", file=sys.stderr)
            return 1
        print("kernel check: ok")
    return 0


if __name__ != "__main__":
    configure_libllvm()

if __name__ == "__main__":
    # Run the package's instance of this module, not a second copy named __main__.
    from mi_envmap import _runtime as _rt

    sys.exit(_rt.main())
