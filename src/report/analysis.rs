//! The outputs of an analysis: `accel.csv`, `curvature.csv`, `report.json`,
//! `accel_rtn.svg`, `curvature.svg`, `report.html` (the page of all of them),
//! `residual.svg` and `manoeuvres.svg` (with `--plot-format png` each plot also as PNG),
//! written into one folder as one set.

use std::path::Path;

use serde_json::json;

use super::provenance::{InputRecord, Provenance};
use super::{plot, tables};
use crate::curvature::CurvatureHistory;
use crate::dynamics::{GravityField, ModelChoice};
use crate::ephemeris::Ephemeris;
use crate::frames::EopTable;
use crate::inverse::{AnalyzeSettings, ArcAnalysis};
use crate::output::{Filler, OutputDir, OutputError};
use crate::time;

/// The files of an analysis folder, in the order `report.json` lists them.
pub const OUTPUTS: [&str; 8] = [
    "accel.csv",
    "curvature.csv",
    "report.json",
    "accel_rtn.svg",
    "curvature.svg",
    "report.html",
    "residual.svg",
    "manoeuvres.svg",
];

/// The plots' PNG renderings, written with `--plot-format png` beside their SVGs (in the
/// order of `accel_rtn.svg`, `curvature.svg`, `residual.svg`, `manoeuvres.svg`).
pub const PNG_OUTPUTS: [&str; 4] = [
    "accel_rtn.png",
    "curvature.png",
    "residual.png",
    "manoeuvres.png",
];

/// Every name an analysis folder may hold: [`OUTPUTS`] and [`PNG_OUTPUTS`].
pub fn folder_names() -> Vec<&'static str> {
    OUTPUTS.iter().chain(&PNG_OUTPUTS).copied().collect()
}

/// How the plots, the page and the console show the results.
#[derive(Debug, Clone, Copy, Default)]
pub struct Display {
    /// The acceleration unit (`--units`; files keep km/s^2).
    pub units: plot::AccelUnit,
    /// Each plot also as PNG (`--plot-format png`).
    pub png: bool,
}

/// The largest |estimate| plus its 1-sigma over every sample and RTN axis of `results`,
/// km/s^2 (what `--units auto` settles on; NaN without samples).
pub fn accel_extent(results: &[ArcAnalysis]) -> f64 {
    results
        .iter()
        .flat_map(|r| r.samples.iter())
        .flat_map(|s| (0..3).map(move |j| s.rtn[j].abs() + s.sigma_rtn[j]))
        .filter(|x| x.is_finite())
        .fold(f64::NAN, f64::max)
}

/// An analysis as the report writes it.
pub struct AnalysisRecord<'a> {
    pub provenance: Provenance,
    /// The arcs analysed and their results, in order.
    pub arcs: &'a [Ephemeris],
    pub results: &'a [ArcAnalysis],
    /// The known model's name and its list (`--model` syntax; the resolved list under
    /// `auto`, which `model_choice` records).
    pub model: String,
    pub model_spec: &'a str,
    /// The model asked for, the one used, and why (`settings.model_choice`).
    pub model_choice: &'a ModelChoice,
    /// The `--gravity` file (`settings.gravity`); `None`: the built-in fields.
    pub gravity: Option<&'a GravityField>,
    pub settings: &'a AnalyzeSettings,
    pub eop: Option<&'a EopTable>,
    /// How plots and the page show it (`units` settled: never auto).
    pub display: Display,
}

impl AnalysisRecord<'_> {
    /// The plots' time axis: the arcs' origin on its calendar, or hours when the input
    /// gave no epoch.
    pub fn time_axis(&self) -> plot::TimeAxis {
        let e0 = &self.arcs[0];
        plot::TimeAxis {
            origin: e0.origin_stated.then_some(e0.origin),
        }
    }

    /// The names of the files this record writes.
    pub fn outputs(&self) -> Vec<&'static str> {
        let mut out = OUTPUTS.to_vec();
        if self.display.png {
            out.extend(PNG_OUTPUTS);
        }
        out
    }
}

