//! Automatic landmarks and geodesic-distance channels for the registration.
//!
//! Why: the heat kernel signature at the registration's times is nearly flat on large smooth regions (a
//! torso, a flank), so the optical flow there is moved by its smoothness term alone and leaves the 10-45 deg
//! warps between the sphere maps of two poses in place (docs/registration.md sections 2 and 5). The
//! extremities (head, hands, feet, tail tips: [`crate::candidate_selection::signal_extremities`]) are found
//! on both shapes, and after the coarse registration most of them land next to their counterparts. Pairs that
//! agree both ways become landmarks, and the geodesic distance from a landmark is a channel that is nearly the
//! same function on two near-isometric poses and varies everywhere, with a unit gradient: several of them pin
//! the flow down in the featureless regions too.
//!
//! Conventions: landmarks are vertex indices; distances are on the mesh (fast marching,
//! [`crate::eval::FastMarchingGeodesics`]), divided by the square root of that mesh's area (dimensionless).

use crate::candidate_selection::nearest_extremities;
use crate::error::Result;
use crate::eval::FastMarchingGeodesics;
use crate::math::{Real, Vec3};
use crate::TriMesh;

/// Largest distance, in units of sqrt(area), between a mapped extremity and the extremity it is paired with
/// (both directions) for the pair to become a landmark. Default of [`crate::pipeline::MatchOptions`]'s
/// `landmark_distance`.
pub const LANDMARK_DISTANCE: Real = 0.1;

/// Extremity pairs `(source vertex, target vertex)` that a registration carries onto each other: the image of
/// the source extremity is nearest to the target extremity, the image of the target extremity is nearest to
/// the source extremity, and both distances are at most `max_distance` (units of sqrt(area) of the shape
/// measured on). Sorted by source vertex.
///
/// - `source`, `target`: the meshes; `source_sphere`, `target_sphere`: their registered sphere positions
///   (#V_s, #V_t unit vectors in the common frame);
/// - `source_extremities`, `target_extremities`: vertex indices (e.g. from
///   [`crate::candidate_selection::signal_extremities`]).
pub fn matched_extremities(
    source: &TriMesh,
    source_sphere: &[Vec3],
    source_extremities: &[usize],
    target: &TriMesh,
    target_sphere: &[Vec3],
    target_extremities: &[usize],
    max_distance: Real,
) -> Vec<(usize, usize)> {
    let forward = nearest_extremities(source_sphere, source_extremities, target, target_sphere, target_extremities);
    let backward = nearest_extremities(target_sphere, target_extremities, source, source_sphere, source_extremities);
    let mut pairs = Vec::new();
    for (i, &s) in source_extremities.iter().enumerate() {
        let Some((t, d_forward)) = forward[i] else { continue };
        let Some(j) = target_extremities.iter().position(|&x| x == t) else { continue };
        let Some((back, d_backward)) = backward[j] else { continue };
        if back == s && d_forward <= max_distance && d_backward <= max_distance {
            pairs.push((s, t));
        }
    }
    pairs.sort_unstable();
    pairs
}

/// Geodesic distance from each of `landmarks` (vertex indices), #landmarks channels of #V values, in units of
/// sqrt(mesh area), by fast marching ([`FastMarchingGeodesics`]: no factorisation for a handful of sources;
/// about 1% mean relative error on the Sumner poses).
///
/// # Errors
/// As [`FastMarchingGeodesics::new`] (empty mesh) and [`FastMarchingGeodesics::distances_from`] (a landmark
/// out of range).
pub fn geodesic_channels(mesh: &TriMesh, landmarks: &[usize]) -> Result<Vec<Vec<Real>>> {
    if landmarks.is_empty() {
        return Ok(Vec::new());
    }
    let solver = FastMarchingGeodesics::new(mesh)?;
    let scale = mesh.area().sqrt();
    landmarks
        .iter()
        .map(|&l| {
            let mut d = solver.distances_from(&[l])?;
            for x in &mut d {
                *x /= scale;
            }
            Ok(d)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::candidate_selection::nearest_vertex;
    use crate::mesh::generate::icosphere;

    fn closest(mesh: &TriMesh, q: Vec3) -> usize {
        nearest_vertex(&mesh.positions, q)
    }

    #[test]
    fn pairs_need_agreement_both_ways_and_a_small_distance() {
        let mesh = icosphere(3);
        let sphere: Vec<Vec3> = mesh.positions.iter().map(|p| p.normalize()).collect();
        let ext: Vec<usize> = [Vec3::Z, Vec3::X, -Vec3::Y].iter().map(|&q| closest(&mesh, q)).collect();
        // identity registration: every extremity pairs with itself
        let mut expected: Vec<(usize, usize)> = ext.iter().map(|&e| (e, e)).collect();
        expected.sort_unstable();
        assert_eq!(matched_extremities(&mesh, &sphere, &ext, &mesh, &sphere, &ext, 0.05), expected);
        // a quarter turn about z: +z stays on itself, -y lands on +x (a pair, since +x maps back onto -y),
        // +x lands on +y where there is no extremity within the distance
        let turned: Vec<Vec3> = sphere.iter().map(|p| Vec3::new(-p.y, p.x, p.z)).collect();
        let pairs = matched_extremities(&mesh, &turned, &ext, &mesh, &sphere, &ext, 0.05);
        let mut expected = vec![(ext[0], ext[0]), (ext[2], ext[1])];
        expected.sort_unstable();
        assert_eq!(pairs, expected);
        // no extremity on one side: no pair
        assert!(matched_extremities(&mesh, &sphere, &ext, &mesh, &sphere, &[], 1.0).is_empty());
    }

    #[test]
    fn geodesic_channels_measure_arc_length_on_the_sphere() {
        let mesh = icosphere(4);
        let l = closest(&mesh, Vec3::Z);
        let channels = geodesic_channels(&mesh, &[l]).unwrap();
        assert_eq!(channels.len(), 1);
        let scale = mesh.area().sqrt();
        let mut worst: Real = 0.0;
        for (p, d) in mesh.positions.iter().zip(&channels[0]) {
            let exact = p.normalize().dot(mesh.positions[l].normalize()).clamp(-1.0, 1.0).acos() / scale;
            worst = worst.max((d - exact).abs());
        }
        // arc length up to pi on the unit sphere, area ~ 4 pi: values up to ~0.89; heat method within 0.03
        assert!(worst < 0.03, "worst {worst}");
        assert!(geodesic_channels(&mesh, &[]).unwrap().is_empty());
        assert!(geodesic_channels(&mesh, &[mesh.vertex_count()]).is_err());
    }
}
