"""`warpvol explore` in a real browser: Debian's chromium and chromedriver, headless, through selenium.

The test starts `warpvol explore --no-browser` on a free port, waits for the first frame (and its
work-map overlay), changes the method (image and readouts change, the option controls follow the
method), opens a second tab (its own session), adds a TF point by a click and drags it (the image
changes each time), orbits by dragging the image (draft frames while the pointer moves, the full size on
release) and zooms with the wheel, uploads a bad file and a good one and loads a bad path (the
loader's message on the page, the server still serving), and stops the server. Every step waits for a
condition with a generous timeout; nothing races a fixed sleep. The latency and drag frame rate are
printed (run with -s), not asserted.
Skips, saying why, without chromium, chromedriver or selenium. With WARPVOL_EXPLORE_SCREENSHOT=PATH
it shows the bundled CT head at 256 pixels and saves a screenshot there (docs/explore.png).
"""

import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

WAIT = 240.0  # seconds for any one condition: a cold kernel cache compiles first
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
DRIVER = shutil.which("chromedriver")

# Elements matching "A B ..." anywhere: each part a CSS selector, descendant through panel's shadow roots
DEEP = """
function walk(root, sel, out) {
  root.querySelectorAll(sel).forEach(e => out.push(e));
  root.querySelectorAll('*').forEach(e => { if (e.shadowRoot) walk(e.shadowRoot, sel, out); });
  return out;
}
let hosts = [document];
for (const sel of arguments[0].split(' ')) {
  const found = [];
  for (const h of hosts) {
    walk(h, sel, found);
    if (h.shadowRoot) walk(h.shadowRoot, sel, found);
  }
  hosts = found;
}
const what = arguments[1];  // null: the elements; "text": their text; else that attribute
return what ? hosts.map(e => what === "text" ? e.innerText : e.getAttribute(what)) : hosts;
"""

# Change a <select> (arguments[0]) to arguments[1] and resolve with the milliseconds until the image
# (arguments[2], the one <img> the page keeps) gets a new src: a MutationObserver in the page, so
# selenium's own round trips are out and no polling loads the browser
LATENCY = """
const [sel, value, img, done] = arguments;
const t0 = performance.now();
const obs = new MutationObserver(() => { obs.disconnect(); done(performance.now() - t0); });
obs.observe(img, {attributes: true, attributeFilter: ["src"]});
sel.value = value;
sel.dispatchEvent(new Event("change", {bubbles: true}));
"""

# Count the image's src changes from now on (window._wvFrames), for the frame rate of a drag
COUNT_FRAMES = """
const img = arguments[0];
window._wvFrames = [];
if (window._wvObs) window._wvObs.disconnect();
window._wvObs = new MutationObserver(() => window._wvFrames.push(performance.now()));
window._wvObs.observe(img, {attributes: true, attributeFilter: ["src"]});
"""


def _wait(what, cond, timeout=WAIT):
    from selenium.common.exceptions import StaleElementReferenceException

    t0 = time.monotonic()
    while True:
        try:
            value = cond()
        except StaleElementReferenceException:  # panel re-rendered the element: look again
            value = None
        if value:
            return value
        if time.monotonic() - t0 > timeout:
            raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}")
        time.sleep(0.1)  # polling interval only: every step waits for its condition


@pytest.fixture
def server(tmp_path):
    if CHROMIUM is None or DRIVER is None:
        pytest.skip("needs Debian's chromium and chromium-driver (apt-get install -y chromium chromium-driver)")
    pytest.importorskip("selenium", reason="needs selenium (pip install selenium)")
    pytest.importorskip("panel", reason="needs panel (a default dependency of warpvol)")
    from warpvol.explorer.server import free_port

    shot = os.environ.get("WARPVOL_EXPLORE_SCREENSHOT")
    port = free_port()
    args = [sys.executable, "-m", "warpvol.cli", "explore", "--no-browser", "--port", str(port)]
    if shot:
        args += ["--size", "256"]  # the bundled CT head, as a teacher sees it
    else:
        n = 24
        z, y, x = np.mgrid[0:n, 0:n, 0:n].astype(np.float64)
        ball = np.clip(1.0 - np.sqrt((x - 11.5) ** 2 + (y - 9.5) ** 2 + (z - 12.5) ** 2) / 11.0, 0.0, 1.0)
        path = tmp_path / "ball.npy"
        np.save(path, ball * (0.5 + 0.5 * (x / n)))  # not symmetric: another method gives another image
        args += [str(path), "--size", "48"]
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)
    lines = []

    def url():
        line = proc.stdout.readline()
        lines.append(line)
        return line.split(" at ")[1].split()[0] if " at http://" in line else (proc.poll() is not None and "dead")

    found = _wait("the server's URL line", url)
    assert found != "dead", "".join(lines)
    assert found == f"http://127.0.0.1:{port}/"  # 127.0.0.1 only unless --host
    yield proc, found, tmp_path, shot
    os.killpg(proc.pid, signal.SIGINT)
    try:
        proc.wait(30)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(30)


