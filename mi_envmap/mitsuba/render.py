"""Rendering a Mitsuba scene file that uses the package's plugins (``mi-envmap render``).

:func:`render_file` loads the scene with :func:`mi_envmap.mitsuba.scene.load_file` (plugins
registered, bounding spheres set), renders it with the scene's own integrator and
sensor and writes the image. Errors of our plugins, also those raised while the
kernel is traced, come back as :class:`~mi_envmap.errors.InputError` with their own
message; a Mitsuba error becomes an InputError naming the scene file.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from ..errors import InputError, MiEnvmapError

__all__ = ["RenderResult", "render_file", "output_path"]

#: Image formats :func:`render_file` writes, by file extension.
FORMATS = (".exr", ".hdr", ".png", ".jpg", ".jpeg")


@dataclass
class RenderResult:
    """What :func:`render_file` did: the file written, image size, samples, seed, time."""

    path: Path
    width: int
    height: int
    spp: int
    seed: int
    seconds: float


def output_path(scene_path, out=None) -> Path:
    """The output file: ``out`` if given, else the scene file with the extension ``.exr``."""
    if out is not None:
        path = Path(out)
    else:
        path = Path(scene_path).with_suffix(".exr")
    if path.suffix.lower() not in FORMATS:
        raise InputError(f"{path}: cannot write {path.suffix or 'files without extension'}; "
                         f"use one of {', '.join(FORMATS)}")
    return path


def render_file(path, out=None, spp: int | None = None, seed: int = 0, sensor: int = 0,
                variant: str | None = None, params: dict | None = None, force: bool = False) -> RenderResult:
    """Render a scene file and write the image.

    Parameters
    ----------
    path : str or path-like
        Mitsuba scene (XML), may use ``latlong_envmap`` ... ``equiarea_envmap``.
    out : str or path-like, optional
        Output image (.exr or .hdr: linear; .png or .jpg: 8-bit sRGB). Default: the
        scene path with ``.exr``.
    spp : int, optional
        Samples per pixel (>= 1); default: the scene's sampler's.
    seed : int
        Seed of the sampler (>= 0).
    sensor : int
        Index of the sensor to render.
    variant : str, optional
        Mitsuba variant (default: the active one, else ``llvm_ad_rgb``).
    params : dict, optional
        ``$`` parameters of the scene file (name -> value).
    force : bool
        Replace an existing output that mi-envmap did not write (never a file the scene
        names: see :func:`mi_envmap.io.check_replaceable`).

    Returns
    -------
    RenderResult

    Raises
    ------
    InputError
        A missing or bad scene file, bad plugin parameters, a bad spp, seed, sensor
        or output extension.
    """
    import time

    from .._runtime import set_variant
    from ..io import check_output_path, check_replaceable
    from ..limits import check_render, check_seed
    from .scene import reached_files

    if spp is not None and (isinstance(spp, bool) or int(spp) != spp or spp < 1):
        raise InputError(f"--spp must be an integer >= 1, got {spp}")
    check_seed(seed)
    target = output_path(path, out)
    check_output_path(target)
    check_replaceable(target, force, reached_files(path, params))
    if variant is not None:
        set_variant(variant)
    scene, camera = _load(path, sensor, params or {})
    width, height = (int(c) for c in camera.film().crop_size())
    used = int(spp) if spp is not None else int(camera.sampler().sample_count())
    check_render(width * height, used, str(path))
    start = time.perf_counter()
    _render(path, scene, sensor, spp, seed)
    seconds = time.perf_counter() - start
    _write(camera.film(), target)
    return RenderResult(target, width, height, used, int(seed), seconds)


def _load(path, sensor: int, params: dict):
    """The scene, loaded with the package's plugins, and its sensor number ``sensor``
    (InputError for no such sensor, or a film without pixels)."""
    from .registry import register
    from ..errors import naming
    from .scene import load_file

    register()
    with naming(path):
        scene = load_file(path, **params)
    sensors = scene.sensors()
    if not sensors:
        raise InputError(f"{path}: the scene has no sensor")
    if not 0 <= sensor < len(sensors):
        raise InputError(f"{path}: sensor {sensor} does not exist (the scene has {len(sensors)})")
    width, height = (int(c) for c in sensors[sensor].film().crop_size())
    if width < 1 or height < 1:
        raise InputError(f"{path}: the film is {width} x {height} pixels; width and height must be >= 1")
    return scene, sensors[sensor]


def _render(path, scene, sensor: int, spp, seed) -> None:
    """Render into the sensor's film with the scene's integrator (Mitsuba's ``path`` when
    it has none); our plugins' errors and Mitsuba's become InputErrors naming ``path``."""
    import drjit as dr
    import mitsuba as mi

    from ..errors import naming
    from .scene import mitsuba_reason, plugin_error

    try:
        with naming(path):
            integrator = scene.integrator() or mi.load_dict({"type": "path"})
            image = mi.render(scene, sensor=sensor, integrator=integrator,
                              spp=int(spp) if spp is not None else 0, seed=int(seed))
            dr.eval(image)
    except MiEnvmapError:
        raise
    except Exception as e:  # plugin errors surface as drjit errors (see plugin_error)
        found = plugin_error(e)
        if found is not None:
            raise InputError(f"{path}: {found}") from None
        raise InputError(f"{path}: rendering failed: {mitsuba_reason(e)}") from e


def _write(film, target: Path) -> None:
    """The film's image at ``target``, atomically: 8-bit sRGB for PNG/JPEG, float RGB else."""
    import mitsuba as mi

    from ..io import write_atomic
    from ..io.images import WRITER, WRITER_ATTRIBUTE

    bitmap = film.bitmap()
    if target.suffix.lower() in (".png", ".jpg", ".jpeg"):
        bitmap = bitmap.convert(mi.Bitmap.PixelFormat.RGB, mi.Struct.Type.UInt8, srgb_gamma=True)
    elif target.suffix.lower() == ".hdr":
        bitmap = bitmap.convert(mi.Bitmap.PixelFormat.RGB, mi.Struct.Type.Float32, srgb_gamma=False)
    bitmap.metadata()[WRITER_ATTRIBUTE] = WRITER  # EXR attribute or PNG text; .hdr and .jpg keep none
    write_atomic([(target, lambda tmp: bitmap.write(os.fspath(tmp)))])
