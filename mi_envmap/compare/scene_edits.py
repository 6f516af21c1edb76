"""The scene as written, edited for compare: its environment read into a :class:`SceneEnvironment`,
the ground truth's and the configurations' environments put in its place, shiny BSDFs switched
to ``reflectmap``."""

from __future__ import annotations

import copy
import math
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field

import mitsuba as mi
import numpy as np

from .. import io
from .. import param as params
from ..errors import InputError
from ..param.latlong import LatLong
from .settings import (
    ENVIRONMENT_PARAMETERS, ENVIRONMENT_TYPES, MAP_PLUGINS, OTHER_EMITTER_TYPES, SHINY_TYPES,
    SUNSKY_MODEL)


def xml_property(element: ET.Element, name: str):
    for child in element:
        if child.get("name") == name:
            return child.get("value")
    return None


def environment_elements(root: ET.Element) -> list[ET.Element]:
    """The environment emitters at the top of a scene (:data:`ENVIRONMENT_TYPES`)."""
    return [e for e in root if e.tag == "emitter" and e.get("type") in ENVIRONMENT_TYPES]


def substitute_parameters(value: str, root: ET.Element) -> str:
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
    envs = environment_elements(root)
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
    configuration ("The scene as written" in ``mi_envmap.compare``): a source lights the scene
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
        return xml_element("transform", {"name": "to_world"},
                        [xml_element("matrix", {"value": " ".join(repr(float(v)) for v in m.ravel())})])

    def children(self, angle: float = 0.0) -> list[ET.Element]:
        """The frame, scale and sampling an environment plugin of ours is given."""
        return [self.to_world(angle), xml_element("float", {"name": "scale", "value": repr(self.scale)}),
                xml_element("boolean", {"name": "mis_compensation", "value": str(self.mis_compensation).lower()})]

    def axis_to_world(self, axis) -> tuple[float, float, float]:
        """A direction of the source's frame (a cone's axis) in the world."""
        d = self.frame @ np.asarray(axis, dtype=np.float64)
        return tuple(float(v) for v in d / np.linalg.norm(d))

    def directions_to_map(self, d: np.ndarray) -> np.ndarray:
        """(..., 3) world directions in the source's frame (unit)."""
        m = d @ np.linalg.inv(self.frame).T
        return m / np.linalg.norm(m, axis=-1, keepdims=True)


def _number(env: ET.Element, root: ET.Element, name: str, default: float, scene_path: str) -> float:
    value = xml_property(env, name)
    if value is None:
        return default
    try:
        number = float(substitute_parameters(value, root))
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
    from ..mitsuba.scene import xml_transform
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
    convention = xml_property(env, "convention")
    if kind in MAP_PLUGINS and convention is not None:
        p = params.get(MAP_PLUGINS[kind])
        convention = substitute_parameters(convention, root)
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
    envs = environment_elements(root)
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
    mis = substitute_parameters(xml_property(env, "mis_compensation") or "false", root).strip().lower() == "true"
    sampling = tuple(copy.deepcopy(c) for c in env if kind == "analytic_envmap" and c.get("name") in
                     ("resolution", "samples"))
    return SceneEnvironment(kind, env.get("id"), _frame(env, root, scene_path), scale, mis, sampling)


def _vector(env: ET.Element, root: ET.Element, name: str) -> np.ndarray:
    """A ``<vector>`` parameter (``value="x, y, z"`` or ``x=.. y=.. z=..``) as numbers."""
    e = next(c for c in env if c.get("name") == name)
    if e.get("value") is not None:
        parts = substitute_parameters(e.get("value"), root).replace(",", " ").split()
    else:
        parts = [substitute_parameters(e.get(axis, "0"), root) for axis in "xyz"]
    return np.array([float(v) for v in parts], dtype=np.float64)


def _sunsky_source(env: ET.Element, root: ET.Element, scene_path: str) -> str:
    """``builtin:sunsky?...`` of the scene's sunsky: its sun_direction in the source's frame
    (:attr:`SceneEnvironment.frame`) as elevation and azimuth, its turbidity."""
    from ..maps.sources import SUNSKY_DEFAULTS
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
    envs = environment_elements(root)
    if not envs:
        raise InputError(f"{scene_path}: the scene has no environment emitter; give --source")
    env = envs[0]
    kind = env.get("type")
    base = os.path.dirname(os.path.abspath(scene_path))
    if kind == "sunsky":
        return _sunsky_source(env, root, scene_path)
    if kind == "envmap" or kind.endswith("_envmap"):
        spec = xml_property(env, "source") or xml_property(env, "filename")
        spec = substitute_parameters(spec, root) if spec else spec
        if spec:
            return spec if spec.startswith("builtin:") or os.path.isabs(spec) else os.path.join(base, spec)
    raise InputError(f"{scene_path}: cannot tell the source of its {kind!r} environment; give --source")


