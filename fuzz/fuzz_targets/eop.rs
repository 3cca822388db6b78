//! Fuzz target: the finals2000A reader must return a table or a located error, never
//! panic; a table's rows are daily and within the reader's physical bounds.
#![no_main]

use kappa::frames::EopTable;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(t) = EopTable::parse(std::path::Path::new("fuzz.txt"), text) {
        assert!(t.rows.len() >= 4);
        for w in t.rows.windows(2) {
            assert!((w[1].mjd_utc - w[0].mjd_utc - 1.0).abs() < 1e-6);
        }
        for r in &t.rows {
            assert!(r.xp_arcsec.abs() <= 1.0 && r.yp_arcsec.abs() <= 1.0);
        }
        // Interpolation inside the table never gives a non-finite value.
        let mid = t.rows[t.rows.len() / 2].mjd_utc + 0.5;
        if let Some(v) = t.at(hifitime::Epoch::from_mjd_utc(mid)) {
            assert!(v.xp_rad.is_finite() && v.ut1_minus_tai_s.is_finite());
        }
    }
});
