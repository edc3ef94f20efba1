//! The collision solids of the cell and the distances between them.
//!
//! A solid is a *core* (a segment, a point, a box or a convex hull) grown by a *margin*:
//! a capsule is a segment grown by its radius, a ball a point grown by its radius. The gap
//! between two solids is the distance between their cores less both margins, so it is
//! negative when they overlap (a lower bound on the overlap's depth, not the depth).
//! Segment and point cores are measured in closed form against each other and against
//! boxes, the rest (hulls, box against box) by GJK ([`crate::gjk`]), all in f64.

use crate::error::{check_finite, GeometryError, Result};
use crate::gjk::{self, Support};
use nalgebra::{Isometry3, Point3, Vector3};

/// A collision solid in its own frame.
#[derive(Debug, Clone)]
pub enum Solid {
    /// Hemispheres of `radius` capping a cylinder along the local z axis from
    /// `-half_height` to `+half_height` (PyBullet's capsule).
    Capsule { radius: f64, half_height: f64 },
    /// A box of half extents `half` grown by `margin` in every direction (its edges and
    /// corners rounded with that radius).
    Cuboid { half: [f64; 3], margin: f64 },
    /// A ball of `radius`.
    Ball { radius: f64 },
    /// The convex hull of points (how PyBullet collides a URDF cylinder: a prism of its
    /// rim's vertices) grown by `margin`; `radius` bounds the points' distance from the
    /// origin.
    Convex {
        hull: Hull,
        radius: f64,
        margin: f64,
    },
}

/// The core of a capsule or a ball, which the closed forms measure.
enum Core {
    Segment(Point3<f64>, Point3<f64>),
    Point(Point3<f64>),
}

fn non_negative(arg: &'static str, v: f64) -> Result<f64> {
    if v.is_finite() && v >= 0.0 {
        Ok(v)
    } else {
        Err(GeometryError::range(
            arg,
            format!("must be finite and >= 0, got {v}"),
        ))
    }
}

fn positive(arg: &'static str, v: f64) -> Result<f64> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(GeometryError::range(
            arg,
            format!("must be finite and > 0, got {v}"),
        ))
    }
}

impl Solid {
    pub fn capsule(radius: f64, half_height: f64) -> Result<Self> {
        Ok(Solid::Capsule {
            radius: positive("radius", radius)?,
            half_height: positive("half_height", half_height)?,
        })
    }

    /// A box of half extents `half` with its edges rounded with radius `margin`, kept
    /// inside the extents: how PyBullet collides a box with a collision margin (its faces
    /// stay where they are).
    pub fn cuboid(half: [f64; 3], margin: f64) -> Result<Self> {
        let margin = non_negative("margin", margin)?;
        for h in half {
            if positive("half_extents", h)? <= margin {
                return Err(GeometryError::range(
                    "half_extents",
                    format!("must exceed the margin {margin}, got {h}"),
                ));
            }
        }
        Ok(Solid::Cuboid {
            half: half.map(|h| h - margin),
            margin,
        })
    }

    pub fn ball(radius: f64) -> Result<Self> {
        Ok(Solid::Ball {
            radius: positive("radius", radius)?,
        })
    }

    /// The convex hull of `points` (rows of `[x, y, z]`, at least 4 not in one plane)
    /// grown by `margin`: how PyBullet collides a convex mesh with a collision margin.
    pub fn convex(points: &[[f64; 3]], margin: f64) -> Result<Self> {
        let margin = non_negative("margin", margin)?;
        check_finite("vertices", points.as_flattened())?;
        if !spans_a_solid(points) {
            return Err(GeometryError::range(
                "vertices",
                format!(
                    "must span a solid (4 or more points not in one plane), got {} points",
                    points.len()
                ),
            ));
        }
        let hull = Hull::new(points);
        let radius = points
            .iter()
            .map(|p| Vector3::from(*p).norm())
            .fold(0.0, f64::max);
        Ok(Solid::Convex {
            hull,
            radius,
            margin,
        })
    }

