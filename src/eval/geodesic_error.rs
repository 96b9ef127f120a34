//! Normalised geodesic error (NGE) of correspondences, Princeton protocol (Kim, Lipman, Funkhouser 2011).
//!
//! A match `(x, y)` of source vertex `x` to target point `y`, with ground truth `y*`, has
//! `NGE = d_target(y, y*) / sqrt(area(target))`, `d_target` the geodesic distance on the target mesh, from any
//! [`GeodesicSolver`]: the heat method ([`super::HeatGeodesics`], on the intrinsic Delaunay triangulation: about 1-3% mean
//! relative error, also on obtuse meshes, but 5-15% too short within 1-3 edges of the source) or fast marching ([`super::FastMarchingGeodesics`], about 0.3% mean,
//! accurate near the source, overestimates across obtuse triangles). NGE is dimensionless.
//!
//! Distances are computed with one heat-method field per distinct ground-truth vertex, solved in blocks of
//! right-hand sides; when the predicted vertices have fewer distinct values than the ground truth, the fields
//! are taken from the predicted vertices instead (`d(y, y*) = d(y*, y)`, which the heat method satisfies to
//! about 1%). For predicted points inside faces the field from `y*` is interpolated barycentrically.
//!
//! Ground truth ([`GroundTruth`]): `Identity` (vertex `i` of the source corresponds to vertex `i` of the target,
//! as in the Sumner poses) or `Pairs` (line `k` of `A.vts` and line `k` of `B.vts` correspond, as in TOSCA;
//! only those source vertices are evaluated).

use crate::error::{Error, Result};
use crate::mesh::io::read_vts;
use crate::mesh::TriMesh;
use crate::nearest_point::SurfacePoint;
use crate::progress::Progress;

use super::geodesic::GeodesicSolver;

/// Ground-truth correspondence between a source and a target mesh.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum GroundTruth {
    /// Source vertex `i` corresponds to target vertex `i` (requires equal vertex counts).
    Identity,
    /// Source vertex `src[k]` corresponds to target vertex `tgt[k]` (0-based; equal lengths).
    Pairs {
        /// Source vertices, one per correspondence.
        src: Vec<usize>,
        /// Target vertices, aligned with `src`.
        tgt: Vec<usize>,
    },
}

impl GroundTruth {
    /// Ground truth from the text of two `.vts` files (line `k` of `source_vts` corresponds to line `k` of
    /// `target_vts`).
    ///
    /// # Errors
    /// [`Error::Parse`] for a bad line; [`Error::InvalidOption`] when the files have different line counts.
    pub fn from_vts(source_vts: &str, target_vts: &str) -> Result<Self> {
        let src = read_vts(source_vts.as_bytes())?;
        let tgt = read_vts(target_vts.as_bytes())?;
        if src.len() != tgt.len() {
            return Err(Error::InvalidOption {
                name: "ground truth",
                message: format!("the .vts files have {} and {} entries", src.len(), tgt.len()),
            });
        }
        Ok(GroundTruth::Pairs { src, tgt })
    }

    /// The correspondences as `(source vertices, target vertices)`, both of the same length, checked against
    /// the vertex counts of the two meshes.
    ///
    /// # Errors
    /// [`Error::InvalidOption`] when `Identity` is used with different vertex counts, the pair lists differ in
    /// length, or an index is out of range.
    pub fn resolve(&self, source_vertices: usize, target_vertices: usize) -> Result<(Vec<usize>, Vec<usize>)> {
        match self {
            GroundTruth::Identity => {
                if source_vertices != target_vertices {
                    return Err(Error::InvalidOption {
                        name: "ground truth",
                        message: format!(
                            "identity ground truth needs equal vertex counts, got {source_vertices} and {target_vertices}"
                        ),
                    });
                }
                Ok(((0..source_vertices).collect(), (0..target_vertices).collect()))
            }
            GroundTruth::Pairs { src, tgt } => {
                if src.len() != tgt.len() {
                    return Err(Error::InvalidOption {
                        name: "ground truth",
                        message: format!("{} source and {} target indices", src.len(), tgt.len()),
                    });
                }
                if let Some(&v) = src.iter().find(|&&v| v >= source_vertices) {
                    return Err(Error::InvalidOption {
                        name: "ground truth",
                        message: format!("source vertex {v} out of range ({source_vertices} vertices)"),
                    });
                }
                if let Some(&v) = tgt.iter().find(|&&v| v >= target_vertices) {
                    return Err(Error::InvalidOption {
                        name: "ground truth",
                        message: format!("target vertex {v} out of range ({target_vertices} vertices)"),
                    });
                }
                Ok((src.clone(), tgt.clone()))
            }
        }
    }
}

