"""The one toolkit every Mitsuba plugin of the package (``plugins/*.py``) is built on.

* **Classes, one way** (:func:`plugin_class`): a plugin is a plain Python class, its
  *implementation* (subclass of :class:`PluginImpl`), whose methods and those of its
  bases become the method table of a subclass of the active variant's ``mi.Emitter``,
  ``mi.BSDF``, ``mi.Texture`` or ``mi.Sensor``, made once per variant. (Nanobind
  classes take one base, so an implementation is a table, not a mixin; it calls its
  Mitsuba base as ``self.MI_BASE``.) :func:`is_plugin` tells an instance's implementation.
* **Errors, one way**: :func:`fail` makes the one-line InputError naming the plugin,
  :func:`in_parameter` adds the plugin and the parameter to any error of ours raised
  inside it, and :func:`pop_plugin_error` hands the scene loader the error a constructor
  raised (Mitsuba's parser wraps it into a RuntimeError).
* **Typed property getters** (:func:`get_int`, :func:`get_float`, :func:`get_bool`,
  :func:`get_string`, :func:`get_enum`, :func:`get_transform`, :func:`get_point`) and
  :func:`check_parameters`: each refusal is one InputError naming plugin and parameter.
* **Maps from properties** (:func:`map_from_properties`): ``filename`` or ``bitmap``
  (+ ``layout``), or ``source`` + ``resolution`` (+ ``samples``), into a
  parameterization, checked by the one texel validator :func:`check_texels`; the map's
  frame (:func:`get_map_transform`: ``to_world`` and ``convention``).
* **What the surface textures share** (:class:`TextureImpl`).

This module lives in the library, not in ``plugins/``: the library needs parts of it
(the scene loader the error record, the registry the variant check) and imports it the
ordinary way, at any time, since it makes no Mitsuba class when imported.
"""

from __future__ import annotations

import collections
import contextlib
import math
import os
import threading
from dataclasses import dataclass

import drjit as dr
import mitsuba as mi
import numpy as np

from .. import param as params
from . import twin
from .._runtime import PLUGIN_VARIANTS, is_plugin_variant
from ..errors import InputError, MiEnvmapError, SetupError, unknown_choice
from ..io.validation import nonfinite_texels
from ..limits import MAX_RESOLUTION, MAX_SAMPLES, check_grid
from ..param.base import Parameterization

__all__ = ["PluginImpl", "TextureImpl", "plugin_class", "is_plugin", "check_variant", "fail",
           "recorded", "within", "in_parameter", "pop_plugin_error", "check_parameters", "get_int", "get_float", "get_bool",
           "get_string", "get_enum", "get_transform", "get_map_transform", "get_point", "get_resolution", "resolve_path",
           "check_texels", "check_data", "MapProperties", "map_from_properties", "MAP_PARAMETERS", "SAMPLING_PARAMETERS",
           "get_sampling"]


# ------------------------------------------------------------------ classes
#: Mitsuba base class of each kind of plugin.
_BASES = {"emitter": "Emitter", "bsdf": "BSDF", "texture": "Texture", "sensor": "Sensor"}
_classes: dict[tuple, type] = {}


def check_variant() -> str:
    """The active variant, if the plugins can run in it (any JIT variant, or a scalar one
    whose JIT twin this Mitsuba build has: see ``mi_envmap.mitsuba.twin``)."""
    variant = mi.variant()
    if variant is None:
        raise SetupError("no Mitsuba variant is active: call mi_envmap.set_variant() first")
    if not is_plugin_variant(variant):
        raise SetupError(f"the mi_envmap plugins need a {PLUGIN_VARIANTS}; the active variant is {variant}")
    return variant


class PluginImpl:
    """Base of every plugin implementation: construction that leaves no broken object.

    ``__init__`` runs the Mitsuba base's constructor, then :meth:`configure`; if that
    raises, :meth:`make_inert` first leaves the object harmless (a live plugin object,
    even one whose constructor failed, can be traced into the next render) and an error
    of ours is recorded for :func:`pop_plugin_error`.
    """

    #: The registered plugin name.
    PLUGIN = ""
    #: The variant's Mitsuba base class (set by :func:`plugin_class`).
    MI_BASE = None

    def __init__(self, props):
        self.MI_BASE.__init__(self, props)
        try:
            self.configure(props)
        except Exception as e:
            self.make_inert()
            if isinstance(e, MiEnvmapError):
                raise _record(e)
            raise

    def configure(self, props) -> None:
        """Read and check the properties, build what the plugin evaluates."""
        raise NotImplementedError

    def make_inert(self) -> None:
        """Leave a plugin whose :meth:`configure` failed harmless (default: nothing to do)."""


