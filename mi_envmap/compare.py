"""``mi-envmap compare``: ground truth against every parameterization and way of using it.

Given a Mitsuba scene with an environment and shiny (conductor) objects:

* **ground truth**: the stock ``path`` integrator, the real conductor BSDFs, and the
  environment exactly as its source gives it: Mitsuba's ``envmap`` on a lat-long file
  (our emitter on the full-resolution file of another parameterization), Mitsuba's own
  ``sunsky`` for ``builtin:sunsky``, the analytic function for ``builtin:test``;
* **configurations**, one per parameterization and mode, all at the same stored texel
  count (that of a cube map of ``res`` texels along a face edge, disc corners included):
  ``emitter`` (the environment replaced by our ``<param>_envmap``), ``reflectmap`` (the
  shiny objects switched to the ``reflectmap`` BSDF, the environment as in the ground
  truth), ``dynamic`` (``reflectmap`` with a map captured from each object's centre).

**The scene as written.** The source (``--source``, default the scene's own: its map
file or ``source``, ``builtin:sunsky?...`` for a ``sunsky``) replaces the radiance of the
scene's environment emitter and nothing else: the ground truth and every configuration
light the scene through that emitter's frame and scale (:class:`SceneEnvironment`, read by
:func:`scene_environment`), keep its id and its place in the file, and a lat-long file
stays in Mitsuba's own ``envmap``. Per emitter type:

* ``envmap``, ``<name>_envmap``, ``analytic_envmap``: ``to_world``, ``scale`` and
  ``mis_compensation`` are kept (a map's ``convention`` goes into the frame; an
  ``analytic_envmap``'s ``resolution`` and ``samples``, the bake its sampling follows, stay
  in the ground truth, the same emitter); ``filename``, ``source``, ``resolution``,
  ``samples``, ``layout`` and ``filter`` make the radiance that the source replaces (the
  configurations' maps are compare's, at its texel budget and ``--filter``);
* ``sunsky``: its frame is its ``to_world`` turned so that a source's +Y is sunsky's
  zenith (+Z); its ``sun_scale`` and ``sky_scale``, which must be equal, are the scale;
  without ``--source`` its ``sun_direction`` (in that frame) and ``turbidity`` make
  ``builtin:sunsky``, so the ground truth is the scene's own sunsky;
* ``constant``: no frame, no scale; its ``radiance`` is what ``--source`` (required) replaces.

Any other parameter (``sampling_weight``, sunsky's time and place without ``--source``,
``albedo``, ...), a ``to_world`` that is not a rotation or mirror, different sunsky scales,
a map file that compare would read otherwise than its emitter does (a ``layout`` or a
parameterization its header does not record), an emitter type at the top of the scene that
compare does not know, or two environments: one line, exit 2 (:func:`scene_environment`,
:func:`check_scene_map`, :func:`check_one_environment`). The flicker frames turn the
environment by their angle about the *world's* +Y, after the scene's own ``to_world``
(``R_y(angle) to_world``), the same turn under every frame; seams and the concentrated
region are found in the environment's frame. The scene's ``<include>``s are expanded for
editing (:func:`mi_envmap.mitsuba.scene.read_scene_xml`) and its ``<default>``s and ``$``
parameters resolved as Mitsuba resolves them.

**Seed pairs.** Everything is rendered for K = ``seeds`` independent *seed pairs*: pair k
renders the ground truth and every configuration with the same seed (common random
numbers), and a second ground truth with a seed of its own (the noise floor); the
dynamic mode captures its maps anew for every pair, with a third seed, so that the
pairs stay independent. ``--seed S`` owns the Mitsuba seeds ``S * SEED_BLOCK`` to
``(S + 1) * SEED_BLOCK - 1`` (:func:`pair_seeds`): two values of ``--seed`` never share
a seed. From the K pairs (:mod:`mi_envmap.measure.stats`): ``rmse`` and ``relmse`` are the
unbiased squared-bias estimates S (``rmse`` read as ``sqrt(max(S, 0))``, ``relmse`` as
``max(S, 0)``, with S itself kept as ``signed``; S <= 0 is ``below_noise``, shown as its
upper bound), in which the noise cancels in expectation; the aliasing figures likewise
(:data:`mi_envmap.measure.figures.FIGURES` says how each is estimated); the other image metrics are means over the pairs (noise
included, flagged ``unbiased: false``); every one with its 95 % jackknife interval over
the pairs and its verdict (:func:`mi_envmap.measure.stats.verdict`: resolved, indistinguishable
from the truth below :data:`INDISTINGUISHABLE` of the truth's RMS, or unresolved). The
noise floor is the same estimates on (second truth, truth). The
direction-space error is :func:`mi_envmap.measure.directions.direction_error`: no noise, the
same for every seed; it is the map's against its source in the source's own radiance and
frame (the scene's scale not applied; its relative figures are the same either way).

**Regions.** Every image estimate is given over all pixels (``total``), over the pixels
that see a concentrated source (``concentrated``: :func:`concentrated_mask`, from the
source's cones: a ConcentratedSource's own, :func:`mi_envmap.measure.directions.bright_cones`'s
stated rule for a map file) and over the others (``rest``); a region without pixels is
None (``statistics.regions``: ``"pixels": None, "empty": "no pixels"``); the
direction-space error likewise, from one partition of its quadrature.

**Rankings.** Per mode, region and headline metric (:data:`HEADLINE`):
:func:`mi_envmap.measure.stats.rank` over that mode's configurations on the same seed pairs,
``A < B`` only where the Holm-corrected paired difference is significant; an unbiased
estimate whose interval's upper end lies below (:data:`INDISTINGUISHABLE` x the truth's
RMS)^2 (:func:`verdict_thresholds`) is "indistinguishable from the truth" and not
ranked; an unresolved one (its interval merely wide) is ranked like the others.

:func:`run` is its stages in turn, each callable on its own: :func:`prepare` (every
check, before any render), :func:`render_references` and :func:`reference_results` (the
ground truth), :func:`compare_configuration` for each (parameterization, mode) cell
(:func:`render_configuration`, :func:`measure_pairs`, :func:`aliasing_figures`,
:func:`direction_error`, the images), :func:`rank_configurations`, then the report
(:func:`mi_envmap.report.write_report`).

**What a caller reads** (``run(settings).results``, also ``report.json``; stable)::

    results["statistics"] = {"pairs": K, "seeds": [...], "floor_seeds": [...],
                             "method": "jackknife", "level": 0.95, "headline": [...],
                             "regions": {"concentrated": {"pixels": n, "cones": [...], ...}, ...}}
                             # "pixels": None, "empty": "no pixels" for a region without pixels
    results["configurations"][i] = {
        "name": "cube-emitter", "param": "cube", "mode": "emitter", "filter": "bilinear",
        "resolution": 23, "texels": 3174,                 # stored texel count
        "estimates": {"total": {METRIC: E, ...},          # every image metric
                      "concentrated": {...} or None,      # None: no pixel sees a sun
                      "rest": {...} or None,
                      "seam": {"rmse": E} or None},
        "direction": {"total": D, "concentrated": D, "rest": D} or None,   # None: dynamic
        "metrics": {"seam_pixel_share": x, "seam_error_share": x},
        "images": {...}}
    E = {"value": v, "low": lo, "high": hi, "kind": "squared_bias" | "relative_squared_bias"
         | "pair_mean" | "pair_values", "unbiased": bool,
         "verdict": "resolved" | "indistinguishable" | "unresolved", "reason": str,
         "signed": {"value", "low", "high"}, "below_noise": bool}   # the last two: unbiased ones
    D = {"rmse": ..., "relative": ..., "solid_angle": ..., "squared_error": ...,
         "squared_radiance": ...} or None for a region without directions
         (mi_envmap.measure.directions.RegionError; relative = sqrt(squared_error / the sphere's
         squared radiance), so the parts add in quadrature to the total)
    results["noise_floor"] = {"estimates": {region: {METRIC: E}}}
    results["rankings"] = {mode: {region: {METRIC: mi_envmap.measure.stats.Ranking.to_dict()}}}

METRIC is a name of :data:`mi_envmap.measure.figures.FIGURES`; the headline ones are :data:`HEADLINE`
(``figures.RANKED``).
"""

from __future__ import annotations

import copy
import functools
import gc
import math
import os
import platform
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field, replace
from pathlib import Path

import drjit as dr
import mitsuba as mi
import numpy as np

from .measure import aliasing, heatmap, metrics, directions, stats
from . import io, report
from . import param as params
from .mitsuba.camera import camera_rays
from .errors import InputError, unknown_choice
from .measure.figures import FIGURES, RANKED, definition, in_scope
from .kernels import FILTERS
from .limits import MAX_RESOLUTION, check_grid, check_render
from .param.cube import CubeMap
from .param.latlong import LatLong
from .mitsuba.scene import read_scene_xml

