//! `kappa template fit | show | match`: curvature templates from the command line.

use std::path::{Path, PathBuf};

use clap::{Args, Subcommand};
use kappa::error::Error;
use kappa::report;
use kappa::template::{self, Kind, Observations, Template, Variable, fit};

use super::{FitOptions, fit_arcs_in, guard_outputs, say, usage};

#[derive(Args)]
pub struct TemplateArgs {
    #[command(subcommand)]
    command: TemplateCommand,
}

#[derive(Subcommand)]
enum TemplateCommand {
    /// Fit a template to an ephemeris or a curvature.csv.
    Fit(FitArgs),
    /// Show a template: family, parameters with 1-sigma, ranges, fit; optionally plot it.
    Show(ShowArgs),
    /// Rank a library of templates against an observed arc.
    Match(MatchArgs),
}

/// Where the curvature comes from.
#[derive(Args)]
struct SourceArgs {
    /// Input: an ephemeris (smoothed first, as `kappa curvature` does) or a curvature.csv
    /// written by `kappa curvature` / `kappa analyze`.
    input: PathBuf,
    /// Which arc of the input (0-based) when it has several.
    #[arg(long, default_value_t = 0, value_name = "K")]
    arc: usize,
    /// Keep an Earth-fixed input in its own frame (by default it is taken to the inertial
    /// frame first, where an orbit's shape is a conic: curvature depends on the frame).
    #[arg(long)]
    frame_as_given: bool,
    #[command(flatten)]
    fit: FitOptions,
}

#[derive(Args)]
struct FitArgs {
    #[command(flatten)]
    source: SourceArgs,
    /// auto (every curve family, ranked by BIC), a family name (circle, ellipse, parabola,
    /// hyperbola, conic, archimedean, lituus, hyperbolic-spiral, archimedes-spiral,
    /// fermat-spiral, log-spiral, hypotrochoid, epitrochoid), or profile.
    #[arg(long, default_value = "auto", value_name = "FAMILY")]
    family: String,
    /// The variable of a profile: arc-length, angle or time.
    #[arg(long, default_value = "arc-length", value_name = "VARIABLE")]
    variable: String,
    /// Knot intervals of a profile (default: the fewest of n/16, n/8, n/4, n/2, n-5 that
    /// reproduce the curvature within its 1-sigma).
    #[arg(long, value_name = "N")]
    knots: Option<usize>,
    /// Smoothing weight of a profile (default: chosen by UBRE).
    #[arg(long, value_name = "LAMBDA", value_parser = super::positive_arg)]
    profile_smoothing: Option<f64>,
    /// Knot placement of a profile: adaptive (half even, half where curvature changes) or
    /// uniform.
    #[arg(long, default_value = "adaptive", value_name = "PLACEMENT")]
    knot_placement: String,
    /// A name for the template (default: the input's object).
    #[arg(long, value_name = "TEXT")]
    label: Option<String>,
    /// Also plot the observed curvature with the template's (SVG).
    #[arg(long, value_name = "PATH.svg")]
    plot: Option<PathBuf>,
    /// Output template (JSON).
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
}

#[derive(Args)]
struct ShowArgs {
    /// A template file.
    file: PathBuf,
    /// Plot curvature and radius of curvature against the natural parameter or variable.
    #[arg(long, value_name = "PATH.svg")]
    plot: Option<PathBuf>,
}

#[derive(Args)]
struct MatchArgs {
    #[command(flatten)]
    source: SourceArgs,
    /// Directory of templates (*.json).
    #[arg(long, value_name = "DIR")]
    library: PathBuf,
    /// Ranking as JSON.
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
}

