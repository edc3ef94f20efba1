//! The arms' distance field's binding: the arms' models checked once; the signed
//! distances of one cloud or a batch of clouds to every arm, the GIL released.

use super::kinematic::arm_arg;
use super::{check_shape, float_array, to_numpy, value_error};
use crate::armfield::ArmField as Field;
use numpy::PyArrayDyn;
use pyo3::prelude::*;

/// How far points lie from each of A arms' surfaces (see `armfield.rs`).
#[pyclass(module = "mldenv._core", frozen)]
pub(super) struct ArmField {
    field: Field,
}

#[pymethods]
impl ArmField {
    #[new]
    fn new(py: Python<'_>, arms: &Bound<'_, PyAny>) -> PyResult<Self> {
        let arms = arms
            .try_iter()
            .map_err(|_| value_error("arms must be a sequence of arms"))?
            .enumerate()
            .map(|(a, arm)| arm_arg(py, &format!("arms[{a}]"), &arm?))
            .collect::<PyResult<Vec<_>>>()?;
        Ok(Self {
            field: Field::new(arms)?,
        })
    }

    #[getter]
    fn dof(&self) -> usize {
        self.field.dof()
    }

    fn __len__(&self) -> usize {
        self.field.arms()
    }

    /// Signed distances from `points` (N, 3) to each arm at joint angles `q` (A, D):
    /// (N, A); or, for B clouds, `points` (B, N, 3) and `q` (B, A, D): (B, N, A).
    fn distances<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        points: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let (a, d) = (self.field.arms(), self.field.dof());
        let pts = float_array(points, "points")?;
        let batched = pts.shape.len() == 3;
        let qs = float_array(q, "q")?;
        let (clouds, n) = if batched {
            check_shape(
                "points",
                &pts.shape,
                &[None, None, Some(3)],
                &["B", "N", "3"],
            )?;
            let b = pts.shape[0];
            check_shape(
                "q",
                &qs.shape,
                &[Some(b), Some(a), Some(d)],
                &["B", "A", "D"],
            )?;
            (b, pts.shape[1])
        } else {
            check_shape("points", &pts.shape, &[None, Some(3)], &["N", "3"])?;
            check_shape("q", &qs.shape, &[Some(a), Some(d)], &["A", "D"])?;
            (1, pts.shape[0])
        };
        if clouds == 0 {
            return Err(value_error("points must hold at least one cloud"));
        }
        let (pv, qv) = (pts.values(), qs.values());
        let out = py.detach(|| self.field.distances_batch(qv, pv, clouds))?;
        let shape = if batched {
            vec![clouds, n, a]
        } else {
            vec![n, a]
        };
        to_numpy(py, shape, out)
    }
}
