//! Fuzz target: the propulsion-capability reader must return a capability or a located
//! error, never panic; a capability's numbers are finite and non-negative.
#![no_main]

use kappa::feasibility::Capability;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(c) = Capability::parse(std::path::Path::new("fuzz.toml"), text) {
        assert!(c.max_thrust_n.is_finite() && c.max_thrust_n >= 0.0);
        assert!(c.mass_kg.is_finite() && c.mass_kg > 0.0);
    }
});
