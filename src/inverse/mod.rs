//! Hidden-acceleration recovery, manoeuvre detection and attribution (THEORY section 8):
//! what `kappa analyze` computes.
//!
//! [`analyze_arc`] on one inertial, Earth-centred arc (`reference_orbit.rs`, one function per
//! stage):
//! 1. the raw estimate: reference-orbit smoothing against the known model (segments of at
//!    least 6 h and one period), h = a - a_model(r) per sample with its sigma;
//! 2. detection (`detect`) of candidate intervals on h;
//! 3. confirmation: the candidates as finite burns with held edges in the batch
//!    (`batch`), kept by a Wald test at the false-alarm level;
//! 4. edges: each group of burns refitted with free edges on a window of one orbital period
//!    either side, then the whole arc with the edges held there;
//! 5. the remainder (smoothing about the batch orbit) searched again, up to `max_passes`;
//!    a pass whose fresh candidates all fall leaves the last pass' solution standing;
//! 6. attribution (`attribute`) of what is left by forward selection of force models;
//! 7. the best estimate per sample (the burn inside burns, elsewhere the retained models
//!    plus the smoothed remainder), the curvature history and the fundamental-equation split
//!    of the raw estimate into its normal (curvature) and tangential (speed-rate) parts.

//!
//! The stage in files: `result` (what an analysis produces), `evidence` (the raw estimate
//! and the fundamental-equation split), `reference_orbit` (the stages above), `generic`
//! (the O(N) mode), `batch` (the orbit-and-burn least squares), `detect`, `attribute`
//! and `model` (the analysis model from its specification).

mod adaptive;
pub(crate) mod attribute;
pub(crate) mod batch;
pub(crate) mod detect;
mod evidence;
pub(crate) mod generic;
pub(crate) mod model;
mod reference_orbit;
mod result;

pub use adaptive::AdaptiveSettings;
pub use attribute::{Attribution, Parameter};
pub use batch::{BatchSettings, Burn, Empirical};
pub use detect::{Candidate, DetectSettings, Detection};
pub use evidence::{Evidence, fitted_context, raw_estimate};
pub use generic::END_WINDOWS;
pub use generic::analyze_generic;
pub use model::{AnalysisModel, CandidatesError, parse_candidates};
pub use reference_orbit::analyze_arc;
pub use result::{
    AccelSample, ArcAnalysis, MODEL_WARNING_RATIO, Manoeuvre, Mode, Observer, Quiet,
    ResidualSummary, SampleFlags, model_warning,
};

pub(crate) use evidence::{evidence, sigma_to_rtn};
pub(crate) use reference_orbit::{attribution_candidates, manoeuvre, wald};
pub(crate) use result::summarise_samples;

use serde::Serialize;

use crate::dynamics::local::LocalFrame;
use crate::fit::reference::ReferenceSettings;
use crate::fit::{FitError, FitSettings};

