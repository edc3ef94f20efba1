//! Depth images to point clouds in one pass: de-projection through a pinhole camera, the
//! camera-to-world transform and the crop to a workspace box, per frame.
//!
//! A pixel `(row, col)` with depth `z` (metres along the optical axis) is the camera-frame
//! point `((col + ox - cx) z / fx, (row + oy - cy) z / fy, z)`: x right, y down, z
//! forward, sampled where the camera's ray passed through the pixel, `(ox, oy)` into it
//! (`(0.5, 0.5)` its centre, `(0, 1)` its bottom-left corner, where TinyRenderer samples and
//! the Rust camera by default). Depths that are not finite, not positive or not
//! below `max_depth` are pixels without a return (a sensor's dropout, the far plane), as
//! depth sensors encode them; they give no point.

use crate::error::{check_finite, GeometryError, Result};
use nalgebra::{Isometry3, Point3};
use rayon::prelude::*;

/// Images with fewer pixels are done on the calling thread (waking rayon costs more).
const PAR_MIN_PIXELS: usize = 65_536;

/// Pinhole intrinsics in pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Intrinsics {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
}

impl Intrinsics {
    fn check(&self) -> Result<()> {
        check_finite("intrinsics", &[self.fx, self.fy, self.cx, self.cy])?;
        if !(self.fx > 0.0 && self.fy > 0.0) {
            return Err(GeometryError::range(
                "intrinsics",
                format!("fx and fy must be > 0, got {} and {}", self.fx, self.fy),
            ));
        }
        Ok(())
    }
}

/// The crop: points outside `[lower, upper]` (world, per axis, inclusive) are dropped.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Crop {
    pub max_depth: f64,
    pub lower: [f64; 3],
    pub upper: [f64; 3],
}

impl Crop {
    fn check(&self) -> Result<()> {
        // NaN fails too: it is not greater than zero.
        if self.max_depth.is_nan() || self.max_depth <= 0.0 {
            return Err(GeometryError::range(
                "max_depth",
                format!("must be > 0, got {}", self.max_depth),
            ));
        }
        check_finite("lower", &self.lower)?;
        check_finite("upper", &self.upper)?;
        if (0..3).any(|i| self.lower[i] >= self.upper[i]) {
            return Err(GeometryError::range(
                "lower",
                format!(
                    "must be below upper per axis, got {:?} and {:?}",
                    self.lower, self.upper
                ),
            ));
        }
        Ok(())
    }

    fn contains(&self, p: &Point3<f64>) -> bool {
        (0..3).all(|i| p[i] >= self.lower[i] && p[i] <= self.upper[i])
    }
}

/// The kept points of a frame, in pixel order.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Cloud {
    /// Flat pixel index `row * width + col` of each point.
    pub pixels: Vec<i64>,
    /// Rows of `[x, y, z]` in the camera frame.
    pub camera: Vec<f64>,
    /// Rows of `[x, y, z]` in the world.
    pub world: Vec<f64>,
}

impl Cloud {
    fn append(&mut self, other: Cloud) {
        self.pixels.extend(other.pixels);
        self.camera.extend(other.camera);
        self.world.extend(other.world);
    }
}

#[allow(clippy::too_many_arguments)]
fn rows(
    depth: &[f64],
    width: usize,
    first_row: usize,
    k: &Intrinsics,
    [ox, oy]: [f64; 2],
    pose: &Isometry3<f64>,
    crop: &Crop,
) -> Cloud {
    let mut out = Cloud::default();
    // Row by row, with each column's and row's slope (x / z, y / z) divided out once: a
    // pixel's row and column from its flat index, and two divisions per pixel, were most
    // of the time of a 160 x 120 frame.
    let slope_x: Vec<f64> = (0..width).map(|c| (c as f64 + ox - k.cx) / k.fx).collect();
    for (r, line) in depth.chunks_exact(width).enumerate() {
        let row = first_row + r;
        let slope_y = (row as f64 + oy - k.cy) / k.fy;
        for ((col, &z), &sx) in line.iter().enumerate().zip(&slope_x) {
            if !(z.is_finite() && z > 0.0 && z < crop.max_depth) {
                continue;
            }
            let cam = Point3::new(sx * z, slope_y * z, z);
            let world = pose * cam;
            if crop.contains(&world) {
                out.pixels.push((row * width + col) as i64);
                out.camera.extend_from_slice(&[cam.x, cam.y, cam.z]);
                out.world.extend_from_slice(&[world.x, world.y, world.z]);
            }
        }
    }
    out
}

