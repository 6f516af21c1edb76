"""What ``scenes/texturing.xml`` shows, and how its assets are made.

* :func:`pattern`: the texture content, a smooth colour function of the direction from
  the object's centre (no discontinuity anywhere, a gradient everywhere, so that a seam
  shows as a jump); :func:`position_pattern`, one of the position with detail at the
  texel scale, for bare meshes (:mod:`.bare`);
* :func:`rounded_box`: a closed box with rounded edges and a per-face atlas (six charts,
  one per box face, packed 3 x 2 with a gutter of edge-extended texels);
* :func:`bake_atlas`, :func:`bake_sphere_latlong`: the pattern area-filtered into the
  atlas and into the lat-long uv of Mitsuba's ``sphere`` shape;
* :func:`write_scene_assets`: the mesh and the three textures (atlas, lat-long, cube
  map) at equal texel budgets, as ``scripts/make_texturing_scene.py`` writes them.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

import drjit as dr
import mitsuba as mi
import numpy as np

from ..errors import InputError
from ..param.cube import CubeMap
from ..param.latlong import LatLong

__all__ = ["pattern", "WAVELENGTH_TEXELS", "position_pattern", "eval_directions", "BOX_FACES",
           "ATLAS_GRID", "box_point", "atlas_shape",
           "rounded_box", "bake_atlas", "sphere_uv_directions", "bake_sphere_latlong",
           "SCENE_ASSETS", "SCENE_SETTINGS", "SPHERE_ROTATION", "write_scene_assets"]

# ------------------------------------------------------------------ content
#: Axes, frequencies (rad⁻¹) and phases of :func:`pattern`'s three channels.
_PATTERN = (((1.0, 0.3, 0.0), 7.0, 0.3), ((0.2, 1.0, 0.4), 6.0, 1.7), ((-0.3, 0.2, 1.0), 8.0, 2.9))


def pattern(d: mi.Vector3f) -> mi.Color3f:
    """The scene's texture content: a smooth colour function of unit directions.

    Channel c is ``0.5 + 0.45 sin(k_c (d · a_c) + φ_c)`` (module constant ``_PATTERN``):
    no discontinuity anywhere, a gradient everywhere, so that a seam shows as a jump.
    Domain: unit vectors (world orientation of the object). Range: [0.05, 0.95].
    """
    out = []
    for axis, k, phase in _PATTERN:
        a = np.asarray(axis) / np.linalg.norm(axis)
        out.append(0.5 + 0.45 * dr.sin(k * (d.x * a[0] + d.y * a[1] + d.z * a[2]) + phase))
    return mi.Color3f(*out)


#: Texel spacings (at the uniform density) per wavelength of :func:`position_pattern`:
#: detail at the texel scale, so that a seam (a jump of one texel's change) and the
#: blur of a coarse mip level both show.
WAVELENGTH_TEXELS = 16.0


def position_pattern(center, wavelength: float) -> Callable:
    """The content of a bare mesh: a smooth colour function of the world position.

    Channel c is ``0.5 + 0.45 sin(k_c ((p - center) · a_c) + φ_c)``, with the axes and
    phases of :func:`pattern` and k_c = (2π / ``wavelength``) (f_c / 7), f_c the
    frequencies of :func:`pattern` (7, 6, 8): stripes about ``wavelength`` apart (world
    units), oblique to every axis. Domain: mi.Point3f (world). Range: [0.05, 0.95].
    """
    c = np.asarray(center, dtype=np.float64)
    channels = []
    for axis, k, phase in _PATTERN:
        a = np.asarray(axis) / np.linalg.norm(axis)
        kc = 2.0 * np.pi / wavelength * k / 7.0
        channels.append((a, kc, phase - kc * float(np.dot(a, c))))   # sin(kc a·(p - c) + phase)

    def fn(p: mi.Point3f) -> mi.Color3f:
        return mi.Color3f(*[0.5 + 0.45 * dr.sin(k * (p.x * a[0] + p.y * a[1] + p.z * a[2]) + phase)
                            for a, k, phase in channels])
    return fn


def eval_directions(fn: Callable, dirs: np.ndarray) -> np.ndarray:
    """A Dr.Jit function of direction at (n, 3) numpy directions -> (n, 3) float64."""
    d = mi.Vector3f(np.ascontiguousarray(dirs.T, dtype=np.float32))
    return np.array(mi.Vector3f(fn(d)), dtype=np.float64).T


# ------------------------------------------------------------- rounded box
#: The box's faces: (outward axis, u axis, v axis), each reading like a photograph
#: seen from outside, in face order +X, -X, +Y, -Y, +Z, -Z (world frame, +Y up).
BOX_FACES = (
    ((1, 0, 0), (0, 0, -1), (0, -1, 0)),
    ((-1, 0, 0), (0, 0, 1), (0, -1, 0)),
    ((0, 1, 0), (1, 0, 0), (0, 0, 1)),
    ((0, -1, 0), (1, 0, 0), (0, 0, -1)),
    ((0, 0, 1), (1, 0, 0), (0, -1, 0)),
    ((0, 0, -1), (-1, 0, 0), (0, -1, 0)),
)
#: Charts of the atlas: columns x rows; chart k sits at column k % 3, row k // 3.
ATLAS_GRID = (3, 2)


def _face_grid(half: float, radius: float, flat_steps: int, arc_steps: int) -> np.ndarray:
    """Face coordinates a in [-1, 1] of the grid lines: even over the flat part, even
    in angle over each rounded part (a = (h - r + r tan θ) / h, θ in [0, 45°])."""
    c = (half - radius) / half
    flat = np.linspace(-c, c, flat_steps + 1)
    arc = c + (radius / half) * np.tan(np.linspace(0.0, np.pi / 4, arc_steps + 1)[1:])
    arc[-1] = 1.0
    g = np.concatenate([-arc[::-1], flat, arc])
    return 0.5 * (g - g[::-1])  # exactly antisymmetric, so shared edges coincide


def box_point(face: np.ndarray, a: np.ndarray, b: np.ndarray, half: float, radius: float):
    """Points and unit normals (float64, (..., 3)) of the rounded box for face indices
    and face coordinates a, b in [-1, 1]: the cube point q = h (n + a U + b V) pulled
    onto the box of half-size h with edges rounded to ``radius``."""
    table = np.asarray(BOX_FACES, dtype=np.float64)
    n, u, v = table[face, 0], table[face, 1], table[face, 2]
    q = half * n + (half * np.asarray(a))[..., None] * u + (half * np.asarray(b))[..., None] * v
    inner = np.clip(q, -(half - radius), half - radius)
    off = q - inner
    normal = off / np.linalg.norm(off, axis=-1, keepdims=True)
    return inner + radius * normal, normal


def atlas_shape(chart_res: int, gutter: int) -> tuple[int, int]:
    """(height, width) of the atlas image."""
    side = chart_res + 2 * gutter
    return ATLAS_GRID[1] * side, ATLAS_GRID[0] * side


def _chart_origin(face, chart_res: int, gutter: int):
    """Pixel coordinates (x, y) of chart ``face``'s corner (gutter excluded)."""
    side = chart_res + 2 * gutter
    face = np.asarray(face)
    return (face % ATLAS_GRID[0]) * side + gutter, (face // ATLAS_GRID[0]) * side + gutter


def rounded_box(half: float = 0.8, radius: float = 0.25, flat_steps: int = 8,
                arc_steps: int = 4, chart_res: int = 30, gutter: int = 1) -> dict:
    """A closed rounded box (centred at the origin) with a per-face atlas.

    Each face is its own chart: the grid of face coordinates (a, b) in [-1, 1]²
    (:func:`_face_grid`) mapped linearly onto a ``chart_res``² square of the atlas
    (:func:`atlas_shape`). Vertices are split where charts meet (same positions and
    normals, different uv), so the surface is closed and smooth while its uv has a
    seam along the middle of every rounded edge.

    Returns
    -------
    dict
        ``vertices`` (V, 3) float32, ``normals`` (V, 3) exact unit normals,
        ``texcoords`` (V, 2) atlas uv in [0, 1]², ``faces`` (T, 3) uint32
        counter-clockwise seen from outside, ``chart`` (T,) the face of each triangle.
    """
    if not 0.0 < radius < half:
        raise InputError(f"rounded box: radius must lie in (0, half = {half}), got {radius}")
    g = _face_grid(half, radius, flat_steps, arc_steps)
    m = g.size
    height, width = atlas_shape(chart_res, gutter)
    verts, norms, uvs, tris, charts = [], [], [], [], []
    for f in range(6):
        a, b = np.meshgrid(g, g)  # a along columns, b along rows
        p, n = box_point(np.full(a.shape, f), a, b, half, radius)
        x0, y0 = _chart_origin(f, chart_res, gutter)
        uv = np.stack([(x0 + 0.5 * (a + 1.0) * chart_res) / width,
                       (y0 + 0.5 * (b + 1.0) * chart_res) / height], axis=-1)
        base = f * m * m
        i, j = np.meshgrid(np.arange(m - 1), np.arange(m - 1))
        v00 = base + j * m + i
        v10, v01, v11 = v00 + 1, v00 + m, v00 + m + 1
        quads = np.concatenate([np.stack([v00, v10, v11], -1).reshape(-1, 3),
                                np.stack([v00, v11, v01], -1).reshape(-1, 3)])
        verts.append(p.reshape(-1, 3))
        norms.append(n.reshape(-1, 3))
        uvs.append(uv.reshape(-1, 2))
        tris.append(quads)
        charts.append(np.full(len(quads), f))
    v = np.concatenate(verts)
    n = np.concatenate(norms)
    t = np.concatenate(tris)
    # counter-clockwise seen from outside: flip triangles whose normal points inwards
    cross = np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]])
    inward = np.einsum("ij,ij->i", cross, n[t].sum(axis=1)) < 0
    t[inward] = t[inward][:, ::-1]
    area = 0.5 * np.linalg.norm(cross, axis=1)
    keep = area > 1e-12 * half * half  # none in practice; degenerate cells would be dropped
    return {"vertices": v.astype(np.float32), "normals": n.astype(np.float32),
            "texcoords": np.concatenate(uvs).astype(np.float32),
            "faces": t[keep].astype(np.uint32), "chart": np.concatenate(charts)[keep],
            "half": half, "radius": radius, "chart_res": chart_res, "gutter": gutter}


