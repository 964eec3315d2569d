"""``finken bench viewer``: what the live view costs and delivers, with 100 and 1000 finkens.

For each finken count N (the swarm behaviour; N finkens on the core benchmark's grid
at 2.4 m in a room grown to about 4 m² per finken):

* ``rtf_*`` — the simulation's real-time factor **as fast as possible** (no pacing)
  without a view server, with a server but no browser, and with one client
  connected: how much drawing slows the simulation (same process, same GIL);
* ``client`` — a websocket client in another process that reads every frame as
  fast as it can: frames per second that carried the finken update, bytes per frame;
* ``server_ms_per_frame`` — the drawing thread's time per frame (snapshot → arrays
  → viser's queue) and the CPU time of viser's event-loop thread per frame (message
  serialisation, compression, websocket writes), both with that one client;
* ``real_time`` — paced at real time with the client connected: the real-time
  factor reached and the frames delivered;
* ``browser`` — the same, paced, in headless Chromium (software WebGL: SwiftShader)
  when ``/usr/bin/chromium`` and Playwright are there: websocket frames the page
  received per second and the page's animation frames per second.

The view draws at most 30 frames per second; a frame is drawn only when the
simulation has published a new snapshot and someone is connected.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
from typing import Any

from ..episode import Episode
from ..viewer.loop import SimulationRunner
from .swarm import GridSwarm

CHROMIUM = "/usr/bin/chromium"


def _runner(n: int, speed: float | None) -> SimulationRunner:
    """N finkens at 2.4 m on the grid, flying the swarm behaviour, in the live view's runner."""
    return SimulationRunner(lambda: Episode(GridSwarm(finkens=n), 0), speed=speed)


def _rtf_while_watched(runner, view, seconds: float, settle: float, browser: bool) -> dict:
    """The real-time factor while a client (websocket or Chromium) watches, and what it received."""
    holder: dict = {}
    client = threading.Thread(target=lambda: holder.update(_client(view.url, seconds + settle + 0.5, browser)))
    client.start()
    time.sleep(settle)
    result = {"rtf": round(_rtf(runner, seconds), 2)}
    client.join()
    if browser:
        result.update(holder)
    else:
        result["client"] = holder
    return result


def _rtf(runner: SimulationRunner, seconds: float) -> float:
    t0, w0 = runner.sim.time, time.perf_counter()
    time.sleep(seconds)
    return (runner.sim.time - t0) / (time.perf_counter() - w0)


def _thread_cpu(thread: threading.Thread | None) -> float:
    if thread is None or thread.ident is None:
        return float("nan")
    try:
        return time.clock_gettime(time.pthread_getcpuclockid(thread.ident))
    except (OSError, AttributeError):  # pragma: no cover - not Linux
        return float("nan")


def _viser_thread(view) -> threading.Thread | None:
    """The thread running viser's event loop (serialisation and websocket writes)."""
    return getattr(view.server._websock_server, "_server_thread", None)


def _client(url: str, seconds: float, browser: bool) -> dict:
    """Run the measuring client in another interpreter; its JSON result."""
    command = [sys.executable, "-m", "finken.bench.viewer", "--client", url, str(seconds)]
    if browser:
        command.append("--browser")
    done = subprocess.run(command, capture_output=True, text=True, timeout=seconds + 120)
    if done.returncode != 0:
        return {"error": (done.stderr.strip().splitlines() or ["failed"])[-1]}
    return json.loads(done.stdout.strip().splitlines()[-1])


def _measure(n: int, seconds: float, browser: bool) -> dict[str, Any]:
    from ..viewer.server import LiveView

    out: dict[str, Any] = {"finkens": n}
    runner = _runner(n, None).start()
    time.sleep(min(1.0, seconds / 2))  # warm up (numba, caches)
    out["rtf_no_view"] = round(_rtf(runner, seconds), 2)

    view = LiveView(runner, port=0)
    loop_thread = _viser_thread(view)
    view.start()
    out["rtf_view_no_client"] = round(_rtf(runner, seconds), 2)

    holder: dict[str, Any] = {}
    client = threading.Thread(target=lambda: holder.update(_client(view.url, seconds + 3.0, False)))
    client.start()
    time.sleep(2.5)  # the client connects and gets the scene
    frames0, draw0, cpu0 = view.frames, view.draw_seconds, _thread_cpu(loop_thread)
    out["rtf_with_client"] = round(_rtf(runner, seconds), 2)
    frames = view.frames - frames0
    loop_cpu = _thread_cpu(loop_thread) - cpu0
    client.join()
    out["client"] = holder
    out["server_ms_per_frame"] = {
        "frames_drawn_per_s": round(frames / seconds, 1),
        "drawing_thread": round(1000 * (view.draw_seconds - draw0) / max(frames, 1), 3),
        "viser_event_loop_cpu": round(1000 * loop_cpu / max(frames, 1), 3),
    }
    runner.set_speed(1.0)
    runner.flush()
    out["real_time"] = _rtf_while_watched(runner, view, seconds, settle=2.5, browser=False)
    if browser:
        out["browser"] = _rtf_while_watched(runner, view, seconds, settle=8.0, browser=True)
    view.stop()
    runner.stop()
    return out


