"""The viewer atnet serve gives at /, in a real browser (headless Chromium through Selenium and
chromedriver): it loads with nothing from the internet, draws the map, and clicking two frames
shows their relative AT — the numbers compared with `atnet query FILE A B --json` — also after
zooming and panning, and for a 3-D map's top view. Skips (saying why) without Chromium,
chromedriver or Selenium."""
import json
import math
import os
import shutil
import subprocess
import time

import pytest

from test_serve import CLI, DATA, Server

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
DRIVER = shutil.which("chromedriver") or "/usr/bin/chromedriver"
FUZZ_DATA = os.path.join(os.path.dirname(__file__), "..", "..", "fuzz", "data")

selenium = pytest.importorskip("selenium", reason="python3-selenium is not installed")
from selenium import webdriver  # noqa: E402
from selenium.webdriver.chrome.options import Options  # noqa: E402
from selenium.webdriver.chrome.service import Service  # noqa: E402
from selenium.webdriver.common.action_chains import ActionChains  # noqa: E402
from selenium.webdriver.common.by import By  # noqa: E402


@pytest.fixture(scope="module")
def browser():
    if not (os.path.exists(CHROMIUM) and os.path.exists(DRIVER)):
        pytest.skip("chromium and chromium-driver are not installed")
    o = Options()
    o.binary_location = CHROMIUM
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--window-size=1400,900",
              "--disable-dev-shm-usage"):
        o.add_argument(a)
    o.set_capability("goog:loggingPrefs", {"browser": "ALL", "performance": "ALL"})
    d = webdriver.Chrome(service=Service(DRIVER), options=o)
    yield d
    d.quit()


def wait_for(d, script, want=True, seconds=60):
    t0 = time.time()
    while time.time() - t0 < seconds:
        v = d.execute_script(script)
        if (v == want) if want is not True else bool(v):
            return v
        time.sleep(0.05)
    raise AssertionError("timed out waiting for: " + script)


def click_frame(d, name):
    canvas = d.find_element(By.ID, "canvas")
    x, y = d.execute_script("return window.atnetFramePosition(arguments[0])", name)
    left, top, w, h = d.execute_script(
        "const r = arguments[0].getBoundingClientRect(); return [r.left, r.top, r.width, r.height]", canvas)
    ActionChains(d).move_to_element_with_offset(canvas, x - left - w / 2, y - top - h / 2).click().perform()


def shown(d):
    """The numbers the page shows for the relative AT: full precision from the cells' data, and
    the text a person reads."""
    wait_for(d, "return document.getElementById('answer').dataset.ready === '1'")
    cells = d.execute_script("""
        const get = c => [...document.querySelectorAll(c)].map(e => [Number(e.dataset.value), e.textContent]);
        const el = document.getElementById('ellipse').dataset;
        return {mean: get('td.mean'), sigma: get('td.sigma'),
                ellipse: [Number(el.halfMajor), Number(el.halfMinor), Number(el.angle)],
                from: document.getElementById('rel-from').textContent,
                to: document.getElementById('rel-to').textContent};""")
    return cells


# The page's numbers against the command line's: equal to 1e-9 relative (not bitwise: once the
# viewer has asked for every frame's marginal, the service answers a pair's diagonal blocks from
# the inverse subset rather than from solves, two exact routes that round differently, at 1e-13).
def check_against_cli(cells, path, a, b):
    want = json.loads(subprocess.run([CLI, "query", path, a, b, "--json"], capture_output=True,
                                     text=True, check=True).stdout)
    assert (cells["from"], cells["to"]) == (a, b)
    assert [v for v, _ in cells["mean"]] == pytest.approx(want["mean"], rel=1e-9, abs=1e-12)
    assert [v for v, _ in cells["sigma"]] == pytest.approx(want["sigma"], rel=1e-9, abs=1e-12)
    e = want["ellipse"]
    assert cells["ellipse"] == pytest.approx([e["half_major"], e["half_minor"], e["angle"]], rel=1e-9, abs=1e-12)
    for (v, text), w in zip(cells["mean"], want["mean"]):  # what a person reads: 6 digits
        assert float(text) == pytest.approx(w, rel=1e-5, abs=1e-9)


