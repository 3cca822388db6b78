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
    /// Unit vector of the acceleration in RTN (at the burn's middle when `frame` is not RTN).
    pub direction_rtn: [f64; 3],
    /// Acceleration in RTN, km/s^2, and its 1-sigma (at the burn's middle when `frame` is
    /// not RTN).
    pub accel_rtn_km_s2: [f64; 3],
    pub sigma_accel_rtn_km_s2: [f64; 3],
    /// The frame the burn's acceleration is constant in (`rtn`, `vnc`, `inertial`), chosen by
    /// the local fits, and its components there, km/s^2.
    pub frame: crate::dynamics::local::LocalFrame,
    pub accel_frame_km_s2: [f64; 3],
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
    /// The mass flow over the ignition mass, 1/s, and its 1-sigma, when the fits retained
    /// one (beta > 0 and beta / sigma > sqrt(2), Akaike's criterion): the acceleration grows
    /// as a0 / (1 - beta (t - start)), and the accelerations above are its mean over the
    /// burn. None: a constant acceleration fitted better.
    pub mass_flow_per_s: Option<f64>,
    pub sigma_mass_flow_per_s: Option<f64>,
    /// The specific impulse the mass flow implies, s: |a0| / (beta g0), with a0 the
    /// acceleration at ignition and g0 = 9.80665 m/s^2.
    pub isp_s: Option<f64>,
    /// The factor by which the burn's adequacy test widened every sigma above (>= 1; see
    /// `adequacy_p_value`), and that test's p-value: the position residual inside the burn
    /// against the arc's, chi-square with 3 per sample degrees of freedom. None: not tested.
    pub sigma_scale: f64,
    pub adequacy_p_value: Option<f64>,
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
    /// The raw estimate's 1-sigma along the RTN axes.
    pub raw_sigma_rtn: Vector3<f64>,
    /// The position residual, observed minus fitted, along the RTN axes, km: against the
    /// batch solution (known model, burns and retained forces) in the reference-orbit mode,
    /// against the smoothing fit in the generic mode.
    pub oc_rtn_km: Vector3<f64>,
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
    /// The window of the best estimate's remainder at this sample, s (the adaptive rule's
    /// choice, see [`super::AdaptiveSettings`]); None inside a generic-mode manoeuvre.
    pub window_s: Option<f64>,
    /// Whether the remainder is significant at this sample (where it is not, the best
    /// estimate is the parametric part alone); None inside a generic-mode manoeuvre.
    pub remainder_significant: Option<bool>,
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
    /// Outside manoeuvres: rms(raw / raw sigma) per RTN axis, the raw estimate against the
    /// known model alone (about 1 when the known model is complete and nothing is hidden).
    pub raw_accel_rms_over_sigma_rtn: [f64; 3],
    /// Outside manoeuvres and farther than one raw-estimate window from them (generic mode:
    /// the samples attribution uses, clear of the burns' blur and the arc's ends; the raw
    /// estimate smears a burn over its window), rms((raw - parametric) / raw sigma) per RTN
    /// axis, what neither the known model nor the burns and retained forces explain (about 1
    /// when the model is complete).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub unexplained_rms_over_sigma_rtn: Option<[f64; 3]>,
    /// On the same samples, rms(remainder / sigma) per RTN axis of the adaptive remainder
    /// at its chosen windows, before its significance test (about 1 when nothing remains;
    /// far more sensitive than the raw estimate to a slow remainder).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub remainder_rms_over_sigma_rtn: Option<[f64; 3]>,
    /// Set when `unexplained_rms_over_sigma_rtn` or `remainder_rms_over_sigma_rtn` exceeds
    /// [`MODEL_WARNING_RATIO`] on an axis: the known model misses something, with the likely
    /// terms.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub model_warning: Option<String>,
}

/// The lowest altitude above the Earth's equatorial radius of the fitted states, km.
pub(crate) fn perigee_altitude_km(d: &[crate::fit::Derivatives]) -> f64 {
    d.iter().map(|x| x.r.norm()).fold(f64::INFINITY, f64::min) - crate::dynamics::R_EARTH
}

/// The names of the retained candidate forces.
pub(crate) fn retained_names(attribution: &[super::Attribution]) -> Vec<&str> {
    attribution
        .iter()
        .filter(|a| a.retained)
        .map(|a| a.model.as_str())
        .collect()
}

/// The rms(a / sigma) above which the known model is reported as too thin.
pub const MODEL_WARNING_RATIO: f64 = 2.0;

