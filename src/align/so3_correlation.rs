//! Correlation of two functions on the sphere over all rotations (SO(3) FFT in the manner of SOFT).
//!
//! For real functions `f`, `g` with coefficients `f_lm`, `g_ln` (bandwidth `B`) and a rotation
//! `R = Rz(alpha) Ry(beta) Rz(gamma)`:
//!
//! `C(R) = int f(x) g(R^{-1} x) dA = sum_l sum_{m,n} f_lm conj(g_ln) d^l_{mn}(beta) e^{i (m alpha + n gamma)}`,
//!
//! which follows from `Lambda_R Y_ln = sum_m D^l_{mn}(R) Y_lm` with `D^l_{mn} = e^{-i m alpha} d^l_{mn} e^{-i n gamma}`
//! (see [`super::wigner`]) and orthonormality: `C = sum f_lm conj(D^l_{mn} g_ln)`, `d` real. Several channels
//! are summed. `C(R)` is large when `g` rotated by `R` (`x -> g(R^{-1} x)`) looks like `f`.
//!
//! Grid: `alpha_a = 2 pi a / (2B)`, `beta_j = pi (2j + 1) / (4B)`, `gamma_c = 2 pi c / (2B)`, `(2B)^3` values.
//! For each `beta_j` the inner sums `S_j(m, n) = sum_l f_lm conj(g_ln) d^l_{mn}(beta_j)` are formed with the
//! `l`-recurrence (vectorised over a block of 16 betas), then one inverse 2-D FFT over `(m, n)` gives the
//! `(alpha, gamma)` plane. Real inputs give `S(-m,-n) = conj S(m,n)`, which halves the work. Cost
//! `O(B^4)` multiply-adds plus `O(B^3 log B)` FFT; memory: the `(2B)^3` f64 grid plus a `16 (2B)^2` complex block per thread
//! (natively the blocks of 16 betas run in parallel).

use std::f64::consts::PI;

use rustfft::num_complex::Complex64;
use rustfft::FftPlanner;

use super::spherical_harmonics::ShCoefficients;
use super::wigner::{Betas, WignerRecurrence};
use crate::math::Mat3;
use crate::{Error, Progress, Result};

/// Values of the correlation on the Euler-angle grid of bandwidth `bandwidth`.
#[derive(Clone, Debug, PartialEq)]
pub struct So3Grid {
    /// Bandwidth `B`; the grid has `2B` samples per angle.
    pub bandwidth: usize,
    /// `(2B)^3` values, `values[(j * 2B + c) * 2B + a] = C(alpha_a, beta_j, gamma_c)`.
    pub values: Vec<f64>,
}

impl So3Grid {
    /// Samples per angle, `2B`.
    pub fn size(&self) -> usize {
        2 * self.bandwidth
    }

    /// Flat index of grid point `(a, j, c)` (alpha, beta, gamma indices).
    pub fn index(&self, a: usize, j: usize, c: usize) -> usize {
        let n = self.size();
        (j * n + c) * n + a
    }

    /// Grid point `(a, j, c)` of a flat index.
    pub fn unindex(&self, i: usize) -> (usize, usize, usize) {
        let n = self.size();
        (i % n, i / (n * n), (i / n) % n)
    }

    /// Euler angles `(alpha_a, beta_j, gamma_c)` in radians of grid point `(a, j, c)`.
    pub fn euler(&self, a: usize, j: usize, c: usize) -> (f64, f64, f64) {
        let b = self.bandwidth as f64;
        (PI * a as f64 / b, PI * (2 * j + 1) as f64 / (4.0 * b), PI * c as f64 / b)
    }

    /// Rotation matrix of grid point `(a, j, c)`.
    pub fn rotation(&self, a: usize, j: usize, c: usize) -> Mat3 {
        let (al, be, ga) = self.euler(a, j, c);
        euler_zyz_to_matrix(al, be, ga)
    }
}

