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

Every render uses the reference's seed (common random numbers), so that noise cancels
in the differences; a second reference with another seed gives the noise floor.
Metrics, seam masks, aliasing measures and files are described in the README.

:func:`run` is its stages in turn, each callable on its own: :func:`prepare` (every
check, before any render), :func:`render_references` and :func:`reference_results` (the
ground truth), :func:`compare_configuration` for each (parameterization, mode) cell
(:func:`render_configuration`, the metrics, :func:`aliasing_figures`,
:func:`direction_error`, the images), then the report (:func:`mi_envmap.report.write_report`).
"""

from __future__ import annotations

import copy
import math
import os
import platform
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import drjit as dr
import mitsuba as mi
import numpy as np

from . import aliasing, heatmap, io, metrics, report
from . import param as params
from .camera import camera_rays
from .errors import InputError
from .limits import check_grid, check_render
from .scene import read_scene_xml

MODES = ("emitter", "reflectmap", "dynamic")
#: Environment plugin types compare recognises (and replaces) at the top of a scene.
ENVIRONMENT_TYPES = {"envmap", "constant", "sunsky", "analytic_envmap"} | {f"{p}_envmap" for p in params.PARAMETERIZATIONS}
SHINY_TYPES = ("conductor", "roughconductor")
#: Pixels whose environment direction lies within this many texel angles of a seam.
SEAM_TEXELS = 2.0
#: Around the sphere map's singular direction the texels' anisotropy 1 / cos²(θ/2) ~ 4 / ε²
#: exceeds 16 within ε = 2 asin(1/4) (29 degrees): its zone reaches that far, whatever N.
SINGULAR_ZONE = {"sphere": 2.0 * math.asin(0.25)}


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
    source: str | None = None
    width: int | None = None
    height: int | None = None
    frames: int = 3
    frame_step: float = 0.5
    capture_spp: int = 64
    direction_samples: int = 200_000
    force: bool = False
    variant: str | None = None

    @property
    def frame_spp(self) -> int:
        """Samples per pixel of the flicker frames (same seed in every frame)."""
        return max(4, self.spp // 8)

    def as_dict(self):
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.__dict__.items()}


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
    """InputError for a scene with several environment emitters (Mitsuba refuses them)."""
    envs = [e for e in root if e.tag == "emitter" and e.get("type") in ENVIRONMENT_TYPES]
    if len(envs) > 1:
        kinds = ", ".join(repr(e.get("type")) for e in envs)
        raise InputError(f"{scene_path}: the scene has {len(envs)} environment emitters ({kinds}); "
                         "a scene takes one")


def scene_source(root: ET.Element, scene_path: str) -> str:
    """The source specification of the scene's environment."""
    check_one_environment(root, scene_path)
    envs = _environment_elements(root)
    if not envs:
        raise InputError(f"{scene_path}: the scene has no environment emitter; give --source")
    env = envs[0]
    kind = env.get("type")
    base = os.path.dirname(os.path.abspath(scene_path))
    if kind == "envmap" or kind.endswith("_envmap"):
        spec = _prop(env, "source") or _prop(env, "filename")
        spec = _substitute(spec, root) if spec else spec
        if spec:
            return spec if spec.startswith("builtin:") or os.path.isabs(spec) else os.path.join(base, spec)
    raise InputError(f"{scene_path}: cannot tell the source of its {kind!r} environment; give --source")


def _element(tag: str, attrs: dict, children=()) -> ET.Element:
    e = ET.Element(tag, {k: str(v) for k, v in attrs.items()})
    for c in children:
        e.append(c)
    return e


def _string(name, value):
    return _element("string", {"name": name, "value": value})


def _rotation(angle_y: float, extra=()) -> ET.Element:
    steps = list(extra) + ([_element("rotate", {"y": 1, "angle": angle_y})] if angle_y else [])
    return _element("transform", {"name": "to_world"}, steps)


def ground_truth_environment(spec: str, angle: float = 0.0) -> ET.Element:
    """The environment as its source gives it exactly, turned by ``angle`` degrees about +Y."""
    from . import sources
    if spec.startswith("builtin:sunsky"):
        options = sources.sunsky_options(spec)
        d = sources.direction_from_angles(options["azimuth"], options["elevation"])
        t = np.radians(angle)
        # turn the sun with the frame: sunsky takes its sun direction in world space
        d = (d[0] * np.cos(t) + d[2] * np.sin(t), d[1], -d[0] * np.sin(t) + d[2] * np.cos(t))
        return _element("emitter", {"type": "sunsky"}, [
            _rotation(angle, [_element("rotate", {"x": 1, "angle": -90})]),
            _element("vector", {"name": "sun_direction", "x": d[0], "y": d[1], "z": d[2]}),
            _element("float", {"name": "turbidity", "value": options["turbidity"]})])
    if spec.startswith("builtin:"):
        return _element("emitter", {"type": "analytic_envmap"}, [_string("source", spec), _rotation(angle)])
    mf = io.read_map(spec)
    kind = "envmap" if mf.param == "latlong" else f"{mf.param}_envmap"
    return _element("emitter", {"type": kind}, [_string("filename", os.path.abspath(spec)), _rotation(angle)])


