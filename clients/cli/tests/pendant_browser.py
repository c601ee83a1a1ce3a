"""The browser pendant in a real headless Chromium (Debian's chromium + chromium-driver),
driven by Selenium, against a running `zenarm up`.

    python3 pendant_browser.py URL ZENARM_BINARY ENDPOINT SCREENSHOT.png

Checks, in order: the page loads and draws the arm; the EMERGENCY STOP and the safety
banner are on screen without scrolling, and still after scrolling to the bottom, at 390,
820 and 1280 px wide (the button's red counted in screenshots, saved beside SCREENSHOT as
-390/-820/-1280); "Power on" and "Home" change the robot's state, and Home on a homed arm
asks first (Cancel moves nothing); with the enabling device held (one finger, touch) a
held joint-jog button (another finger) moves only that joint, and without it a T1 jog is
refused; lifting the enabling finger stops a running jog with its cause; with Shift held
as the enabling device, Reset clears that stop and AUTO is chosen; X+ jogs the TCP along
+x in the base frame, Z+ along the tool's own z in the tool frame; a program is loaded from programs/, checked (its four
problems listed with their lines), and a pasted one run, paused and resumed from the page
with the current line advancing; while a joint move started from the command line runs,
"EMERGENCY STOP" stops the robot and the page says which input stopped it, in the stop's
colour; a screenshot is not blank; release and "Reset" clear the stop. Exits non-zero with
the reason on the first failure.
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
from selenium.webdriver.common.actions import interaction
from selenium.webdriver.common.actions.action_builder import ActionBuilder
from selenium.webdriver.common.by import By
from selenium.webdriver.common.keys import Keys

URL, ZENARM, ENDPOINT, SHOT = sys.argv[1:5]


def fail(msg):
    print(f"FAIL: {msg}", file=sys.stderr)
    sys.exit(1)


def wait_for(what, pred, secs=10.0, detail=None):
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
    fail(f"timed out after {secs} s waiting for {what} (last: {last!r}){'; ' + detail() if detail else ''}")


def view(driver):
    """The robot's state as the controller publishes it, read from the command line."""
    out = subprocess.run([ZENARM, "status", "--json", "--connect", ENDPOINT], capture_output=True, text=True, timeout=20)
    if out.returncode != 0:
        fail(f"zenarm status: {out.stderr}")
    return json.loads(out.stdout)["state"]


def click(driver, id_):
    """Clicks a button by id, scrolled to the middle of the window first (not under the
    sticky top bar)."""
    el = driver.find_element(By.ID, id_)
    driver.execute_script("arguments[0].scrollIntoView({block: 'center'})", el)
    el.click()


def hold_jog(driver, selector, secs):
    """Holds a jog button for `secs` with the mouse; the TCP (m) before and after."""
    before = view(driver)["tcp_m"]
    button = driver.find_element(By.CSS_SELECTOR, selector)
    ActionChains(driver).click_and_hold(button).perform()
    wait_for(f"the jog {selector} to move the robot", lambda: text(driver, "group") == "moving", 5)
    time.sleep(secs)
    ActionChains(driver).release(button).perform()
    wait_for(f"the jog {selector} to end", lambda: text(driver, "group") == "standby", 5)
    time.sleep(0.3)
    return before, view(driver)["tcp_m"]


def view_msg():
    """The whole state message (state, stops, safety), from the command line."""
    out = subprocess.run([ZENARM, "status", "--json", "--connect", ENDPOINT], capture_output=True, text=True, timeout=20)
    if out.returncode != 0:
        fail(f"zenarm status: {out.stderr}")
    return json.loads(out.stdout)


def text(driver, id_):
    return driver.find_element(By.ID, id_).text


def shot_path(suffix):
    stem, ext = os.path.splitext(SHOT)
    return f"{stem}-{suffix}{ext}"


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
        "--window-size=1280,1000",
        "--force-device-scale-factor=1",
        f"--user-data-dir={profile}",
    ]:
        opts.add_argument(flag)
    driver = webdriver.Chrome(service=Service("/usr/bin/chromedriver"), options=opts)
    driver.set_page_load_timeout(20)
    try:
        run(driver)
    finally:
        driver.quit()