    /// The radius of a ball about the solid's origin that holds it.
    pub fn bounding_radius(&self) -> f64 {
        match self {
            Solid::Capsule {
                radius,
                half_height,
            } => radius + half_height,
            Solid::Cuboid { half, margin } => Vector3::from(*half).norm() + margin,
            Solid::Ball { radius } => *radius,
            Solid::Convex { radius, margin, .. } => radius + margin,
        }
    }

    /// Half extents of the solid's box in its own frame.
    pub fn half_extents(&self) -> [f64; 3] {
        match self {
            Solid::Capsule {
                radius,
                half_height,
            } => [*radius, *radius, radius + half_height],
            Solid::Cuboid { half, margin } => half.map(|h| h + margin),
            Solid::Ball { radius } => [*radius; 3],
            Solid::Convex { hull, margin, .. } => {
                let mut out = [*margin; 3];
                for p in &hull.vertices {
                    for (o, c) in out.iter_mut().zip(p.iter()) {
                        *o = o.max(c.abs() + margin);
                    }
                }
                out
            }
        }
    }

    /// A capsule in the solid's frame that holds it: segment ends and radius. Its axis is
    /// the solid's longest local axis through the centre of its box, its radius the
    /// farthest a point of the core lies from that axis (plus the margin), and its ends
    /// pulled in as far as every point stays within the radius (a capsule about a
    /// cylinder's prism is the prism's own length, not a radius longer at each end).
    pub fn enclosing_capsule(&self) -> (Point3<f64>, Point3<f64>, f64) {
        let corners = |h: &[f64; 3]| -> Vec<Point3<f64>> {
            (0..8)
                .map(|i| {
                    let sign = |bit: usize| if i & bit == 0 { -1.0 } else { 1.0 };
                    Point3::new(sign(1) * h[0], sign(2) * h[1], sign(4) * h[2])
                })
                .collect()
        };
        let (points, margin) = match self {
            Solid::Capsule {
                radius,
                half_height,
            } => {
                return (
                    Point3::new(0.0, 0.0, -half_height),
                    Point3::new(0.0, 0.0, *half_height),
                    *radius,
                )
            }
            Solid::Ball { radius } => return (Point3::origin(), Point3::origin(), *radius),
            Solid::Cuboid { half, margin } => (corners(half), *margin),
            Solid::Convex { hull, margin, .. } => (hull.vertices.clone(), *margin),
        };
        let mut lo = points[0].coords;
        let mut hi = lo;
        for p in &points {
            lo = lo.inf(&p.coords);
            hi = hi.sup(&p.coords);
        }
        let k = (hi - lo).imax();
        let centre = (lo + hi) / 2.0;
        // (position along the axis, distance from it) of each point.
        let polar: Vec<(f64, f64)> = points
            .iter()
            .map(|p| {
                let mut d = p.coords - centre;
                let t = d[k];
                d[k] = 0.0;
                (t, d.norm())
            })
            .collect();
        let reach = polar.iter().map(|&(_, r)| r).fold(0.0, f64::max);
        let slack = |r: f64| (reach * reach - r * r).max(0.0).sqrt();
        let t_lo = polar
            .iter()
            .map(|&(t, r)| t + slack(r))
            .fold(f64::INFINITY, f64::min);
        let t_hi = polar
            .iter()
            .map(|&(t, r)| t - slack(r))
            .fold(f64::NEG_INFINITY, f64::max);
        let along = |t: f64| {
            let mut c = centre;
            c[k] += t;
            Point3::from(c)
        };
        if t_lo <= t_hi {
            (along(t_lo), along(t_hi), reach + margin)
        } else {
            // Shorter than it is wide: a ball about the middle.
            let c = along((t_lo + t_hi) / 2.0);
            let r = points.iter().map(|p| (p - c).norm()).fold(0.0, f64::max);
            (c, c, r + margin)
        }
    }

    fn margin(&self) -> f64 {
        match self {
            Solid::Capsule { radius, .. } | Solid::Ball { radius } => *radius,
            Solid::Cuboid { margin, .. } | Solid::Convex { margin, .. } => *margin,
        }
    }
}

