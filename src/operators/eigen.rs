//! Sparse symmetric generalised eigensolver: the smallest `k` eigenpairs of `S phi = lambda M phi`.
//!
//! `S` is symmetric positive semi-definite (the cotangent stiffness matrix), `M` symmetric positive definite
//! (a mass matrix). This module is a reusable piece: [`lanczos_shift_invert`] is generic over any
//! [`ShiftInvertOperator`] (a mass product `x -> M x` and a solve `x -> (S - sigma M)^-1 x`), and
//! [`smallest_eigenpairs`] wires it to the crate's sparse Cholesky factorisation.
//!
//! # Algorithm
//! * **Spectral transformation** (Ericsson & Ruhe 1980). With a shift `sigma < 0` below the spectrum, the
//!   operator `Op = (S - sigma M)^-1 M` is self-adjoint in the `M` inner product `<x, y>_M = x^T M y`, has
//!   the same eigenvectors, and eigenvalues `theta = 1 / (lambda - sigma)`. The smallest `lambda` become the
//!   largest, well separated `theta`, so a Krylov method converges in few steps. `S - sigma M` is symmetric
//!   positive definite and is factored once by sparse Cholesky; every step costs one pair of triangular
//!   solves and a few sparse products with `M`.
//! * **Lanczos with full reorthogonalisation** in the `M` inner product. Each new vector is first reduced
//!   by the three-term recurrence, then Gram–Schmidt-orthogonalised against the whole basis (classical
//!   Gram–Schmidt as two dense matrix–vector products), and once more when the first pass cancelled more
//!   than `1 - 1/sqrt 2` of its norm (the Daniel–Gragg–Kaufman–Stewart criterion; "twice is enough",
//!   Parlett, *The Symmetric Eigenvalue Problem*, 1980/1998, ch. 6). The basis stays `M`-orthonormal to
//!   working precision, so no spurious copies of converged eigenvalues appear.
//! * **Thick restart** (Wu & Simon, *Thick-restart Lanczos method for large symmetric eigenvalue
//!   problems*, SIAM J. Matrix Anal. Appl. 22(2), 2000). The Krylov dimension `m` is bounded (default
//!   `max(2k + 20, k + 40)`, at most `n`). When the basis is full, the projected matrix `H` (tridiagonal on
//!   the first cycle, "arrowhead + tridiagonal" after a restart) is diagonalised by faer's dense
//!   self-adjoint eigensolver (blocked Householder tridiagonalisation and divide and conquer, sequential;
//!   the implicit-QL solver written here, [`symmetric_eigen`], is the fallback). The best `k + (m - k) / 2`
//!   Ritz vectors are kept together with the residual direction and the iteration continues from there.
//!   Memory is `n (m + 1)` doubles for the basis plus `m^2` for `H`.
//! * **Convergence**: the Ritz pair `(theta, y)` has `||Op y - theta y||_M = |beta_m e_m^T s|`; it is
//!   accepted when this is at most `tolerance * theta` (the criterion of ARPACK). The eigenvalue reported by
//!   [`smallest_eigenpairs`] is the Rayleigh quotient `phi^T S phi` (phi is `M`-normalised) and the true
//!   residual `||S phi - lambda M phi||_2 / ((|lambda| + |sigma|) ||M phi||_2)` is returned with it.
//! * The start vector is a seeded pseudo-random vector (splitmix64) mapped once through `Op`, so results
//!   are deterministic for a given seed. Everything runs sequentially (no threads, also natively), so they
//!   do not depend on the thread count; native and wasm builds agree to rounding (faer's dense kernels are
//!   target-specific, so not bitwise).
//!
//! * **Block path** (used whenever `m + LANCZOS_BLOCK <= n`, i.e. all realistic meshes): thick-restart
//!   *block* Lanczos with block size [`LANCZOS_BLOCK`] = 6 ([`block_run`](self) internally). Per step: one
//!   multi-right-hand-side solve, a local Gram–Schmidt pass against the previous two blocks (its
//!   coefficients `(M V)^T W` come from the kept `M` products of those blocks), then full block classical
//!   Gram–Schmidt passes (DGKS repeat; one in practice), then an in-block orthonormalisation whose `M`
//!   products follow the updates linearly (recomputed after a cancellation): two block `M` products per
//!   step in the common case. The Gram–Schmidt kernels stream the basis once per *block* instead of once
//!   per vector, in row panels that keep the block in L1 cache, with explicit AVX code on x86-64 (runtime
//!   dispatch; no fused multiply-add and the same operation order, so the AVX and generic paths give
//!   bitwise identical results). A block Krylov space holds up to 6 directions of an exactly degenerate
//!   eigenspace, so multiplicities up to 6 (icosahedral symmetry gives at most 5) are found without the
//!   verification run below (`deflation_rounds = 0`). The restart and Ritz-vector products use faer's
//!   matmul, sequentially. On Sumner cat-01 (7207 vertices), k = 200 with the default Krylov size (420):
//!   540 shifted solves, one restart, about 0.5 s in total (`cargo bench --bench eigen`).
//!   The single-vector path and its verification runs below serve small problems.
//! * **Multiple eigenvalues.** A Krylov space grown from one vector holds only one direction of an exactly
//!   degenerate eigenspace (mesh symmetries give multiplicities up to 5: an icosphere's cotan spectrum has
//!   exact 3-, 4- and 5-fold clusters), so the first run can miss copies. After it converges, deflated
//!   verification runs restart from fresh random vectors `M`-orthogonal to the accepted eigenvectors
//!   (which stay locked in the orthogonalisation), merge any eigenvalue found above the smallest accepted
//!   one and repeat until none is found (one run when nothing was missed). The tests check this on
//!   icospheres against a dense solver.

use crate::progress::Progress;
use crate::{Error, NumericalError, Result};
use super::dense::{clear_upper_vector_state, dense_product};
use faer::{Accum, MatMut, MatRef, Par};
use nalgebra_sparse::{CooMatrix, CscMatrix};

/// Relative default shift: with `shift: None`, `sigma = -DEFAULT_SHIFT_REL * 4 pi / area`, where
/// `area = 1^T M 1` is the total area and `4 pi / area` is Weyl's estimate of the eigenvalue spacing of a
/// surface (`lambda_i ~ 4 pi i / area`). For a unit-area mesh `sigma ~ -0.126`.
pub const DEFAULT_SHIFT_REL: f64 = 1e-2;

/// The operator pair a shift-invert eigensolver needs, for `S phi = lambda M phi` about a shift `sigma`.
///
/// Vectors have length [`ShiftInvertOperator::dim`].
pub trait ShiftInvertOperator {
    /// Problem size `n`.
    fn dim(&self) -> usize;

    /// `y = M x` (`M` symmetric positive definite). `x` and `y` have length `n`.
    fn mass_mul(&self, x: &[f64], y: &mut [f64]);

    /// `x <- (S - sigma M)^-1 x` (`S - sigma M` symmetric positive definite).
    ///
    /// # Errors
    /// Any failure of the underlying solver; it is passed through.
    fn shifted_solve_in_place(&self, x: &mut [f64]) -> Result<()>;

    /// `Y = M X` for `ncols` column-major vectors (`x`, `y`: `n x ncols`). The default applies
    /// [`ShiftInvertOperator::mass_mul`] column by column; implementations may fuse the columns.
    fn mass_mul_columns(&self, x: &[f64], y: &mut [f64], ncols: usize) {
        let n = self.dim();
        for c in 0..ncols {
            self.mass_mul(&x[c * n..(c + 1) * n], &mut y[c * n..(c + 1) * n]);
        }
    }

    /// `X <- (S - sigma M)^-1 X` for `ncols` column-major vectors (`x`: `n x ncols`). The default applies
    /// [`ShiftInvertOperator::shifted_solve_in_place`] column by column; implementations may use a
    /// multi-right-hand-side solve.
    ///
    /// # Errors
    /// Any failure of the underlying solver; it is passed through.
    fn shifted_solve_columns_in_place(&self, x: &mut [f64], ncols: usize) -> Result<()> {
        let n = self.dim();
        for c in 0..ncols {
            self.shifted_solve_in_place(&mut x[c * n..(c + 1) * n])?;
        }
        Ok(())
    }
}

/// Options of the generic shift-invert Lanczos core [`lanczos_shift_invert`].
#[derive(Debug, Clone, PartialEq)]
pub struct LanczosOptions {
    /// Number of wanted eigenpairs (the largest `theta`, i.e. the `lambda` closest above the shift).
    /// Default 200. Must satisfy `1 <= nev <= n`.
    pub nev: usize,
    /// Krylov basis size `m` (memory: `n (m + 1)` doubles). `None` (default): `max(2 nev + 20, nev + 40)`,
    /// clamped to `n`. Must exceed `nev` unless it equals `n`.
    pub krylov_dim: Option<usize>,
    /// Relative residual tolerance on `||Op y - theta y||_M <= tolerance * theta`. Default `1e-10`.
    pub tolerance: f64,
    /// Maximum number of thick restarts. Default 100.
    pub max_restarts: usize,
    /// Seed of the start vector. Default `0x5eed_1a2c_0500_0001`.
    pub seed: u64,
}

impl Default for LanczosOptions {
    fn default() -> Self {
        Self { nev: 200, krylov_dim: None, tolerance: 1e-10, max_restarts: 100, seed: 0x5eed_1a2c_0500_0001 }
    }
}

/// Result of [`lanczos_shift_invert`].
#[derive(Debug, Clone, PartialEq)]
pub struct LanczosOutput {
    /// Converged eigenvalues `theta` of `Op = (S - sigma M)^-1 M`, descending, `nev` entries.
    pub theta: Vec<f64>,
    /// `M`-orthonormal Ritz vectors, column-major `n x nev` (column `i` belongs to `theta[i]`).
    pub vectors: Vec<f64>,
    /// Residual estimates `||Op y - theta y||_M / theta`, `nev` entries.
    pub residual_estimates: Vec<f64>,
    /// Number of thick restarts performed (0 when the first basis sufficed).
    pub restarts: usize,
    /// Number of applications of `Op` (shifted solves).
    pub operator_applications: usize,
    /// Krylov basis size `m` actually used.
    pub krylov_dim: usize,
    /// Deflated verification runs performed (at least 1 when `nev < n`; more when missed copies of
    /// degenerate eigenvalues were found and merged).
    pub deflation_rounds: usize,
}

