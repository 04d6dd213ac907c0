"""Coalesce bursts of GUI updates (a dragged slider) into one call after the burst ends."""
from __future__ import annotations

import threading
from typing import Callable


class Debouncer:
    """``call(fn)`` runs ``fn`` once ``delay_s`` after the last call; earlier pending calls are dropped.

    Dragging a slider that rebuilds the alignment would otherwise queue one rebuild per step.
    """

    def __init__(self, delay_s: float = 0.3) -> None:
        self.delay_s = delay_s
        self._lock = threading.Lock()
        self._timer: threading.Timer | None = None

    def call(self, fn: Callable[[], None]) -> None:
        with self._lock:
            if self._timer is not None:
                self._timer.cancel()
            self._timer = threading.Timer(self.delay_s, fn)
            self._timer.daemon = True
            self._timer.start()
