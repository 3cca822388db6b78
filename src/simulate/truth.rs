//! The true burns of a scenario and the truth file read back.
//!
//! A burn is a thrust arc (`[[hidden]] type = "thrust"`) or a windowed constant acceleration
//! (`type = "constant-accel"` with `start_s` or `stop_s`), on from `start_s` (inclusive) to
//! `stop_s` (exclusive) as the force models apply them, clipped to the simulated span.
//! `kappa simulate --truth` writes them as comment lines before the `t,ax,ay,az` header,
//! a count line first, so that a file with no burns says so:
//!
//! ```text
//! # burns: 1
//! # burn 0: force=thrust start_s=3600 stop_s=14400 delta_v_km_s=0.0021 mean_accel_km_s2=1.9e-7 frame=rtn direction=0,1,0 thrust_n=0.1 isp_s=1500
//! ```
//!
//! Numbers are shortest round-trip decimals (exact). `delta_v_km_s` is the exact integral of
//! |a| over the burn: for a thrust arc T/m(t) with the mass falling linearly at T/(Isp g0)
//! (the rocket equation, Isp g0 ln(m0/m1)), for a constant acceleration |a| times the
//! duration; `mean_accel_km_s2` is that over the duration. [`read_truth`] reads the file
//! back: the `t,ax,ay,az` columns (others ignored) and the burns (None for a file without
//! burn lines, as written before they were added).

use std::path::Path;

use nalgebra::Vector3;
use serde::Serialize;

use super::{Hidden, Prepared};
use crate::dynamics::G0;
use crate::dynamics::local::LocalFrame;
use crate::dynamics::nongrav::ThrustArc;
use crate::input::{Column, CsvTable, InputError, InputErrorKind};

/// One true burn.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TruthBurn {
    /// `thrust` or `constant-accel` (None when the file does not say).
    pub force: Option<String>,
    /// On from `start_s` (inclusive) to `stop_s` (exclusive), s in the truth file's `t`.
    pub start_s: f64,
    pub stop_s: f64,
    /// The integral of |a| over the burn, km/s (None when the file does not say).
    pub delta_v_km_s: Option<f64>,
    /// `delta_v_km_s` over the duration, km/s^2.
    pub mean_accel_km_s2: Option<f64>,
    /// The local frame of the direction (`rtn`, `vnc`, `inertial`) and the unit direction.
    pub frame: Option<String>,
    pub direction: Option<[f64; 3]>,
    /// For a thrust arc: its thrust (N) and specific impulse (s; None: no mass flow).
    pub thrust_n: Option<f64>,
    pub isp_s: Option<f64>,
}

fn frame_name(f: LocalFrame) -> &'static str {
    match f {
        LocalFrame::Rtn => "rtn",
        LocalFrame::Vnc => "vnc",
        LocalFrame::Inertial => "inertial",
    }
}

/// The mass flow of one thrust arc, kg/s (negative), as `Thrust::mass_rate` has it.
fn arc_rate(a: &ThrustArc) -> f64 {
    match a.isp_s {
        Some(isp) if isp.is_finite() && isp > 0.0 => -a.thrust_n / (isp * G0),
        _ => 0.0,
    }
}

/// The arc of a thrust model active at `t` (the first that holds it, as the model applies
/// them).
fn active(arcs: &[ThrustArc], t: f64) -> Option<usize> {
    arcs.iter().position(|a| t >= a.start_s && t < a.stop_s)
}

/// The mass history of a scenario's thrust models: piecewise linear between the arcs' edges.
struct MassHistory<'a> {
    models: Vec<&'a [ThrustArc]>,
    mass0_kg: f64,
    /// Every edge of every arc, sorted.
    edges: Vec<f64>,
}