/// The provenance of an analysis of `path` (its sha256), with its EOP table.
pub fn provenance(
    command_line: &[String],
    path: &Path,
    sha256: &str,
    arcs: &[Ephemeris],
    eop: Option<&EopTable>,
    gravity: Option<&GravityField>,
) -> Provenance {
    let mut input = InputRecord::new(path, sha256, "ephemeris");
    if let Some(e0) = arcs.first() {
        input.format = Some(e0.source.format.name());
        input.object = Some(e0.object.clone());
    }
    let mut p = Provenance::new("analyze", command_line).input(input);
    if let Some(t) = eop {
        p = p.input(InputRecord::new(&t.path, &t.sha256, "eop"));
    }
    if let Some(r) = gravity.and_then(super::gravity_input) {
        p = p.input(r);
    }
    p
}

/// `report.json`.
pub fn report_json(a: &AnalysisRecord) -> serde_json::Value {
    let e0 = &a.arcs[0];
    let mut manoeuvres = Vec::new();
    let mut attribution = Vec::new();
    let mut arc_list = Vec::new();
    for (k, (arc, r)) in a.arcs.iter().zip(a.results).enumerate() {
        for m in &r.manoeuvres {
            let mut v = serde_json::to_value(m).expect("plain data");
            v["arc"] = json!(k);
            manoeuvres.push(v);
        }
        for at in &r.attribution {
            let mut v = serde_json::to_value(at).expect("plain data");
            v["arc"] = json!(k);
            attribution.push(v);
        }
        arc_list.push(json!({
            "index": k,
            "samples": arc.len(),
            "start_s": arc.t_s(0),
            "stop_s": arc.t_s(arc.len() - 1),
            "start_epoch": time::format_epoch(arc.epoch(0)),
            "frame": arc.frame.name,
            "noise": r.noise,
            "raw_window_s": r.window_s,
            "batch_segments_s": r.segments_s,
            "detection": r.detection.iter().map(|d| json!({
                "scale": d.scale,
                "independent_tests": d.tests,
                "per_test_level": d.per_test_level,
                "threshold": d.threshold,
                "gaussian_threshold": d.gaussian_threshold,
                "tail_threshold": d.tail_threshold,
                "candidates": d.candidates,
            })).collect::<Vec<_>>(),
            "residual": r.residual,
        }));
    }
    let mut settings = serde_json::to_value(a.settings).expect("plain data");
    settings["model_choice"] = serde_json::to_value(a.model_choice).expect("plain data");
    settings["gravity"] = super::gravity_json(a.gravity);
    let mut out = a.provenance.json();
    let rest = json!({
        "eop": a.eop.map(|t| t.path.display().to_string()),
        "model": a.model,
        "model_spec": a.model_spec,
        "mode": a.results[0].mode.name(),
        "frame": {
            "analysis": e0.frame.name,
            "axes": "accel.csv a* are in the analysis frame's inertial axes; a_r, a_t, a_n in RTN of the fitted state",
        },
        "time_base": {
            "t": if e0.native_time { "the input's t column" } else { "seconds from the first epoch" },
            "origin": time::format_epoch(e0.origin),
        },
        "units": {"acceleration": "km/s^2", "time": "s", "delta_v": "km/s"},
        "display": {
            "units": a.display.units.name(),
            "unit_per_km_s2": a.display.units.per_km_s2(),
            "symbol": a.display.units.symbol(),
            "plot_format": if a.display.png { "svg+png" } else { "svg" },
        },
        "settings": settings,
        "noise": a.results.iter().map(|r| &r.noise).collect::<Vec<_>>(),
        "manoeuvres": manoeuvres,
        "attribution": attribution,
        "residual": a.results.iter().map(|r| &r.residual).collect::<Vec<_>>(),
        "arcs": arc_list,
        "outputs": a.outputs(),
    });
    if let serde_json::Value::Object(m) = rest {
        out.extend(m);
    }
    serde_json::Value::Object(out)
}

/// The RTN panels of the best estimate in the display unit: per arc (t_s, value, sigma,
/// raw), the hidden acceleration's three RTN components.
pub fn rtn_panels(a: &AnalysisRecord) -> Vec<plot::BandPanel> {
    let f = a.display.units.per_km_s2();
    ["radial", "along-track (transverse)", "cross-track (normal)"]
        .iter()
        .enumerate()
        .map(|(j, label)| plot::BandPanel {
            label: label.to_string(),
            y_desc: a.display.units.symbol().to_string(),
            arcs: a
                .results
                .iter()
                .map(|r| {
                    r.samples
                        .iter()
                        .map(|s| (s.t_s, s.rtn[j] * f, s.sigma_rtn[j] * f, s.raw_rtn[j] * f))
                        .collect()
                })
                .collect(),
        })
        .collect()
}

