"""The studio driven end to end in Debian's Chromium through Playwright.

One test walks the path a user takes and drives every control issue 15 names: the first-run guide
and legend, the timeline (slider, Play, speed, seat-off), the sitting frame and the marker-to-link
dropdowns, weights before any solve, per-marker overrides, COM mode, Step / Solve frame / Solve clip,
Send to MuJoCo and the simulated robot past the clip's end with its toggle, the compare view, the
batch results page and opening a rise from it, an upload of a real recording (its warnings in the
page, the Rise picker), saving and loading sessions, re-running the identification, and the robot
picker (the G1 on the open clip, solved, then back to the CB). After every
step the page text is checked for raw codes (``stood_up``, ``QPError``...).
Another opens, in the Batch tab, a results table that ``sts-studio batch --out`` wrote, filters and
sorts it by outcome and opens its rise. Screenshots of every step go to
``test-artifacts/browser/<time>/`` (printed at the start).
"""
from __future__ import annotations

import os
import re
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
REAL = ROOT.parent / "shared" / "data" / "real"
RAW_CODES = re.compile(r"\bstood_up\b|QPError|Infeasible QP|not_standing_reason|fall_reason|Traceback|"
                       r"\b[A-Z]\w+Error\b")
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
SESSION_NAME = "tmp_browser_test"
NAN_SESSION = "tmp_browser_nan"
CHROMIUM_ARGS = ["--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--no-sandbox"]
# The studio's token for these tests (`serve --token`): the page URL carries it, as the CLI prints it.
TOKEN = "browser-test-token-0123456789"
# Waits for the page to show something, not speed limits: on a loaded 2-core machine (CI with other
# work beside it) viser's page and the studio's jobs run several times slower than on an idle one.
LOADED_MACHINE = 4.0
WAIT_MS = 120_000

pytestmark = [
    pytest.mark.browser,
    pytest.mark.slow,
    pytest.mark.skipif(CHROMIUM is None, reason="Debian's chromium is not installed (apt-get install chromium)"),
]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def start_studio(port: int, log_path: Path) -> subprocess.Popen:
    """``sts-studio serve`` in a child process, as a user starts it."""
    log = open(log_path, "w")
    return subprocess.Popen([sys.executable, "-m", "studio", "serve", "--port", str(port), "--token", TOKEN],
                            cwd=ROOT,
                            stdout=log, stderr=subprocess.STDOUT, env={**os.environ, "PYTHONUNBUFFERED": "1"})


def wait_for_port(port: int, timeout_s: float, proc: subprocess.Popen | None = None) -> float:
    """Seconds until the studio on ``port`` serves its page. Raises PortTaken if ``proc`` exits
    first (another program took the port between the probe and the bind), TimeoutError on the timeout."""
    import urllib.request

    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        if proc is not None and proc.poll() is not None:
            raise PortTaken(f"the studio exited (code {proc.returncode}) before serving on {port}")
        try:
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/?token={TOKEN}", timeout=1.0):
                return time.monotonic() - t0
        except OSError:
            time.sleep(0.05)
    raise TimeoutError(f"studio did not listen on port {port} within {timeout_s} s")


class PortTaken(RuntimeError):
    pass


def write_nan_session() -> Path:
    """sessions/<NAN_SESSION>.json: the natural example with NaN joints in a sidecar whose hash the
    JSON records (before the fix, Send to MuJoCo on it segfaulted the server for every tab)."""
    import json

    import numpy as np

    from solvers.session.paths import sha256_file

    src = ROOT / "sessions" / "example_natural.json"
    path = ROOT / "sessions" / f"{NAN_SESSION}.json"
    arrays = dict(np.load(src.with_suffix(".npz")))
    arrays["traj_joints_rad"][10, 3] = np.nan
    np.savez(path.with_suffix(".npz"), **arrays)
    doc = json.loads(src.read_text())
    doc["results"]["sidecar_sha256"] = sha256_file(path.with_suffix(".npz"))
    path.write_text(json.dumps(doc))
    return path


def tracked_status() -> str:
    return subprocess.run(["git", "status", "--porcelain", "--", "assets", "sessions"], cwd=ROOT,
                          capture_output=True, text=True, check=True).stdout


@pytest.fixture()
def studio_url(tmp_path):
    write_nan_session()  # before the studio starts, so the session list offers it
    log_path = tmp_path / "studio.log"
    for attempt in range(5):
        port = free_port()
        proc = start_studio(port, log_path)
        try:
            up_s = wait_for_port(port, 30.0 * LOADED_MACHINE, proc)
            break
        except PortTaken:
            if attempt == 4 or "already in use" not in log_path.read_text():
                raise
    try:
        print(f"studio listening after {up_s:.2f} s")
        yield f"http://127.0.0.1:{port}/?token={TOKEN}"
    finally:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
        print(log_path.read_text()[-3000:])
        for name in (SESSION_NAME, NAN_SESSION):
            for suffix in (".json", ".npz", ".bak"):
                (ROOT / "sessions" / f"{name}{suffix}").unlink(missing_ok=True)
            for backup in (ROOT / "sessions" / ".backup").glob(f"{name}.*"):
                backup.unlink()


@pytest.fixture()
def shots():
    folder = Path(os.environ.get("STS_SCREENSHOT_DIR", ROOT / "test-artifacts" / "browser" /
                                 time.strftime("%Y%m%d-%H%M%S")))
    folder.mkdir(parents=True, exist_ok=True)
    print(f"\nscreenshots: {folder}")
    return folder


# ----------------------------------------------------------------------------------------------
# Page helpers: viser renders Mantine widgets; these find them by their visible labels.


def status(page) -> str:
    return page.locator("p", has_text="Status:").first.inner_text()


