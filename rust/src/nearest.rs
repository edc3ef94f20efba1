//! Nearest cloud points to a handful of query points (the arm's joints), and closed-form
//! distances to link segments and capsules.
//!
//! With 4 queries a tree costs more to build than a fused linear pass costs to run: every
//! point is read once, its squared distance to each query computed in vectorisable blocks,
//! and the argmin searched only in the rare block that improves a running minimum.

use crate::error::{check_coordinates, check_rows, GeometryError, Result};
#[cfg(target_arch = "x86_64")]
use crate::simd::avx512;
use crate::simd::{detect_simd, Simd};
use nalgebra::Isometry3;
use parry3d::math::Point;
use parry3d::query::PointQuery;
use parry3d::shape::Segment;
use rayon::prelude::*;

/// Points per rayon task in the per-cluster pass.
const PAR_CHUNK: usize = 32_768;
/// Clouds below this many points are scanned on the calling thread: the vectorised scan
/// of fewer points takes less time than waking rayon's threads.
const PAR_MIN_POINTS: usize = 65_536;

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

/// Queries handled together: each point is loaded once per group, and the group's running
/// minima stay in registers.
const GROUP: usize = 4;

/// Nearest point per query of a group: squared distance and global index, plus whether the
/// points were all finite (a NaN or inf makes the NaN-sticky accumulator non-zero; huge but
/// finite coordinates may too, so the caller confirms with a real check).
struct GroupScan {
    d2: [f64; GROUP],
    idx: [usize; GROUP],
    finite: bool,
}

impl GroupScan {
    fn new() -> Self {
        GroupScan {
            d2: [f64::INFINITY; GROUP],
            idx: [usize::MAX; GROUP],
            finite: true,
        }
    }

    /// Keeps the smaller distance, the lower index on a tie.
    fn offer(&mut self, k: usize, d2: f64, idx: usize) {
        if d2 < self.d2[k] || (d2 == self.d2[k] && idx < self.idx[k]) {
            self.d2[k] = d2;
            self.idx[k] = idx;
        }
    }
}

/// Squared distance, summed x, y, z in that order: every path below computes exactly this,
/// so they agree bit for bit (and with NumPy's `((p - q) ** 2).sum(-1)`).
#[inline(always)]
fn d2(p: &[f64], q: &[f64; 3]) -> f64 {
    let dx = p[0] - q[0];
    let dy = p[1] - q[1];
    let dz = p[2] - q[2];
    dx * dx + dy * dy + dz * dz
}

/// The plain loop: rows of `pts` from global index `base`, into `out`.
fn group_scalar(pts: &[f64], base: usize, q: &[[f64; 3]; GROUP], out: &mut GroupScan) {
    let mut acc = 0.0;
    for (j, p) in pts.chunks_exact(3).enumerate() {
        for (k, qk) in q.iter().enumerate() {
            let v = d2(p, qk);
            if k == 0 {
                acc += v * 0.0;
            }
            if v < out.d2[k] {
                out.d2[k] = v;
                out.idx[k] = base + j;
            }
        }
    }
    out.finite &= acc == 0.0;
}

/// Points per block of the AVX-512 scan: minima are kept per block without indices, and
/// only a block that beats the running best is searched again for its index.
const BLOCK_POINTS: usize = 256;

