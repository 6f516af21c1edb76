"""Environment-map files: a map's faces in the image(s) of one of its layouts.

In memory a map is a float32 array ``texels`` of shape ``(faces, H, W, 3)``, linear
RGB, plus the name of its parameterization. What faces, face shapes, layouts, face
names and file suffixes a parameterization has is told by its class in
:mod:`mi_envmap.param` (``mi-envmap analyze`` and the README list them); this module
places faces by those layouts and never flips or rotates a face beyond what a layout
says.

``faces`` (one file a face): ``name.exr`` stands for ``name_<suffix>.exr``, one per face
with the parameterization's first set of suffixes (cube: ``posx`` ... ``negz``;
paraboloid: ``front``, ``back``). Reading also takes any one of those files, a folder
holding them, and the other suffix sets (cube: ``px nx py ny pz nz``, as py360convert
and cmft write them), with ``_``, ``-``, ``.`` or nothing before them.

Files written here record ``mi_envmap_parameterization`` and ``mi_envmap_layout``
(string attributes of the EXR header; ``tEXt`` chunks in PNG), and what the
parameterization's ``file_attributes`` adds (paraboloid: ``mi_envmap_paraboloid_faces``),
and read back with no further arguments; a file with our header is read in today's
convention (``texels_from_file``: a paraboloid file of 0.1.0 is mirrored back). Files
from elsewhere are recognised by their size, as each parameterization's
``inferred_layouts`` says (2:1 a lat-long panorama, 4:3 a cube's
horizontal cross, ...); other images need the parameterization to be named.

Writes are atomic (:mod:`mi_envmap.io.atomic`). Every mistake in the input raises
:class:`~mi_envmap.errors.InputError`, whose message names the file and what is wrong.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from .. import param as params
from ..errors import InputError
from ..param.base import Parameterization
from ..param.layouts import Layout, unknown_layout
from .atomic import write_atomic
from .images import READ_EXTENSIONS, given_path, image_writer, read_image_and_header
from .validation import check_texels

__all__ = ["HEADER_PARAMETERIZATION", "HEADER_LAYOUT", "HEADER_FACE", "MapFile", "ParameterizationMismatch",
           "layouts_for", "canonical_layout", "layout_image_shape", "pack_layout", "unpack_layout",
           "face_file_paths", "read_map", "map_from_image", "write_map"]

#: EXR header attribute (string) naming the parameterization of a map file.
HEADER_PARAMETERIZATION = "mi_envmap_parameterization"
#: EXR header attribute (string) naming the layout of a map file.
HEADER_LAYOUT = "mi_envmap_layout"
#: EXR header attribute (string) naming the face held by one file of a ``faces`` set.
HEADER_FACE = "mi_envmap_face"

_SEPARATORS = ("_", "-", ".", "")


class ParameterizationMismatch(InputError):
    """A file whose header names another parameterization than the one ``asked`` for:
    ``found`` and ``layout`` are the names its header gives (``layout`` may be None)."""

    def __init__(self, message: str, found: str | None = None, layout: str | None = None,
                 asked: str | None = None):
        super().__init__(message)
        self.found, self.layout, self.asked = found, layout, asked


@dataclass
class MapFile:
    """An environment map read from one file or a set of face files.

    Attributes
    ----------
    param : str
        Parameterization name (a key of :data:`mi_envmap.param.PARAMETERIZATIONS`).
    layout : str
        Layout the file(s) had (canonical name, e.g. ``'disc'`` for ``'mirror-ball'``).
    texels : numpy.ndarray
        float32, shape ``(faces, H, W, 3)``, linear RGB, finite and >= 0.
    path : pathlib.Path
        The path as given to :func:`read_map`.
    header : dict
        Header of the (first) file: EXR attributes, Radiance header variables or
        PNG text chunks.
    files : tuple of pathlib.Path
        The files actually read (one per face for ``faces``).
    """

    param: str
    layout: str
    texels: np.ndarray
    path: Path
    header: dict = field(default_factory=dict)
    files: tuple[Path, ...] = ()

    @property
    def resolution(self) -> int:
        """Face edge N (the number of texel rows of a face)."""
        return int(self.texels.shape[1])


# --------------------------------------------------------------------- names
def _param(param) -> Parameterization | None:
    """The parameterization a name (any case, spaces around) or instance names; None for None."""
    if param is None or isinstance(param, Parameterization):
        return param
    return params.get(str(param).strip().lower())


def _find_layout(name: str, p: Parameterization | None) -> Layout:
    """The layout ``name`` (or an alias) names: ``p``'s, or any parameterization's."""
    if p is not None:
        return p.layout(name)
    key = str(name).strip().lower()
    for q in params.PARAMETERIZATIONS.values():
        if q.has_layout(key):
            return q.layout(key)
    raise unknown_layout(name, [n for q in params.PARAMETERIZATIONS.values()
                                for lay in q.layouts for n in lay.names()])


def canonical_layout(layout: str | None, param=None) -> str | None:
    """Canonical name of a layout (aliases resolved), checked against ``param``.

    Raises InputError for an unknown layout or one that ``param`` has not.
    """
    if layout is None:
        return None
    _find_layout(layout, None)  # an unknown name says so before any other complaint
    return _find_layout(layout, _param(param)).name


def layouts_for(param) -> tuple[str, ...]:
    """File layouts of a parameterization; the first one is the default for writing."""
    return _param(param).layout_names


def layout_image_shape(param, layout: str, resolution: int) -> tuple[int, int]:
    """Image shape ``(height, width)`` of each file of ``layout`` at face edge N."""
    p = _param(param)
    return p.layout(layout).image_shape(p.face_shape(int(resolution)))


# -------------------------------------------------------------- pack / unpack
def pack_layout(param, layout: str, texels: np.ndarray) -> list[np.ndarray]:
    """Place the faces of a map into the image(s) of a layout.

    Parameters
    ----------
    param : str or Parameterization
    layout : str
        One of ``layouts_for(param)`` (or an alias).
    texels : numpy.ndarray
        Shape ``(faces, H, W, C)``.

    Returns
    -------
    list of numpy.ndarray
        One ``(height, width, C)`` image, or one image a face for ``faces``. Cells of a
        cross that hold no face are 0.
    """
    return _param(param).layout(layout).pack(texels)


def unpack_layout(param, layout: str, images: Sequence[np.ndarray]) -> np.ndarray:
    """Inverse of :func:`pack_layout`: the ``(faces, H, W, C)`` texels of the image(s).

    The image sizes must fit the layout (see :func:`layout_image_shape`).
    """
    p = _param(param)
    lay = p.layout(layout)
    if lay.per_face_files:
        return lay.unpack(images, images[0].shape[:2])
    (image,) = images
    face_shape = p.image_face_shape(lay, image.shape[0], image.shape[1])
    if face_shape is None:
        raise InputError(f"a {image.shape[1]} x {image.shape[0]} image does not fit layout "
                         f"{lay.name!r} ({p.image_size_text(lay)})")
    return lay.unpack([image], face_shape)


# ---------------------------------------------------------------- face files
def _split_face_suffix(stem: str, candidates: Sequence[Parameterization]):
    """``(base, separator, param, suffix set, face index)`` if ``stem`` ends with a
    face suffix of one of ``candidates``; else None."""
    low = stem.lower()
    for p in candidates:
        for names in p.face_suffixes:
            for i, name in enumerate(names):
                if not low.endswith(name):
                    continue
                base = stem[:len(stem) - len(name)]
                sep = base[-1:] if base[-1:] in ("_", "-", ".") else ""
                if sep == "" and base and base[-1].isalnum() and len(name) <= 2:
                    continue  # 'map' + 'px'? too loose without a separator
                return base[:len(base) - len(sep)], sep, p, names, i
    return None


def face_file_paths(path: str | os.PathLike, param) -> list[Path]:
    """The files that ``write_map(path, param, ..., layout='faces')`` writes.

    ``name.exr`` gives ``name_<suffix>.exr`` for each face, with the parameterization's
    first set of face suffixes (a face suffix already on ``name`` is replaced).
    """
    path = Path(path)
    p = _param(param)
    if not p.face_suffixes:
        raise InputError(f"{p.name} has no 'faces' layout")
    split = _split_face_suffix(path.stem, [p])
    base, sep = (split[0], split[1]) if split else (path.stem, "_")
    return [path.with_name(f"{base}{sep or '_'}{n}{path.suffix}") for n in p.face_suffixes[0]]


def _face_candidates(p: Parameterization | None) -> list[Parameterization]:
    """The parameterizations a set of face files may be of."""
    return params.with_face_files() if p is None else [q for q in [p] if q.face_suffixes]


def _find_face_files_in_folder(path: Path, candidates) -> tuple[Parameterization, list[Path]]:
    """The one complete set of face files in the folder ``path``."""
    groups: dict[tuple, dict[int, list[Path]]] = {}
    for f in sorted(path.iterdir()):
        if not f.is_file() or f.suffix.lower() not in READ_EXTENSIONS:
            continue
        split = _split_face_suffix(f.stem, candidates)
        if split:
            base, sep, p, names, i = split
            groups.setdefault((base, sep, p.name, names, f.suffix), {}).setdefault(i, []).append(f)
    complete = [(k, g) for k, g in groups.items() if len(g) == len(k[3])]
    if not complete:
        if not groups:
            raise InputError(f"{path}: folder holds no face files (like "
                             "name_posx.exr ... name_negz.exr, or px.exr ... nz.exr)")
        key, group = max(groups.items(), key=lambda kv: len(kv[1]))
        base, sep, _, names, ext = key
        missing = [f"{base}{sep}{n}{ext}" for i, n in enumerate(names) if i not in group]
        raise InputError(f"{path}: incomplete set of face files; missing: {', '.join(missing)}")
    if len(complete) > 1:
        sets = "; ".join(sorted(str(g[0][0].name) for _, g in complete))
        raise InputError(f"{path}: folder holds several sets of face files (starting "
                         f"with {sets}); name one of the files instead")
    key, group = complete[0]
    for fs in group.values():
        if len(fs) > 1:
            raise InputError(f"{path}: several files for one face: {', '.join(f.name for f in fs)}")
    return params.get(key[2]), [group[i][0] for i in range(len(key[3]))]


def _find_face_files(path: Path, p: Parameterization | None) -> tuple[Parameterization, list[Path]]:
    """Locate a complete set of face files for ``path`` (a folder, one of the files,
    or their common base name). Returns ``(parameterization, files in face order)``."""
    candidates = _face_candidates(p)
    if not candidates:
        raise InputError(f"{path}: {p.name} maps have no 'faces' layout")
    if path.is_dir():
        return _find_face_files_in_folder(path, candidates)
    split = _split_face_suffix(path.stem, candidates)
    if split:
        base, sep, q, names, _ = split
        tries = [(q, names, sep)]
    else:
        base = path.stem
        tries = [(q, names, sep) for q in candidates for names in q.face_suffixes
                 for sep in _SEPARATORS if sep]
    best_missing: list[Path] | None = None
    for q, names, sep in tries:
        files = [path.with_name(f"{base}{sep}{n}{path.suffix}") for n in names]
        missing = [f for f in files if not f.is_file()]
        if not missing:
            return q, files
        if len(missing) < len(files) and (best_missing is None or len(missing) < len(best_missing)):
            best_missing = missing
    if best_missing:
        raise InputError(f"{path}: incomplete set of face files; missing: "
                         f"{', '.join(str(f) for f in best_missing)}")
    like = " or ".join(f"{w[0].name} ... {w[-1].name}" for w in (face_file_paths(path, q) for q in candidates))
    raise InputError(f"{path}: no such file, and no face files like {like} beside it")


def _wants_face_files(path: Path, p: Parameterization | None) -> bool:
    """Whether ``path`` (layout not given) names a set of face files."""
    candidates = _face_candidates(p)
    if not candidates:
        return False  # a parameterization without face files: one image, or no such file
    if path.is_dir() or not path.exists():
        return True
    split = _split_face_suffix(path.stem, candidates)
    if not split:
        return False
    base, sep, _, names, i = split
    return any(path.with_name(f"{base}{sep}{n}{path.suffix}").is_file()
               for j, n in enumerate(names) if j != i)


def _read_face_files(path: Path, p: Parameterization | None) -> MapFile:
    """The map held by a set of face files (see :func:`_find_face_files`)."""
    q, files = _find_face_files(path, p)
    images, headers = zip(*(read_image_and_header(f) for f in files))
    for f, h in zip(files, headers):
        hp, hl = _header_names(h)
        if hp is not None and hp != q.name:
            raise InputError(f"{f}: the file header says parameterization {hp!r}, "
                             f"but the face files are {q.name!r} faces")
        if hl is not None and not (q.has_layout(hl) and q.layout(hl).per_face_files):
            raise InputError(f"{f}: the file header says layout {hl!r}, not 'faces'")
    n = images[0].shape[0]
    for f, im in zip(files, images):
        if im.shape[:2] != (n, n):
            raise InputError(f"{f}: face is {im.shape[1]} x {im.shape[0]} pixels; every "
                             f"face must be square and of one size ({n} x {n} for {files[0].name})")
    texels = check_texels(_as_written_now(q, headers[0], np.stack(images), path), str(path))
    face_layout = next(lay for lay in q.layouts if lay.per_face_files)
    return MapFile(q.name, face_layout.name, texels, path, dict(headers[0]), tuple(files))


# ---------------------------------------------------------------- maps
def _as_written_now(p: Parameterization, header: dict, texels: np.ndarray, path: Path) -> np.ndarray:
    """Texels of a file in today's convention: files with our header may be of an older one."""
    if header.get(HEADER_PARAMETERIZATION) is None:
        return texels
    return p.texels_from_file(texels, header, str(path))


