//! The binding layer: converts and validates Python arguments, runs the pure kernels with
//! the GIL released, and hands results to NumPy without copying them.

mod cellfield;
mod kinematic;
mod ssm;

use crate::error::GeometryError;
use crate::features::{self, FeatureInput, FeatureParams, ObstacleFeatures};
use crate::render::{self, Primitive, Shape};
use crate::reward::{self, RewardParams};
use crate::{dbscan as dbscan_kernel, deproject as deproject_kernel, frames, nearest, sampling};
use nalgebra::Isometry3;
use numpy::ndarray::{Array, Dimension, IntoDimension};
use numpy::{
    dtype, IntoPyArray, PyArray1, PyArray2, PyArray3, PyArrayDescrMethods, PyArrayDyn,
    PyArrayMethods, PyReadonlyArrayDyn, PyUntypedArray, PyUntypedArrayMethods,
};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

impl From<GeometryError> for PyErr {
    fn from(e: GeometryError) -> PyErr {
        PyValueError::new_err(e.to_string())
    }
}

fn value_error(msg: impl Into<String>) -> PyErr {
    PyValueError::new_err(msg.into())
}

/// A float64 view of a Python array-like: borrowed from NumPy when it already is a
/// C-contiguous float64 array, copied otherwise (float32, integers, Fortran order, views).
enum Floats<'py> {
    Borrowed(PyReadonlyArrayDyn<'py, f64>),
    Owned(Vec<f64>),
}

struct FloatArray<'py> {
    data: Floats<'py>,
    shape: Vec<usize>,
}

impl FloatArray<'_> {
    fn values(&self) -> &[f64] {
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

fn float_array<'py>(obj: &Bound<'py, PyAny>, name: &str) -> PyResult<FloatArray<'py>> {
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

fn int_array(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<(Vec<i64>, Vec<usize>)> {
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

fn check_shape(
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

fn floats_shaped<'py>(
    obj: &Bound<'py, PyAny>,
    name: &'static str,
    expected: &[Option<usize>],
    names: &[&str],
) -> PyResult<FloatArray<'py>> {
    let a = float_array(obj, name)?;
    check_shape(name, &a.shape, expected, names)?;
    Ok(a)
}

fn points_arg<'py>(obj: &Bound<'py, PyAny>, name: &'static str) -> PyResult<FloatArray<'py>> {
    floats_shaped(obj, name, &[None, Some(3)], &["N", "3"])
}

fn vec3_arg(obj: &Bound<'_, PyAny>, name: &'static str) -> PyResult<[f64; 3]> {
    let a = floats_shaped(obj, name, &[Some(3)], &["3"])?;
    let v = a.values();
    crate::error::check_coordinates(name, v)?;
    Ok([v[0], v[1], v[2]])
}

fn isometry_arg(obj: &Bound<'_, PyAny>, name: &'static str) -> PyResult<Isometry3<f64>> {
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

fn weights_arg(obj: &Bound<'_, PyAny>) -> PyResult<[f64; 4]> {
    let a = floats_shaped(obj, "weights", &[Some(4)], &["4"])?;
    let v = a.values();
    Ok([v[0], v[1], v[2], v[3]])
}

fn to_numpy<'py, D: Dimension, T: numpy::Element>(
    py: Python<'py>,
    shape: impl IntoDimension<Dim = D>,
    data: Vec<T>,
) -> PyResult<Bound<'py, numpy::PyArray<T, D>>> {
    Array::from_shape_vec(shape, data)
        .map(|a| a.into_pyarray(py))
        .map_err(|e| value_error(format!("internal shape error: {e}")))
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

type CloudArrays<'py> = (
    Bound<'py, PyArray1<i64>>,
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray2<f64>>,
);

/// Where in its pixel a camera's ray passes, `(0.5, 0.5)` (the centre) when not given.
fn pixel_offset_arg(obj: Option<&Bound<'_, PyAny>>) -> PyResult<[f64; 2]> {
    match obj {
        None => Ok([0.5, 0.5]),
        Some(obj) => {
            let o = floats_shaped(obj, "pixel_offset", &[Some(2)], &["2"])?;
            Ok([o.values()[0], o.values()[1]])
        }
    }
}

