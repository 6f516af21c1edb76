"""The package's one way to write files: all or nothing, nothing of the user's lost.

:func:`write_atomic` writes any number of files as one job: each is written to a
temporary file and renamed over its target only once every file is complete; on any
error (Ctrl-C or SIGTERM included) the temporaries are removed and every target is as
it was. :func:`write_bytes_atomic` is the one-file case for content held in memory.
The guard of a command that writes one file (``convert``, ``render``, ``capture``) is
:func:`mi_envmap.io.images.check_replaceable`: it reads the files' headers.

:class:`OutputFolder` is the output folder of one run: mi-envmap may replace what it
wrote there before (its manifest lists it) and nothing else; it never writes or deletes
through a symbolic link; one run at a time holds it (an advisory lock); its
temporaries lie in a private subfolder of its own whose name, with a random token, the
manifest records, so that no user's file is ever taken for one.
"""

from __future__ import annotations

import errno
import json
import os
import secrets
import threading
from pathlib import Path
from typing import Callable, Sequence

from ..errors import InputError

__all__ = ["write_atomic", "write_bytes_atomic", "check_output_path",
           "discard_partial_files", "stop_writes", "OutputFolder", "RUN_MANIFEST", "LOCK_FILE"]


def _temp_path(final: Path) -> Path:
    """A new temporary file's name for ``final``: in the private subfolder of the output
    folder being written that holds ``final``, else beside ``final`` (a name with a
    random token, removed by the write itself however it ends)."""
    token = secrets.token_hex(8)
    for folder in reversed(_active_folders):
        if folder.started and folder.path in Path(os.path.abspath(final)).parents:
            return folder.scratch / f"{token}{final.suffix}"
    return final.with_name(f".{final.name}.mi-envmap-{token}.tmp{final.suffix}")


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


#: Set while a stop signal is being answered (:func:`stop_writes`).
_stopped = threading.Event()


def stop_writes(stopped: bool = True) -> None:
    """From now on (``stopped``; until called with False), every :func:`write_atomic`
    ends with KeyboardInterrupt before it puts any file in place: what a stop signal
    (Ctrl-C, SIGTERM) does, for a write whose C++ writer (OpenEXR's) swallowed the
    KeyboardInterrupt that the signal raised inside it."""
    if stopped:
        _stopped.set()
    else:
        _stopped.clear()


def discard_partial_files() -> None:
    """Remove the temporary files :func:`write_atomic` is writing: for a process that must
    end at once (a second thread's last act after Ctrl-C). Waits up to
    :data:`DISCARD_WAIT` s for a running write (which cleans up after itself on Ctrl-C),
    then keeps the writers' lock, so that no write starts before the process ends; the
    private subfolders and lock files of the output folders being written go too."""
    _write_lock.acquire(timeout=DISCARD_WAIT)
    for tmp in list(_partial_files):
        _remove_quietly(tmp)
    _abandon_folders()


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
    for final in finals:
        check_output_path(final)
    for folder in _active_folders:
        folder.claim(finals)
    # after the claims: the first one starts a run, which removes the earlier run's files and folders
    created = [f for final in finals for f in check_output_path(final)]
    temps: list[Path] = []
    moved: list[tuple[Path, Path | None]] = []  # (target, where its old file went)
    try:
        for folder in dict.fromkeys(created):
            folder.mkdir(exist_ok=True)
        for final, (_, write) in zip(finals, jobs):
            _write_temporary(final, write, temps)
        if _stopped.is_set():  # a C++ writer may swallow the KeyboardInterrupt of a stop signal
            raise KeyboardInterrupt
        _swap_in(finals, temps, moved)
    except BaseException:
        _undo(moved, temps, created)
        raise
    finally:
        _partial_files.difference_update(temps)
    for _, backup in moved:
        if backup is not None:
            _remove_quietly(backup)
    return finals


def _write_temporary(final: Path, write: Callable[[Path], None], temps: list[Path]) -> None:
    """Create the temporary of ``final`` (appended to ``temps`` before it exists) and have
    ``write`` fill it; errors name ``final``, never the temporary."""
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


