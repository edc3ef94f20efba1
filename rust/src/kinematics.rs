//! Forward kinematics of a fixed-base arm, built from its URDF's joints.
//!
//! The chain is a tree in PyBullet's link order: link `j` is the child of joint `j`, and
//! its parent is an earlier link or the base. A joint is its URDF `<origin>` (the joint
//! frame in the parent link's frame) and, for a revolute joint, its `<axis>` in the joint
//! frame; the child link's frame is the joint frame turned by the joint angle about the
//! axis. Nothing here knows the UR10: the binding builds the chain from the URDF the
//! simulation loaded.

use crate::error::{check_finite, GeometryError, Result};
use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};

/// One joint of a chain.
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    /// The link the joint hangs from; `None` for the base.
    pub parent: Option<usize>,
    /// The joint frame in the parent link's frame.
    pub origin: Isometry3<f64>,
    /// The rotation axis in the joint frame (a unit vector), or `None` for a fixed joint.
    pub axis: Option<Unit<Vector3<f64>>>,
}

/// A fixed-base chain of revolute and fixed joints with position limits.
#[derive(Debug, Clone, PartialEq)]
pub struct Chain {
    /// The base link's frame in the world.
    pub base: Isometry3<f64>,
    joints: Vec<Joint>,
    /// For each joint angle `q[i]`, the index of its joint.
    actuated: Vec<usize>,
    lower: Vec<f64>,
    upper: Vec<f64>,
}

impl Chain {
    /// A chain; `actuated[i]` is the joint that `q[i]` turns (a revolute one), with
    /// position limits `lower[i] <= upper[i]`.
    pub fn new(
        base: Isometry3<f64>,
        joints: Vec<Joint>,
        actuated: Vec<usize>,
        lower: Vec<f64>,
        upper: Vec<f64>,
    ) -> Result<Self> {
        for (j, joint) in joints.iter().enumerate() {
            if let Some(p) = joint.parent {
                if p >= j {
                    return Err(GeometryError::range(
                        "parents",
                        format!("must name an earlier link, got {p} for link {j}"),
                    ));
                }
            }
        }
        if lower.len() != actuated.len() || upper.len() != actuated.len() {
            return Err(GeometryError::range(
                "limits",
                format!(
                    "must hold one (lower, upper) pair per actuated joint ({}), got {} and {}",
                    actuated.len(),
                    lower.len(),
                    upper.len()
                ),
            ));
        }
        check_finite("lower", &lower)?;
        check_finite("upper", &upper)?;
        for (i, &j) in actuated.iter().enumerate() {
            if j >= joints.len() || joints[j].axis.is_none() {
                return Err(GeometryError::range(
                    "actuated",
                    format!("must name revolute joints, got joint {j} for angle {i}"),
                ));
            }
            if lower[i] > upper[i] {
                return Err(GeometryError::range(
                    "limits",
                    format!(
                        "must satisfy lower <= upper, got {} > {} for angle {i}",
                        lower[i], upper[i]
                    ),
                ));
            }
        }
        let mut seen = actuated.clone();
        seen.sort_unstable();
        seen.dedup();
        if seen.len() != actuated.len() {
            return Err(GeometryError::range(
                "actuated",
                "must name each joint at most once",
            ));
        }
        Ok(Self {
            base,
            joints,
            actuated,
            lower,
            upper,
        })
    }

    /// The number of joint angles.
    pub fn dof(&self) -> usize {
        self.actuated.len()
    }

    /// The number of links (one per joint).
    pub fn links(&self) -> usize {
        self.joints.len()
    }

    pub fn joints(&self) -> &[Joint] {
        &self.joints
    }

    /// The joint that angle `i` turns.
    pub fn actuated(&self, i: usize) -> usize {
        self.actuated[i]
    }

    pub fn lower(&self) -> &[f64] {
        &self.lower
    }

    pub fn upper(&self) -> &[f64] {
        &self.upper
    }

