//! The paper's piecewise reward (Eq. 1).
//!
//! ```text
//! R = 2                           if d_goal <= l2
//! R = 2 * D_min - l1 - d_goal / 2 if some joint distance d_i < safety_radius
//! R = -d_goal / 2                 otherwise
//! D_min = sum_i w_i * d_i
//! ```
//! The goal case wins over the other two. A joint distance of `+inf` means "no obstacle".

use crate::error::{GeometryError, Result};
use rayon::prelude::*;

/// Batches below this size are computed on the calling thread.
const PAR_MIN_BATCH: usize = 16_384;

/// Which branch of Eq. 1 produced a reward.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum RewardCase {
    /// The tool is within `l2` of its goal.
    Goal = 0,
    /// An obstacle lies strictly inside some joint's safety sphere.
    Unsafe = 1,
    /// Neither: the distance term alone.
    Free = 2,
}

/// The parameters of Eq. 1.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RewardParams {
    /// Weights `w_i` of the 4 joint distances in `D_min`.
    pub weights: [f64; 4],
    /// Radius of the safety sphere around each joint, metres.
    pub safety_radius: f64,
    /// Penalty `l1` paid while an obstacle is inside a sphere.
    pub l1: f64,
    /// Goal tolerance `l2`, metres.
    pub l2: f64,
}

impl Default for RewardParams {
    /// The paper's and the original code's values: weights 0.25, radius 0.40 m, l1 = 5,
    /// l2 = 0.15 m.
    fn default() -> Self {
        RewardParams {
            weights: [0.25; 4],
            safety_radius: 0.40,
            l1: 5.0,
            l2: 0.15,
        }
    }
}

impl RewardParams {
    /// Fails on a parameter that would make Eq. 1 meaningless.
    pub fn validate(&self) -> Result<()> {
        check_weights(&self.weights)?;
        if !self.safety_radius.is_finite() || self.safety_radius <= 0.0 {
            return Err(GeometryError::range(
                "safety_radius",
                format!("must be finite and > 0, got {}", self.safety_radius),
            ));
        }
        if !self.l1.is_finite() {
            return Err(GeometryError::range(
                "l1",
                format!("must be finite, got {}", self.l1),
            ));
        }
        if !self.l2.is_finite() || self.l2 < 0.0 {
            return Err(GeometryError::range(
                "l2",
                format!("must be finite and >= 0, got {}", self.l2),
            ));
        }
        Ok(())
    }
}

fn check_inputs(d_goal: f64, joint_distances: &[f64; 4]) -> Result<()> {
    if !d_goal.is_finite() || d_goal < 0.0 {
        return Err(GeometryError::range(
            "d_goal",
            format!("must be finite and >= 0, got {d_goal}"),
        ));
    }
    if joint_distances.iter().any(|d| d.is_nan() || *d < 0.0) {
        return Err(GeometryError::range(
            "joint_distances",
            format!("must be >= 0 (or +inf for no obstacle), got {joint_distances:?}"),
        ));
    }
    // Any obstacle is at a finite distance from every joint: a mix of finite and inf values
    // cannot come from a scene and would make D_min infinite or NaN.
    let infinite = joint_distances.iter().filter(|d| d.is_infinite()).count();
    if infinite != 0 && infinite != 4 {
        return Err(GeometryError::range(
            "joint_distances",
            format!("must be all finite or all +inf (no obstacle), got {joint_distances:?}"),
        ));
    }
    Ok(())
}

/// Fails unless the `D_min` weights are finite and non-negative.
pub fn check_weights(weights: &[f64; 4]) -> Result<()> {
    if weights.iter().any(|w| !w.is_finite() || *w < 0.0) {
        return Err(GeometryError::range(
            "weights",
            format!("must be finite and >= 0, got {weights:?}"),
        ));
    }
    Ok(())
}

/// `D_min`, the weighted sum of the joint distances.
pub fn weighted_distance(weights: &[f64; 4], joint_distances: &[f64; 4]) -> f64 {
    weights
        .iter()
        .zip(joint_distances)
        .map(|(w, d)| w * d)
        .sum()
}

/// Eq. 1 on already validated inputs.
fn reward_unchecked(d_goal: f64, d: &[f64; 4], p: &RewardParams) -> (f64, RewardCase) {
    if d_goal <= p.l2 {
        (2.0, RewardCase::Goal)
    } else if d.iter().any(|&di| di < p.safety_radius) {
        (
            2.0 * weighted_distance(&p.weights, d) - p.l1 - d_goal / 2.0,
            RewardCase::Unsafe,
        )
    } else {
        (-d_goal / 2.0, RewardCase::Free)
    }
}

/// Eq. 1 for one step: the reward and the branch that produced it.
///
/// `joint_distances` are the distances of the 4 joints to their nearest obstacle point
/// (`+inf` where there is none).
pub fn piecewise_reward(
    d_goal: f64,
    joint_distances: &[f64; 4],
    params: &RewardParams,
) -> Result<(f64, RewardCase)> {
    params.validate()?;
    check_inputs(d_goal, joint_distances)?;
    Ok(reward_unchecked(d_goal, joint_distances, params))
}

