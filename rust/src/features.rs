//! The per-step obstacle state of the paper, in one call.
//!
//! Obstacles are the person's clusters (points with DBSCAN labels) and the mate arm's
//! sampled links. For each obstacle the 4 points nearest to the master's 4 joints form its
//! entry, in the master's base frame, with their 4 distances and `D_min = sum w_i d_i`.
//! Entries are ordered by `D_min` *descending*, the closest obstacle last, so an LSTM fed
//! them in order sees the most dangerous one last (Everett et al. 2018, as the paper does);
//! padding follows the valid entries. When there are more than `k_max` obstacles the
//! `k_max` closest are kept, but the per-joint minimum distances (what the reward reads)
//! cover every obstacle.

use crate::error::{check_coordinates, check_rows, GeometryError, Result};
use crate::frames::transform_point;
use crate::nearest::{count_clusters, per_cluster_unchecked, Nearest};
use crate::reward::{check_weights, weighted_distance};
use nalgebra::Isometry3;
use rayon::prelude::*;

/// Joints the paper measures distances from: upper arm, forearm, wrist 1 and tool.
pub const N_JOINTS: usize = 4;

/// Settings of the feature pipeline.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FeatureParams {
    /// Slots in the output; obstacles beyond it are dropped farthest first.
    pub k_max: usize,
    /// Weights of the 4 joint distances in `D_min`.
    pub weights: [f64; 4],
    /// Value written into the points and distances of empty slots.
    pub pad_value: f64,
}

impl Default for FeatureParams {
    fn default() -> Self {
        FeatureParams {
            k_max: 8,
            weights: [0.25; 4],
            pad_value: 0.0,
        }
    }
}

impl FeatureParams {
    fn validate(&self) -> Result<()> {
        if self.k_max == 0 {
            return Err(GeometryError::range("k_max", "must be >= 1, got 0"));
        }
        check_weights(&self.weights)?;
        if !self.pad_value.is_finite() {
            return Err(GeometryError::range(
                "pad_value",
                format!("must be finite, got {}", self.pad_value),
            ));
        }
        Ok(())
    }
}

/// One environment's inputs, all in the world frame.
#[derive(Debug, Clone, Copy)]
pub struct FeatureInput<'a> {
    /// The master's 4 joint positions.
    pub joints: [[f64; 3]; N_JOINTS],
    /// World to the master's base frame.
    pub world_to_base: Isometry3<f64>,
    /// Obstacle cloud, rows of `[x, y, z]` (the person's points).
    pub cloud: &'a [f64],
    /// One DBSCAN label per cloud point; -1 (noise) is ignored.
    pub labels: &'a [i64],
    /// The mate's sampled links: `links` blocks of `samples_per_link` rows of `[x, y, z]`.
    pub mate_links: &'a [f64],
    /// Rows per mate link.
    pub samples_per_link: usize,
}

/// The obstacle state of one step.
#[derive(Debug, Clone, PartialEq)]
pub struct ObstacleFeatures {
    /// `k_max x 4 x 3`: per slot, the nearest point to each joint, base frame.
    pub points: Vec<f64>,
    /// `k_max x 4`: their distances to the joints, metres.
    pub distances: Vec<f64>,
    /// `k_max`: `D_min` per slot (`pad_value` in empty slots).
    pub d_min: Vec<f64>,
    /// `k_max`: whether the slot holds an obstacle.
    pub mask: Vec<bool>,
    /// `k_max`: which obstacle fills the slot: cluster `c` is `c`, mate link `l` is
    /// `n_clusters + l`; -1 in empty slots.
    pub sources: Vec<i64>,
    /// Per joint, the distance to the nearest obstacle point over all obstacles (`+inf` when
    /// there is none): the `d_i` of the reward.
    pub joint_min_distances: [f64; 4],
    /// The same over the person's clusters only.
    pub person_min_distances: [f64; 4],
    /// The same over the mate's links only.
    pub mate_min_distances: [f64; 4],
    /// Obstacles seen before truncation to `k_max`.
    pub n_obstacles: usize,
}

fn validate_input(inp: &FeatureInput) -> Result<usize> {
    for j in &inp.joints {
        check_coordinates("joints", j)?;
    }
    let n = check_rows("cloud", inp.cloud, 3)?;
    if inp.labels.len() != n {
        return Err(GeometryError::shape(
            "labels",
            format!("({n},)"),
            &[inp.labels.len()],
        ));
    }
    check_coordinates("cloud", inp.cloud)?;
    if inp.samples_per_link == 0 {
        return Err(GeometryError::range(
            "mate_links",
            "must have at least one sample per link",
        ));
    }
    check_rows("mate_links", inp.mate_links, 3 * inp.samples_per_link)?;
    check_coordinates("mate_links", inp.mate_links)?;
    count_clusters(inp.labels)
}

