"""The view in a real browser: headless Chromium draws both robots, both models' errors and the caption.

Chromium is driven by selenium through Debian's chromedriver: load the page, wait until every
mesh of the scene has reached the browser, let it render, take a screenshot. Layers are shown
one at a time (through the websocket, without reloading) and compared with the page with every
layer hidden: pixels are counted by hue (nominal ghost orange, calibrated robot teal, nominal
errors magenta, calibrated errors blue). The screenshots are written into the test's temporary
folder (its path is printed).
Skipped where Chromium, chromedriver or selenium is missing (``apt-get install chromium
chromium-driver``, ``pip install ".[test]"``), except with ``PINCAL_REQUIRE_BROWSER=1``, which
``.ci/run`` sets once it has them: then a missing piece, or a browser that does not start, fails.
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
#: Set by .ci/run when Chromium and chromedriver are installed: the browser tests must run.
REQUIRED = os.environ.get("PINCAL_REQUIRE_BROWSER") == "1"
pytestmark = pytest.mark.skipif(
    bool(MISSING) and not REQUIRED,
    reason=f"{', '.join(MISSING)} not installed (apt-get install -y chromium chromium-driver)",
)

#: Hue windows [deg] of the colour classes (see pincal.view.style's colours).
CLASSES = {
    "nominal robot": (12.0, 48.0),  # orange 0xd95f02, the semi-transparent ghost
    "calibrated robot": (150.0, 180.0),  # teal 0x1b9e77, solid
    "nominal errors": (315.0, 340.0),  # magenta 0xe7298a
    "calibrated errors": (195.0, 215.0),  # blue 0x1f78b4
}
SIZE = (1024, 768)

#: Number of meshes in the page's three.js scene.
COUNT_MESHES = "let n = 0; viewer.scene.traverse(o => { if (o.isMesh) n++; }); return n;"


@pytest.fixture(scope="module")
def browser(tmp_path_factory) -> Iterator[Any]:
    """Headless Chromium with software WebGL, driven by chromedriver (a failure to start fails the tests)."""
    if MISSING:  # only with PINCAL_REQUIRE_BROWSER=1 (else the module is skipped)
        pytest.fail(f"PINCAL_REQUIRE_BROWSER=1 but {', '.join(MISSING)} not installed", pytrace=False)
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


def load(driver: Any, url: str, n_meshes: int, timeout_s: float = 60.0) -> None:
    """Load ``url`` and wait until its scene holds ``n_meshes`` meshes and the caption is filled."""
    driver.get(url)
    assert driver.title.startswith("pincal: nominal") and "errors magnified x" in driver.title, driver.title
    deadline = time.monotonic() + timeout_s
    count = -1
    while time.monotonic() < deadline:
        count = driver.execute_script("return typeof viewer === 'undefined' ? -1 : (() => {" + COUNT_MESHES + "})();")
        if count >= n_meshes and caption(driver):
            break
        time.sleep(0.2)
    assert count >= n_meshes, f"the page shows {count} of {n_meshes} meshes after {timeout_s} s"
    time.sleep(0.8)  # the properties and transforms that follow the last object, and a few frames


def caption(driver: Any) -> str:
    """The page's caption of the current pose."""
    return str(driver.execute_script("return document.getElementById('pincal-pose').textContent;"))


def capture(driver: Any, path: Any = None, settle_s: float = 0.6) -> np.ndarray:
    """Screenshot of the page as RGB floats after ``settle_s`` (written to ``path`` too when given)."""
    from matplotlib.image import imread

    time.sleep(settle_s)
    png = driver.get_screenshot_as_png()
    if path is not None:
        path.write_bytes(png)
    image = imread(io.BytesIO(png), format="png")[..., :3]
    assert image.shape[:2] == (SIZE[1], SIZE[0]), image.shape
    return image


def colour_counts(image: np.ndarray) -> dict[str, int]:
    """Pixels of each colour class (saturated enough to be a colour, not grey or white)."""
    from matplotlib.colors import rgb_to_hsv

    hsv = rgb_to_hsv(np.clip(image, 0, 1))
    hue, saturation, value = hsv[..., 0] * 360, hsv[..., 1], hsv[..., 2]
    coloured = (saturation > 0.12) & (value > 0.15)
    return {name: int(np.sum(coloured & (hue >= lo) & (hue < hi))) for name, (lo, hi) in CLASSES.items()}


