"""What every command of ``mi-envmap`` shares: the parser, the option types and options
that behave the same wherever they appear (``--out DIR`` with ``--force``, ``-D
NAME=VALUE``), the progress display on stderr, and how an error that ends a command
becomes its one line and exit status.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
import warnings
from contextlib import contextmanager, nullcontext

from ..errors import InputWarning, MiEnvmapError

PROG = "mi-envmap"
#: Exit status of every user mistake and every MiEnvmapError.
EXIT_USAGE = 2
#: Exit status of an unexpected failure (a bug).
EXIT_INTERNAL = 1
#: Exit status after Ctrl-C (128 + SIGINT, as shells report it); after SIGTERM, 143.
EXIT_INTERRUPTED = 130
#: The signals that end a command as Ctrl-C does (cleaning up first), and their words.
STOP_SIGNALS = {signal.SIGINT: "interrupted", signal.SIGTERM: "terminated"}
#: Seconds a command has, after Ctrl-C, to stop by itself (Python sees the interrupt only
#: between two of its own instructions: not inside a Dr.Jit kernel that runs for minutes).
INTERRUPT_GRACE = 2.0
#: Seconds after which a Ctrl-C that a finalizer swallowed is delivered again.
REDELIVERY_DELAY = 0.01


class UsageError(Exception):
    """An argparse mistake (reported as one line, status 2)."""


class Parser(argparse.ArgumentParser):
    """An ArgumentParser whose mistakes raise UsageError instead of printing usage."""

    def error(self, message):
        raise UsageError(f"{message} (see '{self.prog} --help')")


# ------------------------------------------------------------- option types
def positive_int(text: str) -> int:
    """argparse type: a whole number >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def positive_float(text: str) -> float:
    """argparse type: a finite number > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text}")
    return value


def point(text: str) -> list[float]:
    """argparse type: ``X,Y,Z``, three numbers."""
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = []
    if len(values) != 3:
        raise argparse.ArgumentTypeError(f"expected X,Y,Z (three numbers), got {text!r}")
    return values


def define(text: str) -> tuple[str, str]:
    """argparse type: ``NAME=VALUE``, a ``$NAME`` parameter of a scene file."""
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {text!r}")
    return key, value


def param_names() -> list[str]:
    """The parameterizations' names, in registry order (the choices of every --to, --params)."""
    from ..param import PARAMETERIZATIONS

    return list(PARAMETERIZATIONS)


# ------------------------------------------------------------ shared options
def add_defines(parser: argparse.ArgumentParser) -> None:
    """``-D/--define NAME=VALUE`` (repeatable) -> ``args.defines``, a list of (name, value)."""
    parser.add_argument("-D", "--define", dest="defines", type=define, action="append", default=[],
                        metavar="NAME=VALUE", help="a $NAME parameter of the scene (repeatable)")


def add_output_folder(parser: argparse.ArgumentParser, help: str, required: bool = True,
                      default: str | None = None) -> None:
    """``--out DIR`` (an output folder with a run manifest, see io.OutputFolder) and
    ``--force``, the same in every command that writes a folder."""
    parser.add_argument("--out", required=required, default=default, metavar="DIR",
                        help=f"{help} (must be empty unless --force)")
    parser.add_argument("--force", action="store_true", help="replace the files of an earlier run in DIR "
                        "(and nothing else: a folder that holds other files is refused)")


def add_cached_folder(parser: argparse.ArgumentParser, command: str, required: bool = True,
                      default: str | None = None) -> None:
    """``--out DIR`` and ``--force`` of a command whose folder is its cache (a sweep's, a
    fit's): the output folder rules of every command, with a rerun into an earlier run's
    folder of the same command resuming."""
    parser.add_argument("--out", required=required, default=default, metavar="DIR",
                        help=f"output folder: empty, or an earlier {command}'s, which is resumed (its "
                             "complete cells kept)" + (f" (default {default})" if default else ""))
    parser.add_argument("--force", action="store_true", help="start over: remove every file of an "
                        "earlier run in DIR, cells included (a folder that holds other files is refused)")


def add_workers(parser: argparse.ArgumentParser, default_jobs: int, what: str) -> None:
    """``--jobs N`` and ``--scheduler ADDRESS``: where the units of work (``what``) run, the
    same in every command that runs them in parallel (:mod:`mi_envmap.jobs`)."""
    from ..jobs.cluster import SCHEDULER_TIMEOUT

    parser.add_argument("--jobs", type=positive_int, default=default_jobs, metavar="N",
                        help=f"{what} at a time, each in a local worker process (default {default_jobs}"
                        + (": in this process)" if default_jobs == 1 else ")"))
    parser.add_argument("--scheduler", metavar="ADDRESS", help=f"run the {what} on the Dask cluster of this "
                        "scheduler (e.g. tcp://127.0.0.1:8786); given up on if it does not answer as one "
                        f"within {SCHEDULER_TIMEOUT:g} s, or is lost for as long mid-run")