def _header_names(header: dict) -> tuple[str | None, str | None]:
    p = header.get(HEADER_PARAMETERIZATION)
    l_ = header.get(HEADER_LAYOUT)
    return (str(p).strip().lower() if p else None, str(l_).strip().lower() if l_ else None)


def _agree(path: Path, p: Parameterization | None, layout: Layout | None,
           header: dict) -> tuple[Parameterization | None, Layout | None]:
    """Merge the names given with those of the file header; InputError on conflict."""
    hp, hl = _header_names(header)
    if hp is not None:
        if hp not in params.PARAMETERIZATIONS:
            raise InputError(f"{path}: header names an unknown parameterization {hp!r}")
        if p is not None and p.name != hp:
            _, hl = _header_names(header)
            raise ParameterizationMismatch(f"{path}: the file header says parameterization {hp!r}, "
                                           f"but {p.name!r} was asked for", hp, hl, p.name)
        p = params.get(hp)
    if hl is not None:
        try:
            named = _find_layout(hl, p)
        except InputError:
            raise InputError(f"{path}: the file header names layout {hl!r}, which "
                             f"{p.name if p else 'no parameterization'} has") from None
        if layout is not None and layout.name != named.name:
            raise InputError(f"{path}: the file header says layout {named.name!r}, "
                             f"but {layout.name!r} was asked for")
        layout = named
    return p, layout


