"""The output folder of a sweep: a :class:`mi_envmap.jobs.folder.CellFolder` whose
manifest says ``"command": "sweep"`` (a rerun into it resumes the sweep)."""

from __future__ import annotations

from ..jobs.folder import CELLS, CellFolder

__all__ = ["COMMAND", "CELLS", "SweepFolder"]

#: What the manifest says of a sweep's folder.
COMMAND = "sweep"


class SweepFolder(CellFolder):
    """A sweep's output folder (:class:`mi_envmap.jobs.folder.CellFolder`)."""

    command = COMMAND
