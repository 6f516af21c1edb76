"""What the parameterizations prove: exact inverse pairs, exact texel solid angles,
analytic Jacobians, the documented conventions (Mitsuba's lat-long, GL cube faces)."""

from __future__ import annotations

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mi_envmap.param import PARAMETERIZATIONS, get
from mi_envmap.errors import InputError

NAMES = list(PARAMETERIZATIONS)
#: Sphere map: next to its singular direction float32 uv cannot resolve directions: the
#: disc radius is 1 - ε²/8 at angle ε from it, and one float32 step of u (6e-8) there is
#: 4.8e-7 / ε rad. Measured: error x ε <= 1.1e-6 rad², so 1e-5 rad holds beyond 6 degrees.
SPHERE_CAP_DEG = 6.0
SPHERE_ERROR_TIMES_EPS = 1.5e-6


def to_vec(a: np.ndarray) -> mi.Vector3f:
    a = np.asarray(a, dtype=np.float32)
    return mi.Vector3f(a[:, 0], a[:, 1], a[:, 2])


def to_np(v) -> np.ndarray:
    return np.stack([np.array(c, dtype=np.float64) for c in (v.x, v.y, v.z)], axis=1)


def angle_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle in radians, robust for tiny angles."""
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=1), np.einsum("ij,ij->i", a, b))


def special_directions() -> np.ndarray:
    """Axes, cube edges and corners, octahedral folds, poles, the lat-long seam, the
    sphere-map rim, and points a hair away from each."""
    axes = np.eye(3)
    base = [*axes, *-axes]
    s = [-1.0, 1.0]
    base += [[x, y, z] for x in s for y in s for z in s]                    # cube corners
    base += [[x, y, 0] for x in s for y in s] + [[x, 0, z] for x in s for z in s] \
        + [[0, y, z] for y in s for z in s]                                  # cube edges
    t = np.linspace(-1, 1, 41)
    base += [[a, 0.0, 1.0 - abs(a)] for a in t] + [[a, 0.0, abs(a) - 1.0] for a in t]   # folds
    base += [[a, 1.0 - abs(a), 0.0] for a in t] + [[a, abs(a) - 1.0, 0.0] for a in t]
    base += [[1e-4 * a, 1.0, 0.0] for a in t] + [[0.0, -1.0, 1e-4 * a] for a in t]      # poles
    base += [[1e-6 * a, y, -1.0] for a in t for y in (-0.5, 0.0, 0.5)]                 # seam
    base += [[np.cos(p), np.sin(p), 0.0] for p in np.linspace(0, 2 * np.pi, 37)]        # rims
    d = np.array(base, dtype=np.float64)
    rng = np.random.default_rng(7)
    jitter = d + rng.normal(scale=1e-6, size=d.shape)
    d = np.concatenate([d, jitter])
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def random_directions(n: int, seed: int = 1) -> np.ndarray:
    v = np.random.default_rng(seed).normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def round_trip_error(p, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    face, uv = p.direction_to_map(to_vec(d))
    back = to_np(p.map_to_direction(face, uv))
    uvn = np.stack([np.array(uv.x), np.array(uv.y)], axis=1)
    return angle_between(d.astype(np.float32).astype(np.float64), back), uvn


# 1. direction -> map -> direction is the identity (float32, 1e-5 rad) --------------------
@pytest.mark.parametrize("name", NAMES)
def test_1_round_trip_direction_map_direction(name):
    p = get(name)
    d = np.concatenate([random_directions(1_000_000), special_directions()])
    err, uv = round_trip_error(p, d)
    assert np.all((uv >= 0.0) & (uv <= 1.0)), "uv must stay in [0, 1]^2"
    if name == "sphere":
        keep = d[:, 2] > -np.cos(np.radians(SPHERE_CAP_DEG))
        assert err[keep].max() < 1e-5
        # inside the cap the float32 bound holds
        eps = np.arctan2(np.hypot(d[~keep, 0], d[~keep, 1]), -d[~keep, 2])
        assert np.all(err[~keep] * eps <= SPHERE_ERROR_TIMES_EPS)
    else:
        assert err.max() < 1e-5, f"worst at {d[np.argmax(err)]}"


def test_1b_sphere_singular_direction_maps_to_rim():
    p = get("sphere")
    face, uv = p.direction_to_map(to_vec([[0.0, 0.0, -1.0]]))
    assert np.allclose([uv.x[0], uv.y[0]], [0.5, 1.0])
    back = to_np(p.map_to_direction(face, uv))
    assert np.allclose(back, [[0, 0, -1]])
    # every rim point is that direction
    phi = np.linspace(0, 2 * np.pi, 16)
    rim = mi.Point2f(0.5 + 0.5 * np.cos(phi), 0.5 + 0.5 * np.sin(phi))
    assert np.allclose(to_np(p.map_to_direction(mi.UInt32(np.zeros(16, np.uint32)), rim)),
                       [[0, 0, -1]] * 16, atol=1e-3)


def test_1c_sphere_directions_next_to_the_singular_one_stay_inside_the_disc():
    """float32 directions within 1e-3 rad of (0, 0, -1) map inside the disc (Jacobian 16, so
    an emitter's pdf > 0 for every direction its sampler draws), however they round."""
    p = get("sphere")
    rng = np.random.default_rng(3)
    eps, phi = rng.uniform(0.0, 1e-3, 400_000), rng.uniform(0.0, 2 * np.pi, 400_000)
    d = np.stack([np.sin(eps) * np.cos(phi), np.sin(eps) * np.sin(phi), -np.cos(eps)], axis=1)
    face, uv = p.direction_to_map(to_vec(d))
    assert np.all(np.array(p.valid(face, uv))) and np.all(np.array(p.jacobian(face, uv)) == 16.0)
    # negative control: the bare formula, without the pull back to the rim, leaves some outside
    v = to_vec(d)
    m = dr.sqrt(dr.square(v.x) + dr.square(v.y) + dr.square(v.z + 1.0))
    bare = mi.Point2f(v.x / (2.0 * m) + 0.5, 1.0 - (v.y / (2.0 * m) + 0.5))
    assert not np.all(np.array(p.valid(face, bare)))


def test_1d_angular_map_radius_is_the_angle_and_its_rim_the_direction_behind():
    p = get("angular")
    theta = np.radians([0.0, 10.0, 45.0, 90.0, 135.0, 179.0])
    phi = np.radians(30.0)
    d = np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)], axis=1)
    face, uv = p.direction_to_map(to_vec(d))
    x, y = 2 * np.array(uv.x) - 1, 1 - 2 * np.array(uv.y)
    np.testing.assert_allclose(np.hypot(x, y), theta / np.pi, atol=1e-6)  # Debevec: r = θ / π
    np.testing.assert_allclose(np.arctan2(y[1:], x[1:]), phi, atol=1e-5)  # the azimuth, +X right, +Y up
    face, uv = p.direction_to_map(to_vec([[0.0, 0.0, -1.0]]))
    assert np.allclose([uv.x[0], uv.y[0]], [0.5, 1.0])
    rim = mi.Point2f(0.5 + 0.5 * np.cos(np.linspace(0, 6, 16)), 0.5 + 0.5 * np.sin(np.linspace(0, 6, 16)))
    assert np.allclose(to_np(p.map_to_direction(mi.UInt32(np.zeros(16, np.uint32)), rim)), [[0, 0, -1]] * 16,
                       atol=1e-3)


