"""``mi-envmap``: the command line, a thin layer over the library.

Subcommands::

    mi-envmap convert IN OUT --to P --res N [--layout L] [--samples S] [--filter F]
                             [--in-param P] [--in-layout L]
    mi-envmap analyze [--res N] [--params P ...] [--json] [--out DIR]
    mi-envmap render SCENE.xml [-o OUT] [--spp S] [--seed K] [-D name=value ...]
    mi-envmap capture SCENE.xml (--at X,Y,Z | --object ID) --to P --res N [--spp S]
                      [--method texels|cube-passes] -o OUT
    mi-envmap compare SCENE.xml --out DIR [--params P ...] [--modes M ...] [--res N]
                      [--filter F] [--spp S] [--seed K] [--source SRC] [--force] ...
    mi-envmap compare-texturing SCENE.xml --out DIR [--force]
    mi-envmap demo [--out DIR] [--force]

``--variant`` (before the subcommand; default ``$MI_ENVMAP_VARIANT``, else
``llvm_ad_rgb``) picks the Mitsuba variant. Every mistake - in the arguments, the
input files or the values, and any :class:`~mi_envmap.errors.MiEnvmapError` - ends
with one line ``mi-envmap: error: ...`` on stderr and exit status 2: the message of the
outermost error of ours, however deep Mitsuba or Dr.Jit wrapped it (a plugin's error
raised inside a kernel, a scene file Mitsuba's parser refused). Ctrl-C ends with
``mi-envmap: error: interrupted`` and status 130. Anything else that goes wrong is a bug,
reported the same way with status 1. ``MI_ENVMAP_TRACEBACK=1`` prints the whole
traceback (Mitsuba's own text included) before the line.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from contextlib import contextmanager, nullcontext
from pathlib import Path

from . import _runtime  # first: points Dr.Jit at a usable libLLVM before it loads
from .errors import InputError, MiEnvmapError

PROG = "mi-envmap"
#: Exit status of every user mistake and every MiEnvmapError.
EXIT_USAGE = 2
#: Exit status of an unexpected failure (a bug).
EXIT_INTERNAL = 1
#: Exit status after Ctrl-C (128 + SIGINT, as shells report it).
EXIT_INTERRUPTED = 130
#: Rows of the lat-long views of per-texel quantities.
VIEW_ROWS = 256
#: The ``analyze --json`` keys of each parameterization.
JSON_KEYS = ("solid_angle_max_over_min", "solid_angle_max_over_mean", "anisotropy_max",
             "texel_usage", "texel_count", "resolution")


class UsageError(Exception):
    """An argparse mistake (reported as one line, status 2)."""


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose mistakes raise UsageError instead of printing usage."""

    def error(self, message):
        raise UsageError(f"{message} (see '{self.prog} --help')")