def run(counts=(100, 1000), quick: bool = False) -> dict:
    seconds = 2.0 if quick else 5.0
    browser = os.path.exists(CHROMIUM)
    try:
        import playwright  # noqa: F401
    except ImportError:
        browser = False
    return {
        "benchmark": "viewer",
        "seconds_per_measurement": seconds,
        "fps_cap": 30,
        "browser": "headless chromium, software WebGL" if browser else None,
        "results": [_measure(n, seconds, browser) for n in counts],
    }


# ------------------------------------------------------------ the client process
def _finken_update(payload: bytes) -> bool:
    """True if a viser websocket frame carries the update of the /finkens node."""
    import msgspec
    import zstandard

    size = int.from_bytes(payload[0:8], "little")
    compressed = int.from_bytes(payload[8:16], "little")
    inner = zstandard.ZstdDecompressor().decompress(payload[16 : 16 + compressed], max_output_size=size)
    for message in msgspec.msgpack.decode(inner).get("messages", ()):
        if (
            message.get("type") == "SceneNodeUpdateMessage"
            and message.get("name") == "/finkens"
            and "batched_positions" in message.get("updates", {})
        ):
            return True
    return False


#: The first message a browser sends: viser counts a client as connected from it.
CAMERA = {
    "type": "ViewerCameraMessage",
    "wxyz": [1.0, 0.0, 0.0, 0.0],
    "position": [0.0, -20.0, 15.0],
    "fov": 1.0,
    "near": 0.01,
    "far": 1000.0,
    "image_height": 720,
    "image_width": 1280,
    "look_at": [0.0, 0.0, 0.0],
    "up_direction": [0.0, 0.0, 1.0],
}


def _websocket_client(url: str, seconds: float) -> dict:
    import msgspec
    import viser
    from websockets.sync.client import connect

    frames = updates = size = 0
    with connect(
        url.replace("http", "ws"), subprotocols=[f"viser-v{viser.__version__}"], max_size=2**26, open_timeout=20
    ) as ws:
        ws.send(msgspec.msgpack.encode(CAMERA))
        end = time.monotonic() + 1.5
        while time.monotonic() < end:  # the backlog: scene and GUI
            ws.recv(timeout=5)
        start = time.monotonic()
        while time.monotonic() - start < seconds - 1.5:
            payload = ws.recv(timeout=5)
            frames += 1
            if _finken_update(payload):
                updates += 1
                size += len(payload)
        elapsed = time.monotonic() - start
    return {
        "frames_per_s": round(frames / elapsed, 1),
        "finken_updates_per_s": round(updates / elapsed, 1),
        "kib_per_update": round(size / max(updates, 1) / 1024, 1),
    }


def _browser_client(url: str, seconds: float) -> dict:
    import tempfile

    from playwright.sync_api import sync_playwright

    args = [
        "--no-sandbox",
        "--disable-gpu",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--no-first-run",
    ]
    with tempfile.TemporaryDirectory() as profile, sync_playwright() as p:
        context = p.chromium.launch_persistent_context(
            profile, executable_path=CHROMIUM, headless=True, args=args, viewport={"width": 1280, "height": 720}
        )
        page = context.new_page()
        counts = {"frames": 0}
        page.on(
            "websocket", lambda ws: ws.on("framereceived", lambda _: counts.__setitem__("frames", counts["frames"] + 1))
        )
        page.goto(url)
        page.locator("p", has_text="sim time").first.wait_for(timeout=60000)
        page.wait_for_timeout(3000)
        f0, t0 = counts["frames"], time.monotonic()
        raf = page.evaluate(
            """(ms) => new Promise(done => { let n = 0; const t0 = performance.now();
            const tick = () => { n++; if (performance.now() - t0 < ms) requestAnimationFrame(tick);
            else done(n / ((performance.now() - t0) / 1000)); }; requestAnimationFrame(tick); })""",
            max(1000, int((seconds - 6) * 1000)),
        )
        elapsed = time.monotonic() - t0
        frames = counts["frames"] - f0
        context.close()
    return {"websocket_frames_per_s": round(frames / elapsed, 1), "animation_frames_per_s": round(float(raf), 1)}


if __name__ == "__main__":  # python -m finken.bench.viewer --client URL SECONDS [--browser]
    if len(sys.argv) >= 4 and sys.argv[1] == "--client":
        url, seconds = sys.argv[2], float(sys.argv[3])
        result = _browser_client(url, seconds) if "--browser" in sys.argv else _websocket_client(url, seconds)
        print(json.dumps(result))
    else:
        print(json.dumps(run(quick="--quick" in sys.argv), indent=2))