/// A depth image (H, W) as a cropped cloud: flat pixel indices (N,), camera-frame (N, 3)
/// and world (N, 3) points (see `deproject.rs` for the conventions).
#[pyfunction]
#[pyo3(signature = (depth, intrinsics, camera_to_world, max_depth, lower, upper, pixel_offset = None))]
#[allow(clippy::too_many_arguments)]
fn deproject<'py>(
    py: Python<'py>,
    depth: &Bound<'py, PyAny>,
    intrinsics: &Bound<'py, PyAny>,
    camera_to_world: &Bound<'py, PyAny>,
    max_depth: f64,
    lower: &Bound<'py, PyAny>,
    upper: &Bound<'py, PyAny>,
    pixel_offset: Option<&Bound<'py, PyAny>>,
) -> PyResult<CloudArrays<'py>> {
    let d = floats_shaped(depth, "depth", &[None, None], &["H", "W"])?;
    let (height, width) = (d.shape[0], d.shape[1]);
    let k = floats_shaped(intrinsics, "intrinsics", &[Some(4)], &["4"])?;
    let k = k.values();
    let k = deproject_kernel::Intrinsics {
        fx: k[0],
        fy: k[1],
        cx: k[2],
        cy: k[3],
    };
    let pose = isometry_arg(camera_to_world, "camera_to_world")?;
    let corner = |obj, name| -> PyResult<[f64; 3]> {
        let a = floats_shaped(obj, name, &[Some(3)], &["3"])?;
        let v = a.values();
        Ok([v[0], v[1], v[2]])
    };
    let crop = deproject_kernel::Crop {
        max_depth,
        lower: corner(lower, "lower")?,
        upper: corner(upper, "upper")?,
    };
    let offset = pixel_offset_arg(pixel_offset)?;
    let values = d.values();
    let cloud =
        py.detach(|| deproject_kernel::deproject(values, width, height, &k, offset, &pose, &crop))?;
    let n = cloud.pixels.len();
    Ok((
        to_numpy(py, n, cloud.pixels)?,
        to_numpy(py, (n, 3), cloud.camera)?,
        to_numpy(py, (n, 3), cloud.world)?,
    ))
}

/// The solid of primitive `i` from its kind code (`mldenv.geometry.PrimitiveKind`) and its
/// row of `params`.
fn shape_of(kind: i64, p: &[f64], i: usize) -> PyResult<Shape> {
    Ok(match kind {
        0 => Shape::Plane,
        1 => Shape::Box {
            half_extents: [p[0], p[1], p[2]],
        },
        2 => Shape::Sphere { radius: p[0] },
        3 => Shape::Capsule {
            radius: p[0],
            half_height: p[1],
        },
        4 => Shape::Cylinder {
            radius: p[0],
            half_height: p[1],
        },
        _ => {
            return Err(value_error(format!(
                "kinds must hold 0 (plane), 1 (box), 2 (sphere), 3 (capsule) or 4 (cylinder), \
                 got {kind} at index {i}"
            )))
        }
    })
}

/// The rigid transforms of argument `name`, a (P, 4, 4) array.
fn rigid_matrices(obj: &Bound<'_, PyAny>, name: &'static str) -> PyResult<Vec<Isometry3<f64>>> {
    let m = floats_shaped(obj, name, &[None, Some(4), Some(4)], &["P", "4", "4"])?;
    (0..m.shape[0])
        .map(|i| rigid_matrix(m.values(), name, i))
        .collect()
}

