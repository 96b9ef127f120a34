//! Untangling of inverted spherical triangles by local Tutte re-embedding.
//!
//! For every connected cluster (sharing a vertex) of inverted faces, a patch of faces is grown around it
//! ring by ring. After each growth the patch is closed into a topological disk (holes are filled: every
//! component of the complement except the largest joins the patch), and its boundary loop is tested in the
//! gnomonic chart centred on the (normalised) mean of the boundary vertices. The gnomonic projection
//! `p -> p / (p . n)` maps great circles to straight lines and preserves the sign of `a.(b x c)` for
//! points of the open hemisphere around `n`, so a spherical triangle is positively oriented exactly when
//! its chart image is. The interior vertices are placed by a Tutte (convex-combination) embedding with
//! positive weights, which is bijective when the boundary polygon is convex (Tutte 1963, Floater 2003);
//! they are mapped back to the sphere and the patch is kept if every face is positively oriented with
//! `a.(b x c) > 1e-24` (the boundary is usually not convex, so this check decides). Otherwise the patch
//! grows at the reflex vertices of its boundary (where a convex-combination embedding folds) and is tried
//! again; if no growth within the ring budget succeeds, the attempt that removed the most inverted faces
//! is kept and the next round starts from the clusters left.
//!
//! Weights: mean-value weights of the *original* mesh's angles, symmetrised
//! `w_ij = (tan(a/2) + tan(b/2)) / |e_ij|` summed over both endpoints' views (always positive), so the
//! re-embedded patch stays close to conformal (close to what the curvature flow produced).
//!
//! # References
//! - W. T. Tutte, "How to draw a graph", Proc. London Math. Soc. 13, 1963.
//! - M. S. Floater, "Mean value coordinates", CAGD 20(1), 2003; "One-to-one piecewise linear mappings
//!   over triangulations", Math. Comp. 72, 2003.

use super::authalic::orient;
use crate::error::{NumericalError, Result};
use crate::math::{Real, Vec3};
use crate::operators::SparseCholesky;
use std::collections::HashMap;

const STAGE: &str = "sphere untangling";

/// A re-embedded patch is accepted only if every face has `a.(b x c)` (about twice its spherical area,
/// steradians) above this: the curvature flow's most compressed faces are ~1e-21 sr, while Tutte
/// embeddings of compressed tubes can reach 1e-31 sr, where vertex coordinates (spacing 1e-16) no longer
/// resolve the triangle and the authalic gradient is round-off.
const MIN_ORIENT: Real = 1e-24;

/// What [`untangle`] did.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct UntangleReport {
    /// Inverted faces before.
    pub inverted_initial: usize,
    /// Patches re-embedded.
    pub patches: usize,
    /// Largest re-embedded patch (faces).
    pub largest_patch: usize,
    /// Inverted faces after.
    pub inverted_final: usize,
}

/// Mesh adjacency used by the untangler.
struct Adjacency {
    /// Faces around every vertex.
    vertex_faces: Vec<Vec<usize>>,
    /// `neighbour[3 t + a]`: the face across the edge `(f[a], f[a+1])` of face t (usize::MAX if none).
    neighbour: Vec<usize>,
}

impl Adjacency {
    fn new(n: usize, faces: &[[usize; 3]]) -> Self {
        let mut vertex_faces = vec![Vec::new(); n];
        let mut directed: HashMap<(usize, usize), usize> = HashMap::with_capacity(faces.len() * 3);
        for (t, f) in faces.iter().enumerate() {
            for a in 0..3 {
                vertex_faces[f[a]].push(t);
                directed.insert((f[a], f[(a + 1) % 3]), t);
            }
        }
        let mut neighbour = vec![usize::MAX; faces.len() * 3];
        for (t, f) in faces.iter().enumerate() {
            for a in 0..3 {
                if let Some(&u) = directed.get(&(f[(a + 1) % 3], f[a])) {
                    neighbour[3 * t + a] = u;
                }
            }
        }
        Self { vertex_faces, neighbour }
    }
}

/// Symmetrised mean-value edge weights of the original mesh (#F x 3: weight of edge (f[a], f[a+1]) as
/// seen from face t; an interior edge's weight is the sum of its two faces' entries).
pub(crate) fn mean_value_weights(original: &[Vec3], faces: &[[usize; 3]]) -> Vec<[Real; 3]> {
    faces
        .iter()
        .map(|f| {
            let p = [original[f[0]], original[f[1]], original[f[2]]];
            let mut w = [0.0; 3];
            // Half-angle tangents at each corner.
            let mut half_tan = [0.0; 3];
            for c in 0..3 {
                let u = p[(c + 1) % 3] - p[c];
                let v = p[(c + 2) % 3] - p[c];
                let s = u.cross(v).length();
                let d = u.dot(v);
                let nu = u.length() * v.length();
                // tan(theta/2) = sin / (1 + cos) = s / (nu + d)
                half_tan[c] = if nu + d > 0.0 { s / (nu + d) } else { 1e6 };
            }
            for a in 0..3 {
                let (i, j) = (a, (a + 1) % 3);
                let len = (p[j] - p[i]).length().max(1e-300);
                // Vertex i sees edge ij with corner angle at i; vertex j with corner angle at j.
                w[a] = (half_tan[i] + half_tan[j]) / len;
            }
            w
        })
        .collect()
}

