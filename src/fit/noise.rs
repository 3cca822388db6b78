//! The noise level of an arc: estimated from its differences, or given, and floored at what
//! its printed digits and the integrator allow.

use nalgebra::Vector3;
use serde::Serialize;

use super::FitError;
use crate::ephemeris::Ephemeris;

/// Where a noise sigma came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NoiseSource {
    /// Given by the user (`--sigma-km`, `--sigma-km-s`).
    Given,
    /// Estimated from the k-th differences of the series ([`difference_noise`]).
    Differences { order: usize },
    /// Not estimable (too few uniformly spaced stretches) and not given: positions then rest
    /// on the floor alone.
    None,
    /// Velocities not fitted: their noise could not be estimated and was not given.
    Ignored,
}

/// How a noise sigma was obtained: its source, and whether the floor raised it. Written (in
/// tables and `report.json`) as `given`, `differences:K`, `none` or the reason velocities
/// were ignored, followed by `, raised to the floor` when it was raised.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NoiseMethod {
    pub source: NoiseSource,
    pub raised_to_floor: bool,
}

impl NoiseMethod {
    pub fn new(source: NoiseSource) -> Self {
        NoiseMethod {
            source,
            raised_to_floor: false,
        }
    }
}

impl std::fmt::Display for NoiseMethod {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.source {
            NoiseSource::Given => write!(f, "given")?,
            NoiseSource::Differences { order } => write!(f, "differences:{order}")?,
            NoiseSource::None => write!(f, "none")?,
            NoiseSource::Ignored => write!(
                f,
                "ignored: the velocity noise could not be estimated (fewer than 10 uniformly spaced stretches) and was not given"
            )?,
        }
        if self.raised_to_floor {
            write!(f, ", raised to the floor")?;
        }
        Ok(())
    }
}

impl Serialize for NoiseMethod {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

/// The noise level used, and how it was obtained.
#[derive(Debug, Clone, Serialize)]
pub struct NoiseEstimate {
    /// The position sigma used, km.
    pub sigma_km: f64,
    /// How it was obtained (written `given`, `differences:K` or `none`, followed by
    /// `, raised to the floor` when the floor exceeded it).
    pub method: NoiseMethod,
    /// sqrt(RSS / (N - tr H)) after the fit, km: a check on the estimate.
    pub residual_sigma_km: f64,
    /// Velocity sigma used, km/s, when velocities were fitted.
    pub sigma_km_s: Option<f64>,
    /// How the velocity sigma was obtained, as `method`; or why the velocities of the input
    /// were not fitted ([`NoiseSource::Ignored`]). None when the input has none (or
    /// `use_velocities` is off).
    pub velocity_method: Option<NoiseMethod>,
    /// The floor applied (see [`noise_floor`]).
    pub floor: NoiseFloor,
}

/// The smallest noise an input can be assumed to have, per coordinate, from what limits any
/// comparison of it with a model orbit:
///
/// - the printed digits: a value printed with d decimals carries a rounding error uniform
///   over +-10^-d / 2, of standard deviation q = 10^-d / sqrt(12); printed to full double
///   precision (the shortest round-trip form kappa writes) the spacing of doubles at the
///   largest coordinate takes the place of 10^-d;
/// - the integrator: the reference orbit and the batch are integrated by DOP853 at relative
///   tolerance [`INTEGRATOR_RTOL`] (absolute the same, in km), which keeps each step's local
///   error per coordinate below about rtol |r|; two integrations of one orbit (a simulated
///   input and kappa's model of it) cannot be trusted to agree better. Measured: noise-free
///   two-body LEO over 6 h fitted with two-body, RMS position residual 2.5e-11 km; GEO over
///   3 days, 1.4e-10 km; against rtol R = 7.1e-9 and 4.2e-8 km: the floor is conservative.
///
/// floor = sqrt(q^2 + (rtol R)^2), R the largest |r| of the arc; for velocities the same with
/// their own printed digits and the largest |v|. A noise estimate (or a given sigma) below it
/// is raised to it, and no effect on the positions smaller than it is called significant.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct NoiseFloor {
    /// Position floor per coordinate, km.
    pub position_km: f64,
    /// Resolution of the printed positions, km: 10^-d with d the most decimals any sampled
    /// coordinate needs, or 0 when printed to full double precision.
    pub position_resolution_km: f64,
    /// Velocity floor per coordinate, km/s (None without velocities).
    pub velocity_km_s: Option<f64>,
    /// Resolution of the printed velocities, km/s (0: full double precision).
    pub velocity_resolution_km_s: Option<f64>,
}

/// Relative (and absolute, km and km/s) tolerance of every DOP853 integration the fit and the
/// inverse stage make: the reference orbit ([`reference`]) and the batch
/// (`crate::inverse::batch`). `kappa simulate` integrates at the same tolerance.
pub const INTEGRATOR_RTOL: f64 = 1e-12;

/// At most this many values per coordinate are read by [`decimal_resolution`] (evenly
/// spread): the most decimals any of them needs is the file's resolution, and 1e4 values
/// with d decimals all ending in 0 has probability 1e-10000.
const RESOLUTION_SAMPLES: usize = 10_000;

