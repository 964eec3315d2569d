"""``finken bench flood``: does the live view keep its simulated-time rate while a client floods it?

A raw websocket client in another process (viser's protocol: msgpack maps) sends, for
``seconds``, at 90 % of the guard's per-connection budget (the most one connection can
keep up without being closed), one of:

* ``unlisted`` — a message type the view does not take (``GuiFormDirtyMessage``);
* ``camera`` — well-formed camera messages;
* ``values`` — slider values in range (coalesced by the guard);
* ``clicks`` — Add clicks, the button and the SPACE command alternately (rate-limited).

The simulation (N finkens on the core benchmark's grid, the swarm behaviour, one
ordinary client watching) runs as fast as possible for the first three, with the
real-time factor measured before each flood and during it (interleaved, so the
machine's load is the same); ``clicks`` adds finkens, which slows any simulation,
so it is measured paced at real time: the factor reached and the finkens added
against the guard's bound (burst + rate × seconds). Each also reports the CPU time of
viser's event-loop thread per message sent (decoding, the guard, viser's handlers):
what a flood takes from the simulation under the GIL, less noisy than the factors. Last, ``unlisted`` as fast as
the client can: the guard closes that connection within a second (how many messages
it got through, and the factor meanwhile).
"""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time
from typing import Any

from ..episode import Episode
from ..viewer.loop import SimulationRunner
from .viewer import CAMERA, GridSwarm, _rtf, _thread_cpu, _viser_thread

KINDS = ("unlisted", "camera", "values", "clicks")


class _Flood:
    """The flooding client in another interpreter (``rate`` messages a second, 0: as fast as it can)."""

    def __init__(self, url: str, kind: str, seconds: float, ids: dict[str, str], rate: float = 0.0) -> None:
        command = [sys.executable, "-m", __name__, "--client", url, kind, str(seconds), str(rate), json.dumps(ids)]
        self.process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        ready = self.process.stdout.readline()  # "sending" once connected
        if not ready.startswith("sending"):
            self.process.kill()
            raise RuntimeError(f"the flood client did not start: {self.process.stderr.read()[-300:]}")

    def result(self, timeout: float = 60.0) -> dict:
        out, err = self.process.communicate(timeout=timeout)
        if self.process.returncode != 0:
            return {"error": (err.strip().splitlines() or ["failed"])[-1]}
        return json.loads(out.strip().splitlines()[-1])


def _while_flooded(runner, view, kind: str, seconds: float, ids: dict[str, str], rate: float) -> dict[str, Any]:
    """Before and during a flood: the real-time factor, and the CPU time of viser's event loop beyond
    the drawing's (per message sent); the finkens added."""
    thread = _viser_thread(view)
    cpu0 = _thread_cpu(thread)
    before = _rtf(runner, seconds)
    base_cpu = _thread_cpu(thread) - cpu0
    flood = _Flood(view.url, kind, seconds + 0.5, ids, rate)
    added, cpu0 = runner.episode.added, _thread_cpu(thread)
    rtf = _rtf(runner, seconds)
    cpu = _thread_cpu(thread) - cpu0
    added = runner.episode.added - added
    client = flood.result()
    sent = rate * seconds if rate > 0 else client.get("messages", 0)
    return {
        "rtf_before": round(before, 2),
        "rtf": round(rtf, 2),
        "finkens_added": added,
        "event_loop_cpu_us_per_message": round(1e6 * (cpu - base_cpu) / max(sent, 1), 1),
        "client": client,
    }


