//! Clarabel as the screen runs it: the settings of every block program (stated once here,
//! validated, written into the screen report) and the status a solve ends with, as kappa's
//! own types.

use serde::Serialize;

use super::FeasibilityError;

/// The settings of every Clarabel program of a screening run. [`ClarabelSettings::DEFAULT`]
/// states the defaults; [`ClarabelSettings::validate`] checks a value before a run.
///
/// The tolerances apply to the program scaled to O(1) (each sample divided by its reference
/// acceleration, `super::program`). Iterative refinement of the KKT solves is not a
/// setting: the first solve of a block runs without it (fast), and a block whose solution
/// fails the check in physical units, or whose solve fails, is solved again with it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ClarabelSettings {
    /// Interior-point iterations per program, at least 1. Default 100.
    pub max_iter: u32,
    /// Primal and dual feasibility tolerance, in (0, 1). Default 1e-8 (Clarabel's).
    pub tol_feas: f64,
    /// Absolute duality-gap tolerance, in (0, 1). Default 1e-8 (Clarabel's).
    pub tol_gap_abs: f64,
    /// Relative duality-gap tolerance, in (0, 1). Default 1e-8 (Clarabel's).
    pub tol_gap_rel: f64,
    /// Clarabel's presolve. Default false.
    pub presolve: bool,
}

impl ClarabelSettings {
    /// The defaults: 100 iterations, Clarabel's tolerances of 1e-8, no presolve.
    pub const DEFAULT: ClarabelSettings = ClarabelSettings {
        max_iter: 100,
        tol_feas: 1e-8,
        tol_gap_abs: 1e-8,
        tol_gap_rel: 1e-8,
        presolve: false,
    };

    /// The settings, or the first one out of its range.
    pub fn validate(&self) -> Result<(), FeasibilityError> {
        if self.max_iter == 0 {
            return Err(FeasibilityError::SolverSetting {
                setting: "max_iter",
                value: 0.0,
                expected: "at least 1 iteration",
            });
        }
        for (setting, value) in [
            ("tol_feas", self.tol_feas),
            ("tol_gap_abs", self.tol_gap_abs),
            ("tol_gap_rel", self.tol_gap_rel),
        ] {
            if value.is_nan() || value <= 0.0 || value >= 1.0 {
                return Err(FeasibilityError::SolverSetting {
                    setting,
                    value,
                    expected: "a tolerance in (0, 1)",
                });
            }
        }
        Ok(())
    }

    /// Clarabel's settings for one program, with iterative refinement when `accurate`.
    pub(crate) fn to_clarabel(self, accurate: bool) -> clarabel::solver::DefaultSettings<f64> {
        clarabel::solver::DefaultSettingsBuilder::default()
            .verbose(false)
            .max_iter(self.max_iter)
            .tol_feas(self.tol_feas)
            .tol_gap_abs(self.tol_gap_abs)
            .tol_gap_rel(self.tol_gap_rel)
            .presolve_enable(self.presolve)
            .iterative_refinement_enable(accurate)
            .build()
            .expect("validated clarabel settings")
    }
}

impl Default for ClarabelSettings {
    fn default() -> Self {
        ClarabelSettings::DEFAULT
    }
}

/// How a Clarabel solve ended (clarabel's `SolverStatus`). It displays as Clarabel names
/// it (`MaxIterations`, `NumericalError`, ...), which is how the screen's messages have
/// always spelled it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum ClarabelStatus {
    /// The solver has not run (also: a block with nothing to solve).
    Unsolved,
    Solved,
    /// A certificate of primal infeasibility.
    PrimalInfeasible,
    DualInfeasible,
    /// Solved to Clarabel's reduced accuracy.
    AlmostSolved,
    AlmostPrimalInfeasible,
    AlmostDualInfeasible,
    /// The iteration limit ([`ClarabelSettings::max_iter`]) was reached.
    MaxIterations,
    MaxTime,
    NumericalError,
    InsufficientProgress,
    CallbackTerminated,
}

