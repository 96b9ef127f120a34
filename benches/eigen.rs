//! Eigensolver benchmark: the k = 200 smallest eigenpairs of the cotan Laplacian of Sumner cat-01
//! (7207 vertices), on the unit-area centred mesh, consistent and lumped mass; plus the HKS evaluation.
//!
//! Run: `cargo bench --bench eigen`. Reads `../shared/data/sumner/cat-01.obj` (skips when absent).
//! Prints wall time of assembly + factorisation + Lanczos (best of 3), a per-phase breakdown of the best
//! run (assembly of `S` and `M`; assembly and sparse Cholesky of `S - sigma M` with the default shift, timed
//! separately; the rest is Lanczos + Rayleigh quotients), restarts, deflation rounds, shifted solves and the
//! largest true relative residual. `EIGEN_BENCH_QUICK=1` runs only the default Krylov size and skips HKS;
//! `EIGEN_BENCH_KRYLOV=360,420,480` sets the Krylov sizes to compare.

use std::time::Instant;

use cubecorr::hks::{HksOptions, HksSolver};
use cubecorr::mesh::io::{read_mesh_file, ReadOptions};
use cubecorr::operators::eigen::{smallest_eigenpairs, EigenOptions, DEFAULT_SHIFT_REL};
use cubecorr::operators::{cotan_stiffness, mass_matrix, MassKind, SparseCholesky};
use cubecorr::Progress;
use nalgebra_sparse::CscMatrix;

/// Time of assembling `S - sigma M` (default shift) and factoring it, as the solver does internally.
fn factor_time(s: &CscMatrix<f64>, m: &CscMatrix<f64>) -> (f64, f64) {
    let area: f64 = m.values().iter().sum();
    let sigma = -DEFAULT_SHIFT_REL * 4.0 * std::f64::consts::PI / area;
    let t0 = Instant::now();
    let a = s + &(m * (-sigma));
    let t1 = Instant::now();
    let chol = SparseCholesky::new(&a).expect("factor");
    let t2 = Instant::now();
    std::hint::black_box(chol.dim());
    ((t1 - t0).as_secs_f64(), (t2 - t1).as_secs_f64())
}

/// `max_ij |phi_i^T M phi_j - delta_ij|` over the `k` columns of `vectors` (column-major `n x k`).
fn m_orthonormality_error(m: &CscMatrix<f64>, vectors: &[f64], n: usize, k: usize) -> f64 {
    let mphi: Vec<Vec<f64>> = (0..k)
        .map(|i| {
            // M is symmetric: column c of M is row c.
            let x = &vectors[i * n..(i + 1) * n];
            (0..n).map(|c| m.col(c).row_indices().iter().zip(m.col(c).values()).map(|(&r, v)| v * x[r]).sum()).collect()
        })
        .collect();
    let mut worst = 0.0f64;
    for i in 0..k {
        for (j, mj) in mphi.iter().enumerate() {
            let g: f64 = vectors[i * n..(i + 1) * n].iter().zip(mj).map(|(a, b)| a * b).sum();
            worst = worst.max((g - if i == j { 1.0 } else { 0.0 }).abs());
        }
    }
    worst
}

fn main() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data/sumner/cat-01.obj");
    if !std::path::Path::new(path).exists() {
        println!("eigen bench: {path} not found, skipping");
        return;
    }
    let quick = std::env::var("EIGEN_BENCH_QUICK").is_ok_and(|v| v == "1");
    let loaded = read_mesh_file(std::path::Path::new(path), &ReadOptions::default()).expect("read cat-01");
    let (mesh, _) = loaded.mesh.normalized_unit_area();
    println!("cat-01: {} vertices, {} faces (unit area)", mesh.vertex_count(), mesh.face_count());
    let k = 200;
    // EIGEN_BENCH_KRYLOV=360,420,480 replaces the Krylov sizes (a study of the restart policy).
    let krylovs: Vec<Option<usize>> = match std::env::var("EIGEN_BENCH_KRYLOV") {
        Ok(list) => list.split(',').map(|t| Some(t.trim().parse().expect("EIGEN_BENCH_KRYLOV: integers"))).collect(),
        Err(_) if quick => vec![None],
        Err(_) => vec![None, Some(k + 100)],
    };
    for kind in [MassKind::Consistent, MassKind::Lumped] {
        for &krylov in &krylovs {
            let mut best = f64::MAX;
            let mut best_assembly = 0.0;
            let mut last = None;
            for _ in 0..3 {
                let t0 = Instant::now();
                let s = cotan_stiffness(&mesh);
                let m = mass_matrix(&mesh, kind);
                let t1 = Instant::now();
                let pairs = smallest_eigenpairs(&s, &m, &EigenOptions { k, krylov_dim: krylov, ..Default::default() })
                    .expect("eigensolver");
                let total = t0.elapsed().as_secs_f64();
                if total < best {
                    best = total;
                    best_assembly = (t1 - t0).as_secs_f64();
                }
                last = Some(pairs);
            }
            let (shifted, factor) = {
                let s = cotan_stiffness(&mesh);
                let m = mass_matrix(&mesh, kind);
                (0..3).map(|_| factor_time(&s, &m)).fold((f64::MAX, f64::MAX), |a, b| (a.0.min(b.0), a.1.min(b.1)))
            };
            let p = last.unwrap();
            let orth = {
                let m = mass_matrix(&mesh, kind);
                m_orthonormality_error(&m, &p.vectors, p.n, k)
            };
            println!(
                "{kind:?} k = {k}, krylov {}: best of 3 {:.3} s; restarts {}, deflation rounds {}, solves {}, \
                 max residual {:.2e}, max |Phi^T M Phi - I| {:.1e}, lambda_1 {:.4}, lambda_199 {:.2}",
                p.krylov_dim,
                best,
                p.restarts,
                p.deflation_rounds,
                p.operator_applications,
                p.max_residual(),
                orth,
                p.values[1],
                p.values[k - 1]
            );
            println!(
                "    phases: assembly S, M {:.3} s; S - sigma M {:.3} s; Cholesky {:.3} s; Lanczos + finish {:.3} s",
                best_assembly,
                shifted,
                factor,
                best - best_assembly - shifted - factor
            );
        }
    }
    if quick {
        return;
    }
    let t0 = Instant::now();
    let opts = HksOptions::default();
    let solver = HksSolver::new(&loaded.mesh, &opts, &Progress::none()).expect("hks");
    let t1 = Instant::now();
    let sig = solver.evaluate_many(&opts.times);
    println!(
        "HKS (default options, from the raw mesh): eigenpairs {:.3} s, 6 times {:.4} s, HKS(t=0.01) range {:.3}..{:.3}",
        (t1 - t0).as_secs_f64(),
        t1.elapsed().as_secs_f64(),
        sig[5].iter().cloned().fold(f64::MAX, f64::min),
        sig[5].iter().cloned().fold(f64::MIN, f64::max)
    );
}
