#!/usr/bin/env python3
"""Dask, 1 worker against 2: the wall time of examples/dask_constellation.py on the first
32 satellites of an SP3 (the issue's target: at least 1.7x on 2 cores).

    .venv/bin/python benches/dask_workers.py [SP3] [ROUNDS]

Default SP3: ../shared/data/real/ESA0OPSRAP_20232390000_01D_15M_ORB.SP3. Each round runs
1 worker then 2 workers, each into a fresh folder; prints every time and the median ratio.
"""

from __future__ import annotations

import pathlib
import statistics
import subprocess
import sys
import tempfile
import time

import kappa

ROOT = pathlib.Path(__file__).resolve().parents[1]
DEFAULT = ROOT.parent / "shared/data/real/ESA0OPSRAP_20232390000_01D_15M_ORB.SP3"


def run(sp3: str, objects: list[str], workers: int) -> float:
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        subprocess.run(
            [sys.executable, str(ROOT / "examples/dask_constellation.py"), sp3, "--workers",
             str(workers), "--out", d, "--object", *objects],
            check=True, capture_output=True,
        )
        return time.perf_counter() - t0


def main() -> None:
    sp3 = sys.argv[1] if len(sys.argv) > 1 else str(DEFAULT)
    rounds = int(sys.argv[2]) if len(sys.argv) > 2 else 3
    objects = [e.object for e in kappa.read(sp3)][:32]
    print(f"{sp3}: {len(objects)} objects ({objects[0]}..{objects[-1]})")
    one, two = [], []
    for k in range(rounds):
        one.append(run(sp3, objects, 1))
        two.append(run(sp3, objects, 2))
        print(f"round {k}: 1 worker {one[-1]:.2f} s, 2 workers {two[-1]:.2f} s, ratio {one[-1] / two[-1]:.2f}")
    print(f"median: 1 worker {statistics.median(one):.2f} s, 2 workers {statistics.median(two):.2f} s, "
          f"speed-up {statistics.median(one) / statistics.median(two):.2f}x")


if __name__ == "__main__":
    main()