impl MassHistory<'_> {
    /// The total mass flow at `t`, kg/s.
    fn rate(&self, t: f64) -> f64 {
        self.models
            .iter()
            .filter_map(|arcs| active(arcs, t).map(|k| arc_rate(&arcs[k])))
            .sum()
    }

    /// The pieces of [a, b] between consecutive edges.
    fn pieces(&self, a: f64, b: f64) -> Vec<(f64, f64)> {
        let mut cuts = vec![a];
        cuts.extend(self.edges.iter().copied().filter(|&e| e > a && e < b));
        cuts.push(b);
        cuts.windows(2).map(|w| (w[0], w[1])).collect()
    }

    /// The mass at `t` >= 0, kg (the simulation starts at 0 with the scenario's mass).
    fn mass(&self, t: f64) -> f64 {
        self.pieces(0.0, t.max(0.0))
            .iter()
            .map(|&(a, b)| self.rate(0.5 * (a + b)) * (b - a))
            .sum::<f64>()
            + self.mass0_kg
    }

    /// The integral of T/m(t) over [a, b] while arc `k` of model `model` is the active one,
    /// km/s.
    fn delta_v(&self, model: usize, k: usize, a: f64, b: f64) -> f64 {
        let arcs = self.models[model];
        let thrust_km = arcs[k].thrust_n * 1e-3;
        self.pieces(a, b)
            .iter()
            .filter(|&&(p, q)| active(arcs, 0.5 * (p + q)) == Some(k))
            .map(|&(p, q)| {
                let (m, rate) = (self.mass(p), self.rate(0.5 * (p + q)));
                // Integral of dt / (m + rate (t - p)) over [p, q].
                let integral = if rate == 0.0 {
                    (q - p) / m
                } else {
                    ((m + rate * (q - p)) / m).ln() / rate
                };
                thrust_km * integral
            })
            .sum()
    }
}

/// The burns of a prepared scenario over the simulated span [0, `end_s`], in the order the
/// scenario lists them; burns outside the span and burns of zero acceleration are left out.
pub fn burns(p: &Prepared, end_s: f64) -> Vec<TruthBurn> {
    let thrusts: Vec<&[ThrustArc]> = p
        .scenario
        .hidden
        .iter()
        .filter_map(|h| match h {
            Hidden::Thrust { arcs } => Some(arcs.as_slice()),
            _ => None,
        })
        .collect();
    let mut edges: Vec<f64> = thrusts
        .iter()
        .flat_map(|arcs| arcs.iter().flat_map(|a| [a.start_s, a.stop_s]))
        .collect();
    edges.sort_by(f64::total_cmp);
    let history = MassHistory {
        models: thrusts,
        mass0_kg: p.scenario.mass_kg,
        edges,
    };
    let clip = |start: f64, stop: f64| {
        let (a, b) = (start.max(0.0), stop.min(end_s));
        (a < b).then_some((a, b))
    };
    let mut out = Vec::new();
    let mut model = 0;
    for h in &p.scenario.hidden {
        match h {
            Hidden::Thrust { arcs } => {
                for (k, arc) in arcs.iter().enumerate() {
                    let Some((a, b)) = clip(arc.start_s, arc.stop_s) else {
                        continue;
                    };
                    if arc.thrust_n <= 0.0 {
                        continue;
                    }
                    let dv = history.delta_v(model, k, a, b);
                    let finite = dv.is_finite().then_some(dv);
                    out.push(TruthBurn {
                        force: Some("thrust".into()),
                        start_s: a,
                        stop_s: b,
                        delta_v_km_s: finite,
                        mean_accel_km_s2: finite.map(|dv| dv / (b - a)),
                        frame: Some(frame_name(arc.frame).into()),
                        direction: Some(Vector3::from(arc.direction).normalize().into()),
                        thrust_n: Some(arc.thrust_n),
                        isp_s: arc.isp_s.filter(|x| x.is_finite()),
                    });
                }
                model += 1;
            }
            Hidden::ConstantAccel(c) if c.start_s.is_some() || c.stop_s.is_some() => {
                let acc = Vector3::from(c.accel_km_s2);
                let start = c.start_s.unwrap_or(f64::NEG_INFINITY);
                let stop = c.stop_s.unwrap_or(f64::INFINITY);
                let Some((a, b)) = clip(start, stop) else {
                    continue;
                };
                if acc.norm() == 0.0 {
                    continue;
                }
                out.push(TruthBurn {
                    force: Some("constant-accel".into()),
                    start_s: a,
                    stop_s: b,
                    delta_v_km_s: Some(acc.norm() * (b - a)),
                    mean_accel_km_s2: Some(acc.norm()),
                    frame: Some(frame_name(c.frame).into()),
                    direction: Some(acc.normalize().into()),
                    thrust_n: None,
                    isp_s: None,
                });
            }
            _ => {}
        }
    }
    out
}

