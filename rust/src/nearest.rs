//! Nearest cloud points to a handful of query points (the arm's joints), and closed-form
//! distances to link segments and capsules.
//!
//! With 4 queries a tree costs more to build than a fused linear pass costs to run: every
//! point is read once, its squared distance to each query computed in vectorisable blocks,
//! and the argmin searched only in the rare block that improves a running minimum.

use crate::error::{check_finite, check_rows, GeometryError, Result};
use parry3d::math::Point;
use parry3d::query::PointQuery;
use parry3d::shape::Segment;
use rayon::prelude::*;

/// Points per block of the fused pass: small enough to stay in L1 with the distances.
const BLOCK: usize = 256;
/// Points per rayon task.
const PAR_CHUNK: usize = 32_768;

/// The nearest cloud point of each query: its index in the cloud and its distance.
#[derive(Debug, Clone, PartialEq)]
pub struct Nearest {
    /// Index of the nearest point per query; the lowest index wins a tie.
    pub indices: Vec<usize>,
    /// Euclidean distance per query.
    pub distances: Vec<f64>,
}

/// Running minimum of squared distance per query, with the index that reached it.
#[derive(Clone)]
struct Best {
    d2: Vec<f64>,
    idx: Vec<usize>,
}

impl Best {
    fn new(q: usize) -> Self {
        Best {
            d2: vec![f64::INFINITY; q],
            idx: vec![usize::MAX; q],
        }
    }

    /// Keeps the smaller distance, and the lower index on a tie, so the parallel result
    /// equals the serial one.
    fn merge(mut self, other: Best) -> Best {
        for k in 0..self.d2.len() {
            if other.d2[k] < self.d2[k] || (other.d2[k] == self.d2[k] && other.idx[k] < self.idx[k])
            {
                self.d2[k] = other.d2[k];
                self.idx[k] = other.idx[k];
            }
        }
        self
    }
}

/// Scans `cloud` (rows of 3, the first row being global index `offset`) into `best`.
fn scan(cloud: &[f64], offset: usize, queries: &[[f64; 3]], best: &mut Best) {
    let mut d2 = [0.0f64; BLOCK];
    for (b, block) in cloud.chunks(3 * BLOCK).enumerate() {
        let m = block.len() / 3;
        for (k, q) in queries.iter().enumerate() {
            let mut lowest = f64::INFINITY;
            for (j, p) in block.chunks_exact(3).enumerate() {
                let dx = p[0] - q[0];
                let dy = p[1] - q[1];
                let dz = p[2] - q[2];
                let v = dx * dx + dy * dy + dz * dz;
                d2[j] = v;
                lowest = if v < lowest { v } else { lowest };
            }
            if lowest < best.d2[k] {
                let j = d2[..m].iter().position(|&v| v == lowest).unwrap_or(0);
                best.d2[k] = lowest;
                best.idx[k] = offset + b * BLOCK + j;
            }
        }
    }
}

fn validate_queries(queries: &[f64]) -> Result<Vec<[f64; 3]>> {
    check_rows("queries", queries, 3)?;
    check_finite("queries", queries)?;
    Ok(queries
        .chunks_exact(3)
        .map(|q| [q[0], q[1], q[2]])
        .collect())
}

fn scan_all(cloud: &[f64], queries: &[[f64; 3]]) -> Best {
    if cloud.len() < 3 * PAR_CHUNK {
        let mut best = Best::new(queries.len());
        scan(cloud, 0, queries, &mut best);
        return best;
    }
    cloud
        .par_chunks(3 * PAR_CHUNK)
        .enumerate()
        .map(|(c, chunk)| {
            let mut best = Best::new(queries.len());
            scan(chunk, c * PAR_CHUNK, queries, &mut best);
            best
        })
        .reduce(|| Best::new(queries.len()), Best::merge)
}

/// For each query (rows of `[x, y, z]`) the nearest point of `cloud` (rows of `[x, y, z]`).
///
/// Fails on an empty cloud, which has no nearest point.
pub fn nearest_points(cloud: &[f64], queries: &[f64]) -> Result<Nearest> {
    let n = check_rows("cloud", cloud, 3)?;
    if n == 0 {
        return Err(GeometryError::range(
            "cloud",
            "must hold at least one point, got 0",
        ));
    }
    check_finite("cloud", cloud)?;
    let queries = validate_queries(queries)?;
    let best = scan_all(cloud, &queries);
    Ok(Nearest {
        indices: best.idx,
        distances: best.d2.iter().map(|d| d.sqrt()).collect(),
    })
}

