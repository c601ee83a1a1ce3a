"""The browser pendant in a real headless Chromium (Debian's chromium + chromium-driver),
driven by Selenium, against a running `zenarm up`.

    python3 pendant_browser.py URL ZENARM_BINARY ENDPOINT SCREENSHOT.png

Checks, in order: the page loads and draws the arm; "Power on" and "Home" change the
robot's state; holding "X+" jogs the flange along +x; "Release control" hands control
over; while a joint move started from the command line runs, "EMERGENCY STOP" stops
the robot and the page says which input stopped it; a screenshot is not blank; release
and "Reset" clear the stop. Exits non-zero with the reason on the first failure.
"""

import json
import os
import subprocess
import sys
import tempfile
import time

from PIL import Image
from selenium import webdriver
from selenium.webdriver.chrome.service import Service
from selenium.webdriver.common.action_chains import ActionChains
from selenium.webdriver.common.by import By

URL, ZENARM, ENDPOINT, SHOT = sys.argv[1:5]


def fail(msg):
    print(f"FAIL: {msg}", file=sys.stderr)
    sys.exit(1)


def wait_for(what, pred, secs=10.0):
    end = time.monotonic() + secs
    last = None
    while time.monotonic() < end:
        try:
            last = pred()
            if last:
                return last
        except Exception as e:  # the page is still loading
            last = e
        time.sleep(0.05)
    fail(f"timed out after {secs} s waiting for {what} (last: {last!r})")


def view(driver):
    """The robot's state as the controller publishes it, read from the command line."""
    out = subprocess.run([ZENARM, "status", "--json", "--connect", ENDPOINT], capture_output=True, text=True, timeout=20)
    if out.returncode != 0:
        fail(f"zenarm status: {out.stderr}")
    return json.loads(out.stdout)["state"]


def text(driver, id_):
    return driver.find_element(By.ID, id_).text


def main():
    opts = webdriver.ChromeOptions()
    opts.binary_location = "/usr/bin/chromium"
    profile = tempfile.mkdtemp(prefix="zenarm-chromium-")
    for flag in [
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--disable-dev-shm-usage",
        "--window-size=1400,1100",
        f"--user-data-dir={profile}",
    ]:
        opts.add_argument(flag)
    driver = webdriver.Chrome(service=Service("/usr/bin/chromedriver"), options=opts)
    driver.set_page_load_timeout(20)
    try:
        run(driver)
    finally:
        driver.quit()


