"""What the polycube maps prove (mi_envmap.polycube, mi_envmap/plugins/polycube_texture.py).

1. the cells: a sphere at a coarse cell is one cube, a box is its block of cells;
   cubes touching only along an edge or at a vertex are found and repaired into a
   2-manifold (deterministically), and the unrepaired cells fail the manifold check;
2. the surface: every square's neighbour across an edge sees it back across the same
   edge with the opposite rotation, and points carried across an edge stay the same
   3-D point; the torus's polycube has Euler characteristic 0 (genus 1), the committed
   bracket 2 and the double torus -2, all 2-manifold;
3. the map: every vertex lands on the surface; no triangle folds on the committed shapes
   (and a mirrored mesh folds everywhere: the check can fail), nor on the torus at a
   finer and a coarser cell, where the map without the cones' embedding or without the
   strays' repair, and without untangling, folds; meshes made outside the project
   (trimesh's, a noisy sphere) map without folds and with density > 0 at their default
   cell, the rounded box too, which folds without the fans' spread and untangling; a
   cell whose map cannot unfold (the genus-2 shape's holes closed) is refused in one
   line, or another cell is found and named; (slow) every mesh of
   ``shapes.user_meshes`` maps without folds near its default cell, or is refused;
4. lookups: bilinear filtering shows no jump across square edges beyond the interior
   jump, at level 0 and at a coarse mip level, while seamless=False jumps by the
   neighbouring-texel step; around every vertex, whatever its number of squares, all
   squares agree;
5. baking: every texel lies on the mapped surface (zero wasted texels; a mesh with a
   hole leaves texels uncovered), the baked texture reproduces the function at the mesh
   vertices, texel density integrates to the texel count and stays within the stated
   bound on the torus;
6. files and the plugin: the outputs load in Mitsuba with their attributes, the
   description reads back, a non-empty folder is refused; the plugin renders a 16 x 16
   scene that matches a direct lookup and rejects bad input with one clear line;
7. (slow) the committed shapes are what the script writes.
"""

from __future__ import annotations

import functools
import json

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

from mi_envmap import io
from mi_envmap import polycube as pc
from mi_envmap.errors import InputError
from mi_envmap.mitsuba.registry import register
from mi_envmap.polycube import cones, files, mapping, shapes, tiles, untangle
from mi_envmap.polycube.surface import EDGE_CENTRES
from mi_envmap.polycube.voxelize import Voxels, nonmanifold_blocks, nonmanifold_edges, repair
from mi_envmap.mitsuba.scene import load_dict
from support import ROOT

MESHES = ROOT / "scenes" / "meshes"
#: Cell sizes of the committed shapes (world units; the shapes are about 2 across).
CELLS = {"torus": 0.2, "bracket": 0.25, "double_torus": 0.2}
#: Density bound on the torus at cell 0.2 (measured: max/min 65, p99/p1 7.6 with
#: 20 000 samples): stated with a margin, as p99/p1 (the extremes sit on a handful of
#: stretched triangles at the polycube's corners).
TORUS_DENSITY_P99_OVER_P1 = 10.0


def pattern(p: mi.Point3f) -> mi.Color3f:
    """A smooth colour function of world position (range [0.05, 0.95])."""
    return mi.Color3f(0.5 + 0.45 * dr.sin(7.0 * p.x + 0.3), 0.5 + 0.45 * dr.sin(6.0 * p.y + 1.7),
                      0.5 + 0.45 * dr.sin(8.0 * p.z + 2.9))


pytestmark = pytest.mark.usefixtures("collected")


@pytest.fixture(scope="module")
def built():
    return {name: pc.build(MESHES / shapes.shape_files(name)[0], cell) for name, cell in CELLS.items()}


@pytest.fixture(scope="module")
def torus_texture(built):
    t, report = built["torus"].bake(pattern, 8, 2)
    return t, report


def _cells(solid) -> Voxels:
    solid = np.asarray(solid, dtype=bool)
    return Voxels(solid, solid.astype(float), np.zeros(3), 1.0, {})


def _write_mesh(tmp_path, mesh, name="m.ply"):
    path = tmp_path / name
    mesh.export(str(path))
    return path