def _layout_owner(path: Path, name: str) -> Parameterization:
    """The one parameterization with a layout (or alias) ``name``."""
    owners = [q for q in params.PARAMETERIZATIONS.values() if q.has_layout(name)]
    if len(owners) > 1:
        raise InputError(f"{path}: layout {name!r} is used by {' and '.join(q.name for q in owners)}; "
                         "name the parameterization")
    return owners[0]


def _infer_single(path: Path, p: Parameterization | None, layout: str | None,
                  height: int, width: int) -> tuple[Parameterization, Layout]:
    """Parameterization and layout of a single image of ``width x height``."""
    size = f"{width} x {height}"
    if layout is not None:
        p = p or _layout_owner(path, layout)
        lay = p.layout(layout)
        if p.image_face_shape(lay, height, width) is None:
            raise InputError(f"{path}: layout {lay.name!r} needs an image of "
                             f"{p.image_size_text(lay)} pixels (width x height), "
                             f"but this one is {size}")
        return p, lay
    if p is not None:
        singles = [lay for lay in p.layouts if not lay.per_face_files]
        for lay in singles:
            if p.image_face_shape(lay, height, width):
                return p, lay
        shapes = ", ".join(f"{lay.name} {p.image_size_text(lay)}" for lay in singles)
        # Mitsuba's envmap pads such an image with black texels: another map than the file's
        padding = (" (Mitsuba's envmap pads a smaller image with black texels, which changes the map: "
                   "pad it yourself if that is what you mean)" if p.mitsuba_envmap else "")
        raise InputError(f"{path}: a {size} image fits no layout of {p.name} "
                         f"({shapes}, width x height){padding}")
    inferred = [(q, q.layout(name)) for q in params.PARAMETERIZATIONS.values() for name in q.inferred_layouts]
    for q, lay in inferred:
        if q.layout_resolution(lay, height, width):
            return q, lay
    # what else an image of this size may be: the layouts that are never inferred
    fitting = [q.name for q in params.PARAMETERIZATIONS.values()
               if any(q.layout_resolution(lay, height, width) for lay in q.layouts if not lay.per_face_files)]
    if fitting:
        raise InputError(f"{path}: a {size} image may be a map of any of {', '.join(fitting)}; "
                         "name its parameterization")
    shapes = ", ".join(f"{q.name} {lay.name} {q.image_size_text(lay)}" for q, lay in inferred)
    others = "; ".join(f"{q.name} {lay.name} {q.image_size_text(lay)}" for q in params.PARAMETERIZATIONS.values()
                       for lay in q.layouts if not lay.per_face_files and lay.name not in q.inferred_layouts)
    raise InputError(f"{path}: a {size} image fits no layout ({shapes}; {others}; width x height)")