/// De-projects a `height x width` depth image (row-major) sampled at `pixel_offset` into
/// each pixel and crops it; `pose` is the camera frame in the world.
pub fn deproject(
    depth: &[f64],
    width: usize,
    height: usize,
    intrinsics: &Intrinsics,
    pixel_offset: [f64; 2],
    pose: &Isometry3<f64>,
    crop: &Crop,
) -> Result<Cloud> {
    if width == 0 || height == 0 || depth.len() != width * height {
        return Err(GeometryError::shape(
            "depth",
            "(H, W) with H, W >= 1",
            &[depth.len() / width.max(1), width],
        ));
    }
    intrinsics.check()?;
    check_finite("pixel_offset", &pixel_offset)?;
    crop.check()?;
    if depth.len() < PAR_MIN_PIXELS {
        return Ok(rows(depth, width, 0, intrinsics, pixel_offset, pose, crop));
    }
    let band = height.div_ceil(4 * rayon::current_num_threads()) * width;
    let parts: Vec<Cloud> = depth
        .par_chunks(band)
        .enumerate()
        .map(|(b, chunk)| {
            rows(
                chunk,
                width,
                b * band / width,
                intrinsics,
                pixel_offset,
                pose,
                crop,
            )
        })
        .collect();
    let mut out = Cloud::default();
    for p in parts {
        out.append(p);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion, Vector3};

    const K: Intrinsics = Intrinsics {
        fx: 100.0,
        fy: 100.0,
        cx: 2.0,
        cy: 1.5,
    };
    const CENTRE: [f64; 2] = [0.5, 0.5];
    const OPEN: Crop = Crop {
        max_depth: 10.0,
        lower: [-1e3; 3],
        upper: [1e3; 3],
    };

    #[test]
    fn a_pixel_centre_deprojects_by_hand() {
        // 4 x 3 image, every pixel at 2 m; pixel (row 2, col 3): ((3.5 - 2) 2 / 100, (2.5 -
        // 1.5) 2 / 100, 2).
        let depth = [2.0; 12];
        let c = deproject(&depth, 4, 3, &K, CENTRE, &Isometry3::identity(), &OPEN).unwrap();
        assert_eq!(c.pixels, (0..12).collect::<Vec<_>>());
        let p = &c.camera[3 * 11..3 * 12];
        assert!((p[0] - 0.03).abs() < 1e-12 && (p[1] - 0.02).abs() < 1e-12 && p[2] == 2.0);
        assert_eq!(c.camera, c.world);
    }

    #[test]
    fn pose_moves_points_into_the_world() {
        // Looking straight down from 3 m: camera z is world -z, camera x world x.
        let down = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
        let pose = Isometry3::from_parts(Translation3::new(0.5, 0.0, 3.0), down);
        let c = deproject(&[3.0; 12], 4, 3, &K, CENTRE, &pose, &OPEN).unwrap();
        for (cam, w) in c.camera.chunks(3).zip(c.world.chunks(3)) {
            assert!((w[0] - (0.5 + cam[0])).abs() < 1e-12);
            assert!((w[1] + cam[1]).abs() < 1e-12);
            assert!(w[2].abs() < 1e-12);
        }
    }

    #[test]
    fn no_return_and_crop_drop_pixels() {
        let depth = [
            1.0,
            0.0,
            f64::NAN,
            f64::INFINITY,
            10.0,
            -1.0,
            1.0,
            5.0,
            1.0,
            1.0,
            1.0,
            1.0,
        ];
        let c = deproject(&depth, 4, 3, &K, CENTRE, &Isometry3::identity(), &OPEN).unwrap();
        assert_eq!(c.pixels, vec![0, 6, 7, 8, 9, 10, 11]);
        let near = Crop {
            upper: [1e3, 1e3, 2.0],
            ..OPEN
        };
        let c = deproject(&depth, 4, 3, &K, CENTRE, &Isometry3::identity(), &near).unwrap();
        assert_eq!(c.pixels, vec![0, 6, 8, 9, 10, 11]);
    }

    #[test]
    fn large_images_split_across_threads_give_the_serial_answer() {
        let (w, h) = (640, 480);
        let depth: Vec<f64> = (0..w * h).map(|i| 1.0 + (i % 97) as f64 * 0.05).collect();
        let k = Intrinsics {
            fx: 415.0,
            fy: 415.0,
            cx: 320.0,
            cy: 240.0,
        };
        let crop = Crop {
            max_depth: 5.0,
            lower: [-1.0, -1.0, 0.0],
            upper: [1.0, 1.0, 4.0],
        };
        let par = deproject(&depth, w, h, &k, CENTRE, &Isometry3::identity(), &crop).unwrap();
        let serial = rows(&depth, w, 0, &k, CENTRE, &Isometry3::identity(), &crop);
        assert_eq!(par, serial);
        assert!(par.pixels.len() > 1000);
    }

    #[test]
    fn the_pixel_offset_is_where_the_ray_passed() {
        // Depth 2 at pixel (row 1, col 3) sampled at its bottom-left corner, (3, 2) in image
        // coordinates: x = (3 - cx) 2 / fx, y = (2 - cy) 2 / fy.
        let mut depth = [f64::NAN; 12];
        depth[7] = 2.0;
        let c = deproject(&depth, 4, 3, &K, [0.0, 1.0], &Isometry3::identity(), &OPEN).unwrap();
        assert_eq!(c.pixels, vec![7]);
        let want = [(3.0 - K.cx) * 2.0 / K.fx, (2.0 - K.cy) * 2.0 / K.fy, 2.0];
        for (got, want) in c.camera.iter().zip(want) {
            assert!((got - want).abs() < 1e-12, "{:?}", c.camera);
        }
    }

    #[test]
    fn bad_arguments_are_named() {
        let id = Isometry3::identity();
        let e = deproject(&[1.0; 5], 4, 3, &K, CENTRE, &id, &OPEN).unwrap_err();
        assert!(e.to_string().contains("depth"));
        let bad_k = Intrinsics { fx: 0.0, ..K };
        let e = deproject(&[1.0; 12], 4, 3, &bad_k, CENTRE, &id, &OPEN).unwrap_err();
        assert!(e.to_string().contains("intrinsics"));
        let bad_crop = Crop {
            lower: [0.0, 0.0, 5.0],
            upper: [1.0, 1.0, 1.0],
            ..OPEN
        };
        let e = deproject(&[1.0; 12], 4, 3, &K, CENTRE, &id, &bad_crop).unwrap_err();
        assert!(e.to_string().contains("lower"));
        let e = deproject(
            &[1.0; 12],
            4,
            3,
            &K,
            CENTRE,
            &id,
            &Crop {
                max_depth: f64::NAN,
                ..OPEN
            },
        );
        assert!(e.unwrap_err().to_string().contains("max_depth"));
        let e = deproject(&[1.0; 12], 4, 3, &K, [f64::NAN, 0.5], &id, &OPEN).unwrap_err();
        assert!(e.to_string().contains("pixel_offset"));
    }
}
