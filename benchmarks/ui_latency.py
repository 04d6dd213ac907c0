"""Studio latency, measured in Debian's Chromium (Playwright) against a real ``sts-studio serve``.

Prints:
- ``chromium_launch_s``: launching Chromium and opening a tab. It happens before the studio starts
  and is not part of any other figure;
- ``server_listening_s``: process start to the port answering HTTP;
- ``page_open_to_websocket_s``: page navigation to viser's client opening its websocket (loading
  and starting viser's own page bundle, WebGL, the default environment map);
- ``page_open_to_robot_meshes_s``: page navigation to the last of the robot's link meshes arriving
  (every link with a visual in the URDF, counted by name), and
  ``page_open_to_first_robot_frame_s``: to the first animation frame after one in which the page
  issued a WebGL draw call for every one of those meshes (matched by index count). A mesh message
  arriving is not the mesh drawn: the page still decodes it and compiles its shaders;
- ``server_ready_s``: process start to the server having loaded the clip, fitted the human,
  aligned and built the IK (from its log, measured from ``Studio()``, plus the imports before it);
- ``process_start_to_ready_page_s``: ``sts-studio serve`` started to the page showing "ready"
  (two animation frames after the text is in the page) with every robot link mesh drawn, in a
  browser opened as soon as the port answered. This is the start-up figure the target applies to;
- ``weight_to_pose_ms``: a weight slider step (one key press) leaving the page, to the first
  websocket message moving the robot's joints arriving back (median, p90, max over N steps);
- ``process_start_to_robot_drawn_s``: ``sts-studio serve`` started to the robot drawn, as above
  (the page may not say "ready" yet);
- ``idle_round_trip_ms``: a small HTTP request from the page to the same server while it is idle
  (median, p90, max), the baseline every other figure is measured against in the same run;
- ``compare_view_s``: the Compare button clicked to the page showing all three outcomes (natural clip);
- ``server_weight_to_pose_ms``: the same path inside the server only (set_weight + redraw at the
  same frame after seat-off), no network, for the breakdown;
- with ``--floor``, ``bare_viser_ready_page_s`` and ``bare_viser_robot_ready_page_s``: the same
  start-up figure for a bare viser server showing one "ready" line, without and with the robot's
  meshes drawn (same criterion). They are what viser's page costs on this machine before the
  studio adds anything; ``studio_over_bare_robot_s`` is the difference in the same run. Also the
  page's own share, navigation to ready with the robot drawn: ``bare_viser_robot_page_s`` and
  ``studio_page_after_server_ready_s`` (the studio opened once its server has loaded the clip, so
  no server work competes with the page); ``studio_page_over_bare_s`` is their difference.
  ``bare_viser_meets_startup_target`` says whether even the bare page meets the start-up target
  here: when it does not, no viser application can on this machine.

Targets (issues 8 and 15): weight change to updated robot pose <= 50 ms median; the page ready with
the robot drawn <= 3 s after the process starts; the compare view <= 10 s after one click.

``--weight-only`` measures only the weight-to-pose path (the browser's and the server's), and
``--against REV`` measures it on git revision REV's studio too (this script's measuring code in a
snapshot of REV; see ``benchmarks/against.py``), alternating runs of the two trees, and prints each
figure's medians and the ratio new / old.

    python benchmarks/ui_latency.py [--steps 30] [--json]
    python benchmarks/ui_latency.py --against 714c16a [--rounds 4] [--steps 30]
"""
from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import socket
import statistics
import subprocess
import sys
import threading
import time
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
CHROMIUM_ARGS = ["--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--no-sandbox"]
# `serve --token`: the studio answers only a page that holds it (a bare viser server ignores it).
TOKEN = "benchmark-token-0123456789"
ROBOT_NODE = b"/robot/base/"
ROBOT_ROOT = "/robot/base/"
MESH_TYPES = ("GlbMessage", "MeshMessage")
WEIGHT_FRAME = 150  # natural clip: after seat-off (frame 100), mid-rise


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def wait_http(port: int, timeout_s: float = 30.0) -> None:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        try:
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/?token={TOKEN}", timeout=1.0):
                return
        except OSError:
            time.sleep(0.02)
    raise TimeoutError("studio did not answer")


