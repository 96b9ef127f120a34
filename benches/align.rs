//! Benchmarks and figures for `nearest_point` and `align` (run: `cargo bench --bench align`).
//!
//! 1. MeshLocator build and query times on generated meshes (5k and 20k faces);
//! 2. alignment at the default bandwidth B = 64 (time per stage and end to end), and the recovery error of 20
//!    random seeded rotations of a generated bumpy sphere with a smooth non-symmetric signal;
//! 3. real data (skipped with a message when absent): Sumner cat-01 (sphere map + HKS at t = 1 from the other
//!    stages) aligned to a randomly rotated copy of itself, and to cat-02..cat-04 against the least-squares
//!    rotation of corresponding spherical vertices.

use std::f64::consts::PI;
use std::time::Instant;

use cubecorr::align::*;
use cubecorr::math::{Mat3, Vec3};
use cubecorr::nearest_point::MeshLocator;
use cubecorr::Progress;

struct Rng(u64);
impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    fn normal(&mut self) -> f64 {
        let u = self.uniform().max(1e-300);
        (-2.0 * u.ln()).sqrt() * (2.0 * PI * self.uniform()).cos()
    }
    fn unit(&mut self) -> Vec3 {
        Vec3::new(self.normal(), self.normal(), self.normal()).normalize()
    }
    fn rotation(&mut self) -> Mat3 {
        let q = glam::DQuat::from_xyzw(self.normal(), self.normal(), self.normal(), self.normal()).normalize();
        Mat3::from_quat(q)
    }
}

fn icosphere(n: usize) -> (Vec<Vec3>, Vec<[usize; 3]>) {
    let m = cubecorr::mesh::generate::icosphere(n as u32);
    (m.positions, m.faces)
}

/// Bumpy sphere (shape), its sphere positions and a smooth non-symmetric signal (as in tests/align.rs).
fn bumpy_sphere(subdiv: usize, seed: u64) -> (Vec<Vec3>, Vec<Vec3>, Vec<[usize; 3]>, Vec<f64>) {
    let (ico, faces) = icosphere(subdiv);
    let mut rng = Rng(seed);
    let bumps: Vec<(Vec3, f64, f64)> = (0..5).map(|_| (rng.unit(), 0.1 + 0.2 * rng.uniform(), 0.3 + 0.4 * rng.uniform())).collect();
    let shape: Vec<Vec3> = ico
        .iter()
        .map(|&p| p * (1.0 + bumps.iter().map(|&(c, a, s)| a * (-(p.dot(c).clamp(-1.0, 1.0).acos() / s).powi(2)).exp()).sum::<f64>()))
        .collect();
    let sphere: Vec<Vec3> = shape.iter().map(|p| p.normalize()).collect();
    let centres: Vec<(Vec3, f64, f64)> = (0..4).map(|i| (rng.unit(), 1.0 + i as f64 * 0.6, 0.35 + 0.15 * i as f64)).collect();
    let signal = sphere
        .iter()
        .map(|&p| centres.iter().map(|&(c, a, s)| a * (-0.5 * (p.dot(c).clamp(-1.0, 1.0).acos() / s).powi(2)).exp()).sum())
        .collect();
    (shape, sphere, faces, signal)
}

fn bench_locator() {
    println!("== MeshLocator ==");
    for subdiv in [4usize, 5] {
        let (shape, sphere, faces, _) = bumpy_sphere(subdiv, 1);
        for (name, pos) in [("sphere", &sphere), ("bumpy", &shape)] {
            let t = Instant::now();
            let loc = MeshLocator::new(pos, &faces);
            let build = t.elapsed().as_secs_f64();
            let mut rng = Rng(2);
            let near: Vec<Vec3> = (0..200_000).map(|_| rng.unit() * (1.0 + 0.05 * rng.normal())).collect();
            let far: Vec<Vec3> = (0..50_000).map(|_| rng.unit() * 10.0).collect();
            let t = Instant::now();
            let mut acc = 0usize;
            for p in &near {
                acc += loc.nearest_point(*p).face;
            }
            let q_near = t.elapsed().as_secs_f64() / near.len() as f64;
            let t = Instant::now();
            for p in &far {
                acc += loc.nearest_point(*p).face;
            }
            let q_far = t.elapsed().as_secs_f64() / far.len() as f64;
            let t = Instant::now();
            for p in &near {
                acc += loc.nearest_vertex(*p);
            }
            let q_vert = t.elapsed().as_secs_f64() / near.len() as f64;
            println!(
                "{name:>6} {:>6} faces: build {:.2} ms; nearest_point {:.2} us (near), {:.2} us (10x away); nearest_vertex {:.2} us  [{}]",
                faces.len(),
                build * 1e3,
                q_near * 1e6,
                q_far * 1e6,
                q_vert * 1e6,
                acc % 7
            );
        }
    }
}

