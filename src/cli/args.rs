//! Arguments shared by several subcommands, the enumerated flags, and the parsers that
//! refuse a value outside its domain as a command-line error.

use std::path::PathBuf;

use crate::commands::fit::FitInput;
use crate::ephemeris::{Format, GapFactor, ReadOptions, VelocityUnits};
use crate::frames::EopTable;
use crate::load::LoadOptions;
use crate::report::{AccelUnit, Display};
use clap::{Args, ValueEnum};
use hifitime::Epoch;

/// `--gap-factor`: a gap is a step longer than this many median steps, so it is finite and
/// at least 1 (below 1 every step would be a gap; NaN would switch splitting off).
pub fn gap_factor(text: &str) -> Result<GapFactor, String> {
    text.trim()
        .parse::<f64>()
        .ok()
        .and_then(|x| GapFactor::new(x).ok())
        .ok_or_else(|| format!("`{text}`: expected a finite factor >= 1 (median steps)"))
}

/// A finite number > 0.
pub fn positive(text: &str) -> Result<f64, String> {
    match text.trim().parse::<f64>() {
        Ok(x) if x.is_finite() && x > 0.0 => Ok(x),
        _ => Err(format!("`{text}`: expected a finite number > 0")),
    }
}

/// A finite number >= 0.
pub fn non_negative(text: &str) -> Result<f64, String> {
    match text.trim().parse::<f64>() {
        Ok(x) if x.is_finite() && x >= 0.0 => Ok(x),
        _ => Err(format!("`{text}`: expected a finite number >= 0")),
    }
}

/// A finite number.
pub fn finite(text: &str) -> Result<f64, String> {
    match text.trim().parse::<f64>() {
        Ok(x) if x.is_finite() => Ok(x),
        _ => Err(format!("`{text}`: expected a finite number")),
    }
}

/// A probability strictly between 0 and 1.
pub fn probability(text: &str) -> Result<f64, String> {
    match text.trim().parse::<f64>() {
        Ok(p) if p > 0.0 && p < 1.0 => Ok(p),
        _ => Err(format!("`{text}`: expected a probability between 0 and 1")),
    }
}

/// The domain of a position noise sigma, km: above 1 nm (the resolution of an f64 at an
/// orbit's radius, 7000 km x 2.2e-16 = 1.6e-12 km) and at most 1000 km (beyond, the noise
/// outgrows the orbit; and its square stays far from overflow).
const SIGMA_KM_RANGE: (f64, f64) = (1e-12, 1e3);

/// `--sigma-km`: a position noise within [`SIGMA_KM_RANGE`].
pub fn sigma_km(text: &str) -> Result<f64, String> {
    match text.trim().parse::<f64>() {
        Ok(x) if x >= SIGMA_KM_RANGE.0 && x <= SIGMA_KM_RANGE.1 => Ok(x),
        _ => Err(format!(
            "`{text}`: expected a noise level in km between {:e} and {:e}",
            SIGMA_KM_RANGE.0, SIGMA_KM_RANGE.1
        )),
    }
}

/// `--sigma-km X|auto`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SigmaArg {
    Auto,
    Km(f64),
}

pub fn sigma_km_or_auto(text: &str) -> Result<SigmaArg, String> {
    if text.trim() == "auto" {
        return Ok(SigmaArg::Auto);
    }
    sigma_km(text)
        .map(SigmaArg::Km)
        .map_err(|e| format!("{e}, or auto"))
}

/// `--epoch`: an ISO 8601 epoch with a time scale.
pub fn epoch(text: &str) -> Result<Epoch, String> {
    crate::time::parse_epoch_with_scale(text).ok_or_else(|| {
        format!(
            "`{text}`: expected an ISO 8601 epoch with a time scale, e.g. \"2024-03-01T00:00:00 UTC\""
        )
    })
}

/// `--delimiter`: one ASCII character, or `tab`.
pub fn delimiter(text: &str) -> Result<u8, String> {
    match text {
        "tab" | "\\t" => Ok(b'\t'),
        d if d.len() == 1 && d.is_ascii() => Ok(d.as_bytes()[0]),
        d => Err(format!("`{d}`: expected one ASCII character, or `tab`")),
    }
}

/// Whether a refused model list might be right with a `--gravity` file: its degree is out of
/// the built-in fields' range, which the run checks again against the file in use.
fn degree_only(e: &crate::dynamics::ModelSpecError) -> bool {
    e.reason.starts_with("degree must be")
}

