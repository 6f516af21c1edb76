"""Texture atlas against cube map: surface texturing measured (``mi-envmap compare-texturing``).

Two ways to put one texture on a closed object:

* **(a) a UV parameterization with seams**: Mitsuba's ``bitmap`` texture read through
  the shape's own uv: the ``sphere`` shape's lat-long uv (u = φ / 2π, v = θ / π about
  its local z), or a mesh's per-face atlas (:func:`rounded_box`: six charts, one per
  box face, packed 3 x 2 with a gutter of edge-extended texels);
* **(b) ``cubemap_texture``**: the object-space position relative to the object's
  centre, looked up in a cube map (seamless over cube edges).

For each textured shape of a scene, :func:`analyze_shape` measures

* **texel density**: texels per unit surface area at ``samples`` points uniform over
  the area (exact at each point: for uv, W H |det to_uv| / |dp/du x dp/dv|; for the
  cube map, N² / J(face, uv) times dω/dA = |n · q̂| / |q|² seen from the centre, J the
  cube's dω/(du dv)); reported as max/min, p99/p1 and the least density over the
  uniform one (texels / area): how much of the budget the worst-served place gets;
  drawn as a heatmap on the surface (density / uniform, from the scene's camera);
* **seam discontinuity**: at points on the seams (mesh edges where the two sides
  have different uv; the sphere's meridian u = 0 and its poles; the 12 cube edges
  for the cube map, cast from the centre), the colour jump ``|T(p + ε a) - T(p - ε a)|``
  (linear RGB, Euclidean) across the seam (a: the tangent across it, ε = 1e-5 of the
  shape's size, far below a texel), with the texture's own filter, against the
  *neighbouring-texel jump*: the same with nearest lookups, i.e. the step between the
  two texels that meet there. A seamless texture has a ratio near 0; a seam that
  clamps each side to its own border texel has a ratio near 1. The same jump at
  random interior points (``interior_jump_mean``) is the control that shows ε is
  small enough;
* **wasted texels**: stored texels that no surface point reads (atlas gutters and
  packing; for the cube map the texels whose directions from the centre miss the
  shape), with a map of them.

The scene's content (``scenes/texturing.xml``): :func:`pattern`, a smooth colour
function of the direction from the object's centre, baked into every texture with an
area filter (:func:`write_scene_assets`, run by ``scripts/make_texturing_scene.py``).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import drjit as dr
import mitsuba as mi
import numpy as np

from .errors import InputError

__all__ = ["pattern", "rounded_box", "bake_atlas", "bake_sphere_latlong", "write_ply",
           "write_scene_assets", "TexturedShape", "textured_shapes", "set_pixel_angle",
           "texel_density", "seam_samples", "seam_jumps", "used_texels", "analyze_shape",
           "compare_texturing", "print_texturing_table", "add_compare_texturing_parser",
           "cmd_compare_texturing",
           "SCENE_ASSETS"]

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


def _eval_directions(fn: Callable, dirs: np.ndarray) -> np.ndarray:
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
        values = _eval_directions(fn, (d.reshape(-1, 3) @ rot.T)).reshape(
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
    values = _eval_directions(fn, d).reshape(height, samples, width, samples, 3)
    w = np.sin(np.pi * vv).reshape(height, samples, width, samples)[..., None]
    return ((values * w).sum(axis=(1, 3)) / w.sum(axis=(1, 3))).astype(np.float32)


def write_ply(path, vertices, normals, texcoords, faces) -> Path:
    """A binary little-endian PLY (x y z nx ny nz u v; triangles), written atomically."""
    from .io import write_atomic
    v = np.concatenate([vertices, normals, texcoords], axis=1).astype("<f4")
    head = ["ply", "format binary_little_endian 1.0", "comment mi-envmap rounded box, per-face atlas",
            f"element vertex {len(v)}"]
    head += [f"property float {c}" for c in ("x", "y", "z", "nx", "ny", "nz", "u", "v")]
    head += [f"element face {len(faces)}", "property list uchar int vertex_indices", "end_header"]
    tri = np.zeros(len(faces), dtype=[("n", "u1"), ("i", "<i4", (3,))])
    tri["n"] = 3
    tri["i"] = faces
    data = ("\n".join(head) + "\n").encode() + v.tobytes() + tri.tobytes()
    return write_atomic([(Path(path), lambda tmp: tmp.write_bytes(data))])[0]


#: The assets of ``scenes/texturing.xml`` (folder ``scenes/texturing/``) and how they are
#: made: equal texel budgets, 6144 texels (lat-long 6272, the nearest 2:1 size).
SCENE_ASSETS = {
    "mesh": "rounded_box.ply",
    "atlas": "rounded_box_atlas.exr",
    "latlong": "sphere_latlong.exr",
    "cube": "pattern_cube.exr",
}
#: Settings of the assets: rounded box half size and edge radius, atlas charts and
#: gutter, lat-long rows, cube-map face edge, area samples per texel.
SCENE_SETTINGS = {"half": 0.8, "radius": 0.25, "chart_res": 30, "gutter": 1,
                  "latlong_rows": 56, "cube_res": 32, "samples": 4}
#: The sphere's to_world rotation in the scene (its local z, the uv's pole axis, -> +Y).
SPHERE_ROTATION = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


def write_scene_assets(folder, fn: Callable = pattern, settings: dict | None = None) -> list[Path]:
    """Write the mesh and the three textures of ``scenes/texturing.xml`` into ``folder``."""
    from . import io as mio
    from .envmap import bake
    s = {**SCENE_SETTINGS, **(settings or {})}
    folder = Path(folder)
    box = rounded_box(s["half"], s["radius"], chart_res=s["chart_res"], gutter=s["gutter"])
    written = [write_ply(folder / SCENE_ASSETS["mesh"], box["vertices"], box["normals"],
                         box["texcoords"], box["faces"])]
    atlas = bake_atlas(fn, s["half"], s["radius"], s["chart_res"], s["gutter"], s["samples"])
    written.append(mio.write_image(folder / SCENE_ASSETS["atlas"], atlas))
    latlong = bake_sphere_latlong(fn, s["latlong_rows"], SPHERE_ROTATION, s["samples"])
    written.append(mio.write_image(folder / SCENE_ASSETS["latlong"], latlong))
    cube = bake(fn, "cube", s["cube_res"], samples=s["samples"])
    written += mio.write_map(folder / SCENE_ASSETS["cube"], "cube", cube.texels)
    return written


# ---------------------------------------------------------- scene reading
@dataclass
class TexturedShape:
    """A shape of a scene and the texture its BSDF reads (see :func:`textured_shapes`)."""

    name: str
    shape: object
    texture: object
    #: 'uv' (Mitsuba's bitmap) or 'cubemap' (cubemap_texture)
    kind: str
    #: one line: how the texture is mapped
    mapping: str
    #: stored texels
    texels: int
    #: bitmap: (H, W, 3) texels; cube map: (F, N, N, 3)
    data: np.ndarray
    #: bitmap: the 3 x 3 uv transform
    to_uv: np.ndarray = field(default_factory=lambda: np.eye(3))
    #: world-space centre (cube map: the projection centre; uv: the bounding box's)
    center: np.ndarray = field(default_factory=lambda: np.zeros(3))
    #: the shape's bounding-box diagonal (length scale of offsets)
    size: float = 1.0
    #: the scene the shape belongs to (rays are traced in it; hits on other shapes miss)
    scene: object = None


def _is_bitmap(node) -> bool:
    return isinstance(node, mi.Texture) and node.class_name().startswith("BitmapTexture")


def _cubemap_module():
    from .plugins_registry import plugin_module
    return plugin_module("cubemap_texture")


def _matrix(value) -> np.ndarray:
    m = np.array(value.matrix, dtype=np.float64)
    return m.reshape(m.shape[0], m.shape[1]) if m.ndim == 3 else m


def textured_shapes(scene) -> list[TexturedShape]:
    """Every shape whose BSDF reads a ``bitmap`` or a ``cubemap_texture`` (its first
    such texture, ``reflectance`` first), in scene order."""
    cube_mod = _cubemap_module()
    found = []
    for i, shape in enumerate(scene.shapes()):
        bsdf = shape.bsdf()
        if bsdf is None:
            continue
        p = mi.traverse(bsdf)
        nodes = []
        for key in sorted(p.keys(), key=lambda k: (not k.startswith("reflectance."), k)):
            node = p.properties[key][2]
            if (_is_bitmap(node) or cube_mod.is_cubemap_texture(node)) and \
                    all(node is not n for _, n in nodes):
                nodes.append((key.rsplit(".", 1)[0], node))
        if not nodes:
            continue
        prefix, node = nodes[0]
        name = shape.id() or f"shape{i}"
        bbox = shape.bbox()
        lo, hi = np.array(bbox.min, dtype=np.float64).ravel(), np.array(bbox.max, dtype=np.float64).ravel()
        size = float(np.linalg.norm(hi - lo))
        if cube_mod.is_cubemap_texture(node):
            env = node.env
            found.append(TexturedShape(
                name, shape, node, "cubemap",
                f"{env.param.name} map {env.resolution}² x {env.param.face_count}, "
                f"{node.coordinate}, {node.filter}", env.texel_count, env.texels,
                center=np.array(node.center_world, dtype=np.float64).ravel(), size=size,
                scene=scene))
        else:
            data = np.array(p[f"{prefix}.data"], dtype=np.float32)
            to_uv = _matrix(p[f"{prefix}.to_uv"]) if f"{prefix}.to_uv" in p.keys() else np.eye(3)
            kind_of_uv = "lat-long uv of the sphere" if shape.class_name() == "Sphere" else (
                "mesh uv (atlas)" if isinstance(shape, mi.Mesh) else f"{shape.class_name()} uv")
            found.append(TexturedShape(
                name, shape, node, "uv", f"bitmap {data.shape[1]} x {data.shape[0]}, {kind_of_uv}",
                int(data.shape[0] * data.shape[1]), data[..., :3], to_uv=to_uv,
                center=0.5 * (lo + hi), size=size, scene=scene))
    return found


def set_pixel_angle(scene, sensor=None) -> float:
    """Give every ``cubemap_texture`` of ``scene`` the camera's pixel angle (for its
    ``mipmap`` footprint): 2 tan(fov_x / 2) / width of a perspective sensor (the first
    one by default). Returns the angle (0 for other sensors)."""
    sensor = sensor or (scene.sensors()[0] if scene.sensors() else None)
    if sensor is None:
        return 0.0
    sp = mi.traverse(sensor)
    width = sensor.film().crop_size()[0]
    if "x_fov" not in sp.keys():
        return 0.0
    fov = float(dr.ravel(sp["x_fov"])[0])
    angle = 2.0 * math.tan(math.radians(fov) / 2.0) / width
    cube_mod = _cubemap_module()
    p = mi.traverse(scene)
    changed = False
    for key in p.keys():
        if key.endswith(".pixel_angle") and cube_mod.is_cubemap_texture(p.properties[key][2]):
            p[key] = angle
            changed = True
    if changed:
        p.update()
    return angle


# --------------------------------------------------------- surface queries
def _flags():
    """Ray flags of every query here: all, and the shading normal's derivatives."""
    return mi.RayFlags.All | mi.RayFlags.dNSdUV