def test_1e_angular_map_keeps_its_digits_up_to_the_rim():
    """On the rim the Jacobian and the distance to the direction behind vanish, as
    δ = 1 - r: both stay exact relative to δ at the radii 1 - 2^-k (exact in uv, and
    on the axis r = sqrt(x²) is exact); dr.sin(π r) loses them (negative control)."""
    p = get("angular")
    r = (1.0 - 2.0 ** -np.arange(1, 24)).astype(np.float32)
    uv = mi.Point2f(0.5 + 0.5 * r, np.full(r.size, 0.5, np.float32))
    delta = 1.0 - (2.0 * np.array(uv.x, np.float64) - 1.0)
    assert np.array_equal(delta, 2.0 ** -np.arange(1, 24))
    r64 = 1.0 - delta
    jacobian = 4.0 * np.pi * np.sin(np.pi * delta) / r64
    face = mi.UInt32(np.zeros(r.size, np.uint32))
    np.testing.assert_allclose(np.array(p.jacobian(face, uv), np.float64), jacobian, rtol=1e-6)
    d = to_np(p.map_to_direction(face, uv))
    np.testing.assert_allclose(np.arctan2(np.hypot(d[:, 0], d[:, 1]), -d[:, 2]), np.pi * delta, rtol=1e-6)
    bare = 4.0 * dr.pi * dr.sin(dr.pi * mi.Float(r)) / mi.Float(r)
    assert np.max(np.abs(np.array(bare, np.float64) / jacobian - 1.0)) > 1e-2


