//! The rotation that best carries one point set onto another (Horn's closed form with unit quaternions).
//!
//! Used to measure alignments against a ground truth: the rotation `R` minimising
//! `sum_i |R a_i - b_i|^2` over proper rotations is the unit quaternion maximising `q^T N q`, where `N` is a
//! symmetric 4x4 matrix built from the cross-covariance `sum_i a_i b_i^T`; `q` is `N`'s eigenvector of the
//! largest eigenvalue. Unlike the polar factor of the covariance, the result is never a reflection.
//!
//! # References
//! Horn, "Closed-form solution of absolute orientation using unit quaternions", JOSA A 4(4), 1987.

use crate::math::{Mat3, Vec3};
use crate::operators::eigen::symmetric_eigen;

/// The proper rotation `R` minimising `sum_i |R a_i - b_i|^2` over corresponding points `a[i]`, `b[i]`
/// (only the common prefix is used). Degenerate inputs (fewer than two independent directions, non-finite
/// values, empty sets) give the identity.
pub fn least_squares_rotation(a: &[Vec3], b: &[Vec3]) -> Mat3 {
    let mut s = [[0.0f64; 3]; 3];
    for (p, q) in a.iter().zip(b) {
        for i in 0..3 {
            for k in 0..3 {
                s[i][k] += p[i] * q[k];
            }
        }
    }
    let [[sxx, sxy, sxz], [syx, syy, syz], [szx, szy, szz]] = s;
    let n = [
        sxx + syy + szz, syz - szy, szx - sxz, sxy - syx,
        syz - szy, sxx - syy - szz, sxy + syx, szx + sxz,
        szx - sxz, sxy + syx, -sxx + syy - szz, syz + szy,
        sxy - syx, szx + sxz, syz + szy, -sxx - syy + szz,
    ];
    let Ok((values, vectors)) = symmetric_eigen(&n, 4) else {
        return Mat3::IDENTITY;
    };
    // a single eigenvalue tells nothing apart: all of N's eigenvalues equal (no data)
    if !(values[3] - values[0] > 0.0) {
        return Mat3::IDENTITY;
    }
    let q = &vectors[12..16];
    let quat = glam::DQuat::from_xyzw(q[1], q[2], q[3], q[0]);
    if !quat.is_finite() || quat.length() == 0.0 {
        return Mat3::IDENTITY;
    }
    Mat3::from_quat(quat.normalize())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recovers_a_rotation_and_never_reflects() {
        let pts: Vec<Vec3> = (0..50)
            .map(|i| {
                let t = i as f64 * 0.37;
                Vec3::new(t.sin(), (1.7 * t).cos(), (0.3 * t).sin() * 2.0)
            })
            .collect();
        let r = Mat3::from_axis_angle(Vec3::new(1.0, 2.0, -0.5).normalize(), 2.3);
        let moved: Vec<Vec3> = pts.iter().map(|p| r * *p).collect();
        let got = least_squares_rotation(&pts, &moved);
        assert!(crate::align::rotation_angle_between(got, r) < 1e-9);
        // a mirrored copy: the best proper rotation, determinant +1
        let mirrored: Vec<Vec3> = pts.iter().map(|p| Vec3::new(-p.x, p.y, p.z)).collect();
        assert!((least_squares_rotation(&pts, &mirrored).determinant() - 1.0).abs() < 1e-9);
        assert_eq!(least_squares_rotation(&[], &[]), Mat3::IDENTITY);
    }
}