/// Settings of an analysis. Every field is written into the report.
#[derive(Debug, Clone, Serialize)]
pub struct AnalyzeSettings {
    /// The smoothing fit of the residuals.
    pub fit: FitSettings,
    /// The remainder at the resolution the data support (reference-orbit mode).
    pub adaptive: AdaptiveSettings,
    /// The reference-orbit smoothing (window cap, segments of the evidence fit).
    pub reference: ReferenceSettings,
    pub detect: DetectSettings,
    pub batch: BatchSettings,
    /// Length of the batch segments, s (each has its own initial state). Default: the arc
    /// up to max(6 h, 3 orbital periods), then equal segments no longer than that.
    pub segment_s: Option<f64>,
    /// Frame of the finite-burn accelerations while they are detected and confirmed, and the
    /// first tried at their edges. Default RTN.
    pub burn_frame: LocalFrame,
    /// The frames each burn's local edge fit tries (an engine held along the velocity is
    /// constant in VNC, an inertially fixed one in the inertial axes); the fit of the
    /// smallest residual keeps its frame for the rest of the analysis. Default RTN, VNC,
    /// inertial.
    pub burn_frames: Vec<LocalFrame>,
    /// Whether each resolved burn's local fit also tries a mass flow (the acceleration of a
    /// constant thrust growing as the engine's mass falls, `a0 / (1 - beta t)`), kept when
    /// beta is positive and beta / sigma exceeds sqrt(2) (Akaike's criterion). Default true;
    /// `kappa analyze
    /// --no-mass-flow` sets it false.
    pub mass_flow: bool,
    /// Detection and confirmation passes at most. Default 3.
    pub max_passes: usize,
    /// Candidate force models for attribution. Default: every [`Empirical`] model; drag only
    /// when the arc comes below 1500 km altitude.
    pub candidates: Vec<Empirical>,
    /// Significance level at which a candidate force is retained. Default 1e-3.
    pub attribution_level: f64,
    /// Force models whose parameters are always estimated (`srp` or `drag` named in the
    /// model). Default none.
    pub forced: Vec<Empirical>,
    /// Whether the known model is evaluated along the observed path
    /// ([`crate::dynamics::along_path`]): a gravity field above degree 12 as its degrees up
    /// to 8 at the state plus the higher degrees tabulated with their gradient (the same
    /// accelerations to 5e-13 km/s^2 within 1 km of the path, 4e-12 at 3 km, the whole field
    /// farther), the Sun's and Moon's positions tabulated. Default true; `kappa analyze
    /// --exact-field` sets it false.
    pub tabulate_field: bool,
}

impl Default for AnalyzeSettings {
    fn default() -> Self {
        AnalyzeSettings {
            fit: FitSettings {
                target_acceleration: false,
                ..FitSettings::default()
            },
            adaptive: AdaptiveSettings::default(),
            reference: ReferenceSettings::default(),
            detect: DetectSettings::default(),
            batch: BatchSettings::default(),
            segment_s: None,
            burn_frame: LocalFrame::Rtn,
            burn_frames: vec![LocalFrame::Rtn, LocalFrame::Vnc, LocalFrame::Inertial],
            mass_flow: true,
            max_passes: 3,
            candidates: Empirical::ALL.to_vec(),
            attribution_level: 1e-3,
            forced: Vec::new(),
            tabulate_field: true,
        }
    }
}

impl AnalyzeSettings {
    /// The defaults of generic mode ([`analyze_generic`]): as [`Default`], with the smoothing
    /// weight chosen for the acceleration, since the raw estimate is the result there.
    pub fn generic() -> Self {
        let mut s = AnalyzeSettings::default();
        s.fit.target_acceleration = true;
        s
    }
}

/// Errors of the inverse stage.
#[derive(Debug, thiserror::Error)]
pub enum InverseError {
    #[error("{object}: integration of the batch orbit failed before t = {t_s} s: {source}")]
    Integration {
        object: String,
        t_s: f64,
        #[source]
        source: crate::dynamics::IntegrationError,
    },
    #[error("{object}: {quantity} is singular")]
    Singular { object: String, quantity: String },
    #[error("{object}: {observations} observations cannot determine {parameters} batch parameters")]
    TooFewSamples {
        object: String,
        observations: usize,
        parameters: usize,
    },
    #[error(
        "{object}: the batch fit did not converge in {iterations} iterations (RMS position residual {rms_km:.3e} km; last corrections: position {position_km:.3e} km, edge {edge_s:.3e} s)"
    )]
    NotConverged {
        object: String,
        iterations: usize,
        rms_km: f64,
        position_km: f64,
        edge_s: f64,
    },
    #[error(
        "{object}: the smoothing fit's effective window is {window_s} s (noise {sigma_km:e} km): no scale to search on"
    )]
    NoWindow {
        object: String,
        window_s: f64,
        sigma_km: f64,
    },
    #[error("{object}: {quantity} is {value}, expected {expected}")]
    Setting {
        object: String,
        quantity: String,
        value: f64,
        expected: String,
    },
    #[error(transparent)]
    Fit(#[from] FitError),
}

