//! How far points lie from the cell's known bodies: each point's signed distance to each
//! arm's surface at given joint angles, the surface being the capsules that hold the arm's
//! solids ([`Arm::world_capsules`]: exact for the capsule links, the tight capsule about
//! the base's and the gripper's hulls), and to each group of solids fixed in the cell (the
//! table, the boxes, the stands: boxes exactly, other solids by their holding capsule).
//!
//! This is what a point-cloud segmenter that knows the cell reads (the robot self filter
//! of real cells: the arm's own geometry from its joint angles; the fixtures from the
//! cell's layout): a camera point on an arm or a fixture lies on (or, through a renderer's
//! coarser polygons, just inside) its surface, a person beside it outside. The distances
//! are in double precision, in closed form, for one cloud or a batch of clouds at once (on
//! rayon's threads).

use crate::cell::{Arm, Capsule};
use crate::collide::{point_segment_sq, Solid};
use crate::error::{check_coordinates, check_finite, check_rows, GeometryError, Result};
use nalgebra::{Isometry3, Point3, Vector3};
use rayon::prelude::*;

/// Points per task on rayon's threads: below this a hand-off costs more than it saves.
const CHUNK: usize = 4096;

/// A solid fixed in the cell, as the field measures it.
#[derive(Debug, Clone)]
enum Fixed {
    /// A box: the world-to-box transform, its core's half extents and its margin.
    Cuboid {
        inverse: Isometry3<f64>,
        half: [f64; 3],
        margin: f64,
    },
    /// Any other solid, by the capsule that holds it, in the world.
    Capsule(Capsule),
}

impl Fixed {
    fn new(pose: &Isometry3<f64>, solid: &Solid) -> Self {
        match solid {
            Solid::Cuboid { half, margin } => Fixed::Cuboid {
                inverse: pose.inverse(),
                half: *half,
                margin: *margin,
            },
            other => {
                let (a, b, r) = other.enclosing_capsule();
                Fixed::Capsule((pose * a, pose * b, r))
            }
        }
    }

    /// The signed distance from `x` to the solid's surface, less than 0 inside.
    fn distance(&self, x: &Point3<f64>) -> f64 {
        match self {
            Fixed::Cuboid {
                inverse,
                half,
                margin,
            } => {
                let p = inverse * x;
                let q = Vector3::new(
                    p.x.abs() - half[0],
                    p.y.abs() - half[1],
                    p.z.abs() - half[2],
                );
                let outside = q.sup(&Vector3::zeros()).norm();
                let inside = q.max().min(0.0);
                outside + inside - margin
            }
            Fixed::Capsule((a, b, r)) => point_segment_sq(x, a, b).sqrt() - r,
        }
    }
}

/// The arms of a cell, each with the capsules that hold its solids, and groups of solids
/// fixed in the cell.
#[derive(Debug, Clone)]
pub struct CellField {
    arms: Vec<Arm>,
    /// Per group, its solids.
    groups: Vec<Vec<Fixed>>,
}

impl CellField {
    /// A field of `arms` (at least one, as many joint angles each) and `fixtures`: each a
    /// group index, the solid's pose in the world and the solid; the groups numbered
    /// `0..G` without gaps.
    pub fn new(arms: Vec<Arm>, fixtures: Vec<(usize, Isometry3<f64>, Solid)>) -> Result<Self> {
        let Some(first) = arms.first() else {
            return Err(GeometryError::range("arms", "must hold at least one arm"));
        };
        let dof = first.chain.dof();
        if let Some(i) = arms.iter().position(|a| a.chain.dof() != dof) {
            return Err(GeometryError::range(
                "arms",
                format!(
                    "must have as many joint angles each: arm 0 has {dof}, arm {i} {}",
                    arms[i].chain.dof()
                ),
            ));
        }
        // Without gaps, every group is below the number of solids.
        if let Some(i) = fixtures.iter().position(|(g, ..)| *g >= fixtures.len()) {
            return Err(GeometryError::range(
                "fixtures",
                format!(
                    "must number their groups 0..G without gaps: fixtures[{i}] has group {} of {} solids",
                    fixtures[i].0,
                    fixtures.len()
                ),
            ));
        }
        let count = fixtures.iter().map(|(g, ..)| g + 1).max().unwrap_or(0);
        let mut groups: Vec<Vec<Fixed>> = vec![Vec::new(); count];
        for (g, pose, solid) in &fixtures {
            groups[*g].push(Fixed::new(pose, solid));
        }
        if let Some(g) = groups.iter().position(Vec::is_empty) {
            return Err(GeometryError::range(
                "fixtures",
                format!("must number their groups 0..{count} without gaps: group {g} has no solid"),
            ));
        }
        Ok(Self { arms, groups })
    }