def _decoded(payload) -> bytes:
    """The msgpack part of a viser server message (16-byte header, then zstd; see viser.infra)."""
    import zstandard

    data = payload if isinstance(payload, bytes) else str(payload).encode()
    if len(data) < 16:
        return data
    n_in, n_c = int.from_bytes(data[:8], "little"), int.from_bytes(data[8:16], "little")
    try:
        return zstandard.ZstdDecompressor().decompress(data[16:16 + n_c], max_output_size=n_in)
    except zstandard.ZstdError:
        return data


def _messages(payload) -> list[dict]:
    import msgspec

    try:
        out = msgspec.msgpack.decode(_decoded(payload))
    except msgspec.DecodeError:
        return []
    return out.get("messages", []) if isinstance(out, dict) else []


def robot_mesh_names(payload) -> list[str]:
    """Names of meshes under the planned robot's node in one server message."""
    return [m["name"] for m in _messages(payload) if isinstance(m, dict) and m.get("type") in MESH_TYPES
            and str(m.get("name", "")).startswith(ROBOT_ROOT)]


def default_robot_urdf() -> Path:
    """The default robot's URDF, where the tree under test keeps its loader (robot/registry.py since
    the issue 27 splits, robot/description.py before)."""
    try:
        from solvers.robot.registry import DEFAULT_ROBOT, load_robot
    except ImportError:
        from solvers.robot.description import DEFAULT_ROBOT, load_robot  # type: ignore[no-redef]
    return load_robot(DEFAULT_ROBOT).urdf_path


def expected_robot_meshes() -> int:
    """Links with a visual in the default robot's URDF: each is one mesh in the page."""
    from studio.urdf_view import read_urdf

    return len(read_urdf(default_robot_urdf()).meshes)


def percentile(xs: list[float], q: float) -> float:
    s = sorted(xs)
    return s[min(len(s) - 1, int(round(q * (len(s) - 1))))]


def browser_figures(steps: int, compare: bool = True) -> dict:
    from playwright.sync_api import sync_playwright

    chromium = shutil.which("chromium")
    if chromium is None:
        raise SystemExit("chromium not found (apt-get install chromium)")
    out: dict = {}
    n_meshes = expected_robot_meshes()
    with sync_playwright() as p:
        # The browser is up first, so the start-up figure is the studio's, not Chromium's launch.
        t_launch = time.time()
        browser = p.chromium.launch(executable_path=chromium, args=CHROMIUM_ARGS)
        page = browser.new_page(viewport={"width": 1400, "height": 900})
        page.add_init_script(DRAW_HOOK)
        out["chromium_launch_s"] = time.time() - t_launch
        port = free_port()
        log_lines: list[str] = []
        t_process_start = time.time()
        proc = subprocess.Popen([sys.executable, "-m", "studio", "serve", "--port", str(port), "--token", TOKEN],
                                cwd=ROOT,
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                                env={**os.environ, "PYTHONUNBUFFERED": "1"})
        reader = threading.Thread(target=lambda: log_lines.extend(proc.stderr), daemon=True)
        reader.start()
        try:
            wait_http(port)
            out["server_listening_s"] = time.time() - t_process_start
            out.update(_drive(page, port, steps, t_process_start, n_meshes, compare))
        finally:
            proc.terminate()
            proc.wait(10)
        browser.close()
        reader.join(5)
    out.update(_server_log_figures(log_lines))
    return out