/// Errors of a map evaluated against a ground truth, one entry per correspondence.
#[derive(Debug, Clone, PartialEq)]
pub struct MapErrors {
    /// Source vertex of each evaluated correspondence.
    pub source_vertices: Vec<usize>,
    /// Ground-truth target vertex of each correspondence.
    pub truth_vertices: Vec<usize>,
    /// NGE of each correspondence (dimensionless).
    pub errors: Vec<f64>,
}

impl MapErrors {
    /// The errors of the correspondences for which `keep(source_vertex, truth_vertex)` is true (e.g. border
    /// vertices of the target sphere: `|_, t| is_border[t]`).
    pub fn errors_where(&self, mut keep: impl FnMut(usize, usize) -> bool) -> Vec<f64> {
        (0..self.errors.len())
            .filter(|&k| keep(self.source_vertices[k], self.truth_vertices[k]))
            .map(|k| self.errors[k])
            .collect()
    }
}

fn check_target<G: GeodesicSolver + ?Sized>(target: &TriMesh, geo: &G) -> Result<f64> {
    if target.vertex_count() != geo.vertex_count() {
        return Err(Error::InvalidOption {
            name: "geodesics",
            message: format!(
                "solver built for {} vertices, target mesh has {}",
                geo.vertex_count(),
                target.vertex_count()
            ),
        });
    }
    let area = target.area();
    if !(area.is_finite() && area > 0.0) {
        return Err(Error::InvalidOption { name: "target", message: format!("target area is {area}") });
    }
    Ok(area.sqrt())
}

fn check_lengths(predicted: usize, truth: usize) -> Result<()> {
    if predicted != truth {
        return Err(Error::InvalidOption {
            name: "matches",
            message: format!("{predicted} predicted points but {truth} ground-truth vertices"),
        });
    }
    Ok(())
}

/// Distinct values of `keys` and, for each, the positions where it occurs: `(value, positions)`.
fn group_by(keys: &[usize]) -> (Vec<usize>, Vec<Vec<usize>>) {
    let mut order: Vec<usize> = (0..keys.len()).collect();
    order.sort_by_key(|&k| keys[k]);
    let mut values = Vec::new();
    let mut groups: Vec<Vec<usize>> = Vec::new();
    for k in order {
        if values.last() != Some(&keys[k]) {
            values.push(keys[k]);
            groups.push(Vec::new());
        }
        if let Some(g) = groups.last_mut() {
            g.push(k);
        }
    }
    (values, groups)
}

/// NGE of matches to target vertices: `errors[k] = d_target(predicted[k], truth[k]) / sqrt(area(target))`.
///
/// - `target`: the target mesh (#V_t); `geo`: its heat-method solver (built on the same mesh);
/// - `predicted`, `truth`: target vertices, one per match, equal lengths.
///
/// Returns one NGE per match (>= 0). Cost: one heat-method solve per distinct vertex of `truth` or
/// `predicted`, whichever has fewer.
///
/// # Errors
/// [`Error::InvalidOption`] for different lengths, an index out of range, a solver built for another vertex
/// count or a zero-area target.
pub fn normalized_geodesic_errors<G: GeodesicSolver + ?Sized>(target: &TriMesh, geo: &G, predicted: &[usize], truth: &[usize]) -> Result<Vec<f64>> {
    normalized_geodesic_errors_with_progress(target, geo, predicted, truth, &Progress::none())
}

/// [`normalized_geodesic_errors`] with progress reporting and cancellation (stage "geodesics").
///
/// # Errors
/// As [`normalized_geodesic_errors`], and [`Error::Cancelled`].
pub fn normalized_geodesic_errors_with_progress<G: GeodesicSolver + ?Sized>(
    target: &TriMesh,
    geo: &G,
    predicted: &[usize],
    truth: &[usize],
    progress: &Progress,
) -> Result<Vec<f64>> {
    let norm = check_target(target, geo)?;
    check_lengths(predicted.len(), truth.len())?;
    let n = target.vertex_count();
    if let Some(&v) = predicted.iter().chain(truth).find(|&&v| v >= n) {
        return Err(Error::InvalidOption { name: "matches", message: format!("vertex {v} out of range ({n} vertices)") });
    }
    let (tv, tg) = group_by(truth);
    let (pv, pg) = group_by(predicted);
    // Fields from the side with fewer distinct vertices; read at the other side.
    let (sources, groups, other) = if pv.len() < tv.len() { (pv, pg, truth) } else { (tv, tg, predicted) };
    let mut errors = vec![0.0; truth.len()];
    geo.visit_fields(&sources, progress, &mut |i, field| {
        for &k in &groups[i] {
            errors[k] = field[other[k]] / norm;
        }
    })?;
    Ok(errors)
}

