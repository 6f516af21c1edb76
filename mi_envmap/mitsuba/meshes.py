"""Triangle meshes: procedural tessellated spheres with exact vertex normals (coarse ones
show the fixed-function per-vertex artifacts) for the scenes and tests, and the one PLY
writer of the package (binary little-endian, any float vertex and face properties)."""

from __future__ import annotations

from pathlib import Path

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


def mitsuba_mesh(vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray | None = None,
                 name: str = "mesh") -> "mi.Mesh":
    """A Mitsuba triangle mesh of ``vertices`` ((V, 3), stored as float32), ``faces`` ((F, 3)
    indices in 0 .. V - 1, stored as uint32) and, when given, vertex ``normals`` ((V, 3))."""
    mesh = mi.Mesh(name, len(vertices), len(faces), has_vertex_normals=normals is not None)
    params = mi.traverse(mesh)
    params["vertex_positions"] = mi.Float(np.ascontiguousarray(vertices, dtype=np.float32).ravel())
    if normals is not None:
        params["vertex_normals"] = mi.Float(np.ascontiguousarray(normals, dtype=np.float32).ravel())
    params["faces"] = mi.UInt32(np.ascontiguousarray(faces, dtype=np.uint32).ravel())
    params.update()
    return mesh


def uv_sphere(rings: int, segments: int, radius: float = 1.0, name: str = "uv_sphere") -> "mi.Mesh":
    """A Mitsuba mesh of :func:`uv_sphere_arrays` with its vertex normals."""
    v, n, f = uv_sphere_arrays(rings, segments, radius)
    return mitsuba_mesh(v, f, normals=n, name=name)


def ply_bytes(vertices: np.ndarray, faces: np.ndarray, vertex_props: dict | None = None,
              face_props: dict | None = None, comment: str = "mi-envmap mesh") -> bytes:
    """A binary little-endian PLY of a triangle mesh.

    Parameters
    ----------
    vertices : numpy.ndarray
        (V, 3) positions, written as float32 ``x y z``.
    faces : numpy.ndarray
        (F, 3) vertex indices in 0 .. V - 1 (``vertex_indices``, int32).
    vertex_props : dict, optional
        Further float32 vertex properties in order, name -> (V,) array (``nx``,
        ``u``, ...; Mitsuba reads other names as mesh attributes).
    face_props : dict, optional
        Float32 face properties, name -> (F,) array.
    comment : str
        The header's comment line.

    Returns
    -------
    bytes
        The whole file.
    """
    vertex_props = vertex_props or {}
    face_props = face_props or {}
    vcols = [("x", vertices[:, 0]), ("y", vertices[:, 1]), ("z", vertices[:, 2]),
             *vertex_props.items()]
    head = ["ply", "format binary_little_endian 1.0", f"comment {comment}",
            f"element vertex {len(vertices)}"]
    head += [f"property float {name}" for name, _ in vcols]
    head += [f"element face {len(faces)}", "property list uchar int vertex_indices"]
    head += [f"property float {name}" for name in face_props]
    head.append("end_header")
    vdata = np.stack([np.asarray(c, dtype="<f4") for _, c in vcols], axis=1)
    ftype = [("n", "u1"), ("i", "<i4", (3,))] + [(name, "<f4") for name in face_props]
    fdata = np.zeros(len(faces), dtype=ftype)
    fdata["n"] = 3
    fdata["i"] = faces
    for name, values in face_props.items():
        fdata[name] = values
    return ("\n".join(head) + "\n").encode() + vdata.tobytes() + fdata.tobytes()


def write_ply(path, *args, **kwargs) -> Path:
    """:func:`ply_bytes` (same arguments after ``path``), written atomically to ``path``."""
    from ..io import write_bytes_atomic

    return write_bytes_atomic(path, ply_bytes(*args, **kwargs))