MODES = ("emitter", "reflectmap", "dynamic")
#: The package's map emitters: plugin name -> parameterization.
_MAP_PLUGINS = {p.plugin_name: name for name, p in params.PARAMETERIZATIONS.items()}
#: sunsky's parameters that make its sun and sky (what a --source replaces).
SUNSKY_MODEL = ("turbidity", "albedo", "sun_direction", "sun_aperture", "latitude", "longitude", "timezone",
                "year", "month", "day", "hour", "minute", "second")
#: Per environment type that compare recognises (and replaces) at the top of a scene, the
#: parameters it reads: those it carries over (to_world, scale, mis_compensation; a map's
#: convention and sunsky's zenith go into the frame, sunsky's sun_scale and sky_scale into
#: the scale) and those of the radiance that the source replaces. It refuses any other.
ENVIRONMENT_PARAMETERS = {
    "envmap": ("filename", "to_world", "scale", "mis_compensation"),
    "analytic_envmap": ("source", "resolution", "samples", "to_world", "scale", "mis_compensation"),
    **{plugin: ("filename", "layout", "source", "resolution", "samples", "filter", "to_world", "convention",
                "scale", "mis_compensation") for plugin in _MAP_PLUGINS},
    "constant": ("radiance",),
    "sunsky": (*SUNSKY_MODEL, "to_world", "sun_scale", "sky_scale"),
}
ENVIRONMENT_TYPES = set(ENVIRONMENT_PARAMETERS)
#: The other emitters a scene may hold at its top (left as they are in every render).
OTHER_EMITTER_TYPES = ("point", "spot", "directional", "projector")
SHINY_TYPES = ("conductor", "roughconductor")
#: Pixels whose environment direction lies within this many texel angles of a seam.
SEAM_TEXELS = 2.0
#: A concentrated source's pixels: those whose environment direction lies within its cone
#: widened by this many texels of the coarsest map there (a baked sun spreads over the
#: texels it touches, a bilinear lookup over one more) and by the pixel's own footprint.
SUN_TEXELS = 2.0
#: Fewest seed pairs: the jackknife of the relative squared bias leaves one of K >= 4 out.
MIN_SEEDS = 4
#: Mitsuba seeds owned by one value of --seed: the pairs' from the start of the block, the
#: dynamic mode's captures' from a quarter, the noise floor's second truths from half way.
SEED_BLOCK = 1 << 12
#: Largest --seed (Mitsuba seeds are 32-bit).
MAX_SEED = (1 << 32) // SEED_BLOCK - 1
#: Image regions of every estimate (:func:`concentrated_mask`).
REGIONS = ("total", "concentrated", "rest")
#: The metrics of the terminal table and of the rankings.
#: "Indistinguishable from the truth": an unbiased estimate whose interval's upper end lies
#: below this fraction of the signal (of the truth's RMS over the region; 1 for relmse).
INDISTINGUISHABLE = 0.01
#: Interval method and level of every estimate (mi_envmap.measure.stats).
INTERVAL = stats.DEFAULT_METHOD
LEVEL = stats.DEFAULT_LEVEL


@dataclass
class Settings:
    """Every setting of a comparison (the CLI's options)."""

    scene: str
    out: str
    params: tuple = tuple(params.PARAMETERIZATIONS)
    modes: tuple = ("emitter", "reflectmap")
    res: int = 64
    filter: str = "bilinear"
    spp: int = 64
    seed: int = 0
    #: K, the independent seed pairs
    seeds: int = 4
    source: str | None = None
    width: int | None = None
    height: int | None = None
    frames: int = 3
    frame_step: float = 0.5
    capture_spp: int = 64
    force: bool = False
    variant: str | None = None

    @property
    def frame_spp(self) -> int:
        """Samples per pixel of the flicker frames (same seed in every frame)."""
        return max(4, self.spp // 8)

    def as_dict(self):
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.__dict__.items()}


