"""A bare mesh textured every way at one texel budget: the scenes ``compare-texturing``
measures when it is given a mesh instead of a scene.

:func:`prepare` reads the mesh (closed: a polycube and a cube map's centre need a
solid), builds its polycube and fixes the budget; :func:`write_views` writes, for each
method, the textured mesh, its texture and a scene file that shows it (renderable with
``mi-envmap render``), into a folder of its own:

* ``xatlas``: an atlas by xatlas (charts and packing, :func:`.atlas.xatlas_atlas`)
  read by Mitsuba's ``bitmap`` (bilinear, clamped to the image's edge);
* ``uv``: the mesh's own uv, where it has one (e.g. the rounded box's per-face atlas),
  baked into a square image the same way;
* ``cube``: ``cubemap_texture`` about the bounding box's centre, each texel the mean
  of the content at the surface points its stratum directions meet first from there;
* ``polycube``: ``polycube_texture`` on the mesh's polycube map
  (:func:`mi_envmap.polycube.build`), baked through the inverse map.

Equal budgets: the polycube takes the largest power-of-two tile T with
squares x T² <= ``texels`` (its mip chain halves T), and its texel count is then the
budget of the others (without the polycube: ``texels``): the cube map's face edge N the
largest multiple of 2^L (L the coarse mip level measured) with 6 N² within it, each
atlas the largest image whose sides are multiples of 2^L within it.

The content (:func:`.assets.position_pattern`) is a colour function of the position
with a wavelength of :data:`.assets.WAVELENGTH_TEXELS` texel spacings at the uniform
density (sqrt(area / budget)); every texture is its area-filtered bake, 2 x 2 strata
per texel. The camera looks at the bounding box's centre from the fixed direction
:data:`VIEW_DIRECTION`, far enough for its bounding sphere to fill the frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import mitsuba as mi
import numpy as np

from ..errors import InputError
from ..limits import check_texel_budget
from ..param.cube import CubeMap
from .assets import WAVELENGTH_TEXELS, position_pattern

__all__ = ["MESH_METHODS", "METHOD_LABELS", "DEFAULT_TEXELS", "VIEW_DIRECTION", "FIELD_OF_VIEW", "FILM",
           "BAKE_SAMPLES", "FILTER_PARAMETERS", "MeshCase", "is_scene_file", "prepare", "camera_lookat",
           "view_names", "write_views"]

#: The methods ``--methods`` offers for a bare mesh ('atlas' is xatlas's and, where the
#: mesh has uv, its own).
MESH_METHODS = ("atlas", "cube", "polycube")
#: The method of each view, as the report names it.
METHOD_LABELS = {"xatlas": "atlas (xatlas)", "uv": "atlas (own uv)", "cube": "cube map",
                 "polycube": "polycube map"}
#: Default texel budget of each method.
DEFAULT_TEXELS = 1 << 16
#: Where the camera looks from (towards the bounding box's centre), +Y up.
VIEW_DIRECTION = (0.45, 0.75, 1.0)
#: Horizontal field of view of the camera (degrees).
FIELD_OF_VIEW = 30.0
#: Film (width, height) and samples per pixel of the scenes (their $width, $height, $spp).
FILM = (480, 360, 16)
#: Strata per texel axis of every bake.
BAKE_SAMPLES = 2
#: The $ parameters of the cube-map and polycube scenes that the atlases' (Mitsuba's
#: bitmap: bilinear, no mip-mapping, no seamless mode) do not take.
FILTER_PARAMETERS = ("filter", "seamless")


@dataclass
class MeshCase:
    """A bare mesh ready to be textured (:func:`prepare`)."""

    #: the mesh file
    path: Path
    #: the mesh's name (file stem): the configurations are ``<name>-<method>``
    name: str
    #: the closed mesh (merged vertices, vertex normals)
    mesh: object
    #: the mesh's own uv mesh (vertices, normals, faces, texcoords), where it has one
    own_uv: dict | None
    #: the methods to write: a subset of MESH_METHODS
    methods: tuple
    #: the polycube map (polycube method) and its tile size
    polycube: object
    tile: int | None
    #: every method's texel budget
    budget: int
    #: sides of atlases and the cube map's face edge are multiples of this (2^mip level)
    multiple: int
    #: the content: mi.Point3f -> mi.Color3f
    content: Callable


def is_scene_file(path) -> bool:
    """Whether an input of ``compare-texturing`` is a scene (XML) rather than a mesh."""
    return Path(path).suffix.lower() == ".xml"


def _own_uv(path: Path) -> dict | None:
    """The mesh's own uv as Mitsuba reads it (PLY, OBJ), or None."""
    if path.suffix.lower() not in (".ply", ".obj"):
        return None
    try:
        shape = mi.load_dict({"type": path.suffix.lower()[1:], "filename": str(path)})
    except Exception as e:  # Mitsuba raises RuntimeError with its own message
        raise InputError(f"{path}: Mitsuba cannot read the mesh ({str(e).splitlines()[0]})") from None
    if not shape.has_vertex_texcoords():
        return None
    mp = mi.traverse(shape)
    v = np.array(mp["vertex_positions"], dtype=np.float64).reshape(-1, 3)
    n = np.array(mp["vertex_normals"], dtype=np.float64).reshape(-1, 3) if shape.has_vertex_normals() \
        else np.zeros_like(v)
    return {"vertices": v, "normals": n, "faces": np.array(mp["faces"], dtype=np.int64).reshape(-1, 3),
            "texcoords": np.array(mp["vertex_texcoords"], dtype=np.float64).reshape(-1, 2)}


