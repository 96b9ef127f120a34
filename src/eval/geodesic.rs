//! Geodesic distances on a triangle mesh by the heat method.
//!
//! Given sources `gamma`, the heat method (Crane, Weischedel, Wardetzky 2013):
//! 1. integrates heat flow for a short time `t` by one backward Euler step, `(M + t S) u = delta_gamma`;
//! 2. evaluates the per-face gradient of the piecewise-linear `u` and normalises it, `X = -grad u / |grad u|`
//!    (unit vectors pointing away from the sources);
//! 3. finds the function whose gradient best matches `X` in the least-squares sense, `S phi = b` with
//!    `b_i = sum_f area_f X_f . grad(psi_i)|_f` (the integrated divergence of `X`, sign convention of the
//!    positive semi-definite `S`);
//! 4. shifts `phi` so that the sources are at distance 0.
//!
//! `S` is the cotangent stiffness and `M` the lumped (default) or consistent mass of the mesh's **intrinsic
//! Delaunay triangulation** ([`crate::operators::IntrinsicTriangulation`], default; [`HeatOptions`] can run on
//! the mesh's own triangles instead). Both systems are factored once in [`HeatGeodesics::new`]; every source
//! then costs two sparse triangular solve pairs and two `O(#F)` loops. Many sources are solved in blocks of
//! columns ([`HeatGeodesics::for_each_field`]). The Poisson system `S phi = b` is singular (constants); it is
//! made definite by pinning vertex 0 (its row and column replaced by the identity, `b_0 = 0`, exact because
//! `sum_i b_i = 0`) plus a negligible `1e-12`-relative mass regularisation that keeps factorisation defined on
//! any further connected components.
//!
//! Why intrinsic Delaunay: on a mesh with obtuse triangles the cotangent weights of many edges are negative,
//! `M + t S` is no M-matrix, and far from the source (where the heat is below the solve's round-off) the heat
//! step changes sign and the normalised gradient points anywhere. On the Sumner cat-01 (7207 vertices) the
//! distances from three sources came out 66%, 24% and 43% short on average (mean relative error against fast
//! marching on the twice-subdivided mesh), up to 0.7-1.2 sqrt(area) short at the far end; on the intrinsic
//! Delaunay triangulation the mean relative error is 1.3-2.9% there (`GEODESIC_CHECK=cat-01 cargo run
//! --release --example landmark_lab`). On meshes that are already Delaunay nothing changes.
//!
//! Accuracy (measured in `tests/geodesic.rs`, `t = mean_edge_length^2`, lumped mass; relative error
//! `|d - d_exact| / d_exact`): unit icospheres with 642 / 2562 / 10242 vertices, mean 1.85% / 1.10% / 0.71%
//! against the great-circle distance, largest beyond 5 edge lengths from the source about 3%; a flat jittered
//! 41 x 41 patch, mean 1.4%, largest beyond 5 edges 3.4% (Neumann boundary); a flat strip of 126.9-degree
//! triangles 80 edge lengths across, mean 0.32%, largest 5.7% (46% mean on the strip's own triangles, fast
//! marching 12%). The heat method is too short next to the source: about 15% at one edge, 6% at 1-2 edges,
//! 2% at 4-5 edges (10242-vertex sphere), and on regular grids 4-5% short along the grid axes at any
//! distance. Not exactly symmetric: `d(a, b)` and `d(b, a)` agree to 0.6% of the distance (2562-vertex
//! sphere). [`super::FastMarchingGeodesics`] is more accurate at short range on well-shaped meshes (0.3% mean
//! on the 2562-vertex sphere) but overestimates on obtuse ones.
//!
//! # References
//! K. Crane, C. Weischedel, M. Wardetzky, "Geodesics in Heat: A New Approach to Computing Distance Based on
//! Heat Flow", ACM Transactions on Graphics 32(5), 2013.

use nalgebra_sparse::{CooMatrix, CscMatrix};

use crate::error::{Error, MeshError, NumericalError, Result};
use crate::math::{Real, Vec3};
use crate::mesh::TriMesh;
use crate::nearest_point::SurfacePoint;
use crate::operators::{IntrinsicTriangulation, MassKind, SparseCholesky};
use crate::progress::Progress;

