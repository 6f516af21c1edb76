"""The package's one way to write files: all or nothing, nothing of the user's lost.

:func:`write_atomic` writes any number of files as one job: each is written to a
temporary file beside its target and renamed over it only once every file is complete;
on any error (Ctrl-C included) the temporaries are removed and every target is as it
was. :func:`write_bytes_atomic` is the one-file case for content held in memory.
:class:`OutputFolder` is the output folder of one run: mi-envmap may replace what it
wrote there before (its manifest lists it) and nothing else.
"""

from __future__ import annotations

import json
import os
import secrets
import threading
from pathlib import Path
from typing import Callable, Sequence

from ..errors import InputError

__all__ = ["write_atomic", "write_bytes_atomic", "check_output_path", "discard_partial_files",
           "OutputFolder", "RUN_MANIFEST"]


def _temp_path(final: Path) -> Path:
    return final.with_name(f".{final.name}.{secrets.token_hex(4)}.tmp{final.suffix}")


def check_output_path(final: str | os.PathLike) -> list[Path]:
    """Check that a file can be written at ``final`` before any work is done for it:
    InputError (naming ``final``) for a folder, or for a file where a folder must be.

    Returns the folders above ``final`` that do not exist yet, outermost first.
    """
    final = Path(final)
    if final.is_dir():
        raise InputError(f"{final}: is a folder; give the name of a file to write")
    missing = []
    folder = final.parent
    while not folder.exists() and folder != folder.parent:
        missing.append(folder)
        folder = folder.parent
    if not folder.is_dir():
        raise InputError(f"{final}: cannot write there: {folder} is a file, not a folder")
    return missing[::-1]


#: Temporary files (and moved-aside old targets) of the :func:`write_atomic` call running
#: now, registered before they are created.
_partial_files: set[Path] = set()
#: Held by :func:`write_atomic` for its whole run (it nests: a manifest is written inside
#: a write), and kept for good by :func:`discard_partial_files`.
_write_lock = threading.RLock()
#: Longest wait of :func:`discard_partial_files` for a write to end by itself.
DISCARD_WAIT = 5.0


def discard_partial_files() -> None:
    """Remove the temporary files :func:`write_atomic` is writing: for a process that must
    end at once (a second thread's last act after Ctrl-C). Waits up to
    :data:`DISCARD_WAIT` s for a running write (which cleans up after itself on Ctrl-C),
    then keeps the writers' lock, so that no write starts before the process ends."""
    _write_lock.acquire(timeout=DISCARD_WAIT)
    for tmp in list(_partial_files):
        _remove_quietly(tmp)


def write_atomic(jobs: Sequence[tuple[Path, Callable[[Path], None]]]) -> list[Path]:
    """Write files all or nothing: each ``(target, write_to(path))`` writes its content
    to the path it is handed, a temporary file beside its target.

    1. Every target is checked first (InputError for a folder, or a file where a
       folder must be); nothing is written unless all pass.
    2. Each temporary is created (messages name the target, never the temporary) and
       written; then each old target is moved aside and its temporary renamed over it.
    3. On any error, Ctrl-C included, the temporaries are removed, every old target
       is put back as it was and the folders this call created are removed again.

    The targets are announced to the :class:`OutputFolder` being written, if any,
    before they appear. Returns the targets.
    """
    with _write_lock:
        return _write_atomic(jobs)


def _write_atomic(jobs: Sequence[tuple[Path, Callable[[Path], None]]]) -> list[Path]:
    finals = [Path(final) for final, _ in jobs]
    created = [f for final in finals for f in check_output_path(final)]
    for folder in _active_folders:
        folder.claim(finals)
    temps: list[Path] = []
    moved: list[tuple[Path, Path | None]] = []  # (target, where its old file went)
    try:
        for folder in dict.fromkeys(created):
            folder.mkdir(exist_ok=True)
        for final, (_, write) in zip(finals, jobs):
            tmp = _temp_path(final)
            temps.append(tmp)  # before it exists: a Ctrl-C between the two lines leaves nothing
            _partial_files.add(tmp)
            try:
                os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
            except OSError as e:
                temps.pop()
                _partial_files.discard(tmp)
                raise OSError(e.errno, e.strerror, str(final)) from None
            try:
                write(tmp)
            except OSError as e:  # a full disk names no file, or the temporary: name the target
                raise OSError(e.errno, e.strerror or str(e), str(final)) from None
            except RuntimeError as e:
                if str(tmp) not in str(e):
                    raise
                # a C++ writer (OpenEXR, Mitsuba) that could not write the file names it
                raise InputError(f"{final}: cannot write the file: "
                                 f"{str(e).replace(str(tmp), str(final))}") from e
        for final, tmp in zip(finals, temps):
            backup = _temp_path(final) if os.path.lexists(final) else None
            moved.append((final, backup))  # before the renames: undoing one not yet done is harmless
            try:
                if backup is not None:
                    os.replace(final, backup)
                os.replace(tmp, final)
            except OSError as e:
                raise OSError(e.errno, e.strerror, str(final)) from None
    except BaseException:
        for final, backup in reversed(moved):
            _restore(final, backup)
        for tmp in temps:
            _remove_quietly(tmp)
        for folder in reversed(list(dict.fromkeys(created))):
            try:
                folder.rmdir()
            except OSError:
                pass
        raise
    finally:
        _partial_files.difference_update(temps)
    for _, backup in moved:
        if backup is not None:
            _remove_quietly(backup)
    return finals