def pair_seeds(settings: Settings, role: str = "pair") -> list[int]:
    """The K Mitsuba seeds of one role: ``'pair'`` (the ground truth and the
    configurations of pair k), ``'capture'`` (the dynamic mode's maps of pair k) or
    ``'floor'`` (pair k's second ground truth); all in ``--seed``'s own block of
    :data:`SEED_BLOCK` seeds, none shared between roles or values of ``--seed``."""
    offset = {"pair": 0, "capture": SEED_BLOCK // 4, "floor": SEED_BLOCK // 2}[role]
    return [settings.seed * SEED_BLOCK + offset + k for k in range(settings.seeds)]


# ----------------------------------------------------------------------------- XML edits
def _prop(element: ET.Element, name: str):
    for child in element:
        if child.get("name") == name:
            return child.get("value")
    return None


def _environment_elements(root: ET.Element) -> list[ET.Element]:
    return [e for e in root if e.tag == "emitter" and e.get("type") in ENVIRONMENT_TYPES]


def _substitute(value: str, root: ET.Element) -> str:
    """``$name`` replaced by the scene's ``<default name=... value=...>``."""
    for d in root.findall("default"):
        value = value.replace(f"${d.get('name')}", d.get("value", ""))
    return value


def check_one_environment(root: ET.Element, scene_path: str) -> None:
    """InputError for a scene with several environment emitters (Mitsuba refuses them) or
    with an emitter at its top that compare does not know (it could be an environment)."""
    unknown = [e.get("type") for e in root if e.tag == "emitter"
               and e.get("type") not in ENVIRONMENT_TYPES | set(OTHER_EMITTER_TYPES)]
    if unknown:
        raise InputError(f"{scene_path}: compare does not know the emitter type {unknown[0]!r}; it knows the "
                         f"environments {', '.join(sorted(ENVIRONMENT_TYPES))} and {', '.join(OTHER_EMITTER_TYPES)}")
    envs = _environment_elements(root)
    if len(envs) > 1:
        kinds = ", ".join(repr(e.get("type")) for e in envs)
        raise InputError(f"{scene_path}: the scene has {len(envs)} environment emitters ({kinds}); "
                         "a scene takes one")


def _rotation_matrix(axis, angle: float) -> np.ndarray:
    """3 x 3 matrix of Mitsuba's own rotation by ``angle`` degrees about ``axis``."""
    return np.array(mi.ScalarTransform4f().rotate(axis, angle).matrix, dtype=np.float64)[:3, :3]


#: sunsky's own frame has its zenith on +Z, a source's on +Y: a source's frame in the world is
#: sunsky's to_world times this rotation about X by +90 degrees (+Y to +Z), so that
#: builtin:sunsky's own sunsky (to_world: rotate x -90) has the world's frame.
_SUNSKY_ZENITH = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


@dataclass(frozen=True)
class SceneEnvironment:
    """The scene's environment emitter as compare carries it into the ground truth and every
    configuration (the module docstring's "The scene as written"): a source lights the scene
    through this frame and scale. The default is a scene without an environment."""

    #: the emitter's type, None where the scene has none
    kind: str | None = None
    #: its id (the emitter that replaces it keeps it)
    id: str | None = None
    #: (3, 3) the source's frame (its +Y up) -> world: to_world, with the map's convention or
    #: sunsky's zenith turn (a rotation, or a mirror)
    frame: np.ndarray = field(default_factory=lambda: np.eye(3))
    #: the factor on the radiance (``scale``; sunsky: its common sun_scale and sky_scale)
    scale: float = 1.0
    mis_compensation: bool = False
    #: an analytic_envmap's resolution and samples (the bake its sampling follows), which the
    #: ground truth, the same emitter, keeps
    sampling: tuple = ()

    def world_frame(self, angle: float = 0.0) -> np.ndarray:
        """(3, 3) the frame turned by ``angle`` degrees about the world's +Y (a flicker frame)."""
        return _rotation_matrix([0, 1, 0], angle) @ self.frame

    def to_world(self, angle: float = 0.0, extra: np.ndarray | None = None) -> ET.Element:
        """``<transform name="to_world">`` of :meth:`world_frame` (times ``extra`` on the right)."""
        m = np.eye(4)
        m[:3, :3] = self.world_frame(angle) @ (np.eye(3) if extra is None else extra)
        return _element("transform", {"name": "to_world"},
                        [_element("matrix", {"value": " ".join(repr(float(v)) for v in m.ravel())})])

    def children(self, angle: float = 0.0) -> list[ET.Element]:
        """The frame, scale and sampling an environment plugin of ours is given."""
        return [self.to_world(angle), _element("float", {"name": "scale", "value": repr(self.scale)}),
                _element("boolean", {"name": "mis_compensation", "value": str(self.mis_compensation).lower()})]

    def axis_to_world(self, axis) -> tuple[float, float, float]:
        """A direction of the source's frame (a cone's axis) in the world."""
        d = self.frame @ np.asarray(axis, dtype=np.float64)
        return tuple(float(v) for v in d / np.linalg.norm(d))

    def directions_to_map(self, d: np.ndarray) -> np.ndarray:
        """(..., 3) world directions in the source's frame (unit)."""
        m = d @ np.linalg.inv(self.frame).T
        return m / np.linalg.norm(m, axis=-1, keepdims=True)


def _number(env: ET.Element, root: ET.Element, name: str, default: float, scene_path: str) -> float:
    value = _prop(env, name)
    if value is None:
        return default
    try:
        number = float(_substitute(value, root))
    except ValueError:
        raise InputError(f"{scene_path}: the {env.get('type')!r} environment's {name!r} is not a number: "
                         f"{value!r}") from None
    if not (math.isfinite(number) and number >= 0.0):
        raise InputError(f"{scene_path}: the {env.get('type')!r} environment's {name!r} must be finite and "
                         f">= 0, got {number}")
    return number


def _sunsky_scale(env: ET.Element, root: ET.Element, scene_path: str) -> float:
    """sunsky's sun_scale and sky_scale as one scale (InputError where they differ)."""
    sun, sky = (_number(env, root, name, 1.0, scene_path) for name in ("sun_scale", "sky_scale"))
    if sun != sky:
        raise InputError(f"{scene_path}: the sunsky environment's sun_scale {sun:g} and sky_scale {sky:g} differ; "
                         "compare carries one scale over (a source has no sun and sky to scale apart)")
    return sun


def _frame(env: ET.Element, root: ET.Element, scene_path: str) -> np.ndarray:
    """The source's frame in the world (:attr:`SceneEnvironment.frame`)."""
    from .mitsuba.scene import xml_transform
    transform = next((c for c in env if c.tag == "transform" and c.get("name") == "to_world"), None)
    try:
        frame = xml_transform(root, transform)[:3, :3]
    except InputError as e:
        raise InputError(f"{scene_path}: the {env.get('type')!r} environment's {e}") from None
    if abs(abs(np.linalg.det(frame)) - 1.0) > 1e-4 or not np.allclose(frame @ frame.T, np.eye(3), atol=1e-4):
        raise InputError(f"{scene_path}: the {env.get('type')!r} environment's to_world is not a rotation "
                         "(or a mirror): an environment is a set of directions")
    kind = env.get("type")
    if kind == "sunsky":
        return frame @ _SUNSKY_ZENITH
    convention = _prop(env, "convention")
    if kind in _MAP_PLUGINS and convention is not None:
        p = params.get(_MAP_PLUGINS[kind])
        convention = _substitute(convention, root)
        if convention != "mitsuba" and convention not in p.conventions:
            raise InputError(f"{scene_path}: the {kind} environment's convention {convention!r} is not one of "
                             f"{', '.join(['mitsuba', *p.conventions])}")
        if convention != "mitsuba":
            frame = frame @ np.asarray(p.conventions[convention], dtype=np.float64)[:3, :3]
    return frame


def scene_environment(root: ET.Element, scene_path: str) -> SceneEnvironment:
    """The scene's environment as compare carries it over (:class:`SceneEnvironment`).

    Raises
    ------
    InputError
        One line naming the first parameter of the emitter that compare cannot carry over
        (:data:`ENVIRONMENT_PARAMETERS`), or a frame or scale it cannot use.
    """
    check_one_environment(root, scene_path)
    envs = _environment_elements(root)
    if not envs:
        return SceneEnvironment()
    env = envs[0]
    kind = env.get("type")
    accepted = ENVIRONMENT_PARAMETERS[kind]
    for child in env:
        name = child.get("name")
        if name not in accepted:
            what = repr(name) if name else f"<{child.tag}>"
            raise InputError(f"{scene_path}: compare cannot carry the {kind} environment's {what} over into the "
                             f"ground truth and its configurations; it takes {', '.join(accepted)}")
    scale = _sunsky_scale(env, root, scene_path) if kind == "sunsky" else _number(env, root, "scale", 1.0, scene_path)
    mis = _substitute(_prop(env, "mis_compensation") or "false", root).strip().lower() == "true"
    sampling = tuple(copy.deepcopy(c) for c in env if kind == "analytic_envmap" and c.get("name") in
                     ("resolution", "samples"))
    return SceneEnvironment(kind, env.get("id"), _frame(env, root, scene_path), scale, mis, sampling)


def _vector(env: ET.Element, root: ET.Element, name: str) -> np.ndarray:
    """A ``<vector>`` parameter (``value="x, y, z"`` or ``x=.. y=.. z=..``) as numbers."""
    e = next(c for c in env if c.get("name") == name)
    if e.get("value") is not None:
        parts = _substitute(e.get("value"), root).replace(",", " ").split()
    else:
        parts = [_substitute(e.get(axis, "0"), root) for axis in "xyz"]
    return np.array([float(v) for v in parts], dtype=np.float64)


def _sunsky_source(env: ET.Element, root: ET.Element, scene_path: str) -> str:
    """``builtin:sunsky?...`` of the scene's sunsky: its sun_direction in the source's frame
    (:attr:`SceneEnvironment.frame`) as elevation and azimuth, its turbidity."""
    from .maps.sources import SUNSKY_DEFAULTS
    given = [c.get("name") for c in env if c.get("name") in SUNSKY_MODEL]
    other = [name for name in given if name not in ("sun_direction", "turbidity")]
    if other or "sun_direction" not in given:
        what = f"its {other[0]!r}" if other else "no sun_direction"
        raise InputError(f"{scene_path}: the sunsky environment has {what}; compare makes builtin:sunsky from a "
                         "sunsky's sun_direction and turbidity only: give those, or --source")
    d = np.linalg.inv(_frame(env, root, scene_path)) @ _vector(env, root, "sun_direction")
    d /= np.linalg.norm(d)
    elevation = math.degrees(math.asin(float(np.clip(d[1], -1.0, 1.0))))
    azimuth = math.degrees(math.atan2(d[0], -d[2]))
    turbidity = _number(env, root, "turbidity", SUNSKY_DEFAULTS["turbidity"], scene_path)
    return f"builtin:sunsky?elevation={elevation:.9g}&azimuth={azimuth:.9g}&turbidity={turbidity:.9g}"


def scene_source(root: ET.Element, scene_path: str) -> str:
    """The source specification of the scene's environment: its map file or ``source``, or
    ``builtin:sunsky?...`` for a sunsky (:func:`_sunsky_source`)."""
    check_one_environment(root, scene_path)
    envs = _environment_elements(root)
    if not envs:
        raise InputError(f"{scene_path}: the scene has no environment emitter; give --source")
    env = envs[0]
    kind = env.get("type")
    base = os.path.dirname(os.path.abspath(scene_path))
    if kind == "sunsky":
        return _sunsky_source(env, root, scene_path)
    if kind == "envmap" or kind.endswith("_envmap"):
        spec = _prop(env, "source") or _prop(env, "filename")
        spec = _substitute(spec, root) if spec else spec
        if spec:
            return spec if spec.startswith("builtin:") or os.path.isabs(spec) else os.path.join(base, spec)
    raise InputError(f"{scene_path}: cannot tell the source of its {kind!r} environment; give --source")


def check_scene_map(root: ET.Element, scene_path: str, spec: str) -> None:
    """InputError where the scene's own map file reads otherwise than its emitter reads it: compare
    reads a source by its header or size alone (its ``layout`` and parameterization unseen)."""
    envs = _environment_elements(root)
    kind = envs[0].get("type") if envs else None
    if kind not in _MAP_PLUGINS and kind != "envmap" or spec.startswith("builtin:"):
        return
    want = _MAP_PLUGINS.get(kind, LatLong.name)  # Mitsuba's envmap reads lat-long
    layout = _prop(envs[0], "layout")
    try:
        mf = io.read_map(spec)
    except InputError as e:
        raise InputError(f"{scene_path}: compare reads the environment's map by its header or size alone, and "
                         f"{e}; write it with its parameterization recorded (mi-envmap convert)") from None
    layout = _substitute(layout, root) if layout else None
    if mf.param != want or (layout is not None and io.read_map(spec, want, layout).layout != mf.layout):
        raise InputError(f"{scene_path}: the {kind} environment reads {spec} as {want}"
                         f"{'' if layout is None else f' ({layout})'}, compare as {mf.param} ({mf.layout}); "
                         "write it with its parameterization recorded (mi-envmap convert)")


def _element(tag: str, attrs: dict, children=()) -> ET.Element:
    e = ET.Element(tag, {k: str(v) for k, v in attrs.items()})
    for c in children:
        e.append(c)
    return e


def _string(name, value):
    return _element("string", {"name": name, "value": value})


def ground_truth_environment(spec: str, environment: SceneEnvironment, angle: float = 0.0) -> ET.Element:
    """The environment as its source gives it exactly, in the scene's frame and scale, turned
    by ``angle`` degrees about the world's +Y."""
    from .maps import sources
    if spec.startswith("builtin:sunsky"):
        options = sources.sunsky_options(spec)
        frame = environment.world_frame(angle)
        # sunsky takes its sun direction in the world, its sky in its to_world's frame
        d = frame @ np.array(sources.direction_from_angles(options["azimuth"], options["elevation"]))
        return _element("emitter", {"type": "sunsky"}, [
            environment.to_world(angle, _SUNSKY_ZENITH.T),
            _element("vector", {"name": "sun_direction", "x": d[0], "y": d[1], "z": d[2]}),
            _element("float", {"name": "turbidity", "value": options["turbidity"]}),
            *(_element("float", {"name": name, "value": repr(environment.scale)})
              for name in ("sun_scale", "sky_scale"))])
    if spec.startswith("builtin:"):
        return _element("emitter", {"type": "analytic_envmap"}, [_string("source", spec), *environment.children(angle),
                                                                 *copy.deepcopy(environment.sampling)])
    mf = io.read_map(spec)
    p = params.get(mf.param)
    kind = "envmap" if p.mitsuba_envmap else p.plugin_name  # Mitsuba's own plugin where it reads the file
    return _element("emitter", {"type": kind}, [_string("filename", os.path.abspath(spec)),
                                                *environment.children(angle)])


def configuration_environment(spec: str, param: str, resolution: int, filt: str, environment: SceneEnvironment,
                              angle: float = 0.0):
    return _element("emitter", {"type": f"{param}_envmap"}, [
        _string("source", spec), _element("integer", {"name": "resolution", "value": resolution}),
        _string("filter", filt), *environment.children(angle)])


def _top_level_copy(root: ET.Element) -> ET.Element:
    """A copy of ``root`` whose own children may be replaced, the elements below them
    shared with ``root`` (a deep copy of a scene of hundreds of shapes costs a second)."""
    out = ET.Element(root.tag, dict(root.attrib))
    out.text, out.tail = root.text, root.tail
    out.extend(list(root))
    return out


def replace_environment(root: ET.Element, env: ET.Element, environment: SceneEnvironment) -> ET.Element:
    """A copy of ``root`` with ``env`` in the place of its environment, under its id."""
    out = _top_level_copy(root)
    if environment.id is not None:
        env.set("id", environment.id)
    old = _environment_elements(out)
    index = list(out).index(old[0]) if old else len(out)
    for e in old:
        out.remove(e)
    out.insert(index, env)
    return out


def _shiny_bsdfs(root: ET.Element) -> list[tuple[ET.Element, ET.Element]]:
    """(shape, bsdf) pairs of the shapes whose BSDF is a conductor (inline or referenced)."""
    by_id = {b.get("id"): b for b in root.iter("bsdf") if b.get("id")}
    pairs = []
    for shape in root.iter("shape"):
        for child in shape:
            bsdf = child if child.tag == "bsdf" else by_id.get(child.get("id")) if child.tag == "ref" else None
            if bsdf is not None and bsdf.get("type") in SHINY_TYPES:
                pairs.append((shape, child))
    return pairs


def _reflectmap_element(bsdf: ET.Element, map_children) -> ET.Element:
    children = list(map_children)
    for c in bsdf:
        name = c.get("name")
        if name in ("material", "eta", "k", "specular_reflectance"):
            children.append(copy.deepcopy(c))
        elif name == "alpha" and bsdf.get("type") == "roughconductor":
            children.append(_element("float", {"name": "roughness", "value": c.get("value")}))
    if bsdf.get("type") == "roughconductor" and _prop(bsdf, "alpha") is None:
        children.append(_element("float", {"name": "roughness", "value": 0.1}))  # Mitsuba's default
    return _element("bsdf", {"type": "reflectmap"}, children)


def switch_to_reflectmap(root: ET.Element, maps) -> ET.Element:
    """A copy of ``root`` with every conductor replaced by ``reflectmap``; ``maps(shape_id)``
    gives the map's XML children for each shiny shape."""
    out = copy.deepcopy(root)
    by_id = {b.get("id"): b for b in out.iter("bsdf") if b.get("id")}
    for shape, child in _shiny_bsdfs(out):
        bsdf = by_id[child.get("id")] if child.tag == "ref" else child
        index = list(shape).index(child)
        shape.remove(child)
        shape.insert(index, _reflectmap_element(bsdf, maps(shape.get("id"))))
    return out


# ----------------------------------------------------------------------------- rendering
class _Renderer:
    """Loads edited scenes (relative paths from the scene's folder) and renders them.

    The last scene loaded is kept and given again for the same XML (a truth's pair, floor
    and pixel-centre renders and its masks, a configuration's pairs and pixel centres), and
    dropped before another loads: Dr.Jit compiles every live emitter into a render's
    kernel, so no two are alive at once. :meth:`release` drops it."""

    def __init__(self, scene_path: str, settings: Settings):
        self.scene_path = scene_path
        self.settings = settings
        self._loaded = None  # (XML text, scene)

    def load(self, root: ET.Element, spp=None):
        from .mitsuba.scene import load_xml
        root = _top_level_copy(root)
        sensor = root.find("sensor")
        if sensor is not None:  # the only element edited below the top level
            root[list(root).index(sensor)] = copy.deepcopy(sensor)
        if root.find("integrator") is None:
            root.insert(0, _element("integrator", {"type": "path"}))
        self._set_film(root, spp)
        key = ET.tostring(root, encoding="unicode")
        if self._loaded is None or self._loaded[0] != key:
            self.release()
            self._loaded = (key, load_xml(root, self.scene_path))
        return self._loaded[1]

    def release(self) -> None:
        """Drop the scene kept for the next load."""
        self._loaded = None
        gc.collect()

    def _set_film(self, root, spp):
        sensor = root.find("sensor")
        if sensor is None:
            raise InputError(f"{self.settings.scene}: the scene has no sensor")
        film = sensor.find("film")
        if film is None:
            film = _element("film", {"type": "hdrfilm"})
            sensor.append(film)
        for key, value in (("width", self.settings.width), ("height", self.settings.height)):
            if value:
                for c in list(film):
                    if c.get("name") == key:
                        film.remove(c)
                film.append(_element("integer", {"name": key, "value": value}))
        for c in list(film):
            if c.tag == "rfilter":
                film.remove(c)
        film.append(_element("rfilter", {"type": "box"}))
        for c in list(sensor):
            if c.tag == "sampler":
                sensor.remove(c)
        sensor.append(_element("sampler", {"type": "independent"}, [
            _element("integer", {"name": "sample_count", "value": spp or self.settings.spp})]))

    def render(self, root, seeds, spp=None) -> np.ndarray:
        """The scene loaded once and rendered with each seed: (len(seeds), H, W, 3) float32."""
        from .errors import naming
        scene = self.load(root, spp)
        out = []
        with naming(self.scene_path):
            for seed in seeds:
                out.append(np.array(mi.render(scene, seed=seed), dtype=np.float32)[..., :3])
        return np.stack(out)

    def render_centres(self, root, seeds) -> np.ndarray:
        """The pixel-centre render, as a rasterizer's camera sees the scene: every one of
        the ``spp`` samples of a pixel through its centre (with the pixel's ray
        differentials), the light transport sampled by the scene's integrator as in
        :meth:`render`, so that its mean is the radiance through the centre and its noise
        is independent across seeds. (len(seeds), H, W, 3) float32."""
        from .errors import naming
        scene = self.load(root)
        sensor = scene.sensors()[0]
        ray, (height, width) = camera_rays(sensor, differential=True)
        spp = self.settings.spp
        lanes = dr.arange(mi.UInt32, height * width * spp) // spp
        ray = dr.gather(type(ray), ray, lanes)
        out = []
        with naming(self.scene_path):
            for seed in seeds:
                sampler = sensor.sampler().clone()
                sampler.seed(seed, height * width * spp)
                radiance, _, _ = scene.integrator().sample(scene, sampler, ray)
                samples = np.array(radiance, dtype=np.float64)[:3].T
                out.append(samples.reshape(height, width, spp, 3).mean(axis=2).astype(np.float32))
        return np.stack(out)


def _environment_directions(scene) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per pixel centre, the environment direction it sees: the mirror direction where the
    camera ray hits a shiny (delta or glossy, not diffuse) surface, the ray itself where it
    misses. (H, W, 3) unit directions, (H, W) shiny, (H, W) background."""
    ray, (h, w) = camera_rays(scene.sensors()[0])
    si = scene.ray_intersect(ray)
    flags = si.bsdf(ray).flags()
    shiny = si.is_valid() & (mi.has_flag(flags, mi.BSDFFlags.Delta) | mi.has_flag(flags, mi.BSDFFlags.Glossy)) \
        & ~mi.has_flag(flags, mi.BSDFFlags.Diffuse)
    wi = -ray.d
    mirror = 2.0 * dr.dot(wi, si.sh_frame.n) * si.sh_frame.n - wi
    d = dr.normalize(dr.select(shiny, mirror, ray.d))
    return (np.array(d, dtype=np.float64).T.reshape(h, w, 3), np.array(shiny).reshape(h, w),
            np.array(~si.is_valid()).reshape(h, w))


def emitters_visible(root: ET.Element) -> bool:
    """Whether the camera sees the environment where its rays miss: not where the scene's
    integrator hides emitters (``hide_emitters``), whose background is black."""
    integrator = root.find("integrator")
    hidden = _prop(integrator, "hide_emitters") if integrator is not None else None
    return _substitute(hidden, root).strip().lower() != "true" if hidden else True


def seam_masks(scene, param_names, texel_angles, include_background=True,
               environment: SceneEnvironment | None = None) -> dict[str, np.ndarray]:
    """Per parameterization, the pixels that see the environment across one of its seams:
    whose environment direction lies near the seam, the mirror direction where the camera
    ray hits a shiny (delta or glossy, not diffuse) surface and, with
    ``include_background`` (the emitter mode, where the camera sees the environment:
    :func:`emitters_visible`), the camera ray itself where it misses. Background that the
    camera does not see, and diffuse surfaces, are never in it. The seams are those of
    the map in ``environment``'s frame (default: the world's)."""
    d, shiny, background = _environment_directions(scene)
    d = (environment or SceneEnvironment()).directions_to_map(d)
    relevant = (shiny | background) if include_background else shiny
    h, w = shiny.shape
    flat = mi.Vector3f(*(mi.Float(d[..., k].ravel().astype(np.float32)) for k in range(3)))
    out = {}
    for name in param_names:
        p = params.get(name)
        near_seam = np.array(p.seam_distance(flat) < SEAM_TEXELS * texel_angles[name])
        near_singular = np.array(p.singular_distance(flat) < p.singular_zone)
        out[name] = relevant & (near_seam | near_singular).reshape(h, w)
    return out


def _pixel_footprint(d: np.ndarray, kind: np.ndarray) -> np.ndarray:
    """(H, W) half the largest angle (rad) between a pixel's direction and those of its
    4 neighbours of the same kind (shiny, background): how far the directions of the
    pixel's own area reach beyond its centre's."""
    reach = np.zeros(kind.shape)
    for axis in (0, 1):
        a = [slice(None)] * 2
        b = [slice(None)] * 2
        a[axis], b[axis] = slice(None, -1), slice(1, None)
        a, b = tuple(a), tuple(b)
        angle = np.arccos(np.clip(np.sum(d[a] * d[b], axis=-1), -1.0, 1.0))
        angle = np.where(kind[a] == kind[b], angle, 0.0)
        reach[a] = np.maximum(reach[a], angle)
        reach[b] = np.maximum(reach[b], angle)
    return 0.5 * reach


def concentrated_mask(scene, cones, widening) -> np.ndarray:
    """The pixels that see a concentrated source: those whose environment direction (the
    mirror direction on a shiny surface, the camera ray where it sees the environment;
    see :func:`seam_masks`) lies inside one of ``cones`` widened by ``widening`` (one
    angle per cone, rad) and by the pixel's own footprint (:func:`_pixel_footprint`).
    Pixels of diffuse surfaces, which a sun lights but which do not see it, are not in it;
    a glossy surface counts by its mirror direction, so its lobe's spread beyond the
    footprint is not either.

    Returns
    -------
    numpy.ndarray
        (H, W) bool.
    """
    d, shiny, background = _environment_directions(scene)
    kind = np.where(shiny, 1, np.where(background, 2, 0))
    footprint = _pixel_footprint(d, kind)
    mask = np.zeros(kind.shape, dtype=bool)
    for cone, extra in zip(cones, widening):
        axis = np.asarray(cone.axis, dtype=np.float64) / np.linalg.norm(cone.axis)
        angle = np.arccos(np.clip(d @ axis, -1.0, 1.0))
        mask |= angle <= cone.half_angle + extra + footprint
    return mask & (kind > 0)


# ----------------------------------------------------------------------------- estimates
class Pairs:
    """K seed pairs of a configuration (or of the second truths) and their ground truths,
    (K, H, W, 3) each, with the per-pair pixel maps of :mod:`mi_envmap.measure.metrics` computed
    once (FLIP and CIEDE2000 are the costly ones)."""

    def __init__(self, images: np.ndarray, truths: np.ndarray):
        self.images, self.truths = images, truths
        self._maps: dict = {}

    def maps(self, metric: str) -> np.ndarray:
        """(K, H, W) the pixel map of ``metric`` (a METRICS name) of every pair."""
        pixel_map = metrics.METRICS[metric].pixel_map
        if pixel_map not in self._maps:
            self._maps[pixel_map] = np.stack([pixel_map(c, g) for c, g in zip(self.images, self.truths)])
        return self._maps[pixel_map]

    def reductions(self, metric: str, mask: np.ndarray) -> np.ndarray:
        """(K,) the metric of every pair over the pixels of ``mask``."""
        reduce = metrics.METRICS[metric].reduce
        return np.array([reduce(m[mask]) for m in self.maps(metric)])


def _psnr_reading(estimate: stats.Estimate) -> stats.Estimate:
    """A mean tone-mapped squared error read as PSNR (decreasing: the ends swap)."""
    def psnr(x: float) -> float:
        return math.inf if x <= 0 else 10.0 * math.log10(1.0 / x)

    return stats.mapped_reading(estimate, psnr, decreasing=True)


#: How an estimate is read for the report, by :data:`mi_envmap.measure.figures.READINGS` name.
_READ = {"as_estimated": lambda e: e, "root": stats.rms_reading, "clamped": stats.clamped_reading,
         "psnr": _psnr_reading}
#: How an image metric's figure is estimated from K seed pairs over the pixels of a mask,
#: by :data:`mi_envmap.measure.figures.ESTIMATES` name: ``(figure, pairs, mask) -> stats.Summary``.
_SUMMARISE = {
    "squared_bias": lambda f, p, m: stats.squared_bias(p.images, p.truths, mask=m),
    "relative_squared_bias": lambda f, p, m: stats.relative_squared_bias(p.images, p.truths, mask=m),
    "pixel_mean": lambda f, p, m: stats.pair_mean(p.maps(f.metric), m),
    "pair_mean": lambda f, p, m: stats.pair_values(p.reductions(f.metric, m)),
}
#: The image-metric figures compare estimates from the pairs over each region, in report
#: order (the aliasing figures come from the pixel-centre and frame renders instead).
IMAGE_FIGURES = {name: f for name, f in in_scope("region").items() if f.metric is not None}
HEADLINE = RANKED


def _reading(name: str, summary: stats.Summary, threshold: float = math.nan,
             floor: stats.Summary | None = None) -> dict:
    """A summary as the results give it: {value, low, high, kind, unbiased, verdict,
    reason}, and for an unbiased estimate ``signed`` (the squared estimate and its
    interval as estimated, for averaging) and ``below_noise`` (it is <= 0: shown as its
    upper bound). ``threshold``: of :func:`mi_envmap.measure.stats.verdict`, in the summary's units."""
    raw = stats.interval(summary, INTERVAL, LEVEL)
    e = _READ[FIGURES[name].reading](raw)
    verdict = stats.verdict(raw, summary.unbiased, threshold,
                            None if floor is None or floor.unbiased else stats.interval(floor, INTERVAL, LEVEL))
    out = {"value": e.value, "low": e.low, "high": e.high, "kind": summary.kind, "unbiased": summary.unbiased,
           "verdict": verdict.kind, "reason": verdict.reason}
    if summary.unbiased:
        out.update(signed={"value": raw.value, "low": raw.low, "high": raw.high}, below_noise=raw.value <= 0.0)
    return out


