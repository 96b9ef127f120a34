//! Spherical parameterisation of a genus-zero mesh: conformalized mean curvature flow to the sphere
//! ([`cmcf`]), Moebius centring ([`moebius`]) and authalic (area-equalising) evolution ([`authalic`]).
//!
//! [`sphere_map`] chains them (METHOD.md stages 1-3) and returns one unit vector per vertex (same vertex
//! order as the input) plus [`SphereDiagnostics`].
//!
//! Conventions: an *inverted* spherical triangle is a counter-clockwise face with `a.(b x c) <= 0` on the
//! unit sphere ([`count_inverted`]). *Area distortion* ([`area_distortion`]) is the (unweighted, each face
//! counts once) standard deviation over faces of `ln(normalised spherical area / normalised original
//! area)`, with spherical areas of the geodesic triangles normalised by their sum and original areas by the
//! surface area.
//!
//! # References
//! - M. Kazhdan, J. Solomon, M. Ben-Chen, "Can Mean-Curvature Flow be Modified to be Non-singular?",
//!   CGF 31(5), 2012.
//! - A. Baden, K. Crane, M. Kazhdan, "Möbius Registration", CGF 37(5), 2018.
//! - Lee & Kazhdan, "Dense Point to Point Correspondences Between Genus Zero Shapes", CGF 38(5), 2019
//!   (the base method's authalic stage, replaced here by [`authalic::authalic_evolution`]).

pub mod authalic;
pub mod cmcf;
pub mod moebius;
pub mod tutte;
pub mod untangle;

pub use authalic::{authalic_evolution, orient, spherical_triangle_area, AuthalicOptions, AuthalicReport};
pub use tutte::{tutte_sphere, Lift};
pub use untangle::{untangle, UntangleReport};
pub use cmcf::{conformalized_mcf, CmcfResult};
pub use moebius::{moebius_centre, moebius_inversion, spherical_centre};

use crate::clock::StageTimer;
use crate::error::{Error, MeshError, NumericalError, Result};
use crate::math::{Real, Vec3};
use crate::mesh::TriMesh;
use crate::operators::MassKind;
use crate::progress::Progress;

/// Progress stage name of the curvature flow.
pub const STAGE_CMCF: &str = "sphere: curvature flow";
/// Progress stage name of the authalic evolution.
pub const STAGE_AUTHALIC: &str = "sphere: authalic";

/// Options of [`sphere_map`].
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SphereMapOptions {
    /// Maximum curvature-flow steps. Default 100 (the base method's count).
    pub cmcf_steps: usize,
    /// Curvature-flow time step `d` in `(M_t + d S_0) x' = M_t x`, with the textbook stiffness
    /// ([`crate::operators::cotan_stiffness`]) on the unit-area mesh (units: area of the unit-area
    /// surface). Default 0.4, which is the base method's 0.1 with its 4x stiffness.
    pub cmcf_time_step: Real,
    /// Stop the flow early when the RMS vertex displacement of a step (in units of sqrt(area) of the
    /// unit-area surface) falls below this. 0 runs all steps. Default 5e-3: the flow becomes spherical in
    /// 20-30 steps on the test data and then only slides vertices tangentially at ~2e-3 per step, which
    /// the authalic stage undoes anyway.
    pub cmcf_tolerance: Real,
    /// Mass matrix `M_t` of the flow. Default [`MassKind::Lumped`] (diagonal, keeps the system an
    /// M-matrix-like SPD system and is cheaper; the consistent one gives nearly the same sphere).
    pub cmcf_mass: MassKind,
    /// Moebius centring iterations after the flow (Gauss-Newton). Default 50.
    pub moebius_iterations: usize,
    /// Moebius centring stops when the weighted centre's norm is below this. Default 1e-10.
    pub moebius_tolerance: Real,
    /// Run the authalic evolution. Default true.
    pub authalic: bool,
    /// Parameters of the authalic evolution (see [`AuthalicOptions`] for its defaults).
    pub authalic_options: AuthalicOptions,
}

impl Default for SphereMapOptions {
    fn default() -> Self {
        Self {
            cmcf_steps: 100,
            cmcf_time_step: 0.4,
            cmcf_tolerance: 5e-3,
            cmcf_mass: MassKind::Lumped,
            moebius_iterations: 50,
            moebius_tolerance: 1e-10,
            authalic: true,
            authalic_options: AuthalicOptions::default(),
        }
    }
}