# --------------------------------------------------------------------- 1 cells
def test_1_sphere_is_one_cube_and_a_box_its_block(tmp_path):
    import trimesh
    sphere = pc.build(_write_mesh(tmp_path, trimesh.creation.icosphere(3, 1.0), "s.ply"), 2.0)
    assert sphere.voxels.solid.sum() == 1 and sphere.surface.count == 6
    assert sphere.surface.euler_characteristic() == 2 and sphere.surface.is_manifold()
    assert sphere.report()["fold_overs"] == 0
    box = pc.build(_write_mesh(tmp_path, trimesh.creation.box([1.0, 1.0, 2.0]), "b.ply"), 0.5)
    lo = np.argwhere(box.voxels.solid).min(axis=0)
    hi = np.argwhere(box.voxels.solid).max(axis=0)
    assert box.voxels.solid.sum() == 16 and tuple(hi - lo + 1) == (2, 2, 4)
    assert box.surface.count == 2 * (4 + 8 + 8) and box.surface.euler_characteristic() == 2


@pytest.mark.parametrize("cells", [[(1, 1, 1), (2, 2, 1)],             # along an edge only
                                   [(1, 1, 1), (2, 2, 2)],             # at a vertex only
                                   [(1, 1, 1), (2, 1, 1), (2, 2, 2), (1, 2, 2)]])
def test_1b_touching_cubes_are_repaired(cells):
    solid = np.zeros((5, 5, 5), dtype=bool)
    solid[tuple(np.array(cells).T)] = True
    assert len(nonmanifold_blocks(solid)) + len(nonmanifold_edges(solid)) > 0
    broken = pc.Surface.from_voxels(_cells(solid))
    assert not broken.is_manifold()                          # the check can fail
    fraction = np.random.default_rng(0).random(solid.shape)
    fixed, repairs = repair(solid, fraction)
    again, _ = repair(solid, fraction)
    assert np.array_equal(fixed, again)                      # deterministic
    assert repairs["manifold_cells"] >= 1 and (fixed >= solid).all()   # cells added only
    assert len(nonmanifold_blocks(fixed)) == len(nonmanifold_edges(fixed)) == 0
    assert repairs["manifold_cells"] <= 3                    # a local fix, not a flood
    surface = pc.Surface.from_voxels(_cells(fixed))
    assert surface.is_manifold() and surface.euler_characteristic() == 2


def test_1c_a_mesh_with_a_hole_is_refused(tmp_path):
    import trimesh
    box = trimesh.creation.box([1.0, 1.0, 1.0])
    open_box = trimesh.Trimesh(box.vertices, box.faces[1:], process=False)
    with pytest.raises(InputError, match="not closed"):
        pc.build(_write_mesh(tmp_path, open_box), 0.5)
    with pytest.raises(InputError, match="no such mesh file"):
        pc.build(tmp_path / "none.ply", 0.5)
    with pytest.raises(InputError, match="cell size"):
        pc.build(_write_mesh(tmp_path, box, "b.ply"), -1.0)


# ------------------------------------------------------------------- 2 surface
def test_2_adjacency_is_symmetric_and_carries_points(built):
    s = built["torus"].surface
    q = np.repeat(np.arange(s.count), 4)
    k = np.tile(np.arange(4), s.count)
    nb, back = s.neighbour[q, k], s.neighbour_edge[q, k]
    assert np.array_equal(s.neighbour[nb, back], q)
    assert np.array_equal(s.neighbour_edge[nb, back], k)
    assert np.array_equal((s.rotation[nb, back] + s.rotation[q, k]) % 4, np.zeros_like(q))
    # a point on the edge is the same grid point seen from both squares
    along = np.random.default_rng(1).random(len(q))
    on_edge = np.where((k < 2)[:, None], np.stack([k.astype(float), along], 1),
                       np.stack([along, (k - 2).astype(float)], 1))
    q2, st2 = s.across(q, on_edge + 1e-9 * (EDGE_CENTRES[k] - 0.5))
    assert np.allclose(s.point(q, on_edge), s.point(q2, st2), atol=1e-6)
    assert np.array_equal(q2, nb)


@pytest.mark.parametrize("name, chi", [("torus", 0), ("bracket", 2), ("double_torus", -2)])
def test_2b_genus_of_the_committed_shapes(built, name, chi):
    s = built[name].surface
    assert s.euler_characteristic() == chi
    assert s.is_manifold()
    assert np.all(s.edge_valence() == 2)