def plugin_class(impl: type, kind: str, name: str | None = None, **attributes) -> type:
    """The Mitsuba class of a plugin under the active variant, made once per variant.

    Parameters
    ----------
    impl : type
        The implementation (a :class:`PluginImpl` subclass); its methods and those of
        its bases, the most derived first, make the class's method table.
    kind : {'emitter', 'bsdf', 'texture', 'sensor'}
        The Mitsuba base class.
    name : str, optional
        The class name (default: ``impl``'s name without ``Impl``).
    **attributes
        Further class attributes (e.g. the parameterization of one emitter class).
    """
    variant = check_variant()
    name = name or impl.__name__.removesuffix("Impl")
    key = (variant, impl, name)
    if key not in _classes and twin.twin_of(variant):
        # a scalar variant: the class forwards each call to the plugin made under the twin
        with twin.in_twin(switch=True):
            jit_class = plugin_class(impl, kind, name, **attributes)
        _classes[key] = twin.twin_class(kind, getattr(mi, _BASES[kind]), name, jit_class, impl, attributes)
    if key not in _classes:
        base = getattr(mi, _BASES[kind])
        table = {}
        for cls in reversed(impl.__mro__[:-1]):
            table.update({k: v for k, v in vars(cls).items() if k not in ("__dict__", "__weakref__")})
        table.update(attributes, MI_BASE=base, MI_ENVMAP_IMPL=impl, __module__=impl.__module__)
        _classes[key] = type(name, (base,), table)
    return _classes[key]


def is_plugin(obj, impl: type) -> bool:
    """Whether ``obj`` is an instance of a class :func:`plugin_class` made from ``impl``
    or from an implementation derived from it."""
    made_from = getattr(type(obj), "MI_ENVMAP_IMPL", None)
    return made_from is not None and issubclass(made_from, impl)


# ------------------------------------------------------------------- errors
# Errors raised by constructors, so that the package's loaders can re-raise them as
# they are (Mitsuba's parser turns them into a RuntimeError with a traceback text).
_recent_errors: collections.deque = collections.deque(maxlen=16)
_errors_lock = threading.Lock()


def _record(err: Exception) -> Exception:
    # keep a copy without traceback: the frames of a failed constructor hold the
    # half-built plugin, and any live plugin object is compiled into the next render
    with _errors_lock:
        _recent_errors.append(type(err)(*err.args))
    return err


def pop_plugin_error(message: str):
    """The error raised by one of the package's plugin constructors whose text appears in
    ``message`` (a Mitsuba parser error), or None. Removes it from the record."""
    with _errors_lock:
        for err in reversed(_recent_errors):
            if str(err) and str(err) in message:
                _recent_errors.remove(err)
                return err
    return None


@contextlib.contextmanager
def recorded():
    """Errors of ours raised in the block are recorded for :func:`pop_plugin_error` (for
    plugin code that Mitsuba calls outside the constructor, e.g. ``parameters_changed``)."""
    try:
        yield
    except MiEnvmapError as e:
        raise _record(e)


def fail(plugin: str, message: str) -> InputError:
    """The InputError ``"<plugin>: <message>"`` (to raise)."""
    return InputError(f"{plugin}: {message}")


@contextlib.contextmanager
def within(plugin: str, where: str = ""):
    """Errors of ours raised in the block name the plugin and ``where`` first:
    ``"<plugin>: <where>: <message>"`` (``"<plugin>: <message>"`` without ``where``)."""
    try:
        yield
    except MiEnvmapError as e:
        raise type(e)(f"{plugin}: {where + ': ' if where else ''}{e}") from None


def in_parameter(plugin: str, key: str):
    """:func:`within` a parameter: ``"<plugin>: parameter '<key>': <message>"``."""
    return within(plugin, f"parameter '{key}'")


# ---------------------------------------------------------------- properties
def check_parameters(plugin: str, props, allowed) -> None:
    """InputError naming every property of ``props`` that is not in ``allowed``."""
    unknown = [k for k in props.keys() if k not in allowed]
    if unknown:
        raise fail(plugin, f"unknown parameter(s) {', '.join(repr(k) for k in unknown)}; "
                           f"{plugin} takes {', '.join(allowed)}")


