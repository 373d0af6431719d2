"""Two tabs on one server, in headless Chromium: both see the same robot and either drives it;
one tab closed as its push lands, and the other reloaded, leave the server serving and the
remaining tab working.  A lasting problem (here the .rrd on /dev/full, which stopped Rerun
logging before any tab opened) is shown to every tab that opens, reloaded ones too."""
import logging

import pytest

from conftest import RunningApp, hold_pose_checkpoints, wait_until
from test_browser_app import PAGE_TIMEOUT_S, open_tab
from tumbler_app.app.app import TumblerApp
from tumbler_app.app.rerun_log import RerunLogger

pytestmark = pytest.mark.browser
SMALL = (900, 640)            # software WebGL for two tabs is costly on a small machine


def pushes(app) -> list:
    return [e for e in list(app.events) if e.kind == "push"]


def push_from(page, app, arrow: str):
    """Click a push button in `page`; the push event the simulation got from it."""
    before = len(pushes(app))
    page.get_by_role("button", name=arrow, exact=True).click()
    return wait_until(lambda: pushes(app)[before:] and pushes(app)[before], PAGE_TIMEOUT_S, f"the {arrow} push",
                      interval=0.02)


def shows(page, event) -> None:
    """The tab's event log lists this very event (its time and text)."""
    page.get_by_text(f"{event.sim_time:.2f} s · {event.text}").first.wait_for(
        state="attached", timeout=PAGE_TIMEOUT_S * 1000)


def test_two_tabs_share_the_robot_and_survive_a_close_and_a_reload(chromium, port, tmp_path, caplog):
    caplog.set_level(logging.WARNING)
    app = TumblerApp(hold_pose_checkpoints(tmp_path), "hind", "plane", port=port,
                     rerun=RerunLogger("file", "/dev/full"))
    loop = RunningApp(app)
    with loop:
        wait_until(lambda: app.rerun.stopped, 30, "Rerun logging to stop")
        a, b = open_tab(chromium, app.url, SMALL), open_tab(chromium, app.url, SMALL)
        wait_until(lambda: len(app.server.get_clients()) == 2, 30, "both tabs to connect")
        for page in (a, b):
            page.get_by_text("Rerun logging stopped").first.wait_for(timeout=PAGE_TIMEOUT_S * 1000)

        for page, arrow in ((a, "↑"), (b, "↓")):          # either tab drives; both see it
            push = push_from(page, app, arrow)
            shows(a, push)
            shows(b, push)

        # a closes as its push lands: the arrow and the event log go out to a vanishing tab
        push = push_from(a, app, "←")
        a.close()
        wait_until(lambda: len(app.server.get_clients()) == 1, 30, "the closed tab to leave")
        shows(b, push)
        shows(b, push_from(b, app, "→"))

        b.reload(wait_until="domcontentloaded", timeout=PAGE_TIMEOUT_S * 1000)
        b.get_by_role("button", name="Reset robot").wait_for(state="attached", timeout=PAGE_TIMEOUT_S * 1000)
        wait_until(lambda: len(app.server.get_clients()) == 1, 30, "the reloaded tab alone")
        b.get_by_text("Rerun logging stopped").first.wait_for(timeout=PAGE_TIMEOUT_S * 1000)
        shows(b, push_from(b, app, "↑"))

        step = app.last_report.step
        wait_until(lambda: app.last_report.step > step + 10, 30, "the loop to step on")
        assert loop.thread.is_alive() and not b.errors, b.errors
    assert not [t for t, _ in app.notifier.shown if t.endswith("failed")], app.notifier.shown
    errors = [r.getMessage() for r in caplog.records if r.levelno >= logging.ERROR and "Rerun" not in r.getMessage()]
    assert not errors, errors
