//! The header row of a CSV ephemeris: each name's role and unit, and the checks that the
//! columns make one ephemeris (each once, a full position triple, whole velocity and
//! acceleration triples, exactly one time column).

use std::path::Path;

use super::fields::for_each_field;
use crate::input::{Column, InputError, InputErrorKind};

/// What a column holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Role {
    T,
    Epoch,
    Object,
    /// Frame name per row (must not change within the file).
    Frame,
    /// Component `k` (0..9) of x, y, z, vx, vy, vz, ax, ay, az.
    State(usize),
}

pub(super) const STATE_NAMES: [&str; 9] = ["x", "y", "z", "vx", "vy", "vz", "ax", "ay", "az"];

/// The accepted column names, for messages.
const KNOWN: &str = "t or epoch; x, y, z; optional vx, vy, vz, ax, ay, az, object, frame";

#[derive(Debug, Clone)]
pub(super) struct ColumnSpec {
    pub(super) role: Role,
    /// Factor to internal units (km, km/s, km/s^2; ns for `t`).
    pub(super) scale: f64,
    pub(super) name: String,
}

/// Splits `x[m]`, `x (m)`, `x_m`, `vx_m_s` into a base name and a unit.
fn split_unit(name: &str) -> (String, Option<String>) {
    let n = name.trim().to_ascii_lowercase();
    if let Some(p) = n.find(['[', '(']) {
        let base = n[..p].trim().to_string();
        let unit = n[p + 1..].trim_end_matches([']', ')']).trim().to_string();
        return (base, Some(unit));
    }
    if let Some(p) = n.find('_') {
        let base = n[..p].to_string();
        let unit = n[p + 1..].to_string();
        return (base, Some(unit));
    }
    (n, None)
}

/// Normalises a unit: `m_s` -> `m/s`, `m/s2` and `m_s2` -> `m/s^2`.
pub(super) fn normalise_unit(u: &str) -> String {
    let u = u.replace(' ', "");
    let mut parts: Vec<&str> = u.split(['_', '/']).filter(|s| !s.is_empty()).collect();
    if parts.len() >= 2 {
        let last = parts.pop().unwrap();
        let last = match last {
            "s2" | "s^2" | "s**2" => "s^2",
            other => other,
        };
        let mut out = parts.join("/");
        out.push('/');
        out.push_str(last);
        return out;
    }
    u
}

/// The role and unit factor of the header name `raw` of column `number` (1-based).
fn column_spec(
    raw: &str,
    number: usize,
    path: &Path,
    line: usize,
) -> Result<ColumnSpec, InputError> {
    let cleaned = raw.trim();
    let (base, unit) = split_unit(cleaned);
    let err = |expected: String| {
        InputError::new(
            InputErrorKind::UnknownColumn,
            path,
            line,
            Some(Column::Field {
                number,
                name: cleaned.to_string(),
            }),
            cleaned,
            expected,
        )
    };
    let role = match base.as_str() {
        "t" => Role::T,
        "epoch" => Role::Epoch,
        "object" => Role::Object,
        "frame" => Role::Frame,
        b => match STATE_NAMES.iter().position(|&s| s == b) {
            Some(k) => Role::State(k),
            None => {
                return Err(err(format!("one of: {KNOWN}"))
                    .with_hint("remove the column or rename it; names are case-insensitive"));
            }
        },
    };
    let unit = unit.map(|u| normalise_unit(&u));
    let scale = match (role, unit.as_deref()) {
        (Role::T, None | Some("s")) => 1.0,
        (Role::T, Some("min")) => 60.0,
        (Role::T, Some("h")) => 3600.0,
        (Role::T, Some("d")) => 86400.0,
        (Role::Epoch | Role::Object | Role::Frame, None) => 1.0,
        (Role::State(k), u) => match (k / 3, u) {
            (0, None | Some("km")) => 1.0,
            (0, Some("m")) => 1e-3,
            (1, None | Some("km/s")) => 1.0,
            (1, Some("m/s")) => 1e-3,
            (2, None | Some("km/s^2")) => 1.0,
            (2, Some("m/s^2")) => 1e-3,
            _ => {
                let expected = ["m or km", "m/s or km/s", "m/s^2 or km/s^2"][k / 3];
                return Err(err(format!("a unit of {expected}")));
            }
        },
        (Role::T, Some(_)) => return Err(err("a time unit of s, min, h or d".into())),
        (_, Some(_)) => return Err(err(format!("`{base}` without a unit"))),
    };
    Ok(ColumnSpec {
        role,
        scale,
        name: cleaned.to_string(),
    })
}

/// The columns of a header row, checked, and where the time is.
#[derive(Debug, Clone)]
pub(super) struct Layout {
    pub(super) columns: Vec<ColumnSpec>,
    /// The index of the `t` or `epoch` column.
    pub(super) time_idx: usize,
    pub(super) has_t: bool,
    pub(super) has_epoch: bool,
    pub(super) has_vel: bool,
    pub(super) has_acc: bool,
    pub(super) has_object: bool,
    /// The index of the `frame` column, if any.
    pub(super) frame_idx: Option<usize>,
}

