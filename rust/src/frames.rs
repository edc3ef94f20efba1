//! Rigid frame transforms of point sets.
//!
//! PyBullet writes quaternions as `[x, y, z, w]`, nalgebra as `w + xi + yj + zk`;
//! [`rotation_from_xyzw`] is the only place that converts between them.

use crate::error::{
    check_coordinates, check_finite, check_rows, GeometryError, Result, MAX_COORDINATE,
};
#[cfg(target_arch = "x86_64")]
use crate::simd::avx512;
use crate::simd::{detect_simd, Simd};
use nalgebra::{
    Isometry3, Matrix3, Matrix4, Quaternion, Rotation3, Translation3, UnitQuaternion, Vector3,
};
use rayon::prelude::*;
use std::mem::MaybeUninit;

/// Tolerance on `R^T R = I` and `det R = 1` when a 4x4 matrix is read as a rigid transform.
pub const ORTHONORMAL_TOL: f64 = 1e-6;

/// Clouds below this many points are transformed on the calling thread: a vectorised pass
/// over fewer points takes less time than waking rayon's threads.
const PAR_MIN_POINTS: usize = 65_536;

/// The unit rotation of a PyBullet `[x, y, z, w]` quaternion, normalised.
///
/// Fails on a non-finite or (near-)zero quaternion, which names no rotation.
pub fn rotation_from_xyzw(q: [f64; 4]) -> Result<UnitQuaternion<f64>> {
    check_finite("quaternion", &q)?;
    // Scaling by the largest component first keeps the norm from overflowing.
    let scale = q.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let norm = scale * q.iter().map(|v| (v / scale).powi(2)).sum::<f64>().sqrt();
    if scale == 0.0 || norm < 1e-12 {
        return Err(GeometryError::range(
            "quaternion",
            "must have a non-zero norm, got [0, 0, 0, 0]",
        ));
    }
    let [x, y, z, w] = q.map(|v| v / scale);
    Ok(UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z)))
}

/// The `[x, y, z, w]` quaternion of a rotation, as PyBullet writes it.
pub fn rotation_to_xyzw(r: &UnitQuaternion<f64>) -> [f64; 4] {
    let q = r.quaternion();
    [q.i, q.j, q.k, q.w]
}

/// The transform of a PyBullet pose: `position` and `[x, y, z, w]` orientation.
pub fn isometry_from_pose(position: [f64; 3], quaternion_xyzw: [f64; 4]) -> Result<Isometry3<f64>> {
    check_finite("position", &position)?;
    let rotation = rotation_from_xyzw(quaternion_xyzw)?;
    Ok(Isometry3::from_parts(
        Translation3::new(position[0], position[1], position[2]),
        rotation,
    ))
}

/// Reads a row-major 4x4 matrix as a rigid transform.
///
/// Fails unless the last row is `[0, 0, 0, 1]` and the upper 3x3 block is a proper rotation
/// (orthonormal with determinant +1, to [`ORTHONORMAL_TOL`]); a scale or shear would make the
/// distances the reward reads silently wrong.
pub fn isometry_from_matrix(m: &[f64; 16]) -> Result<Isometry3<f64>> {
    check_finite("transform", m)?;
    let m = Matrix4::from_row_slice(m);
    let last = m.row(3);
    if (last[0].abs() + last[1].abs() + last[2].abs() + (last[3] - 1.0).abs()) > ORTHONORMAL_TOL {
        return Err(GeometryError::range(
            "transform",
            format!(
                "must have last row [0, 0, 0, 1], got [{}, {}, {}, {}]",
                last[0], last[1], last[2], last[3]
            ),
        ));
    }
    let r: Matrix3<f64> = m.fixed_view::<3, 3>(0, 0).into_owned();
    let err = (r.transpose() * r - Matrix3::identity()).abs().max();
    let det = r.determinant();
    if err > ORTHONORMAL_TOL || (det - 1.0).abs() > ORTHONORMAL_TOL {
        return Err(GeometryError::range(
            "transform",
            format!(
                "must be rigid (orthonormal rotation, det +1): |R^T R - I| = {err:.3e}, det = {det:.6}"
            ),
        ));
    }
    // The closed-form conversion: nalgebra's iterative `from_matrix` starts at the identity
    // and stalls on exact half turns, which `r` (validated above) may well be.
    let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    let t = m.fixed_view::<3, 1>(0, 3);
    Ok(Isometry3::from_parts(
        Translation3::new(t[0], t[1], t[2]),
        rotation,
    ))
}

/// The row-major 4x4 matrix of a transform.
pub fn isometry_to_matrix(iso: &Isometry3<f64>) -> [f64; 16] {
    let m = iso.to_homogeneous();
    let mut out = [0.0; 16];
    for r in 0..4 {
        for c in 0..4 {
            out[r * 4 + c] = m[(r, c)];
        }
    }
    out
}

