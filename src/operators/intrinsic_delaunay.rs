//! Intrinsic Delaunay triangulation by edge flips (Bobenko & Springborn 2007; Fisher et al. 2006; Sharp,
//! Soliman & Crane 2019): the same surface and the same vertices, re-triangulated with geodesic edges so that
//! every edge is locally Delaunay (the angles opposite it sum to at most pi). Its cotangent Laplacian has no
//! negative edge weights, so `M + t S` is an M-matrix and heat flows stay positive.
//!
//! Why: on meshes with obtuse triangles (the Sumner poses, for example) the extrinsic cotangent weights of
//! many edges are negative; the heat method's heat step then oscillates in sign far from the source, where the
//! heat is below the solve's round-off, and its distances come out 24-66% short there on average (docs/bench.md,
//! "Geodesics"). On the intrinsic Delaunay triangulation they do not.
//!
//! Conventions: faces keep the input's orientation; `lengths[f][k]` is the length (model units) of the edge
//! of face `f` opposite its corner `k`, i.e. joining corners `k + 1` and `k + 2` (mod 3). Edges on a boundary
//! or shared by more than two faces are never flipped.

use std::collections::HashMap;

use nalgebra_sparse::{CooMatrix, CscMatrix};

use crate::error::{MeshError, Result};
use crate::math::{Real, Vec3};
use crate::TriMesh;

/// An intrinsic triangulation of a mesh's vertices: faces (#F, as many as the input) and their edge lengths.
#[derive(Debug, Clone)]
pub struct IntrinsicTriangulation {
    faces: Vec<[usize; 3]>,
    lengths: Vec<[Real; 3]>,
    /// `twin[f][k]`: the (face, corner) across the edge opposite corner `k` of face `f`, if flippable.
    twin: Vec<[Option<(usize, usize)>; 3]>,
    flips: usize,
}

/// Twice the area of a triangle with side lengths `a`, `b`, `c` (stable Heron formula; 0 when the lengths
/// violate the triangle inequality).
fn twice_area(a: Real, b: Real, c: Real) -> Real {
    let mut s = [a, b, c];
    s.sort_by(|x, y| y.total_cmp(x));
    let [a, b, c] = s;
    let p = (a + (b + c)) * (c - (a - b)) * (c + (a - b)) * (a + (b - c));
    if p > 0.0 {
        0.5 * p.sqrt()
    } else {
        0.0
    }
}

/// Cotangent of the angle opposite side `a` in a triangle with sides `a`, `b`, `c` (`None` if degenerate).
fn cot_opposite(a: Real, b: Real, c: Real) -> Option<Real> {
    let area2 = twice_area(a, b, c);
    (area2 > 0.0).then(|| (b * b + c * c - a * a) / (2.0 * area2))
}

impl IntrinsicTriangulation {
    /// The input mesh's own triangulation (no flips yet), with its Euclidean edge lengths.
    ///
    /// # Errors
    /// [`MeshError::Empty`] for no face; [`MeshError::IndexOutOfRange`] for a bad face index;
    /// [`MeshError::NonFinite`] for a non-finite position.
    pub fn new(mesh: &TriMesh) -> Result<Self> {
        let n = mesh.vertex_count();
        if mesh.faces.is_empty() || n == 0 {
            return Err(MeshError::Empty { vertices: n, faces: mesh.faces.len() }.into());
        }
        if let Some(v) = mesh.positions.iter().position(|p| !p.is_finite()) {
            return Err(MeshError::NonFinite { vertex: v }.into());
        }
        let mut directed: HashMap<(usize, usize), Vec<(usize, usize)>> = HashMap::with_capacity(3 * mesh.faces.len());
        let mut lengths = Vec::with_capacity(mesh.faces.len());
        for (f, face) in mesh.faces.iter().enumerate() {
            if let Some(&i) = face.iter().find(|&&i| i >= n) {
                return Err(MeshError::IndexOutOfRange { face: f, index: i, vertex_count: n }.into());
            }
            let p = |k: usize| mesh.positions[face[k % 3]];
            lengths.push([(p(2) - p(1)).length(), (p(0) - p(2)).length(), (p(1) - p(0)).length()]);
            for k in 0..3 {
                directed.entry((face[(k + 1) % 3], face[(k + 2) % 3])).or_default().push((f, k));
            }
        }
        let mut twin = vec![[None; 3]; mesh.faces.len()];
        for (&(a, b), here) in &directed {
            if here.len() != 1 {
                continue;
            }
            if let Some(there) = directed.get(&(b, a)) {
                if there.len() == 1 && there[0].0 != here[0].0 {
                    let (f, k) = here[0];
                    twin[f][k] = Some(there[0]);
                }
            }
        }
        Ok(Self { faces: mesh.faces.clone(), lengths, twin, flips: 0 })
    }

