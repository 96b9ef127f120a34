//! Cube map of the unit sphere with extended faces (each face plus a margin reaching into its 4 neighbours).
//!
//! Face `f` (order +X, -X, +Y, -Y, +Z, -Z) has an outward normal `n` and a right-handed tangent frame
//! `(e_u, e_v)`, `e_u x e_v = n`. A direction `d` with `d . n > 0` has gnomonic coordinates
//! `a = (d . e_u) / (d . n)`, `b = (d . e_v) / (d . n)`; the face coordinates `(s, t)` are `(a, b)`
//! ([`CubeProjection::Gnomonic`]) or `(4/pi) (atan a, atan b)` ([`CubeProjection::EquiAngular`]). The face
//! proper is `|s|, |t| <= 1`; the extended face continues the same projection to
//! `|s|, |t| <= L = 1 + 2 margin` (margin as a fraction of the face width 2), so the pixels beyond the
//! face edge show the true neighbourhood on the sphere (no seams, corners included). Pixel centres of an
//! `N x N` extended face are at `s = -L + (i + 0.5) 2L / N`, i.e. pixel coordinate `x = (s + L) N / (2L) - 0.5`.
//!
//! Area distortion (ratio of the largest to the smallest pixel solid angle on the face proper):
//! gnomonic `3 sqrt 3 ~ 5.2`, equi-angular `~ 1.41`.

use crate::math::{Real, Vec3};

/// How directions are mapped to the coordinates of a cube face.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum CubeProjection {
    /// `s = (4/pi) atan(a)`: equal angles per pixel along each axis; area distortion ~1.41 (default).
    #[default]
    EquiAngular,
    /// `s = a`: central projection onto the cube face; straight great circles, area distortion ~5.2.
    Gnomonic,
}

/// Normals and tangent frames `(n, e_u, e_v)` of the faces +X, -X, +Y, -Y, +Z, -Z.
pub const FACE_FRAMES: [[Vec3; 3]; 6] = [
    [Vec3::X, Vec3::Y, Vec3::Z],
    [Vec3::NEG_X, Vec3::Z, Vec3::Y],
    [Vec3::Y, Vec3::Z, Vec3::X],
    [Vec3::NEG_Y, Vec3::X, Vec3::Z],
    [Vec3::Z, Vec3::X, Vec3::Y],
    [Vec3::NEG_Z, Vec3::Y, Vec3::X],
];

/// The face (0..6, order +X, -X, +Y, -Y, +Z, -Z) that owns direction `d` (largest |component|; ties go to
/// the lower index). `d` need not be unit but must be non-zero.
pub fn owner_face(d: Vec3) -> usize {
    let a = d.abs();
    if a.x >= a.y && a.x >= a.z {
        if d.x >= 0.0 {
            0
        } else {
            1
        }
    } else if a.y >= a.z {
        if d.y >= 0.0 {
            2
        } else {
            3
        }
    } else if d.z >= 0.0 {
        4
    } else {
        5
    }
}

/// A cube map of `size x size` pixels per extended face.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CubeMap {
    /// Pixels per side of each extended face.
    pub size: usize,
    /// Margin beyond each face edge as a fraction of the face width (0 <= margin < 0.5; 0.5 would reach the
    /// horizon of the face's hemisphere).
    pub margin: Real,
    /// Face parameterisation.
    pub projection: CubeProjection,
}

impl CubeMap {
    /// A cube map with `size` pixels per extended-face side.
    pub fn new(size: usize, margin: Real, projection: CubeProjection) -> Self {
        Self { size, margin, projection }
    }

    /// Half width `L = 1 + 2 margin` of the extended face in face coordinates.
    pub fn half_extent(&self) -> Real {
        1.0 + 2.0 * self.margin
    }

    /// Face coordinate `s` of gnomonic coordinate `a` (`a = (d . e_u) / (d . n)`): `a` (gnomonic) or
    /// `(4/pi) atan a` (equi-angular).
    pub fn s_of_a(&self, a: Real) -> Real {
        match self.projection {
            CubeProjection::Gnomonic => a,
            CubeProjection::EquiAngular => a.atan() * (4.0 / std::f64::consts::PI),
        }
    }

    /// Gnomonic coordinate `a` of face coordinate `s` (inverse of [`CubeMap::s_of_a`]).
    pub fn a_of_s(&self, s: Real) -> Real {
        match self.projection {
            CubeProjection::Gnomonic => s,
            CubeProjection::EquiAngular => (s * std::f64::consts::FRAC_PI_4).tan(),
        }
    }

    fn da_ds(&self, a: Real) -> Real {
        match self.projection {
            CubeProjection::Gnomonic => 1.0,
            CubeProjection::EquiAngular => std::f64::consts::FRAC_PI_4 * (1.0 + a * a),
        }
    }