# ----------------------------------------------------------------- parser
def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def _param_names() -> list[str]:
    from .param import PARAMETERIZATIONS

    return list(PARAMETERIZATIONS)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``mi-envmap`` (choices read from the registries)."""
    from .envmap import FILTERS
    from .sources import BUILTINS

    names = _param_names()
    parser = _Parser(prog=PROG, description="Environment maps in six parameterizations for "
                     "Mitsuba 3, and what each costs.")
    parser.add_argument("--variant", default=None,
                        help=f"Mitsuba variant (default: ${_runtime.VARIANT_ENV}, else "
                             f"{_runtime.DEFAULT_VARIANT})")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    sources = "; ".join(f"builtin:{k} ({v})" for k, v in BUILTINS.items())
    conv = sub.add_parser("convert", help="resample a map or a built-in source into a parameterization",
                          description="Bake IN into the parameterization --to at resolution --res "
                                      "(area-filtered, samples x samples per texel) and write OUT "
                                      f"(.exr or .png) atomically. IN: a map file, or {sources}.")
    conv.add_argument("input", metavar="IN", help="map file or builtin:NAME[?key=value&...]")
    conv.add_argument("output", metavar="OUT", help="output file (.exr, or .png for an 8-bit preview)")
    conv.add_argument("--to", required=True, choices=names, metavar="P",
                      help=f"target parameterization: {', '.join(names)}")
    conv.add_argument("--res", required=True, type=_positive_int, metavar="N",
                      help="face edge N (latlong: N rows, 2N columns)")
    conv.add_argument("--layout", metavar="L", help="file layout of OUT (default: the first of the "
                      "parameterization's layouts, e.g. cross-h for cube)")
    conv.add_argument("--samples", type=_positive_int, default=4, metavar="S",
                      help="area samples per texel along each axis (S x S per texel; default 4)")
    conv.add_argument("--filter", choices=[f for f in FILTERS if f != "mipmap"], default="bilinear",
                      help="lookup of a source map file during the bake (default bilinear)")
    conv.add_argument("--in-param", choices=names, metavar="P",
                      help="parameterization of IN, if its header does not say")
    conv.add_argument("--in-layout", metavar="L", help="layout of IN, if its header does not say")
    conv.set_defaults(func=cmd_convert)

    ana = sub.add_parser("analyze", help="texel solid angle, anisotropy and usage of each parameterization",
                         description="Per parameterization at face edge N: texel solid angle max/min "
                                     "and max/mean and the anisotropy max over the texels wholly "
                                     "inside the valid region, and the fraction of texel area used.")
    ana.add_argument("--res", type=_positive_int, default=512, metavar="N", help="face edge N (default 512)")
    ana.add_argument("--params", nargs="+", choices=names, metavar="P",
                     help=f"parameterizations to analyse (default all: {', '.join(names)})")
    ana.add_argument("--json", action="store_true",
                     help="print one JSON object (name -> figures) and nothing else; null = unbounded")
    ana.add_argument("--out", metavar="DIR", help="also write heatmaps (PNG + EXR) of texel solid "
                     "angle and anisotropy, on the map and on a lat-long view of the sphere")
    ana.set_defaults(func=cmd_analyze)

    rend = sub.add_parser("render", help="render a Mitsuba scene that may use the package's plugins",
                          description="Load SCENE with the package's plugins (reflectmap hooks, "
                                      "emitter bounding spheres) and write the image.")
    rend.add_argument("scene", metavar="SCENE.xml")
    rend.add_argument("-o", "--output", metavar="OUT", help="image (.exr/.hdr linear, .png/.jpg "
                      "8-bit sRGB; default SCENE with .exr)")
    rend.add_argument("--spp", type=_positive_int, metavar="S", help="samples per pixel (default: the scene's)")
    rend.add_argument("--seed", type=int, default=0, metavar="K")
    rend.add_argument("-D", dest="defines", action="append", default=[], metavar="NAME=VALUE",
                      help="a $NAME parameter of the scene (repeatable)")
    rend.set_defaults(func=cmd_render)

    cap = sub.add_parser("capture", help="render a scene outward from a point into an environment map",
                         description="A dynamic environment map: the scene seen from --at or from the "
                                     "centre of --object (left out of the capture), written as a map "
                                     "file that reflectmap and the *_envmap emitters load.")
    cap.add_argument("scene", metavar="SCENE.xml")
    where = cap.add_mutually_exclusive_group(required=True)
    where.add_argument("--at", type=_point, metavar="X,Y,Z", help="capture point, world space")
    where.add_argument("--object", metavar="ID", help="capture from the centre of this shape (by id)")
    cap.add_argument("--to", required=True, choices=names, metavar="P", help=f"parameterization: {', '.join(names)}")
    cap.add_argument("--res", required=True, type=_positive_int, metavar="N", help="face edge N")
    cap.add_argument("--spp", type=_positive_int, default=64, metavar="S", help="samples per texel (default 64)")
    cap.add_argument("--method", choices=["texels", "cube-passes"], default="texels",
                     help="texels: one ray bundle per texel (any P); cube-passes: six 90-degree "
                          "perspective renders (cube only)")
    cap.add_argument("--seed", type=int, default=0, metavar="K")
    cap.add_argument("-o", "--output", required=True, metavar="OUT", help="map file (.exr)")
    cap.set_defaults(func=cmd_capture)

    from .compare import MODES, Settings
    defaults = Settings(scene="", out="")
    comp = sub.add_parser("compare", help="ground truth against every parameterization: metrics, "
                          "heatmaps, report", description="Render the ground truth (stock path, real "
                          "conductors, the exact environment) and every configuration (--params x "
                          "--modes at the texel count of a cube map of --res texels along a face edge) "
                          "with common random numbers; write EXR/PNG renders, error, FLIP, aliasing "
                          "and seam heatmaps, report.json/csv/html.")
    comp.add_argument("scene", metavar="SCENE.xml")
    comp.add_argument("--out", required=True, metavar="DIR", help="output folder (must be empty unless --force)")
    comp.add_argument("--params", nargs="+", choices=names, default=list(defaults.params), metavar="P",
                      help=f"parameterizations (default all: {', '.join(names)})")
    comp.add_argument("--modes", nargs="+", choices=MODES, default=list(defaults.modes), metavar="M",
                      help=f"{', '.join(MODES)} (default: {' '.join(defaults.modes)})")
    comp.add_argument("--res", type=_positive_int, default=defaults.res, metavar="N",
                      help="texel budget: that of a cube map of N x N per face, disc corners counted "
                           f"(default {defaults.res})")
    comp.add_argument("--filter", choices=FILTERS, default=defaults.filter)
    comp.add_argument("--spp", type=_positive_int, default=defaults.spp, metavar="S",
                      help=f"samples per pixel of every render (default {defaults.spp})")
    comp.add_argument("--seed", type=int, default=defaults.seed, metavar="K")
    comp.add_argument("--source", metavar="SRC", help="the environment (default: the scene's): a map "
                      "file, builtin:test or builtin:sunsky[?...]")
    comp.add_argument("--width", type=_positive_int, metavar="W", help="image width (default: the scene's)")
    comp.add_argument("--height", type=_positive_int, metavar="H", help="image height (default: the scene's)")
    comp.add_argument("--frames", type=_positive_int, default=defaults.frames, metavar="K",
                      help=f"frames of the rotating environment for the flicker measure (default {defaults.frames})")
    comp.add_argument("--force", action="store_true", help="replace the files of an earlier run in DIR "
                      "(and nothing else: a folder that holds other files is refused)")
    comp.set_defaults(func=cmd_compare)

    demo = sub.add_parser("demo", help="the main job on a built-in scene: compare all six "
                          "parameterizations under builtin:sunsky and builtin:test",
                          description="mi-envmap compare on scenes/mirror_sphere.xml lit by "
                                      "builtin:sunsky and by builtin:test, all six parameterizations "
                                      "in the emitter and reflectmap modes at equal texel count, into "
                                      "DIR/sunsky and DIR/test; prints the tables and the reports.")
    demo.add_argument("--out", default="out/demo", metavar="DIR", help="output folder (default out/demo; "
                      "must be empty unless --force)")
    demo.add_argument("--force", action="store_true", help="replace the files of an earlier demo in DIR "
                      "(and nothing else)")
    demo.set_defaults(func=cmd_demo)

    add_compare_texturing_parser(sub)
    return parser


# -------------------------------------------------------------- helpers
def _stderr_console():
    from rich.console import Console

    return Console(stderr=True)


@contextmanager
def _status(text: str):
    """A spinner on stderr while a long step runs (only on a terminal)."""
    console = _stderr_console()
    with (console.status(text) if console.is_terminal else nullcontext()):
        yield


def _number(x: float, digits: int = 4) -> str:
    return "inf" if math.isinf(x) else f"{x:.{digits}f}"


def _json_value(x):
    """JSON has no infinity: an unbounded figure is null."""
    return None if isinstance(x, float) and not math.isfinite(x) else x


def stats_json(stats: dict) -> dict:
    """``{name: TexelStats}`` -> the ``analyze --json`` object."""
    return {name: {k: _json_value(s.as_dict()[k]) for k in JSON_KEYS} for name, s in stats.items()}


def print_stats_table(stats: dict, file=None) -> None:
    """The analysis as a rich table (on stdout unless ``file`` is given)."""
    from rich.console import Console
    from rich.table import Table

    console = Console(file=file or sys.stdout)
    if not console.is_terminal:
        console = Console(file=file or sys.stdout, width=120)
    table = Table(title="Texel statistics (over texels wholly inside the valid region)")
    for header in ("parameterization", "N", "texels", "solid angle max/min",
                   "solid angle max/mean", "anisotropy max", "usage"):
        table.add_column(header, justify="left" if header == "parameterization" else "right")
    for name, s in stats.items():
        table.add_row(name, str(s.resolution), f"{s.texel_count:,}", _number(s.solid_angle_max_over_min),
                      _number(s.solid_angle_max_over_mean), _number(s.anisotropy_max, 2),
                      _number(s.texel_usage))
    console.print(table)


def write_analysis_heatmaps(out_dir: Path, p, resolution: int, anisotropy) -> list[Path]:
    """Heatmaps of texel solid angle and anisotropy of ``p`` at N, on the map and on
    a lat-long view of the sphere (PNG + EXR each); returns the files written."""
    import numpy as np

    from .analysis import latlong_view
    from .heatmap import save_heatmap, save_texel_heatmap

    omega = p.texel_solid_angles(resolution)
    shown = p.texel_valid(resolution)
    # the colour range of the statistics: texels wholly inside the valid region (the
    # slivers on a disc's rim, down to 1e-15 sr, fall below it)
    whole = omega[p.texel_wholly_valid(resolution)]
    omega_range = dict(vmin=float(whole.min()), vmax=float(whole.max()))
    where = f"{p.name}, N = {resolution}"
    written = []
    written += save_texel_heatmap(out_dir / f"{p.name}_solid_angle.png", p, omega,
                                  f"Texel solid angle, {where}", "sr per texel", mask=shown, log=True,
                                  **omega_range)
    written += save_heatmap(out_dir / f"{p.name}_solid_angle_sphere.png",
                            latlong_view(p, np.where(shown, omega, np.nan), VIEW_ROWS),
                            f"Texel solid angle seen from the sphere (lat-long), {where}",
                            "sr per texel", log=True, **omega_range)
    written += save_texel_heatmap(out_dir / f"{p.name}_anisotropy.png", p, anisotropy,
                                  f"Texel anisotropy, {where}", "σ_max / σ_min",
                                  mask=~np.isnan(anisotropy), log=True)
    written += save_heatmap(out_dir / f"{p.name}_anisotropy_sphere.png",
                            latlong_view(p, anisotropy, VIEW_ROWS),
                            f"Texel anisotropy seen from the sphere (lat-long), {where}",
                            "σ_max / σ_min", log=True)
    return written


def run_analysis(names, resolution: int, out_dir: Path | None = None) -> tuple[dict, list[Path]]:
    """Analyse each parameterization at ``resolution``, writing heatmaps under ``out_dir``
    if given."""
    from .analysis import analyze, texel_anisotropy
    from .limits import check_grid

    todo = [(check_grid(name, resolution, work="analysis"), resolution) for name in names]  # before any work
    stats, written = {}, []
    for p, n in todo:
        name = p.name
        with _status(f"analysing {name} at N = {n}"):
            anisotropy = texel_anisotropy(p, n)
            stats[name] = analyze(p, n, anisotropy=anisotropy)
            if out_dir is not None:
                written += write_analysis_heatmaps(out_dir, p, n, anisotropy)
    return stats, written


def _load_source(spec: str, in_param, in_layout):
    from .sources import is_builtin, load_source

    if is_builtin(spec):
        if in_param or in_layout:
            raise InputError(f"--in-param and --in-layout describe a map file, not {spec}")
        return load_source(spec)
    return load_source(spec, param=in_param, layout=in_layout)


def bake_and_write(source, to: str, resolution: int, output, layout=None, samples: int = 4,
                   filter: str = "bilinear"):
    """Bake ``source`` into ``to`` (an EnvMap source looked up with ``filter``) and
    write it; returns (EnvMap, files written)."""
    from . import io as mio
    from .envmap import bake
    from .limits import check_grid

    p = check_grid(to, resolution, samples)
    layout = mio.canonical_layout(layout, p.name) if layout else None
    with _status(f"baking {to} at N = {resolution} ({samples} x {samples} samples per texel)"):
        env = bake(source, p, resolution, samples=samples, filter=filter)
    files = mio.write_map(output, p.name, env.texels, layout=layout)
    return env, files


# ------------------------------------------------------------- commands
def cmd_convert(args) -> int:
    from . import io as mio
    from .limits import check_grid

    layout = mio.canonical_layout(args.layout, args.to) if args.layout else mio.layouts_for(args.to)[0]
    check_grid(args.to, args.res, args.samples)  # before reading the source
    outputs = mio.face_file_paths(args.output, args.to) if layout == "faces" else [args.output]
    for output in outputs:
        mio.check_output_path(output)
    source = _load_source(args.input, args.in_param, args.in_layout)
    env, files = bake_and_write(source, args.to, args.res, args.output, layout, args.samples, args.filter)
    f, h, w = env.shape
    power = env.power()
    print(f"wrote {', '.join(str(x) for x in files)}: {args.to} ({layout}), N = {args.res}")
    print(f"texels: {env.texel_count} ({f} x {h} x {w})")
    print(f"power (sum of texel radiance x solid angle, RGB): "
          f"{power[0]:.6g} {power[1]:.6g} {power[2]:.6g}")
    return 0


def cmd_analyze(args) -> int:
    names = args.params or _param_names()
    out_dir = Path(args.out) if args.out else None
    stats, written = run_analysis(names, args.res, out_dir)
    if args.json:
        sys.stdout.write(json.dumps(stats_json(stats), indent=2) + "\n")
    else:
        print_stats_table(stats)
        if out_dir is not None:
            print(f"heatmaps: {len(written)} files under {out_dir}")
    return 0


def _point(text: str):
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = []
    if len(values) != 3:
        raise argparse.ArgumentTypeError(f"expected X,Y,Z (three numbers), got {text!r}")
    return values


def cmd_render(args) -> int:
    from .render import render_file

    params = {}
    for item in args.defines:
        name, sep, value = item.partition("=")
        if not sep or not name:
            raise InputError(f"-D takes NAME=VALUE, got {item!r}")
        params[name] = value
    with _status(f"rendering {args.scene}"):
        result = render_file(args.scene, args.output, spp=args.spp, seed=args.seed, params=params)
    print(f"{result.path} ({result.width} x {result.height}, {result.spp} spp, {result.seconds:.1f} s)")
    return 0


def cmd_capture(args) -> int:
    from . import io as mio
    from .capture import capture, capture_point, check_capture

    check_capture(args.to, args.res, args.spp, args.method)  # before loading the scene
    mio.check_output_path(args.output)
    start = time.perf_counter()
    with _status(f"capturing {args.scene}"):
        point, scene = capture_point(args.scene, at=args.at, object_id=args.object)
        env = capture(scene, point, args.to, args.res, spp=args.spp, method=args.method, seed=args.seed)
        written = mio.write_map(args.output, args.to, env.texels)
    where = ", ".join(f"{float(c):.4g}" for c in point)
    print(f"{', '.join(str(w) for w in written)}: {args.to} N={args.res} ({env.texel_count:,} texels) "
          f"seen from ({where}), {args.spp} spp, {time.perf_counter() - start:.1f} s")
    return 0


def _progress():
    """A progress bar on stderr for the renders of a comparison (quiet off a terminal)."""
    from rich.progress import Progress

    console = _stderr_console()
    return Progress(console=console, transient=True, disable=not console.is_terminal)


def run_compare(settings):
    from .compare import run
    from .report import print_table

    with _progress() as bar:
        task = bar.add_task("rendering", total=None)

        def step(done, total, label):
            bar.update(task, completed=done, total=total, description=label)

        outcome = run(settings, progress=step)
    from rich.console import Console

    print_table(outcome.results, console=Console(width=150),
                metrics=["rmse", "relmse", "flip", "ciede2000_mean", "rmse@seam", "seam_error_share",
                         "raster_aliasing", "temporal_flicker", "flicker_excess", "direction_rmse"])
    return outcome


def cmd_compare(args) -> int:
    from .compare import Settings

    settings = Settings(scene=args.scene, out=args.out, params=tuple(args.params), modes=tuple(args.modes),
                        res=args.res, filter=args.filter, spp=args.spp, seed=args.seed, source=args.source,
                        width=args.width, height=args.height, frames=args.frames, force=args.force,
                        variant=args.variant)
    outcome = run_compare(settings)
    print(f"report: {outcome.paths['report']}")
    return 0


#: The demo's scene, in the repository's scenes/ folder.
DEMO_SCENE = Path(__file__).resolve().parent.parent / "scenes" / "mirror_sphere.xml"


#: The demo's comparisons: (subfolder of --out, source).
DEMO_RUNS = (("sunsky", "builtin:sunsky"), ("test", "builtin:test"))


def _check_demo_folder(out: Path, force: bool, scene: Path) -> None:
    """The demo writes only its two comparison folders into ``out``: refuse a non-empty
    ``out`` without ``force``, and with it anything there but an earlier demo's files."""
    from .io import OutputFolder

    if out.exists() and not out.is_dir():
        raise InputError(f"{out}: exists and is not a folder")
    entries = sorted(out.iterdir()) if out.is_dir() else []
    if entries and not force:
        raise InputError(f"{out}: the output folder is not empty; use --force to replace the "
                         "files of an earlier demo there (and nothing else)")
    names = [name for name, _ in DEMO_RUNS]
    for entry in entries:
        if entry.name not in names:
            raise InputError(f"{out}: holds {entry.name}, which the demo did not write; --force "
                             "replaces only an earlier demo's files: choose another folder")
    for name in names:
        OutputFolder(out / name, force, inputs=[scene])  # checks it


