//! `kappa template fit | show | match`: curvature templates: a curve family or a profile
//! fitted to an observed arc, a template shown (and plotted), a library ranked against an
//! arc.

use std::fmt::{self, Write as _};
use std::path::{Path, PathBuf};

use super::fit::{FitInput, fit_input};
use super::{Messages, guard_outputs};
use crate::error::Error;
use crate::output;
use crate::report;
use crate::report::provenance::{InputRecord, Provenance};
use crate::template::{
    self, Kind, Observations, SourceInfo, Template, TemplateError, Variable, fit,
};

/// Where the curvature comes from: an ephemeris (smoothed first, as `kappa curvature` does)
/// or a `curvature.csv` written by `kappa curvature` / `kappa analyze`.
#[derive(Debug, Clone)]
pub struct Source {
    /// The input and how to fit it when it is an ephemeris. By default Earth-fixed input is
    /// taken to the inertial frame (where an orbit's shape is a conic); with
    /// `frame_as_given` it stays in its frame.
    pub input: FitInput,
    /// Which arc (0-based).
    pub arc: usize,
    pub frame_as_given: bool,
}

/// The family a fit tries.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Family {
    /// Every curve family, ranked by BIC.
    Auto,
    /// A spline profile of curvature against a variable.
    Profile,
    /// One family.
    Shape(Kind),
}

/// Settings of `template fit`.
#[derive(Debug, Clone)]
pub struct FitSettings {
    pub source: Source,
    pub family: Family,
    /// The variable of a profile. Default arc length.
    pub variable: Variable,
    /// Knot intervals of a profile (default: the fewest that reproduce the curvature).
    pub knots: Option<usize>,
    /// Smoothing weight of a profile (default: UBRE).
    pub profile_smoothing: Option<f64>,
    /// Uniform knots instead of adaptive ones.
    pub uniform_knots: bool,
    pub label: Option<String>,
    pub plot: Option<PathBuf>,
    pub out: PathBuf,
}

/// Settings of `template show`.
#[derive(Debug, Clone)]
pub struct ShowSettings {
    pub file: PathBuf,
    pub plot: Option<PathBuf>,
}

/// Settings of `template match`.
#[derive(Debug, Clone)]
pub struct MatchSettings {
    pub source: Source,
    /// A folder of templates (*.json).
    pub library: PathBuf,
    /// The ranking as JSON.
    pub out: Option<PathBuf>,
    /// The command line, for the ranking's provenance.
    pub command_line: Vec<String>,
}

/// What a template command did: its console text.
#[derive(Debug, Clone)]
pub struct TemplateRun {
    pub text: String,
    pub to_stdout: bool,
    pub messages: Messages,
}

impl fmt::Display for TemplateRun {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.text)
    }
}

/// Whether a file is a curvature.csv: its first 16 KiB (the header comments and the column
/// line) say so.
fn is_curvature_csv(path: &Path) -> bool {
    use std::io::Read;
    let mut head = Vec::with_capacity(16 * 1024);
    let read = std::fs::File::open(path)
        .and_then(|f| f.take(16 * 1024).read_to_end(&mut head))
        .is_ok();
    read && String::from_utf8_lossy(&head)
        .lines()
        .take(40)
        .any(|l| l.starts_with("t,kappa,sigma_kappa") || l.contains("curvature history"))
}

/// The observations of the chosen arc, a description of the source, and its frame.
fn observe(
    s: &Source,
    messages: &mut Messages,
) -> Result<(Observations, SourceInfo, Option<String>), Error> {
    let path = &s.input.input;
    let (obs, object, frame, span, arcs, sha) = if is_curvature_csv(path) {
        let text = crate::input::InputError::read_text(path, "a readable curvature.csv")
            .map_err(TemplateError::from)?;
        let o = template::parse_curvature_csv(path, &text, s.arc)?;
        let span = o.t_s.last().copied().unwrap_or(0.0);
        let sha = output::sha256_hex(text.as_bytes());
        (o, String::new(), None, span, None, sha)
    } else {
        let mut input = s.input.clone();
        input.load.to_inertial = !s.frame_as_given;
        let fitted = fit_input(&input)?;
        messages.extend(fitted.messages);
        let n = fitted.fits.len();
        let f = fitted
            .fits
            .get(s.arc)
            .ok_or_else(|| TemplateError::NoSuchArc {
                path: path.clone(),
                arc: s.arc,
                arcs: n,
            })?;
        let h = crate::curvature::history(f);
        let span =
            h.samples.last().map_or(0.0, |x| x.t_s) - h.samples.first().map_or(0.0, |x| x.t_s);
        (
            Observations::from_history(&h),
            f.object.clone(),
            Some(f.frame.name.clone()),
            span,
            Some(n),
            fitted.sha256,
        )
    };
    if let Some(n) = arcs.filter(|&n| n > 1) {
        messages.notes.push(format!(
            "the input has {n} arcs; using arc {} (--arc)",
            s.arc
        ));
    }
    if obs.is_empty() {
        return Err(TemplateError::NoDefinedCurvature {
            path: path.clone(),
            arc: s.arc,
            flagged: obs.dropped.len(),
        }
        .into());
    }
    let info = SourceInfo {
        path: path.display().to_string(),
        sha256: sha,
        object,
        arc: s.arc,
        samples: obs.len() + obs.dropped.len(),
        span_s: span,
    };
    Ok((obs, info, frame))
}

