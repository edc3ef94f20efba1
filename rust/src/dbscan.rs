//! DBSCAN on 3D points with exactly scikit-learn's semantics, on a spatial grid.
//!
//! scikit-learn (`sklearn.cluster.DBSCAN(eps, min_samples)`) counts a point among its own
//! neighbours, calls `j` a neighbour of `i` when `|x_i - x_j|^2 <= eps^2` (summed x, y, z in
//! that order, as its KD-tree does), numbers clusters in the order of their lowest-index core
//! point and gives a border point the lowest-numbered cluster with a core point in reach.
//! This module reproduces all of it, so its labels equal scikit-learn's, not just its
//! partition.
//!
//! The grid follows Gan & Tao (2015) and Wang et al. (2020): cells of side `eps / sqrt(3)`,
//! so that points sharing a cell are neighbours; a cell holding `min_samples` points is all
//! core without a distance computed; core cells are joined by a closest-pair test with early
//! exit, through a lock-free union-find so rayon can run every phase in parallel.

use crate::error::{check_coordinates, check_rows, GeometryError, Result};
use rayon::prelude::*;
use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};
use std::sync::atomic::{AtomicU32, Ordering};

/// Label of a point in no cluster.
pub const NOISE: i64 = -1;

/// Cells per axis beyond which cell coordinates could lose integer precision in `f64`.
const MAX_CELLS_PER_AXIS: f64 = (1u64 << 50) as f64;

/// A multiplicative hasher for integer cell keys: the default SipHash costs more than the
/// distance tests it guards.
#[derive(Default)]
struct CellHasher(u64);

impl Hasher for CellHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for b in bytes {
            self.write_u64(u64::from(*b));
        }
    }
    fn write_i64(&mut self, v: i64) {
        self.write_u64(v as u64);
    }
    fn write_u64(&mut self, v: u64) {
        self.0 = (self.0.rotate_left(5) ^ v).wrapping_mul(0x51_7c_c1_b7_27_22_0a_95);
    }
}

type ColumnMap = HashMap<[i64; 2], (u32, u32), BuildHasherDefault<CellHasher>>;

/// Union-find over `u32` ids, safe to use from many threads at once: a root only ever
/// changes by compare-and-swap to a smaller id, so parents point downwards and finds
/// terminate.
struct AtomicUnionFind {
    parent: Vec<AtomicU32>,
}

impl AtomicUnionFind {
    fn new(n: usize) -> Self {
        AtomicUnionFind {
            parent: (0..n as u32).map(AtomicU32::new).collect(),
        }
    }

    fn find(&self, mut x: u32) -> u32 {
        loop {
            let p = self.parent[x as usize].load(Ordering::Relaxed);
            if p == x {
                return x;
            }
            let gp = self.parent[p as usize].load(Ordering::Relaxed);
            if gp != p {
                // Path halving; losing the race only leaves a longer path.
                let _ = self.parent[x as usize].compare_exchange(
                    p,
                    gp,
                    Ordering::Relaxed,
                    Ordering::Relaxed,
                );
            }
            x = gp;
        }
    }

    fn union(&self, a: u32, b: u32) {
        loop {
            let ra = self.find(a);
            let rb = self.find(b);
            if ra == rb {
                return;
            }
            let (hi, lo) = if ra > rb { (ra, rb) } else { (rb, ra) };
            if self.parent[hi as usize]
                .compare_exchange(hi, lo, Ordering::AcqRel, Ordering::Relaxed)
                .is_ok()
            {
                return;
            }
        }
    }
}

#[inline]
fn dist2(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    let dx = a[0] - b[0];
    let dy = a[1] - b[1];
    let dz = a[2] - b[2];
    dx * dx + dy * dy + dz * dz
}

/// The grid: points sorted by cell, cells sorted by key, and each cell's neighbour cells.
struct Grid {
    /// Coordinates in cell order.
    pts: Vec<[f64; 3]>,
    /// Original index of each sorted point.
    orig: Vec<u32>,
    /// Cell `c` holds sorted points `start[c]..start[c + 1]`.
    start: Vec<u32>,
    /// Whether every pair in the cell is within eps, checked on its bounding box (rounding
    /// included), so the shortcuts below never trust geometry alone.
    tight: Vec<bool>,
    /// Cell `c`'s neighbour cells (itself included) are `nbrs[nbr_start[c]..nbr_start[c + 1]]`.
    nbr_start: Vec<u32>,
    nbrs: Vec<u32>,
}