/// Number of clusters in DBSCAN-style `labels` (-1 noise, `0..K`), checking that every label
/// is >= -1 and that no cluster id in `0..K` is missing.
pub fn count_clusters(labels: &[i64]) -> Result<usize> {
    if let Some(bad) = labels.iter().find(|&&l| l < -1) {
        return Err(GeometryError::range(
            "labels",
            format!("must be -1 (noise) or a cluster id >= 0, got {bad}"),
        ));
    }
    let k = labels.iter().max().map_or(0, |&m| (m + 1) as usize);
    let mut seen = vec![false; k];
    for &l in labels {
        if l >= 0 {
            seen[l as usize] = true;
        }
    }
    if let Some(missing) = seen.iter().position(|s| !s) {
        return Err(GeometryError::range(
            "labels",
            format!("must number clusters 0..{k} without gaps, cluster {missing} has no points"),
        ));
    }
    Ok(k)
}

/// [`nearest_points`] within each cluster of `labels` (one label per cloud point, -1 noise
/// skipped): result `c` is cluster `c`'s nearest point per query, in one pass over the cloud.
pub fn nearest_points_per_cluster(
    cloud: &[f64],
    labels: &[i64],
    queries: &[f64],
) -> Result<Vec<Nearest>> {
    let n = check_rows("cloud", cloud, 3)?;
    if labels.len() != n {
        return Err(GeometryError::shape(
            "labels",
            format!("({n},)"),
            &[labels.len()],
        ));
    }
    check_finite("cloud", cloud)?;
    let queries = validate_queries(queries)?;
    let k = count_clusters(labels)?;
    Ok(per_cluster_unchecked(cloud, labels, k, &queries))
}

/// The per-cluster pass on validated inputs.
pub(crate) fn per_cluster_unchecked(
    cloud: &[f64],
    labels: &[i64],
    k: usize,
    queries: &[[f64; 3]],
) -> Vec<Nearest> {
    let q = queries.len();
    let pass = |pts: &[f64], labs: &[i64], offset: usize| {
        let mut best = Best::new(k * q);
        for (j, (p, &l)) in pts.chunks_exact(3).zip(labs).enumerate() {
            if l < 0 {
                continue;
            }
            let base = l as usize * q;
            for (t, qq) in queries.iter().enumerate() {
                let dx = p[0] - qq[0];
                let dy = p[1] - qq[1];
                let dz = p[2] - qq[2];
                let v = dx * dx + dy * dy + dz * dz;
                if v < best.d2[base + t] {
                    best.d2[base + t] = v;
                    best.idx[base + t] = offset + j;
                }
            }
        }
        best
    };
    let best = if labels.len() < PAR_CHUNK {
        pass(cloud, labels, 0)
    } else {
        cloud
            .par_chunks(3 * PAR_CHUNK)
            .zip(labels.par_chunks(PAR_CHUNK))
            .enumerate()
            .map(|(c, (pts, labs))| pass(pts, labs, c * PAR_CHUNK))
            .reduce(|| Best::new(k * q), Best::merge)
    };
    (0..k)
        .map(|c| Nearest {
            indices: best.idx[c * q..(c + 1) * q].to_vec(),
            distances: best.d2[c * q..(c + 1) * q]
                .iter()
                .map(|d| d.sqrt())
                .collect(),
        })
        .collect()
}

fn segment(a: [f64; 3], b: [f64; 3]) -> Segment {
    let p = |v: [f64; 3]| Point::new(v[0] as f32, v[1] as f32, v[2] as f32);
    Segment::new(p(a), p(b))
}

/// Distance of each point (rows of `[x, y, z]`) to the segment from `a` to `b`, by parry3d's
/// closed-form projection (single precision: about 1e-6 m at cell scale).
pub fn point_segment_distances(points: &[f64], a: [f64; 3], b: [f64; 3]) -> Result<Vec<f64>> {
    check_rows("points", points, 3)?;
    check_finite("points", points)?;
    check_finite("a", &a)?;
    check_finite("b", &b)?;
    let seg = segment(a, b);
    Ok(points
        .par_chunks_exact(3)
        .with_min_len(1024)
        .map(|p| {
            let pt = Point::new(p[0] as f32, p[1] as f32, p[2] as f32);
            f64::from(seg.distance_to_local_point(&pt, true))
        })
        .collect())
}