def wait_status(page, pattern: str, timeout_s: float = 60.0) -> str:
    """The status line once it matches ``pattern``; ``timeout_s`` is how long the step takes on an
    idle machine, stretched by LOADED_MACHINE (a wait, not a speed limit)."""
    rx = re.compile(pattern)
    t0 = time.monotonic()
    text = ""
    while time.monotonic() - t0 < timeout_s * LOADED_MACHINE:
        text = status(page)
        if rx.search(text):
            return text
        page.wait_for_timeout(100)
    raise AssertionError(f"status never matched {pattern!r}; last: {text!r}")


def wait_page_text(page, phrase: str, timeout_ms: float = WAIT_MS) -> None:
    """Until ``phrase`` is somewhere in the page's text (it may span several elements)."""
    t0 = time.monotonic()
    while phrase not in page_text(page):
        assert time.monotonic() - t0 < timeout_ms / 1e3, f"the page never showed {phrase!r}"
        page.wait_for_timeout(200)


def solve_clip_again(page) -> None:
    """Solve clip on a verdict the settings made stale, until the new one replaces it (the status
    still says "solved clip" from the last solve meanwhile)."""
    page.get_by_text("settings changed since this solve").first.wait_for(timeout=WAIT_MS)
    page.get_by_role("button", name="Solve clip").click()
    page.get_by_text("settings changed since this solve").first.wait_for(state="detached", timeout=120_000)
    wait_status(page, r"solved clip: \d+ frames", 120)


def number_input(page, label: str):
    """The number box of a slider or number field, found from its label."""
    return page.locator(f"xpath=//label[normalize-space(text())='{label}']/ancestor::div"
                        "[contains(@class,'mantine-Flex-root')][1]//input[contains(@class,'NumberInput-input')]")


def text_input(page, label: str):
    return page.locator(f"xpath=//label[normalize-space(text())='{label}']/ancestor::div"
                        "[contains(@class,'mantine-Flex-root')][1]//input")


def type_into(box, text: str) -> None:
    # Mantine's inputs listen to key events; Playwright's fill() bypasses them.
    box.click()
    box.press("Control+a")
    box.type(text, delay=20)
    box.press("Enter")


def set_number(page, label: str, value: float) -> None:
    type_into(number_input(page, label).first, str(value))


def open_tab(page, name: str) -> None:
    page.get_by_role("tab", name=name).click()
    page.wait_for_timeout(200)


def choose(page, label: str, option: str) -> None:
    text_input(page, label).first.click()
    page.get_by_role("option", name=option).click()


def plot_pixels(page, rgb: tuple[int, int, int], tol: int = 40) -> int:
    """How many pixels of the page's uPlot canvases are close to ``rgb`` (a series drawn)."""
    return page.evaluate(
        """([r, g, b, tol]) => {
            let n = 0;
            for (const c of document.querySelectorAll('.uplot canvas')) {
                const ctx = c.getContext('2d');
                if (!ctx || !c.width || !c.height) continue;
                const d = ctx.getImageData(0, 0, c.width, c.height).data;
                for (let i = 0; i < d.length; i += 4)
                    if (Math.abs(d[i]-r) < tol && Math.abs(d[i+1]-g) < tol && Math.abs(d[i+2]-b) < tol && d[i+3] > 0) n++;
            }
            return n;
        }""", [*rgb, tol])


def page_text(page) -> str:
    return page.locator("body").inner_text()


def assert_no_raw_codes(page, where: str) -> None:
    text = page_text(page)
    m = RAW_CODES.search(text)
    assert m is None, f"{where}: raw code {m.group(0)!r} in the page: ...{text[max(0, m.start() - 200):m.end() + 100]}..."


def settled_orange(page, path: Path, done, timeout_s: float = 10.0 * LOADED_MACHINE) -> int:
    """Orange pixels of a screenshot taken every half second until ``done(count)``, or the last
    count at the timeout (the assert after it says what was expected)."""
    t0 = time.monotonic()
    while True:
        page.wait_for_timeout(500)
        page.screenshot(path=path)
        count = orange_pixels(path)
        if done(count) or time.monotonic() - t0 > timeout_s:
            return count


def orange_pixels(path: Path) -> int:
    """Pixels of the 3D view (left of the panel) in the simulated robot's orange."""
    import numpy as np
    from PIL import Image

    img = np.asarray(Image.open(path).convert("RGB")).astype(int)
    view = img[:, : int(img.shape[1] * 0.66)]
    r, g, b = view[..., 0], view[..., 1], view[..., 2]
    return int(np.sum((r > 150) & (r - g > 45) & (g - b > 35) & (g > 60)))


def uplot_x_max(page, series_label: str) -> float:
    """The x-axis maximum of the in-panel plot that has a series called ``series_label``."""
    value = page.evaluate(
        """(label) => {
            const tps = Object.values((window.__viserTestpoints || {}).uplots || {});
            const t = tps.find(t => t.chart.series.some(s => s.label === label));
            return t ? t.chart.scales.x.max : null;
        }""", series_label)
    assert value is not None, f"no plot with a {series_label!r} series"
    return float(value)


def folder(page, title: str, inside: str | None = None, open_: bool = True) -> None:
    """Click a GUI folder's title to open (or close) it; with ``inside``, until that text is shown
    (or hidden): the folder animates, so one click's effect is checked before another."""
    def reached() -> bool:
        return page.get_by_text(inside).first.is_visible() == open_

    for _ in range(3):
        if inside is not None and reached():
            return
        page.get_by_text(title, exact=True).first.click()
        if inside is None:
            page.wait_for_timeout(600)
            return
        # One click, then wait for its animation however slow the machine: a second click
        # before the first has shown would fold the folder back.
        t0 = time.monotonic()
        while time.monotonic() - t0 < 10.0 * LOADED_MACHINE:
            if reached():
                return
            page.wait_for_timeout(200)
    raise AssertionError(f"folder {title!r} never {'showed' if open_ else 'hid'} {inside!r}")


