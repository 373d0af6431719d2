"""Requests from the browser to the simulation.

viser runs GUI callbacks on its own thread pool, while MjData belongs to the loop thread.  So a
callback never touches the simulation: it posts a request here, and the loop runs the pending
requests between two control steps.  A request that raises is reported, never propagated, so no
button can stop the loop."""
from __future__ import annotations

import logging
import queue
from typing import Callable

log = logging.getLogger(__name__)


class Inbox:
    def __init__(self):
        self._pending: queue.SimpleQueue = queue.SimpleQueue()

    def post(self, label: str, request: Callable[[], None]) -> None:
        self._pending.put((label, request))

    def run_pending(self, on_error: Callable[[str, BaseException], None]) -> int:
        """Run every request posted so far, in order; returns how many ran."""
        count = 0
        while True:
            try:
                label, request = self._pending.get_nowait()
            except queue.Empty:
                return count
            count += 1
            try:
                request()
            except Exception as exc:  # noqa: BLE001 - reported to the UI, the loop goes on
                log.exception("request %r failed", label)
                on_error(label, exc)
