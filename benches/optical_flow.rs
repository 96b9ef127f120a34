//! Timings of the optical-flow stage on the CPU: `cargo bench --bench optical_flow`.
//!
//! 1. per level (6 extended faces of n x n, 4 channels): sampling both meshes, one flow solve with the default
//!    settings, and one Jacobi sweep;
//! 2. a whole default registration (levels 16/32/64/128, 6 solves each) on a ~10k-vertex icosphere.

use cubecorr::math::Vec3;
use cubecorr::optical_flow::{register, sample_cube, solve_flow, CubeMap, CubeProjection, MeshSampler, RegistrationOptions, SolveSettings};
use cubecorr::Progress;
use std::time::Instant;

fn icosphere(subdiv: usize) -> (Vec<Vec3>, Vec<[usize; 3]>) {
    let m = cubecorr::mesh::generate::icosphere(subdiv as u32);
    (m.positions, m.faces)
}

fn signal(p: &[Vec3], shift: Vec3) -> Vec<Vec<f64>> {
    let centres: Vec<Vec3> = (0..30).map(|i| Vec3::new((i as f64 * 1.7).sin(), (i as f64 * 2.3).cos(), (i as f64 * 0.9).sin()).normalize()).collect();
    [0.6, 0.4, 0.25, 0.15]
        .iter()
        .map(|s: &f64| {
            p.iter()
                .map(|x| {
                    let x = (*x + shift).normalize();
                    centres.iter().enumerate().map(|(j, c)| (if j % 2 == 0 { 1.0 } else { -0.7 }) * (-(1.0 - x.dot(*c)) / (s * s)).exp()).sum()
                })
                .collect()
        })
        .collect()
}

fn main() {
    let (p, f) = icosphere(5);
    let ch_s = signal(&p, Vec3::ZERO);
    let ch_t = signal(&p, Vec3::new(0.05, -0.03, 0.02));
    let o = RegistrationOptions::default();
    let offs = vec![0.0; 4];
    let scale = vec![1.0; 4];
    println!("CPU, parallel feature {}", cfg!(feature = "parallel"));
    println!("| n | sample both meshes (ms) | one solve (ms) | one Jacobi sweep (ms) |");
    println!("|---|---|---|---|");
    for &n in &[16usize, 32, 64, 128] {
        let cm = CubeMap::new(n, o.margin, CubeProjection::EquiAngular);
        let t0 = Instant::now();
        let ss = MeshSampler::new(&p, &f, &ch_s, &offs, &scale);
        let st = MeshSampler::new(&p, &f, &ch_t, &offs, &scale);
        let a = sample_cube(&cm, 4, |d, out| ss.sample(d, out));
        let b = sample_cube(&cm, 4, |d, out| st.sample(d, out));
        let t_sample = t0.elapsed().as_secs_f64() * 1e3;
        let s = SolveSettings { alpha2: o.alpha[0] * o.alpha[0], omega: o.omega, iterations: o.iterations, warps: o.warps, pyramid_levels: o.pyramid_levels, warp_split: 0.5 };
        let reps = if n <= 32 { 20 } else { 3 };
        let t1 = Instant::now();
        for _ in 0..reps {
            std::hint::black_box(solve_flow(&a, &b, &[1.0; 4], &s));
        }
        let t_solve = t1.elapsed().as_secs_f64() * 1e3 / reps as f64;
        let s1 = SolveSettings { iterations: 200, pyramid_levels: 1, warps: 1, ..s.clone() };
        let s0 = SolveSettings { iterations: 0, ..s1.clone() };
        let t2 = Instant::now();
        std::hint::black_box(solve_flow(&a, &b, &[1.0; 4], &s1));
        let t_a = t2.elapsed().as_secs_f64();
        let t3 = Instant::now();
        std::hint::black_box(solve_flow(&a, &b, &[1.0; 4], &s0));
        let t_b = t3.elapsed().as_secs_f64();
        println!("| {n} | {t_sample:.2} | {t_solve:.2} | {:.3} |", (t_a - t_b) * 1e3 / 200.0);
    }
    let t = Instant::now();
    let r = register(&p, &f, &ch_s, &p, &f, &ch_t, &o, &Progress::none()).expect("register");
    println!(
        "whole registration, {} vertices, default options: {:.2} s; residual {:.3e} -> {:.3e}; inverted {} / {}",
        p.len(),
        t.elapsed().as_secs_f64(),
        r.initial_residual,
        r.residual,
        r.src_inverted,
        r.tgt_inverted
    );
}
