"""The same inputs through the CLI and through Python give the same numbers, bit for bit.

Tables are compared as the exact float64 values the CLI's CSV holds (each field read by
Python's float(), which rounds correctly, so kappa's shortest round-trip text gives back
the very number) against the package's arrays; files written by both are compared byte for byte,
except report.json's `command_line`, which records how each was called.
"""

from __future__ import annotations

import csv
import json

import numpy as np
import pandas as pd
import pytest

import kappa

FIXTURE = "fixtures/sim/leo-burns-1m.csv"


def read_cli_table(path) -> pd.DataFrame:
    with open(path, newline="") as f:
        rows = list(csv.reader(line for line in f if not line.startswith("#")))
    header, body = rows[0], rows[1:]
    cols = {}
    for j, name in enumerate(header):
        fields = [r[j] for r in body]
        try:
            cols[name] = np.array([float(x) if x != "" else np.nan for x in fields])
        except ValueError:
            cols[name] = np.array(fields, dtype=object)
    return pd.DataFrame(cols)


def assert_same_table(ours, theirs: pd.DataFrame):
    assert list(ours.columns) == list(theirs.columns)
    assert len(ours) == len(theirs)
    for c in theirs.columns:
        a, b = ours[c].to_numpy(), theirs[c].to_numpy()
        if b.dtype.kind in "fi":
            a64, b64 = a.astype(np.float64), b.astype(np.float64)
            # Bit for bit: equal where numbers, NaN at the same places (empty fields).
            assert np.array_equal(np.isnan(a64), np.isnan(b64)), c
            m = ~np.isnan(b64)
            assert np.array_equal(a64[m].view(np.int64), b64[m].view(np.int64)), c
        else:
            assert [str(x) for x in a] == [str(x) for x in b], c


def without_command_line(report: dict) -> dict:
    r = dict(report)
    r.pop("command_line")
    return r


@pytest.fixture(scope="module")
def cli_analysis(root, cli, tmp_path_factory):
    out = tmp_path_factory.mktemp("cli") / "analysis"
    cli("analyze", root / FIXTURE, "--out", out, "--quiet")
    return out


def test_analyze_path_matches_the_cli(root, cli_analysis):
    a = kappa.analyze(root / FIXTURE)
    assert_same_table(a.table, read_cli_table(cli_analysis / "accel.csv"))
    report = json.loads((cli_analysis / "report.json").read_text())
    assert a.manoeuvres == report["manoeuvres"]
    assert len(a.manoeuvres) == 3  # the fixture's three burns
    assert without_command_line(a.report) == without_command_line(report)
    assert a.report["command_line"][0] == "python: kappa.analyze"


def test_analyze_in_memory_ephemeris_matches_the_cli(root, cli_analysis):
    [e] = kappa.read(root / FIXTURE)
    assert e.object == "leo-burns" and e.r.shape == (len(e), 3) and e.v is None  # noisy: no v
    a = kappa.analyze(e)
    assert_same_table(a.table, read_cli_table(cli_analysis / "accel.csv"))
    report = json.loads((cli_analysis / "report.json").read_text())
    assert without_command_line(a.report) == without_command_line(report)


def test_analyze_out_writes_the_cli_files(root, cli_analysis, tmp_path):
    out = tmp_path / "py"
    kappa.analyze(root / FIXTURE, out=out)
    for name in ["accel.csv", "curvature.csv", "accel_rtn.svg", "curvature.svg", "residual.svg",
                 "manoeuvres.svg"]:
        assert (out / name).read_bytes() == (cli_analysis / name).read_bytes(), name
    # report.html too, but for the line that records the command line.
    page = lambda d: [l for l in (d / "report.html").read_text().splitlines() if "Command line:" not in l]
    assert page(out) == page(cli_analysis)
    ours = json.loads((out / "report.json").read_text())
    theirs = json.loads((cli_analysis / "report.json").read_text())
    assert without_command_line(ours) == without_command_line(theirs)


def test_settings_are_the_flags(root, cli, tmp_path):
    """model=..., false_alarm=..., mode=... mean what --model, --false-alarm, --mode mean."""
    out = tmp_path / "cli"
    cli("analyze", root / FIXTURE, "--out", out, "--quiet", "--mode", "generic",
        "--model", "two-body,j2", "--false-alarm", "0.01")
    a = kappa.analyze(root / FIXTURE, mode="generic", model="two-body,j2", false_alarm=0.01)
    assert_same_table(a.table, read_cli_table(out / "accel.csv"))
    assert a.report["settings"]["detect"]["false_alarm"] == 0.01
    assert a.report["model"] == json.loads((out / "report.json").read_text())["model"]


