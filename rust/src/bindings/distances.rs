//! DBSCAN, link sampling, nearest points and distances to segments, capsules and bodies.

use super::args::{
    check_shape, float_array, floats_shaped, labelled_cloud, points_and_segment, points_arg,
    rigid_matrices, to_numpy, value_error, vec3_arg,
};
use crate::{dbscan as dbscan_kernel, nearest, sampling};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray3, PyArrayDyn};
use pyo3::prelude::*;

/// `sklearn.cluster.DBSCAN(eps, min_samples).fit_predict(points)`: (N,) int64 labels.
#[pyfunction]
#[pyo3(signature = (points, eps, min_samples))]
pub(super) fn dbscan<'py>(
    py: Python<'py>,
    points: &Bound<'py, PyAny>,
    eps: f64,
    min_samples: i64,
) -> PyResult<Bound<'py, PyArray1<i64>>> {
    let pts = points_arg(points, "points")?;
    if min_samples < 1 {
        return Err(value_error(format!(
            "min_samples must be >= 1, got {min_samples}"
        )));
    }
    let v = pts.values();
    let labels = py.detach(|| dbscan_kernel::dbscan(v, eps, min_samples as usize))?;
    Ok(labels.into_pyarray(py))
}

fn link_count(n: i64) -> PyResult<usize> {
    let max = sampling::MAX_LINK_SAMPLES as i64;
    if !(2..=max).contains(&n) {
        return Err(value_error(format!(
            "n must be in 2..={max} (both endpoints included), got {n}"
        )));
    }
    Ok(n as usize)
}

/// `n` points from `start` to `end`, both included: (n, 3).
#[pyfunction]
#[pyo3(signature = (start, end, n = 100))]
pub(super) fn sample_link<'py>(
    py: Python<'py>,
    start: &Bound<'py, PyAny>,
    end: &Bound<'py, PyAny>,
    n: i64,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let n = link_count(n)?;
    let pts = sampling::sample_link(vec3_arg(start, "start")?, vec3_arg(end, "end")?, n)?;
    to_numpy(py, (n, 3), pts)
}

/// `n` points per link for L links: (L, n, 3).
#[pyfunction]
#[pyo3(signature = (starts, ends, n = 100))]
pub(super) fn sample_links<'py>(
    py: Python<'py>,
    starts: &Bound<'py, PyAny>,
    ends: &Bound<'py, PyAny>,
    n: i64,
) -> PyResult<Bound<'py, PyArray3<f64>>> {
    let n = link_count(n)?;
    let s = points_arg(starts, "starts")?;
    let l = s.shape[0];
    let e = floats_shaped(ends, "ends", &[Some(l), Some(3)], &["L", "3"])?;
    let (sv, ev) = (s.values(), e.values());
    let pts = py.detach(|| sampling::sample_links(sv, ev, n))?;
    to_numpy(py, (l, n, 3), pts)
}

fn nearest_arrays(near: &[nearest::Nearest], cloud: &[f64]) -> (Vec<f64>, Vec<f64>, Vec<i64>) {
    let mut pts = Vec::new();
    let mut dist = Vec::new();
    let mut idx = Vec::new();
    for n in near {
        for (&i, &d) in n.indices.iter().zip(&n.distances) {
            pts.extend_from_slice(&cloud[3 * i..3 * i + 3]);
            dist.push(d);
            idx.push(i as i64);
        }
    }
    (pts, dist, idx)
}

type NearestResult<'py> = (
    Bound<'py, PyArrayDyn<f64>>,
    Bound<'py, PyArrayDyn<f64>>,
    Bound<'py, PyArrayDyn<i64>>,
);

/// The nearest cloud point of each query: points (Q, 3), distances (Q,), indices (Q,);
/// with `labels`, the same within each cluster: (K, Q, 3), (K, Q), (K, Q).
#[pyfunction]
#[pyo3(signature = (cloud, queries, labels = None))]
pub(super) fn nearest_points<'py>(
    py: Python<'py>,
    cloud: &Bound<'py, PyAny>,
    queries: &Bound<'py, PyAny>,
    labels: Option<&Bound<'py, PyAny>>,
) -> PyResult<NearestResult<'py>> {
    let (c, labs) = match labels {
        Some(labels) => {
            let (c, labs) = labelled_cloud(cloud, labels)?;
            (c, Some(labs))
        }
        None => (points_arg(cloud, "cloud")?, None),
    };
    let q = points_arg(queries, "queries")?;
    let nq = q.shape[0];
    let (cv, qv) = (c.values(), q.values());
    let (near, lead) = match &labs {
        Some(labs) => {
            let near = py.detach(|| nearest::nearest_points_per_cluster(cv, labs, qv))?;
            let k = near.len();
            (near, vec![k])
        }
        None => (vec![py.detach(|| nearest::nearest_points(cv, qv))?], vec![]),
    };
    let (pts, dist, idx) = nearest_arrays(&near, cv);
    let dims = |tail: &[usize]| -> Vec<usize> { lead.iter().chain(tail).copied().collect() };
    Ok((
        to_numpy(py, dims(&[nq, 3]), pts)?,
        to_numpy(py, dims(&[nq]), dist)?,
        to_numpy(py, dims(&[nq]), idx)?,
    ))
}

/// Distance of each point to the segment `a`-`b` (parry3d): (N,).
#[pyfunction]
pub(super) fn point_segment_distance<'py>(
    py: Python<'py>,
    points: &Bound<'py, PyAny>,
    a: &Bound<'py, PyAny>,
    b: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let (p, a, b) = points_and_segment(points, a, b)?;
    let v = p.values();
    Ok(py
        .detach(|| nearest::point_segment_distances(v, a, b))?
        .into_pyarray(py))
}

/// Signed distance of each point to the capsule `a`-`b` of `radius`: (N,), < 0 inside.
#[pyfunction]
pub(super) fn point_capsule_distance<'py>(
    py: Python<'py>,
    points: &Bound<'py, PyAny>,
    a: &Bound<'py, PyAny>,
    b: &Bound<'py, PyAny>,
    radius: f64,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let (p, a, b) = points_and_segment(points, a, b)?;
    let v = p.values();
    Ok(py
        .detach(|| nearest::point_capsule_distances(v, a, b, radius))?
        .into_pyarray(py))
}

/// Signed distance (P, N) from points to a body of capsules at each of P (4, 4) poses:
/// `points` (N, 3) shared by every pose or (P, N, 3) one set per pose, `capsules` (C, 7)
/// rows of start, end and radius in the body's frame.
#[pyfunction]
pub(super) fn body_distances<'py>(
    py: Python<'py>,
    poses: &Bound<'py, PyAny>,
    points: &Bound<'py, PyAny>,
    capsules: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let isos = rigid_matrices(poses, "poses")?;
    let pts = float_array(points, "points")?;
    let per_pose = pts.shape.len() == 3;
    if per_pose {
        check_shape(
            "points",
            &pts.shape,
            &[Some(isos.len()), None, Some(3)],
            &["P", "N", "3"],
        )?;
    } else {
        check_shape("points", &pts.shape, &[None, Some(3)], &["N", "3"])?;
    }
    let n = pts.shape[pts.shape.len() - 2];
    let caps = floats_shaped(capsules, "capsules", &[None, Some(7)], &["C", "7"])?;
    let (pv, cv) = (pts.values(), caps.values());
    let out = py.detach(|| nearest::body_distances(&isos, pv, per_pose, cv))?;
    to_numpy(py, (isos.len(), n), out)
}
