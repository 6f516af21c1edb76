"""The program ``mi-envmap`` (and ``python -m mi_envmap``): the command line of
:mod:`mi_envmap.cli`, with Ctrl-C and SIGTERM handled from the program's first instant.

Importing the command line takes a while (Mitsuba, numpy, every command's module: a
second or more on a busy machine); a signal in that time would end the program with a
traceback. Until :func:`mi_envmap.cli.main` takes the signals over, they end it with the
command line's one line and status (130 interrupted, 143 terminated). Nothing has been
written yet at that point, so nothing needs removing.
"""

from __future__ import annotations

import os
import signal
import sys

#: The line and exit status of a signal that arrives while the program starts.
_STARTING = {signal.SIGINT: (b"mi-envmap: error: interrupted\n", 130),
             signal.SIGTERM: (b"mi-envmap: error: terminated\n", 143)}


def _stop_while_starting(signum, frame):
    line, status = _STARTING[signum]
    os.write(2, line)
    os._exit(status)


def main() -> None:
    """Run ``mi-envmap`` with ``sys.argv`` and exit with its status."""
    for signum in _STARTING:  # until the command line's own handlers replace these
        signal.signal(signum, _stop_while_starting)
    from .cli import main as cli_main
    status = cli_main()
    if status in [code for _, code in _STARTING.values()]:
        # stopped: end now, not after the kernels Dr.Jit has queued (its exit handler waits
        # for them: 16 s for one launched kernel here); the one line is out and every file
        # being written is already removed. multiprocessing's own exit handler still runs
        # (it ends the sweep's workers and frees their semaphores).
        if "multiprocessing.util" in sys.modules:
            sys.modules["multiprocessing.util"]._exit_function()
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(status)
    sys.exit(status)
