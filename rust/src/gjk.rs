//! The distance between two convex sets by the Gilbert-Johnson-Keerthi algorithm, in f64.
//!
//! Each set is given by its support mapping (the point of the set farthest along a
//! direction). GJK walks a simplex of points of the Minkowski difference `A - B` towards
//! the origin; the closest point of the simplex to the origin bounds the distance from
//! above, its support in the other direction from below, and the two meet. The closest
//! point on a simplex of up to four points is found by trying every face, edge and vertex
//! (Ericson, Real-Time Collision Detection 5.1.5 and 5.1.6), which is simple and robust
//! for sets as degenerate as a prism's coplanar rim vertices.
//!
//! Why not parry3d's GJK: it works in f32, and on PyBullet's 32-sided cylinder prisms it
//! stopped 1.4 mm (2%) from the true distance near a rim, more than the kinematic mode may
//! differ from PyBullet.

use nalgebra::{Point3, Vector3};

/// A convex set's support mapping in some common frame.
pub trait Support {
    /// The point of the set farthest along `dir` (any one, if several).
    fn support(&self, dir: &Vector3<f64>) -> Point3<f64>;
}

/// The result of [`distance`]: bounds on the distance between the sets.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bounds {
    /// A distance the sets are at least apart (0 when they meet).
    pub lower: f64,
    /// A distance realised by a pair of their points.
    pub upper: f64,
}

/// Relative gap between the bounds at which GJK stops.
const REL_TOL: f64 = 1e-10;
/// Absolute gap, metres.
const ABS_TOL: f64 = 1e-12;
const MAX_ITERATIONS: usize = 128;

/// The closest point to the origin on the segment `a b`, with the barycentric weight of
/// `b`.
fn on_segment(a: &Vector3<f64>, b: &Vector3<f64>) -> (Vector3<f64>, f64) {
    let ab = b - a;
    let len = ab.norm_squared();
    if len == 0.0 {
        return (*a, 0.0);
    }
    let t = (-a.dot(&ab) / len).clamp(0.0, 1.0);
    (a + ab * t, t)
}

/// The closest point to the origin on the triangle `a b c` (Ericson 5.1.5), with the
/// barycentric weights of its vertices.
fn on_triangle(a: &Vector3<f64>, b: &Vector3<f64>, c: &Vector3<f64>) -> (Vector3<f64>, [f64; 3]) {
    let ab = b - a;
    let ac = c - a;
    let ap = -a;
    let d1 = ab.dot(&ap);
    let d2 = ac.dot(&ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return (*a, [1.0, 0.0, 0.0]);
    }
    let bp = -b;
    let d3 = ab.dot(&bp);
    let d4 = ac.dot(&bp);
    if d3 >= 0.0 && d4 <= d3 {
        return (*b, [0.0, 1.0, 0.0]);
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return (a + ab * v, [1.0 - v, v, 0.0]);
    }
    let cp = -c;
    let d5 = ab.dot(&cp);
    let d6 = ac.dot(&cp);
    if d6 >= 0.0 && d5 <= d6 {
        return (*c, [0.0, 0.0, 1.0]);
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return (a + ac * w, [1.0 - w, 0.0, w]);
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return (b + (c - b) * w, [0.0, 1.0 - w, w]);
    }
    let denom = va + vb + vc;
    if denom == 0.0 {
        // A degenerate triangle: its longest edge holds every point of it.
        let edges = [(a, b, 0, 1), (b, c, 1, 2), (a, c, 0, 2)];
        let mut best = (Vector3::zeros(), [0.0; 3], f64::INFINITY);
        for (p, q, i, j) in edges {
            let (x, t) = on_segment(p, q);
            if x.norm_squared() < best.2 {
                let mut w = [0.0; 3];
                w[i] = 1.0 - t;
                w[j] = t;
                best = (x, w, x.norm_squared());
            }
        }
        return (best.0, best.1);
    }
    let v = vb / denom;
    let w = vc / denom;
    (a + ab * v + ac * w, [1.0 - v - w, v, w])
}