    /// Face coordinates `(s, t)` of direction `d` on face `face`, or `None` when `d` is not in the open
    /// hemisphere of that face (`d . n <= 1e-12 |d|`). `d` need not be unit.
    pub fn face_coords(&self, face: usize, d: Vec3) -> Option<(Real, Real)> {
        let [n, eu, ev] = FACE_FRAMES[face % 6];
        let dn = d.dot(n);
        if dn <= 1e-12 * d.length() {
            return None;
        }
        Some((self.s_of_a(d.dot(eu) / dn), self.s_of_a(d.dot(ev) / dn)))
    }

    /// Unit direction of face coordinates `(s, t)` on face `face` (|s|, |t| < 2 for equi-angular).
    pub fn direction_of_coords(&self, face: usize, s: Real, t: Real) -> Vec3 {
        let [n, eu, ev] = FACE_FRAMES[face % 6];
        (n + self.a_of_s(s) * eu + self.a_of_s(t) * ev).normalize()
    }

    /// Continuous pixel coordinates `(x, y)` (pixel centres at integers) of face coordinates `(s, t)`.
    pub fn pixel_of_coords(&self, s: Real, t: Real) -> (Real, Real) {
        let l = self.half_extent();
        let k = self.size as Real / (2.0 * l);
        ((s + l) * k - 0.5, (t + l) * k - 0.5)
    }

    /// Face coordinates of continuous pixel coordinates (inverse of [`CubeMap::pixel_of_coords`]).
    pub fn coords_of_pixel(&self, x: Real, y: Real) -> (Real, Real) {
        let l = self.half_extent();
        let k = 2.0 * l / self.size as Real;
        ((x + 0.5) * k - l, (y + 0.5) * k - l)
    }

    /// Unit direction of continuous pixel `(x, y)` of extended face `face`.
    pub fn pixel_direction(&self, face: usize, x: Real, y: Real) -> Vec3 {
        let (s, t) = self.coords_of_pixel(x, y);
        self.direction_of_coords(face, s, t)
    }

    /// `(face, x, y)`: the owner face of `d` ([`owner_face`]) and its continuous pixel coordinates there.
    /// `d` must be non-zero.
    pub fn locate(&self, d: Vec3) -> (usize, Real, Real) {
        let f = owner_face(d);
        let (s, t) = self.face_coords(f, d).unwrap_or((0.0, 0.0));
        let (x, y) = self.pixel_of_coords(s, t);
        (f, x, y)
    }

    /// Continuous pixel coordinates of `d` on extended face `face` when it lies inside that extended face
    /// (`|s|, |t| <= L`), else `None`.
    pub fn locate_on(&self, face: usize, d: Vec3) -> Option<(Real, Real)> {
        let (s, t) = self.face_coords(face, d)?;
        let l = self.half_extent();
        if s.abs() > l || t.abs() > l {
            return None;
        }
        Some(self.pixel_of_coords(s, t))
    }

    /// Jacobian of the map pixel -> sphere at continuous pixel `(x, y)` of face `face`: the tangent vectors
    /// `(dD/dx, dD/dy)` (radians per pixel, tangent to the unit sphere at `D(x, y)`). A flow `(u, v)` in
    /// pixels becomes the tangent vector `u dD/dx + v dD/dy`.
    pub fn jacobian(&self, face: usize, x: Real, y: Real) -> (Vec3, Vec3) {
        let [n, eu, ev] = FACE_FRAMES[face % 6];
        let (s, t) = self.coords_of_pixel(x, y);
        let (a, b) = (self.a_of_s(s), self.a_of_s(t));
        let p = n + a * eu + b * ev;
        let r = p.length();
        let d = p / r;
        let ds_dx = 2.0 * self.half_extent() / self.size as Real;
        let proj = |e: Vec3| (e - d * d.dot(e)) / r;
        (proj(eu) * (self.da_ds(a) * ds_dx), proj(ev) * (self.da_ds(b) * ds_dx))
    }

    /// Blending weight of face `face` at direction `d` for seamless flow fields: with `m = max(|s|, |t|)`,
    /// 1 for `m <= 1 - 2 blend`, 0 for `m >= 1 + 2 blend` (or outside the hemisphere), a smoothstep between
    /// (`blend` as a fraction of the face width; must not exceed the margin). `blend = 0` gives the owner
    /// face alone (weight 1 on `|s|, |t| <= 1`).
    pub fn blend_weight(&self, face: usize, d: Vec3, blend: Real) -> Real {
        let Some((s, t)) = self.face_coords(face, d) else { return 0.0 };
        let m = s.abs().max(t.abs());
        if blend <= 0.0 {
            return if m <= 1.0 { 1.0 } else { 0.0 };
        }
        let r = ((1.0 + 2.0 * blend - m) / (4.0 * blend)).clamp(0.0, 1.0);
        r * r * (3.0 - 2.0 * r)
    }
}