def measure_pairs(pairs: Pairs, regions: dict) -> dict:
    """Every figure of :data:`IMAGE_FIGURES` over each region.

    Parameters
    ----------
    pairs : Pairs
    regions : dict of str to numpy.ndarray or None
        Region name -> (H, W) bool mask, None for a region without pixels.

    Returns
    -------
    dict
        Region -> {name: stats.Summary}, or None for a region without pixels.
    """
    return {region: None if mask is None else
            {name: _SUMMARISE[f.estimate](f, pairs, mask) for name, f in IMAGE_FIGURES.items()}
            for region, mask in regions.items()}


def readings(summaries: dict, thresholds: dict | None = None, floor: dict | None = None) -> dict:
    """:func:`measure_pairs`'s summaries as the results give them (region -> name -> E),
    their verdicts against ``thresholds`` (:func:`verdict_thresholds`) and, for the pair
    means, the noise ``floor``'s summaries (region -> name -> Summary)."""
    thresholds, floor = thresholds or {}, floor or {}
    return {region: None if by_name is None else
            {name: _reading(name, s, (thresholds.get(region) or {}).get(name, math.nan),
                            (floor.get(region) or {}).get(name)) for name, s in by_name.items()}
            for region, by_name in summaries.items()}


def verdict_thresholds(truths: np.ndarray, regions: dict) -> dict:
    """Region -> figure -> the threshold below which an unbiased estimate's upper end is
    "indistinguishable from the truth": (:data:`INDISTINGUISHABLE` x the truth's RMS over
    the region)^2 for the squared errors in image units (the truth's mean square without
    its noise: the cross-seed mean of g_k g_l), :data:`INDISTINGUISHABLE`^2 for relmse."""
    out = {}
    for region, mask in regions.items():
        if mask is None:
            continue
        signal = max(stats.squared_bias(truths, np.zeros_like(truths), mask=mask).value, 0.0)
        absolute = INDISTINGUISHABLE ** 2 * signal
        out[region] = {"rmse": absolute, "raster_aliasing_excess": absolute, "error_flicker": absolute,
                       "relmse": INDISTINGUISHABLE ** 2}
    return out


