//! Conformalized mean curvature flow (Kazhdan, Solomon, Ben-Chen 2012).
//!
//! The mesh is centred at its area centroid and scaled to unit area. Each step solves
//! `(M_t + d S_0) x_{t+1} = M_t x_t` for the three coordinate columns, where `S_0` is the cotangent
//! stiffness of the *original* (normalised) mesh, kept fixed (that is what makes the flow "conformalized"),
//! and `M_t` the mass matrix of the current positions ([`MassKind`]); then recentres to the area-weighted
//! centroid and rescales to unit area. The system pattern never changes: the AMD ordering and symbolic
//! analysis are done once, each step only refactors numerically.
//!
//! Time step `d` is in the textbook stiffness scaling of [`crate::operators::cotan_stiffness`] and in units
//! of the unit-area surface (area^1 = length^2); the base method's step 0.1 with its 4x stiffness equals
//! `d = 0.4` here.
//!
//! # References
//! M. Kazhdan, J. Solomon, M. Ben-Chen, "Can Mean-Curvature Flow be Modified to be Non-singular?",
//! Computer Graphics Forum 31(5), 2012.

use crate::error::{NumericalError, Result};
use crate::math::{triangle_area, Real, Vec3};
use crate::mesh::TriMesh;
use crate::operators::{consistent_mass_into, cotan_stiffness_into, FemPattern, MassKind, SparseCholesky};
use crate::progress::Progress;

const STAGE: &str = "curvature flow";

/// Result of [`conformalized_mcf`].
#[derive(Debug, Clone)]
pub struct CmcfResult {
    /// Final flowed positions (#V), centred at the area centroid, unit total area (not yet projected).
    pub positions: Vec<Vec3>,
    /// Steps actually run (<= the requested number; fewer when the change tolerance was met).
    pub steps_run: usize,
    /// Relative change of the last step (see [`conformalized_mcf`]).
    pub last_change: Real,
}

/// Centres `positions` at the area-weighted centroid of `faces` and scales to unit total area. Returns the
/// area before rescaling.
pub(crate) fn normalize_unit_area(positions: &mut [Vec3], faces: &[[usize; 3]]) -> Real {
    let mut area = 0.0;
    let mut centroid = Vec3::ZERO;
    for f in faces {
        let (a, b, c) = (positions[f[0]], positions[f[1]], positions[f[2]]);
        let w = triangle_area(a, b, c);
        area += w;
        centroid += w * (a + b + c) / 3.0;
    }
    if !(area > 0.0) || !area.is_finite() {
        return area;
    }
    centroid /= area;
    let s = 1.0 / area.sqrt();
    for p in positions.iter_mut() {
        *p = (*p - centroid) * s;
    }
    area
}

