"""What a browser may send to the live view, checked before viser acts on it.

viser decodes every websocket message into one of its message classes — any of
them, the server's own included — and hands it to whatever handlers it registered
(file uploads, forms, scene clicks, share tunnels, …). The live view needs three:

* ``ViewerCameraMessage`` — the page's camera (viser counts a page as connected from
  its first one): every number finite, the vectors of the right length and not zero,
  ``0 < fov < π``, ``0 < near < far``, image sizes in ``0 … 16384`` (a hidden canvas has 0);
* ``GuiUpdateMessage`` — a control the view made, only its ``value``, of the right
  type and range (each control's validator);
* ``CommandTriggerMessage`` — a command the view made (SPACE, P, the palette).

:class:`ProtocolGuard` takes viser's dispatch: a message of any other type, or one
that fails its check, is dropped with a log line (at most :data:`LOG_LINES_PER_SECOND`
a second, the rest counted), and viser's handlers never see it. Each connection's
largest message is :data:`MAX_MESSAGE_BYTES`; websockets closes a connection whose
message is larger (code 1009) from the frame's header, before reading its body, so
nothing upload-like is ever held.

Floods: a connection that sends more than :data:`MAX_MESSAGES_PER_SECOND` messages in
a second is closed (code 1008, one log line). Clicks (a button or its command) pass a token bucket per action,
:data:`CLICK_RATES` — a burst, then a steady rate, over all browsers together; the
clicks beyond are dropped and counted in a log line and the page's notice. Values
(sliders, dropdowns) pass a bucket per control, :data:`VALUE_RATE`; the values beyond
are not dropped but coalesced: the newest waits for the next token and the ones it
replaces are never applied, so the last value to arrive is always applied.
"""

from __future__ import annotations

import logging
import math
import numbers
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

log = logging.getLogger("finken.viewer")

#: The largest websocket message a browser may send (bytes); the page's are a few hundred.
MAX_MESSAGE_BYTES = 64 * 1024
#: Clicks per action: (burst, then per second), over all browsers together.
CLICK_RATES: dict[str, tuple[int, float]] = {"add": (5, 5.0), "pause": (5, 5.0), "reset": (1, 1.0)}
#: Value updates per control: (burst, then per second); the newest beyond waits for a token.
VALUE_RATE: tuple[int, float] = (10, 20.0)
#: Messages one connection may send in a second; a connection that sends more is closed (1008).
#: A page sends at most about a hundred (its camera 50 a second, a slider dragged, a key held).
MAX_MESSAGES_PER_SECOND = 300
#: Log lines about dropped messages, at most this many a second (the rest are counted).
LOG_LINES_PER_SECOND = 20
#: The message types the live view takes; everything else is dropped.
ACCEPTED = ("ViewerCameraMessage", "GuiUpdateMessage", "CommandTriggerMessage")
#: Types dropped with a line of their own (the view stays local: no public share tunnel).
REFUSED = {"ShareUrlRequest": "a share-tunnel request", "ShareUrlDisconnect": "a share-tunnel request"}
LARGEST_IMAGE_SIDE = 16384
LARGEST_COORDINATE = 1e9
CLOSE_MESSAGE_TOO_BIG = 1009
CLOSE_POLICY_VIOLATION = 1008
#: Seconds a flooding connection gets to finish the closing handshake before it is cut.
CLOSE_GRACE = 0.25

Validator = Callable[[Any], "str | None"]


class RateLimitedLog:
    """At most ``per_second`` log lines a second; the rest are counted and reported."""

    def __init__(self, per_second: int = LOG_LINES_PER_SECOND) -> None:
        self.per_second = per_second
        self._window = 0.0
        self._count = 0
        self._suppressed = 0
        self._lock = threading.Lock()

    def warning(self, message: str, *args: Any) -> None:
        with self._lock:
            now = time.monotonic()
            if now - self._window >= 1.0:
                if self._suppressed:
                    log.warning("finken viewer: %d more messages from browsers were ignored", self._suppressed)
                self._window, self._count, self._suppressed = now, 0, 0
            if self._count >= self.per_second:
                self._suppressed += 1
                return
            self._count += 1
        log.warning(message, *args)


