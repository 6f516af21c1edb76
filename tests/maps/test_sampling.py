"""What the samplers of mi_envmap.maps.sampling prove.

1. every cell's mass is the exact integral of L D over its valid part: on the disc
   layouts against closed forms (Green's theorem: polynomials times sqrt(1 - x^2)),
   elsewhere against a fine quadrature; clipping matters on the rim;
2. no sample is lost: every sample of the disc layouts lies on the disc, rim cells
   included, at N = 2 .. 32;
3. Mitsuba's stock chi-square harness (ChiSquareTest with EmitterAdapter, unmodified)
   accepts every plugin on builtin:test at N = 8 and 32 and on a constant map at the
   smallest N, and rejects a pdf scaled by 1.3;
4. the weights are flat: on upstream's sparse map at N = 32 their max/min is <= 1.10 for
   every plugin (and for envmap); with the Jacobian left out of the in-cell density
   they are not;
5. a disc map whose Jacobian vanishes on the rim (``jacobian_rim_factor``): the cell
   masses are the integrals of L D (1 - r²), the samples follow the density that
   ``eval`` gives (E[h / p] = ∫ h over the disc), and none is lost; the cells wholly on
   the disc, sampled with 2 Newton steps, reach what 12 give to float32 round-off.
6. MIS compensation: the stock harness accepts every plugin with it; the cell sampler
   subtracts the mean per steradian; a constant map is left alone.
7. one kernel for every size: the cell picker picks the cells mi.DiscreteDistribution2D
   picks, and the sampler's and EnvMap's kernels, and a plugin's render, are the same
   kernels (Dr.Jit's kernel history: the same hashes) at two map sizes.
"""

from __future__ import annotations

import gc

import mitsuba as mi
import numpy as np
import pytest
from mitsuba.python.chi2 import ChiSquareTest, EmitterAdapter, SphericalDomain

from mi_envmap import io
from mi_envmap.maps import sampling
from mi_envmap.measure import sample_weights
from mi_envmap.param import PARAMETERIZATIONS, get
from mi_envmap.param.sphere import SphereMap
from mi_envmap.mitsuba.scene import load_dict
from support import launched_kernels

NAMES = list(PARAMETERIZATIONS)
CELL_NAMES = [n for n in NAMES if n != "latlong"]


pytestmark = pytest.mark.usefixtures("registered")


def random_texels(name, n, seed=0):
    return np.random.default_rng(seed).uniform(0.0, 2.0, size=(*get(name).shape(n), 3)).astype(np.float32)


def cell_tables(name, n, texels):
    p = get(name)
    grid = sampling.cell_grid(p, n)
    lum = sampling.node_luminance(p, texels, grid)
    dens = np.broadcast_to(sampling.density_nodes(p, n), lum.shape)
    return p, grid, lum, dens


# 1. exact cell masses --------------------------------------------------------------------------
def _sqrt_moment(n, a):
    """∫_0^a x^n sqrt(1 - x^2) dx, by the recurrence J_n = ((n - 1) J_{n-2} - x^{n-1} c^3) / (n + 2)."""
    c = np.sqrt(np.maximum(1.0 - a * a, 0.0))
    if n == 0:
        return 0.5 * (a * c + np.arcsin(a))
    if n == 1:
        return (1.0 - c ** 3) / 3.0
    return ((n - 1) * _sqrt_moment(n - 2, a) - a ** (n - 1) * c ** 3) / (n + 2)


def _power_moment(n, k, a):
    """∫_0^a x^n (1 - x^2)^(k/2) dx for k = 1, 2, 3."""
    if k == 2:
        return a ** (n + 1) / (n + 1) - a ** (n + 3) / (n + 3)
    if k == 1:
        return _sqrt_moment(n, a)
    return _sqrt_moment(n, a) - _sqrt_moment(n + 2, a)  # (1 - x^2) sqrt(1 - x^2)