def check_scene_map(root: ET.Element, scene_path: str, spec: str) -> None:
    """InputError where the scene's own map file reads otherwise than its emitter reads it: compare
    reads a source by its header or size alone (its ``layout`` and parameterization unseen)."""
    envs = environment_elements(root)
    kind = envs[0].get("type") if envs else None
    if kind not in MAP_PLUGINS and kind != "envmap" or spec.startswith("builtin:"):
        return
    want = MAP_PLUGINS.get(kind, LatLong.name)  # Mitsuba's envmap reads lat-long
    layout = xml_property(envs[0], "layout")
    try:
        mf = io.read_map(spec)
    except InputError as e:
        raise InputError(f"{scene_path}: compare reads the environment's map by its header or size alone, and "
                         f"{e}; write it with its parameterization recorded (mi-envmap convert)") from None
    layout = substitute_parameters(layout, root) if layout else None
    if mf.param != want or (layout is not None and io.read_map(spec, want, layout).layout != mf.layout):
        raise InputError(f"{scene_path}: the {kind} environment reads {spec} as {want}"
                         f"{'' if layout is None else f' ({layout})'}, compare as {mf.param} ({mf.layout}); "
                         "write it with its parameterization recorded (mi-envmap convert)")


def xml_element(tag: str, attrs: dict, children=()) -> ET.Element:
    e = ET.Element(tag, {k: str(v) for k, v in attrs.items()})
    for c in children:
        e.append(c)
    return e


def string_property(name, value):
    return xml_element("string", {"name": name, "value": value})


def ground_truth_environment(spec: str, environment: SceneEnvironment, angle: float = 0.0) -> ET.Element:
    """The environment as its source gives it exactly, in the scene's frame and scale, turned
    by ``angle`` degrees about the world's +Y."""
    from ..maps import sources
    if spec.startswith("builtin:sunsky"):
        options = sources.sunsky_options(spec)
        frame = environment.world_frame(angle)
        # sunsky takes its sun direction in the world, its sky in its to_world's frame
        d = frame @ np.array(sources.direction_from_angles(options["azimuth"], options["elevation"]))
        return xml_element("emitter", {"type": "sunsky"}, [
            environment.to_world(angle, _SUNSKY_ZENITH.T),
            xml_element("vector", {"name": "sun_direction", "x": d[0], "y": d[1], "z": d[2]}),
            xml_element("float", {"name": "turbidity", "value": options["turbidity"]}),
            *(xml_element("float", {"name": name, "value": repr(environment.scale)})
              for name in ("sun_scale", "sky_scale"))])
    if spec.startswith("builtin:"):
        return xml_element("emitter", {"type": "analytic_envmap"}, [string_property("source", spec), *environment.children(angle),
                                                                 *copy.deepcopy(environment.sampling)])
    mf = io.read_map(spec)
    p = params.get(mf.param)
    kind = "envmap" if p.mitsuba_envmap else p.plugin_name  # Mitsuba's own plugin where it reads the file
    return xml_element("emitter", {"type": kind}, [string_property("filename", os.path.abspath(spec)),
                                                *environment.children(angle)])


def configuration_environment(spec: str, param: str, resolution: int, filt: str, environment: SceneEnvironment,
                              angle: float = 0.0):
    return xml_element("emitter", {"type": f"{param}_envmap"}, [
        string_property("source", spec), xml_element("integer", {"name": "resolution", "value": resolution}),
        string_property("filter", filt), *environment.children(angle)])


def top_level_copy(root: ET.Element) -> ET.Element:
    """A copy of ``root`` whose own children may be replaced, the elements below them
    shared with ``root`` (a deep copy of a scene of hundreds of shapes costs a second)."""
    out = ET.Element(root.tag, dict(root.attrib))
    out.text, out.tail = root.text, root.tail
    out.extend(list(root))
    return out


def replace_environment(root: ET.Element, env: ET.Element, environment: SceneEnvironment) -> ET.Element:
    """A copy of ``root`` with ``env`` in the place of its environment, under its id."""
    out = top_level_copy(root)
    if environment.id is not None:
        env.set("id", environment.id)
    old = environment_elements(out)
    index = list(out).index(old[0]) if old else len(out)
    for e in old:
        out.remove(e)
    out.insert(index, env)
    return out


def shiny_bsdfs(root: ET.Element) -> list[tuple[ET.Element, ET.Element]]:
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
            children.append(xml_element("float", {"name": "roughness", "value": c.get("value")}))
    if bsdf.get("type") == "roughconductor" and xml_property(bsdf, "alpha") is None:
        children.append(xml_element("float", {"name": "roughness", "value": 0.1}))  # Mitsuba's default
    return xml_element("bsdf", {"type": "reflectmap"}, children)


def switch_to_reflectmap(root: ET.Element, maps) -> ET.Element:
    """A copy of ``root`` with every conductor replaced by ``reflectmap``; ``maps(shape_id)``
    gives the map's XML children for each shiny shape."""
    out = copy.deepcopy(root)
    by_id = {b.get("id"): b for b in out.iter("bsdf") if b.get("id")}
    for shape, child in shiny_bsdfs(out):
        bsdf = by_id[child.get("id")] if child.tag == "ref" else child
        index = list(shape).index(child)
        shape.remove(child)
        shape.insert(index, _reflectmap_element(bsdf, maps(shape.get("id"))))
    return out