/// The comment lines of the burns (without the leading `# `): the count, then one per burn.
pub fn burn_lines(burns: &[TruthBurn]) -> Vec<String> {
    let mut b = ryu::Buffer::new();
    let mut num = |x: f64| b.format(x).to_string();
    let mut out = vec![format!("burns: {}", burns.len())];
    for (k, burn) in burns.iter().enumerate() {
        let mut line = format!("burn {k}:");
        if let Some(f) = &burn.force {
            line.push_str(&format!(" force={f}"));
        }
        line.push_str(&format!(
            " start_s={} stop_s={}",
            num(burn.start_s),
            num(burn.stop_s)
        ));
        for (key, v) in [
            ("delta_v_km_s", burn.delta_v_km_s),
            ("mean_accel_km_s2", burn.mean_accel_km_s2),
        ] {
            if let Some(v) = v {
                line.push_str(&format!(" {key}={}", num(v)));
            }
        }
        if let Some(f) = &burn.frame {
            line.push_str(&format!(" frame={f}"));
        }
        if let Some(d) = burn.direction {
            line.push_str(&format!(
                " direction={},{},{}",
                num(d[0]),
                num(d[1]),
                num(d[2])
            ));
        }
        for (key, v) in [("thrust_n", burn.thrust_n), ("isp_s", burn.isp_s)] {
            if let Some(v) = v {
                line.push_str(&format!(" {key}={}", num(v)));
            }
        }
        out.push(line);
    }
    out
}

/// One sample of a truth file.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthSample {
    pub t_s: f64,
    /// The hidden acceleration, km/s^2.
    pub a: [f64; 3],
    /// Its 1-based line in the file.
    pub line: usize,
}

/// A truth file read back.
#[derive(Debug, Clone, PartialEq)]
pub struct Truth {
    pub samples: Vec<TruthSample>,
    /// The true burns; None when the file has no `# burns:` or `# burn` line.
    pub burns: Option<Vec<TruthBurn>>,
}

const TRUTH_FILE: &str = "a truth file written by `kappa simulate --truth` (t,ax,ay,az)";

/// Reads a truth file (`path` names it in messages): the columns `t,ax,ay,az` and the burn
/// lines. Every problem is a located error.
pub fn read_truth(path: &Path, text: &str) -> Result<Truth, InputError> {
    let table = CsvTable::new(path, text, TRUTH_FILE)?;
    let t = table.require("t", TRUTH_FILE)?;
    let ax = table.require("ax", TRUTH_FILE)?;
    let ay = table.require("ay", TRUTH_FILE)?;
    let az = table.require("az", TRUTH_FILE)?;
    let mut samples = Vec::new();
    table.for_each_row(|r| -> Result<(), InputError> {
        samples.push(TruthSample {
            t_s: r.number(t)?,
            a: [r.number(ax)?, r.number(ay)?, r.number(az)?],
            line: r.line(),
        });
        Ok(())
    })?;
    let mut count: Option<(usize, usize)> = None;
    let mut burns = Vec::new();
    for &(line, c) in table.comments() {
        if let Some(n) = c.strip_prefix("burns:") {
            let n = n.trim().parse::<usize>().map_err(|_| {
                comment_error(path, line, c, "`burns: N`, N the number of burn lines")
            })?;
            count = Some((n, line));
        } else if let Some(rest) = c.strip_prefix("burn ") {
            burns.push(parse_burn(path, line, c, rest)?);
        }
    }
    let burns = match count {
        Some((n, line)) if n != burns.len() => {
            return Err(comment_error(
                path,
                line,
                &format!("burns: {n}"),
                format!(
                    "as many `# burn` lines as the count says (the file has {})",
                    burns.len()
                ),
            ));
        }
        None if burns.is_empty() => None,
        _ => Some(burns),
    };
    Ok(Truth { samples, burns })
}