# ----------------------------------------------------------------------- 3 map
def test_3_vertices_land_on_the_surface(built):
    r = built["torus"]
    square, st, valid = r.surface.project(mi.Point3f(r.images.T.astype(np.float32)))
    assert np.array(valid).all()
    back = r.surface.point(np.array(square, dtype=np.int64), np.array(st, dtype=np.float64).T)
    assert np.abs(back - r.images).max() < 1e-5
    # and near the mesh: within a cell and a half of each vertex (grid units)
    assert np.linalg.norm(r.voxels.to_grid(r.mesh.vertices) - r.images, axis=1).max() < 1.5


@pytest.mark.parametrize("name", list(CELLS))
def test_3b_no_fold_overs_on_the_committed_shapes(built, name):
    r = built[name]
    assert r.report()["fold_overs"] == 0
    assert not mapping.folded_triangles(r.surface, r.images, r.mesh.faces).any()


def test_3c_a_mirrored_mesh_folds_everywhere(built):
    r = built["torus"]
    mirrored = r.mesh.faces[:, ::-1]
    assert mapping.folded_triangles(r.surface, r.images, mirrored).mean() > 0.99


def _no_untangling(monkeypatch):
    """Switch the untangling step off (the control of every test that it removes folds)."""
    monkeypatch.setattr(untangle, "untangle", lambda surface, images, *args, **kwargs: (images, 0))


@pytest.mark.parametrize("cell, switch_off, folds_without", [(0.1, ("cones", "REGION_REACH", 0.0), 50),
                                                              (0.4, ("mapping", "STRAY", np.inf), 10)])
def test_3e_the_torus_at_other_cells_does_not_fold(cell, switch_off, folds_without, monkeypatch):
    """The torus at cell 0.1 (mesh edges about a cell long: each cone's region reaches
    beyond its squares) and at 0.4 (normals that meet the far side of the tube) maps
    without a fold; without the cones' regions (only the pinned vertices) or without
    the strays' repair, and without the untangling step (which removes those folds
    too), it folds."""
    mesh = MESHES / shapes.shape_files("torus")[0]
    assert pc.build(mesh, cell).report()["fold_overs"] == 0
    module, name, value = switch_off
    monkeypatch.setattr({"cones": cones, "mapping": mapping}[module], name, value)
    _no_untangling(monkeypatch)
    assert pc.build(mesh, cell, max_rounds=20).report()["fold_overs"] > folds_without


def _density_at_samples(result, count: int = 20000):
    tri, bary = result.surface_samples(count, seed=3)
    return result.texel_density(1, tri, bary)


@functools.cache
def _made_elsewhere(fine: bool) -> dict:
    """:func:`shapes.user_meshes`, made once per test process (the fine torus takes seconds)."""
    return shapes.user_meshes(fine)


def _user_mesh(tmp_path, name, fine=False):
    path = tmp_path / f"{name}.ply"
    _made_elsewhere(fine)[name].export(str(path), encoding="binary", include_attributes=True)
    return path


@pytest.mark.parametrize("name", ["trimesh_icosphere", "noisy_sphere_0.01"])
def test_3f_meshes_made_elsewhere_map_without_folds_at_the_default_cell(tmp_path, name):
    """Meshes made outside the project (trimesh's primitives, a scanned-like noisy
    sphere) at their default cell: no triangle folds at any test point, and the texel
    density is > 0 everywhere sampled (a finite max / min)."""
    path = _user_mesh(tmp_path, name)
    r = pc.fold_free(path, search=False)
    assert r.voxels.cell_size == pytest.approx(pc.default_cell(pc.read_mesh(path)))
    assert not r.folded.any() and r.report()["fold_overs"] == 0
    rho = _density_at_samples(r)
    assert rho.min() > 0 and np.isfinite(rho.max() / rho.min())


def test_3g_fans_spread_and_untangling_remove_the_folds_at_cone_points(monkeypatch):
    """The rounded box at its default cell (0.1): no fold and density > 0 everywhere
    sampled; without the fans' spread and the untangling step, triangles next to the
    cone points of its corners fold or collapse (density 0 in slivers that three points
    near the corners and the centroid, the earlier check, did not see)."""
    mesh = ROOT / "scenes" / "meshes" / "rounded_box.ply"
    cell = pc.default_cell(pc.read_mesh(mesh))
    r = pc.build(mesh, cell)
    assert not r.folded.any() and _density_at_samples(r).min() > 0
    monkeypatch.setattr(cones, "spread", lambda xy, movable: xy)
    _no_untangling(monkeypatch)
    assert pc.build(mesh, cell).folded.sum() > 5