def estop_on_screen(driver, width):
    """At `width` px: the e-stop and the banner inside the viewport, before and after
    scrolling to the bottom; the button's red counted in a screenshot."""
    driver.set_window_size(width, 900)
    time.sleep(0.4)
    inner_w = driver.execute_script("return window.innerWidth")
    if abs(inner_w - width) > 20:
        # The window includes no chrome in headless mode; a different width means the
        # size was not applied.
        fail(f"the window is {inner_w} px wide, asked for {width}")
    for scroll in ("top", "bottom"):
        driver.execute_script("window.scrollTo(0, arguments[0] === 'top' ? 0 : document.body.scrollHeight)", scroll)
        time.sleep(0.25)
        r = driver.execute_script(
            """const v = (id) => { const b = document.getElementById(id).getBoundingClientRect();
                 return [b.left, b.top, b.right, b.bottom]; };
               return { estop: v('estop'), safety: v('safety'), w: innerWidth, h: innerHeight,
                        scrolled: scrollY, page: document.body.scrollHeight };"""
        )
        for name in ("estop", "safety"):
            left, top, right, bottom = r[name]
            if not (left >= 0 and top >= 0 and right <= r["w"] + 0.5 and bottom <= r["h"] + 0.5 and right - left > 40):
                fail(f"at {width} px ({scroll}, scrolled {r['scrolled']} of {r['page']}): the {name} is at {r[name]}, outside the {r['w']}x{r['h']} viewport")
        path = shot_path(str(width) if scroll == "top" else f"{width}-scrolled")
        driver.save_screenshot(path)
        img = Image.open(path).convert("RGB")
        left, top, right, bottom = (int(round(x)) for x in r["estop"])
        box = img.crop((left + 2, top + 2, right - 2, bottom - 2))
        raw = box.tobytes()
        px = [tuple(raw[i:i + 3]) for i in range(0, len(raw), 3)]
        red = sum(1 for (a, b, c) in px if a > 150 and b < 60 and c < 60) / max(1, len(px))
        if red < 0.4:
            fail(f"at {width} px ({scroll}): only {red:.0%} of the e-stop's box is its red in the screenshot {path}")
        if scroll == "bottom" and r["page"] <= r["h"]:
            print(f"  (at {width} px the page fits without scrolling)")
    print(f"e-stop and banner on screen at {width} px (top and scrolled to the bottom of {r['page']} px)")
    return shot_path(str(width))


def touch(driver, steps):
    """Multi-touch in one action sequence: `steps` is a list of (finger, what, target) with
    what `down` (on the element `target`), `up`, or `pause` (target: seconds, all fingers)."""
    a = ActionBuilder(driver)
    fingers = {}
    for finger, _, _ in steps:
        if finger is not None and finger not in fingers:
            fingers[finger] = a.add_pointer_input(interaction.POINTER_TOUCH, f"finger{finger}")
    for finger, what, target in steps:
        if what == "pause":
            for f in fingers.values():
                f.create_pause(target)
            continue
        for k, f in fingers.items():
            if k != finger:
                for _ in range(2 if what == "down" else 1):
                    f.create_pause(0)  # one tick per action of the finger that acts
            elif what == "down":
                f.create_pointer_move(origin=target)
                f.create_pointer_down(button=0)
            else:
                f.create_pointer_up(0)
    a.perform()


