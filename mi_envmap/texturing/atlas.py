"""Texture atlases of a bare mesh: charts and packing by xatlas at a texel budget
(:func:`xatlas_atlas`), and the area-filtered bake of any content into a mesh's uv,
xatlas's or the mesh's own (:func:`bake_uv`).

Conventions as Mitsuba's ``bitmap`` reads a mesh's uv: texel (row, column) of an
H x W image covers u in [column, column + 1] / W, v in [row, row + 1] / H.
"""

from __future__ import annotations

import math
from typing import Callable

import mitsuba as mi
import numpy as np

from ..errors import InputError

__all__ = ["xatlas_atlas", "padded_size", "uv_barycentrics", "bake_uv", "PADDING"]

#: Texels xatlas leaves between charts (besides the room it keeps for bilinear
#: filtering); :func:`bake_uv` fills them from the nearest chart texel.
PADDING = 1
#: Largest number of xatlas runs spent finding the texel scale that fills the budget.
_SEARCH_RUNS = 6
#: A search stops once the atlas holds this share of the budget.
_GOOD_ENOUGH = 0.97


def padded_size(n: int, multiple: int) -> int:
    """``n`` rounded up to a multiple of ``multiple``."""
    return -(-n // multiple) * multiple


def _xatlas_run(vertices, faces, normals, texels_per_unit: float):
    import xatlas

    atlas = xatlas.Atlas()
    atlas.add_mesh(vertices.astype(np.float32), faces.astype(np.uint32), normals.astype(np.float32))
    pack = xatlas.PackOptions()
    pack.padding = PADDING
    pack.bilinear = True
    pack.texels_per_unit = float(texels_per_unit)
    atlas.generate(pack_options=pack)
    vmap, split_faces, uv = atlas[0]
    return (atlas.width, atlas.height), vmap, split_faces, uv


def xatlas_atlas(vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray, budget: int,
                 multiple: int = 1) -> dict:
    """The mesh's atlas by xatlas, packed to fill at most ``budget`` texels.

    xatlas makes the charts and packs them at a texel scale (texels per world unit);
    the atlas it returns is then padded up to a multiple of ``multiple`` on both sides
    (so that mip levels halve it exactly). The scale is searched (deterministically, a
    few xatlas runs) for the atlas with the most texels within the budget.

    Parameters
    ----------
    vertices, faces, normals : (V, 3) float, (F, 3) int, (V, 3) float
        A triangle mesh (world units).
    budget : int
        Most texels of the atlas image (>= 64).
    multiple : int
        The image's sides are multiples of it.

    Returns
    -------
    dict
        ``vertices``, ``normals`` (V', 3) (split where charts meet), ``faces`` (F, 3)
        uint32, ``texcoords`` (V', 2) in [0, 1]², ``shape`` (H, W) of the image.
    """
    area = 0.5 * np.linalg.norm(np.cross(vertices[faces[:, 1]] - vertices[faces[:, 0]],
                                         vertices[faces[:, 2]] - vertices[faces[:, 0]]), axis=1).sum()
    scale = math.sqrt(0.5 * budget / area)                      # charts fill about half an atlas
    best, fits, too_big = None, 0.0, math.inf                   # best run; bracket of the scale
    for _ in range(_SEARCH_RUNS):
        (w, h), vmap, split_faces, uv = _xatlas_run(vertices, faces, normals, scale)
        width, height = padded_size(w, multiple), padded_size(h, multiple)
        texels = width * height
        if texels <= budget:
            fits = max(fits, scale)
            if best is None or texels > best[0]:
                best = (texels, (w, h), (width, height), vmap, split_faces, uv)
            if texels >= _GOOD_ENOUGH * budget:
                break
        else:
            too_big = min(too_big, scale)
        # texels grow as the scale squared, until both sides of the budget are known
        scale = 0.5 * (fits + too_big) if fits and too_big < math.inf else \
            scale * math.sqrt(budget / texels) * (0.99 if texels > budget else 1.0)
    if best is None:
        raise InputError(f"xatlas: no atlas of the mesh fits {budget} texels; give a larger --texels")
    _, (w, h), (width, height), vmap, split_faces, uv = best
    return {"vertices": vertices[vmap], "normals": normals[vmap], "faces": split_faces.astype(np.uint32),
            "texcoords": (uv * np.array([w / width, h / height])).astype(np.float32),
            "shape": (height, width)}


def uv_barycentrics(corners: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Barycentrics (k, 3) of 2-D points ``q`` (k, 2) in the triangles ``corners`` (k, 3, 2)."""
    e1, e2, r = corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0], q - corners[:, 0]
    det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    det = np.where(np.abs(det) > 1e-300, det, 1e-300)
    b1 = (r[:, 0] * e2[:, 1] - r[:, 1] * e2[:, 0]) / det
    b2 = (e1[:, 0] * r[:, 1] - e1[:, 1] * r[:, 0]) / det
    return np.stack([1 - b1 - b2, b1, b2], axis=1)


def bake_uv(vertices: np.ndarray, faces: np.ndarray, texcoords: np.ndarray, fn: Callable,
            shape: tuple[int, int], samples: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """Bake ``fn`` into a mesh's uv: each texel the mean of ``fn`` at the mesh points of
    the ``samples``² stratum centres of its uv square that some triangle's uv covers
    (found by rays cast onto the uv-space mesh); texels no triangle covers (gutters,
    packing) take the value of the nearest covered texel (edge extension, so that
    filtering near a chart's border reads the chart).

    Parameters
    ----------
    vertices, faces, texcoords : (V, 3), (F, 3), (V, 2)
        The mesh with its uv in [0, 1]².
    fn : callable
        mi.Point3f (world points) -> mi.Color3f.
    shape : (H, W)
    samples : int
        Strata per texel axis.

    Returns
    -------
    (image (H, W, 3) float32, covered (H, W) bool)
    """
    from scipy import ndimage

    from ..mitsuba.meshes import mitsuba_mesh

    h, w = shape
    flat = np.concatenate([texcoords.astype(np.float64), np.zeros((len(texcoords), 1))], axis=1)
    scene = mi.load_dict({"type": "scene", "uv": mitsuba_mesh(flat, faces)})
    s = (np.arange(samples) + 0.5) / samples
    u = ((np.arange(w)[:, None] + s[None, :]).ravel() / w)
    v = ((np.arange(h)[:, None] + s[None, :]).ravel() / h)
    uu, vv = np.meshgrid(u, v)                                   # (H s, W s)
    ray = mi.Ray3f(mi.Point3f(uu.ravel().astype(np.float32), vv.ravel().astype(np.float32), 1.0),
                   mi.Vector3f(0.0, 0.0, -1.0))
    hit = scene.ray_intersect(ray)
    found = np.array(hit.is_valid(), dtype=bool)
    tri = np.array(hit.prim_index, dtype=np.int64)[found]
    q = np.stack([uu.ravel(), vv.ravel()], axis=1)[found]
    bary = uv_barycentrics(texcoords[faces[tri]].astype(np.float64), q)
    points = np.einsum("ki,kij->kj", bary, vertices[faces[tri]].astype(np.float64))
    values = np.array(fn(mi.Point3f(points.T.astype(np.float32))), dtype=np.float64).T
    row = (np.arange(h * samples) // samples)[:, None].repeat(w * samples, axis=1).ravel()[found]
    col = np.tile(np.arange(w * samples) // samples, h * samples)[found]
    texel = row * w + col
    total = np.zeros((h * w, 3))
    np.add.at(total, texel, values)
    count = np.bincount(texel, minlength=h * w)
    covered = (count > 0).reshape(h, w)
    if not covered.any():
        raise InputError("uv bake: no triangle's uv covers any texel of the image")
    image = (total / np.maximum(count, 1)[:, None]).reshape(h, w, 3)
    _, (ri, ci) = ndimage.distance_transform_edt(~covered, return_indices=True)
    return image[ri, ci].astype(np.float32), covered