def test_3h_a_map_that_cannot_unfold_is_refused_or_moved_to_another_cell():
    """The genus-2 shape at cell 0.25, where the cells close its holes (a polycube of genus
    0: no map without folds): asked for that cell alone, one line; searching, the
    nearest cell whose map does not fold, which the result names."""
    mesh = MESHES / shapes.shape_files("double_torus")[0]
    with pytest.raises(InputError, match=r"folds at cell \(triangles that fold\) 0.25 \(\d+\); give another"):
        pc.fold_free(mesh, 0.25, search=False)
    r = pc.fold_free(mesh, 0.25)
    assert not r.folded.any() and r.cells_that_fold == [0.25] and r.voxels.cell_size != 0.25
    assert r.surface.euler_characteristic() == -2 and r.report()["cells_that_fold"] == [0.25]


#: Meshes of :func:`shapes.user_meshes` whose triangles are large against every cell
#: near the default (their interpolated coordinate leaves the half-cell band where the
#: projection is continuous): refused (measured, ``scripts/polycube_folds.py``).
LARGE_TRIANGLES = {"trimesh_box", "trimesh_cone", "trimesh_cylinder", "trimesh_annulus"}


@pytest.mark.slow
@pytest.mark.parametrize("name", list(_made_elsewhere(fine=True)))
def test_3i_every_mesh_made_elsewhere_maps_without_folds(tmp_path, name):
    """(slow) Every mesh of :func:`shapes.user_meshes` (the torus of the issue, R = 1,
    r = 0.35, 96 x 48 quads, among them): a map without folds and with density > 0 at
    the default cell or a cell near it; those of :data:`LARGE_TRIANGLES` refused in one
    line."""
    path = _user_mesh(tmp_path, name, fine=True)
    if name in LARGE_TRIANGLES:
        with pytest.raises(InputError, match="folds at every cell tried") as refused:
            pc.fold_free(path)
        assert "\n" not in str(refused.value)
        return
    r = pc.fold_free(path)
    assert not r.folded.any()
    assert _density_at_samples(r).min() > 0


def _octant_face_points(surface, per: int, seed: int, between_blocks: bool):
    """``per`` random points on every face of every octant around every polycube vertex,
    and the face's normal axis (unit vectors): the faces through the vertex (between
    the octants of two cells of its block) or, ``between_blocks``, those half a cell
    from it (between two vertices' blocks, inside one cell)."""
    rng = np.random.default_rng(seed)
    lattice = surface.lattice
    vertex = np.repeat(np.arange(len(lattice)), 24 * per)
    octant = np.tile(np.repeat(np.arange(8), 3 * per), len(lattice))
    axis = np.tile(np.repeat(np.arange(3), per), 8 * len(lattice))
    side = np.where((octant[:, None] >> np.arange(3)) & 1, 1.0, -1.0)
    w = rng.uniform(0.0, 0.5, (len(vertex), 3))
    w[np.arange(len(vertex)), axis] = 0.5 if between_blocks else 0.0
    return lattice[vertex] + side * w, np.eye(3)[axis]


def _face_breaks(surface, between_blocks: bool, eps: float = 1e-5) -> tuple[int, int]:
    """(points checked, points whose two sides project more than 1e-3 apart): octant
    face points within 0.45 (grid units) of the surface, each projected from both
    sides of its face (± eps), where both sides are valid."""
    q, e = _octant_face_points(surface, 16, 7, between_blocks)
    near = np.linalg.norm(mapping.closest_points(surface, q) - q, axis=1) < 0.45
    sides = []
    for sign in (-1.0, 1.0):
        square, st, valid = surface.project(mi.Point3f((q + sign * eps * e).T.astype(np.float32)))
        sides.append((surface.point(np.array(square, dtype=np.int64), np.array(st, dtype=np.float64).T),
                      np.array(valid, dtype=bool)))
    (a, valid_a), (b, valid_b) = sides
    checked = near & valid_a & valid_b
    return int(checked.sum()), int((checked & (np.linalg.norm(a - b, axis=1) > 1e-3)).sum())


