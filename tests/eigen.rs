//! Tests of the shift-invert Lanczos eigensolver (`cubecorr::operators::eigen`).
//!
//! * the generic core on small dense problems against a dense generalised solver (Cholesky + Jacobi);
//! * the sparse driver on icospheres (exact symmetric degeneracies) and a noisy ellipsoid against the dense
//!   solver: eigenvalues to 1e-8 relative, eigenspaces to 1e-8, M-orthonormality to 1e-10;
//! * the analytic spectrum of the unit sphere: lambda = l (l + 1) with multiplicity 2l + 1.


use cubecorr::math::Vec3;
use cubecorr::operators::eigen::{
    lanczos_shift_invert, smallest_eigenpairs, EigenOptions, EigenPairs, LanczosOptions, ShiftInvertOperator,
};
use cubecorr::operators::{cotan_stiffness, mass_matrix, MassKind};
use cubecorr::{Error, Progress, TriMesh};
use nalgebra_sparse::CscMatrix;

// ------------------------------------------------------------------------------------------------
// Test shapes.

/// Icosphere of radius 1: icosahedron subdivided `level` times (10 * 4^level + 2 vertices), CCW outward.
fn icosphere(level: usize) -> TriMesh {
    cubecorr::mesh::generate::icosphere(level as u32)
}

/// A deterministic pseudo-random number in [-1, 1) (splitmix64).
fn rand_signed(state: &mut u64) -> f64 {
    *state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^= z >> 31;
    ((z >> 11) as f64) / (1u64 << 52) as f64 - 1.0
}

/// Icosphere squashed into an ellipsoid (1, 0.7, 0.5) with 3 % radial noise: no symmetry left.
fn noisy_ellipsoid(level: usize) -> TriMesh {
    let mut m = icosphere(level);
    let mut s = 12345u64;
    for p in &mut m.positions {
        let r = 1.0 + 0.03 * rand_signed(&mut s);
        *p = Vec3::new(p.x, 0.7 * p.y, 0.5 * p.z) * r;
    }
    m
}

// ------------------------------------------------------------------------------------------------
// Dense reference solver: M = L L^T, C = L^-1 S L^-T, cyclic Jacobi on C, phi = L^-T y.

fn to_dense(a: &CscMatrix<f64>) -> Vec<f64> {
    let n = a.nrows();
    let mut d = vec![0.0; n * n];
    for (r, c, v) in a.triplet_iter() {
        d[c * n + r] += *v;
    }
    d
}

/// Lower Cholesky factor, column-major.
fn cholesky(a: &[f64], n: usize) -> Vec<f64> {
    let mut l = vec![0.0; n * n];
    for j in 0..n {
        let mut d = a[j * n + j];
        for k in 0..j {
            d -= l[k * n + j] * l[k * n + j];
        }
        assert!(d > 0.0, "not SPD");
        let d = d.sqrt();
        l[j * n + j] = d;
        for i in j + 1..n {
            let mut s = a[j * n + i];
            for k in 0..j {
                s -= l[k * n + i] * l[k * n + j];
            }
            l[j * n + i] = s / d;
        }
    }
    l
}

