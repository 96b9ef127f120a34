//! Deterministic generator of synthetic test shapes.
//!
//! - [`icosphere`], [`torus`], [`double_torus`]: simple closed surfaces of genus 0, 1 and 2.
//! - [`creature`]: a four-legged animal (torso, neck, head with snout and ears, four two-segment legs with
//!   paws, a two-segment tail), closed and genus zero, extracted from a smooth union of round cones by
//!   marching tetrahedra, simplified by short-edge collapse and relaxed tangentially.
//! - [`pose`]: the creature in another [`Pose`] with identical connectivity (vertex `i` = vertex `i`),
//!   by linear-blend skinning; [`remeshed`] and [`ground_truth_by_rest_position`]: the same creature with
//!   another connectivity and the true correspondence.
//! - [`sample_pair`], [`sample_names`], [`sample`]: the built-in samples for the demo and the CLI.
//!
//! Everything is deterministic: no clock, no unseeded randomness, and no hash-map iteration order reaches
//! the output (vertices are numbered in order of creation along a fixed traversal).

mod creature;
mod extract;
mod sdf;
mod shapes;

pub use creature::{creature, ground_truth_by_rest_position, pose, remeshed, CreatureParams, LegPose, Pose};
pub use shapes::{icosphere, torus};

use crate::math::Vec3;
use crate::mesh::TriMesh;

/// A closed genus-2 surface: the smooth union of two tori of revolution about `y` (major radius 0.7,
/// minor radius 0.28, centres at `x = -0.75` and `x = +0.75`) extracted by marching tetrahedra with
/// `resolution` cells along its longest (`x`) axis (clamped to 16..=300), then relaxed.
///
/// Output: CCW outward, Euler characteristic -2. About `1.5 * resolution^2` vertices (2 392 at 40).
pub fn double_torus(resolution: usize) -> TriMesh {
    let f = |p: Vec3| {
        let a = sdf::torus(p, Vec3::new(-0.75, 0.0, 0.0), Vec3::Y, 0.7, 0.28);
        let b = sdf::torus(p, Vec3::new(0.75, 0.0, 0.0), Vec3::Y, 0.7, 0.28);
        sdf::smooth_min(a, b, 0.15)
    };
    let lo = Vec3::new(-1.73, -0.28, -0.98);
    let hi = Vec3::new(1.73, 0.28, 0.98);
    let grid = extract::Grid::covering(lo, hi, resolution.clamp(16, 300), Vec3::new(0.31, 0.27, 0.14));
    let eps = 1e-4 * grid.h;
    let raw = extract::marching_tetrahedra(&f, &grid);
    let mut mesh = extract::collapse_short_edges(&raw, &f, 0.6 * grid.h, eps);
    extract::relax(&mut mesh, &f, 5, 0.5, eps);
    mesh
}

/// Grid resolution of the built-in creature samples (cells along the longest axis).
pub const SAMPLE_RESOLUTION: usize = 64;

/// Grid resolution and seed of the `creature-walk-remeshed` sample.
pub const SAMPLE_REMESH: (usize, u64) = (56, 7);

/// The built-in sample pair: the default creature in the [`Pose::walk`] and [`Pose::sit`] poses, extracted
/// at [`SAMPLE_RESOLUTION`]. Identical connectivity (vertex `i` of one corresponds to vertex `i` of the
/// other), a few thousand vertices each, deterministic.
pub fn sample_pair() -> (TriMesh, TriMesh) {
    let params = CreatureParams::default();
    let rest = creature(&params, SAMPLE_RESOLUTION);
    (pose(&rest, &params, &Pose::walk()), pose(&rest, &params, &Pose::sit()))
}

/// Names accepted by [`sample`]:
/// - `creature-rest`: the default creature standing ([`Pose::rest`]), resolution [`SAMPLE_RESOLUTION`];
/// - `creature-walk`: the same mesh in [`Pose::walk`] (first mesh of [`sample_pair`]);
/// - `creature-sit`: the same mesh in [`Pose::sit`] (second mesh of [`sample_pair`]);
/// - `creature-walk-remeshed`: [`Pose::walk`] of a [`remeshed`] creature ([`SAMPLE_REMESH`]): different
///   connectivity, ground truth to the others by [`ground_truth_by_rest_position`] on the rest shapes;
/// - `icosphere`: the unit sphere, [`icosphere`]`(4)` (2 562 vertices).
pub fn sample_names() -> &'static [&'static str] {
    &["creature-rest", "creature-walk", "creature-sit", "creature-walk-remeshed", "icosphere"]
}

/// The sample called `name` (see [`sample_names`]), or `None` for an unknown name.
pub fn sample(name: &str) -> Option<TriMesh> {
    let params = CreatureParams::default();
    let posed = |p: &Pose| pose(&creature(&params, SAMPLE_RESOLUTION), &params, p);
    match name {
        "creature-rest" => Some(creature(&params, SAMPLE_RESOLUTION)),
        "creature-walk" => Some(posed(&Pose::walk())),
        "creature-sit" => Some(posed(&Pose::sit())),
        "creature-walk-remeshed" => {
            Some(pose(&remeshed(&params, SAMPLE_REMESH.0, SAMPLE_REMESH.1), &params, &Pose::walk()))
        }
        "icosphere" => Some(icosphere(4)),
        _ => None,
    }
}