fn comment_error(path: &Path, line: usize, text: &str, expected: impl Into<String>) -> InputError {
    InputError::new(
        InputErrorKind::Malformed,
        path,
        line,
        Some(Column::At {
            column: 1,
            name: "# burn".into(),
        }),
        text,
        expected,
    )
}

/// One `# burn K: key=value ...` line (`rest` after `burn `).
fn parse_burn(path: &Path, line: usize, text: &str, rest: &str) -> Result<TruthBurn, InputError> {
    let expected = "`burn K: start_s=S stop_s=S [delta_v_km_s=X] [mean_accel_km_s2=X] [force=NAME] [frame=NAME] [direction=X,Y,Z] [thrust_n=X] [isp_s=X]` with finite numbers and stop_s > start_s";
    let bad = || comment_error(path, line, text, expected);
    let (_index, pairs) = rest.split_once(':').ok_or_else(bad)?;
    let mut burn = TruthBurn {
        force: None,
        start_s: f64::NAN,
        stop_s: f64::NAN,
        delta_v_km_s: None,
        mean_accel_km_s2: None,
        frame: None,
        direction: None,
        thrust_n: None,
        isp_s: None,
    };
    let number = |v: &str| {
        v.parse::<f64>()
            .ok()
            .filter(|x| x.is_finite())
            .ok_or_else(bad)
    };
    for pair in pairs.split_whitespace() {
        let (k, v) = pair.split_once('=').ok_or_else(bad)?;
        match k {
            "start_s" => burn.start_s = number(v)?,
            "stop_s" => burn.stop_s = number(v)?,
            "delta_v_km_s" => burn.delta_v_km_s = Some(number(v)?),
            "mean_accel_km_s2" => burn.mean_accel_km_s2 = Some(number(v)?),
            "thrust_n" => burn.thrust_n = Some(number(v)?),
            "isp_s" => burn.isp_s = Some(number(v)?),
            "force" => burn.force = Some(v.to_string()),
            "frame" => burn.frame = Some(v.to_string()),
            "direction" => {
                let d: Vec<f64> = v.split(',').map(number).collect::<Result<_, _>>()?;
                burn.direction = Some(d.try_into().map_err(|_| bad())?);
            }
            // Keys of later versions are skipped.
            _ => {}
        }
    }
    if burn.start_s.is_finite() && burn.stop_s.is_finite() && burn.stop_s > burn.start_s {
        Ok(burn)
    } else {
        Err(bad())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scenario(hidden: &str) -> Prepared {
        let text = format!(
            r#"
name = "t"
epoch = "2024-03-01T00:00:00 UTC"
span_s = 1000.0
step_s = 10.0
mass_kg = 500.0
[initial.cartesian]
position_km = [7000.0, 0.0, 0.0]
velocity_km_s = [0.0, 7.5, 0.0]
{hidden}
"#
        );
        super::super::Scenario::parse(Path::new("t.toml"), &text).unwrap()
    }

    #[test]
    fn delta_v_is_the_rocket_equation_and_mass_carries_between_burns() {
        let p = scenario(
            r#"[[hidden]]
type = "thrust"
arcs = [{ start_s = 100.0, stop_s = 300.0, thrust_n = 0.5, isp_s = 300.0, frame = "rtn", direction = [0.0, 2.0, 0.0] },
        { start_s = 500.0, stop_s = 2000.0, thrust_n = 1.0, frame = "inertial", direction = [1.0, 0.0, 0.0] }]
[[hidden]]
type = "constant-accel"
frame = "rtn"
accel_km_s2 = [0.0, 3e-7, 4e-7]
start_s = -50.0
stop_s = 50.0
[[hidden]]
type = "constant-accel"
frame = "rtn"
accel_km_s2 = [1e-9, 0.0, 0.0]
"#,
        );
        let b = burns(&p, 1000.0);
        assert_eq!(b.len(), 3, "{b:#?}");
        // Burn 0: m1 = m0 - T/(Isp g0) * 200 s; dv = Isp g0 ln(m0/m1) (km/s).
        let (m0, rate) = (500.0, 0.5 / (300.0 * G0));
        let m1 = m0 - rate * 200.0;
        let dv0 = 300.0 * G0 * 1e-3 * (m0 / m1).ln();
        assert!((b[0].delta_v_km_s.unwrap() - dv0).abs() < 1e-15 * dv0.max(1.0));
        assert_eq!(b[0].direction, Some([0.0, 1.0, 0.0]));
        assert_eq!((b[0].start_s, b[0].stop_s), (100.0, 300.0));
        // Burn 1, clipped to the span, no mass flow: T / m1 * 500 s with the mass burn 0 left.
        assert_eq!((b[1].start_s, b[1].stop_s), (500.0, 1000.0));
        let dv1 = 1.0e-3 / m1 * 500.0;
        assert!((b[1].delta_v_km_s.unwrap() - dv1).abs() < 1e-14 * dv1);
        // The windowed constant acceleration, clipped at 0; the unwindowed one is no burn.
        assert_eq!((b[2].start_s, b[2].stop_s), (0.0, 50.0));
        assert!((b[2].delta_v_km_s.unwrap() - 5e-7 * 50.0).abs() < 1e-20);
        assert_eq!(b[2].force.as_deref(), Some("constant-accel"));
    }

    #[test]
    fn burn_lines_read_back_exactly() {
        let p = scenario(
            r#"[[hidden]]
type = "thrust"
arcs = [{ start_s = 100.1, stop_s = 300.0, thrust_n = 0.5, isp_s = 300.0, frame = "vnc", direction = [0.3, 0.4, 0.0] }]
"#,
        );
        let b = burns(&p, 1000.0);
        let mut text: String = burn_lines(&b).iter().map(|l| format!("# {l}\n")).collect();
        text.push_str("t,ax,ay,az\n0,1e-9,0,0\n10,0,0,-2.5e-9\n");
        let t = read_truth(Path::new("truth.csv"), &text).unwrap();
        assert_eq!(t.burns, Some(b));
        assert_eq!(t.samples.len(), 2);
        assert_eq!(t.samples[1].a, [0.0, 0.0, -2.5e-9]);
        assert_eq!(t.samples[1].line, 5);
        // No burns at all is said, and differs from a file that does not say.
        let none = read_truth(Path::new("t"), "# burns: 0\nt,ax,ay,az\n0,0,0,0\n").unwrap();
        assert_eq!(none.burns, Some(vec![]));
        let old = read_truth(Path::new("t"), "# x\nt,ax,ay,az\n0,0,0,0\n").unwrap();
        assert_eq!(old.burns, None);
    }

    #[test]
    fn bad_burn_lines_are_located() {
        for (text, line) in [
            ("# burns: 2\n# burn 0: start_s=1 stop_s=2\nt,ax,ay,az\n", 1),
            ("# burns: x\nt,ax,ay,az\n", 1),
            ("# burns: 1\n# burn 0: start_s=3 stop_s=2\nt,ax,ay,az\n", 2),
            ("# burn 0: start_s=1 stop_s=nan\nt,ax,ay,az\n", 1),
            ("# burn 0: start_s=1\nt,ax,ay,az\n", 1),
            (
                "# burn 0: start_s=1 stop_s=2 direction=1,0\nt,ax,ay,az\n",
                1,
            ),
        ] {
            let e = read_truth(Path::new("t"), text).unwrap_err();
            assert_eq!(e.line, line, "{text}: {e}");
        }
        let e = read_truth(Path::new("t"), "t,ax,ay\n").unwrap_err();
        assert_eq!(e.kind, InputErrorKind::MissingColumn);
    }
}
