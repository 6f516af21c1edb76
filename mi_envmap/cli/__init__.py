"""``mi-envmap``: the command line, a thin layer over the library.

Subcommands: one module each in this package (arguments and printing only), listed in
:data:`COMMANDS`; ``mi-envmap --help`` and ``mi-envmap COMMAND --help`` print their
usage, generated from the parsers (the documentation's command reference too).

``--variant`` (before the subcommand; default ``$MI_ENVMAP_VARIANT``, else
``llvm_ad_rgb``) picks the Mitsuba variant. Every mistake - in the arguments, the
input files or the values, and any :class:`~mi_envmap.errors.MiEnvmapError` - ends
with one line ``mi-envmap: error: ...`` on stderr and exit status 2: the message of the
outermost error of ours, however deep Mitsuba or Dr.Jit wrapped it (a plugin's error
raised inside a kernel, a scene file Mitsuba's parser refused). Ctrl-C ends with
``mi-envmap: error: interrupted`` and status 130, SIGTERM with ``mi-envmap: error:
terminated`` and status 143 (each after removing the temporaries being written). A warning about the input (negative
texels clamped, ...) is one line ``mi-envmap: warning: ...``. Anything else that goes wrong is a bug,
reported the same way with status 1. ``MI_ENVMAP_TRACEBACK=1`` prints the whole
traceback (Mitsuba's own text included) before the line.

A command is a module with ``add_parser(subparsers)`` (which sets ``func``) and
``run(args) -> int``, listed in :data:`COMMANDS`: adding one is that module and its entry.
"""

from __future__ import annotations

import argparse

from .. import _runtime  # first: points Dr.Jit at a usable libLLVM before it loads
from . import analyze, capture, compare, compare_texturing, convert, demo, fit, lut, polycube, render, sweep
from .common import PROG, Parser, interrupt_flag, report_error, warnings_as_lines

__all__ = ["COMMANDS", "build_parser", "main"]

#: The commands, in the order ``--help`` lists them.
COMMANDS = (convert, analyze, render, capture, compare, sweep, fit, demo, compare_texturing, lut, polycube)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``mi-envmap`` (choices read from the registries)."""
    parser = Parser(prog=PROG, description="Environment maps in the classic parameterizations for "
                    "Mitsuba 3, and what each costs.")
    parser.add_argument("--variant", default=None,
                        help=f"Mitsuba variant (default: ${_runtime.VARIANT_ENV}, else "
                             f"{_runtime.DEFAULT_VARIANT})")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for command in COMMANDS:
        command.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit status (0; 1: a bug; 2: a mistake in the
    arguments, files or values; 130: interrupted; 143: terminated).

    ``argv`` None means the program itself (``sys.argv``): then Ctrl-C also stops a
    command stuck in a long kernel (see :func:`.common.interrupt_flag`); a caller that
    passes ``argv`` keeps its process."""
    with interrupt_flag(stop_stuck=argv is None) as interrupted, warnings_as_lines():
        try:
            args = build_parser().parse_args(argv)
            _runtime.set_variant(args.variant)
            return args.func(args)
        except (Exception, KeyboardInterrupt) as e:  # noqa: BLE001 - the CLI's one place that turns errors into lines
            return report_error(e, interrupted)
