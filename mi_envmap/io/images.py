"""Image files in and out: OpenEXR, Radiance HDR, PNG and JPEG, as linear RGB.

Reading tells the format by the content, not the name; PNG and JPEG are sRGB-decoded,
EXR colour is converted to Mitsuba's Rec. 709 primaries as ``mi.Bitmap`` reads it.
Writing (EXR float32, PNG 8-bit sRGB) goes through :func:`~mi_envmap.io.atomic.write_atomic`.
Every mistake in a file raises :class:`~mi_envmap.errors.InputError` naming the file.
"""

from __future__ import annotations

import os
import re
import sys
from contextlib import contextmanager
from pathlib import Path
from typing import Callable

import numpy as np

from .colorspace import converted_header, exr_to_rec709
from ..errors import InputError, warn
from .atomic import write_atomic

__all__ = ["READ_EXTENSIONS", "WRITE_EXTENSIONS", "WRITER_ATTRIBUTE", "WRITER", "written_by_mi_envmap",
           "check_replaceable",
           "read_image", "read_image_and_header", "write_image",
           "image_writer", "given_path", "srgb_to_linear", "linear_to_srgb"]

#: File extensions of the images read (the content decides the format).
READ_EXTENSIONS = (".exr", ".hdr", ".pic", ".rgbe", ".png", ".jpg", ".jpeg")
#: File extensions of the images written.
WRITE_EXTENSIONS = (".exr", ".png")


# ------------------------------------------------------------ colour curves
def srgb_to_linear(x: np.ndarray) -> np.ndarray:
    """sRGB decoding (IEC 61966-2-1): encoded values in [0, 1] -> linear in [0, 1]."""
    x = np.asarray(x, dtype=np.float64)
    return np.where(x <= 0.04045, x / 12.92, ((x + 0.055) / 1.055) ** 2.4)


def linear_to_srgb(x: np.ndarray) -> np.ndarray:
    """sRGB encoding: linear values (clipped to [0, 1]) -> encoded values in [0, 1]."""
    x = np.clip(np.asarray(x, dtype=np.float64), 0.0, 1.0)
    return np.where(x <= 0.0031308, x * 12.92, 1.055 * x ** (1.0 / 2.4) - 0.055)


#: The EXR header attribute (PNG text chunk) that marks every image file mi-envmap
#: writes, and its value: how a command that writes one file tells its own earlier
#: output, which it may replace, from a user's file (:func:`written_by_mi_envmap`).
WRITER_ATTRIBUTE = "mi_envmap_writer"
WRITER = "mi-envmap"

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


def _has_levels(header: dict) -> bool:
    """Whether an EXR header describes a tiled file with mip or rip levels."""
    import OpenEXR

    tiles = header.get("tiles")
    return tiles is not None and tiles.mode != OpenEXR.ONE_LEVEL


def _read_exr(path: Path) -> tuple[np.ndarray, dict]:
    """OpenEXR files: OpenEXR's Python module (any compression it knows, scanline or
    tiled, half, float or uint channels, the data window as the image, as ``mi.Bitmap``),
    then Mitsuba's colour conversion (:func:`~mi_envmap.io.colorspace.exr_to_rec709`); the
    first level of a mip- or rip-mapped file, which that module cannot read, by
    ``mi.Bitmap`` itself."""
    import OpenEXR

    with _captured_output() as printed:
        try:
            with OpenEXR.File(str(path), header_only=True) as f:
                header = dict(f.header())
            channels = None
            if not _has_levels(header):
                with OpenEXR.File(str(path), separate_channels=True) as f:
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
    if channels is None:
        return _read_exr_first_level(path, header)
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