def run(driver):
    driver.get(URL)
    assert driver.title == "zenarm pendant", driver.title
    # The page streams views and draws the arm: 7 segments (base, 6 link frames, TCP).
    wait_for("the first views", lambda: driver.execute_script("return window.zenarmPendant.views") >= 3)
    wait_for("the live badge", lambda: text(driver, "link").startswith("live"))
    links = wait_for("the arm drawn", lambda: driver.execute_script("return document.getElementById('arm').dataset.links"))
    if links != "7":
        fail(f"the arm has {links} segments drawn, expected 7")
    # The arm's colour is on the canvas (a few hundred pixels at least).
    arm_pixels = driver.execute_script(
        """const c = document.getElementById('arm'), g = c.getContext('2d');
           const d = g.getImageData(0, 0, c.width, c.height).data; let n = 0;
           for (let i = 0; i < d.length; i += 4) if (d[i] === 0xf0 && d[i+1] === 0xb4 && d[i+2] === 0x29) n++;
           return n;"""
    )
    if arm_pixels < 300:
        fail(f"only {arm_pixels} pixels of the arm's colour on the canvas")
    v0, t0 = driver.execute_script("return window.zenarmPendant.views"), time.monotonic()
    time.sleep(2.0)
    rate = (driver.execute_script("return window.zenarmPendant.views") - v0) / (time.monotonic() - t0)
    print(f"page loaded: arm drawn ({arm_pixels} px), {rate:.1f} views/s, safety: {text(driver, 'safety')!r}")
    if rate < 5:
        fail(f"the page is updated only {rate:.1f} times a second")

    # Power and home from the page.
    if text(driver, "group") != "disabled":
        fail(f"a fresh controller should be disabled, the page says {text(driver, 'group')!r}")
    driver.find_element(By.ID, "power-on").click()
    wait_for("standby after Power on", lambda: text(driver, "group") == "standby" and text(driver, "power") == "on")
    if view(driver)["group"] != "standby":
        fail("the controller is not in standby after Power on")
    driver.find_element(By.ID, "home").click()
    wait_for("homed", lambda: text(driver, "homed") == "yes" and text(driver, "group") == "standby", 30)
    if not view(driver)["homed"]:
        fail("the controller is not homed after Home")
    if text(driver, "holder") != "pendant":
        fail(f"the pendant should hold control, the page says {text(driver, 'holder')!r}")
    print(f"power on, homed; holder {text(driver, 'holder')}; safety: {text(driver, 'safety')!r}")

    # Jog: hold X+ for 1 s at 50 mm/s.
    before = view(driver)["tcp_m"]
    button = driver.find_element(By.CSS_SELECTOR, "[data-jog='x+']")
    ActionChains(driver).click_and_hold(button).perform()
    wait_for("the jog to move the robot", lambda: text(driver, "group") == "moving", 5)
    time.sleep(1.0)
    ActionChains(driver).release(button).perform()
    wait_for("the jog to end", lambda: text(driver, "group") == "standby", 5)
    time.sleep(0.3)
    after = view(driver)["tcp_m"]
    dx, dy, dz = ((a - b) * 1e3 for a, b in zip(after, before))
    print(f"jog x+: dx {dx:.1f} mm, dy {dy:.2f} mm, dz {dz:.2f} mm")
    if not (20.0 < dx < 120.0) or abs(dy) > 1.0 or abs(dz) > 1.0:
        fail(f"jogging x+ for 1 s at 50 mm/s moved the flange by ({dx:.1f}, {dy:.2f}, {dz:.2f}) mm")

    # Hand control over, let the command line move the robot, stop it from the page.
    driver.find_element(By.ID, "release").click()
    wait_for("control released", lambda: text(driver, "holder") == "nobody", 5)
    move = subprocess.Popen(
        [ZENARM, "move-j", "60", "-20", "100", "0", "30", "0", "--speed", "0.1", "--connect", ENDPOINT],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        wait_for("the command-line move to run", lambda: text(driver, "group") == "moving", 10)
        time.sleep(0.5)
        moving = view(driver)
        speed = max(abs(v) for v in moving["velocities"])
        if speed < 1e-3:
            fail(f"the robot should be moving (joint speeds {moving['velocities']})")
        t_click = time.monotonic()
        driver.find_element(By.ID, "estop").click()
        wait_for("the page to show the stop", lambda: "stop" in driver.find_element(By.ID, "safety").get_attribute("class"), 5)
        t_shown = time.monotonic()
        wait_for("the stop", lambda: text(driver, "group") not in ("moving", "stopping"), 5)
        t_still = time.monotonic()
        in_page = wait_for("the page's own stop time", lambda: driver.execute_script("return window.zenarmPendant.estopShownMs"), 2)
        time.sleep(0.5)
        stopped = view(driver)
        out, err = move.communicate(timeout=15)
    finally:
        if move.poll() is None:
            move.kill()
    if stopped["latched"] is None or stopped["latched"]["cause"] != "emergency-stop":
        fail(f"the stop should be latched as an emergency stop: {stopped['latched']}")
    if max(abs(v) for v in stopped["velocities"]) > 1e-6:
        fail(f"the robot still moves after the e-stop: {stopped['velocities']}")
    if move.returncode == 0:
        fail(f"the command-line move should report the stop, it printed {out!r}")
    safety = text(driver, "safety")
    if safety != "Stopped: emergency stop pressed. Release the emergency stop, then press Reset.":
        fail(f"the safety banner should name the e-stop and the next step: {safety!r}")
    print(
        f"e-stop during a move: press → the page shows the stop {in_page:.0f} ms (in the page), "
        f"click → shown {1e3 * (t_shown - t_click):.0f} ms (through WebDriver), "
        f"→ at rest {1e3 * (t_still - t_click):.0f} ms; stopped ({stopped['group']}); page: {safety!r}; cli: {err.strip()!r}"
    )

    # A screenshot, checked not to be blank: many colours, much of it not background.
    driver.save_screenshot(SHOT)
    img = Image.open(SHOT).convert("RGB")
    w, h = img.size
    small = img.resize((w // 4, h // 4))
    pixels = [small.getpixel((x, y)) for y in range(small.height) for x in range(small.width)]
    colours = len(set(pixels))
    bg = max(set(pixels), key=pixels.count)
    share = sum(1 for p in pixels if sum(abs(a - b) for a, b in zip(p, bg)) > 30) / len(pixels)
    print(f"screenshot {SHOT}: {w}x{h}, {colours} colours, {share:.0%} not background")
    if colours < 50 or share < 0.10:
        fail("the screenshot looks blank")

    # Release the e-stop and reset from the page.
    driver.find_element(By.ID, "estop-release").click()
    wait_for("the e-stop released", lambda: "press Reset" in text(driver, "safety"), 5)
    driver.find_element(By.ID, "reset").click()
    # The e-stop (stop category 1) switched the drives off: after the reset they are off.
    wait_for("the reset", lambda: text(driver, "safety") == "Safe: drives off. Press Power on.", 5)
    if view(driver)["latched"] is not None:
        fail("the stop is still latched after Reset")
    print("released and reset: " + text(driver, "safety"))
    print("pendant: all checks passed")


if __name__ == "__main__":
    main()