def test_clicking_two_frames_shows_their_relative_at(browser, tmp_path):
    path = os.path.join(DATA, "manhattan400.g2o")
    s = Server(path, os.path.join(FUZZ_DATA, "cube.g2o"))
    try:
        d = browser
        d.get(s.url + "/")
        wait_for(d, "return document.body.dataset.loaded", "manhattan400")
        # nothing but the service was asked for (no CDN, no fonts from elsewhere)
        urls = [json.loads(m["message"])["message"].get("params", {}).get("request", {}).get("url", "")
                for m in d.get_log("performance")]
        assert [u for u in urls if u and not u.startswith(s.url)] == []
        errors = [m for m in d.get_log("browser") if m["level"] == "SEVERE"]
        assert errors == []
        assert "400 frames, 424 ATs" in d.find_element(By.ID, "title").text
        # the canvas shows the map (something drawn: many coloured pixels)
        drawn = d.execute_script("""
            const c = document.getElementById('canvas'), g = c.getContext('2d');
            const px = g.getImageData(0, 0, c.width, c.height).data; let n = 0;
            for (let i = 3; i < px.length; i += 4) n += px[i] > 0; return n;""")
        assert drawn > 5000
        click_frame(d, "0")
        click_frame(d, "399")
        check_against_cli(shown(d), path, "0", "399")
        # The drawn ellipse: the answer's, turned from frame 0's axes into the world's (2-D: its
        # angle plus frame 0's heading; the canvas's y points down), at the view's scale.
        want = json.loads(subprocess.run([CLI, "query", path, "0", "399", "--json"], capture_output=True,
                                         text=True, check=True).stdout)["ellipse"]
        solved = json.loads(subprocess.run([CLI, "solve", path, "--covariances", "--json"],
                                           capture_output=True, text=True, check=True).stdout)
        yaw0 = solved["marginals"][0]["pose"][2]
        drawn = d.execute_script("return window.atnetDrawnEllipse")
        assert drawn["rx"] == pytest.approx(want["half_major"] * drawn["scale"], rel=1e-8)
        assert drawn["ry"] == pytest.approx(want["half_minor"] * drawn["scale"], rel=1e-8)
        turn = math.remainder(drawn["rotation"] + (want["angle"] + yaw0), math.pi)
        assert abs(turn) < 1e-8, (drawn, want, yaw0)
        d.save_screenshot(str(tmp_path / "viewer.png"))
        if os.environ.get("ATNET_VIEWER_SCREENSHOT"):
            shutil.copy(tmp_path / "viewer.png", os.environ["ATNET_VIEWER_SCREENSHOT"])
        # Zoom in (the wheel) and pan (a drag): frames move on the screen, clicks still pick them.
        before = d.execute_script("return window.atnetFramePosition('120')")
        canvas = d.find_element(By.ID, "canvas")
        d.execute_script("""arguments[0].dispatchEvent(new WheelEvent('wheel',
            {deltaY: -400, clientX: 300, clientY: 300, bubbles: true, cancelable: true}));""", canvas)
        ActionChains(d).move_to_element(canvas).click_and_hold().move_by_offset(60, 40).release().perform()
        after = d.execute_script("return window.atnetFramePosition('120')")
        assert abs(after[0] - before[0]) + abs(after[1] - before[1]) > 20
        for a, b in (("120", "140"), ("17", "250")):
            x, y = d.execute_script("return window.atnetFramePosition(arguments[0])", a)
            if not (0 < x < 1000 and 40 < y < 750):
                d.find_element(By.ID, "reset").click()
            click_frame(d, a)
            click_frame(d, b)
            check_against_cli(shown(d), path, a, b)
        # a 3-D map: the top view, and the relative AT of two of its frames
        d.get(s.url + "/?map=cube")
        wait_for(d, "return document.body.dataset.loaded", "cube")
        assert "top view" in d.find_element(By.ID, "title").text
        click_frame(d, "0")
        click_frame(d, "2")
        cells = shown(d)
        want = json.loads(subprocess.run([CLI, "query", os.path.join(FUZZ_DATA, "cube.g2o"), "0", "2", "--json"],
                                         capture_output=True, text=True, check=True).stdout)
        assert [v for v, _ in cells["mean"]] == pytest.approx(want["mean"], rel=1e-9, abs=1e-12)
    finally:
        s.stop()
