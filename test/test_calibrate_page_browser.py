"""
`calibrate page` in a real browser: headless Chromium clicks a rendered road with a known camera.

The page is driven as a person would: pick the zoom, move the frame slider,
click the ground points, type their road x, y, draw the reference distance
and the region of interest, Save; the saved file must map the scene's truth
points within 1 cm. Needs Debian's ``chromium`` and ``chromium-driver`` and
the pinned ``selenium``; skips with the reason without them (fails instead
when ``VSPEED_REQUIRE_BROWSER=1``, as in CI). The screenshot after the clicks
is kept in ``out/test_artefacts/calibrate_page.png``.
"""

import os
from pathlib import Path
import re
import shutil
import threading

from calibrate_page_scene import intrinsics, scene_and_camera, truth_points, write_clip
import numpy as np
import pytest
from vspeed_ros.cli.calibrate import read_points_csv
from vspeed_ros.cli.calibrate_page import CalibrationPage, FrameSource, PageOutputs, PageServer
from vspeed_ros.core.camera.calibration import load_calibration
from vspeed_ros.core.pipeline.params import load_params_yaml

pytestmark = pytest.mark.slow

ARTEFACTS = Path(__file__).resolve().parents[1] / 'out' / 'test_artefacts'
ZOOM = 1.5
# Vertices of the region of interest (image pixels), clicked in the ROI tool.
ROI = [(8.0, 352.0), (632.0, 352.0), (430.0, 112.0), (210.0, 112.0)]
# Ground points used as the reference distance's ends.
REFERENCE = (4, 7)
WAIT_S = 120


def _browser_or_skip():
    """Return selenium's webdriver module and the browser paths, or skip with why."""
    reasons = []
    try:
        from selenium import webdriver
    except ImportError:
        webdriver = None
        reasons.append('selenium is not installed (requirements/venv.txt)')
    chromium = shutil.which('chromium') or shutil.which('chromium-browser')
    driver = shutil.which('chromedriver')
    if chromium is None:
        reasons.append('no chromium on PATH (Debian: apt-get install chromium)')
    if driver is None:
        reasons.append('no chromedriver on PATH (Debian: apt-get install chromium-driver)')
    if reasons:
        message = 'browser test: ' + '; '.join(reasons)
        if os.environ.get('VSPEED_REQUIRE_BROWSER') == '1':
            pytest.fail(message)
        pytest.skip(message)
    return webdriver, chromium, driver


@pytest.fixture(scope='module')
def browser():
    """Start headless Chromium through chromedriver (no network: local paths only)."""
    webdriver, chromium, driver_path = _browser_or_skip()
    from selenium.webdriver.chrome.service import Service
    options = webdriver.ChromeOptions()
    options.binary_location = chromium
    for argument in ('--headless=new', '--no-sandbox', '--disable-gpu',
                     '--disable-dev-shm-usage', '--window-size=1600,1000',
                     '--force-device-scale-factor=1'):
        options.add_argument(argument)
    driver = webdriver.Chrome(service=Service(driver_path), options=options)
    driver.set_script_timeout(WAIT_S)
    yield driver
    driver.quit()


@pytest.fixture
def served(tmp_path, monkeypatch):
    """Serve the page on the rendered clip, pose mode, writing into tmp_path/work."""
    work = tmp_path / 'work'
    work.mkdir()
    monkeypatch.chdir(work)
    outputs = PageOutputs(work / 'road.yaml', work / 'points.csv', work / 'roi.yaml')
    page = CalibrationPage(FrameSource(write_clip(tmp_path)), outputs,
                           intrinsics=intrinsics())
    server = PageServer(page, port=0, quiet=True)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield server, work
    server.shutdown()
    server.server_close()
    thread.join(5)


def _settle(driver):
    """Wait until no solve, save or frame load is pending."""
    from selenium.webdriver.support.ui import WebDriverWait
    WebDriverWait(driver, WAIT_S, poll_frequency=0.1).until(
        lambda d: d.execute_script('return document.body.dataset.pending') == '0')


def _viewport(driver, uv):
    """Return the integer viewport position of image pixel ``uv`` at the page's zoom."""
    rect = driver.execute_script(
        'const r = document.getElementById("canvas").getBoundingClientRect();'
        'return [r.left, r.top];')
    # Pixel (u, v) is the centre of its square: CSS (u + 0.5) * zoom from the corner.
    return (int(round(rect[0] + (uv[0] + 0.5) * ZOOM)),
            int(round(rect[1] + (uv[1] + 0.5) * ZOOM)))


def _click(driver, uv, drag_by=None):
    from selenium.webdriver.common.actions.action_builder import ActionBuilder
    x, y = _viewport(driver, uv)
    actions = ActionBuilder(driver)
    actions.pointer_action.move_to_location(x, y)
    actions.pointer_action.pointer_down()
    if drag_by is not None:
        actions.pointer_action.move_to_location(x + drag_by[0], y + drag_by[1])
    actions.pointer_action.pointer_up()
    actions.perform()


def _rows(driver):
    from selenium.webdriver.common.by import By
    return driver.find_elements(By.CSS_SELECTOR, '#points tbody tr')


def _type(element, text):
    from selenium.webdriver.common.keys import Keys
    element.clear()
    element.send_keys(text + Keys.TAB)


