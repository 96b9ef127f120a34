//! Reference geodesic distances that need no linear solver: Dijkstra on the edge graph and first-order fast
//! marching on the triangles.
//!
//! Both are used to cross-check the heat method ([`super::HeatGeodesics`]) in tests.
//! - [`dijkstra_distances`] gives the exact length of the shortest path that runs along mesh edges. It is an
//!   upper bound of the true geodesic distance (typically 5-15% too long on irregular triangulations, exact
//!   along straight edge lines of a regular grid).
//! - [`fast_marching_distances`] is the Kimmel-Sethian style fast marching method: each triangle with two
//!   accepted corners propagates a planar wavefront to the third corner (the virtual source is unfolded into
//!   the triangle's plane); when the straight ray from the virtual source does not cross the opposite edge the
//!   update falls back to the edge updates. First-order accurate (error O(h)).
//!
//! # References
//! - R. Kimmel, J. A. Sethian, "Computing geodesic paths on manifolds", PNAS 95(15), 1998.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use crate::error::{Error, MeshError, Result};
use crate::mesh::TriMesh;

/// A heap entry ordered so that `BinaryHeap` pops the smallest distance first.
#[derive(Clone, Copy, PartialEq)]
struct Entry {
    dist: f64,
    vertex: usize,
}

impl Eq for Entry {}

impl Ord for Entry {
    fn cmp(&self, other: &Self) -> Ordering {
        other.dist.total_cmp(&self.dist).then_with(|| other.vertex.cmp(&self.vertex))
    }
}