def timeline_text(page) -> str:
    return page.locator("p", has_text="t = ").first.inner_text()


def walk(browser, page, shots: Path, studio_url: str) -> None:

    # 1. The page opens on the natural clip with the first-run guide and the scene legend.
    t0 = time.monotonic()
    page.goto(studio_url)
    wait_status(page, r"ready · sts_natural\.c3d · the robot sits until you Solve clip", 30)
    print(f"page ready after {time.monotonic() - t0:.2f} s")
    page.get_by_text("Next steps").wait_for(timeout=WAIT_MS)
    assert "next: 1. check the sitting frame" in page_text(page)
    folder(page, "Legend", inside="the MuJoCo simulation, beside it on its own chair")
    assert "red bar" in page_text(page) and "light-blue diamonds" in page_text(page)
    page.screenshot(path=shots / "01_loaded_guide_legend.png")
    folder(page, "Legend", inside="the MuJoCo simulation, beside it on its own chair", open_=False)
    assert_no_raw_codes(page, "loaded")

    # 2. The timeline: scrub, jump to seat-off, play at 2x, pause.
    set_number(page, "Frame", 40)
    page.get_by_text("frame 40 /").wait_for(timeout=WAIT_MS)
    seat = int(re.search(r"seat-off at frame (\d+)", timeline_text(page)).group(1))
    page.get_by_role("button", name="Jump to seat-off").click()
    page.get_by_text(f"frame {seat} /").wait_for(timeout=WAIT_MS)
    choose(page, "Speed", "2x")
    page.get_by_role("button", name="Play").click()
    # Until the timeline has moved (a loaded machine may take a while to run the playback thread).
    deadline = time.monotonic() + WAIT_MS / 1000
    played = seat
    while played == seat and time.monotonic() < deadline:
        page.wait_for_timeout(200)
        played = int(re.search(r"frame (\d+) /", timeline_text(page)).group(1))
    page.get_by_role("button", name="Pause").click()
    assert played != seat, "Play did not move the timeline"
    page.screenshot(path=shots / "02_timeline.png")
    set_number(page, "Frame", 40)
    page.get_by_text("frame 40 /").wait_for(timeout=WAIT_MS)

    # A second tab on the same server sees the same session, at the same frame.
    other = browser.new_page(viewport={"width": 1200, "height": 800})
    other.goto(studio_url)
    other.get_by_text("frame 40 /").wait_for(timeout=WAIT_MS)
    other.screenshot(path=shots / "02b_second_tab.png")
    other.close()

    # 3. Align: this frame becomes the sitting frame; a marker moves to another link.
    open_tab(page, "Align")
    page.get_by_role("button", name="Use current frame as sitting frame").click()
    wait_status(page, r"set sitting frame: alignment rebuilt")
    page.get_by_text(re.compile(r"Sitting frame\s*40\s*\(chosen\)")).wait_for(timeout=WAIT_MS)
    wait_page_text(page, "✓ done: 1. check the sitting frame")
    folder(page, "Marker → link")
    page.wait_for_timeout(300)
    choose(page, "Marker to link", "RASI")
    page.wait_for_timeout(300)
    link_box = text_input(page, "Robot link").first
    current = link_box.input_value()
    link_box.click()
    options = page.get_by_role("option")
    other = next(i for i in range(options.count()) if options.nth(i).inner_text().strip() != current)
    new_link = options.nth(other).inner_text().strip()
    options.nth(other).click()
    wait_status(page, r"(?i)link RASI: alignment rebuilt")
    page.get_by_text(re.compile(rf"Moved:\s*RASI\s*→\s*{re.escape(new_link)}")).wait_for(timeout=WAIT_MS)
    page.screenshot(path=shots / "03_sitting_frame_marker_link.png")
    folder(page, "Marker → link")
    # The seat the robot sits on: typed, then given back to the human's chair, scaled.
    human_seat = float(number_input(page, "Seat height (m)").first.input_value())
    page.get_by_text("Human's chair", exact=True).click()
    page.get_by_text(re.compile(r"seat\s*\d\.\d{3} m\s*\(set here\)")).wait_for(timeout=WAIT_MS)
    set_number(page, "Seat height (m)", 0.45)
    page.get_by_text(re.compile(r"seat\s*0\.45\d m\s*\(set here\)")).wait_for(timeout=WAIT_MS)
    page.screenshot(path=shots / "03b_chair_045.png")
    page.get_by_text("Human's chair", exact=True).click()
    page.get_by_text(re.compile(rf"seat\s*{human_seat:.3f} m\s*\(the human's, scaled\)")).wait_for(timeout=WAIT_MS)
    assert_no_raw_codes(page, "align")

    # 4. IK before any Solve clip: a weight change far into the rise is solved in plain words.
    open_tab(page, "IK")
    set_number(page, "Frame", 180)
    page.get_by_text("frame 180 /").wait_for(timeout=WAIT_MS)
    set_number(page, "Head", 2.0)
    text = wait_status(page, r"head weight at frame 180")
    assert re.search(r"marker RMS", text) and "flagged" not in text, text
    assert_no_raw_codes(page, "head weight before Solve clip")
    page.screenshot(path=shots / "04_weight_before_solve.png")

    # Per-marker override: set, listed, cleared.
    folder(page, "Per-marker override", inside="Set override")
    marker = text_input(page, "Marker").first
    marker.click()
    first_marker = page.get_by_role("option").first.inner_text()
    page.get_by_role("option").first.click()
    set_number(page, "Weight", 3.0)
    page.get_by_role("button", name="Set override").click()
    page.get_by_text(f"{first_marker} = 3").wait_for(timeout=WAIT_MS)
    page.get_by_role("button", name="Clear override").click()
    page.get_by_text("no overrides").wait_for(timeout=WAIT_MS)
    folder(page, "Per-marker override", inside="Set override", open_=False)

    # Step and Solve frame report at the current frame.
    page.get_by_role("button", name="Step").click()
    wait_status(page, r"Step at frame 180")
    page.get_by_role("button", name="Solve frame").click()
    wait_status(page, r"Solve frame at frame 180")

    # 5. COM off: the preview promises nothing, and says how far the ZMP leaves the feet.
    choose(page, "COM mode", "off")
    wait_status(page, r"COM mode at frame")
    page.get_by_role("button", name="Solve clip").click()
    wait_status(page, r"solved clip: \d+ frames", 120)
    page.get_by_role("heading", name=re.compile(r"No COM plan \(markers only\)")).wait_for(timeout=WAIT_MS)
    page.get_by_text(re.compile("luck, not the plan")).first.wait_for(timeout=WAIT_MS)
    assert "likely to stand" not in page_text(page)
    page.screenshot(path=shots / "05_com_off_preview.png")
    choose(page, "COM mode", "3d")
    wait_status(page, r"COM mode at frame")
    page.get_by_text("settings changed since this solve").wait_for(timeout=WAIT_MS)

    # Solve clip again: the verdict stands out, the old Solve frame line is gone.
    page.get_by_role("button", name="Solve clip").click()
    wait_status(page, r"solved clip: \d+ frames", 120)
    verdict = page.get_by_role("heading", name=re.compile(r"^✓ Feasible|^✗ Infeasible"))
    verdict.wait_for(timeout=WAIT_MS)
    assert re.search(r"time scale \d\.\d\dx", page_text(page))
    assert "Solve frame at frame" not in page_text(page)
    page.get_by_text(re.compile(r"Solve clip: \d+ frames")).wait_for(timeout=WAIT_MS)
    wait_page_text(page, "✓ done: 2. Solve clip")
    # The natural rise is feasible, so the held-feet PD replay ran, and the panel says so.
    replay = page.get_by_text("joint PD replay with the feet held (the default PD): follows the motion")
    replay.wait_for(timeout=WAIT_MS)
    page.screenshot(path=shots / "06_solved_verdict.png")
    replay.scroll_into_view_if_needed()
    page.screenshot(path=shots / "06b_verdict_lines.png")
    assert_no_raw_codes(page, "solved")

    # 6. Send to MuJoCo: the outcome in words, the plots with their legends.
    open_tab(page, "Sim")
    page.get_by_role("button", name="Send to MuJoCo").click()
    wait_status(page, r"simulated: (stood up|fell|still on|did not stand up)", 180)
    outcome_rx = re.compile(r"^(Stood up|Fell (forwards|backwards)|Still on or leaning on the chair|"
                            r"Did not stand up)")
    verdict = page.get_by_role("heading", name=outcome_rx)
    verdict.wait_for(timeout=WAIT_MS)
    outcome = verdict.inner_text()
    t_plot = time.monotonic()
    while plot_pixels(page, (37, 99, 235)) < 50:  # the simulated COM series (#2563eb)
        assert time.monotonic() - t_plot < WAIT_MS / 1e3, "the COM plot never showed the simulated COM"
        page.wait_for_timeout(200)
    for legend in ("simulated COM", "foot COP", "heel", "toe", "identified", "CAD"):
        assert page.get_by_text(legend, exact=True).count() > 0, legend
    wait_page_text(page, "✓ done: 3. Send to MuJoCo")
    assert "joint PD: the default" in page_text(page)  # the controller this run played
    page.screenshot(path=shots / "07_simulated.png")

    # The plot's expand button: the big copy opens, and the in-panel plot keeps the whole run.
    sim_end = float(re.search(r"of (\d+\.\d+) s", timeline_text(page)).group(1))
    x_max = uplot_x_max(page, "simulated COM")
    assert x_max >= sim_end - 0.05, (x_max, sim_end)
    container = page.locator(".uplot-container:visible").first
    container.hover()
    container.locator("button.mantine-ActionIcon-root").first.click()
    page.get_by_role("dialog").wait_for(timeout=WAIT_MS)
    page.wait_for_timeout(500)
    page.screenshot(path=shots / "07b_plot_expanded.png")
    page.keyboard.press("Escape")
    page.get_by_role("dialog").wait_for(state="detached", timeout=WAIT_MS)
    page.wait_for_timeout(300)
    assert uplot_x_max(page, "simulated COM") == pytest.approx(x_max), "the in-panel plot lost its range"
    assert_no_raw_codes(page, "simulated")

    # The simulated robot plays on past the clip's end, solid orange, and the toggle hides it.
    set_number(page, "Frame", 99999)
    page.get_by_text("after the clip's end").wait_for(timeout=WAIT_MS)
    # A software renderer on a loaded machine draws late: shoot until the robot is drawn, and
    # after the toggle until it is gone.
    shown = settled_orange(page, shots / "08_sim_robot_past_clip_end.png", lambda n: n > 1500)
    choose(page, "Simulated robot", "hidden")
    hidden = settled_orange(page, shots / "08b_sim_robot_hidden.png", lambda n: n < shown - 1500)
    print(f"orange pixels past the clip's end: shown {shown}, hidden {hidden}")
    assert shown > hidden + 1500, (shown, hidden)
    choose(page, "Simulated robot", "beside the plan")

    # The robot controller: another gain makes the solved verdict stale (its PD replay played the
    # old one); a nonsense value is refused in words and the field shows the setting as it is.
    folder(page, "Robot controller", inside="Actuation delay (ms)")
    # Each joint's PD loop is judged for the delay as typed: the CB's first to turn unstable is
    # a wrist, just under 5 ms.
    page.get_by_text(re.compile(r"stable with delays up to 4\.\d ms \(\w+ is the first")).wait_for(timeout=WAIT_MS)
    set_number(page, "Gain scale", 0.75)
    open_tab(page, "IK")
    page.get_by_text("settings changed since this solve").wait_for(timeout=WAIT_MS)
    assert "Gain scale failed" not in page_text(page)  # "0.75" passed through "0" while typed
    page.screenshot(path=shots / "08c_controller_stale_verdict.png")
    open_tab(page, "Sim")
    set_number(page, "Actuation delay (ms)", 80)
    page.get_by_text(re.compile("sim_settings.delay_ms: must be a finite number in \\[0, 50\\]")).first.wait_for(timeout=WAIT_MS)
    # An 8 ms delay: the PD line names the unstable loops before any simulation, and so does the
    # verdict of a solve for it (a caveat: the plan itself is not refused).
    set_number(page, "Actuation delay (ms)", 8)
    page.get_by_text(re.compile("joint PD is unstable with a 8 ms delay at gain scale 0.75")).first.wait_for(timeout=WAIT_MS)
    set_number(page, "Gain scale", 1)
    page.get_by_text(re.compile(r"joint PD is unstable with a 8 ms delay: \w+ grows")).first.wait_for(timeout=WAIT_MS)
    # The outcome above is the last run's, of the default PD: it says it is not this one's.
    page.get_by_text("the robot controller changed since this run: press Send to MuJoCo again").wait_for(timeout=WAIT_MS)
    page.screenshot(path=shots / "08d_pd_unstable_at_8ms.png")
    open_tab(page, "IK")
    solve_clip_again(page)
    page.get_by_text(re.compile("⚠ The joint PD is unstable with a 8 ms delay")).first.wait_for(timeout=WAIT_MS)
    page.screenshot(path=shots / "06c_verdict_pd_caveat.png")
    open_tab(page, "Sim")
    set_number(page, "Actuation delay (ms)", 0)
    page.get_by_text(re.compile(r"stable with delays up to 4\.\d ms")).first.wait_for(timeout=WAIT_MS)
    assert "the robot controller changed since this run" not in page_text(page)  # the default again
    open_tab(page, "IK")
    solve_clip_again(page)
    assert "joint PD is unstable" not in page_text(page)
    assert_no_raw_codes(page, "controller")
    open_tab(page, "Sim")
    # The PD's sole-limited ankles are a switch of the controller too: unticked, the verdict (whose
    # rehearsal plays the PD) is stale. The inverse dynamics' perfect base state is greyed out under
    # the PD, which it does not act on.
    assert page.get_by_label("Perfect base state").is_disabled()
    page.get_by_text("Sole-limited ankles", exact=True).click()
    open_tab(page, "IK")
    page.get_by_text("settings changed since this solve").wait_for(timeout=WAIT_MS)
    open_tab(page, "Sim")
    page.get_by_text("Sole-limited ankles", exact=True).click()
    page.wait_for_timeout(500)  # the click's round trip to the server
    assert page.get_by_label("Sole-limited ankles").is_checked()

    # The standing hold: the simulation runs on that long after the clip's last frame.
    folder(page, "Robot controller", inside="Standing hold (s)")
    set_number(page, "Standing hold (s)", 100)
    page.get_by_text(re.compile("sim_settings.hold_s: must be a finite number in \\[0, 60\\]")).first.wait_for(timeout=WAIT_MS)
    set_number(page, "Standing hold (s)", 2)
    page.wait_for_timeout(1000)  # the typed value applies once typing stops
    page.get_by_role("button", name="Send to MuJoCo").click()
    text = wait_status(page, r"simulated: .*\(\d+\.\d+ s simulated\)", 180)
    longer = float(re.search(r"\((\d+\.\d+) s simulated\)", text).group(1))
    assert longer == pytest.approx(sim_end + 1.0, abs=0.02), (longer, sim_end)
    open_tab(page, "IK")  # the held-feet replay of the verdict plays the hold too: solved for 1 s
    page.get_by_text("settings changed since this solve").first.wait_for(timeout=WAIT_MS)
    open_tab(page, "Sim")
    set_number(page, "Standing hold (s)", 1)
    open_tab(page, "IK")  # back to the hold it was solved for: current again, with nothing solved
    page.get_by_text("settings changed since this solve").first.wait_for(state="detached", timeout=WAIT_MS)
    open_tab(page, "Sim")

    # 7. Compare: three robots, each labelled with its outcome, within 10 s of one click.
    open_tab(page, "Compare")
    t_click = time.monotonic()
    page.get_by_role("button", name="Compare identified / CAD / markers-only").click()
    wait_status(page, r"compared in", 60)
    compare_s = time.monotonic() - t_click
    print(f"compare view: all three outcomes {compare_s:.2f} s after the click")
    # The scene's labels are drawn in WebGL; the table beside them says the same in the page.
    table = page.locator("table").filter(has_text="identified COM").first
    table.wait_for(timeout=WAIT_MS)
    rows = table.locator("tr")
    assert rows.count() == 4, rows.all_inner_texts()
    for arm in ("identified COM", "CAD COM", "markers only (COM off)"):
        row = table.locator("tr", has_text=arm).first.inner_text()
        assert re.search(outcome_rx.pattern[1:], row), row
    set_number(page, "Frame", 200)
    page.wait_for_timeout(500)
    page.screenshot(path=shots / "09_compare.png")
    # How fast is benchmarks/ui_latency.py's figure (goal 10 s), printed above, not an assert here.
    page.get_by_text("Show the three robots").click()
    assert_no_raw_codes(page, "compare")

    # 8. Batch results over the built-in clips; a rise's button opens it.
    open_tab(page, "Batch")
    page.get_by_role("button", name="Run batch").click()
    wait_status(page, r"batch finished: \d+ rises", 300)
    assert page.locator("table").filter(has_text="time scale").count() > 0
    page.screenshot(path=shots / "10_batch.png")
    page.get_by_role("button", name="Open sts_elderly.c3d").click()
    wait_status(page, r"ready · sts_elderly\.c3d", 60)
    # Nothing stale: the timeline, the IK line and the guide are the new clip's.
    page.get_by_text("frame 0 /").wait_for(timeout=WAIT_MS)
    open_tab(page, "IK")
    page.get_by_text("No IK result yet").wait_for(timeout=WAIT_MS)
    assert "Solve clip: " not in page_text(page)
    page.get_by_text("opened with the default weights").first.wait_for(timeout=WAIT_MS)
    page.screenshot(path=shots / "11_opened_from_batch.png")
    assert_no_raw_codes(page, "batch")

    # 9. An upload of a real recording: its warnings in the page, the Rise picker counts from 0.
    open_tab(page, "Clip")
    page.locator("input[type=file]").first.set_input_files(str(REAL / "labval_sts_5cycles.trc"))
    wait_status(page, r"ready · labval_sts_5cycles\.trc", 90)
    page.get_by_text("using 70 kg").first.wait_for(timeout=WAIT_MS)
    page.get_by_text("Notes on this recording").wait_for(timeout=WAIT_MS)
    page.get_by_text(re.compile(r"scaling was not trusted|scaling trusted")).first.wait_for(timeout=WAIT_MS)
    assert text_input(page, "Open").first.input_value() == "upload: labval_sts_5cycles.trc"
    page.get_by_text("frame 0 /").wait_for(timeout=WAIT_MS)
    page.screenshot(path=shots / "12_upload_real.png")
    choose(page, "Rise", "rise 1")
    wait_status(page, r"rise 1 \(--rise 1\)", 90)
    page.get_by_text(re.compile(r"Rise\s*1\s*of 0-4")).wait_for(timeout=WAIT_MS)
    page.screenshot(path=shots / "13_rise_1.png")
    assert_no_raw_codes(page, "upload")

    # 10. Open the natural clip again, solve, simulate and save the session (Save as).
    choose(page, "Open", "sts_natural.c3d")
    page.get_by_role("button", name="Open", exact=True).click()
    wait_status(page, r"ready · sts_natural\.c3d", 60)
    open_tab(page, "IK")
    page.get_by_role("button", name="Solve clip").click()
    wait_status(page, r"solved clip", 120)
    open_tab(page, "Sim")
    page.get_by_role("button", name="Send to MuJoCo").click()
    wait_status(page, r"simulated: ", 180)
    outcome = page.get_by_role("heading", name=outcome_rx).inner_text()
    open_tab(page, "Session")
    type_into(text_input(page, "Name").first, SESSION_NAME)
    page.get_by_role("button", name="Save as").click()
    wait_status(page, rf"saved sessions/{SESSION_NAME}\.json", 30)
    assert (ROOT / "sessions" / f"{SESSION_NAME}.json").is_file()
    page.screenshot(path=shots / "14_saved.png")

    # 11. Reload the page, load the session back, and find the simulation outcome again.
    page.reload()
    wait_status(page, r"saved|ready|simulated", 30)
    open_tab(page, "Session")
    choose(page, "Saved sessions", f"{SESSION_NAME}.json")
    page.get_by_role("button", name="Load session").click()
    wait_status(page, rf"loaded session {SESSION_NAME}\.json", 60)
    open_tab(page, "Sim")
    again = page.get_by_role("heading", name=outcome_rx)
    again.wait_for(timeout=WAIT_MS)
    assert again.inner_text() == outcome
    open_tab(page, "IK")
    assert "Solve frame at frame" not in page_text(page)
    page.screenshot(path=shots / "15_session_loaded.png")

    # 12. A session whose sidecar holds NaN joints: Send to MuJoCo shows an error, the server lives.
    open_tab(page, "Session")
    choose(page, "Saved sessions", f"{NAN_SESSION}.json")
    page.get_by_role("button", name="Load session").click()
    wait_status(page, rf"loaded session {NAN_SESSION}\.json", 60)
    open_tab(page, "Sim")
    page.get_by_role("button", name="Send to MuJoCo").click()
    text = wait_status(page, r"cannot send to MuJoCo", 30)
    assert "joints_rad at frame 10" in text, text
    page.get_by_text("Cannot send to MuJoCo").first.wait_for(timeout=WAIT_MS)  # the notification
    page.screenshot(path=shots / "16_nan_session_refused.png")
    set_number(page, "Frame", 12)  # the page still answers
    page.get_by_text("frame 12 /").wait_for(timeout=WAIT_MS)

    # 13. Re-run identification to completion: no tracked file changes.
    before = tracked_status()
    open_tab(page, "Robot")
    page.get_by_role("button", name="Re-run identification").click()
    wait_status(page, r"identification finished", 240)
    page.get_by_text("Identification finished").first.wait_for(timeout=WAIT_MS)
    assert tracked_status() == before, tracked_status()
    page.screenshot(path=shots / "17_identified.png")
    assert_no_raw_codes(page, "identified")

    # 14. The robot picker: the G1 takes the open clip, its joint count shows, Solve clip works on it.
    choose(page, "Robot", "g1")
    wait_status(page, r"robot: G1: 29 joints", 60)
    page.get_by_text(re.compile(r"Robot:\s*G1: 29 joints")).first.wait_for(timeout=WAIT_MS)
    page.get_by_text("Robot: G1").first.wait_for(timeout=WAIT_MS)  # the notification
    open_tab(page, "IK")
    page.get_by_role("button", name="Solve clip").click()
    wait_status(page, r"solved clip: \d+ frames", 120)
    page.get_by_role("heading", name=re.compile(r"^✓ Feasible|^✗ Infeasible")).wait_for(timeout=WAIT_MS)
    page.wait_for_timeout(500)
    page.screenshot(path=shots / "18_g1_solved.png")
    assert_no_raw_codes(page, "g1")
    open_tab(page, "Robot")
    choose(page, "Robot", "cb")
    wait_status(page, r"robot: CB: \d+ joints", 60)
    assert_no_raw_codes(page, "end")



