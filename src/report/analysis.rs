//! The outputs of an analysis: `accel.csv`, `curvature.csv`, `report.json`,
//! `accel_rtn.svg`, `curvature.svg`, `report.html` (the page of all of them), written into
//! one folder as one set.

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
pub const OUTPUTS: [&str; 6] = [
    "accel.csv",
    "curvature.csv",
    "report.json",
    "accel_rtn.svg",
    "curvature.svg",
    "report.html",
];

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
        "settings": settings,
        "noise": a.results.iter().map(|r| &r.noise).collect::<Vec<_>>(),
        "manoeuvres": manoeuvres,
        "attribution": attribution,
        "residual": a.results.iter().map(|r| &r.residual).collect::<Vec<_>>(),
        "arcs": arc_list,
        "outputs": OUTPUTS,
    });
    if let serde_json::Value::Object(m) = rest {
        out.extend(m);
    }
    serde_json::Value::Object(out)
}

/// The RTN panels of the hidden acceleration with its 1-sigma band, the raw estimate and
/// the manoeuvres.
pub fn accel_svg(a: &AnalysisRecord, path: &Path) -> Result<String, OutputError> {
    plot::band_panels_svg(
        &format!("hidden acceleration of {} in RTN", a.arcs[0].object),
        &format!(
            "time (h from {})",
            time::format_calendar(a.arcs[0].origin, 0)
                + " "
                + time::scale_name(a.arcs[0].origin.time_scale)
        ),
        &["radial", "along-track (transverse)", "cross-track (normal)"]
            .iter()
            .enumerate()
            .map(|(j, label)| plot::BandPanel {
                label: label.to_string(),
                y_desc: "km/s^2".to_string(),
                arcs: a
                    .results
                    .iter()
                    .map(|r| {
                        r.samples
                            .iter()
                            .map(|s| (s.t_s, s.rtn[j], s.sigma_rtn[j], s.raw_rtn[j]))
                            .collect()
                    })
                    .collect(),
            })
            .collect::<Vec<_>>(),
        &manoeuvre_marks(a.results),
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
    let ((accel, curvature), value) = rayon::join(
        || {
            rayon::join(
                || accel_svg(a, &paths[3]),
                || plot::curvature_svg(&hist, &manoeuvre_marks(a.results), &paths[4]),
            )
        },
        || report_json(a),
    );
    let (accel, curvature) = (accel?, curvature?);
    let json = report_text(&value);
    let html = super::html::analysis_html(
        &value,
        &[
            (OUTPUTS[3], accel.as_str()),
            (OUTPUTS[4], curvature.as_str()),
        ],
    );
    let origin = a.arcs[0].origin;
    let (r, o, h) = (a.results, &offsets, &hist);
    let (p0, p1) = (&paths[0], &paths[1]);
    let text = |k: usize, t: String| crate::output::text_file(&paths[k], t).1;
    let files: Vec<(&str, Filler<'_>)> = vec![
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
    ];
    let mut files = files;
    for (name, t) in extra {
        files.push((name, crate::output::text_file(&dir.file(name), t).1));
    }
    dir.write(files)
}