def _read_exr_first_level(path: Path, header: dict) -> tuple[np.ndarray, dict]:
    """The first (full-resolution) level of a mip- or rip-mapped EXR file, as ``mi.Bitmap``
    reads it (its primaries taken to Rec. 709 by Bitmap), R, G, B (alpha dropped) or Y
    replicated, as :func:`_read_exr` takes one-level files."""
    import mitsuba as mi

    try:
        with _captured_output():
            bitmap = mi.Bitmap(str(path))
    except RuntimeError as e:
        reason = " ".join(str(e).split("\n")[-1].split()) or "unknown"
        raise InputError(f"{path}: cannot read EXR file (corrupt or truncated?): {reason}") from None
    formats = {mi.Bitmap.PixelFormat.Y: [0, 0, 0], mi.Bitmap.PixelFormat.YA: [0, 0, 0],
               mi.Bitmap.PixelFormat.RGB: [0, 1, 2], mi.Bitmap.PixelFormat.RGBA: [0, 1, 2]}
    if bitmap.pixel_format() not in formats:
        raise InputError(f"{path}: EXR file has no R, G, B or Y channels "
                         f"(Mitsuba reads its channels as {bitmap.pixel_format().name})")
    pixels = np.array(bitmap, dtype=np.float32).reshape(bitmap.height(), bitmap.width(), -1)
    rgb = np.ascontiguousarray(pixels[..., formats[bitmap.pixel_format()]])
    return rgb, converted_header(header, str(path))


_RES_RE = re.compile(rb"^([-+])([XY]) (\d+) ([-+])([XY]) (\d+)$")
#: Most bytes of a Radiance header read before its end must have been seen.
_HDR_HEADER_LIMIT = 1 << 16


def _hdr_corrupt(path: Path, what: str) -> InputError:
    return InputError(f"{path}: corrupt Radiance HDR file: {what}")


