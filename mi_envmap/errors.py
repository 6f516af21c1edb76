"""Exceptions and warnings raised by mi_envmap.

Every error the library raises on purpose derives from :class:`MiEnvmapError`, so a
caller (the CLI above all) can catch that one class, print the message as it is and
exit with status 2. The message is written for the person who has to fix it: it names
the file, the value or the setting at fault and, where there is one, the fix.

:class:`MiEnvmapError` is a RuntimeError, as the errors of Mitsuba's own plugins are: a
script that swaps ``envmap`` for one of ours catches the same class, whether the error
comes through Mitsuba's parser (construction) or through ``params.update()``.

Warnings (:func:`warn`) point at the caller's line outside the package, never at ours.
"""

from __future__ import annotations

import os
import sys
import warnings
from contextlib import contextmanager
from pathlib import Path

__all__ = ["MiEnvmapError", "SetupError", "InputError", "InputWarning", "warn"]


class MiEnvmapError(RuntimeError):
    """Base class of all errors raised on purpose by mi_envmap."""


class SetupError(MiEnvmapError):
    """The machine or the installation is not fit to run: a missing or too old
    libLLVM, a Mitsuba variant that this build or this machine cannot run."""


class InputError(MiEnvmapError, ValueError):
    """A mistake in what the user handed in: input files (missing, unreadable,
    corrupt, wrong size or content), arguments or names."""


class InputWarning(UserWarning):
    """Something in what the user handed in was repaired (negative texels clamped) or
    read with less than all it holds (a 16-bit PNG at 8 bits)."""


def unknown_choice(what: str, value, choices) -> str:
    """The one text that refuses a name that is none of ``choices``:
    ``unknown WHAT 'value'; choose one of: a, b, c``."""
    return f"unknown {what} {value!r}; choose one of: {', '.join(map(str, choices))}"


#: Folders of the package's own code: the library and its Mitsuba plugins.
_OWN_CODE = tuple(str(Path(__file__).resolve().parent.parent / folder) + os.sep for folder in ("mi_envmap", "plugins"))


def warn(message: str) -> None:
    """Issue an :class:`InputWarning` attributed to the first caller outside the package
    (the user's ``mi.load_dict`` or ``read_map`` line), whatever depth of our own code
    it is raised from: the warning shows the user's line, and Python's once-per-location
    rule applies to that line."""
    level, frame = 2, sys._getframe(1)  # stacklevel 2: warn's caller
    while frame is not None and str(Path(frame.f_code.co_filename).resolve()).startswith(_OWN_CODE):
        frame = frame.f_back
        level += 1
    warnings.warn(message, InputWarning, stacklevel=level)


@contextmanager
def naming(path):
    """Errors of ours raised in the block (a plugin's bad parameter, while the scene loads
    or renders) name the scene file ``path`` first, as Mitsuba's own errors do."""
    try:
        yield
    except MiEnvmapError as e:
        if str(e).startswith(f"{path}:"):
            raise
        raise type(e)(f"{path}: {e}") from e