# 2. texel solid angles sum to 4π ------------------------------------------------------
@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("n", [2, 4, 6, 16, 50, 64, 256, 512])
def test_2_texel_solid_angles_sum_to_4pi(name, n):
    p = get(name)
    if name == "latlong" and n < 3:
        pytest.skip("lat-long needs 3 rows")
    omega = p.texel_solid_angles(n)
    assert omega.shape == p.shape(n)
    assert np.all(omega >= 0)
    assert abs(omega.sum() / (4 * np.pi) - 1) < 1e-4


@pytest.mark.parametrize("name", NAMES)
def test_2b_texel_solid_angles_match_quadrature_of_the_jacobian(name):
    """Exact texel integrals against 8x8 Gauss-Legendre quadrature of the analytic
    Jacobian over texels where it is smooth: wholly inside the valid region and, for the
    octahedral map, off its folds (where the Jacobian has a kink)."""
    p = get(name)
    n = 16
    faces, h, w = p.shape(n)
    ub, vb = p.texel_bounds((h, w))
    x, wx = np.polynomial.legendre.leggauss(8)
    f, j, i = np.meshgrid(np.arange(faces), np.arange(h), np.arange(w), indexing="ij")
    total = np.zeros(f.shape)
    for a, wa in zip(x, wx):
        for b, wb in zip(x, wx):
            u = ub[i] + (a + 1) / 2 * (ub[i + 1] - ub[i])
            v = vb[j] + (b + 1) / 2 * (vb[j + 1] - vb[j])
            jac = np.array(p.jacobian(mi.UInt32(f.ravel().astype(np.uint32)),
                                      mi.Point2f(u.ravel(), v.ravel()))).reshape(f.shape)
            total += wa * wb / 4 * jac * (ub[i + 1] - ub[i]) * (vb[j + 1] - vb[j])
    inside = p.texel_wholly_valid(n)
    if name == "octahedral":
        e = np.abs(np.linspace(-1, 1, n + 1))
        corner_sums = [e[None, a:a + n] + e[b:b + n, None] for a in (0, 1) for b in (0, 1)]
        one_piece = np.all([c <= 1 for c in corner_sums], 0) | np.all([c >= 1 for c in corner_sums], 0)
        inside &= one_piece[None]
    exact = p.texel_solid_angles(n)
    assert np.allclose(total[inside], exact[inside], rtol=2e-5)


def test_2c_known_ratios_of_texel_solid_angle():
    """Max/min of the texel solid angle tends to the analytic figures (notes, Heidrich &
    Seidel, Engelhardt & Dachsbacher, Clarberg)."""
    n = 256
    def ratio(name):
        p = get(name)
        om = p.texel_solid_angles(n)[p.texel_wholly_valid(n)]
        return om.max() / om.min()
    assert ratio("cube") == pytest.approx(3 * np.sqrt(3), rel=0.02)
    assert ratio("octahedral") == pytest.approx(3 * np.sqrt(3), rel=0.02)
    assert ratio("paraboloid") == pytest.approx(4.0, rel=0.02)
    assert ratio("equiarea") == pytest.approx(1.0, abs=1e-9)
    assert ratio("sphere") == pytest.approx(1.0, abs=1e-9)