def _vec(x: np.ndarray) -> mi.Vector3f:
    return mi.Vector3f(np.ascontiguousarray(np.asarray(x, dtype=np.float32).T))


def _np(x) -> np.ndarray:
    return np.array(x, dtype=np.float64).T


def _cast(tx: TexturedShape, origins: np.ndarray, dirs: np.ndarray):
    """Trace rays in the shape's scene; (si, mask of the rays whose first hit is the shape)."""
    ray = mi.Ray3f(mi.Point3f(_vec(origins)), _vec(dirs))
    si = tx.scene.ray_intersect(ray, _flags(), False)
    return si, np.array(si.is_valid() & (si.shape == mi.ShapePtr(tx.shape)), dtype=bool)


def _take(si, keep: np.ndarray):
    """The lanes of ``si`` where keep is True (a gather)."""
    idx = mi.UInt32(np.nonzero(keep)[0].astype(np.uint32))
    return dr.gather(type(si), si, idx)


def sample_surface(tx: TexturedShape, count: int, seed: int = 0):
    """``count`` points uniform over the shape's area, as surface interactions (found by
    casting a ray back onto each sampled point along its normal); (si, p, n)."""
    rng = np.random.default_rng(seed)
    u = rng.random((count, 2)).astype(np.float32)
    ps = tx.shape.sample_position(0.0, mi.Point2f(u[:, 0], u[:, 1]))
    p, n = _np(ps.p), _np(ps.n)
    delta = 1e-3 * tx.size
    si, hit = _cast(tx, p + delta * n, -n)
    return _take(si, hit), p[hit], n[hit]


