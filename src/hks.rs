//! Heat kernel signatures (Sun, Ovsjanikov, Guibas, *A concise and provably informative multi-scale
//! signature based on heat diffusion*, SGP 2009) — METHOD.md stage 4.
//!
//! On a copy of the mesh that is centred at its area centroid and scaled to unit total area (so that the
//! diffusion times are scale-free), the `k` smallest eigenpairs of `S phi = lambda M phi` are computed once
//! ([`crate::operators::eigen`]: cotangent stiffness `S`, FEM mass `M`, `M`-orthonormal `phi_i`, `lambda_0 = 0`
//! included) and
//!
//! `HKS(x, t) = sum_{i < k} exp(-lambda_i t) phi_i(x)^2`
//!
//! is evaluated per vertex for each time `t` (unit-area time units). The signal is invariant to rigid
//! motions and, thanks to the normalisation, to uniform scaling. The truncation error at time `t` is about
//! `exp(-lambda_k t)`, i.e. negligible for `t >= 0.01` with `k = 200` on a unit-area shape
//! (`lambda_200 ~ 4 pi 200 ~ 2500`).
//!
//! Signals live on vertices. The sphere map keeps vertex identity, so the signal on the sphere is the same
//! vector, reused with the spherical positions.

use crate::mesh::TriMesh;
use crate::operators::eigen::{smallest_eigenpairs_with_progress, EigenOptions, EigenPairs};
use crate::operators::{cotan_stiffness, mass_matrix, MassKind};
use crate::progress::Progress;
use crate::{Error, MeshError, Result};

/// Options of the heat kernel signature.
#[derive(Debug, Clone, PartialEq)]
pub struct HksOptions {
    /// Number of eigenpairs (smallest first, `lambda_0 = 0` included). Default 200 (METHOD.md). Clamped to
    /// `#V - 1` on small meshes; must be at least 1.
    pub k: usize,
    /// Diffusion times on the unit-area shape (dimensionless: area units). Default
    /// `[1, 0.5, 0.25, 0.125, 0.0625, 0.01]` (METHOD.md: coarse times drive rotation and coarse flow levels,
    /// fine times the fine levels). Each must be positive and finite.
    pub times: Vec<f64>,
    /// Mass matrix of the eigenproblem. Default [`MassKind::Consistent`] (the FEM mass of METHOD.md; the
    /// lumped variant gives slightly lower eigenvalues and a sparser factor).
    pub mass: MassKind,
}

impl Default for HksOptions {
    fn default() -> Self {
        Self { k: 200, times: vec![1.0, 0.5, 0.25, 0.125, 0.0625, 0.01], mass: MassKind::Consistent }
    }
}

/// Eigenpairs of a unit-area shape, computed once, for evaluating the HKS at many times.
#[derive(Debug, Clone, PartialEq)]
pub struct HksSolver {
    pairs: EigenPairs,
}

impl HksSolver {
    /// Normalises `mesh` to unit area about its area centroid and computes `min(opts.k, #V - 1)` eigenpairs
    /// (`opts.times` is not used here). Reports stage `"eigensolver"` to `progress`.
    ///
    /// # Errors
    /// [`MeshError::Empty`] / [`MeshError::IndexOutOfRange`] / [`MeshError::NonFinite`] for meshes that cannot
    /// be processed (fewer than 3 vertices, no faces, bad indices, NaN, zero area); [`Error::InvalidOption`]
    /// for `k == 0`; eigensolver errors ([`crate::NumericalError`]) and [`Error::Cancelled`].
    pub fn new(mesh: &TriMesh, opts: &HksOptions, progress: &Progress) -> Result<Self> {
        check_mesh(mesh)?;
        if opts.k == 0 {
            return Err(Error::InvalidOption { name: "k", message: "at least one eigenpair is needed".into() });
        }
        let (unit, _) = mesh.normalized_unit_area();
        let n = unit.vertex_count();
        let s = cotan_stiffness(&unit);
        let m = mass_matrix(&unit, opts.mass);
        let eo = EigenOptions { k: opts.k.min(n - 1), ..Default::default() };
        let pairs = smallest_eigenpairs_with_progress(&s, &m, &eo, progress)?;
        Ok(Self { pairs })
    }

