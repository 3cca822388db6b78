//! kappa's own CSV tables read back (`accel.csv`, truth files): comment lines (`#`) and blank
//! lines before the header row, the header naming the columns, then one record per line with
//! fields split at commas (these tables hold no quoted fields). Every problem is a located
//! [`InputError`]: file, 1-based line, column number and name, the text, what was expected.

use std::path::Path;

use super::{Column, InputError, InputErrorKind};

/// A table: its header and where its rows start.
#[derive(Debug)]
pub struct CsvTable<'a> {
    path: &'a Path,
    text: &'a str,
    /// Column names as written (trimmed).
    names: Vec<String>,
    /// The comment lines before the header: 1-based line and the text after `#`, trimmed.
    comments: Vec<(usize, &'a str)>,
    /// 1-based line of the header row.
    header_line: usize,
    /// Byte offset of the first line after the header.
    body: usize,
}

/// One record of a table.
#[derive(Debug)]
pub struct Row<'t, 'a> {
    table: &'t CsvTable<'a>,
    line: usize,
    fields: Vec<&'a str>,
}

impl<'a> CsvTable<'a> {
    /// Reads the preamble and the header of `text` (`path` names the file in messages;
    /// `what` says what the file should be, for the error of a file without a header).
    pub fn new(path: &'a Path, text: &'a str, what: &str) -> Result<CsvTable<'a>, InputError> {
        let mut comments = Vec::new();
        let mut offset = 0;
        for (k, raw) in text.split_inclusive('\n').enumerate() {
            offset += raw.len();
            let line = raw.trim();
            if line.is_empty() {
                continue;
            }
            if let Some(c) = line.strip_prefix('#') {
                comments.push((k + 1, c.trim()));
                continue;
            }
            return Ok(CsvTable {
                path,
                text,
                names: line.split(',').map(|n| n.trim().to_string()).collect(),
                comments,
                header_line: k + 1,
                body: offset,
            });
        }
        Err(InputError::new(
            InputErrorKind::Empty,
            path,
            0,
            None,
            "no header row",
            what,
        ))
    }

    /// The file's name in messages.
    pub fn path(&self) -> &Path {
        self.path
    }

    /// The comment lines before the header: (1-based line, text after `#`, trimmed).
    pub fn comments(&self) -> &[(usize, &'a str)] {
        &self.comments
    }

    /// The index of column `name` (case-insensitive), if the header has it.
    pub fn column(&self, name: &str) -> Option<usize> {
        self.names.iter().position(|n| n.eq_ignore_ascii_case(name))
    }

    /// The index of column `name`, or a located error saying the table needs it (`what`:
    /// what the table should be, e.g. "an accel.csv written by `kappa analyze`").
    pub fn require(&self, name: &str, what: &str) -> Result<usize, InputError> {
        self.column(name).ok_or_else(|| {
            InputError::new(
                InputErrorKind::MissingColumn,
                self.path,
                self.header_line,
                None,
                self.names.join(","),
                format!("a header with the column `{name}` ({what})"),
            )
        })
    }

    /// Calls `f` on every record in order; a line whose field count differs from the
    /// header's is an error. Stops at the first error, of the table or of `f`.
    pub fn for_each_row<E: From<InputError>>(
        &self,
        mut f: impl FnMut(&Row<'_, 'a>) -> Result<(), E>,
    ) -> Result<(), E> {
        let mut row = Row {
            table: self,
            line: self.header_line,
            fields: Vec::with_capacity(self.names.len()),
        };
        for raw in self.text[self.body..].split_inclusive('\n') {
            row.line += 1;
            let line = raw.trim_end_matches(['\n', '\r']);
            if line.trim().is_empty() || line.trim_start().starts_with('#') {
                continue;
            }
            row.fields.clear();
            row.fields.extend(line.split(',').map(str::trim));
            if row.fields.len() != self.names.len() {
                return Err(InputError::new(
                    InputErrorKind::FieldCount,
                    self.path,
                    row.line,
                    None,
                    line,
                    format!(
                        "{} fields as in the header on line {} ({})",
                        self.names.len(),
                        self.header_line,
                        self.names.join(",")
                    ),
                )
                .into());
            }
            f(&row)?;
        }
        Ok(())
    }
}

