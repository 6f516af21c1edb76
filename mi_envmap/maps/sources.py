"""Sources of radiance: built-in environments, the parser of source specifications,
and the one function that turns any source into radiance by direction.

A *source* is what ``convert``, the emitter plugins' ``source`` parameter and
``compare`` accept: a map file in any parameterization (loaded as an EnvMap by
:func:`mi_envmap.maps.envmap.load_source`, which builds on this module), or one of

* ``builtin:test`` - the procedural test environment (:func:`builtin_test_environment`);
* ``builtin:sunsky`` - Mitsuba's ``sunsky`` emitter with its zenith turned to +Y;
  options as ``builtin:sunsky?elevation=30&azimuth=60&turbidity=3`` (degrees).

Directions here are world directions, +Y up. An azimuth φ (degrees) and an
elevation ε name the direction (sin φ cos ε, sin ε, -cos φ cos ε), the lat-long
map's own convention: φ = 0 looks down -Z, u = φ / 360 in a lat-long map.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Callable
from urllib.parse import parse_qsl

import drjit as dr
import mitsuba as mi

from ..errors import InputError, unknown_choice

__all__ = ["BUILTINS", "MapSource", "Cone", "ConcentratedSource", "source_function", "test_source",
           "sunsky_emitter", "sunsky_source", "scalar_transform", "sunsky_of_emitter", "check_sunsky_parts", "sunsky_options", "parse_builtin", "check_source",
           "is_builtin", "direction_from_angles", "builtin_test_environment", "sun_panorama_texels"]

#: Names accepted after ``builtin:``, with a line each for ``--help``.
BUILTINS = {
    "test": "procedural sky, sun disc, checker band and zone-plate ground (fine detail for aliasing)",
    "sunsky": "Mitsuba's sunsky emitter, zenith +Y; options elevation, azimuth (deg), turbidity",
}

#: The test environment's features (world frame, +Y up), for tests and the README.
TEST_SUN_ELEVATION = 40.0
TEST_SUN_AZIMUTH = 120.0
TEST_SUN_RADIUS = 2.0  # degrees
TEST_SUN_RADIANCE = (200.0, 180.0, 150.0)
TEST_CHECKER_CELLS = 64  # around the horizon: 32 cycles per turn
TEST_CHECKER_BAND = (5.0, 25.0)  # elevation range, degrees, 4 rows of 5 degrees
TEST_ZONE_PLATE_K = 40.0  # ground: cos(k θ²), θ the angle from the nadir (rad)


def direction_from_angles(azimuth_deg: float, elevation_deg: float) -> tuple[float, float, float]:
    """World direction (+Y up) for an azimuth and an elevation in degrees (module docstring)."""
    a, e = math.radians(azimuth_deg), math.radians(elevation_deg)
    return (math.sin(a) * math.cos(e), math.sin(e), -math.cos(a) * math.cos(e))


def _test_sun_axis() -> mi.Vector3f:
    return mi.Vector3f(*direction_from_angles(TEST_SUN_AZIMUTH, TEST_SUN_ELEVATION))


def _in_test_sun(d: mi.Vector3f) -> mi.Bool:
    return dr.dot(d, _test_sun_axis()) >= math.cos(math.radians(TEST_SUN_RADIUS))


def _test_sky_and_ground(d: mi.Vector3f) -> mi.Color3f:
    """The test environment without its sun."""
    y = dr.clip(d.y, -1.0, 1.0)
    elevation = dr.atan2(y, dr.sqrt(dr.square(d.x) + dr.square(d.z)))
    horizon = mi.Color3f(1.0, 0.9, 0.75)
    zenith = mi.Color3f(0.2, 0.4, 1.0)
    sky = dr.lerp(horizon, zenith, dr.sqrt(dr.maximum(y, 0.0))) * 1.5
    # checker band of known angular frequency
    azimuth = dr.atan2(d.x, -d.z)
    lo, hi = (math.radians(b) for b in TEST_CHECKER_BAND)
    in_band = (elevation >= lo) & (elevation < hi)
    cell_u = mi.Int32(dr.floor(azimuth * (TEST_CHECKER_CELLS / dr.two_pi) + TEST_CHECKER_CELLS))
    cell_v = mi.Int32(dr.floor((elevation - lo) / math.radians(5.0)))
    dark = ((cell_u + cell_v) & 1) == 1
    sky = dr.select(in_band & dark, sky * 0.15, sky)
    # zone-plate ground
    nadir_angle = dr.atan2(dr.sqrt(dr.square(d.x) + dr.square(d.z)), -y)
    ground = mi.Color3f(0.35, 0.3, 0.25) * (0.55 + 0.45 * dr.cos(TEST_ZONE_PLATE_K * dr.square(nadir_angle)))
    return dr.select(y >= 0.0, sky, ground)


def _test_sun_excess(d: mi.Vector3f) -> mi.Color3f:
    """What the sun disc adds to the sky behind it."""
    return dr.select(_in_test_sun(d), mi.Color3f(*TEST_SUN_RADIANCE) - _test_sky_and_ground(d), 0.0)


def builtin_test_environment(d: mi.Vector3f) -> mi.Color3f:
    """The procedural test environment: radiance for unit world directions (+Y up).

    * sky (y >= 0): a gradient from a warm horizon to a blue zenith, times a checker
      band between 5 and 25 degrees of elevation (64 cells around, 4 rows);
    * a sun disc of 2 degrees radius at azimuth 120, elevation 40, radiance 200;
    * ground (y < 0): a zone plate cos(40 θ²) around the nadir, whose angular
      frequency rises towards the horizon (about 20 cycles per radian there).

    Domain: unit vectors. Range: linear RGB in [0, 200].
    """
    return dr.select(_in_test_sun(d), mi.Color3f(*TEST_SUN_RADIANCE), _test_sky_and_ground(d))


class MapSource:
    """A source held as texels (an :class:`~mi_envmap.maps.envmap.EnvMap`): it hands out its
    radiance by world direction, looked up with a filter."""

    def radiance_function(self, filter: str) -> Callable[[mi.Vector3f], mi.Color3f]:
        """World direction -> radiance, the map looked up with ``filter``."""
        raise NotImplementedError


@dataclass
class Cone:
    """A small bright feature: radiance that is 0 outside ``half_angle`` (rad) of ``axis``."""

    axis: tuple[float, float, float]
    half_angle: float
    radiance: object  # a function of world direction, or a Mitsuba emitter
    #: a sun: the half-angle (rad) of the uniform disc it is, inside ``half_angle``. bake then
    #: samples it strictly inside (DISC_SAMPLED of its radius) with the disc's exact solid angle,
    #: so that Mitsuba's float32 rim test, which decides about 0.5 % of a 0.5-degree disc's
    #: solid angle, does not; None: the whole cone, sampled uniformly.
    disc_half_angle: float | None = None


#: How far out from its axis a disc's samples reach, as a share of its radius.
DISC_SAMPLED = 0.99


@dataclass
class ConcentratedSource:
    """A source with small, bright features (suns) that ``bake`` integrates exactly
    instead of point-sampling them: ``smooth`` is everything else, ``cones`` the
    features, ``full`` the exact radiance (smooth plus cones)."""

    smooth: object
    cones: list
    full: object
    name: str = ""


def source_function(source, filter: str = "bilinear") -> Callable[[mi.Vector3f], mi.Color3f]:
    """A Dr.Jit function world direction -> radiance for a map (a :class:`MapSource`,
    looked up with ``filter``), a callable, a Mitsuba emitter or a ConcentratedSource
    (its exact radiance)."""
    if isinstance(source, ConcentratedSource):
        return source_function(source.full)
    if isinstance(source, MapSource):
        return source.radiance_function(filter)
    if isinstance(source, mi.Emitter):
        def emitter_radiance(d):
            si = dr.zeros(mi.SurfaceInteraction3f, dr.width(d))
            si.wi = -d
            return mi.Color3f(source.eval(si))
        return emitter_radiance
    if callable(source):
        return source
    raise InputError(f"cannot bake from {type(source).__name__}: give an EnvMap, a Mitsuba "
                     "emitter or a function of direction")


def test_source() -> ConcentratedSource:
    """``builtin:test`` for baking: the sky and ground, plus its sun as a cone."""
    axis = tuple(float(c) for c in direction_from_angles(TEST_SUN_AZIMUTH, TEST_SUN_ELEVATION))
    return ConcentratedSource(smooth=_test_sky_and_ground, full=builtin_test_environment,
                              cones=[Cone(axis, math.radians(TEST_SUN_RADIUS) * 1.01, _test_sun_excess)],
                              name="builtin:test")


#: Half the angle the sun subtends in Mitsuba 3.9's sunsky (its sun_aperture default, 0.5358°).
SUNSKY_SUN_HALF_ANGLE = math.radians(0.5358 / 2.0)


def sunsky_emitter(elevation: float = 30.0, azimuth: float = 60.0, turbidity: float = 3.0,
                   sun_scale: float = 1.0, sky_scale: float = 1.0):
    """Mitsuba's ``sunsky`` emitter with its zenith turned from +Z to +Y (world +Y up).

    Parameters are in degrees; turbidity in [1, 10] (Mitsuba's range); the scales switch
    the sun or the sky off (0) for :func:`sunsky_source`.
    """
    check_sunsky(elevation, azimuth, turbidity)
    return mi.load_dict({
        "type": "sunsky",
        # sunsky's zenith is +Z of its frame; this rotation sends it to +Y
        "to_world": mi.ScalarTransform4f().rotate([1, 0, 0], -90),
        "sun_direction": list(direction_from_angles(azimuth, elevation)),
        "turbidity": float(turbidity),
        "sun_scale": float(sun_scale),
        "sky_scale": float(sky_scale),
    })


def sunsky_source(elevation: float = 30.0, azimuth: float = 60.0, turbidity: float = 3.0) -> ConcentratedSource:
    """``builtin:sunsky`` for baking: the sky, plus the sun (0.54 degrees across, far smaller
    than a texel at common resolutions) as a cone that bake integrates exactly."""
    axis = tuple(float(c) for c in direction_from_angles(azimuth, elevation))
    sky = sunsky_emitter(elevation, azimuth, turbidity, sun_scale=0.0)
    sun = sunsky_emitter(elevation, azimuth, turbidity, sky_scale=0.0)
    return ConcentratedSource(smooth=sky, cones=[Cone(axis, SUNSKY_SUN_HALF_ANGLE * 1.05, sun, SUNSKY_SUN_HALF_ANGLE)],
                              full=sunsky_emitter(elevation, azimuth, turbidity), name="builtin:sunsky")


#: What :func:`sunsky_of_emitter` reads of a sunsky that mi.traverse does not expose.
_SUNSKY_STRING_FIELDS = {"sun_aperture": r"Sun aperture = ([0-9.eE+-]+)", "complex_sun": r"Complex sun model = (\w+)"}
#: The rebuilt sky plus sun must give the emitter's radiance to this relative difference.
SUNSKY_REBUILD_TOLERANCE = 1e-4


def scalar_transform(transform) -> "mi.ScalarTransform4f":
    """Any Mitsuba transform (scalar or JIT, as plugin properties hold them), or None for the
    identity, as a mi.ScalarTransform4f."""
    import numpy as np
    if transform is None:
        return mi.ScalarTransform4f()
    if isinstance(transform, mi.ScalarTransform4f):
        return mi.ScalarTransform4f(transform)
    matrix = np.array(transform.matrix, dtype=np.float32)  # JIT: (4, 4, width)
    if matrix.size != 16:
        raise InputError("to_world must be one transform, not an array of them")
    return mi.ScalarTransform4f(np.ascontiguousarray(matrix.reshape(4, 4)))


def sunsky_of_emitter(emitter) -> ConcentratedSource | None:
    """A Mitsuba ``sunsky`` emitter (any frame, sun, turbidity, albedo, aperture and scales) as
    a ConcentratedSource, so that bake integrates its sun exactly as it does builtin:sunsky's:
    two copies rebuilt from its parameters (mi.traverse: to_world, sun_direction, turbidity,
    albedo, sun_scale, sky_scale; its description: the sun's aperture and model), one with the
    sun off, one with the sky off. None for any other object.

    Raises InputError where the copies' sum differs from the emitter's radiance by more than
    SUNSKY_REBUILD_TOLERANCE (relative) at 4,096 directions over the sphere and 256 in its sun,
    off its rim (a parameter this cannot read): its sun cannot be kept apart.
    """
    import re

    import numpy as np

    if not isinstance(emitter, mi.Emitter) or emitter.class_name() != "SunskyEmitter":
        return None
    found, text = mi.traverse(emitter), str(emitter)  # (sunsky takes a uniform albedo only)
    strings = {k: re.search(pattern, text) for k, pattern in _SUNSKY_STRING_FIELDS.items()}
    if not all(strings.values()):
        raise InputError("this sunsky emitter does not describe its sun's aperture and model, which its "
                         "exact sun needs (Mitsuba 3.9's description does)")
    albedo = np.array(found["albedo.value"], dtype=np.float64).ravel()
    axis = np.array(found["sun_direction"], dtype=np.float64).ravel()
    axis /= np.linalg.norm(axis)
    common = {"type": "sunsky", "to_world": scalar_transform(found["to_world"]),
              "sun_direction": [float(c) for c in axis], "turbidity": float(dr.ravel(found["turbidity"])[0]),
              "albedo": {"type": "rgb", "value": [float(a) for a in np.broadcast_to(albedo, 3)]},
              "sun_aperture": float(strings["sun_aperture"].group(1)),
              "complex_sun": strings["complex_sun"].group(1) == "true"}
    sun_scale, sky_scale = float(found["sun_scale"]), float(found["sky_scale"])
    sky = mi.load_dict({**common, "sun_scale": 0.0, "sky_scale": sky_scale})
    sun = mi.load_dict({**common, "sun_scale": sun_scale, "sky_scale": 0.0})
    half_angle = math.radians(common["sun_aperture"] / 2.0)
    check_sunsky_parts(emitter, sky, sun, axis, half_angle)
    return ConcentratedSource(smooth=sky, cones=[Cone(tuple(float(c) for c in axis), half_angle * 1.05, sun, half_angle)],
                              full=emitter, name="sunsky emitter")


def check_sunsky_parts(emitter, sky, sun, axis, half_angle: float) -> None:
    """InputError unless the emitters ``sky`` + ``sun`` give ``emitter``'s radiance, the sun a disc
    of ``half_angle`` (rad) about unit ``axis`` (:func:`sunsky_of_emitter`)."""
    import numpy as np

    k = np.arange(4096) + 0.5  # a Fibonacci sphere
    z, phi = 1.0 - 2.0 * k / k.size, math.pi * (1.0 + math.sqrt(5.0)) * k
    r = np.sqrt(1.0 - z * z)
    sphere = np.stack([r * np.cos(phi), r * np.sin(phi), z], -1)
    frame = mi.Frame3f(mi.Vector3f(*(float(c) for c in axis)))
    disc = mi.warp.square_to_uniform_cone(mi.Point2f(*np.random.default_rng(0).random((2, 256)).astype(np.float32)),
                                          math.cos(0.95 * half_angle))  # off its rim, where rounding decides
    d = mi.Vector3f(*np.concatenate([sphere.T, np.array(frame.to_world(disc))], axis=1).astype(np.float32))
    full = np.array(source_function(emitter)(d))
    rebuilt = np.array(source_function(sky)(d) + source_function(sun)(d))
    worst = float(np.max(np.abs(rebuilt - full) / np.maximum(np.abs(full), 1e-6)))
    if not worst <= SUNSKY_REBUILD_TOLERANCE:
        raise InputError(f"this sunsky emitter's sun cannot be kept apart from its sky (rebuilt from its "
                         f"parameters it differs by {worst:.2g} relative); bake a map of it instead")


SUNSKY_DEFAULTS = {"elevation": 30.0, "azimuth": 60.0, "turbidity": 3.0}


def check_sunsky(elevation: float, azimuth: float, turbidity: float) -> None:
    """InputError unless the options of ``builtin:sunsky`` are finite and in range: a NaN
    azimuth would make a black sky, an infinite one a math domain error."""
    for name, value in (("elevation", elevation), ("azimuth", azimuth), ("turbidity", turbidity)):
        if not math.isfinite(value):
            raise InputError(f"builtin:sunsky: {name} must be a finite number, got {value}")
    if not 1.0 <= turbidity <= 10.0:
        raise InputError(f"builtin:sunsky: turbidity must lie in [1, 10], got {turbidity}")
    if not -90.0 <= elevation <= 90.0:
        raise InputError(f"builtin:sunsky: elevation must lie in [-90, 90] degrees, got {elevation}")


def _split(spec: str) -> tuple[str, dict]:
    name, _, query = spec[len("builtin:"):].partition("?")
    return name, (dict(parse_qsl(query, keep_blank_values=True)) if query else {})


def sunsky_options(spec: str) -> dict[str, float]:
    """The options of a ``builtin:sunsky[?...]`` specification, defaults filled in."""
    name, options = _split(spec)
    if name != "sunsky":
        raise InputError(f"{spec}: not a builtin:sunsky specification")
    unknown = set(options) - set(SUNSKY_DEFAULTS)
    if unknown:
        raise InputError(f"{spec}: unknown option(s) {', '.join(sorted(unknown))}; "
                         f"builtin:sunsky takes {', '.join(sorted(SUNSKY_DEFAULTS))}")
    try:
        values = {**SUNSKY_DEFAULTS, **{k: float(v) for k, v in options.items()}}
    except ValueError:
        raise InputError(f"{spec}: option values must be numbers") from None
    try:
        check_sunsky(**values)
    except InputError as e:
        raise InputError(f"{spec}: {str(e).removeprefix('builtin:sunsky: ')}") from None
    return values


def parse_builtin(spec: str):
    """``builtin:NAME[?key=value&...]`` -> the source object (a ConcentratedSource)."""
    name, options = _split(spec)
    if name == "test":
        if options:
            raise InputError(f"{spec}: builtin:test takes no options")
        return test_source()
    if name == "sunsky":
        return sunsky_source(**sunsky_options(spec))
    raise InputError(unknown_choice("builtin source", spec, (f"builtin:{n}" for n in BUILTINS)))


def check_source(spec) -> None:
    """Raise InputError unless ``spec`` names a source that exists (without loading a file)."""
    if not os.fspath(spec).strip():
        raise InputError("the source is empty; give a map file or builtin:NAME")
    if is_builtin(spec):
        name, _ = _split(spec)
        if name == "sunsky":
            sunsky_options(spec)
        elif name not in BUILTINS:
            raise InputError(unknown_choice("builtin source", spec, (f"builtin:{n}" for n in BUILTINS)))
    elif not os.path.isfile(os.fspath(spec)):
        raise InputError(f"{spec}: no such map file")


def is_builtin(spec) -> bool:
    return isinstance(spec, str) and spec.startswith("builtin:")


def sun_panorama_texels(rows: int, axis, radiance: float, half_angle: float, sky: float = 1.0):
    """Texels (1, rows, 2 rows, 3) float32 of a lat-long map (Mitsuba's grid) of a uniform sky
    plus a sun disc of ``radiance`` and ``half_angle`` (rad) about unit ``axis`` (map frame),
    each texel holding the sun's exact share of it to 32 x 32 points (Jacobian-weighted): a
    sun at any sub-texel position, for tests and benchmarks."""
    import numpy as np

    from ..param.latlong import LatLong

    axis = np.asarray(axis, dtype=np.float64)
    h, w = rows, 2 * rows
    ub, vb = LatLong().texel_bounds((h, w))
    # only the rows within a degree of the sun hold any of it
    theta_sun = math.acos(float(np.clip(axis[1], -1.0, 1.0)))
    reach = half_angle + math.radians(1.0)
    near = np.flatnonzero((np.pi * vb[1:] > theta_sun - reach) & (np.pi * vb[:-1] < theta_sun + reach))
    s = (np.arange(32) + 0.5) / 32
    u = (ub[:-1, None] + np.diff(ub)[:, None] * s).ravel()
    v = (vb[near][:, None] + np.diff(vb)[near][:, None] * s).ravel()
    theta, phi = np.pi * v[:, None], 2 * np.pi * u[None, :]
    d = np.stack([np.sin(phi) * np.sin(theta), np.cos(theta) + 0 * phi, -np.cos(phi) * np.sin(theta)], -1)
    inside = (d @ axis >= math.cos(half_angle)).reshape(near.size, 32, w, 32)
    weight = np.broadcast_to(np.sin(theta), d.shape[:2]).reshape(near.size, 32, w, 32)
    cover = (inside * weight).sum(axis=(1, 3)) / np.maximum(weight.sum(axis=(1, 3)), 1e-30)
    texels = np.full((1, h, w, 3), sky, np.float32)
    texels[0, near] += (radiance * cover)[..., None].astype(np.float32)
    return texels
