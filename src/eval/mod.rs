//! Evaluation of correspondences (Princeton protocol): geodesic distances, normalised geodesic error (NGE),
//! CQC curves and summaries, the seed paper's border vertices and non-isometric deformation (NID).
//!
//! - [`HeatGeodesics`]: heat-method geodesic distances on the intrinsic Delaunay triangulation (about 1-3% mean
//!   relative error at `t = h^2`, also on meshes with obtuse triangles);
//!   [`FastMarchingGeodesics`] / [`fast_marching_distances`] (first-order fast marching, more accurate near the
//!   source) and [`dijkstra_distances`] (edge paths) need no linear solver; any [`GeodesicSolver`] drives the
//!   error functions; [`DistanceTable`] keeps the fields of a fixed source set, to evaluate many maps onto one
//!   target with one set of solves;
//! - [`normalized_geodesic_errors`], [`evaluate_vertex_map`], [`evaluate_point_map`]: NGE per match against a
//!   [`GroundTruth`] (identity or `.vts` pairs);
//! - [`summarize`], [`cqc_curve`], [`cqc_csv`], [`cqc_svg`]: statistics and plots;
//! - [`inconsistent_rows`]: ground-truth correspondences that jump away from their neighbours (TOSCA's
//!   remeshed `.vts` files near touching parts), to report the error without them as well;
//! - [`border_vertices`]: theta/phi margins of the equirectangular grid (seed Eq. 2);
//! - [`nid`]: seed Eq. 4.
//!
//! # Example
//! ```
//! use cubecorr::eval::{summarize, cqc_curve, CQC_MAX_R};
//! let errors = [0.0, 0.01, 0.02, 0.3];
//! let s = summarize(&errors);
//! assert_eq!(s.count, 4);
//! assert!((s.cqc_025 - 0.75).abs() < 1e-12);
//! let curve = cqc_curve(&errors, CQC_MAX_R, 26);
//! assert_eq!(curve.len(), 26);
//! ```
//!
//! # References
//! - V. G. Kim, Y. Lipman, T. Funkhouser, "Blended Intrinsic Maps", SIGGRAPH 2011 (NGE, CQC);
//! - K. Crane, C. Weischedel, M. Wardetzky, "Geodesics in Heat", ACM TOG 2013;
//! - Hashemibakhtiar et al., GRAPP 2023 (border vertices, NID).

mod border;
mod cqc;
mod distance_table;
mod geodesic;
mod geodesic_error;
mod graph_geodesic;
mod nid;
mod truth_consistency;

pub use border::{border_sources_on_target, border_vertices, is_border_position, sphere_angles, SEED_BORDER_MARGIN};
pub use cqc::{cqc_csv, cqc_curve, cqc_svg, summarize, ErrorSummary, CQC_MAX_R};
pub use distance_table::DistanceTable;
pub use geodesic::{GeodesicSolver, HeatGeodesics, HeatOptions};
pub use geodesic_error::{
    evaluate_point_map, evaluate_vertex_map, normalized_geodesic_errors, normalized_geodesic_errors_at_points,
    normalized_geodesic_errors_with_progress, GroundTruth, MapErrors,
};
pub use graph_geodesic::{dijkstra_distances, fast_marching_distances, FastMarchingGeodesics};
pub use nid::{nid, NidOptions};
pub use truth_consistency::{inconsistent_rows, TRUTH_INCONSISTENCY};
