"""EXR files as real panoramas come: read as mi.Bitmap reads them, or refused in one line.

1. half and float channels, every compression of OpenEXR (ZIP, ZIPS, PIZ, PXR24, RLE,
   DWAA, DWAB, B44, B44A, none), scanline and tiled: the texels of mi.Bitmap exactly;
   ZSTD and HTJ2K, which Mitsuba 3.9.1's OpenEXR cannot decode, are read as written;
2. tiled with mip levels (what maketx writes): the first level, as mi.Bitmap, its
   primaries converted once (by Bitmap) and the conversion recorded in the header;
3. a data window that is not the display window: the data window, as mi.Bitmap; uint
   channels, mixed half/float channels, RGBA and decreasing line order likewise;
4. a truncated or corrupt file: one InputError naming the file;
5. tiny negative texels (resampling ringing): clamped, ONE InputWarning per file, at
   the caller's line (not ours), naming the file and the count, also through a plugin
   whose file is read under two parameterizations (the old double read warned twice);
   the command line prints it as one line ``mi-envmap: warning: ...``.
"""

from __future__ import annotations

import gc
import warnings

import mitsuba as mi
import numpy as np
import OpenEXR
import pytest

from mi_envmap import io
from mi_envmap.errors import InputError, InputWarning
from mi_envmap.mitsuba.registry import register

#: Compressions Mitsuba 3.9.1's mi.Bitmap decodes.
MITSUBA_READS = ("NO", "RLE", "ZIPS", "ZIP", "PIZ", "PXR24", "B44", "B44A", "DWAA", "DWAB")
#: Compressions of newer OpenEXR releases that mi.Bitmap 3.9.1 refuses.
NEWER = ("ZSTD", "HTJ2K32")


def panorama(h=12, w=24, seed=0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(0.0, 4.0, (h, w, 3)).astype(np.float32)


def write(path, channels: dict, compression="ZIP", tiled=False, levels=False, **header):
    h = {"compression": getattr(OpenEXR, f"{compression}_COMPRESSION"),
         "type": OpenEXR.tiledimage if tiled else OpenEXR.scanlineimage, **header}
    if tiled:
        tiles = OpenEXR.TileDescription()
        tiles.xSize, tiles.ySize = 8, 8
        tiles.mode = OpenEXR.MIPMAP_LEVELS if levels else OpenEXR.ONE_LEVEL
        h["tiles"] = tiles
    with OpenEXR.File(h, channels) as f:
        f.write(str(path))
    return path


def bitmap_rgb(path) -> np.ndarray:
    """What Mitsuba's envmap takes from the file: mi.Bitmap, linear float RGB."""
    b = mi.Bitmap(str(path)).convert(mi.Bitmap.PixelFormat.RGB, mi.Struct.Type.Float32, False)
    return np.array(b, dtype=np.float32)


# 1. compressions, pixel types, scanline and tiled ------------------------------------------
@pytest.mark.parametrize("tiled", [False, True], ids=["scanline", "tiled"])
@pytest.mark.parametrize("dtype", [np.float16, np.float32], ids=["half", "float"])
@pytest.mark.parametrize("compression", MITSUBA_READS + NEWER)
def test_1_every_compression_reads_as_bitmap(tmp_path, compression, dtype, tiled):
    rgb = panorama()
    path = write(tmp_path / "pano.exr", {"RGB": rgb.astype(dtype)}, compression, tiled)
    ours = io.read_image(path)
    if compression in NEWER:
        with pytest.raises(RuntimeError):
            mi.Bitmap(str(path))
        lossless = rgb.astype(dtype).astype(np.float32)
        assert np.array_equal(ours, lossless)
    else:
        assert np.array_equal(ours, bitmap_rgb(path))
    # lossy compressions change the values: the comparison above is not a tautology of
    # the writer's input (DWAA on floats and B44 on halves move them by 0.06 and 0.4 here)
    if (compression, dtype) in (("DWAA", np.float32), ("B44", np.float16)):
        assert np.abs(ours - rgb.astype(dtype).astype(np.float32)).max() > 1e-2


def test_2_first_level_of_a_mip_mapped_file(tmp_path):
    rgb = panorama(16, 32, seed=1)
    path = write(tmp_path / "mip.exr", {"RGB": rgb}, tiled=True, levels=True)
    assert np.array_equal(io.read_image(path), bitmap_rgb(path))
    assert np.array_equal(io.read_image(path), rgb)
    # and as a map: a 2:1 lat-long panorama
    assert io.read_map(path).texels.shape == (1, 16, 32, 3)


def test_2b_mip_mapped_wide_gamut_file_is_converted_once(tmp_path):
    rgb = panorama(16, 32, seed=4) + 1.0  # inside Rec. 709's gamut after the conversion
    p3 = (0.680, 0.320, 0.265, 0.690, 0.150, 0.060, 0.3127, 0.3290)
    path = write(tmp_path / "mip_p3.exr", {"RGB": rgb}, tiled=True, levels=True, chromaticities=p3)
    ours, header = io.read_image_and_header(path)
    assert np.array_equal(ours, bitmap_rgb(path))
    assert np.abs(ours - rgb).max() > 0.1  # converted (by Bitmap), not the raw numbers
    assert "chromaticities" not in header and header["mi_envmap_converted_from"].startswith("chromaticities 0.68 0.32")


# 3. windows, pixel types, channel sets, line order ---------------------------------------
def test_3_data_window_not_display_window(tmp_path):
    rgb = panorama()
    path = write(tmp_path / "window.exr", {"RGB": rgb},
                 dataWindow=(np.array([2, 1], np.int32), np.array([25, 12], np.int32)),
                 displayWindow=(np.array([0, 0], np.int32), np.array([29, 15], np.int32)))
    ours = io.read_image(path)
    assert ours.shape == (12, 24, 3) and np.array_equal(ours, bitmap_rgb(path))


@pytest.mark.parametrize("case", ["uint", "mixed", "rgba", "decreasing_y", "y"])
def test_3b_channel_types_and_sets(tmp_path, case):
    rgb = panorama()
    header = {}
    if case == "uint":
        channels = {c: np.round(rgb[..., i] * 100).astype(np.uint32) for i, c in enumerate("RGB")}
    elif case == "mixed":
        channels = {"R": rgb[..., 0].astype(np.float16), "G": rgb[..., 1], "B": rgb[..., 2]}
    elif case == "rgba":
        channels = {"RGBA": np.concatenate([rgb, np.full((*rgb.shape[:2], 1), 0.5, np.float32)], axis=-1)}
    elif case == "decreasing_y":
        channels, header = {"RGB": rgb}, {"lineOrder": OpenEXR.DECREASING_Y}
    else:
        channels = {"Y": rgb[..., 0]}
    path = write(tmp_path / f"{case}.exr", channels, **header)
    assert np.array_equal(io.read_image(path), bitmap_rgb(path))


# 4. broken files ------------------------------------------------------------------------
@pytest.mark.parametrize("tiled", [False, True], ids=["scanline", "tiled"])
def test_4_truncated_file_is_one_line(tmp_path, tiled):
    path = write(tmp_path / "cut.exr", {"RGB": panorama(64, 128)}, "PIZ", tiled)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError) as e:
        io.read_image(path)
    message = str(e.value)
    assert message.startswith(f"{path}: cannot read EXR file") and "\n" not in message


