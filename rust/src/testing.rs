//! Support shared by the kernels' unit tests.

/// A small deterministic generator (64-bit linear congruential, Knuth's MMIX constants) for
/// seeded random test inputs.
pub(crate) struct Lcg(pub(crate) u64);

impl Lcg {
    /// Uniform in `[0, 1)`.
    pub(crate) fn unit(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in `[lo, hi)`.
    pub(crate) fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }

    /// `n` rows of `[x, y, z]`, every coordinate uniform in `[lo, hi)`.
    pub(crate) fn cloud(&mut self, n: usize, lo: f64, hi: f64) -> Vec<f64> {
        (0..3 * n).map(|_| self.range(lo, hi)).collect()
    }
}
