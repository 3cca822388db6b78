"""kappa computes with the GIL released: Python threads run during a call, and two calls
from two threads overlap."""

from __future__ import annotations

import threading
import time

import kappa

FIXTURE = "fixtures/sim/leo-burns-1m.csv"


def test_python_runs_while_kappa_computes(root):
    ticks: list[float] = []
    stop = threading.Event()

    def tick():
        while not stop.is_set():
            ticks.append(time.perf_counter())
            time.sleep(0.001)

    t = threading.Thread(target=tick)
    t.start()
    try:
        t0 = time.perf_counter()
        kappa.analyze(root / FIXTURE)
        t1 = time.perf_counter()
    finally:
        stop.set()
        t.join()
    inside = [x for x in ticks if t0 + 0.05 < x < t1 - 0.05]
    # Held, the GIL would stop the ticker for the whole call (native code is never
    # preempted by Python's switch interval). Released, it ticks about every 1-2 ms; at
    # least one tick per 20 ms of the call is asked for, far below that rate.
    assert t1 - t0 > 0.15, "the call is too short to tell"
    assert len(inside) >= (t1 - t0 - 0.1) / 0.02, (len(inside), t1 - t0)
