//! Discrete differential operators on triangle meshes and the sparse linear algebra they need.
//!
//! - [`cotan_stiffness`]: textbook cotangent FEM stiffness `S` (PSD, `S 1 = 0`; the base method's is `4 S`);
//! - [`mass_matrix()`] / [`lumped_mass`]: consistent or lumped FEM mass `M`;
//! - [`smoothed_mean_curvature`]: signed mean curvature per vertex, smoothed by a heat step;
//! - [`SparseCholesky`]: sparse `L L^T` with AMD ordering, symbolic once and numeric refactor;
//! - [`FemPattern`]: the shared sparsity pattern, for re-assembly into a value array;
//! - [`dense::dense_product`]: faer's dense product, sequential, leaving the x86-64 vector state clean.
//!
//! Matrices are `nalgebra_sparse::CscMatrix<f64>` storing both triangles.
pub mod cotan_laplacian;
pub mod dense;
pub mod eigen;
pub mod factorization;
pub mod intrinsic_delaunay;
pub mod mass_matrix;
pub mod mean_curvature;

pub use cotan_laplacian::{cotan_stiffness, cotan_stiffness_into, FemPattern};
pub use factorization::SparseCholesky;
pub use intrinsic_delaunay::IntrinsicTriangulation;
pub use mass_matrix::{consistent_mass_into, diagonal_matrix, lumped_mass, lumped_mass_of, mass_matrix, MassKind};
pub use mean_curvature::{smoothed_mean_curvature, CURVATURE_SMOOTHING};
