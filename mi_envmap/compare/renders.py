"""Rendering for compare: one renderer that keeps the last scene loaded, the environment direction
seen by each pixel, and the masks drawn from it (seams, concentrated light)."""

from __future__ import annotations

import copy
import gc
import xml.etree.ElementTree as ET

import drjit as dr
import mitsuba as mi
import numpy as np

from .. import param as params
from ..mitsuba.camera import camera_rays
from ..errors import InputError
from .scene_edits import SceneEnvironment, substitute_parameters, top_level_copy, xml_element, xml_property
from .settings import SEAM_TEXELS, Settings


class Renderer:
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
        from ..mitsuba.scene import load_xml
        root = top_level_copy(root)
        sensor = root.find("sensor")
        if sensor is not None:  # the only element edited below the top level
            root[list(root).index(sensor)] = copy.deepcopy(sensor)
        if root.find("integrator") is None:
            root.insert(0, xml_element("integrator", {"type": "path"}))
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
            film = xml_element("film", {"type": "hdrfilm"})
            sensor.append(film)
        for key, value in (("width", self.settings.width), ("height", self.settings.height)):
            if value:
                for c in list(film):
                    if c.get("name") == key:
                        film.remove(c)
                film.append(xml_element("integer", {"name": key, "value": value}))
        for c in list(film):
            if c.tag == "rfilter":
                film.remove(c)
        film.append(xml_element("rfilter", {"type": "box"}))
        for c in list(sensor):
            if c.tag == "sampler":
                sensor.remove(c)
        sensor.append(xml_element("sampler", {"type": "independent"}, [
            xml_element("integer", {"name": "sample_count", "value": spp or self.settings.spp})]))

    def render(self, root, seeds, spp=None) -> np.ndarray:
        """The scene loaded once and rendered with each seed: (len(seeds), H, W, 3) float32."""
        from ..errors import naming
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
        from ..errors import naming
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


def environment_directions(scene) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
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
    hidden = xml_property(integrator, "hide_emitters") if integrator is not None else None
    return substitute_parameters(hidden, root).strip().lower() != "true" if hidden else True


def seam_masks(scene, param_names, texel_angles, include_background=True,
               environment: SceneEnvironment | None = None) -> dict[str, np.ndarray]:
    """Per parameterization, the pixels that see the environment across one of its seams:
    whose environment direction lies near the seam, the mirror direction where the camera
    ray hits a shiny (delta or glossy, not diffuse) surface and, with
    ``include_background`` (the emitter mode, where the camera sees the environment:
    :func:`emitters_visible`), the camera ray itself where it misses. Background that the
    camera does not see, and diffuse surfaces, are never in it. The seams are those of
    the map in ``environment``'s frame (default: the world's)."""
    d, shiny, background = environment_directions(scene)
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
    d, shiny, background = environment_directions(scene)
    kind = np.where(shiny, 1, np.where(background, 2, 0))
    footprint = _pixel_footprint(d, kind)
    mask = np.zeros(kind.shape, dtype=bool)
    for cone, extra in zip(cones, widening):
        axis = np.asarray(cone.axis, dtype=np.float64) / np.linalg.norm(cone.axis)
        angle = np.arccos(np.clip(d @ axis, -1.0, 1.0))
        mask |= angle <= cone.half_angle + extra + footprint
    return mask & (kind > 0)