def _quadrant(coef, x, y):
    """∫_0^x ∫_0^y sum c_ij X^i Y^j over the unit disc, for 0 <= x, y (Green's theorem on
    the boundary: straight edges and the arc)."""
    x, y = min(x, 1.0), min(y, 1.0)
    rect = lambda a, b: sum(c * a ** (i + 1) / (i + 1) * b ** (j + 1) / (j + 1)  # noqa: E731
                            for (i, j), c in np.ndenumerate(coef))
    if x * x + y * y <= 1.0:
        return rect(x, y)
    corner = np.sqrt(1.0 - y * y)  # where the circle crosses Y = y
    arc = sum(c / (j + 1) * (_power_moment(i, j + 1, x) - _power_moment(i, j + 1, corner))
              for (i, j), c in np.ndenumerate(coef))
    return rect(corner, y) + arc


def disc_rectangle_integral(coef, x0, x1, y0, y1):
    """∫ over [x0, x1] x [y0, y1] ∩ unit disc of sum c_ij x^i y^j (inclusion-exclusion of
    the four origin-anchored corners, each reflected into the first quadrant)."""
    def signed(x, y):
        sx, sy = np.sign(x) or 1.0, np.sign(y) or 1.0
        flipped = coef * np.power(sx, np.arange(coef.shape[0]))[:, None] * np.power(sy, np.arange(coef.shape[1]))[None]
        return sx * sy * _quadrant(flipped, abs(x), abs(y))
    return signed(x1, y1) - signed(x0, y1) - signed(x1, y0) + signed(x0, y0)


def cell_polynomial(l, d, x0, hx, y_top, hy):
    """L D of a cell (local corners 00, 10, 01, 11 of s along x, t downwards in y) as a
    polynomial in the disc coordinates: c[i, j] multiplies x^i y^j."""
    P = np.polynomial.polynomial
    s = np.array([-x0 / hx, 1.0 / hx])          # s = (x - x0) / hx
    t = np.array([y_top / hy, -1.0 / hy])       # t = (y_top - y) / hy

    def bilinear(c):
        one_s, one_t = P.polysub([1.0], s), P.polysub([1.0], t)
        terms = [(c[0], one_s, one_t), (c[1], s, one_t), (c[2], one_s, t), (c[3], s, t)]
        return sum(v * np.outer(a, b) for v, a, b in terms)

    def pad(m):
        out = np.zeros((3, 3))
        out[:m.shape[0], :m.shape[1]] = m
        return out

    lp, dp = pad(bilinear(l)), pad(bilinear(d))
    out = np.zeros((5, 5))
    for (i, j), a in np.ndenumerate(lp):
        out[i:i + 3, j:j + 3] += a * dp
    return out


@pytest.mark.parametrize("name", ["sphere", "paraboloid"])
@pytest.mark.parametrize("n", [2, 3, 8])
def test_1_disc_cell_masses_are_the_closed_forms(name, n):
    p, grid, lum, dens = cell_tables(name, n, random_texels(name, n))
    mass = sampling.piece_masses(p, grid, lum, dens).sum(axis=-1)
    unclipped = np.zeros_like(mass)
    worst = 0.0
    for f, j, i in np.ndindex(mass.shape):
        u0, u1 = grid.lines_u[i], grid.lines_u[i + 1]
        v0, v1 = grid.lines_v[j], grid.lines_v[j + 1]
        corners = lambda a: [a[f, j, i], a[f, j, i + 1], a[f, j + 1, i], a[f, j + 1, i + 1]]  # noqa: E731
        coef = cell_polynomial(corners(lum), corners(dens), 2 * u0 - 1, 2 * (u1 - u0), 1 - 2 * v0, 2 * (v1 - v0))
        # dA_uv = dA_xy / 4
        exact = disc_rectangle_integral(coef, 2 * u0 - 1, 2 * u1 - 1, 1 - 2 * v1, 1 - 2 * v0) / 4.0
        unclipped[f, j, i] = sampling._Patch(corners(lum), corners(dens)).whole_cdf(1.0) * (u1 - u0) * (v1 - v0)
        worst = max(worst, abs(mass[f, j, i] - exact) / mass.max())
    assert worst < 1e-10, worst
    # negative control: the rim cells' masses differ from their unclipped integrals
    rim = ~np.isclose(mass, unclipped, rtol=1e-9, atol=0.0)
    assert rim.any() and np.abs(mass - unclipped)[rim].max() > 1e-3 * mass.max()


