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
