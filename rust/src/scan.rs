//! A planar laser scanner's returns by ray casting the primitives of [`crate::render`]: the
//! floor-level safety scanner of the cell.
//!
//! The scanner's frame: its origin is the mirror's centre, its scan plane is the frame's
//! `xy` plane, and beam `i` leaves along `(cos a_i, sin a_i, 0)` with
//! `a_i = start + i * step`. Each beam returns the first surface it meets between
//! `min_range` and `max_range` (the solids' conventions are the camera's: a beam leaving
//! from inside a solid returns where it leaves it), the nearest primitive winning and,
//! among equal ranges, the lower index; a beam that meets nothing in range returns
//! `max_range` and segment [`crate::render::NO_HIT`].
//!
//! The broadphase: a primitive whose bounding sphere does not reach the scan plane is left
//! out once per scan (at 0.3 m over the floor most of a cell's shapes lie above it). The
//! beams run in parallel on rayon's global pool when there are enough of them.

use crate::error::{check_coordinates, check_finite, GeometryError, Result};
use crate::render::{nearer, shown, Primitive, Shape, NO_HIT};
use nalgebra::{Isometry3, Vector3};
use rayon::prelude::*;

/// Beams times primitives under which a scan runs on the calling thread.
const PAR_MIN_WORK: usize = 50_000;

/// Most beams a scan casts (a full turn at 0.01 degrees): beyond it the allocation is the
/// likely bug.
pub const MAX_BEAMS: usize = 36_000;

/// A planar scanner: its pose, its fan of beams and its range.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scanner {
    /// The scanner's frame in the world (the scan plane is its `xy` plane).
    pub pose: Isometry3<f64>,
    /// The first beam's angle about the frame's `z` axis, from its `x` axis, radians.
    pub start: f64,
    /// The angle from one beam to the next, radians (> 0).
    pub step: f64,
    pub beams: usize,
    /// Ranges returned lie in `[min_range, max_range]`, metres, `0 <= min_range < max_range`.
    pub min_range: f64,
    pub max_range: f64,
}

impl Scanner {
    /// Checks every field, naming the one that is wrong.
    pub fn check(&self) -> Result<()> {
        check_finite("start", &[self.start])?;
        if !(self.step > 0.0 && self.step.is_finite()) {
            return Err(GeometryError::range(
                "step",
                format!("must be finite and > 0, got {}", self.step),
            ));
        }
        if self.beams == 0 || self.beams > MAX_BEAMS {
            return Err(GeometryError::range(
                "beams",
                format!("must be in [1, {MAX_BEAMS}], got {}", self.beams),
            ));
        }
        if !(self.min_range >= 0.0 && self.min_range.is_finite()) {
            return Err(GeometryError::range(
                "min_range",
                format!("must be finite and >= 0, got {}", self.min_range),
            ));
        }
        if !(self.max_range > self.min_range && self.max_range.is_finite()) {
            return Err(GeometryError::range(
                "max_range",
                format!(
                    "must be finite and > min_range ({}), got {}",
                    self.min_range, self.max_range
                ),
            ));
        }
        check_coordinates("scanner_to_world", self.pose.translation.vector.as_slice())
    }

    /// Beam `i`'s direction in the world (unit length).
    pub fn direction(&self, i: usize) -> Vector3<f64> {
        let a = self.start + i as f64 * self.step;
        self.pose.rotation * Vector3::new(a.cos(), a.sin(), 0.0)
    }
}

/// A scan: per beam, the range returned and the segment of the primitive met.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Scan {
    pub range: Vec<f64>,
    pub seg: Vec<i32>,
}

/// A primitive as the beams read it: the scanner's centre and the scan plane's axes in its
/// frame.
struct Local {
    shape: Shape,
    origin: [f64; 3],
    /// The scanner frame's `x` and `y` axes in the primitive's frame: beam `(c, s)` runs
    /// along `c x + s y`.
    axes: [[f64; 3]; 2],
    index: u32,
    seg: i32,
}

/// Whether the bounding sphere of `p` reaches the plane through `origin` with unit normal
/// `normal` (always, for the unbounded plane).
fn reaches_plane(p: &Primitive, origin: &Vector3<f64>, normal: &Vector3<f64>) -> bool {
    match p.shape.half_box() {
        None => true,
        Some(h) => {
            let radius = (h[0] * h[0] + h[1] * h[1] + h[2] * h[2]).sqrt();
            (p.pose.translation.vector - origin).dot(normal).abs() <= radius
        }
    }
}

