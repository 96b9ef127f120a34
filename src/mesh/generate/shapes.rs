//! Explicitly constructed shapes: icosphere and torus.

use crate::math::{triple, Real, Vec3};
use crate::mesh::TriMesh;
use std::collections::HashMap;

/// A unit sphere made by subdividing an icosahedron `subdivisions` times (each step splits every triangle
/// into four, new vertices pushed to the sphere).
///
/// Output: `10 * 4^s + 2` vertices and `20 * 4^s` faces, CCW seen from outside, centred at the origin,
/// radius 1. Vertex order: the 12 icosahedron vertices, then midpoints in order of creation (deterministic).
/// `subdivisions` is capped at 8 (655 362 vertices).
pub fn icosphere(subdivisions: u32) -> TriMesh {
    let t = (1.0 + 5.0_f64.sqrt()) / 2.0;
    let mut positions: Vec<Vec3> = [
        (-1.0, t, 0.0),
        (1.0, t, 0.0),
        (-1.0, -t, 0.0),
        (1.0, -t, 0.0),
        (0.0, -1.0, t),
        (0.0, 1.0, t),
        (0.0, -1.0, -t),
        (0.0, 1.0, -t),
        (t, 0.0, -1.0),
        (t, 0.0, 1.0),
        (-t, 0.0, -1.0),
        (-t, 0.0, 1.0),
    ]
    .iter()
    .map(|&(x, y, z)| Vec3::new(x, y, z).normalize())
    .collect();
    let mut faces: Vec<[usize; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    // Make every face CCW seen from outside (convex, centred at the origin).
    for f in faces.iter_mut() {
        if triple(positions[f[0]], positions[f[1]], positions[f[2]]) < 0.0 {
            f.swap(1, 2);
        }
    }
    for _ in 0..subdivisions.min(8) {
        let mut mid: HashMap<(usize, usize), usize> = HashMap::new();
        let mut next = Vec::with_capacity(faces.len() * 4);
        let mut midpoint = |a: usize, b: usize, positions: &mut Vec<Vec3>| -> usize {
            let key = (a.min(b), a.max(b));
            *mid.entry(key).or_insert_with(|| {
                positions.push((positions[a] + positions[b]).normalize());
                positions.len() - 1
            })
        };
        for &[a, b, c] in &faces {
            let ab = midpoint(a, b, &mut positions);
            let bc = midpoint(b, c, &mut positions);
            let ca = midpoint(c, a, &mut positions);
            next.extend_from_slice(&[[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        faces = next;
    }
    TriMesh { positions, faces }
}

/// A torus of revolution about the y axis: major radius `major` (centre of the tube to the axis), minor
/// radius `minor` (tube radius), `segments_major` x `segments_minor` quads split into two triangles each.
///
/// Output: `segments_major * segments_minor` vertices, twice as many faces, CCW seen from outside; genus 1
/// (Euler characteristic 0). Vertex `i * segments_minor + j` sits at angle `2 pi i / segments_major` around
/// the axis and `2 pi j / segments_minor` around the tube. Segment counts below 3 are raised to 3 and
/// `minor` is clamped to `(0, major)` so that the surface is embedded.
pub fn torus(major: Real, minor: Real, segments_major: usize, segments_minor: usize) -> TriMesh {
    let nu = segments_major.max(3);
    let nv = segments_minor.max(3);
    let major = if major.is_finite() && major > 0.0 { major } else { 1.0 };
    let minor = if minor.is_finite() && minor > 0.0 && minor < major { minor } else { 0.4 * major };
    let tau = std::f64::consts::TAU;
    let mut positions = Vec::with_capacity(nu * nv);
    for i in 0..nu {
        let u = tau * i as Real / nu as Real;
        for j in 0..nv {
            let v = tau * j as Real / nv as Real;
            let rr = major + minor * v.cos();
            positions.push(Vec3::new(rr * u.cos(), minor * v.sin(), rr * u.sin()));
        }
    }
    let id = |i: usize, j: usize| (i % nu) * nv + (j % nv);
    let mut faces = Vec::with_capacity(2 * nu * nv);
    for i in 0..nu {
        for j in 0..nv {
            // (p_v x p_u) points outward with this parameterisation.
            faces.push([id(i, j), id(i, j + 1), id(i + 1, j + 1)]);
            faces.push([id(i, j), id(i + 1, j + 1), id(i + 1, j)]);
        }
    }
    TriMesh { positions, faces }
}