/// A geodesic distance solver that the evaluation functions ([`super::normalized_geodesic_errors`],
/// [`super::nid`]) can use: [`HeatGeodesics`] or [`super::FastMarchingGeodesics`].
pub trait GeodesicSolver {
    /// Number of vertices #V of the mesh the solver was built on.
    fn vertex_count(&self) -> usize;
    /// Faces (#F) of that mesh, for barycentric interpolation.
    fn faces(&self) -> &[[usize; 3]];
    /// Computes one single-source distance field (#V, model units) per entry of `sources` and hands it to
    /// `visit(index_in_sources, field)`, in order.
    ///
    /// # Errors
    /// [`Error::InvalidOption`] for a source out of range; [`Error::Cancelled`] when `progress` cancels.
    fn visit_fields(&self, sources: &[usize], progress: &Progress, visit: &mut dyn FnMut(usize, &[Real])) -> Result<()>;
    /// Short name of the method ("heat method", "fast marching") for reports.
    fn method_name(&self) -> &'static str;
}

impl GeodesicSolver for HeatGeodesics {
    fn vertex_count(&self) -> usize {
        self.n
    }
    fn faces(&self) -> &[[usize; 3]] {
        &self.faces
    }
    fn visit_fields(&self, sources: &[usize], progress: &Progress, visit: &mut dyn FnMut(usize, &[Real])) -> Result<()> {
        self.for_each_field(sources, progress, visit)
    }
    fn method_name(&self) -> &'static str {
        "heat method"
    }
}

impl GeodesicSolver for super::FastMarchingGeodesics {
    fn vertex_count(&self) -> usize {
        super::FastMarchingGeodesics::vertex_count(self)
    }
    fn faces(&self) -> &[[usize; 3]] {
        super::FastMarchingGeodesics::faces(self)
    }
    fn visit_fields(&self, sources: &[usize], progress: &Progress, visit: &mut dyn FnMut(usize, &[Real])) -> Result<()> {
        self.for_each_field(sources, progress, visit)
    }
    fn method_name(&self) -> &'static str {
        "fast marching"
    }
}

/// Options of the heat method.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeatOptions {
    /// Heat time as a multiple of the squared mean edge length: `t = time_multiplier * h^2`, `h` the mean edge
    /// length in model units. Default 1.0 (the paper's choice). Larger values give smoother, less accurate
    /// distances; must be finite and > 0.
    pub time_multiplier: Real,
    /// Mass matrix of the heat step. Default [`MassKind::Lumped`] (positive heat on Delaunay meshes).
    pub mass: MassKind,
    /// Number of sources solved together in [`HeatGeodesics::for_each_field`] (right-hand-side columns per
    /// block). Default 32; must be >= 1. Memory: about `3 * block * #V` floats.
    pub block_columns: usize,
    /// Run the method on the intrinsic Delaunay triangulation of the mesh
    /// ([`crate::operators::IntrinsicTriangulation`]: same surface and vertices, edges flipped until every
    /// edge is locally Delaunay) instead of the mesh's own triangles. Default true: on meshes with obtuse
    /// triangles the extrinsic cotangent weights turn negative and the far field of the heat step breaks down
    /// (Sumner cat-01: mean relative error 24-66% against a refined fast-marching reference, 1.3-2.9% with
    /// this option; docs/bench.md "Geodesics"). On meshes that are already Delaunay nothing changes.
    pub intrinsic_delaunay: bool,
}

impl Default for HeatOptions {
    fn default() -> Self {
        Self { time_multiplier: 1.0, mass: MassKind::Lumped, block_columns: 32, intrinsic_delaunay: true }
    }
}

/// A prefactored heat-method geodesic distance solver for one mesh.
///
/// Build once with [`HeatGeodesics::new`], then query distance fields for any number of sources.
#[derive(Debug)]
pub struct HeatGeodesics {
    n: usize,
    positions: Vec<Vec3>,
    /// The mesh's faces (#F): surface points and interpolation refer to them.
    faces: Vec<[usize; 3]>,
    /// The faces the method runs on (#F): the intrinsic Delaunay triangulation's, or `faces`.
    heat_faces: Vec<[usize; 3]>,
    /// Area of each of `heat_faces`.
    face_areas: Vec<Real>,
    /// Gradient of each corner's hat function on each face, #F x 3 (1 / model units).
    grad_basis: Vec<[Vec3; 3]>,
    heat: SparseCholesky,
    poisson: SparseCholesky,
    pin: usize,
    time: Real,
    block: usize,
}

