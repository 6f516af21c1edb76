"""The ``reflectmap`` BSDF's part of scene loading.

Mitsuba has no way for a BSDF to emit what it looks up, so every shape whose BSDF is a
``reflectmap`` gets an attached surface emitter (``reflectmap_hook``) that returns the
looked-up radiance (:mod:`mi_envmap.optics.reflection`). :func:`rewrite_xml` and
:func:`rewrite_dict` add it before Mitsuba parses the scene; after the load
:func:`prepare_scene` hands each BSDF the camera and, by default, the scene's
environment map. :mod:`.scene`'s loaders call all three.
"""

from __future__ import annotations

import copy
import xml.etree.ElementTree as ET

import mitsuba as mi

from ..errors import InputError

#: The attached emitter's registered name.
HOOK_PLUGIN = "reflectmap_hook"


def rewrite_xml(text: str) -> str:
    """Give every shape whose BSDF is a ``reflectmap`` the attached hook emitter.

    Inline ``<bsdf type="reflectmap">`` elements are moved to the top level with an id
    (so that both the shape and the hook can reference them); shapes that ``<ref>`` a
    reflectmap BSDF get the hook too. Scenes without reflectmap come back unchanged.
    """
    if "reflectmap" not in text:  # left to Mitsuba's own parser, which is more lenient
        return text
    root = ET.fromstring(text)
    if root.find(".//bsdf[@type='reflectmap']") is None:
        return text
    weight = _hook_weight(any(True for _ in root.iter("emitter")))
    reflectmap_ids = {b.get("id") for b in root.iter("bsdf") if b.get("type") == "reflectmap" and b.get("id")}
    counter = 0
    hoisted = []
    for shape in list(root.iter("shape")):
        for child in list(shape):
            target = None
            if child.tag == "bsdf" and child.get("type") == "reflectmap":
                if not child.get("id"):
                    counter += 1
                    child.set("id", f"__reflectmap_{counter}")
                target = child.get("id")
                shape.remove(child)
                hoisted.append(child)
                ref = ET.Element("ref", {"id": target})
                shape.insert(0, ref)
            elif child.tag == "ref" and child.get("id") in reflectmap_ids and child.get("name") in (None, "bsdf"):
                target = child.get("id")
            if target is not None:
                if any(e.tag == "emitter" for e in shape):
                    raise InputError(f"shape with reflectmap BSDF {target!r} already has an emitter; "
                                     "a reflection-mapped surface cannot also be an area light")
                hook = ET.SubElement(shape, "emitter", {"type": HOOK_PLUGIN})
                ET.SubElement(hook, "ref", {"name": "bsdf", "id": target})
                ET.SubElement(hook, "float", {"name": "sampling_weight", "value": weight})
    # after the scene's <default> parameters, which the hoisted BSDFs may use
    first = max((i + 1 for i, e in enumerate(root) if e.tag == "default"), default=0)
    for k, b in enumerate(hoisted):
        root.insert(first + k, b)
    return ET.tostring(root, encoding="unicode")


def rewrite_dict(scene: dict) -> dict:
    """:func:`rewrite_xml` for ``mi.load_dict`` scene dictionaries (returns a new dict)."""
    out = copy.copy(scene)
    def is_emitter(v):
        return isinstance(v, dict) and (v.get("type", "").endswith(("envmap", "emitter")) or v.get("type") in
                                        ("constant", "sunsky", "area", "point", "spot", "directional"))
    has_emitters = any(is_emitter(v) or (isinstance(v, dict) and any(is_emitter(w) for w in v.values()))
                       for v in scene.values())
    weight = float(_hook_weight(has_emitters))
    for key, value in scene.items():
        if not isinstance(value, dict) or value.get("type") in (None, "scene"):
            continue
        bsdf = next((v for v in value.values() if isinstance(v, dict) and v.get("type") == "reflectmap"), None)
        if bsdf is None:
            continue
        shape = dict(value)
        bsdf_key = next(k for k, v in value.items() if v is bsdf)
        obj = mi.load_dict(bsdf)
        shape[bsdf_key] = obj
        shape["__reflectmap_hook"] = {"type": HOOK_PLUGIN, "bsdf": obj, "sampling_weight": weight}
        out[key] = shape
    return out


def _hook_weight(scene_has_emitters: bool) -> str:
    """The hooks' sampling weight: 0, so that light sampling never picks them - unless they
    would be the scene's only emitters, where Mitsuba refuses a total weight of 0 (and
    picking them costs nothing: there is no light to miss)."""
    return "0" if scene_has_emitters else "1"


def prepare_scene(scene: "mi.Scene") -> None:
    """Hand every reflectmap BSDF the scene's camera (cone spread, eye frame) and, where
    it has no map of its own, the scene's environment map (when it is one of ours)."""
    from .registry import plugin_module
    is_reflectmap = plugin_module("reflectmap").is_reflectmap
    shapes = [s for s in scene.shapes() if is_reflectmap(s.bsdf())]
    if not shapes:
        return
    sensor = scene.sensors()[0] if scene.sensors() else None
    environment = scene.environment()
    env_map = None
    if environment is not None and plugin_module("envmap_emitter").is_envmap_emitter(environment):
        env_map = environment.scaled_envmap()
    for shape in shapes:
        shape.bsdf().attach(scene, shape, sensor, env_map)
