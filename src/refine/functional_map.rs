//! The functional map of one refinement round (step 1 of [`mod@super::zoomout`]),
//! `C = Phi_S[:, :k]^T M_S Pi Phi_T[:, :k]` (row-major `k x k`; `Pi` the 0/1 matrix of a vertex map `T`
//! from source to target vertices), computed afresh or updated from the previous round's.
//!
//! Row `i` of the gathered matrix `Pi Phi_T` is `Phi_T[T(i), :]`, so `C` is a sum over the source vertices
//! of `(M_S Phi_S)[i, :k]^T Phi_T[T(i), :k]`. From one round to the next the map changes at some of the
//! vertices only and the basis grows from `q` to `k` eigenfunctions. The next round's `C` is then the
//! previous one's with
//! - its `q x q` block corrected by the changed vertices alone, a product over `m` changed rows instead of
//!   all `n`: `C[:q, :q] += A_m^T (Phi_T[T_new, :q] - Phi_T[T_old, :q])_m` with `A = M_S Phi_S`;
//! - its new columns `q .. k` and the new rows' first `q` columns computed in full.
//!
//! That is `2 m q^2 + 2 n (k^2 - q^2)` flops in place of `2 n k^2`. The update gives the fresh product's
//! value to rounding (the sums run in another order; within `1e-13` of the largest entry after several
//! updates in the test below). To keep that from adding up, every pass of the refinement, whose first
//! round has a smaller basis than the previous round's last, starts afresh, and so does a round where
//! more than [`UPDATE_AT_MOST`] of the vertices changed. On all 144 Sumner pairs and 15 TOSCA pairs the
//! refined maps came out the same as with the fresh product every round (docs/registration.md section 38).

use super::zoomout::SpectralBasis;
use crate::operators::dense::dense_product;
use faer::{Accum, MatMut, MatRef};

/// Largest fraction of changed vertices for which a round updates the previous functional map; past it the
/// product is computed afresh. 0.5, chosen and not tuned: past it the changed rows' product costs over half
/// the full one, and a fresh product also clears the updates' rounding.
pub const UPDATE_AT_MOST: f64 = 0.5;

/// The functional map of a round and what it was computed for.
#[derive(Debug, Clone)]
pub struct RoundFunctionalMap {
    /// The vertex map (for each source vertex a target vertex) of the round.
    map: Vec<usize>,
    /// Basis size.
    k: usize,
    /// Row-major `k x k`.
    c: Vec<f64>,
}

impl RoundFunctionalMap {
    /// The functional map of `map` at basis size `k` (at most both bases' sizes): updated from `previous`
    /// (the last round's, for the same two bases) when its basis is not larger than `k` and at most
    /// [`UPDATE_AT_MOST`] of the vertices changed, computed afresh otherwise.
    ///
    /// # Panics
    /// If `map.len() != source.n`, a target index is out of range or `k` exceeds a basis (checked by the
    /// refinement before).
    pub fn next(previous: Option<Self>, source: &SpectralBasis, target: &SpectralBasis, map: &[usize], k: usize) -> Self {
        assert_eq!(map.len(), source.n, "one target vertex per source vertex");
        assert!(k <= source.k && k <= target.k, "basis size {k} beyond a basis");
        match previous {
            Some(p) if p.k <= k && p.map.len() == map.len() => {
                let changed: Vec<usize> = (0..map.len()).filter(|&i| map[i] != p.map[i]).collect();
                if changed.len() as f64 <= UPDATE_AT_MOST * map.len() as f64 {
                    return Self::updated(p, &changed, source, target, map, k);
                }
                Self::fresh(source, target, map, k)
            }
            _ => Self::fresh(source, target, map, k),
        }
    }

    /// The matrix, row-major `k x k`.
    pub fn matrix(&self) -> &[f64] {
        &self.c
    }

    /// The full product (a dense product, faer, sequential so that the result does not depend on the thread
    /// count).
    pub fn fresh(source: &SpectralBasis, target: &SpectralBasis, map: &[usize], k: usize) -> Self {
        let gathered = gather(target, map, k);
        let a = mass_rows(source, k);
        let g = MatRef::from_row_major_slice(&gathered, map.len(), k);
        let mut c = vec![0.0; k * k];
        dense_product(MatMut::from_row_major_slice_mut(&mut c, k, k), Accum::Replace, a.transpose(), g, 1.0);
        Self { map: map.to_vec(), k, c }
    }

