//! The one error type of the geometry kernels.
//!
//! Every kernel validates what it cannot handle and says which argument was wrong and how;
//! the binding layer turns these into Python `ValueError`s word for word.

use std::fmt;

/// What was wrong with an argument.
#[derive(Debug, Clone, PartialEq)]
pub enum GeometryError {
    /// An array had the wrong shape: `expected` is written like `(N, 3)`.
    Shape {
        arg: &'static str,
        expected: String,
        got: Vec<usize>,
    },
    /// An element was NaN or infinite where only finite values make sense.
    NonFinite { arg: &'static str, index: usize },
    /// A value lay outside its allowed range; `what` says the range.
    Range { arg: &'static str, what: String },
}

impl GeometryError {
    /// The same error, said of argument `arg` (a binding whose Python name differs from the
    /// kernel's).
    pub fn with_arg(self, arg: &'static str) -> Self {
        match self {
            GeometryError::Shape { expected, got, .. } => {
                GeometryError::Shape { arg, expected, got }
            }
            GeometryError::NonFinite { index, .. } => GeometryError::NonFinite { arg, index },
            GeometryError::Range { what, .. } => GeometryError::Range { arg, what },
        }
    }

    pub(crate) fn range(arg: &'static str, what: impl Into<String>) -> Self {
        GeometryError::Range {
            arg,
            what: what.into(),
        }
    }

    pub(crate) fn shape(arg: &'static str, expected: impl Into<String>, got: &[usize]) -> Self {
        GeometryError::Shape {
            arg,
            expected: expected.into(),
            got: got.to_vec(),
        }
    }
}

impl fmt::Display for GeometryError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            GeometryError::Shape { arg, expected, got } => {
                let dims: Vec<String> = got.iter().map(|d| d.to_string()).collect();
                let got = if dims.len() == 1 {
                    format!("({},)", dims[0])
                } else {
                    format!("({})", dims.join(", "))
                };
                write!(f, "{arg} must have shape {expected}, got {got}")
            }
            GeometryError::NonFinite { arg, index } => write!(
                f,
                "{arg} must be finite, found NaN or inf at flat index {index}"
            ),
            GeometryError::Range { arg, what } => write!(f, "{arg} {what}"),
        }
    }
}

impl std::error::Error for GeometryError {}

/// Result of a kernel.
pub type Result<T> = std::result::Result<T, GeometryError>;

/// Fails with [`GeometryError::NonFinite`] at the first NaN or infinity in `values`.
///
/// The scan tests exponent bits with an integer OR-reduction, which vectorises, so checking
/// a cloud costs a fraction of any kernel that reads it; the position is searched only on
/// failure.
pub fn check_finite(arg: &'static str, values: &[f64]) -> Result<()> {
    const EXP: u64 = 0x7ff0_0000_0000_0000;
    let any_bad = values.chunks(1024).any(|c| {
        c.iter()
            .fold(0u64, |acc, v| acc | u64::from(v.to_bits() & EXP == EXP))
            != 0
    });
    if !any_bad {
        return Ok(());
    }
    let index = values.iter().position(|v| !v.is_finite()).unwrap_or(0);
    Err(GeometryError::NonFinite { arg, index })
}

/// Largest coordinate magnitude accepted, metres: far beyond any cell, and small enough that
/// squared distances between accepted points never overflow.
pub const MAX_COORDINATE: f64 = 1e150;

/// Fails unless every value is finite with magnitude at most [`MAX_COORDINATE`].
///
/// One vectorisable pass compares the bits of `|v|` (NaN and inf compare above every finite
/// number); the culprit is searched only on failure.
pub fn check_coordinates(arg: &'static str, values: &[f64]) -> Result<()> {
    const ABS: u64 = !(1u64 << 63);
    let limit = MAX_COORDINATE.to_bits();
    let any_bad = values.chunks(1024).any(|c| {
        c.iter()
            .fold(0u64, |acc, v| acc | u64::from(v.to_bits() & ABS > limit))
            != 0
    });
    if !any_bad {
        return Ok(());
    }
    check_finite(arg, values)?;
    let index = values
        .iter()
        .position(|v| v.abs() > MAX_COORDINATE)
        .unwrap_or(0);
    Err(GeometryError::range(
        arg,
        format!(
            "must have coordinates within +-{MAX_COORDINATE:e} m, got {:e} at flat index {index}",
            values[index]
        ),
    ))
}

/// Fails unless `values.len()` is a multiple of `width`, reading `values` as rows of `width`.
pub fn check_rows(arg: &'static str, values: &[f64], width: usize) -> Result<usize> {
    if !values.len().is_multiple_of(width) {
        return Err(GeometryError::range(
            arg,
            format!(
                "must hold rows of {width} values, got {} values",
                values.len()
            ),
        ));
    }
    Ok(values.len() / width)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_name_the_argument_and_the_problem() {
        let e = GeometryError::shape("points", "(N, 3)", &[5, 4]);
        assert_eq!(e.to_string(), "points must have shape (N, 3), got (5, 4)");
        let e = GeometryError::shape("labels", "(5,)", &[4]);
        assert_eq!(e.to_string(), "labels must have shape (5,), got (4,)");
        let e = GeometryError::NonFinite {
            arg: "cloud",
            index: 7,
        };
        assert!(e.to_string().contains("cloud must be finite"));
        assert_eq!(
            GeometryError::range("eps", "must be > 0, got -1").to_string(),
            "eps must be > 0, got -1"
        );
    }

    #[test]
    fn finite_check_reports_first_bad_index() {
        assert!(check_finite("x", &[0.0, 1.0]).is_ok());
        assert_eq!(
            check_finite("x", &[0.0, f64::NAN, f64::INFINITY]),
            Err(GeometryError::NonFinite { arg: "x", index: 1 })
        );
    }

    #[test]
    fn coordinates_must_be_finite_and_bounded() {
        assert!(check_coordinates("p", &[0.0, -1e150, 1e150]).is_ok());
        let e = check_coordinates("p", &[0.0, 2e150]).unwrap_err();
        assert!(e.to_string().contains("flat index 1"), "{e}");
        assert_eq!(
            check_coordinates("p", &[f64::NEG_INFINITY]),
            Err(GeometryError::NonFinite { arg: "p", index: 0 })
        );
        let renamed = GeometryError::NonFinite {
            arg: "position",
            index: 2,
        }
        .with_arg("base_position");
        assert!(renamed.to_string().starts_with("base_position"));
    }

    #[test]
    fn rows_must_divide() {
        assert_eq!(check_rows("p", &[0.0; 6], 3), Ok(2));
        assert!(check_rows("p", &[0.0; 5], 3).is_err());
    }
}