def _on_surface(tx: TexturedShape, points: np.ndarray, normals: np.ndarray):
    """Surface interactions at the surface points nearest ``points``, found by rays from
    the shape's centre towards them (well conditioned for any star-shaped object; a hit
    farther than 1 % of the shape's size from its target counts as a miss)."""
    del normals  # the centre rays need none
    d = points - tx.center
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-300)
    si, hit = _cast(tx, np.tile(tx.center, (len(d), 1)), d)
    near = np.linalg.norm(_np(si.p) - points, axis=1) < 0.01 * tx.size
    return si, hit & near


def texel_density(tx: TexturedShape, si) -> np.ndarray:
    """Texels per unit surface area (world units) at surface interactions ``si``."""
    n = _np(si.n)
    if tx.kind == "uv":
        jac = np.linalg.norm(np.cross(_np(si.dp_du), _np(si.dp_dv)), axis=1)
        h, w = tx.data.shape[:2]
        det = abs(np.linalg.det(tx.to_uv[:2, :2]))
        with np.errstate(divide="ignore"):
            return np.where(jac > 0, h * w * det / np.maximum(jac, 1e-300), np.inf)
    tex = tx.texture
    env = tex.env
    h, w = env.param.face_shape(env.resolution)
    m = _matrix(tex.to_world)
    lin = m[:3, :3]
    if tex.coordinate == "position":
        inv = np.linalg.inv(lin)
        q = (_np(si.p) - tx.center) @ inv.T                       # object-space offset
        n_obj = n @ lin                                           # L^T n (unnormalised)
        area = abs(np.linalg.det(inv)) * np.linalg.norm(n_obj, axis=1)  # dA_obj / dA_world
        r = np.linalg.norm(q, axis=1)
        d = q / np.maximum(r, 1e-300)[:, None]
        n_hat = n_obj / np.linalg.norm(n_obj, axis=1, keepdims=True)
        domega = np.abs(np.einsum("ij,ij->i", n_hat, d)) / np.maximum(r, 1e-300) ** 2 * area
    else:
        # the normal map's Jacobian: dω/dA = |(dn/du x dn/dv) · n| / |dp/du x dp/dv|
        num = np.abs(np.einsum("ij,ij->i", np.cross(_np(si.dn_du), _np(si.dn_dv)), n))
        den = np.linalg.norm(np.cross(_np(si.dp_du), _np(si.dp_dv)), axis=1)
        domega = num / np.maximum(den, 1e-300)
        d = _np(tex.direction(si))
    face, uv = env.param.direction_to_map(_vec(d))
    jac = np.array(env.param.jacobian(face, uv), dtype=np.float64)
    return h * w / jac * domega


