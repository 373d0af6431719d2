"""`tumbler soak`: the server under load for minutes or hours, the way a lab demo uses it.

The app serves on a free 127.0.0.1 port from a thread of this process; N headless Chromium tabs
make random, rate-limited, bounded use of every control (push buttons and strength, drive fields,
modes, reset, terrain, pause and step).  Every `sample_s` it samples this process's RSS, the
real-time factor over the interval (simulated seconds per wall second the run was not held
paused by a tab), the frame rate and the error counts; at the end it writes JSON and a PNG plot.
The tabs draw at CLIENT_FPS, not 60 fps."""
from __future__ import annotations

import json
import os
import random
import sys
import tempfile
import threading
import time
from pathlib import Path

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--no-sandbox", "--enable-unsafe-swiftshader", "--use-angle=swiftshader", "--disable-gpu",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync",
                 "--no-first-run", "--disable-quic"]
ACTION_GAP_S = (1.5, 4.0)          # each tab acts this often: a busy user, not a flood
# A terrain change rebuilds the model and every tab's scene; all tabs together change it at most
# this often, so most sample intervals rate steady serving (those with a change are rated apart).
TERRAIN_GAP_S = 120.0
SOAK_TERRAINS = ("plane", "slope", "uneven4", "soft", "hills")
PUSH_ARROWS = ("↑", "↓", "←", "→")
# The tabs share this machine's cores with the server, and software WebGL at the browser's 60 fps
# takes them (a user's browser draws on its own machine): each tab draws at most CLIENT_FPS.
CLIENT_FPS = 10
THROTTLE_FRAMES_JS = """(() => {
  const raf = window.requestAnimationFrame.bind(window), caf = window.cancelAnimationFrame.bind(window);
  const pending = new Map(); let next = 1;
  window.requestAnimationFrame = (cb) => {
    const id = next++;
    pending.set(id, setTimeout(() => pending.set(id, -raf((t) => { pending.delete(id); cb(t); })), %d));
    return id;
  };
  window.cancelAnimationFrame = (id) => {
    const h = pending.get(id);
    if (h === undefined) return;
    if (h < 0) caf(-h); else clearTimeout(h);
    pending.delete(id);
  };
})();""" % (1000 // CLIENT_FPS)


def add_soak_args(p) -> None:
    p.add_argument("--clients", type=int, default=3, help="headless Chromium tabs (default 3)")
    p.add_argument("--minutes", type=float, default=60.0, help="how long (default 60)")
    p.add_argument("--rerun", choices=("file", "off"), default="file", help="Rerun recording on or off")
    p.add_argument("--checkpoints", type=Path, default=Path("checkpoints"))
    p.add_argument("--sample-s", type=float, default=30.0, help="seconds between samples (default 30)")
    p.add_argument("--json", type=Path, default=Path("results/soak.json"), help="where the result goes")
    p.add_argument("--seed", type=int, default=0)


def rss_mb() -> float:
    with open(f"/proc/{os.getpid()}/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1e6


def renice_clients(niceness: int = 19) -> None:
    """Lower every process this one started (Playwright's driver, Chromium and its GPU process,
    which raises its own priority) below the server's: the clients stand in for users' browsers,
    which draw on their own machines."""
    parent: dict[int, int] = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as f:
                    parent[int(entry)] = int(f.read().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue        # the process ended while we looked
    ours, found = {os.getpid()}, True
    while found:
        found = False
        for pid, ppid in parent.items():
            if ppid in ours and pid not in ours:
                ours.add(pid)
                found = True
    ours.discard(os.getpid())
    for pid in ours:
        try:
            if os.getpriority(os.PRIO_PROCESS, pid) != niceness:
                os.setpriority(os.PRIO_PROCESS, pid, niceness)
        except OSError:
            continue        # gone already


def slope_per_min(samples: list[dict]) -> float:
    """Least-squares RSS slope (MB per minute), after the first sample (warm-up: caches fill)."""
    pts = samples[1:] if len(samples) > 2 else samples
    if len(pts) < 2:
        return 0.0
    t = [s["t_s"] / 60.0 for s in pts]
    y = [s["rss_mb"] for s in pts]
    tm, ym = sum(t) / len(t), sum(y) / len(y)
    den = sum((a - tm) ** 2 for a in t)
    return sum((a - tm) * (b - ym) for a, b in zip(t, y)) / den if den else 0.0


class Tab:
    """One browser tab acting like a user: a random control every few seconds."""

    def __init__(self, browser, url: str, rng: random.Random, terrain_gate: list):
        self.rng = rng
        self.terrain_gate = terrain_gate    # shared by the tabs: when the next terrain change may come
        self.page = browser.new_page(viewport={"width": 1024, "height": 640})
        self.page.add_init_script(THROTTLE_FRAMES_JS)
        self.errors: list[str] = []
        self.page.on("pageerror", lambda e: self.errors.append(str(e)))
        self.page.goto(url, wait_until="domcontentloaded", timeout=120_000)
        self.page.get_by_role("button", name="Reset robot").wait_for(state="attached", timeout=120_000)
        self.next_at = time.monotonic() + rng.uniform(*ACTION_GAP_S)
        self.actions = 0

    def _row(self, label: str):
        """A viser control's row: its label and the Mantine input beside it."""
        return self.page.locator("label", has_text=label).first.locator(
            "xpath=ancestor::div[contains(@class, 'mantine-Flex-root')][1]")

    def _number(self, label: str, value: float) -> None:
        box = self._row(label).locator("input.mantine-NumberInput-input")
        box.fill(f"{value:.2f}")
        box.press("Enter")

    def act(self) -> None:
        if time.monotonic() < self.next_at:
            return
        self.next_at = time.monotonic() + self.rng.uniform(*ACTION_GAP_S)
        r, page = self.rng, self.page
        choice = r.choice(("push", "push", "strength", "drive", "drive", "mode", "reset", "terrain", "pause"))
        if choice == "terrain":
            if time.monotonic() < self.terrain_gate[0]:
                choice = "push"
            else:
                self.terrain_gate[0] = time.monotonic() + TERRAIN_GAP_S
        try:
            if choice == "push":
                page.get_by_role("button", name=r.choice(PUSH_ARROWS), exact=True).first.click(timeout=10_000)
            elif choice == "strength":
                self._number("Strength (m/s)", r.uniform(0.2, 2.5))
            elif choice == "drive":
                self._number(r.choice(("Forward vx (m/s)", "Sideways vy (m/s)", "Turn yaw (rad/s)")), r.uniform(-0.8, 0.8))
            elif choice == "mode":
                page.get_by_role("button", name=r.choice(("Quad (4 legs)", "Hind legs", "Front legs"))).first.click(
                    timeout=10_000)
            elif choice == "reset":
                page.get_by_role("button", name="Reset robot").first.click(timeout=10_000)
            elif choice == "terrain":
                self._row("Terrain").locator("input[role=combobox]").click(timeout=10_000)
                page.get_by_role("option", name=r.choice(SOAK_TERRAINS), exact=True).first.click(timeout=10_000)
            elif choice == "pause":
                # another tab may have paused already: act on whichever button the page shows now
                resume = page.get_by_role("button", name="Resume").first
                if not resume.is_visible():
                    page.get_by_role("button", name="Pause").first.click(timeout=10_000)
                    resume.wait_for(timeout=10_000)
                page.get_by_role("button", name="Step 20 ms").first.click(timeout=10_000)
                resume.click(timeout=10_000)
                page.get_by_role("button", name="Pause").first.wait_for(timeout=10_000)
            self.actions += 1
        except Exception as exc:  # noqa: BLE001 - a control that was not there this time is a client error
            self.errors.append(f"{choice}: {type(exc).__name__}: {str(exc).splitlines()[0]}")


def soak(clients: int, minutes: float, rerun: str, checkpoints: Path, sample_s: float, seed: int,
         progress=print) -> dict:
    from playwright.sync_api import sync_playwright

    from .app import TumblerApp
    from .policies import load_all
    from .preflight import free_port
    from .rerun_log import RerunLogger

    tmp = Path(tempfile.mkdtemp(prefix="tumbler-soak-"))
    logger = RerunLogger(rerun, tmp / "soak.rrd") if rerun != "off" else RerunLogger("off", "")
    app = TumblerApp(load_all(checkpoints), "hind", "plane", host="127.0.0.1", port=free_port(), rerun=logger)
    exceptions = []
    original_error = app.notifier.error

    def counting_error(what, exc):
        exceptions.append(f"{what}: {type(exc).__name__}: {exc}")
        original_error(what, exc)
    app.notifier.error = counting_error
    loop = threading.Thread(target=app.run, name="tumbler-loop", daemon=True)
    loop.start()
    samples: list[dict] = []
    rng = random.Random(seed)
    try:
        with sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)
            renice_clients()
            gate = [time.monotonic() + TERRAIN_GAP_S / 4]
            tabs = [Tab(browser, app.url, random.Random(rng.random()), gate) for _ in range(clients)]
            start = time.monotonic()
            last_t, last_sim = start, app.sim.sim_time
            next_sample = start
            held = app.held_ticks     # ticks a tab held the run (paused): their wall time is not rated
            version = app.sim.model_version   # a terrain change rebuilds the model and every tab's scene
            while True:
                now = time.monotonic()
                if now >= next_sample:
                    renice_clients()      # again each sample: Chromium may have started new processes
                    sim = app.sim.sim_time
                    running_s = now - last_t - (app.held_ticks - held) * app.clock.period
                    rated = bool(samples) and running_s > 0      # the first sample starts the first interval
                    sample = {"t_s": round(now - start, 1), "rss_mb": round(rss_mb(), 1),
                              "rtf": round((sim - last_sim) / running_s, 3) if rated else None,
                              "fps": round(app.frame_rate.rate(), 1), "paused": app.held_ticks != held,
                              "terrain_changed": app.sim.model_version != version}
                    held, version = app.held_ticks, app.sim.model_version
                    samples.append(sample)
                    progress(f"soak {sample} errors {sum(len(t.errors) for t in tabs)} exceptions {len(exceptions)}")
                    last_t, last_sim, next_sample = now, sim, now + sample_s
                    if now - start >= minutes * 60:
                        break
                if not loop.is_alive():
                    exceptions.append("the simulation loop stopped")
                    break
                for tab in tabs:
                    tab.act()
                time.sleep(0.05)
            errors = [e for t in tabs for e in t.errors]
            actions = sum(t.actions for t in tabs)
            browser.close()
    finally:
        app.stop()
        loop.join(timeout=10)
        app.close()
    return {"clients": clients, "minutes": minutes, "rerun": rerun, "samples": samples,
            "rss_slope_mb_per_min": round(slope_per_min(samples), 3),
            "rss_growth_mb": round(samples[-1]["rss_mb"] - samples[0]["rss_mb"], 1) if samples else 0.0,
            # steady serving; intervals with a terrain rebuild are reported on their own
            "rtf_min": rtf_min(samples, terrain_changes=False),
            "rtf_min_with_terrain_changes": rtf_min(samples, terrain_changes=True),
            "errors": len(errors),
            "error_messages": errors[:20], "server_exceptions": len(exceptions),
            "exception_messages": exceptions[:20], "actions": actions}


def rtf_min(samples: list[dict], terrain_changes: bool) -> float | None:
    """The slowest rated interval; an interval a tab held paused throughout has no rate."""
    rates = [s["rtf"] for s in samples if s["rtf"] is not None and (terrain_changes or not s["terrain_changed"])]
    return min(rates, default=None)


def plot(result: dict, path: Path) -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    t = [s["t_s"] / 60 for s in result["samples"]]
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.5))
    a.plot(t, [s["rss_mb"] for s in result["samples"]], marker="o")
    a.set(xlabel="minutes", ylabel="server RSS (MB)",
          title=f"{result['clients']} clients, slope {result['rss_slope_mb_per_min']:.2f} MB/min")
    rated = [s for s in result["samples"] if s["rtf"] is not None]
    b.plot([s["t_s"] / 60 for s in rated], [s["rtf"] for s in rated], marker="o", label="real-time factor")
    b.plot(t, [s["fps"] / 50 for s in result["samples"]], marker=".", label="fps / 50")
    b.set(xlabel="minutes", ylim=(0, 1.1), title=f"rtf min {result['rtf_min'] or 0:.2f}, {result['errors']} errors, "
                                               f"{result['server_exceptions']} exceptions")
    b.legend(loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def run_soak(args) -> int:
    if args.clients <= 0 or args.minutes <= 0 or args.sample_s <= 0:
        print("tumbler soak: error: --clients, --minutes and --sample-s must be positive", file=sys.stderr)
        return 2
    if not Path(CHROMIUM).exists():
        print(f"tumbler soak: error: {CHROMIUM} is missing (bash .ci/setup --test installs it)", file=sys.stderr)
        return 2
    try:
        import playwright  # noqa: F401
    except ImportError:
        print("tumbler soak: error: playwright is missing (bash .ci/setup --test installs it)", file=sys.stderr)
        return 2
    result = soak(args.clients, args.minutes, args.rerun, args.checkpoints, args.sample_s, args.seed)
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(result, indent=1) + "\n")
    png = plot(result, args.json.with_suffix(".png"))
    print(json.dumps({k: v for k, v in result.items() if k != "samples"}))
    print(f"wrote {args.json} and {png}")
    return 0