/// Figures measured by [`sphere_map`].
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct SphereDiagnostics {
    /// Inverted spherical triangles of the initial map: right after projecting the curvature flow to the
    /// sphere, or of the Tutte fallback (see `initial_map`).
    pub inverted_after_cmcf: usize,
    /// Which initial map the authalic stage started from: `"curvature flow"` (the normal case),
    /// `"Tutte, stereographic"` or `"Tutte, gnomonic"` (the fallbacks of [`sphere_map`]).
    pub initial_map: String,
    /// Why the curvature flow's map was not used (`None` in the normal case).
    pub fallback_reason: Option<String>,
    /// Inverted spherical triangles of the returned map.
    pub inverted_final: usize,
    /// [`area_distortion`] after the curvature flow and Moebius centring.
    pub area_distortion_cmcf: Real,
    /// [`area_distortion`] of the returned map.
    pub area_distortion_final: Real,
    /// Curvature-flow steps run.
    pub cmcf_steps_run: usize,
    /// Authalic iterations with an accepted step (0 when disabled).
    pub authalic_iterations: usize,
    /// Patches re-embedded by the untangler before the authalic descent (0 when disabled).
    pub untangle_patches: usize,
    /// Wall-clock seconds per stage ("cmcf", "moebius", "authalic").
    pub stage_seconds: Vec<(String, f64)>,
}

/// A spherical parameterisation.
#[derive(Debug, Clone, PartialEq)]
pub struct SphereMap {
    /// #V unit vectors, same vertex order as the input mesh.
    pub positions: Vec<Vec3>,
    /// What happened on the way.
    pub diagnostics: SphereDiagnostics,
}

/// Number of inverted spherical triangles: faces (#F, counter-clockwise) with `a.(b x c) <= 0` for
/// `positions` (#V) on the unit sphere centred at the origin (evaluated as [`orient`] for precision).
///
/// # Panics
/// If a face index is out of range.
pub fn count_inverted(positions: &[Vec3], faces: &[[usize; 3]]) -> usize {
    faces
        .iter()
        .filter(|f| !(orient(positions[f[0]], positions[f[1]], positions[f[2]]) > 0.0))
        .count()
}

/// Area distortion of a spherical map: the unweighted standard deviation over faces of
/// `ln((|Omega_T| / sum |Omega|) / (A_T / A))`, where `Omega_T` is the spherical (geodesic) triangle area of
/// `sphere_positions` (#V unit vectors) and `A_T` the face area of `original`. Zero areas are floored at
/// 1e-300 so the figure stays finite (and large).
///
/// # Panics
/// If `sphere_positions.len() != original.vertex_count()` or a face index is out of range.
pub fn area_distortion(original: &TriMesh, sphere_positions: &[Vec3]) -> Real {
    assert_eq!(sphere_positions.len(), original.vertex_count());
    let a0 = original.face_areas();
    let total0: Real = a0.iter().sum();
    let omega: Vec<Real> = original
        .faces
        .iter()
        .map(|f| spherical_triangle_area(sphere_positions[f[0]], sphere_positions[f[1]], sphere_positions[f[2]]).abs())
        .collect();
    let total: Real = omega.iter().sum();
    let nf = original.face_count();
    if nf == 0 || !(total > 0.0) || !(total0 > 0.0) {
        return 0.0;
    }
    let logs: Vec<Real> = omega
        .iter()
        .zip(&a0)
        .map(|(o, a)| ((o / total).max(1e-300) / (a / total0).max(1e-300)).ln())
        .collect();
    let mean = logs.iter().sum::<Real>() / nf as Real;
    (logs.iter().map(|l| (l - mean).powi(2)).sum::<Real>() / nf as Real).sqrt()
}

