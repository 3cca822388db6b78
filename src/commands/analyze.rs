//! `kappa analyze`: the hidden acceleration of each arc, manoeuvres and attribution,
//! written as one folder.

use std::fmt;
use std::path::PathBuf;

use super::Messages;
use crate::dynamics::{self, GravityField, ModelChoice};
use crate::ephemeris::{Ephemeris, GapFactor};
use crate::error::Error;
use crate::fit;
use crate::inverse::model::AnalysisModel;
use crate::inverse::{self, AnalyzeSettings, ArcAnalysis, Mode, Observer};
use crate::load::{self, LoadOptions};
use crate::output::{self, OutputDir};
use crate::report::AccelUnit;
use crate::report::analysis::{self, AnalysisRecord, OUTPUTS};
use crate::time;

/// Settings of `analyze`.
#[derive(Debug, Clone)]
pub struct Settings {
    pub input: PathBuf,
    /// The output folder ([`OutputDir`]: absent, empty, or a previous run's outputs).
    pub out: PathBuf,
    /// How to read, which object, the EOP table (Earth-fixed input always goes to the GCRF).
    pub load: LoadOptions,
    /// Gaps that split the arcs. Default 10 median steps.
    pub gap_factor: GapFactor,
    /// The model list (`--model` syntax, `srp` and `drag` estimated), or `auto`: the model
    /// the file declares, else the one the orbit calls for ([`dynamics::auto`], resolved once
    /// from the object's first arc and used for all its arcs). Default `auto`.
    pub model: String,
    /// A gravity-field file (GMAT `.cof`, ICGEM `.gfc`) whose coefficients `j2`, `zonal:N`
    /// and `field:N` then take, N up to its degree. Default none: the built-in fields.
    pub gravity: Option<PathBuf>,
    pub mode: Mode,
    /// The analysis settings; `AnalyzeSettings::generic()` is the generic mode's default.
    pub analysis: AnalyzeSettings,
    /// The command line, for the report's provenance.
    pub command_line: Vec<String>,
    /// How the plots, the page and the console show the results (`--units`,
    /// `--plot-format`).
    pub display: crate::report::Display,
}

/// What `analyze` did.
pub struct AnalyzeRun {
    pub input: PathBuf,
    /// Hex sha256 of the input's bytes.
    pub sha256: String,
    pub out: PathBuf,
    pub arcs: Vec<Ephemeris>,
    pub results: Vec<ArcAnalysis>,
    /// The known model's name.
    pub model: String,
    /// The model asked for, the one used, and why.
    pub choice: ModelChoice,
    pub false_alarm: f64,
    /// The analysis settings used (`forced`: the model's estimated forces).
    pub settings: AnalyzeSettings,
    pub messages: Messages,
    /// How the console shows it (`--units`: auto is km/s^2 here) and whether PNGs were
    /// written.
    pub display: crate::report::Display,
}

/// Checks the output folder, loads the arcs, analyses each and writes the folder.
pub fn run(s: &Settings, observer: &dyn Observer) -> Result<AnalyzeRun, Error> {
    let field = super::read_gravity(s.gravity.as_deref())?;
    // A list is checked before any work; `auto` once the arcs are read.
    check_model(&s.model, field.as_ref())?;
    let out_dir = prepare_out(s, &crate::report::folder_names())?;
    let options = LoadOptions {
        to_inertial: true,
        ..s.load.clone()
    };
    observer.stage("reading the input");
    let loaded = load::arcs(&s.input, &options, s.gap_factor, fit::MIN_SAMPLES)?;
    analyze_loaded(s, field.as_ref(), loaded, &out_dir, observer, &|_| {
        Vec::new()
    })
}

/// `model` checked now when it is a list (`auto` is resolved once the arcs are read).
pub fn check_model(model: &str, field: Option<&GravityField>) -> Result<(), Error> {
    if !dynamics::auto::is_auto(model) {
        AnalysisModel::parse_with(model, field)?;
    }
    Ok(())
}

/// The output folder of `s` prepared for the files `names` (see [`OutputDir::prepare`]),
/// none of them an input.
pub fn prepare_out(s: &Settings, names: &[&str]) -> Result<OutputDir, Error> {
    let out_dir = OutputDir::prepare(&s.out, names)?;
    let mut inputs = vec![s.input.clone()];
    inputs.extend(s.gravity.clone());
    for &n in names {
        output::guard_inputs(&out_dir.file(n), &inputs)?;
    }
    Ok(out_dir)
}

