"""What keeps the kernels memory-safe, and the debug mode that checks it.

1. Every index is in range by construction (``mi_envmap.kernels``), and a vector that
   names no direction (zero, NaN, infinite) or a coordinate that names no texel gets a
   defined result, with no Dr.Jit report under its checks: EnvMap lookups (every
   parameterization and filter) 0, the emitters' radiance and pdf 0, the samplers'
   density 0, per-vertex texgen on a degenerate triangle 0, ``cubemap_texture`` the
   texel of +Y, the polycube texture 0. Each test also reads a valid direction, which
   must not come out 0 (the control: 0 everywhere would pass otherwise).
2. The debug mode (``MI_ENVMAP_JIT_DEBUG=1``, tests/conftest.py) fails a test that
   gathers out of bounds on purpose, naming the line; without the mode the same test
   passes (the control). The mode turns Dr.Jit's packet operations off, whose check
   reports a stock film and drops its writes (shown here, with packets on).
"""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

from conftest import JIT_DEBUG_ENV, JIT_LOG
from mi_envmap.optics import reflection
from mi_envmap.maps.envmap import FILTERS, EnvMap
from mi_envmap.kernels import index_in_range, is_direction
from mi_envmap.param import PARAMETERIZATIONS
from mi_envmap.mitsuba.scene import load_dict

NAMES = list(PARAMETERIZATIONS)
NAN, INF = math.nan, math.inf
#: One valid direction, then vectors that name none: zero, NaN, infinite components.
VECTORS = np.array([[0.0, 0.6, 0.8], [0.0, 0.0, 0.0], [NAN, 0.0, 1.0], [0.0, NAN, NAN], [INF, 0.0, 0.0],
                    [0.0, -INF, 0.0]], dtype=np.float32)


pytestmark = pytest.mark.usefixtures("registered")


def vec(a) -> mi.Vector3f:
    return mi.Vector3f(np.ascontiguousarray(np.asarray(a, dtype=np.float32).T))


def constant_map(name: str, n: int = 8) -> EnvMap:
    p = PARAMETERIZATIONS[name]
    return EnvMap(p, np.ones((*p.shape(n), 3), dtype=np.float32))


def channel(x) -> np.ndarray:
    """The first channel (or the value) of a Dr.Jit result, per lane."""
    a = np.array(x, dtype=np.float64)
    return a[0] if a.ndim == 2 else a  # Dr.Jit arrays: (channels, lanes)


def assert_valid_then_zero(values, valid_value=None):
    values = channel(values)
    assert values[0] > 0.0 if valid_value is None else np.isclose(values[0], valid_value), values
    assert np.array_equal(values[1:], np.zeros(len(values) - 1)), values


# 1. indices in range, defined results ---------------------------------------------------
def test_1_index_in_range_maps_every_float_into_range(jit_reports):
    x = mi.Float([NAN, -INF, -5.0, -0.5, 0.0, 2.7, 9.0, 9.5, 1e30, INF])
    assert np.array(index_in_range(x, 10)).tolist() == [0, 0, 0, 0, 0, 2, 9, 9, 9, 9]
    assert np.array(index_in_range(x, mi.UInt32(3))).tolist() == [0, 0, 0, 0, 0, 2, 2, 2, 2, 2]
    assert np.array(is_direction(vec(VECTORS))).tolist() == [True, False, False, False, False, False]
    assert jit_reports() == []


@pytest.mark.parametrize("name", NAMES)
def test_1b_lookups_of_no_direction_are_zero_in_every_filter(name, jit_reports):
    env = constant_map(name)
    d = vec(VECTORS)
    for filter in FILTERS:
        footprint = mi.Float(1e-3) if filter == "mipmap" else None
        assert_valid_then_zero(env.lookup(d, filter, footprint), 1.0)
    # a NaN footprint reads level 0
    assert_valid_then_zero(env.lookup(d, "mipmap", mi.Float(NAN)), 1.0)
    faces = env.shape[0]
    face = mi.UInt32([0, faces, 0, 0, 10 ** 9])
    uv = mi.Point2f([0.5, 0.5, NAN, 0.5, 0.5], [0.5, 0.5, 0.5, INF, 0.5])
    for filter in FILTERS:
        assert_valid_then_zero(env.lookup_map(face, uv, filter, mi.Float(1e-3)), 1.0)
    assert jit_reports() == []