def configuration_environment(spec: str, param: str, resolution: int, filt: str, angle: float = 0.0):
    return _element("emitter", {"type": f"{param}_envmap"}, [
        _string("source", spec), _element("integer", {"name": "resolution", "value": resolution}),
        _string("filter", filt), _rotation(angle)])


def _replace_environment(root: ET.Element, env: ET.Element) -> ET.Element:
    out = copy.deepcopy(root)
    for e in _environment_elements(out):
        out.remove(e)
    out.append(env)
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
    """Loads edited scenes (relative paths from the scene's folder) and renders them."""

    def __init__(self, scene_path: str, settings: Settings):
        self.scene_path = scene_path
        self.directory = os.path.dirname(os.path.abspath(scene_path))
        self.settings = settings

    def load(self, root: ET.Element, one_spp_centres=False, spp=None):
        from .scene import absolute_paths, load_string, naming
        root = absolute_paths(copy.deepcopy(root), self.directory)
        if root.find("integrator") is None:
            root.insert(0, _element("integrator", {"type": "path"}))
        self._set_film(root, one_spp_centres, spp)
        with naming(self.scene_path):
            return load_string(ET.tostring(root, encoding="unicode"), name=self.scene_path)

    def _set_film(self, root, one_spp_centres, spp):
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
        if one_spp_centres:
            # one sample at each pixel centre, as a rasterizer computes it
            sensor.append(_element("sampler", {"type": "stratified"}, [
                _element("integer", {"name": "sample_count", "value": 1}),
                _element("boolean", {"name": "jitter", "value": "false"})]))
        else:
            sensor.append(_element("sampler", {"type": "independent"}, [
                _element("integer", {"name": "sample_count", "value": spp or self.settings.spp})]))

    def render(self, root, seed=None, one_spp_centres=False, spp=None) -> np.ndarray:
        from .scene import naming
        scene = self.load(root, one_spp_centres, spp)
        with naming(self.scene_path):
            img = mi.render(scene, seed=self.settings.seed if seed is None else seed)
        out = np.array(img, dtype=np.float32)[..., :3]
        del scene, img
        return out


def seam_masks(scene, param_names, texel_angles, include_background=True) -> dict[str, np.ndarray]:
    """Per parameterization, the pixels whose environment direction lies near one of its
    seams: the mirror direction where the camera ray hits a shiny (delta or glossy, not
    diffuse) surface and, with ``include_background``, the camera ray itself where it
    sees the environment (which only the emitter mode changes)."""
    ray, (h, w) = camera_rays(scene.sensors()[0])
    si = scene.ray_intersect(ray)
    bsdf = si.bsdf(ray)
    flags = bsdf.flags()
    shiny = si.is_valid() & (mi.has_flag(flags, mi.BSDFFlags.Delta) | mi.has_flag(flags, mi.BSDFFlags.Glossy)) \
        & ~mi.has_flag(flags, mi.BSDFFlags.Diffuse)
    wi = -ray.d
    mirror = 2.0 * dr.dot(wi, si.sh_frame.n) * si.sh_frame.n - wi
    d = dr.select(shiny, mirror, ray.d)
    relevant = np.array((shiny | ~si.is_valid()) if include_background else shiny).reshape(h, w)
    out = {}
    for name in param_names:
        dist = np.array(params.get(name).seam_distance(dr.normalize(d))).reshape(h, w)
        zone = max(SEAM_TEXELS * texel_angles[name], SINGULAR_ZONE.get(name, 0.0))
        out[name] = relevant & (dist < zone)
    return out


# ----------------------------------------------------------------------------- stages
@dataclass
class Outcome:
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
    renderer: "_Renderer"
    folder: io.OutputFolder
    #: per parameterization, the resolution at the comparison's texel count
    resolutions: dict[str, int]
    #: the dynamic mode's captured maps: (shape id, parameterization, angle) -> file
    captures: dict = field(default_factory=dict)

    @property
    def out(self) -> Path:
        return self.folder.path

    @property
    def cells(self) -> list[tuple[str, str]]:
        """The (parameterization, mode) configurations, mode by mode."""
        return [(p, m) for m in self.settings.modes for p in self.settings.params]

    def truth(self, angle: float = 0.0) -> ET.Element:
        """The ground truth's scene, its environment turned by ``angle`` degrees."""
        return _replace_environment(self.root, ground_truth_environment(self.spec, angle))