impl Grid {
    fn cell(&self, c: u32) -> std::ops::Range<usize> {
        self.start[c as usize] as usize..self.start[c as usize + 1] as usize
    }

    fn neighbours(&self, c: usize) -> &[u32] {
        &self.nbrs[self.nbr_start[c] as usize..self.nbr_start[c + 1] as usize]
    }

    fn build(points: &[f64], n: usize, eps: f64, eps2: f64) -> Result<Grid> {
        // Slightly under eps / sqrt(3) so a cell's diagonal stays within eps despite rounding;
        // `tight` below still checks it.
        let side = eps / 3f64.sqrt() * (1.0 - 1e-9);
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for p in points.chunks_exact(3) {
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        for k in 0..3 {
            if (hi[k] - lo[k]) / side > MAX_CELLS_PER_AXIS {
                return Err(GeometryError::range(
                    "eps",
                    format!(
                        "is too small for the extent of points: {eps} against a span of {} \
                         (more than 2^50 grid cells per axis)",
                        hi[k] - lo[k]
                    ),
                ));
            }
        }
        let keys: Vec<[i64; 3]> = points
            .par_chunks_exact(3)
            .map(|p| {
                [
                    ((p[0] - lo[0]) / side).floor() as i64,
                    ((p[1] - lo[1]) / side).floor() as i64,
                    ((p[2] - lo[2]) / side).floor() as i64,
                ]
            })
            .collect();
        let mut order: Vec<u32> = (0..n as u32).collect();
        order.par_sort_unstable_by_key(|&i| (keys[i as usize], i));

        let pts: Vec<[f64; 3]> = order
            .par_iter()
            .map(|&i| {
                let i = 3 * i as usize;
                [points[i], points[i + 1], points[i + 2]]
            })
            .collect();

        let mut start = Vec::new();
        let mut cell_keys: Vec<[i64; 3]> = Vec::new();
        for (s, &i) in order.iter().enumerate() {
            let k = keys[i as usize];
            if cell_keys.last() != Some(&k) {
                cell_keys.push(k);
                start.push(s as u32);
            }
        }
        start.push(n as u32);
        let n_cells = cell_keys.len();

        // Cells are sorted by (x, y, z): each (x, y) column is one contiguous run.
        let mut columns = ColumnMap::default();
        let mut c = 0;
        while c < n_cells {
            let col = [cell_keys[c][0], cell_keys[c][1]];
            let mut e = c + 1;
            while e < n_cells && cell_keys[e][0] == col[0] && cell_keys[e][1] == col[1] {
                e += 1;
            }
            columns.insert(col, (c as u32, e as u32));
            c = e;
        }

        let tight: Vec<bool> = (0..n_cells)
            .into_par_iter()
            .map(|c| {
                let cell = &pts[start[c] as usize..start[c + 1] as usize];
                let mut lo = cell[0];
                let mut hi = cell[0];
                for p in cell {
                    for k in 0..3 {
                        lo[k] = lo[k].min(p[k]);
                        hi[k] = hi[k].max(p[k]);
                    }
                }
                // Rounded subtraction, squaring and addition are monotone, so no pair in the
                // cell can have a larger rounded distance than its bounding box's diagonal.
                dist2(&hi, &lo) <= eps2
            })
            .collect();

        let lists: Vec<Vec<u32>> = (0..n_cells)
            .into_par_iter()
            .map(|c| {
                let [x, y, z] = cell_keys[c];
                let mut out = Vec::new();
                for dx in -2..=2 {
                    for dy in -2..=2 {
                        if let Some(&(s, e)) = columns.get(&[x + dx, y + dy]) {
                            let col = &cell_keys[s as usize..e as usize];
                            let from = col.partition_point(|k| k[2] < z - 2);
                            for (j, k) in col[from..].iter().enumerate() {
                                if k[2] > z + 2 {
                                    break;
                                }
                                out.push(s + (from + j) as u32);
                            }
                        }
                    }
                }
                out
            })
            .collect();
        let mut nbr_start = Vec::with_capacity(n_cells + 1);
        let mut nbrs = Vec::with_capacity(lists.iter().map(Vec::len).sum());
        nbr_start.push(0u32);
        for l in &lists {
            nbrs.extend_from_slice(l);
            nbr_start.push(nbrs.len() as u32);
        }
        Ok(Grid {
            pts,
            orig: order,
            start,
            tight,
            nbr_start,
            nbrs,
        })
    }
}

fn validate(points: &[f64], eps: f64, min_samples: usize) -> Result<usize> {
    if !eps.is_finite() || eps <= 0.0 {
        return Err(GeometryError::range(
            "eps",
            format!("must be finite and > 0, got {eps}"),
        ));
    }
    if min_samples < 1 {
        return Err(GeometryError::range(
            "min_samples",
            format!("must be >= 1, got {min_samples}"),
        ));
    }
    let n = check_rows("points", points, 3)?;
    if n >= u32::MAX as usize {
        return Err(GeometryError::range(
            "points",
            format!("must hold fewer than 2^32 - 1 points, got {n}"),
        ));
    }
    check_coordinates("points", points)?;
    Ok(n)
}

/// Clusters `points` (rows of `[x, y, z]`): one label per point, [`NOISE`] (-1) for noise and
/// `0..K` for clusters, equal to `sklearn.cluster.DBSCAN(eps=eps, min_samples=min_samples)`.
pub fn dbscan(points: &[f64], eps: f64, min_samples: usize) -> Result<Vec<i64>> {
    let n = validate(points, eps, min_samples)?;
    if n == 0 {
        return Ok(Vec::new());
    }
    let eps2 = eps * eps;
    let g = Grid::build(points, n, eps, eps2)?;
    let n_cells = g.start.len() - 1;

    // Core points, cell by cell.
    let core_per_cell: Vec<Vec<bool>> = (0..n_cells)
        .into_par_iter()
        .map(|c| {
            let range = g.cell(c as u32);
            if g.tight[c] && range.len() >= min_samples {
                return vec![true; range.len()];
            }
            range
                .map(|i| {
                    let p = &g.pts[i];
                    let mut count = 0usize;
                    for &nb in g.neighbours(c) {
                        if nb as usize == c && g.tight[c] {
                            count += g.cell(nb).len();
                        } else {
                            count += g.pts[g.cell(nb)]
                                .iter()
                                .filter(|q| dist2(p, q) <= eps2)
                                .count();
                        }
                        if count >= min_samples {
                            return true;
                        }
                    }
                    false
                })
                .collect()
        })
        .collect();
    let core: Vec<bool> = core_per_cell.into_iter().flatten().collect();
    let has_core: Vec<bool> = (0..n_cells)
        .map(|c| core[g.cell(c as u32)].iter().any(|&b| b))
        .collect();

    // Connect core points: within a cell, then across neighbouring cells.
    let uf = AtomicUnionFind::new(n);
    (0..n_cells).into_par_iter().for_each(|c| {
        if !has_core[c] {
            return;
        }
        let cores: Vec<usize> = g.cell(c as u32).filter(|&i| core[i]).collect();
        if g.tight[c] {
            for &i in &cores[1..] {
                uf.union(cores[0] as u32, i as u32);
            }
        } else {
            for (a, &i) in cores.iter().enumerate() {
                for &j in &cores[a + 1..] {
                    if dist2(&g.pts[i], &g.pts[j]) <= eps2 {
                        uf.union(i as u32, j as u32);
                    }
                }
            }
        }
        for &nb in g.neighbours(c) {
            let nb = nb as usize;
            if nb <= c || !has_core[nb] {
                continue;
            }
            let both_tight = g.tight[c] && g.tight[nb];
            'pairs: for &i in &cores {
                for j in g.cell(nb as u32).filter(|&j| core[j]) {
                    if uf.find(i as u32) == uf.find(j as u32) {
                        if both_tight {
                            break 'pairs;
                        }
                        continue;
                    }
                    if dist2(&g.pts[i], &g.pts[j]) <= eps2 {
                        uf.union(i as u32, j as u32);
                        if both_tight {
                            break 'pairs;
                        }
                    }
                }
            }
        }
    });