@pytest.mark.parametrize("name", ["cube", "octahedral", "equiarea"])
def test_1b_square_cell_masses_are_the_integrals(name):
    n = 4
    p, grid, lum, dens = cell_tables(name, n, random_texels(name, n))
    mass = sampling.piece_masses(p, grid, lum, dens).sum(axis=-1)
    k = 200
    g = (np.arange(k) + 0.5) / k
    s, t = np.meshgrid(g, g)
    for f, j, i in np.ndindex(mass.shape):
        def bil(a):
            return (a[f, j, i] * (1 - s) * (1 - t) + a[f, j, i + 1] * s * (1 - t)
                    + a[f, j + 1, i] * (1 - s) * t + a[f, j + 1, i + 1] * s * t)
        area = (grid.lines_u[i + 1] - grid.lines_u[i]) * (grid.lines_v[j + 1] - grid.lines_v[j])
        assert mass[f, j, i] == pytest.approx(float(np.mean(bil(lum) * bil(dens))) * area, rel=1e-4)
    # the octahedral grid is split at the square's axes, where its Jacobian has a kink
    assert (0.5 in grid.lines_u) == (name == "octahedral")


# 2. nothing lost ------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["sphere", "paraboloid"])
@pytest.mark.parametrize("n", [2, 3, 8, 32])
def test_2_every_sample_lies_on_the_disc(name, n, tmp_path):
    path = str(tmp_path / f"{name}.exr")
    texels = np.ones((*get(name).shape(n), 3), np.float32)
    io.write_map(path, name, texels)
    em = load_dict({"type": f"{name}_envmap", "filename": path})
    stats = sample_weights.weight_statistics(em, 100_000)
    assert stats.wasted == 0.0
    face, uv, pdf = em.sampler.sample(mi.Point2f(*np.random.default_rng(1).random((2, 100_000), dtype=np.float32)))
    p = get(name)
    assert np.all(np.array(p.valid(face, uv))) and np.all(np.array(pdf) > 0.0)
    # the rim cells are sampled (the test sees them): a share of samples in texels that
    # the circle crosses
    col = np.clip((np.array(uv.x) * n).astype(int), 0, n - 1)
    row = np.clip((np.array(uv.y) * n).astype(int), 0, n - 1)
    partial = p.texel_valid(n) & ~p.texel_wholly_valid(n)
    assert partial[np.array(face), row, col].mean() > 0.5 / n
    del em


# 3. the stock chi-square harness ----------------------------------------------------------------
def smallest(name):
    return 3 if name == "latlong" else 2


CHI2_CASES = [(name, source, n) for name in NAMES for source, n in
              (("builtin:test", 8), ("builtin:test", 32), ("constant", smallest(name)))]


def stock_chi2(name, source, n, tmp_path, scale=1.0):
    if source == "constant":
        path = str(tmp_path / f"{name}.exr")
        texels = np.ones((*get(name).shape(n), 3), np.float32)
        texels[~get(name).texel_valid(n)] = 0.0
        io.write_map(path, name, texels)
        spec = {"type": f"{name}_envmap", "filename": path}
    else:
        spec = {"type": f"{name}_envmap", "source": source, "resolution": n}
    sample_func, pdf_func = EmitterAdapter(f"{name}_envmap", spec)
    chi2 = ChiSquareTest(domain=SphericalDomain(), sample_func=sample_func,
                         pdf_func=pdf_func if scale == 1.0 else (lambda wo: pdf_func(wo) * scale),
                         sample_dim=2, ires=32)
    return chi2.run(significance_level=0.01, test_count=len(CHI2_CASES), quiet=True), chi2