/// Sum of `alpha * a`, `beta * b` (optional) and a diagonal, as a CSC matrix.
fn combine(a: &CscMatrix<Real>, alpha: Real, b: Option<(&CscMatrix<Real>, Real)>, diag: &[Real]) -> Result<CscMatrix<Real>> {
    let n = a.nrows();
    let mut coo = CooMatrix::new(n, n);
    for (i, j, &v) in a.triplet_iter() {
        coo.push(i, j, alpha * v);
    }
    if let Some((b, beta)) = b {
        for (i, j, &v) in b.triplet_iter() {
            coo.push(i, j, beta * v);
        }
    }
    for (i, &d) in diag.iter().enumerate() {
        coo.push(i, i, d);
    }
    Ok(CscMatrix::from(&coo))
}

fn check_mesh(mesh: &TriMesh) -> Result<()> {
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
    if let Some(v) = mesh.positions.iter().position(|p| !p.is_finite()) {
        return Err(MeshError::NonFinite { vertex: v }.into());
    }
    Ok(())
}

impl HeatGeodesics {
    /// Precomputes the heat method on `mesh` (#V positions, #F faces; model units): assembles `S` and `M`,
    /// factors `M + t S` and the pinned `S`.
    ///
    /// # Errors
    /// - [`MeshError::Empty`], [`MeshError::IndexOutOfRange`], [`MeshError::NonFinite`] for unusable input;
    /// - [`Error::InvalidOption`] for a non-positive or non-finite `time_multiplier` or `block_columns == 0`;
    /// - [`NumericalError::NotPositiveDefinite`] when a factorisation fails (e.g. degenerate geometry).
    pub fn new(mesh: &TriMesh, opts: &HeatOptions) -> Result<Self> {
        check_mesh(mesh)?;
        if !(opts.time_multiplier.is_finite() && opts.time_multiplier > 0.0) {
            return Err(Error::InvalidOption {
                name: "time_multiplier",
                message: format!("must be finite and > 0, got {}", opts.time_multiplier),
            });
        }
        if opts.block_columns == 0 {
            return Err(Error::InvalidOption { name: "block_columns", message: "must be >= 1".into() });
        }
        let n = mesh.vertex_count();
        let h = mesh.mean_edge_length();
        let time = opts.time_multiplier * h * h;
        if !(time.is_finite() && time > 0.0) {
            return Err(MeshError::DegenerateFace { face: 0, count: mesh.faces.len() }.into());
        }

        // Per-face corner positions: the mesh's own triangles, or the intrinsic Delaunay triangles laid out in
        // the plane (one frame per face; only dot products within a face are used below).
        let tri = if opts.intrinsic_delaunay { IntrinsicTriangulation::delaunay(mesh)? } else { IntrinsicTriangulation::new(mesh)? };
        let heat_faces = tri.faces().to_vec();
        let corners: Vec<[Vec3; 3]> = (0..heat_faces.len()).map(|f| tri.layout(f)).collect();
        // Per-face gradients of the hat functions: grad psi_i = N x e_i / (2 A), e_i the edge opposite i (CCW).
        let mut face_areas = Vec::with_capacity(heat_faces.len());
        let mut grad_basis = Vec::with_capacity(heat_faces.len());
        for p in &corners {
            let cross = (p[1] - p[0]).cross(p[2] - p[0]);
            let twice_area = cross.length();
            if twice_area > 0.0 && twice_area.is_finite() {
                let nrm = cross / twice_area;
                let g = [
                    nrm.cross(p[2] - p[1]) / twice_area,
                    nrm.cross(p[0] - p[2]) / twice_area,
                    nrm.cross(p[1] - p[0]) / twice_area,
                ];
                face_areas.push(0.5 * twice_area);
                grad_basis.push(g);
            } else {
                face_areas.push(0.0);
                grad_basis.push([Vec3::ZERO; 3]);
            }
        }

        let (s, lumped, consistent) = tri.operators(n);
        let heat_matrix = match opts.mass {
            MassKind::Lumped => combine(&s, time, None, &lumped)?,
            MassKind::Consistent => combine(&s, time, Some((&consistent, 1.0)), &[])?,
        };
        let heat = SparseCholesky::new(&heat_matrix).map_err(|e| context(e, "heat method: M + t S"))?;

        // Pinned, slightly regularised stiffness.
        let pin = 0usize;
        let mean_sdiag = {
            let mut sum = 0.0;
            for (i, j, &v) in s.triplet_iter() {
                if i == j {
                    sum += v;
                }
            }
            sum / n as Real
        };
        let mean_mass = lumped.iter().sum::<Real>() / n as Real;
        let eps = if mean_mass > 0.0 { 1e-12 * mean_sdiag.abs() / mean_mass } else { 0.0 };
        let mut coo = CooMatrix::new(n, n);
        for (i, j, &v) in s.triplet_iter() {
            if i != pin && j != pin {
                coo.push(i, j, v);
            }
        }
        for (i, &m) in lumped.iter().enumerate() {
            coo.push(i, i, if i == pin { 1.0 } else { eps * m });
        }
        let poisson = SparseCholesky::new(&CscMatrix::from(&coo)).map_err(|e| context(e, "heat method: Poisson S"))?;

        Ok(Self {
            n,
            positions: mesh.positions.clone(),
            faces: mesh.faces.clone(),
            heat_faces,
            face_areas,
            grad_basis,
            heat,
            poisson,
            pin,
            time,
            block: opts.block_columns,
        })
    }

