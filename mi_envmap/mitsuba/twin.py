"""Scalar variants: each plugin runs its own JIT code in the *twin* variant, one call at a time.

Mitsuba's scalar variants (``scalar_rgb``, ``scalar_spectral``, ...) hand a Python plugin one
ray at a time as Python floats and scalar vectors, while every plugin of the package works
on whole Dr.Jit arrays. So, in a scalar variant, the class Mitsuba sees (made by
:func:`twin_class`, a subclass of the scalar variant's ``mi.Emitter``, ``mi.Texture``, ...)
holds the very same plugin built under the JIT twin variant of the same colour model
(:data:`TWINS`: ``scalar_rgb`` -> ``llvm_ad_rgb``, ``scalar_spectral`` -> ``llvm_ad_spectral``
...) and forwards each call to it: the arguments become width-1 JIT values (opaque, so that
one kernel serves every call), the results scalar values again, field by field, the
``emitter`` of a sample being the scalar object itself. The plugin code is the same in every
variant (:func:`scalar_caller` only lets the plugins that cannot run this way say so).

During a forwarded call (:func:`in_twin`) every module of the package sees the twin's
``mitsuba`` as its ``mi``, without switching Mitsuba's own (global) variant, whose switch
reloads Mitsuba's Python modules (~0.13 s each way): that happens only when a plugin is
built, traversed or updated, where Mitsuba's loaders must build the twin's objects. One lock
makes the calls run one at a time (Mitsuba's render threads call Python plugins through the
one interpreter lock anyway); code of the package running meanwhile in another thread
would see the twin's ``mitsuba`` too. A call costs 2-6 ms (a kernel launch and the
conversions), so scalar renders with these plugins are slow: 1.5-6 s for 8 x 8 pixels at 4 spp.

Parameters (``mi.traverse``) are the twin's, as scalar values: ``data`` a scalar
``mi.TensorXf``, ``to_world`` a ``mi.ScalarTransform4f``; ``parameters_changed`` hands the
written values to the twin. Not forwarded: anything that needs the scalar scene's shapes
(``si.shape`` is not carried over; plugins that read shape attributes refuse scalar
variants with the reason).
"""

from __future__ import annotations

import contextlib
import sys
import threading
import types

import drjit as dr
import mitsuba as mi
import numpy as np

from .._runtime import SCALAR_TWINS

__all__ = ["TWINS", "twin_of", "in_twin", "twin_class", "FORWARDED", "is_twin", "scalar_caller", "to_jit", "to_scalar"]

#: Scalar variant -> the JIT variant whose plugin code it runs (same colour model).
TWINS = SCALAR_TWINS
#: What Mitsuba calls on a plugin of each kind, forwarded to the twin where it has it.
FORWARDED = {
    "emitter": ("eval", "eval_direction", "pdf_direction", "sample_direction", "sample_ray",
                "sample_wavelengths", "pdf_wavelengths", "sample_position", "pdf_position", "bbox"),
    "texture": ("eval", "eval_3", "eval_1", "mean", "max", "is_spatially_varying"),
    "bsdf": ("sample", "eval", "pdf", "eval_pdf"),
    "sensor": ("sample_ray", "sample_ray_differential", "sample_wavelengths", "bbox"),
}

_lock = threading.RLock()


def twin_of(variant: str | None) -> str | None:
    """The JIT variant that runs the plugins of the scalar ``variant`` (None for a JIT
    variant, or a scalar one whose twin this Mitsuba build lacks)."""
    twin = TWINS.get(variant or "")
    return twin if twin in mi.variants() else None


def is_twin(obj) -> bool:
    """Whether ``obj`` is a scalar variant's plugin forwarding to its twin."""
    return getattr(type(obj), "MI_ENVMAP_TWIN", None) is not None


class _Namespace(types.ModuleType):
    """``mitsuba`` as the twin variant sees it, without switching Mitsuba's (global,
    slow to switch: its Python modules are reloaded) variant: the names of the twin's
    variant module, then Mitsuba's own (variant-independent) ones; ``variant()`` is the
    twin's name."""

    def __init__(self, twin: str):
        super().__init__(f"mitsuba[{twin}]")
        self.__dict__["_module"] = getattr(mi, twin)
        self.__dict__["variant"] = lambda: twin

    def __getattr__(self, name):
        value = getattr(self._module, name, _MISSING)
        if value is _MISSING:
            return getattr(mi, name)  # not kept: Mitsuba's loaders follow its global variant
        self.__dict__[name] = value
        return value


_MISSING = object()
_namespaces: dict[str, _Namespace] = {}


def _module_globals() -> list[dict]:
    """The globals of every module of the package that imported ``mitsuba`` as ``mi``."""
    return [vars(m) for name, m in list(sys.modules.items())
            if name.startswith("mi_envmap.") and name != __name__ and m is not None and "mi" in vars(m)
            and (vars(m)["mi"] is mi or isinstance(vars(m)["mi"], _Namespace))]


