"""`tumbler soak` as CI runs it: 2 headless Chromium clients for 2 minutes using every control;
no crash, no server exception, real time held, no memory growth."""
import json
import subprocess
import sys
from pathlib import Path

import pytest

from tumbler_app.cli import main

pytestmark = pytest.mark.browser
ROOT = Path(__file__).resolve().parents[1]


def test_two_clients_for_two_minutes(tmp_path, untrained_checkpoints):
    from conftest import CHROMIUM
    if not Path(CHROMIUM).exists():
        pytest.skip(f"{CHROMIUM} not installed")
    out = tmp_path / "soak.json"
    # its own process: the browser tests' Playwright session must not share this one's event loop
    done = subprocess.run([sys.executable, "-m", "tumbler_app.cli", "soak", "--clients", "2", "--minutes", "2",
                           "--sample-s", "30", "--rerun", "file", "--checkpoints", str(untrained_checkpoints),
                           "--json", str(out)], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    result = json.loads(out.read_text())
    assert out.with_suffix(".png").stat().st_size > 5_000
    assert len(result["samples"]) >= 4 and result["actions"] >= 1
    assert result["server_exceptions"] == 0, result["exception_messages"]
    # the issue's CI bars: rtf_min >= 0.9 and an RSS slope < 5 MB/min (docs/decisions.md, "Soak
    # with three tabs"; browser tests close their tabs, which no longer draw through this run)
    print(f"soak: rtf_min {result['rtf_min']}, rss slope {result['rss_slope_mb_per_min']} MB/min, "
          f"{result['errors']} client errors {result['error_messages'][:3]}")
    assert result["rtf_min"] is not None and result["rtf_min"] >= 0.9, result["samples"]
    assert result["rss_slope_mb_per_min"] < 5.0, result["samples"]


@pytest.mark.parametrize("argv", [["--clients", "0"], ["--minutes", "-1"]])
def test_bad_values_are_refused(argv, capsys):
    assert main(["soak", *argv]) == 2
    assert "must be positive" in capsys.readouterr().err


def test_an_interval_held_paused_has_no_rate_and_the_slowest_rated_one_is_reported():
    from tumbler_app.app.soak import rtf_min
    samples = [{"rtf": None, "terrain_changed": False}, {"rtf": 0.97, "terrain_changed": True},
               {"rtf": 0.99, "terrain_changed": False}, {"rtf": None, "terrain_changed": False}]
    assert rtf_min(samples, terrain_changes=False) == 0.99
    assert rtf_min(samples, terrain_changes=True) == 0.97
    assert rtf_min(samples[:1], terrain_changes=True) is None
