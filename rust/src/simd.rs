//! Which vector unit the kernels may use, detected at run time: the wheel targets baseline
//! x86-64, and the hot loops carry AVX2 / AVX-512 variants of their own.

/// The widest vector unit of this CPU that a kernel has a variant for.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub enum Simd {
    Scalar,
    #[cfg(target_arch = "x86_64")]
    Avx2,
    #[cfg(target_arch = "x86_64")]
    Avx512,
}

/// The best [`Simd`] level of this CPU (the standard library caches the CPUID probe).
pub fn detect_simd() -> Simd {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            return Simd::Avx512;
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            return Simd::Avx2;
        }
    }
    Simd::Scalar
}

/// Every level this CPU supports, lowest first: tests run each variant against the scalar one.
pub fn available_simd() -> Vec<Simd> {
    let mut out = vec![Simd::Scalar];
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") {
            out.push(Simd::Avx2);
        }
        if std::arch::is_x86_feature_detected!("avx512f") {
            out.push(Simd::Avx512);
        }
    }
    out
}

/// AVX-512 helpers shared by the kernels' vector loops.
#[cfg(target_arch = "x86_64")]
pub(crate) mod avx512 {
    use std::arch::x86_64::*;

    /// Loads 8 points stored as rows of x y z (24 f64 from `p`) as three registers.
    ///
    /// # Safety
    /// `p` must be valid for reading 24 f64, on a CPU with AVX-512F.
    #[inline]
    #[target_feature(enable = "avx512f")]
    pub(crate) unsafe fn load8(p: *const f64) -> (__m512d, __m512d, __m512d) {
        // SAFETY: the caller guarantees 24 readable f64 from `p`.
        unsafe {
            (
                _mm512_loadu_pd(p),
                _mm512_loadu_pd(p.add(8)),
                _mm512_loadu_pd(p.add(16)),
            )
        }
    }

    /// Splits 8 rows of x y z held as a = x0 y0 z0 x1 y1 z1 x2 y2, b = z2 x3 .., c = .. z7
    /// into the x, y and z of the 8 points, two permutes each.
    ///
    /// # Safety
    /// Only on a CPU with AVX-512F (callers are themselves compiled for it).
    #[inline]
    #[target_feature(enable = "avx512f")]
    pub(crate) fn deinterleave(a: __m512d, b: __m512d, c: __m512d) -> (__m512d, __m512d, __m512d) {
        let pick = |ab: __m512i, cc: __m512i| {
            _mm512_permutex2var_pd(_mm512_permutex2var_pd(a, ab, b), cc, c)
        };
        (
            pick(
                _mm512_setr_epi64(0, 3, 6, 9, 12, 15, 0, 0),
                _mm512_setr_epi64(0, 1, 2, 3, 4, 5, 10, 13),
            ),
            pick(
                _mm512_setr_epi64(1, 4, 7, 10, 13, 0, 0, 0),
                _mm512_setr_epi64(0, 1, 2, 3, 4, 8, 11, 14),
            ),
            pick(
                _mm512_setr_epi64(2, 5, 8, 11, 14, 0, 0, 0),
                _mm512_setr_epi64(0, 1, 2, 3, 4, 9, 12, 15),
            ),
        )
    }

    /// The inverse of [`deinterleave`]: x, y, z of 8 points back to three registers of rows.
    ///
    /// # Safety
    /// Only on a CPU with AVX-512F (callers are themselves compiled for it).
    #[inline]
    #[target_feature(enable = "avx512f")]
    pub(crate) fn interleave(x: __m512d, y: __m512d, z: __m512d) -> (__m512d, __m512d, __m512d) {
        let place = |xy: __m512i, zz: __m512i| {
            _mm512_permutex2var_pd(_mm512_permutex2var_pd(x, xy, y), zz, z)
        };
        (
            place(
                _mm512_setr_epi64(0, 8, 0, 1, 9, 0, 2, 10),
                _mm512_setr_epi64(0, 1, 8, 3, 4, 9, 6, 7),
            ),
            place(
                _mm512_setr_epi64(0, 3, 11, 0, 4, 12, 0, 5),
                _mm512_setr_epi64(10, 1, 2, 11, 4, 5, 12, 7),
            ),
            place(
                _mm512_setr_epi64(13, 0, 6, 14, 0, 7, 15, 0),
                _mm512_setr_epi64(0, 13, 2, 3, 14, 5, 6, 15),
            ),
        )
    }
}
