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

The package, one module per stage: :mod:`.settings` (the options, constants and seeds),
:mod:`.scene_edits` (the scene as written and the environments put in it), :mod:`.renders`
(the renderer and the per-pixel masks), :mod:`.estimates` (the figures from the seed pairs),
:mod:`.comparison` (:func:`prepare` and the records passed between stages), :mod:`.stages` (the
renders and measures of each stage, and :func:`run`) and :mod:`.images` (the heatmaps).
Every public name is also reachable here, as ``mi_envmap.compare.<name>``.
"""

from __future__ import annotations

from .settings import (
    ENVIRONMENT_PARAMETERS, ENVIRONMENT_TYPES, INDISTINGUISHABLE, INTERVAL, LEVEL, MAX_SEED,
    MIN_SEEDS, MODES, OTHER_EMITTER_TYPES, REGIONS, SEAM_TEXELS, SEED_BLOCK, SHINY_TYPES,
    SUNSKY_MODEL, SUN_TEXELS, Settings, pair_seeds)
from .scene_edits import (
    SceneEnvironment, check_one_environment, check_scene_map, configuration_environment,
    ground_truth_environment, replace_environment, scene_environment, scene_source,
    switch_to_reflectmap)
from .renders import (
    concentrated_mask, emitters_visible, environment_directions, seam_masks)
from .estimates import (
    HEADLINE, IMAGE_FIGURES, Pairs, measure_pairs, reading, readings, verdict_thresholds)
from .comparison import (
    Comparison, Outcome, References, Renders, check_unique, prepare, resolutions, source_cones)
from .stages import (
    aliasing_figures, compare_configuration, configuration_scene, direction_error, figure_definitions,
    image_regions,
    rank_configurations, reference_results, render_configuration, render_references, run)

__all__ = [
    "ENVIRONMENT_PARAMETERS", "ENVIRONMENT_TYPES", "INDISTINGUISHABLE", "INTERVAL", "LEVEL",
    "MAX_SEED", "MIN_SEEDS", "MODES", "OTHER_EMITTER_TYPES", "REGIONS", "SEAM_TEXELS",
    "SEED_BLOCK", "SHINY_TYPES", "SUNSKY_MODEL", "SUN_TEXELS", "Settings", "pair_seeds",
    "SceneEnvironment", "check_one_environment", "check_scene_map", "configuration_environment",
    "ground_truth_environment", "replace_environment", "scene_environment", "scene_source",
    "switch_to_reflectmap", "concentrated_mask", "emitters_visible", "environment_directions",
    "seam_masks", "HEADLINE", "IMAGE_FIGURES", "Pairs", "measure_pairs", "reading", "readings",
    "verdict_thresholds", "Comparison", "Outcome", "References", "Renders", "check_unique",
    "prepare", "resolutions", "source_cones", "aliasing_figures", "compare_configuration",
    "configuration_scene", "direction_error", "figure_definitions", "image_regions",
    "rank_configurations", "reference_results", "render_configuration", "render_references", "run",
]
