"""``compare-texturing``: the run (:func:`compare_texturing`, a scene's textured shapes or
bare meshes textured every way), its images (render crop, texel density on the surface,
texel usage, seam-jump maps), the terminal table, the lecture's table
(``texturing_table.md``) and the report files (:mod:`mi_envmap.report`).
"""

from __future__ import annotations

import time
from pathlib import Path

import drjit as dr
import mitsuba as mi
import numpy as np

from ..errors import InputError
from .measure import (MIP_LEVEL, SEAM_EPS, analyze_shape, eval_texture, method_of, set_pixel_angle,
                      texel_density, textured_shapes)
from .shapes import TexturedShape, arr, flags, take

__all__ = ["DENSITY_RANGE", "METRIC_KEYS", "METRIC_LABELS", "TERMINAL_COLUMNS", "SEAM_MAP_RANGE",
           "KIND_LABELS", "seam_jump_map", "shape_images", "print_texturing_table", "LECTURE_ROWS",
           "lecture_table",
           "compare_texturing"]

#: Colour range of the relative texel-density heatmaps (log scale).
DENSITY_RANGE = (0.125, 8.0)

#: Figures written for every configuration, in report order.
METRIC_KEYS = ("texel_density_max_over_min", "texel_density_p99_over_p1",
               "min_density_over_uniform", "wasted_texels", "seam_jump_mean", "seam_jump_max",
               "seam_texel_jump_mean", "seam_jump_over_texel_jump",
               "seam_jump_max_over_texel_jump", "seam_breaks", "interior_jump_mean", "mip_seam_jump_mean",
               "mip_seam_jump_max", "mip_seam_texel_jump_mean", "mip_seam_jump_over_texel_jump",
               "mip_seam_jump_max_over_texel_jump", "mip_seam_breaks", "mip_interior_jump_mean",
               "shared_texel_area")

#: Labels of the figures (HTML and Markdown tables), by metric.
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
    "seam_breaks": "seam points that break (jump > 1/4 texel step)",
    "interior_jump_mean": "jump at interior points (control)",
    "mip_seam_jump_mean": "coarse mip level: seam jump, mean",
    "mip_seam_jump_max": "coarse mip level: seam jump, max",
    "mip_seam_texel_jump_mean": "coarse mip level: neighbouring-texel jump, mean",
    "mip_seam_jump_over_texel_jump": "coarse mip level: seam jump / texel jump (means)",
    "mip_seam_jump_max_over_texel_jump": "coarse mip level: seam jump / texel jump, max",
    "mip_seam_breaks": "coarse mip level: seam points that break",
    "mip_interior_jump_mean": "coarse mip level: jump at interior points (control)",
    "shared_texel_area": "surface whose texels another part shares",
}

#: Columns of the terminal table (it fits 100 columns): header, metric (or field).
TERMINAL_COLUMNS = (("texels", "texels"), ("p99/p1", "texel_density_p99_over_p1"),
                    ("min/unif", "min_density_over_uniform"), ("wasted", "wasted_texels"),
                    ("seam", "seam_jump_over_texel_jump"), ("mip seam", "mip_seam_jump_over_texel_jump"),
                    ("shared", "shared_texel_area"))
#: The method of a scene's textured shape, as the report names it, by kind.
KIND_LABELS = {"uv": "atlas (uv)", "cubemap": "cube map", "polycube": "polycube map"}

#: Colour range of the seam-jump maps (linear RGB, Euclidean).
SEAM_MAP_RANGE = (0.0, 0.2)
#: Neighbouring pixels whose surface points lie farther apart than this many pixel
#: footprints are not compared in a seam-jump map (silhouettes, depth steps).
_NEIGHBOUR_REACH = 4.0


# ---------------------------------------------------------------- images
def _crop_box(mask: np.ndarray, margin: int = 4):
    rows, cols = np.nonzero(mask.any(axis=1))[0], np.nonzero(mask.any(axis=0))[0]
    if not rows.size:
        return slice(0, mask.shape[0]), slice(0, mask.shape[1])
    return (slice(max(rows[0] - margin, 0), min(rows[-1] + margin + 1, mask.shape[0])),
            slice(max(cols[0] - margin, 0), min(cols[-1] + margin + 1, mask.shape[1])))