/// The transform that takes world coordinates into the frame of a body whose pose in the
/// world is `base`: the inverse of the pose.
pub fn world_to_frame(base: &Isometry3<f64>) -> Isometry3<f64> {
    base.inverse()
}

/// A rigid transform as the rows `[r0 r1 r2 t]` of its 3x4 matrix.
type Rows = [[f64; 4]; 3];

fn rows_of(iso: &Isometry3<f64>) -> Rows {
    let r = iso.rotation.to_rotation_matrix().into_inner();
    let t = iso.translation.vector;
    std::array::from_fn(|i| [r[(i, 0)], r[(i, 1)], r[(i, 2)], t[i]])
}

/// Bits of `|v|` with the sign cleared.
const ABS_BITS: u64 = !(1u64 << 63);

/// `m . [x y z 1]` for each row of `src`, summed left to right (no fused multiply-add), the
/// arithmetic every variant below repeats exactly. Returns false if an input is NaN, inf or
/// beyond [`MAX_COORDINATE`], so the caller learns of a bad input without a pass of its own:
/// `limit - bits(|v|)` goes negative exactly then, and the OR of those keeps the sign.
fn apply_scalar(m: &Rows, src: &[f64], dst: &mut [MaybeUninit<f64>]) -> bool {
    let limit = MAX_COORDINATE.to_bits() as i64;
    let mut acc = 0i64;
    for (p, o) in src.chunks_exact(3).zip(dst.chunks_exact_mut(3)) {
        for v in p {
            acc |= limit.wrapping_sub((v.to_bits() & ABS_BITS) as i64);
        }
        for (row, out) in m.iter().zip(o.iter_mut()) {
            out.write(row[0] * p[0] + row[1] * p[1] + row[2] * p[2] + row[3]);
        }
    }
    acc >= 0
}

/// AVX-512: 8 points per register, de-interleaved from and re-interleaved into x y z rows.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn apply_avx512(m: &Rows, src: &[f64], dst: &mut [MaybeUninit<f64>]) -> bool {
    use std::arch::x86_64::*;
    let e = |i: usize, j: usize| _mm512_set1_pd(m[i][j]);
    let (r00, r01, r02, t0) = (e(0, 0), e(0, 1), e(0, 2), e(0, 3));
    let (r10, r11, r12, t1) = (e(1, 0), e(1, 1), e(1, 2), e(1, 3));
    let (r20, r21, r22, t2) = (e(2, 0), e(2, 1), e(2, 2), e(2, 3));
    let limit = _mm512_set1_epi64(MAX_COORDINATE.to_bits() as i64);
    let abs = _mm512_set1_epi64(ABS_BITS as i64);
    let mut acc = _mm512_setzero_si512();
    let packs = src.chunks_exact(24).zip(dst.chunks_exact_mut(24));
    for (p, o) in packs {
        // SAFETY: each pack is exactly 24 contiguous f64 in and 24 out.
        let (a, b, c) = unsafe { avx512::load8(p.as_ptr()) };
        for r in [a, b, c] {
            let bits = _mm512_and_si512(_mm512_castpd_si512(r), abs);
            acc = _mm512_or_si512(acc, _mm512_sub_epi64(limit, bits));
        }
        let (x, y, z) = avx512::deinterleave(a, b, c);
        let row = |r0, r1, r2, t| {
            _mm512_add_pd(
                _mm512_add_pd(
                    _mm512_add_pd(_mm512_mul_pd(r0, x), _mm512_mul_pd(r1, y)),
                    _mm512_mul_pd(r2, z),
                ),
                t,
            )
        };
        let (nx, ny, nz) = (
            row(r00, r01, r02, t0),
            row(r10, r11, r12, t1),
            row(r20, r21, r22, t2),
        );
        let (a, b, c) = avx512::interleave(nx, ny, nz);
        let op = o.as_mut_ptr().cast::<f64>();
        // SAFETY: as above, 24 writable f64 from `op`.
        unsafe {
            _mm512_storeu_pd(op, a);
            _mm512_storeu_pd(op.add(8), b);
            _mm512_storeu_pd(op.add(16), c);
        }
    }
    let done = src.len() - src.len() % 24;
    let mut lanes = [0i64; 8];
    // SAFETY: `lanes` has room for the 8 i64 an unaligned store writes.
    unsafe { _mm512_storeu_epi64(lanes.as_mut_ptr(), acc) };
    let rest = apply_scalar(m, &src[done..], &mut dst[done..]);
    rest && lanes.iter().all(|&v| v >= 0)
}