/// The rigid transform of matrix `i` of the flat (P, 4, 4) `values` of argument `name`,
/// an error naming it (`name[i]`) where it is not one.
fn rigid_matrix(values: &[f64], name: &str, i: usize) -> PyResult<Isometry3<f64>> {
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

type FrameArrays<'py> = (Bound<'py, PyArray2<f32>>, Bound<'py, PyArray2<i32>>);

/// The P primitives of `kinds`, `params` and `seg_ids`, each at its row of `poses`.
fn primitives_arg(
    kinds: &Bound<'_, PyAny>,
    params: &Bound<'_, PyAny>,
    poses: &Bound<'_, PyAny>,
    seg_ids: &Bound<'_, PyAny>,
    poses_name: &'static str,
) -> PyResult<Vec<Primitive>> {
    let (kinds, kshape) = int_array(kinds, "kinds")?;
    check_shape("kinds", &kshape, &[None], &["P"])?;
    let n = kinds.len();
    let params = floats_shaped(params, "params", &[Some(n), Some(3)], &["P", "3"])?;
    let poses = floats_shaped(
        poses,
        poses_name,
        &[Some(n), Some(4), Some(4)],
        &["P", "4", "4"],
    )?;
    let (segs, sshape) = int_array(seg_ids, "seg_ids")?;
    check_shape("seg_ids", &sshape, &[Some(n)], &["P"])?;
    let (pv, mv) = (params.values(), poses.values());
    // Unused entries too: a NaN anywhere is a caller's bug.
    crate::error::check_finite("params", pv)?;
    let mut primitives = Vec::with_capacity(n);
    for i in 0..n {
        let pose = rigid_matrix(mv, poses_name, i)?;
        let seg = i32::try_from(segs[i]).map_err(|_| {
            value_error(format!(
                "seg_ids must fit int32, got {} at index {i}",
                segs[i]
            ))
        })?;
        primitives.push(Primitive {
            shape: shape_of(kinds[i], &pv[3 * i..3 * i + 3], i)?,
            pose,
            seg,
        });
    }
    Ok(primitives)
}

/// A pinhole camera for `render_depth` and `RayScene.render`: image size, intrinsics, pose,
/// clip planes and where in its pixel each ray passes, checked once when it is made.
#[pyclass(module = "mldenv._core", frozen)]
struct PinholeCamera {
    camera: render::Camera,
}

#[pymethods]
impl PinholeCamera {
    #[new]
    #[pyo3(signature = (width, height, intrinsics, camera_to_world, near, far, pixel_offset = None))]
    fn new(
        width: i64,
        height: i64,
        intrinsics: &Bound<'_, PyAny>,
        camera_to_world: &Bound<'_, PyAny>,
        near: f64,
        far: f64,
        pixel_offset: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let size = |n: i64, name: &str| -> PyResult<usize> {
            usize::try_from(n)
                .ok()
                .filter(|&n| n >= 1)
                .ok_or_else(|| value_error(format!("{name} must be >= 1, got {n}")))
        };
        let (width, height) = (size(width, "width")?, size(height, "height")?);
        let k = floats_shaped(intrinsics, "intrinsics", &[Some(4)], &["4"])?;
        let k = k.values();
        let camera = render::Camera {
            width,
            height,
            intrinsics: deproject_kernel::Intrinsics {
                fx: k[0],
                fy: k[1],
                cx: k[2],
                cy: k[3],
            },
            pose: isometry_arg(camera_to_world, "camera_to_world")?,
            near,
            far,
            pixel_offset: pixel_offset_arg(pixel_offset)?,
        };
        camera.check()?;
        Ok(Self { camera })
    }

    #[getter]
    fn width(&self) -> usize {
        self.camera.width
    }

    #[getter]
    fn height(&self) -> usize {
        self.camera.height
    }

    #[getter]
    fn intrinsics(&self) -> (f64, f64, f64, f64) {
        let k = &self.camera.intrinsics;
        (k.fx, k.fy, k.cx, k.cy)
    }

    #[getter]
    fn camera_to_world<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        matrix_out(py, &self.camera.pose)
    }

    #[getter]
    fn near(&self) -> f64 {
        self.camera.near
    }

    #[getter]
    fn far(&self) -> f64 {
        self.camera.far
    }

    #[getter]
    fn pixel_offset(&self) -> (f64, f64) {
        (self.camera.pixel_offset[0], self.camera.pixel_offset[1])
    }

    /// The same camera with its rays through another point of each pixel.
    fn with_pixel_offset(&self, pixel_offset: &Bound<'_, PyAny>) -> PyResult<Self> {
        let camera = render::Camera {
            pixel_offset: pixel_offset_arg(Some(pixel_offset))?,
            ..self.camera
        };
        camera.check()?;
        Ok(Self { camera })
    }
}

fn render_arrays<'py>(
    py: Python<'py>,
    camera: &render::Camera,
    primitives: &[Primitive],
) -> PyResult<FrameArrays<'py>> {
    let frame = py.detach(|| render::render(camera, primitives))?;
    let shape = (camera.height, camera.width);
    Ok((
        to_numpy(py, shape, frame.depth)?,
        to_numpy(py, shape, frame.seg)?,
    ))
}