/// AVX-512: 8 points per register, de-interleaved from x y z rows. Lanes keep plain minima (one instruction per query and pack); a block that
/// improves a query's best is rescanned with the same arithmetic for the first index that
/// reaches it, so ties still go to the lowest index.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn group_avx512(pts: &[f64], base: usize, q: &[[f64; 3]; GROUP], out: &mut GroupScan) {
    use std::arch::x86_64::*;
    let qx: [__m512d; GROUP] = std::array::from_fn(|k| _mm512_set1_pd(q[k][0]));
    let qy: [__m512d; GROUP] = std::array::from_fn(|k| _mm512_set1_pd(q[k][1]));
    let qz: [__m512d; GROUP] = std::array::from_fn(|k| _mm512_set1_pd(q[k][2]));
    let zero = _mm512_setzero_pd();
    let mut acc = zero;
    for (b, block) in pts.chunks(3 * BLOCK_POINTS).enumerate() {
        let block_base = base + b * BLOCK_POINTS;
        let packs = block.chunks_exact(24);
        let rest = packs.remainder();
        let mut mins = [_mm512_set1_pd(f64::INFINITY); GROUP];
        for pack in packs {
            // SAFETY: a pack holds exactly 24 contiguous f64.
            let (a, b, c) = unsafe { avx512::load8(pack.as_ptr()) };
            let (x, y, z) = avx512::deinterleave(a, b, c);
            for k in 0..GROUP {
                let dx = _mm512_sub_pd(x, qx[k]);
                let dy = _mm512_sub_pd(y, qy[k]);
                let dz = _mm512_sub_pd(z, qz[k]);
                let v = _mm512_add_pd(
                    _mm512_add_pd(_mm512_mul_pd(dx, dx), _mm512_mul_pd(dy, dy)),
                    _mm512_mul_pd(dz, dz),
                );
                if k == 0 {
                    acc = _mm512_add_pd(acc, _mm512_mul_pd(v, zero));
                }
                mins[k] = _mm512_min_pd(v, mins[k]);
            }
        }
        let vector_part = &block[..block.len() - rest.len()];
        for (k, qk) in q.iter().enumerate() {
            let m = _mm512_reduce_min_pd(mins[k]);
            if m < out.d2[k] {
                let j = vector_part
                    .chunks_exact(3)
                    .position(|p| d2(p, qk) == m)
                    .unwrap_or(0);
                out.d2[k] = m;
                out.idx[k] = block_base + j;
            }
        }
        group_scalar(rest, block_base + vector_part.len() / 3, q, out);
    }
    out.finite &= _mm512_reduce_add_pd(acc) == 0.0;
}