    // Number clusters by their lowest original index, as scikit-learn's scan does.
    let mut pos = vec![0u32; n];
    for (s, &o) in g.orig.iter().enumerate() {
        pos[o as usize] = s as u32;
    }
    let mut root_label = vec![NOISE; n];
    let mut sorted_label = vec![NOISE; n];
    let mut next = 0i64;
    for &s in &pos {
        let s = s as usize;
        if core[s] {
            let r = uf.find(s as u32) as usize;
            if root_label[r] == NOISE {
                root_label[r] = next;
                next += 1;
            }
            sorted_label[s] = root_label[r];
        }
    }

    // Border points take the lowest cluster label among the core points in reach.
    let border: Vec<(usize, i64)> = (0..n_cells)
        .into_par_iter()
        .flat_map_iter(|c| {
            let (g, core, sorted_label) = (&g, &core, &sorted_label);
            g.cell(c as u32).filter(|&i| !core[i]).filter_map(move |i| {
                let p = &g.pts[i];
                let mut best = i64::MAX;
                for &nb in g.neighbours(c) {
                    for j in g.cell(nb) {
                        if core[j] && sorted_label[j] < best && dist2(p, &g.pts[j]) <= eps2 {
                            best = sorted_label[j];
                        }
                    }
                }
                (best != i64::MAX).then_some((i, best))
            })
        })
        .collect();
    for (i, l) in border {
        sorted_label[i] = l;
    }