@dataclass
class References:
    """The ground truth's renders and the seam masks (from its first hits)."""

    image: np.ndarray
    #: the same with another seed (the noise floor)
    second: np.ndarray
    #: one sample at each pixel centre (raster aliasing)
    centres: np.ndarray
    #: the rotating environment's frames (flicker)
    frames: list
    #: mode -> parameterization -> (H, W) pixels near a seam
    masks: dict
    seconds: float

    def raster_aliasing(self) -> "aliasing.AliasingFigure":
        """The ground truth's own raster aliasing (pixel centres against its render)."""
        return aliasing.raster_aliasing(self.centres, self.image)


@dataclass
class Renders:
    """One configuration's renders (as :class:`References`)."""

    image: np.ndarray
    centres: np.ndarray
    frames: list
    seconds: float


def _check_settings(s: Settings):
    unknown = [p for p in s.params if p not in params.PARAMETERIZATIONS]
    if unknown:
        raise InputError(f"unknown parameterization {unknown[0]!r}; choose from: {', '.join(params.PARAMETERIZATIONS)}")
    bad = [m for m in s.modes if m not in MODES]
    if bad:
        raise InputError(f"unknown mode {bad[0]!r}; choose from: {', '.join(MODES)}")
    if s.filter not in ("nearest", "bilinear", "mipmap"):
        raise InputError(f"unknown filter {s.filter!r}; choose from: nearest, bilinear, mipmap")
    for name, v, lo in (("res", s.res, 2), ("spp", s.spp, 1), ("frames", s.frames, 2)):
        if v < lo:
            raise InputError(f"--{name} must be >= {lo}, got {v}")
    if s.filter == "mipmap" and "emitter" in s.modes and len(s.modes) == 1:
        raise InputError("the emitter mode has no mipmap filter (an environment is not minified); "
                         "use nearest or bilinear, or add the reflectmap mode")
    for name, n in resolutions(s.params, s.res).items():  # every map this comparison bakes
        check_grid(name, n)
        if "dynamic" in s.modes:
            check_grid(name, n, work="capture")


def _check_renders(scene, s: Settings) -> None:
    """The film of the loaded ground truth at the comparison's samples, and the captures."""
    width, height = (int(c) for c in scene.sensors()[0].film().crop_size())
    check_render(width * height, s.spp, s.scene)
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
    total = params.get("cube").texel_count(res)
    return {n: params.get(n).resolution_for_texel_count(total) for n in names}


def prepare(settings: Settings) -> Comparison:
    """Every check of a comparison, before the first render: the settings, the scene, the
    source (a map file read whole), the output folder (made by its first file), the
    ground truth's film. Paths are resolved against the working directory once, here."""
    from . import sources
    from .plugins_registry import register

    _check_settings(settings)
    register()
    root = read_scene_xml(settings.scene)
    check_one_environment(root, settings.scene)
    spec = scene_source(root, settings.scene) if settings.source is None else settings.source
    sources.check_source(spec)
    if not sources.is_builtin(spec):
        sources.load_source(spec)  # the whole file read and checked
        spec = os.path.abspath(spec)
    _check_scene(root, settings)
    folder = io.OutputFolder(settings.out, settings.force,
                             inputs=[settings.scene] + ([] if sources.is_builtin(spec) else [spec]))
    comparison = Comparison(settings, root, spec, _Renderer(settings.scene, settings), folder,
                            resolutions(settings.params, settings.res))
    _check_renders(comparison.renderer.load(comparison.truth()), settings)
    return comparison


def _no_tick(label: str) -> None:
    """The progress callback of a stage called without one."""


def render_references(c: Comparison, tick=_no_tick) -> References:
    """The ground truth: its render, a second seed, pixel centres, the rotating frames,
    and the seam masks of every parameterization and mode; ``tick(label)`` after each
    of the first three renders."""
    s = c.settings
    start = time.perf_counter()
    truth = c.truth()
    image = c.renderer.render(truth)
    tick("reference")
    seconds = time.perf_counter() - start
    second = c.renderer.render(truth, seed=s.seed + 1_000_003)
    tick("noise reference")
    centres = c.renderer.render(truth, one_spp_centres=True)
    tick("reference, pixel centres")
    frames = [c.renderer.render(c.truth(k * s.frame_step), spp=s.frame_spp) for k in range(s.frames)]
    texel_angles = {n: math.sqrt(4 * math.pi / params.get(n).texel_count(c.resolutions[n])) for n in s.params}
    scene = c.renderer.load(truth)
    masks = {mode: seam_masks(scene, s.params, texel_angles, include_background=(mode == "emitter"))
             for mode in s.modes}
    return References(image, second, centres, frames, masks, seconds)