/// Options of [`smallest_eigenpairs`].
#[derive(Debug, Clone, PartialEq)]
pub struct EigenOptions {
    /// Number of eigenpairs, smallest first (`lambda_0 ~ 0` included). Default 200 (METHOD.md stage 4).
    /// Must satisfy `1 <= k < n`.
    pub k: usize,
    /// Shift `sigma` (units of `lambda`: 1 / length^2), must be negative. `None` (default):
    /// `-DEFAULT_SHIFT_REL * 4 pi / area` (see [`DEFAULT_SHIFT_REL`]; `-0.126` on a unit-area mesh).
    pub shift: Option<f64>,
    /// Relative residual tolerance of the Lanczos iteration (see [`LanczosOptions::tolerance`]).
    /// Default `1e-10`.
    pub tolerance: f64,
    /// Maximum number of thick restarts. Default 100.
    pub max_restarts: usize,
    /// Krylov basis size; `None` (default): `max(2k + 20, k + 40)` clamped to `n`. A smaller value (at
    /// least `k + 20` is sensible) saves memory at the cost of more restarts.
    pub krylov_dim: Option<usize>,
    /// Seed of the start vector. Default `0x5eed_1a2c_0500_0001`.
    pub seed: u64,
}

impl Default for EigenOptions {
    fn default() -> Self {
        let l = LanczosOptions::default();
        Self {
            k: 200,
            shift: None,
            tolerance: l.tolerance,
            max_restarts: l.max_restarts,
            krylov_dim: None,
            seed: l.seed,
        }
    }
}

/// The smallest eigenpairs of `S phi = lambda M phi`.
#[derive(Debug, Clone, PartialEq)]
pub struct EigenPairs {
    /// Eigenvalues, ascending, `k` entries (units 1 / length^2 of the mesh). `values[0] ~ 0` for a closed
    /// connected mesh.
    pub values: Vec<f64>,
    /// `M`-orthonormal eigenvectors (`phi_i^T M phi_j = delta_ij`), column-major `n x k`: entry
    /// `vectors[i * n + v]` is `phi_i` at vertex `v`.
    pub vectors: Vec<f64>,
    /// Number of rows `n` (vertices).
    pub n: usize,
    /// Relative true residuals `||S phi - lambda M phi||_2 / ((|lambda| + |sigma|) ||M phi||_2)`, `k` entries.
    pub residuals: Vec<f64>,
    /// The shift `sigma` used.
    pub shift: f64,
    /// Thick restarts performed.
    pub restarts: usize,
    /// Shifted solves performed.
    pub operator_applications: usize,
    /// Krylov basis size used.
    pub krylov_dim: usize,
    /// Deflated verification runs (see [`lanczos_shift_invert`]).
    pub deflation_rounds: usize,
}

impl EigenPairs {
    /// Number of eigenpairs `k`.
    pub fn len(&self) -> usize {
        self.values.len()
    }

    /// True when there are no eigenpairs.
    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }

    /// Eigenvector `i` (length `n`).
    ///
    /// # Panics
    /// If `i >= self.len()`.
    pub fn vector(&self, i: usize) -> &[f64] {
        &self.vectors[i * self.n..(i + 1) * self.n]
    }

    /// Largest entry of [`EigenPairs::residuals`] (0 when empty).
    pub fn max_residual(&self) -> f64 {
        self.residuals.iter().copied().fold(0.0, f64::max)
    }
}

// ---------------------------------------------------------------------------------------------------------
// Small helpers.

/// splitmix64 (Steele, Lea, Flood 2014): a tiny seeded generator for start vectors.
struct SplitMix64(u64);

impl SplitMix64 {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in [-1, 1).
    fn next_signed(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64) * (2.0 / (1u64 << 53) as f64) - 1.0
    }
}

#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    // Four accumulators so the loop vectorises.
    let mut s = [0.0f64; 4];
    let ca = a.chunks_exact(4);
    let cb = b.chunks_exact(4);
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        s[0] += x[0] * y[0];
        s[1] += x[1] * y[1];
        s[2] += x[2] * y[2];
        s[3] += x[3] * y[3];
    }
    let mut t = (s[0] + s[1]) + (s[2] + s[3]);
    for (x, y) in ra.iter().zip(rb) {
        t += x * y;
    }
    t
}

#[inline]
fn axpy(alpha: f64, x: &[f64], y: &mut [f64]) {
    for (yi, xi) in y.iter_mut().zip(x) {
        *yi += alpha * xi;
    }
}

/// `c = V^T x` for the first `cols` columns of the column-major `n x *` basis `v`.
fn basis_tmul(v: &[f64], n: usize, cols: usize, x: &[f64], c: &mut [f64]) {
    let vm = MatRef::from_column_major_slice(&v[..n * cols], n, cols);
    let xm = MatRef::from_column_major_slice(x, n, 1);
    let cm = MatMut::from_column_major_slice_mut(&mut c[..cols], cols, 1);
    dense_product(cm, Accum::Replace, vm.transpose(), xm, 1.0);
}

/// `x -= V c` for the first `cols` columns of `v`.
fn basis_sub(v: &[f64], n: usize, cols: usize, c: &[f64], x: &mut [f64]) {
    let vm = MatRef::from_column_major_slice(&v[..n * cols], n, cols);
    let cm = MatRef::from_column_major_slice(&c[..cols], cols, 1);
    let xm = MatMut::from_column_major_slice_mut(x, n, 1);
    dense_product(xm, Accum::Add, vm, cm, -1.0);
}

/// `y = A x` for a symmetric CSC matrix (full storage): column `c` of `A` is row `c`, so each output is a
/// gather-dot over one column (no scatter; faster than the general CSC product).
fn csc_mul(a: &CscMatrix<f64>, x: &[f64], y: &mut [f64]) {
    let (offsets, rows, vals) = a.csc_data();
    for (c, yc) in y.iter_mut().enumerate() {
        let mut acc = 0.0;
        for idx in offsets[c]..offsets[c + 1] {
            acc += vals[idx] * x[rows[idx]];
        }
        *yc = acc;
    }
}

/// `Y = A X` for a symmetric CSC matrix and `ncols` column-major vectors (one pass over `A`; columns
/// processed in groups of up to 8 so each matrix entry is loaded once per group).
fn csc_mul_columns(a: &CscMatrix<f64>, x: &[f64], y: &mut [f64], ncols: usize) {
    const G: usize = 8;
    let n = a.nrows();
    let (offsets, rows, vals) = a.csc_data();
    let mut c0 = 0;
    while c0 < ncols {
        let g = G.min(ncols - c0);
        for c in 0..n {
            let mut acc = [0.0f64; G];
            for idx in offsets[c]..offsets[c + 1] {
                let (val, r) = (vals[idx], rows[idx]);
                for (q, a) in acc.iter_mut().enumerate().take(g) {
                    *a += val * x[(c0 + q) * n + r];
                }
            }
            for (q, a) in acc.iter().enumerate().take(g) {
                y[(c0 + q) * n + c] = *a;
            }
        }
        c0 += g;
    }
}

// ---------------------------------------------------------------------------------------------------------
// Dense symmetric eigensolver.

/// All eigenpairs of a dense symmetric `n x n` matrix `a` (column-major; only symmetry is assumed, both
/// triangles are read and averaged).
///
/// Householder reduction to tridiagonal form followed by the implicit QL algorithm with Wilkinson shifts,
/// accumulating the orthogonal transformations. Cost about `9 n^3` flops. Returns `(values, vectors)`:
/// eigenvalues ascending and orthonormal eigenvectors column-major `n x n` (column `i` for `values[i]`).
///
/// # Errors
/// [`Error::InvalidOption`] when `a.len() != n * n`; [`NumericalError::Diverged`] on non-finite entries;
/// [`NumericalError::NotConverged`] if QL needs more than 60 sweeps for one eigenvalue (not observed).
pub fn symmetric_eigen(a: &[f64], n: usize) -> Result<(Vec<f64>, Vec<f64>)> {
    if a.len() != n * n {
        return Err(Error::InvalidOption {
            name: "matrix",
            message: format!("{} entries for a {n} x {n} matrix", a.len()),
        });
    }
    if a.iter().any(|x| !x.is_finite()) {
        return Err(NumericalError::Diverged {
            stage: "dense symmetric eigensolver",
            message: "non-finite matrix entry".into(),
        }
        .into());
    }
    if n == 0 {
        return Ok((Vec::new(), Vec::new()));
    }
    // Symmetrised working copy.
    let mut z = vec![0.0; n * n];
    for c in 0..n {
        for r in 0..n {
            z[c * n + r] = 0.5 * (a[c * n + r] + a[r * n + c]);
        }
    }
    let (mut d, mut e, q) = tridiagonalize(z, n);
    let mut q = q;
    tridiagonal_ql(&mut d, &mut e, &mut q, n)?;
    // Sort ascending.
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&i, &j| d[i].total_cmp(&d[j]));
    let values: Vec<f64> = order.iter().map(|&i| d[i]).collect();
    let mut vectors = vec![0.0; n * n];
    for (dst, &src) in order.iter().enumerate() {
        vectors[dst * n..(dst + 1) * n].copy_from_slice(&q[src * n..(src + 1) * n]);
    }
    Ok((values, vectors))
}