/// A convex hull's vertices, with a support mapping that is quick for a prism along z
/// (two caps of one convex polygon: the hull PyBullet builds for a URDF cylinder).
#[derive(Debug, Clone)]
pub struct Hull {
    vertices: Vec<Point3<f64>>,
    prism: Option<Prism>,
}

/// A prism's rim in angular order, the angle of each rim vertex, and the caps' heights.
#[derive(Debug, Clone)]
struct Prism {
    rim: Vec<[f64; 2]>,
    angles: Vec<f64>,
    z: [f64; 2],
}

impl Hull {
    fn new(points: &[[f64; 3]]) -> Self {
        Self {
            vertices: points.iter().map(|p| Point3::from(*p)).collect(),
            prism: Prism::detect(points),
        }
    }

    /// The vertex farthest along `d`: by a search over the rim's angles and a climb to the
    /// best neighbour for a prism (its rim is convex: the dot product rises and falls once
    /// around it), by a scan of every vertex otherwise.
    pub(crate) fn support(&self, d: &Vector3<f64>) -> Point3<f64> {
        if let Some(p) = &self.prism {
            let n = p.rim.len();
            let dot = |i: usize| p.rim[i][0] * d.x + p.rim[i][1] * d.y;
            let angle = d.y.atan2(d.x);
            let mut i = p.angles.partition_point(|&a| a < angle) % n;
            loop {
                let (prev, next) = ((i + n - 1) % n, (i + 1) % n);
                if dot(next) > dot(i) {
                    i = next;
                } else if dot(prev) > dot(i) {
                    i = prev;
                } else {
                    break;
                }
            }
            let z = if d.z >= 0.0 { p.z[1] } else { p.z[0] };
            return Point3::new(p.rim[i][0], p.rim[i][1], z);
        }
        let mut best = self.vertices[0];
        let mut top = best.coords.dot(d);
        for v in &self.vertices[1..] {
            let s = v.coords.dot(d);
            if s > top {
                top = s;
                best = *v;
            }
        }
        best
    }
}

impl Prism {
    /// The prism `points` are, if they are one: every point at one of two heights, the
    /// same strictly convex polygon at both (to 1e-12 m).
    fn detect(points: &[[f64; 3]]) -> Option<Self> {
        const TOL: f64 = 1e-12;
        let lo = points.iter().map(|p| p[2]).fold(f64::INFINITY, f64::min);
        let hi = points
            .iter()
            .map(|p| p[2])
            .fold(f64::NEG_INFINITY, f64::max);
        let cap = |z: f64| -> Vec<[f64; 2]> {
            let mut c: Vec<[f64; 2]> = points
                .iter()
                .filter(|p| (p[2] - z).abs() <= TOL)
                .map(|p| [p[0], p[1]])
                .collect();
            c.sort_by(|a, b| a[1].atan2(a[0]).total_cmp(&b[1].atan2(b[0])));
            c
        };
        let (bottom, top) = (cap(lo), cap(hi));
        let same = bottom.len() == top.len()
            && bottom.len() >= 3
            && bottom.len() + top.len() == points.len()
            && bottom
                .iter()
                .zip(&top)
                .all(|(a, b)| (a[0] - b[0]).abs() <= TOL && (a[1] - b[1]).abs() <= TOL);
        if !same || hi - lo <= TOL {
            return None;
        }
        let n = top.len();
        let convex = (0..n).all(|i| {
            let (a, b, c) = (top[i], top[(i + 1) % n], top[(i + 2) % n]);
            (b[0] - a[0]) * (c[1] - b[1]) - (b[1] - a[1]) * (c[0] - b[0]) > 0.0
        });
        let angles = top.iter().map(|p| p[1].atan2(p[0])).collect();
        convex.then_some(Prism {
            rim: top,
            angles,
            z: [lo, hi],
        })
    }
}