impl PartialOrd for Entry {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

/// Checks face indices and source indices.
fn check_inputs(mesh: &TriMesh, sources: &[usize]) -> Result<()> {
    let n = mesh.vertex_count();
    if n == 0 || mesh.faces.is_empty() {
        return Err(MeshError::Empty { vertices: n, faces: mesh.faces.len() }.into());
    }
    for (f, face) in mesh.faces.iter().enumerate() {
        for &i in face {
            if i >= n {
                return Err(MeshError::IndexOutOfRange { face: f, index: i, vertex_count: n }.into());
            }
        }
    }
    if sources.is_empty() {
        return Err(Error::InvalidOption { name: "sources", message: "at least one source vertex is needed".into() });
    }
    if let Some(&s) = sources.iter().find(|&&s| s >= n) {
        return Err(Error::InvalidOption {
            name: "sources",
            message: format!("source vertex {s} out of range (mesh has {n} vertices)"),
        });
    }
    Ok(())
}

/// Shortest edge-path distances from a set of source vertices (multi-source Dijkstra).
///
/// - `mesh`: #V positions, #F faces.
/// - `sources`: vertex indices with distance 0 (at least one).
///
/// Returns #V distances in model units; vertices not connected to any source get `f64::INFINITY`.
///
/// # Errors
/// [`MeshError::Empty`], [`MeshError::IndexOutOfRange`] for a bad face, [`Error::InvalidOption`] for no source or
/// a source out of range.
pub fn dijkstra_distances(mesh: &TriMesh, sources: &[usize]) -> Result<Vec<f64>> {
    check_inputs(mesh, sources)?;
    let adj = mesh.vertex_neighbours();
    let p = &mesh.positions;
    let mut dist = vec![f64::INFINITY; mesh.vertex_count()];
    let mut heap = BinaryHeap::new();
    for &s in sources {
        dist[s] = 0.0;
        heap.push(Entry { dist: 0.0, vertex: s });
    }
    while let Some(Entry { dist: d, vertex: v }) = heap.pop() {
        if d > dist[v] {
            continue;
        }
        for &w in &adj[v] {
            let nd = d + (p[v] - p[w]).length();
            if nd < dist[w] {
                dist[w] = nd;
                heap.push(Entry { dist: nd, vertex: w });
            }
        }
    }
    Ok(dist)
}

/// Fast-marching update of corner `a` from the accepted corners `b`, `c` of one triangle.
///
/// Unfolds the triangle into the plane with `b = (0, 0)`, `c = (|bc|, 0)` and `a` above the x axis, places the
/// virtual point source below the axis at distances `db`, `dc` from `b`, `c`, and returns its distance to `a`
/// when the straight ray from the source to `a` crosses the segment `bc`; otherwise the edge updates
/// `min(db + |ab|, dc + |ac|)`.
fn triangle_update(pa: crate::math::Vec3, pb: crate::math::Vec3, pc: crate::math::Vec3, db: f64, dc: f64) -> f64 {
    let ab = (pa - pb).length();
    let ac = (pa - pc).length();
    let fallback = (db + ab).min(dc + ac);
    let bc = pc - pb;
    let c = bc.length();
    if c <= 0.0 {
        return fallback;
    }
    let ex = bc / c;
    let ax = (pa - pb).dot(ex);
    let ay = ((pa - pb) - ax * ex).length();
    if ay <= 0.0 {
        return fallback;
    }
    let sx = (db * db - dc * dc + c * c) / (2.0 * c);
    let sy2 = db * db - sx * sx;
    if sy2 < 0.0 {
        return fallback;
    }
    let sy = -sy2.sqrt();
    // Where the segment from the source (sx, sy) to a = (ax, ay) crosses y = 0.
    let t = -sy / (ay - sy);
    let xc = sx + t * (ax - sx);
    if (0.0..=c).contains(&xc) {
        let d = ((ax - sx).powi(2) + (ay - sy).powi(2)).sqrt();
        d.min(fallback)
    } else {
        fallback
    }
}

/// First-order fast-marching geodesic distances from a set of source vertices.
///
/// - `mesh`: #V positions, #F faces (manifold or not; every face is used on its own).
/// - `sources`: vertex indices with distance 0 (at least one).
///
/// Returns #V distances in model units (`f64::INFINITY` where unreachable). Accuracy (see
/// `tests/geodesic.rs`): mean relative error about 0.3% on a 2562-vertex unit icosphere and 0.15% on a jittered
/// flat patch; very accurate next to the source (exact along edges). Obtuse triangles fall back to edge
/// updates and overestimate. For many sources build a [`FastMarchingGeodesics`] once.
///
/// # Errors
/// As [`dijkstra_distances`].
pub fn fast_marching_distances(mesh: &TriMesh, sources: &[usize]) -> Result<Vec<f64>> {
    FastMarchingGeodesics::new(mesh)?.distances_from(sources)
}

/// A reusable fast-marching solver for one mesh (vertex-face incidence built once).
#[derive(Debug, Clone)]
pub struct FastMarchingGeodesics {
    positions: Vec<crate::math::Vec3>,
    faces: Vec<[usize; 3]>,
    /// CSR offsets (#V + 1) into `vertex_faces`.
    vf_offsets: Vec<usize>,
    vertex_faces: Vec<usize>,
}

impl FastMarchingGeodesics {
    /// Builds the solver for `mesh` (#V positions, #F faces, model units).
    ///
    /// # Errors
    /// [`MeshError::Empty`], [`MeshError::IndexOutOfRange`].
    pub fn new(mesh: &TriMesh) -> Result<Self> {
        check_inputs(mesh, &[0])?;
        let n = mesh.vertex_count();
        let mut counts = vec![0usize; n + 1];
        for face in &mesh.faces {
            for &v in face {
                counts[v + 1] += 1;
            }
        }
        for i in 0..n {
            counts[i + 1] += counts[i];
        }
        let mut fill = counts.clone();
        let mut vertex_faces = vec![0; counts[n]];
        for (f, face) in mesh.faces.iter().enumerate() {
            for &v in face {
                vertex_faces[fill[v]] = f;
                fill[v] += 1;
            }
        }
        Ok(Self { positions: mesh.positions.clone(), faces: mesh.faces.clone(), vf_offsets: counts, vertex_faces })
    }

    /// Number of vertices #V.
    pub fn vertex_count(&self) -> usize {
        self.positions.len()
    }

    /// The mesh faces (#F).
    pub fn faces(&self) -> &[[usize; 3]] {
        &self.faces
    }

    /// Distances from a set of source vertices (to the nearest source), #V, model units.
    ///
    /// # Errors
    /// [`Error::InvalidOption`] for no source or a source out of range.
    pub fn distances_from(&self, sources: &[usize]) -> Result<Vec<f64>> {
        self.check(sources)?;
        if sources.is_empty() {
            return Err(Error::InvalidOption { name: "sources", message: "at least one source vertex is needed".into() });
        }
        let mut dist = Vec::new();
        let mut accepted = Vec::new();
        self.march(sources, &mut dist, &mut accepted);
        Ok(dist)
    }

