"""The page in a real browser: Debian's Chromium, headless, driven by Playwright, on a short log playback.

Skips with a clear message where Chromium (``/usr/bin/chromium``) or the playwright package is missing;
no browser is ever downloaded. The screenshot goes to the test's tmp dir and to
``/tmp/viewer_screenshot.png`` (for people to look at).
"""

from __future__ import annotations

import re
import shutil
import tempfile
import threading
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from mazebot.viewer import ViewerState
from mazebot.viewer.playback import LogPlayer
from mazebot.viewer.server import ViewerServer

CHROMIUM = Path("/usr/bin/chromium")
SCREENSHOT = Path("/tmp/viewer_screenshot.png")
# Root in a container needs --no-sandbox; the rest keep a closed network quiet (no Google services).
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync"]

# Canvas pixels that are free map cells (light grey-white): nothing else on the page is that light.
COUNT_MAP_PIXELS = """() => {
  const c = document.getElementById('view');
  const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
  let n = 0;
  for (let i = 0; i < d.length; i += 4) if (d[i] > 200 && d[i + 1] > 200 && d[i + 2] > 200) n++;
  return n;
}"""


@pytest.fixture(scope="module")
def browser() -> Iterator[object]:
    if not CHROMIUM.exists():
        pytest.skip(f"needs Chromium at {CHROMIUM} (Debian package 'chromium'); not installed here")
    sync_api = pytest.importorskip("playwright.sync_api", reason="needs the playwright Python package")
    with tempfile.TemporaryDirectory(prefix="mazebot-chromium-") as profile, sync_api.sync_playwright() as pw:
        ctx = pw.chromium.launch_persistent_context(
            profile, executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_ARGS,
            viewport={"width": 1280, "height": 800}, timeout=30_000,
        )
        try:
            yield ctx
        finally:
            ctx.close()


def _frontiers(state: ViewerState) -> tuple[np.ndarray, np.ndarray]:
    """Frontier cells of the current map (free cells with an unknown 4-neighbour) and the nearest one."""
    got = state.map_cells()
    assert got is not None
    spec, cells = got
    free, unknown = cells < 0, cells == 0
    near = np.zeros_like(unknown)
    near[1:, :] |= unknown[:-1, :]
    near[:-1, :] |= unknown[1:, :]
    near[:, 1:] |= unknown[:, :-1]
    near[:, :-1] |= unknown[:, 1:]
    iy, ix = np.nonzero(free & near)
    xy = np.column_stack(spec.cell_to_world(ix, iy))
    pose = state.pose("slam")
    assert pose is not None
    target = xy[np.argmin(np.hypot(xy[:, 0] - pose[0], xy[:, 1] - pose[1]))]
    return xy, target


def _play_time(page) -> float:
    m = re.match(r"([\d.]+) /", page.text_content("#play-time") or "")
    return float(m.group(1)) if m else -1.0


def test_page_draws_the_map_and_follows_a_playback(browser, shared_data: Path, tmp_path: Path):
    state = ViewerState()
    player = LogPlayer(shared_data / "mbot-logs" / "lcmlog-2017-12-08.log", state, speed=4.0)
    stop = threading.Event()
    runner = threading.Thread(target=player.run, kwargs={"stop": stop.is_set, "max_s": 30.0}, daemon=True)
    errors: list[str] = []
    with ViewerServer(state, control=player) as server:
        page = browser.new_page()
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
        try:
            page.goto(server.url, timeout=15_000)
            runner.start()
            # The map arrives ~1.7 s into the log (0.4 s at x4): free cells turn into light pixels.
            page.wait_for_function(f"() => ({COUNT_MAP_PIXELS})() > 2000", timeout=15_000)
            assert page.text_content("#mode") == "LOG"
            assert page.text_content("#conn") == "connected"

            # The state text follows the playback.
            t1 = page.text_content("#sim-time")
            page.wait_for_function("t => document.getElementById('sim-time').textContent !== t", arg=t1,
                                   timeout=10_000)
            assert page.text_content("#explore-state") == "PLAYING LOG"
            state.update_exploration(1, 0)  # what an explore job reports: the panel shows it
            page.wait_for_function("() => document.getElementById('explore-state').textContent === 'EXPLORING MAP'",
                                   timeout=10_000)
            assert "s-1" in (page.get_attribute("#explore-state", "class") or "")

            # Far enough into the run to have trails, particles and the path; then pause for the picture.
            page.wait_for_function("() => parseFloat(document.getElementById('play-time').textContent) >= 12.5",
                                   timeout=20_000)
            page.click("#play")
            page.wait_for_function("() => document.getElementById('explore-state').textContent === 'EXPLORING MAP'"
                                   " && document.getElementById('play').textContent === '▶'", timeout=10_000)
            xy, target = _frontiers(state)
            state.update_frontiers(xy, target)  # honest frontiers of the shown map, to see them drawn
            page.wait_for_timeout(400)
            assert page.evaluate(COUNT_MAP_PIXELS) > 2000
            assert page.text_content("#n-ate").endswith(" cm")
            assert page.text_content("#n-particles") == "150"
            assert page.text_content("#p-slam") != "—" and page.text_content("#p-true") != "—"
            shot = tmp_path / "viewer.png"
            page.screenshot(path=str(shot))
            assert shot.stat().st_size > 20_000
            shutil.copyfile(shot, SCREENSHOT)

            # Seek from the page: the slider sends {"cmd": "seek"}; the player rebuilds the state there.
            paused_at = _play_time(page)
            page.eval_on_selector("#seek", "el => { el.value = '3'; el.dispatchEvent(new Event('change')); }")
            page.wait_for_function("() => parseFloat(document.getElementById('play-time').textContent) < 3.5",
                                   timeout=10_000)
            assert paused_at >= 12.5
            assert _play_time(page) == pytest.approx(3.0, abs=0.1)
            assert player.head_s == pytest.approx(3.0)
        finally:
            stop.set()
            page.close()
            if runner.is_alive():
                runner.join(5)
    assert not errors, errors
