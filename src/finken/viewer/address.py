"""Where a live view may listen: checked on this thread before the server starts.

viser binds in a thread of its own: a port out of range kills that thread and an
address that is not this machine's makes it try a thousand ports in vain, and either
way the caller waits forever. Binding a test socket here first turns both into one
FinkenError naming ``--host``/``--port``; a port merely in use is left to viser, which
takes the next free one.
"""

from __future__ import annotations

import errno
import socket

from ..errors import FinkenError

__all__ = ["check_address"]


def check_address(host: str, port: int) -> None:
    """A FinkenError unless ``host`` is an address of this machine and ``port`` a port (0: any)."""
    if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
        raise FinkenError(f"--port {port!r} must be from 0 to 65535")
    if not isinstance(host, str) or not host:
        raise FinkenError(f"--host {host!r} must be an address or a host name")
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE)
    except (socket.gaierror, UnicodeError) as error:
        raise FinkenError(f"--host {host} is not a known address or host name ({error})") from None
    failures: list[OSError] = []
    for family, kind, proto, _name, address in infos:  # e.g. ::1 and 127.0.0.1 for localhost: one will do
        with socket.socket(family, kind, proto) as probe:
            probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                probe.bind(address)
            except OSError as error:
                if error.errno == errno.EADDRINUSE:
                    return  # viser takes the next free port
                failures.append(error)
            else:
                return
    if not failures:
        raise FinkenError(f"--host {host} has no address to listen on")
    error = failures[0]
    if error.errno == errno.EADDRNOTAVAIL:
        raise FinkenError(
            f"--host {host} is not an address of this machine, so the live view cannot listen there "
            "(127.0.0.1: this machine only; 0.0.0.0: every network)"
        )
    raise FinkenError(f"the live view cannot listen on --host {host} --port {port}: {error.strerror or error}")
