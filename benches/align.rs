//! Benchmarks and figures for `nearest_point` and `align` (run: `cargo bench --bench align`).
//!
//! 1. MeshLocator build and query times on generated meshes (5k and 20k faces);
//! 2. alignment at the default bandwidth B = 64 (time per stage and end to end), and the recovery error of 20
//!    random seeded rotations of a generated bumpy sphere with a smooth non-symmetric signal;
//! 3. real data (skipped with a message when absent), processed as `cubecorr align` does (sphere map, HKS log
//!    channels of the 3 coarsest default times, B = 64): 20 seeded random rotations R of Sumner cat-01 and of
//!    TOSCA-5k horse0, aligning M to R(M) (R(M) re-mapped to the sphere), error of the best candidate against
//!    R; then the candidates of cat-01 -> cat-05 and lion-01 -> lion-05 against the least-squares rotation of
//!    corresponding sphere vertices.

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


/// A prepared mesh: sphere positions, channels, sphere-map seconds, HKS seconds.
type Prepared = (Vec<Vec3>, Vec<Vec<f64>>, f64, f64);

/// What `cubecorr align` computes for one mesh: its sphere (default [`cubecorr::sphere::SphereMapOptions`]) and
/// the registration channels of the default HKS times ([`cubecorr::pipeline::hks_channels`]), of which the CLI
/// uses the `CLI_CHANNELS` coarsest. Returns (sphere positions, channels, sphere-map seconds, HKS seconds).
fn cli_prepare(m: &cubecorr::TriMesh) -> Result<Prepared, String> {
    let t = Instant::now();
    let sm = cubecorr::sphere::sphere_map(m, &Default::default(), &Progress::none()).map_err(|e| format!("sphere map: {e}"))?;
    let t_sm = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let ho = cubecorr::hks::HksOptions::default();
    let solver = cubecorr::hks::HksSolver::new(m, &ho, &Progress::none()).map_err(|e| format!("HKS: {e}"))?;
    let ch = cubecorr::pipeline::hks_channels(&solver, &ho.times);
    let t_h = t.elapsed().as_secs_f64();
    Ok((sm.positions, ch[..CLI_CHANNELS.min(ch.len())].to_vec(), t_sm, t_h))
}

/// `cubecorr align` default: the 3 coarsest HKS times (`--channels 3`).
const CLI_CHANNELS: usize = 3;

fn cli_align(s: &[Vec3], sf: &[[usize; 3]], sc: &[Vec<f64>], t: &[Vec3], tf: &[[usize; 3]], tc: &[Vec<f64>]) -> Vec<RotationCandidate> {
    let a: Vec<&[f64]> = sc.iter().map(|v| v.as_slice()).collect();
    let b: Vec<&[f64]> = tc.iter().map(|v| v.as_slice()).collect();
    rotation_candidates_multi(s, sf, &a, t, tf, &b, &AlignOptions::default(), &Progress::none()).unwrap()
}

fn load_mesh(path: &str) -> Option<cubecorr::TriMesh> {
    let p = std::path::Path::new(path);
    if !p.exists() {
        println!("  skipped: {path} not found");
        return None;
    }
    match cubecorr::mesh::io::read_mesh_file(p, &Default::default()) {
        Ok(m) => Some(m.mesh),
        Err(e) => {
            println!("  cannot read {path}: {e}");
            None
        }
    }
}

fn summary(v: &[f64]) -> (f64, f64, f64) {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    (s.iter().sum::<f64>() / s.len() as f64, s[s.len() / 2], s[s.len() - 1])
}