def prepare(path, methods=MESH_METHODS, texels: int = DEFAULT_TEXELS, cell: float | None = None,
            mip_level: int = 2) -> MeshCase:
    """Read a bare mesh, build its polycube (``cell``: world units; by default
    :func:`mi_envmap.polycube.default_cell`, or the nearest cell whose map does not fold:
    :func:`mi_envmap.polycube.fold_free`) and fix the budget (module docstring).

    Raises
    ------
    InputError
        A missing, unreadable or open mesh; a cell the polycube cannot use or whose map
        folds (the default's and the cells tried near it, or the ``cell`` given); a budget
        below one texel per polycube square or below a 2 x 2 cube map.
    """
    from .. import polycube

    path = Path(path)
    check_texel_budget(texels, "--texels")
    mesh = polycube.read_mesh(path)
    methods = tuple(m for m in MESH_METHODS if m in methods)
    result, tile, budget = None, None, int(texels)
    if "polycube" in methods:
        result = polycube.fold_free(path, cell, search=cell is None)
        n = result.surface.count
        if texels < n:
            raise InputError(f"{path}: --texels {texels} is too small for its polycube: {n} squares "
                             f"need at least {n} texels (tiles of 1 texel); give --texels >= {n} "
                             "or a larger --cell")
        tile = 1 << int(math.floor(math.log2(math.sqrt(texels / n))))
        while n * (2 * tile) ** 2 <= texels:      # float rounding of the logarithm
            tile *= 2
        budget = n * tile * tile
    if budget < 6 * 4:
        raise InputError(f"{path}: --texels {texels} is too small: a cube map needs at least 24")
    area = 0.5 * np.linalg.norm(np.cross(mesh.vertices[mesh.faces[:, 1]] - mesh.vertices[mesh.faces[:, 0]],
                                         mesh.vertices[mesh.faces[:, 2]] - mesh.vertices[mesh.faces[:, 0]]),
                                axis=1).sum()
    centre = 0.5 * (mesh.vertices.min(axis=0) + mesh.vertices.max(axis=0))
    wavelength = WAVELENGTH_TEXELS * math.sqrt(area / budget)
    return MeshCase(path, path.stem, mesh, _own_uv(path) if "atlas" in methods else None, methods,
                    result, tile, budget, 1 << mip_level, position_pattern(centre, wavelength))