def seam_jump_map(texture: np.ndarray, content: np.ndarray, points: np.ndarray, footprint: np.ndarray,
                  mask: np.ndarray) -> np.ndarray:
    """Per pixel, how much more the texture steps to the next pixel (right or below) than
    its content does: max(0, |T(a) - T(b)| - |C(a) - C(b)|) (linear RGB, Euclidean), the
    larger of the two; 0 where the texture follows its content, a texel's step along a
    seam that jumps. Pixels whose neighbour is off the shape or farther than
    ``_NEIGHBOUR_REACH`` footprints away are not compared.

    Parameters
    ----------
    texture, content, points : (H, W, 3)
        Texture values, content values and surface points at the pixels' hits.
    footprint : (H, W)
        World width of a pixel there (pixel angle x distance).
    mask : (H, W) bool
        Pixels on the shape.

    Returns
    -------
    (H, W) float64, NaN off the shape.
    """
    out = np.zeros(mask.shape)
    for axis in (0, 1):
        a = [slice(None), slice(None)]
        b = [slice(None), slice(None)]
        a[axis], b[axis] = slice(0, -1), slice(1, None)
        a, b = tuple(a), tuple(b)
        near = np.linalg.norm(points[b] - points[a], axis=-1) < _NEIGHBOUR_REACH * footprint[a]
        ok = mask[a] & mask[b] & near
        excess = (np.linalg.norm(texture[b] - texture[a], axis=-1)
                  - np.linalg.norm(content[b] - content[a], axis=-1))
        out[a] = np.maximum(out[a], np.where(ok, np.maximum(excess, 0.0), 0.0))
    return np.where(mask, out, np.nan)


def _on_grid(values: np.ndarray, on: np.ndarray, shape_hw) -> np.ndarray:
    grid = np.full((on.size,) + values.shape[1:], np.nan)
    grid[on] = values
    return grid.reshape(tuple(shape_hw) + values.shape[1:])


def shape_images(tx: TexturedShape, figures: dict, hits, shape_hw, render: np.ndarray,
                 out: Path, angle: float = 0.0) -> dict:
    """Render crop, density heatmap on the surface (from the camera's pixel-centre hits
    ``hits``), texel-usage map and, where the content is known (``tx.content``), the
    seam-jump maps (:func:`seam_jump_map`, with the texture's filter and at the coarse
    mip level), under ``out / tx.name``; {label: path relative to out}.
    ``angle``: the camera's pixel angle (rad)."""
    from .. import io as mio
    from ..measure.heatmap import save_heatmap

    folder = out / tx.name
    on = np.array(hits.is_valid() & (hits.shape == mi.ShapePtr(tx.shape)), dtype=bool)
    mask = on.reshape(shape_hw)
    rows, cols = _crop_box(mask)
    si = take(hits, on) if on.any() else None
    values = np.full(mask.size, np.nan)
    if si is not None:
        values[on] = texel_density(tx, si) / figures["texel_density_uniform"]
    values = values.reshape(shape_hw)
    mio.write_image(folder / "render.png", render[rows, cols])
    save_heatmap(folder / "texel_density.png", values[rows, cols],
                 f"Texel density / uniform: {tx.name}\n({tx.mapping})",
                 "texels per area ÷ (texels ÷ area)", log=True, mask=mask[rows, cols],
                 vmin=DENSITY_RANGE[0], vmax=DENSITY_RANGE[1])
    title = (f"Texels read by the surface: {tx.name}, "
             f"{100 * figures['wasted_texels']:.1f} % wasted")
    method_of(tx).save_usage(tx, figures["_used"].astype(np.float64), folder / "texel_usage.png", title)
    images = {"render": f"{tx.name}/render.png",
              "texel density (on the surface)": f"{tx.name}/texel_density.png",
              "texel usage": f"{tx.name}/texel_usage.png"}
    if tx.content is None or si is None:
        return images
    points = arr(si.p)
    content = _on_grid(tx.content(points), on, shape_hw)
    footprint = _on_grid(angle * np.array(si.t, dtype=np.float64), on, shape_hw)
    grid_points = _on_grid(points, on, shape_hw)
    levels = [(None, "seam_jump", "with its filter")]
    if figures["mip_level"] is not None:
        levels.append((figures["mip_level"], "seam_jump_mip", f"at mip level {figures['mip_level']}"))
    for level, stem, how in levels:
        texture = _on_grid(eval_texture(tx, si, level=level), on, shape_hw)
        jumps = seam_jump_map(texture, content, grid_points, footprint, mask)
        save_heatmap(folder / f"{stem}.png", jumps[rows, cols],
                     f"Seam jumps, texture {how}: {tx.name}\n"
                     "(its step to the next pixel beyond the content's)",
                     "linear RGB step", mask=mask[rows, cols], vmin=SEAM_MAP_RANGE[0], vmax=SEAM_MAP_RANGE[1])
        images[f"seam jumps ({how})"] = f"{tx.name}/{stem}.png"
    return images