/// `--model`: `auto`, or a force list checked now (names, a force named twice) so that a
/// mistake is a command-line error before any work; a degree is checked by the run, against
/// the `--gravity` file when there is one.
pub fn model(text: &str) -> Result<String, String> {
    if crate::dynamics::auto::is_auto(text) {
        return Ok(text.to_string());
    }
    match crate::inverse::AnalysisModel::parse(text) {
        Err(e) if !degree_only(&e) => Err(format!("{e}; or auto")),
        _ => Ok(text.to_string()),
    }
}

/// `--model` of `fit`, `curvature` and `template` (known dynamics only: nothing is
/// estimated there), checked as [`model`].
pub fn known_model(text: &str) -> Result<String, String> {
    if crate::dynamics::auto::is_auto(text) {
        return Ok(text.to_string());
    }
    match crate::dynamics::parse_gravity_models(text) {
        Err(e) if !degree_only(&e) => Err(format!("{e}; or auto")),
        _ => Ok(text.to_string()),
    }
}

/// The input formats of `--format`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum FormatArg {
    Csv,
    #[value(alias = "oem-kvn", alias = "kvn")]
    Oem,
    #[value(alias = "xml")]
    OemXml,
    Sp3,
}

impl From<FormatArg> for Format {
    fn from(f: FormatArg) -> Format {
        match f {
            FormatArg::Csv => Format::Csv,
            FormatArg::Oem => Format::OemKvn,
            FormatArg::OemXml => Format::OemXml,
            FormatArg::Sp3 => Format::Sp3,
        }
    }
}

/// SP3 velocity units.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum VelocityUnitsArg {
    #[value(name = "dm/s", alias = "dm_s")]
    DmPerS,
    #[value(name = "m/s", alias = "m_s")]
    MPerS,
    #[value(name = "km/s", alias = "km_s")]
    KmPerS,
}

impl From<VelocityUnitsArg> for VelocityUnits {
    fn from(u: VelocityUnitsArg) -> VelocityUnits {
        match u {
            VelocityUnitsArg::DmPerS => VelocityUnits::DmPerS,
            VelocityUnitsArg::MPerS => VelocityUnits::MPerS,
            VelocityUnitsArg::KmPerS => VelocityUnits::KmPerS,
        }
    }
}

/// How to read an input file.
#[derive(Args, Clone)]
pub struct ReadArgs {
    /// Force the input format instead of detecting it.
    #[arg(long, value_name = "FORMAT")]
    pub format: Option<FormatArg>,
    /// CSV: epoch of t = 0, e.g. "2024-03-01T00:00:00 UTC" (overrides a `# epoch:` comment).
    #[arg(long, value_name = "EPOCH", value_parser = epoch)]
    pub epoch: Option<Epoch>,
    /// CSV field delimiter (one character; `tab` for a tab).
    #[arg(long, value_name = "CHAR", default_value = ",", value_parser = delimiter)]
    pub delimiter: u8,
    /// CSV: frame name when the file does not declare one (e.g. EME2000, ITRF); a value
    /// that disagrees with the file's declaration is refused.
    #[arg(long, value_name = "NAME")]
    pub frame: Option<String>,
    /// CSV: centre when the file does not declare one (default EARTH); a value that
    /// disagrees with the file's declaration is refused.
    #[arg(long, value_name = "NAME")]
    pub center: Option<String>,
    /// Sort samples by epoch instead of rejecting out-of-order epochs.
    #[arg(long)]
    pub sort: bool,
    /// Keep the first sample at a repeated epoch instead of rejecting the file.
    #[arg(long)]
    pub dedupe: bool,
    /// SP3 velocity units (dm/s is the standard; some producers write m/s).
    #[arg(long, value_name = "UNITS")]
    pub velocity_units: Option<VelocityUnitsArg>,
    /// IERS finals2000A file for Earth orientation (UT1-UTC, polar motion).
    #[arg(long, value_name = "FILE")]
    pub eop: Option<PathBuf>,
}

impl ReadArgs {
    /// The reader's options.
    pub fn options(&self) -> ReadOptions {
        ReadOptions {
            format: self.format.map(Format::from),
            epoch: self.epoch,
            delimiter: self.delimiter,
            frame: self.frame.clone(),
            center: self.center.clone(),
            sort: self.sort,
            dedupe: self.dedupe,
            velocity_units: self.velocity_units.map(VelocityUnits::from),
            ..ReadOptions::default()
        }
    }

