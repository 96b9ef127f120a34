//! Fusion of two vertex maps of the same direction (for each vertex of the `from` mesh a vertex of the
//! `onto` mesh): where they disagree, patch by patch, the one that keeps the mesh's edge lengths better.
//!
//! Used by the pipeline's re-registration ([`crate::pipeline::MatchOptions::reregister_fusion`]): a
//! re-registered start is often better than the first maps over most of the shape and sends one patch
//! (a paw, a limb's end) to the mirror part, where the first maps were right. Neither map is then better
//! everywhere; the fused map takes the second map except on the patches where the first one fits better.
//!
//! - A vertex `i` is *disputed* when `|x_onto[first[i]] - x_onto[second[i]]| > threshold`, with the `onto`
//!   mesh scaled to unit area (so `threshold` is in units of `sqrt(onto area)`).
//! - The disputed vertices are split into patches, the connected components of the `from` mesh's edges
//!   between disputed vertices.
//! - For each patch `P` both choices are scored by the edge-length distortion of the fused map on the edges
//!   at `P`'s vertices, `sum over u in P, v a neighbour of u of | |x_onto[m(u)] - x_onto[m(v)]| - |x_from[u] -
//!   x_from[v]| |` (both meshes at unit area; `m` = the candidate inside `P`, `second` outside). A patch sent
//!   to the mirror part of the shape is stretched at its border, where it meets its right-mapped
//!   surroundings, and a patch collapsed onto a smaller part shrinks its own edges: both raise the score.
//! - The patch takes `first` where its score is strictly lower, `second` otherwise.

use crate::math::Vec3;

/// The fused map ([module documentation](self)) and how many patches were taken from `first`.
#[derive(Debug, Clone, PartialEq)]
pub struct FusedMap {
    /// For each `from` vertex, an `onto` vertex.
    pub vertices: Vec<usize>,
    /// Disputed patches found.
    pub patches: usize,
    /// Of those, the patches taken from `first`.
    pub from_first: usize,
}

