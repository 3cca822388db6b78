"""examples/dask_constellation.py: Dask tasks on a GNSS SP3 give the CLI batch's results."""

from __future__ import annotations

import json
import subprocess
import sys

SP3 = "GRG0MGXFIN_20201760000_01D_15M_ORB.SP3"
# Galileo and GPS satellites of the file: a subset keeps the test short; the benchmark
# (benches/dask_workers.py) runs 32.
OBJECTS = ["E01", "E02", "E03", "G01", "G02", "G03"]


def test_dask_equals_the_cli_batch(root, cli, shared, tmp_path):
    sp3 = str(shared / SP3)
    batch = tmp_path / "cli"
    cli("analyze", sp3, "--object", *OBJECTS, "--out", batch, "--quiet", "--jobs", "2")
    dk = tmp_path / "dask"
    p = subprocess.run(
        [sys.executable, str(root / "examples/dask_constellation.py"), sp3, "--workers", "2",
         "--out", str(dk), "--object", *OBJECTS],
        capture_output=True, text=True, timeout=600,
    )
    assert p.returncode == 0, p.stderr
    # summary.csv byte for byte: every number, the model chosen, the order of the rows.
    assert (dk / "summary.csv").read_bytes() == (batch / "summary.csv").read_bytes()
    assert json.loads((dk / "summary.json").read_text()) == json.loads((batch / "summary.json").read_text())
    assert (dk / "index.html").read_bytes() == (batch / "index.html").read_bytes()
    rows = json.loads((batch / "summary.json").read_text())["objects"]
    assert [r["object"] for r in rows] == OBJECTS and all(r["status"] == "ok" for r in rows)
    for o in OBJECTS:
        for name in ["accel.csv", "curvature.csv", "accel_rtn.svg", "curvature.svg", "residual.svg",
                 "manoeuvres.svg"]:
            assert (dk / o / name).read_bytes() == (batch / o / name).read_bytes(), (o, name)
        # report.html but for the line that records the command line.
        page = lambda d: [l for l in (d / o / "report.html").read_text().splitlines() if "Command line:" not in l]
        assert page(dk) == page(batch), o
