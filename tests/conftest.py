"""Shared test set-up: one Mitsuba variant for the whole session.

The variant is set here, at import, before any test module imports mitsuba or
defines a plugin class (a class made under one variant is a TypeError under
another). ``MI_ENVMAP_VARIANT`` picks it (default ``llvm_ad_rgb``);
``mi_envmap._runtime`` makes sure Dr.Jit runs on a libLLVM >= 16 first.
"""

from __future__ import annotations

import pytest

from mi_envmap import _runtime

VARIANT = _runtime.set_variant()


@pytest.fixture(scope="session")
def variant() -> str:
    """Name of the Mitsuba variant active for the test session."""
    return VARIANT
