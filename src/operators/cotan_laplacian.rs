//! The cotangent (FEM) stiffness matrix of piecewise-linear functions on a triangle mesh.
//!
//! Convention: the textbook linear-FEM stiffness `S_ij = integral grad phi_i . grad phi_j`, i.e.
//! `S_ij = -1/2 (cot a_ij + cot b_ij)` for an edge (i, j) with opposite angles `a_ij`, `b_ij`, and
//! `S_ii = -sum_{j != i} S_ij`. `S` is symmetric positive semi-definite with `S 1 = 0`; it is *minus* the
//! (weak) Laplace-Beltrami operator. The base method's (DenseP2PCorr) matrix is `4 S`, so its time steps
//! and eigenvalues relate to ours by a factor 4 (its CMCF step 0.1 is 0.4 here).
//!
//! [`FemPattern`] holds the vertex-adjacency sparsity pattern (diagonal included) together with, for every
//! face, the slots of its 9 local entries, so that stiffness and consistent mass can be (re)assembled into
//! a value array without rebuilding the matrix structure (used by the curvature flow, which refactors the
//! same pattern every step).

use crate::math::{Real, Vec3};
use crate::mesh::TriMesh;
use nalgebra_sparse::{pattern::SparsityPattern, CscMatrix};

/// Sparsity pattern of the vertex adjacency of a mesh (#V x #V, diagonal included, sorted row indices per
/// column) and the value slot of every face's local 3x3 block.
#[derive(Debug, Clone)]
pub struct FemPattern {
    n: usize,
    col_offsets: Vec<usize>,
    row_indices: Vec<usize>,
    /// For face f, `face_slots[f][3 * a + b]` is the index in the value array of entry
    /// (row = faces[f][a], col = faces[f][b]).
    face_slots: Vec<[usize; 9]>,
    /// Slot of the diagonal entry of every vertex, #V.
    diagonal_slots: Vec<usize>,
}

impl FemPattern {
    /// Builds the pattern of `mesh`'s vertex adjacency (every vertex has a diagonal entry, also an
    /// isolated one).
    ///
    /// # Panics
    /// If a face index is out of range (validate the mesh first).
    pub fn new(mesh: &TriMesh) -> Self {
        Self::from_faces(mesh.vertex_count(), &mesh.faces)
    }

    /// [`FemPattern::new`] from a vertex count and faces (#F).
    ///
    /// # Panics
    /// If a face index is `>= vertex_count`.
    pub fn from_faces(vertex_count: usize, faces: &[[usize; 3]]) -> Self {
        let n = vertex_count;
        // Column lists of neighbours (undirected, both directions), plus the diagonal.
        let mut counts = vec![1usize; n + 1];
        for f in faces {
            for a in 0..3 {
                counts[f[a]] += 2; // each face corner touches two other vertices (duplicates removed below)
            }
        }
        let mut start = vec![0usize; n + 1];
        for i in 0..n {
            start[i + 1] = start[i] + counts[i];
        }
        let mut fill = start.clone();
        let mut raw = vec![0usize; start[n]];
        for i in 0..n {
            raw[fill[i]] = i;
            fill[i] += 1;
        }
        for f in faces {
            for a in 0..3 {
                let i = f[a];
                raw[fill[i]] = f[(a + 1) % 3];
                raw[fill[i] + 1] = f[(a + 2) % 3];
                fill[i] += 2;
            }
        }
        let mut col_offsets = Vec::with_capacity(n + 1);
        let mut row_indices = Vec::with_capacity(raw.len() / 2 + n);
        col_offsets.push(0);
        for j in 0..n {
            let col = &mut raw[start[j]..fill[j]];
            col.sort_unstable();
            let mut last = usize::MAX;
            for &r in col.iter() {
                if r != last {
                    row_indices.push(r);
                    last = r;
                }
            }
            col_offsets.push(row_indices.len());
        }
        let slot = |r: usize, c: usize| -> usize {
            let lo = col_offsets[c];
            let hi = col_offsets[c + 1];
            lo + row_indices[lo..hi].binary_search(&r).expect("entry in pattern")
        };
        let face_slots = faces
            .iter()
            .map(|f| {
                let mut s = [0usize; 9];
                for a in 0..3 {
                    for b in 0..3 {
                        s[3 * a + b] = slot(f[a], f[b]);
                    }
                }
                s
            })
            .collect();
        let diagonal_slots = (0..n).map(|i| slot(i, i)).collect();
        Self { n, col_offsets, row_indices, face_slots, diagonal_slots }
    }