@pytest.mark.parametrize("name", list(CELLS))
def test_3d_projection_is_continuous_across_every_octant_face(built, name, monkeypatch):
    """Both sides of every octant face of every vertex configuration of the committed
    shapes project to the same surface point, the notches (5 squares: 3 solid cells in
    an L) included; the core's projection, which ignores the notch's bare edge (the
    cells beside it project orthogonally), breaks there."""
    from mi_envmap.polycube import surface as surface_module
    s = built[name].surface
    assert 5 in np.bincount(s.corner_vertex.ravel())          # notch vertices are there
    for between_blocks in (False, True):
        checked, broken = _face_breaks(s, between_blocks)
        assert checked > 5000 and broken == 0, (between_blocks, checked, broken)
    projection = surface_module._octant_projection

    def ignoring_bare_edges(w, faces, edges):
        held = [(faces[(k + 1) % 3] >= 0) | (faces[(k + 2) % 3] >= 0) for k in range(3)]
        return projection(w, faces, [dr.select(h, e, -1) for e, h in zip(edges, held)])

    monkeypatch.setattr(surface_module, "_octant_projection", ignoring_bare_edges)
    assert _face_breaks(s, False)[1] > 10


# -------------------------------------------------------------------- 4 lookups
@pytest.mark.parametrize("level", [0, 2])
def test_4_no_jump_across_square_edges(torus_texture, built, level):
    tex = pc.PackedTexture(built["torus"].surface, torus_texture[0])
    j = tiles.edge_jumps(tex, 2048, level=level)
    assert j["edge_texel"].mean() > 0.02                     # the texels do differ there
    assert j["edge"].max() <= 1.5 * j["interior"].max()
    assert j["edge"].mean() < 0.01 * j["edge_texel"].mean()
    clamped = tiles.edge_jumps(pc.PackedTexture(built["torus"].surface, torus_texture[0], False),
                               2048, level=level)
    assert clamped["edge"].mean() > 0.5 * clamped["edge_texel"].mean()
    assert clamped["edge"].mean() > 100 * j["edge"].mean()


def test_4a_no_jump_anywhere_on_the_mesh(torus_texture, built):
    """The chain a renderer runs (interpolated per-vertex coordinate, projection onto the
    polycube, seamless lookup) has no jump at any mesh point: random steps of 1e-3 in
    barycentrics over the whole torus stay at the gradient's size, while the clamped
    control jumps where the steps cross square edges."""
    r = built["torus"]
    tri, bary = r.surface_samples(50000, seed=1)
    rng = np.random.default_rng(2)
    step = rng.normal(size=bary.shape)
    step -= step.mean(axis=1, keepdims=True)
    moved = bary + 1e-3 * step / np.linalg.norm(step, axis=1, keepdims=True)
    keep = (moved > 0).all(axis=1)
    worst = {}
    for seamless in (True, False):
        tex = pc.PackedTexture(r.surface, torus_texture[0], seamless)
        vals = []
        for b in (bary[keep], moved[keep]):
            q = np.einsum("ki,kij->kj", b, r.images[r.mesh.faces[tri[keep]]])
            v, valid = tex.lookup_point(mi.Point3f(q.T.astype(np.float32)))
            assert np.array(valid).all()
            vals.append(np.array(v, dtype=np.float64).T)
        worst[seamless] = np.linalg.norm(vals[0] - vals[1], axis=1).max()
    assert worst[True] < 2e-3, worst
    assert worst[False] > 0.02, worst


def test_4a2_edge_samples_are_mesh_points_across_square_edges(built):
    r = built["torus"]
    p, n, a = r.edge_samples(512, seed=5)
    assert len(p) > 500
    assert np.allclose(np.linalg.norm(a, axis=1), 1.0) and np.abs((a * n).sum(1)).max() < 1e-5
    # on the torus (major radius 0.7, tube 0.3 about +Y): distance to the tube's core
    core = np.hypot(np.hypot(p[:, 0], p[:, 2]) - 0.7, p[:, 1])
    assert np.abs(core - 0.3).max() < 0.01
    # and the polycube images of the two sides lie on different squares
    sa, sta, sb, stb = tiles.edge_points(r.surface, 512, 1e-3, 5)
    assert np.all(sa != sb)