fn apply_with(simd: Simd, m: &Rows, src: &[f64], dst: &mut [MaybeUninit<f64>]) -> bool {
    match simd {
        // SAFETY: callers pass a level `detect_simd` found on this CPU.
        #[cfg(target_arch = "x86_64")]
        Simd::Avx512 => unsafe { apply_avx512(m, src, dst) },
        _ => apply_scalar(m, src, dst),
    }
}

fn transform_points_with(simd: Simd, iso: &Isometry3<f64>, points: &[f64]) -> Result<Vec<f64>> {
    let n = check_rows("points", points, 3)? * 3;
    let m = rows_of(iso);
    let mut out = Vec::with_capacity(n);
    let dst = &mut out.spare_capacity_mut()[..n];
    let finite = if n < 3 * PAR_MIN_POINTS {
        apply_with(simd, &m, points, dst)
    } else {
        // One equal share per thread, whole vector packs of 8 points but the last.
        let share = 3 * (n / 3).div_ceil(rayon::current_num_threads()).div_ceil(8) * 8;
        points
            .par_chunks(share)
            .zip(dst.par_chunks_mut(share))
            .map(|(src, dst)| apply_with(simd, &m, src, dst))
            .reduce(|| true, |a, b| a && b)
    };
    // SAFETY: every variant writes each of the first `n` elements: the chunks of `dst` and
    // of `points` pair up one to one and each row writes its three outputs.
    unsafe { out.set_len(n) };
    if !finite {
        check_coordinates("points", points)?;
    }
    Ok(out)
}

/// Applies `iso` to `points` (rows of `[x, y, z]`) and returns the new rows.
///
/// The output is written once into uninitialised memory (zero-filling a large cloud first
/// costs as much as transforming it), with the CPU's widest vector unit, in parallel only
/// for clouds large enough to repay waking rayon's threads. Fails on NaN, inf or
/// coordinates beyond 1e150, detected from the outputs in the same pass.
pub fn transform_points(iso: &Isometry3<f64>, points: &[f64]) -> Result<Vec<f64>> {
    transform_points_with(detect_simd(), iso, points)
}

