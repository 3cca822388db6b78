"""Errors cross the boundary as Python exceptions with the CLI's message, never a panic."""

from __future__ import annotations

import pytest

import kappa

FIXTURE = "fixtures/sim/leo-burns-1m.csv"


def test_a_bad_line_is_an_input_error_located(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("# epoch: 2024-03-01T00:00:00 UTC\n# frame: EME2000\nt,x,y,z\n0,7000,0,0\n10,6999.6,abc,0\n")
    with pytest.raises(kappa.InputError) as e:
        kappa.read(bad)
    err = e.value
    assert err.path.endswith("bad.csv")
    assert err.line == 5
    assert err.found == "abc"
    assert "y" in err.column  # the field's header name
    assert err.expected  # what should have been there
    assert isinstance(err, kappa.Error)
    assert str(err).startswith(f"{err.path}:5:")  # the CLI's message


def test_a_value_outside_its_domain_is_a_usage_error(root):
    with pytest.raises(kappa.UsageError, match="probability between 0 and 1"):
        kappa.analyze(root / FIXTURE, false_alarm=2.0)
    with pytest.raises(kappa.UsageError, match="--no-such-flag"):
        kappa.analyze(root / FIXTURE, no_such_flag=1)
    with pytest.raises(kappa.UsageError, match="not a setting's value"):
        kappa.analyze(root / FIXTURE, model=object())
    with pytest.raises(kappa.UsageError, match="one file and one object"):
        kappa.analyze(root / FIXTURE, all_objects=True)
    with pytest.raises(kappa.UsageError, match="standard output"):
        kappa.fit(root / FIXTURE, out="-")


def test_a_missing_file_and_a_missing_object_are_errors(tmp_path, shared):
    with pytest.raises(kappa.Error, match="cannot read"):
        kappa.read(tmp_path / "absent.csv")
    with pytest.raises(kappa.Error, match="holds several objects; pass --object"):
        kappa.analyze(shared / "GRG0MGXFIN_20201760000_01D_15M_ORB.SP3")
    with pytest.raises(kappa.Error, match="no object `X99`"):
        kappa.analyze(shared / "GRG0MGXFIN_20201760000_01D_15M_ORB.SP3", object="X99")


def test_an_output_over_an_input_is_refused_before_work(root, tmp_path):
    with pytest.raises(kappa.Error):
        kappa.fit(root / FIXTURE, out=root / FIXTURE)
    assert (root / FIXTURE).read_text().startswith("# kappa")  # untouched
