//! What an analysis produces: the per-sample hidden acceleration, the manoeuvres, the
//! summary of what is left, and the progress observer.

use hifitime::Epoch;
use nalgebra::Vector3;
use serde::Serialize;

use super::attribute;
use super::detect::Detection;
use crate::curvature::CurvatureHistory;
use crate::fit::NoiseEstimate;
use crate::time;

/// A manoeuvre: a finite burn fitted jointly with the orbit.
#[derive(Debug, Clone, Serialize)]
pub struct Manoeuvre {
    /// Edges in the time base of `accel.csv`'s `t`, s.
    pub start_s: f64,
    pub stop_s: f64,
    /// The edges as epochs in the input's time scale (written as `time::format_epoch`
    /// does).
    #[serde(serialize_with = "time::serialize_epoch")]
    pub start_epoch: Epoch,
    #[serde(serialize_with = "time::serialize_epoch")]
    pub stop_epoch: Epoch,
    pub duration_s: f64,
    /// |a|, km/s^2.
    pub mean_accel_km_s2: f64,
    /// Unit vector of the acceleration in RTN.
    pub direction_rtn: [f64; 3],
    /// Acceleration in RTN, km/s^2, and its 1-sigma.
    pub accel_rtn_km_s2: [f64; 3],
    pub sigma_accel_rtn_km_s2: [f64; 3],
    /// |a| times the duration, km/s.
    pub delta_v_km_s: f64,
    pub sigma_start_s: f64,
    pub sigma_stop_s: f64,
    pub sigma_duration_s: f64,
    pub sigma_mean_accel_km_s2: f64,
    /// 1-sigma of the direction (angle), deg.
    pub sigma_direction_deg: f64,
    pub sigma_delta_v_km_s: f64,
    /// Wald statistic a^T C^-1 a / c^2 (3 degrees of freedom; c^2 the detector's scale, the
    /// factor by which the scatter of the raw estimate exceeds its formal sigma) and the
    /// p-value corrected for the number of independent places the detector looked
    /// (Bonferroni).
    pub wald_statistic: f64,
    pub p_value: f64,
    /// The p-value as a two-sided Gaussian significance, sigmas.
    pub significance_sigma: f64,
    /// Whether each edge was estimated (false: it lies at a segment end and was held).
    pub start_estimated: bool,
    pub stop_estimated: bool,
    /// Whether the local fit of the edges converged; false when its 50 iterations ran out
    /// (a burn ending in a sampling gap trades its edge against its acceleration) and its
    /// last iterate stands, or when it failed and the detector's guesses stand.
    pub edges_converged: bool,
}

/// What is special about one sample of the hidden acceleration; written in `accel.csv`'s
/// `flags` column as the letters `s`, `b`, `w`, `e` of the set ones, in that order (empty
/// when none is).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SampleFlags {
    /// `s`: speed ~ 0 (the curvature history is undefined).
    pub no_speed: bool,
    /// `b`: straight flight (no binormal).
    pub straight: bool,
    /// `w` (generic mode): outside a manoeuvre but within 3 smoothing windows of one.
    pub near_manoeuvre: bool,
    /// `e` (generic mode): within the end windows, where the spline's end effect dominates.
    pub arc_end: bool,
}

impl SampleFlags {
    /// The curvature history's flags of a sample.
    pub fn of_curvature(c: &crate::curvature::CurvatureSample) -> Self {
        SampleFlags {
            no_speed: c.flag_speed,
            straight: c.flag_straight,
            ..SampleFlags::default()
        }
    }
}

impl std::fmt::Display for SampleFlags {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        for (set, letter) in [
            (self.no_speed, "s"),
            (self.straight, "b"),
            (self.near_manoeuvre, "w"),
            (self.arc_end, "e"),
        ] {
            if set {
                f.write_str(letter)?;
            }
        }
        Ok(())
    }
}