    /// The intrinsic Delaunay triangulation of `mesh`: [`Self::new`], then [`Self::flip_to_delaunay`].
    ///
    /// # Errors
    /// As [`Self::new`].
    pub fn delaunay(mesh: &TriMesh) -> Result<Self> {
        let mut t = Self::new(mesh)?;
        t.flip_to_delaunay();
        Ok(t)
    }

    /// Faces (#F, vertex indices of the input mesh, input orientation).
    pub fn faces(&self) -> &[[usize; 3]] {
        &self.faces
    }

    /// Edge lengths per face (#F, model units; entry `k` opposite corner `k`).
    pub fn lengths(&self) -> &[[Real; 3]] {
        &self.lengths
    }

    /// Number of edge flips made so far.
    pub fn flips(&self) -> usize {
        self.flips
    }

    /// Face `f` laid out in the plane: corner 0 at the origin, corner 1 on the positive x axis, corner 2 with
    /// y >= 0 (z = 0 for all three), model units. Degenerate faces lay out on the x axis.
    pub fn layout(&self, f: usize) -> [Vec3; 3] {
        let [l0, l1, l2] = self.lengths[f];
        let x = if l2 > 0.0 { (l1 * l1 + l2 * l2 - l0 * l0) / (2.0 * l2) } else { 0.0 };
        let y = (l1 * l1 - x * x).max(0.0).sqrt();
        [Vec3::ZERO, Vec3::new(l2, 0.0, 0.0), Vec3::new(x, y, 0.0)]
    }

    /// Area of face `f` (model units squared).
    pub fn area(&self, f: usize) -> Real {
        let [a, b, c] = self.lengths[f];
        0.5 * twice_area(a, b, c)
    }

    /// The cotangent stiffness `S` (#V x #V, `S_ij = -1/2 (cot a_ij + cot b_ij)` over this triangulation's
    /// edges, `S 1 = 0`), the lumped mass (#V, a third of the incident triangle areas) and the consistent
    /// mass (#V x #V) of this triangulation, for `vertex_count` vertices. On the input triangulation
    /// ([`Self::new`]) these equal [`crate::operators::cotan_stiffness`] and [`crate::operators::mass_matrix()`].
    pub fn operators(&self, vertex_count: usize) -> (CscMatrix<Real>, Vec<Real>, CscMatrix<Real>) {
        let n = vertex_count;
        let mut s = CooMatrix::new(n, n);
        let mut m = CooMatrix::new(n, n);
        let mut lumped = vec![0.0; n];
        for (f, face) in self.faces.iter().enumerate() {
            let area = self.area(f);
            if !(area > 0.0) {
                continue;
            }
            let l = self.lengths[f];
            for a in 0..3 {
                let (b, c) = ((a + 1) % 3, (a + 2) % 3);
                // half the cotangent of the angle at corner a weights the opposite edge b c
                let w = 0.25 * (l[b] * l[b] + l[c] * l[c] - l[a] * l[a]) / (2.0 * area);
                let (vb, vc) = (face[b], face[c]);
                s.push(vb, vc, -w);
                s.push(vc, vb, -w);
                s.push(vb, vb, w);
                s.push(vc, vc, w);
                lumped[face[a]] += area / 3.0;
                m.push(face[a], face[a], area / 6.0);
                m.push(vb, vc, area / 12.0);
                m.push(vc, vb, area / 12.0);
            }
        }
        (CscMatrix::from(&s), lumped, CscMatrix::from(&m))
    }

