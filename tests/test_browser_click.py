"""Click to push, as a user does it: headless Chromium opens the page, clicks the ground (nothing
happens) and then the robot's trunk where the browser draws it (a push lands on the robot, in the
event log and on the page).  The trunk's pixel is projected with the tab's own camera, which the
browser reports to the server."""
import time

import numpy as np
import pytest

from conftest import wait_until
from test_browser_app import PAGE_TIMEOUT_S, open_tab

pytestmark = pytest.mark.browser


def _rotation(wxyz) -> np.ndarray:
    w, x, y, z = wxyz
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def pixel_of(camera, point, box) -> tuple[float, float]:
    """Where a viser-world point appears in the canvas `box` (page pixels).  viser's camera
    frame is OpenCV's: +z looks forward, +x right, +y down; fov is vertical."""
    p = _rotation(camera.wxyz).T @ (np.asarray(point, float) - np.asarray(camera.position, float))
    assert p[2] > 0, "the point is behind the camera"
    half = np.tan(camera.fov / 2)
    u = 0.5 + p[0] / p[2] / (2 * half * camera.aspect)
    v = 0.5 + p[1] / p[2] / (2 * half)
    return box["x"] + u * box["width"], box["y"] + v * box["height"]


def three_canvas_box(page):
    """The 3D view's canvas: the largest one on the page (the plots draw on small canvases)."""
    boxes = [c.bounding_box() for c in page.locator("canvas").all()]
    boxes = [b for b in boxes if b]
    return max(boxes, key=lambda b: b["width"] * b["height"])


def test_clicking_the_robot_pushes_it_and_clicking_the_ground_does_not(running_app, chromium):
    app = running_app
    page = open_tab(chromium, app.url)
    client = wait_until(lambda: next(iter(app.server.get_clients().values()), None), 30, "the tab to connect")
    wait_until(lambda: client.camera.update_timestamp > 0 and app.frame_rate.rate() > 0, PAGE_TIMEOUT_S,
               "the tab's camera and the first frames")
    time.sleep(2.0)                               # past the camera's settling time (scene.CAMERA_SETTLE_S)
    box = three_canvas_box(page)
    assert box["width"] > 600 and box["height"] > 400
    pushes = lambda: [e for e in list(app.events) if e.kind == "push"]   # noqa: E731

    # 1. the ground, well in front of the robot: no push
    trunk = app.sim.data.xpos[app.sim.trunk_id] + app.scene.world_shift   # as drawn
    ground = np.array([trunk[0] + 0.5, trunk[1] - 0.7, app.scene.world_shift[2]])   # towards the camera
    x, y = pixel_of(client.camera, ground, box)
    page.mouse.click(x, y)
    time.sleep(1.5)
    assert not pushes()

    # 2. the trunk: a push on the robot, towards the far side from the camera
    trunk = app.sim.data.xpos[app.sim.trunk_id] + app.scene.world_shift   # as drawn
    x, y = pixel_of(client.camera, trunk, box)
    page.mouse.click(x, y)
    push = wait_until(lambda: next(iter(pushes()), None), 30, "the click's push")
    assert push.data["via"] == "click" and push.data["magnitude"] == pytest.approx(1.0)   # the slider's default
    robot_bodies = {app.sim.model.body(b).name for b in range(1, app.sim.model.nbody)}
    assert push.data["body"] in robot_bodies
    at_drawn = np.array(push.data["at"]) + app.scene.world_shift
    assert np.linalg.norm(at_drawn[:2] - trunk[:2]) < 0.5
    # along the view ray's horizontal part: away from the camera
    away = (trunk - np.asarray(client.camera.position))[:2]
    assert np.dot(push.data["direction_world"], away / np.linalg.norm(away)) > 0.9
    page.get_by_text(f"push 1.0 m/s at the {push.data['body']}").first.wait_for(timeout=30_000)
    assert len(pushes()) == 1
    assert not page.errors, page.errors


def test_frame_rate_with_every_overlay_on(running_app, chromium, tmp_path):
    """Foot forces, support polygon, CoP, velocity arrows all on, one tab open: the frame-rate
    meter's figure is printed (run with -s); the overlays are drawn."""
    app = running_app
    page = open_tab(chromium, app.url)
    wait_until(lambda: app.server.get_clients() and app.frame_rate.rate() > 0, PAGE_TIMEOUT_S, "the first frames")
    for checkbox in (app.panel.foot_forces, app.panel.support_polygon, app.panel.cop_marker, app.panel.velocity_arrows):
        checkbox.value = True
    time.sleep(2.0)
    rates, drawn = [], set()
    for _ in range(10):
        time.sleep(0.5)
        rates.append(app.frame_rate.rate())
        drawn |= {name for name, node in (("forces", app.scene._foot_arrows), ("support", app.scene._support))
                  if node.visible}
    fps = float(np.median(rates))
    print(f"\nframe rate with every overlay on, one tab: median {fps:.1f} fps (samples {[round(r) for r in rates]})")
    page.screenshot(path=str(tmp_path / "overlays.png"))
    print(f"screenshot: {tmp_path / 'overlays.png'}")
    # the figure is reported, not asserted: speed belongs to benchmarks, and a loaded CI machine
    # renders software WebGL at whatever rate it can
    assert "forces" in drawn and fps > 0
    assert not page.errors, page.errors
