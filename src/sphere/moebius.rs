//! Moebius centring of a spherical mesh (Baden, Crane, Kazhdan 2018).
//!
//! Finds the Moebius inversion of the unit sphere that puts the weighted centre of mass of the spherical
//! triangles at the origin. Centre `c = sum_T m_T c_T` with `c_T = normalize(v0 + v1 + v2)` and weights
//! `m_T` (the original triangle areas normalised to sum 1). Gauss-Newton: Jacobian
//! `D = 2 sum_T m_T (I - c_T c_T^T)`, step `s = -(D^T D)^-1 D^T c`, mapped into the Poincare ball as
//! `s/|s| tanh(min(|s|, 2))`; the inversion `p <- (p + s)(1 - |s|^2)/|p + s|^2 + s` keeps the unit sphere
//! and is applied to every vertex. Repeats until `|c| <= tolerance` or the iteration budget is spent.
//!
//! # References
//! A. Baden, K. Crane, M. Kazhdan, "Möbius Registration", Computer Graphics Forum 37(5), 2018.

use crate::math::{Mat3, Real, Vec3};

/// Weighted centre of mass `sum_T m_T normalize(v0 + v1 + v2)` of a spherical mesh.
pub fn spherical_centre(positions: &[Vec3], faces: &[[usize; 3]], weights: &[Real]) -> Vec3 {
    faces
        .iter()
        .zip(weights)
        .map(|(f, &w)| w * (positions[f[0]] + positions[f[1]] + positions[f[2]]).normalize_or_zero())
        .sum()
}

/// Applies the sphere inversion with parameter `c` (|c| < 1) to a unit vector `p`.
#[inline]
pub fn moebius_inversion(p: Vec3, c: Vec3) -> Vec3 {
    let q = p + c;
    let d = q.length_squared();
    if d <= 0.0 {
        return p;
    }
    (q * ((1.0 - c.length_squared()) / d) + c).normalize_or(p)
}

/// Moebius-centres `positions` (#V unit vectors, modified in place) with face weights `weights` (#F,
/// summing to 1). Returns `(iterations run, final |c|)`.
///
/// Defaults of the pipeline: 50 iterations, tolerance 1e-10.
pub fn moebius_centre(
    positions: &mut [Vec3],
    faces: &[[usize; 3]],
    weights: &[Real],
    max_iterations: usize,
    tolerance: Real,
) -> (usize, Real) {
    let mut centre = spherical_centre(positions, faces, weights);
    let mut it = 0;
    while it < max_iterations && centre.length() > tolerance {
        let mut d = Mat3::ZERO;
        for (f, &w) in faces.iter().zip(weights) {
            let ct = (positions[f[0]] + positions[f[1]] + positions[f[2]]).normalize_or_zero();
            d += (Mat3::IDENTITY - outer(ct, ct)) * (2.0 * w);
        }
        let dtd = d.transpose() * d;
        if dtd.determinant().abs() < 1e-300 {
            break;
        }
        let step = -(dtd.inverse() * (d.transpose() * centre));
        let len = step.length();
        if !(len > 0.0) || !len.is_finite() {
            break;
        }
        let c = step * (len.min(2.0).tanh() / len);
        for p in positions.iter_mut() {
            *p = moebius_inversion(*p, c);
        }
        it += 1;
        let next = spherical_centre(positions, faces, weights);
        centre = next;
    }
    (it, centre.length())
}

#[inline]
fn outer(a: Vec3, b: Vec3) -> Mat3 {
    Mat3::from_cols(a * b.x, a * b.y, a * b.z)
}