/// Depth (H, W) float32 and segmentation (H, W) int32 images of P primitives by ray
/// casting (see `render.rs` for the conventions).
#[pyfunction]
#[pyo3(signature = (camera, kinds, params, poses, seg_ids))]
fn render_depth<'py>(
    py: Python<'py>,
    camera: PyRef<'py, PinholeCamera>,
    kinds: &Bound<'py, PyAny>,
    params: &Bound<'py, PyAny>,
    poses: &Bound<'py, PyAny>,
    seg_ids: &Bound<'py, PyAny>,
) -> PyResult<FrameArrays<'py>> {
    let primitives = primitives_arg(kinds, params, poses, seg_ids, "poses")?;
    render_arrays(py, &camera.camera, &primitives)
}

/// P primitives fixed to F moving frames, checked once: each frame render only reads the
/// frames' poses.
#[pyclass(module = "mldenv._core", frozen)]
struct RayScene {
    /// Each primitive with its pose in its frame.
    primitives: Vec<Primitive>,
    frame_of: Vec<usize>,
    frames: usize,
}

#[pymethods]
impl RayScene {
    #[new]
    fn new(
        kinds: &Bound<'_, PyAny>,
        params: &Bound<'_, PyAny>,
        local_poses: &Bound<'_, PyAny>,
        frame_of: &Bound<'_, PyAny>,
        seg_ids: &Bound<'_, PyAny>,
        frames: i64,
    ) -> PyResult<Self> {
        let primitives = primitives_arg(kinds, params, local_poses, seg_ids, "local_poses")?;
        let frames = usize::try_from(frames)
            .map_err(|_| value_error(format!("frames must be >= 0, got {frames}")))?;
        let (of, shape) = int_array(frame_of, "frame_of")?;
        check_shape("frame_of", &shape, &[Some(primitives.len())], &["P"])?;
        let frame_of = of
            .iter()
            .enumerate()
            .map(|(i, &f)| {
                usize::try_from(f)
                    .ok()
                    .filter(|&f| f < frames)
                    .ok_or_else(|| {
                        value_error(format!(
                            "frame_of must lie in [0, frames = {frames}), got {f} at index {i}"
                        ))
                    })
            })
            .collect::<PyResult<Vec<usize>>>()?;
        Ok(Self {
            primitives,
            frame_of,
            frames,
        })
    }

    /// The number of primitives.
    fn __len__(&self) -> usize {
        self.primitives.len()
    }

    #[getter]
    fn frames(&self) -> usize {
        self.frames
    }

    #[pyo3(signature = (camera, poses))]
    fn render<'py>(
        &self,
        py: Python<'py>,
        camera: PyRef<'py, PinholeCamera>,
        poses: &Bound<'py, PyAny>,
    ) -> PyResult<FrameArrays<'py>> {
        let frames = frame_poses(poses, self.frames)?;
        let primitives: Vec<Primitive> = self
            .primitives
            .iter()
            .zip(&self.frame_of)
            .map(|(p, &f)| Primitive {
                pose: frames[f] * p.pose,
                ..*p
            })
            .collect();
        render_arrays(py, &camera.camera, &primitives)
    }
}

/// `n` PyBullet poses, `(position (3,), quaternion [x, y, z, w] (4,))` pairs, as rigid
/// transforms. Read item by item: PyBullet hands out tuples, and `numpy.asarray` on a list
/// of them costs more than the whole conversion.
fn frame_poses(poses: &Bound<'_, PyAny>, n: usize) -> PyResult<Vec<Isometry3<f64>>> {
    let count = poses
        .len()
        .map_err(|_| value_error("poses must be a sequence of (position, quaternion) pairs"))?;
    if count != n {
        return Err(value_error(format!(
            "poses must hold one pose per frame ({n}), got {count}"
        )));
    }
    let mut out = Vec::with_capacity(n);
    for (i, item) in poses.try_iter()?.enumerate() {
        let (t, q): ([f64; 3], [f64; 4]) = item?.extract().map_err(|_| {
            value_error(format!(
                "poses[{i}] must be a (position (3,), quaternion (4,)) pair of real numbers"
            ))
        })?;
        let pose = crate::error::check_coordinates("position", &t)
            .and_then(|()| frames::isometry_from_pose(t, q))
            .map_err(|e| value_error(format!("poses[{i}] {e}")))?;
        out.push(pose);
    }
    Ok(out)
}

/// `sklearn.cluster.DBSCAN(eps, min_samples).fit_predict(points)`: (N,) int64 labels.
#[pyfunction]
#[pyo3(signature = (points, eps, min_samples))]
fn dbscan<'py>(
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
fn sample_link<'py>(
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
fn sample_links<'py>(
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