# 3. conventions -------------------------------------------------------------------------
def test_3_latlong_is_mitsubas_envmap_convention():
    p = get("latlong")
    face, uv = p.direction_to_map(to_vec([[0, 0, 1], [0, 0, -1], [0, 1, 0], [1, 0, 0], [-1, 0, 0]]))
    u, v = np.array(uv.x), np.array(uv.y)
    assert u[0] == pytest.approx(0.5) and v[0] == pytest.approx(0.5)       # +Z in the centre
    assert u[1] in (0.0, 1.0) and v[1] == pytest.approx(0.5)               # -Z on the seam
    assert v[2] == pytest.approx(0.0)                                       # +Y on the top row
    assert u[3] == pytest.approx(0.25) and u[4] == pytest.approx(0.75)


def test_3b_cube_faces_follow_the_gl_table_in_its_left_handed_frame():
    """GL major axis table with r = (-x, y, z): face k holds GL direction e_k, and the
    face images read as photographs from inside, +Y up."""
    p = get("cube")
    gl = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)
    world = gl * [-1, 1, 1]
    face, uv = p.direction_to_map(to_vec(world))
    assert list(np.array(face)) == [0, 1, 2, 3, 4, 5]
    assert np.allclose(np.array(uv.x), 0.5) and np.allclose(np.array(uv.y), 0.5)
    # side faces: up (+Y) is towards v = 0 (the top row)
    for k in (0, 1, 4, 5):
        d = world[k] + [0, 0.2, 0]
        f, uv = p.direction_to_map(to_vec([d / np.linalg.norm(d)]))
        assert f[0] == k and uv.y[0] < 0.5
    # +Z face: world -X (to the right of a viewer facing +Z, +Y up) is at u > 1/2
    d = np.array([[-0.2, 0.0, 1.0]])
    f, uv = p.direction_to_map(to_vec(d / np.linalg.norm(d)))
    assert f[0] == 4 and uv.x[0] > 0.5


def test_3c_unknown_name_is_an_input_error():
    with pytest.raises(InputError, match="choose one of: latlong, sphere"):
        get("mercator")


def test_3d_octahedral_needs_even_resolution():
    with pytest.raises(ValueError, match="even"):
        get("octahedral").check_resolution(33)


# 4. Jacobians: analytic against the AD Jacobian of map_to_direction ----------------------
@pytest.mark.parametrize("name", NAMES)
def test_4_analytic_jacobian_equals_ad_jacobian(name):
    p = get(name)
    rng = np.random.default_rng(3)
    k = 4096
    faces = rng.integers(0, p.face_count, k).astype(np.uint32)
    uvs = rng.uniform(0.02, 0.98, size=(k, 2))
    if p.invalid_region is not None:
        keep = np.sum((2 * uvs - 1) ** 2, axis=1) < 0.95
        faces, uvs = faces[keep], uvs[keep]
    face = mi.UInt32(faces)
    columns = []
    for axis in range(2):
        u, v = mi.Float(uvs[:, 0]), mi.Float(uvs[:, 1])
        dr.enable_grad(u, v)
        d = p.map_to_direction(face, mi.Point2f(u, v))
        dr.forward(u if axis == 0 else v)
        columns.append(to_np(dr.grad(d)))
    ad = np.linalg.norm(np.cross(columns[0], columns[1]), axis=1)
    analytic = np.array(p.jacobian(face, mi.Point2f(uvs[:, 0], uvs[:, 1])), dtype=np.float64)
    assert np.allclose(ad, analytic, rtol=2e-4)


# 5. property tests of the inverse pairs ------------------------------------------------------
unit = st.floats(-1.0, 1.0, allow_nan=False, width=32)


