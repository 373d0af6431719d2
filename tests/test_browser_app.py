"""The UI as a user drives it: headless Chromium opens the served page, drags the forward-speed
slider, presses a key and clicks a push button; the simulation must see all three.  A second tab
must show the same values.  The page is photographed on the way (static/ui.png when
TUMBLER_UPDATE_SCREENSHOT=1, else a temp file)."""
import os
from pathlib import Path

import numpy as np
import pytest

from conftest import wait_until

pytestmark = pytest.mark.browser
PAGE_TIMEOUT_S = 120      # the page and its first scene may be slow on a busy CPU
SCREENSHOT = Path(__file__).resolve().parents[1] / "static" / "ui.png"


def open_tab(browser, url, size=(1280, 800)):
    page = browser.new_page(viewport={"width": size[0], "height": size[1]})
    page.errors = []
    page.on("pageerror", lambda e: page.errors.append(str(e)))
    page.goto(url, wait_until="domcontentloaded", timeout=PAGE_TIMEOUT_S * 1000)
    # attached, not visible: a narrow window folds the panels away
    page.get_by_role("button", name="Reset robot").wait_for(state="attached", timeout=PAGE_TIMEOUT_S * 1000)
    return page


def slider_row(page, label: str):
    """A viser slider's row: its label, the Mantine slider and the number field beside it."""
    return page.locator("label", has_text=label).first.locator(
        "xpath=ancestor::div[contains(@class, 'mantine-Flex-root')][1]")


def number_box(page, label: str):
    return slider_row(page, label).locator("input.mantine-NumberInput-input")


def drag_slider(page, label: str, fraction: float) -> None:
    """Drag a slider's thumb by `fraction` of its track, as a mouse user would."""
    row = slider_row(page, label)
    track = row.locator(".mantine-Slider-track").bounding_box()
    box = row.get_by_role("slider").bounding_box()
    x, y = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    page.mouse.move(x, y)
    page.mouse.down()
    page.mouse.move(x + fraction * track["width"], y, steps=8)
    page.mouse.up()


def test_slider_key_and_push_reach_the_simulation(running_app, chromium, tmp_path):
    app = running_app
    page = open_tab(chromium, app.url)
    other = open_tab(chromium, app.url, size=(1024, 640))   # smaller: software WebGL is costly
    wait_until(lambda: len(app.server.get_clients()) >= 2, 30, "both tabs to connect")

    # 1. the forward-speed slider: the command must reach the controller's observation
    drag_slider(page, "Forward vx (m/s)", 0.2)
    vx = wait_until(lambda: app.last_report and app.last_report.controller_command[0] > 0.1 and
                    app.last_report.controller_command[0], PAGE_TIMEOUT_S, "the slider's command in the controller")
    assert vx <= 0.8 + 1e-6
    # the other tab shows the same value
    wait_until(lambda: abs(float(number_box(other, "Forward vx (m/s)").input_value() or 0) - app.panel.vx.value) < 1e-6
               and app.panel.vx.value > 0.1, 30, "the second tab to show the new slider value")
    # dragged to the end, the slider stops at the hind policy's trained 0.8 m/s; on quad it reaches 1
    drag_slider(page, "Forward vx (m/s)", 1.5)
    wait_until(lambda: app.panel.vx.value > 0.75, 30, "the slider at its end")
    assert app.panel.vx.value <= 0.8 + 1e-9
    wait_until(lambda: app.last_report.controller_command[0] > 0.75, 30, "the end value in the controller")
    assert app.last_report.controller_command[0] <= 0.8 + 1e-6
    page.get_by_role("button", name="Quad (4 legs)").click()
    wait_until(lambda: app.panel.vx.max == 1.0, 30, "the quad range")
    drag_slider(page, "Forward vx (m/s)", 1.0)
    wait_until(lambda: app.last_report.mode == "quad" and app.last_report.controller_command[0] > 0.95, 30,
               "the quad range in the controller")
    page.get_by_role("button", name="Hind legs").click()
    wait_until(lambda: app.panel.vx.max == 0.8 and app.panel.vx.value <= 0.8, 30, "back to the hind range")
    number_box(page, "Forward vx (m/s)").fill("5")
    number_box(page, "Forward vx (m/s)").press("Enter")
    page.get_by_text("outside the hind policy's trained range").first.wait_for(timeout=30_000)
    assert app.panel.vx.value <= 0.8
    page.get_by_role("button", name="Stop (zero command)").click()
    wait_until(lambda: app.panel.vx.value == 0.0, 30, "stop")

    # 2. the keyboard: W adds 0.1 m/s forward
    page.mouse.click(640, 600)              # focus the 3D view, not a slider
    before = app.panel.vx.value
    page.keyboard.press("w")
    wait_until(lambda: abs(app.panel.vx.value - min(0.8, before + 0.1)) < 1e-6, 30, "the W key")

    # 3. a push: the body's velocity (read from MjData before and after) jumps by the kick
    page.get_by_role("button", name="↑", exact=True).click()
    push = wait_until(lambda: next((e for e in list(app.events) if e.kind == "push" and e.data.get("via") != "click"),
                                   None), PAGE_TIMEOUT_S,
                      "the push to reach the simulation")
    kick = np.subtract(push.data["velocity_after"], push.data["velocity_before"])
    assert np.linalg.norm(kick) == pytest.approx(1.0, abs=1e-6)      # default strength 1 m/s
    wait_until(lambda: app.last_report.step > push.step, 30, "a control step after the push")
    page.get_by_text("push 1.0 m/s").first.wait_for(timeout=30_000)   # and the event log says so

    assert not page.errors and not other.errors, page.errors + other.errors
    # the page, as a user sees it (one tab: software WebGL for two starves the simulation)
    other.close()
    page.get_by_role("tab", name="Velocity").click()
    page.wait_for_timeout(4000)
    for close in page.locator(".mantine-Notification-closeButton").all():
        close.click()
    shot = SCREENSHOT if os.environ.get("TUMBLER_UPDATE_SCREENSHOT") == "1" else tmp_path / "ui.png"
    page.screenshot(path=str(shot))
    assert shot.stat().st_size > 10_000
