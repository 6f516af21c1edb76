"""Closed test shapes that are not sphere-like, for polycube maps (written to
``scenes/meshes/`` by ``scripts/make_polycube_shapes.py``), and their xatlas atlases.

Each shape is the zero set of a signed distance function (world units, +Y up,
centred at the origin, about 2 units across), meshed by manifold3d's level set
(marching tetrahedra on a body-centred grid: a closed 2-manifold, deterministic),
with vertex normals from the function's gradient:

* ``torus``: genus 1, major radius 0.7, tube radius 0.3, about +Y;
* ``bracket``: an L-shaped bracket (two 0.4-thick arms, 1.2 long, 0.5 deep) with
  every edge rounded to radius 0.1: genus 0 but far from a sphere (a concave edge);
* ``double_torus``: genus 2, two tori (major 0.5, tube 0.2) side by side along x,
  blended smoothly where they meet.
"""

from __future__ import annotations

import numpy as np

from ..errors import unknown_choice

__all__ = ["SHAPES", "sdf", "make_shape", "xatlas_atlas", "shape_files", "write_shapes", "parametric_torus",
           "noisy_sphere", "user_meshes"]

#: name -> (level-set edge length, bounds half-extent); a few thousand triangles each.
SHAPES = {"torus": (0.1, 1.1), "bracket": (0.07, 0.8), "double_torus": (0.09, 1.2)}


def _torus(p, major, minor, centre=(0.0, 0.0, 0.0)):
    x, y, z = p[..., 0] - centre[0], p[..., 1] - centre[1], p[..., 2] - centre[2]
    ring = np.hypot(x, z) - major
    return minor - np.hypot(ring, y)                  # > 0 inside


def _box(p, half):
    q = np.abs(p) - np.asarray(half)
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=-1)
    return -(outside + np.minimum(q.max(axis=-1), 0.0))  # > 0 inside


def sdf(name: str, p: np.ndarray) -> np.ndarray:
    """Signed distance (> 0 inside) of shape ``name`` at points ``p`` (..., 3)."""
    if name == "torus":
        return _torus(p, 0.7, 0.3)
    if name == "bracket":
        r = 0.1
        vertical = _box(p - np.array([-0.4, 0.0, 0.0]), [0.2 - r, 0.6 - r, 0.25 - r])
        horizontal = _box(p - np.array([0.0, -0.4, 0.0]), [0.6 - r, 0.2 - r, 0.25 - r])
        return np.maximum(vertical, horizontal) + r
    if name == "double_torus":
        a = _torus(p, 0.5, 0.2, (-0.55, 0.0, 0.0))
        b = _torus(p, 0.5, 0.2, (0.55, 0.0, 0.0))
        k = 0.1                                        # smooth maximum (union)
        h = np.clip(0.5 + 0.5 * (a - b) / k, 0.0, 1.0)
        return b + (a - b) * h + k * h * (1.0 - h)
    raise ValueError(unknown_choice("shape", name, SHAPES))


def make_shape(name: str) -> dict:
    """``vertices`` (V, 3) float32, ``normals`` (V, 3) float32 unit, ``faces`` (F, 3)
    uint32 (counter-clockwise seen from outside) of shape ``name``."""
    import manifold3d

    edge, half = SHAPES[name]
    solid = manifold3d.Manifold.level_set(
        lambda x, y, z: float(sdf(name, np.array([x, y, z]))), [-half, -half, -half, half, half, half],
        edge)
    mesh = solid.to_mesh()
    v = np.asarray(mesh.vert_properties, dtype=np.float64)[:, :3]
    f = np.asarray(mesh.tri_verts, dtype=np.int64)
    h = 1e-5
    grad = np.stack([sdf(name, v + h * e) - sdf(name, v - h * e) for e in np.eye(3)], axis=1)
    n = -grad / np.linalg.norm(grad, axis=1, keepdims=True)   # outward: the distance falls
    return {"vertices": v.astype(np.float32), "normals": n.astype(np.float32),
            "faces": f.astype(np.uint32)}


def xatlas_atlas(shape: dict) -> dict:
    """The shape's atlas by xatlas (charts and packing): vertices split where charts
    meet, ``texcoords`` (V', 2) in [0, 1]² (v down the image, as Mitsuba reads uv)."""
    import xatlas

    vmap, faces, uv = xatlas.parametrize(shape["vertices"], shape["faces"])
    return {"vertices": shape["vertices"][vmap], "normals": shape["normals"][vmap],
            "faces": faces.astype(np.uint32), "texcoords": uv.astype(np.float32)}