/// Two 1-D arrays returned together.
type ArrayPair<'py, A, B> = (Bound<'py, PyArray1<A>>, Bound<'py, PyArray1<B>>);

type NearestResult<'py> = (
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<i64>>,
);

/// The nearest cloud point of each query: points (Q, 3), distances (Q,), indices (Q,).
#[pyfunction]
fn nearest_points<'py>(
    py: Python<'py>,
    cloud: &Bound<'py, PyAny>,
    queries: &Bound<'py, PyAny>,
) -> PyResult<NearestResult<'py>> {
    let c = points_arg(cloud, "cloud")?;
    let q = points_arg(queries, "queries")?;
    let nq = q.shape[0];
    let (cv, qv) = (c.values(), q.values());
    let near = py.detach(|| nearest::nearest_points(cv, qv))?;
    let (pts, dist, idx) = nearest_arrays(std::slice::from_ref(&near), cv);
    Ok((
        to_numpy(py, (nq, 3), pts)?,
        dist.into_pyarray(py),
        idx.into_pyarray(py),
    ))
}

type ClusterNearestResult<'py> = (
    Bound<'py, PyArray3<f64>>,
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray2<i64>>,
);

/// Per cluster of `labels`, the nearest point of each query: (K, Q, 3), (K, Q), (K, Q).
#[pyfunction]
fn nearest_points_per_cluster<'py>(
    py: Python<'py>,
    cloud: &Bound<'py, PyAny>,
    labels: &Bound<'py, PyAny>,
    queries: &Bound<'py, PyAny>,
) -> PyResult<ClusterNearestResult<'py>> {
    let c = points_arg(cloud, "cloud")?;
    let (labs, lshape) = int_array(labels, "labels")?;
    check_shape("labels", &lshape, &[Some(c.shape[0])], &["N"])?;
    let q = points_arg(queries, "queries")?;
    let nq = q.shape[0];
    let (cv, qv) = (c.values(), q.values());
    let near = py.detach(|| nearest::nearest_points_per_cluster(cv, &labs, qv))?;
    let k = near.len();
    let (pts, dist, idx) = nearest_arrays(&near, cv);
    Ok((
        to_numpy(py, (k, nq, 3), pts)?,
        to_numpy(py, (k, nq), dist)?,
        to_numpy(py, (k, nq), idx)?,
    ))
}

/// Distance of each point to the segment `a`-`b` (parry3d): (N,).
#[pyfunction]
fn point_segment_distance<'py>(
    py: Python<'py>,
    points: &Bound<'py, PyAny>,
    a: &Bound<'py, PyAny>,
    b: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let p = points_arg(points, "points")?;
    let (a, b) = (vec3_arg(a, "a")?, vec3_arg(b, "b")?);
    let v = p.values();
    Ok(py
        .detach(|| nearest::point_segment_distances(v, a, b))?
        .into_pyarray(py))
}

/// Signed distance of each point to the capsule `a`-`b` of `radius`: (N,), < 0 inside.
#[pyfunction]
fn point_capsule_distance<'py>(
    py: Python<'py>,
    points: &Bound<'py, PyAny>,
    a: &Bound<'py, PyAny>,
    b: &Bound<'py, PyAny>,
    radius: f64,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let p = points_arg(points, "points")?;
    let (a, b) = (vec3_arg(a, "a")?, vec3_arg(b, "b")?);
    let v = p.values();
    Ok(py
        .detach(|| nearest::point_capsule_distances(v, a, b, radius))?
        .into_pyarray(py))
}

/// Signed distance (P, N) from points to a body of capsules at each of P (4, 4) poses:
/// `points` (N, 3) shared by every pose or (P, N, 3) one set per pose, `capsules` (C, 7)
/// rows of start, end and radius in the body's frame.
#[pyfunction]
fn body_distances<'py>(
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

/// Applies a rigid (4, 4) transform to (N, 3) points.
#[pyfunction]
fn transform_points<'py>(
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

fn matrix_out<'py>(py: Python<'py>, iso: &Isometry3<f64>) -> PyResult<Bound<'py, PyArray2<f64>>> {
    to_numpy(py, (4, 4), frames::isometry_to_matrix(iso).to_vec())
}

