"""The studio driven end to end in Debian's Chromium through Playwright.

One test walks the path a user takes: open the page, scrub the timeline, set the sitting frame,
change a weight, solve the clip, send it to MuJoCo, save the session, reload and load it back.
Screenshots of every step go to ``test-artifacts/browser/<time>/`` (printed at the start).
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
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
SESSION_NAME = "tmp_browser_test"
NAN_SESSION = "tmp_browser_nan"
CHROMIUM_ARGS = ["--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--no-sandbox"]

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
    return subprocess.Popen([sys.executable, "-m", "studio", "serve", "--port", str(port)], cwd=ROOT,
                            stdout=log, stderr=subprocess.STDOUT, env={**os.environ, "PYTHONUNBUFFERED": "1"})


def wait_for_port(port: int, timeout_s: float) -> float:
    import urllib.request

    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        try:
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=1.0):
                return time.monotonic() - t0
        except OSError:
            time.sleep(0.05)
    raise TimeoutError(f"studio did not listen on port {port} within {timeout_s} s")


def write_nan_session() -> Path:
    """sessions/<NAN_SESSION>.json: the natural example with NaN joints in a sidecar whose hash the
    JSON records (before the fix, Send to MuJoCo on it segfaulted the server for every tab)."""
    import json

    import numpy as np

    from solvers.session import sha256_file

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
    port = free_port()
    log_path = tmp_path / "studio.log"
    proc = start_studio(port, log_path)
    try:
        up_s = wait_for_port(port, 20.0)
        print(f"studio listening after {up_s:.2f} s")
        yield f"http://127.0.0.1:{port}"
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
    rx = re.compile(pattern)
    t0 = time.monotonic()
    text = ""
    while time.monotonic() - t0 < timeout_s:
        text = status(page)
        if rx.search(text):
            return text
        page.wait_for_timeout(100)
    raise AssertionError(f"status never matched {pattern!r}; last: {text!r}")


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


def test_studio_end_to_end(studio_url, shots):
    from playwright.sync_api import sync_playwright

    t_start = time.monotonic()
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        page = browser.new_page(viewport={"width": 1500, "height": 950})
        errors: list[str] = []
        page.on("pageerror", lambda e: errors.append(str(e)))

        # 1. The page opens and the default clip is ready.
        t0 = time.monotonic()
        page.goto(studio_url)
        wait_status(page, r"ready", 30)
        print(f"page ready after {time.monotonic() - t0:.2f} s")
        page.screenshot(path=shots / "01_loaded.png")

        # 2. Scrub the timeline.
        set_number(page, "Frame", 40)
        page.get_by_text("frame 40 /").wait_for(timeout=10_000)
        page.screenshot(path=shots / "02_timeline.png")

        # A second tab on the same server sees the same session, at the same frame.
        other = browser.new_page(viewport={"width": 1200, "height": 800})
        other.goto(studio_url)
        other.get_by_text("frame 40 /").wait_for(timeout=20_000)
        other.screenshot(path=shots / "02b_second_tab.png")
        other.close()

        # 3. This frame becomes the sitting frame.
        open_tab(page, "Align")
        page.get_by_role("button", name="Use current frame as sitting frame").click()
        wait_status(page, r"set sitting frame: alignment rebuilt")
        page.get_by_text(re.compile(r"Sitting frame\s*40\s*\(chosen\)")).wait_for(timeout=10_000)
        page.screenshot(path=shots / "03_sitting_frame.png")

        # 4. A weight change re-solves the frame live and reports it.
        open_tab(page, "IK")
        set_number(page, "Arms", 2.5)
        text = wait_status(page, r"arms weight at frame 40")
        assert re.search(r"marker RMS", text), text
        page.screenshot(path=shots / "04_weight.png")

        # 5. Solve the clip.
        page.get_by_role("button", name="Solve clip").click()
        wait_status(page, r"solved clip: \d+ frames", 120)
        page.screenshot(path=shots / "05_solved.png")

        # 6. Send it to MuJoCo: the outcome appears and the plots hold the simulated COM.
        open_tab(page, "Sim")
        page.get_by_role("button", name="Send to MuJoCo").click()
        wait_status(page, r"simulated: (stood_up|fell|did not stand up)", 180)
        verdict = page.get_by_role("heading", name=re.compile(r"^(stood_up|fell|did not stand up)"))
        verdict.wait_for(timeout=10_000)
        t_plot = time.monotonic()
        while plot_pixels(page, (37, 99, 235)) < 50:  # the simulated COM series (#2563eb)
            assert time.monotonic() - t_plot < 15, "the COM plot never showed the simulated COM"
            page.wait_for_timeout(200)
        page.screenshot(path=shots / "06_simulated.png")
        outcome = verdict.inner_text()

        # 7. Save the session (Save as, under sessions/).
        open_tab(page, "Session")
        type_into(text_input(page, "Name").first, SESSION_NAME)
        page.get_by_role("button", name="Save as").click()
        wait_status(page, rf"saved sessions/{SESSION_NAME}\.json", 30)
        assert (ROOT / "sessions" / f"{SESSION_NAME}.json").is_file()
        page.screenshot(path=shots / "07_saved.png")

        # 8. Reload the page, load the session back, and find the simulation outcome again.
        page.reload()
        wait_status(page, r"saved|ready", 30)
        open_tab(page, "Session")
        choose(page, "Saved sessions", f"{SESSION_NAME}.json")
        page.get_by_role("button", name="Load session").click()
        wait_status(page, rf"loaded session {SESSION_NAME}\.json", 60)
        open_tab(page, "Sim")
        again = page.get_by_role("heading", name=re.compile(r"^(stood_up|fell|did not stand up)"))
        again.wait_for(timeout=10_000)
        assert again.inner_text() == outcome
        open_tab(page, "Align")
        page.get_by_text(re.compile(r"Sitting frame\s*40\s*\(chosen\)")).wait_for(timeout=10_000)
        page.screenshot(path=shots / "08_session_loaded.png")

        # 9. A session whose sidecar holds NaN joints: Send to MuJoCo shows an error, the server lives.
        open_tab(page, "Session")
        choose(page, "Saved sessions", f"{NAN_SESSION}.json")
        page.get_by_role("button", name="Load session").click()
        wait_status(page, rf"loaded session {NAN_SESSION}\.json", 60)
        open_tab(page, "Sim")
        page.get_by_role("button", name="Send to MuJoCo").click()
        text = wait_status(page, r"cannot send to MuJoCo", 30)
        assert "joints_rad at frame 10" in text, text
        page.get_by_text("Cannot send to MuJoCo").first.wait_for(timeout=10_000)  # the notification
        page.screenshot(path=shots / "09_nan_session_refused.png")
        set_number(page, "Frame", 12)  # the page still answers
        page.get_by_text("frame 12 /").wait_for(timeout=10_000)

        # 10. Re-run identification: the IK gets the new model, and no tracked file changes.
        before = tracked_status()
        open_tab(page, "Robot")
        page.get_by_role("button", name="Re-run identification").click()
        wait_status(page, r"identification finished", 240)
        page.get_by_text("Identification finished").first.wait_for(timeout=10_000)
        assert tracked_status() == before, tracked_status()
        page.screenshot(path=shots / "10_identified.png")

        assert not errors, f"page errors: {errors}"
        browser.close()
    print(f"browser test took {time.monotonic() - t_start:.1f} s")