BARE_SERVER = """
import sys, time
import viser
server = viser.ViserServer(port=int(sys.argv[1]), verbose=False)
if sys.argv[2] == "robot":
    from solvers.robot.registry import DEFAULT_ROBOT, load_robot
    from studio.urdf_view import UrdfView
    server.scene.add_frame("/robot/base", show_axes=False)
    UrdfView(server, load_robot(DEFAULT_ROBOT).urdf_path, root_node_name="/robot/base")
server.gui.add_markdown("**Status:** ready")
time.sleep(120)
"""


def floor_figures() -> dict:
    """The start-up figure for a bare viser page, with and without the robot (same browser set-up),
    and the page's own share: navigation to ready, for the bare robot page and for the studio
    opened only once its server has loaded the clip (no server work left to compete with)."""
    from playwright.sync_api import sync_playwright

    out: dict = {}
    expected = expected_index_counts()
    variants = (("plain", "bare_viser_ready_page_s", None), ("robot", "bare_viser_robot_ready_page_s",
                                                               "bare_viser_robot_page_s"),
                ("studio", None, "studio_page_after_server_ready_s"))
    with sync_playwright() as p:
        for variant, key, page_key in variants:
            # A fresh browser each time, as for the studio: Chromium keeps compiled shaders
            # between pages of one browser.
            browser = p.chromium.launch(executable_path=shutil.which("chromium"), args=CHROMIUM_ARGS)
            page = browser.new_page(viewport={"width": 1400, "height": 900})
            page.add_init_script(DRAW_HOOK)
            port = free_port()
            t_start = time.time()
            cmd = ([sys.executable, "-m", "studio", "serve", "--port", str(port), "--token", TOKEN]
                   if variant == "studio"
                   else [sys.executable, "-c", BARE_SERVER, str(port), variant])
            proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
            log_lines: list[str] = []
            reader = threading.Thread(target=lambda: log_lines.extend(proc.stderr), daemon=True)
            reader.start()
            try:
                wait_http(port)
                if variant == "studio":
                    while not any("ready:" in line for line in log_lines):
                        if time.time() - t_start > 60:
                            raise TimeoutError("the studio never logged ready")
                        time.sleep(0.05)
                    time.sleep(0.5)
                t_goto = time.time()
                page.goto(f"http://127.0.0.1:{port}/?token={TOKEN}")
                page.locator("p", has_text="ready").first.wait_for(timeout=30_000)
                page.evaluate(TWO_FRAMES)
                t_ready = time.time()
                t_drawn = wait_robot_drawn(page, expected) if variant != "plain" else t_ready
                if key is not None:
                    out[key] = max(t_ready, t_drawn) - t_start
                if page_key is not None:
                    out[page_key] = max(t_ready, t_drawn) - t_goto
            finally:
                proc.terminate()
                proc.wait(10)
                page.close()
                browser.close()
                reader.join(5)
    return out


def _server_log_figures(lines: list[str]) -> dict:
    """The server's own start-up phases, from its log (seconds after ``Studio()`` began)."""
    out: dict = {}
    for line in lines:
        if m := re.search(r"studio up in ([0-9.]+) s", line):
            out["server_studio_up_s"] = float(m.group(1))
        if m := re.search(r"ready: .* ([0-9.]+) s after start", line):
            out["server_ready_after_studio_s"] = float(m.group(1))
        if m := re.search(r"process age ([0-9.]+) s", line):
            out["server_ready_s"] = float(m.group(1))
        if m := re.search(r"imports done ([0-9.]+) s after the process started", line):
            out["server_imports_s"] = float(m.group(1))
    return out


TWO_FRAMES = "() => new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)))"

