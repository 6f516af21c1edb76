"""EXR chromaticities are read as mi.Bitmap reads them.

1. files written with Rec. 709, Display P3, Adobe RGB, ACES AP0 and AP1 chromaticities
   (float and half) give the texels of mi.Bitmap within 1e-3 relative, the conversion
   recorded in the header; the raw values (and, for ACES, a Bradford adaptation) would
   not;
2. no attribute, or a Y-only file: no conversion, as Bitmap;
3. malformed or degenerate chromaticities: one clear InputError;
4. ``latlong_envmap`` of a wide-gamut panorama renders as Mitsuba's ``envmap`` of it.
"""

from __future__ import annotations

import gc

import drjit as dr
import mitsuba as mi
import numpy as np
import OpenEXR
import pytest

from mi_envmap.io import colorspace
from mi_envmap import io
from mi_envmap.errors import InputError
from mi_envmap.mitsuba.registry import register
from mi_envmap.mitsuba.scene import load_dict

#: red x, y, green x, y, blue x, y, white x, y
CHROMATICITIES = {
    "rec709": colorspace.REC709_CHROMATICITIES,
    "display_p3": (0.680, 0.320, 0.265, 0.690, 0.150, 0.060, 0.3127, 0.3290),
    "adobe_rgb": (0.640, 0.330, 0.210, 0.710, 0.150, 0.060, 0.3127, 0.3290),
    "aces_ap0": (0.7347, 0.2653, 0.0, 1.0, 0.0001, -0.0770, 0.32168, 0.33767),
    "aces_ap1": (0.713, 0.293, 0.165, 0.830, 0.128, 0.044, 0.32168, 0.33767),
}


def write_exr(path, rgb, chromaticities=None, dtype=np.float32, channels="RGB"):
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    if chromaticities is not None:
        header["chromaticities"] = tuple(float(c) for c in chromaticities)
    data = {"RGB": rgb.astype(dtype)} if channels == "RGB" else {"Y": rgb[..., 0].astype(dtype)}
    with OpenEXR.File(header, data) as f:
        f.write(str(path))
    return str(path)


def texels(seed=0, shape=(8, 16)):
    return np.random.default_rng(seed).uniform(0.0, 3.0, size=(*shape, 3)).astype(np.float32)


def bitmap_texels(path):
    return np.array(mi.Bitmap(path).convert(mi.Bitmap.PixelFormat.RGB, mi.Struct.Type.Float32, False))


def per_texel_error(a, b):
    """|a - b| over each texel's largest channel of b (converted values may be ~0 or < 0)."""
    return float((np.abs(a - b).max(axis=-1) / np.abs(b).max(axis=-1)).max())


# 1. as mi.Bitmap ---------------------------------------------------------------------------
@pytest.mark.parametrize("dtype", [np.float32, np.float16], ids=["float", "half"])
@pytest.mark.parametrize("name", list(CHROMATICITIES))
def test_1_texels_equal_mitsubas_bitmap(name, dtype, tmp_path):
    raw = texels()
    path = write_exr(tmp_path / f"{name}.exr", raw, CHROMATICITIES[name], dtype)
    ours, header = io.read_image_and_header(path)
    theirs = bitmap_texels(path)
    assert per_texel_error(ours, theirs) < 1e-3
    stored = raw.astype(dtype).astype(np.float32)
    if name == "rec709":
        assert np.array_equal(ours, stored) and colorspace.HEADER_CONVERTED_FROM not in header
        return
    assert header[colorspace.HEADER_CONVERTED_FROM].startswith("chromaticities 0.")
    assert "chromaticities" not in header
    # negative control: the raw numbers are not what Mitsuba sees
    assert per_texel_error(stored, theirs) > 0.05


def test_1b_no_chromatic_adaptation_where_the_whites_differ(tmp_path):
    """ACES (white D60): Bitmap maps RGB through XYZ without adapting the white; a
    Bradford adaptation to D65 is off by up to 9 % of a texel's largest channel."""
    import colour
    raw = texels(1)
    path = write_exr(tmp_path / "aces.exr", raw, CHROMATICITIES["aces_ap0"])
    c = np.array(CHROMATICITIES["aces_ap0"])
    target = np.array(colorspace.REC709_CHROMATICITIES)
    adapted = colour.RGB_to_RGB(raw, colour.RGB_Colourspace("file", c[:6].reshape(3, 2), c[6:]),
                                colour.RGB_Colourspace("709", target[:6].reshape(3, 2), target[6:]),
                                chromatic_adaptation_transform="Bradford")
    theirs = bitmap_texels(path)
    assert per_texel_error(io.read_image(path), theirs) < 1e-3
    assert per_texel_error(adapted.astype(np.float32), theirs) > 0.05


