"""Telling every open tab that something happened, and keeping GUI callbacks from failing silently."""
from __future__ import annotations

import collections
import functools
import logging
import time

import viser

log = logging.getLogger(__name__)


class Notifier:
    """Pops a notification up in every connected tab.  Repeats of the same message within
    `quiet_s` are dropped, so a fault that recurs every step cannot flood the page.  A sticky one
    (a lasting state, such as Rerun logging having stopped) is shown to tabs opened later too."""

    def __init__(self, server: viser.ViserServer, quiet_s: float = 5.0):
        self.server = server
        self.quiet_s = quiet_s
        self._last_shown: dict[str, float] = {}
        self.shown: collections.deque = collections.deque(maxlen=200)   # (title, body) as sent, newest last
        self._sticky: list[tuple[str, str, str]] = []
        server.on_client_connect(self._greet)

    def show(self, title: str, body: str, color: str = "blue", seconds: float | None = 6.0,
             sticky: bool = False) -> None:
        key = f"{title}\n{body}"
        now = time.monotonic()
        if now - self._last_shown.get(key, -1e9) < self.quiet_s:
            return
        self._last_shown[key] = now
        self.shown.append((title, body))
        if sticky:
            self._sticky.append((title, body, color))
        for client in list(self.server.get_clients().values()):
            self._send(client, title, body, color, seconds)

    def _greet(self, client) -> None:
        for title, body, color in list(self._sticky):
            self._send(client, title, body, color, None)

    @staticmethod
    def _send(client, title: str, body: str, color: str, seconds: float | None) -> None:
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
