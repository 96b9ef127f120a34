//! Discrete differential operators on triangle meshes and the sparse linear algebra they need.
pub mod cotan_laplacian;
pub mod eigen;
pub mod factorization;
pub mod mass_matrix;