class TokenBucket:
    """``burst`` tokens at first, refilled at ``rate`` a second up to ``burst``."""

    def __init__(self, burst: int, rate: float, clock: Callable[[], float] = time.monotonic) -> None:
        if burst < 1 or not rate > 0:
            raise ValueError(f"a token bucket needs burst >= 1 and rate > 0, not {burst}, {rate}")
        self.burst, self.rate, self.clock = int(burst), float(rate), clock
        self._tokens, self._last = float(burst), clock()

    def _refill(self) -> None:
        now = self.clock()
        self._tokens = min(self.burst, self._tokens + (now - self._last) * self.rate)
        self._last = now

    def take(self) -> bool:
        self._refill()
        if self._tokens >= 1.0:
            self._tokens -= 1.0
            return True
        return False

    def wait(self) -> float:
        """Seconds until a token is there."""
        self._refill()
        return max(0.0, (1.0 - self._tokens) / self.rate)


@dataclass
class _Input:
    """A control the view made: its validator and its gate."""

    label: str
    validator: Validator
    bucket: TokenBucket
    click: bool  # a click (dropped beyond the rate) or a value (coalesced)
    action: str | None = None


class ProtocolGuard:
    """Takes a viser server's message dispatch; see the module docs.

    ``notice(text)`` shows a line to the user (the page's notice), called at most once
    a second per action whose clicks were dropped.
    """

    def __init__(self, server: Any, notice: Callable[[str], None] | None = None) -> None:
        self.server = server
        self.ignored = RateLimitedLog()
        self.connections = RateLimitedLog()  # connections closed: not drowned by the dropped messages
        self.notice = notice
        self._inputs: dict[str, _Input] = {}
        self._commands: dict[str, _Input] = {}
        self._actions: dict[str, TokenBucket] = {}
        self._dropped: dict[str, int] = {}
        self._last_drop_report: dict[str, float] = {}
        self._pending: dict[str, tuple[int, Any]] = {}  # control uuid → the newest waiting (client, message)
        self._timers: set[str] = set()
        self._client_dispatch: dict[int, Callable] = {}
        self._connections: dict[int, Any] = {}
        self._budgets: dict[int, list[float]] = {}  # client → [window start, messages in it]
        self._ws = server._websock_server  # viser's dispatcher: no public hook exists
        self._dispatch = self._ws._handle_incoming_message
        self._loop = server.get_event_loop()

    # ----------------------------------------------------------- registration
    def add_input(self, handle: Any, validator: Validator, *, action: str | None = None, label: str = "") -> None:
        """A control the view made; ``action`` (a :data:`CLICK_RATES` key) makes it a rate-limited click."""
        self._inputs[handle._impl.uuid] = self._input(label or str(getattr(handle, "label", "")), validator, action)

    def add_command(self, handle: Any, action: str) -> None:
        self._commands[handle._impl.uuid] = self._input(handle._impl.props.label, _any, action)

    def _input(self, label: str, validator: Validator, action: str | None) -> _Input:
        if action is None:
            return _Input(label, validator, TokenBucket(*VALUE_RATE), click=False)
        if action not in self._actions:
            self._actions[action] = TokenBucket(*CLICK_RATES[action])
        return _Input(label, validator, self._actions[action], click=True, action=action)

    def check_update(self, message: Any) -> str | None:
        """Why a GUI update is refused (None: it may pass)."""
        uuid = getattr(message, "uuid", None)
        updates = getattr(message, "updates", None)
        if not isinstance(uuid, str) or uuid not in self._inputs:
            return f"an update for an unknown element {str(uuid)[:40]!r}"
        if not isinstance(updates, dict) or set(updates) != {"value"}:
            keys = sorted(map(str, updates)) if isinstance(updates, dict) else type(updates).__name__
            return f"an update of {keys} (only 'value' may change)"
        return self._inputs[uuid].validator(updates["value"])

    # ----------------------------------------------------------------- hooks
    def install(self) -> None:
        """Put the guard in front of viser's handlers (the server's and each connection's)."""
        self._ws._handle_incoming_message = self._on_message
        self._ws._client_connect_cb.insert(0, self._on_connect)  # first: before any frame is read
        self._ws.on_client_disconnect(self._on_disconnect)

    def _on_connect(self, connection: Any) -> None:
        client_id = connection.client_id
        socket = self._ws._live_connections.get(client_id)
        if socket is not None:
            protocol = socket.protocol
            if hasattr(protocol, "max_message_size"):
                protocol.max_message_size = MAX_MESSAGE_BYTES
            else:  # pragma: no cover - older websockets
                protocol.max_size = MAX_MESSAGE_BYTES
            self._connections[client_id] = socket
        self._budgets[client_id] = [time.monotonic(), 0]
        # the connection's own handlers (its camera) run only for a message the guard let pass
        self._client_dispatch[client_id] = connection._handle_incoming_message
        connection._handle_incoming_message = _nothing

    def _on_disconnect(self, connection: Any) -> None:
        client_id = connection.client_id
        self._client_dispatch.pop(client_id, None)
        self._budgets.pop(client_id, None)
        socket = self._connections.pop(client_id, None)
        sent = getattr(getattr(socket, "protocol", None), "close_sent", None)  # what the server closed it with
        if getattr(sent, "code", None) == CLOSE_MESSAGE_TOO_BIG:
            self.connections.warning(
                "finken viewer: closed browser %s's connection: it sent a message over the %d KiB cap",
                client_id,
                MAX_MESSAGE_BYTES // 1024,
            )

    async def _on_message(self, client_id: int, message: Any) -> None:
        if not self._within_budget(client_id):
            return
        name = type(message).__name__
        if name not in ACCEPTED:
            what = REFUSED.get(name)
            if what is not None:
                self.ignored.warning(
                    "finken viewer: refused %s from browser %s (the view stays local)", what, client_id
                )
            else:
                self.ignored.warning(
                    "finken viewer: ignored a %s message from browser %s (not one the live view takes)", name, client_id
                )
            return
        if name == "ViewerCameraMessage":
            problem = check_camera(message)
            if problem is not None:
                self.ignored.warning("finken viewer: ignored a camera message from browser %s: %s", client_id, problem)
                return
            await self._deliver(client_id, message)
            return
        if name == "GuiUpdateMessage":
            problem = self.check_update(message)
            control = self._inputs.get(message.uuid) if problem is None else None
        else:
            control = self._commands.get(message.uuid) if isinstance(message.uuid, str) else None
            problem = None if control is not None else f"an unknown command {str(message.uuid)[:40]!r}"
        if problem is None and client_id not in self.server.get_clients():
            problem = "an update before the browser finished connecting (no camera message yet)"
        if problem is not None:
            self.ignored.warning("finken viewer: ignored a message from browser %s: %s", client_id, problem)
            return
        if control.click:
            if control.bucket.take():
                await self._deliver(client_id, message)
            else:
                self._drop_click(control)
            return
        uuid = message.uuid
        if uuid not in self._pending and control.bucket.take():
            await self._deliver(client_id, message)
            return
        self._pending[uuid] = (client_id, message)  # the newest waits; the one it replaces is never applied
        if uuid not in self._timers:
            self._timers.add(uuid)
            self._loop.call_later(control.bucket.wait(), self._release, uuid)

    def _within_budget(self, client_id: int) -> bool:
        """Count the message; past :data:`MAX_MESSAGES_PER_SECOND` the connection is closed."""
        budget = self._budgets.get(client_id)
        if budget is None:  # in flight when its connection closed
            return False
        now = time.monotonic()
        if now - budget[0] >= 1.0:
            budget[0], budget[1] = now, 0
        budget[1] += 1
        if budget[1] <= MAX_MESSAGES_PER_SECOND:
            return True
        if budget[1] == MAX_MESSAGES_PER_SECOND + 1:
            self.connections.warning(
                "finken viewer: closing browser %s's connection: more than %d messages in a second",
                client_id,
                MAX_MESSAGES_PER_SECOND,
            )
            socket = self._connections.get(client_id)
            if socket is not None:
                self._loop.create_task(socket.close(CLOSE_POLICY_VIOLATION, "too many messages"))
                # the closing handshake waits for the flooder's reply; the flood must stop now
                self._loop.call_later(CLOSE_GRACE, _abort, socket)
        return False

    def _release(self, uuid: str) -> None:
        """A coalesced value's turn (on viser's event loop)."""
        control = self._inputs[uuid]
        if not control.bucket.take():
            self._loop.call_later(control.bucket.wait(), self._release, uuid)
            return
        self._timers.discard(uuid)
        client_id, message = self._pending.pop(uuid)
        if client_id in self.server.get_clients():  # viser runs the callbacks only for a connected browser
            self._loop.create_task(self._deliver(client_id, message))

    async def _deliver(self, client_id: int, message: Any) -> None:
        await self._dispatch(client_id, message)
        dispatch = self._client_dispatch.get(client_id)
        if dispatch is not None:
            await dispatch(client_id, message)

    def _drop_click(self, control: _Input) -> None:
        action = control.action or control.label
        self._dropped[action] = self._dropped.get(action, 0) + 1
        now = time.monotonic()
        if now - self._last_drop_report.get(action, -math.inf) < 1.0:
            return
        self._last_drop_report[action] = now
        _burst, rate = CLICK_RATES[action]
        text = f"ignored {self._dropped[action]} {action.capitalize()} clicks so far (at most {rate:g} a second)"
        self.ignored.warning("finken viewer: %s", text)
        if self.notice is not None:
            self.notice(text)