def test_4b_every_vertex_is_continuous_whatever_its_valence(torus_texture, built):
    s = built["torus"].surface
    tex = pc.PackedTexture(s, torus_texture[0])
    eps = 1e-4
    corner = tiles.CORNERS.astype(float)
    inward = np.where(corner > 0.5, 1.0 - eps, eps)          # a hair inside each corner
    q = np.repeat(np.arange(s.count), 4)
    st = np.tile(inward, (s.count, 1))
    vals = tiles._values(tex, q, st, "bilinear", 0)
    vertex = s.corner_vertex.ravel()
    spread = np.zeros(len(s.lattice))
    for ch in range(3):
        hi = np.full(len(s.lattice), -np.inf)
        lo = np.full(len(s.lattice), np.inf)
        np.maximum.at(hi, vertex, vals[:, ch])
        np.minimum.at(lo, vertex, vals[:, ch])
        spread = np.maximum(spread, hi - lo)
    valence = np.bincount(vertex)
    assert set(valence) >= {3, 4, 5}
    assert spread.max() < 2e-3, spread.max()
    clamped = pc.PackedTexture(s, torus_texture[0], False)
    vals = tiles._values(clamped, q, st, "bilinear", 0)
    hi = np.full(len(s.lattice), -np.inf)
    np.maximum.at(hi, vertex, vals[:, 0])
    lo = np.full(len(s.lattice), np.inf)
    np.minimum.at(lo, vertex, vals[:, 0])
    assert (hi - lo).max() > 20 * spread.max()


def test_4c_nearest_is_a_stored_texel_and_mipmap_reads_its_level(torus_texture, built):
    tex = pc.PackedTexture(built["torus"].surface, torus_texture[0])
    rng = np.random.default_rng(3)
    q = rng.integers(0, tex.surface.count, 512)
    st = rng.random((512, 2))
    near = tiles._values(tex, q, st, "nearest", 0)
    idx = np.clip((st * 8).astype(int), 0, 7)
    assert np.allclose(near, torus_texture[0][q, idx[:, 1], idx[:, 0]], atol=1e-6)
    coarse = np.array(tex.lookup(mi.UInt32(q.astype(np.uint32)), mi.Point2f(st.T.astype(np.float32)),
                                 "mipmap", texels=mi.Float(1e6)), dtype=np.float64).T
    top = len(tex.levels) - 1
    assert tex.levels[top].shape[1] == 1
    assert np.allclose(coarse, tiles._values(tex, q, st, "bilinear", top), atol=1e-6)
    fine = np.array(tex.lookup(mi.UInt32(q.astype(np.uint32)), mi.Point2f(st.T.astype(np.float32)),
                               "mipmap", texels=mi.Float(1e-3)), dtype=np.float64).T
    assert np.allclose(fine, tiles._values(tex, q, st, "bilinear", 0), atol=1e-6)


# --------------------------------------------------------------------- 5 baking
def test_5_zero_wasted_texels(torus_texture, built):
    report = torus_texture[1]
    assert report.uncovered_texels == 0 and report.uncovered_strata == 0
    assert report.double_strata == 0 and report.strata == built["torus"].surface.count * 64 * 4
    # negative control: the same map with a patch of triangles removed
    r = built["torus"]
    keep = np.ones(len(r.mesh.faces), dtype=bool)
    keep[np.argsort(np.linalg.norm(r.mesh.vertices[r.mesh.faces].mean(1) - r.mesh.vertices[0], axis=1))[:40]] = False
    holed = pc.Mesh(r.mesh.vertices, r.mesh.faces[keep], r.mesh.normals)
    _, rep = tiles.bake(r.surface, r.images, holed, pattern, 8, 2)
    assert rep.uncovered_strata > 0 and rep.uncovered_texels > 0


def test_5b_bake_reproduces_the_function(torus_texture, built):
    r = built["torus"]
    tex = pc.PackedTexture(r.surface, torus_texture[0])
    got, valid = tex.lookup_point(mi.Point3f(r.images.T.astype(np.float32)))
    want = np.array(pattern(mi.Point3f(r.mesh.vertices.T.astype(np.float32))), dtype=np.float64).T
    err = np.abs(np.array(got, dtype=np.float64).T - want)
    assert np.array(valid).all()
    assert err.mean() < 0.01 and np.percentile(err, 99) < 0.06
    # the polycube domain: a function of the polycube point itself
    poly, _ = r.bake(pattern, 8, 2, domain="polycube")
    at_texels = tiles.stratum_points(r.surface.count, 8, 1)
    want = np.array(pattern(mi.Point3f(r.voxels.to_world(r.surface.point(*at_texels[:2])).T
                                       .astype(np.float32))), dtype=np.float64).T
    assert np.abs(poly.reshape(-1, 3) - want).max() < 0.05


def test_5c_texel_density_integrates_to_the_texels_and_is_bounded(built):
    r = built["torus"]
    tri, bary = r.surface_samples(20000, seed=4)
    rho = r.texel_density(8, tri, bary)
    area = r.distortion["mesh_area"].sum()
    assert rho.mean() * area == pytest.approx(r.surface.count * 64, rel=0.03)
    assert np.percentile(rho, 99) / np.percentile(rho, 1) < TORUS_DENSITY_P99_OVER_P1