@pytest.mark.parametrize("name", NAMES)
def test_1c_emitters_give_no_direction_radiance_and_pdf_zero(name, jit_reports):
    em = load_dict({"type": f"{name}_envmap", "source": "builtin:test", "resolution": 8})
    n = len(VECTORS)
    si = dr.zeros(mi.SurfaceInteraction3f, n)
    si.wi = -vec(VECTORS)
    ds = dr.zeros(mi.DirectionSample3f, n)
    ds.d = vec(VECTORS)
    it = dr.zeros(mi.Interaction3f, n)
    assert_valid_then_zero(em.eval(si))
    assert_valid_then_zero(em.eval_direction(it, ds))
    assert_valid_then_zero(em.pdf_direction(it, ds))
    uv = mi.Point2f([0.3, NAN, 0.5, INF], [0.5, 0.5, NAN, 0.5])
    assert_valid_then_zero(em.sampler.eval(dr.zeros(mi.UInt32, 4), uv))
    assert jit_reports() == []


def test_1d_analytic_emitter_gives_no_direction_radiance_zero(jit_reports):
    em = load_dict({"type": "analytic_envmap", "source": "builtin:test", "resolution": 8})
    si = dr.zeros(mi.SurfaceInteraction3f, len(VECTORS))
    si.wi = -vec(VECTORS)
    assert_valid_then_zero(em.eval(si))
    assert jit_reports() == []


@pytest.mark.parametrize("name", ["sphere", "cube"])  # (u, v) interpolated; (s, t, r) interpolated
def test_1e_per_vertex_texgen_on_a_degenerate_triangle_is_zero(name, jit_reports):
    env = constant_map(name)
    up = vec([[0.0, 0.6, 0.8]] * 4)
    r = [up, up, vec([[0.0, 0.6, 0.8]] * 3 + [[NAN, NAN, NAN]])]  # lane 3: a zero vertex normal
    third = 1.0 / 3.0
    bary = vec([[third, third, third], [NAN, NAN, NAN], [INF, -INF, 0.0], [third, third, third]])  # lanes 1-2: zero area
    for filter in ("nearest", "bilinear"):
        assert_valid_then_zero(reflection.per_vertex_lookup(env, None, r, bary, filter), 1.0)
    assert_valid_then_zero(reflection.per_vertex_lookup(env, None, r, bary, "bilinear",
                                                        mi.Bool([True, True, True, False])), 1.0)
    assert jit_reports() == []


def test_1f_cubemap_texture_reads_up_where_the_coordinate_is_no_direction(jit_reports):
    tex = load_dict({"type": "cubemap_texture", "source": "builtin:test", "resolution": 16})
    points = [[0.0, 1.0, 0.0], [0.0, 0.0, 0.0], [NAN, 0.0, 0.0], [0.3, NAN, NAN]]
    si = dr.zeros(mi.SurfaceInteraction3f, len(points))
    si.p = mi.Point3f(vec(points))
    si.sh_frame = mi.Frame3f(vec([[0.0, 0.0, 1.0]] * len(points)))
    values = np.array(tex.eval(si), dtype=np.float64)  # (channels, lanes)
    assert np.all(np.isfinite(values)) and values[:, 0].max() > 0.0
    assert np.allclose(values, values[:, :1])   # every one is the texel of +Y
    other = dr.zeros(mi.SurfaceInteraction3f, 1)
    other.p = mi.Point3f(0.0, -1.0, 0.0)
    assert not np.allclose(np.array(tex.eval(other), dtype=np.float64), values[:, :1])   # the control
    assert jit_reports() == []


def test_1g_polycube_texture_reads_zero_off_the_polycube(jit_reports):
    from mi_envmap.polycube.surface import Surface
    from mi_envmap.polycube.tiles import PackedTexture
    from mi_envmap.polycube.voxelize import Voxels
    solid = np.pad(np.ones((1, 1, 1), dtype=bool), 1)  # one cell: a cube of 6 squares
    surface = Surface.from_voxels(Voxels(solid, solid.astype(float), np.zeros(3), 1.0, {}))
    texture = PackedTexture(surface, np.full((surface.count, 4, 4, 3), 0.5, dtype=np.float32))
    q = mi.Point3f(vec([[1.5, 1.5, 1.0], [NAN, 1.5, 1.5], [1.5, INF, 1.5], [-7.0, 1.5, 1.5]]))
    for filter, texels in (("nearest", None), ("bilinear", None), ("mipmap", mi.Float([1.0, 1.0, NAN, 4.0]))):
        value, valid = texture.lookup_point(q, filter, texels)
        assert_valid_then_zero(value, 0.5)
        assert np.array(valid).tolist() == [True, False, False, False]
    square = mi.UInt32([0, surface.count, 10 ** 9])
    st = mi.Point2f([0.5, 0.5, 0.5], [0.5, 0.5, 0.5])
    assert_valid_then_zero(texture.lookup(square, st), 0.5)
    assert_valid_then_zero(texture.lookup(mi.UInt32([0, 0]), mi.Point2f([0.5, NAN], [0.5, 0.5])), 0.5)
    assert jit_reports() == []


