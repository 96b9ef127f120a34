//! # cubecorr
//!
//! Dense point-to-point correspondences between two genus-zero triangle meshes.
//!
//! Pipeline (see `docs/` and the module docs):
//! 1. [`sphere`]: conformalized mean curvature flow to the unit sphere, Moebius centring, authalic evolution;
//! 2. [`hks`]: heat kernel signatures on the shape, carried to the sphere;
//! 3. [`align`]: rotational alignment of the two spheres over SO(3);
//! 4. [`optical_flow`]: non-rigid registration by cube-map Horn-Schunck optical flow;
//! 5. [`nearest_point`]: dense forward and backward maps; [`eval`]: geodesic error and CQC.
//!
//! All CPU geometry is `f64`. Meshes are read from bytes ([`mesh::io`]) so that the same code runs natively
//! and in the browser.
#![warn(missing_docs)]

pub mod align;
pub mod candidate_selection;
pub mod clock;
pub mod error;
pub mod eval;
pub mod evaluate;
pub mod hks;
pub mod landmarks;
pub mod math;
pub mod mesh;
pub mod nearest_point;
pub mod operators;
pub mod pipeline;
pub mod optical_flow;
pub mod parallel;
pub mod progress;
pub mod refine;
pub mod sphere;

pub use error::{Error, MeshError, NumericalError, Result};
pub use mesh::TriMesh;
pub use progress::Progress;

#[cfg(target_arch = "wasm32")]
pub mod wasm;
