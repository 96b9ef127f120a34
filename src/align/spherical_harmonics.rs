//! Complex spherical harmonics on the equiangular (Driscoll-Healy) grid.
//!
//! Conventions (fixed throughout [`crate::align`]):
//! - Grid of bandwidth `B`: `2B x 2B` samples, row-major `grid[j * 2B + k]` at colatitude
//!   `theta_j = pi (2j + 1) / (4B)` and longitude `phi_k = 2 pi k / (2B)`; the point is
//!   `(sin theta cos phi, sin theta sin phi, cos theta)`.
//! - `Y_lm(theta, phi) = Lambda_lm(cos theta) e^{i m phi} / sqrt(2 pi)` with `Lambda_lm` the associated Legendre
//!   function normalised to `int_{-1}^{1} Lambda_lm^2 dx = 1`, Condon-Shortley phase included, and
//!   `Y_{l,-m} = (-1)^m conj(Y_lm)`. The `Y_lm` are orthonormal on the unit sphere (area 4 pi).
//! - Coefficients `f_lm = int f conj(Y_lm) dA`, for `0 <= l < B`, `-l <= m <= l`, stored at index `l^2 + l + m`.
//!
//! The forward transform is exact (to rounding) for functions of bandwidth `B` (degrees `l < B`): an FFT over
//! `phi` per ring, then the Driscoll-Healy quadrature in `theta` with weights
//! `w_j = (2/B) sin(theta_j) sum_{k<B} sin((2k+1) theta_j) / (2k+1)` (which integrate `sin theta d theta`).
//! Legendre functions use the standard stable three-term recurrence in `l` from the sectoral `Lambda_mm`;
//! `Lambda_mm ~ sin(theta)^m` stays above the f64 underflow limit for `B <= 128` on this grid.
//!
//! # References
//! J. R. Driscoll, D. M. Healy, "Computing Fourier transforms and convolutions on the 2-sphere", Adv. Appl.
//! Math. 15 (1994).

use std::f64::consts::PI;

use rustfft::num_complex::Complex64;
use rustfft::FftPlanner;

use crate::math::Vec3;
use crate::{Error, Result};

/// Spherical harmonic coefficients of bandwidth `bandwidth` (degrees `0 <= l < bandwidth`).
#[derive(Clone, Debug, PartialEq)]
pub struct ShCoefficients {
    /// Bandwidth `B`: degrees `l = 0 .. B-1`.
    pub bandwidth: usize,
    /// `B^2` coefficients, `f_lm` at index `l^2 + l + m` (see the module docs for the normalisation).
    pub coeffs: Vec<Complex64>,
}

impl ShCoefficients {
    /// All-zero coefficients of bandwidth `bandwidth`.
    pub fn zeros(bandwidth: usize) -> Self {
        Self { bandwidth, coeffs: vec![Complex64::new(0.0, 0.0); bandwidth * bandwidth] }
    }

    /// Index of `(l, m)` in [`ShCoefficients::coeffs`].
    #[inline]
    pub fn index(l: usize, m: i64) -> usize {
        (l * l + l) .wrapping_add_signed(m as isize)
    }

    /// Coefficient `f_lm`.
    ///
    /// # Panics
    /// If `l >= bandwidth` or `|m| > l`.
    #[inline]
    pub fn get(&self, l: usize, m: i64) -> Complex64 {
        assert!(m.unsigned_abs() as usize <= l && l < self.bandwidth, "(l, m) = ({l}, {m}) out of range");
        self.coeffs[Self::index(l, m)]
    }

    /// Sets `f_00 = 0`, i.e. removes the area-weighted mean of the function.
    pub fn remove_mean(&mut self) {
        if let Some(c) = self.coeffs.first_mut() {
            *c = Complex64::new(0.0, 0.0);
        }
    }

    /// Heat-kernel low-pass: multiplies `f_lm` by `exp(-time * l (l + 1))` (`time` in units of the unit
    /// sphere's Laplace-Beltrami spectrum; 0 leaves the coefficients unchanged).
    pub fn low_pass(&mut self, time: f64) {
        for l in 0..self.bandwidth {
            let s = (-time * (l * (l + 1)) as f64).exp();
            for c in &mut self.coeffs[l * l..(l + 1) * (l + 1)] {
                *c *= s;
            }
        }
    }

    /// L2 norm of the function on the unit sphere (`sqrt(sum |f_lm|^2)`, Parseval).
    pub fn norm(&self) -> f64 {
        self.coeffs.iter().map(|c| c.norm_sqr()).sum::<f64>().sqrt()
    }

