//! Validation of triangle meshes: is the input a closed, connected, manifold, consistently oriented,
//! genus-zero surface without degenerate or non-finite data?
//!
//! [`analyze`] never fails: it measures everything it can on any input (including out-of-range indices and
//! NaN coordinates) and returns a [`MeshReport`]. [`MeshReport::first_error`] turns the report into the most
//! important [`MeshError`], and [`validate`] combines both.
//!
//! Topology is computed over the *topological faces*: faces whose three indices are in range and distinct,
//! and that do not repeat the vertex set of an earlier face. The other faces are reported (as out of range,
//! degenerate or duplicate) and otherwise ignored. Run time is `O((V + F) log F)` (a sort of the half-edges).

use crate::{
    error::MeshError,
    math::{triangle_area, DEGENERATE_AREA_REL, Real},
    mesh::{Aabb, TriMesh},
    Error, Result,
};
use serde::{Serialize, Serializer};

/// Topological and geometric summary of a mesh, as computed by [`analyze`].
///
/// All index lists are sorted increasingly unless stated otherwise; vertex pairs `(a, b)` have `a < b`.
#[derive(Debug, Clone, Default, Serialize)]
pub struct MeshReport {
    /// Number of vertices (`positions.len()`).
    pub vertices: usize,
    /// Number of faces (`faces.len()`).
    pub faces: usize,
    /// Number of distinct undirected edges of the topological faces.
    pub edges: usize,
    /// Face count of every edge-connected component of the topological faces, largest first.
    pub components: Vec<usize>,
    /// Length in edges of every boundary loop, longest first (empty for a closed mesh). On non-manifold
    /// boundaries a "loop" may be an open chain; every boundary edge belongs to exactly one loop.
    pub boundary_loops: Vec<usize>,
    /// Edges `(a, b)` shared by more than two faces.
    pub non_manifold_edges: Vec<(usize, usize)>,
    /// Number of faces on each edge of [`MeshReport::non_manifold_edges`] (same order).
    pub non_manifold_edge_faces: Vec<usize>,
    /// Vertices whose faces form more than one fan (edge-connected group around the vertex).
    pub non_manifold_vertices: Vec<usize>,
    /// Number of fans around each vertex of [`MeshReport::non_manifold_vertices`] (same order).
    pub non_manifold_vertex_fans: Vec<usize>,
    /// Faces (in range) that repeat a vertex, have zero area, or area below
    /// `DEGENERATE_AREA_REL * mean face area` ([`crate::math::DEGENERATE_AREA_REL`]).
    pub degenerate_faces: Vec<usize>,
    /// Pairs `(first, later)` of faces with the same vertex set (either orientation), sorted by `later`.
    pub duplicate_faces: Vec<(usize, usize)>,
    /// Vertices with a NaN or infinite coordinate.
    pub non_finite_vertices: Vec<usize>,
    /// `(face, index)` for every face corner whose vertex index is `>= vertices`, in face order.
    pub out_of_range: Vec<(usize, usize)>,
    /// Vertices not used by any face (counting faces whose indices are all in range).
    pub unreferenced_vertices: Vec<usize>,
    /// Manifold interior edges `(a, b)` whose two faces traverse them in the same direction.
    pub inconsistent_orientation_edges: Vec<(usize, usize)>,
    /// Euler characteristic `V' - E + F'` where `V'` counts vertices used by topological faces, `E` is
    /// [`MeshReport::edges`] and `F'` the number of topological faces.
    pub euler_characteristic: i64,
    /// Genus `(2 - chi) / 2`, only when the mesh is closed, edge- and vertex-manifold, connected and `chi`
    /// is even; `None` otherwise.
    pub genus: Option<i64>,
    /// Total area of the faces with finite, in-range corners (model units squared).
    pub area: Real,
    /// Bounding box of the finite vertices, `None` when there is none. Serialised as
    /// `{"min": [x, y, z], "max": [x, y, z]}` or `null`.
    #[serde(serialize_with = "serialize_bbox")]
    pub bounding_box: Option<Aabb>,
}

fn serialize_bbox<S: Serializer>(b: &Option<Aabb>, s: S) -> std::result::Result<S::Ok, S::Error> {
    #[derive(Serialize)]
    struct B {
        min: [f64; 3],
        max: [f64; 3],
    }
    b.map(|b| B { min: b.min.to_array(), max: b.max.to_array() }).serialize(s)
}

/// Disjoint-set forest with path halving and union by size.
struct UnionFind {
    parent: Vec<u32>,
    size: Vec<u32>,
}

