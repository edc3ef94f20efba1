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