    let mut labels = vec![NOISE; n];
    for (s, &o) in g.orig.iter().enumerate() {
        labels[o as usize] = sorted_label[s];
    }
    Ok(labels)
}

/// The straightforward O(N^2) DBSCAN, a transcription of scikit-learn's algorithm: the
/// oracle for the grid version in tests and benchmarks.
pub fn dbscan_brute_force(points: &[f64], eps: f64, min_samples: usize) -> Result<Vec<i64>> {
    let n = validate(points, eps, min_samples)?;
    let eps2 = eps * eps;
    let p = |i: usize| [points[3 * i], points[3 * i + 1], points[3 * i + 2]];
    let nbhd: Vec<Vec<usize>> = (0..n)
        .map(|i| (0..n).filter(|&j| dist2(&p(i), &p(j)) <= eps2).collect())
        .collect();
    let core: Vec<bool> = nbhd.iter().map(|v| v.len() >= min_samples).collect();
    let mut labels = vec![NOISE; n];
    let mut next = 0;
    for i in 0..n {
        if labels[i] != NOISE || !core[i] {
            continue;
        }
        let mut stack = vec![i];
        while let Some(j) = stack.pop() {
            if labels[j] != NOISE {
                continue;
            }
            labels[j] = next;
            if core[j] {
                stack.extend(nbhd[j].iter().filter(|&&k| labels[k] == NOISE));
            }
        }
        next += 1;
    }
    Ok(labels)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn flat(p: &[[f64; 3]]) -> Vec<f64> {
        p.iter().flatten().copied().collect()
    }

    #[test]
    fn empty_input_gives_no_labels() {
        assert!(dbscan(&[], 0.1, 5).unwrap().is_empty());
    }

    #[test]
    fn two_blobs_and_an_outlier() {
        let mut p = Vec::new();
        for i in 0..5 {
            p.push([0.01 * i as f64, 0.0, 0.0]);
            p.push([5.0 + 0.01 * i as f64, 0.0, 0.0]);
        }
        p.push([10.0, 10.0, 10.0]);
        let l = dbscan(&flat(&p), 0.05, 3).unwrap();
        assert_eq!(l, vec![0, 1, 0, 1, 0, 1, 0, 1, 0, 1, -1]);
    }

    #[test]
    fn min_samples_one_makes_every_point_core() {
        let p = flat(&[[0.0; 3], [1.0, 0.0, 0.0], [1.05, 0.0, 0.0]]);
        assert_eq!(dbscan(&p, 0.1, 1).unwrap(), vec![0, 1, 1]);
    }

    #[test]
    fn duplicates_count_as_neighbours() {
        let p = flat(&[[1.0; 3]; 4]);
        assert_eq!(dbscan(&p, 1e-6, 4).unwrap(), vec![0; 4]);
        assert_eq!(dbscan(&p, 1e-6, 5).unwrap(), vec![-1; 4]);
    }

    #[test]
    fn neighbour_at_exactly_eps_counts() {
        let p = flat(&[[0.0; 3], [0.5, 0.0, 0.0]]);
        assert_eq!(dbscan(&p, 0.5, 2).unwrap(), vec![0, 0]);
    }

    #[test]
    fn border_point_joins_lowest_cluster() {
        // Two dense chains; the point between them reaches a core point of each but is not
        // core itself. The right chain holds the lowest indices, so it is cluster 0 and the
        // border point joins it.
        let mut p: Vec<[f64; 3]> = (0..5).map(|i| [0.6 + 0.05 * i as f64, 0.0, 0.0]).collect();
        p.push([0.4, 0.0, 0.0]);
        p.extend((0..5).map(|i| [0.05 * i as f64, 0.0, 0.0]));
        let p = flat(&p);
        let grid = dbscan(&p, 0.2, 5).unwrap();
        assert_eq!(grid, dbscan_brute_force(&p, 0.2, 5).unwrap());
        assert_eq!(grid, vec![0, 0, 0, 0, 0, 0, 1, 1, 1, 1, 1]);
    }

    #[test]
    fn one_huge_cluster() {
        let p: Vec<f64> = (0..20_000)
            .flat_map(|i| [(i % 100) as f64 * 0.01, (i / 100) as f64 * 0.01, 0.0])
            .collect();
        let l = dbscan(&p, 0.015, 5).unwrap();
        assert!(l.iter().all(|&x| x == 0));
    }

    #[test]
    fn bad_parameters_are_rejected() {
        let p = [0.0; 3];
        assert!(dbscan(&p, -1.0, 5)
            .unwrap_err()
            .to_string()
            .starts_with("eps"));
        assert!(dbscan(&p, f64::NAN, 5).is_err());
        assert!(dbscan(&p, 0.0, 5).is_err());
        assert!(dbscan(&p, 0.1, 0)
            .unwrap_err()
            .to_string()
            .starts_with("min_samples"));
        assert!(dbscan(&[0.0, f64::INFINITY, 0.0], 0.1, 1).is_err());
        assert!(dbscan(&[0.0; 4], 0.1, 1).is_err());
        assert!(dbscan(&[0.0, 0.0, 0.0, 1e300, 0.0, 0.0], 1e-300, 1).is_err());
    }

    #[test]
    fn union_find_joins_transitively() {
        let uf = AtomicUnionFind::new(6);
        uf.union(5, 3);
        uf.union(3, 1);
        uf.union(0, 4);
        assert_eq!(uf.find(5), 1);
        assert_eq!(uf.find(4), 0);
        assert_ne!(uf.find(2), uf.find(1));
    }

    fn cloud() -> impl Strategy<Value = Vec<f64>> {
        // Coordinates on a coarse lattice make exact-eps ties and duplicates common.
        prop::collection::vec(
            prop::array::uniform3((0i32..40).prop_map(|v| v as f64 * 0.05)),
            0..150,
        )
        .prop_map(|v| v.into_iter().flatten().collect())
    }

    proptest! {
        #[test]
        fn equals_brute_force(p in cloud(), eps in 0.02f64..0.6, ms in 1usize..8) {
            prop_assert_eq!(dbscan(&p, eps, ms).unwrap(), dbscan_brute_force(&p, eps, ms).unwrap());
        }

        #[test]
        fn equals_brute_force_on_lattice_eps(p in cloud(), k in 1u32..8, ms in 1usize..8) {
            let eps = k as f64 * 0.05;
            prop_assert_eq!(dbscan(&p, eps, ms).unwrap(), dbscan_brute_force(&p, eps, ms).unwrap());
        }

        #[test]
        fn invariant_under_translation_far_from_origin(p in cloud(), ms in 1usize..6) {
            let shifted: Vec<f64> = p.iter().map(|v| v + 1000.125).collect();
            prop_assert_eq!(dbscan(&shifted, 0.13, ms).unwrap(), dbscan_brute_force(&shifted, 0.13, ms).unwrap());
        }
    }
}
