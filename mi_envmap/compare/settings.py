"""compare's settings, its constants and the seeds each role owns (:func:`pair_seeds`)."""

from __future__ import annotations

from dataclasses import dataclass

from ..measure import stats
from .. import param as params


MODES = ("emitter", "reflectmap", "dynamic")
#: The package's map emitters: plugin name -> parameterization.
MAP_PLUGINS = {p.plugin_name: name for name, p in params.PARAMETERIZATIONS.items()}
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
                "scale", "mis_compensation") for plugin in MAP_PLUGINS},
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
