"""The .rrd file behind the Rerun recording, written by this process instead of by rerun's file sink.

rerun's FileSink only logs a failed write (a full disk, /dev/full) to its own log, and after one its
flush, set_sinks and disconnect can hang for good; a file deleted under it takes writes silently.
So rerun's sink writes into a pipe instead, and a thread here copies the pipe into the file: a
failure is caught and kept in `problem`, the pipe goes on draining (rerun never blocks), and the
recording's owner stops logging and says why.  The copier moves each flush on at once and keeps
no buffer of its own, so a SIGKILL loses little more than what was not flushed yet.  Linux only
(the sink opens the pipe through /proc/self/fd)."""
from __future__ import annotations

import fcntl
import logging
import os
import select
import termios
import threading
import time
from pathlib import Path

import rerun as rr

log = logging.getLogger(__name__)

PIPE_BYTES = 1 << 20        # room for a burst (the static geometry at start) while the copier waits for the GIL
READ_BYTES = 1 << 20
POLL_S = 0.2                 # the copier wakes at least this often to notice the end of the stream


def _pending_bytes(fd: int) -> int:
    return int.from_bytes(fcntl.ioctl(fd, termios.FIONREAD, b"\0\0\0\0"), "little", signed=True)


class RrdFile:
    """Opens `path` for writing (OSError if it cannot) and copies rerun's stream into it."""

    def __init__(self, path: Path | str):
        self.path = Path(path)
        self.bytes_written = 0
        self.problem: str | None = None       # why writing stopped, once it has
        self._file = open(self.path, "wb", buffering=0)
        self._read_fd, self._write_fd = os.pipe()
        try:
            fcntl.fcntl(self._write_fd, fcntl.F_SETPIPE_SZ, PIPE_BYTES)
        except (AttributeError, OSError):
            pass                               # the default pipe size only means more waiting
        os.set_blocking(self._read_fd, False)
        self._lock = threading.Lock()          # held while a read is being written out (see sync)
        self._done = threading.Event()
        self._thread = threading.Thread(target=self._copy, name="rrd-writer", daemon=True)
        self._thread.start()

    def sink(self) -> rr.FileSink:
        """A FileSink on this process's end of the pipe; call `attached` once set_sinks returned."""
        # no footer: rerun keeps every chunk's index entry in memory until it writes the footer at
        # the end, which grew the server by MBs a minute (docs/decisions.md, "No .rrd footer")
        return rr.FileSink(f"/proc/self/fd/{self._write_fd}", write_footer=False)

    def attached(self) -> None:
        """rerun has opened the pipe itself; this end must close, or the copier never sees its end."""
        if self._write_fd is not None:
            os.close(self._write_fd)
            self._write_fd = None

    def sync(self, timeout_s: float = 5.0) -> bool:
        """Wait until everything rerun has put into the pipe is in the file (or dropped after a failure)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            with self._lock:
                if self._done.is_set() or _pending_bytes(self._read_fd) == 0:
                    return True
            time.sleep(0.005)
        return False

    def close(self, timeout_s: float = 5.0) -> None:
        """After rerun has let go of the pipe (disconnect): let the copier finish, close the file."""
        self.attached()
        self._done.wait(timeout_s)

    def _copy(self) -> None:
        while not self._done.is_set():
            select.select([self._read_fd], [], [], POLL_S)
            with self._lock:
                try:
                    data = os.read(self._read_fd, READ_BYTES)
                except BlockingIOError:
                    continue
                if data:
                    self._write(data)
                    continue
                # rerun closed its end: the recording is complete
                self._done.set()
                os.close(self._read_fd)
                self._close_file()

    def _write(self, data: bytes) -> None:
        if self._file is None:
            return                             # failed before: drain, so rerun's writer never blocks
        try:
            view = memoryview(data)
            while view:
                view = view[self._file.write(view):]
            self.bytes_written += len(data)
            gone = os.fstat(self._file.fileno()).st_nlink == 0
        except OSError as exc:
            self._fail(f"writing {self.path} failed: {exc.strerror or exc}")
            return
        if gone:
            self._fail(f"{self.path} was deleted, or its folder removed, while recording")

    def _fail(self, problem: str) -> None:
        self.problem = problem
        log.error("Rerun recording: %s", problem)
        self._close_file()

    def _close_file(self) -> None:
        f, self._file = self._file, None
        if f is not None:
            try:
                f.close()
            except OSError:
                pass                           # already failing; the problem is recorded