def _is_number(value) -> bool:
    return not isinstance(value, bool) and isinstance(value, (int, float))


def get_int(plugin: str, props, key: str, default=None, lo: int | None = None, hi: int | None = None):
    """An integer property (``default`` when absent), in ``lo .. hi`` when those are given."""
    if key not in props:
        return default
    value = props[key]
    if not _is_number(value) or int(value) != value:
        raise fail(plugin, f"parameter '{key}' must be an integer, got {value!r}")
    value = int(value)
    if (lo is not None and value < lo) or (hi is not None and value > hi):
        raise fail(plugin, f"parameter '{key}' must lie in {lo} .. {hi}, got {value}")
    return value


def get_float(plugin: str, props, key: str, default: float, minimum: float | None = None,
              why: str = "") -> float:
    """A finite number property (``default`` when absent), >= ``minimum`` when given;
    ``why`` says, in the refusal, what a smaller value would do."""
    value = props[key] if key in props else default
    if not _is_number(value) or not math.isfinite(value):
        raise fail(plugin, f"parameter '{key}' must be a finite number, got {value!r}")
    if minimum is not None and value < minimum:
        raise fail(plugin, f"parameter '{key}' must be >= {minimum:g}{f' ({why})' if why else ''}, "
                           f"got {value!r}")
    return float(value)


def get_bool(plugin: str, props, key: str, default: bool) -> bool:
    """A boolean property (``default`` when absent)."""
    value = props[key] if key in props else default
    if not isinstance(value, bool):
        raise fail(plugin, f"parameter '{key}' must be a boolean, got {value!r}")
    return value


def get_string(plugin: str, props, key: str, default: str | None = None, what: str = "a value") -> str | None:
    """A string property (``default`` when absent) that may not be empty (``what`` says
    what to give instead)."""
    if key not in props:
        return default
    value = str(props[key])
    if not value.strip():
        raise fail(plugin, f"parameter '{key}' is empty; give {what}")
    return value


def get_enum(plugin: str, props, key: str, choices, default: str | None = None) -> str:
    """A property that must be one of ``choices`` (default: ``default``, else the first)."""
    value = str(props[key]) if key in props else (choices[0] if default is None else default)
    if value not in choices:
        raise fail(plugin, unknown_choice(key, value, choices))
    return value


def get_transform(plugin: str, props, key: str = "to_world", rotation: bool = True) -> "mi.ScalarTransform4f":
    """A transform property (identity when absent) as a float32 mi.ScalarTransform4f: a
    rotation or mirror (translation ignored) when ``rotation``, else any invertible one."""
    if key not in props:
        return mi.ScalarTransform4f()
    m = np.array(props[key].matrix, dtype=np.float64)
    linear = m[:3, :3]
    if rotation and (not np.all(np.isfinite(m)) or not np.allclose(linear @ linear.T, np.eye(3), atol=1e-4)):
        raise fail(plugin, f"parameter '{key}' must be a rotation (or a mirror); it has the linear "
                           f"part {np.round(linear, 4).tolist()}")
    if not rotation and (not np.all(np.isfinite(m)) or abs(np.linalg.det(linear)) < 1e-12):
        raise fail(plugin, f"parameter '{key}' must be an invertible transform, got {m.tolist()}")
    return mi.ScalarTransform4f(np.ascontiguousarray(m, dtype=np.float32))


#: The ``convention`` of a map whose frame is the world frame (Mitsuba's axes, +Y up).
OWN_CONVENTION = "mitsuba"


def get_map_transform(plugin: str, props, param: Parameterization) -> "mi.ScalarTransform4f":
    """A map's frame: ``to_world`` (:func:`get_transform`, a rotation or mirror) and, on
    its right, the matrix of ``convention``: :data:`OWN_CONVENTION` (the default) or one
    of ``param.conventions`` (equiarea: ``pbrt``, with which ``to_world`` is pbrt's own
    light transform)."""
    to_world = get_transform(plugin, props, "to_world")
    convention = get_enum(plugin, props, "convention", (OWN_CONVENTION, *param.conventions))
    if convention == OWN_CONVENTION:
        return to_world
    m = np.array(to_world.matrix, dtype=np.float64) @ param.conventions[convention]
    return mi.ScalarTransform4f(np.ascontiguousarray(m, dtype=np.float32))