/// The (4, 4) matrix of a PyBullet pose: position (3,) and `[x, y, z, w]` quaternion (4,).
#[pyfunction]
fn pose_to_matrix<'py>(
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
fn poses_to_matrices<'py>(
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
fn matrix_to_pose<'py>(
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
fn invert_transform<'py>(
    py: Python<'py>,
    transform: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    matrix_out(py, &isometry_arg(transform, "transform")?.inverse())
}

/// World points (N, 3) in the frame of a base at PyBullet pose (position, quaternion).
#[pyfunction]
fn world_to_base<'py>(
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

fn reward_params(
    weights: &Bound<'_, PyAny>,
    safety_radius: f64,
    l1: f64,
    l2: f64,
) -> PyResult<RewardParams> {
    let p = RewardParams {
        weights: weights_arg(weights)?,
        safety_radius,
        l1,
        l2,
    };
    p.validate()?;
    Ok(p)
}

/// Eq. 1 of the paper: (reward, case) with case 0 goal, 1 unsafe, 2 free.
#[pyfunction]
#[pyo3(signature = (d_goal, joint_distances, weights, safety_radius, l1, l2))]
fn piecewise_reward(
    d_goal: f64,
    joint_distances: &Bound<'_, PyAny>,
    weights: &Bound<'_, PyAny>,
    safety_radius: f64,
    l1: f64,
    l2: f64,
) -> PyResult<(f64, u8)> {
    let params = reward_params(weights, safety_radius, l1, l2)?;
    let d = floats_shaped(joint_distances, "joint_distances", &[Some(4)], &["4"])?;
    let v = d.values();
    let (r, c) = reward::piecewise_reward(d_goal, &[v[0], v[1], v[2], v[3]], &params)?;
    Ok((r, c as u8))
}

/// Eq. 1 over B environments: rewards (B,) float64 and cases (B,) uint8.
#[pyfunction]
#[pyo3(signature = (d_goal, joint_distances, weights, safety_radius, l1, l2))]
fn piecewise_reward_batch<'py>(
    py: Python<'py>,
    d_goal: &Bound<'py, PyAny>,
    joint_distances: &Bound<'py, PyAny>,
    weights: &Bound<'py, PyAny>,
    safety_radius: f64,
    l1: f64,
    l2: f64,
) -> PyResult<ArrayPair<'py, f64, u8>> {
    let params = reward_params(weights, safety_radius, l1, l2)?;
    let g = floats_shaped(d_goal, "d_goal", &[None], &["B"])?;
    let b = g.shape[0];
    let d = floats_shaped(
        joint_distances,
        "joint_distances",
        &[Some(b), Some(4)],
        &["B", "4"],
    )?;
    let rows: Vec<[f64; 4]> = d
        .values()
        .chunks_exact(4)
        .map(|r| [r[0], r[1], r[2], r[3]])
        .collect();
    let gv = g.values();
    let (r, c) = py.detach(|| reward::piecewise_reward_batch(gv, &rows, &params))?;
    let c: Vec<u8> = c.into_iter().map(|c| c as u8).collect();
    Ok((r.into_pyarray(py), c.into_pyarray(py)))
}

fn feature_params(
    k_max: i64,
    weights: &Bound<'_, PyAny>,
    pad_value: f64,
) -> PyResult<FeatureParams> {
    if k_max < 1 {
        return Err(value_error(format!("k_max must be >= 1, got {k_max}")));
    }
    Ok(FeatureParams {
        k_max: k_max as usize,
        weights: weights_arg(weights)?,
        pad_value,
    })
}

/// The mate's link samples: shape `lead + (L, M, 3)`, at least one sample per link (`M` is
/// read as 1 when there are no links, so the kernel's row arithmetic stays defined).
fn mate_links_arg<'py>(obj: &Bound<'py, PyAny>, lead: &[usize]) -> PyResult<FloatArray<'py>> {
    let mut expected: Vec<Option<usize>> = lead.iter().map(|&d| Some(d)).collect();
    expected.extend([None, None, Some(3)]);
    let names: &[&str] = if lead.is_empty() {
        &["L", "M", "3"]
    } else {
        &["B", "L", "M", "3"]
    };
    let mut m = floats_shaped(obj, "mate_links", &expected, names)?;
    let k = lead.len();
    if m.shape[k] > 0 && m.shape[k + 1] == 0 {
        return Err(value_error(
            "mate_links must have at least one sample per link (M >= 1)",
        ));
    }
    m.shape[k + 1] = m.shape[k + 1].max(1);
    Ok(m)
}

