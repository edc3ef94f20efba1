//! The kinematic cell's binding: N cells of one model, built once from arrays, stepped
//! together on rayon's threads with the GIL released.

use super::args::{check_shape, floats_shaped, int_array, isometry_arg, to_numpy, value_error};
use crate::cell::{self, Arm, Cell, Fixture, Part, State};
use crate::collide::Solid;
use crate::kinematics::{unit_axis, Chain, Joint};
use crate::walk::Walk;
use nalgebra::Isometry3;
use numpy::{PyArray1, PyArray2, PyArray3, PyArray4};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use rayon::prelude::*;

/// Runs `f`, prefixing the message of any `ValueError` it raises with `prefix`: errors
/// about an element of a nested argument name where it sits (`parts[0][3] radius ...`).
fn within<T>(py: Python<'_>, prefix: &str, f: impl FnOnce() -> PyResult<T>) -> PyResult<T> {
    f().map_err(|e| {
        if e.is_instance_of::<PyValueError>(py) {
            value_error(format!("{prefix} {}", e.value(py)))
        } else {
            e
        }
    })
}

/// A solid from `(kind, params (3,), vertices (V, 3) or None, margin)`.
fn solid_arg(
    kind: &str,
    params: &Bound<'_, PyAny>,
    vertices: &Bound<'_, PyAny>,
    margin: f64,
) -> PyResult<Solid> {
    let p = floats_shaped(params, "params", &[Some(3)], &["3"])?;
    let p = p.values();
    Ok(match kind {
        "capsule" => Solid::capsule(p[0], p[1])?,
        "box" => Solid::cuboid([p[0], p[1], p[2]], margin)?,
        "ball" => Solid::ball(p[0])?,
        "convex" => {
            let v = floats_shaped(vertices, "vertices", &[None, Some(3)], &["V", "3"])?;
            let rows: Vec<[f64; 3]> = v
                .values()
                .chunks_exact(3)
                .map(|r| [r[0], r[1], r[2]])
                .collect();
            Solid::convex(&rows, margin)?
        }
        other => {
            return Err(value_error(format!(
                "kind must be 'capsule', 'box', 'ball' or 'convex', got {other:?}"
            )))
        }
    })
}

/// A placed solid's tuple `(key, pose, kind, params, vertices, margin)`: its key (what it
/// belongs to: a link, a group, whether it is the table; of type `K`), its pose and the
/// solid. Errors name the item `name` (`parts[0]`) with the tuple's `layout`, and the pose
/// `pose`.
pub(super) fn placed_solid<'py, K>(
    py: Python<'py>,
    item: &Bound<'py, PyAny>,
    name: &str,
    layout: &str,
    pose: &'static str,
) -> PyResult<(K, Isometry3<f64>, Solid)>
where
    K: for<'a> FromPyObject<'a, 'py>,
{
    type Tuple<'py> = (
        Bound<'py, PyAny>,
        Bound<'py, PyAny>,
        String,
        Bound<'py, PyAny>,
        Bound<'py, PyAny>,
        f64,
    );
    let layout_error = || value_error(format!("{name} must be {layout}"));
    let (key, at, kind, params, vertices, margin): Tuple =
        item.extract().map_err(|_| layout_error())?;
    let key: K = key.extract().map_err(|_| layout_error())?;
    within(py, name, || {
        Ok((
            key,
            isometry_arg(&at, pose)?,
            solid_arg(&kind, &params, &vertices, margin)?,
        ))
    })
}

