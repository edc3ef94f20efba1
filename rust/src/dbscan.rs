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
//! exit, through a lock-free union-find so rayon can run every phase in parallel. Cell
//! bounding boxes prune whole cells out of (or into) a neighbourhood before any point is
//! compared, and touching cells are joined before farther ones, so that most far pairs are
//! found already connected.

use crate::error::{check_coordinates, check_rows, GeometryError, Result};
use crate::simd::{detect_simd, Simd};
use rayon::prelude::*;
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::Mutex;

/// Label of a point in no cluster.
pub const NOISE: i64 = -1;

/// Cells per axis at most: a linear cell key then fits 96 bits, leaving 32 for the point
/// index in one `u128` sort key.
const MAX_CELLS_PER_AXIS: f64 = ((1u64 << 32) - 8) as f64;

/// An unsigned integer wide enough for `cell key << 32 | point index`: `u64` when the grid
/// has fewer than 2^32 cells (the usual case, and the fast one), `u128` otherwise.
trait SortKey:
    Copy
    + Ord
    + Send
    + Sync
    + std::ops::Add<Output = Self>
    + std::ops::Sub<Output = Self>
    + std::ops::Mul<Output = Self>
    + std::ops::Shl<u32, Output = Self>
    + std::ops::Shr<u32, Output = Self>
    + std::ops::BitOr<Output = Self>
{
    fn of(v: u64) -> Self;
    fn low32(self) -> u32;
    fn sentinel() -> Self;
    /// Sorts `keys`, made in point-index order, so that equal cells keep that order;
    /// `spare` is scratch space.
    fn sort(keys: &mut Vec<Self>, spare: &mut Vec<Self>);
    /// Lists a run of cells' neighbours (see [`sweep_cells`]) with the widest loop `simd`
    /// allows for this key type.
    fn sweep(_simd: Simd, sweep: Sweep<'_, Self>, nbrs: &mut Vec<u32>, ends: &mut [u32]) {
        sweep_cells(sweep, nbrs, ends, step_scalar);
    }
}

impl SortKey for u64 {
    fn of(v: u64) -> Self {
        v
    }
    /// Above every cell key (those are below 2^32) and positive as an `i64`, for AVX2's
    /// signed compares.
    fn sentinel() -> Self {
        i64::MAX as u64
    }
    fn low32(self) -> u32 {
        self as u32
    }
    fn sort(keys: &mut Vec<Self>, spare: &mut Vec<Self>) {
        radix_sort_cells(keys, spare);
    }
    fn sweep(simd: Simd, sweep: Sweep<'_, Self>, nbrs: &mut Vec<u32>, ends: &mut [u32]) {
        match simd {
            // SAFETY: `simd` is a level `detect_simd` found on this CPU (AVX-512 implies
            // AVX2).
            #[cfg(target_arch = "x86_64")]
            Simd::Avx2 | Simd::Avx512 => unsafe { sweep_avx2(sweep, nbrs, ends) },
            _ => sweep_cells(sweep, nbrs, ends, step_scalar),
        }
    }
}

impl SortKey for u128 {
    fn of(v: u64) -> Self {
        u128::from(v)
    }
    fn sentinel() -> Self {
        u128::MAX
    }
    fn low32(self) -> u32 {
        self as u32
    }
    fn sort(keys: &mut Vec<Self>, _: &mut Vec<Self>) {
        keys.par_sort_unstable();
    }
}