def cmd_demo(args) -> int:
    from .compare import Settings

    start = time.perf_counter()
    scene = DEMO_SCENE
    if not scene.is_file():
        raise InputError(f"{scene}: the demo scene is missing (run the demo from a checkout of the repository)")
    _check_demo_folder(Path(args.out), args.force, scene)  # both folders before any render
    reports = []
    for name, source in DEMO_RUNS:
        settings = Settings(scene=str(scene), out=str(Path(args.out) / name), source=source,
                            res=32, spp=16, width=96, height=96, frames=2, force=args.force,
                            direction_samples=50_000, variant=args.variant)
        print(f"compare {scene.name} under {source}:")
        reports.append(run_compare(settings).paths["report"])
    for r in reports:
        print(f"report: {r}")
    print(f"demo done in {time.perf_counter() - start:.1f} s")
    return 0


def _scene_param(text: str):
    key, sep, value = text.partition("=")
    if not sep or not key:
        import argparse
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {text!r}")
    return key, value


def add_compare_texturing_parser(sub) -> None:
    """Add ``compare-texturing`` to the CLI's subparsers."""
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
    from .texturing import compare_texturing, print_texturing_table

    results = compare_texturing(args.scene, args.out, spp=args.spp, samples=args.samples,
                                force=args.force, scene_params=dict(args.define))
    print_texturing_table(results)
    print(f"report, heatmaps and renders: {args.out}")
    return 0


