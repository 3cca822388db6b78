#!/usr/bin/env python3
"""Every satellite of an SP3 analysed as Dask tasks: the CLI batch's folders and summaries.

    python examples/dask_constellation.py SP3 --workers N --out DIR [--object ID ...]
        [--scheduler tcp://HOST:8786] [--model MODEL] [--false-alarm P]

Each satellite is one task, ``kappa.analyze(SP3, object=ID, out=DIR/<folder>)``, on a
``distributed.LocalCluster`` of N single-threaded worker processes (or, with ``--scheduler``,
on the cluster behind that address: the same code). Retries, placement and data movement
are Dask's. The rows the tasks return are gathered into one DataFrame and written as
``DIR/summary.csv`` and ``DIR/summary.json``, the same files as ``kappa analyze SP3
--all-objects --out DIR`` (an object that fails is a row with status ``error`` and the
message, as there), and each object's folder holds the same six outputs (not the CLI's
``object.json``, the stamp of its ``--resume``). Exit 0 when every object succeeded, 1 when
some failed, 2 when nothing could start (bad settings, an unreadable file).
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import kappa


def analyze_one(sp3: str, obj: str, folder: str, out: str, settings: dict) -> list[dict]:
    """One satellite: the CLI batch's rows for it (its arcs, or one failure row)."""
    try:
        a = kappa.analyze(sp3, object=obj, out=os.path.join(out, folder), jobs=1, **settings)
        return a.rows
    except kappa.Error as e:
        return [failure_row(sp3, obj, folder, str(e))]


def failure_row(file: str, obj: str, folder: str, message: str) -> dict:
    """The row the CLI batch writes for an object that failed."""
    return {
        "file": file, "object": obj, "folder": folder, "arc": None, "samples": 0,
        "start_epoch": "", "stop_epoch": "", "span_s": 0.0, "model": "", "model_reason": "",
        "manoeuvres": 0, "largest_dv_m_s": None, "largest_dv_epoch": None, "retained": [],
        "rms_a_over_sigma_rtn": None, "status": "error", "message": message, "warnings": [],
        "resumed": False,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("sp3", help="the SP3 file (any ephemeris kappa reads)")
    p.add_argument("--workers", type=int, default=2, help="LocalCluster worker processes (one thread each)")
    p.add_argument("--out", required=True, help="the batch folder")
    p.add_argument("--object", nargs="+", default=None, help="only these objects (default: every one)")
    p.add_argument("--scheduler", default=None, help="a running scheduler's address instead of a LocalCluster")
    p.add_argument("--model", default=None, help="kappa analyze's --model (default auto)")
    p.add_argument("--false-alarm", type=float, default=None, help="kappa analyze's --false-alarm")
    a = p.parse_args(argv)
    if a.workers < 1:
        p.error("--workers: at least 1")

    from dask.distributed import Client, LocalCluster  # the scale-out engine

    settings = {k: v for k, v in {"model": a.model, "false_alarm": a.false_alarm}.items() if v is not None}
    # What stops the CLI batch before any work stops this too: bad settings, an unreadable
    # file (exit 2, no summary).
    try:
        kappa.check_analyze(**settings)
        objects, messages = kappa.read_with_messages(a.sp3)
    except kappa.Error as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    names = [e.object for e in objects]
    if a.object:
        missing = [o for o in a.object if o not in names]
        if missing:
            print(f"error: {a.sp3}: no object {', '.join(missing)}; the file holds: {', '.join(names)}", file=sys.stderr)
            return 2
        names = [n for n in names if n in a.object]
    folders = kappa.batch_folders([a.sp3], [(0, n) for n in names])
    os.makedirs(a.out, exist_ok=True)

    started = time.perf_counter()
    if a.scheduler:
        client = Client(a.scheduler)
        cluster = None
    else:
        cluster = LocalCluster(n_workers=a.workers, threads_per_worker=1, processes=True,
                               dashboard_address=None)
        client = Client(cluster)
    try:
        futures = client.map(
            analyze_one,
            [a.sp3] * len(names), names, folders,
            [a.out] * len(names), [settings] * len(names),
            pure=False, retries=1,
        )
        per_object = client.gather(futures)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    rows = [r for rs in per_object for r in rs]
    kappa.write_summaries(a.out, rows, [(a.sp3, messages["warnings"], messages["notes"])])
    elapsed = time.perf_counter() - started

    import pandas as pd

    df = pd.DataFrame(rows)
    failed = int((df["status"] == "error").groupby(df["object"]).any().sum()) if len(df) else 0
    print(df[["object", "arc", "samples", "model", "manoeuvres", "largest_dv_m_s", "status"]].to_string(index=False))
    print(f"{len(names)} objects, {failed} failed, {elapsed:.1f} s with {a.workers if not a.scheduler else 'the cluster'} workers; wrote {os.path.join(a.out, 'summary.csv')}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