/// The RTN panels of the hidden acceleration ([`rtn_panels`]) with its 1-sigma band, the
/// raw estimate and the manoeuvres ([`manoeuvre_marks`]).
pub fn accel_svg(
    a: &AnalysisRecord,
    panels: &[plot::BandPanel],
    marks: &[(f64, f64, String)],
    path: &Path,
) -> Result<String, OutputError> {
    let span = (
        a.arcs[0].t_s(0),
        a.arcs.last().map_or(0.0, |e| e.t_s(e.len() - 1)),
    );
    let focus = plot::focus_outside(marks, span.0, span.1);
    plot::band_panels_svg(
        &format!(
            "hidden acceleration of {} in RTN{}",
            a.arcs[0].object,
            if focus {
                " (scaled to the arc between the manoeuvres: each up close in manoeuvres.svg)"
            } else {
                ""
            }
        ),
        a.time_axis(),
        panels,
        marks,
        focus,
        path,
    )
}

/// One row per manoeuvre of the RTN panels over its span and a margin.
pub fn zoom_svg(
    a: &AnalysisRecord,
    panels: &[plot::BandPanel],
    marks: &[(f64, f64, String)],
    path: &Path,
) -> Result<String, OutputError> {
    let more = marks.len().saturating_sub(plot::ZOOM_ROWS);
    plot::zoom_svg(
        &format!(
            "manoeuvres of {}: each over its span and a margin{}",
            a.arcs[0].object,
            if more > 0 {
                format!(" (the first {}; {more} more)", plot::ZOOM_ROWS)
            } else {
                String::new()
            }
        ),
        a.time_axis(),
        panels,
        marks,
        path,
    )
}

/// The position residual (observed minus fitted, RTN, metres) with each arc's noise level.
pub fn residual_svg(
    a: &AnalysisRecord,
    marks: &[(f64, f64, String)],
    path: &Path,
) -> Result<String, OutputError> {
    let panels: Vec<plot::ResidualPanel> = ["radial", "along-track", "cross-track"]
        .iter()
        .enumerate()
        .map(|(j, label)| plot::ResidualPanel {
            label: label.to_string(),
            arcs: a
                .results
                .iter()
                .map(|r| {
                    r.samples
                        .iter()
                        .map(|s| (s.t_s, s.oc_rtn_km[j] * 1e3))
                        .collect()
                })
                .collect(),
        })
        .collect();
    let noise: Vec<(f64, f64, f64)> = a
        .results
        .iter()
        .filter(|r| !r.samples.is_empty())
        .map(|r| {
            (
                r.samples[0].t_s,
                r.samples[r.samples.len() - 1].t_s,
                r.noise.sigma_km * 1e3,
            )
        })
        .collect();
    let fitted = match a.results[0].mode {
        crate::inverse::Mode::Generic => "the smoothing fit",
        crate::inverse::Mode::ReferenceOrbit => "the batch solution",
    };
    plot::residual_svg(
        &format!(
            "position residual of {}: observed minus {fitted}, RTN",
            a.arcs[0].object
        ),
        a.time_axis(),
        "m",
        &panels,
        &noise,
        marks,
        path,
    )
}

/// The manoeuvres as the plots mark them: (start s, stop s, "#K dv m/s"), numbered across
/// arcs.
pub fn manoeuvre_marks(results: &[ArcAnalysis]) -> Vec<(f64, f64, String)> {
    results
        .iter()
        .flat_map(|r| r.manoeuvres.iter())
        .enumerate()
        .map(|(k, m)| {
            (
                m.start_s,
                m.stop_s,
                format!("#{k} {:.3} m/s", m.delta_v_km_s * 1e3),
            )
        })
        .collect()
}