/// AVX2: 4 points per register, de-interleaved with blends and permutes.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn group_avx2(pts: &[f64], base: usize, q: &[[f64; 3]; GROUP], out: &mut GroupScan) {
    use std::arch::x86_64::*;
    let qx: [__m256d; GROUP] = std::array::from_fn(|k| _mm256_set1_pd(q[k][0]));
    let qy: [__m256d; GROUP] = std::array::from_fn(|k| _mm256_set1_pd(q[k][1]));
    let qz: [__m256d; GROUP] = std::array::from_fn(|k| _mm256_set1_pd(q[k][2]));
    let zero = _mm256_setzero_pd();
    let mut acc = zero;
    let mut mins = [_mm256_set1_pd(f64::INFINITY); GROUP];
    // Indices ride along as f64, exact below 2^53.
    let mut at = [_mm256_set1_pd(-1.0); GROUP];
    let mut cur = _mm256_setr_pd(0.0, 1.0, 2.0, 3.0);
    let step = _mm256_set1_pd(4.0);
    let packs = pts.chunks_exact(12);
    let rest = packs.remainder();
    for pack in packs {
        // SAFETY: a pack holds exactly 12 contiguous f64, the three unaligned loads' span.
        let (a, b, c) = unsafe {
            let p = pack.as_ptr();
            (
                _mm256_loadu_pd(p),
                _mm256_loadu_pd(p.add(4)),
                _mm256_loadu_pd(p.add(8)),
            )
        };
        // a = x0 y0 z0 x1, b = y1 z1 x2 y2, c = z2 x3 y3 z3.
        let x = _mm256_permute4x64_pd::<0b01_10_11_00>(_mm256_blend_pd::<0b0010>(
            _mm256_blend_pd::<0b0100>(a, b),
            c,
        ));
        let y = _mm256_permute4x64_pd::<0b10_11_00_01>(_mm256_blend_pd::<0b0100>(
            _mm256_blend_pd::<0b1001>(a, b),
            c,
        ));
        let z = _mm256_permute4x64_pd::<0b11_00_01_10>(_mm256_blend_pd::<0b1001>(
            _mm256_blend_pd::<0b0010>(a, b),
            c,
        ));
        for k in 0..GROUP {
            let dx = _mm256_sub_pd(x, qx[k]);
            let dy = _mm256_sub_pd(y, qy[k]);
            let dz = _mm256_sub_pd(z, qz[k]);
            let v = _mm256_add_pd(
                _mm256_add_pd(_mm256_mul_pd(dx, dx), _mm256_mul_pd(dy, dy)),
                _mm256_mul_pd(dz, dz),
            );
            if k == 0 {
                acc = _mm256_add_pd(acc, _mm256_mul_pd(v, zero));
            }
            let better = _mm256_cmp_pd::<_CMP_LT_OQ>(v, mins[k]);
            mins[k] = _mm256_blendv_pd(mins[k], v, better);
            at[k] = _mm256_blendv_pd(at[k], cur, better);
        }
        cur = _mm256_add_pd(cur, step);
    }
    let mut lanes_acc = [0.0f64; 4];
    // SAFETY: the arrays have room for the 4 lanes each unaligned store writes.
    unsafe { _mm256_storeu_pd(lanes_acc.as_mut_ptr(), acc) };
    out.finite &= lanes_acc.iter().all(|&v| v == 0.0);
    for k in 0..GROUP {
        let mut m = [0.0f64; 4];
        let mut a = [0.0f64; 4];
        // SAFETY: as above.
        unsafe {
            _mm256_storeu_pd(m.as_mut_ptr(), mins[k]);
            _mm256_storeu_pd(a.as_mut_ptr(), at[k]);
        }
        for l in 0..4 {
            if a[l] >= 0.0 {
                out.offer(k, m[l], base + a[l] as usize);
            }
        }
    }
    let done = (pts.len() - rest.len()) / 3;
    group_scalar(rest, base + done, q, out);
}

fn scan_group(simd: Simd, pts: &[f64], base: usize, q: &[[f64; 3]; GROUP], out: &mut GroupScan) {
    match simd {
        // SAFETY: `detect_simd` chose the variant only after detecting its CPU features.
        #[cfg(target_arch = "x86_64")]
        Simd::Avx512 => unsafe { group_avx512(pts, base, q, out) },
        // SAFETY: as above.
        #[cfg(target_arch = "x86_64")]
        Simd::Avx2 => unsafe { group_avx2(pts, base, q, out) },
        Simd::Scalar => group_scalar(pts, base, q, out),
    }
}

/// Scans `cloud` (rows of 3, the first row being global index `offset`) into `best`;
/// returns false if the cloud may hold a NaN or inf.
fn scan_with(
    simd: Simd,
    cloud: &[f64],
    offset: usize,
    queries: &[[f64; 3]],
    best: &mut Best,
) -> bool {
    let mut finite = true;
    for (g, group) in queries.chunks(GROUP).enumerate() {
        // A short last group repeats its final query; the repeats are not recorded.
        let q: [[f64; 3]; GROUP] = std::array::from_fn(|i| group[i.min(group.len() - 1)]);
        let mut out = GroupScan::new();
        scan_group(simd, cloud, offset, &q, &mut out);
        finite &= out.finite;
        for k in 0..group.len() {
            let slot = g * GROUP + k;
            best.d2[slot] = out.d2[k];
            best.idx[slot] = out.idx[k];
        }
    }
    finite
}

fn scan(cloud: &[f64], offset: usize, queries: &[[f64; 3]], best: &mut Best) -> bool {
    scan_with(detect_simd(), cloud, offset, queries, best)
}