/// One sample of the recovered hidden acceleration.
#[derive(Debug, Clone)]
pub struct AccelSample {
    pub t_s: f64,
    pub epoch: Epoch,
    /// Best estimate (inertial axes of the input), km/s^2, its 1-sigma and its RTN components.
    pub a: Vector3<f64>,
    pub sigma: Vector3<f64>,
    pub rtn: Vector3<f64>,
    pub sigma_rtn: Vector3<f64>,
    /// The raw per-sample estimate (reference-orbit smoothing against the known model only).
    pub raw: Vector3<f64>,
    pub raw_sigma: Vector3<f64>,
    pub raw_rtn: Vector3<f64>,
    /// The fundamental-equation split of the raw estimate: the part in the normal plane
    /// implied by the observed curvature and the tangential part implied by the observed
    /// speed rate; None where the curvature or the tangent is undefined.
    pub normal_part: Option<Vector3<f64>>,
    pub tangential_part: Option<f64>,
    /// `s`: speed ~ 0, `b`: straight flight (from the curvature history); `w` (generic
    /// mode): outside a manoeuvre but within 3 smoothing windows of it, where the smoothed
    /// estimate still carries the burn's blur.
    pub flags: SampleFlags,
    /// The manoeuvre (index into `manoeuvres`) active at this sample.
    pub manoeuvre: Option<usize>,
}

/// Summary of what is left.
#[derive(Debug, Clone, Serialize)]
pub struct ResidualSummary {
    /// RMS of the batch fit's position residual per coordinate, km (generic mode: of the
    /// smoothing fit's).
    pub position_rms_km: f64,
    /// A-posteriori sigma of unit weight of the batch, km (generic mode: the smoothing fit's
    /// residual sigma).
    pub sigma_post_km: f64,
    /// Reference-orbit mode only.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub batch_iterations: Option<usize>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub batch_parameters: Option<usize>,
    pub observations: usize,
    /// Outside manoeuvres: RMS and mean of the best-estimate hidden acceleration, RTN km/s^2,
    /// and rms(a / sigma) per axis.
    pub accel_rms_rtn_km_s2: [f64; 3],
    pub accel_mean_rtn_km_s2: [f64; 3],
    pub accel_rms_over_sigma_rtn: [f64; 3],
}

/// How the raw estimate and the manoeuvres are obtained.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Mode {
    /// Smoothing about a fitted orbit of the known model, burns fitted in a batch with the
    /// orbit (`analyze_arc`).
    ReferenceOrbit,
    /// The generic smoothing fit alone, burns estimated from the series, O(N)
    /// (`analyze_generic`).
    Generic,
}

impl Mode {
    pub fn name(self) -> &'static str {
        match self {
            Mode::ReferenceOrbit => "reference-orbit",
            Mode::Generic => "generic",
        }
    }
}

/// The analysis of one arc.
#[derive(Debug, Clone)]
pub struct ArcAnalysis {
    pub object: String,
    pub frame: String,
    pub origin: Epoch,
    pub mode: Mode,
    pub samples: Vec<AccelSample>,
    pub curvature: CurvatureHistory,
    pub manoeuvres: Vec<Manoeuvre>,
    pub attribution: Vec<attribute::Attribution>,
    pub detection: Vec<Detection>,
    pub noise: NoiseEstimate,
    pub residual: ResidualSummary,
    /// Batch segments as (start_s, stop_s).
    pub segments_s: Vec<(f64, f64)>,
    /// Effective window of the raw estimate, s.
    pub window_s: f64,
}

/// Where the analysis is, for a progress display.
pub trait Observer: Sync {
    fn stage(&self, _name: &str) {}
}

/// An observer that ignores everything.
pub struct Quiet;
impl Observer for Quiet {}

/// The acceleration statistics over the samples `keep` accepts, outside manoeuvres (position
/// fields left at zero).
pub(crate) fn summarise_samples(
    samples: &[AccelSample],
    keep: impl Fn(&AccelSample) -> bool,
) -> ResidualSummary {
    let free: Vec<&AccelSample> = samples.iter().filter(|s| keep(s)).collect();
    let k = free.len().max(1) as f64;
    let mut rms = [0.0; 3];
    let mut mean = [0.0; 3];
    let mut ratio = [0.0; 3];
    for s in &free {
        for j in 0..3 {
            rms[j] += s.rtn[j] * s.rtn[j];
            mean[j] += s.rtn[j];
            ratio[j] += (s.rtn[j] / s.sigma_rtn[j].max(1e-300)).powi(2);
        }
    }
    ResidualSummary {
        position_rms_km: 0.0,
        sigma_post_km: 0.0,
        batch_iterations: None,
        batch_parameters: None,
        observations: 0,
        accel_rms_rtn_km_s2: rms.map(|x| (x / k).sqrt()),
        accel_mean_rtn_km_s2: mean.map(|x| x / k),
        accel_rms_over_sigma_rtn: ratio.map(|x| (x / k).sqrt()),
    }
}
