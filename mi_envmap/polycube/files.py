"""Files of a polycube: the mapped mesh, the polycube surface, the description, the
packed texture and the report. Every file is written atomically (temporary file
beside it, then renamed); the PLY files by :func:`mi_envmap.mitsuba.meshes.ply_bytes`.

* ``<name>_polycube.ply``: the input mesh (merged vertices) with vertex normals, the
  vertex property ``polycube_0 .. polycube_2`` (its polycube point, grid coordinates;
  Mitsuba loads it as the mesh attribute ``vertex_polycube``) and the face property
  ``polycube_scale_0`` (polycube area per world area at the triangle's centroid, in
  cell areas; Mitsuba: ``face_polycube_scale``), which the texture's mip-map footprint
  needs;
* ``<name>_surface.ply``: the polycube's squares in world coordinates (a picture of it);
* ``polycube.json``: what :func:`read_surface` rebuilds the surface from (grid origin,
  cell size, grid shape, solid cells) and its squares (cell, axis, sign) in order;
* ``report.json``: :meth:`PolycubeResult.report`.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..errors import InputError
from .surface import Surface
from .voxelize import Voxels

__all__ = ["describe", "read_surface", "FORMAT"]

#: ``format`` entry of polycube.json.
FORMAT = "mi-envmap polycube 1"


def describe(surface: Surface) -> dict:
    """The polycube.json document of a surface."""
    vox = surface.voxels
    return {"format": FORMAT, "origin": vox.origin.tolist(), "cell_size": vox.cell_size,
            "grid_shape": list(vox.solid.shape), "solid_cells": np.argwhere(vox.solid).tolist(),
            "squares": np.concatenate([surface.cells, surface.axis[:, None], surface.sign[:, None]],
                                      axis=1).tolist()}


def read_surface(path) -> Surface:
    """The surface described by a polycube.json (InputError for a missing or malformed
    file, or one whose squares do not match its cells)."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(f"{path}: no such polycube description") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise InputError(f"{path}: not a polycube description ({e})") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise InputError(f"{path}: not a polycube description (format must be {FORMAT!r})")
    try:
        shape = tuple(int(k) for k in doc["grid_shape"])
        cells = np.asarray(doc["solid_cells"], dtype=np.int64).reshape(-1, 3)
        solid = np.zeros(shape, dtype=bool)
        solid[tuple(cells.T)] = True
        vox = Voxels(solid, solid.astype(np.float64), np.asarray(doc["origin"], dtype=np.float64),
                     float(doc["cell_size"]), {})
        squares = np.asarray(doc["squares"], dtype=np.int64).reshape(-1, 5)
    except (KeyError, TypeError, ValueError, IndexError) as e:
        raise InputError(f"{path}: malformed polycube description ({type(e).__name__}: {e})") from None
    surface = Surface.from_voxels(vox)
    mine = np.concatenate([surface.cells, surface.axis[:, None], surface.sign[:, None]], axis=1)
    if mine.shape != squares.shape or not np.array_equal(mine, squares):
        raise InputError(f"{path}: its squares do not match its solid cells")
    return surface