/// Eq. 1 over a batch of environments: `d_goal` has B entries and `joint_distances` B rows
/// of 4. Validates everything before computing anything.
pub fn piecewise_reward_batch(
    d_goal: &[f64],
    joint_distances: &[[f64; 4]],
    params: &RewardParams,
) -> Result<(Vec<f64>, Vec<RewardCase>)> {
    params.validate()?;
    if d_goal.len() != joint_distances.len() {
        return Err(GeometryError::shape(
            "joint_distances",
            format!("({}, 4)", d_goal.len()),
            &[joint_distances.len(), 4],
        ));
    }
    for (g, d) in d_goal.iter().zip(joint_distances) {
        check_inputs(*g, d)?;
    }
    let one = |(g, d): (&f64, &[f64; 4])| reward_unchecked(*g, d, params);
    // A reward is a few flops: below this many, waking rayon's threads costs more than
    // the whole batch.
    Ok(if d_goal.len() < PAR_MIN_BATCH {
        d_goal.iter().zip(joint_distances).map(one).unzip()
    } else {
        d_goal
            .par_iter()
            .zip(joint_distances.par_iter())
            .map(one)
            .unzip()
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const P: RewardParams = RewardParams {
        weights: [0.25; 4],
        safety_radius: 0.4,
        l1: 5.0,
        l2: 0.15,
    };

    #[test]
    fn hand_worked_branches() {
        let far = [1.0; 4];
        // Free: -d/2.
        assert_eq!(
            piecewise_reward(1.0, &far, &P).unwrap(),
            (-0.5, RewardCase::Free)
        );
        // Unsafe: D_min = 0.25 * (0.2 + 1 + 1 + 1) = 0.8; 2 * 0.8 - 5 - 0.5 = -3.9.
        let (r, c) = piecewise_reward(1.0, &[0.2, 1.0, 1.0, 1.0], &P).unwrap();
        assert_eq!(c, RewardCase::Unsafe);
        assert!((r + 3.9).abs() < 1e-12);
        // Goal wins even with an obstacle inside a sphere.
        assert_eq!(
            piecewise_reward(0.1, &[0.0; 4], &P).unwrap(),
            (2.0, RewardCase::Goal)
        );
    }

    #[test]
    fn boundaries() {
        // d_goal == l2 is the goal; a joint exactly on the sphere is not inside it.
        assert_eq!(
            piecewise_reward(0.15, &[1.0; 4], &P).unwrap().1,
            RewardCase::Goal
        );
        assert_eq!(
            piecewise_reward(0.150001, &[0.4; 4], &P).unwrap().1,
            RewardCase::Free
        );
        assert_eq!(
            piecewise_reward(0.2, &[0.4, 0.4, 0.4, 0.399_999], &P)
                .unwrap()
                .1,
            RewardCase::Unsafe
        );
        let none = [f64::INFINITY; 4];
        assert_eq!(
            piecewise_reward(2.0, &none, &P).unwrap(),
            (-1.0, RewardCase::Free)
        );
    }

    #[test]
    fn bad_inputs_are_named() {
        let e = piecewise_reward(f64::NAN, &[1.0; 4], &P).unwrap_err();
        assert!(e.to_string().starts_with("d_goal"));
        let e = piecewise_reward(1.0, &[1.0, -0.1, 1.0, 1.0], &P).unwrap_err();
        assert!(e.to_string().starts_with("joint_distances"));
        let mixed = [0.1, f64::INFINITY, f64::INFINITY, f64::INFINITY];
        assert!(piecewise_reward(1.0, &mixed, &P).is_err());
        let bad = RewardParams {
            safety_radius: 0.0,
            ..P
        };
        assert!(piecewise_reward(1.0, &[1.0; 4], &bad)
            .unwrap_err()
            .to_string()
            .starts_with("safety_radius"));
        assert!(piecewise_reward_batch(&[1.0, 2.0], &[[1.0; 4]], &P).is_err());
    }

    #[test]
    fn parallel_batches_equal_serial_ones() {
        let n = PAR_MIN_BATCH + 7;
        let g: Vec<f64> = (0..n).map(|i| (i % 300) as f64 / 100.0).collect();
        let d: Vec<[f64; 4]> = (0..n).map(|i| [(i % 7) as f64 / 10.0; 4]).collect();
        let (rs, cs) = piecewise_reward_batch(&g, &d, &P).unwrap();
        for i in (0..n).step_by(97) {
            assert_eq!((rs[i], cs[i]), piecewise_reward(g[i], &d[i], &P).unwrap());
        }
    }

    proptest! {
        #[test]
        fn batch_matches_single_and_reward_is_bounded(
            rows in prop::collection::vec((0.0f64..3.0, prop::array::uniform4(0.0f64..2.0)), 0..40),
        ) {
            let g: Vec<f64> = rows.iter().map(|r| r.0).collect();
            let d: Vec<[f64; 4]> = rows.iter().map(|r| r.1).collect();
            let (rs, cs) = piecewise_reward_batch(&g, &d, &P).unwrap();
            for i in 0..rows.len() {
                let (r, c) = piecewise_reward(g[i], &d[i], &P).unwrap();
                prop_assert_eq!(rs[i], r);
                prop_assert_eq!(cs[i], c);
                prop_assert!(r <= 2.0);
                // The unsafe branch always pays less than the free one at the same d_goal.
                if c == RewardCase::Unsafe { prop_assert!(r < -g[i] / 2.0); }
            }
        }
    }
}
