//! The binding layer: converts and validates Python arguments, runs the pure kernels with
//! the GIL released, and hands results to NumPy without copying them. One module per
//! kernel family, over the argument readers of `args`.

mod args;
mod camera;
mod cellfield;
mod distances;
mod features;
mod frames;
mod kinematic;
mod ssm;

use crate::error::GeometryError;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

impl From<GeometryError> for PyErr {
    fn from(e: GeometryError) -> PyErr {
        PyValueError::new_err(e.to_string())
    }
}

/// The native core of mldenv; use it through `mldenv.geometry`.
#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(distances::dbscan, m)?)?;
    m.add_function(wrap_pyfunction!(camera::deproject, m)?)?;
    m.add_function(wrap_pyfunction!(camera::render_depth, m)?)?;
    m.add_class::<camera::PinholeCamera>()?;
    m.add_class::<camera::RayScene>()?;
    m.add_class::<camera::PlanarScanner>()?;
    m.add_class::<kinematic::KinematicCells>()?;
    m.add_class::<ssm::SeparationMonitor>()?;
    m.add_class::<cellfield::CellField>()?;
    m.add_function(wrap_pyfunction!(distances::sample_link, m)?)?;
    m.add_function(wrap_pyfunction!(distances::sample_links, m)?)?;
    m.add_function(wrap_pyfunction!(distances::nearest_points, m)?)?;
    m.add_function(wrap_pyfunction!(distances::point_segment_distance, m)?)?;
    m.add_function(wrap_pyfunction!(distances::point_capsule_distance, m)?)?;
    m.add_function(wrap_pyfunction!(distances::body_distances, m)?)?;
    m.add_function(wrap_pyfunction!(frames::transform_points, m)?)?;
    m.add_function(wrap_pyfunction!(frames::pose_to_matrix, m)?)?;
    m.add_function(wrap_pyfunction!(frames::matrix_to_pose, m)?)?;
    m.add_function(wrap_pyfunction!(frames::poses_to_matrices, m)?)?;
    m.add_function(wrap_pyfunction!(frames::invert_transform, m)?)?;
    m.add_function(wrap_pyfunction!(frames::world_to_base, m)?)?;
    m.add_function(wrap_pyfunction!(features::piecewise_reward, m)?)?;
    m.add_function(wrap_pyfunction!(features::piecewise_reward_batch, m)?)?;
    m.add_function(wrap_pyfunction!(features::obstacle_features, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