def get_point(plugin: str, props, key: str, default=(0.0, 0.0, 0.0)) -> tuple[float, float, float]:
    """A point property (``default`` when absent) as three finite floats."""
    value = tuple(float(c) for c in props[key]) if key in props else tuple(default)
    if len(value) != 3 or not all(math.isfinite(c) for c in value):
        raise fail(plugin, f"parameter '{key}' must be a finite point, got {value!r}")
    return value


def get_resolution(plugin: str, props, param: Parameterization, key: str = "resolution"):
    """A face edge N for ``param`` (None when absent): an integer in 1 .. MAX_RESOLUTION
    that the parameterization accepts and whose bake fits in memory."""
    resolution = get_int(plugin, props, key, lo=1, hi=MAX_RESOLUTION)
    if resolution is not None:
        with in_parameter(plugin, key):
            check_grid(param, resolution)
    return resolution


def resolve_path(path: str) -> str:
    """A path resolved as Mitsuba resolves its own file names (the scene's folder first)."""
    try:
        return str(mi.file_resolver().resolve(path))
    except Exception:  # pragma: no cover - file resolver unavailable
        return path


# -------------------------------------------------------------------- texels
#: What a texel's channels hold, by their count (:func:`check_texels`).
_CHANNELS = {3: "linear RGB, in RGB and mono variants",
             4: "in spectral variants, as envmap's: per texel the sRGB model's 3 coefficients and its "
                "scale, which mi_envmap.maps.spectra.stored(rgb) makes from RGB"}


def check_texels(plugin: str, texels: np.ndarray, what: str, param: Parameterization | None = None,
                 channels: int = 3) -> np.ndarray:
    """The one check of texels handed to a plugin: float32 (F, H, W, ``channels``) of
    ``param``'s shape and an accepted resolution (when ``param`` is given), no NaN or
    infinite value; negative values are clamped to 0 (with 4 channels, spectral texels
    as :func:`mi_envmap.maps.spectra.stored` makes them, the scale only: coefficients may
    be negative). InputError naming plugin and ``what`` otherwise."""
    texels = np.asarray(texels, dtype=np.float32)
    # the sentences of Mitsuba's envmap where a user would compare them
    if texels.ndim != 4:
        raise fail(plugin, f"{what}: Environment map data has dimension {texels.ndim}, expected 4 "
                           f"(shape {param.shape_text(channels) if param else f'(count, H, W, {channels})'})")
    if texels.shape[-1] != channels:
        raise fail(plugin, f"{what}: Environment map data has {texels.shape[-1]} channels, expected {channels} "
                           f"({_CHANNELS[channels]})")
    if param is not None:
        n = param.resolution_of(texels.shape[:3])
        if n is None:
            raise fail(plugin, f"{what} must have shape {param.shape_text(channels)} for {param.name}, "
                               f"got {texels.shape}")
        with within(plugin, what):
            param.check_resolution(n)
    found = nonfinite_texels(texels)
    if found is not None:
        count, (f, r, c) = found
        raise fail(plugin, f"{what} holds {count} NaN or infinite texel(s), the first at "
                           f"(face {f}, row {r}, col {c})")
    clamped = np.maximum(texels, 0.0) if channels == 3 else np.concatenate(
        [texels[..., :3], np.maximum(texels[..., 3:], 0.0)], axis=-1)
    return np.ascontiguousarray(clamped)


def check_data(plugin: str, data: "mi.TensorXf", what: str, param: Parameterization | None = None):
    """A plugin's ``data``, as written through ``mi.traverse``, checked by
    :func:`check_texels` with the active variant's channels
    (:func:`mi_envmap.maps.spectra.stored_channels`).

    Returns
    -------
    (numpy.ndarray, numpy.ndarray)
        The linear RGB texels (F, H, W, 3) and the texels as stored: in RGB and mono
        variants the same array; in spectral ones the checked coefficients and scales
        (F, H, W, 4) and their RGB (:func:`mi_envmap.maps.spectra.rgb_of_coefficients`,
        clamped at 0), for what is not spectral (power, mean, RGB lookups).
    """
    from ..maps import spectra
    stored = check_texels(plugin, np.array(data, dtype=np.float32).reshape(tuple(data.shape)), what, param,
                          spectra.stored_channels())
    if not mi.is_spectral:
        return stored, stored
    return np.maximum(spectra.rgb_of_coefficients(stored), 0.0), stored