/// An arm from its model's tuple; errors name it `name` (`arms[0]`, `arm`).
pub(super) fn arm_arg(py: Python<'_>, name: &str, obj: &Bound<'_, PyAny>) -> PyResult<Arm> {
    type ArmTuple<'py> = (
        Bound<'py, PyAny>,
        Bound<'py, PyAny>,
        Bound<'py, PyAny>,
        Bound<'py, PyAny>,
        Bound<'py, PyAny>,
        Bound<'py, PyAny>,
        Bound<'py, PyAny>,
        Bound<'py, PyAny>,
    );
    let (base, parents, origins, axes, actuated, lower, upper, parts): ArmTuple =
        obj.extract().map_err(|_| {
            value_error(format!(
                "{name} must be (base, parents, origins, axes, actuated, lower, upper, parts)"
            ))
        })?;
    within(py, name, || {
        let base = isometry_arg(&base, "base")?;
        let (parents, shape) = int_array(&parents, "parents")?;
        check_shape("parents", &shape, &[None], &["J"])?;
        let j = parents.len();
        let origins = floats_shaped(
            &origins,
            "origins",
            &[Some(j), Some(4), Some(4)],
            &["J", "4", "4"],
        )?;
        let axes = floats_shaped(&axes, "axes", &[Some(j), Some(3)], &["J", "3"])?;
        let mut joints = Vec::with_capacity(j);
        for (i, &p) in parents.iter().enumerate() {
            let origin = within(py, &format!("origins[{i}]"), || {
                let m: [f64; 16] = origins.values()[16 * i..16 * i + 16]
                    .try_into()
                    .unwrap_or([0.0; 16]);
                Ok(crate::frames::isometry_from_matrix(&m)?)
            })?;
            let axis: [f64; 3] = [
                axes.values()[3 * i],
                axes.values()[3 * i + 1],
                axes.values()[3 * i + 2],
            ];
            let axis = if axis == [0.0; 3] {
                None
            } else {
                Some(unit_axis(axis)?)
            };
            let parent = if p < 0 {
                None
            } else {
                Some(usize::try_from(p).map_err(|_| value_error("parents out of range"))?)
            };
            joints.push(Joint {
                parent,
                origin,
                axis,
            });
        }
        let (act, shape) = int_array(&actuated, "actuated")?;
        check_shape("actuated", &shape, &[None], &["D"])?;
        let d = act.len();
        let act = act
            .iter()
            .map(|&i| {
                usize::try_from(i)
                    .map_err(|_| value_error(format!("actuated must be >= 0, got {i}")))
            })
            .collect::<PyResult<Vec<usize>>>()?;
        let lower = floats_shaped(&lower, "lower", &[Some(d)], &["D"])?
            .values()
            .to_vec();
        let upper = floats_shaped(&upper, "upper", &[Some(d)], &["D"])?
            .values()
            .to_vec();
        let chain = Chain::new(base, joints, act, lower, upper)?;
        let mut out = Vec::new();
        for (i, item) in parts.try_iter()?.enumerate() {
            let name = format!("parts[{i}]");
            let layout = "(link, local, kind, params, vertices, margin)";
            let (link, local, solid) = placed_solid::<i64>(py, &item?, &name, layout, "local")?;
            out.push(Part {
                link: usize::try_from(link).ok(),
                local,
                solid,
            });
        }
        Ok(Arm::new(chain, out)?)
    })
}

/// People's poses and presence.
type PeoplePoses<'py> = (Bound<'py, PyArray4<f64>>, Bound<'py, PyArray2<bool>>);
/// Contacts per kind, stop times and stop kinds.
type Reports<'py> = (
    Bound<'py, PyArray3<i64>>,
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray2<i64>>,
);

/// N cells of one model (see `cell.rs`), each with its own state.
#[pyclass(module = "mldenv._core")]
pub(super) struct KinematicCells {
    cell: Cell,
    states: Vec<State>,
}

impl KinematicCells {
    fn index(&self, cell: i64) -> PyResult<usize> {
        usize::try_from(cell)
            .ok()
            .filter(|&c| c < self.states.len())
            .ok_or_else(|| {
                value_error(format!(
                    "cell must lie in [0, {}), got {cell}",
                    self.states.len()
                ))
            })
    }

    fn arm(&self, arm: i64) -> PyResult<usize> {
        usize::try_from(arm)
            .ok()
            .filter(|&a| a < 2)
            .ok_or_else(|| value_error(format!("arm must be 0 or 1, got {arm}")))
    }