/// `Rz(alpha) Ry(beta) Rz(gamma)` (active right-handed rotations, radians).
pub fn euler_zyz_to_matrix(alpha: f64, beta: f64, gamma: f64) -> Mat3 {
    Mat3::from_rotation_z(alpha) * Mat3::from_rotation_y(beta) * Mat3::from_rotation_z(gamma)
}

/// ZYZ Euler angles `(alpha, beta, gamma)` of a rotation matrix, `beta` in `[0, pi]`; at the singular
/// `beta = 0` or `pi` gamma is set to 0.
pub fn matrix_to_euler_zyz(r: Mat3) -> (f64, f64, f64) {
    // Element (row i, column k) = r.col(k)[i].
    let e = |i: usize, k: usize| r.col(k)[i];
    let cb = e(2, 2).clamp(-1.0, 1.0);
    let sb = (e(0, 2).powi(2) + e(1, 2).powi(2)).sqrt();
    let beta = sb.atan2(cb);
    if sb > 1e-12 {
        (e(1, 2).atan2(e(0, 2)), beta, e(2, 1).atan2(-e(2, 0)))
    } else if cb > 0.0 {
        (e(1, 0).atan2(e(0, 0)), 0.0, 0.0)
    } else {
        // R = Rz(alpha) Ry(pi): second column is (-sin alpha, cos alpha, 0).
        ((-e(0, 1)).atan2(e(1, 1)), PI, 0.0)
    }
}

fn check_pair(f: &[ShCoefficients], g: &[ShCoefficients]) -> Result<usize> {
    if f.is_empty() || f.len() != g.len() {
        return Err(Error::InvalidOption {
            name: "channels",
            message: format!("need the same non-zero number of channels, got {} and {}", f.len(), g.len()),
        });
    }
    let b = f[0].bandwidth;
    if b == 0 || f.iter().chain(g).any(|c| c.bandwidth != b || c.coeffs.len() != b * b) {
        return Err(Error::InvalidOption { name: "bandwidth", message: "all channels need one bandwidth >= 1".into() });
    }
    Ok(b)
}

/// Visits every `(m, n)` of the half plane `m > 0 or (m == 0 and n >= 0)` with the inner sums
/// `S(m, n; beta_j)` (real and imaginary parts).
fn half_plane_sums(
    f: &[ShCoefficients],
    g: &[ShCoefficients],
    rec: &WignerRecurrence,
    betas: &Betas,
    mut sink: impl FnMut(i64, i64, &[f64], &[f64]),
) {
    let b = f[0].bandwidth as i64;
    let nb = betas.len();
    let mut work = vec![0.0; 2 * nb];
    let mut re = vec![0.0; nb];
    let mut im = vec![0.0; nb];
    for m in 0..b {
        for n in -(b - 1)..b {
            if m == 0 && n < 0 {
                continue;
            }
            re.iter_mut().for_each(|v| *v = 0.0);
            im.iter_mut().for_each(|v| *v = 0.0);
            rec.run(m, n, betas, &mut work, |l, d| {
                let (im_, in_) = (ShCoefficients::index(l, m), ShCoefficients::index(l, n));
                let mut c = Complex64::new(0.0, 0.0);
                for (fc, gc) in f.iter().zip(g) {
                    c += fc.coeffs[im_] * gc.coeffs[in_].conj();
                }
                for ((r, i), &dv) in re.iter_mut().zip(im.iter_mut()).zip(d) {
                    *r += c.re * dv;
                    *i += c.im * dv;
                }
            });
            sink(m, n, &re, &im);
        }
    }
}