def reference_results(c: Comparison, refs: References) -> dict:
    """The results structure (mi_envmap.report's) with the ground truth's figures and
    images written, and no configuration yet."""
    s = c.settings
    gt_png = _save(c.out, "reference.exr", refs.image)
    _save(c.out, "reference_seed2.exr", refs.second)
    return {
        "settings": {**s.as_dict(), "source": c.spec, "resolutions": c.resolutions,
                     "texel_count": params.get("cube").texel_count(s.res)},
        "versions": {"mitsuba": mi.__version__, "drjit": dr.__version__, "variant": mi.variant(),
                     "python": platform.python_version()},
        "timings": {"reference": refs.seconds},
        "noise_floor": metrics.compute_metrics(refs.second, refs.image),
        "ground_truth": {"metrics": {"raster_aliasing": refs.raster_aliasing().rms,
                                     "temporal_flicker": aliasing.temporal_flicker(refs.frames).value},
                         "images": {"render": gt_png}},
        "configurations": [],
    }


def configuration_scene(c: Comparison, p: str, mode: str, angle: float = 0.0) -> ET.Element:
    """The scene of configuration (p, mode), its environment turned by ``angle`` degrees."""
    s, n = c.settings, c.resolutions[p]
    if mode == "emitter":
        return _replace_environment(c.root, configuration_environment(c.spec, p, n, s.filter, angle))
    truth = c.truth(angle)
    if mode == "reflectmap":
        children = [_string("parameterization", p), _string("source", c.spec),
                    _element("integer", {"name": "resolution", "value": n}), _string("filter", s.filter),
                    _rotation(angle)]
        return switch_to_reflectmap(truth, lambda shape_id: children)
    # dynamic: one capture per object and angle, from the object's centre
    return switch_to_reflectmap(truth, lambda shape_id: [
        _string("filename", _captured(c, truth, shape_id, p, angle)), _string("filter", s.filter)])


def render_configuration(c: Comparison, p: str, mode: str, tick=_no_tick) -> Renders:
    """Configuration (p, mode)'s render, pixel centres and frames, with the reference's
    seed; ``tick(label)`` after each."""
    s, name = c.settings, f"{p}-{mode}"
    start = time.perf_counter()
    image = c.renderer.render(configuration_scene(c, p, mode))
    tick(name)
    centres = c.renderer.render(configuration_scene(c, p, mode), one_spp_centres=True)
    tick(f"{name}, pixel centres")
    frames = []
    for k in range(s.frames):
        frames.append(c.renderer.render(configuration_scene(c, p, mode, k * s.frame_step), spp=s.frame_spp))
        tick(f"{name}, frame {k + 1}")
    return Renders(image, centres, frames, time.perf_counter() - start)


def aliasing_figures(renders: Renders, refs: References) -> tuple[dict, np.ndarray]:
    """Raster aliasing (the configuration's and the truth's), flicker excess and error
    flicker; and the raster-aliasing map."""
    alias = aliasing.raster_aliasing(renders.centres, renders.image)
    return {"raster_aliasing": alias.rms,
            "raster_aliasing_truth": refs.raster_aliasing().rms,
            "flicker_excess": aliasing.flicker_excess(renders.frames, refs.frames),
            "error_flicker": aliasing.error_flicker(renders.frames, refs.frames).value}, alias.map


def direction_error(spec: str, p: str, n: int, settings: Settings):
    """The map's reconstruction error over uniform directions against the exact source."""
    from . import sources
    from .envmap import bake, source_function
    src = sources.load_source(spec)
    exact = source_function(src)
    env = bake(src, p, n)
    d_np = aliasing.uniform_directions(settings.direction_samples, seed=settings.seed)
    d = mi.Vector3f(*(mi.Float(d_np[:, k].astype(np.float32)) for k in range(3)))
    lookup = "bilinear" if settings.filter == "mipmap" else settings.filter
    got = np.array(env.eval(d, lookup)).T
    want = np.array(exact(d)).T
    return aliasing.direction_space_error(got, want, d_np)