fn write_parameters(out: &mut String, t: &Template) {
    for p in &t.parameters {
        let sigma = match p.sigma {
            Some(s) if s.is_finite() => format!(" +- {s:.4e}"),
            Some(_) => " (not determined by the data)".into(),
            None => String::new(),
        };
        let _ = writeln!(
            out,
            "  {:<10} = {:.9e}{sigma} {}  (valid {})",
            p.name, p.value, p.unit, p.range
        );
    }
}

fn write_summary(out: &mut String, s: &fit::FitSummary) {
    let _ = writeln!(
        out,
        "  chi2 {:.1} on {:.0} dof (reduced {:.3}), residual correlation {:.1} samples, p = {:.3}, rms {:.3e} 1/km, max |z| {:.1}",
        s.chi2,
        s.dof,
        s.reduced_chi2,
        s.correlation_length,
        s.p_value,
        s.rms_residual_1_km,
        s.max_abs_z
    );
}

/// The observed curvature with the template's, against time.
fn observed_svg(t: &Template, o: &Observations, path: &Path) -> Result<String, Error> {
    let obs: Vec<(f64, f64, f64)> = (0..o.len())
        .map(|i| (o.t_s[i], o.kappa[i], o.sigma[i]))
        .collect();
    let model: Vec<(f64, f64, f64)> = (0..o.len())
        .map(|i| {
            let at = o.point(i);
            (
                o.t_s[i],
                t.kappa(&at, None),
                t.sigma(&at, None).unwrap_or(0.0),
            )
        })
        .collect();
    let resid: Vec<(f64, f64, f64)> = obs
        .iter()
        .zip(&model)
        .map(|(a, b)| (a.0, a.1 - b.1, a.2))
        .collect();
    Ok(report::plot::xy_panels_svg(
        "time from the arc's start (s)",
        &[
            ("observed curvature (1/km) with 1-sigma".into(), obs),
            (
                format!("{} template curvature (1/km)", t.family_name()),
                model,
            ),
            ("observed - template (1/km), observed 1-sigma".into(), resid),
        ],
        path,
    )?)
}

/// `template fit`: fits, writes the template (and the plot) and describes the fit.
pub fn fit(a: &FitSettings) -> Result<TemplateRun, Error> {
    let mut outputs = vec![a.out.as_path()];
    outputs.extend(a.plot.as_deref());
    let to_stdout = guard_outputs(&outputs, &a.source.input.inputs())?;
    let mut messages = Messages::default();
    let (obs, info, frame) = observe(&a.source, &mut messages)?;
    let mut t = match a.family {
        Family::Profile => {
            let (p, summary) = fit::fit_profile(
                &obs,
                a.variable,
                a.knots,
                a.profile_smoothing,
                a.uniform_knots,
            )?;
            let mut t = Template::from_profile(p);
            t.fit = Some(summary);
            t
        }
        Family::Auto | Family::Shape(_) => {
            let kinds: Vec<Kind> = match a.family {
                Family::Shape(k) => vec![k],
                _ => Kind::ALL.to_vec(),
            };
            let (best, ranking, failed) = fit::fit_auto(&kinds, &obs)?;
            for (k, why) in &failed {
                messages
                    .notes
                    .push(format!("the {} family was not fitted: {why}", k.name()));
            }
            let mut t = Template::from_shape(best.shape);
            t.parameters = template::describe(&best.shape, Some(&best.covariance));
            t.covariance = Some(best.covariance.clone());
            t.fit = Some(best.summary.clone());
            if kinds.len() > 1 {
                t.ranking = ranking;
            }
            t
        }
    };
    t.label = Some(a.label.clone().unwrap_or_else(|| {
        if info.object.is_empty() {
            a.source
                .input
                .input
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default()
        } else {
            info.object.clone()
        }
    }));
    t.frame = frame;
    t.normal = obs.normal;
    t.signed = obs.signed;
    t.source = Some(info);
    let mut files: Vec<(PathBuf, output::Filler<'_>)> =
        vec![output::text_file(&a.out, t.to_json() + "\n")];
    if let Some(p) = &a.plot {
        files.push(output::text_file(p, observed_svg(&t, &obs, p)?));
    }
    output::write_atomic_all(files)?;
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{} template from {} ({} samples{}): written to {}",
        t.family_name(),
        a.source.input.input.display(),
        obs.len(),
        if obs.dropped.is_empty() {
            String::new()
        } else {
            format!(", {} with undefined curvature left out", obs.dropped.len())
        },
        a.out.display()
    );
    write_parameters(&mut out, &t);
    if let Some(s) = &t.fit {
        write_summary(&mut out, s);
    }
    if !t.ranking.is_empty() {
        let _ = writeln!(out, "  ranking (BIC with the common residual correlation):");
        let _ = writeln!(
            out,
            "    {:<18} {:>12} {:>10} {:>10} {:>9}",
            "family", "chi2", "dBIC", "weight", "p"
        );
        for r in t.ranking.iter().take(6) {
            let _ = writeln!(
                out,
                "    {:<18} {:>12.1} {:>10.2} {:>10.3e} {:>9.3}",
                r.family, r.chi2, r.delta_bic, r.weight, r.p_value
            );
        }
    }
    let close: Vec<&str> = t
        .ranking
        .iter()
        .skip(1)
        .filter(|r| r.delta_bic < 2.0)
        .map(|r| r.family.as_str())
        .collect();
    if !close.is_empty() {
        let _ = writeln!(
            out,
            "  note: the data do not distinguish {} from {} (Delta BIC < 2): the arc does not cover enough of the curve to tell them apart",
            t.family_name(),
            close.join(", ")
        );
    }
    if !obs.signed {
        let _ = writeln!(
            out,
            "  note: the arc is not near-planar; its curvature is unsigned and was fitted as |kappa|"
        );
    }
    Ok(TemplateRun {
        text: out,
        to_stdout,
        messages,
    })
}