/// The correlation `C(R) = sum_channels int f(x) g(R^{-1} x) dA` on the `(2B)^3` Euler grid.
///
/// `f`, `g`: one [`ShCoefficients`] per channel (same count, same bandwidth `B`), coefficients of real functions.
///
/// # Errors
/// [`Error::InvalidOption`] for mismatched channels or bandwidths; [`Error::Cancelled`] from `progress`
/// (stage `"align: SO(3) correlation"`).
pub fn so3_correlation_grid(f: &[ShCoefficients], g: &[ShCoefficients], progress: &Progress) -> Result<So3Grid> {
    let b = check_pair(f, g)?;
    let n = 2 * b;
    let rec = WignerRecurrence::new(b);
    let ifft = FftPlanner::<f64>::new().plan_fft_inverse(n);
    let mut grid = So3Grid { bandwidth: b, values: vec![0.0; n * n * n] };
    const BLOCK: usize = 16;
    let nn = n * n;
    // the planes `j0 .. j0 + nb` of the grid into `out` (`nb * nn` values): each block is computed alone,
    // so the values do not depend on the order in which the blocks run
    let block = |j0: usize, out: &mut [f64]| {
        let nb = out.len() / nn;
        let zero = Complex64::new(0.0, 0.0);
        let mut s = vec![zero; nb * nn];
        let mut t = vec![zero; nn];
        let betas: Vec<f64> = (j0..j0 + nb).map(|j| PI * (2 * j + 1) as f64 / (4 * b) as f64).collect();
        let betas = Betas::new(&betas);
        half_plane_sums(f, g, &rec, &betas, |m, nq, re, im| {
            let i = m.rem_euclid(n as i64) as usize * n + nq.rem_euclid(n as i64) as usize;
            let k = (-m).rem_euclid(n as i64) as usize * n + (-nq).rem_euclid(n as i64) as usize;
            for jb in 0..nb {
                s[jb * nn + i] = Complex64::new(re[jb], im[jb]);
                if m != 0 || nq != 0 {
                    s[jb * nn + k] = Complex64::new(re[jb], -im[jb]);
                }
            }
        });
        for (jb, plane) in s.chunks_exact_mut(nn).enumerate() {
            // Rows are m, columns n: transform along n (-> gamma index c), transpose, along m (-> alpha a).
            ifft.process(plane);
            for mi in 0..n {
                for c in 0..n {
                    t[c * n + mi] = plane[mi * n + c];
                }
            }
            ifft.process(&mut t);
            for (o, v) in out[jb * nn..(jb + 1) * nn].iter_mut().zip(&t) {
                *o = v.re;
            }
        }
    };
    // natively the blocks run on the thread pool (progress is reported before and after them); otherwise
    // one after the other, with progress before each
    #[cfg(all(feature = "parallel", not(target_arch = "wasm32")))]
    {
        use rayon::prelude::*;
        progress.report("align: SO(3) correlation", 0.0)?;
        grid.values.par_chunks_mut(BLOCK * nn).enumerate().for_each(|(i, out)| block(i * BLOCK, out));
    }
    #[cfg(not(all(feature = "parallel", not(target_arch = "wasm32"))))]
    for (i, out) in grid.values.chunks_mut(BLOCK * nn).enumerate() {
        progress.report("align: SO(3) correlation", (i * BLOCK) as f64 / n as f64)?;
        block(i * BLOCK, out);
    }
    progress.report("align: SO(3) correlation", 1.0)?;
    Ok(grid)
}

/// The correlation `C(R) = sum_channels int f(x) g(R^{-1} x) dA` at one rotation (O(B^3), exact to rounding
/// for the given coefficients). For many rotations of the same pair, [`CorrelationEvaluator`] is faster.
///
/// # Errors
/// [`Error::InvalidOption`] for mismatched channels or bandwidths.
pub fn correlation_at(f: &[ShCoefficients], g: &[ShCoefficients], r: Mat3) -> Result<f64> {
    Ok(CorrelationEvaluator::new(f, g)?.evaluate(r))
}

/// `(m, n, seed parameters, first step index)` of one half-plane pair.
type PairEntry = (i64, i64, (f64, f64, i64, i64), usize);

#[derive(Clone, Copy, Debug)]
struct Step {
    /// `sum_channels f_lm conj(g_ln)`.
    c: Complex64,
    /// Transition `l -> l + 1`: `d^{l+1} = (a1 cos beta - a0) d^l - b d^{l-1}`.
    a1: f64,
    a0: f64,
    b: f64,
}