# -------------------------------------------------------------- validators
def _abort(socket: Any) -> None:
    transport = getattr(socket, "transport", None)
    if transport is not None and not transport.is_closing():
        transport.abort()


async def _nothing(client_id: int, message: Any) -> None:
    return None


def _any(value: Any) -> str | None:
    return None


def is_click(value: Any) -> str | None:
    return None if value is True else f"a button value {value!r} (a click is true)"


def one_of(options: Sequence[str]) -> Validator:
    options = tuple(options)

    def check(value: Any) -> str | None:
        if not isinstance(value, str) or value not in options:
            return f"{str(value)[:40]!r} is not one of the options"
        return None

    return check


def number_in(low: float, high: float) -> Validator:
    def check(value: Any) -> str | None:
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            return f"a slider value {str(value)[:40]!r} that is not a number"
        if not math.isfinite(float(value)) or not low <= float(value) <= high:
            return f"a slider value {value!r} outside [{low:g}, {high:g}]"
        return None

    return check


def _vector(message: Any, name: str, length: int) -> str | None:
    value = getattr(message, name, None)
    if not isinstance(value, (list, tuple)) or len(value) != length:
        return f"{name} is not {length} numbers"
    if not all(isinstance(v, numbers.Real) and not isinstance(v, bool) for v in value):
        return f"{name} is not {length} numbers"
    if not all(math.isfinite(v) and abs(v) <= LARGEST_COORDINATE for v in value):
        return f"{name} {tuple(value)} is not finite (or beyond {LARGEST_COORDINATE:g})"
    return None


