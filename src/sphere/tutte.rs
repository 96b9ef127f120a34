//! Global Tutte embedding of a closed genus-zero mesh on the sphere: the fallback initial map of
//! [`super::sphere_map`] when the curvature flow does not converge (it drifts along the Moebius group on
//! strongly graded meshes and degenerates on STL-style cylinders whose vertices all lie on the rims).
//!
//! One *pole* vertex `v` is removed (the vertex whose one-ring has the largest area); the rest is a
//! topological disk bounded by the link of `v`. The link is placed on the unit circle (angles proportional
//! to the original edge lengths, or uniform when one edge would take half the circle) and the interior by a
//! Tutte embedding with the symmetrised mean-value weights of the original mesh (positive, so the planar
//! map is bijective for the 3-connected graph of any closed manifold genus-zero triangulation: Tutte 1963,
//! Floater 2003). The planar map is then lifted to the sphere:
//!
//! - [`Lift::Stereographic`]: scaled so the link circle bounds a polar cap of area fraction equal to the
//!   star of `v`, then inverse stereographic projection (conformal, so the mean-value map stays near
//!   conformal; small triangles keep their orientation, large ones may flip: the caller untangles);
//! - [`Lift::Gnomonic`]: the plane tangent to the south pole is projected to the sphere through the centre
//!   (`p -> normalize(3x, -3y, -1)`): straight lines become great arcs, so every geodesic triangle keeps the
//!   planar orientation and the map is inversion-free (up to round-off), but far from conformal.
//!
//! The pole itself goes to the north pole `(0, 0, 1)`.
//!
//! # References
//! - W. T. Tutte, "How to draw a graph", Proc. London Math. Soc. 13, 1963.
//! - M. S. Floater, "One-to-one piecewise linear mappings over triangulations", Math. Comp. 72, 2003.

use super::untangle::mean_value_weights;
use crate::error::{MeshError, NumericalError, Result};
use crate::math::{triangle_area, Real, Vec3};
use crate::operators::SparseCholesky;
use std::collections::HashMap;

/// Link circle radius in the gnomonic chart: the link lands 71.6 degrees from the south pole.
const GNOMONIC_RADIUS: Real = 3.0;

/// How the planar Tutte embedding is lifted to the sphere (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Lift {
    /// Inverse stereographic projection, scaled to the pole's star area (near conformal).
    Stereographic,
    /// Central (gnomonic) projection of the lower hemisphere (orientation exact).
    Gnomonic,
}

fn bad_link(pole: usize) -> crate::error::Error {
    MeshError::NonManifoldVertex { vertex: pole, fans: 2, count: 1 }.into()
}