/// The returns of `scanner`'s beams among `primitives`.
pub fn scan(scanner: &Scanner, primitives: &[Primitive]) -> Result<Scan> {
    scanner.check()?;
    if primitives.len() >= u32::MAX as usize {
        return Err(GeometryError::range(
            "kinds",
            format!("must hold fewer than {} primitives", u32::MAX),
        ));
    }
    for (i, p) in primitives.iter().enumerate() {
        p.shape.check(i)?;
        check_coordinates("poses", p.pose.translation.vector.as_slice())?;
    }
    let origin = scanner.pose.translation.vector;
    let (x, y) = (
        scanner.pose.rotation * Vector3::x(),
        scanner.pose.rotation * Vector3::y(),
    );
    let normal = scanner.pose.rotation * Vector3::z();
    let locals: Vec<Local> = primitives
        .iter()
        .enumerate()
        .filter(|(_, p)| reaches_plane(p, &origin, &normal))
        .map(|(i, p)| {
            let o = p.pose.inverse_transform_point(&origin.into());
            let (lx, ly) = (
                p.pose.inverse_transform_vector(&x),
                p.pose.inverse_transform_vector(&y),
            );
            Local {
                shape: p.shape,
                origin: [o.x, o.y, o.z],
                axes: [[lx.x, lx.y, lx.z], [ly.x, ly.y, ly.z]],
                index: i as u32,
                seg: p.seg,
            }
        })
        .collect();
    let clip = (scanner.min_range, scanner.max_range);
    let beam = |i: usize| -> (f64, i32) {
        let a = scanner.start + i as f64 * scanner.step;
        let (s, c) = a.sin_cos();
        let (mut best, mut who, mut seg) = (f64::INFINITY, 0u32, NO_HIT);
        for q in &locals {
            let [ax, ay] = &q.axes;
            let d = [
                c * ax[0] + s * ay[0],
                c * ax[1] + s * ay[1],
                c * ax[2] + s * ay[2],
            ];
            let t = shown(q.shape.interval(&q.origin, &d), clip);
            if nearer(t, q.index, best, who, clip.1) {
                (best, who, seg) = (t, q.index, q.seg);
            }
        }
        if best == f64::INFINITY {
            (clip.1, NO_HIT)
        } else {
            (best, seg)
        }
    };
    let hits: Vec<(f64, i32)> = if scanner.beams * locals.len().max(1) < PAR_MIN_WORK {
        (0..scanner.beams).map(beam).collect()
    } else {
        (0..scanner.beams).into_par_iter().map(beam).collect()
    };
    let (range, seg) = hits.into_iter().unzip();
    Ok(Scan { range, seg })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::Lcg;
    use nalgebra::{Translation3, UnitQuaternion};
    use std::f64::consts::{FRAC_PI_2, PI};

    /// A scanner 0.3 m over the floor at `(x, y)`, its plane level, beams all round.
    fn scanner(x: f64, y: f64, beams: usize) -> Scanner {
        Scanner {
            pose: Isometry3::from_parts(Translation3::new(x, y, 0.3), UnitQuaternion::identity()),
            start: 0.0,
            step: 2.0 * PI / beams as f64,
            beams,
            min_range: 0.05,
            max_range: 10.0,
        }
    }

    fn at(x: f64, y: f64, z: f64, shape: Shape, seg: i32) -> Primitive {
        Primitive {
            shape,
            pose: Isometry3::from_parts(Translation3::new(x, y, z), UnitQuaternion::identity()),
            seg,
        }
    }

    fn leg(x: f64, y: f64, seg: i32) -> Primitive {
        at(
            x,
            y,
            0.45,
            Shape::Capsule {
                radius: 0.06,
                half_height: 0.35,
            },
            seg,
        )
    }

    #[test]
    fn a_beam_returns_the_near_side_of_a_leg_and_of_a_box() {
        let s = scanner(0.0, 0.0, 4);
        let prims = [
            leg(2.0, 0.0, 7),
            at(
                0.0,
                3.0,
                0.5,
                Shape::Box {
                    half_extents: [0.5, 0.2, 0.5],
                },
                8,
            ),
        ];
        let out = scan(&s, &prims).unwrap();
        // Beam 0 along +x meets the leg at 2.0 - 0.06; beam 1 along +y the box's face at 2.8.
        assert!((out.range[0] - 1.94).abs() < 1e-12);
        assert_eq!(out.seg[0], 7);
        assert!((out.range[1] - 2.8).abs() < 1e-12);
        assert_eq!(out.seg[1], 8);
        assert_eq!((out.range[2], out.seg[2]), (10.0, NO_HIT));
    }

    #[test]
    fn the_floor_and_what_stands_above_the_plane_are_not_seen() {
        let s = scanner(0.0, 0.0, 8);
        let prims = [
            Primitive {
                shape: Shape::Plane,
                pose: Isometry3::identity(),
                seg: 1,
            },
            at(1.0, 0.0, 1.0, Shape::Sphere { radius: 0.3 }, 2),
        ];
        let out = scan(&s, &prims).unwrap();
        assert!(out.seg.iter().all(|&g| g == NO_HIT));
        assert!(out.range.iter().all(|&r| r == 10.0));
    }

    #[test]
    fn the_nearer_of_two_wins_and_a_tie_goes_to_the_lower_index() {
        let s = scanner(0.0, 0.0, 1);
        let out = scan(&s, &[leg(3.0, 0.0, 1), leg(1.0, 0.0, 2)]).unwrap();
        assert_eq!(out.seg[0], 2);
        let out = scan(&s, &[leg(1.0, 0.0, 5), leg(1.0, 0.0, 6)]).unwrap();
        assert_eq!(out.seg[0], 5);
    }

    #[test]
    fn ranges_follow_the_scanners_pose() {
        // Turned a quarter about z: its beam 0 runs along the world's +y.
        let mut s = scanner(1.0, 1.0, 1);
        s.pose.rotation = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), FRAC_PI_2);
        let out = scan(&s, &[leg(1.0, 3.0, 4)]).unwrap();
        assert!((out.range[0] - 1.94).abs() < 1e-12);
        assert!((s.direction(0) - Vector3::y()).norm() < 1e-12);
    }

    #[test]
    fn returns_match_a_brute_force_ray_march() {
        // Legs and boxes at random: each beam's range against marching along it to the
        // first point inside a solid.
        let mut rng = Lcg(11);
        let prims: Vec<Primitive> = (0..12)
            .map(|i| {
                let (x, y) = (rng.range(-4.0, 4.0), rng.range(-4.0, 4.0));
                if i % 2 == 0 {
                    leg(x, y, i)
                } else {
                    at(
                        x,
                        y,
                        0.4,
                        Shape::Box {
                            half_extents: [rng.range(0.05, 0.4), rng.range(0.05, 0.4), 0.4],
                        },
                        i,
                    )
                }
            })
            .filter(|p| p.pose.translation.vector.xy().norm() > 0.7)
            .collect();
        let s = scanner(0.0, 0.0, 120);
        let out = scan(&s, &prims).unwrap();
        let inside = |p: &Vector3<f64>| {
            prims.iter().any(|q| {
                let l = q.pose.inverse_transform_point(&(*p).into());
                match q.shape {
                    Shape::Capsule {
                        radius,
                        half_height,
                    } => {
                        let z = l.z.clamp(-half_height, half_height);
                        (l.x * l.x + l.y * l.y + (l.z - z) * (l.z - z)).sqrt() <= radius
                    }
                    Shape::Box { half_extents: h } => {
                        l.x.abs() <= h[0] && l.y.abs() <= h[1] && l.z.abs() <= h[2]
                    }
                    _ => unreachable!(),
                }
            })
        };
        let origin = s.pose.translation.vector;
        for (i, &r) in out.range.iter().enumerate() {
            let d = s.direction(i);
            let hit = |t: f64| inside(&(origin + d * t));
            // March in 5 mm steps to the first point inside, then halve the last step.
            let marched = (10..2000).map(|k| k as f64 * 5e-3).find(|&t| hit(t));
            let marched = marched.map_or(10.0, |t| {
                let (mut lo, mut hi) = (t - 5e-3, t);
                for _ in 0..30 {
                    let mid = 0.5 * (lo + hi);
                    if hit(mid) {
                        hi = mid
                    } else {
                        lo = mid
                    }
                }
                hi
            });
            assert!(
                (r - marched).abs() <= 1e-6,
                "beam {i}: {r} against {marched}"
            );
        }
    }

    #[test]
    fn the_parallel_path_returns_what_the_serial_one_does() {
        let mut rng = Lcg(3);
        let prims: Vec<Primitive> = (0..40)
            .map(|i| leg(rng.range(-5.0, 5.0), rng.range(-5.0, 5.0), i))
            .collect();
        let few = scanner(0.2, -0.1, 1000);
        assert!(few.beams * prims.len() < PAR_MIN_WORK);
        let many = Scanner {
            beams: 4000,
            step: few.step / 4.0,
            ..few
        };
        let (a, b) = (scan(&few, &prims).unwrap(), scan(&many, &prims).unwrap());
        for i in 0..few.beams {
            assert_eq!(a.range[i], b.range[4 * i]);
            assert_eq!(a.seg[i], b.seg[4 * i]);
        }
    }

    #[test]
    fn bad_scanners_are_named() {
        let s = scanner(0.0, 0.0, 4);
        let cases = [
            (Scanner { beams: 0, ..s }, "beams"),
            (Scanner { step: 0.0, ..s }, "step"),
            (
                Scanner {
                    step: f64::NAN,
                    ..s
                },
                "step",
            ),
            (
                Scanner {
                    start: f64::INFINITY,
                    ..s
                },
                "start",
            ),
            (
                Scanner {
                    min_range: -1.0,
                    ..s
                },
                "min_range",
            ),
            (
                Scanner {
                    max_range: 0.01,
                    ..s
                },
                "max_range",
            ),
        ];
        for (bad, arg) in cases {
            let err = scan(&bad, &[]).unwrap_err().to_string();
            assert!(err.starts_with(arg), "{err}");
        }
        let bad = [at(0.0, 1.0, 0.3, Shape::Sphere { radius: -1.0 }, 0)];
        assert!(scan(&s, &bad)
            .unwrap_err()
            .to_string()
            .starts_with("params"));
    }
}