impl<'a> Row<'_, 'a> {
    /// The 1-based line of this record.
    pub fn line(&self) -> usize {
        self.line
    }

    /// The text of field `k`, trimmed.
    pub fn text(&self, k: usize) -> &'a str {
        self.fields[k]
    }

    /// An error located at field `k` of this record.
    pub fn error(&self, k: usize, kind: InputErrorKind, expected: impl Into<String>) -> InputError {
        InputError::new(
            kind,
            self.table.path,
            self.line,
            Some(Column::Field {
                number: k + 1,
                name: self.table.names[k].clone(),
            }),
            self.fields[k],
            expected,
        )
    }

    /// Field `k` as a finite number.
    pub fn number(&self, k: usize) -> Result<f64, InputError> {
        self.optional_number(k)?.ok_or_else(|| {
            self.error(
                k,
                InputErrorKind::Malformed,
                "a finite number (the field is empty)",
            )
        })
    }

    /// Field `k` as a finite number, or None when it is empty.
    pub fn optional_number(&self, k: usize) -> Result<Option<f64>, InputError> {
        let f = self.fields[k];
        if f.is_empty() {
            return Ok(None);
        }
        let v: f64 = fast_float2::parse(f)
            .map_err(|_| self.error(k, InputErrorKind::Malformed, "a decimal number"))?;
        if !v.is_finite() {
            return Err(self.error(k, InputErrorKind::NonFinite, "a finite number"));
        }
        Ok(Some(v))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_are_read_by_name_with_their_lines() {
        let text = "# a comment\n\nt,x , Y\n1,2,3\n# between\n4,,6\r\n";
        let t = CsvTable::new(Path::new("f.csv"), text, "a table").unwrap();
        assert_eq!(t.comments(), &[(1, "a comment")]);
        assert_eq!(t.column("y"), Some(2));
        assert_eq!(t.column("z"), None);
        let mut got = Vec::new();
        t.for_each_row(|r| -> Result<(), InputError> {
            got.push((r.line(), r.number(0)?, r.optional_number(1)?));
            Ok(())
        })
        .unwrap();
        assert_eq!(got, [(4, 1.0, Some(2.0)), (6, 4.0, None)]);
    }

    #[test]
    fn problems_are_located() {
        let text = "t,x\n1,2\n2,abc\n";
        let t = CsvTable::new(Path::new("f.csv"), text, "a table").unwrap();
        let e = t.for_each_row(|r| r.number(1).map(|_| ())).unwrap_err();
        assert_eq!(e.kind, InputErrorKind::Malformed);
        assert_eq!(e.line, 3);
        assert_eq!(e.text, "abc");
        assert_eq!(
            e.column,
            Some(Column::Field {
                number: 2,
                name: "x".into()
            })
        );
        let e = CsvTable::new(Path::new("f.csv"), "t,x\n1,2,3\n", "a table")
            .unwrap()
            .for_each_row(|_| Ok::<(), InputError>(()))
            .unwrap_err();
        assert_eq!((e.kind, e.line), (InputErrorKind::FieldCount, 2));
        let e = CsvTable::new(Path::new("f.csv"), "t,x\n1,inf\n", "a table")
            .unwrap()
            .for_each_row(|r| r.number(1).map(|_| ()))
            .unwrap_err();
        assert_eq!(e.kind, InputErrorKind::NonFinite);
        let e = CsvTable::new(Path::new("f.csv"), "# only\n", "a table").unwrap_err();
        assert_eq!(e.kind, InputErrorKind::Empty);
        let e = CsvTable::new(Path::new("f.csv"), "t\n", "a table")
            .unwrap()
            .require("x", "a test")
            .unwrap_err();
        assert_eq!((e.kind, e.line), (InputErrorKind::MissingColumn, 1));
    }
}