def _eval_texture(tx: TexturedShape, si, nearest: bool = False) -> np.ndarray:
    """Texture values (n, 3) at ``si``: with the texture's own filter, or nearest."""
    if not nearest:
        return _np(mi.Color3f(tx.texture.eval(si)))
    if tx.kind == "cubemap":
        return _np(tx.texture.env.lookup(tx.texture.direction(si), "nearest"))
    uv = _np(si.uv)
    uvw = np.concatenate([uv, np.ones((len(uv), 1))], axis=1) @ tx.to_uv.T
    h, w = tx.data.shape[:2]
    col = np.floor(uvw[:, 0] * w).astype(np.int64) % w
    row = np.floor(uvw[:, 1] * h).astype(np.int64) % h
    return tx.data[row, col].astype(np.float64)


def seam_samples(tx: TexturedShape, per_edge: int = 4, along: int = 64):
    """Points on the texture's seams, their normals and the tangents across the seams:
    (p, n, a) (k, 3) numpy, or None where the seams are not known.

    * mesh with uv: every edge whose two triangles give its end points different uv,
      at ``per_edge`` points along it;
    * Mitsuba ``sphere`` with uv: the meridian u = 0 (``along`` points) and both poles
      (8 directions across each);
    * ``cubemap_texture`` (position): the 12 cube edges (``along`` points each), cast
      from the centre onto the shape.
    """
    if tx.kind == "cubemap":
        return _cube_edge_samples(tx, along) if tx.texture.coordinate == "position" else None
    if isinstance(tx.shape, mi.Mesh):
        return _mesh_seam_samples(tx, per_edge)
    if tx.shape.class_name() == "Sphere":
        return _sphere_seam_samples(tx, along)
    return None


def _mesh_seam_samples(tx: TexturedShape, per_edge: int):
    mp = mi.traverse(tx.shape)
    v = np.array(mp["vertex_positions"], dtype=np.float64).reshape(-1, 3)
    f = np.array(mp["faces"], dtype=np.int64).reshape(-1, 3)
    if "vertex_texcoords" not in mp.keys():
        return None
    uv = np.array(mp["vertex_texcoords"], dtype=np.float64).reshape(-1, 2)
    # vertices by position (split vertices share one id)
    _, pid = np.unique(np.round(v / (1e-6 * tx.size)).astype(np.int64), axis=0, return_inverse=True)
    pid = pid.ravel()
    ends = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    tri = np.tile(np.arange(len(f)), 3)
    key = np.sort(pid[ends], axis=1)
    order = np.lexsort((key[:, 1], key[:, 0]))
    key, ends, tri = key[order], ends[order], tri[order]
    same = np.all(key[1:] == key[:-1], axis=1)
    i = np.nonzero(same)[0]  # pairs (i, i + 1) share an edge
    e1, e2 = ends[i], ends[i + 1]
    # match the end points by position id, then compare uv
    e2 = np.where((pid[e2[:, 0]] == pid[e1[:, 0]])[:, None], e2, e2[:, ::-1])
    seam = np.any(np.abs(uv[e1] - uv[e2]) > 1e-6, axis=(1, 2))
    if not seam.any():
        return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3))
    e1, t1, t2 = e1[seam], tri[i][seam], tri[i + 1][seam]
    fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    fn /= np.linalg.norm(fn, axis=1, keepdims=True)
    n = fn[t1] + fn[t2]
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    a0, a1 = v[e1[:, 0]], v[e1[:, 1]]
    edge = a1 - a0
    across = np.cross(n, edge)
    across /= np.linalg.norm(across, axis=1, keepdims=True)
    s = (np.arange(per_edge) + 0.5) / per_edge
    p = (a0[:, None, :] + s[None, :, None] * edge[:, None, :]).reshape(-1, 3)
    return p, np.repeat(n, per_edge, axis=0), np.repeat(across, per_edge, axis=0)