fn joints_from(v: &[f64]) -> [[f64; 3]; 4] {
    let mut j = [[0.0; 3]; 4];
    for (row, src) in j.iter_mut().zip(v.chunks_exact(3)) {
        row.copy_from_slice(src);
    }
    j
}

/// Writes the features of `b` environments into a dict of arrays with leading shape `lead`.
fn features_dict<'py>(
    py: Python<'py>,
    feats: Vec<ObstacleFeatures>,
    lead: &[usize],
    k_max: usize,
) -> PyResult<Bound<'py, PyDict>> {
    let mut points = Vec::new();
    let mut distances = Vec::new();
    let mut d_min = Vec::new();
    let mut mask = Vec::new();
    let mut sources = Vec::new();
    let mut joint_min = Vec::new();
    let mut person_min = Vec::new();
    let mut mate_min = Vec::new();
    let mut counts = Vec::new();
    for f in feats {
        points.extend(f.points);
        distances.extend(f.distances);
        d_min.extend(f.d_min);
        mask.extend(f.mask);
        sources.extend(f.sources);
        joint_min.extend(f.joint_min_distances);
        person_min.extend(f.person_min_distances);
        mate_min.extend(f.mate_min_distances);
        counts.push(f.n_obstacles as i64);
    }
    let dims = |tail: &[usize]| -> Vec<usize> { lead.iter().chain(tail).copied().collect() };
    let d = PyDict::new(py);
    d.set_item("points", to_numpy(py, dims(&[k_max, 4, 3]), points)?)?;
    d.set_item("distances", to_numpy(py, dims(&[k_max, 4]), distances)?)?;
    d.set_item("d_min", to_numpy(py, dims(&[k_max]), d_min)?)?;
    d.set_item("mask", to_numpy(py, dims(&[k_max]), mask)?)?;
    d.set_item("sources", to_numpy(py, dims(&[k_max]), sources)?)?;
    d.set_item("joint_min_distances", to_numpy(py, dims(&[4]), joint_min)?)?;
    d.set_item(
        "person_min_distances",
        to_numpy(py, dims(&[4]), person_min)?,
    )?;
    d.set_item("mate_min_distances", to_numpy(py, dims(&[4]), mate_min)?)?;
    d.set_item("n_obstacles", to_numpy(py, dims(&[]), counts)?)?;
    Ok(d)
}

/// The obstacle state of one step (see `mldenv.geometry.obstacle_features`).
#[pyfunction]
#[pyo3(signature = (joints, base_transform, cloud, labels, mate_links, k_max, weights, pad_value))]
#[allow(clippy::too_many_arguments)]
fn obstacle_features<'py>(
    py: Python<'py>,
    joints: &Bound<'py, PyAny>,
    base_transform: &Bound<'py, PyAny>,
    cloud: &Bound<'py, PyAny>,
    labels: &Bound<'py, PyAny>,
    mate_links: &Bound<'py, PyAny>,
    k_max: i64,
    weights: &Bound<'py, PyAny>,
    pad_value: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let params = feature_params(k_max, weights, pad_value)?;
    let j = floats_shaped(joints, "joints", &[Some(4), Some(3)], &["4", "3"])?;
    let base = isometry_arg(base_transform, "base_transform")?;
    let c = points_arg(cloud, "cloud")?;
    let (labs, lshape) = int_array(labels, "labels")?;
    check_shape("labels", &lshape, &[Some(c.shape[0])], &["N"])?;
    let m = mate_links_arg(mate_links, &[])?;
    let input = FeatureInput {
        joints: joints_from(j.values()),
        world_to_base: base.inverse(),
        cloud: c.values(),
        labels: &labs,
        mate_links: m.values(),
        samples_per_link: m.shape[1],
    };
    let f = py.detach(|| features::obstacle_features(&input, &params))?;
    features_dict(py, vec![f], &[], params.k_max)
}