pub fn run(args: &TemplateArgs) -> Result<(), Error> {
    match &args.command {
        TemplateCommand::Fit(a) => fit_cmd(a),
        TemplateCommand::Show(a) => show(a),
        TemplateCommand::Match(a) => match_cmd(a),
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

/// The observations of the chosen arc, and a description of the source.
fn observe(s: &SourceArgs) -> Result<(Observations, template::SourceInfo, Option<String>), Error> {
    let (obs, object, frame, span, arcs, sha) = if is_curvature_csv(&s.input) {
        let text = kappa::input::InputError::read_text(&s.input, "a readable curvature.csv")
            .map_err(kappa::template::TemplateError::from)?;
        let o = template::parse_curvature_csv(&s.input, &text, s.arc)?;
        let span = o.t_s.last().copied().unwrap_or(0.0);
        let sha = report::sha256_hex(text.as_bytes());
        (o, String::new(), None, span, None, sha)
    } else {
        let (fits, sha) = fit_arcs_in(&s.input, &s.fit, !s.frame_as_given)?;
        let n = fits.len();
        let f = fits.get(s.arc).ok_or_else(|| {
            usage(
                "--arc",
                &s.arc.to_string(),
                &format!("an arc index below {n} (the input has {n} arcs)"),
            )
        })?;
        let h = kappa::curvature::history(f);
        let span =
            h.samples.last().map_or(0.0, |x| x.t_s) - h.samples.first().map_or(0.0, |x| x.t_s);
        (
            Observations::from_history(&h),
            f.object.clone(),
            Some(f.frame.name.clone()),
            span,
            Some(n),
            sha,
        )
    };
    if let Some(n) = arcs.filter(|&n| n > 1) {
        eprintln!("note: the input has {n} arcs; using arc {} (--arc)", s.arc);
    }
    if obs.is_empty() {
        return Err(kappa::template::TemplateError::Data {
            what: format!(
                "{}: arc {} has no sample with a defined curvature ({} flagged)",
                s.input.display(),
                s.arc,
                obs.dropped.len()
            ),
        }
        .into());
    }
    let info = template::SourceInfo {
        path: s.input.display().to_string(),
        sha256: sha,
        object,
        arc: s.arc,
        samples: obs.len() + obs.dropped.len(),
        span_s: span,
    };
    Ok((obs, info, frame))
}

fn print_parameters(t: &Template) {
    for p in &t.parameters {
        let sigma = match p.sigma {
            Some(s) if s.is_finite() => format!(" +- {s:.4e}"),
            Some(_) => " (not determined by the data)".into(),
            None => String::new(),
        };
        say!(
            "  {:<10} = {:.9e}{sigma} {}  (valid {})",
            p.name,
            p.value,
            p.unit,
            p.range
        );
    }
}

fn print_summary(s: &fit::FitSummary) {
    say!(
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

fn fit_cmd(a: &FitArgs) -> Result<(), Error> {
    let inputs = [a.source.input.clone()];
    let mut outputs = vec![a.out.as_path()];
    outputs.extend(a.plot.as_deref());
    guard_outputs(&outputs, &inputs)?;
    let (obs, info, frame) = observe(&a.source)?;
    let mut t = match a.family.as_str() {
        "profile" => {
            let variable = Variable::parse(&a.variable)
                .ok_or_else(|| usage("--variable", &a.variable, "arc-length, angle or time"))?;
            let uniform = match a.knot_placement.as_str() {
                "uniform" => true,
                "adaptive" => false,
                other => return Err(usage("--knot-placement", other, "adaptive or uniform")),
            };
            let (p, summary) =
                fit::fit_profile(&obs, variable, a.knots, a.profile_smoothing, uniform)?;
            let mut t = Template::from_profile(p);
            t.fit = Some(summary);
            t
        }
        name => {
            let kinds: Vec<Kind> = if name == "auto" {
                Kind::ALL.to_vec()
            } else {
                vec![Kind::parse(name).ok_or_else(|| {
                    usage(
                        "--family",
                        name,
                        "auto, profile, or one of circle, ellipse, parabola, hyperbola, conic, archimedean, lituus, hyperbolic-spiral, archimedes-spiral, fermat-spiral, log-spiral, hypotrochoid, epitrochoid",
                    )
                })?]
            };
            let (best, ranking, failed) = fit::fit_auto(&kinds, &obs)?;
            for (k, why) in &failed {
                eprintln!("note: the {} family was not fitted: {why}", k.name());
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
    let mut files: Vec<(PathBuf, report::Filler<'_>)> =
        vec![report::text_file(&a.out, t.to_json() + "\n")];
    if let Some(p) = &a.plot {
        files.push(report::text_file(p, observed_svg(&t, &obs, p)?));
    }
    report::write_atomic_all(files)?;
    say!(
        "{} template from {} ({} samples{}): written to {}",
        t.family_name(),
        a.source.input.display(),
        obs.len(),
        if obs.dropped.is_empty() {
            String::new()
        } else {
            format!(", {} with undefined curvature left out", obs.dropped.len())
        },
        a.out.display()
    );
    print_parameters(&t);
    if let Some(s) = &t.fit {
        print_summary(s);
    }
    if !t.ranking.is_empty() {
        say!("  ranking (BIC with the common residual correlation):");
        say!(
            "    {:<18} {:>12} {:>10} {:>10} {:>9}",
            "family",
            "chi2",
            "dBIC",
            "weight",
            "p"
        );
        for r in t.ranking.iter().take(6) {
            say!(
                "    {:<18} {:>12.1} {:>10.2} {:>10.3e} {:>9.3}",
                r.family,
                r.chi2,
                r.delta_bic,
                r.weight,
                r.p_value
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
        say!(
            "  note: the data do not distinguish {} from {} (Delta BIC < 2): the arc does not cover enough of the curve to tell them apart",
            t.family_name(),
            close.join(", ")
        );
    }
    if !obs.signed {
        say!(
            "  note: the arc is not near-planar; its curvature is unsigned and was fitted as |kappa|"
        );
    }
    Ok(())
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

fn show(a: &ShowArgs) -> Result<(), Error> {
    let t = Template::read(&a.file)?;
    if let Some(p) = &a.plot {
        guard_outputs(&[p], std::slice::from_ref(&a.file))?;
    }
    say!(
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
    print_parameters(&t);
    let mut panels: Vec<report::plot::XyPanel> = Vec::new();
    let x_desc;
    match (&t.shape, &t.profile) {
        (Some(s), _) => {
            let (lo, hi) = s.radius_range();
            say!(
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
            say!(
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
        (None, None) => unreachable!("validated"),
    }
    if let Some(s) = &t.fit {
        print_summary(s);
    }
    if let Some(src) = &t.source {
        say!(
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
        report::write_atomic_all(vec![report::text_file(p, svg)])?;
        say!("  plot written to {}", p.display());
    }
    Ok(())
}

fn match_cmd(a: &MatchArgs) -> Result<(), Error> {
    if let Some(out) = &a.out {
        guard_outputs(&[out], std::slice::from_ref(&a.source.input))?;
    }
    let mut files: Vec<PathBuf> = std::fs::read_dir(&a.library)
        .map_err(|source| kappa::ephemeris::IngestError::Io {
            path: a.library.clone(),
            source,
        })?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(usage(
            "--library",
            &a.library.display().to_string(),
            "a directory holding template files (*.json)",
        ));
    }
    let templates: Vec<(PathBuf, Template)> = files
        .into_iter()
        .map(|f| Template::read(&f).map(|t| (f, t)))
        .collect::<Result<_, _>>()?;
    let (obs, info, _) = observe(&a.source)?;
    let mut rows: Vec<(PathBuf, Template, fit::FitSummary)> = templates
        .into_iter()
        .map(|(f, t)| fit::assess(&t, &obs).map(|s| (f, t, s)))
        .collect::<Result<_, _>>()?;
    rows.sort_by(|x, y| x.2.reduced_chi2.total_cmp(&y.2.reduced_chi2));
    say!(
        "{} templates against {} (arc {}, {} samples); best first:",
        rows.len(),
        a.source.input.display(),
        a.source.arc,
        obs.len()
    );
    say!(
        "  {:<4} {:<28} {:<18} {:>14} {:>12} {:>10}",
        "rank",
        "template",
        "family",
        "reduced chi2",
        "rms (1/km)",
        "p"
    );
    for (k, (f, t, s)) in rows.iter().enumerate() {
        say!(
            "  {:<4} {:<28} {:<18} {:>14.4e} {:>12.3e} {:>10.3}",
            k + 1,
            t.label.clone().unwrap_or_else(|| f
                .file_name()
                .unwrap_or_default()
                .to_string_lossy()
                .into()),
            t.family_name(),
            s.reduced_chi2,
            s.rms_residual_1_km,
            s.p_value
        );
    }
    if let Some(out) = &a.out {
        let json = serde_json::json!({
            "tool": format!("kappa {}", env!("CARGO_PKG_VERSION")),
            "input": info,
            "library": a.library.display().to_string(),
            "ranking": rows.iter().enumerate().map(|(k, (f, t, s))| serde_json::json!({
                "rank": k + 1,
                "file": f.display().to_string(),
                "label": t.label,
                "family": t.family_name(),
                "statistics": s,
            })).collect::<Vec<_>>(),
        });
        let text = serde_json::to_string_pretty(&json).expect("serialisable") + "\n";
        report::write_atomic_all(vec![report::text_file(out, text)])?;
    }
    Ok(())
}