/// `template show`: describes a template and writes its plot.
pub fn show(a: &ShowSettings) -> Result<TemplateRun, Error> {
    let to_stdout = match &a.plot {
        Some(p) => guard_outputs(&[p], std::slice::from_ref(&a.file))?,
        None => false,
    };
    let t = Template::read(&a.file)?;
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{}: {} template (format {} version {}{})",
        a.file.display(),
        t.family_name(),
        t.format,
        t.version,
        t.label
            .as_ref()
            .map(|l| format!(", label {l}"))
            .unwrap_or_default()
    );
    write_parameters(&mut out, &t);
    let mut panels: Vec<report::plot::XyPanel> = Vec::new();
    let x_desc;
    match (&t.shape, &t.profile) {
        (Some(s), _) => {
            let (lo, hi) = s.radius_range();
            let _ = writeln!(
                out,
                "  radius range {lo:.6e} to {hi:.6e} km from the frame's origin; curvature for counter-clockwise travel"
            );
            let (name, unit) = s.parameter();
            let (u0, u1) = s.parameter_range();
            x_desc = format!("{name} ({unit})");
            let pts: Vec<(f64, f64)> = (0..=400)
                .map(|i| {
                    let u = u0 + (u1 - u0) * i as f64 / 400.0;
                    (u, s.kappa_at_parameter(u))
                })
                .collect();
            panels.push((
                "curvature kappa (1/km)".into(),
                pts.iter().map(|p| (p.0, p.1, 0.0)).collect(),
            ));
            panels.push((
                "radius of curvature rho (km)".into(),
                pts.iter().map(|p| (p.0, 1.0 / p.1.abs(), 0.0)).collect(),
            ));
        }
        (None, Some(p)) => {
            let _ = writeln!(
                out,
                "  {} from {} to {} {}; {} knot intervals, degree {}, smoothing {:.3e}{}, {:.1} effective degrees of freedom",
                p.variable.name(),
                p.start,
                p.end,
                p.variable.unit(),
                p.intervals,
                p.degree,
                p.smoothing,
                if p.smoothing_chosen { " (UBRE)" } else { "" },
                p.edf
            );
            x_desc = format!("{} ({})", p.variable.name(), p.variable.unit());
            let pts: Vec<(f64, f64, f64)> = (0..=400)
                .map(|i| {
                    let x = p.start + (p.end - p.start) * i as f64 / 400.0;
                    (x, p.kappa_at(x), p.sigma_at(x))
                })
                .collect();
            panels.push(("curvature kappa (1/km) with 1-sigma".into(), pts.clone()));
            panels.push((
                "radius of curvature rho (km) with 1-sigma".into(),
                pts.iter()
                    .map(|q| (q.0, 1.0 / q.1.abs(), q.2 / (q.1 * q.1)))
                    .collect(),
            ));
        }
        (None, None) => unreachable!("Template::read refuses a template without either"),
    }
    if let Some(s) = &t.fit {
        write_summary(&mut out, s);
    }
    if let Some(src) = &t.source {
        let _ = writeln!(
            out,
            "  fitted to {} (arc {}, {} samples over {:.0} s, sha256 {})",
            src.path,
            src.arc,
            src.samples,
            src.span_s,
            &src.sha256[..src.sha256.len().min(16)]
        );
    }
    if let Some(p) = &a.plot {
        let svg = report::plot::xy_panels_svg(&x_desc, &panels, p)?;
        output::write_atomic_all(vec![output::text_file(p, svg)])?;
        let _ = writeln!(out, "  plot written to {}", p.display());
    }
    Ok(TemplateRun {
        text: out,
        to_stdout,
        messages: Messages::default(),
    })
}