def _sphere_seam_samples(tx: TexturedShape, along: int):
    m = _matrix(mi.traverse(tx.shape)["to_world"])
    theta = np.pi * (np.arange(along) + 0.5) / along
    local = np.stack([np.sin(theta), np.zeros(along), np.cos(theta)], -1)   # meridian u = 0
    across = np.tile([0.0, 1.0, 0.0], (along, 1))                          # towards +φ
    az = 2.0 * np.pi * np.arange(8) / 8
    for z in (1.0, -1.0):                                                 # the poles
        local = np.concatenate([local, np.tile([0.0, 0.0, z], (8, 1))])
        across = np.concatenate([across, np.stack([np.cos(az), np.sin(az), np.zeros(8)], -1)])
    p = local @ m[:3, :3].T + m[:3, 3]
    n = local @ np.linalg.inv(m[:3, :3])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    a = across @ m[:3, :3].T
    a -= np.einsum("ij,ij->i", a, n)[:, None] * n
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    return p, n, a


def _cube_edge_samples(tx: TexturedShape, along: int):
    lin = _matrix(tx.texture.to_world)[:3, :3]
    t = np.linspace(-1.0, 1.0, along + 2)[1:-1]
    dirs, across = [], []
    for axis in range(3):                      # the edge runs along this axis
        i, j = [k for k in range(3) if k != axis]
        for si_ in (1.0, -1.0):
            for sj in (1.0, -1.0):
                d = np.zeros((along, 3))
                d[:, axis] = t
                d[:, i], d[:, j] = si_, sj
                m = np.zeros(3)
                m[i], m[j] = si_, -sj           # from the face of axis j to that of axis i
                dirs.append(d)
                across.append(np.tile(m, (along, 1)))
    d = np.concatenate(dirs)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    m = np.concatenate(across)
    # a hair to one side of the edge: a mesh whose own edges lie in the edge's plane
    # (the atlas's seams do) may let a ray exactly through an edge slip between triangles
    d = d + 1e-7 * m
    dw = d @ lin.T
    dw /= np.linalg.norm(dw, axis=1, keepdims=True)
    si, hit = _cast(tx, np.tile(tx.center, (len(dw), 1)), dw)
    p, n = _np(si.p)[hit], _np(si.n)[hit]
    a = (m @ lin.T)[hit]
    a -= np.einsum("ij,ij->i", a, n)[:, None] * n
    norm = np.linalg.norm(a, axis=1)
    ok = norm > 1e-6
    return p[ok], n[ok], a[ok] / norm[ok, None]


def _jump(tx: TexturedShape, p, n, a, eps: float):
    """Jumps across (p, a) with the texture's filter and with nearest lookups; and a
    mask of the points where both sides were found on the surface."""
    si_plus, hit_plus = _on_surface(tx, p + eps * a, n)
    si_minus, hit_minus = _on_surface(tx, p - eps * a, n)
    ok = hit_plus & hit_minus
    filt = np.linalg.norm(_eval_texture(tx, si_plus) - _eval_texture(tx, si_minus), axis=1)
    near = np.linalg.norm(_eval_texture(tx, si_plus, True) - _eval_texture(tx, si_minus, True), axis=1)
    return filt[ok], near[ok], ok


#: Offset across seams, relative to the shape's size (bounding-box diagonal).
SEAM_EPS = 1e-5


def seam_jumps(tx: TexturedShape, eps: float | None = None, interior: int = 4096, seed: int = 1) -> dict:
    """Colour jumps across the seams and, as control, at random interior points.

    Returns
    -------
    dict
        ``seam`` (jumps with the texture's filter), ``seam_texel`` (nearest: the
        neighbouring-texel jump) at the seam points (None when the seams are not
        known), ``interior`` (filter) at ``interior`` random points with random
        tangents, and ``eps`` (world units).
    """
    eps = SEAM_EPS * tx.size if eps is None else eps
    out = {"eps": eps, "seam": None, "seam_texel": None}
    samples = seam_samples(tx)
    if samples is not None and len(samples[0]):
        filt, near, _ = _jump(tx, *samples, eps)
        out["seam"], out["seam_texel"] = filt, near
    si, p, n = sample_surface(tx, interior, seed)
    rng = np.random.default_rng(seed)
    a = np.cross(n, rng.normal(size=n.shape))
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    out["interior"], _, _ = _jump(tx, p, n, a, eps)
    return out