impl Layout {
    /// Reads and checks the header row `line` (without its line break) at line `line_no`;
    /// `text` is the line as text, for messages.
    pub(super) fn read(
        path: &Path,
        line: &[u8],
        line_no: usize,
        text: &str,
        delim: u8,
    ) -> Result<Layout, InputError> {
        let names = header_names(path, line, line_no, text, delim)?;
        let columns = column_specs(path, &names, line_no, text)?;
        check_state_groups(path, &columns, line_no, text)?;
        let has = |r: Role| columns.iter().any(|c| c.role == r);
        let (has_t, has_epoch) = (has(Role::T), has(Role::Epoch));
        check_time_column(path, has_t, has_epoch, line_no, text)?;
        let time_idx = columns
            .iter()
            .position(|c| matches!(c.role, Role::T | Role::Epoch))
            .unwrap();
        Ok(Layout {
            time_idx,
            has_t,
            has_epoch,
            has_vel: group_count(&columns, 1) == 3,
            has_acc: group_count(&columns, 2) == 3,
            has_object: has(Role::Object),
            frame_idx: columns.iter().position(|c| c.role == Role::Frame),
            columns,
        })
    }

    /// The time column, for messages about time order.
    pub(super) fn time_column(&self) -> Column {
        Column::Field {
            number: self.time_idx + 1,
            name: self.columns[self.time_idx].name.clone(),
        }
    }

    /// Nanoseconds per unit of the `t` column (1e9 for seconds).
    pub(super) fn time_unit_ns(&self) -> i64 {
        (self.columns[self.time_idx].scale * 1e9).round() as i64
    }
}

/// The header row split into its names (RFC 4180 fields).
fn header_names(
    path: &Path,
    line: &[u8],
    line_no: usize,
    text: &str,
    delim: u8,
) -> Result<Vec<String>, InputError> {
    let mut names = Vec::new();
    for_each_field(
        line,
        delim,
        |_, f| {
            names.push(String::from_utf8_lossy(f).into_owned());
            Ok(())
        },
        |idx, problem| {
            InputError::new(
                InputErrorKind::Malformed,
                path,
                line_no,
                Some(Column::Field {
                    number: idx + 1,
                    name: "header".into(),
                }),
                text,
                problem.expected(),
            )
        },
    )?;
    Ok(names)
}

/// Each name's column, refusing a name given twice; a number where a name should be means
/// the file has no header row.
fn column_specs(
    path: &Path,
    names: &[String],
    line_no: usize,
    text: &str,
) -> Result<Vec<ColumnSpec>, InputError> {
    let mut columns = Vec::new();
    for (i, raw) in names.iter().enumerate() {
        let spec = column_spec(raw, i + 1, path, line_no).map_err(|e| {
            if raw.trim().parse::<f64>().is_ok() {
                InputError::new(
                    InputErrorKind::MissingColumn,
                    path,
                    line_no,
                    None,
                    text,
                    format!("a header row naming the columns ({KNOWN})"),
                )
            } else {
                e
            }
        })?;
        if let Some(prev) = columns
            .iter()
            .position(|c: &ColumnSpec| c.role == spec.role)
        {
            return Err(InputError::new(
                InputErrorKind::UnknownColumn,
                path,
                line_no,
                Some(Column::Field {
                    number: i + 1,
                    name: spec.name.clone(),
                }),
                &spec.name,
                format!("each column once (it repeats column {})", prev + 1),
            ));
        }
        columns.push(spec);
    }
    Ok(columns)
}

/// How many of the three components of group `g` (0 position, 1 velocity, 2 acceleration)
/// the columns hold.
fn group_count(columns: &[ColumnSpec], g: usize) -> usize {
    (0..3)
        .filter(|&k| columns.iter().any(|c| c.role == Role::State(3 * g + k)))
        .count()
}

/// Positions complete; velocities and accelerations complete or absent.
fn check_state_groups(
    path: &Path,
    columns: &[ColumnSpec],
    line_no: usize,
    text: &str,
) -> Result<(), InputError> {
    let has = |r: Role| columns.iter().any(|c| c.role == r);
    for (g, what) in [(0, "x, y, z"), (1, "vx, vy, vz"), (2, "ax, ay, az")] {
        let n = group_count(columns, g);
        if (g == 0 && n < 3) || (g > 0 && n != 0 && n != 3) {
            let missing: Vec<&str> = (0..3)
                .filter(|&k| !has(Role::State(3 * g + k)))
                .map(|k| STATE_NAMES[3 * g + k])
                .collect();
            return Err(InputError::new(
                InputErrorKind::MissingColumn,
                path,
                line_no,
                None,
                text,
                format!("columns {what} (missing: {})", missing.join(", ")),
            ));
        }
    }
    Ok(())
}

/// Exactly one of `t` and `epoch`.
fn check_time_column(
    path: &Path,
    has_t: bool,
    has_epoch: bool,
    line_no: usize,
    text: &str,
) -> Result<(), InputError> {
    if has_t != has_epoch {
        return Ok(());
    }
    Err(InputError::new(
        if has_t {
            InputErrorKind::UnknownColumn
        } else {
            InputErrorKind::MissingColumn
        },
        path,
        line_no,
        None,
        text,
        "exactly one time column: `t` (seconds) or `epoch` (ISO 8601 with a time scale)",
    ))
}
