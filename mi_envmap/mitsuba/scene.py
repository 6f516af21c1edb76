"""Loading Mitsuba scenes that use the package's plugins.

:func:`load_file` and :func:`load_dict` are ``mi.load_file`` / ``mi.load_dict`` plus
what a scene with these plugins needs:

1. the plugins are registered under the active variant (:func:`mi_envmap.register`);
2. after loading, every emitter of ours learns the scene's bounding sphere through
   ``set_scene``. Mitsuba calls ``set_scene`` on its own C++ emitters but never on
   emitters written in Python; without it the environment's shadow rays are sized
   for a default sphere, which lets light through occluders beyond it, and light
   tracing (``ptracer``) starts its rays on the wrong sphere;
3. an error raised by one of our plugins while Mitsuba's parser builds it comes back
   as that error (an :class:`~mi_envmap.errors.InputError` naming the plugin and the
   parameter), not as the parser's RuntimeError with a Python traceback in its text;
   any other error of Mitsuba's (a malformed file, an unused ``$`` parameter, a plugin
   Mitsuba refuses) is an InputError naming the scene, with Mitsuba's reason on one
   line (:func:`mitsuba_reason`; its whole text stays in the ``__cause__``).
"""

from __future__ import annotations

import codecs
import os
import re
import xml.etree.ElementTree as ET

from ..errors import InputError, MiEnvmapError, naming

__all__ = ["load_file", "load_dict", "load_string", "load_xml", "absolute_paths", "attach_scene",
           "plugin_error", "mitsuba_reason", "read_scene_xml", "read_scene_text", "check_scene_xml",
           "reached_files", "xml_transform"]


def plugin_error(err: BaseException) -> MiEnvmapError | None:
    """The error of one of our plugins behind a Mitsuba error, or None.

    Mitsuba's parser wraps an exception raised in a Python plugin's constructor into
    a RuntimeError whose text holds the original message; errors raised in plugin
    code during a render surface as ``drjit`` errors whose ``__cause__`` chain holds
    the original exception.
    """
    seen = set()
    e = err
    while e is not None and id(e) not in seen:
        if isinstance(e, MiEnvmapError):
            return e
        seen.add(id(e))
        e = e.__cause__ or e.__context__
    from .toolkit import pop_plugin_error
    found = pop_plugin_error(str(err))
    if found is not None:
        return found
    m = re.search(r"mi_envmap\.errors\.(\w+Error): (.+)$|(?:InputError|SetupError): (.+)$",
                  str(err), re.S)
    if m:
        return InputError((m.group(2) or m.group(3)).strip())
    return None


def mitsuba_reason(err: BaseException) -> str:
    """What a Mitsuba or Dr.Jit error says, on one line: the innermost error it was raised
    from (Dr.Jit's wrappers say only "see above"), without the ``[parser.cpp:1087]``
    source tags and without a Python traceback that Mitsuba's text may quote."""
    seen = set()
    while err.__cause__ is not None and id(err.__cause__) not in seen:
        seen.add(id(err))
        err = err.__cause__
    text = str(err).split("Traceback (most recent call last)")[0]
    text = re.sub(r"\[[\w.]+:\d+\]\s*", "", text)
    return " ".join(text.split()).rstrip(":")


def attach_scene(scene):
    """Call ``set_scene(scene)`` on every emitter of ours in ``scene``; returns the scene."""
    from .registry import plugin_module
    module = plugin_module("envmap_emitter")
    emitters = list(scene.emitters())
    env = scene.environment()
    if env is not None:
        emitters.append(env)
    done = set()
    for em in emitters:
        if module.is_envmap_emitter(em) and id(em) not in done:
            em.set_scene(scene)
            done.add(id(em))
    return scene


def _load(loader, what, *args, **kwargs):
    from .registry import register
    from .reflectmap_scenes import prepare_scene
    register()
    # Mitsuba's parallel parser builds plugins on worker threads; with a sunsky emitter
    # among them loads failed now and then (std::bad_alloc, basic_string::_M_create,
    # crashes: 2 of 9 loads of one scene), never on the calling thread
    kwargs.setdefault("parallel", False)
    try:
        scene = loader(*args, **kwargs)
    except RuntimeError as e:
        found = plugin_error(e)
        if found is not None:
            raise found from None
        raise InputError(f"{what}: Mitsuba cannot load the scene: {mitsuba_reason(e)}") from e
    if not hasattr(scene, "environment"):
        return scene
    attach_scene(scene)
    prepare_scene(scene)
    return scene


