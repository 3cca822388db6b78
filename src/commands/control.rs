//! `kappa control`: the forward engine: a scenario's constraints flown with the fundamental
//! equation, the trajectory and its control history written together.

use std::fmt;
use std::path::PathBuf;

use super::guard_outputs;
use crate::control::{self, Controlled};
use crate::ephemeris;
use crate::error::Error;
use crate::output::{self, Filler, OutputError};
use crate::report;
use crate::simulate as sim;

/// Settings of `control`.
#[derive(Debug, Clone)]
pub struct Settings {
    pub scenario: PathBuf,
    /// The controlled trajectory (kappa CSV).
    pub out: PathBuf,
    /// The control history.
    pub control: PathBuf,
    /// A folder for the plots.
    pub plot: Option<PathBuf>,
    /// The trajectory written as observed: this 1-sigma (km) of Gaussian noise on each
    /// position coordinate, velocities left out. Default 0.
    pub noise_km: f64,
    /// Seed of that noise (ChaCha8). Default 1.
    pub seed: u64,
    /// The plots' acceleration unit and PNG renderings (`--units`, `--plot-format`).
    pub display: report::Display,
}

/// What `control` flew: one body, or a `[formation]` as one stacked system.
pub enum Flown {
    Body(Box<Controlled>),
    Formation(Box<control::formation::FormationRun>),
}

/// What `control` did.
pub struct ControlRun {
    pub out: PathBuf,
    pub control: PathBuf,
    pub flown: Flown,
    pub to_stdout: bool,
    /// With a tether actuator, where it fell short of the demand.
    pub tether: Option<control::TetherShortfall>,
}

impl fmt::Display for ControlRun {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let run = match &self.flown {
            Flown::Body(run) => run,
            Flown::Formation(run) => {
                return writeln!(
                    f,
                    "wrote {} and {}: {} states of {} bodies\n{run}",
                    self.out.display(),
                    self.control.display(),
                    run.t_s.len(),
                    run.bodies.len()
                );
            }
        };
        let worst = run.residual.iter().copied().fold(0.0, f64::max);
        writeln!(
            f,
            "wrote {} and {}: {} states, delta-V {:.6} km/s, largest constraint residual {:.3e}",
            self.out.display(),
            self.control.display(),
            run.ephemeris.len(),
            run.delta_v_km_s.last().copied().unwrap_or(0.0),
            worst
        )?;
        for ph in &run.phases {
            writeln!(f, "  {ph}")?;
        }
        for note in &run.notes {
            writeln!(f, "  {note}")?;
        }
        for d in &run.drift {
            writeln!(f, "  {d}")?;
        }
        if let Some(t) = self.tether {
            writeln!(f, "  {t}")?;
        }
        Ok(())
    }
}

/// Checks the outputs, flies the scenario and writes the trajectory, the control history
/// and the plots together.
pub fn run(s: &Settings) -> Result<ControlRun, Error> {
    if !(s.noise_km >= 0.0 && s.noise_km.is_finite()) {
        return Err(sim::SimulateError::Setting {
            quantity: "position noise sigma (km)",
            value: s.noise_km,
            expected: "a finite sigma >= 0",
        }
        .into());
    }
    let mut outputs = vec![s.out.clone(), s.control.clone()];
    if let Some(dir) = &s.plot {
        match std::fs::metadata(dir) {
            // An existing plot folder: its files must not clash with the other outputs. (A
            // folder still to be created holds no other output: those need their folder.)
            Ok(m) if m.is_dir() => {
                outputs.extend(report::control_plots::NAMES.iter().map(|n| dir.join(n)));
                if s.display.png {
                    outputs.extend(
                        report::control_plots::NAMES
                            .iter()
                            .map(|n| dir.join(n).with_extension("png")),
                    );
                }
            }
            Ok(_) => return Err(OutputError::NotAFolder { path: dir.clone() }.into()),
            Err(_) => {}
        }
    }
    let to_stdout = guard_outputs(
        &outputs.iter().map(PathBuf::as_path).collect::<Vec<_>>(),
        std::slice::from_ref(&s.scenario),
    )?;
    let text = crate::input::read_input_text(&s.scenario, "a control scenario (TOML)")?;
    // A formation is told by its table alone: the one-body path parses the scenario itself
    // (and a document that is not TOML gets its located error there).
    if text
        .parse::<toml::Table>()
        .is_ok_and(|t| t.contains_key("formation"))
    {
        return formation(s, &text, to_stdout);
    }
    let run = control::run_controlled(&s.scenario, &text)?;
    let written = sim::observed(&run.ephemeris, s.noise_km, s.seed)?;
    let eph = std::slice::from_ref(&written);
    let (out, ctl) = (s.out.clone(), s.control.clone());
    let run_ref = &run;
    let mut files: Vec<(PathBuf, Filler<'_>)> = vec![
        (
            out.clone(),
            Box::new(move |f| ephemeris::csv::write(f, eph, &out)),
        ),
        (
            ctl.clone(),
            Box::new(move |f| control::write_control(f, run_ref, &ctl)),
        ),
    ];
    if let Some(dir) = &s.plot {
        std::fs::create_dir_all(dir).map_err(|source| OutputError::Io {
            path: dir.clone(),
            source,
        })?;
        for (path, svg) in report::control_plots::control_plots(&run, dir, s.display.units)? {
            if s.display.png {
                let png = path.with_extension("png");
                files.push(output::bytes_file(&png, report::raster::png(&svg, &png)?));
            }
            files.push(output::text_file(&path, svg));
        }
    }
    output::write_atomic_all(files)?;
    Ok(ControlRun {
        out: s.out.clone(),
        control: s.control.clone(),
        tether: run.tether_shortfall(),
        flown: Flown::Body(Box::new(run)),
        to_stdout,
    })
}

/// A `[formation]` scenario: flown as one stacked system, its trajectory and control
/// history written together (no plots or noise yet: refused rather than ignored).
fn formation(s: &Settings, text: &str, to_stdout: bool) -> Result<ControlRun, Error> {
    let refuse = |found: &str, expected: &str| -> Error {
        control::ControlError::Scenario(Box::new(crate::input::InputError::new(
            crate::input::InputErrorKind::Unsupported,
            &s.scenario,
            0,
            None,
            found,
            expected,
        )))
        .into()
    };
    if s.plot.is_some() {
        return Err(refuse(
            "--plot with a [formation]",
            "no --plot: a formation's plots are not built yet",
        ));
    }
    if s.noise_km != 0.0 {
        return Err(refuse(
            "--noise-km with a [formation]",
            "no --noise-km: a formation's trajectory is written exact",
        ));
    }
    let prepared = sim::Scenario::parse(&s.scenario, text)?;
    let run = control::formation::run(&prepared, &s.scenario, text)?;
    let epoch = prepared.scenario.epoch.clone();
    let run_ref = &run;
    let (out, ctl) = (s.out.clone(), s.control.clone());
    let io = |path: PathBuf| move |source| OutputError::Io { path, source };
    let files: Vec<(PathBuf, Filler<'_>)> = vec![
        (
            out.clone(),
            Box::new(move |f| {
                control::formation::write_trajectory(f, run_ref, &epoch).map_err(io(out))
            }),
        ),
        (
            ctl.clone(),
            Box::new(move |f| control::formation::write_control(f, run_ref).map_err(io(ctl))),
        ),
    ];
    output::write_atomic_all(files)?;
    Ok(ControlRun {
        out: s.out.clone(),
        control: s.control.clone(),
        tether: None,
        flown: Flown::Formation(Box::new(run)),
        to_stdout,
    })
}
