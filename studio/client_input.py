"""What a page may change: values its own widgets could send, nothing else.

viser applies any property update a client sends (``disabled``, ``options``, ``min``...) to the
handle, and casts a value with the type of the current one (``str(3.5)`` for a dropdown,
``float("fastx")`` raising inside its event loop). A crafted client can therefore press a disabled
button, pick a dropdown option that does not exist, or send NaN to a slider. viser has no hook for
checking updates, so ``install_update_filter`` replaces its ``GuiUpdateMessage`` handlers (the
callables in the websocket server's ``_incoming_handlers`` table) with one that checks each update
against the widget's own props first and then calls viser's. The studio's setters still validate
every value by the session's rules; this keeps values no widget can produce from reaching them.
"""
from __future__ import annotations

import inspect
import logging
import math
from typing import Any, Callable

log = logging.getLogger(__name__)

MAX_TEXT_CHARS = 1000


# The numbers a page can send: within JavaScript's safe integers. Past them no widget here means
# anything, and a stored one (or the int an integer number box casts it to) can pass the 64 bits
# that msgpack carries back to the pages.
SAFE_INT_MIN, SAFE_INT_MAX = -(2 ** 53 - 1), 2 ** 53 - 1


def _is_real(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _check_number(label: str, value: Any) -> str | None:
    """A number a widget could send: finite and real. Its range is the panel's to judge: a number
    box sends every keystroke ("0" on the way to "0.45"), and a frame typed past the end means the
    end, so a value outside the widget's bounds goes on to the studio's own rules."""
    if not _is_real(value):
        return f"{label}: expected a number, got {type(value).__name__}"
    if not math.isfinite(value):
        return f"{label}: {value} is not a finite number"
    if not SAFE_INT_MIN <= value <= SAFE_INT_MAX:
        # Stored, it would be sent back to every page, and msgpack cannot carry it: viser's sender
        # raised OverflowError and dropped the connections (the websocket fuzz found it), for a
        # 10**30 and for a 1e300 that an integer number box casts to an int.
        return f"{label}: {value:g} is too large a number"
    return None


def refusal(current: Any, props: Any, updates: dict[str, Any], is_button: bool) -> str | None:
    """Why an update from a client is refused, or None if its widget could have sent it.

    ``current`` is the handle's value now, ``props`` its viser props (label, min, max, options,
    disabled).
    """
    label = str(getattr(props, "label", "") or "a control")
    extra = sorted(set(updates) - {"value"})
    if extra:
        return f"{label}: the page may change only values, not {', '.join(extra)}"
    if "value" not in updates:
        return None
    if getattr(props, "disabled", False) or not getattr(props, "visible", True):
        return f"{label} is not available now"
    value = updates["value"]
    if is_button:
        return None
    if isinstance(current, bool):
        return None if isinstance(value, bool) else f"{label}: expected true or false"
    options = getattr(props, "options", None)
    if isinstance(current, str):
        if not isinstance(value, str):
            return f"{label}: expected text, got {type(value).__name__}"
        if options is not None and value not in options:
            return f"{label}: {value[:40]!r} is not one of its options"
        if len(value) > MAX_TEXT_CHARS or "\x00" in value:
            return f"{label}: text over {MAX_TEXT_CHARS} characters or with a NUL byte"
        return None
    if _is_real(current):
        return _check_number(label, value)
    if isinstance(current, tuple):
        if not isinstance(value, (list, tuple)) or len(value) != len(current):
            return f"{label}: expected {len(current)} values"
        return next((why for why in (_check_number(label, v) for v in value) if why), None)
    return None


def install_update_filter(server: Any, on_refused: Callable[[int, str], None] | None = None) -> None:
    """Check every ``GuiUpdateMessage`` against its widget before viser applies it.

    ``on_refused(client_id, reason)`` is told of each refusal (the studio shows it to that client).
    """
    from viser import _messages

    table = server._websock_server._incoming_handlers
    originals = list(table.get(_messages.GuiUpdateMessage, ()))
    if getattr(originals[0] if originals else None, "checks_widget_values", False):
        return
    handles = server.gui._gui_input_handle_from_uuid

    async def checked(client_id: int, message: Any) -> None:
        handle = handles.get(message.uuid)
        if handle is None or handle._impl.removed:
            return
        state = handle._impl
        why = refusal(state.value, state.props, dict(message.updates or {}), state.is_button)
        if why is not None:
            log.info("refused an update from client %s: %s", client_id, why)
            # The sender's widget shows what it sent; put the stored value back on it.
            client = server.get_clients().get(client_id)
            if client is not None and not state.is_button:
                client._websock_connection.queue_message(
                    _messages.GuiUpdateMessage(uuid=message.uuid, updates={"value": state.value}))
            if on_refused is not None:
                on_refused(client_id, why)
            return
        for cb in originals:
            if inspect.iscoroutinefunction(cb):
                await cb(client_id, message)
            else:
                cb(client_id, message)

    checked.checks_widget_values = True  # type: ignore[attr-defined]
    table[_messages.GuiUpdateMessage] = [checked]