# ----------------------------------------------------------------------------- stages
@dataclass
class Outcome:
    """What :func:`run` returns: ``results``, the results structure (the module
    docstring's "What a caller reads", also ``report.json``), and ``paths``
    (``{"report": the report.html}``)."""

    results: dict
    paths: dict = field(default_factory=dict)


@dataclass
class Comparison:
    """A comparison whose checks are done: the scene, the source, the output folder."""

    settings: Settings
    #: the scene's XML
    root: ET.Element
    #: the environment's source: builtin:..., or the absolute path of a map file
    spec: str
    #: the source loaded (ConcentratedSource or EnvMap)
    source: object
    #: its concentrated light: the ConcentratedSource's cones, or bright_cones of a map file
    cones: list
    renderer: "_Renderer"
    folder: io.OutputFolder
    #: per parameterization, the resolution at the comparison's texel count
    resolutions: dict[str, int]
    #: the dynamic mode's captured maps: (shape id, parameterization, angle, seed) -> file
    captures: dict = field(default_factory=dict)
    #: direction-space errors, once per parameterization: name -> QuadratureError
    directions: dict = field(default_factory=dict)
    #: the scene's environment: the frame and scale every render lights the scene through
    environment: SceneEnvironment = field(default_factory=SceneEnvironment)
    #: the bake of each parameterization's map against a converged one: name -> envmap.bake_check
    bake_checks: dict = field(default_factory=dict)

    @property
    def out(self) -> Path:
        return self.folder.path

    @property
    def cells(self) -> list[tuple[str, str]]:
        """The (parameterization, mode) configurations, mode by mode."""
        return [(p, m) for m in self.settings.modes for p in self.settings.params]

    def truth(self, angle: float = 0.0) -> ET.Element:
        """The ground truth's scene, its environment turned by ``angle`` degrees."""
        return replace_environment(self.root, ground_truth_environment(self.spec, self.environment, angle),
                                    self.environment)