# ---------------------------------------------------------------------- maps
#: The properties :func:`map_from_properties` reads.
MAP_PARAMETERS = ("filename", "bitmap", "layout", "source", "resolution", "samples")
#: The properties that name a map, one of which is given.
_MAP_ORIGINS = ("filename", "bitmap", "source")


@dataclass
class MapProperties:
    """What :func:`map_from_properties` read: the map's parameterization, its checked
    texels (F, H, W, 3) and where they came from, ``("filename" | "bitmap" | "source",
    value)``."""

    param: Parameterization
    texels: np.ndarray
    origin: tuple[str, str]


def map_from_properties(plugin: str, props, param: Parameterization | None = None,
                        fixed: bool = False, any_file: bool = False, required: bool = True):
    """The map a plugin's properties name: ``filename`` or ``bitmap`` (+ ``layout``), or
    ``source`` + ``resolution`` (+ ``samples``, default 4).

    A ``bitmap`` (mi.Bitmap, for Python users, as Mitsuba's ``envmap`` takes one) is
    converted as ``envmap`` converts it (``convert(RGB, Float32, srgb_gamma=False)``: grey
    replicated, alpha dropped, 8-bit sRGB decoded; a bitmap read from a file was taken
    to Rec. 709 primaries when Mitsuba read it) and read as a file holding that image
    would be, its metadata as the file header.

    Parameters
    ----------
    plugin : str
        The plugin name, for messages.
    props : mitsuba.Properties
    param : Parameterization, optional
        What the map must be: a file or bitmap must hold it (one whose header names
        another is refused; one that says nothing is read as it) and a source is baked
        into it.
        None: :data:`mi_envmap.param.DEFAULT`, or with ``any_file`` whatever the file holds.
    fixed : bool
        Whether ``param`` is the plugin's own (the refusal then suggests the plugin of the
        file's parameterization) rather than its ``parameterization`` property.
    any_file : bool
        A file may hold any parameterization when ``param`` is None.
    required : bool
        Whether one of ``filename``, ``bitmap`` and ``source`` must be given (else None
        without them).

    Returns
    -------
    MapProperties or None
    """
    given = [key for key in _MAP_ORIGINS if key in props]
    if len(given) > 1:
        named = [repr(key) for key in given]
        raise fail(plugin, f"give either {', '.join(named[:-1])} or {named[-1]}, "
                           f"not {'both' if len(given) == 2 else 'all three'}")
    want = param or (None if any_file else params.get(params.DEFAULT))
    if not given:
        if not required:
            return None
        raise fail(plugin, f"give 'filename' (a {(want or params.get(params.DEFAULT)).name} map file), "
                           "'bitmap' (a mi.Bitmap) or 'source' (with 'resolution'); none was given")
    resolution = get_int(plugin, props, "resolution")
    samples = get_int(plugin, props, "samples")
    if given[0] != "source":
        for key, value in (("resolution", resolution), ("samples", samples)):
            if value is not None:
                raise fail(plugin, f"parameter '{key}' applies to 'source' only; a '{given[0]}' keeps "
                                   "its own resolution (give a file as 'source' to resample it)")
        layout = get_string(plugin, props, "layout", what="a layout name")
        if given[0] == "bitmap":
            found, texels, label = _read_bitmap(plugin, props["bitmap"], layout, want, fixed)
            return MapProperties(found, check_texels(plugin, texels, "parameter 'bitmap'", found), ("bitmap", label))
        filename = get_string(plugin, props, "filename", what="the path of a map file")
        found, texels = _read_file(plugin, filename, layout, want, fixed)
        return MapProperties(found, check_texels(plugin, texels, f"parameter 'filename': {filename}", found),
                             ("filename", filename))
    if "layout" in props:
        raise fail(plugin, "parameter 'layout' applies to 'filename' and 'bitmap' only")
    spec = get_string(plugin, props, "source", what="a map file or builtin:NAME")
    if resolution is None:
        raise fail(plugin, "parameter 'source' needs 'resolution' (the face edge of the baked map, in texels)")
    target = want or params.get(params.DEFAULT)
    get_resolution(plugin, props, target)
    samples = get_int(plugin, props, "samples", 4, lo=1, hi=MAX_SAMPLES)
    texels = _bake_source(plugin, spec, target, resolution, samples)
    return MapProperties(target, check_texels(plugin, texels, f"parameter 'source' ({spec})", target),
                         ("source", spec))