@pytest.fixture
def browser(server):
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--window-size=1400,1000"):
        opts.add_argument(a)
    drv = webdriver.Chrome(service=Service(DRIVER), options=opts)  # the system driver: no download
    yield drv
    drv.quit()


def test_explore_page(server, browser):
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.keys import Keys
    from selenium.webdriver.support.ui import Select

    proc, url, tmp_path, shot = server
    d = browser

    def find(sel, what=None):
        return d.execute_script(DEEP, sel, what)

    def one(sel):
        return _wait(f"element {sel}", lambda: (find(sel) or [None])[0])

    def image_src():
        src = find(".wv-image img", "src")
        return src[0] if src else None

    def readout():
        ro = find(".wv-ro", "text")
        return ro[0] if ro else ""

    def select(css, value):
        _wait(f"{css} to take {value}", lambda: Select(one(f"{css} select")).select_by_visible_text(value) or True)

    def latency(css, value):
        # browser-side: select change -> new image src; minus the frame's render seconds
        ms = d.execute_async_script("const f = () => {" + LATENCY + "}; f.apply(null, arguments);",
                                    one(f"{css} select"), value, one(".wv-image img"))
        _wait("the new readouts", lambda: f"/ {value}" in readout() or readout().startswith(value))
        secs = float(readout().split(" s ")[0].split()[-1])
        return ms, secs * 1e3

    d.get(url)
    # 1. the first frame: an image and its readouts, then its RMSE
    src0 = _wait("the first image", lambda: (image_src() or "").startswith("data:image/png") and image_src())
    _wait("the first RMSE", lambda: "RMSE" in readout() and "pending" not in readout())
    ro0 = readout()
    assert ro0.startswith("raycast")
    rmse0 = float(ro0.split("RMSE ")[1].split()[0])
    assert 0.0 <= rmse0 < 0.05  # raycast against its own step/4 refinement: small (0.003 on the CT)
    assert find(".wv-opt-shading") and not find(".wv-opt-opacity_correction")
    # the early-termination work map of the ray caster (trace=True), beside the image
    _wait("the work map", lambda: "work map" in " ".join(find(".wv-ov", "text"))
          and (find(".wv-overlay-image img", "src") or [""])[0].startswith("data:image/png"))

    # 2. another method: the image and readouts change, and so do the option controls
    t_change = time.monotonic()
    select(".wv-method", "slicing2d")
    _wait("a slicing2d frame", lambda: readout().startswith("slicing2d") and image_src() != src0)
    browser_latency = time.monotonic() - t_change
    ro1, src1 = readout(), image_src()
    seconds1 = float(ro1.split(" s ")[0].split()[-1])
    overhead_ms = float(find(".wv-overhead", "text")[0])
    print(f"control change -> new image in the browser: {browser_latency * 1e3:.0f} ms, render {seconds1 * 1e3:.0f} ms, "
          f"server overhead {overhead_ms:.0f} ms")
    assert ro1 != ro0 and src1 != src0
    _wait("the slicing2d options", lambda: find(".wv-opt-opacity_correction") and not find(".wv-opt-shading"))
    _wait("the slicing2d RMSE", lambda: "pending" not in readout())
    # latency of a control change without a rebuilt panel (model), measured in the page: reported only
    for model in ("absorption", "emission_absorption", "absorption", "emission_absorption"):
        ms, render_ms = latency(".wv-opt-model", model)
        print(f"model -> {model}: new image after {ms:.0f} ms in the page, render {render_ms:.0f} ms, "
              f"latency beyond the render {ms - render_ms:.0f} ms")
    # ... and of a method change, which also rebuilds the option controls (reported only)
    from warpvol.explorer.controller import option_fields

    for method in ("shearwarp", "slicing2d"):
        ms, render_ms = latency(".wv-method", method)
        # its controls follow the image: wait for them, so the next change is not queued behind them
        names = [f.name for f in option_fields(method)]
        _wait(f"the {method} options", lambda: all(find(f".wv-opt-{n}") for n in names))
        print(f"method -> {method}: new image after {ms:.0f} ms in the page, render {render_ms:.0f} ms, "
              f"latency beyond the render {ms - render_ms:.0f} ms, server overhead "
              f"{float(find('.wv-overhead', 'text')[0]):.0f} ms")
    _wait("the slicing2d options again", lambda: find(".wv-opt-opacity_correction") and not find(".wv-opt-shading"))

    # two tabs are two sessions: a new tab starts at raycast, the first keeps slicing2d
    first = d.current_window_handle
    d.switch_to.new_window("tab")
    d.get(url)
    _wait("the second tab's first frame", lambda: readout().startswith("raycast") and image_src())
    d.close()
    d.switch_to.window(first)
    assert readout().startswith("slicing2d")  # this session kept its method

    # 3. a click on the TF plot adds a control point: the TF changes, so does the image
    src1 = image_src()
    canvas = one(".wv-tf .bk-Canvas")
    ActionChains(d).move_to_element_with_offset(canvas, 20, -10).click().perform()
    _wait("a frame of the edited TF", lambda: image_src() not in (src1, None))
    src2 = image_src()
    # ... and dragging that point (it lies under the pointer) moves it: another TF, another image
    ActionChains(d).move_to_element_with_offset(canvas, 20, -10).click_and_hold().move_by_offset(15, -25) \
        .move_by_offset(15, -25).release().perform()
    _wait("a frame of the dragged TF point", lambda: image_src() not in (src2, None))
    src2 = image_src()

    # 4. orbit by dragging the image: draft frames while it moves (smaller), the full size on release
    def view():
        return [float(v) for v in find(".wv-view", "text")[0].replace("az", "").replace("el", "")
                .replace("zoom", "").split()]

    img = one(".wv-image img")
    az0, el0, zoom0 = view()
    size_full = re.search(r"(\d+)\u00d7\1", readout()).group(0)  # "48x48": the full size
    d.execute_script(COUNT_FRAMES, img)
    chain = ActionChains(d).move_to_element(img).click_and_hold()
    for _ in range(20):
        chain = chain.move_by_offset(3, 1).pause(0.05)
    t_drag = time.monotonic()
    chain.perform()
    drag_s = time.monotonic() - t_drag
    _wait("a draft frame of the drag", lambda: "(dragging)" in readout())
    assert size_full not in readout()  # drafts are smaller
    frames = d.execute_script("return window._wvFrames.length")
    ActionChains(d).release().perform()
    _wait("the full-size frame on release", lambda: "(dragging)" not in readout() and view()[0] != az0)
    az1, el1, _ = view()
    # 20 moves of (3, 1) px: azimuth -0.5 deg/px * 60 px = -30, elevation +0.5 * 20 = +10; tolerance: the
    # press point (the element's centre) may round by a pixel each way (0.5 deg), plus the readout's 0.05
    assert abs((az1 - az0) - (-30.0)) <= 0.55 and abs((el1 - el0) - 10.0) <= 0.55, (az0, az1, el0, el1)
    print(f"drag: {frames} frames in {drag_s:.2f} s of pointer moves ({frames / drag_s:.1f} fps at the drag size)")
    # the wheel zooms: one notch away from the user zooms out by 1.1
    from selenium.webdriver.common.actions.wheel_input import ScrollOrigin

    ActionChains(d).scroll_from_origin(ScrollOrigin.from_element(img), 0, 100).perform()
    _wait("the zoomed frame", lambda: abs(view()[2] - zoom0 / 1.1) < 0.006)  # readout rounds to 0.01
    assert size_full in readout()

    if shot:
        Path(shot).parent.mkdir(parents=True, exist_ok=True)
        d.save_screenshot(shot)

    # 5. an upload that does not load: the loader's message on the page; then one that does
    bad_up = tmp_path / "broken_upload.npy"
    bad_up.write_bytes(b"not numpy either")
    one(".wv-upload input").send_keys(str(bad_up))
    err = _wait("the upload's error", lambda: (find(".wv-error", "text") or [None])[0])
    assert "could not load the upload broken_upload.npy" in err
    assert proc.poll() is None
    if not shot:
        one(".wv-upload input").send_keys(str(tmp_path / "ball.npy"))
        _wait("the uploaded volume", lambda: "loaded the upload ball.npy" in " ".join(find(".wv-ok", "text")))

    # 6. a bad path: the loader's message on the page, and the server still renders
    bad = tmp_path / "broken.npy"
    bad.write_bytes(b"this is not a numpy file")
    box = one(".wv-path input")
    box.send_keys(str(bad), Keys.ENTER)
    _wait("the load button", lambda: one(".wv-load button").click() or True)
    err = _wait("the loader's error", lambda: (find(".wv-error", "text") or [None])[0])
    assert "could not load" in err and "broken.npy" in err
    assert proc.poll() is None
    select(".wv-method", "shearwarp")
    _wait("a shear-warp frame after the error", lambda: readout().startswith("shearwarp") and image_src() != src2)
    assert proc.poll() is None