/// Applies `iso` to one point.
pub fn transform_point(iso: &Isometry3<f64>, p: [f64; 3]) -> [f64; 3] {
    let v = iso * nalgebra::Point3::from(Vector3::new(p[0], p[1], p[2]));
    [v.x, v.y, v.z]
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::f64::consts::FRAC_PI_2;

    fn close(a: &[f64], b: &[f64], tol: f64) -> bool {
        a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol)
    }

    #[test]
    fn quarter_turn_about_z_from_xyzw() {
        let s = (0.5f64).sqrt();
        let iso = isometry_from_pose([1.0, 2.0, 3.0], [0.0, 0.0, s, s]).unwrap();
        let p = transform_point(&iso, [1.0, 0.0, 0.0]);
        assert!(close(&p, &[1.0, 3.0, 3.0], 1e-12), "{p:?}");
        assert!(close(
            &rotation_to_xyzw(&iso.rotation),
            &[0.0, 0.0, s, s],
            1e-12
        ));
    }

    #[test]
    fn unnormalised_quaternion_is_normalised_and_zero_rejected() {
        let a = rotation_from_xyzw([0.0, 0.0, 2.0, 2.0]).unwrap();
        let b = rotation_from_xyzw([0.0, 0.0, 1.0, 1.0]).unwrap();
        assert!(a.angle_to(&b) < 1e-12);
        assert!(rotation_from_xyzw([0.0; 4]).is_err());
        assert!(rotation_from_xyzw([f64::NAN, 0.0, 0.0, 1.0]).is_err());
        let huge = rotation_from_xyzw([0.0, 0.0, 1e200, 1e200]).unwrap();
        assert!(huge.angle_to(&b) < 1e-12);
    }

    #[test]
    fn matrix_round_trip_and_rejection() {
        let iso = Isometry3::new(
            Vector3::new(0.3, -1.0, 2.0),
            Vector3::new(0.1, FRAC_PI_2, -0.4),
        );
        let m = isometry_to_matrix(&iso);
        let back = isometry_from_matrix(&m).unwrap();
        assert!(close(&isometry_to_matrix(&back), &m, 1e-12));

        let mut scaled = m;
        scaled[0] *= 2.0;
        assert!(isometry_from_matrix(&scaled).is_err());
        let mut bad_row = m;
        bad_row[12] = 0.5;
        assert!(isometry_from_matrix(&bad_row)
            .unwrap_err()
            .to_string()
            .contains("last row"));
        let mut mirrored = isometry_to_matrix(&Isometry3::identity());
        mirrored[0] = -1.0;
        assert!(isometry_from_matrix(&mirrored)
            .unwrap_err()
            .to_string()
            .contains("det"));
    }

    #[test]
    fn exact_half_turns_survive_the_matrix_round_trip() {
        // Regression: nalgebra's iterative from_matrix returned about the identity here.
        let flip = [
            -1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, 1.0,
        ];
        let iso = isometry_from_matrix(&flip).unwrap();
        assert!(close(
            &transform_point(&iso, [1.0, 2.0, 3.0]),
            &[-1.0, 2.0, -3.0],
            1e-12
        ));
        let s = 1.0 / 3.0f64.sqrt();
        let turn = UnitQuaternion::from_axis_angle(
            &nalgebra::Unit::new_normalize(Vector3::new(s, s, s)),
            std::f64::consts::PI,
        );
        let m = isometry_to_matrix(&Isometry3::from_parts(Translation3::identity(), turn));
        let back = isometry_from_matrix(&m).unwrap();
        assert!(back.rotation.angle_to(&turn) < 1e-9);
    }

    #[test]
    fn world_to_frame_takes_base_origin_to_zero() {
        let base = isometry_from_pose([2.0, 0.0, 0.5], [0.0, 0.0, 1.0, 0.0]).unwrap();
        let inv = world_to_frame(&base);
        assert!(close(
            &transform_point(&inv, [2.0, 0.0, 0.5]),
            &[0.0; 3],
            1e-12
        ));
        // The base faces -x after a half turn: a point 1 m in front in the world is +x locally.
        assert!(close(
            &transform_point(&inv, [1.0, 0.0, 0.5]),
            &[1.0, 0.0, 0.0],
            1e-12
        ));
    }

    #[test]
    fn every_simd_path_equals_the_scalar_one() {
        let iso = Isometry3::new(Vector3::new(0.1, -2.0, 0.3), Vector3::new(0.7, -0.2, 1.1));
        // 1001 points: full packs of 8 plus a remainder.
        let pts: Vec<f64> = (0..3003)
            .map(|i| ((i * 7919) % 1013) as f64 / 97.0 - 5.0)
            .collect();
        let want = transform_points_with(Simd::Scalar, &iso, &pts).unwrap();
        for simd in crate::simd::available_simd() {
            assert_eq!(
                transform_points_with(simd, &iso, &pts).unwrap(),
                want,
                "{simd:?}"
            );
            for bad in [f64::NAN, f64::INFINITY, 1e200] {
                let mut p = pts.clone();
                p[1500] = bad;
                assert!(
                    transform_points_with(simd, &iso, &p).is_err(),
                    "{simd:?} {bad}"
                );
            }
        }
    }

    #[test]
    fn parallel_and_serial_paths_agree() {
        let iso = Isometry3::new(Vector3::new(0.1, 0.2, 0.3), Vector3::new(0.7, -0.2, 1.1));
        let n = PAR_MIN_POINTS + 5;
        let pts: Vec<f64> = (0..3 * n)
            .map(|i| ((i * 7919) % 1000) as f64 / 100.0)
            .collect();
        let fast = transform_points(&iso, &pts).unwrap();
        let serial = transform_points_with(Simd::Scalar, &iso, &pts[..3 * 1000]).unwrap();
        assert_eq!(&fast[..3 * 1000], &serial[..]);
        for (i, p) in pts.chunks(3).enumerate() {
            let q = transform_point(&iso, [p[0], p[1], p[2]]);
            assert!(close(&fast[3 * i..3 * i + 3], &q, 1e-12));
        }
        // A bad value in the aligned-lead, in a streamed share and in the tail is seen.
        for at in [1, 3 * n / 2, 3 * n - 1] {
            let mut bad = pts.clone();
            bad[at] = f64::NAN;
            assert!(transform_points(&iso, &bad).is_err(), "NaN at {at}");
        }
    }

    proptest! {
        #[test]
        fn inverse_undoes_and_distances_are_kept(
            t in prop::array::uniform3(-10.0f64..10.0),
            axis in prop::array::uniform3(-3.0f64..3.0),
            pts in prop::collection::vec(prop::array::uniform3(-5.0f64..5.0), 2..20),
        ) {
            let iso = Isometry3::new(Vector3::from(t), Vector3::from(axis));
            let flat: Vec<f64> = pts.iter().flatten().copied().collect();
            let moved = transform_points(&iso, &flat).unwrap();
            let back = transform_points(&world_to_frame(&iso), &moved).unwrap();
            prop_assert!(close(&back, &flat, 1e-9));
            let d = |v: &[f64], i: usize, j: usize| {
                ((v[3*i]-v[3*j]).powi(2) + (v[3*i+1]-v[3*j+1]).powi(2) + (v[3*i+2]-v[3*j+2]).powi(2)).sqrt()
            };
            prop_assert!((d(&flat, 0, 1) - d(&moved, 0, 1)).abs() < 1e-9);
        }
    }
}
