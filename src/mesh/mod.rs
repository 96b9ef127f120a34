//! Triangle meshes: the [`TriMesh`] type, reading and writing ([`io`]), validation ([`validate()`]) and a
//! generator of synthetic test shapes ([`generate`]).
//!
//! Conventions: vertices are `positions[i]` (model units, whatever the file used); faces are
//! `faces[f] = [i, j, k]`, 0-based vertex indices, counter-clockwise seen from outside (outward normal
//! `(p_j - p_i) x (p_k - p_i)`). Vertex and face order are those of the input file.

pub mod generate;
pub mod io;
pub mod validate;

pub use validate::{validate, MeshReport};

use crate::math::{triangle_area, Real, Vec3};

/// An indexed triangle mesh.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TriMesh {
    /// Vertex positions, #V.
    pub positions: Vec<Vec3>,
    /// Triangles as 0-based vertex indices, #F, counter-clockwise seen from outside.
    pub faces: Vec<[usize; 3]>,
}

/// Axis-aligned bounding box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aabb {
    /// Minimum corner.
    pub min: Vec3,
    /// Maximum corner.
    pub max: Vec3,
}

/// A similarity transform `x -> scale * (x - centre)` used to normalise meshes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Normalization {
    /// Subtracted first (model units).
    pub centre: Vec3,
    /// Multiplied after centring (1 / model units).
    pub scale: Real,
}

impl TriMesh {
    /// Builds a mesh from positions and faces (no validation; see [`validate()`]).
    pub fn new(positions: Vec<Vec3>, faces: Vec<[usize; 3]>) -> Self {
        Self { positions, faces }
    }

    /// Number of vertices.
    pub fn vertex_count(&self) -> usize {
        self.positions.len()
    }

    /// Number of faces.
    pub fn face_count(&self) -> usize {
        self.faces.len()
    }

    /// The three corner positions of face `f`.
    ///
    /// # Panics
    /// If `f` or one of its indices is out of range.
    #[inline]
    pub fn corners(&self, f: usize) -> [Vec3; 3] {
        let [a, b, c] = self.faces[f];
        [self.positions[a], self.positions[b], self.positions[c]]
    }

    /// Area of every face, #F (model units squared).
    pub fn face_areas(&self) -> Vec<Real> {
        (0..self.faces.len())
            .map(|f| {
                let [a, b, c] = self.corners(f);
                triangle_area(a, b, c)
            })
            .collect()
    }

    /// Total surface area.
    pub fn area(&self) -> Real {
        self.face_areas().iter().sum()
    }

    /// Unit outward normal of every face, #F (zero for degenerate faces).
    pub fn face_normals(&self) -> Vec<Vec3> {
        (0..self.faces.len())
            .map(|f| {
                let [a, b, c] = self.corners(f);
                (b - a).cross(c - a).normalize_or_zero()
            })
            .collect()
    }

    /// Bounding box, or `None` for a mesh without vertices.
    pub fn bounding_box(&self) -> Option<Aabb> {
        let first = *self.positions.first()?;
        let (min, max) = self
            .positions
            .iter()
            .fold((first, first), |(lo, hi), p| (lo.min(*p), hi.max(*p)));
        Some(Aabb { min, max })
    }

    /// Area-weighted centroid of the surface (centroid of the faces weighted by area).
    pub fn area_centroid(&self) -> Vec3 {
        let mut sum = Vec3::ZERO;
        let mut total = 0.0;
        for f in 0..self.faces.len() {
            let [a, b, c] = self.corners(f);
            let w = triangle_area(a, b, c);
            sum += w * (a + b + c) / 3.0;
            total += w;
        }
        if total > 0.0 {
            sum / total
        } else {
            Vec3::ZERO
        }
    }

    /// A copy with every vertex position `p` replaced by `f(p)` and the same faces: a rigid motion, a
    /// scaling or any other map of the embedding (the connectivity, and so the face order, is kept).
    pub fn transformed(&self, f: impl Fn(Vec3) -> Vec3) -> TriMesh {
        TriMesh { positions: self.positions.iter().map(|p| f(*p)).collect(), faces: self.faces.clone() }
    }

    /// The transform that centres the surface at its area centroid and scales it to unit total area.
    pub fn unit_area_normalization(&self) -> Normalization {
        let area = self.area();
        let scale = if area > 0.0 { 1.0 / area.sqrt() } else { 1.0 };
        Normalization { centre: self.area_centroid(), scale }
    }

    /// A copy centred at the area centroid with unit total area, and the transform used.
    pub fn normalized_unit_area(&self) -> (TriMesh, Normalization) {
        let n = self.unit_area_normalization();
        (self.transformed(|p| (p - n.centre) * n.scale), n)
    }

    /// Mean edge length over all face corners (each interior edge counted twice).
    pub fn mean_edge_length(&self) -> Real {
        if self.faces.is_empty() {
            return 0.0;
        }
        let mut s = 0.0;
        for f in 0..self.faces.len() {
            let [a, b, c] = self.corners(f);
            s += (a - b).length() + (b - c).length() + (c - a).length();
        }
        s / (3.0 * self.faces.len() as Real)
    }

    /// Vertex adjacency: for each of the #V vertices, the vertices that share an edge with it (sorted, each
    /// once).
    pub fn vertex_neighbours(&self) -> Vec<Vec<usize>> {
        let mut adj = vec![Vec::new(); self.vertex_count()];
        for &[a, b, c] in &self.faces {
            for (p, q) in [(a, b), (b, c), (c, a)] {
                adj[p].push(q);
                adj[q].push(p);
            }
        }
        for list in &mut adj {
            list.sort_unstable();
            list.dedup();
        }
        adj
    }
}