/// Whether the origin lies on the far side of the plane through `a b c` from `d` (or on
/// it).
fn outside(a: &Vector3<f64>, b: &Vector3<f64>, c: &Vector3<f64>, d: &Vector3<f64>) -> bool {
    let n = (b - a).cross(&(c - a));
    let origin_side = -a.dot(&n);
    let d_side = (d - a).dot(&n);
    origin_side * d_side <= 0.0
}

/// The closest point to the origin on the simplex `w` (1 to 4 points), and the points of
/// `w` it is a combination of (kept in `w`). Returns None when the origin lies inside a
/// tetrahedron.
fn closest(w: &mut Vec<Vector3<f64>>) -> Option<Vector3<f64>> {
    match w.len() {
        1 => Some(w[0]),
        2 => {
            let (x, t) = on_segment(&w[0], &w[1]);
            if t == 0.0 {
                w.truncate(1);
            } else if t == 1.0 {
                w.swap_remove(0);
            }
            Some(x)
        }
        3 => {
            let (x, bary) = on_triangle(&w[0], &w[1], &w[2]);
            let kept: Vec<Vector3<f64>> = (0..3).filter(|&i| bary[i] > 0.0).map(|i| w[i]).collect();
            *w = kept;
            Some(x)
        }
        _ => {
            let (a, b, c, d) = (w[0], w[1], w[2], w[3]);
            let faces = [
                ([a, b, c], d),
                ([a, c, d], b),
                ([a, d, b], c),
                ([b, d, c], a),
            ];
            let mut best: Option<(Vector3<f64>, Vec<Vector3<f64>>)> = None;
            for (f, opposite) in faces {
                if !outside(&f[0], &f[1], &f[2], &opposite) {
                    continue;
                }
                let (x, bary) = on_triangle(&f[0], &f[1], &f[2]);
                if best
                    .as_ref()
                    .is_none_or(|(y, _)| x.norm_squared() < y.norm_squared())
                {
                    let kept = (0..3).filter(|&i| bary[i] > 0.0).map(|i| f[i]).collect();
                    best = Some((x, kept));
                }
            }
            let (x, kept) = best?;
            *w = kept;
            Some(x)
        }
    }
}