fn validate_queries(queries: &[f64]) -> Result<Vec<[f64; 3]>> {
    check_rows("queries", queries, 3)?;
    check_coordinates("queries", queries)?;
    Ok(queries
        .chunks_exact(3)
        .map(|q| [q[0], q[1], q[2]])
        .collect())
}

fn scan_all(cloud: &[f64], queries: &[[f64; 3]]) -> (Best, bool) {
    let n = cloud.len() / 3;
    if n < PAR_MIN_POINTS {
        let mut best = Best::new(queries.len());
        let finite = scan(cloud, 0, queries, &mut best);
        return (best, finite);
    }
    // One equal share per thread, a multiple of 8 points so every share but the last is
    // whole vector packs: uneven shares leave a core idle at the end.
    let share = n.div_ceil(rayon::current_num_threads()).div_ceil(8) * 8;
    cloud
        .par_chunks(3 * share)
        .enumerate()
        .map(|(c, chunk)| {
            let mut best = Best::new(queries.len());
            let finite = scan(chunk, c * share, queries, &mut best);
            (best, finite)
        })
        .reduce(
            || (Best::new(queries.len()), true),
            |a, b| (a.0.merge(b.0), a.1 && b.1),
        )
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
    let queries = validate_queries(queries)?;
    let (best, finite) = scan_all(cloud, &queries);
    if !finite {
        check_coordinates("cloud", cloud)?;
    }
    Ok(Nearest {
        indices: best.idx,
        distances: best.d2.iter().map(|d| d.sqrt()).collect(),
    })
}

