//! Scalar and vector types and named tolerances.
//!
//! All CPU geometry is `f64` ([`Real`]); vectors are [`glam::DVec3`]. GPU buffers are `f32`.

/// The scalar type of all CPU geometry.
pub type Real = f64;

/// A point or vector in R^3 (`f64`).
pub type Vec3 = glam::DVec3;

/// A 3x3 matrix (`f64`), column-major as in glam.
pub type Mat3 = glam::DMat3;

/// Relative area below which a triangle counts as degenerate: `area < DEGENERATE_AREA_REL * mean_area`.
pub const DEGENERATE_AREA_REL: Real = 1e-12;

/// Signed volume of the tetrahedron (0, a, b, c) times 6, i.e. `a . (b x c)`.
/// Positive when (a, b, c) is counter-clockwise seen from outside a sphere centred at the origin.
#[inline]
pub fn triple(a: Vec3, b: Vec3, c: Vec3) -> Real {
    a.dot(b.cross(c))
}

/// Area of the planar triangle (a, b, c).
#[inline]
pub fn triangle_area(a: Vec3, b: Vec3, c: Vec3) -> Real {
    0.5 * (b - a).cross(c - a).length()
}

/// Mean and variance (the population's: divided by the count) of the values of `a` and `b` taken
/// together, summed in order, `a` first; `(NaN, NaN)` when both are empty. For signals standardised over
/// two meshes at once (the registration's channels, the refinement's curvature descriptors).
pub fn joint_mean_variance(a: &[Real], b: &[Real]) -> (Real, Real) {
    let n = (a.len() + b.len()) as Real;
    let all = a.iter().chain(b);
    let mean = all.clone().sum::<Real>() / n;
    let variance = all.map(|x| (x - mean) * (x - mean)).sum::<Real>() / n;
    (mean, variance)
}
