//! Reading Python arguments: array-likes as float64 or int64 views (borrowed from NumPy
//! where they already are C-contiguous), shapes checked by name, small vectors, poses and
//! rigid matrices, and results handed back to NumPy without copies.

use crate::error::GeometryError;
use crate::frames;
use nalgebra::Isometry3;
use numpy::ndarray::{Array, Dimension, IntoDimension};
use numpy::{
    dtype, IntoPyArray, PyArray1, PyArray2, PyArrayDescrMethods, PyArrayDyn, PyArrayMethods,
    PyReadonlyArrayDyn, PyUntypedArray, PyUntypedArrayMethods,
};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

pub(super) fn value_error(msg: impl Into<String>) -> PyErr {
    PyValueError::new_err(msg.into())
}

/// A float64 view of a Python array-like: borrowed from NumPy when it already is a
/// C-contiguous float64 array, copied otherwise (float32, integers, Fortran order, views).
enum Floats<'py> {
    Borrowed(PyReadonlyArrayDyn<'py, f64>),
    Owned(Vec<f64>),
}

pub(super) struct FloatArray<'py> {
    data: Floats<'py>,
    pub(super) shape: Vec<usize>,
}

impl FloatArray<'_> {
    pub(super) fn values(&self) -> &[f64] {
        match &self.data {
            // Only C-contiguous arrays are kept borrowed, so the slice always exists.
            Floats::Borrowed(a) => a.as_slice().unwrap_or(&[]),
            Floats::Owned(v) => v,
        }
    }
}

fn as_ndarray<'py>(obj: &Bound<'py, PyAny>, name: &str) -> PyResult<Bound<'py, PyUntypedArray>> {
    let np = obj.py().import("numpy")?;
    let arr = np
        .call_method1("asarray", (obj,))
        .map_err(|e| value_error(format!("{name} must be array-like: {e}")))?;
    arr.cast_into::<PyUntypedArray>()
        .map_err(|_| value_error(format!("{name} must be array-like")))
}

pub(super) fn float_array<'py>(obj: &Bound<'py, PyAny>, name: &str) -> PyResult<FloatArray<'py>> {
    // The common case, a float64 ndarray, skips `numpy.asarray` and its Python call.
    if let Ok(a) = obj.cast::<PyArrayDyn<f64>>() {
        let a = a.readonly();
        let shape = a.shape().to_vec();
        let data = if a.is_c_contiguous() {
            Floats::Borrowed(a)
        } else {
            Floats::Owned(a.as_array().iter().copied().collect())
        };
        return Ok(FloatArray { data, shape });
    }
    let arr = as_ndarray(obj, name)?;
    let py = obj.py();
    let shape = arr.shape().to_vec();
    let dt = arr.dtype();
    let kind = dt.kind() as char;
    if !matches!(kind, 'f' | 'i' | 'u') || dt.itemsize() > 8 {
        return Err(value_error(format!(
            "{name} must hold real numbers (float32 or float64), got dtype {}",
            dt.str()?
        )));
    }
    let data = if dt.is_equiv_to(&dtype::<f64>(py)) {
        let a = arr.cast_into::<PyArrayDyn<f64>>()?.readonly();
        if a.is_c_contiguous() {
            Floats::Borrowed(a)
        } else {
            Floats::Owned(a.as_array().iter().copied().collect())
        }
    } else if dt.is_equiv_to(&dtype::<f32>(py)) {
        let a = arr.cast_into::<PyArrayDyn<f32>>()?.readonly();
        Floats::Owned(a.as_array().iter().map(|&v| f64::from(v)).collect())
    } else {
        let np = py.import("numpy")?;
        let a = arr
            .call_method1("astype", (np.getattr("float64")?,))?
            .cast_into::<PyArrayDyn<f64>>()?
            .readonly();
        Floats::Owned(a.as_array().iter().copied().collect())
    };
    Ok(FloatArray { data, shape })
}

pub(super) fn int_array(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<(Vec<i64>, Vec<usize>)> {
    // The common case, an int64 ndarray, skips `numpy.asarray` and `astype`.
    if let Ok(a) = obj.cast::<PyArrayDyn<i64>>() {
        let a = a.readonly();
        return Ok((a.as_array().iter().copied().collect(), a.shape().to_vec()));
    }
    let arr = as_ndarray(obj, name)?;
    let dt = arr.dtype();
    if !matches!(dt.kind() as char, 'i' | 'u') {
        return Err(value_error(format!(
            "{name} must hold integers, got dtype {}",
            dt.str()?
        )));
    }
    let shape = arr.shape().to_vec();
    let np = obj.py().import("numpy")?;
    let a = arr
        .call_method1("astype", (np.getattr("int64")?,))?
        .cast_into::<PyArrayDyn<i64>>()?
        .readonly();
    Ok((a.as_array().iter().copied().collect(), shape))
}

/// Describes `expected` (None = any size) like `(N, 3)`.
fn shape_text(expected: &[Option<usize>], names: &[&str]) -> String {
    let dims: Vec<String> = expected
        .iter()
        .zip(names)
        .map(|(e, n)| e.map_or_else(|| n.to_string(), |v| v.to_string()))
        .collect();
    if dims.len() == 1 {
        format!("({},)", dims[0])
    } else {
        format!("({})", dims.join(", "))
    }
}

pub(super) fn check_shape(
    name: &'static str,
    shape: &[usize],
    expected: &[Option<usize>],
    names: &[&str],
) -> PyResult<()> {
    let ok = shape.len() == expected.len()
        && shape
            .iter()
            .zip(expected)
            .all(|(s, e)| e.is_none_or(|e| *s == e));
    if ok {
        Ok(())
    } else {
        Err(GeometryError::shape(name, shape_text(expected, names), shape).into())
    }
}

pub(super) fn floats_shaped<'py>(
    obj: &Bound<'py, PyAny>,
    name: &'static str,
    expected: &[Option<usize>],
    names: &[&str],
) -> PyResult<FloatArray<'py>> {
    let a = float_array(obj, name)?;
    check_shape(name, &a.shape, expected, names)?;
    Ok(a)
}