def test_studio_end_to_end(studio_url, shots):
    from playwright.sync_api import sync_playwright

    t_start = time.monotonic()
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        page = browser.new_page(viewport={"width": 1500, "height": 950})
        errors: list[str] = []
        page.on("pageerror", lambda e: errors.append(str(e)))
        try:
            walk(browser, page, shots, studio_url)
        except BaseException:
            page.screenshot(path=shots / "failed.png")
            print(page_text(page)[:4000])
            raise
        assert not errors, f"page errors: {errors}"
        browser.close()
    print(f"browser test took {time.monotonic() - t_start:.1f} s")


# ----------------------------------------------------------------------------------------------
# The Batch tab opens a results table that `sts-studio batch --out` wrote (issue 28).


@pytest.fixture()
def cli_results_table():
    """A results table written by the real CLI under sessions/batches/ (where the browser may open
    files): the elderly clip at the default gains and at 0.2x, one worker so that the table's
    order is the grid's (1, then 0.2). At 0.2x the knees cannot hold the robot: it falls."""
    from solvers.batch.results import journal_path, read_rows

    path = ROOT / "sessions" / "batches" / f"tmp-browser-{os.getpid()}.parquet"
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        done = subprocess.run(
            [sys.executable, "-m", "studio", "batch", "assets/clips/sts_elderly.c3d", "--models", "identified",
             "--gain-scale", "1,0.2", "--jobs", "1", "--out", str(path.relative_to(ROOT)), "--no-progress"],
            cwd=ROOT, capture_output=True, text=True, timeout=600 * LOADED_MACHINE)
        assert done.returncode == 0, done.stderr[-3000:]
        rows = read_rows(path)
        # What the page must then show: one row that stood and one that did not, in that order.
        assert [r["setting"] for r in rows] == ["defaults", "gain scale 0.2"], rows
        assert [r["stood_up"] for r in rows] == [True, False], [r["outcome"] for r in rows]
        yield path, rows
    finally:
        path.unlink(missing_ok=True)
        journal_path(path).unlink(missing_ok=True)