def write_bytes_atomic(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (see :func:`write_atomic`); returns the path."""
    return write_atomic([(Path(path), lambda tmp: tmp.write_bytes(data))])[0]


def _restore(final: Path, backup: Path | None) -> None:
    """Undo one committed rename of :func:`write_atomic`."""
    try:
        if backup is None:
            if final.exists() or final.is_symlink():
                final.unlink()
        else:
            os.replace(backup, final)
    except OSError:
        pass


def _remove_quietly(path: Path) -> None:
    try:
        path.unlink()
    except OSError:
        pass


# ------------------------------------------------------------- output folders
#: The file in which an output folder lists, relative to itself, what mi-envmap wrote there.
RUN_MANIFEST = ".mi-envmap-run"
#: The output folders being written (see :class:`OutputFolder`), innermost last.
_active_folders: list["OutputFolder"] = []


class OutputFolder:
    """The output folder of one run (``compare``, ``compare-texturing``): mi-envmap may
    replace what it wrote there before, and nothing else.

    Making one checks the folder (:meth:`check`); nothing is created until the first
    file is written into it while it is active (``with folder:``). That first write
    creates the folder, removes the files an earlier run wrote there (as its manifest
    :data:`RUN_MANIFEST` lists them) and starts a new manifest; every later write adds
    its files to the manifest before they appear. A run that fails before writing
    anything leaves the folder as it found it.

    Parameters
    ----------
    path : str or path-like
        The folder, made absolute against the working directory once, here.
    force : bool
        Whether an earlier run's files may be replaced (``--force``).
    inputs : sequence of str or path-like
        The run's input files (the scene, a map file): the folder must not hold any.
    """

    def __init__(self, path, force: bool = False, inputs=()):
        self.given = str(path)
        self.path = Path(os.path.abspath(path))
        self.force = bool(force)
        self.inputs = [Path(i) for i in inputs]
        self.files: set[str] = set()
        self.started = False
        self.check()

    @property
    def manifest(self) -> Path:
        return self.path / RUN_MANIFEST

    def check(self) -> list[str]:
        """Refuse (InputError, one line naming the folder) a path that is a file, a
        folder that holds an input of the run (so also the scene's own folder and the
        folders above it), and a folder that holds anything when not ``force``, or
        anything an earlier run's manifest does not list when ``force``. Returns the
        files the earlier run wrote (to be replaced)."""
        where = self.given
        if self.path.exists() and not self.path.is_dir():
            raise InputError(f"{where}: exists and is not a folder")
        here = self.path.resolve()
        for given in self.inputs:
            target = given.resolve()
            if target == here or here in target.parents:
                raise InputError(f"{where}: holds {given}, an input of this run; write the "
                                 "outputs to a folder of their own")
        if not self.path.is_dir() or not any(self.path.iterdir()):
            return []
        if not self.force:
            raise InputError(f"{where}: the output folder is not empty; use --force to replace "
                             "the files of an earlier mi-envmap run there (and nothing else)")
        listed = self._listed()
        for folder, _, names in os.walk(self.path):
            for name in names:
                rel = Path(folder, name).relative_to(self.path).as_posix()
                if rel != RUN_MANIFEST and rel not in listed:
                    raise InputError(f"{where}: holds {rel}, which mi-envmap did not write; "
                                     "--force replaces only an earlier run's files: choose "
                                     "another folder or empty this one")
        return sorted(listed)

    def _listed(self) -> set[str]:
        """The files an earlier run's manifest lists (checked to lie inside the folder);
        none without a manifest."""
        if not self.manifest.is_file():
            return set()
        try:
            files = json.loads(self.manifest.read_text(encoding="utf-8"))["files"]
            listed = {str(f) for f in files}
        except (OSError, ValueError, KeyError, TypeError):
            raise InputError(f"{self.manifest}: not a list of files written by mi-envmap") from None
        for rel in listed:
            parts = Path(rel).parts
            if not parts or Path(rel).is_absolute() or ".." in parts:
                raise InputError(f"{self.manifest}: lists {rel!r}, a path outside the folder")
        return listed

    def _start(self) -> None:
        """Create the folder, remove the earlier run's files, write an empty manifest."""
        previous = self.check()
        self.path.mkdir(parents=True, exist_ok=True)
        folders = set()
        for rel in previous:
            target = self.path / rel
            if target.is_file() or target.is_symlink():
                target.unlink()
            folders.update(p for p in (self.path / rel).parents if self.path in p.parents)
        for folder in sorted(folders, key=lambda f: len(f.parts), reverse=True):
            try:
                folder.rmdir()
            except OSError:
                pass  # not empty, or gone
        self.started = True
        self._write_manifest()

    def _write_manifest(self) -> None:
        text = json.dumps({"written_by": "mi-envmap", "files": sorted(self.files)}, indent=1) + "\n"
        write_bytes_atomic(self.manifest, text.encode("utf-8"))

    def claim(self, targets: Sequence[Path]) -> None:
        """Called by :func:`write_atomic` before ``targets`` are written: those inside the
        folder join the manifest (the first of them starts the run)."""
        rels = []
        for target in targets:
            target = Path(os.path.abspath(target))
            if self.path in target.parents and target != self.manifest:
                rels.append(target.relative_to(self.path).as_posix())
        if not rels:
            return
        if not self.started:
            self._start()
        if not set(rels) <= self.files:
            self.files.update(rels)
            self._write_manifest()

    def __enter__(self) -> "OutputFolder":
        _active_folders.append(self)
        return self

    def __exit__(self, *exc) -> None:
        _active_folders.remove(self)
