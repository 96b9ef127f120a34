//! "Border vertices" of the seed paper: vertices whose spherical coordinates lie near the border of the
//! equirectangular (theta, phi) grid.
//!
//! Convention (seed paper, Eq. 1, ISO 31-11): for a point `p = (x, y, z)` on (or off) the unit sphere,
//! `theta = arccos(z / |p|)` in `[0, pi]`, measured from +Z, and `phi = atan2(y, x)` mapped to `[0, 2 pi)`.
//!
//! Definition (seed paper, Section 4, Eq. 2): "vertices that fall into 10% of the margins from the borders of
//! theta and phi parameters are stated as border vertices":
//! `0 <= theta <= pi/10`, or `pi - pi/10 <= theta <= pi`, or `0 <= phi <= 2 pi/10`, or
//! `2 pi - 2 pi/10 <= phi < 2 pi`. With a general margin fraction `m` the bounds are `m pi`, `(1 - m) pi`,
//! `2 m pi`, `(1 - m) 2 pi` (inclusive). The seed evaluates them on the *target* sphere ("the border vertices on
//! target spherical grids are considered only").
//!
//! # References
//! Hashemibakhtiar, Cresson, De Guise, Vazquez, GRAPP 2023, Eq. 1-2.

use std::f64::consts::{PI, TAU};

use super::GroundTruth;
use crate::math::Vec3;
use crate::Result;

/// The seed paper's margin: 10% of the theta and phi ranges.
pub const SEED_BORDER_MARGIN: f64 = 0.1;

/// Spherical coordinates `(theta, phi)` of `p` (see the module docs): `theta = arccos(z/|p|)` in `[0, pi]`,
/// `phi = atan2(y, x)` in `[0, 2 pi)`. A zero or non-finite `p` gives `(NaN, NaN)`.
pub fn sphere_angles(p: Vec3) -> (f64, f64) {
    let r = p.length();
    if !(r.is_finite() && r > 0.0) {
        return (f64::NAN, f64::NAN);
    }
    let theta = (p.z / r).clamp(-1.0, 1.0).acos();
    let mut phi = p.y.atan2(p.x);
    if phi < 0.0 {
        phi += TAU;
    }
    if phi >= TAU {
        phi = 0.0;
    }
    (theta, phi)
}

/// Whether a sphere-map position is a border vertex for margin fraction `margin_fraction` (see module docs).
/// A zero or non-finite position counts as a border vertex (its angles are undefined, as at a pole).
pub fn is_border_position(p: Vec3, margin_fraction: f64) -> bool {
    let m = margin_fraction.clamp(0.0, 0.5);
    let (theta, phi) = sphere_angles(p);
    if theta.is_nan() {
        return true;
    }
    theta <= m * PI || theta >= (1.0 - m) * PI || phi <= m * TAU || phi >= (1.0 - m) * TAU
}

/// Indices of the border vertices, ascending.
///
/// - `sphere_positions`: #V sphere-map positions (normally unit length; only the direction is used).
/// - `margin_fraction`: fraction of each of the theta and phi ranges counted as margin; the seed's value is
///   [`SEED_BORDER_MARGIN`] = 0.1. Clamped to `[0, 0.5]`. Even with 0, points exactly on a pole or on the
///   `phi = 0` seam count (the bounds are inclusive).
pub fn border_vertices(sphere_positions: &[Vec3], margin_fraction: f64) -> Vec<usize> {
    sphere_positions
        .iter()
        .enumerate()
        .filter(|(_, p)| is_border_position(**p, margin_fraction))
        .map(|(i, _)| i)
        .collect()
}

/// Border flags of the *source* vertices taken on the *target* grid, as the seed evaluates them: source
/// vertex `s` is a border vertex when its ground-truth target vertex `t(s)` lies in the margins of the target
/// sphere map (`target_sphere[t(s)]`, see [`is_border_position`]). These are the matches the
/// equirectangular grid has to carry across its poles and seam.
///
/// - `target_sphere`: #Vt target sphere-map positions in the frame of the registration grid (before the
///   flow; only directions are used);
/// - `truth`: the ground truth; `source_vertices`: #Vs. Sources without a ground truth are not flagged.
///
/// Returns #Vs flags.
///
/// # Errors
/// As [`GroundTruth::resolve`] (wrong counts, indices out of range).
pub fn border_sources_on_target(
    target_sphere: &[Vec3],
    truth: &GroundTruth,
    source_vertices: usize,
    margin_fraction: f64,
) -> Result<Vec<bool>> {
    let (src, tgt) = truth.resolve(source_vertices, target_sphere.len())?;
    let mut flags = vec![false; source_vertices];
    for (s, t) in src.into_iter().zip(tgt) {
        flags[s] = is_border_position(target_sphere[t], margin_fraction);
    }
    Ok(flags)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn border_sources_follow_their_ground_truth_on_the_target() {
        // target vertex 0 at the north pole (border), 1 on the equator at phi = pi (interior)
        let tgt = [Vec3::Z, Vec3::new(-1.0, 0.0, 0.0)];
        let truth = GroundTruth::Pairs { src: vec![2, 0], tgt: vec![0, 1] };
        assert_eq!(border_sources_on_target(&tgt, &truth, 3, SEED_BORDER_MARGIN).unwrap(), vec![false, false, true]);
        let id = border_sources_on_target(&tgt, &GroundTruth::Identity, 2, SEED_BORDER_MARGIN).unwrap();
        assert_eq!(id, vec![true, false]);
        assert!(border_sources_on_target(&tgt, &GroundTruth::Identity, 3, SEED_BORDER_MARGIN).is_err());
    }

    #[test]
    fn angles_follow_iso_convention() {
        let (t, p) = sphere_angles(Vec3::new(0.0, 0.0, 2.0));
        assert!(t.abs() < 1e-15 && p == 0.0);
        let (t, p) = sphere_angles(Vec3::new(0.0, -1.0, 0.0));
        assert!((t - PI / 2.0).abs() < 1e-15 && (p - 1.5 * PI).abs() < 1e-15);
        assert!(sphere_angles(Vec3::ZERO).0.is_nan());
    }
}
