"""Checks made before anything starts, so bad input ends in one clear sentence and a non-zero
exit instead of a traceback or a server on the wrong port."""
from __future__ import annotations

import errno
import os
import socket
import tempfile
from pathlib import Path


class PreflightError(Exception):
    """A problem the user can fix; the message says how."""


def check_port_free(host: str, port: int, what: str = "the server") -> None:
    """Bind (host, port) the way an asyncio server does (SO_REUSEADDR), then let it go.  viser
    would silently move to the next port, so a taken port must be caught here."""
    if not 0 <= port <= 65535:
        raise PreflightError(f"port {port} is outside 0-65535")
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except socket.gaierror as exc:
        raise PreflightError(f"cannot resolve host {host!r} for {what}: {exc}") from None
    family, _, _, _, address = infos[0]
    with socket.socket(family, socket.SOCK_STREAM) as sock:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            sock.bind(address)
        except OSError as exc:
            if exc.errno == errno.EADDRINUSE:
                raise PreflightError(
                    f"port {port} on {host} is already in use, so {what} cannot start there. Stop the "
                    f"other program (`ss -ltnp | grep :{port}` shows it) or choose another port.") from None
            raise PreflightError(f"cannot listen on {host}:{port} for {what}: {exc.strerror or exc}") from None


def check_writable_file(path: Path, what: str) -> None:
    """The file can be created (or overwritten) at `path`: its folder exists or can be made, and
    a file can be written there."""
    path = Path(path)
    if path.is_dir():
        raise PreflightError(f"{what} path {path} is a folder; give a file name such as {path / 'serve.rrd'}")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise PreflightError(f"cannot create the folder {path.parent} for {what}: {exc.strerror or exc}") from None
    if path.exists() and not os.access(path, os.W_OK):
        raise PreflightError(f"{what} {path} exists and is not writable")
    try:
        with tempfile.NamedTemporaryFile(dir=path.parent, prefix=".write-test-"):
            pass
    except OSError as exc:
        raise PreflightError(f"cannot write {what} into {path.parent}: {exc.strerror or exc}") from None


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on right now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]
