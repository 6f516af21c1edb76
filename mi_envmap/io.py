"""Environment maps and images in and out of files: EXR, Radiance HDR, PNG, JPEG.

In memory a map is a float32 array ``texels`` of shape ``(faces, H, W, 3)``, linear
RGB, plus the name of its parameterization. At resolution N (the face edge):

==============  ==============  =========================================================
name            texels          layouts (file image size, width x height)
==============  ==============  =========================================================
``latlong``     (1, N, 2N, 3)   ``latlong`` (2N x N)
``sphere``      (1, N, N, 3)    ``disc`` (N x N; alias ``mirror-ball``)
``paraboloid``  (2, N, N, 3)    ``side-by-side`` (2N x N, front left), ``faces`` (2 files)
``cube``        (6, N, N, 3)    ``cross-h`` (4N x 3N), ``cross-v`` (3N x 4N),
                                ``strip`` (6N x N), ``strip-v`` (N x 6N), ``faces`` (6 files)
``octahedral``  (1, N, N, 3)    ``square`` (N x N)
``equiarea``    (1, N, N, 3)    ``square`` (N x N)
==============  ==============  =========================================================

Cube faces are in OpenGL order +X, -X, +Y, -Y, +Z, -Z (face index 0..5); paraboloid
faces are front, back (0, 1). The layouts are pure array placement of those faces,
each face unrotated, as stored:

* ``cross-h``: row 0: +Y in column 1; row 1: -X, +Z, +X, -Z; row 2: -Y in column 1.
* ``cross-v``: +Y at (row 0, column 1); -X, +Z, +X on row 1; -Y at (row 2, column 1);
  -Z at (row 3, column 1), rotated by 180 degrees.
* ``strip`` / ``strip-v``: the six faces left to right / top to bottom, in GL order.
* ``faces``: one file a face. ``name.exr`` stands for ``name_posx.exr``, ``name_negx.exr``,
  ``name_posy.exr``, ``name_negy.exr``, ``name_posz.exr``, ``name_negz.exr`` (paraboloid:
  ``name_front.exr``, ``name_back.exr``). Reading also takes any one of those files, a
  folder holding them, and the suffixes ``px nx py ny pz nz`` (py360convert, cmft), with
  ``_``, ``-``, ``.`` or nothing before them.

Which world direction a face slot holds is the business of ``mi_envmap.param``; this
module never flips or rotates a face beyond what the layout table says.

Files written here record ``mi_envmap_parameterization`` and ``mi_envmap_layout``
(string attributes of the EXR header; ``tEXt`` chunks in PNG) and read back with no
further arguments. Files from elsewhere are recognised by their aspect ratio; square
images need the parameterization to be named.

All writes are atomic: each file is written to a temporary file in the same folder
and renamed over the target, and a multi-file write renames only once every file is
complete; on any error the temporary files are removed and the targets are untouched.

Every mistake in the input raises :class:`~mi_envmap.errors.InputError`, whose message
names the file and what is wrong.
"""

from __future__ import annotations

import os
import re
import secrets
import sys
import warnings
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from .colorspace import exr_to_rec709
from .errors import InputError

__all__ = [
    "HEADER_PARAMETERIZATION",
    "HEADER_LAYOUT",
    "HEADER_FACE",
    "PARAMETERIZATIONS",
    "FACE_COUNTS",
    "LAYOUTS",
    "LAYOUT_ALIASES",
    "CUBE_FACE_SUFFIXES",
    "PARABOLOID_FACE_SUFFIXES",
    "MapFile",
    "layouts_for",
    "canonical_layout",
    "face_shape",
    "layout_image_shape",
    "pack_layout",
    "unpack_layout",
    "face_file_paths",
    "read_map",
    "write_map",
    "read_image",
    "write_image",
    "write_atomic",
    "check_output_path",
    "discard_partial_files",
    "OutputFolder",
    "RUN_MANIFEST",
    "check_texels",
    "srgb_to_linear",
    "linear_to_srgb",
]

#: EXR header attribute (string) naming the parameterization of a map file.
HEADER_PARAMETERIZATION = "mi_envmap_parameterization"
#: EXR header attribute (string) naming the layout of a map file.
HEADER_LAYOUT = "mi_envmap_layout"
#: EXR header attribute (string) naming the face held by one file of a ``faces`` set.
HEADER_FACE = "mi_envmap_face"

#: The parameterizations, by the names used everywhere.
PARAMETERIZATIONS = ("latlong", "sphere", "paraboloid", "cube", "octahedral", "equiarea")
#: Number of faces of each parameterization.
FACE_COUNTS = {"latlong": 1, "sphere": 1, "paraboloid": 2, "cube": 6,
               "octahedral": 1, "equiarea": 1}
#: File layouts of each parameterization; the first is the default for writing.
LAYOUTS = {
    "latlong": ("latlong",),
    "sphere": ("disc",),
    "paraboloid": ("side-by-side", "faces"),
    "cube": ("cross-h", "cross-v", "strip", "strip-v", "faces"),
    "octahedral": ("square",),
    "equiarea": ("square",),
}
#: Other accepted names of layouts.
LAYOUT_ALIASES = {"mirror-ball": "disc"}
#: File-name suffixes of the six cube faces in GL order: ours first, then py360convert/cmft's.
CUBE_FACE_SUFFIXES = (("posx", "negx", "posy", "negy", "posz", "negz"),
                      ("px", "nx", "py", "ny", "pz", "nz"))
#: File-name suffixes of the two paraboloid faces.
PARABOLOID_FACE_SUFFIXES = (("front", "back"),)
_FACE_SUFFIXES = {"cube": CUBE_FACE_SUFFIXES, "paraboloid": PARABOLOID_FACE_SUFFIXES}
_FACE_LABELS = {"cube": ("+X", "-X", "+Y", "-Y", "+Z", "-Z"), "paraboloid": ("front", "back")}
_SEPARATORS = ("_", "-", ".", "")

_READ_EXTS = (".exr", ".hdr", ".pic", ".rgbe", ".png", ".jpg", ".jpeg")
_WRITE_EXTS = (".exr", ".png")


@dataclass(frozen=True)
class _Grid:
    """A single-image layout: ``rows x cols`` cells of one face each; each cell is
    ``(face, row, col, rotated by 180 degrees)``."""

    rows: int
    cols: int
    cells: tuple[tuple[int, int, int, bool], ...]


