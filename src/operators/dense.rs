//! Dense matrix products (faer), and the x86-64 vector-state reset that must follow them.
//!
//! **Why the reset.** On x86-64 with AVX, faer's matrix-multiply kernels can return with the upper halves
//! of the 256-bit registers still "dirty" (no `vzeroupper` on the way out). Until something clears them,
//! every later piece of non-VEX (SSE2) code on that thread pays a penalty, above all the calls into the
//! C library's `atan2` and `log`. Measured on this project's 2-core Xeon (AVX-512 capable), glibc 2.36:
//! a loop of `atan2` + `ln` ran 18x slower after one `7000 x 50` by `50 x 50` product and at full speed
//! again after a `vzeroupper`; in the pipeline, the target's authalic evolution (which runs after the
//! source's eigensolver) took 1.17 s instead of 0.21 s on Sumner cat-05. [`dense_product`] therefore
//! clears the state after each product, and [`clear_upper_vector_state`] is called after the other faer
//! routines that may use the same kernels (dense eigensolver, sparse Cholesky).
//!
//! Every product runs sequentially (`Par::Seq`), so results do not depend on the thread count or on the
//! `parallel` feature (two threads did not pay on a loaded 2-core machine: cat-01 `k = 200` eigenpairs, best
//! of 3, 0.56-0.77 s with rayon, 0.50-0.54 s sequential).

use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};

/// `dst <- alpha lhs rhs` (`accum = Replace`) or `dst <- dst + alpha lhs rhs` (`Add`), sequential, then
/// [`clear_upper_vector_state`]. Shapes: `dst` `m x n`, `lhs` `m x k`, `rhs` `k x n` (faer panics on a
/// mismatch, a programming error).
pub fn dense_product(dst: MatMut<'_, f64>, accum: Accum, lhs: MatRef<'_, f64>, rhs: MatRef<'_, f64>, alpha: f64) {
    matmul(dst, accum, lhs, rhs, alpha, Par::Seq);
    clear_upper_vector_state();
}

/// Clears the upper halves of the x86-64 vector registers (`vzeroupper`) when the CPU has AVX, so that
/// the SSE2 code that follows runs at full speed (see the module notes). A no-op on other targets. Cheap
/// (one cached feature test and one instruction); it changes no value.
#[inline]
pub fn clear_upper_vector_state() {
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx") {
        // SAFETY: AVX is available (checked at run time).
        unsafe { zero_upper() }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
unsafe fn zero_upper() {
    std::arch::x86_64::_mm256_zeroupper();
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `c <- accum(c) + alpha a b` for column-major `a` (`m x k`), `b` (`k x n`), `c` (`m x n`).
    fn product(c: &mut [f64], accum: Accum, a: &[f64], b: &[f64], (m, k, n): (usize, usize, usize), alpha: f64) {
        dense_product(
            MatMut::from_column_major_slice_mut(c, m, n),
            accum,
            MatRef::from_column_major_slice(a, m, k),
            MatRef::from_column_major_slice(b, k, n),
            alpha,
        );
    }

    #[test]
    fn product_matches_the_definition() {
        let (m, k, n) = (7, 5, 3);
        let a: Vec<f64> = (0..m * k).map(|i| (i as f64 * 0.37).sin()).collect();
        let b: Vec<f64> = (0..k * n).map(|i| (i as f64 * 0.91).cos()).collect();
        let mut c = vec![1.0; m * n];
        product(&mut c, Accum::Add, &a, &b, (m, k, n), 2.0);
        for i in 0..m {
            for j in 0..n {
                let want = 1.0 + 2.0 * (0..k).map(|l| a[l * m + i] * b[j * k + l]).sum::<f64>();
                assert!((c[j * m + i] - want).abs() < 1e-12, "({i}, {j}): {} vs {want}", c[j * m + i]);
            }
        }
    }

    /// Reads XINUSE (`xgetbv` with `ecx = 1`) where the CPU has it: bit 2 is set while the upper halves of
    /// the 256-bit registers are dirty. `None` when the CPU cannot tell.
    #[cfg(target_arch = "x86_64")]
    fn upper_state_in_use() -> Option<bool> {
        use std::arch::x86_64::{__cpuid_count, _xgetbv};
        if !std::is_x86_feature_detected!("avx") || !std::is_x86_feature_detected!("xsave") {
            return None;
        }
        // Leaf 0xD exists where XSAVE does; bit 2 of its sub-leaf 1 says XGETBV takes ecx = 1.
        let xgetbv1 = __cpuid_count(0xD, 1).eax & 0b100 != 0;
        if !xgetbv1 {
            return None;
        }
        #[target_feature(enable = "xsave")]
        unsafe fn xinuse() -> u64 {
            _xgetbv(1)
        }
        // SAFETY: XSAVE and XGETBV with ecx = 1 are supported (checked above).
        Some(unsafe { xinuse() } & 0b100 != 0)
    }

    /// The product that left the state dirty before [`dense_product`] cleared it (a tall panel times a
    /// square block, as in the eigensolver's restart and the refinement's embedding).
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn product_leaves_the_upper_vector_state_clean() {
        let Some(_) = upper_state_in_use() else {
            eprintln!("skipped: this CPU cannot report XINUSE");
            return;
        };
        let (m, k, n) = (7000, 50, 50);
        let a: Vec<f64> = (0..m * k).map(|i| ((i * 7) % 11) as f64).collect();
        let b: Vec<f64> = (0..k * n).map(|i| ((i * 3) % 5) as f64).collect();
        let mut c = vec![0.0; m * n];
        product(&mut c, Accum::Replace, &a, &b, (m, k, n), 1.0);
        assert_eq!(upper_state_in_use(), Some(false), "the upper halves of the vector registers are still in use");
        assert!(c.iter().sum::<f64>() > 0.0);
    }
}
