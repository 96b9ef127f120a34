//! Refinement of a dense map after the registration (beyond the base method): spectral upsampling of the
//! vertex maps ([`zoomout()`] for one map, [`zoomout_pair()`] for a forward and backward pair; module
//! [`mod@zoomout`]), with each round's functional map updated from the previous round's
//! ([`functional_map`]) and the exact high-dimensional nearest-neighbour search they need ([`kd_tree`]);
//! the fusion of two maps of the same direction patch by patch ([`map_fusion`]).

pub mod functional_map;
pub mod kd_tree;
pub mod map_fusion;
pub mod squared_distance;
pub mod zoomout;

pub use kd_tree::KdTree;
pub use map_fusion::{fuse_vertex_maps, FusedMap};
pub use zoomout::{vertex_points, zoomout, zoomout_pair, Anchors, Descriptors, SpectralBasis, ZoomOutMap, ZoomOutOptions, MAX_REANCHOR_EXTRAPOLATION, MAX_REANCHOR_PASSES, MAX_REANCHOR_SMOOTHING};