def batch_table_rows(page) -> list[str]:
    """The text of each data row of the Batch tab's table (none while it shows no table)."""
    table = page.locator("table").filter(has=page.locator("th", has_text="setting"))
    if table.count() == 0:
        return []
    return [t for t in table.first.locator("tr").all_inner_texts() if "setting" not in t]


def wait_batch_rows(page, ok, what: str) -> list[str]:
    """The table's rows once ``ok(rows)`` holds (a wait for the page, not a speed limit)."""
    t0 = time.monotonic()
    while True:
        rows = batch_table_rows(page)
        if ok(rows):
            return rows
        assert time.monotonic() - t0 < WAIT_MS / 1e3, f"the batch table never showed {what}; last: {rows}"
        page.wait_for_timeout(200)


def test_the_batch_tab_opens_a_results_table_the_cli_wrote(cli_results_table, studio_url, shots):
    from playwright.sync_api import sync_playwright

    path, rows = cli_results_table
    fell = rows[1]["outcome"]
    assert fell.startswith("Fell"), fell
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        page = browser.new_page(viewport={"width": 1500, "height": 950})
        errors: list[str] = []
        page.on("pageerror", lambda e: errors.append(str(e)))
        try:
            page.goto(studio_url)
            wait_status(page, r"ready · sts_natural\.c3d", 30)
            open_tab(page, "Batch")
            type_into(text_input(page, "Results table").first, str(path.relative_to(ROOT)))
            page.get_by_role("button", name="Open results").click()
            wait_status(page, rf"opened {re.escape(path.name)}: 2 rows", 30)

            # Every row of the file, in the file's order, with its setting and outcome.
            shown = wait_batch_rows(page, lambda r: len(r) == 2, "the file's two rows")
            assert all("sts_elderly.c3d" in r and "identified" in r for r in shown), shown
            assert "defaults" in shown[0] and "Stood up" in shown[0], shown
            assert "gain scale 0.2" in shown[1] and fell in shown[1], shown
            # The plan's margin and time scale, as the file holds them.
            assert f"{100 * rows[0]['planned_margin_min_m']:+.1f} cm" in shown[0], shown
            assert f"{rows[0]['time_scale']:.2f}x" in shown[0], shown
            page.screenshot(path=shots / "batch_opened.png")

            # Filtered by outcome, then sorted by it (the failure first), then all rows again.
            choose(page, "Show", "did not stand up")
            shown = wait_batch_rows(page, lambda r: len(r) == 1, "only the rise that fell")
            assert fell in shown[0] and "gain scale 0.2" in shown[0], shown
            choose(page, "Show", "stood up")
            shown = wait_batch_rows(page, lambda r: len(r) == 1 and "Stood up" in r[0], "only the rise that stood")
            assert "defaults" in shown[0], shown
            choose(page, "Show", "all rows")
            wait_batch_rows(page, lambda r: len(r) == 2, "both rows again")
            choose(page, "Sort by", "outcome")
            shown = wait_batch_rows(page, lambda r: len(r) == 2 and fell in r[0], "the fall sorted first")
            assert "Stood up" in shown[1], shown
            page.screenshot(path=shots / "batch_sorted_by_outcome.png")
            assert_no_raw_codes(page, "batch table")

            # The rise's button opens that recording in the studio, from its first frame.
            page.get_by_role("button", name="Open sts_elderly.c3d").click()
            wait_status(page, r"ready · sts_elderly\.c3d", 60)
            page.get_by_text("frame 0 /").wait_for(timeout=WAIT_MS)
            page.screenshot(path=shots / "batch_opened_rise.png")
            # The table stays as it was: opening a rise does not clear the batch.
            open_tab(page, "Batch")
            assert len(batch_table_rows(page)) == 2

            # A file the tab cannot open is a message, and the server goes on.
            type_into(text_input(page, "Results table").first, "sessions/batches/no-such-table.parquet")
            page.get_by_role("button", name="Open results").click()
            wait_status(page, r"Open results failed: .*no such results table", 30)
            type_into(text_input(page, "Results table").first, "../shared/data/real/results.jsonl")
            page.get_by_role("button", name="Open results").click()
            wait_status(page, r"Open results failed: .*outside sessions/ and assets/", 30)
            assert len(batch_table_rows(page)) == 2
            assert_no_raw_codes(page, "batch refusals")
        except BaseException:
            page.screenshot(path=shots / "failed_batch.png")
            print(page_text(page)[:4000])
            raise
        assert not errors, f"page errors: {errors}"
        browser.close()


