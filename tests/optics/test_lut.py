"""What the direction look-up tables prove (mi_envmap.optics.lut, ``mi-envmap lut``).

1. the encodings round-trip, and a table never stores a negative texel;
2. the normalization cube map holds exact unit vectors at its texel centres (both
   filters return them there);
3. its angular error falls with resolution: about 1/N for nearest, about 1/N² (mean)
   for bilinear, and nearest is always the larger;
4. its length error is zero (float32) for nearest and measurably non-zero for bilinear,
   which returns vectors shorter than unit between texel centres, never longer;
5. 8-bit storage puts a floor under both errors (the hardware's normalization maps);
6. any function of direction tabulates in every parameterization, with the encoding
   its range needs, and its error falls with resolution;
7. tables round-trip through EXR files with their encoding;
8. a BSDF's directional albedo: a white diffuse BSDF tabulates to exactly 1; an
   anisotropic rough conductor's table agrees with direct Monte Carlo within its noise,
   depends on the azimuth, and the table of another BSDF does not agree (the check can fail);
9. bad input is refused with clear errors; ``mi-envmap lut`` prints its tables and JSON.
"""

from __future__ import annotations

import json

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

from mi_envmap.optics import lut
from mi_envmap.maps.sampling import uniform_directions
from mi_envmap.cli import main
from mi_envmap.maps.envmap import EnvMap
from mi_envmap.errors import InputError
from mi_envmap.param import PARAMETERIZATIONS
from mi_envmap.param.base import texel_points

COUNT = 1 << 15


@pytest.fixture(scope="module")
def table():
    """The normalization table's errors at N = 8 .. 64, nearest and bilinear."""
    rows = lut.normalization_error_table((8, 16, 32, 64), ("nearest", "bilinear"), COUNT)
    return {(r["resolution"], r["filter"]): r for r in rows}


# ----------------------------------------------------------------- 1 encoding
def test_1_encodings_round_trip_and_are_chosen_by_range():
    v = np.linspace(-1, 1, 11)
    assert np.allclose(lut.OFFSET.decode(lut.OFFSET.encode(v)), v)
    assert lut.OFFSET.encode(-1.0) == 0.0 and lut.OFFSET.encode(1.0) == 1.0
    assert lut.choose_encoding(np.array([0.0, 2.0])) == lut.IDENTITY
    assert lut.choose_encoding(np.array([-0.5, 1.0])) == lut.OFFSET
    wide = lut.choose_encoding(np.array([-3.0, 5.0]))
    assert wide.encode(-3.0) == pytest.approx(0.0) and wide.encode(5.0) == pytest.approx(1.0)
    assert lut.Encoding.parse(str(wide)) == wide
    with pytest.raises(InputError, match="scale bias"):
        lut.Encoding.parse("half")


def test_1b_tables_store_no_negative_texel():
    t = lut.tabulate(lambda d: 3.0 * d, "cube", 8)
    assert t.env.texels.min() >= 0.0
    assert t.encoding not in (lut.IDENTITY, lut.OFFSET)
    with pytest.raises(InputError, match=">= 0"):
        lut.DirectionLUT(EnvMap("cube", -np.ones((6, 2, 2, 3), np.float32)))


# ------------------------------------------------------- 2 texel centres exact
def test_2_normalization_map_is_exact_at_texel_centres():
    t = lut.normalization_cubemap(16)
    p = t.param
    face, uv = texel_points(p, 16, 1)
    d = p.map_to_direction(face, uv)
    exact = np.array(d, dtype=np.float64).T
    for f in ("nearest", "bilinear"):
        v = np.array(t.lookup(d, f), dtype=np.float64).T
        assert np.abs(np.linalg.norm(v, axis=1) - 1.0).max() < 1e-6
        assert np.abs(v - exact).max() < 1e-6
    values = t.values().reshape(-1, 3)
    assert np.abs(np.linalg.norm(values, axis=1) - 1.0).max() < 1e-6


# ------------------------------------------------------------ 3 angular error
def test_3_angular_error_falls_with_resolution(table):
    for f, lo, hi in (("nearest", 0.45, 0.55), ("bilinear", 0.15, 0.35)):
        means = [table[(n, f)]["angle_mean_deg"] for n in (8, 16, 32, 64)]
        ratios = np.array(means[1:]) / np.array(means[:-1])
        assert np.all((ratios > lo) & (ratios < hi)), (f, means)
        maxima = [table[(n, f)]["angle_max_deg"] for n in (8, 16, 32, 64)]
        assert np.all(np.diff(maxima) < 0), (f, maxima)
    # nearest: the worst case is half a texel diagonal at a face centre, atan(sqrt(2)/N),
    # which random directions approach from below
    for n in (8, 16, 32, 64):
        bound = np.degrees(np.arctan(np.sqrt(2) / n))
        assert 0.9 * bound < table[(n, "nearest")]["angle_max_deg"] <= 1.001 * bound


