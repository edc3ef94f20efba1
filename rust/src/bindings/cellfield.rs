//! The cell field's binding: the arms' models and the fixed solids checked once; the
//! signed distances of one cloud or a batch of clouds to every arm and group of fixed
//! solids, the GIL released.

use super::args::{check_shape, float_array, to_numpy, value_error};
use super::kinematic::{arm_arg, placed_solid};
use crate::cellfield::CellField as Field;
use numpy::PyArrayDyn;
use pyo3::prelude::*;

/// How far points lie from each of A arms and G groups of fixed solids (see
/// `cellfield.rs`).
#[pyclass(module = "mldenv._core", frozen)]
pub(super) struct CellField {
    field: Field,
}

#[pymethods]
impl CellField {
    #[new]
    fn new(py: Python<'_>, arms: &Bound<'_, PyAny>, fixtures: &Bound<'_, PyAny>) -> PyResult<Self> {
        let arms = arms
            .try_iter()
            .map_err(|_| value_error("arms must be a sequence of arms"))?
            .enumerate()
            .map(|(a, arm)| arm_arg(py, &format!("arms[{a}]"), &arm?))
            .collect::<PyResult<Vec<_>>>()?;
        let mut fixed = Vec::new();
        for (i, item) in fixtures
            .try_iter()
            .map_err(|_| value_error("fixtures must be a sequence"))?
            .enumerate()
        {
            let name = format!("fixtures[{i}]");
            let layout = "(group, pose, kind, params, vertices, margin)";
            let (group, pose, solid) = placed_solid::<i64>(py, &item?, &name, layout, "pose")?;
            let group = usize::try_from(group)
                .map_err(|_| value_error(format!("{name} group must be >= 0, got {group}")))?;
            fixed.push((group, pose, solid));
        }
        Ok(Self {
            field: Field::new(arms, fixed)?,
        })
    }

    #[getter]
    fn dof(&self) -> usize {
        self.field.dof()
    }

    #[getter]
    fn arms(&self) -> usize {
        self.field.arms()
    }

    #[getter]
    fn groups(&self) -> usize {
        self.field.groups()
    }

    /// Signed distances from `points` (N, 3) to each arm at joint angles `q` (A, D), then
    /// to each group: (N, A + G); or, for B clouds, `points` (B, N, 3) and `q` (B, A, D):
    /// (B, N, A + G).
    fn distances<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        points: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let (a, d, c) = (self.field.arms(), self.field.dof(), self.field.channels());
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
            vec![clouds, n, c]
        } else {
            vec![n, c]
        };
        to_numpy(py, shape, out)
    }
}
