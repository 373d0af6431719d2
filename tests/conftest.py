"""Shared fixtures for the app tests: untrained (but real) checkpoint files, a free port, a
TumblerApp running in a background thread, and headless Chromium."""
from __future__ import annotations

import os
import socket
import threading
import time
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("GIT_PYTHON_REFRESH", "quiet")
CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--no-sandbox", "--enable-unsafe-swiftshader", "--use-angle=swiftshader", "--disable-gpu",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync",
                 "--no-first-run", "--disable-quic"]


def hold_pose_policy(obs, history):
    """A policy that always asks for the default pose (action 0) and estimates zeros: lets the
    simulation be tested without any trained or random network."""
    batch = np.asarray(obs).shape[0]
    return np.zeros((batch, 12), np.float32), np.zeros((batch, 6), np.float32)


def write_untrained_checkpoint(directory: Path, mode: str, seed: int = 0) -> Path:
    """A randomly initialised TumblerNet saved with the learner's own writer, plus a model card
    saying so: a real checkpoint file, just untrained."""
    import torch

    from tumbler_app.learn.checkpoint import save_policy, write_model_card
    from tumbler_app.learn.networks import TumblerNet

    torch.manual_seed(seed)
    path = save_policy(directory / f"{mode}.pt", TumblerNet().state_dict(), {"mode": mode})
    write_model_card(path, {"mode": mode, "untrained": True, "iterations": 0,
                            "eval": {"note": "random weights, written by the test suite"}})
    return path


@pytest.fixture(scope="session")
def untrained_checkpoints(tmp_path_factory) -> Path:
    """checkpoints/ with hind and quad (untrained); front deliberately missing."""
    directory = tmp_path_factory.mktemp("checkpoints")
    write_untrained_checkpoint(directory, "hind", seed=1)
    write_untrained_checkpoint(directory, "quad", seed=2)
    return directory


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def port() -> int:
    return free_port()


class RunningApp:
    """A TumblerApp serving on 127.0.0.1 from a background thread; always stopped and closed."""

    def __init__(self, app):
        self.app = app
        self.thread = threading.Thread(target=app.run, name="tumbler-loop", daemon=True)

    def __enter__(self):
        self.thread.start()
        return self.app

    def __exit__(self, *exc):
        self.app.stop()
        self.thread.join(timeout=10)
        self.app.close()


@pytest.fixture
def running_app(untrained_checkpoints, port, tmp_path):
    """The app on the untrained checkpoints, or on TUMBLER_TEST_CHECKPOINTS (e.g. checkpoints/,
    for a screenshot of trained policies)."""
    from tumbler_app.app.app import TumblerApp
    from tumbler_app.app.policies import load_all
    from tumbler_app.app.rerun_log import RerunLogger

    directory = Path(os.environ.get("TUMBLER_TEST_CHECKPOINTS") or untrained_checkpoints)
    app = TumblerApp(load_all(directory), "hind", "plane", host="127.0.0.1", port=port,
                     rerun=RerunLogger("file", tmp_path / "browser.rrd"))
    with RunningApp(app) as live:
        yield live


@pytest.fixture(scope="session")
def chromium_browser():
    if not Path(CHROMIUM).exists():
        pytest.skip(f"{CHROMIUM} not installed (apt-get install chromium)")
    playwright = pytest.importorskip("playwright.sync_api")
    with playwright.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)
        yield browser
        browser.close()


class ClosingBrowser:
    """The session's browser for one test: every page the test opens is closed when it ends, since
    a tab left open keeps drawing WebGL in software and takes CPU from every later test."""

    def __init__(self, browser):
        self.browser, self.pages = browser, []

    def new_page(self, **kwargs):
        page = self.browser.new_page(**kwargs)
        self.pages.append(page)
        return page

    def close(self) -> None:
        for page in self.pages:
            if not page.is_closed():
                page.close()


@pytest.fixture
def chromium(chromium_browser):
    browser = ClosingBrowser(chromium_browser)
    yield browser
    browser.close()


def wait_until(predicate, timeout: float, what: str, interval: float = 0.05):
    """Poll predicate() until it is truthy; fail the test naming `what` after timeout seconds."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(interval)
    raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}")


def hold_pose_checkpoints(directory: Path) -> dict:
    """ModeCheckpoints whose quad and hind policies hold the default pose (front missing): an
    app whose robot stands still and behaves the same every run."""
    from tumbler_app.app.policies import ModeCheckpoint

    entries = {m: ModeCheckpoint(m, Path(directory) / f"{m}.pt", policy=hold_pose_policy) for m in ("quad", "hind")}
    entries["front"] = ModeCheckpoint("front", Path(directory) / "front.pt", problem="not in this test")
    return entries