def load_file(path, **kwargs):
    """Load a Mitsuba scene file (XML) that may use the package's plugins.

    Parameters
    ----------
    path : str or path-like
        The scene file.
    **kwargs
        Passed to ``mi.load_file``: ``$`` parameters of the scene (e.g. ``spp=16``),
        ``update_scene``, ``parallel``, ``optimize``.

    Returns
    -------
    mitsuba.Scene
        With the bounding sphere set on every emitter of ours.

    Raises
    ------
    InputError
        A missing file, an error in the scene, or bad parameters of one of our
        plugins (its own message).
    """
    import mitsuba as mi
    from .reflectmap_scenes import rewrite_xml
    path = os.fspath(path)
    reached_files(path)  # every XML file Mitsuba will parse, checked before it does
    text = read_scene_text(path)
    try:
        rewritten = rewrite_xml(text)
    except ET.ParseError as e:
        raise InputError(f"{path}: not a readable XML scene ({e})") from None
    if rewritten is text:
        return _load(mi.load_file, path, path, **kwargs)
    # a rewritten reflectmap scene is loaded from text: its relative paths made absolute
    root = absolute_paths(ET.fromstring(rewritten), os.path.dirname(os.path.abspath(path)))
    return _load(mi.load_string, path, ET.tostring(root, encoding="unicode"), **kwargs)


def _scene_bytes(path: str) -> bytes:
    if not os.path.isfile(path):
        raise InputError(f"{path}: no such scene file")
    with open(path, "rb") as f:
        return f.read()


#: Byte-order marks and their encodings, UTF-32 first (its little-endian mark starts
#: with UTF-16's).
_BOMS = ((codecs.BOM_UTF32_LE, "utf-32"), (codecs.BOM_UTF32_BE, "utf-32"), (codecs.BOM_UTF16_LE, "utf-16"),
         (codecs.BOM_UTF16_BE, "utf-16"), (codecs.BOM_UTF8, "utf-8-sig"))


def read_scene_text(path) -> str:
    """The text of a scene file decoded as Mitsuba's parser decodes it: UTF-8, or UTF-16
    or UTF-32 after a byte-order mark (InputError for other bytes)."""
    path = os.fspath(path)
    data = _scene_bytes(path)
    encoding = next((name for bom, name in _BOMS if data.startswith(bom)), "utf-8")
    try:
        return data.decode(encoding)
    except UnicodeDecodeError as e:
        raise InputError(f"{path}: not {encoding.upper()} text (byte {data[e.start]:#04x} at offset {e.start}); "
                         "save the scene as UTF-8") from None


def check_scene_xml(data: bytes | str, name) -> None:
    """InputError unless ``data`` (a scene file's bytes, or text) is XML that Mitsuba's
    parser can take whole: well formed, nested at most :data:`~mi_envmap.limits.MAX_XML_DEPTH`
    deep, and no ``twosided`` BSDF inside another (Mitsuba builds a twosided's child once
    per side, so n nested ones build 2^n BSDFs: 24 took 17 s to load, 40 more than a
    minute). ``name`` is what the message calls the file."""
    from xml.parsers import expat

    from ..limits import MAX_XML_DEPTH

    parser = expat.ParserCreate()
    open_elements: list[tuple[str, str | None]] = []

    def start(tag, attributes):
        open_elements.append((tag, attributes.get("type")))
        where = f"{name}: line {parser.CurrentLineNumber}"
        if len(open_elements) > MAX_XML_DEPTH:
            raise InputError(f"{where}: elements nested more than {MAX_XML_DEPTH} deep; mi-envmap refuses "
                             "such a scene before Mitsuba's parser, which crashes on deep nesting")
        if (tag, attributes.get("type")) == ("bsdf", "twosided") and ("bsdf", "twosided") in open_elements[:-1]:
            raise InputError(f"{where}: a twosided BSDF inside another twosided BSDF; Mitsuba builds 2^n "
                             "BSDFs for n nested ones (one twosided BSDF is enough)")

    parser.StartElementHandler = start
    parser.EndElementHandler = lambda tag: open_elements.pop()
    try:
        parser.Parse(data, True)
    except expat.ExpatError as e:
        raise InputError(f"{name}: not a readable XML scene ({e})") from None