    /// Multiplies every coefficient by `s`.
    pub fn scale(&mut self, s: f64) {
        for c in &mut self.coeffs {
            *c *= s;
        }
    }

    /// Inner product `int f conj(g) dA = sum f_lm conj(g_lm)` over the common degrees.
    pub fn dot(&self, other: &ShCoefficients) -> Complex64 {
        let n = self.coeffs.len().min(other.coeffs.len());
        self.coeffs[..n].iter().zip(&other.coeffs[..n]).map(|(a, b)| a * b.conj()).sum()
    }
}

/// Colatitude `theta_j = pi (2j + 1) / (4B)` of grid row `j` (radians).
#[inline]
pub fn grid_theta(bandwidth: usize, j: usize) -> f64 {
    PI * (2 * j + 1) as f64 / (4 * bandwidth) as f64
}

/// Longitude `phi_k = 2 pi k / (2B)` of grid column `k` (radians).
#[inline]
pub fn grid_phi(bandwidth: usize, k: usize) -> f64 {
    PI * k as f64 / bandwidth as f64
}

/// Unit vector at colatitude `theta`, longitude `phi`.
#[inline]
pub fn direction(theta: f64, phi: f64) -> Vec3 {
    let (st, ct) = theta.sin_cos();
    let (sp, cp) = phi.sin_cos();
    Vec3::new(st * cp, st * sp, ct)
}

/// Driscoll-Healy quadrature weights, `2B` values, so that `sum_j w_j p(theta_j) = int_0^pi p sin(theta) dtheta`
/// for band-limited `p`. They sum to 2.
pub fn dh_weights(bandwidth: usize) -> Vec<f64> {
    let b = bandwidth;
    (0..2 * b)
        .map(|j| {
            let t = grid_theta(b, j);
            let s: f64 = (0..b).map(|k| ((2 * k + 1) as f64 * t).sin() / (2 * k + 1) as f64).sum();
            2.0 / b as f64 * t.sin() * s
        })
        .collect()
}

/// Normalised associated Legendre functions `Lambda_lm(cos theta)` for `0 <= m <= l < lmax`, at index
/// `l (l + 1) / 2 + m`, given `x = cos theta` and `s = sin theta >= 0` (see the module docs).
pub fn normalized_legendre(lmax: usize, x: f64, s: f64) -> Vec<f64> {
    let mut out = vec![0.0; lmax * (lmax + 1) / 2];
    legendre_into(lmax, x, s, &mut out);
    out
}

fn legendre_into(lmax: usize, x: f64, s: f64, out: &mut [f64]) {
    let idx = |l: usize, m: usize| l * (l + 1) / 2 + m;
    let mut pmm = std::f64::consts::FRAC_1_SQRT_2;
    for m in 0..lmax {
        if m > 0 {
            pmm *= -((2 * m + 1) as f64 / (2 * m) as f64).sqrt() * s;
        }
        out[idx(m, m)] = pmm;
        if m + 1 < lmax {
            out[idx(m + 1, m)] = ((2 * m + 3) as f64).sqrt() * x * pmm;
        }
        for l in m + 2..lmax {
            let (lf, mf) = (l as f64, m as f64);
            let a = ((4.0 * lf * lf - 1.0) / (lf * lf - mf * mf)).sqrt();
            let b = (((lf - 1.0) * (lf - 1.0) - mf * mf) / (4.0 * (lf - 1.0) * (lf - 1.0) - 1.0)).sqrt();
            out[idx(l, m)] = a * (x * out[idx(l - 1, m)] - b * out[idx(l - 2, m)]);
        }
    }
}

fn check_grid(len: usize, bandwidth: usize) -> Result<()> {
    if bandwidth < 1 {
        return Err(Error::InvalidOption { name: "bandwidth", message: "must be at least 1".into() });
    }
    if len != 4 * bandwidth * bandwidth {
        return Err(Error::InvalidOption {
            name: "grid",
            message: format!("expected {} samples for bandwidth {bandwidth}, got {len}", 4 * bandwidth * bandwidth),
        });
    }
    Ok(())
}

