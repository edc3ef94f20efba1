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
pub fn check_finite(arg: &'static str, values: &[f64]) -> Result<()> {
    match values.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(GeometryError::NonFinite { arg, index }),
        None => Ok(()),
    }
}

/// Fails unless `values.len()` is a multiple of `width`, reading `values` as rows of `width`.
pub fn check_rows(arg: &'static str, values: &[f64], width: usize) -> Result<usize> {
    if values.len() % width != 0 {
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
    fn rows_must_divide() {
        assert_eq!(check_rows("p", &[0.0; 6], 3), Ok(2));
        assert!(check_rows("p", &[0.0; 5], 3).is_err());
    }
}
