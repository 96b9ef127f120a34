//! Exact nearest point and nearest vertex on a triangle mesh in R^3.
//!
//! [`MeshLocator`] owns a bounding volume hierarchy (BVH) over the triangles and a kd-tree over the vertices.
//! Both answer *exact* queries (no grid that can miss): [`MeshLocator::nearest_point`] returns the closest point
//! of the triangle set as a [`SurfacePoint`] (face + barycentric weights clamped to the triangle), and
//! [`MeshLocator::nearest_vertex`] the closest vertex. The mesh may be any triangle soup: the unit-sphere
//! embedding of a genus-zero mesh, an ordinary surface, a mesh with degenerate (zero-area) triangles.
//!
//! Build: O(F log F) (median splits of centroid bounds along the longest axis, leaves of at most 4
//! triangles) and O(V log V) for the kd-tree. A query descends nearest-box-first and prunes boxes farther
//! than the best distance found so far, so it is exact; typical cost is about 1 microsecond for points near a
//! 10k-face mesh (see `benches/align.rs`).
//!
//! Ties (a point equidistant from two triangles, e.g. on a shared edge) go to either face; the interpolated
//! value is the same up to rounding on a conforming mesh.
//!
//! # Example
//! ```
//! use cubecorr::math::Vec3;
//! use cubecorr::nearest_point::MeshLocator;
//! let positions = [Vec3::ZERO, Vec3::X, Vec3::Y];
//! let loc = MeshLocator::new(&positions, &[[0, 1, 2]]);
//! let sp = loc.nearest_point(Vec3::new(0.25, 0.25, 1.0));
//! assert_eq!(sp.face, 0);
//! assert!((sp.bary[1] - 0.25).abs() < 1e-12 && (sp.bary[2] - 0.25).abs() < 1e-12);
//! assert!((loc.interpolate(sp, &[0.0, 1.0, 2.0]) - 0.75).abs() < 1e-12);
//! ```

use crate::math::Vec3;
use crate::{MeshError, Result};

/// A point on a triangle mesh: a face and the barycentric weights of its corners.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfacePoint {
    /// 0-based face index.
    pub face: usize,
    /// Weights of `faces[face]`'s three corners, in the face's corner order; each >= 0, summing to 1.
    pub bary: [f64; 3],
}

/// Largest number of triangles in a BVH leaf.
const LEAF_SIZE: usize = 4;

#[derive(Clone, Copy, Debug)]
struct Node {
    min: Vec3,
    max: Vec3,
    /// Interior: index of the first child (the second is `first + 1`). Leaf: first entry in `order`.
    first: u32,
    /// 0 for an interior node, else the number of triangles in the leaf.
    count: u32,
}

/// Exact closest-point and closest-vertex queries on a triangle mesh (BVH over faces, kd-tree over vertices).
#[derive(Clone, Debug)]
pub struct MeshLocator {
    positions: Vec<Vec3>,
    faces: Vec<[usize; 3]>,
    /// Corner positions per BVH leaf entry, in `order` order (cache-friendly leaf scans).
    tris: Vec<[Vec3; 3]>,
    /// Face index per BVH leaf entry.
    order: Vec<u32>,
    nodes: Vec<Node>,
    /// Vertex indices in implicit kd-tree order (median of each range is the node).
    kd_order: Vec<u32>,
    /// Split axis of the node stored at each kd position.
    kd_axis: Vec<u8>,
}

impl MeshLocator {
    /// Builds the locator; it keeps its own copies of the mesh.
    ///
    /// `positions`: #V points; `faces`: #F triangles as 0-based vertex indices (orientation irrelevant).
    ///
    /// # Panics
    /// If there are no faces, no vertices, or a face refers to a missing vertex. Use [`MeshLocator::try_new`]
    /// for unvalidated input.
    pub fn new(positions: &[Vec3], faces: &[[usize; 3]]) -> Self {
        match Self::try_new(positions, faces) {
            Ok(l) => l,
            Err(e) => panic!("MeshLocator::new: {e}"),
        }
    }