/// The obstacle state of B environments at once; the clouds are stacked in `cloud` and
/// environment `b` owns rows `offsets[b]..offsets[b + 1]`.
#[pyfunction]
#[pyo3(signature = (joints, base_transforms, cloud, labels, offsets, mate_links, k_max, weights, pad_value))]
#[allow(clippy::too_many_arguments)]
fn obstacle_features_batch<'py>(
    py: Python<'py>,
    joints: &Bound<'py, PyAny>,
    base_transforms: &Bound<'py, PyAny>,
    cloud: &Bound<'py, PyAny>,
    labels: &Bound<'py, PyAny>,
    offsets: &Bound<'py, PyAny>,
    mate_links: &Bound<'py, PyAny>,
    k_max: i64,
    weights: &Bound<'py, PyAny>,
    pad_value: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let params = feature_params(k_max, weights, pad_value)?;
    let j = floats_shaped(
        joints,
        "joints",
        &[None, Some(4), Some(3)],
        &["B", "4", "3"],
    )?;
    let b = j.shape[0];
    let t = floats_shaped(
        base_transforms,
        "base_transforms",
        &[Some(b), Some(4), Some(4)],
        &["B", "4", "4"],
    )?;
    let c = points_arg(cloud, "cloud")?;
    let n = c.shape[0];
    let (labs, lshape) = int_array(labels, "labels")?;
    check_shape("labels", &lshape, &[Some(n)], &["N"])?;
    let (offs, oshape) = int_array(offsets, "offsets")?;
    check_shape("offsets", &oshape, &[Some(b + 1)], &["B + 1"])?;
    let monotone = offs.first() == Some(&0)
        && offs.last() == Some(&(n as i64))
        && offs.windows(2).all(|w| w[0] <= w[1]);
    if !monotone {
        return Err(value_error(format!(
            "offsets must rise from 0 to the cloud's {n} rows, got {offs:?}"
        )));
    }
    let m = mate_links_arg(mate_links, &[b])?;
    let (links, samples) = (m.shape[1], m.shape[2]);
    let mut inputs = Vec::with_capacity(b);
    let (jv, tv, cv, mv) = (j.values(), t.values(), c.values(), m.values());
    for e in 0..b {
        let mut mat = [0.0; 16];
        mat.copy_from_slice(&tv[16 * e..16 * e + 16]);
        let base = frames::isometry_from_matrix(&mat)
            .map_err(|err| value_error(format!("base_transforms[{e}]: {err}")))?;
        let (lo, hi) = (offs[e] as usize, offs[e + 1] as usize);
        let per = links * samples * 3;
        inputs.push(FeatureInput {
            joints: joints_from(&jv[12 * e..12 * e + 12]),
            world_to_base: base.inverse(),
            cloud: &cv[3 * lo..3 * hi],
            labels: &labs[lo..hi],
            mate_links: &mv[per * e..per * (e + 1)],
            samples_per_link: samples,
        });
    }
    let f = py.detach(|| features::obstacle_features_batch(&inputs, &params))?;
    features_dict(py, f, &[b], params.k_max)
}

/// The native core of mldenv; use it through `mldenv.geometry`.
#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(dbscan, m)?)?;
    m.add_function(wrap_pyfunction!(deproject, m)?)?;
    m.add_function(wrap_pyfunction!(render_depth, m)?)?;
    m.add_class::<PinholeCamera>()?;
    m.add_class::<RayScene>()?;
    m.add_class::<kinematic::KinematicCells>()?;
    m.add_class::<ssm::SeparationMonitor>()?;
    m.add_class::<cellfield::CellField>()?;
    m.add_function(wrap_pyfunction!(sample_link, m)?)?;
    m.add_function(wrap_pyfunction!(sample_links, m)?)?;
    m.add_function(wrap_pyfunction!(nearest_points, m)?)?;
    m.add_function(wrap_pyfunction!(nearest_points_per_cluster, m)?)?;
    m.add_function(wrap_pyfunction!(point_segment_distance, m)?)?;
    m.add_function(wrap_pyfunction!(point_capsule_distance, m)?)?;
    m.add_function(wrap_pyfunction!(body_distances, m)?)?;
    m.add_function(wrap_pyfunction!(transform_points, m)?)?;
    m.add_function(wrap_pyfunction!(pose_to_matrix, m)?)?;
    m.add_function(wrap_pyfunction!(matrix_to_pose, m)?)?;
    m.add_function(wrap_pyfunction!(poses_to_matrices, m)?)?;
    m.add_function(wrap_pyfunction!(invert_transform, m)?)?;
    m.add_function(wrap_pyfunction!(world_to_base, m)?)?;
    m.add_function(wrap_pyfunction!(piecewise_reward, m)?)?;
    m.add_function(wrap_pyfunction!(piecewise_reward_batch, m)?)?;
    m.add_function(wrap_pyfunction!(obstacle_features, m)?)?;
    m.add_function(wrap_pyfunction!(obstacle_features_batch, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