impl ClarabelStatus {
    /// Clarabel's name of the status.
    pub fn name(self) -> &'static str {
        match self {
            ClarabelStatus::Unsolved => "Unsolved",
            ClarabelStatus::Solved => "Solved",
            ClarabelStatus::PrimalInfeasible => "PrimalInfeasible",
            ClarabelStatus::DualInfeasible => "DualInfeasible",
            ClarabelStatus::AlmostSolved => "AlmostSolved",
            ClarabelStatus::AlmostPrimalInfeasible => "AlmostPrimalInfeasible",
            ClarabelStatus::AlmostDualInfeasible => "AlmostDualInfeasible",
            ClarabelStatus::MaxIterations => "MaxIterations",
            ClarabelStatus::MaxTime => "MaxTime",
            ClarabelStatus::NumericalError => "NumericalError",
            ClarabelStatus::InsufficientProgress => "InsufficientProgress",
            ClarabelStatus::CallbackTerminated => "CallbackTerminated",
        }
    }
}

impl std::fmt::Display for ClarabelStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl From<clarabel::solver::SolverStatus> for ClarabelStatus {
    fn from(s: clarabel::solver::SolverStatus) -> Self {
        use clarabel::solver::SolverStatus as S;
        match s {
            S::Unsolved => ClarabelStatus::Unsolved,
            S::Solved => ClarabelStatus::Solved,
            S::PrimalInfeasible => ClarabelStatus::PrimalInfeasible,
            S::DualInfeasible => ClarabelStatus::DualInfeasible,
            S::AlmostSolved => ClarabelStatus::AlmostSolved,
            S::AlmostPrimalInfeasible => ClarabelStatus::AlmostPrimalInfeasible,
            S::AlmostDualInfeasible => ClarabelStatus::AlmostDualInfeasible,
            S::MaxIterations => ClarabelStatus::MaxIterations,
            S::MaxTime => ClarabelStatus::MaxTime,
            S::NumericalError => ClarabelStatus::NumericalError,
            S::InsufficientProgress => ClarabelStatus::InsufficientProgress,
            S::CallbackTerminated => ClarabelStatus::CallbackTerminated,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clarabel::solver::SolverStatus as S;

    /// The status prints as `format!("{status:?}")` of Clarabel's did, which the screen's
    /// error messages carried before kappa had its own type.
    #[test]
    fn status_names_are_clarabels() {
        for s in [
            S::Unsolved,
            S::Solved,
            S::PrimalInfeasible,
            S::DualInfeasible,
            S::AlmostSolved,
            S::AlmostPrimalInfeasible,
            S::AlmostDualInfeasible,
            S::MaxIterations,
            S::MaxTime,
            S::NumericalError,
            S::InsufficientProgress,
            S::CallbackTerminated,
        ] {
            assert_eq!(ClarabelStatus::from(s).to_string(), format!("{s:?}"));
        }
    }

    /// The defaults are Clarabel's own tolerances and build.
    #[test]
    fn defaults_validate_and_match_clarabels_tolerances() {
        let d = ClarabelSettings::default();
        d.validate().unwrap();
        let c = d.to_clarabel(false);
        let theirs = clarabel::solver::DefaultSettings::<f64>::default();
        assert_eq!(
            (c.tol_feas, c.tol_gap_abs, c.tol_gap_rel),
            (theirs.tol_feas, theirs.tol_gap_abs, theirs.tol_gap_rel)
        );
        assert_eq!(
            (c.max_iter, c.presolve_enable, c.verbose),
            (100, false, false)
        );
        let bad = ClarabelSettings {
            tol_feas: f64::NAN,
            ..d
        };
        assert!(matches!(
            bad.validate(),
            Err(FeasibilityError::SolverSetting {
                setting: "tol_feas",
                ..
            })
        ));
    }
}