def test_3b_nearest_has_the_larger_angular_error(table):
    for n in (8, 16, 32, 64):
        near, bil = table[(n, "nearest")], table[(n, "bilinear")]
        assert near["angle_mean_deg"] > 5 * bil["angle_mean_deg"]
        assert near["angle_max_deg"] > bil["angle_max_deg"]


# ------------------------------------------------------------- 4 length error
def test_4_length_error_zero_for_nearest_nonzero_for_bilinear(table):
    for n in (8, 16, 32, 64):
        near, bil = table[(n, "nearest")], table[(n, "bilinear")]
        assert near["length_error_max"] < 1e-6, near           # float32 rounding only
        assert bil["length_error_max"] > 1e-4, bil             # measurable
        assert bil["length_error_mean"] > 100 * near["length_error_max"]
        assert bil["length_max"] <= 1.0 + 1e-6                 # shorter, never longer
        assert bil["length_min"] < 1.0 - 1e-4
    # and it falls as 1/N² (the chord of a texel)
    errs = [table[(n, "bilinear")]["length_error_mean"] for n in (8, 16, 32, 64)]
    assert np.all(np.array(errs[1:]) / np.array(errs[:-1]) < 0.3), errs


def test_4b_mipmap_shortens_more():
    t = lut.normalization_cubemap(32)
    bil = lut.measure_normalization(t, "bilinear", COUNT)
    mip = lut.measure_normalization(t, "mipmap", COUNT, mip_texels=2.0)
    assert mip["mip_lod"] == 1.0
    assert mip["length_error_mean"] > 2 * bil["length_error_mean"]


# ------------------------------------------------------------------- 5 8 bit
def test_5_eight_bit_storage_puts_a_floor_under_the_errors():
    t8 = lut.normalization_cubemap(256, bits=8)
    levels = t8.env.texels * 255.0
    assert np.allclose(levels, np.round(levels), atol=1e-3)
    near = lut.measure_normalization(t8, "nearest", COUNT)
    assert 1e-3 < near["length_error_max"] < np.sqrt(3) / 255 + 1e-6
    bil = lut.measure_normalization(t8, "bilinear", COUNT)
    f32 = lut.measure_normalization(lut.normalization_cubemap(256), "bilinear", COUNT)
    assert bil["angle_mean_deg"] > 10 * f32["angle_mean_deg"]


# ------------------------------------------------------- 6 any function, any map
def _signed(d):
    return mi.Vector3f(d.x * d.x, d.y, dr.sin(2.0 * d.z))


@pytest.mark.parametrize("name", list(PARAMETERIZATIONS))
def test_6_any_function_in_every_parameterization(name):
    dirs = uniform_directions(4096, seed=3).astype(np.float32)
    if name in ("sphere", "paraboloid"):  # keep away from their singular rim / rims
        dirs = dirs[np.abs(dirs[:, 2]) > 0.2] if name == "paraboloid" else dirs[dirs[:, 2] > -0.8]
    d = mi.Vector3f(dirs.T)
    exact = np.array(_signed(d), dtype=np.float64).T
    errors = []
    for n in (16, 64):
        t = lut.tabulate(_signed, name, n)
        assert t.encoding == lut.OFFSET and t.kind == "vector"
        errors.append(np.abs(np.array(t.lookup(d, "bilinear"), dtype=np.float64).T - exact).mean())
    assert errors[1] < 0.5 * errors[0], errors
    assert errors[1] < 0.01, errors


def test_6b_colour_functions_and_area_samples():
    fn = lambda d: mi.Color3f(0.5 + 0.5 * d.x, 1.0, 0.0)  # noqa: E731
    point, area = lut.tabulate(fn, "cube", 8), lut.tabulate(fn, "cube", 8, samples=4)
    assert point.kind == area.kind == "colour" and area.encoding == lut.IDENTITY
    face, uv = texel_points(point.param, 8, 1)
    d = point.param.map_to_direction(face, uv)
    exact = 0.5 + 0.5 * np.array(d.x, dtype=np.float64)
    v = point.lookup(d, "nearest")
    assert isinstance(v, mi.Color3f)
    assert np.abs(np.array(v.x) - exact).max() < 1e-6        # point samples: exact
    w = area.lookup(d, "nearest")
    assert np.abs(np.array(w.y) - 1.0).max() < 1e-6           # the mean of a constant
    gap = np.abs(np.array(w.x) - exact)                       # the mean of a linear function:
    assert 1e-4 < gap.max() < 0.02                            # near the centre's value, not it