    /// Number of vertices #V of the mesh.
    pub fn vertex_count(&self) -> usize {
        self.n
    }

    /// The heat time `t` used (model units squared).
    pub fn time(&self) -> Real {
        self.time
    }

    /// Geodesic distances from a set of source vertices (distance to the nearest source), #V, model units.
    /// Values are clamped at 0; the nearest source is at exactly 0.
    ///
    /// # Errors
    /// [`Error::InvalidOption`] when `sources` is empty or holds an index `>= #V`.
    pub fn distances_from(&self, sources: &[usize]) -> Result<Vec<Real>> {
        self.check_sources(sources)?;
        let mut u = vec![0.0; self.n];
        for &s in sources {
            u[s] = 1.0;
        }
        self.heat.solve_in_place(&mut u);
        let mut phi = vec![0.0; self.n];
        self.divergence(&u, &mut phi);
        self.poisson.solve_in_place(&mut phi);
        let shift = sources.iter().map(|&s| phi[s]).fold(Real::INFINITY, Real::min);
        finish(&mut phi, shift);
        Ok(phi)
    }

    /// Geodesic distances from a point inside a face (`face`, barycentric `bary`), #V, model units. The heat
    /// source is the point's barycentric weights on the face corners. The field is shifted so that, on
    /// barycentric average, the three corners are at their straight-line distance from the point (inside one
    /// flat triangle that is the geodesic distance), then clamped at 0. A point at a corner gives exactly
    /// [`HeatGeodesics::distances_from`] of that vertex.
    ///
    /// # Errors
    /// [`Error::InvalidOption`] when the face is out of range or the weights are not finite.
    pub fn distances_from_point(&self, point: SurfacePoint) -> Result<Vec<Real>> {
        let face = *self.faces.get(point.face).ok_or_else(|| Error::InvalidOption {
            name: "source point",
            message: format!("face {} out of range (mesh has {} faces)", point.face, self.faces.len()),
        })?;
        if point.bary.iter().any(|w| !w.is_finite()) {
            return Err(Error::InvalidOption { name: "source point", message: "non-finite barycentric weight".into() });
        }
        let mut u = vec![0.0; self.n];
        for k in 0..3 {
            u[face[k]] += point.bary[k];
        }
        self.heat.solve_in_place(&mut u);
        let mut phi = vec![0.0; self.n];
        self.divergence(&u, &mut phi);
        self.poisson.solve_in_place(&mut phi);
        let wsum: Real = point.bary.iter().sum();
        if !(wsum.abs() > 0.0) {
            return Err(Error::InvalidOption { name: "source point", message: "barycentric weights sum to 0".into() });
        }
        let p: Vec3 = (0..3).map(|k| point.bary[k] * self.positions[face[k]]).sum::<Vec3>() / wsum;
        let shift: Real =
            (0..3).map(|k| point.bary[k] * (phi[face[k]] - (p - self.positions[face[k]]).length())).sum::<Real>() / wsum;
        finish(&mut phi, shift);
        Ok(phi)
    }