def _read_file(plugin: str, filename: str, layout, want: Parameterization | None, fixed: bool):
    """(parameterization, texels) of a map file (see :func:`map_from_properties`), read once."""
    from .. import io

    with in_parameter(plugin, "filename"), _mismatch(filename, fixed, resample=True):
        mf = io.read_map(resolve_path(filename), param=want, layout=layout)
    return params.get(mf.param), mf.texels


def _read_bitmap(plugin: str, bitmap, layout, want: Parameterization | None, fixed: bool):
    """(parameterization, texels, label) of a ``bitmap`` property, converted as Mitsuba's
    envmap converts its bitmap (see :func:`map_from_properties`)."""
    from .. import io

    if not isinstance(bitmap, mi.Bitmap):
        raise fail(plugin, f"parameter 'bitmap' must be a mi.Bitmap, got {type(bitmap).__name__}")
    label = f"<bitmap {bitmap.width()} x {bitmap.height()}>"
    rgb = np.array(bitmap.convert(mi.Bitmap.PixelFormat.RGB, mi.Struct.Type.Float32, False), dtype=np.float32)
    metadata = bitmap.metadata()
    header = {key: metadata[key] for key in metadata.keys()}
    with in_parameter(plugin, "bitmap"), _mismatch(label, fixed, resample=False):
        mf = io.map_from_image(rgb, param=want, layout=layout, header=header, source=label)
    return params.get(mf.param), mf.texels, label


@contextlib.contextmanager
def _mismatch(what: str, fixed: bool, resample: bool):
    """A map whose header names another parameterization than the plugin's: the refusal
    says which plugin takes it (and, with ``resample``, how to resample it)."""
    from ..io import ParameterizationMismatch

    try:
        yield
    except ParameterizationMismatch as e:
        other = params.get(e.found)
        remedy = (f"use {other.plugin_name}" if fixed else
                  f"set parameterization = '{other.name}' to use it as it is")
        layout = f" (layout {e.layout})" if e.layout else ""
        how = ", or give it as 'source' (with 'resolution') to resample it" if resample else ""
        raise InputError(f"{what} holds a {other.name} map{layout}, not a {e.asked} map; {remedy}{how}") from None


#: How many bakes of sources :func:`_bake_source` keeps (a scene loaded again, as compare
#: loads each configuration's and each capture's, bakes its source once).
BAKES_KEPT = 8
_BAKES: collections.OrderedDict = collections.OrderedDict()
_BAKES_LOCK = threading.Lock()


def _bake_source(plugin: str, spec: str, target: Parameterization, resolution: int, samples: int) -> np.ndarray:
    """The texels of ``spec`` baked into ``target`` at ``resolution`` (read-only: the same
    array for the same bake, a file's while its size and modification time stay)."""
    from ..maps.envmap import bake, load_source
    from ..maps.sources import is_builtin

    with in_parameter(plugin, "source"):
        path = spec if is_builtin(spec) else resolve_path(spec)
        try:
            found = None if is_builtin(spec) else os.stat(path)
        except OSError:  # load_source says what is wrong with the path
            return bake(load_source(path), target, resolution, samples=samples).texels
        stamp = None if found is None else (found.st_mtime_ns, found.st_size)
        key = (mi.variant(), path, stamp, target.name, resolution, samples)
        with _BAKES_LOCK:
            if key in _BAKES:
                _BAKES.move_to_end(key)
                return _BAKES[key]
        texels = bake(load_source(path), target, resolution, samples=samples).texels
        texels.flags.writeable = False
        with _BAKES_LOCK:
            _BAKES[key] = texels
            while len(_BAKES) > BAKES_KEPT:
                _BAKES.popitem(last=False)
        return texels


# ------------------------------------------------------------------ sampling
#: The properties :func:`get_sampling` reads (every environment emitter's).
SAMPLING_PARAMETERS = ("mis_compensation",)


def get_sampling(plugin: str, props) -> dict:
    """An environment emitter's importance-sampling options, keyword arguments of
    :func:`mi_envmap.maps.sampling.make_sampler`: ``mis_compensation`` (bool, default False,
    as Mitsuba's envmap: sample the luminance minus its mean, clamped at 0)."""
    return {"mis_compensation": get_bool(plugin, props, "mis_compensation", False)}