fn compute(inp: &FeatureInput, k: usize, p: &FeatureParams) -> ObstacleFeatures {
    let queries = inp.joints;
    let mut obstacles: Vec<(Nearest, &[f64])> =
        per_cluster_unchecked(inp.cloud, inp.labels, k, &queries)
            .into_iter()
            .map(|near| (near, inp.cloud))
            .collect();
    let n_clusters = obstacles.len();
    for link in inp.mate_links.chunks_exact(3 * inp.samples_per_link) {
        let near = per_cluster_unchecked(link, &vec![0; inp.samples_per_link], 1, &queries)
            .pop()
            .expect("one cluster in, one out");
        obstacles.push((near, link));
    }

    let mut person_min = [f64::INFINITY; 4];
    let mut mate_min = [f64::INFINITY; 4];
    let mut scored: Vec<(f64, usize)> = Vec::with_capacity(obstacles.len());
    for (id, (near, _)) in obstacles.iter().enumerate() {
        let d: [f64; 4] = [
            near.distances[0],
            near.distances[1],
            near.distances[2],
            near.distances[3],
        ];
        let own = if id < n_clusters {
            &mut person_min
        } else {
            &mut mate_min
        };
        for (m, v) in own.iter_mut().zip(d) {
            *m = m.min(v);
        }
        scored.push((weighted_distance(&p.weights, &d), id));
    }
    let joint_min: [f64; 4] = std::array::from_fn(|j| person_min[j].min(mate_min[j]));
    // Closest first to truncate, ties by source id so the order is reproducible.
    scored.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    scored.truncate(p.k_max);
    scored.reverse();

    let mut out = ObstacleFeatures {
        points: vec![p.pad_value; p.k_max * N_JOINTS * 3],
        distances: vec![p.pad_value; p.k_max * N_JOINTS],
        d_min: vec![p.pad_value; p.k_max],
        mask: vec![false; p.k_max],
        sources: vec![-1; p.k_max],
        joint_min_distances: joint_min,
        person_min_distances: person_min,
        mate_min_distances: mate_min,
        n_obstacles: obstacles.len(),
    };
    for (slot, &(d_min, id)) in scored.iter().enumerate() {
        let (near, pts) = &obstacles[id];
        for j in 0..N_JOINTS {
            let i = 3 * near.indices[j];
            let world = [pts[i], pts[i + 1], pts[i + 2]];
            let local = transform_point(&inp.world_to_base, world);
            out.points[(slot * N_JOINTS + j) * 3..(slot * N_JOINTS + j) * 3 + 3]
                .copy_from_slice(&local);
            out.distances[slot * N_JOINTS + j] = near.distances[j];
        }
        out.d_min[slot] = d_min;
        out.mask[slot] = true;
        out.sources[slot] = id as i64;
    }
    out
}

/// The obstacle features of one step; see the module documentation for the layout.
pub fn obstacle_features(inp: &FeatureInput, params: &FeatureParams) -> Result<ObstacleFeatures> {
    params.validate()?;
    let k = validate_input(inp)?;
    Ok(compute(inp, k, params))
}