def _measure(n: int, seconds: float) -> dict[str, Any]:
    from ..viewer.guard import CLICK_RATES, MAX_MESSAGES_PER_SECOND
    from ..viewer.server import LiveView

    rate = 0.9 * MAX_MESSAGES_PER_SECOND

    runner = SimulationRunner(lambda: Episode(GridSwarm(finkens=n), 0), speed=None).start()
    view = LiveView(runner, port=0).start()
    ids = {
        "add": view._add_button._impl.uuid,
        "command": next(
            u for u, h in view.server.gui._command_handle_from_uuid.items() if h._impl.props.label == "Add finken"
        ),
        "slider": view._sliders["attraction_repulsion.a"]._impl.uuid,
    }
    watcher = _Flood(view.url, "watch", 2 * seconds * (len(KINDS) + 2) + 10, ids)  # frames drawn and sent
    time.sleep(1.0)
    out: dict[str, Any] = {"finkens": n, "client_messages_per_s": rate, "as_fast_as_possible": {}}
    for kind in KINDS[:-1]:
        out["as_fast_as_possible"][kind] = _while_flooded(runner, view, kind, seconds, ids, rate)
    out["unpaced_flood_is_closed"] = _while_flooded(runner, view, "unlisted", seconds, ids, 0)
    runner.set_speed(1.0)
    runner.flush()
    time.sleep(1.0)
    burst, click_rate = CLICK_RATES["add"]
    out["real_time_clicks"] = {
        **_while_flooded(runner, view, "clicks", seconds, ids, rate),
        "bound_on_finkens_added": f"{burst} + {click_rate:g} per second × {seconds:g} s",
    }
    runner.stop()
    view.stop()
    watcher.process.kill()
    return out


def run(counts=(100,), quick: bool = False) -> dict:
    seconds = 2.0 if quick else 4.0
    return {
        "benchmark": "flood",
        "seconds_per_measurement": seconds,
        "results": [_measure(n, seconds) for n in counts],
    }


# ------------------------------------------------------------ the client process
def _client(url: str, kind: str, seconds: float, rate: float, ids: dict[str, str]) -> dict:
    import itertools

    import msgspec
    import viser
    from websockets.sync.client import connect

    encode = msgspec.msgpack.encode
    if kind == "unlisted":
        payloads = itertools.repeat(encode({"type": "GuiFormDirtyMessage", "uuid": "x"}))
    elif kind == "camera":
        payloads = itertools.repeat(encode(CAMERA))
    elif kind == "values":
        values = [
            encode({"type": "GuiUpdateMessage", "uuid": ids["slider"], "updates": {"value": 0.5 + 0.01 * k}})
            for k in range(100)
        ]
        payloads = itertools.cycle(values)
    elif kind == "clicks":
        payloads = itertools.cycle(
            [
                encode({"type": "GuiUpdateMessage", "uuid": ids["add"], "updates": {"value": True}}),
                encode({"type": "CommandTriggerMessage", "uuid": ids["command"]}),
            ]
        )
    else:  # watch: read frames
        payloads = None
    sent, closed = 0, None
    with connect(
        url.replace("http", "ws"), subprotocols=[f"viser-v{viser.__version__}"], max_size=None, open_timeout=20
    ) as ws:
        ws.send(encode(CAMERA))
        reader = threading.Thread(target=lambda: _drain(ws), daemon=True)
        reader.start()
        print("sending", flush=True)
        start = time.monotonic()
        if payloads is None:
            while time.monotonic() - start < seconds and reader.is_alive():
                time.sleep(0.1)
        else:
            try:
                for payload in payloads:
                    ws.send(payload)
                    sent += 1
                    if rate > 0 and sent % 10 == 0:  # paced: ahead of the rate, wait
                        ahead = sent / rate - (time.monotonic() - start)
                        if ahead > 0:
                            time.sleep(ahead)
                    if sent % 100 == 0 and time.monotonic() - start >= seconds:
                        break
            except Exception as error:  # the server closed the connection
                closed = f"after {time.monotonic() - start:.2f} s: {type(error).__name__}: {error}"[:120]
        elapsed = time.monotonic() - start
    return {"messages_per_s": round(sent / elapsed), "messages": sent, "closed": closed}


def _drain(ws) -> None:
    try:
        while True:
            ws.recv()
    except Exception:
        return


if __name__ == "__main__":  # python -m finken.bench.flood --client URL KIND SECONDS RATE IDS
    if len(sys.argv) >= 7 and sys.argv[1] == "--client":
        url, kind, seconds, rate, ids = sys.argv[2:7]
        print(json.dumps(_client(url, kind, float(seconds), float(rate), json.loads(ids))))
    else:
        print(json.dumps(run(quick="--quick" in sys.argv), indent=2))