#: Parameters and attributes that name a file in a Mitsuba scene (meshes, textures,
#: maps, spectra, volumes, included scene files; ``source``: ours).
_FILE_PARAMETERS = ("filename", "source")


def reached_files(path, params: dict | None = None) -> list[str]:
    """Every file a scene file reaches: itself, the files it ``<include>``s and the files
    each of those names (meshes, textures, maps, spectra; includes recursively), as
    absolute paths, each once, the scene first. Each XML file is checked
    (:func:`check_scene_xml`) on the way, before Mitsuba's parser sees it.

    A relative name resolves, as Mitsuba's file resolver may resolve it, against the
    folder of the file that names it and against the scene's folder: every one that
    exists is listed. ``$name`` takes ``params`` (the values given on the command line),
    else the ``<default>`` values of the scene and of the naming file; names that are no
    file (``builtin:``, an unresolved ``$name``, a file that does not exist) are left out
    (Mitsuba reports a missing one when it loads)."""
    scene = os.path.abspath(os.fspath(path))
    found, todo, defaults = [scene], [scene], {}
    while todo:
        current = todo.pop(0)
        data = _scene_bytes(current)
        check_scene_xml(data, os.fspath(path) if current == scene else current)
        root = ET.fromstring(data)
        defaults = {**{d.get("name"): d.get("value", "") for d in root.iter("default")}, **defaults,
                    **{key: str(value) for key, value in (params or {}).items()}}
        for value, is_include in _named_files(root):
            for key, default in defaults.items():
                value = value.replace(f"${key}", default)
            if not value or value.startswith("builtin:"):
                continue
            for folder in dict.fromkeys((os.path.dirname(current), os.path.dirname(scene))):
                candidate = os.path.normpath(os.path.join(folder, value))
                if os.path.isfile(candidate) and candidate not in found:
                    found.append(candidate)
                    if is_include:
                        todo.append(candidate)
    return found


def _named_files(root: "ET.Element"):
    """(name, is an include) of every file name in a scene's element tree."""
    for e in root.iter():
        if e.tag == "string" and e.get("name") in _FILE_PARAMETERS:
            yield e.get("value", ""), False
        elif e.get("filename") is not None:
            yield e.get("filename"), e.tag == "include"


#: Deepest ``<include>`` nesting :func:`read_scene_xml` follows (Mitsuba's own limit is 15).
MAX_INCLUDE_DEPTH = 15


def _parse_xml(path: str, scene_path: str) -> "ET.Element":
    """The root element of ``path``, one of the files of the scene ``scene_path``, checked
    by :func:`check_scene_xml` before it is parsed."""
    if path != scene_path and not os.path.isfile(path):
        raise InputError(f"{scene_path}: the included file {path} does not exist")
    data = _scene_bytes(path)
    check_scene_xml(data, path)
    return ET.fromstring(data)


def _expand_includes(element: "ET.Element", directory: str, scene_path: str, depth: int = 0) -> None:
    """Replace, in place, every ``<include filename=...>`` under ``element`` (a file of
    the folder ``directory``) by what the file holds: the children of its ``<scene>``, or
    its one element. A relative name is found as :func:`reached_files` finds it: from the
    naming file's folder, else the scene file's; the files an included file names that
    lie beside it are made absolute, so that the expanded scene still finds them."""
    scene_folder = os.path.dirname(os.path.abspath(scene_path))
    for parent in list(element.iter()):
        for index, child in reversed(list(enumerate(parent))):
            if child.tag != "include":
                continue
            if depth >= MAX_INCLUDE_DEPTH:
                raise InputError(f"{scene_path}: <include> nested deeper than {MAX_INCLUDE_DEPTH} files")
            name = child.get("filename", "")
            path = next((c for c in (os.path.join(directory, name), os.path.join(scene_folder, name))
                         if os.path.isfile(c)), os.path.join(directory, name))
            included = _parse_xml(path, scene_path)
            folder = os.path.dirname(os.path.abspath(path))
            _expand_includes(included, folder, scene_path, depth + 1)
            for e in included.iter():
                attribute = "value" if e.tag == "string" and e.get("name") in _FILE_PARAMETERS else "filename"
                value = e.get(attribute) if attribute == "value" or e.tag != "include" else None
                if value and not os.path.isabs(value) and os.path.isfile(os.path.join(folder, value)):
                    e.set(attribute, os.path.join(folder, value))
            parent.remove(child)
            for offset, part in enumerate(list(included) if included.tag == "scene" else [included]):
                parent.insert(index + offset, part)