# Records, per animation frame, the index count of every drawElements call the page made in the
# frame before it (epoch ms of the frame, counts). A link mesh is one indexed draw of
# 3 x its triangles; shadows are off, so each visible mesh is drawn once per frame.
DRAW_HOOK = """
(() => {
  const frames = window.__sts_frames = [];
  let current = [];
  for (const C of [WebGLRenderingContext, WebGL2RenderingContext]) {
    const draw = C.prototype.drawElements;
    C.prototype.drawElements = function (mode, count, type, offset) {
      current.push(count);
      return draw.call(this, mode, count, type, offset);
    };
  }
  const tick = () => {
    if (current.length) frames.push([performance.timeOrigin + performance.now(), current]);
    current = [];
    if (frames.length < 2000) requestAnimationFrame(tick);
  };
  requestAnimationFrame(tick);
})();
"""

# The epoch time (s) of the first frame whose draw calls include every expected index count.
FIRST_FRAME_WITH = """(expected) => {
  for (const [t, counts] of window.__sts_frames || []) {
    const left = new Map();
    for (const c of expected) left.set(c, (left.get(c) || 0) + 1);
    for (const c of counts) if (left.has(c)) left.set(c, left.get(c) - 1);
    if ([...left.values()].every(v => v <= 0)) return t / 1000;
  }
  return null;
}"""


def expected_index_counts() -> list[int]:
    """One drawElements index count per robot link mesh (3 x its triangles)."""
    from studio.urdf_view import read_urdf

    return [int(m.faces.size) for m in read_urdf(default_robot_urdf()).meshes.values()]


def wait_robot_drawn(page, expected: list[int], timeout_s: float = 30.0) -> float:
    """Epoch time (s) of the first frame after the one that drew every robot mesh."""
    t0 = time.time()
    while (t := page.evaluate(FIRST_FRAME_WITH, expected)) is None:
        if time.time() - t0 > timeout_s:
            raise TimeoutError("the robot's meshes were never all drawn in one frame")
        page.wait_for_timeout(10)
    return float(t)


