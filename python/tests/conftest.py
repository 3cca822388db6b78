"""Shared fixtures: the repository, the CLI binary the package is compared with, the real data."""

from __future__ import annotations

import os
import pathlib
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
SHARED = ROOT.parent / "shared" / "data" / "real"


@pytest.fixture(scope="session")
def root() -> pathlib.Path:
    return ROOT


@pytest.fixture(scope="session")
def kappa_bin() -> pathlib.Path:
    """target/release/kappa, built by `cargo test --release` (scripts/test runs it first)."""
    exe = pathlib.Path(os.environ.get("KAPPA_BIN", ROOT / "target" / "release" / "kappa"))
    if not exe.is_file():
        pytest.fail(f"{exe} is missing: run `cargo build --release` (scripts/test does) or set KAPPA_BIN")
    return exe


@pytest.fixture(scope="session")
def shared() -> pathlib.Path:
    """../shared/data/real/ beside the repository; its absence fails the test, never skips it."""
    if not SHARED.is_dir():
        pytest.fail(f"{SHARED} is missing: the tests read the real ephemerides there (see README)")
    return SHARED


@pytest.fixture(scope="session")
def cli(kappa_bin):
    """Runs the CLI; returns the completed process (stdout and stderr as text)."""

    def run(*args, check=True):
        p = subprocess.run([str(kappa_bin), *map(str, args)], capture_output=True, text=True)
        if check and p.returncode != 0:
            raise AssertionError(f"kappa {' '.join(map(str, args))} exited {p.returncode}:\n{p.stderr}")
        return p

    return run
