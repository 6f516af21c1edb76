#!/usr/bin/env python3
"""Write every mesh of the scenes in scenes/ into scenes/meshes/ (deterministic):

  sphere_8x16.ply      a coarse uv sphere, 8 rings x 16 segments   (tessellated_spheres.xml)
  sphere_64x128.ply    a fine uv sphere, 64 rings x 128 segments   (tessellated_spheres.xml)
  torus.ply            a torus, major radius 0.7, tube 0.28        (glossy_objects.xml)
  rounded_box.ply      a closed rounded box, half size 0.5         (interreflection.xml)

All with exact unit vertex normals, triangles counter-clockwise seen from outside,
binary little-endian PLY written by Mitsuba's ``Mesh.write_ply``. The spheres are
mi_envmap.meshes.uv_sphere, the rounded box mi_envmap.texturing.rounded_box (the mesh
of scenes/texturing.xml, its uv left out). tests/test_scenes.py checks that the
committed files hold what this script makes.

    .venv/bin/python scripts/make_scenes.py [FOLDER]
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

#: file name -> how it is made (see :func:`mesh_arrays`)
MESHES = {
    "sphere_8x16.ply": ("uv_sphere", {"rings": 8, "segments": 16}),
    "sphere_64x128.ply": ("uv_sphere", {"rings": 64, "segments": 128}),
    "torus.ply": ("torus", {"major": 0.7, "minor": 0.28, "segments": 96, "sides": 48}),
    "rounded_box.ply": ("rounded_box", {"half": 0.5, "radius": 0.16}),
}


def torus_arrays(major: float, minor: float, segments: int, sides: int):
    """Vertices, normals (float32, (V, 3)) and faces (uint32, (F, 3)) of a torus about +Y:
    ``segments`` steps around the axis, ``sides`` around the tube; no duplicated seam."""
    u = 2.0 * np.pi * np.arange(segments) / segments
    v = 2.0 * np.pi * np.arange(sides) / sides
    uu, vv = np.meshgrid(u, v, indexing="ij")
    normals = np.stack([np.cos(vv) * np.cos(uu), np.sin(vv), np.cos(vv) * np.sin(uu)], -1)
    ring = np.stack([np.cos(uu), np.zeros_like(uu), np.sin(uu)], -1)
    vertices = major * ring + minor * normals
    i, j = np.meshgrid(np.arange(segments), np.arange(sides), indexing="ij")

    def index(a, b):
        return (a % segments) * sides + (b % sides)

    a, b, c, d = index(i, j), index(i + 1, j), index(i + 1, j + 1), index(i, j + 1)
    faces = np.concatenate([np.stack([a, c, b], -1).reshape(-1, 3),
                            np.stack([a, d, c], -1).reshape(-1, 3)])
    vertices, normals = vertices.reshape(-1, 3), normals.reshape(-1, 3)
    _check_outward(vertices, normals, faces)
    return vertices.astype(np.float32), normals.astype(np.float32), faces.astype(np.uint32)


def _check_outward(vertices, normals, faces):
    cross = np.cross(vertices[faces[:, 1]] - vertices[faces[:, 0]], vertices[faces[:, 2]] - vertices[faces[:, 0]])
    if not (np.einsum("ij,ij->i", cross, normals[faces].sum(axis=1)) > 0).all():
        raise AssertionError("a triangle is not counter-clockwise seen from outside")


def mesh_arrays(kind: str, options: dict):
    """(vertices, normals, faces) of one entry of :data:`MESHES`."""
    if kind == "uv_sphere":
        from mi_envmap.meshes import uv_sphere_arrays
        return uv_sphere_arrays(options["rings"], options["segments"])
    if kind == "torus":
        return torus_arrays(**options)
    if kind == "rounded_box":
        from mi_envmap.texturing import rounded_box
        box = rounded_box(options["half"], options["radius"])
        return box["vertices"], box["normals"], box["faces"]
    raise ValueError(f"unknown mesh kind {kind!r}")


def all_arrays() -> dict:
    """file name -> (vertices, normals, faces) of every mesh the scenes use."""
    return {name: mesh_arrays(kind, options) for name, (kind, options) in MESHES.items()}


def to_mesh(name: str, vertices, normals, faces):
    """A Mitsuba mesh with vertex normals (a JIT variant must be set)."""
    import mitsuba as mi
    mesh = mi.Mesh(name, len(vertices), len(faces), has_vertex_normals=True)
    params = mi.traverse(mesh)
    params["vertex_positions"] = mi.Float(np.ascontiguousarray(vertices, np.float32).ravel())
    params["vertex_normals"] = mi.Float(np.ascontiguousarray(normals, np.float32).ravel())
    params["faces"] = mi.UInt32(np.ascontiguousarray(faces, np.uint32).ravel())
    params.update()
    return mesh


def write_all(folder) -> list[Path]:
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for name, (v, n, f) in all_arrays().items():
        path = folder / name
        tmp = path.with_name(path.name + ".tmp")
        to_mesh(Path(name).stem, v, n, f).write_ply(str(tmp))
        tmp.replace(path)
        written.append(path)
    return written


def main() -> int:
    import mi_envmap
    folder = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parent.parent / "scenes" / "meshes"
    mi_envmap.set_variant()
    for path in write_all(folder):
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