    /// Computes one single-source distance field per entry of `sources`, in blocks of
    /// [`HeatOptions::block_columns`] right-hand sides, and hands each to `visit(index_in_sources, field)`
    /// (field: #V distances, model units, as [`HeatGeodesics::distances_from`] with one source). Fields are
    /// visited in order and not kept. `progress` is told the fraction of sources done (stage "geodesics").
    ///
    /// # Errors
    /// [`Error::InvalidOption`] for a source `>= #V`; [`Error::Cancelled`] when `progress` cancels.
    pub fn for_each_field(&self, sources: &[usize], progress: &Progress, mut visit: impl FnMut(usize, &[Real])) -> Result<()> {
        self.check_indices(sources)?;
        let n = self.n;
        let mut u = Vec::new();
        let mut phi = Vec::new();
        let total = sources.len().max(1) as Real;
        for (b, chunk) in sources.chunks(self.block).enumerate() {
            progress.report("geodesics", (b * self.block) as Real / total)?;
            let nc = chunk.len();
            u.clear();
            u.resize(n * nc, 0.0);
            for (c, &s) in chunk.iter().enumerate() {
                u[c * n + s] = 1.0;
            }
            self.heat.solve_columns_in_place(&mut u, nc);
            phi.clear();
            phi.resize(n * nc, 0.0);
            for c in 0..nc {
                self.divergence(&u[c * n..(c + 1) * n], &mut phi[c * n..(c + 1) * n]);
            }
            self.poisson.solve_columns_in_place(&mut phi, nc);
            for (c, &s) in chunk.iter().enumerate() {
                let col = &mut phi[c * n..(c + 1) * n];
                let shift = col[s];
                finish(col, shift);
                visit(b * self.block + c, col);
            }
        }
        progress.report("geodesics", 1.0)?;
        Ok(())
    }

    /// Barycentric interpolation of a vertex field at a surface point of this mesh (`None` when the face is out
    /// of range).
    pub fn interpolate(&self, field: &[Real], point: SurfacePoint) -> Option<Real> {
        let face = self.faces.get(point.face)?;
        Some((0..3).map(|k| point.bary[k] * field[face[k]]).sum())
    }

    /// The faces of the mesh this solver was built on (#F).
    pub fn faces(&self) -> &[[usize; 3]] {
        &self.faces
    }

    /// Integrated divergence `b` of the normalised negative heat gradient (steps 2-3), pinned entry zeroed.
    fn divergence(&self, u: &[Real], b: &mut [Real]) {
        b.iter_mut().for_each(|x| *x = 0.0);
        for (f, face) in self.heat_faces.iter().enumerate() {
            let g = &self.grad_basis[f];
            let grad = g[0] * u[face[0]] + g[1] * u[face[1]] + g[2] * u[face[2]];
            let len = grad.length();
            if !(len > 0.0 && len.is_finite()) {
                continue;
            }
            let x = -grad / len;
            let a = self.face_areas[f];
            for k in 0..3 {
                b[face[k]] += a * x.dot(g[k]);
            }
        }
        b[self.pin] = 0.0;
    }

    fn check_indices(&self, sources: &[usize]) -> Result<()> {
        if let Some(&s) = sources.iter().find(|&&s| s >= self.n) {
            return Err(Error::InvalidOption {
                name: "sources",
                message: format!("source vertex {s} out of range (mesh has {} vertices)", self.n),
            });
        }
        Ok(())
    }

    fn check_sources(&self, sources: &[usize]) -> Result<()> {
        if sources.is_empty() {
            return Err(Error::InvalidOption { name: "sources", message: "at least one source vertex is needed".into() });
        }
        self.check_indices(sources)
    }
}

/// Shifts a field by `-shift` and clamps it at 0 (NaN entries stay NaN).
fn finish(phi: &mut [Real], shift: Real) {
    for x in phi.iter_mut() {
        let v = *x - shift;
        *x = if v < 0.0 { 0.0 } else { v };
    }
}

/// Adds a context to a factorisation error.
fn context(e: Error, what: &str) -> Error {
    match e {
        Error::Numerical(NumericalError::NotPositiveDefinite { context }) => {
            NumericalError::NotPositiveDefinite { context: format!("{what}: {context}") }.into()
        }
        other => other,
    }
}
