//! Where an output came from: the tool and its version, the command and its line, every
//! input with its sha256 and role, and the settings. One type, written into every JSON
//! report; CSV tables carry its first line (`# kappa VERSION what`).

use std::path::Path;

use serde::Serialize;

use crate::dynamics::GravityField;

pub use crate::output::{TOOL, Tool};

/// One input of a run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct InputRecord {
    /// As given (`<stdin>` for standard input).
    pub path: String,
    /// Hex sha256 of its bytes.
    pub sha256: String,
    /// What it was to the run: `ephemeris`, `scenario`, `capability`, `eop`, `template`,
    /// `curvature`, `candidate`.
    pub role: &'static str,
    /// The input's format, when it is an ephemeris.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub format: Option<&'static str>,
    /// The object analysed, when it is an ephemeris.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub object: Option<String>,
}

impl InputRecord {
    /// An input of `role` at `path` with its hash.
    pub fn new(path: &Path, sha256: &str, role: &'static str) -> InputRecord {
        InputRecord {
            path: path.display().to_string(),
            sha256: sha256.to_string(),
            role,
            format: None,
            object: None,
        }
    }
}

/// The input record of a `--gravity` file (role `gravity`); `None` for a field without a file
/// (built in code).
pub fn gravity_input(field: &GravityField) -> Option<InputRecord> {
    let sha = field.sha256()?;
    Some(InputRecord::new(field.source(), sha, "gravity"))
}

/// `settings.gravity` of a report: the `--gravity` file (path, sha256, model name, format,
/// degree, order, GM, radius, tide system), or, without one, `file: null` and the built-in
/// fields the model lists take.
pub fn gravity_json(field: Option<&GravityField>) -> serde_json::Value {
    use crate::dynamics::field_file::{FieldFormat, TideSystem};
    match field {
        Some(f) => serde_json::json!({
            "file": f.source().display().to_string(),
            "sha256": f.sha256(),
            "name": f.name(),
            "format": match f.format() {
                FieldFormat::Cof => "gmat-cof",
                FieldFormat::Icgem => "icgem-gfc",
                FieldFormat::Source => "source",
            },
            "degree": f.degree(),
            "order": f.order(),
            "gm_km3_s2": f.gm_km3_s2(),
            "radius_km": f.radius_km(),
            "tide_system": match f.tide_system() {
                TideSystem::TideFree => "tide-free",
                TideSystem::ZeroTide => "zero-tide",
                TideSystem::MeanTide => "mean-tide",
                TideSystem::Unknown => "unknown",
            },
            "used_by": "j2, zonal:N and field:N (N up to its degree)",
        }),
        None => {
            let jgm3 = GravityField::jgm3();
            serde_json::json!({
                "file": null,
                "built_in": [
                    {"name": GravityField::egm2008().name(), "used_by": "j2, zonal:2..6, field:2..8"},
                    {
                        "name": jgm3.name(),
                        "file": jgm3.source().display().to_string(),
                        "sha256": jgm3.sha256(),
                        "used_by": "field:9..70",
                    },
                ],
            })
        }
    }
}

/// The provenance of a run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Provenance {
    pub tool: Tool,
    /// The subcommand (`analyze`, `screen`, ...).
    pub command: &'static str,
    /// The command line as given, when the run came from one.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub command_line: Vec<String>,
    pub inputs: Vec<InputRecord>,
}

impl Provenance {
    /// The provenance of `command` run with `command_line` (empty when not run from one).
    pub fn new(command: &'static str, command_line: &[String]) -> Provenance {
        Provenance {
            tool: TOOL,
            command,
            command_line: command_line.to_vec(),
            inputs: Vec::new(),
        }
    }

    /// With one more input.
    pub fn input(mut self, record: InputRecord) -> Provenance {
        self.inputs.push(record);
        self
    }

    /// The keys of a JSON report (`tool`, `command`, `command_line`, `inputs`), to which a
    /// report adds its own.
    pub fn json(&self) -> serde_json::Map<String, serde_json::Value> {
        match serde_json::to_value(self) {
            Ok(serde_json::Value::Object(m)) => m,
            _ => unreachable!("a struct serialises to an object"),
        }
    }
}