/// Whether `points` has 4 points not in one plane (up to a nanometre).
fn spans_a_solid(points: &[[f64; 3]]) -> bool {
    let v: Vec<Vector3<f64>> = points.iter().map(|p| Vector3::from(*p)).collect();
    let Some(p0) = v.first() else {
        return false;
    };
    let far = |key: &dyn Fn(&Vector3<f64>) -> f64| {
        v.iter()
            .map(|p| (key(p), *p))
            .fold((0.0, *p0), |a, b| if b.0 > a.0 { b } else { a })
    };
    let (_, p1) = far(&|p| (p - p0).norm());
    let axis = p1 - p0;
    let (_, p2) = far(&|p| axis.cross(&(p - p0)).norm());
    let normal = axis.cross(&(p2 - p0));
    let n = normal.norm();
    n > 0.0 && far(&|p| normal.dot(&(p - p0)).abs() / n).0 > 1e-9
}

/// The axis-aligned box holding `solid` at `pose`: (min, max) corners.
pub fn world_box(solid: &Solid, pose: &Isometry3<f64>) -> ([f64; 3], [f64; 3]) {
    let half = solid.half_extents();
    let r = pose.rotation.to_rotation_matrix();
    let c = pose.translation.vector;
    let mut lo = [0.0; 3];
    let mut hi = [0.0; 3];
    for i in 0..3 {
        let extent: f64 = (0..3).map(|j| r[(i, j)].abs() * half[j]).sum();
        lo[i] = c[i] - extent;
        hi[i] = c[i] + extent;
    }
    (lo, hi)
}

/// Distance from point `p` to the box `(lo, hi)`; 0 inside.
pub fn point_box_distance(p: &Vector3<f64>, lo: &[f64; 3], hi: &[f64; 3]) -> f64 {
    let mut sq = 0.0;
    for i in 0..3 {
        let d = (lo[i] - p[i]).max(p[i] - hi[i]).max(0.0);
        sq += d * d;
    }
    sq.sqrt()
}

fn core_segment(half_height: f64, pose: &Isometry3<f64>) -> (Point3<f64>, Point3<f64>) {
    (
        pose * Point3::new(0.0, 0.0, -half_height),
        pose * Point3::new(0.0, 0.0, half_height),
    )
}