fn bench_align_generated() {
    println!("== alignment, generated bumpy sphere (icosphere 4: 2562 vertices, 5120 faces) ==");
    let (_, sphere, faces, signal) = bumpy_sphere(4, 21);
    let opts = AlignOptions::default();
    let b = opts.bandwidth;
    // Stage timings on one pair.
    let r = Rng(3).rotation();
    let tgt: Vec<Vec3> = sphere.iter().map(|p| r * *p).collect();
    let t = Instant::now();
    let loc_s = MeshLocator::new(&sphere, &faces);
    let loc_t = MeshLocator::new(&tgt, &faces);
    let gs = sample_equiangular(&loc_s, &[&signal], b, opts.supersample).unwrap();
    let gt = sample_equiangular(&loc_t, &[&signal], b, opts.supersample).unwrap();
    let t_sample = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let mut cs = sh_analysis(&gs[0], b).unwrap();
    let mut ct = sh_analysis(&gt[0], b).unwrap();
    let t_sh = t.elapsed().as_secs_f64();
    for c in [&mut cs, &mut ct] {
        c.remove_mean();
        c.low_pass(opts.low_pass_time);
        let n = c.norm();
        c.scale(1.0 / n);
    }
    let t = Instant::now();
    let grid = so3_correlation_grid(&[ct.clone()], &[cs.clone()], &Progress::none()).unwrap();
    let t_grid = t.elapsed().as_secs_f64();
    let ev = CorrelationEvaluator::new(&[ct.clone()], &[cs.clone()]).unwrap();
    let t = Instant::now();
    let n_eval = 200;
    for _ in 0..n_eval {
        std::hint::black_box(ev.evaluate(r));
    }
    let t_eval = t.elapsed().as_secs_f64() / n_eval as f64;
    println!(
        "B = {b} (Euler grid {}^3, spacing {:.2} deg in alpha/gamma, {:.2} deg in beta; supersample {}):",
        2 * b,
        180.0 / b as f64,
        90.0 / b as f64,
        opts.supersample
    );
    println!(
        "  sampling 2 signals {:.0} ms, 2 SH transforms {:.1} ms, SO(3) grid {:.0} ms, one direct C(R) {:.2} ms (max on grid {:.4})",
        t_sample * 1e3,
        t_sh * 1e3,
        t_grid * 1e3,
        t_eval * 1e3,
        grid.values.iter().copied().fold(f64::MIN, f64::max)
    );
    let mut rng = Rng(77);
    let mut errs_grid = Vec::new();
    let mut errs = Vec::new();
    let mut times = Vec::new();
    for _ in 0..20 {
        let r = rng.rotation();
        let tgt: Vec<Vec3> = sphere.iter().map(|p| r * *p).collect();
        let t = Instant::now();
        let c = rotation_candidates(&sphere, &faces, &signal, &tgt, &faces, &signal, &opts, &Progress::none()).unwrap();
        times.push(t.elapsed().as_secs_f64());
        errs.push(rotation_angle_between(c[0].rotation, r).to_degrees());
        let o = AlignOptions { refine: false, ..opts.clone() };
        let c = rotation_candidates(&sphere, &faces, &signal, &tgt, &faces, &signal, &o, &Progress::none()).unwrap();
        errs_grid.push(rotation_angle_between(c[0].rotation, r).to_degrees());
    }
    let stats = |v: &[f64]| {
        let mut s = v.to_vec();
        s.sort_by(f64::total_cmp);
        (s.iter().sum::<f64>() / s.len() as f64, s[s.len() / 2], s[s.len() - 1])
    };
    let (tm, tmed, tmax) = stats(&times);
    let (gm, _, gx) = stats(&errs_grid);
    let (em, emed, ex) = stats(&errs);
    println!("  end-to-end rotation_candidates: mean {tm:.3} s, median {tmed:.3} s, max {tmax:.3} s");
    println!("  20 random rotations, error of best candidate: grid only mean {gm:.3} deg max {gx:.3} deg; refined mean {em:.4} deg, median {emed:.4} deg, max {ex:.4} deg");
}

/// Least-squares rotation R minimising sum |R a_i - b_i|^2 (Kabsch, via the quaternion eigenproblem solved by
/// power iteration on a shifted 4x4 matrix).
fn kabsch(a: &[Vec3], b: &[Vec3]) -> Mat3 {
    let mut m = [[0.0f64; 3]; 3];
    for (p, q) in a.iter().zip(b) {
        for i in 0..3 {
            for k in 0..3 {
                m[i][k] += p[i] * q[k];
            }
        }
    }
    let (sxx, sxy, sxz, syx, syy, syz, szx, szy, szz) =
        (m[0][0], m[0][1], m[0][2], m[1][0], m[1][1], m[1][2], m[2][0], m[2][1], m[2][2]);
    let n = [
        [sxx + syy + szz, syz - szy, szx - sxz, sxy - syx],
        [syz - szy, sxx - syy - szz, sxy + syx, szx + sxz],
        [szx - sxz, sxy + syx, -sxx + syy - szz, syz + szy],
        [sxy - syx, szx + sxz, syz + szy, -sxx - syy + szz],
    ];
    let shift: f64 = n.iter().map(|r| r.iter().map(|v| v.abs()).sum::<f64>()).fold(0.0, f64::max);
    let mut q = [1.0, 0.1, 0.2, 0.3];
    for _ in 0..5000 {
        let mut nq = [0.0; 4];
        for i in 0..4 {
            nq[i] = shift * q[i] + (0..4).map(|k| n[i][k] * q[k]).sum::<f64>();
        }
        let len = nq.iter().map(|v| v * v).sum::<f64>().sqrt();
        q = nq.map(|v| v / len);
    }
    Mat3::from_quat(glam::DQuat::from_xyzw(q[1], q[2], q[3], q[0]).normalize())
}