/// Householder tridiagonalisation `A = Q T Q^T` of the symmetric column-major `z` (consumed).
/// Returns `(diag, offdiag, Q)`; `offdiag[i]` couples rows `i` and `i + 1` (`offdiag[n - 1] = 0`).
fn tridiagonalize(mut z: Vec<f64>, n: usize) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let mut e = vec![0.0; n];
    let mut p = vec![0.0; n];
    // Reflector k acts on rows/cols k+1..n; its unit vector is stored in column k below the diagonal,
    // and `has_reflector[k]` tells whether it is the identity.
    let mut has_reflector = vec![false; n];
    for k in 0..n.saturating_sub(2) {
        let len = n - k - 1;
        let x = &mut z[k * n + k + 1..k * n + n];
        // Scale first: tiny columns (couplings of converged Ritz values, 1e-160 and below) would underflow
        // in the squared norms and give a non-orthogonal reflector.
        let xmax = x.iter().fold(0.0f64, |acc, t| acc.max(t.abs()));
        if xmax == 0.0 {
            e[k] = 0.0;
            continue;
        }
        x.iter_mut().for_each(|t| *t /= xmax);
        let xnorm = dot(x, x).sqrt();
        let alpha = if x[0] > 0.0 { -xnorm } else { xnorm };
        x[0] -= alpha;
        let vnorm = dot(x, x).sqrt();
        x.iter_mut().for_each(|t| *t /= vnorm);
        e[k] = alpha * xmax;
        has_reflector[k] = true;
        let v: Vec<f64> = x.to_vec();
        // p = A22 v
        let p = &mut p[..len];
        p.iter_mut().for_each(|t| *t = 0.0);
        for (jj, vj) in v.iter().enumerate() {
            let col = (k + 1 + jj) * n + k + 1;
            axpy(*vj, &z[col..col + len], p);
        }
        let kk = dot(&v, p);
        // q = p - (v.p) v, stored in p.
        axpy(-kk, &v, p);
        // A22 -= 2 (v q^T + q v^T)
        for jj in 0..len {
            let col = (k + 1 + jj) * n + k + 1;
            let (qj, vj) = (2.0 * p[jj], 2.0 * v[jj]);
            let colv = &mut z[col..col + len];
            for ii in 0..len {
                colv[ii] -= v[ii] * qj + p[ii] * vj;
            }
        }
    }
    if n >= 2 {
        e[n - 2] = z[(n - 2) * n + n - 1];
    }
    let d: Vec<f64> = (0..n).map(|i| z[i * n + i]).collect();
    // Accumulate Q = H_0 H_1 ... H_{n-3}, applied backwards to the identity.
    let mut q = vec![0.0; n * n];
    for i in 0..n {
        q[i * n + i] = 1.0;
    }
    for k in (0..n.saturating_sub(2)).rev() {
        if !has_reflector[k] {
            continue;
        }
        let len = n - k - 1;
        let v = &z[k * n + k + 1..k * n + n];
        for c in k + 1..n {
            let col = &mut q[c * n + k + 1..c * n + n];
            let s = 2.0 * dot(v, col);
            if s != 0.0 {
                axpy(-s, v, col);
            }
        }
        debug_assert_eq!(v.len(), len);
    }
    (d, e, q)
}

/// Implicit QL with Wilkinson shifts on the tridiagonal `(d, e)`; rotations are accumulated into the
/// columns of the column-major `z` (`n x n`). On return `d` holds the eigenvalues (unsorted).
fn tridiagonal_ql(d: &mut [f64], e: &mut [f64], z: &mut [f64], n: usize) -> Result<()> {
    if n == 0 {
        return Ok(());
    }
    e[n - 1] = 0.0;
    for l in 0..n {
        let mut iter = 0usize;
        loop {
            // Find a negligible off-diagonal element at or after l.
            let mut m = l;
            while m + 1 < n {
                let dd = d[m].abs() + d[m + 1].abs();
                if e[m].abs() <= f64::EPSILON * dd {
                    break;
                }
                m += 1;
            }
            if m == l {
                break;
            }
            iter += 1;
            if iter > 60 {
                return Err(NumericalError::NotConverged {
                    stage: "dense symmetric eigensolver",
                    iterations: iter,
                    residual: e[l].abs(),
                }
                .into());
            }
            // Wilkinson shift from the leading 2x2 block.
            let mut g = (d[l + 1] - d[l]) / (2.0 * e[l]);
            let mut r = g.hypot(1.0);
            g = d[m] - d[l] + e[l] / (g + r.copysign(g));
            let (mut s, mut c, mut p) = (1.0f64, 1.0f64, 0.0f64);
            let mut deflated = false;
            let mut i = m;
            while i > l {
                i -= 1;
                let f = s * e[i];
                let b = c * e[i];
                r = f.hypot(g);
                e[i + 1] = r;
                if r == 0.0 {
                    // Underflow: split the matrix here and restart.
                    d[i + 1] -= p;
                    e[m] = 0.0;
                    deflated = true;
                    break;
                }
                s = f / r;
                c = g / r;
                g = d[i + 1] - p;
                r = (d[i] - g) * s + 2.0 * c * b;
                p = s * r;
                d[i + 1] = g + p;
                g = c * r - b;
                // Rotate columns i and i+1 of z.
                let (left, right) = z.split_at_mut((i + 1) * n);
                let zi = &mut left[i * n..];
                let zi1 = &mut right[..n];
                for k in 0..n {
                    let t = zi1[k];
                    zi1[k] = s * zi[k] + c * t;
                    zi[k] = c * zi[k] - s * t;
                }
            }
            if deflated {
                continue;
            }
            d[l] -= p;
            e[l] = g;
            e[m] = 0.0;
        }
    }
    Ok(())
}

/// All eigenpairs of the projected symmetric `n x n` matrix `a` (column-major; the lower triangle is read)
/// for the Lanczos iteration: faer's blocked Householder tridiagonalisation and divide-and-conquer
/// tridiagonal solver, run sequentially (`Par::Seq`, deterministic; same code natively and on wasm).
/// Returns `(values, vectors)` as [`symmetric_eigen`]: ascending, orthonormal columns.
fn projected_eigen(a: &[f64], n: usize) -> Result<(Vec<f64>, Vec<f64>)> {
    use faer::dyn_stack::{MemBuffer, MemStack};
    use faer::linalg::evd::{self_adjoint_evd, self_adjoint_evd_scratch, ComputeEigenvectors};
    if a.iter().any(|x| !x.is_finite()) {
        return Err(NumericalError::Diverged {
            stage: "dense symmetric eigensolver",
            message: "non-finite matrix entry".into(),
        }
        .into());
    }
    let mut values = vec![0.0; n];
    let mut vectors = vec![0.0; n * n];
    if n == 0 {
        return Ok((values, vectors));
    }
    let req = self_adjoint_evd_scratch::<f64>(n, ComputeEigenvectors::Yes, Par::Seq, Default::default());
    let mut mem = MemBuffer::try_new(req).map_err(|_| NumericalError::Diverged {
        stage: "dense symmetric eigensolver",
        message: "out of memory for the workspace".into(),
    })?;
    let res = self_adjoint_evd(
        MatRef::from_column_major_slice(a, n, n),
        faer::ColMut::from_slice_mut(&mut values).as_diagonal_mut(),
        Some(MatMut::from_column_major_slice_mut(&mut vectors, n, n)),
        Par::Seq,
        MemStack::new(&mut mem),
        Default::default(),
    );
    clear_upper_vector_state();
    if res.is_err() {
        // The divide-and-conquer path did not converge (not observed): fall back to implicit QL.
        return symmetric_eigen(a, n);
    }
    Ok((values, vectors))
}

// ---------------------------------------------------------------------------------------------------------
// Shift-invert Lanczos with full reorthogonalisation and thick restart.

/// DGKS threshold: reorthogonalise again when a pass keeps less than this fraction of the norm.
const DGKS_ETA: f64 = std::f64::consts::FRAC_1_SQRT_2;

/// Most deflated verification runs (each finds at least one missed pair or ends the search).
const MAX_DEFLATION_ROUNDS: usize = 32;

/// Largest `nev` eigenvalues `theta` of `Op = (S - sigma M)^-1 M` and their `M`-orthonormal eigenvectors,
/// by thick-restart Lanczos with full reorthogonalisation (see the module documentation).
///
/// After the first run has converged, a *deflated verification run* starts from a fresh random vector
/// `M`-orthogonal to the accepted vectors and looks for eigenvalues of the deflated operator above the
/// smallest accepted `theta`. A single-vector Krylov space holds only one direction of an exactly
/// degenerate eigenspace (mesh symmetries give multiplicities up to 5), so copies can be missed; such a
/// copy shows up in the verification run, is merged in, and the verification repeats until it finds
/// nothing above the cut.
///
/// `progress` receives stage `"eigensolver"` with the fraction of wanted pairs converged so far.
///
/// # Errors
/// [`Error::InvalidOption`] for `nev == 0`, `nev > n`, `n == 0`, a Krylov size `<= nev` (unless `= n`), or
/// a non-positive / non-finite tolerance; [`NumericalError::Diverged`] when the operator produces
/// non-finite values or a non-positive `M`-norm; [`NumericalError::NotConverged`] after `max_restarts`
/// restarts in one run (the residual reported is the worst relative residual estimate); errors of the
/// operator and [`Error::Cancelled`] are passed through.
pub fn lanczos_shift_invert<O: ShiftInvertOperator + ?Sized>(
    op: &O,
    opts: &LanczosOptions,
    progress: &Progress,
) -> Result<LanczosOutput> {
    let n = op.dim();
    let nev = opts.nev;
    if n == 0 {
        return Err(Error::InvalidOption { name: "k", message: "the problem is empty (n = 0)".into() });
    }
    if nev == 0 || nev > n {
        return Err(Error::InvalidOption { name: "k", message: format!("k = {nev}, must be in 1..={n}") });
    }
    if !(opts.tolerance.is_finite() && opts.tolerance > 0.0) {
        return Err(Error::InvalidOption {
            name: "tolerance",
            message: format!("{} (must be positive and finite)", opts.tolerance),
        });
    }
    let m = opts.krylov_dim.unwrap_or((2 * nev + 20).max(nev + 40)).min(n);
    if m <= nev && m < n {
        return Err(Error::InvalidOption {
            name: "krylov_dim",
            message: format!("{m} must exceed k = {nev} (or equal n = {n})"),
        });
    }
    let mut rng = SplitMix64(opts.seed);
    let mut stats = RunStats::default();
    if let Some((mb, keep)) = block_layout(n, nev, m) {
        let out = block_run(op, nev, mb, keep, opts, &mut rng, &mut stats, progress)?;
        progress.report("eigensolver", 1.0)?;
        return Ok(LanczosOutput {
            theta: out.theta,
            vectors: out.vectors,
            residual_estimates: out.residual_estimates,
            restarts: stats.restarts,
            operator_applications: stats.applications,
            krylov_dim: mb,
            deflation_rounds: 0,
        });
    }
    let first = thick_restart_run(op, &[], 0, nev, m, opts, &mut rng, &mut stats, progress, (0.0, 0.9))?;
    let mut theta = first.theta;
    let mut vectors = first.vectors;
    let mut resid = first.residual_estimates;
    drop(first.basis);
    let mut deflation_rounds = 0;
    // Deflated verification: look for missed eigenpairs above the cut.
    while n > nev && deflation_rounds < MAX_DEFLATION_ROUNDS {
        deflation_rounds += 1;
        let nlock = theta.len();
        let room = n - nlock;
        let nev2 = 4.min(room);
        let m2 = (2 * nev2 + 20).min(room);
        let cut = theta[nev - 1];
        let above = |th: &[f64]| th.iter().take_while(|&&t| t > cut * (1.0 + 1e-9)).count();
        // Detection at a loose tolerance: Ritz values are lower bounds of the deflated operator's
        // eigenvalues, so any Ritz value above the cut proves a missed pair; absence is accepted once the
        // top Ritz values have converged to 1e-6.
        let loose = LanczosOptions { tolerance: opts.tolerance.max(1e-6), ..opts.clone() };
        let probe = thick_restart_run(op, &vectors, nlock, nev2, m2, &loose, &mut rng, &mut stats, progress, (0.9, 0.09))?;
        if above(&probe.theta) == 0 {
            break;
        }
        drop(probe);
        // Something was missed: compute it at the requested tolerance.
        let extra = thick_restart_run(op, &vectors, nlock, nev2, m2, opts, &mut rng, &mut stats, progress, (0.9, 0.09))?;
        let found = above(&extra.theta);
        if found == 0 {
            break;
        }
        // Merge: accepted and new vectors are M-orthogonal; keep the nev largest theta.
        let mut all: Vec<(f64, usize)> = theta.iter().copied().enumerate().map(|(i, t)| (t, i)).collect();
        all.extend(extra.theta[..found].iter().enumerate().map(|(i, &t)| (t, nlock + i)));
        all.sort_by(|a, b| b.0.total_cmp(&a.0));
        all.truncate(nev);
        let mut nv = vec![0.0; n * nev];
        let mut nt = Vec::with_capacity(nev);
        let mut nr = Vec::with_capacity(nev);
        for (dst, &(t, src)) in all.iter().enumerate() {
            let (col, r) = if src < nlock {
                (&vectors[src * n..(src + 1) * n], resid[src])
            } else {
                let i = src - nlock;
                (&extra.vectors[i * n..(i + 1) * n], extra.residual_estimates[i])
            };
            nv[dst * n..(dst + 1) * n].copy_from_slice(col);
            nt.push(t);
            nr.push(r);
        }
        theta = nt;
        vectors = nv;
        resid = nr;
    }
    progress.report("eigensolver", 1.0)?;
    Ok(LanczosOutput {
        theta,
        vectors,
        residual_estimates: resid,
        restarts: stats.restarts,
        operator_applications: stats.applications,
        krylov_dim: m,
        deflation_rounds,
    })
}