# 5. negative texels: one warning per file, at the caller's line ---------------------------
def negative_panorama(tmp_path, count=300) -> tuple:
    rgb = panorama(16, 32, seed=2)
    flat = rgb.reshape(-1, 3)
    where = np.random.default_rng(3).choice(len(flat), count, replace=False)
    flat[where, 1] = -0.003
    return write(tmp_path / "ringing.exr", {"RGB": rgb}), count


def caught(action):
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        result = action()
    return result, [w for w in seen if issubclass(w.category, InputWarning)]


def test_5_negative_texels_warn_once_at_the_callers_line(tmp_path):
    path, count = negative_panorama(tmp_path)
    m, seen = caught(lambda: io.read_map(path))
    assert m.texels.min() == 0.0
    assert len(seen) == 1
    assert str(seen[0].message).startswith(f"{path}: {count} texel(s) had negative values (the lowest -0.003)")
    assert seen[0].filename == __file__  # this line, not the package's


@pytest.mark.parametrize("plugin", ["latlong_envmap", "paraboloid_envmap"])
def test_5b_one_warning_through_a_plugin(tmp_path, plugin):
    # paraboloid_envmap: a 2:1 file without our header is a lat-long panorama to the
    # inference and a side-by-side dual paraboloid to the plugin (it used to be read twice)
    register()
    path, count = negative_panorama(tmp_path)
    em, seen = caught(lambda: mi.load_dict({"type": plugin, "filename": str(path)}))
    assert len(seen) == 1, [str(w.message) for w in seen]
    assert f"{path}: {count} texel(s)" in str(seen[0].message)
    assert seen[0].filename == __file__
    assert float(np.array(mi.traverse(em)["data"]).min()) == 0.0
    del em
    gc.collect()


def test_5c_the_command_line_prints_it_as_one_line(tmp_path, capsys):
    from mi_envmap.cli import main

    path, count = negative_panorama(tmp_path)
    assert main(["convert", str(path), str(tmp_path / "cube.exr"), "--to", "cube", "--res", "4"]) == 0
    assert capsys.readouterr().err.strip().splitlines() == [
        f"mi-envmap: warning: {path}: {count} texel(s) had negative values (the lowest -0.003), clamped to 0"]