    /// A, the number of arms.
    pub fn arms(&self) -> usize {
        self.arms.len()
    }

    /// G, the number of groups of fixed solids.
    pub fn groups(&self) -> usize {
        self.groups.len()
    }

    /// Distances per point: A + G (the arms, then the groups).
    pub fn channels(&self) -> usize {
        self.arms() + self.groups()
    }

    /// D, joint angles per arm.
    pub fn dof(&self) -> usize {
        self.arms[0].chain.dof()
    }

    /// Every arm's holding capsules in the world at joint angles `q` (A x D values, arm
    /// by arm). Angles outside the limits are measured all the same: a distance is
    /// defined in every pose, and stored angles (float32) may round past a limit.
    pub fn capsules(&self, q: &[f64]) -> Result<Vec<Vec<Capsule>>> {
        let d = self.dof();
        if q.len() != self.arms() * d {
            return Err(GeometryError::shape(
                "q",
                format!("({}, {d})", self.arms()),
                &[q.len()],
            ));
        }
        check_finite("q", q)?;
        Ok(self
            .arms
            .iter()
            .zip(q.chunks_exact(d))
            .map(|(arm, qa)| arm.world_capsules(&arm.frames(qa)))
            .collect())
    }

    /// Signed distances (N x C, point by point, C = [`CellField::channels`]) from
    /// `points` (N rows `[x, y, z]`, world) to each arm's surface at joint angles `q`
    /// (A x D), then to each group of fixed solids: the least over the arm's capsules
    /// (the group's solids) of the distance to the surface, negative inside.
    pub fn distances(&self, q: &[f64], points: &[f64]) -> Result<Vec<f64>> {
        self.distances_batch(q, points, 1)
    }

