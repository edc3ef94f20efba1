//! Points on the centre line of a link, as the paper rebuilds the mate arm's long links.

use crate::error::{check_coordinates, GeometryError, Result};
use rayon::prelude::*;

/// Samples per link in the paper.
pub const DEFAULT_LINK_SAMPLES: usize = 100;

/// Most samples per link: a million points on one link is already far past any use, and a
/// bound keeps an absurd `n` an error rather than an allocation failure.
pub const MAX_LINK_SAMPLES: usize = 1_000_000;
/// Values below which a batch is filled on the calling thread.
const PAR_MIN_VALUES: usize = 1 << 18;

/// Most samples over a batch of links.
pub const MAX_TOTAL_SAMPLES: usize = 100_000_000;

fn check_count(n: usize) -> Result<()> {
    if !(2..=MAX_LINK_SAMPLES).contains(&n) {
        return Err(GeometryError::range(
            "n",
            format!("must be in 2..={MAX_LINK_SAMPLES} (both endpoints included), got {n}"),
        ));
    }
    Ok(())
}

fn fill_link(start: &[f64], end: &[f64], out: &mut [f64]) {
    let n = out.len() / 3;
    let last = (n - 1) as f64;
    for (i, p) in out.chunks_exact_mut(3).enumerate() {
        // Interpolating from both ends makes the last sample exactly `end`, not end + rounding.
        let t = i as f64 / last;
        for k in 0..3 {
            p[k] = (1.0 - t) * start[k] + t * end[k];
        }
    }
}

/// `n` points uniformly spaced from `start` to `end`, both included: rows of `[x, y, z]`.
pub fn sample_link(start: [f64; 3], end: [f64; 3], n: usize) -> Result<Vec<f64>> {
    check_count(n)?;
    check_coordinates("start", &start)?;
    check_coordinates("end", &end)?;
    let mut out = vec![0.0; 3 * n];
    fill_link(&start, &end, &mut out);
    Ok(out)
}

/// [`sample_link`] for many links: `starts` and `ends` are rows of `[x, y, z]` (L rows each);
/// the result is L blocks of `n` rows, link by link.
pub fn sample_links(starts: &[f64], ends: &[f64], n: usize) -> Result<Vec<f64>> {
    check_count(n)?;
    if starts.len() != ends.len() || !starts.len().is_multiple_of(3) {
        return Err(GeometryError::range(
            "ends",
            format!(
                "must have the same (L, 3) shape as starts: {} values against {}",
                ends.len(),
                starts.len()
            ),
        ));
    }
    if (starts.len() / 3).saturating_mul(n) > MAX_TOTAL_SAMPLES {
        return Err(GeometryError::range(
            "n",
            format!(
                "times the {} links must be at most {MAX_TOTAL_SAMPLES} samples, got n = {n}",
                starts.len() / 3
            ),
        ));
    }
    check_coordinates("starts", starts)?;
    check_coordinates("ends", ends)?;
    let mut out = vec![0.0; starts.len() * n];
    // A few links (the env's two per step) take microseconds: waking rayon's sleeping
    // threads would take a hundred times longer.
    if out.len() < PAR_MIN_VALUES {
        out.chunks_mut(3 * n)
            .zip(starts.chunks(3).zip(ends.chunks(3)))
            .for_each(|(block, (s, e))| fill_link(s, e, block));
    } else {
        out.par_chunks_mut(3 * n)
            .zip(starts.par_chunks(3).zip(ends.par_chunks(3)))
            .for_each(|(block, (s, e))| fill_link(s, e, block));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn endpoints_included_and_spacing_uniform() {
        let pts = sample_link([0.0, 0.0, 0.0], [0.0, 0.0, 0.99], 100).unwrap();
        assert_eq!(pts.len(), 300);
        assert_eq!(&pts[..3], &[0.0, 0.0, 0.0]);
        assert_eq!(&pts[297..], &[0.0, 0.0, 0.99]);
        for i in 0..100 {
            assert!((pts[3 * i + 2] - 0.01 * i as f64).abs() < 1e-12);
        }
    }

    #[test]
    fn degenerate_and_bad_counts() {
        let pts = sample_link([1.0, 2.0, 3.0], [1.0, 2.0, 3.0], 2).unwrap();
        assert_eq!(pts, vec![1.0, 2.0, 3.0, 1.0, 2.0, 3.0]);
        assert!(sample_link([0.0; 3], [1.0; 3], 1).is_err());
        assert!(sample_link([0.0; 3], [1.0; 3], 1 << 61).is_err());
        assert!(sample_links(&[0.0; 3000], &[1.0; 3000], 200_000).is_err());
        assert!(sample_link([0.0; 3], [f64::NAN, 0.0, 0.0], 5).is_err());
        assert!(sample_links(&[0.0; 6], &[0.0; 3], 5).is_err());
    }

    proptest! {
        #[test]
        fn batched_equals_single(
            links in prop::collection::vec((prop::array::uniform3(-3.0f64..3.0), prop::array::uniform3(-3.0f64..3.0)), 0..6),
            n in prop::sample::select(vec![2usize, 3, 17, 100, PAR_MIN_VALUES / 6 + 1]),
        ) {
            let starts: Vec<f64> = links.iter().flat_map(|l| l.0).collect();
            let ends: Vec<f64> = links.iter().flat_map(|l| l.1).collect();
            let batch = sample_links(&starts, &ends, n).unwrap();
            for (i, (s, e)) in links.iter().enumerate() {
                let single = sample_link(*s, *e, n).unwrap();
                prop_assert_eq!(&batch[3 * n * i..3 * n * (i + 1)], &single[..]);
            }
        }
    }
}