impl UnionFind {
    fn new(n: usize) -> Self {
        Self { parent: (0..n as u32).collect(), size: vec![1; n] }
    }
    fn find(&mut self, mut x: usize) -> usize {
        while self.parent[x] as usize != x {
            let p = self.parent[x] as usize;
            self.parent[x] = self.parent[p];
            x = self.parent[x] as usize;
        }
        x
    }
    fn union(&mut self, a: usize, b: usize) {
        let (mut a, mut b) = (self.find(a), self.find(b));
        if a == b {
            return;
        }
        if self.size[a] < self.size[b] {
            std::mem::swap(&mut a, &mut b);
        }
        self.parent[b] = a as u32;
        self.size[a] += self.size[b];
    }
}

/// One face side of an undirected edge.
#[derive(Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
struct HalfEdge {
    lo: usize,
    hi: usize,
    face: usize,
    /// Corner (0..3) of `lo` and of `hi` in `face`.
    c_lo: u8,
    c_hi: u8,
    /// True when the face traverses the edge as `lo -> hi`.
    forward: bool,
}

/// Measures the topology and geometry of `mesh` (see [`MeshReport`]); never fails or panics.
///
/// `mesh`: `positions` #V, `faces` #F (indices may be anything; out-of-range ones are reported, never used).
pub fn analyze(mesh: &TriMesh) -> MeshReport {
    let nv = mesh.positions.len();
    let nf = mesh.faces.len();
    let mut r = MeshReport { vertices: nv, faces: nf, ..Default::default() };

    // Vertices: finiteness and bounding box.
    let finite: Vec<bool> = mesh.positions.iter().map(|p| p.is_finite()).collect();
    r.non_finite_vertices = (0..nv).filter(|&i| !finite[i]).collect();
    r.bounding_box = mesh
        .positions
        .iter()
        .filter(|p| p.is_finite())
        .fold(None, |acc: Option<Aabb>, p| match acc {
            None => Some(Aabb { min: *p, max: *p }),
            Some(b) => Some(Aabb { min: b.min.min(*p), max: b.max.max(*p) }),
        });

    // Faces: range, areas, repeated indices.
    let mut in_range = vec![true; nf];
    let mut referenced = vec![false; nv];
    for (f, face) in mesh.faces.iter().enumerate() {
        for &i in face {
            if i >= nv {
                r.out_of_range.push((f, i));
                in_range[f] = false;
            }
        }
        if in_range[f] {
            for &i in face {
                referenced[i] = true;
            }
        }
    }
    r.unreferenced_vertices = (0..nv).filter(|&i| !referenced[i]).collect();

    let mut areas = vec![Real::NAN; nf];
    let (mut area_sum, mut area_n) = (0.0, 0usize);
    for f in 0..nf {
        if !in_range[f] {
            continue;
        }
        let [a, b, c] = mesh.faces[f];
        if finite[a] && finite[b] && finite[c] {
            let ar = triangle_area(mesh.positions[a], mesh.positions[b], mesh.positions[c]);
            if ar.is_finite() {
                areas[f] = ar;
                area_sum += ar;
                area_n += 1;
            }
        }
    }
    r.area = area_sum;
    let mean_area = if area_n > 0 { area_sum / area_n as Real } else { 0.0 };
    let repeated = |face: &[usize; 3]| face[0] == face[1] || face[1] == face[2] || face[0] == face[2];
    for f in 0..nf {
        if !in_range[f] {
            continue;
        }
        let ar = areas[f];
        let tiny = ar.is_finite() && (ar == 0.0 || ar < DEGENERATE_AREA_REL * mean_area);
        if repeated(&mesh.faces[f]) || tiny {
            r.degenerate_faces.push(f);
        }
    }

    // Duplicates (by sorted vertex triple) among in-range faces without repeated indices.
    let mut topo = vec![false; nf];
    let mut keyed: Vec<([usize; 3], usize)> = (0..nf)
        .filter(|&f| in_range[f] && !repeated(&mesh.faces[f]))
        .map(|f| {
            let mut k = mesh.faces[f];
            k.sort_unstable();
            (k, f)
        })
        .collect();
    keyed.sort_unstable();
    let mut i = 0;
    while i < keyed.len() {
        let mut j = i + 1;
        while j < keyed.len() && keyed[j].0 == keyed[i].0 {
            r.duplicate_faces.push((keyed[i].1, keyed[j].1));
            j += 1;
        }
        topo[keyed[i].1] = true;
        i = j;
    }
    r.duplicate_faces.sort_unstable_by_key(|&(a, b)| (b, a));

    // Half-edges of topological faces, grouped by undirected edge.
    let mut hes: Vec<HalfEdge> = Vec::with_capacity(3 * nf);
    let mut topo_faces = 0usize;
    for f in 0..nf {
        if !topo[f] {
            continue;
        }
        topo_faces += 1;
        let face = mesh.faces[f];
        for k in 0..3 {
            let (u, w) = (face[k], face[(k + 1) % 3]);
            let (ku, kw) = (k as u8, ((k + 1) % 3) as u8);
            hes.push(if u < w {
                HalfEdge { lo: u, hi: w, face: f, c_lo: ku, c_hi: kw, forward: true }
            } else {
                HalfEdge { lo: w, hi: u, face: f, c_lo: kw, c_hi: ku, forward: false }
            });
        }
    }
    hes.sort_unstable();

    let mut faces_uf = UnionFind::new(nf);
    let mut corners_uf = UnionFind::new(3 * nf);
    let mut boundary: Vec<HalfEdge> = Vec::new();
    let mut used_vertex = vec![false; nv];
    let mut i = 0;
    while i < hes.len() {
        let mut j = i + 1;
        while j < hes.len() && hes[j].lo == hes[i].lo && hes[j].hi == hes[i].hi {
            j += 1;
        }
        let group = &hes[i..j];
        r.edges += 1;
        let h0 = group[0];
        used_vertex[h0.lo] = true;
        used_vertex[h0.hi] = true;
        for h in &group[1..] {
            faces_uf.union(h0.face, h.face);
            corners_uf.union(3 * h0.face + h0.c_lo as usize, 3 * h.face + h.c_lo as usize);
            corners_uf.union(3 * h0.face + h0.c_hi as usize, 3 * h.face + h.c_hi as usize);
        }
        match group.len() {
            1 => boundary.push(h0),
            2 => {
                if group[0].forward == group[1].forward {
                    r.inconsistent_orientation_edges.push((h0.lo, h0.hi));
                }
            }
            n => {
                r.non_manifold_edges.push((h0.lo, h0.hi));
                r.non_manifold_edge_faces.push(n);
            }
        }
        i = j;
    }

    // Components.
    let mut comp_size = vec![0usize; nf];
    for f in 0..nf {
        if topo[f] {
            let root = faces_uf.find(f);
            comp_size[root] += 1;
        }
    }
    r.components = comp_size.into_iter().filter(|&s| s > 0).collect();
    r.components.sort_unstable_by(|a, b| b.cmp(a));

    // Fans around vertices: distinct corner roots per vertex.
    let mut vroots: Vec<(usize, usize)> = Vec::with_capacity(3 * topo_faces);
    for f in 0..nf {
        if topo[f] {
            for k in 0..3 {
                vroots.push((mesh.faces[f][k], corners_uf.find(3 * f + k)));
            }
        }
    }
    vroots.sort_unstable();
    vroots.dedup();
    let mut i = 0;
    while i < vroots.len() {
        let mut j = i + 1;
        while j < vroots.len() && vroots[j].0 == vroots[i].0 {
            j += 1;
        }
        if j - i > 1 {
            r.non_manifold_vertices.push(vroots[i].0);
            r.non_manifold_vertex_fans.push(j - i);
        }
        i = j;
    }

    // Boundary loops.
    r.boundary_loops = boundary_loops(&boundary, &mut corners_uf);

    let nv_used = used_vertex.iter().filter(|&&u| u).count();
    r.euler_characteristic = nv_used as i64 - r.edges as i64 + topo_faces as i64;
    let chi = r.euler_characteristic;
    if topo_faces > 0
        && r.boundary_loops.is_empty()
        && r.non_manifold_edges.is_empty()
        && r.non_manifold_vertices.is_empty()
        && r.components.len() == 1
        && chi % 2 == 0
    {
        r.genus = Some((2 - chi) / 2);
    }
    r
}