    /// The EOP table, read now.
    pub fn eop_table(&self) -> Result<Option<EopTable>, crate::Error> {
        Ok(match &self.eop {
            Some(p) => Some(EopTable::read(p)?),
            None => None,
        })
    }

    /// How to load an input: these options, `object`, the EOP table.
    pub fn load(&self, object: Option<String>) -> Result<LoadOptions, crate::Error> {
        Ok(LoadOptions {
            read: self.options(),
            object,
            to_inertial: false,
            eop: self.eop_table()?,
        })
    }
}

/// Smoothing weight criteria.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum SmoothingArg {
    /// The unbiased risk estimate, with the noise level.
    Ubre,
    /// Generalised cross-validation.
    Gcv,
}

/// Options of the smoothing fit.
#[derive(Args, Clone)]
pub struct FitOptions {
    /// Only this object (id or name); required when the file holds several.
    #[arg(long, value_name = "ID")]
    pub object: Option<String>,
    /// Known dynamics for the reference-orbit mode (two-body, j2, zonal:N, field:N, sun, moon;
    /// comma-separated; or auto: the file's declared model, else the orbit's, as in analyze):
    /// fit an orbit of this model, smooth only the residual.
    #[arg(long, value_name = "MODEL", value_parser = known_model)]
    pub model: Option<String>,
    /// Gravity-field file (GMAT .cof or ICGEM .gfc) for j2, zonal:N and field:N of --model
    /// (N up to the file's degree); default: the built-in fields.
    #[arg(long, value_name = "FILE")]
    pub gravity: Option<PathBuf>,
    /// Position noise, km (1 sigma per coordinate, 1e-12 to 1000); default: estimated from
    /// the data.
    #[arg(long, value_name = "X", value_parser = sigma_km)]
    pub sigma_km: Option<f64>,
    /// Smoothing weight criterion.
    #[arg(long, value_name = "CRITERION", default_value = "ubre")]
    pub smoothing: SmoothingArg,
    /// A gap longer than this many median steps splits the arc.
    #[arg(long, default_value = "10", value_name = "FACTOR", value_parser = gap_factor)]
    pub gap_factor: GapFactor,
    #[command(flatten)]
    pub read: ReadArgs,
}

impl FitOptions {
    /// The fit of `input` these options ask for.
    pub fn input(&self, input: PathBuf) -> Result<FitInput, crate::Error> {
        Ok(FitInput {
            input,
            load: self.read.load(self.object.clone())?,
            gap_factor: self.gap_factor,
            model: self.model.clone(),
            gravity: self.gravity.clone(),
            fit: crate::fit::FitSettings {
                sigma_km: self.sigma_km,
                smoothing: match self.smoothing {
                    SmoothingArg::Ubre => crate::fit::Smoothing::Ubre,
                    SmoothingArg::Gcv => crate::fit::Smoothing::Gcv,
                },
                ..Default::default()
            },
        })
    }
}

/// `--units`: one of [`AccelUnit::NAMES`].
pub fn accel_unit(text: &str) -> Result<AccelUnit, String> {
    AccelUnit::parse(text)
        .ok_or_else(|| format!("`{text}`: expected one of {}", AccelUnit::NAMES.join(", ")))
}

/// Plot file formats.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PlotFormat {
    /// SVG only.
    Svg,
    /// Each plot also as PNG, beside its SVG (rendered with a built-in font, no system
    /// library).
    Png,
}

/// How plots and the console show the results.
#[derive(Args, Clone, Debug)]
pub struct DisplayArgs {
    /// Acceleration unit of the plots, report.html and (analyze) the console: auto, km/s2,
    /// m/s2, um/s2, nm/s2. Files (CSV, JSON) keep km/s^2. auto: the plots and the page in the
    /// finest of m/s^2, um/s^2 and nm/s^2 in which the largest |estimate| plus its sigma stays
    /// below 1e4; the console in km/s^2 (control's summary is always km/s^2).
    #[arg(long, value_name = "UNIT", default_value = "auto", value_parser = accel_unit)]
    pub units: AccelUnit,
    /// Plot files: svg, or png (each plot also as PNG beside its SVG).
    #[arg(long, value_name = "FORMAT", default_value = "svg", value_enum)]
    pub plot_format: PlotFormat,
}

impl DisplayArgs {
    /// The display these arguments ask for.
    pub fn display(&self) -> Display {
        Display {
            units: self.units,
            png: self.plot_format == PlotFormat::Png,
        }
    }
}