def _hdr_layout(path: Path):
    """Our checks of a Radiance file's header and size: ``(header variables, the
    resolution line's groups (sign, axis, count, sign, axis, count), where the pixel data
    starts, file size)``."""
    with open(path, "rb") as f:
        head = f.read(_HDR_HEADER_LIMIT)
        size = os.fstat(f.fileno()).st_size
    end = head.find(b"\n\n")
    if end < 0:
        raise _hdr_corrupt(path, "no end of header")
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
        raise _hdr_corrupt(path, "no valid resolution line (like '-Y 512 +X 1024')")
    sign1, axis1, n1, sign2, axis2, n2 = m.groups()
    if axis1 == axis2:
        raise _hdr_corrupt(path, "resolution line names the same axis twice")
    n1, n2 = int(n1), int(n2)
    if n1 < 1 or n2 < 1:
        raise InputError(f"{path}: empty image")
    header["resolution"] = m.group(0).decode()
    # the fewest bytes that hold n1 scanlines of n2 pixels: flat, or run-length coded
    # (4 bytes of scanline header, then per channel at least one 2-byte run per 127)
    rle = 8 <= n2 <= 0x7FFF
    least = n1 * (4 + 8 * -(-n2 // 127) if rle else 4 * n2)
    if size - (res_end + 1) < least:
        raise _hdr_corrupt(path, "truncated pixel data")
    return header, (sign1, axis1, n1, sign2, axis2, n2), res_end + 1, size


def _read_hdr(path: Path) -> tuple[np.ndarray, dict]:
    """Radiance RGBE: our checks of the header, the size and the memory needed, then
    Mitsuba's decoder (``mi.Bitmap``, flat or new-style RLE scanlines) straight into one
    float32 image; any orientation the resolution line names.

    Values are as Mitsuba decodes them: mantissa * 2^(exponent - 136), 0 where the
    exponent byte is 0 (Radiance itself adds 0.5 to the mantissa).
    """
    import mitsuba as mi

    from ..limits import BYTES_PER_IMAGE_PIXEL, check_memory

    header, (sign1, axis1, n1, sign2, axis2, n2), data_start, size = _hdr_layout(path)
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
                f.seek(data_start)
                for chunk in iter(lambda: f.read(1 << 20), b""):
                    stream.write(chunk)
            stream.seek(0)
            bitmap = mi.Bitmap(stream, mi.Bitmap.FileFormat.RGBE)
            del stream
    except RuntimeError as e:  # a short read, a bad run
        reason = str(e).replace(f'"{path}": ', "")
        raise _hdr_corrupt(path, f"truncated pixel data or bad runs ({reason})") from None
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
                warn(f"{path}: 16-bit colour PNG read at 8-bit precision "
                     "(a limit of Pillow); save it as EXR to keep all bits")
            rgb8 = np.asarray(im.convert("RGB"), dtype=np.uint8)
    except InputError:
        raise
    except Exception as e:
        raise InputError(f"{path}: cannot read image (corrupt or truncated?): {e}") from e
    return _SRGB8_LUT[rgb8], header


def given_path(path: str | os.PathLike) -> Path:
    """The path of a file to read; InputError for an empty name (which would be '.')."""
    if not os.fspath(path).strip():
        raise InputError("an empty file name was given; name a map or image file")
    return Path(path)


def read_image_and_header(path: str | os.PathLike) -> tuple[np.ndarray, dict]:
    """:func:`read_image`, and the file's header: EXR attributes, Radiance header
    variables or PNG text chunks (a dict)."""
    path = given_path(path)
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
        An OpenEXR file (R, G, B channels of any pixel type, or Y alone; any compression
        OpenEXR knows, scanline or tiled, the first level of a mip-mapped file, the data
        window as the image: texels as ``mi.Bitmap`` reads them), a Radiance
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
    return read_image_and_header(path)[0]


def written_by_mi_envmap(path: str | os.PathLike) -> bool:
    """Whether ``path`` is a plain file (not a link) whose header says mi-envmap wrote it
    (:data:`WRITER_ATTRIBUTE`): an EXR or PNG file of ours. Radiance HDR and JPEG files
    carry no such mark, so never count as ours; only the header is read."""
    path = Path(path)
    if path.is_symlink() or not path.is_file():
        return False
    try:
        kind = _sniff(path)
        if kind == "exr":
            import OpenEXR

            with _captured_output(), OpenEXR.File(str(path), header_only=True) as f:
                value = f.header().get(WRITER_ATTRIBUTE)
        elif kind == "png":
            from PIL import Image

            with Image.open(path) as image:  # text chunks before the pixels: read at open
                value = image.info.get(WRITER_ATTRIBUTE)
        else:
            return False
    except Exception:  # noqa: BLE001 - a file no reader accepts is no file of ours
        return False
    if isinstance(value, bytes):
        value = value.decode("utf-8", "replace")
    return isinstance(value, str) and value.strip('"') == WRITER  # Mitsuba quotes its PNG text


def check_replaceable(final: str | os.PathLike, force: bool = False, inputs=()) -> None:
    """The guard of a command that writes one file: InputError (one line naming
    ``final``) if ``final`` is one of ``inputs`` (the same file by any name; even with
    ``force``), or an existing file (or link) that mi-envmap did not write
    (:func:`written_by_mi_envmap`) when not ``force``."""
    final = Path(final)
    if not os.path.lexists(final):
        return
    for given in inputs:
        try:
            same = os.path.samefile(final, given)
        except OSError:  # an input that is no file (a builtin source), or gone
            continue
        if same:
            raise InputError(f"{final}: is {given}, an input of this command; write the output to another file")
    if not force and not written_by_mi_envmap(final):
        raise InputError(f"{final}: exists and mi-envmap did not write it; use --force to replace it")


# ------------------------------------------------------------- image writing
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

        header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage, WRITER_ATTRIBUTE: WRITER}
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
        for k, v in {WRITER_ATTRIBUTE: WRITER, **attributes}.items():
            info.add_text(str(k), str(v))
        Image.fromarray(rgb8, "RGB").save(tmp, format="PNG", pnginfo=info)

    return write


def image_writer(path: Path, rgb: np.ndarray, attributes: dict[str, str]) -> Callable[[Path], None]:
    """The job of :func:`~mi_envmap.io.atomic.write_atomic` that writes ``rgb`` (H, W, 3) with
    string ``attributes`` in the format of ``path``'s extension (InputError for another)."""
    ext = path.suffix.lower()
    if ext == ".exr":
        return _exr_writer(rgb, attributes)
    if ext == ".png":
        return _png_writer(rgb, attributes)
    raise InputError(f"{path}: cannot write {ext or 'files without extension'}; "
                     f"use one of {', '.join(WRITE_EXTENSIONS)}")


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
    return write_atomic([(path, image_writer(path, rgb, attributes or {}))])[0]