def used_texels(tx: TexturedShape, samples_per_texel: int = 16, seed: int = 2) -> np.ndarray:
    """Mask of the stored texels that some surface point reads (bitmap: (H, W); cube
    map: (F, N, N)).

    * bitmap on a mesh: texels that the uv triangles cover, found with about
      ``samples_per_texel`` uniform points per texel of uv area in each triangle (at
      least one per triangle); bitmap on another shape: all (its uv fills [0, 1]²);
    * cube map, position: texels any of whose 2 x 2 stratum directions, cast from the
      centre, hits the shape; normal: texels read at 64 uniform surface points per texel.
    """
    if tx.kind == "uv":
        h, w = tx.data.shape[:2]
        if not isinstance(tx.shape, mi.Mesh):
            return np.ones((h, w), dtype=bool)
        mp = mi.traverse(tx.shape)
        uv = np.array(mp["vertex_texcoords"], dtype=np.float64).reshape(-1, 2)
        uv = np.concatenate([uv, np.ones((len(uv), 1))], axis=1) @ tx.to_uv.T
        f = np.array(mp["faces"], dtype=np.int64).reshape(-1, 3)
        tri = uv[f][..., :2] * np.array([w, h])
        e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
        area = 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
        counts = np.maximum(1, np.ceil(area * samples_per_texel)).astype(np.int64)
        rng = np.random.default_rng(seed)
        owner = np.repeat(np.arange(len(f)), counts)
        r1, r2 = np.sqrt(rng.random(owner.size)), rng.random(owner.size)
        bary = np.stack([1 - r1, r1 * (1 - r2), r1 * r2], -1)
        pts = np.einsum("ki,kij->kj", bary, tri[owner])  # interior points only: a texel
        # that a triangle merely touches along its border is not read by it
        col = np.clip(np.floor(pts[:, 0]).astype(np.int64), 0, w - 1)
        row = np.clip(np.floor(pts[:, 1]).astype(np.int64), 0, h - 1)
        used = np.zeros((h, w), dtype=bool)
        used[row, col] = True
        return used
    from .lut import texel_points
    env = tx.texture.env
    p = env.param
    if tx.texture.coordinate == "position":
        face, uv = texel_points(p, env.resolution, 2)
        d = _np(p.map_to_direction(face, uv)) @ _matrix(tx.texture.to_world)[:3, :3].T
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        _, hit = _cast(tx, np.tile(tx.center, (len(d), 1)), d)
        return hit.reshape(*p.shape(env.resolution), 4).any(axis=-1)
    si, _, _ = sample_surface(tx, 64 * env.texel_count, seed)
    face, uv = p.direction_to_map(tx.texture.direction(si))
    faces, h, w = p.shape(env.resolution)
    uvn = _np(uv)
    f = np.array(face, dtype=np.int64)
    col = np.clip(np.floor(uvn[:, 0] * w).astype(np.int64), 0, w - 1)
    row = np.clip(np.floor(uvn[:, 1] * h).astype(np.int64), 0, h - 1)
    used = np.zeros((faces, h, w), dtype=bool)
    used[f, row, col] = True
    return used


def _ratio(num: np.ndarray, den: np.ndarray) -> float:
    d = float(np.mean(den))
    return float(np.mean(num)) / d if d > 0 else float("nan")


def analyze_shape(tx: TexturedShape, samples: int = 1 << 16, seed: int = 0) -> dict:
    """Every figure of one textured shape (module docstring); plain numbers, plus
    ``used`` (the texel mask) under the key ``_used``."""
    si, _, _ = sample_surface(tx, samples, seed)
    density = texel_density(tx, si)
    area = float(dr.ravel(tx.shape.surface_area())[0])
    uniform = tx.texels / area
    finite = density[np.isfinite(density)]
    jumps = seam_jumps(tx)
    used = used_texels(tx)
    out = {
        "texels": tx.texels,
        "texels_used": int(used.sum()),
        "area": area,
        "texel_density_uniform": uniform,
        "texel_density_min": float(density.min()),
        "texel_density_max": float(density.max()),
        "texel_density_max_over_min": float(density.max() / density.min()),
        "texel_density_p99_over_p1": float(np.percentile(finite, 99) / np.percentile(finite, 1)),
        "min_density_over_uniform": float(density.min() / uniform),
        "wasted_texels": 1.0 - float(used.sum()) / tx.texels,
        "interior_jump_mean": float(np.mean(jumps["interior"])),
        "seam_points": 0 if jumps["seam"] is None else int(len(jumps["seam"])),
        "seam_jump_mean": None, "seam_jump_max": None, "seam_texel_jump_mean": None,
        "seam_jump_over_texel_jump": None, "seam_jump_max_over_texel_jump": None,
        "_used": used, "_jumps": jumps,
    }
    if jumps["seam"] is not None:
        s, t = jumps["seam"], jumps["seam_texel"]
        step = t > 1e-6
        out.update({
            "seam_jump_mean": float(s.mean()), "seam_jump_max": float(s.max()),
            "seam_texel_jump_mean": float(t.mean()),
            "seam_jump_over_texel_jump": _ratio(s, t),
            "seam_jump_max_over_texel_jump": float(np.max(s[step] / t[step])) if step.any() else 0.0,
        })
    return out


# ---------------------------------------------------------------- images
def _camera_hits(scene, sensor=None):
    """The first hit of every pixel centre's camera ray: (si, (H, W))."""
    sensor = sensor or scene.sensors()[0]
    w, h = (int(x) for x in sensor.film().crop_size())
    y, x = np.mgrid[0:h, 0:w]
    pos = mi.Point2f(((x.ravel() + 0.5) / w).astype(np.float32), ((y.ravel() + 0.5) / h).astype(np.float32))
    ray, _ = sensor.sample_ray(0.0, 0.5, pos, mi.Point2f(0.5))
    return scene.ray_intersect(ray, _flags(), False), (h, w)