#[derive(Default)]
struct RunStats {
    restarts: usize,
    applications: usize,
}

struct RunOutput {
    theta: Vec<f64>,
    vectors: Vec<f64>,
    residual_estimates: Vec<f64>,
    basis: Vec<f64>,
}

/// One thick-restart Lanczos run for the `nev` largest `theta` of `Op` deflated by the `nlock` locked
/// `M`-orthonormal columns `locked` (column-major `n x nlock`), with Krylov size `m <= n - nlock`.
#[allow(clippy::too_many_arguments)]
fn thick_restart_run<O: ShiftInvertOperator + ?Sized>(
    op: &O,
    locked: &[f64],
    nlock: usize,
    nev: usize,
    m: usize,
    opts: &LanczosOptions,
    rng: &mut SplitMix64,
    stats: &mut RunStats,
    progress: &Progress,
    (progress_base, progress_span): (f64, f64),
) -> Result<RunOutput> {
    let n = op.dim();
    let diverged = |msg: &str| -> Error {
        NumericalError::Diverged { stage: "eigensolver", message: msg.to_string() }.into()
    };
    // Columns 0..nlock: locked vectors; nlock..nlock+m+1: the active basis (v_0 .. v_m).
    let total = nlock + m + 1;
    let mut v = vec![0.0; n * total];
    v[..n * nlock].copy_from_slice(&locked[..n * nlock]);
    let mut h = vec![0.0; m * m];
    let mut mv = vec![0.0; n];
    let mut w = vec![0.0; n];
    let mut mw = vec![0.0; n];
    let mut coef = vec![0.0; total];
    let mut scale = 0.0f64; // running estimate of ||Op||_M (largest alpha seen)
    let col = |j: usize| (nlock + j) * n..(nlock + j + 1) * n;

    // Start vector: random, mapped once through Op, deflated, M-normalised.
    for x in w.iter_mut() {
        *x = rng.next_signed();
    }
    op.mass_mul(&w, &mut mv);
    w.copy_from_slice(&mv);
    op.shifted_solve_in_place(&mut w)?;
    stats.applications += 1;
    for _ in 0..if nlock > 0 { 2 } else { 0 } {
        op.mass_mul(&w, &mut mw);
        basis_tmul(&v, n, nlock, &mw, &mut coef);
        basis_sub(&v, n, nlock, &coef, &mut w);
    }
    op.mass_mul(&w, &mut mw);
    let nrm = dot(&w, &mw);
    if !(nrm.is_finite() && nrm > 0.0) {
        return Err(diverged("start vector has no positive M-norm (is S - sigma M positive definite?)"));
    }
    let inv = 1.0 / nrm.sqrt();
    for (dst, x) in v[col(0)].iter_mut().zip(&w) {
        *dst = x * inv;
    }

    let mut j0 = 0usize; // first step of the current cycle (= number of kept Ritz vectors)
    let mut restarts = 0usize;
    let mut exhausted = false;
    let mut nconv_prev = 0usize;
    loop {
        let mut beta_m = 0.0;
        let mut size = m; // basis size of this cycle (smaller only when the space is exhausted)
        for j in j0..m {
            op.mass_mul(&v[col(j)], &mut mv);
            w.copy_from_slice(&mv);
            op.shifted_solve_in_place(&mut w)?;
            stats.applications += 1;
            if w.iter().any(|x| !x.is_finite()) {
                return Err(diverged("shifted solve produced non-finite values"));
            }
            let mut alpha = dot(&w, &mv);
            scale = scale.max(alpha.abs());
            // Known couplings: the arrow after a restart, or beta_j of the recurrence.
            if j == j0 {
                for i in 0..j {
                    let hij = h[j * m + i];
                    if hij != 0.0 {
                        axpy(-hij, &v[col(i)], &mut w);
                    }
                }
            } else {
                let b = h[j * m + j - 1];
                axpy(-b, &v[col(j - 1)], &mut w);
            }
            axpy(-alpha, &v[col(j)], &mut w);
            // Full reorthogonalisation against locked + active columns (classical GS, DGKS repeat).
            let upto = nlock + j + 1;
            op.mass_mul(&w, &mut mw);
            let mut nrm0 = dot(&w, &mw).max(0.0).sqrt();
            let mut nrm = nrm0;
            // `orthogonal` once a pass kept most of the norm; if three passes keep cancelling, what is
            // left is rounding noise and is treated as a breakdown below.
            let mut orthogonal = false;
            for _pass in 0..3 {
                basis_tmul(&v, n, upto, &mw, &mut coef);
                basis_sub(&v, n, upto, &coef, &mut w);
                alpha += coef[nlock + j];
                op.mass_mul(&w, &mut mw);
                nrm = dot(&w, &mw).max(0.0).sqrt();
                if nrm > DGKS_ETA * nrm0 {
                    orthogonal = true;
                    break;
                }
                nrm0 = nrm;
            }
            h[j * m + j] = alpha;
            let breakdown = !orthogonal || !(nrm > 100.0 * f64::EPSILON * scale);
            let next = j + 1;
            let mut beta = nrm;
            if breakdown {
                // Invariant subspace: continue with a random direction (coupling 0), if any is left.
                beta = 0.0;
                let (head, tail) = v.split_at_mut((nlock + next) * n);
                if nlock + next >= n || !random_orthonormal(op, head, &mut tail[..n], n, rng, &mut w, &mut mw, &mut coef)
                {
                    exhausted = true;
                    tail[..n].iter_mut().for_each(|x| *x = 0.0);
                }
            } else {
                let inv = 1.0 / nrm;
                for (dst, x) in v[col(next)].iter_mut().zip(&w) {
                    *dst = x * inv;
                }
            }
            if next < m {
                h[next * m + j] = beta;
                h[j * m + next] = beta;
            } else {
                beta_m = beta;
            }
            if j % 16 == 0 {
                let f = (nconv_prev as f64 + (nev - nconv_prev) as f64 * (next - j0) as f64 / (m - j0) as f64)
                    / nev as f64;
                progress.report("eigensolver", progress_base + progress_span * f)?;
            }
            if exhausted {
                size = next;
                break;
            }
        }
        if size < nev {
            return Err(diverged(&format!("invariant subspace of dimension {size} < k = {nev}")));
        }

        // Ritz pairs of H (size x size), descending.
        let hs: Vec<f64> = if size == m {
            h.clone()
        } else {
            (0..size).flat_map(|c| h[c * m..c * m + size].iter().copied()).collect()
        };
        let (vals, vecs) = projected_eigen(&hs, size)?;
        let order: Vec<usize> = (0..size).rev().collect();
        let resid: Vec<f64> = order.iter().map(|&c| (beta_m * vecs[c * size + size - 1]).abs()).collect();
        let theta: Vec<f64> = order.iter().map(|&c| vals[c]).collect();
        let rel = |i: usize| resid[i] / theta[i].abs().max(f64::MIN_POSITIVE);
        let nconv = (0..nev).filter(|&i| rel(i) <= opts.tolerance).count();
        let worst = (0..nev).map(rel).fold(0.0, f64::max);
        nconv_prev = nconv;
        progress.report("eigensolver", progress_base + progress_span * nconv as f64 / nev as f64)?;
        if nconv == nev || exhausted {
            let mut y = vec![0.0; size * nev];
            for (dst, &c) in order.iter().take(nev).enumerate() {
                y[dst * size..(dst + 1) * size].copy_from_slice(&vecs[c * size..(c + 1) * size]);
            }
            let mut x = vec![0.0; n * nev];
            dense_product(
                MatMut::from_column_major_slice_mut(&mut x, n, nev),
                Accum::Replace,
                MatRef::from_column_major_slice(&v[nlock * n..(nlock + size) * n], n, size),
                MatRef::from_column_major_slice(&y, size, nev),
                1.0,
            );
            stats.restarts += restarts;
            return Ok(RunOutput {
                theta: theta[..nev].to_vec(),
                vectors: x,
                residual_estimates: (0..nev).map(rel).collect(),
                basis: v,
            });
        }
        if restarts >= opts.max_restarts {
            return Err(NumericalError::NotConverged { stage: "eigensolver", iterations: restarts, residual: worst }
                .into());
        }
        restarts += 1;

        // Thick restart: keep the best `keep` Ritz vectors and the residual direction.
        let keep = (nev + (m - nev) / 2).min(m - 1);
        let mut y = vec![0.0; m * keep];
        for (dst, &c) in order.iter().take(keep).enumerate() {
            y[dst * m..(dst + 1) * m].copy_from_slice(&vecs[c * m..(c + 1) * m]);
        }
        restart_basis(&mut v[nlock * n..], n, m, &y, keep);
        let (head, tail) = v.split_at_mut((nlock + m) * n);
        head[(nlock + keep) * n..(nlock + keep + 1) * n].copy_from_slice(&tail[..n]);
        h.iter_mut().for_each(|x| *x = 0.0);
        for i in 0..keep {
            h[i * m + i] = theta[i];
            let s = beta_m * y[i * m + m - 1];
            h[keep * m + i] = s;
            h[i * m + keep] = s;
        }
        j0 = keep;
    }
}