/// Walks the boundary edges (each with exactly one face) into loops. At a vertex with several boundary
/// edges the walk prefers the edge in the same fan as the one it arrived by, so that bow-tie boundaries
/// split into their natural loops. Undirected, so inconsistent orientation does not break loops.
fn boundary_loops(boundary: &[HalfEdge], corners: &mut UnionFind) -> Vec<usize> {
    if boundary.is_empty() {
        return Vec::new();
    }
    // Incidence lists: (vertex, edge index), sorted; offsets per vertex via binary search.
    let mut inc: Vec<(usize, usize)> = Vec::with_capacity(2 * boundary.len());
    for (e, h) in boundary.iter().enumerate() {
        inc.push((h.lo, e));
        inc.push((h.hi, e));
    }
    inc.sort_unstable();
    let range_of = |v: usize| {
        let a = inc.partition_point(|x| x.0 < v);
        let b = inc.partition_point(|x| x.0 <= v);
        a..b
    };
    // Fan root of edge e at vertex v.
    let root_at = |e: usize, v: usize, corners: &mut UnionFind| {
        let h = boundary[e];
        let c = if v == h.lo { h.c_lo } else { h.c_hi };
        corners.find(3 * h.face + c as usize)
    };
    let mut used = vec![false; boundary.len()];
    let mut loops = Vec::new();
    for start in 0..boundary.len() {
        if used[start] {
            continue;
        }
        used[start] = true;
        let start_v = boundary[start].lo;
        let mut cur_v = boundary[start].hi;
        let mut cur_e = start;
        let mut len = 1usize;
        while cur_v != start_v {
            let want = root_at(cur_e, cur_v, corners);
            let mut next: Option<usize> = None;
            for k in range_of(cur_v) {
                let e = inc[k].1;
                if used[e] {
                    continue;
                }
                let same_fan = root_at(e, cur_v, corners) == want;
                if next.is_none() || same_fan {
                    next = Some(e);
                    if same_fan {
                        break;
                    }
                }
            }
            let Some(e) = next else { break };
            used[e] = true;
            len += 1;
            let h = boundary[e];
            cur_v = if h.lo == cur_v { h.hi } else { h.lo };
            cur_e = e;
        }
        loops.push(len);
    }
    loops.sort_unstable_by(|a, b| b.cmp(a));
    loops
}

