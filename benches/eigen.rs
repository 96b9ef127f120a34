//! Eigensolver benchmark: the k = 200 smallest eigenpairs of the cotan Laplacian of Sumner cat-01
//! (7207 vertices), on the unit-area centred mesh, consistent and lumped mass; plus the HKS evaluation.
//!
//! Run: `cargo bench --bench eigen`. Reads `../shared/data/sumner/cat-01.obj` (skips when absent).
//! Prints wall time of assembly + factorisation + Lanczos, restarts, deflation rounds, shifted solves and the
//! largest true relative residual.

use std::time::Instant;

use cubecorr::hks::{HksOptions, HksSolver};
use cubecorr::mesh::io::{read_mesh_file, ReadOptions};
use cubecorr::operators::eigen::{smallest_eigenpairs, EigenOptions};
use cubecorr::operators::{cotan_stiffness, mass_matrix, MassKind};
use cubecorr::Progress;

fn main() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data/sumner/cat-01.obj");
    if !std::path::Path::new(path).exists() {
        println!("eigen bench: {path} not found, skipping");
        return;
    }
    let loaded = read_mesh_file(std::path::Path::new(path), &ReadOptions::default()).expect("read cat-01");
    let (mesh, _) = loaded.mesh.normalized_unit_area();
    println!("cat-01: {} vertices, {} faces (unit area)", mesh.vertex_count(), mesh.face_count());
    let k = 200;
    for kind in [MassKind::Consistent, MassKind::Lumped] {
        for krylov in [None, Some(k + 100)] {
            let mut best = f64::MAX;
            let mut last = None;
            for _ in 0..3 {
                let t0 = Instant::now();
                let s = cotan_stiffness(&mesh);
                let m = mass_matrix(&mesh, kind);
                let pairs = smallest_eigenpairs(&s, &m, &EigenOptions { k, krylov_dim: krylov, ..Default::default() })
                    .expect("eigensolver");
                best = best.min(t0.elapsed().as_secs_f64());
                last = Some(pairs);
            }
            let p = last.unwrap();
            println!(
                "{kind:?} k = {k}, krylov {}: best of 3 {:.3} s; restarts {}, deflation rounds {}, solves {}, \
                 max residual {:.2e}, lambda_1 {:.4}, lambda_199 {:.2}",
                p.krylov_dim,
                best,
                p.restarts,
                p.deflation_rounds,
                p.operator_applications,
                p.max_residual(),
                p.values[1],
                p.values[k - 1]
            );
        }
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