# ----------------------------------------------------------------- tables
def _cell(key: str, value) -> str:
    if value is None:
        return "–"
    if key in ("wasted_texels", "shared_texel_area", "seam_breaks", "mip_seam_breaks"):
        return f"{100 * value:.1f} %"
    if key == "texels":
        return f"{value:,}"
    return f"{value:.3g}"


def print_texturing_table(results: dict, console=None):
    """The main figures of :func:`compare_texturing` as a rich table, one row per
    configuration (shape, method), within 100 columns; every figure is in the report
    files. Returns the table."""
    from rich import box
    from rich.console import Console
    from rich.table import Table

    configs = results["configurations"]
    table = Table(title="mi-envmap compare-texturing", header_style="bold", box=box.SIMPLE_HEAD,
                  caption="p99/p1: texel density; min/unif: least density / uniform; seam: seam "
                          "jump / neighbouring-texel jump, mip seam: the same at mip level "
                          f"{results['settings']['mip_level']}; shared: surface whose texels "
                          "another part reads too (red: the method fails there)")
    table.add_column("shape: method", no_wrap=True)
    for header, _ in TERMINAL_COLUMNS:
        table.add_column(header, justify="right", no_wrap=True)
    shape = None
    for c in configs:
        if c["shape"] != shape:                   # a row naming the shape, then its methods
            shape = c["shape"]
            table.add_row(f"{shape}:", style="bold")
        figures = {**c["metrics"], "texels": c["texels"]}
        table.add_row(f"  {c['method']}", *[_cell(k, figures[k]) for _, k in TERMINAL_COLUMNS],
                      style="red" if c.get("failure") else None)
    if console is None:
        console = Console()
        if not console.is_terminal:
            console = Console(width=100)
    console.print(table)
    return table


#: Rows of the lecture's table (:func:`lecture_table`): criterion, metric(s).
LECTURE_ROWS = (
    ("seams: seam jump / neighbouring-texel jump (seam points that break)",
     ("seam_jump_over_texel_jump", "seam_breaks")),
    ("MIP-mapping: the same at the coarse mip level", ("mip_seam_jump_over_texel_jump", "mip_seam_breaks")),
    ("texel usage: wasted texels", ("wasted_texels",)),
    ("distortion: texel density p99 / p1 (max / min)",
     ("texel_density_p99_over_p1", "texel_density_max_over_min")),
    ("distortion: least density / uniform", ("min_density_over_uniform",)),
    ("works for the shape: surface sharing its texels", ("shared_texel_area",)),
)


def lecture_table(results: dict) -> str:
    """The lecture's comparison as a Markdown table: one column per method, for each
    criterion one row per shape, every cell a measured figure."""
    from .bare import METHOD_LABELS

    configs = results["configurations"]
    shapes = list(dict.fromkeys(c["shape"] for c in configs))
    order = list(METHOD_LABELS.values()) + list(KIND_LABELS.values())
    methods = sorted(dict.fromkeys(c["method"] for c in configs),
                     key=lambda m: order.index(m) if m in order else len(order))
    by = {(c["shape"], c["method"]): c for c in configs}
    lines = ["| criterion | shape | " + " | ".join(methods) + " |",
             "| --- | --- |" + " ---: |" * len(methods)]
    for label, keys in LECTURE_ROWS:
        for i, shape in enumerate(shapes):
            cells = []
            for method in methods:
                c = by.get((shape, method))
                if c is None:
                    cells.append("")
                    continue
                text = " (".join(_cell(k, c["metrics"][k]) for k in keys) + (")" if len(keys) > 1 else "")
                if keys[0] == "shared_texel_area":
                    text = f"fails: {text}" if c.get("failure") else f"yes: {text}"
                cells.append(text)
            lines.append(f"| {label if i == 0 else ''} | {shape} | " + " | ".join(cells) + " |")
    level = results["settings"]["mip_level"]
    return (f"Texture atlas, cube map and polycube map at equal texel budgets (coarse mip level "
            f"{level}).\n\n" + "\n".join(lines) + "\n")


# ------------------------------------------------------------ the run
def _load(scene_path, scene_params: dict):
    """The scene (its textures given the camera's pixel angle) and its textured shapes."""
    from ..errors import naming
    from ..mitsuba.scene import load_file

    with naming(scene_path):
        scene = load_file(scene_path, **scene_params)
    if not scene.sensors():
        raise InputError(f"{scene_path}: the scene has no sensor")
    set_pixel_angle(scene)
    shapes = sorted(textured_shapes(scene), key=lambda t: t.name)
    if not shapes:
        raise InputError(f"{scene_path}: no shape of the scene is textured by a 'bitmap', a "
                         "'cubemap_texture' or a 'polycube_texture'")
    return scene, shapes


