#!/usr/bin/env python3
"""Write every generated file of the scenes in scenes/ (deterministic): the meshes in
scenes/meshes/,

  sphere_8x16.ply      a coarse uv sphere, 8 rings x 16 segments   (tessellated_spheres.xml)
  sphere_64x128.ply    a fine uv sphere, 64 rings x 128 segments   (tessellated_spheres.xml)
  torus.ply            a torus, major radius 0.7, tube 0.28        (glossy_objects.xml)
  rounded_box.ply      a closed rounded box, half size 0.5         (interreflection.xml)
  box.ply              a unit cube, flat faces                     (diffuse_blocks.xml)

all with exact unit vertex normals, triangles counter-clockwise seen from outside,
binary little-endian PLY written by Mitsuba's ``Mesh.write_ply`` (the spheres are
mi_envmap.mitsuba.meshes.uv_sphere, the rounded box mi_envmap.texturing.rounded_box, the mesh
of scenes/texturing.xml, its uv left out); and the parts of diffuse_blocks.xml in
scenes/diffuse_blocks/:

  blocks.xml           the scene's 36 boxes, placed at random (seed 18), that it includes
  sky.hdr              its sky: a Radiance .hdr lat-long panorama, 512 x 256, a sky
                       gradient over a dark ground and a sun 1 degree across (:data:`SKY`)

tests/mitsuba/test_scenes.py checks that the committed files hold what this script makes.

    .venv/bin/python scripts/make_scenes.py [SCENES_FOLDER]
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
    "box.ply": ("box", {"half": 0.5}),
}
#: diffuse_blocks.xml's boxes: how many, the seed that places them, the BSDF ids they refer to
BLOCKS = {"count": 36, "seed": 18, "bsdfs": ("clay", "stone", "moss")}
#: diffuse_blocks.xml's sky: size, sun (degrees; radiance), sky colours (linear RGB)
SKY = {"width": 512, "height": 256, "sun_azimuth": 130.0, "sun_elevation": 35.0, "sun_radius": 0.5,
       "sun": (3000.0, 2700.0, 2300.0), "zenith": (0.25, 0.45, 1.1), "horizon": (1.0, 0.95, 0.85),
       "ground": (0.18, 0.16, 0.13)}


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


def box_arrays(half: float):
    """Vertices, normals and faces of an axis-aligned cube of half size ``half``, each face
    its own 4 vertices with the face's normal (flat shading)."""
    vertices, normals, faces = [], [], []
    for axis in range(3):
        for sign in (1.0, -1.0):
            n = np.zeros(3)
            n[axis] = sign
            u, v = np.zeros(3), np.zeros(3)
            u[(axis + 1) % 3], v[(axis + 2) % 3] = 1.0, sign
            corners = [n + a * u + b * v for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
            base = len(vertices)
            vertices += [half * c for c in corners]
            normals += [n] * 4
            faces += [(base, base + 1, base + 2), (base, base + 2, base + 3)]
    vertices, normals, faces = np.array(vertices), np.array(normals), np.array(faces)
    _check_outward(vertices, normals, faces)
    return vertices.astype(np.float32), normals.astype(np.float32), faces.astype(np.uint32)


def mesh_arrays(kind: str, options: dict):
    """(vertices, normals, faces) of one entry of :data:`MESHES`."""
    if kind == "uv_sphere":
        from mi_envmap.mitsuba.meshes import uv_sphere_arrays
        return uv_sphere_arrays(options["rings"], options["segments"])
    if kind == "torus":
        return torus_arrays(**options)
    if kind == "rounded_box":
        from mi_envmap.texturing import rounded_box
        box = rounded_box(options["half"], options["radius"])
        return box["vertices"], box["normals"], box["faces"]
    if kind == "box":
        return box_arrays(**options)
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


def blocks_xml(count: int, seed: int, bsdfs) -> str:
    """diffuse_blocks/blocks.xml: ``count`` boxes of box.ply on a jittered 6 x 6 grid over
    [-3, 3]^2, standing on y = -1, random sizes and turns about +Y, each referring to one
    of the BSDF ids ``bsdfs`` (defined by the scene that includes the file)."""
    rng = np.random.default_rng(seed)
    side = int(np.ceil(np.sqrt(count)))
    lines = ['<?xml version="1.0" encoding="utf-8"?>',
             "<!-- Made by scripts/make_scenes.py: the boxes of scenes/diffuse_blocks.xml. -->",
             '<scene version="3.0.0">']
    for k in range(count):
        size = rng.uniform([0.3, 0.3, 0.3], [0.7, 1.5, 0.7])
        x, z = (np.array(divmod(k, side)) + 0.5 + rng.uniform(-0.2, 0.2, 2)) * (6.0 / side) - 3.0
        turn, bsdf = rng.uniform(0.0, 90.0), bsdfs[rng.integers(len(bsdfs))]
        lines += [f'    <shape type="ply" id="block_{k:02d}">',
                  '        <string name="filename" value="meshes/box.ply"/>',
                  '        <transform name="to_world">',
                  f'            <scale x="{size[0]:.4f}" y="{size[1]:.4f}" z="{size[2]:.4f}"/>',
                  f'            <rotate y="1" angle="{turn:.3f}"/>',
                  f'            <translate x="{x:.4f}" y="{size[1] / 2 - 1.0:.4f}" z="{z:.4f}"/>',
                  '        </transform>',
                  f'        <ref id="{bsdf}"/>',
                  '    </shape>']
    return "\n".join(lines + ["</scene>", ""])


def sky_panorama(width: int, height: int, sun_azimuth: float, sun_elevation: float, sun_radius: float, sun,
                 zenith, horizon, ground, subsamples: int = 4) -> np.ndarray:
    """(height, width, 3) float32 lat-long texels in Mitsuba's envmap convention (u = azimuth /
    360, v = polar angle / 180): a horizon-to-zenith gradient, a flat ground below, and a sun
    disc of ``sun_radius`` degrees whose share of each texel is counted on ``subsamples``^2
    points (so that its power does not hang on where texel centres fall)."""
    from mi_envmap.maps.sources import direction_from_angles
    s = (np.arange(subsamples) + 0.5) / subsamples
    u = ((np.arange(width)[:, None] + s[None, :]) / width).ravel()
    v = ((np.arange(height)[:, None] + s[None, :]) / height).ravel()
    phi, theta = 2.0 * np.pi * u[None, :], np.pi * v[:, None]
    d = np.stack(np.broadcast_arrays(np.sin(phi) * np.sin(theta), np.cos(theta), -np.cos(phi) * np.sin(theta)), -1)
    y = d[..., 1:2]
    sky = np.asarray(horizon) + (np.asarray(zenith) - np.asarray(horizon)) * np.sqrt(np.clip(y, 0.0, 1.0))
    radiance = np.where(y >= 0.0, sky, np.asarray(ground))
    axis = np.array(direction_from_angles(sun_azimuth, sun_elevation))
    in_sun = (d @ axis >= np.cos(np.radians(sun_radius)))[..., None]
    radiance = np.where(in_sun, np.asarray(sun), radiance)
    return radiance.reshape(height, subsamples, width, subsamples, 3).mean(axis=(1, 3)).astype(np.float32)


def write_diffuse_blocks(folder) -> list[Path]:
    """Write diffuse_blocks/blocks.xml and diffuse_blocks/sky.hdr under the scenes folder ``folder``."""
    import mitsuba as mi
    out = Path(folder) / "diffuse_blocks"
    out.mkdir(parents=True, exist_ok=True)
    blocks, sky = out / "blocks.xml", out / "sky.hdr"
    tmp = blocks.with_name(blocks.name + ".tmp")
    tmp.write_text(blocks_xml(**BLOCKS), encoding="utf-8")
    tmp.replace(blocks)
    tmp = sky.with_name("sky.tmp.hdr")
    mi.Bitmap(sky_panorama(**SKY)).write(str(tmp))
    tmp.replace(sky)
    return [blocks, sky]


def main() -> int:
    import mi_envmap
    folder = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parent.parent / "scenes"
    mi_envmap.set_variant()
    for path in write_all(folder / "meshes") + write_diffuse_blocks(folder):
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
