//! The speed and separation monitor's binding: the arms' models, checked once; verdicts
//! for N commands of every arm at a time (the cells of a batch), on rayon's threads with
//! the GIL released.

use super::args::{check_shape, floats_shaped, int_array, rigid_matrices, to_numpy, value_error};
use super::kinematic::arm_arg;
use crate::ssm::{Element, Monitor, Params, Verdict};
use numpy::PyArray2;
use pyo3::prelude::*;
use rayon::prelude::*;

/// Scales, stops, slowings, separations and protective distances, (N, A) each.
type Verdicts<'py> = (
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray2<bool>>,
    Bound<'py, PyArray2<bool>>,
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray2<f64>>,
);

/// Below this many commands the verdicts run on the calling thread: rayon's hand-off
/// costs more than a few verdicts.
const PARALLEL_FROM: usize = 8;

/// The speed and separation monitors of A arms (see `ssm.rs`).
#[pyclass(module = "mldenv._core", frozen)]
pub(super) struct SeparationMonitor {
    monitors: Vec<Monitor>,
}

impl SeparationMonitor {
    fn arm(&self, arm: i64) -> PyResult<&Monitor> {
        usize::try_from(arm)
            .ok()
            .and_then(|a| self.monitors.get(a))
            .ok_or_else(|| {
                value_error(format!(
                    "arm must lie in [0, {}), got {arm}",
                    self.monitors.len()
                ))
            })
    }
}

#[pymethods]
impl SeparationMonitor {
    #[new]
    #[pyo3(signature = (arms, reaction_time, stopping_time, intrusion, person_uncertainty, robot_uncertainty))]
    fn new(
        py: Python<'_>,
        arms: &Bound<'_, PyAny>,
        reaction_time: f64,
        stopping_time: f64,
        intrusion: f64,
        person_uncertainty: f64,
        robot_uncertainty: f64,
    ) -> PyResult<Self> {
        let params = Params::new(
            reaction_time,
            stopping_time,
            intrusion,
            person_uncertainty,
            robot_uncertainty,
        )?;
        let mut monitors = Vec::new();
        for (a, arm) in arms
            .try_iter()
            .map_err(|_| value_error("arms must be a sequence of arms"))?
            .enumerate()
        {
            monitors.push(Monitor::new(
                arm_arg(py, &format!("arms[{a}]"), &arm?)?,
                params,
            ));
        }
        let Some(first) = monitors.first() else {
            return Err(value_error("arms must hold at least one arm"));
        };
        if monitors.iter().any(|m| m.dof() != first.dof()) {
            return Err(value_error("arms must have as many joint angles each"));
        }
        Ok(Self { monitors })
    }

    #[getter]
    fn dof(&self) -> usize {
        self.monitors[0].dof()
    }

    fn __len__(&self) -> usize {
        self.monitors.len()
    }