def bake_atlas(fn: Callable, half: float = 0.8, radius: float = 0.25, chart_res: int = 30,
               gutter: int = 1, samples: int = 4, rotation=None) -> np.ndarray:
    """The atlas image (H, W, 3) of :func:`rounded_box`: each chart texel the mean of
    ``fn`` over ``samples``² stratum centres of its (a, b) square, at the direction
    of the surface point from the centre (rotated by ``rotation``, 3 x 3, if given);
    the gutter holds copies of the chart's border texels (edge extension)."""
    s = (np.arange(samples) + 0.5) / samples
    cells = (np.arange(chart_res)[:, None] + s[None, :]).ravel() / chart_res  # (res * s,)
    a = 2.0 * cells - 1.0
    aa, bb = np.meshgrid(a, a)
    height, width = atlas_shape(chart_res, gutter)
    image = np.zeros((height, width, 3))
    rot = np.eye(3) if rotation is None else np.asarray(rotation, dtype=np.float64)
    for f in range(6):
        p, _ = box_point(np.full(aa.shape, f), aa, bb, half, radius)
        d = p / np.linalg.norm(p, axis=-1, keepdims=True)
        values = eval_directions(fn, (d.reshape(-1, 3) @ rot.T)).reshape(
            chart_res, samples, chart_res, samples, 3).mean(axis=(1, 3))
        chart = np.pad(values, ((gutter, gutter), (gutter, gutter), (0, 0)), mode="edge")
        x0, y0 = _chart_origin(f, chart_res, gutter)
        image[y0 - gutter:y0 + chart_res + gutter, x0 - gutter:x0 + chart_res + gutter] = chart
    return image.astype(np.float32)


