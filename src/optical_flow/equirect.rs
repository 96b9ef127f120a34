//! Equirectangular grid of the unit sphere (the base method's parameterisation, kept for comparison).
//!
//! Polar angle `theta = acos(z)` in `[0, pi]` along rows (row 0 at the north pole +Z), azimuth
//! `phi = atan2(y, x)` in `[0, 2 pi)` along columns. Pixel centres at `theta = (y + 0.5) pi / H`,
//! `phi = (x + 0.5) 2 pi / W`. The grid is one image with clamped (not periodic) borders, like the base
//! method: points near the poles and the `phi = 0` seam are close on the sphere but far apart on the grid.

use crate::math::{Real, Vec3};
use std::f64::consts::PI;

/// An equirectangular grid of `width x height` pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Equirect {
    /// Columns (azimuth samples).
    pub width: usize,
    /// Rows (polar samples).
    pub height: usize,
}

impl Equirect {
    /// A `width x height` grid.
    pub fn new(width: usize, height: usize) -> Self {
        Self { width, height }
    }

    /// Unit direction of continuous pixel `(x, y)`.
    pub fn pixel_direction(&self, x: Real, y: Real) -> Vec3 {
        let theta = (y + 0.5) * PI / self.height as Real;
        let phi = (x + 0.5) * 2.0 * PI / self.width as Real;
        let (st, ct) = theta.sin_cos();
        let (sp, cp) = phi.sin_cos();
        Vec3::new(st * cp, st * sp, ct)
    }

    /// Continuous pixel coordinates `(x, y)` of direction `d` (non-zero).
    pub fn locate(&self, d: Vec3) -> (Real, Real) {
        let d = d.normalize();
        let theta = d.z.clamp(-1.0, 1.0).acos();
        let mut phi = d.y.atan2(d.x);
        if phi < 0.0 {
            phi += 2.0 * PI;
        }
        (phi * self.width as Real / (2.0 * PI) - 0.5, theta * self.height as Real / PI - 0.5)
    }

    /// Jacobian `(dD/dx, dD/dy)` at continuous pixel `(x, y)` (radians per pixel, tangent vectors).
    pub fn jacobian(&self, x: Real, y: Real) -> (Vec3, Vec3) {
        let theta = (y + 0.5) * PI / self.height as Real;
        let phi = (x + 0.5) * 2.0 * PI / self.width as Real;
        let (st, ct) = theta.sin_cos();
        let (sp, cp) = phi.sin_cos();
        let dphi = 2.0 * PI / self.width as Real;
        let dtheta = PI / self.height as Real;
        (Vec3::new(-st * sp, st * cp, 0.0) * dphi, Vec3::new(ct * cp, ct * sp, -st) * dtheta)
    }
}