/// `V[:, 0..keep] <- V[:, 0..m] Y` in row blocks (bounded scratch); `v` is column-major with `n` rows.
fn restart_basis(v: &mut [f64], n: usize, m: usize, y: &[f64], keep: usize) {
    const BLOCK: usize = 512;
    let mut tmp = vec![0.0; BLOCK.min(n) * keep];
    let ym = MatRef::from_column_major_slice(y, m, keep);
    let mut r0 = 0;
    while r0 < n {
        let rows = BLOCK.min(n - r0);
        {
            let lhs = MatRef::from_column_major_slice_with_stride(&v[r0..(m - 1) * n + r0 + rows], rows, m, n);
            let dst = MatMut::from_column_major_slice_mut(&mut tmp[..rows * keep], rows, keep);
            dense_product(dst, Accum::Replace, lhs, ym, 1.0);
        }
        for c in 0..keep {
            v[c * n + r0..c * n + r0 + rows].copy_from_slice(&tmp[c * rows..(c + 1) * rows]);
        }
        r0 += rows;
    }
}

/// Writes into `out` a random vector `M`-orthonormalised against all columns of `basis` (column-major,
/// `n` rows). Returns false when nothing independent is left.
#[allow(clippy::too_many_arguments)]
fn random_orthonormal<O: ShiftInvertOperator + ?Sized>(
    op: &O,
    basis: &[f64],
    out: &mut [f64],
    n: usize,
    rng: &mut SplitMix64,
    w: &mut [f64],
    mw: &mut [f64],
    coef: &mut [f64],
) -> bool {
    let cols = basis.len() / n;
    for x in w.iter_mut() {
        *x = rng.next_signed();
    }
    op.mass_mul(w, mw);
    let nrm_start = dot(w, mw).max(0.0).sqrt();
    for _ in 0..2 {
        basis_tmul(basis, n, cols, mw, coef);
        basis_sub(basis, n, cols, coef, w);
        op.mass_mul(w, mw);
    }
    let nrm = dot(w, mw).max(0.0).sqrt();
    if !(nrm > 1e-8 * nrm_start) {
        return false;
    }
    let inv = 1.0 / nrm;
    for (dst, x) in out.iter_mut().zip(w.iter()) {
        *dst = x * inv;
    }
    true
}

// ---------------------------------------------------------------------------------------------------------
// Block thick-restart Lanczos.

/// Block size of the block Lanczos path: exact eigenvalue multiplicities up to this are found without a
/// verification run (mesh symmetries give up to 5: the icosahedral group's largest irreducible
/// representation).
pub const LANCZOS_BLOCK: usize = 6;

/// Block layout for a run with `nev` wanted and nominal Krylov size `m` on an `n`-dimensional space:
/// `Some((m_b, keep))` with `m_b` (a multiple of [`LANCZOS_BLOCK`], at least `m`) and the number of Ritz
/// vectors kept at restart (a multiple of the block, `nev <= keep <= m_b - block`), or `None` when the
/// problem is too small for the block path (`m_b + block > n`).
fn block_layout(n: usize, nev: usize, m: usize) -> Option<(usize, usize)> {
    let b = LANCZOS_BLOCK;
    let mb = m.div_ceil(b) * b;
    if mb + b > n || mb < nev + b {
        return None;
    }
    let mut keep = (nev + (mb - nev) / 2) / b * b;
    if keep < nev {
        keep = nev.div_ceil(b) * b;
    }
    if keep + b > mb {
        return None;
    }
    Some((mb, keep))
}

/// `C = V^T X` for the first `cols` columns of the column-major basis `v` (`n` rows) and the block `x`
/// (`n x LANCZOS_BLOCK`); `c` is column-major `cols x LANCZOS_BLOCK`. Row panels of [`GS_PANEL`] rows keep
/// the panel of `X` and of the current basis column in L1 cache while the basis streams through once;
/// within a panel each dot product uses eight lane accumulators (the loop vectorises), reduced pairwise
/// and added to `C` in panel order. Sequential and deterministic.
fn block_tmul_generic(v: &[f64], n: usize, cols: usize, x: &[f64], c: &mut [f64]) {
    const B: usize = LANCZOS_BLOCK;
    const L: usize = 8;
    c[..cols * B].iter_mut().for_each(|t| *t = 0.0);
    let mut r0 = 0;
    while r0 < n {
        let rows = GS_PANEL.min(n - r0);
        let full = rows / L * L;
        for j in 0..cols {
            let vj = &v[j * n + r0..j * n + r0 + rows];
            for q in 0..B {
                let xq = &x[q * n + r0..q * n + r0 + rows];
                let mut a = [0.0f64; L];
                for (vv, xx) in vj[..full].chunks_exact(L).zip(xq[..full].chunks_exact(L)) {
                    for l in 0..L {
                        a[l] += vv[l] * xx[l];
                    }
                }
                let mut t = ((a[0] + a[4]) + (a[1] + a[5])) + ((a[2] + a[6]) + (a[3] + a[7]));
                for rr in full..rows {
                    t += vj[rr] * xq[rr];
                }
                c[q * cols + j] += t;
            }
        }
        r0 += rows;
    }
}

/// Row panel height of the block Gram–Schmidt kernels: `LANCZOS_BLOCK x GS_PANEL` doubles (24 KB) of the
/// block stay in L1 cache while the basis streams through.
const GS_PANEL: usize = 512;

/// `X -= V C` for the first `cols` columns of `v` and `c` column-major `cols x LANCZOS_BLOCK`, in row
/// panels so the block of `X` stays in L1 cache while the basis streams through once.
fn block_sub_generic(v: &[f64], n: usize, cols: usize, c: &[f64], x: &mut [f64]) {
    const B: usize = LANCZOS_BLOCK;
    const P: usize = 256;
    let mut r0 = 0;
    while r0 < n {
        let rows = P.min(n - r0);
        let mut panel = [[0.0f64; P]; B];
        for (q, pq) in panel.iter_mut().enumerate() {
            pq[..rows].copy_from_slice(&x[q * n + r0..q * n + r0 + rows]);
        }
        for j in 0..cols {
            let vj = &v[j * n + r0..j * n + r0 + rows];
            for (q, pq) in panel.iter_mut().enumerate() {
                let cq = c[q * cols + j];
                for (p, vv) in pq[..rows].iter_mut().zip(vj) {
                    *p -= cq * vv;
                }
            }
        }
        for (q, pq) in panel.iter().enumerate() {
            x[q * n + r0..q * n + r0 + rows].copy_from_slice(&pq[..rows]);
        }
        r0 += rows;
    }
}

/// AVX (256-bit) versions of the block kernels on x86-64, selected at run time (natively only; wasm and
/// other targets use the generic code). They perform exactly the generic kernels' operations in the same
/// order (the eight accumulator lanes of [`block_tmul_generic`] are two 4-lane registers, reduced in the
/// same pairing; no fused multiply-add), so every path gives bitwise identical results.
#[cfg(target_arch = "x86_64")]
mod simd {
    use super::{GS_PANEL, LANCZOS_BLOCK as B};
    use std::arch::x86_64::*;

    /// [`super::block_tmul_generic`] with explicit 4-lane vectors.
    ///
    /// # Safety
    /// The CPU must support AVX; slices as in the generic kernel (`v`: `n x cols`, `x`: `n x B`,
    /// `c`: `cols x B`).
    #[target_feature(enable = "avx")]
    pub(super) unsafe fn block_tmul(v: &[f64], n: usize, cols: usize, x: &[f64], c: &mut [f64]) {
        assert!(v.len() >= n * cols && x.len() >= n * B && c.len() >= cols * B);
        c[..cols * B].iter_mut().for_each(|t| *t = 0.0);
        let mut r0 = 0;
        while r0 < n {
            let rows = GS_PANEL.min(n - r0);
            let full = rows / 8 * 8;
            let xs: [&[f64]; B] = std::array::from_fn(|q| &x[q * n + r0..q * n + r0 + rows]);
            for j in 0..cols {
                let vj = &v[j * n + r0..j * n + r0 + rows];
                let vp = vj.as_ptr();
                let mut lo = [_mm256_setzero_pd(); B];
                let mut hi = [_mm256_setzero_pd(); B];
                let mut r = 0;
                while r < full {
                    // SAFETY: r + 8 <= full <= rows, the length of vj and of every xs[q].
                    unsafe {
                        let v0 = _mm256_loadu_pd(vp.add(r));
                        let v1 = _mm256_loadu_pd(vp.add(r + 4));
                        for q in 0..B {
                            let xq = xs[q].as_ptr();
                            lo[q] = _mm256_add_pd(lo[q], _mm256_mul_pd(v0, _mm256_loadu_pd(xq.add(r))));
                            hi[q] = _mm256_add_pd(hi[q], _mm256_mul_pd(v1, _mm256_loadu_pd(xq.add(r + 4))));
                        }
                    }
                    r += 8;
                }
                for q in 0..B {
                    // Lanes (a0 + a4, a1 + a5, a2 + a6, a3 + a7), then the generic pairing.
                    let mut a = [0.0f64; 4];
                    // SAFETY: `a` holds 4 doubles.
                    unsafe { _mm256_storeu_pd(a.as_mut_ptr(), _mm256_add_pd(lo[q], hi[q])) };
                    let mut t = (a[0] + a[1]) + (a[2] + a[3]);
                    for rr in full..rows {
                        t += vj[rr] * xs[q][rr];
                    }
                    c[q * cols + j] += t;
                }
            }
            r0 += rows;
        }
    }