    fn dof(&self) -> usize {
        self.cell.arms[0].chain.dof()
    }

    /// `f` of every cell's state, on rayon's threads with the GIL released, the cells'
    /// values one after the other.
    fn per_cell(
        &self,
        py: Python<'_>,
        f: impl Fn(&Cell, &State) -> crate::Result<Vec<f64>> + Sync,
    ) -> PyResult<Vec<f64>> {
        let (cell, states) = (&self.cell, &self.states);
        let all = py.detach(|| {
            states
                .par_iter()
                .map(|s| f(cell, s))
                .collect::<crate::Result<Vec<Vec<f64>>>>()
        })?;
        Ok(all.concat())
    }
}

#[pymethods]
impl KinematicCells {
    #[new]
    #[pyo3(signature = (arms, fixtures, body, cells, people))]
    fn new(
        py: Python<'_>,
        arms: &Bound<'_, PyAny>,
        fixtures: &Bound<'_, PyAny>,
        body: &Bound<'_, PyAny>,
        cells: i64,
        people: i64,
    ) -> PyResult<Self> {
        let arms: Vec<Bound<'_, PyAny>> = arms
            .try_iter()
            .map_err(|_| value_error("arms must be a sequence of two arms"))?
            .collect::<PyResult<_>>()?;
        if arms.len() != 2 {
            return Err(value_error(format!(
                "arms must hold two arms, got {}",
                arms.len()
            )));
        }
        let arms = [
            arm_arg(py, "arms[0]", &arms[0])?,
            arm_arg(py, "arms[1]", &arms[1])?,
        ];
        if arms[0].chain.dof() != arms[1].chain.dof() {
            return Err(value_error("arms must have as many joint angles each"));
        }
        let mut fx = Vec::new();
        for (i, item) in fixtures.try_iter()?.enumerate() {
            let name = format!("fixtures[{i}]");
            let layout = "(table, pose, kind, params, vertices, margin)";
            let (table, pose, solid) = placed_solid::<bool>(py, &item?, &name, layout, "pose")?;
            fx.push(Fixture::new(table, pose, solid));
        }
        let mut parts = Vec::new();
        for (i, item) in body.try_iter()?.enumerate() {
            let (local, kind, params, vertices, margin): (
                Bound<'_, PyAny>,
                String,
                Bound<'_, PyAny>,
                Bound<'_, PyAny>,
                f64,
            ) = item?.extract().map_err(|_| {
                value_error(format!(
                    "body[{i}] must be (local, kind, params, vertices, margin)"
                ))
            })?;
            parts.push(within(py, &format!("body[{i}]"), || {
                Ok((
                    isometry_arg(&local, "local")?,
                    solid_arg(&kind, &params, &vertices, margin)?,
                ))
            })?);
        }
        let n = usize::try_from(cells)
            .ok()
            .filter(|&n| n >= 1)
            .ok_or_else(|| value_error(format!("cells must be >= 1, got {cells}")))?;
        let people = usize::try_from(people)
            .map_err(|_| value_error(format!("people must be >= 0, got {people}")))?;
        let cell = Cell::new(arms, fx, parts);
        // Every cell starts at zero angles clipped into the limits, at t = 0, no one in.
        let start: [Vec<f64>; 2] = [0, 1].map(|a| {
            let chain = &cell.arms[a].chain;
            (0..chain.dof())
                .map(|i| 0.0f64.clamp(chain.lower()[i], chain.upper()[i]))
                .collect()
        });
        let states = (0..n)
            .map(|_| State {
                q: start.clone(),
                t: 0.0,
                walks: vec![None; people],
            })
            .collect();
        Ok(Self { cell, states })
    }

    fn __len__(&self) -> usize {
        self.states.len()
    }

    /// Joint angles per arm.
    #[getter(dof)]
    fn dof_py(&self) -> usize {
        self.dof()
    }

    /// People slots per cell.
    #[getter]
    fn people(&self) -> usize {
        self.states[0].walks.len()
    }

