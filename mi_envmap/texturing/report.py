"""``compare-texturing``'s outputs: the measures of every textured shape of a scene, its
images (render crop, texel density on the surface, texel usage), the terminal table and
the report files (:mod:`mi_envmap.report`).
"""

from __future__ import annotations

import time
from pathlib import Path

import drjit as dr
import mitsuba as mi
import numpy as np

from ..camera import camera_hits
from ..errors import InputError
from .measure import SEAM_EPS, analyze_shape, method_of, set_pixel_angle, texel_density, textured_shapes
from .surface import TexturedShape, flags, take

__all__ = ["DENSITY_RANGE", "METRIC_KEYS", "METRIC_LABELS", "shape_images", "print_texturing_table",
           "compare_texturing"]

#: Colour range of the relative texel-density heatmaps (log scale).
DENSITY_RANGE = (0.125, 8.0)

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


# ---------------------------------------------------------------- images
def _crop_box(mask: np.ndarray, margin: int = 4):
    rows, cols = np.nonzero(mask.any(axis=1))[0], np.nonzero(mask.any(axis=0))[0]
    if not rows.size:
        return slice(0, mask.shape[0]), slice(0, mask.shape[1])
    return (slice(max(rows[0] - margin, 0), min(rows[-1] + margin + 1, mask.shape[0])),
            slice(max(cols[0] - margin, 0), min(cols[-1] + margin + 1, mask.shape[1])))


def shape_images(tx: TexturedShape, figures: dict, hits, shape_hw, render: np.ndarray,
                 out: Path) -> dict:
    """Render crop, density heatmap on the surface (from the camera's pixel-centre hits
    ``hits``), texel-usage map, under ``out / tx.name``; {label: path relative to out}."""
    from .. import io as mio
    from ..heatmap import save_heatmap

    folder = out / tx.name
    on = np.array(hits.is_valid() & (hits.shape == mi.ShapePtr(tx.shape)), dtype=bool)
    mask = on.reshape(shape_hw)
    rows, cols = _crop_box(mask)
    values = np.full(mask.size, np.nan)
    if on.any():
        values[on] = texel_density(tx, take(hits, on)) / figures["texel_density_uniform"]
    values = values.reshape(shape_hw)
    mio.write_image(folder / "render.png", render[rows, cols])
    save_heatmap(folder / "texel_density.png", values[rows, cols],
                 f"Texel density / uniform: {tx.name}\n({tx.mapping})",
                 "texels per area ÷ (texels ÷ area)", log=True, mask=mask[rows, cols],
                 vmin=DENSITY_RANGE[0], vmax=DENSITY_RANGE[1])
    title = (f"Texels read by the surface: {tx.name}, "
             f"{100 * figures['wasted_texels']:.1f} % wasted")
    method_of(tx).save_usage(tx, figures["_used"].astype(np.float64), folder / "texel_usage.png", title)
    return {"render": f"{tx.name}/render.png",
            "texel density (on the surface)": f"{tx.name}/texel_density.png",
            "texel usage": f"{tx.name}/texel_usage.png"}


# ----------------------------------------------------------------- table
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


# ------------------------------------------------------------ the run
def _load(scene_path, scene_params: dict):
    """The scene (its cube maps given the camera's pixel angle) and its textured shapes."""
    from ..scene import load_file, naming

    with naming(scene_path):
        scene = load_file(scene_path, **scene_params)
    if not scene.sensors():
        raise InputError(f"{scene_path}: the scene has no sensor")
    set_pixel_angle(scene)
    shapes = sorted(textured_shapes(scene), key=lambda t: t.name)
    if not shapes:
        raise InputError(f"{scene_path}: no shape of the scene is textured by a 'bitmap' or a "
                         "'cubemap_texture'")
    return scene, shapes


def _configuration(tx: TexturedShape, figures: dict, images: dict) -> dict:
    """One shape's entry of the results (mi_envmap.report's structure)."""
    return {"name": tx.name, "kind": tx.kind, "mapping": tx.mapping, "texels": tx.texels,
            "texels_used": figures["texels_used"], "seam_points": figures["seam_points"],
            "area": figures["area"], "texel_density_uniform": figures["texel_density_uniform"],
            "metrics": {k: figures[k] for k in METRIC_KEYS}, "images": images}


def compare_texturing(scene_path, out_dir, spp: int | None = None, samples: int = 1 << 16,
                      force: bool = False, scene_params: dict | None = None) -> dict:
    """Load the scene, analyse every textured shape, write the images and the report.

    Returns
    -------
    dict
        The results structure of :mod:`mi_envmap.report` (also written to ``out_dir``).
    """
    from .. import _runtime
    from .. import io as mio
    from ..limits import BYTES_PER_SURFACE_POINT, check_memory, check_render
    from ..report import write_report

    folder = mio.OutputFolder(out_dir, force, inputs=[scene_path])
    check_memory(samples * BYTES_PER_SURFACE_POINT, f"{scene_path}: {samples:,} surface points")
    start = time.perf_counter()
    scene, shapes = _load(scene_path, dict(scene_params or {}))
    timings = {"load": time.perf_counter() - start}
    sensor = scene.sensors()[0]
    spp = spp or int(sensor.sampler().sample_count())
    width, height = (int(c) for c in sensor.film().crop_size())
    check_render(width * height, spp, str(scene_path))
    with folder:  # created by its first file
        start = time.perf_counter()
        render = np.array(mi.render(scene, spp=spp), dtype=np.float32)[..., :3]
        timings["render"] = time.perf_counter() - start
        mio.write_image(folder.path / "scene_render.exr", render)
        mio.write_image(folder.path / "scene_render.png", render)
        hits, shape_hw = camera_hits(scene, flags=flags())
        configs = []
        for tx in shapes:
            start = time.perf_counter()
            figures = analyze_shape(tx, samples)
            images = shape_images(tx, figures, hits, shape_hw, render, folder.path)
            timings[f"analysis {tx.name}"] = time.perf_counter() - start
            configs.append(_configuration(tx, figures, images))
        results = {
            "settings": {"scene": str(scene_path), "spp": spp, "surface_samples": samples,
                         "seam_eps_relative": SEAM_EPS, "scene_params": dict(scene_params or {}),
                         "density_heatmap_range": list(DENSITY_RANGE)},
            "versions": {"mitsuba": mi.__version__, "drjit": dr.__version__,
                         "variant": mi.variant() or _runtime.DEFAULT_VARIANT},
            "timings": timings,
            "configurations": configs,
        }
        write_report(results, folder.path)
        return results