# ------------------------------------------------------------------ scenes
def camera_lookat(lo: np.ndarray, hi: np.ndarray, aspect: float) -> tuple[np.ndarray, np.ndarray]:
    """(origin, target) of a camera that looks at the box [lo, hi] from
    :data:`VIEW_DIRECTION` with :data:`FIELD_OF_VIEW` (horizontal) on a film of width /
    height ``aspect``: its bounding sphere just fits the narrower field of view."""
    target = 0.5 * (lo + hi)
    radius = 0.5 * float(np.linalg.norm(hi - lo))
    half_x = math.radians(FIELD_OF_VIEW) / 2.0
    half = min(half_x, math.atan(math.tan(half_x) / aspect))
    d = np.asarray(VIEW_DIRECTION, dtype=np.float64)
    return target + d / np.linalg.norm(d) * radius / math.sin(half), target


_SCENE = """<?xml version="1.0" encoding="utf-8"?>
<!--
    {title}
    Written by mi-envmap compare-texturing from {source}: the mesh, its texture
    ({texture_file}) and this scene. Render: mi-envmap render scene.xml -o out.exr
    Parameters (-D NAME=VALUE): spp, width, height{filter_note}.
-->
<scene version="3.0.0">
    <default name="spp" value="{spp}"/>
    <default name="width" value="{width}"/>
    <default name="height" value="{height}"/>{defaults}

    <!-- a white sky seen only through the object: each pixel shows the texture (times
         the sky the object does not hide from itself) -->
    <integrator type="direct">
        <integer name="emitter_samples" value="0"/>
        <integer name="bsdf_samples" value="1"/>
        <boolean name="hide_emitters" value="true"/>
    </integrator>

    <sensor type="perspective">
        <float name="fov" value="{fov:g}"/>
        <transform name="to_world">
            <lookat origin="{origin}" target="{target}" up="0, 1, 0"/>
        </transform>
        <sampler type="independent">
            <integer name="sample_count" value="$spp"/>
        </sampler>
        <film type="hdrfilm">
            <integer name="width" value="$width"/>
            <integer name="height" value="$height"/>
            <rfilter type="box"/>
        </film>
    </sensor>

    <emitter type="constant">
        <rgb name="radiance" value="1"/>
    </emitter>

    <shape type="ply" id="{name}">
        <string name="filename" value="{mesh_file}"/>
        <bsdf type="diffuse">
{texture}
        </bsdf>
    </shape>
</scene>
"""

_FILTER_DEFAULTS = """
    <default name="filter" value="bilinear"/>
    <default name="seamless" value="true"/>"""


def _xyz(p) -> str:
    return ", ".join(f"{float(c):.6g}" for c in p)


def _scene_text(case: MeshCase, name: str, title: str, mesh_file: str, texture_file: str,
                texture: str, filtered: bool) -> str:
    lo, hi = case.mesh.vertices.min(axis=0), case.mesh.vertices.max(axis=0)
    width, height, spp = FILM
    origin, target = camera_lookat(lo, hi, width / height)
    return _SCENE.format(title=title, source=case.path.name, texture_file=texture_file, spp=spp,
                         width=width, height=height, fov=FIELD_OF_VIEW, origin=_xyz(origin),
                         target=_xyz(target), name=name, mesh_file=mesh_file, texture=texture,
                         defaults=_FILTER_DEFAULTS if filtered else "",
                         filter_note=", filter (nearest, bilinear, mipmap), seamless" if filtered else "")


def _ply(vertices, faces, normals, texcoords=None, comment: str = "") -> bytes:
    from ..mitsuba.meshes import ply_bytes

    columns = {f"n{c}": normals[:, k] for k, c in enumerate("xyz")}
    if texcoords is not None:
        columns.update(u=texcoords[:, 0], v=texcoords[:, 1])
    return ply_bytes(np.asarray(vertices, dtype=np.float32), np.asarray(faces, dtype=np.uint32),
                     columns, comment=comment)


