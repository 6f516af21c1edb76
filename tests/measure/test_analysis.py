"""What the texel analysis proves: the published figures at N = 512, exact AD
Jacobians, anisotropy against closed forms, exact texel usage, the lat-long view."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mi_envmap.measure import analysis
from mi_envmap.param import PARAMETERIZATIONS, get
from mi_envmap.param.sphere import SphereMap

NAMES = list(PARAMETERIZATIONS)
THREE_SQRT3 = 3.0 * math.sqrt(3.0)


@pytest.fixture(scope="module")
def figures_512():
    return analysis.analyze_all(resolution=512)


# -------------------------------------------------- 1: figures at N = 512
def test_1_solid_angle_ratios_at_512(figures_512):
    f = figures_512
    for name in ("cube", "octahedral"):
        assert f[name].solid_angle_max_over_min == pytest.approx(THREE_SQRT3, rel=0.02), name
    assert f["paraboloid"].solid_angle_max_over_min == pytest.approx(4.0, rel=0.02)
    assert 1.0 <= f["equiarea"].solid_angle_max_over_min <= 1.01
    assert 1.0 <= f["sphere"].solid_angle_max_over_min <= 1.01
    # lat-long is unbounded: its pole rows are slivers
    assert f["latlong"].solid_angle_max_over_min > 1000.0
    for s in f.values():
        assert 1.0 <= s.solid_angle_max_over_mean <= s.solid_angle_max_over_min


def test_1b_anisotropy_at_512(figures_512):
    f = figures_512
    assert f["sphere"].anisotropy_max > 50.0
    assert f["paraboloid"].anisotropy_max == pytest.approx(1.0, abs=1e-5)  # conformal
    assert f["cube"].anisotropy_max == pytest.approx(math.sqrt(3.0), rel=0.01)  # at the corners
    assert math.isinf(f["latlong"].anisotropy_max)  # its first row sits on the pole
    for name in ("octahedral", "equiarea"):
        assert 1.5 < f[name].anisotropy_max < 4.0, name


def test_1c_texel_usage_and_counts_at_512(figures_512):
    for name, s in figures_512.items():
        expected = math.pi / 4 if get(name).invalid_region == "disc" else 1.0
        assert s.texel_usage == pytest.approx(expected, rel=1e-9), name
        assert s.texel_count == get(name).texel_count(512)
        assert s.resolution == 512


# ------------------------------------------------ 2: AD vs analytic Jacobian
def random_valid_uv(name: str, n: int, seed: int = 3):
    """Random (face, u, v) inside the valid region; for the sphere map inside radius
    0.999, since float32 cancellation in |du x dv| grows with the anisotropy
    1 / (1 - r^2) (measured: 2e-5 relative at r = 0.999, 2e-4 at r = 0.9999)."""
    p = get(name)
    rng = np.random.default_rng(seed)
    u, v = rng.random(4 * n), rng.random(4 * n)
    face = rng.integers(0, p.face_count, 4 * n)
    r2 = (2 * u - 1) ** 2 + (2 * v - 1) ** 2
    keep = np.ones_like(u, dtype=bool)
    if p.invalid_region is not None:  # the angular map stretches as θ / sin θ, alike
        keep = r2 <= (0.999 ** 2 if name in ("sphere", "angular") else 1.0)
    if name == "latlong":
        keep &= (v > 1e-3) & (v < 1 - 1e-3)  # dω/du dv -> 0 at the poles
    return face[keep][:n], u[keep][:n], v[keep][:n]


@pytest.mark.parametrize("name", NAMES)
def test_2_ad_jacobian_equals_analytic(name):
    face, u, v = random_valid_uv(name, 20000)
    rel = analysis.jacobian_agreement(name, face, (u, v))
    assert np.all(np.isfinite(rel))
    assert np.max(rel) < 1e-4, (name, np.max(rel))


def test_2b_agreement_check_catches_a_wrong_jacobian():
    class WrongJacobian(SphereMap):
        def jacobian(self, face, uv):
            return super().jacobian(face, uv) * 1.001

    face, u, v = random_valid_uv("sphere", 1000)
    assert np.min(analysis.jacobian_agreement(WrongJacobian(), face, (u, v))) > 5e-4


def test_2c_ad_columns_match_closed_forms_for_latlong():
    # d = (sin φ sin θ, cos θ, -cos φ sin θ), φ = 2π u, θ = π v
    u, v = np.array([0.1, 0.37, 0.8]), np.array([0.2, 0.5, 0.9])
    a, b = analysis.direction_derivatives("latlong", np.zeros(3, dtype=np.uint32), (u, v))
    phi, theta = 2 * np.pi * u, np.pi * v
    da = 2 * np.pi * np.stack([np.cos(phi) * np.sin(theta), 0 * u, np.sin(phi) * np.sin(theta)])
    db = np.pi * np.stack([np.sin(phi) * np.cos(theta), -np.sin(theta), -np.cos(phi) * np.cos(theta)])
    np.testing.assert_allclose(a, da, atol=2e-5)
    np.testing.assert_allclose(b, db, atol=2e-5)


# ------------------------------------------------------- 3: anisotropy
def test_3_anisotropy_of_known_matrices():
    a = np.array([[2.0, 1.0, 1.0, 3.0], [0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]])
    b = np.array([[0.0, 0.0, 1.0, 0.0], [1.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 3e-9]])
    ratio = analysis.anisotropy_from_columns(a, b)
    assert ratio[0] == pytest.approx(2.0)
    assert ratio[1] == pytest.approx(1.0)
    assert math.isinf(ratio[2])  # parallel columns: singular
    assert math.isinf(ratio[3])  # beyond SINGULAR_RATIO
    # a shear: singular values of [[1, 1], [0, 1]] are the golden ratio and its inverse
    golden = (1 + math.sqrt(5)) / 2
    shear = analysis.anisotropy_from_columns(np.array([[1.0], [0.0], [0.0]]), np.array([[1.0], [1.0], [0.0]]))
    assert shear[0] == pytest.approx(golden ** 2)


def test_3b_sphere_map_anisotropy_is_one_over_one_minus_r2():
    n = 64
    aniso = analysis.texel_anisotropy("sphere", n)[0]
    u, v = get("sphere").texel_centers_uv((n, n))
    r2 = (2 * u - 1) ** 2 + (2 * v - 1) ** 2
    inside = r2 < 0.99
    np.testing.assert_allclose(aniso[inside], 1.0 / (1.0 - r2[inside]), rtol=1e-4)
    assert np.all(np.isnan(aniso[r2 > 1.0]))  # centres off the disc have no value


def test_3b2_angular_map_anisotropy_and_solid_angle_follow_theta_over_sin_theta():
    """Radial stretch π, tangential π sin θ / θ per unit r: anisotropy θ / sin θ; texel
    solid angle max/min the same ratio at the outermost whole texel, growing with N."""
    n = 64
    p = get("angular")
    aniso = analysis.texel_anisotropy(p, n)[0]
    u, v = p.texel_centers_uv((n, n))
    theta = np.pi * np.hypot(2 * u - 1, 2 * v - 1)
    inside = theta < 0.99 * np.pi
    np.testing.assert_allclose(aniso[inside], theta[inside] / np.sin(theta[inside]), rtol=1e-3)
    assert np.all(np.isnan(aniso[theta > np.pi]))
    ratios = [analysis.solid_angle_stats(p, k)[0] for k in (32, 128, 512)]
    assert ratios[0] < ratios[1] < ratios[2] and ratios[2] > 400  # unbounded towards the rim
    stats = analysis.analyze(p, 64)
    assert stats.texel_usage == pytest.approx(math.pi / 4, rel=1e-9)
    assert stats.anisotropy_max == pytest.approx(stats.solid_angle_max_over_min, rel=0.05)


def test_3c_latlong_anisotropy_follows_sin_theta():
    n = 32
    aniso = analysis.texel_anisotropy("latlong", n)[0]
    theta = np.pi * np.arange(n) / (n - 1)
    # per texel step: |∂d/∂x| / |∂d/∂y| = (2π sin θ / 2N) / (π / (N - 1)); square on the equator
    s = np.sin(theta[1:-1]) * (n - 1) / n
    np.testing.assert_allclose(aniso[1:-1, 0], np.maximum(s, 1.0 / s), rtol=1e-4)
    assert np.all(np.isinf(aniso[[0, -1]]))  # the pole rows


def test_3d_equiarea_fold_centres_take_the_one_sided_derivative():
    # at even N, 2N centres lie on the equator fold, where Dr.Jit's abs'(0) = 0 alone
    # would make the AD Jacobian singular; the value must continue its neighbours'
    n = 16
    aniso = analysis.texel_anisotropy("equiarea", n)[0]
    assert np.all(np.isfinite(aniso))
    p = (np.arange(n) + 0.5) / n * 2 - 1
    on_fold = np.abs(np.abs(p[None, :]) + np.abs(p[:, None]) - 1.0) < 1e-9
    assert on_fold.sum() == 2 * n
    face, uv = analysis.texel_centers("equiarea", n)
    shift = 1e-4 / n
    a, b = analysis.direction_derivatives("equiarea", face, (np.array(uv.x) + shift, np.array(uv.y)))
    nearby = analysis.anisotropy_from_columns(a, b).reshape(n, n)
    np.testing.assert_allclose(aniso[on_fold], nearby[on_fold], rtol=1e-2)


# ------------------------------------------------------------ 4: usage
@pytest.mark.parametrize("name", ["sphere", "paraboloid"])
def test_4_disc_valid_area_is_exact(name):
    n = 48
    area = analysis.texel_valid_area(name, n)
    p = get(name)
    assert np.sum(area[0]) / n ** 2 == pytest.approx(math.pi / 4, rel=1e-12)
    assert np.all(area[~p.texel_valid(n)] == 0.0)
    assert np.all(area[p.texel_wholly_valid(n)] == pytest.approx(1.0, abs=1e-12))
    # supersampled mask of each texel agrees to the sampling error
    k = 16
    s = (np.arange(n * k) + 0.5) / (n * k)
    inside = ((2 * s[None, :] - 1) ** 2 + (2 * s[:, None] - 1) ** 2 <= 1.0)
    sampled = inside.reshape(n, k, n, k).mean(axis=(1, 3))
    assert np.max(np.abs(sampled - area[0])) < 0.1
    assert np.mean(np.abs(sampled - area[0])) < 2e-3


def test_4b_sphere_valid_area_is_its_solid_angle_over_16():
    # dω = 16 du dv on the sphere map's disc: an independent exact route
    n = 40
    area = analysis.texel_valid_area("sphere", n)
    np.testing.assert_allclose(area, get("sphere").texel_solid_angles(n) / 16.0 * n * n, atol=1e-12)


def test_4c_valid_area_refuses_a_region_it_has_no_formula_for():
    class HalfDisc(SphereMap):
        def valid(self, face, uv):
            return super().valid(face, uv) & (uv.x < 0.5)

    with pytest.raises(NotImplementedError):
        analysis.texel_valid_area(HalfDisc(), 16)


def test_4d_analyze_rejects_a_bad_resolution():
    with pytest.raises(ValueError):
        analysis.analyze("octahedral", 15)


# -------------------------------------------------------- 5: lat-long view
def test_5_latlong_view_of_latlong_is_the_identity():
    n = 24
    p = get("latlong")
    index = np.arange(p.texel_count(n), dtype=np.float64).reshape(p.shape(n))
    view = analysis.latlong_view(p, index, height=n)
    np.testing.assert_array_equal(view[1:-1], index[0, 1:-1])
    # the first and last rows are one direction each (a pole): any texel of that row
    assert np.all((view[0] >= index[0, 0, 0]) & (view[0] <= index[0, 0, -1]))
    assert np.all((view[-1] >= index[0, -1, 0]) & (view[-1] <= index[0, -1, -1]))


def test_5b_latlong_view_of_cube_faces_is_the_major_axis():
    n, rows = 8, 32
    p = get("cube")
    faces = np.broadcast_to(np.arange(6.0)[:, None, None], p.shape(n)).copy()
    view = analysis.latlong_view(p, faces, rows)
    d = analysis.latlong_directions(rows)
    d = np.stack([np.array(d.x), np.array(d.y), np.array(d.z)]).reshape(3, rows, 2 * rows)
    # GL face of world direction d: GL frame is (-x, y, z); faces +X -X +Y -Y +Z -Z
    gl = d * np.array([-1.0, 1.0, 1.0])[:, None, None]
    axis = np.argmax(np.abs(gl), axis=0)
    negative = np.take_along_axis(gl, axis[None], 0)[0] < 0
    expected = 2 * axis + negative
    clear = np.sort(np.abs(gl), axis=0)[2] - np.sort(np.abs(gl), axis=0)[1] > 1e-3
    np.testing.assert_array_equal(view[clear], expected[clear])
    assert view[rows // 2, rows] == 4  # the view's centre looks along +Z


def test_5c_latlong_view_rejects_values_of_the_wrong_shape():
    with pytest.raises(ValueError):
        analysis.latlong_view("cube", np.zeros((1, 8, 8)))


def test_5d_texel_centres_are_in_face_row_col_order():
    p = get("paraboloid")
    face, uv = analysis.texel_centers(p, 4)
    face, u, v = np.array(face), np.array(uv.x), np.array(uv.y)
    assert face.shape == (p.texel_count(4),)
    assert list(face[:16]) == [0] * 16 and list(face[16:]) == [1] * 16
    assert u[1] > u[0] and v[4] > v[0]
    r, c = p.texel_index(u.astype(np.float64), v.astype(np.float64), p.shape(4)[1:])
    np.testing.assert_array_equal(np.ravel_multi_index((face, r, c), p.shape(4)), np.arange(32))