/// Cyclic Jacobi on symmetric `a` (column-major); returns ascending values and column eigenvectors.
fn jacobi(mut a: Vec<f64>, n: usize) -> (Vec<f64>, Vec<f64>) {
    let mut v = vec![0.0; n * n];
    for i in 0..n {
        v[i * n + i] = 1.0;
    }
    for _sweep in 0..100 {
        let off: f64 = (0..n).flat_map(|c| (0..n).filter(move |&r| r != c).map(move |r| (r, c))).map(|(r, c)| a[c * n + r].powi(2)).sum();
        let diag: f64 = (0..n).map(|i| a[i * n + i].powi(2)).sum();
        if off <= 1e-30 * diag {
            break;
        }
        for p in 0..n {
            for q in p + 1..n {
                let apq = a[q * n + p];
                if apq.abs() < 1e-300 {
                    continue;
                }
                let theta = (a[q * n + q] - a[p * n + p]) / (2.0 * apq);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let t = if theta == 0.0 { 1.0 } else { t };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for k in 0..n {
                    let akp = a[p * n + k];
                    let akq = a[q * n + k];
                    a[p * n + k] = c * akp - s * akq;
                    a[q * n + k] = s * akp + c * akq;
                }
                for k in 0..n {
                    let apk = a[k * n + p];
                    let aqk = a[k * n + q];
                    a[k * n + p] = c * apk - s * aqk;
                    a[k * n + q] = s * apk + c * aqk;
                }
                for k in 0..n {
                    let vkp = v[p * n + k];
                    let vkq = v[q * n + k];
                    v[p * n + k] = c * vkp - s * vkq;
                    v[q * n + k] = s * vkp + c * vkq;
                }
            }
        }
    }
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&i, &j| a[i * n + i].total_cmp(&a[j * n + j]));
    let vals = order.iter().map(|&i| a[i * n + i]).collect();
    let mut vecs = vec![0.0; n * n];
    for (d, &s) in order.iter().enumerate() {
        vecs[d * n..(d + 1) * n].copy_from_slice(&v[s * n..(s + 1) * n]);
    }
    (vals, vecs)
}

/// Dense generalised eigenpairs of (S, M): ascending values and M-orthonormal column eigenvectors.
fn dense_generalized(s: &[f64], m: &[f64], n: usize) -> (Vec<f64>, Vec<f64>) {
    let l = cholesky(m, n);
    // X = L^-1 S (forward substitution on each column), then C = L^-1 X^T = L^-1 S L^-T.
    let fwd = |b: &mut [f64]| {
        for i in 0..n {
            let mut s = b[i];
            for k in 0..i {
                s -= l[k * n + i] * b[k];
            }
            b[i] = s / l[i * n + i];
        }
    };
    let mut x = s.to_vec();
    for c in 0..n {
        fwd(&mut x[c * n..(c + 1) * n]);
    }
    let mut xt = vec![0.0; n * n];
    for c in 0..n {
        for r in 0..n {
            xt[r * n + c] = x[c * n + r];
        }
    }
    for c in 0..n {
        fwd(&mut xt[c * n..(c + 1) * n]);
    }
    let (vals, y) = jacobi(xt, n);
    // phi = L^-T y (back substitution).
    let mut phi = y;
    for c in 0..n {
        let b = &mut phi[c * n..(c + 1) * n];
        for i in (0..n).rev() {
            let mut s = b[i];
            for k in i + 1..n {
                s -= l[i * n + k] * b[k];
            }
            b[i] = s / l[i * n + i];
        }
    }
    (vals, phi)
}

fn mat_vec(a: &[f64], n: usize, x: &[f64]) -> Vec<f64> {
    let mut y = vec![0.0; n];
    for c in 0..n {
        for r in 0..n {
            y[r] += a[c * n + r] * x[c];
        }
    }
    y
}