/// Re-embeds patches around inverted faces of `positions` (#V unit vectors, modified in place) until no
/// face (#F, counter-clockwise) has `a.(b x c) <= 0`. `original` (#V, the input mesh positions) supplies
/// the embedding weights. Each cluster grows at most `max_rings` rings.
///
/// # Errors
/// [`NumericalError::InvertedRemain`] when inverted faces remain after all rounds (no patch grown within
/// `max_rings` embedded without inversions, or round-off defeated the embedding), with the counts;
/// [`NumericalError::NotPositiveDefinite`] if a patch system cannot be factored.
pub fn untangle(
    positions: &mut [Vec3],
    faces: &[[usize; 3]],
    original: &[Vec3],
    max_rings: usize,
) -> Result<UntangleReport> {
    let inverted = |x: &[Vec3], f: &[usize; 3]| !(orient(x[f[0]], x[f[1]], x[f[2]]) > 0.0);
    let bad: Vec<usize> = (0..faces.len()).filter(|&t| inverted(positions, &faces[t])).collect();
    let mut report = UntangleReport { inverted_initial: bad.len(), ..Default::default() };
    if bad.is_empty() {
        return Ok(report);
    }
    let n = positions.len();
    let adj = Adjacency::new(n, faces);
    let weights = mean_value_weights(original, faces);
    let mut in_patch = vec![false; faces.len()];
    let mut vmark = vec![0u32; n];
    let mut stamp = 0u32;
    let rounds = 30;
    let mut left = bad.len();
    let mut rounds_run = 0;
    for _round in 0..rounds {
        rounds_run += 1;
        let bad: Vec<usize> = (0..faces.len()).filter(|&t| inverted(positions, &faces[t])).collect();
        left = bad.len();
        if bad.is_empty() {
            break;
        }
        // Clusters of bad faces sharing a vertex.
        let mut seen = vec![false; faces.len()];
        let is_bad: Vec<bool> = {
            let mut b = vec![false; faces.len()];
            bad.iter().for_each(|&t| b[t] = true);
            b
        };
        let mut clusters: Vec<Vec<usize>> = Vec::new();
        for &t0 in &bad {
            if seen[t0] {
                continue;
            }
            seen[t0] = true;
            let mut cl = vec![t0];
            let mut k = 0;
            while k < cl.len() {
                let t = cl[k];
                k += 1;
                for &v in &faces[t] {
                    for &u in &adj.vertex_faces[v] {
                        if is_bad[u] && !seen[u] {
                            seen[u] = true;
                            cl.push(u);
                        }
                    }
                }
            }
            clusters.push(cl);
        }
        let mut progress = false;
        for cl in clusters {
            // Skip clusters already repaired by an earlier (overlapping) patch of this round.
            if cl.iter().all(|&t| !inverted(positions, &faces[t])) {
                continue;
            }
            if let Some(size) =
                repair_cluster(positions, faces, &adj, &weights, &cl, max_rings, &mut in_patch, &mut vmark, &mut stamp)?
            {
                report.patches += 1;
                report.largest_patch = report.largest_patch.max(size);
                progress = true;
            }
        }
        if !progress {
            break;
        }
    }
    if left > 0 {
        left = faces.iter().filter(|f| inverted(positions, f)).count();
    }
    report.inverted_final = left;
    if left > 0 {
        return Err(NumericalError::InvertedRemain {
            stage: STAGE,
            inverted: left,
            faces: faces.len(),
            detail: format!(
                "{} inverted before; {} patches re-embedded in {rounds_run} rounds of up to {max_rings} rings, the \
                 largest {} faces",
                report.inverted_initial, report.patches, report.largest_patch
            ),
        }
        .into());
    }
    Ok(report)
}

/// A candidate re-embedding of a patch: the drop in its inverted-face count, the new positions of the
/// patch's interior vertices, and the patch's size in faces.
type Reembedding = (isize, Vec<(usize, Vec3)>, usize);

