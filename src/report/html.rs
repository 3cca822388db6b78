//! `report.html`: one self-contained page of an analysis (inline CSS and SVG, no script, no
//! external URL), made from `report.json`'s own values so that the two cannot disagree.
//!
//! In order: the question and the answer (object, span, model and why, the manoeuvres with
//! start, stop, duration, delta-V, direction, sigma and p-value), the attribution with what
//! was retained and why, the residual statistics with the model-adequacy verdict, the plots,
//! the settings and the provenance (inputs with sha256, command line, version). Rounded
//! figures are for reading; the exact values, as `report.json` prints them, follow each
//! table.

use serde_json::Value;

/// `text` escaped for HTML text and attribute values.
pub fn escape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            _ => out.push(c),
        }
    }
    out
}

/// The page's style: readable type, tables with numbers right-aligned, print-friendly.
pub const STYLE: &str = "body{font-family:system-ui,-apple-system,'Segoe UI',Roboto,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#1d1d1f;line-height:1.45}\
h1{font-size:1.6em;margin-bottom:.2em}h2{font-size:1.25em;margin-top:1.8em;border-bottom:1px solid #ddd;padding-bottom:.2em}\
.answer{font-size:1.15em;background:#f3f7fb;border-left:4px solid #2a6ebb;padding:.6em 1em;margin:1em 0}\
table{border-collapse:collapse;margin:.6em 0;font-size:.88em}th,td{border:1px solid #ccc;padding:.25em .6em;vertical-align:top}\
th{background:#f2f2f2;text-align:left}td.n{text-align:right;font-variant-numeric:tabular-nums;white-space:nowrap}\
.ok{color:#1a7f37;font-weight:600}.warn{color:#b35900;font-weight:600}\
details{margin:.4em 0 1em}summary{cursor:pointer;color:#555}pre{background:#f7f7f7;padding:.6em;overflow-x:auto;font-size:.85em}\
figure{margin:1em 0}figure svg{max-width:100%;height:auto;border:1px solid #eee}code{font-size:.95em}";

fn num(v: &Value) -> Option<f64> {
    v.as_f64()
}

