//! Wigner small-d functions `d^l_{mn}(beta)` by the three-term recurrence in `l`.
//!
//! Convention: `d^l_{mn}(beta) = <l m| exp(-i beta J_y) |l n>` (the usual quantum-mechanics convention,
//! Condon-Shortley phase, e.g. `d^1_{10}(beta) = -sin(beta) / sqrt 2`), so that for the rotation
//! `R = Rz(alpha) Ry(beta) Rz(gamma)` (active, right-handed, ZYZ) and `(Lambda_R f)(x) = f(R^{-1} x)`,
//! `Lambda_R Y_ln = sum_m D^l_{mn}(R) Y_lm` with `D^l_{mn} = e^{-i m alpha} d^l_{mn}(beta) e^{-i n gamma}`.
//!
//! For fixed `(m, n)` the recurrence starts at `l0 = max(|m|, |n|)` from the closed form
//! `d^{l0}_{l0, n} = sqrt(C(2 l0, l0 + n)) (-1)^{l0 - n} cos(beta/2)^{l0 + n} sin(beta/2)^{l0 - n}` (and its
//! symmetric variants), evaluated in logarithms, then
//! `l sqrt(((l+1)^2 - m^2)((l+1)^2 - n^2)) d^{l+1} = (2l+1)(l(l+1) cos beta - m n) d^l
//!  - (l+1) sqrt((l^2 - m^2)(l^2 - n^2)) d^{l-1}`,
//! as in SOFT (Kostelec & Rockmore 2008). It is stable for the bandwidths used here (tests check
//! orthogonality of the `d^l` matrices to 1e-12 at l = 127).
//!
//! # References
//! P. J. Kostelec, D. N. Rockmore, "FFTs on the rotation group", J. Fourier Anal. Appl. 14 (2008).

/// Precomputed tables for the recurrence up to (excluding) degree `bandwidth`.
#[derive(Clone, Debug)]
pub(crate) struct WignerRecurrence {
    bandwidth: usize,
    log_fact: Vec<f64>,
    /// `sq[l * (bandwidth + 1) + |m|] = sqrt(l^2 - m^2)` for `|m| <= l <= bandwidth`.
    sq: Vec<f64>,
}

/// Per-beta quantities shared by all `(m, n)`.
#[derive(Clone, Debug)]
pub(crate) struct Betas {
    pub cos: Vec<f64>,
    ln_cos_half: Vec<f64>,
    ln_sin_half: Vec<f64>,
}

impl Betas {
    pub fn new(betas: &[f64]) -> Self {
        Betas {
            cos: betas.iter().map(|b| b.cos()).collect(),
            ln_cos_half: betas.iter().map(|b| (0.5 * b).cos().abs().ln()).collect(),
            ln_sin_half: betas.iter().map(|b| (0.5 * b).sin().abs().ln()).collect(),
        }
    }
    pub fn len(&self) -> usize {
        self.cos.len()
    }
}

impl WignerRecurrence {
    pub fn new(bandwidth: usize) -> Self {
        let nf = 2 * bandwidth + 2;
        let mut log_fact = vec![0.0; nf];
        for i in 1..nf {
            log_fact[i] = log_fact[i - 1] + (i as f64).ln();
        }
        let w = bandwidth + 1;
        let mut sq = vec![0.0; w * w];
        for l in 0..=bandwidth {
            for m in 0..=l {
                sq[l * w + m] = (((l * l) - (m * m)) as f64).sqrt();
            }
        }
        WignerRecurrence { bandwidth, log_fact, sq }
    }

    /// Seed parameters `(log of sqrt binomial, sign, power of cos(beta/2), power of sin(beta/2))` of
    /// `d^{l0}_{mn}` for `l0 = max(|m|, |n|)`.
    #[inline]
    pub(crate) fn seed_params(&self, m: i64, n: i64) -> (f64, f64, i64, i64) {
        let l = m.abs().max(n.abs());
        let (k, a, b, negative) = if m == l {
            (n, l + n, l - n, (l - n) % 2 != 0)
        } else if m == -l {
            (n, l - n, l + n, false)
        } else if n == l {
            (m, l + m, l - m, false)
        } else {
            (m, l - m, l + m, (l + m) % 2 != 0)
        };
        let lb = 0.5 * (self.log_fact[(2 * l) as usize]
            - self.log_fact[(l + k) as usize]
            - self.log_fact[(l - k) as usize]);
        (lb, if negative { -1.0 } else { 1.0 }, a, b)
    }

    #[inline]
    pub(crate) fn seed_value((lb, sign, a, b): (f64, f64, i64, i64), ln_c: f64, ln_s: f64) -> f64 {
        let ta = if a == 0 { 0.0 } else { a as f64 * ln_c };
        let tb = if b == 0 { 0.0 } else { b as f64 * ln_s };
        sign * (lb + ta + tb).exp()
    }