def n_meshes_of(server: Any) -> int:
    """Number of meshes the server holds (robots' links, the pose's spheres and vectors)."""
    return sum(o["object"]["type"] == "Mesh" for o in server.scene_objects().values())


def only(view: Any, *parts: str) -> None:
    """Show only the given layers."""
    view.set_visible("all", False)
    for part in parts:
        view.set_visible(part, True)


@pytest.fixture(scope="module")
def shots(tmp_path_factory):
    """The folder the screenshots are written to."""
    folder = tmp_path_factory.mktemp("screenshots")
    return folder


@pytest.fixture(scope="module")
def view(demo_folder):
    """The view of the demo folder, served in this process, and the number of its meshes."""
    from pincal.cli.view import scene_of_folder
    from pincal.view.visualization import open_view

    scene, urdf = scene_of_folder(demo_folder)
    server, view = open_view(scene, urdf)
    yield server, view, n_meshes_of(server)
    server.close()


def test_chromium_shows_both_robots_both_models_errors_and_the_caption(browser, view, shots, capsys):
    """Each layer adds pixels of its own colour; ghost and calibrated robot differ; the caption names the pose."""
    server, v, n_meshes = view
    assert n_meshes > 20
    load(browser, server.url, n_meshes)
    assert caption(browser).startswith("pose 1 of 160 (identification): position error nominal 0.")
    full = colour_counts(capture(browser, shots / "demo_pose_1.png"))

    v.set_visible("all", False)
    empty = colour_counts(capture(browser))
    alone = {}
    for name, parts in {
        "calibrated robot": ("calibrated",),
        "nominal robot": ("nominal",),
        "calibrated errors": ("calibrated_errors", "pose"),
        "nominal errors": ("nominal_errors", "pose"),
    }.items():
        only(v, *parts)
        alone[name] = {k: n - empty[k] for k, n in colour_counts(capture(browser)).items()}
    v.set_visible("all", True)

    browser.execute_script("pincalGo(119);")  # the page's own stepping (slider, buttons, keys)
    deadline = time.monotonic() + 10
    while not caption(browser).startswith("pose 120 of 160") and time.monotonic() < deadline:
        time.sleep(0.1)
    assert caption(browser).startswith("pose 120 of 160 (validation)"), caption(browser)
    assert v.pose_index == 119
    later = colour_counts(capture(browser, shots / "demo_pose_120.png"))
    v.show_pose(1)
    with capsys.disabled():
        print(f"\nscreenshots in {shots}\nbrowser pixels, empty {empty}\n  full view {full}\n  pose 120 {later}")
        for name, counts in alone.items():
            print(f"  {name} alone - empty {counts}")

    for counts in (full, later):  # in the full view both robots show, each in its own colour
        assert counts["calibrated robot"] > 5000 and counts["nominal robot"] > 1500, counts
        assert counts["nominal errors"] > 300 and counts["calibrated errors"] > 300, counts
    robots = alone["calibrated robot"], alone["nominal robot"]
    assert robots[0]["calibrated robot"] > 5000 and robots[0]["nominal robot"] < 200, robots
    assert robots[1]["nominal robot"] > 3000 and robots[1]["calibrated robot"] < 200, robots
    assert alone["calibrated errors"]["calibrated errors"] > 300, alone  # 0.015 mm errors, x5000
    assert alone["nominal errors"]["nominal errors"] > 300, alone
    legend = browser.execute_script("return document.getElementById('pincal-legend').textContent;")
    assert "its error x200" in legend and "its error x5000" in legend


def test_copied_panda_renders_as_capsules(browser, copied_panda, shots):
    """A Panda whose package:// meshes cannot be resolved is drawn as capsules, the ghost beside the calibrated one."""
    from pincal.cli.view import scene_of_folder
    from pincal.view.visualization import open_view

    urdf, folder, _ = copied_panda
    scene, _ = scene_of_folder(folder)
    server, v = open_view(scene, urdf)
    try:
        assert v.notice is not None and "capsules" in v.notice
        load(browser, server.url, n_meshes_of(server))
        assert caption(browser).startswith("pose 1 of 40")
        full = colour_counts(capture(browser, shots / "panda_fallback.png"))
        only(v, "calibrated")
        calibrated = colour_counts(capture(browser))
    finally:
        server.close()
    assert full["calibrated robot"] > 1000 and full["nominal robot"] > 1000, full  # seen through the ghost
    assert calibrated["calibrated robot"] > 2000 and calibrated["nominal robot"] < 200, calibrated