    /// Fails unless `q` holds [`Chain::dof`] finite angles within the limits.
    pub fn check_angles(&self, arg: &'static str, q: &[f64]) -> Result<()> {
        if q.len() != self.dof() {
            return Err(GeometryError::shape(
                arg,
                format!("({},)", self.dof()),
                &[q.len()],
            ));
        }
        check_finite(arg, q)?;
        for (i, &v) in q.iter().enumerate() {
            // The limits' own rounding: a pose read back from PyBullet may sit a hair out.
            if v < self.lower[i] - 1e-9 || v > self.upper[i] + 1e-9 {
                return Err(GeometryError::range(
                    arg,
                    format!(
                        "must lie within the joint limits, got {v} for angle {i} (limits {} .. {})",
                        self.lower[i], self.upper[i]
                    ),
                ));
            }
        }
        Ok(())
    }

    /// Each link's frame in the world at joint angles `q` (checked by the caller), written
    /// into `out` (resized to [`Chain::links`]).
    pub fn link_frames(&self, q: &[f64], out: &mut Vec<Isometry3<f64>>) {
        out.clear();
        let mut angle = vec![0.0; self.joints.len()];
        for (i, &j) in self.actuated.iter().enumerate() {
            angle[j] = q[i];
        }
        for (j, joint) in self.joints.iter().enumerate() {
            let parent = match joint.parent {
                Some(p) => out[p],
                None => self.base,
            };
            let frame = parent * joint.origin;
            out.push(match joint.axis {
                Some(axis) => frame * UnitQuaternion::from_axis_angle(&axis, angle[j]),
                None => frame,
            });
        }
    }

    /// The world position of each joint's origin and its world axis (zero for a fixed
    /// joint), from the link frames `frames` of some pose.
    pub fn joint_axes(&self, frames: &[Isometry3<f64>]) -> Vec<(Vector3<f64>, Vector3<f64>)> {
        self.joints
            .iter()
            .enumerate()
            .map(|(j, joint)| {
                let origin = frames[j].translation.vector;
                let axis = joint
                    .axis
                    .map(|a| frames[j].rotation * a.into_inner())
                    .unwrap_or_else(Vector3::zeros);
                (origin, axis)
            })
            .collect()
    }

    /// Whether link `link` moves with joint `joint` (is the joint's child or hangs from it).
    pub fn moves_with(&self, link: usize, joint: usize) -> bool {
        let mut at = Some(link);
        while let Some(l) = at {
            if l == joint {
                return true;
            }
            at = self.joints[l].parent;
        }
        false
    }
}

/// A rigid transform from a URDF `<origin xyz rpy>`: roll about x, then pitch about y,
/// then yaw about z, all in the fixed frame.
pub fn origin_from_xyz_rpy(xyz: [f64; 3], rpy: [f64; 3]) -> Result<Isometry3<f64>> {
    check_finite("xyz", &xyz)?;
    check_finite("rpy", &rpy)?;
    Ok(Isometry3::from_parts(
        Translation3::new(xyz[0], xyz[1], xyz[2]),
        UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]),
    ))
}