# ----------------------------------------------------------------------------------------------
# Only the studio's own page gets in (issue 25): the gate as `open_server` installs it, on a bare
# studio server in this process (no solvers, so a few seconds in all); the end-to-end walk above
# is the studio's own page, with its token, still working.

PROBE = """
(port) => new Promise((resolve) => {
  const out = {opened: false, messages: 0, error: false, closed: false};
  const ws = new WebSocket(`ws://127.0.0.1:${port}/`, ["viser-v%s"]);
  ws.onopen = () => { out.opened = true; };
  ws.onmessage = () => { out.messages += 1; resolve(out); ws.close(); };
  ws.onerror = () => { out.error = true; };
  ws.onclose = () => { out.closed = true; resolve(out); };
  setTimeout(() => resolve(out), 8000);
})
"""


@pytest.fixture(scope="module")
def gated_server():
    import viser

    from studio.server import open_server

    port = free_port()
    server = open_server("127.0.0.1", port, TOKEN)
    try:
        yield port, PROBE % viser.__version__
    finally:
        server.stop()


@pytest.fixture(scope="module")
def gate_browser():
    """One Chromium for the gate's tests: its launch is most of their time."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        yield browser
        browser.close()


@pytest.fixture()
def other_origin(tmp_path):
    """A page served by another web server on another port of 127.0.0.1 (the same site, so the
    browser sends the studio's cookie with its websocket)."""
    import functools
    import http.server
    import threading

    (tmp_path / "index.html").write_text("<!doctype html><title>another page</title><p>hello</p>")
    handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(tmp_path))
    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{httpd.server_address[1]}/index.html", tmp_path / "index.html"
    finally:
        httpd.shutdown()
        httpd.server_close()


