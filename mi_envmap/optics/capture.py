"""Dynamic environment maps: render a scene outward from a point into a map.

Two methods:

* ``texels`` (every parameterization): the ``map_sensor`` plugin traces rays from the
  point through every texel of the map, each texel the mean over its area in map space;
* ``cube-passes`` (cube maps): the lecture's multi-pass method, six 90-degree perspective
  renders from the point, one per face of the OpenGL face table, each laid out as that
  face is stored. A perspective pixel is the mean over its area on the face too, so the
  two methods make the same map, to noise.

Capturing from an object (``object_id``) places the point at the centre of its bounding
box and leaves the object out of the capture, as a reflective object's own map must.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import mitsuba as mi
import numpy as np

from .. import param as params
from ..maps.envmap import EnvMap
from ..errors import InputError, unknown_choice
from ..mitsuba.scene import load_xml, read_scene_xml

METHODS = ("texels", "cube-passes")


def remove_shape(root: ET.Element, object_id: str) -> None:
    """Remove the shape element with id ``object_id`` from the scene XML ``root``."""
    for parent in root.iter():
        for child in list(parent):
            if child.tag == "shape" and child.get("id") == object_id:
                parent.remove(child)
                return
    raise AssertionError("unreachable: the id was found before")


def capture_point(scene_path: str, at=None, object_id: str | None = None):
    """The capture point and the scene to capture, object left out.

    Returns
    -------
    (mi.ScalarPoint3f, mi.Scene)
    """
    if (at is None) == (object_id is None):
        raise InputError("give the capture point either as a position (--at X,Y,Z) or as an object (--object ID)")
    root = read_scene_xml(scene_path)
    full = load_xml(root, scene_path)
    box = full.bbox()
    if object_id is not None:
        shapes = {s.id(): s for s in full.shapes()}
        if object_id not in shapes:
            named = sorted(k for k in shapes if k and not k.startswith("__"))
            raise InputError(f"{scene_path}: no object with id {object_id!r}; the scene's objects: "
                             + (", ".join(named) if named else "(none has an id)"))
        point = shapes[object_id].bbox().center()
        remove_shape(root, object_id)
        del full, shapes
        scene = load_xml(root, scene_path)
    else:
        point = mi.ScalarPoint3f(*[float(c) for c in at])
        if not box.contains(point):
            raise InputError(f"capture point {tuple(float(c) for c in at)} lies outside the scene's bounds "
                             f"{tuple(box.min)} .. {tuple(box.max)}")
        scene = full
    return point, scene


def check_capture(param, resolution, spp, method="texels", seed=0):
    """The parameterization of a capture, after checking every argument and that the
    capture fits in memory (InputError otherwise), before any scene is loaded."""
    from ..limits import check_grid, check_render, check_seed
    check_seed(seed)
    if method not in METHODS:
        raise InputError(unknown_choice("capture method", method, METHODS))
    p = check_grid(param, resolution, work="capture")
    if method == "cube-passes" and not p.perspective_faces:
        raise InputError(f"the cube-passes method makes cube maps (faces that a 90-degree camera "
                         f"renders), not {p.name}; use --method texels")
    texels = p.texel_count(resolution)
    check_render(texels if method == "texels" else texels // p.face_count, spp,
                 f"capture of {p.name} at N = {resolution}")
    return p


def capture(scene, point, param=params.DEFAULT, resolution=64, spp=64, method="texels", seed=0) -> EnvMap:
    """Render ``scene`` outward from ``point`` into a map (see the module docstring).

    Parameters
    ----------
    scene : mi.Scene
        Loaded through ``mi_envmap.mitsuba.scene`` (so that its plugins are set up).
    point : mi.ScalarPoint3f
        Capture point, world space.
    param : str
        Parameterization of the result.
    resolution, spp, seed : int
        Face edge, samples per texel, seed.
    method : {'texels', 'cube-passes'}

    Returns
    -------
    EnvMap
    """
    p = check_capture(param, resolution, spp, method, seed)
    from ..mitsuba.registry import plugin_module, register
    register()
    integrator = scene.integrator() or mi.load_dict({"type": "path"})
    if method == "cube-passes":
        faces = [_render_face(scene, integrator, point, p, k, resolution, spp, seed) for k in range(p.face_count)]
        texels = np.stack(faces)
    else:
        width, height = plugin_module("map_sensor").film_size(p, resolution)
        sensor = mi.load_dict({
            "type": "map_sensor", "parameterization": p.name, "resolution": resolution,
            "origin": point,
            "film": {"type": "hdrfilm", "width": width, "height": height, "rfilter": {"type": "box"},
                     "pixel_format": "rgb"},
            "sampler": {"type": "independent", "sample_count": spp}})
        img = np.array(mi.render(scene, sensor=sensor, integrator=integrator, spp=spp, seed=seed),
                       dtype=np.float32)
        faces_, h, w = p.shape(resolution)
        texels = img.reshape(h, faces_, w, 3).transpose(1, 0, 2, 3).copy()
        texels[~p.texel_valid(resolution)] = 0.0
        del sensor
    return EnvMap(p, np.maximum(texels, 0.0))


def _render_face(scene, integrator, point, p, face: int, n: int, spp: int, seed: int) -> np.ndarray:
    """One 90-degree perspective render looking through face ``face`` of ``p`` (a map of
    ``perspective_faces``), oriented as the face is stored (texel column right, row down)."""
    uv = mi.Point2f([0.5, 0.6, 0.5], [0.5, 0.5, 0.6])
    d = np.array(p.map_to_direction(mi.UInt32([face] * 3), uv))
    forward, right, down = d[:, 0], d[:, 1] - d[:, 0], d[:, 2] - d[:, 0]
    up = -(down - np.dot(down, forward) * forward)
    origin = np.array([point[0], point[1], point[2]], dtype=np.float64)
    sensor = mi.load_dict({
        "type": "perspective", "fov": 90.0, "near_clip": 1e-4,
        "to_world": mi.ScalarTransform4f().look_at(origin=origin.tolist(), target=(origin + forward).tolist(),
                                                   up=(up / np.linalg.norm(up)).tolist()),
        "film": {"type": "hdrfilm", "width": n, "height": n, "rfilter": {"type": "box"}, "pixel_format": "rgb"},
        "sampler": {"type": "independent", "sample_count": spp}})
    img = np.array(mi.render(scene, sensor=sensor, integrator=integrator, spp=spp, seed=seed),
                   dtype=np.float32)
    # the camera's image right is forward x up; flip columns if the face's u runs the other way
    if np.dot(np.cross(forward, up), right) < 0:
        img = img[:, ::-1]
    return img