def _swap_in(finals: list[Path], temps: list[Path], moved: list[tuple[Path, Path | None]]) -> None:
    """Move each old target aside (recorded in ``moved``) and rename its temporary over it."""
    for final, tmp in zip(finals, temps):
        backup = _temp_path(final) if os.path.lexists(final) else None
        moved.append((final, backup))  # before the renames: undoing one not yet done is harmless
        try:
            if backup is not None:
                os.replace(final, backup)
            os.replace(tmp, final)
        except OSError as e:
            raise OSError(e.errno, e.strerror, str(final)) from None


def _undo(moved: list[tuple[Path, Path | None]], temps: list[Path], created: list[Path]) -> None:
    """Put every moved target back, remove the temporaries and the folders this write created."""
    for final, backup in reversed(moved):
        _restore(final, backup)
    for tmp in temps:
        _remove_quietly(tmp)
    for folder in reversed(list(dict.fromkeys(created))):
        try:
            folder.rmdir()
        except OSError:
            pass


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
#: The file of an output folder that the run writing there holds locked (``flock``).
LOCK_FILE = ".mi-envmap-lock"
#: How the private subfolder of a run's temporaries begins (a random token follows).
SCRATCH_PREFIX = ".mi-envmap-tmp-"
#: The output folders being written (see :class:`OutputFolder`), innermost last.
_active_folders: list["OutputFolder"] = []


def _abandon_folders() -> None:
    """For a process that ends at once (see :func:`discard_partial_files`): the private
    subfolders of the folders being written (emptied by then) and their lock files go."""
    for folder in _active_folders:
        try:
            folder.scratch.rmdir()
        except OSError:
            pass  # never made, or a write still in it
        _remove_quietly(folder.path / LOCK_FILE)


def _link_below(top: Path, target: Path) -> Path | None:
    """The first path from ``top`` (excluded) down to ``target`` (included) that is a
    symbolic link, or None."""
    for part in reversed([target, *target.parents]):
        if top in part.parents and part.is_symlink():
            return part
    return None


class _FolderLock:
    """The advisory lock (``flock``) of one output folder, shared by the
    :class:`OutputFolder` objects of this process that name the folder.

    Taking it creates the folder (and the folders above it) if missing; the last
    release removes the lock file, and the folders it created if nothing was written
    into them. The kernel releases the lock however the process ends; a lock file left
    by a killed process is taken again by the next run."""

    held: dict[Path, "_FolderLock"] = {}

    def __init__(self, folder: Path, given: str):
        self.folder, self.given = folder, given
        self.created = check_output_path(folder / LOCK_FILE)
        self.users = 0
        try:
            for path in self.created:
                path.mkdir()
            self.fd = self._take()
        except BaseException:
            self._remove_created()
            raise

    @classmethod
    def take(cls, folder: Path, given: str) -> "_FolderLock":
        lock = cls.held.get(folder) or cls(folder, given)
        cls.held[folder] = lock
        lock.users += 1
        return lock

    def _take(self) -> int:
        import fcntl

        path = self.folder / LOCK_FILE
        while True:
            try:
                fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC, 0o644)
            except OSError as e:
                why = "a symbolic link" if e.errno == errno.ELOOP else e.strerror
                raise InputError(f"{self.given}: cannot lock the folder ({LOCK_FILE}: {why})") from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = os.read(fd, 32).decode("ascii", "replace").strip()
                os.close(fd)
                raise InputError(f"{self.given}: another mi-envmap run{f' (process {holder})' if holder else ''} "
                                 "is writing into this folder; wait for it to end or choose another folder") from None
            try:
                same = os.path.samestat(os.fstat(fd), os.stat(path, follow_symlinks=False))
            except FileNotFoundError:
                same = False
            if same:
                os.ftruncate(fd, 0)
                os.write(fd, f"{os.getpid()}\n".encode())
                return fd
            os.close(fd)  # its holder removed the file after we opened it: take the new one

    def release(self, written: bool) -> None:
        """One user fewer; the last one removes the lock file, then unlocks."""
        self.users -= 1
        if self.users:
            return
        del self.held[self.folder]
        try:
            (self.folder / LOCK_FILE).unlink()
        except OSError:
            pass
        if not written:
            self._remove_created()
        os.close(self.fd)

    def _remove_created(self) -> None:
        for path in reversed(self.created):
            try:
                path.rmdir()
            except OSError:
                pass  # not empty