    /// [`super::block_sub_generic`] with explicit 4-lane vectors, two basis columns per sweep over the
    /// panel (each entry still subtracts column `j` before column `j + 1`).
    ///
    /// # Safety
    /// The CPU must support AVX; slices as in the generic kernel.
    #[target_feature(enable = "avx")]
    pub(super) unsafe fn block_sub(v: &[f64], n: usize, cols: usize, c: &[f64], x: &mut [f64]) {
        assert!(v.len() >= n * cols && x.len() >= n * B && c.len() >= cols * B);
        let mut r0 = 0;
        while r0 < n {
            let rows = GS_PANEL.min(n - r0);
            let full = rows / 4 * 4;
            let base = x.as_mut_ptr();
            // SAFETY: q * n + r0 + rows <= n * B = x.len() (asserted), so the pointers stay in bounds.
            let xp: [*mut f64; B] = std::array::from_fn(|q| unsafe { base.add(q * n + r0) });
            let mut j = 0;
            while j + 2 <= cols {
                let v0 = &v[j * n + r0..j * n + r0 + rows];
                let v1 = &v[(j + 1) * n + r0..(j + 1) * n + r0 + rows];
                let c0: [__m256d; B] = std::array::from_fn(|q| _mm256_set1_pd(c[q * cols + j]));
                let c1: [__m256d; B] = std::array::from_fn(|q| _mm256_set1_pd(c[q * cols + j + 1]));
                let mut r = 0;
                while r < full {
                    // SAFETY: r + 4 <= full <= rows: within v0, v1 and every panel column of x.
                    unsafe {
                        let a0 = _mm256_loadu_pd(v0.as_ptr().add(r));
                        let a1 = _mm256_loadu_pd(v1.as_ptr().add(r));
                        for q in 0..B {
                            let p = xp[q].add(r);
                            let t = _mm256_sub_pd(_mm256_loadu_pd(p), _mm256_mul_pd(c0[q], a0));
                            _mm256_storeu_pd(p, _mm256_sub_pd(t, _mm256_mul_pd(c1[q], a1)));
                        }
                    }
                    r += 4;
                }
                for rr in full..rows {
                    for q in 0..B {
                        // SAFETY: rr < rows.
                        unsafe {
                            let p = xp[q].add(rr);
                            *p -= c[q * cols + j] * v0[rr];
                            *p -= c[q * cols + j + 1] * v1[rr];
                        }
                    }
                }
                j += 2;
            }
            if j < cols {
                let v0 = &v[j * n + r0..j * n + r0 + rows];
                for q in 0..B {
                    let cq = c[q * cols + j];
                    for (rr, vv) in v0.iter().enumerate() {
                        // SAFETY: rr < rows.
                        unsafe { *xp[q].add(rr) -= cq * vv };
                    }
                }
            }
            r0 += rows;
        }
    }
}

/// `C = V^T X` (see [`block_tmul_generic`]), AVX when the CPU has it.
fn block_tmul(v: &[f64], n: usize, cols: usize, x: &[f64], c: &mut [f64]) {
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx") {
        // SAFETY: AVX is available (checked at run time).
        return unsafe { simd::block_tmul(v, n, cols, x, c) };
    }
    block_tmul_generic(v, n, cols, x, c)
}

/// `X -= V C` (see [`block_sub_generic`]), AVX when the CPU has it.
fn block_sub(v: &[f64], n: usize, cols: usize, c: &[f64], x: &mut [f64]) {
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx") {
        // SAFETY: AVX is available (checked at run time).
        return unsafe { simd::block_sub(v, n, cols, c, x) };
    }
    block_sub_generic(v, n, cols, c, x)
}

/// `M`-orthonormalises the `b` columns of `w` (column-major `n x b`, already `M`-orthogonal to the first
/// `cols` columns of `v`) into columns `cols..cols + b` of `v`, and writes their `M` products into `mq`
/// (`n x b`); returns `B` (column-major `b x b`, upper triangular) with `W = Q B`. `mw` must hold `M W` on
/// entry (it is overwritten). Columns that are (numerically) dependent get a zero diagonal in `B` and are
/// replaced by random directions `M`-orthogonal to everything before them.
///
/// The `M` products follow the Gram–Schmidt updates linearly (`M x -= c M q_l`), which is exact up to
/// rounding while a pass keeps more than `1/sqrt 2` of the norm; after a pass that cancelled more, `M x`
/// is recomputed from `x` before it is used again.
#[allow(clippy::too_many_arguments)]
fn orthonormalize_block<O: ShiftInvertOperator + ?Sized>(
    op: &O,
    v: &mut [f64],
    n: usize,
    cols: usize,
    w: &mut [f64],
    mw: &mut [f64],
    mq: &mut [f64],
    coef: &mut [f64],
    rng: &mut SplitMix64,
    scale: f64,
) -> Result<Vec<f64>> {
    let b = LANCZOS_BLOCK;
    let mut bm = vec![0.0; b * b];
    let mut tmp = vec![0.0; n];
    let mut tmp2 = vec![0.0; n];
    for q in 0..b {
        let x = &mut w[q * n..(q + 1) * n];
        let mx = &mut mw[q * n..(q + 1) * n];
        let mut nrm0 = dot(x, mx).max(0.0).sqrt();
        let mut nrm = nrm0;
        let mut orthogonal = false;
        let (head, tail) = v.split_at_mut((cols + q) * n);
        let (mq_head, mq_tail) = mq.split_at_mut(q * n);
        for pass in 0..3 {
            if pass == 0 {
                // Against the earlier columns of this block only (the rest of the basis is done).
                for l in 0..q {
                    let ql = &head[(cols + l) * n..(cols + l + 1) * n];
                    let c = dot(ql, mx);
                    bm[q * b + l] += c;
                    axpy(-c, ql, x);
                    axpy(-c, &mq_head[l * n..(l + 1) * n], mx);
                }
            } else {
                // Cancellation: against the whole basis so far.
                let all = cols + q;
                basis_tmul(head, n, all, mx, coef);
                basis_sub(head, n, all, coef, x);
                for l in 0..q {
                    bm[q * b + l] += coef[cols + l];
                }
                op.mass_mul(x, mx);
            }
            nrm = dot(x, mx).max(0.0).sqrt();
            if nrm > DGKS_ETA * nrm0 {
                orthogonal = true;
                break;
            }
            if pass == 0 && q > 0 {
                // The linear update of M x lost accuracy with the cancellation: recompute it.
                op.mass_mul(x, mx);
                nrm = dot(x, mx).max(0.0).sqrt();
            }
            nrm0 = nrm;
        }
        let dst = &mut tail[..n];
        let mdst = &mut mq_tail[..n];
        if orthogonal && nrm > 100.0 * f64::EPSILON * scale {
            bm[q * b + q] = nrm;
            let inv = 1.0 / nrm;
            for (d, t) in dst.iter_mut().zip(x.iter()) {
                *d = t * inv;
            }
            for (d, t) in mdst.iter_mut().zip(mx.iter()) {
                *d = t * inv;
            }
        } else {
            // Breakdown in this column: continue with a random direction (coupling 0).
            bm[q * b + q] = 0.0;
            if !random_orthonormal(op, head, dst, n, rng, &mut tmp, &mut tmp2, coef) {
                return Err(NumericalError::Diverged {
                    stage: "eigensolver",
                    message: "block Lanczos: no independent direction left".into(),
                }
                .into());
            }
            op.mass_mul(dst, mdst);
        }
    }
    Ok(bm)
}

