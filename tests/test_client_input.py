"""A page may change only values its own widgets could send (studio/client_input.py)."""
from __future__ import annotations

import asyncio
import math
import socket

import pytest
import viser
from viser import _messages

from studio.client_input import install_update_filter, refusal


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def server():
    s = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    yield s
    s.stop()


def send(server, uuid: str, updates: dict) -> None:
    """Dispatch one client update through the websocket server's handler table, as the wire does."""
    loop = asyncio.new_event_loop()
    try:
        for cb in list(server._websock_server._incoming_handlers[_messages.GuiUpdateMessage]):
            result = cb(0, _messages.GuiUpdateMessage(uuid=uuid, updates=updates))
            if asyncio.iscoroutine(result):
                loop.run_until_complete(result)
    finally:
        loop.close()


@pytest.fixture(scope="module")
def widgets(server):
    refused: list[str] = []
    handles = {
        "slider": server.gui.add_slider("Weight", min=0.0, max=10.0, step=0.1, initial_value=1.0),
        "number": server.gui.add_number("Iterations", initial_value=5, min=1, max=50, step=1),
        "dropdown": server.gui.add_dropdown("Speed", options=("0.5x", "1x", "2x"), initial_value="1x"),
        "text": server.gui.add_text("Name", initial_value="run"),
        "check": server.gui.add_checkbox("Loop", initial_value=False),
        "locked": server.gui.add_button("Save", disabled=True),
    }
    install_update_filter(server, on_refused=lambda cid, why: refused.append(why))
    install_update_filter(server)  # a second install keeps one filter
    clicks: list[int] = []
    handles["locked"].on_click(lambda e: clicks.append(1))
    return handles, refused, clicks


@pytest.mark.parametrize("name,value", [
    ("slider", math.nan), ("slider", math.inf), ("slider", "fastx"),
    ("slider", None), ("slider", [1, 2]), ("slider", True), ("number", -math.inf), ("number", "60"),
    ("dropdown", "fastx"), ("dropdown", 3.5), ("text", "x" * 5000), ("text", "a\x00b"), ("text", 7),
    ("check", "yes"), ("check", 1),
    # Past 64 bits msgpack cannot carry it back to the pages: viser's sender dropped every
    # connection (found by the websocket fuzz).
    ("number", 10 ** 30), ("slider", -(10 ** 30)), ("number", 2 ** 62), ("number", 1e300),
])
def test_values_no_widget_sends_are_refused_and_the_stored_value_stays(widgets, server, name, value):
    handles, refused, _ = widgets
    before = handles[name].value
    n = len(refused)
    send(server, handles[name]._impl.uuid, {"value": value})
    assert handles[name].value == before
    assert len(refused) == n + 1 and refused[-1]


@pytest.mark.parametrize("name,value", [("slider", 2.5), ("slider", 10.0), ("number", 50), ("dropdown", "2x"),
                                        ("text", "another name"), ("check", True),
                                        # Typed numbers past a bound are the panel's to judge.
                                        ("slider", 11.0), ("number", 0)])
def test_values_the_widget_sends_pass(widgets, server, name, value):
    handles, refused, _ = widgets
    n = len(refused)
    send(server, handles[name]._impl.uuid, {"value": value})
    assert handles[name].value == value
    assert len(refused) == n


def test_a_disabled_button_cannot_be_pressed_and_props_cannot_be_unlocked(widgets, server):
    handles, refused, clicks = widgets
    send(server, handles["locked"]._impl.uuid, {"disabled": False})
    assert handles["locked"].disabled
    send(server, handles["locked"]._impl.uuid, {"value": True})
    send(server, handles["dropdown"]._impl.uuid, {"options": ["pwned"]})
    assert handles["dropdown"].options == ("0.5x", "1x", "2x")
    assert clicks == []
    assert any("only values" in r for r in refused) and any("not available" in r for r in refused)


def test_a_number_past_the_widgets_bounds_goes_on_to_the_studios_own_rules():
    """A number box sends every keystroke, "0" on the way to "0.45": its range is the setter's to
    judge (with the session's rules), not a refusal with a notification per keystroke."""
    class Props:
        label, min, max, disabled, visible = "Seat height (m)", 0.15, 1.2, False, True

    assert refusal(0.4, Props(), {"value": 0}, False) is None
    assert refusal(0.4, Props(), {"value": float("nan")}, False) == "Seat height (m): nan is not a finite number"
