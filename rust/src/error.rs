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

/// Whether some `|v|` has a bit pattern above `limit` (a non-negative f64's bits): NaN and
/// inf lie above every finite number.
///
/// `limit - bits(|v|)` goes negative exactly when `|v|` exceeds `limit`, so OR-ing the
/// differences and testing the sign is a branch-free loop of integer subtract and OR that
/// the compiler vectorises, where a float compare with early exit stays scalar.
#[inline(always)]
fn any_abs_above_portable(values: &[f64], limit: f64) -> bool {
    const ABS: u64 = !(1u64 << 63);
    let limit = limit.to_bits() as i64;
    let acc = values.iter().fold(0i64, |acc, v| {
        acc | limit.wrapping_sub((v.to_bits() & ABS) as i64)
    });
    acc < 0
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn any_abs_above_avx2(values: &[f64], limit: f64) -> bool {
    any_abs_above_portable(values, limit)
}

fn any_abs_above(values: &[f64], limit: f64) -> bool {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: AVX2 was just detected.
        return unsafe { any_abs_above_avx2(values, limit) };
    }
    any_abs_above_portable(values, limit)
}

/// Fails with [`GeometryError::NonFinite`] at the first NaN or infinity in `values`.
///
/// One vectorised pass; the position is searched only on failure.
pub fn check_finite(arg: &'static str, values: &[f64]) -> Result<()> {
    if !any_abs_above(values, f64::MAX) {
        return Ok(());
    }
    let index = values.iter().position(|v| !v.is_finite()).unwrap_or(0);
    Err(GeometryError::NonFinite { arg, index })
}

/// Largest coordinate magnitude accepted, metres: far beyond any cell, and small enough that
/// squared distances between accepted points never overflow.
pub const MAX_COORDINATE: f64 = 1e150;

/// Fails unless every value is finite with magnitude at most [`MAX_COORDINATE`].
pub fn check_coordinates(arg: &'static str, values: &[f64]) -> Result<()> {
    if !any_abs_above(values, MAX_COORDINATE) {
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
    fn the_vectorised_scan_sees_every_kind_of_bad_value() {
        for bad in [f64::NAN, -f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            for at in [0, 5, 1023, 1024, 4099] {
                let mut v = vec![-1.5; 4100];
                v[at] = bad;
                assert_eq!(
                    check_finite("v", &v),
                    Err(GeometryError::NonFinite {
                        arg: "v",
                        index: at
                    })
                );
            }
        }
        assert!(check_finite("v", &[f64::MAX, -f64::MAX, f64::MIN_POSITIVE, -0.0]).is_ok());
        assert!(check_coordinates("v", &[-1e150, 1e150, 0.0]).is_ok());
        assert!(check_coordinates("v", &[0.0, -1.0000000000000002e150]).is_err());
    }

    #[test]
    fn rows_must_divide() {
        assert_eq!(check_rows("p", &[0.0; 6], 3), Ok(2));
        assert!(check_rows("p", &[0.0; 5], 3).is_err());
    }
}