def _configuration(tx: TexturedShape, figures: dict, images: dict, shape: str, method: str) -> dict:
    """One shape's entry of the results (mi_envmap.report's structure)."""
    extras = {k: figures[k] for k in ("squares", "tile", "fold_overs") if k in figures}
    return {"name": tx.name, "shape": shape, "method": method, "kind": tx.kind, "mapping": tx.mapping,
            "texels": tx.texels, "texels_used": figures["texels_used"], "seam_points": figures["seam_points"],
            "area": figures["area"], "texel_density_uniform": figures["texel_density_uniform"],
            "mip_level": figures["mip_level"], "failure": figures["failure"], **extras,
            "metrics": {k: figures[k] for k in METRIC_KEYS}, "images": images}


def _numpy_content(fn):
    """A Dr.Jit content function (mi.Point3f -> mi.Color3f) on numpy points (n, 3)."""
    return lambda p: np.array(fn(mi.Point3f(np.ascontiguousarray(p.T, dtype=np.float32))), dtype=np.float64).T


def _check_inputs(inputs, methods, texels, cells) -> tuple[str | None, list[str]]:
    """(the scene, or None; the meshes), refusing mixed inputs and mesh options on a scene."""
    from .bare import is_scene_file

    scenes = [i for i in inputs if is_scene_file(i)]
    if scenes and len(inputs) > 1:
        raise InputError(f"give one scene, or one or more meshes, not {len(inputs)} inputs of which "
                         f"{len(scenes)} {'is a scene' if len(scenes) == 1 else 'are scenes'}")
    if scenes and (methods is not None or texels is not None or cells is not None):
        raise InputError(f"{scenes[0]}: --methods, --texels and --cell apply to bare meshes; a scene "
                         "brings its own textures")
    if cells is not None and len(cells) not in (1, len(inputs)):
        raise InputError(f"--cell: give one cell size, or one per mesh ({len(inputs)}), not {len(cells)}")
    return (scenes[0] if scenes else None), ([] if scenes else list(inputs))


def _mesh_settings(cases, texels) -> dict:
    from .bare import DEFAULT_TEXELS

    return {"methods": list(cases[0].methods), "texels": DEFAULT_TEXELS if texels is None else texels,
            "cells": {c.name: None if c.polycube is None else c.polycube.voxels.cell_size for c in cases},
            "budgets": {c.name: c.budget for c in cases}}


def _prepare_meshes(meshes, methods, texels, cells, mip_level: int, timings: dict) -> list:
    """Every bare mesh's :func:`.bare.prepare` (its checks and its polycube), before any file
    is written; two meshes whose outputs would share a name are refused."""
    from . import bare

    cases = []
    for i, mesh in enumerate(meshes):
        start = time.perf_counter()
        cell = None if cells is None else cells[0 if len(cells) == 1 else i]
        cases.append(bare.prepare(mesh, methods or bare.MESH_METHODS,
                                  bare.DEFAULT_TEXELS if texels is None else texels, cell, mip_level))
        timings[f"prepare {cases[-1].name}"] = time.perf_counter() - start
    names = [n for case in cases for n in bare.view_names(case)]
    if len(set(names)) < len(names):
        raise InputError("two meshes have the same file name; give each its own (the outputs are "
                         "named after it)")
    return cases


def _views(scene_file, cases, scene_params: dict, out: Path, timings: dict) -> list:
    """The loaded scenes to measure: ``(scene, shapes, labels, render_name)`` each, the user's
    scene first (its render kept as ``scene_render``), then every view of every mesh, whose
    asset files are written to ``out``; ``labels`` maps a shape to its (shape, method) labels."""
    from . import bare

    views = []
    if scene_file is not None:
        start = time.perf_counter()
        scene, shapes = _load(scene_file, scene_params)
        timings["load"] = time.perf_counter() - start
        views.append((scene, shapes, {tx.name: (tx.name, KIND_LABELS[tx.kind]) for tx in shapes},
                      "scene_render"))
    for case in cases:
        start = time.perf_counter()
        for name, label, xml, filtered in bare.write_views(case, out):
            params = {k: v for k, v in scene_params.items()
                      if filtered or k not in bare.FILTER_PARAMETERS}
            scene, shapes = _load(xml, params)
            for tx in shapes:
                tx.content = _numpy_content(case.content)
            views.append((scene, shapes, {name: (case.name, label)}, None))
        timings[f"assets {case.name}"] = time.perf_counter() - start
    return views