def add_replace_file(parser: argparse.ArgumentParser) -> None:
    """``--force`` of a command that writes one file (see io.check_replaceable), the same
    in each of them."""
    parser.add_argument("--force", action="store_true", help="replace the output file even if mi-envmap "
                        "did not write it (without: only an earlier output of mi-envmap is replaced; never "
                        "an input of the command)")


# ----------------------------------------------------------------- printing
def stderr_console():
    """A rich console on stderr (progress and spinners; stdout keeps the results)."""
    from rich.console import Console

    return Console(stderr=True)


@contextmanager
def status(text: str):
    """A spinner on stderr while a long step runs (only on a terminal)."""
    console = stderr_console()
    with (console.status(text) if console.is_terminal else nullcontext()):
        yield


def progress_bar():
    """A progress bar on stderr for a command's renders (quiet off a terminal)."""
    from rich.progress import Progress

    console = stderr_console()
    return Progress(console=console, transient=True, disable=not console.is_terminal)


# ----------------------------------------------------------------- errors
def _chain(e: BaseException, contexts: bool = False):
    """``e`` and the exceptions it was raised from, outermost first: ``__cause__`` (how
    Dr.Jit and our loaders wrap an error) and, with ``contexts``, ``__context__`` too
    (what was being handled when ``e`` was raised: a bug in an ``except`` block is no
    user's mistake, but Ctrl-C that broke the handling still counts)."""
    seen = set()
    while e is not None and id(e) not in seen:
        yield e
        seen.add(id(e))
        e = e.__cause__ or (e.__context__ if contexts else None)


def _one_line(text: str) -> str:
    """A message on one line; a Python traceback quoted inside it (Mitsuba's parser quotes
    one for a plugin that failed) is cut off."""
    text = text.split("Traceback (most recent call last)")[0].strip().rstrip(":").strip()
    return " ".join(text.split())


def _message(e: BaseException) -> str:
    if isinstance(e, OSError) and e.strerror:
        return f"{e.filename}: {e.strerror}" if e.filename else e.strerror
    if isinstance(e, (MiEnvmapError, UsageError)):
        return _one_line(str(e))
    lines = str(e).strip().splitlines()
    return f"{type(e).__name__}: {lines[0] if lines else ''}"


@contextmanager
def warnings_as_lines():
    """While the block runs, each :class:`~mi_envmap.errors.InputWarning` prints as one
    line ``mi-envmap: warning: MESSAGE`` on stderr (no source line); other warnings as
    Python prints them."""
    with warnings.catch_warnings():
        python_shows = warnings.showwarning

        def show(message, category, filename, lineno, file=None, line=None):
            if issubclass(category, InputWarning):
                print(f"{PROG}: warning: {' '.join(str(message).split())}", file=sys.stderr)
            else:
                python_shows(message, category, filename, lineno, file, line)

        warnings.showwarning = show
        yield


def fail(message: str, status: int) -> int:
    """Print ``mi-envmap: error: MESSAGE`` (one line) on stderr; returns ``status``."""
    print(f"{PROG}: error: {' '.join(message.split())}", file=sys.stderr)
    return status


def signal_status(signum: int) -> tuple[int, str]:
    """Exit status (128 + the signal's number, as shells report it) and message of a
    command ended by one of :data:`STOP_SIGNALS`."""
    return 128 + signum, STOP_SIGNALS[signum]


def status_of(e: BaseException, signum: int | None) -> tuple[int, str]:
    """Exit status and message of an exception that ended a command; ``signum`` the
    signal (of :data:`STOP_SIGNALS`) that came while it ran, if any.

    A signal wins over whatever it broke (Dr.Jit and Mitsuba may wrap the KeyboardInterrupt
    raised in a plugin, or lose it for a RuntimeError); then the outermost error of ours
    (the one that names the user's file or setting); then a file-system error; anything
    else is a bug."""
    if signum is not None:
        return signal_status(signum)
    if any(isinstance(x, KeyboardInterrupt) for x in _chain(e, contexts=True)):
        return EXIT_INTERRUPTED, "interrupted"
    for x in _chain(e):
        if isinstance(x, (MiEnvmapError, UsageError)):
            return EXIT_USAGE, _message(x)
    for x in _chain(e):
        if isinstance(x, OSError):
            return EXIT_USAGE, _message(x)
    innermost = list(_chain(e))[-1]  # past Dr.Jit's "error in a custom operation (see above)"
    return EXIT_INTERNAL, f"internal error: {_message(innermost)} (MI_ENVMAP_TRACEBACK=1 shows where)"


