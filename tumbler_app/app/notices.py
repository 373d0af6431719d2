"""Telling every open tab that something happened, and keeping GUI callbacks from failing silently."""
from __future__ import annotations

import functools
import logging
import time

import viser

log = logging.getLogger(__name__)


class Notifier:
    """Pops a notification up in every connected tab.  Repeats of the same message within
    `quiet_s` are dropped, so a fault that recurs every step cannot flood the page."""

    def __init__(self, server: viser.ViserServer, quiet_s: float = 5.0):
        self.server = server
        self.quiet_s = quiet_s
        self._last_shown: dict[str, float] = {}

    def show(self, title: str, body: str, color: str = "blue", seconds: float | None = 6.0) -> None:
        key = f"{title}\n{body}"
        now = time.monotonic()
        if now - self._last_shown.get(key, -1e9) < self.quiet_s:
            return
        self._last_shown[key] = now
        for client in self.server.get_clients().values():
            try:
                client.add_notification(title, body, color=color, auto_close_seconds=seconds)
            except Exception:  # noqa: BLE001 - a tab that just closed must not break the others
                log.debug("notification to client %s failed", client.client_id, exc_info=True)

    def error(self, what: str, exc: BaseException) -> None:
        log.error("%s failed: %s", what, exc, exc_info=exc)
        self.show(f"{what} failed", f"{type(exc).__name__}: {exc}", color="red", seconds=10.0)


def guarded(notifier: Notifier, what: str):
    """Decorator for GUI callbacks: an exception is logged and shown, never raised into viser."""
    def wrap(callback):
        @functools.wraps(callback)
        def run(*args, **kwargs):
            try:
                return callback(*args, **kwargs)
            except Exception as exc:  # noqa: BLE001 - shown to the user instead
                notifier.error(what, exc)
        return run
    return wrap