fn check_input(mesh: &TriMesh) -> Result<()> {
    let (nv, nf) = (mesh.vertex_count(), mesh.face_count());
    if nv < 4 || nf < 4 {
        return Err(MeshError::Empty { vertices: nv, faces: nf }.into());
    }
    if let Some(v) = mesh.positions.iter().position(|p| !p.is_finite()) {
        return Err(MeshError::NonFinite { vertex: v }.into());
    }
    for (f, face) in mesh.faces.iter().enumerate() {
        if let Some(&i) = face.iter().find(|&&i| i >= nv) {
            return Err(MeshError::IndexOutOfRange { face: f, index: i, vertex_count: nv }.into());
        }
    }
    let areas = mesh.face_areas();
    let mean = areas.iter().sum::<Real>() / nf as Real;
    let bad: Vec<usize> =
        (0..nf).filter(|&f| !(areas[f] > crate::math::DEGENERATE_AREA_REL * mean)).collect();
    if let Some(&first) = bad.first() {
        return Err(MeshError::DegenerateFace { face: first, count: bad.len() }.into());
    }
    Ok(())
}

fn check_options(opts: &SphereMapOptions) -> Result<()> {
    let bad = |name: &'static str, message: &str| Err(Error::InvalidOption { name, message: message.to_string() });
    if !(opts.cmcf_time_step > 0.0) || !opts.cmcf_time_step.is_finite() {
        return bad("cmcf_time_step", "must be a positive finite number");
    }
    if !(opts.cmcf_tolerance >= 0.0) {
        return bad("cmcf_tolerance", "must be >= 0");
    }
    if opts.cmcf_steps == 0 {
        return bad("cmcf_steps", "must be >= 1");
    }
    let a = &opts.authalic_options;
    if !(a.preconditioner_eps > 0.0) || !(a.max_step > 0.0) || !(a.tolerance >= 0.0) || !(a.energy_target >= 0.0)
        || !(a.distortion_target >= 0.0)
    {
        return bad("authalic_options", "preconditioner_eps and max_step must be > 0, tolerance, energy_target and distortion_target >= 0");
    }
    Ok(())
}