pub(super) fn points_arg<'py>(
    obj: &Bound<'py, PyAny>,
    name: &'static str,
) -> PyResult<FloatArray<'py>> {
    floats_shaped(obj, name, &[None, Some(3)], &["N", "3"])
}

pub(super) fn vec3_arg(obj: &Bound<'_, PyAny>, name: &'static str) -> PyResult<[f64; 3]> {
    let a = floats_shaped(obj, name, &[Some(3)], &["3"])?;
    let v = a.values();
    crate::error::check_coordinates(name, v)?;
    Ok([v[0], v[1], v[2]])
}

pub(super) fn isometry_arg(obj: &Bound<'_, PyAny>, name: &'static str) -> PyResult<Isometry3<f64>> {
    let a = floats_shaped(obj, name, &[Some(4), Some(4)], &["4", "4"])?;
    let mut m = [0.0; 16];
    m.copy_from_slice(a.values());
    frames::isometry_from_matrix(&m).map_err(|e| match e {
        GeometryError::Range { what, .. } => value_error(format!("{name} {what}")),
        GeometryError::NonFinite { index, .. } => {
            GeometryError::NonFinite { arg: name, index }.into()
        }
        other => other.into(),
    })
}

pub(super) fn weights_arg(obj: &Bound<'_, PyAny>) -> PyResult<[f64; 4]> {
    let a = floats_shaped(obj, "weights", &[Some(4)], &["4"])?;
    let v = a.values();
    Ok([v[0], v[1], v[2], v[3]])
}

pub(super) fn to_numpy<'py, D: Dimension, T: numpy::Element>(
    py: Python<'py>,
    shape: impl IntoDimension<Dim = D>,
    data: Vec<T>,
) -> PyResult<Bound<'py, numpy::PyArray<T, D>>> {
    Array::from_shape_vec(shape, data)
        .map(|a| a.into_pyarray(py))
        .map_err(|e| value_error(format!("internal shape error: {e}")))
}

/// The rigid transforms of argument `name`, a (P, 4, 4) array.
pub(super) fn rigid_matrices(
    obj: &Bound<'_, PyAny>,
    name: &'static str,
) -> PyResult<Vec<Isometry3<f64>>> {
    let m = floats_shaped(obj, name, &[None, Some(4), Some(4)], &["P", "4", "4"])?;
    (0..m.shape[0])
        .map(|i| rigid_matrix(m.values(), name, i))
        .collect()
}

/// The rigid transform of matrix `i` of the flat (P, 4, 4) `values` of argument `name`,
/// an error naming it (`name[i]`) where it is not one.
pub(super) fn rigid_matrix(values: &[f64], name: &str, i: usize) -> PyResult<Isometry3<f64>> {
    let mut m = [0.0; 16];
    m.copy_from_slice(&values[16 * i..16 * i + 16]);
    frames::isometry_from_matrix(&m).map_err(|e| match e {
        GeometryError::Range { what, .. } => value_error(format!("{name}[{i}] {what}")),
        GeometryError::NonFinite { index, .. } => value_error(format!(
            "{name}[{i}] must be finite, found NaN or inf at flat index {index}"
        )),
        other => value_error(format!("{name}[{i}]: {other}")),
    })
}

/// Two 1-D arrays returned together.
pub(super) type ArrayPair<'py, A, B> = (Bound<'py, PyArray1<A>>, Bound<'py, PyArray1<B>>);

/// A rigid transform as a (4, 4) float64 array.
pub(super) fn matrix_out<'py>(
    py: Python<'py>,
    iso: &Isometry3<f64>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    to_numpy(py, (4, 4), frames::isometry_to_matrix(iso).to_vec())
}

/// A cloud (N, 3) and its integer labels (N,), one per point.
pub(super) fn labelled_cloud<'py>(
    cloud: &Bound<'py, PyAny>,
    labels: &Bound<'py, PyAny>,
) -> PyResult<(FloatArray<'py>, Vec<i64>)> {
    let c = points_arg(cloud, "cloud")?;
    let (labs, shape) = int_array(labels, "labels")?;
    check_shape("labels", &shape, &[Some(c.shape[0])], &["N"])?;
    Ok((c, labs))
}

/// Points (N, 3) and the two ends of a segment.
pub(super) fn points_and_segment<'py>(
    points: &Bound<'py, PyAny>,
    a: &Bound<'py, PyAny>,
    b: &Bound<'py, PyAny>,
) -> PyResult<(FloatArray<'py>, [f64; 3], [f64; 3])> {
    Ok((
        points_arg(points, "points")?,
        vec3_arg(a, "a")?,
        vec3_arg(b, "b")?,
    ))
}