/// Runs the conformalized mean curvature flow on `mesh` (validated, closed).
///
/// - `steps`: maximum number of steps (base method: 100);
/// - `time_step`: `d`, textbook stiffness scaling on the unit-area mesh (0.4 = base method's 0.1);
/// - `tolerance`: stop when the relative change `sqrt(sum_i m_i |x_i^{t+1} - x_i^t|^2)` (lumped mass of the
///   unit-area surface, i.e. the RMS vertex displacement in units of sqrt(total area)) falls below it; 0
///   runs all steps;
/// - `mass`: lumped or consistent `M_t`.
///
/// Progress is reported as `(progress_stage, step / steps)`.
///
/// # Errors
/// [`NumericalError::Diverged`] when positions become non-finite or the surface collapses (area below
/// 1e-12 of the unit area before rescaling); [`NumericalError::NotPositiveDefinite`] if the system cannot
/// be factored; [`crate::Error::Cancelled`] from `progress`.
pub fn conformalized_mcf(
    mesh: &TriMesh,
    steps: usize,
    time_step: Real,
    tolerance: Real,
    mass: MassKind,
    progress: &Progress,
    progress_stage: &str,
) -> Result<CmcfResult> {
    let n = mesh.vertex_count();
    let faces = &mesh.faces;
    let mut x: Vec<Vec3> = mesh.positions.clone();
    let area0 = normalize_unit_area(&mut x, faces);
    if !(area0 > 0.0) || !area0.is_finite() {
        return Err(NumericalError::Diverged { stage: STAGE, message: format!("input area {area0}") }.into());
    }
    let pattern = FemPattern::new(mesh);
    let mut stiffness = vec![0.0; pattern.nnz()];
    cotan_stiffness_into(&x, faces, &pattern, &mut stiffness);
    let mut mass_values = vec![0.0; pattern.nnz()];
    let mut system = vec![0.0; pattern.nnz()];
    let mut lumped = vec![0.0; n];
    let mut rhs = vec![0.0; 3 * n];
    let mut chol: Option<SparseCholesky> = None;
    let mut steps_run = 0;
    let mut last_change = Real::INFINITY;
    progress.report(progress_stage, 0.0)?;
    for step in 0..steps {
        // Mass of the current (unit-area) positions.
        lumped.iter_mut().for_each(|m| *m = 0.0);
        for f in faces {
            let a = triangle_area(x[f[0]], x[f[1]], x[f[2]]) / 3.0;
            for &i in f {
                lumped[i] += a;
            }
        }
        match mass {
            MassKind::Lumped => {
                mass_values.iter_mut().for_each(|v| *v = 0.0);
                for (i, &s) in pattern.diagonal_slots().iter().enumerate() {
                    mass_values[s] = lumped[i];
                }
            }
            MassKind::Consistent => consistent_mass_into(&x, faces, &pattern, &mut mass_values),
        }
        for ((a, &m), &s) in system.iter_mut().zip(&mass_values).zip(&stiffness) {
            *a = m + time_step * s;
        }
        match chol.as_mut() {
            Some(c) => c.refactor_values(&system)?,
            None => chol = Some(SparseCholesky::new(&pattern.to_csc(system.clone()))?),
        }
        // rhs = M_t x_t, three columns.
        match mass {
            MassKind::Lumped => {
                for i in 0..n {
                    for d in 0..3 {
                        rhs[d * n + i] = lumped[i] * x[i][d];
                    }
                }
            }
            MassKind::Consistent => {
                rhs.iter_mut().for_each(|v| *v = 0.0);
                for face in faces {
                    let area = triangle_area(x[face[0]], x[face[1]], x[face[2]]);
                    let sum = x[face[0]] + x[face[1]] + x[face[2]];
                    for &i in face {
                        // (A/6) x_i + (A/12) (x_j + x_k) = (A/12) (x_i + sum)
                        let v = (x[i] + sum) * (area / 12.0);
                        for d in 0..3 {
                            rhs[d * n + i] += v[d];
                        }
                    }
                }
            }
        }
        let c = chol.as_ref().expect("factored above");
        c.solve_columns_in_place(&mut rhs, 3);
        let mut next: Vec<Vec3> = (0..n).map(|i| Vec3::new(rhs[i], rhs[n + i], rhs[2 * n + i])).collect();
        if next.iter().any(|p| !p.is_finite()) {
            return Err(NumericalError::Diverged {
                stage: STAGE,
                message: format!("non-finite positions at step {}", step + 1),
            }
            .into());
        }
        let area = normalize_unit_area(&mut next, faces);
        if !(area > 1e-12) || !area.is_finite() {
            return Err(NumericalError::Diverged {
                stage: STAGE,
                message: format!("surface collapsed at step {} (area {area:e} of unit area)", step + 1),
            }
            .into());
        }
        let change: Real = (0..n).map(|i| lumped[i] * (next[i] - x[i]).length_squared()).sum::<Real>().sqrt();
        x = next;
        steps_run = step + 1;
        last_change = change;
        progress.report(progress_stage, steps_run as Real / steps as Real)?;
        if change < tolerance {
            break;
        }
    }
    Ok(CmcfResult { positions: x, steps_run, last_change })
}