/// NGE of matches to points inside target faces: `errors[k] = d_target(predicted[k], truth[k]) /
/// sqrt(area(target))`, the distance field from `truth[k]` interpolated barycentrically at `predicted[k]`.
///
/// # Errors
/// As [`normalized_geodesic_errors`], also for a face index out of range; [`Error::Cancelled`].
pub fn normalized_geodesic_errors_at_points<G: GeodesicSolver + ?Sized>(
    target: &TriMesh,
    geo: &G,
    predicted: &[SurfacePoint],
    truth: &[usize],
    progress: &Progress,
) -> Result<Vec<f64>> {
    let norm = check_target(target, geo)?;
    check_lengths(predicted.len(), truth.len())?;
    let n = target.vertex_count();
    if let Some(&v) = truth.iter().find(|&&v| v >= n) {
        return Err(Error::InvalidOption { name: "matches", message: format!("vertex {v} out of range ({n} vertices)") });
    }
    if let Some(p) = predicted.iter().find(|p| p.face >= target.face_count() || p.bary.iter().any(|w| !w.is_finite())) {
        return Err(Error::InvalidOption {
            name: "matches",
            message: format!("bad surface point: face {} of {}, weights {:?}", p.face, target.face_count(), p.bary),
        });
    }
    let (tv, tg) = group_by(truth);
    let mut errors = vec![0.0; truth.len()];
    geo.visit_fields(&tv, progress, &mut |i, field| {
        for &k in &tg[i] {
            let p = predicted[k];
            let face = geo.faces()[p.face];
            let d: f64 = (0..3).map(|c| p.bary[c] * field[face[c]]).sum();
            errors[k] = d.max(0.0) / norm;
        }
    })?;
    Ok(errors)
}

/// Evaluates a vertex-to-vertex map against a ground truth.
///
/// - `map`: #V_s target vertex for every source vertex;
/// - `source_vertices`: #V_s (for the ground truth's index checks);
/// - `truth`: the ground truth.
///
/// Returns the NGE of every ground-truth correspondence `k`: `d(map[src[k]], tgt[k]) / sqrt(area)`.
///
/// # Errors
/// As [`GroundTruth::resolve`] and [`normalized_geodesic_errors`]; [`Error::InvalidOption`] when
/// `map.len()` is not the source vertex count implied by the ground truth.
pub fn evaluate_vertex_map<G: GeodesicSolver + ?Sized>(target: &TriMesh, geo: &G, map: &[usize], truth: &GroundTruth, progress: &Progress) -> Result<MapErrors> {
    let (src, tgt) = truth.resolve(map.len(), target.vertex_count())?;
    let predicted: Vec<usize> = src.iter().map(|&s| map[s]).collect();
    let errors = normalized_geodesic_errors_with_progress(target, geo, &predicted, &tgt, progress)?;
    Ok(MapErrors { source_vertices: src, truth_vertices: tgt, errors })
}

/// Evaluates a vertex-to-surface-point map (`map`: #V_s points on the target) against a ground truth; see
/// [`evaluate_vertex_map`].
///
/// # Errors
/// As [`evaluate_vertex_map`] and [`normalized_geodesic_errors_at_points`].
pub fn evaluate_point_map<G: GeodesicSolver + ?Sized>(
    target: &TriMesh,
    geo: &G,
    map: &[SurfacePoint],
    truth: &GroundTruth,
    progress: &Progress,
) -> Result<MapErrors> {
    let (src, tgt) = truth.resolve(map.len(), target.vertex_count())?;
    let predicted: Vec<SurfacePoint> = src.iter().map(|&s| map[s]).collect();
    let errors = normalized_geodesic_errors_at_points(target, geo, &predicted, &tgt, progress)?;
    Ok(MapErrors { source_vertices: src, truth_vertices: tgt, errors })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vts_parsing() {
        assert_eq!(GroundTruth::from_vts("1\n5\n", "2\n3\n").unwrap(), GroundTruth::Pairs { src: vec![0, 4], tgt: vec![1, 2] });
        assert!(matches!(GroundTruth::from_vts("1\n0\n", "1\n2\n"), Err(Error::Parse { line: Some(2), .. })));
        assert!(GroundTruth::from_vts("1\n2\n", "1\n").is_err());
    }

    #[test]
    fn grouping() {
        let (v, g) = group_by(&[3, 1, 3, 2]);
        assert_eq!(v, vec![1, 2, 3]);
        assert_eq!(g, vec![vec![1], vec![3], vec![0, 2]]);
    }

    #[test]
    fn resolve_checks() {
        assert!(GroundTruth::Identity.resolve(3, 4).is_err());
        let gt = GroundTruth::Pairs { src: vec![0, 2], tgt: vec![1, 5] };
        assert!(gt.resolve(3, 5).is_err());
        assert_eq!(gt.resolve(3, 6).unwrap(), (vec![0, 2], vec![1, 5]));
    }
}
