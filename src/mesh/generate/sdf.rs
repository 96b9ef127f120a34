//! Signed distance primitives (negative inside) and smooth blending.

use crate::math::{Real, Vec3};

/// Signed distance to a "round cone": the convex hull of the sphere (`a`, `ra`) and the sphere (`b`, `rb`).
/// Exact outside and on the surface; requires `|ra - rb| < |b - a|` (otherwise the larger sphere is used).
pub(crate) fn round_cone(p: Vec3, a: Vec3, b: Vec3, ra: Real, rb: Real) -> Real {
    let ab = b - a;
    let len = ab.length();
    if len <= (ra - rb).abs() {
        return if ra >= rb { (p - a).length() - ra } else { (p - b).length() - rb };
    }
    let axis = ab / len;
    let q = p - a;
    let y = q.dot(axis); // axial coordinate
    let x = (q - axis * y).length(); // radial coordinate
    // The tangent line of the hull makes the outward normal (s, c) in (axial, radial) coordinates.
    let s = (ra - rb) / len;
    let c = (1.0 - s * s).sqrt();
    // Coordinate along the tangent line, 0 at the tangent point on sphere a, len * c at sphere b.
    let lambda = y * c - x * s;
    if lambda < 0.0 {
        (y * y + x * x).sqrt() - ra
    } else if lambda > len * c {
        ((y - len) * (y - len) + x * x).sqrt() - rb
    } else {
        y * s + x * c - ra
    }
}

/// Signed distance to a torus of revolution about the axis through `centre` along `axis` (unit).
pub(crate) fn torus(p: Vec3, centre: Vec3, axis: Vec3, major: Real, minor: Real) -> Real {
    let q = p - centre;
    let h = q.dot(axis);
    let radial = (q - axis * h).length();
    ((radial - major) * (radial - major) + h * h).sqrt() - minor
}

/// Polynomial smooth minimum of `a` and `b` with blend radius `k` (`k = 0`: plain min). The result is at
/// most `min(a, b)` and at least `min(a, b) - k / 4`.
pub(crate) fn smooth_min(a: Real, b: Real, k: Real) -> Real {
    if k <= 0.0 {
        return a.min(b);
    }
    let h = (k - (a - b).abs()).max(0.0) / k;
    a.min(b) - h * h * k * 0.25
}

/// Central-difference gradient of `f` at `p` with step `eps`.
pub(crate) fn gradient(f: &dyn Fn(Vec3) -> Real, p: Vec3, eps: Real) -> Vec3 {
    let dx = Vec3::X * eps;
    let dy = Vec3::Y * eps;
    let dz = Vec3::Z * eps;
    Vec3::new(f(p + dx) - f(p - dx), f(p + dy) - f(p - dy), f(p + dz) - f(p - dz)) / (2.0 * eps)
}

/// Moves `p` onto the zero set of `f` with `steps` Newton steps along the gradient; each step is limited
/// to `max_step`. Returns `p` unchanged if the gradient vanishes.
pub(crate) fn project(f: &dyn Fn(Vec3) -> Real, mut p: Vec3, eps: Real, max_step: Real, steps: usize) -> Vec3 {
    for _ in 0..steps {
        let v = f(p);
        let g = gradient(f, p, eps);
        let g2 = g.length_squared();
        if g2.is_nan() || g2 <= 1e-12 || !v.is_finite() {
            break;
        }
        let mut d = g * (v / g2);
        let dl = d.length();
        if dl > max_step {
            d *= max_step / dl;
        }
        p -= d;
    }
    p
}