impl MeshReport {
    /// The most important reason why the mesh is not a valid closed genus-zero manifold, or `None`.
    ///
    /// Priority: empty, index out of range, non-finite coordinate, degenerate face, duplicate face,
    /// non-manifold edge, non-manifold vertex, unreferenced vertex, several components, boundary loops,
    /// inconsistent orientation, genus (Euler characteristic other than 2).
    pub fn first_error(&self) -> Option<MeshError> {
        if self.vertices == 0 || self.faces == 0 {
            return Some(MeshError::Empty { vertices: self.vertices, faces: self.faces });
        }
        if let Some(&(face, index)) = self.out_of_range.first() {
            return Some(MeshError::IndexOutOfRange { face, index, vertex_count: self.vertices });
        }
        if let Some(&vertex) = self.non_finite_vertices.first() {
            return Some(MeshError::NonFinite { vertex });
        }
        if let Some(&face) = self.degenerate_faces.first() {
            return Some(MeshError::DegenerateFace { face, count: self.degenerate_faces.len() });
        }
        if let Some(&(first, second)) = self.duplicate_faces.first() {
            return Some(MeshError::DuplicateFace { first, second });
        }
        if let Some(&(a, b)) = self.non_manifold_edges.first() {
            return Some(MeshError::NonManifoldEdge {
                a,
                b,
                faces: self.non_manifold_edge_faces.first().copied().unwrap_or(3),
                count: self.non_manifold_edges.len(),
            });
        }
        if let Some(&vertex) = self.non_manifold_vertices.first() {
            return Some(MeshError::NonManifoldVertex {
                vertex,
                fans: self.non_manifold_vertex_fans.first().copied().unwrap_or(2),
                count: self.non_manifold_vertices.len(),
            });
        }
        if let Some(&first) = self.unreferenced_vertices.first() {
            return Some(MeshError::UnreferencedVertices { first, count: self.unreferenced_vertices.len() });
        }
        if self.components.len() > 1 {
            return Some(MeshError::Components { count: self.components.len(), sizes: self.components.clone() });
        }
        if !self.boundary_loops.is_empty() {
            return Some(MeshError::Open { loops: self.boundary_loops.clone() });
        }
        if let Some(&(a, b)) = self.inconsistent_orientation_edges.first() {
            return Some(MeshError::InconsistentOrientation { a, b });
        }
        if self.euler_characteristic != 2 {
            let chi = self.euler_characteristic;
            return Some(MeshError::NotGenusZero { chi, genus: self.genus.unwrap_or((2 - chi) / 2) });
        }
        None
    }

    /// True when the mesh is a valid closed, connected, manifold, consistently oriented genus-zero surface
    /// (i.e. [`MeshReport::first_error`] is `None`).
    pub fn is_closed_genus_zero(&self) -> bool {
        self.first_error().is_none()
    }
}

/// Checks that `mesh` is a valid closed, connected, edge- and vertex-manifold, consistently oriented,
/// genus-zero triangle mesh without degenerate faces, non-finite coordinates or unused vertices.
///
/// `mesh`: `positions` #V, `faces` #F. Returns the full [`MeshReport`] when valid.
///
/// # Errors
/// [`Error::Mesh`] with the first problem found, in the priority order of [`MeshReport::first_error`].
pub fn validate(mesh: &TriMesh) -> Result<MeshReport> {
    let report = analyze(mesh);
    match report.first_error() {
        None => Ok(report),
        Some(e) => Err(Error::Mesh(e)),
    }
}