impl AnalyzeSettings {
    /// Checks every number against its domain (the fit's through
    /// [`FitSettings::validate`], noise levels whose squares overflow included); both modes
    /// call it at their entry, so a setting out of range is refused before any work.
    pub fn validate(&self, object: &str) -> Result<(), InverseError> {
        self.fit.validate(object)?;
        let bad = |quantity: &str, value: f64, expected: &str| {
            Err(InverseError::Setting {
                object: object.to_string(),
                quantity: quantity.into(),
                value,
                expected: expected.into(),
            })
        };
        let probability = |p: f64| p.is_finite() && p > 0.0 && p < 1.0;
        if !probability(self.detect.false_alarm) {
            return bad(
                "false-alarm probability",
                self.detect.false_alarm,
                "a probability strictly between 0 and 1",
            );
        }
        if !probability(self.attribution_level) {
            return bad(
                "attribution significance level",
                self.attribution_level,
                "a probability strictly between 0 and 1",
            );
        }
        if !(self.adaptive.kappa.is_finite() && self.adaptive.kappa > 0.0) {
            return bad(
                "adaptive-window agreement (sigmas)",
                self.adaptive.kappa,
                "a finite number of sigmas > 0",
            );
        }
        if !(self.detect.merge_gap_s.is_finite() && self.detect.merge_gap_s >= 0.0) {
            return bad(
                "detection merge gap (s)",
                self.detect.merge_gap_s,
                "a finite number of seconds >= 0",
            );
        }
        if !(self.detect.model_floor.is_finite() && self.detect.model_floor >= 0.0) {
            return bad(
                "model-error floor",
                self.detect.model_floor,
                "a finite factor >= 0",
            );
        }
        if let Some(s) = self.segment_s
            && !(s.is_finite() && s > 0.0)
        {
            return bad(
                "batch segment length (s)",
                s,
                "a positive number of seconds",
            );
        }
        if self.max_passes == 0 {
            return bad("detection passes", 0.0, "at least 1");
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sample_flags_are_written_as_their_letters_in_order() {
        let all = SampleFlags {
            no_speed: true,
            straight: true,
            near_manoeuvre: true,
            arc_end: true,
        };
        assert_eq!(all.to_string(), "sbwe");
        assert_eq!(SampleFlags::default().to_string(), "");
        let some = SampleFlags {
            straight: true,
            arc_end: true,
            ..SampleFlags::default()
        };
        assert_eq!(some.to_string(), "be");
    }

    #[test]
    fn settings_out_of_their_domain_are_refused_with_their_value() {
        assert!(AnalyzeSettings::default().validate("X").is_ok());
        let cases: Vec<(AnalyzeSettings, &str)> = vec![
            {
                let mut s = AnalyzeSettings::default();
                s.detect.false_alarm = 1.0;
                (s, "false-alarm probability is 1")
            },
            (
                AnalyzeSettings {
                    attribution_level: f64::NAN,
                    ..AnalyzeSettings::default()
                },
                "attribution significance level is NaN",
            ),
            (
                AnalyzeSettings {
                    segment_s: Some(-1.0),
                    ..AnalyzeSettings::default()
                },
                "batch segment length (s) is -1",
            ),
            {
                let mut s = AnalyzeSettings::default();
                s.fit.outlier_sigma = 0.0;
                (s, "outlier threshold (sigmas) is 0")
            },
            {
                let mut s = AnalyzeSettings::default();
                s.fit.penalty_order = 9;
                (s, "penalty order is 9")
            },
            {
                let mut s = AnalyzeSettings::default();
                s.fit.log10_lambda = Some(f64::INFINITY);
                (s, "log10 smoothing weight is inf")
            },
        ];
        for (s, expected) in cases {
            let message = s.validate("X").expect_err(expected).to_string();
            assert!(message.contains(expected), "{message}");
        }
    }
}
