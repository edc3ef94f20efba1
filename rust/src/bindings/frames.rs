//! Rigid transforms: PyBullet poses to matrices and back, inverses, points into a base frame.

use super::args::{
    floats_shaped, isometry_arg, matrix_out, points_arg, to_numpy, value_error, vec3_arg, ArrayPair,
};
use crate::frames;
use nalgebra::Isometry3;
use numpy::{IntoPyArray, PyArray2, PyArray3};
use pyo3::prelude::*;

/// Applies a rigid (4, 4) transform to (N, 3) points.
#[pyfunction]
pub(super) fn transform_points<'py>(
    py: Python<'py>,
    transform: &Bound<'py, PyAny>,
    points: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let iso = isometry_arg(transform, "transform")?;
    let p = points_arg(points, "points")?;
    let n = p.shape[0];
    let v = p.values();
    let out = py.detach(|| frames::transform_points(&iso, v))?;
    to_numpy(py, (n, 3), out)
}

/// A PyBullet pose from a position and an `[x, y, z, w]` quaternion, errors said of the
/// Python argument names given.
fn pose_arg(
    position: &Bound<'_, PyAny>,
    quaternion: &Bound<'_, PyAny>,
    names: (&'static str, &'static str),
) -> PyResult<Isometry3<f64>> {
    let p = vec3_arg(position, names.0)?;
    let q = floats_shaped(quaternion, names.1, &[Some(4)], &["4"])?;
    let qv = q.values();
    let rotation = frames::rotation_from_xyzw([qv[0], qv[1], qv[2], qv[3]])
        .map_err(|e| e.with_arg(names.1))?;
    Ok(Isometry3::from_parts(
        nalgebra::Translation3::new(p[0], p[1], p[2]),
        rotation,
    ))
}

/// The (4, 4) matrix of a PyBullet pose: position (3,) and `[x, y, z, w]` quaternion (4,).
#[pyfunction]
pub(super) fn pose_to_matrix<'py>(
    py: Python<'py>,
    position: &Bound<'py, PyAny>,
    quaternion: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    matrix_out(
        py,
        &pose_arg(position, quaternion, ("position", "quaternion"))?,
    )
}

/// The (N, 4, 4) matrices of N PyBullet poses: positions (N, 3), `[x, y, z, w]`
/// quaternions (N, 4).
#[pyfunction]
pub(super) fn poses_to_matrices<'py>(
    py: Python<'py>,
    positions: &Bound<'py, PyAny>,
    quaternions: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray3<f64>>> {
    let p = points_arg(positions, "positions")?;
    let n = p.shape[0];
    let q = floats_shaped(quaternions, "quaternions", &[Some(n), Some(4)], &["N", "4"])?;
    let (pv, qv) = (p.values(), q.values());
    crate::error::check_coordinates("positions", pv)?;
    crate::error::check_finite("quaternions", qv)?;
    let mut out = Vec::with_capacity(16 * n);
    for (i, (t, r)) in pv.chunks_exact(3).zip(qv.chunks_exact(4)).enumerate() {
        // Finite, so only a zero quaternion fails.
        let rotation = frames::rotation_from_xyzw([r[0], r[1], r[2], r[3]])
            .map_err(|_| value_error(format!("quaternions[{i}] must have a non-zero norm")))?;
        let iso = Isometry3::from_parts(nalgebra::Translation3::new(t[0], t[1], t[2]), rotation);
        out.extend_from_slice(&frames::isometry_to_matrix(&iso));
    }
    to_numpy(py, (n, 4, 4), out)
}

/// The PyBullet pose of a rigid (4, 4) matrix: position (3,), `[x, y, z, w]` quaternion (4,).
#[pyfunction]
pub(super) fn matrix_to_pose<'py>(
    py: Python<'py>,
    transform: &Bound<'py, PyAny>,
) -> PyResult<ArrayPair<'py, f64, f64>> {
    let iso = isometry_arg(transform, "transform")?;
    let t = iso.translation.vector;
    Ok((
        vec![t[0], t[1], t[2]].into_pyarray(py),
        frames::rotation_to_xyzw(&iso.rotation)
            .to_vec()
            .into_pyarray(py),
    ))
}

/// The inverse of a rigid (4, 4) transform.
#[pyfunction]
pub(super) fn invert_transform<'py>(
    py: Python<'py>,
    transform: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    matrix_out(py, &isometry_arg(transform, "transform")?.inverse())
}

/// World points (N, 3) in the frame of a base at PyBullet pose (position, quaternion).
#[pyfunction]
pub(super) fn world_to_base<'py>(
    py: Python<'py>,
    points: &Bound<'py, PyAny>,
    base_position: &Bound<'py, PyAny>,
    base_orientation: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let pose = pose_arg(
        base_position,
        base_orientation,
        ("base_position", "base_orientation"),
    )?;
    let inv = frames::world_to_frame(&pose);
    let p = points_arg(points, "points")?;
    let n = p.shape[0];
    let v = p.values();
    let out = py.detach(|| frames::transform_points(&inv, v))?;
    to_numpy(py, (n, 3), out)
}
