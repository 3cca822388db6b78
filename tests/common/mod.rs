//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::path::PathBuf;

use kappa::numeric::Tolerance;

/// `../shared/data/real` from the repository root. Panics (never skips) when it is absent:
/// these tests exist to check kappa against the real files.
pub fn real_data() -> PathBuf {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data/real");
    assert!(
        p.join("PROVENANCE.md").is_file(),
        "the real-data tests need ../shared/data/real (with PROVENANCE.md) beside the repository; it is missing at {}",
        p.display()
    );
    p
}

/// The one float assertion: passes when |actual - expected| <= max(abs, rel * |expected|)
/// (the crate's [`Tolerance`], [`Tolerance::admits`]) and `actual` is finite, and otherwise
/// prints expected, actual, absolute and relative error.
#[track_caller]
pub fn assert_close(what: &str, expected: f64, actual: f64, tol: Tolerance) {
    let err = (actual - expected).abs();
    assert!(
        tol.admits(expected, actual),
        "{what}: expected {expected:e}, actual {actual:e}, abs error {err:e}, rel error {:e}, tolerance {:e}",
        err / expected.abs().max(f64::MIN_POSITIVE),
        tol.threshold(expected.abs())
    );
}

/// The path of the built `kappa` binary.
pub fn kappa_bin() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_kappa"))
}

/// Runs the built `kappa` with `args` in `dir`, output captured.
pub fn kappa(args: &[&str], dir: &std::path::Path) -> std::process::Output {
    std::process::Command::new(kappa_bin())
        .args(args)
        .current_dir(dir)
        .output()
        .expect("kappa runs")
}

/// Captured output as text.
pub fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}