/// Signed distance of each point to the capsule of `radius` around the segment `a`-`b`:
/// negative inside, zero on the surface.
pub fn point_capsule_distances(
    points: &[f64],
    a: [f64; 3],
    b: [f64; 3],
    radius: f64,
) -> Result<Vec<f64>> {
    if !radius.is_finite() || radius < 0.0 {
        return Err(GeometryError::range(
            "radius",
            format!("must be finite and >= 0, got {radius}"),
        ));
    }
    let mut d = point_segment_distances(points, a, b)?;
    d.iter_mut().for_each(|v| *v -= radius);
    Ok(d)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn brute(cloud: &[f64], q: [f64; 3]) -> (usize, f64) {
        let mut best = (usize::MAX, f64::INFINITY);
        for (i, p) in cloud.chunks(3).enumerate() {
            let d = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt();
            if d < best.1 {
                best = (i, d);
            }
        }
        best
    }

    fn pseudo_cloud(n: usize, seed: u64) -> Vec<f64> {
        let mut s = seed;
        (0..3 * n)
            .map(|_| {
                s = s
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                (s >> 11) as f64 / (1u64 << 53) as f64 * 4.0 - 2.0
            })
            .collect()
    }

    #[test]
    fn large_cloud_parallel_path_matches_brute_force() {
        let cloud = pseudo_cloud(3 * PAR_CHUNK + 17, 3);
        let queries = [0.1, 0.2, 0.3, -1.0, 1.0, 0.5, 1.9, -1.9, 0.0, 0.0, 0.0, 0.0];
        let got = nearest_points(&cloud, &queries).unwrap();
        for (k, q) in queries.chunks(3).enumerate() {
            let (i, d) = brute(&cloud, [q[0], q[1], q[2]]);
            assert_eq!(got.indices[k], i);
            assert!((got.distances[k] - d).abs() < 1e-12);
        }
    }

    #[test]
    fn ties_go_to_the_lowest_index() {
        let cloud = [1.0, 0.0, 0.0, -1.0, 0.0, 0.0, 1.0, 0.0, 0.0];
        let got = nearest_points(&cloud, &[0.0; 3]).unwrap();
        assert_eq!(got.indices, vec![0]);
        assert_eq!(got.distances, vec![1.0]);
    }

    #[test]
    fn empty_cloud_and_bad_labels_are_errors() {
        assert!(nearest_points(&[], &[0.0; 3]).is_err());
        let cloud = [0.0; 6];
        assert!(nearest_points_per_cluster(&cloud, &[0], &[0.0; 3]).is_err());
        assert!(nearest_points_per_cluster(&cloud, &[-2, 0], &[0.0; 3]).is_err());
        let gap = nearest_points_per_cluster(&cloud, &[0, 2], &[0.0; 3]).unwrap_err();
        assert!(gap.to_string().contains("cluster 1 has no points"), "{gap}");
        assert!(nearest_points_per_cluster(&cloud, &[-1, -1], &[0.0; 3])
            .unwrap()
            .is_empty());
    }

    #[test]
    fn segment_and_capsule_closed_form() {
        let pts = [0.0, 1.0, 0.5, 0.0, 0.0, 2.0, 0.0, 0.0, -1.0, 0.3, 0.4, 0.7];
        let d = point_segment_distances(&pts, [0.0; 3], [0.0, 0.0, 1.0]).unwrap();
        let want = [1.0, 1.0, 1.0, 0.5];
        for (g, w) in d.iter().zip(want) {
            assert!((g - w).abs() < 1e-6, "{g} vs {w}");
        }
        let c = point_capsule_distances(&pts, [0.0; 3], [0.0, 0.0, 1.0], 0.75).unwrap();
        assert!((c[3] + 0.25).abs() < 1e-6);
        assert!(point_capsule_distances(&pts, [0.0; 3], [0.0; 3], -1.0).is_err());
    }

    proptest! {
        #[test]
        fn per_cluster_equals_nearest_within_each_cluster(
            pts in prop::collection::vec((prop::array::uniform3(-2.0f64..2.0), -1i64..4), 1..200),
            qs in prop::collection::vec(prop::array::uniform3(-2.0f64..2.0), 1..6),
        ) {
            // Renumber the drawn labels so they have no gaps.
            let mut ids: Vec<i64> = pts.iter().map(|p| p.1).filter(|&l| l >= 0).collect();
            ids.sort_unstable();
            ids.dedup();
            let labels: Vec<i64> = pts.iter().map(|p| if p.1 < 0 { -1 } else { ids.binary_search(&p.1).unwrap() as i64 }).collect();
            let cloud: Vec<f64> = pts.iter().flat_map(|p| p.0).collect();
            let queries: Vec<f64> = qs.iter().flatten().copied().collect();
            let per = nearest_points_per_cluster(&cloud, &labels, &queries).unwrap();
            prop_assert_eq!(per.len(), ids.len());
            for (c, near) in per.iter().enumerate() {
                let members: Vec<usize> = (0..labels.len()).filter(|&i| labels[i] == c as i64).collect();
                let sub: Vec<f64> = members.iter().flat_map(|&i| cloud[3*i..3*i+3].to_vec()).collect();
                let whole = nearest_points(&sub, &queries).unwrap();
                for k in 0..qs.len() {
                    prop_assert_eq!(near.indices[k], members[whole.indices[k]]);
                    prop_assert!((near.distances[k] - whole.distances[k]).abs() < 1e-12);
                }
            }
        }
    }
}