    fn set_angles(&mut self, cell: i64, arm: i64, q: &Bound<'_, PyAny>) -> PyResult<()> {
        let (c, a) = (self.index(cell)?, self.arm(arm)?);
        let q = floats_shaped(q, "q", &[Some(self.dof())], &["D"])?
            .values()
            .to_vec();
        self.cell.arms[a].chain.check_angles("q", &q)?;
        self.states[c].q[a] = q;
        Ok(())
    }

    fn set_time(&mut self, cell: i64, t: f64) -> PyResult<()> {
        let c = self.index(cell)?;
        if !t.is_finite() {
            return Err(value_error(format!("t must be finite, got {t}")));
        }
        self.states[c].t = t;
        Ok(())
    }

    /// Sets person `slot`'s walk: `(start (2,), end (2,), speed, pause, delay, begins)`,
    /// or None for no one.
    #[pyo3(signature = (cell, slot, walk))]
    fn set_walk(&mut self, cell: i64, slot: i64, walk: Option<&Bound<'_, PyAny>>) -> PyResult<()> {
        let c = self.index(cell)?;
        let slots = self.states[c].walks.len();
        let s = usize::try_from(slot)
            .ok()
            .filter(|&s| s < slots)
            .ok_or_else(|| value_error(format!("slot must lie in [0, {slots}), got {slot}")))?;
        self.states[c].walks[s] = match walk {
            None => None,
            Some(w) => {
                let (start, end, speed, pause, delay, begins): (
                    [f64; 2],
                    [f64; 2],
                    f64,
                    f64,
                    f64,
                    f64,
                ) = w.extract().map_err(|_| {
                    value_error(
                        "walk must be (start (2,), end (2,), speed, pause, delay, begins) or None",
                    )
                })?;
                Some(Walk::new(start, end, speed, pause, delay, begins)?)
            }
        };
        Ok(())
    }

    /// (N, 2, D) joint angles.
    fn angles<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<f64>>> {
        let data = self
            .states
            .iter()
            .flat_map(|s| s.q.iter().flatten().copied())
            .collect();
        to_numpy(py, (self.states.len(), 2, self.dof()), data)
    }