def check_camera(message: Any) -> str | None:
    """Why a camera message is refused (None: it may pass)."""
    for name, length in (("wxyz", 4), ("position", 3), ("look_at", 3), ("up_direction", 3)):
        problem = _vector(message, name, length)
        if problem is not None:
            return problem
    for name in ("wxyz", "up_direction"):
        if not any(getattr(message, name)):
            return f"{name} is zero"
    numbers_ = {name: getattr(message, name, None) for name in ("fov", "near", "far")}
    for name, value in numbers_.items():
        if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
            return f"{name} {str(value)[:40]!r} is not a finite number"
    if not 0 < numbers_["fov"] < math.pi:
        return f"fov {numbers_['fov']!r} is not within (0, pi)"
    if not 0 < numbers_["near"] < numbers_["far"]:
        return f"near {numbers_['near']!r} and far {numbers_['far']!r} are not 0 < near < far"
    for name in ("image_height", "image_width"):
        value = getattr(message, name, None)
        if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= LARGEST_IMAGE_SIDE:
            return f"{name} {str(value)[:40]!r} is not a whole number in 0 … {LARGEST_IMAGE_SIDE}"
    return None


class ConnectionErrorFilter(logging.Filter):
    """Turns websockets' "connection handler failed" traceback into one log line."""

    def __init__(self, limiter: RateLimitedLog) -> None:
        super().__init__()
        self.limiter = limiter

    def filter(self, record: logging.LogRecord) -> bool:
        if record.getMessage() == "connection handler failed" and record.exc_info:
            error = record.exc_info[1]
            self.limiter.warning(
                "finken viewer: closed a browser connection that sent a malformed message (%s: %s)",
                type(error).__name__,
                str(error)[:200],
            )
            return False
        return True


__all__ = [
    "ACCEPTED",
    "CLICK_RATES",
    "MAX_MESSAGES_PER_SECOND",
    "MAX_MESSAGE_BYTES",
    "VALUE_RATE",
    "ConnectionErrorFilter",
    "ProtocolGuard",
    "RateLimitedLog",
    "TokenBucket",
    "check_camera",
    "is_click",
    "number_in",
    "one_of",
]
