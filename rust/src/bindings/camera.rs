//! The ray-cast camera (a pinhole camera, one-shot renders and fixed scenes of moving
//! frames) and the de-projection of depth images into point clouds.

use super::args::{
    check_shape, floats_shaped, int_array, isometry_arg, matrix_out, rigid_matrix, to_numpy,
    value_error,
};
use crate::render::{self, Primitive, Shape};
use crate::scan;
use crate::{deproject as deproject_kernel, frames};
use nalgebra::Isometry3;
use numpy::{PyArray1, PyArray2};
use pyo3::prelude::*;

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
pub(super) fn deproject<'py>(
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

type FrameArrays<'py> = (Bound<'py, PyArray2<f32>>, Bound<'py, PyArray2<i32>>);
type ScanArrays<'py> = (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<i32>>);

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
pub(super) struct PinholeCamera {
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
pub(super) fn render_depth<'py>(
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
pub(super) struct RayScene {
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
        let primitives = self.placed(poses)?;
        render_arrays(py, &camera.camera, &primitives)
    }

    /// Ranges (B,) float64 and segments (B,) int32 of `scanner`'s beams with the frames at
    /// `poses` (see `scan.rs` for the conventions).
    #[pyo3(signature = (scanner, poses))]
    fn scan<'py>(
        &self,
        py: Python<'py>,
        scanner: PyRef<'py, PlanarScanner>,
        poses: &Bound<'py, PyAny>,
    ) -> PyResult<ScanArrays<'py>> {
        let primitives = self.placed(poses)?;
        let s = &scanner.scanner;
        let out = py.detach(|| scan::scan(s, &primitives))?;
        Ok((
            to_numpy(py, s.beams, out.range)?,
            to_numpy(py, s.beams, out.seg)?,
        ))
    }
}

impl RayScene {
    /// Every primitive where its frame stands at `poses`.
    fn placed(&self, poses: &Bound<'_, PyAny>) -> PyResult<Vec<Primitive>> {
        let frames = frame_poses(poses, self.frames)?;
        Ok(self
            .primitives
            .iter()
            .zip(&self.frame_of)
            .map(|(p, &f)| Primitive {
                pose: frames[f] * p.pose,
                ..*p
            })
            .collect())
    }
}

/// A planar laser scanner for `RayScene.scan`: its pose (the scan plane its `xy` plane),
/// its fan of beams and its range, checked once when it is made.
#[pyclass(module = "mldenv._core", frozen)]
pub(super) struct PlanarScanner {
    scanner: scan::Scanner,
}

#[pymethods]
impl PlanarScanner {
    #[new]
    #[pyo3(signature = (scanner_to_world, start, step, beams, min_range, max_range))]
    fn new(
        scanner_to_world: &Bound<'_, PyAny>,
        start: f64,
        step: f64,
        beams: i64,
        min_range: f64,
        max_range: f64,
    ) -> PyResult<Self> {
        let beams = usize::try_from(beams).map_err(|_| {
            value_error(format!(
                "beams must be in [1, {}], got {beams}",
                scan::MAX_BEAMS
            ))
        })?;
        let scanner = scan::Scanner {
            pose: isometry_arg(scanner_to_world, "scanner_to_world")?,
            start,
            step,
            beams,
            min_range,
            max_range,
        };
        scanner.check()?;
        Ok(Self { scanner })
    }

    #[getter]
    fn beams(&self) -> usize {
        self.scanner.beams
    }

    #[getter]
    fn start(&self) -> f64 {
        self.scanner.start
    }

    #[getter]
    fn step(&self) -> f64 {
        self.scanner.step
    }

    #[getter]
    fn min_range(&self) -> f64 {
        self.scanner.min_range
    }

    #[getter]
    fn max_range(&self) -> f64 {
        self.scanner.max_range
    }

    #[getter]
    fn scanner_to_world<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        matrix_out(py, &self.scanner.pose)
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