    /// `previous` (basis `q <= k`) corrected for the `changed` source vertices and grown to `k`.
    fn updated(previous: Self, changed: &[usize], source: &SpectralBasis, target: &SpectralBasis, map: &[usize], k: usize) -> Self {
        let q = previous.k;
        let mut c = vec![0.0; k * k];
        for r in 0..q {
            c[r * k..r * k + q].copy_from_slice(&previous.c[r * q..(r + 1) * q]);
        }
        if !changed.is_empty() {
            let m = changed.len();
            let (mut a_m, mut d_m) = (Vec::with_capacity(m * q), Vec::with_capacity(m * q));
            for &i in changed {
                a_m.extend_from_slice(&source.mass_rows[i * source.k..i * source.k + q]);
                let (new, old) = (target.row(map[i], q), target.row(previous.map[i], q));
                d_m.extend(new.iter().zip(old).map(|(x, y)| x - y));
            }
            let a_m = MatRef::from_row_major_slice(&a_m, m, q);
            let d_m = MatRef::from_row_major_slice(&d_m, m, q);
            let cm = MatMut::from_row_major_slice_mut(&mut c, k, k);
            dense_product(cm.submatrix_mut(0, 0, q, q), Accum::Add, a_m.transpose(), d_m, 1.0);
        }
        if k > q {
            let gathered = gather(target, map, k);
            let g = MatRef::from_row_major_slice(&gathered, map.len(), k);
            let a = mass_rows(source, k);
            let new_cols = MatMut::from_row_major_slice_mut(&mut c, k, k).submatrix_mut(0, q, k, k - q);
            dense_product(new_cols, Accum::Replace, a.transpose(), g.subcols(q, k - q), 1.0);
            let new_rows = MatMut::from_row_major_slice_mut(&mut c, k, k).submatrix_mut(q, 0, k - q, q);
            dense_product(new_rows, Accum::Replace, a.subcols(q, k - q).transpose(), g.subcols(0, q), 1.0);
        }
        let mut kept = previous.map;
        kept.copy_from_slice(map);
        Self { map: kept, k, c }
    }
}

/// `M_S Phi_S[:, :k]`, `n_S x k`.
fn mass_rows(source: &SpectralBasis, k: usize) -> MatRef<'_, f64> {
    MatRef::from_row_major_slice(&source.mass_rows, source.n, source.k).subcols(0, k)
}

/// `Pi Phi_T[:, :k]`, row-major `map.len() x k`.
fn gather(target: &SpectralBasis, map: &[usize], k: usize) -> Vec<f64> {
    let mut gathered = Vec::with_capacity(map.len() * k);
    for &j in map {
        gathered.extend_from_slice(target.row(j, k));
    }
    gathered
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A basis of `n` vertices and `k` functions with pseudo-random entries (`mass_rows` another set), and
    /// ring neighbours.
    fn basis(seed: u64, n: usize, k: usize) -> SpectralBasis {
        let mut state = seed;
        let mut next = move || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((state >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        };
        let rows: Vec<f64> = (0..n * k).map(|_| next()).collect();
        let mass_rows: Vec<f64> = (0..n * k).map(|_| next() / n as f64).collect();
        let neighbours = (0..n).map(|v| vec![(v + n - 1) % n, (v + 1) % n]).collect();
        SpectralBasis { n, k, rows, mass_rows, neighbours }
    }

    fn largest_difference(a: &[f64], b: &[f64]) -> f64 {
        a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
    }

    #[test]
    fn updated_rounds_equal_the_fresh_product_to_rounding() {
        let (n_s, n_t, big_k) = (300, 250, 48);
        let (source, target) = (basis(1, n_s, big_k), basis(2, n_t, big_k));
        let mut map: Vec<usize> = (0..n_s).map(|i| (i * 7) % n_t).collect();
        let mut kept = None;
        let mut updates = 0;
        // a pass 8, 16, ... 48, then a second pass from 8 (afresh), with 2-33% of the vertices moved per round
        for (round, &k) in [8, 16, 24, 32, 40, 48, 8, 16, 24, 48, 48].iter().enumerate() {
            let step = 3 + round * 5;
            for i in (round % 4..n_s).step_by(step) {
                map[i] = (map[i] * 13 + round + 1) % n_t;
            }
            let before = kept.as_ref().map(|p: &RoundFunctionalMap| (p.k, p.map.clone()));
            let next = RoundFunctionalMap::next(kept.take(), &source, &target, &map, k);
            let fresh = RoundFunctionalMap::fresh(&source, &target, &map, k);
            let scale = fresh.c.iter().fold(0.0f64, |s, x| s.max(x.abs()));
            assert_eq!((next.k, next.c.len(), &next.map), (k, k * k, &map));
            let difference = largest_difference(&next.c, &fresh.c);
            assert!(difference <= 1e-13 * scale, "round {round}, k = {k}: {difference} against the largest entry {scale}");
            if let Some((q, old)) = before {
                let changed = old.iter().zip(&map).filter(|(a, b)| a != b).count();
                if q <= k && changed <= n_s / 2 {
                    // an update: not bit for bit the fresh product in general, but what the update rule gives
                    updates += 1;
                    assert!(changed > 0);
                } else {
                    assert_eq!(next.c, fresh.c, "round {round}: afresh when the basis shrank or most vertices moved");
                }
            }
            kept = Some(next);
        }
        assert!(updates >= 6, "{updates} updates: the test must exercise the update");
    }

    #[test]
    fn most_vertices_changed_means_afresh() {
        let (source, target) = (basis(3, 100, 20), basis(4, 90, 20));
        let map: Vec<usize> = (0..100).map(|i| i % 90).collect();
        let first = RoundFunctionalMap::fresh(&source, &target, &map, 10);
        let moved: Vec<usize> = map.iter().map(|&j| (j + 1) % 90).collect();
        let next = RoundFunctionalMap::next(Some(first), &source, &target, &moved, 20);
        assert_eq!(next.c, RoundFunctionalMap::fresh(&source, &target, &moved, 20).c);
    }
}
