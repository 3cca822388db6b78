//! Fuzz target: the oem_xml reader (format forced, so every input reaches it) must return a
//! result or a located error, never panic; a successful read must hold only finite values.
#![no_main]

use kappa::ephemeris::{read_bytes, Format, ReadOptions};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let options = ReadOptions {
        format: Some(Format::OemXml),
        ..Default::default()
    };
    if let Ok(loaded) = read_bytes(std::path::Path::new("fuzz"), data, &options) {
        for e in &loaded.ephemerides {
            assert!(e.positions.iter().all(|r| r.iter().all(|c| c.is_finite())));
            assert_eq!(e.positions.len(), e.offsets_ns.len());
            assert!(e.offsets_ns.windows(2).all(|w| w[0] < w[1]));
        }
    }
});