/// Closest points of segments `p0 q0` and `p1 q1` (Ericson, Real-Time Collision Detection
/// 5.1.9): the squared distance between them.
pub fn segment_segment_sq(
    p0: &Point3<f64>,
    q0: &Point3<f64>,
    p1: &Point3<f64>,
    q1: &Point3<f64>,
) -> f64 {
    let d1 = q0 - p0;
    let d2 = q1 - p1;
    let r = p0 - p1;
    let a = d1.norm_squared();
    let e = d2.norm_squared();
    let f = d2.dot(&r);
    const EPS: f64 = 1e-18;
    let (s, t) = if a <= EPS && e <= EPS {
        (0.0, 0.0)
    } else if a <= EPS {
        (0.0, (f / e).clamp(0.0, 1.0))
    } else {
        let c = d1.dot(&r);
        if e <= EPS {
            ((-c / a).clamp(0.0, 1.0), 0.0)
        } else {
            let b = d1.dot(&d2);
            let denom = a * e - b * b;
            let mut s = if denom > EPS * a * e {
                ((b * f - c * e) / denom).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let mut t = (b * s + f) / e;
            if t < 0.0 {
                t = 0.0;
                s = (-c / a).clamp(0.0, 1.0);
            } else if t > 1.0 {
                t = 1.0;
                s = ((b - c) / a).clamp(0.0, 1.0);
            }
            (s, t)
        }
    };
    let c0 = p0 + d1 * s;
    let c1 = p1 + d2 * t;
    (c0 - c1).norm_squared()
}

/// Squared distance from `x` to the segment `p q`.
pub fn point_segment_sq(x: &Point3<f64>, p: &Point3<f64>, q: &Point3<f64>) -> f64 {
    let d = q - p;
    let len = d.norm_squared();
    let t = if len > 0.0 {
        ((x - p).dot(&d) / len).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (x - (p + d * t)).norm_squared()
}

/// Squared distance from the segment `a + t d`, `t` in [0, 1], to the box of half extents
/// `h` about the origin, exactly: the squared distance is a convex quadratic between the
/// parameters where the segment crosses a face's plane, minimised piece by piece.
pub fn segment_box_sq(a: &Vector3<f64>, d: &Vector3<f64>, h: &[f64; 3]) -> f64 {
    let mut cuts = [0.0f64; 8];
    let mut n = 0;
    cuts[n] = 0.0;
    n += 1;
    cuts[n] = 1.0;
    n += 1;
    for i in 0..3 {
        if d[i] != 0.0 {
            for s in [-1.0, 1.0] {
                let t = (s * h[i] - a[i]) / d[i];
                if t > 0.0 && t < 1.0 {
                    cuts[n] = t;
                    n += 1;
                }
            }
        }
    }
    let cuts = &mut cuts[..n];
    cuts.sort_unstable_by(f64::total_cmp);
    let at = |t: f64| -> f64 {
        (0..3)
            .map(|i| {
                let x = a[i] + t * d[i];
                let e = (x.abs() - h[i]).max(0.0);
                e * e
            })
            .sum()
    };
    let mut best = at(0.0).min(at(1.0));
    for w in cuts.windows(2) {
        let (t0, t1) = (w[0], w[1]);
        let mid = 0.5 * (t0 + t1);
        // On this piece each axis lies below, inside or above its slab throughout.
        let (mut num, mut den) = (0.0, 0.0);
        for i in 0..3 {
            let x = a[i] + mid * d[i];
            let offset = if x > h[i] {
                a[i] - h[i]
            } else if x < -h[i] {
                a[i] + h[i]
            } else {
                continue;
            };
            num += offset * d[i];
            den += d[i] * d[i];
        }
        if den > 0.0 {
            let t = (-num / den).clamp(t0, t1);
            best = best.min(at(t));
        }
        best = best.min(at(t1));
    }
    best
}

fn closed_core(solid: &Solid, pose: &Isometry3<f64>) -> Option<Core> {
    match solid {
        Solid::Capsule { half_height, .. } => {
            let (a, b) = core_segment(*half_height, pose);
            Some(Core::Segment(a, b))
        }
        Solid::Ball { .. } => Some(Core::Point(Point3::from(pose.translation.vector))),
        Solid::Cuboid { .. } | Solid::Convex { .. } => None,
    }
}

/// A solid's core placed in the world, as GJK reads it.
struct Placed<'a> {
    solid: &'a Solid,
    pose: &'a Isometry3<f64>,
}

impl Support for Placed<'_> {
    fn support(&self, dir: &Vector3<f64>) -> Point3<f64> {
        let d = self.pose.rotation.inverse() * dir;
        let local = match self.solid {
            Solid::Capsule { half_height, .. } => Point3::new(
                0.0,
                0.0,
                if d.z >= 0.0 {
                    *half_height
                } else {
                    -half_height
                },
            ),
            Solid::Ball { .. } => Point3::origin(),
            Solid::Cuboid { half, .. } => Point3::new(
                half[0].copysign(d.x),
                half[1].copysign(d.y),
                half[2].copysign(d.z),
            ),
            Solid::Convex { hull, .. } => hull.support(&d),
        };
        self.pose * local
    }
}

/// A lower bound on the gap between `solid` at `pose` and anything inside the
/// axis-aligned box `(lo, hi)`: for a capsule or a ball the distance from its core to the
/// box less its radius, for the others their bounding ball's.
pub fn box_lower_bound(solid: &Solid, pose: &Isometry3<f64>, lo: &[f64; 3], hi: &[f64; 3]) -> f64 {
    let centre = Vector3::new(
        0.5 * (lo[0] + hi[0]),
        0.5 * (lo[1] + hi[1]),
        0.5 * (lo[2] + hi[2]),
    );
    let half = [
        0.5 * (hi[0] - lo[0]),
        0.5 * (hi[1] - lo[1]),
        0.5 * (hi[2] - lo[2]),
    ];
    match closed_core(solid, pose) {
        Some(Core::Segment(p, q)) => {
            segment_box_sq(&(p.coords - centre), &(q - p), &half).sqrt() - solid.margin()
        }
        Some(Core::Point(x)) => {
            segment_box_sq(&(x.coords - centre), &Vector3::zeros(), &half).sqrt() - solid.margin()
        }
        None => point_box_distance(&pose.translation.vector, lo, hi) - solid.bounding_radius(),
    }
}