    /// Builds the locator, checking the input.
    ///
    /// # Errors
    /// [`MeshError::Empty`] without vertices or faces, [`MeshError::IndexOutOfRange`] for a bad face index,
    /// [`MeshError::NonFinite`] for a NaN or infinite vertex coordinate.
    pub fn try_new(positions: &[Vec3], faces: &[[usize; 3]]) -> Result<Self> {
        if positions.is_empty() || faces.is_empty() {
            return Err(MeshError::Empty { vertices: positions.len(), faces: faces.len() }.into());
        }
        if positions.len() > u32::MAX as usize || faces.len() > u32::MAX as usize / 2 {
            return Err(crate::Error::TooLarge {
                what: "mesh elements",
                actual: positions.len().max(faces.len()) as u64,
                limit: u32::MAX as u64 / 2,
            });
        }
        if let Some(v) = positions.iter().position(|p| !p.is_finite()) {
            return Err(MeshError::NonFinite { vertex: v }.into());
        }
        for (f, face) in faces.iter().enumerate() {
            if let Some(&index) = face.iter().find(|&&i| i >= positions.len()) {
                return Err(MeshError::IndexOutOfRange { face: f, index, vertex_count: positions.len() }.into());
            }
        }
        let mut loc = MeshLocator {
            positions: positions.to_vec(),
            faces: faces.to_vec(),
            tris: Vec::new(),
            order: (0..faces.len() as u32).collect(),
            nodes: Vec::with_capacity(2 * faces.len() / LEAF_SIZE + 2),
            kd_order: (0..positions.len() as u32).collect(),
            kd_axis: vec![0; positions.len()],
        };
        loc.build_bvh();
        loc.build_kd();
        Ok(loc)
    }

    /// Vertex positions, #V (the copy the locator holds).
    pub fn positions(&self) -> &[Vec3] {
        &self.positions
    }

    /// Faces, #F (the copy the locator holds).
    pub fn faces(&self) -> &[[usize; 3]] {
        &self.faces
    }

    fn corners(&self, f: usize) -> [Vec3; 3] {
        let [a, b, c] = self.faces[f];
        [self.positions[a], self.positions[b], self.positions[c]]
    }

    fn build_bvh(&mut self) {
        let centroids: Vec<Vec3> =
            (0..self.faces.len()).map(|f| self.corners(f).iter().copied().sum::<Vec3>() / 3.0).collect();
        let boxes: Vec<(Vec3, Vec3)> = (0..self.faces.len())
            .map(|f| {
                let [a, b, c] = self.corners(f);
                (a.min(b).min(c), a.max(b).max(c))
            })
            .collect();
        self.nodes.push(Node { min: Vec3::ZERO, max: Vec3::ZERO, first: 0, count: 0 });
        // Explicit stack of (node index, range) to avoid deep recursion.
        let mut stack = vec![(0usize, 0usize, self.faces.len())];
        while let Some((node, lo, hi)) = stack.pop() {
            let mut bmin = Vec3::splat(f64::INFINITY);
            let mut bmax = Vec3::splat(f64::NEG_INFINITY);
            let mut cmin = bmin;
            let mut cmax = bmax;
            for &f in &self.order[lo..hi] {
                let (a, b) = boxes[f as usize];
                bmin = bmin.min(a);
                bmax = bmax.max(b);
                cmin = cmin.min(centroids[f as usize]);
                cmax = cmax.max(centroids[f as usize]);
            }
            self.nodes[node].min = bmin;
            self.nodes[node].max = bmax;
            if hi - lo <= LEAF_SIZE {
                self.nodes[node].first = lo as u32;
                self.nodes[node].count = (hi - lo) as u32;
                continue;
            }
            let ext = cmax - cmin;
            let axis = if ext.x >= ext.y && ext.x >= ext.z {
                0
            } else if ext.y >= ext.z {
                1
            } else {
                2
            };
            let mid = (lo + hi) / 2;
            self.order[lo..hi].select_nth_unstable_by(mid - lo, |&i, &j| {
                centroids[i as usize][axis].total_cmp(&centroids[j as usize][axis])
            });
            let first = self.nodes.len();
            self.nodes.push(Node { min: Vec3::ZERO, max: Vec3::ZERO, first: 0, count: 0 });
            self.nodes.push(Node { min: Vec3::ZERO, max: Vec3::ZERO, first: 0, count: 0 });
            self.nodes[node].first = first as u32;
            stack.push((first, lo, mid));
            stack.push((first + 1, mid, hi));
        }
        self.tris = self.order.iter().map(|&f| self.corners(f as usize)).collect();
    }

    fn build_kd(&mut self) {
        let mut stack = vec![(0usize, self.positions.len())];
        while let Some((lo, hi)) = stack.pop() {
            if hi - lo <= 1 {
                continue;
            }
            let mut bmin = Vec3::splat(f64::INFINITY);
            let mut bmax = Vec3::splat(f64::NEG_INFINITY);
            for &v in &self.kd_order[lo..hi] {
                bmin = bmin.min(self.positions[v as usize]);
                bmax = bmax.max(self.positions[v as usize]);
            }
            let ext = bmax - bmin;
            let axis = if ext.x >= ext.y && ext.x >= ext.z {
                0
            } else if ext.y >= ext.z {
                1
            } else {
                2
            };
            let mid = (lo + hi) / 2;
            let pos = &self.positions;
            self.kd_order[lo..hi].select_nth_unstable_by(mid - lo, |&i, &j| {
                pos[i as usize][axis].total_cmp(&pos[j as usize][axis])
            });
            self.kd_axis[mid] = axis as u8;
            stack.push((lo, mid));
            stack.push((mid + 1, hi));
        }
    }