def read_map(path: str | os.PathLike, param=None, layout: str | None = None) -> MapFile:
    """Read an environment map from one image file or a set of face files.

    Parameters
    ----------
    path : str or path-like
        An EXR/HDR/PNG/JPEG file; for the ``faces`` layout also the common base name
        (``env.exr`` for ``env_posx.exr`` ...), any one face file, or a folder.
    param : str or Parameterization, optional
        Not needed for files written by :func:`write_map` (their header says it), for
        foreign images whose size one parameterization's ``inferred_layouts`` claims
        (2:1 lat-long; 4:3, 3:4, 6:1, 1:6 cube crosses and strips), nor for a set of
        face files; needed for the others (square images: sphere, octahedral, ...;
        a 2:1 paraboloid side by side).
    layout : str, optional
        One of ``layouts_for(param)`` (or an alias such as ``mirror-ball``).

    Returns
    -------
    MapFile
        Texels float32 ``(faces, H, W, 3)``, linear RGB, finite, negative values
        clamped to 0 (with a warning naming their count).

    Raises
    ------
    InputError
        Missing or unreadable file; ``param``/``layout`` unknown or contradicting the
        file header; an image size that fits the layout or any layout not; missing
        face files or faces of different sizes; NaN or infinite texels.
    """
    path = given_path(path)
    p = _param(param)
    named = None if layout is None else _find_layout(canonical_layout(layout, p), p)
    if named is None and p is not None and all(lay.per_face_files for lay in p.layouts):
        named = p.layouts[0]
    if (named is not None and named.per_face_files) or (named is None and _wants_face_files(path, p)):
        if named is None and not path.exists() and not path.parent.is_dir():
            raise InputError(f"{path}: no such file")
        return _read_face_files(path, p)
    rgb, header = read_image_and_header(path)
    p, named = _agree(path, p, named, header)
    if named is not None and named.per_face_files:  # one face of a set, named alone
        return read_map(path, p, named.name)
    return _image_map(path, rgb, header, p, named, layout, (path,))