/// Thick-restart block Lanczos (block size [`LANCZOS_BLOCK`]) for the `nev` largest `theta` of `Op`, with
/// Krylov size `m` and `keep` Ritz vectors kept at restart (from [`block_layout`]).
///
/// Each step applies `Op` to a block of `b` vectors (one multi-right-hand-side solve of the kept `M V_j`),
/// orthogonalises the result against the previous two blocks (local pass) and then against the whole basis
/// by block classical Gram–Schmidt, repeated while a column loses more than `1 - 1/sqrt 2` of its `M`-norm
/// (matrix–matrix kernels: the basis is read twice per block pass instead of twice per vector), and
/// `M`-orthonormalises it within the block, keeping `M Q` for the next step. The projected matrix `H = V^T M Op V` is filled from the Gram–Schmidt coefficients, so after a
/// restart its "arrow" structure needs no special case. With `Op V = V H + Q B E^T` (`Q` the next block),
/// the Ritz pair `(theta, y)` has residual `||Op x - theta x||_M = ||B y_last||_2`.
#[allow(clippy::too_many_arguments)]
fn block_run<O: ShiftInvertOperator + ?Sized>(
    op: &O,
    nev: usize,
    m: usize,
    keep: usize,
    opts: &LanczosOptions,
    rng: &mut SplitMix64,
    stats: &mut RunStats,
    progress: &Progress,
) -> Result<RunOutput> {
    let n = op.dim();
    let b = LANCZOS_BLOCK;
    let diverged = |msg: &str| -> Error {
        NumericalError::Diverged { stage: "eigensolver", message: msg.to_string() }.into()
    };
    let cap = m + b;
    let mut v = vec![0.0; n * cap];
    let mut h = vec![0.0; m * m];
    let mut w = vec![0.0; n * b];
    let mut mw = vec![0.0; n * b];
    let mut coef = vec![0.0; cap * b];
    let mut ctot = vec![0.0; cap * b];
    let mut scale = 0.0f64;
    // `M V` of the previous and the current block, `[M V_{j-1} | M V_j]` (n x 2b), kept from the
    // orthonormalisation so that neither the operator input nor the local pass needs a mass product.
    let mut mvb = vec![0.0; n * 2 * b];

    // Start block: random, mapped once through Op, M-orthonormalised.
    for x in w.iter_mut() {
        *x = rng.next_signed();
    }
    op.mass_mul_columns(&w, &mut mw, b);
    w.copy_from_slice(&mw);
    op.shifted_solve_columns_in_place(&mut w, b)?;
    stats.applications += b;
    if w.iter().any(|x| !x.is_finite()) {
        return Err(diverged("shifted solve produced non-finite values"));
    }
    let start_scale = {
        op.mass_mul_columns(&w, &mut mw, b);
        (0..b).map(|q| dot(&w[q * n..(q + 1) * n], &mw[q * n..(q + 1) * n])).fold(0.0, f64::max).sqrt()
    };
    if !(start_scale.is_finite() && start_scale > 0.0) {
        return Err(diverged("start block has no positive M-norm (is S - sigma M positive definite?)"));
    }
    orthonormalize_block(op, &mut v, n, 0, &mut w, &mut mw, &mut mvb[b * n..], &mut coef, rng, start_scale)?;

    let mut j0 = 0usize;
    let mut restarts = 0usize;
    let mut nconv_prev = 0usize;
    loop {
        let mut blast = vec![0.0; b * b];
        let mut j = j0;
        while j < m {
            // W = Op V_j = (S - sigma M)^-1 (M V_j).
            w.copy_from_slice(&mvb[b * n..]);
            op.shifted_solve_columns_in_place(&mut w, b)?;
            stats.applications += b;
            if w.iter().any(|x| !x.is_finite()) {
                return Err(diverged("shifted solve produced non-finite values"));
            }
            // Block classical Gram-Schmidt against columns 0..j+b.
            let cols = j + b;
            ctot[..cols * b].iter_mut().for_each(|x| *x = 0.0);
            // Pass 0 is local (the block recurrence couples V_j only to V_{j-1}, V_j; its coefficients are
            // (M V)^T W from the kept products), or full right after a restart (the arrow couples to all
            // kept vectors); then full passes until no column lost more than 1 - 1/sqrt 2 of its M-norm
            // (DGKS), at most three.
            if j == j0 {
                op.mass_mul_columns(&w, &mut mw, b);
                block_tmul(&v, n, cols, &mw, &mut coef);
                block_sub(&v, n, cols, &coef, &mut w);
                ctot[..cols * b].copy_from_slice(&coef[..cols * b]);
            } else {
                let lo = j - b;
                block_tmul(&mvb, n, 2 * b, &w, &mut coef);
                block_sub(&v[lo * n..], n, 2 * b, &coef, &mut w);
                for q in 0..b {
                    for r in 0..2 * b {
                        ctot[q * cols + lo + r] = coef[q * 2 * b + r];
                    }
                }
            }
            op.mass_mul_columns(&w, &mut mw, b);
            let mut norms: Vec<f64> = (0..b).map(|q| dot(&w[q * n..(q + 1) * n], &mw[q * n..(q + 1) * n])).collect();
            for _pass in 1..4 {
                block_tmul(&v, n, cols, &mw, &mut coef);
                block_sub(&v, n, cols, &coef, &mut w);
                for q in 0..b {
                    for r in 0..cols {
                        ctot[q * cols + r] += coef[q * cols + r];
                    }
                }
                op.mass_mul_columns(&w, &mut mw, b);
                let new: Vec<f64> = (0..b).map(|q| dot(&w[q * n..(q + 1) * n], &mw[q * n..(q + 1) * n])).collect();
                let kept = new.iter().zip(&norms).all(|(a, b0)| *a > DGKS_ETA * DGKS_ETA * *b0);
                norms = new;
                if kept {
                    break;
                }
            }
            for q in 0..b {
                h[(j + q) * m..(j + q) * m + cols].copy_from_slice(&ctot[q * cols..(q + 1) * cols]);
                scale = scale.max(ctot[q * cols + j + q].abs());
            }
            mvb.copy_within(b * n.., 0);
            let bm = orthonormalize_block(op, &mut v, n, cols, &mut w, &mut mw, &mut mvb[b * n..], &mut coef, rng, scale)?;
            if cols < m {
                for q in 0..b {
                    h[(j + q) * m + cols..(j + q) * m + cols + b].copy_from_slice(&bm[q * b..(q + 1) * b]);
                }
            } else {
                blast = bm;
            }
            j += b;
            let f = (nconv_prev as f64 + (nev - nconv_prev) as f64 * (j - j0) as f64 / (m - j0) as f64) / nev as f64;
            progress.report("eigensolver", 0.99 * f)?;
        }

        // Ritz pairs of the symmetrised H, descending.
        let mut hs = vec![0.0; m * m];
        for c in 0..m {
            for r in 0..m {
                hs[c * m + r] = 0.5 * (h[c * m + r] + h[r * m + c]);
            }
        }
        let (vals, vecs) = projected_eigen(&hs, m)?;
        let order: Vec<usize> = (0..m).rev().collect();
        // Residual coupling s_i = B y_i[m-b..m] (b entries per Ritz vector).
        let coupling = |c: usize| -> Vec<f64> {
            let yl = &vecs[c * m + m - b..(c + 1) * m];
            (0..b).map(|r| (0..b).map(|q| blast[q * b + r] * yl[q]).sum::<f64>()).collect()
        };
        let theta: Vec<f64> = order.iter().map(|&c| vals[c]).collect();
        let resid: Vec<f64> = order.iter().map(|&c| coupling(c).iter().map(|x| x * x).sum::<f64>().sqrt()).collect();
        let rel = |i: usize| resid[i] / theta[i].abs().max(f64::MIN_POSITIVE);
        let nconv = (0..nev).filter(|&i| rel(i) <= opts.tolerance).count();
        let worst = (0..nev).map(rel).fold(0.0, f64::max);
        nconv_prev = nconv;
        progress.report("eigensolver", 0.99 * nconv as f64 / nev as f64)?;
        if nconv == nev {
            let mut y = vec![0.0; m * nev];
            for (dst, &c) in order.iter().take(nev).enumerate() {
                y[dst * m..(dst + 1) * m].copy_from_slice(&vecs[c * m..(c + 1) * m]);
            }
            let mut x = vec![0.0; n * nev];
            dense_product(
                MatMut::from_column_major_slice_mut(&mut x, n, nev),
                Accum::Replace,
                MatRef::from_column_major_slice(&v[..m * n], n, m),
                MatRef::from_column_major_slice(&y, m, nev),
                1.0,
            );
            stats.restarts += restarts;
            return Ok(RunOutput {
                theta: theta[..nev].to_vec(),
                vectors: x,
                residual_estimates: (0..nev).map(rel).collect(),
                basis: Vec::new(),
            });
        }
        if restarts >= opts.max_restarts {
            return Err(NumericalError::NotConverged { stage: "eigensolver", iterations: restarts, residual: worst }
                .into());
        }
        restarts += 1;

        // Thick restart: keep the best `keep` Ritz vectors, then the residual block Q.
        let mut y = vec![0.0; m * keep];
        for (dst, &c) in order.iter().take(keep).enumerate() {
            y[dst * m..(dst + 1) * m].copy_from_slice(&vecs[c * m..(c + 1) * m]);
        }
        let couplings: Vec<Vec<f64>> = order.iter().take(keep).map(|&c| coupling(c)).collect();
        restart_basis(&mut v, n, m, &y, keep);
        let (head, tail) = v.split_at_mut(m * n);
        head[keep * n..(keep + b) * n].copy_from_slice(&tail[..b * n]);
        h.iter_mut().for_each(|x| *x = 0.0);
        for (i, s) in couplings.iter().enumerate() {
            h[i * m + i] = theta[i];
            for (r, &sr) in s.iter().enumerate() {
                h[i * m + keep + r] = sr;
                h[(keep + r) * m + i] = sr;
            }
        }
        j0 = keep;
    }
}

// ---------------------------------------------------------------------------------------------------------
// Sparse driver.

/// `S - sigma M` on the union of both patterns (full symmetric storage).
fn shifted_matrix(s: &CscMatrix<f64>, m: &CscMatrix<f64>, sigma: f64) -> Result<CscMatrix<f64>> {
    let n = s.nrows();
    let mut coo = CooMatrix::new(n, n);
    for (r, c, x) in s.triplet_iter() {
        coo.push(r, c, *x);
    }
    for (r, c, x) in m.triplet_iter() {
        coo.push(r, c, -sigma * *x);
    }
    Ok(CscMatrix::from(&coo))
}

struct CholeskyOperator<'a> {
    mass: &'a CscMatrix<f64>,
    chol: crate::operators::factorization::SparseCholesky,
}

impl ShiftInvertOperator for CholeskyOperator<'_> {
    fn dim(&self) -> usize {
        self.mass.nrows()
    }
    fn mass_mul(&self, x: &[f64], y: &mut [f64]) {
        csc_mul(self.mass, x, y);
    }
    fn shifted_solve_in_place(&self, x: &mut [f64]) -> Result<()> {
        self.chol.solve_in_place(x);
        Ok(())
    }
    fn mass_mul_columns(&self, x: &[f64], y: &mut [f64], ncols: usize) {
        csc_mul_columns(self.mass, x, y, ncols);
    }
    fn shifted_solve_columns_in_place(&self, x: &mut [f64], ncols: usize) -> Result<()> {
        self.chol.solve_columns_in_place(x, ncols);
        Ok(())
    }
}

/// The `k` smallest eigenpairs of `S phi = lambda M phi` (`S` symmetric PSD, `M` SPD, both `n x n`, full
/// symmetric storage), by shift-invert thick-restart Lanczos on a sparse Cholesky factor of `S - sigma M`.
///
/// See [`smallest_eigenpairs_with_progress`]; this variant reports no progress.
///
/// # Errors
/// As [`smallest_eigenpairs_with_progress`].
pub fn smallest_eigenpairs(s: &CscMatrix<f64>, m: &CscMatrix<f64>, opts: &EigenOptions) -> Result<EigenPairs> {
    smallest_eigenpairs_with_progress(s, m, opts, &Progress::none())
}

