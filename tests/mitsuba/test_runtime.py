"""mi_envmap._runtime: variant selection and the libLLVM >= 16 guarantee.

 1. set_variant: default/env variant, no-op on repeat, unknown names
 2. libLLVM discovery: version from file names, newest >= 16 chosen before drjit loads
 3. a too old libLLVM gives SetupError naming the fix, not a process abort
"""

from __future__ import annotations

import glob
import os
import subprocess
import sys

import mitsuba as mi
import pytest

from mi_envmap import _runtime
from mi_envmap.errors import InputError, MiEnvmapError, SetupError


def run_python(code: str, **env_changes: str | None) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    for k, v in env_changes.items():
        if v is None:
            env.pop(k, None)
        else:
            env[k] = v
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=env, timeout=120, check=False)


# ------------------------------------------------------------- 1. set_variant
def test_01_session_variant_is_active(variant):
    assert mi.variant() == variant
    assert variant == (os.environ.get(_runtime.VARIANT_ENV) or _runtime.DEFAULT_VARIANT)


def test_01_same_variant_again_is_a_no_op(variant, monkeypatch):
    calls = []
    monkeypatch.setattr(mi, "set_variant", lambda *a: calls.append(a))
    assert _runtime.set_variant(variant) == variant
    assert _runtime.set_variant() == variant
    assert calls == []


def test_01_unknown_variant_lists_the_variants():
    with pytest.raises(InputError) as e:
        _runtime.set_variant("llvm_rgb_fast")
    assert "llvm_rgb_fast" in str(e.value) and "llvm_ad_rgb" in str(e.value)
    assert "scalar_rgb" in str(e.value)
    assert isinstance(e.value, MiEnvmapError)


def test_01_llvm_backend_is_new_enough(variant):
    if not variant.startswith("llvm_"):
        pytest.skip("not an llvm variant")
    assert _runtime.llvm_version()[0] >= _runtime.LLVM_MIN_MAJOR


# ------------------------------------------------------------- 2. discovery
@pytest.mark.parametrize("path,major", [
    ("/usr/lib/x86_64-linux-gnu/libLLVM.so.19.1", 19),
    ("/usr/lib/x86_64-linux-gnu/libLLVM-15.so.1", 15),
    ("/usr/lib/x86_64-linux-gnu/libLLVM-14.0.6.so.1", 14),
    ("/usr/lib/x86_64-linux-gnu/libLLVM-19.so", 19),
    ("/usr/lib/llvm-17/lib/libLLVM.so", 17),
    ("/usr/lib/llvm-14/lib/libLLVMCore.a", None),
    ("/usr/lib/x86_64-linux-gnu/libLLVMSupport.so.1", None),
])
def test_02_major_version_from_file_name(path, major):
    assert _runtime._major_from_path(path) == major


def test_02_import_sets_path_to_newest_before_drjit_loads():
    best = _runtime.best_libllvm()
    if best is None:
        pytest.skip("no libLLVM >= 16 on this machine")
    r = run_python("import os, mi_envmap._runtime as r, drjit as dr; "
                   "print(os.environ['DRJIT_LIBLLVM_PATH']); print(dr.detail.llvm_version()[0])",
                   DRJIT_LIBLLVM_PATH=None)
    assert r.returncode == 0, r.stderr
    path, major = r.stdout.split()
    assert path == best.path and int(major) == best.major


def test_02_wins_over_an_old_libllvm_on_ld_library_path():
    # A folder with an old "libLLVM.so": Dr.Jit alone dlopens that one first.
    old = [d for d in sorted(glob.glob("/usr/lib/llvm-*/lib"))
           if os.path.exists(os.path.join(d, "libLLVM.so"))
           and (_runtime._major_from_path(os.path.join(d, "libLLVM.so")) or 99) < 16]
    if _runtime.best_libllvm() is None or not old:
        pytest.skip("needs an old /usr/lib/llvm-N/lib/libLLVM.so and a new libLLVM")
    folder = old[0]
    alone = run_python("import drjit as dr; print(dr.detail.llvm_version()[0])",
                       DRJIT_LIBLLVM_PATH=None, LD_LIBRARY_PATH=folder)
    assert int(alone.stdout.split()[-1]) < 16  # the trap is real
    r = run_python("import mi_envmap._runtime as r; r.set_variant('llvm_ad_rgb'); "
                   "print(r.llvm_version()[0])", DRJIT_LIBLLVM_PATH=None,
                   LD_LIBRARY_PATH=folder)
    assert r.returncode == 0, r.stderr
    assert int(r.stdout.split()[-1]) >= 16


# ------------------------------------------------------------- 3. old libLLVM
def test_03_old_libllvm_gives_setup_error_with_the_fix():
    old = [lib for lib in _runtime.find_libllvm() if lib.major < 16]
    if not old:
        pytest.skip("no libLLVM < 16 on this machine to try")
    code = ("import mi_envmap._runtime as r\n"
            "from mi_envmap.errors import SetupError\n"
            "try:\n    r.set_variant('llvm_ad_rgb')\n"
            "except SetupError as e:\n    print('SETUP', e)\n")
    r = run_python(code, DRJIT_LIBLLVM_PATH=old[0].path)
    assert r.returncode == 0, r.stderr  # no abort
    assert r.stdout.startswith("SETUP")
    assert ">= 16" in r.stdout and "DRJIT_LIBLLVM_PATH" in r.stdout
    assert len(r.stdout.strip().splitlines()) == 1


def test_03_unloadable_path_gives_setup_error():
    r = run_python("import mi_envmap._runtime as r\n"
                   "try:\n    r.set_variant('llvm_ad_rgb')\n"
                   "except Exception as e:\n    print(type(e).__name__, e)\n",
                   DRJIT_LIBLLVM_PATH="/nonexistent/libLLVM-99.so")
    assert r.stdout.startswith("SetupError"), r.stdout + r.stderr
    assert "/nonexistent/libLLVM-99.so" in r.stdout


def test_03_setup_error_is_a_mi_envmap_error():
    assert issubclass(SetupError, MiEnvmapError) and issubclass(InputError, MiEnvmapError)