def compare_configuration(c: Comparison, refs: References, p: str, mode: str,
                          tick=_no_tick) -> tuple[dict, float]:
    """One cell of the comparison: configuration (p, mode) rendered, measured against the
    references and its images written; (its entry of the results, seconds of render)."""
    name, n = f"{p}-{mode}", c.resolutions[p]
    renders = render_configuration(c, p, mode, tick)
    seam = refs.masks[mode][p]
    values = metrics.compute_metrics(renders.image, refs.image, masks={"seam": seam})
    figures, alias_map = aliasing_figures(renders, refs)
    values.update({**figures, "seam_pixel_share": float(seam.mean()),
                   "seam_error_share": _error_share(renders.image, refs.image, seam)})
    direction = direction_error(c.spec, p, n, c.settings) if mode != "dynamic" else None
    if direction is not None:
        values["direction_rmse"] = direction.rmse
    images = _configuration_images(c.out, name, p, n, renders.image, refs.image, alias_map, seam, direction)
    return {"name": name, "param": p, "mode": mode, "resolution": n, "texels": params.get(p).texel_count(n),
            "filter": c.settings.filter, "metrics": values, "images": images}, renders.seconds


def _configuration_images(out: Path, name: str, p: str, n: int, image, reference, alias_map, seam,
                          direction) -> dict:
    """A configuration's render and heatmaps under ``out / name``; {label: relative path}."""
    images = {"render": _save(out, f"{name}/render.exr", image)}
    images["error"] = _heat(out, f"{name}/abs_error.png", metrics.abs_error_map(image, reference),
                            f"{name}: |render - reference|", "radiance", log=True, vmin=1e-4)
    images["flip"] = _heat(out, f"{name}/flip.png", metrics.flip_map(image, reference),
                           f"{name}: HDR-FLIP", "FLIP", vmin=0.0, vmax=1.0)
    images["raster_aliasing"] = _heat(out, f"{name}/raster_aliasing.png", alias_map,
                                      f"{name}: 1 spp at pixel centres - supersampled", "radiance",
                                      log=True, vmin=1e-4)
    images["seam_mask"] = _heat(out, f"{name}/seam_mask.png", seam.astype(np.float32),
                                f"{name}: pixels near a seam of {p}", "in mask", vmin=0.0, vmax=1.0)
    if direction is not None:
        images["direction_error"] = _heat(out, f"{name}/direction_error.png", direction.heatmap,
                                          f"{p} at N={n}: map - source over the sphere (lat-long view)",
                                          "RMS radiance")
    return images


def run(settings: Settings, progress=None) -> Outcome:
    """Run a comparison (see the module docstring): every stage in turn.
    ``progress(step, total, label)`` is called as renders finish."""
    c = prepare(settings)
    total = 3 + len(c.cells) * (2 + settings.frames)
    done = []

    def tick(label):
        done.append(label)
        if progress:
            progress(len(done), total, label)

    with c.folder:
        refs = render_references(c, tick)
        results = reference_results(c, refs)
        for p, mode in c.cells:
            entry, seconds = compare_configuration(c, refs, p, mode, tick)
            results["timings"][entry["name"]] = seconds
            results["configurations"].append(entry)
        report.write_report(results, c.out)
    return Outcome(results, {"report": c.out / "report.html"})


def _save(out: Path, rel: str, rgb: np.ndarray) -> str:
    io.write_image(out / rel, rgb)
    png = rel[:-4] + ".png"
    io.write_image(out / png, rgb)
    return png


def _heat(out: Path, rel: str, values, title, units, **kwargs) -> str:
    heatmap.save_heatmap(out / rel, np.asarray(values, dtype=np.float64), title, units, **kwargs)
    return rel


def _error_share(image, reference, mask) -> float:
    """The share of the relative squared error (relMSE's per-pixel term, which a sun's
    few pixels do not swamp) that falls in ``mask``."""
    err = metrics.rel_squared_error_map(image, reference)
    total = err.sum()
    return float(err[mask].sum() / total) if total > 0 else 0.0


def _captured(c: Comparison, truth: ET.Element, shape_id: str, p: str, angle: float) -> str:
    """Capture (once per object, parameterization and angle) and return the map's path."""
    from .capture import capture, remove_shape
    key = (shape_id, p, angle)
    if key not in c.captures:
        full = c.renderer.load(truth)
        point = next(s for s in full.shapes() if s.id() == shape_id).bbox().center()
        del full
        without = copy.deepcopy(truth)
        remove_shape(without, shape_id)
        s = c.settings
        env = capture(c.renderer.load(without), point, p, c.resolutions[p], spp=s.capture_spp, seed=s.seed)
        path = c.out / "captures" / f"{shape_id}_{p}_{len(c.captures)}.exr"
        io.write_map(path, p, env.texels)
        c.captures[key] = str(path)
    return c.captures[key]