/// One template of a library against an arc.
#[derive(Debug, Clone)]
pub struct Ranked {
    pub file: PathBuf,
    pub template: Template,
    pub statistics: fit::FitSummary,
}

/// The templates of a library folder (*.json, sorted by name), each read and validated.
pub fn read_library(dir: &Path) -> Result<Vec<(PathBuf, Template)>, Error> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|source| crate::ephemeris::IngestError::Io {
            path: dir.to_path_buf(),
            source,
        })?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(TemplateError::EmptyLibrary {
            path: dir.to_path_buf(),
        }
        .into());
    }
    Ok(files
        .into_iter()
        .map(|f| Template::read(&f).map(|t| (f, t)))
        .collect::<Result<_, _>>()?)
}

/// Ranks templates against observations, best (lowest reduced chi-square) first.
pub fn rank(
    templates: Vec<(PathBuf, Template)>,
    obs: &Observations,
) -> Result<Vec<Ranked>, TemplateError> {
    let mut rows: Vec<Ranked> = templates
        .into_iter()
        .map(|(file, template)| {
            fit::assess(&template, obs).map(|statistics| Ranked {
                file,
                template,
                statistics,
            })
        })
        .collect::<Result<_, _>>()?;
    rows.sort_by(|x, y| {
        x.statistics
            .reduced_chi2
            .total_cmp(&y.statistics.reduced_chi2)
    });
    Ok(rows)
}

/// `template match`: ranks a library against an arc, prints the ranking, writes it as JSON.
pub fn match_library(a: &MatchSettings) -> Result<TemplateRun, Error> {
    let to_stdout = match &a.out {
        Some(out) => guard_outputs(&[out], &a.source.input.inputs())?,
        None => false,
    };
    let templates = read_library(&a.library)?;
    let mut messages = Messages::default();
    let (obs, info, _) = observe(&a.source, &mut messages)?;
    let rows = rank(templates, &obs)?;
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{} templates against {} (arc {}, {} samples); best first:",
        rows.len(),
        a.source.input.input.display(),
        a.source.arc,
        obs.len()
    );
    let _ = writeln!(
        out,
        "  {:<4} {:<28} {:<18} {:>14} {:>12} {:>10}",
        "rank", "template", "family", "reduced chi2", "rms (1/km)", "p"
    );
    for (k, r) in rows.iter().enumerate() {
        let _ = writeln!(
            out,
            "  {:<4} {:<28} {:<18} {:>14.4e} {:>12.3e} {:>10.3}",
            k + 1,
            r.template.label.clone().unwrap_or_else(|| r
                .file
                .file_name()
                .unwrap_or_default()
                .to_string_lossy()
                .into()),
            r.template.family_name(),
            r.statistics.reduced_chi2,
            r.statistics.rms_residual_1_km,
            r.statistics.p_value
        );
    }
    if let Some(path) = &a.out {
        let mut provenance = Provenance::new("template match", &a.command_line).input(
            InputRecord::new(&a.source.input.input, &info.sha256, "curvature"),
        );
        for r in &rows {
            let text = std::fs::read(&r.file).unwrap_or_default();
            provenance = provenance.input(InputRecord::new(
                &r.file,
                &output::sha256_hex(&text),
                "template",
            ));
        }
        let json = serde_json::json!({
            "tool": format!("{} {}", crate::output::TOOL.name, crate::output::TOOL.version),
            "provenance": provenance,
            "input": info,
            "library": a.library.display().to_string(),
            "ranking": rows.iter().enumerate().map(|(k, r)| serde_json::json!({
                "rank": k + 1,
                "file": r.file.display().to_string(),
                "label": r.template.label,
                "family": r.template.family_name(),
                "statistics": r.statistics,
            })).collect::<Vec<_>>(),
        });
        let text = serde_json::to_string_pretty(&json).expect("serialisable") + "\n";
        output::write_atomic_all(vec![output::text_file(path, text)])?;
    }
    Ok(TemplateRun {
        text: out,
        to_stdout,
        messages,
    })
}