@contextlib.contextmanager
def in_twin(switch: bool = False):
    """The block runs the package's code in the twin of the active scalar variant (under
    the one lock): every module of the package sees the twin's ``mitsuba`` as ``mi``
    (:class:`_Namespace`); with ``switch``, Mitsuba's own variant is the twin too (for
    its loaders: ``mi.load_dict`` builds plugins of the active variant; ~0.1 s each way,
    so only when a plugin is built or updated). Inside a block already, or in a JIT
    variant, nothing changes."""
    with _lock:
        outer = mi.variant()
        twin = twin_of(outer)
        if twin is None:
            yield
            return
        namespace = _namespaces.setdefault(twin, _Namespace(twin))
        scopes = _module_globals()
        for scope in scopes:
            scope["mi"] = namespace
        if switch:
            mi.set_variant(twin)
        _caller.append(outer)
        try:
            yield
        finally:
            _caller.pop()
            if switch:
                mi.set_variant(outer)
            for scope in scopes:
                scope["mi"] = mi


# ----------------------------------------------------------------- conversions
def _is_pointer(cls) -> bool:
    """Whether a struct field of type ``cls`` holds a Mitsuba object (shape, emitter ...)."""
    return isinstance(cls, type) and (issubclass(cls, mi.Object) or cls.__name__.endswith("Ptr"))


def _type_map(source, target) -> dict:
    """Class of the variant module ``source`` -> the class of the same name in ``target``
    (one map per pair, made once): by the names under which the modules expose them, not
    by the classes' own names (a class shared by variants is named after the variant that
    bound it first: scalar_rgb's mi.Point2f is 'ScalarPoint2f' once llvm_ad_rgb is loaded)."""
    key = (id(source), id(target))  # the variant modules are all named "mitsuba"
    if key not in _type_maps:
        table = {}
        for name in dir(source):
            cls, other = getattr(source, name), getattr(target, name, None)
            if isinstance(cls, type) and isinstance(other, type) and not name.startswith("Scalar"):
                table.setdefault(cls, other)
        table.update({float: target.Float, int: target.UInt32, bool: target.Bool} if source.Float is float else {})
        _type_maps[key] = table
    return _type_maps[key]


_type_maps: dict = {}


def to_jit(value, scalar, jit, cls=None):
    """A value of the scalar variant module ``scalar`` (Python number, scalar Dr.Jit array,
    Mitsuba struct) as the width-1 opaque value of the same type in the module ``jit``
    (e.g. ``mitsuba.llvm_ad_rgb``; ``cls``: the JIT type wanted); object fields
    (``si.shape``) are left empty. Anything else is returned as it is."""
    cls = cls or _type_map(scalar, jit).get(type(value))
    fields = getattr(cls, "DRJIT_STRUCT", None)
    if fields is not None:
        out = dr.zeros(cls, 1)
        for name, field in fields.items():
            if not _is_pointer(field):
                setattr(out, name, to_jit(getattr(value, name), scalar, jit, field))
        return out
    if cls is None or not dr.is_array_v(cls):
        return value
    out = cls(value)
    dr.make_opaque(out)
    return out


def to_scalar(value, jit, scalar, owner, cls=None):
    """A width-1 value of the JIT variant module ``jit`` as the scalar value of the same
    type in the module ``scalar`` (``cls``: the type wanted); an emitter field is ``owner``
    (the object Mitsuba sees), other object fields stay empty."""
    cls = cls or _type_map(jit, scalar).get(type(value))
    if cls is None:
        return value
    fields = getattr(cls, "DRJIT_STRUCT", None)
    if fields is None and hasattr(type(value), "DRJIT_STRUCT"):
        # a scalar struct that does not list its fields (mi.Ray3f): its defaults' types
        blank = cls()
        fields = {name: type(getattr(blank, name)) for name in type(value).DRJIT_STRUCT}
    if fields is not None:
        out = cls()
        for name, field in fields.items():
            if _is_pointer(field):
                if field.__name__.startswith("Emitter") and isinstance(owner, mi.Emitter):
                    setattr(out, name, owner)
                continue
            setattr(out, name, to_scalar(getattr(value, name), jit, scalar, owner, field))
        return out
    if cls in (float, int, bool):
        cls = _type_map(jit, scalar).get(type(value), cls)  # the struct says int for a mask
        return cls(np.array(value).ravel()[0]) if dr.width(value) else cls()
    if isinstance(value, cls) or not dr.is_array_v(cls):
        return value
    if dr.size_v(cls) == 0:
        return cls()
    return cls(np.ascontiguousarray(np.array(value)[..., 0]))


def _results(value, jit, scalar, owner):
    """A forwarded call's result(s), evaluated in one kernel, as scalar values."""
    dr.eval(value)
    if isinstance(value, tuple):
        return tuple(to_scalar(v, jit, scalar, owner) for v in value)
    return to_scalar(value, jit, scalar, owner)