    /// Whether the edge opposite corner `k` of face `f` is locally Delaunay (opposite angles sum to at most
    /// pi, up to a relative tolerance of 1e-12); edges that cannot be flipped count as Delaunay.
    pub fn is_delaunay(&self, f: usize, k: usize) -> bool {
        let Some((g, m)) = self.twin[f][k] else { return true };
        let lf = self.lengths[f];
        let lg = self.lengths[g];
        match (cot_opposite(lf[k], lf[(k + 1) % 3], lf[(k + 2) % 3]), cot_opposite(lg[m], lg[(m + 1) % 3], lg[(m + 2) % 3])) {
            (Some(a), Some(b)) => a + b >= -1e-12 * (1.0 + a.abs() + b.abs()),
            _ => true,
        }
    }

    /// Flips edges until every edge is locally Delaunay (a queue of suspect edges; each flip re-queues the
    /// four edges around it). The flip algorithm terminates in exact arithmetic; a cap of `50 * #F` flips
    /// guards against round-off cycles. Returns the number of flips made by this call.
    pub fn flip_to_delaunay(&mut self) -> usize {
        let nf = self.faces.len();
        let mut queue: Vec<(usize, usize)> = (0..nf).flat_map(|f| (0..3).map(move |k| (f, k))).collect();
        let mut made = 0usize;
        let cap = 50 * nf;
        while let Some((f, k)) = queue.pop() {
            if made >= cap {
                break;
            }
            if self.is_delaunay(f, k) {
                continue;
            }
            if let Some(outer) = self.flip(f, k) {
                made += 1;
                queue.extend(outer);
            }
        }
        self.flips += made;
        made
    }