def shape_files(name: str) -> tuple[str, str]:
    """File names of shape ``name`` and of its xatlas atlas."""
    return f"shape_{name}.ply", f"shape_{name}_xatlas.ply"


def write_shapes(folder) -> list:
    """Write every shape and its atlas into ``folder`` (atomically); the paths."""
    from pathlib import Path

    from ..mitsuba.meshes import write_ply
    folder = Path(folder)
    written = []
    for name in SHAPES:
        shape = make_shape(name)
        atlas = xatlas_atlas(shape)
        plain, charted = shape_files(name)
        normals = {f"n{c}": shape["normals"][:, k] for k, c in enumerate("xyz")}
        written.append(write_ply(folder / plain, shape["vertices"], shape["faces"], normals,
                                 comment=f"mi-envmap shape {name}"))
        props = {f"n{c}": atlas["normals"][:, k] for k, c in enumerate("xyz")}
        props.update({"u": atlas["texcoords"][:, 0], "v": atlas["texcoords"][:, 1]})
        written.append(write_ply(folder / charted, atlas["vertices"], atlas["faces"], props,
                                 comment=f"mi-envmap shape {name}, xatlas atlas"))
    return written


# ------------------------------------------------------------ meshes like a user's
def parametric_torus(major: float, minor: float, around: int, across: int):
    """A torus about +Z as a user's tool makes it (numpy and trimesh only, none of this
    module's level sets): ``around`` x ``across`` quads of its (u, v) grid, each split
    into two triangles, with the exact vertex normals; a ``trimesh.Trimesh``."""
    import trimesh

    u = 2.0 * np.pi * np.arange(around)[:, None] / around
    v = 2.0 * np.pi * np.arange(across)[None, :] / across
    normals = np.stack(np.broadcast_arrays(np.cos(v) * np.cos(u), np.cos(v) * np.sin(u), np.sin(v)), -1)
    ring = np.stack(np.broadcast_arrays(np.cos(u), np.sin(u), 0.0 * v), -1)
    vertices = major * ring + minor * normals
    i, j = np.meshgrid(np.arange(around), np.arange(across), indexing="ij")
    a, b = i * across + j, (i + 1) % around * across + j
    c, d = (i + 1) % around * across + (j + 1) % across, i * across + (j + 1) % across
    faces = np.concatenate([np.stack([a, b, c], -1), np.stack([a, c, d], -1)]).reshape(-1, 3)
    return trimesh.Trimesh(vertices.reshape(-1, 3), faces, vertex_normals=normals.reshape(-1, 3), process=False)


def noisy_sphere(noise: float, subdivisions: int = 4, seed: int = 0):
    """A scanned-like unit sphere: trimesh's icosphere with every vertex moved along its
    normal by Gaussian noise of standard deviation ``noise`` (world units)."""
    import trimesh

    sphere = trimesh.creation.icosphere(subdivisions, 1.0)
    offset = np.random.default_rng(seed).normal(0.0, noise, len(sphere.vertices))
    return trimesh.Trimesh(sphere.vertices * (1.0 + offset[:, None]), sphere.faces, process=False)


def user_meshes(fine: bool = False) -> dict:
    """Closed 2-manifold meshes made outside this project's shapes, by name (each a
    ``trimesh.Trimesh``): tori of several radii and tessellations (the issue's R = 1,
    r = 0.35, 96 x 48 quads among them), trimesh's primitives and noisy spheres;
    ``fine`` adds a torus of 192 x 96 quads (37 k triangles, slow to map)."""
    import trimesh

    c = trimesh.creation
    meshes = {"torus_1_0.35_96x48": parametric_torus(1.0, 0.35, 96, 48),
              "torus_1_0.2_128x32": parametric_torus(1.0, 0.2, 128, 32),
              "torus_1_0.6_48x24": parametric_torus(1.0, 0.6, 48, 24),
              "torus_1_0.35_24x12": parametric_torus(1.0, 0.35, 24, 12),
              "trimesh_torus": c.torus(1.0, 0.35), "trimesh_annulus": c.annulus(0.5, 1.0, 0.4),
              "trimesh_icosphere": c.icosphere(3), "trimesh_uv_sphere": c.uv_sphere(),
              "trimesh_box": c.box(), "trimesh_capsule": c.capsule(), "trimesh_cylinder": c.cylinder(1.0, 2.0),
              "trimesh_cone": c.cone(1.0, 2.0),
              "noisy_sphere_0.01": noisy_sphere(0.01), "noisy_sphere_0.03": noisy_sphere(0.03)}
    if fine:
        meshes["torus_1_0.35_192x96"] = parametric_torus(1.0, 0.35, 192, 96)
    return meshes