# 2. nothing to convert ----------------------------------------------------------------------
def test_2_no_attribute_and_luminance_files_are_read_as_they_are(tmp_path):
    raw = texels(2)
    plain = write_exr(tmp_path / "plain.exr", raw)
    assert np.array_equal(io.read_image(plain), raw) and np.array_equal(bitmap_texels(plain), raw)
    grey = write_exr(tmp_path / "grey.exr", raw, CHROMATICITIES["display_p3"], channels="Y")
    ours = io.read_image(grey)
    assert np.array_equal(ours, np.repeat(raw[..., :1], 3, axis=-1))
    assert np.allclose(ours, bitmap_texels(grey), rtol=1e-6)


# 3. bad attributes -----------------------------------------------------------------------------
def test_3_malformed_or_degenerate_chromaticities_are_one_clear_error(tmp_path):
    with pytest.raises(InputError, match="must hold 8 finite numbers"):
        colorspace.exr_to_rec709(texels(), {"chromaticities": (0.6, 0.3)}, False, "f.exr")
    collinear = (0.2, 0.2, 0.4, 0.4, 0.6, 0.6, 0.3127, 0.329)
    path = write_exr(tmp_path / "bad.exr", texels(), collinear)
    with pytest.raises(InputError, match=r"bad\.exr: the EXR chromaticities .* are degenerate"):
        io.read_image(path)


# 4. renders as Mitsuba's envmap -----------------------------------------------------------------
def sky_scene(env, spp, seed):
    scene = load_dict({
        "type": "scene", "integrator": {"type": "path", "max_depth": 3},
        "sensor": {"type": "perspective", "fov": 60,
                   "to_world": mi.ScalarTransform4f().look_at([2, 1, 2], [0, 0.3, 0], [0, 1, 0]),
                   "film": {"type": "hdrfilm", "width": 24, "height": 24, "rfilter": {"type": "box"}},
                   "sampler": {"type": "independent", "sample_count": spp}},
        "ball": {"type": "sphere", "center": [0, 0.3, 0], "radius": 0.3, "bsdf": {"type": "diffuse"}},
        "env": env})
    img = np.array(mi.render(scene, seed=seed), dtype=np.float64)[..., :3]
    del scene
    gc.collect()
    return img


def test_4_latlong_envmap_of_a_wide_gamut_file_renders_as_envmap(tmp_path):
    register()
    # a panorama whose Rec. 709 values are all positive, stored in Display P3 primaries
    rows = 16
    v, u = np.meshgrid(np.linspace(0, 1, rows), np.linspace(0, 1, 2 * rows), indexing="ij")
    rec709 = np.stack([1.0 + 0.8 * np.sin(6 * u), 1.0 + 0.5 * v, 0.6 + 0.5 * np.cos(3 * u + v)], -1)
    matrix = colorspace.conversion_matrix(CHROMATICITIES["display_p3"])
    stored = (rec709 @ np.linalg.inv(matrix).T).astype(np.float32)
    path = write_exr(tmp_path / "p3_sky.exr", stored, CHROMATICITIES["display_p3"])
    ours_spec = {"type": "latlong_envmap", "filename": path}
    theirs_spec = {"type": "envmap", "filename": path}
    ours, theirs = load_dict(ours_spec), mi.load_dict(theirs_spec)
    d = mi.warp.square_to_uniform_sphere(mi.Point2f(*np.random.default_rng(3).random((2, 20_000), dtype=np.float32)))
    si = dr.zeros(mi.SurfaceInteraction3f, 20_000)
    si.wi = -d
    a, b = np.array(ours.eval(si)), np.array(theirs.eval(si))
    assert np.allclose(a, b, rtol=1e-3, atol=1e-5)
    # negative control: the file's raw numbers, as the reader took them before
    raw = mi.load_dict({"type": "envmap", "bitmap": mi.Bitmap(stored)})
    assert not np.allclose(np.array(raw.eval(si)), b, rtol=0.05)
    power = [float(np.mean(x @ [0.212671, 0.715160, 0.072169])) for x in (a.T, b.T, np.array(raw.eval(si)).T)]
    del ours, theirs, raw
    gc.collect()
    assert power[0] == pytest.approx(power[1], rel=1e-4) and abs(power[2] / power[1] - 1) > 1e-3
    ref, ref2 = sky_scene(theirs_spec, 32, 1), sky_scene(theirs_spec, 32, 2)
    floor = np.sqrt(np.mean((ref - ref2) ** 2))
    assert np.sqrt(np.mean((sky_scene(ours_spec, 32, 1) - ref) ** 2)) < 0.5 * floor
