//! Finite-element mass matrices of piecewise-linear functions on a triangle mesh.
//!
//! Consistent mass: per triangle of area `A`, `A/6` on the diagonal and `A/12` off the diagonal
//! (`M_ij = integral phi_i phi_j`). Lumped mass: the diagonal of row sums, `A/3` per triangle corner
//! (barycentric vertex areas). In both, the sum of all entries is the surface area and `M` scales with
//! the square of a uniform scaling of the mesh.

use super::cotan_laplacian::FemPattern;
use crate::math::{triangle_area, Real, Vec3};
use crate::mesh::TriMesh;
use nalgebra_sparse::{pattern::SparsityPattern, CscMatrix};

/// Which mass matrix to assemble.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub enum MassKind {
    /// Consistent (full FEM) mass: `A/6` diagonal, `A/12` off-diagonal per triangle.
    Consistent,
    /// Lumped (diagonal) mass: row sums of the consistent mass, `A/3` per triangle corner.
    #[default]
    Lumped,
}

/// Lumped (barycentric) vertex areas, #V: one third of the area of every incident face, in model units
/// squared. Sums to the surface area.
///
/// # Panics
/// If a face index is out of range (validate the mesh first).
pub fn lumped_mass(mesh: &TriMesh) -> Vec<Real> {
    lumped_mass_of(&mesh.positions, &mesh.faces)
}

/// [`lumped_mass`] from raw positions (#V) and faces (#F).
///
/// # Panics
/// If a face index is out of range.
pub fn lumped_mass_of(positions: &[Vec3], faces: &[[usize; 3]]) -> Vec<Real> {
    let mut m = vec![0.0; positions.len()];
    for f in faces {
        let a = triangle_area(positions[f[0]], positions[f[1]], positions[f[2]]) / 3.0;
        for &i in f {
            m[i] += a;
        }
    }
    m
}

/// Assembles the consistent mass of `positions` (#V) into `values` (overwritten) on `pattern`.
///
/// # Panics
/// If `values.len() != pattern.nnz()` or `faces` does not match the pattern.
pub fn consistent_mass_into(positions: &[Vec3], faces: &[[usize; 3]], pattern: &FemPattern, values: &mut [Real]) {
    assert_eq!(values.len(), pattern.nnz());
    values.iter_mut().for_each(|v| *v = 0.0);
    for (f, face) in faces.iter().enumerate() {
        let area = triangle_area(positions[face[0]], positions[face[1]], positions[face[2]]);
        let s = pattern.face_slots(f);
        for a in 0..3 {
            for b in 0..3 {
                values[s[3 * a + b]] += if a == b { area / 6.0 } else { area / 12.0 };
            }
        }
    }
}

/// The mass matrix of `mesh`, #V x #V, model units squared.
///
/// `Consistent`: per triangle `A/6` diagonal and `A/12` off-diagonal, stored on the vertex-adjacency
/// pattern (both triangles). `Lumped`: diagonal matrix of [`lumped_mass`]. The entries of either sum to the
/// surface area.
///
/// # Panics
/// If a face index is out of range (validate the mesh first).
pub fn mass_matrix(mesh: &TriMesh, kind: MassKind) -> CscMatrix<Real> {
    match kind {
        MassKind::Consistent => {
            let pattern = FemPattern::new(mesh);
            let mut values = vec![0.0; pattern.nnz()];
            consistent_mass_into(&mesh.positions, &mesh.faces, &pattern, &mut values);
            pattern.to_csc(values)
        }
        MassKind::Lumped => diagonal_matrix(lumped_mass(mesh)),
    }
}

/// A diagonal CSC matrix with the given diagonal (#V).
pub fn diagonal_matrix(diagonal: Vec<Real>) -> CscMatrix<Real> {
    let n = diagonal.len();
    let pattern = SparsityPattern::try_from_offsets_and_indices(n, n, (0..=n).collect(), (0..n).collect())
        .expect("diagonal pattern is valid");
    CscMatrix::try_from_pattern_and_values(pattern, diagonal).expect("lengths match")
}
