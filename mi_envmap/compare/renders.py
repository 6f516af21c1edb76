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
from .scene_edits import (
    SceneEnvironment, environment_elements, substitute_parameters, top_level_copy, xml_element, xml_property)
from .settings import SEAM_TEXELS, Settings


class Renderer:
    """Loads edited scenes (relative paths from the scene's folder) and renders them.

    The last scene loaded is kept and given again for the same XML (a truth's pair, floor
    and pixel-centre renders and its masks, a configuration's pairs and pixel centres), and
    dropped before another loads: Dr.Jit compiles every live emitter into a render's
    kernel, so no two are alive at once. An XML that differs from the kept scene's only in
    its environment's ``to_world`` (a flicker frame) turns the kept scene's environment
    through ``mi.traverse`` instead of loading it again: the same scene, its frame an
    opaque value (one kernel for every frame). The sample count is not in the XML: each
    render gives its own to ``mi.render``. :meth:`release` drops the scene.

    ``base``, the scene's XML as read, names the top-level elements that the edited scenes
    share with it unchanged (:func:`top_level_copy`): they are never serialized again to
    tell two scenes apart."""

    def __init__(self, scene_path: str, settings: Settings, base: ET.Element | None = None):
        self.scene_path = scene_path
        self.settings = settings
        self._shared = {id(e): (k, e) for k, e in enumerate(base if base is not None else ())}
        self._loaded = None  # (XML key, its key without the environment's to_world, scene)

    def load(self, root: ET.Element):
        """The scene of ``root``, its film at the settings' size, its sampler at the
        settings' samples: the kept one where it is the same or turned."""
        from ..mitsuba.scene import load_xml
        root = top_level_copy(root)
        sensor = root.find("sensor")
        if sensor is not None:  # the only element edited below the top level
            root[list(root).index(sensor)] = copy.deepcopy(sensor)
        if root.find("integrator") is None:
            root.insert(0, xml_element("integrator", {"type": "path"}))
        self._set_film(root)
        key, unturned, frame = self._keys(root)
        if self._loaded is not None and self._loaded[0] != key and unturned is not None \
                and self._loaded[1] == unturned and _turn(self._loaded[2], frame):
            self._loaded = (key, unturned, self._loaded[2])
        elif self._loaded is None or self._loaded[0] != key:
            self.release()
            self._loaded = (key, unturned, load_xml(root, self.scene_path))
        return self._loaded[2]

    def _keys(self, root: ET.Element):
        """What tells two scenes apart: the XML (its shared elements by their place in the
        base), the same without the environment's ``to_world`` (None where the environment
        cannot be turned: none, or a ``convention`` beside its frame) and that frame's
        (4, 4) matrix."""
        envs = environment_elements(root)
        env = envs[0] if len(envs) == 1 else None
        transform = None if env is None else next(
            (e for e in env if e.tag == "transform" and e.get("name") == "to_world"), None)
        if transform is not None and xml_property(env, "convention") is not None:
            transform = None
        parts, rest = [repr(sorted(root.attrib.items()))], []
        for child in root:
            shared = self._shared.get(id(child))
            if shared is not None and shared[1] is child:
                parts.append(shared[0])
                rest.append(shared[0])
                continue
            parts.append(ET.tostring(child, encoding="unicode"))
            if child is env and transform is not None:
                bare = top_level_copy(env)
                bare.remove(transform)
                rest.append(ET.tostring(bare, encoding="unicode"))
            else:
                rest.append(parts[-1])
        if transform is None:
            return tuple(parts), None, None
        return tuple(parts), tuple(rest), _transform_matrix(root, transform)

    def release(self) -> None:
        """Drop the scene kept for the next load."""
        self._loaded = None
        gc.collect()

    def _set_film(self, root):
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
            xml_element("integer", {"name": "sample_count", "value": self.settings.spp})]))

    def render(self, root, seeds, spp=None) -> np.ndarray:
        """The scene loaded once and rendered with each seed at ``spp`` samples (default
        the settings'): (len(seeds), H, W, 3) float32."""
        from ..errors import naming
        scene = self.load(root)
        out = []
        with naming(self.scene_path):
            for seed in seeds:
                out.append(np.array(mi.render(scene, seed=seed, spp=spp or 0), dtype=np.float32)[..., :3])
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


def _transform_matrix(root: ET.Element, transform: ET.Element) -> np.ndarray:
    """(4, 4) float64 matrix of a ``<transform>``: its one ``<matrix>`` read directly,
    any other through Mitsuba's parser (:func:`mi_envmap.mitsuba.scene.xml_transform`)."""
    from ..mitsuba.scene import xml_transform
    children = list(transform)
    value = children[0].get("value", "$") if len(children) == 1 and children[0].tag == "matrix" else "$"
    if "$" not in value:
        numbers = value.replace(",", " ").split()
        if len(numbers) == 16:
            return np.array([float(v) for v in numbers], dtype=np.float64).reshape(4, 4)
    return xml_transform(root, transform)


def _turn(scene, matrix: np.ndarray) -> bool:
    """Give the loaded ``scene``'s environment the frame ``matrix`` (4 x 4) through
    ``mi.traverse``, the matrix and its inverse rounded from float64 as Mitsuba's parser
    rounds them; False (nothing changed) where the environment has no ``to_world`` there."""
    env = scene.environment()
    parameters = mi.traverse(env) if env is not None else None
    if parameters is None or "to_world" not in parameters.keys():
        return False
    inverse = np.linalg.inv(matrix).T
    parameters["to_world"] = mi.Transform4f(mi.ScalarTransform4f(mi.ScalarMatrix4f(matrix.astype(np.float32)),
                                                                 mi.ScalarMatrix4f(inverse.astype(np.float32))))
    parameters.update()
    return True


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