def refused(result: dict) -> bool:
    return not result["opened"] and result["messages"] == 0 and (result["error"] or result["closed"])


def test_a_page_from_another_origin_or_a_file_cannot_open_the_websocket(gated_server, gate_browser,
                                                                        other_origin, caplog):
    import logging

    port, probe = gated_server
    other_url, file_page = other_origin
    caplog.set_level(logging.INFO, logger="studio.server")
    with gate_browser.new_context() as context:
        page = context.new_page()
        # A page of the studio's own origin, then the URL the CLI prints fetched with the
        # browser's cookie store: its answer sets the cookie, and the same script from that origin
        # gets the scene. (The page is the studio's "token needed" page rather than viser's, which
        # inlines its whole bundle and keeps the main thread busy for seconds on a software
        # renderer; the end-to-end walk above opens viser's page with the token.)
        page.goto(f"http://127.0.0.1:{port}/")
        assert page.context.request.get(f"http://127.0.0.1:{port}/?token={TOKEN}").ok
        assert [c["name"] for c in page.context.cookies()] == [f"sts_studio_token_{port}"]
        from_own_origin = page.evaluate(probe, port)
        # The browser now holds the cookie, and the other port is the same site, so it is sent
        # along: the Origin check alone has to stop these pages.
        page.goto(other_url)
        from_other_port = page.evaluate(probe, port)
        page.goto(file_page.as_uri())
        from_file = page.evaluate(probe, port)
    assert refused(from_other_port), from_other_port
    assert refused(from_file), from_file
    assert from_own_origin["opened"] and from_own_origin["messages"] > 0, from_own_origin
    reasons = [r.getMessage() for r in caplog.records if "websocket refused" in r.getMessage()]
    other_origin_text = other_url.rsplit("/", 1)[0]
    assert any(f"origin '{other_origin_text}'" in r for r in reasons), reasons
    assert any("origin 'null'" in r for r in reasons), reasons


def test_the_studios_own_page_without_the_token_is_refused(gated_server, gate_browser):
    port, probe = gated_server
    with gate_browser.new_context() as context:
        page = context.new_page()
        response = page.goto(f"http://127.0.0.1:{port}/")
        text = page.inner_text("body")
        without_token = page.evaluate(probe, port)
    assert response.status == 403 and "?token=" in text and "printed" in text, text
    assert refused(without_token), without_token