def _image_map(path: Path, rgb: np.ndarray, header: dict, p: Parameterization | None, named: Layout | None,
               layout: str | None, files: tuple[Path, ...]) -> MapFile:
    """The map one image holds, names and header already agreed (:func:`_agree`)."""
    given = layout if layout is not None else (named.name if named is not None else None)
    p, lay = _infer_single(path, p, given, rgb.shape[0], rgb.shape[1])
    texels = _as_written_now(p, header, unpack_layout(p, lay.name, [rgb]), path)
    return MapFile(p.name, lay.name, check_texels(texels, str(path)), path, header, files)


def map_from_image(rgb: np.ndarray, param=None, layout: str | None = None, header: dict | None = None,
                   source: str = "<image>") -> MapFile:
    """The map held by an image in memory, read as :func:`read_map` reads a file holding it.

    Parameters
    ----------
    rgb : numpy.ndarray
        ``(H, W, 3)`` linear RGB, one image of a single-image layout.
    param, layout
        As for :func:`read_map`.
    header : dict, optional
        The image's header attributes (a ``mi.Bitmap``'s metadata): ours name the
        parameterization and layout, as a file's do.
    source : str
        Names the image in messages and is the returned map's ``path``.

    Returns
    -------
    MapFile
        With ``files`` empty.

    Raises
    ------
    InputError
        As :func:`read_map`; a ``faces`` layout (one image holds one face only).
    """
    where = Path(source)
    p = _param(param)
    named = None if layout is None else _find_layout(canonical_layout(layout, p), p)
    header = dict(header or {})
    p, named = _agree(where, p, named, header)
    if named is not None and named.per_face_files:
        raise InputError(f"{source}: one image cannot hold the layout {named.name!r} (one file a face)")
    rgb = np.asarray(rgb, dtype=np.float32)
    if rgb.ndim != 3 or rgb.shape[2] != 3 or 0 in rgb.shape:
        raise InputError(f"{source}: expected an image of shape (H, W, 3), got {rgb.shape}")
    return _image_map(where, rgb, header, p, named, layout, ())


