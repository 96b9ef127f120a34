//! Signed mean curvature per vertex, smoothed by a heat step, on the unit-area copy of a mesh.
//!
//! `H_i = (S x)_i . n_i / (2 m_i)`: the cotangent stiffness `S` applied to the positions gives the
//! mean-curvature normal times twice the vertex area (`S x = -M Delta x = 2 H M n`), read along the
//! area-weighted vertex normal `n_i` of the counter-clockwise faces. Positive where the surface is convex seen
//! from outside (a sphere of radius `r` has `H = 1/r`), negative in saddles and hollows. Then one implicit
//! heat step `(M + t S) u = M H` smooths it over a distance of about `sqrt(t)`.
//!
//! Units: the mesh is first scaled to unit area, so `H` is in units of 1/sqrt(area) and the smoothing time
//! `t` in units of area. Unlike the heat kernel signature, the mean curvature is extrinsic and signed: it
//! tells a convex kneecap from the hollow behind the knee, the chest from the back, the toes from the heel,
//! which no intrinsic signal of a nearly symmetric body can (used to choose between rotation candidates:
//! [`crate::candidate_selection::signal_correlation`]).

use crate::error::Result;
use crate::math::{Real, Vec3};
use crate::mesh::TriMesh;

use super::{cotan_stiffness, lumped_mass, mass_matrix, MassKind, SparseCholesky};

/// Smoothing time of [`smoothed_mean_curvature`] used by the candidate selection, units of area on the
/// unit-area copy: 1e-3 (smooths over about 0.03 sqrt(area), a few edge lengths of a 5000-vertex shape).
pub const CURVATURE_SMOOTHING: Real = 1e-3;

/// The smoothed signed mean curvature of every vertex (#V, units of 1/sqrt(area)); see the module doc.
/// `smoothing_time` in units of area (0: no smoothing).
///
/// # Errors
/// [`crate::Error::InvalidOption`] for a negative or non-finite `smoothing_time`; the factorisation's
/// errors (a degenerate mesh).
pub fn smoothed_mean_curvature(mesh: &TriMesh, smoothing_time: Real) -> Result<Vec<Real>> {
    if !(smoothing_time.is_finite() && smoothing_time >= 0.0) {
        return Err(crate::Error::InvalidOption {
            name: "smoothing_time",
            message: format!("must be finite and >= 0, got {smoothing_time}"),
        });
    }
    let (unit, _) = mesh.normalized_unit_area();
    let n = unit.vertex_count();
    let s = cotan_stiffness(&unit);
    let mass = lumped_mass(&unit);
    let mut sx = vec![Vec3::ZERO; n];
    for (j, col) in s.col_iter().enumerate() {
        for (&i, &v) in col.row_indices().iter().zip(col.values()) {
            sx[i] += v * unit.positions[j];
        }
    }
    let mut normals = vec![Vec3::ZERO; n];
    for f in &unit.faces {
        let [a, b, c] = [unit.positions[f[0]], unit.positions[f[1]], unit.positions[f[2]]];
        let face_normal = (b - a).cross(c - a);
        for &v in f {
            normals[v] += face_normal;
        }
    }
    let curvature: Vec<Real> = (0..n)
        .map(|i| if mass[i] > 0.0 { sx[i].dot(normals[i].normalize_or_zero()) / (2.0 * mass[i]) } else { 0.0 })
        .collect();
    if smoothing_time == 0.0 {
        return Ok(curvature);
    }
    let system = &mass_matrix(&unit, MassKind::Lumped) + &(s * smoothing_time);
    let chol = SparseCholesky::new(&system)?;
    let mut u: Vec<Real> = (0..n).map(|i| mass[i] * curvature[i]).collect();
    chol.solve_in_place(&mut u);
    Ok(u)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::generate::{icosphere, torus};

    #[test]
    fn a_sphere_has_the_inverse_radius_and_a_torus_changes_sign() {
        // sphere: H = 1 / r with r the radius of the unit-area copy (about 1 / sqrt(4 pi)); the barycentric
        // vertex areas are off at the 12 vertices of valence 5 (H 14% too large there), exact elsewhere
        let sphere = icosphere(3);
        let expected = 1.0 / sphere.normalized_unit_area().0.positions[0].length();
        for t in [0.0, CURVATURE_SMOOTHING] {
            let h = smoothed_mean_curvature(&sphere, t).unwrap();
            let close = h.iter().filter(|&&v| (v / expected - 1.0).abs() < 0.02).count();
            assert!(close as f64 >= 0.95 * h.len() as f64, "t {t}: {close} of {} within 2%", h.len());
            assert!(h.iter().all(|&v| (v / expected - 1.0).abs() < 0.15), "t {t}");
        }
        // torus of major radius R = 1.5 and tube radius r = 1 (about the y axis): H = (R + 2 r cos v) /
        // (2 r (R + r cos v)), so the outer equator (cos v = 1) is convex and the inner one (cos v = -1) a
        // saddle with negative H; their ratio, -1.4, does not depend on the scaling
        let tor = torus(1.5, 1.0, 96, 48);
        let h = smoothed_mean_curvature(&tor, 0.0).unwrap();
        let radial = |i: usize| (tor.positions[i].x.powi(2) + tor.positions[i].z.powi(2)).sqrt();
        let outer = (0..tor.vertex_count()).max_by(|&a, &b| radial(a).total_cmp(&radial(b))).unwrap();
        let inner = (0..tor.vertex_count()).min_by(|&a, &b| radial(a).total_cmp(&radial(b))).unwrap();
        assert!(h[outer] > 0.0 && h[inner] < 0.0, "outer {} inner {}", h[outer], h[inner]);
        assert!((h[outer] / h[inner] + 1.4).abs() < 0.1, "ratio {}", h[outer] / h[inner]);
        assert!(smoothed_mean_curvature(&sphere, -1.0).is_err());
    }
}