    /// The exact closest point of the triangle set to `p`, with barycentrics clamped to the triangle.
    ///
    /// A non-finite `p` gives face 0, corner 0.
    pub fn nearest_point(&self, p: Vec3) -> SurfacePoint {
        self.nearest_point_and_distance(p).0
    }

    /// Like [`MeshLocator::nearest_point`], also returning the Euclidean distance from `p` to that point.
    pub fn nearest_point_and_distance(&self, p: Vec3) -> (SurfacePoint, f64) {
        if !p.is_finite() {
            return (SurfacePoint { face: 0, bary: [1.0, 0.0, 0.0] }, f64::NAN);
        }
        let mut best_d2 = f64::INFINITY;
        let mut best = SurfacePoint { face: self.order[0] as usize, bary: [1.0, 0.0, 0.0] };
        let mut stack = [0u32; 96];
        let mut top = 1usize;
        stack[0] = 0;
        while top > 0 {
            top -= 1;
            let node = self.nodes[stack[top] as usize];
            if box_dist2(p, node.min, node.max) >= best_d2 {
                continue;
            }
            if node.count > 0 {
                let lo = node.first as usize;
                for k in lo..lo + node.count as usize {
                    let [a, b, c] = self.tris[k];
                    let (bary, q) = closest_point_triangle(p, a, b, c);
                    let d2 = (p - q).length_squared();
                    if d2 < best_d2 {
                        best_d2 = d2;
                        best = SurfacePoint { face: self.order[k] as usize, bary };
                    }
                }
            } else {
                let l = node.first as usize;
                let (nl, nr) = (self.nodes[l], self.nodes[l + 1]);
                let dl = box_dist2(p, nl.min, nl.max);
                let dr = box_dist2(p, nr.min, nr.max);
                // Push the farther child first so the nearer one is visited first.
                let (near, far, dnear, dfar) = if dl <= dr { (l, l + 1, dl, dr) } else { (l + 1, l, dr, dl) };
                if dfar < best_d2 && top < stack.len() {
                    stack[top] = far as u32;
                    top += 1;
                }
                if dnear < best_d2 && top < stack.len() {
                    stack[top] = near as u32;
                    top += 1;
                }
            }
        }
        (best, best_d2.sqrt())
    }

    /// The index of the vertex closest to `p` (exact; ties go to either). A non-finite `p` gives vertex 0.
    pub fn nearest_vertex(&self, p: Vec3) -> usize {
        if !p.is_finite() {
            return 0;
        }
        let mut best = (f64::INFINITY, self.kd_order[0]);
        self.kd_search(p, 0, self.positions.len(), &mut best);
        best.1 as usize
    }

    fn kd_search(&self, p: Vec3, lo: usize, hi: usize, best: &mut (f64, u32)) {
        if lo >= hi {
            return;
        }
        let mid = (lo + hi) / 2;
        let v = self.kd_order[mid];
        let q = self.positions[v as usize];
        let d2 = (p - q).length_squared();
        if d2 < best.0 {
            *best = (d2, v);
        }
        if hi - lo == 1 {
            return;
        }
        let axis = self.kd_axis[mid] as usize;
        let diff = p[axis] - q[axis];
        let (first, second) = if diff < 0.0 { ((lo, mid), (mid + 1, hi)) } else { ((mid + 1, hi), (lo, mid)) };
        self.kd_search(p, first.0, first.1, best);
        if diff * diff < best.0 {
            self.kd_search(p, second.0, second.1, best);
        }
    }

    /// The position of a surface point (barycentric combination of its face's corners).
    ///
    /// # Panics
    /// If `sp.face` is out of range.
    pub fn point(&self, sp: SurfacePoint) -> Vec3 {
        let [a, b, c] = self.corners(sp.face);
        sp.bary[0] * a + sp.bary[1] * b + sp.bary[2] * c
    }

    /// Interpolates a per-vertex scalar (#V values) barycentrically at `sp`.
    ///
    /// # Panics
    /// If `sp.face` is out of range or `vertex_values` is shorter than the face's corner indices need.
    pub fn interpolate(&self, sp: SurfacePoint, vertex_values: &[f64]) -> f64 {
        let [a, b, c] = self.faces[sp.face];
        sp.bary[0] * vertex_values[a] + sp.bary[1] * vertex_values[b] + sp.bary[2] * vertex_values[c]
    }