/// The `k` smallest eigenpairs of `S phi = lambda M phi`, reporting stage `"eigensolver"` to `progress`.
///
/// Eigenvalues are ascending (Rayleigh quotients `phi^T S phi` of the `M`-normalised Ritz vectors),
/// eigenvectors `M`-orthonormal, column-major `n x k`; each eigenvector's sign is fixed so that its entry
/// of largest magnitude is positive. Memory: about `n (m + 1 + k)` doubles plus the Cholesky factor, with
/// `m` the Krylov size (`max(2k + 20, k + 40)` by default): for `n = 100 000`, `k = 300` that is ~0.7 GB.
///
/// # Errors
/// [`Error::InvalidOption`] when `S` and `M` are not square of the same size, `k == 0` or `k >= n`, the
/// shift is not negative and finite, or the Krylov size is too small; [`NumericalError::NotPositiveDefinite`]
/// when `M` has no positive total or `S - sigma M` cannot be factored; [`NumericalError::NotConverged`] when
/// the iteration exceeds `max_restarts`; [`Error::Cancelled`] from `progress`.
pub fn smallest_eigenpairs_with_progress(
    s: &CscMatrix<f64>,
    m: &CscMatrix<f64>,
    opts: &EigenOptions,
    progress: &Progress,
) -> Result<EigenPairs> {
    let n = s.nrows();
    if s.ncols() != n || m.nrows() != n || m.ncols() != n {
        return Err(Error::InvalidOption {
            name: "matrices",
            message: format!(
                "S is {} x {}, M is {} x {}; both must be n x n",
                s.nrows(),
                s.ncols(),
                m.nrows(),
                m.ncols()
            ),
        });
    }
    if opts.k == 0 || opts.k >= n {
        return Err(Error::InvalidOption {
            name: "k",
            message: format!("k = {} eigenpairs requested, must be in 1..{n} (fewer than the {n} vertices)", opts.k),
        });
    }
    let area: f64 = m.values().iter().sum();
    if !(area.is_finite() && area > 0.0) {
        return Err(NumericalError::NotPositiveDefinite { context: format!("mass matrix total {area}") }.into());
    }
    let sigma = opts.shift.unwrap_or(-DEFAULT_SHIFT_REL * 4.0 * std::f64::consts::PI / area);
    if !(sigma.is_finite() && sigma < 0.0) {
        return Err(Error::InvalidOption { name: "shift", message: format!("{sigma} (must be negative and finite)") });
    }
    let k_mat = shifted_matrix(s, m, sigma)?;
    let chol = crate::operators::factorization::SparseCholesky::new(&k_mat)?;
    let op = CholeskyOperator { mass: m, chol };
    let lopts = LanczosOptions {
        nev: opts.k,
        krylov_dim: opts.krylov_dim,
        tolerance: opts.tolerance,
        max_restarts: opts.max_restarts,
        seed: opts.seed,
    };
    let out = lanczos_shift_invert(&op, &lopts, progress)?;
    finalize_pairs(s, m, sigma, out)
}

/// Rayleigh quotients, true residuals, ascending order and sign convention.
fn finalize_pairs(s: &CscMatrix<f64>, m: &CscMatrix<f64>, sigma: f64, out: LanczosOutput) -> Result<EigenPairs> {
    let n = s.nrows();
    let k = out.theta.len();
    // Products in groups of columns (one pass over each matrix per group).
    const G: usize = 8;
    let mut sx = vec![0.0; n * G];
    let mut mx = vec![0.0; n * G];
    let mut lambdas = Vec::with_capacity(k);
    let mut residuals = Vec::with_capacity(k);
    for i0 in (0..k).step_by(G) {
        let g = G.min(k - i0);
        let xs = &out.vectors[i0 * n..(i0 + g) * n];
        csc_mul_columns(s, xs, &mut sx, g);
        csc_mul_columns(m, xs, &mut mx, g);
        for q in 0..g {
            let (x, sxq, mxq) = (&xs[q * n..(q + 1) * n], &sx[q * n..(q + 1) * n], &mx[q * n..(q + 1) * n]);
            let lam = dot(x, sxq) / dot(x, mxq);
            let mut r2 = 0.0;
            for (a, b) in sxq.iter().zip(mxq) {
                let r = a - lam * b;
                r2 += r * r;
            }
            let res = r2.sqrt() / ((lam.abs() + sigma.abs()) * dot(mxq, mxq).sqrt());
            lambdas.push(lam);
            residuals.push(res);
        }
    }
    let mut order: Vec<usize> = (0..k).collect();
    order.sort_by(|&a, &b| lambdas[a].total_cmp(&lambdas[b]));
    let mut vectors = vec![0.0; n * k];
    for (dst, &src) in order.iter().enumerate() {
        let col = &mut vectors[dst * n..(dst + 1) * n];
        col.copy_from_slice(&out.vectors[src * n..(src + 1) * n]);
        let big = col.iter().copied().fold(0.0f64, |acc, x| if x.abs() > acc.abs() { x } else { acc });
        if big < 0.0 {
            col.iter_mut().for_each(|x| *x = -*x);
        }
    }
    Ok(EigenPairs {
        values: order.iter().map(|&i| lambdas[i]).collect(),
        vectors,
        n,
        residuals: order.iter().map(|&i| residuals[i]).collect(),
        shift: sigma,
        restarts: out.restarts,
        operator_applications: out.operator_applications,
        krylov_dim: out.krylov_dim,
        deflation_rounds: out.deflation_rounds,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dense_eigen_reconstructs() {
        let n = 37;
        let mut rng = SplitMix64(7);
        let mut a = vec![0.0; n * n];
        for c in 0..n {
            for r in 0..=c {
                let x = rng.next_signed();
                a[c * n + r] = x;
                a[r * n + c] = x;
            }
        }
        let (vals, vecs) = symmetric_eigen(&a, n).unwrap();
        for w in vals.windows(2) {
            assert!(w[0] <= w[1]);
        }
        // A v = lambda v and orthonormality, to 1e-12.
        for i in 0..n {
            let vi = &vecs[i * n..(i + 1) * n];
            for r in 0..n {
                let av: f64 = (0..n).map(|c| a[c * n + r] * vi[c]).sum();
                assert!((av - vals[i] * vi[r]).abs() < 1e-12, "residual");
            }
            for j in 0..n {
                let d = dot(vi, &vecs[j * n..(j + 1) * n]);
                assert!((d - if i == j { 1.0 } else { 0.0 }).abs() < 1e-12);
            }
        }
    }

    fn check_eigen(a: &[f64], n: usize, tol: f64) {
        let (vals, vecs) = symmetric_eigen(a, n).unwrap();
        let norm = a.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        for i in 0..n {
            let vi = &vecs[i * n..(i + 1) * n];
            for r in 0..n {
                let av: f64 = (0..n).map(|c| a[c * n + r] * vi[c]).sum();
                assert!((av - vals[i] * vi[r]).abs() < tol * norm, "residual {i} {r}");
            }
            for j in 0..n {
                let d = dot(vi, &vecs[j * n..(j + 1) * n]);
                assert!((d - if i == j { 1.0 } else { 0.0 }).abs() < tol, "orthonormality {i} {j}: {d}");
            }
        }
    }

    #[test]
    fn dense_eigen_arrowhead_graded() {
        // The shape of H after a thick restart: graded diagonal, an arrow row, then a tridiagonal tail,
        // with some zero couplings and repeated values.
        let n = 30;
        let keep = 12;
        let mut a = vec![0.0; n * n];
        let mut rng = SplitMix64(3);
        for i in 0..keep {
            a[i * n + i] = 100.0 / (1.0 + (i / 3) as f64).powi(3);
            let s = if i % 4 == 1 { 0.0 } else { 1e-6 * rng.next_signed() };
            a[keep * n + i] = s;
            a[i * n + keep] = s;
        }
        for i in keep..n {
            a[i * n + i] = 1e-3 * (1.0 + rng.next_signed());
            if i + 1 < n {
                let b = if i == 20 { 0.0 } else { 1e-3 * rng.next_signed() };
                a[(i + 1) * n + i] = b;
                a[i * n + i + 1] = b;
            }
        }
        check_eigen(&a, n, 1e-12);
        // Couplings near underflow (converged Ritz values after several restarts).
        for i in 0..keep {
            a[keep * n + i] *= 1e-160;
            a[i * n + keep] *= 1e-160;
        }
        check_eigen(&a, n, 1e-12);
    }

    #[test]
    fn block_kernels_dispatch_matches_generic_bitwise() {
        // Row counts around the panel and vector widths, odd and even column counts.
        for &(n, cols) in &[(7usize, 1usize), (37, 5), (513, 8), (1030, 13)] {
            let mut rng = SplitMix64(n as u64 * 31 + cols as u64);
            let v: Vec<f64> = (0..n * cols).map(|_| rng.next_signed()).collect();
            let x: Vec<f64> = (0..n * LANCZOS_BLOCK).map(|_| rng.next_signed()).collect();
            let (mut c0, mut c1) = (vec![0.0; cols * LANCZOS_BLOCK], vec![1.0; cols * LANCZOS_BLOCK]);
            block_tmul_generic(&v, n, cols, &x, &mut c0);
            block_tmul(&v, n, cols, &x, &mut c1);
            assert_eq!(c0, c1, "tmul n = {n}, cols = {cols}");
            let (mut x0, mut x1) = (x.clone(), x.clone());
            block_sub_generic(&v, n, cols, &c0, &mut x0);
            block_sub(&v, n, cols, &c0, &mut x1);
            assert_eq!(x0, x1, "sub n = {n}, cols = {cols}");
        }
    }

    #[test]
    fn dense_eigen_degenerate_and_tiny() {
        // Identity (all reflectors trivial) and 1x1, 2x2.
        let n = 5;
        let mut a = vec![0.0; n * n];
        for i in 0..n {
            a[i * n + i] = 2.0;
        }
        let (vals, _) = symmetric_eigen(&a, n).unwrap();
        assert!(vals.iter().all(|v| (v - 2.0).abs() < 1e-14));
        let (vals, _) = symmetric_eigen(&[3.0], 1).unwrap();
        assert_eq!(vals, vec![3.0]);
        let (vals, _) = symmetric_eigen(&[2.0, 1.0, 1.0, 2.0], 2).unwrap();
        assert!((vals[0] - 1.0).abs() < 1e-14 && (vals[1] - 3.0).abs() < 1e-14);
        assert!(symmetric_eigen(&[1.0, f64::NAN, f64::NAN, 1.0], 2).is_err());
    }
}