/// The warning of [`ResidualSummary::model_warning`] for an arc analysed against `known`
/// (its name, e.g. `two-body,zonal:6`) with the attribution's `retained` forces (`srp`,
/// `drag`, ...), whose perigee is `perigee_altitude_km` above the
/// Earth's equatorial radius, when `ratio` exceeds [`MODEL_WARNING_RATIO`]; the likely terms
/// are the forces of that altitude the model leaves out, largest first, with their sizes
/// (derived: the Sun's and Moon's tidal accelerations 2 GM r / d^3, cannonball SRP at
/// 1 AU of 4.56e-6 N/m^2 with Cr A/m = 0.02 m^2/kg, JGM-3's degrees 9 to 30 at 800 km).
pub fn model_warning(
    known: &str,
    retained: &[&str],
    perigee_altitude_km: f64,
    ratio: [f64; 3],
) -> Option<String> {
    let worst = ratio.iter().copied().fold(0.0, f64::max);
    if worst.is_nan() || worst <= MODEL_WARNING_RATIO {
        return None;
    }
    let names: Vec<&str> = known.split(',').map(str::trim).collect();
    let degree = names
        .iter()
        .filter_map(|n| {
            n.strip_prefix("field:")
                .or_else(|| n.strip_prefix("zonal:"))
                .and_then(|d| d.parse::<usize>().ok())
        })
        .chain(names.iter().filter(|n| **n == "j2").map(|_| 2))
        .max()
        .unwrap_or(0);
    let has = |n: &str| names.contains(&n) || retained.contains(&n);
    let mut likely: Vec<String> = Vec::new();
    if perigee_altitude_km < 2000.0 && degree < 40 {
        likely.push(format!(
            "the gravity field beyond degree {degree} (degrees 9 to 30 carry about 1e-8 km/s^2 at 800 km)"
        ));
    }
    if perigee_altitude_km < 1000.0 && !has("drag") {
        likely.push("atmospheric drag".into());
    }
    if !has("moon") || !has("sun") {
        let r = crate::dynamics::R_EARTH + perigee_altitude_km.max(0.0);
        let moon = 2.0 * 4902.8 * r / 384_400f64.powi(3);
        let sun = 2.0 * 1.327_124e11 * r / 1.495_979e8f64.powi(3);
        likely.push(format!(
            "the Moon's and the Sun's attraction (tides of about {moon:.0e} and {sun:.0e} km/s^2 at this radius)"
        ));
    }
    if perigee_altitude_km < 2000.0 && !has("tides") {
        // 3 k2 GM R^5 / (d^3 r^4) of each body, k2 = 0.3 (crate::dynamics::tides).
        let r = crate::dynamics::R_EARTH + perigee_altitude_km.max(0.0);
        let tide = |mu: f64, d: f64| {
            3.0 * crate::dynamics::tides::LOVE_K2 * mu * crate::dynamics::R_EARTH.powi(5)
                / (d.powi(3) * r.powi(4))
        };
        let size = tide(4902.8, 384_400.0) + tide(1.327_124e11, 1.495_979e8);
        likely.push(format!(
            "the solid Earth tide (`tides`, about {size:.0e} km/s^2 at this radius)"
        ));
    }
    if !has("srp") && perigee_altitude_km > 600.0 {
        likely.push("solar radiation pressure (about 1e-10 km/s^2 at Cr A/m = 0.02 m^2/kg)".into());
    }
    if likely.is_empty() {
        likely.push(
            "a force outside the candidates (check the frame, the time scale and the EOP)".into(),
        );
    }
    let with = if retained.is_empty() {
        String::new()
    } else {
        format!(" with the retained {}", retained.join(", "))
    };
    Some(format!(
        "the known model ({known}){with} misses something: rms(a/sigma) outside manoeuvres is ({:.1}, {:.1}, {:.1}) in RTN, above {MODEL_WARNING_RATIO} for a complete model; likely: {}",
        ratio[0],
        ratio[1],
        ratio[2],
        likely.join("; ")
    ))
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
    /// A stage of one arc's analysis begins (its name, e.g. `burn edges, pass 1`).
    fn stage(&self, _name: &str) {}
    /// Arc `index` (from 0) of `count` begins: the count of the work, for an ETA.
    fn arc(&self, _index: usize, _count: usize) {}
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
    let mut raw = [0.0; 3];
    for s in &free {
        for j in 0..3 {
            rms[j] += s.rtn[j] * s.rtn[j];
            mean[j] += s.rtn[j];
            ratio[j] += (s.rtn[j] / s.sigma_rtn[j].max(1e-300)).powi(2);
            raw[j] += (s.raw_rtn[j] / s.raw_sigma_rtn[j].max(1e-300)).powi(2);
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
        raw_accel_rms_over_sigma_rtn: raw.map(|x| (x / k).sqrt()),
        unexplained_rms_over_sigma_rtn: None,
        remainder_rms_over_sigma_rtn: None,
        model_warning: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_thin_model_is_named_with_the_terms_its_orbit_needs() {
        // Below the threshold: no warning, whatever the model.
        assert_eq!(model_warning("two-body", &[], 500.0, [1.9, 1.0, 1.0]), None);
        // A LEO at degree 8 without third bodies: the field beyond 8, drag, Moon and Sun.
        let w = model_warning("two-body,field:8", &[], 800.0, [30.0, 3.0, 1.0]).unwrap();
        assert!(w.contains("beyond degree 8"), "{w}");
        assert!(w.contains("drag"), "{w}");
        assert!(w.contains("Moon"), "{w}");
        assert!(w.contains("(30.0, 3.0, 1.0)"), "{w}");
        // GNSS with the Sun, the Moon and a retained SRP: no term of the list is missing.
        let w = model_warning(
            "two-body,field:12,sun,moon",
            &["srp"],
            20_200.0,
            [3.0, 1.0, 1.0],
        )
        .unwrap();
        assert!(w.contains("with the retained srp"), "{w}");
        assert!(w.contains("a force outside the candidates"), "{w}");
        assert!(!w.contains("beyond degree"), "{w}");
    }
}