# ----------------------------------------------------------------- main
def _chain(e: BaseException, contexts: bool = False):
    """``e`` and the exceptions it was raised from, outermost first: ``__cause__`` (how
    Dr.Jit and our loaders wrap an error) and, with ``contexts``, ``__context__`` too
    (what was being handled when ``e`` was raised: a bug in an ``except`` block is no
    user's mistake, but Ctrl-C that broke the handling still counts)."""
    seen = set()
    while e is not None and id(e) not in seen:
        yield e
        seen.add(id(e))
        e = e.__cause__ or (e.__context__ if contexts else None)


def _one_line(text: str) -> str:
    """A message on one line; a Python traceback quoted inside it (Mitsuba's parser quotes
    one for a plugin that failed) is cut off."""
    text = text.split("Traceback (most recent call last)")[0].strip().rstrip(":").strip()
    return " ".join(text.split())


def _message(e: BaseException) -> str:
    if isinstance(e, OSError) and e.strerror:
        return f"{e.filename}: {e.strerror}" if e.filename else e.strerror
    if isinstance(e, (MiEnvmapError, UsageError)):
        return _one_line(str(e))
    lines = str(e).strip().splitlines()
    return f"{type(e).__name__}: {lines[0] if lines else ''}"


def _fail(message: str, status: int) -> int:
    print(f"{PROG}: error: {' '.join(message.split())}", file=sys.stderr)
    return status