def run(driver):
    driver.get(URL)
    assert driver.title == "zenarm pendant", driver.title
    # The page streams views and draws the arm: 7 links (base to TCP) as shaded cylinders.
    wait_for("the first views", lambda: driver.execute_script("return window.zenarmPendant.views") >= 3)
    wait_for("the live badge", lambda: text(driver, "link").startswith("live"))
    links = wait_for("the arm drawn", lambda: driver.execute_script("return document.getElementById('arm').dataset.links"))
    if links != "7":
        fail(f"the arm has {links} links drawn, expected 7")
    # The arm's amber, shaded, is on the canvas (link volumes, not a line: thousands of px).
    arm_pixels = driver.execute_script(
        """const c = document.getElementById('arm'), g = c.getContext('2d');
           const d = g.getImageData(0, 0, c.width, c.height).data; let n = 0;
           for (let i = 0; i < d.length; i += 4) {
             const r = d[i], gr = d[i+1], b = d[i+2];
             if (r > 90 && gr > 0.55 * r && gr < 0.85 * r && b < 0.3 * r) n++; }
           return n;"""
    )
    if arm_pixels < 3000:
        fail(f"only {arm_pixels} pixels of the arm's colour on the canvas")
    v0, t0 = driver.execute_script("return window.zenarmPendant.views"), time.monotonic()
    time.sleep(2.0)
    rate = (driver.execute_script("return window.zenarmPendant.views") - v0) / (time.monotonic() - t0)
    print(f"page loaded: arm drawn ({arm_pixels} px of it), {rate:.1f} views/s, safety: {text(driver, 'safety')!r}")
    if rate < 5:
        fail(f"the page is updated only {rate:.1f} times a second")
    if not text(driver, "enable-state").startswith("not held here"):
        fail(f"the page's enabling device should start not held: {text(driver, 'enable-state')!r}")

    # The e-stop and the banner at a phone's, a tablet's and a desktop's width.
    for w in (390, 820, 1280):
        estop_on_screen(driver, w)
    driver.set_window_size(1280, 1000)
    driver.execute_script("window.scrollTo(0, 0)")

    # Power and home from the page.
    if text(driver, "group") != "disabled":
        fail(f"a fresh controller should be disabled, the page says {text(driver, 'group')!r}")
    click(driver, "power-on")
    wait_for("standby after Power on", lambda: text(driver, "group") == "standby" and text(driver, "power") == "on")
    click(driver, "home")
    wait_for("homed", lambda: text(driver, "homed") == "yes" and text(driver, "group") == "standby", 30)
    if not view(driver)["homed"]:
        fail("the controller is not homed after Home")
    if text(driver, "holder") != "pendant":
        fail(f"the pendant should hold control, the page says {text(driver, 'holder')!r}")
    if not text(driver, "config").startswith("shoulder "):
        fail(f"the configuration in words: {text(driver, 'config')!r}")
    bars = driver.execute_script("return [...document.querySelectorAll('.limit')].map(b => Number(b.dataset.fraction))")
    if len(bars) != 6 or not all(0.0 < f < 1.0 for f in bars):
        fail(f"six joint-limit bars inside their ranges: {bars}")
    print(f"power on, homed; {text(driver, 'config')}; limit bars {[round(f, 2) for f in bars]}")

    # Home again on a homed arm: the page asks first; Cancel moves nothing.
    q_before = view(driver)["joints"]
    click(driver, "home")
    wait_for("the confirmation", lambda: driver.execute_script("return document.getElementById('confirm').open"), 3)
    click(driver, "confirm-no")
    time.sleep(0.8)
    if text(driver, "message") != "home: not moved" or view(driver)["joints"] != q_before:
        fail(f"Cancel should move nothing: {text(driver, 'message')!r}")
    print("Home on a homed arm asked first; Cancel moved nothing")

    # A jog in T1 without the page's enabling device held is refused, and nothing moves.
    q0 = view(driver)["joints"]
    j2 = driver.find_element(By.CSS_SELECTOR, "[data-jjog='1+']")
    ActionChains(driver).click_and_hold(j2).perform()
    time.sleep(0.6)
    ActionChains(driver).release(j2).perform()
    refused = text(driver, "message")
    if "hold the enabling device" not in refused or view(driver)["joints"] != q0:
        fail(f"a T1 jog without the enabling device: refused and still: {refused!r}")
    print(f"T1 jog without the enabling device: {refused!r}")

    # One multi-touch sequence (the fingers stay down only within one): with the enabling
    # device held by finger 0, finger 1 holds J2+ for 1 s (20 % = 9 °/s) and lets go (the
    # jog ends in standby), then holds J1+; after 0.8 s finger 0 lets go of the enabling
    # device with J1+ still held.
    enable = driver.find_element(By.ID, "enable")
    j1 = driver.find_element(By.CSS_SELECTOR, "[data-jjog='0+']")
    stops0 = len(view_msg()["stops"])
    touch(driver, [
        (0, "down", enable), (None, "pause", 0.3),
        (1, "down", j2), (None, "pause", 1.0), (1, "up", None), (None, "pause", 1.0),
        (1, "down", j1), (None, "pause", 0.8), (0, "up", None), (None, "pause", 1.0), (1, "up", None),
    ])
    wait_for("at rest", lambda: text(driver, "group") not in ("moving", "stopping"), 5)
    time.sleep(0.3)
    m = view_msg()
    q1 = m["state"]["joints"]
    moved = [(a - b) * 57.29577951308232 for a, b in zip(q1, q0)]
    new_stops = [s["cause"]["cause"] for s in m["stops"][stops0:]]
    print("joint jogs J2+ then J1+: moved " + ", ".join(f"J{k + 1} {x:+.3f}°" for k, x in enumerate(moved)) + f"; stops since: {new_stops}")
    if not (4.0 < moved[1] < 20.0) or not (1.0 < moved[0] < 15.0) or any(abs(x) > 0.01 for x in moved[2:]):
        fail(f"J2+ for 1 s and J1+ for 0.8 s at 9 °/s should move only joints 2 and 1: {moved}")
    latched = m["state"]["latched"]
    if latched is None or latched["cause"] != "enabling-released" or new_stops != ["enabling-released"]:
        fail(f"letting go of the enabling device stops the J1 jog (and the released J2 jog was no stop): {latched}, {new_stops}")
    print("enabling finger lifted mid-jog: stopped with cause enabling-released; the released J2 jog was not a stop")

    # Shift as the enabling device: held, Reset clears the stop and AUTO is chosen; let go
    # in AUTO, where the enabling device does not count.
    ActionChains(driver).key_down(Keys.SHIFT).perform()
    wait_for("Shift held as the enabling device", lambda: view(driver)["inputs"]["enabling"] == "enabled", 3)
    click(driver, "reset")
    wait_for("the reset", lambda: view(driver)["latched"] is None, 5)
    click(driver, "mode-auto")
    wait_for("AUTO", lambda: text(driver, "mode") == "AUTO", 5)
    ActionChains(driver).key_up(Keys.SHIFT).perform()
    wait_for("Shift let go", lambda: view(driver)["inputs"]["enabling"] == "released", 3)
    if text(driver, "group") == "disabled":
        click(driver, "power-on")
        wait_for("standby", lambda: text(driver, "group") == "standby", 5)
    print(f"Shift held: reset and AUTO; let go: {text(driver, 'safety')!r}")

    # Cartesian jog in the base frame (AUTO): X+ for 1 s at 20 % of 250 mm/s.
    driver.find_element(By.CSS_SELECTOR, "input[name=jog-frame][value=base]").click()
    before, after = hold_jog(driver, "[data-jog='x+']", 1.0)
    dx, dy, dz = ((a - b) * 1e3 for a, b in zip(after, before))
    print(f"jog x+ (base frame, 50 mm/s): dx {dx:.1f} mm, dy {dy:.2f} mm, dz {dz:.2f} mm")
    if not (20.0 < dx < 120.0) or abs(dy) > 1.0 or abs(dz) > 1.0:
        fail(f"jogging x+ for 1 s at 50 mm/s moved the flange by ({dx:.1f}, {dy:.2f}, {dz:.2f}) mm")

    # Cartesian jog in the tool frame: Z+ moves the TCP along the tool's own z axis.
    click(driver, "trail-clear")
    driver.find_element(By.CSS_SELECTOR, "input[name=jog-frame][value=tool]").click()
    z_tool = driver.execute_script("return window.zenarmPendant.tcpAxes[2]")
    before, after = hold_jog(driver, "[data-jog='z+']", 0.6)
    d = [(a - b) * 1e3 for a, b in zip(after, before)]
    along = sum(x * z for x, z in zip(d, z_tool))
    across = sum((x - along * z) ** 2 for x, z in zip(d, z_tool)) ** 0.5
    print(f"jog z+ (tool frame): {along:.1f} mm along the tool's z {[round(z, 3) for z in z_tool]}, {across:.2f} mm across it")
    if not (10.0 < along < 80.0) or across > 1.0:
        fail(f"jogging the tool's z+ moved the TCP {along:.1f} mm along it and {across:.2f} mm across")

    # The program view: load the example with four problems, check it.
    options = driver.execute_script("return [...document.getElementById('prog-list').options].map(o => o.value)")
    if "four-problems.ngc" not in options:
        fail(f"programs/ is listed: {options}")
    driver.execute_script("document.getElementById('prog-list').value = 'four-problems.ngc'")
    click(driver, "prog-load")
    wait_for("the program loaded", lambda: "loaded" in text(driver, "prog-status"), 5)
    click(driver, "prog-check")
    problems = wait_for("the check's problems", lambda: driver.execute_script("return window.zenarmPendant.problems.length ? window.zenarmPendant.problems : null"), 20)
    lines = [p["line"] for p in problems]
    kinds = [p["kind"] for p in problems]
    shown = driver.execute_script("return [...document.querySelectorAll('#prog-problems li')].map(li => li.textContent)")
    marked = driver.execute_script("return [...document.querySelectorAll('#prog-lines li.problem')].map(li => Number(li.dataset.line))")
    print(f"check: {len(problems)} problems on lines {lines} ({kinds}); marked lines {marked}")
    if lines != [5, 6, 8, 11] or kinds != ["syntax", "unreachable", "joint-limit", "workspace"]:
        fail(f"the four problems with their lines: {problems}")
    if len(shown) != 4 or not shown[0].startswith("line 5, column 32: syntax:") or marked != [5, 6, 8, 11]:
        fail(f"the problems listed and their lines marked: {shown} {marked}")

    # A pasted program, run in AUTO, paused and resumed from the page.
    square = "G92 X350 Y0 Z350\nG101 X0 Y0 Z0\nF1500\nG01 X40\nY40\nX0\nY0\nM30\n"
    area = driver.find_element(By.ID, "prog-text")
    area.clear()
    driver.execute_script("arguments[0].value = arguments[1]", area, square)
    name = driver.find_element(By.ID, "prog-name")
    name.clear()
    name.send_keys("square.ngc")
    click(driver, "prog-run")
    wait_for("the run", lambda: driver.execute_script("return window.zenarmPendant.programState") == "running", 20)
    line_a = wait_for("the current line past the joint move", lambda: (lambda l: l if l >= 4 else None)(driver.execute_script("return window.zenarmPendant.programLine")), 20)
    click(driver, "prog-pause")
    wait_for("paused", lambda: driver.execute_script("return window.zenarmPendant.programState") == "paused", 5,
             lambda: f"message {text(driver, 'message')!r}, status {text(driver, 'prog-status')!r}")
    wait_for("the group shown paused (the servos hold still on the path)", lambda: text(driver, "group") == "paused", 5)
    held = driver.execute_script("return window.zenarmPendant.programLine")
    highlighted = driver.execute_script("const li = document.querySelector('#prog-lines li.current'); return li ? Number(li.dataset.line) : null")
    time.sleep(1.0)
    if driver.execute_script("return window.zenarmPendant.programLine") != held or highlighted != held:
        fail(f"paused: the line stays (and is highlighted): {held}, highlighted {highlighted}")
    click(driver, "prog-resume")
    wait_for("running again", lambda: driver.execute_script("return window.zenarmPendant.programState") == "running", 5)
    later = wait_for("the line to advance after resuming", lambda: (lambda l: l if l > held else None)(driver.execute_script("return window.zenarmPendant.programLine")), 15)
    wait_for("done", lambda: driver.execute_script("return window.zenarmPendant.programState") == "done", 30)
    print(f"program: ran, line {line_a} → paused on line {held} (highlighted) → resumed → line {later} → {text(driver, 'prog-status')!r}")

    # The documentation's screenshots (docs/pendant.md): a desktop and a phone, with the
    # program listing and its last run. Saved beside SCREENSHOT; copied into the directory
    # ZENARM_PENDANT_SHOTS names, when it is set (how docs/ is refreshed).
    for label, (w, h) in (("desktop", (1280, 1000)), ("phone", (390, 844))):
        driver.set_window_size(w, h)
        driver.execute_script("window.scrollTo(0, 0)")
        time.sleep(0.6)
        path = shot_path(label)
        driver.save_screenshot(path)
        dest = os.environ.get("ZENARM_PENDANT_SHOTS")
        if dest:
            Image.open(path).save(os.path.join(dest, f"pendant-{label}.png"), optimize=True)
    driver.set_window_size(1280, 1000)

    # Hand control over, let the command line move the robot, stop it from the page.
    click(driver, "release")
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
        click(driver, "estop")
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
    style = driver.find_element(By.ID, "message").get_attribute("class")
    if "stop" not in style.split():
        fail(f"the e-stop's answer is shown as a stop, not as a success: class {style!r}")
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
    click(driver, "estop-release")
    wait_for("the e-stop released", lambda: "press Reset" in text(driver, "safety"), 5)
    click(driver, "reset")
    # The e-stop (stop category 1) switched the drives off: after the reset they are off.
    wait_for("the reset", lambda: text(driver, "safety") == "Safe: drives off. Press Power on.", 5)
    if view(driver)["latched"] is not None:
        fail("the stop is still latched after Reset")
    print("released and reset: " + text(driver, "safety"))
    print("pendant: all checks passed")


if __name__ == "__main__":
    main()
