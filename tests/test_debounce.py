"""A dragged slider applies its last value once."""
from __future__ import annotations

import threading
import time

from studio.debounce import Debouncer


def test_a_burst_of_calls_runs_only_the_last_one_once():
    seen: list[int] = []
    done = threading.Event()
    d = Debouncer(delay_s=0.05)
    for k in range(20):
        d.call(lambda k=k: (seen.append(k), done.set()))
    assert done.wait(2.0)
    time.sleep(0.1)
    assert seen == [19]
