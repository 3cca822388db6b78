#!/usr/bin/env python3
"""`kappa inspect FILE` end to end against `pandas.read_csv(FILE)` on the same file.

Usage: python3 benches/inspect_vs_pandas.py FILE KAPPA [ROUNDS]

Runs are interleaved (kappa, then pandas, ROUNDS times) so that a machine whose speed
drifts penalises both alike; prints the median and minimum wall time of each. pandas is
timed in-process (no interpreter start-up charged to it), kappa as a whole process.
The comment lines at the top of kappa's own CSV are skipped by count, pandas' fastest way.
"""
import statistics
import subprocess
import sys
import time

import pandas as pd


def main():
    path, exe = sys.argv[1], sys.argv[2]
    rounds = int(sys.argv[3]) if len(sys.argv) > 3 else 20
    with open(path, "rb") as f:
        skip = 0
        for line in f:
            if not line.startswith(b"#"):
                break
            skip += 1
    times = {"kappa inspect": [], "pandas.read_csv": []}
    for _ in range(rounds):
        t = time.perf_counter()
        subprocess.run([exe, "inspect", path], stdout=subprocess.DEVNULL, check=True)
        times["kappa inspect"].append(time.perf_counter() - t)
        t = time.perf_counter()
        pd.read_csv(path, skiprows=skip)
        times["pandas.read_csv"].append(time.perf_counter() - t)
    for name, v in times.items():
        print(f"{name:16s} median {statistics.median(v):.3f} s  min {min(v):.3f} s  ({rounds} runs)")


if __name__ == "__main__":
    main()