def _status_of(e: BaseException, interrupted: bool) -> tuple[int, str]:
    """Exit status and message of an exception that ended a command.

    Ctrl-C wins over whatever it broke (Dr.Jit and Mitsuba may wrap the KeyboardInterrupt
    raised in a plugin, or lose it for a RuntimeError); then the outermost error of ours
    (the one that names the user's file or setting); then a file-system error; anything
    else is a bug."""
    if interrupted or any(isinstance(x, KeyboardInterrupt) for x in _chain(e, contexts=True)):
        return EXIT_INTERRUPTED, "interrupted"
    for x in _chain(e):
        if isinstance(x, (MiEnvmapError, UsageError)):
            return EXIT_USAGE, _message(x)
    for x in _chain(e):
        if isinstance(x, OSError):
            return EXIT_USAGE, _message(x)
    innermost = list(_chain(e))[-1]  # past Dr.Jit's "error in a custom operation (see above)"
    return EXIT_INTERNAL, f"internal error: {_message(innermost)} (MI_ENVMAP_TRACEBACK=1 shows where)"


#: Seconds a command has, after Ctrl-C, to stop by itself (Python sees the interrupt only
#: between two of its own instructions: not inside a Dr.Jit kernel that runs for minutes).
INTERRUPT_GRACE = 2.0