_ONE = _Grid(1, 1, ((0, 0, 0, False),))
_GRIDS = {
    "latlong": _ONE,
    "disc": _ONE,
    "square": _ONE,
    "side-by-side": _Grid(1, 2, ((0, 0, 0, False), (1, 0, 1, False))),
    "cross-h": _Grid(3, 4, ((2, 0, 1, False), (1, 1, 0, False), (4, 1, 1, False),
                            (0, 1, 2, False), (5, 1, 3, False), (3, 2, 1, False))),
    "cross-v": _Grid(4, 3, ((2, 0, 1, False), (1, 1, 0, False), (4, 1, 1, False),
                            (0, 1, 2, False), (3, 2, 1, False), (5, 3, 1, True))),
    "strip": _Grid(1, 6, tuple((f, 0, f, False) for f in range(6))),
    "strip-v": _Grid(6, 1, tuple((f, f, 0, False) for f in range(6))),
}
# What a file without our header is taken for, by aspect ratio, in this order.
_INFERRED = (("latlong", "latlong"), ("cube", "cross-h"), ("cube", "cross-v"),
             ("cube", "strip"), ("cube", "strip-v"))


@dataclass
class MapFile:
    """An environment map read from one file or a set of face files.

    Attributes
    ----------
    param : str
        Parameterization name (one of :data:`PARAMETERIZATIONS`).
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
        The files actually read (six or two for ``faces``).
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
def _check_param(param: str | None) -> str | None:
    if param is None:
        return None
    p = str(param).strip().lower()
    if p not in FACE_COUNTS:
        raise InputError(f"unknown parameterization {param!r}; choose from "
                         f"{', '.join(PARAMETERIZATIONS)}")
    return p


def canonical_layout(layout: str | None, param: str | None = None) -> str | None:
    """Canonical name of a layout (aliases resolved), checked against ``param``.

    Raises InputError for an unknown layout or one that ``param`` has not.
    """
    if layout is None:
        return None
    name = str(layout).strip().lower()
    name = LAYOUT_ALIASES.get(name, name)
    known = sorted({x for v in LAYOUTS.values() for x in v} | set(LAYOUT_ALIASES))
    if name not in known:
        raise InputError(f"unknown layout {layout!r}; choose from {', '.join(known)}")
    if param is not None and name not in LAYOUTS[param]:
        raise InputError(f"layout {layout!r} is not a layout of {param}; "
                         f"{param} has: {', '.join(LAYOUTS[param])}")
    return name


def layouts_for(param: str) -> tuple[str, ...]:
    """File layouts of a parameterization; the first one is the default for writing."""
    return LAYOUTS[_check_param(param)]


def face_shape(param: str, resolution: int) -> tuple[int, int]:
    """Shape ``(H, W)`` of one face at face edge N: ``(N, 2N)`` for latlong, else ``(N, N)``."""
    n = int(resolution)
    return (n, 2 * n) if _check_param(param) == "latlong" else (n, n)


def layout_image_shape(param: str, layout: str, resolution: int) -> tuple[int, int]:
    """Image shape ``(height, width)`` of each file of ``layout`` at face edge N."""
    param = _check_param(param)
    layout = canonical_layout(layout, param)
    fh, fw = face_shape(param, resolution)
    if layout == "faces":
        return fh, fw
    grid = _GRIDS[layout]
    return grid.rows * fh, grid.cols * fw


def _size_formula(param: str, layout: str) -> str:
    """Image size of one file as 'width x height' in terms of N."""
    h, w = layout_image_shape(param, layout, 1)

    def term(k: int) -> str:
        return "N" if k == 1 else f"{k}N"

    return f"{term(w)} x {term(h)}"


def _fit(param: str, layout: str, height: int, width: int) -> int | None:
    """Face edge N for which one file of ``layout`` is ``height x width``, or None."""
    h1, w1 = layout_image_shape(param, layout, 1)
    if height % h1 or width % w1:
        return None
    n = height // h1
    return n if n >= 1 and width // w1 == n else None


# -------------------------------------------------------------- pack / unpack
def pack_layout(param: str, layout: str, texels: np.ndarray) -> list[np.ndarray]:
    """Place the faces of a map into the image(s) of a layout.

    Parameters
    ----------
    param : str
        Parameterization name.
    layout : str
        One of ``layouts_for(param)``.
    texels : numpy.ndarray
        Shape ``(faces, H, W, C)``.

    Returns
    -------
    list of numpy.ndarray
        One ``(height, width, C)`` image, or one image a face for ``faces``. Cells of a
        cross that hold no face are 0.
    """
    param = _check_param(param)
    layout = canonical_layout(layout, param)
    texels = np.asarray(texels)
    if layout == "faces":
        return [np.ascontiguousarray(f) for f in texels]
    grid = _GRIDS[layout]
    _, fh, fw, c = texels.shape
    image = np.zeros((grid.rows * fh, grid.cols * fw, c), dtype=texels.dtype)
    for face, r, col, rot in grid.cells:
        image[r * fh:(r + 1) * fh, col * fw:(col + 1) * fw] = (
            texels[face, ::-1, ::-1] if rot else texels[face])
    return [image]


def unpack_layout(param: str, layout: str, images: Sequence[np.ndarray]) -> np.ndarray:
    """Inverse of :func:`pack_layout`: the ``(faces, H, W, C)`` texels of the image(s).

    The image sizes must fit the layout (see :func:`layout_image_shape`).
    """
    param = _check_param(param)
    layout = canonical_layout(layout, param)
    if layout == "faces":
        return np.stack([np.asarray(im) for im in images])
    (image,) = images
    grid = _GRIDS[layout]
    n = _fit(param, layout, image.shape[0], image.shape[1])
    if n is None:
        raise InputError(f"a {image.shape[1]} x {image.shape[0]} image does not fit layout "
                         f"{layout!r} ({_size_formula(param, layout)})")
    fh, fw = face_shape(param, n)
    out = np.empty((FACE_COUNTS[param], fh, fw, image.shape[2]), dtype=image.dtype)
    for face, r, col, rot in grid.cells:
        cell = image[r * fh:(r + 1) * fh, col * fw:(col + 1) * fw]
        out[face] = cell[::-1, ::-1] if rot else cell
    return out


# ---------------------------------------------------------------- validation
def check_texels(texels: np.ndarray, source: str) -> np.ndarray:
    """Validate map texels: reject NaN/Inf, clamp negative values to 0 with a warning.

    Parameters
    ----------
    texels : numpy.ndarray
        Shape ``(faces, H, W, 3)``.
    source : str
        What to name in messages (a file name).

    Returns
    -------
    numpy.ndarray
        float32 texels, all finite and >= 0 (a copy where values were clamped).

    Raises
    ------
    InputError
        If any texel is NaN or infinite: the message gives their count and the first
        one as (face, row, col).
    """
    texels = np.asarray(texels, dtype=np.float32)
    bad = ~np.isfinite(texels).all(axis=-1)
    if bad.any():
        f, r, c = (int(i) for i in np.argwhere(bad)[0])
        raise InputError(f"{source}: {int(bad.sum())} texel(s) are NaN or infinite; "
                         f"the first at (face {f}, row {r}, col {c})")
    negative = (texels < 0).any(axis=-1)
    if negative.any():
        warnings.warn(f"{source}: {int(negative.sum())} texel(s) had negative values, "
                      "clamped to 0", stacklevel=3)
        texels = np.maximum(texels, 0.0)
    return texels


# ------------------------------------------------------------ colour curves
def srgb_to_linear(x: np.ndarray) -> np.ndarray:
    """sRGB decoding (IEC 61966-2-1): encoded values in [0, 1] -> linear in [0, 1]."""
    x = np.asarray(x, dtype=np.float64)
    return np.where(x <= 0.04045, x / 12.92, ((x + 0.055) / 1.055) ** 2.4)


def linear_to_srgb(x: np.ndarray) -> np.ndarray:
    """sRGB encoding: linear values (clipped to [0, 1]) -> encoded values in [0, 1]."""
    x = np.clip(np.asarray(x, dtype=np.float64), 0.0, 1.0)
    return np.where(x <= 0.0031308, x * 12.92, 1.055 * x ** (1.0 / 2.4) - 0.055)


_SRGB8_LUT = srgb_to_linear(np.arange(256) / 255.0).astype(np.float32)


# ------------------------------------------------------------- image reading
def _sniff(path: Path) -> str:
    try:
        with open(path, "rb") as f:
            magic = f.read(10)
    except OSError as e:
        raise InputError(f"{path}: cannot read: {e.strerror or e}") from e
    if magic.startswith(b"\x76\x2f\x31\x01"):
        return "exr"
    if magic.startswith(b"#?"):
        return "hdr"
    if magic.startswith(b"\x89PNG\r\n\x1a\n"):
        return "png"
    if magic.startswith(b"\xff\xd8"):
        return "jpeg"
    raise InputError(f"{path}: not an EXR, Radiance HDR, PNG or JPEG file "
                     "(unrecognised content)")


@contextmanager
def _captured_output():
    """Catch what C++ code prints on the process's standard output and error (file
    descriptors 1 and 2, which Python's sys.stdout and sys.stderr do not see) while the
    block runs; yields a list that then holds that text, one item.

    OpenEXR prints its own warnings and errors about a bad file there; the caller
    reports one line of its own instead."""
    import tempfile

    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (AttributeError, ValueError, OSError):
            pass
    text: list[str] = []
    with tempfile.TemporaryFile() as sink:
        saved = [os.dup(1), os.dup(2)]
        try:
            os.dup2(sink.fileno(), 1)
            os.dup2(sink.fileno(), 2)
            yield text
        finally:
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            for fd in saved:
                os.close(fd)
            sink.seek(0)
            text.append(sink.read().decode("utf-8", "replace"))


def _read_exr(path: Path) -> tuple[np.ndarray, dict]:
    import OpenEXR

    with _captured_output() as printed:
        try:
            with OpenEXR.File(str(path), separate_channels=True) as f:
                header = dict(f.header())
                channels = {name: ch.pixels for name, ch in f.channels().items()}
            failure = None
        except Exception as e:  # OpenEXR raises RuntimeError or ValueError with little detail
            failure = e
    if failure is not None:
        # what OpenEXR printed says more ("corrupt leader ... file offset 438") than what it raised
        said = [line.split(": ", 1)[-1].strip() for line in printed[0].splitlines()
                if str(path) in line and line.strip()]
        reason = said[0] if said else str(failure)
        raise InputError(f"{path}: cannot read EXR file (corrupt or truncated?): {reason}") from failure
    has_rgb = {"R", "G", "B"} <= channels.keys()
    if has_rgb:
        planes = [channels["R"], channels["G"], channels["B"]]
    elif "Y" in channels:
        planes = [channels["Y"]] * 3
    else:
        raise InputError(f"{path}: EXR file has no R, G, B or Y channels "
                         f"(found: {', '.join(sorted(channels)) or 'none'})")
    if len({p.shape for p in planes}) != 1 or planes[0].ndim != 2:
        raise InputError(f"{path}: EXR colour channels have different sizes "
                         "(subsampled channels are not supported)")
    rgb = np.stack([np.asarray(p, dtype=np.float32) for p in planes], axis=-1)
    if has_rgb:  # other primaries to Mitsuba's Rec. 709, as mi.Bitmap reads the file
        rgb, header = exr_to_rec709(rgb, header, all(p.dtype == np.float16 for p in planes), str(path))
    return rgb, header


_RES_RE = re.compile(rb"^([-+])([XY]) (\d+) ([-+])([XY]) (\d+)$")
#: Most bytes of a Radiance header read before its end must have been seen.
_HDR_HEADER_LIMIT = 1 << 16


def _read_hdr(path: Path) -> tuple[np.ndarray, dict]:
    """Radiance RGBE: our checks of the header, the size and the memory needed, then
    Mitsuba's decoder (``mi.Bitmap``, flat or new-style RLE scanlines) straight into one
    float32 image; any orientation the resolution line names.

    Values are as Mitsuba decodes them: mantissa * 2^(exponent - 136), 0 where the
    exponent byte is 0 (Radiance itself adds 0.5 to the mantissa).
    """
    import mitsuba as mi

    from .limits import BYTES_PER_IMAGE_PIXEL, check_memory

    def corrupt(what: str) -> InputError:
        return InputError(f"{path}: corrupt Radiance HDR file: {what}")

    with open(path, "rb") as f:
        head = f.read(_HDR_HEADER_LIMIT)
        size = os.fstat(f.fileno()).st_size
    end = head.find(b"\n\n")
    if end < 0:
        raise corrupt("no end of header")
    header: dict = {}
    for line in head[:end].split(b"\n")[1:]:
        if b"=" in line and not line.startswith(b"#"):
            key, value = line.split(b"=", 1)
            header[key.decode("latin-1").strip()] = value.decode("latin-1").strip()
    fmt = header.get("FORMAT", "32-bit_rle_rgbe")
    if fmt != "32-bit_rle_rgbe":
        raise InputError(f"{path}: Radiance HDR FORMAT={fmt} is not supported "
                         "(only 32-bit_rle_rgbe)")
    res_end = head.find(b"\n", end + 2)
    m = _RES_RE.match(head[end + 2:res_end if res_end >= 0 else len(head)].strip())
    if res_end < 0 or not m:
        raise corrupt("no valid resolution line (like '-Y 512 +X 1024')")
    sign1, axis1, n1, sign2, axis2, n2 = m.groups()
    if axis1 == axis2:
        raise corrupt("resolution line names the same axis twice")
    n1, n2 = int(n1), int(n2)
    if n1 < 1 or n2 < 1:
        raise InputError(f"{path}: empty image")
    header["resolution"] = m.group(0).decode()
    # the fewest bytes that hold n1 scanlines of n2 pixels: flat, or run-length coded
    # (4 bytes of scanline header, then per channel at least one 2-byte run per 127)
    rle = 8 <= n2 <= 0x7FFF
    least = n1 * (4 + 8 * -(-n2 // 127) if rle else 4 * n2)
    if size - (res_end + 1) < least:
        raise corrupt("truncated pixel data")
    check_memory(n1 * n2 * BYTES_PER_IMAGE_PIXEL, f"{path}: decoding a {n2} x {n1} Radiance HDR image")
    try:
        if (sign1, axis1, sign2, axis2) == (b"-", b"Y", b"+", b"X") and "FORMAT" in header:
            bitmap = mi.Bitmap(str(path))
        else:
            # Mitsuba reads '-Y H +X W' only: hand it the scanlines under that header,
            # then turn the image as the file's own resolution line says
            stream = mi.MemoryStream(size)
            stream.write(b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y %d +X %d\n" % (n1, n2))
            with open(path, "rb") as f:
                f.seek(res_end + 1)
                for chunk in iter(lambda: f.read(1 << 20), b""):
                    stream.write(chunk)
            stream.seek(0)
            bitmap = mi.Bitmap(stream, mi.Bitmap.FileFormat.RGBE)
            del stream
    except RuntimeError as e:  # a short read, a bad run
        reason = str(e).replace(f'"{path}": ', "")
        raise corrupt(f"truncated pixel data or bad runs ({reason})") from None
    # Orient: rows top to bottom (-Y), columns left to right (+X); only the rare
    # orientations that turn the image take a copy
    if (axis1 == b"Y") == (sign1 == b"+"):
        bitmap.vflip()
    rgb = np.asarray(bitmap)  # (n1, n2, 3) float32, the bitmap's own buffer
    if (axis2 == b"Y") == (sign2 == b"+"):
        rgb = rgb[:, ::-1]
    if axis1 == b"X":
        rgb = rgb.transpose(1, 0, 2)
    return np.ascontiguousarray(rgb, dtype=np.float32), header


def _read_ldr(path: Path) -> tuple[np.ndarray, dict]:
    """PNG/JPEG, 8 or 16 bits: sRGB-decoded to linear."""
    from PIL import Image, ImageOps

    try:
        with Image.open(path) as im:
            header = {k: v for k, v in im.info.items() if isinstance(v, str)}
            tile = im.tile[0] if getattr(im, "tile", None) else None
            rawmode = str(tile[3] if tile is not None and len(tile) > 3 else "")
            im = ImageOps.exif_transpose(im)
            mode = im.mode
            if mode.startswith("I;16") or mode == "I":
                gray = np.asarray(im, dtype=np.float64) / 65535.0
                rgb = np.repeat(srgb_to_linear(np.clip(gray, 0, 1))[..., None], 3, axis=-1)
                return rgb.astype(np.float32), header
            if mode in ("RGB", "RGBA") and ";16" in rawmode:
                warnings.warn(f"{path}: 16-bit colour PNG read at 8-bit precision "
                              "(a limit of Pillow); save it as EXR to keep all bits",
                              stacklevel=3)
            rgb8 = np.asarray(im.convert("RGB"), dtype=np.uint8)
    except InputError:
        raise
    except Exception as e:
        raise InputError(f"{path}: cannot read image (corrupt or truncated?): {e}") from e
    return _SRGB8_LUT[rgb8], header


def _given_path(path: str | os.PathLike) -> Path:
    """The path of a file to read; InputError for an empty name (which would be '.')."""
    if not os.fspath(path).strip():
        raise InputError("an empty file name was given; name a map or image file")
    return Path(path)


def _read_with_header(path: Path) -> tuple[np.ndarray, dict]:
    path = _given_path(path)
    if not path.exists():
        raise InputError(f"{path}: no such file")
    if path.is_dir():
        raise InputError(f"{path}: is a folder, not an image file")
    kind = _sniff(path)
    reader = {"exr": _read_exr, "hdr": _read_hdr, "png": _read_ldr, "jpeg": _read_ldr}[kind]
    rgb, header = reader(path)
    if rgb.shape[0] == 0 or rgb.shape[1] == 0:
        raise InputError(f"{path}: empty image")
    return rgb, header


def read_image(path: str | os.PathLike) -> np.ndarray:
    """Read an image file as linear RGB.

    Parameters
    ----------
    path : str or path-like
        An OpenEXR file (R, G, B channels of any pixel type, or Y alone), a Radiance
        HDR file (RGBE, flat or RLE scanlines, any orientation; its EXPOSURE is
        not applied; old-style RLE is not supported), or a PNG/JPEG file
        (8 or 16 bits; sRGB-decoded; alpha dropped; grey replicated). The format is
        told by the content, not the name.

    Returns
    -------
    numpy.ndarray
        float32, shape ``(H, W, 3)``, linear RGB; values as stored (not validated).
        PNG/JPEG values lie in [0, 1].

    Raises
    ------
    InputError
        Missing, unreadable, corrupt or unsupported file.
    """
    return _read_with_header(Path(path))[0]


# ------------------------------------------------------------- image writing
def _temp_path(final: Path) -> Path:
    return final.with_name(f".{final.name}.{secrets.token_hex(4)}.tmp{final.suffix}")


def check_output_path(final: str | os.PathLike) -> list[Path]:
    """Check that a file can be written at ``final`` before any work is done for it:
    InputError (naming ``final``) for a folder, or for a file where a folder must be.

    Returns the folders above ``final`` that do not exist yet, outermost first.
    """
    final = Path(final)
    if final.is_dir():
        raise InputError(f"{final}: is a folder; give the name of a file to write")
    missing = []
    folder = final.parent
    while not folder.exists() and folder != folder.parent:
        missing.append(folder)
        folder = folder.parent
    if not folder.is_dir():
        raise InputError(f"{final}: cannot write there: {folder} is a file, not a folder")
    return missing[::-1]


#: Temporary files being written by :func:`write_atomic` now.
_partial_files: set[Path] = set()


def discard_partial_files() -> None:
    """Remove the temporary files :func:`write_atomic` is writing now: for a process that
    must end at once (a second thread's last act after Ctrl-C)."""
    for tmp in list(_partial_files):
        _remove_quietly(tmp)


def write_atomic(jobs: Sequence[tuple[Path, Callable[[Path], None]]]) -> list[Path]:
    """Write files all or nothing: each ``(target, write_to(path))`` writes its content
    to the path it is handed, a temporary file beside its target.

    1. Every target is checked first (InputError for a folder, or a file where a
       folder must be); nothing is written unless all pass.
    2. Each temporary is created (messages name the target, never the temporary) and
       written; then each old target is moved aside and its temporary renamed over it.
    3. On any error, Ctrl-C included, the temporaries are removed, every old target
       is put back as it was and the folders this call created are removed again.

    The targets are announced to the :class:`OutputFolder` being written, if any,
    before they appear. Returns the targets.
    """
    finals = [Path(final) for final, _ in jobs]
    created = [f for final in finals for f in check_output_path(final)]
    for folder in _active_folders:
        folder.claim(finals)
    temps: list[Path] = []
    moved: list[tuple[Path, Path | None]] = []  # (target, where its old file went)
    try:
        for folder in dict.fromkeys(created):
            folder.mkdir(exist_ok=True)
        for final, (_, write) in zip(finals, jobs):
            tmp = _temp_path(final)
            try:
                os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
            except OSError as e:
                raise OSError(e.errno, e.strerror, str(final)) from None
            temps.append(tmp)
            _partial_files.add(tmp)
            try:
                write(tmp)
            except RuntimeError as e:
                if str(tmp) not in str(e):
                    raise
                # a C++ writer (OpenEXR, Mitsuba) that could not write the file names it
                raise InputError(f"{final}: cannot write the file: "
                                 f"{str(e).replace(str(tmp), str(final))}") from e
        for final, tmp in zip(finals, temps):
            backup = None
            try:
                if os.path.lexists(final):
                    backup = _temp_path(final)
                    os.replace(final, backup)
                moved.append((final, backup))
                os.replace(tmp, final)
            except OSError as e:
                raise OSError(e.errno, e.strerror, str(final)) from None
    except BaseException:
        for final, backup in reversed(moved):
            _restore(final, backup)
        for tmp in temps:
            _remove_quietly(tmp)
        for folder in reversed(list(dict.fromkeys(created))):
            try:
                folder.rmdir()
            except OSError:
                pass
        raise
    finally:
        _partial_files.difference_update(temps)
    for _, backup in moved:
        if backup is not None:
            _remove_quietly(backup)
    return finals


def _restore(final: Path, backup: Path | None) -> None:
    """Undo one committed rename of :func:`write_atomic`."""
    try:
        if backup is None:
            if final.exists() or final.is_symlink():
                final.unlink()
        else:
            os.replace(backup, final)
    except OSError:
        pass


def _remove_quietly(path: Path) -> None:
    try:
        path.unlink()
    except OSError:
        pass


# ------------------------------------------------------------- output folders
#: The file in which an output folder lists, relative to itself, what mi-envmap wrote there.
RUN_MANIFEST = ".mi-envmap-run"
#: The output folders being written (see :class:`OutputFolder`), innermost last.
_active_folders: list["OutputFolder"] = []


class OutputFolder:
    """The output folder of one run (``compare``, ``compare-texturing``): mi-envmap may
    replace what it wrote there before, and nothing else.

    Making one checks the folder (:meth:`check`); nothing is created until the first
    file is written into it while it is active (``with folder:``). That first write
    creates the folder, removes the files an earlier run wrote there (as its manifest
    :data:`RUN_MANIFEST` lists them) and starts a new manifest; every later write adds
    its files to the manifest before they appear. A run that fails before writing
    anything leaves the folder as it found it.

    Parameters
    ----------
    path : str or path-like
        The folder, made absolute against the working directory once, here.
    force : bool
        Whether an earlier run's files may be replaced (``--force``).
    inputs : sequence of str or path-like
        The run's input files (the scene, a map file): the folder must not hold any.
    """

    def __init__(self, path, force: bool = False, inputs=()):
        self.given = str(path)
        self.path = Path(os.path.abspath(path))
        self.force = bool(force)
        self.inputs = [Path(i) for i in inputs]
        self.files: set[str] = set()
        self.started = False
        self.check()

    @property
    def manifest(self) -> Path:
        return self.path / RUN_MANIFEST

    def check(self) -> list[str]:
        """Refuse (InputError, one line naming the folder) a path that is a file, a
        folder that holds an input of the run (so also the scene's own folder and the
        folders above it), and a folder that holds anything when not ``force``, or
        anything an earlier run's manifest does not list when ``force``. Returns the
        files the earlier run wrote (to be replaced)."""
        where = self.given
        if self.path.exists() and not self.path.is_dir():
            raise InputError(f"{where}: exists and is not a folder")
        here = self.path.resolve()
        for given in self.inputs:
            target = given.resolve()
            if target == here or here in target.parents:
                raise InputError(f"{where}: holds {given}, an input of this run; write the "
                                 "outputs to a folder of their own")
        if not self.path.is_dir() or not any(self.path.iterdir()):
            return []
        if not self.force:
            raise InputError(f"{where}: the output folder is not empty; use --force to replace "
                             "the files of an earlier mi-envmap run there (and nothing else)")
        listed = self._listed()
        for folder, _, names in os.walk(self.path):
            for name in names:
                rel = Path(folder, name).relative_to(self.path).as_posix()
                if rel != RUN_MANIFEST and rel not in listed:
                    raise InputError(f"{where}: holds {rel}, which mi-envmap did not write; "
                                     "--force replaces only an earlier run's files: choose "
                                     "another folder or empty this one")
        return sorted(listed)

    def _listed(self) -> set[str]:
        """The files an earlier run's manifest lists (checked to lie inside the folder);
        none without a manifest."""
        import json

        if not self.manifest.is_file():
            return set()
        try:
            files = json.loads(self.manifest.read_text(encoding="utf-8"))["files"]
            listed = {str(f) for f in files}
        except (OSError, ValueError, KeyError, TypeError):
            raise InputError(f"{self.manifest}: not a list of files written by mi-envmap") from None
        for rel in listed:
            parts = Path(rel).parts
            if not parts or Path(rel).is_absolute() or ".." in parts:
                raise InputError(f"{self.manifest}: lists {rel!r}, a path outside the folder")
        return listed

    def _start(self) -> None:
        """Create the folder, remove the earlier run's files, write an empty manifest."""
        previous = self.check()
        self.path.mkdir(parents=True, exist_ok=True)
        folders = set()
        for rel in previous:
            target = self.path / rel
            if target.is_file() or target.is_symlink():
                target.unlink()
            folders.update(p for p in (self.path / rel).parents if self.path in p.parents)
        for folder in sorted(folders, key=lambda f: len(f.parts), reverse=True):
            try:
                folder.rmdir()
            except OSError:
                pass  # not empty, or gone
        self.started = True
        self._write_manifest()

    def _write_manifest(self) -> None:
        import json

        text = json.dumps({"written_by": "mi-envmap", "files": sorted(self.files)}, indent=1) + "\n"
        write_atomic([(self.manifest, lambda tmp: tmp.write_text(text, encoding="utf-8"))])

    def claim(self, targets: Sequence[Path]) -> None:
        """Called by :func:`write_atomic` before ``targets`` are written: those inside the
        folder join the manifest (the first of them starts the run)."""
        rels = []
        for target in targets:
            target = Path(os.path.abspath(target))
            if self.path in target.parents and target != self.manifest:
                rels.append(target.relative_to(self.path).as_posix())
        if not rels:
            return
        if not self.started:
            self._start()
        if not set(rels) <= self.files:
            self.files.update(rels)
            self._write_manifest()

    def __enter__(self) -> "OutputFolder":
        _active_folders.append(self)
        return self

    def __exit__(self, *exc) -> None:
        _active_folders.remove(self)


def _as_rgb(rgb: np.ndarray, what: str) -> np.ndarray:
    rgb = np.asarray(rgb)
    if rgb.ndim == 2:
        rgb = rgb[..., None]
    if rgb.ndim != 3 or rgb.shape[2] not in (1, 3):
        raise InputError(f"{what}: expected an image of shape (H, W, 3), got {rgb.shape}")
    if rgb.shape[2] == 1:
        rgb = np.repeat(rgb, 3, axis=2)
    return rgb


def _exr_writer(rgb: np.ndarray, attributes: dict[str, str]) -> Callable[[Path], None]:
    def write(tmp: Path) -> None:
        import OpenEXR

        header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
        header.update({str(k): str(v) for k, v in attributes.items()})
        data = np.ascontiguousarray(rgb, dtype=np.float32)
        with _captured_output(), OpenEXR.File(header, {"RGB": data}) as f:
            f.write(str(tmp))  # a failure is raised; what OpenEXR prints about it is not shown

    return write


def _png_writer(rgb: np.ndarray, attributes: dict[str, str]) -> Callable[[Path], None]:
    def write(tmp: Path) -> None:
        from PIL import Image
        from PIL.PngImagePlugin import PngInfo

        encoded = linear_to_srgb(np.nan_to_num(rgb, nan=0.0, posinf=1.0, neginf=0.0))
        rgb8 = np.round(encoded * 255.0).astype(np.uint8)
        info = PngInfo()
        for k, v in attributes.items():
            info.add_text(str(k), str(v))
        Image.fromarray(rgb8, "RGB").save(tmp, format="PNG", pnginfo=info)

    return write


def _writer(path: Path, rgb: np.ndarray, attributes: dict[str, str]) -> Callable[[Path], None]:
    ext = path.suffix.lower()
    if ext == ".exr":
        return _exr_writer(rgb, attributes)
    if ext == ".png":
        return _png_writer(rgb, attributes)
    raise InputError(f"{path}: cannot write {ext or 'files without extension'}; "
                     f"use one of {', '.join(_WRITE_EXTS)}")


def write_image(path: str | os.PathLike, rgb: np.ndarray,
                attributes: dict[str, str] | None = None) -> Path:
    """Write a linear RGB image, atomically.

    Parameters
    ----------
    path : str or path-like
        ``.exr`` (float32 RGB, ZIP compression) or ``.png`` (8-bit, sRGB-encoded,
        clipped to [0, 1]; NaN written as 0). Missing folders are created.
    rgb : numpy.ndarray
        Shape ``(H, W, 3)`` (or ``(H, W)`` grey), linear values.
    attributes : dict of str to str, optional
        Extra string attributes: EXR header attributes, or PNG text chunks.

    Returns
    -------
    pathlib.Path
        The path written.
    """
    path = Path(path)
    rgb = _as_rgb(rgb, str(path))
    return write_atomic([(path, _writer(path, rgb, attributes or {}))])[0]


# ---------------------------------------------------------------- face files
def _split_face_suffix(stem: str, params: Sequence[str]):
    """``(base, separator, param, suffix set, face index)`` if ``stem`` ends with a
    face suffix of one of ``params``; else None."""
    low = stem.lower()
    for p in params:
        for names in _FACE_SUFFIXES[p]:
            for i, name in enumerate(names):
                if not low.endswith(name):
                    continue
                base = stem[:len(stem) - len(name)]
                sep = base[-1:] if base[-1:] in ("_", "-", ".") else ""
                if sep == "" and base and base[-1].isalnum() and len(name) <= 2:
                    continue  # 'map' + 'px'? too loose without a separator
                return base[:len(base) - len(sep)], sep, p, names, i
    return None


def face_file_paths(path: str | os.PathLike, param: str) -> list[Path]:
    """The files that ``write_map(path, param, ..., layout='faces')`` writes.

    ``name.exr`` gives ``name_posx.exr`` ... ``name_negz.exr`` for a cube and
    ``name_front.exr``, ``name_back.exr`` for a paraboloid (a face suffix already on
    ``name`` is replaced).
    """
    path = Path(path)
    param = _check_param(param)
    if param not in _FACE_SUFFIXES:
        raise InputError(f"{param} has no 'faces' layout")
    split = _split_face_suffix(path.stem, [param])
    base, sep = (split[0], split[1]) if split else (path.stem, "_")
    names = _FACE_SUFFIXES[param][0]
    return [path.with_name(f"{base}{sep or '_'}{n}{path.suffix}") for n in names]


def _find_face_files(path: Path, param: str | None) -> tuple[str, list[Path]]:
    """Locate a complete set of face files for ``path`` (a folder, one of the files,
    or their common base name). Returns ``(param, files in face order)``."""
    params = [param] if param else ["cube", "paraboloid"]
    params = [p for p in params if p in _FACE_SUFFIXES]
    if not params:
        raise InputError(f"{path}: {param} maps have no 'faces' layout")

    if path.is_dir():
        groups: dict[tuple, dict[int, list[Path]]] = {}
        for f in sorted(path.iterdir()):
            if not f.is_file() or f.suffix.lower() not in _READ_EXTS:
                continue
            split = _split_face_suffix(f.stem, params)
            if split:
                base, sep, p, names, i = split
                key = (base, sep, p, names, f.suffix)
                groups.setdefault(key, {}).setdefault(i, []).append(f)
        complete = [(k, g) for k, g in groups.items() if len(g) == len(k[3])]
        if not complete:
            if not groups:
                raise InputError(f"{path}: folder holds no face files (like "
                                 "name_posx.exr ... name_negz.exr, or px.exr ... nz.exr)")
            key, group = max(groups.items(), key=lambda kv: len(kv[1]))
            base, sep, _, names, ext = key
            missing = [f"{base}{sep}{n}{ext}" for i, n in enumerate(names) if i not in group]
            raise InputError(f"{path}: incomplete set of face files; missing: "
                             f"{', '.join(missing)}")
        if len(complete) > 1:
            sets = "; ".join(sorted(str(g[0][0].name) for _, g in complete))
            raise InputError(f"{path}: folder holds several sets of face files (starting "
                             f"with {sets}); name one of the files instead")
        key, group = complete[0]
        for i, fs in group.items():
            if len(fs) > 1:
                raise InputError(f"{path}: several files for one face: "
                                 f"{', '.join(f.name for f in fs)}")
        return key[2], [group[i][0] for i in range(len(key[3]))]

    split = _split_face_suffix(path.stem, params)
    if split:
        base, sep, p, names, _ = split
        candidates = [(p, names, sep)]
    else:
        base = path.stem
        candidates = [(p, names, sep) for p in params for names in _FACE_SUFFIXES[p]
                      for sep in _SEPARATORS if sep]
    best_missing: list[Path] | None = None
    for p, names, sep in candidates:
        files = [path.with_name(f"{base}{sep}{n}{path.suffix}") for n in names]
        missing = [f for f in files if not f.is_file()]
        if not missing:
            return p, files
        if len(missing) < len(files) and (best_missing is None
                                          or len(missing) < len(best_missing)):
            best_missing = missing
    if best_missing:
        raise InputError(f"{path}: incomplete set of face files; missing: "
                         f"{', '.join(str(f) for f in best_missing)}")
    want = face_file_paths(path, params[0])
    raise InputError(f"{path}: no such file, and no face files like {want[0].name} "
                     f"... {want[-1].name} beside it")


def _wants_face_files(path: Path, param: str | None) -> bool:
    """Whether ``path`` (layout not given) names a set of face files."""
    params = [p for p in ([param] if param else ["cube", "paraboloid"]) if p in _FACE_SUFFIXES]
    if not params:
        return False  # a parameterization without face files: one image, or no such file
    if path.is_dir() or not path.exists():
        return True
    split = _split_face_suffix(path.stem, params)
    if not split:
        return False
    base, sep, _, names, i = split
    return any(path.with_name(f"{base}{sep}{n}{path.suffix}").is_file()
               for j, n in enumerate(names) if j != i)


# ---------------------------------------------------------------- maps
def _header_names(header: dict) -> tuple[str | None, str | None]:
    p = header.get(HEADER_PARAMETERIZATION)
    l_ = header.get(HEADER_LAYOUT)
    return (str(p).strip().lower() if p else None, str(l_).strip().lower() if l_ else None)


def _agree(path: Path, param: str | None, layout: str | None,
           header: dict) -> tuple[str | None, str | None]:
    """Merge the names given with those of the file header; InputError on conflict."""
    hp, hl = _header_names(header)
    if hp is not None:
        if hp not in FACE_COUNTS:
            raise InputError(f"{path}: header names an unknown parameterization {hp!r}")
        if param is not None and param != hp:
            raise InputError(f"{path}: the file header says parameterization {hp!r}, "
                             f"but {param!r} was asked for")
        param = hp
    if hl is not None:
        hl = LAYOUT_ALIASES.get(hl, hl)
        if layout is not None and layout != hl:
            raise InputError(f"{path}: the file header says layout {hl!r}, "
                             f"but {layout!r} was asked for")
        known = LAYOUTS[param] if param else {x for v in LAYOUTS.values() for x in v}
        if hl not in known:
            raise InputError(f"{path}: the file header names layout {hl!r}, which "
                             f"{param or 'no parameterization'} has")
        layout = hl
    return param, layout


def _infer_single(path: Path, param: str | None, layout: str | None,
                  height: int, width: int) -> tuple[str, str]:
    """Parameterization and layout of a single image of ``width x height``."""
    size = f"{width} x {height}"
    if layout is not None:
        if param is None:
            owners = [p for p in PARAMETERIZATIONS if layout in LAYOUTS[p]]
            if len(owners) > 1:
                raise InputError(f"{path}: layout {layout!r} is used by "
                                 f"{' and '.join(owners)}; name the parameterization")
            param = owners[0]
        canonical_layout(layout, param)
        if _fit(param, layout, height, width) is None:
            raise InputError(f"{path}: layout {layout!r} needs an image of "
                             f"{_size_formula(param, layout)} pixels (width x height), "
                             f"but this one is {size}")
        return param, layout
    if param is not None:
        for lay in LAYOUTS[param]:
            if lay != "faces" and _fit(param, lay, height, width):
                return param, lay
        shapes = ", ".join(f"{lay} {_size_formula(param, lay)}" for lay in LAYOUTS[param]
                           if lay != "faces")
        raise InputError(f"{path}: a {size} image fits no layout of {param} "
                         f"({shapes}, width x height)")
    for p, lay in _INFERRED:
        if _fit(p, lay, height, width):
            return p, lay
    if height == width:
        raise InputError(f"{path}: a square image ({size}) may be a sphere map "
                         "(mirror ball), an octahedral or an equal-area map; name the "
                         "parameterization: sphere, octahedral or equiarea")
    shapes = ", ".join(f"{p} {lay} {_size_formula(p, lay)}" for p, lay in _INFERRED)
    raise InputError(f"{path}: a {size} image fits no layout ({shapes}; square N x N "
                     "for sphere, octahedral, equiarea; width x height)")


def read_map(path: str | os.PathLike, param: str | None = None,
             layout: str | None = None) -> MapFile:
    """Read an environment map from one image file or a set of face files.

    Parameters
    ----------
    path : str or path-like
        An EXR/HDR/PNG/JPEG file; for the ``faces`` layout also the common base name
        (``env.exr`` for ``env_posx.exr`` ...), any one face file, or a folder.
    param : str, optional
        Parameterization (one of :data:`PARAMETERIZATIONS`). Not needed for files
        written by :func:`write_map` (their header says it) nor for foreign images of
        aspect 2:1 (latlong), 4:3 / 3:4 / 6:1 / 1:6 (cube crosses and strips) or a
        cube face set; needed for square images (sphere, octahedral, equiarea) and for
        a 2:1 paraboloid side by side.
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
    path = _given_path(path)
    param = _check_param(param)
    layout = canonical_layout(layout, param)
    if layout is None and param is not None and LAYOUTS[param] == ("faces",):
        layout = "faces"

    if layout == "faces" or (layout is None and _wants_face_files(path, param)):
        if layout is None and not path.exists() and not path.parent.is_dir():
            raise InputError(f"{path}: no such file")
        param_f, files = _find_face_files(path, param)
        images, headers = zip(*(_read_with_header(f) for f in files))
        header = dict(headers[0])
        for f, h in zip(files, headers):
            hp, hl = _header_names(h)
            if hp is not None and hp != param_f:
                raise InputError(f"{f}: the file header says parameterization {hp!r}, "
                                 f"but the face files are {param_f!r} faces")
            if hl is not None and LAYOUT_ALIASES.get(hl, hl) != "faces":
                raise InputError(f"{f}: the file header says layout {hl!r}, not 'faces'")
        n = images[0].shape[0]
        for f, im in zip(files, images):
            if im.shape[:2] != (n, n):
                raise InputError(f"{f}: face is {im.shape[1]} x {im.shape[0]} pixels; every "
                                 f"face must be square and of one size ({n} x {n} for "
                                 f"{files[0].name})")
        texels = check_texels(np.stack(images), str(path))
        return MapFile(param_f, "faces", texels, path, header, tuple(files))

    rgb, header = _read_with_header(path)
    param, layout = _agree(path, param, layout, header)
    if layout == "faces":  # one face of a set, named alone
        return read_map(path, param, "faces")
    param, layout = _infer_single(path, param, layout, rgb.shape[0], rgb.shape[1])
    texels = check_texels(unpack_layout(param, layout, [rgb]), str(path))
    return MapFile(param, layout, texels, path, header, (path,))


def write_map(path: str | os.PathLike, param: str, texels: np.ndarray,
              layout: str | None = None) -> list[Path]:
    """Write an environment map, atomically, with its parameterization and layout.

    Parameters
    ----------
    path : str or path-like
        ``.exr`` (float32 RGB) or ``.png`` (8-bit sRGB preview, clipped to [0, 1]).
        For ``faces``, the base name: ``env.exr`` writes ``env_posx.exr`` ... (cube) or
        ``env_front.exr``, ``env_back.exr`` (paraboloid).
    param : str
        Parameterization name.
    texels : numpy.ndarray
        Shape ``(faces, N, N, 3)`` (``(1, N, 2N, 3)`` for latlong; ``(H, W, 3)`` is
        taken for a single-face map), linear RGB.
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
    param = _check_param(param)
    if param is None:
        raise InputError("write_map needs a parameterization")
    layout = canonical_layout(layout, param) or LAYOUTS[param][0]
    texels = np.asarray(texels)
    if texels.ndim == 3 and FACE_COUNTS[param] == 1:
        texels = texels[None]
    n = texels.shape[1] if texels.ndim == 4 else 0
    fh, fw = face_shape(param, max(n, 1))
    if texels.ndim != 4 or n < 1 or texels.shape != (FACE_COUNTS[param], fh, fw, 3):
        width = "2N" if param == "latlong" else "N"
        raise InputError(f"{path}: {param} texels must have shape "
                         f"({FACE_COUNTS[param]}, N, {width}, 3), got {texels.shape}")
    texels = check_texels(texels, str(path))
    attributes = {HEADER_PARAMETERIZATION: param, HEADER_LAYOUT: layout}
    images = pack_layout(param, layout, texels)
    if layout == "faces":
        targets = face_file_paths(path, param)
        jobs = [(t, _writer(t, im, {**attributes, HEADER_FACE: label}))
                for t, im, label in zip(targets, images, _FACE_LABELS[param])]
    else:
        jobs = [(path, _writer(path, images[0], attributes))]
    return write_atomic(jobs)