/// Sorts `cell key << 32 | point index` keys, made in index order, by cell key: a stable
/// least-significant-digit radix sort over only the bits the largest cell key uses (about
/// 20 for a depth-camera cloud: two passes), all histograms counted in one read, where a
/// comparison sort makes about log2(N) passes.
fn radix_sort_cells(keys: &mut Vec<u64>, spare: &mut Vec<u64>) {
    let top = keys.iter().fold(0, |m, &k| m.max(k >> 32));
    let bits = 64 - top.leading_zeros();
    let passes = bits.div_ceil(RADIX_BITS);
    if passes == 0 {
        return;
    }
    let width = bits.div_ceil(passes);
    let mask = (1u64 << width) - 1;
    let mut counts = vec![[0u32; 1 << RADIX_BITS]; passes as usize];
    for &k in keys.iter() {
        for (p, count) in counts.iter_mut().enumerate() {
            count[((k >> (32 + p as u32 * width)) & mask) as usize] += 1;
        }
    }
    spare.resize(keys.len(), 0);
    for (p, count) in counts.iter_mut().enumerate() {
        let mut sum = 0;
        for c in count.iter_mut() {
            (*c, sum) = (sum, sum + *c);
        }
        let shift = 32 + p as u32 * width;
        for &k in keys.iter() {
            let slot = &mut count[((k >> shift) & mask) as usize];
            spare[*slot as usize] = k;
            *slot += 1;
        }
        std::mem::swap(keys, spare);
    }
}

/// Bits of the cell key sorted per radix pass at most: 2048 counters stay in L1.
const RADIX_BITS: u32 = 11;

/// Cells per rayon task when building neighbour lists.
const CELL_CHUNK: usize = 1024;

/// Relative slack on box-distance pruning: a box test only ever skips work when rounding
/// cannot make the skipped pairs' own distance tests come out the other way.
const PRUNE_SLACK: f64 = 1e-12;

/// Union-find over `u32` ids, safe to use from many threads at once: a root only ever
/// changes by compare-and-swap to a smaller id, so parents point downwards and finds
/// terminate.
struct AtomicUnionFind<'a> {
    parent: &'a [AtomicU32],
}

