"""Swapping Mitsuba's ``envmap`` for ours: what a Python user meets.

1. errors raised through Mitsuba are RuntimeErrors, as ``envmap``'s own, with our one
   clear line: at construction (Mitsuba's parser, and our loaders) and from
   ``params.update()``; the CLI still prints one line and exits 2;
2. a ``bitmap`` (mi.Bitmap) on every map plugin, as ``envmap`` has: 8-bit sRGB grey,
   half RGBA and float RGB bitmaps, a bitmap Mitsuba read from a wide-gamut EXR and
   bitmaps of upstream's sizes (100 x 10, 8 x 16) give
   ``latlong_envmap`` the radiance ``envmap`` has from the same bitmap; a cube cross as
   a bitmap is the same map as the file (emitter, ``cubemap_texture``, ``reflectmap``); a bitmap of one of our files keeps its header
   (metadata); bad values and conflicting parameters are refused in one line.
"""

from __future__ import annotations


import drjit as dr
import mitsuba as mi
import numpy as np
import OpenEXR
import pytest

from mi_envmap import io
from mi_envmap.cli import main
from mi_envmap.errors import InputError, MiEnvmapError, SetupError
from mi_envmap.mitsuba.scene import load_dict


pytestmark = pytest.mark.usefixtures("registered")


# 1. errors as Mitsuba's -------------------------------------------------------------------
def test_1_our_errors_are_runtime_errors():
    for cls in (MiEnvmapError, InputError, SetupError):
        assert issubclass(cls, RuntimeError)
    assert issubclass(InputError, ValueError)  # as before, for callers that catch it so


def test_1b_construction_through_mitsuba_and_our_loader():
    props = {"type": "latlong_envmap", "filename": "/nonexistent/sky.exr"}
    message = "latlong_envmap: parameter 'filename': /nonexistent/sky.exr: no such file"
    with pytest.raises(RuntimeError) as e:
        mi.load_dict(props)  # Mitsuba's parser: its RuntimeError, our line inside
    assert message in str(e.value)
    with pytest.raises(RuntimeError) as e:
        load_dict(props)  # ours: the InputError itself, a RuntimeError too
    assert isinstance(e.value, InputError) and str(e.value) == message


def test_1c_params_update_raises_a_runtime_error_and_keeps_the_map():
    em = mi.load_dict({"type": "cube_envmap", "source": "builtin:test", "resolution": 4})
    params = mi.traverse(em)
    before = np.array(params["data"])
    params["data"] = mi.TensorXf(np.full((6, 4, 4, 3), np.nan, dtype=np.float32))
    with pytest.raises(RuntimeError, match=r"cube_envmap: parameter 'data' holds 96 NaN or infinite texel\(s\)"):
        params.update()
    si = dr.zeros(mi.SurfaceInteraction3f, 1)
    si.wi = mi.Vector3f(0, 0, -1)
    assert np.all(np.isfinite(np.array(em.eval(si))))
    assert before.shape == (6, 4, 4, 3)
    # negative control: Mitsuba's own envmap raises the same class from update()
    stock = mi.load_dict({"type": "envmap", "bitmap": mi.Bitmap(np.ones((4, 8, 3), np.float32))})
    stock_params = mi.traverse(stock)
    stock_params["data"] = mi.TensorXf(np.ones((4, 8, 2), np.float32))
    with pytest.raises(RuntimeError, match="expected 3"):
        stock_params.update()
    del em, stock


def test_1d_cli_still_prints_one_line_with_status_2(tmp_path, capsys):
    scene = tmp_path / "scene.xml"
    scene.write_text('<scene version="3.0.0"><emitter type="latlong_envmap">'
                     '<string name="filename" value="missing.exr"/></emitter></scene>')
    status = main(["render", str(scene), "--spp", "1", "-o", str(tmp_path / "out.exr")])
    err = capsys.readouterr().err
    assert status == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "latlong_envmap: parameter 'filename'" in lines[0] and "no such file" in lines[0]


# 2. the bitmap parameter ------------------------------------------------------------------
def directions(n=4000, seed=0) -> mi.Vector3f:
    d = np.random.default_rng(seed).normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return mi.Vector3f(*(d[:, i].astype(np.float32) for i in range(3)))


def radiance(em, d) -> np.ndarray:
    si = dr.zeros(mi.SurfaceInteraction3f, dr.width(d))
    si.wi = -d
    return np.array(em.eval(si)).T


def bitmaps(tmp_path):
    rng = np.random.default_rng(5)
    grey8 = mi.Bitmap(rng.integers(0, 256, (16, 32, 1), dtype=np.uint8))  # 8-bit sRGB, Y
    rgba = np.concatenate([rng.uniform(0, 3, (16, 32, 3)), np.full((16, 32, 1), 0.5)], axis=-1)
    half_rgba = mi.Bitmap(rgba.astype(np.float16), pixel_format=mi.Bitmap.PixelFormat.RGBA)
    float_rgb = mi.Bitmap(rng.uniform(0, 3, (16, 32, 3)).astype(np.float32))
    wide = tmp_path / "p3.exr"
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage,
              "chromaticities": (0.680, 0.320, 0.265, 0.690, 0.150, 0.060, 0.3127, 0.3290)}
    # colours inside Rec. 709's gamut (envmap keeps the negative texels of colours
    # outside it, which we clamp)
    with OpenEXR.File(header, {"RGB": rng.uniform(1, 3, (16, 32, 3)).astype(np.float32)}) as f:
        f.write(str(wide))
    # any W x H, as envmap takes it (upstream's test sizes)
    wide_and_flat = mi.Bitmap(rng.uniform(0, 3, (10, 100, 3)).astype(np.float32))
    tall = mi.Bitmap(rng.uniform(0, 3, (16, 8, 3)).astype(np.float32))
    return {"grey8": grey8, "half_rgba": half_rgba, "float_rgb": float_rgb, "display_p3": mi.Bitmap(str(wide)),
            "100x10": wide_and_flat, "8x16": tall}