class Stops:
    """What :func:`interrupt_flag` noted while a command ran: the numbers of the stop
    signals that came (true once one came), and whether the command's one last line has
    been printed (by the main thread or by the watcher: only the first of them prints)."""

    def __init__(self):
        self.signals: list[int] = []
        self._lock = threading.Lock()
        self._said = False

    def __bool__(self) -> bool:
        return bool(self.signals)

    def last_line(self, message: str, status: int) -> int:
        """:func:`fail`, unless a last line was printed already; returns ``status``."""
        with self._lock:
            if not self._said:
                self._said = True
                fail(message, status)
        return status


def report_error(e: BaseException, stops: Stops) -> int:
    """The one line of an exception that ended a command (the traceback first with
    ``MI_ENVMAP_TRACEBACK=1``); returns the exit status."""
    code, message = status_of(e, stops.signals[0] if stops.signals else None)
    if os.environ.get("MI_ENVMAP_TRACEBACK"):
        import traceback
        traceback.print_exception(e)
    return stops.last_line(message, code)


def _watch(wake_read: int, ended: threading.Event, stops: Stops) -> None:
    """The watcher of :func:`interrupt_flag`: woken by a signal (its number arrives on
    ``wake_read``), it ends the process unless the command ends within the grace."""
    try:
        woken = os.read(wake_read, 1)
        if not woken or ended.wait(INTERRUPT_GRACE):
            return
    except OSError:
        return
    finally:
        os.close(wake_read)
    from ..io import discard_partial_files
    discard_partial_files()
    code, message = signal_status(woken[0] if woken[0] in STOP_SIGNALS else signal.SIGINT)
    stops.last_line(message, code)
    sys.stderr.flush()
    os._exit(code)


@contextmanager
def interrupt_flag(stop_stuck: bool):
    """Note Ctrl-C (SIGINT) or SIGTERM while a command runs, and raise KeyboardInterrupt
    as Python does for Ctrl-C (so that every write cleans up after itself, and none puts
    a file in place after it: :func:`mi_envmap.io.atomic.stop_writes`); yields the
    :class:`Stops` of the command.

    With ``stop_stuck`` (the program itself, not a caller of ``main``), a watcher
    thread also hears the signal at once (through ``signal.set_wakeup_fd``, which works
    while the main thread is inside C++ with the GIL released); if the command has not
    ended :data:`INTERRUPT_GRACE` seconds later, it removes the temporary files being
    written, prints the one line and ends the process with status 130 (143 after
    SIGTERM). Outside the main thread (where signals cannot be caught) nothing changes."""
    import _thread

    from ..io.atomic import stop_writes

    seen = Stops()
    if threading.current_thread() is not threading.main_thread():
        yield seen
        return

    def on_interrupt(signum, frame):
        seen.signals.append(signum)
        stop_writes()
        raise KeyboardInterrupt

    previous_hook = sys.unraisablehook

    def on_unraisable(report):
        # a KeyboardInterrupt raised inside a finalizer (matplotlib freeing a figure) is
        # swallowed and printed by Python: deliver it again, silently, once the main
        # thread has left the finalizer
        if isinstance(report.exc_value, KeyboardInterrupt):
            threading.Timer(REDELIVERY_DELAY, _thread.interrupt_main).start()
        else:
            previous_hook(report)

    previous = {signum: signal.signal(signum, on_interrupt) for signum in STOP_SIGNALS}
    sys.unraisablehook = on_unraisable
    ended = threading.Event()
    wake_read = wake_write = None
    if stop_stuck:
        wake_read, wake_write = os.pipe()
        os.set_blocking(wake_write, False)
        signal.set_wakeup_fd(wake_write)

        threading.Thread(target=_watch, args=(wake_read, ended, seen), name="mi-envmap interrupt",
                         daemon=True).start()
    try:
        yield seen
    finally:
        if stop_stuck:
            signal.set_wakeup_fd(-1)  # before the watcher may close its end of the pipe
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        stop_writes(False)
        sys.unraisablehook = previous_hook
        ended.set()
        if stop_stuck:
            os.close(wake_write)  # the watcher's read returns empty and it ends
