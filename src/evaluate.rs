//! Evaluation of a whole match against a ground truth: NGE over all matched vertices and over the seed's
//! border vertices, with CQC curves. Used by the CLI (`eval`, `bench`), the wasm API and the benchmarks.

use serde::Serialize;

use crate::eval::{
    cqc_curve, evaluate_point_map, summarize, ErrorSummary, GeodesicSolver, GroundTruth, HeatGeodesics, HeatOptions, MapErrors,
    CQC_MAX_R,
};
use crate::nearest_point::SurfacePoint;
use crate::{Progress, Result, TriMesh};

/// Number of samples of the CQC curves in an [`Evaluation`] (r = 0, 0.005, ..., 0.25).
pub const CQC_SAMPLES: usize = 51;

/// Errors of a forward map.
#[derive(Debug, Clone, Serialize)]
pub struct Evaluation {
    /// Summary over every source vertex with a ground truth.
    pub all: ErrorSummary,
    /// Summary over the border vertices among them (seed paper: 10% margins of theta/phi on the sphere).
    pub border: ErrorSummary,
    /// NGE per source vertex (#Vs), `NaN` where there is no ground truth; the largest of its
    /// correspondences where the ground truth gives a vertex several (TOSCA's `.vts` files do).
    #[serde(skip)]
    pub per_vertex: Vec<f64>,
    /// The NGE of every ground-truth correspondence, in the ground truth's order.
    #[serde(skip)]
    pub correspondences: MapErrors,
    /// Summary over the correspondences that agree with their neighbours
    /// ([`crate::eval::inconsistent_rows`]): `None` until [`Evaluation::set_inconsistent_rows`] is called.
    pub consistent: Option<ErrorSummary>,
    /// Number of ground-truth correspondences left out of `consistent`.
    pub inconsistent_rows: usize,
    /// CQC curve over all vertices: `(r, fraction with NGE <= r)`.
    pub cqc_all: Vec<(f64, f64)>,
    /// CQC curve over border vertices.
    pub cqc_border: Vec<(f64, f64)>,
    /// How geodesic distances were computed.
    pub geodesics: &'static str,
}

impl Evaluation {
    /// Fills [`Evaluation::consistent`] and [`Evaluation::inconsistent_rows`] from one flag per ground-truth
    /// correspondence (true: leave it out), as [`crate::eval::inconsistent_rows`] gives them.
    ///
    /// # Errors
    /// [`crate::Error::InvalidOption`] when there are not as many flags as correspondences.
    pub fn set_inconsistent_rows(&mut self, inconsistent: &[bool]) -> Result<()> {
        let errors = &self.correspondences.errors;
        if inconsistent.len() != errors.len() {
            return Err(crate::Error::InvalidOption {
                name: "inconsistent rows",
                message: format!("{} flags for {} correspondences", inconsistent.len(), errors.len()),
            });
        }
        let kept: Vec<f64> = errors.iter().zip(inconsistent).filter(|(_, &out)| !out).map(|(&e, _)| e).collect();
        self.inconsistent_rows = errors.len() - kept.len();
        self.consistent = Some(summarize(&kept));
        Ok(())
    }
}

/// Evaluates `forward` (#Vs points on `target`) against `truth` with heat-method geodesics on `target`.
///
/// `border`: #Vs flags, true for source vertices in the border set (see [`crate::eval::border_vertices`]).
///
/// # Errors
/// Ground-truth errors (wrong counts, indices out of range), geodesic solver failures, [`crate::Error::Cancelled`].
pub fn evaluate_forward(
    target: &TriMesh,
    forward: &[SurfacePoint],
    border: &[bool],
    truth: &GroundTruth,
    progress: &Progress,
) -> Result<Evaluation> {
    let geo = HeatGeodesics::new(target, &HeatOptions::default())?;
    evaluate_forward_with(target, &geo, forward, border, truth, progress)
}

/// [`evaluate_forward`] with a prefactored geodesic solver of `target` (for evaluating many maps onto one
/// target): a [`HeatGeodesics`], or a [`crate::eval::DistanceTable`] of its fields at the ground truth's target
/// vertices.
///
/// # Errors
/// As [`evaluate_forward`].
pub fn evaluate_forward_with<G: GeodesicSolver + ?Sized>(
    target: &TriMesh,
    geo: &G,
    forward: &[SurfacePoint],
    border: &[bool],
    truth: &GroundTruth,
    progress: &Progress,
) -> Result<Evaluation> {
    let errs = evaluate_point_map(target, geo, forward, truth, progress)?;
    let mut per_vertex = vec![f64::NAN; forward.len()];
    for (k, &s) in errs.source_vertices.iter().enumerate() {
        // NaN (not yet set) loses to any error
        per_vertex[s] = errs.errors[k].max(per_vertex[s]);
    }
    let border_errors = errs.errors_where(|s, _| border.get(s).copied().unwrap_or(false));
    Ok(Evaluation {
        all: summarize(&errs.errors),
        border: summarize(&border_errors),
        cqc_all: cqc_curve(&errs.errors, CQC_MAX_R, CQC_SAMPLES),
        cqc_border: cqc_curve(&border_errors, CQC_MAX_R, CQC_SAMPLES),
        per_vertex,
        correspondences: errs,
        consistent: None,
        inconsistent_rows: 0,
        geodesics: match geo.method_name() {
            "heat method" => "heat method (Crane et al. 2013) on the intrinsic Delaunay triangulation, t = mean edge length^2; about 1-3% mean relative error",
            other => other,
        },
    })
}
