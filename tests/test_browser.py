"""The view in a real browser: headless Chromium draws both robots and the error vectors.

Chromium is driven by selenium through Debian's chromedriver: load the page, wait until every
mesh of the scene has reached the browser, let it render, take a screenshot. Each screenshot is
compared with one of the same page with pincal's scene hidden: pixels are counted by hue
(nominal robot orange, calibrated robot teal, nominal errors magenta, calibrated errors blue).
Skipped where Chromium, chromedriver or selenium is missing (``apt-get install chromium
chromium-driver``, ``pip install ".[test]"``; CI has them).
"""

from __future__ import annotations

import io
import os
import shutil
import subprocess
import sys
import time
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMEDRIVER = shutil.which("chromedriver")
try:
    import selenium  # noqa: F401
except ImportError:  # pragma: no cover - CI installs it
    selenium = None
MISSING = [n for n, x in (("chromium", CHROMIUM), ("chromedriver", CHROMEDRIVER), ("selenium", selenium)) if x is None]
pytestmark = pytest.mark.skipif(
    bool(MISSING), reason=f"{', '.join(MISSING)} not installed (apt-get install -y chromium chromium-driver)"
)

#: Hue windows [deg] of the colour classes (see pincal.visualization's colours).
CLASSES = {
    "nominal robot": (12.0, 48.0),  # orange 0xd95f02, seen through the teal ghost too
    "calibrated robot": (150.0, 180.0),  # teal 0x1b9e77, semi-transparent
    "nominal errors": (315.0, 340.0),  # magenta 0xe7298a
    "calibrated errors": (195.0, 215.0),  # blue 0x1f78b4
}
SIZE = (1024, 768)

#: Number of meshes in the page's three.js scene.
COUNT_MESHES = "let n = 0; viewer.scene.traverse(o => { if (o.isMesh) n++; }); return n;"


@pytest.fixture(scope="module")
def browser(tmp_path_factory) -> Iterator[Any]:
    """Headless Chromium with software WebGL, driven by chromedriver."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for flag in (
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--enable-unsafe-swiftshader",
        "--use-angle=swiftshader",
        "--disable-background-networking",
        "--no-first-run",
        f"--user-data-dir={tmp_path_factory.mktemp('chromium-profile')}",
        f"--window-size={SIZE[0]},{SIZE[1]}",
    ):
        options.add_argument(flag)
    driver = webdriver.Chrome(service=Service(executable_path=CHROMEDRIVER), options=options)
    driver.set_page_load_timeout(60)
    # the window size includes the browser's frame: fix the page's viewport itself
    metrics = {"width": SIZE[0], "height": SIZE[1], "deviceScaleFactor": 1, "mobile": False}
    driver.execute_cdp_cmd("Emulation.setDeviceMetricsOverride", metrics)
    yield driver
    driver.quit()


def screenshot(driver: Any, url: str, n_meshes: int, timeout_s: float = 60.0) -> np.ndarray:
    """Load ``url``, wait until its scene holds ``n_meshes`` meshes, render, return RGB floats."""
    from matplotlib.image import imread

    driver.get(url)
    assert driver.title.startswith("pincal: nominal") and "errors magnified x" in driver.title, driver.title
    deadline = time.monotonic() + timeout_s
    count = -1
    while time.monotonic() < deadline:
        count = driver.execute_script("return typeof viewer === 'undefined' ? -1 : (() => {" + COUNT_MESHES + "})();")
        if count >= n_meshes:
            break
        time.sleep(0.2)
    assert count >= n_meshes, f"the page shows {count} of {n_meshes} meshes after {timeout_s} s"
    time.sleep(1.0)  # the properties and transforms that follow the last object, and a few frames
    image = imread(io.BytesIO(driver.get_screenshot_as_png()), format="png")[..., :3]
    assert image.shape[:2] == (SIZE[1], SIZE[0]), image.shape
    return image


def colour_counts(image: np.ndarray) -> dict[str, int]:
    """Pixels of each colour class (saturated enough to be a colour, not grey or white)."""
    from matplotlib.colors import rgb_to_hsv

    hsv = rgb_to_hsv(np.clip(image, 0, 1))
    hue, saturation, value = hsv[..., 0] * 360, hsv[..., 1], hsv[..., 2]
    coloured = (saturation > 0.12) & (value > 0.15)
    return {name: int(np.sum(coloured & (hue >= lo) & (hue < hi))) for name, (lo, hi) in CLASSES.items()}


@pytest.fixture(scope="module")
def view(demo_folder):
    """The view of the demo folder, served in this process, and the number of its meshes."""
    from pincal.commands.view import scene_of_folder
    from pincal.visualization import open_view

    scene, urdf = scene_of_folder(demo_folder)
    server, view = open_view(scene, urdf)
    n_meshes = sum(o["object"]["type"] == "Mesh" for o in server.scene_objects().values())
    yield server, view, n_meshes
    server.close()


def test_chromium_draws_both_robots_and_the_error_vectors(browser, view, capsys):
    """Against the empty scene, the full view adds pixels of all four colours; each robot alone shows its own."""
    server, v, n_meshes = view
    assert n_meshes > 20
    v.set_visible("all", False)
    empty = colour_counts(screenshot(browser, server.url, n_meshes))

    v.set_visible("all", True)
    v.set_visible("frames", False)  # the triads' RGB axes would blur the colour classes
    full = colour_counts(screenshot(browser, server.url, n_meshes))
    added = {k: full[k] - empty[k] for k in CLASSES}

    only = {}
    for robot in ("nominal", "calibrated"):
        v.set_visible("all", False)
        v.set_visible(robot, True)
        only[robot] = colour_counts(screenshot(browser, server.url, n_meshes))
    v.set_visible("all", True)
    with capsys.disabled():
        print(f"\nbrowser pixels, empty {empty}\n  full - empty {added}")
        print(f"  nominal only {only['nominal']}\n  calibrated only {only['calibrated']}")

    assert added["nominal robot"] > 3000, added
    assert added["calibrated robot"] > 300, added
    assert added["nominal errors"] > 1500, added
    assert added["calibrated errors"] > 100, added
    # each robot alone is drawn in its own colour, and not in the other's
    for robot, other in (("nominal", "calibrated"), ("calibrated", "nominal")):
        alone = {k: only[robot][k] - empty[k] for k in CLASSES}
        assert alone[f"{robot} robot"] > 5000 and alone[f"{other} robot"] < 200, (robot, alone)


def test_pincal_view_command_serves_the_page(browser, view, demo_folder):
    """`pincal view DIR` prints a 127.0.0.1 URL whose page Chromium renders with the robots and vectors."""
    _, _, n_meshes = view
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    command = [sys.executable, "-m", "pincal", "view", str(demo_folder), "--duration", "120"]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        url = None
        assert process.stdout is not None
        for line in process.stdout:
            if line.startswith("open http://127.0.0.1:"):
                url = line.split()[1]
                break
        assert url is not None, process.stderr.read() if process.stderr else ""
        counts = colour_counts(screenshot(browser, url, n_meshes))
    finally:
        process.terminate()  # SIGTERM: the command closes its server and exits 0
        returncode = process.wait(timeout=30)
    assert returncode == 0
    assert counts["nominal robot"] > 3000 and counts["nominal errors"] > 1500, counts
