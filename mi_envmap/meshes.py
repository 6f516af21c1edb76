"""Procedural triangle meshes for the scenes and tests: tessellated spheres with exact
vertex normals (coarse ones show the fixed-function per-vertex artifacts)."""

from __future__ import annotations

import mitsuba as mi
import numpy as np


def uv_sphere_arrays(rings: int, segments: int, radius: float = 1.0):
    """Vertices, normals (float32, (V, 3)) and faces (uint32, (F, 3)) of a latitude-
    longitude tessellated sphere, +Y up, ``rings`` bands and ``segments`` around.

    The poles are single vertices; every band has ``segments`` quads split in two
    triangles (one at the poles). Counter-clockwise seen from outside.
    """
    if rings < 2 or segments < 3:
        raise ValueError(f"a sphere needs rings >= 2 and segments >= 3, got {rings}, {segments}")
    theta = np.linspace(0.0, np.pi, rings + 1)[1:-1]
    phi = np.linspace(0.0, 2 * np.pi, segments, endpoint=False)
    t, p = np.meshgrid(theta, phi, indexing="ij")
    ring_vertices = np.stack([np.sin(t) * np.sin(p), np.cos(t), np.sin(t) * np.cos(p)], axis=-1).reshape(-1, 3)
    normals = np.concatenate([[[0.0, 1.0, 0.0]], ring_vertices, [[0.0, -1.0, 0.0]]])
    top, bottom = 0, len(normals) - 1

    def ring(i, j):
        return 1 + i * segments + (j % segments)

    faces = []
    j = np.arange(segments)
    faces.append(np.stack([np.full(segments, top), ring(0, j), ring(0, j + 1)], 1))
    for i in range(rings - 2):
        a, b, c, d = ring(i, j), ring(i + 1, j), ring(i + 1, j + 1), ring(i, j + 1)
        faces.append(np.stack([a, b, c], 1))
        faces.append(np.stack([a, c, d], 1))
    last = rings - 2
    faces.append(np.stack([ring(last, j), np.full(segments, bottom), ring(last, j + 1)], 1))
    faces = np.concatenate(faces).astype(np.uint32)
    return (normals * radius).astype(np.float32), normals.astype(np.float32), faces


def uv_sphere(rings: int, segments: int, radius: float = 1.0, name: str = "sphere") -> "mi.Mesh":
    """A Mitsuba mesh of :func:`uv_sphere_arrays` with its vertex normals."""
    v, n, f = uv_sphere_arrays(rings, segments, radius)
    mesh = mi.Mesh(name, len(v), len(f), has_vertex_normals=True)
    params = mi.traverse(mesh)
    params["vertex_positions"] = mi.Float(v.ravel())
    params["vertex_normals"] = mi.Float(n.ravel())
    params["faces"] = mi.UInt32(f.ravel())
    params.update()
    return mesh