# ------------------------------------------------------------------ textures
#: Mitsuba's luminance weights of linear RGB (``mi.luminance``).
_LUMINANCE = np.array([0.212671, 0.715160, 0.072169])


class TextureImpl(PluginImpl):
    """What the package's surface textures share: ``eval_3`` and ``eval_1`` from
    ``eval``, ``mean`` and ``max`` from their texels (:meth:`set_texel_summary`),
    ``traverse`` of exactly ``data`` and ``pixel_angle``, ``parameters_changed`` (which
    calls :meth:`rebuild` on new data), and the ray-cone footprint of a camera pixel
    (:meth:`footprint_area`).

    A subclass implements ``configure``, ``eval_color(si, active, wavelengths)`` (linear
    RGB when ``wavelengths`` is None, else the variant's spectrum at them: see
    ``mi_envmap.maps.spectra``) and ``rebuild(texels, stored)`` (RGB texels and the same
    texels as stored, :func:`mi_envmap.maps.spectra.stored`) and keeps its stored texels in
    ``self._data`` (mi.TensorXf; spectral variants: coefficients and scales, as envmap's),
    differentiable: ``rebuild`` attaches its lookups to it (gradients of ``eval`` reach
    the texels).
    """

    #: Grazing views: the cosine below which the footprint stops growing.
    MIN_COS_VIEW = 1e-3

    def _check_pixel_angle(self, value) -> float:
        if not _is_number(value) or not math.isfinite(value) or value < 0:
            raise fail(self.PLUGIN, f"parameter 'pixel_angle' must be a finite angle >= 0 (rad), got {value!r}")
        return float(value)

    def set_pixel_angle(self, value) -> None:
        """Take ``pixel_angle`` (rad, finite, >= 0) as an opaque JIT value."""
        self._pixel_angle = mi.Float(self._check_pixel_angle(value))
        dr.make_opaque(self._pixel_angle)

    @property
    def pixel_angle(self) -> float:
        """Full angle (rad) of one camera pixel, for mip-mapped lookups."""
        return float(dr.ravel(self._pixel_angle)[0])

    def set_texel_summary(self, mean_rgb: np.ndarray, max_value: float) -> None:
        """The mean (linear RGB) and the largest channel of the texels, for :meth:`mean`, :meth:`max`."""
        self._mean = np.asarray(mean_rgb, dtype=np.float64)
        self._max = float(max_value)

    def footprint_area(self, si: "mi.SurfaceInteraction3f") -> "mi.Float":
        """Surface area covered by the camera pixel's ray cone at ``si`` (Akenine-Moller
        et al., Ray Tracing Gems 2019): ``(pixel_angle si.t)² / |cos θ_v|``, θ_v between
        the view direction and the normal (at most 1 / MIN_COS_VIEW); 0 where si.t is 0
        or infinite."""
        has_view = dr.squared_norm(si.wi) > 0.0
        cos_v = dr.select(has_view, dr.maximum(dr.abs(si.wi.z), self.MIN_COS_VIEW), 1.0)
        t = dr.select(dr.isfinite(si.t), si.t, 0.0)
        return dr.square(self._pixel_angle * t) / cos_v

    def eval(self, si, active=True):
        return self.eval_color(si, active, si.wavelengths)

    def eval_3(self, si, active=True):
        return self.eval_color(si, active, None)

    def eval_1(self, si, active=True):
        return mi.luminance(self.eval_color(si, active, None))

    def mean(self):
        return mi.Float(float(np.dot(_LUMINANCE, self._mean)))

    def max(self):
        return mi.Float(self._max)

    def is_spatially_varying(self):
        return True

    def traverse(self, callback):
        callback.put("data", self._data, mi.ParamFlags.Differentiable | mi.ParamFlags.Discontinuous)
        callback.put("pixel_angle", self._pixel_angle, mi.ParamFlags.NonDifferentiable)

    def parameters_changed(self, keys=None):
        keys = list(keys or [])
        if not keys or "data" in keys:
            self.rebuild(*check_data(self.PLUGIN, self._data, "parameter 'data'"))
        if not keys or "pixel_angle" in keys:
            self._check_pixel_angle(self.pixel_angle)
            # in place: mi.traverse holds this very object for the next update
            dr.make_opaque(self._pixel_angle)