/// The further files of an object's folder, made from its run (see
/// [`analysis::write_with`]).
pub type ExtraFiles<'a> = &'a dyn Fn(&AnalyzeRun) -> Vec<(&'static str, String)>;

/// Analyses the arcs of one object (`loaded`, from [`load::arcs`] or [`load::split`]) and
/// writes `out_dir`: the outputs ([`OUTPUTS`], and the PNGs when asked) and the files
/// `extra` makes, as one set.
pub fn analyze_loaded(
    s: &Settings,
    field: Option<&GravityField>,
    loaded: load::Loaded,
    out_dir: &OutputDir,
    observer: &dyn Observer,
    extra: ExtraFiles<'_>,
) -> Result<AnalyzeRun, Error> {
    let run = analyze_object(s, field, loaded, observer)?;
    observer.stage("writing the outputs");
    analysis::write_with(out_dir, &record(s, field, &run), extra(&run))?;
    Ok(run)
}

/// Analyses the arcs of one object (`loaded`, from [`load::arcs`] or [`load::split`]),
/// writing nothing: [`record`] then gives what the outputs hold.
pub fn analyze_object(
    s: &Settings,
    field: Option<&GravityField>,
    loaded: load::Loaded,
    observer: &dyn Observer,
) -> Result<AnalyzeRun, Error> {
    let mut messages = Messages {
        warnings: loaded.warnings,
        notes: loaded.notes,
    };
    let (choice, model) = choose_model(&s.model, &loaded.ephemerides[0], field)?;
    messages.extend(super::choice_messages(
        &choice,
        &loaded.ephemerides[0],
        field,
    ));
    let mut settings = s.analysis.clone();
    settings.forced = model.forced.clone();
    let arcs = loaded.ephemerides;
    let mut results = Vec::with_capacity(arcs.len());
    for (k, arc) in arcs.iter().enumerate() {
        observer.arc(k, arcs.len());
        results.push(match s.mode {
            Mode::Generic => inverse::analyze_generic(arc, &model.known, &settings, observer)?,
            Mode::ReferenceOrbit => inverse::analyze_arc(arc, &model.known, &settings, observer)?,
        });
    }
    Ok(AnalyzeRun {
        input: loaded.path,
        sha256: loaded.sha256,
        out: s.out.clone(),
        model: model.known.name(),
        choice,
        false_alarm: settings.detect.false_alarm,
        settings,
        arcs,
        results,
        messages,
        display: s.display,
    })
}

/// What the outputs of `run` (made with `s` and `field`) hold: `report.json`
/// ([`analysis::report_json`]), `accel.csv` ([`crate::report::tables::write_accel`]).
pub(crate) fn record<'a>(
    s: &'a Settings,
    field: Option<&'a GravityField>,
    run: &'a AnalyzeRun,
) -> AnalysisRecord<'a> {
    AnalysisRecord {
        provenance: analysis::provenance(
            &s.command_line,
            &run.input,
            &run.sha256,
            &run.arcs,
            s.load.eop.as_ref(),
            field,
        ),
        arcs: &run.arcs,
        results: &run.results,
        model: run.model.clone(),
        model_spec: &run.choice.model,
        model_choice: &run.choice,
        gravity: field,
        settings: &run.settings,
        eop: s.load.eop.as_ref(),
        display: crate::report::Display {
            units: s.display.units.settle(analysis::accel_extent(&run.results)),
            ..s.display
        },
    }
}

/// What `report.json` and `accel.csv` of `run` (made with `s` and `field`) hold, in memory,
/// byte for byte what [`analyze_loaded`] writes.
pub fn report_and_table(
    s: &Settings,
    field: Option<&GravityField>,
    run: &AnalyzeRun,
) -> Result<(String, Vec<u8>), Error> {
    let r = record(s, field, run);
    let table = analysis::accel_csv(&r, &s.out.join(OUTPUTS[0]))?;
    Ok((analysis::report_text(&analysis::report_json(&r)), table))
}

/// The model of an object whose first arc is `arc`: `requested` resolved
/// ([`dynamics::auto::resolve`]) and read with the gravity field in use.
pub fn choose_model(
    requested: &str,
    arc: &Ephemeris,
    field: Option<&GravityField>,
) -> Result<(ModelChoice, AnalysisModel), Error> {
    let choice = dynamics::auto::resolve(requested, arc, field)?;
    let model = AnalysisModel::parse_with(&choice.model, field)?;
    Ok((choice, model))
}