/// Bounds on the distance between convex sets `a` and `b` (both in one frame).
pub fn distance(a: &impl Support, b: &impl Support) -> Bounds {
    let point = |dir: &Vector3<f64>| a.support(dir) - b.support(&-dir);
    let mut v = point(&Vector3::x());
    let mut simplex: Vec<Vector3<f64>> = vec![v];
    let mut lower = 0.0f64;
    for _ in 0..MAX_ITERATIONS {
        let norm = v.norm();
        if norm <= ABS_TOL {
            return Bounds {
                lower: 0.0,
                upper: norm,
            };
        }
        let w = point(&-v);
        // The support along -v puts the whole set beyond this distance along v.
        lower = lower.max(v.dot(&w) / norm);
        if norm - lower <= REL_TOL * norm + ABS_TOL {
            return Bounds {
                lower: lower.max(0.0),
                upper: norm,
            };
        }
        if simplex
            .iter()
            .any(|s| (s - w).norm_squared() <= ABS_TOL * ABS_TOL)
        {
            // No new point: the simplex cannot come nearer.
            break;
        }
        simplex.push(w);
        match closest(&mut simplex) {
            Some(x) => v = x,
            None => {
                return Bounds {
                    lower: 0.0,
                    upper: 0.0,
                }
            }
        }
    }
    Bounds {
        lower: lower.max(0.0),
        upper: v.norm(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::Lcg;

    struct Hull(Vec<Point3<f64>>);
    impl Support for Hull {
        fn support(&self, dir: &Vector3<f64>) -> Point3<f64> {
            *self
                .0
                .iter()
                .max_by(|p, q| p.coords.dot(dir).total_cmp(&q.coords.dot(dir)))
                .unwrap()
        }
    }

    fn prism(n: usize, r: f64, h: f64, at: Vector3<f64>) -> Hull {
        let mut v = Vec::new();
        for i in 0..n {
            let a = 2.0 * std::f64::consts::PI * i as f64 / n as f64;
            for z in [-h, h] {
                v.push(Point3::from(at + Vector3::new(r * a.cos(), r * a.sin(), z)));
            }
        }
        Hull(v)
    }

    /// The distance from `p` to a prism by its geometry: the rim polygon's region, the
    /// caps' heights.
    fn point_prism(p: &Vector3<f64>, n: usize, r: f64, h: f64) -> f64 {
        // Inside the polygon's apothem-bounded slab: the distance to the polygon in the
        // plane, by brute force over the edges.
        let mut inside = true;
        let mut planar = f64::INFINITY;
        for i in 0..n {
            let a0 = 2.0 * std::f64::consts::PI * i as f64 / n as f64;
            let a1 = 2.0 * std::f64::consts::PI * (i + 1) as f64 / n as f64;
            let (x0, y0, x1, y1) = (r * a0.cos(), r * a0.sin(), r * a1.cos(), r * a1.sin());
            let (ex, ey) = (x1 - x0, y1 - y0);
            let cross = ex * (p.y - y0) - ey * (p.x - x0);
            if cross < 0.0 {
                inside = false;
            }
            let t = (((p.x - x0) * ex + (p.y - y0) * ey) / (ex * ex + ey * ey)).clamp(0.0, 1.0);
            planar = planar.min((p.x - x0 - t * ex).hypot(p.y - y0 - t * ey));
        }
        let radial = if inside { 0.0 } else { planar };
        let vertical = (p.z.abs() - h).max(0.0);
        radial.hypot(vertical)
    }

    #[test]
    fn a_point_near_a_prisms_rim_is_measured_exactly() {
        // The case parry3d's f32 GJK got 2% wrong: 3 cm outside the rim, 6 cm above.
        let hull = prism(32, 0.2, 0.375, Vector3::zeros());
        let q = Vector3::new(
            -0.17760115579440683,
            -0.14664409709838533,
            0.43765413401125763,
        );
        let b = distance(&Hull(vec![Point3::from(q)]), &hull);
        let want = point_prism(&q, 32, 0.2, 0.375);
        assert!(
            (b.upper - want).abs() < 1e-9 && b.lower <= want + 1e-12,
            "{b:?} vs {want}"
        );
    }

    #[test]
    fn random_points_and_prisms_against_the_geometry() {
        let mut rng = Lcg(21);
        let hull = prism(32, 0.2, 0.375, Vector3::zeros());
        for _ in 0..2000 {
            let q = Vector3::new(
                rng.range(-0.6, 0.6),
                rng.range(-0.6, 0.6),
                rng.range(-0.9, 0.9),
            );
            let want = point_prism(&q, 32, 0.2, 0.375);
            let b = distance(&Hull(vec![Point3::from(q)]), &hull);
            assert!(
                b.lower <= want + 1e-9 && b.upper >= want - 1e-9,
                "{q:?}: {b:?} {want}"
            );
            assert!(b.upper - b.lower < 1e-8, "{b:?}");
        }
    }

    #[test]
    fn two_prisms_apart_overlapping_and_touching() {
        let a = prism(32, 0.1, 0.1, Vector3::zeros());
        // Side by side along x: the rims' vertices at angle 0 face each other.
        let b = prism(32, 0.1, 0.1, Vector3::new(0.3, 0.0, 0.0));
        let d = distance(&a, &b);
        assert!(
            (d.upper - 0.1).abs() < 1e-9 && (d.lower - 0.1).abs() < 1e-9,
            "{d:?}"
        );
        let c = prism(32, 0.1, 0.1, Vector3::new(0.15, 0.05, 0.05));
        assert_eq!(distance(&a, &c).lower, 0.0);
        let stacked = prism(32, 0.1, 0.1, Vector3::new(0.0, 0.0, 0.2));
        assert!(distance(&a, &stacked).upper < 1e-9);
    }
}