def test_pincal_view_command_serves_the_page(browser, view, demo_folder):
    """`pincal view DIR` prints a 127.0.0.1 URL whose page Chromium renders with the robots, vectors and caption."""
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
        load(browser, url, n_meshes)
        counts = colour_counts(capture(browser))
        assert caption(browser).startswith("pose 1 of 160")
    finally:
        process.terminate()  # SIGTERM: the command closes its server and exits 0
        returncode = process.wait(timeout=30)
    assert returncode == 0
    assert counts["calibrated robot"] > 5000 and counts["nominal robot"] > 1500, counts


def feature_pixels(browser, folder, shots, name):
    """A result folder's view: caption, colour counts full, empty and of each fit's features alone (less empty).

    Screenshots ``<name>_pose_1.png`` and ``<name>_<part>.png`` go to ``shots``.
    """
    from pincal.cli.view import scene_of_folder
    from pincal.view.visualization import open_view

    scene, urdf = scene_of_folder(folder)
    server, v = open_view(scene, urdf)
    try:
        load(browser, server.url, n_meshes_of(server))
        summary = str(browser.execute_script("return document.getElementById('pincal-summary').textContent;"))
        full = colour_counts(capture(browser, shots / f"{name}_pose_1.png"))
        v.set_visible("all", False)
        empty = colour_counts(capture(browser))
        alone = {}
        for part in ("calibrated_features", "nominal_features"):
            only(v, part)
            alone[part] = {
                k: n - empty[k] for k, n in colour_counts(capture(browser, shots / f"{name}_{part}.png")).items()
            }
    finally:
        server.close()
    return summary, full, empty, alone


def test_chromium_draws_a_hand_results_targets_in_both_colours(browser, hand_folder, shots, capsys):
    """A sensor-on-the-hand result: each fit of the targets shows in its colour; the caption states the spread."""
    summary, full, empty, alone = feature_pixels(browser, hand_folder, shots, "hand")
    with capsys.disabled():
        print(f"\nhand view pixels, full {full}, empty {empty}, targets alone {alone}")
    assert "target T1: RMS distance of the predicted points to it, nominal" in summary, summary
    calibrated, nominal = alone["calibrated_features"], alone["nominal_features"]
    assert calibrated["calibrated robot"] > 400 and calibrated["nominal robot"] < 50, calibrated  # teal spheres
    assert nominal["nominal robot"] > 400 and nominal["calibrated robot"] < 50, nominal  # orange ghosts
    assert full["nominal errors"] > 300 and full["calibrated errors"] > 300, full  # the predictions around them


@pytest.fixture(scope="module")
def probe_folder(tmp_path_factory):
    """`pincal calibrate --frame probe` of a SIMULATED TX60 campaign: two spheres and ball-bar pairs, plain LM."""
    from pincal.cli import main

    root = tmp_path_factory.mktemp("probe")
    data, out = root / "probe.csv", root / "result"
    simulate = ["simulate", "tx60", "--probe", "sphere", "--ball-bar", "300", "--poses", "130", "--seed", "3"]
    assert main([*simulate, "--out", str(data), "--quiet"]) == 0
    fast = ["--method", "lm", "--error-model", "revolute", "--prior", "none", "--compliance", "none"]
    calibrate = ["calibrate", "tx60", "--frame", "probe", "--data", str(data), "--split", "75", *fast]
    assert main([*calibrate, "--out", str(out), "--quiet"]) == 0
    return out


def test_chromium_draws_a_probe_results_spheres_and_bar_in_both_colours(browser, probe_folder, shots, capsys):
    """A touch-probe result: each fit of the spheres and bar placements shows in its colour; the caption, spreads."""
    summary, full, empty, alone = feature_pixels(browser, probe_folder, shots, "probe")
    with capsys.disabled():
        print(f"\nprobe view pixels, full {full}, empty {empty}, features alone {alone}")
    assert "feature sphere1: RMS distance of the predicted points to it, nominal" in summary, summary
    assert "ball bar (" in summary and "placements): RMS distance" in summary, summary
    calibrated, nominal = alone["calibrated_features"], alone["nominal_features"]
    assert calibrated["calibrated robot"] > 400 and calibrated["nominal robot"] < 50, calibrated  # teal features
    assert nominal["nominal robot"] > 400 and nominal["calibrated robot"] < 50, nominal  # orange ghosts
    assert full["nominal errors"] > 300 and full["calibrated errors"] > 300, full  # the predictions around them
