#!/usr/bin/env python3
"""The Python call's overhead: `kappa.analyze` on an in-memory ephemeris against the CLI
on the same arc (the issue's target: within 5 %).

    .venv/bin/python benches/python_overhead.py [FILE] [ROUNDS] [KAPPA]

Default FILE: fixtures/sim/leo-burns-1m.csv; KAPPA: target/release/kappa. Each round,
interleaved: the CLI end to end (`kappa analyze FILE --out DIR --quiet`, a process: start,
read, analyse, write the five files), `kappa.analyze(e)` on an Ephemeris read before (the
analysis and its table and report in memory), and `kappa.analyze(e, out=DIR)` (the same and
the five files written). Prints the medians and the ratios to the CLI.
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


def main() -> None:
    path = sys.argv[1] if len(sys.argv) > 1 else str(ROOT / "fixtures/sim/leo-burns-1m.csv")
    rounds = int(sys.argv[2]) if len(sys.argv) > 2 else 7
    exe = sys.argv[3] if len(sys.argv) > 3 else str(ROOT / "target/release/kappa")
    [e] = kappa.read(path)
    cli, mem, out = [], [], []
    with tempfile.TemporaryDirectory() as d:
        for k in range(rounds):
            t0 = time.perf_counter()
            subprocess.run([exe, "analyze", path, "--out", f"{d}/cli", "--quiet"], check=True,
                           capture_output=True)
            t1 = time.perf_counter()
            kappa.analyze(e)
            t2 = time.perf_counter()
            kappa.analyze(e, out=f"{d}/py")
            t3 = time.perf_counter()
            cli.append(t1 - t0)
            mem.append(t2 - t1)
            out.append(t3 - t2)
            print(f"round {k}: CLI {cli[-1]:.3f} s, Python in memory {mem[-1]:.3f} s, Python with out= {out[-1]:.3f} s")
    c, m, o = (statistics.median(x) for x in (cli, mem, out))
    print(f"median: CLI {c:.3f} s; kappa.analyze(e) {m:.3f} s ({100 * (m / c - 1):+.1f} %); "
          f"kappa.analyze(e, out=DIR) {o:.3f} s ({100 * (o / c - 1):+.1f} %)")


if __name__ == "__main__":
    main()