fn bench_real_data() {
    println!("== real data: Sumner cat (sphere map + HKS t = 1 from cubecorr::sphere and cubecorr::hks) ==");
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data/sumner/");
    let load = |name: &str| -> Option<cubecorr::TriMesh> {
        let path = std::path::PathBuf::from(format!("{dir}{name}.obj"));
        if !path.exists() {
            return None;
        }
        match cubecorr::mesh::io::read_mesh_file(&path, &Default::default()) {
            Ok(m) => Some(m.mesh),
            Err(e) => {
                println!("  cannot read {name}: {e}");
                None
            }
        }
    };
    let Some(cat1) = load("cat-01") else {
        println!("  skipped: {dir}cat-01.obj not found");
        return;
    };
    // Coarse HKS times used for the rotation (METHOD.md: coarse times drive the rotation).
    let times = [1.0, 0.5, 0.25, 0.125];
    let prep = |m: &cubecorr::TriMesh| -> Option<(Vec<Vec3>, Vec<Vec<f64>>)> {
        let t = Instant::now();
        let sm = cubecorr::sphere::sphere_map(m, &Default::default(), &Progress::none());
        let t_sm = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let h = cubecorr::hks::HksSolver::new(m, &Default::default(), &Progress::none()).map(|s| s.evaluate_many(&times));
        let t_h = t.elapsed().as_secs_f64();
        match (sm, h) {
            (Ok(sm), Ok(h)) => {
                println!("  prepared {} vertices: sphere map {t_sm:.1} s, HKS (200 eigenpairs) {t_h:.1} s", m.positions.len());
                Some((sm.positions, h))
            }
            (a, b) => {
                println!("  sphere map / HKS failed: {:?} / {:?}", a.err(), b.err());
                None
            }
        }
    };
    let Some((s1, h1)) = prep(&cat1) else { return };
    let opts = AlignOptions::default();
    let mut rng = Rng(123);
    let mut errs = Vec::new();
    let mut t_total = 0.0;
    for _ in 0..5 {
        let r = rng.rotation();
        let tgt: Vec<Vec3> = s1.iter().map(|p| r * *p).collect();
        let t = Instant::now();
        let c = rotation_candidates(&s1, &cat1.faces, &h1[0], &tgt, &cat1.faces, &h1[0], &opts, &Progress::none()).unwrap();
        t_total += t.elapsed().as_secs_f64();
        errs.push(rotation_angle_between(c[0].rotation, r).to_degrees());
    }
    println!(
        "  cat-01 vs rotated copy (HKS t = 1, 5 rotations, B = 64): best-candidate error max {:.4} deg, mean time {:.2} s",
        errs.iter().copied().fold(0.0, f64::max),
        t_total / 5.0
    );
    for other in ["cat-02", "cat-03", "cat-04", "cat-05"] {
        let Some(m) = load(other) else { continue };
        if m.positions.len() != cat1.positions.len() {
            println!("  {other}: vertex count differs, skipped");
            continue;
        }
        let Some((s2, h2)) = prep(&m) else { continue };
        // Reference: least-squares rotation taking cat-01's sphere vertices to the corresponding ones of the other.
        let reference = kabsch(&s1, &s2);
        let rms: f64 = (s1.iter().zip(&s2).map(|(a, b)| (reference * *a - *b).length_squared()).sum::<f64>() / s1.len() as f64).sqrt();
        for (label, k) in [("HKS t=1", 1usize), ("HKS t=1,.5,.25,.125", times.len())] {
            let src: Vec<&[f64]> = h1[..k].iter().map(|v| v.as_slice()).collect();
            let tgt: Vec<&[f64]> = h2[..k].iter().map(|v| v.as_slice()).collect();
            let c = rotation_candidates_multi(&s1, &cat1.faces, &src, &s2, &m.faces, &tgt, &opts, &Progress::none()).unwrap();
            let list: Vec<String> = c
                .iter()
                .map(|q| format!("C {:.3} at {:.1} deg", q.correlation, rotation_angle_between(q.rotation, reference).to_degrees()))
                .collect();
            println!("  cat-01 -> {other} [{label}]: {} candidates [{}] from the least-squares rotation (rms residual {rms:.3})", c.len(), list.join(", "));
        }
    }
}

fn main() {
    // `cargo bench` passes --bench; ignore arguments.
    bench_locator();
    bench_align_generated();
    bench_real_data();
}