@pytest.mark.parametrize("name", NAMES)
@settings(max_examples=300, deadline=None)
@given(x=unit, y=unit, z=unit)
def test_5_property_direction_round_trip(name, x, y, z):
    d = np.array([[x, y, z]], dtype=np.float64)
    norm = np.linalg.norm(d)
    if norm < 1e-3:
        return
    d /= norm
    if name == "sphere" and d[0, 2] < -np.cos(np.radians(SPHERE_CAP_DEG)):
        return
    err, uv = round_trip_error(get(name), d)
    assert err[0] < 1e-5
    assert 0.0 <= uv.min() and uv.max() <= 1.0


@pytest.mark.parametrize("name", NAMES)
@settings(max_examples=300, deadline=None)
@given(u=st.floats(0.001, 0.999), v=st.floats(0.001, 0.999), f=st.integers(0, 5))
def test_5b_property_map_round_trip(name, u, v, f):
    """(face, uv) -> direction -> (face, uv) gives back the same point of the sphere; where
    two texture points are the same direction (cube edges, folds) the direction decides."""
    p = get(name)
    f = f % p.face_count
    if p.invalid_region is not None and (2 * u - 1) ** 2 + (2 * v - 1) ** 2 > 0.99:
        return
    face = mi.UInt32([f])
    d = p.map_to_direction(face, mi.Point2f([u], [v]))
    f2, uv2 = p.direction_to_map(d)
    d2 = p.map_to_direction(f2, uv2)
    assert angle_between(to_np(d), to_np(d2))[0] < 1e-5
    if name != "latlong" or 0.01 < v < 0.99:
        assert np.hypot(uv2.x[0] - u, uv2.y[0] - v) < 2e-5 or f2[0] != f


# 6. seam distances -------------------------------------------------------------------------
SEAMS = {
    "latlong": [[0.0, 1.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.3, -0.9]],
    "sphere": [[0.0, 0.0, -1.0]],
    "angular": [[0.0, 0.0, -1.0]],
    "paraboloid": [[1.0, 0.0, 0.0], [0.6, 0.8, 0.0]],
    "cube": [[1.0, 1.0, 0.2], [0.3, -1.0, 1.0], [1.0, 1.0, 1.0]],
    "octahedral": [[0.0, -0.5, 0.8], [0.7, -0.3, 0.0], [0.0, -1.0, 0.0]],
    "equiarea": [[0.0, -0.5, 0.8], [0.7, -0.3, 0.0], [0.0, -1.0, 0.0]],
}


@pytest.mark.parametrize("name", NAMES)
def test_6_seam_distance_is_zero_on_seams_and_1_lipschitz(name):
    p = get(name)
    on = np.array(SEAMS[name], dtype=np.float64)
    on /= np.linalg.norm(on, axis=1, keepdims=True)
    assert np.array(p.seam_distance(to_vec(on))).max() < 1e-6
    a = random_directions(20000, seed=9)
    b = a + np.random.default_rng(10).normal(scale=0.01, size=a.shape)
    b /= np.linalg.norm(b, axis=1, keepdims=True)
    da, db = (np.array(p.seam_distance(to_vec(x)), dtype=np.float64) for x in (a, b))
    assert da.min() >= 0.0
    assert np.all(np.abs(da - db) <= angle_between(a, b) + 1e-5)
    # somewhere on the sphere it is large: the seams are thin
    assert da.max() > 0.3


# 7. scalar_rgb point checks -----------------------------------------------------------------
SCALAR_SCRIPT = """
import json, sys
import mi_envmap
import mitsuba as mi
mi.set_variant("scalar_rgb")
from mi_envmap.param import PARAMETERIZATIONS
out = {}
for name, p in PARAMETERIZATIONS.items():
    rows = []
    for d in json.loads(sys.argv[1]):
        face, uv = p.direction_to_map(mi.Vector3f(*d))
        back = p.map_to_direction(face, uv)
        rows.append([int(face), float(uv[0]), float(uv[1]), *(float(c) for c in back),
                     float(p.jacobian(face, uv))])
    out[name] = rows
print(json.dumps(out))
"""