/// [`obstacle_features`] for many environments at once, in parallel; validates every input
/// before computing any.
pub fn obstacle_features_batch(
    inputs: &[FeatureInput],
    params: &FeatureParams,
) -> Result<Vec<ObstacleFeatures>> {
    params.validate()?;
    let ks = inputs
        .iter()
        .map(validate_input)
        .collect::<Result<Vec<_>>>()?;
    Ok(inputs
        .par_iter()
        .zip(ks)
        .map(|(inp, k)| compute(inp, k, params))
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frames::isometry_from_pose;
    use crate::sampling::sample_links;
    use nalgebra::Vector3;

    fn joints() -> [[f64; 3]; 4] {
        [
            [0.0, 0.0, 0.5],
            [0.5, 0.0, 1.0],
            [1.0, 0.0, 1.0],
            [1.2, 0.0, 0.8],
        ]
    }

    #[test]
    fn hand_worked_person_cluster_and_mate_link() {
        // Person: two points; mate link far along +y.
        let cloud = [1.0, 0.3, 1.0, 5.0, 5.0, 5.0, 9.0, 9.0, 9.0];
        let labels = [0, 0, -1];
        let links = sample_links(&[0.0, 3.0, 0.0], &[0.0, 3.0, 1.0], 100).unwrap();
        let base = isometry_from_pose([0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]).unwrap();
        let inp = FeatureInput {
            joints: joints(),
            world_to_base: base.inverse(),
            cloud: &cloud,
            labels: &labels,
            mate_links: &links,
            samples_per_link: 100,
        };
        let f = obstacle_features(
            &inp,
            &FeatureParams {
                k_max: 3,
                ..Default::default()
            },
        )
        .unwrap();
        assert_eq!(f.n_obstacles, 2);
        assert_eq!(f.mask, vec![true, true, false]);
        // The mate link is farther, so it comes first; the person, closest, last valid slot.
        assert_eq!(f.sources, vec![1, 0, -1]);
        // Joint 3 at (1, 0, 1): nearest person point (1, 0.3, 1), 0.3 m away.
        assert!((f.distances[4 + 2] - 0.3).abs() < 1e-12);
        assert_eq!(&f.points[(4 + 2) * 3..(4 + 2) * 3 + 3], &[1.0, 0.3, 1.0]);
        // Joint 1 at (0, 0, 0.5): the nearest link samples lie at z = 49/99 and 50/99.
        let want = (9.0f64 + (0.5f64 - 49.0 / 99.0).powi(2)).sqrt();
        assert!((f.distances[0] - want).abs() < 1e-12);
        assert!((f.joint_min_distances[2] - 0.3).abs() < 1e-12);
        // Per source: the person's minima are its cluster's distances (slot 1), the mate's
        // its link's (slot 0), and the overall minimum the smaller of the two.
        assert_eq!(&f.person_min_distances[..], &f.distances[4..8]);
        assert_eq!(&f.mate_min_distances[..], &f.distances[0..4]);
        for j in 0..4 {
            let both = f.person_min_distances[j].min(f.mate_min_distances[j]);
            assert_eq!(f.joint_min_distances[j], both);
        }
        let dmin: f64 = f.distances[4..8].iter().sum::<f64>() * 0.25;
        assert!((f.d_min[1] - dmin).abs() < 1e-12);
        assert_eq!(f.d_min[2], 0.0);
    }

    #[test]
    fn points_are_in_the_base_frame_and_distances_frame_free() {
        let cloud = [1.0, 0.3, 1.0];
        let base = Isometry3::new(Vector3::new(2.0, -1.0, 0.2), Vector3::new(0.0, 0.0, 1.3));
        let inp = FeatureInput {
            joints: joints(),
            world_to_base: base.inverse(),
            cloud: &cloud,
            labels: &[0],
            mate_links: &[],
            samples_per_link: 100,
        };
        let f = obstacle_features(&inp, &FeatureParams::default()).unwrap();
        let local = transform_point(&base.inverse(), [1.0, 0.3, 1.0]);
        for j in 0..4 {
            assert!((f.points[3 * j] - local[0]).abs() < 1e-12);
        }
        assert_eq!(f.mask.iter().filter(|&&m| m).count(), 1);
    }

    #[test]
    fn zero_obstacles_is_valid_and_truncation_keeps_the_closest() {
        let inp = FeatureInput {
            joints: joints(),
            world_to_base: Isometry3::identity(),
            cloud: &[],
            labels: &[],
            mate_links: &[],
            samples_per_link: 100,
        };
        let f = obstacle_features(&inp, &FeatureParams::default()).unwrap();
        assert!(f.mask.iter().all(|m| !m));
        assert_eq!(f.joint_min_distances, [f64::INFINITY; 4]);

        let cloud = [1.0, 0.0, 1.0, 3.0, 0.0, 1.0, 6.0, 0.0, 1.0];
        let inp = FeatureInput {
            cloud: &cloud,
            labels: &[0, 1, 2],
            ..inp
        };
        let f = obstacle_features(
            &inp,
            &FeatureParams {
                k_max: 2,
                ..Default::default()
            },
        )
        .unwrap();
        assert_eq!(f.n_obstacles, 3);
        assert_eq!(f.sources, vec![1, 0]);
        assert!((f.joint_min_distances[2]).abs() < 1e-12);
    }

    #[test]
    fn batch_equals_single_and_bad_input_is_rejected() {
        let c1 = [1.0, 0.3, 1.0, 1.1, 0.3, 1.0];
        let c2 = [0.0, 2.0, 1.0];
        let a = FeatureInput {
            joints: joints(),
            world_to_base: Isometry3::identity(),
            cloud: &c1,
            labels: &[0, 0],
            mate_links: &[],
            samples_per_link: 100,
        };
        let b = FeatureInput {
            cloud: &c2,
            labels: &[0],
            ..a
        };
        let p = FeatureParams::default();
        let batch = obstacle_features_batch(&[a, b], &p).unwrap();
        assert_eq!(batch[0], obstacle_features(&a, &p).unwrap());
        assert_eq!(batch[1], obstacle_features(&b, &p).unwrap());

        let bad = FeatureInput { labels: &[0], ..a };
        assert!(obstacle_features_batch(&[a, bad], &p)
            .unwrap_err()
            .to_string()
            .starts_with("labels"));
        let bad = FeatureInput {
            mate_links: &[0.0; 7],
            ..a
        };
        assert!(obstacle_features(&bad, &p).is_err());
        assert!(obstacle_features(&a, &FeatureParams { k_max: 0, ..p }).is_err());
    }
}
