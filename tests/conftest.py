"""Shared test set-up: one Mitsuba variant for the session, the ``variants_all`` fixture that
runs a test in every variant (restoring the session's after), and Dr.Jit's debug mode.

The variant is set here, at import, before any test module imports mitsuba or
defines a plugin class (a class made under one variant is a TypeError under
another). ``MI_ENVMAP_VARIANT`` picks it (default ``llvm_ad_rgb``);
``mi_envmap._runtime`` makes sure Dr.Jit runs on a libLLVM >= 16 first.

Debug mode (``MI_ENVMAP_JIT_DEBUG=1``, ``make test-jit-debug``): Dr.Jit's
``JitFlag.Debug`` is on for the session, so that every gather, scatter and
``dr.switch`` index is checked in the kernel (an out-of-range lane is masked: it reads
0 and writes nothing) and reported through Dr.Jit's log. Every report fails the test
during which its kernel ran, with the report's text: ``drjit.gather(): out-of-bounds
read from position 7 in an array of size 3. (envmap.py:137)``. The label is the
Python line last run when the operation was recorded: ours for our own gathers, but
also for operations that Mitsuba's C++ records after calling back into a plugin.

Packet operations are off in this mode: Dr.Jit 1.5's check of a packet scatter-reduce
compares the index of its per-thread copy of the target (``ReduceMode.Expand``, which
the LLVM backend picks for small targets such as a film) with the size of one copy,
so it reports - and drops - every write from a worker thread but the first: a film
of stock plugins only is reported (``scatter_reduce(): out-of-bounds packet write to
position 32764 in an array of size 16384``) and renders darker, by a share that depends
on how the kernel was split among threads (tests/test_jit_debug.py shows both). Plain
scatters check the true index, so with packets off nothing is let through unchecked
and nothing needs to be excused.
"""

from __future__ import annotations

import ctypes
import os
import sys

import pytest

from mi_envmap import _runtime

VARIANT = _runtime.set_variant()

# tests/test_jit_debug.py runs pytest sessions of its own
pytest_plugins = ("pytester",)

#: Environment variable that turns the debug mode on ("1").
JIT_DEBUG_ENV = "MI_ENVMAP_JIT_DEBUG"
JIT_DEBUG = os.environ.get(JIT_DEBUG_ENV, "") == "1"

# Dr.Jit 1.5 keeps its log callback in its C++ API only (no Python binding).
_SET_LOG_CALLBACK = "_Z26jit_set_log_level_callback8LogLevelPFvS_PKcE"
_LOG_CALLBACK = ctypes.CFUNCTYPE(None, ctypes.c_int, ctypes.c_char_p)


class JitLog:
    """Dr.Jit's warnings (its debug reports among them), collected as they are logged.

    The callback runs on the thread that evaluates the kernel, with Dr.Jit's lock held:
    it only appends, and echoes to stderr (which Dr.Jit no longer writes to once a
    callback is set)."""

    def __init__(self):
        self.messages: list[str] = []  # every one, in order
        self._taken = 0  # how many of them take() returned
        self._callback = _LOG_CALLBACK(self._log)  # kept alive: Dr.Jit holds the pointer
        self._installed = False

    def _log(self, level: int, message: bytes) -> None:
        text = message.decode("utf-8", "replace")
        self.messages.append(text)
        print(text, file=sys.stderr)

    def install(self) -> None:
        """Route Dr.Jit's log (warnings and worse) here; once per process."""
        if self._installed:
            return
        import drjit as dr
        core = ctypes.CDLL(os.path.join(os.path.dirname(dr.__file__), "libdrjit-core.so"))
        set_callback = getattr(core, _SET_LOG_CALLBACK)
        set_callback.argtypes = [ctypes.c_int, _LOG_CALLBACK]
        set_callback.restype = None
        set_callback(dr.LogLevel.Warn.value, self._callback)
        self._installed = True

    def take(self) -> list[str]:
        """The messages logged since the last call."""
        start, self._taken = self._taken, len(self.messages)
        return self.messages[start:]


JIT_LOG = JitLog()


def pytest_configure(config):
    if JIT_DEBUG:
        import drjit as dr
        JIT_LOG.install()
        dr.set_flag(dr.JitFlag.Debug, True)
        dr.set_flag(dr.JitFlag.PacketOps, False)  # see the module docstring