/// Grows a disk around `cluster` until its boundary is strictly convex in the gnomonic chart, re-embeds
/// it, and returns its face count if the result is free of inversions (positions unchanged otherwise).
#[allow(clippy::too_many_arguments)]
fn repair_cluster(
    positions: &mut [Vec3],
    faces: &[[usize; 3]],
    adj: &Adjacency,
    weights: &[[Real; 3]],
    cluster: &[usize],
    max_rings: usize,
    in_patch: &mut [bool],
    vmark: &mut [u32],
    stamp: &mut u32,
) -> Result<Option<usize>> {
    let nf = faces.len();
    let mut patch: Vec<usize> = cluster.to_vec();
    patch.iter().for_each(|&t| in_patch[t] = true);
    let clear = |patch: &[usize], in_patch: &mut [bool]| patch.iter().for_each(|&t| in_patch[t] = false);
    let mut result = None;
    let mut best: Option<Reembedding> = None;
    // Vertices whose faces join the patch at the next growth: all patch vertices (a full ring), or only
    // the reflex boundary vertices of the last chart (growing where the boundary is concave).
    let mut reflex: Vec<usize> = Vec::new();
    for _ring in 0..max_rings {
        let mut verts = Vec::new();
        if reflex.is_empty() {
            *stamp += 1;
            for &t in &patch {
                for &v in &faces[t] {
                    if vmark[v] != *stamp {
                        vmark[v] = *stamp;
                        verts.push(v);
                    }
                }
            }
        } else {
            verts = std::mem::take(&mut reflex);
        }
        for &v in &verts {
            for &u in &adj.vertex_faces[v] {
                if !in_patch[u] {
                    in_patch[u] = true;
                    patch.push(u);
                }
            }
        }
        if patch.len() * 2 > nf {
                       break;
        }
        // Fill holes: complement components other than the largest join the patch.
        fill_holes(faces.len(), adj, in_patch, &mut patch);
        if patch.len() * 2 > nf {
            break;
        }
        // Boundary loop.
        let Some(boundary) = boundary_loop(faces, adj, in_patch, &patch) else { continue };
        // Chart.
        let centre = boundary.iter().map(|&v| positions[v]).sum::<Vec3>().normalize_or_zero();
        if centre == Vec3::ZERO || boundary.iter().any(|&v| !(positions[v].dot(centre) > 0.2)) {
                       continue;
        }
        let (e1, e2) = centre.any_orthonormal_pair();
        // Right-handed chart basis: e1 x e2 = centre.
        let e2 = if e1.cross(e2).dot(centre) > 0.0 { e2 } else { -e2 };
        let chart = |p: Vec3| -> [Real; 2] {
            let q = p / p.dot(centre);
            [q.dot(e1), q.dot(e2)]
        };
        let b2: Vec<[Real; 2]> = boundary.iter().map(|&v| chart(positions[v])).collect();
        // A strictly convex boundary would guarantee a bijective embedding (Tutte, Floater), but k-ring
        // boundaries are almost never convex (they zig-zag): any simple loop is tried, the result is
        // checked, and a failure grows the patch at its reflex vertices (measured: requiring convexity
        // repaired no cluster of Sumner cat-01 within 40 rings).
        // Tutte embedding of the interior.
        *stamp += 1;
        let bstamp = *stamp;
        for &v in &boundary {
            vmark[v] = bstamp;
        }
        let mut local: HashMap<usize, usize> = HashMap::new();
        let mut interior: Vec<usize> = Vec::new();
        for &t in &patch {
            for &v in &faces[t] {
                if vmark[v] != bstamp && !local.contains_key(&v) {
                    local.insert(v, interior.len());
                    interior.push(v);
                }
            }
        }
        if interior.is_empty() {
            continue;
        }
        let bpos: HashMap<usize, [Real; 2]> = boundary.iter().copied().zip(b2.iter().copied()).collect();
        let m = interior.len();
        let mut coo = nalgebra_sparse::CooMatrix::new(m, m);
        let mut diag = vec![0.0; m];
        let mut rhs = vec![0.0; 2 * m];
        for &t in &patch {
            let f = faces[t];
            for a in 0..3 {
                let (i, j) = (f[a], f[(a + 1) % 3]);
                // Each undirected interior edge is seen from its two faces; half of the summed weight
                // from each view gives the symmetric weight (w_t + w_u) / 2 ... times 2 below.
                let w = weights[t][a];
                for (p, q) in [(i, j), (j, i)] {
                    if let Some(&li) = local.get(&p) {
                        diag[li] += w;
                        match local.get(&q) {
                            Some(&lj) => coo.push(li, lj, -w),
                            None => {
                                let b = bpos[&q];
                                rhs[li] += w * b[0];
                                rhs[m + li] += w * b[1];
                            }
                        }
                    }
                }
            }
        }
        for (i, &d) in diag.iter().enumerate() {
            coo.push(i, i, d);
        }
        let csc = nalgebra_sparse::CscMatrix::from(&coo);
        let chol = SparseCholesky::new(&csc)?;
        chol.solve_columns_in_place(&mut rhs, 2);
        let count_bad = |x: &[Vec3]| {
            patch
                .iter()
                .filter(|&&t| {
                    let f = faces[t];
                    !(orient(x[f[0]], x[f[1]], x[f[2]]) > MIN_ORIENT)
                })
                .count()
        };
        let before = count_bad(positions);
        let saved: Vec<Vec3> = interior.iter().map(|&v| positions[v]).collect();
        for (li, &v) in interior.iter().enumerate() {
            let (u, w) = (rhs[li], rhs[m + li]);
            positions[v] = (centre + u * e1 + w * e2).normalize_or(positions[v]);
        }
        let after = count_bad(positions);
        if after > 0 {
            let k = b2.len();
            reflex = (0..k)
                .filter(|&i| {
                    let (a, b, c) = (b2[(i + k - 1) % k], b2[i], b2[(i + 1) % k]);
                    (b[0] - a[0]) * (c[1] - b[1]) - (b[1] - a[1]) * (c[0] - b[0]) <= 0.0
                })
                .map(|i| boundary[i])
                .collect();
        }
        if after == 0 {
            result = Some(patch.len());
            best = None;
            break;
        }
        // Remember the re-embedding that lowers the global count the most (used if no ring succeeds).
        let gain = before as isize - after as isize;
        if gain > 0 && best.as_ref().is_none_or(|b: &Reembedding| gain > b.0) {
            best = Some((gain, interior.iter().map(|&v| (v, positions[v])).collect(), patch.len()));
        }
        for (li, &v) in interior.iter().enumerate() {
            positions[v] = saved[li];
        }
    }
    if let Some((_, moves, size)) = best {
        for (v, p) in moves {
            positions[v] = p;
        }
        result = Some(size);
    }
    clear(&patch, in_patch);
    Ok(result)
}