/// Maps a closed genus-zero mesh to the unit sphere: conformalized mean curvature flow, projection,
/// Moebius centring (weights = original face areas normalised), then (optionally) authalic evolution.
///
/// `mesh` should be validated (closed, manifold, genus zero; see [`crate::mesh::validate()`]); this function
/// re-checks only what it needs to avoid panics (indices, finiteness, degenerate faces). The result
/// depends only on the shape: it is equivariant under rotation and invariant under translation and
/// uniform scaling of the input (up to round-off).
///
/// Progress stages: [`STAGE_CMCF`], [`STAGE_AUTHALIC`].
///
/// # Errors
/// [`MeshError`] for unusable input; [`Error::InvalidOption`]; [`crate::NumericalError::Diverged`] when the
/// flow blows up or collapses; [`crate::NumericalError::NotPositiveDefinite`] if a system cannot be
/// factored; [`crate::NumericalError::NotConverged`] when the authalic stage's untangler cannot remove the
/// curvature flow's inverted triangles (so a map returned with `authalic` on is never inverted);
/// [`Error::Cancelled`] from `progress`. With `authalic` off, the flow's inverted triangles are only
/// counted in the diagnostics.
pub fn sphere_map(mesh: &TriMesh, opts: &SphereMapOptions, progress: &Progress) -> Result<SphereMap> {
    check_input(mesh)?;
    check_options(opts)?;
    let mut timer = StageTimer::start();
    let areas = mesh.face_areas();
    let total: Real = areas.iter().sum();
    let weights: Vec<Real> = areas.iter().map(|a| a / total).collect();
    let flow = conformalized_mcf(
        mesh,
        opts.cmcf_steps,
        opts.cmcf_time_step,
        opts.cmcf_tolerance,
        opts.cmcf_mass,
        progress,
        STAGE_CMCF,
    );
    timer.mark("cmcf");
    let mut cmcf_steps_run = 0;
    // Why the flow's map is not used: it diverged, or it did not settle (on strongly graded meshes the flow
    // drifts along the Moebius group, on STL cylinders it degenerates; both grow the step without bound).
    let mut fallback_reason = match flow {
        Ok(f) => {
            cmcf_steps_run = f.steps_run;
            if opts.cmcf_tolerance > 0.0 && !(f.last_change < opts.cmcf_tolerance) {
                Some(format!(
                    "curvature flow did not settle in {} steps (last RMS step {:.2e}, tolerance {:.1e})",
                    f.steps_run, f.last_change, opts.cmcf_tolerance
                ))
            } else {
                let mut positions: Vec<Vec3> = f.positions.iter().map(|p| p.normalize_or(Vec3::Z)).collect();
                let inverted = count_inverted(&positions, &mesh.faces);
                moebius_centre(&mut positions, &mesh.faces, &weights, opts.moebius_iterations, opts.moebius_tolerance);
                timer.mark("moebius");
                match finish(mesh, &weights, positions, inverted, "curvature flow", None, cmcf_steps_run, opts, progress, &mut timer) {
                    Ok(map) => return Ok(map),
                    Err(Error::Numerical(NumericalError::InvertedRemain { inverted, faces, .. })) => {
                        Some(format!("curvature flow map: {inverted} of {faces} inverted triangles left by untangling"))
                    }
                    Err(e) => return Err(e),
                }
            }
        }
        Err(Error::Numerical(e @ NumericalError::Diverged { .. })) => Some(e.to_string()),
        Err(e) => return Err(e),
    };
    // Fallbacks: a global Tutte embedding, lifted conformally, then orientation-exactly.
    let mut tried = Vec::new();
    let mut fewest = mesh.face_count();
    for (lift, name) in [(Lift::Stereographic, "Tutte, stereographic"), (Lift::Gnomonic, "Tutte, gnomonic")] {
        let mut positions = tutte_sphere(&mesh.positions, &mesh.faces, lift)?;
        let inverted = count_inverted(&positions, &mesh.faces);
        // Moebius centring keeps small triangles' orientation but may flip large ones: kept only if it
        // inverts nothing more.
        let mut centred = positions.clone();
        moebius_centre(&mut centred, &mesh.faces, &weights, opts.moebius_iterations, opts.moebius_tolerance);
        if count_inverted(&centred, &mesh.faces) <= inverted {
            positions = centred;
        }
        let inverted = count_inverted(&positions, &mesh.faces);
        timer.mark("fallback");
        match finish(mesh, &weights, positions, inverted, name, fallback_reason.clone(), cmcf_steps_run, opts, progress, &mut timer) {
            Ok(map) => return Ok(map),
            Err(Error::Numerical(NumericalError::InvertedRemain { inverted: left, .. })) => {
                fewest = fewest.min(left);
                tried.push(format!("{name}: {inverted} inverted, {left} left by untangling"));
            }
            Err(e) => return Err(e),
        }
    }
    let reason = fallback_reason.take().unwrap_or_default();
    Err(NumericalError::InvertedRemain {
        stage: "sphere map",
        inverted: fewest,
        faces: mesh.face_count(),
        detail: format!("{reason}; {}", tried.join("; ")),
    }
    .into())
}

/// Authalic stage (when enabled) and diagnostics of an initial map.
#[allow(clippy::too_many_arguments)]
fn finish(
    mesh: &TriMesh,
    weights: &[Real],
    mut positions: Vec<Vec3>,
    inverted_initial: usize,
    initial_map: &str,
    fallback_reason: Option<String>,
    cmcf_steps_run: usize,
    opts: &SphereMapOptions,
    progress: &Progress,
    timer: &mut StageTimer,
) -> Result<SphereMap> {
    let area_distortion_cmcf = area_distortion(mesh, &positions);
    let mut authalic_iterations = 0;
    let mut untangle_patches = 0;
    if opts.authalic {
        let rep = authalic_evolution(
            &mut positions,
            &mesh.faces,
            weights,
            &mesh.positions,
            &opts.authalic_options,
            progress,
            STAGE_AUTHALIC,
        )?;
        authalic_iterations = rep.iterations;
        untangle_patches = rep.untangle_patches;
        timer.mark("authalic");
    }
    let diagnostics = SphereDiagnostics {
        inverted_after_cmcf: inverted_initial,
        initial_map: initial_map.to_string(),
        fallback_reason,
        inverted_final: count_inverted(&positions, &mesh.faces),
        area_distortion_cmcf,
        area_distortion_final: area_distortion(mesh, &positions),
        cmcf_steps_run,
        authalic_iterations,
        untangle_patches,
        stage_seconds: timer.stages.clone(),
    };
    Ok(SphereMap { positions, diagnostics })
}