def test_numpy_numbers_and_lists_are_settings(root, cli, tmp_path):
    """np.float64 is its float's text; a list repeats its flag (--object a --object b)."""
    a = kappa.analyze(root / FIXTURE, mode="generic", false_alarm=np.float64(0.01),
                      object=["leo-burns"])
    assert a.report["settings"]["detect"]["false_alarm"] == 0.01
    with pytest.raises(kappa.UsageError, match="one file and one object"):
        kappa.analyze(root / FIXTURE, object=["leo-burns", "other"])
    [e] = kappa.read(root / FIXTURE)
    with pytest.raises(kappa.UsageError, match="read already"):
        kappa.analyze(e, format="csv")


def test_read_matches_the_file(root):
    [e] = kappa.read(root / FIXTURE)
    raw = read_cli_table(root / FIXTURE)
    assert np.array_equal(e.t, raw["t"].to_numpy())
    assert np.array_equal(e.r, raw[["x", "y", "z"]].to_numpy())
    assert e.v is None
    assert (e.frame, e.center, e.time_scale) == ("EME2000", "EARTH", "UTC")
    assert e.epoch == "2024-03-01T00:00:00.000 UTC"


def test_read_an_sp3_gives_every_object(shared):
    objects = kappa.read(shared / "GRG0MGXFIN_20201760000_01D_15M_ORB.SP3")
    assert len(objects) == 75  # the header's satellite count
    assert all(len(e) == 96 and e.time_scale in ("GPS", "GPST") for e in objects)
    assert objects[0].object == "E01" and objects[0].frame.startswith("IGb14")


def test_fit_and_curvature_match_the_cli(root, cli, tmp_path):
    cli("fit", root / FIXTURE, "--out", tmp_path / "fit.csv")
    table, _ = kappa.fit(root / FIXTURE)
    assert_same_table(table, read_cli_table(tmp_path / "fit.csv"))
    kappa.fit(root / FIXTURE, out=tmp_path / "fit-py.csv")
    assert (tmp_path / "fit-py.csv").read_bytes() == (tmp_path / "fit.csv").read_bytes()

    cli("curvature", root / FIXTURE, "--out", tmp_path / "curv.csv", "--model", "auto")
    table, messages = kappa.curvature(root / FIXTURE, model="auto")
    assert_same_table(table, read_cli_table(tmp_path / "curv.csv"))
    assert any("declared by the file" in n for n in messages["notes"])


def test_simulate_matches_the_cli(root, cli, tmp_path):
    scenario = root / "fixtures/scenarios/leo-burns.toml"
    cli("simulate", scenario, "--out", tmp_path / "e.csv", "--truth", tmp_path / "t.csv",
        "--noise-km", "0.001", "--seed", "7")
    s = kappa.simulate(scenario, noise_km=1e-3, seed=7, out=tmp_path / "e-py.csv",
                       truth=tmp_path / "t-py.csv")
    assert (tmp_path / "e-py.csv").read_bytes() == (tmp_path / "e.csv").read_bytes()
    assert (tmp_path / "t-py.csv").read_bytes() == (tmp_path / "t.csv").read_bytes()
    mem = kappa.simulate(scenario, noise_km=1e-3, seed=7)
    [e] = kappa.read(tmp_path / "e.csv")
    assert np.array_equal(mem.ephemeris.r, e.r) and np.array_equal(mem.ephemeris.t, e.t)
    assert len(mem.burns) == 3 and mem.burns == s.burns
    assert_same_table(mem.truth, read_cli_table(tmp_path / "t.csv"))


def test_screen_matches_the_cli(root, cli, tmp_path):
    cand = root / "fixtures/control/leo-log-spiral.toml"
    cap = root / "fixtures/capability/ion-engine.toml"
    p = cli("screen", cand, "--capability", cap, "--csv", tmp_path / "s.csv", "--out",
            tmp_path / "s.json", "--quiet", check=False)
    s = kappa.screen(cand, capability=cap)
    assert s.exit_code == p.returncode
    assert_same_table(s.table, read_cli_table(tmp_path / "s.csv"))
    theirs = json.loads((tmp_path / "s.json").read_text())
    for k in ["candidates", "capability"]:
        assert s.report[k] == theirs[k], k
