//! `kappa gte`: the Generalized Transfer Equation: the speed and delta-V to leave a circle,
//! or any curve flown at its own natural speed, on a target curve.

use std::fmt;

use crate::fundamental::gte::{GteError, Target, Transfer, between};

/// Settings of `gte`.
#[derive(Debug, Clone, Copy)]
pub struct Settings {
    pub radius_km: f64,
    /// The departure curve (a circle by default).
    pub from: Target,
    pub target: Target,
    /// km^3/s^2. Default: the Earth's ([`crate::dynamics::MU_EARTH`]).
    pub mu_km3_s2: f64,
}

/// A transfer and what it leaves.
#[derive(Debug, Clone, Copy)]
pub struct GteRun {
    pub from: Target,
    pub target: Target,
    pub transfer: Transfer,
}

impl GteRun {
    /// The JSON `--json` prints.
    pub fn json(&self) -> serde_json::Value {
        serde_json::json!({ "from": self.from, "target": self.target, "transfer": self.transfer })
    }
}

fn family(t: &Target) -> &'static str {
    match t {
        Target::Circle => "circle",
        Target::Conic { .. } => "conic",
        Target::LogSpiral { .. } => "log-spiral",
        Target::Curve { .. } => "curve",
    }
}

impl fmt::Display for GteRun {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let t = &self.transfer;
        writeln!(
            f,
            "departure {} r = {} km: v0 = {:.6} km/s, |a| = {:.6e} km/s^2, kappa0 = {:.6e} 1/km{}",
            family(&self.from),
            t.radius_km,
            t.speed_0_km_s,
            t.accel_km_s2,
            t.kappa_0_1_km,
            if self.from == Target::Circle {
                String::new()
            } else {
                format!(", flight-path angle {:.4} deg", t.gamma_0_deg)
            }
        )?;
        writeln!(
            f,
            "target {}: kappa_f = {:.6e} 1/km, flight-path angle {:.4} deg",
            family(&self.target),
            t.kappa_f_1_km,
            t.gamma_f_deg
        )?;
        writeln!(
            f,
            "speed needed v_f = {:.6} km/s; speed change {:.6} km/s; vector delta-V {:.6} km/s",
            t.speed_f_km_s, t.speed_change_km_s, t.delta_v_km_s
        )
    }
}

/// The transfer from the departure curve to the target.
pub fn run(s: &Settings) -> Result<GteRun, GteError> {
    Ok(GteRun {
        from: s.from,
        target: s.target,
        transfer: between(s.mu_km3_s2, s.radius_km, &s.from, &s.target)?,
    })
}
