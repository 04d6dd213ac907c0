"""Take the README's pictures of the running studio: headless Chromium, software WebGL.

    python docs/screenshots.py            # writes docs/images/*.png

Starts ``sts-studio serve`` on a free port with a token, walks the tour the README describes
(the built-in clip, Solve clip, Send to MuJoCo, Compare) and saves one picture per step, scaled
down and palette-quantised so that each stays small. Needs Debian's ``chromium`` and playwright.
"""
from __future__ import annotations

import os
import re
import shutil
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "docs" / "images"
TOKEN = "readme-screenshots-token"
WIDTH_PX = 1000  # of the saved pictures; the page renders at 1400 x 1000
WAIT_MS = 240_000  # a wait for the page on a loaded machine, not a speed limit


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def wait_listening(url: str, proc: subprocess.Popen, timeout_s: float = 240.0) -> None:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        if proc.poll() is not None:
            sys.exit(f"the studio exited with {proc.returncode}")
        try:
            with urllib.request.urlopen(url, timeout=1.0):
                return
        except OSError:
            time.sleep(0.2)
    sys.exit("the studio never listened")


def wait_status(page, pattern: str) -> None:
    rx = re.compile(pattern)
    t0 = time.monotonic()
    while not rx.search(page.locator("p", has_text="Status:").first.inner_text()):
        if time.monotonic() - t0 > WAIT_MS / 1e3:
            sys.exit(f"the status never matched {pattern!r}")
        page.wait_for_timeout(250)


def set_frame(page, frame: int) -> None:
    box = page.locator("xpath=//label[normalize-space(text())='Frame']/ancestor::div"
                       "[contains(@class,'mantine-Flex-root')][1]//input[contains(@class,'NumberInput-input')]").first
    box.click()
    box.press("Control+a")
    box.type(str(frame), delay=20)
    box.press("Enter")
    # Past the clip's last frame the timeline runs on with the simulation and says so.
    page.get_by_text(re.compile(rf"frame {frame} /|after the clip's end")).first.wait_for(timeout=WAIT_MS)


def shoot(page, name: str, show=None) -> Path:
    """A settled screenshot, scaled to WIDTH_PX and quantised to 256 colours; ``show``, a locator
    in the panel, is scrolled into view first."""
    from PIL import Image

    if show is not None:
        show.scroll_into_view_if_needed()
    page.wait_for_timeout(2500)  # let the software renderer draw the last update
    raw = OUT / f".{name}.raw.png"
    page.screenshot(path=raw)
    img = Image.open(raw).convert("RGB")
    img = img.resize((WIDTH_PX, round(img.height * WIDTH_PX / img.width)), Image.LANCZOS)
    path = OUT / f"{name}.png"
    img.quantize(colors=256, method=Image.Quantize.MEDIANCUT).save(path, optimize=True)
    raw.unlink()
    print(f"{path.relative_to(ROOT)}: {path.stat().st_size // 1024} KiB")
    return path


def main() -> None:
    from playwright.sync_api import sync_playwright

    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        sys.exit("needs Debian's chromium (apt-get install chromium)")
    OUT.mkdir(parents=True, exist_ok=True)
    port = free_port()
    url = f"http://127.0.0.1:{port}/?token={TOKEN}"
    proc = subprocess.Popen([sys.executable, "-m", "studio", "serve", "--port", str(port), "--token", TOKEN],
                            cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            env={**os.environ, "PYTHONPATH": str(ROOT)})
    try:
        wait_listening(url, proc)
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=chromium, args=[
                "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--no-sandbox"])
            page = browser.new_page(viewport={"width": 1400, "height": 1000})
            page.goto(url)
            # Notifications (viser's software-WebGL notice, each job's toast) would cover the scene.
            page.add_style_tag(content=".mantine-Notifications-root { display: none !important; }")
            wait_status(page, r"ready · sts_natural\.c3d")
            set_frame(page, 60)
            shoot(page, "studio")

            page.get_by_role("tab", name="IK").click()
            page.get_by_role("button", name="Solve clip").click()
            wait_status(page, r"solved clip: \d+ frames")
            verdict = page.get_by_role("heading", name=re.compile(r"^✓ Feasible|^✗ Infeasible"))
            verdict.wait_for(timeout=WAIT_MS)
            set_frame(page, 140)
            shoot(page, "tab_ik", show=verdict)

            page.get_by_role("tab", name="Sim").click()
            page.get_by_role("button", name="Send to MuJoCo").click()
            wait_status(page, r"simulated: ")
            set_frame(page, 200)
            shoot(page, "tab_sim", show=page.locator(".uplot-container:visible").first)

            page.get_by_role("tab", name="Compare").click()
            page.get_by_role("button", name="Compare identified / CAD / markers-only").click()
            wait_status(page, r"compared in")
            set_frame(page, 380)  # past the clip's end: the three simulations standing (or not)
            shoot(page, "tab_compare", show=page.locator("table").filter(has_text="identified COM").first)
            browser.close()
    finally:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()


if __name__ == "__main__":
    main()