/// Number of clusters in DBSCAN-style `labels` (-1 noise, `0..K`), checking that every label
/// is >= -1 and that no cluster id in `0..K` is missing (so K <= N, which bounds the work).
pub fn count_clusters(labels: &[i64]) -> Result<usize> {
    if let Some(bad) = labels.iter().find(|&&l| l < -1) {
        return Err(GeometryError::range(
            "labels",
            format!("must be -1 (noise) or a cluster id >= 0, got {bad}"),
        ));
    }
    let n = labels.len() as i64;
    if let Some(bad) = labels.iter().find(|&&l| l >= n) {
        return Err(GeometryError::range(
            "labels",
            format!("must number clusters 0..K without gaps, so below the {n} points; got {bad}"),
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
    check_coordinates("cloud", cloud)?;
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
    check_coordinates("points", points)?;
    check_coordinates("a", &a)?;
    check_coordinates("b", &b)?;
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

/// Signed distance from points to bodies made of capsules, for each of the bodies' poses:
/// `(P, N)` row-major, each entry the least over the capsules of the point's distance to
/// the capsule's surface (negative inside). `capsules` holds rows of `[start, end, radius]`
/// (7 values) in the body's frame; `points` holds N rows `[x, y, z]` in the world, shared
/// by every pose, or (with `per_pose`) P blocks of N rows, one per pose. In double
/// precision, the closed form of the point-segment distance.
pub fn body_distances(
    poses: &[Isometry3<f64>],
    points: &[f64],
    per_pose: bool,
    capsules: &[f64],
) -> Result<Vec<f64>> {
    let c = check_rows("capsules", capsules, 7)?;
    if c == 0 {
        return Err(GeometryError::range(
            "capsules",
            "must hold at least one capsule",
        ));
    }
    check_coordinates("capsules", capsules)?;
    for (i, cap) in capsules.chunks_exact(7).enumerate() {
        if cap[6] < 0.0 || cap[6].is_nan() {
            return Err(GeometryError::range(
                "capsules",
                format!("radius of row {i} must be >= 0, got {}", cap[6]),
            ));
        }
    }
    let rows = check_rows("points", points, 3)?;
    check_coordinates("points", points)?;
    let n = if per_pose {
        if poses.is_empty() || !rows.is_multiple_of(poses.len()) {
            return Err(GeometryError::range(
                "points",
                format!(
                    "must hold one block per pose ({}), got {rows} rows",
                    poses.len()
                ),
            ));
        }
        rows / poses.len()
    } else {
        rows
    };
    let mut out = Vec::with_capacity(poses.len() * n);
    for (k, pose) in poses.iter().enumerate() {
        let block = if per_pose {
            &points[3 * n * k..3 * n * (k + 1)]
        } else {
            points
        };
        let inverse = pose.inverse();
        for p in block.chunks_exact(3) {
            let q = inverse.transform_point(&nalgebra::Point3::new(p[0], p[1], p[2]));
            let mut best = f64::INFINITY;
            for cap in capsules.chunks_exact(7) {
                let a = nalgebra::Vector3::new(cap[0], cap[1], cap[2]);
                let ab = nalgebra::Vector3::new(cap[3], cap[4], cap[5]) - a;
                let rel = q.coords - a;
                let len2 = ab.norm_squared();
                let t = if len2 > 0.0 {
                    (rel.dot(&ab) / len2).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                best = best.min((rel - ab * t).norm() - cap[6]);
            }
            out.push(best);
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::Lcg;
    use proptest::prelude::*;

    #[test]
    fn body_distances_match_each_capsule_in_the_world() {
        // Two capsules; the body turned a quarter about z and moved: each distance is the
        // least over the capsules moved into the world, measured by the f32 kernel above.
        let caps = [
            0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.1, 0.0, -0.3, 1.0, 0.0, 0.3, 1.0, 0.05,
        ];
        let pose = Isometry3::new(
            nalgebra::Vector3::new(1.0, -2.0, 0.0),
            nalgebra::Vector3::new(0.0, 0.0, std::f64::consts::FRAC_PI_2),
        );
        let mut rng = Lcg(5);
        let pts: Vec<f64> = (0..90).map(|_| rng.range(-3.0, 3.0)).collect();
        let got = body_distances(&[pose], &pts, false, &caps).unwrap();
        let world = |x: f64, y: f64, z: f64| {
            let w = pose.transform_point(&nalgebra::Point3::new(x, y, z));
            [w.x, w.y, w.z]
        };
        let first = point_capsule_distances(&pts, world(0.0, 0.0, 0.0), world(0.0, 0.0, 1.0), 0.1);
        let second =
            point_capsule_distances(&pts, world(0.0, -0.3, 1.0), world(0.0, 0.3, 1.0), 0.05);
        for (i, g) in got.iter().enumerate() {
            let want = first.as_ref().unwrap()[i].min(second.as_ref().unwrap()[i]);
            assert!((g - want).abs() < 1e-5, "{i}: {g} vs {want}");
        }
        // One block of points per pose gives each pose's own distances.
        let two = body_distances(
            &[pose, Isometry3::identity()],
            &[pts[..6].to_vec(), pts[..6].to_vec()].concat(),
            true,
            &caps,
        )
        .unwrap();
        assert_eq!(two[..2], got[..2]);
        let here = body_distances(&[Isometry3::identity()], &pts[..6], false, &caps).unwrap();
        assert_eq!(two[2..], here[..]);
    }

    #[test]
    fn bad_bodies_are_named() {
        let pose = [Isometry3::identity()];
        let e = body_distances(&pose, &[0.0; 3], false, &[]).unwrap_err();
        assert!(e.to_string().starts_with("capsules"), "{e}");
        let e = body_distances(
            &pose,
            &[0.0; 3],
            false,
            &[0.0, 0.0, 0.0, 0.0, 0.0, 1.0, -0.1],
        )
        .unwrap_err();
        assert!(e.to_string().contains("radius of row 0"), "{e}");
        let cap = [0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.1];
        let e = body_distances(&pose, &[0.0, f64::NAN, 0.0], false, &cap).unwrap_err();
        assert!(e.to_string().starts_with("points"), "{e}");
        let e = body_distances(&[pose[0], pose[0]], &[0.0; 9], true, &cap).unwrap_err();
        assert!(e.to_string().contains("one block per pose"), "{e}");
        assert!(body_distances(&[], &[0.0; 3], false, &cap)
            .unwrap()
            .is_empty());
    }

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
        Lcg(seed).cloud(n, -2.0, 2.0)
    }

    #[test]
    fn large_cloud_parallel_path_matches_brute_force() {
        let cloud = pseudo_cloud(PAR_MIN_POINTS + 17, 3);
        let queries = [0.1, 0.2, 0.3, -1.0, 1.0, 0.5, 1.9, -1.9, 0.0, 0.0, 0.0, 0.0];
        let got = nearest_points(&cloud, &queries).unwrap();
        for (k, q) in queries.chunks(3).enumerate() {
            let (i, d) = brute(&cloud, [q[0], q[1], q[2]]);
            assert_eq!(got.indices[k], i);
            assert!((got.distances[k] - d).abs() < 1e-12);
        }
    }

    #[test]
    fn every_simd_path_equals_the_scalar_one() {
        let paths = crate::simd::available_simd();
        // A coarse lattice makes exact ties common; odd sizes exercise the remainders.
        let mut cloud: Vec<f64> = pseudo_cloud(1003, 9)
            .iter()
            .map(|v| (v * 4.0).round() / 4.0)
            .collect();
        let queries: Vec<[f64; 3]> = (0..7).map(|i| [0.25 * i as f64 - 0.75, 0.5, 0.0]).collect();
        let run = |simd: Simd, cloud: &[f64]| {
            let mut best = Best::new(queries.len());
            let finite = scan_with(simd, cloud, 5, &queries, &mut best);
            (best.d2, best.idx, finite)
        };
        let want = run(Simd::Scalar, &cloud);
        assert!(want.2);
        for &p in &paths {
            assert_eq!(run(p, &cloud), want, "{p:?}");
        }
        // Far from the origin, with near-ties 1e-12 m apart: every path must rank them with
        // the same arithmetic.
        let far: Vec<f64> = cloud
            .chunks_exact(3)
            .enumerate()
            .flat_map(|(i, p)| p.iter().map(move |v| v + 1000.0 + 1e-12 * (i % 5) as f64))
            .collect();
        let far_run = |simd: Simd| {
            let q: Vec<[f64; 3]> = queries.iter().map(|q| q.map(|v| v + 1000.0)).collect();
            let mut best = Best::new(q.len());
            scan_with(simd, &far, 0, &q, &mut best);
            (best.d2, best.idx)
        };
        let want_far = far_run(Simd::Scalar);
        for &p in &paths {
            assert_eq!(far_run(p), want_far, "{p:?} far from the origin");
        }
        cloud[3 * 700 + 1] = f64::NAN;
        for &p in &paths {
            assert!(!run(p, &cloud).2, "{p:?} missed a NaN");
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
        let gap = nearest_points_per_cluster(&[0.0; 9], &[0, 2, 2], &[0.0; 3]).unwrap_err();
        assert!(gap.to_string().contains("cluster 1 has no points"), "{gap}");
        assert!(nearest_points_per_cluster(&cloud, &[-1, -1], &[0.0; 3])
            .unwrap()
            .is_empty());
    }

    #[test]
    fn overflowing_and_absurd_inputs_are_errors_not_panics() {
        // Regression: a squared distance of inf never beat the initial inf, leaving no index.
        let e = nearest_points(&[1e200, 0.0, 0.0], &[0.0; 3]).unwrap_err();
        assert!(
            e.to_string()
                .starts_with("cloud must have coordinates within"),
            "{e}"
        );
        assert!(nearest_points(&[0.0; 3], &[0.0, f64::NAN, 0.0]).is_err());
        // Regression: a huge label sized a buffer by its value.
        let e = nearest_points_per_cluster(&[0.0; 6], &[0, 1 << 62], &[0.0; 3]).unwrap_err();
        assert!(e.to_string().contains("below the 2 points"), "{e}");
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
