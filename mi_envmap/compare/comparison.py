"""compare's first stage: the settings checked and the scene read into a :class:`Comparison` before
any render (:func:`prepare`), and the records the later stages pass on."""

from __future__ import annotations

import functools
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..measure import directions
from .. import io
from .. import param as params
from ..errors import InputError, unknown_choice
from ..kernels import FILTERS
from ..limits import MAX_RESOLUTION, check_grid, check_render
from ..param.cube import CubeMap
from ..mitsuba.scene import read_scene_xml
from .estimates import Pairs, measure_pairs, verdict_thresholds
from .renders import Renderer
from .scene_edits import (
    SceneEnvironment, check_scene_map, ground_truth_environment, replace_environment,
    scene_environment, scene_source, shiny_bsdfs)
from .settings import MAX_SEED, MIN_SEEDS, MODES, SEED_BLOCK, Settings


@dataclass
class Outcome:
    """What :func:`run` returns: ``results``, the results structure (the
    "What a caller reads" of ``mi_envmap.compare``, also ``report.json``), and ``paths``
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
    renderer: "Renderer"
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
    from ..limits import BYTES_PER_IMAGE_PIXEL, check_memory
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
    shiny = shiny_bsdfs(root)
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
    from ..maps.sources import ConcentratedSource
    return list(source.cones) if isinstance(source, ConcentratedSource) else directions.bright_cones(source)


def prepare(settings: Settings) -> Comparison:
    """Every check of a comparison, before the first render: the settings, the scene, the
    source (a map file read whole), the output folder (made by its first file), the
    ground truth's film. Paths are resolved against the working directory once, here."""
    from ..maps import sources
    from ..maps.envmap import load_source
    from ..mitsuba.registry import register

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
                                Renderer(settings.scene, settings, root), folder, resolutions(settings.params, settings.res),
                                environment=environment)
        _check_renders(comparison.renderer.load(comparison.truth()), settings)
    except BaseException:
        folder.release()  # the folder as it was, for the next run
        raise
    return comparison
