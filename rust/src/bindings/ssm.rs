//! The speed and separation monitor's binding: one arm's model, checked once; verdicts
//! for N commands at a time (the cells of a batch), on rayon's threads with the GIL
//! released.

use super::kinematic::arm_arg;
use super::{check_shape, floats_shaped, int_array, to_numpy, value_error};
use crate::ssm::{Element, Monitor, Params};
use numpy::{PyArray1, PyArray2};
use pyo3::prelude::*;
use rayon::prelude::*;

/// Scales, stops, separations and protective distances, one each per command.
type Verdicts<'py> = (
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
);

/// An arm's speed and separation monitor (see `ssm.rs`).
#[pyclass(module = "mldenv._core", frozen)]
pub(super) struct SeparationMonitor {
    monitor: Monitor,
}

#[pymethods]
impl SeparationMonitor {
    #[new]
    #[pyo3(signature = (arm, reaction_time, stopping_time, intrusion, person_uncertainty, robot_uncertainty))]
    fn new(
        py: Python<'_>,
        arm: &Bound<'_, PyAny>,
        reaction_time: f64,
        stopping_time: f64,
        intrusion: f64,
        person_uncertainty: f64,
        robot_uncertainty: f64,
    ) -> PyResult<Self> {
        let arm = arm_arg(py, "arm", arm)?;
        let params = Params::new(
            reaction_time,
            stopping_time,
            intrusion,
            person_uncertainty,
            robot_uncertainty,
        )?;
        Ok(Self {
            monitor: Monitor::new(arm, params),
        })
    }

    #[getter]
    fn dof(&self) -> usize {
        self.monitor.dof()
    }

    /// (P, 7) each solid's holding capsule at joint angles `q`: `[a, b, radius]`.
    fn capsules<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let d = self.monitor.dof();
        let q = floats_shaped(q, "q", &[Some(d)], &["D"])?;
        let caps = self.monitor.capsules(q.values())?;
        let n = caps.len();
        let data = caps
            .iter()
            .flat_map(|(a, b, r)| [a.x, a.y, a.z, b.x, b.y, b.z, *r])
            .collect();
        to_numpy(py, (n, 7), data)
    }

    /// Verdicts on N commands: joint angles `q` and velocities `qdot` (N, D), and the
    /// people about each, `counts[i]` consecutive rows of `people` (M, 7) and `speeds`
    /// (M,) for command `i`.
    fn verdicts<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        qdot: &Bound<'py, PyAny>,
        people: &Bound<'py, PyAny>,
        speeds: &Bound<'py, PyAny>,
        counts: &Bound<'py, PyAny>,
    ) -> PyResult<Verdicts<'py>> {
        let d = self.monitor.dof();
        let q = floats_shaped(q, "q", &[None, Some(d)], &["N", "D"])?;
        let n = q.shape[0];
        let qdot = floats_shaped(qdot, "qdot", &[Some(n), Some(d)], &["N", "D"])?;
        let people = floats_shaped(people, "people", &[None, Some(7)], &["M", "7"])?;
        let m = people.shape[0];
        let speeds = floats_shaped(speeds, "speeds", &[Some(m)], &["M"])?;
        let (counts, shape) = int_array(counts, "counts")?;
        check_shape("counts", &shape, &[Some(n)], &["N"])?;
        if counts.iter().any(|&c| c < 0) || counts.iter().sum::<i64>() != m as i64 {
            return Err(value_error(format!(
                "counts must be >= 0 and sum to the {m} rows of people, got {counts:?}"
            )));
        }
        let elements = Element::rows(people.values(), speeds.values())?;
        let mut starts = Vec::with_capacity(n + 1);
        starts.push(0usize);
        for &c in &counts {
            starts.push(starts[starts.len() - 1] + c as usize);
        }
        let (qv, vv, monitor) = (q.values(), qdot.values(), &self.monitor);
        let verdicts = py.detach(|| {
            (0..n)
                .into_par_iter()
                .map(|i| {
                    monitor.verdict(
                        &qv[i * d..(i + 1) * d],
                        &vv[i * d..(i + 1) * d],
                        &elements[starts[i]..starts[i + 1]],
                    )
                })
                .collect::<crate::Result<Vec<_>>>()
        })?;
        Ok((
            to_numpy(py, n, verdicts.iter().map(|v| v.scale).collect())?,
            to_numpy(py, n, verdicts.iter().map(|v| v.stop).collect())?,
            to_numpy(py, n, verdicts.iter().map(|v| v.separation).collect())?,
            to_numpy(py, n, verdicts.iter().map(|v| v.protective).collect())?,
        ))
    }
}
