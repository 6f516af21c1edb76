"""The registry of parameterizations: name -> instance. The CLI and the plugins read
their choices from :data:`PARAMETERIZATIONS`."""

from __future__ import annotations

from ..errors import InputError
from .base import Parameterization
from .cube import CubeMap
from .equiarea import EquiArea
from .latlong import LatLong
from .octahedral import Octahedral
from .paraboloid import DualParaboloid
from .sphere import SphereMap

#: Every parameterization, in the order reports list them.
PARAMETERIZATIONS: dict[str, Parameterization] = {
    p.name: p for p in (LatLong(), SphereMap(), DualParaboloid(), CubeMap(), Octahedral(), EquiArea())
}


def get(name: str) -> Parameterization:
    """The parameterization registered as ``name``; InputError naming the choices otherwise."""
    try:
        return PARAMETERIZATIONS[name]
    except KeyError:
        raise InputError(f"unknown parameterization {name!r}; choose one of: "
                         f"{', '.join(PARAMETERIZATIONS)}") from None


__all__ = ["PARAMETERIZATIONS", "Parameterization", "get"]