# ---------------------------------------------------------------- parameters
def _scalar_parameter(value, scalar):
    """A twin's parameter as a value of the module ``scalar`` that ``mi.traverse`` can write
    in place: a tensor as a scalar ``TensorXf``, a transform as a ``ScalarTransform4f``, a
    number as a 1-entry scalar ``TensorXf``."""
    if dr.is_tensor_v(value):
        return scalar.TensorXf(np.array(value, dtype=np.float32).reshape(tuple(value.shape)))
    if hasattr(value, "matrix"):
        return scalar.ScalarTransform4f(np.array(value.matrix, dtype=np.float32)[..., 0])
    return scalar.TensorXf(np.array(value, dtype=np.float32).ravel())


def _jit_parameter(value, like):
    """A scalar parameter written through ``mi.traverse`` as the twin's value of ``like``'s type."""
    if dr.is_tensor_v(like):
        return type(like)(np.array(value, dtype=np.float32).reshape(tuple(value.shape)))
    if hasattr(like, "matrix"):
        return type(like)(np.array(value.matrix, dtype=np.float32)[..., None])
    return type(like)(float(np.array(value).ravel()[0]))


# ------------------------------------------------------------------- classes
def _forwarder(method: str):
    def forward(self, *args, **kwargs):
        scalar = self.MI_ENVMAP_SCALAR
        jit = getattr(mi, twin_of(mi.variant()))
        with in_twin():
            args = [to_jit(a, scalar, jit) for a in args]
            kwargs = {k: to_jit(v, scalar, jit) for k, v in kwargs.items()}
            return _results(getattr(self.twin, method)(*args, **kwargs), jit, scalar, self)
    forward.__name__ = method
    return forward


class TwinBase:
    """The methods of every scalar variant's plugin class (see the module docstring)."""

    MI_BASE = None
    MI_ENVMAP_TWIN = None
    MI_ENVMAP_SCALAR = None

    def __init__(self, props):
        self.MI_BASE.__init__(self, props)
        with in_twin(switch=True):
            copy = _twin_properties(props)
            twin = self.MI_ENVMAP_TWIN(copy)
        for key in copy.keys():
            if copy.was_queried(key):
                props.mark_queried(key)  # Mitsuba's check for unused parameters reads these
        self.twin = twin
        for flag in ("m_flags", "m_components"):
            if hasattr(twin, flag):
                setattr(self, flag, getattr(twin, flag))

    def __getattr__(self, name):
        # the plugin's own attributes and helpers (the map, the sampler ...), JIT-valued
        if name == "twin":
            raise AttributeError(name)
        return getattr(self.twin, name)

    def traverse(self, callback):
        with in_twin(switch=True):
            params = mi.traverse(self.twin)  # the twin's own parameters, written in place
            found = [(key, params[key], params.properties[key][3]) for key in params.keys()]
        mirrors = {key: _scalar_parameter(value, self.MI_ENVMAP_SCALAR) for key, value, _ in found}
        self._parameters = (params, mirrors)
        for key, _, flags in found:
            callback.put(key, mirrors[key], flags)

    def parameters_changed(self, keys=None):
        keys = list(keys or [])
        params, mirrors = getattr(self, "_parameters", (None, {}))
        with in_twin(switch=True):
            for key, mirror in mirrors.items():
                if not keys or key in keys:
                    params[key] = _jit_parameter(mirror, params[key])
            self.twin.parameters_changed(keys)

    def set_scene(self, scene):
        with in_twin():
            self.twin.set_scene(scene)

    def to_string(self):
        with in_twin():
            return self.twin.to_string()

    def __repr__(self):
        return self.to_string()


def _twin_properties(props):
    """``props`` for the twin (under the twin variant): the scalar objects it holds dropped,
    but a film, which becomes an ``hdrfilm`` of the same size (a sensor's film size is its
    own: Mitsuba's sensor base reads it)."""
    out = mi.Properties(props)
    for key in list(out.keys()):
        value = out[key]
        if isinstance(value, mi.Object):
            del out[key]
            if type(value).__name__.endswith("Film") or key == "film":
                width, height = (int(c) for c in value.size())
                out[key] = mi.load_dict({"type": "hdrfilm", "width": width, "height": height})
    return out


def scalar_caller() -> str | None:
    """The scalar variant whose twin runs the code calling this (None outside a forwarded
    call): for a plugin that cannot run that way to say so."""
    return _caller[-1] if _caller else None


_caller: list[str] = []


def twin_class(kind: str, base, name: str, twin: type, impl: type, attributes: dict) -> type:
    """The class of a plugin in a scalar variant: a subclass of ``base`` (the scalar
    variant's ``mi.Emitter`` ...) forwarding to instances of ``twin`` (the class made from
    ``impl`` under the twin variant)."""
    table = {k: v for k, v in vars(TwinBase).items() if k not in ("__dict__", "__weakref__")}
    table.update({method: _forwarder(method) for method in FORWARDED[kind] if hasattr(twin, method)})
    table.update(attributes, MI_BASE=base, MI_ENVMAP_IMPL=impl, MI_ENVMAP_TWIN=twin,
                 MI_ENVMAP_SCALAR=getattr(mi, mi.variant()), __module__=impl.__module__)
    return type(name, (base,), table)