/// `cubecorr align M R(M)` for 20 seeded random rotations: R(M) is the mesh with rotated positions, mapped to
/// the sphere and given its HKS anew, exactly as the CLI does. Also reported, to tell the stages apart: the
/// alignment of M's sphere to the exactly rotated sphere R * sphere(M) (no re-mapping), and how far
/// sphere(R(M)) is from R * sphere(M) (least-squares rotation angle and rms residual).
fn bench_rotated_copies(label: &str, path: &str, seed: u64) {
    println!("-- {label}: cubecorr align M R(M), 20 random rotations, B = 64, {CLI_CHANNELS} coarsest HKS channels --");
    let Some(mesh) = load_mesh(path) else { return };
    let (s0, c0, t_sm, t_h) = match cli_prepare(&mesh) {
        Ok(p) => p,
        Err(e) => {
            println!("  {e}");
            return;
        }
    };
    println!("  {} vertices: sphere map {t_sm:.2} s, HKS (200 eigenpairs, 6 times) {t_h:.2} s", mesh.positions.len());
    let mut rng = Rng(seed);
    let (mut err_cli, mut err_exact, mut t_align, mut t_prep, mut sm_angle, mut sm_rms) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut worst_line = String::new();
    for trial in 0..20 {
        let r = rng.rotation();
        let rotated = mesh.transformed(|p| r * p);
        let t = Instant::now();
        let (s1, c1, _, _) = match cli_prepare(&rotated) {
            Ok(p) => p,
            Err(e) => {
                println!("  trial {trial}: {e}");
                continue;
            }
        };
        t_prep.push(t.elapsed().as_secs_f64());
        let t = Instant::now();
        let c = cli_align(&s0, &mesh.faces, &c0, &s1, &rotated.faces, &c1);
        t_align.push(t.elapsed().as_secs_f64());
        let e = rotation_angle_between(c[0].rotation, r).to_degrees();
        // Sphere-map equivariance: least-squares rotation from sphere(M) to sphere(R(M)) against R.
        let k = cubecorr::align::least_squares_rotation(&s0, &s1);
        let rms = (s0.iter().zip(&s1).map(|(a, b)| (r * *a - *b).length_squared()).sum::<f64>() / s0.len() as f64).sqrt();
        sm_angle.push(rotation_angle_between(k, r).to_degrees());
        sm_rms.push(rms);
        let exact: Vec<Vec3> = s0.iter().map(|p| r * *p).collect();
        let ce = cli_align(&s0, &mesh.faces, &c0, &exact, &mesh.faces, &c0);
        err_exact.push(rotation_angle_between(ce[0].rotation, r).to_degrees());
        if err_cli.iter().all(|&w| e > w) {
            let list: Vec<String> = c
                .iter()
                .map(|q| format!("C {:.4} at {:.2} deg", q.correlation, rotation_angle_between(q.rotation, r).to_degrees()))
                .collect();
            worst_line = format!("trial {trial}: [{}]", list.join(", "));
        }
        err_cli.push(e);
    }
    if err_cli.is_empty() {
        return;
    }
    let (em, emed, ex) = summary(&err_cli);
    let (xm, _, xx) = summary(&err_exact);
    let (am, _, ax) = summary(&t_align);
    let (pm, _, _) = summary(&t_prep);
    let (sam, _, sax) = summary(&sm_angle);
    let (srm, _, srx) = summary(&sm_rms);
    let under = err_cli.iter().filter(|&&e| e < 1.0).count();
    println!(
        "  best-candidate error vs R: max {ex:.4} deg, mean {em:.4} deg, median {emed:.4} deg; {under}/{} under 1 deg",
        err_cli.len()
    );
    println!("  worst case candidates (correlation, angle to R): {worst_line}");
    println!("  time per alignment (rotation_candidates_multi, B = 64): mean {am:.3} s, max {ax:.3} s; sphere map + HKS of R(M): mean {pm:.2} s");
    println!("  sphere(R(M)) vs R sphere(M): least-squares rotation off R by mean {sam:.4} deg, max {sax:.4} deg; rms residual mean {srm:.2e}, max {srx:.2e}");
    println!("  alignment to the exactly rotated sphere R sphere(M) (no re-mapping): error max {xx:.4} deg, mean {xm:.4} deg");
}

/// Candidates between two poses with identical connectivity, against the least-squares rotation of the
/// corresponding sphere vertices.
fn bench_pose_pair(a: &str, b: &str) {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data/sumner/");
    let (Some(ma), Some(mb)) = (load_mesh(&format!("{dir}{a}.obj")), load_mesh(&format!("{dir}{b}.obj"))) else { return };
    if ma.positions.len() != mb.positions.len() {
        println!("  {a} -> {b}: vertex counts differ, skipped");
        return;
    }
    let (Ok((sa, ca, _, _)), Ok((sb, cb, _, _))) = (cli_prepare(&ma), cli_prepare(&mb)) else {
        println!("  {a} -> {b}: sphere map / HKS failed");
        return;
    };
    let reference = cubecorr::align::least_squares_rotation(&sa, &sb);
    let rms = (sa.iter().zip(&sb).map(|(p, q)| (reference * *p - *q).length_squared()).sum::<f64>() / sa.len() as f64).sqrt();
    let t = Instant::now();
    let c = cli_align(&sa, &ma.faces, &ca, &sb, &mb.faces, &cb);
    let dt = t.elapsed().as_secs_f64();
    println!("  {a} -> {b}: {} candidates in {dt:.2} s (least-squares rotation of corresponding sphere vertices: rms residual {rms:.3}):", c.len());
    for (i, q) in c.iter().enumerate() {
        let (axis, angle) = axis_angle(q.rotation);
        println!(
            "    {i}: correlation {:.4}, {:.2} deg from the least-squares rotation (rotation {:.1} deg about [{:.3}, {:.3}, {:.3}])",
            q.correlation,
            rotation_angle_between(q.rotation, reference).to_degrees(),
            angle.to_degrees(),
            axis.x,
            axis.y,
            axis.z
        );
    }
}

fn bench_real_data() {
    println!("== real data (as `cubecorr align`: sphere map + HKS log channels at t = 1, 0.5, 0.25) ==");
    let data = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data/");
    bench_rotated_copies("Sumner cat-01", &format!("{data}sumner/cat-01.obj"), 123);
    bench_rotated_copies("TOSCA-5k horse0", &format!("{data}tosca5k/horse0.off"), 456);
    println!("-- pose pairs (Sumner; identical connectivity gives the reference rotation) --");
    bench_pose_pair("cat-01", "cat-05");
    bench_pose_pair("lion-01", "lion-05");
}

fn main() {
    // `cargo bench` passes --bench; ignore arguments.
    bench_locator();
    bench_align_generated();
    bench_real_data();
}