@contextmanager
def _interrupt_flag(stop_stuck: bool):
    """Note Ctrl-C (SIGINT) while a command runs, and raise KeyboardInterrupt as Python
    does; yields a list that is non-empty once it came.

    With ``stop_stuck`` (the program itself, not a caller of :func:`main`), a watcher
    thread also hears the signal at once (through ``signal.set_wakeup_fd``, which works
    while the main thread is inside C++ with the GIL released); if the command has not
    ended :data:`INTERRUPT_GRACE` seconds later, it removes the temporary files being
    written, prints the one line and ends the process with status 130. Outside the main
    thread (where signals cannot be caught) nothing changes."""
    import signal
    import threading

    seen: list[bool] = []
    if threading.current_thread() is not threading.main_thread():
        yield seen
        return

    def on_interrupt(signum, frame):
        seen.append(True)
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGINT, on_interrupt)
    ended = threading.Event()
    wake_read = wake_write = None
    if stop_stuck:
        wake_read, wake_write = os.pipe()
        os.set_blocking(wake_write, False)
        signal.set_wakeup_fd(wake_write)

        def watch():
            try:
                if not os.read(wake_read, 1) or ended.wait(INTERRUPT_GRACE):
                    return
            except OSError:
                return
            finally:
                os.close(wake_read)
            from .io import discard_partial_files
            discard_partial_files()
            _fail("interrupted", EXIT_INTERRUPTED)
            sys.stderr.flush()
            os._exit(EXIT_INTERRUPTED)

        threading.Thread(target=watch, name="mi-envmap interrupt", daemon=True).start()
    try:
        yield seen
    finally:
        if stop_stuck:
            signal.set_wakeup_fd(-1)  # before the watcher may close its end of the pipe
        signal.signal(signal.SIGINT, previous)
        ended.set()
        if stop_stuck:
            os.close(wake_write)  # the watcher's read returns empty and it ends


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit status (0; 1: a bug; 2: a mistake in the
    arguments, files or values; 130: interrupted).

    ``argv`` None means the program itself (``sys.argv``): then Ctrl-C also stops a
    command stuck in a long kernel (see :func:`_interrupt_flag`); a caller that passes
    ``argv`` keeps its process."""
    with _interrupt_flag(stop_stuck=argv is None) as interrupted:
        try:
            parser = build_parser()
            args = parser.parse_args(argv)
            _runtime.set_variant(args.variant)
            return args.func(args)
        except (Exception, KeyboardInterrupt) as e:  # noqa: BLE001 - the CLI's one place that turns errors into lines
            status, message = _status_of(e, bool(interrupted))
            if os.environ.get("MI_ENVMAP_TRACEBACK"):
                import traceback
                traceback.print_exception(e)
            return _fail(message, status)