    /// Interpolates several per-vertex channels (each #V values) at `sp`; returns one value per channel.
    ///
    /// # Panics
    /// As [`MeshLocator::interpolate`], for any channel.
    pub fn interpolate_channels(&self, sp: SurfacePoint, channels: &[&[f64]]) -> Vec<f64> {
        channels.iter().map(|ch| self.interpolate(sp, ch)).collect()
    }

    /// Interpolates a per-vertex vector field (#V vectors) at `sp`.
    ///
    /// # Panics
    /// As [`MeshLocator::interpolate`].
    pub fn interpolate_vec3(&self, sp: SurfacePoint, vertex_values: &[Vec3]) -> Vec3 {
        let [a, b, c] = self.faces[sp.face];
        sp.bary[0] * vertex_values[a] + sp.bary[1] * vertex_values[b] + sp.bary[2] * vertex_values[c]
    }
}

#[inline]
fn box_dist2(p: Vec3, min: Vec3, max: Vec3) -> f64 {
    let d = (min - p).max(Vec3::ZERO).max(p - max);
    d.length_squared()
}

/// Closest point of segment [a, b] to p as the parameter t in [0, 1] (0 for a zero-length segment).
#[inline]
fn segment_param(p: Vec3, a: Vec3, b: Vec3) -> f64 {
    let ab = b - a;
    let l2 = ab.length_squared();
    if l2 > 0.0 {
        ((p - a).dot(ab) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    }
}

/// Closest point of a possibly degenerate triangle by checking its three edges (used when the regular
/// region test cannot decide).
fn closest_point_degenerate(p: Vec3, a: Vec3, b: Vec3, c: Vec3) -> ([f64; 3], Vec3) {
    let mut best = ([1.0, 0.0, 0.0], a, f64::INFINITY);
    for (i, j, u, v) in [(0usize, 1usize, a, b), (1, 2, b, c), (2, 0, c, a)] {
        let t = segment_param(p, u, v);
        let q = u + t * (v - u);
        let d2 = (p - q).length_squared();
        if d2 < best.2 {
            let mut w = [0.0; 3];
            w[i] = 1.0 - t;
            w[j] += t;
            best = (w, q, d2);
        }
    }
    (best.0, best.1)
}

/// Closest point of triangle (a, b, c) to p: barycentric weights (clamped, sum 1) and the point.
///
/// Voronoi-region classification (as in Ericson, "Real-Time Collision Detection", 5.1.5); falls back to
/// the three edges when a denominator vanishes (degenerate triangles).
pub(crate) fn closest_point_triangle(p: Vec3, a: Vec3, b: Vec3, c: Vec3) -> ([f64; 3], Vec3) {
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = ab.dot(ap);
    let d2 = ac.dot(ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return ([1.0, 0.0, 0.0], a);
    }
    let bp = p - b;
    let d3 = ab.dot(bp);
    let d4 = ac.dot(bp);
    if d3 >= 0.0 && d4 <= d3 {
        return ([0.0, 1.0, 0.0], b);
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let den = d1 - d3;
        if den > 0.0 {
            let v = (d1 / den).clamp(0.0, 1.0);
            return ([1.0 - v, v, 0.0], a + v * ab);
        }
        return closest_point_degenerate(p, a, b, c);
    }
    let cp = p - c;
    let d5 = ab.dot(cp);
    let d6 = ac.dot(cp);
    if d6 >= 0.0 && d5 <= d6 {
        return ([0.0, 0.0, 1.0], c);
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let den = d2 - d6;
        if den > 0.0 {
            let w = (d2 / den).clamp(0.0, 1.0);
            return ([1.0 - w, 0.0, w], a + w * ac);
        }
        return closest_point_degenerate(p, a, b, c);
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let den = (d4 - d3) + (d5 - d6);
        if den > 0.0 {
            let w = ((d4 - d3) / den).clamp(0.0, 1.0);
            return ([0.0, 1.0 - w, w], b + w * (c - b));
        }
        return closest_point_degenerate(p, a, b, c);
    }
    let den = va + vb + vc;
    // Relative test: den is |ab x ac|^2; treat tiny values (sliver / collinear) as degenerate.
    let scale = ab.length_squared() * ac.length_squared();
    if den.is_nan() || den <= 1e-14 * scale || !den.is_finite() {
        return closest_point_degenerate(p, a, b, c);
    }
    let v = vb / den;
    let w = vc / den;
    let u = 1.0 - v - w;
    if u < 0.0 || v < 0.0 || w < 0.0 {
        // Rounding put us marginally outside; the edge test is exact enough there.
        return closest_point_degenerate(p, a, b, c);
    }
    ([u, v, w], a + v * ab + w * ac)
}