/// Per arc, the number of its first manoeuvre (manoeuvres are numbered across arcs).
pub fn manoeuvre_offsets(results: &[ArcAnalysis]) -> Vec<usize> {
    let mut offsets = Vec::with_capacity(results.len());
    let mut count = 0;
    for r in results {
        offsets.push(count);
        count += r.manoeuvres.len();
    }
    offsets
}

/// `accel.csv` as bytes (what [`write_with`] writes; `path` names it in errors).
pub fn accel_csv(a: &AnalysisRecord, path: &Path) -> Result<Vec<u8>, OutputError> {
    let mut out = Vec::new();
    tables::write_accel(&mut out, a.results, &manoeuvre_offsets(a.results), path)?;
    Ok(out)
}

/// `report.json`'s text for its value ([`report_json`]), as [`write_with`] writes it.
pub fn report_text(value: &serde_json::Value) -> String {
    serde_json::to_string_pretty(value).expect("JSON of plain data") + "\n"
}

/// Writes the analysis folder as one set (see [`OutputDir::write`]).
/// `extra` adds further text files (name, text) to the same set.
pub fn write_with(
    dir: &OutputDir,
    a: &AnalysisRecord,
    extra: Vec<(&'static str, String)>,
) -> Result<(), OutputError> {
    let paths = OUTPUTS.map(|n| dir.file(n));
    let offsets = manoeuvre_offsets(a.results);
    let hist: Vec<CurvatureHistory> = a.results.iter().map(|r| r.curvature.clone()).collect();
    let marks = manoeuvre_marks(a.results);
    // The RTN panels copy every sample three times: built once for both plots of them.
    let panels = rtn_panels(a);
    let ((accel, curvature), ((residual, zoom), value)) = rayon::join(
        || {
            rayon::join(
                || accel_svg(a, &panels, &marks, &paths[3]),
                || plot::curvature_svg(&hist, &marks, a.time_axis(), &paths[4]),
            )
        },
        || {
            rayon::join(
                || {
                    rayon::join(
                        || residual_svg(a, &marks, &paths[6]),
                        || zoom_svg(a, &panels, &marks, &paths[7]),
                    )
                },
                || report_json(a),
            )
        },
    );
    let (accel, curvature, residual, zoom) = (accel?, curvature?, residual?, zoom?);
    let json = report_text(&value);
    let plots = [
        (OUTPUTS[3], accel.as_str()),
        (OUTPUTS[4], curvature.as_str()),
        (OUTPUTS[6], residual.as_str()),
        (OUTPUTS[7], zoom.as_str()),
    ];
    // The page: the estimate, each manoeuvre up close, the residual, the curvature.
    let html = super::html::analysis_html(&value, &[plots[0], plots[3], plots[2], plots[1]]);
    let pngs: Vec<(&str, Vec<u8>)> = if a.display.png {
        use rayon::prelude::*;
        PNG_OUTPUTS
            .par_iter()
            .zip(&plots)
            .map(|(name, (_, svg))| Ok((*name, super::raster::png(svg, &dir.file(name))?)))
            .collect::<Result<_, OutputError>>()?
    } else {
        Vec::new()
    };
    let origin = a.arcs[0].origin;
    let (r, o, h) = (a.results, &offsets, &hist);
    let (p0, p1) = (&paths[0], &paths[1]);
    let text = |k: usize, t: String| crate::output::text_file(&paths[k], t).1;
    let mut files: Vec<(&str, Filler<'_>)> = vec![
        (
            OUTPUTS[0],
            Box::new(move |f| tables::write_accel(f, r, o, p0)),
        ),
        (
            OUTPUTS[1],
            Box::new(move |f| tables::write_curvature(f, h, origin, p1)),
        ),
        (OUTPUTS[2], text(2, json)),
        (OUTPUTS[3], text(3, accel)),
        (OUTPUTS[4], text(4, curvature)),
        (OUTPUTS[5], text(5, html)),
        (OUTPUTS[6], text(6, residual)),
        (OUTPUTS[7], text(7, zoom)),
    ];
    for (name, bytes) in pngs {
        files.push((name, crate::output::bytes_file(&dir.file(name), bytes).1));
    }
    for (name, t) in extra {
        files.push((name, crate::output::text_file(&dir.file(name), t).1));
    }
    dir.write(files)
}