/// The console summary of `kappa analyze`.
impl fmt::Display for AnalyzeRun {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (arcs, results) = (&self.arcs, &self.results);
        let e0 = &arcs[0];
        let n: usize = arcs.iter().map(|a| a.len()).sum();
        writeln!(
            f,
            "kappa analyze {}: {} ({} samples, {} arc{}, {}, {})",
            self.input.display(),
            e0.object,
            n,
            arcs.len(),
            if arcs.len() == 1 { "" } else { "s" },
            e0.frame.name,
            time::scale_name(e0.time_scale())
        )?;
        writeln!(
            f,
            "{} mode; known model {}; noise {:.3e} km ({}); raw estimate window {:.0} s",
            results[0].mode.name(),
            self.model,
            results[0].noise.sigma_km,
            results[0].noise.method,
            results[0].window_s
        )?;
        // The console's unit: --units, km/s^2 under auto (its columns are read by scripts).
        let unit = match self.display.units {
            AccelUnit::Auto => AccelUnit::KmS2,
            u => u,
        };
        let per = unit.per_km_s2();
        let total: usize = results.iter().map(|r| r.manoeuvres.len()).sum();
        writeln!(
            f,
            "manoeuvres: {total} at false-alarm rate {:e} per arc",
            self.false_alarm
        )?;
        if total > 0 {
            writeln!(
                f,
                "  {:>2} {:>3} {:<29} {:>14} {:>24} {:>22} {:>26} {:>9}",
                "#",
                "arc",
                "start epoch",
                "duration s",
                format!("|a| {}", unit.symbol()),
                "dv m/s",
                "direction RTN",
                "p"
            )?;
        }
        let mut k = 0;
        for (arc, r) in results.iter().enumerate() {
            for m in &r.manoeuvres {
                writeln!(
                    f,
                    "  {:>2} {:>3} {:<29} {:>14} {:>24} {:>22} {:>26} {:>9}",
                    k,
                    arc,
                    crate::time::format_epoch(m.start_epoch),
                    format!("{:.1}±{:.1}", m.duration_s, m.sigma_duration_s),
                    format!(
                        "{:.5e}±{:.1e}",
                        m.mean_accel_km_s2 * per,
                        m.sigma_mean_accel_km_s2 * per
                    ),
                    format!(
                        "{:.4}±{:.4}",
                        m.delta_v_km_s * 1e3,
                        m.sigma_delta_v_km_s * 1e3
                    ),
                    format!(
                        "({:+.3} {:+.3} {:+.3})",
                        m.direction_rtn[0], m.direction_rtn[1], m.direction_rtn[2]
                    ),
                    if m.p_value < 1e-16 {
                        "<1e-16".to_string()
                    } else {
                        format!("{:.1e}", m.p_value)
                    }
                )?;
                k += 1;
            }
        }
        for (arc, r) in results.iter().enumerate() {
            let tested: Vec<String> = r
                .attribution
                .iter()
                .map(|a| {
                    format!(
                        "{} {} (p {:.1e})",
                        a.model,
                        if a.retained { "RETAINED" } else { "no" },
                        a.p_value
                    )
                })
                .collect();
            if !tested.is_empty() {
                writeln!(f, "attribution arc {arc}: {}", tested.join(", "))?;
            }
            for a in r.attribution.iter().filter(|a| a.retained) {
                for p in &a.parameters {
                    writeln!(
                        f,
                        "  {} {} = {:.4e} ± {:.1e} {}",
                        a.model, p.name, p.value, p.sigma, p.unit
                    )?;
                }
            }
            let s = &r.residual;
            writeln!(
                f,
                "residual arc {arc}: position RMS {:.3e} km; hidden accel outside manoeuvres RMS RTN ({:.2e}, {:.2e}, {:.2e}) {}, rms(a/sigma) ({:.2}, {:.2}, {:.2})",
                s.position_rms_km,
                s.accel_rms_rtn_km_s2[0] * per,
                s.accel_rms_rtn_km_s2[1] * per,
                s.accel_rms_rtn_km_s2[2] * per,
                unit.symbol(),
                s.accel_rms_over_sigma_rtn[0],
                s.accel_rms_over_sigma_rtn[1],
                s.accel_rms_over_sigma_rtn[2]
            )?;
            if let Some(w) = &s.model_warning {
                writeln!(f, "warning: arc {arc}: {w}")?;
            }
        }
        let mut names = OUTPUTS.to_vec();
        if self.display.png {
            names.extend(crate::report::PNG_OUTPUTS);
        }
        writeln!(f, "wrote {}/{{{}}}", self.out.display(), names.join(", "))
    }
}
