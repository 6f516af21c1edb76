"""mi_envmap.io: map files in every parameterization and layout, foreign files,
validation, atomic writes, Radiance HDR and sRGB decoding.

Numbered by what they prove:
 1. round trips: every parameterization x layout, EXR and PNG, header restored
 2. layout placement: crosses and strips put the GL faces where the table says
 3. foreign files: parameterization and layout inferred from the aspect ratio
 4. face-file sets: base name, one file, folder, py360convert/cmft names
 5. validation: each input mistake gives an InputError that names the file
 6. atomic writes: a failure mid-write leaves neither partial output nor temp files
 7. Radiance HDR: flat and RLE scanlines, orientations, same values as Mitsuba
 8. PNG/JPEG: sRGB decoding, 16-bit, grey
 9. EXR channels: Y only, mixed pixel types
"""

from __future__ import annotations

import os
import struct
import warnings
import zlib
from pathlib import Path

import numpy as np
import pytest

from mi_envmap import io
from mi_envmap.errors import InputError
from mi_envmap.io import images
from mi_envmap.param import PARAMETERIZATIONS, get

ALL_LAYOUTS = [(p, lay) for p in PARAMETERIZATIONS for lay in get(p).layout_names]


def texels_for(param: str, n: int = 4, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    shape = (*get(param).shape(n), 3)
    return (rng.random(shape) * 10.0).astype(np.float32)


def face_index_texels(param: str, n: int = 4) -> np.ndarray:
    """Texels whose value tells face, row and column: 1000 f + 10 r + c (+0.1 per channel)."""
    f, r, c = np.meshgrid(*(np.arange(k) for k in get(param).shape(n)), indexing="ij")
    base = (1000 * f + 10 * r + c).astype(np.float32)
    return np.stack([base, base + 0.1, base + 0.2], axis=-1).astype(np.float32)


def files_in(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


# ------------------------------------------------------------- 1. round trips
@pytest.mark.parametrize("param,layout", ALL_LAYOUTS)
def test_01_exr_round_trip_every_layout(tmp_path, param, layout):
    texels = texels_for(param)
    written = io.write_map(tmp_path / "env.exr", param, texels, layout)
    assert len(written) == (get(param).face_count if layout == "faces" else 1)
    m = io.read_map(tmp_path / "env.exr")  # no flags
    assert (m.param, m.layout) == (param, layout)
    np.testing.assert_array_equal(m.texels, texels)
    assert m.texels.dtype == np.float32
    assert m.header[io.HEADER_PARAMETERIZATION] == param
    assert m.header[io.HEADER_LAYOUT] == layout
    assert m.resolution == 4
    assert files_in(tmp_path) == sorted(p.name for p in written)  # no temp files left


@pytest.mark.parametrize("param,layout", [("cube", "cross-h"), ("latlong", "latlong"),
                                          ("paraboloid", "faces"), ("sphere", "disc")])
def test_01_png_round_trip_within_8bit(tmp_path, param, layout):
    texels = texels_for(param) / 10.0
    io.write_map(tmp_path / "env.png", param, texels, layout)
    m = io.read_map(tmp_path / "env.png")
    assert (m.param, m.layout) == (param, layout)
    expected = io.srgb_to_linear(np.round(io.linear_to_srgb(texels) * 255) / 255)
    np.testing.assert_allclose(m.texels, expected, rtol=1e-5, atol=1e-6)


def test_01_default_layout_and_alias(tmp_path):
    io.write_map(tmp_path / "c.exr", "cube", texels_for("cube"))
    assert io.read_map(tmp_path / "c.exr").layout == "cross-h"
    io.write_map(tmp_path / "s.exr", "sphere", texels_for("sphere"), "mirror-ball")
    m = io.read_map(tmp_path / "s.exr", layout="mirror-ball")
    assert m.layout == "disc" and m.header[io.HEADER_LAYOUT] == "disc"


def test_01_single_face_texels_may_omit_face_axis(tmp_path):
    t = texels_for("octahedral")
    io.write_map(tmp_path / "o.exr", "octahedral", t[0])
    np.testing.assert_array_equal(io.read_map(tmp_path / "o.exr").texels, t)


def test_01_faces_carry_face_attribute(tmp_path):
    paths = io.write_map(tmp_path / "env.exr", "cube", texels_for("cube"), "faces")
    assert [p.name for p in paths] == [f"env_{s}.exr" for s in get("cube").face_suffixes[0]]
    import OpenEXR

    labels = []
    for p in paths:
        with OpenEXR.File(str(p)) as f:
            labels.append(f.header()[io.HEADER_FACE])
    assert labels == ["+X", "-X", "+Y", "-Y", "+Z", "-Z"]


# ------------------------------------------------------------- 2. placement
def test_02_cross_h_places_gl_faces():
    n = 4
    t = face_index_texels("cube", n)
    (img,) = io.pack_layout("cube", "cross-h", t)
    assert img.shape == (3 * n, 4 * n, 3)
    cells = {(0, 1): 2, (1, 0): 1, (1, 1): 4, (1, 2): 0, (1, 3): 5, (2, 1): 3}
    for (r, c), face in cells.items():
        np.testing.assert_array_equal(img[r * n:(r + 1) * n, c * n:(c + 1) * n], t[face])
    for r in range(3):
        for c in range(4):
            if (r, c) not in cells:
                assert not img[r * n:(r + 1) * n, c * n:(c + 1) * n].any()


def test_02_cross_v_rotates_negz_by_180():
    n = 4
    t = face_index_texels("cube", n)
    (img,) = io.pack_layout("cube", "cross-v", t)
    assert img.shape == (4 * n, 3 * n, 3)
    for (r, c), face in {(0, 1): 2, (1, 0): 1, (1, 1): 4, (1, 2): 0, (2, 1): 3}.items():
        np.testing.assert_array_equal(img[r * n:(r + 1) * n, c * n:(c + 1) * n], t[face])
    negz = img[3 * n:, n:2 * n]
    # -Z's texel (row 0, col 0) sits at the bottom right of its cell
    np.testing.assert_array_equal(negz[-1, -1], t[5, 0, 0])
    np.testing.assert_array_equal(negz, t[5, ::-1, ::-1])


def test_02_strips_and_side_by_side():
    n = 3
    t = face_index_texels("cube", n)
    (h,) = io.pack_layout("cube", "strip", t)
    (v,) = io.pack_layout("cube", "strip-v", t)
    for f in range(6):
        np.testing.assert_array_equal(h[:, f * n:(f + 1) * n], t[f])
        np.testing.assert_array_equal(v[f * n:(f + 1) * n], t[f])
    p = face_index_texels("paraboloid", n)
    (s,) = io.pack_layout("paraboloid", "side-by-side", p)
    np.testing.assert_array_equal(s[:, :n], p[0])  # front on the left
    np.testing.assert_array_equal(s[:, n:], p[1])


@pytest.mark.parametrize("param,layout", ALL_LAYOUTS)
def test_02_unpack_inverts_pack(param, layout):
    t = face_index_texels(param, 5)
    np.testing.assert_array_equal(io.unpack_layout(param, layout,
                                                   io.pack_layout(param, layout, t)), t)


# ------------------------------------------------------------- 3. foreign files
@pytest.mark.parametrize("param,layout", [("latlong", "latlong"), ("cube", "cross-h"),
                                          ("cube", "cross-v"), ("cube", "strip"),
                                          ("cube", "strip-v")])
def test_03_foreign_exr_inferred_from_aspect(tmp_path, param, layout):
    t = texels_for(param, 6)
    (img,) = io.pack_layout(param, layout, t)
    io.write_image(tmp_path / "foreign.exr", img)  # no mi_envmap attributes
    m = io.read_map(tmp_path / "foreign.exr")
    assert io.HEADER_PARAMETERIZATION not in m.header
    assert (m.param, m.layout) == (param, layout)
    np.testing.assert_array_equal(m.texels, t)


def test_03_square_needs_param_and_then_loads(tmp_path):
    img = texels_for("sphere", 8)[0]
    io.write_image(tmp_path / "ball.exr", img)
    with pytest.raises(InputError) as e:
        io.read_map(tmp_path / "ball.exr")
    msg = str(e.value)
    assert "ball.exr" in msg and all(w in msg for w in ("sphere", "octahedral", "equiarea"))
    for param, layout in (("sphere", "disc"), ("octahedral", "square"), ("equiarea", "square")):
        m = io.read_map(tmp_path / "ball.exr", param=param)
        assert (m.param, m.layout) == (param, layout)
        np.testing.assert_array_equal(m.texels[0], img)
    assert io.read_map(tmp_path / "ball.exr", layout="mirror-ball").param == "sphere"


def test_03_two_to_one_is_latlong_unless_paraboloid(tmp_path):
    t = texels_for("paraboloid", 4)
    (img,) = io.pack_layout("paraboloid", "side-by-side", t)
    io.write_image(tmp_path / "wide.exr", img)
    assert io.read_map(tmp_path / "wide.exr").param == "latlong"
    m = io.read_map(tmp_path / "wide.exr", param="paraboloid")
    assert m.layout == "side-by-side"
    np.testing.assert_array_equal(m.texels, t)


# ------------------------------------------------------------- 4. face files
@pytest.mark.parametrize("how", ["base", "one-file", "folder", "explicit"])
def test_04_cube_faces_found_every_way(tmp_path, how):
    t = texels_for("cube")
    paths = io.write_map(tmp_path / "env.exr", "cube", t, "faces")
    arg = {"base": tmp_path / "env.exr", "one-file": paths[3], "folder": tmp_path,
           "explicit": tmp_path / "env.exr"}[how]
    m = io.read_map(arg, layout="faces" if how == "explicit" else None)
    assert (m.param, m.layout) == ("cube", "faces")
    assert list(m.files) == paths
    np.testing.assert_array_equal(m.texels, t)


def test_04_paraboloid_faces(tmp_path):
    t = texels_for("paraboloid")
    paths = io.write_map(tmp_path / "dp.exr", "paraboloid", t, "faces")
    assert [p.name for p in paths] == ["dp_front.exr", "dp_back.exr"]
    for arg in (tmp_path / "dp.exr", paths[1], tmp_path):
        m = io.read_map(arg)
        assert (m.param, m.layout) == ("paraboloid", "faces")
        np.testing.assert_array_equal(m.texels, t)


@pytest.mark.parametrize("pattern", ["{}.exr", "sky_{}.exr", "sky-{}.png"])
def test_04_py360convert_and_cmft_names(tmp_path, pattern):
    t = face_index_texels("cube", 4) / 6000.0
    for face, suffix in enumerate(("px", "nx", "py", "ny", "pz", "nz")):
        io.write_image(tmp_path / pattern.format(suffix), t[face])
    if pattern.endswith(".png"):  # 8-bit sRGB quantisation
        t = io.srgb_to_linear(np.round(io.linear_to_srgb(t) * 255) / 255).astype(np.float32)
    m = io.read_map(tmp_path)
    assert (m.param, m.layout) == ("cube", "faces")
    np.testing.assert_allclose(m.texels, t, rtol=1e-6)
    first = tmp_path / pattern.format("nz")
    np.testing.assert_allclose(io.read_map(first).texels, t, rtol=1e-6)


def test_04_incomplete_set_names_missing_files(tmp_path):
    paths = io.write_map(tmp_path / "env.exr", "cube", texels_for("cube"), "faces")
    paths[4].unlink()
    for arg in (tmp_path / "env.exr", paths[0], tmp_path):
        with pytest.raises(InputError) as e:
            io.read_map(arg, layout="faces")
        assert "posz" in str(e.value)


def test_04_faces_of_different_sizes(tmp_path):
    paths = io.write_map(tmp_path / "env.exr", "cube", texels_for("cube"), "faces")
    io.write_image(paths[2], np.ones((8, 8, 3), np.float32))
    with pytest.raises(InputError, match=r"env_posy\.exr.*8 x 8"):
        io.read_map(tmp_path / "env.exr")


def test_04_folder_with_two_sets_is_ambiguous(tmp_path):
    io.write_map(tmp_path / "a.exr", "cube", texels_for("cube"), "faces")
    io.write_map(tmp_path / "b.exr", "cube", texels_for("cube"), "faces")
    with pytest.raises(InputError, match="several sets"):
        io.read_map(tmp_path)


def test_04_lone_face_like_name_is_a_single_image(tmp_path):
    t = texels_for("latlong")
    io.write_map(tmp_path / "studio_back.exr", "latlong", t)
    np.testing.assert_array_equal(io.read_map(tmp_path / "studio_back.exr").texels, t)


# ------------------------------------------------------------- 5. validation
def test_05_missing_file(tmp_path):
    with pytest.raises(InputError, match=r"nothere\.exr.*no such file"):
        io.read_map(tmp_path / "nothere.exr")
    with pytest.raises(InputError, match=r"nothere\.hdr: no such file"):
        io.read_image(tmp_path / "nothere.hdr")


@pytest.mark.parametrize("name,content", [
    ("garbage.exr", b"this is not an image at all" * 4),
    ("fake.png", b"\x89PNG\r\n\x1a\n" + b"\x00" * 40),
    ("fake.jpg", b"\xff\xd8\xff\xe0" + b"\x13" * 40),
    ("fake.hdr", b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y 4 +X 8\n" + b"\x01" * 10),
    ("nores.hdr", b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\nnot a resolution\n"),
    ("xyze.hdr", b"#?RADIANCE\nFORMAT=32-bit_rle_xyze\n\n-Y 1 +X 1\n\x80\x80\x80\x80"),
])
def test_05_corrupt_files(tmp_path, name, content):
    (tmp_path / name).write_bytes(content)
    with pytest.raises(InputError) as e:
        io.read_map(tmp_path / name, param="latlong")
    assert name in str(e.value)


def test_05_truncated_exr(tmp_path):
    io.write_image(tmp_path / "full.exr", np.random.default_rng(1).random((64, 128, 3)))
    data = (tmp_path / "full.exr").read_bytes()
    (tmp_path / "cut.exr").write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError, match=r"cut\.exr"):
        io.read_image(tmp_path / "cut.exr")


def test_05_aspect_fitting_no_layout(tmp_path):
    io.write_image(tmp_path / "odd.exr", np.ones((7, 10, 3), np.float32))
    with pytest.raises(InputError, match=r"odd\.exr: a 10 x 7 image fits no layout"):
        io.read_map(tmp_path / "odd.exr")
    with pytest.raises(InputError, match=r"fits no layout of cube"):
        io.read_map(tmp_path / "odd.exr", param="cube")


def test_05_explicit_layout_that_does_not_fit(tmp_path):
    (img,) = io.pack_layout("cube", "cross-h", texels_for("cube"))
    io.write_image(tmp_path / "cross.exr", img)
    with pytest.raises(InputError) as e:
        io.read_map(tmp_path / "cross.exr", layout="strip")
    msg = str(e.value)
    assert "cross.exr" in msg and "'strip'" in msg and "6N x N" in msg and "16 x 12" in msg


def test_05_param_contradicting_header(tmp_path):
    io.write_map(tmp_path / "c.exr", "cube", texels_for("cube"))
    with pytest.raises(InputError) as e:
        io.read_map(tmp_path / "c.exr", param="latlong")
    assert "'cube'" in str(e.value) and "'latlong'" in str(e.value)
    with pytest.raises(InputError, match="cross-h.*cross-v"):
        io.read_map(tmp_path / "c.exr", layout="cross-v")


def test_05_unknown_names_and_wrong_layout_for_param(tmp_path):
    io.write_map(tmp_path / "c.exr", "cube", texels_for("cube"))
    with pytest.raises(InputError, match="unknown parameterization 'cubemap'"):
        io.read_map(tmp_path / "c.exr", param="cubemap")
    with pytest.raises(InputError, match="unknown layout 'cross'"):
        io.read_map(tmp_path / "c.exr", layout="cross")
    with pytest.raises(InputError, match="not a layout of sphere"):
        io.write_map(tmp_path / "s.exr", "sphere", texels_for("sphere"), "strip")


def test_05_nan_and_inf_rejected_with_count_and_first_position(tmp_path):
    n = 4
    t = texels_for("cube", n)
    t[2, 1, 3, 0] = np.nan   # face +Y
    t[4, 0, 0, 2] = np.inf   # face +Z
    (img,) = io.pack_layout("cube", "cross-h", t)
    io.write_image(tmp_path / "bad.exr", img)
    with pytest.raises(InputError) as e:
        io.read_map(tmp_path / "bad.exr")
    msg = str(e.value)
    assert "bad.exr" in msg and "2 texel(s)" in msg and "(face 2, row 1, col 3)" in msg
    with pytest.raises(InputError, match=r"\(face 2, row 1, col 3\)"):
        io.write_map(tmp_path / "out.exr", "cube", t)
    assert not (tmp_path / "out.exr").exists()


def test_05_negative_texels_clamped_with_warning(tmp_path):
    t = texels_for("latlong")
    t[0, 0, 0] = -1.0
    t[0, 2, 5, 1] = -0.5
    io.write_image(tmp_path / "neg.exr", t[0])
    with pytest.warns(UserWarning, match=r"neg\.exr: 2 texel\(s\) had negative values"):
        m = io.read_map(tmp_path / "neg.exr")
    assert m.texels.min() == 0.0
    assert m.texels[0, 2, 5, 1] == 0.0 and m.texels[0, 2, 5, 0] == t[0, 2, 5, 0]


def test_05_write_wrong_shape_or_extension(tmp_path):
    with pytest.raises(InputError, match=r"\(6, N, N, 3\)"):
        io.write_map(tmp_path / "c.exr", "cube", np.zeros((5, 4, 4, 3), np.float32))
    # a lat-long grid may have any aspect (as Mitsuba's envmap), but at least 2 columns
    with pytest.raises(InputError, match=r"\(1, H, W, 3\) \(H >= 3 rows, W >= 2 columns\)"):
        io.write_map(tmp_path / "l.exr", "latlong", np.zeros((1, 4, 1, 3), np.float32))
    with pytest.raises(InputError, match=r"\.tif"):
        io.write_map(tmp_path / "c.tif", "cube", texels_for("cube"))
    assert files_in(tmp_path) == []


# ------------------------------------------------------------- 6. atomicity
def _failing_exr_writer(fail_on: int):
    calls = {"n": 0}
    real = images._exr_writer

    def make(rgb, attributes):
        real_write = real(rgb, attributes)

        def write(tmp):
            calls["n"] += 1
            if calls["n"] == fail_on:
                tmp.write_bytes(b"\x76\x2f\x31\x01 half written")
                raise OSError("disk full (simulated)")
            real_write(tmp)

        return write

    return make


def test_06_failed_write_leaves_no_partial_file(tmp_path, monkeypatch):
    monkeypatch.setattr(images, "_exr_writer", _failing_exr_writer(1))
    with pytest.raises(OSError, match="simulated"):
        io.write_map(tmp_path / "env.exr", "latlong", texels_for("latlong"))
    assert files_in(tmp_path) == []


def test_06_failed_write_keeps_old_file(tmp_path, monkeypatch):
    old = texels_for("latlong", seed=1)
    io.write_map(tmp_path / "env.exr", "latlong", old)
    monkeypatch.setattr(images, "_exr_writer", _failing_exr_writer(1))
    with pytest.raises(OSError):
        io.write_map(tmp_path / "env.exr", "latlong", texels_for("latlong", seed=2))
    assert files_in(tmp_path) == ["env.exr"]
    np.testing.assert_array_equal(io.read_map(tmp_path / "env.exr").texels, old)


def test_06_multi_file_write_is_all_or_nothing(tmp_path, monkeypatch):
    monkeypatch.setattr(images, "_exr_writer", _failing_exr_writer(4))
    with pytest.raises(OSError):
        io.write_map(tmp_path / "env.exr", "cube", texels_for("cube"), "faces")
    assert files_in(tmp_path) == []


def test_06_png_failure_cleans_up(tmp_path, monkeypatch):
    from PIL import Image

    def broken_save(self, fp, *args, **kwargs):
        Path(fp).write_bytes(b"\x89PNG partial")
        raise KeyboardInterrupt  # even a BaseException leaves nothing behind

    monkeypatch.setattr(Image.Image, "save", broken_save)
    with pytest.raises(KeyboardInterrupt):
        io.write_image(tmp_path / "preview.png", np.ones((4, 4, 3)))
    assert files_in(tmp_path) == []


def test_06_write_creates_missing_folders_and_honours_umask(tmp_path):
    out = io.write_map(tmp_path / "a" / "b" / "env.exr", "cube", texels_for("cube"))
    assert out[0].is_file()
    mask = os.umask(0)
    os.umask(mask)
    assert out[0].stat().st_mode & 0o777 == 0o666 & ~mask


# ------------------------------------------------------------- 7. Radiance HDR
def _rle_channel(row: bytes) -> bytes:
    out, i, w = bytearray(), 0, len(row)
    while i < w:
        j = i
        while j < w and j - i < 127 and row[j] == row[i]:
            j += 1
        if j - i >= 3:
            out += bytes([128 + j - i, row[i]])
            i = j
            continue
        k = i
        while k < w and k - i < 128 and not (k + 2 < w and row[k] == row[k + 1] == row[k + 2]):
            k += 1
        out += bytes([k - i]) + row[i:k]
        i = k
    return bytes(out)


def _write_rgbe(path: Path, rgbe: np.ndarray, rle: bool, resolution: str | None = None,
                extra_header: bytes = b"") -> None:
    """Write uint8 (rows, cols, 4) RGBE data; rows are scanlines as stored."""
    h, w, _ = rgbe.shape
    res = resolution or f"-Y {h} +X {w}"
    out = bytearray(b"#?RADIANCE\n# made by test_io\n" + extra_header +
                    b"FORMAT=32-bit_rle_rgbe\n\n" + res.encode() + b"\n")
    for row in rgbe:
        if rle:
            out += bytes([2, 2, w >> 8, w & 255])
            for c in range(4):
                out += _rle_channel(row[:, c].tobytes())
        else:
            out += row.tobytes()
    path.write_bytes(bytes(out))


def _expected_rgb(rgbe: np.ndarray) -> np.ndarray:
    e = rgbe[..., 3].astype(np.float64)
    scale = np.where(e > 0, 2.0 ** (e - 136), 0.0)
    return (rgbe[..., :3] * scale[..., None]).astype(np.float32)


def _sample_rgbe(h: int = 5, w: int = 40) -> np.ndarray:
    rng = np.random.default_rng(7)
    rgbe = rng.integers(0, 256, (h, w, 4), dtype=np.uint8)
    rgbe[..., 3] = rng.integers(120, 140, (h, w))
    rgbe[1, 5:30] = (10, 20, 30, 130)         # long runs in every channel
    rgbe[2, :, 3] = 128                       # one channel constant
    rgbe[3, 7] = (0, 0, 0, 0)                 # black pixel
    return rgbe


@pytest.mark.parametrize("rle", [False, True], ids=["flat", "rle"])
def test_07_hdr_decodes_like_mitsuba(tmp_path, rle):
    rgbe = _sample_rgbe()
    _write_rgbe(tmp_path / "env.hdr", rgbe, rle, extra_header=b"EXPOSURE=1.0\n")
    if rle:
        assert (tmp_path / "env.hdr").stat().st_size < 5 * 40 * 4  # runs were used
    rgb = io.read_image(tmp_path / "env.hdr")
    assert rgb.shape == (5, 40, 3) and rgb.dtype == np.float32
    np.testing.assert_array_equal(rgb, _expected_rgb(rgbe))
    np.testing.assert_array_equal(rgb[1, 5], np.array([10, 20, 30]) / 64.0)
    import mitsuba as mi

    np.testing.assert_allclose(rgb, np.array(mi.Bitmap(str(tmp_path / "env.hdr"))), rtol=1e-6)


def test_07_hdr_orientations(tmp_path):
    rgbe = _sample_rgbe(4, 12)
    want = _expected_rgb(rgbe)
    cases = {"+Y 4 +X 12": want[::-1], "-Y 4 -X 12": want[:, ::-1],
             "+X 4 -Y 12": want.transpose(1, 0, 2)}
    for res, expected in cases.items():
        _write_rgbe(tmp_path / "o.hdr", rgbe, rle=True, resolution=res)
        np.testing.assert_array_equal(io.read_image(tmp_path / "o.hdr"), expected, err_msg=res)


def test_07_hdr_map_and_truncation(tmp_path):
    rgbe = np.broadcast_to(np.array([64, 32, 16, 129], np.uint8), (8, 16, 4)).copy()
    _write_rgbe(tmp_path / "sky.hdr", rgbe, rle=True)
    m = io.read_map(tmp_path / "sky.hdr")
    assert (m.param, m.layout, m.texels.shape) == ("latlong", "latlong", (1, 8, 16, 3))
    np.testing.assert_allclose(m.texels[0, 0, 0], [0.5, 0.25, 0.125])
    assert m.header["FORMAT"] == "32-bit_rle_rgbe"
    data = (tmp_path / "sky.hdr").read_bytes()
    (tmp_path / "cut.hdr").write_bytes(data[:-5])
    with pytest.raises(InputError, match=r"cut\.hdr.*truncated"):
        io.read_image(tmp_path / "cut.hdr")


# ------------------------------------------------------------- 8. PNG / JPEG
def test_08_png_8bit_srgb_decoding(tmp_path):
    from PIL import Image

    rgb8 = np.array([[[128, 0, 255], [10, 200, 64]]], np.uint8)
    Image.fromarray(rgb8, "RGB").save(tmp_path / "a.png")
    rgb = io.read_image(tmp_path / "a.png")
    assert rgb.dtype == np.float32 and rgb.shape == (1, 2, 3)
    assert rgb[0, 0, 0] == pytest.approx(0.2158605, abs=1e-6)
    assert rgb[0, 0, 1] == 0.0 and rgb[0, 0, 2] == pytest.approx(1.0)
    assert rgb[0, 1, 0] == pytest.approx((10 / 255) / 12.92, rel=1e-6)  # linear segment
    import colour

    np.testing.assert_allclose(rgb, colour.cctf_decoding(rgb8 / 255.0, "sRGB"), rtol=1e-5)


def test_08_png_16bit_grey_and_8bit_grey(tmp_path):
    from PIL import Image

    Image.fromarray(np.array([[32768, 65535]], np.uint16)).save(tmp_path / "g16.png")
    rgb = io.read_image(tmp_path / "g16.png")
    assert rgb.shape == (1, 2, 3)
    assert rgb[0, 0, 1] == pytest.approx(float(io.srgb_to_linear(32768 / 65535)), rel=1e-6)
    Image.fromarray(np.array([[128]], np.uint8), "L").save(tmp_path / "g8.png")
    np.testing.assert_allclose(io.read_image(tmp_path / "g8.png")[0, 0], [0.2158605] * 3,
                               atol=1e-6)


def test_08_png_16bit_colour_warns(tmp_path):
    a = np.array([[[0, 32896, 65535]]], dtype=">u2")
    raw = b"\x00" + a[0].tobytes()

    def chunk(kind, data):
        return (struct.pack(">I", len(data)) + kind + data
                + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF))

    (tmp_path / "c16.png").write_bytes(
        b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", 1, 1, 16, 2, 0, 0, 0))
        + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b""))
    with pytest.warns(UserWarning, match="16-bit colour PNG"):
        rgb = io.read_image(tmp_path / "c16.png")
    np.testing.assert_allclose(rgb[0, 0], [0.0, 0.2158605, 1.0], atol=1e-6)


def test_08_jpeg(tmp_path):
    from PIL import Image

    Image.fromarray(np.full((16, 32, 3), 128, np.uint8)).save(tmp_path / "p.jpg", quality=100)
    m = io.read_map(tmp_path / "p.jpg")
    assert m.param == "latlong" and m.texels.shape == (1, 16, 32, 3)
    np.testing.assert_allclose(m.texels, 0.2158605, atol=0.004)


def test_08_png_write_encodes_srgb_and_clips(tmp_path):
    from PIL import Image

    io.write_image(tmp_path / "w.png", np.array([[[0.2158605, 2.0, -1.0]]]))
    assert np.asarray(Image.open(tmp_path / "w.png")).tolist() == [[[128, 255, 0]]]


# ------------------------------------------------------------- 9. EXR channels
def test_09_exr_y_only_and_mixed_pixel_types(tmp_path):
    import OpenEXR

    hdr = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    y = np.arange(32, dtype=np.float16).reshape(4, 8)
    with OpenEXR.File(dict(hdr), {"Y": y}) as f:
        f.write(str(tmp_path / "y.exr"))
    rgb = io.read_image(tmp_path / "y.exr")
    assert rgb.dtype == np.float32
    np.testing.assert_array_equal(rgb, np.repeat(y.astype(np.float32)[..., None], 3, -1))

    g = np.full((4, 8), 0.25, np.float32)
    b = np.full((4, 8), 3, np.uint32)
    with OpenEXR.File(dict(hdr), {"R": y, "G": g, "B": b, "A": y}) as f:
        f.write(str(tmp_path / "m.exr"))
    rgb = io.read_image(tmp_path / "m.exr")
    np.testing.assert_array_equal(rgb[..., 0], y.astype(np.float32))
    assert (rgb[..., 1] == 0.25).all() and (rgb[..., 2] == 3.0).all()

    with OpenEXR.File(dict(hdr), {"Z": g}) as f:
        f.write(str(tmp_path / "z.exr"))
    with pytest.raises(InputError, match=r"z\.exr.*no R, G, B or Y.*Z"):
        io.read_image(tmp_path / "z.exr")


def test_09_check_texels_passes_clean_maps_silently():
    t = texels_for("cube")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        out = io.check_texels(t, "x")
    np.testing.assert_array_equal(out, t)