def _crop_box(mask: np.ndarray, margin: int = 4):
    rows, cols = np.nonzero(mask.any(axis=1))[0], np.nonzero(mask.any(axis=0))[0]
    if not rows.size:
        return slice(0, mask.shape[0]), slice(0, mask.shape[1])
    return (slice(max(rows[0] - margin, 0), min(rows[-1] + margin + 1, mask.shape[0])),
            slice(max(cols[0] - margin, 0), min(cols[-1] + margin + 1, mask.shape[1])))


#: Colour range of the relative texel-density heatmaps (log scale).
DENSITY_RANGE = (0.125, 8.0)


def _shape_images(tx: TexturedShape, figures: dict, hits, shape_hw, render: np.ndarray,
                  out: Path) -> dict:
    """Render crop, density heatmap on the surface, texel-usage map; {label: rel path}."""
    from . import io as mio
    from .heatmap import save_heatmap, save_texel_heatmap
    folder = out / tx.name
    on = np.array(hits.is_valid() & (hits.shape == mi.ShapePtr(tx.shape)), dtype=bool)
    mask = on.reshape(shape_hw)
    rows, cols = _crop_box(mask)
    values = np.full(mask.size, np.nan)
    if on.any():
        values[on] = texel_density(tx, _take(hits, on)) / figures["texel_density_uniform"]
    values = values.reshape(shape_hw)
    images = {}
    mio.write_image(folder / "render.png", render[rows, cols])
    images["render"] = f"{tx.name}/render.png"
    save_heatmap(folder / "texel_density.png", values[rows, cols],
                 f"Texel density / uniform: {tx.name}\n({tx.mapping})",
                 "texels per area ÷ (texels ÷ area)", log=True, mask=mask[rows, cols],
                 vmin=DENSITY_RANGE[0], vmax=DENSITY_RANGE[1])
    images["texel density (on the surface)"] = f"{tx.name}/texel_density.png"
    used = figures["_used"].astype(np.float64)
    title = (f"Texels read by the surface: {tx.name}, "
             f"{100 * figures['wasted_texels']:.1f} % wasted")
    if tx.kind == "cubemap":
        save_texel_heatmap(folder / "texel_usage.png", tx.texture.env.param, used, title,
                           "1 used, 0 wasted", vmin=0.0, vmax=1.0, cmap="cividis")
    else:
        save_heatmap(folder / "texel_usage.png", used, title, "1 used, 0 wasted",
                     vmin=0.0, vmax=1.0, cmap="cividis")
    images["texel usage"] = f"{tx.name}/texel_usage.png"
    return images


# ------------------------------------------------------------ the command
#: Figures written for every configuration, in report order.
METRIC_KEYS = ("texel_density_max_over_min", "texel_density_p99_over_p1",
               "min_density_over_uniform", "wasted_texels", "seam_jump_mean", "seam_jump_max",
               "seam_texel_jump_mean", "seam_jump_over_texel_jump",
               "seam_jump_max_over_texel_jump", "interior_jump_mean")


#: Row labels of the terminal table, by metric.
METRIC_LABELS = {
    "texel_density_max_over_min": "texel density max / min",
    "texel_density_p99_over_p1": "texel density p99 / p1",
    "min_density_over_uniform": "least density / uniform",
    "wasted_texels": "wasted texels",
    "seam_jump_mean": "seam jump, mean",
    "seam_jump_max": "seam jump, max",
    "seam_texel_jump_mean": "neighbouring-texel jump at the seams, mean",
    "seam_jump_over_texel_jump": "seam jump / texel jump (means)",
    "seam_jump_max_over_texel_jump": "seam jump / texel jump, max",
    "interior_jump_mean": "jump at interior points (control)",
}


def _cell(key: str, value) -> str:
    if value is None:
        return "–"
    if key == "wasted_texels":
        return f"{100 * value:.1f} %"
    return f"{value:.4g}"


def print_texturing_table(results: dict, console=None):
    """The figures of :func:`compare_texturing` as a rich table: one column per
    textured shape, one row per figure (transposed, so that it fits a terminal)."""
    from rich.console import Console
    from rich.table import Table

    configs = results["configurations"]
    table = Table(title=f"mi-envmap compare-texturing: {results['settings']['scene']}",
                  header_style="bold")
    table.add_column("figure", style="bold", no_wrap=True)
    for c in configs:
        table.add_column(c["name"], justify="right")
    table.add_row("mapping", *[c["mapping"] for c in configs], style="dim")
    table.add_row("texels (used)", *[f"{c['texels']:,} ({c['texels_used']:,})" for c in configs])
    table.add_row("seam points", *[str(c["seam_points"]) for c in configs])
    for key in METRIC_KEYS:
        table.add_row(METRIC_LABELS[key], *[_cell(key, c["metrics"][key]) for c in configs])
    if console is None:
        console = Console()
        if not console.is_terminal:
            console = Console(width=160)
    console.print(table)
    return table


