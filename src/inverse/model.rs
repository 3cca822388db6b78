//! The model of an analysis: the known forces (gravity, third bodies) and the forces whose
//! parameters every fit estimates (`srp`, `drag`), from one `--model` list; and the list of
//! candidate forces attribution tests.

use crate::dynamics::{self, Dynamics, ModelSpecError};

use super::batch::Empirical;

/// A model list read: the known dynamics and the estimated forces.
pub struct AnalysisModel {
    /// The list as given.
    pub spec: String,
    pub known: Dynamics,
    /// `srp` and `drag` of the list: their area-to-mass ratio is a parameter of every fit.
    pub forced: Vec<Empirical>,
}

impl AnalysisModel {
    /// Reads a model list: gravity and third bodies as [`dynamics::parse_gravity_models`]
    /// reads them, `srp` and `drag` estimated; every force at most once.
    pub fn parse(spec: &str) -> Result<AnalysisModel, ModelSpecError> {
        AnalysisModel::parse_with(spec, None)
    }

    /// [`AnalysisModel::parse`] with the gravity terms from `field` (a `--gravity` file) as
    /// [`dynamics::parse_gravity_models_with`] takes them.
    pub fn parse_with(
        spec: &str,
        field: Option<&dynamics::GravityField>,
    ) -> Result<AnalysisModel, ModelSpecError> {
        let mut gravity = Vec::new();
        let mut forced = Vec::new();
        for raw in spec.split(',').map(str::trim).filter(|x| !x.is_empty()) {
            let m = match raw.to_ascii_lowercase().as_str() {
                "srp" => Empirical::Srp,
                "drag" => Empirical::Drag,
                _ => {
                    gravity.push(raw);
                    continue;
                }
            };
            if forced.contains(&m) {
                return Err(ModelSpecError {
                    text: raw.to_string(),
                    reason: format!(
                        "`{raw}` once: it is estimated in every fit, and twice would count it twice"
                    ),
                });
            }
            forced.push(m);
        }
        let models =
            dynamics::parse_gravity_models_with(&gravity.join(","), field).map_err(|e| {
                ModelSpecError {
                    reason: format!("{} (or srp, drag)", e.reason),
                    ..e
                }
            })?;
        Ok(AnalysisModel {
            spec: spec.to_string(),
            known: Dynamics::new(models),
            forced,
        })
    }
}

/// A list of candidate forces was not understood.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "candidate `{text}`: {reason}; expected constant-rtn, once-per-rev-rtn, srp, drag (comma-separated) or none"
)]
pub struct CandidatesError {
    pub text: String,
    pub reason: &'static str,
}

/// Reads a candidate list: names of [`Empirical::ALL`], comma-separated, each once; or
/// `none`.
pub fn parse_candidates(text: &str) -> Result<Vec<Empirical>, CandidatesError> {
    if text.trim() == "none" {
        return Ok(Vec::new());
    }
    let mut out: Vec<Empirical> = Vec::new();
    for c in text.split(',').map(str::trim).filter(|x| !x.is_empty()) {
        let m = Empirical::ALL
            .into_iter()
            .find(|m| m.name() == c)
            .ok_or_else(|| CandidatesError {
                text: c.to_string(),
                reason: "not a candidate force",
            })?;
        if out.contains(&m) {
            return Err(CandidatesError {
                text: c.to_string(),
                reason: "each candidate force once",
            });
        }
        out.push(m);
    }
    Ok(out)
}