    /// One single-source field per entry of `sources`, handed to `visit(index_in_sources, field)` in order
    /// (same contract as [`super::HeatGeodesics::for_each_field`]).
    ///
    /// # Errors
    /// [`Error::InvalidOption`] for a source out of range; [`Error::Cancelled`].
    pub fn for_each_field(
        &self,
        sources: &[usize],
        progress: &crate::progress::Progress,
        mut visit: impl FnMut(usize, &[f64]),
    ) -> Result<()> {
        self.check(sources)?;
        let mut dist = Vec::new();
        let mut accepted = Vec::new();
        for (i, &s) in sources.iter().enumerate() {
            if i % 64 == 0 {
                progress.report("geodesics", i as f64 / sources.len().max(1) as f64)?;
            }
            self.march(&[s], &mut dist, &mut accepted);
            visit(i, &dist);
        }
        progress.report("geodesics", 1.0)?;
        Ok(())
    }

    fn check(&self, sources: &[usize]) -> Result<()> {
        let n = self.vertex_count();
        if let Some(&s) = sources.iter().find(|&&s| s >= n) {
            return Err(Error::InvalidOption {
                name: "sources",
                message: format!("source vertex {s} out of range (mesh has {n} vertices)"),
            });
        }
        Ok(())
    }

    fn march(&self, sources: &[usize], dist: &mut Vec<f64>, accepted: &mut Vec<bool>) {
        let n = self.vertex_count();
        let p = &self.positions;
        dist.clear();
        dist.resize(n, f64::INFINITY);
        accepted.clear();
        accepted.resize(n, false);
        let mut heap = BinaryHeap::new();
        for &s in sources {
            dist[s] = 0.0;
            heap.push(Entry { dist: 0.0, vertex: s });
        }
        while let Some(Entry { dist: d, vertex: v }) = heap.pop() {
            if accepted[v] || d > dist[v] {
                continue;
            }
            accepted[v] = true;
            for &f in &self.vertex_faces[self.vf_offsets[v]..self.vf_offsets[v + 1]] {
                let face = self.faces[f];
                let k = face.iter().position(|&x| x == v).unwrap_or(0);
                let o1 = face[(k + 1) % 3];
                let o2 = face[(k + 2) % 3];
                for (a, b) in [(o1, o2), (o2, o1)] {
                    if accepted[a] {
                        continue;
                    }
                    let nd = if accepted[b] {
                        triangle_update(p[a], p[v], p[b], dist[v], dist[b])
                    } else {
                        dist[v] + (p[a] - p[v]).length()
                    };
                    if nd < dist[a] {
                        dist[a] = nd;
                        heap.push(Entry { dist: nd, vertex: a });
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Vec3;

    fn grid(n: usize) -> TriMesh {
        let mut positions = Vec::new();
        for j in 0..=n {
            for i in 0..=n {
                positions.push(Vec3::new(i as f64, j as f64, 0.0));
            }
        }
        let id = |i: usize, j: usize| j * (n + 1) + i;
        let mut faces = Vec::new();
        for j in 0..n {
            for i in 0..n {
                faces.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
                faces.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
            }
        }
        TriMesh::new(positions, faces)
    }

    #[test]
    fn dijkstra_on_grid_is_edge_path_length() {
        let m = grid(4);
        let d = dijkstra_distances(&m, &[0]).unwrap();
        // Along the x axis: exact.
        assert!((d[4] - 4.0).abs() < 1e-12);
        // Diagonal (i, i): the diagonals i..i+1 exist, so sqrt(2) * i.
        assert!((d[4 * 5 + 4] - 4.0 * 2f64.sqrt()).abs() < 1e-12);
    }

    #[test]
    fn fast_marching_on_flat_grid_is_close_to_euclidean() {
        let m = grid(20);
        let d = fast_marching_distances(&m, &[0]).unwrap();
        for (v, p) in m.positions.iter().enumerate() {
            let e = p.length();
            assert!(d[v] >= e - 1e-9, "fast marching below the Euclidean distance at {v}");
            assert!(d[v] <= e * 1.08 + 1e-9, "vertex {v}: {} vs {e}", d[v]);
        }
    }

    #[test]
    fn bad_sources_are_errors() {
        let m = grid(2);
        assert!(dijkstra_distances(&m, &[]).is_err());
        assert!(fast_marching_distances(&m, &[100]).is_err());
    }
}