    /// Wraps precomputed eigenpairs (e.g. from [`crate::operators::eigen::smallest_eigenpairs`]); their units
    /// define the time units of [`HksSolver::evaluate`].
    pub fn from_eigenpairs(pairs: EigenPairs) -> Self {
        Self { pairs }
    }

    /// The eigenpairs (of the unit-area copy when built by [`HksSolver::new`]).
    pub fn eigenpairs(&self) -> &EigenPairs {
        &self.pairs
    }

    /// The eigenpairs, without copying them.
    pub fn into_eigenpairs(self) -> EigenPairs {
        self.pairs
    }

    /// Number of vertices.
    pub fn vertex_count(&self) -> usize {
        self.pairs.n
    }

    /// `HKS(x, t)` for every vertex `x`, #V. `t` is in unit-area time units; any finite `t` is evaluated
    /// (`t <= 0` is outside the usual use and is dominated by truncation).
    pub fn evaluate(&self, t: f64) -> Vec<f64> {
        let n = self.pairs.n;
        let mut out = vec![0.0; n];
        for (i, &lam) in self.pairs.values.iter().enumerate() {
            // lambda_0 may be -1e-12 or so: clamp so that exp(-lambda t) <= 1 for the kernel mode.
            let w = (-lam.max(0.0) * t).exp();
            if w == 0.0 {
                continue;
            }
            for (o, p) in out.iter_mut().zip(self.pairs.vector(i)) {
                *o += w * p * p;
            }
        }
        out
    }

    /// [`HksSolver::evaluate`] at each of `times`: one vector of #V per time.
    pub fn evaluate_many(&self, times: &[f64]) -> Vec<Vec<f64>> {
        times.iter().map(|&t| self.evaluate(t)).collect()
    }
}

/// Heat kernel signature of `mesh` at `opts.times`: one `Vec` of #V values per time, computed on the
/// unit-area centred copy (see the module docs).
///
/// # Errors
/// [`Error::InvalidOption`] when `times` is empty or has a non-positive / non-finite entry, or `k == 0`;
/// otherwise as [`HksSolver::new`].
pub fn hks(mesh: &TriMesh, opts: &HksOptions, progress: &Progress) -> Result<Vec<Vec<f64>>> {
    if opts.times.is_empty() {
        return Err(Error::InvalidOption { name: "times", message: "no diffusion times given".into() });
    }
    if let Some(t) = opts.times.iter().find(|t| !(t.is_finite() && **t > 0.0)) {
        return Err(Error::InvalidOption { name: "times", message: format!("{t} (must be positive and finite)") });
    }
    let solver = HksSolver::new(mesh, opts, progress)?;
    Ok(solver.evaluate_many(&opts.times))
}

/// The checks without which the operators cannot be assembled (full validation is stage 0's job).
fn check_mesh(mesh: &TriMesh) -> Result<()> {
    let nv = mesh.vertex_count();
    if nv < 3 || mesh.faces.is_empty() {
        return Err(MeshError::Empty { vertices: nv, faces: mesh.face_count() }.into());
    }
    for (f, face) in mesh.faces.iter().enumerate() {
        if let Some(&index) = face.iter().find(|&&i| i >= nv) {
            return Err(MeshError::IndexOutOfRange { face: f, index, vertex_count: nv }.into());
        }
    }
    if let Some(vertex) = mesh.positions.iter().position(|p| !p.is_finite()) {
        return Err(MeshError::NonFinite { vertex }.into());
    }
    let area = mesh.area();
    if !(area.is_finite() && area > 0.0) {
        return Err(MeshError::DegenerateFace { face: 0, count: mesh.face_count() }.into());
    }
    Ok(())
}