    /// [`CellField::distances`] for `clouds` clouds at once: `q` holds `clouds` blocks of
    /// A x D angles, `points` `clouds` blocks of N rows; out: `clouds` blocks of N x C.
    pub fn distances_batch(&self, q: &[f64], points: &[f64], clouds: usize) -> Result<Vec<f64>> {
        let (a, d, c) = (self.arms(), self.dof(), self.channels());
        if clouds == 0 || q.len() != clouds * a * d {
            return Err(GeometryError::shape(
                "q",
                format!("({clouds}, {a}, {d})"),
                &[q.len()],
            ));
        }
        let rows = check_rows("points", points, 3)?;
        if !rows.is_multiple_of(clouds) {
            return Err(GeometryError::range(
                "points",
                format!("must hold {clouds} clouds of as many points, got {rows} rows"),
            ));
        }
        check_coordinates("points", points)?;
        // Checked whole, so an error gives the angle's place in all of `q`.
        check_finite("q", q)?;
        let n = rows / clouds;
        let caps = q
            .chunks_exact(a * d)
            .map(|qc| self.capsules(qc))
            .collect::<Result<Vec<_>>>()?;
        let mut out = vec![0.0; rows * c];
        let fill = |(chunk, out): (&[f64], &mut [f64]), first: usize| {
            for (i, (p, o)) in chunk
                .chunks_exact(3)
                .zip(out.chunks_exact_mut(c))
                .enumerate()
            {
                let cloud = &caps[(first + i) / n.max(1)];
                let x = Point3::new(p[0], p[1], p[2]);
                let (arms, fixed) = o.split_at_mut(a);
                for (arm, o) in cloud.iter().zip(arms.iter_mut()) {
                    *o = arm
                        .iter()
                        .map(|(s, e, r)| point_segment_sq(&x, s, e).sqrt() - r)
                        .fold(f64::INFINITY, f64::min);
                }
                for (group, o) in self.groups.iter().zip(fixed.iter_mut()) {
                    *o = group
                        .iter()
                        .map(|f| f.distance(&x))
                        .fold(f64::INFINITY, f64::min);
                }
            }
        };
        if rows < 2 * CHUNK {
            fill((points, &mut out), 0);
        } else {
            points
                .par_chunks(3 * CHUNK)
                .zip(out.par_chunks_mut(c * CHUNK))
                .enumerate()
                .for_each(|(k, pair)| fill(pair, k * CHUNK));
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cell::Part;
    use crate::collide::Solid;
    use crate::kinematics::{unit_axis, Chain, Joint};
    use crate::testing::Lcg;
    use nalgebra::{Isometry3, Vector3};

    /// An arm at `x`: a yaw joint at height 1 on a ball base of radius 0.1, then a pitch
    /// joint with a 1 m capsule link of radius 0.05 along its local z.
    fn arm(x: f64) -> Arm {
        let chain = Chain::new(
            Isometry3::translation(x, 0.0, 0.0),
            vec![
                Joint {
                    parent: None,
                    origin: Isometry3::translation(0.0, 0.0, 1.0),
                    axis: Some(unit_axis([0.0, 0.0, 1.0]).unwrap()),
                },
                Joint {
                    parent: Some(0),
                    origin: Isometry3::identity(),
                    axis: Some(unit_axis([0.0, 1.0, 0.0]).unwrap()),
                },
            ],
            vec![0, 1],
            vec![-3.0, -3.0],
            vec![3.0, 3.0],
        )
        .unwrap();
        let parts = vec![
            Part {
                link: None,
                local: Isometry3::translation(0.0, 0.0, 0.5),
                solid: Solid::ball(0.1).unwrap(),
            },
            Part {
                link: Some(1),
                local: Isometry3::translation(0.0, 0.0, 0.5),
                solid: Solid::capsule(0.05, 0.5).unwrap(),
            },
        ];
        Arm::new(chain, parts).unwrap()
    }

    #[test]
    fn hand_worked_distances_of_a_link_standing_up_and_lying_down() {
        let field = CellField::new(vec![arm(0.0), arm(3.0)], vec![]).unwrap();
        // Arm 0 upright: its link from (0, 0, 1) to (0, 0, 2); arm 1 pitched 90 degrees
        // about y: its link from (3, 0, 1) to (4, 0, 1).
        let q = [0.0, 0.0, 0.0, std::f64::consts::FRAC_PI_2];
        let points = [
            0.3, 0.0, 1.5, // 0.3 from arm 0's axis: 0.25 off its surface
            0.0, 0.0, 2.05, // on arm 0's end cap
            0.0, 0.0, 0.5, // the centre of arm 0's base ball: 0.1 inside
            3.5, 0.0, 1.2, // 0.2 above arm 1's lying link
        ];
        let d = field.distances(&q, &points).unwrap();
        // Point by point, arm 0 then arm 1; the far arm's nearest is its link's end at
        // (3, 0, 1) or its ball at (3, 0, 0.5).
        let expect = [
            0.25,
            (2.7f64.powi(2) + 0.5f64.powi(2)).sqrt() - 0.05,
            0.0,
            (9.0 + 1.05f64.powi(2)).sqrt() - 0.05,
            -0.1,
            2.9,
            3.45,
            0.15,
        ];
        for (i, (got, want)) in d.iter().zip(expect).enumerate() {
            assert!(
                (got - want).abs() < 1e-12,
                "entry {i}: {got} against {want}"
            );
        }
    }

    #[test]
    fn a_batch_equals_its_clouds_one_by_one_and_brute_force() {
        let field = CellField::new(vec![arm(0.0), arm(1.5)], vec![]).unwrap();
        let mut rng = Lcg(7);
        let (clouds, n) = (3, 3 * CHUNK + 17);
        let q: Vec<f64> = (0..clouds * 4).map(|_| rng.range(-3.0, 3.0)).collect();
        let points = rng.cloud(clouds * n, -2.0, 3.0);
        let batch = field.distances_batch(&q, &points, clouds).unwrap();
        for c in 0..clouds {
            let qc = &q[4 * c..4 * c + 4];
            let pc = &points[3 * n * c..3 * n * (c + 1)];
            let one = field.distances(qc, pc).unwrap();
            assert_eq!(&batch[2 * n * c..2 * n * (c + 1)], &one[..]);
            let caps = field.capsules(qc).unwrap();
            for (i, p) in pc.chunks_exact(3).enumerate().step_by(97) {
                let x = Vector3::new(p[0], p[1], p[2]);
                for (a, arm) in caps.iter().enumerate() {
                    // Brute force: the capsule's axis sampled densely.
                    let brute = arm
                        .iter()
                        .map(|(s, e, r)| {
                            (0..=20_000)
                                .map(|k| {
                                    let t = k as f64 / 20_000.0;
                                    (x - (s.coords + (e.coords - s.coords) * t)).norm()
                                })
                                .fold(f64::INFINITY, f64::min)
                                - r
                        })
                        .fold(f64::INFINITY, f64::min);
                    assert!(
                        (one[2 * i + a] - brute).abs() < 1e-4,
                        "{} {brute}",
                        one[2 * i + a]
                    );
                }
            }
        }
    }

    #[test]
    fn hand_worked_distances_to_fixed_boxes_and_a_ball_in_groups() {
        // Group 0: a 2 x 1 x 0.2 box with a 0.01 margin (its faces where its extents
        // say), centred at (0, 0, 1) and turned 90 degrees about z; group 1: a ball of
        // radius 0.5 at (5, 0, 0) and a box at (-5, 0, 0).
        let turned = Isometry3::new(
            Vector3::new(0.0, 0.0, 1.0),
            Vector3::z() * std::f64::consts::FRAC_PI_2,
        );
        let fixtures = vec![
            (0, turned, Solid::cuboid([1.0, 0.5, 0.1], 0.01).unwrap()),
            (
                1,
                Isometry3::translation(5.0, 0.0, 0.0),
                Solid::ball(0.5).unwrap(),
            ),
            (
                1,
                Isometry3::translation(-5.0, 0.0, 0.0),
                Solid::cuboid([0.1; 3], 0.0).unwrap(),
            ),
        ];
        let field = CellField::new(vec![arm(10.0)], fixtures).unwrap();
        assert_eq!((field.arms(), field.groups(), field.channels()), (1, 2, 3));
        let points = [
            0.0, 0.0, 1.5, // 0.4 above the top face
            0.0, 0.9, 1.0, // turned: 0.1 inside the face at y = 1
            0.8, 1.3, 1.0, // beyond the vertical edge, rounded by the margin
            0.0, 0.0, 1.0, // the centre: 0.1 inside the nearest faces (z)
            5.0, 0.0, 1.0, // 0.5 above the ball
        ];
        let d = field.distances(&[0.0, 0.0], &points).unwrap();
        // The edge: 0.31 by 0.31 from the core's edge, less the margin.
        let box_d = [0.4, -0.1, 0.31 * 2f64.sqrt() - 0.01, -0.1];
        for (i, want) in box_d.iter().enumerate() {
            assert!(
                (d[3 * i + 1] - want).abs() < 1e-12,
                "point {i}: {}",
                d[3 * i + 1]
            );
        }
        assert!((d[3 * 4 + 2] - 0.5).abs() < 1e-12, "{}", d[3 * 4 + 2]);
        // The far group's nearest for the centre: the ball (the box at x = -5 lies
        // sqrt(4.9^2 + 0.9^2) away).
        assert!(
            (d[3 * 3 + 2] - (26f64.sqrt() - 0.5)).abs() < 1e-12,
            "{}",
            d[3 * 3 + 2]
        );
        // Groups must be numbered without gaps.
        let ball = || Solid::ball(0.1).unwrap();
        let gap = vec![
            (0, Isometry3::identity(), ball()),
            (2, Isometry3::identity(), ball()),
            (2, Isometry3::identity(), ball()),
        ];
        let err = CellField::new(vec![arm(0.0)], gap).unwrap_err().to_string();
        assert!(err.contains("fixtures") && err.contains("group 1"), "{err}");
        // A group number far past the solids is refused before anything is allocated.
        let far = vec![(usize::MAX, Isometry3::identity(), ball())];
        let err = CellField::new(vec![arm(0.0)], far).unwrap_err().to_string();
        assert!(err.contains("fixtures[0]"), "{err}");
    }

    #[test]
    fn bad_input_is_refused_by_name() {
        assert!(CellField::new(vec![], vec![]).is_err());
        let field = CellField::new(vec![arm(0.0)], vec![]).unwrap();
        let err = field.distances(&[0.0], &[0.0; 3]).unwrap_err().to_string();
        assert!(err.contains('q'), "{err}");
        let err = field
            .distances(&[f64::NAN, 0.0], &[0.0; 3])
            .unwrap_err()
            .to_string();
        assert!(err.contains('q'), "{err}");
        let err = field
            .distances(&[0.0, 0.0], &[0.0, f64::INFINITY, 0.0])
            .unwrap_err()
            .to_string();
        assert!(err.contains("points"), "{err}");
        let err = field
            .distances_batch(&[0.0; 4], &[0.0; 9], 2)
            .unwrap_err()
            .to_string();
        assert!(err.contains("points"), "{err}");
        // Angles beyond the limits are measured (a distance is defined in every pose).
        assert!(field.distances(&[10.0, 0.0], &[0.0; 3]).is_ok());
    }
}
