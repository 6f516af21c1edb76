"""Exceptions raised by mi_envmap.

Every error the library raises on purpose derives from :class:`MiEnvmapError`, so a
caller (the CLI above all) can catch that one class, print the message as it is and
exit with status 2. The message is written for the person who has to fix it: it names
the file, the value or the setting at fault and, where there is one, the fix.
"""

from __future__ import annotations

__all__ = ["MiEnvmapError", "SetupError", "InputError"]


class MiEnvmapError(Exception):
    """Base class of all errors raised on purpose by mi_envmap."""


class SetupError(MiEnvmapError, RuntimeError):
    """The machine or the installation is not fit to run: a missing or too old
    libLLVM, a Mitsuba variant that this build or this machine cannot run."""


class InputError(MiEnvmapError, ValueError):
    """A mistake in what the user handed in: input files (missing, unreadable,
    corrupt, wrong size or content), arguments or names."""