    /// (P, 7) each solid's holding capsule of arm `arm` at joint angles `q`:
    /// `[a, b, radius]`.
    fn capsules<'py>(
        &self,
        py: Python<'py>,
        arm: i64,
        q: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let monitor = self.arm(arm)?;
        let d = monitor.dof();
        let q = floats_shaped(q, "q", &[Some(d)], &["D"])?;
        let caps = monitor.capsules(q.values())?;
        let n = caps.len();
        let data = caps
            .iter()
            .flat_map(|(a, b, r)| [a.x, a.y, a.z, b.x, b.y, b.z, *r])
            .collect();
        to_numpy(py, (n, 7), data)
    }

    /// Verdicts on N commands of each arm: joint angles `q` and velocities `qdot`
    /// (N, A, D), the arms' velocities now `current` (N, A, D; None: at rest), and the
    /// people about command `i`, `counts[i]` consecutive rows of `people` (M, 7) and
    /// `speeds` (M,). A command with no joint faster than `still` is at rest: never
    /// stopped or slowed. With `body` (C, 7), a person's capsules in their own frame,
    /// `people` are instead the people's frames (P, 4, 4), `speeds` one per person (P,)
    /// and `counts` people per command: each person is the body placed at their frame.
    #[pyo3(signature = (q, qdot, people, speeds, counts, current=None, still=0.0, body=None))]
    #[allow(clippy::too_many_arguments)]
    fn verdicts<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        qdot: &Bound<'py, PyAny>,
        people: &Bound<'py, PyAny>,
        speeds: &Bound<'py, PyAny>,
        counts: &Bound<'py, PyAny>,
        current: Option<&Bound<'py, PyAny>>,
        still: f64,
        body: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Verdicts<'py>> {
        if !(still.is_finite() && still >= 0.0) {
            return Err(value_error(format!(
                "still must be finite and >= 0, got {still}"
            )));
        }
        let (arms, d) = (self.monitors.len(), self.dof());
        let q = floats_shaped(q, "q", &[None, Some(arms), Some(d)], &["N", "A", "D"])?;
        let n = q.shape[0];
        let qdot = floats_shaped(
            qdot,
            "qdot",
            &[Some(n), Some(arms), Some(d)],
            &["N", "A", "D"],
        )?;
        let current = current
            .map(|c| {
                floats_shaped(
                    c,
                    "current",
                    &[Some(n), Some(arms), Some(d)],
                    &["N", "A", "D"],
                )
            })
            .transpose()?;
        let rest = vec![0.0; n * arms * d];
        let cv = current.as_ref().map_or(&rest[..], |c| c.values());
        // The people's elements, and how many each of the `counts` is (a body's capsules).
        let (elements, per_person) = match body {
            Some(body) => {
                let poses = rigid_matrices(people, "people")?;
                let body = floats_shaped(body, "body", &[None, Some(7)], &["C", "7"])?;
                let p = poses.len();
                let speeds = floats_shaped(speeds, "speeds", &[Some(p)], &["P"])?;
                let placed = Element::placed(body.values(), &poses, speeds.values())?;
                (placed, body.shape[0])
            }
            None => {
                let people = floats_shaped(people, "people", &[None, Some(7)], &["M", "7"])?;
                let m = people.shape[0];
                let speeds = floats_shaped(speeds, "speeds", &[Some(m)], &["M"])?;
                (Element::rows(people.values(), speeds.values())?, 1)
            }
        };
        let m = elements.len() / per_person;
        let (counts, shape) = int_array(counts, "counts")?;
        check_shape("counts", &shape, &[Some(n)], &["N"])?;
        // Checked: counts near i64's limits must not wrap around to a plausible sum.
        let total = counts.iter().try_fold(0usize, |acc, &c| {
            usize::try_from(c).ok().and_then(|c| acc.checked_add(c))
        });
        if total != Some(m) {
            return Err(value_error(format!(
                "counts must be >= 0 and sum to the {m} rows of people, got {counts:?}"
            )));
        }
        let mut starts = Vec::with_capacity(n + 1);
        starts.push(0usize);
        for &c in &counts {
            starts.push(starts[starts.len() - 1] + c as usize * per_person);
        }
        let (qv, vv, monitors) = (q.values(), qdot.values(), &self.monitors);
        let one = |k: usize| {
            let (i, a) = (k / arms, k % arms);
            monitors[a].verdict(
                &qv[k * d..(k + 1) * d],
                &vv[k * d..(k + 1) * d],
                &cv[k * d..(k + 1) * d],
                &elements[starts[i]..starts[i + 1]],
            )
        };
        let verdicts = if n * arms < PARALLEL_FROM {
            (0..n * arms).map(one).collect::<crate::Result<Vec<_>>>()?
        } else {
            py.detach(|| {
                (0..n * arms)
                    .into_par_iter()
                    .map(one)
                    .collect::<crate::Result<Vec<_>>>()
            })?
        };
        let moving: Vec<bool> = (0..n * arms)
            .map(|k| vv[k * d..(k + 1) * d].iter().any(|v| v.abs() > still))
            .collect();
        let shape = (n, arms);
        // A flag of the verdicts, said only of commands that move.
        let flagged = |f: fn(&Verdict) -> bool| {
            verdicts
                .iter()
                .zip(&moving)
                .map(move |(v, &m)| m && f(v))
                .collect()
        };
        Ok((
            to_numpy(py, shape, verdicts.iter().map(|v| v.scale).collect())?,
            to_numpy(py, shape, flagged(|v| v.stop))?,
            to_numpy(py, shape, flagged(|v| v.scale < 1.0))?,
            to_numpy(py, shape, verdicts.iter().map(|v| v.separation).collect())?,
            to_numpy(py, shape, verdicts.iter().map(|v| v.protective).collect())?,
        ))
    }
}
