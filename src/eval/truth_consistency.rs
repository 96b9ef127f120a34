//! Ground-truth correspondences that disagree with their neighbours.
//!
//! The `.vts` files of the remeshed TOSCA shapes give, for each of 5000 reference points, its nearest vertex on
//! each remeshed shape. Where two parts of a shape nearly touch (a hand at the hip, the legs side by side),
//! that nearest vertex can lie on the other part, so one correspondence (row) jumps across the body while
//! the rows around it do not. No map can agree with such a row and with its neighbours at once; on the
//! TOSCA victoria poses these rows dominate the error tail (docs/registration.md section 13).
//!
//! A row `(s, t)` is *inconsistent* when the median geodesic distance on the target from `t` to the
//! ground-truth targets of the other rows at `s` and at the mesh neighbours of `s` exceeds a tolerance (in
//! units of sqrt(target area); [`TRUTH_INCONSISTENCY`] by default). Neighbouring vertices of a 5000-vertex
//! shape are about 0.015 apart in these units, so a consistent row's median is a few hundredths. The test
//! reads the ground truth alone, never a computed map, so excluding the flagged rows cannot favour any
//! method. A row without any neighbouring row is kept.

use crate::error::Result;
use crate::math::Real;
use crate::mesh::TriMesh;
use crate::progress::Progress;

use super::geodesic::GeodesicSolver;
use super::geodesic_error::GroundTruth;

/// Default tolerance of [`inconsistent_rows`], units of sqrt(target area): 0.1, about 7 edge lengths of a
/// 5000-vertex shape.
pub const TRUTH_INCONSISTENCY: Real = 0.1;

/// One flag per correspondence of `truth` (in its order, as [`GroundTruth::resolve`] lists them): true where
/// the row is inconsistent with its neighbours (module doc). `geo` must be built on `target` and give the
/// distance fields of the ground truth's target vertices (a [`super::DistanceTable`] of them will do). The
/// identity ground truth has no inconsistent row and needs no solve.
///
/// Cost: one distance field per distinct target vertex of the ground truth.
///
/// # Errors
/// As [`GroundTruth::resolve`] and the solver's `visit_fields`; [`crate::Error::Cancelled`].
pub fn inconsistent_rows<G: GeodesicSolver + ?Sized>(
    source: &TriMesh,
    target: &TriMesh,
    geo: &G,
    truth: &GroundTruth,
    tolerance: Real,
    progress: &Progress,
) -> Result<Vec<bool>> {
    let (src, tgt) = truth.resolve(source.vertex_count(), target.vertex_count())?;
    if matches!(truth, GroundTruth::Identity) {
        return Ok(vec![false; src.len()]);
    }
    // rows at each source vertex, as a CSR list
    let rows_at = csr(source.vertex_count(), src.iter().copied().enumerate().map(|(r, s)| (s, r)));
    let ring = csr(
        source.vertex_count(),
        source.faces.iter().flat_map(|f| (0..3).flat_map(move |k| [(f[k], f[(k + 1) % 3]), (f[k], f[(k + 2) % 3])])),
    );
    let rows_to = csr(target.vertex_count(), tgt.iter().copied().enumerate().map(|(r, t)| (t, r)));
    let sources: Vec<usize> = (0..target.vertex_count()).filter(|&t| !rows_to.of(t).is_empty()).collect();
    let scale = target.area().sqrt();
    let mut flags = vec![false; src.len()];
    let mut distances = Vec::new();
    geo.visit_fields(&sources, progress, &mut |i, field| {
        for &r in rows_to.of(sources[i]) {
            let s = src[r];
            distances.clear();
            let others = rows_at.of(s).iter().filter(|&&q| q != r);
            let around = ring.of(s).iter().flat_map(|&n| rows_at.of(n).iter());
            // a vertex listed twice in the ring (both faces of an edge) counts twice: the median barely moves
            distances.extend(others.chain(around).map(|&q| field[tgt[q]] / scale));
            if distances.is_empty() {
                continue;
            }
            let mid = distances.len() / 2;
            let (_, median, _) = distances.select_nth_unstable_by(mid, f64::total_cmp);
            flags[r] = *median > tolerance;
        }
    })?;
    Ok(flags)
}

/// A compressed list of lists: `of(k)` is the values given for key `k`, in the order given.
struct Csr {
    start: Vec<usize>,
    values: Vec<usize>,
}

impl Csr {
    fn of(&self, key: usize) -> &[usize] {
        &self.values[self.start[key]..self.start[key + 1]]
    }
}

/// Groups `(key, value)` entries (keys below `keys`) by key, keeping their order within a key.
fn csr(keys: usize, entries: impl Iterator<Item = (usize, usize)> + Clone) -> Csr {
    let mut start = vec![0usize; keys + 1];
    for (k, _) in entries.clone() {
        start[k + 1] += 1;
    }
    for k in 0..keys {
        start[k + 1] += start[k];
    }
    let mut fill = start.clone();
    let mut values = vec![0; start[keys]];
    for (k, v) in entries {
        values[fill[k]] = v;
        fill[k] += 1;
    }
    Csr { start, values }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::{HeatGeodesics, HeatOptions};
    use crate::mesh::generate::icosphere;

    #[test]
    fn rows_that_jump_away_from_their_neighbours_are_flagged() {
        let mesh = icosphere(3);
        let n = mesh.vertex_count();
        let geo = HeatGeodesics::new(&mesh, &HeatOptions::default()).unwrap();
        // the antipode of every vertex (farthest point), to make rows jump
        let far = |v: usize| {
            let p = mesh.positions[v];
            (0..n).min_by(|&a, &b| p.dot(mesh.positions[a]).total_cmp(&p.dot(mesh.positions[b]))).unwrap()
        };
        let mut src: Vec<usize> = (0..n).collect();
        let mut tgt: Vec<usize> = (0..n).collect();
        // two rows jump to the antipode; vertex 7 gets a second, consistent row and vertex 9 a second, far one
        tgt[3] = far(3);
        tgt[40] = far(40);
        src.extend([7, 9]);
        tgt.extend([7, far(9)]);
        let truth = GroundTruth::Pairs { src, tgt };
        let flags = inconsistent_rows(&mesh, &mesh, &geo, &truth, TRUTH_INCONSISTENCY, &Progress::none()).unwrap();
        let flagged: Vec<usize> = (0..flags.len()).filter(|&r| flags[r]).collect();
        assert_eq!(flagged, vec![3, 40, n + 1]);
        // the identity: nothing flagged, nothing solved
        let flags = inconsistent_rows(&mesh, &mesh, &geo, &GroundTruth::Identity, TRUTH_INCONSISTENCY, &Progress::none()).unwrap();
        assert!(flags.iter().all(|&f| !f));
    }
}
