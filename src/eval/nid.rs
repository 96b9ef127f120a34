//! Non-isometric deformation (NID) of a pair of shapes, as in the seed paper's Table 1 and Eq. 4.
//!
//! The seed defines, for vertices `x`, `y` of two shapes in correspondence (same topology),
//! `NID(x, y) = | NGE(x, y)_Source_shape - NGE(x, y)_Target_shape |`, where `NGE(x, y)_Shape` is the geodesic
//! distance between the two (corresponding) vertices on that shape divided by `sqrt(area(shape))`; "x and y
//! are all vertices on each shape", and the pair's figure is the average over the vertex pairs. (The extracted
//! text of Eq. 4 lost its delimiters; the subscripts read "Source_shape" and "Target_shape", and an absolute
//! value is the only reading under which an average over all pairs measures deformation, so it is used here.)
//!
//! So, for correspondences `(s_k, t_k)`, `k = 1..K`:
//! `NID = mean_{k != l} | d_S(s_k, s_l) / sqrt(A_S) - d_T(t_k, t_l) / sqrt(A_T) |`, dimensionless; it is 0 for
//! an isometry (up to scale) and is reported x 1e-3 in the seed (category means 18.6 to 63.6 x 1e-3).
//!
//! Cost: one heat-method field per `k` on each shape. With [`NidOptions::max_sources`] the outer index `k` is
//! restricted to a seeded uniform sample (without replacement) and `l` still runs over all correspondences; the
//! result is then an unbiased Monte-Carlo estimate of the all-pairs mean.
//!
//! # References
//! Hashemibakhtiar, Cresson, De Guise, Vazquez, GRAPP 2023, Eq. 4 and Table 1.

use crate::error::{Error, Result};
use crate::mesh::TriMesh;
use crate::progress::Progress;

use super::geodesic::GeodesicSolver;
use super::geodesic_error::GroundTruth;

/// Options of [`nid`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NidOptions {
    /// Largest number of correspondences used as the first vertex `x` of the pairs; `None` uses all (the
    /// seed's definition, one heat solve per vertex on each shape). Default `Some(1000)`: on 5-7k vertex meshes
    /// the sampling error is far below the heat method's ~1% distance error.
    pub max_sources: Option<usize>,
    /// Seed of the sample (splitmix64). Default `0x5EED_0001`.
    pub seed: u64,
}

impl Default for NidOptions {
    fn default() -> Self {
        Self { max_sources: Some(1000), seed: 0x5EED_0001 }
    }
}

/// splitmix64 step.
fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// `count` distinct indices of `0..n`, sorted, chosen uniformly with a seeded partial Fisher-Yates shuffle.
fn sample_indices(n: usize, count: usize, seed: u64) -> Vec<usize> {
    if count >= n {
        return (0..n).collect();
    }
    let mut idx: Vec<usize> = (0..n).collect();
    let mut state = seed;
    for i in 0..count {
        let r = (splitmix64(&mut state) % (n - i) as u64) as usize;
        idx.swap(i, i + r);
    }
    let mut out = idx[..count].to_vec();
    out.sort_unstable();
    out
}

/// Non-isometric deformation of a pair of shapes (see the module docs for the formula).
///
/// - `source`, `source_geo`: the source mesh and its heat-method solver; `target`, `target_geo` likewise;
/// - `truth`: the correspondence (`Identity` for same-topology pairs, `Pairs` from `.vts` files);
/// - `progress`: stages "nid source" / "nid target" fractions.
///
/// Returns the mean over pairs of corresponding vertex pairs (dimensionless, >= 0).
///
/// # Errors
/// [`Error::InvalidOption`] for a solver that does not match its mesh, a zero-area mesh, fewer than two
/// correspondences, `max_sources == Some(0)`, or a bad ground truth; [`Error::Cancelled`].
pub fn nid<G1: GeodesicSolver + ?Sized, G2: GeodesicSolver + ?Sized>(
    source: &TriMesh,
    source_geo: &G1,
    target: &TriMesh,
    target_geo: &G2,
    truth: &GroundTruth,
    opts: &NidOptions,
    progress: &Progress,
) -> Result<f64> {
    for (mesh, count, name) in [(source, source_geo.vertex_count(), "source"), (target, target_geo.vertex_count(), "target")] {
        if mesh.vertex_count() != count {
            return Err(Error::InvalidOption {
                name: "geodesics",
                message: format!("{name} solver built for {count} vertices, mesh has {}", mesh.vertex_count()),
            });
        }
    }
    let (src, tgt) = truth.resolve(source.vertex_count(), target.vertex_count())?;
    let k_total = src.len();
    if k_total < 2 {
        return Err(Error::InvalidOption { name: "ground truth", message: "NID needs at least two correspondences".into() });
    }
    if opts.max_sources == Some(0) {
        return Err(Error::InvalidOption { name: "max_sources", message: "must be >= 1".into() });
    }
    let (area_s, area_t) = (source.area(), target.area());
    if !(area_s > 0.0 && area_t > 0.0 && area_s.is_finite() && area_t.is_finite()) {
        return Err(Error::InvalidOption { name: "meshes", message: format!("areas {area_s} and {area_t}") });
    }
    let (ns, nt) = (1.0 / area_s.sqrt(), 1.0 / area_t.sqrt());
    let chosen = sample_indices(k_total, opts.max_sources.unwrap_or(k_total), opts.seed);

    // Process the chosen correspondences in chunks so that only chunk x K gathered values are kept.
    const CHUNK: usize = 256;
    let mut sum = 0.0;
    let mut pairs = 0usize;
    let mut gathered = Vec::new();
    for (c, chunk) in chosen.chunks(CHUNK).enumerate() {
        let frac = (c * CHUNK) as f64 / chosen.len() as f64;
        progress.report("nid", frac)?;
        let s_sources: Vec<usize> = chunk.iter().map(|&k| src[k]).collect();
        let t_sources: Vec<usize> = chunk.iter().map(|&k| tgt[k]).collect();
        gathered.clear();
        gathered.resize(chunk.len() * k_total, 0.0);
        source_geo.visit_fields(&s_sources, &Progress::none(), &mut |i, field| {
            let row = &mut gathered[i * k_total..(i + 1) * k_total];
            for (l, &v) in src.iter().enumerate() {
                row[l] = field[v] * ns;
            }
        })?;
        target_geo.visit_fields(&t_sources, &Progress::none(), &mut |i, field| {
            let row = &gathered[i * k_total..(i + 1) * k_total];
            let k = chunk[i];
            for (l, &v) in tgt.iter().enumerate() {
                if l != k {
                    sum += (row[l] - field[v] * nt).abs();
                    pairs += 1;
                }
            }
        })?;
    }
    progress.report("nid", 1.0)?;
    Ok(sum / pairs.max(1) as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sample_is_distinct_sorted_and_seeded() {
        let a = sample_indices(100, 10, 7);
        let b = sample_indices(100, 10, 7);
        assert_eq!(a, b);
        assert_eq!(a.len(), 10);
        assert!(a.windows(2).all(|w| w[0] < w[1]));
        assert_eq!(sample_indices(5, 10, 1), vec![0, 1, 2, 3, 4]);
    }
}