    /// Matrix dimension #V.
    pub fn dim(&self) -> usize {
        self.n
    }

    /// Number of stored entries (length of a value array for this pattern).
    pub fn nnz(&self) -> usize {
        self.row_indices.len()
    }

    /// Value slot of the diagonal entry of each vertex, #V.
    pub fn diagonal_slots(&self) -> &[usize] {
        &self.diagonal_slots
    }

    /// Value slots of face `f`'s local 3x3 block, `slots[3 * a + b]` = entry `(faces[f][a], faces[f][b])`.
    ///
    /// # Panics
    /// If `f` is out of range.
    pub fn face_slots(&self, f: usize) -> &[usize; 9] {
        &self.face_slots[f]
    }

    /// Builds a CSC matrix with this pattern and the given values.
    ///
    /// # Panics
    /// If `values.len() != self.nnz()`.
    pub fn to_csc(&self, values: Vec<Real>) -> CscMatrix<Real> {
        assert_eq!(values.len(), self.nnz(), "value array length must equal the pattern's nnz");
        // SAFETY-free path: the pattern was built sorted and without duplicates.
        let pattern = SparsityPattern::try_from_offsets_and_indices(
            self.n,
            self.n,
            self.col_offsets.clone(),
            self.row_indices.clone(),
        )
        .expect("valid pattern by construction");
        CscMatrix::try_from_pattern_and_values(pattern, values).expect("lengths match")
    }
}

/// Half-cotangents of the three angles of triangle (p0, p1, p2): `w[a] = cot(angle at corner a) / 2`.
/// Degenerate (zero-area) triangles give zeros.
#[inline]
pub(crate) fn half_cotangents(p: [Vec3; 3]) -> [Real; 3] {
    let mut w = [0.0; 3];
    let twice_area = (p[1] - p[0]).cross(p[2] - p[0]).length();
    if !(twice_area > Real::MIN_POSITIVE) || !twice_area.is_finite() {
        return w;
    }
    for a in 0..3 {
        let u = p[(a + 1) % 3] - p[a];
        let v = p[(a + 2) % 3] - p[a];
        w[a] = 0.5 * u.dot(v) / twice_area;
    }
    w
}

/// Assembles the cotangent stiffness of `positions` (#V, with `pattern`'s faces) into `values`
/// (overwritten, length `pattern.nnz()`).
///
/// # Panics
/// If `values.len() != pattern.nnz()` or `faces` does not match the pattern.
pub fn cotan_stiffness_into(positions: &[Vec3], faces: &[[usize; 3]], pattern: &FemPattern, values: &mut [Real]) {
    assert_eq!(values.len(), pattern.nnz());
    assert_eq!(faces.len(), pattern.face_slots.len());
    values.iter_mut().for_each(|v| *v = 0.0);
    for (f, face) in faces.iter().enumerate() {
        let w = half_cotangents([positions[face[0]], positions[face[1]], positions[face[2]]]);
        let s = &pattern.face_slots[f];
        for a in 0..3 {
            // Edge opposite corner a joins corners b and c.
            let b = (a + 1) % 3;
            let c = (a + 2) % 3;
            values[s[3 * b + c]] -= w[a];
            values[s[3 * c + b]] -= w[a];
            values[s[3 * b + b]] += w[a];
            values[s[3 * c + c]] += w[a];
        }
    }
}

/// The cotangent stiffness matrix `S` of `mesh`, #V x #V (textbook scaling, see the module docs).
///
/// `S_ij = -1/2 (cot a_ij + cot b_ij)` for each edge, `S_ii = -sum_j S_ij`; symmetric positive
/// semi-definite, `S 1 = 0`, invariant under uniform scaling of the mesh. Both triangles of the matrix are
/// stored. The base method's stiffness is `4 S`.
///
/// # Panics
/// If a face index is out of range (validate the mesh first).
pub fn cotan_stiffness(mesh: &TriMesh) -> CscMatrix<Real> {
    let pattern = FemPattern::new(mesh);
    let mut values = vec![0.0; pattern.nnz()];
    cotan_stiffness_into(&mesh.positions, &mesh.faces, &pattern, &mut values);
    pattern.to_csc(values)
}
