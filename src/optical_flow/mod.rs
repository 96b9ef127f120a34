//! Non-rigid registration on the sphere by Horn-Schunck optical flow on a cube map (the seed's method) or an
//! equirectangular grid (the base method) — METHOD.md stage 6.
//!
//! - [`cube_map`]: 6 extended faces (face + margin into its neighbours), gnomonic or equi-angular,
//!   direction <-> (face, pixel) and the Jacobian from pixel flow to tangent vectors;
//! - [`equirect`]: the base method's `(theta, phi)` grid;
//! - [`params`] and [`cpu`]: the per-pixel reference kernels (gradient / motion tensor, Jacobi step, warp,
//!   down- and upsampling) written like compute shaders, twins of the future `gpu/*.wgsl`;
//! - [`pyramid`]: coarse-to-fine solve with warping; [`sampler`]: signals of a spherical mesh at directions;
//! - [`register`](fn@register): the driver.
//!
//! Figures and the choices made by measurement: `docs/optical_flow.md`.
//!
//! # References
//! - Hashemibakhtiar, Cresson, De Guise, Vazquez, "Dense Point-to-Point Correspondences Between Genus-Zero
//!   Shapes Using Cubic Mapping and Horn-Schunck Optical Flow", GRAPP 2023.
//! - Lee, Kazhdan, "Dense Point-to-Point Correspondences Between Genus Zero Shapes", CGF 38(5), 2019.
//! - Horn, Schunck, "Determining optical flow", Artificial Intelligence 17, 1981.
//! - Ronchi et al., "The cubed sphere" (equi-angular gnomonic cube), J. Comput. Phys. 124, 1996.

pub mod cpu;
pub mod cube_map;
pub mod equirect;
#[cfg(feature = "gpu")]
pub mod gpu;
pub mod params;
pub mod pyramid;
mod register;
pub mod sampler;

pub use cube_map::{owner_face, CubeMap, CubeProjection};
pub use equirect::Equirect;
pub use params::{KernelParams, ResampleParams};
pub use pyramid::{solve_flow, ImageStack, SolveSettings};
pub use register::{count_inverted, register, sample_cube, sample_equirect, GridKind, Registrar, Registration, RegistrationOptions};
pub use sampler::{DirectionLocator, MeshSampler};