def sphere_uv_directions(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Local directions of Mitsuba's ``sphere`` uv: (sin θ cos φ, sin θ sin φ, cos θ),
    φ = 2π u, θ = π v."""
    phi, theta = 2.0 * np.pi * u, np.pi * v
    return np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)], -1)


def bake_sphere_latlong(fn: Callable, height: int = 56, rotation=None, samples: int = 4) -> np.ndarray:
    """The lat-long image (H, 2H, 3) of Mitsuba's ``sphere`` uv: texel (row, col) the
    sin θ-weighted mean of ``fn`` over ``samples``² strata, at the world direction
    ``rotation @ local`` (rotation: the sphere's to_world, 3 x 3)."""
    width = 2 * height
    s = (np.arange(samples) + 0.5) / samples
    u = (np.arange(width)[:, None] + s[None, :]).ravel() / width
    v = (np.arange(height)[:, None] + s[None, :]).ravel() / height
    uu, vv = np.meshgrid(u, v)
    rot = np.eye(3) if rotation is None else np.asarray(rotation, dtype=np.float64)
    d = sphere_uv_directions(uu, vv).reshape(-1, 3) @ rot.T
    values = eval_directions(fn, d).reshape(height, samples, width, samples, 3)
    w = np.sin(np.pi * vv).reshape(height, samples, width, samples)[..., None]
    return ((values * w).sum(axis=(1, 3)) / w.sum(axis=(1, 3))).astype(np.float32)


#: The assets of ``scenes/texturing.xml`` (folder ``scenes/texturing/``) and how they are
#: made: equal texel budgets, 6144 texels (lat-long 6272, the nearest 2:1 size).
SCENE_ASSETS = {
    "mesh": "rounded_box.ply",
    "atlas": "rounded_box_atlas.exr",
    LatLong.name: "sphere_latlong.exr",
    CubeMap.name: "pattern_cube.exr",
}
#: Settings of the assets: rounded box half size and edge radius, atlas charts and
#: gutter, lat-long rows, cube-map face edge, area samples per texel.
SCENE_SETTINGS = {"half": 0.8, "radius": 0.25, "chart_res": 30, "gutter": 1,
                  "latlong_rows": 56, "cube_res": 32, "samples": 4}
#: The sphere's to_world rotation in the scene (its local z, the uv's pole axis, -> +Y).
SPHERE_ROTATION = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


def write_scene_assets(folder, fn: Callable = pattern, settings: dict | None = None) -> list[Path]:
    """Write the mesh and the three textures of ``scenes/texturing.xml`` into ``folder``."""
    from .. import io as mio
    from ..maps.envmap import bake
    from ..mitsuba.meshes import write_ply
    s = {**SCENE_SETTINGS, **(settings or {})}
    folder = Path(folder)
    box = rounded_box(s["half"], s["radius"], chart_res=s["chart_res"], gutter=s["gutter"])
    columns = dict(zip(("nx", "ny", "nz"), box["normals"].T))
    columns.update(u=box["texcoords"][:, 0], v=box["texcoords"][:, 1])
    written = [write_ply(folder / SCENE_ASSETS["mesh"], box["vertices"], box["faces"], columns,
                         comment="mi-envmap rounded box, per-face atlas")]
    atlas = bake_atlas(fn, s["half"], s["radius"], s["chart_res"], s["gutter"], s["samples"])
    written.append(mio.write_image(folder / SCENE_ASSETS["atlas"], atlas))
    latlong = bake_sphere_latlong(fn, s["latlong_rows"], SPHERE_ROTATION, s["samples"])
    written.append(mio.write_image(folder / SCENE_ASSETS[LatLong.name], latlong))
    cube = bake(fn, CubeMap.name, s["cube_res"], samples=s["samples"])
    written += mio.write_map(folder / SCENE_ASSETS[CubeMap.name], CubeMap.name, cube.texels)
    return written