    /// Transition coefficients `(a1, a0, b)` of `d^{l+1} = (a1 cos beta - a0) d^l - b d^{l-1}` for `(m, n)`.
    #[inline]
    pub(crate) fn transition(&self, l: usize, m: i64, n: i64) -> (f64, f64, f64) {
        if l == 0 {
            return (1.0, 0.0, 0.0);
        }
        let (am, an) = (m.unsigned_abs() as usize, n.unsigned_abs() as usize);
        let w = self.bandwidth + 1;
        let lf = l as f64;
        let q = self.sq[(l + 1) * w + am] * self.sq[(l + 1) * w + an];
        let inv = 1.0 / (lf * q);
        let a1 = (2.0 * lf + 1.0) * lf * (lf + 1.0) * inv;
        let a0 = (2.0 * lf + 1.0) * (m * n) as f64 * inv;
        let b = (lf + 1.0) * self.sq[l * w + am] * self.sq[l * w + an] * inv;
        (a1, a0, b)
    }

    /// `d^{l0}_{mn}(beta_j)` for `l0 = max(|m|, |n|)` into `out`.
    fn seed(&self, m: i64, n: i64, betas: &Betas, out: &mut [f64]) {
        let p = self.seed_params(m, n);
        for ((o, &lc), &ls) in out.iter_mut().zip(&betas.ln_cos_half).zip(&betas.ln_sin_half) {
            *o = Self::seed_value(p, lc, ls);
        }
    }

    /// Runs the recurrence for fixed `(m, n)` over `l = max(|m|,|n|) .. bandwidth-1`, calling
    /// `visit(l, d)` with `d[j] = d^l_{mn}(beta_j)`. `work` must hold `2 * betas.len()` values.
    pub fn run(&self, m: i64, n: i64, betas: &Betas, work: &mut [f64], mut visit: impl FnMut(usize, &[f64])) {
        let nb = betas.len();
        let l0 = m.unsigned_abs().max(n.unsigned_abs()) as usize;
        if l0 >= self.bandwidth {
            return;
        }
        let (mut cur, mut prev) = work[..2 * nb].split_at_mut(nb);
        self.seed(m, n, betas, cur);
        prev.iter_mut().for_each(|p| *p = 0.0);
        visit(l0, cur);
        let (am, an) = (m.unsigned_abs() as usize, n.unsigned_abs() as usize);
        let w = self.bandwidth + 1;
        let mn = (m * n) as f64;
        for l in l0..self.bandwidth - 1 {
            let (a, c, bcoef) = if l == 0 {
                (1.0, 0.0, 0.0)
            } else {
                let lf = l as f64;
                let q = self.sq[(l + 1) * w + am] * self.sq[(l + 1) * w + an];
                let a = (2.0 * lf + 1.0) * (lf + 1.0) / q;
                let c = mn / (lf * (lf + 1.0));
                let bcoef = (lf + 1.0) * self.sq[l * w + am] * self.sq[l * w + an] / (lf * q);
                (a, c, bcoef)
            };
            // prev <- next = a (cos - c) cur - b prev; then swap roles.
            for ((p, &d), &x) in prev.iter_mut().zip(cur.iter()).zip(&betas.cos) {
                *p = a * (x - c) * d - bcoef * *p;
            }
            std::mem::swap(&mut cur, &mut prev);
            visit(l + 1, cur);
        }
    }
}

/// The Wigner small-d matrix `d^l(beta)`, `(2l+1) x (2l+1)` row-major, entry `(m + l) * (2l + 1) + (n + l)`
/// holding `d^l_{mn}(beta)` (`beta` in radians; see the module docs for the convention).
pub fn wigner_d_matrix(l: usize, beta: f64) -> Vec<f64> {
    let rec = WignerRecurrence::new(l + 1);
    let betas = Betas::new(&[beta]);
    let size = 2 * l + 1;
    let mut out = vec![0.0; size * size];
    let mut work = [0.0; 2];
    let li = l as i64;
    for m in -li..=li {
        for n in -li..=li {
            rec.run(m, n, &betas, &mut work, |ll, d| {
                if ll == l {
                    out[(m + li) as usize * size + (n + li) as usize] = d[0];
                }
            });
        }
    }
    out
}

/// One Wigner small-d value `d^l_{mn}(beta)`; 0 when `|m| > l` or `|n| > l`.
pub fn wigner_d(l: usize, m: i64, n: i64, beta: f64) -> f64 {
    if m.unsigned_abs() as usize > l || n.unsigned_abs() as usize > l {
        return 0.0;
    }
    let rec = WignerRecurrence::new(l + 1);
    let betas = Betas::new(&[beta]);
    let mut work = [0.0; 2];
    let mut value = 0.0;
    rec.run(m, n, &betas, &mut work, |ll, d| {
        if ll == l {
            value = d[0];
        }
    });
    value
}