def test_5d_the_inverse_map_inverts_the_projection(built, monkeypatch):
    """The mesh point that baking's inverse map finds for a polycube point, its
    interpolated coordinate projected, is that polycube point (on the squares around the
    bracket's notches, whose cells the inverse map must follow); an inverse map that
    runs straight off every square (the orthogonal projection's) misses it where the
    mesh cuts a polycube edge."""
    r = built["bracket"]
    valence = np.bincount(r.surface.corner_vertex.ravel())
    at_notches = np.nonzero((valence[r.surface.corner_vertex] == 5).any(axis=1))[0]
    rng = np.random.default_rng(8)
    square = rng.choice(at_notches, 8192)
    st = rng.uniform(0.0, 1.0, (8192, 2))

    def round_trip():
        triangle, bary, _ = tiles.inverse_map(r.surface, r.images, r.mesh.faces, square, st)
        q = np.einsum("ki,kij->kj", bary, r.images[r.mesh.faces[np.maximum(triangle, 0)]])
        square_back, st_back, _ = r.surface.project(mi.Point3f(q.T.astype(np.float32)))
        point = r.surface.point(np.array(square_back, dtype=np.int64), np.array(st_back, dtype=np.float64).T)
        return triangle, np.linalg.norm(point - r.surface.point(square, st), axis=1)

    triangle, miss = round_trip()
    assert (triangle >= 0).all() and miss.max() < 1e-4
    def straight_off(w, faces, edges):
        across = np.argmin(w, axis=1)                         # the square's axis: w = 0
        return np.where(np.arange(3) == across[:, None], 0.5, w)

    monkeypatch.setattr(tiles, "preimage_end", straight_off)
    triangle, miss = round_trip()
    assert (miss[triangle >= 0] > 1e-3).sum() > 100


# --------------------------------------------------------------- 6 files, plugin
@pytest.fixture(scope="module")
def written(built, torus_texture, tmp_path_factory):
    out = tmp_path_factory.mktemp("torus_polycube")
    paths = built["torus"].write(out)
    tex = pc.PackedTexture(built["torus"].surface, torus_texture[0])
    io.write_image(out / "pattern.exr", tex.image())
    return out, paths


def test_6_outputs_load_and_read_back(written, built):
    out, paths = written
    assert {p.name for p in paths} == {"shape_torus_polycube.ply", "shape_torus_surface.ply",
                                       "polycube.json", "report.json"}
    mesh = load_dict({"type": "ply", "filename": str(out / "shape_torus_polycube.ply")})
    assert mesh.has_attribute("vertex_polycube") and mesh.has_attribute("face_polycube_scale")
    attr = np.array(mi.traverse(mesh)["vertex_polycube"]).reshape(-1, 3)
    assert np.abs(attr - built["torus"].images).max() < 1e-5
    surface = files.read_surface(out / "polycube.json")
    assert np.array_equal(surface.neighbour, built["torus"].surface.neighbour)
    report = json.loads((out / "report.json").read_text())
    assert report["genus"] == 1 and report["fold_overs"] == 0 and report["manifold"]
    with pytest.raises(InputError, match="not empty"):
        built["torus"].write(out)


def _scene(out, **tex):
    T = mi.ScalarTransform4f
    return load_dict({
        "type": "scene", "integrator": {"type": "direct", "emitter_samples": 0, "bsdf_samples": 1},
        "sensor": {"type": "perspective", "fov": 40, "to_world": T().look_at([0, 2.2, 2.2], [0, 0, 0], [0, 1, 0]),
                   "film": {"type": "hdrfilm", "width": 16, "height": 16, "rfilter": {"type": "box"}}},
        "emitter": {"type": "constant"},
        "torus": {"type": "ply", "filename": str(out / "shape_torus_polycube.ply"),
                  "bsdf": {"type": "diffuse", "reflectance": {
                      "type": "polycube_texture", "polycube": str(out / "polycube.json"),
                      "filename": str(out / "pattern.exr"), **tex}}}})


