"""Units of work (a sweep's cells, a fit's) on a Dask cluster (``--scheduler ADDRESS``), given up on within
:data:`SCHEDULER_TIMEOUT` seconds whatever the address turns out to be.

Dask's own client does not bound every wait: its connection handshake reads without a
timeout (a port that accepts and never answers hung it for as long as the peer kept
the connection), an answer that is not Dask's protocol is read as a frame length
(``MemoryError`` for 3.07 EiB), and a scheduler lost mid-sweep ends in its logged
tracebacks. So :func:`connect` first resolves the name and shakes hands itself, in a
thread of its own under one deadline, and only then makes the client; and while a
client lives Dask's log is quiet, its failures reported as one line of ours.
"""

from __future__ import annotations

import logging
import socket
import threading
from concurrent.futures import CancelledError
from contextlib import contextmanager

from ..errors import InputError, MiEnvmapError

__all__ = ["SCHEDULER_TIMEOUT", "check_address", "connect", "client_of", "run_on_cluster"]

#: Seconds within which a Dask scheduler must answer (the name resolved, the handshake
#: done), and within which the client gives up on a scheduler lost mid-sweep.
SCHEDULER_TIMEOUT = 5.0


def check_address(address: str) -> tuple[str, int] | None:
    """The host and port of a TCP or TLS scheduler address (None for Dask's other
    transports); InputError for an address Dask cannot read."""
    from distributed.comm.addressing import parse_address, parse_host_port
    from distributed.comm.registry import backends

    try:
        scheme, location = parse_address(address)
        if scheme not in backends:
            raise ValueError(f"unknown scheme {scheme!r}; Dask knows {', '.join(sorted(backends))}")
        if scheme not in ("tcp", "tls"):
            return None
        host, port = parse_host_port(location)
    except ValueError as e:
        raise InputError(f"--scheduler {address}: not a scheduler address ({e})") from None
    if not 1 <= int(port) <= 65535:
        raise InputError(f"--scheduler {address}: not a scheduler address (port {port} is not in 1 .. 65535)")
    return host, int(port)


def _handshake(address: str, host_port) -> None:
    """Resolve the scheduler's name and exchange Dask's handshake with it (raises what
    went wrong)."""
    import asyncio

    from distributed.comm import connect as dask_connect

    if host_port is not None:
        try:
            socket.getaddrinfo(*host_port, type=socket.SOCK_STREAM)
        except socket.gaierror as e:
            raise InputError(f"--scheduler {address}: the name {host_port[0]!r} does not resolve "
                             f"({e.strerror})") from None

    async def shake():
        comm = await asyncio.wait_for(dask_connect(address, timeout=SCHEDULER_TIMEOUT), SCHEDULER_TIMEOUT)
        await comm.close()

    asyncio.run(shake())


def _probe(address: str) -> None:
    """:func:`_handshake` in a daemon thread, waited for :data:`SCHEDULER_TIMEOUT` seconds
    and a little: a name lookup or a peer that never answers cannot hold the sweep."""
    host_port = check_address(address)
    failure: list[BaseException] = []

    def attempt():
        try:
            _handshake(address, host_port)
        except BaseException as e:  # noqa: BLE001 - handed to the caller's thread
            failure.append(e)

    thread = threading.Thread(target=attempt, name="mi-envmap scheduler probe", daemon=True)
    thread.start()
    thread.join(SCHEDULER_TIMEOUT + 1.0)
    if thread.is_alive():
        raise InputError(f"--scheduler {address}: no Dask scheduler answered within {SCHEDULER_TIMEOUT:g} s")
    if failure:
        e = failure[0]
        if isinstance(e, InputError):
            raise e
        if isinstance(e, (OSError, TimeoutError)):
            reason = str(e).splitlines()[0] if str(e) else type(e).__name__
            raise InputError(f"--scheduler {address}: no Dask scheduler answered within "
                             f"{SCHEDULER_TIMEOUT:g} s ({reason})") from None
        raise InputError(f"--scheduler {address}: what answered there is not a Dask scheduler "
                         f"({type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''})") from None


def connect(address: str):
    """A Dask client of the scheduler at ``address``; InputError (one line) within about
    :data:`SCHEDULER_TIMEOUT` seconds if the address is malformed, its name does not
    resolve, nothing answers, or what answers is not a Dask scheduler."""
    from distributed import Client

    _probe(address)
    try:
        return Client(address, timeout=SCHEDULER_TIMEOUT, set_as_default=False)
    except (OSError, TimeoutError, ValueError, TypeError) as e:
        raise InputError(f"--scheduler {address}: no Dask scheduler answered within "
                         f"{SCHEDULER_TIMEOUT:g} s ({type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''})") from None


@contextmanager
def client_of(address: str | None):
    """A Dask client of ``address`` while the block runs (None without an address), with
    Dask's own log quiet: its retries and tracebacks are said by our one line."""
    if address is None:
        yield None
        return
    import distributed  # noqa: F401 - its loggers exist once it is imported

    # distributed's loggers carry levels of their own (its config sets them)
    logs = [logging.getLogger(name) for name in ["distributed", *logging.root.manager.loggerDict]
            if name.split(".")[0] == "distributed"]
    levels = [log.level for log in logs]
    for log in logs:
        log.setLevel(logging.CRITICAL + 1)
    try:
        client = connect(address)
        try:
            yield client
        finally:
            client.close()
    finally:
        for log, level in zip(logs, levels):
            log.setLevel(level)


def run_on_cluster(cells, client, address: str, run_cell):
    """``run_cell`` of each cell as tasks of the client's cluster, outputs as they finish;
    a scheduler lost on the way (the client gives up reconnecting after
    :data:`SCHEDULER_TIMEOUT` seconds) is one MiEnvmapError naming it."""
    from distributed import as_completed
    from distributed.comm import CommClosedError

    futures = [client.submit(run_cell, cell, pure=False) for cell in cells]
    try:
        for future in as_completed(futures, loop=client.loop):
            yield future.result()
    except (CancelledError, CommClosedError) as e:
        raise MiEnvmapError(f"--scheduler {address}: the scheduler was lost in the middle of "
                            f"the sweep ({type(e).__name__}); the cells completed so far are kept: run the "
                            "sweep again to resume") from None
    except BaseException:
        client.cancel(futures)
        raise