fn dotv(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Checks `pairs` against the dense solution of (S, M): eigenvalues (1e-8 relative to max(|lambda|,
/// lambda_1)), eigenspaces (the M-projection of each computed vector on the dense eigenspace of its
/// cluster keeps 1 - 1e-8 of its norm), and M-orthonormality (1e-10).
fn check_against_dense(s: &CscMatrix<f64>, m: &CscMatrix<f64>, pairs: &EigenPairs) {
    let n = s.nrows();
    let (sd, md) = (to_dense(s), to_dense(m));
    let (vals, vecs) = dense_generalized(&sd, &md, n);
    let k = pairs.len();
    let scale = vals[1].abs();
    for i in 0..k {
        let err = (pairs.values[i] - vals[i]).abs() / vals[i].abs().max(scale);
        assert!(err < 1e-8, "eigenvalue {i}: lanczos {} dense {} (rel {err:e})", pairs.values[i], vals[i]);
    }
    // Clusters in the dense spectrum: consecutive values closer than 1e-6 relative.
    for i in 0..k {
        let lam = vals[i];
        let close = |j: usize| (vals[j] - lam).abs() <= 1e-6 * lam.abs().max(scale);
        let mut lo = i;
        while lo > 0 && close(lo - 1) {
            lo -= 1;
        }
        let mut hi = i;
        while hi + 1 < n && close(hi + 1) {
            hi += 1;
        }
        let phi = pairs.vector(i);
        let mphi = mat_vec(&md, n, phi);
        let proj: f64 = (lo..=hi).map(|j| dotv(&vecs[j * n..(j + 1) * n], &mphi).powi(2)).sum();
        assert!((1.0 - proj).abs() < 1e-8, "eigenvector {i} (cluster {lo}..={hi}): projection {proj}");
        for j in 0..k {
            let g = dotv(pairs.vector(j), &mphi);
            let want = if i == j { 1.0 } else { 0.0 };
            assert!((g - want).abs() < 1e-10, "M-orthonormality ({i},{j}): {g}");
        }
    }
    assert!(pairs.max_residual() < 1e-8, "max residual {}", pairs.max_residual());
}

// ------------------------------------------------------------------------------------------------
// Generic core on a dense problem.

struct DenseOp {
    n: usize,
    m: Vec<f64>,
    /// Cholesky factor of S - sigma M.
    l: Vec<f64>,
}

impl ShiftInvertOperator for DenseOp {
    fn dim(&self) -> usize {
        self.n
    }
    fn mass_mul(&self, x: &[f64], y: &mut [f64]) {
        y.copy_from_slice(&mat_vec(&self.m, self.n, x));
    }
    fn shifted_solve_in_place(&self, b: &mut [f64]) -> cubecorr::Result<()> {
        let (n, l) = (self.n, &self.l);
        for i in 0..n {
            let mut s = b[i];
            for k in 0..i {
                s -= l[k * n + i] * b[k];
            }
            b[i] = s / l[i * n + i];
        }
        for i in (0..n).rev() {
            let mut s = b[i];
            for k in i + 1..n {
                s -= l[i * n + k] * b[k];
            }
            b[i] = s / l[i * n + i];
        }
        Ok(())
    }
}

#[test]
fn generic_core_matches_dense_on_random_pencil() {
    // S = path-graph Laplacian plus a random PSD perturbation (null vector 1 kept), M = random SPD diagonal
    // plus a small coupling.
    let n = 90;
    let mut st = 99u64;
    let mut s = vec![0.0; n * n];
    for i in 0..n - 1 {
        let w = 1.0 + 0.5 * rand_signed(&mut st);
        s[i * n + i] += w;
        s[(i + 1) * n + i + 1] += w;
        s[(i + 1) * n + i] -= w;
        s[i * n + i + 1] -= w;
    }
    let mut m = vec![0.0; n * n];
    for i in 0..n {
        m[i * n + i] = 1.0 + 0.5 * rand_signed(&mut st);
    }
    let sigma = -1e-2;
    let shifted: Vec<f64> = s.iter().zip(&m).map(|(a, b)| a - sigma * b).collect();
    let op = DenseOp { n, m: m.clone(), l: cholesky(&shifted, n) };
    let nev = 12;
    let out = lanczos_shift_invert(
        &op,
        &LanczosOptions { nev, krylov_dim: Some(30), ..Default::default() },
        &Progress::none(),
    )
    .unwrap();
    let (vals, _) = dense_generalized(&s, &m, n);
    for i in 0..nev {
        let lam = sigma + 1.0 / out.theta[i];
        assert!((lam - vals[i]).abs() <= 1e-9 * vals[i].abs().max(vals[1]), "{i}: {lam} vs {}", vals[i]);
        let x = &out.vectors[i * n..(i + 1) * n];
        for j in 0..nev {
            let g = dotv(&out.vectors[j * n..(j + 1) * n], &mat_vec(&m, n, x));
            assert!((g - if i == j { 1.0 } else { 0.0 }).abs() < 1e-10);
        }
    }
    // Krylov 30 for 12 wanted on a path graph (slowly separating spectrum) needs restarts.
    assert!(out.restarts >= 1, "expected the thick restart to be exercised");
}

#[test]
fn generic_core_full_space() {
    // Krylov size = n: all eigenpairs from one cycle; exercises the invariant-subspace end.
    let n = 20;
    let mut s = vec![0.0; n * n];
    let mut m = vec![0.0; n * n];
    for i in 0..n {
        s[i * n + i] = (i / 2) as f64; // double eigenvalues
        m[i * n + i] = 1.0 + i as f64 / n as f64;
    }
    let sigma = -0.5;
    let shifted: Vec<f64> = s.iter().zip(&m).map(|(a, b)| a - sigma * b).collect();
    let op = DenseOp { n, m: m.clone(), l: cholesky(&shifted, n) };
    let out = lanczos_shift_invert(&op, &LanczosOptions { nev: n, ..Default::default() }, &Progress::none());
    // With exact double eigenvalues and a single start vector the Krylov space is at most 10-dimensional:
    // the solver must either find all pairs (via its random restart on breakdown) or report an error;
    // it must not return wrong values.
    if let Ok(out) = out {
        let mut lams: Vec<f64> = out.theta.iter().map(|t| sigma + 1.0 / t).collect();
        lams.sort_by(f64::total_cmp);
        let mut want: Vec<f64> = (0..n).map(|i| s[i * n + i] / m[i * n + i]).collect();
        want.sort_by(f64::total_cmp);
        for (a, b) in lams.iter().zip(&want) {
            assert!((a - b).abs() < 1e-9, "{a} vs {b}");
        }
    }
}

// ------------------------------------------------------------------------------------------------
// Sparse driver on meshes.

fn operators(mesh: &TriMesh, kind: MassKind) -> (CscMatrix<f64>, CscMatrix<f64>) {
    (cotan_stiffness(mesh), mass_matrix(mesh, kind))
}

#[test]
fn icosphere_matches_dense_consistent_mass() {
    // 162 vertices; icosahedral symmetry gives exactly degenerate eigenvalues (multiplicities 3, 4, 5).
    let mesh = icosphere(2);
    let (s, m) = operators(&mesh, MassKind::Consistent);
    let pairs = smallest_eigenpairs(&s, &m, &EigenOptions { k: 60, ..Default::default() }).unwrap();
    assert!(pairs.values[0].abs() < 1e-9 * pairs.values[1]);
    check_against_dense(&s, &m, &pairs);
}

#[test]
fn icosphere_matches_dense_lumped_mass() {
    let mesh = icosphere(2);
    let (s, m) = operators(&mesh, MassKind::Lumped);
    let pairs = smallest_eigenpairs(&s, &m, &EigenOptions { k: 40, ..Default::default() }).unwrap();
    check_against_dense(&s, &m, &pairs);
}

#[test]
fn noisy_ellipsoid_matches_dense() {
    // 642 vertices, no symmetry; k = 100 with the default Krylov size.
    let mesh = noisy_ellipsoid(3);
    let (s, m) = operators(&mesh, MassKind::Consistent);
    let pairs = smallest_eigenpairs(&s, &m, &EigenOptions { k: 100, ..Default::default() }).unwrap();
    check_against_dense(&s, &m, &pairs);
    // A small Krylov basis forces several thick restarts and must give the same answer.
    let small = smallest_eigenpairs(&s, &m, &EigenOptions { k: 100, krylov_dim: Some(130), ..Default::default() })
        .unwrap();
    assert!(small.restarts >= 1);
    check_against_dense(&s, &m, &small);
}

#[test]
fn deterministic_for_a_seed() {
    let mesh = noisy_ellipsoid(2);
    let (s, m) = operators(&mesh, MassKind::Consistent);
    let o = EigenOptions { k: 20, ..Default::default() };
    let a = smallest_eigenpairs(&s, &m, &o).unwrap();
    let b = smallest_eigenpairs(&s, &m, &o).unwrap();
    assert_eq!(a, b);
}

/// First 64 eigenvalues (l = 0..=7) of the unit sphere: l (l + 1) with multiplicity 2l + 1, within 1 %.
///
/// Resolution: icosphere level 5, 10 242 vertices (mean edge ~0.038 on the unit sphere). The cotan FEM error
/// grows like (l h)^2: measured worst relative error over l <= 7 is printed (about 0.4 % with consistent mass,
/// lumped mass is below l (l + 1), consistent above).
#[test]
fn unit_sphere_spectrum() {
    let mesh = icosphere(5);
    assert_eq!(mesh.vertex_count(), 10242);
    for kind in [MassKind::Consistent, MassKind::Lumped] {
        let (s, m) = operators(&mesh, kind);
        let pairs = smallest_eigenpairs(&s, &m, &EigenOptions { k: 64, ..Default::default() }).unwrap();
        let mut worst: f64 = 0.0;
        let mut idx = 0;
        for l in 0..=7usize {
            let want = (l * (l + 1)) as f64;
            for _ in 0..2 * l + 1 {
                let got = pairs.values[idx];
                if l == 0 {
                    assert!(got.abs() < 1e-8, "lambda_0 = {got}");
                } else {
                    let rel = (got - want).abs() / want;
                    worst = worst.max(rel);
                    assert!(rel < 0.01, "{kind:?}: lambda_{idx} = {got}, want {want} (l = {l}), rel {rel}");
                }
                idx += 1;
            }
        }
        println!("{kind:?}: worst relative error over l <= 7: {worst:.3e}; restarts {}", pairs.restarts);
        assert!(pairs.max_residual() < 1e-8);
    }
}

#[test]
fn invalid_requests_are_errors() {
    let mesh = icosphere(1); // 42 vertices
    let (s, m) = operators(&mesh, MassKind::Consistent);
    for k in [0, 42, 50] {
        let r = smallest_eigenpairs(&s, &m, &EigenOptions { k, ..Default::default() });
        assert!(matches!(r, Err(Error::InvalidOption { name: "k", .. })), "k = {k}: {r:?}");
    }
    let r = smallest_eigenpairs(&s, &m, &EigenOptions { k: 5, shift: Some(0.5), ..Default::default() });
    assert!(matches!(r, Err(Error::InvalidOption { name: "shift", .. })));
    let r = smallest_eigenpairs(&s, &m, &EigenOptions { k: 5, krylov_dim: Some(5), ..Default::default() });
    assert!(matches!(r, Err(Error::InvalidOption { name: "krylov_dim", .. })));
    let other = mass_matrix(&icosphere(0), MassKind::Consistent);
    assert!(smallest_eigenpairs(&s, &other, &EigenOptions { k: 5, ..Default::default() }).is_err());
    // k = n - 1 is allowed (Krylov size = n).
    let all = smallest_eigenpairs(&s, &m, &EigenOptions { k: 41, ..Default::default() }).unwrap();
    check_against_dense(&s, &m, &all);
}

#[test]
fn cancellation_is_reported() {
    let mesh = icosphere(2);
    let (s, m) = operators(&mesh, MassKind::Consistent);
    let cb = |_: &str, _: f64| false;
    let r = cubecorr::operators::eigen::smallest_eigenpairs_with_progress(
        &s,
        &m,
        &EigenOptions { k: 10, ..Default::default() },
        &Progress::new(&cb),
    );
    assert_eq!(r, Err(Error::Cancelled));
}