/// `v` as report.json prints it (serde_json's shortest round-trip text), or empty for null.
fn exact(v: &Value) -> String {
    match v {
        Value::Null => String::new(),
        Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

fn fixed(v: Option<f64>, decimals: usize) -> String {
    v.map(|x| format!("{x:.decimals$}")).unwrap_or_default()
}

fn sci(v: Option<f64>, decimals: usize) -> String {
    v.map(|x| format!("{x:.decimals$e}")).unwrap_or_default()
}

/// An epoch of report.json (`2024-03-01T00:50:01.257592148 UTC`) for reading: date and time
/// cut to 0.1 s, with the scale (`2024-03-01 00:50:01.2 UTC`; cut, not rounded, so that the
/// second never changes); the exact text is in the folded table.
fn epoch_short(text: &str) -> String {
    let (stamp, scale) = text.split_once(' ').unwrap_or((text, ""));
    let Some((date, time)) = stamp.split_once('T') else {
        return escape(text);
    };
    let (hms, frac) = time.split_once('.').unwrap_or((time, "0"));
    let tenth = frac
        .chars()
        .next()
        .filter(char::is_ascii_digit)
        .unwrap_or('0');
    escape(&format!("{date} {hms}.{tenth} {scale}"))
}

/// An acceleration in km/s^2 in the page's unit (`per` of it in one km/s^2) for reading.
fn accel_in(v: Option<f64>, per: f64, decimals: usize) -> String {
    match v.map(|x| x * per) {
        Some(0.0) => "0".into(),
        Some(x) if x.abs() >= 1e-3 && x.abs() < 1e4 => format!("{x:.decimals$}"),
        Some(x) => format!("{x:.2e}"),
        None => String::new(),
    }
}

/// The page's acceleration unit from report.json's `display`: its size in one km/s^2 and
/// its symbol (`km/s²` when absent).
fn page_unit(report: &Value) -> (f64, String) {
    let d = &report["display"];
    match (d["unit_per_km_s2"].as_f64(), d["symbol"].as_str()) {
        (Some(per), Some(sym)) if per > 0.0 => (per, sym.replace("^2", "²")),
        _ => (1.0, "km/s²".to_string()),
    }
}

/// `value ± sigma` to the decimals that give the sigma two significant digits (at most 9;
/// `decimals` without a positive sigma).
fn with_sigma(value: Option<f64>, sigma: Option<f64>, decimals: usize) -> String {
    let d = match sigma {
        Some(s) if s.is_finite() && s > 0.0 => 1.0 - s.log10().floor(),
        _ => decimals as f64,
    };
    if d > 9.0 {
        // Too small for fixed decimals: scientific, the sigma to two digits.
        return format!("{} ± {}", sci(value, 3), sci(sigma, 1));
    }
    let d = d.max(0.0) as usize;
    format!("{} ± {}", fixed(value, d), fixed(sigma, d))
}

fn p_text(p: Option<f64>) -> String {
    match p {
        Some(p) if p < 1e-16 => "&lt; 1e-16".into(),
        Some(p) => format!("{p:.2e}"),
        None => String::new(),
    }
}

fn row(cells: &[(bool, String)]) -> String {
    let mut s = String::from("<tr>");
    for (numeric, c) in cells {
        if *numeric {
            s.push_str(&format!("<td class=\"n\">{c}</td>"));
        } else {
            s.push_str(&format!("<td>{c}</td>"));
        }
    }
    s.push_str("</tr>\n");
    s
}

fn header(names: &[&str]) -> String {
    let mut s = String::from("<tr>");
    for n in names {
        s.push_str(&format!("<th>{n}</th>"));
    }
    s.push_str("</tr>\n");
    s
}

/// The exact values of `keys` of each item, as report.json prints them, in a folded table.
fn exact_table(items: &[&Value], keys: &[&str], what: &str) -> String {
    let mut s = format!(
        "<details><summary>{what}: the exact values, as report.json holds them</summary>\n<table>\n"
    );
    let mut names = vec!["#"];
    names.extend(keys);
    s.push_str(&header(&names));
    for (k, m) in items.iter().enumerate() {
        let mut cells = vec![(true, k.to_string())];
        for key in keys {
            cells.push((true, escape(&exact(&m[*key]))));
        }
        s.push_str(&row(&cells));
    }
    s.push_str("</table></details>\n");
    s
}

/// The page of an analysis: `report` is `report.json`'s value, `svgs` the plots (name, SVG
/// text) inlined in order.
pub fn analysis_html(report: &Value, svgs: &[(&str, &str)]) -> String {
    let arcs = report["arcs"].as_array().cloned().unwrap_or_default();
    let object = report["inputs"][0]["object"]
        .as_str()
        .unwrap_or("the object")
        .to_string();
    let input = report["inputs"][0]["path"]
        .as_str()
        .unwrap_or("")
        .to_string();
    let samples: u64 = arcs.iter().filter_map(|a| a["samples"].as_u64()).sum();
    let start = arcs
        .first()
        .and_then(|a| a["start_epoch"].as_str())
        .unwrap_or("");
    let span_s: f64 = arcs
        .iter()
        .filter_map(|a| Some(a["stop_s"].as_f64()? - a["start_s"].as_f64()?))
        .sum();
    let choice = &report["settings"]["model_choice"];
    let manoeuvres: Vec<&Value> = report["manoeuvres"]
        .as_array()
        .map(|v| v.iter().collect())
        .unwrap_or_default();
    let (per, symbol) = page_unit(report);
    let mut h = String::with_capacity(64 * 1024);
    h.push_str("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\n");
    h.push_str(&format!(
        "<title>kappa analyze: {}</title>\n<style>{STYLE}</style></head><body>\n",
        escape(&object)
    ));
    h.push_str(&format!(
        "<h1>What acted on {}?</h1>\n<p>kappa {} analysed <code>{}</code>: {} samples in {} arc{}, from {} over {} ({} mode, frame {}).</p>\n",
        escape(&object),
        escape(report["tool"]["version"].as_str().unwrap_or("")),
        escape(&input),
        samples,
        arcs.len(),
        if arcs.len() == 1 { "" } else { "s" },
        escape(start),
        if span_s > 2.0 * 86400.0 {
            format!("{:.2} days", span_s / 86400.0)
        } else {
            format!("{:.2} h", span_s / 3600.0)
        },
        escape(report["mode"].as_str().unwrap_or("")),
        escape(report["frame"]["analysis"].as_str().unwrap_or("")),
    ));
    let retained: Vec<String> = report["attribution"]
        .as_array()
        .map(|v| {
            v.iter()
                .filter(|a| a["retained"].as_bool() == Some(true))
                .filter_map(|a| a["model"].as_str().map(escape))
                .collect()
        })
        .unwrap_or_default();
    let largest = manoeuvres
        .iter()
        .filter_map(|m| num(&m["delta_v_km_s"]))
        .fold(None::<f64>, |a, b| Some(a.map_or(b, |a| a.max(b))));
    h.push_str(&format!(
        "<div class=\"answer\"><b>{} manoeuvre{}</b>{} at a false-alarm rate of {} per arc; known model <code>{}</code> ({}: {}); {}.</div>\n",
        manoeuvres.len(),
        if manoeuvres.len() == 1 { "" } else { "s" },
        largest
            .map(|dv| format!(", the largest {:.4} m/s", dv * 1e3))
            .unwrap_or_default(),
        escape(&exact(&report["settings"]["detect"]["false_alarm"])),
        escape(report["model"].as_str().unwrap_or("")),
        escape(choice["requested"].as_str().unwrap_or("")),
        escape(choice["reason"].as_str().unwrap_or("")),
        if retained.is_empty() {
            "no further force retained".to_string()
        } else {
            format!("retained: {}", retained.join(", "))
        }
    ));
    // The manoeuvres.
    h.push_str("<h2>Manoeuvres</h2>\n");
    if manoeuvres.is_empty() {
        h.push_str("<p>None found.</p>\n");
    } else {
        h.push_str("<table>\n");
        let several_arcs = arcs.len() > 1;
        let mut names = vec!["#"];
        if several_arcs {
            names.push("arc");
        }
        let unit_head = format!("|a| ({symbol})");
        names.extend([
            "start",
            "stop",
            "duration (s)",
            "delta-V (m/s)",
            unit_head.as_str(),
            "direction (R, T, N), frame",
            "significance",
        ]);
        h.push_str(&header(&names));
        for (k, m) in manoeuvres.iter().enumerate() {
            let dir: Vec<String> = m["direction_rtn"]
                .as_array()
                .map(|d| d.iter().map(|x| fixed(x.as_f64(), 3)).collect())
                .unwrap_or_default();
            let when =
                |key: &str| epoch_short(m[key].as_str().unwrap_or("")).replacen(' ', "<br>", 1);
            let mut cells = vec![(true, k.to_string())];
            if several_arcs {
                cells.push((true, exact(&m["arc"])));
            }
            cells.extend([
                (true, when("start_epoch")),
                (true, when("stop_epoch")),
                (
                    true,
                    with_sigma(num(&m["duration_s"]), num(&m["sigma_duration_s"]), 1),
                ),
                (
                    true,
                    with_sigma(
                        num(&m["delta_v_km_s"]).map(|x| x * 1e3),
                        num(&m["sigma_delta_v_km_s"]).map(|x| x * 1e3),
                        4,
                    ),
                ),
                (
                    true,
                    with_sigma(
                        num(&m["mean_accel_km_s2"]).map(|x| x * per),
                        num(&m["sigma_mean_accel_km_s2"]).map(|x| x * per),
                        4,
                    ),
                ),
                (
                    true,
                    format!(
                        "({})<br>± {}° ({})",
                        dir.join(", "),
                        fixed(num(&m["sigma_direction_deg"]), 3),
                        escape(m["frame"].as_str().unwrap_or(""))
                    ),
                ),
                (
                    true,
                    format!(
                        "{} σ<br>p {}",
                        fixed(num(&m["significance_sigma"]), 1),
                        match p_text(num(&m["p_value"])) {
                            t if t.starts_with('&') => t,
                            t => format!("= {t}"),
                        }
                    ),
                ),
            ]);
            h.push_str(&row(&cells));
        }
        h.push_str("</table>\n");
        h.push_str(&exact_table(
            &manoeuvres,
            &[
                "start_epoch",
                "stop_epoch",
                "start_s",
                "stop_s",
                "duration_s",
                "sigma_duration_s",
                "delta_v_km_s",
                "sigma_delta_v_km_s",
                "mean_accel_km_s2",
                "sigma_mean_accel_km_s2",
                "direction_rtn",
                "sigma_direction_deg",
                "p_value",
            ],
            "Manoeuvres",
        ));
    }
    // Attribution.
    h.push_str("<h2>Attribution</h2>\n");
    let attribution: Vec<&Value> = report["attribution"]
        .as_array()
        .map(|v| v.iter().collect())
        .unwrap_or_default();
    if attribution.is_empty() {
        h.push_str("<p>No candidate force was tested.</p>\n");
    } else {
        h.push_str(&format!(
            "<p>Each candidate force is added to the model and kept when its F-test is significant at {} and it is physical; the parameters are the fit's, with 1-sigma.</p>\n<table>\n",
            escape(&exact(&report["settings"]["attribution_level"]))
        ));
        h.push_str(&header(&[
            "arc",
            "candidate",
            "verdict",
            "F",
            "p-value",
            "ΔBIC",
            "parameters",
        ]));
        for a in &attribution {
            let kept = a["retained"].as_bool() == Some(true);
            let params: Vec<String> = a["parameters"]
                .as_array()
                .map(|ps| {
                    ps.iter()
                        .map(|p| {
                            format!(
                                "{} = {} ± {} {}",
                                escape(p["name"].as_str().unwrap_or("")),
                                sci(num(&p["value"]), 3),
                                sci(num(&p["sigma"]), 1),
                                escape(p["unit"].as_str().unwrap_or(""))
                            )
                        })
                        .collect()
                })
                .unwrap_or_default();
            let verdict = if kept {
                "<span class=\"ok\">retained</span>".to_string()
            } else if a["physical"].as_bool() == Some(false) {
                "not retained (unphysical)".to_string()
            } else {
                "not retained".to_string()
            };
            h.push_str(&row(&[
                (true, exact(&a["arc"])),
                (false, escape(a["model"].as_str().unwrap_or(""))),
                (false, verdict),
                (true, fixed(num(&a["f_statistic"]), 2)),
                (true, p_text(num(&a["p_value"]))),
                (true, fixed(num(&a["delta_bic"]), 1)),
                (false, params.join("<br>")),
            ]));
        }
        h.push_str("</table>\n");
    }
    // Residuals.
    h.push_str("<h2>Residuals and model adequacy</h2>\n<table>\n");
    h.push_str(&header(&[
        "arc",
        "position RMS (m)",
        format!("hidden accel RMS outside manoeuvres, R T N ({symbol})").as_str(),
        "rms(a/σ) R T N",
        "verdict",
    ]));
    if let Some(res) = report["residual"].as_array() {
        for (k, r) in res.iter().enumerate() {
            let three = |key: &str, f: &dyn Fn(Option<f64>) -> String| -> String {
                r[key]
                    .as_array()
                    .map(|v| {
                        v.iter()
                            .map(|x| f(x.as_f64()))
                            .collect::<Vec<_>>()
                            .join(", ")
                    })
                    .unwrap_or_default()
            };
            let verdict = match r["model_warning"].as_str() {
                Some(w) => format!("<span class=\"warn\">inadequate</span>: {}", escape(w)),
                None => "<span class=\"ok\">adequate</span>".to_string(),
            };
            h.push_str(&row(&[
                (true, k.to_string()),
                (true, fixed(num(&r["position_rms_km"]).map(|x| x * 1e3), 3)),
                (true, three("accel_rms_rtn_km_s2", &|x| accel_in(x, per, 3))),
                (true, three("accel_rms_over_sigma_rtn", &|x| fixed(x, 2))),
                (false, verdict),
            ]));
        }
    }
    h.push_str("</table>\n");
    // Plots.
    h.push_str("<h2>Plots</h2>\n");
    for (name, svg) in svgs {
        let body = svg.find("<svg").map(|i| &svg[i..]).unwrap_or(svg);
        h.push_str(&format!(
            "<figure>{body}<figcaption><code>{}</code></figcaption></figure>\n",
            escape(name)
        ));
    }
    // Settings and provenance.
    h.push_str("<h2>Settings</h2>\n<details><summary>every setting of the run (report.json's settings)</summary><pre>");
    h.push_str(&escape(
        &serde_json::to_string_pretty(&report["settings"]).unwrap_or_default(),
    ));
    h.push_str("</pre></details>\n");
    let outputs = report["outputs"]
        .as_array()
        .map(|v| {
            v.iter()
                .filter_map(|x| x.as_str().map(|s| format!("<code>{}</code>", escape(s))))
                .collect::<Vec<_>>()
                .join(", ")
        })
        .unwrap_or_default();
    h.push_str(&provenance_html(
        report["inputs"].as_array(),
        &report["command_line"],
        report["tool"]["version"].as_str().unwrap_or(""),
        true,
        &format!("; outputs beside this page: {outputs}"),
    ));
    h.push_str("</body></html>\n");
    h
}

/// The worst infeasible interval of a candidate of screen's report (the largest worst
/// ratio, a direction failure or a spent budget first): its value.
fn worst_interval(c: &Value) -> Option<&Value> {
    let key = |i: &Value| i["worst_ratio"].as_f64().unwrap_or(f64::INFINITY);
    c["infeasible_intervals"]
        .as_array()?
        .iter()
        .max_by(|a, b| key(a).total_cmp(&key(b)))
}

/// The page of `kappa screen`: `report` is its JSON report's value, `plots` per candidate
/// (name, SVG of its demand against its capability), inlined in order.
pub fn screen_html(report: &Value, plots: &[(String, String)], more: usize) -> String {
    let candidates: Vec<&Value> = report["candidates"]
        .as_array()
        .map(|v| v.iter().collect())
        .unwrap_or_default();
    let cap = &report["capability"];
    let summary = &report["summary"];
    let mut h = String::with_capacity(64 * 1024);
    h.push_str("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\n");
    h.push_str(&format!(
        "<title>kappa screen: {} candidates</title>\n<style>{STYLE}</style></head><body>\n",
        candidates.len()
    ));
    let mut systems = Vec::new();
    if cap["max_thrust_n"].as_f64().unwrap_or(0.0) > 0.0 {
        systems.push(format!(
            "an engine of {} N, Isp {} s",
            escape(&exact(&cap["max_thrust_n"])),
            escape(&exact(&cap["isp_s"]))
        ));
    }
    if !cap["sail"].is_null() {
        systems.push("a sail".into());
    }
    if !cap["tether"].is_null() {
        systems.push("an electrodynamic tether".into());
    }
    h.push_str(&format!(
        "<h1>Can this propulsion system fly them?</h1>\n<p>kappa {} screened {} candidate{} against {} on {} kg{}.</p>\n",
        escape(report["version"].as_str().unwrap_or("")),
        candidates.len(),
        if candidates.len() == 1 { "" } else { "s" },
        if systems.is_empty() { "no propulsion".to_string() } else { systems.join(" and ") },
        escape(&exact(&cap["mass_kg"])),
        cap["dv_budget_km_s"]
            .as_f64()
            .map(|b| format!(", a delta-V budget of {b} km/s"))
            .unwrap_or_default(),
    ));
    h.push_str(&format!(
        "<div class=\"answer\"><b>{} of {} feasible</b>; {} infeasible; {} could not be screened.</div>\n",
        summary["feasible"], summary["candidates"], summary["infeasible"], summary["errors"]
    ));
    h.push_str("<h2>Verdicts</h2>\n<table>\n");
    h.push_str(&header(&[
        "candidate",
        "verdict",
        "margin",
        "worst ratio",
        "at",
        "delta-V (km/s)",
        "budget left (km/s)",
        "infeasible intervals",
        "worst interval",
    ]));
    for c in &candidates {
        let verdict = c["verdict"].as_str().unwrap_or("");
        let word = match verdict {
            "feasible" => "<span class=\"ok\">feasible</span>".to_string(),
            "infeasible" => "<span class=\"warn\">infeasible</span>".to_string(),
            _ => format!(
                "<span class=\"warn\">error</span>: {}",
                escape(c["error"].as_str().unwrap_or(""))
            ),
        };
        let worst = worst_interval(c).map(|i| {
            let span = num(&i["stop_s"])
                .zip(num(&i["start_s"]))
                .map(|(b, a)| b - a);
            format!(
                "{} to {} ({} s), {}, worst ratio {}",
                epoch_short(i["start_epoch"].as_str().unwrap_or("")),
                epoch_short(i["stop_epoch"].as_str().unwrap_or("")),
                fixed(span, 1),
                escape(i["cause"].as_str().unwrap_or("")),
                i["worst_ratio"]
                    .as_f64()
                    .map(|r| format!("{r:.4}"))
                    .unwrap_or_else(|| "infinite".into())
            )
        });
        h.push_str(&row(&[
            (false, escape(c["name"].as_str().unwrap_or(""))),
            (false, word),
            (true, fixed(num(&c["margin"]), 4)),
            (
                true,
                if verdict == "error" {
                    String::new()
                } else {
                    c["worst_ratio"]
                        .as_f64()
                        .map(|r| format!("{r:.4}"))
                        .unwrap_or_else(|| "direction".into())
                },
            ),
            (false, epoch_short(c["worst_epoch"].as_str().unwrap_or(""))),
            (true, fixed(num(&c["delta_v_km_s"]), 6)),
            (true, fixed(num(&c["dv_margin_km_s"]), 6)),
            (
                true,
                c["infeasible_intervals"]
                    .as_array()
                    .map(|v| v.len().to_string())
                    .unwrap_or_default(),
            ),
            (false, worst.unwrap_or_default()),
        ]));
    }
    h.push_str("</table>\n");
    h.push_str(&exact_table(
        &candidates,
        &[
            "name",
            "verdict",
            "margin",
            "worst_ratio",
            "worst_epoch",
            "delta_v_km_s",
            "dv_margin_km_s",
            "magnitude_ratio",
        ],
        "Verdicts",
    ));
    h.push_str("<h2>Demand against capability</h2>\n");
    if more > 0 {
        h.push_str(&format!(
            "<p>The {} tightest candidates; {more} more are in the table only.</p>\n",
            plots.len()
        ));
    }
    for (name, svg) in plots {
        let body = svg.find("<svg").map(|i| &svg[i..]).unwrap_or(svg);
        h.push_str(&format!(
            "<figure>{body}<figcaption>{}</figcaption></figure>\n",
            escape(name)
        ));
    }
    h.push_str("<h2>Settings</h2>\n<details><summary>the capability and every setting (the JSON report's)</summary><pre>");
    h.push_str(&escape(
        &serde_json::to_string_pretty(&serde_json::json!({
            "capability": cap,
            "settings": report["settings"],
        }))
        .unwrap_or_default(),
    ));
    h.push_str("</pre></details>\n");
    h.push_str(&provenance_html(
        report["inputs"].as_array(),
        &report["provenance"]["command_line"],
        report["version"].as_str().unwrap_or(""),
        false,
        "",
    ));
    h.push_str("</body></html>\n");
    h
}

/// The provenance section: the inputs (role, path, with `format` their format, sha256),
/// the command line (`command_line`, an array of words) and the version, `tail` after it.
fn provenance_html(
    inputs: Option<&Vec<Value>>,
    command_line: &Value,
    version: &str,
    format: bool,
    tail: &str,
) -> String {
    let mut h = String::from("<h2>Provenance</h2>\n<table>\n");
    let names: &[&str] = if format {
        &["role", "path", "format", "sha256"]
    } else {
        &["role", "path", "sha256"]
    };
    h.push_str(&header(names));
    let code =
        |i: &Value, key: &str| format!("<code>{}</code>", escape(i[key].as_str().unwrap_or("")));
    for i in inputs.into_iter().flatten() {
        let mut cells = vec![
            (false, escape(i["role"].as_str().unwrap_or(""))),
            (false, code(i, "path")),
        ];
        if format {
            cells.push((false, escape(i["format"].as_str().unwrap_or(""))));
        }
        cells.push((false, code(i, "sha256")));
        h.push_str(&row(&cells));
    }
    let line: Vec<&str> = command_line
        .as_array()
        .map(|v| v.iter().filter_map(Value::as_str).collect())
        .unwrap_or_default();
    h.push_str(&format!(
        "</table>\n<p>Command line: <code>{}</code><br>kappa {}{tail}.</p>\n",
        escape(&line.join(" ")),
        escape(version)
    ));
    h
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn epochs_read_to_a_tenth_of_a_second() {
        assert_eq!(
            epoch_short("2024-03-01T00:50:01.257592148 UTC"),
            "2024-03-01 00:50:01.2 UTC"
        );
        assert_eq!(
            epoch_short("2024-03-01T00:50:01.999 GPS"),
            "2024-03-01 00:50:01.9 GPS"
        );
        assert_eq!(
            epoch_short("2024-03-01T00:50:01 TT"),
            "2024-03-01 00:50:01.0 TT"
        );
    }

    #[test]
    fn a_value_reads_to_two_digits_of_its_sigma() {
        assert_eq!(with_sigma(Some(1002.8411), Some(3.6288), 4), "1002.8 ± 3.6");
        assert_eq!(
            with_sigma(Some(0.6001644), Some(9.8e-6), 4),
            "0.6001644 ± 0.0000098"
        );
        // Beyond 9 decimals: scientific, never a sigma printed as zero.
        assert_eq!(
            with_sigma(Some(1.234e-6), Some(3e-11), 4),
            "1.234e-6 ± 3.0e-11"
        );
        assert_eq!(with_sigma(Some(0.5), None, 2), "0.50 ± ");
    }

    #[test]
    fn escaping_leaves_no_markup() {
        assert_eq!(
            escape("<a href=\"x\">&'"),
            "&lt;a href=&quot;x&quot;&gt;&amp;&#39;"
        );
    }

    #[test]
    fn the_page_holds_the_exact_numbers_and_no_external_resource() {
        let report = serde_json::json!({
            "tool": {"name": "kappa", "version": "0.1.0"},
            "command_line": ["kappa", "analyze", "a<b>.csv"],
            "inputs": [{"role": "ephemeris", "path": "a<b>.csv", "format": "csv", "sha256": "ab", "object": "sat"}],
            "arcs": [{"samples": 10, "start_s": 0.0, "stop_s": 3600.0, "start_epoch": "2024-03-01T00:00:00.000 UTC"}],
            "mode": "reference-orbit", "frame": {"analysis": "EME2000"}, "model": "two-body",
            "settings": {"model_choice": {"requested": "auto", "reason": "declared"}, "detect": {"false_alarm": 0.001}, "attribution_level": 0.001},
            "manoeuvres": [{"arc": 0, "delta_v_km_s": 0.0005997723052342741, "p_value": 0.0, "direction_rtn": [1.0, 0.0, 0.0]}],
            "attribution": [], "residual": [{"position_rms_km": 0.001}], "outputs": ["accel.csv"],
        });
        let page = analysis_html(&report, &[("accel_rtn.svg", "<?xml?><svg></svg>")]);
        assert!(page.contains("0.0005997723052342741"));
        assert!(page.contains("0.5998 ± "));
        assert!(page.contains("a&lt;b&gt;.csv") && !page.contains("a<b>.csv"));
        assert!(
            !page.contains("http://") && !page.contains("https://") && !page.contains("<script")
        );
        assert!(page.contains("<svg></svg>") && !page.contains("<?xml"));
    }
}
