"""The registry of parameterizations: name -> instance, the one list of their names.

The CLI, the file readers and writers, the plugins and the reports read their choices
and every fact about a parameterization from :data:`PARAMETERIZATIONS` and the
instances' attributes (see :class:`~mi_envmap.param.base.Parameterization`). A new
parameterization is one module of this package plus one entry below.
"""

from __future__ import annotations

from ..errors import InputError, unknown_choice
from .angular import AngularMap
from .base import Parameterization, unstated_facts
from .cube import CubeMap
from .equiarea import EquiArea
from .latlong import LatLong
from .octahedral import Octahedral
from .paraboloid import DualParaboloid
from .sphere import SphereMap

#: Every parameterization, in the order reports list them.
PARAMETERIZATIONS: dict[str, Parameterization] = {
    p.name: p for p in (LatLong(), SphereMap(), DualParaboloid(), CubeMap(), Octahedral(), EquiArea(),
                        AngularMap())
}


def _check_facts(registry: dict[str, Parameterization]) -> None:
    """TypeError naming each registered parameterization that leaves one of
    :data:`~mi_envmap.param.base.STATED_FACTS` unstated (a programming error, caught at
    import rather than as an AttributeError in the middle of a render)."""
    missing = {name: unstated_facts(type(p)) for name, p in registry.items()}
    missing = {name: facts for name, facts in missing.items() if facts}
    if missing:
        raise TypeError("parameterizations must state " + "; ".join(
            f"{name}: {', '.join(facts)}" for name, facts in missing.items()))


_check_facts(PARAMETERIZATIONS)

#: The parameterization a command or plugin uses when none is named.
DEFAULT = CubeMap.name


def get(name: str) -> Parameterization:
    """The parameterization registered as ``name``; InputError naming the choices otherwise."""
    try:
        return PARAMETERIZATIONS[name]
    except (KeyError, TypeError):
        raise InputError(unknown_choice("parameterization", name, PARAMETERIZATIONS)) from None


def resolve(param) -> Parameterization:
    """A Parameterization as it is, or the one a registry name names (InputError if none)."""
    return param if isinstance(param, Parameterization) else get(param)


def with_face_files() -> list[Parameterization]:
    """The parameterizations that have a one-file-per-face layout, in registry order."""
    return [p for p in PARAMETERIZATIONS.values() if any(lay.per_face_files for lay in p.layouts)]


__all__ = ["PARAMETERIZATIONS", "DEFAULT", "Parameterization", "get", "resolve", "with_face_files"]