/// Fuses `first` and `second` (each `from.len()` indices into `onto`), as described in the
/// [module documentation](self). `from` and `onto` are the two meshes' vertex positions, both scaled to unit
/// area (the score compares their edge lengths), `neighbours` the `from` mesh's edge neighbours (one list
/// per vertex), `threshold` the disagreement, in units of `sqrt(area)`, past which a vertex is disputed.
///
/// # Panics
/// If the lengths differ or an index is out of range (checked by the pipeline before).
pub fn fuse_vertex_maps(first: &[usize], second: &[usize], from: &[Vec3], onto: &[Vec3], neighbours: &[Vec<usize>], threshold: f64) -> FusedMap {
    let n = from.len();
    assert!(first.len() == n && second.len() == n && neighbours.len() == n, "one entry per from vertex");
    let disputed: Vec<bool> = (0..n).map(|i| (onto[first[i]] - onto[second[i]]).length() > threshold).collect();
    let mut fused = second.to_vec();
    // the patch of each disputed vertex once found (`NONE` before, and for undisputed vertices)
    const NONE: usize = usize::MAX;
    let mut patch_of = vec![NONE; n];
    let (mut patches, mut from_first) = (0, 0);
    for start in 0..n {
        if !disputed[start] || patch_of[start] != NONE {
            continue;
        }
        // the patch of `start`: the disputed vertices reached over edges between disputed vertices
        let id = patches;
        patches += 1;
        let mut patch = vec![start];
        patch_of[start] = id;
        let mut at = 0;
        while at < patch.len() {
            let u = patch[at];
            at += 1;
            for &v in &neighbours[u] {
                if disputed[v] && patch_of[v] == NONE {
                    patch_of[v] = id;
                    patch.push(v);
                }
            }
        }
        // every neighbour of the patch outside it is undisputed, where `first` and `second` (nearly) agree
        let score = |inside: &[usize]| -> f64 {
            let m = |v: usize| if patch_of[v] == id { inside[v] } else { second[v] };
            let mut sum = 0.0;
            for &u in &patch {
                for &v in &neighbours[u] {
                    sum += ((onto[m(u)] - onto[m(v)]).length() - (from[u] - from[v]).length()).abs();
                }
            }
            sum
        };
        if score(first) < score(second) {
            from_first += 1;
            for &u in &patch {
                fused[u] = first[u];
            }
        }
    }
    FusedMap { vertices: fused, patches, from_first }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A strip of `w x h` vertices on the plane (spacing 1), with its grid neighbours.
    fn strip(w: usize, h: usize) -> (Vec<Vec3>, Vec<Vec<usize>>) {
        let positions = (0..h).flat_map(|y| (0..w).map(move |x| Vec3::new(x as f64, y as f64, 0.0))).collect();
        let neighbours = (0..w * h)
            .map(|v| {
                let (x, y) = (v % w, v / w);
                let mut around = Vec::new();
                if x > 0 {
                    around.push(v - 1);
                }
                if x + 1 < w {
                    around.push(v + 1);
                }
                if y > 0 {
                    around.push(v - w);
                }
                if y + 1 < h {
                    around.push(v + w);
                }
                around
            })
            .collect();
        (positions, neighbours)
    }

    #[test]
    fn each_patch_goes_to_the_map_that_keeps_its_edges() {
        // the identity map of a 20 x 6 strip is right; `second` sends the right end (x >= 16) to the left
        // end, mirrored (a part sent to its mirror), `first` is right there but shifted by one column over the
        // left half (x < 10, an error under the threshold)
        let (w, h) = (20, 6);
        let (positions, neighbours) = strip(w, h);
        let identity: Vec<usize> = (0..w * h).collect();
        let second: Vec<usize> = identity.iter().map(|&v| if v % w >= 16 { (w - 1 - v % w) + (v / w) * w } else { v }).collect();
        let first: Vec<usize> = identity.iter().map(|&v| if v % w < 10 && v % w + 1 < w { v + 1 } else { v }).collect();
        let fused = fuse_vertex_maps(&first, &second, &positions, &positions, &neighbours, 3.0);
        assert_eq!((fused.patches, fused.from_first), (1, 1));
        for v in 0..w * h {
            let want = if v % w >= 16 { first[v] } else { second[v] };
            assert_eq!(fused.vertices[v], want, "vertex {v}");
        }
        // swapped roles: the mirrored part is `first`'s, so the patch stays with `second`
        let fused = fuse_vertex_maps(&second, &first, &positions, &positions, &neighbours, 3.0);
        assert_eq!((fused.patches, fused.from_first), (1, 0));
        assert_eq!(fused.vertices, first);
    }

    #[test]
    fn a_patch_collapsed_onto_one_vertex_is_replaced() {
        // `second` sends a 4 x 4 block to one vertex far away; `first` is the identity
        let (w, h) = (12, 12);
        let (positions, neighbours) = strip(w, h);
        let first: Vec<usize> = (0..w * h).collect();
        let second: Vec<usize> = first.iter().map(|&v| if (4..8).contains(&(v % w)) && (4..8).contains(&(v / w)) { 0 } else { v }).collect();
        let fused = fuse_vertex_maps(&first, &second, &positions, &positions, &neighbours, 2.0);
        assert_eq!(fused.vertices, first);
        assert_eq!(fused.from_first, fused.patches);
        assert!(fused.patches >= 1);
    }

    #[test]
    fn maps_that_agree_are_left_alone() {
        let (positions, neighbours) = strip(8, 8);
        let map: Vec<usize> = (0..64).map(|v| (v + 1) % 64).collect();
        let fused = fuse_vertex_maps(&map, &map, &positions, &positions, &neighbours, 0.5);
        assert_eq!(fused, FusedMap { vertices: map, patches: 0, from_first: 0 });
    }
}