/// Forward transform of a real function sampled on the `2B x 2B` grid (row-major, see the module docs).
///
/// # Errors
/// [`Error::InvalidOption`] when `grid.len() != 4 B^2` or `bandwidth == 0`.
pub fn sh_analysis(grid: &[f64], bandwidth: usize) -> Result<ShCoefficients> {
    check_grid(grid.len(), bandwidth)?;
    let b = bandwidth;
    let n = 2 * b;
    let fft = FftPlanner::<f64>::new().plan_fft_forward(n);
    let weights = dh_weights(b);
    let mut out = ShCoefficients::zeros(b);
    let mut row = vec![Complex64::new(0.0, 0.0); n];
    let mut leg = vec![0.0; b * (b + 1) / 2];
    // f_lm = sum_j w_j (2 pi / 2B) / sqrt(2 pi) * Lambda_lm(x_j) * F_j(m),  F_j(m) = sum_k f_jk e^{-i m phi_k}.
    let scale = (2.0 * PI / n as f64) / (2.0 * PI).sqrt();
    for j in 0..n {
        for (r, &v) in row.iter_mut().zip(&grid[j * n..(j + 1) * n]) {
            *r = Complex64::new(v, 0.0);
        }
        fft.process(&mut row);
        let t = grid_theta(b, j);
        legendre_into(b, t.cos(), t.sin(), &mut leg);
        let w = weights[j] * scale;
        for l in 0..b {
            for m in 0..=l {
                let p = w * leg[l * (l + 1) / 2 + m];
                out.coeffs[ShCoefficients::index(l, m as i64)] += row[m] * p;
                if m > 0 {
                    let sign = if m % 2 == 0 { 1.0 } else { -1.0 };
                    out.coeffs[ShCoefficients::index(l, -(m as i64))] += row[n - m] * (p * sign);
                }
            }
        }
    }
    Ok(out)
}

/// Inverse transform: the real part of `sum f_lm Y_lm` on the `2B x 2B` grid (row-major). For coefficients of
/// a real function (`f_{l,-m} = (-1)^m conj(f_lm)`) this is the function itself.
pub fn sh_synthesis(coeffs: &ShCoefficients) -> Vec<f64> {
    let b = coeffs.bandwidth;
    let n = 2 * b;
    if b == 0 {
        return Vec::new();
    }
    let ifft = FftPlanner::<f64>::new().plan_fft_inverse(n);
    let mut grid = vec![0.0; n * n];
    let mut row = vec![Complex64::new(0.0, 0.0); n];
    let mut leg = vec![0.0; b * (b + 1) / 2];
    let inv = 1.0 / (2.0 * PI).sqrt();
    for j in 0..n {
        row.iter_mut().for_each(|r| *r = Complex64::new(0.0, 0.0));
        let t = grid_theta(b, j);
        legendre_into(b, t.cos(), t.sin(), &mut leg);
        for l in 0..b {
            for m in 0..=l {
                let p = inv * leg[l * (l + 1) / 2 + m];
                row[m] += coeffs.coeffs[ShCoefficients::index(l, m as i64)] * p;
                if m > 0 {
                    let sign = if m % 2 == 0 { 1.0 } else { -1.0 };
                    row[n - m] += coeffs.coeffs[ShCoefficients::index(l, -(m as i64))] * (p * sign);
                }
            }
        }
        ifft.process(&mut row);
        for (g, r) in grid[j * n..(j + 1) * n].iter_mut().zip(&row) {
            *g = r.re;
        }
    }
    grid
}

/// Real part of `sum f_lm Y_lm(x)` at one direction `dir` (normalised internally; O(B^2)).
/// Returns 0 for a zero or non-finite direction.
pub fn sh_evaluate(coeffs: &ShCoefficients, dir: Vec3) -> f64 {
    let d = dir.normalize_or_zero();
    if d == Vec3::ZERO || coeffs.bandwidth == 0 {
        return 0.0;
    }
    let b = coeffs.bandwidth;
    let s = (d.x * d.x + d.y * d.y).sqrt();
    let leg = normalized_legendre(b, d.z, s);
    let phi = d.y.atan2(d.x);
    let inv = 1.0 / (2.0 * PI).sqrt();
    let mut total = 0.0;
    for m in 0..b {
        let e = Complex64::from_polar(1.0, m as f64 * phi);
        let mut acc = Complex64::new(0.0, 0.0);
        let mut acc_neg = Complex64::new(0.0, 0.0);
        for l in m..b {
            let p = leg[l * (l + 1) / 2 + m];
            acc += coeffs.coeffs[ShCoefficients::index(l, m as i64)] * p;
            if m > 0 {
                acc_neg += coeffs.coeffs[ShCoefficients::index(l, -(m as i64))] * p;
            }
        }
        total += (acc * e).re;
        if m > 0 {
            let sign = if m % 2 == 0 { 1.0 } else { -1.0 };
            total += sign * (acc_neg * e.conj()).re;
        }
    }
    total * inv
}