/// Places `positions` (#V original positions) with `faces` (#F, counter-clockwise, closed, manifold,
/// genus zero) on the unit sphere by a Tutte embedding of the mesh minus one vertex, lifted by `lift`.
/// Returns #V unit vectors.
///
/// # Errors
/// [`MeshError::NonManifoldVertex`] when the pole's link is not one simple loop (the mesh is not a closed
/// manifold); [`NumericalError::NotPositiveDefinite`] if the Tutte system cannot be factored;
/// [`NumericalError::Diverged`] for non-finite results.
pub fn tutte_sphere(positions: &[Vec3], faces: &[[usize; 3]], lift: Lift) -> Result<Vec<Vec3>> {
    let n = positions.len();
    let mut star_area = vec![0.0; n];
    let mut total = 0.0;
    for f in faces {
        let a = triangle_area(positions[f[0]], positions[f[1]], positions[f[2]]);
        total += a;
        for &i in f {
            star_area[i] += a;
        }
    }
    // Pole: the vertex with the largest one-ring area (measured on the hard meshes of tests/robustness.rs
    // against the smallest star, the smallest degree and the median star: the largest gave the lowest
    // final distortion on all four).
    let pole = (0..n).max_by(|&a, &b| star_area[a].total_cmp(&star_area[b]).then(b.cmp(&a))).unwrap_or(0);
    // Link of the pole as the disk's counter-clockwise boundary: a star face (pole, a, b) has the disk on
    // the left of b -> a.
    let mut next: HashMap<usize, usize> = HashMap::new();
    for f in faces {
        if let Some(k) = f.iter().position(|&i| i == pole) {
            let (a, b) = (f[(k + 1) % 3], f[(k + 2) % 3]);
            if next.insert(b, a).is_some() {
                return Err(bad_link(pole));
            }
        }
    }
    let m = next.len();
    let start = next.keys().copied().min().ok_or(bad_link(pole))?;
    let mut link = vec![start];
    let mut v = next[&start];
    while v != start {
        if link.len() > m {
            return Err(bad_link(pole));
        }
        link.push(v);
        v = *next.get(&v).ok_or(bad_link(pole))?;
    }
    if link.len() != m || m < 3 {
        return Err(bad_link(pole));
    }
    // Boundary angles: proportional to edge length, unless one edge would span 0.4 of the circle or more
    // (then the polygon might not contain the centre, which the lifts need): uniform.
    let lengths: Vec<Real> = (0..m).map(|k| (positions[link[(k + 1) % m]] - positions[link[k]]).length()).collect();
    let perimeter: Real = lengths.iter().sum();
    let proportional = perimeter > 0.0 && lengths.iter().all(|&l| l < 0.4 * perimeter);
    let mut plane = vec![[0.0; 2]; n];
    let mut acc = 0.0;
    for k in 0..m {
        let t = std::f64::consts::TAU * if proportional { acc / perimeter } else { k as Real / m as Real };
        plane[link[k]] = [t.cos(), t.sin()];
        acc += lengths[k];
    }
    // Tutte system over the interior vertices (not the pole, not the link).
    const BOUNDARY: usize = usize::MAX;
    let mut local = vec![BOUNDARY; n];
    let mut interior = Vec::new();
    let mut on_link = vec![false; n];
    link.iter().for_each(|&i| on_link[i] = true);
    for i in 0..n {
        if i != pole && !on_link[i] {
            local[i] = interior.len();
            interior.push(i);
        }
    }
    let ni = interior.len();
    if ni > 0 {
        let weights = mean_value_weights(positions, faces);
        let mut coo = nalgebra_sparse::CooMatrix::new(ni, ni);
        let mut diag = vec![0.0; ni];
        let mut rhs = vec![0.0; 2 * ni];
        for (t, f) in faces.iter().enumerate() {
            if f.contains(&pole) {
                continue;
            }
            for a in 0..3 {
                let (i, j) = (f[a], f[(a + 1) % 3]);
                let w = weights[t][a];
                for (p, q) in [(i, j), (j, i)] {
                    let lp = local[p];
                    if lp == BOUNDARY {
                        continue;
                    }
                    diag[lp] += w;
                    if local[q] != BOUNDARY {
                        coo.push(lp, local[q], -w);
                    } else {
                        rhs[lp] += w * plane[q][0];
                        rhs[ni + lp] += w * plane[q][1];
                    }
                }
            }
        }
        for (i, &d) in diag.iter().enumerate() {
            coo.push(i, i, d);
        }
        let chol = SparseCholesky::new(&nalgebra_sparse::CscMatrix::from(&coo))?;
        chol.solve_columns_in_place(&mut rhs, 2);
        for (li, &i) in interior.iter().enumerate() {
            plane[i] = [rhs[li], rhs[ni + li]];
        }
    }
    let cap = (star_area[pole] / total).clamp(1e-12, 0.5);
    let scale = ((1.0 - cap) / cap).sqrt();
    let mut out = vec![Vec3::Z; n];
    for i in 0..n {
        if i == pole {
            continue;
        }
        let [x, y] = plane[i];
        out[i] = match lift {
            Lift::Stereographic => {
                let (x, y) = (x * scale, y * scale);
                let q = x * x + y * y;
                Vec3::new(2.0 * x, -2.0 * y, q - 1.0) / (q + 1.0)
            }
            Lift::Gnomonic => Vec3::new(GNOMONIC_RADIUS * x, -GNOMONIC_RADIUS * y, -1.0).normalize(),
        };
    }
    if out.iter().any(|p| !p.is_finite()) {
        return Err(NumericalError::Diverged { stage: "Tutte sphere embedding", message: "non-finite positions".into() }
            .into());
    }
    Ok(out)
}
