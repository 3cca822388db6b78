//! Fuzz target: the scenario reader (schema, numbers, phases, constraints, the Moon) must
//! return a prepared scenario or a located error, never panic or hang; a prepared scenario
//! has a finite initial state.
#![no_main]

use kappa::control::ControlScenario;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(c) = ControlScenario::parse_schema(std::path::Path::new("fuzz.toml"), text) {
        let p = &c.prepared;
        assert!(p.r0.iter().chain(p.v0.iter()).all(|x| x.is_finite()));
        assert!(p.scenario.step_s > 0.0 && p.scenario.span_s > 0.0);
    }
});
