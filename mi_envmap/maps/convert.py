"""Converting a source into a map file: what ``mi-envmap convert`` does, without the printing.

:func:`convert` checks everything it can before any work (the target
parameterization, resolution, samples and layout, the output paths), loads the
source (:func:`mi_envmap.maps.envmap.load_source`), bakes it (:func:`mi_envmap.maps.envmap.bake`)
and writes it atomically (:func:`mi_envmap.io.write_map`).
"""

from __future__ import annotations

import os
from contextlib import nullcontext
from pathlib import Path
from typing import Callable, ContextManager

from .. import io as mio
from ..limits import check_grid

__all__ = ["convert", "bake_and_write"]


def bake_and_write(source, to, resolution: int, output, layout: str | None = None, samples: int = 4,
                   filter: str = "bilinear", progress: Callable[[str], ContextManager] = nullcontext,
                   name: str | None = None):
    """Bake ``source`` into ``to`` (an EnvMap source looked up with ``filter``) and write it.

    Parameters
    ----------
    source : EnvMap, ConcentratedSource, callable or mitsuba.Emitter
        What :func:`mi_envmap.maps.envmap.bake` takes.
    to : str or Parameterization
    resolution, samples : int
        Face edge N and area samples per texel axis.
    output : str or path-like
        The map file (``.exr`` or ``.png``; the base name for ``faces``).
    layout : str, optional
        One of the parameterization's layouts (default: its first).
    progress : callable
        ``progress(label)`` is a context manager around the bake (a spinner, say;
        default: nothing shown).
    name : str, optional
        What an error of the bake calls the source (its file), as its first word.

    Returns
    -------
    (EnvMap, list of pathlib.Path)
        The baked map and the files written.
    """
    from .envmap import bake
    from ..errors import naming

    p = check_grid(to, resolution, samples)
    layout = mio.canonical_layout(layout, p) if layout else None
    with progress(f"baking {p.name} at N = {resolution} ({samples} x {samples} samples per texel)"), \
            (naming(name) if name else nullcontext()):
        env = bake(source, p, resolution, samples=samples, filter=filter)
    files = mio.write_map(output, p, env.texels, layout=layout)
    return env, files


def _source_files(spec) -> list[Path]:
    """Every file the map source ``spec`` may be read from: the file, the files of a
    folder, and the face files its name stands for (none for a builtin)."""
    from .. import param
    from . import sources

    if sources.is_builtin(spec) or not os.fspath(spec).strip():
        return []
    path = Path(os.fspath(spec))
    if path.is_dir():
        return sorted(path.iterdir())
    return [path] + [f for p in param.with_face_files() for f in mio.face_file_paths(path, p)]


def convert(spec, output, to, resolution: int, layout: str | None = None, samples: int = 4,
            filter: str = "bilinear", in_param: str | None = None, in_layout: str | None = None,
            progress: Callable[[str], ContextManager] = nullcontext, force: bool = False):
    """Bake the source ``spec`` into ``to`` and write it to ``output``.

    Parameters
    ----------
    spec : str or path-like
        A map file or ``builtin:NAME[?...]`` (see :mod:`mi_envmap.maps.sources`).
    in_param, in_layout : str, optional
        Parameterization and layout of a map file whose header does not say.
    force : bool
        Replace existing output files that mi-envmap did not write (never a file of the
        source: see :func:`mi_envmap.io.check_replaceable`).
    The others : as :func:`bake_and_write`.

    Returns
    -------
    (EnvMap, list of pathlib.Path, str)
        The map, the files written and the layout's name.

    Raises
    ------
    InputError
        Any bad name, size or path, found before the source is read.
    """
    from .envmap import load_source

    p = check_grid(to, resolution, samples)  # before reading the source
    lay = p.layout(mio.canonical_layout(layout, p)) if layout else p.default_layout
    outputs = mio.face_file_paths(output, p) if lay.per_face_files else [Path(os.fspath(output))]
    for path in outputs:
        mio.check_output_path(path)
        mio.check_replaceable(path, force, _source_files(spec))
    source = load_source(spec, param=in_param, layout=in_layout)
    env, files = bake_and_write(source, p, resolution, output, lay.name, samples, filter, progress, os.fspath(spec))
    return env, files, lay.name