/// Adds to `patch` every face of the complement components other than the largest.
fn fill_holes(nf: usize, adj: &Adjacency, in_patch: &mut [bool], patch: &mut Vec<usize>) {
    // Complement components that touch the patch, found by flooding from the patch's outer neighbours.
    let mut comp = vec![usize::MAX; 0];
    comp.resize(nf, usize::MAX);
    let mut sizes: Vec<usize> = Vec::new();
    let mut members: Vec<Vec<usize>> = Vec::new();
    let seeds: Vec<usize> = patch
        .iter()
        .flat_map(|&t| (0..3).map(move |a| adj.neighbour[3 * t + a]))
        .filter(|&u| u != usize::MAX && !in_patch[u])
        .collect();
    for s in seeds {
        if comp[s] != usize::MAX {
            continue;
        }
        let id = sizes.len();
        comp[s] = id;
        let mut list = vec![s];
        let mut k = 0;
        while k < list.len() {
            let t = list[k];
            k += 1;
            for a in 0..3 {
                let u = adj.neighbour[3 * t + a];
                if u != usize::MAX && !in_patch[u] && comp[u] == usize::MAX {
                    comp[u] = id;
                    list.push(u);
                }
            }
        }
        sizes.push(list.len());
        members.push(list);
    }
    if members.len() <= 1 {
        return;
    }
    let largest = (0..sizes.len()).max_by_key(|&i| sizes[i]).unwrap_or(0);
    for (i, list) in members.into_iter().enumerate() {
        if i != largest {
            for t in list {
                in_patch[t] = true;
                patch.push(t);
            }
        }
    }
}

/// The patch boundary as one simple counter-clockwise vertex loop (the patch on the left), or `None` when
/// it is not a single simple loop.
fn boundary_loop(faces: &[[usize; 3]], adj: &Adjacency, in_patch: &[bool], patch: &[usize]) -> Option<Vec<usize>> {
    let mut next: HashMap<usize, usize> = HashMap::new();
    let mut count = 0;
    for &t in patch {
        let f = faces[t];
        for a in 0..3 {
            let u = adj.neighbour[3 * t + a];
            if u == usize::MAX || !in_patch[u] {
                count += 1;
                if next.insert(f[a], f[(a + 1) % 3]).is_some() {
                    return None; // pinched vertex
                }
            }
        }
    }
    let start = *next.keys().min()?;
    let mut lp = vec![start];
    let mut v = next[&start];
    while v != start {
        lp.push(v);
        if lp.len() > count {
            return None;
        }
        v = *next.get(&v)?;
    }
    if lp.len() != count || count < 3 {
        return None;
    }
    Some(lp)
}