/// Evaluates the correlation of one pair of coefficient sets at arbitrary rotations, with the products
/// `f_lm conj(g_ln)` and the Wigner recurrence coefficients tabulated once (about `40 * 2B^3/3` bytes,
/// 7 MB at B = 64).
#[derive(Clone, Debug)]
pub struct CorrelationEvaluator {
    bandwidth: usize,
    /// Per half-plane pair: `(m, n, seed parameters, first step index)`.
    pairs: Vec<PairEntry>,
    steps: Vec<Step>,
}

impl CorrelationEvaluator {
    /// Tabulates the pair `f` (one set per channel) and `g` (same count and bandwidth).
    ///
    /// # Errors
    /// [`Error::InvalidOption`] for mismatched channels or bandwidths.
    pub fn new(f: &[ShCoefficients], g: &[ShCoefficients]) -> Result<Self> {
        let b = check_pair(f, g)?;
        let rec = WignerRecurrence::new(b);
        let bi = b as i64;
        let mut pairs = Vec::with_capacity(b * (2 * b - 1));
        let mut steps = Vec::with_capacity(2 * b * b * b / 3 + b * b);
        for m in 0..bi {
            for n in -(bi - 1)..bi {
                if m == 0 && n < 0 {
                    continue;
                }
                pairs.push((m, n, rec.seed_params(m, n), steps.len()));
                let l0 = m.unsigned_abs().max(n.unsigned_abs()) as usize;
                for l in l0..b {
                    let (im_, in_) = (ShCoefficients::index(l, m), ShCoefficients::index(l, n));
                    let mut c = Complex64::new(0.0, 0.0);
                    for (fc, gc) in f.iter().zip(g) {
                        c += fc.coeffs[im_] * gc.coeffs[in_].conj();
                    }
                    let (a1, a0, bb) = if l + 1 < b { rec.transition(l, m, n) } else { (0.0, 0.0, 0.0) };
                    steps.push(Step { c, a1, a0, b: bb });
                }
            }
        }
        Ok(CorrelationEvaluator { bandwidth: b, pairs, steps })
    }

    /// `C(R)` at the rotation `r`.
    pub fn evaluate(&self, r: Mat3) -> f64 {
        let (alpha, beta, gamma) = matrix_to_euler_zyz(r);
        self.evaluate_euler(alpha, beta, gamma)
    }

    /// `C` at ZYZ Euler angles (radians).
    pub fn evaluate_euler(&self, alpha: f64, beta: f64, gamma: f64) -> f64 {
        let b = self.bandwidth;
        let ea: Vec<Complex64> = (0..b).map(|m| Complex64::from_polar(1.0, m as f64 * alpha)).collect();
        let eg: Vec<Complex64> = (0..2 * b - 1)
            .map(|k| Complex64::from_polar(1.0, (k as f64 - (b as f64 - 1.0)) * gamma))
            .collect();
        let cb = beta.cos();
        let ln_c = (0.5 * beta).cos().abs().ln();
        let ln_s = (0.5 * beta).sin().abs().ln();
        let mut total = 0.0;
        for (idx, &(m, n, seed, start)) in self.pairs.iter().enumerate() {
            let end = self.pairs.get(idx + 1).map_or(self.steps.len(), |p| p.3);
            let mut d = WignerRecurrence::seed_value(seed, ln_c, ln_s);
            let mut prev = 0.0;
            let (mut re, mut im) = (0.0, 0.0);
            for s in &self.steps[start..end] {
                re += s.c.re * d;
                im += s.c.im * d;
                let next = (s.a1 * cb - s.a0) * d - s.b * prev;
                prev = d;
                d = next;
            }
            let ph = ea[m as usize] * eg[(n + b as i64 - 1) as usize];
            let v = re * ph.re - im * ph.im;
            total += if m == 0 && n == 0 { v } else { 2.0 * v };
        }
        total
    }
}
