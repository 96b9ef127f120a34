//! Properties of the cotangent stiffness, the mass matrices and the sparse Cholesky factorisation, on
//! shapes generated here (icosphere, bumpy sphere, flat grid).

use cubecorr::math::Vec3;
use cubecorr::operators::{cotan_stiffness, lumped_mass, mass_matrix, MassKind, SparseCholesky};
use cubecorr::TriMesh;
use nalgebra_sparse::CscMatrix;

/// splitmix64, uniform in [-1, 1).
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }
}

fn icosphere(subdiv: usize) -> TriMesh {
    cubecorr::mesh::generate::icosphere(subdiv as u32)
}

fn bumpy(subdiv: usize) -> TriMesh {
    let mut m = icosphere(subdiv);
    for p in &mut m.positions {
        let r = 1.0 + 0.3 * (3.0 * p.x).sin() * (2.0 * p.y).cos() + 0.2 * p.z * p.z;
        *p *= r;
        p.x *= 1.7;
    }
    m
}

/// Flat n x n grid on [0,1]^2 (z = 0), alternating diagonals, with a small seeded jitter of interior
/// vertices when `jitter > 0`.
fn grid(n: usize, jitter: f64) -> TriMesh {
    let mut rng = Rng(7);
    let mut p = Vec::new();
    for j in 0..=n {
        for i in 0..=n {
            let mut q = Vec3::new(i as f64 / n as f64, j as f64 / n as f64, 0.0);
            if i > 0 && i < n && j > 0 && j < n {
                q.x += jitter * rng.next() / n as f64;
                q.y += jitter * rng.next() / n as f64;
            }
            p.push(q);
        }
    }
    let id = |i: usize, j: usize| j * (n + 1) + i;
    let mut f = Vec::new();
    for j in 0..n {
        for i in 0..n {
            if (i + j) % 2 == 0 {
                f.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
                f.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
            } else {
                f.push([id(i, j), id(i + 1, j), id(i, j + 1)]);
                f.push([id(i + 1, j), id(i + 1, j + 1), id(i, j + 1)]);
            }
        }
    }
    TriMesh::new(p, f)
}

