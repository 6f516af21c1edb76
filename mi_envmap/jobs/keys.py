"""The content-hash keys of cached units of work: digests of the files, the code and the
versions a unit's results depend on."""

from __future__ import annotations

import hashlib
import importlib.util
import json
import os
import re
from pathlib import Path

__all__ = ["KEY_DIGITS", "file_digest", "code_digest", "scene_files", "source_inputs", "runtime_inputs",
           "cell_key", "is_key"]

#: Hex digits of the key that name a unit's folder (80 bits).
KEY_DIGITS = 20


def file_digest(path) -> str:
    """SHA-256 of a file's bytes (hex)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _package_folders() -> list[Path]:
    folders = []
    for name in ("mi_envmap", "mi_envmap.plugins"):
        spec = importlib.util.find_spec(name)
        folders += [Path(p) for p in (spec.submodule_search_locations or [])]
    return folders


_code_digest: list[str] = []


def code_digest() -> str:
    """SHA-256 of this installation's Python sources (``mi_envmap`` and its plugins):
    results computed by other code are other results, whatever the version says."""
    if not _code_digest:
        h = hashlib.sha256()
        for folder in _package_folders():
            for path in sorted(folder.rglob("*.py")):
                h.update(path.relative_to(folder).as_posix().encode() + b"\0")
                h.update(path.read_bytes() + b"\0")
        _code_digest.append(h.hexdigest())
    return _code_digest[0]


def scene_files(scene: str) -> dict[str, str]:
    """Every file the scene reaches but itself (:func:`mi_envmap.mitsuba.scene.reached_files`:
    its includes and every file they name, recursively, meshes, textures and maps),
    by path relative to the scene's folder, -> its digest."""
    from ..mitsuba.scene import reached_files

    base = os.path.dirname(os.path.abspath(scene))
    return {os.path.relpath(path, base): file_digest(path) for path in reached_files(scene)[1:]}


def source_inputs(spec: str) -> dict:
    """What a source contributes to a key: a builtin's specification, or a file's name
    and digest (its name can decide its layout)."""
    from ..maps import sources

    if sources.is_builtin(spec):
        return {"builtin": spec}
    return {"file": os.path.basename(spec), "sha256": file_digest(spec)}


def runtime_inputs(variant: str) -> dict:
    """The versions a result depends on."""
    import drjit as dr
    import mitsuba as mi

    from .. import __version__

    return {"mi_envmap": __version__, "code": code_digest(), "mitsuba": mi.__version__,
            "drjit": dr.__version__, "variant": variant}


def cell_key(inputs: dict) -> str:
    """The key of a unit: SHA-256 of its inputs as canonical JSON, first :data:`KEY_DIGITS`."""
    text = json.dumps(inputs, sort_keys=True, separators=(",", ":"), ensure_ascii=True)
    return hashlib.sha256(text.encode()).hexdigest()[:KEY_DIGITS]


def is_key(name: str) -> bool:
    """Whether ``name`` is a key (:data:`KEY_DIGITS` lower-case hex digits)."""
    return re.fullmatch(f"[0-9a-f]{{{KEY_DIGITS}}}", name) is not None