def _measure_views(views: list, spp, samples: int, mip_level: int, scene_file, out: Path,
                   timings: dict) -> tuple[list, int | None]:
    """Render every view and measure each of its shapes: the report's configurations and the
    samples per pixel used (that of the last view; ``None`` without views)."""
    from .. import io as mio
    from ..mitsuba.camera import camera_hits, pixel_angle
    from ..limits import check_render

    configs = []
    used_spp = None
    for scene, shapes, labels, render_name in views:
        sensor = scene.sensors()[0]
        used_spp = spp or int(sensor.sampler().sample_count())
        width, height = (int(c) for c in sensor.film().crop_size())
        check_render(width * height, used_spp, str(scene_file or shapes[0].name))
        start = time.perf_counter()
        render = np.array(mi.render(scene, spp=used_spp), dtype=np.float32)[..., :3]
        timings[f"render {render_name or shapes[0].name}"] = time.perf_counter() - start
        if render_name is not None:
            mio.write_image(out / f"{render_name}.exr", render)
            mio.write_image(out / f"{render_name}.png", render)
        hits, shape_hw = camera_hits(scene, flags=flags())
        for tx in shapes:
            start = time.perf_counter()
            figures = analyze_shape(tx, samples, mip_level=mip_level)
            images = shape_images(tx, figures, hits, shape_hw, render, out, pixel_angle(sensor))
            timings[f"analysis {tx.name}"] = time.perf_counter() - start
            configs.append(_configuration(tx, figures, images, *labels[tx.name]))
    return configs, used_spp


def compare_texturing(inputs, out_dir, methods=None, texels: int | None = None, cells=None,
                      spp: int | None = None, samples: int = 1 << 16, force: bool = False,
                      scene_params: dict | None = None, mip_level: int = MIP_LEVEL) -> dict:
    """Measure how each method textures each shape; write the images and the report.

    Parameters
    ----------
    inputs : path or list of paths
        One scene (XML: its textured shapes are measured), or one or more closed
        meshes, each textured every way of ``methods`` at one budget (:mod:`.bare`).
    methods : sequence of str, optional
        Meshes only: of :data:`.bare.MESH_METHODS` (default all).
    texels : int, optional
        Meshes only: the texel budget (default :data:`.bare.DEFAULT_TEXELS`).
    cells : sequence of float, optional
        Meshes only: the polycube's cell size, one for all meshes or one each (default
        :func:`mi_envmap.polycube.default_cell`).
    mip_level : int
        The coarse mip level of the MIP-mapping figures.

    Returns
    -------
    dict
        The results structure of :mod:`mi_envmap.report` (also written to ``out_dir``).
    """
    from .. import _runtime
    from .. import io as mio
    from ..limits import BYTES_PER_SURFACE_POINT, check_memory
    from ..report import write_report

    inputs = [str(inputs)] if isinstance(inputs, (str, Path)) else [str(i) for i in inputs]
    scene_file, meshes = _check_inputs(inputs, methods, texels, cells)
    folder = mio.OutputFolder(out_dir, force, inputs=inputs)
    with folder:  # checked and locked now; created by its first file
        check_memory(samples * BYTES_PER_SURFACE_POINT, f"{inputs[0]}: {samples:,} surface points")
        scene_params = dict(scene_params or {})
        timings = {}
        cases = _prepare_meshes(meshes, methods, texels, cells, mip_level, timings)
        views = _views(scene_file, cases, scene_params, folder.path, timings)
        configs, used_spp = _measure_views(views, spp, samples, mip_level, scene_file, folder.path, timings)
        results = {
            "settings": {"inputs": inputs, "spp": used_spp, "surface_samples": samples,
                         "seam_eps_relative": SEAM_EPS, "mip_level": mip_level,
                         "scene_params": scene_params, "density_heatmap_range": list(DENSITY_RANGE),
                         **(_mesh_settings(cases, texels) if cases else {})},
            "versions": {"mitsuba": mi.__version__, "drjit": dr.__version__,
                         "variant": mi.variant() or _runtime.DEFAULT_VARIANT},
            "timings": timings,
            "configurations": configs,
        }
        write_report(results, folder.path)
        if cases:
            table = lecture_table(results)
            mio.write_atomic([(folder.path / "texturing_table.md",
                               lambda tmp: tmp.write_text(table, encoding="utf-8"))])
        return results