/// The gap between solid `a` at `pa` and solid `b` at `pb`, metres: negative when they
/// overlap (see the module docstring).
pub fn gap(a: &Solid, pa: &Isometry3<f64>, b: &Solid, pb: &Isometry3<f64>) -> f64 {
    let margins = a.margin() + b.margin();
    // A capsule or a ball against a box: in the box's frame, exactly.
    for (round, pr, other, po) in [(a, pa, b, pb), (b, pb, a, pa)] {
        if let (Solid::Cuboid { half, .. }, Some(c)) = (other, closed_core(round, pr)) {
            let inv = po.inverse();
            let sq = match c {
                Core::Segment(p, q) => {
                    let (p, q) = (inv * p, inv * q);
                    segment_box_sq(&p.coords, &(q - p), half)
                }
                Core::Point(x) => segment_box_sq(&(inv * x).coords, &Vector3::zeros(), half),
            };
            return sq.sqrt() - margins;
        }
    }
    if let (Some(ca), Some(cb)) = (closed_core(a, pa), closed_core(b, pb)) {
        let sq = match (&ca, &cb) {
            (Core::Segment(p0, q0), Core::Segment(p1, q1)) => segment_segment_sq(p0, q0, p1, q1),
            (Core::Segment(p, q), Core::Point(x)) | (Core::Point(x), Core::Segment(p, q)) => {
                point_segment_sq(x, p, q)
            }
            (Core::Point(x), Core::Point(y)) => (x - y).norm_squared(),
        };
        return sq.sqrt() - margins;
    }
    // GJK's lower bound: stepping must never take a gap for wider than it is.
    let d = gjk::distance(
        &Placed { solid: a, pose: pa },
        &Placed { solid: b, pose: pb },
    );
    d.lower - margins
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::Lcg;
    use nalgebra::{Translation3, UnitQuaternion};

    fn pose(rng: &mut Lcg) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(
                rng.range(-0.6, 0.6),
                rng.range(-0.6, 0.6),
                rng.range(-0.6, 0.6),
            ),
            UnitQuaternion::from_euler_angles(
                rng.range(-3.0, 3.0),
                rng.range(-1.5, 1.5),
                rng.range(-3.0, 3.0),
            ),
        )
    }

    /// Points on the surface of a solid (a fine lattice of its boundary) in its frame.
    fn surface(solid: &Solid) -> Vec<Point3<f64>> {
        let mut out = Vec::new();
        let n = 12;
        match solid {
            Solid::Capsule {
                radius,
                half_height,
            } => {
                for i in 0..=n {
                    for j in 0..n {
                        let phi = 2.0 * std::f64::consts::PI * j as f64 / n as f64;
                        // Cylinder, then both caps.
                        let z = -half_height + 2.0 * half_height * i as f64 / n as f64;
                        out.push(Point3::new(radius * phi.cos(), radius * phi.sin(), z));
                        let theta = std::f64::consts::FRAC_PI_2 * i as f64 / n as f64;
                        for s in [-1.0, 1.0] {
                            out.push(Point3::new(
                                radius * theta.sin() * phi.cos(),
                                radius * theta.sin() * phi.sin(),
                                s * (half_height + radius * theta.cos()),
                            ));
                        }
                    }
                }
            }
            Solid::Cuboid { half, margin } => {
                let half = half.map(|h| h + margin);
                for i in 0..=n {
                    for j in 0..=n {
                        let u = -1.0 + 2.0 * i as f64 / n as f64;
                        let v = -1.0 + 2.0 * j as f64 / n as f64;
                        for s in [-1.0, 1.0] {
                            out.push(Point3::new(s * half[0], u * half[1], v * half[2]));
                            out.push(Point3::new(u * half[0], s * half[1], v * half[2]));
                            out.push(Point3::new(u * half[0], v * half[1], s * half[2]));
                        }
                    }
                }
            }
            _ => unreachable!("the oracle samples capsules and boxes"),
        }
        out
    }

    /// The brute-force gap between two separated solids: the smallest distance between
    /// their surface lattices (an overestimate by at most the lattice's spacing).
    fn lattice_gap(a: &Solid, pa: &Isometry3<f64>, b: &Solid, pb: &Isometry3<f64>) -> f64 {
        let sa: Vec<Point3<f64>> = surface(a).iter().map(|p| pa * p).collect();
        let sb: Vec<Point3<f64>> = surface(b).iter().map(|p| pb * p).collect();
        let mut best = f64::INFINITY;
        for p in &sa {
            for q in &sb {
                best = best.min((p - q).norm());
            }
        }
        best
    }

    #[test]
    fn gaps_match_a_surface_lattice_oracle() {
        let mut rng = Lcg(11);
        let solids = [
            Solid::capsule(0.075, 0.3).unwrap(),
            Solid::capsule(0.05, 0.06).unwrap(),
            Solid::cuboid([0.3, 0.2, 0.02], 0.0).unwrap(),
        ];
        let mut checked = 0;
        for _ in 0..120 {
            let (i, j) = ((rng.unit() * 3.0) as usize, (rng.unit() * 3.0) as usize);
            let (pa, pb) = (pose(&mut rng), pose(&mut rng));
            let g = gap(&solids[i], &pa, &solids[j], &pb);
            if g > 0.01 {
                let want = lattice_gap(&solids[i], &pa, &solids[j], &pb);
                // The lattice's spacing bounds how far above the gap its minimum lies.
                assert!(
                    g <= want + 1e-9 && want - g < 0.03,
                    "{i} {j}: {g} vs {want}"
                );
                checked += 1;
            }
        }
        assert!(checked > 40);
    }

    #[test]
    fn gaps_by_hand() {
        let id = Isometry3::identity();
        let at = |x: f64, y: f64, z: f64| Isometry3::translation(x, y, z);
        let cap = Solid::capsule(0.1, 0.5).unwrap();
        // Two parallel capsules 1 m apart: 0.8 m between their surfaces; crossed ones 0.3 m.
        assert!((gap(&cap, &id, &cap, &at(1.0, 0.0, 0.0)) - 0.8).abs() < 1e-12);
        let crossed = Isometry3::from_parts(
            Translation3::new(0.5, 0.0, 0.0),
            UnitQuaternion::from_euler_angles(std::f64::consts::FRAC_PI_2, 0.0, 0.0),
        );
        assert!((gap(&cap, &id, &cap, &crossed) - 0.3).abs() < 1e-12);
        // Overlapping: negative.
        assert!(gap(&cap, &id, &cap, &at(0.1, 0.0, 0.0)) < 0.0);
        // A ball above a box's top face.
        let slab = Solid::cuboid([1.0, 1.0, 0.05], 0.0).unwrap();
        let ball = Solid::ball(0.2).unwrap();
        assert!((gap(&slab, &id, &ball, &at(0.3, -0.2, 0.5)) - 0.25).abs() < 1e-6);
        // A capsule standing on the box's top face, 1 cm above it.
        let standing = at(0.0, 0.0, 0.05 + 0.01 + 0.1 + 0.5);
        assert!((gap(&cap, &standing, &slab, &id) - 0.01).abs() < 1e-6);
        // A hull: the unit cube's corners, as a convex solid, 0.5 m from a ball.
        let corners: Vec<[f64; 3]> = (0..8)
            .map(|i| {
                [
                    if i & 1 == 0 { -0.5 } else { 0.5 },
                    if i & 2 == 0 { -0.5 } else { 0.5 },
                    if i & 4 == 0 { -0.5 } else { 0.5 },
                ]
            })
            .collect();
        let cube = Solid::convex(&corners, 0.0).unwrap();
        assert!((cube.bounding_radius() - 0.75f64.sqrt()).abs() < 1e-12);
        let g = gap(&cube, &id, &ball, &at(1.2, 0.0, 0.0));
        assert!((g - 0.5).abs() < 1e-9, "{g}");
        assert_eq!(cube.half_extents(), [0.5, 0.5, 0.5]);
        // Grown by a margin, the hull comes that much nearer.
        let grown = Solid::convex(&corners, 0.001).unwrap();
        let g2 = gap(&grown, &id, &ball, &at(1.2, 0.0, 0.0));
        assert!((g - g2 - 0.001).abs() < 1e-6, "{g} {g2}");
        // A box rounded inside its extents keeps its faces, and its corners recede: a ball
        // 0.1 m out along the corner's diagonal is m (sqrt 3 - 1) farther.
        let m = 0.001;
        let rounded = Solid::cuboid([0.6, 0.4, 0.02], m).unwrap();
        let face = gap(&rounded, &id, &ball, &at(0.0, 0.0, 0.3));
        assert!((face - 0.08).abs() < 1e-12, "{face}");
        let d = 0.1 / 3f64.sqrt();
        let corner = gap(&rounded, &id, &ball, &at(0.6 + d, 0.4 + d, 0.02 + d));
        let want = 0.1 + m * (3f64.sqrt() - 1.0) - 0.2;
        assert!((corner - want).abs() < 1e-12, "{corner} vs {want}");
        assert!(Solid::cuboid([0.001, 1.0, 1.0], 0.001).is_err());
    }

    #[test]
    fn boxes_hold_their_solids() {
        let mut rng = Lcg(5);
        for solid in [
            Solid::capsule(0.1, 0.4).unwrap(),
            Solid::cuboid([0.3, 0.1, 0.05], 0.0).unwrap(),
        ] {
            for _ in 0..50 {
                let p = pose(&mut rng);
                let (lo, hi) = world_box(&solid, &p);
                for x in surface(&solid) {
                    let w = p * x;
                    assert!((0..3).all(|i| w[i] >= lo[i] - 1e-12 && w[i] <= hi[i] + 1e-12));
                    assert!((x.coords.norm()) <= solid.bounding_radius() + 1e-12);
                }
            }
        }
        let (lo, hi) = ([0.0, 0.0, 0.0], [1.0, 1.0, 1.0]);
        assert_eq!(
            point_box_distance(&Vector3::new(0.5, 0.5, 0.5), &lo, &hi),
            0.0
        );
        assert!((point_box_distance(&Vector3::new(2.0, 0.5, 3.0), &lo, &hi) - 5f64.sqrt()) < 1e-12);
    }

    #[test]
    fn a_prisms_quick_support_is_the_scan_of_its_vertices() {
        let mut rng = Lcg(4);
        let mut points = Vec::new();
        // PyBullet's kind of prism: 32 rim vertices, slightly off a circle, at two heights.
        for i in 0..32 {
            let a = 2.0 * std::f64::consts::PI * i as f64 / 32.0;
            let r = 0.2 * (1.0 - 2e-4 * rng.unit());
            for z in [-0.375, 0.375] {
                points.push([r * a.cos(), r * a.sin(), z]);
            }
        }
        let hull = Hull::new(&points);
        assert!(hull.prism.is_some());
        let scan = Hull {
            vertices: hull.vertices.clone(),
            prism: None,
        };
        for _ in 0..2000 {
            let d = Vector3::new(
                rng.range(-1.0, 1.0),
                rng.range(-1.0, 1.0),
                rng.range(-1.0, 1.0),
            );
            let (a, b) = (hull.support(&d), scan.support(&d));
            assert!((a.coords.dot(&d) - b.coords.dot(&d)).abs() < 1e-15, "{d:?}");
        }
        // Not a prism: caps of different polygons.
        points[0][0] *= 0.5;
        assert!(Hull::new(&points).prism.is_none());
    }

    #[test]
    fn bad_solids_are_named() {
        assert!(Solid::capsule(0.0, 1.0)
            .unwrap_err()
            .to_string()
            .starts_with("radius"));
        assert!(Solid::cuboid([1.0, f64::NAN, 1.0], 0.0).is_err());
        let flat = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
        assert!(Solid::convex(&flat, 0.0)
            .unwrap_err()
            .to_string()
            .starts_with("vertices"));
    }
}