@dataclass
class References:
    """The ground truth's renders, K seed pairs each, and the pixel masks (from its first hits)."""

    #: (K, H, W, 3) pair k's truth, with pair k's seed
    images: np.ndarray
    #: (K, H, W, 3) pair k's second truth, with a seed of its own (the noise floor)
    floor_images: np.ndarray
    #: (K, H, W, 3) every sample through its pixel's centre, pair k's seed (raster aliasing)
    centres: np.ndarray
    #: (K, H, W, 3) the same with the second truths' seeds
    floor_centres: np.ndarray
    #: (K, F, H, W, 3) the rotating environment's frames (flicker), pair k's seed in each
    frames: np.ndarray
    #: (K, F, H, W, 3) the same with the second truths' seeds
    floor_frames: np.ndarray
    #: mode -> parameterization -> (H, W) pixels that see the environment across a seam
    masks: dict
    #: region name -> (H, W) pixels of the region, or None where it has none
    regions: dict
    seconds: float

    @functools.cached_property
    def floor(self) -> dict:
        """The noise floor's summaries: :func:`measure_pairs` of the second truths against
        the truths (region -> name -> stats.Summary)."""
        return measure_pairs(Pairs(self.floor_images, self.images), self.regions)

    @functools.cached_property
    def thresholds(self) -> dict:
        """:func:`verdict_thresholds` of the truths over the regions."""
        return verdict_thresholds(self.images, self.regions)


@dataclass
class Renders:
    """One configuration's renders (as :class:`References`)."""

    images: np.ndarray
    centres: np.ndarray
    frames: np.ndarray
    seconds: float


def check_unique(option: str, names) -> None:
    """InputError if a name is given twice to ``--option`` (two configurations would be
    rendered under one name, and refused only after all the work)."""
    twice = sorted({n for n in names if list(names).count(n) > 1})
    if twice:
        raise InputError(f"--{option}: {', '.join(twice)} given twice; give each once")


def _check_settings(s: Settings):
    for p in s.params:
        params.get(p)
    bad = [m for m in s.modes if m not in MODES]
    if bad:
        raise InputError(unknown_choice("mode", bad[0], MODES))
    check_unique("params", s.params)
    check_unique("modes", s.modes)
    if s.filter not in FILTERS:
        raise InputError(unknown_choice("filter", s.filter, FILTERS))
    for name, v, lo in (("res", s.res, 2), ("spp", s.spp, 1), ("frames", s.frames, 2)):
        if v < lo:
            raise InputError(f"--{name} must be >= {lo}, got {v}")
    if s.res > MAX_RESOLUTION:  # before the budget is turned into each parameterization's N
        raise InputError(f"--res must be at most {MAX_RESOLUTION} (a cube map's N per face), got {s.res}")
    if not MIN_SEEDS <= s.seeds <= SEED_BLOCK // 4:
        raise InputError(f"--seeds must lie in {MIN_SEEDS} .. {SEED_BLOCK // 4}, got {s.seeds}: the interval of "
                         f"the relative squared bias leaves one of at least {MIN_SEEDS} independent seed pairs out")
    if not 0 <= s.seed <= MAX_SEED:
        raise InputError(f"--seed must lie in 0 .. {MAX_SEED}, got {s.seed}")
    if s.filter == "mipmap" and "emitter" in s.modes and len(s.modes) == 1:
        raise InputError("the emitter mode has no mipmap filter (an environment is not minified); "
                         "use nearest or bilinear, or add the reflectmap mode")
    for name, n in resolutions(s.params, s.res).items():  # every map this comparison bakes
        check_grid(name, n)
        if "dynamic" in s.modes:
            check_grid(name, n, work="capture")


def _check_renders(scene, s: Settings) -> None:
    """The film of the loaded ground truth at the comparison's samples, the images held at
    once (the references' and one configuration's), and the captures."""
    from .limits import BYTES_PER_IMAGE_PIXEL, check_memory
    width, height = (int(c) for c in scene.sensors()[0].film().crop_size())
    check_render(width * height, s.spp, s.scene)
    held = 2 * (s.seeds * (s.frames + 2) + 1)
    check_memory(held * width * height * BYTES_PER_IMAGE_PIXEL,
                 f"{s.scene}: {held} renders of {width} x {height} held at once ({s.seeds} seed pairs)")
    if "dynamic" in s.modes:
        for name, n in resolutions(s.params, s.res).items():
            check_render(params.get(name).texel_count(n), s.capture_spp, f"{s.scene}: capture of {name}")


def _check_scene(root: ET.Element, s: Settings) -> None:
    """The scene has the shiny objects its modes need."""
    shiny = _shiny_bsdfs(root)
    if any(m in ("reflectmap", "dynamic") for m in s.modes) and not shiny:
        raise InputError(f"{s.scene}: no reflective object (conductor or roughconductor BSDF) "
                         "for the reflectmap and dynamic modes")
    if "dynamic" in s.modes and any(not shape.get("id") for shape, _ in shiny):
        raise InputError(f"{s.scene}: the dynamic mode captures from each shiny object, which needs an id")


def resolutions(names, res: int) -> dict[str, int]:
    """Per parameterization, the resolution at the texel count of a cube map of ``res``."""
    total = params.get(CubeMap.name).texel_count(res)
    return {n: params.get(n).resolution_for_texel_count(total) for n in names}


def source_cones(source) -> list:
    """The concentrated light of a loaded source: a ConcentratedSource's cones, or
    :func:`mi_envmap.measure.directions.bright_cones` of a map file."""
    from .maps.sources import ConcentratedSource
    return list(source.cones) if isinstance(source, ConcentratedSource) else directions.bright_cones(source)


def prepare(settings: Settings) -> Comparison:
    """Every check of a comparison, before the first render: the settings, the scene, the
    source (a map file read whole), the output folder (made by its first file), the
    ground truth's film. Paths are resolved against the working directory once, here."""
    from .maps import sources
    from .maps.envmap import load_source
    from .mitsuba.registry import register

    _check_settings(settings)
    register()
    root = read_scene_xml(settings.scene)
    environment = scene_environment(root, settings.scene)
    spec = scene_source(root, settings.scene) if settings.source is None else settings.source
    sources.check_source(spec)
    if settings.source is None:
        check_scene_map(root, settings.scene, spec)
    source = load_source(spec)  # a map file read whole and checked
    if not sources.is_builtin(spec):
        spec = os.path.abspath(spec)
    _check_scene(root, settings)
    folder = io.OutputFolder(settings.out, settings.force,
                             inputs=[settings.scene] + ([] if sources.is_builtin(spec) else [spec]))
    try:
        comparison = Comparison(settings, root, spec, source, source_cones(source),
                                _Renderer(settings.scene, settings), folder, resolutions(settings.params, settings.res),
                                environment=environment)
        _check_renders(comparison.renderer.load(comparison.truth()), settings)
    except BaseException:
        folder.release()  # the folder as it was, for the next run
        raise
    return comparison


def _no_tick(label: str) -> None:
    """The progress callback of a stage called without one."""


