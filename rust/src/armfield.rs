//! How far points lie from the arms: each point's signed distance to each arm's surface
//! at given joint angles, the surface being the capsules that hold the arm's solids
//! ([`Arm::world_capsules`]: exact for the capsule links, the tight capsule about the
//! base's and the gripper's hulls).
//!
//! This is what a point-cloud segmenter that knows the arms reads (the robot self filter
//! of real cells: the arm's own geometry from its joint angles): a camera point on an arm
//! lies on (or, through a renderer's coarser polygons, just inside) one of its capsules,
//! a person beside the arm lies outside all of them. The distances are in double
//! precision, in closed form, for one cloud or a batch of clouds at once (on rayon's
//! threads).

use crate::cell::{Arm, Capsule};
use crate::collide::point_segment_sq;
use crate::error::{check_coordinates, check_finite, check_rows, GeometryError, Result};
use nalgebra::Point3;
use rayon::prelude::*;

/// Points per task on rayon's threads: below this a hand-off costs more than it saves.
const CHUNK: usize = 4096;

/// The arms of a cell, each with the capsules that hold its solids.
#[derive(Debug, Clone)]
pub struct ArmField {
    arms: Vec<Arm>,
}

impl ArmField {
    /// A field of `arms` (at least one, as many joint angles each).
    pub fn new(arms: Vec<Arm>) -> Result<Self> {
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
        Ok(Self { arms })
    }

    /// A, the number of arms.
    pub fn arms(&self) -> usize {
        self.arms.len()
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

    /// Signed distances (N x A, point by point) from `points` (N rows `[x, y, z]`, world)
    /// to each arm's surface at joint angles `q` (A x D): the least over the arm's
    /// capsules of the distance to the capsule's surface, negative inside.
    pub fn distances(&self, q: &[f64], points: &[f64]) -> Result<Vec<f64>> {
        self.distances_batch(q, points, 1)
    }

    /// [`ArmField::distances`] for `clouds` clouds at once: `q` holds `clouds` blocks of
    /// A x D angles, `points` `clouds` blocks of N rows; out: `clouds` blocks of N x A.
    pub fn distances_batch(&self, q: &[f64], points: &[f64], clouds: usize) -> Result<Vec<f64>> {
        let (a, d) = (self.arms(), self.dof());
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
        let n = rows / clouds;
        let caps = q
            .chunks_exact(a * d)
            .map(|qc| self.capsules(qc))
            .collect::<Result<Vec<_>>>()?;
        let mut out = vec![0.0; rows * a];
        let fill = |(chunk, out): (&[f64], &mut [f64]), first: usize| {
            for (i, (p, o)) in chunk
                .chunks_exact(3)
                .zip(out.chunks_exact_mut(a))
                .enumerate()
            {
                let cloud = &caps[(first + i) / n.max(1)];
                let x = Point3::new(p[0], p[1], p[2]);
                for (arm, o) in cloud.iter().zip(o.iter_mut()) {
                    *o = surface_distance(&x, arm);
                }
            }
        };
        if rows < 2 * CHUNK {
            fill((points, &mut out), 0);
        } else {
            points
                .par_chunks(3 * CHUNK)
                .zip(out.par_chunks_mut(a * CHUNK))
                .enumerate()
                .for_each(|(k, pair)| fill(pair, k * CHUNK));
        }
        Ok(out)
    }
}

/// The signed distance from `x` to the union of `capsules` (their surfaces' nearest, less
/// than 0 inside).
fn surface_distance(x: &Point3<f64>, capsules: &[Capsule]) -> f64 {
    capsules
        .iter()
        .map(|(a, b, r)| point_segment_sq(x, a, b).sqrt() - r)
        .fold(f64::INFINITY, f64::min)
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
        let field = ArmField::new(vec![arm(0.0), arm(3.0)]).unwrap();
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
        let field = ArmField::new(vec![arm(0.0), arm(1.5)]).unwrap();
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
    fn bad_input_is_refused_by_name() {
        assert!(ArmField::new(vec![]).is_err());
        let field = ArmField::new(vec![arm(0.0)]).unwrap();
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