/// A unit joint axis; fails on a zero or non-finite vector.
pub fn unit_axis(axis: [f64; 3]) -> Result<Unit<Vector3<f64>>> {
    check_finite("axes", &axis)?;
    Unit::try_new(Vector3::from(axis), 1e-12).ok_or_else(|| {
        GeometryError::range(
            "axes",
            format!("must be non-zero for a revolute joint, got {axis:?}"),
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::Lcg;
    use std::f64::consts::FRAC_PI_2;

    /// A planar two-link arm: joint 0 about z at the base, link lengths 1 and 0.5 along x,
    /// joint 1 about z, then a fixed tool 0.25 further.
    fn planar() -> Chain {
        let z = unit_axis([0.0, 0.0, 1.0]).unwrap();
        let at = |x: f64| origin_from_xyz_rpy([x, 0.0, 0.0], [0.0; 3]).unwrap();
        Chain::new(
            Isometry3::identity(),
            vec![
                Joint {
                    parent: None,
                    origin: Isometry3::identity(),
                    axis: Some(z),
                },
                Joint {
                    parent: Some(0),
                    origin: at(1.0),
                    axis: Some(z),
                },
                Joint {
                    parent: Some(1),
                    origin: at(0.5),
                    axis: None,
                },
            ],
            vec![0, 1],
            vec![-3.0, -3.0],
            vec![3.0, 3.0],
        )
        .unwrap()
    }

    #[test]
    fn a_planar_arm_by_hand() {
        let chain = planar();
        let mut frames = Vec::new();
        let mut rng = Lcg(3);
        for _ in 0..50 {
            let (a, b) = (rng.range(-3.0, 3.0), rng.range(-3.0, 3.0));
            chain.link_frames(&[a, b], &mut frames);
            let elbow = Vector3::new(a.cos(), a.sin(), 0.0);
            let tool = elbow + 0.5 * Vector3::new((a + b).cos(), (a + b).sin(), 0.0);
            assert!((frames[1].translation.vector - elbow).norm() < 1e-12);
            assert!((frames[2].translation.vector - tool).norm() < 1e-12);
            let (_, _, yaw) = frames[2].rotation.euler_angles();
            let want = (a + b + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI)
                - std::f64::consts::PI;
            assert!((yaw - want).abs() < 1e-9);
        }
    }

    #[test]
    fn the_base_pose_moves_every_link() {
        let mut chain = planar();
        chain.base = origin_from_xyz_rpy([1.0, 2.0, 3.0], [0.0, 0.0, FRAC_PI_2]).unwrap();
        let mut frames = Vec::new();
        chain.link_frames(&[0.0, 0.0], &mut frames);
        // The arm lies along the base's x, which is the world's y.
        let tool = frames[2].translation.vector;
        assert!((tool - Vector3::new(1.0, 3.5, 3.0)).norm() < 1e-12);
        let axes = chain.joint_axes(&frames);
        assert!((axes[1].1 - Vector3::z()).norm() < 1e-12);
        assert_eq!(axes[2].1, Vector3::zeros());
        assert!(chain.moves_with(2, 0) && chain.moves_with(2, 1) && !chain.moves_with(0, 1));
    }

    #[test]
    fn urdf_origins_turn_roll_pitch_yaw_in_fixed_axes() {
        // rpy (0, pi/2, 0) takes x to -z; (pi/2, 0, 0) takes y to z.
        let pitch = origin_from_xyz_rpy([0.0; 3], [0.0, FRAC_PI_2, 0.0]).unwrap();
        assert!((pitch * Vector3::x() + Vector3::z()).norm() < 1e-12);
        let roll = origin_from_xyz_rpy([0.0; 3], [FRAC_PI_2, 0.0, 0.0]).unwrap();
        assert!((roll * Vector3::y() - Vector3::z()).norm() < 1e-12);
        let both = origin_from_xyz_rpy([0.0; 3], [FRAC_PI_2, FRAC_PI_2, 0.0]).unwrap();
        // Fixed axes: roll first, then pitch. y -> z (roll) -> x (pitch).
        assert!((both * Vector3::y() - Vector3::x()).norm() < 1e-12);
    }

    #[test]
    fn bad_chains_and_angles_are_named() {
        let z = Some(unit_axis([0.0, 0.0, 1.0]).unwrap());
        let joint = |parent| Joint {
            parent,
            origin: Isometry3::identity(),
            axis: z,
        };
        let new = |joints, actuated, lo: Vec<f64>, hi| {
            Chain::new(Isometry3::identity(), joints, actuated, lo, hi)
        };
        let e = new(vec![joint(Some(0))], vec![0], vec![0.0], vec![1.0]).unwrap_err();
        assert!(e.to_string().starts_with("parents"), "{e}");
        let e = new(vec![joint(None)], vec![1], vec![0.0], vec![1.0]).unwrap_err();
        assert!(e.to_string().starts_with("actuated"), "{e}");
        let e = new(vec![joint(None)], vec![0], vec![2.0], vec![1.0]).unwrap_err();
        assert!(e.to_string().starts_with("limits"), "{e}");
        let e = new(
            vec![joint(None), joint(Some(0))],
            vec![0, 0],
            vec![0.0; 2],
            vec![1.0; 2],
        )
        .unwrap_err();
        assert!(e.to_string().contains("at most once"), "{e}");
        assert!(unit_axis([0.0; 3]).is_err());
        let chain = planar();
        assert!(chain.check_angles("q", &[0.0, 0.0]).is_ok());
        let e = chain.check_angles("q", &[0.0]).unwrap_err();
        assert_eq!(e.to_string(), "q must have shape (2,), got (1,)");
        let e = chain.check_angles("q", &[0.0, 3.5]).unwrap_err();
        assert!(e.to_string().contains("joint limits"), "{e}");
        assert!(chain.check_angles("q", &[f64::NAN, 0.0]).is_err());
    }
}