@pytest.mark.parametrize("name,source,n", CHI2_CASES, ids=[f"{a}-{b.split(':')[-1]}-{c}" for a, b, c in CHI2_CASES])
def test_3_stock_chi2_accepts_every_plugin(name, source, n, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # a failing run writes chi2_data.py into the working folder
    ok, chi2 = stock_chi2(name, source, n, tmp_path)
    assert ok, chi2.messages


@pytest.mark.parametrize("name", NAMES)
def test_3b_stock_chi2_rejects_a_scaled_pdf(name, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    ok, chi2 = stock_chi2(name, "builtin:test", 8, tmp_path, scale=1.3)
    assert not ok


# 4. flat weights --------------------------------------------------------------------------------
def test_4_weights_are_flat_on_the_sparse_map():
    table = sample_weights.weight_table("sparse", 32)
    assert set(table) == {"envmap", *(f"{n}_envmap" for n in NAMES)}
    for name, stats in table.items():
        assert stats.spread <= 1.10, (name, stats)
        assert stats.wasted == 0.0, (name, stats)
    # lat-long is Mitsuba's warp on its bake: envmap of the 64 x 32 bake, sample for sample
    assert table["envmap"].spread == pytest.approx(1.0216, abs=1e-3)  # upstream bounds it by 0.02 / 0.018


def test_4b_without_the_jacobian_in_the_density_the_weights_spread(monkeypatch):
    """Negative control: D = 1 (the density follows L alone) lets the weights follow J."""
    real = sampling.density_nodes
    monkeypatch.setattr(sampling, "density_nodes", lambda param, n: np.ones_like(real(param, n)))
    table = sample_weights.weight_table("sparse", 32)
    for name in ("paraboloid", "cube", "octahedral"):
        assert table[f"{name}_envmap"].spread > 1.10, (name, table[f"{name}_envmap"])


# 5. the rim factor --------------------------------------------------------------------------------
class RimFactorDisc(SphereMap):
    """The sphere map's disc and texels with a density that vanishes on the rim: D = 16
    continued, times 1 - r² taken exactly (what the sampler sees of such a map)."""

    jacobian_rim_factor = True


def rim_factor_sampler(n, seed=0):
    p = RimFactorDisc()
    return p, sampling.CellSampler(p, random_texels("sphere", n, seed))


@pytest.mark.parametrize("n", [2, 3, 8])
def test_5_rim_factor_cell_masses_are_the_integrals(n):
    p, sampler = rim_factor_sampler(n)
    grid = sampler.grid
    lum = sampling.node_luminance(p, random_texels("sphere", n, 0), grid)
    dens = np.broadcast_to(sampling.density_nodes(p, n), lum.shape)
    mass = sampling.piece_masses(p, grid, lum, dens).sum(axis=-1)[0]
    # midpoint quadrature of bilinear(L) bilinear(D) (1 - r²) over each cell's disc part
    k = 400
    for j in range(grid.shape[0]):
        for i in range(grid.shape[1]):
            u0, u1 = grid.lines_u[i], grid.lines_u[i + 1]
            v0, v1 = grid.lines_v[j], grid.lines_v[j + 1]
            s, t = np.meshgrid((np.arange(k) + 0.5) / k, (np.arange(k) + 0.5) / k)
            x, y = 2 * (u0 + s * (u1 - u0)) - 1, 2 * (v0 + t * (v1 - v0)) - 1
            q = np.maximum(1 - x * x - y * y, 0.0)
            bil = lambda c: (c[j, i] * (1 - s) + c[j, i + 1] * s) * (1 - t) + (c[j + 1, i] * (1 - s) + c[j + 1, i + 1] * s) * t  # noqa: E731
            ref = np.mean(bil(lum[0]) * bil(dens[0]) * q) * (u1 - u0) * (v1 - v0)
            assert mass[j, i] == pytest.approx(ref, rel=2e-3, abs=1e-7 * mass.sum()), (n, j, i)


@pytest.mark.parametrize("n", [2, 8])
def test_5b_rim_factor_samples_follow_the_density(n):
    p, sampler = rim_factor_sampler(n, seed=1)
    count = 1_000_000
    rs = np.random.default_rng(5).random((2, count), dtype=np.float32)
    face, uv, pdf = sampler.sample(mi.Point2f(rs[0], rs[1]))
    pdf = np.array(pdf, dtype=np.float64)
    assert np.all(np.array(p.valid(face, uv))) and np.all(pdf > 0.0)
    np.testing.assert_allclose(pdf, np.array(sampler.eval(face, uv), dtype=np.float64), rtol=2e-4)
    x, y = 2 * np.array(uv.x, dtype=np.float64) - 1, 2 * np.array(uv.y, dtype=np.float64) - 1
    for h, integral in ((np.ones_like(x), np.pi / 4), (x * x, np.pi / 16), (1 - x * x - y * y, np.pi / 8)):
        estimate = np.mean(h / pdf)
        error = np.std(h / pdf) / np.sqrt(count)
        assert abs(estimate - integral) < 5 * error + 1e-4 * integral, (n, integral, estimate, error)
    # negative control: samples drawn without the rim factor (the sphere map's sampler on
    # the same texels) do not follow this density
    plain = sampling.CellSampler(get("sphere"), random_texels("sphere", n, 1))
    face, uv, _ = plain.sample(mi.Point2f(rs[0], rs[1]))
    assert abs(np.mean(1.0 / np.array(sampler.eval(face, uv), dtype=np.float64)) - np.pi / 4) > 0.1


@pytest.mark.parametrize("name", ["angular", "rim-factor disc"])
def test_5c_rim_factor_whole_cells_reach_round_off(name):
    """Most samples at N = 32 (3 in 4 on random texels) fall in whole cells, sampled
    with the few Newton steps: their points are those of 12 steps to a few float32 steps
    of uv; 0 steps (the inverse of L alone) miss by far more (negative control)."""
    n = 32
    p = get(name) if name == "angular" else RimFactorDisc()
    sampler = sampling.CellSampler(p, random_texels("sphere", n, 2))
    rs = np.random.default_rng(7).random((2, 200_000), dtype=np.float32)
    sample = mi.Point2f(rs[0], rs[1])
    cell, _, _ = sampler._distr.sample(sample)
    short_way = ~np.array(sampler._long_way)[np.array(cell.y * sampler.cols + cell.x)]
    assert short_way.mean() > 0.6

    def points(steps):
        sampler._steps = steps
        _, uv, _ = sampler.sample(sample)
        return np.stack([np.array(uv.x, np.float64), np.array(uv.y, np.float64)])[:, short_way]

    few, exact, none = points(sampling._FEW_NEWTON_STEPS), points(12), points(0)
    assert np.abs(few - exact).max() < 4 * 2.0 ** -24
    assert np.abs(none - exact).max() > 1e-3 / n


# 6. MIS compensation ------------------------------------------------------------------------------
@pytest.mark.parametrize("name", NAMES)
def test_6_stock_chi2_accepts_every_plugin_with_mis_compensation(name, monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)
    spec = {"type": f"{name}_envmap", "source": "builtin:test", "resolution": 8, "mis_compensation": True}
    emitter = load_dict(spec)
    assert emitter.sampler.compensation > 0.0  # builtin:test is far from constant: compensated
    del emitter
    sample_func, pdf_func = EmitterAdapter(f"{name}_envmap", spec)
    chi2 = ChiSquareTest(domain=SphericalDomain(), sample_func=sample_func, pdf_func=pdf_func,
                         sample_dim=2, ires=32)
    assert chi2.run(significance_level=0.01, test_count=len(NAMES), quiet=True), chi2.messages


@pytest.mark.parametrize("name", CELL_NAMES)
def test_6b_cell_compensation_subtracts_the_mean_per_steradian(name):
    """The density with compensation is max(L - c, 0) D / total', c the solid-angle mean
    of the bilinear luminance (piece masses of L over those of 1); without, L D / total."""
    p, n = get(name), 8
    texels = random_texels(name, n, seed=3) ** 3
    grid = sampling.cell_grid(p, n)
    lum = sampling.node_luminance(p, texels, grid)
    dens = sampling.density_nodes(p, n)
    mean = sampling.piece_masses(p, grid, lum, dens).sum() / sampling.piece_masses(p, grid, np.ones_like(lum), dens).sum()
    plain, compensated = sampling.CellSampler(p, texels), sampling.CellSampler(p, texels, mis_compensation=True)
    assert plain.compensation == 0.0
    assert compensated.compensation == pytest.approx(mean, rel=1e-12)
    # at the texel centres (cell corners) the density ratio is max(L - c, 0) / L times a constant
    u, v = p.texel_centers_uv(p.face_shape(n))
    faces = np.repeat(np.arange(p.face_count), u.size)
    uv = mi.Point2f(np.tile(u.ravel(), p.face_count), np.tile(v.ravel(), p.face_count))
    face = mi.UInt32(faces.astype(np.uint32))
    keep = np.array(p.valid(face, uv)) & (np.array(plain.eval(face, uv)) > 0)
    ratio = (np.array(compensated.eval(face, uv)) / np.maximum(np.array(plain.eval(face, uv)), 1e-30))[keep]
    lum_centre = sampling.luminance(texels).reshape(-1).astype(np.float64)[keep]
    expected = np.maximum(lum_centre - mean, 0.0) / lum_centre
    scale = plain.total / compensated.total
    assert np.allclose(ratio, expected * scale, rtol=2e-4, atol=1e-6)
    assert (ratio == 0).mean() > 0.3  # the dim half is left to BSDF sampling


def test_6c_a_constant_map_is_not_compensated():
    for name in NAMES:
        p = get(name)
        texels = np.ones((*p.shape(8), 3), np.float32)
        assert sampling.make_sampler(p, texels, mis_compensation=True).compensation == 0.0, name


# 7. one kernel for every size ------------------------------------------------------------------------
def test_7_cell_picker_picks_what_discrete_distribution_2d_picks():
    """The same cell for 100,000 random samples (rows and columns without mass included),
    never one without mass; the reused sample within 1e-3 (float32 CDFs summed in another
    order); the picker of the transposed masses picks other cells (negative control)."""
    rng = np.random.default_rng(3)
    mass = rng.random((150, 25)) ** 4
    mass[rng.random(mass.shape) < 0.3] = 0.0
    mass[-1], mass[:, -1] = 0.0, 0.0
    r = rng.random((2, 100_000), dtype=np.float32)
    sample = mi.Point2f(r[0], r[1])
    want, _, want_reused = mi.DiscreteDistribution2D(mass.astype(np.float32)).sample(sample)
    got, _, got_reused = sampling.CellPicker(mass).sample(sample)
    want, got = np.array(want), np.array(got)
    assert np.array_equal(got, want)
    assert (mass[got[1], got[0]] > 0.0).all()
    assert np.abs(np.array(got_reused) - np.array(want_reused)).max() < 1e-3
    other = np.array(sampling.CellPicker(np.ascontiguousarray(mass.T)).sample(sample)[0])[::-1]
    assert (other != want).any(axis=0).mean() > 0.5


@pytest.mark.parametrize("name", ["cube", "paraboloid"])
def test_7b_one_kernel_samples_and_looks_up_maps_of_every_size(name):
    """A sampler's sample and eval and an EnvMap's bilinear lookup at N = 32 launch the
    kernels they launch at N = 48: no size is a constant in them. Control: a lookup times
    a new Python float (a constant in the kernel) launches another kernel."""
    from mi_envmap.maps.envmap import EnvMap

    rs = np.random.default_rng(5).random((2, 4096), dtype=np.float32)

    def kernels(n, factor=None):
        texels = random_texels(name, n)
        sampler, env = sampling.CellSampler(get(name), texels), EnvMap(name, texels)

        def run():
            face, uv, pdf = sampler.sample(mi.Point2f(rs[0], rs[1]))
            value = env.lookup_map(face, uv)
            return pdf, sampler.eval(face, uv), value if factor is None else value * factor

        return launched_kernels(run)

    first = kernels(32)
    assert first and kernels(48) == first
    assert kernels(32, factor=float(np.random.default_rng().uniform(2.0, 3.0))) != first


def test_7c_one_render_kernel_for_two_budgets_frames_and_scales():
    """cube_envmap renders a scene with the same kernels at N = 32 and at N = 48 with
    another to_world and scale. Control: with another filter (nearest) they differ."""
    import drjit as dr

    def kernels(n, angle, scale, filt="bilinear"):
        scene = load_dict({
            "type": "scene", "integrator": {"type": "path", "max_depth": 2},
            "sensor": {"type": "perspective", "film": {"type": "hdrfilm", "width": 8, "height": 8},
                       "sampler": {"type": "independent", "sample_count": 2}},
            "ball": {"type": "sphere", "center": [0, 0, -4], "bsdf": {"type": "diffuse"}},
            "env": {"type": "cube_envmap", "source": "builtin:test", "resolution": n, "filter": filt,
                    "scale": scale, "to_world": mi.ScalarTransform4f().rotate([0, 1, 0], angle)}})
        dr.eval()
        found = launched_kernels(lambda: mi.render(scene, seed=n))
        del scene
        gc.collect()
        return found

    first = kernels(32, 10.0, 1.0)
    assert kernels(48, 35.0, 1.5) == first
    assert kernels(48, 35.0, 1.5, "nearest") != first