def compare_texturing(scene_path, out_dir, spp: int | None = None, samples: int = 1 << 16,
                      force: bool = False, scene_params: dict | None = None) -> dict:
    """Load the scene, analyse every textured shape, write the images and the report.

    Returns
    -------
    dict
        The results structure of :mod:`mi_envmap.report` (also written to ``out_dir``).
    """
    from . import _runtime
    from . import io as mio
    from .limits import BYTES_PER_SURFACE_POINT, check_memory, check_render
    from .report import write_report
    from .scene import load_file, naming

    folder = mio.OutputFolder(out_dir, force, inputs=[scene_path])
    check_memory(samples * BYTES_PER_SURFACE_POINT, f"{scene_path}: {samples:,} surface points")
    timings = {}
    start = time.perf_counter()
    with naming(scene_path):
        scene = load_file(scene_path, **(scene_params or {}))
    if not scene.sensors():
        raise InputError(f"{scene_path}: the scene has no sensor")
    set_pixel_angle(scene)
    shapes = sorted(textured_shapes(scene), key=lambda t: t.name)
    if not shapes:
        raise InputError(f"{scene_path}: no shape of the scene is textured by a 'bitmap' or a "
                         "'cubemap_texture'")
    timings["load"] = time.perf_counter() - start
    start = time.perf_counter()
    spp = spp or int(scene.sensors()[0].sampler().sample_count())
    width, height = (int(c) for c in scene.sensors()[0].film().crop_size())
    check_render(width * height, spp, str(scene_path))
    with folder:  # created by its first file
        out = folder.path
        render = np.array(mi.render(scene, spp=spp), dtype=np.float32)[..., :3]
        timings["render"] = time.perf_counter() - start
        mio.write_image(out / "scene_render.exr", render)
        mio.write_image(out / "scene_render.png", render)
        hits, shape_hw = _camera_hits(scene)
        configs = []
        for tx in shapes:
            start = time.perf_counter()
            figures = analyze_shape(tx, samples)
            images = _shape_images(tx, figures, hits, shape_hw, render, out)
            timings[f"analysis {tx.name}"] = time.perf_counter() - start
            configs.append({
                "name": tx.name, "kind": tx.kind, "mapping": tx.mapping, "texels": tx.texels,
                "texels_used": figures["texels_used"], "seam_points": figures["seam_points"],
                "area": figures["area"], "texel_density_uniform": figures["texel_density_uniform"],
                "metrics": {k: figures[k] for k in METRIC_KEYS}, "images": images})
        results = {
            "settings": {"scene": str(scene_path), "spp": spp, "surface_samples": samples,
                         "seam_eps_relative": SEAM_EPS, "scene_params": dict(scene_params or {}),
                         "density_heatmap_range": list(DENSITY_RANGE)},
            "versions": {"mitsuba": mi.__version__, "drjit": dr.__version__,
                         "variant": mi.variant() or _runtime.DEFAULT_VARIANT},
            "timings": timings,
            "configurations": configs,
        }
        write_report(results, out)
        return results


def _scene_param(text: str):
    key, sep, value = text.partition("=")
    if not sep or not key:
        import argparse
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {text!r}")
    return key, value


def add_compare_texturing_parser(sub) -> None:
    """Add ``compare-texturing`` to the CLI's subparsers (called by ``mi_envmap.cli``)."""
    from .cli import _positive_int
    p = sub.add_parser(
        "compare-texturing", help="texture atlas / UV against cube-map texturing of a scene's shapes",
        description="For every shape of SCENE textured by a 'bitmap' (through its uv) or a "
                    "'cubemap_texture': texel density over the surface (max/min, heatmap on the "
                    "surface), colour jumps across the seams against the neighbouring-texel "
                    "jump, and wasted texels. Writes EXR + PNG heatmaps, report.json/csv/html "
                    "and prints a table.")
    p.add_argument("scene", metavar="SCENE", help="Mitsuba scene file (XML), e.g. scenes/texturing.xml")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (must be empty unless --force)")
    p.add_argument("--force", action="store_true", help="write into a non-empty output folder")
    p.add_argument("--spp", type=_positive_int, default=None,
                   help="samples per pixel of the render (default: the scene's own)")
    p.add_argument("--samples", type=_positive_int, default=1 << 16,
                   help="surface points for the texel density (default 65536)")
    p.add_argument("-D", "--define", type=_scene_param, action="append", default=[], metavar="NAME=VALUE",
                   help="scene parameter ($NAME in the XML), repeatable")
    p.set_defaults(func=cmd_compare_texturing)


def cmd_compare_texturing(args) -> int:
    results = compare_texturing(args.scene, args.out, spp=args.spp, samples=args.samples,
                                force=args.force, scene_params=dict(args.define))
    print_texturing_table(results)
    print(f"report, heatmaps and renders: {args.out}")
    return 0