def _drive(page, port: int, steps: int, t_process_start: float, n_meshes: int, compare: bool = True) -> dict:
    out: dict = {}
    if True:
        lock = threading.Lock()
        sent: list[float] = []
        robot_msgs: list[float] = []
        meshes: dict[str, float] = {}
        ws_open: list[float] = []

        def on_ws(ws) -> None:
            ws_open.append(time.time())
            ws.on("framesent", lambda payload: _log(sent, payload, None))
            ws.on("framereceived", on_received)

        def on_received(payload) -> None:
            t = time.time()
            _log(robot_msgs, payload, ROBOT_NODE, t)
            if len(meshes) < n_meshes:
                for name in robot_mesh_names(payload):
                    meshes.setdefault(name, t)

        def _log(store: list[float], payload, needle: bytes | None, t: float | None = None) -> None:
            t = time.time() if t is None else t
            if needle is None or needle in _decoded(payload):
                with lock:
                    store.append(t)

        page.on("websocket", on_ws)
        t0 = time.time()
        page.goto(f"http://127.0.0.1:{port}/?token={TOKEN}")
        while len(meshes) < n_meshes:
            page.wait_for_timeout(5)
            if time.time() - t0 > 30:
                raise TimeoutError(f"{len(meshes)} of the robot's {n_meshes} link meshes arrived")
        out["page_open_to_websocket_s"] = ws_open[0] - t0
        out["robot_meshes"] = f"{len(meshes)} / {n_meshes}"
        out["page_open_to_robot_meshes_s"] = max(meshes.values()) - t0
        # The frame after one that drew every link mesh (times are epoch seconds, as the page's).
        t_drawn = wait_robot_drawn(page, expected_index_counts())
        out["page_open_to_first_robot_frame_s"] = t_drawn - t0
        out["process_start_to_robot_drawn_s"] = t_drawn - t_process_start

        page.locator("p", has_text="ready").first.wait_for(timeout=30_000)
        out["page_open_to_ready_status_s"] = time.time() - t0
        # Ready and drawn: two frames after the status is in the page, and the robot drawn.
        page.evaluate(TWO_FRAMES)
        out["process_start_to_ready_page_s"] = max(time.time(), t_drawn) - t_process_start
        page.wait_for_timeout(300)
        rtt = page.evaluate("""async (n) => {
            const out = [];
            for (let i = 0; i < n; i++) {
                const t = performance.now();
                await fetch('/?ping=' + i, {cache: 'no-store'}).then(r => r.arrayBuffer());
                out.push(performance.now() - t);
            }
            return out;
        }""", 30)
        out["idle_round_trip_ms"] = {"median": statistics.median(rtt), "p90": percentile(rtt, 0.9),
                                     "max": max(rtt), "n": len(rtt)}
        # A frame after seat-off: on the seat the pose is the seated pass's whatever the weights.
        frame_box = page.locator("xpath=//label[normalize-space(text())='Frame']/ancestor::div"
                                 "[contains(@class,'mantine-Flex-root')][1]//input[contains(@class,'NumberInput-input')]").first
        frame_box.click()
        frame_box.press("Control+a")
        frame_box.type(str(WEIGHT_FRAME), delay=20)
        frame_box.press("Enter")
        page.get_by_text(f"frame {WEIGHT_FRAME} /").wait_for(timeout=10_000)
        page.get_by_role("tab", name="IK").click()
        page.wait_for_timeout(300)
        thumb = page.locator("xpath=//label[normalize-space(text())='Arms']/ancestor::div"
                             "[contains(@class,'mantine-Flex-root')][1]//*[@role='slider']").first
        thumb.focus()
        latencies: list[float] = []
        for i in range(steps):
            with lock:
                sent.clear()
                robot_msgs.clear()
            thumb.press("ArrowRight" if i % 2 == 0 else "ArrowLeft")
            t_wait = time.time()
            while True:
                with lock:
                    ready = bool(sent) and any(t > sent[0] for t in robot_msgs)
                    if ready:
                        first_sent = sent[0]
                        first_pose = next(t for t in robot_msgs if t > first_sent)
                if ready:
                    break
                if time.time() - t_wait > 5:
                    raise TimeoutError("no robot pose update after a weight change")
                page.wait_for_timeout(1)
            latencies.append(1000 * (first_pose - first_sent))
            page.wait_for_timeout(120)  # let the status message settle before the next step
        out["weight_to_pose_ms"] = {"median": statistics.median(latencies),
                                    "p90": percentile(latencies, 0.9), "max": max(latencies),
                                    "n": len(latencies)}
        if not compare:
            return out
        page.get_by_role("tab", name="Compare").click()
        page.wait_for_timeout(300)
        t_click = time.time()
        page.get_by_role("button", name="Compare identified / CAD / markers-only").click()
        page.locator("p", has_text="compared in").first.wait_for(timeout=60_000)
        out["compare_view_s"] = time.time() - t_click
        out["compare_status"] = page.locator("p", has_text="compared in").first.inner_text()
    return out


def server_figures(steps: int) -> dict:
    """set_weight + redraw inside the server (no browser attached), for the breakdown."""
    import solvers
    from studio.app import Studio

    app = Studio(port=free_port())
    app.ready.wait(60)
    app.jobs.wait(60)
    # The browser's frame: at frame 60, still seated, a weight change re-plans the seat pass
    # (0.7 s) since 41f0659, where before it returned the cached seated pose.
    app.state.set_frame(WEIGHT_FRAME)
    times = []
    for i in range(steps):
        t = time.perf_counter()
        app.state.set_weight("arms", 0.5 + 0.1 * (i % 5))
        app.redraw()
        times.append(1000 * (time.perf_counter() - t))
    out = {"server_weight_to_pose_ms": {"median": statistics.median(times), "p90": percentile(times, 0.9),
                                        "max": max(times), "n": steps},
           "server_startup_s": app.startup_s, "solvers": str(Path(solvers.__file__).parent)}
    app.stop()
    return out


