//! The squared Euclidean distance between two spectral embedding rows (`k` coordinates each, `k` up to a
//! few hundred), the inner loop of the refinement's nearest-row searches ([`super::kd_tree`] and the
//! descent of [`mod@super::zoomout`]).
//!
//! The sum runs in [`LANES`] independent partial sums: lane `l` adds coordinates `l, l + 8, l + 16, ...`,
//! then the lanes are combined in a fixed tree, `((s0 + s4) + (s2 + s6)) + ((s1 + s5) + (s3 + s7))`, and the
//! coordinates past the last full group of 8 are added one by one. The order of every addition is fixed by
//! the code, not by the compiler or the CPU, so native and wasm builds give the same bits; the compiler is
//! free to map the lanes onto vector registers (SSE2 natively, `simd128` in wasm when enabled), where a
//! single running sum waits for one addition per coordinate. Measured with `perf` on Sumner cat-01 ->
//! cat-05: the descent's share of the processor time went only from 11.1% to 9.8%, because loading the rows
//! from memory, not the arithmetic, is most of its cost.

/// How many partial sums run side by side.
pub const LANES: usize = 8;

/// How many coordinates are summed between two checks of the early exit, after the first check.
const CHECK_EVERY: usize = 4 * LANES;

/// `offset + |a - b|^2` over the first `min(a.len(), b.len())` coordinates, in the fixed order described in
/// the module documentation.
///
/// Stops early, returning a value `> bound`, once the partial result exceeds `bound`: every added term is
/// non-negative and rounding is monotone, so the full result would exceed `bound` too. With
/// `bound = f64::INFINITY` the full result is returned. `offset` (non-negative, for example an anchor term)
/// is added to the combined lanes before every comparison and at the end. The checks come before the first
/// coordinate (`offset` alone), after the first group of [`LANES`] coordinates and then after every
/// `CHECK_EVERY` (32): the leading coordinates are where the refinement's searches put the anchor
/// positions, whose terms are the largest, so a far row is usually rejected there. Where the checks come
/// changes no returned value that is `<= bound`.
#[inline]
pub fn squared_distance(a: &[f64], b: &[f64], offset: f64, bound: f64) -> f64 {
    if offset > bound {
        return offset;
    }
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let full = n / LANES * LANES;
    let mut lanes = [0.0f64; LANES];
    let mut at = 0;
    let mut step = LANES;
    while at < full {
        let end = (at + step).min(full);
        step = CHECK_EVERY;
        for (ca, cb) in a[at..end].chunks_exact(LANES).zip(b[at..end].chunks_exact(LANES)) {
            for l in 0..LANES {
                let d = ca[l] - cb[l];
                lanes[l] += d * d;
            }
        }
        at = end;
        if at < n {
            let partial = offset + combine(&lanes);
            if partial > bound {
                return partial;
            }
        }
    }
    let mut s = combine(&lanes);
    for (x, y) in a[full..].iter().zip(&b[full..]) {
        let d = x - y;
        s += d * d;
    }
    offset + s
}

/// The fixed combination of the lanes.
#[inline]
fn combine(s: &[f64; LANES]) -> f64 {
    ((s[0] + s[4]) + (s[2] + s[6])) + ((s[1] + s[5]) + (s[3] + s[7]))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rows(seed: u64, n: usize) -> (Vec<f64>, Vec<f64>) {
        let mut state = seed;
        let mut next = || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((state >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        };
        ((0..n).map(|_| next()).collect(), (0..n).map(|_| next()).collect())
    }

    #[test]
    fn equals_the_plain_sum_to_rounding_for_every_length() {
        for n in 0..70 {
            let (a, b) = rows(n as u64 + 1, n);
            let plain: f64 = a.iter().zip(&b).map(|(x, y)| (x - y) * (x - y)).sum();
            let lanes = squared_distance(&a, &b, 0.25, f64::INFINITY);
            assert!((lanes - (plain + 0.25)).abs() <= 1e-13 * (1.0 + plain), "n = {n}: {lanes} against {}", plain + 0.25);
        }
    }

    #[test]
    fn an_early_exit_is_above_the_bound_and_never_hides_a_closer_row() {
        for n in [7, 8, 33, 64, 200] {
            let (a, b) = rows(100 + n as u64, n);
            let full = squared_distance(&a, &b, 0.0, f64::INFINITY);
            for bound in [0.0, full * 0.1, full * 0.5, full * 0.99] {
                let d = squared_distance(&a, &b, 0.0, bound);
                assert!(d > bound, "n = {n}, bound {bound}: {d}");
                assert!(d <= full);
            }
            // at or above the full value, no exit: the exact full value comes back
            assert_eq!(squared_distance(&a, &b, 0.0, full).to_bits(), full.to_bits());
            // an offset above the bound is an exit before the first coordinate
            assert!(squared_distance(&a, &b, 2.0, 1.0) > 1.0);
            assert_eq!(squared_distance(&a, &b, 2.0, f64::INFINITY).to_bits(), squared_distance(&a, &b, 2.0, 2.0 + full).to_bits());
        }
    }

    #[test]
    fn only_the_shared_coordinates_count() {
        let (a, b) = rows(9, 20);
        assert_eq!(squared_distance(&a, &b[..12], 0.0, f64::INFINITY).to_bits(), squared_distance(&a[..12], &b[..12], 0.0, f64::INFINITY).to_bits());
    }
}
