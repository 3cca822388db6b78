//! Where an output came from: the tool and its version, the command and its line, every
//! input with its sha256 and role, and the settings. One type, written into every JSON
//! report; CSV tables carry its first line (`# kappa VERSION what`).

use std::path::Path;

use serde::Serialize;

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
