"""compare's render-and-measure stages (the ground truth, each configuration, the rankings) and
:func:`run`, which calls every stage in turn."""

from __future__ import annotations

import copy
import math
import platform
import time
import xml.etree.ElementTree as ET
from dataclasses import replace

import drjit as dr
import mitsuba as mi
import numpy as np

from ..measure import aliasing, directions, stats
from .. import io, report
from .. import param as params
from ..measure.figures import FIGURES, definition
from ..param.cube import CubeMap
from .estimates import HEADLINE, Pairs, measure_pairs, reading, readings, verdict_thresholds
from .images import configuration_images, error_share, save_heatmap, save_render
from .renders import concentrated_mask, emitters_visible, seam_masks
from .scene_edits import (
    configuration_environment, replace_environment, string_property, switch_to_reflectmap,
    xml_element)
from .settings import INDISTINGUISHABLE, INTERVAL, LEVEL, REGIONS, SUN_TEXELS, Settings, pair_seeds
from .comparison import Comparison, Outcome, References, Renders, prepare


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


def figure_definitions() -> dict:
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
    images = {"render": save_render(c.out, "reference.exr", refs.images[0])}
    if refs.regions["concentrated"] is not None:
        images["concentrated"] = save_heatmap(c.out, "concentrated_mask.png", refs.regions["concentrated"].astype(np.float32),
                                       "pixels that see a concentrated source", "in mask", vmin=0.0, vmax=1.0)
    results = {
        "settings": {**s.as_dict(), "source": c.spec, "resolutions": c.resolutions,
                     "texel_count": params.get(CubeMap.name).texel_count(s.res)},
        "versions": {"mitsuba": mi.__version__, "drjit": dr.__version__, "variant": mi.variant(),
                     "python": platform.python_version()},
        "timings": {"reference": refs.seconds},
        "statistics": _statistics(c, refs),
        "definitions": figure_definitions(),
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
        children = [string_property("parameterization", p), string_property("source", c.spec),
                    xml_element("integer", {"name": "resolution", "value": n}), string_property("filter", s.filter),
                    c.environment.to_world(angle),
                    xml_element("float", {"name": "scale", "value": repr(c.environment.scale)})]
        return switch_to_reflectmap(truth, lambda shape_id: children)
    # dynamic: one capture per object, angle and pair, from the object's centre
    seed = pair_seeds(s, "capture")[pair]
    return switch_to_reflectmap(truth, lambda shape_id: [
        string_property("filename", _captured(c, truth, shape_id, p, angle, seed)), string_property("filter", s.filter)])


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
    from ..maps.envmap import bake, bake_check
    from ..maps.sources import ConcentratedSource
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
    estimates["seam"] = {"rmse": reading("rmse", stats.squared_bias(renders.images, refs.images, mask=seam),
                                          verdict_thresholds(refs.images, {"seam": seam})["seam"]["rmse"])} \
        if seam.any() else None
    direction = direction_error(c, p) if mode != "dynamic" else None
    bias = np.sqrt(np.maximum(stats.squared_bias_map(renders.images, refs.images), 0.0))
    images = configuration_images(c.out, name, p, n, renders.images[0], bias, pairs.maps("flip")[0], alias_map,
                                   seam, direction)
    entry = {"name": name, "param": p, "mode": mode, "filter": c.settings.filter, "resolution": n,
             "texels": params.get(p).texel_count(n), "estimates": estimates,
             "direction": None if direction is None else direction.regions(),
             "metrics": {"seam_pixel_share": float(seam.mean()),
                         "seam_error_share": error_share(pairs.maps("relmse").mean(axis=0), seam),
                         **({} if direction is None else _bake_figures(c.bake_checks[p], direction))},
             "images": images}
    return entry, summaries, renders.seconds


def _bake_figures(check: dict, direction: directions.QuadratureError) -> dict:
    """The configuration's bake figures (its map against a converged bake of the same grid)
    from its bake check and direction-space error."""
    total = direction.total.relative
    share = (check["relative_rms"] / total) ** 2 if total > 0 else math.nan
    return {"bake_error_rel": check["relative_rms"], "bake_error_share": share}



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
    """Run a comparison (see ``mi_envmap.compare``): every stage in turn.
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


def _captured(c: Comparison, truth: ET.Element, shape_id: str, p: str, angle: float, seed: int) -> str:
    """Capture (once per object, parameterization, angle and seed) and return the map's path."""
    from ..optics.capture import capture, remove_shape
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