def compare_against(rev: str, steps: int, rounds: int, as_json: bool) -> int:
    """Weight-to-pose on ``rev``'s studio and on this checkout's, alternating (benchmarks/against.py)."""
    from against import Figure, interleaved, print_ratios, ratios

    figures = [
        Figure("weight_to_pose_ms", lambda m: m["weight_to_pose_ms"]["median"], False,
               "ms, browser key press to the pose message, median"),
        Figure("weight_to_pose_p90_ms", lambda m: m["weight_to_pose_ms"]["p90"], False, "ms, p90"),
        Figure("server_weight_to_pose_ms", lambda m: m["server_weight_to_pose_ms"]["median"], False,
               "ms, set_weight + redraw in the server, median"),
        Figure("idle_round_trip_ms", lambda m: m["idle_round_trip_ms"]["median"], False,
               "ms, the idle baseline"),
    ]
    runs = interleaved(rev, "ui_latency.py", ["--weight-only", "--steps", str(steps)], rounds)
    result = ratios(rev, runs, figures)
    if as_json:
        print(json.dumps(result))
    else:
        print_ratios(result)
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=30)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--floor", action="store_true",
                    help="also time a bare viser page (with and without the robot) on this machine")
    ap.add_argument("--weight-only", action="store_true",
                    help="only the weight-to-pose figures (browser and server), no compare view")
    ap.add_argument("--against", metavar="REV",
                    help="also measure git revision REV's studio (weight-to-pose only), alternating runs")
    ap.add_argument("--rounds", type=int, default=4, help="with --against: runs of each tree")
    args = ap.parse_args()
    if args.against:
        return compare_against(args.against, args.steps, args.rounds, args.json)

    figures = browser_figures(args.steps, compare=not args.weight_only)
    if args.floor:
        figures.update(floor_figures())
    figures.update(server_figures(args.steps))
    if args.weight_only:
        print(json.dumps(figures) if args.json else figures)
        return 0
    figures["target_weight_to_pose_ms"] = 50.0
    figures["meets_target"] = figures["weight_to_pose_ms"]["median"] <= 50.0
    idle = figures["idle_round_trip_ms"]["median"]
    figures["weight_to_pose_minus_idle_ms"] = figures["weight_to_pose_ms"]["median"] - idle
    figures["robot_drawn_minus_idle_s"] = figures["process_start_to_robot_drawn_s"] - idle / 1000.0
    figures["ready_page_minus_idle_s"] = figures["process_start_to_ready_page_s"] - idle / 1000.0
    figures["meets_startup_target"] = figures["process_start_to_ready_page_s"] <= 3.0
    if "bare_viser_ready_page_s" in figures:
        # Whether any viser page could meet the start-up target on this machine: a bare server
        # with one line of text, then with the robot as well.
        figures["bare_viser_meets_startup_target"] = figures["bare_viser_ready_page_s"] <= 3.0
        figures["bare_viser_robot_meets_startup_target"] = figures["bare_viser_robot_ready_page_s"] <= 3.0
    if "studio_page_after_server_ready_s" in figures:
        figures["studio_page_over_bare_s"] = (figures["studio_page_after_server_ready_s"]
                                              - figures["bare_viser_robot_page_s"])
    if "bare_viser_robot_ready_page_s" in figures:
        figures["studio_over_bare_robot_s"] = (figures["process_start_to_ready_page_s"]
                                               - figures["bare_viser_robot_ready_page_s"])
    figures["meets_compare_target"] = figures["compare_view_s"] <= 10.0

    if args.json:
        print(json.dumps(figures))
    else:
        for k, v in figures.items():
            if isinstance(v, dict):
                v = ", ".join(f"{kk} {vv:.1f}" if isinstance(vv, float) else f"{kk} {vv}" for kk, vv in v.items())
            elif isinstance(v, float):
                v = f"{v:.3f}"
            print(f"{k}: {v}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
