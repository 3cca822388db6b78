//! The frame and centre of a CSV ephemeris: the file's declaration, else the options, and
//! a refusal when the two disagree.

use std::path::Path;

use crate::ephemeris::{Center, Frame};
use crate::input::{Column, InputError, InputErrorKind};

/// The frame of a CSV file: its declaration (a `frame` column, `# frame:`), else the
/// option (`--frame`), else unspecified. Declarations that disagree, or an option that
/// disagrees with the declaration, are refused: one of the two is wrong and kappa cannot tell
/// which. The name must be one kappa understands ([`Frame::parse`]).
pub(super) fn frame_of(
    path: &Path,
    column: Option<(String, usize, Column)>,
    comment: Option<&(String, usize)>,
    option: Option<&str>,
) -> Result<Frame, InputError> {
    let comment_column = || Column::At {
        column: 1,
        name: "# frame".into(),
    };
    let declared = match (column, comment) {
        (Some((name, line, col)), Some((other, other_line))) => {
            if !name.trim().eq_ignore_ascii_case(other.trim()) {
                return Err(InputError::new(
                    InputErrorKind::Mixed,
                    path,
                    line,
                    Some(col),
                    &name,
                    format!("the frame that `# frame:` declares at line {other_line} ({other})"),
                ));
            }
            Some((name, line, col))
        }
        (Some(c), None) => Some(c),
        (None, Some((name, line))) => Some((name.clone(), *line, comment_column())),
        (None, None) => None,
    };
    match (declared, option) {
        (Some((name, line, col)), Some(o)) if !o.trim().eq_ignore_ascii_case(name.trim()) => {
            Err(InputError::new(
                InputErrorKind::Mixed,
                path,
                line,
                Some(col),
                &name,
                format!(
                    "the frame given as an option ({o}), which names the frame of a file that declares none"
                ),
            )
            .with_hint("drop the frame option (--frame), or correct the file's declaration"))
        }
        (Some((name, line, col)), _) => {
            Frame::parse(&name).map_err(|r| r.at(path, line, Some(col), &name))
        }
        (None, Some(o)) => Frame::parse(o).map_err(|r| {
            r.at(
                path,
                0,
                Some(Column::At {
                    column: 0,
                    name: "frame option (--frame)".into(),
                }),
                o,
            )
        }),
        (None, None) => Ok(Frame::unspecified()),
    }
}

/// The centre of a CSV file: its `# center:` (with its line), else the option (`--center`),
/// else EARTH. An option that disagrees with the declaration is refused.
pub(super) fn center_of(
    path: &Path,
    declared: Option<&(String, usize)>,
    option: Option<&str>,
) -> Result<Center, InputError> {
    match (declared, option) {
        (Some((c, line)), Some(o)) if !c.trim().eq_ignore_ascii_case(o.trim()) => {
            Err(InputError::new(
                InputErrorKind::Mixed,
                path,
                *line,
                Some(Column::At {
                    column: 1,
                    name: "# center".into(),
                }),
                c,
                format!(
                    "the centre given as an option ({o}), which names the centre of a file that declares none"
                ),
            )
            .with_hint("drop the centre option (--center), or correct the file's `# center:`"))
        }
        (Some((c, _)), _) => Ok(Center::new(c)),
        (None, Some(o)) => Ok(Center::new(o)),
        (None, None) => Ok(Center::earth()),
    }
}