    /// Flips the edge opposite corner `k` of face `f` (with twin face `g`): the quad `a b d c` (`a` = corner
    /// `k` of `f`, `d` the corner of `g` opposite the edge `b c`) gets the diagonal `a d`. Returns the four
    /// outer edges of the quad (as (face, corner)) to re-check, or `None` when the edge cannot be flipped.
    fn flip(&mut self, f: usize, k: usize) -> Option<[(usize, usize); 4]> {
        let (g, m) = self.twin[f][k]?;
        if g == f {
            return None;
        }
        let (a, b, c) = (self.faces[f][k], self.faces[f][(k + 1) % 3], self.faces[f][(k + 2) % 3]);
        let d = self.faces[g][m];
        if self.faces[g][(m + 1) % 3] != c || self.faces[g][(m + 2) % 3] != b || a == d {
            return None;
        }
        let lf = self.lengths[f];
        let lg = self.lengths[g];
        let (bc, ca, ab) = (lf[k], lf[(k + 1) % 3], lf[(k + 2) % 3]);
        let (bd, dc) = (lg[(m + 1) % 3], lg[(m + 2) % 3]);
        // lay out b = (0, 0), c = (bc, 0), a above, d below
        if !(bc > 0.0) {
            return None;
        }
        let xa = (ab * ab + bc * bc - ca * ca) / (2.0 * bc);
        let ya = (ab * ab - xa * xa).max(0.0).sqrt();
        let xd = (bd * bd + bc * bc - dc * dc) / (2.0 * bc);
        let yd = -(bd * bd - xd * xd).max(0.0).sqrt();
        let ad = ((xa - xd).powi(2) + (ya - yd).powi(2)).sqrt();
        if !(ad.is_finite() && ad > 0.0) || twice_area(ab, bd, ad) <= 0.0 || twice_area(dc, ca, ad) <= 0.0 {
            return None;
        }
        // outer edges and their twins before the rewrite: f's ab (opposite c) and ca (opposite b),
        // g's bd (opposite c) and dc (opposite b)
        let t_ab = self.twin[f][(k + 2) % 3];
        let t_ca = self.twin[f][(k + 1) % 3];
        let t_bd = self.twin[g][(m + 1) % 3];
        let t_dc = self.twin[g][(m + 2) % 3];
        // f' = [a, b, d]: opposite a = bd, opposite b = da, opposite d = ab
        // g' = [d, c, a]: opposite d = ca, opposite c = ad, opposite a = dc
        self.faces[f] = [a, b, d];
        self.lengths[f] = [bd, ad, ab];
        self.faces[g] = [d, c, a];
        self.lengths[g] = [ca, ad, dc];
        self.twin[f] = [t_bd, Some((g, 1)), t_ab];
        self.twin[g] = [t_ca, Some((f, 1)), t_dc];
        for (face, corner, t) in [(f, 0, t_bd), (f, 2, t_ab), (g, 0, t_ca), (g, 2, t_dc)] {
            if let Some((h, j)) = t {
                self.twin[h][j] = Some((face, corner));
            }
        }
        Some([(f, 0), (f, 2), (g, 0), (g, 2)])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two triangles forming a thin rhombus whose shared edge is the long diagonal (not Delaunay).
    fn thin_rhombus() -> TriMesh {
        let positions = vec![Vec3::new(0.0, 0.2, 0.0), Vec3::new(-1.0, 0.0, 0.0), Vec3::new(1.0, 0.0, 0.0), Vec3::new(0.0, -0.2, 0.0)];
        // [a, b, c] = [top, left, right] and [d, c, b] = [bottom, right, left]: shared edge left-right
        TriMesh::new(positions, vec![[0, 1, 2], [3, 2, 1]])
    }

    #[test]
    fn a_long_diagonal_is_flipped_to_the_short_one() {
        let mesh = thin_rhombus();
        let mut t = IntrinsicTriangulation::new(&mesh).unwrap();
        assert!(!t.is_delaunay(0, 0));
        let area_before: Real = (0..2).map(|f| t.area(f)).sum();
        assert_eq!(t.flip_to_delaunay(), 1);
        // the new diagonal joins top and bottom: length 0.4
        assert!(t.faces().iter().all(|f| f.contains(&0) && f.contains(&3)));
        assert!(t.lengths().iter().all(|l| l.iter().any(|x| (x - 0.4).abs() < 1e-12)));
        let area_after: Real = (0..2).map(|f| t.area(f)).sum();
        assert!((area_before - area_after).abs() < 1e-12);
        assert!((0..2).all(|f| (0..3).all(|k| t.is_delaunay(f, k))));
        // the layout reproduces the lengths
        for f in 0..2 {
            let q = t.layout(f);
            for k in 0..3 {
                assert!(((q[(k + 1) % 3] - q[(k + 2) % 3]).length() - t.lengths()[f][k]).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn operators_of_the_input_triangulation_are_the_extrinsic_ones() {
        let mut mesh = crate::mesh::generate::icosphere(2);
        mesh.positions.iter_mut().for_each(|p| p.z *= 0.3);
        let (s, lumped, consistent) = IntrinsicTriangulation::new(&mesh).unwrap().operators(mesh.vertex_count());
        let dense = |m: &CscMatrix<Real>| {
            let mut d = vec![0.0; m.nrows() * m.ncols()];
            for (i, j, v) in m.triplet_iter() {
                d[i * m.ncols() + j] += *v;
            }
            d
        };
        let close = |a: &[Real], b: &[Real]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-12);
        assert!(close(&dense(&s), &dense(&crate::operators::cotan_stiffness(&mesh))));
        assert!(close(&lumped, &crate::operators::lumped_mass(&mesh)));
        assert!(close(&dense(&consistent), &dense(&crate::operators::mass_matrix(&mesh, crate::operators::MassKind::Consistent))));
    }

    #[test]
    fn closed_meshes_end_delaunay_with_their_area() {
        let mut mesh = crate::mesh::generate::icosphere(3);
        // squash to create obtuse triangles
        for p in &mut mesh.positions {
            p.z *= 0.15;
        }
        let mut t = IntrinsicTriangulation::new(&mesh).unwrap();
        let bad_before = (0..mesh.faces.len()).flat_map(|f| (0..3).map(move |k| (f, k))).filter(|&(f, k)| !t.is_delaunay(f, k)).count();
        assert!(bad_before > 0);
        let flips = t.flip_to_delaunay();
        assert!(flips > 0);
        let bad_after = (0..mesh.faces.len()).flat_map(|f| (0..3).map(move |k| (f, k))).filter(|&(f, k)| !t.is_delaunay(f, k)).count();
        assert_eq!(bad_after, 0);
        let area: Real = (0..mesh.faces.len()).map(|f| t.area(f)).sum();
        assert!((area - mesh.area()).abs() < 1e-9 * mesh.area());
        // every vertex still has faces (no vertex lost)
        let mut seen = vec![false; mesh.vertex_count()];
        t.faces().iter().flatten().for_each(|&v| seen[v] = true);
        assert!(seen.iter().all(|&s| s));
    }
}