def write_map(path: str | os.PathLike, param, texels: np.ndarray, layout: str | None = None) -> list[Path]:
    """Write an environment map, atomically, with its parameterization and layout.

    Parameters
    ----------
    path : str or path-like
        ``.exr`` (float32 RGB) or ``.png`` (8-bit sRGB preview, clipped to [0, 1]).
        For ``faces``, the base name: ``env.exr`` writes ``env_posx.exr`` ... (see
        :func:`face_file_paths`).
    param : str or Parameterization
    texels : numpy.ndarray
        Shape ``param.shape(N) + (3,)`` (``(H, W, 3)`` is taken for a single-face map),
        linear RGB.
    layout : str, optional
        One of ``layouts_for(param)``; default the first one.

    Returns
    -------
    list of pathlib.Path
        The files written, in face order for ``faces``.

    Raises
    ------
    InputError
        Unknown names, texels of the wrong shape, NaN or infinite texels, or an
        extension other than .exr/.png. Negative texels are written as 0 (warning).
    """
    path = Path(path)
    p = _param(param)
    if p is None:
        raise InputError("write_map needs a parameterization")
    lay = p.default_layout if layout is None else p.layout(canonical_layout(layout, p))
    texels = np.asarray(texels)
    if texels.ndim == 3 and p.face_count == 1:
        texels = texels[None]
    if texels.ndim != 4 or texels.shape[-1] != 3 or p.resolution_of(texels.shape[:3]) is None:
        raise InputError(f"{path}: {p.name} texels must have shape {p.shape_text()}, got {texels.shape}")
    texels = check_texels(texels, str(path))
    attributes = {HEADER_PARAMETERIZATION: p.name, HEADER_LAYOUT: lay.name, **p.file_attributes()}
    images = lay.pack(texels)
    if lay.per_face_files:
        targets = face_file_paths(path, p)
        jobs = [(t, image_writer(t, im, {**attributes, HEADER_FACE: label}))
                for t, im, label in zip(targets, images, p.face_names)]
    else:
        jobs = [(path, image_writer(path, images[0], attributes))]
    return write_atomic(jobs)