# ------------------------------------------------------------------- 7 files
def test_7_save_and_load_round_trip(tmp_path):
    t = lut.tabulate(_signed, "octahedral", 16, bits=10)
    path = t.save(tmp_path / "table.exr")
    back = lut.DirectionLUT.load(path)
    assert back.encoding == t.encoding and back.kind == t.kind and back.bits == 10
    d = mi.Vector3f(uniform_directions(512).astype(np.float32).T)
    assert np.array_equal(np.array(back.lookup(d)), np.array(t.lookup(d)))
    with pytest.raises(InputError, match=".exr"):
        t.save(tmp_path / "table.png")
    with pytest.raises(InputError, match="faces"):
        lut.normalization_cubemap(4).save(tmp_path / "cube.exr", layout="faces")


# ------------------------------------------------------------------ 8 albedo
ANISO = lut.ALBEDO_BSDFS["roughconductor Au, GGX alpha_u 0.05, alpha_v 0.5"]


def test_8_white_diffuse_albedo_is_one():
    t = lut.albedo_lut({"type": "diffuse", "reflectance": {"type": "rgb", "value": 1.0}},
                       resolution=4, spp=16)
    assert np.abs(t.values() - 1.0).max() < 1e-5


def test_8b_albedo_table_agrees_with_direct_evaluation():
    bsdf = mi.load_dict(ANISO)
    t = lut.albedo_lut(bsdf, resolution=16, spp=512)
    m = lut.measure_albedo_lut(t, bsdf, count=128, spp=4096)
    assert m["abs_error_mean"] < 0.01, m
    assert m["abs_error_max"] < 0.06, m
    assert m["albedo_max"] - m["albedo_min"] > 0.3, m
    # the albedo depends on the azimuth: the table must be 2-D
    theta = np.radians(75.0)
    d = mi.Vector3f([np.sin(theta), 0.0], [0.0, np.sin(theta)], [np.cos(theta)] * 2)
    a = np.array(t.lookup(d), dtype=np.float64)
    assert np.abs(a[:, 0] - a[:, 1]).max() > 0.05, a
    # negative control: an isotropic BSDF's table does not pass for the anisotropic one
    other = lut.albedo_lut({**ANISO, "alpha_u": 0.3, "alpha_v": 0.3}, resolution=16, spp=512)
    wrong = lut.measure_albedo_lut(other, bsdf, count=128, spp=4096)
    assert wrong["abs_error_mean"] > 3 * m["abs_error_mean"], (wrong, m)


# ------------------------------------------------------------------ 9 errors
@pytest.mark.parametrize("kwargs, message", [
    (dict(resolution=1), "resolution"),
    (dict(samples=0), "samples"),
    (dict(bits=0), "bits"),
    (dict(encoding="log"), "unknown encoding"),
])
def test_9_bad_input(kwargs, message):
    with pytest.raises(InputError, match=message):
        lut.tabulate(_signed, **{"param": "cube", "resolution": 8, **kwargs})


def test_9b_encodings_that_do_not_fit_are_refused():
    with pytest.raises(InputError, match="below 0"):
        lut.tabulate(_signed, "cube", 8, encoding="none")
    with pytest.raises(InputError, match="8-bit storage"):
        lut.tabulate(lambda d: 3.0 * d + 3.0, "cube", 8, encoding="none", bits=8)
    with pytest.raises(InputError, match="filter"):
        lut.measure_normalization(lut.normalization_cubemap(4), "cubic", 16)
    with pytest.raises(InputError, match="unknown parameterization"):
        lut.tabulate(_signed, "dodecahedron", 8)


def test_9c_the_command_prints_json_and_tables(capsys):
    assert main(["lut", "--res", "8", "16", "--count", "4096", "--albedo-res", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert len(doc["normalization"]) == 6 and doc["albedo"] == []
    assert main(["lut", "--res", "8", "--count", "4096", "--albedo-res", "4"]) == 0
    out = capsys.readouterr().out
    assert "Normalization cube map" in out and "Directional albedo tables" in out
    assert main(["lut", "--res", "1", "--albedo-res"]) == 2
    assert "resolution" in capsys.readouterr().err