class OutputFolder:
    """The output folder of one run (``compare``, ``sweep``, ``analyze``, ...):
    mi-envmap may replace what it wrote there before, and nothing else.

    Making one checks the folder (:meth:`check`) and locks it: a second run into the same
    folder is refused at once while this one holds it (until :meth:`release`, which
    leaving ``with folder:`` does). Nothing but the lock is created until the first file
    is written into it while it is active (``with folder:``). That first write removes
    the files an earlier run wrote there (as its manifest :data:`RUN_MANIFEST` lists
    them) and the private subfolder of its temporaries, makes this run's, and starts a
    new manifest; every later write adds its files to the manifest before they appear.
    A run that fails before writing anything leaves the folder as it found it.

    The folder's own path may be a symbolic link (resolved once, here); nothing inside
    it may be one: a folder that holds a link is refused, and a file is never written
    or removed through one.

    Parameters
    ----------
    path : str or path-like
        The folder, made absolute (its links resolved) once, here.
    force : bool
        Whether an earlier run's files may be replaced (``--force``).
    inputs : sequence of str or path-like
        The run's input files (the scene, a map file): the folder must not hold any.
    """

    #: What the manifest says the run was (a sweep's folder is also its cache).
    command: str | None = None

    def __init__(self, path, force: bool = False, inputs=()):
        self.given = str(path)
        self.path = self._resolved(path)
        self.force = bool(force)
        self.inputs = [Path(i) for i in inputs]
        self.files: set[str] = set()
        self.started = False
        self.scratch = self.path / f"{SCRATCH_PREFIX}{secrets.token_hex(8)}"
        self._check_place()
        self._lock = _FolderLock.take(self.path, self.given)
        try:
            self.check()
        except BaseException:
            self.release()
            raise

    def _resolved(self, path) -> Path:
        try:
            os.stat(path)
        except OSError as e:
            if e.errno == errno.ELOOP:
                raise InputError(f"{self.given}: a loop of symbolic links") from None
            if os.path.islink(path):
                raise InputError(f"{self.given}: a symbolic link to nothing; name the folder itself") from None
        return Path(os.path.realpath(path))

    @property
    def manifest(self) -> Path:
        return self.path / RUN_MANIFEST

    def _check_place(self) -> None:
        """Refuse a path that is a file, and a folder that holds an input of the run (so
        also the scene's own folder and the folders above it)."""
        if self.path.exists() and not self.path.is_dir():
            raise InputError(f"{self.given}: exists and is not a folder")
        for given in self.inputs:
            target = given.resolve()
            if target == self.path or self.path in target.parents:
                raise InputError(f"{self.given}: holds {given}, an input of this run; write the "
                                 "outputs to a folder of their own")

    def _contents(self, scratch: str | None) -> list[str]:
        """Every file of the folder (relative paths) but the lock file, the earlier run's
        private subfolder ``scratch`` and what it holds; InputError for a symbolic link."""
        out = []
        for folder, dirs, names in os.walk(self.path):
            here = Path(folder)
            for name in dirs + names:
                if (here / name).is_symlink():
                    rel = (here / name).relative_to(self.path).as_posix()
                    raise InputError(f"{self.given}: holds {rel}, a symbolic link; mi-envmap never writes or "
                                     "removes anything through one: remove it or choose another folder")
            if here == self.path:
                dirs[:] = [d for d in dirs if d != scratch]
                names = [n for n in names if n != LOCK_FILE]
            out += [(here / name).relative_to(self.path).as_posix() for name in names]
        return out

    def check(self) -> list[str]:
        """Refuse (InputError, one line naming the folder) a path that is a file, a
        folder that holds an input of the run, a symbolic link, anything when not
        ``force``, and anything an earlier run's manifest does not list when ``force``.
        Returns the files the earlier run wrote (to be replaced)."""
        self._check_place()
        if not self.path.is_dir():
            return []
        listed, scratch = self._earlier_run()
        present = self._contents(scratch)
        if not present:
            return []
        if not self.force:
            raise InputError(f"{self.given}: the output folder is not empty; use --force to replace "
                             "the files of an earlier mi-envmap run there (and nothing else)")
        for rel in present:
            if rel != RUN_MANIFEST and rel not in listed:
                raise InputError(f"{self.given}: holds {rel}, which mi-envmap did not write; "
                                 "--force replaces only an earlier run's files: choose "
                                 "another folder or empty this one")
        return sorted(listed)

    def _earlier_run(self) -> tuple[set[str], str | None]:
        """The files an earlier run's manifest lists (checked to lie inside the folder)
        and the name of its temporaries' subfolder; none without a manifest."""
        if not self.manifest.is_file() or self.manifest.is_symlink():
            return set(), None
        try:
            manifest = json.loads(self.manifest.read_text(encoding="utf-8"))
            listed = {str(f) for f in manifest["files"]}
            scratch = manifest.get("temporaries")
        except (OSError, ValueError, KeyError, TypeError, AttributeError):
            raise InputError(f"{self.manifest}: not a list of files written by mi-envmap") from None
        for rel in listed:
            parts = Path(rel).parts
            if not parts or Path(rel).is_absolute() or ".." in parts:
                raise InputError(f"{self.manifest}: lists {rel!r}, a path outside the folder")
        if not (isinstance(scratch, str) and scratch.startswith(SCRATCH_PREFIX) and "/" not in scratch):
            scratch = None
        return listed, scratch

    def _remove_file(self, rel: str) -> None:
        """Remove a file of the folder, never through a symbolic link."""
        target = self.path / rel
        if _link_below(self.path, target.parent) is None and (target.is_file() or target.is_symlink()):
            target.unlink()

    def _start(self) -> None:
        """Remove the earlier run's files, then begin this run (:meth:`_begin`)."""
        previous = self.check()
        folders = set()
        for rel in previous:
            self._remove_file(rel)
            folders.update(p for p in (self.path / rel).parents if self.path in p.parents)
        for folder in sorted(folders, key=lambda f: len(f.parts), reverse=True):
            try:
                folder.rmdir()
            except OSError:
                pass  # not empty, or gone
        self._begin(previous)

    def _begin(self, kept) -> None:
        """Remove the earlier run's temporaries, make this run's private subfolder and
        write a manifest of the files ``kept`` that are still there."""
        _, scratch = self._earlier_run()
        if scratch is not None and (self.path / scratch).is_dir() and not (self.path / scratch).is_symlink():
            for leftover in (self.path / scratch).iterdir():
                if leftover.is_file() and not leftover.is_symlink():  # only plain files are ever written there
                    leftover.unlink()
            try:
                (self.path / scratch).rmdir()
            except OSError:
                pass
        self.scratch.mkdir()
        self.files = {rel for rel in kept if (self.path / rel).is_file()}
        self.started = True
        self._write_manifest()

    def _write_manifest(self) -> None:
        manifest = {"written_by": "mi-envmap", **({"command": self.command} if self.command else {}),
                    "temporaries": self.scratch.name, "files": sorted(self.files)}
        write_bytes_atomic(self.manifest, (json.dumps(manifest, indent=1) + "\n").encode("utf-8"))

    def claim(self, targets: Sequence[Path]) -> None:
        """Called by :func:`write_atomic` before ``targets`` are written: those inside the
        folder join the manifest (the first of them starts the run); InputError for one
        whose way from the folder passes through a symbolic link."""
        rels = []
        for target in targets:
            target = Path(os.path.abspath(target))
            if self.path in target.parents and target != self.manifest:
                link = _link_below(self.path, target)
                if link is not None:
                    raise InputError(f"{self.given}: {link.relative_to(self.path).as_posix()} is a symbolic "
                                     "link; mi-envmap never writes through one: remove it or choose another folder")
                rels.append(target.relative_to(self.path).as_posix())
        if not rels:
            return
        if not self.started:
            self._start()
        if not set(rels) <= self.files:
            self.files.update(rels)
            self._write_manifest()

    def release(self) -> None:
        """Let another run have the folder (once; leaving ``with folder:`` does it, and
        so does losing the last reference to a folder never entered)."""
        lock, self._lock = getattr(self, "_lock", None), None
        if lock is not None:
            lock.release(written=self.started)

    def __del__(self):
        try:
            self.release()
        except Exception:  # noqa: BLE001 - at interpreter exit; the kernel releases the lock then anyway
            pass

    def __enter__(self) -> "OutputFolder":
        _active_folders.append(self)
        return self

    def __exit__(self, *exc) -> None:
        _active_folders.remove(self)
        try:
            self.scratch.rmdir()  # empty: every write removed its temporaries
        except OSError:
            pass
        self.release()
