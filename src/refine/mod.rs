//! Refinement of a dense map after the registration (beyond the base method): spectral upsampling of the
//! vertex map ([`zoomout()`], module [`mod@zoomout`]), with the exact high-dimensional nearest-neighbour search it needs
//! ([`kd_tree`]).

pub mod kd_tree;
pub mod zoomout;

pub use kd_tree::KdTree;
pub use zoomout::{Anchors, vertex_points, zoomout, SpectralBasis, ZoomOutMap, ZoomOutOptions};