def image_regions(c: Comparison, scene) -> dict:
    """Region name -> (H, W) mask of the loaded ground truth ``scene``'s pixels, None for
    a region without pixels: ``total`` (all), ``concentrated`` (:func:`concentrated_mask`,
    each cone widened by :data:`SUN_TEXELS` texels of the coarsest parameterization
    there), ``rest`` (the others: every pixel where none sees a concentrated source)."""
    width, height = (int(v) for v in scene.sensors()[0].film().crop_size())
    everything = np.ones((height, width), dtype=bool)
    widening = [SUN_TEXELS * max(directions.texel_angle(p, c.resolutions[p], cone.axis) for p in c.settings.params)
                for cone in c.cones]
    sun = concentrated_mask(scene, [replace(cone, axis=c.environment.axis_to_world(cone.axis)) for cone in c.cones],
                            widening)
    return {"total": everything, "concentrated": sun if sun.any() else None,
            "rest": None if sun.all() else ~sun}


def render_references(c: Comparison, tick=_no_tick) -> References:
    """The ground truth: its K pair renders, K second truths, pixel centres, the rotating
    frames, the seam masks of every parameterization and mode and the regions;
    ``tick(label)`` after each set of renders."""
    s = c.settings
    seeds = pair_seeds(s)
    start = time.perf_counter()
    truth = c.truth()
    images = c.renderer.render(truth, seeds)
    tick("reference")
    seconds = time.perf_counter() - start
    floor_seeds = pair_seeds(s, "floor")
    floor_images = c.renderer.render(truth, floor_seeds)
    tick("noise reference")
    centres, floor_centres = (c.renderer.render_centres(truth, k) for k in (seeds, floor_seeds))
    tick("reference, pixel centres")
    texel_angles = {n: math.sqrt(4 * math.pi / params.get(n).texel_count(c.resolutions[n])) for n in s.params}
    scene = c.renderer.load(truth)  # the one the renders above loaded
    masks = {mode: seam_masks(scene, s.params, texel_angles,
                              include_background=(mode == "emitter" and emitters_visible(c.root)),
                              environment=c.environment)
             for mode in s.modes}
    regions = image_regions(c, scene)
    del scene
    frames, floor_frames = [], []
    for k in range(s.frames):
        turned = c.truth(k * s.frame_step)
        frames.append(c.renderer.render(turned, seeds, spp=s.frame_spp))
        floor_frames.append(c.renderer.render(turned, floor_seeds, spp=s.frame_spp))
        tick(f"reference, frame {k + 1}")
    return References(images, floor_images, centres, floor_centres, np.stack(frames, axis=1),
                      np.stack(floor_frames, axis=1), masks, regions, seconds)


def _statistics(c: Comparison, refs: References) -> dict:
    """results["statistics"]: the pairs, their seeds, the intervals, the regions."""
    s = c.settings
    sun = refs.regions["concentrated"]
    return {
        "pairs": s.seeds, "seeds": pair_seeds(s), "floor_seeds": pair_seeds(s, "floor"),
        "capture_seeds": pair_seeds(s, "capture") if "dynamic" in s.modes else [],
        "method": INTERVAL, "level": LEVEL, "headline": list(HEADLINE),
        "indistinguishable": {"fraction": INDISTINGUISHABLE,
                              "text": f"{100 * INDISTINGUISHABLE:g} % of the truth's RMS over the region "
                                      f"({100 * INDISTINGUISHABLE:g} % relative for relmse)"},
        "regions": {
            "total": _region_pixels(refs.regions["total"]),
            "concentrated": {**_region_pixels(sun), "sun_texels": SUN_TEXELS,
                             "cones": [{"axis": list(cone.axis), "half_angle_deg": math.degrees(cone.half_angle)}
                                       for cone in c.cones],
                             "cones_from": "source" if c.spec.startswith("builtin:") else directions.concentration_rule()},
            "rest": _region_pixels(refs.regions["rest"])},
    }


def _region_pixels(mask) -> dict:
    """A region's pixel count, None (with why) for a region without pixels."""
    return {"pixels": None, "empty": "no pixels"} if mask is None else {"pixels": int(mask.sum())}


def _definitions() -> dict:
    """results["definitions"]: what the names of the figures mean (report.metric_info)."""
    return {name: definition(name) for name in FIGURES}


def reference_results(c: Comparison, refs: References) -> dict:
    """The results structure (mi_envmap.report's) with the ground truth's figures, the
    noise floor and images written, and no configuration yet."""
    s = c.settings
    # the truth against a second truth (other seeds): 0 in expectation
    truth_figures = _aliasing_against_truth(refs.floor_centres, refs.floor_images, refs.floor_frames, refs)
    truth_figures["total"].pop("flicker_excess")
    truth_figures["total"]["temporal_flicker"] = stats.pair_values(
        [aliasing.temporal_flicker(f).value for f in refs.frames])
    images = {"render": _save(c.out, "reference.exr", refs.images[0])}
    if refs.regions["concentrated"] is not None:
        images["concentrated"] = _heat(c.out, "concentrated_mask.png", refs.regions["concentrated"].astype(np.float32),
                                       "pixels that see a concentrated source", "in mask", vmin=0.0, vmax=1.0)
    results = {
        "settings": {**s.as_dict(), "source": c.spec, "resolutions": c.resolutions,
                     "texel_count": params.get(CubeMap.name).texel_count(s.res)},
        "versions": {"mitsuba": mi.__version__, "drjit": dr.__version__, "variant": mi.variant(),
                     "python": platform.python_version()},
        "timings": {"reference": refs.seconds},
        "statistics": _statistics(c, refs),
        "definitions": _definitions(),
        "noise_floor": {"estimates": readings(refs.floor, refs.thresholds)},
        "ground_truth": {"estimates": readings(truth_figures, refs.thresholds),
                         "images": images},
        "configurations": [],
    }
    return results


def configuration_scene(c: Comparison, p: str, mode: str, angle: float = 0.0, pair: int = 0) -> ET.Element:
    """The scene of configuration (p, mode), its environment turned by ``angle`` degrees;
    in the dynamic mode with the maps captured for seed pair ``pair``."""
    s, n = c.settings, c.resolutions[p]
    if mode == "emitter":
        env = configuration_environment(c.spec, p, n, s.filter, c.environment, angle)
        return replace_environment(c.root, env, c.environment)
    truth = c.truth(angle)
    if mode == "reflectmap":
        children = [_string("parameterization", p), _string("source", c.spec),
                    _element("integer", {"name": "resolution", "value": n}), _string("filter", s.filter),
                    c.environment.to_world(angle),
                    _element("float", {"name": "scale", "value": repr(c.environment.scale)})]
        return switch_to_reflectmap(truth, lambda shape_id: children)
    # dynamic: one capture per object, angle and pair, from the object's centre
    seed = pair_seeds(s, "capture")[pair]
    return switch_to_reflectmap(truth, lambda shape_id: [
        _string("filename", _captured(c, truth, shape_id, p, angle, seed)), _string("filter", s.filter)])


def _render_pairs(c: Comparison, p: str, mode: str, angle: float = 0.0, centres: bool = False,
                  **options) -> np.ndarray:
    """(K, H, W, 3) configuration (p, mode) with each pair's seed (its pixel-centre
    render with ``centres``): one scene for all pairs, or one per pair in the dynamic
    mode (whose maps are captured per pair)."""
    seeds = pair_seeds(c.settings)
    render = c.renderer.render_centres if centres else c.renderer.render
    if mode != "dynamic":
        return render(configuration_scene(c, p, mode, angle), seeds, **options)
    return np.concatenate([render(configuration_scene(c, p, mode, angle, k), [seed], **options)
                           for k, seed in enumerate(seeds)])


def render_configuration(c: Comparison, p: str, mode: str, tick=_no_tick) -> Renders:
    """Configuration (p, mode)'s K pair renders, pixel centres (pair 0's seed) and frames;
    ``tick(label)`` after each set."""
    s, name = c.settings, f"{p}-{mode}"
    start = time.perf_counter()
    images = _render_pairs(c, p, mode)
    tick(name)
    centres = _render_pairs(c, p, mode, centres=True)
    tick(f"{name}, pixel centres")
    frames = []
    for k in range(s.frames):
        frames.append(_render_pairs(c, p, mode, k * s.frame_step, spp=s.frame_spp))
        tick(f"{name}, frame {k + 1}")
    return Renders(images, centres, np.stack(frames, axis=1), time.perf_counter() - start)


def _aliasing_against_truth(centres: np.ndarray, images: np.ndarray, frames: np.ndarray,
                            refs: References) -> dict:
    """Region -> name -> stats.Summary: raster aliasing and its excess (every region), error
    flicker and flicker excess (the whole image) of renders made with the pairs' seeds (a
    configuration's, or the second truths' for the truth's own) against the truth's
    (their entries in :data:`mi_envmap.measure.figures.FIGURES`); None for a region without pixels."""
    deviation, truth_deviation = centres - images, refs.centres - refs.images
    figures = {region: None if mask is None else
               {"raster_aliasing": stats.squared_bias(centres, images, mask=mask),
                "raster_aliasing_excess": stats.squared_bias(deviation, truth_deviation, mask=mask)}
               for region, mask in refs.regions.items()}
    figures["total"].update(
        error_flicker=stats.squared_bias(aliasing.frame_steps(frames), aliasing.frame_steps(refs.frames)),
        flicker_excess=stats.pair_values([aliasing.flicker_excess(f, g) for f, g in zip(frames, refs.frames)]))
    return figures


