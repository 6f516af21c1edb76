"""The output folder of a command whose units are cached (a sweep's cells, a fit's): an
:class:`mi_envmap.io.OutputFolder` (a manifest of what mi-envmap wrote there, listed
before it appears; nothing else is ever replaced or removed), with one addition: the
folder is also the cache, so a rerun into the folder of an earlier run of the same
command resumes it. Below, "sweep" stands for the command (:attr:`CellFolder.command`).

* Missing or empty: a new sweep.
* An earlier sweep's folder (its manifest says ``"command": "sweep"``): without
  ``--force`` the sweep resumes, keeping every complete cell (of any settings: cells
  are named by their content); with ``--force`` it starts over, removing every file
  the earlier sweep wrote, its cells included.
* Another mi-envmap run's folder (a compare's): refused without ``--force``, its files
  replaced with it.
* Anything else: refused, ``--force`` or not, naming a file that mi-envmap did not
  write, or a symbolic link. The temporaries a killed sweep left in its private
  subfolder (named in its manifest) go when the next run starts.

The manifest lists every file of the folder, cells included, in the format every
:class:`~mi_envmap.io.OutputFolder` reads, so that any mi-envmap command with
``--force`` may replace a sweep's folder too.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

from .. import io
from ..errors import InputError, MiEnvmapError
from .keys import code_digest, file_digest, is_key

__all__ = ["CELLS", "CELL_RECORD", "CellFolder", "record_text", "stored_fault", "store"]

#: Where the cells lie in the folder.
CELLS = "cells"
#: The file that marks a cell folder complete (written last, all or nothing).
CELL_RECORD = "cell.json"
#: The file every complete cell holds (the record must list it).
CELL_REPORT = "report.json"


class CellFolder(io.OutputFolder):
    """The output folder of a command whose cells are cached (see the module docstring);
    a subclass names the command (:attr:`command`).

    Making one checks the folder and decides what the run does there (:attr:`mode`:
    ``'new'``, ``'resume'`` or ``'replace'``); nothing is created or removed until the
    first file is written into it while it is active (``with folder:``).

    Parameters
    ----------
    path : str or path-like
    force : bool
        ``--force``: start over in an earlier run's folder.
    inputs : sequence of path-like
        The input files (scenes, map files): the folder must not hold any.
    """

    command = ""

    def __init__(self, path, force: bool = False, inputs=()):
        self.start_over = bool(force)
        # the base's rules with force: a file, an input inside, a link, a file not listed are refused
        super().__init__(path, True, inputs)
        try:
            self.mode = self._mode()
        except BaseException:
            self.release()
            raise

    def _mode(self) -> str:
        if not any(rel != io.RUN_MANIFEST for rel in self._contents(self._earlier_run()[1])):
            return "new"
        try:
            command = json.loads(self.manifest.read_text(encoding="utf-8")).get("command")
        except OSError:  # no manifest: the base refused the folder unless it is empty
            command = None
        if self.start_over:
            return "replace"
        if command != self.command:
            raise InputError(f"{self.given}: the output folder is not empty and holds no earlier {self.command}; "
                             "use --force to replace the files of an earlier mi-envmap run there "
                             "(and nothing else)")
        return "resume"

    def complete_cells(self) -> set[str]:
        """Keys of the cells an earlier run completed here (resume only): those whose
        record, written last, its manifest lists (whether each is still intact is
        :func:`stored_fault`'s to say)."""
        if self.mode != "resume":
            return set()
        keys = set()
        for rel in self._earlier_run()[0]:
            parts = Path(rel).parts
            if len(parts) == 3 and parts[0] == CELLS and parts[2] == CELL_RECORD and is_key(parts[1]):
                keys.add(parts[1])
        return keys

    # ------------------------------------------------------------- writing
    def begin(self) -> None:
        """Start the run now, if it has not started (the first write starts it too):
        before :meth:`remove`, which works on this run's list of files."""
        if not self.started:
            self._start()

    def _start(self) -> None:
        """Start the run: as the base (remove the earlier run's files) unless resuming,
        which keeps them and removes only the earlier run's temporaries."""
        if self.mode != "resume":
            super()._start()
            return
        self._begin(self.check())

    def _unlink(self, rel: str) -> None:
        """Remove a file and the folders it leaves empty (never the folder itself, which
        holds the manifest)."""
        self._remove_file(rel)
        try:
            os.removedirs((self.path / rel).parent)
        except OSError:
            pass  # not empty

    def remove(self, rels) -> None:
        """Remove files this run lists (and the folders they leave empty)."""
        rels = [rel for rel in rels if rel in self.files]
        for rel in rels:
            self._unlink(rel)
        if rels:
            self.files.difference_update(rels)
            self._write_manifest()

    def listed_under(self, prefix: str) -> set[str]:
        """The files this run lists under the folder ``prefix`` (relative)."""
        start = prefix.rstrip("/") + "/"
        return {rel for rel in self.files if rel.startswith(start)}


def record_text(key: str, about: dict, files: dict) -> str:
    """The text of a complete cell's :data:`CELL_RECORD`: its key, ``about`` (what it is,
    what its key hashes), and the SHA-256 of each of its ``files`` (path relative to the
    cell folder -> bytes), which :func:`stored_fault` checks before the cell is reused."""
    checksums = {rel: hashlib.sha256(data).hexdigest() for rel, data in files.items()}
    return json.dumps({"key": key, **about, "sha256": checksums}, indent=1, sort_keys=True) + "\n"


def stored_fault(key: str, folder: Path) -> str | None:
    """Why the cell ``key`` stored in ``folder`` cannot be reused, or None: its record must
    be readable and name its key, and every file it lists must be there with the bytes
    whose checksum it holds (a report edited by hand, truncated or removed is not)."""
    try:
        record = json.loads((folder / CELL_RECORD).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return f"its record {CELL_RECORD} is missing or unreadable"
    checksums = record.get("sha256") if isinstance(record, dict) else None
    if not isinstance(checksums, dict) or record.get("key") != key or CELL_REPORT not in checksums:
        return f"its record {CELL_RECORD} is not this cell's"
    for rel, digest in sorted(checksums.items()):
        path = folder / rel
        if not path.is_file():
            return f"{rel} is missing"
        if file_digest(path) != digest:
            return f"{rel} does not match its checksum (edited or truncated)"
    return None


def _bytes(data: bytes):
    def write(tmp):
        tmp.write_bytes(data)

    return write


def store(folder: CellFolder, key: str, files: dict, record: str, code: str, host: str) -> None:
    """A computed cell's ``files`` (relative path -> bytes) into its folder, all or nothing,
    its ``record`` (:func:`record_text`) last, what marks it complete; files an interrupted
    earlier try left there go first. ``code``: the digest of the code that computed it on
    ``host``, which must be this code's."""
    if code != code_digest():
        raise MiEnvmapError(f"cell {key} was computed on {host} by other mi-envmap code "
                            "than this one: install the same version on every worker")
    folder.begin()
    where = folder.path / CELLS / key
    names = [f"{CELLS}/{key}/{rel}" for rel in files]
    folder.remove(sorted(folder.listed_under(f"{CELLS}/{key}") - set(names)))
    io.write_atomic([(where / rel, _bytes(data)) for rel, data in files.items()]
                    + [(where / CELL_RECORD, lambda tmp: tmp.write_text(record, encoding="utf-8"))])