# 2. the debug mode ------------------------------------------------------------------------
INNER_TESTS = textwrap.dedent("""
    import drjit as dr
    import mitsuba as mi


    def test_out_of_bounds():
        data = mi.Float([1.0, 2.0, 3.0])
        dr.eval(dr.gather(mi.Float, data, mi.UInt32([0, 7])))


    def test_in_bounds():
        data = mi.Float([1.0, 2.0, 3.0])
        dr.eval(dr.gather(mi.Float, data, mi.UInt32([0, 2])))
""")


@pytest.fixture
def inner_session(pytester):
    pytester.makeconftest((Path(__file__).parent / "conftest.py").read_text())
    pytester.makepyfile(test_inner=INNER_TESTS)
    return pytester


def test_2_debug_mode_fails_an_out_of_bounds_gather_and_names_its_line(inner_session, monkeypatch):
    monkeypatch.setenv(JIT_DEBUG_ENV, "1")
    result = inner_session.runpytest_subprocess("-p", "no:cacheprovider")
    result.assert_outcomes(failed=1, passed=1)
    lines = (inner_session.path / "test_inner.py").read_text().splitlines()
    line = next(k for k, text in enumerate(lines, 1) if "mi.UInt32([0, 7])" in text)
    result.stdout.fnmatch_lines(["*Dr.Jit debug mode: 1 report(s) during call:*",
                                 f"*out-of-bounds read from position 7 in an array of size 3. (test_inner.py:{line})*",
                                 "*FAILED test_inner.py::test_out_of_bounds*"])


def test_2b_without_the_mode_the_same_gather_passes_unseen(inner_session, monkeypatch):
    monkeypatch.delenv(JIT_DEBUG_ENV, raising=False)
    result = inner_session.runpytest_subprocess("-p", "no:cacheprovider")
    result.assert_outcomes(passed=2)


def stock_film() -> np.ndarray:
    """A scene of stock plugins only, 256 x 256 at 4 spp: enough lanes for every worker thread."""
    scene = mi.load_dict({"type": "scene", "integrator": {"type": "path"}, "light": {"type": "constant"},
                          "ball": {"type": "sphere", "bsdf": {"type": "diffuse"}},
                          "camera": {"type": "perspective", "to_world": mi.ScalarTransform4f().translate([0, 0, -4]),
                                     "film": {"type": "hdrfilm", "width": 256, "height": 256}}})
    return np.array(mi.render(scene, spp=4, seed=1), dtype=np.float64)


def test_2c_the_mode_turns_off_packets_whose_check_drops_a_stock_films_writes(jit_reports):
    """Why the debug mode turns packet operations off (tests/conftest.py): with them on,
    Dr.Jit's check reports Mitsuba's film for a scene of stock plugins only and drops the
    writes of all worker threads but one; with them off, nothing is reported and the
    image is that of a run without the checks. If Dr.Jit's check is fixed, this fails."""
    with dr.scoped_set_flag(dr.JitFlag.Debug, False):
        truth = stock_film()
    before = len(jit_reports())
    with dr.scoped_set_flag(dr.JitFlag.PacketOps, True):
        dropped = stock_film()
    film_reports = jit_reports()[before:]
    JIT_LOG.take()  # expected here: not this test's failure in a debug-mode session
    assert film_reports and all("scatter_reduce(): out-of-bounds packet write" in m for m in film_reports)
    assert dropped.sum() < 0.95 * truth.sum()
    checked = stock_film()
    assert jit_reports()[before + len(film_reports):] == []
    assert np.allclose(checked, truth, rtol=1e-4, atol=1e-5)