def _bitmap_node(texture_file: str) -> str:
    return (f'            <texture type="bitmap" name="reflectance">\n'
            f'                <string name="filename" value="{texture_file}"/>\n'
            f'                <boolean name="raw" value="true"/>\n'
            f'                <string name="filter_type" value="bilinear"/>\n'
            f'                <string name="wrap_mode" value="clamp"/>\n'
            f'            </texture>')


def _atlas_files(case: MeshCase, uv_mesh: dict, shape_hw, label: str) -> dict:
    from .atlas import bake_uv

    image, _ = bake_uv(uv_mesh["vertices"], uv_mesh["faces"], uv_mesh["texcoords"], case.content,
                       shape_hw, BAKE_SAMPLES)
    return {"mesh.ply": _ply(uv_mesh["vertices"], uv_mesh["faces"], uv_mesh["normals"], uv_mesh["texcoords"],
                             f"mi-envmap {case.name}, {label}"),
            "texture.exr": image}


def _cube_texels(case: MeshCase, resolution: int) -> np.ndarray:
    """The cube map (6, N, N, 3) of the content seen from the bounding box's centre:
    each texel the mean over its 2 x 2 stratum directions of the content at the first
    surface point each meets; texels none of whose directions meets the surface take
    the value of the nearest texel of their face that does."""
    from scipy import ndimage

    from .. import param
    from ..param.base import texel_points
    from ..mitsuba.meshes import mitsuba_mesh

    cube = param.get(CubeMap.name)
    centre = 0.5 * (case.mesh.vertices.min(axis=0) + case.mesh.vertices.max(axis=0))
    scene = mi.load_dict({"type": "scene", "mesh": mitsuba_mesh(case.mesh.vertices, case.mesh.faces)})
    face, uv = texel_points(cube, resolution, BAKE_SAMPLES)
    d = cube.map_to_direction(face, uv)
    si = scene.ray_intersect(mi.Ray3f(mi.Point3f(*[float(c) for c in centre]), d))
    hit = np.array(si.is_valid(), dtype=bool)
    values = np.array(case.content(si.p), dtype=np.float64).T
    strata = BAKE_SAMPLES * BAKE_SAMPLES
    shape = cube.shape(resolution)
    count = hit.reshape(-1, strata).sum(axis=1)
    total = np.where(hit[:, None], values, 0.0).reshape(-1, strata, 3).sum(axis=1)
    texels = (total / np.maximum(count, 1)[:, None]).reshape(*shape, 3)
    seen = (count > 0).reshape(shape)
    for f in range(shape[0]):                       # six faces: each filled on its own
        if seen[f].any() and not seen[f].all():
            _, (ri, ci) = ndimage.distance_transform_edt(~seen[f], return_indices=True)
            texels[f] = texels[f][ri, ci]
    return texels.astype(np.float32)


_DESCRIPTIONS = {"xatlas": "charts and packing by xatlas, Mitsuba's bitmap",
                 "uv": "the mesh's own uv, Mitsuba's bitmap",
                 "cube": "cubemap_texture about the bounding box's centre",
                 "polycube": "polycube_texture on the mesh's polycube map"}


def _views(case: MeshCase) -> list[tuple[str, str, str]]:
    """(method key, configuration name, label) of every view of the case, in order."""
    out = []
    for method in case.methods:
        if method == "atlas":
            out.append(("xatlas", f"{case.name}-xatlas", METHOD_LABELS["xatlas"]))
            if case.own_uv is not None:
                out.append(("uv", f"{case.name}-uv", METHOD_LABELS["uv"]))
        else:
            out.append((method, f"{case.name}-{method}", METHOD_LABELS[method]))
    return out


def view_names(case: MeshCase) -> list[str]:
    """The configuration names :func:`write_views` makes for ``case``."""
    return [name for _, name, _ in _views(case)]