def test_click_type_save_maps_the_truth_within_1_cm(browser, served):
    from selenium.webdriver.common.by import By
    from selenium.webdriver.common.keys import Keys
    from selenium.webdriver.support.ui import Select, WebDriverWait
    server, work = served
    _, camera = scene_and_camera()
    driver = browser
    driver.get(server.url)
    WebDriverWait(driver, WAIT_S).until(
        lambda d: d.execute_script('return document.body.dataset.ready') == '1')
    _settle(driver)
    Select(driver.find_element(By.ID, 'zoom')).select_by_value(str(ZOOM))
    # The frame slider shows frame 1 (another picture).
    before = driver.execute_script('return document.getElementById("canvas").toDataURL()')
    driver.find_element(By.ID, 'frame').send_keys(Keys.ARROW_RIGHT)
    _settle(driver)
    assert driver.find_element(By.ID, 'frame-label').text == '1 / 1'
    assert driver.execute_script('return document.getElementById("canvas").toDataURL()') \
        != before

    # Click the ground points of the scene.
    targets, _ = truth_points(12)
    for uv in targets:
        _click(driver, uv)
    _settle(driver)
    rows = _rows(driver)
    assert len(rows) == len(targets)
    clicked = np.array([[float(r.find_elements(By.TAG_NAME, 'td')[k].text) for k in (1, 2)]
                        for r in rows])
    # A click lands on the CSS pixel nearest the target: within half a CSS
    # pixel (plus the table's 0.005 rounding) in image pixels.
    assert np.max(np.abs(clicked - targets)) <= 0.5 / ZOOM + 0.006
    # Type the road x, y of the clicked pixels (the scene's exact camera).
    road = np.column_stack(camera.image_to_road(clicked[:, 0], clicked[:, 1]))
    for i, (x, y) in enumerate(road):
        _type(driver.find_element(By.CSS_SELECTOR, f'input[data-i="{i}"][data-axis="x"]'),
              f'{x:.4f}')
        _type(driver.find_element(By.CSS_SELECTOR, f'input[data-i="{i}"][data-axis="y"]'),
              f'{y:.4f}')
    _settle(driver)

    # The reference distance: two clicks and the measured length.
    driver.find_element(By.ID, 'tool-reference').click()
    ends = clicked[list(REFERENCE)]
    for uv in ends:
        _click(driver, uv)
    meters = float(np.hypot(*(road[REFERENCE[1]] - road[REFERENCE[0]])))
    _type(driver.find_element(By.ID, 'ref-m'), f'{meters:.4f}')
    # The region of interest: four vertices.
    driver.find_element(By.ID, 'tool-roi').click()
    for uv in ROI:
        _click(driver, uv)
    _settle(driver)
    summary = driver.find_element(By.ID, 'summary').text
    assert 'mode: pose_from_points' in summary and 'camera height 6.500 m' in summary
    ctod = re.search(r'ctod = ([0-9.]+)', summary)
    assert ctod and float(ctod.group(1)) == pytest.approx(1.0, abs=1e-4)
    assert driver.find_element(By.ID, 'roi-text').text.startswith('blobs.roi: [')
    assert not any('bad' in r.get_attribute('class') for r in _rows(driver))

    driver.find_element(By.ID, 'save').click()
    _settle(driver)
    saved = driver.find_element(By.ID, 'message')
    assert saved.get_attribute('data-kind') == 'ok', saved.text
    assert saved.text == 'saved: road.yaml, points.csv, roi.yaml'

    # The saved calibration maps the scene's truth points within 1 cm.
    cal = load_calibration(work / 'road.yaml')
    truth_pixels, truth_world = truth_points(16)
    x, y = cal.mapping.image_to_road(truth_pixels[:, 0], truth_pixels[:, 1])
    worst = float(np.max(np.hypot(x - truth_world[:, 0], y - truth_world[:, 1])))
    print(f'calibrate page in Chromium: worst truth point off by {worst * 100:.3f} cm, '
          f'ctod {cal.scale:.6f}')
    assert worst < 0.01
    assert cal.reference is not None and cal.scale == pytest.approx(1.0, abs=1e-4)
    pixels, world = read_points_csv(str(work / 'points.csv'))
    assert len(pixels) == len(targets)
    np.testing.assert_allclose(pixels, clicked, atol=0.006)
    np.testing.assert_allclose(world, road, atol=1e-4)
    roi = np.array(load_params_yaml(work / 'roi.yaml')['blobs.roi']).reshape(-1, 2)
    assert np.max(np.abs(roi - np.array(ROI))) <= 0.5 / ZOOM + 0.05

    # Drag point 3 by 12 CSS px (8 image px): the page marks it, and only it.
    driver.find_element(By.ID, 'tool-points').click()
    _click(driver, clicked[3], drag_by=(12, 0))
    _settle(driver)
    flags = ['bad' in r.get_attribute('class') for r in _rows(driver)]
    assert flags == [i == 3 for i in range(len(targets))]
    assert 'points that disagree: 3' in driver.find_element(By.ID, 'summary').text
    ARTEFACTS.mkdir(parents=True, exist_ok=True)
    assert driver.save_screenshot(str(ARTEFACTS / 'calibrate_page.png'))

    # A point without road x, y: Save refuses and writes nothing.
    text_before = (work / 'road.yaml').read_bytes()
    _click(driver, (320.0, 300.0))
    _settle(driver)
    driver.find_element(By.ID, 'save').click()
    _settle(driver)
    refused = driver.find_element(By.ID, 'message')
    assert refused.get_attribute('data-kind') == 'error'
    assert 'have no road x, y' in refused.text
    assert (work / 'road.yaml').read_bytes() == text_before