impl<'a> AtomicUnionFind<'a> {
    /// `n` singletons in `parent`'s storage.
    fn new(parent: &'a mut Vec<AtomicU32>, n: usize) -> Self {
        parent.clear();
        parent.par_extend((0..n as u32).into_par_iter().map(AtomicU32::new));
        AtomicUnionFind { parent }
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

/// The larger of two numbers that are not NaN (inputs are checked finite): one `maxsd`,
/// where `f64::max`'s NaN handling costs a compare and a blend more, in the box tests that
/// run for every point against every neighbour cell.
#[inline]
fn larger(a: f64, b: f64) -> f64 {
    if a > b {
        a
    } else {
        b
    }
}

/// Axis-aligned bounding box of a cell's points.
#[derive(Clone, Copy)]
struct Aabb {
    lo: [f64; 3],
    hi: [f64; 3],
}

impl Aabb {
    fn of(pts: &[[f64; 3]]) -> Aabb {
        let mut b = Aabb {
            lo: pts[0],
            hi: pts[0],
        };
        for p in pts {
            for (k, v) in p.iter().enumerate() {
                b.lo[k] = b.lo[k].min(*v);
                b.hi[k] = b.hi[k].max(*v);
            }
        }
        b
    }

    /// Squared distance from `p` to the box (0 inside).
    fn min_d2(&self, p: &[f64; 3]) -> f64 {
        (0..3)
            .map(|k| larger(larger(self.lo[k] - p[k], p[k] - self.hi[k]), 0.0).powi(2))
            .sum()
    }

    /// Squared distance from `p` to the farthest corner of the box.
    fn max_d2(&self, p: &[f64; 3]) -> f64 {
        (0..3)
            .map(|k| larger((p[k] - self.lo[k]).abs(), (self.hi[k] - p[k]).abs()).powi(2))
            .sum()
    }

    /// Squared distance between two boxes (0 when they overlap).
    fn gap_d2(&self, o: &Aabb) -> f64 {
        (0..3)
            .map(|k| larger(larger(o.lo[k] - self.hi[k], self.lo[k] - o.hi[k]), 0.0).powi(2))
            .sum()
    }
}

/// Where the grid lies: its origin, cell side and cells per axis (2 of padding each side).
struct Frame {
    lo: [f64; 3],
    side: f64,
    dims: [u64; 3],
}

impl Frame {
    /// The cell of one of the points the frame was fitted to: at or above `lo`, so the
    /// truncating cast is the floor (`f64::floor` is a libm call on baseline x86-64).
    fn cell_of(&self, p: &[f64]) -> [i64; 3] {
        std::array::from_fn(|k| ((p[k] - self.lo[k]) / self.side) as i64 + 2)
    }
}

/// The grid: points sorted by cell, cells sorted by key, and each cell's neighbour cells.
/// Rebuilt in place by each call, so its buffers keep their pages between calls.
#[derive(Default)]
struct Grid {
    /// Coordinates in cell order.
    pts: Vec<[f64; 3]>,
    /// Original index of each sorted point.
    orig: Vec<u32>,
    /// Cell `c` holds sorted points `start[c]..start[c + 1]`.
    start: Vec<u32>,
    /// Integer coordinates of each cell.
    coords: Vec<[i64; 3]>,
    boxes: Vec<Aabb>,
    /// Whether every pair in the cell is within eps, checked on its bounding box (rounding
    /// included), so the shortcuts below never trust geometry alone.
    tight: Vec<bool>,
    /// Neighbour cells (itself included) of each run of [`CELL_CHUNK`] cells, one list per
    /// run as its rayon task wrote it: cell `c`'s are `lists[c / CELL_CHUNK]` up to
    /// `nbr_end[c]`, from the end of the previous cell of its run.
    lists: Vec<Vec<u32>>,
    nbr_end: Vec<u32>,
    /// Sort keys (`cell key << 32 | point index`) and their radix-sort partner, for grids
    /// of fewer than 2^32 cells.
    keys: Vec<u64>,
    spare: Vec<u64>,
    /// Each cell's key, then eight sentinels above every real one.
    cell_keys: Vec<u64>,
}

impl Grid {
    fn cell(&self, c: u32) -> std::ops::Range<usize> {
        self.start[c as usize] as usize..self.start[c as usize + 1] as usize
    }

    fn neighbours(&self, c: usize) -> &[u32] {
        let begin = if c.is_multiple_of(CELL_CHUNK) {
            0
        } else {
            self.nbr_end[c - 1] as usize
        };
        &self.lists[c / CELL_CHUNK][begin..self.nbr_end[c] as usize]
    }

    /// Whether two cells touch (offsets of at most one cell on every axis).
    fn touching(&self, a: usize, b: usize) -> bool {
        (0..3).all(|k| (self.coords[a][k] - self.coords[b][k]).abs() <= 1)
    }

    fn build(&mut self, simd: Simd, points: &[f64], n: usize, eps: f64, eps2: f64) -> Result<()> {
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
        // Cell coordinates start at 2, so every neighbour offset of -2..=2 stays >= 0 and the
        // linear key of a neighbour is the cell's key plus a constant.
        let mut dims = [0u64; 3];
        for k in 0..3 {
            let cells = (hi[k] - lo[k]) / side;
            if cells > MAX_CELLS_PER_AXIS {
                return Err(GeometryError::range(
                    "eps",
                    format!(
                        "is too small for the extent of points: {eps} against a span of {} \
                         (more than 2^32 grid cells per axis)",
                        hi[k] - lo[k]
                    ),
                ));
            }
            dims[k] = cells.floor() as u64 + 5;
        }
        let total = dims.iter().fold(1u128, |a, &d| a * u128::from(d));
        let frame = Frame { lo, side, dims };
        if total < 1 << 32 {
            let mut bufs = (
                std::mem::take(&mut self.keys),
                std::mem::take(&mut self.spare),
                std::mem::take(&mut self.cell_keys),
            );
            self.build_keyed::<u64>(simd, points, n, eps2, &frame, &mut bufs);
            (self.keys, self.spare, self.cell_keys) = bufs;
        } else {
            self.build_keyed::<u128>(simd, points, n, eps2, &frame, &mut Default::default());
        }
        Ok(())
    }

    fn build_keyed<K: SortKey>(
        &mut self,
        simd: Simd,
        points: &[f64],
        n: usize,
        eps2: f64,
        f: &Frame,
        (keys, spare, padded): &mut (Vec<K>, Vec<K>, Vec<K>),
    ) {
        let dims = f.dims.map(K::of);
        let linear = |c: [i64; 3]| -> K {
            (K::of(c[0] as u64) * dims[1] + K::of(c[1] as u64)) * dims[2] + K::of(c[2] as u64)
        };
        keys.clear();
        keys.par_extend(
            points
                .par_chunks_exact(3)
                .enumerate()
                .map(|(i, p)| linear(f.cell_of(p)) << 32 | K::of(i as u64)),
        );
        K::sort(keys, spare);
        let keys = &keys[..];

        self.orig.clear();
        self.orig.par_extend(keys.par_iter().map(|&k| k.low32()));
        self.pts.clear();
        self.pts.par_extend(self.orig.par_iter().map(|&i| {
            let i = 3 * i as usize;
            [points[i], points[i + 1], points[i + 2]]
        }));
        self.start.clear();
        self.start.extend(
            (0..n)
                .filter(|&s| s == 0 || keys[s] >> 32 != keys[s - 1] >> 32)
                .map(|s| s as u32),
        );
        padded.clear();
        padded.extend(self.start.iter().map(|&s| keys[s as usize] >> 32));
        self.start.push(n as u32);
        let n_cells = padded.len();
        let (pts, start) = (&self.pts, &self.start);

        self.coords.clear();
        self.coords.extend(
            start[..n_cells]
                .iter()
                .map(|&s| f.cell_of(&pts[s as usize])),
        );
        self.boxes.clear();
        self.boxes.par_extend(
            (0..n_cells)
                .into_par_iter()
                .map(|c| Aabb::of(&pts[start[c] as usize..start[c + 1] as usize])),
        );
        // Rounded subtraction, squaring and addition are monotone, so no pair in the cell can
        // have a larger rounded distance than its bounding box's diagonal.
        self.tight.clear();
        self.tight
            .extend(self.boxes.iter().map(|b| dist2(&b.hi, &b.lo) <= eps2));

        // Neighbour lists (see `sweep_cells`), a run of cells per rayon task.
        let offsets: Vec<K> = (0..5u64)
            .flat_map(|dx| (0..5u64).map(move |dy| (dx, dy)))
            .map(|(dx, dy)| (K::of(dx) * dims[1] + K::of(dy)) * dims[2])
            .collect();
        let two = K::of(2);
        let back = (two * dims[1] + two) * dims[2] + two;
        // Sentinel keys above every real one end each look-ahead without a bounds test.
        padded.extend([K::sentinel(); 8]);
        let padded = &padded[..];
        self.lists
            .resize_with(n_cells.div_ceil(CELL_CHUNK), Vec::new);
        self.nbr_end.resize(n_cells, 0);
        self.lists
            .par_iter_mut()
            .zip(self.nbr_end.par_chunks_mut(CELL_CHUNK))
            .enumerate()
            .for_each(|(chunk, (nbrs, ends))| {
                let sweep = (padded, n_cells, &offsets[..], back, chunk * CELL_CHUNK);
                K::sweep(simd, sweep, nbrs, ends);
            });
    }

    /// Whether sorted point `i` of cell `c` has `min_samples` neighbours.
    fn is_core(&self, c: usize, i: usize, eps2: f64, min_samples: usize) -> bool {
        let p = &self.pts[i];
        let mut count = 0usize;
        for &nb in self.neighbours(c) {
            let b = &self.boxes[nb as usize];
            if b.min_d2(p) > eps2 * (1.0 + PRUNE_SLACK) {
                continue;
            }
            let cell = self.cell(nb);
            if (nb as usize == c && self.tight[c]) || b.max_d2(p) <= eps2 * (1.0 - PRUNE_SLACK) {
                count += cell.len();
            } else {
                count += self.pts[cell]
                    .iter()
                    .filter(|q| dist2(p, q) <= eps2)
                    .count();
            }
            if count >= min_samples {
                return true;
            }
        }
        false
    }
}

/// What [`sweep_cells`] reads: the cell keys followed by 8 sentinels, the number of real
/// cells, the 25 column offsets, the offset of the (-2, -2, -2) neighbour and the first
/// cell of the run.
type Sweep<'a, K> = (&'a [K], usize, &'a [K], K, usize);

/// Lists the neighbour cells of the run of cells from `first` (one per entry of `ends`)
/// into `nbrs`, by a merge sweep per offset: a neighbour column's key window is the cell's
/// key plus a constant, so one cursor per offset only moves forward. `step` moves a cursor
/// to its window and counts the window's cells ([`step_scalar`]).
#[inline(always)]
fn sweep_cells<K: SortKey>(
    (padded, n_cells, offsets, back, first): Sweep<'_, K>,
    nbrs: &mut Vec<u32>,
    ends: &mut [u32],
    step: impl Fn(&[K], &mut usize, K, &mut [u32; 5]) -> usize,
) {
    let cell_keys = &padded[..n_cells];
    let mut cursors: Vec<usize> = offsets
        .iter()
        .map(|&o| cell_keys.partition_point(|&k| k < padded[first] - back + o))
        .collect();
    nbrs.clear();
    // Every window writes 5 slots, so 125 hold a cell's list before its count is known.
    let mut found = [0u32; 125];
    for (c, end) in (first..).zip(ends.iter_mut()) {
        let mut len = 0;
        // The key of the cell at offset (-2, -2, -2), which exists: coordinates start at 2.
        let corner = padded[c] - back;
        for (cur, &o) in cursors.iter_mut().zip(offsets) {
            let slots: &mut [u32; 5] = (&mut found[len..len + 5]).try_into().unwrap();
            len += step(padded, cur, corner + o, slots);
        }
        nbrs.extend_from_slice(&found[..len]);
        *end = nbrs.len() as u32;
    }
}

/// Moves `cur` to the first key at or above `lo` and counts the window's keys, those of
/// `lo..=lo + 4` (at most 5, consecutive from `cur`); writes the indices `cur..cur + 5` to
/// `slots` whatever the count. A cursor moves a few cells per cell (one as its window slides
/// up a column, a window's worth to the next column): it steps over the keys below `lo`
/// among the next 8 by counting them, on again only if all 8 were, instead of a branch
/// per step, which mispredicted; the window is counted without a branch too, on fixed-size
/// views, so no slot is bounds-checked.
#[inline(always)]
fn step_scalar<K: SortKey>(padded: &[K], cur: &mut usize, lo: K, slots: &mut [u32; 5]) -> usize {
    loop {
        let ahead: &[K; 8] = padded[*cur..*cur + 8].try_into().unwrap();
        let below = ahead.iter().filter(|&&k| k < lo).count();
        *cur += below;
        if below < 8 {
            break;
        }
    }
    let hi = lo + K::of(4);
    let window: &[K; 5] = padded[*cur..*cur + 5].try_into().unwrap();
    for (i, slot) in slots.iter_mut().enumerate() {
        *slot = (*cur + i) as u32;
    }
    window.iter().filter(|&&k| k <= hi).count()
}

/// [`sweep_cells`] for `u64` keys with [`step_avx2`].
///
/// # Safety
/// The CPU must support AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn sweep_avx2(sweep: Sweep<'_, u64>, nbrs: &mut Vec<u32>, ends: &mut [u32]) {
    // The closure inherits this function's AVX2, so `step_avx2` inlines into it.
    sweep_cells(sweep, nbrs, ends, |p, cur, lo, slots| {
        step_avx2(p, cur, lo, slots)
    })
}

/// [`step_scalar`] in AVX2 registers: the keys below `lo` among the next 8 by two compares
/// and a trailing-one count (the keys are sorted, so they are the first ones; baseline
/// x86-64 has no popcount), the window's keys by one compare and a trailing-zero count,
/// four indices by one store. Keys are below 2^32 and the sentinel below 2^63, so signed
/// compares order them.
#[cfg(target_arch = "x86_64")]
#[inline]
#[target_feature(enable = "avx2")]
fn step_avx2(padded: &[u64], cur: &mut usize, lo: u64, slots: &mut [u32; 5]) -> usize {
    use std::arch::x86_64::*;
    let below_lo = _mm256_set1_epi64x(lo as i64);
    loop {
        let ahead: &[u64; 8] = padded[*cur..*cur + 8].try_into().unwrap();
        // SAFETY: `ahead` holds 8 readable u64: two unaligned loads of 4.
        let below = unsafe {
            let (a, b) = (
                _mm256_loadu_si256(ahead.as_ptr().cast()),
                _mm256_loadu_si256(ahead.as_ptr().add(4).cast()),
            );
            let mask = |k| _mm256_movemask_pd(_mm256_castsi256_pd(_mm256_cmpgt_epi64(below_lo, k)));
            (!(mask(a) | mask(b) << 4)).trailing_zeros() as usize
        };
        *cur += below;
        if below < 8 {
            break;
        }
    }
    let hi = lo + 4;
    let window: &[u64; 5] = padded[*cur..*cur + 5].try_into().unwrap();
    // SAFETY: `window` holds 5 readable u64 and `slots` 5 writable u32; an unaligned load
    // of the first 4 keys and store of the first 4 indices.
    let above = unsafe {
        let keys = _mm256_loadu_si256(window.as_ptr().cast());
        let index = _mm_add_epi32(_mm_set1_epi32(*cur as i32), _mm_setr_epi32(0, 1, 2, 3));
        _mm_storeu_si128(slots.as_mut_ptr().cast(), index);
        let gt = _mm256_cmpgt_epi64(keys, _mm256_set1_epi64x(hi as i64));
        _mm256_movemask_pd(_mm256_castsi256_pd(gt)) as u32
    };
    slots[4] = (*cur + 4) as u32;
    let first4 = (above | 0x10).trailing_zeros() as usize;
    first4 + (first4 >> 2 & usize::from(window[4] <= hi))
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
    let mut ws = WORKSPACES
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .pop()
        .unwrap_or_default();
    // One hand-off to rayon's pool for the whole call: called from outside it, each of the
    // parallel phases below would be injected into the pool and waited for on its own
    // (50 points: 152 us before, 63 us after).
    let labels = if rayon::current_thread_index().is_none() {
        rayon::scope(|_| dbscan_in(&mut ws, points, eps, min_samples))
    } else {
        dbscan_in(&mut ws, points, eps, min_samples)
    };
    if points.len() <= 3 * KEEP_POINTS {
        let mut kept = WORKSPACES.lock().unwrap_or_else(|e| e.into_inner());
        if kept.len() < KEEP_WORKSPACES {
            kept.push(ws);
        }
    }
    labels
}

/// Every buffer of one clustering but its output. Fresh pages cost a fault each on first
/// touch (about 6 us apiece on the 2-core development VM), and a 20k-point call that
/// allocated its buffers anew took 684 faults, a fifth of its time; calls reuse finished
/// calls' workspaces instead.
#[derive(Default)]
struct Workspace {
    grid: Grid,
    core: Vec<bool>,
    has_core: Vec<bool>,
    parent: Vec<AtomicU32>,
    root: Vec<u32>,
    pos: Vec<u32>,
    root_label: Vec<i64>,
    sorted_label: Vec<i64>,
}

/// Workspaces of finished calls, one taken by each running call.
static WORKSPACES: Mutex<Vec<Workspace>> = Mutex::new(Vec::new());
/// Workspaces kept at most: one per Python thread clustering at the same time, usually one.
const KEEP_WORKSPACES: usize = 4;
/// Calls on clouds of at most this many points keep their workspace (about 25 MB of RSS at the
/// bound for a depth-camera cloud); larger clouds free theirs rather than hold on to it.
const KEEP_POINTS: usize = 1 << 18;

fn dbscan_in(ws: &mut Workspace, points: &[f64], eps: f64, min_samples: usize) -> Result<Vec<i64>> {
    let n = validate(points, eps, min_samples)?;
    if n == 0 {
        return Ok(Vec::new());
    }
    let eps2 = eps * eps;
    let Workspace {
        grid: g,
        core,
        has_core,
        parent,
        root,
        pos,
        root_label,
        sorted_label,
    } = ws;
    g.build(detect_simd(), points, n, eps, eps2)?;
    let g = &*g;
    let n_cells = g.start.len() - 1;

    // Core points, in sorted order; a full tight cell is all core without a distance.
    core.clear();
    core.par_extend(
        (0..n_cells)
            .into_par_iter()
            .with_min_len(64)
            .flat_map_iter(|c| {
                let dense = g.tight[c] && g.cell(c as u32).len() >= min_samples;
                g.cell(c as u32)
                    .map(move |i| dense || g.is_core(c, i, eps2, min_samples))
            }),
    );
    let core = &core[..];
    has_core.clear();
    has_core.extend((0..n_cells).map(|c| core[g.cell(c as u32)].iter().any(|&b| b)));
    let has_core = &has_core[..];

    // Connect core points: within each cell, then touching cells, then the farther ones
    // (by then mostly joined already, and skipped on one find).
    let uf = AtomicUnionFind::new(parent, n);
    let cores = |c: usize| g.cell(c as u32).filter(|&i| core[i]);
    (0..n_cells).into_par_iter().for_each(|c| {
        if !has_core[c] {
            return;
        }
        let mut it = cores(c);
        let first = it.next().unwrap_or(0) as u32;
        if g.tight[c] {
            it.for_each(|i| uf.union(first, i as u32));
        } else {
            for i in cores(c) {
                for j in cores(c).filter(|&j| j > i) {
                    if dist2(&g.pts[i], &g.pts[j]) <= eps2 {
                        uf.union(i as u32, j as u32);
                    }
                }
            }
        }
    });
    let join = |c: usize, nb: usize| {
        let both_tight = g.tight[c] && g.tight[nb];
        let (bc, bn) = (&g.boxes[c], &g.boxes[nb]);
        if bc.gap_d2(bn) > eps2 * (1.0 + PRUNE_SLACK) {
            return;
        }
        for i in cores(c) {
            if bn.min_d2(&g.pts[i]) > eps2 * (1.0 + PRUNE_SLACK) {
                continue;
            }
            for j in cores(nb) {
                if uf.find(i as u32) == uf.find(j as u32) {
                    if both_tight {
                        return;
                    }
                    continue;
                }
                if dist2(&g.pts[i], &g.pts[j]) <= eps2 {
                    uf.union(i as u32, j as u32);
                    if both_tight {
                        return;
                    }
                }
            }
        }
    };
    (0..n_cells).into_par_iter().for_each(|c| {
        if has_core[c] {
            for &nb in g.neighbours(c) {
                let nb = nb as usize;
                if nb > c && has_core[nb] && g.touching(c, nb) {
                    join(c, nb);
                }
            }
        }
    });
    // Touching cells have joined most of what will join. A snapshot of each cell's root lets
    // the far pass skip pairs already connected without touching the union-find; a stale
    // snapshot only costs a redundant check, since sets merge and never split.
    root.clear();
    root.par_extend(
        (0..n_cells)
            .into_par_iter()
            .map(|c| cores(c).next().map_or(u32::MAX, |i| uf.find(i as u32))),
    );
    let root = &root[..];
    (0..n_cells).into_par_iter().for_each(|c| {
        if has_core[c] {
            for &nb in g.neighbours(c) {
                let nb = nb as usize;
                let joined = g.tight[c] && g.tight[nb] && root[c] == root[nb];
                if nb > c && has_core[nb] && !joined && !g.touching(c, nb) {
                    join(c, nb);
                }
            }
        }
    });

    // Number clusters by their lowest original index, as scikit-learn's scan does.
    pos.resize(n, 0);
    for (s, &o) in g.orig.iter().enumerate() {
        pos[o as usize] = s as u32;
    }
    root_label.clear();
    root_label.resize(n, NOISE);
    sorted_label.clear();
    sorted_label.resize(n, NOISE);
    let mut next = 0i64;
    for &s in pos.iter() {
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
            let sorted_label = &*sorted_label;
            g.cell(c as u32).filter(|&i| !core[i]).filter_map(move |i| {
                let p = &g.pts[i];
                let mut best = i64::MAX;
                for &nb in g.neighbours(c) {
                    let nb = nb as usize;
                    if !has_core[nb] || g.boxes[nb].min_d2(p) > eps2 * (1.0 + PRUNE_SLACK) {
                        continue;
                    }
                    for j in g.cell(nb as u32) {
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
    use crate::testing::Lcg;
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
    fn every_vector_variant_lists_the_same_neighbours() {
        let mut r = Lcg(3);
        // Dense and sparse grids, and a flat layer (the floor's many single-cell columns).
        let mut flat = r.cloud(3000, 0.0, 2.0);
        flat.iter_mut().skip(2).step_by(3).for_each(|z| *z *= 0.01);
        for (p, eps) in [
            (r.cloud(4000, 0.0, 1.0), 0.03),
            (r.cloud(4000, 0.0, 3.0), 0.2),
            (flat, 0.05),
        ] {
            let n = p.len() / 3;
            let mut scalar = Grid::default();
            scalar.build(Simd::Scalar, &p, n, eps, eps * eps).unwrap();
            assert!(
                scalar.lists.len() > 1,
                "the runs of cells must be exercised"
            );
            for simd in crate::simd::available_simd() {
                let mut g = Grid::default();
                g.build(simd, &p, n, eps, eps * eps).unwrap();
                assert_eq!(g.nbr_end, scalar.nbr_end, "{simd:?} eps {eps}");
                assert_eq!(g.lists, scalar.lists, "{simd:?} eps {eps}");
            }
        }
    }

    #[test]
    fn a_reused_workspace_gives_fresh_results() {
        // Larger clouds leave longer buffers and more neighbour lists behind; each call
        // must read only what it wrote.
        let mut r = Lcg(7);
        let mut cloud = |n: usize, span: f64| r.cloud(n, 0.0, span);
        let mut ws = Workspace::default();
        let far = {
            let mut p = cloud(40, 0.3);
            p.extend([1e6, 0.0, 0.0, 1e6, 0.01, 0.0]);
            p
        };
        for (p, eps, ms) in [
            (cloud(3000, 1.0), 0.08, 4),
            (cloud(200, 1.0), 0.2, 3),
            (far, 0.05, 2),
            (cloud(2500, 2.0), 0.1, 5),
            (Vec::new(), 0.1, 5),
            (cloud(50, 0.5), 0.3, 1),
        ] {
            assert_eq!(
                dbscan_in(&mut ws, &p, eps, ms).unwrap(),
                dbscan_brute_force(&p, eps, ms).unwrap(),
                "{} points, eps {eps}",
                p.len() / 3
            );
        }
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
    fn blobs_far_apart_in_a_sparse_grid() {
        // Blobs 100 m apart at eps 0.05: 600 points in a grid of about 10^9 cells, whose
        // neighbour windows are mostly empty key ranges.
        let mut p = Vec::new();
        for b in 0..6u32 {
            let centre = [
                100.0 * f64::from(b % 2),
                100.0 * f64::from(b / 2),
                0.3 * f64::from(b),
            ];
            for i in 0..100u32 {
                let t = f64::from(i);
                p.extend([
                    centre[0] + 0.013 * (t * 0.37).sin() * f64::from(b + 1),
                    centre[1] + 0.011 * (t * 0.91).cos() * f64::from(b + 1),
                    centre[2] + 0.0007 * t,
                ]);
            }
        }
        for ms in [1, 3, 5, 9] {
            assert_eq!(
                dbscan(&p, 0.05, ms).unwrap(),
                dbscan_brute_force(&p, 0.05, ms).unwrap()
            );
        }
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
        assert!(dbscan(&[0.0, 0.0, 0.0, 1e100, 0.0, 0.0], 1e-90, 1).is_err());
    }

    #[test]
    fn union_find_joins_transitively() {
        let mut parent = Vec::new();
        let uf = AtomicUnionFind::new(&mut parent, 6);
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