def _view_files(case: MeshCase, key: str, label: str) -> tuple[dict, str]:
    """The files of one view of ``case`` (by name: bytes, an image, or a
    ``(parameterization, texels)`` map) and the XML of its ``reflectance`` texture."""
    from ..polycube.tiles import pack_tiles
    from .atlas import xatlas_atlas

    m = case.multiple
    if key == "xatlas":
        atlas = xatlas_atlas(case.mesh.vertices, case.mesh.faces, case.mesh.normals, case.budget, m)
        files = _atlas_files(case, atlas, atlas["shape"], label)
        texture = _bitmap_node("texture.exr")
    elif key == "uv":
        side = max(m, m * int(math.isqrt(case.budget) // m))
        files = _atlas_files(case, case.own_uv, (side, side), label)
        texture = _bitmap_node("texture.exr")
    elif key == "cube":
        n = m * int(math.isqrt(case.budget // 6) // m) or math.isqrt(case.budget // 6)
        files = {"mesh.ply": _ply(case.mesh.vertices, case.mesh.faces, case.mesh.normals,
                                  comment=f"mi-envmap {case.name}"),
                 "cube.exr": (CubeMap.name, _cube_texels(case, n))}
        centre = 0.5 * (case.mesh.vertices.min(axis=0) + case.mesh.vertices.max(axis=0))
        texture = ('            <texture type="cubemap_texture" name="reflectance">\n'
                   '                <string name="filename" value="cube.exr"/>\n'
                   f'                <point name="center" x="{centre[0]:.6g}" y="{centre[1]:.6g}" '
                   f'z="{centre[2]:.6g}"/>\n'
                   '                <string name="filter" value="$filter"/>\n'
                   '                <boolean name="seamless" value="$seamless"/>\n'
                   '            </texture>')
    else:
        r = case.polycube
        tiles, _ = r.bake(case.content, case.tile, BAKE_SAMPLES)
        contents = r.file_contents()
        contents["polycube_report.json"] = contents.pop("report.json")
        files = {**contents, "texture.exr": pack_tiles(tiles)}
        texture = ('            <texture type="polycube_texture" name="reflectance">\n'
                   '                <string name="polycube" value="polycube.json"/>\n'
                   '                <string name="filename" value="texture.exr"/>\n'
                   '                <string name="filter" value="$filter"/>\n'
                   '                <boolean name="seamless" value="$seamless"/>\n'
                   '            </texture>')
    return files, texture


def write_views(case: MeshCase, out: Path) -> list[tuple[str, str, Path, bool]]:
    """Write every view of ``case`` into ``out / <name>/`` (mesh, texture, scene.xml,
    and for the polycube its files of :meth:`~mi_envmap.polycube.PolycubeResult.file_contents`,
    its report as ``polycube_report.json``), each file atomically.

    Returns
    -------
    list of (configuration name, method label, scene file, whether the scene takes
    :data:`FILTER_PARAMETERS`)
    """
    from .. import io as mio

    written = []
    for key, name, label in _views(case):
        folder = out / name
        title = f"{case.name}: {label} ({_DESCRIPTIONS[key]}), {case.budget:,}-texel budget"
        files, texture = _view_files(case, key, label)
        mesh_file = next(f for f in files if f.endswith("_polycube.ply") or f == "mesh.ply")
        texture_file = next(f for f in files if f.endswith(".exr"))
        files["scene.xml"] = _scene_text(case, name, title, mesh_file, texture_file, texture,
                                         key in ("cube", "polycube")).encode()
        blobs = [(folder / f, lambda tmp, data=data: tmp.write_bytes(data))
                 for f, data in files.items() if isinstance(data, bytes)]
        mio.write_atomic(blobs)
        for f, data in files.items():
            if isinstance(data, tuple):               # (parameterization, texels): a map file
                mio.write_map(folder / f, *data)
            elif not isinstance(data, bytes):
                mio.write_image(folder / f, data)
        written.append((name, label, folder / "scene.xml", key in ("cube", "polycube")))
    return written