def test_7_every_parameterization_runs_one_direction_at_a_time_in_scalar_rgb():
    """The base class promises scalar_rgb for point checks: the pair and the Jacobian give
    there what the JIT variant gives (a subprocess, since this session runs a JIT variant)."""
    import json
    import subprocess
    import sys

    d = np.concatenate([random_directions(12, seed=4), np.eye(3), -np.eye(3), [[0.6, 0.0, 0.8]]])
    result = subprocess.run([sys.executable, "-c", SCALAR_SCRIPT, json.dumps(d.tolist())],
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-2000:]
    scalar = json.loads(result.stdout.strip().splitlines()[-1])
    assert sorted(scalar) == sorted(NAMES)
    for name in NAMES:
        p = get(name)
        face, uv = p.direction_to_map(to_vec(d))
        back = to_np(p.map_to_direction(face, uv))
        jit = np.column_stack([np.array(face), np.array(uv.x), np.array(uv.y), back,
                               np.array(p.jacobian(face, uv))])
        got = np.array(scalar[name])
        np.testing.assert_array_equal(got[:, 0], jit[:, 0], err_msg=name)
        np.testing.assert_allclose(got[:, 1:], jit[:, 1:], rtol=1e-5, atol=1e-5, err_msg=name)


# ------------------------------------------------- 8: every fact stated
def test_8_every_parameterization_states_every_fact():
    """No fact that compare, the samplers or the plugins read has a default: each
    registered class states it. Control: a new class that forgets them is named, with
    each fact it forgets, at registration."""
    from mi_envmap.param import _check_facts
    from mi_envmap.param.base import STATED_FACTS, Parameterization, unstated_facts

    for name, p in PARAMETERIZATIONS.items():
        assert unstated_facts(type(p)) == [], name

    class Forgetful(Parameterization):
        name = "forgetful"
        padding = (1, 1, 1, 1)

    assert unstated_facts(Forgetful) == [f for f in STATED_FACTS if f != "padding"]
    with pytest.raises(TypeError, match="forgetful: invalid_region, .*singular_zone"):
        _check_facts({"forgetful": Forgetful()})
    with pytest.raises(AttributeError):
        Forgetful().singular_zone  # noqa: B018 - nothing to inherit


def stretch_bracket(p, n: int) -> tuple[float, float]:
    """(farthest stretched, nearest unstretched) texel centre from a singular direction
    (rad), over wholly valid texels at N = n; a stretched texel's anisotropy (measured,
    :func:`mi_envmap.measure.analysis.texel_anisotropy`) exceeds STRETCHED_ANISOTROPY."""
    from mi_envmap.measure import analysis
    from mi_envmap.param.base import STRETCHED_ANISOTROPY

    aniso = analysis.texel_anisotropy(p, n)
    face, uv = analysis.texel_centers(p, n)
    dist = np.array(p.singular_distance(p.map_to_direction(face, uv)), dtype=np.float64).reshape(aniso.shape)
    valid = p.texel_wholly_valid(n)
    stretched = valid & (aniso > STRETCHED_ANISOTROPY)
    far = dist[stretched].max() if stretched.any() else 0.0
    return far, dist[valid & ~stretched].min()


@pytest.mark.parametrize("name", NAMES)
def test_8b_singular_zone_is_where_the_texels_are_stretched(name):
    """The stated singular zone separates the texels whose measured anisotropy exceeds
    16 from the rest (sphere 29.0, angular 10.6, lat-long 3.6 degrees; 0 for maps whose
    anisotropy stays below 2.97). Control: half or twice the zone, or the zone of 0 the
    angular map once inherited, falls outside the bracket."""
    p = PARAMETERIZATIONS[name]
    far, near = stretch_bracket(p, 128)
    zone = p.singular_zone
    assert far <= zone <= near, (np.degrees([far, zone, near]))
    assert (zone > 0.0) == (len(p.singular_directions) > 0)
    if zone > 0.0:
        assert far > 0.0 and not far <= 0.5 * zone <= near and not far <= 2.0 * zone <= near
    else:
        assert np.isinf(near)  # no singular direction: nothing is near one