/// The resolution of printed values (10^-d, d the most decimals any of them needs, d <= 17),
/// or 0 when some value needs more digits than a double resolves at its magnitude (printed to
/// full precision). A value x needs d decimals when x 10^d is an integer to within the
/// rounding of the product (4 of its ulps); the test is made only while x 10^d < 2^42, so
/// that an ulp of the product stays below 1e-3 and "integer" keeps its meaning.
pub fn decimal_resolution(values: impl Iterator<Item = f64> + Clone) -> f64 {
    let count = values.clone().count();
    let stride = (count / RESOLUTION_SAMPLES).max(1);
    let mut most = 0i32;
    for x in values.step_by(stride) {
        if !x.is_finite() {
            continue;
        }
        let mut found = None;
        let mut scale = 1.0f64;
        for d in 0..=17 {
            let p = x.abs() * scale;
            if p >= (1u64 << 42) as f64 {
                break;
            }
            let ulp = if p > 0.0 {
                f64::EPSILON * p
            } else {
                f64::MIN_POSITIVE
            };
            if (p - p.round()).abs() <= 4.0 * ulp {
                found = Some(d);
                break;
            }
            scale *= 10.0;
        }
        match found {
            Some(d) => most = most.max(d),
            None => return 0.0,
        }
    }
    10f64.powi(-most)
}

/// The spacing of doubles at `x` (its ulp).
fn ulp(x: f64) -> f64 {
    let x = x.abs();
    if x == 0.0 || !x.is_finite() {
        return 0.0;
    }
    let next = f64::from_bits(x.to_bits() + 1);
    next - x
}

/// The floor for one observation type: values `v` (vectors), their largest norm.
fn type_floor(v: &[Vector3<f64>]) -> (f64, f64) {
    let coords = v.iter().flat_map(|x| [x.x, x.y, x.z]);
    let resolution = decimal_resolution(coords.clone());
    let largest = v.iter().map(|x| x.norm()).fold(0.0, f64::max);
    let largest_coordinate = coords.map(f64::abs).fold(0.0, f64::max);
    let spacing = resolution.max(ulp(largest_coordinate));
    let quantisation = spacing / 12f64.sqrt();
    let integrator = INTEGRATOR_RTOL * largest;
    (quantisation.hypot(integrator), resolution)
}

/// The noise floor of an ephemeris (see [`NoiseFloor`]).
pub fn noise_floor(e: &Ephemeris) -> NoiseFloor {
    let (position_km, position_resolution_km) = type_floor(&e.positions);
    let vel = e.velocities.as_ref().map(|v| type_floor(v));
    NoiseFloor {
        position_km,
        position_resolution_km,
        velocity_km_s: vel.map(|x| x.0),
        velocity_resolution_km_s: vel.map(|x| x.1),
    }
}

/// Refuses a noise level whose square overflows or underflows (to zero or a subnormal), in
/// its own unit or in the fit's scaled units (`scale`: the unit's size in the fit), or that
/// is negative or not finite. 0 is allowed (noise-free: the floor applies).
pub fn check_sigma(object: &str, quantity: &str, value: f64, scale: f64) -> Result<(), FitError> {
    let square_ok = |x: f64| {
        let q = x * x;
        x == 0.0 || (q.is_finite() && q >= f64::MIN_POSITIVE)
    };
    if value.is_finite() && value >= 0.0 && square_ok(value) && square_ok(value / scale) {
        return Ok(());
    }
    Err(FitError::BadSetting {
        object: object.to_string(),
        quantity: quantity.to_string(),
        value,
        expected: format!(
            "0 or a positive noise level whose square is a finite normal number ({:.1e} to {:.1e}), also relative to the data's scale {scale:e}",
            f64::MIN_POSITIVE.sqrt(),
            f64::MAX.sqrt()
        ),
    })
}

pub(super) fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// At most this many differences per order enter the noise estimate (evenly spread): the
/// median's relative standard error is then ~1 %.
pub const MAX_NOISE_DIFFERENCES: usize = 20_000;

/// Robust white-noise sigma of a series from its k-th differences on uniformly spaced
/// stretches (steps equal to the median within 1e-6), minimised over k = 3..=16. Returns
/// (sigma, k), or None with too few uniform stretches.
pub fn difference_noise(t: &[f64], x: &[f64]) -> Option<(f64, usize)> {
    let steps: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
    let h = median(steps.clone());
    let uniform: Vec<bool> = steps.iter().map(|s| ((s - h) / h).abs() < 1e-6).collect();
    let mut best: Option<(f64, usize)> = None;
    for k in 3..=16usize {
        let norm = (1..=k)
            .fold(1.0, |acc, i| acc * (k + i) as f64 / i as f64)
            .sqrt(); // sqrt(C(2k,k))
        let mut diffs = Vec::with_capacity(x.len().min(MAX_NOISE_DIFFERENCES));
        let stride = (x.len() / MAX_NOISE_DIFFERENCES).max(1);
        let mut i = 0;
        while i + k < x.len() {
            if uniform[i..i + k].iter().all(|&u| u) {
                let mut d = 0.0;
                let mut c = 1.0f64;
                for m in 0..=k {
                    // (-1)^(k-m) C(k, m) x_{i+m}
                    let sign = if (k - m) % 2 == 0 { 1.0 } else { -1.0 };
                    d += sign * c * x[i + m];
                    c = c * (k - m) as f64 / (m + 1) as f64;
                }
                diffs.push(d.abs());
            }
            i += stride;
        }
        if diffs.len() < 10 {
            continue;
        }
        let mid = diffs.len() / 2;
        let (_, med, _) = diffs.select_nth_unstable_by(mid, f64::total_cmp);
        let sigma = 1.4826 * *med / norm;
        if best.is_none_or(|(b, _)| sigma < b) {
            best = Some((sigma, k));
        }
    }
    best
}