def test_2_bitmap_renders_as_envmap_with_the_same_bitmap(tmp_path):
    d = directions()
    for name, bitmap in bitmaps(tmp_path).items():
        ours = radiance(mi.load_dict({"type": "latlong_envmap", "bitmap": bitmap}), d)
        stock = radiance(mi.load_dict({"type": "envmap", "bitmap": bitmap}), d)
        # float32 bilinear weights: seen up to 7e-6 of the largest value (100 x 10)
        assert np.abs(ours - stock).max() < 1e-5 * stock.max(), name
    # negative control: the same pixels taken without Mitsuba's conversion (8-bit values
    # as they are, not sRGB-decoded) are another map
    raw = np.array(bitmaps(tmp_path)["grey8"], dtype=np.float32).reshape(16, 32, 1) / 255.0
    plain = mi.load_dict({"type": "latlong_envmap", "bitmap": mi.Bitmap(np.repeat(raw, 3, axis=-1))})
    grey8 = mi.load_dict({"type": "envmap", "bitmap": bitmaps(tmp_path)["grey8"]})
    assert not np.allclose(radiance(plain, d), radiance(grey8, d), rtol=1e-2)


def test_2b_bitmap_of_a_cross_is_the_map_of_its_file(tmp_path):
    texels = np.random.default_rng(6).uniform(0, 2, (6, 4, 4, 3)).astype(np.float32)
    cross = io.pack_layout("cube", "cross-h", texels)[0]
    path = tmp_path / "cross.exr"
    io.write_image(path, cross)
    from_file = np.array(mi.traverse(mi.load_dict({"type": "cube_envmap", "filename": str(path)}))["data"])
    from_bitmap = np.array(mi.traverse(mi.load_dict({"type": "cube_envmap", "bitmap": mi.Bitmap(cross)}))["data"])
    assert np.array_equal(from_bitmap, from_file) and np.array_equal(from_bitmap, texels)
    # every map plugin takes it: the cube-map texture and the reflection-map BSDF too
    texture = load_dict({"type": "cubemap_texture", "bitmap": mi.Bitmap(cross)})
    assert np.array_equal(np.array(mi.traverse(texture)["data"]), texels)
    bsdf = load_dict({"type": "reflectmap", "parameterization": "cube", "bitmap": mi.Bitmap(cross)})
    assert np.array_equal(bsdf.env.texels, texels)
    strip = io.pack_layout("cube", "strip", texels)[0]
    as_strip = mi.load_dict({"type": "cube_envmap", "bitmap": mi.Bitmap(strip), "layout": "strip"})
    assert np.array_equal(np.array(mi.traverse(as_strip)["data"]), texels)


def test_2c_bitmap_of_our_file_keeps_its_header(tmp_path):
    path = tmp_path / "ea.exr"
    io.write_map(path, "equiarea", np.ones((1, 8, 8, 3), np.float32))
    bitmap = mi.Bitmap(str(path))
    assert np.array(mi.traverse(mi.load_dict({"type": "equiarea_envmap", "bitmap": bitmap}))["data"]).shape == (1, 8, 8, 3)
    with pytest.raises(InputError) as e:
        load_dict({"type": "octahedral_envmap", "bitmap": bitmap})
    assert str(e.value) == ("octahedral_envmap: parameter 'bitmap': <bitmap 8 x 8> holds a equiarea map "
                            "(layout square), not a octahedral map; use equiarea_envmap")


@pytest.mark.parametrize("props,message", [
    ({"bitmap": "sky.exr"}, "latlong_envmap: parameter 'bitmap' must be a mi.Bitmap, got str"),
    ({"bitmap": mi.Bitmap(np.ones((4, 8, 3), np.float32)), "filename": "sky.exr"},
     "latlong_envmap: give either 'filename' or 'bitmap', not both"),
    ({"bitmap": mi.Bitmap(np.ones((4, 8, 3), np.float32)), "resolution": 4},
     "latlong_envmap: parameter 'resolution' applies to 'source' only; a 'bitmap' keeps its own resolution"),
    ({"type": "cube_envmap", "bitmap": mi.Bitmap(np.ones((5, 8, 3), np.float32))},
     "cube_envmap: parameter 'bitmap': <bitmap 8 x 5>: a 8 x 5 image fits no layout of cube"),
])
def test_2d_bad_bitmaps_are_one_line(props, message):
    with pytest.raises(InputError) as e:
        load_dict({"type": "latlong_envmap", **props})
    assert str(e.value).startswith(message) and "\n" not in str(e.value)