def pytest_report_header(config):
    if JIT_DEBUG:
        return f"{JIT_DEBUG_ENV}=1: Dr.Jit debug mode, every bounds report fails its test"


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    """In debug mode, a phase (setup, call, teardown) during which Dr.Jit reported
    anything fails, with the reports as its message."""
    outcome = yield
    if not JIT_DEBUG:
        return
    reports = JIT_LOG.take()
    if not reports:
        return
    report = outcome.get_result()
    text = f"Dr.Jit debug mode: {len(reports)} report(s) during {call.when}:\n" + "\n".join(reports)
    if report.failed:
        report.sections.append(("Dr.Jit debug reports", text))
    else:
        report.outcome = "failed"
        report.longrepr = text


@pytest.fixture
def jit_reports():
    """Dr.Jit's checks on for one test (as in debug mode), whatever the session's mode: a
    function that returns the messages Dr.Jit logged since the test began."""
    import drjit as dr
    JIT_LOG.install()
    start = len(JIT_LOG.messages)
    with dr.scoped_set_flag(dr.JitFlag.Debug, True), dr.scoped_set_flag(dr.JitFlag.PacketOps, False):
        yield lambda: JIT_LOG.messages[start:]


#: The variants the plugin tests run in, as Mitsuba's own conftest runs its ``variants_all``
#: (the JIT ones; the scalar ones: :data:`SCALAR_VARIANTS`, one call per ray);
#: those of this Mitsuba build, the CUDA ones skipped without a CUDA device.
PLUGIN_VARIANTS = ("llvm_ad_rgb", "llvm_ad_mono", "llvm_ad_spectral", "llvm_ad_mono_polarized",
                   "llvm_ad_spectral_polarized", "cuda_ad_rgb", "cuda_ad_mono", "cuda_ad_spectral")


def _variant_params():
    import drjit as dr
    import mitsuba as mi
    no_cuda = pytest.mark.skipif(not dr.has_backend(dr.JitBackend.CUDA), reason="no CUDA device")
    return [pytest.param(v, marks=[no_cuda] if v.startswith("cuda_") else []) for v in PLUGIN_VARIANTS
            if v in mi.variants()]


@pytest.fixture(params=_variant_params())
def variants_all(request):
    """Each variant of :data:`PLUGIN_VARIANTS` in turn, active with the plugins registered;
    the session's variant (``VARIANT``) is active again after the test."""
    yield from _in_variant(request.param)


@pytest.fixture(params=[p for p in _variant_params() if "spectral" in p.values[0]])
def variants_spectral(request):
    """The spectral variants of :data:`PLUGIN_VARIANTS` in turn, as :func:`variants_all` runs them."""
    yield from _in_variant(request.param)


#: The scalar variants the plugin tests run in (each plugin runs its JIT code in the llvm_ad_*
#: twin of the same colour model: mi_envmap.mitsuba.twin), those of this Mitsuba build.
SCALAR_VARIANTS = ("scalar_rgb", "scalar_spectral", "scalar_mono", "scalar_spectral_polarized")


def _scalar_params():
    import mitsuba as mi
    return [v for v in SCALAR_VARIANTS if v in mi.variants()]


@pytest.fixture(params=_scalar_params())
def variants_scalar(request):
    """Each variant of :data:`SCALAR_VARIANTS` in turn, as :func:`variants_all` does."""
    yield from _in_variant(request.param)


def _in_variant(name):
    import gc

    from mi_envmap.mitsuba.registry import register
    gc.collect()  # no plugin object of one variant may live on into another's kernels
    register(name)
    try:
        yield name
    finally:
        gc.collect()
        _runtime.set_variant(VARIANT)


@pytest.fixture
def collected():
    """Every Python object a test left behind collected after it: a live plugin object is
    compiled into the next render's kernels (a file asks for it with
    ``pytestmark = pytest.mark.usefixtures("collected")``)."""
    import gc
    yield
    gc.collect()


@pytest.fixture
def registered(collected):
    """The package's plugins registered in the session's variant for the test, and what the
    test left behind collected after it (see :func:`collected`)."""
    from mi_envmap.mitsuba.registry import register
    register()
    yield


@pytest.fixture(scope="session")
def variant() -> str:
    """Name of the Mitsuba variant active for the test session."""
    return VARIANT


def pytest_collection_finish(session):
    """What importing and collecting the tests made (some 150,000 objects the collector
    tracks: modules, classes, test items) frozen out of Python's garbage collector: every
    later full collection - ``collected``'s after each test, compare's after each scene
    it drops - then scans only what the tests made since, where it scanned all of them
    (0.25 s a call at load 7). Nothing a test makes is frozen, so its plugin objects are
    collected as before; the frozen ones are alive for the whole session anyway."""
    import gc
    gc.collect()
    gc.freeze()