@pytest.mark.parametrize("flt", ["bilinear", "mipmap"])
def test_6b_plugin_renders_what_a_direct_lookup_gives(written, torus_texture, built, flt):
    from mi_envmap import texturing
    from mi_envmap.mitsuba.camera import camera_hits
    register()
    out, _ = written
    scene = _scene(out, filter=flt, pixel_angle=0.01)
    image = np.array(mi.render(scene, spp=16), dtype=np.float64)[..., :3]
    hits, _ = camera_hits(scene)
    on = np.array(hits.is_valid(), dtype=bool)
    assert on.mean() > 0.3
    tex = mi.traverse(scene).properties["torus.bsdf.reflectance.data"][2]
    assert "PolycubeTexture" in str(tex) and set(mi.traverse(tex).keys()) == {"data", "pixel_angle"}
    si = texturing.take(hits, on)
    want = np.array(tex.eval(si), dtype=np.float64).T
    # the direct lookup, outside the plugin: interpolated coordinate -> texture
    q = np.array(si.shape.eval_attribute_3("vertex_polycube", si), dtype=np.float64).T
    pt = pc.PackedTexture(built["torus"].surface, torus_texture[0])
    if flt == "bilinear":
        direct, _ = pt.lookup_point(mi.Point3f(q.T.astype(np.float32)))
        assert np.abs(np.array(direct, dtype=np.float64).T - want).max() < 1e-5
    inner = np.zeros((16, 16), dtype=bool)
    inner[3:13, 3:13] = True
    px = on.reshape(16, 16) & inner
    diff = np.abs(image.reshape(-1, 3)[on] - want)[px.ravel()[on]]
    assert np.median(diff) < 0.05


@pytest.mark.parametrize("props, message", [
    (dict(filter="cubic"), "unknown filter 'cubic'"),
    (dict(pixel_angle=-1.0), "pixel_angle"),
    (dict(scale=2.0), "unknown parameter(s) 'scale'"),
    (dict(polycube="nothere.json"), "no such polycube description"),
])
def test_6c_plugin_bad_input(written, props, message):
    register()
    out, _ = written
    base = {"type": "polycube_texture", "polycube": str(out / "polycube.json"),
            "filename": str(out / "pattern.exr")}
    with pytest.raises(InputError) as e:
        load_dict({**base, **props})
    assert str(e.value).startswith("polycube_texture: ") and message in str(e.value)
    io.write_image(out / "small.exr", np.zeros((8, 8, 3), np.float32))
    with pytest.raises(InputError, match="does not hold"):
        load_dict({**base, "filename": str(out / "small.exr")})


# ----------------------------------------------------------------------- 7 slow
@pytest.mark.slow
def test_7_committed_shapes_are_what_the_script_writes(tmp_path):
    written = shapes.write_shapes(tmp_path)
    assert len(written) == 6
    for path in written:
        assert path.read_bytes() == (MESHES / path.name).read_bytes(), path.name


# ------------------------------------------------------------------------ 8 CLI
def test_8_polycube_command(tmp_path, capsys):
    from mi_envmap.cli import main

    out = tmp_path / "out"
    mesh = MESHES / "shape_bracket.ply"
    assert main(["polycube", str(mesh), "--out", str(out), "--cell", "0.25"]) == 0
    text = capsys.readouterr().out
    assert "72 squares" in text and "genus 0" in text and "fold-overs: 0 of" in text
    assert {p.name for p in out.iterdir()} == {"shape_bracket_polycube.ply", "shape_bracket_surface.ply",
                                               "polycube.json", "report.json", io.RUN_MANIFEST}
    assert main(["polycube", str(mesh), "--out", str(out), "--cell", "0.25"]) == 2
    assert "not empty" in capsys.readouterr().err
    assert main(["polycube", str(mesh), "--out", str(out), "--cell", "0.25", "--force"]) == 0
    capsys.readouterr()
    assert main(["polycube", str(mesh), "--out", str(out), "--cell", "-1"]) == 2
    assert "--cell: must be a finite number > 0" in capsys.readouterr().err


def test_8b_the_command_never_writes_a_map_that_folds(tmp_path, capsys):
    """The genus-2 shape at cell 0.25, whose map folds (test 3h): one line, status 2 and no
    folder; control: the bracket at the same cell is written (test 8)."""
    from mi_envmap.cli import main

    out = tmp_path / "out"
    mesh = MESHES / shapes.shape_files("double_torus")[0]
    assert main(["polycube", str(mesh), "--out", str(out), "--cell", "0.25"]) == 2
    err = capsys.readouterr().err
    assert "folds at cell" in err and len(err.strip().splitlines()) == 1, err
    assert not out.exists()