def aliasing_figures(renders: Renders, refs: References) -> tuple[dict, np.ndarray]:
    """The configuration's aliasing figures against the truth's
    (:func:`_aliasing_against_truth`) and its raster-aliasing map without the noise
    (per pixel ``sqrt(max(S, 0))``)."""
    figures = _aliasing_against_truth(renders.centres, renders.images, renders.frames, refs)
    bias = stats.squared_bias_map(renders.centres, renders.images)
    return figures, np.sqrt(np.maximum(bias, 0.0))


def direction_error(c: Comparison, p: str) -> directions.QuadratureError:
    """The map of parameterization ``p`` at the comparison's texel count against its exact
    source over the sphere (:func:`mi_envmap.measure.directions.direction_error`, the cones
    integrated apart; a mipmap filter looks up its finest level); once per parameterization."""
    from .maps.envmap import bake, bake_check
    from .maps.sources import ConcentratedSource
    if p not in c.directions:
        env = bake(c.source, p, c.resolutions[p])
        c.bake_checks[p] = bake_check(env, c.source)
        lookup = "bilinear" if c.settings.filter == "mipmap" else c.settings.filter
        cones = None if isinstance(c.source, ConcentratedSource) else c.cones
        c.directions[p] = directions.direction_error(env, c.source, lookup, cones=cones)
    return c.directions[p]


def compare_configuration(c: Comparison, refs: References, p: str, mode: str,
                          tick=_no_tick) -> tuple[dict, dict, float]:
    """One cell of the comparison: configuration (p, mode) rendered, measured against the
    references and its images written; (its entry of the results, its summaries region ->
    name -> stats.Summary, seconds of render)."""
    name, n = f"{p}-{mode}", c.resolutions[p]
    renders = render_configuration(c, p, mode, tick)
    pairs = Pairs(renders.images, refs.images)
    summaries = measure_pairs(pairs, refs.regions)
    figures, alias_map = aliasing_figures(renders, refs)
    for region, by_name in figures.items():
        if by_name is not None:
            summaries[region].update(by_name)
    seam = refs.masks[mode][p]
    estimates = readings(summaries, refs.thresholds, refs.floor)
    estimates["seam"] = {"rmse": _reading("rmse", stats.squared_bias(renders.images, refs.images, mask=seam),
                                          verdict_thresholds(refs.images, {"seam": seam})["seam"]["rmse"])} \
        if seam.any() else None
    direction = direction_error(c, p) if mode != "dynamic" else None
    bias = np.sqrt(np.maximum(stats.squared_bias_map(renders.images, refs.images), 0.0))
    images = _configuration_images(c.out, name, p, n, renders.images[0], bias, pairs.maps("flip")[0], alias_map,
                                   seam, direction)
    entry = {"name": name, "param": p, "mode": mode, "filter": c.settings.filter, "resolution": n,
             "texels": params.get(p).texel_count(n), "estimates": estimates,
             "direction": None if direction is None else direction.regions(),
             "metrics": {"seam_pixel_share": float(seam.mean()),
                         "seam_error_share": _error_share(pairs.maps("relmse").mean(axis=0), seam),
                         **({} if direction is None else _bake_figures(c.bake_checks[p], direction))},
             "images": images}
    return entry, summaries, renders.seconds


def _bake_figures(check: dict, direction: directions.QuadratureError) -> dict:
    """The configuration's bake figures (its map against a converged bake of the same grid)
    from its bake check and direction-space error."""
    total = direction.total.relative
    share = (check["relative_rms"] / total) ** 2 if total > 0 else math.nan
    return {"bake_error_rel": check["relative_rms"], "bake_error_share": share}


def _configuration_images(out: Path, name: str, p: str, n: int, image, bias, flip, alias_map, seam,
                          direction) -> dict:
    """A configuration's render (pair 0) and heatmaps under ``out / name``; {label: relative path}."""
    images = {"render": _save(out, f"{name}/render.exr", image)}
    images["bias"] = _heat(out, f"{name}/bias.png", bias,
                           f"{name}: per-pixel RMS error without the noise, sqrt(max(S, 0))", "radiance",
                           log=True, vmin=1e-4)
    images["flip"] = _heat(out, f"{name}/flip.png", flip, f"{name}: HDR-FLIP (pair 0)", "FLIP", vmin=0.0, vmax=1.0)
    images["raster_aliasing"] = _heat(out, f"{name}/raster_aliasing.png", alias_map,
                                      f"{name}: pixel centres - supersampled, without the noise, "
                                      "sqrt(max(S, 0))", "radiance",
                                      log=True, vmin=1e-4)
    images["seam_mask"] = _heat(out, f"{name}/seam_mask.png", seam.astype(np.float32),
                                f"{name}: pixels that see the environment across a seam of {p}", "in mask",
                                vmin=0.0, vmax=1.0)
    if direction is not None:
        images["direction_error"] = _heat(out, f"{name}/direction_error.png", direction.heatmap,
                                          f"{p} at N={n}: map - source over the sphere (lat-long view)",
                                          "RMS radiance")
    return images


def rank_configurations(c: Comparison, refs: References, measured: dict) -> dict:
    """Per mode, region and headline metric, :func:`mi_envmap.measure.stats.rank` over the mode's
    configurations (all on the same seed pairs and masks): mode -> region -> metric ->
    Ranking.to_dict(). An unbiased estimate is "indistinguishable from the truth" where its
    interval's upper end lies below :func:`verdict_thresholds`; the pair means are judged
    against the noise floor (``refs.floor``), never indistinguishable.

    Parameters
    ----------
    refs : References
    measured : dict
        Configuration name -> its summaries (region -> name -> Summary).
    """
    floor, out = refs.floor, {}
    for mode in c.settings.modes:
        names = [f"{p}-{mode}" for p in c.settings.params]
        out[mode] = {region: {m: stats.rank({n: measured[n][region][m] for n in names},
                                            None if floor[region][m].unbiased else floor[region][m],
                                            INTERVAL, LEVEL,
                                            threshold=refs.thresholds[region].get(m, math.nan)).to_dict()
                              for m in HEADLINE}
                     for region in REGIONS if floor[region] is not None}
    return out


def run(settings: Settings, progress=None) -> Outcome:
    """Run a comparison (see the module docstring): every stage in turn.
    ``progress(step, total, label)`` is called as sets of renders finish."""
    c = prepare(settings)
    total = 3 + settings.frames + len(c.cells) * (2 + settings.frames)
    done = []

    def tick(label):
        done.append(label)
        if progress:
            progress(len(done), total, label)

    with c.folder:
        try:
            results = _run_stages(c, tick)
        finally:
            c.renderer.release()
        report.write_report(results, c.out)
    return Outcome(results, {"report": c.out / "report.html"})


def _run_stages(c: Comparison, tick) -> dict:
    """The references, every configuration and the rankings: the results."""
    refs = render_references(c, tick)
    results = reference_results(c, refs)
    measured = {}
    for p, mode in c.cells:
        entry, measured[entry["name"]], seconds = compare_configuration(c, refs, p, mode, tick)
        results["timings"][entry["name"]] = seconds
        results["configurations"].append(entry)
    results["rankings"] = rank_configurations(c, refs, measured)
    return results


def _save(out: Path, rel: str, rgb: np.ndarray) -> str:
    io.write_image(out / rel, rgb)
    png = rel[:-4] + ".png"
    io.write_image(out / png, rgb)
    return png


def _heat(out: Path, rel: str, values, title, units, **kwargs) -> str:
    heatmap.save_heatmap(out / rel, np.asarray(values, dtype=np.float64), title, units, **kwargs)
    return rel


def _error_share(error_map: np.ndarray, mask: np.ndarray) -> float:
    """The share of a per-pixel error map's sum (relMSE's terms, which a sun's few pixels
    do not swamp) that falls in ``mask``."""
    total = error_map.sum()
    return float(error_map[mask].sum() / total) if total > 0 else 0.0


def _captured(c: Comparison, truth: ET.Element, shape_id: str, p: str, angle: float, seed: int) -> str:
    """Capture (once per object, parameterization, angle and seed) and return the map's path."""
    from .optics.capture import capture, remove_shape
    key = (shape_id, p, angle, seed)
    if key not in c.captures:
        full = c.renderer.load(truth)
        point = next(s for s in full.shapes() if s.id() == shape_id).bbox().center()
        del full
        without = copy.deepcopy(truth)
        remove_shape(without, shape_id)
        s = c.settings
        env = capture(c.renderer.load(without), point, p, c.resolutions[p], spp=s.capture_spp, seed=seed)
        path = c.out / "captures" / f"{shape_id}_{p}_{len(c.captures)}.exr"
        io.write_map(path, p, env.texels)
        c.captures[key] = str(path)
    return c.captures[key]