fn matvec(a: &CscMatrix<f64>, x: &[f64]) -> Vec<f64> {
    let mut y = vec![0.0; a.nrows()];
    for (j, col) in a.col_iter().enumerate() {
        for (&i, &v) in col.row_indices().iter().zip(col.values()) {
            y[i] += v * x[j];
        }
    }
    y
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn entry(a: &CscMatrix<f64>, i: usize, j: usize) -> f64 {
    a.get_entry(i, j).map(|e| e.into_value()).unwrap_or(0.0)
}

fn fixtures() -> Vec<(&'static str, TriMesh)> {
    vec![("icosphere2", icosphere(2)), ("bumpy3", bumpy(3)), ("grid", grid(8, 0.3))]
}

#[test]
fn stiffness_kills_constants() {
    for (name, m) in fixtures() {
        let s = cotan_stiffness(&m);
        let y = matvec(&s, &vec![1.0; m.vertex_count()]);
        let scale = s.values().iter().fold(0.0f64, |a, v| a.max(v.abs()));
        let err = y.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        assert!(err <= 1e-12 * scale, "{name}: |S 1| = {err}");
    }
}

#[test]
fn stiffness_and_mass_are_symmetric() {
    for (name, m) in fixtures() {
        for a in [cotan_stiffness(&m), mass_matrix(&m, MassKind::Consistent)] {
            for (j, col) in a.col_iter().enumerate() {
                for (&i, &v) in col.row_indices().iter().zip(col.values()) {
                    assert!((v - entry(&a, j, i)).abs() <= 1e-14 * v.abs().max(1.0), "{name}: ({i},{j})");
                }
            }
        }
    }
}

#[test]
fn stiffness_is_positive_semidefinite() {
    let mut rng = Rng(42);
    for (name, m) in fixtures() {
        let s = cotan_stiffness(&m);
        let scale: f64 = s.values().iter().map(|v| v.abs()).sum::<f64>();
        for _ in 0..20 {
            let x: Vec<f64> = (0..m.vertex_count()).map(|_| rng.next()).collect();
            let q = dot(&x, &matvec(&s, &x));
            assert!(q >= -1e-12 * scale, "{name}: x^T S x = {q}");
        }
    }
}

#[test]
fn scaling_invariance() {
    for (name, m) in fixtures() {
        for k in [1e-3, 7.0, 1e3] {
            let mut ms = m.clone();
            ms.positions.iter_mut().for_each(|p| *p *= k);
            let (s0, s1) = (cotan_stiffness(&m), cotan_stiffness(&ms));
            for (a, b) in s0.values().iter().zip(s1.values()) {
                assert!((a - b).abs() <= 1e-10 * a.abs().max(1.0), "{name}: S changed under scaling {k}");
            }
            for kind in [MassKind::Consistent, MassKind::Lumped] {
                let (m0, m1) = (mass_matrix(&m, kind), mass_matrix(&ms, kind));
                for (a, b) in m0.values().iter().zip(m1.values()) {
                    assert!((a * k * k - b).abs() <= 1e-10 * b.abs(), "{name}: M not scaling by s^2");
                }
            }
        }
    }
}

#[test]
fn mass_sums_to_area() {
    for (name, m) in fixtures() {
        let area = m.area();
        for kind in [MassKind::Consistent, MassKind::Lumped] {
            let total: f64 = mass_matrix(&m, kind).values().iter().sum();
            assert!((total - area).abs() <= 1e-12 * area, "{name} {kind:?}: {total} vs {area}");
        }
        let lumped: f64 = lumped_mass(&m).iter().sum();
        assert!((lumped - area).abs() <= 1e-12 * area);
        // Lumped mass is the row sum of the consistent one.
        let mc = mass_matrix(&m, MassKind::Consistent);
        let rows = matvec(&mc, &vec![1.0; m.vertex_count()]);
        for (a, b) in rows.iter().zip(lumped_mass(&m)) {
            assert!((a - b).abs() <= 1e-14 * area);
        }
    }
}

/// On a flat grid: `S u = 0` at interior vertices for linear `u` (any triangulation), `u^T S u` equals the
/// Dirichlet energy `|grad u|^2 * area` for linear `u`, and for `u = x^2 + y^2` (Laplace u = 4) on the
/// regular grid of spacing h, `(S u)_i = -4 h^2` (the dual-cell area is h^2), all to 1e-12.
#[test]
fn flat_grid_reproduces_laplacian() {
    let n = 10;
    let h = 1.0 / n as f64;
    for jitter in [0.0, 0.3] {
        let m = grid(n, jitter);
        let s = cotan_stiffness(&m);
        let interior: Vec<usize> = (0..m.vertex_count())
            .filter(|&v| {
                let p = m.positions[v];
                p.x > 1e-9 && p.x < 1.0 - 1e-9 && p.y > 1e-9 && p.y < 1.0 - 1e-9
            })
            .collect();
        assert!(!interior.is_empty());
        let lin: Vec<f64> = m.positions.iter().map(|p| 2.0 * p.x - 3.0 * p.y + 0.5).collect();
        let y = matvec(&s, &lin);
        for &v in &interior {
            assert!(y[v].abs() < 1e-12, "linear function, jitter {jitter}: (S u)_{v} = {}", y[v]);
        }
        let energy = dot(&lin, &y);
        assert!((energy - 13.0 * m.area()).abs() < 1e-12 * 13.0, "Dirichlet energy {energy}");
        if jitter == 0.0 {
            let quad: Vec<f64> = m.positions.iter().map(|p| p.x * p.x + p.y * p.y).collect();
            let y = matvec(&s, &quad);
            for &v in &interior {
                assert!((y[v] + 4.0 * h * h).abs() < 1e-12, "quadratic: {} vs {}", y[v], -4.0 * h * h);
            }
        }
    }
}

fn system(m: &TriMesh, shift: f64) -> CscMatrix<f64> {
    let s = cotan_stiffness(m);
    let mm = mass_matrix(m, MassKind::Consistent);
    &s + &(&mm * shift)
}

#[test]
fn cholesky_solve_residual() {
    let mut rng = Rng(3);
    for (name, m) in fixtures() {
        let a = system(&m, 10.0);
        let chol = SparseCholesky::new(&a).expect("SPD");
        assert_eq!(chol.dim(), m.vertex_count());
        let n = m.vertex_count();
        let ncols = 3;
        let b: Vec<f64> = (0..n * ncols).map(|_| rng.next()).collect();
        let mut x = b.clone();
        chol.solve_columns_in_place(&mut x, ncols);
        for c in 0..ncols {
            let r = matvec(&a, &x[c * n..(c + 1) * n]);
            let num: f64 = r.iter().zip(&b[c * n..]).map(|(p, q)| (p - q).powi(2)).sum::<f64>().sqrt();
            let den: f64 = b[c * n..(c + 1) * n].iter().map(|q| q * q).sum::<f64>().sqrt();
            assert!(num / den < 1e-10, "{name}: relative residual {}", num / den);
        }
        let mut x1 = b[..n].to_vec();
        chol.solve_in_place(&mut x1);
        for (p, q) in x1.iter().zip(&x[..n]) {
            assert!((p - q).abs() <= 1e-12 * q.abs().max(1.0));
        }
    }
}

#[test]
fn refactor_matches_fresh_factorisation() {
    let m = bumpy(3);
    let a0 = system(&m, 10.0);
    let a1 = system(&m, 0.5);
    let mut chol = SparseCholesky::new(&a0).unwrap();
    chol.refactor(&a1).unwrap();
    let fresh = SparseCholesky::new(&a1).unwrap();
    let mut rng = Rng(9);
    let b: Vec<f64> = (0..m.vertex_count()).map(|_| rng.next()).collect();
    let (mut x, mut y) = (b.clone(), b.clone());
    chol.solve_in_place(&mut x);
    fresh.solve_in_place(&mut y);
    for (p, q) in x.iter().zip(&y) {
        assert!((p - q).abs() <= 1e-10 * q.abs().max(1.0));
    }
}

#[test]
fn cholesky_rejects_indefinite() {
    let m = icosphere(1);
    let s = cotan_stiffness(&m);
    let a = &s + &(&mass_matrix(&m, MassKind::Lumped) * -50.0);
    assert!(SparseCholesky::new(&a).is_err());
}