def read_scene_xml(path, expand_includes: bool = True) -> "ET.Element":
    """The root element of a scene file, for editing: with ``expand_includes``, its
    ``<include>``s replaced by what they include (as edited scenes are loaded from text,
    where Mitsuba would not find them); without, as written. InputError if a file is
    missing, unreadable or refused by :func:`check_scene_xml`."""
    path = os.fspath(path)
    root = _parse_xml(path, path)
    if expand_includes:
        _expand_includes(root, os.path.dirname(os.path.abspath(path)), path)
    return root


def xml_transform(root: "ET.Element", transform: "ET.Element | None") -> "np.ndarray":
    """The 4 x 4 matrix of a ``<transform>`` element of the scene ``root`` (identity for
    None), as Mitsuba's parser makes it: its ``$`` parameters from the scene's
    ``<default>``s. InputError with Mitsuba's reason for a transform it refuses."""
    import copy

    import mitsuba as mi
    import numpy as np

    from .registry import register
    if transform is None:
        return np.eye(4)
    register()  # a variant, as every loader here makes sure
    probe = ET.Element("scene", {"version": root.get("version", "3.0.0")})
    probe.extend(copy.deepcopy(d) for d in root.findall("default"))
    shape = ET.SubElement(probe, "shape", {"type": "rectangle"})
    shape.append(copy.deepcopy(transform))
    try:
        scene = mi.load_string(ET.tostring(probe, encoding="unicode"))
    except RuntimeError as e:
        raise InputError(f"transform {transform.get('name')!r}: {mitsuba_reason(e)}") from e
    return np.array(mi.traverse(scene.shapes()[0])["to_world"].matrix, dtype=np.float64).reshape(4, 4)


def absolute_paths(root: "ET.Element", directory: str) -> "ET.Element":
    """Make the relative file paths of a scene (``filename``, and a ``source`` that names
    a file) absolute against ``directory``, in place; returns ``root``.

    Scenes edited and loaded from text (reflectmap hooks, compare, capture) resolve their
    files this way rather than through Mitsuba's thread-local file resolvers, which the
    parser's worker threads copy and may hold beyond a temporary change."""
    for e in root.iter("string"):
        value = e.get("value", "")
        if e.get("name") in ("filename", "source") and value and not value.startswith("builtin:") \
                and "$" not in value and not os.path.isabs(value):
            candidate = os.path.join(directory, value)
            if os.path.exists(candidate) or e.get("name") == "filename":
                e.set("value", candidate)
    return root


def load_string(text: str, name: str = "scene text", **kwargs):
    """``mi.load_string`` with what :func:`load_file` adds (relative paths resolve as
    Mitsuba's file resolver says: see :func:`absolute_paths`); ``name`` is what error
    messages call the text (the file it was edited from)."""
    import mitsuba as mi
    from .reflectmap_scenes import rewrite_xml
    check_scene_xml(text, name)
    rewritten = rewrite_xml(text)
    return _load(mi.load_string, name, rewritten, **kwargs)


def load_xml(root: "ET.Element", scene_path) -> "mi.Scene":
    """Load a scene edited from the file ``scene_path`` (its root element, left as it is):
    relative paths resolved from that file's folder (:func:`absolute_paths`), errors
    naming that file (:func:`naming`)."""
    import copy

    directory = os.path.dirname(os.path.abspath(scene_path))
    text = ET.tostring(absolute_paths(copy.deepcopy(root), directory), encoding="unicode")
    with naming(scene_path):
        return load_string(text, name=str(scene_path))


def load_dict(d: dict, **kwargs):
    """``mi.load_dict`` that registers the plugins first and, for a scene, sets the
    bounding sphere of our emitters (see :func:`load_file`). A single object (e.g. an
    emitter) is returned as Mitsuba built it."""
    import mitsuba as mi
    from .reflectmap_scenes import rewrite_dict
    return _load(lambda scene, **kw: mi.load_dict(rewrite_dict(scene), **kw),
                 f"scene dictionary (type {d.get('type')!r})", d, **kwargs)
