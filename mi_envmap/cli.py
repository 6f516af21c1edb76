"""``mi-envmap``: the command line, a thin layer over the library.

Subcommands::

    mi-envmap convert IN OUT --to P --res N [--layout L] [--samples S] [--filter F]
                             [--in-param P] [--in-layout L]
    mi-envmap analyze [--res N] [--params P ...] [--json] [--out DIR]
    mi-envmap demo [--out DIR]

``--variant`` (before the subcommand; default ``$MI_ENVMAP_VARIANT``, else
``llvm_ad_rgb``) picks the Mitsuba variant. Every mistake - in the arguments, the
input files or the values, and any :class:`~mi_envmap.errors.MiEnvmapError` - ends
with one line ``mi-envmap: error: ...`` on stderr and exit status 2; an error raised
inside a Dr.Jit kernel is reported by its real cause. Anything else that goes wrong
is reported the same way with status 1 (``MI_ENVMAP_TRACEBACK=1`` shows the traceback).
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
#: Texels of every map the demo makes: those of a cube map of 6 x 128 x 128.
DEMO_TEXELS = 6 * 128 * 128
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

    demo = sub.add_parser("demo", help="convert builtin:test into every parameterization and analyse them",
                          description="Bake builtin:test into every parameterization at about "
                                      f"{DEMO_TEXELS} texels each, write the maps (EXR + PNG "
                                      "preview), the analysis (JSON) and its heatmaps.")
    demo.add_argument("--out", default="out/demo", metavar="DIR", help="output folder (default out/demo)")
    demo.set_defaults(func=cmd_demo)

    # --- compare-texturing (issue 6; the command lives in mi_envmap/texturing.py) ---
    from .texturing import add_compare_texturing_parser
    add_compare_texturing_parser(sub)
    # --- end compare-texturing ---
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


def _check_resolution(p, n: int) -> None:
    try:
        p.check_resolution(n)
    except ValueError as e:
        raise InputError(str(e)) from None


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


def run_analysis(names, resolution: int, out_dir: Path | None = None,
                 per_param_resolution: dict | None = None) -> tuple[dict, list[Path]]:
    """Analyse each parameterization (at ``resolution`` or its entry of
    ``per_param_resolution``), writing heatmaps under ``out_dir`` if given."""
    from . import param as params
    from .analysis import analyze, texel_anisotropy

    todo = [(params.get(name), (per_param_resolution or {}).get(name, resolution)) for name in names]
    for p, n in todo:  # every mistake before any work
        _check_resolution(p, n)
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
    from . import param as params
    from .envmap import bake

    p = params.get(to)
    layout = mio.canonical_layout(layout, p.name) if layout else None
    _check_resolution(p, resolution)
    with _status(f"baking {to} at N = {resolution} ({samples} x {samples} samples per texel)"):
        env = bake(source, p, resolution, samples=samples, filter=filter)
    files = mio.write_map(output, p.name, env.texels, layout=layout)
    return env, files


# ------------------------------------------------------------- commands
def cmd_convert(args) -> int:
    from . import io as mio

    layout = mio.canonical_layout(args.layout, args.to) if args.layout else mio.layouts_for(args.to)[0]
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


def cmd_demo(args) -> int:
    from . import io as mio
    from . import param as params
    from .heatmap import write_bytes_atomic
    from .sources import load_source

    start = time.perf_counter()
    out = Path(args.out)
    source = load_source("builtin:test")
    resolutions = {name: p.resolution_for_texel_count(DEMO_TEXELS)
                   for name, p in params.PARAMETERIZATIONS.items()}
    for name, n in resolutions.items():
        env, _ = bake_and_write(source, name, n, out / "maps" / f"{name}.exr")
        mio.write_map(out / "maps" / f"{name}.png", name, env.texels)  # 8-bit preview
    stats, written = run_analysis(list(resolutions), 0, out / "analysis", per_param_resolution=resolutions)
    summary = out / "analysis" / "analysis.json"
    write_bytes_atomic(summary, (json.dumps(stats_json(stats), indent=2) + "\n").encode())
    print_stats_table(stats)
    print(f"maps (EXR + PNG preview, builtin:test, about {DEMO_TEXELS} texels each): {out / 'maps'}")
    print(f"analysis ({summary.name} and {len(written)} heatmap files): {out / 'analysis'}")
    print(f"demo done in {time.perf_counter() - start:.1f} s; everything is under {out}")
    return 0


# ----------------------------------------------------------------- main
def _innermost_cause(e: BaseException) -> BaseException:
    """Follow ``__cause__`` (how Dr.Jit reports an error raised inside a kernel)."""
    seen = {id(e)}
    while e.__cause__ is not None and id(e.__cause__) not in seen:
        e = e.__cause__
        seen.add(id(e))
    return e


def _message(e: BaseException) -> str:
    if isinstance(e, OSError) and e.strerror:
        return f"{e.filename}: {e.strerror}" if e.filename else e.strerror
    text = str(e).strip().splitlines()
    text = text[0] if text else ""
    return text if isinstance(e, (MiEnvmapError, UsageError)) else f"{type(e).__name__}: {text}"


def _fail(message: str, status: int) -> int:
    print(f"{PROG}: error: {' '.join(message.split())}", file=sys.stderr)
    return status


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit status (0, 1 or 2)."""
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        _runtime.set_variant(args.variant)
        return args.func(args)
    except KeyboardInterrupt:
        return _fail("interrupted", 130)
    except Exception as e:  # noqa: BLE001 - the CLI's one place that turns errors into lines
        if os.environ.get("MI_ENVMAP_TRACEBACK"):
            raise
        cause = _innermost_cause(e)
        if isinstance(cause, (MiEnvmapError, UsageError, OSError)):
            return _fail(_message(cause), EXIT_USAGE)
        return _fail(f"internal error: {_message(cause)} (MI_ENVMAP_TRACEBACK=1 shows where)",
                     EXIT_INTERNAL)
