"""Collect the warnings solvers/ logs during one call (a clip load, a solve), so the page can show
them next to what they are about instead of leaving them in the server log."""
from __future__ import annotations

import logging
import threading
from contextlib import contextmanager
from typing import Iterator


class _Collector(logging.Handler):
    def __init__(self, thread_id: int) -> None:
        super().__init__(level=logging.WARNING)
        self.thread_id = thread_id
        self.messages: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        # Only this call's thread: another tab's job must not lend its warnings to this clip.
        if record.thread != self.thread_id:
            return
        try:
            msg = record.getMessage()
        except Exception:  # noqa: BLE001 - a malformed log call must not break the load
            return
        if msg not in self.messages:
            self.messages.append(msg)


@contextmanager
def captured_warnings(logger_name: str = "solvers") -> Iterator[list[str]]:
    """``with captured_warnings() as notes:`` -> ``notes`` holds the WARNING+ messages logged by
    ``logger_name`` and its children on this thread while the block ran (deduplicated, in order)."""
    handler = _Collector(threading.get_ident())
    logger = logging.getLogger(logger_name)
    old_level = logger.level
    if logger.getEffectiveLevel() > logging.WARNING:
        logger.setLevel(logging.WARNING)
    logger.addHandler(handler)
    try:
        yield handler.messages
    finally:
        logger.removeHandler(handler)
        logger.setLevel(old_level)