    /// (N,) world times.
    fn times<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        to_numpy(
            py,
            self.states.len(),
            self.states.iter().map(|s| s.t).collect(),
        )
    }

    /// (N, J, 4, 4) world frames of arm `arm`'s links.
    fn link_poses<'py>(&self, py: Python<'py>, arm: i64) -> PyResult<Bound<'py, PyArray4<f64>>> {
        let a = self.arm(arm)?;
        let j = self.cell.arms[a].chain.links();
        let mut data = Vec::with_capacity(self.states.len() * j * 16);
        for s in &self.states {
            for f in self.cell.link_frames(a, &s.q[a]) {
                data.extend(crate::frames::isometry_to_matrix(&f));
            }
        }
        to_numpy(py, (self.states.len(), j, 4, 4), data)
    }

    /// (N, L, 3) world positions of arm `arm`'s links `links`.
    fn link_positions<'py>(
        &self,
        py: Python<'py>,
        arm: i64,
        links: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray3<f64>>> {
        let a = self.arm(arm)?;
        let (idx, shape) = int_array(links, "links")?;
        check_shape("links", &shape, &[None], &["L"])?;
        let j = self.cell.arms[a].chain.links();
        let idx = idx
            .iter()
            .map(|&l| {
                usize::try_from(l)
                    .ok()
                    .filter(|&l| l < j)
                    .ok_or_else(|| value_error(format!("links must lie in [0, {j}), got {l}")))
            })
            .collect::<PyResult<Vec<usize>>>()?;
        let mut data = Vec::with_capacity(self.states.len() * idx.len() * 3);
        for s in &self.states {
            let frames = self.cell.link_frames(a, &s.q[a]);
            for &l in &idx {
                data.extend(frames[l].translation.vector.iter().copied());
            }
        }
        to_numpy(py, (self.states.len(), idx.len(), 3), data)
    }

    /// The people now: (N, P, 4, 4) body poses and (N, P) whether each is present.
    fn people_poses<'py>(&self, py: Python<'py>) -> PyResult<PeoplePoses<'py>> {
        let p = self.people();
        let mut poses = Vec::with_capacity(self.states.len() * p * 16);
        let mut present = Vec::with_capacity(self.states.len() * p);
        for s in &self.states {
            for w in &s.walks {
                let place = w.map(|w| w.at(s.t));
                let here = place.is_some_and(|pl| pl.present);
                let iso = match place {
                    Some(pl) => nalgebra::Isometry3::from_parts(
                        nalgebra::Translation3::new(pl.xy[0], pl.xy[1], 0.0),
                        nalgebra::UnitQuaternion::from_axis_angle(
                            &nalgebra::Vector3::z_axis(),
                            pl.heading,
                        ),
                    ),
                    None => nalgebra::Isometry3::identity(),
                };
                poses.extend(crate::frames::isometry_to_matrix(&iso));
                present.push(here);
            }
        }
        let n = self.states.len();
        Ok((
            to_numpy(py, (n, p, 4, 4), poses)?,
            to_numpy(py, (n, p), present)?,
        ))
    }

    /// (N, 2, 4) gaps from each arm to the table, the other fixtures, the other arm and the
    /// people (infinite where there is none), metres.
    fn gaps<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<f64>>> {
        let data = self.per_cell(py, |cell, s| cell.gaps(s).map(|g| g.concat()))?;
        to_numpy(py, (self.states.len(), 2, 4), data)
    }

    /// (N, 2, P) gaps from each arm to each person slot (infinite where nobody is in the
    /// scene), metres.
    fn person_gaps<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<f64>>> {
        let data = self.per_cell(py, |cell, s| cell.person_gaps(s).map(|g| g.concat()))?;
        to_numpy(py, (self.states.len(), 2, self.people()), data)
    }

    /// Every cell on by `duration` seconds at joint velocities `qdot` (N, 2, D); returns
    /// the ticks in contact (N, 2, 4) per kind, and when (N, 2) (NaN: never) and by what
    /// kind (N, 2) (-1: none) each arm's protective stop engaged.
    fn advance<'py>(
        &mut self,
        py: Python<'py>,
        qdot: &Bound<'py, PyAny>,
        duration: f64,
        ticks: i64,
    ) -> PyResult<Reports<'py>> {
        let n = self.states.len();
        let d = self.dof();
        let v = floats_shaped(qdot, "qdot", &[Some(n), Some(2), Some(d)], &["N", "2", "D"])?;
        crate::error::check_finite("qdot", v.values())?;
        let ticks = usize::try_from(ticks)
            .ok()
            .filter(|&t| t >= 1)
            .ok_or_else(|| value_error(format!("ticks must be >= 1, got {ticks}")))?;
        let values = v.values();
        let cell = &self.cell;
        let states = &mut self.states;
        let reports = py.detach(|| {
            states
                .par_iter_mut()
                .enumerate()
                .map(|(i, s)| {
                    let row = &values[i * 2 * d..(i + 1) * 2 * d];
                    cell.advance(s, [&row[..d], &row[d..]], duration, ticks)
                })
                .collect::<crate::Result<Vec<[cell::ArmReport; 2]>>>()
        })?;
        let mut contacts = Vec::with_capacity(n * 8);
        let mut when = Vec::with_capacity(n * 2);
        let mut kind = Vec::with_capacity(n * 2);
        for r in &reports {
            for arm in r {
                contacts.extend(arm.contacts.iter().map(|&c| i64::from(c)));
                when.push(arm.stopped.map_or(f64::NAN, |s| s.0));
                kind.push(arm.stopped.map_or(-1, |s| s.1 as i64));
            }
        }
        Ok((
            to_numpy(py, (n, 2, 4), contacts)?,
            to_numpy(py, (n, 2), when)?,
            to_numpy(py, (n, 2), kind)?,
        ))
    }
}
